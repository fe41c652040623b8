"""Tables. Poses are stored as JSON lists ``[x, y, z, a, b, c]`` (mm, KUKA A,B,C deg).

Rows that later results depend on are never updated in place: a robot's kinematics is
versioned (a new row), base frames and region tools keep their history, campaigns freeze the
tool and base frame they were measured with.
"""

from __future__ import annotations

from datetime import datetime
from uuid import uuid4

from sqlalchemy import (
    Boolean,
    Float,
    ForeignKey,
    Integer,
    LargeBinary,
    String,
    Text,
    UniqueConstraint,
    Uuid,
)
from sqlalchemy.orm import Mapped, mapped_column, relationship

from app.db.base import Base, SafeJSON, UTCDateTime, utcnow

AUDIT_PAYLOAD_MAX_BYTES = 64 * 1024
"""An audit request or response longer than this (JSON text, UTF-8) is shrunk to it, its
large members stored as their digests (size and SHA-256): batches are audited as summaries,
so only an absurd request gets there."""


class ApiKey(Base):
    __tablename__ = "api_keys"

    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(100), unique=True)
    role: Mapped[str] = mapped_column(String(20))
    key_hash: Mapped[str] = mapped_column(String(64), unique=True)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    revoked_at: Mapped[datetime | None] = mapped_column(UTCDateTime)


class Robot(Base):
    __tablename__ = "robots"
    __table_args__ = (UniqueConstraint("name", "version", name="uq_robots_name_version"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(100))
    version: Mapped[int] = mapped_column(Integer, default=1)
    parent_id: Mapped[int | None] = mapped_column(ForeignKey("robots.id"))
    preset: Mapped[str | None] = mapped_column(String(100))
    dh: Mapped[list] = mapped_column()
    joint_limits: Mapped[list] = mapped_column()
    default_tool: Mapped[list] = mapped_column()
    base: Mapped[list] = mapped_column()
    angle_convention: Mapped[dict | None] = mapped_column()
    """840D side: orientation mode, NC axis words, tool-axis change (app.pcs.angles)."""
    base_T_wcs: Mapped[list | None] = mapped_column()
    """840D side: workpiece frame (G54...) as a pose in the robot base frame."""
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)

    regions: Mapped[list[Region]] = relationship(
        back_populates="robot", order_by="Region.id", cascade="all, delete-orphan"
    )


class CompensationSettings(Base):
    """A robot's compensation settings, updated in place (not the controller's model, so
    no new robot version): ``tolerance_mm`` (the largest accepted ``bound_95_mm`` of an
    answer; None: off) and per-region overrides ``regions`` (region name -> mm)."""

    __tablename__ = "compensation_settings"

    robot_id: Mapped[int] = mapped_column(ForeignKey("robots.id"), primary_key=True)
    tolerance_mm: Mapped[float | None] = mapped_column(Float)
    regions: Mapped[dict] = mapped_column(default=dict)
    updated_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)


class BaseFrame(Base):
    """A calibrated World_T_BR; one row per calibration, the newest ``is_current``."""

    __tablename__ = "base_frames"

    id: Mapped[int] = mapped_column(primary_key=True)
    robot_id: Mapped[int] = mapped_column(ForeignKey("robots.id"), index=True)
    world_T_base: Mapped[list] = mapped_column()
    method: Mapped[str] = mapped_column(String(40))
    diagnostics: Mapped[dict] = mapped_column(default=dict)
    is_current: Mapped[bool] = mapped_column(Boolean, default=True)
    created_by: Mapped[str | None] = mapped_column(String(100))
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)


class Region(Base):
    __tablename__ = "regions"
    __table_args__ = (UniqueConstraint("robot_id", "name", name="uq_regions_robot_name"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    robot_id: Mapped[int] = mapped_column(ForeignKey("robots.id"), index=True)
    name: Mapped[str] = mapped_column(String(100))
    center: Mapped[list] = mapped_column()
    max_angle_deg: Mapped[float] = mapped_column(Float)
    bounds_min: Mapped[list | None] = mapped_column()
    bounds_max: Mapped[list | None] = mapped_column()
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)

    robot: Mapped[Robot] = relationship(back_populates="regions")
    tools: Mapped[list[RegionTool]] = relationship(
        back_populates="region", order_by="RegionTool.id", cascade="all, delete-orphan"
    )


class RegionTool(Base):
    """A calibration of a region's tool WR_T_TDR (history kept; the newest is current)."""

    __tablename__ = "region_tools"

    id: Mapped[int] = mapped_column(primary_key=True)
    region_id: Mapped[int] = mapped_column(ForeignKey("regions.id"), index=True)
    WR_T_TDR: Mapped[list] = mapped_column()
    method: Mapped[str] = mapped_column(String(40))
    diagnostics: Mapped[dict] = mapped_column(default=dict)
    created_by: Mapped[str | None] = mapped_column(String(100))
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)

    region: Mapped[Region] = relationship(back_populates="tools")


