"""The identified kinematic model as a compensator (Li et al. 2023, Ref. [13]; ELM paper's
"kinematic calibration" baseline): predicted error = identified FK(q) - nominal FK(q).

Training: the measured TCP positions of the campaign are ``nominal_xyz + errors`` (robot base
frame {B}, mm). :func:`app.calibration.identification.identify` fits DH corrections (with
Hayati's beta on nearly parallel axes), a base correction {B} -> DH frame 0 and the tool
translation to them, starting from the controller's nominal robot and the campaign tool
(the constructor's ``kinematics=(robot, tool)``, required by ``fit``). The model then
predicts, in {B},

    e(q) = p_identified(q) - p_nominal(q),

both positions by :func:`app.kinematics.dh.fk_dh`, each with its own tool (identified W_T_T
and the campaign's W_T_T). The nominal positions passed to ``fit`` must be the nominal FK of
the given robot and tool: a difference above ``NOMINAL_TOLERANCE_MM`` means the robot or tool
does not match the campaign and is refused (ModelFitError) rather than learnt as error.

Parameters: ``parameters`` ("auto": every identifiable DH/base/tool correction, chosen by the
rank analysis of the identification Jacobian; or an explicit list of names such as
``["theta2", "a3", "beta2"]``), ``include_base`` (True), ``include_tool`` (True), ``loss``
("linear" Levenberg-Marquardt, or the robust "soft_l1" / "huber" with inlier scale
``f_scale_mm``, default 0.1 mm), ``extrapolation_factor`` (default 3, see below). ``input`` is
fixed to "joints": FK needs the joints.

Extrapolation threshold (joint space, degrees, as every model): ``extrapolation_factor`` x the
largest nearest-neighbour spacing of the training joints, with a default factor of 3 instead of
the interpolating models' 2. A kinematic model does not fall back to a mean away from the data
as kriging or IDW do, and on purely geometric errors it is exact everywhere; but the
non-geometric errors (gravity compliance, gears) that the identification absorbed into its
parameters on the training region are extrapolated wrongly, and merged parameters are right
only as combinations for the configurations the data cover. Measured on the elm2018 true
robot (``bench/model_comparison.py``, "extrapolation"): the held-out error grows with the
distance to the nearest training sample for every kind, the kinematic model's about 1.5x
slower than kriging's, so kinematic at 3x the spacing is about as accurate as kriging at its
accepted 2x (RMS ~1.3 mm there, in-sample ~0.2 mm). A finite threshold refuses another arm
configuration or an unmeasured part of the workspace; inf would accept millimetre errors.

Artifact: the nominal and the identified DH rows (a, d, alpha, theta_offset, direction, beta),
joint limits, base_T_0 and tools are stored as float arrays, so a restored model predicts
without the constructor's ``kinematics``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property
from typing import Any, ClassVar, Self

import numpy as np
from numpy.typing import ArrayLike, NDArray

from app.calibration.errors import CalibrationError
from app.calibration.identification import identify, parameter_names, tcp_jacobian
from app.compensation.base import (
    ErrorModel,
    ModelFitError,
    ModelParamError,
    Param,
    choice_param,
    float_param,
)
from app.compensation.kernels import JointPredictor, KinematicParts
from app.kinematics import fk_kernels
from app.kinematics.dh import DHJoint, RobotKinematics, fk_dh

NOMINAL_TOLERANCE_MM = 0.01
"""Largest accepted |nominal_xyz - fk_dh(robot, q, tool)| at fit (mm): far above rounding
(~1e-12 mm), far below tracker noise, so a mismatch means a wrong robot or tool."""

KINEMATIC_EXTRAPOLATION_FACTOR = 3.0
"""Default ``extrapolation_factor`` of the kinematic and hybrid kinds (see module docstring)."""

MIN_SAMPLES = 12
"""3 x 12 = 36 equations exceed the at most 33 candidate corrections (6 base, 3 tool, 24 DH)."""

_DH_COLUMNS = ("a", "d", "alpha", "theta_offset", "direction", "beta")


def _bool_param(name: str, v: Any) -> bool:
    if not isinstance(v, (bool, np.bool_)):
        raise ModelParamError(name, f"must be true or false, got {v!r}")
    return bool(v)


def _parameters_param(name: str, v: Any) -> str | tuple[str, ...]:
    if v == "auto":
        return "auto"
    if isinstance(v, str) or not isinstance(v, (list, tuple)) or not v:
        raise ModelParamError(name, f'must be "auto" or a non-empty list of names, got {v!r}')
    if not all(isinstance(n, str) for n in v):
        raise ModelParamError(name, "every parameter name must be a string")
    if len(set(v)) != len(v):
        raise ModelParamError(name, "parameter names repeat")
    return tuple(v)


KINEMATIC_PARAMS: dict[str, Param] = {
    "input": Param("joints", choice_param("joints"), "joints (deg): FK needs them"),
    "parameters": Param(
        "auto", _parameters_param, '"auto" (rank analysis) or a list of correction names'
    ),
    "include_base": Param(True, _bool_param, "identify the base correction {B} -> DH frame 0"),
    "include_tool": Param(True, _bool_param, "identify the tool translation"),
    "loss": Param("linear", choice_param("linear", "soft_l1", "huber"), "least-squares loss"),
    "f_scale_mm": Param(0.1, float_param(0.0, lo_open=True), "inlier scale of robust losses"),
    "extrapolation_factor": Param(
        KINEMATIC_EXTRAPOLATION_FACTOR,
        float_param(0.0, lo_open=True),
        "threshold = factor x largest nearest-neighbour joint spacing (3: physical model)",
    ),
}


# ----------------------------------------------------------------------------- storage


def robot_to_arrays(robot: RobotKinematics) -> dict[str, NDArray[np.float64]]:
    """DH rows (n, 6: a, d, alpha, theta_offset, direction, beta), limits (n, 2), base_T_0."""
    return {
        "dh": np.column_stack([robot.array(c) for c in _DH_COLUMNS]),
        "limits": robot.limits.copy(),
        "base_T_0": np.array(robot.base_T_0, dtype=float),
    }


def robot_from_arrays(
    dh: NDArray[np.float64], limits: NDArray[np.float64], base_T_0: NDArray[np.float64]
) -> RobotKinematics:
    """Inverse of :func:`robot_to_arrays` (exact: float64 values are copied, not recomputed)."""
    joints = tuple(
        DHJoint(
            a=float(a),
            d=float(d),
            alpha=float(al),
            theta_offset=float(off),
            direction=round(float(dr)),
            beta=float(be),
        )
        for a, d, al, off, dr, be in np.asarray(dh, dtype=float)
    )
    lims = tuple((float(lo), float(hi)) for lo, hi in np.asarray(limits, dtype=float))
    return RobotKinematics(joints=joints, joint_limits_deg=lims, base_T_0=np.array(base_T_0))


def _tcp_xyz(
    robot: RobotKinematics, dh: NDArray[np.float64], tool: NDArray[np.float64], joints: ArrayLike
) -> NDArray[np.float64]:
    """``fk_dh(robot, joints, tool)[..., :3, 3]`` by the compiled DH product (``dh`` =
    ``fk_kernels.dh_table(robot)``): one configuration costs ~1 us instead of ~100, and
    these models answer /compensate. Tested against fk_dh."""
    q = np.asarray(joints, dtype=float)
    flat = np.ascontiguousarray(q.reshape(-1, q.shape[-1]))
    xyz = fk_kernels.tcp_positions(dh, robot.base_T_0, tool, flat)
    return xyz.reshape(*q.shape[:-1], 3)


@dataclass(frozen=True)
class IdentifiedKinematics:
    """Nominal and identified robot + tool; the error they predict in the base frame {B}."""

    nominal: RobotKinematics
    nominal_tool: NDArray[np.float64]
    """Campaign W_T_T (4x4, mm) the controller uses."""
    identified: RobotKinematics
    """Identified DH (+ beta), base_T_0 including the identified base correction."""
    identified_tool: NDArray[np.float64]
    """Identified W_T_T (rotation kept from the campaign tool)."""
    names: tuple[str, ...] = ()
    """The identified corrections (order of ``covariance``); empty: not kept (older artifact)."""
    values: tuple[float, ...] = ()
    """Their identified values (mm or deg)."""
    covariance: NDArray[np.float64] | None = None
    """(k, k) identification covariance of the corrections in mm and rad; None: not kept."""
    sigma_mm: float = float("nan")
    """Residual noise sigma per coordinate (mm) of the identification."""

    def error_cov(self, joints_deg: ArrayLike) -> NDArray[np.float64] | None:
        """(m, 3, 3) mm^2: the identification covariance propagated to the predicted
        position, ``J C J^T`` (:func:`app.calibration.identification.tcp_jacobian`); None
        when the covariance was not kept."""
        if self.covariance is None or not self.names:
            return None
        J = tcp_jacobian(self.nominal, self.nominal_tool, self.names, self.values, joints_deg)
        return np.einsum("mik,kl,mjl->mij", J, self.covariance, J)

    @cached_property
    def _dh_tables(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The nominal and identified rows as the compiled FK reads them (built once)."""
        return fk_kernels.dh_table(self.nominal), fk_kernels.dh_table(self.identified)

    def nominal_xyz(self, joints_deg: ArrayLike) -> NDArray[np.float64]:
        """Nominal TCP positions (m, 3) mm in {B}: what the controller believes."""
        return _tcp_xyz(self.nominal, self._dh_tables[0], self.nominal_tool, joints_deg)

    def identified_xyz(self, joints_deg: ArrayLike) -> NDArray[np.float64]:
        """TCP positions (m, 3) mm in {B} the identified model predicts."""
        return _tcp_xyz(self.identified, self._dh_tables[1], self.identified_tool, joints_deg)

    def error(self, joints_deg: ArrayLike) -> NDArray[np.float64]:
        """Predicted error (m, 3) mm in {B}: identified FK - nominal FK."""
        q = np.asarray(joints_deg, dtype=float)
        flat = np.ascontiguousarray(q.reshape(-1, q.shape[-1]))
        dh_a, base_a, tool_a, dh_b, base_b, tool_b = self.compiled_parts()
        e = fk_kernels.tcp_position_difference(dh_a, base_a, tool_a, dh_b, base_b, tool_b, flat)
        return e.reshape(*q.shape[:-1], 3)

    def compiled_parts(self) -> KinematicParts:
        """``(dh_a, base_a, tool_a, dh_b, base_b, tool_b)`` of :meth:`error` for the compiled
        fixed point (``app.compensation.kernels.JointPredictor``): identified, then nominal."""
        dh_nominal, dh_identified = self._dh_tables
        return (
            dh_identified, self.identified.base_T_0, self.identified_tool,
            dh_nominal, self.nominal.base_T_0, self.nominal_tool,
        )  # fmt: skip

    def to_arrays(self) -> dict[str, NDArray[np.float64]]:
        out = {f"nominal_{k}": v for k, v in robot_to_arrays(self.nominal).items()}
        out |= {f"identified_{k}": v for k, v in robot_to_arrays(self.identified).items()}
        out["nominal_tool"] = np.array(self.nominal_tool, dtype=float)
        out["identified_tool"] = np.array(self.identified_tool, dtype=float)
        if self.covariance is not None and self.names:
            out["ident_covariance"] = np.asarray(self.covariance, dtype=float)
            out["ident_values"] = np.asarray(self.values, dtype=float)
            out["ident_names"] = np.array(self.names, dtype=str)
            out["ident_sigma_mm"] = np.array([self.sigma_mm])
        return out

    @classmethod
    def from_arrays(cls, arrays: Mapping[str, NDArray[Any]]) -> Self:
        def robot(prefix: str) -> RobotKinematics:
            return robot_from_arrays(
                arrays[f"{prefix}_dh"], arrays[f"{prefix}_limits"], arrays[f"{prefix}_base_T_0"]
            )

        kept = "ident_covariance" in arrays
        return cls(
            nominal=robot("nominal"),
            nominal_tool=np.array(arrays["nominal_tool"], dtype=float),
            identified=robot("identified"),
            identified_tool=np.array(arrays["identified_tool"], dtype=float),
            names=tuple(str(n) for n in arrays["ident_names"]) if kept else (),
            values=tuple(float(v) for v in arrays["ident_values"]) if kept else (),
            covariance=np.array(arrays["ident_covariance"], dtype=float) if kept else None,
            sigma_mm=float(arrays["ident_sigma_mm"][0]) if kept else float("nan"),
        )


