"""Kinematic identification jobs, applying them as a new robot version, calibration plans."""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from app.calibration.errors import CalibrationError
from app.calibration.identification import identify
from app.calibration.plans import latin_hypercube_box
from app.calibration.pose_selection import select_poses
from app.db.models import (
    AnalysisJob,
    BaseFrame,
    Campaign,
    KinematicCalibration,
    Region,
    RegionTool,
    Robot,
)
from app.errors import ProblemError, invalid, not_found
from app.kinematics import poses
from app.kinematics.dh import DHJoint, RobotKinematics, fk_dh
from app.kinematics.ik import solve_batch
from app.schemas.calibration import KinCalCreate, KinCalOut, PosePlanRequest, SamplingPlanRequest
from app.schemas.common import Pose
from app.services import robots as robot_service
from app.services.campaigns import campaign_arrays
from app.services.job_rows import checkpoint, mark_row_crashed, run_row_job
from app.services.kinematics import kinematic_model

log = logging.getLogger("robopcs.calibration")


def queue(
    *, db: Session, robot: Robot, body: KinCalCreate, who: str | None
) -> KinematicCalibration:
    tools = set()
    for i, cid in enumerate(dict.fromkeys(body.campaign_ids)):
        c = db.get(Campaign, cid)
        if c is None or c.robot_id != robot.id:
            raise invalid(
                ["body", "campaign_ids", i], f"campaign {cid} does not exist for robot {robot.id}"
            )
        if c.point_count == 0:
            raise invalid(["body", "campaign_ids", i], f"campaign {cid} has no measurements")
        tools.add(tuple(c.tool))
    if len(tools) > 1:
        raise invalid(
            ["body", "campaign_ids"],
            "the campaigns were measured with different tools; identify one tool at a time",
        )
    row = KinematicCalibration(
        robot_id=robot.id,
        campaign_ids=list(dict.fromkeys(body.campaign_ids)),
        options=body.model_dump(exclude={"campaign_ids"}),
        status="queued",
        created_by=who,
    )
    db.add(row)
    db.flush()
    return row


def _identified_robot(row: KinematicCalibration, robot: Robot) -> RobotKinematics:
    assert row.identified_dh is not None and row.identified_base is not None
    return RobotKinematics(
        joints=tuple(DHJoint(**r) for r in row.identified_dh),
        joint_limits_deg=tuple(tuple(lim) for lim in robot.joint_limits),
        base_T_0=poses.pose_to_matrix(row.identified_base),
    )


def run(db: Session, row: KinematicCalibration) -> None:
    robot = db.get(Robot, row.robot_id)
    assert robot is not None
    parts = [campaign_arrays(db=db, campaign_id=cid) for cid in row.campaign_ids]
    joints = np.concatenate([p["joints"] for p in parts])
    measured = np.concatenate([p["measured"] for p in parts])
    first = db.get(Campaign, row.campaign_ids[0])
    assert first is not None
    opts = row.options
    res = identify(
        robot_service.kinematics_of(robot),
        joints,
        measured,
        poses.pose_to_matrix(first.tool),
        parameters=opts.get("parameters", "auto"),
        include_base=opts.get("include_base", True),
        include_tool=opts.get("include_tool", True),
        loss=opts.get("loss", "linear"),
    )
    row.identified_dh = robot_service.dh_rows(res.robot)
    row.identified_base = poses.matrix_to_pose(res.robot.base_T_0).tolist()
    row.identified_tool = poses.matrix_to_pose(res.tool, ref_pose=first.tool).tolist()
    row.result = {
        "identified": res.identified,
        "dropped": res.dropped,
        "values": res.values,
        "std": res.std,
        "condition_number": res.condition_number,
        "n_points": res.n_points,
        "iterations": res.iterations,
        "seconds": res.seconds,
        "residual_before": res.residual_before,
        "residual_after": res.residual_after,
        "sigma_mm": res.sigma_mm,
    }


def run_job(database_url: str, cal_id: int) -> str:
    """Worker entry point: identify calibration ``cal_id``; returns its final status."""
    return run_row_job(database_url, KinematicCalibration, cal_id, run)


