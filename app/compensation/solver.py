"""The compensation solver: desired TCP frame in, frame to command out, in the caller's arm
configuration (pure numerics: no database, no web).

Conventions (docs/design.md): lengths mm, angles deg at the interface, poses
``[x, y, z, a, b, c]`` with KUKA A, B, C = intrinsic Z-Y'-X'', every frame in the robot base
frame. A model predicts the positioning error ``e(q) = p_measured - p_nominal`` of its tool
``Tm`` (the W_T_T its campaigns were measured with; a region's own tool for the regional
model).

For a desired frame ``TD`` (of the controller's default tool ``T0``, position ``p``):

1. **Route**: the model's ``route(TD)`` picks what answers (one route for the whole
   workspace, or the region nearest by orientation); none is ``outside_region``.
2. **Configuration** (the arm branch the robot will move in), :func:`initial_joints`: the
   request's ``joints_hint`` (the branch nearest it), else its ``status``/``turn`` (KUKA S/T,
   840D STAT/TU), else the branch whose joints lie nearest the route's training joints in
   scaled joint space, for every model kind (an xyz-input model predicts the same error in
   every branch, so its own input cannot choose): no branch within the training data is
   ``extrapolation``, two within is ``ambiguous_configuration`` (the detail names them; the
   caller must send a hint). Never "nearest home".
3. **Fixed point** ``c + e(q(c)) = p``: ``c_0 = p``, ``q_k`` the IK of ``c_k`` at TD's
   orientation continuing the configuration of step 2, ``c_{k+1} = p - e(q_k, c_k)``, until
   ``|c_{k+1} - c_k| < TOL_MM`` (its residual is that step times the model's contraction,
   smaller still); answer ``c_{k+1}`` with the joints ``q(c_{k+1})``. Models whose input is
   the nominal xyz iterate without IK (the error depends on ``c`` alone); joint-space
   kriging, kinematic and hybrid (one kriging residual) models run the loop in one compiled
   call (:func:`app.compensation.kernels.fixed_point_joints`, tested equal to the Python
   loop).
4. **Guards**: the answer's configuration must be one the route's training samples contain
   (``configuration_not_trained``), its joints within the model's data (``extrapolation``,
   the model's own distance and threshold) and the correction ``c - p`` within the model's
   limit (``correction_limit``).
5. **Step 5** (Li et al. 2023, Sec. 2.3): the frame sent is ``TD' . Tm^-1 . T0``, the
   identity change when ``Tm = T0``.

The answer names the joints and the KUKA S/T it was solved in, so the caller can command
exactly that branch. :func:`solve_batch` runs the same steps vectorised over many poses, each
with its own configuration hint. Every path that answers a compensation reaches this module
through the engine (:mod:`app.services.engine`).
"""

from __future__ import annotations

import contextlib
import gc
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from app.compensation import kernels as comp_kernels
from app.compensation.base import Compensator, ErrorModel, RoutingError
from app.compensation.hints import NO_HINT, Hint
from app.compensation.uncertainty import Tolerance, bound95
from app.kinematics import ik_kernels, poses
from app.kinematics.ik import (
    NEAR_MAX_MOVE_DEG,
    REFINE_TOL_MM,
    FixedOrientationIK,
    IKError,
    kuka_status_turn_batch,
    solve,
    solve_branches,
)
from app.kinematics.ik import solve_batch as ik_solve_batch
from app.kinematics.model import KinematicModel

TOL_MM = 1e-4
MAX_ITER = 30
ACCEPT_MM = 0.01
"""Largest residual |c + e(q(c)) - p| (mm) of the best iterate answered when the fixed point
did not converge to TOL_MM in MAX_ITER iterations (reported as ``fixed_point_residual_mm``)."""
MIN_DAMPING = 0.125
"""Smallest step factor of the damped fixed point (:func:`_fixed_point`)."""


class RefusalError(Exception):
    """A compensation the solver will not answer: ``code`` is one of the stable refusal codes
    (docs/design.md), ``detail`` says why in words."""

    def __init__(self, code: str, detail: str) -> None:
        super().__init__(f"{code}: {detail}")
        self.code = code
        self.detail = detail


# ---------------------------------------------------------------------------- configurations


@dataclass(frozen=True, eq=False)
class TrainedConfigurations:
    """The arm configurations a route's model was trained in, from its training joints.

    ``statuses``: the KUKA S values of the training samples (a configuration outside them is
    ``configuration_not_trained``). The branch choice of a request without a hint measures
    joints in scaled joint space: each axis in units of its range, ``q_j * scale_j`` with
    ``scale_j = 360 / (hi_j - lo_j)`` (so a distance reads as degrees of a +-180 deg axis and
    a long A6 does not outweigh A5); a branch lies within the data when a training sample is
    within ``threshold`` = the model's ``extrapolation_factor`` times the largest
    nearest-neighbour spacing of the training joints in that space.
    """

    statuses: frozenset[int]
    scale: NDArray[np.float64]
    XT: NDArray[np.float64]
    """(6, n) scaled training joints, one sample per column (the compiled scans)."""
    lo: NDArray[np.float64]
    hi: NDArray[np.float64]
    """(6,) scaled bounding box of the training joints."""
    ref_deg: NDArray[np.float64]
    """(6,) mid-range of the training joints per axis (deg): each branch's turn choice."""
    threshold: float

    @classmethod
    def build(
        cls, kin: KinematicModel, train_joints: NDArray[np.float64], factor: float
    ) -> TrainedConfigurations:
        """From the training joints (n, 6) deg; an empty (or NaN) array gives no statuses
        (every answer is then ``configuration_not_trained``)."""
        q = np.asarray(train_joints, dtype=float).reshape(-1, 6)
        q = q[np.all(np.isfinite(q), axis=1)]
        limits = kin.limits_deg
        span = np.maximum(limits[:, 1] - limits[:, 0], 1e-9)
        scale = 360.0 / span
        if len(q) == 0:
            empty = np.zeros((6, 0))
            return cls(frozenset(), scale, empty, np.zeros(6), np.zeros(6), np.zeros(6), 0.0)
        X = q * scale
        statuses, _ = kuka_status_turn_batch(kin, q) if kin.robot is not None else (None, None)
        spacing = 0.0
        if len(X) > 1:
            d, _ = cKDTree(X).query(X, k=2)
            spacing = float(d[:, 1].max())
        return cls(
            statuses=frozenset() if statuses is None else frozenset(int(s) for s in statuses),
            scale=scale,
            XT=np.ascontiguousarray(X.T),
            lo=X.min(axis=0),
            hi=X.max(axis=0),
            ref_deg=0.5 * (q.min(axis=0) + q.max(axis=0)),
            threshold=float(factor * spacing),
        )

    def distances(self, Q: NDArray[np.float64]) -> NDArray[np.float64]:
        """Scaled distance (k,) of each configuration (k, 6) deg to its nearest sample."""
        if self.XT.shape[1] == 0:
            return np.full(len(Q), np.inf)
        X = np.ascontiguousarray(np.asarray(Q, dtype=float).reshape(-1, 6) * self.scale)
        return comp_kernels.nearest_distance(self.XT, X)


