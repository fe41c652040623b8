"""840D orientation words <-> KUKA poses: the per-robot ``angle_convention``.

robopcs poses are KUKA ``[x, y, z, a, b, c]`` (mm, deg; A, B, C intrinsic Z-Y'-X'', tool
working axis X) in the robot base frame {B}. A SINUMERIK part program gives the same TCP
frame as X/Y/Z in the workpiece frame (WCS) plus three angle words whose meaning is set by
the orientation G code (G group 50) and whose tool working axis is Z. This module names all
of that explicitly per robot (:class:`AngleConvention`) and converts both ways.

Sources (Siemens manuals; wording to confirm on the machine's own documentation set):

* ORIRPY -- "The orientation vector is produced by rotating a vector in the Z direction first
  with C2 around the Z axis, then with B2 around the new Y axis and finally with A2 around the
  new X axis" (PGA 04.00, 7.1 TRAORI, "Programming in RPY angles"; the mold-making manual says
  the same: "Z, Y', X''"). So ``R = Rz(C2) . Ry(B2) . Rx(A2)``: KUKA (A, B, C) = 840D (C2, B2, A2).
  The G-group table calls this "rotation sequence XYZ": the same matrix read as rotations
  about the fixed axes X, then Y, then Z.
  **Condition**: the Programming Manual "Job planning" 07/2010 (6.2 TRAORI, "Programming in
  RPY angles ORIRPY") states this definition for MD21102 $MC_ORI_DEF_WITH_G_CODE = 0, and a
  different one for MD21102 = 1 (A2 about Z, then B2 and C2 about rotated axes). This module
  implements MD21102 = 0 only; :class:`AngleConvention` refuses any other value.
* ORIEULER -- rotation first about Z (A2), then about the rotated X (B2), finally about the
  resulting Z (C2): ``R = Rz(A2) . Rx(B2) . Rz(C2)``.
* ORIRPY2 -- the G-group table: "RPY angle (rotation sequence ZYX)", read like ORIRPY's "XYZ":
  fixed Z (C2) first, then Y (B2), then X (A2): ``R = Rx(A2) . Ry(B2) . Rz(C2)``.
  NOT verified on a controller: check with one block before relying on it.
* MD21100 $MC_ORIENTATION_IS_EULER (0 = RPY, 1 = Euler angles) is recorded with the
  convention; when given it must agree with the configured mode (1 with ORIEULER, 0 with
  ORIRPY/ORIRPY2): a disagreeing pair is refused, since which of the two the NC applies is
  not something this module can decide.
* Working plane: only G17 is implemented (tool length along Z, the tool axis change below);
  G18/G19 put the tool length on another axis and are refused.
* Frames (ROT, $P_UIFR...) follow MD10600 $MN_FRAME_ANGLE_INPUT_MODE (1 = RPY: "rotations
  are carried out in the order Z, Y', X''", 2 = Euler), not G group 50; this module handles
  motion-block angles only (:mod:`app.pcs.conventions` compares a reported frame, RPY only).

KUKA's tool working axis is X ($TOOL_DIRECTION #X by default), SINUMERIK's is Z. The convention
carries the constant rotation ``kuka_R_nc`` = KUKA tool frame <- NC tool frame (same TCP
point), so ``R_nc = R_kuka . kuka_R_nc``. The default Ry(+90 deg) maps NC z onto KUKA x (and
NC x onto KUKA -z); a machine whose tool data define the NC frame differently needs its own
matrix (identity if both sides already agree).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from app.kinematics.poses import abc_from_matrix, compose, invert, pose_to_matrix

OrientationMode = Literal["ORIRPY", "ORIEULER", "ORIRPY2"]
WorkingPlane = Literal["G17", "G18", "G19"]
WORKING_PLANES: tuple[str, ...] = ("G17", "G18", "G19")

# (scipy sequence, order in which the NC angle words (a2, b2, c2) feed that sequence).
# Upper case = intrinsic (rotated axes), as scipy defines it.
_MODE_SEQ: dict[str, tuple[str, tuple[int, int, int]]] = {
    "ORIRPY": ("ZYX", (2, 1, 0)),  # Rz(C2) Ry'(B2) Rx''(A2)
    "ORIEULER": ("ZXZ", (0, 1, 2)),  # Rz(A2) Rx'(B2) Rz''(C2)
    "ORIRPY2": ("XYZ", (0, 1, 2)),  # Rx(A2) Ry'(B2) Rz''(C2)
}
ORIENTATION_MODES: tuple[OrientationMode, ...] = ("ORIRPY", "ORIEULER", "ORIRPY2")
assert set(ORIENTATION_MODES) == set(_MODE_SEQ)


def orientation_mode(text: str) -> OrientationMode:
    """``text`` as an :data:`OrientationMode` (exact spelling); ValueError when it is not one
    of :data:`ORIENTATION_MODES` (the message :class:`AngleConvention` gives)."""
    for mode in ORIENTATION_MODES:
        if mode == text:
            return mode
    raise ValueError(f"orientation mode {text!r} not modelled; use {ORIENTATION_MODES}")


KUKA_R_NC_DEFAULT: NDArray[np.float64] = Rotation.from_euler("y", 90.0, degrees=True).as_matrix()
"""KUKA tool frame <- NC tool frame: Ry(+90 deg) takes NC z (working axis) onto KUKA x."""

AXIS_WORD_STYLES: dict[str, tuple[str, str, str]] = {
    "A2B2C2": ("A2", "B2", "C2"),
    "ABC": ("A", "B", "C"),
    "RXRYRZ": ("RX", "RY", "RZ"),
}


@dataclass(frozen=True)
class AngleConvention:
    """How one robot's 840D programs state a TCP frame.

    ``position_words``: the NC words of X, Y, Z (mm, WCS). ``angle_words``: the words holding
    the first, second and third NC angle (the "A2, B2, C2" of the Siemens definitions above,
    whatever the machine calls them). ``mode``: the orientation G code the angles follow.
    ``kuka_R_nc``: constant tool-axis change, KUKA tool frame <- NC tool frame (3x3).
    """

    mode: OrientationMode = "ORIRPY"
    angle_words: tuple[str, str, str] = ("A2", "B2", "C2")
    position_words: tuple[str, str, str] = ("X", "Y", "Z")
    kuka_R_nc: NDArray[np.float64] = field(default_factory=lambda: KUKA_R_NC_DEFAULT.copy())
    ori_def_with_g_code: int = 0
    """MD21102 $MC_ORI_DEF_WITH_G_CODE; only 0 is implemented (module docstring)."""
    orientation_is_euler: int | None = None
    """MD21100 $MC_ORIENTATION_IS_EULER (0 RPY, 1 Euler); None = not stated."""
    working_plane: WorkingPlane = "G17"
    """G17 only (G18/G19 move the tool length to another axis)."""

    def __post_init__(self) -> None:
        if self.mode not in _MODE_SEQ:
            raise ValueError(
                f"orientation mode {self.mode!r} not modelled; use {ORIENTATION_MODES}"
            )
        if self.ori_def_with_g_code != 0:
            raise ValueError(
                f"MD21102 $MC_ORI_DEF_WITH_G_CODE = {self.ori_def_with_g_code!r} is not "
                "implemented: the angle mapping is the one the Siemens manual states for "
                "MD21102 = 0"
            )
        if self.orientation_is_euler not in (None, 0, 1):
            raise ValueError(
                f"MD21100 $MC_ORIENTATION_IS_EULER is 0 or 1, got {self.orientation_is_euler!r}"
            )
        if self.working_plane not in WORKING_PLANES:
            raise ValueError(f"working plane {self.working_plane!r}: use {WORKING_PLANES}")
        if self.working_plane != "G17":
            raise ValueError(
                f"working plane {self.working_plane} is not implemented (G17 only: the tool "
                "axis change assumes the tool length along Z)"
            )
        words = [w.upper() for w in (*self.position_words, *self.angle_words)]
        if len(set(words)) != 6 or not all(w.isalnum() and w[0].isalpha() for w in words):
            raise ValueError(f"six distinct NC address words needed, got {words}")
        R = np.asarray(self.kuka_R_nc, dtype=float)
        if R.shape != (3, 3) or not np.allclose(R @ R.T, np.eye(3), atol=1e-9):
            raise ValueError("kuka_R_nc must be a 3x3 rotation matrix")
        if np.linalg.det(R) < 0:
            raise ValueError("kuka_R_nc must be a proper rotation (det +1)")
        object.__setattr__(self, "position_words", tuple(w.upper() for w in self.position_words))
        object.__setattr__(self, "angle_words", tuple(w.upper() for w in self.angle_words))
        object.__setattr__(self, "kuka_R_nc", R.copy())

    @property
    def words(self) -> tuple[str, ...]:
        """All six words in pose order (x, y, z, angle 1, angle 2, angle 3)."""
        return (*self.position_words, *self.angle_words)

    @property
    def kuka_T_nc(self) -> NDArray[np.float64]:
        """4x4 of :attr:`kuka_R_nc` (pure rotation about the TCP)."""
        T = np.eye(4)
        T[:3, :3] = self.kuka_R_nc
        return T

    @classmethod
    def from_settings(
        cls,
        *,
        mode: str = "ORIRPY",
        axis_words: str = "A2B2C2",
        tool_axis_change: str | ArrayLike = "kuka_x_to_nc_z",
        md21100: int | None = None,
        md21102: int = 0,
        working_plane: str = "G17",
    ) -> AngleConvention:
        """Build from plain settings (as a robot record stores them): ``axis_words`` one of
        :data:`AXIS_WORD_STYLES`, ``tool_axis_change`` ``"kuka_x_to_nc_z"`` (default),
        ``"identity"`` or a 3x3 matrix; ``md21100``/``md21102`` the NC's orientation machine
        data, ``working_plane`` G17/G18/G19. Raises ValueError for what is not implemented
        (MD21102 other than 0, G18/G19) and for an MD21100 that contradicts ``mode``."""
        mode_u = str(mode).upper()
        if md21100 is not None and mode_u in _MODE_SEQ:
            want = 1 if mode_u == "ORIEULER" else 0
            if md21100 != want:
                raise ValueError(
                    f"MD21100 $MC_ORIENTATION_IS_EULER = {md21100} contradicts mode {mode_u} "
                    f"(expected {want}); robopcs cannot tell which definition the NC applies"
                )
        try:
            words = AXIS_WORD_STYLES[axis_words.upper()]
        except KeyError:
            raise ValueError(
                f"axis_words {axis_words!r} unknown; use {sorted(AXIS_WORD_STYLES)}"
            ) from None
        if isinstance(tool_axis_change, str):
            if tool_axis_change == "kuka_x_to_nc_z":
                R = KUKA_R_NC_DEFAULT
            elif tool_axis_change == "identity":
                R = np.eye(3)
            else:
                raise ValueError(f"tool_axis_change {tool_axis_change!r} unknown")
        else:
            R = np.asarray(tool_axis_change, dtype=float)
        return cls(
            mode=orientation_mode(mode_u),
            angle_words=words,
            kuka_R_nc=R,
            ori_def_with_g_code=md21102,
            orientation_is_euler=md21100,
            working_plane=str(working_plane).upper(),  # type: ignore[arg-type]
        )


DEFAULT_CONVENTION = AngleConvention()


def nc_rotation(angles_deg: ArrayLike, mode: str) -> NDArray[np.float64]:
    """NC angles (..., 3) = (A2, B2, C2) in degrees -> 3x3 matrices (WCS <- NC tool frame)."""
    seq, order = _MODE_SEQ[mode]
    ang = np.asarray(angles_deg, dtype=float)
    flat = ang.reshape(-1, 3)[:, order]
    return Rotation.from_euler(seq, flat, degrees=True).as_matrix().reshape((*ang.shape[:-1], 3, 3))


def _wrap_near(angle: NDArray[np.float64], ref: NDArray[np.float64]) -> NDArray[np.float64]:
    return ref + (angle - ref + 180.0) % 360.0 - 180.0


def nc_angles(
    R: ArrayLike, mode: str, ref_angles_deg: ArrayLike | None = None
) -> NDArray[np.float64]:
    """3x3 matrices -> NC angles (A2, B2, C2) in degrees, nearest to ``ref_angles_deg`` when
    given (the programmed branch is kept; no 360 deg wrap away from the reference)."""
    M = np.asarray(R, dtype=float)
    batch = M.shape[:-2]
    M = M.reshape(-1, 3, 3)
    seq, order = _MODE_SEQ[mode]
    inv = np.argsort(order)
    ref = None
    if ref_angles_deg is not None:
        ref = np.broadcast_to(np.asarray(ref_angles_deg, dtype=float), (*batch, 3)).reshape(-1, 3)
    if mode == "ORIRPY":
        # Same sequence as KUKA A, B, C: reuse the one branch/gimbal-lock handler we have.
        abc = abc_from_matrix(M, None if ref is None else ref[:, order])
        return abc[:, inv].reshape((*batch, 3))
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Gimbal lock detected")
        e = Rotation.from_matrix(M).as_euler(seq, degrees=True)
    if ref is not None:
        r = ref[:, order]
        a, b, c = e.T
        # The second equivalent triple: proper Euler (Z-X-Z) flips the middle angle's sign,
        # Tait-Bryan (X-Y-Z) reflects it about 90 deg.
        b2 = -b if seq[0] == seq[2] else 180.0 - b
        cands = [e, np.stack([a + 180.0, b2, c + 180.0], axis=1)]
        best, best_d = e.copy(), np.full(len(e), np.inf)
        for cand in cands:
            cand = _wrap_near(cand, r)
            d = np.sum((cand - r) ** 2, axis=1)
            take = d < best_d
            best[take], best_d[take] = cand[take], d[take]
        e = best
    return e[:, inv].reshape((*batch, 3))


def nc_to_kuka_pose(
    values: ArrayLike,
    convention: AngleConvention = DEFAULT_CONVENTION,
    base_T_wcs: ArrayLike | None = None,
) -> NDArray[np.float64]:
    """NC ``[X, Y, Z, A2, B2, C2]`` (mm in the WCS, NC angles in degrees; batched) -> KUKA pose
    ``[x, y, z, a, b, c]`` in the robot base frame (identity ``base_T_wcs`` if None)."""
    v = np.asarray(values, dtype=float)
    if v.shape[-1] != 6:
        raise ValueError(f"6 NC values (X Y Z and three angles) expected, got shape {v.shape}")
    flat = v.reshape(-1, 6)
    wcs_T_nc = np.zeros((len(flat), 4, 4))
    wcs_T_nc[:, :3, :3] = nc_rotation(flat[:, 3:], convention.mode)
    wcs_T_nc[:, :3, 3] = flat[:, :3]
    wcs_T_nc[:, 3, 3] = 1.0
    B = np.eye(4) if base_T_wcs is None else np.asarray(base_T_wcs, dtype=float)
    base_T_kuka = compose(B, wcs_T_nc, invert(convention.kuka_T_nc))
    abc = abc_from_matrix(base_T_kuka[:, :3, :3])
    out = np.concatenate([base_T_kuka[:, :3, 3], abc], axis=1)
    return out.reshape(v.shape)


def kuka_pose_to_nc(
    pose: ArrayLike,
    convention: AngleConvention = DEFAULT_CONVENTION,
    base_T_wcs: ArrayLike | None = None,
    ref_angles_deg: ArrayLike | None = None,
) -> NDArray[np.float64]:
    """KUKA pose(s) in the base frame -> NC ``[X, Y, Z, A2, B2, C2]`` in the WCS; angles
    nearest to ``ref_angles_deg`` (e.g. the programmed NC angles) when given."""
    p = np.asarray(pose, dtype=float)
    flat = p.reshape(-1, 6)
    B = np.eye(4) if base_T_wcs is None else np.asarray(base_T_wcs, dtype=float)
    wcs_T_nc = compose(invert(B), pose_to_matrix(flat), convention.kuka_T_nc)
    ref = None
    if ref_angles_deg is not None:
        ref = np.broadcast_to(np.asarray(ref_angles_deg, dtype=float), (*p.shape[:-1], 3))
        ref = ref.reshape(-1, 3)
    ang = nc_angles(wcs_T_nc[:, :3, :3], convention.mode, ref)
    return np.concatenate([wcs_T_nc[:, :3, 3], ang], axis=1).reshape(p.shape)
