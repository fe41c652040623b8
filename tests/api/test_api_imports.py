"""Tracker-file imports (POST /campaigns/{id}/imports): all or nothing, line/column errors,
per-campaign registration of World_T_base and the tool, 6-DoF columns, a UR10 end to end."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from app.imports import parse_ipa
from tests.helpers import assert_problem, make_robot, pose_matrix, wait_model

DATA = Path(__file__).resolve().parents[1] / "data" / "imports"
SERIES_A = DATA / "ipa_series_a_head.csv"
SERIES_D = DATA / "ipa_series_d_head.csv"
UR10 = "universal-robots-ur10"
UR10_DH = dict(
    a=[0.0, -612.0, -572.3, 0.0, 0.0, 0.0],
    d=[127.3, 0.0, 0.0, 163.941, 115.7, 92.2],
    alpha=[90.0, 0.0, 0.0, 90.0, -90.0, 0.0],
)
UR10_TOOL = [0.0, 0.0, 109.0, 90.0456, 0.0, -0.0456]
"""The preset's default tool (the IPA data's initial T-Mac-to-flange transform, inverted)."""


def ur10_T(joints_deg: np.ndarray, tool: list[float], dh: dict = UR10_DH) -> np.ndarray:
    """Reference FK (n, 4, 4): the UR10's standard-DH product written out with scipy."""
    out = []
    for q in np.atleast_2d(joints_deg):
        T = np.eye(4)
        for i, th in enumerate(q):
            A = np.eye(4)
            A[:3, :3] = (
                Rotation.from_euler("z", th, degrees=True)
                * Rotation.from_euler("x", dh["alpha"][i], degrees=True)
            ).as_matrix()
            ct, st = np.cos(np.radians(th)), np.sin(np.radians(th))
            A[:3, 3] = [dh["a"][i] * ct, dh["a"][i] * st, dh["d"][i]]
            T = T @ A
        out.append(T @ pose_matrix(tool))
    return np.array(out)


def _pose(d: dict) -> list[float]:
    return [d[k] for k in "xyzabc"]


def _campaign(client, robot_id: int, name: str = "c", **extra) -> dict:  # type: ignore[no-untyped-def]
    r = client.post("/api/v1/campaigns", json={"robot_id": robot_id, "name": name, **extra})
    assert r.status_code == 201, r.text
    return r.json()


def _import(client, cid: int, data: bytes, fmt: str = "ipa", options: dict | None = None):  # type: ignore[no-untyped-def]
    form = {"format": fmt}
    if options is not None:
        form["options"] = json.dumps(options)
    return client.post(
        f"/api/v1/campaigns/{cid}/imports", files={"file": ("points.csv", data)}, data=form
    )


def _points(client, cid: int) -> list[dict]:
    page = client.get(f"/api/v1/campaigns/{cid}/measurements", params={"limit": 10_000}).json()
    return page["points"]


def _check_stored_against_reference(points: list[dict], campaign: dict, file: bytes) -> None:
    """Every stored column recomputed independently from the file and the campaign copies."""
    f = parse_ipa(file)
    T_wb = pose_matrix(_pose(campaign["world_T_base"]))
    b_T_w = np.linalg.inv(T_wb)
    T_nom = ur10_T(np.array([p["joints"] for p in points]), _pose(campaign["tool"]))
    raw = np.array([p["raw"] for p in points])
    assert np.allclose(raw, f.measured_xyz_mm, atol=1e-9)
    meas = raw @ b_T_w[:3, :3].T + b_T_w[:3, 3]
    assert np.abs(np.array([p["measured"] for p in points]) - meas).max() < 1e-6
    assert np.abs(np.array([p["nominal"] for p in points]) - T_nom[:, :3, 3]).max() < 1e-6
    err = np.array([p["error"] for p in points])
    assert np.abs(err - (meas - T_nom[:, :3, 3])).max() < 1e-6
    # orientation: the file's rx, ry, rz are scipy intrinsic "XYZ" degrees in the tracker frame
    R_world = Rotation.from_euler("XYZ", _ipa_columns(file, "measurement_r"), degrees=True)
    R_base = Rotation.from_matrix(b_T_w[:3, :3]) * R_world
    want = np.degrees((R_base * Rotation.from_matrix(T_nom[:, :3, :3]).inv()).as_rotvec())
    got = np.array([p["orientation_error"] for p in points])
    assert np.abs(got - want).max() < 1e-6
    stored = Rotation.from_euler("ZYX", [p["measured_abc"] for p in points], degrees=True)
    assert np.degrees((stored * R_base.inv()).magnitude()).max() < 1e-6


