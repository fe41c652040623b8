"""Compensation models: queue training, read, activate, predict."""

from __future__ import annotations

import threading
import time
from collections import OrderedDict
from collections.abc import Callable
from typing import Any

import numpy as np
from sqlalchemy import func, select
from sqlalchemy.dialects.postgresql import Insert as PostgresqlInsert
from sqlalchemy.dialects.postgresql import insert as postgresql_insert
from sqlalchemy.dialects.sqlite import Insert as SqliteInsert
from sqlalchemy.dialects.sqlite import insert as sqlite_insert
from sqlalchemy.exc import DBAPIError
from sqlalchemy.exc import TimeoutError as SQLAlchemyTimeoutError
from sqlalchemy.orm import Session

from app.compensation.base import Compensator, ModelParamError
from app.compensation.orientation import ORIENTATION_PARAM
from app.compensation.registry import create_model, load_model
from app.db.base import utcnow
from app.db.models import (
    ActivationHistory,
    ActiveModel,
    Campaign,
    ErrorModelRow,
    Measurement,
    Region,
    Robot,
)
from app.errors import ProblemError, invalid, not_found
from app.kinematics import poses
from app.schemas.models import ActiveModelOut, ModelCreate, ModelOut
from app.services import robots as robot_service
from app.services.campaigns import campaign_arrays
from app.services.kinematics import tcp_positions
from app.services.training import trained_with


def queue_model(*, db: Session, body: ModelCreate, created_by: str | None) -> ErrorModelRow:
    robot = db.get(Robot, body.robot_id)
    if robot is None:
        raise invalid(["body", "robot_id"], f"robot {body.robot_id} does not exist")
    try:
        model = create_model(body.kind, body.params)
    except ModelParamError as exc:
        loc: list[str | int] = (
            ["body", "kind"] if exc.field == "kind" else ["body", "params", exc.field]
        )
        raise invalid(loc, exc.reason) from None
    campaigns = []
    for i, cid in enumerate(dict.fromkeys(body.campaign_ids)):
        c = db.get(Campaign, cid)
        if c is None or c.robot_id != robot.id:
            raise invalid(
                ["body", "campaign_ids", i], f"campaign {cid} does not exist for robot {robot.id}"
            )
        if c.point_count == 0:
            raise invalid(["body", "campaign_ids", i], f"campaign {cid} has no measurements")
        campaigns.append(c)
    per_region = model.needs_regions  # regional: a route and a tool per region
    if per_region:
        no_region = [i for i, c in enumerate(campaigns) if c.region_id is None]
        if no_region:
            raise invalid(
                ["body", "campaign_ids", no_region[0]],
                f"campaign {campaigns[no_region[0]].id} samples no region; a "
                "regional model needs each campaign's region_id",
            )
        by_region: dict[int, set] = {}
        for c in campaigns:
            if c.region_id is not None:  # every one (checked above)
                by_region.setdefault(c.region_id, set()).add(tuple(c.tool))
        mixed = [r for r, t in by_region.items() if len(t) > 1]
        if mixed:
            raise invalid(
                ["body", "campaign_ids"],
                f"region {mixed[0]}: its campaigns were measured with different tools",
            )
    tools = {tuple(c.tool) for c in campaigns}
    if not per_region and len(tools) > 1:
        raise invalid(
            ["body", "campaign_ids"],
            "the campaigns were measured with different tools; a global model describes one "
            "tool's TCP (train per tool, or use regional-kriging)",
        )
    params = _orientation_choice(db, body, campaigns)
    try:
        model = create_model(body.kind, params)
    except ModelParamError as exc:  # pragma: no cover - validated above with the same params
        raise invalid(["body", "params", exc.field], exc.reason) from None
    n = sum(c.point_count for c in campaigns)
    if not per_region and n < model.min_samples():
        raise invalid(
            ["body", "campaign_ids"],
            f"{n} points; a {body.kind} model needs at least {model.min_samples()}",
        )
    row = ErrorModelRow(
        robot_id=robot.id,
        kind=body.kind,
        campaign_ids=[c.id for c in campaigns],
        params={**model.params, ORIENTATION_PARAM: bool(params[ORIENTATION_PARAM])},
        status="queued",
        correction_limit_mm=body.correction_limit_mm,
        trained_with=trained_with(db, [c.id for c in campaigns]),
        created_by=created_by,
    )
    db.add(row)
    db.flush()
    return row


def campaign_has_orientation(db: Session, campaign: Campaign) -> bool:
    """True when every point of ``campaign`` carries a measured orientation (6-DoF data)."""
    n = db.scalar(
        select(func.count(Measurement.id))
        .where(Measurement.campaign_id == campaign.id)
        .where(Measurement.orient_error_x.is_not(None))
    )
    return campaign.point_count > 0 and int(n or 0) == campaign.point_count


