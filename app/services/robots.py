"""Robots, presets, base frames and regions."""

from __future__ import annotations

from functools import lru_cache
from typing import Any

import numpy as np
from sqlalchemy import func, select, update
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from app.calibration.base_frame import (
    BaseFrameFit,
    base_frame_from_axis_circles,
    base_frame_from_l_path,
    base_frame_from_targets,
)
from app.calibration.errors import CalibrationError
from app.calibration.region_tool import (
    region_tool_from_frame,
    region_tool_from_targets,
    tool_least_squares,
)
from app.calibration.tcp import tcp_four_point
from app.db.models import BaseFrame, Region, RegionTool, Robot
from app.errors import ProblemError, invalid, not_found
from app.kinematics import poses
from app.kinematics.dh import DHJoint, RobotKinematics, fk_dh
from app.kinematics.presets import PRESETS
from app.schemas.common import Pose
from app.schemas.robots import (
    BaseFrameCreate,
    BaseFrameOut,
    Bounds,
    DHRow,
    PresetOut,
    RegionCreate,
    RegionOut,
    RegionToolSet,
    RobotCreate,
    RobotOut,
)

IDENTITY_POSE = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
DEFAULT_LIMITS = [[-360.0, 360.0]] * 6


def dh_rows(kin: RobotKinematics) -> list[dict]:
    """A kinematic description as the robot record's JSON DH rows."""
    return [
        {
            "a": j.a,
            "d": j.d,
            "alpha": j.alpha,
            "theta_offset": j.theta_offset,
            "direction": j.direction,
            "beta": j.beta,
        }
        for j in kin.joints
    ]


def list_presets() -> list[PresetOut]:
    return [
        PresetOut(
            name=p.name,
            description=p.description,
            dh=[DHRow(**r) for r in dh_rows(p.kinematics)],
            joint_limits=[list(lim) for lim in p.kinematics.joint_limits_deg],
            default_tool=Pose.from_list(p.default_tool),
        )
        for p in PRESETS.values()
    ]


# ---------------------------------------------------------------- robots


def create_robot(*, db: Session, body: RobotCreate) -> Robot:
    dh: list[dict] | None = None
    limits: list[list[float]] | None = None
    tool: list[float] | None = None
    if body.preset is not None:
        preset = PRESETS.get(body.preset)
        if preset is None:
            raise invalid(["body", "preset"], f"unknown preset; known: {', '.join(PRESETS)}")
        dh = dh_rows(preset.kinematics)
        limits = [list(lim) for lim in preset.kinematics.joint_limits_deg]
        tool = list(preset.default_tool)
    if body.dh is not None:
        dh = [r.model_dump() for r in body.dh]
    if body.joint_limits is not None:
        limits = [list(map(float, lim)) for lim in body.joint_limits]
    if body.default_tool is not None:
        tool = body.default_tool.as_list()
    assert dh is not None
    row = Robot(
        name=body.name,
        version=1,
        preset=body.preset,
        dh=dh,
        joint_limits=limits or DEFAULT_LIMITS,
        default_tool=tool or IDENTITY_POSE,
        base=body.base.as_list() if body.base else IDENTITY_POSE,
    )
    db.add(row)
    try:
        db.flush()
    except IntegrityError as exc:
        db.rollback()
        raise ProblemError(409, f"a robot named {body.name!r} already exists") from exc
    return row


def get_robot(*, db: Session, robot_id: int) -> Robot:
    row = db.get(Robot, robot_id)
    if row is None:
        raise not_found("robot", robot_id)
    return row


def list_robots(*, db: Session) -> list[Robot]:
    return list(db.scalars(select(Robot).order_by(Robot.id)))


def current_base_frame(*, db: Session, robot_id: int) -> BaseFrame | None:
    return db.scalar(
        select(BaseFrame).where(BaseFrame.robot_id == robot_id, BaseFrame.is_current.is_(True))
    )


