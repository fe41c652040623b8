"""The /compensate answer: desired TCP frame in, frame to command out.

For a model trained with tool ``Tm`` (W_T_T of its campaigns) and the controller's default
tool ``T0``: the desired frame ``TD`` is reached by the real TCP when the model's TCP goes
there, so joints are solved with ``Tm``; the position is corrected by the fixed point
``c + e(q(c)) = p`` (DESIGN.md); the frame sent is ``TD' . Tm^-1 . T0`` (seed Step 5), the
identity change when ``Tm = T0``. Every answer and refusal is written to the audit spool.

Fixed point (one pose, :func:`compensate_one`): ``c_0 = p``; per iteration ``q_k = q(c_k)``
(IK with ``Tm``), ``c_{k+1} = p - e(q_k, c_k)``; it stops when ``|c_{k+1} - c_k| < TOL_MM``,
i.e. when ``c_k + e(q(c_k)) = p`` holds to ``TOL_MM``, and answers ``c_{k+1}`` (its residual
is that step times the model's contraction, smaller still) with the joints ``q(c_{k+1})``.
:func:`compensate_batch` runs the same iteration vectorised over many poses.

Cost (the hot path; bench/latency.py measures it). The first IK of a pose is the full
closed form (branch choice by ``joints_hint``, ``status``/``turn`` or home); every later one
continues that configuration (:meth:`app.kinematics.ik.FixedOrientationIK.solve_near`, the
same answer and refusals as a seeded :func:`~app.kinematics.ik.solve`), all compiled
(:mod:`app.kinematics.ik_kernels`). Models whose input is the nominal xyz iterate without IK
(the error depends on ``c`` alone); joint-space kriging runs the whole loop in one compiled
call (:func:`app.compensation.kernels.fixed_point_kriging`, tested equal to the Python loop
of :func:`_fixed_point`, which answers for every other model and whenever an IK step needs
the general path). Pose conversions on the single path are plain-float code (tested
against :mod:`app.kinematics.poses`), the Step 5 tool change and its pose are computed once
per model, and a preparation (robot, model, routes) is kept per model cache, robot and
model: robot rows and ready model artifacts never change, so a repeated request reads no
database rows except the active-model id (re-read after ``ModelCache.active_ttl_s``).
"""

from __future__ import annotations

import contextlib
import gc
import math
import threading
import weakref
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any

import numpy as np
from numpy.typing import NDArray
from sqlalchemy import inspect as sa_inspect
from sqlalchemy.orm import Session

from app.compensation import kernels as comp_kernels
from app.compensation.base import ErrorModel
from app.db.models import ErrorModelRow, Robot
from app.errors import ProblemError
from app.kinematics import poses
from app.kinematics.ik import (
    NEAR_MAX_MOVE_DEG,
    REFINE_TOL_MM,
    FixedOrientationIK,
    IKError,
    solve,
    solve_batch,
)
from app.kinematics.model import KinematicModel
from app.services import robots as robot_service
from app.services.kinematics import kinematic_model
from app.services.models import ModelCache, loaded_model

TOL_MM = 1e-4
MAX_ITER = 30


class RefusalError(ProblemError):
    """422 with a stable code (DESIGN.md refusal codes)."""

    def __init__(self, code: str, detail: str) -> None:
        super().__init__(422, detail, code=code, title="Compensation refused")


@dataclass(frozen=True)
class Route:
    """What answers one pose: the model's tool Tm and the error model (its predictor and
    extrapolation guard: ``predict_one``/``extrapolation_distance_one`` for one configuration
    (q (6,) deg, c (3,) mm), ``predict``/``extrapolation_distance`` for stacks)."""

    region: str | None
    Tm: NDArray[np.float64]
    tool_change: NDArray[np.float64] | None
    model: ErrorModel
    threshold: float
    tool_change_pose: dict[str, float] | None = None
    """``tool_change`` as an answer pose (computed once)."""
    reads_joints: bool = True
    """False for models whose input is the nominal xyz: the error then depends on the
    command ``c`` alone and the fixed point needs no IK until its answer."""