# ---------------------------------------------------------------------------- the plan


@dataclass(frozen=True, eq=False)
class SolverRoute:
    """What answers the frames routed to it: the model's tool ``Tm`` (4x4, W_T_T), the Step 5
    tool change ``Tm^-1 . T0`` (None when Tm = T0), the error model and its guards."""

    region: str | None
    Tm: NDArray[np.float64]
    tool_change: NDArray[np.float64] | None
    tool_change_pose: dict[str, float] | None
    model: ErrorModel
    threshold: float
    reads_joints: bool
    """False for models whose input is the nominal xyz: the error depends on ``c`` alone."""
    configs: TrainedConfigurations
    orientation: ErrorModel | None = None
    """A 6-DoF model's orientation predictor (omega deg, rotvec, base frame); None: the route
    corrects position only (the full-pose fixed point, :func:`solve_one_pose`, otherwise)."""


def _tool_change(Tm: NDArray[np.float64], T0: NDArray[np.float64]) -> NDArray[np.float64] | None:
    """Li et al. 2023, Step 5: command TD' . Tm^-1 . T0; None when the model's tool is the
    default."""
    return None if np.allclose(Tm, T0, atol=1e-12) else poses.invert(Tm) @ T0


def _pose_out(T: NDArray[np.float64]) -> dict[str, float]:
    return dict(zip("xyzabc", poses.matrix_to_pose(T).tolist(), strict=True))


@dataclass(eq=False)
class Plan:
    """Everything the solver needs for one (robot, model): the controller's kinematics, its
    default tool T0 (4x4), the model's routes and the correction limit (mm; None: none)."""

    kin: KinematicModel
    T0: NDArray[np.float64]
    model: Compensator
    routes: tuple[SolverRoute, ...]
    model_id: int
    correction_limit_mm: float | None
    _ST: NDArray[np.float64] | None = field(default=None, repr=False)
    orientation_limit_deg: float | None = None
    """Largest accepted |orientation correction| (deg) of a 6-DoF model; None: none."""
    orientation_axis: NDArray[np.float64] | None = None
    """A 6-DoF model in ``axis`` mode: the tool's working axis (unit vector, tool frame) whose
    direction is corrected, the rotation about it kept as requested; None: the whole rotation."""

    @property
    def six_dof(self) -> bool:
        """True when the routes correct orientation too (a 6-DoF model)."""
        return any(r.orientation is not None for r in self.routes)

    @classmethod
    def build(
        cls,
        *,
        kin: KinematicModel,
        T0: NDArray[np.float64],
        model: Compensator,
        campaign_tool_T: NDArray[np.float64],
        model_id: int,
        correction_limit_mm: float | None,
    ) -> Plan:
        """The plan of a fitted model: ``campaign_tool_T`` is the tool of the model's
        campaigns, used by routes that name no tool of their own."""
        routes = []
        for r in model.routes():
            Tm = np.asarray(campaign_tool_T if r.tool_T is None else r.tool_T, dtype=float)
            change = _tool_change(Tm, T0)
            m = r.model
            routes.append(
                SolverRoute(
                    region=r.region,
                    Tm=Tm,
                    tool_change=change,
                    tool_change_pose=None if change is None else _pose_out(change),
                    model=m,
                    threshold=m.extrapolation_threshold,
                    reads_joints=m.input_space != "xyz",
                    configs=TrainedConfigurations.build(
                        kin, m.train_joints, float(m.params.get("extrapolation_factor", 2.0))
                    ),
                    orientation=getattr(r, "orientation_model", None),
                )
            )
        robot = kin.robot
        ST = None if robot is None else ik_kernels.status_turn_consts(robot)
        ori_limit = getattr(model, "orientation_limit_deg", None)
        axis = (
            np.asarray(getattr(model, "orientation_axis"), dtype=np.float64)  # noqa: B009
            if getattr(model, "orientation_mode", "full") == "axis"
            else None
        )
        return cls(kin, np.asarray(T0, dtype=float), model, tuple(routes), model_id,
                   correction_limit_mm, ST,
                   None if ori_limit is None else float(ori_limit), axis)  # fmt: skip

    def route(self, TD: NDArray[np.float64]) -> SolverRoute:
        """Step 3: the route answering desired frame TD (4x4); RefusalError outside_region."""
        if len(self.routes) == 1:
            return self.routes[0]
        try:
            return self.routes[self.model.route(TD)]
        except RoutingError as exc:
            raise RefusalError("outside_region", exc.detail) from None

    def status_turn(self, q: NDArray[np.float64]) -> tuple[int, int]:
        """KUKA S and T of joints q (6,) deg (compiled; tested against kuka_status_turn)."""
        if self._ST is None:
            raise ValueError("KUKA status bits are defined for DH robots only")
        s, t = ik_kernels.status_turn(self._ST, np.ascontiguousarray(q, dtype=float))
        return int(s), int(t)


# ---------------------------------------------------------------------------- refusals


def _ik_refusal(exc: IKError) -> RefusalError:
    return RefusalError("unreachable" if exc.code == "joint_limits" else exc.code, str(exc))


def _extrapolation(dist: float, threshold: float) -> RefusalError:
    return RefusalError(
        "extrapolation",
        f"configuration is {dist:.3g} from the nearest training "
        f"point (threshold {threshold:.3g}"
        f" in the model's input space)",
    )


def _limit(norm_mm: float, limit: float) -> RefusalError:
    return RefusalError(
        "correction_limit",
        f"correction {norm_mm:.3f} mm exceeds the model's limit {limit:.3f} mm",
    )


def _uncertain(bound: float, tol: float) -> RefusalError:
    b = "unknown" if not math.isfinite(bound) else f"{bound:.4f} mm"
    return RefusalError(
        "uncertain",
        f"the answer's 95 % error bound {b} exceeds the tolerance {tol:.4f} mm",
    )


def _uncertainty_fields(std: NDArray[np.float64], bound: float) -> dict[str, Any]:
    """The answer's ``predicted_error_std`` (mm, per axis) and ``bound_95_mm`` (mm; None
    when the model has no finite uncertainty)."""
    return {
        "predicted_error_std": std.tolist() if np.all(np.isfinite(std)) else None,
        "bound_95_mm": float(bound) if math.isfinite(bound) else None,
    }


