"""Kinematic calibration jobs and calibration/sampling plans."""

from __future__ import annotations

from fastapi import APIRouter, Request

from app.api.deps import EngineerDep, HmiDep, PathId, SessionDep
from app.api.errors import QUOTA_RESPONSES
from app.db.models import AnalysisJob, KinematicCalibration
from app.schemas.calibration import (
    MAX_PLAN_JOB_WORK,
    MAX_SYNC_PLAN_WORK,
    AppliedOut,
    JointsRequest,
    KinCalCreate,
    KinCalOut,
    KinCalQueued,
    PlanJobQueued,
    PosePlanOut,
    PosePlanRequest,
    PositionsOut,
    SamplingPlanOut,
    SamplingPlanRequest,
)
from app.services import kinematic_calibration as service
from app.services.job_rows import ensure_quota
from app.services.robots import get_region, get_robot

router = APIRouter(prefix="/api/v1/robots/{robot_id}", tags=["calibration"])


@router.post(
    "/kinematic-calibrations",
    status_code=202,
    response_model=KinCalQueued,
    responses=QUOTA_RESPONSES,
)
def create(
    robot_id: PathId, body: KinCalCreate, request: Request, db: SessionDep, who: EngineerDep
) -> KinCalQueued:
    """Queue a Levenberg-Marquardt identification of DH errors (+ base, tool)."""
    robot = get_robot(db=db, robot_id=robot_id)
    ensure_quota(
        db,
        row_cls=KinematicCalibration,
        created_by=who.name,
        limit=request.app.state.settings.training_jobs_per_key,
        what="identifications",
    )
    row = service.queue(db=db, robot=robot, body=body, who=who.name)
    db.commit()
    url = request.app.state.settings.sqlalchemy_url
    request.app.state.jobs.submit(
        service.run_job,
        url,
        row.id,
        on_crash=lambda exc: service.mark_crashed(url, row.id, f"worker died: {exc!r}"),
    )
    return KinCalQueued(id=row.id, status=row.status)


@router.get("/kinematic-calibrations/{cal_id}", response_model=KinCalOut)
def get(robot_id: PathId, cal_id: PathId, db: SessionDep, _: HmiDep) -> KinCalOut:
    robot = get_robot(db=db, robot_id=robot_id)
    return service.out(service.get(db=db, robot=robot, cal_id=cal_id))


@router.post("/kinematic-calibrations/{cal_id}/apply", response_model=AppliedOut)
def apply(robot_id: PathId, cal_id: PathId, db: SessionDep, who: EngineerDep) -> AppliedOut:
    """A new robot version with the identified DH, base and tool (the old one stays)."""
    robot = get_robot(db=db, robot_id=robot_id)
    row = service.get(db=db, robot=robot, cal_id=cal_id)
    new = service.apply(db=db, robot=robot, row=row, who=who.name)
    db.commit()
    return AppliedOut(robot_id=new.id)


@router.post("/kinematic-calibrations/{cal_id}/predict", response_model=PositionsOut)
def predict(
    robot_id: PathId, cal_id: PathId, body: JointsRequest, db: SessionDep, _: HmiDep
) -> PositionsOut:
    robot = get_robot(db=db, robot_id=robot_id)
    row = service.get(db=db, robot=robot, cal_id=cal_id)
    return PositionsOut(
        positions=service.predict(db=db, robot=robot, row=row, joints=body.joints).tolist()
    )


@router.post("/calibration-plans", response_model=PosePlanOut)
def pose_plan(
    robot_id: PathId, body: PosePlanRequest, db: SessionDep, _: EngineerDep
) -> PosePlanOut:
    """Optimal pose selection (D- or O1-optimal) for an identification campaign, computed in
    the request up to n x candidates = 100 000 (422 above: use ``.../calibration-plans/jobs``)."""
    service.check_plan_size(body, limit=MAX_SYNC_PLAN_WORK, job=False)
    robot = get_robot(db=db, robot_id=robot_id)
    return PosePlanOut(**service.pose_plan(robot=robot, body=body))


@router.post(
    "/calibration-plans/jobs",
    status_code=202,
    response_model=PlanJobQueued,
    responses=QUOTA_RESPONSES,
)
def queue_calibration_plan_job(
    robot_id: PathId, body: PosePlanRequest, request: Request, db: SessionDep, who: EngineerDep
) -> PlanJobQueued:
    """The same pose selection as a job (analysis queue), up to n x candidates = 10 000 000 and
    the analysis time limit; poll ``GET /api/v1/analysis/jobs/{id}`` (``result`` holds the
    plan), cancel with ``DELETE`` on the same URL."""
    service.check_plan_size(body, limit=MAX_PLAN_JOB_WORK, job=True)
    robot = get_robot(db=db, robot_id=robot_id)
    settings = request.app.state.settings
    ensure_quota(
        db,
        row_cls=AnalysisJob,
        created_by=who.name,
        limit=settings.analysis_jobs_per_key,
        what="analysis jobs",
    )
    row = service.queue_plan(
        db=db, robot=robot, body=body, who=who.name, time_limit_s=settings.analysis_time_limit_s
    )
    db.commit()
    url = settings.sqlalchemy_url
    request.app.state.jobs.submit(
        service.run_plan_job,
        url,
        row.id,
        on_crash=lambda exc: service.mark_plan_crashed(url, row.id, f"worker died: {exc!r}"),
    )
    return PlanJobQueued(id=row.id, kind=row.kind, status=row.status)


@router.post("/regions/{region_id}/sampling-plan", response_model=SamplingPlanOut)
def sampling_plan(
    robot_id: PathId,
    region_id: PathId,
    body: SamplingPlanRequest,
    request: Request,
    db: SessionDep,
    _: EngineerDep,
) -> SamplingPlanOut:
    """Sampling positions in the region's box with the centre orientation: Latin hypercube
    (``strategy: lhs``), or where a trained model knows least (``strategy: uncertainty``)."""
    robot = get_robot(db=db, robot_id=robot_id)
    region = get_region(db=db, robot=robot, region_id=region_id)
    out = service.sampling_plan(
        db=db, robot=robot, region=region, body=body, cache=request.app.state.model_cache
    )
    return SamplingPlanOut(**out)
