"""The one error-model interface: fit on measured errors, predict errors, serialize without pickle.

Every compensation model predicts the positioning error ``e = p_measured - p_nominal`` (mm,
robot base frame) of a configuration. Inputs are the controller's axis values
``joints_deg`` (n, 6) and the nominal TCP position ``nominal_xyz_mm`` (n, 3) in the base frame.

Input spaces (docs/design.md, "Error models"): a model works either in joint space (raw axis
values in degrees, so the distance is Li et al.'s ``h = ||theta_i - theta_j||``, eq. 6) or in
Cartesian space (nominal xyz standardized per axis with the training mean and standard
deviation, dimensionless). Parameter ``input`` is ``"joints"``, ``"xyz"`` or ``"auto"``;
``"auto"`` fits both on the training data, keeps the one with the lower k-fold
cross-validated RMS residual and records the comparison in ``diagnostics["input_selection"]``.

Extrapolation guard: ``extrapolation_distance`` is the distance from a query to its nearest
training sample in the model's input space (degrees for joints, standardized units for
xyz). ``extrapolation_threshold`` is set at fit as ``extrapolation_factor`` (parameter,
default 2) times the largest nearest-neighbour spacing of the training set: a query farther
from every sample than twice the widest gap inside the training cloud is extrapolation.

Estimator conventions (as scikit-learn's): what describes the problem goes into the
constructor, what is learnt comes from ``fit``. Kinds whose ``needs_kinematics`` is True
(``kinematic``, ``hybrid``) take ``kinematics=(robot, tool)``, the controller's nominal robot and
the campaign's tool W_T_T, in the constructor (``fit`` raises ModelFitError without it); such
models store the nominal and identified kinematics in their artifact, so a model restored by
``from_bytes`` predicts without it. Per-sample data go into ``fit``: ``sample_regions`` (n,)
integer region labels, which kinds with ``uses_sample_regions`` (``hybrid``, the regional
model) use. ``clone()`` returns an unfitted copy with the same parameters and constructor
arguments: cross-validation fits clones.

Routes (the one interface the compensation engine uses for every kind, :class:`Compensator`):
``routes()`` lists what answers a desired frame, a :class:`Route` per region (the regional
model) or one route for the whole workspace (every other kind); ``route(desired_T)`` picks
one. Each route names its tool (None: the tool of the model's campaigns) and the ErrorModel
predicting there.

Configurations: every model keeps the joints of its training samples (``train_joints``,
(n, 6) deg, whatever its input space), from which the engine derives the arm configurations
the model was trained in and the branch nearest the training data.

Artifacts: ``to_bytes`` writes a numpy ``.npz`` (``allow_pickle=False`` on load) holding the
float arrays and one JSON metadata blob (format name, version, kind, params, diagnostics);
float64 arrays and JSON floats (shortest repr) round-trip exactly.
"""

from __future__ import annotations

import io
import json
import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, ClassVar, Protocol, Self

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from app.compensation import kernels
from app.kinematics.dh import RobotKinematics

FORMAT_NAME = "robopcs.error_model"
FORMAT_VERSION = 1
INPUT_SPACES = ("joints", "xyz")
_META_KEY = "__meta__"
# Below this many queries a compiled brute-force distance beats building/querying a k-d tree.
_BRUTE_FORCE_MAX_QUERIES = 32


class ModelParamError(ValueError):
    """A model kind or parameter was refused; ``field`` names it, ``reason`` says why."""

    def __init__(self, field: str, reason: str) -> None:
        super().__init__(f"{field}: {reason}")
        self.field = field
        self.reason = reason


class ModelFitError(ValueError):
    """Training data a model cannot be fitted on (shapes, non-finite values, too few points)."""


class ModelFormatError(ValueError):
    """Bytes that are not a model artifact of a supported format version."""


# ----------------------------------------------------------------------------- parameters


@dataclass(frozen=True)
class Param:
    """One documented model parameter: its default and a validator returning the clean value."""

    default: Any
    validate: Callable[[str, Any], Any]
    doc: str = ""


