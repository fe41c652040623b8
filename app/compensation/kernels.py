"""Compiled (numba) predictors of the /compensate hot path.

numpy spends microseconds per call on the handful of small array operations that one kriging
prediction or one nearest-sample distance needs; these loops do the same arithmetic in one
pass over the training samples. Each is tested against the numpy/scipy formulation it
replaces (tests/unit/compensation/test_comp_kernels.py).

Units are the callers': inputs in the model's input space (degrees or standardized xyz),
predictions in mm.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

KIND_CODES = {"spherical": 0, "exponential": 1, "gaussian": 2}
"""Variogram kinds as the kernels number them (``app.compensation.variogram.correlation``)."""


@njit(cache=True)
def kriging_predict(
    X_train: NDArray[np.float64],
    X: NDArray[np.float64],
    kinds: NDArray[np.int64],
    inv_len: NDArray[np.float64],
    a_rho: NDArray[np.float64],
    a_mu: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Dual-form ordinary kriging (m, k) at queries X (m, d): per axis a,
    ``a_mu[a] + sum_i rho_a(||X - X_train[i]|| * inv_len[a]) * a_rho[a, i]``."""
    m, d = X.shape
    n = X_train.shape[0]
    k = a_mu.shape[0]
    out = np.empty((m, k))
    h = np.empty(n)
    for r in range(m):
        for i in range(n):
            h2 = 0.0
            for j in range(d):
                diff = X_train[i, j] - X[r, j]
                h2 += diff * diff
            h[i] = math.sqrt(h2)
        # one loop per axis with its kind fixed: branch-free inner loops
        for a in range(k):
            s, w, acc = inv_len[a], a_rho[a], 0.0
            if kinds[a] == 0:
                for i in range(n):
                    tc = min(h[i] * s, 1.0)
                    acc += (1.0 - tc * (1.5 - 0.5 * tc * tc)) * w[i]
            elif kinds[a] == 1:
                for i in range(n):
                    acc += math.exp(-h[i] * s) * w[i]
            else:
                for i in range(n):
                    t = h[i] * s
                    acc += math.exp(-(t * t)) * w[i]
            out[r, a] = acc + a_mu[a]
    return out


@njit(cache=True)
def nearest_distance(X_train: NDArray[np.float64], X: NDArray[np.float64]) -> NDArray[np.float64]:
    """Distance (m,) from each query X (m, d) to its nearest row of X_train (n, d)."""
    m, d = X.shape
    out = np.empty(m)
    for r in range(m):
        best = math.inf
        for i in range(X_train.shape[0]):
            h2 = 0.0
            for j in range(d):
                diff = X_train[i, j] - X[r, j]
                h2 += diff * diff
            if h2 < best:
                best = h2
        out[r] = math.sqrt(best)
    return out


ACTIVATION_CODES = {"sigmoid": 0, "tanh": 1}
"""ELM activations as :func:`elm_predict` numbers them (``app.compensation.elm``)."""


@njit(cache=True)
def elm_predict(
    X: NDArray[np.float64],
    in_mean: NDArray[np.float64],
    in_scale: NDArray[np.float64],
    alpha: NDArray[np.float64],
    b: NDArray[np.float64],
    beta: NDArray[np.float64],
    activation: int,
) -> NDArray[np.float64]:
    """ELM output (m, k_out) = g(((X - in_mean) / in_scale) alpha + b) beta for X (m, d);
    g the logistic function written 0.5 (1 + tanh(z / 2)) (activation 0) or tanh (1)."""
    m, d = X.shape
    k = alpha.shape[1]
    n_out = beta.shape[1]
    out = np.zeros((m, n_out))
    xs = np.empty(d)
    for r in range(m):
        for j in range(d):
            xs[j] = (X[r, j] - in_mean[j]) / in_scale[j]
        for h in range(k):
            z = b[h]
            for j in range(d):
                z += xs[j] * alpha[j, h]
            g = 0.5 * (1.0 + math.tanh(0.5 * z)) if activation == 0 else math.tanh(z)
            for o in range(n_out):
                out[r, o] += g * beta[h, o]
    return out
