"""Compiled (numba) closed-form IK of one pose: the hot path of /compensate.

The same closed form, branch order, configuration choice and refusals as the vectorised
path of :mod:`app.kinematics.ik` (``_analytic`` + ``_select``), written out for one pose
so that a call costs about a microsecond instead of the tens of microseconds numpy spends
on 1-element arrays. The tests compare every answer with the vectorised path.

Constants of one model travel as two float arrays built by :func:`pack` (once per model):
``K`` (the Pieper rows, limits and axis scaling, indices below) and ``CH`` (pinocchio's
joint placements, used to verify each answer by forward kinematics, as the Python path
verified it on the model). Angles: ``q`` axis degrees, ``th`` pinocchio radians
(``th = q * sc + sh``); lengths mm; every pose in the robot base frame.

Status codes returned by the kernels: ``OK``; ``UNREACHABLE`` / ``JOINT_LIMITS`` (the
refusals of :func:`app.kinematics.ik.solve`); ``FALLBACK``: the closed form cannot certify
this answer (it does not verify on the model to ``REFINE_TOL_MM``, or the continued branch
is not certainly the seeded choice) and the caller takes the general path.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numba import njit
from numpy.typing import NDArray

if TYPE_CHECKING:  # ik and dh import this module: annotations only
    from app.kinematics.dh import RobotKinematics
    from app.kinematics.ik import _Pieper

OK, UNREACHABLE, JOINT_LIMITS, FALLBACK = 0, 1, 2, 3

# K layout: scalars of the Pieper rows, then 3x3 blocks (row-major), then per-axis arrays.
A1, D1, S_AL1, A2, R3, PHI3, OFFSET, S_AL4, C_GAMMA, D6 = range(10)
Z5 = 10  # z5 in {W} coordinates (3)
GT = 13  # R_gamma6^T (9)
RX1 = 22  # Rx(alpha1) (9)
RX3 = 31  # Rx(alpha3) (9)
BINV = 40  # base_T_0^-1, top 3 rows (12)
LO, HI, SC, SH = 52, 58, 64, 70  # axis limits (deg), q -> theta scale and shift (6 each)
K_SIZE = 76

CONTINUE_MAX_MOVE_DEG = 0.1
"""``ik.NEAR_MAX_MOVE_DEG``: within this move from the seed the continued branch is the
nearest one (the argument is given there)."""

WRIST_LOCK = 1e-12
"""Below this sin(theta5) the wrist split is fixed (as ``ik._wrist_lock``)."""


def pack(
    *,
    pieper: _Pieper,
    limits_deg: NDArray[np.float64],
    scale: NDArray[np.float64],
    shift: NDArray[np.float64],
    chain_rot: NDArray[np.float64],
    chain_trans: NDArray[np.float64],
    tip: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(K, CH)`` for one exact Pieper model; ``pieper`` is an ``ik._Pieper``.

    ``CH`` (7, 4, 3): per joint the placement rotation (rows 0-2) and translation (row 3),
    then the tip frame's, as :meth:`KinematicModel._fk_batch` chains them.
    """
    P = pieper
    K = np.zeros(K_SIZE)
    K[:10] = [P.a1, P.d1, P.s_al1, P.a2, P.r3, P.phi3, P.offset, P.s_al4, P.c_gamma, P.d6]
    K[Z5 : Z5 + 3] = P.z5_in_6
    K[GT : GT + 9] = np.asarray(P.R_gamma6).T.ravel()
    K[RX1 : RX1 + 9] = np.asarray(P.Rx1).ravel()
    K[RX3 : RX3 + 9] = np.asarray(P.Rx3).ravel()
    K[BINV : BINV + 12] = np.asarray(P.inv_base_T_0)[:3].ravel()
    K[LO : LO + 6] = limits_deg[:, 0]
    K[HI : HI + 6] = limits_deg[:, 1]
    K[SC : SC + 6] = scale
    K[SH : SH + 6] = shift
    n = len(chain_rot)
    CH = np.zeros((n + 1, 4, 3))
    CH[:n, :3] = chain_rot
    CH[:n, 3] = chain_trans
    CH[n, :3] = tip[:3, :3]
    CH[n, 3] = tip[:3, 3]
    return K, CH