class Campaign(Base):
    """A measurement campaign; ``tool`` and ``world_T_base`` are frozen copies."""

    __tablename__ = "campaigns"
    __table_args__ = (UniqueConstraint("robot_id", "name", name="uq_campaigns_robot_name"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    robot_id: Mapped[int] = mapped_column(ForeignKey("robots.id"), index=True)
    name: Mapped[str] = mapped_column(String(200))
    tool: Mapped[list] = mapped_column()
    tool_source: Mapped[str] = mapped_column(String(40))
    tool_region_id: Mapped[int | None] = mapped_column(ForeignKey("regions.id"))
    region_id: Mapped[int | None] = mapped_column(ForeignKey("regions.id"))
    world_T_base: Mapped[list | None] = mapped_column()
    base_frame_id: Mapped[int | None] = mapped_column(ForeignKey("base_frames.id"))
    notes: Mapped[str | None] = mapped_column(Text)
    point_count: Mapped[int] = mapped_column(Integer, default=0)
    registration: Mapped[dict | None] = mapped_column()
    """Per-campaign base frame / tool estimation (real tracker data), with residuals."""
    archived: Mapped[bool] = mapped_column(Boolean, default=False)
    created_by: Mapped[str | None] = mapped_column(String(100))
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)


class Measurement(Base):
    """One measured point. ``raw_*`` as uploaded (in ``frame``); ``measured_*`` in the base
    frame; nominal and error (measured - nominal) are derived from the campaign's copies."""

    __tablename__ = "measurements"
    __table_args__ = (UniqueConstraint("campaign_id", "seq", name="uq_measurements_campaign_seq"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    campaign_id: Mapped[int] = mapped_column(ForeignKey("campaigns.id"), index=True)
    seq: Mapped[int] = mapped_column(Integer)
    label: Mapped[str | None] = mapped_column(String(200))
    frame: Mapped[str] = mapped_column(String(10))
    j1: Mapped[float] = mapped_column(Float)
    j2: Mapped[float] = mapped_column(Float)
    j3: Mapped[float] = mapped_column(Float)
    j4: Mapped[float] = mapped_column(Float)
    j5: Mapped[float] = mapped_column(Float)
    j6: Mapped[float] = mapped_column(Float)
    raw_x: Mapped[float] = mapped_column(Float)
    raw_y: Mapped[float] = mapped_column(Float)
    raw_z: Mapped[float] = mapped_column(Float)
    measured_x: Mapped[float] = mapped_column(Float)
    measured_y: Mapped[float] = mapped_column(Float)
    measured_z: Mapped[float] = mapped_column(Float)
    nominal_x: Mapped[float] = mapped_column(Float)
    nominal_y: Mapped[float] = mapped_column(Float)
    nominal_z: Mapped[float] = mapped_column(Float)
    error_x: Mapped[float] = mapped_column(Float)
    error_y: Mapped[float] = mapped_column(Float)
    error_z: Mapped[float] = mapped_column(Float)
    # 6-DoF probes and real tracker exports (optional)
    measured_a: Mapped[float | None] = mapped_column(Float)
    measured_b: Mapped[float | None] = mapped_column(Float)
    measured_c: Mapped[float | None] = mapped_column(Float)
    """Orientation of the measured frame, base frame, KUKA A, B, C deg."""
    orient_error_x: Mapped[float | None] = mapped_column(Float)
    orient_error_y: Mapped[float | None] = mapped_column(Float)
    orient_error_z: Mapped[float | None] = mapped_column(Float)
    """rotvec(R_measured . R_nominal^T) in degrees, base frame (docs/design.md)."""
    std_x: Mapped[float | None] = mapped_column(Float)
    std_y: Mapped[float | None] = mapped_column(Float)
    std_z: Mapped[float | None] = mapped_column(Float)
    temperature_c: Mapped[float | None] = mapped_column(Float)
    timestamp: Mapped[str | None] = mapped_column(String(64))


class AuditEntry(Base):
    """Every compensation answered or refused (append-only)."""

    __tablename__ = "audit_log"

    id: Mapped[int] = mapped_column(primary_key=True)
    robot_id: Mapped[int | None] = mapped_column(Integer, index=True)
    model_id: Mapped[int | None] = mapped_column(Integer)
    at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow, index=True)
    api_key_name: Mapped[str | None] = mapped_column(String(100))
    route: Mapped[str] = mapped_column(String(100))
    outcome: Mapped[str] = mapped_column(String(20))
    code: Mapped[str | None] = mapped_column(String(40))
    request: Mapped[dict] = mapped_column(SafeJSON(AUDIT_PAYLOAD_MAX_BYTES))
    response: Mapped[dict] = mapped_column(SafeJSON(AUDIT_PAYLOAD_MAX_BYTES))
    # written by the process that answered, so a replayed spool entry is stored once
    uuid: Mapped[str] = mapped_column(
        Uuid(as_uuid=False), unique=True, index=True, default=lambda: uuid4().hex
    )


class ErrorModelRow(Base):
    """A trained (or training) compensation model; the artifact is immutable once ready."""

    __tablename__ = "error_models"

    id: Mapped[int] = mapped_column(primary_key=True)
    robot_id: Mapped[int] = mapped_column(ForeignKey("robots.id"), index=True)
    kind: Mapped[str] = mapped_column(String(40))
    campaign_ids: Mapped[list] = mapped_column()
    params: Mapped[dict] = mapped_column(default=dict)
    status: Mapped[str] = mapped_column(String(20), default="queued", index=True)
    error: Mapped[str | None] = mapped_column(Text)
    metrics: Mapped[dict | None] = mapped_column()
    diagnostics: Mapped[dict | None] = mapped_column()
    trained_with: Mapped[dict | None] = mapped_column()
    correction_limit_mm: Mapped[float | None] = mapped_column(Float)
    training_seconds: Mapped[float | None] = mapped_column(Float)
    n_points: Mapped[int | None] = mapped_column(Integer)
    progress: Mapped[float] = mapped_column(Float, default=0.0, server_default="0")
    """Fraction of the training done (fit, then each cross-validation fold), 0..1."""
    artifact: Mapped[bytes | None] = mapped_column(LargeBinary)
    artifact_sha256: Mapped[str | None] = mapped_column(String(64))
    created_by: Mapped[str | None] = mapped_column(String(100))
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    started_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    finished_at: Mapped[datetime | None] = mapped_column(UTCDateTime)


class ActiveModel(Base):
    """The model a robot's /compensate uses when the request names none."""

    __tablename__ = "active_models"

    robot_id: Mapped[int] = mapped_column(ForeignKey("robots.id"), primary_key=True)
    model_id: Mapped[int] = mapped_column(ForeignKey("error_models.id"))
    activated_by: Mapped[str | None] = mapped_column(String(100))
    activated_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)


class ActivationHistory(Base):
    """Every change of a robot's active model (activate or rollback), append-only: the
    rollback target and the console's activation trail."""

    __tablename__ = "activation_history"

    id: Mapped[int] = mapped_column(primary_key=True)
    robot_id: Mapped[int] = mapped_column(ForeignKey("robots.id"), index=True)
    model_id: Mapped[int] = mapped_column(ForeignKey("error_models.id"))
    previous_model_id: Mapped[int | None] = mapped_column(Integer)
    action: Mapped[str] = mapped_column(String(20))
    by: Mapped[str | None] = mapped_column(String(100))
    at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)


