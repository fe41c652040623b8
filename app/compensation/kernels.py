"""Compiled (numba) predictors of the /compensate hot path.

numpy spends microseconds per call on the handful of small array operations that one kriging
prediction or one nearest-sample distance needs; these loops do the same arithmetic in one
pass over the training samples. Each is tested against the numpy/scipy formulation it
replaces (tests/unit/compensation/test_comp_kernels.py).

Units are the callers': inputs in the model's input space (degrees or standardized xyz),
predictions in mm.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit
from numpy.typing import NDArray

from app.kinematics import fk_kernels, ik_kernels

KIND_CODES = {"spherical": 0, "exponential": 1, "gaussian": 2}
"""Variogram kinds as the kernels number them (``app.compensation.variogram.correlation``)."""


_FAST = {"reassoc", "contract"}
"""numba fastmath flags of the sample loops: reassociation lets LLVM vectorize the sums over
samples (the order of a float sum changes at the last-bit level), contraction allows FMA. No
flag that assumes finite values: a NaN must stay a NaN."""

EXP_CUTOFF = -50.0
"""Below this argument :func:`exp_nonpositive` returns 0 (exp(-50) = 1.9e-22: a correlation
that small moves a kriging sum by less than its rounding)."""


@njit(cache=True, fastmath=_FAST, inline="always")
def exp_nonpositive(v: float) -> float:
    """exp(v) for v <= 0, to ~2e-14 relative, 0 below :data:`EXP_CUTOFF`, NaN for NaN.

    numba's math.exp is a libm call, which keeps a loop scalar (no SVML here). This form is
    branch-free arithmetic that LLVM vectorizes: exp(v) = exp(v / 128) ** 128, the inner
    exp by its Taylor polynomial to degree 13 on [-0.39, 0] (truncation < 3e-17), then seven
    squarings (which multiply the relative error by 128). Tested against numpy.exp.
    """
    under = v <= EXP_CUTOFF  # False for NaN, which then propagates as with math.exp
    x = (EXP_CUTOFF if under else v) * (1.0 / 128.0)
    p = 1.0 / 6227020800.0
    p = p * x + 1.0 / 479001600.0
    p = p * x + 1.0 / 39916800.0
    p = p * x + 1.0 / 3628800.0
    p = p * x + 1.0 / 362880.0
    p = p * x + 1.0 / 40320.0
    p = p * x + 1.0 / 5040.0
    p = p * x + 1.0 / 720.0
    p = p * x + 1.0 / 120.0
    p = p * x + 1.0 / 24.0
    p = p * x + 1.0 / 6.0
    p = p * x + 0.5
    p = p * x + 1.0
    p = p * x + 1.0
    for _ in range(7):
        p = p * p
    return 0.0 if under else p


@njit(cache=True, fastmath=_FAST)
def _sample_distances(
    XT_train: NDArray[np.float64], x: NDArray[np.float64], h: NDArray[np.float64]
) -> None:
    """h[i] = ||XT_train[:, i] - x||; samples are columns so the loop runs along memory."""
    d, n = XT_train.shape
    for i in range(n):
        h[i] = 0.0
    for j in range(d):
        xj = x[j]
        for i in range(n):
            diff = XT_train[j, i] - xj
            h[i] += diff * diff
    for i in range(n):
        h[i] = math.sqrt(h[i])


@njit(cache=True, fastmath=_FAST)
def _kriging_row(
    XT_train: NDArray[np.float64],
    x: NDArray[np.float64],
    kinds: NDArray[np.int64],
    inv_len: NDArray[np.float64],
    a_rho: NDArray[np.float64],
    a_mu: NDArray[np.float64],
    h: NDArray[np.float64],
    out: NDArray[np.float64],
) -> None:
    """One query x (d,) into out (k,); h (n,) is scratch for the sample distances."""
    n = XT_train.shape[1]
    _sample_distances(XT_train, x, h)
    # one loop per axis with its kind fixed: branch-free inner loops
    for a in range(a_mu.shape[0]):
        s, w, acc = inv_len[a], a_rho[a], 0.0
        if kinds[a] == 0:
            for i in range(n):
                tc = min(h[i] * s, 1.0)
                acc += (1.0 - tc * (1.5 - 0.5 * tc * tc)) * w[i]
        elif kinds[a] == 1:
            for i in range(n):
                acc += exp_nonpositive(-h[i] * s) * w[i]
        else:
            for i in range(n):
                t = h[i] * s
                acc += exp_nonpositive(-(t * t)) * w[i]
        out[a] = acc + a_mu[a]


@njit(cache=True)
def kriging_predict(
    XT_train: NDArray[np.float64],
    X: NDArray[np.float64],
    kinds: NDArray[np.int64],
    inv_len: NDArray[np.float64],
    a_rho: NDArray[np.float64],
    a_mu: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Dual-form ordinary kriging (m, k) at queries X (m, d) from the samples as columns of
    XT_train (d, n): per axis a, ``a_mu[a] + sum_i rho_a(||X - XT_train[:, i]|| * inv_len[a])
    * a_rho[a, i]``."""
    out = np.empty((X.shape[0], a_mu.shape[0]))
    h = np.empty(XT_train.shape[1])
    for r in range(X.shape[0]):
        _kriging_row(XT_train, X[r], kinds, inv_len, a_rho, a_mu, h, out[r])
    return out


