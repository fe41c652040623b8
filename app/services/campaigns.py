"""Campaigns and their measurements (uploads are stored completely or not at all)."""

from __future__ import annotations

import csv
import io
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray
from sqlalchemy import func, insert, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from app.db.models import Campaign, Measurement, Region, Robot
from app.errors import ProblemError, invalid, not_found
from app.kinematics import poses
from app.schemas.campaigns import (
    CampaignCreate,
    CampaignOut,
    CampaignRegistration,
    ErrorStats,
    MeasurementUpload,
    PointOut,
    RegionRef,
)
from app.schemas.common import MAX_LENGTH_MM, TEMPERATURE_RANGE_C, Pose, has_control_characters
from app.services import robots as robot_service
from app.services.kinematics import kinematic_model, tcp_positions

CSV_COLUMNS = ("j1", "j2", "j3", "j4", "j5", "j6", "x", "y", "z")
MAX_LABEL = 200
"""Length of ``measurements.label``."""
MAX_TIMESTAMP = 64
"""Length of ``measurements.timestamp``."""
IMPLAUSIBLE_ERROR_MM = 50.0
"""A positioning error |measured - nominal| above this is physically implausible for a
calibrated industrial robot (uncompensated errors are a few mm, a bad base frame or tool a few
tens): such points are counted in the campaign's stats (``implausible_count``) so the console
can show them. They are kept, not refused: the engineer decides (wrong tool, wrong frame)."""


def create_campaign(*, db: Session, body: CampaignCreate, created_by: str | None) -> Campaign:
    robot = db.get(Robot, body.robot_id)
    if robot is None:
        raise invalid(["body", "robot_id"], f"robot {body.robot_id} does not exist")
    tool_region_id = None
    if body.tool == "default":
        tool, source = list(robot.default_tool), "default"
    elif isinstance(body.tool, RegionRef):
        region = _region_of(db, robot, body.tool.region_id, ["body", "tool", "region_id"])
        current = robot_service.current_tool(region)
        if current is None:
            raise ProblemError(
                409, f"region {region.id} ({region.name}) has no calibrated tool yet"
            )
        tool, source, tool_region_id = list(current.WR_T_TDR), "region", region.id
    else:
        tool, source = body.tool.as_list(), "pose"
    region_id = body.region_id if body.region_id is not None else tool_region_id
    if region_id is not None:
        _region_of(db, robot, region_id, ["body", "region_id"])
    base_frame_id = None
    world_T_base: list[float] | None
    if body.world_T_base is not None:
        world_T_base = body.world_T_base.as_list()
    else:
        bf = robot_service.current_base_frame(db=db, robot_id=robot.id)
        world_T_base = list(bf.world_T_base) if bf else None
        base_frame_id = bf.id if bf else None
    row = Campaign(
        robot_id=robot.id,
        name=body.name,
        tool=tool,
        tool_source=source,
        tool_region_id=tool_region_id,
        region_id=region_id,
        world_T_base=world_T_base,
        base_frame_id=base_frame_id,
        notes=body.notes,
        created_by=created_by,
    )
    db.add(row)
    try:
        db.flush()
    except IntegrityError as exc:
        db.rollback()
        raise ProblemError(
            409, f"robot {robot.id} already has a campaign named {body.name!r}"
        ) from exc
    return row


def _region_of(db: Session, robot: Robot, region_id: int, loc: list[str | int]) -> Region:
    region = db.get(Region, region_id)
    if region is None or region.robot_id != robot.id:
        raise invalid(loc, f"region {region_id} does not exist for robot {robot.id}")
    return region


def get_campaign(*, db: Session, campaign_id: int, for_update: bool = False) -> Campaign:
    if for_update:
        row = db.scalar(select(Campaign).where(Campaign.id == campaign_id).with_for_update())
    else:
        row = db.get(Campaign, campaign_id)
    if row is None:
        raise not_found("campaign", campaign_id)
    return row


def list_campaigns(*, db: Session, robot_id: int | None) -> list[Campaign]:
    q = select(Campaign).where(Campaign.archived.is_(False)).order_by(Campaign.id)
    if robot_id is not None:
        q = q.where(Campaign.robot_id == robot_id)
    return list(db.scalars(q))


def archive_campaign(*, db: Session, campaign: Campaign) -> None:
    campaign.archived = True


