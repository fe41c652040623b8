"""6-DoF models (app.compensation.orientation) and the full-pose fixed point of the solver.

The orientation error field is physical: omega(q) = rotvec(R_actual(q) . R_nominal(q)^T) of
the conftest's perturbed KR210 with, in some tests, a tool rotation error (tool frame).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from app.compensation import create_model, load_model, solver
from app.compensation.base import ModelParamError
from app.compensation.orientation import (
    PoseErrorModel,
    cross_validate_orientation,
    default_orientation_limit_deg,
    exp_deg,
    is_six_dof,
    log_deg,
    perpendicularity_deg,
    residual_rotation_deg,
)
from app.compensation.routing import RegionSpec
from app.kinematics import poses
from app.kinematics.dh import fk_dh
from app.kinematics.model import KinematicModel

TOOL_DELTA_DEG = np.array([0.3, -0.2, 0.25])  # the physical tool's rotation error, tool frame
KINDS = ["kriging", "gp-ard", "idw", "elm", "kinematic", "hybrid", "regional-kriging"]


def _omega(field, q: np.ndarray, tool_delta: np.ndarray | None = None) -> np.ndarray:
    R_nom = fk_dh(field.nominal, q, field.tool)[:, :3, :3]
    tool = field.tool.copy()
    if tool_delta is not None:
        tool[:3, :3] = tool[:3, :3] @ exp_deg(tool_delta)
    R_act = fk_dh(field.actual, q, tool)[:, :3, :3]
    return log_deg(R_act @ np.swapaxes(R_nom, 1, 2))


def _regions(field) -> tuple[RegionSpec, ...]:
    q = np.array([0.0, -70.0, 95.0, 0.0, 0.0, 0.0])
    centre = poses.matrix_to_pose(fk_dh(field.nominal, q, field.tool)).tolist()
    tool = poses.matrix_to_pose(field.tool).tolist()
    return (RegionSpec.from_poses("all", 1, centre, 180.0, tool),)


def _fit(kind: str, field, train, omega, params=None):  # type: ignore[no-untyped-def]
    q, p, e = train
    m = create_model(kind, {"orientation": True, **(params or {})},
                     kinematics=(field.nominal, field.tool), regions=_regions(field))  # fmt: skip
    labels = np.ones(len(q), dtype=np.int64) if kind == "regional-kriging" else None
    return m.fit(q, p, e, sample_regions=labels, orientation_errors_deg=omega)


@pytest.mark.parametrize("kind", KINDS)
def test_every_kind_learns_the_orientation_error_and_round_trips(kind, field, train, test_set):
    w_tr = _omega(field, train[0], TOOL_DELTA_DEG)
    m = _fit(kind, field, train, w_tr)
    assert isinstance(m, PoseErrorModel) and is_six_dof(m)
    assert m.params["orientation"] is True
    q, p, _e = test_set
    labels = np.ones(len(q), dtype=np.int64) if kind == "regional-kriging" else None
    w = _omega(field, q, TOOL_DELTA_DEG)
    w_hat = m.predict_orientation(q, p, sample_regions=labels)
    before = np.linalg.norm(w, axis=1).mean()
    after = np.linalg.norm(residual_rotation_deg(w, w_hat), axis=1).mean()
    # measured: IDW (no trend) keeps ~28 %, the 40-neuron ELM ~78 % on this wide 6-D box (its
    # base-frame field turns with the wrist over +-60 deg); the others < 10 %
    bound = {"idw": 0.35, "elm": 0.85}.get(kind, 0.15)
    assert after < bound * before, (kind, before, after)
    back = load_model(m.to_bytes())
    assert isinstance(back, PoseErrorModel)
    np.testing.assert_array_equal(back.predict_orientation(q, p, sample_regions=labels), w_hat)
    np.testing.assert_array_equal(
        back.predict(q, p, sample_regions=labels), m.predict(q, p, sample_regions=labels)
    )
    assert back.orientation_limit_deg == m.orientation_limit_deg
    assert m.orientation_limit_deg == pytest.approx(
        default_orientation_limit_deg(np.linalg.norm(w_tr, axis=1).max())
    )


@pytest.mark.parametrize("kind", ["kinematic", "hybrid"])
def test_kinematic_kinds_predict_orientation_from_the_identified_kinematics(kind, field, train):
    """Geometric errors only: the identified kinematics and the fitted tool rotation explain
    the orientation error (held out, to a small fraction), and the tool rotation is found."""
    w_tr = _omega(field, train[0], TOOL_DELTA_DEG)
    m = _fit(kind, field, train, w_tr)
    assert m.orientation.kind == "kinematic-orientation"
    diag = m.orientation.diagnostics["orientation_kinematic"]
    # the identification absorbs part of the tool rotation into the wrist offsets: compare
    # what is observable, the reached rotations, not delta alone
    assert diag["after_kinematics_deg"]["max_deg"] < 0.01
    cv = cross_validate_orientation(m, *train, w_tr, k=3)
    assert cv["angle_after"]["max_deg"] < 0.02
    assert cv["angle_before"]["mean_deg"] > 0.2


def test_perpendicularity_ignores_the_rotation_about_the_axis() -> None:
    R = Rotation.from_euler("ZYX", [10, 20, 30], degrees=True).as_matrix()
    x = R[:, 0]
    about_axis = 0.7 * x  # deg, about the tool's own X
    assert perpendicularity_deg(about_axis, R) == pytest.approx(0.0, abs=1e-12)
    tilt = 0.3 * R[:, 1]
    assert perpendicularity_deg(tilt, R) == pytest.approx(0.3, abs=1e-9)
    assert perpendicularity_deg(tilt, R, axis=[0, 1, 0]) == pytest.approx(0.0, abs=1e-12)


def test_pose_params_are_validated() -> None:
    for params, field in (
        ({"orientation": "yes"}, "orientation"),
        ({"orientation": True, "orientation_limit_deg": -1}, "orientation_limit_deg"),
        ({"orientation": True, "orientation_mode": "roll"}, "orientation_mode"),
        ({"orientation": True, "orientation_axis": [0, 0, 0]}, "orientation_axis"),
    ):
        with pytest.raises(ModelParamError) as exc:
            create_model("idw", params)
        assert exc.value.field == field
    assert not isinstance(create_model("idw", {"orientation": False}), PoseErrorModel)


# ----------------------------------------------------------------------------- the solver


def _plan(field, train, *, Tm=None, params=None):  # type: ignore[no-untyped-def]
    w_tr = _omega(field, train[0], TOOL_DELTA_DEG)
    m = _fit("kriging", field, train, w_tr, params)
    return solver.Plan.build(
        kin=KinematicModel(field.nominal),
        T0=field.tool,
        model=m,
        campaign_tool_T=field.tool if Tm is None else Tm,
        model_id=7,
        correction_limit_mm=None,
    ), m


def _queries(field, n: int = 12) -> tuple[np.ndarray, list[list[float]]]:
    rng = np.random.default_rng(5)
    q = np.array([0.0, -70.0, 95.0, 0.0, 20.0, 0.0]) + rng.uniform(-8, 8, (n, 6))
    return q, [poses.matrix_to_pose(T).tolist() for T in fk_dh(field.nominal, q, field.tool)]


def test_the_full_pose_fixed_point_and_step5_against_a_product_of_frames(field, train) -> None:
    """With a model tool Tm != T0 (Step 5): the flange of the answer (A . T0^-1) with Tm is the
    commanded frame C, and C solves c + e(q) = p and Exp(omega(q)) . R_C = R_P at the answer's
    joints q; the answer's frame is the independent product C . Tm^-1 . T0."""
    Tm = field.tool @ poses.pose_to_matrix([1.5, -2.0, 0.8, 0.6, -0.4, 0.9])
    plan, m = _plan(field, train, Tm=Tm)
    assert plan.six_dof and plan.routes[0].tool_change is not None
    q0, queries = _queries(field)
    for qh, pose in zip(q0, queries, strict=True):
        out = solver.solve_one(plan, pose, solver.Hint(joints=qh.tolist()))
        A = poses.pose_to_matrix([out["pose"][k] for k in "xyzabc"])
        q = np.array(out["joints"])
        np.testing.assert_allclose(fk_dh(field.nominal, q, field.tool), A, atol=1e-7)
        C = A @ np.linalg.inv(field.tool) @ Tm
        np.testing.assert_allclose(fk_dh(field.nominal, q, Tm), C, atol=1e-7)
        P = poses.pose_to_matrix(pose)
        e = m.predict(q, C[:3, 3])
        w = m.predict_orientation(q, C[:3, 3])
        assert np.linalg.norm(C[:3, 3] + e - P[:3, 3]) < solver.TOL_MM
        reached = Rotation.from_rotvec(w, degrees=True) * Rotation.from_matrix(C[:3, :3])
        gap = (reached * Rotation.from_matrix(P[:3, :3]).inv()).magnitude()
        assert np.degrees(gap) < solver.TOL_DEG
        # the independent product: C from the correction, then Step 5 with scipy's rotations
        R_C = Rotation.from_rotvec(
            out["orientation_correction"], degrees=True
        ) * Rotation.from_matrix(P[:3, :3])
        C2 = np.eye(4)
        C2[:3, :3] = R_C.as_matrix()
        C2[:3, 3] = P[:3, 3] + np.array(out["correction"])
        np.testing.assert_allclose(C2 @ np.linalg.inv(Tm) @ field.tool, A, atol=1e-7)
        assert out["iterations"] >= 2
        assert all(abs(out["pose"][k] - pose[3 + i]) < 10.0 for i, k in enumerate("abc"))


