"""The compensation solver (app.compensation.solver): the compiled loop equals the general
one, every answer solves c + e(q(c)) = p, and its joints reach c."""

from __future__ import annotations

import numpy as np
import pytest

from app.compensation import create_model, solver
from app.compensation.solver import Hint, Plan
from app.kinematics import poses
from app.kinematics.dh import fk_dh
from app.kinematics.ik import FixedOrientationIK, solve
from app.kinematics.model import KinematicModel
from app.kinematics.presets import PRESETS

PRESET = PRESETS["kuka-kr210-r2700"]
ROBOT = PRESET.kinematics
T0 = poses.pose_to_matrix(PRESET.default_tool)
KIN = KinematicModel(ROBOT)
CENTRE = np.array([5.0, -70.0, 100.0, 10.0, 40.0, 20.0])


def _errors(q: np.ndarray, scale: float = 1.0) -> np.ndarray:
    """A smooth millimetre-size error field of the joints (mm), times ``scale``."""
    r = np.radians(q)
    return scale * np.stack(
        [
            0.8 * np.sin(r[:, 0] + r[:, 1]) + 0.3 * np.cos(2 * r[:, 3]),
            0.6 * np.cos(r[:, 1] - r[:, 2]) + 0.2 * np.sin(r[:, 4]),
            0.7 * np.sin(r[:, 2]) * np.cos(r[:, 5]) - 0.4,
        ],
        axis=1,
    )


def _prepared(kind: str, scale: float = 1.0) -> Plan:
    rng = np.random.default_rng(1)
    q = CENTRE + rng.uniform(-15.0, 15.0, (300, 6))
    xyz = fk_dh(ROBOT, q, T0)[:, :3, 3]
    model = create_model(kind, {}, kinematics=(ROBOT, T0)).fit(q, xyz, _errors(q, scale))
    return Plan.build(
        kin=KIN, T0=T0, model=model, campaign_tool_T=T0, model_id=1, correction_limit_mm=None
    )


def _queries(n: int = 40) -> list[list[float]]:
    q = CENTRE + np.random.default_rng(2).uniform(-12.0, 12.0, (n, 6))
    return [poses.matrix_to_pose(T).tolist() for T in fk_dh(ROBOT, q, T0)]


@pytest.mark.parametrize("kind", ["kriging", "gp-ard", "elm", "idw"])
def test_every_answer_solves_the_fixed_point_and_its_joints_reach_the_command(kind):
    prep = _prepared(kind)
    model = prep.routes[0].model
    for pose in _queries():
        out = solver.solve_one(prep, pose, Hint(joints=CENTRE.tolist()))
        c = np.array([out["pose"][k] for k in "xyz"])
        q = np.array(out["joints"])
        np.testing.assert_allclose(fk_dh(ROBOT, q, T0)[:3, 3], c, atol=1e-8)
        e = model.predict(q, c)
        # stopped when a step was < TOL_MM; the contraction makes the residual smaller still
        assert np.linalg.norm(c + e - np.array(pose[:3])) < solver.TOL_MM
        np.testing.assert_allclose(out["correction"], c - np.array(pose[:3]), atol=1e-12)


@pytest.mark.parametrize("scale", [1.0, 8.0])
@pytest.mark.parametrize("kind", ["kriging", "kinematic", "hybrid"])
def test_compiled_loop_equals_the_general_loop(kind, scale):
    """Joint-space kriging, kinematic and hybrid models run the fixed point in one compiled
    call; the general Python loop (predict_one + solve_near per iteration) gives the same
    iterates, with corrections of about a millimetre and of several (whose first IK step
    leaves the seed's branch continuation and takes the seeded solve)."""
    prep = _prepared(kind, scale)
    rt = prep.routes[0]
    compiled = 0
    for pose in _queries():
        TD = solver.pose_matrix(pose)
        q0 = solve(KIN, TD, rt.Tm, seed_joints_deg=CENTRE)
        ik = FixedOrientationIK(KIN, TD, rt.Tm)
        p = TD[:3, 3].copy()
        got = solver._fixed_point_compiled(rt, ik, p, q0)
        want = solver._fixed_point(rt, ik, p, q0)
        if got is None:
            continue
        compiled += 1
        np.testing.assert_allclose(got[0], want[0], rtol=0, atol=1e-12)  # command
        np.testing.assert_allclose(got[1], want[1], rtol=0, atol=1e-10)  # joints
        np.testing.assert_allclose(got[2], want[2], rtol=0, atol=1e-12)  # last error
        assert got[3] == want[3]  # iterations
        assert got[4] == pytest.approx(rt.model.extrapolation_distance_one(want[1], want[0]))
    assert compiled >= 35  # the compiled path is the usual one


