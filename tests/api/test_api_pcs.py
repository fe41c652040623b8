"""The 840D sl routes: settings, the R-parameter exchange (layout version 2: every block gets R
values the NC can branch on, the answer echoes the request id and names the configuration it
was solved in, the reported frame and D number are checked, every exchange is audited) and
marked NC programs (byte-identical outside the rewritten words, values equal to /compensate's
answers mapped to the NC)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from app.kinematics.ik import kuka_status_turn, solve
from app.kinematics.model import KinematicModel
from app.kinematics.presets import PRESETS
from app.pcs import rparams
from app.pcs.nc import strip_coordinates
from app.pcs.programs import LI2023_BASE_T_WCS_POSE
from tests.api.test_api_compensate import _pose_at
from tests.api.test_api_models import PERTURBED, _campaign_with_smooth_errors, _wait
from tests.conftest import DATA
from tests.helpers import KR500_TOOL, assert_problem, make_robot, pose_matrix, reference_tcp

WCS = [1500.0, -200.0, 800.0, 30.0, 0.0, 0.0]  # a G54 turned about base Z
RY90 = Rotation.from_euler("y", 90, degrees=True).as_matrix()


# -- an NC <-> KUKA reference written out with scipy (independent of app.pcs.angles) ---------
def ref_kuka_to_nc(pose: list[float], wcs: list[float] | None) -> np.ndarray:
    """ORIRPY, A2 B2 C2, tool X -> NC Z: R_nc = R_kuka . Ry(90), R_nc = Rz(C2) Ry(B2) Rx(A2)."""
    B = np.eye(4) if wcs is None else pose_matrix(wcs)
    T = np.linalg.inv(B) @ pose_matrix(pose)
    R = T[:3, :3] @ RY90
    c2, b2, a2 = Rotation.from_matrix(R).as_euler("ZYX", degrees=True)
    return np.array([*T[:3, 3], a2, b2, c2])


def ref_nc_to_kuka_T(nc: list[float], wcs: list[float] | None) -> np.ndarray:
    B = np.eye(4) if wcs is None else pose_matrix(wcs)
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("ZYX", [nc[5], nc[4], nc[3]], degrees=True).as_matrix()
    T[:3, :3] = T[:3, :3] @ RY90.T
    T[:3, 3] = nc[:3]
    return B @ T


def geodesic_deg(R1: np.ndarray, R2: np.ndarray) -> float:
    return math.degrees(Rotation.from_matrix(R1.T @ R2).magnitude())


def block(nc: list[float], seq: int, pid: int, base: int = 100, **kw) -> dict[str, float]:
    """A version-2 request part (keys "100".."135"); ``kw``: epoch, status, turn, axes_deg,
    d_number, frame_nc, part_serial (app.pcs.rparams.request_block)."""
    lay = rparams.RBlockLayout(base=base)
    kw.setdefault("epoch", 1)
    vals = rparams.request_block(lay, seq=seq, point_id=pid, pose_nc=list(nc), **kw)
    return {str(n): v for n, v in vals.items()}


def _audit(client, robot_id: int) -> list[dict]:  # type: ignore[no-untyped-def]
    r = client.get("/api/v1/audit", params={"robot_id": robot_id, "limit": 1000})
    return [e for e in reversed(r.json()["entries"]) if e["route"].startswith("pcs/840d")]


# -- settings -----------------------------------------------------------------------------------
def test_settings_default_put_get_and_validation(client, counts) -> None:
    robot = make_robot(client)
    url = f"/api/v1/pcs/840d/{robot['id']}/settings"
    d = client.get(url).json()
    assert d["configured"] is False and d["base_T_wcs"] is None
    assert d["angle_convention"] == {
        "mode": "ORIRPY",
        "axis_words": "A2B2C2",
        "tool_axis_change": "kuka_x_to_nc_z",
        "md21100": None,
        "md21102": 0,
        "md10600": 1,
        "working_plane": "G17",
    }
    assert d["layout"] == {"base": 100, "length": 56, "num_r_params": None}
    assert d["tools"] == {}
    assert d["words"] == ["X", "Y", "Z", "A2", "B2", "C2"]
    assert np.allclose(d["kuka_R_nc"], RY90, atol=1e-12)

    tool = {"x": 453.0, "y": 0.0, "z": 12.0, "a": 0.0, "b": 90.0, "c": 0.0}
    body = {
        "angle_convention": {
            "mode": "ORIEULER",
            "axis_words": "ABC",
            "tool_axis_change": "identity",
            "md21100": 1,
            "md21102": 0,
            "md10600": 1,
            "working_plane": "G17",
        },
        "base_T_wcs": dict(zip("xyzabc", WCS, strict=True)),
        "layout": {"base": 200, "length": 51, "num_r_params": 300},
        "marker": {"hfunction": "H20", "comment_tag": None},
        "tools": {"1": tool, "12": {**tool, "x": 753.0}},
    }
    r = client.put(url, json=body)
    assert r.status_code == 200, r.text
    got = client.get(url).json()
    assert got["configured"] is True and got["words"] == ["X", "Y", "Z", "A", "B", "C"]
    assert got["layout"] == body["layout"] and got["marker"] == body["marker"]
    assert got["angle_convention"] == body["angle_convention"]
    assert got["tools"] == body["tools"]
    assert [got["base_T_wcs"][k] for k in "xyzabc"] == WCS
    assert np.allclose(got["kuka_R_nc"], np.eye(3))

    before = counts()
    rot = Rotation.from_euler("z", 20, degrees=True).as_matrix()
    assert (
        client.put(url, json={"angle_convention": {"tool_axis_change": rot.tolist()}}).status_code
        == 200
    )
    bad_matrix = (2 * rot).tolist()
    b = assert_problem(
        client.put(url, json={"angle_convention": {"tool_axis_change": bad_matrix}}), 422
    )
    assert b["errors"][0]["loc"] == ["body", "angle_convention"]
    b = assert_problem(
        client.put(url, json={"layout": {"base": 290, "num_r_params": 300}}), 422, "MD28050"
    )
    assert b["errors"][0]["loc"] == ["body", "layout"]
    assert_problem(client.put(url, json={"layout": {"length": 20}}), 422)  # version-1 length
    assert_problem(client.put(url, json={"marker": {"hfunction": "M3"}}), 422)
    # what robopcs does not implement is refused, naming the part
    for ac, what in [
        ({"md21102": 1}, "MD21102"),
        ({"md21100": 1}, "MD21100"),  # Euler machine data, RPY mode
        ({"md10600": 2}, "MD10600"),
        ({"working_plane": "G18"}, "G18"),
    ]:
        b = assert_problem(client.put(url, json={"angle_convention": ac}), 422, what)
        assert b["errors"][0]["loc"] == ["body", "angle_convention"]
    b = assert_problem(client.put(url, json={"tools": {"40000": tool}}), 422, "D number")
    assert b["errors"][0]["loc"] == ["body", "tools"]
    assert_problem(client.put(url, json={"tools": {"0": tool}}), 422)
    assert_problem(client.put(url, json={"tools": {"D1": tool}}), 422)
    assert_problem(client.get("/api/v1/pcs/840d/999/settings"), 404, "robot 999")
    after = counts()
    assert after == before
    # the failed PUTs left the last good one
    assert np.allclose(client.get(url).json()["kuka_R_nc"], rot)


# -- exchange: protocol errors, no model needed --------------------------------------------------
def test_exchange_protocol_errors_answer_in_r_values_and_are_audited(client) -> None:
    robot = make_robot(client)
    url = f"/api/v1/pcs/840d/{robot['id']}/exchange"
    good = block([1000.0, 0.0, 1500.0, 0.0, 90.0, 0.0], seq=7, pid=3, epoch=5)

    def post(payload):  # type: ignore[no-untyped-def]
        r = client.post(url, json=payload)
        assert r.status_code == 200, r.text
        return r.json()

    cases = {
        "bad_handshake": {"r": {**good, "100": 0.0}},
        "missing_values": {"r": {k: v for k, v in good.items() if k != "105"}},
        "not_finite": {"r": {**good, "104": "1.5"}},
        "bad_sequence": {"r": {**good, "101": 7.5}},
        "bad_point_id": {"r": {**good, "102": 2.25}},
        "bad_index": {"r": {**good, "X100": 1.0}},
        "bad_version": {"r": {**good, "116": 1.0}},
        "bad_configuration": {"r": {**good, "118": 9.0}},
    }
    seen = []
    for code, payload in cases.items():
        out = post(payload)
        assert out["outcome"] == "protocol_error" and out["code"] == code, out
        # exactly the status, the echoed epoch and sequence and the handshake, handshake last
        assert list(out["r"]) == ["115", "136", "137", "100"]
        assert out["r"]["100"] == out["r"]["115"] == out["handshake"] < 0
        assert out["detail"]
        seen.append(out["r"]["100"])
    assert seen == [-20, -21, -22, -23, -24, -25, -26, -27]  # docs/840d/README.md's codes
    echoed = post(cases["bad_handshake"])  # a usable epoch and sequence are echoed
    assert (echoed["r"]["136"], echoed["r"]["137"]) == (5.0, 7.0)
    assert (echoed["epoch"], echoed["seq"]) == (5, 7)
    assert post(cases["bad_sequence"])["r"]["137"] == -1.0  # unusable: -1

    # NaN arrives as JSON text (Python's parser and many HMIs accept it)
    raw = json.dumps({"r": {**good, "106": float("nan")}})
    r = client.post(url, content=raw, headers={"content-type": "application/json"})
    assert r.status_code == 200 and r.json()["code"] == "not_finite", r.text
    huge = post({"r": {**good, "103": 10**400}})
    assert huge["code"] == "not_finite"
    # a 5000-digit key: a protocol error (Python's int() would raise on it), not a 500
    assert post({"r": {**good, "R" + "9" * 5000: 1.0}})["code"] == "bad_index"
    # list form starting at R[B]; robopcs' own slots B+9..B+15 may hold anything
    listed = [good.get(str(n), 0.0) for n in range(100, 136)]
    assert post({"r": listed})["code"] == "no_active_model"
    assert post({"r": [*listed[:5], None, *listed[6:]]})["code"] == "missing_values"
    assert post({"r": listed[:9]})["code"] == "bad_version"  # a version-1 HMI's block
    assert post({"r": listed})["r"]["100"] == -6

    # what no NC block produces is an HTTP error
    assert_problem(client.post(url, json={"r": 5}), 422)
    assert_problem(client.post(url, json=[1, 2]), 422)
    assert_problem(client.post("/api/v1/pcs/840d/999/exchange", json={"r": good}), 404)

    entries = _audit(client, robot["id"])
    assert len(entries) == len(cases) + 9
    assert [e["code"] for e in entries[: len(cases)]] == list(cases)
    assert all(e["outcome"] in ("protocol_error", "refused") for e in entries)
    nan_entry = entries[len(cases) + 2]
    assert nan_entry["request"]["r"]["106"] == "nan" and "R106" in nan_entry["response"]["detail"]
    assert entries[len(cases)]["request"]["epoch"] == 5


# -- exchange with a trained model ---------------------------------------------------------------
def _active_idw(client) -> int:  # type: ignore[no-untyped-def]
    robot = make_robot(client)
    rid = robot["id"]
    cid, _ = _campaign_with_smooth_errors(client, rid)
    r = client.post("/api/v1/models", json={"robot_id": rid, "kind": "idw", "campaign_ids": [cid]})
    m = _wait(client, r.json()["id"])
    assert client.post(f"/api/v1/models/{m['id']}/activate").status_code == 200
    return rid


def test_exchange_answers_the_compensated_frame_in_the_wcs(client) -> None:
    rid = _active_idw(client)
    settings_url = f"/api/v1/pcs/840d/{rid}/settings"
    put = client.put(
        settings_url,
        json={"base_T_wcs": dict(zip("xyzabc", WCS, strict=True)), "layout": {"base": 300}},
    )
    assert put.status_code == 200, put.text
    url = f"/api/v1/pcs/840d/{rid}/exchange"
    kin = KinematicModel(PRESETS["kuka-kr500-2830"].kinematics)
    lay = rparams.RBlockLayout(base=300)
    answer_keys = [str(n) for n in (*range(309, 316), *range(336, 350))] + ["300"]

    for i, q in enumerate(
        [[22.0, -58.0, 72.0, 8.0, 48.0, -18.0], [18.0, -62.0, 66.0, 12.0, 53.0, -24.0]]
    ):
        pose = _pose_at(q)
        pose_l = [pose[k] for k in "xyzabc"]
        nc = ref_kuka_to_nc(pose_l, WCS)
        blk = block(list(nc), seq=40 + i, pid=i + 1, base=300, epoch=9, part_serial=4711)
        out = client.post(url, json={"r": blk}).json()
        assert out["outcome"] == "ok", out
        assert list(out["r"]) == answer_keys
        assert out["r"]["300"] == 3.0 and out["r"]["315"] == 0.0
        assert (out["r"]["336"], out["r"]["337"]) == (9.0, 40 + i)  # epoch, sequence echoed
        comp = client.post(
            f"/api/v1/robots/{rid}/compensate", json={"pose": pose, "uncertainty": True}
        ).json()
        want_T = pose_matrix([comp["pose"][k] for k in "xyzabc"])
        nc_after = [out["r"][str(n)] for n in lay.compensated]
        got_T = ref_nc_to_kuka_T(nc_after, WCS)
        assert np.abs(got_T[:3, 3] - want_T[:3, 3]).max() < 1e-6
        assert geodesic_deg(got_T[:3, :3], want_T[:3, :3]) < 1e-6
        # the answer keeps the request's angle branch (no 360 deg wrap)
        assert np.abs(np.array(nc_after[3:]) - nc[3:]).max() < 1.0
        assert 0 < np.linalg.norm(comp["correction"]) < 5.0
        # the configuration it was solved in: the joints of the answer and their STAT/TU
        axes = [out["r"][str(n)] for n in lay.answer_axes]
        np.testing.assert_allclose(axes, comp["joints"], atol=1e-9)
        s_bits, t_bits = kuka_status_turn(kin, comp["joints"])
        assert (out["r"]["338"], out["r"]["339"]) == (s_bits, t_bits)
        # the R block carries the answer's 95 % bound (mm), the one /compensate reports
        assert comp["bound_95_mm"] > 0
        assert out["r"]["346"] == pytest.approx(comp["bound_95_mm"], rel=1e-9)
        assert [out["r"][str(n)] for n in lay.orientation_rotvec] == [0.0, 0.0, 0.0]

    unreachable = ref_kuka_to_nc([9000.0, 0.0, 1000.0, 0.0, 90.0, 0.0], WCS)
    out = client.post(url, json={"r": block(list(unreachable), 50, 9, base=300)}).json()
    assert out["code"] == "unreachable"
    assert out["r"] == {"315": -2.0, "336": 1.0, "337": 50.0, "300": -2.0}

    entries = _audit(client, rid)
    assert [e["outcome"] for e in entries] == ["ok", "ok", "refused"]
    assert entries[0]["response"]["r"]["300"] == 3.0
    assert (entries[0]["request"]["epoch"], entries[0]["request"]["part_serial"]) == (9, 4711)
    assert entries[0]["request"]["point_id"] == 1 and entries[0]["request"]["seq"] == 40
    assert entries[2]["code"] == "unreachable" and entries[2]["response"]["detail"]


def test_exchange_passes_the_request_configuration(client) -> None:
    """The block's axis values and STAT/TU reach the compensation: the answer equals
    /compensate's with the same joints_hint, resp. status/turn, and is solved in it."""
    rid = _active_idw(client)
    url = f"/api/v1/pcs/840d/{rid}/exchange"
    q = [22.0, -58.0, 72.0, 8.0, 48.0, -18.0]
    pose = _pose_at(q)
    nc = ref_kuka_to_nc([pose[k] for k in "xyzabc"], None)
    kin = KinematicModel(PRESETS["kuka-kr500-2830"].kinematics)
    s_bits, t_bits = kuka_status_turn(kin, q)
    cases = [
        ({"axes_deg": q}, {"joints_hint": q}),
        ({"status": s_bits, "turn": t_bits}, {"status": s_bits, "turn": t_bits}),
    ]
    for seq, (kw, hint) in enumerate(cases, start=1):
        out = client.post(url, json={"r": block(list(nc), seq, 1, **kw)}).json()
        assert out["outcome"] == "ok", out
        comp = client.post(f"/api/v1/robots/{rid}/compensate", json={"pose": pose, **hint}).json()
        axes = [out["r"][str(n)] for n in range(140, 146)]
        np.testing.assert_allclose(axes, comp["joints"], atol=1e-9)
        assert (out["r"]["138"], out["r"]["139"]) == (s_bits, t_bits)
        got_T = ref_nc_to_kuka_T([out["r"][str(n)] for n in range(109, 115)], None)
        want_T = pose_matrix([comp["pose"][k] for k in "xyzabc"])
        assert np.abs(got_T[:3, 3] - want_T[:3, 3]).max() < 1e-6
    # a configuration the robot cannot reach the pose in is refused, not answered in another
    other = (s_bits ^ 0b100, t_bits)
    out = client.post(url, json={"r": block(list(nc), 9, 1, status=other[0], turn=other[1])}).json()
    assert out["outcome"] != "ok" or (out["r"]["138"], out["r"]["139"]) == other, out


