"""Anisotropic Gaussian-process (kriging) model of the positioning error: one length scale per
input dimension (ARD), per error axis.

Each error axis a (x, y, z in the base frame, mm) is a GP with the covariance

    k_a(x, x') = s_a^2 exp(-1/2 sum_j ((x_j - x'_j) / l_aj)^2) + n_a^2 delta(x, x'),

``l_aj`` the length scale of input j (deg for joint input; 1 = one standard deviation for
xyz input), ``s_a^2`` the signal variance (mm^2) and ``n_a^2`` the noise variance (mm^2), with a
lower bound ``noise_floor_mm2`` at the measurement noise of the tracker. An isotropic kriging
model (:mod:`app.compensation.kriging`) uses one range for all six joints; on real arms the
error varies much faster with the shoulder and elbow than with the last wrist joint, and the
ARD length scales say which joints matter (reported in ``diagnostics["axes"]``).

Hyper-parameters: maximum marginal likelihood (L-BFGS-B, scipy) on a seeded subsample of at
most ``subsample`` training points (our likelihood and gradient, tested against scikit-learn's
GaussianProcessRegressor with ``ConstantKernel * RBF(anisotropic) + WhiteKernel``; ours skips
its (m, m, d) gradient tensor), on inputs standardized by the
training standard deviation (so the bounds are dimensionless); the length scales are
reported back in input units.
Weights: the dual system ``(K + n^2 I) a = z - mu`` (``mu`` the training mean of the axis) is
solved by Cholesky on every training sample. The prediction is the noise-free field

    e_a(x) = mu_a + s_a^2 sum_i a_i exp(-1/2 sum_j ((x_j - x_ij) / l_aj)^2),

which is exactly scikit-learn's ``predict`` of the same kernel with the mean removed (the
tests check it), computed by a compiled loop over the samples
(:func:`app.compensation.kernels.gp_ard_predict`). Equivalently it is simple kriging on inputs
scaled by ``1 / l_a`` per axis.

Cost: the fit holds one n x n matrix (8 n^2 bytes: 0.3 GB at 6,000 samples, 1.2 GB at
12,000) and factorizes it once per axis (O(n^3)); above ``max_points`` samples the fit is
refused (ModelFitError) rather than exhausting memory. Prediction is O(n d) per query.

Parameters (``params``): ``input`` (joints | xyz | auto, default joints), ``subsample``
(points of the marginal-likelihood fit, default 1200), ``noise_floor_mm2`` (lower bound of
the noise variance, default 4e-4 mm^2, i.e. 0.02 mm per axis), ``max_points`` (default
15000), plus the common ``extrapolation_factor`` and ``auto_folds``. Deterministic (seeded
subsample, fixed start).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import cho_factor, cho_solve
from scipy.linalg.lapack import dpotri
from scipy.optimize import minimize
from scipy.spatial.distance import cdist
from threadpoolctl import threadpool_limits

from app.compensation import kernels
from app.compensation.base import ErrorModel, ModelFitError, Param, float_param, int_param
from app.kinematics.dh import RobotKinematics

AXES = ("x", "y", "z")
LENGTH_BOUNDS = (1e-2, 1e3)
"""Bounds of the length scales on standardized inputs (1 = one training std of that input)."""
COARSE_POINTS = 400
"""Points of the first, coarse stage of the hyper-parameter optimization."""


def negative_log_marginal_likelihood(
    theta: NDArray[np.float64], D2: NDArray[np.float64], z: NDArray[np.float64]
) -> tuple[float, NDArray[np.float64]]:
    """-log p(z | theta) and its gradient for the ARD RBF + white-noise GP.

    ``theta`` = [log s^2, log l_1 .. log l_d, log n^2] (scikit-learn's ``kernel.theta`` order
    for ``ConstantKernel * RBF + WhiteKernel``), ``D2`` (d, m, m) the squared differences of
    the inputs per dimension, ``z`` (m,) the centred values. The gradient is
    ``-1/2 tr((alpha alpha^T - K^-1) dK/dtheta)`` (Rasmussen & Williams eq. 5.9); tested against
    scikit-learn's ``log_marginal_likelihood(theta, eval_gradient=True)``.
    """
    d, m = D2.shape[0], len(z)
    s2, n2 = math.exp(theta[0]), math.exp(theta[-1])
    inv_l2 = np.exp(-2.0 * theta[1 : 1 + d])
    E = np.tensordot(-0.5 * inv_l2, D2, axes=1)
    np.exp(E, out=E)
    K = E * s2
    K[np.diag_indices(m)] += n2
    try:
        L, _ = cho_factor(K, lower=True, overwrite_a=True, check_finite=False)
    except np.linalg.LinAlgError:
        return 1e25, np.zeros_like(theta)
    alpha = cho_solve((L, True), z, check_finite=False)
    lml = (
        -0.5 * float(z @ alpha) - float(np.log(np.diag(L)).sum()) - 0.5 * m * math.log(2 * math.pi)
    )
    Kinv, info = dpotri(L, lower=1, overwrite_c=1)
    if info != 0:
        return 1e25, np.zeros_like(theta)
    Kinv = np.tril(Kinv)
    Kinv += np.tril(Kinv, -1).T
    W = np.outer(alpha, alpha)
    W -= Kinv
    grad = np.empty_like(theta)
    grad[-1] = 0.5 * n2 * float(np.trace(W))
    W *= E
    grad[0] = 0.5 * s2 * float(W.sum())
    for j in range(d):
        grad[1 + j] = 0.5 * s2 * inv_l2[j] * float(np.vdot(W, D2[j]))
    return -lml, -grad


def _squared_differences(Xs: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.stack([(Xs[:, j, None] - Xs[None, :, j]) ** 2 for j in range(Xs.shape[1])])


def fit_hyperparameters(
    Xs: NDArray[np.float64],
    z: NDArray[np.float64],
    *,
    noise_floor: float,
    coarse: int = COARSE_POINTS,
) -> tuple[NDArray[np.float64], float, float, float]:
    """Maximum-marginal-likelihood ARD hyper-parameters of one axis on standardized inputs
    ``Xs`` (m, d) and centred values ``z`` (m,) mm: (length scales (d,) standardized, signal
    variance mm^2, noise variance mm^2, log marginal likelihood at the optimum).

    L-BFGS-B in log parameters within the bounds (signal 1e-4 .. 1e2 times var z, lengths
    :data:`LENGTH_BOUNDS`, noise from ``noise_floor``), started at unit lengths; with more
    than ``coarse`` points it first optimizes on the first ``coarse`` of them and starts the
    full fit from there (the same optimum in fewer evaluations of the m x m likelihood).
    """
    m, d = Xs.shape
    var = max(float(np.var(z)), noise_floor)
    bounds = (
        [(math.log(var * 1e-4), math.log(var * 1e2))]
        + [(math.log(LENGTH_BOUNDS[0]), math.log(LENGTH_BOUNDS[1]))] * d
        + [(math.log(noise_floor), math.log(max(10.0 * var, 2.0 * noise_floor)))]
    )
    theta = np.r_[math.log(var), np.zeros(d), math.log(max(noise_floor, 0.1 * var))]
    stages = [coarse, m] if m > coarse else [m]
    fun = math.nan
    for size in stages:
        D2 = _squared_differences(Xs[:size])
        res = minimize(
            negative_log_marginal_likelihood,
            theta,
            args=(D2, z[:size]),
            jac=True,
            method="L-BFGS-B",
            bounds=bounds,
        )
        theta, fun = res.x, float(res.fun)
        del D2
    return np.exp(theta[1 : 1 + d]), math.exp(theta[0]), math.exp(theta[-1]), -fun


def ard_covariance(
    XA: NDArray[np.float64], XB: NDArray[np.float64], lengths: NDArray[np.float64], signal: float
) -> NDArray[np.float64]:
    """s^2 exp(-1/2 ||(a - b) / l||^2) between the rows of XA and XB (input units)."""
    d2 = cdist(XA / lengths, XB / lengths, "sqeuclidean")
    d2 *= -0.5
    np.exp(d2, out=d2)
    d2 *= signal
    return d2


class GPModel(ErrorModel):
    """Per-axis GP with one length scale per input dimension (ARD), weights on every sample."""

    kind: ClassVar[str] = "gp-ard"
    default_input: ClassVar[str] = "joints"
    PARAMS: ClassVar[dict[str, Param]] = {
        "subsample": Param(1200, int_param(20, 5000), "points of the marginal-likelihood fit"),
        "noise_floor_mm2": Param(
            4e-4, float_param(0.0, 1.0, lo_open=True), "lower bound of the noise variance, mm^2"
        ),
        "max_points": Param(15000, int_param(10, 50000), "largest training set accepted"),
    }

    def __init__(
        self,
        params: Mapping[str, Any] | None = None,
        *,
        kinematics: tuple[RobotKinematics, ArrayLike] | None = None,
    ) -> None:
        super().__init__(params, kinematics=kinematics)
        self.length_scales = np.ones((3, 0))
        """(3, d) length scale per axis and input dimension, input units."""
        self.signal_var = np.zeros(3)
        self.noise_var = np.zeros(3)
        self._a_mu = np.zeros(3)
        self._a_rho = np.empty((3, 0))
        self._inv_len = np.empty((3, 0))

    def min_samples(self) -> int:
        return 3

    def _fit_inputs(self, X: NDArray[np.float64], errors_mm: NDArray[np.float64]) -> None:
        # One BLAS thread (as kriging's fit): on the shared 2-core machine OpenBLAS's two
        # threads contend with other processes and the likelihood fit took several times longer.
        with threadpool_limits(1):
            self._fit_single_threaded(X, errors_mm)

    def _fit_single_threaded(self, X: NDArray[np.float64], errors_mm: NDArray[np.float64]) -> None:
        n, d = X.shape
        if n > self.params["max_points"]:
            raise ModelFitError(
                f"gp-ard fits at most max_points={self.params['max_points']} samples, got {n}"
            )
        std = X.std(axis=0)
        std = np.where(std > 0, std, 1.0)
        m = min(n, self.params["subsample"])
        sel = np.sort(np.random.default_rng(0).choice(n, size=m, replace=False))
        mu = errors_mm.mean(axis=0)
        lengths = np.empty((3, d))
        signal, noise, lml = np.empty(3), np.empty(3), np.empty(3)
        for a in range(3):
            ls, signal[a], noise[a], lml[a] = fit_hyperparameters(
                X[sel] / std, errors_mm[sel, a] - mu[a], noise_floor=self.params["noise_floor_mm2"]
            )
            lengths[a] = ls * std
        weights = self._solve_weights(X, errors_mm - mu, lengths, signal, noise)
        self._set_state(lengths, signal, noise, mu, weights)
        self.diagnostics["hyperparameters"] = {
            "method": "max marginal likelihood, ARD RBF + white noise",
            "n_subsample": m,
            "noise_floor_mm2": self.params["noise_floor_mm2"],
        }
        units = "deg" if self.input_space == "joints" else "std"
        names = [f"j{j + 1}" for j in range(d)] if self.input_space == "joints" else list("xyz")[:d]
        self.diagnostics["axes"] = [
            {
                "axis": AXES[a],
                "length_scales": dict(zip(names, lengths[a].tolist(), strict=True)),
                "length_scale_units": units,
                "relevance_order": [names[j] for j in np.argsort(lengths[a] / std)],
                "signal_std_mm": math.sqrt(signal[a]),
                "noise_std_mm": math.sqrt(noise[a]),
                "log_marginal_likelihood": lml[a],
                "mean_mm": mu[a],
            }
            for a in range(3)
        ]

    @staticmethod
    def _solve_weights(
        X: NDArray[np.float64],
        Z: NDArray[np.float64],
        lengths: NDArray[np.float64],
        signal: NDArray[np.float64],
        noise: NDArray[np.float64],
    ) -> NDArray[np.float64]:
        """(3, n) weights a of (K_a + n_a^2 I) a = Z[:, a], one Cholesky per axis."""
        n = len(X)
        out = np.empty((3, n))
        for a in range(3):
            K = ard_covariance(X, X, lengths[a], signal[a])
            K[np.diag_indices(n)] += noise[a]
            try:
                # K is symmetric: its transpose is the same matrix in Fortran order, which
                # LAPACK factorizes in place (no n x n copy)
                c = cho_factor(K.T, lower=True, overwrite_a=True, check_finite=False)
            except np.linalg.LinAlgError as exc:
                raise ModelFitError(
                    f"gp-ard covariance of axis {AXES[a]} is not positive definite"
                ) from exc
            out[a] = cho_solve(c, Z[:, a], check_finite=False)
            del K, c
        return out

    def _set_state(
        self,
        lengths: NDArray[np.float64],
        signal: NDArray[np.float64],
        noise: NDArray[np.float64],
        mu: NDArray[np.float64],
        weights: NDArray[np.float64],
    ) -> None:
        self.length_scales = np.asarray(lengths, dtype=float)
        self.signal_var = np.asarray(signal, dtype=float)
        self.noise_var = np.asarray(noise, dtype=float)
        self._a_mu = np.asarray(mu, dtype=float)
        self._weights = np.ascontiguousarray(weights, dtype=float)
        # exp(-1/2 (h / l)^2) = exp(-(h * inv_len)^2) with inv_len = 1 / (sqrt(2) l)
        self._inv_len = np.ascontiguousarray(1.0 / (math.sqrt(2.0) * self.length_scales))
        self._a_rho = np.ascontiguousarray(self._weights * self.signal_var[:, None])

    def _predict_inputs(self, X: NDArray[np.float64]) -> NDArray[np.float64]:
        return kernels.gp_ard_predict(
            self._XT_train, np.ascontiguousarray(X), self._inv_len, self._a_rho, self._a_mu
        )

    def _state(self) -> tuple[dict[str, NDArray[Any]], dict[str, Any]]:
        return (
            {
                "length_scales": self.length_scales,
                "signal_var": self.signal_var,
                "noise_var": self.noise_var,
                "mean": self._a_mu,
                "weights": self._weights,
            },
            {},
        )

    def _restore(self, arrays: Mapping[str, NDArray[Any]], meta: Mapping[str, Any]) -> None:
        self._set_state(
            arrays["length_scales"],
            arrays["signal_var"],
            arrays["noise_var"],
            arrays["mean"],
            arrays["weights"],
        )
