"""The 95 % bound of the remaining 3-D error and the models' predictive covariances."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import chi2

from app.compensation.crossval import calibrate_uncertainty, cross_validate_model
from app.compensation.idw import IDWModel
from app.compensation.kriging import KrigingModel
from app.compensation.uncertainty import ISOTROPIC_FACTOR, bound95, calibrate, diag_cov


@pytest.mark.parametrize(
    ("lam", "dof"), [((1.0, 1.0, 1.0), 3), ((1.0, 1.0, 0.0), 2), ((1.0, 0.0, 0.0), 1)]
)
def test_bound_matches_chi_square_where_it_is_one(lam: tuple[float, ...], dof: int) -> None:
    sigma = 0.03
    cov = np.diag(np.array(lam) * sigma**2)
    expected = sigma * math.sqrt(chi2.ppf(0.95, dof))
    assert bound95(cov) == pytest.approx(expected, rel=2e-3)


def test_isotropic_bound_is_about_2_8_sigma_not_1_96() -> None:
    assert pytest.approx(math.sqrt(chi2.ppf(0.95, 3)), rel=1e-12) == ISOTROPIC_FACTOR
    assert bound95(np.eye(3)) == pytest.approx(2.7955, abs=0.01)


def test_anisotropic_full_covariance_bound_covers_95_percent() -> None:
    rng = np.random.default_rng(1)
    A = rng.normal(size=(3, 3))
    cov = A @ A.T * 0.01 + np.diag([1e-4, 0.0, 0.0])
    r = bound95(cov)
    draws = rng.multivariate_normal(np.zeros(3), cov, size=400_000)
    assert np.mean(np.linalg.norm(draws, axis=1) <= r) == pytest.approx(0.95, abs=2e-3)
    # rotating the covariance changes nothing
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    assert bound95(Q @ cov @ Q.T) == pytest.approx(r, rel=1e-9)


def test_bound_vectorised_and_non_finite_is_inf() -> None:
    covs = np.stack([np.eye(3), 4 * np.eye(3), np.full((3, 3), np.nan)])
    out = bound95(covs)
    assert out[1] == pytest.approx(2 * out[0])
    assert math.isinf(out[2])


def _data(n: int = 160, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    q = rng.uniform(-40, 40, size=(n, 6))
    p = rng.uniform(-500, 500, size=(n, 3))
    e = 0.2 * np.sin(q[:, :3] / 15.0) + rng.normal(0, 0.02, size=(n, 3))
    return q, p, e


def test_kriging_variance_small_at_data_large_away_and_kept_in_the_artifact() -> None:
    q, p, e = _data()
    m = KrigingModel().fit(q, p, e)
    near = np.diagonal(m.predict_cov(q[:5] + 0.01, p[:5]), axis1=1, axis2=2)
    far = np.diagonal(m.predict_cov(q[:5] + 200.0, p[:5]), axis1=1, axis2=2)
    nugget = np.array([v.nugget for v in m.variograms])
    assert np.all(near >= 0.9 * nugget)  # the nugget is in
    assert np.all(far > 3 * near)
    assert m.predict_cov(q[0], p[0]).shape == (3, 3)
    back = KrigingModel.from_bytes(m.to_bytes())
    np.testing.assert_allclose(back.predict_cov(q[:5], p[:5]), m.predict_cov(q[:5], p[:5]))


def test_standin_is_calibrated_on_cv_and_grows_with_distance() -> None:
    q, p, e = _data()
    m = IDWModel().fit(q, p, e)
    assert m.uncertainty["method"] == "distance_standin"
    assert m.uncertainty["calibrated"] is False
    cv = cross_validate_model(m.clone(), q, p, e, k=5, uncertainty=True)
    cal = calibrate_uncertainty(m, cv)
    assert m.uncertainty["calibrated"] is True
    assert 0.93 <= cal.coverage <= 0.97
    assert cal.mean_bound_mm > 0
    c_near = m.predict_cov(q[:3], p[:3])
    c_far = m.predict_cov(q[:3] + 60.0, p[:3])
    assert np.all(bound95(c_far) >= bound95(c_near))
    back = IDWModel.from_bytes(m.to_bytes())
    assert back.uncertainty == m.uncertainty


def test_calibration_scales_an_overconfident_model_to_95_percent() -> None:
    rng = np.random.default_rng(3)
    r = rng.normal(0, 0.1, size=(2000, 3))
    cal = calibrate("kriging_variance", r, diag_cov(np.full((2000, 3), 0.05**2)), None)
    assert cal.coverage_raw < 0.5
    assert cal.scale == pytest.approx(4.0, rel=0.1)
    assert cal.coverage == pytest.approx(0.95, abs=0.005)
    ok = calibrate("kriging_variance", r, diag_cov(np.full((2000, 3), 0.1**2)), None)
    assert ok.scale == 1.0  # already calibrated: kept


def test_tolerance_region_overrides_robot_and_request_only_tightens() -> None:
    from app.compensation.uncertainty import Tolerance

    t = Tolerance(0.25, (("r1", 0.5),), None)
    assert t.for_region(None) == 0.25 and t.for_region("r1") == 0.5
    assert Tolerance(0.25, (), 1.0).for_region(None) == 0.25  # a request cannot widen
    assert Tolerance(0.25, (), 0.1).for_region(None) == 0.1
    assert Tolerance().for_region(None) is None and not Tolerance().is_set


def test_kinematic_covariance_is_the_identification_propagated(field, train, test_set) -> None:
    from app.calibration.identification import _Chain, tcp_jacobian
    from app.compensation import create_model, load_model

    q, p, e = train
    rng = np.random.default_rng(5)
    m = create_model("kinematic", kinematics=(field.nominal, field.tool))
    m.fit(q, p, e + rng.normal(0, 0.02, e.shape))
    ident = m.identified
    assert m.uncertainty_method == "propagated_covariance" and ident.covariance is not None
    qt, pt, _ = test_set
    J = tcp_jacobian(ident.nominal, ident.nominal_tool, ident.names, ident.values, qt[:4])
    # the Jacobian against central differences of the chain's positions (mm, rad)
    chain = _Chain(ident.nominal, ident.nominal_tool, ident.names)
    x = np.array(ident.values)
    x[chain.is_angle] = np.radians(x[chain.is_angle])
    for j in (0, len(x) // 2, len(x) - 1):
        h = np.zeros_like(x)
        h[j] = 1e-6
        dp = chain.positions_jacobian(x + h, qt[:4], with_jac=False)[0]
        dm = chain.positions_jacobian(x - h, qt[:4], with_jac=False)[0]
        np.testing.assert_allclose(J[:, :, j], (dp - dm) / 2e-6, atol=1e-4, rtol=1e-5)
    want = np.einsum("mik,kl,mjl->mij", J, ident.covariance, J) + ident.sigma_mm**2 * np.eye(3)
    np.testing.assert_allclose(m.predict_cov(qt[:4], pt[:4], raw=True), want, rtol=1e-9)
    back = load_model(m.to_bytes())
    np.testing.assert_allclose(back.predict_cov(qt[:4], pt[:4]), m.predict_cov(qt[:4], pt[:4]))


def test_greedy_uncertainty_update_is_the_kriging_system_extended_by_the_pick() -> None:
    import copy

    from app.compensation import sampling

    q, p, e = _data(120)
    m = KrigingModel().fit(q, p, e)
    rng = np.random.default_rng(2)
    cand = rng.uniform(-60, 60, size=(300, 6))
    var0 = np.trace(m.predict_cov(cand, None, raw=True), axis1=1, axis2=2)
    picks, scores = sampling.greedy_uncertainty(m, cand, np.zeros((300, 3)), 3)
    assert picks[0] == int(np.argmax(var0))
    assert scores == sorted(scores, reverse=True)  # variances only shrink
    # after the first pick: the variances of the system with that sample added
    ext = copy.copy(m)
    ext._set_train_inputs(np.vstack([m._X_train, cand[picks[0]]]))
    ext._kinv = None
    var1 = ext._raw_variance_inputs(cand).sum(axis=1)
    var1[picks[0]] = -np.inf
    assert picks[1] == int(np.argmax(var1))
    # the stand-in: farthest-first in the model's input space
    idw = IDWModel().fit(q, p, e)
    picks, _ = sampling.greedy_uncertainty(idw, cand, np.zeros((300, 3)), 2)
    assert picks[0] == int(np.argmax(idw.extrapolation_distance(cand, None)))
