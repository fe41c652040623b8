"""Kinematic identification from position-only measurements (Li et al. 2023, Ref. [13]: 24 DH
parameters plus base and tool), with Hayati's beta for (nearly) parallel consecutive axes.

Model (docs/design.md): per joint ``T_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i) Ry(beta_i)`` with
``theta_i = direction_i * axis_i + theta_offset_i``; the campaign base frame maps to DH frame 0
by ``base_T_0 = Trans(base_x, base_y, base_z) Rz(base_rz) Ry(base_ry) Rx(base_rx) . B_T_0``
(``B_T_0`` the robot's nominal mounting), and the measured point is the translation of the tool
W_T_T (tool_x, tool_y, tool_z in {W}). Parameters are corrections to the nominal values:
lengths in mm, angles in degrees at the interface, radians inside.

Steps: (1) the analytic identification Jacobian (each parameter moves the TCP by a translation
along, or a rotation about, one known axis of the chain) at the nominal model, scaled so that
angles count as arcs on a characteristic arm length L; (2) identifiability: a singular value
decomposition gives the rank and the columns are taken in a fixed priority order (base, tool,
then joints 1..n), each kept only if it is not in the span of those kept before (the
Gram-Schmidt residual of a QR factorisation); a dropped column is reported with the kept
parameters it merges with; (3) Levenberg-Marquardt (scipy ``least_squares``, ``method="lm"``;
``"trf"`` for robust losses) on the identified set; (4) covariance ``sigma^2 (J^T J)^-1``.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import least_squares

from app.analysis.stats import ErrorStats
from app.calibration.errors import CalibrationError
from app.kinematics.dh import DHJoint, RobotKinematics, dh_transforms, fk_dh

PARALLEL_TOL_DEG = 1.0
"""Consecutive axes whose nominal alpha is within this of 0 or 180 deg are (nearly)
parallel: their link gets Hayati's beta and loses d (standard DH is singular there)."""

RANK_TOL = 1e-7
"""A unit-normalised scaled Jacobian column whose distance to the span of the columns kept
before it is below this is not identifiable on the data (exact structural redundancies
come out at ~1e-15; the weakest genuine parameters of a 6R arm at ~1e-3)."""

_JOINT_KINDS = ("theta", "d", "a", "alpha", "beta")
_BASE = ("base_x", "base_y", "base_z", "base_rx", "base_ry", "base_rz")
_TOOL = ("tool_x", "tool_y", "tool_z")
_ANGLE_KINDS = {"theta", "alpha", "beta", "base_rx", "base_ry", "base_rz"}


def parallel_links(robot: RobotKinematics) -> list[int]:
    """1-based indices i of links whose axes i and i+1 are (nearly) parallel (Hayati beta_i)."""
    out = []
    for i, j in enumerate(robot.joints[:-1], start=1):
        al = abs(((j.alpha + 180.0) % 360.0) - 180.0)
        if al < PARALLEL_TOL_DEG or abs(al - 180.0) < PARALLEL_TOL_DEG:
            out.append(i)
    return out


def parameter_names(
    robot: RobotKinematics, include_base: bool = True, include_tool: bool = True
) -> list[str]:
    """Candidate parameters in identifiability priority order: base_x..base_rz, tool_x..tool_z,
    then per joint theta_i, d_i, a_i, alpha_i (standard DH) or theta_i, a_i, alpha_i, beta_i
    (Hayati, for nearly parallel axes i, i+1: d_i is replaced by beta_i)."""
    names: list[str] = []
    if include_base:
        names += list(_BASE)
    if include_tool:
        names += list(_TOOL)
    hayati = set(parallel_links(robot))
    for i in range(1, robot.n_joints + 1):
        kinds = ("theta", "a", "alpha", "beta") if i in hayati else ("theta", "d", "a", "alpha")
        names += [f"{k}{i}" for k in kinds]
    return names


def _split(name: str) -> tuple[str, int]:
    """'alpha3' -> ('alpha', 2); 'base_x' -> ('base_x', -1)."""
    if name in _BASE or name in _TOOL:
        return name, -1
    for k in _JOINT_KINDS:
        if name.startswith(k) and name[len(k) :].isdigit():
            return k, int(name[len(k) :]) - 1
    raise CalibrationError("not_identifiable", f"unknown parameter {name!r}", "parameters")


def _rot(axis: int, ang: NDArray[np.float64] | float) -> NDArray[np.float64]:
    c, s = np.cos(ang), np.sin(ang)
    R = np.eye(3)
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    R[i, i], R[i, j], R[j, i], R[j, j] = c, -s, s, c
    return R


