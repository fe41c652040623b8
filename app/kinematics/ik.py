"""Inverse kinematics: analytic for 6R robots with a spherical wrist, DLS otherwise.

Analytic branch (both KUKA presets). It applies when the DH rows, with Hayati betas set to
zero and angles rounded to multiples of 90 deg, have the Pieper structure ``alpha_1 = +-90``,
``alpha_2 = 0``, ``|alpha_4| = |alpha_5| = 90``, ``a_4 = a_5 = d_5 = a_6 = 0``: the wrist
centre (origin of frames 4 and 5) then depends on axes 1-3 only. Small deviations from that
structure (identified parameters: ``IDEALISE_DEG`` in angles, ``IDEALISE_MM`` in lengths)
are solved on the idealised rows and refined on the true ones. Per pose there are up to
2 (shoulder) x 2 (elbow) x 2 (wrist flip) = 8 solutions mod 360 deg.

Refinement: damped Gauss-Newton (Levenberg-Marquardt) in the pinocchio configuration, on
the batched FK/Jacobian of :class:`~app.kinematics.model.KinematicModel`, run only on the
candidates whose TCP residual exceeds ``REFINE_TOL_MM`` (analytic solutions of exact
Pieper rows are already at ~1e-12 mm and are left alone). The TCP residual counts the
position error of {W} plus the orientation error times the tool lever, so the tool's
own position is reached to the same 1e-9 mm.

Cost. :func:`solve_batch` runs the closed form vectorised over the whole batch and verifies
(and where needed refines) only each pose's chosen branch. :func:`solve` on exact Pieper
rows runs the same closed form compiled by numba (:mod:`app.kinematics.ik_kernels`:
numpy's per-call overhead on 1-element arrays dominates otherwise) and falls back to the
vectorised path when the chosen branch needs refinement; a test holds the two paths to the
same answers and refusals. At theta_5 = 0 only theta_4 +- theta_6 is defined: both paths
split it with theta_4 = 0 (or 180 for the flipped branch).

Numerical branch (robots without a spherical wrist: URDF models, a UR10): the same LM
iteration run from the seed (or home) and, when that does not converge, from a fixed
Sobol set of starts inside the limits. It converges from a reasonable seed; :func:`solve_all`
on such robots returns the distinct solutions found from those starts, which need not be
all of them.

Turns. A joint whose range exceeds 360 deg (KUKA A1 +-185, A4/A6 +-350) reaches the same
DH angle with axis values q and q +- 360. :func:`solve_all` returns every such
representative inside the limits (so up to 8 x 2^3 rows for the presets); :func:`solve`
and :func:`solve_batch` pick one configuration:

1. ``seed_joints_deg`` given: the configuration nearest to it (Euclidean in axis values;
   the distance is separable per axis, so each axis takes the representative nearest to
   the seed);
2. else ``status``/``turn`` (KUKA S and T bits, :func:`kuka_status_turn`) given: the
   solution with those bits, nearest to home among equals;
3. else the one nearest to ``model.home_deg`` (zero configuration clipped into the limits
   unless the model was built with an explicit ``home_deg``).

Singularity refusal (``singularity_tol_deg``, default ``SINGULARITY_TOL_DEG`` = 0.5 deg):
for the chosen configuration of a spherical-wrist robot, wrist ``|sin theta_5| <
sin(tol)``, elbow (arm stretched or folded) ``|sin(theta_3 + phi_3)| < sin(tol)``, shoulder
(wrist centre on the axis of A1) distance ``< reach * sin(tol)`` with reach the upper arm
plus forearm length. For numerical robots: smallest singular value of the Jacobian with
position rows divided by ``model.reach_mm`` (per radian) below ``sin(tol)``.
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass
from itertools import product

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from app.kinematics import ik_kernels as kernels
from app.kinematics.dh import RobotKinematics, dh_transforms
from app.kinematics.model import KinematicModel
from app.kinematics.poses import invert

SINGULARITY_TOL_DEG = 0.5
"""Default distance (deg of joint motion, roughly) below which a configuration is refused."""
REFINE_TOL_MM = 1e-10
"""Candidates with a larger TCP-equivalent residual are refined."""
ACCEPT_TOL_MM = 1e-9
"""A candidate is a solution when its TCP-equivalent residual (mm) is below this."""
IDEALISE_DEG = 2.0
IDEALISE_MM = 10.0

REFUSAL_CODES = ("unreachable", "near_singularity", "joint_limits")


class IKError(ValueError):
    """Refusal with a stable ``code``: unreachable | near_singularity | joint_limits."""

    def __init__(self, code: str, detail: str) -> None:
        if code not in REFUSAL_CODES:
            raise ValueError(f"unknown IK refusal code {code!r}")
        super().__init__(f"{code}: {detail}")
        self.code = code
        self.detail = detail


# ---------------------------------------------------------------------------- structure


@dataclass(frozen=True)
class _Pieper:
    """Idealised rows of a spherical-wrist 6R robot (rad, mm) for the closed form."""

    ideal: RobotKinematics
    a1: float
    d1: float
    s_al1: float
    a2: float
    r3: float
    phi3: float
    offset: float  # out-of-plane wrist-centre offset d2 + d3 + cos(alpha3) d4
    s_al4: float
    c_gamma: float  # cos(alpha4 + alpha5) = +-1
    R_gamma6: NDArray[np.float64]  # Rx(alpha4 + alpha5 + alpha6)
    z5_in_6: NDArray[np.float64]  # z5 in {W} coordinates: Rx(-alpha6) e_z
    d6: float
    inv_base_T_0: NDArray[np.float64]
    Rx1: NDArray[np.float64]
    Rx3: NDArray[np.float64]
    exact: bool


def _rx(angle_rad: float) -> NDArray[np.float64]:
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _pieper(robot: RobotKinematics | None) -> _Pieper | None:
    """The closed-form structure of ``robot`` or ``None`` (no spherical wrist)."""
    if robot is None or robot.n_joints != 6:
        return None
    a, d = robot.array("a"), robot.array("d")
    alpha, beta = robot.array("alpha"), robot.array("beta")
    al = np.round(alpha / 90.0) * 90.0
    if np.any(np.abs(alpha - al) > IDEALISE_DEG) or np.any(np.abs(beta) > IDEALISE_DEG):
        return None
    a_i, d_i = a.copy(), d.copy()
    for arr, idx in ((a_i, (3, 4, 5)), (d_i, (4,))):
        if np.any(np.abs(arr[list(idx)]) > IDEALISE_MM):
            return None
        arr[list(idx)] = 0.0
    s1, s4, s5 = (np.sin(np.radians(al[k])) for k in (0, 3, 4))
    if abs(abs(s1) - 1) > 1e-12 or abs(abs(s4) - 1) > 1e-12 or abs(abs(s5) - 1) > 1e-12:
        return None
    if abs(np.sin(np.radians(al[1]))) > 1e-12 or np.cos(np.radians(al[1])) < 0:
        return None
    joints = tuple(
        type(j)(
            a=float(a_i[k]),
            d=float(d_i[k]),
            alpha=float(al[k]),
            theta_offset=j.theta_offset,
            direction=j.direction,
            beta=0.0,
        )
        for k, j in enumerate(robot.joints)
    )
    ideal = RobotKinematics(
        joints=joints, joint_limits_deg=robot.joint_limits_deg, base_T_0=robot.base_T_0
    )
    al_r = np.radians(al)
    s3, c3 = np.sin(al_r[2]), np.cos(al_r[2])
    L3 = np.array([a_i[2], -s3 * d_i[3]])
    gamma = al_r[3] + al_r[4]
    exact = bool(np.array_equal(a_i, a) and np.array_equal(d_i, d))
    exact = exact and bool(np.array_equal(al, alpha) and not np.any(beta))
    return _Pieper(
        ideal=ideal,
        a1=float(a_i[0]),
        d1=float(d_i[0]),
        s_al1=float(np.round(s1)),
        a2=float(a_i[1]),
        r3=float(np.hypot(*L3)),
        phi3=float(np.arctan2(L3[1], L3[0])),
        offset=float(d_i[1] + d_i[2] + c3 * d_i[3]),
        s_al4=float(np.round(s4)),
        c_gamma=float(np.round(np.cos(gamma))),
        R_gamma6=_rx(gamma + al_r[5]),
        z5_in_6=_rx(-al_r[5]) @ np.array([0.0, 0.0, 1.0]),
        d6=float(d_i[5]),
        inv_base_T_0=invert(np.asarray(robot.base_T_0, dtype=float)),
        Rx1=_rx(al_r[0]),
        Rx3=_rx(al_r[2]),
        exact=exact,
    )


_PIEPER_CACHE: weakref.WeakKeyDictionary[KinematicModel, _Pieper | None] = (
    weakref.WeakKeyDictionary()
)


def _structure(model: KinematicModel) -> _Pieper | None:
    """The model's closed-form structure, derived once per model (models are immutable)."""
    try:
        return _PIEPER_CACHE[model]
    except KeyError:
        P = _PIEPER_CACHE[model] = _pieper(model.robot)
        return P