def _ipa_columns(file: bytes, prefix: str) -> np.ndarray:
    """Columns ``prefix + x/y/z`` of an IPA file read with plain string handling."""
    lines = file.decode().splitlines()
    header = lines[0].split(";")
    idx = [header.index(prefix + ax) for ax in "xyz"]
    return np.array(
        [[float(row.split(";")[i].replace(",", ".")) for i in idx] for row in lines[1:] if row]
    )


def test_ipa_import_registers_the_campaign_and_stores_6dof(client) -> None:
    """Series A head, multipart: no base frame anywhere, so the import estimates World_T_base
    and the full tool; stored errors are those of that registration."""
    robot = make_robot(client, "ur10", UR10)
    c = _campaign(client, robot["id"], "A")
    assert c["world_T_base"] is None and c["registration"] is None
    data = SERIES_A.read_bytes()
    r = _import(client, c["id"], data)
    assert r.status_code == 201, r.text
    res = r.json()
    assert res["count"] == 30 and res["total"] == 30 and res["frame"] == "world"
    assert res["columns"] == {
        "orientation": True,
        "std": False,
        "temperature": True,
        "timestamp": True,
        "label": False,
    }
    reg = res["registration"]
    assert reg["estimated"] == [
        *("base_rx", "base_ry", "base_rz", "base_x", "base_y", "base_z"),
        *("tool_x", "tool_y", "tool_z", "tool_rx", "tool_ry", "tool_rz"),
    ]
    assert set(reg["std"]) == set(reg["estimated"])
    assert reg["residual_mm"]["rms"] < reg["residual_before_mm"]["rms"]
    assert reg["orientation_residual_deg"] is not None

    got = client.get(f"/api/v1/campaigns/{c['id']}").json()
    assert got["registration"] == reg
    assert got["tool_source"] == "registered"
    # the campaign's copies are the estimate
    assert np.allclose(_pose(got["world_T_base"]), _pose(reg["world_T_base"]))
    assert np.allclose(pose_matrix(_pose(got["tool"])), pose_matrix(_pose(reg["tool"])))
    points = _points(client, c["id"])
    _check_stored_against_reference(points, got, data)
    # the registration's residuals are the stored errors (a rigid map keeps lengths)
    norms = np.linalg.norm([p["error"] for p in points], axis=1)
    assert abs(got["errors"]["mean_mm"] - reg["residual_mm"]["mean"]) < 1e-6
    assert abs(got["errors"]["max_mm"] - norms.max()) < 1e-9
    ori = np.linalg.norm([p["orientation_error"] for p in points], axis=1)
    assert got["errors"]["orientation_count"] == 30
    assert abs(got["errors"]["orientation_mean_deg"] - ori.mean()) < 1e-9
    assert abs(got["errors"]["orientation_max_deg"] - ori.max()) < 1e-9
    assert (
        abs(got["errors"]["orientation_mean_deg"] - reg["orientation_residual_deg"]["mean"]) < 1e-6
    )
    assert points[0]["timestamp"] == "20200714163904"
    assert points[0]["temperature_c"] == 23.6800003051758
    assert points[0]["std"] is None


