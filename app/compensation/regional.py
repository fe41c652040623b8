"""Regionalized kriging compensation: Steps 1-5 of Li et al. 2023 (Sec. 2.2-2.3).

Routing (Steps 1 and 3) and Step 5 are :mod:`app.compensation.routing`. Step 2: each region has
its own calibrated tool ``WR_T_TDR_i`` (eq. 20-21, ``RegionSpec.tool_T``) and its own error
campaign measured with that tool. Step 4: the error is estimated by that region's ordinary
kriging model (a :class:`~app.compensation.kriging.KrigingModel` trained on that region's data
alone). Its variogram is KrigingModel's default choice, leave-one-out cross-validation on the
region's samples (``{"kriging": {"variogram_fit": "wls"}}`` gives Li et al. 2023's semivariogram
fit, eq. 7). With 100 samples a region, the semivariogram's first bins sit at several sample
spacings and cannot show the tracker-noise nugget; wls then fits zero-nugget gaussians that
interpolate the noise (docs/benchmarks.md compares the two).

The model is an estimator like every other kind (:mod:`app.compensation.base`): the regions go
into the constructor, the samples and each sample's region label (``sample_regions``: the
region's ``region_id``, or its index in ``regions`` for a region without an id) into
``fit``; ``routes()`` lists one route per region (its tool and its kriging sub-model),
``route(desired_T)`` is Step 3.

The model stores copies of its regions and their tools (what was true at measurement time is
frozen, docs/design.md): Step 5 uses ``regions[i].tool_T`` of the model, never a region's
current tool. Artifacts are the base module's ``.npz`` + JSON format (no pickle) with each
region's sub-model embedded as that KrigingModel's own artifact bytes.
"""

from __future__ import annotations

import io
import json
import math
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar, Self

import numpy as np
from numpy.typing import ArrayLike, NDArray

from app.compensation.base import (
    _META_KEY,
    FORMAT_NAME,
    FORMAT_VERSION,
    ErrorModel,
    ModelFitError,
    ModelFormatError,
    ModelParamError,
    Route,
    jsonable,
    sample_labels,
)
from app.compensation.kriging import KrigingModel
from app.compensation.routing import RegionSpec, RegionTable
from app.kinematics.dh import RobotKinematics

# ----------------------------------------------------------------------------- the model


def _kriging_params(name: str, value: Any) -> dict[str, Any]:
    if value is None:
        value = {}
    if not isinstance(value, Mapping):
        raise ModelParamError(name, f"must be an object of kriging parameters, got {value!r}")
    try:
        clean = KrigingModel(value).params
    except ModelParamError as exc:
        raise ModelParamError(f"{name}.{exc.field}", exc.reason) from None
    return jsonable(clean)


def _validate_params(params: Mapping[str, Any] | None) -> dict[str, Any]:
    if params is None:
        params = {}
    if not isinstance(params, Mapping):
        raise ModelParamError("params", f"must be an object, got {type(params).__name__}")
    for name in params:
        if name != "kriging":
            raise ModelParamError(name, "unknown parameter; known: ['kriging']")
    return {"kriging": _kriging_params("kriging", params.get("kriging"))}


def _region_labels(regions: Sequence[RegionSpec]) -> tuple[int, ...]:
    labels = tuple(i if r.region_id is None else int(r.region_id) for i, r in enumerate(regions))
    if len(set(labels)) != len(labels):
        raise ModelFitError(f"region labels (region ids, else indices) must be unique: {labels}")
    return labels


def _check_regions(regions: Sequence[RegionSpec]) -> tuple[RegionSpec, ...]:
    regions = tuple(regions)
    if not all(isinstance(r, RegionSpec) for r in regions):
        raise ModelFitError("regions must be RegionSpec instances")
    names = [r.name for r in regions]
    if len(set(names)) != len(names):
        raise ModelFitError(f"region names must be unique, got {names}")
    return regions