# ---------------------------------------------------------------------------- scalar pieces


@njit(cache=True)
def nearest_turn(q: float, ref: float, lo: float, hi: float) -> tuple[bool, float]:
    """q + k 360 inside [lo, hi] nearest to ref: (found, value) (as ``ik._nearest_turn``)."""
    base = ref + ((q - ref + 180.0) % 360.0 - 180.0)
    if lo - 1e-9 <= base <= hi + 1e-9:
        # |base - ref| <= 180 <= the distance of every other turn: the first pick.
        return True, min(max(base, lo), hi)
    found, best, best_d = False, 0.0, math.inf
    for turn in (360.0, -360.0, 720.0, -720.0):
        v = base + turn
        if lo - 1e-9 <= v <= hi + 1e-9 and abs(v - ref) < best_d:
            found, best, best_d = True, min(max(v, lo), hi), abs(v - ref)
    return found, best


@njit(cache=True)
def _wrap_pi(x: float) -> float:
    return (x + math.pi) % (2.0 * math.pi) - math.pi


@njit(cache=True)
def _axis(K: NDArray, th: float, j: int, seed: NDArray) -> tuple[bool, float]:
    """Axis value (deg) of theta ``th`` of joint ``j``, turn nearest to the seed."""
    return nearest_turn((th - K[SH + j]) / K[SC + j], seed[j], K[LO + j], K[HI + j])


@njit(cache=True)
def wrist_target(K: NDArray, T: NDArray, tool: NDArray) -> tuple:
    """{W} target of TCP pose ``T`` with ``tool`` (4x4 each): R_W (3, 3), p_W (3,) base
    frame, the tool lever |p_tool| (mm), the wrist centre in frame 0 (3,) and
    M6 = R6 . R_gamma6^T (3, 3), so that the wrist rotation is N = R3^T M6."""
    RW = np.empty((3, 3))
    pW = np.empty(3)
    for i in range(3):
        for j in range(3):
            RW[i, j] = T[i, 0] * tool[j, 0] + T[i, 1] * tool[j, 1] + T[i, 2] * tool[j, 2]
    for i in range(3):
        pW[i] = T[i, 3] - (RW[i, 0] * tool[0, 3] + RW[i, 1] * tool[1, 3] + RW[i, 2] * tool[2, 3])
    lever = math.sqrt(tool[0, 3] ** 2 + tool[1, 3] ** 2 + tool[2, 3] ** 2)
    R6 = np.empty((3, 3))
    p6 = np.empty(3)
    for i in range(3):
        b = BINV + 4 * i
        for j in range(3):
            R6[i, j] = K[b] * RW[0, j] + K[b + 1] * RW[1, j] + K[b + 2] * RW[2, j]
        p6[i] = K[b] * pW[0] + K[b + 1] * pW[1] + K[b + 2] * pW[2] + K[b + 3]
    pw = np.empty(3)
    d6 = K[D6]
    for i in range(3):
        pw[i] = p6[i] - d6 * (R6[i, 0] * K[Z5] + R6[i, 1] * K[Z5 + 1] + R6[i, 2] * K[Z5 + 2])
    M6 = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            M6[i, j] = R6[i, 0] * K[GT + j] + R6[i, 1] * K[GT + 3 + j] + R6[i, 2] * K[GT + 6 + j]
    return RW, pW, lever, pw, M6


@njit(cache=True)
def _shoulders(K: NDArray, pw: NDArray) -> tuple[bool, float, float]:
    """The two theta1 of the wrist centre; False when it is closer to A1 than the offset."""
    rho2 = pw[0] * pw[0] + pw[1] * pw[1]
    k = -K[OFFSET] / (K[S_AL1] * math.sqrt(rho2)) if rho2 > 0.0 else math.inf
    if abs(k) > 1.0:
        return False, 0.0, 0.0
    asn, psi = math.asin(k), math.atan2(pw[1], pw[0])
    return True, psi - asn, psi - math.pi + asn


