"""How sure a compensation answer is: the 95 % bound of the remaining 3-D position error and
its calibration on cross-validated predictions (pure numerics: no database, no web).

Terms (mm, robot base frame): after compensating, the position error left at a commanded
configuration is ``r = e_true - e_predicted``. A model's :meth:`predict_cov` gives its
covariance ``Sigma`` (3 x 3, mm^2): the model's own uncertainty plus the scatter a repeated
move shows (repeatability, estimated at training), times the model's calibration ``scale``.

**The bound** ``bound_95_mm`` is the radius ``R`` with ``P(|r| <= R) = 0.95`` for
``r ~ N(0, Sigma)``. ``|r|^2 = sum_i lambda_i z_i^2`` (``lambda`` the eigenvalues of Sigma,
``z`` standard normal) follows a generalized chi-square distribution; its 0.95 quantile is
taken over a fixed set of ``QMC_POINTS`` scrambled Sobol normal draws (seeded, the same for
every call: deterministic, relative error about 1e-3, tested against scipy's chi-square for
the degenerate cases and against a large Monte-Carlo for anisotropic ones). For isotropic
errors ``R = sqrt(chi2_3(0.95)) sigma = 2.80 sigma``, not the 1-D 1.96 sigma.

**Where Sigma comes from**, per kind (:meth:`app.compensation.base.ErrorModel.predict_cov`):

- kriging (global and per region): the ordinary-kriging variance per axis with the nugget,
  ``psill + nugget - k^T K_ext^-1 k`` (``k = [c(x); 1]``), axes independent. The nugget is the
  fitted measurement scatter (tracker and repeatability together: the data cannot separate
  them), so on measured data it is the right noise term and towards the robot it is an upper
  bound of the repeatability;
- hybrid: the residual model's variance (kriging: as above; IDW: the stand-in). The
  identification covariance propagated through the parameter Jacobian is *not* added (the
  artifact does not keep it): the residual model absorbs what the identification leaves;
- kinematic, ELM and IDW: a **stand-in**, not a predictive distribution: per axis
  ``var = a + b d^2`` with ``d`` the distance to the nearest training sample (input-space
  units), ``a, b >= 0`` fitted by least squares to the squared cross-validated residuals
  against the held-out distance (:func:`fit_distance_standin`). Uncalibrated (no CV yet) it is
  the training residual variance (``b = 0``).

**Calibration** (:func:`calibrate`): with the held-out predictions of a k-fold CV, the
coverage is the share of samples whose measured residual lies inside its bound. The scale
``s`` is chosen so that the 95 % quantile of ``|r_i| / R_i`` is 1 (``R`` scales with sqrt(s))
and applied when the raw coverage is outside ``[0.94, 0.96]``. The coverage reported after
scaling is on the same CV predictions the scale was fitted on (in-sample for s); held-out
coverage is measured by ``bench/uncertainty.py``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import nnls

LEVEL = 0.95
QMC_POINTS = 16384
COVERAGE_OK = (0.94, 0.96)
"""Raw CV coverage inside this range keeps scale 1."""
ISOTROPIC_FACTOR = math.sqrt(7.814727903251178)
"""sqrt(chi2_3(0.95)) = 2.7955: the bound of isotropic errors in sigmas."""

_Z2: NDArray[np.float64] | None = None


def _z2() -> NDArray[np.float64]:
    """(QMC_POINTS, 3) squared standard normals from a seeded scrambled Sobol set."""
    global _Z2
    if _Z2 is None:
        # scipy.stats is imported here, not with the module: it costs a service start about
        # 0.4 s; the start-up thread fills these points once the kernels are loaded
        from scipy.stats import norm, qmc

        u = qmc.Sobol(d=3, scramble=True, seed=20).random(QMC_POINTS)
        u = np.clip(u, 1e-12, 1 - 1e-12)
        _Z2 = np.ascontiguousarray(norm.ppf(u) ** 2)
    return _Z2


def prepare() -> None:
    """Draw the quantile's points now (the start-up thread: not the first bound's request)."""
    _z2()


def bound95(cov: NDArray[np.float64]) -> NDArray[np.float64]:
    """Radius R (mm) with P(|r| <= R) = 0.95 for r ~ N(0, cov): cov (..., 3, 3) mm^2 ->
    (...) mm (module doc). Non-finite covariances give inf."""
    c = np.asarray(cov, dtype=float)
    shape = c.shape[:-2]
    flat = c.reshape(-1, 3, 3)
    ok = np.all(np.isfinite(flat), axis=(1, 2))
    out = np.full(len(flat), np.inf)
    if np.any(ok):
        lam = np.clip(np.linalg.eigvalsh(flat[ok]), 0.0, None)  # (m, 3)
        s2 = lam @ _z2().T  # (m, QMC_POINTS) draws of |r|^2
        # numpy's default ("linear") quantile from the two order statistics around it
        pos = LEVEL * (QMC_POINTS - 1)
        k = int(pos)
        part = np.partition(s2, k, axis=1)
        lo, hi = part[:, k], part[:, k + 1 :].min(axis=1)
        q2 = lo + (pos - k) * (hi - lo)
        out[ok] = np.sqrt(q2)
    return out.reshape(shape)


def diag_cov(var: NDArray[np.float64]) -> NDArray[np.float64]:
    """Covariances (m, 3, 3) of per-axis variances (m, 3) (axes independent)."""
    v = np.asarray(var, dtype=float)
    out = np.zeros((*v.shape[:-1], 3, 3))
    idx = np.arange(3)
    out[..., idx, idx] = v
    return out


def fit_distance_standin(
    residuals_mm: NDArray[np.float64], distance: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(a (3,) mm^2, b (3,) mm^2 per input unit^2) of the stand-in ``var = a + b d^2``:
    non-negative least squares of the squared CV residual per axis on ``[1, d^2]``."""
    r2 = np.asarray(residuals_mm, dtype=float) ** 2
    d2 = np.asarray(distance, dtype=float).reshape(-1) ** 2
    A = np.column_stack([np.ones_like(d2), d2])
    a = np.empty(3)
    b = np.empty(3)
    for k in range(3):
        (a[k], b[k]), _ = nnls(A, r2[:, k])
    floor = 1e-12 + 1e-6 * r2.mean(axis=0)  # a zero variance would give a zero bound
    return np.maximum(a, floor), b


