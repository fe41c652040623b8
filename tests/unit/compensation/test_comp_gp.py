"""The anisotropic (ARD) GP error model, against scikit-learn's GaussianProcessRegressor.

References: (1) scikit-learn's log marginal likelihood and its gradient for
``ConstantKernel * RBF(anisotropic) + WhiteKernel`` at the same theta; (2) scikit-learn's
``predict`` with the fitted kernel held fixed (``optimizer=None``) on the same data, mean
removed (``alpha=0``: no jitter beyond the white noise): the compiled dual-form predictor
must equal it; (3) a field that depends on one joint only, whose length scales must rank that
joint first.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

from app.compensation import MODEL_KINDS, create_model, load_model
from app.compensation.gp import (
    GPModel,
    _squared_differences,
    negative_log_marginal_likelihood,
)
from app.compensation.hybrid import HybridErrorModel


def _one_joint_field(n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    q = rng.uniform(-60.0, 60.0, size=(n, 6))
    e = np.stack(
        [
            0.2 * np.sin(np.radians(3.0 * q[:, 1])),
            0.1 * np.cos(np.radians(2.0 * q[:, 1])),
            0.05 * np.sin(np.radians(q[:, 1])),
        ],
        axis=1,
    )
    e += rng.normal(0.0, 0.01, size=e.shape)
    return q, np.zeros((n, 3)), e


def test_likelihood_and_gradient_equal_sklearn() -> None:
    rng = np.random.default_rng(3)
    X = rng.normal(size=(80, 4))
    z = np.sin(X[:, 0]) + 0.1 * rng.normal(size=80)
    z -= z.mean()
    theta = np.log([0.7, 0.8, 1.5, 3.0, 0.4, 0.02])
    kernel = ConstantKernel(1.0) * RBF(np.ones(4)) + WhiteKernel(0.1)
    ref = GaussianProcessRegressor(kernel, alpha=0.0, optimizer=None).fit(X, z)
    lml, grad = ref.log_marginal_likelihood(theta, eval_gradient=True)
    ours, our_grad = negative_log_marginal_likelihood(theta, _squared_differences(X), z)
    assert -ours == pytest.approx(lml, rel=1e-10)
    np.testing.assert_allclose(-our_grad, grad, rtol=1e-8, atol=1e-8)


def test_predictor_equals_sklearn_predict(field) -> None:
    q, p, e = field.sample(150, seed=4, noise_mm=0.01)
    model = GPModel({"subsample": 100}).fit(q, p, e)
    qt, pt, _ = field.sample(40, seed=5)
    ours = model.predict(qt, pt)
    for a in range(3):
        kernel = ConstantKernel(model.signal_var[a], "fixed") * RBF(
            model.length_scales[a], "fixed"
        ) + WhiteKernel(model.noise_var[a], "fixed")
        mu = e[:, a].mean()
        ref = GaussianProcessRegressor(kernel, alpha=0.0, optimizer=None).fit(q, e[:, a] - mu)
        np.testing.assert_allclose(ours[:, a], ref.predict(qt) + mu, rtol=1e-9, atol=1e-9)


def test_length_scales_rank_the_joint_that_matters() -> None:
    q, p, e = _one_joint_field(300, seed=1)
    model = create_model("gp-ard").fit(q, p, e)
    assert isinstance(model, GPModel)
    for ax in model.diagnostics["axes"]:
        assert ax["relevance_order"][0] == "j2"
        scales = ax["length_scales"]
        assert scales["j2"] * 10 < min(v for k, v in scales.items() if k != "j2")
        assert ax["noise_std_mm"] >= math.sqrt(model.params["noise_floor_mm2"]) * (1 - 1e-9)
    qt, pt, et = _one_joint_field(100, seed=2)
    resid = np.linalg.norm(model.predict(qt, pt) - et, axis=1)
    assert float(np.sqrt(np.mean(resid**2))) < 0.03  # the noise is 0.017 mm (3-D)


def test_round_trip_and_registry(field) -> None:
    q, p, e = field.sample(120, seed=6, noise_mm=0.01)
    model = create_model("gp-ard", {"subsample": 60}).fit(q, p, e)
    assert MODEL_KINDS["gp-ard"] is GPModel
    back = load_model(model.to_bytes())
    qt, pt, _ = field.sample(20, seed=7)
    np.testing.assert_array_equal(back.predict(qt, pt), model.predict(qt, pt))
    one = model.predict_one(qt[0], pt[0])
    np.testing.assert_allclose(one, model.predict(qt[:1], pt[:1])[0], rtol=0, atol=1e-12)
    assert back.diagnostics["axes"][0]["length_scales"].keys() == {f"j{j}" for j in range(1, 7)}


def test_too_many_points_is_a_fit_error(field) -> None:
    from app.compensation import ModelFitError

    q, p, e = field.sample(30, seed=8)
    with pytest.raises(ModelFitError, match="max_points"):
        GPModel({"max_points": 20}).fit(q, p, e)


def test_hybrid_with_gp_residual(field) -> None:
    q, p, e = field.sample(200, seed=9, noise_mm=0.01)
    model = create_model(
        "hybrid", {"residual_model": "gp-ard"}, kinematics=(field.nominal, field.tool)
    ).fit(q, p, e)
    assert isinstance(model, HybridErrorModel)
    assert model.diagnostics["residual"]["kind"] == "gp-ard"
    assert "length_scales" in model.diagnostics["residual"]["diagnostics"]["axes"][0]
    back = load_model(model.to_bytes())
    qt, pt, _ = field.sample(20, seed=10)
    np.testing.assert_array_equal(back.predict(qt, pt), model.predict(qt, pt))


def test_hybrid_auto_residual_reports_its_choice(field) -> None:
    from app.compensation import ModelParamError

    q, p, e = field.sample(150, seed=11, noise_mm=0.01)
    model = create_model(
        "hybrid", {"residual_model": "auto"}, kinematics=(field.nominal, field.tool)
    ).fit(q, p, e)
    sel = model.diagnostics["residual_selection"]
    assert set(sel["scores"]) == {"gp-ard", "kriging", "idw"}
    best = min(sel["scores"], key=lambda k: sel["scores"][k]["holdout_mean_mm"])
    assert sel["chosen"] == best == model.diagnostics["residual"]["kind"]
    assert sel["n_holdout"] == 30 and sel["n_fit"] == 120
    back = load_model(model.to_bytes())
    qt, pt, _ = field.sample(20, seed=12)
    np.testing.assert_array_equal(back.predict(qt, pt), model.predict(qt, pt))
    with pytest.raises(ModelParamError) as exc:
        create_model(
            "hybrid",
            {"residual_model": "auto", "residual_params": {"neighbours": 3}},
            kinematics=(field.nominal, field.tool),
        )
    assert exc.value.field == "residual_params"