@njit(cache=True)
def _arm(K: NDArray, t1: float, pw: NDArray) -> tuple:
    """For one theta1: (reachable, Rz(t1) Rx1, elbow cosine C, x1, y1)."""
    c1, s1 = math.cos(t1), math.sin(t1)
    x1 = c1 * pw[0] + s1 * pw[1] - K[A1]
    y1 = K[S_AL1] * (pw[2] - K[D1])
    C = (x1 * x1 + y1 * y1 - K[A2] * K[A2] - K[R3] * K[R3]) / (2.0 * K[A2] * K[R3])
    A = np.empty((3, 3))
    for j in range(3):
        A[0, j] = c1 * K[RX1 + j] - s1 * K[RX1 + 3 + j]
        A[1, j] = s1 * K[RX1 + j] + c1 * K[RX1 + 3 + j]
        A[2, j] = K[RX1 + 6 + j]
    return abs(C) <= 1.0, A, C, x1, y1


@njit(cache=True)
def _elbow_angles(K: NDArray, x1: float, y1: float, e_ang: float) -> tuple[float, float]:
    t3 = e_ang - K[PHI3]
    r3, a2 = K[R3], K[A2]
    t2 = math.atan2(y1, x1) - math.atan2(r3 * math.sin(e_ang), a2 + r3 * math.cos(e_ang))
    return t2, t3


@njit(cache=True)
def _wrist_rotation(K: NDArray, A: NDArray, t2: float, t3: float, M6: NDArray) -> NDArray:
    """N = R3^T M6 (3, 3), R3 = A . Rz(t2 + t3) Rx3."""
    c23, s23 = math.cos(t2 + t3), math.sin(t2 + t3)
    B = np.empty((3, 3))
    for j in range(3):
        B[0, j] = c23 * K[RX3 + j] - s23 * K[RX3 + 3 + j]
        B[1, j] = s23 * K[RX3 + j] + c23 * K[RX3 + 3 + j]
        B[2, j] = K[RX3 + 6 + j]
    R3m = A @ B
    return R3m.T @ M6


@njit(cache=True)
def _wrist(K: NDArray, N: NDArray, ws: float) -> tuple[float, float, float]:
    """theta4, theta5, theta6 of wrist branch ws = +-1 (ZYZ split of N)."""
    n00, n10, n02, n12 = N[0, 0], N[1, 0], N[0, 2], N[1, 2]
    n20, n21, n22 = N[2, 0], N[2, 1], N[2, 2]
    sb = math.hypot(n02, n12)
    if sb < WRIST_LOCK:
        # Only t4 +- f is defined: branch +1 takes t4 = 0, branch -1 the equivalent
        # (pi, -b, f + pi), so both IK paths agree on singular poses (ik._wrist_lock).
        if n22 > 0.0:
            f, b = math.atan2(n10, n00), 0.0
        else:
            f, b = math.atan2(n10, -n00), math.pi
        if ws > 0:
            t4 = 0.0
        else:
            t4, b, f = math.pi, -b, f + math.pi
    else:
        t4 = math.atan2(ws * n12, ws * n02)
        b = math.atan2(ws * sb, n22)
        f = math.atan2(ws * n21, -ws * n20)
    return t4, -K[S_AL4] * b, K[C_GAMMA] * f


