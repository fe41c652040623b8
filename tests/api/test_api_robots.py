"""Robots, presets, base frames and regions."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from tests.helpers import KR500_TOOL, assert_problem, make_robot, pose_matrix


def test_presets_listed_with_seed_numbers(client) -> None:
    presets = {p["name"]: p for p in client.get("/api/v1/robot-presets").json()}
    assert {"kuka-kr500-2830", "kuka-kr210-r2700"} <= set(presets)
    kr500 = presets["kuka-kr500-2830"]
    assert [r["a"] for r in kr500["dh"]] == [500.5065, -1300.4225, 54.39, 0, 0, 0]
    assert [r["d"] for r in kr500["dh"]] == [1045, 0, 0, -1025.1913, 0, 0]
    assert [r["alpha"] for r in kr500["dh"]] == [-90, 0, -90, 90, -90, 180]
    tool = kr500["default_tool"]
    assert [tool[k] for k in "xyzabc"] == KR500_TOOL


def test_create_from_preset_and_read_back(client) -> None:
    robot = make_robot(client)
    got = client.get(f"/api/v1/robots/{robot['id']}").json()
    assert got["preset"] == "kuka-kr500-2830" and got["version"] == 1
    assert len(got["dh"]) == 6 and len(got["joint_limits"]) == 6
    assert got["world_T_base"] is None
    assert [r["id"] for r in client.get("/api/v1/robots").json()] == [robot["id"]]


def test_create_from_dh(client) -> None:
    dh = [{"a": 0, "d": 100 * i, "alpha": 90, "theta_offset": 0} for i in range(6)]
    r = client.post("/api/v1/robots", json={"name": "custom", "dh": dh})
    assert r.status_code == 201, r.text
    assert r.json()["joint_limits"] == [[-360.0, 360.0]] * 6


def test_duplicate_robot_name_is_409_and_stores_nothing(client, counts) -> None:
    make_robot(client)
    before = counts()
    assert_problem(
        client.post("/api/v1/robots", json={"name": "kr500", "preset": "kuka-kr500-2830"}),
        409,
        "kr500",
    )
    assert counts() == before


def test_bad_robot_bodies(client, counts) -> None:
    before = counts()
    assert_problem(client.post("/api/v1/robots", json={"name": "x"}), 422, "preset")
    assert_problem(
        client.post("/api/v1/robots", json={"name": "x", "preset": "abb-irb"}), 422, "unknown"
    )
    r = client.post("/api/v1/robots", json={"name": "x", "dh": [{"a": 0, "d": 0, "alpha": 0}]})
    body = assert_problem(r, 422, "dh")
    assert body["errors"][0]["loc"][:2] == ["body", "dh"]
    limits = [[10, -10]] + [[-1, 1]] * 5
    r = client.post(
        "/api/v1/robots", json={"name": "x", "preset": "kuka-kr500-2830", "joint_limits": limits}
    )
    assert_problem(r, 422, "joint_limits[0]")
    assert counts() == before


def test_absurd_robot_lengths_are_refused(client, counts) -> None:
    """Lengths beyond 1 km would overflow forward kinematics to inf and NaN (found by the
    schemathesis run: a 500 from /fk and /tcp-calibrations on such a robot): 422 on the field."""
    before = counts()
    dh = [{"a": 0, "d": 100 * i, "alpha": 90} for i in range(6)]
    dh[2]["d"] = 1.5e308
    body = assert_problem(client.post("/api/v1/robots", json={"name": "x", "dh": dh}), 422)
    assert body["errors"][0]["loc"] == ["body", "dh", 2, "d"]
    for field in ("base", "default_tool"):
        huge = {"x": 0.0, "y": -2e6, "z": 0.0}
        r = client.post(
            "/api/v1/robots", json={"name": "x", "preset": "kuka-kr500-2830", field: huge}
        )
        body = assert_problem(r, 422)
        assert body["errors"][0]["loc"] == ["body", field, "y"]
    dh[2]["d"] = 1e6  # the bound itself is accepted
    assert client.post("/api/v1/robots", json={"name": "big", "dh": dh}).status_code == 201
    after = counts()
    assert after["robots"] == before["robots"] + 1


def test_unknown_robot_is_404(client) -> None:
    assert_problem(client.get("/api/v1/robots/999"), 404, "robot 999")


def test_base_frame_from_pose_and_history(client) -> None:
    robot = make_robot(client)
    url = f"/api/v1/robots/{robot['id']}/base-frame"
    for x in (1000.0, 1001.0):
        r = client.post(url, json={"world_T_base": {"x": x, "y": 2, "z": 3, "a": 10}})
        assert r.status_code == 201, r.text
    hist = client.get(f"/api/v1/robots/{robot['id']}/base-frames").json()
    assert [h["world_T_base"]["x"] for h in hist] == [1001.0, 1000.0]
    assert [h["is_current"] for h in hist] == [True, False]
    assert client.get(f"/api/v1/robots/{robot['id']}").json()["world_T_base"]["x"] == 1001.0


def test_base_frame_from_reference_targets(client) -> None:
    robot = make_robot(client)
    world_T_P = pose_matrix([3000.0, -500.0, 200.0, 30.0, 2.0, -1.0])
    P_T_base = [100.0, 50.0, 0.0, 0.0, 0.0, 90.0]
    targets_P = np.array([[0.0, 0, 0], [1500, 0, 0], [0, 1200, 0], [700, 600, 5]])
    targets_W = targets_P @ world_T_P[:3, :3].T + world_T_P[:3, 3]
    r = client.post(
        f"/api/v1/robots/{robot['id']}/base-frame",
        json={
            "targets_platform": targets_P.tolist(),
            "targets_world": targets_W.tolist(),
            "platform_T_base": dict(zip("xyzabc", P_T_base, strict=True)),
        },
    )
    assert r.status_code == 201, r.text
    body = r.json()
    assert body["diagnostics"]["max_mm"] < 1e-9
    got = pose_matrix([body["world_T_base"][k] for k in "xyzabc"])
    want = world_T_P @ pose_matrix(P_T_base)
    assert np.allclose(got[:3, 3], want[:3, 3], atol=1e-8)
    ang = Rotation.from_matrix(got[:3, :3].T @ want[:3, :3]).magnitude()
    assert ang < 1e-10


def test_collinear_targets_refused(client, counts) -> None:
    robot = make_robot(client)
    before = counts()
    line = [[0.0, 0, 0], [100, 0, 0], [200, 0, 0]]
    r = client.post(
        f"/api/v1/robots/{robot['id']}/base-frame",
        json={
            "targets_platform": line,
            "targets_world": line,
            "platform_T_base": {"x": 0, "y": 0, "z": 0},
        },
    )
    assert_problem(r, 422, "collinear")
    assert counts() == before


def test_four_regions_and_tools(client, counts) -> None:
    robot = make_robot(client)
    url = f"/api/v1/robots/{robot['id']}/regions"
    for i, angle in enumerate((-95, -55, 55, 95), start=1):
        r = client.post(
            url,
            json={
                "name": f"omega{i}",
                "center": {"x": 2000, "y": 300 * i, "z": 1200, "a": 0, "b": 90, "c": angle},
                "max_angle_deg": 20,
                "bounds": {"min": [1800, 0, 900], "max": [2300, 1500, 1600]},
            },
        )
        assert r.status_code == 201, r.text
    regions = client.get(url).json()
    assert [g["name"] for g in regions] == ["omega1", "omega2", "omega3", "omega4"]
    assert all(g["tool"] is None for g in regions)

    before = counts()
    assert_problem(
        client.post(
            url, json={"name": "omega1", "center": {"x": 0, "y": 0, "z": 0}, "max_angle_deg": 10}
        ),
        409,
        "omega1",
    )
    assert_problem(
        client.post(
            url, json={"name": "z", "center": {"x": 0, "y": 0, "z": 0}, "max_angle_deg": 0}
        ),
        422,
        "max_angle_deg",
    )
    assert_problem(
        client.post(
            url,
            json={
                "name": "z",
                "center": {"x": 0, "y": 0, "z": 0},
                "max_angle_deg": 5,
                "bounds": {"min": [0, 0, 0], "max": [1, -1, 1]},
            },
        ),
        422,
        "min[1]",
    )
    assert counts() == before

    rid = regions[0]["id"]
    tool = {"x": 452.23, "y": -4.71, "z": 383.8, "a": -77.64, "b": -89.91, "c": 76.9224}
    r = client.put(f"{url}/{rid}/tool", json={"tool": tool})
    assert r.status_code == 200, r.text
    assert r.json()["tool"] == tool and r.json()["tool_by"] == "bootstrap-admin"


def test_region_tool_from_measured_frame_is_eq_20_21(client) -> None:
    """World_T_BR . B_T_W(q) . WR_T_TDR = World_T_TDR, solved for WR_T_TDR."""
    robot = make_robot(client)
    rid = client.post(
        f"/api/v1/robots/{robot['id']}/regions",
        json={"name": "r", "center": {"x": 2000, "y": 0, "z": 1000}, "max_angle_deg": 30},
    ).json()["id"]
    url = f"/api/v1/robots/{robot['id']}/regions/{rid}/tool"
    q = [10.0, -60.0, 80.0, 20.0, 40.0, -30.0]
    body = {"joints": q, "measured_tcp_world": {"x": 0, "y": 0, "z": 0}}
    assert_problem(client.put(url, json=body), 409, "base frame")

    world_T_base = [4000.0, 1000.0, -300.0, 170.0, 0.5, 0.2]
    client.post(
        f"/api/v1/robots/{robot['id']}/base-frame",
        json={"world_T_base": dict(zip("xyzabc", world_T_base, strict=True))},
    )
    true_tool = [450.5, -3.5, 387.7, 128.34, -89.85, -128.74]
    from tests.helpers import KR500_DH, _h

    T = np.eye(4)
    for i, qi in enumerate(q):
        th = KR500_DH["direction"][i] * qi + KR500_DH["offset"][i]
        T = (
            T
            @ _h(Rotation.from_euler("z", th, degrees=True))
            @ _h(t=(KR500_DH["a"][i], 0, KR500_DH["d"][i]))
            @ _h(Rotation.from_euler("x", KR500_DH["alpha"][i], degrees=True))
        )
    world_T_TDR = pose_matrix(world_T_base) @ T @ pose_matrix(true_tool)
    measured = Rotation.from_matrix(world_T_TDR[:3, :3]).as_euler("ZYX", degrees=True)
    body["measured_tcp_world"] = dict(zip("xyzabc", [*world_T_TDR[:3, 3], *measured], strict=True))
    r = client.put(url, json=body)
    assert r.status_code == 200, r.text
    got = pose_matrix([r.json()["tool"][k] for k in "xyzabc"])
    want = pose_matrix(true_tool)
    assert np.allclose(got[:3, 3], want[:3, 3], atol=1e-6)
    assert Rotation.from_matrix(got[:3, :3].T @ want[:3, :3]).magnitude() < 1e-9


def test_region_tool_from_targets_and_from_a_campaign(client, counts) -> None:
    from tests.helpers import KR500_DH, KR500_TOOL, _h, reference_tcp

    robot = make_robot(client)
    rid = robot["id"]
    world_T_base = [4000.0, 1000.0, -300.0, 170.0, 0.5, 0.2]
    client.post(
        f"/api/v1/robots/{rid}/base-frame",
        json={"world_T_base": dict(zip("xyzabc", world_T_base, strict=True))},
    )
    region = client.post(
        f"/api/v1/robots/{rid}/regions",
        json={"name": "r", "center": {"x": 2000, "y": 0, "z": 1000}, "max_angle_deg": 30},
    ).json()
    url = f"/api/v1/robots/{rid}/regions/{region['id']}/tool"
    q = [10.0, -60.0, 80.0, 20.0, 40.0, -30.0]
    true_tool = [451.24, -3.32, 386.91, 87.55, -89.86, -87.91]
    T = np.eye(4)
    for i, qi in enumerate(q):
        th = KR500_DH["direction"][i] * qi + KR500_DH["offset"][i]
        T = (
            T
            @ _h(Rotation.from_euler("z", th, degrees=True))
            @ _h(t=(KR500_DH["a"][i], 0, KR500_DH["d"][i]))
            @ _h(Rotation.from_euler("x", KR500_DH["alpha"][i], degrees=True))
        )
    world_T_TDR = pose_matrix(world_T_base) @ T @ pose_matrix(true_tool)
    targets_tool = np.array([[0.0, 0, 0], [60, 0, 0], [0, 40, 0], [0, 0, 30]])
    targets_world = targets_tool @ world_T_TDR[:3, :3].T + world_T_TDR[:3, 3]
    r = client.put(
        url,
        json={
            "joints": q,
            "targets_tool": targets_tool.tolist(),
            "targets_world": targets_world.tolist(),
        },
    )
    assert r.status_code == 200, r.text
    got = pose_matrix([r.json()["tool"][k] for k in "xyzabc"])
    assert np.allclose(got[:3, 3], true_tool[:3], atol=1e-6)
    assert r.json()["tool_method"] == "targets" and r.json()["tool_diagnostics"]["max_mm"] < 1e-6

    before = counts()
    line = [[0.0, 0, 0], [10, 0, 0], [20, 0, 0]]
    r = client.put(url, json={"joints": q, "targets_tool": line, "targets_world": line})
    assert_problem(r, 422, "targets_tool")
    assert counts() == before

    # position-only campaign: the translation is fitted, the rotation kept and said so
    rng = np.random.default_rng(5)
    joints = np.array(q) + rng.uniform(-15, 15, (40, 6))
    measured = np.array([reference_tcp(list(j), true_tool) for j in joints])
    c = client.post("/api/v1/campaigns", json={"robot_id": rid, "name": "tcp"}).json()
    client.post(
        f"/api/v1/campaigns/{c['id']}/measurements",
        json={
            "frame": "base",
            "points": [
                {"joints": list(j), "measured": list(p)}
                for j, p in zip(joints, measured, strict=True)
            ],
        },
    )
    r = client.put(url, json={"campaign_id": c["id"], "fit": "translation"})
    assert r.status_code == 200, r.text
    tool = r.json()["tool"]
    assert np.allclose([tool[k] for k in "xyz"], true_tool[:3], atol=1e-6)
    assert np.allclose([tool[k] for k in "abc"], KR500_TOOL[3:], atol=1e-9)
    assert "rotation" in r.json()["tool_diagnostics"]["note"]
