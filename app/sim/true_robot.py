"""The "true" robot of the simulated cell: how a real arm differs from its controller's model.

The controller (nominal model: a preset's DH and default tool) computes joints by nominal IK;
the true robot goes where its *true* kinematics put it for those joints. Every effect below is
switched and sized by :class:`TrueRobotConfig`; the realised random values are drawn once from
``config.seed`` (numpy Generator, no global state) when the :class:`TrueRobot` is built.

Frames: every position/pose returned here is in the **true base frame {BR}** (where the robot
physically stands); the cell maps it to the tracker's world frame with the true World_T_BR.
The nominal base {B} differs from {BR} by the base error ``B_T_BR`` (used by the cell only).

Effects and default magnitudes (KR500-2830 class, 200 kg spindle):

- DH errors: a, d ~ N(0, 0.3 mm); alpha, theta offset ~ N(0, 0.02 deg) per joint, plus a Hayati
  beta of 0.03 deg about y on joint 2 (axes 2-3 nearly parallel; docs/design.md: left unmodelled it
  costs ~0.15 mm mean / 0.46 mm max on a KR500). Typical residuals of industrial arms before
  identification are 0.1-1 mm and 0.01-0.05 deg.
- Joint compliance: gravity torque of the links and the payload about axes 2 and 3 (from their
  centres of mass in the current configuration), deflection = torque / stiffness. Masses are
  estimates for a ~2.4 t KR500 (KUKA publishes the total only): upper arm 520 kg, forearm 420 kg
  with its COM near the elbow (the A4-A6 motors sit behind it), wrist 120 kg; spindle 200 kg.
  Stiffness k2 = 3.5e7, k3 = 1.2e7 N m/rad: the effective A2 stiffness includes the
  hydro-pneumatic counterbalance that carries most of the arm's own weight. This gives
  0.2-1 mm of sag at the TCP (0.8-1.0 mm across the li2023 regions; test-checked).
- Gear errors: cyclic transmission error per joint, a sum of sinusoids of the axis angle of
  orders (1, 2) per output revolution, amplitudes U(0.5, 1) x 0.008 deg, random phases
  (RV reducers: 0.3-1 arcmin peak to peak).
- Backlash (off by default): half the play (0.01 deg total) in the approach direction of each
  joint (+-1 per joint); no known approach -> no offset.
- Base error: true base vs nominal placement, N(0, 1 mm) translation and N(0, 0.02 deg)
  rotation (or an explicit pose); it matters only to whoever trusts the nominal placement.
- TCP error: true tool vs the controller's tool data, a pose in the controller's tool frame,
  N(0, 1 mm) and N(0, 0.05 deg) (or explicit: li2023 uses 7.4 mm / 0.8 deg, the size of the
  regional tool differences of Li et al. 2023, Tables 2-3).
- Repeatability: isotropic N(0, 0.015 mm) per coordinate on each reached TCP position, mean
  3-D scatter 0.024 mm (the brief's 0.02-0.03 mm; KUKA's +-0.08 mm ISO 9283 RP also holds
  thermal effects).

Compliance uses gravity along -z of {BR} (floor-mounted, levelled robot) and the torques of the
uncompensated geometry (first order: deflections are < 1e-4 rad, the second order is < 1 um).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from app.kinematics.dh import DHJoint, RobotKinematics, dh_transforms, fk_dh
from app.kinematics.poses import pose_to_matrix

_G = 9.80665


@dataclass(frozen=True)
class LinkMasses:
    """Masses (kg) and centres of mass of the moving links, for the gravity torques.

    COMs are placed on the link's centre line: ``upper_arm_com`` is the fraction of the way from
    the axis-2 origin (DH frame 1) to the axis-3 origin (frame 2); ``forearm_com`` the fraction from
    frame 2's origin to the wrist centre (frame 4); the wrist mass sits at the wrist centre.
    """

    upper_arm_kg: float = 520.0
    upper_arm_com: float = 0.45
    forearm_kg: float = 420.0
    forearm_com: float = 0.15
    wrist_kg: float = 120.0


@dataclass(frozen=True)
class TrueRobotConfig:
    """Which effects the true robot has and how large they are (mm, deg, kg, N m/rad).

    Explicit values (``dh_deltas``, ``base_error_pose``, ``tcp_error_pose``) replace the random
    draw of that effect; the ``*_sigma_*`` sizes are 1-sigma of the normal draws.
    """

    seed: int = 0
    # geometric (DH) errors
    dh_errors: bool = True
    dh_sigma_length_mm: float = 0.3
    dh_sigma_angle_deg: float = 0.02
    hayati_beta_23_deg: float = 0.03
    dh_deltas: tuple[tuple[float, float, float, float], ...] | None = None
    """Per joint (delta a mm, delta d mm, delta alpha deg, delta theta offset deg)."""
    # gravity compliance of joints 2 and 3
    compliance: bool = True
    masses: LinkMasses = field(default_factory=LinkMasses)
    stiffness_nm_per_rad: tuple[float, float] = (3.5e7, 1.2e7)
    payload_kg: float = 200.0
    payload_com_W_mm: tuple[float, float, float] = (250.0, 0.0, 250.0)
    """Payload centre of mass in the wrist frame {W} (spindle between flange and TCP)."""
    # cyclic gear transmission errors
    gear_errors: bool = True
    gear_amplitude_deg: float = 0.008
    gear_orders: tuple[int, ...] = (1, 2)
    # backlash
    backlash: bool = False
    backlash_deg: float = 0.01
    """Total play per joint; the joint sits at +-half of it depending on the approach."""
    # base error (nominal base {B} -> true base {BR})
    base_error: bool = True
    base_sigma_mm: float = 1.0
    base_sigma_deg: float = 0.02
    base_error_pose: tuple[float, float, float, float, float, float] | None = None
    # TCP error (controller tool frame -> true tool frame)
    tcp_error: bool = True
    tcp_sigma_mm: float = 1.0
    tcp_sigma_deg: float = 0.05
    tcp_error_pose: tuple[float, float, float, float, float, float] | None = None
    # repeatability
    repeatability: bool = True
    repeatability_sigma_mm: float = 0.015

    @classmethod
    def ideal(cls, seed: int = 0) -> TrueRobotConfig:
        """Every effect off: the true robot is the nominal model."""
        return cls(
            seed=seed,
            dh_errors=False,
            compliance=False,
            gear_errors=False,
            backlash=False,
            base_error=False,
            tcp_error=False,
            repeatability=False,
        )

    def only(self, *effects: str) -> TrueRobotConfig:
        """This config with every effect off except ``effects`` (field names such as
        ``"compliance"``); sizes are kept."""
        names: tuple[str, ...] = ("dh_errors", "compliance", "gear_errors", "backlash")
        names += ("base_error", "tcp_error", "repeatability")
        unknown = set(effects) - set(names)
        if unknown:
            raise ValueError(f"unknown effects {sorted(unknown)}; known: {names}")
        on = set(effects)
        return replace(
            self,
            dh_errors="dh_errors" in on,
            compliance="compliance" in on,
            gear_errors="gear_errors" in on,
            backlash="backlash" in on,
            base_error="base_error" in on,
            tcp_error="tcp_error" in on,
            repeatability="repeatability" in on,
        )


@dataclass(frozen=True)
class JointErrors:
    """Axis-value errors (deg, (..., 6)) the true robot adds to the commanded joints, by cause."""

    compliance_deg: NDArray[np.float64]
    gear_deg: NDArray[np.float64]
    backlash_deg: NDArray[np.float64]

    @property
    def total_deg(self) -> NDArray[np.float64]:
        return self.compliance_deg + self.gear_deg + self.backlash_deg


class TrueRobot:
    """A physical arm: true kinematics + joint-side effects + repeatability noise.

    ``nominal`` is the controller's model (a preset's kinematics). Built once; the realised
    errors are attributes (``true_kinematics``, ``B_T_BR``, ``tcp_error``, gear phases...).
    Only :meth:`position` / :meth:`pose` with ``noise=True`` consume the noise generator, so a
    fixed seed and a fixed call sequence reproduce every number.
    """

    def __init__(self, nominal: RobotKinematics, config: TrueRobotConfig | None = None) -> None:
        self.nominal = nominal
        self.config = cfg = config if config is not None else TrueRobotConfig()
        n = nominal.n_joints
        ss = np.random.SeedSequence(cfg.seed)
        geo, gear, base, tcp, noise = (np.random.default_rng(s) for s in ss.spawn(5))

        # Draw every random value even when its effect is off, so switching one effect does not
        # change the realisation of the others.
        dh_draw = np.column_stack(
            [
                geo.normal(0.0, cfg.dh_sigma_length_mm, n),
                geo.normal(0.0, cfg.dh_sigma_length_mm, n),
                geo.normal(0.0, cfg.dh_sigma_angle_deg, n),
                geo.normal(0.0, cfg.dh_sigma_angle_deg, n),
            ]
        )
        orders = np.asarray(cfg.gear_orders, dtype=float)
        amp = gear.uniform(0.5, 1.0, (n, orders.size)) * cfg.gear_amplitude_deg
        phase = gear.uniform(0.0, 2.0 * np.pi, (n, orders.size))
        base_draw = np.r_[
            base.normal(0.0, cfg.base_sigma_mm, 3), base.normal(0.0, cfg.base_sigma_deg, 3)
        ]
        tcp_draw = np.r_[
            tcp.normal(0.0, cfg.tcp_sigma_mm, 3), tcp.normal(0.0, cfg.tcp_sigma_deg, 3)
        ]
        self._noise = noise

        if cfg.dh_errors:
            deltas = dh_draw if cfg.dh_deltas is None else np.asarray(cfg.dh_deltas, dtype=float)
            if deltas.shape != (n, 4):
                raise ValueError(f"dh_deltas must be {n} rows of (a, d, alpha, theta)")
            beta = np.zeros(n)
            beta[1] = cfg.hayati_beta_23_deg
        else:
            deltas, beta = np.zeros((n, 4)), np.zeros(n)
        self.dh_deltas: NDArray[np.float64] = deltas
        """Realised (delta a, delta d, delta alpha, delta theta) per joint (mm, deg)."""
        self.true_kinematics: RobotKinematics = (
            nominal
            if not cfg.dh_errors
            else RobotKinematics(
                joints=tuple(
                    DHJoint(
                        a=j.a + deltas[i, 0],
                        d=j.d + deltas[i, 1],
                        alpha=j.alpha + deltas[i, 2],
                        theta_offset=j.theta_offset + deltas[i, 3],
                        direction=j.direction,
                        beta=j.beta + beta[i],
                    )
                    for i, j in enumerate(nominal.joints)
                ),
                joint_limits_deg=nominal.joint_limits_deg,
                base_T_0=nominal.base_T_0,
            )
        )
        self.gear_orders = orders
        self.gear_amplitude_deg: NDArray[np.float64] = (
            amp if cfg.gear_errors else np.zeros_like(amp)
        )
        self.gear_phase_rad: NDArray[np.float64] = phase
        base_pose = base_draw if cfg.base_error_pose is None else np.asarray(cfg.base_error_pose)
        self.B_T_BR: NDArray[np.float64] = (
            pose_to_matrix(base_pose) if cfg.base_error else np.eye(4)
        )
        """Nominal base {B} -> true base {BR}: World_T_BR = World_T_B . B_T_BR."""
        tcp_pose = tcp_draw if cfg.tcp_error_pose is None else np.asarray(cfg.tcp_error_pose)
        self.tcp_error: NDArray[np.float64] = (
            pose_to_matrix(tcp_pose) if cfg.tcp_error else np.eye(4)
        )
        """Controller tool frame -> true tool frame (T_T_Ttrue, 4x4)."""

    # -- tools --------------------------------------------------------------------------------
    def true_tool(self, controller_tool: ArrayLike) -> NDArray[np.float64]:
        """W_T_T of the physical tool whose controller data is ``controller_tool`` (4x4)."""
        return np.asarray(controller_tool, dtype=float) @ self.tcp_error

    # -- joint-side effects -------------------------------------------------------------------
    def gear_error_deg(self, joints_deg: ArrayLike) -> NDArray[np.float64]:
        """Cyclic transmission error (deg, axis values) at the commanded axis values."""
        q = np.radians(np.asarray(joints_deg, dtype=float))
        arg = q[..., :, None] * self.gear_orders + self.gear_phase_rad
        return np.sum(self.gear_amplitude_deg * np.sin(arg), axis=-1)

    def backlash_error_deg(self, joints_deg: ArrayLike, approach: ArrayLike | None) -> NDArray:
        """Half the play in the approach direction (+1 / -1 / 0 per joint); None -> zero."""
        q = np.asarray(joints_deg, dtype=float)
        if approach is None or not self.config.backlash:
            return np.zeros_like(q)
        s = np.sign(np.broadcast_to(np.asarray(approach, dtype=float), q.shape))
        return s * (0.5 * self.config.backlash_deg)

    def gravity_torques_nm(
        self, joints_deg: ArrayLike, *, payload_kg: float | None = None
    ) -> NDArray[np.float64]:
        """Gravity torques (N m) about axes 2 and 3, (..., 2), for the true geometry.

        Torque about a joint axis z through O: ``z . sum_b (c_b - O) x m_b g`` over the bodies
        beyond the joint (links, wrist, payload); positive along the DH z axis, so the elastic
        deflection ``torque / k`` is added to the DH angle theta.
        """
        cfg, m = self.config, self.config.masses
        payload = cfg.payload_kg if payload_kg is None else payload_kg
        frames = self._dh_frames(np.asarray(joints_deg, dtype=float))  # (..., 7, 4, 4): 0..6
        o1, o2, o4 = frames[..., 1, :3, 3], frames[..., 2, :3, 3], frames[..., 4, :3, 3]
        z1, z2 = frames[..., 1, :3, 2], frames[..., 2, :3, 2]
        T6 = frames[..., 6, :, :]
        c_upper = o1 + m.upper_arm_com * (o2 - o1)
        c_fore = o2 + m.forearm_com * (o4 - o2)
        c_pay = np.einsum("...ij,j->...i", T6[..., :3, :3], cfg.payload_com_W_mm) + T6[..., :3, 3]
        g = np.array([0.0, 0.0, -_G])

        def torque(origin: NDArray, axis: NDArray, bodies: list[tuple[float, NDArray]]) -> NDArray:
            tau = np.zeros(origin.shape[:-1])
            for mass, com in bodies:
                lever_m = (com - origin) * 1e-3
                tau = tau + np.einsum("...i,...i->...", axis, np.cross(lever_m, mass * g))
            return tau

        beyond3 = [(m.forearm_kg, c_fore), (m.wrist_kg, o4), (payload, c_pay)]
        tau2 = torque(o1, z1, [(m.upper_arm_kg, c_upper), *beyond3])
        tau3 = torque(o2, z2, beyond3)
        return np.stack([tau2, tau3], axis=-1)

    def compliance_error_deg(
        self, joints_deg: ArrayLike, *, payload_kg: float | None = None
    ) -> NDArray[np.float64]:
        """Axis-value deflection (deg, (..., 6)) of joints 2 and 3 under gravity."""
        q = np.asarray(joints_deg, dtype=float)
        out = np.zeros_like(q)
        if not self.config.compliance:
            return out
        tau = self.gravity_torques_nm(q, payload_kg=payload_kg)
        k = np.asarray(self.config.stiffness_nm_per_rad, dtype=float)
        direction = self.true_kinematics.array("direction")[1:3]
        # theta = direction * axis + offset, so a DH-angle deflection maps back with direction.
        out[..., 1:3] = np.degrees(tau / k) * direction
        return out

    def joint_errors(
        self,
        joints_deg: ArrayLike,
        approach: ArrayLike | None = None,
        *,
        payload_kg: float | None = None,
    ) -> JointErrors:
        """Every joint-side error at the commanded axis values (deg)."""
        q = np.asarray(joints_deg, dtype=float)
        return JointErrors(
            compliance_deg=self.compliance_error_deg(q, payload_kg=payload_kg),
            gear_deg=self.gear_error_deg(q) if self.config.gear_errors else np.zeros_like(q),
            backlash_deg=self.backlash_error_deg(q, approach),
        )

    # -- kinematics ---------------------------------------------------------------------------
    def _dh_frames(self, joints_deg: NDArray[np.float64]) -> NDArray[np.float64]:
        """Cumulative {BR}_T_i for i = 0..n of the true geometry (no joint-side effects)."""
        r = self.true_kinematics
        links = dh_transforms(
            r.theta_rad(joints_deg),
            r.array("d"),
            r.array("a"),
            np.radians(r.array("alpha")),
            np.radians(r.array("beta")),
        )
        batch = joints_deg.shape[:-1]
        out = np.empty((*batch, r.n_joints + 1, 4, 4))
        out[..., 0, :, :] = r.base_T_0
        for i in range(r.n_joints):
            out[..., i + 1, :, :] = out[..., i, :, :] @ links[..., i, :, :]
        return out

    def effective_joints_deg(
        self, joints_deg: ArrayLike, approach: ArrayLike | None = None
    ) -> NDArray[np.float64]:
        """Axis values the arm really sits at when ``joints_deg`` is commanded (deg)."""
        q = np.asarray(joints_deg, dtype=float)
        return q + self.joint_errors(q, approach).total_deg

    def noise_state(self) -> dict[str, Any]:
        """The repeatability generator's state (:meth:`set_noise_state` replays its draws)."""
        return copy.deepcopy(dict(self._noise.bit_generator.state))

    def set_noise_state(self, state: dict[str, Any]) -> None:
        self._noise.bit_generator.state = copy.deepcopy(state)

    def pose(
        self,
        joints_deg: ArrayLike,
        true_tool: ArrayLike | None = None,
        approach: ArrayLike | None = None,
        *,
        noise: bool = False,
    ) -> NDArray[np.float64]:
        """True {BR}_T_tool (..., 4, 4) for commanded axis values; ``true_tool`` is the physical
        W_T_T (4x4; None = wrist {W}). ``noise`` adds the repeatability scatter to the position."""
        q = np.asarray(joints_deg, dtype=float)
        T = fk_dh(self.true_kinematics, self.effective_joints_deg(q, approach), true_tool)
        if noise and self.config.repeatability:
            T = T.copy()
            T[..., :3, 3] += self._noise.normal(
                0.0, self.config.repeatability_sigma_mm, T[..., :3, 3].shape
            )
        return T

    def position(
        self,
        joints_deg: ArrayLike,
        true_tool: ArrayLike | None = None,
        approach: ArrayLike | None = None,
        *,
        noise: bool = True,
    ) -> NDArray[np.float64]:
        """True TCP positions (..., 3) in {BR}, mm; repeatability noise unless ``noise=False``."""
        return self.pose(joints_deg, true_tool, approach, noise=noise)[..., :3, 3]
