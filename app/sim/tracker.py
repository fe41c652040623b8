"""Simulated laser tracker: the world frame {World} of the cell is the tracker's own frame.

Noise model (Leica AT901 class): the maximum permissible error of a 3-D point is quoted as
U_xyz = +-(15 um + 6 um/m) with the distance from the tracker in metres; we read it as
2 sigma per coordinate, so each coordinate gets isotropic N(0, sigma(r)^2) with
``sigma(r) = (0.015 mm + 0.006 mm/m * r) / 2`` (the ELM paper quotes 7.5 + 3 um/m, the same
numbers at 1 sigma). At 3-4 m that is about 0.017 mm per coordinate.

6-DoF probe (for regional tool calibration, a Leica T-Mac-like target): the frame's position
has the point noise above; its orientation gets an independent rotation vector
N(0, 0.005 deg) per axis (T-Mac: 0.01 deg at 2 sigma).

Drift (off by default): the tracker's frame creeps linearly in time (translation mm/h,
rotation deg/h about a fixed axis), and every measured point advances the tracker's clock by
``seconds_per_point``; re-measuring the platform targets is how a campaign removes it
(Li et al. 2023, Sec. 3: World_T_BR = World_T_P . P_T_BR).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation


@dataclass(frozen=True)
class TrackerConfig:
    """Noise and drift of the tracker (mm, deg, hours)."""

    seed: int = 0
    noise: bool = True
    sigma_const_mm: float = 0.0075
    sigma_per_m_mm: float = 0.003
    orientation_sigma_deg: float = 0.005
    drift: bool = False
    drift_mm_per_h: tuple[float, float, float] = (0.02, -0.01, 0.015)
    drift_deg_per_h: tuple[float, float, float] = (0.0, 0.0, 0.001)
    seconds_per_point: float = 4.0


class LaserTracker:
    """Measures points and frames given in the world (tracker) frame at time zero."""

    def __init__(self, config: TrackerConfig | None = None) -> None:
        self.config = config if config is not None else TrackerConfig()
        self._rng = np.random.default_rng(np.random.SeedSequence(self.config.seed).spawn(1)[0])
        self.clock_s = 0.0

    def noise_state(self) -> dict[str, Any]:
        """The noise generator's state and the clock: :meth:`set_noise_state` replays the
        same noise draws (benchmarks measure every model under the same noise)."""
        return {"rng": copy.deepcopy(self._rng.bit_generator.state), "clock_s": self.clock_s}

    def set_noise_state(self, state: dict[str, Any]) -> None:
        self._rng.bit_generator.state = copy.deepcopy(state["rng"])
        self.clock_s = float(state["clock_s"])

    def sigma_mm(self, points_world: ArrayLike) -> NDArray[np.float64]:
        """Per-coordinate 1-sigma (mm) at each point, from its distance to the tracker."""
        p = np.asarray(points_world, dtype=float)
        r_m = np.linalg.norm(p, axis=-1) * 1e-3
        return self.config.sigma_const_mm + self.config.sigma_per_m_mm * r_m

    def _drift(self, t_s: NDArray[np.float64]) -> tuple[Rotation, NDArray[np.float64]]:
        """Rotation and translation of the drifted tracker frame at times ``t_s``."""
        h = t_s[:, None] / 3600.0
        rot = Rotation.from_rotvec(np.radians(np.asarray(self.config.drift_deg_per_h) * h))
        return rot, np.asarray(self.config.drift_mm_per_h) * h

    def _times(self, n: int) -> NDArray[np.float64]:
        t = self.clock_s + self.config.seconds_per_point * np.arange(n, dtype=np.float64)
        self.clock_s += self.config.seconds_per_point * n
        return t

    def measure(self, points_world: ArrayLike) -> NDArray[np.float64]:
        """Measured coordinates (..., 3) of true world points (..., 3); NaN rows pass through."""
        p = np.asarray(points_world, dtype=float)
        flat = p.reshape(-1, 3)
        out = flat.copy()
        t = self._times(flat.shape[0])
        if self.config.drift:
            rot, shift = self._drift(t)
            out = rot.inv().apply(out - shift)
        if self.config.noise:
            sig = self.sigma_mm(np.nan_to_num(flat))
            out = out + self._rng.normal(0.0, 1.0, out.shape) * sig[:, None]
        return out.reshape(p.shape)

    def measure_frames(self, world_T_frame: ArrayLike) -> NDArray[np.float64]:
        """Measured 6-DoF frames (..., 4, 4) of true world frames (position + orientation noise)."""
        T = np.asarray(world_T_frame, dtype=float)
        flat = T.reshape(-1, 4, 4).copy()
        t = self._times(flat.shape[0])
        bad = np.isnan(flat).any(axis=(1, 2))
        Rm = flat[:, :3, :3].copy()
        Rm[bad] = np.eye(3)
        R = Rotation.from_matrix(Rm)
        pos = flat[:, :3, 3]
        if self.config.drift:
            rot, shift = self._drift(t)
            pos = rot.inv().apply(pos - shift)
            R = rot.inv() * R
        if self.config.noise:
            sig = self.sigma_mm(np.nan_to_num(flat[:, :3, 3]))
            pos = pos + self._rng.normal(0.0, 1.0, pos.shape) * sig[:, None]
            dr = self._rng.normal(0.0, np.radians(self.config.orientation_sigma_deg), pos.shape)
            R = Rotation.from_rotvec(dr) * R
        out = np.zeros_like(flat)
        out[:, :3, :3] = R.as_matrix()
        out[:, :3, 3] = pos
        out[:, 3, 3] = 1.0
        out[bad] = np.nan
        return out.reshape(T.shape)