def robot_out(*, db: Session, robot: Robot) -> RobotOut:
    bf = current_base_frame(db=db, robot_id=robot.id)
    return RobotOut(
        id=robot.id,
        name=robot.name,
        version=robot.version,
        parent_id=robot.parent_id,
        preset=robot.preset,
        dh=[DHRow(**r) for r in robot.dh],
        joint_limits=robot.joint_limits,
        default_tool=Pose.from_list(robot.default_tool),
        base=Pose.from_list(robot.base),
        world_T_base=Pose.from_list(bf.world_T_base) if bf else None,
        created_at=robot.created_at,
    )


@lru_cache(maxsize=256)
def kinematics_from_key(key: tuple) -> RobotKinematics:
    dh, limits, base = key
    return RobotKinematics(
        joints=tuple(DHJoint(*row) for row in dh),
        joint_limits_deg=tuple(tuple(lim) for lim in limits),
        base_T_0=poses.pose_to_matrix(base),
    )


def kinematics_key(robot: Robot) -> tuple:
    """What a robot row's kinematics is made of (DH rows, limits, mounting), hashable."""
    dh = tuple(
        (
            r["a"],
            r["d"],
            r["alpha"],
            r.get("theta_offset", 0.0),
            r.get("direction", 1),
            r.get("beta", 0.0),
        )
        for r in robot.dh
    )
    limits = tuple(tuple(float(v) for v in lim) for lim in robot.joint_limits)
    return (dh, limits, tuple(robot.base))


def kinematics_of(robot: Robot) -> RobotKinematics:
    """The controller's kinematic model of a robot row, cached by its content."""
    return kinematics_from_key(kinematics_key(robot))


# ---------------------------------------------------------------- base frames


def _calibration_refusal(exc: CalibrationError, loc: list[str | int]) -> ProblemError:
    where = [*loc, exc.field] if exc.field else loc
    return ProblemError(
        422,
        f"{'.'.join(map(str, where))}: {exc.detail}",
        code=exc.code,
        errors=[{"loc": where, "msg": exc.detail}],
    )


def set_base_frame(
    *, db: Session, robot: Robot, body: BaseFrameCreate, created_by: str | None
) -> BaseFrame:
    diagnostics: dict[str, Any]
    if body.world_T_base is not None:
        world_T_base = body.world_T_base.as_list()
        method, diagnostics = "pose", {}
    elif body.l_path is not None or body.axis_circles is not None:
        world_T_base, method, diagnostics = _base_from_motions(robot, body)
    else:
        assert body.targets_platform and body.targets_world and body.platform_T_base
        try:
            fit = base_frame_from_targets(
                body.targets_platform,
                body.targets_world,
                poses.pose_to_matrix(body.platform_T_base.as_list()),
            )
        except CalibrationError as exc:
            raise _calibration_refusal(exc, ["body", "targets_platform"]) from None
        world_T_base = poses.matrix_to_pose(fit.world_T_base).tolist()
        residuals = fit.residuals_mm
        method = "targets"
        assert fit.world_T_P is not None
        diagnostics = {
            "world_T_platform": poses.matrix_to_pose(fit.world_T_P).tolist(),
            "platform_T_base": body.platform_T_base.as_list(),
            "residuals_mm": residuals.tolist(),
            "rms_mm": float(np.sqrt(np.mean(residuals**2))),
            "max_mm": float(residuals.max()),
        }
    db.execute(
        update(BaseFrame)
        .where(BaseFrame.robot_id == robot.id, BaseFrame.is_current.is_(True))
        .values(is_current=False)
    )
    row = BaseFrame(
        robot_id=robot.id,
        world_T_base=world_T_base,
        method=method,
        diagnostics=diagnostics,
        is_current=True,
        created_by=created_by,
    )
    db.add(row)
    db.flush()
    return row


