"""/compensate (single and batch) and the audit log."""

from __future__ import annotations

import logging
from datetime import UTC, datetime
from typing import Annotated

from fastapi import APIRouter, Depends, Query, Request, Response
from pydantic import BaseModel
from sqlalchemy import delete, func, select

from app.api.deps import AdminDep, EngineerDep, HmiDep, PathId, QueryId, SessionDep
from app.api.ratelimit import ITEMS_STATE, RESPONSE_429
from app.compensation.hints import Hint
from app.db.base import utcnow
from app.db.models import AuditEntry
from app.errors import ProblemError
from app.schemas.common import MAX_ID
from app.schemas.compensation import (
    AuditOut,
    AuditPage,
    BatchError,
    BatchItem,
    BatchOut,
    BatchRequest,
    CompensateOut,
    CompensateRequest,
    CompensationSettingsIn,
    CompensationSettingsOut,
    ConfigurationHint,
)
from app.services import compensation_settings
from app.services import robots as robot_service
from app.services.engine import CompensationEngine, CompensationRequest

router = APIRouter(prefix="/api/v1", tags=["compensation"])
log = logging.getLogger("robopcs.compensation")


def _hint(body: ConfigurationHint) -> Hint:
    return Hint(joints=body.joints_hint, status=body.status, turn=body.turn)


@router.post(
    "/robots/{robot_id}/compensate", response_model=CompensateOut, responses={429: RESPONSE_429}
)
async def compensate(
    robot_id: PathId, body: CompensateRequest, request: Request, who: HmiDep
) -> Response:
    """Desired TCP frame in, frame to command out, solved in the caller's configuration
    (``joints_hint``, else ``status``/``turn``, else the branch nearest the model's training
    data); 422 with a ``code`` when refused. The answer names the joints and S/T it was
    solved in."""
    engine: CompensationEngine = request.app.state.compensation
    req = CompensationRequest(
        pose=body.pose.as_list(),
        model_id=body.model_id,
        hint=_hint(body),
        uncertainty=body.uncertainty,
        tolerance_mm=body.tolerance_mm,
    )
    out = await engine.compensate_async(robot_id, req, who=who.name, role=who.role)
    # validated and serialised once (FastAPI would validate the model again, then dump it);
    # the bytes are those of ``response_model`` (by alias, nothing excluded)
    return _json(CompensateOut.model_validate(out))


def _json(model: BaseModel) -> Response:
    """``model`` as the JSON response FastAPI would have built from ``response_model``."""
    return Response(
        model.__pydantic_serializer__.to_json(model, by_alias=True), media_type="application/json"
    )


async def _raw_body(request: Request) -> bytes:
    """The request body as received (already read and kept by FastAPI: no second read)."""
    return await request.body()


@router.post(
    "/robots/{robot_id}/compensate/batch", response_model=BatchOut, responses={429: RESPONSE_429}
)
def compensate_batch(
    robot_id: PathId,
    body: BatchRequest,
    request: Request,
    db: SessionDep,
    who: HmiDep,
    raw_body: Annotated[bytes, Depends(_raw_body)],
) -> Response:
    """One result per item, in order, each solved in its own configuration (an item is a
    pose or ``{pose, joints_hint?, status?, turn?}``); a refused item gets an error entry,
    not a guess."""
    engine: CompensationEngine = request.app.state.compensation
    setattr(request.state, ITEMS_STATE, len(body.poses))  # the rate limit counts items
    items = [(it.as_list(), _hint(it)) for it in body.poses]
    prep, answers = engine.compensate_batch(
        db,
        robot_id,
        items,
        model_id=body.model_id,
        who=who.name,
        role=who.role,
        audit=False,
        uncertainty=body.uncertainty,
        tolerance_mm=body.tolerance_mm,
    )
    results = [
        BatchItem(index=i, error=BatchError(status=a.status, code=a.code, detail=a.detail))
        if isinstance(a, ProblemError)
        else BatchItem(index=i, result=CompensateOut.model_validate(a))
        for i, a in enumerate(answers)
    ]
    response = _json(BatchOut(results=results))
    # audited as a summary with the digests of the bodies as received and as sent
    engine.audit_batch(
        robot_id,
        prep,
        answers,
        model_id=body.model_id,
        who=who.name,
        request_body=raw_body,
        response_body=bytes(response.body),
    )
    return response


