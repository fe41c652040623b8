"""Compile (or load from numba's cache) every compiled kernel of the /compensate hot path.

A fresh install compiles them in tens of seconds, a cached start in about a second: the
service runs :func:`warm_up_kernels` at start-up, off the event loop, so that no request pays
for it (the Docker image runs it at build time).
"""

from __future__ import annotations

import threading
import time

import numpy as np

from app.compensation import kernels as comp_kernels
from app.kinematics import fk_kernels, ik_kernels, poses
from app.kinematics.ik import (
    FixedOrientationIK,
    _kernel_consts,
    solve,
    solve_batch,
    solve_branches,
)
from app.kinematics.model import KinematicModel
from app.kinematics.presets import PRESETS

_WARM_LOCK = threading.Lock()
_warm_s: float | None = None


def warm_up_kernels() -> float:
    """Compile (or load from numba's cache) every compiled kernel of the hot path, once per
    process; returns the seconds that took.

    A fresh install compiles them in tens of seconds, a cached start in about a second: the
    service runs this at start-up, off the event loop, so that no /compensate request
    pays for it (the Docker image runs it at build time)."""
    global _warm_s
    with _WARM_LOCK:
        if _warm_s is None:
            _warm_s = _warm_up()
        return _warm_s


def _warm_up() -> float:
    t = time.perf_counter()
    preset = PRESETS["kuka-kr210-r2700"]
    kin = KinematicModel(preset.kinematics)
    tool = poses.pose_to_matrix(preset.default_tool)
    q = np.array([10.0, -80.0, 100.0, 20.0, 30.0, 40.0])
    T = kin.fk(q, tool)
    solve(kin, T, tool, seed_joints_deg=q)
    FixedOrientationIK(kin, T, tool).solve_near(T[:3, 3], q)
    solve_batch(kin, T[None], tool)
    solve_branches(kin, T, tool, q)
    K, CH = _kernel_consts(kin)  # type: ignore[misc]
    XT = np.ascontiguousarray(q[:, None])
    ones = np.ones(6)
    comp_kernels.choose_branch_batch(K, CH, T[None], tool, q, XT, ones, q, q, 1.0, 1e-10)
    ik_kernels.status_turn(ik_kernels.status_turn_consts(preset.kinematics), q)
    X = np.zeros((2, 6))
    comp_kernels.kriging_predict(
        X.T.copy(), X, np.zeros(3, dtype=np.int64), np.ones(3), np.ones((3, 2)), np.zeros(3)
    )
    comp_kernels.gp_ard_predict(X.T.copy(), X, np.ones((3, 6)), np.ones((3, 2)), np.zeros(3))
    comp_kernels.nearest_distance(X.T.copy(), X)
    comp_kernels.idw_predict(X.T.copy(), X, np.ones((2, 3)), 1, 2.0, True)
    comp_kernels.elm_predict(X[:, :3], np.zeros(3), np.ones(3), np.ones((3, 2)), np.ones(2),
                             np.ones((2, 3)), 0)  # fmt: skip
    dh = fk_kernels.dh_table(preset.kinematics)
    fk_kernels.tcp_positions(dh, np.eye(4), tool, q[None])
    fk_kernels.tcp_position_difference(dh, np.eye(4), tool, dh, np.eye(4), tool, q[None])
    consts = FixedOrientationIK(kin, T, tool).compiled
    if consts is not None:
        kin_parts = (dh, np.eye(4), tool, dh, np.eye(4), tool)
        predictor = comp_kernels.JointPredictor.of(XT, kinematics=kin_parts)
        comp_kernels.run_fixed_point(consts, T[:3, 3].copy(), q, predictor, 1e-3, 2, 5.0, 1e-9,
                                     1e-10)  # fmt: skip
    return time.perf_counter() - t