def identify_kinematics(
    robot: RobotKinematics,
    tool: NDArray[np.float64],
    joints_deg: NDArray[np.float64],
    nominal_xyz_mm: NDArray[np.float64],
    errors_mm: NDArray[np.float64],
    params: Mapping[str, Any],
) -> tuple[IdentifiedKinematics, dict[str, Any]]:
    """Identify from measured = nominal + errors ({B}, mm); diagnostics as a JSON-able dict.

    Raises ModelFitError when the nominal positions do not match ``robot``/``tool`` or the
    identification fails (its CalibrationError code is in the message).
    """
    p_fk = fk_dh(robot, joints_deg, tool)[:, :3, 3]
    mismatch = float(np.linalg.norm(p_fk - nominal_xyz_mm, axis=1).max())
    if mismatch > NOMINAL_TOLERANCE_MM:
        raise ModelFitError(
            f"nominal_xyz_mm differs from the nominal FK of the given robot and tool by up to "
            f"{mismatch:.4g} mm (> {NOMINAL_TOLERANCE_MM} mm): the kinematics given got the wrong "
            "robot or tool for this campaign"
        )
    if params["parameters"] != "auto":
        # identify() indexes joints by the name's number: refuse names of absent joints here.
        known = set(parameter_names(robot)) | {
            f"{k}{i}"
            for k in ("theta", "d", "a", "alpha", "beta")
            for i in range(1, robot.n_joints + 1)
        }
        unknown = [n for n in params["parameters"] if n not in known]
        if unknown:
            raise ModelFitError(
                f"unknown kinematic parameters {unknown} for a {robot.n_joints}-joint robot; "
                f"candidates: {parameter_names(robot)}"
            )
    measured = nominal_xyz_mm + errors_mm
    try:
        res = identify(
            robot,
            joints_deg,
            measured,
            tool,
            parameters=params["parameters"]
            if params["parameters"] == "auto"
            else list(params["parameters"]),
            include_base=params["include_base"],
            include_tool=params["include_tool"],
            loss=params["loss"],
            f_scale_mm=params["f_scale_mm"],
        )
    except CalibrationError as exc:
        raise ModelFitError(f"kinematic identification failed ({exc.code}): {exc.detail}") from exc
    ident = IdentifiedKinematics(
        nominal=robot,
        nominal_tool=np.array(tool, dtype=float),
        identified=res.robot,
        identified_tool=np.array(res.tool, dtype=float),
        names=tuple(res.identified),
        values=tuple(float(res.values[n]) for n in res.identified),
        covariance=np.asarray(res.covariance, dtype=float),
        sigma_mm=float(res.sigma_mm),
    )
    diagnostics = {
        "identified": list(res.identified),
        "values": res.values,
        "std": res.std,
        "dropped": res.dropped,
        "condition_number": res.condition_number,
        "iterations": res.iterations,
        "identification_seconds": res.seconds,
        "sigma_mm": res.sigma_mm,
        "residual_before_mm": res.residual_before,
        "residual_after_mm": res.residual_after,
        "nominal_mismatch_max_mm": mismatch,
    }
    return ident, diagnostics