def test_series_d_raw_body_keeps_a_given_tool_and_std(client) -> None:
    """Series D head as the raw body with ?format=ipa, tool fixed: only the base is estimated;
    std and the mangled timestamps are kept as written."""
    robot = make_robot(client, "ur10", UR10)
    tool = {"x": -0.16, "y": 0.06, "z": 91.8, "a": -90.03, "b": -0.15, "c": 0.11}
    c = _campaign(client, robot["id"], "D", tool=tool)
    data = SERIES_D.read_bytes()
    r = client.post(
        f"/api/v1/campaigns/{c['id']}/imports",
        params={"format": "ipa", "options": json.dumps({"register": {"tool": False}})},
        content=data,
        headers={"Content-Type": "text/csv"},
    )
    assert r.status_code == 201, r.text
    reg = r.json()["registration"]
    assert reg["estimated"] == ["base_rx", "base_ry", "base_rz", "base_x", "base_y", "base_z"]
    got = client.get(f"/api/v1/campaigns/{c['id']}").json()
    assert got["tool"] == tool and got["tool_source"] == "pose"
    points = _points(client, c["id"])
    _check_stored_against_reference(points, got, data)
    assert np.allclose([p["std"] for p in points], _ipa_columns(data, "measurement_std_"))
    assert {p["timestamp"] for p in points} == {"2,02103E+13"}


def _synthetic(n: int, seed: int, world_T_base: list[float], tool: list[float], noise: float):  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(seed)
    q = np.column_stack(
        [
            rng.uniform(-170, 170, n),
            rng.uniform(-150, -30, n),
            rng.uniform(30, 150, n),
            rng.uniform(-170, 170, n),
            rng.uniform(20, 160, n),
            rng.uniform(-170, 170, n),
        ]
    )
    T = pose_matrix(world_T_base) @ ur10_T(q, tool)
    p = T[:, :3, 3] + rng.normal(0, noise, (n, 3))
    R = Rotation.from_matrix(T[:, :3, :3]) * Rotation.from_rotvec(
        rng.normal(0, noise / 500.0, (n, 3))
    )
    return q, p, R


GENERIC_SPEC = {
    "columns": {
        **{f"j{i}": f"q{i}" for i in range(1, 7)},
        "x": "X",
        "y": "Y",
        "z": "Z",
        "a": "RX",
        "b": "RY",
        "c": "RZ",
        "label": "name",
    },
    "units": {"length": "m", "angle": "deg", "joint_angle": "rad"},
    "orientation": "xyz",
    "delimiter": ";",
}


def _generic_file(q: np.ndarray, p: np.ndarray, R: Rotation) -> bytes:
    out = io.StringIO()
    out.write("name;q1;q2;q3;q4;q5;q6;X;Y;Z;RX;RY;RZ\n")
    for i, (qi, pi, ri) in enumerate(zip(q, p, R.as_euler("xyz", degrees=True), strict=True)):
        cells = [f"{v:.12g}" for v in (*np.radians(qi), *(pi / 1000.0), *ri)]
        out.write(";".join([f"P{i}", *cells]) + "\n")
    return out.getvalue().encode()


def test_registration_recovers_a_known_base_and_tool(client) -> None:
    """Synthetic 6-DoF points from a known World_T_base and tool (generic CSV in m / rad /
    extrinsic xyz): the import's registration finds both; stored errors are the noise."""
    robot = make_robot(client, "ur10", UR10)
    base_true = [2500.0, -1200.0, -300.0, 170.0, 2.0, -3.0]
    tool_true = [1.5, -2.0, 95.0, 88.0, 0.5, -1.0]
    noise = 0.005
    q, p, R = _synthetic(60, 1, base_true, tool_true, noise)
    c = _campaign(client, robot["id"], "syn")
    r = _import(client, c["id"], _generic_file(q, p, R), "generic-csv", GENERIC_SPEC)
    assert r.status_code == 201, r.text
    reg = r.json()["registration"]
    assert reg["n_points"] == 60
    # with 60 points at ~1 m lever arm the estimate's 1-sigma is ~noise / sqrt(60): allow 10x
    # the reported std plus file rounding (12 significant digits of metres: 1e-9 mm)
    est_base, est_tool = _pose(reg["world_T_base"]), _pose(reg["tool"])
    for k, ax in enumerate("xyz"):
        assert abs(est_base[k] - base_true[k]) < 10 * reg["std"][f"base_{ax}"] + 1e-6
        assert abs(est_tool[k] - tool_true[k]) < 10 * reg["std"][f"tool_{ax}"] + 1e-6
    assert np.abs(np.array(est_base[:3]) - base_true[:3]).max() < 0.05
    assert np.abs(np.array(est_tool[:3]) - tool_true[:3]).max() < 0.05

    def angle(a: list[float], b: list[float]) -> float:
        rel = pose_matrix(a)[:3, :3].T @ pose_matrix(b)[:3, :3]
        return float(np.degrees(Rotation.from_matrix(rel).magnitude()))

    assert angle(est_base, base_true) < 1e-3
    assert angle(est_tool, tool_true) < 1e-3
    points = _points(client, c["id"])
    assert [pt["label"] for pt in points[:2]] == ["P0", "P1"]
    assert np.abs([pt["error"] for pt in points]).max() < 6 * noise
    # per-component rotation noise: noise / 500 rad
    assert np.abs([pt["orientation_error"] for pt in points]).max() < 6 * np.degrees(noise / 500)
    assert reg["residual_mm"]["max"] < 6 * noise * np.sqrt(3)


