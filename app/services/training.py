"""The training job: campaign data -> fitted error model -> immutable artifact in the database.

Runs in a worker process (``services.jobs``); it opens its own database connection.
"""

from __future__ import annotations

import hashlib
import logging
import time
from collections import Counter
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from sqlalchemy.orm import Session

from app.compensation.base import Compensator, jsonable
from app.compensation.crossval import calibrate_uncertainty, cross_validate_model
from app.compensation.orientation import (
    KUKA_TOOL_AXIS,
    ORIENTATION_PARAM,
    PoseErrorModel,
    cross_validate_orientation,
    is_six_dof,
)
from app.compensation.registry import create_model
from app.compensation.routing import RegionSpec
from app.db.models import Campaign, ErrorModelRow, Region, Robot
from app.kinematics import poses
from app.kinematics.dh import fk_dh
from app.kinematics.ik import kuka_status_turn_batch
from app.services.campaigns import campaign_arrays
from app.services.job_rows import mark_row_crashed, run_row_job
from app.services.kinematics import kinematic_model
from app.services.robots import kinematics_of

log = logging.getLogger("robopcs.training")

CV_FOLDS = 5


def tool_axis_of(robot: Robot | None) -> NDArray[np.float64]:
    """The tool's working axis (unit vector, KUKA tool frame) of the robot's 840D angle
    convention (NC tool Z in KUKA's frame: X for the default ``kuka_x_to_nc_z``); KUKA's X
    when the settings cannot be read. The perpendicularity figures measure it."""
    if robot is None:
        return KUKA_TOOL_AXIS.copy()
    try:
        from app.errors import ProblemError
        from app.services.pcs_settings import settings_of

        return np.asarray(settings_of(robot).convention.kuka_R_nc, dtype=float)[:, 2].copy()
    except (ProblemError, ValueError, KeyError, TypeError):
        # unreadable settings refuse the 840D routes, not a training
        return KUKA_TOOL_AXIS.copy()


def default_correction_limit_mm(training_max_mm: float) -> float:
    """docs/design.md: max(1.25 x training max, training max + 0.5 mm)."""
    return max(1.25 * training_max_mm, training_max_mm + 0.5)


@dataclass(frozen=True)
class TrainingSet:
    """A model's training samples, pooled in campaign order (mm, deg, base frame), with what
    ``fit`` and the constructor need besides them."""

    joints: NDArray[np.float64]
    nominal: NDArray[np.float64]
    """(n, 3) nominal TCP of each sample's campaign tool."""
    errors: NDArray[np.float64]
    campaign_ids: NDArray[np.int64]
    """(n,) campaign of each sample."""
    regions: tuple[RegionSpec, ...]
    """One per region the campaigns sample (sorted by region id), with the tool its campaigns
    were measured with; empty when some campaign samples no region."""
    region_ids: NDArray[np.int64] | None
    """(n,) region id of each sample's campaign (the ``sample_regions`` labels); None when
    ``regions`` is empty."""
    orientation_errors: NDArray[np.float64] | None = None
    """(n, 3) rotvec(R_measured . R_nominal^T), deg, base frame; None unless every sample
    carries a measured orientation."""
    nominal_R: NDArray[np.float64] | None = None
    """(n, 3, 3) nominal TCP rotation of each sample (its campaign's tool), base frame: the
    desired frames of the perpendicularity figures; None without orientations."""

    @property
    def region_names(self) -> dict[int, str]:
        return {int(r.region_id): r.name for r in self.regions if r.region_id is not None}


def training_data(db: Session, campaign_ids: list[int]) -> dict[str, np.ndarray]:
    """The campaigns' points pooled in campaign order (``campaign_arrays``), plus
    ``region_id`` (n,): the region each point's campaign samples, -1 for none,
    ``campaign_id`` (n,) and ``nominal_R`` (n, 3, 3): the nominal TCP rotation of each
    point with its campaign's tool."""
    parts = []
    for cid in campaign_ids:
        part = campaign_arrays(db=db, campaign_id=cid)
        campaign = db.get(Campaign, cid)
        if campaign is not None and len(part["joints"]):
            robot = db.get(Robot, campaign.robot_id)
            assert robot is not None
            T = kinematics_of(robot)
            part["nominal_R"] = fk_dh(T, part["joints"], poses.pose_to_matrix(campaign.tool))[
                :, :3, :3
            ]
        else:
            part["nominal_R"] = np.zeros((len(part["joints"]), 3, 3))
        region = -1 if campaign is None or campaign.region_id is None else campaign.region_id
        part["region_id"] = np.full(len(part["joints"]), region, dtype=np.int64)
        part["campaign_id"] = np.full(len(part["joints"]), cid, dtype=np.int64)
        parts.append(part)
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


