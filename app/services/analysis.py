"""Analyses around the stored data: campaign semivariograms, the TCP-uncertainty study (a job
in ``analysis_jobs``) and model accuracy reports (JSON, one PNG, one HTML page).

The numerics and figures are :mod:`app.analysis`; this module reads the database, calls them
and maps their failures to problem responses.

Model reports recompute the k-fold cross-validation in process (the residual array is not
stored, only its summary in ``metrics.cv``): the same folds (k and seed of the stored run) on
the model's campaigns, so on unchanged campaigns the recomputed mean equals the stored one.
Reports are cached per (model, campaign sizes, last audit entry), since models are immutable.
"""

from __future__ import annotations

import logging
import threading
from collections import OrderedDict
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray
from sqlalchemy import select
from sqlalchemy.orm import Session

from app.analysis import plots
from app.analysis.report import UNCOMPENSATED, model_report, report_html, report_pngs
from app.analysis.semivariogram import SemivariogramResult, campaign_semivariogram
from app.analysis.tcp_uncertainty import tcp_uncertainty_png, tcp_uncertainty_study
from app.compensation.crossval import CVResult, cross_validate, cross_validate_model
from app.compensation.kriging import KrigingModel
from app.compensation.regional import RegionalKrigingModel
from app.compensation.registry import create_model
from app.db.models import (
    ActiveModel,
    AnalysisJob,
    AuditEntry,
    Campaign,
    ErrorModelRow,
    Robot,
)
from app.errors import ProblemError, invalid, not_found
from app.kinematics import poses
from app.schemas.analysis import AnalysisJobOut, TcpUncertaintyRequest
from app.services.campaigns import campaign_arrays, get_campaign
from app.services.job_rows import mark_row_crashed, run_row_job
from app.services.models import get_model_row
from app.services.robots import kinematics_of
from app.services.training import CV_FOLDS, model_context, regional_inputs, training_data

log = logging.getLogger("robopcs.analysis")

TCP_UNCERTAINTY = "tcp-uncertainty"
CV_DRILL_ROW = "Expected after compensation (CV residual)"
MAX_AUDIT_ENTRIES = 20_000
"""Newest audit entries of a model a report reads (a drill run is a few hundred poses)."""


# ---------------------------------------------------------------- semivariogram


def semivariogram(
    *, db: Session, campaign_id: int, axis: str, bins: int
) -> tuple[Campaign, SemivariogramResult]:
    """The campaign's error semivariogram over joint distance (404 unknown campaign, 409 when
    its points cannot make one: fewer than 2, or all at the same configuration)."""
    campaign = get_campaign(db=db, campaign_id=campaign_id)
    data = campaign_arrays(db=db, campaign_id=campaign_id)
    n = len(data["joints"])
    if n < 2:
        raise ProblemError(
            409, f"campaign {campaign_id} has {n} point(s); a semivariogram needs at least 2"
        )
    if not np.ptp(data["joints"], axis=0).any():
        raise ProblemError(
            409, f"campaign {campaign_id}: every point has the same joints (no joint distances)"
        )
    try:
        result = campaign_semivariogram(data["joints"], data["error"], axis, bins)  # type: ignore[arg-type]
    except ValueError as exc:
        raise ProblemError(409, f"campaign {campaign_id}: {exc}") from None
    return campaign, result


def semivariogram_title(campaign: Campaign, axis: str) -> str:
    what = "error vector" if axis == "norm" else f"e_{axis}"
    name = campaign.name if len(campaign.name) <= 24 else campaign.name[:23] + "…"
    return f"Campaign {campaign.id} ({name}): semivariogram of {what}"


# ---------------------------------------------------------------- TCP-uncertainty job


def queue_tcp_uncertainty(
    *, db: Session, body: TcpUncertaintyRequest, created_by: str | None
) -> AnalysisJob:
    """Validate and insert a queued job (the router submits it to the job runner)."""
    robot = db.get(Robot, body.robot_id)
    if robot is None:
        raise invalid(["body", "robot_id"], f"robot {body.robot_id} does not exist")
    if body.joint_ranges_deg is not None:
        for k, ((lo, hi), (lim_lo, lim_hi)) in enumerate(
            zip(body.joint_ranges_deg, robot.joint_limits, strict=True)
        ):
            if not lo < hi:
                raise invalid(["body", "joint_ranges_deg", k], f"need min < max, got [{lo}, {hi}]")
            if lo < lim_lo or hi > lim_hi:
                raise invalid(
                    ["body", "joint_ranges_deg", k],
                    f"[{lo}, {hi}] leaves axis {k + 1}'s limits [{lim_lo}, {lim_hi}]",
                )
    row = AnalysisJob(
        kind=TCP_UNCERTAINTY,
        robot_id=robot.id,
        params=body.model_dump(mode="json"),
        status="queued",
        progress=0.0,
        created_by=created_by,
    )
    db.add(row)
    db.flush()
    return row