def int_param(lo: int | None = None, hi: int | None = None) -> Callable[[str, Any], int]:
    def check(name: str, v: Any) -> int:
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
            if isinstance(v, float) and v.is_integer():
                v = int(v)
            else:
                raise ModelParamError(name, f"must be an integer, got {v!r}")
        v = int(v)
        if lo is not None and v < lo:
            raise ModelParamError(name, f"must be >= {lo}, got {v}")
        if hi is not None and v > hi:
            raise ModelParamError(name, f"must be <= {hi}, got {v}")
        return v

    return check


def float_param(
    lo: float | None = None, hi: float | None = None, *, lo_open: bool = False
) -> Callable[[str, Any], float]:
    def check(name: str, v: Any) -> float:
        if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
            raise ModelParamError(name, f"must be a number, got {v!r}")
        v = float(v)
        if not math.isfinite(v):
            raise ModelParamError(name, f"must be finite, got {v}")
        if lo is not None and (v <= lo if lo_open else v < lo):
            raise ModelParamError(name, f"must be {'>' if lo_open else '>='} {lo}, got {v}")
        if hi is not None and v > hi:
            raise ModelParamError(name, f"must be <= {hi}, got {v}")
        return v

    return check


def choice_param(*choices: str) -> Callable[[str, Any], str]:
    def check(name: str, v: Any) -> str:
        if v not in choices:
            raise ModelParamError(name, f"must be one of {list(choices)}, got {v!r}")
        return str(v)

    return check


COMMON_PARAMS: dict[str, Param] = {
    "extrapolation_factor": Param(
        2.0,
        float_param(0.0, lo_open=True),
        "threshold = factor x largest nearest-neighbour spacing of the training inputs",
    ),
    "auto_folds": Param(5, int_param(2, 50), "folds of the cross-validation behind input=auto"),
}


def validate_params(spec: Mapping[str, Param], params: Mapping[str, Any] | None) -> dict[str, Any]:
    """Defaults filled in, every value validated; unknown names raise ModelParamError."""
    if params is None:
        params = {}
    if not isinstance(params, Mapping):
        raise ModelParamError("params", f"must be an object, got {type(params).__name__}")
    for name in params:
        if name not in spec:
            raise ModelParamError(name, f"unknown parameter; known: {sorted(spec)}")
    return {
        name: p.validate(name, params[name]) if name in params else p.default
        for name, p in spec.items()
    }


# ----------------------------------------------------------------------------- helpers


def jsonable(obj: Any) -> Any:
    """Numpy scalars/arrays -> Python; non-finite floats -> None (strict JSON)."""
    if isinstance(obj, Mapping):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        f = float(obj)
        return f if math.isfinite(f) else None
    return obj


def _as_2d(x: ArrayLike | None, width: int, name: str) -> NDArray[np.float64]:
    if x is None:
        raise ValueError(f"{name} is required by this model's input space")
    a = np.asarray(x, dtype=float)
    if a.ndim == 1:
        a = a[None, :]
    if a.ndim != 2 or a.shape[1] != width:
        raise ValueError(f"{name} must have shape (n, {width}), got {np.shape(x)}")
    return a


def nearest_neighbour_spacing(X: NDArray[np.float64]) -> NDArray[np.float64]:
    """Distance from each row of ``X`` to its nearest other row (0 for duplicates)."""
    if len(X) < 2:
        return np.zeros(len(X))
    d, _ = cKDTree(X).query(X, k=2)
    return d[:, 1]


# ----------------------------------------------------------------------------- the interface


class RoutingError(ValueError):
    """A desired frame no route answers; ``detail`` names the nearest region and angle."""

    code: ClassVar[str] = "outside_region"

    def __init__(
        self, detail: str, *, nearest: str | None = None, angle_deg: float | None = None
    ) -> None:
        super().__init__(detail)
        self.detail = detail
        self.nearest = nearest
        self.angle_deg = angle_deg


