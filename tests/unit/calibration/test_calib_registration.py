"""Per-campaign registration (World_T_base + unknown tool) on synthetic truth and real rows.

References: the synthetic truth the points were generated from; noise statistics (the
variance-component weight and the reported 1-sigma); and, on the first rows of the real IPA
Series A file, an independent least-squares fit written here with another parametrisation
(absolute ZYX Euler angles of the base, tool translation, scipy's default solver).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from app.calibration.errors import CalibrationError
from app.calibration.registration import campaign_errors, register_campaign
from app.imports import parse_ipa
from app.kinematics.dh import fk_dh
from app.kinematics.poses import (
    abc_from_matrix,
    geodesic_angle_deg,
    pose_to_matrix,
    transform_points,
)
from app.kinematics.presets import PRESETS

UR10 = PRESETS["universal-robots-ur10"]
ROBOT = UR10.kinematics
TOOL0 = pose_to_matrix(UR10.default_tool)
A_HEAD = Path(__file__).resolve().parents[2] / "data" / "imports" / "ipa_series_a_head.csv"


def _truth() -> tuple[np.ndarray, np.ndarray]:
    base = np.eye(4)
    base[:3, :3] = Rotation.from_rotvec([0.05, -0.03, 2.9]).as_matrix()  # ~166 deg about ~z
    base[:3, 3] = [2673.6, -1531.1, -1306.3]
    tool = np.eye(4)
    tool[:3, :3] = Rotation.from_euler("ZYX", [-90.0, 0.12, -0.05], degrees=True).as_matrix()
    tool[:3, 3] = [-0.3, 0.55, 93.2]
    return base, tool


def _joints(n: int, seed: int = 1) -> np.ndarray:
    rng = np.random.default_rng(seed)
    lo = np.array([-180.0, -170.0, -130.0, -180.0, -140.0, -180.0])
    hi = np.array([40.0, 0.0, 120.0, 170.0, 125.0, 180.0])
    return rng.uniform(lo, hi, (n, 6))


def _measure(q: np.ndarray, base: np.ndarray, tool: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    T = base @ fk_dh(ROBOT, q, tool)
    return T[:, :3, 3], abc_from_matrix(T[:, :3, :3])


def _assert_frame(T: np.ndarray, ref: np.ndarray, mm: float, deg: float) -> None:
    assert np.abs(T[:3, 3] - ref[:3, 3]).max() < mm
    assert geodesic_angle_deg(T, ref) < deg


def test_noiseless_truth_recovered_position_only() -> None:
    base, tool = _truth()
    q = _joints(60)
    p, _ = _measure(q, base, tool)
    reg = register_campaign(ROBOT, q, p, initial_tool=TOOL0)
    _assert_frame(reg.world_T_base, base, 1e-6, 1e-6)
    np.testing.assert_allclose(reg.tool[:3, 3], tool[:3, 3], atol=1e-6)
    np.testing.assert_allclose(reg.tool[:3, :3], TOOL0[:3, :3], atol=1e-12)  # not estimated
    assert reg.estimated == (
        "base_rx",
        "base_ry",
        "base_rz",
        "base_x",
        "base_y",
        "base_z",
        "tool_x",
        "tool_y",
        "tool_z",
    )
    assert reg.residual_mm["max"] < 1e-6 and reg.residual_before_mm["max"] > 1.0
    assert reg.orientation_residual_deg is None and reg.errors.orientation_errors_deg is None
    assert np.abs(reg.errors.errors_mm).max() < 1e-6
    assert 1.0 <= reg.condition_number < 1e3 and not reg.warnings


def test_noiseless_truth_recovered_six_dof_from_identity_tool() -> None:
    base, tool = _truth()
    q = _joints(60)
    p, abc = _measure(q, base, tool)
    reg = register_campaign(ROBOT, q, p, measured_world_abc_deg=abc)
    _assert_frame(reg.world_T_base, base, 1e-6, 1e-6)
    _assert_frame(reg.tool, tool, 1e-6, 1e-6)
    assert reg.estimated[-3:] == ("tool_rx", "tool_ry", "tool_rz")
    assert reg.orientation_residual_deg is not None
    assert reg.orientation_residual_deg["max"] < 1e-6
    assert reg.errors.orientation_errors_deg is not None
    assert np.abs(reg.errors.orientation_errors_deg).max() < 1e-6


def test_noise_weight_and_reported_sigma() -> None:
    base, tool = _truth()
    q = _joints(300, seed=2)
    p, abc = _measure(q, base, tool)
    rng = np.random.default_rng(3)
    sp_mm, so_deg = 0.02, 0.005
    p_n = p + rng.normal(0.0, sp_mm, p.shape)
    R_noise = Rotation.from_rotvec(rng.normal(0.0, np.radians(so_deg), p.shape))
    abc_n = abc_from_matrix((R_noise * Rotation.from_euler("ZYX", abc, degrees=True)).as_matrix())
    reg = register_campaign(ROBOT, q, p_n, initial_tool=TOOL0, measured_world_abc_deg=abc_n)
    # Variance components: the weight is the ratio of the two noise levels (mm per deg).
    assert reg.orientation_weight_mm_per_deg == pytest.approx(sp_mm / so_deg, rel=0.15)
    # Residual RMS per point ~ sqrt(3) sigma; estimates within 5 reported sigmas of the truth.
    assert reg.residual_mm["rms"] == pytest.approx(np.sqrt(3) * sp_mm, rel=0.15)
    for i, name in enumerate(("tool_x", "tool_y", "tool_z")):
        assert abs(reg.tool[i, 3] - tool[i, 3]) < 5 * reg.std[name]
    for i, name in enumerate(("base_x", "base_y", "base_z")):
        assert abs(reg.world_T_base[i, 3] - base[i, 3]) < 5 * reg.std[name]
    assert 0 < reg.std["tool_z"] < 0.05


def test_constant_flange_orientation_tool_not_identifiable_but_fixed_tool_works() -> None:
    base, tool = _truth()
    rng = np.random.default_rng(4)
    n = 40
    q = np.zeros((n, 6))
    q[:, 0] = -60.0
    q[:, 1] = rng.uniform(-150.0, -30.0, n)
    q[:, 2] = rng.uniform(30.0, 120.0, n)
    q[:, 3] = -90.0 - q[:, 1] - q[:, 2]  # axes 2, 3, 4 parallel: orientation constant
    q[:, 4] = 90.0
    p, abc = _measure(q, base, tool)
    with pytest.raises(CalibrationError) as exc:
        register_campaign(ROBOT, q, p, initial_tool=TOOL0)
    assert exc.value.code == "not_identifiable" and "tool" in exc.value.detail
    reg = register_campaign(
        ROBOT, q, p, initial_tool=tool, estimate_tool=False, measured_world_abc_deg=abc
    )
    assert reg.estimated == ("base_rx", "base_ry", "base_rz", "base_x", "base_y", "base_z")
    _assert_frame(reg.world_T_base, base, 1e-6, 1e-6)
    np.testing.assert_allclose(reg.tool, tool, atol=1e-12)


def test_refusals() -> None:
    q = _joints(10)
    with pytest.raises(CalibrationError) as exc:
        register_campaign(ROBOT, q, np.zeros((9, 3)))
    assert exc.value.code == "degenerate"
    with pytest.raises(CalibrationError):
        register_campaign(ROBOT, q, np.zeros((10, 3)), estimate_base=False)
    with pytest.raises(CalibrationError):
        register_campaign(ROBOT, q[:2], np.zeros((2, 3)))
    with pytest.raises(CalibrationError):
        register_campaign(ROBOT, q, np.full((10, 3), np.nan))


def test_real_series_a_rows_match_an_independent_fit() -> None:
    pts = parse_ipa(A_HEAD.read_bytes())
    q, meas = pts.joints_deg, pts.measured_xyz_mm
    reg = register_campaign(ROBOT, q, meas, initial_tool=TOOL0)

    F = fk_dh(ROBOT, q)

    def fun(x: np.ndarray) -> np.ndarray:
        R = Rotation.from_euler("ZYX", x[:3], degrees=True).as_matrix()
        p = F[:, :3, 3] + np.einsum("nij,j->ni", F[:, :3, :3], x[6:9])
        return (p @ R.T + x[3:6] - meas).ravel()

    # Start: the base rotation ~180 deg about z the tracker set-up implies, tool as the file.
    x0 = np.r_[180.0, 0.0, 0.0, meas.mean(0) + F[:, :3, 3].mean(0), TOOL0[:3, 3]]
    ref = least_squares(fun, x0, xtol=1e-15, ftol=1e-15, gtol=1e-15)
    # The fit is flat (condition ~1e3): with its 2-point Jacobian the reference stops up to
    # ~1e-5 mm short of the optimum, depending on the machine; polish it from there with a
    # central-difference Jacobian (still scipy's solver, still this parametrisation).
    ref = least_squares(fun, ref.x, jac="3-point", method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15)
    r_ref = np.linalg.norm(ref.fun.reshape(-1, 3), axis=1)
    assert reg.residual_mm["rms"] == pytest.approx(float(np.sqrt(np.mean(r_ref**2))), rel=1e-9)
    T_ref = pose_to_matrix(np.r_[ref.x[3:6], ref.x[:3]])
    _assert_frame(reg.world_T_base, T_ref, 1e-5, 1e-7)
    np.testing.assert_allclose(reg.tool[:3, 3], ref.x[6:9], atol=1e-5)
    # The errors it reports are measured - nominal in {B}.
    e = campaign_errors(ROBOT, reg.world_T_base, reg.tool, q, meas)
    p_nom = fk_dh(ROBOT, q, reg.tool)[:, :3, 3]
    np.testing.assert_allclose(
        e.errors_mm, transform_points(np.linalg.inv(reg.world_T_base), meas) - p_nom, atol=1e-9
    )
    np.testing.assert_allclose(np.linalg.norm(e.errors_mm, axis=1), reg.residuals_mm, atol=1e-9)
    # Real data: the nominal DH leaves sub-millimetre errors, the probe ~92 mm out.
    assert reg.residual_mm["max"] < 3.0 and 85.0 < reg.tool[2, 3] < 100.0
