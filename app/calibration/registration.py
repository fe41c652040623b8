"""Per-campaign registration: the campaign's base frame World_T_base and an unknown tool, by
least squares on the campaign's own tracker points (docs/design.md: "Each campaign has its own base
frame": the tracker moves between campaigns).

Model: a point measured in the tracker frame {World} is the tool (probe) frame

    World_T_T(q) = World_T_base . B_T_W(q) . W_T_T,

with ``B_T_W(q)`` the controller's nominal FK (:func:`app.kinematics.dh.fk_dh`, {W} the last DH
frame) and ``W_T_T`` the tool. Estimated: World_T_base (6: rotation + translation) and the
tool translation (3); with 6-DoF data (measured orientations) also the tool rotation (3).
What the nominal model cannot explain (DH errors, compliance, gears, noise) stays in the
residuals: those are the campaign's positioning errors that compensation models learn.

Solver: ``scipy.optimize.least_squares`` (Levenberg-Marquardt; "trf" with a robust loss).
Rotations are perturbations of the initial ones (World_T_base: ``R = exp([d]x) R0``, tool:
``R = R0 exp([d]x)``), so no Euler singularity is crossed; angles are scaled to arcs on a
characteristic length L (RMS spread of the points) so that the problem is well scaled, and the
condition number is that of the scaled, column-normalised Jacobian at the solution.

Residuals: position ``p_pred - p_meas`` (mm); orientation ``rotvec(R_meas . R_pred^T)`` (rad)
times a weight w (mm per rad). With ``orientation_weight_mm_per_deg=None`` w comes from the
data (variance components): a first solve with w = L, then w = s_pos / s_ori (the RMS of the
position and orientation residual components) and a second solve, so each residual counts in
proportion to its own scatter.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from app.analysis.stats import ErrorStats
from app.calibration.errors import CalibrationError
from app.kinematics.dh import RobotKinematics, fk_dh
from app.kinematics.poses import (
    invert,
    pose_to_matrix,
    rotation_from_abc,
    rotvec_error_deg,
    transform_points,
)

COND_WARN = 1e3
"""Condition numbers above this are reported in ``Registration.warnings``: the estimate is
determined, but weakly (e.g. ISO cube poses with one flange orientation leave the tool
translation nearly merged with the base translation: fix the tool, ``estimate_tool=False``)."""

RANK_TOL = 1e-7
"""Smallest accepted ratio of the smallest to the largest singular value of the scaled,
column-normalised Jacobian: below it a parameter combination is not determined by the data
(e.g. the tool translation when the flange orientation never changes)."""

BASE_NAMES = ("base_rx", "base_ry", "base_rz", "base_x", "base_y", "base_z")
TOOL_T_NAMES = ("tool_x", "tool_y", "tool_z")
TOOL_R_NAMES = ("tool_rx", "tool_ry", "tool_rz")
_ANGLE = {"base_rx", "base_ry", "base_rz", *TOOL_R_NAMES}


def _stats(d: NDArray[np.float64]) -> dict[str, float]:
    return ErrorStats.of(d).plain("mean", "max", "rms")


@dataclass(frozen=True)
class CampaignErrors:
    """Errors of campaign points under a registration ({B}, the robot base frame).

    ``nominal_xyz_mm`` (n, 3) nominal FK of the tool, ``measured_base_mm`` (n, 3) the
    measured points mapped into {B}, ``errors_mm`` = measured - nominal (n, 3);
    ``orientation_errors_deg`` (n, 3) = rotvec(R_measured . R_nominal^T) in degrees in {B}
    (docs/design.md), or None without orientations.
    """

    nominal_xyz_mm: NDArray[np.float64]
    measured_base_mm: NDArray[np.float64]
    errors_mm: NDArray[np.float64]
    orientation_errors_deg: NDArray[np.float64] | None


def campaign_errors(
    robot: RobotKinematics,
    world_T_base: ArrayLike,
    tool: ArrayLike,
    joints_deg: ArrayLike,
    measured_world_mm: ArrayLike,
    measured_world_abc_deg: ArrayLike | None = None,
) -> CampaignErrors:
    """Positioning (and orientation) errors in {B} of points measured in {World}."""
    q = np.asarray(joints_deg, dtype=float).reshape(-1, robot.n_joints)
    T_nom = fk_dh(robot, q, np.asarray(tool, dtype=float))
    base_T_world = invert(np.asarray(world_T_base, dtype=float))
    meas = transform_points(base_T_world, np.asarray(measured_world_mm, dtype=float))
    ori = None
    if measured_world_abc_deg is not None:
        R_meas = base_T_world[:3, :3] @ rotation_from_abc(measured_world_abc_deg).as_matrix()
        ori = rotvec_error_deg(R_meas, T_nom[:, :3, :3])
    nom = T_nom[:, :3, 3]
    return CampaignErrors(nom, meas, meas - nom, ori)


@dataclass(frozen=True)
class Registration:
    """Estimated World_T_base and tool of a campaign, with the fit's diagnostics.

    Attributes:
        world_T_base: 4x4 (mm), maps {B} coordinates to the tracker frame {World}.
        tool: W_T_T 4x4 (mm); its rotation is the initial one unless ``tool_r*`` is estimated.
        estimated: names of the estimated parameters (subset of base_rx..base_z, tool_x..z,
            tool_rx..rz).
        std: 1-sigma of each estimated parameter (mm, or deg for rotations), from
            sigma^2 (J^T J)^-1 with sigma the residual standard error.
        residuals_mm: (n,) |predicted - measured| position per point.
        residual_mm / residual_before_mm: {"mean", "max", "rms"} after / at the initial guess.
        orientation_residuals_deg: (n,) angle of rotvec(R_meas . R_pred^T), or None.
        orientation_residual_deg: its statistics, or None.
        orientation_weight_mm_per_deg: weight of the orientation residuals used, or None.
        condition_number: of the scaled, column-normalised Jacobian at the solution.
        errors: the points' errors in {B} under this registration.
        warnings: human-readable caveats (poor conditioning).
    """

    world_T_base: NDArray[np.float64]
    tool: NDArray[np.float64]
    estimated: tuple[str, ...]
    std: dict[str, float]
    residuals_mm: NDArray[np.float64]
    residual_mm: dict[str, float]
    residual_before_mm: dict[str, float]
    orientation_residuals_deg: NDArray[np.float64] | None
    orientation_residual_deg: dict[str, float] | None
    orientation_weight_mm_per_deg: float | None
    condition_number: float
    n_points: int
    iterations: int
    seconds: float
    errors: CampaignErrors
    warnings: tuple[str, ...] = ()

    def to_base(self, points_world_mm: ArrayLike) -> NDArray[np.float64]:
        """Points (..., 3) in {World} -> {B}."""
        return transform_points(invert(self.world_T_base), points_world_mm)

    def summary(self) -> dict:
        """JSON-able diagnostics (no per-point arrays)."""
        return {
            "world_T_base": self.world_T_base.tolist(),
            "tool": self.tool.tolist(),
            "estimated": list(self.estimated),
            "std": self.std,
            "residual_mm": self.residual_mm,
            "residual_before_mm": self.residual_before_mm,
            "orientation_residual_deg": self.orientation_residual_deg,
            "orientation_weight_mm_per_deg": self.orientation_weight_mm_per_deg,
            "condition_number": self.condition_number,
            "n_points": self.n_points,
            "iterations": self.iterations,
            "seconds": self.seconds,
            "warnings": list(self.warnings),
        }


def _matrix(T: ArrayLike, name: str) -> NDArray[np.float64]:
    a = np.asarray(T, dtype=float)
    if a.shape == (6,):
        a = pose_to_matrix(a)
    if a.shape != (4, 4) or not np.all(np.isfinite(a)):
        raise CalibrationError("degenerate", f"{name} must be a 4x4 matrix or a pose", name)
    R = a[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) <= 0:
        raise CalibrationError("degenerate", f"{name} is not a rigid transform", name)
    out = np.eye(4)
    # Re-orthonormalise (files often carry 8 digits): keeps every product exactly rigid.
    out[:3, :3] = Rotation.from_matrix(R).as_matrix()
    out[:3, 3] = a[:3, 3]
    return out


def _jacobian(
    names: list[str],
    base: NDArray[np.float64],
    tool: NDArray[np.float64],
    FR: NDArray[np.float64],
    Fp: NDArray[np.float64],
    w: float,
    with_orientation: bool,
) -> NDArray[np.float64]:
    """Analytic Jacobian of the residuals w.r.t. perturbations at the solution (mm, rad):
    exact for positions, first order in the (small) residual angle for orientations. Used
    for the rank test, the condition number and the covariance, where the solver's own
    finite-difference Jacobian would hide an exact degeneracy under its rounding noise."""
    n = len(Fp)
    Rb = base[:3, :3]
    v_world = (Fp + FR @ tool[:3, 3]) @ Rb.T  # R_b (F_p + F_R t): lever arm of a base rotation
    R_pred = Rb @ FR @ tool[:3, :3]
    eye = np.broadcast_to(np.eye(3), (n, 3, 3))
    cols: dict[str, tuple[NDArray[np.float64], NDArray[np.float64]]] = {}
    for k, name in enumerate(BASE_NAMES[:3]):
        e = np.eye(3)[k]
        cols[name] = (np.cross(e, v_world), -w * eye[:, :, k])
    for k, name in enumerate(BASE_NAMES[3:]):
        cols[name] = (np.broadcast_to(np.eye(3)[k], (n, 3)), np.zeros((n, 3)))
    RbFR = Rb @ FR
    for k, name in enumerate(TOOL_T_NAMES):
        cols[name] = (RbFR[:, :, k], np.zeros((n, 3)))
    for k, name in enumerate(TOOL_R_NAMES):
        cols[name] = (np.zeros((n, 3)), -w * R_pred[:, :, k])
    blocks = []
    for name in names:
        dp, do = cols[name]
        blocks.append(
            np.concatenate([dp.reshape(-1), do.reshape(-1)]) if with_orientation else dp.reshape(-1)
        )
    return np.column_stack(blocks)


def _polish_positions(
    names: list[str],
    base: NDArray[np.float64],
    tool: NDArray[np.float64],
    FR: NDArray[np.float64],
    Fp: NDArray[np.float64],
    meas: NDArray[np.float64],
    steps: int = 3,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Gauss-Newton steps from the solver's optimum with the analytic Jacobian (exact for
    positions) re-centred at each step. The solver's finite-difference Jacobian leaves the
    optimum of a flat problem (condition ~1e3) some 1e-5 mm off, machine-dependently;
    these steps take it to rounding."""
    for _ in range(steps):
        rp = (Fp + FR @ tool[:3, 3]) @ base[:3, :3].T + base[:3, 3] - meas
        J = _jacobian(names, base, tool, FR, Fp, 1.0, False)
        dx = dict(zip(names, np.linalg.lstsq(J, -rp.reshape(-1), rcond=None)[0], strict=True))
        base, tool = base.copy(), tool.copy()
        if BASE_NAMES[0] in dx:
            d = np.array([dx[n] for n in BASE_NAMES[:3]])
            base[:3, :3] = Rotation.from_rotvec(d).as_matrix() @ base[:3, :3]
            base[:3, 3] += [dx[n] for n in BASE_NAMES[3:]]
        if TOOL_T_NAMES[0] in dx:
            tool[:3, 3] += [dx[n] for n in TOOL_T_NAMES]
    return base, tool