@dataclass
class Prepared:
    robot: Any
    """The robot row's column values (a :func:`snapshot` of the :class:`Robot`)."""
    row: Any
    """The model row's column values (a :func:`snapshot` of the :class:`ErrorModelRow`)."""
    model: Any
    kin: KinematicModel
    T0: NDArray[np.float64]
    routes: list[Route]
    regional: bool
    model_id: int = 0
    """``row.id`` (set from the row)."""
    correction_limit_mm: float | None = None
    """``row.correction_limit_mm`` (set from the row)."""

    def __post_init__(self) -> None:
        self.model_id = int(self.row.id)
        self.correction_limit_mm = self.row.correction_limit_mm

    def route(self, TD: NDArray[np.float64]) -> Route:
        """Regional models route by orientation (DESIGN.md); others have one route."""
        if not self.regional:
            return self.routes[0]
        from app.compensation.regional import RoutingError

        try:
            index, _angle = self.model.route(TD)
        except RoutingError as exc:
            raise RefusalError("outside_region", str(exc)) from None
        return self.routes[index]


def _tool_change(Tm: NDArray[np.float64], T0: NDArray[np.float64]) -> NDArray[np.float64] | None:
    """Seed Step 5: command TD' . Tm^-1 . T0; None when the model's tool is the default."""
    return None if np.allclose(Tm, T0, atol=1e-12) else poses.invert(Tm) @ T0


def _pose_out(T: NDArray[np.float64]) -> dict[str, float]:
    return dict(zip("xyzabc", poses.matrix_to_pose(T).tolist(), strict=True))


def _make_route(
    region: str | None, model: ErrorModel, Tm: NDArray[np.float64], T0: NDArray[np.float64]
) -> Route:
    change = _tool_change(Tm, T0)
    return Route(
        region=region,
        Tm=Tm,
        tool_change=change,
        model=model,
        threshold=model.extrapolation_threshold,
        tool_change_pose=None if change is None else _pose_out(change),
        reads_joints=model.input_space != "xyz",
    )


def _global_route(model: ErrorModel, Tm: NDArray[np.float64], T0: NDArray[np.float64]) -> Route:
    return _make_route(None, model, Tm, T0)


def _regional_routes(model: Any, T0: NDArray[np.float64]) -> list[Route]:
    # Each region answers with its own kriging sub-model (RegionalKrigingModel.models[i]).
    return [
        _make_route(spec.name, model.models[i], np.asarray(spec.tool_T, dtype=float), T0)
        for i, spec in enumerate(model.regions)
    ]


def snapshot(row: Robot | ErrorModelRow) -> SimpleNamespace:
    """A plain copy of an ORM row's column values. A kept preparation outlives the session
    that loaded it, and a commit in a later request would expire (and detach) the row."""
    mapper = sa_inspect(row).mapper
    return SimpleNamespace(**{a.key: getattr(row, a.key) for a in mapper.column_attrs})


# Preparations per model cache (one per app), keyed by (robot id, resolved model id).
_PREPARED: weakref.WeakKeyDictionary[ModelCache, dict[tuple[int, int], Prepared]] = (
    weakref.WeakKeyDictionary()
)
_PREPARED_LOCK = threading.Lock()
_PREPARED_MAX = 64


def _kept(cache: ModelCache, key: tuple[int, int]) -> Prepared | None:
    with _PREPARED_LOCK:
        return _PREPARED.get(cache, {}).get(key)


def _keep(cache: ModelCache, key: tuple[int, int], prep: Prepared) -> None:
    with _PREPARED_LOCK:
        kept = _PREPARED.setdefault(cache, {})
        kept.pop(key, None)
        kept[key] = prep
        while len(kept) > _PREPARED_MAX:
            kept.pop(next(iter(kept)))


