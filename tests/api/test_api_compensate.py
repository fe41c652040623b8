"""/compensate: the fixed point c + e(q(c)) = p, every refusal with its code, the audit log."""

from __future__ import annotations

import numpy as np

from tests.api.test_api_models import _campaign_with_smooth_errors, _wait
from tests.helpers import KR500_TOOL, assert_problem, make_robot, pose_matrix, reference_tcp

CENTRE = [20.0, -60.0, 70.0, 10.0, 50.0, -20.0]


def _pose_at(joints: list[float]) -> dict:
    """The nominal default-tool frame at ``joints`` as a request pose."""
    from scipy.spatial.transform import Rotation

    from tests.helpers import KR500_DH, _h

    T = np.eye(4)
    for i, q in enumerate(joints):
        th = KR500_DH["direction"][i] * q + KR500_DH["offset"][i]
        T = (
            T
            @ _h(Rotation.from_euler("z", th, degrees=True))
            @ _h(t=(KR500_DH["a"][i], 0, KR500_DH["d"][i]))
            @ _h(Rotation.from_euler("x", KR500_DH["alpha"][i], degrees=True))
        )
    T = T @ pose_matrix(KR500_TOOL)
    abc = Rotation.from_matrix(T[:3, :3]).as_euler("ZYX", degrees=True)
    return dict(zip("xyzabc", [*T[:3, 3], *abc], strict=True))


def _trained(client, **model_extra):  # type: ignore[no-untyped-def]
    robot = make_robot(client)
    cid, _ = _campaign_with_smooth_errors(client, robot["id"])
    r = client.post(
        "/api/v1/models",
        json={"robot_id": robot["id"], "kind": "kriging", "campaign_ids": [cid], **model_extra},
    )
    m = _wait(client, r.json()["id"])
    assert m["status"] == "ready", m["error"]
    return robot, m


def test_fixed_point_and_audit(client) -> None:
    robot, m = _trained(client)
    url = f"/api/v1/robots/{robot['id']}/compensate"
    pose = _pose_at([22.0, -58.0, 72.0, 8.0, 48.0, -18.0])
    assert_problem(client.post(url, json={"pose": pose}), 422, "no active model")
    client.post(f"/api/v1/models/{m['id']}/activate")

    r = client.post(url, json={"pose": pose, "joints_hint": CENTRE})
    assert r.status_code == 200, r.text
    out = r.json()
    p = np.array([pose[k] for k in "xyz"])
    c = np.array([out["pose"][k] for k in "xyz"])
    assert np.allclose(c - p, out["correction"], atol=1e-9)
    # the commanded joints put the nominal TCP at c ...
    assert np.abs(reference_tcp(out["joints"], KR500_TOOL) - c).max() < 1e-6
    # ... and the model's predicted error there lands the real TCP on p
    pred = client.post(f"/api/v1/models/{m['id']}/predict", json={"joints": [out["joints"]]})
    e = np.array(pred.json()["errors"][0])
    assert np.abs(c + e - p).max() < 2e-4
    assert 1 <= out["iterations"] < 30 and out["model_id"] == m["id"]
    # the answer keeps the orientation of the request (default tool, no Step 5 change)
    R_in = pose_matrix([*p, pose["a"], pose["b"], pose["c"]])[:3, :3]
    R_out = pose_matrix([*c, out["pose"]["a"], out["pose"]["b"], out["pose"]["c"]])[:3, :3]
    assert np.degrees(np.arccos(np.clip((np.trace(R_in.T @ R_out) - 1) / 2, -1, 1))) < 1e-6

    unreachable = {**pose, "x": 9000.0}
    assert_problem(client.post(url, json={"pose": unreachable}), 422, "")
    assert client.post(url, json={"pose": unreachable}).json()["code"] == "unreachable"
    far = _pose_at([-100.0, -40.0, 30.0, 90.0, 80.0, 100.0])
    r = client.post(url, json={"pose": far, "joints_hint": [-100, -40, 30, 90, 80, 100]})
    assert r.status_code == 422 and r.json()["code"] == "extrapolation", r.text

    batch = client.post(f"{url}/batch", json={"poses": [pose, unreachable]}).json()["results"]
    assert batch[0]["result"] is not None and batch[1]["error"]["code"] == "unreachable"

    entries = client.get("/api/v1/audit", params={"robot_id": robot["id"]}).json()
    outcomes = [e["outcome"] for e in reversed(entries["entries"])]
    assert outcomes == ["refused", "ok", "refused", "refused", "refused", "partial"]
    assert entries["entries"][-2]["response"]["pose"] == out["pose"]