def tcp_uncertainty_result(
    robot: Robot, params: dict[str, Any], progress: Callable[[float], None] | None = None
) -> tuple[dict[str, Any], bytes]:
    """Run the study of ``params`` (a TcpUncertaintyRequest dump) on ``robot``'s DH and default
    tool; returns (result dict, PNG grid). ``progress(fraction)`` as the levels complete."""
    res = tcp_uncertainty_study(
        kinematics_of(robot),
        poses.pose_to_matrix(robot.default_tool),
        n=int(params["n"]),
        joint_error_deg=float(params["joint_error_deg"]),
        tcp_errors_mm=[float(e) for e in params["tcp_errors_mm"]],
        tcp_rotation_error_deg=float(params["tcp_rotation_error_deg"]),
        seed=int(params["seed"]),
        joint_errors=params["joint_errors"],
        joint_ranges_deg=params.get("joint_ranges_deg"),
        progress=progress,
    )
    return res.to_dict(), tcp_uncertainty_png(res)


STUDY_SHARE = 0.9
"""Fraction of the progress bar the simulation takes; the PNG grid is the rest."""


def _tcp_uncertainty_work(db: Session, row: AnalysisJob) -> None:
    def progress(fraction: float) -> None:
        row.progress = STUDY_SHARE * min(max(float(fraction), 0.0), 1.0)
        db.commit()

    robot = db.get(Robot, row.robot_id)
    if robot is None:
        raise ValueError(f"robot {row.robot_id} no longer exists")
    result, png = tcp_uncertainty_result(robot, dict(row.params), progress)
    row.result, row.png, row.progress = result, png, 1.0


def run_tcp_uncertainty(database_url: str, job_id: int) -> str:
    """Worker entry point (own connection): run job ``job_id``, storing progress as it goes,
    then the numbers and the PNG; returns the final status."""
    return run_row_job(database_url, AnalysisJob, job_id, _tcp_uncertainty_work)


def mark_crashed(database_url: str, job_id: int, reason: str) -> None:
    """Record a job whose worker died (the broker runner finds it by this name)."""
    mark_row_crashed(database_url, AnalysisJob, job_id, reason)


def get_job(*, db: Session, job_id: int) -> AnalysisJob:
    row = db.get(AnalysisJob, job_id)
    if row is None:
        raise not_found("analysis job", job_id)
    return row


def job_png(row: AnalysisJob) -> bytes:
    if row.png is None:
        raise ProblemError(
            409, f"analysis job {row.id} is {row.status}: no figure yet", code="not_ready"
        )
    return bytes(row.png)


def job_out(row: AnalysisJob) -> AnalysisJobOut:
    params = dict(row.params or {})
    return AnalysisJobOut(
        id=row.id,
        kind=row.kind,
        robot_id=row.robot_id,
        params=params,
        joint_errors=params.get("joint_errors"),
        status=row.status,
        progress_pct=round(100.0 * float(row.progress or 0.0), 3),
        error=row.error,
        result=row.result,
        has_png=row.png is not None,
        created_by=row.created_by,
        created_at=row.created_at,
        finished_at=row.finished_at,
    )


# ---------------------------------------------------------------- model reports


def _norm_stats(norms: NDArray[np.float64]) -> dict[str, float | int] | None:
    if norms.size == 0:
        return None
    return {
        "n": int(norms.size),
        "mean_mm": float(norms.mean()),
        "min_mm": float(norms.min()),
        "max_mm": float(norms.max()),
        "rms_mm": float(np.sqrt(np.mean(norms**2))),
    }


def _cv_settings(row: ErrorModelRow) -> tuple[int, int]:
    cv = (row.metrics or {}).get("cv") or {}
    return int(cv.get("k", CV_FOLDS)), int(cv.get("seed", 0))