@njit(cache=True)
def fk_error(K: NDArray, CH: NDArray, q: NDArray, RW: NDArray, pW: NDArray, lever: float) -> float:
    """TCP-equivalent distance (mm) of the {W} pose of axis values ``q`` (deg) to the
    target (R_W, p_W): position error + lever x rotation angle (as ``ik._pose_error``).
    Forward kinematics chains pinocchio's joint placements (revolute z joints)."""
    # R, p chained in place (no temporaries: this runs once per IK answer)
    R = np.eye(3)
    p = np.zeros(3)
    Rn = np.empty((3, 3))
    n = CH.shape[0] - 1
    for i in range(n + 1):
        for r in range(3):
            p[r] += R[r, 0] * CH[i, 3, 0] + R[r, 1] * CH[i, 3, 1] + R[r, 2] * CH[i, 3, 2]
            for c in range(3):
                Rn[r, c] = R[r, 0] * CH[i, 0, c] + R[r, 1] * CH[i, 1, c] + R[r, 2] * CH[i, 2, c]
        if i < n:  # joint i turns about its z axis: R . Rz(theta) mixes the first two columns
            th = q[i] * K[SC + i] + K[SH + i]
            ct, st = math.cos(th), math.sin(th)
            for r in range(3):
                x, y = Rn[r, 0], Rn[r, 1]
                Rn[r, 0] = ct * x + st * y
                Rn[r, 1] = ct * y - st * x
        R, Rn = Rn, R
    dp = math.sqrt((pW[0] - p[0]) ** 2 + (pW[1] - p[1]) ** 2 + (pW[2] - p[2]) ** 2)
    M = RW @ R.T
    vx, vy, vz = M[2, 1] - M[1, 2], M[0, 2] - M[2, 0], M[1, 0] - M[0, 1]
    s2 = 0.5 * math.sqrt(vx * vx + vy * vy + vz * vz)
    dw = math.atan2(s2, 0.5 * (M[0, 0] + M[1, 1] + M[2, 2] - 1.0))
    return dp + lever * dw


@njit(cache=True)
def singularity_measure(K: NDArray, th5: float, e_ang: float, pw: NDArray) -> float:
    """min(|sin theta5|, |sin elbow|, shoulder clearance) (as ``ik._singularity_measure``)."""
    rho2 = pw[0] * pw[0] + pw[1] * pw[1]
    shoulder = math.sqrt(max(rho2 - K[OFFSET] ** 2, 0.0)) / (abs(K[A2]) + K[R3])
    return min(abs(math.sin(th5)), abs(math.sin(e_ang)), shoulder)


# ---------------------------------------------------------------------------- solvers


@njit(cache=True)
def solve_seeded(  # noqa: C901
    K: NDArray,
    CH: NDArray,
    T: NDArray,
    tool: NDArray,
    seed: NDArray,
    tol_mm: float,
    sin_tol: float,
) -> tuple[int, NDArray, float]:
    """The configuration nearest to ``seed`` (axis deg) reaching TCP pose ``T`` with
    ``tool``: (status, q (6,), singularity measure). Branches are visited in the vectorised
    path's order; the first of equally near ones wins; a subtree whose first axes are
    already out of the limits or farther than the best is skipped (same answer, less work).
    """
    RW, pW, lever, pw, M6 = wrist_target(K, T, tool)
    # A seed within CONTINUE_MAX_MOVE_DEG of the pose's continued branch, which is not near
    # a singularity (measure >= sin_tol): that branch is the nearest (ik.NEAR_MAX_MOVE_DEG
    # gives the argument), no search needed.
    status, q, meas = continue_branch(
        K, CH, RW, M6, lever, pW, pw, seed, CONTINUE_MAX_MOVE_DEG, tol_mm
    )
    if status == OK and meas >= sin_tol:
        return OK, q, meas
    best_d = math.inf
    best_q = np.zeros(6)
    best_th5, best_e = 0.0, 0.0
    have, exists = False, False
    ok, t1a, t1b = _shoulders(K, pw)
    q = np.empty(6)
    if ok:
        for t1 in (t1a, t1b):
            f1, v1 = _axis(K, t1, 0, seed)
            d1 = (v1 - seed[0]) ** 2
            if not f1 or (have and d1 >= best_d):
                if not exists:
                    exists = _arm(K, t1, pw)[0]
                continue
            reach, A, C, x1, y1 = _arm(K, t1, pw)
            if not reach:
                continue
            sq = math.sqrt(1.0 - C * C)
            for e_ang in (math.atan2(sq, C), math.atan2(-sq, C)):
                t2, t3 = _elbow_angles(K, x1, y1, e_ang)
                exists = True  # both wrist branches exist for every elbow
                f2, v2 = _axis(K, t2, 1, seed)
                f3, v3 = _axis(K, t3, 2, seed)
                if not (f2 and f3):
                    continue
                d3 = d1 + (v2 - seed[1]) ** 2 + (v3 - seed[2]) ** 2
                if have and d3 >= best_d:
                    continue
                N = _wrist_rotation(K, A, t2, t3, M6)
                for ws in (1.0, -1.0):
                    t4, t5, t6 = _wrist(K, N, ws)
                    bound = best_d if have else math.inf
                    dist = 0.0
                    complete = True
                    for j, th in enumerate((t1, t2, t3, t4, t5, t6)):
                        f, v = _axis(K, th, j, seed)
                        if not f:
                            complete = False
                            break
                        q[j] = v
                        dist += (v - seed[j]) ** 2
                        if dist >= bound:  # cannot beat the best any more (strict < below)
                            complete = False
                            break
                    if complete and dist < bound:
                        best_d, have = dist, True
                        best_q[:] = q
                        best_th5, best_e = t5, e_ang
    if not have:
        return (JOINT_LIMITS if exists else UNREACHABLE), best_q, 0.0
    if fk_error(K, CH, best_q, RW, pW, lever) > tol_mm:
        return FALLBACK, best_q, 0.0
    return OK, best_q, singularity_measure(K, best_th5, best_e, pw)