@dataclass(frozen=True, eq=False)
class Route:
    """What answers the desired frames routed to it: the region (None for a model without
    regions), the tool W_T_T (4x4, mm) the route's data were measured with (None: the tool of
    the model's campaigns, which the caller knows) and the ErrorModel predicting there."""

    region: str | None
    region_id: int | None
    tool_T: NDArray[np.float64] | None
    model: ErrorModel
    orientation_model: ErrorModel | None = None
    """A 6-DoF model's orientation predictor on this route (omega, deg, rotvec, base frame:
    :mod:`app.compensation.orientation`); None for a position-only model."""


class Compensator(Protocol):
    """What the compensation engine, training and cross-validation use of any model kind:
    :class:`ErrorModel` and the regional model (:mod:`app.compensation.regional`) both are."""

    # read-only members: a class attribute, an instance attribute or a property satisfies them
    @property
    def kind(self) -> str: ...

    @property
    def needs_kinematics(self) -> bool: ...

    @property
    def needs_regions(self) -> bool: ...

    @property
    def uses_sample_regions(self) -> bool: ...

    @property
    def params(self) -> dict[str, Any]: ...

    @property
    def diagnostics(self) -> dict[str, Any]: ...

    @property
    def training_max_error_mm(self) -> float: ...

    @property
    def n_train(self) -> int: ...

    @classmethod
    def from_bytes(cls, data: bytes) -> Self: ...

    def clone(self, params: Mapping[str, Any] | None = None) -> Self: ...

    def min_samples(self) -> int: ...

    def fit(
        self,
        joints_deg: ArrayLike,
        nominal_xyz_mm: ArrayLike,
        errors_mm: ArrayLike,
        *,
        sample_regions: ArrayLike | None = None,
    ) -> Self: ...

    def predict(
        self,
        joints_deg: ArrayLike | None,
        nominal_xyz_mm: ArrayLike | None,
        *,
        sample_regions: ArrayLike | None = None,
    ) -> NDArray[np.float64]: ...

    def extrapolation_distance(
        self,
        joints_deg: ArrayLike | None,
        nominal_xyz_mm: ArrayLike | None,
        *,
        sample_regions: ArrayLike | None = None,
    ) -> NDArray[np.float64]: ...

    def predict_cov(
        self,
        joints_deg: ArrayLike | None,
        nominal_xyz_mm: ArrayLike | None,
        *,
        sample_regions: ArrayLike | None = None,
        raw: bool = False,
    ) -> NDArray[np.float64]: ...

    @property
    def uncertainty_method(self) -> str: ...

    def set_uncertainty(self, state: Mapping[str, Any]) -> None: ...

    def routes(self) -> tuple[Route, ...]: ...

    def route(self, desired_T: NDArray[np.float64]) -> int: ...

    def route_batch(self, desired_T: NDArray[np.float64]) -> NDArray[np.int64]: ...

    def to_bytes(self) -> bytes: ...


