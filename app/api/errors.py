"""Every error leaves as RFC 9457 problem+json; refusals carry a stable ``code``."""

from __future__ import annotations

import logging
from http import HTTPStatus
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from sqlalchemy.exc import DBAPIError, InterfaceError, OperationalError
from sqlalchemy.exc import TimeoutError as SQLAlchemyTimeoutError
from starlette.exceptions import HTTPException as StarletteHTTPException

from app.errors import ProblemError, problem_from_validation
from app.schemas.common import Problem, ValidationIssue

log = logging.getLogger("robopcs.errors")
PROBLEM_JSON = "application/problem+json"


def problem_response(
    status: int,
    detail: str | None,
    *,
    code: str | None = None,
    errors: list[dict[str, Any]] | None = None,
    title: str | None = None,
    headers: dict[str, str] | None = None,
) -> JSONResponse:
    body = Problem(
        type=f"urn:robopcs:problem:{code}" if code else "about:blank",
        title=title or HTTPStatus(status).phrase,
        status=status,
        detail=detail,
        code=code,
        errors=None if errors is None else [ValidationIssue.model_validate(e) for e in errors],
    ).model_dump(exclude_none=True)
    return JSONResponse(body, status_code=status, media_type=PROBLEM_JSON, headers=headers)


RETRY_AFTER_S = 5


def database_unavailable(exc: BaseException) -> bool:
    """True for errors that mean "the database cannot be reached or is busy" (503), as
    opposed to a statement it refused (a bug: 500)."""
    if isinstance(exc, OperationalError | InterfaceError | SQLAlchemyTimeoutError):
        return True
    return isinstance(exc, DBAPIError) and bool(exc.connection_invalidated)


def install(app: FastAPI) -> None:
    @app.exception_handler(ProblemError)
    async def _problem(_: Request, exc: ProblemError) -> JSONResponse:
        return problem_response(
            exc.status, exc.detail, code=exc.code, errors=exc.errors, title=exc.title
        )

    @app.exception_handler(RequestValidationError)
    async def _validation(_: Request, exc: RequestValidationError) -> JSONResponse:
        p = problem_from_validation(exc.errors())
        return problem_response(p.status, p.detail, errors=p.errors, title=p.title)

    @app.exception_handler(StarletteHTTPException)
    async def _http(_: Request, exc: StarletteHTTPException) -> JSONResponse:
        return problem_response(
            exc.status_code, str(exc.detail), headers=getattr(exc, "headers", None)
        )

    @app.exception_handler(OperationalError)
    @app.exception_handler(InterfaceError)
    @app.exception_handler(DBAPIError)
    @app.exception_handler(SQLAlchemyTimeoutError)
    async def _database(request: Request, exc: Exception) -> JSONResponse:
        if not database_unavailable(exc):  # a refused statement is a bug, not an outage
            return await _unhandled(request, exc)
        orig = getattr(exc, "orig", None) or exc
        # the driver's first line says why (refused, timed out, locked); SQL and its
        # parameters (a key hash, say) stay out of the log
        reason = (str(orig).strip().splitlines() or [""])[0][:200]
        log.warning(
            "database unavailable on %s %s: %s: %s",
            request.method,
            request.url.path,
            type(orig).__name__,
            reason,
        )
        return problem_response(
            503,
            f"database unavailable ({type(orig).__name__}); the request was not applied, "
            "retry later",
            code="database_unavailable",
            title="Service Unavailable",
            headers={"Retry-After": str(RETRY_AFTER_S)},
        )

    @app.exception_handler(Exception)
    async def _unhandled(request: Request, exc: Exception) -> JSONResponse:
        log.exception("unhandled error on %s %s", request.method, request.url.path)
        return problem_response(500, "internal error; the request was not applied")


PROBLEM_RESPONSES: dict[int | str, dict[str, Any]] = {
    status: {
        "description": HTTPStatus(status).phrase,
        "content": {PROBLEM_JSON: {"schema": {"$ref": "#/components/schemas/Problem"}}},
    }
    for status in (401, 403, 404, 409, 413, 415, 422, 503)
}

QUOTA_RESPONSES: dict[int | str, dict[str, Any]] = {
    429: {
        "description": "Too Many Requests: this API key's job quota is used up (code job_quota)",
        "content": {PROBLEM_JSON: {"schema": {"$ref": "#/components/schemas/Problem"}}},
    }
}
"""Declared by the routes that queue a job (per-key quotas)."""
