"""FixedOrientationIK / solve_near (the /compensate fixed point's IK) against a seeded solve:
the same configuration and the same refusal for every pose, on both presets."""

from __future__ import annotations

import numpy as np
import pytest

from app.kinematics import ik, ik_kernels
from app.kinematics.dh import fk_dh
from app.kinematics.presets import PRESETS

PRESET_NAMES = sorted(PRESETS)


def _outcome(f):  # type: ignore[no-untyped-def]
    try:
        return f(), None
    except ik.IKError as err:
        return None, err.code


@pytest.mark.parametrize("name", PRESET_NAMES)
def test_solve_near_equals_seeded_solve(preset_models, random_configs, name):
    """Moves of 0.01-20 mm at fixed orientation from random configurations (some near the
    wrist singularity, some pushed out of reach): solve_near answers as solve(seed) does,
    whether it continues the branch or falls back."""
    model, tool = preset_models[name]
    robot = PRESETS[name].kinematics
    Q = random_configs(robot, 150, seed=21)
    Q[:15, 4] = np.linspace(-1.0, 1.0, 15)  # |A5| <= 1 deg: some refused as near-singular
    T = fk_dh(robot, Q, tool)
    rng = np.random.default_rng(22)
    moves = rng.normal(size=(len(Q), 3))
    moves *= (np.geomspace(0.01, 20.0, len(Q)) / np.linalg.norm(moves, axis=1))[:, None]
    moves[-5:] *= 1e3  # beyond reach
    codes = set()
    for i in range(len(Q)):
        fik = ik.FixedOrientationIK(model, T[i], tool)
        target = T[i].copy()
        target[:3, 3] += moves[i]
        want, want_code = _outcome(
            lambda i=i, t=target: ik.solve(model, t, tool, seed_joints_deg=Q[i])
        )
        got, got_code = _outcome(lambda i=i, f=fik, t=target: f.solve_near(t[:3, 3], Q[i]))
        also, also_code = _outcome(lambda i=i, t=target: ik.solve_near(model, t, tool, Q[i]))
        assert got_code == want_code == also_code, (i, got_code, want_code)
        codes.add(want_code)
        if want_code is None:
            np.testing.assert_allclose(got, want, atol=1e-9, rtol=0)
            np.testing.assert_allclose(also, want, atol=1e-9, rtol=0)
            # and it is a solution: FK reaches the moved target
            np.testing.assert_allclose(fk_dh(robot, got, tool), target, atol=1e-8)
    assert None in codes and "unreachable" in codes


def test_nearest_turn_scalar_equals_vectorised(preset_models):
    """The compiled scalar turn choice (fast path returns the nearest representative when
    inside) equals the vectorised _nearest_turn on values around every limit."""
    model, _ = preset_models["kuka-kr500-2830"]
    rng = np.random.default_rng(5)
    for _ in range(300):
        q = rng.uniform(-400.0, 400.0, model.n_joints)
        ref = rng.uniform(-360.0, 360.0, model.n_joints)
        want = ik._nearest_turn(model, q, ref)
        for j in range(model.n_joints):
            lo, hi = model.limits_deg[j]
            found, got = ik_kernels.nearest_turn(float(q[j]), float(ref[j]), float(lo), float(hi))
            if np.isnan(want[j]):
                assert not found
            else:
                assert found
                assert got == pytest.approx(want[j], abs=1e-12)