def test_exchange_checks_the_reported_frame_and_tool(client) -> None:
    rid = _active_idw(client)
    url = f"/api/v1/pcs/840d/{rid}/exchange"
    settings_url = f"/api/v1/pcs/840d/{rid}/settings"
    pose = _pose_at([22.0, -58.0, 72.0, 8.0, 48.0, -18.0])
    robot = client.get(f"/api/v1/robots/{rid}").json()
    default_tool = robot["default_tool"]
    reported_wcs = [WCS[0], WCS[1], WCS[2], WCS[5], WCS[4], WCS[3]]  # TR X Y Z, RT X Y Z
    seq = iter(range(1, 100))

    def ask(wcs: list[float] | None, **kw) -> dict:  # type: ignore[no-untyped-def]
        nc = ref_kuka_to_nc([pose[k] for k in "xyzabc"], wcs)
        r = client.post(url, json={"r": block(list(nc), next(seq), 1, **kw)})
        assert r.status_code == 200, r.text
        return r.json()

    # base_T_wcs unset: the answer says so; a reported non-identity frame is refused, saying so
    ok = ask(None)
    assert ok["outcome"] == "ok" and "base_T_wcs is not set" in ok["detail"]
    out = ask(WCS, frame_nc=reported_wcs)
    assert out["code"] == "frame_mismatch" and out["r"]["100"] == -13
    assert "base_T_wcs is not set" in out["detail"]
    # configured: the same frame passes, another is refused
    body = {"base_T_wcs": dict(zip("xyzabc", WCS, strict=True))}
    assert client.put(settings_url, json=body).status_code == 200
    out = ask(WCS, frame_nc=reported_wcs)
    assert out["outcome"] == "ok" and out["detail"] == "", out
    shifted = [reported_wcs[0] + 0.5, *reported_wcs[1:]]
    out = ask(WCS, frame_nc=shifted)
    assert out["code"] == "frame_mismatch" and "0.5000 mm" in out["detail"]
    assert ask(WCS)["outcome"] == "ok"  # not reported: the static setting is used

    # a D-number map: the D must be reported, mapped, and the robot's default tool
    other_tool = {**default_tool, "x": default_tool["x"] + 300.0}
    body["tools"] = {"1": default_tool, "2": other_tool}
    assert client.put(settings_url, json=body).status_code == 200, body
    assert ask(WCS, d_number=1)["outcome"] == "ok"
    for d, fragment in [(None, "did not report"), (7, "D7 is not mapped"), (2, "300.000 mm")]:
        out = ask(WCS, d_number=d)
        assert out["code"] == "tool_mismatch" and out["r"]["100"] == -14, out
        assert fragment in out["detail"]
    codes = [e["code"] for e in _audit(client, rid)]
    assert codes.count("frame_mismatch") == 2 and codes.count("tool_mismatch") == 3