def prepare(*, db: Session, cache: ModelCache, robot_id: int, model_id: int | None) -> Prepared:
    """Robot, model and routes for /compensate; raises ProblemError (404 robot, 409 model not
    ready, 422 no_active_model or another robot's model).

    A successful preparation is kept per ``cache`` and (robot, model): robots are never
    changed or deleted (a new version is a new row) and a ready model is immutable, so the
    kept one is what the database would give. The active-model id is the cache's (TTL).
    """
    if model_id is None:
        model_id = cache.active_model_id(db, robot_id)
        if model_id is None:
            robot_service.get_robot(db=db, robot_id=robot_id)  # 404 first, as before
            raise RefusalError("no_active_model", f"robot {robot_id} has no active model")
    key = (robot_id, int(model_id))
    hit = _kept(cache, key)
    if hit is not None:
        return hit
    robot = robot_service.get_robot(db=db, robot_id=robot_id)
    row, model = loaded_model(db=db, cache=cache, model_id=model_id)
    if row.robot_id != robot.id:
        raise ProblemError(
            422,
            f"model {model_id} belongs to robot {row.robot_id}",
            errors=[{"loc": ["body", "model_id"], "msg": "other robot"}],
        )
    T0 = poses.pose_to_matrix(robot.default_tool)
    regional = row.kind == "regional-kriging"
    if regional:
        routes = _regional_routes(model, T0)
    else:
        tools = (row.trained_with or {}).get("campaigns", [])
        Tm = poses.pose_to_matrix(tools[0]["tool"] if tools else robot.default_tool)
        routes = [_global_route(model, Tm, T0)]
    prep = Prepared(
        snapshot(robot), snapshot(row), model, kinematic_model(robot), T0, routes, regional
    )
    _keep(cache, key, prep)
    return prep


# ---------------------------------------------------------------------------- pose helpers


def _pose_matrix(pose: Sequence[float]) -> NDArray[np.float64]:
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


def _wrap_near(angle: float, ref: float) -> float:
    return ref + (angle - ref + 180.0) % 360.0 - 180.0


def _abc_near(R: NDArray[np.float64], ref_abc: Sequence[float]) -> list[float]:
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
        w = (_wrap_near(cand[0], ra), _wrap_near(cand[1], rb), _wrap_near(cand[2], rc))
        d = (w[0] - ra) ** 2 + (w[1] - rb) ** 2 + (w[2] - rc) ** 2
        if d < best_d:
            best, best_d = w, d
    assert best is not None
    return list(best)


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


def _not_converged(step: float) -> RefusalError:
    return RefusalError(
        "not_converged",
        f"fixed point did not converge in {MAX_ITER} iterations (last step {step:.2e} mm)",
    )


# ---------------------------------------------------------------------------- one pose


def _fixed_point(
    rt: Route, ik: FixedOrientationIK, p: NDArray[np.float64], q: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], int]:
    """``c + e(q(c)) = p`` from ``q = q(p)``: (command c, its joints, last e, iterations);
    raises IKError or RefusalError (not_converged)."""
    c = p
    step = math.inf
    for iterations in range(1, MAX_ITER + 1):
        if iterations > 1 and rt.reads_joints:
            q = ik.solve_near(c, q)
        e = rt.model.predict_one(q, c)
        c_new = p - e
        d = c_new - c
        step = math.sqrt(float(d @ d))
        c = c_new
        if step < TOL_MM:
            break
    else:
        raise _not_converged(step)
    # joints of the final command (the loop solved q for an earlier c)
    return c, ik.solve_near(c, q), e, iterations


