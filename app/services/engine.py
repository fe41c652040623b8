"""The compensation engine: the one service object every compensation answer goes through.

``/compensate``, ``/compensate/batch``, the 840D R-parameter exchange (the HMI route and the
OPC UA bridge's in-process compute) and the NC-program rewrite all call it, so one set of
guards holds on every path:

- **what answers**: the robot's active model (or an explicitly named one), prepared once into
  a solver plan (:class:`app.compensation.solver.Plan`) and kept; robots and ready model
  artifacts never change, so a kept plan is what the database would give. The active-model id,
  the model's staleness and the robot's 840D settings are re-read at most every
  ``ModelCache.active_ttl_s`` (an activation, a re-calibration or a settings PUT on any replica
  is seen within that time);
- **the outage fallback**: while the database is unreachable, the last plan and settings this
  process kept answer (nothing can change them while it is down);
- **the guards**: an hmi key may only name the active model (403 otherwise); an explicitly
  named stale model is refused (``stale_model``); a stale active model is flagged on the JSON
  answers (``warnings``) and refused where the answer has no room for a warning (the R block
  and the NC rewrite); the solver's configuration, extrapolation and limit guards;
- **the audit record** of every answer and refusal.

The pure solver (:mod:`app.compensation.solver`) does the numerics; routes parse, call the
engine and shape the answer.
"""

from __future__ import annotations

import hashlib
import threading
import time
from collections import OrderedDict
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any, TypeVar

import anyio.to_thread
import numpy as np
from sqlalchemy import inspect as sa_inspect
from sqlalchemy.exc import DBAPIError
from sqlalchemy.exc import TimeoutError as SQLAlchemyTimeoutError
from sqlalchemy.orm import Session, sessionmaker

from app.compensation import solver
from app.compensation.hints import NO_HINT, Hint
from app.compensation.solver import Plan, RefusalError
from app.compensation.uncertainty import Tolerance
from app.db.models import ErrorModelRow, Robot
from app.errors import ProblemError
from app.kinematics import poses
from app.pcs.nc import NcBudgetError, NcLimitError, check_deadline
from app.services import compensation_settings
from app.services import pcs as pcs_service
from app.services import robots as robot_service
from app.services.audit.batch import DETAIL_MAX_POSES, BatchAudit, drill_norms
from app.services.kinematics import kinematic_model
from app.services.models import ModelCache, loaded_model, staleness
from app.services.pcs_settings import PcsSettings, settings_of

_DB_DOWN = (DBAPIError, SQLAlchemyTimeoutError)
T = TypeVar("T")

AUDIT_COMPENSATE = "compensate"
AUDIT_BATCH = "compensate/batch"


def problem(refusal: RefusalError) -> ProblemError:
    """The 422 problem+json of a solver refusal (its stable ``code``)."""
    return ProblemError(422, refusal.detail, code=refusal.code, title="Compensation refused")


def snapshot(row: Robot | ErrorModelRow) -> SimpleNamespace:
    """A plain copy of an ORM row's column values. A kept preparation outlives the session
    that loaded it, and a commit in a later request would expire (and detach) the row."""
    mapper = sa_inspect(row).mapper
    return SimpleNamespace(**{a.key: getattr(row, a.key) for a in mapper.column_attrs})


@dataclass(eq=False)
class Prepared:
    """One (robot, model) ready to answer: the rows' values, the solver plan and what the
    database said about the model's staleness (``checked_at``: monotonic seconds)."""

    robot: SimpleNamespace
    row: SimpleNamespace
    plan: Plan
    stale: tuple[str, ...] = ()
    checked_at: float = field(default_factory=time.monotonic)
    tolerance: Tolerance = field(default_factory=Tolerance)
    """The robot's ``tolerance_mm`` compensation settings, re-read with the staleness."""

    @property
    def model_id(self) -> int:
        return int(self.row.id)

    def warnings(self) -> list[str]:
        return [f"model {self.model_id} is stale: {r}" for r in self.stale]


