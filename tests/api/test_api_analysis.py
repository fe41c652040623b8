"""Analysis routes (semivariogram, TCP-uncertainty job, model reports) and the /ui console,
over HTTP on both databases. References: scipy pdist for the semivariogram, a direct call of
the study for the job, numpy statistics of independently computed errors for the reports."""

from __future__ import annotations

import re

import numpy as np
import pytest
from scipy.spatial.distance import pdist

from app.analysis.tcp_uncertainty import tcp_uncertainty_study
from app.db.models import ErrorModelRow
from app.kinematics.dh import fk_dh
from app.kinematics.poses import matrix_to_pose, pose_to_matrix
from app.kinematics.presets import PRESETS
from tests.helpers import KR500_TOOL, assert_problem, make_robot, reference_tcp, wait_done

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
PERTURBED = dict(
    a=[501.0, -1300.0, 54.8, 0.2, 0, 0],
    d=[1045.4, 0.3, 0, -1024.8, 0.1, 0],
    alpha=[-90.02, 0.01, -89.97, 90.02, -90.01, 180],
    offset=[0.01, 180.02, -90.01, 0.0, 0.02, 0],
    direction=[-1, 1, 1, 1, 1, 1],
)
CENTRE = np.array([20.0, -60.0, 70.0, 10.0, 50.0, -20.0])


def _joints(n: int, seed: int, centre: np.ndarray = CENTRE) -> np.ndarray:
    return centre + np.random.default_rng(seed).uniform(-10, 10, (n, 6))


def _campaign(
    client, robot_id: int, joints: np.ndarray, name: str, **extra
) -> tuple[int, np.ndarray]:  # type: ignore[no-untyped-def]
    """Upload base-frame points of a slightly different DH (a smooth error field); returns the
    campaign id and the errors computed independently (scipy-rotation DH product)."""
    tool = extra.get("tool", {})
    tool_pose = [tool[k] for k in "xyzabc"] if tool else KR500_TOOL
    nominal = np.array([reference_tcp(list(q), tool_pose) for q in joints])
    true = np.array([reference_tcp(list(q), tool_pose, PERTURBED) for q in joints])
    c = client.post("/api/v1/campaigns", json={"robot_id": robot_id, "name": name, **extra})
    assert c.status_code == 201, c.text
    r = client.post(
        f"/api/v1/campaigns/{c.json()['id']}/measurements",
        json={
            "frame": "base",
            "points": [
                {"joints": list(q), "measured": list(p)} for q, p in zip(joints, true, strict=True)
            ],
        },
    )
    assert r.status_code == 201, r.text
    return c.json()["id"], true - nominal


_wait = wait_done


def _train(client, robot_id: int, kind: str, campaign_ids: list[int]) -> dict:  # type: ignore[no-untyped-def]
    r = client.post(
        "/api/v1/models", json={"robot_id": robot_id, "kind": kind, "campaign_ids": campaign_ids}
    )
    assert r.status_code == 202, r.text
    m = _wait(client, f"/api/v1/models/{r.json()['id']}")
    assert m["status"] == "ready", m["error"]
    return m


def _stats(norms: np.ndarray) -> dict[str, float]:
    return {"mean_mm": norms.mean(), "min_mm": norms.min(), "max_mm": norms.max()}


# ---------------------------------------------------------------- semivariogram


def test_semivariogram_json_matches_pdist_and_png_is_served(client) -> None:
    robot = make_robot(client)
    joints = _joints(60, seed=3)
    cid, errors = _campaign(client, robot["id"], joints, "sv")
    h = pdist(joints)
    max_lag = 0.5 * h.max()
    edges = np.linspace(0.0, max_lag, 9)
    gammas = {}
    for axis in ("x", "y", "z", "norm"):
        r = client.get(f"/api/v1/campaigns/{cid}/semivariogram", params={"axis": axis, "bins": 8})
        assert r.status_code == 200, r.text
        body = r.json()
        assert body["axis"] == axis and body["n_points"] == 60
        assert body["max_lag_deg"] == pytest.approx(max_lag, rel=1e-12)
        values = errors if axis == "norm" else errors[:, "xyz".index(axis)][:, None]
        sq = pdist(values, "sqeuclidean")
        for b, lo, hi, bin_ in zip(edges[:-1], edges[:-1], edges[1:], body["bins"], strict=True):
            inside = (h > lo) & (h <= hi)
            assert bin_["count"] == int(inside.sum())
            assert bin_["h_deg"] == pytest.approx(0.5 * (b + hi))
            if not inside.any():
                assert bin_["gamma_mm2"] is None  # strict JSON: an empty bin has no value
                continue
            # measured positions are float64 sums of ~1e3 mm: errors agree to ~1e-9 mm
            assert bin_["gamma_mm2"] == pytest.approx(0.5 * sq[inside].mean(), rel=1e-6, abs=1e-9)
        gammas[axis] = np.array(
            [np.nan if b["gamma_mm2"] is None else b["gamma_mm2"] for b in body["bins"]]
        )
        assert body["variance_mm2"] == pytest.approx(np.var(values, axis=0, ddof=1).sum(), rel=1e-6)
        assert body["model"] is not None and len(body["curve"]["h_deg"]) > 10
    # Li et al. 2023, eq. 5 on the vector is the sum of the axis semivariograms
    np.testing.assert_allclose(gammas["norm"], gammas["x"] + gammas["y"] + gammas["z"], rtol=1e-9)

    r = client.get(f"/api/v1/campaigns/{cid}/semivariogram", headers={"Accept": "image/png"})
    assert r.status_code == 200 and r.headers["content-type"] == "image/png"
    assert r.content.startswith(PNG_MAGIC)
    # a browser-like Accept list still prefers JSON when PNG is not named
    r = client.get(f"/api/v1/campaigns/{cid}/semivariogram", headers={"Accept": "*/*"})
    assert r.headers["content-type"] == "application/json"