def test_spatial_analyzer_with_a_known_base_frame(client) -> None:
    """SA points into a campaign whose World_T_base is given: no registration; the error is
    the measured point mapped into {B} minus the nominal."""
    robot = make_robot(client, "ur10", UR10)
    base = [2000.0, 100.0, -50.0, 30.0, 0.0, 0.0]
    c = _campaign(client, robot["id"], "sa", world_T_base=dict(zip("xyzabc", base, strict=True)))
    q = np.array([[10, -80, 90, -10, 60, 5], [-20, -100, 70, 30, 80, -40.0]])
    offset = np.array([[0.3, -0.2, 0.1], [-0.1, 0.4, 0.0]])
    p = (pose_matrix(base) @ ur10_T(q, UR10_TOOL))[:, :3, 3] + offset @ pose_matrix(base)[:3, :3].T
    text = "// SpatialAnalyzer ASCII export\n" + "".join(
        f"A,Robot,P{i + 1},{x:.9f},{y:.9f},{z:.9f}\n" for i, (x, y, z) in enumerate(p)
    )
    r = _import(client, c["id"], text.encode(), "spatial-analyzer", {"joints": q.tolist()})
    assert r.status_code == 201, r.text
    assert r.json()["registration"] is None
    points = _points(client, c["id"])
    assert [pt["label"] for pt in points] == ["A::Robot::P1", "A::Robot::P2"]
    assert np.abs(np.array([pt["error"] for pt in points]) - offset).max() < 1e-6
    assert points[0]["orientation_error"] is None and points[0]["measured_abc"] is None
    stats = client.get(f"/api/v1/campaigns/{c['id']}").json()["errors"]
    assert stats["orientation_count"] == 0 and stats["orientation_mean_deg"] is None


