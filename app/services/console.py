"""What the /ui console pages show: plain dicts and schema objects from the stored data.

One function per page (overview, robot, campaign, model, jobs); the router renders them with
the templates in app/templates. Outliers on the campaign page follow a robust rule
(:func:`outlier_flags`).
"""

from __future__ import annotations

import datetime as dt
from typing import Any, Literal, TypedDict

import numpy as np
from numpy.typing import NDArray
from sqlalchemy import select
from sqlalchemy.orm import Session

from app.analysis.iso9283 import campaign_figures
from app.analysis.report import model_report
from app.db.base import utcnow
from app.db.models import (
    AnalysisJob,
    AuditEntry,
    Campaign,
    ErrorModelRow,
    KinematicCalibration,
    Measurement,
    Region,
)
from app.schemas.robots import RegionOut
from app.services import campaigns as campaign_service
from app.services import models as model_service
from app.services import robots as robot_service
from app.services.analysis import job_out
from app.services.campaigns import campaign_arrays, get_campaign
from app.services.models import get_model_row

MAD_Z = 3.5
"""Outlier threshold on the modified z-score 0.6745 (|e| - median) / MAD (Iglewicz and
Hoaglin 1993): robust to the outliers themselves, unlike mean + k std."""
IMPLAUSIBLE_MM = 50.0
"""A positioning error above this is a measurement or set-up fault (wrong frame, wrong tool,
a target swapped), not robot error: flagged whatever the robust rule says."""
DEFAULT_TOLERANCE_MM = 0.5
"""Tolerance the point table colours against unless the page is given one (``?tol=``)."""
PAGE_SIZE = 50
SORT_KEYS = ("seq", "norm", "ex", "ey", "ez", "label")


def console_overview(*, db: Session) -> dict[str, Any]:
    """What the /ui console shows: robots with regions and tools, campaigns with point counts
    and error statistics, models with status and metrics, analysis jobs (plain dicts)."""
    robots = []
    for robot in robot_service.list_robots(db=db):
        bf = robot_service.current_base_frame(db=db, robot_id=robot.id)
        robots.append(
            {
                "robot": robot_service.robot_out(db=db, robot=robot),
                "base_frame_method": bf.method if bf else None,
                "regions": [
                    {
                        "out": robot_service.region_out(r),
                        "tool_calibrations": len(r.tools),
                    }
                    for r in robot_service.list_regions(db=db, robot=robot)
                ],
            }
        )
    campaigns = [
        campaign_service.campaign_out(db=db, campaign=c, with_stats=True)
        for c in campaign_service.list_campaigns(db=db, robot_id=None)
    ]
    models = [
        model_service.model_out(db=db, row=r)
        for r in model_service.list_models(db=db, robot_id=None)
    ]
    jobs = [
        job_out(r)
        for r in db.scalars(select(AnalysisJob).order_by(AnalysisJob.id.desc()).limit(50))
    ]
    return {"robots": robots, "campaigns": campaigns, "models": models, "jobs": jobs}


def activate_from_console(*, db: Session, model_id: int, who: str | None) -> ErrorModelRow:
    """The console's activate button: the same checks as POST /models/{id}/activate."""
    row = get_model_row(db=db, model_id=model_id)
    model_service.activate(db=db, row=row, who=who)
    return row


# ---------------------------------------------------------------- robot page


class _RegionView(TypedDict):
    """A region of the robot page: its answer and its tools, newest first."""

    out: RegionOut
    tools: list[dict[str, Any]]


def robot_page(*, db: Session, robot_id: int) -> dict[str, Any]:
    """A robot with its regions (and tool history), base frames, campaigns, models, active
    model and activation trail (404 unknown robot)."""
    robot = robot_service.get_robot(db=db, robot_id=robot_id)
    bf = robot_service.current_base_frame(db=db, robot_id=robot.id)
    regions: list[_RegionView] = [
        {
            "out": robot_service.region_out(r),
            "tools": [
                {"id": t.id, "method": t.method, "pose": t.WR_T_TDR, "at": t.created_at}
                for t in sorted(r.tools, key=lambda t: t.id, reverse=True)
            ],
        }
        for r in robot_service.list_regions(db=db, robot=robot)
    ]
    campaigns = [
        campaign_service.campaign_out(db=db, campaign=c, with_stats=True)
        for c in campaign_service.list_campaigns(db=db, robot_id=robot.id)
    ]
    models = [
        model_service.model_out(db=db, row=r)
        for r in model_service.list_models(db=db, robot_id=robot.id)
    ]
    act = model_service.active_row(db=db, robot_id=robot.id)
    return {
        "robot": robot_service.robot_out(db=db, robot=robot),
        "base_frame_method": bf.method if bf else None,
        "regions": regions,
        "region_names": {g["out"].id: g["out"].name for g in regions},
        "campaigns": campaigns,
        "models": models,
        "active": act,
        "previous_model_id": model_service.previous_model_id(db=db, robot_id=robot.id),
        "history": model_service.activation_history(db=db, robot_id=robot.id, limit=20),
    }