def answer_uncertainty(
    rt: SolverRoute, q: NDArray[np.float64], c: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Per-axis std (m, 3) mm and 95 % bound (m,) mm of the error left at the answers'
    joints q (m, 6) and commands c (m, 3): the route model's covariance at the answer (the
    fixed point's last configuration, where the remaining error is e_true - e)."""
    cov = np.asarray(rt.model.predict_cov(q, c), dtype=float).reshape(-1, 3, 3)
    std = np.sqrt(np.clip(np.diagonal(cov, axis1=1, axis2=2), 0.0, None))
    return std, bound95(cov)


def _late_refusal(
    limit: float | None,
    norm: float,
    tol: float | None,
    bound: NDArray[np.float64] | None,
    k: int,
) -> RefusalError | None:
    """A batch row's correction_limit, then uncertain, refusal (None: neither)."""
    if limit is not None and norm > limit:
        return _limit(norm, limit)
    if bound is not None and tol is not None and not bound[k] <= tol:
        return _uncertain(float(bound[k]), tol)
    return None


def _pose_late_refusal(
    olimit: float | None,
    angle: float,
    tol: float | None,
    bound: NDArray[np.float64] | None,
    k: int,
) -> RefusalError | None:
    """A 6-DoF batch row's orientation_limit, then uncertain, refusal (None: neither)."""
    if olimit is not None and angle > olimit:
        return _orientation_refusal(angle, olimit)
    return _late_refusal(None, 0.0, tol, bound, k)


def _late_refusals(
    limit: float | None,
    norms: NDArray[np.float64],
    tol: float | None,
    bound: NDArray[np.float64] | None,
) -> list[RefusalError | None]:
    """Per batch row its correction_limit, then uncertain, refusal (None: neither), found
    vectorised (the per-row loop only reads them)."""
    out: list[RefusalError | None] = [None] * len(norms)
    if limit is not None:
        for k in np.flatnonzero(norms > limit).tolist():
            out[k] = _limit(float(norms[k]), limit)
    if bound is not None and tol is not None:
        for k in np.flatnonzero(~(bound <= tol)).tolist():
            if out[k] is None:
                out[k] = _uncertain(float(bound[k]), tol)
    return out


def _uncertainty_rows(
    std: NDArray[np.float64] | None, bound: NDArray[np.float64] | None, n: int
) -> list[dict[str, Any]]:
    """Per batch row its uncertainty fields ({} when they were not computed)."""
    if std is None or bound is None:
        empty: dict[str, Any] = {}
        return [empty] * n
    return [_uncertainty_fields(std[k], float(bound[k])) for k in range(n)]


def _uncertainty_row(
    std: NDArray[np.float64] | None, bound: NDArray[np.float64] | None, k: int
) -> dict[str, Any]:
    """Row k's uncertainty fields, or nothing when they were not computed."""
    if std is None or bound is None:
        return {}
    return _uncertainty_fields(std[k], float(bound[k]))


def _not_converged(step: float) -> RefusalError:
    return RefusalError(
        "not_converged",
        f"fixed point did not converge in {MAX_ITER} iterations (last step {step:.2e} mm)",
    )


def _branch_names(plan: Plan, Q: NDArray[np.float64]) -> str:
    names = []
    for q in Q:
        s, t = plan.status_turn(q)
        names.append(f"S={s} T={t} ({', '.join(f'{v:.1f}' for v in q)} deg)")
    return "; ".join(names)


def _untrained(plan: Plan, rt: SolverRoute, status: int, turn: int) -> RefusalError:
    trained = sorted(rt.configs.statuses)
    if not trained:
        return RefusalError(
            "configuration_not_trained",
            "the model records no training configurations (trained before they were kept): "
            "retrain it",
        )
    return RefusalError(
        "configuration_not_trained",
        f"configuration S={status} T={turn} is not one the model was trained in "
        f"(training S: {trained}); send joints_hint or status/turn of a trained configuration",
    )


def _no_branch(
    plan: Plan, rt: SolverRoute, TD: NDArray[np.float64], Q: NDArray[np.float64]
) -> RefusalError:
    """No branch within the data: the nearest branch's own refusal when it has one (a pose
    at a singularity is ``near_singularity`` whatever the data), else ``extrapolation``."""
    d = rt.configs.distances(Q)
    i = int(np.argmin(d))
    try:
        solve(plan.kin, TD, rt.Tm, seed_joints_deg=Q[i])
    except IKError as exc:
        return _ik_refusal(exc)
    return RefusalError(
        "extrapolation",
        f"no configuration branch lies within the model's training data: the nearest, "
        f"{_branch_names(plan, Q[i : i + 1])}, is {d[i]:.3g} from the nearest training "
        f"configuration (threshold {rt.configs.threshold:.3g}, scaled joint space)",
    )


def _ambiguous(plan: Plan, Q: NDArray[np.float64]) -> RefusalError:
    return RefusalError(
        "ambiguous_configuration",
        f"{len(Q)} configuration branches lie within the model's training data: "
        f"{_branch_names(plan, Q)}; send joints_hint or status/turn to choose one",
    )


# ---------------------------------------------------------------------------- configuration


def _choose_branch(plan: Plan, rt: SolverRoute, TD: NDArray[np.float64]) -> NDArray[np.float64]:
    """The branch of TD nearest the route's training joints (no hint), or a RefusalError."""
    cfg = rt.configs
    consts = _kernel_consts(plan.kin)
    if consts is not None and cfg.XT.shape[1] > 0:
        status, pick, Q, inside, count = comp_kernels.choose_branch(
            consts[0], consts[1], np.ascontiguousarray(TD), np.ascontiguousarray(rt.Tm),
            cfg.ref_deg, cfg.XT, cfg.scale, cfg.lo, cfg.hi, cfg.threshold, REFINE_TOL_MM,
        )  # fmt: skip
        if status == comp_kernels.CB_ONE:
            return Q[pick].copy()
        if status == comp_kernels.CB_NONE:
            raise _no_branch(plan, rt, TD, Q[:count])
        if status == comp_kernels.CB_AMBIGUOUS:
            raise _ambiguous(plan, Q[:count][inside[:count]])
        if status in (comp_kernels.CB_UNREACHABLE, comp_kernels.CB_JOINT_LIMITS):
            code = "joint_limits" if status == comp_kernels.CB_JOINT_LIMITS else "unreachable"
            raise _ik_refusal(IKError(code, _IK_DETAILS[code]))
    # the general path: every branch, distances by the same measure
    try:
        Q = solve_branches(plan.kin, TD, rt.Tm, cfg.ref_deg)
    except IKError as exc:
        raise _ik_refusal(exc) from None
    d = cfg.distances(Q)
    within = np.flatnonzero(d <= cfg.threshold)
    if within.size == 0:
        raise _no_branch(plan, rt, TD, Q)
    if within.size > 1:
        raise _ambiguous(plan, Q[within])
    return Q[int(within[0])]


def _kernel_consts(kin: KinematicModel) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
    from app.kinematics.ik import _kernel_consts as consts

    return consts(kin)


def initial_joints(
    plan: Plan, rt: SolverRoute, TD: NDArray[np.float64], hint: Hint = NO_HINT
) -> NDArray[np.float64]:
    """Joints (6,) deg of the desired frame TD (4x4) in the caller's configuration (module
    doc, step 2); raises RefusalError."""
    try:
        kind = hint.kind
        if kind == "joints":
            return solve(plan.kin, TD, rt.Tm, seed_joints_deg=hint.joints)
        if kind == "status_turn":
            return solve(plan.kin, TD, rt.Tm, status=hint.status, turn=hint.turn)
        # the chosen branch, through solve seeded with it: its refusals (near_singularity)
        return solve(plan.kin, TD, rt.Tm, seed_joints_deg=_choose_branch(plan, rt, TD))
    except IKError as exc:
        raise _ik_refusal(exc) from None


# ---------------------------------------------------------------------------- pose helpers


def pose_matrix(pose: Sequence[float]) -> NDArray[np.float64]:
    """``poses.pose_to_matrix`` for one pose in plain floats (KUKA A, B, C = Z-Y'-X'')."""
    x, y, z, a, b, c = (float(v) for v in pose[:6])
    a, b, c = math.radians(a), math.radians(b), math.radians(c)
    ca, sa, cb, sb = math.cos(a), math.sin(a), math.cos(b), math.sin(b)
    cc, sc = math.cos(c), math.sin(c)
    return np.array(
        [
            [ca * cb, ca * sb * sc - sa * cc, ca * sb * cc + sa * sc, x],
            [sa * cb, sa * sb * sc + ca * cc, sa * sb * cc - ca * sc, y],
            [-sb, cb * sc, cb * cc, z],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def abc_near(R: NDArray[np.float64], ref_abc: Sequence[float]) -> list[float]:
    """``poses.abc_from_matrix(R, ref)`` for one rotation in plain floats: the equivalent
    A, B, C triple nearest to ``ref_abc``; gimbal-locked matrices go to the library."""
    r = R.tolist()
    cb = math.hypot(r[0][0], r[1][0])
    if cb < 1e-6:  # near B = +-90 deg: the library's careful split
        return poses.abc_from_matrix(R, ref_abc).tolist()
    a = math.degrees(math.atan2(r[1][0], r[0][0]))
    b = math.degrees(math.atan2(-r[2][0], cb))
    c = math.degrees(math.atan2(r[2][1], r[2][2]))
    ra, rb, rc = (float(v) for v in ref_abc)
    best, best_d = None, math.inf
    for cand in ((a, b, c), (a + 180.0, 180.0 - b, c + 180.0)):
        w = (
            poses.wrap_near(cand[0], ra),
            poses.wrap_near(cand[1], rb),
            poses.wrap_near(cand[2], rc),
        )
        d = (w[0] - ra) ** 2 + (w[1] - rb) ** 2 + (w[2] - rc) ** 2
        if d < best_d:
            best, best_d = w, d
    assert best is not None
    return list(best)


# ---------------------------------------------------------------------------- one pose


def _fixed_point(
    rt: SolverRoute, ik: FixedOrientationIK, p: NDArray[np.float64], q: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], int, float | None]:
    """``c + e(q(c)) = p`` from ``q = q(p)``: (command c, its joints, last e, iterations, the
    residual ``|c + e - p|`` mm when the best iterate was accepted, else None); raises
    IKError or RefusalError (not_converged).

    The step is ``c <- c + lam (p - e(q(c)) - c)``: ``lam = 1`` (the plain fixed point) while
    the residual shrinks, halved (down to ``MIN_DAMPING``) at each iteration where it grew, as
    a rough or discontinuous model makes the plain iteration cycle. Without convergence in
    ``MAX_ITER`` the best iterate is answered when its residual is at most ``ACCEPT_MM``."""
    c = p
    step = math.inf
    lam, prev = 1.0, math.inf
    best: tuple[float, NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], int] | None
    best = None
    for iterations in range(1, MAX_ITER + 1):
        if iterations > 1 and rt.reads_joints:
            q = ik.solve_near(c, q)
        e = rt.model.predict_one(q, c)
        d = p - e - c
        step = math.sqrt(float(d @ d))  # the residual |c + e(q(c)) - p| of this iterate
        if best is None or step < best[0]:
            best = (step, c, q, e, iterations)
        if step < TOL_MM:
            c = p - e
            break
        if step > prev:
            lam = max(0.5 * lam, MIN_DAMPING)
        prev = step
        c = c + lam * d if lam != 1.0 else p - e
    else:
        assert best is not None
        residual, c, q, e, iterations = best
        if residual > ACCEPT_MM:
            raise _not_converged(residual)
        return c, ik.solve_near(c, q), e, iterations, residual
    # joints of the final command (the loop solved q for an earlier c)
    return c, ik.solve_near(c, q), e, iterations, None


def _fixed_point_compiled(
    rt: SolverRoute, ik: FixedOrientationIK, p: NDArray[np.float64], q: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], int, float] | None:
    """:func:`_fixed_point` and the extrapolation distance in one compiled call where the
    model and the robot allow it (a ``compiled_joint_predictor`` on exact Pieper rows); None
    otherwise or when an IK step needs the general path (which then answers or refuses)."""
    predictor = rt.model.compiled_joint_predictor()
    consts = ik.compiled
    if predictor is None or consts is None:
        return None
    status, c, q, e, iterations, _step, dist = comp_kernels.run_fixed_point(
        consts, p, q, predictor, TOL_MM, MAX_ITER, NEAR_MAX_MOVE_DEG, REFINE_TOL_MM, ik.sin_tol
    )
    if status != comp_kernels.FP_OK:  # not converged: the general loop damps or refuses
        return None
    return c, q, e, iterations, dist


