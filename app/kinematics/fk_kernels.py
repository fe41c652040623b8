"""Compiled (numba) standard-DH forward kinematics of TCP positions.

:func:`app.kinematics.dh.fk_dh` written as one loop per configuration, for the models that
predict an error as the difference of two DH robots' TCP positions (``kinematic`` and
``hybrid``) on the /compensate hot path: a single configuration costs ~1 us here against
~100 us of numpy broadcasting. Tested against ``fk_dh``.

Per joint ``T_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i) Ry(beta_i)`` with
``theta_i = direction_i * q_i + theta_offset_i`` (:mod:`app.kinematics.dh`); lengths mm.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from app.kinematics.dh import RobotKinematics


def dh_table(robot: RobotKinematics) -> NDArray[np.float64]:
    """The robot's rows (n, 6) as :func:`tcp_positions` reads them: a, d (mm), alpha, beta,
    theta_offset (rad), direction."""
    return np.ascontiguousarray(
        np.stack(
            [
                robot.array("a"),
                robot.array("d"),
                np.radians(robot.array("alpha")),
                np.radians(robot.array("beta")),
                np.radians(robot.array("theta_offset")),
                robot.array("direction"),
            ],
            axis=1,
        )
    )


@njit(cache=True)
def _tcp_row(
    dh: NDArray[np.float64],
    base: NDArray[np.float64],
    tool: NDArray[np.float64],
    q: NDArray,
    L: NDArray[np.float64],
    out: NDArray[np.float64],
) -> None:
    """TCP position (3,) into out of one configuration q (n,) deg; L is a 4x4 scratch whose
    last row is (0, 0, 0, 1)."""
    T = base.copy()
    for i in range(q.shape[0]):
        a, d, al, be = dh[i, 0], dh[i, 1], dh[i, 2], dh[i, 3]
        th = dh[i, 5] * math.radians(q[i]) + dh[i, 4]
        ct, st = math.cos(th), math.sin(th)
        ca, sa = math.cos(al), math.sin(al)
        cb, sb = math.cos(be), math.sin(be)
        L[0, 0] = ct * cb - st * sa * sb
        L[0, 1] = -st * ca
        L[0, 2] = ct * sb + st * sa * cb
        L[0, 3] = a * ct
        L[1, 0] = st * cb + ct * sa * sb
        L[1, 1] = ct * ca
        L[1, 2] = st * sb - ct * sa * cb
        L[1, 3] = a * st
        L[2, 0] = -ca * sb
        L[2, 1] = sa
        L[2, 2] = ca * cb
        L[2, 3] = d
        T = T @ L
    for k in range(3):
        out[k] = T[k, 0] * tool[0, 3] + T[k, 1] * tool[1, 3] + T[k, 2] * tool[2, 3] + T[k, 3]


@njit(cache=True)
def _last_row_scratch() -> NDArray[np.float64]:
    L = np.empty((4, 4))
    L[3, 0] = L[3, 1] = L[3, 2] = 0.0
    L[3, 3] = 1.0
    return L


@njit(cache=True)
def tcp_positions(
    dh: NDArray[np.float64], base: NDArray[np.float64], tool: NDArray[np.float64], q: NDArray
) -> NDArray[np.float64]:
    """TCP positions (m, 3) mm, base frame, of axis values q (m, n) deg: the translation of
    ``base . T_1 ... T_n . tool`` (``fk_dh(robot, q, tool)[..., :3, 3]``)."""
    out = np.empty((q.shape[0], 3))
    L = _last_row_scratch()
    for r in range(q.shape[0]):
        _tcp_row(dh, base, tool, q[r], L, out[r])
    return out


@njit(cache=True)
def tcp_position_difference(
    dh_a: NDArray[np.float64],
    base_a: NDArray[np.float64],
    tool_a: NDArray[np.float64],
    dh_b: NDArray[np.float64],
    base_b: NDArray[np.float64],
    tool_b: NDArray[np.float64],
    q: NDArray,
) -> NDArray[np.float64]:
    """``tcp_positions(a, q) - tcp_positions(b, q)`` (m, 3) mm in one call: an identified
    model's predicted error against the nominal one (one kernel call and one returned array
    per fixed-point iteration instead of two and a subtraction)."""
    out = np.empty((q.shape[0], 3))
    tb = np.empty(3)
    L = _last_row_scratch()
    for r in range(q.shape[0]):
        _tcp_difference_row(dh_a, base_a, tool_a, dh_b, base_b, tool_b, q[r], L, tb, out[r])
    return out


@njit(cache=True)
def _tcp_difference_row(
    dh_a: NDArray[np.float64],
    base_a: NDArray[np.float64],
    tool_a: NDArray[np.float64],
    dh_b: NDArray[np.float64],
    base_b: NDArray[np.float64],
    tool_b: NDArray[np.float64],
    q: NDArray,
    L: NDArray[np.float64],
    tb: NDArray[np.float64],
    out: NDArray[np.float64],
) -> None:
    """TCP position of ``a`` minus that of ``b`` (3,) into out, one configuration q (n,) deg;
    L and tb (3,) are scratch (:func:`_tcp_row`)."""
    _tcp_row(dh_a, base_a, tool_a, q, L, out)
    _tcp_row(dh_b, base_b, tool_b, q, L, tb)
    for k in range(3):
        out[k] -= tb[k]