def _orientation_choice(
    db: Session, body: ModelCreate, campaigns: list[Campaign]
) -> dict[str, Any]:
    """``body.params`` with ``orientation`` decided: as asked (422 naming
    ``params.orientation`` when a campaign lacks orientations), else true exactly when every
    campaign carries orientations."""
    params = dict(body.params or {})
    have = [campaign_has_orientation(db, c) for c in campaigns]
    asked = params.get(ORIENTATION_PARAM)
    if asked is True:
        if not all(have):
            i = have.index(False)
            raise invalid(
                ["body", "params", ORIENTATION_PARAM],
                f"a 6-DoF model needs orientations: campaign {campaigns[i].id} has points "
                "without a measured orientation",
            )
    elif asked is None:
        params[ORIENTATION_PARAM] = bool(have) and all(have)
    return params


def get_model_row(*, db: Session, model_id: int) -> ErrorModelRow:
    row = db.get(ErrorModelRow, model_id)
    if row is None:
        raise not_found("model", model_id)
    return row


def list_models(*, db: Session, robot_id: int | None) -> list[ErrorModelRow]:
    q = select(ErrorModelRow).order_by(ErrorModelRow.id)
    if robot_id is not None:
        q = q.where(ErrorModelRow.robot_id == robot_id)
    return list(db.scalars(q))


def staleness(*, db: Session, row: ErrorModelRow) -> list[str]:
    """Reasons the model no longer matches the robot's calibration (docs/design.md: frozen)."""
    reasons = []
    current = robot_service.current_base_frame(db=db, robot_id=row.robot_id)
    for c in (row.trained_with or {}).get("campaigns", []):
        rid = c.get("tool_region_id")
        if rid is not None:
            region = db.get(Region, rid)
            tool = robot_service.current_tool(region) if region is not None else None
            if tool is not None and list(tool.WR_T_TDR) != list(c["tool"]):
                reasons.append(
                    f"campaign {c['campaign_id']} was measured with an earlier tool of region "
                    f"{rid}; the region's tool has been re-calibrated"
                )
        bf = c.get("base_frame_id")
        if bf is not None and current is not None and current.id != bf:
            reasons.append(
                f"campaign {c['campaign_id']} used base frame {bf}; the robot's current base "
                f"frame is {current.id}"
            )
    return reasons


def active_row(*, db: Session, robot_id: int) -> ActiveModel | None:
    return db.get(ActiveModel, robot_id)


def model_out(*, db: Session, row: ErrorModelRow) -> ModelOut:
    act = active_row(db=db, robot_id=row.robot_id)
    return ModelOut(
        id=row.id,
        robot_id=row.robot_id,
        kind=row.kind,
        campaign_ids=row.campaign_ids,
        params=row.params,
        status=row.status,
        progress_pct=round(100.0 * float(row.progress or 0.0), 1),
        error=row.error,
        metrics=row.metrics,
        diagnostics=row.diagnostics,
        correction_limit_mm=row.correction_limit_mm,
        orientation=bool((row.params or {}).get(ORIENTATION_PARAM, False)),
        orientation_limit_deg=((row.diagnostics or {}).get("orientation") or {}).get(
            "orientation_limit_deg"
        ),
        training_seconds=row.training_seconds,
        n_points=row.n_points,
        artifact_sha256=row.artifact_sha256,
        stale=staleness(db=db, row=row) if row.status == "ready" else [],
        active=act is not None and act.model_id == row.id,
        created_by=row.created_by,
        created_at=row.created_at,
        started_at=row.started_at,
        finished_at=row.finished_at,
    )


def activate(
    *, db: Session, row: ErrorModelRow, who: str | None, action: str = "activate"
) -> ActiveModel:
    """Make ``row`` its robot's active model (409 not ready or stale) and record the change
    in the activation history (``action``: ``activate`` or ``rollback``)."""
    if row.status != "ready":
        raise ProblemError(409, f"model {row.id} is {row.status}, not ready", code="not_ready")
    stale = staleness(db=db, row=row)
    if stale:
        raise ProblemError(409, f"model {row.id} is stale: {'; '.join(stale)}", code="stale_model")
    before = db.get(ActiveModel, row.robot_id, populate_existing=True)
    previous = None if before is None else before.model_id  # _set_active refreshes ``before``
    act = _set_active(db=db, row=row, who=who)
    if previous == row.id:  # already active: no change to record
        return act
    db.add(
        ActivationHistory(
            robot_id=row.robot_id,
            model_id=row.id,
            previous_model_id=previous,
            action=action,
            by=who,
        )
    )
    db.flush()
    return act