def test_exchange_keeps_settings_like_the_active_model(client, app) -> None:
    """The exchange answers from settings kept per process: a PUT on this replica is used by
    the very next block, a change written by another replica (here: straight to the
    database) once the kept copy is older than the cache's TTL."""
    from app.db.models import Robot

    robot = make_robot(client)
    rid = robot["id"]
    cid, _ = _campaign_with_smooth_errors(client, rid)
    r = client.post("/api/v1/models", json={"robot_id": rid, "kind": "idw", "campaign_ids": [cid]})
    client.post(f"/api/v1/models/{_wait(client, r.json()['id'])['id']}/activate")
    cache = app.state.model_cache
    cache.active_ttl_s = 60.0
    pose = _pose_at([22.0, -58.0, 72.0, 8.0, 48.0, -18.0])
    want_T = pose_matrix(
        [
            client.post(f"/api/v1/robots/{rid}/compensate", json={"pose": pose}).json()["pose"][k]
            for k in "xyzabc"
        ]
    )
    other_wcs = [1200.0, 300.0, 600.0, -45.0, 0.0, 0.0]
    seq = iter(range(1, 100))

    def answered_in(wcs: list[float], used: list[float]) -> bool:
        """Send the pose in ``wcs`` coordinates; True when the answer maps back through
        ``used`` to the /compensate answer."""
        nc = ref_kuka_to_nc([pose[k] for k in "xyzabc"], wcs)
        out = client.post(
            f"/api/v1/pcs/840d/{rid}/exchange", json={"r": block(list(nc), next(seq), 1)}
        ).json()
        assert out["outcome"] == "ok", out
        got = ref_nc_to_kuka_T([out["r"][str(n)] for n in range(109, 115)], used)
        return bool(np.abs(got[:3, 3] - want_T[:3, 3]).max() < 1e-6)

    def put(wcs: list[float]) -> None:
        body = {"base_T_wcs": dict(zip("xyzabc", wcs, strict=True))}
        assert client.put(f"/api/v1/pcs/840d/{rid}/settings", json=body).status_code == 200

    put(WCS)
    assert answered_in(WCS, WCS)
    put(other_wcs)  # this replica: the next block uses it
    assert answered_in(other_wcs, other_wcs)
    with app.state.sessionmaker() as db:  # another replica writes WCS back
        db.get(Robot, rid).base_T_wcs = WCS
        db.commit()
    assert answered_in(other_wcs, other_wcs)  # within the TTL: the kept settings
    cache.active_ttl_s = 0.0
    assert answered_in(WCS, WCS)  # past it: read again