def test_semivariogram_refusals_name_the_problem(client, counts) -> None:
    robot = make_robot(client)
    cid, _ = _campaign(client, robot["id"], _joints(1, seed=1), "one")
    before = counts()
    assert_problem(client.get(f"/api/v1/campaigns/{cid}/semivariogram"), 409, "at least 2")
    assert_problem(client.get("/api/v1/campaigns/999/semivariogram"), 404, "campaign 999")
    assert_problem(
        client.get(f"/api/v1/campaigns/{cid}/semivariogram", params={"axis": "w"}), 422, "axis"
    )
    assert_problem(
        client.get(f"/api/v1/campaigns/{cid}/semivariogram", params={"bins": 0}), 422, "bins"
    )
    assert counts() == before


def test_openapi_declares_png_and_html(client) -> None:
    paths = client.get("/openapi.json").json()["paths"]
    sv = paths["/api/v1/campaigns/{campaign_id}/semivariogram"]["get"]["responses"]["200"]
    assert {"application/json", "image/png"} <= set(sv["content"])
    rep = paths["/api/v1/models/{model_id}/report"]["get"]["responses"]["200"]
    assert {"application/json", "image/png", "text/html"} <= set(rep["content"])
    job = paths["/api/v1/analysis/jobs/{job_id}"]["get"]["responses"]["200"]
    assert {"application/json", "image/png"} <= set(job["content"])
    assert not any(p.startswith("/ui") for p in paths)


# ---------------------------------------------------------------- TCP-uncertainty job


def test_tcp_uncertainty_job_reproduces_the_direct_study(client, counts) -> None:
    robot = make_robot(client)
    body = {
        "robot_id": robot["id"],
        "n": 120,
        "tcp_errors_mm": [0, 1, 5],
        "seed": 4,
        "joint_errors": "shared",
    }
    r = client.post("/api/v1/analysis/tcp-uncertainty", json=body)
    assert r.status_code == 202, r.text
    queued = r.json()
    assert queued["joint_errors"] == "shared" and queued["kind"] == "tcp-uncertainty"
    job = _wait(client, f"/api/v1/analysis/jobs/{queued['id']}")
    assert job["status"] == "ready", job["error"]
    assert job["progress_pct"] == 100.0 and job["has_png"] and job["joint_errors"] == "shared"
    assert job["params"]["joint_error_deg"] == 0.1  # defaults filled in

    preset = PRESETS["kuka-kr500-2830"]
    ref = tcp_uncertainty_study(
        preset.kinematics,
        pose_to_matrix(preset.default_tool),
        n=120,
        tcp_errors_mm=[0, 1, 5],
        seed=4,
        joint_errors="shared",
    ).to_dict()
    res = job["result"]

    def xyz(d: dict) -> list[float]:
        return [d[k] for k in "xyz"]

    assert res["parameters"]["joint_errors"] == "shared"
    for got, want in zip(res["levels"], ref["levels"], strict=True):
        assert got["tcp_error_mm"] == want["tcp_error_mm"]
        for key in ("gamma_small_mm2", "ratio_vs_no_error", "pearson_r"):
            np.testing.assert_allclose(xyz(got[key]), xyz(want[key]), rtol=1e-9)
    # docs/design.md: similarity falls as the TCP error grows, on every axis
    ratios = np.array([xyz(lv["ratio_vs_no_error"]) for lv in res["levels"]])
    assert np.all(np.diff(ratios, axis=0) > 0)

    png = client.get(f"/api/v1/analysis/jobs/{queued['id']}", headers={"Accept": "image/png"})
    assert png.status_code == 200 and png.content.startswith(PNG_MAGIC)

    before = counts()
    for bad, field in [
        ({**body, "n": 5001}, "n"),
        ({**body, "robot_id": 999}, "robot_id"),
        ({**body, "joint_errors": "both"}, "joint_errors"),
        ({**body, "tcp_errors_mm": []}, "tcp_errors_mm"),
        ({**body, "joint_ranges_deg": [[-200, 0]] + [[-10, 10]] * 5}, "joint_ranges_deg"),
    ]:
        assert_problem(client.post("/api/v1/analysis/tcp-uncertainty", json=bad), 422, field)
    assert counts() == before
    assert_problem(client.get("/api/v1/analysis/jobs/999"), 404, "analysis job 999")

    # without joint_errors the study follows docs/design.md: each set draws its own joint errors
    r = client.post(
        "/api/v1/analysis/tcp-uncertainty",
        json={"robot_id": robot["id"], "n": 20, "tcp_errors_mm": [1]},
    )
    assert r.status_code == 202 and r.json()["joint_errors"] == "per_set"
    job = _wait(client, f"/api/v1/analysis/jobs/{r.json()['id']}")
    assert job["status"] == "ready" and job["result"]["parameters"]["joint_errors"] == "per_set"