def _validated(
    robot: RobotKinematics,
    joints_deg: ArrayLike,
    measured_world_mm: ArrayLike,
    measured_world_abc_deg: ArrayLike | None,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64] | None]:
    """(q (n, 6) deg, measured (n, 3) mm, measured rotations (n, 3, 3) or None), checked."""
    q = np.asarray(joints_deg, dtype=float)
    meas = np.asarray(measured_world_mm, dtype=float)
    if q.ndim != 2 or q.shape[1] != robot.n_joints:
        raise CalibrationError("degenerate", f"joints_deg must be (n, {robot.n_joints})", "joints")
    if meas.shape != (len(q), 3):
        raise CalibrationError(
            "degenerate", f"measured_world_mm must be ({len(q)}, 3), got {meas.shape}", "measured"
        )
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(meas))):
        raise CalibrationError("degenerate", "non-finite joints or points", "measured")
    if measured_world_abc_deg is None:
        return q, meas, None
    abc = np.asarray(measured_world_abc_deg, dtype=float)
    if abc.shape != (len(q), 3) or not np.all(np.isfinite(abc)):
        raise CalibrationError(
            "degenerate", f"measured_world_abc_deg must be finite ({len(q)}, 3)", "measured"
        )
    return q, meas, rotation_from_abc(abc).as_matrix()