# -- NC programs ---------------------------------------------------------------------------------
_FRAGMENTS = st.sampled_from(
    [
        "N10",
        "N20 ",
        "G0",
        "G1",
        "G90",
        "G91",
        "G54",
        "G500",
        "TRAORI",
        "ORIRPY",
        " ",
        "\t",
        "X=10.5",
        "Y-3",
        "Z=AC(5)",
        "A2=30",
        "B2=-0.000",
        "C2=IC(1)",
        "X=R10+R11",
        "H1=4",
        "H11=7",
        "M3",
        "S12000",
        "F3000",
        "TRANS X10",
        "DRILL_CYC(1,2,3)",
        'MSG("; PCS ; x")',
        "; comment",
        "; PCSX is not the tag",
        ";",
        "R100=1",
        "STOPRE",
        "G4 F0.1",
        "é",
        "ü; ä",
    ]
)
_EOL = st.sampled_from(["\n", "\r\n", "\r", ""])
_PROGRAMS = st.lists(
    st.tuples(st.lists(_FRAGMENTS, max_size=8).map(" ".join), _EOL), max_size=12
).map(lambda lines: "".join(t + e for t, e in lines))


def test_unmarked_programs_come_back_byte_identical(client) -> None:
    robot = make_robot(client)
    url = f"/api/v1/pcs/840d/{robot['id']}/nc-programs/compensate"

    @given(text=_PROGRAMS)
    @settings(
        max_examples=40,
        deadline=None,
        suppress_health_check=[HealthCheck.function_scoped_fixture],
        database=None,
    )
    def check(text: str) -> None:
        as_text = client.post(
            url, content=text.encode("utf-8"), headers={"content-type": "text/plain"}
        )
        assert as_text.status_code == 200, as_text.text
        out = as_text.json()
        assert out["program"] == text and out["lines"] == [] and out["marked"] == 0
        as_json = client.post(url, json={"program": text, "decimals": 5}).json()
        assert as_json["program"] == text

    check()
    # latin-1 bytes of an old HMI, with the charset given
    text = "N10 G1 X=1 ; Bohrung für Halter\r\n"
    r = client.post(
        url, content=text.encode("latin-1"), headers={"content-type": "text/plain; charset=latin-1"}
    )
    assert r.json()["program"] == text
    assert_problem(
        client.post(url, content=b"\xff\xfe", headers={"content-type": "text/plain"}), 422
    )
    assert_problem(client.post(url, content=b"x", headers={"content-type": "image/png"}), 415)
    assert_problem(client.post(url, json={"program": "x", "decimals": 12}), 422, "decimals")
    # marked lines but no model: nothing could be compensated
    marked = "N10 G90 G1 X=1 Y=2 Z=3 A2=0 B2=0 C2=0 H10=1\n"
    body = assert_problem(
        client.post(url, content=marked, headers={"content-type": "text/plain"}), 422
    )
    assert body["code"] == "no_active_model"