# ---------------------------------------------------------------- model reports


def _desired_poses(joints: np.ndarray) -> list[dict[str, float]]:
    """Desired default-tool frames at configurations inside the training region."""
    preset = PRESETS["kuka-kr500-2830"]
    T = fk_dh(preset.kinematics, joints, pose_to_matrix(preset.default_tool))
    return [dict(zip("xyzabc", matrix_to_pose(t).tolist(), strict=True)) for t in T]


def test_model_reports_per_campaign_per_region_and_drill_run(client) -> None:
    robot = make_robot(client)
    c1, e1 = _campaign(client, robot["id"], _joints(80, seed=5), "a")
    c2, e2 = _campaign(client, robot["id"], _joints(70, seed=6), "b")
    m = _train(client, robot["id"], "idw", [c1, c2])
    url = f"/api/v1/models/{m['id']}/report"

    rep = client.get(url)
    assert rep.status_code == 200, rep.text
    body = rep.json()
    assert body["columns_are"] == "campaigns" and body["model_id"] == m["id"]
    assert body["table"]["columns"] == [f"campaign {c1}", f"campaign {c2}", "all"]
    unc, cvrow = body["table"]["rows"]
    assert unc["method"] == "Uncompensated" and "CV" in cvrow["method"]
    for cell, e in zip(unc["cells"], [e1, e2, np.vstack([e1, e2])], strict=True):
        want = _stats(np.linalg.norm(e, axis=1))
        for k, v in want.items():
            assert cell[k] == pytest.approx(v, rel=1e-6, abs=1e-9)
    # the recomputed CV uses the stored folds: it reproduces the stored summary
    cv = m["metrics"]["cv"]
    assert cvrow["cells"][-1]["mean_mm"] == pytest.approx(cv["mean_mm"], rel=1e-9)
    assert cvrow["cells"][-1]["max_mm"] == pytest.approx(cv["max_mm"], rel=1e-9)
    assert body["cv_histogram"]["n"] == 150 == sum(body["cv_histogram"]["counts"])
    assert "recomputed" in body["cv_source"]
    assert body["drill_run"] is None and any("no drill run" in n for n in body["notes"])

    # a drill run: single and batch answers of this model land in the audit log
    poses = _desired_poses(_joints(6, seed=9, centre=CENTRE))
    answers = []
    for p in poses[:3]:
        r = client.post(
            f"/api/v1/robots/{robot['id']}/compensate", json={"pose": p, "model_id": m["id"]}
        )
        assert r.status_code == 200, r.text
        answers.append(r.json())
    r = client.post(
        f"/api/v1/robots/{robot['id']}/compensate/batch",
        json={"poses": poses[3:], "model_id": m["id"]},
    )
    assert r.status_code == 200, r.text
    answers += [it["result"] for it in r.json()["results"]]
    drill = client.get(url).json()["drill_run"]
    assert drill["answered"] == 6 and drill["refused"] == {}
    assert drill["columns"] == ["all"]
    pred = np.linalg.norm([a["predicted_error"] for a in answers], axis=1)
    assert drill["rows"][0]["cells"][0]["mean_mm"] == pytest.approx(pred.mean(), rel=1e-9)
    assert drill["rows"][0]["cells"][0]["max_mm"] == pytest.approx(pred.max(), rel=1e-9)
    # a global model has no Step 5 tool change: the command moved by the correction alone
    corr = np.linalg.norm([a["correction"] for a in answers], axis=1)
    assert drill["rows"][2]["cells"][0]["mean_mm"] == pytest.approx(corr.mean(), rel=1e-6)
    # batch entries carry no request pose: the desired position is rebuilt from the answer
    want = np.array([[p[k] for k in "xyz"] for p in poses])
    np.testing.assert_allclose(drill["desired_xyz_mm"], want, atol=1e-6)
    # a batch longer than the audit keeps in detail counts by its norm sums
    long = poses * 2  # 12 poses > DETAIL_MAX_POSES
    r = client.post(
        f"/api/v1/robots/{robot['id']}/compensate/batch", json={"poses": long, "model_id": m["id"]}
    )
    assert r.status_code == 200, r.text
    answers += [it["result"] for it in r.json()["results"]]
    drill = client.get(url).json()["drill_run"]
    assert drill["answered"] == 18 and drill["refused"] == {}
    pred = np.linalg.norm([a["predicted_error"] for a in answers], axis=1)
    cell = drill["rows"][0]["cells"][0]
    assert cell["n"] == 18 and cell["mean_mm"] == pytest.approx(pred.mean(), rel=1e-9)
    assert cell["rms_mm"] == pytest.approx(np.sqrt(np.mean(pred**2)), rel=1e-9)
    assert cell["min_mm"] == pytest.approx(pred.min(), rel=1e-12)
    assert len(drill["desired_xyz_mm"]) == 6  # the map: poses whose answers the log keeps

    png = client.get(url, headers={"Accept": "image/png"})
    assert png.status_code == 200 and png.content.startswith(PNG_MAGIC)
    html = client.get(url, headers={"Accept": "text/html,application/xhtml+xml,*/*;q=0.8"})
    assert html.status_code == 200 and html.headers["content-type"].startswith("text/html")
    page = html.text
    assert "Drill run" in page and f"campaign {c1}" in page
    assert len(re.findall(r'<img [^>]*src="data:image/png;base64,', page)) >= 4
    # self-contained: nothing fetched from anywhere
    assert not re.search(r'(src|href)="(?!data:|#)', page)
    assert "<script" not in page

    _check_regional_report(client)