# ---------------------------------------------------------------------------- closed form


_WRIST_LOCK = kernels.WRIST_LOCK
"""Below this sin(theta5) the wrist split theta4 / theta6 is fixed (see ``_analytic``)."""


def _rz(t: NDArray) -> NDArray:
    """Rotations about z, (..., 3, 3), for angles (...) in rad."""
    c, s = np.cos(t), np.sin(t)
    R = np.zeros((*np.shape(t), 3, 3))
    R[..., 0, 0], R[..., 0, 1], R[..., 1, 0], R[..., 1, 1] = c, -s, s, c
    R[..., 2, 2] = 1.0
    return R


def _analytic(P: _Pieper, B_T_W: NDArray[np.float64]) -> tuple[NDArray, NDArray, NDArray]:
    """All 8 closed-form branches for wrist targets (m, 4, 4) in the base frame.

    Returns theta (m, 8, 6) in rad (NaN where a branch does not exist), the elbow measure
    sin(theta3 + phi3) (m, 8) and the shoulder measure (m,): distance of the wrist centre
    from the A1 axis (beyond the shoulder offset) over the arm length |a2| + r3.
    Branch index = 4 shoulder + 2 elbow + wrist.
    """
    m = B_T_W.shape[0]
    T0 = P.inv_base_T_0 @ B_T_W
    R6 = T0[:, :3, :3]
    pw = T0[:, :3, 3] - P.d6 * (R6 @ P.z5_in_6)
    x, y, z = pw[:, 0:1], pw[:, 1:2], pw[:, 2:3]
    rho2 = x**2 + y**2
    with np.errstate(invalid="ignore", divide="ignore"):
        # NaN when |k| > 1: the wrist centre is closer to the A1 axis than the offset.
        asn = np.arcsin(-P.offset / (P.s_al1 * np.sqrt(rho2)))
    psi = np.arctan2(y, x)
    t1 = np.concatenate([psi - asn, psi - np.pi + asn], axis=1)  # (m, 2)
    c1, s1 = np.cos(t1), np.sin(t1)
    x1 = c1 * x + s1 * y - P.a1
    y1 = P.s_al1 * (z - P.d1) * np.ones_like(x1)
    C = (x1**2 + y1**2 - P.a2**2 - P.r3**2) / (2.0 * P.a2 * P.r3)
    with np.errstate(invalid="ignore"):
        sq = np.sqrt(1.0 - C**2)  # NaN beyond reach
    e_ang = np.arctan2(sq[..., None] * np.array([1.0, -1.0]), C[..., None])  # (m, 2, 2)
    t3 = e_ang - P.phi3
    t2 = np.arctan2(y1, x1)[..., None] - np.arctan2(
        P.r3 * np.sin(e_ang), P.a2 + P.r3 * np.cos(e_ang)
    )
    t1e = np.broadcast_to(t1[..., None], t2.shape)
    # alpha_2 = 0: Rz(t2) Rx(0) Rz(t3) = Rz(t2 + t3).
    R3 = _rz(t1e) @ P.Rx1 @ _rz(t2 + t3) @ P.Rx3  # (m, 2, 2, 3, 3)
    N = np.swapaxes(R3, -1, -2) @ R6[:, None, None] @ P.R_gamma6.T
    # N = Rz(theta4) Ry(b) Rz(f), b = -s4 theta5, f = c_gamma theta6 (ZYZ Euler angles).
    ws = np.array([1.0, -1.0])
    sb = np.hypot(N[..., 0, 2], N[..., 1, 2])[..., None] * ws
    b = np.arctan2(sb, N[..., 2, 2][..., None])
    t4 = np.arctan2(ws * N[..., 1, 2][..., None], ws * N[..., 0, 2][..., None])
    f = np.arctan2(ws * N[..., 2, 1][..., None], -ws * N[..., 2, 0][..., None])
    lock = np.hypot(N[..., 0, 2], N[..., 1, 2]) < _WRIST_LOCK
    if np.any(lock):
        # Wrist axes aligned: only theta4 +- theta6 is defined; split it as the compiled
        # kernel does (ik_kernels._wrist): theta4 = 0, or 180 on the flipped branch.
        up = N[..., 2, 2] > 0.0
        f0 = np.where(
            up, np.arctan2(N[..., 1, 0], N[..., 0, 0]), np.arctan2(N[..., 1, 0], -N[..., 0, 0])
        )
        L = lock[..., None]
        t4 = np.where(L, np.array([0.0, np.pi]), t4)
        f = np.where(L, f0[..., None] + np.array([0.0, np.pi]), f)
        b = np.where(L, np.where(up, 0.0, np.pi)[..., None] * ws, b)
    th: NDArray[np.float64] = np.empty((m, 2, 2, 2, 6))
    th[..., 0] = t1e[..., None]
    th[..., 1] = t2[..., None]
    th[..., 2] = t3[..., None]
    th[..., 3] = t4
    th[..., 4] = -P.s_al4 * b
    th[..., 5] = P.c_gamma * f
    th = th.reshape(m, 8, 6)
    th[~np.all(np.isfinite(th), axis=2)] = np.nan
    elbow = np.broadcast_to(np.sin(e_ang)[..., None], (m, 2, 2, 2)).reshape(m, 8)
    shoulder = np.sqrt(np.maximum(rho2[:, 0] - P.offset**2, 0.0)) / (abs(P.a2) + P.r3)
    return th, elbow, shoulder


