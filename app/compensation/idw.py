"""Inverse distance weighting over the k nearest training samples (Shepard's method).

``e(x) = sum_i w_i e_i / sum_i w_i`` with ``w_i = 1 / d_i^p`` over the k nearest samples in
the model's input space (a compiled brute-force pass for the few queries of /compensate, a
``scipy.spatial.cKDTree`` for many); a query at a training sample
(d = 0) returns that sample's error exactly (duplicates: their mean).

Parameters: ``input`` (joints | xyz | auto, default joints), ``neighbours`` (k, default 8,
clipped to the training size), ``power`` (p, default 2), plus the common
``extrapolation_factor`` and ``auto_folds``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from app.compensation import kernels
from app.compensation.base import ErrorModel, Param, float_param, int_param
from app.kinematics.dh import RobotKinematics

_COMPILED_MAX_QUERIES = 32
"""Up to this many queries go through the compiled brute-force pass
(:func:`app.compensation.kernels.idw_predict`), more through the kd-tree."""


class IDWModel(ErrorModel):
    """k-nearest-neighbour inverse distance weighting of the error vectors."""

    kind: ClassVar[str] = "idw"
    default_input: ClassVar[str] = "joints"
    PARAMS: ClassVar[dict[str, Param]] = {
        "neighbours": Param(8, int_param(1, 10_000), "k nearest samples weighted"),
        "power": Param(2.0, float_param(0.0, 20.0, lo_open=True), "distance power p"),
    }

    def __init__(
        self,
        params: Mapping[str, Any] | None = None,
        *,
        kinematics: tuple[RobotKinematics, ArrayLike] | None = None,
    ) -> None:
        super().__init__(params, kinematics=kinematics)
        self._values = np.empty((0, 3))
        self._knn: cKDTree | None = None

    def _fit_inputs(self, X: NDArray[np.float64], errors_mm: NDArray[np.float64]) -> None:
        self._values = np.ascontiguousarray(errors_mm, dtype=float)
        self._knn = cKDTree(X)
        self.diagnostics["neighbours"] = min(self.params["neighbours"], len(X))
        self.diagnostics["power"] = self.params["power"]

    def _predict_inputs(self, X: NDArray[np.float64]) -> NDArray[np.float64]:
        k = min(self.params["neighbours"], len(self._values))
        if len(X) <= _COMPILED_MAX_QUERIES:
            # The fixed point's one query: a compiled pass over the samples costs less than
            # a kd-tree query's Python overhead (same weights; ties at the k-th neighbour
            # may pick another of the equally near samples).
            return kernels.idw_predict(
                self._XT_train, self._values, np.ascontiguousarray(X), k, self.params["power"]
            )
        if self._knn is None:
            self._knn = cKDTree(self._X_train)
        d, idx = self._knn.query(X, k=k)
        d = d.reshape(len(X), k)
        idx = idx.reshape(len(X), k)
        exact = d == 0.0
        hit = exact[:, 0]  # distances come sorted: a zero, if any, is first
        # (d_min / d)^p is 1/d^p up to a per-row factor that the normalisation removes,
        # and it cannot overflow for tiny d.
        with np.errstate(divide="ignore", invalid="ignore"):
            w = (d[:, :1] / d) ** self.params["power"]
        w = np.where(hit[:, None], exact.astype(float), w)
        w /= w.sum(axis=1, keepdims=True)
        return np.einsum("mk,mkj->mj", w, self._values[idx])

    def _state(self) -> tuple[dict[str, NDArray[Any]], dict[str, Any]]:
        return {"values": self._values}, {}

    def _restore(self, arrays: Mapping[str, NDArray[Any]], meta: Mapping[str, Any]) -> None:
        self._values = np.ascontiguousarray(arrays["values"], dtype=float)
        self._knn = None
