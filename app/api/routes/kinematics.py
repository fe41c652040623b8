"""Forward and inverse kinematics of a stored robot (batch-capable)."""

from __future__ import annotations

import numpy as np
from fastapi import APIRouter

from app.api.deps import HmiDep, PathId, SessionDep
from app.errors import ProblemError
from app.schemas.common import Pose
from app.schemas.kinematics import FKOut, FKRequest, IKOut, IKRequest
from app.services import kinematics as service
from app.services.robots import get_robot

router = APIRouter(prefix="/api/v1/robots", tags=["kinematics"])


@router.post("/{robot_id}/fk", response_model=FKOut)
def fk(robot_id: PathId, body: FKRequest, db: SessionDep, _: HmiDep) -> FKOut:
    robot = get_robot(db=db, robot_id=robot_id)
    out = service.forward(
        robot, np.asarray(body.joints, dtype=float), body.tool.as_list() if body.tool else None
    )
    bad = np.flatnonzero(~np.all(np.isfinite(out), axis=1))
    if bad.size:
        # Joints enter through sines and cosines: only a huge tool translation overflows.
        loc = ["body", "tool"] if body.tool else ["body", "joints", int(bad[0])]
        raise ProblemError(
            422,
            f"forward kinematics of pose {int(bad[0])} overflows (non-finite result): "
            "the tool translation or the joints are out of any physical range",
            errors=[{"loc": loc, "msg": "too large: the result is not finite"}],
        )
    return FKOut(poses=[Pose.from_list(p) for p in out.tolist()])


@router.post("/{robot_id}/ik", response_model=IKOut)
def ik(robot_id: PathId, body: IKRequest, db: SessionDep, _: HmiDep) -> IKOut:
    """422 with the pose index and code (unreachable, near_singularity) if any pose fails."""
    robot = get_robot(db=db, robot_id=robot_id)
    q = service.inverse(
        robot,
        [p.as_list() for p in body.poses],
        body.tool.as_list() if body.tool else None,
        seed_joints=body.seed_joints,
    )
    return IKOut(joints=q.tolist())
