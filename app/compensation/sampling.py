"""Where to measure next: candidates with the highest predictive variance, picked greedily
with the variance update after each pick (pure numerics).

Given a fitted model and candidate configurations (joints (m, 6) deg, nominal xyz (m, 3) mm),
:func:`greedy_uncertainty` picks ``n`` of them. The score of a candidate is the trace of its
predictive covariance (mm^2, the sum of the three axis variances). After each pick the
candidates' variances are updated as if the pick had been measured:

- kriging (the global model, a region's kriging, a hybrid's kriging residual): exactly, by
  the Schur complement of the ordinary-kriging system extended by the pick,
  ``v(x) <- v(x) - c(x, j)^2 / v(j)`` with ``c`` the kriging covariance given the data and the
  earlier picks (incremental, one column per pick and axis; ``v(j)`` includes the nugget: the
  pick is measured with noise);
- the distance stand-in (ELM, IDW): ``var = a + b d^2`` with ``d`` the distance to the nearest
  training sample *or pick*;
- a kinematic model's propagated covariance does not shrink where one measures:
  :class:`SamplingError`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.distance import cdist

from app.compensation.base import ErrorModel
from app.compensation.variogram import correlation

_CHUNK = 1024


class SamplingError(ValueError):
    """A model whose variance the candidates cannot reduce."""


def _kriging_of(model: Any) -> Any | None:
    """The KrigingModel whose variance drives the picks (a hybrid's residual), or None."""
    from app.compensation.hybrid import HybridErrorModel
    from app.compensation.kriging import KrigingModel

    if isinstance(model, KrigingModel):
        return model
    if isinstance(model, HybridErrorModel) and isinstance(model.residuals[0], KrigingModel):
        return model.residuals[0]
    return None


def _greedy_kriging(
    km: Any, X: NDArray[np.float64], n: int, scale: float
) -> tuple[list[int], list[float]]:
    kinv = km._variance_systems()
    D = cdist(X, km._X_train)
    axes: list[tuple[Any, NDArray[np.float64], NDArray[np.float64], NDArray[np.float64],
                     list[NDArray[np.float64]]]] = []  # fmt: skip
    for axis, v in enumerate(km.variograms):
        if v.sill <= 0.0:
            continue
        A = np.empty((len(X), D.shape[1] + 1))
        A[:, :-1] = (v.psill / v.sill) * correlation(v.kind, D / v.len_scale)
        A[:, -1] = 1.0
        q = np.empty(len(X))
        for lo in range(0, len(X), _CHUNK):  # (chunk, n + 1) at a time: bounded memory
            Ac = A[lo : lo + _CHUNK]
            q[lo : lo + _CHUNK] = np.einsum("mi,mi->m", Ac @ kinv[axis], Ac)
        var = np.maximum(v.sill * (1.0 - q), 1e-12)
        axes.append((v, A, kinv[axis], var, []))
    picked: list[int] = []
    scores: list[float] = []
    free = np.ones(len(X), dtype=bool)
    for _ in range(min(n, len(X))):
        total = sum(a[3] for a in axes) if axes else np.zeros(len(X))
        total = np.where(free, total, -np.inf)
        j = int(np.argmax(total))
        picked.append(j)
        scores.append(float(total[j]) * scale)
        free[j] = False
        h = np.sqrt(np.sum((X - X[j]) ** 2, axis=1))
        for v, A, Ki, var, cols in axes:
            c = v.sill * (
                (v.psill / v.sill) * correlation(v.kind, h / v.len_scale) - A @ (Ki @ A[j])
            )
            for L in cols:
                c -= L * L[j]
            c[j] = var[j]  # the pick's own (noisy) variance
            L_new = c / np.sqrt(var[j])
            cols.append(L_new)
            var -= L_new**2
            np.maximum(var, 1e-12, out=var)
    return picked, scores


def greedy_uncertainty(
    model: ErrorModel,
    joints_deg: NDArray[np.float64],
    nominal_xyz_mm: NDArray[np.float64],
    n: int,
) -> tuple[list[int], list[float]]:
    """Indices of ``n`` candidates, picked greedily (module doc), and the trace of each pick's
    covariance (mm^2, calibrated) when it was picked. Raises :class:`SamplingError` for a
    model whose variance data do not reduce."""
    X = model._to_inputs(joints_deg, nominal_xyz_mm)
    scale = float(model.uncertainty.get("scale", 1.0))
    km = _kriging_of(model)
    if km is not None:
        Xk = X if km is model else km._to_inputs(joints_deg, nominal_xyz_mm)
        return _greedy_kriging(km, Xk, n, scale)
    if model.uncertainty_method != "distance_standin":
        raise SamplingError(
            f"a {model.kind} model's predictive covariance does not shrink where one measures: "
            "the uncertainty strategy needs a kriging, regional-kriging, hybrid (kriging "
            "residual), ELM or IDW model"
        )
    a = np.asarray(model.uncertainty.get("standin_a_mm2", [0.0] * 3), dtype=float).sum()
    b = np.asarray(model.uncertainty.get("standin_b_mm2", [0.0] * 3), dtype=float).sum()
    d = np.asarray(model.extrapolation_distance(joints_deg, nominal_xyz_mm), dtype=float)
    d = d.reshape(-1).copy()
    picked: list[int] = []
    scores: list[float] = []
    free = np.ones(len(X), dtype=bool)
    for _ in range(min(n, len(X))):
        # ties (b = 0: no distance dependence) go to the farthest candidate
        j = int(np.argmax(np.where(free, d, -np.inf)))
        picked.append(j)
        scores.append(float(a + b * d[j] ** 2) * scale)
        free[j] = False
        d = np.minimum(d, np.sqrt(np.sum((X - X[j]) ** 2, axis=1)))
    return picked, scores
