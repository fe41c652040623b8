"""Dependencies declared once: the database session and the API-key principal."""

from __future__ import annotations

from collections.abc import Awaitable, Callable, Iterator
from typing import Annotated

from fastapi import Depends, Path, Query, Request, Security
from fastapi.concurrency import run_in_threadpool
from fastapi.security import APIKeyHeader
from sqlalchemy.orm import Session

from app.config import Settings
from app.errors import ProblemError
from app.schemas.common import MAX_ID
from app.services.keys import Principal, authenticate, cached_principal

api_key_header = APIKeyHeader(
    name="X-API-Key", auto_error=False, description="API key (roles: admin, engineer, hmi)"
)


async def get_settings_dep(request: Request) -> Settings:
    # async: FastAPI runs a sync dependency in the thread pool, a hop for a field read
    return request.app.state.settings


def get_db(request: Request) -> Iterator[Session]:
    """One session per request; routers commit their unit of work explicitly."""
    session: Session = request.app.state.sessionmaker()
    try:
        yield session
    finally:
        session.rollback()
        session.close()


SessionDep = Annotated[Session, Depends(get_db)]
PathId = Annotated[int, Path(ge=1, le=MAX_ID)]
QueryId = Annotated[int | None, Query(ge=1, le=MAX_ID)]
SettingsDep = Annotated[Settings, Depends(get_settings_dep)]


def _lookup_key(request: Request, key: str) -> Principal | None:
    """``authenticate`` with a session of its own (worker thread: it may query)."""
    state = request.app.state
    with state.sessionmaker() as db:
        return authenticate(
            db=db, key=key, bootstrap_hash=state.bootstrap_key_hash, cache=state.key_cache
        )


async def _principal(request: Request, key: str | None) -> Principal:
    if not key:
        raise ProblemError(401, "missing X-API-Key header")
    state = request.app.state
    # the bootstrap key or a recently verified one: decided here, on the event loop; only a
    # key the cache cannot vouch for costs a thread hop and a query
    principal = cached_principal(
        key=key, bootstrap_hash=state.bootstrap_key_hash, cache=state.key_cache
    )
    if principal is None:
        principal = await run_in_threadpool(_lookup_key, request, key)
    if principal is None:
        raise ProblemError(401, "unknown or revoked API key")
    request.state.principal = principal
    return principal


def require(role: str) -> Callable[..., Awaitable[Principal]]:
    """Dependency admitting ``role`` and the roles above it (hmi < engineer < admin).

    Async on purpose: a sync dependency is run in the thread pool, and that hop (with the
    one for the session it needed) cost more than the check itself on every request. It
    asks the database, in a worker thread with its own short session, only when the key
    cache cannot answer."""

    async def dep(
        request: Request, key: Annotated[str | None, Security(api_key_header)] = None
    ) -> Principal:
        principal = await _principal(request, key)
        if not principal.allows(role):
            raise ProblemError(
                403, f"role {principal.role!r} may not do this (needs {role!r} or above)"
            )
        return principal

    return dep


HmiDep = Annotated[Principal, Depends(require("hmi"))]
EngineerDep = Annotated[Principal, Depends(require("engineer"))]
AdminDep = Annotated[Principal, Depends(require("admin"))]