@dataclass(frozen=True)
class CompensationRequest:
    """One compensation request: desired pose ``[x, y, z, a, b, c]`` (mm, deg, base frame,
    default tool), the model (None: active) and the caller's configuration."""

    pose: Sequence[float]
    model_id: int | None = None
    hint: Hint = NO_HINT
    uncertainty: bool = False
    """Add ``predicted_error_std`` and ``bound_95_mm`` (always when a tolerance applies)."""
    tolerance_mm: float | None = None
    """The request's tolerance (mm): tightens the robot's/region's setting, never widens it."""

    def tolerance(self, prep: Prepared) -> Tolerance | None:
        """The effective tolerances of this request with ``prep``'s settings (None: none)."""
        t = prep.tolerance
        if self.tolerance_mm is None and not t.is_set:
            return None
        return Tolerance(t.robot_mm, t.regions_mm, self.tolerance_mm)


class CompensationEngine:
    """Kept plans, settings and the audit around the pure solver (module doc)."""

    def __init__(
        self,
        sessions: sessionmaker[Session],
        audit: Any,
        *,
        cache: ModelCache | None = None,
        max_plans: int = 64,
    ) -> None:
        self.sessions = sessions
        self.audit = audit
        self.cache = cache or ModelCache()
        self.kernels_warm = False
        """Set once the compiled kernels are loaded; until then answers run off the loop."""
        self._plans: OrderedDict[tuple[int, int], Prepared] = OrderedDict()
        self._last: dict[tuple[int, int | None], Prepared] = {}
        """Last good preparation per (robot, requested model or None): the outage fallback."""
        self._max_plans = max_plans
        self._lock = threading.Lock()

    # ------------------------------------------------------------------ preparation

    def kept(self, robot_id: int, model_id: int | None) -> Prepared | None:
        """What :meth:`prepare` would return without asking the database, or None when it
        would have to ask (event-loop safe): the kept preparation while the active-model id
        (for ``model_id`` None) and the staleness check are younger than the TTL."""
        ttl = self.cache.active_ttl_s
        if model_id is None:
            fresh, active = self.cache.fresh_active_id(robot_id)
            if not fresh or active is None:
                return None
            model_id = active
        prep = self._plans.get((robot_id, model_id))  # one dict read: atomic
        if prep is None or time.monotonic() - prep.checked_at >= ttl:
            return None
        return prep

    def stale_active(self) -> list[tuple[int, int, tuple[str, ...]]]:
        """``(robot_id, model_id, reasons)`` of each active model this process last prepared
        (for a request naming no model) and found stale, by robot: what /health flags."""
        last = list(self._last.items())  # a copy: requests may add entries meanwhile
        return sorted(
            (robot_id, prep.model_id, prep.stale)
            for (robot_id, model_id), prep in last
            if model_id is None and prep.stale
        )

    def prepare(
        self, db: Session, robot_id: int, model_id: int | None, *, role: str | None = None
    ) -> Prepared:
        """The preparation answering (robot, model); raises ProblemError (404 robot, 409 model
        not ready, 403 an hmi key naming a model that is not active, 422 no_active_model,
        stale_model for an explicitly named stale model, another robot's model). While the
        database is unreachable: the last good one for the same request."""
        key = (robot_id, model_id)
        try:
            prep = self._prepare(db, robot_id, model_id, role)
        except _DB_DOWN:
            last = self._last.get(key)
            if last is None:
                raise
            return last
        self._last[key] = prep
        return prep

    def _prepare(
        self, db: Session, robot_id: int, model_id: int | None, role: str | None
    ) -> Prepared:
        active = self.cache.active_model_id(db, robot_id)
        named = model_id is not None  # an explicit id pins that model: stale is refused
        if model_id is None:
            if active is None:
                robot_service.get_robot(db=db, robot_id=robot_id)  # 404 first
                raise ProblemError(
                    422,
                    f"robot {robot_id} has no active model",
                    code="no_active_model",
                    title="Compensation refused",
                )
            model_id = active
        elif role == "hmi" and model_id != active:
            raise ProblemError(
                403,
                f"an hmi key may compensate with the active model only (model {model_id} is "
                f"not active for robot {robot_id})",
            )
        key = (robot_id, int(model_id))
        prep = self._plans.get(key)
        if prep is None:
            prep = self._build(db, robot_id, int(model_id))
        else:
            prep = Prepared(prep.robot, prep.row, prep.plan)  # re-checked below
        row = db.get(ErrorModelRow, prep.model_id)
        prep.stale = tuple(staleness(db=db, row=row)) if row is not None else ()
        prep.tolerance = compensation_settings.tolerance_of(db, robot_id)
        prep.checked_at = time.monotonic()
        if prep.stale and named:
            raise ProblemError(
                422,
                f"model {model_id} is stale: {'; '.join(prep.stale)}",
                code="stale_model",
                title="Compensation refused",
            )
        with self._lock:
            self._plans.pop(key, None)
            self._plans[key] = prep
            while len(self._plans) > self._max_plans:
                self._plans.popitem(last=False)
        return prep

    def _build(self, db: Session, robot_id: int, model_id: int) -> Prepared:
        robot = robot_service.get_robot(db=db, robot_id=robot_id)
        row, model = loaded_model(db=db, cache=self.cache, model_id=model_id)
        if row.robot_id != robot.id:
            raise ProblemError(
                422,
                f"model {model_id} belongs to robot {row.robot_id}",
                errors=[{"loc": ["body", "model_id"], "msg": "other robot"}],
            )
        tools = (row.trained_with or {}).get("campaigns", [])
        plan = Plan.build(
            kin=kinematic_model(robot),
            T0=poses.pose_to_matrix(robot.default_tool),
            model=model,
            campaign_tool_T=poses.pose_to_matrix(tools[0]["tool"] if tools else robot.default_tool),
            model_id=int(row.id),
            correction_limit_mm=row.correction_limit_mm,
        )
        return Prepared(snapshot(robot), snapshot(row), plan)

    def settings_changed(self, robot_id: int) -> None:
        """The robot's compensation settings were PUT on this replica: its kept preparations
        re-read them on their next use (other replicas within the TTL)."""
        for key, prep in list(self._plans.items()):
            if key[0] == robot_id:
                prep.checked_at = -float("inf")

    def _in_session(self, fn: Callable[[Session], T]) -> T:
        with self.sessions() as db:
            return fn(db)

    def prepare_in_thread(
        self, robot_id: int, model_id: int | None, *, role: str | None = None
    ) -> Prepared:
        """:meth:`prepare` with a session of its own (worker thread: it queries)."""
        try:
            return self._in_session(lambda db: self.prepare(db, robot_id, model_id, role=role))
        except _DB_DOWN:
            last = self._last.get((robot_id, model_id))
            if last is None:
                raise
            return last

    # ------------------------------------------------------------------ single and batch

    def solve(self, prep: Prepared, req: CompensationRequest) -> dict[str, Any]:
        """The solver's answer for one request with ``prep``, or ProblemError (422 code)."""
        try:
            out = solver.solve_one(
                prep.plan,
                req.pose,
                req.hint,
                uncertainty=req.uncertainty,
                tolerance=req.tolerance(prep),
            )
        except RefusalError as exc:
            raise problem(exc) from None
        if prep.stale:
            out["warnings"] = prep.warnings()
        return out

    def compensate(
        self,
        db: Session | None,
        robot_id: int,
        req: CompensationRequest,
        *,
        who: str | None,
        role: str | None,
    ) -> dict[str, Any]:
        """One request answered and audited (any thread; ``db`` None: a session of its own)."""
        try:
            prep = (
                self.prepare(db, robot_id, req.model_id, role=role)
                if db is not None
                else self.prepare_in_thread(robot_id, req.model_id, role=role)
            )
            out = self.solve(prep, req)
        except ProblemError as exc:
            self._audit_refusal(robot_id, req, exc, who)
            raise
        self._audit_answer(robot_id, req, out, who)
        return out

    async def compensate_async(
        self, robot_id: int, req: CompensationRequest, *, who: str | None, role: str | None
    ) -> dict[str, Any]:
        """:meth:`compensate` for an async route: on the event loop when the plan is kept and
        the kernels are loaded (the answer is ~0.1 ms of GIL-bound numerics, cheaper than a
        thread hop), else in a worker thread (it may query the database or wait for the
        kernels to compile)."""
        prep = self.kept(robot_id, req.model_id)
        if prep is None or not self.kernels_warm:
            return await anyio.to_thread.run_sync(
                lambda: self.compensate(None, robot_id, req, who=who, role=role)
            )
        if role == "hmi" and req.model_id is not None and req.model_id != self._active(robot_id):
            return await anyio.to_thread.run_sync(
                lambda: self.compensate(None, robot_id, req, who=who, role=role)
            )
        try:
            out = self.solve(prep, req)
        except ProblemError as exc:
            self._audit_refusal(robot_id, req, exc, who)
            raise
        self._audit_answer(robot_id, req, out, who)
        return out

    def _active(self, robot_id: int) -> int | None:
        fresh, active = self.cache.fresh_active_id(robot_id)
        return active if fresh else None

    def compensate_batch(
        self,
        db: Session,
        robot_id: int,
        items: Sequence[tuple[Sequence[float], Hint]],
        *,
        model_id: int | None,
        who: str | None,
        role: str | None,
        audit: bool = True,
        uncertainty: bool = False,
        tolerance_mm: float | None = None,
    ) -> tuple[Prepared, list[dict[str, Any] | ProblemError]]:
        """Many requests with one model: per item the answer or its ProblemError, in order
        (an error preparing the model raises it for the whole batch); audited once, by
        :meth:`audit_batch` (``audit=False``: the caller calls it, with the bodies)."""
        prep = self.prepare(db, robot_id, model_id, role=role)
        tol = CompensationRequest((), tolerance_mm=tolerance_mm).tolerance(prep)
        answers = solver.solve_batch(
            prep.plan,
            [p for p, _ in items],
            [h for _, h in items],
            uncertainty=uncertainty,
            tolerance=tol,
        )
        warnings = prep.warnings()
        out: list[dict[str, Any] | ProblemError] = []
        for a in answers:
            if isinstance(a, RefusalError):
                out.append(problem(a))
            else:
                if warnings:
                    a["warnings"] = warnings
                out.append(a)
        if audit:
            self.audit_batch(robot_id, prep, out, model_id=model_id, who=who)
        return prep, out

    def audit_batch(
        self,
        robot_id: int,
        prep: Prepared,
        out: Sequence[dict[str, Any] | ProblemError],
        *,
        model_id: int | None,
        who: str | None,
        request_body: bytes | None = None,
        response_body: bytes | None = None,
    ) -> BatchAudit:
        """The batch's audit entry: a bounded summary (app.services.audit.batch: counts by
        code, run-length outcomes, the SHA-256 of the bodies as received and sent; the
        answers themselves for a short batch); ``items`` is what a rate limit charges."""
        results = [
            {"index": i, "error": {"status": a.status, "code": a.code, "detail": a.detail}}
            if isinstance(a, ProblemError)
            else {"index": i, "result": a}
            for i, a in enumerate(out[: DETAIL_MAX_POSES + 1])
        ]
        return self.audit.record_batch(
            robot_id=robot_id,
            api_key_name=who,
            codes=[(a.code or "error") if isinstance(a, ProblemError) else None for a in out],
            model_id=prep.model_id,
            requested_model_id=model_id,
            request_body=request_body,
            response_body=response_body,
            results=results,
            norms=drill_norms([a for a in out if not isinstance(a, ProblemError)]),
            route=AUDIT_BATCH,
        )

    # ------------------------------------------------------------------ 840D

    def _solve_strict(self, prep: Prepared, req: CompensationRequest) -> dict[str, Any]:
        """:meth:`solve` for answers without room for a warning (R block, NC rewrite): a
        stale model is refused."""
        if prep.stale:
            raise ProblemError(
                422,
                f"model {prep.model_id} is stale: {'; '.join(prep.stale)}",
                code="stale_model",
                title="Compensation refused",
            )
        return self.solve(prep, req)

    def settings(self, db: Session, robot_id: int) -> PcsSettings:
        """The robot's 840D settings, read and kept (404 for an unknown robot)."""
        st = settings_of(robot_service.get_robot(db=db, robot_id=robot_id))
        self.cache.keep_settings(robot_id, st)
        return st

    def exchange(
        self,
        robot_id: int,
        block: Mapping[Any, Any] | Sequence[Any],
        *,
        who: str | None,
        source: str = "hmi",
        layout: Any | None = None,
    ) -> pcs_service.ExchangeResult:
        """One 840D R block answered and audited (any thread): from the kept settings and
        plan when fresh, else with a session of its own; through a database outage from the
        last ones kept. Raises only for an unknown robot (404) or unreadable settings."""
        st = self.cache.fresh_settings(robot_id)
        prep = None if st is None else self.kept(robot_id, None)
        if st is None or prep is None:
            try:
                with self.sessions() as db:
                    st = self.settings(db, robot_id)
                    return self._exchange(robot_id, st, block, who, source, layout, db=db)
            except _DB_DOWN:
                st = self.cache.last_settings(robot_id)
                prep = self._last.get((robot_id, None))
                if st is None or prep is None:
                    raise
        kept = prep
        return self._exchange(robot_id, st, block, who, source, layout, prepared=lambda: kept)

    async def exchange_async(
        self, robot_id: int, block: Mapping[Any, Any] | Sequence[Any], *, who: str | None
    ) -> pcs_service.ExchangeResult:
        """:meth:`exchange` for the HMI route: on the event loop when the settings and the
        active model's plan are kept and fresh, else in a worker thread."""
        fast = (
            self.kernels_warm
            and self.cache.fresh_settings(robot_id) is not None
            and self.kept(robot_id, None) is not None
        )
        if fast:
            return self.exchange(robot_id, block, who=who)
        return await anyio.to_thread.run_sync(lambda: self.exchange(robot_id, block, who=who))

    def _exchange(
        self,
        robot_id: int,
        st: PcsSettings,
        block: Mapping[Any, Any] | Sequence[Any],
        who: str | None,
        source: str,
        layout: Any | None,
        *,
        db: Session | None = None,
        prepared: Callable[[], Prepared] | None = None,
    ) -> pcs_service.ExchangeResult:
        def prep_of() -> Prepared:
            if prepared is not None:
                return prepared()
            assert db is not None
            return self.prepare(db, robot_id, None)

        def answer(prep: Prepared, pose: Sequence[float], hint: Hint) -> dict[str, Any]:
            # the R block carries the bound (one more R value): always computed here
            return self._solve_strict(prep, CompensationRequest(pose, None, hint, True))

        res = pcs_service.exchange_block(
            st, layout or st.layout, pcs_service.clean_block(block), prep_of, answer
        )
        pcs_service.audit_exchange(
            self.audit, robot_id, st, layout or st.layout, block, res, who, source
        )
        return res

    def compensate_program(
        self,
        db: Session,
        robot_id: int,
        text: str,
        *,
        decimals: int = 3,
        angle_decimals: int | None = None,
        base_T_wcs: Sequence[float] | None = None,
        model_id: int | None = None,
        deadline: float | None = None,
        who: str | None,
        role: str | None,
    ) -> pcs_service.ProgramResult:
        """A marked NC program rewritten (:func:`app.services.pcs.compensate_program`), each
        marked line answered through the engine in the configuration the program sets, and
        audited (the program by size and digest, each marked line's outcome). A program over
        the parser's caps (:class:`app.pcs.nc.NcLimitError`) or past ``deadline``
        (:class:`app.pcs.nc.NcBudgetError`) is audited as refused and the error raised."""
        st = self.settings(db, robot_id)
        summary = {
            "bytes": len(text),
            "sha256": hashlib.sha256(text.encode("utf-8", "surrogatepass")).hexdigest(),
            "decimals": decimals,
            "model_id": model_id,
        }

        def prep_of() -> Prepared:
            return self.prepare(db, robot_id, model_id, role=role)

        def answer(prep: Prepared, pose: Sequence[float], hint: Hint) -> dict[str, Any]:
            return self._solve_strict(prep, CompensationRequest(pose, model_id, hint))

        def refused(status: int, code: str | None, detail: str) -> None:
            self.audit.record(
                robot_id=robot_id,
                model_id=model_id,
                api_key_name=who,
                route=pcs_service.AUDIT_PROGRAM,
                outcome="refused",
                code=code,
                request=summary,
                response={"status": status, "detail": detail},
            )

        try:
            check_deadline(deadline, "waiting for the NC-program pool")
            res = pcs_service.compensate_program(
                st,
                text,
                prep_of,
                answer,
                decimals=decimals,
                angle_decimals=angle_decimals,
                base_T_wcs=base_T_wcs,
                deadline=deadline,
            )
        except ProblemError as exc:
            refused(exc.status, exc.code, exc.detail)
            raise
        except NcLimitError as exc:
            refused(exc.status, exc.code, exc.detail)
            raise
        except NcBudgetError as exc:
            refused(503, "time_budget_exceeded", str(exc))
            raise
        if res.lines:
            self.audit.record(
                robot_id=robot_id,
                model_id=res.model_id,
                api_key_name=who,
                route=pcs_service.AUDIT_PROGRAM,
                outcome="ok" if res.refused == 0 else "partial",
                code=None,
                request=summary,
                response=pcs_service.json_safe(
                    {
                        "rewritten": res.rewritten,
                        "refused": res.refused,
                        "lines": [
                            {
                                "line": ln.line,
                                "id": ln.point_id,
                                "status": ln.status,
                                "refusal": ln.refusal,
                                "construct": ln.construct,
                                "correction": ln.correction,
                            }
                            for ln in res.lines
                        ],
                    }
                ),
            )
        return res

    # ------------------------------------------------------------------ audit

    def _audit_answer(
        self, robot_id: int, req: CompensationRequest, out: dict[str, Any], who: str | None
    ) -> None:
        self.audit.record(
            robot_id=robot_id,
            model_id=out["model_id"],
            api_key_name=who,
            route=AUDIT_COMPENSATE,
            outcome="ok",
            code=None,
            request=_request_json(req),
            response=out,
        )

    def _audit_refusal(
        self, robot_id: int, req: CompensationRequest, exc: ProblemError, who: str | None
    ) -> None:
        self.audit.record(
            robot_id=robot_id,
            model_id=req.model_id,
            api_key_name=who,
            route=AUDIT_COMPENSATE,
            outcome="refused",
            code=exc.code,
            request=_request_json(req),
            response={"status": exc.status, "detail": exc.detail},
        )


def _request_json(req: CompensationRequest) -> dict[str, Any]:
    out: dict[str, Any] = {"pose": dict(zip("xyzabc", (float(v) for v in req.pose), strict=True))}
    if req.model_id is not None:
        out["model_id"] = req.model_id
    h = req.hint
    if h.joints is not None:
        out["joints_hint"] = [float(v) for v in np.asarray(h.joints, dtype=float)]
    if h.status is not None:
        out["status"] = h.status
    if h.turn is not None:
        out["turn"] = h.turn
    if req.uncertainty:
        out["uncertainty"] = True
    if req.tolerance_mm is not None:
        out["tolerance_mm"] = req.tolerance_mm
    return out
