"""The compiled predictors (app.compensation.kernels) against the numpy/scipy formulations."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree
from scipy.spatial.distance import cdist

from app.compensation import kernels
from app.compensation.variogram import VARIOGRAM_KINDS, correlation


@pytest.mark.parametrize(
    "kinds",
    [("spherical",) * 3, ("exponential",) * 3, ("gaussian",) * 3, VARIOGRAM_KINDS],
)
def test_kriging_predict_equals_dual_form(kinds):
    """a_mu + rho(cdist / len) @ a_rho per axis, with samples at, near and far from queries
    (spherical beyond its range contributes exactly 0)."""
    rng = np.random.default_rng(3)
    X_train = rng.uniform(-90.0, 90.0, (300, 6))
    X = np.vstack([X_train[:5], X_train[5:10] + 1e-3, rng.uniform(-200.0, 200.0, (40, 6))])
    inv_len = 1.0 / rng.uniform(20.0, 120.0, 3)
    a_rho = rng.normal(size=(3, 300))
    a_mu = rng.normal(size=3)
    h = cdist(X, X_train)
    want = np.stack(
        [correlation(k, h * inv_len[a]) @ a_rho[a] + a_mu[a] for a, k in enumerate(kinds)],
        axis=1,
    )
    codes = np.array([kernels.KIND_CODES[k] for k in kinds], dtype=np.int64)
    got = kernels.kriging_predict(X_train.T.copy(), X, codes, inv_len, a_rho, a_mu)
    scale = np.abs(a_rho).sum()  # bound of the sum's magnitude: rounding is relative to it
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-13 * scale)


def test_exp_nonpositive_equals_numpy():
    """Relative error within the bound the docstring derives (128 squarings of a Taylor
    polynomial: ~128 x 1.1e-16), exact at 0, zero below the cut-off."""
    v = np.r_[-np.geomspace(1e-12, -kernels.EXP_CUTOFF, 20001), -np.linspace(0.0, 50.0, 5001)]
    v = v[v > kernels.EXP_CUTOFF]
    got = np.array([kernels.exp_nonpositive(t) for t in v])
    np.testing.assert_allclose(got, np.exp(v), rtol=3e-14, atol=0)
    assert kernels.exp_nonpositive(0.0) == 1.0
    assert kernels.exp_nonpositive(kernels.EXP_CUTOFF - 1e-9) == 0.0
    assert kernels.exp_nonpositive(-1e300) == 0.0
    assert np.isnan(kernels.exp_nonpositive(np.nan))


def test_kernel_codes_cover_every_variogram_kind():
    assert sorted(kernels.KIND_CODES) == sorted(VARIOGRAM_KINDS)


def test_nearest_distance_equals_kdtree():
    rng = np.random.default_rng(4)
    X_train = rng.normal(size=(500, 3))
    X = np.vstack([X_train[:3], rng.normal(scale=3.0, size=(50, 3))])
    want, _ = cKDTree(X_train).query(X, k=1)
    XT = X_train.T.copy()
    np.testing.assert_allclose(kernels.nearest_distance(XT, X), want, rtol=1e-14, atol=0)
    assert np.all(kernels.nearest_distance(XT, X_train[:3]) == 0.0)


def test_nearest_index_equals_kdtree():
    rng = np.random.default_rng(5)
    X_train = rng.normal(size=(400, 6))
    X = np.vstack([X_train[[3, 7]], rng.normal(scale=2.0, size=(60, 6))])
    _, want = cKDTree(X_train).query(X, k=1)
    np.testing.assert_array_equal(kernels.nearest_index(X_train.T.copy(), X), want)


@pytest.mark.parametrize("activation", ["sigmoid", "tanh"])
def test_elm_predict_equals_hidden_layer_product(activation):
    """The compiled ELM output equals hidden_layer(standardized X) @ beta (the fit's form)."""
    from app.compensation.elm import hidden_layer

    rng = np.random.default_rng(6)
    X = rng.normal(scale=2.0, size=(60, 3))
    mean, scale = rng.normal(size=3), rng.uniform(0.5, 2.0, 3)
    alpha, b, beta = rng.normal(size=(3, 40)), rng.normal(size=40), rng.normal(size=(40, 3))
    want = hidden_layer((X - mean) / scale, alpha, b, activation) @ beta
    got = kernels.elm_predict(X, mean, scale, alpha, b, beta, kernels.ACTIVATION_CODES[activation])
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-13 * np.abs(beta).sum())


def _idw_reference(X_train, values, X, k, power):
    """IDW over cKDTree's k nearest, as IDWModel computes it for many queries."""
    d, idx = cKDTree(X_train).query(X, k=k)
    d, idx = d.reshape(len(X), k), idx.reshape(len(X), k)
    exact = d == 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        w = (d[:, :1] / d) ** power
    w = np.where(exact[:, :1], exact.astype(float), w)
    w /= w.sum(axis=1, keepdims=True)
    return np.einsum("mk,mkj->mj", w, values[idx])


@pytest.mark.parametrize(("k", "power"), [(1, 2.0), (8, 2.0), (8, 0.5), (20, 3.0), (600, 2.0)])
def test_idw_predict_equals_kdtree_shepard(k, power):
    """Queries at samples (exact: the sample's value), near and far; k above n is clipped."""
    rng = np.random.default_rng(5)
    X_train = rng.uniform(-90.0, 90.0, (500, 6))
    values = rng.normal(size=(500, 3))
    X = np.vstack([X_train[:4], X_train[4:8] + 1e-6, rng.uniform(-150.0, 150.0, (30, 6))])
    kk = min(k, len(X_train))
    got = kernels.idw_predict(X_train.T.copy(), X, values, k, power, False)  # Shepard
    np.testing.assert_allclose(got, _idw_reference(X_train, values, X, kk, power), rtol=1e-12,
                               atol=1e-13)  # fmt: skip
    np.testing.assert_array_equal(got[:4], values[:4])


def test_idw_predict_duplicates_average_and_nan_query():
    """Two samples at the query: their mean; a NaN query: NaN (no neighbour)."""
    X_train = np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [0.0, 2.0]])
    values = np.array([[1.0], [3.0], [10.0], [20.0]])
    X = np.array([[0.0, 0.0], [np.nan, 0.0]])
    for continuous in (False, True):
        got = kernels.idw_predict(X_train.T.copy(), X, values, 3, 2.0, continuous)
        assert got[0, 0] == 2.0
        assert np.isnan(got[1, 0])
