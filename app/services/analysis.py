"""Analyses around the stored data: campaign semivariograms and the TCP-uncertainty study (a
job in ``analysis_jobs``). Model reports are :mod:`app.services.reports`, the console's views
:mod:`app.services.console`.

The numerics and figures are :mod:`app.analysis`; this module reads the database, calls them
and maps their failures to problem responses.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

import numpy as np
from sqlalchemy.orm import Session

from app.analysis.semivariogram import Axis, SemivariogramResult, campaign_semivariogram
from app.analysis.tcp_uncertainty import tcp_uncertainty_png, tcp_uncertainty_study
from app.db.models import (
    AnalysisJob,
    Campaign,
    Robot,
)
from app.errors import ProblemError, invalid, not_found
from app.kinematics import poses
from app.schemas.analysis import AnalysisJobOut, TcpUncertaintyRequest
from app.services.campaigns import campaign_arrays, get_campaign
from app.services.job_rows import checkpoint, mark_row_crashed, run_row_job
from app.services.robots import kinematics_of

log = logging.getLogger("robopcs.analysis")

TCP_UNCERTAINTY = "tcp-uncertainty"
CV_DRILL_ROW = "Expected after compensation (CV residual)"
MAX_AUDIT_ENTRIES = 20_000
"""Newest audit entries of a model a report reads (a drill run is a few hundred poses)."""


# ---------------------------------------------------------------- semivariogram


def semivariogram(
    *, db: Session, campaign_id: int, axis: Axis, bins: int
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
        result = campaign_semivariogram(data["joints"], data["error"], axis, bins)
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
        checkpoint(db, row)  # cancelled, or past its time limit: stop here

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