def previous_model_id(*, db: Session, robot_id: int) -> int | None:
    """The model that was active before the current one (None: no earlier activation, or
    the current activation is not in the history)."""
    act = active_row(db=db, robot_id=robot_id)
    if act is None:
        return None
    last = db.scalar(
        select(ActivationHistory)
        .where(ActivationHistory.robot_id == robot_id)
        .order_by(ActivationHistory.id.desc())
        .limit(1)
    )
    if last is None or last.model_id != act.model_id:
        return None
    return last.previous_model_id


def rollback(*, db: Session, robot_id: int, who: str | None) -> ActiveModel:
    """Make the previously active model active again (one step: a second rollback undoes
    the first). 404 unknown robot; 409 ``no_previous_model`` when nothing was active before,
    409 not ready or stale as for activate; recorded as ``rollback`` in the history."""
    robot_service.get_robot(db=db, robot_id=robot_id)
    act = active_row(db=db, robot_id=robot_id)
    if act is None:
        raise ProblemError(404, f"robot {robot_id} has no active model", code="no_active_model")
    prev = previous_model_id(db=db, robot_id=robot_id)
    if prev is None:
        raise ProblemError(
            409,
            f"robot {robot_id}: no model was active before model {act.model_id}",
            code="no_previous_model",
        )
    return activate(db=db, row=get_model_row(db=db, model_id=prev), who=who, action="rollback")


def activation_history(
    *, db: Session, robot_id: int | None = None, model_id: int | None = None, limit: int = 100
) -> list[ActivationHistory]:
    """Newest first: a robot's activation changes, or those that involve one model."""
    q = select(ActivationHistory).order_by(ActivationHistory.id.desc()).limit(limit)
    if robot_id is not None:
        q = q.where(ActivationHistory.robot_id == robot_id)
    if model_id is not None:
        q = q.where(
            (ActivationHistory.model_id == model_id)
            | (ActivationHistory.previous_model_id == model_id)
        )
    return list(db.scalars(q))


def _set_active(*, db: Session, row: ErrorModelRow, who: str | None) -> ActiveModel:
    dialect = db.get_bind().dialect.name
    if dialect in UPSERTS:
        # one atomic statement: concurrent activations of one robot's models serialise in
        # the database (the last one wins) instead of racing to insert the same key
        stmt = UPSERTS[dialect](ActiveModel).values(
            robot_id=row.robot_id, model_id=row.id, activated_by=who, activated_at=utcnow()
        )
        stmt = stmt.on_conflict_do_update(
            index_elements=[ActiveModel.robot_id],
            set_={c: stmt.excluded[c] for c in ("model_id", "activated_by", "activated_at")},
        )
        db.execute(stmt)
        act = db.get(ActiveModel, row.robot_id, populate_existing=True)
        assert act is not None
        return act
    act = db.get(ActiveModel, row.robot_id, with_for_update=True)
    if act is None:
        act = ActiveModel(robot_id=row.robot_id, model_id=row.id, activated_by=who)
        db.add(act)
    else:
        act.model_id, act.activated_by, act.activated_at = row.id, who, utcnow()
    db.flush()
    return act


UPSERTS: dict[str, Callable[[type[ActiveModel]], PostgresqlInsert | SqliteInsert]] = {
    "postgresql": postgresql_insert,
    "sqlite": sqlite_insert,
}


def active_out(*, db: Session, robot_id: int) -> ActiveModelOut:
    robot_service.get_robot(db=db, robot_id=robot_id)
    act = active_row(db=db, robot_id=robot_id)
    if act is None:
        raise ProblemError(404, f"robot {robot_id} has no active model", code="no_active_model")
    row = get_model_row(db=db, model_id=act.model_id)
    return ActiveModelOut(
        robot_id=robot_id,
        model_id=act.model_id,
        activated_by=act.activated_by,
        activated_at=act.activated_at,
        previous_model_id=previous_model_id(db=db, robot_id=robot_id),
        model=model_out(db=db, row=row),
    )