def mark_crashed(database_url: str, cal_id: int, reason: str) -> None:
    mark_row_crashed(database_url, KinematicCalibration, cal_id, reason)


def get(*, db: Session, robot: Robot, cal_id: int) -> KinematicCalibration:
    row = db.get(KinematicCalibration, cal_id)
    if row is None or row.robot_id != robot.id:
        raise not_found(f"kinematic calibration of robot {robot.id}", cal_id)
    return row


def out(row: KinematicCalibration) -> KinCalOut:
    def pose(v: list[float] | None) -> Pose | None:
        return Pose.from_list(v) if v is not None else None

    return KinCalOut(
        id=row.id,
        robot_id=row.robot_id,
        campaign_ids=row.campaign_ids,
        options=row.options,
        status=row.status,
        error=row.error,
        result=row.result,
        identified_dh=row.identified_dh,
        identified_base=pose(row.identified_base),
        identified_tool=pose(row.identified_tool),
        applied_robot_id=row.applied_robot_id,
        created_by=row.created_by,
        created_at=row.created_at,
        started_at=row.started_at,
        finished_at=row.finished_at,
    )


def _ready(row: KinematicCalibration) -> None:
    if row.status != "ready":
        raise ProblemError(
            409, f"kinematic calibration {row.id} is {row.status}, not ready", code="not_ready"
        )


def predict(
    *, db: Session, robot: Robot, row: KinematicCalibration, joints: list[list[float]]
) -> np.ndarray:
    _ready(row)
    assert row.identified_tool is not None
    kin = _identified_robot(row, robot)
    return fk_dh(kin, np.asarray(joints, dtype=float), poses.pose_to_matrix(row.identified_tool))[
        ..., :3, 3
    ]


def apply(*, db: Session, robot: Robot, row: KinematicCalibration, who: str | None) -> Robot:
    """A new robot version whose DH, base and default tool are the identified ones; regions
    (with their current tools) and the current base frame are copied."""
    _ready(row)
    if row.applied_robot_id is not None:
        raise ProblemError(409, f"already applied as robot {row.applied_robot_id}")
    version = (
        int(
            db.scalar(select(func.max(Robot.version)).where(Robot.name == robot.name))
            or robot.version
        )
        + 1
    )
    new = Robot(
        name=robot.name,
        version=version,
        parent_id=robot.id,
        preset=robot.preset,
        dh=row.identified_dh,
        joint_limits=robot.joint_limits,
        default_tool=row.identified_tool,
        base=row.identified_base,
    )
    db.add(new)
    db.flush()
    bf = robot_service.current_base_frame(db=db, robot_id=robot.id)
    if bf is not None:
        db.add(
            BaseFrame(
                robot_id=new.id,
                world_T_base=bf.world_T_base,
                method="copied",
                diagnostics={"copied_from": bf.id},
                is_current=True,
                created_by=who,
            )
        )
    for region in robot_service.list_regions(db=db, robot=robot):
        copy = Region(
            robot_id=new.id,
            name=region.name,
            center=region.center,
            max_angle_deg=region.max_angle_deg,
            bounds_min=region.bounds_min,
            bounds_max=region.bounds_max,
        )
        db.add(copy)
        db.flush()
        tool = robot_service.current_tool(region)
        if tool is not None:
            db.add(
                RegionTool(
                    region_id=copy.id,
                    WR_T_TDR=tool.WR_T_TDR,
                    method="copied",
                    diagnostics={"copied_from": tool.id},
                    created_by=who,
                )
            )
    row.applied_robot_id = new.id
    db.flush()
    return new


PLAN_KIND = "calibration-plan"
PROGRESS_EVERY_S = 1.0
"""A plan job stores its progress (and checks for cancellation) at most this often."""


def plan_work(body: PosePlanRequest) -> int:
    """n x candidates: what the greedy + exchange search's time grows with."""
    m = len(body.candidates) if body.candidates is not None else body.n_candidates
    return int(body.n) * int(m)


def check_plan_size(body: PosePlanRequest, *, limit: int, job: bool) -> None:
    """422 naming ``n`` when the plan is more work than ``limit`` (n x candidates)."""
    work = plan_work(body)
    if work > limit:
        hint = "" if job else "; run it as a job: POST .../calibration-plans/jobs"
        raise invalid(
            ["body", "n"],
            f"n x candidates = {work} is more than {limit} for "
            f"{'a job' if job else 'a plan computed in the request'}{hint}",
        )