def solve_one(
    plan: Plan,
    pose: Sequence[float],
    hint: Hint = NO_HINT,
    *,
    uncertainty: bool = False,
    tolerance: Tolerance | None = None,
) -> dict[str, Any]:
    """One desired pose (base frame, default tool) -> the answer dict, or raises RefusalError.

    ``uncertainty`` (or an effective ``tolerance``) adds ``predicted_error_std`` and
    ``bound_95_mm`` (:func:`answer_uncertainty`); a bound above the tolerance is refused
    (``uncertain``). Off, nothing of it is computed.

    The answer: ``pose`` (the frame to command with the default tool), ``correction``
    (c - p, mm), ``predicted_error`` (mm), ``model_id``, ``joints`` (deg), ``status`` and
    ``turn`` (KUKA S/T of those joints), ``iterations``, and ``tool_change`` (Step 5) and
    ``region`` where they apply.
    """
    TD = pose_matrix(pose)
    rt = plan.route(TD)
    if rt.orientation is not None:
        return solve_one_pose(
            plan, rt, TD, pose, hint, uncertainty=uncertainty, tolerance=tolerance
        )
    p = TD[:3, 3].copy()
    q = initial_joints(plan, rt, TD, hint)
    try:
        ik = FixedOrientationIK(plan.kin, TD, rt.Tm)  # TD's orientation at every c
        fused = _fixed_point_compiled(rt, ik, p, q)
        residual = None
        if fused is not None:
            c, q, e, iterations, dist = fused
        else:
            c, q, e, iterations, residual = _fixed_point(rt, ik, p, q)
            dist = rt.model.extrapolation_distance_one(q, c)
    except IKError as exc:
        raise _ik_refusal(exc) from None
    status, turn = plan.status_turn(q)
    if status not in rt.configs.statuses:
        raise _untrained(plan, rt, status, turn)
    if dist > rt.threshold:
        raise _extrapolation(dist, rt.threshold)
    correction = c - p
    limit = plan.correction_limit_mm
    norm = math.sqrt(float(correction @ correction))
    if limit is not None and norm > limit:
        raise _limit(norm, limit)
    extra = _uncertainty_one(rt, q, c, uncertainty, tolerance)
    if rt.tool_change is None:
        # The command is TD at c: its rotation is the request's own, so the equivalent
        # triple nearest to the request (matrix_to_pose with ref_pose) is the request's.
        xyz = c.tolist()
        abc = [float(pose[3]), float(pose[4]), float(pose[5])]
    else:
        command = TD.copy()
        command[:3, 3] = c
        command = command @ rt.tool_change  # Step 5: TD' . Tm^-1 . T0
        xyz = command[:3, 3].tolist()
        abc = abc_near(command[:3, :3], pose[3:6])
    out: dict[str, Any] = {
        "pose": dict(zip("xyzabc", (*xyz, *abc), strict=True)),
        "correction": correction.tolist(),
        "predicted_error": np.asarray(e, dtype=float).tolist(),
        "model_id": plan.model_id,
        "joints": q.tolist(),
        "status": status,
        "turn": turn,
        "iterations": iterations,
    }
    if residual is not None:
        out["fixed_point_residual_mm"] = residual
    if extra:
        out.update(extra)
    if rt.tool_change_pose is not None:
        out["tool_change"] = dict(rt.tool_change_pose)
    if rt.region is not None:
        out["region"] = rt.region
    return out


