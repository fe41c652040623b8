"""Inverse distance weighting over the k nearest training samples (Shepard's method).

``e(x) = sum_i w_i e_i / sum_i w_i`` over the k nearest samples (``scipy.spatial.cKDTree``)
in the model's input space; a query at a training sample (d = 0) returns that sample's error
exactly (duplicates: their mean). Weights (``weights``):

- ``continuous`` (default): ``w_i = ((R - d_i) / (R d_i))^p`` with ``R`` the distance to the
  (k+1)-th nearest sample (Franke & Nielson's modified Shepard weights). A sample's weight
  falls to zero as it leaves the k nearest, so the prediction is continuous in the query: the
  /compensate fixed point ``c + e(q(c)) = p`` then converges where it jumped between two
  neighbour sets with ``shepard``. With k >= the training size (no (k+1)-th sample) and where
  the k nearest all lie at ``R`` (ties), the Shepard weights are used.
- ``shepard``: ``w_i = 1 / d_i^p``, discontinuous where the neighbour set changes (the
  weights of artifacts written before the choice existed).

Parameters: ``input`` (joints | xyz | auto, default joints), ``neighbours`` (k, default 8,
clipped to the training size), ``power`` (p, default 2), ``weights`` (above), plus the
common ``extrapolation_factor`` and ``auto_folds``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from app.compensation import kernels
from app.compensation.base import (
    _BRUTE_FORCE_MAX_QUERIES,
    ErrorModel,
    Param,
    choice_param,
    float_param,
    int_param,
)
from app.kinematics.dh import RobotKinematics


class IDWModel(ErrorModel):
    """k-nearest-neighbour inverse distance weighting of the error vectors."""

    kind: ClassVar[str] = "idw"
    default_input: ClassVar[str] = "joints"
    PARAMS: ClassVar[dict[str, Param]] = {
        "neighbours": Param(8, int_param(1, 10_000), "k nearest samples weighted"),
        "power": Param(2.0, float_param(0.0, 20.0, lo_open=True), "distance power p"),
        "weights": Param(
            "continuous",
            choice_param("continuous", "shepard"),
            "continuous (vanishing at the (k+1)-th neighbour) or shepard (1 / d^p)",
        ),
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
        self._values = np.array(errors_mm, dtype=float)
        self._knn = cKDTree(X)
        self.diagnostics["neighbours"] = min(self.params["neighbours"], len(X))
        self.diagnostics["power"] = self.params["power"]

    def _predict_inputs(self, X: NDArray[np.float64]) -> NDArray[np.float64]:
        k = min(self.params["neighbours"], len(self._values))
        if len(X) <= _BRUTE_FORCE_MAX_QUERIES:  # the /compensate path: a compiled scan
            return kernels.idw_predict(
                self._XT_train,
                np.ascontiguousarray(X),
                self._values,
                k,
                float(self.params["power"]),
                self.params["weights"] == "continuous",
            )
        if self._knn is None:
            self._knn = cKDTree(self._X_train)
        smooth = self.params["weights"] == "continuous" and k < len(self._values)
        d, idx = self._knn.query(X, k=k + 1 if smooth else k)
        d = d.reshape(len(X), -1)
        idx = idx.reshape(len(X), -1)
        R = d[:, k:] if smooth else None
        d, idx = d[:, :k], idx[:, :k]
        exact = d == 0.0
        hit = exact[:, 0]  # distances come sorted: a zero, if any, is first
        # (d_min / d)^p is 1/d^p up to a per-row factor that the normalisation removes,
        # and it cannot overflow for tiny d.
        with np.errstate(divide="ignore", invalid="ignore"):
            w = (d[:, :1] / d) ** self.params["power"]
            if R is not None:
                # ((R - d) / (R d))^p = (1/d - 1/R)^p, scaled by d_min^p as above
                ws = (np.maximum(R - d, 0.0) / R * (d[:, :1] / d)) ** self.params["power"]
                w = np.where(ws.sum(axis=1, keepdims=True) > 0.0, ws, w)
        w = np.where(hit[:, None], exact.astype(float), w)
        w /= w.sum(axis=1, keepdims=True)
        return np.einsum("mk,mkj->mj", w, self._values[idx])

    def _state(self) -> tuple[dict[str, NDArray[Any]], dict[str, Any]]:
        return {"values": self._values}, {"weights": self.params["weights"]}

    def _restore(self, arrays: Mapping[str, NDArray[Any]], meta: Mapping[str, Any]) -> None:
        # Artifacts written before the weights choice existed used Shepard's; their stored
        # params lack the key and would otherwise be filled with today's default.
        self.params["weights"] = meta.get("weights", "shepard")
        self._values = np.ascontiguousarray(arrays["values"], dtype=float)
        self._knn = None