# ---------------------------------------------------------------------------- refinement


def _pose_error(
    model: KinematicModel, theta: NDArray, targets: NDArray
) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """Position error (m, 3) mm and rotation-vector error (m, 3) rad of {W}, base axes,
    with the FK rotation and position."""
    if theta.shape[0] == 1:  # one configuration: pinocchio is ~20x faster than the kernel
        T = model._fk_theta_single(theta[0])
        R, p = T[None, :3, :3], T[None, :3, 3]
    else:
        R, p = model._fk_batch(theta)
    dp = targets[:, :3, 3] - p
    dw = _rotvec(targets[:, :3, :3] @ np.swapaxes(R, 1, 2))
    return dp, dw, R, p


def _rotvec(R: NDArray) -> NDArray:
    """Rotation vectors (m, 3) in rad of rotation matrices (m, 3, 3).

    The log map from the skew part, ``theta = atan2(|v|, (tr R - 1) / 2)`` with ``v =
    vee(R - R^T) / 2``: accurate to rounding for the small errors of a refinement and much
    cheaper than scipy for one matrix; rows beyond 150 deg (where the skew part loses the
    axis) go through scipy's ``Rotation.as_rotvec``, which this is tested against."""
    v = 0.5 * np.stack(
        [R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], axis=1
    )
    s = np.sqrt(np.sum(v * v, axis=1))
    c = 0.5 * (R[:, 0, 0] + R[:, 1, 1] + R[:, 2, 2] - 1.0)
    theta = np.arctan2(s, c)
    with np.errstate(invalid="ignore", divide="ignore"):
        scale = np.where(s > 1e-12, theta / s, 1.0)
    out = v * scale[:, None]
    far = c < np.cos(np.radians(150.0))
    if np.any(far):
        out[far] = Rotation.from_matrix(R[far]).as_rotvec()
    return out


def _refine(
    model: KinematicModel,
    theta: NDArray,
    targets: NDArray,
    lever_mm: float,
    *,
    max_iter: int,
    damping: float,
) -> tuple[NDArray, NDArray]:
    """Levenberg-Marquardt on rows of theta (m, n) rad towards {W} targets (m, 4, 4).

    Position rows are divided by ``model.reach_mm`` so that metres and radians weigh alike.
    Returns the refined theta and each row's TCP-equivalent residual (mm).
    """
    theta = theta.copy()
    L = model.reach_mm
    dp, dw, _, _ = _pose_error(model, theta, targets)
    res = np.linalg.norm(dp, axis=1) + lever_mm * np.linalg.norm(dw, axis=1)
    cost = np.sum((dp / L) ** 2, axis=1) + np.sum(dw**2, axis=1)
    lam = np.full(theta.shape[0], damping)
    active = np.flatnonzero(res > REFINE_TOL_MM)
    eye = np.eye(model.n_joints)
    for _ in range(max_iter):
        if active.size == 0:
            break
        J, _ = model._jacobian_batch(theta[active])
        J[:, :3, :] /= L
        e = np.concatenate([dp[active] / L, dw[active]], axis=1)
        JT = np.swapaxes(J, 1, 2)
        A = JT @ J + (lam[active] ** 2)[:, None, None] * eye
        rhs = JT @ e[:, :, None]
        try:
            step = np.linalg.solve(A, rhs)[:, :, 0]
        except np.linalg.LinAlgError:  # exactly singular rows (theta_5 = 0 and tiny damping)
            step = (np.linalg.pinv(A) @ rhs)[:, :, 0]
        cand = theta[active] + step
        ndp, ndw, _, _ = _pose_error(model, cand, targets[active])
        ncost = np.sum((ndp / L) ** 2, axis=1) + np.sum(ndw**2, axis=1)
        better = ncost < cost[active]
        acc = active[better]
        theta[acc] = cand[better]
        dp[acc], dw[acc], cost[acc] = ndp[better], ndw[better], ncost[better]
        res[acc] = np.linalg.norm(ndp[better], axis=1) + lever_mm * np.linalg.norm(
            ndw[better], axis=1
        )
        lam[acc] *= 0.2
        lam[active[~better]] = np.maximum(lam[active[~better]] * 8.0, 1e-6)
        # Stop rows that converged or stalled (a rejected step at huge damping).
        keep = (res[active] > REFINE_TOL_MM) & (lam[active] < 1e6)
        active = active[keep]
    return theta, res