@njit(cache=True, fastmath=_FAST)
def _gp_ard_row(
    XT_train: NDArray[np.float64],
    x: NDArray[np.float64],
    inv_len: NDArray[np.float64],
    a_rho: NDArray[np.float64],
    a_mu: NDArray[np.float64],
    h: NDArray[np.float64],
    out: NDArray[np.float64],
) -> None:
    """One query x (d,) of the anisotropic (ARD) gaussian predictor into out (k,): per axis a,
    ``a_mu[a] + sum_i exp(-sum_j ((x_j - XT_train[j, i]) * inv_len[a, j])^2) * a_rho[a, i]``;
    h (n,) is scratch."""
    d, n = XT_train.shape
    for a in range(a_mu.shape[0]):
        for i in range(n):
            h[i] = 0.0
        for j in range(d):
            xj, s = x[j], inv_len[a, j]
            for i in range(n):
                t = (XT_train[j, i] - xj) * s
                h[i] += t * t
        w, acc = a_rho[a], 0.0
        for i in range(n):
            acc += exp_nonpositive(-h[i]) * w[i]
        out[a] = acc + a_mu[a]


@njit(cache=True)
def gp_ard_predict(
    XT_train: NDArray[np.float64],
    X: NDArray[np.float64],
    inv_len: NDArray[np.float64],
    a_rho: NDArray[np.float64],
    a_mu: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Anisotropic gaussian dual-form predictor (m, k) at queries X (m, d) from the samples as
    columns of XT_train (d, n), ``inv_len`` (k, d) per axis and input (:func:`_gp_ard_row`)."""
    out = np.empty((X.shape[0], a_mu.shape[0]))
    h = np.empty(XT_train.shape[1])
    for r in range(X.shape[0]):
        _gp_ard_row(XT_train, X[r], inv_len, a_rho, a_mu, h, out[r])
    return out


@njit(cache=True, fastmath=_FAST)
def _nearest(
    XT_train: NDArray[np.float64], x: NDArray[np.float64], h: NDArray[np.float64]
) -> float:
    _sample_distances(XT_train, x, h)
    best = math.inf
    for i in range(h.shape[0]):
        best = min(best, h[i])
    return best


@njit(cache=True)
def nearest_distance(XT_train: NDArray[np.float64], X: NDArray[np.float64]) -> NDArray[np.float64]:
    """Distance (m,) from each query X (m, d) to its nearest sample, a column of XT_train (d, n)."""
    out = np.empty(X.shape[0])
    h = np.empty(XT_train.shape[1])
    for r in range(X.shape[0]):
        out[r] = _nearest(XT_train, X[r], h)
    return out


@njit(cache=True, fastmath=_FAST)
def _argnearest(
    XT_train: NDArray[np.float64], x: NDArray[np.float64], h: NDArray[np.float64]
) -> int:
    _sample_distances(XT_train, x, h)
    best, arg = math.inf, 0
    for i in range(h.shape[0]):
        if h[i] < best:
            best, arg = h[i], i
    return arg


@njit(cache=True)
def nearest_index(XT_train: NDArray[np.float64], X: NDArray[np.float64]) -> NDArray[np.int64]:
    """Index (m,) of each query's nearest sample (a column of XT_train (d, n)); the first of
    equally near samples."""
    out = np.empty(X.shape[0], dtype=np.int64)
    h = np.empty(XT_train.shape[1])
    for r in range(X.shape[0]):
        out[r] = _argnearest(XT_train, X[r], h)
    return out


@njit(cache=True)
def idw_predict(
    XT_train: NDArray[np.float64],
    X: NDArray[np.float64],
    values: NDArray[np.float64],
    k: int,
    power: float,
    continuous: bool,
) -> NDArray[np.float64]:
    """IDW (m, c) at queries X (m, d) over the k nearest samples (columns of XT_train (d, n),
    ``values`` (n, c)), by a brute-force scan (few queries: no k-d tree to build or query):
    Shepard weights ``1 / d^p``, or with ``continuous`` (and k < n) ``((R - d) / (R d))^p``,
    R the (k+1)-th nearest distance (Shepard's where those all vanish); a query at samples
    (d = 0) takes the mean of the coincident ones among the k nearest. As
    ``app.compensation.idw.IDWModel`` with its k-d tree, tested equal."""
    n = XT_train.shape[1]
    k = min(k, n)  # more neighbours than samples: all of them (never read unset slots)
    kk = k + 1 if continuous and k < n else k
    out = np.zeros((X.shape[0], values.shape[1]))
    h = np.empty(n)
    bd = np.empty(kk)
    bi = np.empty(kk, dtype=np.int64)
    w = np.empty(k)
    for r in range(X.shape[0]):
        _sample_distances(XT_train, X[r], h)
        m = 0  # insertion into the sorted kk nearest (stable: first of equals first)
        for i in range(n):
            hi = h[i]
            if m == kk and hi >= bd[kk - 1]:
                continue
            j = m if m < kk else kk - 1
            while j > 0 and bd[j - 1] > hi:
                if j < kk:
                    bd[j] = bd[j - 1]
                    bi[j] = bi[j - 1]
                j -= 1
            bd[j] = hi
            bi[j] = i
            if m < kk:
                m += 1
        total = 0.0
        if bd[0] == 0.0:
            for j in range(k):
                w[j] = 1.0 if bd[j] == 0.0 else 0.0
                total += w[j]
        else:
            if kk > k:
                R = bd[k]
                for j in range(k):
                    w[j] = (max(R - bd[j], 0.0) / R * (bd[0] / bd[j])) ** power
                    total += w[j]
            if total == 0.0:
                for j in range(k):
                    w[j] = (bd[0] / bd[j]) ** power
                    total += w[j]
        for j in range(k):
            wj = w[j] / total
            for c in range(values.shape[1]):
                out[r, c] += wj * values[bi[j], c]
    return out


ACTIVATION_CODES = {"sigmoid": 0, "tanh": 1}
"""ELM activations as :func:`elm_predict` numbers them (``app.compensation.elm``)."""


@njit(cache=True)
def elm_predict(
    X: NDArray[np.float64],
    in_mean: NDArray[np.float64],
    in_scale: NDArray[np.float64],
    alpha: NDArray[np.float64],
    b: NDArray[np.float64],
    beta: NDArray[np.float64],
    activation: int,
) -> NDArray[np.float64]:
    """ELM output (m, k_out) = g(((X - in_mean) / in_scale) alpha + b) beta for X (m, d);
    g the logistic function written 0.5 (1 + tanh(z / 2)) (activation 0) or tanh (1)."""
    m, d = X.shape
    k = alpha.shape[1]
    n_out = beta.shape[1]
    out = np.zeros((m, n_out))
    xs = np.empty(d)
    for r in range(m):
        for j in range(d):
            xs[j] = (X[r, j] - in_mean[j]) / in_scale[j]
        for h in range(k):
            z = b[h]
            for j in range(d):
                z += xs[j] * alpha[j, h]
            g = 0.5 * (1.0 + math.tanh(0.5 * z)) if activation == 0 else math.tanh(z)
            for o in range(n_out):
                out[r, o] += g * beta[h, o]
    return out


FP_OK, FP_NOT_CONVERGED, FP_UNCERTAIN = 0, 1, 2
"""Statuses of :func:`fixed_point_joints`: answered; no convergence in ``max_iter``; an IK
step the compiled closed form cannot certify or a near-singular configuration (the caller's
general loop then answers or refuses)."""


_F64 = NDArray[np.float64]
KrigingParts = tuple[_F64, NDArray[np.int64], _F64, _F64, _F64]
"""``(XK, kinds, inv_len, a_rho, a_mu)``: a dual-form kriging predictor (``_kriging_row``)."""
KinematicParts = tuple[_F64, _F64, _F64, _F64, _F64, _F64]
"""``(dh_a, base_a, tool_a, dh_b, base_b, tool_b)``: identified minus nominal TCP position."""


class JointPredictor(NamedTuple):
    """The arrays of :func:`fixed_point_joints`'s error model (``ErrorModel.
    compiled_joint_predictor``), in its argument order after ``q0``."""

    XT_train: NDArray[np.float64]
    """(6, n) the model's training joints as columns: the extrapolation distance."""
    XK: NDArray[np.float64]
    """(6, m) the kriging samples (m = 0: no kriging part)."""
    kinds: NDArray[np.int64]
    inv_len: NDArray[np.float64]
    a_rho: NDArray[np.float64]
    a_mu: NDArray[np.float64]
    dh_a: NDArray[np.float64]
    """Identified ``fk_kernels.dh_table`` rows, base_T_0 and tool (the kinematic part)."""
    base_a: NDArray[np.float64]
    tool_a: NDArray[np.float64]
    dh_b: NDArray[np.float64]
    """Nominal rows, base_T_0 and tool."""
    base_b: NDArray[np.float64]
    tool_b: NDArray[np.float64]
    use_kin: bool

    @classmethod
    def of(
        cls,
        XT_train: NDArray[np.float64],
        kriging: KrigingParts | None = None,
        kinematics: KinematicParts | None = None,
    ) -> JointPredictor:
        """From the parts a model has (either may be absent)."""
        if kriging is None:  # no samples: the kriging sum is a_mu = 0
            k0 = np.zeros(3, dtype=np.int64)
            kriging = (np.empty((6, 0)), k0, np.ones(3), np.empty((3, 0)), np.zeros(3))
        use_kin = kinematics is not None
        if kinematics is None:  # unused placeholders of the right types
            kinematics = (np.empty((0, 6)), np.eye(4), np.eye(4), np.empty((0, 6)), np.eye(4),
                          np.eye(4))  # fmt: skip
        XK, kinds, inv_len, a_rho, a_mu = kriging
        dh_a, base_a, tool_a, dh_b, base_b, tool_b = kinematics
        return cls(XT_train, XK, kinds, inv_len, a_rho, a_mu, dh_a, base_a, tool_a, dh_b,
                   base_b, tool_b, use_kin)  # fmt: skip


@njit(cache=True)
def _joint_error(
    q: NDArray[np.float64],
    XK: NDArray[np.float64],
    kinds: NDArray[np.int64],
    inv_len: NDArray[np.float64],
    a_rho: NDArray[np.float64],
    a_mu: NDArray[np.float64],
    dh_a: NDArray[np.float64],
    base_a: NDArray[np.float64],
    tool_a: NDArray[np.float64],
    dh_b: NDArray[np.float64],
    base_b: NDArray[np.float64],
    tool_b: NDArray[np.float64],
    use_kin: bool,
    hk: NDArray[np.float64],
    L: NDArray[np.float64],
    tb: NDArray[np.float64],
    ta: NDArray[np.float64],
    e: NDArray[np.float64],
) -> None:
    """e (3,) = the kriging sum at q (nothing when XK has no samples) + identified FK
    (``dh_a``) - nominal FK (``dh_b``) when ``use_kin``; the rest are scratch arrays."""
    _kriging_row(XK, q, kinds, inv_len, a_rho, a_mu, hk, e)
    if use_kin:
        fk_kernels._tcp_difference_row(dh_a, base_a, tool_a, dh_b, base_b, tool_b, q, L, tb, ta)
        for j in range(3):
            e[j] += ta[j]


@njit(cache=True)
def fixed_point_joints(
    K: NDArray[np.float64],
    CH: NDArray[np.float64],
    F: NDArray[np.float64],
    T: NDArray[np.float64],
    tool: NDArray[np.float64],
    p: NDArray[np.float64],
    q0: NDArray[np.float64],
    XT_train: NDArray[np.float64],
    XK: NDArray[np.float64],
    kinds: NDArray[np.int64],
    inv_len: NDArray[np.float64],
    a_rho: NDArray[np.float64],
    a_mu: NDArray[np.float64],
    dh_a: NDArray[np.float64],
    base_a: NDArray[np.float64],
    tool_a: NDArray[np.float64],
    dh_b: NDArray[np.float64],
    base_b: NDArray[np.float64],
    tool_b: NDArray[np.float64],
    use_kin: bool,
    tol_mm: float,
    max_iter: int,
    max_move_deg: float,
    refine_tol_mm: float,
    sin_tol: float,
) -> tuple[int, NDArray, NDArray, NDArray, int, float, float]:
    """The /compensate fixed point ``c + e(q(c)) = p`` for a joint-space model in one
    compiled call: the loop of ``app.compensation.solver.solve_one`` (same iterates, same
    stopping rule) with each IK step by ``ik_kernels.solve_near_fixed`` from the previous
    joints (T's orientation, its constants ``F``, ``tool``; start ``q0`` = IK of ``p``).

    The error model is a sum of two optional parts (``JointPredictor``): the dual-form
    kriging over the samples XK (d, n) (kriging itself, or a hybrid's residual; no
    samples: zero) and, when ``use_kin``, the identified (``dh_a``, ``base_a``,
    ``tool_a``) minus the nominal (``*_b``) TCP position (kinematic, hybrid).

    Returns (status, c (3,) the command, q (6,) its joints, e (3,) the last predicted error,
    iterations, last step (mm), distance of q to the nearest training sample, a column of
    XT_train (deg)).
    """
    c = p.copy()
    q = q0.copy()
    e = np.empty(3)
    hk = np.empty(XK.shape[1])
    L = fk_kernels._last_row_scratch()
    ta, tb = np.empty(3), np.empty(3)
    step = math.inf
    it = 0
    converged = False
    while it < max_iter:
        it += 1
        if it > 1:
            status, q, meas = ik_kernels.solve_near_fixed(
                K, CH, F, T, tool, c, q, max_move_deg, refine_tol_mm, sin_tol
            )
            if status != ik_kernels.OK or meas < sin_tol:
                return FP_UNCERTAIN, c, q, e, it, step, math.inf
        _joint_error(
            q, XK, kinds, inv_len, a_rho, a_mu, dh_a, base_a, tool_a, dh_b, base_b, tool_b,
            use_kin, hk, L, tb, ta, e,
        )  # fmt: skip
        s2 = 0.0
        for j in range(3):
            cj = p[j] - e[j]
            s2 += (cj - c[j]) ** 2
            c[j] = cj
        step = math.sqrt(s2)
        if step < tol_mm:
            converged = True
            break
    if not converged:
        return FP_NOT_CONVERGED, c, q, e, it, step, math.inf
    status, q, meas = ik_kernels.solve_near_fixed(
        K, CH, F, T, tool, c, q, max_move_deg, refine_tol_mm, sin_tol
    )
    if status != ik_kernels.OK or meas < sin_tol:
        return FP_UNCERTAIN, c, q, e, it, step, math.inf
    return FP_OK, c, q, e, it, step, _nearest(XT_train, q, np.empty(XT_train.shape[1]))


def run_fixed_point(
    ik_consts: tuple[_F64, _F64, _F64, _F64, _F64],
    p: _F64,
    q0: _F64,
    pred: JointPredictor,
    tol_mm: float,
    max_iter: int,
    max_move_deg: float,
    refine_tol_mm: float,
    sin_tol: float,
) -> tuple[int, _F64, _F64, _F64, int, float, float]:
    """:func:`fixed_point_joints` with the IK constants ``(K, CH, F, T, tool)``
    (``FixedOrientationIK.compiled``) and the model's :class:`JointPredictor` by name."""
    K, CH, F, T, tool = ik_consts
    out: tuple[int, _F64, _F64, _F64, int, float, float] = fixed_point_joints(
        K, CH, F, T, tool, p, q0, pred.XT_train, pred.XK, pred.kinds, pred.inv_len,
        pred.a_rho, pred.a_mu, pred.dh_a, pred.base_a, pred.tool_a, pred.dh_b, pred.base_b,
        pred.tool_b, pred.use_kin, tol_mm, max_iter, max_move_deg, refine_tol_mm, sin_tol,
    )  # fmt: skip
    return out


# ---------------------------------------------------------------------------- branch choice

CB_ONE, CB_NONE, CB_AMBIGUOUS, CB_UNREACHABLE, CB_JOINT_LIMITS, CB_FALLBACK = 0, 1, 2, 3, 4, 5
"""Outcomes of :func:`choose_branch`: exactly one branch within the training data; none;
two or more; no branch (unreachable, only outside the limits); the closed form cannot
certify a branch (the caller takes the general path)."""


@njit(cache=True, fastmath=_FAST)
def _within(
    XT: NDArray[np.float64], x: NDArray[np.float64], scale: NDArray[np.float64], thr2: float
) -> bool:
    """True when some sample (column of XT, scaled joints) lies within sqrt(thr2) of the
    joints x (deg, scaled here by ``scale``)."""
    n = XT.shape[1]
    for i in range(n):
        d2 = 0.0
        for j in range(6):
            t = x[j] * scale[j] - XT[j, i]
            d2 += t * t
        if d2 <= thr2:
            return True
    return False


@njit(cache=True)
def _box_gap2(
    x: NDArray[np.float64],
    scale: NDArray[np.float64],
    lo: NDArray[np.float64],
    hi: NDArray[np.float64],
) -> float:
    """Squared distance of the scaled joints to the samples' bounding box: a lower bound of
    the squared distance to every sample."""
    g = 0.0
    for j in range(6):
        v = x[j] * scale[j]
        if v < lo[j]:
            g += (lo[j] - v) ** 2
        elif v > hi[j]:
            g += (v - hi[j]) ** 2
    return g


@njit(cache=True)
def choose_branch(
    K: NDArray[np.float64],
    CH: NDArray[np.float64],
    T: NDArray[np.float64],
    tool: NDArray[np.float64],
    ref: NDArray[np.float64],
    XT: NDArray[np.float64],
    scale: NDArray[np.float64],
    lo: NDArray[np.float64],
    hi: NDArray[np.float64],
    threshold: float,
    tol_mm: float,
) -> tuple[int, int, NDArray[np.float64], NDArray[np.bool_], int]:
    """Which configuration branch of TCP pose ``T`` lies within the training data: every
    closed-form branch (``ik_kernels.solve_branches``, turns nearest ``ref``) is tested for a
    training sample (columns of ``XT``: joints times ``scale``) within ``threshold``.

    Returns (outcome ``CB_*``, index of the branch when ``CB_ONE`` else -1, the branches Q
    (8, 6) deg, which are within (8,), the number of branches). A branch outside the
    samples' bounding box (``lo``/``hi``) by more than the threshold is decided without a
    scan; a scan stops at the first sample within.
    """
    status, count, Q = ik_kernels.solve_branches(K, CH, T, tool, ref, tol_mm)
    inside = np.zeros(8, dtype=np.bool_)
    if status == ik_kernels.FALLBACK:
        return CB_FALLBACK, -1, Q, inside, 0
    if status == ik_kernels.UNREACHABLE:
        return CB_UNREACHABLE, -1, Q, inside, 0
    if status == ik_kernels.JOINT_LIMITS:
        return CB_JOINT_LIMITS, -1, Q, inside, 0
    thr2 = threshold * threshold
    found, pick = 0, -1
    for b in range(count):
        if _box_gap2(Q[b], scale, lo, hi) > thr2:
            continue
        if _within(XT, Q[b], scale, thr2):
            inside[b] = True
            found += 1
            pick = b
    if found == 0:
        return CB_NONE, -1, Q, inside, count
    if found > 1:
        return CB_AMBIGUOUS, -1, Q, inside, count
    return CB_ONE, pick, Q, inside, count


@njit(cache=True)
def choose_branch_batch(
    K: NDArray[np.float64],
    CH: NDArray[np.float64],
    T: NDArray[np.float64],
    tool: NDArray[np.float64],
    ref: NDArray[np.float64],
    XT: NDArray[np.float64],
    scale: NDArray[np.float64],
    lo: NDArray[np.float64],
    hi: NDArray[np.float64],
    threshold: float,
    tol_mm: float,
) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """:func:`choose_branch` of poses T (m, 4, 4): outcome (m,) and the chosen branch's
    joints (m, 6) (NaN unless ``CB_ONE``)."""
    m = T.shape[0]
    out = np.empty(m, dtype=np.int64)
    q = np.full((m, 6), np.nan)
    for i in range(m):
        status, pick, Q, _inside, _count = choose_branch(
            K, CH, T[i], tool, ref, XT, scale, lo, hi, threshold, tol_mm
        )
        out[i] = status
        if status == CB_ONE:
            q[i] = Q[pick]
    return out, q