def _uncertainty_one(
    rt: SolverRoute,
    q: NDArray[np.float64],
    c: NDArray[np.float64],
    uncertainty: bool,
    tolerance: Tolerance | None,
) -> dict[str, Any] | None:
    """The answer's uncertainty fields when asked or a tolerance applies (None: neither);
    raises RefusalError ``uncertain`` when the bound exceeds the tolerance."""
    tol = None if tolerance is None else tolerance.for_region(rt.region)
    if not uncertainty and tol is None:
        return None
    std, bound = answer_uncertainty(rt, q.reshape(1, -1), c.reshape(1, 3))
    b = float(bound[0])
    if tol is not None and not b <= tol:
        raise _uncertain(b, tol)
    return _uncertainty_fields(std[0], b)


# ---------------------------------------------------------------------------- batch


_IK_DETAILS = {
    "unreachable": "no joint configuration reaches the pose",
    "joint_limits": "the pose is reachable only outside the joint limits",
}


def _ik_detail(code: str) -> str:
    """The message of the :class:`IKError` the single path would raise for ``code``."""
    return str(IKError(code, _IK_DETAILS.get(code, code)))


def _ik_code(code: str) -> str:
    return "unreachable" if code == "joint_limits" else code


@dataclass
class _Batch:
    """One route group of a batch: poses ``rows`` (indices into the batch) and their state."""

    plan: Plan
    rt: SolverRoute
    TD: NDArray[np.float64]
    """(n, 4, 4) the group's desired frames; their positions move to c during the loop."""
    p: NDArray[np.float64]
    rows: NDArray[np.int64]
    out: list[dict[str, Any] | RefusalError | None]
    uncertainty: bool = False
    tolerance: Tolerance | None = None
    alive: NDArray[np.bool_] = field(init=False)

    def uncertainty_rows(
        self, q: NDArray[np.float64], c: NDArray[np.float64]
    ) -> tuple[float | None, NDArray[np.float64] | None, NDArray[np.float64] | None]:
        """(tolerance, std (k, 3), bound (k,)) of the group's accepted answers at joints q
        (k, 6) and commands c (k, 3); (tol, None, None) when neither asked nor a tolerance."""
        tol = None if self.tolerance is None else self.tolerance.for_region(self.rt.region)
        if (not self.uncertainty and tol is None) or len(q) == 0:
            return tol, None, None
        std, bound = answer_uncertainty(self.rt, q, c)
        return tol, std, bound

    def __post_init__(self) -> None:
        self.alive = np.ones(len(self.rows), dtype=bool)

    def refuse(self, i: int, refusal: RefusalError) -> None:
        self.alive[i] = False
        self.out[int(self.rows[i])] = refusal

    def solve_rows(self, sel: NDArray[np.int64], seeds: NDArray[np.float64]) -> NDArray:
        """Seeded IK of group rows ``sel``; refused rows leave ``alive``; joints (len, 6)."""
        plan, rt = self.plan, self.rt
        qs, codes = ik_solve_batch(plan.kin, self.TD[sel], rt.Tm, seed_joints_deg=seeds)
        for k, code in enumerate(codes):
            if code is None:
                continue
            i = int(sel[k])
            if code == "near_singularity":
                # the single path's message names the measure: reproduce it exactly
                try:
                    solve(plan.kin, self.TD[i], rt.Tm, seed_joints_deg=seeds[k])
                    msg = _ik_detail("unreachable")
                except IKError as exc:
                    msg = str(exc)
                self.refuse(i, RefusalError(_ik_code(code), msg))
            else:
                self.refuse(i, RefusalError(_ik_code(code), _ik_detail(code)))
        return qs


def _initial_batch(b: _Batch, hints: Sequence[Hint]) -> NDArray[np.float64]:
    """Joints (n, 6) of the group's desired frames in each request's configuration (NaN for
    refused rows): hinted rows seeded by their joints, status/turn rows by the general path,
    rows without a hint by the compiled branch choice (:func:`initial_joints` row by row
    where it cannot decide)."""
    plan, rt = b.plan, b.rt
    n = len(b.rows)
    seeds = np.full((n, 6), np.nan)
    kinds = [hints[int(j)].kind for j in b.rows]
    free = [i for i, k in enumerate(kinds) if k == "none"]
    consts = _kernel_consts(plan.kin)
    cfg = rt.configs
    if free and consts is not None and cfg.XT.shape[1] > 0:
        sel = np.asarray(free)
        outcome, q = comp_kernels.choose_branch_batch(
            consts[0], consts[1], np.ascontiguousarray(b.TD[sel]), np.ascontiguousarray(rt.Tm),
            cfg.ref_deg, cfg.XT, cfg.scale, cfg.lo, cfg.hi, cfg.threshold, REFINE_TOL_MM,
        )  # fmt: skip
        one = outcome == comp_kernels.CB_ONE
        seeds[sel[one]] = q[one]
        free = [int(i) for i in sel[~one]]
    for i in range(n):
        hint = hints[int(b.rows[i])]
        if kinds[i] == "joints":
            seeds[i] = np.asarray(hint.joints, dtype=float)
        elif kinds[i] == "status_turn" or (kinds[i] == "none" and i in free):
            try:
                seeds[i] = initial_joints(plan, rt, b.TD[i], hint)
            except RefusalError as exc:
                b.refuse(i, exc)
    sel = np.flatnonzero(b.alive)
    q0 = np.full((n, 6), np.nan)
    if sel.size:
        q0[sel] = b.solve_rows(sel, seeds[sel])
    return q0


