"""k-fold cross-validation of an error model on its training campaign.

The samples are shuffled with ``numpy.random.default_rng(seed)`` and split into k folds of
near-equal size (``numpy.array_split``). With per-sample region labels the split is drawn
within each region (stratified: the same shuffle and split per region), so every fold holds
each region in proportion and a regional model's folds are its regions' own. Each fold is
predicted by a clone of the model (its constructor arguments, unfitted) fitted on the other
k - 1. The residual of a sample is ``|predicted - measured error|`` (Euclidean norm, mm): the
position error left after compensating with the model, as a held-out estimate.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

if TYPE_CHECKING:
    from app.compensation.base import Compensator


def _summary(res: NDArray[np.float64], base: NDArray[np.float64]) -> dict[str, Any]:
    """Mean/max/RMS (mm) of residuals and of the uncompensated errors |e|."""
    return {
        "mean_mm": float(res.mean()),
        "max_mm": float(res.max()),
        "rms_mm": float(np.sqrt(np.mean(res**2))),
        "n": len(res),
        "baseline_mean_mm": float(base.mean()),
        "baseline_max_mm": float(base.max()),
        "baseline_rms_mm": float(np.sqrt(np.mean(base**2))),
    }


@dataclass(frozen=True)
class CVResult:
    """Cross-validated residuals (mm) of one model kind and parameter set."""

    mean_mm: float
    max_mm: float
    rms_mm: float
    k: int
    seed: int
    residuals_mm: NDArray[np.float64]
    """(n,) |predicted - measured| per sample, predicted by the fold model not trained on it."""
    predicted_mm: NDArray[np.float64]
    """(n, 3) the held-out predictions."""
    fold: NDArray[np.int64]
    """(n,) fold index of each sample."""
    baseline_mean_mm: float
    """Mean |e| of the errors themselves: the residual of not compensating (predicting zero)."""
    baseline_max_mm: float
    baseline_rms_mm: float
    baseline_norms_mm: NDArray[np.float64] | None = None
    """(n,) |e| per sample."""
    labels: NDArray[np.int64] | None = None
    """(n,) region label per sample when the folds were stratified by region, else None."""
    raw_cov: NDArray[np.float64] | None = None
    """(n, 3, 3) mm^2 the fold models' uncalibrated covariances at their held-out samples
    (``uncertainty=True``), else None."""
    distance: NDArray[np.float64] | None = None
    """(n,) each held-out sample's distance to its fold's training samples (input-space
    units; ``uncertainty=True``), else None."""
    errors_mm: NDArray[np.float64] | None = None
    """(n, 3) the measured errors (``uncertainty=True``), else None."""

    def to_dict(self, label_names: Mapping[int, str] | None = None) -> dict[str, Any]:
        """Summary numbers (JSON-able), without the per-sample arrays. With region labels,
        ``regions`` maps each region (its ``label_names`` entry, else the label) to its own
        summary."""
        base = (
            self.baseline_norms_mm
            if self.baseline_norms_mm is not None
            else np.full(len(self.residuals_mm), np.nan)
        )
        out = {**_summary(self.residuals_mm, base), "k": self.k, "seed": self.seed}
        if self.labels is not None:
            names = label_names or {}
            out["regions"] = {
                names.get(int(g), str(int(g))): _summary(
                    self.residuals_mm[self.labels == g], base[self.labels == g]
                )
                for g in np.unique(self.labels)
            }
        return out


def kfold_indices(n: int, k: int, seed: int = 0) -> list[NDArray[np.int64]]:
    """k disjoint index arrays covering range(n), shuffled with ``seed``."""
    if not 2 <= k <= n:
        raise ValueError(f"k-fold needs 2 <= k <= n, got k={k}, n={n}")
    perm = np.random.default_rng(seed).permutation(n)
    return np.array_split(perm, k)


def stratified_kfold_indices(
    labels: NDArray[np.int64], k: int, seed: int = 0
) -> list[NDArray[np.int64]]:
    """k disjoint index arrays covering range(len(labels)): each label's samples are
    shuffled with ``seed`` and split into ``min(k, count)`` folds on their own."""
    n = len(labels)
    if not 2 <= k <= n:
        raise ValueError(f"k-fold needs 2 <= k <= n, got k={k}, n={n}")
    folds: list[list[NDArray[np.int64]]] = [[] for _ in range(k)]
    for g in np.unique(labels):
        members = np.flatnonzero(labels == g)
        kg = min(k, len(members))
        if kg < 2:
            raise ValueError(f"region {int(g)} has {len(members)} sample(s); k-fold needs 2")
        for f, part in enumerate(kfold_indices(len(members), kg, seed)):
            folds[f].append(members[part])
    return [np.sort(np.concatenate(f)) if f else np.empty(0, dtype=np.int64) for f in folds]


def cross_validate_model(
    model: Compensator,
    joints_deg: ArrayLike,
    nominal_xyz_mm: ArrayLike,
    errors_mm: ArrayLike,
    *,
    k: int = 5,
    seed: int = 0,
    sample_regions: ArrayLike | None = None,
    progress: Callable[[float], None] | None = None,
    uncertainty: bool = False,
) -> CVResult:
    """k-fold CV of ``model``'s clones (unfitted, the same constructor arguments) per fold.

    ``uncertainty``: also keep each fold model's uncalibrated covariance and distance at its
    held-out samples (``raw_cov``, ``distance``), what
    :func:`app.compensation.uncertainty.calibrate` reads.

    ``sample_regions`` (n,) integer region labels: folds are stratified by region, and each
    fold's model gets its training samples' labels in ``fit`` and its test samples' in
    ``predict``. ``progress(fraction)`` is called after each fold (a job's progress bar).
    """
    q = np.asarray(joints_deg, dtype=float)
    p = np.asarray(nominal_xyz_mm, dtype=float)
    e = np.asarray(errors_mm, dtype=float)
    n = len(e)
    if not len(q) == len(p) == n:
        raise ValueError("joints_deg, nominal_xyz_mm and errors_mm differ in length")
    labels = None if sample_regions is None else np.asarray(sample_regions, dtype=np.int64)
    if labels is not None and len(labels) != n:
        raise ValueError(f"{len(labels)} sample regions for {n} samples")
    splits = (
        kfold_indices(n, k, seed) if labels is None else stratified_kfold_indices(labels, k, seed)
    )
    pred = np.empty((n, 3))
    fold = np.empty(n, dtype=np.int64)
    raw_cov = np.full((n, 3, 3), np.nan) if uncertainty else None
    dist = np.full(n, np.nan) if uncertainty else None
    for f, test in enumerate(splits):
        if test.size == 0:
            continue
        train = np.setdiff1d(np.arange(n), test, assume_unique=True)
        fitted = model.clone().fit(
            q[train],
            p[train],
            e[train],
            sample_regions=None if labels is None else labels[train],
        )
        pred[test] = fitted.predict(
            q[test], p[test], sample_regions=None if labels is None else labels[test]
        )
        if raw_cov is not None and dist is not None:
            lab = None if labels is None else labels[test]
            raw_cov[test] = fitted.predict_cov(q[test], p[test], sample_regions=lab, raw=True)
            dist[test] = fitted.extrapolation_distance(q[test], p[test], sample_regions=lab)
        fold[test] = f
        if progress is not None:
            progress((f + 1) / len(splits))
    res = np.linalg.norm(pred - e, axis=1)
    base = np.linalg.norm(e, axis=1)
    return CVResult(
        mean_mm=float(res.mean()),
        max_mm=float(res.max()),
        rms_mm=float(np.sqrt(np.mean(res**2))),
        k=k,
        seed=seed,
        residuals_mm=res,
        predicted_mm=pred,
        fold=fold,
        baseline_mean_mm=float(base.mean()),
        baseline_max_mm=float(base.max()),
        baseline_rms_mm=float(np.sqrt(np.mean(base**2))),
        baseline_norms_mm=base,
        labels=labels,
        raw_cov=raw_cov,
        distance=dist,
        errors_mm=e if uncertainty else None,
    )


def calibrate_uncertainty(model: Compensator, cv: CVResult) -> Any:
    """Calibrate ``model``'s uncertainty on ``cv`` (run with ``uncertainty=True``): the
    :class:`app.compensation.uncertainty.Calibration`, already set on the model."""
    from app.compensation.uncertainty import calibrate

    assert cv.errors_mm is not None, "cross-validate with uncertainty=True"
    cal = calibrate(
        model.uncertainty_method, cv.predicted_mm - cv.errors_mm, cv.raw_cov, cv.distance
    )
    model.set_uncertainty(cal.state())
    return cal


def cross_validate(
    kind: str,
    params: Mapping[str, Any] | None,
    joints: ArrayLike,
    xyz: ArrayLike,
    errors: ArrayLike,
    *,
    k: int = 5,
    seed: int = 0,
    **context: Any,
) -> CVResult:
    """k-fold CV of model ``kind`` with ``params`` (validated up front: ModelParamError).

    ``context``: the constructor arguments of :func:`app.compensation.registry.create_model`
    (``kinematics``, ``regions``), and ``sample_regions`` and ``progress`` as in
    :func:`cross_validate_model`.
    """
    from app.compensation.registry import create_model

    sample_regions = context.pop("sample_regions", None)
    progress = context.pop("progress", None)
    model = create_model(kind, params, **context)  # refuses bad kinds/params before fitting
    return cross_validate_model(
        model,
        joints,
        xyz,
        errors,
        k=k,
        seed=seed,
        sample_regions=sample_regions,
        progress=progress,
    )