@njit(cache=True)
def fixed_orientation(K: NDArray, T: NDArray, tool: NDArray) -> NDArray:
    """Constants (34,) of TCP poses sharing T's orientation, for :func:`continue_fixed`:
    R_W (9), M6 (9), the tool lever, dW (3) and the affine map of the TCP position p to the
    wrist centre pw = A p + k (A 9, k 3), with p_W = p + dW."""
    RW, pW, lever, pw, M6 = wrist_target(K, T, tool)
    F = np.empty(34)
    F[0:9] = RW.ravel()
    F[9:18] = M6.ravel()
    F[18] = lever
    for i in range(3):
        F[19 + i] = pW[i] - T[i, 3]
        b = BINV + 4 * i
        F[22 + 3 * i : 25 + 3 * i] = K[b : b + 3]
        F[31 + i] = pw[i] - (K[b] * T[0, 3] + K[b + 1] * T[1, 3] + K[b + 2] * T[2, 3])
    return F


@njit(cache=True)
def continue_fixed(
    K: NDArray, CH: NDArray, F: NDArray, p: NDArray, seed: NDArray, max_move_deg: float,
    tol_mm: float,
) -> tuple[int, NDArray, float]:  # fmt: skip
    """:func:`continue_branch` at TCP position ``p`` (3,) with the orientation constants
    ``F`` of :func:`fixed_orientation`."""
    pW = np.empty(3)
    pw = np.empty(3)
    for i in range(3):
        pW[i] = p[i] + F[19 + i]
        a = 22 + 3 * i
        pw[i] = F[a] * p[0] + F[a + 1] * p[1] + F[a + 2] * p[2] + F[31 + i]
    RW = F[0:9].copy().reshape(3, 3)
    M6 = F[9:18].copy().reshape(3, 3)
    return continue_branch(K, CH, RW, M6, F[18], pW, pw, seed, max_move_deg, tol_mm)


