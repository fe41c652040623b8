"""The 840D sl side: settings, the R-parameter exchange (HMI), marked NC programs."""

from __future__ import annotations

import asyncio
import json
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Annotated, Any

from fastapi import APIRouter, Query, Request
from fastapi.responses import JSONResponse
from pydantic import ValidationError

from app.api.deps import EngineerDep, HmiDep, PathId, SessionDep
from app.api.errors import PROBLEM_RESPONSES, problem_response
from app.errors import ProblemError, invalid, problem_from_validation
from app.pcs.nc import MAX_PROGRAM_BYTES, NcBudgetError, NcLimitError
from app.schemas.common import Pose
from app.schemas.pcs import (
    ExchangeOut,
    ExchangeRequest,
    NcCompensateOut,
    NcCompensateRequest,
    NcLineOut,
    PcsSettingsIn,
    PcsSettingsOut,
)
from app.services import pcs_settings
from app.services import robots as robot_service
from app.services.engine import CompensationEngine
from app.services.keys import Principal

router = APIRouter(prefix="/api/v1/pcs/840d", tags=["sinumerik-840d"])

_PROGRAM_BODY = {
    "requestBody": {
        "required": True,
        "content": {
            "application/json": {"schema": NcCompensateRequest.model_json_schema()},
            "text/plain": {
                "schema": {"type": "string", "format": "binary"},  # raw text: clients send bytes
                "example": "N10 G90 G54 ORIRPY\nN20 G1 X=10 Y=20 Z=30 A2=0 B2=0 C2=0 H10=1\n",
            },
        },
    }
}


def _settings_out(robot_id: int, st: pcs_settings.PcsSettings) -> PcsSettingsOut:
    d = st.as_dict()
    pose = d.pop("base_T_wcs")
    return PcsSettingsOut(
        robot_id=robot_id, base_T_wcs=None if pose is None else Pose.from_list(pose), **d
    )


@router.get("/{robot_id}/settings", response_model=PcsSettingsOut)
def get_settings(robot_id: PathId, db: SessionDep, _: HmiDep) -> PcsSettingsOut:
    """The robot's 840D settings; ``configured: false`` and the documented defaults (ORIRPY,
    A2 B2 C2, KUKA X -> NC Z, MD21102 = 0, G17, WCS = base, R100..R155, ``H10=<id>`` /
    ``; PCS``, no tool map) when unset."""
    robot = robot_service.get_robot(db=db, robot_id=robot_id)
    return _settings_out(robot_id, pcs_settings.settings_of(robot))


@router.put("/{robot_id}/settings", response_model=PcsSettingsOut)
def put_settings(
    robot_id: PathId, body: PcsSettingsIn, request: Request, db: SessionDep, _: EngineerDep
) -> PcsSettingsOut:
    """Replace the robot's 840D settings (omitted parts take their defaults)."""
    robot = robot_service.get_robot(db=db, robot_id=robot_id)
    st = pcs_settings.put_settings(
        db=db,
        robot=robot,
        angle_convention=body.angle_convention.model_dump(),
        layout=body.layout.model_dump(),
        marker=body.marker.model_dump(),
        base_T_wcs=None if body.base_T_wcs is None else body.base_T_wcs.as_list(),
        tools={k: v.as_list() for k, v in body.tools.items()},
    )
    db.commit()
    request.app.state.model_cache.keep_settings(robot_id, st)  # this replica: at once
    return _settings_out(robot_id, st)


@router.post("/{robot_id}/exchange", response_model=ExchangeOut)
async def exchange(
    robot_id: PathId, body: ExchangeRequest, request: Request, who: HmiDep
) -> ExchangeOut:
    """One R block in, exactly the R values to write back out (write them in the given order:
    R[B+0] comes last).

    Always 200 for a block: a refusal (-1..-14), a protocol error of the block itself (bad
    handshake -20, missing slot -21, NaN or a non-number -22, sequence/epoch -23, point id
    -24, bad key -25, layout version -26, STAT/TU/flags -27) and a robopcs failure (-99) are
    answered with the negative code in R[B+0] and R[B+15] and the echoed epoch and sequence
    (R[B+36], R[B+37]), so the NC program can branch; the reason is in ``detail`` and in the
    audit log. HTTP errors only for what no NC block causes: 401/403,
    an unknown robot (404), a body that is not ``{"r": map or list}`` (422).
    """
    engine: CompensationEngine = request.app.state.compensation
    res = await engine.exchange_async(robot_id, body.r, who=who.name)
    return ExchangeOut(
        r=res.as_json(),
        handshake=res.handshake,
        outcome=res.outcome,
        code=res.code,
        detail=res.detail,
        seq=res.seq,
        epoch=res.epoch,
        point_id=res.point_id,
        region=res.region,
        model_id=res.model_id,
    )


