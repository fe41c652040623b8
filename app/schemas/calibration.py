"""Kinematic calibration jobs and calibration plans."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from app.schemas.common import MAX_LENGTH_MM, Id, Joints, Pose


class KinCalCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    campaign_ids: Annotated[list[Id], Field(min_length=1)]
    parameters: Literal["auto"] | Annotated[list[str], Field(min_length=1)] = "auto"
    include_base: bool = True
    include_tool: bool = True
    loss: Literal["linear", "soft_l1", "huber"] = "linear"


class KinCalQueued(BaseModel):
    id: int
    status: str


class KinCalOut(BaseModel):
    id: int
    robot_id: int
    campaign_ids: list[int]
    options: dict[str, Any]
    status: str = Field(description="queued | running | ready | failed")
    error: str | None
    result: dict[str, Any] | None = Field(
        None,
        description="identified parameters with std, dropped parameters, condition number, "
        "residual mean/max/rms before and after (mm)",
    )
    identified_dh: list[dict[str, Any]] | None
    identified_base: Pose | None = Field(None, description="identified B_T_0 (mounting)")
    identified_tool: Pose | None
    applied_robot_id: int | None
    created_by: str | None
    created_at: datetime
    started_at: datetime | None
    finished_at: datetime | None


class AppliedOut(BaseModel):
    robot_id: int = Field(description="the new robot version")


class JointsRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")

    joints: Annotated[list[Joints], Field(min_length=1, max_length=100_000)]


class PositionsOut(BaseModel):
    positions: list[list[float]] = Field(description="campaign base frame, mm")


MAX_SYNC_PLAN_WORK = 100_000
"""Largest n x candidates ``POST .../calibration-plans`` computes in the request (about 2 s);
above it, ``POST .../calibration-plans/jobs`` runs the same search as a job."""
MAX_PLAN_JOB_WORK = 10_000_000
"""Largest n x candidates a calibration-plan job accepts (its time limit applies as well)."""


class PosePlanRequest(BaseModel):
    """Pick ``n`` of the candidate configurations maximizing an observability index. The work
    grows as n x candidates: up to 100 000 in the request, up to 10 000 000 as a job."""

    model_config = ConfigDict(extra="forbid")

    n: int = Field(ge=1, le=5000)
    candidates: Annotated[list[Joints], Field(min_length=1, max_length=20_000)] | None = Field(
        None, description="default: n_candidates random configurations inside the limits"
    )
    n_candidates: int = Field(1000, ge=1, le=20_000)
    criterion: Literal["D", "O1"] = "D"
    seed: int = Field(0, ge=0, le=2**32 - 1)


class PlanJobQueued(BaseModel):
    id: int = Field(description="analysis job id: poll GET /api/v1/analysis/jobs/{id}")
    kind: str = Field(description="calibration-plan")
    status: str


class PosePlanOut(BaseModel):
    joints: list[list[float]]
    indices: list[int]
    criterion: str
    index_value: float
    condition_number: float
    parameters: list[str]


class SamplingPlanRequest(BaseModel):
    """Latin hypercube positions in a box around the region centre (seed: 100 in 300x300x500)."""

    model_config = ConfigDict(extra="forbid")

    n: int = Field(100, ge=1, le=10_000)
    size_mm: Annotated[
        list[Annotated[float, Field(ge=0, le=2 * MAX_LENGTH_MM, allow_inf_nan=False)]],
        Field(min_length=3, max_length=3),
    ] = [300.0, 300.0, 500.0]
    seed: int = Field(0, ge=0, le=2**32 - 1)
    tool: Literal["default", "region"] = Field(
        "region", description="tool used to solve joints: the region's current tool or default"
    )
    strategy: Literal["lhs", "uncertainty"] = Field(
        "lhs",
        description="lhs: n Latin hypercube positions; uncertainty: of a Latin hypercube pool "
        "of `candidates` positions, the n reachable ones (IK-feasible in a configuration the "
        "model was trained in) where the model (`model_id`) knows least, picked greedily with "
        "the variance update after each pick",
    )
    model_id: Id | None = Field(None, description="the trained model (strategy uncertainty)")
    candidates: int = Field(2000, ge=1, le=5000, description="pool size (strategy uncertainty)")


class SamplingPlanOut(BaseModel):
    poses: list[Pose]
    joints: list[list[float] | None] = Field(description="null where IK refused the pose")
    refusals: list[dict[str, Any]]
    strategy: str = "lhs"
    predicted_variance_mm2: list[float] | None = Field(
        None,
        description="strategy uncertainty: each pick's predictive variance (trace of its "
        "covariance, mm^2) when it was picked",
    )
