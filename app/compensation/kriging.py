"""Ordinary kriging of the positioning error, per axis, in joint space (Li et al. 2023, Ref. 28).

Each error axis (x, y, z in the base frame) gets its own empirical semivariogram (eq. 5,
binned over h = ||theta_i - theta_j||, eq. 6) and its own fitted variogram model, as the seed
observes that error similarity differs by direction.

Predictor (dual form). With C_ij = psill * rho(h_ij / len_scale) + nugget * delta_ij and
the unbiasedness row, ordinary kriging solves once per axis

    K_ext a = [z; 0],   K_ext = [[C, 1], [1^T, 0]],

and predicts ``z*(x) = c(x)^T a[:n] + a[n]`` with ``c_i(x) = psill * rho(||x - x_i|| / len)``.
This is the variogram system Gamma_ext a = [z; 0] rewritten with Gamma = sill 1 1^T - C: the
constraint sum w = 1 makes the two identical, and the covariance form keeps the matrix
positive definite on the constraint space (better conditioned). The nugget is treated as
measurement error (GSTools' default ``exact=False``): predictions are the noise-free field,
continuous at the samples; with ``nugget=0`` the predictor interpolates the samples exactly.
A prediction is one pass over the samples: distance, correlation and dot per axis, compiled
(:func:`app.compensation.kernels.kriging_predict`).

Caveat: the spherical model is positive definite only up to 3 dimensions; in 6-D joint space
its K_ext may be indefinite. The LU solve does not need definiteness and ``rcond`` guards
against singularity, but kriging variances would not be meaningful (none are reported).

Parameters (``params``): ``input`` (joints | xyz | auto, default joints), ``variogram_models``
(kinds to try, default all three), ``nugget`` ("fit" or a fixed value in mm^2, default fit),
``bins`` (default 20), ``max_lag`` (input units; default half the largest pair distance),
``min_rcond`` (smallest accepted reciprocal condition number of K_ext, default 1e-12: a
better-fitting but ill-conditioned kind, typically a zero-nugget gaussian, is passed over for
the next one), plus the common ``extrapolation_factor`` and ``auto_folds``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import lu_factor, lu_solve
from scipy.linalg.lapack import dgecon
from scipy.spatial.distance import pdist, squareform

from app.compensation import kernels
from app.compensation.base import (
    ErrorModel,
    ModelFitError,
    ModelParamError,
    Param,
    float_param,
    int_param,
)
from app.compensation.variogram import (
    VARIOGRAM_KINDS,
    VariogramFit,
    VariogramModel,
    empirical_semivariogram,
    fit_variogram,
)

AXES = ("x", "y", "z")


def _variogram_kinds(name: str, v: Any) -> tuple[str, ...]:
    if isinstance(v, str):
        v = [v]
    if not isinstance(v, (list, tuple)) or not v:
        raise ModelParamError(name, f"must be a non-empty list of {list(VARIOGRAM_KINDS)}")
    for k in v:
        if k not in VARIOGRAM_KINDS:
            raise ModelParamError(
                name, f"unknown variogram model {k!r}; known: {list(VARIOGRAM_KINDS)}"
            )
    return tuple(dict.fromkeys(v))


def _nugget(name: str, v: Any) -> str | float:
    if v == "fit":
        return "fit"
    try:
        return float_param(0.0)(name, v)
    except ModelParamError:
        raise ModelParamError(name, f'must be "fit" or a number >= 0 (mm^2), got {v!r}') from None


def _optional_positive(name: str, v: Any) -> float | None:
    return None if v is None else float_param(0.0, lo_open=True)(name, v)


class KrigingModel(ErrorModel):
    """Global ordinary kriging, one variogram per error axis (seed Sec. 2.1, Ref. 28)."""

    kind: ClassVar[str] = "kriging"
    default_input: ClassVar[str] = "joints"
    PARAMS: ClassVar[dict[str, Param]] = {
        "variogram_models": Param(VARIOGRAM_KINDS, _variogram_kinds, "kinds tried per axis"),
        "nugget": Param("fit", _nugget, '"fit" or a fixed nugget in mm^2'),
        "bins": Param(20, int_param(3, 200), "semivariogram bins"),
        "max_lag": Param(None, _optional_positive, "largest lag binned, input units"),
        "min_rcond": Param(1e-12, float_param(0.0, 1e-2), "accepted conditioning of K_ext"),
    }

    def __init__(self, params: Mapping[str, Any] | None = None) -> None:
        super().__init__(params)
        self.variograms: tuple[VariogramModel, ...] = ()
        self._a_w = np.empty((3, 0))  # (3, n): weights on the covariance vector, per axis
        self._a_mu = np.zeros(3)  # (3,): the constant term a[n] per axis
        self._inv_len = np.ones(3)
        self._psill = np.zeros(3)

    def min_samples(self) -> int:
        return 3

    # ------------------------------------------------------------------ fit

    def _fit_inputs(self, X: NDArray[np.float64], errors_mm: NDArray[np.float64]) -> None:
        n = len(X)
        pd = pdist(X)
        if np.all(pd == 0):
            raise ModelFitError("all training inputs coincide; kriging needs distinct samples")
        D = squareform(pd)
        nugget = None if self.params["nugget"] == "fit" else self.params["nugget"]
        variograms: list[VariogramModel] = []
        a_w = np.zeros((3, n))
        a_mu = np.zeros(3)
        axes_diag = []
        for axis in range(3):
            z = errors_mm[:, axis]
            centres, gamma, counts = empirical_semivariogram(
                X, z, bins=self.params["bins"], max_lag=self.params["max_lag"], distances=pd
            )
            vfit = fit_variogram(
                centres, gamma, counts, models=self.params["variogram_models"], nugget=nugget
            )
            model, a, rcond, rejected = self._solve_axis(D, z, vfit)
            variograms.append(model)
            a_w[axis], a_mu[axis] = a
            axes_diag.append(
                {
                    "axis": AXES[axis],
                    "variogram": model.to_dict(),
                    "fit": vfit.to_dict(),
                    "chosen_wsse_mm4": dict((m.kind, w) for m, w in vfit.candidates).get(
                        model.kind
                    ),
                    "rcond": rcond,
                    "rejected_ill_conditioned": rejected,
                    "empirical": {"lag": centres, "gamma_mm2": gamma, "counts": counts},
                }
            )
        self.variograms = tuple(variograms)
        self._set_predictor(a_w, a_mu)
        self.diagnostics["axes"] = axes_diag

    def _solve_axis(
        self, D: NDArray[np.float64], z: NDArray[np.float64], vfit: VariogramFit
    ) -> tuple[VariogramModel, tuple[NDArray[np.float64], float], float, list[str]]:
        n = len(z)
        rhs = np.append(z, 0.0)
        rejected: list[str] = []
        fallback = None
        for model, _wsse in vfit.candidates:
            scale = model.sill
            if scale <= 0.0:
                # No spatial variance at all: the kriging mean (here the plain mean) is the answer.
                return model, (np.zeros(n), float(z.mean())), 1.0, rejected
            # Covariances divided by the sill so K_ext's blocks have comparable magnitude.
            K = np.empty((n + 1, n + 1))
            K[:n, :n] = model.covariance(D) / scale
            K[np.diag_indices(n)] += model.nugget / scale
            K[n, :n] = K[:n, n] = 1.0
            K[n, n] = 0.0
            lu, piv = lu_factor(K, check_finite=False)
            rcond, info = dgecon(lu, np.linalg.norm(K, 1), norm="1")
            if info != 0 or not np.all(np.isfinite(lu.diagonal())):
                rcond = 0.0
            a = lu_solve((lu, piv), rhs, check_finite=False)
            solution = (model, (a[:n] / scale, float(a[n])), float(rcond))
            if rcond >= self.params["min_rcond"]:
                return (*solution, rejected)
            rejected.append(model.kind)
            if fallback is None or rcond > fallback[2]:
                fallback = solution
        if fallback is None:
            raise ModelFitError("kriging system could not be built")
        # Every kind ill conditioned: keep the best conditioned and say so in diagnostics.
        return (*fallback, rejected)

    def _set_predictor(self, a_w: NDArray[np.float64], a_mu: NDArray[np.float64]) -> None:
        self._a_w = np.ascontiguousarray(a_w)
        self._a_mu = np.asarray(a_mu, dtype=float)
        self._inv_len = np.array([1.0 / v.len_scale for v in self.variograms])
        self._psill = np.array([v.psill for v in self.variograms])
        self._kinds = tuple(v.kind for v in self.variograms)
        self._kind_codes = np.array([kernels.KIND_CODES[k] for k in self._kinds], dtype=np.int64)
        # psill folded into the weights: prediction = rho(h / len) . (psill * a_w) + a_mu.
        self._a_rho = np.ascontiguousarray(self._a_w * self._psill[:, None])

    # ------------------------------------------------------------------ predict

    def _predict_inputs(self, X: NDArray[np.float64]) -> NDArray[np.float64]:
        # The compiled dual-form loop (app.compensation.kernels), one pass over the samples
        # per query: faster than cdist + correlation for one query and for 10k.
        return kernels.kriging_predict(
            self._X_train,
            np.ascontiguousarray(X),
            self._kind_codes,
            self._inv_len,
            self._a_rho,
            self._a_mu,
        )

    # ------------------------------------------------------------------ state

    def _state(self) -> tuple[dict[str, NDArray[Any]], dict[str, Any]]:
        vario = np.array([[v.nugget, v.psill, v.len_scale] for v in self.variograms])
        return (
            {"a_w": self._a_w, "a_mu": self._a_mu, "variogram_params": vario},
            {"variogram_kinds": [v.kind for v in self.variograms]},
        )

    def _restore(self, arrays: Mapping[str, NDArray[Any]], meta: Mapping[str, Any]) -> None:
        vario = arrays["variogram_params"]
        self.variograms = tuple(
            VariogramModel(kind, float(nug), float(ps), float(ln))
            for kind, (nug, ps, ln) in zip(meta["variogram_kinds"], vario, strict=True)
        )
        self._set_predictor(arrays["a_w"], arrays["a_mu"])