# ---------------------------------------------------------------------------- configuration


def _wrap180(x: NDArray) -> NDArray:
    return (x + 180.0) % 360.0 - 180.0


def _nearest_turn(model: KinematicModel, q: NDArray, ref: NDArray) -> NDArray:
    """Per axis, the value q + k*360 inside the limits nearest to ``ref`` (NaN if none)."""
    lo, hi = model.limits_deg[:, 0], model.limits_deg[:, 1]
    # With ranges up to 720 deg, the nearest in-limit representative is within +-2 turns.
    v = (ref + _wrap180(q - ref))[..., None] + _TURNS
    ok = (v >= lo[:, None] - 1e-9) & (v <= hi[:, None] + 1e-9)
    k = np.argmin(np.where(ok, np.abs(v - ref[..., None]), np.inf), axis=-1)
    best = np.take_along_axis(v, k[..., None], axis=-1)[..., 0]
    found = np.take_along_axis(ok, k[..., None], axis=-1)[..., 0]
    return np.where(found, np.clip(best, lo, hi), np.nan)


_TURNS = np.array([0.0, 360.0, -360.0, 720.0, -720.0])


def _turn_variants(model: KinematicModel, q: NDArray) -> NDArray:
    """Every axis-value vector q + 360 k (per axis) inside the limits; (k, n)."""
    lo, hi = model.limits_deg[:, 0], model.limits_deg[:, 1]
    per_axis = []
    for j in range(model.n_joints):
        v = _wrap180(q[j]) + 360.0 * np.arange(-2, 3)
        v = np.clip(v[(v >= lo[j] - 1e-9) & (v <= hi[j] + 1e-9)], lo[j], hi[j])
        if v.size == 0:
            return np.empty((0, model.n_joints))
        per_axis.append(v)
    return np.array(list(product(*per_axis)), dtype=float).reshape(-1, model.n_joints)


def kuka_status_turn(model: KinematicModel, joints_deg: ArrayLike) -> tuple[int, int]:
    """KUKA Status S and Turn T of one configuration (axis values, deg) of a DH robot.

    S bit 0: wrist point (origin of DH frame 4) behind the A1 axis, i.e. negative x in the
    A1-rotated frame ("overhead area"). S bit 1: A3 >= phi, phi being the A3 value at
    which the arm is stretched (wrist point on the line A2-A3 produced; -3.04 deg on the
    KR500 preset). S bit 2: A5 in [-180, 0) or A5 >= 180. T bit i: axis i+1 < 0.
    (840D STAT and TU carry the same bits for a ROBX-style transformation.)
    """
    q = np.asarray(joints_deg, dtype=float).reshape(1, model.n_joints)
    status, turn = kuka_status_turn_batch(model, q)
    return int(status[0]), int(turn[0])