def _check_regional_report(client) -> None:  # type: ignore[no-untyped-def]
    """Regional models: one column per region, CV within each region as trained."""
    robot = make_robot(client, "kr500-regional")
    rid = robot["id"]
    regions, data = [], {}
    for k, centre in enumerate([CENTRE, CENTRE + np.array([-40.0, 10, -10, 0, 0, 0])]):
        pose = _desired_poses(centre[None, :])[0]
        reg = client.post(
            f"/api/v1/robots/{rid}/regions",
            json={"name": f"r{k}", "center": pose, "max_angle_deg": 30},
        )
        assert reg.status_code == 201, reg.text
        tool = dict(
            zip("xyzabc", [*np.add(KR500_TOOL[:3], [0, 0, 5 * k]), *KR500_TOOL[3:]], strict=True)
        )
        cid, e = _campaign(
            client, rid, _joints(40, seed=20 + k, centre=centre), f"reg{k}",
            region_id=reg.json()["id"], tool=tool,
        )  # fmt: skip
        regions.append(cid)
        data[f"r{k}"] = e
    m = _train(client, rid, "regional-kriging", regions)
    body = client.get(f"/api/v1/models/{m['id']}/report").json()
    assert body["columns_are"] == "regions"
    assert body["table"]["columns"] == ["r0", "r1", "all"]
    unc, cvrow = body["table"]["rows"]
    for j, name in enumerate(["r0", "r1"]):
        want = _stats(np.linalg.norm(data[name], axis=1))
        assert unc["cells"][j]["mean_mm"] == pytest.approx(want["mean_mm"], rel=1e-6)
        stored = m["metrics"]["cv"]["regions"][name]
        assert cvrow["cells"][j]["mean_mm"] == pytest.approx(stored["mean_mm"], rel=1e-9)
        assert cvrow["cells"][j]["max_mm"] == pytest.approx(stored["max_mm"], rel=1e-9)


def test_report_refusals(client, app, counts) -> None:
    robot = make_robot(client)
    with app.state.sessionmaker() as db:  # a failed training, without waiting for one
        row = ErrorModelRow(robot_id=robot["id"], kind="idw", campaign_ids=[], status="failed")
        db.add(row)
        db.commit()
        mid = row.id
    before = counts()
    assert_problem(client.get(f"/api/v1/models/{mid}/report"), 409, "failed, not ready")
    assert_problem(client.get("/api/v1/models/999/report"), 404, "model 999")
    assert_problem(client.get("/api/v1/models/0/report"), 422, "model_id")
    assert counts() == before
