"""Every answer can say how sure it is: ``predicted_error_std`` and ``bound_95_mm`` on the
single and batch answers, the R block's bound, the audit record; ``tolerance_mm`` settings
(GET/PUT, off by default, a request may only tighten them) and the ``uncertain`` refusal on
every path through the engine (single, batch, 840D exchange, bridge compute, NC rewrite)."""

from __future__ import annotations

import numpy as np
import pytest

from app.pcs import rparams
from app.pcs.angles import kuka_pose_to_nc
from tests.api.test_api_configurations import CONVENTION, _cell_data, _pose_dict
from tests.api.test_api_models import _wait
from tests.api.test_api_pcs import block
from tests.helpers import make_robot


@pytest.fixture
def app(database_url: str):  # type: ignore[no-untyped-def]
    from app.main import create_app
    from tests.conftest import _truncate, make_settings

    _truncate(database_url)
    application = create_app(make_settings(database_url, rate_limit_per_s=0))
    yield application
    application.state.engine.dispose()


def _setup(client):  # type: ignore[no-untyped-def]
    spec, seed, q, measured, _home = _cell_data()[0]
    rid = make_robot(client, "kr500-unc")["id"]
    region = client.post(
        f"/api/v1/robots/{rid}/regions",
        json={
            "name": spec.name,
            "center": dict(zip("xyzabc", spec.center_pose.tolist(), strict=True)),
            "max_angle_deg": spec.max_angle_deg,
        },
    )
    assert region.status_code == 201, region.text
    c = client.post(
        "/api/v1/campaigns",
        json={"robot_id": rid, "name": spec.name, "region_id": region.json()["id"]},
    ).json()["id"]
    points = [
        {"joints": list(a), "measured": list(b)}
        for a, b in zip(q.tolist(), measured.tolist(), strict=True)
    ]
    up = client.post(
        f"/api/v1/campaigns/{c}/measurements", json={"frame": "base", "points": points}
    )
    assert up.status_code == 201, up.text
    r = client.post(
        "/api/v1/models", json={"robot_id": rid, "kind": "kriging", "campaign_ids": [c]}
    )
    m = _wait(client, r.json()["id"], timeout_s=300)
    assert m["status"] == "ready", m["error"]
    assert client.post(f"/api/v1/models/{m['id']}/activate").status_code == 200
    return rid, m, spec, seed, region.json()["id"]


def _put(client, rid: int, **body):  # type: ignore[no-untyped-def]
    return client.put(f"/api/v1/robots/{rid}/compensation-settings", json=body)