def _hole_poses(program: str) -> list[tuple[int, list[float]]]:
    """(line number, NC values) of the H10-marked blocks, read with a plain regex."""
    import re

    out = []
    for i, line in enumerate(program.splitlines(), start=1):
        if not re.search(r"\bH10=[0-9]", line.split(";")[0]):
            continue
        vals = [
            float(re.search(rf"\b{w}=(-?[0-9.]+)", line).group(1))  # type: ignore[union-attr]
            for w in ("X", "Y", "Z", "A2", "B2", "C2")
        ]
        out.append((i, vals))
    return out


@pytest.fixture
def li2023_robot(client):  # type: ignore[no-untyped-def]
    """KR500 with the program's G54 and an IDW model trained on a smooth synthetic error field
    (a perturbed DH) sampled around the configurations of the program's holes, all in one arm
    configuration (S = 2, which reaches every hole), as a cell measures what it drills: the
    program carries no STAT/TU, so each line is solved in the branch nearest the data."""
    robot = make_robot(client)
    rid = robot["id"]
    r = client.put(
        f"/api/v1/pcs/840d/{rid}/settings",
        json={"base_T_wcs": dict(zip("xyzabc", LI2023_BASE_T_WCS_POSE, strict=True))},
    )
    assert r.status_code == 200, r.text
    program = (DATA / "li2023_drilling.mpf").read_text()
    holes = _hole_poses(program)
    kin = KinematicModel(PRESETS["kuka-kr500-2830"].kinematics)
    tool = pose_matrix(KR500_TOOL)
    lim = np.array(PRESETS["kuka-kr500-2830"].kinematics.joint_limits_deg)
    rng = np.random.default_rng(5)
    joints = []
    for _, nc in holes:
        q = solve(kin, ref_nc_to_kuka_T(nc, list(LI2023_BASE_T_WCS_POSE)), tool, status=2)
        for _k in range(2):
            joints.append(np.clip(q + rng.normal(0.0, 1.5, 6), lim[:, 0] + 0.1, lim[:, 1] - 0.1))
        joints.append(q)
    measured = [reference_tcp(list(q), KR500_TOOL, PERTURBED) for q in joints]
    c = client.post("/api/v1/campaigns", json={"robot_id": rid, "name": "holes"}).json()
    up = client.post(
        f"/api/v1/campaigns/{c['id']}/measurements",
        json={
            "frame": "base",
            "points": [
                {"joints": list(q), "measured": list(p)}
                for q, p in zip(joints, measured, strict=True)
            ],
        },
    )
    assert up.status_code == 201, up.text
    r = client.post(
        "/api/v1/models", json={"robot_id": rid, "kind": "idw", "campaign_ids": [c["id"]]}
    )
    m = _wait(client, r.json()["id"])
    assert m["status"] == "ready", m["error"]
    assert client.post(f"/api/v1/models/{m['id']}/activate").status_code == 200
    return rid, m, program, holes