def kuka_status_turn_batch(
    model: KinematicModel, joints_deg: ArrayLike
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """:func:`kuka_status_turn` of configurations (m, n) deg: S (m,) and T (m,)."""
    robot = model.robot
    if robot is None:
        raise ValueError("KUKA status bits are defined for DH robots only")
    q = np.asarray(joints_deg, dtype=float).reshape(-1, model.n_joints)
    theta = robot.theta_rad(q)
    a, d, al = robot.array("a"), robot.array("d"), np.radians(robot.array("alpha"))
    links = dh_transforms(theta, d, a, al, np.radians(robot.array("beta")))
    # the wrist point in DH frame 0 (the mounting base_T_0 does not change it)
    T = links[:, 0] @ links[:, 1] @ links[:, 2] @ links[:, 3]
    w0 = T[:, :3, 3]
    x_a1 = np.cos(theta[:, 0]) * w0[:, 0] + np.sin(theta[:, 0]) * w0[:, 1]
    phi3 = np.arctan2(-np.sin(al[2]) * d[3], a[2])
    theta3_stretched = np.arctan2(0.0, a[1]) - phi3
    phi = float(robot.axis_deg(np.r_[np.zeros(2), theta3_stretched, np.zeros(3)])[2])
    q5 = q[:, 4]
    status = (
        (x_a1 < 0.0).astype(np.int64)
        | ((_wrap180(q[:, 2] - phi) >= 0.0).astype(np.int64) << 1)
        | ((((q5 >= -180.0) & (q5 < 0.0)) | (q5 >= 180.0)).astype(np.int64) << 2)
    )
    turn = np.zeros(len(q), dtype=np.int64)
    for i in range(model.n_joints):
        turn |= (q[:, i] < 0.0).astype(np.int64) << i
    return status, turn


def solve_branches(
    model: KinematicModel,
    base_T_tool: ArrayLike,
    tool: ArrayLike | None,
    ref_deg: ArrayLike,
) -> NDArray[np.float64]:
    """Every configuration branch (k, n) axis deg reaching one TCP pose inside the limits,
    one row per branch of the closed form (shoulder, elbow, wrist flip: k <= 8), each axis
    at its in-limit turn nearest to ``ref_deg`` (n,); robots off exact Pieper rows list
    :func:`solve_all` (every turn). Raises :class:`IKError` (unreachable, joint_limits) when
    there is none. Singular branches are listed: :func:`solve` seeded with the chosen row
    is what refuses them."""
    T = np.ascontiguousarray(base_T_tool, dtype=float)
    consts = _kernel_consts(model)
    if consts is not None:
        status, count, Q = kernels.solve_branches(
            consts[0],
            consts[1],
            T,
            _tool4(tool),
            np.ascontiguousarray(ref_deg, dtype=float),
            REFINE_TOL_MM,
        )
        if status == kernels.OK:
            return Q[:count].copy()
        if status != kernels.FALLBACK:
            code = "joint_limits" if status == kernels.JOINT_LIMITS else "unreachable"
            raise IKError(code, _detail(code, SINGULARITY_TOL_DEG, math.nan))
    sols = solve_all(model, T, tool)
    if sols.shape[0] == 0:
        targets, lever, _ = _targets_W(T, tool)
        exists = _all_rows(model, targets, lever, False)[3]
        code = "joint_limits" if exists else "unreachable"
        raise IKError(code, _detail(code, SINGULARITY_TOL_DEG, math.nan))
    return sols


# ---------------------------------------------------------------------------- candidates


def _targets_W(
    base_T_tool: ArrayLike, tool: ArrayLike | None
) -> tuple[NDArray[np.float64], float, tuple[int, ...]]:
    """Desired TCP frames (..., 4, 4) -> {W} targets (m, 4, 4), tool lever (mm), batch shape."""
    T = np.asarray(base_T_tool, dtype=float)
    if T.shape[-2:] != (4, 4):
        raise ValueError(f"poses must be 4x4 homogeneous matrices, got shape {T.shape}")
    batch = T.shape[:-2]
    T = T.reshape(-1, 4, 4)
    if tool is None:
        return T, 0.0, batch
    tool_m = np.asarray(tool, dtype=float)
    if tool_m.shape != (4, 4):
        raise ValueError("tool must be one 4x4 W_T_T")
    return T @ invert(tool_m), float(np.linalg.norm(tool_m[:3, 3])), batch


@dataclass
class _Candidates:
    """IK branches per target: theta (m, k, n) rad (NaN = none); for spherical-wrist
    robots the elbow (m, k) and shoulder (m,) singularity measures."""

    theta: NDArray
    elbow: NDArray | None
    shoulder: NDArray | None


def _candidates(
    model: KinematicModel, targets: NDArray, lever: float, seed_deg: NDArray | None
) -> _Candidates:
    """Closed-form branches (unpolished) or, without a spherical wrist, DLS solutions."""
    P = _structure(model)
    if P is None:
        if seed_deg is None:
            return _Candidates(_numerical_all(model, targets, lever), None, None)
        return _Candidates(_numerical_seeded(model, targets, lever, seed_deg), None, None)
    th, elbow, shoulder = _analytic(P, targets)
    return _Candidates(th, elbow, shoulder)


def _polish(
    model: KinematicModel, theta: NDArray, targets: NDArray, lever: float
) -> tuple[NDArray, NDArray[np.bool_]]:
    """Refine candidate rows (m, n) where needed; returns theta and the accepted mask.

    Rows with NaN stay NaN and are not accepted."""
    out = np.full_like(theta, np.nan)
    ok = np.all(np.isfinite(theta), axis=1)
    good = np.zeros(theta.shape[0], dtype=bool)
    if np.any(ok):
        idx = np.flatnonzero(ok)
        th, res = _refine(model, theta[idx], targets[idx], lever, max_iter=20, damping=1e-6)
        good[idx] = res < ACCEPT_TOL_MM
        out[idx] = th
    out[~good] = np.nan
    return out, good


def _singularity_measure(
    model: KinematicModel,
    theta: NDArray,
    elbow: NDArray | None,
    shoulder: NDArray | None,
) -> NDArray:
    """Per chosen configuration (m, n rad) a number compared with sin(tol): module doc."""
    if elbow is not None and shoulder is not None:
        wrist = np.abs(np.sin(theta[:, 4]))
        return np.minimum(np.minimum(wrist, np.abs(elbow)), shoulder)
    J, _ = model._jacobian_batch(theta)
    J[:, :3, :] /= model.reach_mm
    return np.linalg.svd(J, compute_uv=False)[:, -1]


def _starts(model: KinematicModel) -> NDArray:
    """Fixed starting configurations (rad) for the numerical branch: home + Sobol."""
    from scipy.stats import qmc  # here, not at import: scipy.stats costs the cold start ~0.6 s

    s = qmc.Sobol(model.n_joints, scramble=True, seed=12345).random(_SOBOL_STARTS)
    lo, hi = model.limits_deg[:, 0], model.limits_deg[:, 1]
    return model.theta_rad(np.vstack([model.home_deg, lo + s * (hi - lo)]))


_SOBOL_STARTS = 64


def _numerical_all(model: KinematicModel, targets: NDArray, lever: float) -> NDArray:
    """Distinct solutions (mod 2 pi) from the fixed starts; (m, k, n) rad, NaN-padded."""
    starts = _starts(model)
    m, k = targets.shape[0], starts.shape[0]
    th, res = _refine(
        model,
        np.tile(starts, (m, 1)),
        np.repeat(targets, k, axis=0),
        lever,
        max_iter=200,
        damping=1e-2,
    )
    th = th.reshape(m, k, -1)
    good = (res < ACCEPT_TOL_MM).reshape(m, k)
    out = np.full_like(th, np.nan)
    for i in range(m):
        sols: list[NDArray] = []
        for t in th[i][good[i]]:
            w = np.angle(np.exp(1j * t))
            if not any(np.max(np.abs(np.angle(np.exp(1j * (w - s))))) < 1e-6 for s in sols):
                sols.append(w)
        if sols:  # no start converged: the row stays NaN (refused as unreachable)
            out[i, : len(sols)] = sols
    return out


def _numerical_seeded(
    model: KinematicModel, targets: NDArray, lever: float, seed_deg: NDArray
) -> NDArray:
    """DLS from each pose's seed; poses where it fails fall back to the multi-start set."""
    th, res = _refine(model, model.theta_rad(seed_deg), targets, lever, max_iter=200, damping=1e-2)
    out = th[:, None, :].copy()
    fail = res >= ACCEPT_TOL_MM
    out[fail] = np.nan
    if np.any(fail):
        extra = _numerical_all(model, targets[fail], lever)
        full = np.full((targets.shape[0], extra.shape[1] + 1, model.n_joints), np.nan)
        full[:, :1] = out
        full[fail, 1:] = extra
        out = full
    return out


def _all_rows(
    model: KinematicModel, targets: NDArray, lever: float, expand_turns: bool
) -> tuple[NDArray, NDArray, _Candidates, bool]:
    """Every polished solution of one target in axis degrees (k, n) inside the limits, the
    candidate index of each row, the candidates, and whether any branch exists at all."""
    cands = _candidates(model, targets, lever, None)
    exists = bool(np.any(np.all(np.isfinite(cands.theta[0]), axis=1)))
    th, _ = _polish(model, cands.theta[0], np.repeat(targets, cands.theta.shape[1], 0), lever)
    cands.theta = th[None]
    rows: list[NDArray] = []
    src: list[int] = []
    for j in np.flatnonzero(np.all(np.isfinite(th), axis=1)):
        q = model.axis_deg(th[j])
        if expand_turns:
            variants = _turn_variants(model, q)
        else:
            v = _nearest_turn(model, q, model.home_deg)
            variants = v[None] if np.all(np.isfinite(v)) else np.empty((0, model.n_joints))
        rows.extend(variants)
        src.extend([int(j)] * len(variants))
    if not rows:
        return np.empty((0, model.n_joints)), np.empty(0, dtype=int), cands, exists
    sol, idx = np.array(rows), np.array(src)
    # Branches coincide at singularities: keep the first of rows equal to 1e-7 deg.
    same = np.max(np.abs(sol[:, None, :] - sol[None, :, :]), axis=2) < 1e-7
    first = ~np.any(np.tril(same, -1), axis=1)
    sol, idx = sol[first], idx[first]
    order = np.argsort(np.linalg.norm(sol - model.home_deg, axis=1), kind="stable")
    return sol[order], idx[order], cands, exists


# ---------------------------------------------------------------------------- public API


def solve_all(
    model: KinematicModel,
    base_T_tool: ArrayLike,
    tool: ArrayLike | None = None,
    *,
    expand_turns: bool = True,
) -> NDArray[np.float64]:
    """All configurations (k, n) in axis degrees, inside the limits, reaching one pose.

    ``base_T_tool`` is the desired TCP frame (4x4, base frame, mm), ``tool`` W_T_T (None:
    the pose is of {W}). Analytic + refined for spherical-wrist robots (k <= 8 mod 360);
    every q +- 360 representative inside the limits is listed when ``expand_turns``
    (otherwise only the one nearest to home per branch). Rows are sorted by distance to
    ``model.home_deg``; k = 0 when the pose is unreachable or only reachable outside the
    limits. Singular configurations are included (at theta_5 = 0 the A4/A6 split is the
    closed form's); :func:`solve` is the function that refuses them.
    """
    targets, lever, _ = _targets_W(base_T_tool, tool)
    if targets.shape[0] != 1:
        raise ValueError("solve_all takes one pose; use solve_batch for many")
    return _all_rows(model, targets, lever, expand_turns)[0]


def solve(
    model: KinematicModel,
    base_T_tool: ArrayLike,
    tool: ArrayLike | None = None,
    *,
    seed_joints_deg: ArrayLike | None = None,
    status: int | None = None,
    turn: int | None = None,
    singularity_tol_deg: float = SINGULARITY_TOL_DEG,
) -> NDArray[np.float64]:
    """One configuration (n,) in axis degrees for one TCP pose (4x4); raises :class:`IKError`.

    Configuration choice: nearest to ``seed_joints_deg``, else KUKA ``status``/``turn``,
    else nearest to ``model.home_deg`` (module doc). Refusals: ``unreachable`` (no
    solution, or none with the requested status/turn), ``joint_limits`` (solutions exist
    only outside the limits), ``near_singularity`` (the chosen configuration is within
    ``singularity_tol_deg`` of a singularity).
    """
    T = np.asarray(base_T_tool, dtype=float)
    if T.shape != (4, 4):
        raise ValueError("solve takes one 4x4 pose; use solve_batch for many")
    if seed_joints_deg is not None or (status is None and turn is None):
        consts = _kernel_consts(model)
        if consts is not None:
            q1 = _solve_one_pieper(model, consts, T, tool, seed_joints_deg, singularity_tol_deg)
            if q1 is not None:
                return q1
        q, codes, meas = _solve_batch(model, T[None], tool, seed_joints_deg, singularity_tol_deg)
        if codes[0] is not None:
            raise IKError(codes[0], _detail(codes[0], singularity_tol_deg, meas[0]))
        return q[0]
    targets, lever, _ = _targets_W(T, tool)
    sols, src, cands, exists = _all_rows(model, targets, lever, True)
    if sols.shape[0] == 0:
        code = "joint_limits" if exists else "unreachable"
        raise IKError(code, _detail(code, singularity_tol_deg, np.nan))
    keep = [
        i
        for i, s in enumerate(sols)
        if all(
            want is None or got == want
            for want, got in zip((status, turn), kuka_status_turn(model, s), strict=True)
        )
    ]
    if not keep:
        raise IKError(
            "unreachable", f"no solution with status={status} turn={turn} inside the limits"
        )
    i = keep[0]  # rows are sorted by distance to home
    j = src[i]
    meas = _singularity_measure(
        model,
        model.theta_rad(sols[i])[None],
        None if cands.elbow is None else cands.elbow[0, j : j + 1],
        cands.shoulder,
    )[0]
    if meas < np.sin(np.radians(singularity_tol_deg)):
        raise IKError("near_singularity", _detail("near_singularity", singularity_tol_deg, meas))
    return sols[i]


_KERNEL_CACHE: weakref.WeakKeyDictionary[
    KinematicModel, tuple[NDArray[np.float64], NDArray[np.float64]] | None
] = weakref.WeakKeyDictionary()
_EYE4 = np.eye(4)
_EYE4.setflags(write=False)


def _kernel_consts(model: KinematicModel) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
    """The compiled closed form's constants ``(K, CH)`` of an exact Pieper model whose joints
    all turn about z (:func:`app.kinematics.ik_kernels.pack`), else None; built once."""
    try:
        return _KERNEL_CACHE[model]
    except KeyError:
        P = _structure(model)
        ch = model._chain
        consts = None
        if P is not None and P.exact and ch.all_z:
            consts = kernels.pack(
                pieper=P,
                limits_deg=model.limits_deg,
                scale=model._scale,
                shift=model._shift,
                chain_rot=ch.rot,
                chain_trans=ch.trans,
                tip=ch.tip,
            )
        _KERNEL_CACHE[model] = consts
        return consts


def _tool4(tool: ArrayLike | None) -> NDArray[np.float64]:
    return _EYE4 if tool is None else np.ascontiguousarray(tool, dtype=float)


def _solve_one_pieper(
    model: KinematicModel,
    consts: tuple[NDArray[np.float64], NDArray[np.float64]],
    T: NDArray,
    tool: ArrayLike | None,
    seed_joints_deg: ArrayLike | None,
    tol_deg: float,
) -> NDArray | None:
    """:func:`solve` for one pose of an exact Pieper robot, by the compiled closed form
    (:func:`app.kinematics.ik_kernels.solve_seeded`: the vectorised path's branch order,
    configuration choice and refusals; tests compare the two). Returns ``None`` when the
    chosen branch needs refinement, which the vectorised path then does; raises
    :class:`IKError` for refusals."""
    K, CH = consts
    seed = model.home_deg if seed_joints_deg is None else seed_joints_deg
    seed = np.ascontiguousarray(seed, dtype=float).reshape(6)
    sin_tol = math.sin(math.radians(tol_deg))
    status, q, meas = kernels.solve_seeded(
        K, CH, np.ascontiguousarray(T, dtype=float), _tool4(tool), seed, REFINE_TOL_MM, sin_tol
    )
    if status == kernels.FALLBACK:
        return None
    if status != kernels.OK:
        code = "joint_limits" if status == kernels.JOINT_LIMITS else "unreachable"
        raise IKError(code, _detail(code, tol_deg, math.nan))
    if meas < sin_tol:
        raise IKError("near_singularity", _detail("near_singularity", tol_deg, meas))
    return q


NEAR_MAX_MOVE_DEG = kernels.CONTINUE_MAX_MOVE_DEG
""":class:`FixedOrientationIK` continues the seed's branch only for moves up to this
(Euclidean, axis degrees): every other branch of a configuration that is not refused as
near-singular lies at least ~0.8 deg away in some axis (the singularity measures bound the
gaps between branches: elbow and wrist flips move A3 or A5 by at least twice the
singularity tolerance, a shoulder flip moves A1 by about as much), so within this move the
continued branch is the one nearest to the seed."""


class FixedOrientationIK:
    """IK for TCP frames that share one orientation and differ in position, each near a
    known configuration: the fixed point of /compensate moves the TCP by millimetres at a
    fixed orientation and re-solves the joints from the previous ones.

    :meth:`solve_near` answers exactly as ``solve(model, T, tool, seed_joints_deg=seed)``
    with ``T`` = this orientation at ``position`` (same configuration, same refusals). On
    exact Pieper rows it solves only the branch that continues the seed (theta1, elbow and
    wrist choices nearest to it) by the compiled closed form
    (:func:`app.kinematics.ik_kernels.continue_branch`), the wrist target being an affine
    function of the TCP position; it falls back to :func:`solve` whenever that cannot be
    shown to be solve's answer: the move exceeds ``NEAR_MAX_MOVE_DEG``, the branch leaves
    the joint limits or is missing, the closed form does not verify on the model's joint
    placements, or the robot has no exact Pieper rows.
    """

    def __init__(
        self,
        model: KinematicModel,
        base_T_tool: ArrayLike,
        tool: ArrayLike | None,
        *,
        singularity_tol_deg: float = SINGULARITY_TOL_DEG,
    ) -> None:
        self.model = model
        self.T = np.array(base_T_tool, dtype=float)
        if self.T.shape != (4, 4):
            raise ValueError("FixedOrientationIK takes one 4x4 pose")
        self.tool = None if tool is None else np.asarray(tool, dtype=float)
        self.tol_deg = singularity_tol_deg
        self.sin_tol = math.sin(math.radians(singularity_tol_deg))
        self._consts = _kernel_consts(model)
        if self._consts is None:
            return
        self._F = kernels.fixed_orientation(self._consts[0], self.T, _tool4(self.tool))

    @property
    def compiled(
        self,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64],
               NDArray[np.float64]] | None:  # fmt: skip
        """``(K, CH, F, T, tool)`` for :func:`app.kinematics.ik_kernels.solve_near_fixed`
        (compiled loops that re-solve this orientation themselves), or None off exact Pieper
        rows."""
        if self._consts is None:
            return None
        K, CH = self._consts
        return K, CH, self._F, self.T, _tool4(self.tool)

    def solve_near(self, position_mm: ArrayLike, seed_joints_deg: ArrayLike) -> NDArray[np.float64]:
        """Joints (6,) deg for this orientation at ``position_mm`` (3,), configuration
        nearest to ``seed_joints_deg``; raises :class:`IKError` like :func:`solve`."""
        if self._consts is not None:
            K, CH = self._consts
            status, q, meas = kernels.solve_near_fixed(
                K,
                CH,
                self._F,
                self.T,
                _tool4(self.tool),
                np.asarray(position_mm, dtype=float),
                np.asarray(seed_joints_deg, dtype=float),
                NEAR_MAX_MOVE_DEG,
                REFINE_TOL_MM,
                self.sin_tol,
            )
            if status in (kernels.UNREACHABLE, kernels.JOINT_LIMITS):
                code = "joint_limits" if status == kernels.JOINT_LIMITS else "unreachable"
                raise IKError(code, _detail(code, self.tol_deg, math.nan))
            if status == kernels.OK:
                if meas < self.sin_tol:
                    raise IKError(
                        "near_singularity", _detail("near_singularity", self.tol_deg, meas)
                    )
                return q
        T = self.T.copy()
        T[:3, 3] = position_mm
        return solve(
            self.model,
            T,
            self.tool,
            seed_joints_deg=seed_joints_deg,
            singularity_tol_deg=self.tol_deg,
        )