def _report_inputs(db: Session, row: ErrorModelRow) -> dict[str, Any]:
    """Per-point arrays of the model's training campaigns and their held-out CV errors.

    Regional models: one column per region, CV within each region (as trained). Other models:
    one column per campaign, CV over the pooled campaigns (as trained).
    """
    k, seed = _cv_settings(row)
    notes: list[str] = []
    if row.kind == RegionalKrigingModel.kind:
        specs, data = regional_inputs(db, list(row.campaign_ids))
        kparams = RegionalKrigingModel(row.params).params["kriging"]
        parts = []
        for i, spec in enumerate(specs):
            q, p, e = (np.asarray(a, dtype=float) for a in data[i])
            if len(e) < 2:
                notes.append(f"region {spec.name}: {len(e)} point(s), no cross-validation")
                continue
            cv = cross_validate_model(
                lambda: KrigingModel(kparams), q, p, e, k=min(k, len(e)), seed=seed
            )
            parts.append((spec.name, p, e, cv))
        if not parts:
            raise ProblemError(409, f"model {row.id}: no region has enough points for a report")
        labels = np.concatenate([np.full(len(p), name, dtype=object) for name, p, _, _ in parts])
        return {
            "nominal": np.concatenate([p for _, p, _, _ in parts]),
            "errors": np.concatenate([e for _, _, e, _ in parts]),
            "predicted": np.concatenate([cv.predicted_mm for *_, cv in parts]),
            "residuals": np.concatenate([cv.residuals_mm for *_, cv in parts]),
            "labels": labels,
            "order": [name for name, *_ in parts],
            "columns_are": "regions",
            "cv_source": f"recomputed in process: {k}-fold (seed {seed}) within each region, "
            "kriging as trained",
            "notes": notes,
        }
    data = training_data(db, list(row.campaign_ids))
    n = len(data["joints"])
    if n < 2:
        raise ProblemError(409, f"model {row.id}: its campaigns hold {n} point(s)")
    campaigns = [db.get(Campaign, cid) for cid in row.campaign_ids]
    kinematics, regions = model_context(db, row, create_model(row.kind, row.params), data)
    cv: CVResult = cross_validate(
        row.kind,
        row.params,
        data["joints"],
        data["nominal"],
        data["error"],
        k=min(k, n),
        seed=seed,
        kinematics=kinematics,
        sample_regions=regions,
    )
    labels = np.concatenate(
        [
            np.full(c.point_count if c else 0, f"campaign {cid}", dtype=object)
            for cid, c in zip(row.campaign_ids, campaigns, strict=True)
        ]
    )
    if len(labels) != n:  # point_count out of step with the rows: label by the rows
        labels = np.concatenate(
            [
                np.full(len(campaign_arrays(db=db, campaign_id=cid)["joints"]), f"campaign {cid}")
                for cid in row.campaign_ids
            ]
        ).astype(object)
    return {
        "nominal": data["nominal"],
        "errors": data["error"],
        "predicted": cv.predicted_mm,
        "residuals": cv.residuals_mm,
        "labels": labels,
        "order": list(dict.fromkeys(labels.tolist())),
        "columns_are": "campaigns",
        "cv_source": f"recomputed in process: {min(k, n)}-fold (seed {seed}) over the pooled "
        "campaigns, as trained",
        "notes": notes,
    }


def _audit_entries(db: Session, model_id: int) -> list[AuditEntry]:
    q = (
        select(AuditEntry)
        .where(AuditEntry.model_id == model_id)
        .where(AuditEntry.route.in_(("compensate", "compensate/batch")))
        .order_by(AuditEntry.id.desc())
        .limit(MAX_AUDIT_ENTRIES)
    )
    return list(reversed(list(db.scalars(q))))


def _desired_position(answer: dict[str, Any]) -> NDArray[np.float64]:
    """p = c - correction, c the commanded position before Step 5's tool change
    (command = T . tool_change, so T = command . tool_change^-1)."""
    command = poses.pose_to_matrix([answer["pose"][k] for k in "xyzabc"])
    change = answer.get("tool_change")
    if change:
        command = command @ poses.invert(poses.pose_to_matrix([change[k] for k in "xyzabc"]))
    return command[:3, 3] - np.asarray(answer["correction"], dtype=float)


