"""The compiled DH TCP positions (fk_kernels) against fk_dh, the plain-numpy reference."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from app.kinematics import fk_kernels, poses
from app.kinematics.dh import RobotKinematics, fk_dh
from app.kinematics.presets import PRESETS

PRESET_NAMES = sorted(PRESETS)


def _perturbed(robot: RobotKinematics, seed: int) -> RobotKinematics:
    """Every row perturbed (betas included) and a non-trivial base_T_0."""
    rng = np.random.default_rng(seed)
    joints = tuple(
        dataclasses.replace(
            j,
            a=j.a + rng.normal(0.0, 0.5),
            d=j.d + rng.normal(0.0, 0.5),
            alpha=j.alpha + rng.normal(0.0, 0.05),
            theta_offset=j.theta_offset + rng.normal(0.0, 0.05),
            beta=rng.normal(0.0, 0.05),
        )
        for j in robot.joints
    )
    base = poses.pose_to_matrix([10.0, -5.0, 3.0, 1.0, -0.5, 0.3])
    return RobotKinematics(joints=joints, joint_limits_deg=robot.joint_limits_deg, base_T_0=base)


@pytest.mark.parametrize("name", PRESET_NAMES)
@pytest.mark.parametrize("perturb", [False, True])
def test_tcp_positions_equal_fk_dh(random_configs, name, perturb):
    preset = PRESETS[name]
    robot = _perturbed(preset.kinematics, 3) if perturb else preset.kinematics
    tool = poses.pose_to_matrix(preset.default_tool)
    Q = random_configs(robot, 200, seed=9)
    want = fk_dh(robot, Q, tool)[:, :3, 3]
    got = fk_kernels.tcp_positions(fk_kernels.dh_table(robot), robot.base_T_0, tool, Q)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)


@pytest.mark.parametrize("name", PRESET_NAMES)
def test_tcp_position_difference_equals_two_fk_dh(random_configs, name):
    """Identified (perturbed DH, base and tool) minus nominal, as two fk_dh calls give it."""
    preset = PRESETS[name]
    nominal, identified = preset.kinematics, _perturbed(preset.kinematics, 4)
    tool_n = poses.pose_to_matrix(preset.default_tool)
    tool_i = poses.pose_to_matrix(np.add(preset.default_tool, [0.3, -0.2, 0.5, 0.0, 0.0, 0.0]))
    Q = random_configs(nominal, 200, seed=10)
    want = fk_dh(identified, Q, tool_i)[:, :3, 3] - fk_dh(nominal, Q, tool_n)[:, :3, 3]
    got = fk_kernels.tcp_position_difference(
        fk_kernels.dh_table(identified), identified.base_T_0, tool_i,
        fk_kernels.dh_table(nominal), nominal.base_T_0, tool_n, Q,
    )  # fmt: skip
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