def _base_from_motions(robot: Robot, body: BaseFrameCreate) -> tuple[list[float], str, dict]:
    """World_T_B from an L-shaped Cartesian path (ELM paper) or single-axis circles."""
    fit: BaseFrameFit
    if body.l_path is not None:
        lp = body.l_path
        try:
            fit = base_frame_from_l_path(
                lp.points_y_world, lp.points_z_world, lp.origin_world, lp.origin_base
            )
        except CalibrationError as exc:
            raise _calibration_refusal(exc, ["body", "l_path"]) from None
        method, extra = "l_path", {"yz_angle_deg": fit.yz_angle_deg}
    else:
        ac = body.axis_circles
        assert ac is not None
        try:
            fit = base_frame_from_axis_circles(
                kinematics_of(robot),
                ac.points_axis1_world,
                ac.axis1_deg,
                ac.points_axis2_world,
                ac.axis2_deg,
                ac.joints_axis2,
            )
        except CalibrationError as exc:
            raise _calibration_refusal(exc, ["body", "axis_circles"]) from None
        method, extra = "axis_circles", {}
    residuals = np.asarray(fit.residuals_mm, dtype=float)
    return (
        poses.matrix_to_pose(fit.world_T_base).tolist(),
        method,
        {"residuals_mm": residuals.tolist(), "rms_mm": fit.rms_mm, "max_mm": fit.max_mm, **extra},
    )


def tcp_calibration(*, robot: Robot, joints: list[list[float]], max_condition: float) -> dict:
    """XYZ 4-point: the TCP translation from >= 4 flange poses touching one point."""
    kin = kinematics_of(robot)
    q = np.asarray(joints, dtype=float)
    inside = kin.within_limits(q)
    if not np.all(inside):
        i = int(np.flatnonzero(~inside)[0])
        raise invalid(["body", "joints", i], "outside the joint limits")
    try:
        fit = tcp_four_point(fk_dh(kin, q), max_condition=max_condition)
    except CalibrationError as exc:
        raise _calibration_refusal(exc, ["body", "joints"]) from None
    tool = [*fit.tool_xyz_mm.tolist(), *robot.default_tool[3:]]
    return {
        "tool_xyz": fit.tool_xyz_mm.tolist(),
        "point_base": fit.point_base_mm.tolist(),
        "residuals_mm": np.asarray(fit.residuals_mm).tolist(),
        "rms_mm": fit.rms_mm,
        "condition_number": fit.condition_number,
        "tool": dict(zip("xyzabc", tool, strict=True)),
    }


def list_base_frames(*, db: Session, robot_id: int) -> list[BaseFrame]:
    return list(
        db.scalars(
            select(BaseFrame).where(BaseFrame.robot_id == robot_id).order_by(BaseFrame.id.desc())
        )
    )


def base_frame_out(row: BaseFrame) -> BaseFrameOut:
    return BaseFrameOut(
        id=row.id,
        robot_id=row.robot_id,
        world_T_base=Pose.from_list(row.world_T_base),
        method=row.method,
        is_current=row.is_current,
        diagnostics=row.diagnostics or {},
        created_by=row.created_by,
        created_at=row.created_at,
    )


# ---------------------------------------------------------------- regions


def create_region(*, db: Session, robot: Robot, body: RegionCreate) -> Region:
    row = Region(
        robot_id=robot.id,
        name=body.name,
        center=body.center.as_list(),
        max_angle_deg=body.max_angle_deg,
        bounds_min=body.bounds.min if body.bounds else None,
        bounds_max=body.bounds.max if body.bounds else None,
    )
    db.add(row)
    try:
        db.flush()
    except IntegrityError as exc:
        db.rollback()
        raise ProblemError(
            409, f"robot {robot.id} already has a region named {body.name!r}"
        ) from exc
    return row


def get_region(*, db: Session, robot: Robot, region_id: int) -> Region:
    row = db.get(Region, region_id)
    if row is None or row.robot_id != robot.id:
        raise not_found(f"region of robot {robot.id}", region_id)
    return row


def list_regions(*, db: Session, robot: Robot) -> list[Region]:
    return list(db.scalars(select(Region).where(Region.robot_id == robot.id).order_by(Region.id)))


def current_tool(region: Region) -> RegionTool | None:
    return region.tools[-1] if region.tools else None


def region_out(region: Region) -> RegionOut:
    tool = current_tool(region)
    lo, hi = region.bounds_min, region.bounds_max
    bounds = Bounds(min=lo, max=hi) if lo is not None and hi is not None else None
    return RegionOut(
        id=region.id,
        robot_id=region.robot_id,
        name=region.name,
        center=Pose.from_list(region.center),
        max_angle_deg=region.max_angle_deg,
        bounds=bounds,
        tool=Pose.from_list(tool.WR_T_TDR) if tool else None,
        tool_method=tool.method if tool else None,
        tool_diagnostics=tool.diagnostics if tool else None,
        tool_by=tool.created_by if tool else None,
        tool_at=tool.created_at if tool else None,
        created_at=region.created_at,
    )