def _batch_fixed_point(
    b: _Batch, q: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.int64], NDArray[np.bool_], NDArray]:
    """The damped fixed point of :func:`_fixed_point` for the live rows of ``b`` from joints
    ``q`` (updated in place): (c, e, iterations, accepted best iterate, its residual mm);
    refuses the rows that neither converge nor reach ACCEPT_MM."""
    rt = b.rt
    n = len(b.rows)
    c = b.p.copy()
    e = np.zeros((n, 3))
    iters = np.zeros(n, dtype=np.int64)
    step = np.full(n, np.inf)
    active = b.alive.copy()  # not yet converged
    # the damped step and the best iterate of _fixed_point, per pose
    lam, prev = np.ones(n), np.full(n, np.inf)
    best_r, best_c, best_e = np.full(n, np.inf), c.copy(), e.copy()
    best_it = np.zeros(n, dtype=np.int64)
    for it in range(1, MAX_ITER + 1):
        sel = np.flatnonzero(active & b.alive)
        if sel.size == 0:
            break
        if it > 1 and rt.reads_joints:
            b.TD[sel, :3, 3] = c[sel]
            q[sel] = b.solve_rows(sel, q[sel])
            sel = sel[b.alive[sel]]
            if sel.size == 0:
                break
        e_new = np.asarray(rt.model.predict(q[sel], c[sel]), dtype=float).reshape(-1, 3)
        d = b.p[sel] - e_new - c[sel]
        r = np.linalg.norm(d, axis=1)
        improved = r < best_r[sel]
        better = sel[improved]
        best_r[better], best_c[better] = r[improved], c[better]
        best_e[better], best_it[better] = e_new[improved], it
        step[sel] = r
        grown = sel[r > prev[sel]]
        lam[grown] = np.maximum(0.5 * lam[grown], MIN_DAMPING)
        prev[sel] = r
        plain = (r < TOL_MM) | (lam[sel] == 1.0)
        c_new = np.where(plain[:, None], b.p[sel] - e_new, c[sel] + lam[sel, None] * d)
        c[sel], e[sel], iters[sel] = c_new, e_new, it
        active[sel[r < TOL_MM]] = False
    accepted = np.zeros(n, dtype=bool)
    for i in np.flatnonzero(active & b.alive):
        if best_r[i] <= ACCEPT_MM:  # the best iterate, as _fixed_point answers it
            c[i], e[i], iters[i], accepted[i] = best_c[i], best_e[i], best_it[i], True
        else:
            b.refuse(int(i), _not_converged(float(best_r[i])))
    return c, e, iters, accepted, best_r


def _batch_route(b: _Batch, hints: Sequence[Hint], ref_abc: NDArray[np.float64]) -> None:
    """The fixed point for the poses of one route group, vectorised; fills ``b.out``."""
    plan, rt = b.plan, b.rt
    q = _initial_batch(b, hints)
    c, e, iters, accepted, best_r = _batch_fixed_point(b, q)
    sel = np.flatnonzero(b.alive)
    if sel.size == 0:
        return
    b.TD[sel, :3, 3] = c[sel]
    q[sel] = b.solve_rows(sel, q[sel])  # joints of the final commands
    sel = sel[b.alive[sel]]
    if sel.size == 0:
        return
    status, turn = kuka_status_turn_batch(plan.kin, q[sel])
    dist = np.asarray(rt.model.extrapolation_distance(q[sel], c[sel]), dtype=float).reshape(-1)
    corr = c[sel] - b.p[sel]
    norms = np.linalg.norm(corr, axis=1)
    limit = plan.correction_limit_mm
    command = b.TD[sel] if rt.tool_change is None else b.TD[sel] @ rt.tool_change
    if rt.tool_change is None:
        abc = ref_abc[b.rows[sel]]  # the request's own rotation (see solve_one)
    else:
        abc = poses.abc_from_matrix(command[:, :3, :3], ref_abc[b.rows[sel]])
    # one conversion to Python floats per array, not per pose
    pose_rows = np.concatenate([command[:, :3, 3], abc], axis=1).tolist()
    corr_rows, e_rows, q_rows = corr.tolist(), e[sel].tolist(), q[sel].tolist()
    iter_rows, dist_rows = iters[sel].tolist(), dist.tolist()
    s_rows, t_rows = status.tolist(), turn.tolist()
    accepted_rows, residual_rows = accepted[sel].tolist(), best_r[sel].tolist()
    trained = rt.configs.statuses
    tol, u_std, u_bound = b.uncertainty_rows(q[sel], c[sel])
    late = _late_refusals(limit, norms, tol, u_bound)
    extra = _uncertainty_rows(u_std, u_bound, len(norms))
    for k, j in enumerate(b.rows[sel].tolist()):
        if s_rows[k] not in trained:
            b.out[j] = _untrained(plan, rt, s_rows[k], t_rows[k])
            continue
        if dist_rows[k] > rt.threshold:
            b.out[j] = _extrapolation(dist_rows[k], rt.threshold)
            continue
        if late[k] is not None:
            b.out[j] = late[k]
            continue
        res: dict[str, Any] = {
            "pose": dict(zip("xyzabc", pose_rows[k], strict=True)),
            "correction": corr_rows[k],
            "predicted_error": e_rows[k],
            "model_id": plan.model_id,
            "joints": q_rows[k],
            "status": s_rows[k],
            "turn": t_rows[k],
            "iterations": iter_rows[k],
            **extra[k],
        }
        if accepted_rows[k]:
            res["fixed_point_residual_mm"] = residual_rows[k]
        if rt.tool_change_pose is not None:
            res["tool_change"] = dict(rt.tool_change_pose)
        if rt.region is not None:
            res["region"] = rt.region
        b.out[j] = res