def queue_plan(
    *, db: Session, robot: Robot, body: PosePlanRequest, who: str | None, time_limit_s: float
) -> AnalysisJob:
    """Insert a queued calibration-plan job (the router submits it)."""
    row = AnalysisJob(
        kind=PLAN_KIND,
        robot_id=robot.id,
        params={**body.model_dump(mode="json"), "time_limit_s": time_limit_s},
        status="queued",
        progress=0.0,
        created_by=who,
    )
    db.add(row)
    db.flush()
    return row


def _plan_work(db: Session, row: AnalysisJob) -> None:
    robot = db.get(Robot, row.robot_id)
    if robot is None:
        raise ValueError(f"robot {row.robot_id} no longer exists")
    params = {k: v for k, v in row.params.items() if k != "time_limit_s"}
    body = PosePlanRequest.model_validate(params)
    last = [time.monotonic()]

    def progress(fraction: float) -> None:
        if time.monotonic() - last[0] < PROGRESS_EVERY_S:
            return
        last[0] = time.monotonic()
        row.progress = min(max(float(fraction), 0.0), 0.99)
        db.commit()
        checkpoint(db, row)  # cancelled, or past its time limit: stop here

    row.result = pose_plan(robot=robot, body=body, progress=progress)
    row.progress = 1.0


def run_plan_job(database_url: str, job_id: int) -> str:
    """Worker entry point: compute the calibration plan of job ``job_id``."""
    return run_row_job(database_url, AnalysisJob, job_id, _plan_work)


def mark_plan_crashed(database_url: str, job_id: int, reason: str) -> None:
    mark_row_crashed(database_url, AnalysisJob, job_id, reason)


# its row is an analysis job, not this module's kinematic calibration (see jobs.crash_handler)
run_plan_job.mark_crashed = mark_plan_crashed  # type: ignore[attr-defined]


def pose_plan(
    *, robot: Robot, body: PosePlanRequest, progress: Callable[[float], None] | None = None
) -> dict:
    kin = robot_service.kinematics_of(robot)
    if body.candidates is not None:
        cands = np.asarray(body.candidates, dtype=float)
        inside = kin.within_limits(cands)
        if not np.all(inside):
            i = int(np.flatnonzero(~inside)[0])
            raise invalid(["body", "candidates", i], "outside the joint limits")
    else:
        lim = kin.limits
        rng = np.random.default_rng(body.seed)
        cands = lim[:, 0] + rng.random((body.n_candidates, 6)) * (lim[:, 1] - lim[:, 0])
    if body.n > len(cands):
        raise invalid(["body", "n"], f"cannot pick {body.n} of {len(cands)} candidates")
    try:
        sel = select_poses(
            kin,
            cands,
            body.n,
            criterion=body.criterion,
            tool=poses.pose_to_matrix(robot.default_tool),
            progress=progress,
        )
    except CalibrationError as exc:
        raise ProblemError(422, exc.detail, code=exc.code) from None
    idx = [int(i) for i in sel.indices]
    return {
        "joints": cands[idx].tolist(),
        "indices": idx,
        "criterion": body.criterion,
        "index_value": float(sel.index_value),
        "condition_number": float(sel.condition_number),
        "parameters": list(sel.parameters),
    }


def sampling_plan(
    *,
    db: Session,
    robot: Robot,
    region: Region,
    body: SamplingPlanRequest,
    cache: Any | None = None,
) -> dict:
    if body.strategy == "uncertainty":
        return _uncertainty_plan(db=db, robot=robot, region=region, body=body, cache=cache)
    centre = np.asarray(region.center, dtype=float)
    pts = latin_hypercube_box(centre[:3], body.size_mm, body.n, seed=body.seed)
    pose_rows = np.column_stack([pts, np.broadcast_to(centre[3:], (body.n, 3))])
    tool = robot.default_tool
    if body.tool == "region":
        current = robot_service.current_tool(region)
        if current is None:
            raise ProblemError(409, f"region {region.id} has no calibrated tool; use tool=default")
        tool = current.WR_T_TDR
    q, codes = solve_batch(
        kinematic_model(robot), poses.pose_to_matrix(pose_rows), poses.pose_to_matrix(tool)
    )
    joints = [None if c is not None else row.tolist() for row, c in zip(q, codes, strict=True)]
    refusals = [{"index": i, "code": c} for i, c in enumerate(codes) if c is not None]
    return {
        "poses": [dict(zip("xyzabc", p, strict=True)) for p in pose_rows.tolist()],
        "joints": joints,
        "refusals": refusals,
        "strategy": "lhs",
    }


