"""Hybrid error model (ours, beyond the seeds): kinematic identification, then an interpolating
model of what it leaves.

Step 1 identifies DH/base/tool corrections exactly as the ``kinematic`` kind does
(:mod:`app.compensation.kinematic`): the geometric part of the error, which a physical model
captures everywhere in the workspace with a few dozen parameters. Step 2 fits the residual
errors ``r = measured - identified FK = e - e_kin`` ({B}, mm), which hold what no rigid
geometry explains (gravity compliance, gear transmission errors, thermal drift, noise), with
a ``residual_model``: ``kriging`` (default; joint-space ordinary kriging, Li et al. 2023, Sec. 2.1),
``idw`` or ``gp-ard`` (a GP with one length scale per joint and error axis,
:mod:`app.compensation.gp`). The prediction is the sum

    e(q) = [p_identified(q) - p_nominal(q)] + r_hat(q).

Why it should beat either alone: kriging alone must interpolate the whole error field, whose
geometric part varies by millimetres across the workspace, from scattered samples; after
step 1 it interpolates a field that is smaller (typically 3-10x) and, for compliance and gear
terms, smoother in few joints, so its interpolation error shrinks in proportion. The
kinematic model alone leaves the non-geometric residual untouched. Far from the training
samples the residual model reverts to its mean (kriging) or nearest values (IDW), so the
hybrid degrades to the kinematic model plus a bounded residual term.

Per region (``residual_per_region``, default false): when the training samples carry the
regions their campaigns sampled (the trainer passes them to ``fit``), step 2 fits
one residual model per region, each with its own variogram and mean, as Li et al. 2023's regional
kriging does; a query takes the residual model of its nearest training sample's region (joint
space). Step 1 stays one identification over every region: the geometry is the same robot's
everywhere. One residual model serves all samples when there are no labels, a single region,
or a region with fewer than MIN_REGION_SAMPLES samples (said in the diagnostics). Why off by
default, measured on the li2023 bench (``python bench/accuracy.py --scenario li2023
--model-error``, noise-free model error max per region, pooled -> per region): 0.018 -> 0.043,
0.015 -> 0.025, 0.007 -> 0.012, 0.008 -> 0.014 mm. The regions lie apart in joint space, so
the pooled residual kriging is already local; what pooling adds is a variogram chosen from
400 samples instead of 100.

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

``residual_model="auto"`` chooses the residual among gp-ard, kriging and IDW (each with its
own defaults) by the mean held-out residual on a seeded ``residual_holdout`` share (default
0.2) of the training samples; ``diagnostics["residual_selection"]`` records the choice and
every candidate's holdout scores (see :meth:`HybridErrorModel._select_residual`).

Artifact: the kinematic arrays plus the residual model's own artifact bytes (an npz inside the
npz, as a uint8 array: still no pickle).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from app.compensation import kernels
from app.compensation.base import ErrorModel, ModelParamError, Param, choice_param, float_param
from app.compensation.gp import GPModel
from app.compensation.idw import IDWModel
from app.compensation.kernels import JointPredictor
from app.compensation.kinematic import KINEMATIC_PARAMS, _bool_param, _NeedsKinematics
from app.compensation.kriging import KrigingModel
from app.kinematics.dh import RobotKinematics

RESIDUAL_MODELS: dict[str, type[ErrorModel]] = {
    "kriging": KrigingModel,
    "idw": IDWModel,
    "gp-ard": GPModel,
}
AUTO_CANDIDATES = ("gp-ard", "kriging", "idw")
"""Residual kinds ``residual_model="auto"`` compares, in this order (ties go to the first)."""
_RESIDUAL_KEY = "residual_artifact"
MIN_REGION_SAMPLES = 10
"""Fewest samples a region needs for a residual model of its own."""


def _residual_params(name: str, v: Any) -> dict[str, Any]:
    if v is None:
        return {}
    if not isinstance(v, Mapping):
        raise ModelParamError(name, f"must be an object, got {type(v).__name__}")
    return dict(v)


class HybridErrorModel(_NeedsKinematics):
    """Kinematic identification + kriging (or IDW) of the residual errors."""

    kind: ClassVar[str] = "hybrid"
    uses_sample_regions: ClassVar[bool] = True
    PARAMS: ClassVar[dict[str, Param]] = {
        **KINEMATIC_PARAMS,
        "residual_model": Param(
            "kriging",
            choice_param(*RESIDUAL_MODELS, "auto"),
            "model of the residual after kinematics; auto: chosen on a holdout of the training set",
        ),
        "residual_holdout": Param(
            0.2,
            float_param(0.05, 0.5),
            "share of the training samples held out to choose the residual (auto)",
        ),
        "residual_params": Param(
            {}, _residual_params, "parameters of the residual model (its own defaults otherwise)"
        ),
        "residual_per_region": Param(
            False,
            _bool_param,
            "one residual model per region when the training samples carry regions",
        ),
    }

    def __init__(
        self,
        params: Mapping[str, Any] | None = None,
        *,
        kinematics: tuple[RobotKinematics, ArrayLike] | None = None,
    ) -> None:
        super().__init__(params, kinematics=kinematics)
        if self.params["residual_model"] == "auto":
            if self.params["residual_params"]:
                raise ModelParamError(
                    "residual_params", "must be empty with residual_model auto (own defaults)"
                )
        else:
            cls = RESIDUAL_MODELS[self.params["residual_model"]]
            try:
                self.params["residual_params"] = cls(self.params["residual_params"]).params
            except ModelParamError as exc:
                raise ModelParamError(f"residual_params.{exc.field}", exc.reason) from None
        self.residuals: list[ErrorModel] = []
        """One residual model, or one per region (``residual_regions``)."""
        self.residual_regions: list[int] | None = None
        """Region id of each residual model; None: one model for every sample."""
        self._sample_group = np.zeros(0, dtype=np.int64)
        """Index into ``residuals`` of each training sample (the nearest one routes a query)."""

    @property
    def residual(self) -> ErrorModel:
        """The residual model (the first region's when there is one per region)."""
        return self.residuals[0]

    def min_samples(self) -> int:
        # auto: a holdout of at least one sample and three left to fit each candidate
        return max(super().min_samples(), 5 if self.params["residual_model"] == "auto" else 3)

    def _groups(self, n: int) -> tuple[list[int] | None, NDArray[np.int64]]:
        """(region ids, group index per sample) of the per-region residuals, or (None, zeros)
        when there is one residual model: per region off, no labels, a single region, or a
        region with fewer than MIN_REGION_SAMPLES samples (said in the diagnostics)."""
        labels = self.sample_regions
        one = (None, np.zeros(n, dtype=np.int64))
        if not self.params["residual_per_region"] or labels is None:
            return one
        ids, group, counts = np.unique(labels, return_inverse=True, return_counts=True)
        if len(ids) < 2:
            return one
        if counts.min() < MIN_REGION_SAMPLES:
            small = [int(r) for r, c in zip(ids, counts, strict=True) if c < MIN_REGION_SAMPLES]
            self.diagnostics["residual_per_region"] = (
                f"one residual model for all regions: region(s) {small} have fewer than "
                f"{MIN_REGION_SAMPLES} samples"
            )
            return one
        return [int(r) for r in ids], group.astype(np.int64)

    def _fit_inputs(self, X: NDArray[np.float64], errors_mm: NDArray[np.float64]) -> None:
        self._identify(X, errors_mm)
        assert self.identified is not None and self._fit_xyz is not None
        residual = errors_mm - self.identified.error(X)
        self.residual_regions, self._sample_group = self._groups(len(X))
        if self.params["residual_model"] == "auto":
            make, selection = self._select_residual(X, self._fit_xyz, residual)
        else:
            cls = RESIDUAL_MODELS[self.params["residual_model"]]

            def make() -> ErrorModel:
                return cls(self.params["residual_params"])

            selection = None
        self.residuals = [
            make().fit(X[idx], self._fit_xyz[idx], residual[idx]) for idx in self._group_indices()
        ]
        self.diagnostics["residual"] = self._residual_diagnostics(residual)
        if selection is not None:
            self.diagnostics["residual_selection"] = selection

    def _select_residual(
        self, X: NDArray[np.float64], xyz: NDArray[np.float64], residual: NDArray[np.float64]
    ) -> tuple[Callable[[], ErrorModel], dict[str, Any]]:
        """The residual kind of AUTO_CANDIDATES with the lowest mean held-out |r - r_hat| (mm):
        each is fitted (own defaults) on the training samples less a seeded random
        ``residual_holdout`` share and scored on that share; the winner is then fitted afresh
        on every sample, exactly as ``residual_model=<winner>`` would be (a gp-ard winner that
        kept its holdout fit's hyper-parameters was measured worse held out on the real UR10
        planes split: docs/benchmarks.md). One holdout, not k folds: the kriging and GP
        fits factorize n x n systems, k of them would multiply the training time by k.
        Returns (a factory of the unfitted winner, the selection record)."""
        n = len(X)
        perm = np.random.default_rng(0).permutation(n)
        n_out = max(1, round(self.params["residual_holdout"] * n))
        out, keep = np.sort(perm[:n_out]), np.sort(perm[n_out:])
        scores: dict[str, dict[str, float]] = {}
        for kind in AUTO_CANDIDATES:
            t0 = time.perf_counter()
            model = RESIDUAL_MODELS[kind]().fit(X[keep], xyz[keep], residual[keep])
            d = np.linalg.norm(model.predict(X[out], xyz[out]) - residual[out], axis=1)
            scores[kind] = {
                "holdout_mean_mm": float(d.mean()),
                "holdout_rms_mm": float(np.sqrt(np.mean(d**2))),
                "holdout_max_mm": float(d.max()),
                "fit_s": time.perf_counter() - t0,
            }
        chosen = min(AUTO_CANDIDATES, key=lambda k: scores[k]["holdout_mean_mm"])

        def make() -> ErrorModel:
            return RESIDUAL_MODELS[chosen]()

        record = {
            "chosen": chosen,
            "criterion": "mean |residual - prediction| on a holdout, mm",
            "n_holdout": n_out,
            "n_fit": n - n_out,
            "seed": 0,
            "scores": scores,
        }
        return make, record

    def _group_indices(self) -> list[NDArray[np.int64]]:
        k = 1 if self.residual_regions is None else len(self.residual_regions)
        return [np.flatnonzero(self._sample_group == g) for g in range(k)]

    def _residual_diagnostics(self, residual: NDArray[np.float64]) -> dict[str, Any]:
        def summary(model: ErrorModel, r: NDArray[np.float64]) -> dict[str, Any]:
            norms = np.linalg.norm(r, axis=1)
            return {
                "kind": model.kind,
                "input": model.input_space,
                "training_residual_mm": {
                    "mean": float(norms.mean()),
                    "max": float(norms.max()),
                    "rms": float(np.sqrt(np.mean(norms**2))),
                },
                "diagnostics": model.diagnostics,
            }

        out = summary(self.residual, residual)
        if self.residual_regions is not None:
            out["regions"] = {
                str(rid): summary(m, residual[idx])
                for rid, m, idx in zip(
                    self.residual_regions, self.residuals, self._group_indices(), strict=True
                )
            }
            # the top level summarises every sample; each region's model has its own entry
            inputs = {m.input_space for m in self.residuals}
            out.update(input=inputs.pop() if len(inputs) == 1 else "per region", diagnostics=None)
        return out

    def _predict_inputs(self, X: NDArray[np.float64]) -> NDArray[np.float64]:
        assert self.identified is not None and self.residuals
        out = self.identified.error(X)
        if len(self.residuals) == 1:
            return out + self._residual_at(self.residuals[0], X)
        # a query takes the residual model of its nearest training sample's region
        group = self._sample_group[kernels.nearest_index(self._XT_train, np.ascontiguousarray(X))]
        for g, model in enumerate(self.residuals):
            rows = np.flatnonzero(group == g)
            if len(rows):
                out[rows] += self._residual_at(model, X[rows])
        return out

    def _build_joint_predictor(self) -> JointPredictor | None:
        """Identified kinematics + the residual's dual form, when there is one joint-space
        kriging residual (per-region residuals and IDW take the general loop)."""
        assert self.identified is not None
        if len(self.residuals) != 1 or not isinstance(self.residual, KrigingModel):
            return None
        if self.residual.input_space != "joints":
            return None
        return JointPredictor.of(
            self._XT_train, self.residual.dual_form(), self.identified.compiled_parts()
        )

    @property
    def uncertainty_method(self) -> str:
        """The residual model's variance where it has one ("residual_kriging_variance",
        with the identification covariance propagated on top), else the stand-in."""
        if self.residuals and self.residuals[0].uncertainty_method == "kriging_variance":
            return "residual_kriging_variance"
        return "distance_standin"

    def _raw_variance_inputs(self, X: NDArray[np.float64]) -> NDArray[np.float64] | None:
        """The residual model's raw variances (m, 3) mm^2 (the region's for a query routed as
        in :meth:`_predict_inputs`), or None (the stand-in)."""
        if self.uncertainty_method == "distance_standin":
            return None
        assert self.identified is not None

        def at(model: ErrorModel, Xg: NDArray[np.float64]) -> NDArray[np.float64]:
            xyz = self.identified.nominal_xyz(Xg) if model.input_space == "xyz" else None  # type: ignore[union-attr]
            cov = model.predict_cov(Xg, xyz, raw=True).reshape(-1, 3, 3)
            return np.diagonal(cov, axis1=1, axis2=2).copy()

        if len(self.residuals) == 1:
            return at(self.residuals[0], X)
        out = np.empty((len(X), 3))
        group = self._sample_group[kernels.nearest_index(self._XT_train, np.ascontiguousarray(X))]
        for g, model in enumerate(self.residuals):
            rows = np.flatnonzero(group == g)
            if len(rows):
                out[rows] = at(model, X[rows])
        return out

    def _raw_cov_inputs(self, X: NDArray[np.float64]) -> NDArray[np.float64] | None:
        """The residual model's variances (diagonal) plus the identification covariance
        propagated through the Jacobian, ``J C J^T`` (when the artifact keeps it), mm^2."""
        cov = super()._raw_cov_inputs(X)
        if cov is None or self.identified is None:
            return cov
        ident = self.identified.error_cov(X)
        return cov if ident is None else cov + ident

    def _residual_at(self, model: ErrorModel, X: NDArray[np.float64]) -> NDArray[np.float64]:
        assert self.identified is not None
        # Only the residual's own input space is read; xyz is the nominal FK it was trained on.
        xyz = self.identified.nominal_xyz(X) if model.input_space == "xyz" else None
        return model.predict(X, xyz)

    def _state(self) -> tuple[dict[str, NDArray[Any]], dict[str, Any]]:
        assert self.identified is not None and self.residuals
        arrays: dict[str, NDArray[Any]] = dict(self.identified.to_arrays())
        meta: dict[str, Any] = {
            "residual_kind": self.residual.kind,
            "residual_per_region": self.params["residual_per_region"],
        }
        if self.residual_regions is None:
            arrays[_RESIDUAL_KEY] = _as_bytes_array(self.residual)
        else:
            for g, model in enumerate(self.residuals):
                arrays[f"{_RESIDUAL_KEY}_{g}"] = _as_bytes_array(model)
            arrays["residual_sample_group"] = self._sample_group
            meta["residual_regions"] = self.residual_regions
        return arrays, meta

    def _restore(self, arrays: Mapping[str, NDArray[Any]], meta: Mapping[str, Any]) -> None:
        self._restore_kinematics(arrays)
        cls = RESIDUAL_MODELS[meta["residual_kind"]]
        # Artifacts written before per-region residuals existed have one residual model; their
        # stored params lack the key and would otherwise be filled with today's default.
        self.params["residual_per_region"] = meta.get("residual_per_region", False)
        regions = meta.get("residual_regions")
        if regions is None:
            self.residual_regions = None
            self.residuals = [cls.from_bytes(arrays[_RESIDUAL_KEY].tobytes())]
            self._sample_group = np.zeros(self.n_train, dtype=np.int64)
            return
        self.residual_regions = [int(r) for r in regions]
        self.residuals = [
            cls.from_bytes(arrays[f"{_RESIDUAL_KEY}_{g}"].tobytes()) for g in range(len(regions))
        ]
        self._sample_group = np.asarray(arrays["residual_sample_group"], dtype=np.int64)


def _as_bytes_array(model: ErrorModel) -> NDArray[np.uint8]:
    return np.frombuffer(model.to_bytes(), dtype=np.uint8)