def _fixed_point_compiled(
    rt: Route, ik: FixedOrientationIK, p: NDArray[np.float64], q: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], int, float] | None:
    """:func:`_fixed_point` and the extrapolation distance in one compiled call where the
    model and the robot allow it (joint-space kriging on exact Pieper rows); None otherwise
    or when an IK step needs the general path (which then answers or refuses)."""
    predictor = rt.model.compiled_joint_predictor()
    consts = ik.compiled
    if predictor is None or consts is None:
        return None
    status, c, q, e, iterations, step, dist = comp_kernels.fixed_point_kriging(
        *consts, p, q, *predictor, TOL_MM, MAX_ITER, NEAR_MAX_MOVE_DEG, REFINE_TOL_MM, ik.sin_tol
    )
    if status == comp_kernels.FP_NOT_CONVERGED:
        raise _not_converged(step)
    if status != comp_kernels.FP_OK:
        return None
    return c, q, e, iterations, dist


def compensate_one(
    prep: Prepared,
    pose: list[float],
    *,
    joints_hint: list[float] | None = None,
    status: int | None = None,
    turn: int | None = None,
) -> dict[str, Any]:
    """One desired pose (base frame, default tool) -> the answer dict, or raises RefusalError."""
    TD = _pose_matrix(pose)
    rt = prep.route(TD)
    kin, Tm = prep.kin, rt.Tm
    p = TD[:3, 3].copy()
    try:
        q = solve(
            kin,
            TD,
            Tm,
            seed_joints_deg=joints_hint,
            status=status if joints_hint is None else None,
            turn=turn if joints_hint is None else None,
        )
        ik = FixedOrientationIK(kin, TD, Tm)  # TD's orientation at every c
        fused = _fixed_point_compiled(rt, ik, p, q)
        if fused is not None:
            c, q, e, iterations, dist = fused
        else:
            c, q, e, iterations = _fixed_point(rt, ik, p, q)
            dist = rt.model.extrapolation_distance_one(q, c)
    except IKError as exc:
        raise _ik_refusal(exc) from None
    if dist > rt.threshold:
        raise _extrapolation(dist, rt.threshold)
    correction = c - p
    limit = prep.correction_limit_mm
    norm = math.sqrt(float(correction @ correction))
    if limit is not None and norm > limit:
        raise _limit(norm, limit)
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
        abc = _abc_near(command[:3, :3], pose[3:6])
    out: dict[str, Any] = {
        "pose": dict(zip("xyzabc", (*xyz, *abc), strict=True)),
        "correction": correction.tolist(),
        "predicted_error": np.asarray(e, dtype=float).tolist(),
        "model_id": prep.model_id,
        "joints": q.tolist(),
        "iterations": iterations,
    }
    if rt.tool_change_pose is not None:
        out["tool_change"] = dict(rt.tool_change_pose)
    if rt.region is not None:
        out["region"] = rt.region
    return out


# ---------------------------------------------------------------------------- batch


@dataclass
class _BatchState:
    """Per-pose state of the vectorised fixed point (rows of the route group)."""

    idx: NDArray[np.int64]
    c: NDArray[np.float64]
    q: NDArray[np.float64] = field(default_factory=lambda: np.empty((0, 6)))
    e: NDArray[np.float64] = field(default_factory=lambda: np.empty((0, 3)))
    iterations: NDArray[np.int64] = field(default_factory=lambda: np.empty(0, dtype=np.int64))


def _ik_code(code: str) -> str:
    return "unreachable" if code == "joint_limits" else code


_IK_DETAILS = {
    "unreachable": "no joint configuration reaches the pose",
    "joint_limits": "the pose is reachable only outside the joint limits",
}


def _ik_detail(code: str) -> str:
    """The message of the :class:`IKError` the single path would raise for ``code``."""
    return str(IKError(code, _IK_DETAILS.get(code, code)))