# -- marked NC programs -------------------------------------------------------------------------
# A program is parsed, compensated point by point and rewritten in a small pool of its own,
# never on the shared thread pool that serves every other sync route: a burst of programs
# queues here (or gets 503) while /robots, /compensate and the exchange keep answering. The
# work checks its deadline between lines and points, so a program over budget stops itself.
NC_WORKERS = 2
NC_QUEUE = 8
"""Programs waiting beyond the NC_WORKERS running ones; more get 503 at once."""
NC_TIME_BUDGET_S = 60.0
"""Per program, from arrival (queueing included) to the rewritten text."""
_RETRY_AFTER_S = 5
_JSON_OVERHEAD = 2  # a JSON body may escape the program: allow twice its byte cap


class _NcPool:
    """A thread pool with a bounded queue: :meth:`submit` returns None when it is full."""

    def __init__(self, workers: int, queue: int) -> None:
        self._workers = workers
        self._slots = threading.BoundedSemaphore(workers + queue)
        self._pool: ThreadPoolExecutor | None = None
        self._lock = threading.Lock()

    def submit(self, fn: Callable[[], Any]) -> Future[Any] | None:
        if not self._slots.acquire(blocking=False):
            return None
        with self._lock:
            if self._pool is None:
                self._pool = ThreadPoolExecutor(self._workers, thread_name_prefix="nc-program")
        try:
            fut = self._pool.submit(fn)
        except BaseException:
            self._slots.release()
            raise
        fut.add_done_callback(lambda _: self._slots.release())
        return fut


_NC_POOL = _NcPool(NC_WORKERS, NC_QUEUE)


def _busy(detail: str, code: str) -> JSONResponse:
    return problem_response(
        503,
        detail,
        code=code,
        title="Service Unavailable",
        headers={"Retry-After": str(_RETRY_AFTER_S)},
    )


@router.post(
    "/{robot_id}/nc-programs/compensate",
    response_model=NcCompensateOut,
    openapi_extra=_PROGRAM_BODY,
    responses={
        409: {"description": "the model is not ready"},
        413: {
            **PROBLEM_RESPONSES[413],
            "description": "program over the byte, line or marked-line cap",
        },
        503: {
            **PROBLEM_RESPONSES[503],
            "description": "NC-program pool busy, or the program over its time budget",
        },
    },
)
async def compensate_program(
    robot_id: PathId,
    request: Request,
    who: HmiDep,
    decimals: Annotated[int, Query(ge=0, le=9, description="text/plain only")] = 3,
    angle_decimals: Annotated[int | None, Query(ge=0, le=9, description="text/plain only")] = None,
) -> Any:
    """Rewrite the lines marked ``H10=<id>`` (or ``; PCS``) with compensated coordinates.

    Body: the program as ``text/plain`` (charset from the header, default UTF-8) or JSON
    ``{"program": ..., "decimals": 3}``. Every byte outside the rewritten words is kept; each
    marked line has a report entry (a refused point keeps its text and names the code; a
    construct the rewriter cannot resolve exactly is ``unresolved_construct`` with
    ``construct`` naming it). 422 with a code when no model can answer at all
    (``no_active_model``). Caps (413 naming ``body.program``): bytes, lines, marked lines;
    a block with more words than an 840D block can hold is 422. Programs run in a small pool
    of their own with a time budget: 503 with Retry-After when it is full
    (``nc_pool_busy``) or the program is over budget (``time_budget_exceeded``).
    """
    ctype, _, params = request.headers.get("content-type", "").partition(";")
    ctype = ctype.strip().lower()
    if ctype not in ("application/json", "text/plain"):
        raise ProblemError(
            415, f"content type {ctype or '(none)'!r}: send text/plain or application/json"
        )
    raw = await request.body()
    cap = MAX_PROGRAM_BYTES * (_JSON_OVERHEAD if ctype == "application/json" else 1)
    if len(raw) > cap:
        raise _too_large(f"body has {len(raw)} bytes; the program may have {MAX_PROGRAM_BYTES}")
    state = request.app.state
    deadline = time.monotonic() + NC_TIME_BUDGET_S

    def job() -> NcCompensateOut:
        # decoding and validating a body of megabytes is work too: here, not on the event loop
        body = _decoded(ctype, params, raw, decimals, angle_decimals)
        return _compensate_program(state, who, robot_id, body, deadline)

    fut = _NC_POOL.submit(job)
    if fut is None:
        return _busy(
            f"{NC_WORKERS + NC_QUEUE} NC programs are being compensated or waiting; retry later",
            "nc_pool_busy",
        )
    try:
        # a margin over the budget: the work stops itself at its next check and says where
        return await asyncio.wait_for(asyncio.wrap_future(fut), NC_TIME_BUDGET_S + 5.0)
    except NcBudgetError as exc:
        return _busy(_over_budget(exc.where), "time_budget_exceeded")
    except TimeoutError:
        return _busy(_over_budget("still running"), "time_budget_exceeded")