def test_batch_answers_as_the_single_path():
    prep = _prepared("kriging")
    queries = _queries(25)
    batch = solver.solve_batch(prep, queries)
    for pose, b in zip(queries, batch, strict=True):
        one = solver.solve_one(prep, pose)
        assert isinstance(b, dict)
        np.testing.assert_allclose(b["joints"], one["joints"], atol=1e-9)
        np.testing.assert_allclose(b["correction"], one["correction"], atol=1e-9)
        assert b["iterations"] == one["iterations"]


def _rough_idw(weights: str) -> tuple[Plan, list[list[float]]]:
    """IDW on 2000 dense samples of the smooth field plus 0.3 mm noise per sample: a rough
    model whose Shepard weights jump where the neighbour set changes."""
    rng = np.random.default_rng(1)
    q = CENTRE + rng.uniform(-4.0, 4.0, (2000, 6))
    xyz = fk_dh(ROBOT, q, T0)[:, :3, 3]
    err = _errors(q) + rng.normal(0.0, 0.3, (2000, 3))
    model = create_model("idw", {"weights": weights}).fit(q, xyz, err)
    plan = Plan.build(
        kin=KIN, T0=T0, model=model, campaign_tool_T=T0, model_id=1, correction_limit_mm=None
    )
    qq = CENTRE + np.random.default_rng(2).uniform(-3.0, 3.0, (100, 6))
    return plan, [poses.matrix_to_pose(T).tolist() for T in fk_dh(ROBOT, qq, T0)]


def _residual(plan: Plan, pose: list[float], out: dict) -> float:
    c = np.array([out["pose"][k] for k in "xyz"])
    e = plan.routes[0].model.predict(np.array(out["joints"]), c)
    return float(np.linalg.norm(c + e - np.array(pose[:3])))


def test_idw_fixed_point_converges_with_continuous_weights():
    """Reachable poses inside the data: the default (continuous) IDW converges everywhere,
    on the single and the batch path; no answer needs the best-iterate acceptance."""
    plan, queries = _rough_idw("continuous")
    batch = solver.solve_batch(plan, queries)
    for pose, b in zip(queries, batch, strict=True):
        one = solver.solve_one(plan, pose, Hint(joints=CENTRE.tolist()))
        assert "fixed_point_residual_mm" not in one
        assert _residual(plan, pose, one) < solver.TOL_MM
        assert isinstance(b, dict) and "fixed_point_residual_mm" not in b


def test_rough_idw_best_iterate_is_answered_with_its_residual():
    """Shepard weights make the plain iteration cycle between two neighbour sets on some of
    these poses: the damped step and the best iterate answer them all (none not_converged),
    each with |c + e(q(c)) - p| <= ACCEPT_MM, reported as fixed_point_residual_mm."""
    plan, queries = _rough_idw("shepard")
    accepted = 0
    batch = solver.solve_batch(plan, queries)
    for pose, b in zip(queries, batch, strict=True):
        one = solver.solve_one(plan, pose, Hint(joints=CENTRE.tolist()))
        assert isinstance(b, dict)
        if "fixed_point_residual_mm" in one:
            accepted += 1
            r = _residual(plan, pose, one)
            assert r == pytest.approx(one["fixed_point_residual_mm"], abs=1e-9)
            assert solver.TOL_MM <= r <= solver.ACCEPT_MM
            assert b["fixed_point_residual_mm"] == pytest.approx(r, abs=1e-9)
        else:
            assert _residual(plan, pose, one) < solver.TOL_MM
    assert accepted >= 1