class _Chain:
    """The parametrised model: nominal robot + correction vector over ``names``."""

    def __init__(self, robot: RobotKinematics, tool: NDArray[np.float64], names: Sequence[str]):
        self.robot = robot
        self.tool = np.asarray(tool, dtype=float)
        self.names = list(names)
        self.keys = [_split(n) for n in self.names]
        self.is_angle = np.array([k in _ANGLE_KINDS for k, _ in self.keys])

    def unpack(
        self, x: NDArray[np.float64]
    ) -> tuple[
        dict[str, NDArray[np.float64]], NDArray[np.float64], NDArray[np.float64], dict[str, float]
    ]:
        """Correction vector (mm, rad) -> DH arrays (mm, rad), base_T_0, tool."""
        r = self.robot
        dh = {
            "theta": np.radians(r.array("theta_offset")),
            "d": r.array("d"),
            "a": r.array("a"),
            "alpha": np.radians(r.array("alpha")),
            "beta": np.radians(r.array("beta")),
        }
        base = dict.fromkeys(_BASE, 0.0)
        tool = self.tool.copy()
        for (k, i), v in zip(self.keys, x, strict=True):
            if i >= 0:
                dh[k][i] += v
            elif k in base:
                base[k] += v
            else:
                tool[_TOOL.index(k), 3] += v
        B = np.eye(4)
        B[:3, :3] = _rot(2, base["base_rz"]) @ _rot(1, base["base_ry"]) @ _rot(0, base["base_rx"])
        B[:3, 3] = [base["base_x"], base["base_y"], base["base_z"]]
        return dh, B @ r.base_T_0, tool, base

    def positions_jacobian(
        self, x: NDArray[np.float64], joints_deg: NDArray[np.float64], with_jac: bool = True
    ) -> tuple[NDArray[np.float64], NDArray[np.float64] | None]:
        """TCP positions (n, 3) in the campaign base frame and d p / d x (n, 3, len(x)),
        x in mm and rad."""
        dh, base_T_0, tool, base = self.unpack(x)
        r = self.robot
        n = joints_deg.shape[0]
        theta = np.radians(r.array("direction") * joints_deg) + dh["theta"]
        zero = np.zeros(n)
        F = np.broadcast_to(base_T_0, (n, 4, 4)).copy()
        axes: dict[tuple[str, int], tuple] = {}
        for i in range(r.n_joints):
            # M = F_{i-1} Rz(theta) Tz(d) Tx(a); then Rx(alpha), Ry(beta).
            M = F @ dh_transforms(theta[:, i], dh["d"][i], dh["a"][i], zero, zero)
            Ma = M @ dh_transforms(zero, 0.0, 0.0, dh["alpha"][i], zero)
            if with_jac:
                axes[("theta", i)] = ("rot", F[:, :3, 2], F[:, :3, 3])
                axes[("d", i)] = ("trans", F[:, :3, 2])
                axes[("a", i)] = ("trans", M[:, :3, 0])
                axes[("alpha", i)] = ("rot", M[:, :3, 0], M[:, :3, 3])
                axes[("beta", i)] = ("rot", Ma[:, :3, 1], M[:, :3, 3])
            F = Ma @ dh_transforms(zero, 0.0, 0.0, zero, dh["beta"][i])
        p = F[:, :3, :3] @ tool[:3, 3] + F[:, :3, 3]
        if not with_jac:
            return p, None
        J = np.empty((n, 3, len(self.keys)))
        Rz = _rot(2, base["base_rz"])
        Rzy = Rz @ _rot(1, base["base_ry"])
        t_b = np.array([base["base_x"], base["base_y"], base["base_z"]])
        for c, (k, i) in enumerate(self.keys):
            if i >= 0:
                ax = axes[(k, i)]
                J[:, :, c] = ax[1] if ax[0] == "trans" else np.cross(ax[1], p - ax[2])
            elif k in _TOOL:
                J[:, :, c] = F[:, :3, _TOOL.index(k)]
            elif k in ("base_x", "base_y", "base_z"):
                J[:, :, c] = np.eye(3)[_BASE.index(k)]
            else:
                w = {
                    "base_rz": np.array([0.0, 0.0, 1.0]),
                    "base_ry": Rz[:, 1],
                    "base_rx": Rzy[:, 0],
                }[k]
                J[:, :, c] = np.cross(w, p - t_b)
        return p, J

    def robot_and_tool(self, x: NDArray[np.float64]) -> tuple[RobotKinematics, NDArray]:
        dh, base_T_0, tool, _ = self.unpack(x)
        joints = tuple(
            DHJoint(
                a=float(dh["a"][i]),
                d=float(dh["d"][i]),
                alpha=float(np.degrees(dh["alpha"][i])),
                theta_offset=float(np.degrees(dh["theta"][i])),
                direction=j.direction,
                beta=float(np.degrees(dh["beta"][i])),
            )
            for i, j in enumerate(self.robot.joints)
        )
        return RobotKinematics(joints, self.robot.joint_limits_deg, base_T_0), tool


