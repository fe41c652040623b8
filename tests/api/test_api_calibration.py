"""Kinematic identification over HTTP, applying it as a new robot version, plans."""

from __future__ import annotations

import numpy as np

from tests.api.test_api_models import PERTURBED
from tests.helpers import (
    KR500_TOOL,
    assert_problem,
    make_robot,
    random_joints,
    reference_tcp,
    wait_done,
)

_wait = wait_done


def test_identify_predict_apply(client, counts) -> None:
    robot = make_robot(client)
    rid = robot["id"]
    client.post(
        f"/api/v1/robots/{rid}/base-frame", json={"world_T_base": {"x": 10, "y": 0, "z": 0}}
    )
    client.post(
        f"/api/v1/robots/{rid}/regions",
        json={"name": "o1", "center": {"x": 2000, "y": 0, "z": 1000}, "max_angle_deg": 20},
    )
    joints = random_joints(300, seed=31)
    true = np.array([reference_tcp(list(q), KR500_TOOL, PERTURBED) for q in joints])
    c = client.post("/api/v1/campaigns", json={"robot_id": rid, "name": "ident"}).json()
    client.post(
        f"/api/v1/campaigns/{c['id']}/measurements",
        json={
            "frame": "base",
            "points": [
                {"joints": list(q), "measured": list(p)} for q, p in zip(joints, true, strict=True)
            ],
        },
    )

    r = client.post(
        f"/api/v1/robots/{rid}/kinematic-calibrations", json={"campaign_ids": [c["id"]]}
    )
    assert r.status_code == 202, r.text
    url = f"/api/v1/robots/{rid}/kinematic-calibrations/{r.json()['id']}"
    cal = _wait(client, url)
    assert cal["status"] == "ready", cal["error"]
    res = cal["result"]
    assert res["residual_before"]["rms"] > 1.0
    assert res["residual_after"]["rms"] < 1e-5  # noise-free, geometric-only data
    assert any(d["name"] == "d1" for d in res["dropped"])  # merged with the base z
    assert res["condition_number"] > 1

    held_out = random_joints(20, seed=32)
    pred = client.post(f"{url}/predict", json={"joints": held_out.tolist()}).json()["positions"]
    want = np.array([reference_tcp(list(q), KR500_TOOL, PERTURBED) for q in held_out])
    assert np.abs(np.array(pred) - want).max() < 1e-5

    new_id = client.post(f"{url}/apply").json()["robot_id"]
    new = client.get(f"/api/v1/robots/{new_id}").json()
    assert new["version"] == 2 and new["parent_id"] == rid and new["name"] == robot["name"]
    assert new["world_T_base"]["x"] == 10
    assert [g["name"] for g in client.get(f"/api/v1/robots/{new_id}/regions").json()] == ["o1"]
    fk = client.post(f"/api/v1/robots/{new_id}/fk", json={"joints": held_out.tolist()}).json()
    got = np.array([[p[k] for k in "xyz"] for p in fk["poses"]])
    assert np.abs(got - want).max() < 1e-5
    # the original robot record is untouched
    assert client.get(f"/api/v1/robots/{rid}").json()["dh"] == robot["dh"]
    before = counts()
    assert_problem(client.post(f"{url}/apply"), 409, "already applied")
    assert counts() == before


def test_plans(client) -> None:
    robot = make_robot(client)
    rid = robot["id"]
    plan = client.post(
        f"/api/v1/robots/{rid}/calibration-plans", json={"n": 30, "n_candidates": 300}
    ).json()
    assert len(plan["joints"]) == 30 and len(set(plan["indices"])) == 30
    region = client.post(
        f"/api/v1/robots/{rid}/regions",
        json={
            "name": "o1",
            "center": {"x": 2200, "y": 300, "z": 1300, "a": 0, "b": 90, "c": 0},
            "max_angle_deg": 20,
        },
    ).json()
    url = f"/api/v1/robots/{rid}/regions/{region['id']}/sampling-plan"
    assert_problem(client.post(url, json={"n": 10}), 409, "no calibrated tool")
    r = client.post(url, json={"n": 100, "tool": "default"})
    assert r.status_code == 200, r.text
    body = r.json()
    pos = np.array([[p[k] for k in "xyz"] for p in body["poses"]])
    assert np.all(np.abs(pos - [2200, 300, 1300]) <= np.array([150, 150, 250]) + 1e-9)
    ok = [j for j in body["joints"] if j is not None]
    assert len(ok) + len(body["refusals"]) == 100 and ok
    fk = client.post(f"/api/v1/robots/{rid}/fk", json={"joints": ok}).json()["poses"]
    ok_pos = pos[[i for i, j in enumerate(body["joints"]) if j is not None]]
    assert np.abs(np.array([[p[k] for k in "xyz"] for p in fk]) - ok_pos).max() < 1e-6