def solve_batch(
    plan: Plan,
    pose_list: Sequence[Sequence[float]],
    hints: Sequence[Hint] | None = None,
    *,
    uncertainty: bool = False,
    tolerance: Tolerance | None = None,
) -> list[dict[str, Any] | RefusalError]:
    """Many desired poses (base frame, default tool), each with its own configuration hint
    (None: no hint for any) -> per pose the answer dict of :func:`solve_one` or the RefusalError it
    would raise, in order.

    The fixed point runs vectorised per route: seeded IK (``solve_batch``) of all poses still
    iterating, from each pose's previous joints, and one batch prediction per iteration;
    poses leave the iteration when they converge or are refused. ``uncertainty`` and
    ``tolerance`` as in :func:`solve_one`, one for the whole batch.
    """
    P = np.asarray(pose_list, dtype=float).reshape(-1, 6)
    m = len(P)
    if hints is None:
        hints = [NO_HINT] * m
    if len(hints) != m:
        raise ValueError(f"{len(hints)} hints for {m} poses")
    out: list[dict[str, Any] | RefusalError | None] = [None] * m
    if m == 0:
        return []
    TD = poses.pose_to_matrix(P)
    if len(plan.routes) > 1:
        idx = plan.model.route_batch(TD)
        for i in np.flatnonzero(idx < 0):
            try:
                plan.model.route(TD[i])
                msg = "pose is outside every region"
            except RoutingError as exc:
                msg = exc.detail
            out[i] = RefusalError("outside_region", msg)
        groups = [(k, np.flatnonzero(idx == k)) for k in range(len(plan.routes))]
    else:
        groups = [(0, np.arange(m))]
    with _gc_paused():
        for k, rows in groups:
            if rows.size:
                b = _Batch(
                    plan, plan.routes[k], TD[rows].copy(), P[rows, :3].copy(), rows, out,
                    uncertainty, tolerance,
                )  # fmt: skip
                if b.rt.orientation is not None:
                    _batch_route_pose(b, hints, P[:, 3:])
                else:
                    _batch_route(b, hints, P[:, 3:])
    assert all(o is not None for o in out)
    return out  # type: ignore[return-value]


@contextlib.contextmanager
def _gc_paused() -> Iterator[None]:
    """The cyclic garbage collector off while a batch builds its answers: ~10 containers per
    pose, all kept, trigger collections that find nothing to free and scan the whole heap.
    It is restored as it was; reference counting goes on."""
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


# ---------------------------------------------------------------------------- full pose (6-DoF)

TOL_DEG = 1e-5
"""Orientation step (deg) below which the full-pose fixed point has converged."""


def _orientation_refusal(angle_deg: float, limit: float) -> RefusalError:
    return RefusalError(
        "orientation_limit",
        f"orientation correction {angle_deg:.4f} deg exceeds the model's limit {limit:.4f} deg",
    )


def _not_converged_pose(step_mm: float, step_deg: float) -> RefusalError:
    return RefusalError(
        "not_converged",
        f"full-pose fixed point did not converge in {MAX_ITER} iterations (last steps "
        f"{step_mm:.2e} mm, {step_deg:.2e} deg)",
    )