def error_stats(*, db: Session, campaign_id: int) -> ErrorStats:
    rows = db.execute(
        select(Measurement.seq, Measurement.error_x, Measurement.error_y, Measurement.error_z)
        .where(Measurement.campaign_id == campaign_id)
        .order_by(Measurement.seq)
    ).all()
    if not rows:
        return ErrorStats(count=0, mean_mm=None, max_mm=None, rms_mm=None)
    table = np.asarray(rows, dtype=float)
    norms = np.linalg.norm(table[:, 1:], axis=1)
    ori_rows = db.execute(
        select(
            Measurement.orient_error_x,
            Measurement.orient_error_y,
            Measurement.orient_error_z,
            Measurement.j1,
            Measurement.j2,
            Measurement.j3,
            Measurement.j4,
            Measurement.j5,
            Measurement.j6,
        )
        .where(Measurement.campaign_id == campaign_id)
        .where(Measurement.orient_error_x.is_not(None))
    ).all()
    ori: dict[str, Any] = {}
    if ori_rows:
        arr = np.asarray(ori_rows, dtype=float)
        ang = np.linalg.norm(arr[:, :3], axis=1)
        ori = {
            "orientation_count": len(ang),
            "orientation_mean_deg": float(ang.mean()),
            "orientation_max_deg": float(ang.max()),
            "orientation_rms_deg": float(np.sqrt(np.mean(ang**2))),
            **_perpendicularity(db, campaign_id, arr[:, 3:], arr[:, :3]),
        }
    implausible = np.flatnonzero(~(norms <= IMPLAUSIBLE_ERROR_MM))  # NaN counts as implausible
    warnings = []
    if len(implausible):
        warnings.append(
            f"{len(implausible)} of {len(norms)} points have |error| > {IMPLAUSIBLE_ERROR_MM:g} "
            f"mm (largest {float(np.nanmax(norms)):.1f} mm): check the campaign's tool and "
            "base frame"
        )
    return ErrorStats(
        count=len(norms),
        mean_mm=float(norms.mean()),
        max_mm=float(norms.max()),
        rms_mm=float(np.sqrt(np.mean(norms**2))),
        implausible_count=len(implausible),
        implausible_limit_mm=IMPLAUSIBLE_ERROR_MM,
        implausible_first_seq=int(table[implausible[0], 0]) if len(implausible) else None,
        warnings=warnings,
        **ori,
    )


def _perpendicularity(
    db: Session, campaign_id: int, joints: NDArray[np.float64], omega: NDArray[np.float64]
) -> dict[str, float]:
    """Perpendicularity error (deg) of 6-DoF points: the angle between the measured tool
    working axis (the robot's 840D convention, KUKA X by default) and the nominal one."""
    from app.compensation.orientation import perpendicularity_deg
    from app.services.training import tool_axis_of

    campaign = db.get(Campaign, campaign_id)
    robot = None if campaign is None else db.get(Robot, campaign.robot_id)
    if campaign is None or robot is None:
        return {}
    R_nom = kinematic_model(robot).fk(joints, poses.pose_to_matrix(campaign.tool))[:, :3, :3]
    perp = perpendicularity_deg(omega, R_nom, tool_axis_of(robot))
    return {
        "perpendicularity_mean_deg": float(perp.mean()),
        "perpendicularity_max_deg": float(perp.max()),
    }


def campaign_out(*, db: Session, campaign: Campaign, with_stats: bool = False) -> CampaignOut:
    def pose(v: list[float] | None) -> Pose | None:
        return Pose.from_list(v) if v is not None else None

    return CampaignOut(
        id=campaign.id,
        robot_id=campaign.robot_id,
        name=campaign.name,
        tool=Pose.from_list(campaign.tool),
        tool_source=campaign.tool_source,
        tool_region_id=campaign.tool_region_id,
        region_id=campaign.region_id,
        world_T_base=pose(campaign.world_T_base),
        notes=campaign.notes,
        point_count=campaign.point_count,
        archived=campaign.archived,
        created_by=campaign.created_by,
        created_at=campaign.created_at,
        errors=error_stats(db=db, campaign_id=campaign.id) if with_stats else None,
        registration=(
            CampaignRegistration.model_validate(campaign.registration)
            if campaign.registration
            else None
        ),
    )


# ---------------------------------------------------------------- uploads


def parse_csv(
    text: str, *, angle_unit: str, max_points: int
) -> tuple[NDArray[np.float64], NDArray[np.float64], list[str | None]]:
    """CSV with header ``j1..j6,x,y,z[,label]`` -> joints (deg), points, labels.

    Errors name the line (1-based, header = line 1) and the column.
    """
    reader = csv.reader(io.StringIO(text, newline=""))
    try:
        return _parse_csv_rows(reader, angle_unit=angle_unit, max_points=max_points)
    except csv.Error as exc:
        raise invalid(["body", f"line {reader.line_num}"], f"malformed CSV: {exc}") from None


