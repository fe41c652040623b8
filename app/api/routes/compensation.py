"""/compensate (single and batch) and the audit log."""

from __future__ import annotations

import logging
from datetime import UTC, datetime
from typing import Annotated, Any

from fastapi import APIRouter, Query, Request, Response
from fastapi.concurrency import run_in_threadpool
from pydantic import BaseModel
from sqlalchemy import delete, func, select
from sqlalchemy.exc import DBAPIError
from sqlalchemy.exc import TimeoutError as SQLAlchemyTimeoutError
from sqlalchemy.orm import Session

from app.api.deps import AdminDep, EngineerDep, HmiDep, PathId, QueryId, SessionDep
from app.api.ratelimit import RESPONSE_429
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
)
from app.services import compensate as service
from app.services.models import ModelCache

router = APIRouter(prefix="/api/v1", tags=["compensation"])
log = logging.getLogger("robopcs.compensation")


def prepare_with_fallback(
    *, db: Session, cache: ModelCache, robot_id: int, model_id: int | None
) -> service.Prepared:
    """``service.prepare``, or while the database is unreachable the last preparation that
    succeeded for the same robot and requested model: /compensate keeps answering from the
    cached active model through an outage (issue 10). Robots and ready models are what the
    database said last; nothing can change them while it is down."""
    key = (robot_id, model_id)
    try:
        prep = service.prepare(db=db, cache=cache, robot_id=robot_id, model_id=model_id)
    except (DBAPIError, SQLAlchemyTimeoutError):
        last = cache.last_prepared(key)
        if last is None:
            raise
        return last
    cache.keep_prepared(key, prep)
    return prep


def kept_preparation(
    cache: ModelCache, robot_id: int, model_id: int | None
) -> service.Prepared | None:
    """What :func:`prepare_with_fallback` would return without asking the database, or None
    when it would have to ask. Touches no database, so the async route calls it on the
    event loop.

    An explicit model: the last good preparation for (robot, model) (robots and ready
    models never change). The active model: the last good one for (robot, active) while
    the active-model id is fresh (``ModelCache.active_ttl_s``), so an activation on any
    replica is seen within that time, exactly as ``service.prepare`` sees it."""
    if model_id is not None:
        return cache.last_prepared((robot_id, model_id))
    fresh, active = cache.fresh_active_id(robot_id)
    if not fresh or active is None:  # stale, or no active model: the database decides
        return None
    prep = cache.last_prepared((robot_id, None))
    return prep if prep is not None and prep.model_id == active else None


def _prepare_in_thread(state: Any, robot_id: int, model_id: int | None) -> service.Prepared:
    """:func:`prepare_with_fallback` with a session of its own (worker thread: it queries)."""
    with state.sessionmaker() as db:
        return prepare_with_fallback(
            db=db, cache=state.model_cache, robot_id=robot_id, model_id=model_id
        )


@router.post(
    "/robots/{robot_id}/compensate", response_model=CompensateOut, responses={429: RESPONSE_429}
)
async def compensate(
    robot_id: PathId, body: CompensateRequest, request: Request, who: HmiDep
) -> Response:
    """Desired TCP frame in, frame to command out; 422 with a ``code`` when refused."""
    # Async, and on the event loop: the answer is ~0.1 ms of GIL-bound numerics, cheaper
    # than the thread-pool hops a sync route costs (endpoint, session, response check).
    # Only a preparation the caches cannot give (first request for a robot and model, the
    # active-model id older than its TTL) goes to a worker thread with a database session,
    # and so does the computation until the compiled kernels are loaded (main._warm_up):
    # nothing that can block on the database or on a compilation runs on the loop.
    state = request.app.state
    req = body.model_dump(exclude_none=True)
    try:
        prep = kept_preparation(state.model_cache, robot_id, body.model_id)
        if prep is None:
            prep = await run_in_threadpool(_prepare_in_thread, state, robot_id, body.model_id)
        args = (prep, body.pose.as_list())
        kw = {"joints_hint": body.joints_hint, "status": body.status, "turn": body.turn}
        if state.kernels_warm:
            out = service.compensate_one(*args, **kw)
        else:  # kernels still loading (start-up): wait for them off the loop
            out = await run_in_threadpool(service.compensate_one, *args, **kw)
    except ProblemError as exc:
        state.audit.record(
            robot_id=robot_id,
            model_id=body.model_id,
            api_key_name=who.name,
            route="compensate",
            outcome="refused",
            code=exc.code,
            request=req,
            response={"status": exc.status, "detail": exc.detail},
        )
        raise
    state.audit.record(
        robot_id=robot_id,
        model_id=out["model_id"],
        api_key_name=who.name,
        route="compensate",
        outcome="ok",
        code=None,
        request=req,
        response=out,
    )
    # validated and serialised once (FastAPI would validate the model again, then dump it);
    # the bytes are those of ``response_model`` (by alias, nothing excluded)
    return _json(CompensateOut.model_validate(out))


def _json(model: BaseModel) -> Response:
    """``model`` as the JSON response FastAPI would have built from ``response_model``."""
    return Response(
        model.__pydantic_serializer__.to_json(model, by_alias=True), media_type="application/json"
    )


@router.post(
    "/robots/{robot_id}/compensate/batch", response_model=BatchOut, responses={429: RESPONSE_429}
)
def compensate_batch(
    robot_id: PathId, body: BatchRequest, request: Request, db: SessionDep, who: HmiDep
) -> Response:
    """One result per pose, in order; a refused pose gets an error entry, not a guess."""
    prep = prepare_with_fallback(
        db=db, cache=request.app.state.model_cache, robot_id=robot_id, model_id=body.model_id
    )
    items: list[BatchItem] = []
    # one vectorised fixed point over all poses (service.compensate_batch)
    answers = service.compensate_batch(prep, [pose.as_list() for pose in body.poses])
    for i, out in enumerate(answers):
        if isinstance(out, ProblemError):
            items.append(
                BatchItem(
                    index=i, error=BatchError(status=out.status, code=out.code, detail=out.detail)
                )
            )
            continue
        items.append(BatchItem(index=i, result=CompensateOut.model_validate(out)))
    refused = sum(1 for it in items if it.error is not None)
    request.app.state.audit.record(
        robot_id=robot_id,
        model_id=prep.row.id,
        api_key_name=who.name,
        route="compensate/batch",
        outcome="ok" if refused == 0 else "partial",
        code=None,
        request={"poses": len(body.poses), "model_id": body.model_id},
        response={"results": [it.model_dump(exclude_none=True) for it in items]},
    )
    return _json(BatchOut(results=items))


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
