"""Models trained on demand off the request path, activated, asked for predictions."""

from __future__ import annotations

import numpy as np

from tests.helpers import KR500_TOOL, assert_problem, make_robot, reference_tcp, wait_model

PERTURBED = dict(
    a=[501.0, -1300.0, 54.8, 0.2, 0, 0],
    d=[1045.4, 0.3, 0, -1024.8, 0.1, 0],
    alpha=[-90.02, 0.01, -89.97, 90.02, -90.01, 180],
    offset=[0.01, 180.02, -90.01, 0.0, 0.02, 0],
    direction=[-1, 1, 1, 1, 1, 1],
)


CENTRE_Q = (20.0, -60.0, 70.0, 10.0, 50.0, -20.0)


def _campaign_with_smooth_errors(  # type: ignore[no-untyped-def]
    client, robot_id: int, n: int = 150, centre=CENTRE_Q, region_id: int | None = None
) -> tuple[int, np.ndarray]:
    """Errors from a slightly different DH: a smooth, realistic field in joint space,
    sampled densely (+-10 deg around one configuration) as a region's campaign is."""
    rng = np.random.default_rng(11)
    joints = np.array(centre) + rng.uniform(-10, 10, (n, 6))
    nominal = np.array([reference_tcp(list(q), KR500_TOOL) for q in joints])
    true = np.array([reference_tcp(list(q), KR500_TOOL, PERTURBED) for q in joints])
    body = {"robot_id": robot_id, "name": f"c{n}-{centre[0]}", "region_id": region_id}
    c = client.post("/api/v1/campaigns", json=body).json()
    r = client.post(
        f"/api/v1/campaigns/{c['id']}/measurements",
        json={
            "frame": "base",
            "points": [
                {"joints": list(q), "measured": list(p)} for q, p in zip(joints, true, strict=True)
            ],
        },
    )
    assert r.status_code == 201, r.text
    return c["id"], true - nominal


_wait = wait_model


def test_train_activate_predict(client) -> None:
    robot = make_robot(client)
    cid, errors = _campaign_with_smooth_errors(client, robot["id"])
    assert_problem(client.get(f"/api/v1/robots/{robot['id']}/active-model"), 404, "no active")

    r = client.post(
        "/api/v1/models", json={"robot_id": robot["id"], "kind": "idw", "campaign_ids": [cid]}
    )
    assert r.status_code == 202, r.text
    assert r.json()["status"] == "queued"
    m = _wait(client, r.json()["id"])
    assert m["status"] == "ready", m["error"]
    cv = m["metrics"]["cv"]
    assert cv["n"] == 150 and cv["k"] == 5
    # a smooth field is predicted much better than by not compensating at all
    assert cv["mean_mm"] < 0.5 * cv["baseline_mean_mm"]
    assert m["correction_limit_mm"] >= 1.25 * m["diagnostics"]["training_max_error_mm"] - 1e-9
    assert m["artifact_sha256"] and m["n_points"] == 150

    act = client.post(f"/api/v1/models/{m['id']}/activate")
    assert act.status_code == 200, act.text
    assert client.get(f"/api/v1/robots/{robot['id']}/active-model").json()["model_id"] == m["id"]
    assert client.get(f"/api/v1/models/{m['id']}").json()["active"] is True

    # IDW is exact at its training points
    pred = client.post(f"/api/v1/models/{m['id']}/predict", json={"campaign_id": cid}).json()
    assert np.abs(np.array(pred["errors"]) - errors).max() < 1e-9
    assert not any(pred["extrapolation"])
    far = client.post(
        f"/api/v1/models/{m['id']}/predict", json={"joints": [[170, -125, 140, 170, 115, 170]]}
    ).json()
    assert far["extrapolation"] == [True]


def test_kriging_and_elm_train(client) -> None:
    robot = make_robot(client)
    cid, _ = _campaign_with_smooth_errors(client, robot["id"], n=120)
    ids = [
        client.post(
            "/api/v1/models", json={"robot_id": robot["id"], "kind": kind, "campaign_ids": [cid]}
        ).json()["id"]
        for kind in ("kriging", "elm")
    ]
    for mid in ids:
        m = _wait(client, mid)
        assert m["status"] == "ready", m["error"]
        assert m["metrics"]["cv_mean_mm"] < m["metrics"]["cv"]["baseline_mean_mm"]