def _csv_number(raw: str, col: str, lineno: int) -> float:
    """One CSV cell as a finite number (positions within +-MAX_LENGTH_MM); 422 naming the line
    and column otherwise."""
    cell = raw.strip()
    try:
        v = float(cell)
    except ValueError:
        raise invalid(["body", f"line {lineno}", col], f"{cell!r} is not a number") from None
    if not math.isfinite(v):
        raise invalid(["body", f"line {lineno}", col], f"{cell!r} is not finite")
    if col in ("x", "y", "z") and abs(v) > MAX_LENGTH_MM:
        raise invalid(
            ["body", f"line {lineno}", col], f"{cell} mm is beyond +-{MAX_LENGTH_MM:g} mm"
        )
    return v


def _parse_csv_rows(
    reader: Any, *, angle_unit: str, max_points: int
) -> tuple[NDArray[np.float64], NDArray[np.float64], list[str | None]]:
    try:
        header = [h.strip().lower() for h in next(reader)]
    except StopIteration:
        raise invalid(["body"], "empty CSV: expected a header j1..j6,x,y,z[,label]") from None
    missing = [c for c in CSV_COLUMNS if c not in header]
    if missing:
        raise invalid(["body", "header"], f"missing column(s) {', '.join(missing)}")
    unknown = [h for h in header if h not in (*CSV_COLUMNS, "label")]
    if unknown:
        raise invalid(["body", "header"], f"unknown column(s) {', '.join(unknown)}")
    idx = [header.index(c) for c in CSV_COLUMNS]
    label_idx = header.index("label") if "label" in header else None
    values: list[list[float]] = []
    labels: list[str | None] = []
    for lineno, row in enumerate(reader, start=2):
        if not row or all(not cell.strip() for cell in row):
            continue
        if len(row) != len(header):
            raise invalid(
                ["body", f"line {lineno}"], f"has {len(row)} cells, the header has {len(header)}"
            )
        values.append(
            [_csv_number(row[i], col, lineno) for col, i in zip(CSV_COLUMNS, idx, strict=True)]
        )
        label = row[label_idx].strip() or None if label_idx is not None else None
        if label is not None and len(label) > MAX_LABEL:
            # the column is VARCHAR(200): PostgreSQL would refuse the insert with a 500
            raise invalid(
                ["body", f"line {lineno}", "label"], f"longer than {MAX_LABEL} characters"
            )
        if label is not None and has_control_characters(label):
            # as the JSON upload's Label type: PostgreSQL text cannot hold NUL
            raise invalid(
                ["body", f"line {lineno}", "label"], "must not contain control characters"
            )
        labels.append(label)
        if len(values) > max_points:
            raise ProblemError(413, f"more than {max_points} points in one upload")
    if not values:
        raise invalid(["body"], "the CSV has a header but no points")
    arr = np.asarray(values, dtype=float)
    joints = arr[:, :6]
    if angle_unit == "rad":
        joints = np.degrees(joints)
    return joints, arr[:, 6:9], labels


def parse_json(
    body: MeasurementUpload, *, max_points: int
) -> tuple[NDArray[np.float64], NDArray[np.float64], list[str | None]]:
    if len(body.points) > max_points:
        raise ProblemError(413, f"more than {max_points} points in one upload")
    joints = np.asarray([p.joints for p in body.points], dtype=float)
    pts = np.asarray([p.measured for p in body.points], dtype=float)
    return joints, pts, [p.label for p in body.points]


def json_extras(body: MeasurementUpload) -> dict[str, Any]:
    """The optional columns of a JSON upload as ``store_measurements`` keyword arguments; each
    is given for every point or for none (422 naming the first point without it)."""
    out: dict[str, Any] = {}
    for field, kwarg in (
        ("measured_abc", "raw_abc_deg"),
        ("std", "std_mm"),
        ("temperature_c", "temperature_c"),
        ("timestamp", "timestamps"),
    ):
        values = [getattr(p, field) for p in body.points]
        have = [v is not None for v in values]
        if not any(have):
            continue
        if not all(have):
            i = have.index(False)
            raise invalid(
                ["body", "points", i, field], "given for some points: give it for every point"
            )
        out[kwarg] = values if field == "timestamp" else np.asarray(values, dtype=float)
    return out