def _uncertainty_plan(
    *, db: Session, robot: Robot, region: Region, body: SamplingPlanRequest, cache: Any
) -> dict:
    """``strategy: uncertainty`` (:func:`app.compensation.sampling.greedy_uncertainty`): a
    Latin hypercube pool in the region's box at its centre orientation, solved by IK seeded
    with the nearest training joints (the trained branch), kept where IK succeeds in a
    configuration the model's training samples contain, then the n greedy picks."""
    from app.compensation.sampling import SamplingError, greedy_uncertainty
    from app.kinematics.ik import kuka_status_turn_batch
    from app.services.models import ModelCache, loaded_model

    if body.model_id is None:
        raise invalid(["body", "model_id"], "strategy uncertainty needs a trained model_id")
    row, model = loaded_model(db=db, cache=cache or ModelCache(), model_id=body.model_id)
    if row.robot_id != robot.id:
        raise invalid(["body", "model_id"], f"model {row.id} belongs to robot {row.robot_id}")
    routes = model.routes()
    k = next((i for i, r in enumerate(routes) if r.region_id == region.id), 0)
    route = routes[k]
    if len(routes) > 1 and route.region_id != region.id:
        raise invalid(["path", "region_id"], f"model {row.id} has no route for region {region.id}")
    sub = route.model
    kin = kinematic_model(robot)
    tool_T = route.tool_T
    if tool_T is None:
        tools = (row.trained_with or {}).get("campaigns", [])
        tool_T = poses.pose_to_matrix(tools[0]["tool"] if tools else robot.default_tool)
    centre = np.asarray(region.center, dtype=float)
    pts = latin_hypercube_box(centre[:3], body.size_mm, body.candidates, seed=body.seed)
    pose_rows = np.column_stack([pts, np.broadcast_to(centre[3:], (len(pts), 3))])
    TJ = np.asarray(sub.train_joints, dtype=float)
    train_xyz = kin.fk(TJ, tool_T)[:, :3, 3]
    seeds = TJ[np.argmin(cdist_mm(pts, train_xyz), axis=1)]
    q, codes = solve_batch(kin, poses.pose_to_matrix(pose_rows), tool_T, seed_joints_deg=seeds)
    ok = np.array([c is None for c in codes])
    if ok.any():
        try:
            s_all, _t = kuka_status_turn_batch(kin, np.where(ok[:, None], q, seeds))
            trained = set(kuka_status_turn_batch(kin, TJ)[0].tolist())
            ok &= np.isin(s_all, list(trained))
        except ValueError:  # S/T are defined for DH robots only: the seeded branch stands
            pass
    cand = np.flatnonzero(ok)
    if cand.size == 0:
        raise ProblemError(
            422, "no candidate in the region's box is reachable in a trained configuration",
            code="unreachable",
        )  # fmt: skip
    nominal = kin.fk(q[cand], tool_T)[:, :3, 3]
    try:
        picks, scores = greedy_uncertainty(sub, q[cand], nominal, body.n)
    except SamplingError as exc:
        raise invalid(["body", "model_id"], str(exc)) from None
    idx = cand[picks]
    return {
        "poses": [dict(zip("xyzabc", p, strict=True)) for p in pose_rows[idx].tolist()],
        "joints": q[idx].tolist(),
        "refusals": [],
        "strategy": "uncertainty",
        "predicted_variance_mm2": scores,
    }


def cdist_mm(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Euclidean distances (len(a), len(b)) between position rows (mm)."""
    from scipy.spatial.distance import cdist

    return np.asarray(cdist(a, b))
