"""Laser-tracker file imports into a campaign (multipart upload or raw body)."""

from __future__ import annotations

import json
from typing import Annotated, Any

from fastapi import APIRouter, Query, Request
from starlette.concurrency import run_in_threadpool
from starlette.datastructures import UploadFile
from starlette.exceptions import HTTPException as StarletteHTTPException

from app.api.deps import EngineerDep, PathId, SessionDep, SettingsDep
from app.api.jsonguard import check_json_text
from app.errors import ProblemError, invalid
from app.schemas.imports import ImportFormat, ImportResult
from app.services import campaigns as campaign_service
from app.services import imports as service

router = APIRouter(prefix="/api/v1/campaigns", tags=["campaigns"])

RAW_TYPES = ("text/csv", "application/csv", "text/plain", "application/octet-stream")
_OPTIONS_DOC = (
    "JSON object: `frame` ('world' | 'base', default 'world'), `register` (true | false | "
    "{base, tool, loss, f_scale_mm, orientation_weight_mm_per_deg}; default: when the campaign "
    "has no base frame), and the format's parser options (spatial-analyzer: `joints` required, "
    "`joints_unit`, `length_unit`, `name_fields`; generic-csv: `columns`, `units`, "
    "`orientation`, `delimiter`, `decimal`, `header`, `skip_rows`)"
)
_IMPORT_BODY = {
    "requestBody": {
        "required": True,
        "content": {
            "multipart/form-data": {
                "schema": {
                    "type": "object",
                    "required": ["file"],
                    "properties": {
                        "file": {"type": "string", "format": "binary"},
                        "format": {
                            "type": "string",
                            "enum": list(service.FORMATS),
                            "description": "or ?format=",
                        },
                        "options": {"type": "string", "description": _OPTIONS_DOC},
                    },
                }
            },
            **{
                t: {
                    "schema": {
                        "type": "string",
                        "format": "binary",
                        "description": "the file itself; ?format=",
                    }
                }
                for t in ("text/csv", "text/plain", "application/octet-stream")
            },
        },
    }
}


def _options(text: str | None, where: list[str | int]) -> dict[str, Any]:
    if text is None or not text.strip():
        return {}
    check_json_text(text, where)  # nesting, surrogates, huge integers: 422, not a 500
    try:
        value = json.loads(text)
    except ValueError as exc:
        raise invalid(where, f"not valid JSON: {exc}") from None
    if not isinstance(value, dict):
        raise invalid(where, "must be a JSON object")
    return value


FORM_CHARSETS = ("utf-8", "utf8", "us-ascii", "ascii")
"""Charsets a multipart body may declare for its text fields: a decoder such as
``unicode_escape`` or ``utf-7`` turns plain bytes into lone surrogates."""


def _check_charset(content_type: str) -> None:
    for param in content_type.split(";")[1:]:
        name, _, value = param.partition("=")
        if name.strip().lower() == "charset":
            charset = value.strip().strip('"').lower()
            if charset not in FORM_CHARSETS:
                raise ProblemError(
                    415,
                    f"multipart charset {charset!r} is not supported: send UTF-8 text fields "
                    "(no charset parameter, or charset=utf-8)",
                )


@router.post(
    "/{campaign_id}/imports",
    status_code=201,
    response_model=ImportResult,
    openapi_extra=_IMPORT_BODY,
    responses={413: {"description": "file or point count too large"}},
)
async def import_file(
    campaign_id: PathId,
    request: Request,
    db: SessionDep,
    settings: SettingsDep,
    _: EngineerDep,
    format: Annotated[
        ImportFormat | None,
        Query(description="file format (multipart: may be the `format` field instead)"),
    ] = None,
    options: Annotated[
        str | None, Query(max_length=1_000_000, description=f"raw body: {_OPTIONS_DOC}")
    ] = None,
) -> ImportResult:
    """Import a laser-tracker export (IPA, SpatialAnalyzer ASCII, generic CSV). All or nothing;
    a file problem is a 422 naming its line and column. Send ``multipart/form-data`` (``file``,
    ``options`` JSON text, ``format``) or the file as the raw body with ``?format=`` (and
    ``?options=``). Points are world (tracker) points unless ``options.frame`` is 'base'; the
    campaign's World_T_base (and tool) are estimated from them when it has none, or when
    ``options.register`` asks (see the campaign's ``registration``)."""
    ctype = request.headers.get("content-type", "").split(";")[0].strip().lower()
    opts_q = _options(options, ["query", "options"])
    if ctype == "multipart/form-data":
        _check_charset(request.headers.get("content-type", ""))
        try:
            form = await request.form(
                max_files=1, max_fields=10, max_part_size=settings.max_body_bytes
            )
        except StarletteHTTPException as exc:
            if exc.status_code == 413:  # the body limit, counted while a chunked body streams
                raise
            raise ProblemError(422, f"malformed multipart body: {exc.detail}") from None
        except (KeyError, ValueError) as exc:  # e.g. no boundary parameter
            raise ProblemError(422, f"malformed multipart body: {exc!r}") from None
        upload = form.get("file")
        if upload is None:
            raise invalid(["body", "file"], "missing: send the tracker file in the 'file' field")
        data = await upload.read() if isinstance(upload, UploadFile) else upload.encode()
        form_format = form.get("format")
        if form_format is not None and not isinstance(form_format, str):
            raise invalid(["body", "format"], "must be text")
        if form_format and format and form_format != format:
            raise invalid(["body", "format"], f"{form_format!r} differs from ?format={format}")
        fmt = form_format or format
        form_options = form.get("options")
        if form_options is not None and not isinstance(form_options, str):
            raise invalid(["body", "options"], "must be JSON text, not a file")
        opts = {**opts_q, **_options(form_options, ["body", "options"])}
        await form.close()
    elif ctype in RAW_TYPES:
        data = await request.body()
        fmt, opts = format, opts_q
    else:
        raise ProblemError(
            415,
            f"content type {ctype or '(none)'!r}: send multipart/form-data (field 'file') or the "
            f"file as {', '.join(RAW_TYPES)} with ?format=",
        )
    if not fmt:  # name the field the client would set: the form's, or the query's
        where: list[str | int] = (
            ["body", "format"] if ctype == "multipart/form-data" else ["query", "format"]
        )
        raise invalid(where, f"required: one of {list(service.FORMATS)} (or ?format=)")
    # parsing, registration and the bulk insert are blocking work: keep them off the event loop
    return await run_in_threadpool(
        _run,
        db=db,
        campaign_id=campaign_id,
        fmt=fmt,
        data=data,
        opts=opts,
        max_points=settings.max_points_per_upload,
    )


def _run(
    *,
    db: SessionDep,
    campaign_id: int,
    fmt: str,
    data: bytes,
    opts: dict[str, Any],
    max_points: int,
) -> ImportResult:
    campaign = campaign_service.get_campaign(db=db, campaign_id=campaign_id, for_update=True)
    result = service.import_file(
        db=db, campaign=campaign, format=fmt, data=data, options=opts, max_points=max_points
    )
    db.commit()
    return result