@njit(cache=True)
def continue_branch(
    K: NDArray,
    CH: NDArray,
    RW: NDArray,
    M6: NDArray,
    lever: float,
    pW: NDArray,
    pw: NDArray,
    seed: NDArray,
    max_move_deg: float,
    tol_mm: float,
) -> tuple[int, NDArray, float]:
    """The branch continuing ``seed`` (theta1, elbow and wrist choices nearest to it) at the
    {W} target (R_W, p_W; wrist centre pw, M6): (status, q, measure). FALLBACK when the
    branch is missing, leaves the limits, moves more than ``max_move_deg`` (Euclidean axis
    degrees) or does not verify."""
    q = np.empty(6)
    st = np.empty(6)
    for j in range(6):
        st[j] = seed[j] * K[SC + j] + K[SH + j]
    ok, t1a, t1b = _shoulders(K, pw)
    if not ok:
        return FALLBACK, q, 0.0
    t1 = t1a if abs(_wrap_pi(t1a - st[0])) <= abs(_wrap_pi(t1b - st[0])) else t1b
    reach, A, C, x1, y1 = _arm(K, t1, pw)
    if not reach:
        return FALLBACK, q, 0.0
    sq = math.sqrt(1.0 - C * C)
    want = st[2] + K[PHI3]
    ea, eb = math.atan2(sq, C), math.atan2(-sq, C)
    e_ang = ea if abs(_wrap_pi(ea - want)) <= abs(_wrap_pi(eb - want)) else eb
    t2, t3 = _elbow_angles(K, x1, y1, e_ang)
    N = _wrist_rotation(K, A, t2, t3, M6)
    a4, a5, a6 = _wrist(K, N, 1.0)
    b4, b5, b6 = _wrist(K, N, -1.0)
    da = _wrap_pi(a4 - st[3]) ** 2 + _wrap_pi(a5 - st[4]) ** 2 + _wrap_pi(a6 - st[5]) ** 2
    db = _wrap_pi(b4 - st[3]) ** 2 + _wrap_pi(b5 - st[4]) ** 2 + _wrap_pi(b6 - st[5]) ** 2
    if da <= db:
        t4, t5, t6 = a4, a5, a6
    else:
        t4, t5, t6 = b4, b5, b6
    dist = 0.0
    for j, th in enumerate((t1, t2, t3, t4, t5, t6)):
        f, v = _axis(K, th, j, seed)
        if not f:
            return FALLBACK, q, 0.0
        q[j] = v
        dist += (v - seed[j]) ** 2
    if dist > max_move_deg * max_move_deg:
        return FALLBACK, q, 0.0
    if fk_error(K, CH, q, RW, pW, lever) > tol_mm:
        return FALLBACK, q, 0.0
    return OK, q, singularity_measure(K, t5, e_ang, pw)


@njit(cache=True)
def solve_near_fixed(
    K: NDArray,
    CH: NDArray,
    F: NDArray,
    T: NDArray,
    tool: NDArray,
    p: NDArray,
    seed: NDArray,
    max_move_deg: float,
    tol_mm: float,
    sin_tol: float,
) -> tuple[int, NDArray, float]:
    """Seeded IK of T's orientation (constants ``F``) at TCP position ``p``: the seed's
    continued branch when it certainly is the seeded choice (:func:`continue_fixed`), else
    :func:`solve_seeded` of that pose. (status, q, measure); FALLBACK: the general path."""
    status, q, meas = continue_fixed(K, CH, F, p, seed, max_move_deg, tol_mm)
    if status == OK:
        return status, q, meas
    Tp = T.copy()
    Tp[0, 3], Tp[1, 3], Tp[2, 3] = p[0], p[1], p[2]
    return solve_seeded(K, CH, Tp, tool, seed, tol_mm, sin_tol)


@njit(cache=True)
def solve_branches(
    K: NDArray, CH: NDArray, T: NDArray, tool: NDArray, ref: NDArray, tol_mm: float
) -> tuple[int, int, NDArray]:
    """Every closed-form branch reaching TCP pose ``T`` with ``tool`` inside the limits, in
    the vectorised path's branch order (shoulder, elbow, wrist): (status, count, Q (8, 6)),
    rows ``Q[:count]`` in axis degrees, each axis taking its in-limit turn nearest to
    ``ref[j]``. Branches that coincide (a singular shoulder) are listed once. Status
    ``FALLBACK`` when a branch does not verify on the model to ``tol_mm``; ``UNREACHABLE`` /
    ``JOINT_LIMITS`` when no branch is listed."""
    RW, pW, lever, pw, M6 = wrist_target(K, T, tool)
    Q = np.empty((8, 6))
    n = 0
    exists = False
    ok, t1a, t1b = _shoulders(K, pw)
    if ok:
        for t1 in (t1a, t1b):
            reach, A, C, x1, y1 = _arm(K, t1, pw)
            if not reach:
                continue
            exists = True
            sq = math.sqrt(1.0 - C * C)
            for e_ang in (math.atan2(sq, C), math.atan2(-sq, C)):
                t2, t3 = _elbow_angles(K, x1, y1, e_ang)
                N = _wrist_rotation(K, A, t2, t3, M6)
                for ws in (1.0, -1.0):
                    t4, t5, t6 = _wrist(K, N, ws)
                    complete = True
                    for j, th in enumerate((t1, t2, t3, t4, t5, t6)):
                        f, v = _axis(K, th, j, ref)
                        if not f:
                            complete = False
                            break
                        Q[n, j] = v
                    if not complete:
                        continue
                    duplicate = False
                    for r in range(n):
                        far = 0.0
                        for j in range(6):
                            far = max(far, abs(Q[r, j] - Q[n, j]))
                        if far < 1e-7:
                            duplicate = True
                            break
                    if duplicate:
                        continue
                    if fk_error(K, CH, Q[n], RW, pW, lever) > tol_mm:
                        return FALLBACK, 0, Q
                    n += 1
    if n == 0:
        return (JOINT_LIMITS if exists else UNREACHABLE), 0, Q
    return OK, n, Q