@dataclass(frozen=True)
class Calibration:
    """The calibration of one model on its CV predictions (module doc)."""

    method: str
    """"kriging_variance", "residual_kriging_variance" or "distance_standin"."""
    scale: float
    coverage_raw: float
    coverage: float
    mean_bound_mm: float
    median_bound_mm: float
    n: int
    standin: tuple[list[float], list[float]] | None = None
    """The stand-in's (a, b) per axis, when the method is distance_standin."""

    def state(self) -> dict[str, Any]:
        """What the model keeps (``ErrorModel.set_uncertainty``)."""
        out: dict[str, Any] = {"method": self.method, "scale": self.scale, "calibrated": True}
        if self.standin is not None:
            out["standin_a_mm2"], out["standin_b_mm2"] = self.standin
        return out

    def metrics(self) -> dict[str, Any]:
        """The model metrics' ``uncertainty`` entry."""
        return {
            "method": self.method,
            "level": LEVEL,
            "scale": self.scale,
            "cv_coverage_raw": self.coverage_raw,
            "cv_coverage": self.coverage,
            "cv_mean_bound_mm": self.mean_bound_mm,
            "cv_median_bound_mm": self.median_bound_mm,
            "n": self.n,
        }


def coverage(residual_norm_mm: NDArray[np.float64], bound_mm: NDArray[np.float64]) -> float:
    """Share of samples with |r| <= bound."""
    return float(np.mean(np.asarray(residual_norm_mm) <= np.asarray(bound_mm)))


def calibrate(
    method: str,
    residuals_mm: NDArray[np.float64],
    raw_cov: NDArray[np.float64] | None,
    distance: NDArray[np.float64] | None,
) -> Calibration:
    """Calibrate on held-out residual vectors (n, 3) mm with the fold models' raw
    covariances (n, 3, 3) (None for the stand-in) and distances (n,) (module doc)."""
    r = np.asarray(residuals_mm, dtype=float)
    standin = None
    if method == "distance_standin":
        assert distance is not None
        a, b = fit_distance_standin(r, distance)
        standin = (a.tolist(), b.tolist())
        cov = diag_cov(a[None, :] + b[None, :] * np.asarray(distance).reshape(-1, 1) ** 2)
    else:
        assert raw_cov is not None
        cov = np.asarray(raw_cov, dtype=float)
    R = bound95(cov)
    rn = np.linalg.norm(r, axis=1)
    ok = np.isfinite(R) & (R > 0)
    cov_raw = coverage(rn[ok], R[ok]) if np.any(ok) else math.nan
    scale = 1.0
    if np.any(ok) and not COVERAGE_OK[0] <= cov_raw <= COVERAGE_OK[1]:
        scale = float(np.quantile(rn[ok] / R[ok], LEVEL) ** 2)
        scale = max(scale, 1e-6)
    Rs = R * math.sqrt(scale)
    return Calibration(
        method=method,
        scale=scale,
        coverage_raw=cov_raw,
        coverage=coverage(rn[ok], Rs[ok]) if np.any(ok) else math.nan,
        mean_bound_mm=float(np.mean(Rs[ok])) if np.any(ok) else math.nan,
        median_bound_mm=float(np.median(Rs[ok])) if np.any(ok) else math.nan,
        n=int(ok.sum()),
        standin=standin,
    )


@dataclass(frozen=True)
class Tolerance:
    """The largest accepted ``bound_95_mm`` (mm) of an answer: the robot's setting, a
    region's override and the request's own value (which may only tighten). None anywhere:
    not set. The effective tolerance of an answer in region ``name`` is the smaller of the
    region's (else the robot's) and the request's."""

    robot_mm: float | None = None
    regions_mm: tuple[tuple[str, float], ...] = ()
    request_mm: float | None = None

    def for_region(self, region: str | None) -> float | None:
        setting = self.robot_mm
        for name, tol in self.regions_mm:
            if name == region:
                setting = tol
                break
        vals = [v for v in (setting, self.request_mm) if v is not None]
        return min(vals) if vals else None

    @property
    def is_set(self) -> bool:
        return self.robot_mm is not None or bool(self.regions_mm) or self.request_mm is not None