def test_li2023_drilling_program_round_trip(client, li2023_robot) -> None:
    rid, m, program, holes = li2023_robot
    url = f"/api/v1/pcs/840d/{rid}/nc-programs/compensate"
    r = client.post(url, content=program.encode(), headers={"content-type": "text/plain"})
    assert r.status_code == 200, r.text
    out = r.json()
    assert out["marked"] == len(holes) == 218 and out["model_id"] == m["id"]
    assert out["rewritten"] == 218 and out["refused"] == 0, [
        (ln["refusal"], ln["detail"]) for ln in out["lines"] if ln["status"] != "rewritten"
    ][:3]
    src, dst = program.splitlines(keepends=True), out["program"].splitlines(keepends=True)
    assert len(src) == len(dst)
    hole_lines = {ln for ln, _ in holes}
    words = ("X", "Y", "Z", "A2", "B2", "C2")
    for i, (a, b) in enumerate(zip(src, dst, strict=True), start=1):
        if i not in hole_lines:
            assert a == b  # every other byte unchanged
        else:
            assert strip_coordinates(a, words) == strip_coordinates(b, words)
    # each rewritten line commands what /compensate answers for the hole, to 3 decimals
    poses = []
    for _, nc in holes:
        T = ref_nc_to_kuka_T(nc, list(LI2023_BASE_T_WCS_POSE))
        abc = Rotation.from_matrix(T[:3, :3]).as_euler("ZYX", degrees=True)
        poses.append(dict(zip("xyzabc", [*T[:3, 3], *abc], strict=True)))
    batch = client.post(f"/api/v1/robots/{rid}/compensate/batch", json={"poses": poses}).json()
    rewritten = dict(_hole_poses(out["program"]))
    report = {ln["line"]: ln for ln in out["lines"]}
    for k, ((line_no, nc), item) in enumerate(zip(holes, batch["results"], strict=True)):
        want = pose_matrix([item["result"]["pose"][k] for k in "xyzabc"])
        got = ref_nc_to_kuka_T(rewritten[line_no], list(LI2023_BASE_T_WCS_POSE))
        assert np.abs(got[:3, 3] - want[:3, 3]).max() < 1e-3  # 0.0005 mm rounding per word
        assert geodesic_deg(got[:3, :3], want[:3, :3]) < 2e-3  # 0.0005 deg per angle
        rep = report[line_no]
        assert rep["status"] == "rewritten" and rep["point_id"] == k + 1  # H10=1..218
        assert np.allclose(rep["correction"], item["result"]["correction"], atol=1e-9)
        assert np.allclose(rep["nc_before"], nc, atol=1e-9)
    corr = np.array([ln["correction_mm"] for ln in out["lines"]])
    assert corr.min() > 0.05  # the model did correct (perturbed DH: mm-size errors)

    # JSON form, more decimals: the same points, finer numbers
    j = client.post(url, json={"program": program, "decimals": 4}).json()
    first = j["program"].splitlines()[holes[0][0] - 1]
    assert "X=" in first and len(first.split("X=")[1].split()[0].split(".")[1]) == 4

    # audit: one entry per program
    entries = _audit(client, rid)
    assert [e["route"] for e in entries] == ["pcs/840d/nc-programs/compensate"] * 2
    assert entries[0]["response"]["rewritten"] == 218

    # refusals are report entries; the refused lines keep their text
    first = holes[0][0]
    lines = program.splitlines(keepends=True)[: first + 2]
    far_nc = ref_kuka_to_nc(
        [1000.0, 1800.0, 600.0, 90.0, 20.0, 180.0], list(LI2023_BASE_T_WCS_POSE)
    )
    far = (
        "N9000 G1 "
        + " ".join(
            f"{w}={v:.3f}" for w, v in zip(("X", "Y", "Z", "A2", "B2", "C2"), far_nc, strict=True)
        )
        + " H10=900\n"
    )
    extra = [far, "N9010 G1 X=R10 H10=901\n", "N9020 G1 X=5000 ; PCS 902\n"]
    text = "".join(lines + extra)
    out = client.post(url, content=text, headers={"content-type": "text/plain"}).json()
    by_id = {ln["point_id"]: ln for ln in out["lines"]}
    assert by_id[1]["status"] == "rewritten"
    assert by_id[900]["status"] == "refused" and by_id[900]["refusal"] in (
        "extrapolation",
        "unreachable",
        "correction_limit",
    )
    assert by_id[901]["refusal"] == "unresolved_expression"
    assert by_id[902]["status"] == "refused" and by_id[902]["refusal"]
    dst = out["program"].splitlines(keepends=True)
    assert dst[-3:] == extra  # refused lines keep their text
    assert out["refused"] == 3 and out["rewritten"] == 1