def store_measurements(
    *,
    db: Session,
    campaign: Campaign,
    frame: str,
    joints_deg: NDArray[np.float64],
    raw_xyz: NDArray[np.float64],
    labels: list[str | None] | tuple[str | None, ...],
    raw_abc_deg: NDArray[np.float64] | None = None,
    std_mm: NDArray[np.float64] | None = None,
    temperature_c: NDArray[np.float64] | None = None,
    timestamps: list[str] | tuple[str, ...] | None = None,
    point_loc: Any = None,
) -> int:
    """Validate everything, then insert all rows in the caller's transaction.

    Optional 6-DoF / tracker columns (one row per point): ``raw_abc_deg`` the measured
    orientation in ``frame`` (KUKA A, B, C deg), stored in the base frame with its orientation
    error rotvec(R_measured . R_nominal^T) (deg, base frame; needs the campaign tool's full
    rotation); ``std_mm`` per-axis position std (as measured); ``temperature_c``;
    ``timestamps`` text. ``point_loc(i)`` names point i in error locations (default
    ``["body", "points", i]``).
    """
    loc_of = point_loc or (lambda i: ["body", "points", i])
    if campaign.archived:
        raise ProblemError(409, f"campaign {campaign.id} is archived")
    check_physical(
        loc_of,
        raw_xyz=raw_xyz,
        std_mm=std_mm,
        temperature_c=temperature_c,
        is_json=point_loc is None,
    )
    robot = db.get(Robot, campaign.robot_id)
    assert robot is not None
    kin = robot_service.kinematics_of(robot)
    inside = kin.within_limits(joints_deg)
    if not np.all(inside):
        bad = int(np.flatnonzero(~inside)[0])
        raise invalid(
            [*loc_of(bad), "joints"],
            f"{joints_deg[bad].tolist()} is outside the joint limits {kin.limits.tolist()}",
        )
    if frame == "world":
        if campaign.world_T_base is None:
            raise ProblemError(
                409,
                f"campaign {campaign.id} has no base frame to map world points: calibrate the "
                "robot's base frame before creating the campaign, give world_T_base, or upload "
                "with frame=base",
            )
        base_T_world = poses.invert(poses.pose_to_matrix(campaign.world_T_base))
        measured = poses.transform_points(base_T_world, raw_xyz)
    else:
        base_T_world = np.eye(4)
        measured = raw_xyz
    n = len(joints_deg)
    extra: dict[str, list[Any]] = {}
    if raw_abc_deg is not None:
        T_nom = kinematic_model(robot).fk(joints_deg, poses.pose_to_matrix(campaign.tool))
        nominal = T_nom[:, :3, 3]
        R_meas = base_T_world[:3, :3] @ poses.rotation_from_abc(raw_abc_deg).as_matrix()
        abc = poses.abc_from_matrix(R_meas)
        ori = poses.rotvec_error_deg(R_meas, T_nom[:, :3, :3])
        for k, name in enumerate("abc"):
            extra[f"measured_{name}"] = abc[:, k].tolist()
        for k, name in enumerate("xyz"):
            extra[f"orient_error_{name}"] = ori[:, k].tolist()
    else:
        nominal = tcp_positions(robot, joints_deg, campaign.tool)
    if std_mm is not None:
        for k, name in enumerate("xyz"):
            extra[f"std_{name}"] = np.asarray(std_mm, dtype=float)[:, k].tolist()
    if temperature_c is not None:
        extra["temperature_c"] = np.asarray(temperature_c, dtype=float).reshape(n).tolist()
    if timestamps is not None:
        extra["timestamp"] = list(timestamps)
    error = measured - nominal
    start = campaign.point_count
    rows = [
        {
            "campaign_id": campaign.id,
            "seq": start + i,
            "label": labels[i],
            "frame": frame,
            "j1": q[0],
            "j2": q[1],
            "j3": q[2],
            "j4": q[3],
            "j5": q[4],
            "j6": q[5],
            "raw_x": r[0],
            "raw_y": r[1],
            "raw_z": r[2],
            "measured_x": m[0],
            "measured_y": m[1],
            "measured_z": m[2],
            "nominal_x": nom[0],
            "nominal_y": nom[1],
            "nominal_z": nom[2],
            "error_x": e[0],
            "error_y": e[1],
            "error_z": e[2],
            **{k: v[i] for k, v in extra.items()},
        }
        for i, (q, r, m, nom, e) in enumerate(
            zip(
                joints_deg.tolist(),
                raw_xyz.tolist(),
                measured.tolist(),
                nominal.tolist(),
                error.tolist(),
                strict=True,
            )
        )
    ]
    db.execute(insert(Measurement), rows)
    campaign.point_count = start + len(rows)
    return len(rows)