@router.get("/robots/{robot_id}/compensation-settings", response_model=CompensationSettingsOut)
def get_compensation_settings(
    robot_id: PathId, db: SessionDep, _: HmiDep
) -> CompensationSettingsOut:
    """The robot's compensation settings: ``tolerance_mm`` (null, the default: off) and
    per-region overrides."""
    robot_service.get_robot(db=db, robot_id=robot_id)
    st = compensation_settings.get_settings(db, robot_id)
    return CompensationSettingsOut(robot_id=robot_id, **st)


@router.put("/robots/{robot_id}/compensation-settings", response_model=CompensationSettingsOut)
def put_compensation_settings(
    robot_id: PathId,
    body: CompensationSettingsIn,
    request: Request,
    db: SessionDep,
    _: EngineerDep,
) -> CompensationSettingsOut:
    """Replace the robot's compensation settings (updated in place, no new robot version);
    every replica applies them within the active-model TTL. An answer whose ``bound_95_mm``
    exceeds its tolerance is refused with ``uncertain``."""
    robot_service.get_robot(db=db, robot_id=robot_id)
    st = compensation_settings.put_settings(db, robot_id, body.tolerance_mm, body.regions)
    db.commit()
    request.app.state.compensation.settings_changed(robot_id)  # this replica: at once
    return CompensationSettingsOut(robot_id=robot_id, **st)


@router.get("/audit", response_model=AuditPage)
def audit(
    request: Request,
    db: SessionDep,
    _: EngineerDep,
    robot_id: QueryId = None,
    since: datetime | None = None,
    offset: Annotated[int, Query(ge=0, le=MAX_ID)] = 0,
    limit: Annotated[int, Query(ge=1, le=1000)] = 100,
) -> AuditPage:
    """The compensation audit log, newest first (pending spool entries are flushed first)."""
    request.app.state.audit.flush()
    q = select(AuditEntry)
    if robot_id is not None:
        q = q.where(AuditEntry.robot_id == robot_id)
    if since is not None:
        q = q.where(AuditEntry.at >= since)
    total = int(db.scalar(select(func.count()).select_from(q.subquery())) or 0)
    rows = db.scalars(q.order_by(AuditEntry.id.desc()).offset(offset).limit(limit))
    return AuditPage(
        total=total,
        offset=offset,
        limit=limit,
        entries=[AuditOut.model_validate(r, from_attributes=True) for r in rows],
    )


class AuditPruneOut(BaseModel):
    deleted: int
    before: datetime
    audit_id: int


@router.delete("/audit", response_model=AuditPruneOut)
def prune_audit(
    db: SessionDep,
    who: AdminDep,
    before: Annotated[datetime, Query(description="delete entries recorded before this instant")],
) -> AuditPruneOut:
    """Retention: delete entries older than ``before`` (admin only; nobody may edit one).

    The prune is itself recorded in the audit log, in the same transaction as the deletion,
    so the log always says who removed what."""
    if before.tzinfo is None:
        before = before.replace(tzinfo=UTC)
    deleted = db.execute(delete(AuditEntry).where(AuditEntry.at < before)).rowcount
    entry = AuditEntry(
        robot_id=None,
        model_id=None,
        at=utcnow(),
        api_key_name=who.name,
        route="audit/prune",
        outcome="ok",
        code=None,
        request={"before": before.isoformat()},
        response={"deleted": int(deleted)},
    )
    db.add(entry)
    db.commit()
    log.warning("audit log pruned by %r: %d entries before %s", who.name, deleted, before)
    return AuditPruneOut(deleted=int(deleted), before=before, audit_id=entry.id)
