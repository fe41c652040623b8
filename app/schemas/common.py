"""Shared pieces: finite numbers, poses, joint vectors, the problem+json body."""

from __future__ import annotations

from typing import Annotated, Any

from pydantic import AfterValidator, BaseModel, ConfigDict, Field

FiniteFloat = Annotated[float, Field(allow_inf_nan=False)]


def has_control_characters(v: str) -> bool:
    """True when ``v`` holds a C0 control character (NUL, tab, newline, ...) or DEL."""
    return any(ord(ch) < 32 or ord(ch) == 127 for ch in v)


def _no_control_characters(v: str) -> str:
    if has_control_characters(v):
        raise ValueError("must not contain control characters (tab, newline, NUL, ...)")
    return v


def _no_nul(v: str) -> str:
    if "\x00" in v:
        raise ValueError("must not contain NUL characters")
    return v


Label = Annotated[str, AfterValidator(_no_control_characters)]
"""A name shown in lists and logs: any printable text (PostgreSQL text refuses NUL, and a
control character in a name would garble the JSON access log's readers)."""
FreeText = Annotated[str, AfterValidator(_no_nul)]
"""Notes and other free text: anything but NUL, which PostgreSQL's text type cannot store."""

MAX_ROBOT_LENGTH_MM = 1e6
"""Largest |length| a robot record accepts (1 km): a bigger one is a typo, and 4x4 products of
lengths near the float limit overflow to inf and NaN inside forward kinematics."""
RobotLength = Annotated[
    float, Field(allow_inf_nan=False, ge=-MAX_ROBOT_LENGTH_MM, le=MAX_ROBOT_LENGTH_MM)
]
MAX_ID = 2_147_483_647
"""Ids are 32-bit integers in every backend."""
Id = Annotated[int, Field(ge=1, le=MAX_ID)]
Joints = Annotated[
    list[FiniteFloat],
    Field(min_length=6, max_length=6, description="six axis values in degrees (A1..A6)"),
]
XYZ = Annotated[list[FiniteFloat], Field(min_length=3, max_length=3, description="mm")]


class Pose(BaseModel):
    """Position (mm) and KUKA A, B, C (deg, intrinsic Z-Y'-X'')."""

    model_config = ConfigDict(extra="forbid")

    x: FiniteFloat
    y: FiniteFloat
    z: FiniteFloat
    a: FiniteFloat = 0.0
    b: FiniteFloat = 0.0
    c: FiniteFloat = 0.0

    def as_list(self) -> list[float]:
        return [self.x, self.y, self.z, self.a, self.b, self.c]

    @classmethod
    def from_list(cls, v: Any) -> Pose:
        x, y, z, a, b, c = (float(t) for t in v)
        return cls(x=x, y=y, z=z, a=a, b=b, c=c)


class RobotPose(Pose):
    """A pose stored on a robot record (mounting, default tool): position bounded by
    :data:`MAX_ROBOT_LENGTH_MM`."""

    x: RobotLength
    y: RobotLength
    z: RobotLength


class ValidationIssue(BaseModel):
    loc: list[str | int]
    msg: str
    type: str | None = None


class Problem(BaseModel):
    """RFC 9457 problem details (``application/problem+json``)."""

    type: str = "about:blank"
    title: str
    status: int
    detail: str | None = None
    code: str | None = Field(
        default=None, description="stable refusal code (outside_region, unreachable, ...)"
    )
    errors: list[ValidationIssue] | None = None


class Page(BaseModel):
    total: int
    offset: int
    limit: int