def drill_run(
    entries: list[AuditEntry], cv_cells: dict[str, dict[str, Any] | None]
) -> dict[str, Any] | None:
    """Summary of a model's /compensate answers: per region (or ``all``) the error the model
    predicted for the uncompensated robot at each answered pose, the correction applied, and
    the CV residual expected after compensation; refusals by code. None without answers."""
    if not entries:
        return None
    desired, predicted, correction, shift, labels = [], [], [], [], []
    refused: dict[str, int] = {}

    def answered(a: dict[str, Any], p: NDArray[np.float64] | None = None) -> None:
        predicted.append(a["predicted_error"])
        correction.append(a["correction"])
        p = _desired_position(a) if p is None else p
        desired.append(p)
        shift.append(np.array([a["pose"][k] for k in "xyz"], dtype=float) - p)
        labels.append(a.get("region") or "all")

    for entry in entries:
        if entry.route == "compensate":
            if entry.outcome == "ok":
                pose = entry.request.get("pose", {})
                answered(entry.response, np.array([pose.get(k, 0.0) for k in "xyz"], dtype=float))
            else:
                code = entry.code or "error"
                refused[code] = refused.get(code, 0) + 1
            continue
        for item in entry.response.get("results", []):
            if item.get("result") is not None:
                answered(item["result"])
            else:
                code = (item.get("error") or {}).get("code") or "error"
                refused[code] = refused.get(code, 0) + 1
    columns = list(dict.fromkeys(labels))
    if columns != ["all"]:
        columns.append("all")
    lab = np.asarray(labels, dtype=object)
    pred_n = np.linalg.norm(np.asarray(predicted, dtype=float).reshape(-1, 3), axis=1)
    corr_n = np.linalg.norm(np.asarray(correction, dtype=float).reshape(-1, 3), axis=1)
    shift_n = np.linalg.norm(np.asarray(shift, dtype=float).reshape(-1, 3), axis=1)

    def cells(v: NDArray[np.float64]) -> list[dict[str, float | int] | None]:
        return [_norm_stats(v if c == "all" else v[lab == c]) for c in columns]

    return {
        "audit_entries": len(entries),
        "first_at": entries[0].at.isoformat(),
        "last_at": entries[-1].at.isoformat(),
        "answered": len(labels),
        "refused": dict(sorted(refused.items())),
        "columns": columns,
        "rows": [
            {"what": "Predicted error e(q) at the model's TCP", "cells": cells(pred_n)},
            {"what": "Position correction c - p", "cells": cells(corr_n)},
            {
                "what": "Command shift |command - desired| (with the Step 5 tool change)",
                "cells": cells(shift_n),
            },
            {"what": CV_DRILL_ROW, "cells": [cv_cells.get(c) for c in columns]},
        ],
        "desired_xyz_mm": np.asarray(desired, dtype=float).reshape(-1, 3)[:2000].tolist(),
        "note": "The audit log holds what the service answered, not where the drill landed: "
        "'before' is what the service corrected at each answered pose (the model's predicted "
        "error, and the whole command shift including a region's tool change), 'after' the "
        "cross-validated residual expected of the model. Measure the drilled holes (a "
        "verification campaign) for the real after-compensation error.",
    }


_cache: OrderedDict[tuple, dict[str, Any]] = OrderedDict()
_cache_lock = threading.Lock()
_CACHE_SIZE = 8


def _cache_key(db: Session, row: ErrorModelRow) -> tuple:
    sizes = tuple(
        (c.id, c.point_count)
        for c in db.scalars(select(Campaign).where(Campaign.id.in_(list(row.campaign_ids))))
    )
    last = db.scalar(
        select(AuditEntry.id)
        .where(AuditEntry.model_id == row.id)
        .order_by(AuditEntry.id.desc())
        .limit(1)
    )
    act = db.get(ActiveModel, row.robot_id)
    return (row.id, sizes, last, act.model_id if act else None)