def check_physical(
    loc_of: Any,
    *,
    raw_xyz: NDArray[np.float64],
    std_mm: NDArray[np.float64] | None,
    temperature_c: NDArray[np.float64] | None,
    is_json: bool = False,
) -> None:
    """422 naming the first point whose values are not physical: a coordinate beyond
    +-MAX_LENGTH_MM, a negative (or absurd) std, a temperature outside TEMPERATURE_RANGE_C.
    Every upload path (JSON, CSV, tracker files) passes here before anything is stored."""
    lo, hi = TEMPERATURE_RANGE_C
    checks: list[tuple[str, Any, Any, str]] = [
        (
            "measured",
            raw_xyz,
            lambda v: np.abs(v) <= MAX_LENGTH_MM,
            f"beyond +-{MAX_LENGTH_MM:g} mm",
        ),
    ]
    if std_mm is not None:
        checks.append(
            ("std", std_mm, lambda v: (v >= 0) & (v <= MAX_LENGTH_MM), "a std must be >= 0 mm")
        )
    if temperature_c is not None:
        checks.append(
            (
                "temperature_c",
                temperature_c,
                lambda v: (v >= lo) & (v <= hi),
                f"outside the physical range [{lo:g}, {hi:g}] deg C",
            )
        )
    for name, values, ok_of, why in checks:
        a = np.asarray(values, dtype=float)
        ok = ok_of(a)
        if np.all(ok):
            continue
        bad = np.argwhere(~ok)[0]
        i = int(bad[0])
        loc = [*loc_of(i), name]
        if a.ndim == 2 and is_json:
            loc.append(int(bad[1]))
        raise invalid(loc, f"{a[tuple(bad)]!r}: {why}")


def list_measurements(
    *, db: Session, campaign: Campaign, offset: int, limit: int
) -> tuple[int, list[PointOut]]:
    total = int(
        db.scalar(select(func.count(Measurement.id)).where(Measurement.campaign_id == campaign.id))
        or 0
    )
    rows = db.scalars(
        select(Measurement)
        .where(Measurement.campaign_id == campaign.id)
        .order_by(Measurement.seq)
        .offset(offset)
        .limit(limit)
    )
    points = [
        PointOut(
            seq=m.seq,
            label=m.label,
            frame=m.frame,
            joints=[m.j1, m.j2, m.j3, m.j4, m.j5, m.j6],
            raw=[m.raw_x, m.raw_y, m.raw_z],
            measured=[m.measured_x, m.measured_y, m.measured_z],
            nominal=[m.nominal_x, m.nominal_y, m.nominal_z],
            error=[m.error_x, m.error_y, m.error_z],
            measured_abc=_opt3(m.measured_a, m.measured_b, m.measured_c),
            orientation_error=_opt3(m.orient_error_x, m.orient_error_y, m.orient_error_z),
            std=_opt3(m.std_x, m.std_y, m.std_z),
            temperature_c=m.temperature_c,
            timestamp=m.timestamp,
        )
        for m in rows
    ]
    return total, points


def _opt3(a: float | None, b: float | None, c: float | None) -> list[float] | None:
    return None if a is None or b is None or c is None else [a, b, c]


def campaign_arrays(*, db: Session, campaign_id: int) -> dict[str, NDArray[np.float64]]:
    """All points of a campaign as arrays (joints deg, measured/nominal/error mm, base frame;
    ``orientation_error`` (n, 3) rotvec deg, base frame, NaN rows for position-only points)."""
    rows = db.execute(
        select(
            Measurement.j1,
            Measurement.j2,
            Measurement.j3,
            Measurement.j4,
            Measurement.j5,
            Measurement.j6,
            Measurement.measured_x,
            Measurement.measured_y,
            Measurement.measured_z,
            Measurement.nominal_x,
            Measurement.nominal_y,
            Measurement.nominal_z,
            Measurement.orient_error_x,
            Measurement.orient_error_y,
            Measurement.orient_error_z,
        )
        .where(Measurement.campaign_id == campaign_id)
        .order_by(Measurement.seq)
    ).all()
    # None (a point without a measured orientation) becomes NaN
    a = np.asarray(rows, dtype=float).reshape(-1, 15)
    return {
        "joints": a[:, :6],
        "measured": a[:, 6:9],
        "nominal": a[:, 9:12],
        "error": a[:, 6:9] - a[:, 9:12],
        "orientation_error": a[:, 12:15],
    }