def test_batch_equals_single_and_axis_mode_keeps_the_roll(field, train) -> None:
    q0, queries = _queries(field)
    hints = [solver.Hint(joints=q.tolist()) for q in q0]
    for params in (None, {"orientation_mode": "axis"}):
        plan, m = _plan(field, train, params=params)
        batch = solver.solve_batch(plan, queries, hints)
        for pose, h, b in zip(queries, hints, batch, strict=True):
            one = solver.solve_one(plan, pose, h)
            assert isinstance(b, dict)
            np.testing.assert_allclose(b["joints"], one["joints"], atol=1e-8)
            np.testing.assert_allclose(b["orientation_correction"], one["orientation_correction"],
                                       atol=1e-9)  # fmt: skip
            assert b["iterations"] == one["iterations"]
            if params is None:
                continue
            # axis mode: the reached tool X is the desired one; no rotation about it
            P = poses.pose_to_matrix(pose)
            C = fk_dh(field.nominal, np.array(one["joints"]), field.tool)
            w = m.predict_orientation(np.array(one["joints"]), C[:3, 3])
            reached_x = exp_deg(w) @ C[:3, 0]
            assert np.degrees(np.arccos(min(1.0, reached_x @ P[:3, 0]))) < 1e-4
            assert abs(np.asarray(one["orientation_correction"]) @ P[:3, 0]) < 1e-9


