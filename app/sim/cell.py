"""The simulated robot cell: controller (nominal model), true robot, tracker and platform.

Frames (names as in Li et al. 2023, Sec. 2.2-3):

- ``{World}``: the laser tracker's frame; every *measured* quantity is in it.
- ``{B}``: the nominal robot base (the cell layout's placement ``world_T_base_nominal``); the
  controller takes and returns poses in base coordinates and does not know {B} from {BR}.
- ``{BR}``: the true base, ``world_T_base = world_T_base_nominal . B_T_BR``; error evaluations
  ("in the base frame") use it, as the tracker operator does after fitting the base.
- ``{P}``: the platform frame of three reference targets fixed beside the robot;
  ``platform_T_base`` (P_T_BR) is what an earlier base calibration found, so re-measuring the
  targets gives World_T_BR = World_T_P . P_T_BR even after the tracker was moved or drifted.
- ``{W}`` wrist (DH frame 6) and ``{T}`` tool: tool data are W_T_T poses (mm, KUKA A, B, C deg).

The controller commands joints by nominal IK of the commanded TCP frame with its active tool
(``command``); the physical tool on the flange is the controller's default tool plus the TCP
error, whatever tool data are active (editing tool data does not move the spindle). With
``tool_follows_data=True`` (a tool changer) each tool data set names its own physical tool,
with the same TCP error relative to it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from app.analysis.stats import ErrorStats
from app.kinematics.dh import RobotKinematics, fk_dh
from app.kinematics.poses import compose, invert, matrix_to_pose, pose_to_matrix, transform_points
from app.sim.tracker import LaserTracker
from app.sim.true_robot import TrueRobot

if TYPE_CHECKING:
    from app.kinematics.model import KinematicModel


class CommandRefusedError(ValueError):
    """The controller refused some commanded poses (nominal IK failed); ``codes`` per pose."""

    def __init__(self, codes: list[str | None]) -> None:
        self.codes = codes
        bad = [(i, c) for i, c in enumerate(codes) if c is not None]
        super().__init__(f"{len(bad)} of {len(codes)} poses refused, first: {bad[:5]}")


@dataclass(frozen=True)
class PlatformMeasurement:
    """One measurement of the platform targets, as an operator records it.

    ``targets_platform`` (3, 3) mm in {P} (their surveyed coordinates), ``targets_world`` (3, 3)
    mm measured by the tracker now, ``platform_T_base`` the stored P_T_BR pose (6,).
    """

    targets_platform: NDArray[np.float64]
    targets_world: NDArray[np.float64]
    platform_T_base: NDArray[np.float64]


@dataclass(frozen=True)
class UncompensatedErrors:
    """Positioning errors of commanded poses, ``errors_mm = p_true - p_desired`` in {BR}."""

    joints_deg: NDArray[np.float64]
    errors_mm: NDArray[np.float64]

    @property
    def norms_mm(self) -> NDArray[np.float64]:
        return np.linalg.norm(self.errors_mm, axis=-1)

    def summary(self) -> dict[str, float]:
        return ErrorStats.of(self.norms_mm).plain()


class SimulatedCell:
    """A robot cell whose every measurement comes from a true robot seen by a tracker."""

    def __init__(
        self,
        *,
        nominal: RobotKinematics,
        default_tool_pose: ArrayLike,
        true_robot: TrueRobot,
        world_T_base_nominal: ArrayLike,
        tracker: LaserTracker,
        base_T_platform: ArrayLike,
        targets_platform: ArrayLike,
        tool_follows_data: bool = False,
        home_deg: ArrayLike | None = None,
    ) -> None:
        if true_robot.nominal is not nominal:
            raise ValueError("the true robot must be built on the cell's nominal kinematics")
        self.nominal = nominal
        self.default_tool_pose = np.asarray(default_tool_pose, dtype=float).reshape(6)
        self.true_robot = true_robot
        self.world_T_base_nominal = np.asarray(world_T_base_nominal, dtype=float)
        self.tracker = tracker
        self.BR_T_P = np.asarray(base_T_platform, dtype=float)
        self.targets_platform = np.asarray(targets_platform, dtype=float).reshape(3, 3)
        self.tool_follows_data = tool_follows_data
        self.home_deg = None if home_deg is None else np.asarray(home_deg, dtype=float)
        self._model: KinematicModel | None = None

    # -- frames -------------------------------------------------------------------------------
    @property
    def world_T_base(self) -> NDArray[np.float64]:
        """True World_T_BR (4x4)."""
        return self.world_T_base_nominal @ self.true_robot.B_T_BR

    @property
    def world_T_platform(self) -> NDArray[np.float64]:
        return self.world_T_base @ self.BR_T_P

    @property
    def platform_T_base(self) -> NDArray[np.float64]:
        """P_T_BR (4x4), as an earlier base calibration stored it."""
        return invert(self.BR_T_P)

    @property
    def default_tool(self) -> NDArray[np.float64]:
        return pose_to_matrix(self.default_tool_pose)

    def physical_tool(self, active_tool_pose: ArrayLike | None = None) -> NDArray[np.float64]:
        """True W_T_T (4x4) of the tool on the flange while ``active_tool_pose`` is active."""
        data: ArrayLike = self.default_tool_pose
        if self.tool_follows_data and active_tool_pose is not None:
            data = active_tool_pose
        return self.true_robot.true_tool(pose_to_matrix(data))

    @property
    def model(self) -> KinematicModel:
        """The controller's KinematicModel (built on first use)."""
        if self._model is None:
            from app.kinematics.model import KinematicModel

            self._model = (
                KinematicModel(self.nominal)
                if self.home_deg is None
                else KinematicModel(self.nominal, home_deg=self.home_deg)
            )
        return self._model

    # -- the operator's measurements ----------------------------------------------------------
    def measure_platform_targets(self) -> PlatformMeasurement:
        """Measure the three platform targets with the tracker (world frame)."""
        world = transform_points(self.world_T_platform, self.targets_platform)
        return PlatformMeasurement(
            targets_platform=self.targets_platform.copy(),
            targets_world=self.tracker.measure(world),
            platform_T_base=matrix_to_pose(self.platform_T_base),
        )

    # -- the controller -----------------------------------------------------------------------
    def command(
        self,
        poses_base: ArrayLike,
        tool_pose: ArrayLike | None = None,
        *,
        seed_joints_deg: ArrayLike | None = None,
        allow_refused: bool = False,
    ) -> NDArray[np.float64]:
        """Joints (N, 6) deg the controller commands for TCP frames ``poses_base`` (N, 6) in base
        coordinates with the active tool ``tool_pose`` (W_T_T pose; None = default tool).

        Nominal IK (app.kinematics.ik.solve_batch), as the controller computes it. A refused
        pose raises :class:`CommandRefusedError` unless ``allow_refused`` (then its row is NaN).
        """
        from app.kinematics.ik import solve_batch

        tool = self.default_tool_pose if tool_pose is None else np.asarray(tool_pose, dtype=float)
        T = pose_to_matrix(np.atleast_2d(np.asarray(poses_base, dtype=float)))
        joints, codes = solve_batch(
            self.model, T, pose_to_matrix(tool), seed_joints_deg=seed_joints_deg
        )
        if not allow_refused and any(c is not None for c in codes):
            raise CommandRefusedError(list(codes))
        return np.asarray(joints, dtype=float)

    def nominal_tcp_base(
        self, joints_deg: ArrayLike, tool_pose: ArrayLike | None = None
    ) -> NDArray:
        """Where the controller believes the TCP is (N, 3), base coordinates."""
        tool = self.default_tool_pose if tool_pose is None else tool_pose
        return fk_dh(self.nominal, np.asarray(joints_deg, dtype=float), pose_to_matrix(tool))[
            ..., :3, 3
        ]

    # -- noise replay --------------------------------------------------------------------------
    def noise_state(self) -> dict[str, Any]:
        """The state of every noise source (tracker, repeatability). Restoring it with
        :meth:`set_noise_state` before each of several drills of the same poses gives every
        drill the same noise draws: a paired comparison of models (common random numbers)."""
        return {"tracker": self.tracker.noise_state(), "arm": self.true_robot.noise_state()}

    def set_noise_state(self, state: dict[str, Any]) -> None:
        self.tracker.set_noise_state(state["tracker"])
        self.true_robot.set_noise_state(state["arm"])

    # -- the true robot seen by the tracker ---------------------------------------------------
    def true_tcp_base(
        self,
        joints_deg: ArrayLike,
        active_tool: ArrayLike | None = None,
        *,
        approach: ArrayLike | None = None,
        noise: bool = False,
    ) -> NDArray[np.float64]:
        """True TCP positions (N, 3) in {BR}; noise-free unless ``noise`` (repeatability)."""
        return self.true_robot.position(
            joints_deg, self.physical_tool(active_tool), approach, noise=noise
        )

    def measure_tcp(
        self,
        joints_deg: ArrayLike,
        active_tool: ArrayLike | None = None,
        *,
        approach: ArrayLike | None = None,
    ) -> NDArray[np.float64]:
        """Tracker measurements (N, 3) in {World} of the physical TCP (SMR) at commanded joints:
        true kinematics + repeatability, mapped by the true World_T_BR, plus tracker noise.
        ``active_tool`` matters only with ``tool_follows_data``."""
        p_br = self.true_tcp_base(joints_deg, active_tool, approach=approach, noise=True)
        return self.tracker.measure(transform_points(self.world_T_base, p_br))

    def measure_frame(
        self,
        joints_deg: ArrayLike,
        active_tool: ArrayLike | None = None,
        *,
        approach: ArrayLike | None = None,
    ) -> NDArray[np.float64]:
        """6-DoF probe measurements of the physical tool frame, world poses (N, 6) (mm, KUKA
        A, B, C deg); orientation noise see :mod:`app.sim.tracker`."""
        T = self.true_robot.pose(joints_deg, self.physical_tool(active_tool), approach, noise=True)
        return matrix_to_pose(self.tracker.measure_frames(compose(self.world_T_base, T)))

    # -- evaluation ---------------------------------------------------------------------------
    def uncompensated_errors(
        self,
        poses_base: ArrayLike,
        tool_pose: ArrayLike | None = None,
        *,
        seed_joints_deg: ArrayLike | None = None,
    ) -> UncompensatedErrors:
        """|true TCP - desired| in {BR} when the controller commands ``poses_base`` as they are
        with ``tool_pose`` (default tool if None); noise-free (no repeatability, no tracker)."""
        poses = np.atleast_2d(np.asarray(poses_base, dtype=float))
        q = self.command(poses, tool_pose, seed_joints_deg=seed_joints_deg)
        return UncompensatedErrors(
            joints_deg=q, errors_mm=self.true_tcp_base(q, tool_pose) - poses[:, :3]
        )