def _region_specs(db: Session, campaigns: list[Campaign]) -> tuple[RegionSpec, ...]:
    """Each sampled region (sorted by id) with the tool its campaigns were measured with;
    ValueError when one region's campaigns used different tools."""
    groups: dict[int, list[Campaign]] = {}
    for c in campaigns:
        assert c.region_id is not None
        groups.setdefault(c.region_id, []).append(c)
    specs = []
    for region_id, camps in sorted(groups.items()):
        if len({tuple(c.tool) for c in camps}) > 1:
            raise ValueError(
                f"region {region_id}: its campaigns were measured with different tools"
            )
        region = db.get(Region, region_id)
        assert region is not None
        specs.append(
            RegionSpec.from_poses(
                region.name,
                region.id,
                region.center,
                region.max_angle_deg,
                camps[0].tool,
                region.bounds_min,
                region.bounds_max,
            )
        )
    return tuple(specs)


def training_set(db: Session, campaign_ids: list[int]) -> TrainingSet:
    """The samples of ``campaign_ids`` and their regions (see :class:`TrainingSet`)."""
    data = training_data(db, campaign_ids)
    campaigns = _campaign_rows(db, campaign_ids)
    regions: tuple[RegionSpec, ...] = ()
    ids = None
    if campaigns and all(c.region_id is not None for c in campaigns):
        regions = _region_specs(db, campaigns)
        ids = data["region_id"]
    omega = data["orientation_error"]
    has_ori = len(omega) > 0 and bool(np.all(np.isfinite(omega)))
    return TrainingSet(
        joints=data["joints"],
        nominal=data["nominal"],
        errors=data["error"],
        campaign_ids=data["campaign_id"],
        regions=regions,
        region_ids=ids,
        orientation_errors=omega if has_ori else None,
        nominal_R=data["nominal_R"] if has_ori else None,
    )


def build_model(db: Session, row: ErrorModelRow, ts: TrainingSet) -> Compensator:
    """The unfitted model of ``row``'s kind and params with its constructor arguments: the
    nominal robot and the first campaign's tool, and the sampled regions."""
    robot = db.get(Robot, row.robot_id)
    assert robot is not None
    first = _campaign_rows(db, list(row.campaign_ids))[0]
    model = create_model(
        row.kind,
        row.params,
        kinematics=(kinematics_of(robot), poses.pose_to_matrix(first.tool)),
        regions=ts.regions,
    )
    if model.needs_regions and ts.region_ids is None:
        raise ValueError(f"a {row.kind} model needs every campaign's region_id")
    return model


def _campaign_rows(db: Session, campaign_ids: list[int]) -> list[Campaign]:
    found = [db.get(Campaign, cid) for cid in campaign_ids]
    rows = [r for r in found if r is not None]
    assert len(rows) == len(found)
    return rows


FIT_SHARE = 0.3
"""Fraction of a training's progress bar the fit takes; the cross-validation folds the rest
(a k-fold CV refits k models on (k-1)/k of the data: about as long as k/(k+1) of the job)."""


def _progress(db: Session, row: ErrorModelRow) -> Any:
    """``report(fraction of the CV done)``: stores FIT_SHARE + (1 - FIT_SHARE) * fraction on
    the row and commits it (nothing else of the job is on the row before it ends)."""

    def report(fraction: float) -> None:
        row.progress = FIT_SHARE + (1.0 - FIT_SHARE) * min(max(float(fraction), 0.0), 1.0)
        db.commit()

    return report


def fit_and_cross_validate(db: Session, row: ErrorModelRow) -> tuple[Compensator, dict[str, Any]]:
    """The fitted model of ``row`` and its k-fold CV summary (folds stratified by region
    when the samples carry regions)."""
    ts = training_set(db, list(row.campaign_ids))
    if len(ts.joints) == 0:
        raise ValueError("the campaigns hold no measurements")
    model = build_model(db, row, ts)
    labels = ts.region_ids
    if isinstance(model, PoseErrorModel):
        if ts.orientation_errors is None:
            raise ValueError(
                "params.orientation: a 6-DoF model needs a measured orientation on every point "
                "of its campaigns"
            )
        model.fit(
            ts.joints,
            ts.nominal,
            ts.errors,
            sample_regions=labels,
            orientation_errors_deg=ts.orientation_errors,
        )
    else:
        model.fit(ts.joints, ts.nominal, ts.errors, sample_regions=labels)
    report = _progress(db, row)
    report(0.0)
    folds = min(CV_FOLDS, len(ts.joints))
    cv = cross_validate_model(
        model.clone(),
        ts.joints,
        ts.nominal,
        ts.errors,
        k=folds,
        sample_regions=labels,
        progress=report,
        uncertainty=True,
    )
    out = cv.to_dict(ts.region_names)
    # the 95 % bound calibrated on the held-out predictions (app.compensation.uncertainty)
    out["uncertainty"] = calibrate_uncertainty(model, cv).metrics()
    if isinstance(model, PoseErrorModel):
        assert isinstance(model, PoseErrorModel) and ts.orientation_errors is not None
        out["orientation"] = cross_validate_orientation(
            model,
            ts.joints,
            ts.nominal,
            ts.errors,
            ts.orientation_errors,
            R_desired=ts.nominal_R,
            axis=tool_axis_of(db.get(Robot, row.robot_id)),
            k=folds,
            sample_regions=labels,
            label_names=ts.region_names,
        )
    return model, out