def set_region_tool(
    *, db: Session, robot: Robot, region: Region, body: RegionToolSet, created_by: str | None
) -> RegionTool:
    """Store a new WR_T_TDR for the region (Li et al. 2023, eq. 20-21)."""
    diagnostics: dict = {}
    kin = kinematics_of(robot)
    if body.tool is not None:
        tool, method = body.tool.as_list(), "pose"
    elif body.campaign_id is not None:
        tool, method, diagnostics = _tool_from_campaign(db, robot, kin, body.campaign_id)
    else:
        bf = current_base_frame(db=db, robot_id=robot.id)
        if bf is None:
            raise ProblemError(409, f"robot {robot.id} has no base frame; POST base-frame first")
        joints = np.asarray(body.joints, dtype=float)
        if not kin.within_limits(joints):
            raise invalid(["body", "joints"], "outside the robot's joint limits")
        base_T_W = fk_dh(kin, joints)
        world_T_base = poses.pose_to_matrix(bf.world_T_base)
        assert body.joints is not None  # RegionToolSet: the other ways need joints
        diagnostics = {"base_frame_id": bf.id, "joints": list(body.joints)}
        if body.measured_tcp_world is not None:
            world_T_TDR = poses.pose_to_matrix(body.measured_tcp_world.as_list())
            WR_T_TDR = region_tool_from_frame(world_T_base, base_T_W, world_T_TDR)
            method = "measured_frame"
        else:
            assert body.targets_tool is not None and body.targets_world is not None
            try:
                WR_T_TDR, rigid = region_tool_from_targets(
                    world_T_base, base_T_W, body.targets_tool, body.targets_world
                )
            except CalibrationError as exc:
                raise _calibration_refusal(exc, ["body", "targets_tool"]) from None
            method = "targets"
            diagnostics |= {
                "residuals_mm": rigid.residuals_mm.tolist(),
                "rms_mm": rigid.rms_mm,
                "max_mm": rigid.max_mm,
            }
        tool = poses.matrix_to_pose(WR_T_TDR, ref_pose=robot.default_tool).tolist()
    row = RegionTool(
        region_id=region.id,
        WR_T_TDR=tool,
        method=method,
        diagnostics=diagnostics,
        created_by=created_by,
    )
    db.add(row)
    db.flush()
    db.refresh(region)
    return row


def _tool_from_campaign(
    db: Session, robot: Robot, kin: RobotKinematics, campaign_id: int
) -> tuple[list[float], str, dict]:
    """Tool translation fitted over a campaign's position measurements (rotation kept)."""
    from app.db.models import Campaign
    from app.services.campaigns import campaign_arrays

    c = db.get(Campaign, campaign_id)
    if c is None or c.robot_id != robot.id:
        raise invalid(
            ["body", "campaign_id"], f"campaign {campaign_id} does not exist for robot {robot.id}"
        )
    data = campaign_arrays(db=db, campaign_id=campaign_id)
    if len(data["joints"]) == 0:
        raise invalid(["body", "campaign_id"], f"campaign {campaign_id} has no measurements")
    try:
        fit = tool_least_squares(
            kin, data["joints"], data["measured"], poses.pose_to_matrix(c.tool), fit="translation"
        )
    except CalibrationError as exc:
        raise _calibration_refusal(exc, ["body", "campaign_id"]) from None
    diagnostics = {
        "campaign_id": campaign_id,
        "fitted": fit.fitted,
        "kept": fit.kept,
        "std": fit.std,
        "condition_number": fit.condition_number,
        "rms_mm": fit.rms_mm,
        "max_mm": fit.max_mm,
        "note": fit.note,
    }
    return poses.matrix_to_pose(fit.W_T_T, ref_pose=c.tool).tolist(), "campaign_fit", diagnostics


def region_count(*, db: Session, robot_id: int) -> int:
    return int(db.scalar(select(func.count(Region.id)).where(Region.robot_id == robot_id)) or 0)