def _scaled(J: NDArray[np.float64], chain: _Chain, L: float) -> NDArray[np.float64]:
    """(3n, k) Jacobian in scaled units: angles as arcs of length L (mm)."""
    Js = J.reshape(-1, J.shape[-1]).copy()
    Js[:, chain.is_angle] /= L
    return Js


def _arm_length(chain: _Chain, joints_deg: NDArray[np.float64]) -> float:
    """RMS distance of the nominal TCP from DH frame 0's origin: the lever arm that turns an
    angle error into a position error."""
    p, _ = chain.positions_jacobian(np.zeros(len(chain.names)), joints_deg, with_jac=False)
    return float(max(np.sqrt(np.mean(np.sum((p - chain.robot.base_T_0[:3, 3]) ** 2, 1))), 1.0))


@dataclass(frozen=True)
class Identifiability:
    """Which candidate parameters the data determine, at the nominal model."""

    identified: list[str]
    dropped: list[dict]
    condition_number: float
    """Of the column-normalised scaled Jacobian on the identified set."""
    rank: int
    jacobian_scaled: NDArray[np.float64] = field(repr=False)
    arm_length_mm: float = 1.0


def analyze_identifiability(
    robot: RobotKinematics,
    joints_deg: ArrayLike,
    tool: ArrayLike,
    *,
    parameters: Literal["auto"] | Sequence[str] = "auto",
    include_base: bool = True,
    include_tool: bool = True,
    arm_length_mm: float | None = None,
) -> Identifiability:
    """Rank analysis of the scaled identification Jacobian at the nominal model (see the module
    docstring); with an explicit ``parameters`` list, refuses dependent ones
    (``not_identifiable``) instead of dropping them."""
    q = np.asarray(joints_deg, dtype=float).reshape(-1, robot.n_joints)
    auto = isinstance(parameters, str)
    if auto and parameters != "auto":
        raise CalibrationError(
            "not_identifiable",
            f"parameters must be 'auto' or a list, got {parameters!r}",
            "parameters",
        )
    cand = parameter_names(robot, include_base, include_tool) if auto else list(parameters)
    if len(set(cand)) != len(cand):
        raise CalibrationError("not_identifiable", "parameter names repeat", "parameters")
    dropped: list[dict] = []
    if include_tool and auto:
        dropped.append(
            {
                "name": "tool_rotation",
                "reason": "TCP positions do not depend on the "
                "tool rotation (kept from the initial tool)",
            }
        )
    if auto:
        for i in parallel_links(robot):
            dropped.append(
                {
                    "name": f"d{i}",
                    "reason": f"replaced by beta{i} (Hayati): axes {i} "
                    f"and {i + 1} are parallel, standard DH is singular there",
                }
            )
    chain = _Chain(robot, np.asarray(tool, dtype=float), cand)
    L = arm_length_mm or _arm_length(chain, q)
    _, J = chain.positions_jacobian(np.zeros(len(cand)), q)
    assert J is not None  # with_jac=True
    Js = _scaled(J, chain, L)
    norms = np.linalg.norm(Js, axis=0)
    U = Js / np.where(norms > 0, norms, 1.0)
    kept: list[int] = []
    Q = np.zeros((Js.shape[0], 0))
    for c in range(len(cand)):
        v = U[:, c] - Q @ (Q.T @ U[:, c]) if norms[c] > 0 else np.zeros(Js.shape[0])
        v = v - Q @ (Q.T @ v)  # re-orthogonalise: keeps the residual at rounding level
        if np.linalg.norm(v) > RANK_TOL:
            kept.append(c)
            Q = np.column_stack([Q, v / np.linalg.norm(v)])
            continue
        coef, *_ = np.linalg.lstsq(U[:, kept], U[:, c], rcond=None) if kept else (np.zeros(0),)
        big = (
            [
                cand[kept[j]]
                for j in np.argsort(-np.abs(coef))
                if abs(coef[j]) > 0.2 * np.abs(coef).max()
            ]
            if kept
            else []
        )
        reason = f"merged with {', '.join(big)}" if big else "does not move the TCP"
        if not auto:
            raise CalibrationError(
                "not_identifiable",
                f"parameter {cand[c]} is not identifiable on these data ({reason})",
                "parameters",
            )
        dropped.append({"name": cand[c], "reason": reason})
    s = np.linalg.svd(U[:, kept], compute_uv=False) if kept else np.ones(1)
    return Identifiability(
        identified=[cand[c] for c in kept],
        dropped=dropped,
        condition_number=float(s[0] / s[-1]),
        rank=len(kept),
        jacobian_scaled=Js[:, kept],
        arm_length_mm=L,
    )


