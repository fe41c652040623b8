"""/compensate requests and answers."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field, model_validator

from app.schemas.common import FiniteFloat, Id, Joints, Length, Pose, PoseIn


class ConfigurationHint(BaseModel):
    """The caller's arm configuration: ``joints_hint``, else ``status``/``turn``; without
    either the branch nearest the model's training data answers, or the request is refused
    (``ambiguous_configuration`` names the branches)."""

    model_config = ConfigDict(extra="forbid")

    joints_hint: Joints | None = Field(
        None, description="axis values (deg): the configuration nearest them answers"
    )
    status: int | None = Field(None, ge=0, le=7, description="KUKA S / 840D STAT bits")
    turn: int | None = Field(None, ge=0, le=63, description="KUKA T / 840D TU bits")


TOLERANCE_DOC = (
    "largest accepted bound_95_mm (mm) of an answer: tightens the robot's/region's "
    "compensation setting, never widens it; above it the answer is refused (uncertain)"
)
UNCERTAINTY_DOC = (
    "add predicted_error_std and bound_95_mm to the answer (always added when a tolerance "
    "applies); default false: the uncertainty is not computed"
)


class CompensateRequest(ConfigurationHint):
    pose: PoseIn = Field(description="desired frame of the default tool, robot base frame")
    model_id: Id | None = Field(None, description="default: the robot's active model")
    uncertainty: bool = Field(False, description=UNCERTAINTY_DOC)
    tolerance_mm: float | None = Field(None, gt=0, le=1000, description=TOLERANCE_DOC)


class CompensateOut(BaseModel):
    pose: Pose = Field(description="compensated frame to command with the default tool")
    correction: list[float] = Field(description="c - p, mm, base frame")
    predicted_error: list[float] = Field(description="e(q(c)), mm, base frame")
    predicted_error_std: list[float] | None = Field(
        None,
        description="standard deviation (mm, per base-frame axis x, y, z) of the position "
        "error left after compensating (model uncertainty and repeatability, calibrated at "
        "training); present when asked (uncertainty) or when a tolerance applies",
    )
    bound_95_mm: float | None = Field(
        None,
        description="radius (mm) r with P(|remaining 3-D position error| <= r) = 0.95 from "
        "the full covariance (about 2.80 sigma for isotropic errors, not 1.96 sigma); present "
        "with predicted_error_std",
    )
    tool_change: Pose | None = Field(None, description="Step 5: Tm^-1 . T0, when Tm != T0")
    orientation_correction: list[float] | None = Field(
        None,
        description="6-DoF models: rotvec(R_C . R_P^T) of the commanded frame against the "
        "desired one, deg, base frame (null for a position-only model)",
    )
    predicted_orientation_error: list[float] | None = Field(
        None,
        description="6-DoF models: omega(q(C)), rotvec(R_measured . R_nominal^T) predicted at "
        "the answer, deg, base frame",
    )
    region: str | None = None
    model_id: int
    joints: list[float] = Field(
        description="axis values (deg) of the configuration the answer was solved in: "
        "command exactly this branch"
    )
    status: int = Field(description="KUKA S / 840D STAT bits of ``joints``")
    turn: int = Field(description="KUKA T / 840D TU bits of ``joints``")
    iterations: int
    fixed_point_residual_mm: float | None = Field(
        None,
        description="|c + e(q(c)) - p| (mm) when the fixed point did not converge to its "
        "tolerance and its best iterate (residual <= 0.01 mm) was answered; absent otherwise",
    )
    warnings: list[str] = Field(
        default_factory=list, description="e.g. the active model is stale (its reasons)"
    )


class BatchPose(ConfigurationHint):
    """One batch item: a pose ``{x, y, z, a?, b?, c?}``, or ``{pose, ...}``, with its own
    configuration (``joints_hint``, ``status``, ``turn``) in either form."""

    pose: PoseIn | None = Field(
        None, description="desired frame of the default tool, robot base frame"
    )
    x: Length | None = Field(None, description="mm (the item is itself the pose)")
    y: Length | None = None
    z: Length | None = None
    a: FiniteFloat | None = Field(None, description="deg, KUKA A (default 0)")
    b: FiniteFloat | None = None
    c: FiniteFloat | None = None

    @model_validator(mode="after")
    def _one_pose(self) -> BatchPose:
        flat = (self.x, self.y, self.z, self.a, self.b, self.c)
        if self.pose is not None:
            if any(v is not None for v in flat):
                raise ValueError("give either pose or x, y, z (a, b, c), not both")
            return self
        if any(v is None for v in flat[:3]):
            raise ValueError("an item needs pose, or x, y and z (mm)")
        self.pose = PoseIn(
            x=self.x, y=self.y, z=self.z, a=self.a or 0.0, b=self.b or 0.0, c=self.c or 0.0
        )
        return self

    def as_list(self) -> list[float]:
        assert self.pose is not None  # filled by the validator
        return self.pose.as_list()


class BatchRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")

    poses: Annotated[
        list[BatchPose],
        Field(
            min_length=1,
            max_length=100_000,
            description="a pose, or {pose, joints_hint?, status?, turn?} with its configuration",
        ),
    ]
    model_id: Id | None = None
    uncertainty: bool = Field(False, description=UNCERTAINTY_DOC)
    tolerance_mm: float | None = Field(
        None, gt=0, le=1000, description=TOLERANCE_DOC + " (one for every item)"
    )


class CompensationSettingsIn(BaseModel):
    model_config = ConfigDict(extra="forbid")

    tolerance_mm: float | None = Field(
        None,
        description="largest accepted bound_95_mm (mm) of an answer; null (default): off",
    )
    regions: dict[str, float | None] = Field(
        default_factory=dict, description="region name -> its own tolerance_mm (mm)"
    )


class CompensationSettingsOut(BaseModel):
    robot_id: int
    tolerance_mm: float | None = Field(description="mm; null: no tolerance (the default)")
    regions: dict[str, float] = Field(description="region name -> tolerance_mm (mm)")
    configured: bool = Field(description="false: nothing stored, the defaults apply")


class BatchError(BaseModel):
    status: int
    code: str | None
    detail: str


class BatchItem(BaseModel):
    index: int
    result: CompensateOut | None = None
    error: BatchError | None = None


class BatchOut(BaseModel):
    results: list[BatchItem]


class AuditOut(BaseModel):
    id: int
    robot_id: int | None
    model_id: int | None
    at: datetime
    api_key_name: str | None
    route: str
    outcome: str
    code: str | None
    request: dict[str, Any]
    response: dict[str, Any]


class AuditPage(BaseModel):
    total: int
    offset: int
    limit: int
    entries: list[AuditOut]
