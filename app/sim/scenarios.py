"""Scenarios of the two source papers as data: robot, true-robot errors, cell layout and plans.

``li2023`` (Li et al. 2023, Sec. 3-4): a KUKA KR500-2830 (preset = Table 1 DH, Omega_0 default
tool) drills a curved skin: a barrel whose axis is parallel to base X through (y, z) =
(0, 1000) mm, radius 1200 mm, the drill (tool X, KUKA's working axis) along the skin normal
``(0, sin phi, -cos phi)``, i.e. the TCP frame is ``Rx(phi) . Ry(90 deg)`` in the base frame:
tool orientations rotated about base X. Four regions (Li et al. 2023, Fig. 9: -110..-40 and 40..110
deg) are centred at phi = -92.5, -57.5 (regions 1-2, drilling towards -Y) and 57.5, 92.5 deg
(regions 3-4, towards +Y), all at x = 2000 mm: one arm configuration each inside the KR500's
axis ranges with |A5| = 59-75 deg (away from the wrist singularity). Each region has a
300 x 300 x 500 mm (x, y, z) sampling box centred on its {TDR}, a Latin hypercube plan of 100
points (``latin_hypercube_box``) whose orientation is the skin normal at the point's angle
about the barrel axis, tilted by up to +-3 deg about the tool's Y and Z (a doubly curved
part), and 64/27/45/50 drill poses on the skin (a grid of holes in x and arc length).

True-robot errors of li2023 (module :mod:`app.sim.true_robot` for the default sizes):
the dominant term is the TCP error, which Li et al. Tables 2/3 measure directly: the regional tools
differ from the least-squares default tool Omega_0 by 9-10 mm (mostly in y of {W}) and by ~1 deg.
We put a TCP error of 7.4 mm (tool frame: -2.72, 6.90, 0.88 mm) and 0.8 deg; rotated with the
tool about base X it adds to the rest of the error (3-4.5 mm, roughly fixed in the base frame:
DH errors 2-3.5 mm, mostly the 0.05 deg zero offsets of A1-A3; compliance 0.8-1.0 mm; gear
errors 0.1-0.3 mm) on one side and partly cancels it on the other, which is Li et al. 2023's Table 4
pattern (regions 1-2: 9.3-10.6 mm; regions 3-4: 3.4-8.0 mm). The TCP translation and the three
zero offsets were fitted (scipy least_squares) to Table 4's per-region min/max. Result on the
test poses (bench/sim_scenarios.py): regions 1-4 mean 10.5 / 9.2 / 4.7 / 6.1 mm, ranges
[9.9, 11.1], [8.6, 9.9], [4.2, 5.2], [5.5, 6.7] mm; the ranges within a region are narrower
than the paper's. The base error is 1.2 mm / 0.03 deg; repeatability as the default.

``elm2018`` (ELM paper, Sec. "Experimental results"): a KUKA KR210 R2700 with a drilling end
effector (~120 kg), 2000 Latin hypercube points in a 700 x 1400 x 900 mm drilling workspace in
front of the robot, the drill pitched 60 deg down (a sloped panel; +-5 deg tilts, |A5| > 18 deg),
split 1000 train / 150 validation / 850 test by a seeded permutation. The paper reports errors
*after* base-frame and TCP calibration: mean 0.3816 mm, max 1.0207 mm (its Table 2). We size
the robot's own errors (DH N(0, 0.3 mm) / N(0, 0.025 deg), Hayati beta 0.01 deg; gravity
compliance of a ~1.1 t arm with a 120 kg effector, k2 = 9.6e6, k3 = 3.6e6 N m/rad; gear errors
0.01 deg) so that after a least-squares base + TCP fit on the 1000 training points
(:func:`base_tcp_calibrated_errors`) the other 1000 points show mean 0.35 mm and max 1.13 mm
(the 150 validation points: 0.35 / 0.89 mm); base and TCP errors themselves can be any size
(that fit absorbs them).

Cell layout (both): the tracker (world origin) stands about 3 m from the robot base and 1.2 m
above the floor; three platform targets lie on the floor beside the robot.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from app.calibration.plans import latin_hypercube_box
from app.kinematics.dh import fk_dh
from app.kinematics.poses import matrix_to_pose, pose_to_matrix, transform_points
from app.kinematics.presets import PRESETS, RobotPreset
from app.sim.cell import SimulatedCell, UncompensatedErrors
from app.sim.tracker import LaserTracker, TrackerConfig
from app.sim.true_robot import LinkMasses, TrueRobot, TrueRobotConfig


@dataclass(frozen=True)
class RegionSpec:
    """A drilling region: centre {TDR} (base frame pose), routing angle, sampling box, plans."""

    name: str
    center_pose: NDArray[np.float64]
    max_angle_deg: float
    box_size_mm: NDArray[np.float64]
    plan_poses: NDArray[np.float64]
    """Sampling plan (n, 6): base frame poses (mm, KUKA A, B, C deg)."""
    test_poses: NDArray[np.float64]
    """Drill (evaluation) poses (m, 6) in the base frame."""
    status: int | None = None
    """The arm configuration (KUKA S) the cell works the region in; None: the one nearest the
    cell's home configuration."""

    @property
    def bounds_mm(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(lower, upper) corners of the sampling box in the base frame (mm)."""
        c = self.center_pose[:3]
        return c - self.box_size_mm / 2.0, c + self.box_size_mm / 2.0


@dataclass(frozen=True)
class Scenario:
    """Everything needed to build a :class:`SimulatedCell` and run a paper's experiment."""

    name: str
    description: str
    robot_preset: str
    true_robot: TrueRobotConfig
    tracker: TrackerConfig
    world_T_base_nominal_pose: tuple[float, float, float, float, float, float]
    base_T_platform_pose: tuple[float, float, float, float, float, float]
    targets_platform: tuple[tuple[float, float, float], ...]
    home_deg: tuple[float, ...]
    regions: tuple[RegionSpec, ...]
    split: dict[str, NDArray[np.int64]] = field(default_factory=dict)
    """Index sets into the (single) region's plan, e.g. train / validation / test (elm2018)."""
    reference: dict[str, object] = field(default_factory=dict)
    """The paper's published numbers this scenario is tuned against."""

    @property
    def preset(self) -> RobotPreset:
        return PRESETS[self.robot_preset]

    def region(self, name: str) -> RegionSpec:
        for r in self.regions:
            if r.name == name:
                return r
        raise KeyError(f"scenario {self.name!r} has no region {name!r}")

    def make_cell(
        self,
        *,
        true_robot: TrueRobotConfig | None = None,
        tracker: TrackerConfig | None = None,
    ) -> SimulatedCell:
        """A fresh cell (its own noise streams) of this scenario; configs may be overridden."""
        preset = self.preset
        return SimulatedCell(
            nominal=preset.kinematics,
            default_tool_pose=preset.default_tool,
            true_robot=TrueRobot(preset.kinematics, true_robot or self.true_robot),
            world_T_base_nominal=pose_to_matrix(self.world_T_base_nominal_pose),
            tracker=LaserTracker(tracker or self.tracker),
            base_T_platform=pose_to_matrix(self.base_T_platform_pose),
            targets_platform=self.targets_platform,
            home_deg=self.home_deg,
        )


# -- li2023 ---------------------------------------------------------------------------------
LI2023_BARREL_AXIS_YZ = (0.0, 1000.0)
LI2023_BARREL_RADIUS_MM = 1200.0
LI2023_REGION_X_MM = 2000.0
LI2023_REGION_PHI_DEG = (-92.5, -57.5, 57.5, 92.5)
LI2023_TEST_GRID = ((8, 8), (9, 3), (9, 5), (10, 5))  # (holes along x, rows around): 64/27/45/50
LI2023_BOX_MM = (300.0, 300.0, 500.0)
LI2023_PLAN_POINTS = 100
LI2023_TILT_DEG = 3.0
LI2023_MAX_ANGLE_DEG = 20.0

LI2023_ROBOT = TrueRobotConfig(
    seed=2023,
    # (delta a mm, delta d mm, delta alpha deg, delta theta deg) per joint: 0.1-0.5 mm and
    # 0.01-0.05 deg; the zero offsets of A1-A3 (bounded to 0.05 deg) and the TCP translation
    # were fitted once (scipy least_squares on the regions' min/max) to Li et al. 2023, Table 4's
    # first row.
    dh_deltas=(
        (0.35, -0.4, 0.012, -0.05),
        (-0.5, 0.3, -0.02, 0.05),
        (0.25, -0.2, 0.015, 0.05),
        (0.2, 0.45, -0.018, -0.02),
        (-0.15, 0.1, 0.01, 0.025),
        (0.1, -0.2, 0.008, -0.015),
    ),
    base_error_pose=(0.8, -0.6, 0.7, 0.02, -0.015, 0.01),
    tcp_error_pose=(-2.72, 6.90, 0.88, 0.5, -0.4, 0.45),
)


def skin_orientation(phi_deg: ArrayLike) -> Rotation:
    """TCP orientations (stacked) of a drill along the barrel normal at ``phi_deg`` about base X."""
    phi = np.asarray(phi_deg, dtype=float).reshape(-1, 1)
    return Rotation.from_euler("x", phi, degrees=True) * (
        Rotation.from_euler("y", 90.0, degrees=True)
    )


def _skin_point(x_mm: ArrayLike, phi_deg: ArrayLike) -> NDArray[np.float64]:
    x = np.asarray(x_mm, dtype=float)
    ph = np.radians(np.asarray(phi_deg, dtype=float))
    y0, z0 = LI2023_BARREL_AXIS_YZ
    r = LI2023_BARREL_RADIUS_MM
    return np.stack(
        np.broadcast_arrays(x, y0 + r * np.sin(ph), z0 - r * np.cos(ph)), axis=-1
    ).astype(float)


def _poses(positions: NDArray, rot: Rotation) -> NDArray[np.float64]:
    T = np.zeros((len(positions), 4, 4))
    T[:, :3, :3] = rot.as_matrix()
    T[:, :3, 3] = positions
    T[:, 3, 3] = 1.0
    return matrix_to_pose(T)


def _li2023_region(k: int, phi_c: float, seed: int) -> RegionSpec:
    center_pos = _skin_point(LI2023_REGION_X_MM, phi_c)
    center = _poses(center_pos[None], skin_orientation([phi_c]))[0]
    box = np.asarray(LI2023_BOX_MM)
    pos = latin_hypercube_box(center_pos, box, LI2023_PLAN_POINTS, seed=seed + k)
    y0, z0 = LI2023_BARREL_AXIS_YZ
    phi = np.degrees(np.arctan2(pos[:, 1] - y0, -(pos[:, 2] - z0)))
    rng = np.random.default_rng(seed + 100 + k)
    tilt = np.zeros((len(pos), 3))
    tilt[:, 1:] = rng.uniform(-LI2023_TILT_DEG, LI2023_TILT_DEG, (len(pos), 2))
    rot = skin_orientation(phi) * Rotation.from_rotvec(tilt, degrees=True)
    plan = _poses(pos, rot)

    nx, ns = LI2023_TEST_GRID[k]
    xs = LI2023_REGION_X_MM + np.linspace(-120.0, 120.0, nx)
    arc = np.linspace(-180.0, 180.0, ns) if ns > 1 else np.zeros(1)
    dphi = np.degrees(arc / LI2023_BARREL_RADIUS_MM)
    X, DP = np.meshgrid(xs, phi_c + dphi, indexing="ij")
    test_pos = _skin_point(X.ravel(), DP.ravel())
    tests = _poses(test_pos, skin_orientation(DP.ravel()))
    return RegionSpec(
        name=f"region-{k + 1}",
        center_pose=center,
        max_angle_deg=LI2023_MAX_ANGLE_DEG,
        box_size_mm=box,
        plan_poses=plan,
        test_poses=tests,
    )


def _li2023() -> Scenario:
    seed = 2023
    return Scenario(
        name="li2023",
        description="KUKA KR500-2830 drilling a curved skin, four regions with tool orientations "
        "rotated about base X (Li et al. 2023, Sec. 3-4)",
        robot_preset="kuka-kr500-2830",
        true_robot=LI2023_ROBOT,
        tracker=TrackerConfig(seed=seed),
        world_T_base_nominal_pose=(2600.0, -1800.0, -1200.0, 40.0, 0.0, 0.0),
        base_T_platform_pose=(-900.0, 1300.0, 0.0, 90.0, 0.0, 0.0),
        targets_platform=((0.0, 0.0, 0.0), (900.0, 0.0, 0.0), (100.0, 600.0, 40.0)),
        home_deg=(0.0, -90.0, 90.0, 0.0, 60.0, 0.0),
        regions=tuple(_li2023_region(k, phi, seed) for k, phi in enumerate(LI2023_REGION_PHI_DEG)),
        reference={
            "source": "Li et al. 2023, Table 4, first row (uncompensated, default tool)",
            "uncompensated_range_mm": {
                "region-1": (9.2737, 10.6342),
                "region-2": (9.4061, 10.3392),
                "region-3": (3.4253, 5.6238),
                "region-4": (4.455, 7.997),
            },
        },
    )


# -- elm2018 --------------------------------------------------------------------------------
ELM2018_CENTER_MM = (1850.0, 0.0, 1000.0)
ELM2018_BOX_MM = (700.0, 1400.0, 900.0)
ELM2018_PITCH_DEG = 60.0
ELM2018_TILT_DEG = 5.0
ELM2018_SPLIT = (1000, 150)

ELM2018_ROBOT = TrueRobotConfig(
    seed=2018,
    dh_sigma_length_mm=0.3,
    dh_sigma_angle_deg=0.025,
    hayati_beta_23_deg=0.01,
    masses=LinkMasses(upper_arm_kg=230.0, forearm_kg=190.0, wrist_kg=50.0),
    stiffness_nm_per_rad=(9.6e6, 3.6e6),
    payload_kg=120.0,
    payload_com_W_mm=(150.0, 0.0, 250.0),
    gear_amplitude_deg=0.01,
    base_sigma_mm=1.0,
    tcp_sigma_mm=0.5,
)


def _elm2018() -> Scenario:
    seed = 2018
    n = 2000
    pos = latin_hypercube_box(ELM2018_CENTER_MM, ELM2018_BOX_MM, n, seed=seed)
    rng = np.random.default_rng(seed)
    tilt = np.zeros((n, 3))
    tilt[:, 1:] = rng.uniform(-ELM2018_TILT_DEG, ELM2018_TILT_DEG, (n, 2))
    rot = Rotation.from_euler("y", ELM2018_PITCH_DEG, degrees=True) * Rotation.from_rotvec(
        tilt, degrees=True
    )
    plan = _poses(pos, rot)
    center = _poses(
        np.asarray([ELM2018_CENTER_MM]), Rotation.from_euler("y", [ELM2018_PITCH_DEG], degrees=True)
    )
    perm = rng.permutation(n)
    n_train, n_val = ELM2018_SPLIT
    region = RegionSpec(
        name="workspace",
        center_pose=center[0],
        max_angle_deg=30.0,
        box_size_mm=np.asarray(ELM2018_BOX_MM),
        plan_poses=plan,
        test_poses=plan[perm[n_train + n_val :]],
    )
    return Scenario(
        name="elm2018",
        description="KUKA KR210 R2700 aviation drilling robot, 2000 points in a drilling "
        "workspace (ELM paper)",
        robot_preset="kuka-kr210-r2700",
        true_robot=ELM2018_ROBOT,
        tracker=TrackerConfig(seed=seed),
        world_T_base_nominal_pose=(2800.0, 1500.0, -1200.0, -30.0, 0.0, 0.0),
        base_T_platform_pose=(-700.0, -1200.0, 0.0, 0.0, 0.0, 0.0),
        targets_platform=((0.0, 0.0, 0.0), (800.0, 0.0, 0.0), (50.0, 500.0, 30.0)),
        home_deg=(0.0, -90.0, 90.0, 0.0, 45.0, 0.0),
        regions=(region,),
        split={
            "train": np.sort(perm[:n_train]),
            "validation": np.sort(perm[n_train : n_train + n_val]),
            "test": np.sort(perm[n_train + n_val :]),
        },
        reference={
            "source": "ELM paper, Table 2, before compensation (after base and TCP calibration)",
            "mean_mm": 0.3816,
            "max_mm": 1.0207,
            "range_mm": (0.0851, 1.0207),
        },
    )


# -- li2023-away ----------------------------------------------------------------------------
LI2023_AWAY_STATUS = 6
"""KUKA S of the wrist-flipped branch (A5 < 0) of every li2023 region: the one other branch
inside the KR500's axis ranges there (the elbow alternatives are outside them)."""


def _li2023_away() -> Scenario:
    base = _li2023()
    return replace(
        base,
        name="li2023-away",
        description="li2023's cell and regions worked in the wrist-flipped configuration "
        "(A5 < 0, KUKA S = 6): a branch away from the one nearest home, for the "
        "configuration guards",
        regions=tuple(replace(r, status=LI2023_AWAY_STATUS) for r in base.regions),
        reference={"source": "li2023 (its regions in another arm configuration)"},
    )


SCENARIOS: dict[str, Scenario] = {s.name: s for s in (_li2023(), _elm2018(), _li2023_away())}


def get_scenario(name: str) -> Scenario:
    """The scenario called ``name`` (``li2023``, ``elm2018``, ``li2023-away``)."""
    try:
        return SCENARIOS[name]
    except KeyError:
        raise KeyError(f"unknown scenario {name!r}; known: {sorted(SCENARIOS)}") from None


# -- evaluation -----------------------------------------------------------------------------
def region_seed_joints(cell: SimulatedCell, region: RegionSpec) -> NDArray[np.float64]:
    """The controller's joints (6,) at the region centre {TDR} with the default tool, in the
    region's configuration (``region.status``, else the one nearest home): the IK seed that
    keeps a region's poses on one arm configuration."""
    if region.status is None:
        return cell.command(region.center_pose[None])[0]
    from app.kinematics.ik import solve

    return solve(
        cell.model, pose_to_matrix(region.center_pose), cell.default_tool, status=region.status
    )


def uncompensated_by_region(
    cell: SimulatedCell, scenario: Scenario, *, which: str = "test"
) -> dict[str, UncompensatedErrors]:
    """Per region, |true TCP - desired| in {BR} with the default tool (``which``: ``test`` or
    ``plan`` poses)."""
    out: dict[str, UncompensatedErrors] = {}
    for region in scenario.regions:
        poses = region.test_poses if which == "test" else region.plan_poses
        seed = region_seed_joints(cell, region)
        out[region.name] = cell.uncompensated_errors(poses, seed_joints_deg=seed)
    return out


@dataclass(frozen=True)
class CalibratedErrors:
    """Residual errors after a least-squares base frame + TCP (translation) fit."""

    world_T_base: NDArray[np.float64]
    tool_xyz_mm: NDArray[np.float64]
    errors_mm: NDArray[np.float64]
    """(n_eval, 3) measured - nominal in the fitted base frame."""
    fit_rms_mm: float

    @property
    def norms_mm(self) -> NDArray[np.float64]:
        return np.linalg.norm(self.errors_mm, axis=-1)


def base_tcp_calibrated_errors(
    cell: SimulatedCell,
    joints_deg: ArrayLike,
    measured_world: ArrayLike,
    fit_idx: ArrayLike,
    eval_idx: ArrayLike,
) -> CalibratedErrors:
    """Errors as an operator sees them after base-frame and TCP calibration (ELM paper):
    World_T_B and the tool translation fitted by least squares (scipy) to the ``fit_idx``
    points, errors of the ``eval_idx`` points in that fitted base with that tool.

    A best-case stand-in for the paper's L-path base and XYZ-4-point TCP procedures (which
    live in app.calibration): what remains is the part of the robot's error no rigid base
    and tool offset can absorb.
    """
    q = np.asarray(joints_deg, dtype=float)
    pw = np.asarray(measured_world, dtype=float)
    fit, ev = np.asarray(fit_idx), np.asarray(eval_idx)
    wrist = fk_dh(cell.nominal, q)  # B_T_W, nominal
    t0 = cell.default_tool[:3, 3]
    T_guess = cell.world_T_base_nominal

    def unpack(x: NDArray) -> tuple[NDArray, NDArray]:
        T = T_guess.copy()
        T[:3, :3] = Rotation.from_rotvec(x[:3]).as_matrix() @ T_guess[:3, :3]
        T[:3, 3] = T_guess[:3, 3] + x[3:6]
        return T, t0 + x[6:9]

    def residual(x: NDArray) -> NDArray:
        T, t = unpack(x)
        p_base = transform_points(wrist[fit], t)
        return (transform_points(T, p_base) - pw[fit]).ravel()

    sol = least_squares(residual, np.zeros(9), x_scale=np.r_[np.full(3, 1e-3), np.ones(6)])
    T, t = unpack(sol.x)
    p_meas_base = transform_points(np.linalg.inv(T), pw[ev])
    err = p_meas_base - transform_points(wrist[ev], t)
    return CalibratedErrors(
        world_T_base=T,
        tool_xyz_mm=t,
        errors_mm=err,
        fit_rms_mm=float(np.sqrt(np.mean(sol.fun**2) * 3)),
    )


def elm2018_errors(cell: SimulatedCell, scenario: Scenario) -> CalibratedErrors:
    """The elm2018 experiment's "before compensation" errors: command every plan pose with the
    default tool, measure with the tracker, calibrate base + TCP on the training split and
    evaluate on validation + test."""
    region = scenario.regions[0]
    seed = region_seed_joints(cell, region)
    q = cell.command(region.plan_poses, seed_joints_deg=seed)
    pw = cell.measure_tcp(q)
    ev = np.sort(np.r_[scenario.split["validation"], scenario.split["test"]])
    return base_tcp_calibrated_errors(cell, q, pw, scenario.split["train"], ev)


def with_true_robot(scenario: Scenario, **changes: Any) -> Scenario:
    """The scenario with some TrueRobotConfig fields replaced (tuning, tests); the names and
    values go to :func:`dataclasses.replace` as given (a field of any type)."""
    return replace(scenario, true_robot=replace(scenario.true_robot, **changes))
