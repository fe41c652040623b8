"""IDW against a brute-force implementation (Shepard and continuous weights); exactness at
the samples; continuity of the continuous weights where the neighbour set changes."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from app.compensation.idw import IDWModel


def idw_brute_force(X: np.ndarray, v: np.ndarray, x: np.ndarray, k: int, p: float) -> np.ndarray:
    d = np.sqrt(((X - x) ** 2).sum(axis=1))
    nearest = np.argsort(d, kind="stable")[:k]
    if d[nearest[0]] == 0:
        return v[d == 0].mean(axis=0)
    w = 1.0 / d[nearest] ** p
    return (w[:, None] * v[nearest]).sum(axis=0) / w.sum()


@settings(max_examples=25, deadline=None)
@given(
    k=st.integers(1, 20),
    power=st.floats(0.5, 4.0),
    space=st.sampled_from(["joints", "xyz"]),
    seed=st.integers(0, 1000),
)
def test_matches_brute_force(train, k: int, power: float, space: str, seed: int) -> None:
    q, p, e = train
    params = {"neighbours": k, "power": power, "input": space, "weights": "shepard"}
    model = IDWModel(params).fit(q, p, e)
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(q), 5)
    qt = q[idx] + rng.normal(0, 5.0, (5, 6))
    pt = p[idx] + rng.normal(0, 30.0, (5, 3))
    X = q if space == "joints" else (p - p.mean(0)) / p.std(0)
    Xt = qt if space == "joints" else (pt - p.mean(0)) / p.std(0)
    got = model.predict(qt, pt)
    for i in range(5):
        ref = idw_brute_force(X, e, Xt[i], k, power)
        np.testing.assert_allclose(got[i], ref, rtol=1e-10, atol=1e-12)


def test_exact_at_training_points_and_nearest_neighbour_for_k1(train) -> None:
    q, p, e = train
    model = IDWModel().fit(q, p, e)
    np.testing.assert_array_equal(model.predict(q, p), e)
    nn = IDWModel({"neighbours": 1}).fit(q, p, e)
    qt = q[:10] + 0.5
    d = np.linalg.norm(q[None, :, :] - qt[:, None, :], axis=2)
    np.testing.assert_array_equal(nn.predict(qt, None), e[d.argmin(axis=1)])


def test_more_neighbours_than_samples_is_clipped(train) -> None:
    q, p, e = train
    model = IDWModel({"neighbours": 1000}).fit(q[:12], p[:12], e[:12])
    assert model.diagnostics["neighbours"] == 12
    x = q[0] + 1.0
    np.testing.assert_allclose(
        model.predict(x, None), idw_brute_force(q[:12], e[:12], x, 12, 2.0), rtol=1e-12
    )


def test_duplicate_training_configurations_average(train) -> None:
    q, p, e = train
    q2 = np.vstack([q[:5], q[:1]])
    e2 = np.vstack([e[:5], e[:1] + 0.2])
    model = IDWModel().fit(q2, np.vstack([p[:5], p[:1]]), e2)
    np.testing.assert_allclose(model.predict(q[0], None), e[0] + 0.1, atol=1e-12)
    assert model.extrapolation_distance(q[:1], None)[0] == pytest.approx(0.0)


def idw_continuous_brute_force(
    X: np.ndarray, v: np.ndarray, x: np.ndarray, k: int, p: float
) -> np.ndarray:
    d = np.sqrt(((X - x) ** 2).sum(axis=1))
    order = np.argsort(d, kind="stable")
    if d[order[0]] == 0:
        return v[d == 0].mean(axis=0)
    R = d[order[k]]
    w = np.maximum(R - d[order[:k]], 0.0) / (R * d[order[:k]])
    w = w**p
    return (w[:, None] * v[order[:k]]).sum(axis=0) / w.sum()


@settings(max_examples=25, deadline=None)
@given(k=st.integers(1, 20), power=st.floats(0.5, 4.0), seed=st.integers(0, 1000))
def test_continuous_weights_match_brute_force(train, k: int, power: float, seed: int) -> None:
    q, p, e = train
    model = IDWModel({"neighbours": k, "power": power}).fit(q, p, e)
    assert model.params["weights"] == "continuous"
    rng = np.random.default_rng(seed)
    qt = q[rng.integers(0, len(q), 5)] + rng.normal(0, 5.0, (5, 6))
    got = model.predict(qt, None)
    for i in range(5):
        ref = idw_continuous_brute_force(q, e, qt[i], k, power)
        np.testing.assert_allclose(got[i], ref, rtol=1e-9, atol=1e-12)


def test_continuous_weights_do_not_jump_where_the_neighbour_set_changes(train) -> None:
    """Along a segment the k nearest change many times: the continuous prediction moves by
    steps that shrink with the sampling step, Shepard's keeps jumps."""
    q, p, e = train
    a, b = q[0], q[1]
    t = np.linspace(0.0, 1.0, 4001)[:, None]
    path = a + t * (b - a) + 3.0

    def largest_step(weights: str) -> float:
        m = IDWModel({"weights": weights}).fit(q, p, e)
        return float(np.linalg.norm(np.diff(m.predict(path, None), axis=0), axis=1).max())

    assert largest_step("continuous") < 0.2 * largest_step("shepard")


def test_old_artifacts_keep_shepard_weights(train) -> None:
    import io
    import json

    q, p, e = train
    model = IDWModel({"weights": "shepard"}).fit(q, p, e)
    with np.load(io.BytesIO(model.to_bytes())) as npz:
        arrays = {k: npz[k] for k in npz.files}
    meta = json.loads(arrays["__meta__"].tobytes())
    del meta["params"]["weights"]
    meta["model"] = {}
    arrays["__meta__"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    old = IDWModel.from_bytes(buf.getvalue())
    assert old.params["weights"] == "shepard"
    qt = q[:5] + 2.0
    np.testing.assert_array_equal(old.predict(qt, None), model.predict(qt, None))


@pytest.mark.parametrize("weights", ["continuous", "shepard"])
@pytest.mark.parametrize("k", [1, 8, 40])
def test_compiled_scan_equals_the_kd_tree_path(train, weights: str, k: int) -> None:
    """Up to 32 queries go through the compiled scan, more through the k-d tree: same
    predictions, exact hits included."""
    q, p, e = train
    model = IDWModel({"neighbours": k, "weights": weights}).fit(q, p, e)
    rng = np.random.default_rng(k)
    qt = np.vstack([q[:3], q[rng.integers(0, len(q), 97)] + rng.normal(0, 4.0, (97, 6))])
    tree = model.predict(qt, None)  # 100 queries
    scan = np.vstack([model.predict(qt[i : i + 20], None) for i in range(0, 100, 20)])
    np.testing.assert_allclose(scan, tree, rtol=1e-11, atol=1e-13)
    np.testing.assert_array_equal(scan[:3], e[:3])