@dataclass(frozen=True)
class IdentificationResult:
    """An identified kinematic model and its diagnostics.

    ``robot`` has the identified DH (+ Hayati beta) with the same axis mapping and limits, and
    ``base_T_0`` = the identified base correction (campaign base frame -> DH frame 0);
    ``tool`` is the identified W_T_T (rotation kept from the initial tool). ``values``/``std``
    are corrections and 1-sigma per identified parameter (mm or deg). Residuals are
    ``|measured - predicted|`` statistics {"mean", "max", "rms"} in mm.
    """

    robot: RobotKinematics
    base_T_0: NDArray[np.float64]
    tool: NDArray[np.float64]
    identified: list[str]
    dropped: list[dict]
    values: dict[str, float]
    std: dict[str, float]
    condition_number: float
    n_points: int
    iterations: int
    seconds: float
    residual_before: dict
    residual_after: dict
    covariance: NDArray[np.float64] = field(repr=False, default_factory=lambda: np.zeros((0, 0)))
    """Of the identified corrections in mm and rad (order of ``identified``)."""
    sigma_mm: float = float("nan")
    """The noise sigma used for the covariance (given or estimated from the residuals)."""

    def predict(self, joints_deg: ArrayLike) -> NDArray[np.float64]:
        """TCP positions (n, 3) the identified model predicts, in the campaign base frame."""
        q = np.asarray(joints_deg, dtype=float)
        return fk_dh(self.robot, q, self.tool)[..., :3, 3]


def _stats(r: NDArray[np.float64]) -> dict:
    d = np.linalg.norm(r.reshape(-1, 3), axis=1)
    return ErrorStats.of(d).plain("mean", "max", "rms")