def _initial_base(
    meas: NDArray[np.float64],
    FR: NDArray[np.float64],
    Fp: NDArray[np.float64],
    tool0: NDArray[np.float64],
    initial_world_T_base: ArrayLike | None,
    estimate_base: bool,
) -> NDArray[np.float64]:
    """The given World_T_base, else the Kabsch fit of the nominal points to the measured."""
    if initial_world_T_base is not None:
        return _matrix(initial_world_T_base, "initial_world_T_base")
    if not estimate_base:
        raise CalibrationError(
            "degenerate", "estimate_base=False needs initial_world_T_base", "initial_world_T_base"
        )
    p0 = Fp + FR @ tool0[:3, 3]
    if len(meas) < 3:
        raise CalibrationError("degenerate", "a base frame needs >= 3 points", "measured")
    rot, _ = Rotation.align_vectors(meas - meas.mean(0), p0 - p0.mean(0))
    base0 = np.eye(4)
    base0[:3, :3] = rot.as_matrix()
    base0[:3, 3] = meas.mean(0) - rot.apply(p0.mean(0))
    return base0


def _parameter_names(estimate_base: bool, estimate_tool: bool, orientation: bool) -> list[str]:
    names: list[str] = []
    if estimate_base:
        names += BASE_NAMES
    if estimate_tool:
        names += TOOL_T_NAMES
        if orientation:
            names += TOOL_R_NAMES
    return names


