"""Ordinary kriging of the positioning error, per axis, in joint space (Li et al. 2023, Ref. 28).

Each error axis (x, y, z in the base frame) gets its own empirical semivariogram (eq. 5,
binned over h = ||theta_i - theta_j||, eq. 6) and its own variogram model, as Li et al.
observes that error similarity differs by direction.

Variogram choice (``variogram_fit``). ``"loo"`` (default): the kind, range and nugget of each
axis are chosen by leave-one-out cross-validation of the kriging predictor itself on the
training data (:func:`app.compensation.variogram.select_variogram_loo`, closed-form residuals
``a_i / (K_ext^-1)_ii``, one factorization per candidate, at most ``loo_max_points`` samples
scored). ``"wls"``: Li et al. 2023's procedure (eq. 7), a weighted least-squares fit of each kind to
the binned semivariogram, the best fit taken.

Why loo is the default (5-fold CV on the training campaigns, the training job's metrics, mm;
wls -> loo): li2023 global kriging on 400 points RMS 0.396 -> 0.050, max 2.48 -> 0.12;
li2023 regional kriging (4 x 100 points) RMS 0.162 -> 0.050, max 1.17 -> 0.12; elm2018
kriging on 1000 points RMS 0.050 -> 0.046, max 0.170 -> 0.110; elm2018 training points 1-400
RMS 0.184 -> 0.049, max 2.72 -> 0.14. The cause, seen in the wls diagnostics: in 6-D joint
space the first populated lag bins already sit at several times the sample spacing, so the
semivariogram cannot show the measurement-noise nugget (tracker ~0.025 mm per axis, ~6e-4
mm^2): wls fits a zero nugget (1e-20 mm^2, rcond 1e-7 .. 1e-10) and a range set by the
largest lags, and the resulting exact interpolator of noisy samples overshoots between and
beyond them. loo picks gaussian models with nuggets of 4e-4 .. 1.1e-3 mm^2 (the noise
variance) and ranges of 0.5 to 4 times the largest pair distance; the 5-fold residual is
then the measurement noise itself (0.046-0.050 mm RMS, 3-D).

Predictor (dual form). With C_ij = psill * rho(h_ij / len_scale) + nugget * delta_ij and
the unbiasedness row, ordinary kriging solves once per axis

    K_ext a = [z; 0],   K_ext = [[C, 1], [1^T, 0]],

and predicts ``z*(x) = c(x)^T a[:n] + a[n]`` with ``c_i(x) = psill * rho(||x - x_i|| / len)``.
This is the variogram system Gamma_ext a = [z; 0] rewritten with Gamma = sill 1 1^T - C: the
constraint sum w = 1 makes the two identical, and the covariance form keeps the matrix
positive definite on the constraint space (better conditioned). The nugget is treated as
measurement error (GSTools' default ``exact=False``): predictions are the noise-free field,
continuous at the samples; with ``nugget=0`` the predictor interpolates the samples exactly.
A prediction is one pass over the samples: distance, correlation and dot per axis, compiled
(:func:`app.compensation.kernels.kriging_predict`).

Caveat: the spherical model is positive definite only up to 3 dimensions; in 6-D joint space
its K_ext may be indefinite. The LU solve does not need definiteness and ``rcond`` guards
against singularity, but kriging variances would not be meaningful (none are reported).

Parameters (``params``): ``input`` (joints | xyz | auto, default joints), ``variogram_models``
(kinds to try, default all three), ``nugget`` ("fit" or a fixed value in mm^2, default fit),
``bins`` (default 20), ``max_lag`` (input units; default half the largest pair distance),
``min_rcond`` (smallest accepted reciprocal condition number of K_ext, default 1e-12: a
better-scoring but ill-conditioned kind, typically a zero-nugget gaussian, is passed over for
the next one), ``variogram_fit`` ("loo" | "wls", above), ``loo_max_points`` (default 400:
larger campaigns are scored on a seeded subset of that size, the final system uses every
sample), plus the common ``extrapolation_factor`` and ``auto_folds``. With a fixed
``nugget`` the loo choice searches kind and range only. ``bins``/``max_lag`` shape the
empirical semivariogram, which loo reports in the diagnostics next to its choice.
The fit runs with BLAS limited to one thread (see ``_one_blas_thread``). Deterministic.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import lu_factor, lu_solve
from scipy.linalg.lapack import dgecon
from scipy.spatial.distance import cdist, pdist, squareform
from threadpoolctl import threadpool_limits

from app.compensation import kernels
from app.compensation.base import (
    ErrorModel,
    ModelFitError,
    ModelParamError,
    Param,
    choice_param,
    float_param,
    int_param,
)
from app.compensation.variogram import (
    VARIOGRAM_KINDS,
    LooScore,
    VariogramModel,
    correlation,
    empirical_semivariogram,
    fit_variogram,
    select_variogram_loo,
)
from app.kinematics.dh import RobotKinematics

AXES = ("x", "y", "z")


def _one_blas_thread() -> contextlib.AbstractContextManager[Any]:
    """BLAS limited to one thread while fitting (threadpoolctl).

    The fit is a few dozen dense factorizations of at most ``loo_max_points`` (+ one of n):
    measured on the shared 2-core machine under load (CPU time, 400 points), one thread takes
    0.16 s where OpenBLAS's two threads take 0.76 s, contending with the other processes.
    """
    return threadpool_limits(1)


def _variogram_kinds(name: str, v: Any) -> tuple[str, ...]:
    if isinstance(v, str):
        v = [v]
    if not isinstance(v, (list, tuple)) or not v:
        raise ModelParamError(name, f"must be a non-empty list of {list(VARIOGRAM_KINDS)}")
    for k in v:
        if k not in VARIOGRAM_KINDS:
            raise ModelParamError(
                name, f"unknown variogram model {k!r}; known: {list(VARIOGRAM_KINDS)}"
            )
    return tuple(dict.fromkeys(v))


def _nugget(name: str, v: Any) -> str | float:
    if v == "fit":
        return "fit"
    try:
        return float_param(0.0)(name, v)
    except ModelParamError:
        raise ModelParamError(name, f'must be "fit" or a number >= 0 (mm^2), got {v!r}') from None


def _optional_positive(name: str, v: Any) -> float | None:
    return None if v is None else float_param(0.0, lo_open=True)(name, v)


def _wsse(
    model: VariogramModel,
    centres: NDArray[np.float64],
    gamma: NDArray[np.float64],
    counts: NDArray[np.int64],
) -> float | None:
    """Pair-weighted SSE (mm^4) of ``model`` against the empirical semivariogram bins."""
    ok = (counts > 0) & np.isfinite(gamma)
    if not np.any(ok):
        return None
    w = counts[ok] / counts[ok].sum()
    return float(np.sum(w * (gamma[ok] - model.evaluate(centres[ok])) ** 2))


class KrigingModel(ErrorModel):
    """Global ordinary kriging, one variogram per error axis (Li et al. 2023, Sec. 2.1, Ref. 28)."""

    kind: ClassVar[str] = "kriging"
    default_input: ClassVar[str] = "joints"
    PARAMS: ClassVar[dict[str, Param]] = {
        "variogram_models": Param(VARIOGRAM_KINDS, _variogram_kinds, "kinds tried per axis"),
        "nugget": Param("fit", _nugget, '"fit" or a fixed nugget in mm^2'),
        "bins": Param(20, int_param(3, 200), "semivariogram bins"),
        "max_lag": Param(None, _optional_positive, "largest lag binned, input units"),
        "min_rcond": Param(1e-12, float_param(0.0, 1e-2), "accepted conditioning of K_ext"),
        "variogram_fit": Param(
            "loo",
            choice_param("loo", "wls"),
            "variogram choice: leave-one-out CV (loo) or least squares on the semivariogram",
        ),
        "loo_max_points": Param(400, int_param(10, 5000), "samples the loo selection scores"),
    }

    def __init__(
        self,
        params: Mapping[str, Any] | None = None,
        *,
        kinematics: tuple[RobotKinematics, ArrayLike] | None = None,
    ) -> None:
        super().__init__(params, kinematics=kinematics)
        self.variograms: tuple[VariogramModel, ...] = ()
        self._a_w = np.empty((3, 0))  # (3, n): weights on the covariance vector, per axis
        self._a_mu = np.zeros(3)  # (3,): the constant term a[n] per axis
        self._inv_len = np.ones(3)
        self._psill = np.zeros(3)
        self._loo_info: dict[str, Any] = {}
        self._kinv: list[NDArray[np.float64]] | None = None

    def min_samples(self) -> int:
        return 3

    # ------------------------------------------------------------------ fit

    def _fit_inputs(self, X: NDArray[np.float64], errors_mm: NDArray[np.float64]) -> None:
        with _one_blas_thread():
            self._fit_single_threaded(X, errors_mm)

    def _fit_single_threaded(self, X: NDArray[np.float64], errors_mm: NDArray[np.float64]) -> None:
        n = len(X)
        pd = pdist(X)
        if np.all(pd == 0):
            raise ModelFitError("all training inputs coincide; kriging needs distinct samples")
        D = squareform(pd)
        nugget = None if self.params["nugget"] == "fit" else self.params["nugget"]
        loo = self.params["variogram_fit"] == "loo"
        ranked_loo: list[list[LooScore]] = []
        if loo:
            ranked_loo = self._loo_candidates(D, errors_mm, nugget)
        variograms: list[VariogramModel] = []
        a_w = np.zeros((3, n))
        a_mu = np.zeros(3)
        axes_diag = []
        lu_cache: dict[tuple[str, float, float], tuple[Any, Any, float]] = {}
        for axis in range(3):
            z = errors_mm[:, axis]
            centres, gamma, counts = empirical_semivariogram(
                X, z, bins=self.params["bins"], max_lag=self.params["max_lag"], distances=pd
            )
            if loo:
                cands = [s.model(axis) for s in ranked_loo[axis]]
            else:
                vfit = fit_variogram(
                    centres, gamma, counts, models=self.params["variogram_models"], nugget=nugget
                )
                cands = [m for m, _w in vfit.candidates]
            model, a, rcond, rejected = self._solve_axis(D, z, cands, lu_cache)
            variograms.append(model)
            a_w[axis], a_mu[axis] = a
            if loo:
                fit = self._loo_fit_dict(ranked_loo[axis], axis, z, model)
                chosen_wsse = _wsse(model, centres, gamma, counts)
            else:
                fit = vfit.to_dict()
                chosen_wsse = dict((m.kind, w) for m, w in vfit.candidates).get(model.kind)
            axes_diag.append(
                {
                    "axis": AXES[axis],
                    "variogram": model.to_dict(),
                    "fit": fit,
                    "chosen_wsse_mm4": chosen_wsse,
                    "rcond": rcond,
                    "rejected_ill_conditioned": list(dict.fromkeys(rejected)),
                    "empirical": {"lag": centres, "gamma_mm2": gamma, "counts": counts},
                }
            )
        self.variograms = tuple(variograms)
        self._set_predictor(a_w, a_mu)
        self.diagnostics["variogram_fit"] = self.params["variogram_fit"]
        if loo:
            self.diagnostics["loo_selection"] = self._loo_info
        self.diagnostics["axes"] = axes_diag

    def _loo_candidates(
        self, D: NDArray[np.float64], errors_mm: NDArray[np.float64], nugget: float | None
    ) -> list[list[LooScore]]:
        """Per axis, one candidate per kind (its best leave-one-out MSE), best first.

        Scored on at most ``loo_max_points`` samples (a seeded subset beyond that: the
        selection costs one factorization of that size per candidate). A candidate must reach
        ``min_rcond x n / n_selection``: the largest eigenvalue of a long-range correlation
        matrix grows with n, so its rcond on all n samples is about that much smaller. A kind
        with no candidate meeting it offers its best-conditioned one, ranked after the others.
        """
        n = len(D)
        cap = self.params["loo_max_points"]
        if n > cap:
            sel = np.sort(np.random.default_rng(0).choice(n, size=cap, replace=False))
            Ds = D[np.ix_(sel, sel)]
        else:
            sel, Ds = np.arange(n), D
        screen = self.params["min_rcond"] * n / len(sel)
        scores = select_variogram_loo(
            Ds,
            errors_mm[sel],
            models=self.params["variogram_models"],
            nugget=nugget,
            min_rcond=screen,
        )
        self._loo_info = {
            "n_selection": len(sel),
            "n_scored": len(scores),
            "h_max": float(Ds.max()),
            "rcond_screen": screen,
        }
        ranked = []
        for axis in range(3):
            ok, poor = [], []
            for kind in self.params["variogram_models"]:
                of_kind = [s for s in scores if s.kind == kind]
                good = [s for s in of_kind if s.rcond >= screen and np.isfinite(s.mse[axis])]
                if good:
                    ok.append(min(good, key=lambda s, a=axis: s.mse[a]))
                elif of_kind:
                    poor.append(max(of_kind, key=lambda s: s.rcond))
            ok.sort(key=lambda s, a=axis: s.mse[a])
            poor.sort(key=lambda s: -s.rcond)
            ranked.append(ok + poor)
        return ranked

    def _loo_fit_dict(
        self,
        ranked: list[LooScore],
        axis: int,
        z: NDArray[np.float64],
        chosen: VariogramModel,
    ) -> dict[str, Any]:
        """The selection record of one axis: the chosen model, its leave-one-out MSE, the
        cross-validated R^2 = 1 - MSE / var(z) and every kind's best candidate, best first."""
        var = float(z.var())
        mse = next((float(s.mse[axis]) for s in ranked if s.model(axis) == chosen), math.nan)
        return {
            **chosen.to_dict(),
            "criterion": "loo",
            "loo_mse_mm2": mse,
            "loo_rms_mm": math.sqrt(mse) if math.isfinite(mse) else math.nan,
            "r2": 1.0 - mse / var if var > 0 else 1.0,
            "candidates": [s.to_dict(axis) for s in ranked],
        }

    def _solve_axis(
        self,
        D: NDArray[np.float64],
        z: NDArray[np.float64],
        candidates: Sequence[VariogramModel],
        lu_cache: dict[tuple[str, float, float], tuple[Any, Any, float]] | None = None,
    ) -> tuple[VariogramModel, tuple[NDArray[np.float64], float], float, list[str]]:
        """Solve K_ext a = [z; 0] with the first candidate whose rcond >= min_rcond.

        ``lu_cache`` shares factorizations between axes: K_ext divided by the sill depends
        only on the kind, len_scale and nugget / sill.
        """
        n = len(z)
        rhs = np.append(z, 0.0)
        rejected: list[str] = []
        fallback = None
        for model in candidates:
            scale = model.sill
            if scale <= 0.0:
                # No spatial variance at all: the kriging mean (here the plain mean) is the answer.
                return model, (np.zeros(n), float(z.mean())), 1.0, rejected
            ratio = model.nugget / scale
            key = (model.kind, model.len_scale, float(f"{ratio:.12e}"))
            cached = None if lu_cache is None else lu_cache.get(key)
            if cached is None:
                # Covariances divided by the sill so K_ext's blocks have comparable magnitude.
                K = np.empty((n + 1, n + 1))
                K[:n, :n] = (1.0 - ratio) * correlation(model.kind, D / model.len_scale)
                K[np.diag_indices(n)] += ratio
                K[n, :n] = K[:n, n] = 1.0
                K[n, n] = 0.0
                lu, piv = lu_factor(K, check_finite=False)
                rcond, info = dgecon(lu, np.linalg.norm(K, 1), norm="1")
                if info != 0 or not np.all(np.isfinite(lu.diagonal())):
                    rcond = 0.0
                cached = (lu, piv, float(rcond))
                if lu_cache is not None:
                    lu_cache[key] = cached
            lu, piv, rcond = cached
            a = lu_solve((lu, piv), rhs, check_finite=False)
            solution = (model, (a[:n] / scale, float(a[n])), float(rcond))
            if rcond >= self.params["min_rcond"]:
                return (*solution, rejected)
            rejected.append(model.kind)
            if fallback is None or rcond > fallback[2]:
                fallback = solution
        if fallback is None:
            raise ModelFitError("kriging system could not be built")
        # Every kind ill conditioned: keep the best conditioned and say so in diagnostics.
        return (*fallback, rejected)

    def _set_predictor(self, a_w: NDArray[np.float64], a_mu: NDArray[np.float64]) -> None:
        self._kinv = None
        self._a_w = np.ascontiguousarray(a_w)
        self._a_mu = np.asarray(a_mu, dtype=float)
        self._inv_len = np.array([1.0 / v.len_scale for v in self.variograms])
        self._psill = np.array([v.psill for v in self.variograms])
        self._kinds = tuple(v.kind for v in self.variograms)
        self._kind_codes = np.array([kernels.KIND_CODES[k] for k in self._kinds], dtype=np.int64)
        # psill folded into the weights: prediction = rho(h / len) . (psill * a_w) + a_mu.
        self._a_rho = np.ascontiguousarray(self._a_w * self._psill[:, None])

    # ------------------------------------------------------------------ predict

    def _predict_inputs(self, X: NDArray[np.float64]) -> NDArray[np.float64]:
        # The compiled dual-form loop (app.compensation.kernels), one pass over the samples
        # per query: faster than cdist + correlation for one query and for 10k.
        return kernels.kriging_predict(
            self._XT_train,
            np.ascontiguousarray(X),
            self._kind_codes,
            self._inv_len,
            self._a_rho,
            self._a_mu,
        )

    # ------------------------------------------------------------------ variance

    @property
    def uncertainty_method(self) -> str:
        return "kriging_variance"

    def _variance_systems(self) -> list[NDArray[np.float64]]:
        """Per axis the inverse of K_ext / sill ((n+1, n+1), built once on first use from the
        training inputs and the variograms; axes with the same variogram share one)."""
        if self._kinv is not None:
            return self._kinv
        D = squareform(pdist(self._X_train)) if len(self._X_train) > 1 else np.zeros((1, 1))
        n = len(D)
        by_key: dict[tuple[str, float, float], NDArray[np.float64]] = {}
        out = []
        for v in self.variograms:
            key = (v.kind, v.len_scale, v.nugget / v.sill if v.sill > 0 else 0.0)
            if key not in by_key:
                ratio = key[2]
                K = np.empty((n + 1, n + 1))
                K[:n, :n] = (1.0 - ratio) * correlation(v.kind, D / v.len_scale)
                K[np.diag_indices(n)] += ratio
                K[n, :n] = K[:n, n] = 1.0
                K[n, n] = 0.0
                with _one_blas_thread():
                    by_key[key] = np.asarray(
                        np.linalg.pinv(K, rcond=1e-13, hermitian=True), dtype=np.float64
                    )
            out.append(by_key[key])
        self._kinv = out
        return out

    def _raw_variance_inputs(self, X: NDArray[np.float64]) -> NDArray[np.float64] | None:
        """Ordinary-kriging variance of a new observation per axis (m, 3) mm^2:
        ``sill (1 - k'^T (K_ext / sill)^-1 k')`` with ``k' = [psill rho(h / len) / sill; 1]``,
        i.e. ``psill + nugget - k^T K_ext^-1 k`` (the nugget included)."""
        kinv = self._variance_systems()
        D = cdist(X, self._X_train)
        out = np.empty((len(X), 3))
        for axis, v in enumerate(self.variograms):
            if v.sill <= 0.0:
                out[:, axis] = 0.0
                continue
            k = np.empty((len(X), D.shape[1] + 1))
            k[:, :-1] = (v.psill / v.sill) * correlation(v.kind, D / v.len_scale)
            k[:, -1] = 1.0
            q = np.einsum("mi,mi->m", k @ kinv[axis], k)
            out[:, axis] = v.sill * (1.0 - q)
        return np.maximum(out, 1e-12)

    def _build_joint_predictor(self) -> kernels.JointPredictor | None:
        """The dual form for joint input (samples as columns of XT_train)."""
        if self.input_space != "joints":
            return None
        return kernels.JointPredictor.of(self._XT_train, self.dual_form())

    def dual_form(self) -> kernels.KrigingParts:
        """``(XT_train, kinds, inv_len, a_rho, a_mu)``: prediction per axis a = ``a_mu[a] +
        sum_i rho_a(|x - XT_train[:, i]| * inv_len[a]) * a_rho[a, i]`` (input-space units)."""
        return self._XT_train, self._kind_codes, self._inv_len, self._a_rho, self._a_mu

    # ------------------------------------------------------------------ state

    def _state(self) -> tuple[dict[str, NDArray[Any]], dict[str, Any]]:
        vario = np.array([[v.nugget, v.psill, v.len_scale] for v in self.variograms])
        return (
            {"a_w": self._a_w, "a_mu": self._a_mu, "variogram_params": vario},
            {
                "variogram_kinds": [v.kind for v in self.variograms],
                "variogram_fit": self.params["variogram_fit"],
            },
        )

    def _restore(self, arrays: Mapping[str, NDArray[Any]], meta: Mapping[str, Any]) -> None:
        # Artifacts written before the leave-one-out choice existed were fitted by "wls"; their
        # stored params lack the key and would otherwise be filled with today's default.
        self.params["variogram_fit"] = meta.get("variogram_fit", "wls")
        vario = arrays["variogram_params"]
        self.variograms = tuple(
            VariogramModel(kind, float(nug), float(ps), float(ln))
            for kind, (nug, ps, ln) in zip(meta["variogram_kinds"], vario, strict=True)
        )
        self._set_predictor(arrays["a_w"], arrays["a_mu"])