def test_refused_imports_store_nothing(client, counts) -> None:
    robot = make_robot(client, "ur10", UR10)
    c = _campaign(client, robot["id"], "A")
    url = f"/api/v1/campaigns/{c['id']}/imports"
    good = SERIES_A.read_bytes()
    lines = good.decode().split("\r\n")
    cells = lines[4].split(";")
    cells[15] = "-16x5,3456"  # measurement_y of file line 5
    bad = "\r\n".join([*lines[:4], ";".join(cells), *lines[5:]]).encode()
    before = counts()
    body = assert_problem(_import(client, c["id"], bad), 422, "line 5", "measurement_y")
    assert body["errors"][0]["loc"] == ["file", "line 5", "measurement_y"]
    assert_problem(_import(client, c["id"], good, "nope"), 422, "format")
    assert_problem(_import(client, c["id"], good, "ipa", {"unknown": 1}), 422, "unknown")
    assert_problem(_import(client, c["id"], good, "ipa", {"frame": "tool"}), 422, "frame")
    r = client.post(url, files={"file": ("a.csv", good)}, data={"format": "ipa", "options": "{"})
    assert_problem(r, 422, "options", "JSON")
    assert_problem(client.post(url, data={"format": "ipa"}, files={"x": ("a", b"1")}), 422, "file")
    r = client.post(url, content=good, headers={"Content-Type": "text/csv"})
    assert_problem(r, 422, "format")
    r = client.post(url + "?format=ipa", json={"points": []})
    assert_problem(r, 415, "multipart")
    assert_problem(_import(client, 4242, good), 404, "campaign 4242")
    r = _import(client, c["id"], good, "ipa", {"frame": "base", "register": True})
    assert_problem(r, 422, "register")
    # without a base frame and without registration, world points cannot be mapped
    assert_problem(_import(client, c["id"], good, "ipa", {"register": False}), 409, "base frame")
    # a file whose registration is impossible (one point): the fit's refusal, nothing stored
    one = "\r\n".join(lines[:2]).encode()
    assert_problem(_import(client, c["id"], one, "ipa"), 422, "registration")
    # joints outside the limits name the file line (KR500 limits; a UR10 has +-360 deg)
    kr = make_robot(client, "kr500")
    ck = _campaign(
        client, kr["id"], "k", world_T_base={"x": 0, "y": 0, "z": 0, "a": 0, "b": 0, "c": 0}
    )
    spec = {**GENERIC_SPEC, "units": {"length": "mm", "angle": "deg"}}
    csv = "name;q1;q2;q3;q4;q5;q6;X;Y;Z;RX;RY;RZ\nP0;0;-90;90;0;45;0;1;2;3;0;0;0\n"
    csv += "P1;0;-90;90;0;170;0;1;2;3;0;0;0\n"
    before_kr = counts()
    body = assert_problem(_import(client, ck["id"], csv.encode(), "generic-csv", spec), 422)
    assert body["errors"][0]["loc"] == ["file", "line 3", "joints"]
    assert counts() == before_kr
    assert client.get(f"/api/v1/campaigns/{c['id']}").json()["world_T_base"] is None
    assert counts()["measurements"] == before["measurements"] == 0


def test_register_needs_an_empty_campaign_and_archived_is_409(client) -> None:
    robot = make_robot(client, "ur10", UR10)
    c = _campaign(client, robot["id"], "A")
    assert _import(client, c["id"], SERIES_A.read_bytes()).status_code == 201
    reg = client.get(f"/api/v1/campaigns/{c['id']}").json()["registration"]
    # a second file appends with the campaign's (now known) base frame, no new registration
    r = _import(client, c["id"], SERIES_A.read_bytes())
    assert r.status_code == 201 and r.json()["registration"] is None and r.json()["total"] == 60
    assert_problem(_import(client, c["id"], SERIES_A.read_bytes(), "ipa", {"register": True}), 409)
    assert client.get(f"/api/v1/campaigns/{c['id']}").json()["registration"] == reg
    client.delete(f"/api/v1/campaigns/{c['id']}")
    assert_problem(_import(client, c["id"], SERIES_A.read_bytes()), 409, "archived")


def _wait(client, model_id: int) -> dict:  # type: ignore[no-untyped-def]
    return wait_model(client, model_id, timeout_s=180.0)  # the UR10 hybrid trains longest