def _batch_route(
    prep: Prepared,
    rt: Route,
    TD: NDArray[np.float64],
    p: NDArray[np.float64],
    rows: NDArray[np.int64],
    ref_abc: NDArray[np.float64],
    out: list[dict[str, Any] | RefusalError | None],
) -> None:
    """The fixed point for the poses ``rows`` of one route, vectorised; fills ``out``."""
    kin, Tm = prep.kin, rt.Tm
    n = len(rows)
    c = p[rows].copy()
    T = TD[rows].copy()
    q = np.full((n, 6), np.nan)
    e = np.zeros((n, 3))
    iters = np.zeros(n, dtype=np.int64)
    step = np.full(n, np.inf)
    alive = np.ones(n, dtype=bool)  # not refused
    active = np.ones(n, dtype=bool)  # not yet converged

    def solve_rows(sel: NDArray[np.int64], seed: NDArray[np.float64] | None) -> None:
        """IK of rows ``sel`` at their current c; refused rows leave ``alive``."""
        T[sel, :3, 3] = c[sel]
        qs, codes = solve_batch(kin, T[sel], Tm, seed_joints_deg=seed)
        for k, code in enumerate(codes):
            if code is not None:
                i = sel[k]
                alive[i] = active[i] = False
                if code == "near_singularity":
                    # the single path's message names the measure: reproduce it exactly
                    try:
                        solve(kin, T[i], Tm, seed_joints_deg=None if seed is None else seed[k])
                        msg = _ik_detail("unreachable")
                    except IKError as exc:
                        msg = str(exc)
                    out[rows[i]] = RefusalError(_ik_code(code), msg)
                else:
                    out[rows[i]] = RefusalError(_ik_code(code), _ik_detail(code))
        q[sel] = qs

    for it in range(1, MAX_ITER + 1):
        sel = np.flatnonzero(active)
        if sel.size == 0:
            break
        solve_rows(sel, None if it == 1 else q[sel])
        sel = sel[alive[sel]]
        if sel.size == 0:
            break
        e_new = np.asarray(rt.model.predict(q[sel], c[sel]), dtype=float).reshape(-1, 3)
        c_new = p[rows[sel]] - e_new
        step[sel] = np.linalg.norm(c_new - c[sel], axis=1)
        c[sel], e[sel], iters[sel] = c_new, e_new, it
        active[sel[step[sel] < TOL_MM]] = False
    for i in np.flatnonzero(active & alive):
        alive[i] = False
        out[rows[i]] = _not_converged(float(step[i]))
    sel = np.flatnonzero(alive)
    if sel.size == 0:
        return
    solve_rows(sel, q[sel])  # joints of the final commands
    sel = sel[alive[sel]]
    if sel.size == 0:
        return
    dist = np.asarray(rt.model.extrapolation_distance(q[sel], c[sel]), dtype=float).reshape(-1)
    corr = c[sel] - p[rows[sel]]
    norms = np.linalg.norm(corr, axis=1)
    limit = prep.correction_limit_mm
    T[sel, :3, 3] = c[sel]
    command = T[sel] if rt.tool_change is None else T[sel] @ rt.tool_change
    if rt.tool_change is None:
        abc = ref_abc[rows[sel]]  # the request's own rotation (see compensate_one)
    else:
        abc = poses.abc_from_matrix(command[:, :3, :3], ref_abc[rows[sel]])
    # one conversion to Python floats per array, not per pose
    pose_rows = np.concatenate([command[:, :3, 3], abc], axis=1).tolist()
    corr_rows, e_rows, q_rows = corr.tolist(), e[sel].tolist(), q[sel].tolist()
    iter_rows, dist_rows, norm_rows = iters[sel].tolist(), dist.tolist(), norms.tolist()
    for k, j in enumerate(rows[sel].tolist()):
        if dist_rows[k] > rt.threshold:
            out[j] = _extrapolation(dist_rows[k], rt.threshold)
            continue
        if limit is not None and norm_rows[k] > limit:
            out[j] = _limit(norm_rows[k], limit)
            continue
        res: dict[str, Any] = {
            "pose": dict(zip("xyzabc", pose_rows[k], strict=True)),
            "correction": corr_rows[k],
            "predicted_error": e_rows[k],
            "model_id": prep.model_id,
            "joints": q_rows[k],
            "iterations": iter_rows[k],
        }
        if rt.tool_change_pose is not None:
            res["tool_change"] = dict(rt.tool_change_pose)
        if rt.region is not None:
            res["region"] = rt.region
        out[j] = res


