"""Campaigns and measurement uploads."""

from __future__ import annotations

import json
from typing import Annotated, Any, Literal

from fastapi import APIRouter, Query, Request
from pydantic import ValidationError
from sqlalchemy.orm import Session
from starlette.concurrency import run_in_threadpool

from app.api.deps import EngineerDep, HmiDep, PathId, QueryId, SessionDep, SettingsDep
from app.errors import ProblemError, problem_from_validation
from app.schemas.campaigns import (
    CampaignCreate,
    CampaignOut,
    MeasurementPage,
    MeasurementUpload,
    UploadResult,
)
from app.schemas.common import MAX_ID
from app.services import campaigns as service

router = APIRouter(prefix="/api/v1/campaigns", tags=["campaigns"])

_UPLOAD_BODY = {
    "requestBody": {
        "required": True,
        "content": {
            "application/json": {"schema": {"$ref": "#/components/schemas/MeasurementUpload"}},
            "text/csv": {
                "schema": {"type": "string", "format": "binary"},  # raw text: clients send bytes
                "example": "j1,j2,j3,j4,j5,j6,x,y,z,label\n0,-90,90,0,45,0,1800.1,5.2,1837.9,p1\n",
            },
        },
    }
}


@router.post("", status_code=201, response_model=CampaignOut)
def create_campaign(body: CampaignCreate, db: SessionDep, who: EngineerDep) -> CampaignOut:
    row = service.create_campaign(db=db, body=body, created_by=who.name)
    db.commit()
    return service.campaign_out(db=db, campaign=row)


@router.get("", response_model=list[CampaignOut])
def list_campaigns(db: SessionDep, _: HmiDep, robot_id: QueryId = None) -> list[CampaignOut]:
    return [
        service.campaign_out(db=db, campaign=c)
        for c in service.list_campaigns(db=db, robot_id=robot_id)
    ]


@router.get("/{campaign_id}", response_model=CampaignOut)
def get_campaign(campaign_id: PathId, db: SessionDep, _: HmiDep) -> CampaignOut:
    row = service.get_campaign(db=db, campaign_id=campaign_id)
    return service.campaign_out(db=db, campaign=row, with_stats=True)


@router.delete("/{campaign_id}", response_model=CampaignOut)
def archive_campaign(campaign_id: PathId, db: SessionDep, _: EngineerDep) -> CampaignOut:
    """Archive: hidden from lists, kept for the models trained on it."""
    row = service.get_campaign(db=db, campaign_id=campaign_id)
    service.archive_campaign(db=db, campaign=row)
    db.commit()
    return service.campaign_out(db=db, campaign=row)


@router.post(
    "/{campaign_id}/measurements",
    status_code=201,
    response_model=UploadResult,
    openapi_extra=_UPLOAD_BODY,
)
async def upload_measurements(
    campaign_id: PathId,
    request: Request,
    db: SessionDep,
    settings: SettingsDep,
    _: EngineerDep,
    frame: Annotated[
        Literal["world", "base"] | None,
        Query(description="CSV only: frame of x, y, z (JSON gives it in the body)"),
    ] = None,
    angle_unit: Annotated[Literal["deg", "rad"], Query(description="CSV only")] = "deg",
) -> UploadResult:
    """Upload points as JSON or ``text/csv`` (header ``j1..j6,x,y,z[,label]``). All or nothing.
    JSON points may carry a measured orientation (stored with its orientation error), std,
    temperature and timestamp; tracker files go through ``POST .../imports``."""
    ctype = request.headers.get("content-type", "").split(";")[0].strip().lower()
    if ctype not in ("application/json", "text/csv", "application/csv"):
        raise ProblemError(
            415, f"content type {ctype or '(none)'!r}: send application/json or text/csv"
        )
    raw = await request.body()
    # parsing 100k points and the bulk insert are blocking work: keep them off the event loop
    return await run_in_threadpool(
        _store_upload,
        db=db,
        campaign_id=campaign_id,
        ctype=ctype,
        raw=raw,
        frame=frame,
        angle_unit=angle_unit,
        max_points=settings.max_points_per_upload,
    )


def _store_upload(
    *,
    db: Session,
    campaign_id: PathId,
    ctype: str,
    raw: bytes,
    frame: Literal["world", "base"] | None,
    angle_unit: str,
    max_points: int,
) -> UploadResult:
    extras: dict[str, Any]
    if ctype == "application/json":
        body = _validated_upload(raw)
        joints, pts, labels = service.parse_json(body, max_points=max_points)
        extras = service.json_extras(body)
        use_frame = body.frame
    else:
        try:
            text = raw.decode("utf-8-sig")
        except UnicodeDecodeError:
            raise ProblemError(422, "CSV body is not UTF-8 text") from None
        joints, pts, labels = service.parse_csv(text, angle_unit=angle_unit, max_points=max_points)
        extras = {}
        use_frame = frame or "world"
    campaign = service.get_campaign(db=db, campaign_id=campaign_id, for_update=True)
    count = service.store_measurements(
        db=db,
        campaign=campaign,
        frame=use_frame,
        joints_deg=joints,
        raw_xyz=pts,
        labels=labels,
        **extras,
    )
    db.commit()
    return UploadResult(count=count, total=campaign.point_count)


def _validated_upload(raw: bytes) -> MeasurementUpload:
    try:
        payload = json.loads(raw)
    except (ValueError, UnicodeDecodeError) as exc:
        raise ProblemError(422, f"body is not valid JSON: {exc}") from None
    try:
        return MeasurementUpload.model_validate(payload)
    except ValidationError as exc:
        raise problem_from_validation(exc.errors(include_url=False), ["body"]) from None


@router.get("/{campaign_id}/measurements", response_model=MeasurementPage)
def list_measurements(
    campaign_id: PathId,
    db: SessionDep,
    _: HmiDep,
    offset: Annotated[int, Query(ge=0, le=MAX_ID)] = 0,
    limit: Annotated[int, Query(ge=1, le=10_000)] = 1000,
) -> MeasurementPage:
    campaign = service.get_campaign(db=db, campaign_id=campaign_id)
    total, points = service.list_measurements(db=db, campaign=campaign, offset=offset, limit=limit)
    return MeasurementPage(total=total, offset=offset, limit=limit, points=points)