@dataclass(frozen=True)
class _Problem:
    """The least-squares problem of one registration: parameters ``x`` (mm, rad) perturb the
    initial frames; the solver sees ``z = x / scale`` (angles as arcs on the length L)."""

    base0: NDArray[np.float64]
    tool0: NDArray[np.float64]
    FR: NDArray[np.float64]
    Fp: NDArray[np.float64]
    meas: NDArray[np.float64]
    R_meas: NDArray[np.float64] | None
    names: list[str]
    scale: NDArray[np.float64]

    def frames(self, x: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        idx = {n: i for i, n in enumerate(self.names)}
        base, tool = self.base0.copy(), self.tool0.copy()
        if BASE_NAMES[0] in idx:
            d = x[[idx[n] for n in BASE_NAMES[:3]]]
            base[:3, :3] = Rotation.from_rotvec(d).as_matrix() @ self.base0[:3, :3]
            base[:3, 3] = self.base0[:3, 3] + x[[idx[n] for n in BASE_NAMES[3:]]]
        if TOOL_T_NAMES[0] in idx:
            tool[:3, 3] = self.tool0[:3, 3] + x[[idx[n] for n in TOOL_T_NAMES]]
        if TOOL_R_NAMES[0] in idx:
            d = x[[idx[n] for n in TOOL_R_NAMES]]
            tool[:3, :3] = self.tool0[:3, :3] @ Rotation.from_rotvec(d).as_matrix()
        return base, tool

    def frame_residuals(
        self, base: NDArray[np.float64], tool: NDArray[np.float64], w: float
    ) -> tuple[NDArray[np.float64], NDArray[np.float64] | None]:
        """Position residuals (n, 3) mm and orientation residuals (n, 3) rad times ``w``."""
        p = (self.Fp + self.FR @ tool[:3, 3]) @ base[:3, :3].T + base[:3, 3]
        rp = p - self.meas
        if self.R_meas is None:
            return rp, None
        R_pred = base[:3, :3] @ self.FR @ tool[:3, :3]
        ro = Rotation.from_matrix(self.R_meas @ np.swapaxes(R_pred, -1, -2)).as_rotvec()
        return rp, ro * w

    def residuals(
        self, x: NDArray[np.float64], w: float
    ) -> tuple[NDArray[np.float64], NDArray[np.float64] | None]:
        return self.frame_residuals(*self.frames(x), w)

    def fun(self, z: NDArray[np.float64], w: float) -> NDArray[np.float64]:
        rp, ro = self.residuals(self.scale * z, w)
        return rp.reshape(-1) if ro is None else np.concatenate([rp.reshape(-1), ro.reshape(-1)])

    def solve(self, z0: NDArray[np.float64], w: float, loss: str, f_scale_mm: float) -> Any:
        kw: dict[str, Any] = (
            {"method": "lm"} if loss == "linear" else {"method": "trf", "loss": loss}
        )
        if loss != "linear":
            kw["f_scale"] = f_scale_mm
        return least_squares(
            self.fun, z0, args=(w,), x_scale=1.0, xtol=1e-15, ftol=1e-15, gtol=1e-15, **kw
        )


def _solve(
    problem: _Problem,
    w: float,
    loss: str,
    f_scale_mm: float,
    reweight: bool,
) -> tuple[Any, float, int]:
    """(solution, orientation weight used, function evaluations). With ``reweight`` (6-DoF
    data, no weight given) a second solve uses w = s_pos / s_ori of the first solution."""
    k = len(problem.names)
    sol = problem.solve(np.zeros(k), w, loss, f_scale_mm)
    nfev = int(sol.nfev)
    if reweight:
        rp, ro = problem.residuals(problem.scale * sol.x, 1.0)
        assert ro is not None
        s_p, s_o = float(np.sqrt(np.mean(rp**2))), float(np.sqrt(np.mean(ro**2)))
        if s_p > 0 and s_o > 0:
            w = s_p / s_o
            sol = problem.solve(sol.x, w, loss, f_scale_mm)
            nfev += int(sol.nfev)
    if sol.status <= 0:
        J = sol.jac
        grad = np.abs(J.T @ sol.fun).max() / max(np.abs(J).max() * np.linalg.norm(sol.fun), 1e-300)
        if grad > 1e-8:
            raise CalibrationError("not_converged", f"least squares stopped: {sol.message}")
    return sol, w, nfev


def _weak(names: list[str], vt: NDArray[np.float64]) -> list[str]:
    """The parameters of the least determined direction (right singular vector)."""
    v = np.abs(vt[-1])
    return [names[i] for i in np.argsort(v)[::-1] if v[i] > 0.2]


def _identifiable_svd(
    names: list[str], J: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Singular values and right vectors of the column-normalised Jacobian; raises
    ``not_identifiable`` when the data do not determine a parameter combination."""
    norms = np.linalg.norm(J, axis=0)
    if np.any(norms == 0):
        dead = [names[i] for i in np.flatnonzero(norms == 0)]
        raise CalibrationError("not_identifiable", f"the data do not move {dead}", "measured")
    _, s, vt = np.linalg.svd(J / norms, full_matrices=False)
    if s[-1] < RANK_TOL * s[0]:
        raise CalibrationError(
            "not_identifiable",
            f"the data do not separate {_weak(names, vt)} (singular value ratio "
            f"{s[-1] / s[0]:.2g}); vary the flange orientation between points",
            "measured",
        )
    return s, vt


def _parameter_std(
    names: list[str], J: NDArray[np.float64], sol: Any, scale: NDArray[np.float64]
) -> dict[str, float]:
    """1-sigma per parameter (mm, deg) from sigma^2 (J^T J)^-1 in the solver's scaling."""
    dof = max(len(sol.fun) - len(names), 1)
    sigma2 = float(np.sum(sol.fun**2) / dof)
    cov_z = sigma2 * np.linalg.pinv(J.T @ J)
    to_iface = np.array([np.degrees(1.0) if n in _ANGLE else 1.0 for n in names])
    return {n: float(np.sqrt(cov_z[i, i]) * scale[i] * to_iface[i]) for i, n in enumerate(names)}


def register_campaign(
    robot: RobotKinematics,
    joints_deg: ArrayLike,
    measured_world_mm: ArrayLike,
    *,
    initial_tool: ArrayLike | None = None,
    measured_world_abc_deg: ArrayLike | None = None,
    initial_world_T_base: ArrayLike | None = None,
    estimate_base: bool = True,
    estimate_tool: bool = True,
    orientation_weight_mm_per_deg: float | None = None,
    loss: Literal["linear", "soft_l1", "huber"] = "linear",
    f_scale_mm: float = 0.5,
) -> Registration:
    """Estimate World_T_base and the tool from a campaign's points (module docstring).

    ``joints_deg`` (n, 6) axis values; ``measured_world_mm`` (n, 3) probe positions in the
    tracker frame; ``measured_world_abc_deg`` (n, 3) its orientation (KUKA A, B, C) or None;
    ``initial_tool`` W_T_T (4x4 or a pose) to start from (default identity; when the tool
    rotation is estimated it starts from the mean of the per-point rotations the measured
    orientations imply, since a probe's frame convention often differs from the mount's);
    ``initial_world_T_base`` (default: Kabsch fit of the nominal points to the measured ones).
    ``estimate_base=False`` keeps the initial World_T_base (then required);
    ``estimate_tool=False`` keeps the initial tool (e.g. a tool registered on another
    campaign). The tool rotation is estimated when orientations are given and
    ``estimate_tool``.

    Raises CalibrationError: ``degenerate`` (shapes, non-finite values, too few points),
    ``not_identifiable`` (the data do not determine a parameter: named in the detail),
    ``not_converged``.
    """
    t0 = time.perf_counter()
    q, meas, R_meas = _validated(robot, joints_deg, measured_world_mm, measured_world_abc_deg)
    if not (estimate_base or estimate_tool):
        raise CalibrationError("degenerate", "nothing to estimate", "estimate_base")

    F = fk_dh(robot, q)  # B_T_W per point: fixed, only base and tool move
    FR, Fp = F[:, :3, :3], F[:, :3, 3]
    tool0 = np.eye(4) if initial_tool is None else _matrix(initial_tool, "initial_tool")
    base0 = _initial_base(meas, FR, Fp, tool0, initial_world_T_base, estimate_base)
    if R_meas is not None and estimate_tool:
        # R_meas = R_b F_R R_tool: each point gives one tool rotation; start from their mean.
        per_point = np.swapaxes(base0[:3, :3] @ FR, -1, -2) @ R_meas
        tool0[:3, :3] = Rotation.from_matrix(per_point).mean().as_matrix()

    names = _parameter_names(estimate_base, estimate_tool, R_meas is not None)
    k = len(names)
    n_eq = 3 * len(q) * (2 if R_meas is not None else 1)
    if n_eq <= k:
        raise CalibrationError(
            "degenerate", f"{len(q)} points give {n_eq} equations for {k} parameters", "measured"
        )
    centred = Fp - Fp.mean(0)
    L = max(float(np.sqrt(np.mean(np.sum(centred**2, axis=1)))), 1.0)
    scale = np.array([1.0 / L if n in _ANGLE else 1.0 for n in names])
    problem = _Problem(base0, tool0, FR, Fp, meas, R_meas, names, scale)

    if orientation_weight_mm_per_deg is not None:
        if not orientation_weight_mm_per_deg > 0:
            raise CalibrationError(
                "degenerate", "orientation weight must be > 0", "orientation_weight_mm_per_deg"
            )
        w = float(orientation_weight_mm_per_deg) * 180.0 / np.pi
    else:
        w = L
    rp_before, _ = problem.residuals(np.zeros(k), w)
    reweight = R_meas is not None and orientation_weight_mm_per_deg is None
    sol, w, nfev = _solve(problem, w, loss, f_scale_mm, reweight)

    base, tool = problem.frames(scale * sol.x)
    if R_meas is None:
        base, tool = _polish_positions(names, base, tool, FR, Fp, meas)
    J = _jacobian(names, base, tool, FR, Fp, w, R_meas is not None) * scale
    s, vt = _identifiable_svd(names, J)
    std = _parameter_std(names, J, sol, scale)

    rp, ro = problem.frame_residuals(base, tool, 1.0)
    res = np.linalg.norm(rp, axis=1)
    ori_res = None if ro is None else np.degrees(np.linalg.norm(ro, axis=1))
    errors = campaign_errors(robot, base, tool, q, meas, measured_world_abc_deg)
    cond = float(s[0] / s[-1])
    warnings = []
    if cond > COND_WARN:
        warnings.append(
            f"condition number {cond:.3g} > {COND_WARN:g}: {_weak(names, vt)} are weakly "
            "determined (vary the flange orientation, or fix a known tool with "
            "estimate_tool=False)"
        )
    return Registration(
        world_T_base=base,
        tool=tool,
        estimated=tuple(names),
        std=std,
        residuals_mm=res,
        residual_mm=_stats(res),
        residual_before_mm=_stats(np.linalg.norm(rp_before, axis=1)),
        orientation_residuals_deg=ori_res,
        orientation_residual_deg=None if ori_res is None else _stats(ori_res),
        orientation_weight_mm_per_deg=None if R_meas is None else float(w * np.pi / 180.0),
        condition_number=cond,
        n_points=len(q),
        iterations=nfev,
        seconds=time.perf_counter() - t0,
        errors=errors,
        warnings=tuple(warnings),
    )