# ----------------------------------------------------------------------------- the model


class _NeedsKinematics(ErrorModel):
    """Shared by kinds built on an identification: keeps the nominal xyz of the current fit
    (``_fit_inputs`` only sees the joints) and the identified kinematics."""

    needs_kinematics: ClassVar[bool] = True
    default_input: ClassVar[str] = "joints"

    def __init__(
        self,
        params: Mapping[str, Any] | None = None,
        *,
        kinematics: tuple[RobotKinematics, ArrayLike] | None = None,
    ) -> None:
        super().__init__(params, kinematics=kinematics)
        self.identified: IdentifiedKinematics | None = None
        self._fit_xyz: NDArray[np.float64] | None = None

    def min_samples(self) -> int:
        return MIN_SAMPLES

    def fit(
        self,
        joints_deg: ArrayLike,
        nominal_xyz_mm: ArrayLike,
        errors_mm: ArrayLike,
        *,
        sample_regions: ArrayLike | None = None,
    ) -> Self:
        self._fit_xyz = np.asarray(nominal_xyz_mm, dtype=float)
        try:
            return super().fit(joints_deg, nominal_xyz_mm, errors_mm, sample_regions=sample_regions)
        finally:
            self._fit_xyz = None

    def _identify(self, X: NDArray[np.float64], errors_mm: NDArray[np.float64]) -> None:
        assert self.kinematics is not None and self._fit_xyz is not None  # checked by fit
        robot, tool = self.kinematics
        self.identified, diag = identify_kinematics(
            robot, tool, X, self._fit_xyz, errors_mm, self.params
        )
        self.diagnostics["kinematic"] = diag

    def _restore_kinematics(self, arrays: Mapping[str, NDArray[Any]]) -> None:
        self.identified = IdentifiedKinematics.from_arrays(arrays)
        self.kinematics = (self.identified.nominal, self.identified.nominal_tool)