def test_bad_model_requests_store_nothing(client, counts) -> None:
    robot = make_robot(client)
    other = make_robot(client, name="other")
    cid, _ = _campaign_with_smooth_errors(client, robot["id"], n=20)
    few, _ = _campaign_with_smooth_errors(client, robot["id"], n=5)
    empty = client.post("/api/v1/campaigns", json={"robot_id": robot["id"], "name": "e"}).json()
    before = counts()
    body = assert_problem(
        client.post(
            "/api/v1/models",
            json={"robot_id": robot["id"], "campaign_ids": [few], "kind": "kinematic"},
        ),
        422,
        "5 points; a kinematic model needs at least 12",
    )
    assert body["errors"][0]["loc"] == ["body", "campaign_ids"]
    base = {"robot_id": robot["id"], "campaign_ids": [cid]}
    body = assert_problem(
        client.post("/api/v1/models", json={**base, "kind": "magic"}), 422, "unknown model kind"
    )
    assert body["errors"][0]["loc"] == ["body", "kind"]
    body = assert_problem(
        client.post("/api/v1/models", json={**base, "kind": "elm", "params": {"neurons": -3}}), 422
    )
    assert body["errors"][0]["loc"][:2] == ["body", "params"]
    assert_problem(
        client.post("/api/v1/models", json={**base, "kind": "idw", "robot_id": other["id"]}),
        422,
        "does not exist for robot",
    )
    assert_problem(
        client.post("/api/v1/models", json={**base, "kind": "idw", "campaign_ids": [empty["id"]]}),
        422,
        "no measurements",
    )
    assert_problem(client.post("/api/v1/models/77/activate"), 404, "model 77")
    assert counts() == before


def test_kinematic_and_hybrid_need_the_robot_and_get_it(client) -> None:
    """Geometric-only errors: the identified model predicts held-out errors exactly."""
    robot = make_robot(client)
    cid, _ = _campaign_with_smooth_errors(client, robot["id"], n=150)
    ids = {
        kind: client.post(
            "/api/v1/models", json={"robot_id": robot["id"], "kind": kind, "campaign_ids": [cid]}
        ).json()["id"]
        for kind in ("kinematic", "hybrid")
    }
    rng = np.random.default_rng(12)
    held_out = np.array([20.0, -60.0, 70.0, 10.0, 50.0, -20.0]) + rng.uniform(-8, 8, (10, 6))
    want = np.array(
        [
            reference_tcp(list(q), KR500_TOOL, PERTURBED) - reference_tcp(list(q), KR500_TOOL)
            for q in held_out
        ]
    )
    for kind, mid in ids.items():
        m = _wait(client, mid)
        assert m["status"] == "ready", (kind, m["error"])
        assert m["metrics"]["cv_max_mm"] < 1e-3, (kind, m["metrics"])
        pred = client.post(f"/api/v1/models/{mid}/predict", json={"joints": held_out.tolist()})
        assert np.abs(np.array(pred.json()["errors"]) - want).max() < 1e-4, kind


def test_hybrid_on_region_campaigns_has_a_residual_per_region(client) -> None:
    """Default-tool campaigns that sample two regions: one identification, one residual
    kriging per region (diagnostics name the regions), and it still predicts the field."""
    robot = make_robot(client, "kr500-hybrid-regions")
    rid = robot["id"]
    cids, region_ids = [], []
    for k, centre in enumerate([CENTRE_Q, (-30.0, -70.0, 80.0, -20.0, 60.0, 30.0)]):
        pose = client.post(f"/api/v1/robots/{rid}/fk", json={"joints": [list(centre)]})
        center = pose.json()["poses"][0]
        region = client.post(
            f"/api/v1/robots/{rid}/regions",
            json={"name": f"h{k}", "center": center, "max_angle_deg": 30},
        )
        assert region.status_code == 201, region.text
        region_ids.append(region.json()["id"])
        cid, _ = _campaign_with_smooth_errors(
            client, rid, n=60, centre=centre, region_id=region_ids[-1]
        )
        cids.append(cid)
    body = {"kind": "hybrid", "campaign_ids": cids, "params": {"residual_per_region": True}}
    r = client.post("/api/v1/models", json={"robot_id": rid, **body})
    assert r.status_code == 202, r.text
    m = _wait(client, r.json()["id"])
    assert m["status"] == "ready", m["error"]
    assert m["params"]["residual_per_region"] is True
    residual = m["diagnostics"]["residual"]
    assert sorted(residual["regions"]) == sorted(str(i) for i in region_ids)
    assert all(d["diagnostics"]["n_train"] == 60 for d in residual["regions"].values())
    assert m["metrics"]["cv_max_mm"] < 1e-3  # geometric-only errors: the identification spans them