class UiSession(Base):
    """A console login: the cookie holds a random token, this row its SHA-256 and the key
    the engineer logged in with (by hash, so a revoked key ends the session too)."""

    __tablename__ = "ui_sessions"

    id: Mapped[int] = mapped_column(primary_key=True)
    token_hash: Mapped[str] = mapped_column(String(64), unique=True)
    key_hash: Mapped[str] = mapped_column(String(64))
    name: Mapped[str] = mapped_column(String(100))
    role: Mapped[str] = mapped_column(String(20))
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    expires_at: Mapped[datetime] = mapped_column(UTCDateTime)
    revoked_at: Mapped[datetime | None] = mapped_column(UTCDateTime)


class KinematicCalibration(Base):
    """A kinematic identification run (job) and its result; never changes the robot record."""

    __tablename__ = "kinematic_calibrations"

    id: Mapped[int] = mapped_column(primary_key=True)
    robot_id: Mapped[int] = mapped_column(ForeignKey("robots.id"), index=True)
    campaign_ids: Mapped[list] = mapped_column()
    options: Mapped[dict] = mapped_column(default=dict)
    status: Mapped[str] = mapped_column(String(20), default="queued")
    error: Mapped[str | None] = mapped_column(Text)
    result: Mapped[dict | None] = mapped_column()
    identified_dh: Mapped[list | None] = mapped_column()
    identified_base: Mapped[list | None] = mapped_column()
    identified_tool: Mapped[list | None] = mapped_column()
    applied_robot_id: Mapped[int | None] = mapped_column(ForeignKey("robots.id"))
    created_by: Mapped[str | None] = mapped_column(String(100))
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    started_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    finished_at: Mapped[datetime | None] = mapped_column(UTCDateTime)


class AnalysisJob(Base):
    """A long-running analysis (TCP-uncertainty study...) with its progress and result."""

    __tablename__ = "analysis_jobs"

    id: Mapped[int] = mapped_column(primary_key=True)
    kind: Mapped[str] = mapped_column(String(40))
    robot_id: Mapped[int | None] = mapped_column(ForeignKey("robots.id"))
    params: Mapped[dict] = mapped_column(default=dict)
    status: Mapped[str] = mapped_column(String(20), default="queued")
    progress: Mapped[float] = mapped_column(Float, default=0.0)
    error: Mapped[str | None] = mapped_column(Text)
    result: Mapped[dict | None] = mapped_column()
    png: Mapped[bytes | None] = mapped_column(LargeBinary)
    created_by: Mapped[str | None] = mapped_column(String(100))
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    finished_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