class ModelCache:
    """Loaded models by id (artifacts are immutable, so entries never go stale) and each
    robot's active model id, re-read at most every ``active_ttl_s`` so an activation on
    another replica is picked up within that time; likewise each robot's 840D settings
    (``keep_settings``), which a PUT on another replica may change."""

    def __init__(self, max_models: int = 32, active_ttl_s: float = 0.5) -> None:
        self.max_models = max_models
        self.active_ttl_s = active_ttl_s
        self._models: OrderedDict[int, Compensator] = OrderedDict()
        self._active: dict[int, tuple[int | None, float]] = {}
        self._settings: dict[int, tuple[Any, float]] = {}
        self._lock = threading.Lock()

    def model(self, row: ErrorModelRow) -> Compensator:
        with self._lock:
            m = self._models.get(row.id)
            if m is not None:
                self._models.move_to_end(row.id)
                return m
        assert row.artifact is not None
        m = load_model(row.artifact)
        with self._lock:
            self._models[row.id] = m
            while len(self._models) > self.max_models:
                self._models.popitem(last=False)
        return m

    def forget_active(self, robot_id: int) -> None:
        """This process activated a model: do not wait for the TTL."""
        with self._lock:
            self._active.pop(robot_id, None)

    def fresh_active_id(self, robot_id: int) -> tuple[bool, int | None]:
        """(True, id) when ``robot_id``'s active model id (None: no active model) was read
        less than ``active_ttl_s`` ago, so :meth:`active_model_id` would answer it without
        the database; (False, None) otherwise. Touches no database (event loop safe)."""
        hit = self._active.get(robot_id)  # one dict read: atomic, no lock needed
        if hit is not None and time.monotonic() - hit[1] < self.active_ttl_s:
            return True, hit[0]
        return False, None

    def active_model_id(self, db: Session, robot_id: int) -> int | None:
        now = time.monotonic()
        with self._lock:
            hit = self._active.get(robot_id)
        if hit is not None and now - hit[1] < self.active_ttl_s:
            return hit[0]
        try:
            act = db.get(ActiveModel, robot_id)
        except (DBAPIError, SQLAlchemyTimeoutError):
            # database down: keep answering with the last activation seen (no replica can
            # activate another model while it is down)
            if hit is None:
                raise
            return hit[0]
        mid = act.model_id if act else None
        with self._lock:
            self._active[robot_id] = (mid, now)
        return mid

    def keep_settings(self, robot_id: int, settings: Any) -> None:
        """The robot's 840D settings as just read from (or written to) the database."""
        self._settings[robot_id] = (settings, time.monotonic())  # one dict write: atomic

    def fresh_settings(self, robot_id: int) -> Any | None:
        """The kept settings while younger than ``active_ttl_s``, else None (read them from
        the database). Touches no database (event loop safe)."""
        hit = self._settings.get(robot_id)
        if hit is not None and time.monotonic() - hit[1] < self.active_ttl_s:
            return hit[0]
        return None

    def last_settings(self, robot_id: int) -> Any | None:
        """The kept settings whatever their age: the fallback while the database is down."""
        hit = self._settings.get(robot_id)
        return None if hit is None else hit[0]


def loaded_model(
    *, db: Session, cache: ModelCache, model_id: int
) -> tuple[ErrorModelRow, Compensator]:
    row = get_model_row(db=db, model_id=model_id)
    if row.status != "ready":
        raise ProblemError(409, f"model {model_id} is {row.status}, not ready", code="not_ready")
    return row, cache.model(row)


def predict(
    *,
    db: Session,
    cache: ModelCache,
    model_id: int,
    joints: list[list[float]] | None,
    campaign_id: int | None,
    region: str | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Predicted errors (and extrapolation flags) at recorded configurations.

    A model with one route per region answers each configuration by the route of the given
    region (``region`` by name with ``joints``, or the campaign's sampled region); a model with
    one route answers everywhere."""
    row, model = loaded_model(db=db, cache=cache, model_id=model_id)
    robot = robot_service.get_robot(db=db, robot_id=row.robot_id)
    routes = model.routes()
    index = 0
    if campaign_id is not None:
        c = db.get(Campaign, campaign_id)
        if c is None or c.robot_id != row.robot_id:
            raise invalid(
                ["body", "campaign_id"],
                f"campaign {campaign_id} does not exist for robot {row.robot_id}",
            )
        if len(routes) > 1:
            ids = [r.region_id for r in routes]
            if c.region_id not in ids:
                raise invalid(
                    ["body", "campaign_id"],
                    f"campaign {campaign_id} samples no region of model {model_id}",
                )
            index = ids.index(c.region_id)
        data = campaign_arrays(db=db, campaign_id=campaign_id)
        q, nominal = data["joints"], data["nominal"]
    else:
        q = np.asarray(joints, dtype=float)
        if len(routes) > 1:
            names = [r.region for r in routes]
            if region not in names:
                raise invalid(["body", "region"], f"give the region of the joints: one of {names}")
            index = names.index(region)
        tool_T = routes[index].tool_T
        if tool_T is not None:
            tool = poses.matrix_to_pose(tool_T).tolist()
        else:
            tool = (
                row.trained_with["campaigns"][0]["tool"] if row.trained_with else robot.default_tool
            )
        nominal = tcp_positions(robot, q, tool)
    if len(q) == 0:
        return np.zeros((0, 3)), np.zeros(0, dtype=bool)
    sub = routes[index].model
    errors = sub.predict(q, nominal)
    far = sub.extrapolation_distance(q, nominal) > sub.extrapolation_threshold
    return errors, far