def compensate_batch(
    prep: Prepared, pose_list: Sequence[Sequence[float]]
) -> list[dict[str, Any] | RefusalError]:
    """Many desired poses (base frame, default tool) -> per pose the answer dict of
    :func:`compensate_one` (without hints: the configuration nearest to home) or the
    RefusalError it would raise, in order.

    The fixed point runs vectorised per route: :func:`app.kinematics.ik.solve_batch` on
    all poses still iterating, seeded from each pose's previous joints, and one batch
    prediction per iteration; poses leave the iteration when they converge or are refused.
    """
    P = np.asarray(pose_list, dtype=float).reshape(-1, 6)
    m = len(P)
    out: list[dict[str, Any] | RefusalError | None] = [None] * m
    if m == 0:
        return []
    TD = poses.pose_to_matrix(P)
    if prep.regional:
        from app.compensation.regional import RoutingError

        idx, _ = prep.model.route_batch(TD)
        for i in np.flatnonzero(idx < 0):
            try:
                prep.model.route(TD[i])
                msg = "pose is outside every region"
            except RoutingError as exc:
                msg = str(exc)
            out[i] = RefusalError("outside_region", msg)
        groups = [(k, np.flatnonzero(idx == k)) for k in range(len(prep.routes))]
    else:
        groups = [(0, np.arange(m))]
    with _gc_paused():
        for k, rows in groups:
            if rows.size:
                _batch_route(prep, prep.routes[k], TD, P[:, :3], rows, P[:, 3:], out)
    assert all(o is not None for o in out)
    return out  # type: ignore[return-value]


@contextlib.contextmanager
def _gc_paused() -> Iterator[None]:
    """The cyclic garbage collector off while a batch builds its answers: ~10 containers per
    pose, all kept, trigger collections that find nothing to free and scan the whole heap
    (measured ~0.1 s of a 10k batch). It is restored as it was; reference counting goes on."""
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


_WARM_LOCK = threading.Lock()
_warm_s: float | None = None


def warm_up_kernels() -> float:
    """Compile (or load from numba's cache) every compiled kernel of the hot path, once per
    process; returns the seconds that took.

    A fresh install compiles them in tens of seconds, a cached start in about a second: the
    service runs this at start-up, off the event loop, so that no /compensate request
    pays for it (the Docker image runs it at build time)."""
    global _warm_s
    with _WARM_LOCK:
        if _warm_s is None:
            _warm_s = _warm_up()
        return _warm_s


def _warm_up() -> float:
    import time

    from app.kinematics import fk_kernels
    from app.kinematics.presets import PRESETS

    t = time.perf_counter()
    preset = PRESETS["kuka-kr210-r2700"]
    kin = KinematicModel(preset.kinematics)
    tool = poses.pose_to_matrix(preset.default_tool)
    q = np.array([10.0, -80.0, 100.0, 20.0, 30.0, 40.0])
    T = kin.fk(q, tool)
    solve(kin, T, tool, seed_joints_deg=q)
    FixedOrientationIK(kin, T, tool).solve_near(T[:3, 3], q)
    solve_batch(kin, T[None], tool)
    X = np.zeros((2, 6))
    comp_kernels.kriging_predict(
        X.T.copy(), X, np.zeros(3, dtype=np.int64), np.ones(3), np.ones((3, 2)), np.zeros(3)
    )
    comp_kernels.nearest_distance(X.T.copy(), X)
    comp_kernels.elm_predict(X[:, :3], np.zeros(3), np.ones(3), np.ones((3, 2)), np.ones(2),
                             np.ones((2, 3)), 0)  # fmt: skip
    fk_kernels.tcp_positions(fk_kernels.dh_table(preset.kinematics), np.eye(4), tool, q[None])
    return time.perf_counter() - t
