"""Semivariogram estimation and fitting against GSTools and closed forms."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.distance import cdist

from app.compensation import variogram as vg
from app.compensation.variogram import (
    VARIOGRAM_KINDS,
    VariogramModel,
    correlation,
    empirical_semivariogram,
    fit_variogram,
    loo_residuals,
    select_variogram_loo,
)

gs = pytest.importorskip("gstools")

GSTOOLS_CLASS = {"spherical": "Spherical", "exponential": "Exponential", "gaussian": "Gaussian"}


def to_gstools(model: VariogramModel, dim: int):
    """The same variogram as a GSTools covariance model (rescale=1: rho(r / len_scale))."""
    cls = getattr(gs, GSTOOLS_CLASS[model.kind])
    return cls(
        dim=dim, var=model.psill, len_scale=model.len_scale, nugget=model.nugget, rescale=1.0
    )


@pytest.mark.parametrize("kind", VARIOGRAM_KINDS)
def test_model_matches_gstools_conventions(kind: str) -> None:
    m = VariogramModel(kind, nugget=0.01, psill=0.3, len_scale=40.0)
    h = np.linspace(0.5, 150.0, 60)
    g = to_gstools(m, dim=6)
    np.testing.assert_allclose(m.evaluate(h), g.variogram(h), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(m.covariance(h), g.covariance(h), rtol=1e-12, atol=1e-15)
    assert m.evaluate(0.0) == 0.0
    assert m.sill == pytest.approx(0.31)


def test_empirical_matches_gstools_in_joint_space(train) -> None:
    q, _, e = train
    edges = np.linspace(0.0, 120.0, 16)
    for axis in range(3):
        centres, gamma, counts = empirical_semivariogram(q, e[:, axis], bins=edges)
        g_c, g_gamma, g_counts = gs.vario_estimate(q.T, e[:, axis], edges, return_counts=True)
        np.testing.assert_allclose(centres, g_c)
        np.testing.assert_array_equal(counts, g_counts)
        ok = counts > 0
        np.testing.assert_allclose(gamma[ok], g_gamma[ok], rtol=1e-10)
        assert np.all(np.isnan(gamma[~ok]))


def test_vector_values_follow_seed_eq5_brute_force(train) -> None:
    q, _, e = train
    q, e = q[:60], e[:60]
    centres, gamma, counts = empirical_semivariogram(q, e, bins=8, max_lag=100.0)
    edges = np.linspace(0.0, 100.0, 9)
    sums = np.zeros(8)
    cnt = np.zeros(8, dtype=int)
    for i in range(len(q)):
        for j in range(i + 1, len(q)):
            h = np.linalg.norm(q[i] - q[j])
            for b in range(8):
                if edges[b] < h <= edges[b + 1]:
                    sums[b] += np.sum((e[i] - e[j]) ** 2)
                    cnt[b] += 1
    np.testing.assert_array_equal(counts, cnt)
    ok = cnt > 0
    np.testing.assert_allclose(gamma[ok], sums[ok] / (2 * cnt[ok]), rtol=1e-12)
    np.testing.assert_allclose(centres, 0.5 * (edges[:-1] + edges[1:]))


def test_default_max_lag_is_half_the_largest_distance(train) -> None:
    q, _, e = train
    centres, _, _ = empirical_semivariogram(q, e[:, 0], bins=10)
    dmax = max(np.linalg.norm(q[i] - q[j]) for i in range(len(q)) for j in range(i))
    assert centres[-1] + 0.5 * (centres[1] - centres[0]) == pytest.approx(0.5 * dmax)


@pytest.mark.parametrize("kind", VARIOGRAM_KINDS)
@pytest.mark.parametrize("nugget", [0.0, 0.02])
def test_fit_recovers_an_exact_variogram_and_its_kind(kind: str, nugget: float) -> None:
    true = VariogramModel(kind, nugget=nugget, psill=0.25, len_scale=60.0)
    h = np.linspace(4.0, 120.0, 25)
    counts = np.linspace(50, 500, 25).astype(int)
    fit = fit_variogram(h, true.evaluate(h), counts, nugget=None)
    assert fit.model.kind == kind
    assert fit.wsse < 1e-12
    assert fit.r2 == pytest.approx(1.0, abs=1e-9)
    assert fit.model.nugget == pytest.approx(nugget, abs=1e-5)
    assert fit.model.psill == pytest.approx(0.25, rel=1e-4)
    assert fit.model.len_scale == pytest.approx(60.0, rel=1e-4)
    # The candidates are ranked by weighted SSE, best first, one per kind.
    wsse = [w for _, w in fit.candidates]
    assert wsse == sorted(wsse)
    assert {m.kind for m, _ in fit.candidates} == set(VARIOGRAM_KINDS)


def test_fixed_nugget_is_kept_and_wsse_matches_definition() -> None:
    true = VariogramModel("exponential", nugget=0.05, psill=0.2, len_scale=30.0)
    h = np.linspace(2.0, 90.0, 20)
    rng = np.random.default_rng(0)
    gamma = true.evaluate(h) * (1 + 0.05 * rng.standard_normal(20))
    counts = rng.integers(10, 300, 20)
    fit = fit_variogram(h, gamma, counts, models=("spherical", "exponential"), nugget=0.05)
    for model, wsse in fit.candidates:
        assert model.nugget == 0.05
        expected = np.sum(counts * (gamma - model.evaluate(h)) ** 2) / counts.sum()
        assert wsse == pytest.approx(expected, rel=1e-12)
    assert {m.kind for m, _ in fit.candidates} == {"spherical", "exponential"}


def test_fit_ignores_empty_bins_and_refuses_nonsense() -> None:
    h = np.array([1.0, 2.0, 3.0, 4.0])
    gamma = np.array([np.nan, 0.1, 0.2, 0.25])
    fit = fit_variogram(h, gamma, np.array([0, 10, 10, 10]))
    assert np.isfinite(fit.wsse)
    with pytest.raises(ValueError):
        fit_variogram(h, gamma, np.array([0, 10, 10, 10]), models=("linear",))
    with pytest.raises(ValueError):
        fit_variogram(h, gamma, np.array([0, 10, 10, 10]), nugget=-1.0)
    with pytest.raises(ValueError):
        empirical_semivariogram(np.zeros((1, 6)), np.zeros(1))


# ----------------------------------------------------------------------------- leave-one-out


def _refit_loo(X, Z, kind: str, len_scale: float, tau: float):
    """Brute force: for each i, ordinary kriging of the other n - 1 samples, predicted at x_i
    (covariance rho + tau delta; the held-out sample's own noise is not in its c vector)."""
    n = len(X)
    res = np.empty_like(Z)
    for i in range(n):
        keep = np.arange(n) != i
        C = correlation(kind, cdist(X[keep], X[keep]) / len_scale) + tau * np.eye(n - 1)
        K = np.block([[C, np.ones((n - 1, 1))], [np.ones((1, n - 1)), np.zeros((1, 1))]])
        c = correlation(kind, cdist(X[i : i + 1], X[keep])[0] / len_scale)
        a = np.linalg.solve(K, np.r_[c, 1.0])
        res[i] = Z[i] - a[: n - 1] @ Z[keep]
    return res


@pytest.mark.parametrize(
    ("kind", "len_scale", "tau"),
    [("gaussian", 40.0, 1e-4), ("exponential", 25.0, 1e-2), ("spherical", 80.0, 1e-3)],
)
def test_loo_residuals_equal_refits_without_each_sample(train, kind, len_scale, tau) -> None:
    q, _, e = train
    X, Z = q[:50], e[:50]
    D = cdist(X, X)
    res, sigma2, rcond = loo_residuals(D, Z, kind, len_scale, tau)
    np.testing.assert_allclose(res, _refit_loo(X, Z, kind, len_scale, tau), rtol=0, atol=1e-9)
    assert 0.0 < rcond <= 1.0
    # sigma2: the GLS variance (z - mu)^T C^-1 (z - mu) / (n - 1), mu the GLS mean
    C = correlation(kind, D / len_scale) + tau * np.eye(len(X))
    Ci = np.linalg.inv(C)
    one = np.ones(len(X))
    for j in range(3):
        mu = one @ Ci @ Z[:, j] / (one @ Ci @ one)
        r = Z[:, j] - mu
        assert sigma2[j] == pytest.approx(r @ Ci @ r / (len(X) - 1), rel=1e-9)


def test_loo_residuals_without_cholesky_use_the_extended_system(train, monkeypatch) -> None:
    # The LU path (taken when R + tau I is not positive definite, e.g. the spherical model in
    # 6-D) gives the same residuals: forced here by a Cholesky that reports failure.
    q, _, e = train
    X, Z = q[:40], e[:40]
    D = cdist(X, X)
    ref, ref_s2, _ = loo_residuals(D, Z, "gaussian", 30.0, 1e-3)
    monkeypatch.setattr(vg, "dpotrf", lambda a, **kw: (a, 1))
    res, s2, rcond = loo_residuals(D, Z, "gaussian", 30.0, 1e-3)
    np.testing.assert_allclose(res, ref, rtol=0, atol=1e-9)
    np.testing.assert_allclose(s2, ref_s2, rtol=1e-9)
    assert rcond > 0.0
    # a singular system (a duplicated sample, no nugget) scores infinitely bad, not NaN
    Xd = np.vstack([X, X[:1]])
    Zd = np.vstack([Z, Z[:1]])
    res, _, rcond = loo_residuals(cdist(Xd, Xd), Zd, "gaussian", 30.0, 0.0)
    assert rcond == 0.0 and np.all(np.isinf(res))


def test_loo_selection_finds_the_noise_nugget_deterministically(field) -> None:
    # Noise of 0.03 mm per axis (variance 9e-4 mm^2), far below what the semivariogram's
    # first populated bins resolve in 6-D: the leave-one-out choice still finds it.
    noise = 0.03
    q, _, e = field.sample(200, seed=31, noise_mm=noise)
    D = cdist(q, q)
    scores = select_variogram_loo(D, e)
    again = select_variogram_loo(D, e)
    assert [(s.kind, s.len_scale, s.log10_tau) for s in scores] == [
        (s.kind, s.len_scale, s.log10_tau) for s in again
    ]
    best = min(scores, key=lambda s: s.mse.sum())
    assert best.kind == "gaussian"
    assert np.all(best.nugget > 0.3 * noise**2)
    assert np.all(best.nugget < 3.0 * noise**2)
    # and scores better than the interpolator (no nugget) of the same kind and range would
    interp, _, _ = loo_residuals(D, e, best.kind, best.len_scale, 1e-9)
    assert np.all(best.mse < 0.8 * np.mean(interp**2, axis=0))
    # every kind was scored, inside the documented search box
    assert {s.kind for s in scores} == set(VARIOGRAM_KINDS)
    h_max = D.max()
    lo, hi = vg.LOO_LOG2_LEN
    assert all(h_max * 2.0**lo <= s.len_scale <= h_max * 2.0**hi for s in scores)


def test_loo_selection_with_a_fixed_nugget(train) -> None:
    q, _, e = train
    X, Z = q[:80], e[:80]
    D = cdist(X, X)
    for s in select_variogram_loo(D, Z, models=("exponential",), nugget=0.0):
        assert s.kind == "exponential" and np.all(s.nugget == 0.0)
        np.testing.assert_allclose(s.psill, Z.var(axis=0))
    for s in select_variogram_loo(D, Z, models=("gaussian",), nugget=1e-3):
        np.testing.assert_array_equal(s.nugget, 1e-3)
        np.testing.assert_allclose(s.psill, Z.var(axis=0) - 1e-3)
    with pytest.raises(ValueError):
        select_variogram_loo(D, Z, models=("linear",))
    with pytest.raises(ValueError):
        select_variogram_loo(D[:5, :5], Z)
