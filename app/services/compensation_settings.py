"""A robot's compensation settings: ``tolerance_mm`` and its per-region overrides.

An answer whose 95 % error bound (``bound_95_mm``, :mod:`app.compensation.uncertainty`)
exceeds the tolerance of its region (else of the robot) is refused with ``uncertain``; a
request's own ``tolerance_mm`` may tighten it, never widen it. Off by default: a robot nobody
configured has no tolerance (:data:`DEFAULT_SETTINGS`). Settings live in their own table,
updated in place (the robot row is the controller's model and stays as it is); the engine
re-reads them with the active model, so a PUT on any replica is seen within the active-model
TTL.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from sqlalchemy.orm import Session

from app.compensation.uncertainty import Tolerance
from app.db.base import utcnow
from app.db.models import CompensationSettings, Region
from app.errors import ProblemError

DEFAULT_SETTINGS: dict[str, Any] = {"tolerance_mm": None, "regions": {}}
"""What applies when nothing is configured: no tolerance (no answer refused as uncertain)."""


def tolerance_of(db: Session, robot_id: int) -> Tolerance:
    """The robot's tolerances (Tolerance() when none are set)."""
    row = db.get(CompensationSettings, robot_id)
    if row is None:
        return Tolerance()
    regions = tuple(sorted((str(k), float(v)) for k, v in (row.regions or {}).items()))
    return Tolerance(row.tolerance_mm, regions)


def get_settings(db: Session, robot_id: int) -> dict[str, Any]:
    """``{"tolerance_mm", "regions", "configured"}`` of a robot."""
    row = db.get(CompensationSettings, robot_id)
    if row is None:
        return {**DEFAULT_SETTINGS, "configured": False}
    return {"tolerance_mm": row.tolerance_mm, "regions": dict(row.regions or {}),
            "configured": True}  # fmt: skip


def _tol(field: list[str | int], v: Any) -> float | None:
    if v is None:
        return None
    ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 0
    if not ok:
        raise ProblemError(
            422,
            f"{'.'.join(map(str, field))}: a tolerance must be a positive number of mm",
            errors=[{"loc": ["body", *field], "msg": "must be > 0 (mm) or null"}],
        )
    return float(v)


def put_settings(
    db: Session, robot_id: int, tolerance_mm: Any, regions: Mapping[str, Any] | None
) -> dict[str, Any]:
    """Replace the robot's compensation settings; 422 naming the field for a non-positive
    tolerance or an unknown region name."""
    tol = _tol(["tolerance_mm"], tolerance_mm)
    names = {r.name for r in db.query(Region).filter(Region.robot_id == robot_id)}
    clean: dict[str, float] = {}
    for name, v in (regions or {}).items():
        if name not in names:
            raise ProblemError(
                422,
                f"regions.{name}: robot {robot_id} has no region {name!r}",
                errors=[{"loc": ["body", "regions", name], "msg": "unknown region"}],
            )
        t = _tol(["regions", name], v)
        if t is not None:
            clean[name] = t
    row = db.get(CompensationSettings, robot_id)
    if row is None:
        row = CompensationSettings(robot_id=robot_id)
        db.add(row)
    row.tolerance_mm = tol
    row.regions = clean
    row.updated_at = utcnow()
    db.flush()
    return get_settings(db, robot_id)