def test_uncertainty_fields_settings_and_the_uncertain_refusal_on_every_path(client) -> None:
    from app.adapters.opcua_bridge import ServiceCompute
    from app.config import Settings

    rid, model, spec, seed, region_id = _setup(client)
    u = model["metrics"]["cv"]["uncertainty"]
    assert u["method"] == "kriging_variance"
    assert 0.9 <= model["metrics"]["cv_bound95_coverage"] <= 1.0
    assert model["metrics"]["cv_bound95_mean_mm"] > 0
    pose = _pose_dict(spec.test_poses[0])
    url = f"/api/v1/robots/{rid}/compensate"
    hint = {"joints_hint": seed.tolist()}

    # off by default: nothing configured, answers without the fields unless asked
    st = client.get(f"/api/v1/robots/{rid}/compensation-settings").json()
    assert st == {"robot_id": rid, "tolerance_mm": None, "regions": {}, "configured": False}
    plain = client.post(url, json={"pose": pose, **hint}).json()
    assert plain["bound_95_mm"] is None and plain["predicted_error_std"] is None
    asked = client.post(url, json={"pose": pose, **hint, "uncertainty": True}).json()
    bound = asked["bound_95_mm"]
    assert bound > 0 and len(asked["predicted_error_std"]) == 3
    std = np.array(asked["predicted_error_std"])
    assert 1.9 * std.max() < bound < 2.9 * np.sqrt((std**2).sum())  # 3-D, not 1.96 sigma
    np.testing.assert_allclose(asked["correction"], plain["correction"])
    b = client.post(
        f"/api/v1/robots/{rid}/compensate/batch",
        json={"poses": [{"pose": pose, **hint}], "uncertainty": True},
    ).json()["results"][0]["result"]
    assert b["bound_95_mm"] == pytest.approx(bound, rel=1e-4)
    # the audit record carries the bound
    audit = client.get("/api/v1/audit", params={"robot_id": rid}).json()
    assert any((e.get("response") or {}).get("bound_95_mm") for e in audit["entries"])

    # a request's tolerance below the bound refuses, naming both
    r = client.post(url, json={"pose": pose, **hint, "tolerance_mm": bound / 2})
    assert r.status_code == 422 and r.json()["code"] == "uncertain", r.text
    assert "tolerance" in r.json()["detail"] and "bound" in r.json()["detail"]
    ok = client.post(url, json={"pose": pose, **hint, "tolerance_mm": bound * 2})
    assert ok.status_code == 200 and ok.json()["bound_95_mm"] == pytest.approx(bound, rel=1e-4)

    # settings: validated; a robot tolerance below every bound refuses on every path
    assert _put(client, rid, tolerance_mm=-1).status_code == 422
    assert _put(client, rid, tolerance_mm=1.0, regions={"nope": 1.0}).status_code == 422
    put = _put(client, rid, tolerance_mm=1e-4)
    assert put.status_code == 200 and put.json()["configured"] is True
    r = client.post(url, json={"pose": pose, **hint, "tolerance_mm": 100.0})  # cannot widen
    assert r.status_code == 422 and r.json()["code"] == "uncertain"
    items = client.post(
        f"/api/v1/robots/{rid}/compensate/batch", json={"poses": [{"pose": pose, **hint}]}
    ).json()["results"]
    assert items[0]["error"]["code"] == "uncertain"
    nc = kuka_pose_to_nc(spec.test_poses[0].tolist(), CONVENTION, None)
    lay = rparams.DEFAULT_LAYOUT
    out = client.post(
        f"/api/v1/pcs/840d/{rid}/exchange",
        json={"r": block(list(nc), seq=1, pid=1, axes_deg=seed.tolist())},
    ).json()["r"]
    assert int(out[str(lay.handshake)]) == rparams.REFUSAL_HANDSHAKE["uncertain"]
    compute = ServiceCompute(
        rid, settings=Settings(database_url=client.app.state.settings.database_url)
    )
    try:
        req = rparams.request_block(
            lay, seq=9, epoch=2, point_id=1, pose_nc=list(nc), axes_deg=seed.tolist()
        )
        assert int(compute(req)[lay.handshake]) == rparams.REFUSAL_HANDSHAKE["uncertain"]
    finally:
        compute.close()
    words = " ".join(
        f"{n}={v:.6f}" for n, v in zip(("X", "Y", "Z", "A2", "B2", "C2"), nc, strict=True)
    )
    program = (
        f"N10 G90 ORIRPY\nN15 PTP STAT={asked['status']} TU={asked['turn']}\nN20 G1 {words} H10=1\n"
    )
    prog = client.post(
        f"/api/v1/pcs/840d/{rid}/nc-programs/compensate", json={"program": program}
    ).json()
    assert [ln["refusal"] for ln in prog["lines"]] == ["uncertain"]

    # a region's override applies to the answers naming that region (a regional model's);
    # this global model's answers name none: the robot's tolerance applies
    assert _put(client, rid, tolerance_mm=1e-4, regions={spec.name: 100.0}).status_code == 200
    r = client.post(url, json={"pose": pose, **hint})
    assert r.status_code == 422 and r.json()["code"] == "uncertain"
    assert _put(client, rid, tolerance_mm=100.0).status_code == 200
    got = client.post(url, json={"pose": pose, **hint}).json()["bound_95_mm"]
    assert got == pytest.approx(bound, rel=1e-4)
    out = client.post(
        f"/api/v1/pcs/840d/{rid}/exchange",
        json={"r": block(list(nc), seq=2, pid=1, axes_deg=seed.tolist())},
    ).json()["r"]
    assert int(out[str(lay.handshake)]) == rparams.HS_RESULT
    assert out[str(lay.bound_95)] == pytest.approx(bound, rel=1e-4)

    # where to measure next: the n candidates the model knows least about, greedily
    plan_url = f"/api/v1/robots/{rid}/regions/{region_id}/sampling-plan"
    r = client.post(plan_url, json={"n": 5, "strategy": "uncertainty", "candidates": 300})
    assert r.status_code == 422 and "model_id" in r.json()["detail"], r.text
    r = client.post(
        plan_url,
        json={"n": 5, "strategy": "uncertainty", "candidates": 300, "model_id": model["id"],
              "size_mm": [200, 200, 200]},
    )  # fmt: skip
    assert r.status_code == 200, r.text
    plan = r.json()
    assert plan["strategy"] == "uncertainty" and len(plan["poses"]) == 5
    assert all(j is not None for j in plan["joints"])
    v = plan["predicted_variance_mm2"]
    assert v == sorted(v, reverse=True) and v[0] > 0
    lhs = client.post(plan_url, json={"n": 5, "tool": "default"})
    assert lhs.status_code == 200, lhs.text
    assert lhs.json()["strategy"] == "lhs" and len(lhs.json()["poses"]) == 5