@njit(cache=True)
def solve_seeded_batch(
    K: NDArray,
    CH: NDArray,
    T: NDArray,
    tool: NDArray,
    seeds: NDArray,
    tol_mm: float,
    sin_tol: float,
) -> tuple[NDArray, NDArray, NDArray]:
    """:func:`solve_seeded` for poses T (m, 4, 4) with seeds (m, 6): status (m,), q (m, 6),
    singularity measure (m,)."""
    m = T.shape[0]
    status = np.empty(m, dtype=np.int64)
    q = np.empty((m, 6))
    meas = np.empty(m)
    for i in range(m):
        status[i], q[i], meas[i] = solve_seeded(K, CH, T[i], tool, seeds[i], tol_mm, sin_tol)
    return status, q, meas


# ---------------------------------------------------------------------------- status and turn


def status_turn_consts(robot: RobotKinematics) -> NDArray[np.float64]:
    """Constants of :func:`status_turn` for a DH robot (``app.kinematics.dh.RobotKinematics``):
    per joint 1-4 direction, offset (deg), d, a (mm), alpha, beta (rad), then phi (deg, the A3
    value of the stretched arm), 25 values."""
    r = robot
    a, d = r.array("a"), r.array("d")
    al = np.radians(r.array("alpha"))
    be = np.radians(r.array("beta"))
    direction = r.array("direction")
    offset = r.array("theta_offset")
    phi3 = math.atan2(-math.sin(al[2]) * d[3], a[2])
    theta3_stretched = math.atan2(0.0, a[1]) - phi3
    phi = (math.degrees(theta3_stretched) - offset[2]) * direction[2]
    out = np.empty(25)
    for j in range(4):
        out[6 * j : 6 * j + 6] = (direction[j], offset[j], d[j], a[j], al[j], be[j])
    out[24] = phi
    return out


@njit(cache=True)
def status_turn(ST: NDArray[np.float64], q: NDArray[np.float64]) -> tuple[int, int]:
    """KUKA S and T of axis values q (6,) deg (as ``app.kinematics.ik.kuka_status_turn``)."""
    R = np.eye(3)
    p = np.zeros(3)
    th0 = 0.0
    for j in range(4):
        b = 6 * j
        th = math.radians(ST[b] * q[j] + ST[b + 1])
        if j == 0:
            th0 = th
        d, a, al, be = ST[b + 2], ST[b + 3], ST[b + 4], ST[b + 5]
        ct, st = math.cos(th), math.sin(th)
        ca, sa = math.cos(al), math.sin(al)
        cb, sb = math.cos(be), math.sin(be)
        L = np.array(
            [
                [ct * cb - st * sa * sb, -st * ca, ct * sb + st * sa * cb],
                [st * cb + ct * sa * sb, ct * ca, st * sb - ct * sa * cb],
                [-ca * sb, sa, ca * cb],
            ]
        )
        t = np.array([a * ct, a * st, d])
        p = p + R @ t
        R = R @ L
    x_a1 = math.cos(th0) * p[0] + math.sin(th0) * p[1]
    s = 1 if x_a1 < 0.0 else 0
    if (q[2] - ST[24] + 180.0) % 360.0 - 180.0 >= 0.0:
        s |= 2
    if (-180.0 <= q[4] < 0.0) or q[4] >= 180.0:
        s |= 4
    t_bits = 0
    for i in range(6):
        if q[i] < 0.0:
            t_bits |= 1 << i
    return s, t_bits
