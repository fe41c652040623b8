"""Tracker-file imports into a campaign: parse (app.imports), optionally estimate the campaign's
base frame and tool from the file's own points (app.calibration.registration), then store every
point with its nominal and errors (app.services.campaigns.store_measurements). All or nothing:
a refused import changes neither the campaign nor its measurements.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from pydantic import ValidationError
from sqlalchemy.orm import Session

from app.calibration.errors import CalibrationError
from app.calibration.registration import Registration, register_campaign
from app.db.models import Campaign, Robot
from app.errors import ProblemError, invalid, problem_from_validation
from app.imports import ImportedPoints, ImportFormatError, parse_import
from app.kinematics import poses
from app.schemas.campaigns import CampaignRegistration
from app.schemas.common import has_control_characters
from app.schemas.imports import (
    SERVICE_OPTION_KEYS,
    ImportColumns,
    ImportFormat,
    ImportResult,
    ImportServiceOptions,
    ImportTimings,
    RegisterOptions,
)
from app.services import campaigns as campaign_service
from app.services import robots as robot_service

FORMATS: tuple[ImportFormat, ...] = ("ipa", "spatial-analyzer", "generic-csv")


@dataclass(frozen=True)
class ImportPlan:
    """What the service does with an import, decided from the options and the campaign."""

    frame: Literal["world", "base"]
    register: RegisterOptions | None


def split_options(options: Mapping[str, Any]) -> tuple[ImportServiceOptions, dict[str, Any]]:
    """``options`` -> (the service's options, the parser's options); 422 on bad service keys."""
    own = {k: options[k] for k in SERVICE_OPTION_KEYS if k in options}
    rest = {k: v for k, v in options.items() if k not in SERVICE_OPTION_KEYS}
    try:
        return ImportServiceOptions.model_validate(own), rest
    except ValidationError as exc:
        raise problem_from_validation(exc.errors(include_url=False), ["options"]) from None


def format_problem(exc: ImportFormatError) -> ProblemError:
    """422 naming line and column of each problem (file problems under ``file``, spec/option
    problems under ``options``)."""
    errors: list[dict[str, Any]] = []
    for issue in exc.issues:
        if issue.line is None:
            loc: list[str | int] = ["options"] if issue.column != "format" else ["query"]
            if issue.column is not None:
                loc.append(issue.column)
        else:
            loc = ["file", f"line {issue.line}"]
            if issue.column is not None:
                loc.append(issue.column)
        errors.append({"loc": loc, "msg": issue.reason, "type": "import_format"})
    return ProblemError(422, str(exc), errors=errors, title="File cannot be imported")


def parse(format: str, data: bytes, parser_options: Mapping[str, Any]) -> ImportedPoints:
    if not data.strip():
        raise invalid(["file"], "the file is empty")
    try:
        return parse_import(format, data, parser_options)
    except ImportFormatError as exc:
        raise format_problem(exc) from None
    except UnicodeDecodeError:
        raise invalid(["file"], "neither UTF-8 nor Windows-1252 text") from None
    except (ValueError, TypeError, OverflowError) as exc:
        # a parser's own checks name line and column; this is the net under them, so that a
        # file it did not foresee is still a 422 and never a 500
        raise invalid(["file"], f"cannot be imported: {type(exc).__name__}: {exc}") from None


def plan(*, campaign: Campaign, opts: ImportServiceOptions) -> ImportPlan:
    """Whether to register: explicitly asked, or by default when the campaign has no base
    frame yet and the points are world points (the tracker's frame is unknown until fitted)."""
    reg = opts.register_
    if reg is None:
        reg = campaign.world_T_base is None and opts.frame == "world"
    if reg is False:
        return ImportPlan(opts.frame, None)
    ro = RegisterOptions() if reg is True else reg
    assert isinstance(ro, RegisterOptions)
    if opts.frame != "world":
        raise invalid(
            ["options", "register"],
            "registration estimates World_T_base from world points: use frame 'world'",
        )
    if campaign.point_count > 0:
        raise ProblemError(
            409,
            f"campaign {campaign.id} already has {campaign.point_count} points measured with "
            "its current base frame; register on an import into an empty campaign",
        )
    if ro.tool is None:
        # a region's calibrated tool is what the controller runs there: keep the copy
        ro = ro.model_copy(update={"tool": campaign.tool_source != "region"})
    if not ro.base and campaign.world_T_base is None:
        raise invalid(
            ["options", "register", "base"],
            f"campaign {campaign.id} has no World_T_base to keep: estimate it (base: true)",
        )
    if not ro.base and not ro.tool:
        raise invalid(["options", "register"], "nothing to estimate (base and tool are false)")
    return ImportPlan(opts.frame, ro)


def _pose(T: np.ndarray) -> dict[str, float]:
    return dict(zip("xyzabc", (float(v) for v in poses.matrix_to_pose(T)), strict=True))


def registration_record(
    reg: Registration, *, fmt: str, ro: RegisterOptions, initial_base: list | None, tool0: list
) -> dict[str, Any]:
    """The JSON stored in ``campaigns.registration`` (schema CampaignRegistration)."""
    s = reg.summary()
    rec = {
        "method": "register_campaign",
        "format": fmt,
        "world_T_base": _pose(reg.world_T_base),
        "tool": _pose(reg.tool),
        "initial_world_T_base": (
            dict(zip("xyzabc", initial_base, strict=True)) if initial_base else None
        ),
        "initial_tool": dict(zip("xyzabc", tool0, strict=True)),
        "estimated": s["estimated"],
        "std": s["std"],
        "residual_before_mm": s["residual_before_mm"],
        "residual_mm": s["residual_mm"],
        "orientation_residual_deg": s["orientation_residual_deg"],
        "orientation_weight_mm_per_deg": s["orientation_weight_mm_per_deg"],
        "condition_number": s["condition_number"],
        "n_points": s["n_points"],
        "iterations": s["iterations"],
        "seconds": s["seconds"],
        "loss": ro.loss,
        "warnings": s["warnings"],
    }
    return CampaignRegistration.model_validate(rec).model_dump(mode="json")


def _register(
    *, db: Session, campaign: Campaign, pts: ImportedPoints, ro: RegisterOptions
) -> dict[str, Any]:
    """Fit World_T_base (and the tool) to the file's world points; set the campaign's copies."""
    robot = db.get(Robot, campaign.robot_id)
    assert robot is not None
    kin = robot_service.kinematics_of(robot)
    initial_base = list(campaign.world_T_base) if campaign.world_T_base is not None else None
    tool0 = list(campaign.tool)
    try:
        reg = register_campaign(
            kin,
            pts.joints_deg,
            pts.measured_xyz_mm,
            initial_tool=poses.pose_to_matrix(tool0),
            measured_world_abc_deg=pts.measured_abc_deg,
            initial_world_T_base=(
                poses.pose_to_matrix(initial_base) if initial_base is not None else None
            ),
            estimate_base=ro.base,
            estimate_tool=bool(ro.tool),
            orientation_weight_mm_per_deg=ro.orientation_weight_mm_per_deg,
            loss=ro.loss,
            f_scale_mm=ro.f_scale_mm,
        )
    except CalibrationError as exc:
        where = ["file", exc.field] if exc.field else ["file"]
        raise ProblemError(
            422,
            f"registration of the campaign's base frame/tool failed: {exc.detail}",
            code=exc.code,
            errors=[{"loc": where, "msg": exc.detail}],
        ) from None
    rec = registration_record(reg, fmt=pts.format, ro=ro, initial_base=initial_base, tool0=tool0)
    campaign.world_T_base = poses.matrix_to_pose(reg.world_T_base).tolist()
    campaign.base_frame_id = None  # its own estimate, no longer the robot's base frame copy
    if ro.tool:
        campaign.tool = poses.matrix_to_pose(reg.tool).tolist()
        campaign.tool_source = "registered"
    campaign.registration = rec
    return rec


def _check_text(pts: ImportedPoints) -> None:
    """Text columns must fit the table (VARCHAR) and hold no control characters (PostgreSQL
    text cannot hold NUL; the JSON and CSV uploads refuse them too): say which line instead of
    a database 500."""
    for name, values, limit in (
        ("label", pts.labels, campaign_service.MAX_LABEL),
        ("timestamp", pts.timestamps, campaign_service.MAX_TIMESTAMP),
    ):
        if values is None:
            continue
        for i, v in enumerate(values):
            if len(v) > limit:
                raise invalid(
                    ["file", f"line {int(pts.line_numbers[i])}", name],
                    f"longer than {limit} characters",
                )
            if has_control_characters(v) or not _encodable(v):
                raise invalid(
                    ["file", f"line {int(pts.line_numbers[i])}", name],
                    "must not contain control characters (tab, newline, NUL, ...)",
                )


def _encodable(text: str) -> bool:
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        return False
    return True


def import_file(
    *,
    db: Session,
    campaign: Campaign,
    format: str,
    data: bytes,
    options: Mapping[str, Any],
    max_points: int,
) -> ImportResult:
    """Parse ``data`` in ``format``, register when asked (or when the campaign has no base
    frame), store every point; nothing is stored when anything fails. The caller commits."""
    fmt = next((f for f in FORMATS if f == format), None)
    if fmt is None:
        raise invalid(["query", "format"], f"unknown import format {format!r}; one of {FORMATS}")
    if campaign.archived:
        raise ProblemError(409, f"campaign {campaign.id} is archived")
    opts, parser_options = split_options(options)
    what = plan(campaign=campaign, opts=opts)
    t0 = time.perf_counter()
    pts = parse(format, data, parser_options)
    t_parse = time.perf_counter() - t0
    if pts.n_points > max_points:
        raise ProblemError(413, f"{pts.n_points} points; at most {max_points} in one import")
    _check_text(pts)
    line_of = pts.line_numbers

    def point_loc(i: int) -> list[str | int]:
        return ["file", f"line {int(line_of[i])}"]

    # before any fit: a registration on non-physical points would only fail more obscurely
    campaign_service.check_physical(
        point_loc,
        raw_xyz=pts.measured_xyz_mm,
        std_mm=pts.measured_std_mm,
        temperature_c=pts.temperature_c,
    )

    robot = db.get(Robot, campaign.robot_id)
    assert robot is not None
    kin = robot_service.kinematics_of(robot)
    inside = kin.within_limits(pts.joints_deg)
    if not np.all(inside):
        bad = int(np.flatnonzero(~inside)[0])
        raise invalid(
            [*point_loc(bad), "joints"],
            f"{np.round(pts.joints_deg[bad], 6).tolist()} deg is outside the joint limits "
            f"{kin.limits.tolist()}",
        )
    rec = None
    t_reg = None
    if what.register is not None:
        t1 = time.perf_counter()
        rec = _register(db=db, campaign=campaign, pts=pts, ro=what.register)
        t_reg = time.perf_counter() - t1
    t2 = time.perf_counter()
    count = campaign_service.store_measurements(
        db=db,
        campaign=campaign,
        frame=what.frame,
        joints_deg=pts.joints_deg,
        raw_xyz=pts.measured_xyz_mm,
        labels=list(pts.labels) if pts.labels is not None else [None] * pts.n_points,
        raw_abc_deg=pts.measured_abc_deg,
        std_mm=pts.measured_std_mm,
        temperature_c=pts.temperature_c,
        timestamps=pts.timestamps,
        point_loc=point_loc,
    )
    t_store = time.perf_counter() - t2
    return ImportResult(
        count=count,
        total=campaign.point_count,
        format=fmt,
        frame=what.frame,
        columns=ImportColumns(
            orientation=pts.measured_abc_deg is not None,
            std=pts.measured_std_mm is not None,
            temperature=pts.temperature_c is not None,
            timestamp=pts.timestamps is not None,
            label=pts.labels is not None,
        ),
        notes=list(pts.notes),
        registration=CampaignRegistration.model_validate(rec) if rec is not None else None,
        timings=ImportTimings(
            parse_s=round(t_parse, 4),
            register_s=None if t_reg is None else round(t_reg, 4),
            store_s=round(t_store, 4),
        ),
    )
