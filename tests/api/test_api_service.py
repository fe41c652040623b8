"""Operations: health, metrics, offline docs, the committed OpenAPI document."""

from __future__ import annotations

import re
from pathlib import Path

from app.openapi_dump import render

ROOT = Path(__file__).resolve().parents[2]


def test_health(anon) -> None:
    r = anon.get("/health")
    assert r.status_code == 200
    assert r.json()["status"] == "ok" and r.json()["database"] == "ok"


def test_metrics_count_requests(anon) -> None:
    anon.get("/health")
    text = anon.get("/metrics").text
    assert 'robopcs_http_requests_total{method="GET",route="/health",status="200"}' in text


def test_docs_work_offline(anon) -> None:
    html = anon.get("/docs").text
    urls = re.findall(r"""(?:src|href)=["']([^"']+)["']""", html)
    urls += re.findall(r"""url: ?["']([^"']+)["']""", html)
    assert urls, html
    assert not [u for u in urls if u.startswith(("http://", "https://", "//"))], urls
    scripts = [u for u in urls if u.endswith(".js")]
    assert scripts
    for u in scripts + [u for u in urls if u.endswith(".css")]:
        r = anon.get(u)
        assert r.status_code == 200 and len(r.content) > 1000, u
    assert anon.get("/openapi.json").json()["info"]["title"] == "robopcs"


def test_openapi_yaml_is_current() -> None:
    committed = (ROOT / "openapi.yaml").read_text()
    assert committed == render(), "openapi.yaml is stale: run `robopcs openapi`"


def test_openapi_declares_key_and_problems() -> None:
    import yaml

    doc = yaml.safe_load(render())
    assert doc["components"]["securitySchemes"]["APIKeyHeader"]["name"] == "X-API-Key"
    op = doc["paths"]["/api/v1/robots"]["post"]
    assert "application/problem+json" in op["responses"]["422"]["content"]
    assert op["security"] == [{"APIKeyHeader": []}]


def test_hot_routes_first_shadow_no_other_route(app) -> None:
    """create_app matches the /compensate and 840D routers first (speed); that is only
    harmless while no other route matches one of their paths (with the same method)."""
    from starlette.routing import Match

    from app.main import HOT_ROUTERS, ROUTERS

    others = [r for m in ROUTERS if m not in HOT_ROUTERS for r in m.router.routes]
    others += [r for r in app.routes if getattr(r, "path", None)]  # the app's own (docs)
    hot = [r for m in HOT_ROUTERS for r in m.router.routes]
    assert len(hot) >= 5 and len(others) >= 40
    for route in hot:
        path = re.sub(r"\{[^}]+\}", "1", route.path)
        for method in route.methods:
            scope = {"type": "http", "path": path, "method": method, "root_path": ""}
            clash = [o.path for o in others if o.matches(scope)[0] == Match.FULL]
            assert not clash, (method, path, clash)