def solve_near(
    model: KinematicModel,
    base_T_tool: ArrayLike,
    tool: ArrayLike | None,
    joints_deg: ArrayLike,
    *,
    singularity_tol_deg: float = SINGULARITY_TOL_DEG,
) -> NDArray[np.float64]:
    """``solve(model, base_T_tool, tool, seed_joints_deg=joints_deg)`` for a pose close to
    the configuration ``joints_deg``: same answer and refusals, cheaper on exact Pieper
    rows (:class:`FixedOrientationIK`, which keeps the per-orientation work for many
    positions)."""
    T = np.asarray(base_T_tool, dtype=float)
    return FixedOrientationIK(model, T, tool, singularity_tol_deg=singularity_tol_deg).solve_near(
        T[:3, 3], joints_deg
    )


def _detail(code: str, tol_deg: float, measure: float) -> str:
    return {
        "unreachable": "no joint configuration reaches the pose",
        "joint_limits": "the pose is reachable only outside the joint limits",
        "near_singularity": f"the chosen configuration is within {tol_deg} deg of a "
        f"singularity (measure {measure:.3g} < sin({tol_deg} deg))",
    }[code]


def solve_batch(
    model: KinematicModel,
    base_T_tool: ArrayLike,
    tool: ArrayLike | None = None,
    *,
    seed_joints_deg: ArrayLike | None = None,
    singularity_tol_deg: float = SINGULARITY_TOL_DEG,
) -> tuple[NDArray[np.float64], list[str | None]]:
    """IK for poses (N, 4, 4): joints (N, n) in axis degrees (NaN rows where refused) and
    per pose the refusal code or ``None``.

    ``seed_joints_deg`` is (n,) or (N, n); without it every pose takes the configuration
    nearest to ``model.home_deg``. Vectorised: the closed form runs on the whole batch;
    only the chosen configuration of each pose is verified, refined where needed and
    checked for singularity.
    """
    consts = _kernel_consts(model)
    T = np.asarray(base_T_tool, dtype=float)
    if consts is None or T.ndim != 3:
        q_all, codes_all, _ = _solve_batch(model, T, tool, seed_joints_deg, singularity_tol_deg)
        return q_all, codes_all
    # Exact Pieper rows: the compiled closed form per pose; the poses it cannot certify
    # (their chosen branch needs refinement) take the vectorised path.
    m = T.shape[0]
    seed = seed_joints_deg if seed_joints_deg is not None else model.home_deg
    seeds = np.ascontiguousarray(np.broadcast_to(np.asarray(seed, dtype=float), (m, 6)))
    sin_tol = math.sin(math.radians(singularity_tol_deg))
    status, q, meas = kernels.solve_seeded_batch(
        consts[0], consts[1], np.ascontiguousarray(T), _tool4(tool), seeds, REFINE_TOL_MM, sin_tol
    )
    sing = (status == kernels.OK) & (meas < sin_tol)
    codes: list[str | None] = [None] * m
    for i in np.flatnonzero((status != kernels.OK) | sing):
        codes[i] = _KERNEL_CODES.get(int(status[i]), "near_singularity")
        q[i] = np.nan
    redo = np.flatnonzero(status == kernels.FALLBACK)
    if redo.size:
        q[redo], codes_redo, _ = _solve_batch(
            model, T[redo], tool, seeds[redo], singularity_tol_deg
        )
        for i, code in zip(redo, codes_redo, strict=True):
            codes[i] = code
    return q, codes