def trained_configurations(db: Session, row: ErrorModelRow) -> list[dict[str, Any]]:
    """The arm configurations of the training samples: KUKA S and T (840D STAT/TU) with the
    number of samples in each, the configurations the model answers in (docs/design.md)."""
    robot = db.get(Robot, row.robot_id)
    assert robot is not None
    joints = training_data(db, list(row.campaign_ids))["joints"]
    try:
        s, t = kuka_status_turn_batch(kinematic_model(robot), joints)
    except ValueError:  # S/T are defined for DH robots only
        return []
    counts = Counter(zip(s.tolist(), t.tolist(), strict=True))
    return [
        {"status": int(k[0]), "turn": int(k[1]), "n": int(n)} for k, n in sorted(counts.items())
    ]


def train(db: Session, row: ErrorModelRow) -> None:
    """Fit, cross-validate and store; raises on failure (the caller records it)."""
    t0 = time.perf_counter()
    model, cv = fit_and_cross_validate(db, row)
    _check_finite(cv, model.training_max_error_mm)
    seconds = time.perf_counter() - t0
    artifact = model.to_bytes()
    row.artifact = artifact
    row.artifact_sha256 = hashlib.sha256(artifact).hexdigest()
    six_dof = is_six_dof(model)
    row.params = jsonable({**model.params, ORIENTATION_PARAM: six_dof})
    threshold = getattr(model, "extrapolation_threshold", None)
    row.diagnostics = jsonable(
        {
            **model.diagnostics,
            "dof": "6-dof" if six_dof else "position",
            "input_space": getattr(model, "input_space", "joints"),
            "extrapolation_threshold": threshold if isinstance(threshold, float) else None,
            "training_max_error_mm": model.training_max_error_mm,
            "configurations": trained_configurations(db, row),
        }
    )
    row.metrics = jsonable(
        {
            "cv": cv,
            "cv_mean_mm": cv["mean_mm"],
            "cv_max_mm": cv["max_mm"],
            "cv_rms_mm": cv["rms_mm"],
            "cv_bound95_coverage": cv["uncertainty"]["cv_coverage"],
            "cv_bound95_coverage_raw": cv["uncertainty"]["cv_coverage_raw"],
            "cv_bound95_mean_mm": cv["uncertainty"]["cv_mean_bound_mm"],
            "uncertainty_scale": cv["uncertainty"]["scale"],
            **(
                {
                    "cv_orientation_mean_deg": cv["orientation"]["angle_after"]["mean_deg"],
                    "cv_orientation_max_deg": cv["orientation"]["angle_after"]["max_deg"],
                    "cv_perpendicularity_max_deg": cv["orientation"]
                    .get("perpendicularity_after", {})
                    .get("max_deg"),
                }
                if "orientation" in cv
                else {}
            ),
        }
    )
    if row.correction_limit_mm is None:
        row.correction_limit_mm = default_correction_limit_mm(model.training_max_error_mm)
    row.training_seconds = seconds
    row.n_points = int(model.n_train)
    row.progress = 1.0


def _check_finite(cv: dict[str, Any], training_max_mm: float) -> None:
    """A model without finite cross-validated metrics and training maximum has no correction
    limit and nothing to judge it by: refuse it at training (the row records why)."""
    numbers = {k: cv.get(k) for k in ("mean_mm", "max_mm", "rms_mm")}
    numbers["training_max_error_mm"] = training_max_mm
    bad = [k for k, v in numbers.items() if v is None or not np.isfinite(v)]
    if bad:
        raise ValueError(
            f"cross-validation gave no finite {', '.join(bad)} ({numbers}): the training data "
            "hold non-physical values; the model is not stored"
        )


def run_training(database_url: str, model_id: int) -> str:
    """Worker entry point: train model ``model_id``; returns its final status."""
    return run_row_job(database_url, ErrorModelRow, model_id, train)


def mark_crashed(database_url: str, model_id: int, reason: str) -> None:
    """Record a job whose worker died (nothing of it was stored: it commits only at the end)."""
    mark_row_crashed(database_url, ErrorModelRow, model_id, reason)


def trained_with(db: Session, campaign_ids: list[int]) -> dict:
    """What was true at training time: each campaign's tool, base frame and region."""
    out = []
    for cid in campaign_ids:
        c = db.get(Campaign, cid)
        assert c is not None
        out.append(
            {
                "campaign_id": c.id,
                "tool": c.tool,
                "tool_source": c.tool_source,
                "tool_region_id": c.tool_region_id,
                "region_id": c.region_id,
                "world_T_base": c.world_T_base,
                "base_frame_id": c.base_frame_id,
            }
        )
    return {"campaigns": out}