class RegionalKrigingModel:
    """One ordinary-kriging error model per region (Li et al. 2023, Steps 1-5).

    Errors are ``e = p_measured - p_nominal`` (mm, base frame) of the region tool's TCP; each
    region's model sees only the samples measured in that region (with that region's tool).
    Parameters: ``{"kriging": {...}}``, the KrigingModel parameters used in every region
    (defaults: KrigingModel's). Constructor: ``regions`` (the RegionSpecs, in route order);
    ``kinematics`` is accepted for the common constructor and unused (joint-space kriging).
    """

    kind: ClassVar[str] = "regional-kriging"
    needs_kinematics: ClassVar[bool] = False
    needs_regions: ClassVar[bool] = True
    """The constructor takes ``regions`` and ``fit`` needs every sample's region index."""
    uses_sample_regions: ClassVar[bool] = True

    params: dict[str, Any]
    regions: tuple[RegionSpec, ...]
    diagnostics: dict[str, Any]
    training_max_error_mm: float

    def __init__(
        self,
        params: Mapping[str, Any] | None = None,
        *,
        regions: Sequence[RegionSpec] = (),
        kinematics: tuple[RobotKinematics, ArrayLike] | None = None,
    ) -> None:
        self.params = _validate_params(params)
        self.regions = _check_regions(regions)
        self.labels = _region_labels(self.regions)
        """Each region's label in ``sample_regions``: its ``region_id``, else its index."""
        self._route_of = {label: i for i, label in enumerate(self.labels)}
        self.kinematics = kinematics
        self.models: tuple[KrigingModel, ...] = ()
        self._table = RegionTable(self.regions)
        self.diagnostics = {}
        self.training_max_error_mm = math.nan
        self.n_train = 0

    def clone(self, params: Mapping[str, Any] | None = None) -> Self:
        """An unfitted copy with the same regions (``params`` overrides some parameters)."""
        return type(self)({**self.params, **(params or {})}, regions=self.regions)

    @property
    def is_fitted(self) -> bool:
        return bool(self.models)

    def min_samples(self) -> int:
        """Fewest samples in all (each region needs its kriging's minimum)."""
        return len(self.regions) * KrigingModel(self.params["kriging"]).min_samples()

    # ------------------------------------------------------------------ fit

    def fit(
        self,
        joints_deg: ArrayLike,
        nominal_xyz_mm: ArrayLike,
        errors_mm: ArrayLike,
        *,
        sample_regions: ArrayLike | None = None,
    ) -> Self:
        """Fit one KrigingModel per region on the samples whose ``sample_regions`` label names
        it (see :attr:`labels`); ``nominal_xyz_mm`` are each sample's region-tool TCP.

        Every region needs data; ModelFitError names a region without data, a label that is no
        region, or a region whose kriging cannot be fitted on its data.
        """
        if not self.regions:
            raise ModelFitError("regional kriging needs at least one region")
        q = np.asarray(joints_deg, dtype=float)
        p = np.asarray(nominal_xyz_mm, dtype=float)
        e = np.asarray(errors_mm, dtype=float)
        labels = sample_labels(sample_regions, len(q))
        if labels is None:
            raise ModelFitError("regional kriging needs each sample's region (sample_regions)")
        bad = np.setdiff1d(labels, np.asarray(self.labels, dtype=np.int64))
        if bad.size:
            raise ModelFitError(f"training data for region label {int(bad[0])}: no such region")
        models = []
        for i, region in enumerate(self.regions):
            rows = np.flatnonzero(labels == self.labels[i])
            if rows.size == 0:
                raise ModelFitError(
                    f"no training data for region {region.name!r} (label {self.labels[i]})"
                )
            try:
                models.append(KrigingModel(self.params["kriging"]).fit(q[rows], p[rows], e[rows]))
            except ModelFitError as exc:
                raise ModelFitError(f"region {region.name!r} (index {i}): {exc}") from None
        self._table = RegionTable(self.regions)
        self.models = tuple(models)
        self.n_train = sum(m.n_train for m in models)
        self.training_max_error_mm = max(m.training_max_error_mm for m in models)
        self.diagnostics = jsonable(
            {
                "n_regions": len(self.regions),
                "n_train": self.n_train,
                "training_max_error_mm": self.training_max_error_mm,
                "regions": [self._region_diagnostics(i) for i in range(len(self.regions))],
            }
        )
        return self

    def _region_diagnostics(self, i: int) -> dict[str, Any]:
        r, m = self.regions[i], self.models[i]
        return {
            "index": i,
            "name": r.name,
            "region_id": r.region_id,
            "n_train": m.n_train,
            "input": m.input_space,
            "training_max_error_mm": m.training_max_error_mm,
            "extrapolation_threshold": m.extrapolation_threshold,
            "variograms": [v.to_dict() for v in m.variograms],
            "kriging": m.diagnostics,
        }

    # ------------------------------------------------------------------ routes and queries

    def routes(self) -> tuple[Route, ...]:
        """One route per region: its frozen tool WR_T_TDR and its kriging sub-model."""
        if not self.is_fitted:
            raise RuntimeError("RegionalKrigingModel is not fitted")
        return tuple(
            Route(region=r.name, region_id=r.region_id, tool_T=r.tool_T, model=m)
            for r, m in zip(self.regions, self.models, strict=True)
        )

    def route(self, desired_T: NDArray[np.float64]) -> int:
        """Step 3 over the model's own (frozen) regions; raises RoutingError."""
        return self._table.route(desired_T)[0]

    def route_batch(self, desired_T: NDArray[np.float64]) -> NDArray[np.int64]:
        """Step 3 for frames (N, 4, 4): region indices, -1 outside every region."""
        return self._table.route_batch(desired_T)[0]

    def _model(self, label: int) -> KrigingModel:
        if not self.is_fitted:
            raise RuntimeError("RegionalKrigingModel is not fitted")
        i = self._route_of.get(int(label), -1)
        if isinstance(label, bool) or i < 0:
            raise IndexError(f"region label {label!r} is none of {list(self.labels)}")
        return self.models[i]

    def _per_region(
        self,
        what: str,
        joints_deg: ArrayLike | None,
        nominal_xyz_mm: ArrayLike | None,
        sample_regions: ArrayLike | None,
    ) -> NDArray[np.float64]:
        if sample_regions is None:
            raise ValueError("a regional model answers per region: give sample_regions")
        q = None if joints_deg is None else np.asarray(joints_deg, dtype=float)
        p = None if nominal_xyz_mm is None else np.asarray(nominal_xyz_mm, dtype=float)
        labels = np.atleast_1d(np.asarray(sample_regions))
        single = (q if q is not None else p) is not None and np.ndim(q if q is not None else p) == 1
        if single:
            return getattr(self._model(int(labels[0])), what)(q, p)
        n = len(labels)
        out = np.empty((n, 3)) if what == "predict" else np.empty(n)
        for i in np.unique(labels):
            rows = np.flatnonzero(labels == i)
            out[rows] = getattr(self._model(int(i)), what)(
                None if q is None else q[rows], None if p is None else p[rows]
            )
        return out

    def predict(
        self,
        joints_deg: ArrayLike | None,
        nominal_xyz_mm: ArrayLike | None,
        *,
        sample_regions: ArrayLike | None = None,
    ) -> NDArray[np.float64]:
        """Step 4: errors (m, 3) mm, base frame, each query by the kriging of its region
        (``sample_regions``: a label per query, or one label for a single (6,) query); joints
        are solved with that region's tool."""
        return self._per_region("predict", joints_deg, nominal_xyz_mm, sample_regions)

    def extrapolation_distance(
        self,
        joints_deg: ArrayLike | None,
        nominal_xyz_mm: ArrayLike | None,
        *,
        sample_regions: ArrayLike | None = None,
    ) -> NDArray[np.float64]:
        """Distance (m,) to the query's region's nearest training sample (input-space units)."""
        return self._per_region(
            "extrapolation_distance", joints_deg, nominal_xyz_mm, sample_regions
        )

    # ------------------------------------------------------------------ uncertainty

    @property
    def uncertainty_method(self) -> str:
        return "kriging_variance"

    @property
    def uncertainty(self) -> dict[str, Any]:
        """The first region's uncertainty state (every region carries the same calibration)."""
        return dict(self.models[0].uncertainty) if self.models else {}

    def set_uncertainty(self, state: Mapping[str, Any]) -> None:
        """One calibration for the whole model, kept by every region's kriging."""
        for m in self.models:
            m.set_uncertainty(state)

    def predict_cov(
        self,
        joints_deg: ArrayLike | None,
        nominal_xyz_mm: ArrayLike | None,
        *,
        sample_regions: ArrayLike | None = None,
        raw: bool = False,
    ) -> NDArray[np.float64]:
        """Covariances (m, 3, 3) mm^2 of each query's region's kriging (``predict``'s args)."""
        if sample_regions is None:
            raise ValueError("a regional model answers per region: give sample_regions")
        q = None if joints_deg is None else np.asarray(joints_deg, dtype=float)
        p = None if nominal_xyz_mm is None else np.asarray(nominal_xyz_mm, dtype=float)
        labels = np.atleast_1d(np.asarray(sample_regions))
        ref = q if q is not None else p
        if ref is not None and np.ndim(ref) == 1:
            return self._model(int(labels[0])).predict_cov(q, p, raw=raw)
        out = np.empty((len(labels), 3, 3))
        for i in np.unique(labels):
            rows = np.flatnonzero(labels == i)
            out[rows] = self._model(int(i)).predict_cov(
                None if q is None else q[rows], None if p is None else p[rows], raw=raw
            )
        return out

    # ------------------------------------------------------------------ serialization

    def to_bytes(self) -> bytes:
        """``.npz`` bytes: regions as float arrays, sub-models as their own artifacts."""
        if not self.is_fitted:
            raise RuntimeError("RegionalKrigingModel is not fitted")
        nan3 = np.full(3, np.nan)
        arrays: dict[str, NDArray[Any]] = {
            "center_T": np.stack([r.center_T for r in self.regions]),
            "tool_T": np.stack([r.tool_T for r in self.regions]),
            "max_angle_deg": np.array([r.max_angle_deg for r in self.regions]),
            "bounds_min": np.stack(
                [nan3 if r.bounds_min is None else r.bounds_min for r in self.regions]
            ),
            "bounds_max": np.stack(
                [nan3 if r.bounds_max is None else r.bounds_max for r in self.regions]
            ),
            "scalars": np.array([self.training_max_error_mm]),
        }
        for i, m in enumerate(self.models):
            arrays[f"region_{i}"] = np.frombuffer(m.to_bytes(), dtype=np.uint8)
        meta = {
            "format": FORMAT_NAME,
            "version": FORMAT_VERSION,
            "kind": self.kind,
            "params": self.params,
            "n_train": self.n_train,
            "diagnostics": self.diagnostics,
            "regions": [
                {"name": r.name, "region_id": r.region_id, "has_bounds": r.has_bounds}
                for r in self.regions
            ],
        }
        buf = io.BytesIO()
        blob = np.frombuffer(json.dumps(jsonable(meta), allow_nan=False).encode(), dtype=np.uint8)
        np.savez(buf, **{_META_KEY: blob}, **arrays)
        return buf.getvalue()

    @classmethod
    def from_bytes(cls, data: bytes) -> Self:
        meta, arrays = ErrorModel.read_artifact(data)
        if meta.get("kind") != cls.kind:
            raise ModelFormatError(f"artifact holds a {meta.get('kind')!r} model, not {cls.kind!r}")
        try:
            regions = tuple(
                RegionSpec(
                    name=r["name"],
                    region_id=r["region_id"],
                    center_T=arrays["center_T"][i],
                    max_angle_deg=float(arrays["max_angle_deg"][i]),
                    bounds_min=arrays["bounds_min"][i] if r["has_bounds"] else None,
                    bounds_max=arrays["bounds_max"][i] if r["has_bounds"] else None,
                    tool_T=arrays["tool_T"][i],
                )
                for i, r in enumerate(meta["regions"])
            )
            models = tuple(
                KrigingModel.from_bytes(arrays[f"region_{i}"].tobytes())
                for i in range(len(regions))
            )
        except ModelFormatError:
            raise
        except (KeyError, IndexError, TypeError, ValueError) as exc:
            raise ModelFormatError(f"corrupt regional-kriging artifact: {exc!r}") from exc
        model = cls(meta["params"], regions=regions)
        model.models = models
        model.n_train = int(meta["n_train"])
        model.training_max_error_mm = float(arrays["scalars"][0])
        model.diagnostics = meta["diagnostics"]
        return model

    def __repr__(self) -> str:
        if not self.is_fitted:
            return f"RegionalKrigingModel(unfitted, params={self.params})"
        names = [r.name for r in self.regions]
        return f"RegionalKrigingModel(regions={names}, n_train={self.n_train})"