class KinematicErrorModel(_NeedsKinematics):
    """Identified DH + base + tool model; e(q) = identified FK - nominal FK ({B}, mm)."""

    kind: ClassVar[str] = "kinematic"
    PARAMS: ClassVar[dict[str, Param]] = KINEMATIC_PARAMS

    def _fit_inputs(self, X: NDArray[np.float64], errors_mm: NDArray[np.float64]) -> None:
        self._identify(X, errors_mm)

    def _predict_inputs(self, X: NDArray[np.float64]) -> NDArray[np.float64]:
        assert self.identified is not None
        return self.identified.error(X)

    def _build_joint_predictor(self) -> JointPredictor | None:
        assert self.identified is not None
        return JointPredictor.of(self._XT_train, kinematics=self.identified.compiled_parts())

    @property
    def uncertainty_method(self) -> str:
        """The identification covariance propagated through the Jacobian plus the residual
        noise (``propagated_covariance``); the stand-in for artifacts without it."""
        if self.identified is not None and self.identified.covariance is not None:
            return "propagated_covariance"
        return "distance_standin"

    def _raw_cov_inputs(self, X: NDArray[np.float64]) -> NDArray[np.float64] | None:
        """``J C J^T + sigma^2 I`` (m, 3, 3) mm^2 at joints X (module doc of
        :mod:`app.compensation.uncertainty`), or None (the stand-in)."""
        if self.identified is None:
            return None
        cov = self.identified.error_cov(X)
        if cov is None:
            return None
        s2 = self.identified.sigma_mm**2 if np.isfinite(self.identified.sigma_mm) else 0.0
        return cov + s2 * np.eye(3)[None]

    def _state(self) -> tuple[dict[str, NDArray[Any]], dict[str, Any]]:
        assert self.identified is not None
        return self.identified.to_arrays(), {}

    def _restore(self, arrays: Mapping[str, NDArray[Any]], meta: Mapping[str, Any]) -> None:
        self._restore_kinematics(arrays)
