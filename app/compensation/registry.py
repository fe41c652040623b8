"""Model kinds by name: create a model from API parameters, load one from its artifact bytes."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from numpy.typing import ArrayLike

from app.compensation.base import Compensator, ErrorModel, ModelFormatError, ModelParamError
from app.compensation.elm import ELMModel
from app.compensation.gp import GPModel
from app.compensation.hybrid import HybridErrorModel
from app.compensation.idw import IDWModel
from app.compensation.kinematic import KinematicErrorModel
from app.compensation.kriging import KrigingModel
from app.compensation.regional import RegionalKrigingModel
from app.compensation.routing import RegionSpec
from app.kinematics.dh import RobotKinematics

MODEL_KINDS: dict[str, type[ErrorModel] | type[RegionalKrigingModel]] = {
    cls.kind: cls
    for cls in (
        KrigingModel,
        GPModel,
        ELMModel,
        IDWModel,
        KinematicErrorModel,
        HybridErrorModel,
        RegionalKrigingModel,
    )
}
"""Every kind. Classes with ``needs_kinematics`` (kinematic, hybrid) fit only when constructed
with ``kinematics=(robot, tool)``; those with ``needs_regions`` (regional-kriging) take
``regions`` and need each sample's region index in ``fit``."""


def model_class(kind: str) -> type[ErrorModel] | type[RegionalKrigingModel]:
    """The class of ``kind``; ModelParamError("kind", ...) for an unknown kind."""
    try:
        return MODEL_KINDS[kind]
    except (KeyError, TypeError):
        known = sorted(MODEL_KINDS)
        raise ModelParamError("kind", f"unknown model kind {kind!r}; known: {known}") from None


def create_model(
    kind: str,
    params: Mapping[str, Any] | None = None,
    *,
    kinematics: tuple[RobotKinematics, ArrayLike] | None = None,
    regions: Sequence[RegionSpec] | None = None,
) -> Compensator:
    """An unfitted model of ``kind`` with validated ``params`` (defaults filled in) and its
    constructor arguments: ``kinematics`` (nominal robot, campaign tool W_T_T) and, for kinds
    that route per region, ``regions``; a kind that does not take one ignores it.

    Raises ModelParamError (a ValueError) whose ``field`` names the refused kind/parameter.
    ``params.orientation`` true gives the 6-DoF pairing of the kind
    (:class:`app.compensation.orientation.PoseErrorModel`, with ``orientation_limit_deg``);
    false or absent the position-only model.
    """
    from app.compensation.orientation import PoseErrorModel, split_pose_params

    cls = model_class(kind)
    own, orientation, limit = split_pose_params(params)
    model: Compensator
    if issubclass(cls, RegionalKrigingModel):  # its constructor takes the regions
        model = cls(own, kinematics=kinematics, regions=regions or ())
    else:
        model = cls(own, kinematics=kinematics)  # type: ignore[call-arg]
    if orientation:
        return PoseErrorModel(model, orientation_limit_deg=limit, options=params)
    return model


def load_model(data: bytes) -> Compensator:
    """The fitted model stored in ``data`` (``to_bytes``), by its stored kind."""
    meta, _ = ErrorModel.read_artifact(data)
    if meta.get("pose_model"):
        from app.compensation.orientation import PoseErrorModel

        return PoseErrorModel.from_bytes(data)
    kind = meta.get("kind")
    if kind not in MODEL_KINDS:
        raise ModelFormatError(f"artifact holds unknown model kind {kind!r}")
    return MODEL_KINDS[kind].from_bytes(data)
