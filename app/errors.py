"""Service-level errors: each carries the HTTP status and, for refusals, a stable code."""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from http import HTTPStatus
from typing import Any


class ProblemError(Exception):
    """Raised by services and routers; becomes a problem+json response."""

    def __init__(
        self,
        status: int,
        detail: str,
        *,
        code: str | None = None,
        errors: list[dict[str, Any]] | None = None,
        title: str | None = None,
    ) -> None:
        super().__init__(detail)
        self.status = status
        self.detail = detail
        self.code = code
        self.errors = errors
        self.title = title or HTTPStatus(status).phrase


def not_found(what: str, ident: object) -> ProblemError:
    return ProblemError(404, f"{what} {ident} does not exist")


def invalid(loc: list[str | int], msg: str, *, code: str | None = None) -> ProblemError:
    """422 naming the offending field."""
    where = ".".join(str(p) for p in loc)
    return ProblemError(422, f"{where}: {msg}", code=code, errors=[{"loc": loc, "msg": msg}])


def problem_from_validation(
    errors: Iterable[Mapping[str, Any]], prefix: Sequence[str | int] = ()
) -> ProblemError:
    """422 "Invalid request" from pydantic's ``errors()``: each error's ``loc`` (under
    ``prefix``, e.g. ``["body"]`` for a body validated by hand), ``msg`` and ``type``; the
    detail names the first field (and how many more there are)."""
    errs: list[dict[str, Any]] = [
        {
            "loc": [*prefix, *(p if isinstance(p, int) else str(p) for p in e.get("loc", ()))],
            "msg": e.get("msg", ""),
            "type": e.get("type"),
        }
        for e in errors
    ]
    first: Mapping[str, Any] = errs[0] if errs else {"loc": [], "msg": "invalid request"}
    where = ".".join(str(p) for p in first["loc"])
    detail = f"{where}: {first['msg']}" if where else str(first["msg"])
    if len(errs) > 1:
        detail += f" (and {len(errs) - 1} more)"
    return ProblemError(422, detail, errors=errs, title="Invalid request")