def test_orientation_limit_refuses(field, train) -> None:
    plan, _ = _plan(field, train, params={"orientation_limit_deg": 0.05})
    q0, queries = _queries(field, 4)
    for q, pose in zip(q0, queries, strict=True):
        with pytest.raises(solver.RefusalError) as exc:
            solver.solve_one(plan, pose, solver.Hint(joints=q.tolist()))
        assert exc.value.code == "orientation_limit"
    out = solver.solve_batch(plan, queries, [solver.Hint(joints=q.tolist()) for q in q0])
    assert all(isinstance(o, solver.RefusalError) and o.code == "orientation_limit" for o in out)


def test_unsound_identified_rotations_fall_back_to_the_generic_piece(field, train) -> None:
    """Identified kinematics whose flange rotations are wrong (a 20 deg roll of axis 6 that a
    tool on the axis cannot show in its positions) must not predict the orientation: the fit
    sees that the nominal rotations explain the data better and interpolates instead."""
    from dataclasses import replace

    from app.compensation.kinematic import IdentifiedKinematics
    from app.compensation.orientation import KinematicOrientationModel
    from app.kinematics.dh import RobotKinematics

    rob = field.nominal
    joints = list(rob.joints)
    joints[5] = replace(joints[5], theta_offset=joints[5].theta_offset + 20.0)
    wrong = RobotKinematics(joints=tuple(joints), joint_limits_deg=rob.joint_limits_deg)
    model = KinematicOrientationModel()
    model.identified = IdentifiedKinematics(rob, field.tool, wrong, field.tool)
    q, p, _e = train
    w = _omega(field, q, TOOL_DELTA_DEG)
    model.fit(q, p, w)
    assert model.use_identified is False and model.residual is not None
    left = np.linalg.norm(residual_rotation_deg(w, model.predict(q, p)), axis=1)
    assert left.mean() < 0.1 * np.linalg.norm(w, axis=1).mean()
    back = KinematicOrientationModel.from_bytes(model.to_bytes())
    np.testing.assert_array_equal(back.predict(q, p), model.predict(q, p))