def test_correction_limit(client) -> None:
    robot, m = _trained(client, correction_limit_mm=0.001)
    client.post(f"/api/v1/models/{m['id']}/activate")
    pose = _pose_at([22.0, -58.0, 72.0, 8.0, 48.0, -18.0])
    r = client.post(
        f"/api/v1/robots/{robot['id']}/compensate", json={"pose": pose, "joints_hint": CENTRE}
    )
    assert r.status_code == 422 and r.json()["code"] == "correction_limit", r.text


def test_request_positions_are_bounded_like_every_input_pose(client) -> None:
    """A desired position beyond +-1 km is refused naming its field (single and batch), like
    every other input pose, before any model is looked up."""
    robot = make_robot(client)
    url = f"/api/v1/robots/{robot['id']}/compensate"
    far = {"x": 1e307, "y": 0.0, "z": 0.0}
    body = assert_problem(client.post(url, json={"pose": far}), 422)
    assert ["body", "pose", "x"] in [e["loc"] for e in body["errors"]]
    body = assert_problem(client.post(f"{url}/batch", json={"poses": [far]}), 422)
    assert ["body", "poses", 0, "x"] in [e["loc"] for e in body["errors"]]


def test_a_stale_active_model_is_flagged_and_a_named_one_refused(client) -> None:
    """A new base frame after training stales the model: the active one still answers, with
    a warning and listed in /health; naming it explicitly is refused (stale_model)."""
    robot = make_robot(client)
    base = f"/api/v1/robots/{robot['id']}/base-frame"
    r = client.post(base, json={"world_T_base": {"x": 1000, "y": 0, "z": 0}})
    assert r.status_code == 201, r.text
    cid, _ = _campaign_with_smooth_errors(client, robot["id"])  # measured in that frame
    r = client.post(
        "/api/v1/models", json={"robot_id": robot["id"], "kind": "idw", "campaign_ids": [cid]}
    )
    m = _wait(client, r.json()["id"])
    assert m["status"] == "ready", m["error"]
    assert client.post(f"/api/v1/models/{m['id']}/activate").status_code == 200
    url = f"/api/v1/robots/{robot['id']}/compensate"
    body = {"pose": _pose_at(CENTRE)}
    fresh = client.post(url, json=body)
    assert fresh.status_code == 200 and fresh.json()["warnings"] == [], fresh.text
    assert client.get("/health").json()["stale_active_models"] == []

    r = client.post(base, json={"world_T_base": {"x": 1001, "y": 0, "z": 0}})
    assert r.status_code == 201, r.text
    app = client.app
    app.state.compensation.cache.active_ttl_s = 0.0  # re-read the staleness now
    answer = client.post(url, json=body)
    assert answer.status_code == 200, answer.text
    assert any("stale" in w and "base frame" in w for w in answer.json()["warnings"])
    flagged = client.get("/health").json()["stale_active_models"]
    assert [(s["robot_id"], s["model_id"]) for s in flagged] == [(robot["id"], m["id"])]
    assert "base frame" in flagged[0]["reasons"][0]
    named = client.post(url, json={**body, "model_id": m["id"]})
    assert_problem(named, 422, "stale")
    assert named.json()["code"] == "stale_model"