# Refusal codes of the compiled kernels' statuses (OK with a small measure: near_singularity).
_KERNEL_CODES = {kernels.UNREACHABLE: "unreachable", kernels.JOINT_LIMITS: "joint_limits"}


def _select(
    model: KinematicModel, theta: NDArray, seed: NDArray
) -> tuple[NDArray, NDArray, NDArray[np.bool_]]:
    """Per pose the branch (m,) nearest to the seed, its axis values (m, n), inside mask."""
    m = theta.shape[0]
    q_best = _nearest_turn(model, model.axis_deg(theta), seed[:, None, :])
    inside = np.all(np.isfinite(q_best), axis=2)
    dist = np.where(inside, np.sum((q_best - seed[:, None, :]) ** 2, axis=2), np.inf)
    pick = np.argmin(dist, axis=1)
    rows = np.arange(m)
    return pick, q_best[rows, pick], inside[rows, pick]


def _solve_batch(
    model: KinematicModel,
    base_T_tool: ArrayLike,
    tool: ArrayLike | None,
    seed_joints_deg: ArrayLike | None,
    singularity_tol_deg: float,
) -> tuple[NDArray, list[str | None], NDArray]:
    targets, lever, batch = _targets_W(base_T_tool, tool)
    m, n = targets.shape[0], model.n_joints
    seed_given = seed_joints_deg is not None
    seed = np.broadcast_to(
        np.asarray(seed_joints_deg if seed_given else model.home_deg, dtype=float), (m, n)
    )
    cands = _candidates(model, targets, lever, seed)
    th = cands.theta
    exists = np.any(np.all(np.isfinite(th), axis=2), axis=1)
    pick, q, ok = _select(model, th, seed)
    rows = np.arange(m)
    if cands.elbow is not None:
        # Verify (and where needed refine) only the chosen branch of each pose.
        chosen = np.where(ok[:, None], model.theta_rad(q), np.nan)
        pol, good = _polish(model, chosen, targets, lever)
        redo = ok & ~good
        if np.any(redo):
            # The chosen branch did not polish (idealised rows far from the true ones):
            # polish every branch of those poses and choose again.
            r = np.flatnonzero(redo)
            k = th.shape[1]
            full, _ = _polish(model, th[r].reshape(-1, n), np.repeat(targets[r], k, axis=0), lever)
            th = th.copy()
            th[r] = full.reshape(-1, k, n)
            pick[r], q[r], ok[r] = _select(model, th[r], seed[r])
            pol[r] = np.where(ok[r, None], model.theta_rad(q[r]), np.nan)
        q = np.where(ok[:, None], model.axis_deg(pol), np.nan)
        # Polishing moves axis values by tiny amounts: re-check the limits.
        ok &= model.within_limits(q, tol_deg=1e-7)
    meas = np.full(m, np.inf)
    if np.any(ok):
        meas[ok] = _singularity_measure(
            model,
            model.theta_rad(q[ok]),
            None if cands.elbow is None else cands.elbow[rows[ok], pick[ok]],
            None if cands.shoulder is None else cands.shoulder[ok],
        )
    sing = meas < np.sin(np.radians(singularity_tol_deg))
    codes: list[str | None] = [None] * m
    for i in range(m):
        if not ok[i]:
            codes[i] = "joint_limits" if exists[i] else "unreachable"
        elif sing[i]:
            codes[i] = "near_singularity"
    q = np.where((ok & ~sing)[:, None], q, np.nan)
    return q.reshape((*batch, n)), codes, meas