def test_ur10_end_to_end_import_train_predict_held_out(client) -> None:
    """UR10 preset: a real IPA file imports and registers; synthetic campaigns whose errors come
    from a perturbed DH (the truth) train kinematic and hybrid models over the API, and the
    predict route reproduces the held-out campaign's errors."""
    robot = make_robot(client, "ur10", UR10)
    real = _campaign(client, robot["id"], "real")
    assert _import(client, real["id"], SERIES_A.read_bytes()).status_code == 201
    base = [2500.0, -1200.0, -300.0, 170.0, 2.0, -3.0]
    pert = {
        **UR10_DH,
        "a": [0.3, -612.4, -572.0, 0.1, 0.0, 0.0],
        "d": [127.6, 0, 0, 164.1, 115.5, 92.3],
    }

    def world(q: np.ndarray) -> np.ndarray:
        return (pose_matrix(base) @ ur10_T(q, UR10_TOOL, pert))[:, :3, 3]  # the "true" robot

    def spec_file(q: np.ndarray) -> bytes:
        p = world(q)
        rows = ["q1,q2,q3,q4,q5,q6,X,Y,Z"] + [
            ",".join(f"{v:.10f}" for v in (*qi, *pi)) for qi, pi in zip(q, p, strict=True)
        ]
        return ("\n".join(rows) + "\n").encode()

    spec = {"columns": {**{f"j{i}": f"q{i}" for i in range(1, 7)}, "x": "X", "y": "Y", "z": "Z"}}
    rng = np.random.default_rng(5)
    centre = np.array([10.0, -90.0, 80.0, -60.0, 80.0, 20.0])
    q_train = centre + rng.uniform(-40, 40, (200, 6))
    q_test = centre + rng.uniform(-30, 30, (40, 6))
    wtb = dict(zip("xyzabc", base, strict=True))
    ids = {}
    for name, q in (("train", q_train), ("test", q_test)):
        c = _campaign(client, robot["id"], name, world_T_base=wtb)
        r = _import(client, c["id"], spec_file(q), "generic-csv", spec)
        assert r.status_code == 201, r.text
        ids[name] = c["id"]
    want = np.array([p["error"] for p in _points(client, ids["test"])])
    assert np.linalg.norm(want, axis=1).mean() > 0.2  # the perturbation is visible
    for kind in ("kinematic", "hybrid"):
        r = client.post(
            "/api/v1/models",
            json={"robot_id": robot["id"], "kind": kind, "campaign_ids": [ids["train"]]},
        )
        assert r.status_code == 202, r.text
        m = _wait(client, r.json()["id"])
        assert m["status"] == "ready", (kind, m["error"])
        pred = client.post(f"/api/v1/models/{m['id']}/predict", json={"campaign_id": ids["test"]})
        assert pred.status_code == 200, pred.text
        # geometric-only errors: an identified DH reproduces them (file rounding 1e-10 mm)
        assert np.abs(np.array(pred.json()["errors"]) - want).max() < 1e-3, kind


def test_json_measurements_carry_6dof_columns(client, counts) -> None:
    """The JSON upload takes the optional columns too: R_measured = exp([v]) R_nominal in {B}
    gives the orientation error v exactly (docs/design.md: rotvec(R_measured . R_nominal^T))."""
    robot = make_robot(client, "ur10", UR10)
    c = _campaign(client, robot["id"], "j")
    q = np.array([[10, -80, 90, -10, 60, 5], [-20, -100, 70, 30, 80, -40.0]])
    T = ur10_T(q, UR10_TOOL)
    v = np.array([[0.02, -0.01, 0.03], [-0.05, 0.0, 0.01]])  # deg
    R = Rotation.from_rotvec(np.radians(v)) * Rotation.from_matrix(T[:, :3, :3])
    pts = [
        {
            "joints": qi.tolist(),
            "measured": (Ti[:3, 3] + 0.1).tolist(),
            "measured_abc": abc.tolist(),
            "std": [0.01, 0.02, 0.03],
            "temperature_c": 21.5,
            "timestamp": f"t{i}",
        }
        for i, (qi, Ti, abc) in enumerate(zip(q, T, R.as_euler("ZYX", degrees=True), strict=True))
    ]
    url = f"/api/v1/campaigns/{c['id']}/measurements"
    before = counts()
    partial = [pts[0], {k: pts[1][k] for k in ("joints", "measured")}]
    body = assert_problem(client.post(url, json={"frame": "base", "points": partial}), 422)
    assert body["errors"][0]["loc"] == ["body", "points", 1, "measured_abc"]
    assert counts() == before
    r = client.post(url, json={"frame": "base", "points": pts})
    assert r.status_code == 201, r.text
    got = _points(client, c["id"])
    assert np.abs(np.array([p["orientation_error"] for p in got]) - v).max() < 1e-9
    assert np.allclose([p["error"] for p in got], 0.1, atol=1e-9)
    assert [p["timestamp"] for p in got] == ["t0", "t1"] and got[1]["temperature_c"] == 21.5
    stats = client.get(f"/api/v1/campaigns/{c['id']}").json()["errors"]
    assert abs(stats["orientation_max_deg"] - np.linalg.norm(v, axis=1).max()) < 1e-9