def model_report_data(*, db: Session, model_id: int) -> dict[str, Any]:
    """The model's report as a JSON-able dict (see :class:`app.schemas.analysis.ModelReportOut`);
    404 unknown model, 409 not ready."""
    row = get_model_row(db=db, model_id=model_id)
    if row.status != "ready":
        raise ProblemError(409, f"model {model_id} is {row.status}, not ready", code="not_ready")
    key = _cache_key(db, row)
    with _cache_lock:
        hit = _cache.get(key)
        if hit is not None:
            _cache.move_to_end(key)
            return hit
    inp = _report_inputs(db, row)
    n = len(inp["errors"])
    notes = list(inp["notes"])
    if row.n_points is not None and row.n_points != n:
        notes.append(
            f"the campaigns hold {n} points now, the model was trained on {row.n_points}: "
            "the cross-validation ran on the current points"
        )
    act = db.get(ActiveModel, row.robot_id)
    cv = (row.metrics or {}).get("cv") or {}
    info = {
        "model": row.id,
        "kind": row.kind,
        "robot": row.robot_id,
        "campaigns": ", ".join(str(c) for c in row.campaign_ids),
        "active": "yes" if act is not None and act.model_id == row.id else "no",
        "trained points": row.n_points,
        "stored CV mean / max (mm)": (
            f"{cv['mean_mm']:.4f} / {cv['max_mm']:.4f}" if "mean_mm" in cv else "-"
        ),
        "correction limit (mm)": (
            f"{row.correction_limit_mm:.4f}" if row.correction_limit_mm is not None else "-"
        ),
        "finished": row.finished_at.isoformat(timespec="seconds") if row.finished_at else "-",
        "CV residuals": inp["cv_source"],
    }
    method = "CV-predicted residual"
    report = model_report(
        nominal_xyz_mm=inp["nominal"],
        uncompensated_mm=inp["errors"],
        compensated_mm={method: inp["errors"] - inp["predicted"]},
        regions=inp["labels"],
        region_order=inp["order"],
        cv_residuals_mm=inp["residuals"],
        title=f"Model {row.id} ({row.kind}) accuracy report",
        info=info,
    )
    columns = report["table"]["columns"]
    cv_cells = dict(zip(columns, report["table"]["rows"][1]["cells"], strict=True))
    drill = drill_run(_audit_entries(db, row.id), cv_cells)
    if drill is None:
        notes.append(
            "no drill run: the audit log has no /compensate answers of this model yet, so the "
            "before/after section is left out"
        )
    elif inp["columns_are"] == "campaigns":
        drill["rows"][-1]["cells"] = [cv_cells.get("all") for _ in drill["columns"]]
    report.update(
        model_id=row.id,
        cv_source=inp["cv_source"],
        columns_are=inp["columns_are"],
        drill_run=drill,
        notes=notes,
    )
    with _cache_lock:
        _cache[key] = report
        while len(_cache) > _CACHE_SIZE:
            _cache.popitem(last=False)
    return report


def model_report_png(report: dict[str, Any]) -> bytes:
    """One summary figure: mean and [min, max] |e| per region (or campaign), uncompensated
    against the CV-predicted residual (the Table 4 numbers as bars)."""
    return plots.before_after_png(report)


_DRILL_TEMPLATE = None


def model_report_page(report: dict[str, Any]) -> str:
    """The self-contained HTML page: :func:`app.analysis.report.report_html` (table, CV,
    figures, images inline) plus the drill-run section and the notes."""
    import jinja2

    from app.analysis.report import format_mm

    global _DRILL_TEMPLATE
    if _DRILL_TEMPLATE is None:
        env = jinja2.Environment(
            loader=jinja2.PackageLoader("app", "templates"),
            autoescape=True,
            undefined=jinja2.StrictUndefined,
        )
        _DRILL_TEMPLATE = env.get_template("report_extra.html")
    page = report_html(report, report_pngs(report))
    extra = _DRILL_TEMPLATE.render(report=report, fmt=format_mm, uncompensated=UNCOMPENSATED)
    head, sep, tail = page.rpartition("</body>")
    return head + extra + sep + tail if sep else page + extra


# ---------------------------------------------------------------- web console


def console_overview(*, db: Session) -> dict[str, Any]:
    """What the /ui console shows: robots with regions and tools, campaigns with point counts
    and error statistics, models with status and metrics, analysis jobs (plain dicts)."""
    from app.services import campaigns as campaign_service
    from app.services import models as model_service
    from app.services import robots as robot_service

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
    from app.services import models as model_service

    row = get_model_row(db=db, model_id=model_id)
    model_service.activate(db=db, row=row, who=who)
    return row
