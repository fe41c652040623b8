"""Hybrid error model (ours, beyond the seeds): kinematic identification, then an interpolating
model of what it leaves.

Step 1 identifies DH/base/tool corrections exactly as the ``kinematic`` kind does
(:mod:`app.compensation.kinematic`): the geometric part of the error, which a physical model
captures everywhere in the workspace with a few dozen parameters. Step 2 fits the residual
errors ``r = measured - identified FK = e - e_kin`` ({B}, mm), which hold what no rigid
geometry explains (gravity compliance, gear transmission errors, thermal drift, noise), with
a ``residual_model``: ``kriging`` (default; joint-space ordinary kriging, seed Sec. 2.1) or
``idw``. The prediction is the sum

    e(q) = [p_identified(q) - p_nominal(q)] + r_hat(q).

Why it should beat either alone: kriging alone must interpolate the whole error field, whose
geometric part varies by millimetres across the workspace, from scattered samples; after
step 1 it interpolates a field that is smaller (typically 3-10x) and, for compliance and gear
terms, smoother in few joints, so its interpolation error shrinks in proportion. The
kinematic model alone leaves the non-geometric residual untouched. Far from the training
samples the residual model reverts to its mean (kriging) or nearest values (IDW), so the
hybrid degrades to the kinematic model plus a bounded residual term.

How much of the residual is modelled is itself cross-validated: the residual kriging chooses
its variogram by leave-one-out CV (KrigingModel's default), so a residual that is mostly
tracker noise gets a nugget near the noise variance and a smooth predictor instead of an
interpolant of the noise. Measured (5-fold CV of the training job, wls -> loo residual
variogram): elm2018 RMS 0.048 -> 0.046 mm, max 0.180 -> 0.111 mm; li2023 (400 points) RMS
0.050 -> 0.048 mm, max 0.124 -> 0.119 mm. On the elm2018 bench, the test poses' largest
error is a corner of the box 20 deg from the nearest training sample, where the kinematic
part alone is 0.45 mm off; the residual kriging with the loo variogram carries the
neighbours' residual there (0.231 -> 0.047 mm, noise-free, bench pose 827 of the test set).

Parameters: those of the kinematic kind (``parameters``, ``include_base``, ``include_tool``,
``loss``, ``f_scale_mm``, ``extrapolation_factor`` default 3 as there, since beyond the
residual's correlation range the prediction is the kinematic one: measured, the hybrid's
held-out error equals the kinematic model's from 1.5x the training spacing on), plus
``residual_model`` ("kriging" | "idw") and ``residual_params`` (a dict passed to the residual
model and validated by it: errors name ``residual_params.<name>``; stored with its defaults
filled in).
The residual model may use its own ``input`` (joints, xyz or auto): its xyz input at
prediction is the nominal FK of the stored nominal robot and tool.

Artifact: the kinematic arrays plus the residual model's own artifact bytes (an npz inside the
npz, as a uint8 array: still no pickle).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from app.compensation.base import ErrorModel, ModelParamError, Param, choice_param
from app.compensation.idw import IDWModel
from app.compensation.kinematic import KINEMATIC_PARAMS, _NeedsKinematics
from app.compensation.kriging import KrigingModel

RESIDUAL_MODELS: dict[str, type[ErrorModel]] = {"kriging": KrigingModel, "idw": IDWModel}
_RESIDUAL_KEY = "residual_artifact"


def _residual_params(name: str, v: Any) -> dict[str, Any]:
    if v is None:
        return {}
    if not isinstance(v, Mapping):
        raise ModelParamError(name, f"must be an object, got {type(v).__name__}")
    return dict(v)


class HybridErrorModel(_NeedsKinematics):
    """Kinematic identification + kriging (or IDW) of the residual errors."""

    kind: ClassVar[str] = "hybrid"
    PARAMS: ClassVar[dict[str, Param]] = {
        **KINEMATIC_PARAMS,
        "residual_model": Param(
            "kriging", choice_param(*RESIDUAL_MODELS), "model of the residual after kinematics"
        ),
        "residual_params": Param(
            {}, _residual_params, "parameters of the residual model (its own defaults otherwise)"
        ),
    }

    def __init__(self, params: Mapping[str, Any] | None = None) -> None:
        super().__init__(params)
        cls = RESIDUAL_MODELS[self.params["residual_model"]]
        try:
            self.params["residual_params"] = cls(self.params["residual_params"]).params
        except ModelParamError as exc:
            raise ModelParamError(f"residual_params.{exc.field}", exc.reason) from None
        self.residual: ErrorModel | None = None

    def min_samples(self) -> int:
        return max(super().min_samples(), 3)

    def _fit_inputs(self, X: NDArray[np.float64], errors_mm: NDArray[np.float64]) -> None:
        self._identify(X, errors_mm)
        assert self.identified is not None and self._fit_xyz is not None
        residual = errors_mm - self.identified.error(X)
        cls = RESIDUAL_MODELS[self.params["residual_model"]]
        self.residual = cls(self.params["residual_params"]).fit(X, self._fit_xyz, residual)
        norms = np.linalg.norm(residual, axis=1)
        self.diagnostics["residual"] = {
            "kind": self.residual.kind,
            "input": self.residual.input_space,
            "training_residual_mm": {
                "mean": float(norms.mean()),
                "max": float(norms.max()),
                "rms": float(np.sqrt(np.mean(norms**2))),
            },
            "diagnostics": self.residual.diagnostics,
        }

    def _predict_inputs(self, X: NDArray[np.float64]) -> NDArray[np.float64]:
        assert self.identified is not None and self.residual is not None
        kin = self.identified.error(X)
        # Only the residual's own input space is read; xyz is the nominal FK it was trained on.
        xyz = self.identified.nominal_xyz(X) if self.residual.input_space == "xyz" else None
        return kin + self.residual.predict(X, xyz)

    def _state(self) -> tuple[dict[str, NDArray[Any]], dict[str, Any]]:
        assert self.identified is not None and self.residual is not None
        arrays: dict[str, NDArray[Any]] = dict(self.identified.to_arrays())
        arrays[_RESIDUAL_KEY] = np.frombuffer(self.residual.to_bytes(), dtype=np.uint8)
        return arrays, {"residual_kind": self.residual.kind}

    def _restore(self, arrays: Mapping[str, NDArray[Any]], meta: Mapping[str, Any]) -> None:
        self._restore_kinematics(arrays)
        cls = RESIDUAL_MODELS[meta["residual_kind"]]
        self.residual = cls.from_bytes(arrays[_RESIDUAL_KEY].tobytes())
