"""Liveness/readiness and Prometheus metrics (no key needed)."""

from __future__ import annotations

from fastapi import APIRouter, Request, Response
from fastapi.responses import JSONResponse
from prometheus_client import CONTENT_TYPE_LATEST, generate_latest
from pydantic import BaseModel, Field
from sqlalchemy import text

from app import __version__

router = APIRouter(tags=["operations"])


class StaleActive(BaseModel):
    robot_id: int
    model_id: int
    reasons: list[str]


class Health(BaseModel):
    status: str
    version: str
    database: str
    detail: str | None = None
    stale_active_models: list[StaleActive] = Field(
        default_factory=list,
        description="active models this process found stale when it last prepared them (they "
        "still answer, with a warning; /compensate with an explicit model_id refuses them): "
        "re-train or activate another model",
    )


@router.get("/health", response_model=Health, responses={503: {"model": Health}})
def health(request: Request) -> Response:
    """``status`` ok when the database answers; 503 (still JSON) when it does not. Stale
    active models are listed but do not make the service unready."""
    stale = [
        StaleActive(robot_id=r, model_id=m, reasons=list(why))
        for r, m, why in request.app.state.compensation.stale_active()
    ]
    try:
        with request.app.state.engine.connect() as conn:
            conn.execute(text("SELECT 1"))
    except Exception as exc:  # any driver error means "not ready"
        body = Health(
            status="degraded",
            version=__version__,
            database="unreachable",
            detail=type(exc).__name__,
            stale_active_models=stale,
        )
        return JSONResponse(body.model_dump(), status_code=503)
    body = Health(status="ok", version=__version__, database="ok", stale_active_models=stale)
    return JSONResponse(body.model_dump())


@router.get("/metrics", response_class=Response)
def metrics() -> Response:
    """Prometheus text exposition."""
    return Response(generate_latest(), media_type=CONTENT_TYPE_LATEST)