def check_kinematics(
    robot: RobotKinematics, tool: ArrayLike
) -> tuple[RobotKinematics, NDArray[np.float64]]:
    """The controller's nominal robot and the campaign tool W_T_T (4x4, mm, {W} -> {T}),
    validated; ModelFitError on a non-robot or a tool that is not a finite rigid transform."""
    if not isinstance(robot, RobotKinematics):
        raise ModelFitError(f"robot must be a RobotKinematics, got {type(robot).__name__}")
    T = np.array(tool, dtype=float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise ModelFitError(f"tool must be a finite 4x4 W_T_T matrix, got shape {T.shape}")
    R = T[:3, :3]
    if (
        not np.allclose(R.T @ R, np.eye(3), atol=1e-9)
        or np.linalg.det(R) <= 0
        or not np.array_equal(T[3], [0.0, 0.0, 0.0, 1.0])
    ):
        raise ModelFitError(
            "tool must be a rigid transform (orthonormal rotation, last row 0 0 0 1)"
        )
    return robot, T


def sample_labels(labels: ArrayLike | None, n: int) -> NDArray[np.int64] | None:
    """Per-sample integer labels (n,) or None; ModelFitError on another shape or dtype."""
    if labels is None:
        return None
    a = np.asarray(labels)
    if a.ndim != 1 or not (np.issubdtype(a.dtype, np.integer) or a.size == 0):
        raise ModelFitError(f"sample regions must be integer ids (n,), got {a.dtype} {a.shape}")
    if len(a) != n:
        raise ModelFitError(f"{len(a)} sample regions for {n} training samples")
    return a.astype(np.int64)


class ErrorModel(ABC):
    """Predicts the positioning error e = measured - nominal (mm, base frame) of a configuration.

    Subclasses declare ``kind``, ``PARAMS`` (their documented parameters, merged with
    ``COMMON_PARAMS`` and ``input``) and ``default_input``, and implement ``_fit_inputs``,
    ``_predict_inputs``, ``_state`` and ``_restore`` on model-space inputs ``X`` (n, d).
    """

    kind: ClassVar[str]
    default_input: ClassVar[str] = "joints"
    PARAMS: ClassVar[dict[str, Param]] = {}
    needs_kinematics: ClassVar[bool] = False
    """True when the constructor needs ``kinematics=(robot, tool)`` for ``fit``."""
    needs_regions: ClassVar[bool] = False
    """True when the constructor takes ``regions`` (route per region): the regional model."""
    uses_sample_regions: ClassVar[bool] = False
    """True when ``fit`` uses ``sample_regions`` (a sub-model per region)."""

    params: dict[str, Any]
    diagnostics: dict[str, Any]
    extrapolation_threshold: float
    training_max_error_mm: float
    input_space: str | None
    """The input space in use ("joints" or "xyz"; the choice when params["input"] is auto)."""
    _joint_predictor: kernels.JointPredictor | None
    _joint_predictor_built: bool

    def __init__(
        self,
        params: Mapping[str, Any] | None = None,
        *,
        kinematics: tuple[RobotKinematics, ArrayLike] | None = None,
    ) -> None:
        self.params = validate_params(self.param_spec(), params)
        self.diagnostics = {}
        self.extrapolation_threshold = math.inf
        self.training_max_error_mm = math.nan
        self.input_space = None
        self.n_train = 0
        self._set_train_inputs(np.empty((0, 0)))
        self._xyz_mean = np.zeros(3)
        self._xyz_scale = np.ones(3)
        self._tree: cKDTree | None = None
        self.kinematics: tuple[RobotKinematics, NDArray[np.float64]] | None = (
            None if kinematics is None else check_kinematics(*kinematics)
        )
        """(nominal robot, campaign tool W_T_T 4x4 mm), from the constructor or the artifact."""
        self.sample_regions: NDArray[np.int64] | None = None
        """Region label (n,) of each training sample, given to ``fit``; None: none."""
        self.train_joints: NDArray[np.float64] = np.empty((0, 6))
        """Joints (n, 6) deg of the training samples, whatever the input space (the engine
        derives the trained arm configurations and the nearest branch from them)."""
        self.uncertainty: dict[str, Any] = {}
        """The predictive uncertainty's state (:mod:`app.compensation.uncertainty`): method,
        calibration ``scale``, the stand-in's coefficients; set at fit, calibrated by
        :meth:`set_uncertainty` after cross-validation, kept in the artifact."""

    def clone(self, params: Mapping[str, Any] | None = None) -> Self:
        """An unfitted copy with the same constructor arguments (``params`` overrides some
        parameters): what cross-validation fits per fold."""
        return type(self)({**self.params, **(params or {})}, kinematics=self.kinematics)

    # ------------------------------------------------------------------ routes

    def routes(self) -> tuple[Route, ...]:
        """What answers a desired frame: one route for the whole workspace, with the tool of
        the model's campaigns (``tool_T`` None) and this model as its predictor."""
        return (Route(region=None, region_id=None, tool_T=None, model=self),)

    def route(self, desired_T: NDArray[np.float64]) -> int:
        """Index into :meth:`routes` answering one desired frame (4x4, base frame, mm);
        raises :class:`RoutingError` when none does."""
        return 0

    def route_batch(self, desired_T: NDArray[np.float64]) -> NDArray[np.int64]:
        """:meth:`route` of frames (N, 4, 4): indices (N,), -1 where no route answers."""
        return np.zeros(len(desired_T), dtype=np.int64)

    @classmethod
    def param_spec(cls) -> dict[str, Param]:
        spec = {
            "input": Param(
                cls.default_input,
                choice_param(*INPUT_SPACES, "auto"),
                "model input space: joints (deg), xyz (standardized) or auto (by CV)",
            )
        }
        spec.update(COMMON_PARAMS)
        spec.update(cls.PARAMS)
        return spec

    @property
    def is_fitted(self) -> bool:
        return self.input_space is not None

    # ------------------------------------------------------------------ inputs

    def _to_inputs(
        self, joints_deg: ArrayLike | None, nominal_xyz_mm: ArrayLike | None
    ) -> NDArray[np.float64]:
        if self.input_space == "joints":
            return _as_2d(joints_deg, 6, "joints_deg")
        if self.input_space == "xyz":
            return (_as_2d(nominal_xyz_mm, 3, "nominal_xyz_mm") - self._xyz_mean) / self._xyz_scale
        raise RuntimeError(f"{type(self).__name__} is not fitted")

    # ------------------------------------------------------------------ fit / predict

    def fit(
        self,
        joints_deg: ArrayLike,
        nominal_xyz_mm: ArrayLike,
        errors_mm: ArrayLike,
        *,
        sample_regions: ArrayLike | None = None,
    ) -> Self:
        """Fit on n training samples: joints (n, 6) deg, nominal xyz (n, 3) mm, errors (n, 3)
        mm; ``sample_regions`` (n,) integer region labels (used by ``uses_sample_regions``
        kinds, kept by the others)."""
        if self.needs_kinematics and self.kinematics is None:
            raise ModelFitError(
                f"{self.kind} needs the nominal robot and the campaign tool: construct it with "
                "kinematics=(robot, tool)"
            )
        q = np.asarray(joints_deg, dtype=float)
        p = np.asarray(nominal_xyz_mm, dtype=float)
        e = np.asarray(errors_mm, dtype=float)
        for name, a, w in (("joints_deg", q, 6), ("nominal_xyz_mm", p, 3), ("errors_mm", e, 3)):
            if a.ndim != 2 or a.shape[1] != w:
                raise ModelFitError(f"{name} must have shape (n, {w}), got {a.shape}")
            if not np.all(np.isfinite(a)):
                raise ModelFitError(f"{name} contains non-finite values")
        if not len(q) == len(p) == len(e):
            raise ModelFitError(
                f"joints_deg, nominal_xyz_mm, errors_mm differ in length ({len(q)}, {len(p)}, "
                f"{len(e)})"
            )
        if len(q) < self.min_samples():
            raise ModelFitError(
                f"{self.kind} needs at least {self.min_samples()} training samples, got {len(q)}"
            )
        self.sample_regions = sample_labels(sample_regions, len(q))
        self.train_joints = np.ascontiguousarray(q)

        diagnostics: dict[str, Any] = {}
        space = self.params["input"]
        if space == "auto":
            space, selection = self._select_input(q, p, e)
            diagnostics["input_selection"] = selection

        self.input_space = space
        self._xyz_mean = p.mean(axis=0)
        scale = p.std(axis=0)
        self._xyz_scale = np.where(scale > 0, scale, 1.0)
        X = self._to_inputs(q, p)
        self._set_train_inputs(X)
        self._tree = None
        self.n_train = len(X)
        spacing = nearest_neighbour_spacing(X)
        self.extrapolation_threshold = float(self.params["extrapolation_factor"] * spacing.max())
        self.training_max_error_mm = float(np.linalg.norm(e, axis=1).max())
        self.diagnostics = {}
        self._fit_inputs(X, e)
        self._fit_uncertainty(X, e)
        self.diagnostics = {
            "input": space,
            "input_units": "deg" if space == "joints" else "standardized xyz (1 = 1 std)",
            "n_train": self.n_train,
            "max_nn_spacing": float(spacing.max()),
            "extrapolation_threshold": self.extrapolation_threshold,
            "training_max_error_mm": self.training_max_error_mm,
            **diagnostics,
            **self.diagnostics,
        }
        self.diagnostics = jsonable(self.diagnostics)
        return self

    def _select_input(
        self, q: NDArray[np.float64], p: NDArray[np.float64], e: NDArray[np.float64]
    ) -> tuple[str, dict[str, Any]]:
        from app.compensation.crossval import cross_validate_model

        folds = min(self.params["auto_folds"], len(q))
        scores: dict[str, dict[str, float]] = {}
        for space in INPUT_SPACES:
            params = {"input": space}
            cv = cross_validate_model(
                self.clone(params), q, p, e, k=folds, sample_regions=self.sample_regions
            )
            scores[space] = {
                "cv_rms_mm": cv.rms_mm,
                "cv_mean_mm": cv.mean_mm,
                "cv_max_mm": cv.max_mm,
            }
        chosen = min(INPUT_SPACES, key=lambda s: scores[s]["cv_rms_mm"])
        return chosen, {"chosen": chosen, "folds": folds, "seed": 0, **scores}

    def predict(
        self,
        joints_deg: ArrayLike | None,
        nominal_xyz_mm: ArrayLike | None,
        *,
        sample_regions: ArrayLike | None = None,
    ) -> NDArray[np.float64]:
        """Predicted errors (m, 3) mm, base frame; a single (6,)/(3,) query gives (3,).

        Only the input of the model's space is read; the other may be None.
        ``sample_regions`` (the queries' region labels) is for the common signature: a model
        without routes does not need it.
        """
        single = np.ndim(joints_deg if self.input_space == "joints" else nominal_xyz_mm) == 1
        out = self._predict_inputs(self._to_inputs(joints_deg, nominal_xyz_mm))
        return out[0] if single else out

    def predict_one(
        self, joints_deg: NDArray[np.float64], nominal_xyz_mm: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """:meth:`predict` of one configuration given as float arrays (6,) deg and (3,) mm:
        (3,) mm. The /compensate hot path: no shape checks, both inputs required."""
        return self._predict_inputs(self._one_input(joints_deg, nominal_xyz_mm))[0]

    def compiled_joint_predictor(self) -> kernels.JointPredictor | None:
        """The arrays of a compiled joint-space error model the /compensate fixed point can
        run inside one compiled loop (``app.compensation.kernels.fixed_point_joints``), or
        None (the loop then calls :meth:`predict_one`). Built once per fit, on first use."""
        if not self._joint_predictor_built:
            self._joint_predictor = self._build_joint_predictor()
            self._joint_predictor_built = True
        return self._joint_predictor

    def _build_joint_predictor(self) -> kernels.JointPredictor | None:
        """:meth:`compiled_joint_predictor` of the fitted model; None by default."""
        return None

    def extrapolation_distance_one(
        self, joints_deg: NDArray[np.float64], nominal_xyz_mm: NDArray[np.float64]
    ) -> float:
        """:meth:`extrapolation_distance` of one configuration (float arrays (6,), (3,))."""
        x = self._one_input(joints_deg, nominal_xyz_mm)
        return float(kernels.nearest_distance(self._XT_train, x)[0])

    def _set_train_inputs(self, X: NDArray[np.float64]) -> None:
        """The training inputs (n, d), kept also as columns (d, n) for the compiled loops."""
        self._X_train = np.ascontiguousarray(X, dtype=float)
        self._XT_train = np.ascontiguousarray(self._X_train.T)
        # a new fit or a restore: the compiled predictor is rebuilt from it on first use
        self._joint_predictor = None
        self._joint_predictor_built = False

    def _one_input(
        self, joints_deg: NDArray[np.float64], nominal_xyz_mm: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        if self.input_space == "joints":
            return joints_deg.reshape(1, 6)
        return ((nominal_xyz_mm - self._xyz_mean) / self._xyz_scale).reshape(1, 3)

    def extrapolation_distance(
        self,
        joints_deg: ArrayLike | None,
        nominal_xyz_mm: ArrayLike | None,
        *,
        sample_regions: ArrayLike | None = None,
    ) -> NDArray[np.float64]:
        """Distance (m,) from each query to its nearest training sample, in input-space units
        (``sample_regions`` as in :meth:`predict`)."""
        X = self._to_inputs(joints_deg, nominal_xyz_mm)
        if len(X) <= _BRUTE_FORCE_MAX_QUERIES:
            return kernels.nearest_distance(self._XT_train, np.ascontiguousarray(X))
        if self._tree is None:
            self._tree = cKDTree(self._X_train)
        d, _ = self._tree.query(X, k=1)
        return np.asarray(d, dtype=float)

    def min_samples(self) -> int:
        return 2

    # ------------------------------------------------------------------ uncertainty

    @property
    def uncertainty_method(self) -> str:
        """How :meth:`predict_cov` is obtained: ``"distance_standin"`` (the default: a
        calibrated function of the distance to the data) or a kind's own variance."""
        return "distance_standin"

    def _raw_variance_inputs(self, X: NDArray[np.float64]) -> NDArray[np.float64] | None:
        """Per-axis predictive variances (m, 3) mm^2 at model-space inputs, or None (the
        stand-in answers). Kinds with a variance of their own override it."""
        return None

    def _raw_cov_inputs(self, X: NDArray[np.float64]) -> NDArray[np.float64] | None:
        """Uncalibrated covariances (m, 3, 3) mm^2 at model-space inputs, or None (the
        stand-in answers): by default the per-axis variances as a diagonal."""
        from app.compensation.uncertainty import diag_cov

        var = self._raw_variance_inputs(X)
        return None if var is None else diag_cov(var)

    def _fit_uncertainty(self, X: NDArray[np.float64], errors_mm: NDArray[np.float64]) -> None:
        """The uncalibrated state after fit: the stand-in's ``a`` is the training residual
        variance per axis, ``b = 0`` (calibration replaces both)."""
        state: dict[str, Any] = {"method": self.uncertainty_method, "scale": 1.0}
        state["calibrated"] = False
        if self.uncertainty_method == "distance_standin":
            res = errors_mm - self._predict_inputs(X)
            var = np.maximum(np.mean(res**2, axis=0), 1e-12)
            state["standin_a_mm2"] = var.tolist()
            state["standin_b_mm2"] = [0.0, 0.0, 0.0]
        self.uncertainty = state

    def set_uncertainty(self, state: Mapping[str, Any]) -> None:
        """Take a calibration (:meth:`app.compensation.uncertainty.Calibration.state`)."""
        self.uncertainty = {**self.uncertainty, **jsonable(dict(state))}

    def predict_cov(
        self,
        joints_deg: ArrayLike | None,
        nominal_xyz_mm: ArrayLike | None,
        *,
        sample_regions: ArrayLike | None = None,
        raw: bool = False,
    ) -> NDArray[np.float64]:
        """Covariance (m, 3, 3) mm^2 (base frame) of the error left after compensating with
        this model's prediction, repeatability included (:mod:`app.compensation.uncertainty`);
        a single (6,)/(3,) query gives (3, 3). ``raw``: without the calibration scale."""
        from app.compensation.uncertainty import diag_cov

        ref = joints_deg if self.input_space == "joints" else nominal_xyz_mm
        single = ref is not None and np.ndim(ref) == 1
        X = self._to_inputs(joints_deg, nominal_xyz_mm)
        cov = self._raw_cov_inputs(X)
        u = self.uncertainty
        if cov is None:
            a = np.asarray(u.get("standin_a_mm2", [math.inf] * 3), dtype=float)
            b = np.asarray(u.get("standin_b_mm2", [0.0] * 3), dtype=float)
            d = self.extrapolation_distance(joints_deg, nominal_xyz_mm).reshape(-1, 1)
            cov = diag_cov(a[None, :] + b[None, :] * d**2)
        if not raw:
            cov = cov * float(u.get("scale", 1.0))
        return cov[0] if single else cov

    @abstractmethod
    def _fit_inputs(self, X: NDArray[np.float64], errors_mm: NDArray[np.float64]) -> None:
        """Fit on model-space inputs X (n, d); may add entries to self.diagnostics."""

    @abstractmethod
    def _predict_inputs(self, X: NDArray[np.float64]) -> NDArray[np.float64]:
        """Errors (m, 3) mm at model-space inputs X (m, d)."""

    @abstractmethod
    def _state(self) -> tuple[dict[str, NDArray[Any]], dict[str, Any]]:
        """Model-specific arrays and JSON metadata needed to predict."""

    @abstractmethod
    def _restore(self, arrays: Mapping[str, NDArray[Any]], meta: Mapping[str, Any]) -> None:
        """Inverse of _state."""

    # ------------------------------------------------------------------ serialization

    def to_bytes(self) -> bytes:
        """The fitted model as .npz bytes (float arrays + JSON metadata, no pickle)."""
        if not self.is_fitted:
            raise RuntimeError(f"{type(self).__name__} is not fitted")
        arrays, model_meta = self._state()
        meta = {
            "format": FORMAT_NAME,
            "version": FORMAT_VERSION,
            "kind": self.kind,
            "params": self.params,
            "input_space": self.input_space,
            "n_train": self.n_train,
            "diagnostics": self.diagnostics,
            "model": model_meta,
            "uncertainty": self.uncertainty,
        }
        common = {
            "X_train": self._X_train,
            "train_joints": self.train_joints,
            "xyz_mean": self._xyz_mean,
            "xyz_scale": self._xyz_scale,
            "scalars": np.array([self.extrapolation_threshold, self.training_max_error_mm]),
        }
        clash = set(common) & set(arrays) | {_META_KEY} & set(arrays)
        if clash:
            raise RuntimeError(f"state arrays clash with reserved names {sorted(clash)}")
        buf = io.BytesIO()
        blob = np.frombuffer(json.dumps(meta, allow_nan=False).encode(), dtype=np.uint8)
        np.savez(buf, **{_META_KEY: blob}, **common, **arrays)
        return buf.getvalue()

    @staticmethod
    def read_artifact(data: bytes) -> tuple[dict[str, Any], dict[str, NDArray[Any]]]:
        """Metadata and arrays of an artifact; raises ModelFormatError on anything else."""
        try:
            with np.load(io.BytesIO(data), allow_pickle=False) as npz:
                arrays = {k: npz[k] for k in npz.files}
            meta = json.loads(arrays.pop(_META_KEY).tobytes().decode())
        except Exception as exc:  # zip, npz and JSON errors all mean "not an artifact"
            raise ModelFormatError(f"not a robopcs error-model artifact: {exc}") from exc
        if meta.get("format") != FORMAT_NAME:
            raise ModelFormatError(f"unknown artifact format {meta.get('format')!r}")
        if meta.get("version") != FORMAT_VERSION:
            raise ModelFormatError(
                f"artifact version {meta.get('version')!r}, this build reads {FORMAT_VERSION}"
            )
        return meta, arrays

    @classmethod
    def from_bytes(cls, data: bytes) -> Self:
        meta, arrays = cls.read_artifact(data)
        if meta["kind"] != cls.kind:
            raise ModelFormatError(f"artifact holds a {meta['kind']!r} model, not {cls.kind!r}")
        model = cls(meta["params"])
        model.input_space = meta["input_space"]
        model.n_train = int(meta["n_train"])
        model.diagnostics = meta["diagnostics"]
        model.uncertainty = dict(meta.get("uncertainty") or {})
        model._set_train_inputs(arrays.pop("X_train"))
        if "train_joints" in arrays:
            model.train_joints = arrays.pop("train_joints")
        elif model.input_space == "joints":  # written before train joints were kept
            model.train_joints = model._X_train
        else:  # unknown: the engine refuses such a model (configuration_not_trained)
            model.train_joints = np.full((0, 6), np.nan)
        model._xyz_mean = arrays.pop("xyz_mean")
        model._xyz_scale = arrays.pop("xyz_scale")
        threshold, max_err = arrays.pop("scalars")
        model.extrapolation_threshold = float(threshold)
        model.training_max_error_mm = float(max_err)
        model._restore(arrays, meta["model"])
        return model

    def __repr__(self) -> str:
        state = (
            f"fitted on {self.n_train}, input={self.input_space}" if self.is_fitted else "unfitted"
        )
        return f"{type(self).__name__}({state}, params={self.params})"