def _decoded(
    ctype: str, params: str, raw: bytes, decimals: int, angle_decimals: int | None
) -> NcCompensateRequest:
    """The request from its body: JSON, or text/plain in the header's charset (UTF-8)."""
    if ctype == "application/json":
        body = _validated_program(raw)
    else:
        charset = "utf-8"
        for p in params.split(";"):
            k, _, v = p.partition("=")
            if k.strip().lower() == "charset" and v.strip():
                charset = v.strip().strip('"')
        try:
            text = raw.decode(charset)
        except (LookupError, UnicodeDecodeError, ValueError) as exc:
            raise invalid(["body"], f"program is not {charset} text: {exc}") from None
        body = NcCompensateRequest(program=text, decimals=decimals, angle_decimals=angle_decimals)
    _check_text(body.program)
    return body


def _over_budget(where: str) -> str:
    return (
        f"the program took longer than its time budget of {NC_TIME_BUDGET_S:g} s ({where}); "
        "nothing was stored; retry later or split the program"
    )


def _too_large(detail: str) -> ProblemError:
    return ProblemError(
        413,
        f"body.program: {detail}",
        code="program_too_large",
        errors=[{"loc": ["body", "program"], "msg": detail}],
    )


def _check_text(text: str) -> None:
    """Text JSON can carry back: no lone surrogates (a JSON escape or a codec such as
    unicode_escape can make them; the answer could not be encoded)."""
    if text.isascii():
        return
    try:
        text.encode("utf-8")
    except UnicodeEncodeError as exc:
        raise invalid(
            ["body", "program"], f"character {exc.start} is a lone surrogate, not text"
        ) from None


def _validated_program(raw: bytes) -> NcCompensateRequest:
    try:
        payload: Any = json.loads(raw)
    except (ValueError, UnicodeDecodeError) as exc:
        raise invalid(["body"], f"not JSON: {exc}") from None
    except RecursionError:
        raise invalid(["body"], "not JSON this service reads: nested too deeply") from None
    try:
        return NcCompensateRequest.model_validate(payload)
    except RecursionError:
        raise invalid(["body"], "nested too deeply") from None
    except ValidationError as exc:
        raise problem_from_validation(exc.errors(include_url=False), ["body"]) from None


def _limit_problem(exc: NcLimitError) -> ProblemError:
    """A program over a cap of the parser: 413 (too large) or 422 (a block no 840D takes)."""
    msg = exc.detail
    err: dict[str, Any] = {"loc": ["body", "program"], "msg": msg, "limit": exc.limit}
    if exc.line_no is not None:
        err["line"] = exc.line_no
    return ProblemError(exc.status, f"body.program: {msg}", code=exc.code, errors=[err])


def _compensate_program(
    state: Any, who: Principal, robot_id: int, body: NcCompensateRequest, deadline: float
) -> NcCompensateOut:
    """The program compensated by the engine (which audits it) in an NC-pool thread, with a
    database session of its own."""
    engine: CompensationEngine = state.compensation
    with state.sessionmaker() as db:
        try:
            res = engine.compensate_program(
                db,
                robot_id,
                body.program,
                decimals=body.decimals,
                angle_decimals=body.angle_decimals,
                base_T_wcs=None if body.base_T_wcs is None else body.base_T_wcs.as_list(),
                model_id=body.model_id,
                deadline=deadline,
                who=who.name,
                role=who.role,
            )
        except NcLimitError as exc:
            raise _limit_problem(exc) from None
    return NcCompensateOut(
        program=res.program,
        marked=len(res.lines),
        rewritten=res.rewritten,
        refused=res.refused,
        model_id=res.model_id,
        lines=[NcLineOut(**ln.__dict__) for ln in res.lines],
    )