# -- NC programs: caps, hostile bodies, refusals that name the construct, the pool ------------
def _nc_url(client) -> str:  # type: ignore[no-untyped-def]
    return f"/api/v1/pcs/840d/{make_robot(client)['id']}/nc-programs/compensate"


def _text(client, url: str, body: bytes | str, charset: str = "utf-8"):  # type: ignore[no-untyped-def]
    content = body.encode(charset) if isinstance(body, str) else body
    return client.post(
        url, content=content, headers={"content-type": f"text/plain; charset={charset}"}
    )


def test_nc_program_caps_answer_413_and_422_naming_the_program(client) -> None:
    from app.pcs.nc import MAX_LINES, MAX_MARKED_LINES, MAX_PROGRAM_BYTES

    url = _nc_url(client)
    for body, status, code in [
        ("X" * (MAX_PROGRAM_BYTES + 1), 413, "program_too_large"),
        ("X1\n" * (MAX_LINES + 1), 413, "program_too_large"),
        ("G1 X1 H10=1\n" * (MAX_MARKED_LINES + 1), 413, "program_too_large"),
        ("N10 G1 " + "X1 " * 20000 + "H10=1", 422, "block_too_long"),  # 48 s before the fix
    ]:
        r = _text(client, url, body)
        problem = assert_problem(r, status, "body.program")
        assert problem["code"] == code and problem["errors"][0]["loc"] == ["body", "program"]
        j = client.post(url, json={"program": body})
        assert assert_problem(j, status, "body.program")["code"] == code
    # the multi-byte count: 'é' is two bytes
    r = _text(client, url, "é" * (MAX_PROGRAM_BYTES // 2 + 1))
    assert assert_problem(r, 413, "body.program")["code"] == "program_too_large"


def test_nc_program_hostile_bodies_are_4xx_or_per_line_refusals(client) -> None:
    url = _nc_url(client)
    deep = '{"program": ' + "[" * 100_000 + "]" * 100_000 + "}"
    assert_problem(client.post(url, content=deep, headers={"content-type": "application/json"}),
                   422, "body")  # fmt: skip
    assert_problem(_text(client, url, b"N10 X1 ; \\ud800", "unicode_escape"), 422, "body.program")
    r = client.post(url, content=b'{"program": "N10 X1 \\ud800"}',
                    headers={"content-type": "application/json"})  # fmt: skip
    assert_problem(r, 422, "body.program")
    # numbers of hundreds or thousands of digits: the line is refused, the answer is 200
    start = "N10 G90 G1 X=1 Y=2 Z=3 A2=0 B2=0 C2=0\n"
    text = (
        start
        + "N20 X" + "9" * 400 + " H10=1\n"
        + "N30 X1 H10=" + "9" * 5000 + "\n"
        + "N40 X1 ; PCS " + "7" * 5000 + "\n"
        + "N" + "1" * 5000 + " X1 ; PCS\n"
        + "N50 G" + "1" * 400 + "\n"
        + "N60 X1 H10=6\n"
    )  # fmt: skip
    r = _text(client, url, text)
    assert r.status_code == 200, r.text
    out = r.json()
    assert out["program"] == text and out["refused"] == 5
    assert [ln["refusal"] for ln in out["lines"]] == [
        "value_out_of_range", "bad_point_id", "bad_point_id", "bad_point_id",
        "unresolved_construct",
    ]  # fmt: skip
    assert all(len(ln["detail"]) < 300 for ln in out["lines"])


def test_nc_program_refusals_name_the_construct(client) -> None:
    url = _nc_url(client)
    text = (DATA / "nc" / "polar_g111.mpf").read_text()
    text = "\n".join(ln for ln in text.splitlines() if "H10=4" not in ln) + "\n"  # no model
    r = _text(client, url, text)
    assert r.status_code == 200, r.text
    out = r.json()
    assert out["program"] == text and out["rewritten"] == 0 and out["refused"] == 3
    assert [(ln["refusal"], ln["construct"]) for ln in out["lines"]] == [
        ("unresolved_construct", "G111"),
        ("unresolved_construct", "AP/RP"),
        ("unresolved_construct", "AP/RP"),
    ]
    assert "polar" in out["lines"][0]["detail"]
    assert out["lines"][0]["configuration"] == {
        "status": None,
        "turn": None,
        "source": "unknown",
        "solved_status": None,  # refused: solved in no configuration
        "solved_turn": None,
    }
    entries = [
        e for e in _audit(client, int(url.split("/")[5])) if e["route"].endswith("compensate")
    ]
    assert entries[-1]["response"]["lines"][0]["construct"] == "G111"


def test_nc_programs_run_in_a_pool_of_their_own(client, monkeypatch) -> None:
    """A full NC-program pool answers 503 at once, and other routes keep answering."""
    import threading

    from app.api.routes import pcs as routes

    url = _nc_url(client)
    robot_id = int(url.split("/")[5])
    pool = routes._NcPool(workers=1, queue=0)
    monkeypatch.setattr(routes, "_NC_POOL", pool)
    release = threading.Event()
    running = threading.Event()
    assert pool.submit(lambda: (running.set(), release.wait(30))) is not None
    try:
        assert running.wait(10)
        r = _text(client, url, "N10 G1 X1\n")
        problem = assert_problem(r, 503, "NC programs")
        assert problem["code"] == "nc_pool_busy" and r.headers["retry-after"]
        assert client.get(f"/api/v1/robots/{robot_id}").status_code == 200
    finally:
        release.set()
    for _ in range(100):  # the slot comes back when the job ends
        r = _text(client, url, "N10 G1 X1\n")
        if r.status_code == 200:
            break
        threading.Event().wait(0.05)
    assert r.status_code == 200 and r.json()["program"] == "N10 G1 X1\n"


def test_nc_program_over_its_time_budget_is_503_and_audited(client, monkeypatch) -> None:
    from app.api.routes import pcs as routes

    url = _nc_url(client)
    monkeypatch.setattr(routes, "NC_TIME_BUDGET_S", 0.0)
    r = _text(client, url, "N10 G1 X1 H10=1\n")
    problem = assert_problem(r, 503, "time budget")
    assert problem["code"] == "time_budget_exceeded" and r.headers["retry-after"]
    entries = _audit(client, int(url.split("/")[5]))
    assert entries[-1]["code"] == "time_budget_exceeded" and entries[-1]["outcome"] == "refused"