def identify(
    robot: RobotKinematics,
    joints_deg: ArrayLike,
    measured_base_mm: ArrayLike,
    tool: ArrayLike,
    *,
    parameters: Literal["auto"] | Sequence[str] = "auto",
    include_base: bool = True,
    include_tool: bool = True,
    loss: Literal["linear", "soft_l1", "huber"] = "linear",
    noise_sigma_mm: float | None = None,
    f_scale_mm: float = 0.1,
    max_nfev: int = 200,
) -> IdentificationResult:
    """Identify DH corrections, base and tool translation from TCP positions.

    ``joints_deg`` (n, 6) axis values, ``measured_base_mm`` (n, 3) measured TCP positions in
    the campaign base frame, ``tool`` the initial W_T_T (4x4). ``loss`` other than "linear"
    uses scipy's trust-region-reflective solver with that robust loss (``f_scale_mm`` the
    inlier scale). The covariance is ``sigma^2 (J^T J)^-1`` with sigma = ``noise_sigma_mm``
    or, if None, the residual estimate ``sqrt(SSR / (3n - k))`` (robust losses: 1.4826 x the
    median absolute residual, which outliers do not inflate; the Jacobian is the plain one, so
    the covariance is that of a fit to the inliers).

    ``include_base=False`` trusts the campaign base frame (then d1 and theta1 become
    identifiable); ``include_tool=False`` trusts the tool translation.
    """
    t0 = time.perf_counter()
    q = np.asarray(joints_deg, dtype=float).reshape(-1, robot.n_joints)
    meas = np.asarray(measured_base_mm, dtype=float).reshape(-1, 3)
    if q.shape[0] != meas.shape[0]:
        raise CalibrationError(
            "degenerate",
            f"{q.shape[0]} configurations but {meas.shape[0]} measured points",
            "measured",
        )
    tool0 = np.asarray(tool, dtype=float)
    ident = analyze_identifiability(
        robot, q, tool0, parameters=parameters, include_base=include_base, include_tool=include_tool
    )
    names = ident.identified
    k = len(names)
    if 3 * q.shape[0] <= k:
        raise CalibrationError(
            "not_identifiable",
            f"{q.shape[0]} points give {3 * q.shape[0]} equations for {k} parameters",
            "measured",
        )
    chain = _Chain(robot, tool0, names)
    L = ident.arm_length_mm
    scale = np.where(chain.is_angle, 1.0 / L, 1.0)  # x (mm, rad) = scale * z (scaled, mm)

    def fun(z: NDArray[np.float64]) -> NDArray[np.float64]:
        p, _ = chain.positions_jacobian(scale * z, q, with_jac=False)
        return (p - meas).reshape(-1)

    def jac(z: NDArray[np.float64]) -> NDArray[np.float64]:
        _, J = chain.positions_jacobian(scale * z, q)
        assert J is not None  # with_jac=True
        return J.reshape(-1, k) * scale

    r0 = fun(np.zeros(k))
    if loss == "linear":
        sol = least_squares(
            fun,
            np.zeros(k),
            jac=jac,
            method="lm",
            xtol=1e-15,
            ftol=1e-15,
            gtol=1e-15,
            max_nfev=max_nfev,
        )
    else:
        sol = least_squares(
            fun,
            np.zeros(k),
            jac=jac,
            method="trf",
            loss=loss,
            f_scale=f_scale_mm,
            xtol=1e-15,
            ftol=1e-15,
            gtol=1e-15,
            max_nfev=max_nfev,
        )
    # "lm" stops on max_nfev (status 0) also when it sits at the optimum to rounding level;
    # only a gradient that is still large means no convergence.
    Jz = jac(sol.x)
    grad = np.abs(Jz.T @ sol.fun).max() / max(
        np.linalg.norm(Jz, axis=0).max() * np.linalg.norm(r0), 1e-300
    )
    if sol.status <= 0 and grad > 1e-8:
        raise CalibrationError(
            "not_converged", f"least squares stopped after {sol.nfev} evaluations: {sol.message}"
        )
    x = scale * sol.x
    dof = 3 * q.shape[0] - k
    if noise_sigma_mm is not None:
        sigma = float(noise_sigma_mm)
    elif loss == "linear":
        sigma = float(np.sqrt(np.sum(sol.fun**2) / dof))
    else:  # robust fits expect outliers: scale from the median absolute residual
        sigma = float(1.4826 * np.median(np.abs(sol.fun)))
    cov_z = sigma**2 * np.linalg.pinv(Jz.T @ Jz)
    cov = cov_z * np.outer(scale, scale)
    to_iface = np.where(chain.is_angle, np.degrees(1.0), 1.0)
    s = np.linalg.svd(Jz / np.linalg.norm(Jz, axis=0), compute_uv=False)
    rob, tool_id = chain.robot_and_tool(x)
    return IdentificationResult(
        robot=rob,
        base_T_0=rob.base_T_0,
        tool=tool_id,
        identified=names,
        dropped=ident.dropped,
        values={n: float(v * f) for n, v, f in zip(names, x, to_iface, strict=True)},
        std={n: float(np.sqrt(cov[i, i]) * to_iface[i]) for i, n in enumerate(names)},
        condition_number=float(s[0] / s[-1]),
        n_points=q.shape[0],
        iterations=int(sol.nfev),
        seconds=time.perf_counter() - t0,
        residual_before=_stats(r0),
        residual_after=_stats(sol.fun),
        covariance=cov,
        sigma_mm=sigma,
    )


def tcp_jacobian(
    robot: RobotKinematics,
    tool: ArrayLike,
    names: Sequence[str],
    values: Sequence[float],
    joints_deg: ArrayLike,
) -> NDArray[np.float64]:
    """d p / d x (m, 3, k) of the TCP position (campaign base frame, mm) at joints (m, 6) deg
    with respect to the identified corrections ``names`` (mm and rad, the units of
    :attr:`IdentificationResult.covariance`), evaluated at the identified ``values`` (mm or
    deg, as :attr:`IdentificationResult.values`) of the nominal ``robot``/``tool``: what
    propagates the identification covariance to a predicted position, ``J C J^T``."""
    chain = _Chain(robot, np.asarray(tool, dtype=float), names)
    x = np.array(values, dtype=float)
    x[chain.is_angle] = np.radians(x[chain.is_angle])
    q = np.atleast_2d(np.asarray(joints_deg, dtype=float))
    _, J = chain.positions_jacobian(x, q)
    assert J is not None
    return J