def _exp_deg(w: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotation matrix of one rotation vector (3,) in degrees (Rodrigues)."""
    th = math.radians(math.sqrt(float(w @ w)))
    if th < 1e-12:
        return np.eye(3)
    k = np.radians(w) / th
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(th) * K + (1.0 - math.cos(th)) * (K @ K)


def _angle_deg(R: NDArray[np.float64]) -> float:
    """Rotation angle (deg) of one rotation matrix, accurate for small angles."""
    s = 0.5 * math.sqrt(
        (R[2, 1] - R[1, 2]) ** 2 + (R[0, 2] - R[2, 0]) ** 2 + (R[1, 0] - R[0, 1]) ** 2
    )
    c = 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0)
    return math.degrees(math.atan2(s, c))


def _corrected_rotation(
    w: NDArray[np.float64], R_P: NDArray[np.float64], axis: NDArray[np.float64] | None
) -> NDArray[np.float64]:
    """R_C for the predicted orientation error ``w`` (deg): ``Exp(-w) . R_P`` (the whole
    rotation), or with a working ``axis`` the smallest rotation of R_P that turns the desired
    axis d = R_P . axis onto ``Exp(-w) . d`` (so the reached axis is d; the rotation about
    it stays the request's)."""
    if axis is None:
        return _exp_deg(-w) @ R_P
    d = R_P @ axis
    d2 = _exp_deg(-w) @ d
    v = np.cross(d, d2)
    s = math.sqrt(float(v @ v))
    if s < 1e-15:
        return R_P.copy()
    angle = math.degrees(math.atan2(s, float(d @ d2)))
    return _exp_deg(v * (angle / s)) @ R_P


def _corrected_rotations(
    w: NDArray[np.float64], R_P: NDArray[np.float64], axis: NDArray[np.float64] | None
) -> NDArray[np.float64]:
    """:func:`_corrected_rotation` of many (w (n, 3), R_P (n, 3, 3))."""
    from app.compensation.orientation import exp_deg

    if axis is None:
        return exp_deg(-w) @ R_P
    d = R_P @ axis
    d2 = np.einsum("nij,nj->ni", exp_deg(-w), d)
    v = np.cross(d, d2)
    s = np.linalg.norm(v, axis=1)
    angle = np.degrees(np.arctan2(s, np.einsum("ni,ni->n", d, d2)))
    rv = np.where(s[:, None] > 1e-15, v * (angle / np.maximum(s, 1e-300))[:, None], 0.0)
    return exp_deg(rv) @ R_P


def _fixed_point_pose(
    plan: Plan, rt: SolverRoute, TD: NDArray[np.float64], q: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray, int]:
    """The full-pose fixed point for desired frame TD (p, R_P) from ``q = q(TD)``: the command
    C = (c, R_C) with ``c + e(q(C)) = p`` and ``Exp(omega(q(C))) . R_C = R_P``, iterating
    ``c_{k+1} = p - e(q_k)``, ``R_{k+1} = Exp(-omega(q_k)) . R_P`` with ``q_k`` the IK of
    ``C_k`` continuing the configuration, until the position step is below TOL_MM and the
    orientation step below TOL_DEG. Returns (C 4x4, its joints, last e mm, last omega deg,
    iterations); raises IKError or RefusalError (not_converged)."""
    assert rt.orientation is not None
    p = TD[:3, 3].copy()
    R_P = TD[:3, :3].copy()
    C = TD.copy()
    step_mm = step_deg = math.inf
    for iterations in range(1, MAX_ITER + 1):
        if iterations > 1:
            q = solve(plan.kin, C, rt.Tm, seed_joints_deg=q)
        c = C[:3, 3]
        e = rt.model.predict_one(q, c)
        w = np.asarray(rt.orientation.predict_one(q, c), dtype=float)
        c_new = p - e
        R_new = _corrected_rotation(w, R_P, plan.orientation_axis)
        d = c_new - c
        step_mm = math.sqrt(float(d @ d))
        step_deg = _angle_deg(R_new @ C[:3, :3].T)
        C = C.copy()
        C[:3, 3] = c_new
        C[:3, :3] = R_new
        if step_mm < TOL_MM and step_deg < TOL_DEG:
            break
    else:
        raise _not_converged_pose(step_mm, step_deg)
    return C, solve(plan.kin, C, rt.Tm, seed_joints_deg=q), e, w, iterations


def solve_one_pose(
    plan: Plan,
    rt: SolverRoute,
    TD: NDArray[np.float64],
    pose: Sequence[float],
    hint: Hint = NO_HINT,
    *,
    uncertainty: bool = False,
    tolerance: Tolerance | None = None,
) -> dict[str, Any]:
    """:func:`solve_one` for a route with an orientation model: the full-pose fixed point
    (:func:`_fixed_point_pose`), the same guards plus ``orientation_limit``, Step 5 on the
    corrected frame (``C . Tm^-1 . T0``), and the answer's A, B, C the equivalent triple nearest
    the request's. The answer adds ``orientation_correction`` (rotvec(R_C . R_P^T), deg, base
    frame) and ``predicted_orientation_error`` (omega at the answer, deg)."""
    q = initial_joints(plan, rt, TD, hint)
    try:
        C, q, e, w, iterations = _fixed_point_pose(plan, rt, TD, q)
    except IKError as exc:
        raise _ik_refusal(exc) from None
    status, turn = plan.status_turn(q)
    if status not in rt.configs.statuses:
        raise _untrained(plan, rt, status, turn)
    c = C[:3, 3]
    dist = rt.model.extrapolation_distance_one(q, c)
    if dist > rt.threshold:
        raise _extrapolation(dist, rt.threshold)
    correction = c - TD[:3, 3]
    limit = plan.correction_limit_mm
    norm = math.sqrt(float(correction @ correction))
    if limit is not None and norm > limit:
        raise _limit(norm, limit)
    ori = poses.rotvec_error_deg(C[:3, :3], TD[:3, :3])
    angle = math.sqrt(float(ori @ ori))
    olimit = plan.orientation_limit_deg
    if olimit is not None and angle > olimit:
        raise _orientation_refusal(angle, olimit)
    extra = _uncertainty_one(rt, q, c, uncertainty, tolerance)
    command = C if rt.tool_change is None else C @ rt.tool_change  # Step 5: C . Tm^-1 . T0
    abc = abc_near(command[:3, :3], pose[3:6])
    out: dict[str, Any] = {
        "pose": dict(zip("xyzabc", (*command[:3, 3].tolist(), *abc), strict=True)),
        "correction": correction.tolist(),
        "predicted_error": np.asarray(e, dtype=float).tolist(),
        "orientation_correction": ori.tolist(),
        "predicted_orientation_error": w.tolist(),
        "model_id": plan.model_id,
        "joints": q.tolist(),
        "status": status,
        "turn": turn,
        "iterations": iterations,
    }
    if extra:
        out.update(extra)
    if rt.tool_change_pose is not None:
        out["tool_change"] = dict(rt.tool_change_pose)
    if rt.region is not None:
        out["region"] = rt.region
    return out


def _batch_route_pose(b: _Batch, hints: Sequence[Hint], ref_abc: NDArray[np.float64]) -> None:
    """:func:`_batch_route` over the full pose (:func:`_fixed_point_pose` vectorised): the
    group's frames move to C = (c, R_C) each iteration; fills ``b.out`` with the answers of
    :func:`solve_one_pose`."""
    from app.compensation.orientation import log_deg

    plan, rt = b.plan, b.rt
    assert rt.orientation is not None
    n = len(b.rows)
    q = _initial_batch(b, hints)
    R_P = b.TD[:, :3, :3].copy()
    e = np.zeros((n, 3))
    w = np.zeros((n, 3))
    iters = np.zeros(n, dtype=np.int64)
    step_mm = np.full(n, np.inf)
    step_deg = np.full(n, np.inf)
    active = b.alive.copy()
    for it in range(1, MAX_ITER + 1):
        sel = np.flatnonzero(active & b.alive)
        if sel.size == 0:
            break
        if it > 1:
            q[sel] = b.solve_rows(sel, q[sel])
            sel = sel[b.alive[sel]]
            if sel.size == 0:
                break
        c = b.TD[sel, :3, 3]
        e_new = np.asarray(rt.model.predict(q[sel], c), dtype=float).reshape(-1, 3)
        w_new = np.asarray(rt.orientation.predict(q[sel], c), dtype=float).reshape(-1, 3)
        c_new = b.p[sel] - e_new
        R_new = _corrected_rotations(w_new, R_P[sel], plan.orientation_axis)
        step_mm[sel] = np.linalg.norm(c_new - c, axis=1)
        rel = R_new @ np.swapaxes(b.TD[sel, :3, :3], 1, 2)
        step_deg[sel] = np.linalg.norm(log_deg(rel), axis=1)
        b.TD[sel, :3, 3] = c_new
        b.TD[sel, :3, :3] = R_new
        e[sel], w[sel], iters[sel] = e_new, w_new, it
        done = (step_mm[sel] < TOL_MM) & (step_deg[sel] < TOL_DEG)
        active[sel[done]] = False
    for i in np.flatnonzero(active & b.alive).tolist():
        b.refuse(i, _not_converged_pose(float(step_mm[i]), float(step_deg[i])))
    sel = np.flatnonzero(b.alive)
    if sel.size == 0:
        return
    q[sel] = b.solve_rows(sel, q[sel])  # joints of the final commands
    sel = sel[b.alive[sel]]
    if sel.size == 0:
        return
    C = b.TD[sel]
    status, turn = kuka_status_turn_batch(plan.kin, q[sel])
    dist = np.asarray(rt.model.extrapolation_distance(q[sel], C[:, :3, 3]), dtype=float)
    corr = C[:, :3, 3] - b.p[sel]
    norms = np.linalg.norm(corr, axis=1)
    ori = poses.rotvec_error_deg(C[:, :3, :3], R_P[sel])
    angles = np.linalg.norm(ori, axis=1)
    limit, olimit = plan.correction_limit_mm, plan.orientation_limit_deg
    command = C if rt.tool_change is None else C @ rt.tool_change
    abc = poses.abc_from_matrix(command[:, :3, :3], ref_abc[b.rows[sel]])
    pose_rows = np.concatenate([command[:, :3, 3], abc], axis=1).tolist()
    trained = rt.configs.statuses
    tol, u_std, u_bound = b.uncertainty_rows(q[sel], C[:, :3, 3])
    for k, j in enumerate(b.rows[sel].tolist()):
        i = int(sel[k])
        s_k, t_k = int(status[k]), int(turn[k])
        if s_k not in trained:
            b.out[j] = _untrained(plan, rt, s_k, t_k)
        elif dist.reshape(-1)[k] > rt.threshold:
            b.out[j] = _extrapolation(float(dist.reshape(-1)[k]), rt.threshold)
        elif limit is not None and norms[k] > limit:
            b.out[j] = _limit(float(norms[k]), limit)
        elif (late := _pose_late_refusal(olimit, float(angles[k]), tol, u_bound, k)) is not None:
            b.out[j] = late
        else:
            res: dict[str, Any] = {
                "pose": dict(zip("xyzabc", pose_rows[k], strict=True)),
                "correction": corr[k].tolist(),
                "predicted_error": e[i].tolist(),
                "orientation_correction": ori[k].tolist(),
                "predicted_orientation_error": w[i].tolist(),
                "model_id": plan.model_id,
                "joints": q[i].tolist(),
                "status": s_k,
                "turn": t_k,
                "iterations": int(iters[i]),
            }
            res.update(_uncertainty_row(u_std, u_bound, k))
            if rt.tool_change_pose is not None:
                res["tool_change"] = dict(rt.tool_change_pose)
            if rt.region is not None:
                res["region"] = rt.region
            b.out[j] = res