# ---------------------------------------------------------------- campaign page


def outlier_flags(norms_mm: NDArray[np.float64], z: float = MAD_Z) -> NDArray[np.bool_]:
    """Points whose |e| is an outlier by the modified z-score 0.6745 (x - median) / MAD > z
    (one-sided: large errors only), or above IMPLAUSIBLE_MM. With MAD = 0 (at least half the
    points share one value) only values away from the median are flagged."""
    x = np.asarray(norms_mm, dtype=float)
    if x.size == 0:
        return np.zeros(0, dtype=bool)
    med = float(np.median(x))
    mad = float(np.median(np.abs(x - med)))
    robust = x > med if mad == 0 else 0.6745 * (x - med) / mad > z
    return robust | (x > IMPLAUSIBLE_MM)


def tolerance_class(norm_mm: float, tolerance_mm: float) -> Literal["ok", "warn", "bad"]:
    """Colour of a point: within the tolerance, within twice it, beyond."""
    if norm_mm <= tolerance_mm:
        return "ok"
    return "warn" if norm_mm <= 2 * tolerance_mm else "bad"


def campaign_page(
    *,
    db: Session,
    campaign_id: int,
    sort: str = "seq",
    descending: bool = False,
    page: int = 1,
    tolerance_mm: float = DEFAULT_TOLERANCE_MM,
) -> dict[str, Any]:
    """The campaign, its point table (sorted, paged, coloured against ``tolerance_mm``,
    outliers flagged), counts per colour, ISO 9283 figures and the models trained on it."""
    campaign = get_campaign(db=db, campaign_id=campaign_id)
    rows = list(
        db.execute(
            select(
                Measurement.seq,
                Measurement.label,
                Measurement.j1,
                Measurement.j2,
                Measurement.j3,
                Measurement.j4,
                Measurement.j5,
                Measurement.j6,
                Measurement.error_x,
                Measurement.error_y,
                Measurement.error_z,
            )
            .where(Measurement.campaign_id == campaign.id)
            .order_by(Measurement.seq)
        )
    )
    e = np.asarray([r[8:11] for r in rows], dtype=float).reshape(-1, 3)
    norms = np.linalg.norm(e, axis=1)
    flags = outlier_flags(norms)
    points = [
        {
            "seq": r.seq,
            "label": r.label or "",
            "joints": list(r[2:8]),
            "error": list(r[8:11]),
            "norm": float(norms[i]),
            "outlier": bool(flags[i]),
            "implausible": bool(norms[i] > IMPLAUSIBLE_MM),
            "cls": tolerance_class(float(norms[i]), tolerance_mm),
        }
        for i, r in enumerate(rows)
    ]
    key = {"seq": "seq", "norm": "norm", "label": "label"}.get(sort)
    axis = {"ex": 0, "ey": 1, "ez": 2}.get(sort)
    if key is not None:
        points.sort(key=lambda p: p[key], reverse=descending)
    elif axis is not None:
        points.sort(key=lambda p: p["error"][axis], reverse=descending)
    pages = max(1, -(-len(points) // PAGE_SIZE))
    page = min(max(page, 1), pages)
    data = campaign_arrays(db=db, campaign_id=campaign.id)
    region = db.get(Region, campaign.region_id) if campaign.region_id else None
    models = [
        model_service.model_out(db=db, row=r)
        for r in model_service.list_models(db=db, robot_id=campaign.robot_id)
        if campaign.id in (r.campaign_ids or [])
    ]
    return {
        "campaign": campaign_service.campaign_out(db=db, campaign=campaign, with_stats=True),
        "robot_name": robot_service.get_robot(db=db, robot_id=campaign.robot_id).name,
        "region_name": region.name if region else None,
        "points": points[(page - 1) * PAGE_SIZE : page * PAGE_SIZE],
        "n_points": len(points),
        "page": page,
        "pages": pages,
        "sort": sort if sort in SORT_KEYS else "seq",
        "descending": descending,
        "tolerance_mm": tolerance_mm,
        "counts": {c: sum(p["cls"] == c for p in points) for c in ("ok", "warn", "bad")},
        "outliers": int(flags.sum()),
        "implausible": int((norms > IMPLAUSIBLE_MM).sum()),
        "iso9283": campaign_figures(data["joints"], data["measured"], data["nominal"]),
        "models": models,
    }


def campaign_report(*, db: Session, campaign_id: int) -> dict[str, Any]:
    """The campaign's points as a report without compensation (for the error-vector map and
    the histogram of |e|)."""
    campaign = get_campaign(db=db, campaign_id=campaign_id)
    data = campaign_arrays(db=db, campaign_id=campaign.id)
    return model_report(
        nominal_xyz_mm=data["nominal"],
        uncompensated_mm=data["error"],
        title=f"Campaign {campaign.id} ({campaign.name})",
        columns_are="campaigns",
    )


# ---------------------------------------------------------------- model page


def _find(tree: Any, words: tuple[str, ...], path: str = "") -> list[tuple[str, Any]]:
    """(path, value) of every key of a nested diagnostics dict that contains one of
    ``words`` and holds a number or a list of numbers (length scales, coverage: their place
    differs between model kinds)."""
    out: list[tuple[str, Any]] = []
    if isinstance(tree, dict):
        for k, v in tree.items():
            here = f"{path}.{k}" if path else str(k)
            numeric = isinstance(v, int | float) or (
                isinstance(v, list) and bool(v) and all(isinstance(x, int | float) for x in v)
            )
            if numeric and any(w in str(k).lower() for w in words):
                out.append((here, v))
            else:
                out.extend(_find(v, words, here))
    elif isinstance(tree, list):
        for i, v in enumerate(tree[:12]):
            out.extend(_find(v, words, f"{path}[{i}]"))
    return out


def model_page(*, db: Session, model_id: int) -> dict[str, Any]:
    """A model with CV metrics, chosen inputs, length scales, coverage (when the model reports
    it), what is active on its robot now, its activation trail and recent audit entries."""
    row = get_model_row(db=db, model_id=model_id)
    out = model_service.model_out(db=db, row=row)
    diag = row.diagnostics or {}
    metrics = row.metrics or {}
    act = model_service.active_row(db=db, robot_id=row.robot_id)
    audit = list(
        db.scalars(
            select(AuditEntry)
            .where(AuditEntry.model_id == row.id)
            .order_by(AuditEntry.id.desc())
            .limit(20)
        )
    )
    campaigns = [db.get(Campaign, cid) for cid in row.campaign_ids]
    return {
        "model": out,
        "robot_name": robot_service.get_robot(db=db, robot_id=row.robot_id).name,
        "campaigns": [c for c in campaigns if c is not None],
        "cv": metrics.get("cv") or {},
        "input": diag.get("input") or diag.get("input_space"),
        "input_selection": diag.get("input_selection"),
        "length_scales": _find(diag, ("len_scale", "length_scale"))[:24],
        "coverage": _find({"metrics": metrics, "diagnostics": diag}, ("coverage",))[:12],
        "active_model_id": act.model_id if act else None,
        "active_by": act.activated_by if act else None,
        "active_at": act.activated_at if act else None,
        "previous_model_id": model_service.previous_model_id(db=db, robot_id=row.robot_id),
        "history": model_service.activation_history(db=db, model_id=row.id, limit=20),
        "audit": audit,
    }


# ---------------------------------------------------------------- jobs page


def _elapsed_s(started: dt.datetime | None, finished: dt.datetime | None) -> float | None:
    if started is None:
        return None
    end = finished or utcnow()
    if started.tzinfo is None:
        started = started.replace(tzinfo=dt.UTC)
    if end.tzinfo is None:
        end = end.replace(tzinfo=dt.UTC)
    return max((end - started).total_seconds(), 0.0)


def jobs_page(*, db: Session, limit: int = 30) -> dict[str, Any]:
    """Training runs, analysis jobs and kinematic calibrations, newest first, with percent
    done and elapsed time; ``busy`` tells the page whether to keep polling."""
    jobs: list[dict[str, Any]] = []
    for m in db.scalars(select(ErrorModelRow).order_by(ErrorModelRow.id.desc()).limit(limit)):
        jobs.append(
            {
                "what": "training",
                "id": m.id,
                "href": f"/ui/models/{m.id}",
                "title": f"model {m.id} ({m.kind})",
                "robot_id": m.robot_id,
                "status": m.status,
                "pct": 100.0 * float(m.progress or 0.0),
                "elapsed_s": _elapsed_s(m.started_at, m.finished_at),
                "error": m.error,
                "at": m.created_at,
            }
        )
    for j in db.scalars(select(AnalysisJob).order_by(AnalysisJob.id.desc()).limit(limit)):
        jobs.append(
            {
                "what": j.kind,
                "id": j.id,
                "href": f"/ui/analysis/jobs/{j.id}.png" if j.png is not None else None,
                "title": f"analysis job {j.id}",
                "robot_id": j.robot_id,
                "status": j.status,
                "pct": 100.0 * float(j.progress or 0.0),
                "elapsed_s": _elapsed_s(j.created_at, j.finished_at),
                "error": j.error,
                "at": j.created_at,
            }
        )
    for k in db.scalars(
        select(KinematicCalibration).order_by(KinematicCalibration.id.desc()).limit(limit)
    ):
        done = k.status in ("ready", "failed")
        jobs.append(
            {
                "what": "kinematic calibration",
                "id": k.id,
                "href": None,
                "title": f"calibration {k.id}",
                "robot_id": k.robot_id,
                "status": k.status,
                "pct": 100.0 if k.status == "ready" else (None if not done else 0.0),
                "elapsed_s": _elapsed_s(
                    getattr(k, "started_at", None) or k.created_at, k.finished_at
                ),
                "error": k.error,
                "at": k.created_at,
            }
        )
    jobs.sort(key=lambda j: j["at"], reverse=True)
    return {"jobs": jobs, "busy": any(j["status"] in ("queued", "running") for j in jobs)}
