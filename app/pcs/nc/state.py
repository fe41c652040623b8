"""Modal state of a part program, block by block, and the marked lines resolved to poses.

:class:`Scanner` walks the blocks in program order and keeps what the NC keeps: G90/G91, the
last programmed value of each coordinate word (or why it is no longer known), the motion G
code, frames, transformation, orientation mode, working plane, units, tool radius
compensation, an active MCALL, PTP/CP and STAT/TU, and whether control flow is still
linear. :func:`marked_points` resolves every marked block to its pose or refuses it with a
code of :data:`NC_REFUSALS` (see the package docstring for what is refused and why).
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field, replace
from typing import Literal, TypedDict

import numpy as np
from numpy.typing import ArrayLike, NDArray

from app.pcs.angles import (
    DEFAULT_CONVENTION,
    ORIENTATION_MODES,
    AngleConvention,
    nc_to_kuka_pose,
    orientation_mode,
)
from app.pcs.nc.parser import (
    _CHECK_EVERY,
    Line,
    Program,
    Statement,
    Word,
    _g_code,
    check_deadline,
)

# -- refusal codes of NC lines ------------------------------------------------------------------
NC_REFUSALS: dict[str, str] = {
    "unresolved_expression": "a coordinate is an R-parameter or other expression",
    "unknown_coordinate": "a coordinate the line does not program has no known modal value",
    "incremental_unknown": "incremental coordinate without a previous absolute value",
    "incremental_orientation": "incremental orientation angles are not modelled",
    "frame_not_modelled": "a programmable/settable frame or frame suppression is active",
    "transformation_off": "TRAFOOF: axis words are machine axes, not the TCP",
    "orientation_mode": "the active orientation G code is not ORIRPY/ORIEULER/ORIRPY2",
    "not_linear": "the marked block is not a G0/G1 linear motion",
    "no_position": "the marked block programs no coordinate",
    "bad_point_id": "the marker's value is not an integer in 0..16777215",
    "unresolved_construct": "the block is in, under or after a construct whose effect on the "
    "pose is not modelled (``construct`` names it): polar coordinates, cycles and MCALL, "
    "subprogram calls, loops and jumps, orientation words other than the convention's, "
    "ORIMKS, another working plane, inch, tool radius compensation, other transformations",
    "value_out_of_range": "a coordinate is not a finite number within +-1e6 (mm or deg)",
}
"""Stable refusal codes of marked NC lines (the per-line report's ``refusal``)."""

VALUE_LIMIT = 1e6
"""|coordinate| bound: 1 km in mm (as robot lengths), and far beyond any angle in deg."""

ConfigurationSource = Literal["programmed", "carried", "unknown"]

# -- what the scanner knows about words, G codes and statements --------------------------------
_FRAME_SET = {"TRANS", "ROT", "SCALE", "MIRROR"}
_FRAME_ADD = {"ATRANS", "AROT", "ASCALE", "AMIRROR", "AROTS", "ROTS", "CROTS"}
_FRAME_OTHER = {"TOFRAME", "TOFRAMEX", "TOFRAMEY", "TOFRAMEZ", "TOROT", "TOROTX", "TOROTY",
                "TOROTZ", "TOROTOF", "PAROT", "PAROTOF", "CYCLE800", "CYCLE996"}  # fmt: skip
_MOTION_KEYWORDS = {"CIP", "CT", "ASPLINE", "BSPLINE", "CSPLINE", "POLY", "OEMIPO1", "OEMIPO2"}
_ORI_GROUP50 = {"ORIEULER", "ORIRPY", "ORIRPY2", "ORIVIRT1", "ORIVIRT2", "ORIAXPOS"}
_OTHER_TRANSFORMS = {"TRANSMIT", "TRACYL", "TRAANG", "TRACON"}
_COMPRESSOR_ON = {"COMPON", "COMPCURV", "COMPCAD", "COMPSURF"}
_LOOP_OPEN = {"FOR": "ENDFOR", "WHILE": "ENDWHILE", "LOOP": "ENDLOOP", "REPEAT": "UNTIL"}
_LOOP_CLOSE = {v: k for k, v in _LOOP_OPEN.items()}
_JUMPS = {"IF", "ELSE", "ENDIF", "GOTO", "GOTOF", "GOTOB", "GOTOC", "GOTOS", "CASE", "REPEATB"}
_CALLS = {"CALL", "PCALL", "EXTCALL", "ISOCALL", "CALLPATH", "SPATH_CALL"}
_END = {"RET", "M17", "M30", "M2"}
_DECLARATIONS = {"DEF", "PROC", "EXTERN", "REDEF", "DEFINE", "MACRO"}
_CYCLE_RE = re.compile(r"^(?:CYCLE\d+|HOLES[12]|POCKET\d*|SLOT[12]|LONGHOLE|E_\w+|F_\w+)$")
_HARMLESS = {
    # preprocessing, messages, alarms, waiting
    "STOPRE", "MSG", "SETAL", "WAITM", "WAITMC", "WAITE", "WAITP", "WAITS", "SBLOF", "SBLON",
    "DISPLOF", "DISPLON", "SAVE", "ACTBLOCNO", "PRLOC", "STOPFIFO", "STARTFIFO", "FIFOCTRL",
    # acceleration, feed and path behaviour (not where a block ends)
    "SOFT", "BRISK", "DRIVE", "SOFTA", "BRISKA", "DRIVEA", "CFC", "CFTCP", "CFIN", "FFWON",
    "FFWOF", "UPATH", "SPATH", "FNORM", "FLIN", "FCUB", "FPRAON", "FPRAOF", "FGROUP",
    "BNAT", "BTAN", "BAUTO", "ENAT", "ETAN", "EAUTO", "COMPOF",
    # orientation interpolation between blocks (not the end orientation), orientation in WCS
    "ORIWKS", "ORIVECT", "ORIAXES", "ORIPLANE", "ORICONCW", "ORICONCCW", "ORICONIO",
    "ORICONTO", "ORICURVE", "ORIPATH", "ORIPATHS", "ORIROTA", "ORIROTR", "ORIROTT", "ORIROTC",
    "ORISON", "ORISOF", "OSOF", "OSC", "OSS", "OSSE", "OSD", "OST",
    # tool radius compensation details (refused anyway while G41/G42 is on)
    "CUT2D", "CUT2DF", "CUT3DC", "CUT3DFS", "CUT3DFF", "CUT3DF", "CUTCONON", "CUTCONOF",
    "CDON", "CDOF", "CDOF2", "DIAMOF",
    # axis container / channel axis exchange, working area limits on/off, lift fast
    "GET", "GETD", "RELEASE", "WALIMON", "WALIMOF", "LFON", "LFOF", "LFTXT", "LFWP", "LFPOS",
    # logic and types appearing outside words
    "TRUE", "FALSE", "AND", "OR", "NOT", "XOR", "B_AND", "B_OR", "B_XOR", "B_NOT", "DIV", "MOD",
    "INT", "REAL", "BOOL", "CHAR", "STRING", "AXIS", "FRAME", "VAR",
    # PTP/CP and the orientation modes are modelled below; listed so they are not calls
    "PTP", "CP", "PTPG0", "ORIMKS", "TRAORI", "SUPA", "MCALL", "TOFFON", "TOFFOF",
    "DIAMON", "DIAM90", "TRAFOOF",
}  # fmt: skip
_HARMLESS |= _FRAME_SET | _FRAME_ADD | _FRAME_OTHER | _MOTION_KEYWORDS | _ORI_GROUP50
_HARMLESS |= _OTHER_TRANSFORMS | _COMPRESSOR_ON | _END | {"TO", "OF", "DEFAULT", "DO"}
# G codes (Programming Manual Fundamentals, G-group list) the scanner knows the effect of;
# any other G code refuses every later marked line (its group and effect are unknown).
_G_MOTION = {0: "G0", 1: "G1", 2: "G2", 3: "G3", 33: "G33", 34: "G34", 35: "G35",
             331: "G331", 332: "G332", 335: "G335", 336: "G336", 63: "G63"}  # fmt: skip
_G_SAR = {140, 141, 142, 143, 147, 148, 247, 248, 347, 348, 340, 341}
_G_HARMLESS = {9, 60, 64, 641, 642, 643, 644, 645, 601, 602, 603, 62, 621, 93, 94, 95, 96,
               97, 931, 942, 952, 961, 962, 971, 972, 973, 450, 451, 460, 461, 462, 290,
               40}  # fmt: skip
_G_NOT_POSITIONS = {4, 25, 26, 74, 75, 110, 111, 112}
_G_KNOWN = (set(_G_MOTION) | _G_SAR | _G_HARMLESS | _G_NOT_POSITIONS
            | {17, 18, 19, 41, 42, 53, 153, 54, 55, 56, 57, 500, 58, 59, 70, 71, 700, 710,
               90, 91, 291} | set(range(505, 600)))  # fmt: skip
_ORIENTATION_WORD = re.compile(r"^(?:[ABC][0-9]?|LEAD|TILT|THETA)$")
_G_SIMPLE = {0, 1, 2, 3, 4, 9, 60, 64, 90, 91, 94, 95}  # nothing to do beyond G90/G91/motion
_CORNER_WORDS = {"RND", "CHF", "CHR"}
_PASSIVE_WORDS = {"N", "F", "S", "M", "T", "D", "H", "R", "I", "J", "K", "P"}
"""Words that do not move the programmed TCP frame: block number, feed, spindle, M and H
functions, R parameters, circle and repetition parameters; T and D select the tool, whose
match with the model's tool is not the parser's to check."""
_EXTRA_AXES = {"U", "V", "W", "Q", "E"}
"""Single-letter axis words of additional axes (a track, a positioner): refused in marked
blocks."""
_FRAME_SET_ADD = _FRAME_SET | _FRAME_ADD
_FRAME_VAR = re.compile("FR|TRANS|ROT")  # $P_UIFR, $P_PFRAME, $P_BFRAME, $P_TRANS...


@dataclass(frozen=True)
class Construct:
    """A construct that decides a marked line's refusal: ``name`` as the program writes it
    (``G111``, ``MCALL CYCLE81``, ``FOR``, ``A3``), ``detail`` in words, ``line_no`` where it
    is."""

    name: str
    detail: str
    line_no: int
    code: str = "unresolved_construct"
    """The refusal a marked line gets for it."""

    @property
    def text(self) -> str:
        return f"{self.detail} (line {self.line_no})"


@dataclass
class _Modal:
    """What the NC keeps between blocks (the part of it that decides a pose)."""

    absolute: bool = True
    motion: str = "G1"
    motion_known: bool = False
    last: dict[str, float | None] = field(default_factory=dict)
    why: dict[str, Construct] = field(default_factory=dict)
    """coordinate word -> the construct after which its modal value is no longer known."""
    settable: str | None = None
    settable_ref: str | None = None
    programmable_frame: str | None = None
    framed_moves: bool = False
    """A coordinate was programmed under the programmable frame (in its coordinates)."""
    frame_var: str | None = None
    trafo_off: bool = False
    ori_mode: str | None = None
    # modal conditions under which a marked line is refused (key -> what set it)
    blocking: dict[str, Construct] = field(default_factory=dict)
    nonlinear: Construct | None = None
    loops: list[tuple[str, int, tuple]] = field(default_factory=list)
    mcall: Construct | None = None
    # configuration (840D STAT/TU, group 49 PTP/CP/PTPG0)
    ptp_mode: str = "CP"
    stat: int | None = None
    config_status: int | None = None


@dataclass(frozen=True)
class Step:
    """One block as the scanner saw it. ``coords``: its coordinate words when they are TCP
    positions ({} for frame, dwell, pole and reference-point blocks); ``modal``: the state
    that applies to the block (kept for marked lines only); ``issues``: frame reasons;
    ``constructs``: why a marked block must be refused (``unresolved_construct``);
    ``status``/``turn``/``configuration_source``: the block's 840D configuration."""

    line: Line
    coords: dict[str, Word]
    absolute: bool
    modal: _Modal | None
    issues: tuple[str, ...] = ()
    constructs: tuple[Construct, ...] = ()
    status: int | None = None
    turn: int | None = None
    configuration_source: ConfigurationSource = "unknown"


def parse_config_value(word: Word) -> int | None:
    """STAT/TU value: ``'B010'`` (binary), ``'H1F'`` (hex) or a decimal integer; None for an
    expression or anything above 31 bits."""
    t = word.value_text.strip(" \t")
    m = re.fullmatch(r"'([BH])([0-9A-Fa-f]{1,32})'", t)
    if m:
        base = 2 if m.group(1) == "B" else 16
        try:
            v = int(m.group(2), base)
        except ValueError:  # 'B012'
            return None
    elif re.fullmatch(r"[0-9]{1,10}", t):
        v = int(t)
    else:
        return None
    return v if v < 2**31 else None


def _state_key(st: _Modal) -> tuple:
    """The modal state apart from positions, the configuration and control flow: what a loop
    must leave as it found it (G0 and G1 count as one: both are linear)."""
    motion = "linear" if st.motion in ("G0", "G1") else st.motion
    return (
        st.absolute, motion, st.settable, st.programmable_frame, st.frame_var, st.trafo_off,
        st.ori_mode, tuple(sorted(st.blocking)), st.mcall, st.ptp_mode, st.stat,
    )  # fmt: skip


@dataclass
class _BlockNotes:
    """What one block does beyond its coordinates (filled by the Scanner's helpers)."""

    here: list[Construct] = field(default_factory=list)
    """Constructs in this very block: a marked block with one is refused."""
    after: list[tuple[Construct, str]] = field(default_factory=list)
    """Invalidations after the block: (why, ``xyz`` | ``abc`` | ``all``); ``all`` also
    forgets the configuration."""
    closed: list[str] = field(default_factory=list)
    mcall_here: bool = False
    turn: int | None = None
    extra_axes: list[str] = field(default_factory=list)


class Scanner:
    """Walks a program block by block (:meth:`feed`), keeping the modal state.

    ``plane``: the working plane the settings configure (G17 by default): blocks in another
    plane are refused (the tool axis of G18/G19 is Y/X, not Z)."""

    def __init__(self, convention: AngleConvention, *, plane: str = "G17") -> None:
        if plane not in ("G17", "G18", "G19"):
            raise ValueError(f"working plane must be G17, G18 or G19, got {plane!r}")
        self.convention = convention
        self.words6 = convention.words
        self.plane = plane
        self.st = _Modal(last=dict.fromkeys(self.words6))

    def _invalidate(self, words: Sequence[str], why: Construct) -> None:
        for k in words:
            self.st.last[k] = None
            self.st.why[k] = why

    def feed(self, line: Line, *, keep_modal: bool | None = None) -> Step:  # noqa: C901
        """The block's :class:`Step`; then the state after the block. ``keep_modal``: keep a
        copy of the state for this block (default: when it is marked)."""
        st = self.st
        words6 = self.words6
        n = line.line_no
        stmts = line.statements
        declaration = bool(stmts) and stmts[0].name in _DECLARATIONS

        # one pass over the words: coordinates, G codes, and the few others that matter
        coords: dict[str, Word] = {}
        g: set[int] = set()
        odd_g: Word | None = None
        others: list[Word] = []
        if not declaration:
            for w in line.words:
                a = w.address
                if a in words6:
                    coords[a] = w  # the last one wins, as on the NC
                elif a == "G":
                    code = _g_code(w)
                    if code >= 0:
                        g.add(code)
                    elif odd_g is None:
                        odd_g = w
                elif a in _PASSIVE_WORDS or (a[0] in "HR" and a[1:].isdigit()):
                    continue
                else:
                    others.append(w)
        notes = _BlockNotes()
        kw: frozenset[str] = frozenset()
        if stmts and not declaration:
            kw = line.keywords
            self._statements(n, stmts, notes)
        if g or odd_g is not None:
            self._g_codes(n, g, odd_g, notes)
        if kw:
            self._keywords(n, kw, stmts)
        if others:
            self._other_words(n, others, notes)
        frame_line = self._frames(line, kw, g) if (kw or g) else False
        not_positions = frame_line or bool(g & _G_NOT_POSITIONS) or declaration
        suppress = bool(g & {53, 153}) or "SUPA" in kw
        moves = bool(coords) and not not_positions

        # -- configuration (STAT modal, TU blockwise; PTP blocks set it, CP blocks carry it) --
        status: int | None = st.config_status
        turn: int | None = None
        source: ConfigurationSource = "carried" if status is not None else "unknown"
        ptp = st.ptp_mode == "PTP" or (st.ptp_mode == "PTPG0" and st.motion == "G0")
        if moves and not st.trafo_off and ptp:
            status, turn = st.stat, notes.turn
            source = "programmed" if status is not None else "unknown"

        # -- what refuses a marked block ---------------------------------------------------
        issues: list[str] = []
        if st.programmable_frame:
            issues.append(f"programmable frame {st.programmable_frame} active")
        if st.frame_var:
            issues.append(f"frame variable {st.frame_var} assigned")
        if st.settable_ref is not None and st.settable != st.settable_ref:
            issues.append(f"settable frame {st.settable} active, base_T_wcs is {st.settable_ref}")
        if suppress:
            issues.append("frames suppressed in this block (G53/G153/SUPA)")
        constructs: list[Construct] = []
        if st.loops:
            kind, start, _ = st.loops[-1]
            constructs.append(Construct(kind, f"inside the {kind} loop", start))
        if st.nonlinear is not None:
            constructs.append(st.nonlinear)
        constructs += notes.here
        if st.mcall is not None and not notes.mcall_here:
            constructs.append(replace(st.mcall, detail=st.mcall.detail + " active"))
        if st.blocking:
            constructs += st.blocking.values()
        for a in notes.extra_axes:
            constructs.append(Construct(a, f"{a}, an axis word robopcs does not model", n))

        keep = line.mark is not None if keep_modal is None else keep_modal
        snapshot = None
        if keep:
            snapshot = replace(st, last=dict(st.last), why=dict(st.why), blocking={}, loops=[])
        step = Step(
            line, coords if moves else {}, st.absolute, snapshot, tuple(issues),
            tuple(constructs), status, turn, source,
        )  # fmt: skip

        # -- the state after the block -------------------------------------------------------
        if moves and not st.trafo_off:
            st.config_status = status
        if not_positions:
            if g & {74, 75}:
                what = f"G{min(g & {74, 75})}"
                notes.after.append(
                    (Construct(what, f"{what} reference/fixed point approach", n), "all")
                )
        elif st.trafo_off and coords:
            why = Construct("TRAFOOF", "machine-axis motion under TRAFOOF", n)
            notes.after.append((why, "all"))
        else:
            last, whys = st.last, st.why
            for k, w in coords.items():
                if suppress or w.kind == "expr":
                    last[k] = None
                    whys.pop(k, None)
                elif w.kind == "AC" or (w.kind == "plain" and st.absolute):
                    last[k] = w.value
                    if whys:
                        whys.pop(k, None)
                else:  # IC() or plain in G91
                    prev = last[k]
                    last[k] = None if prev is None else prev + float(w.value or 0.0)
            if coords and st.programmable_frame is not None:
                st.framed_moves = True
        if st.mcall is not None and moves and not notes.mcall_here:
            notes.after.append((st.mcall, "all"))  # the cycle ran at this position
        for why, scope in notes.after:
            self._invalidate(words6[:3] if scope == "xyz" else words6[3:], why)
            if scope == "all":
                self._invalidate(words6[:3], why)
                st.config_status = None
                st.stat = None  # a subprogram may have programmed another STAT
        if notes.closed:
            self._close_loops(n, notes.closed)
        return step

    # -- the parts of a block ----------------------------------------------------------------
    def _statements(self, n: int, stmts: Sequence[Statement], notes: _BlockNotes) -> None:
        """Control flow (loops, jumps, labels), calls, cycles and MCALL."""
        st = self.st
        names = [s.name for s in stmts if s.kind in ("bare", "call")]
        opened = [k for k in names if k in _LOOP_OPEN]
        closed = [k for k in names if k in _LOOP_CLOSE]
        jumps = [k for k in names if k in _JUMPS]
        if "REPEAT" in opened and sum(s.kind == "bare" for s in stmts) > 1:
            jumps.append("REPEAT")  # REPEAT <label> [<label>] P=n: a section repetition
            opened.remove("REPEAT")
        label = next((s.name for s in stmts if s.kind == "label"), None)
        if label is not None and st.nonlinear is None:
            st.nonlinear = Construct(f"{label}:", f"label {label}, a jump target", n)
        if jumps and st.nonlinear is None:
            st.nonlinear = Construct(jumps[0], f"{jumps[0]}: control flow is not linear", n)
        for k in opened:
            st.loops.append((k, n, _state_key(st)))
        notes.closed = closed
        if jumps or opened or closed:
            return  # the other names there are conditions, loop variables and labels
        calls: list[str] = []
        skip_next = False
        for i, k in enumerate(names):
            if skip_next:
                skip_next = False
            elif k == "MCALL":
                target = names[i + 1] if i + 1 < len(names) else None
                st.mcall = (
                    Construct(f"MCALL {target}", f"modal call MCALL {target}", n)
                    if target
                    else None
                )
                notes.mcall_here = True
                notes.here.append(Construct("MCALL", "MCALL", n))
                skip_next = True
            elif k in _CALLS:
                calls.append(k)
                skip_next = True  # CALL "name" / PCALL name: the name is no statement
            elif k not in _HARMLESS and not k.startswith("$"):
                calls.append(k)
        for k in calls:
            if _CYCLE_RE.match(k):
                what = f"cycle {k}"
            else:
                what = f"subprogram call {k} (or a command robopcs does not model)"
            why = Construct(k, what, n)
            notes.here.append(why)
            notes.after.append((why, "all"))

    def _g_codes(self, n: int, g: set[int], odd_g: Word | None, notes: _BlockNotes) -> None:  # noqa: C901
        """Modal G codes (they apply to the block they are in)."""
        st = self.st
        if 90 in g:
            st.absolute = True
        if 91 in g:
            st.absolute = False
        for code in g & _G_MOTION.keys():
            st.motion, st.motion_known = _G_MOTION[code], True
        if odd_g is None and g <= _G_SIMPLE:
            return
        blocking = st.blocking
        if g & _G_SAR:
            what = f"G{min(g & _G_SAR)}"
            notes.here.append(Construct(what, f"smooth approach {what}", n))
            notes.after.append((Construct(what, f"smooth approach {what}", n), "all"))
        pole = g & {110, 111, 112}
        if pole:
            what = f"G{min(pole)}"
            why = Construct(what, f"polar pole {what}", n)
            notes.here.append(why)
            notes.after.append((why, "xyz"))
        for p in (17, 18, 19):
            if p in g:
                if f"G{p}" == self.plane:
                    blocking.pop("plane", None)
                else:
                    blocking["plane"] = Construct(
                        f"G{p}", f"G{p}: working plane is not the configured {self.plane}", n,
                    )  # fmt: skip
        if g & {70, 700}:
            blocking["units"] = Construct(
                f"G{min(g & {70, 700})}", f"inch G{min(g & {70, 700})}", n
            )
        if g & {71, 710}:
            blocking.pop("units", None)
        if g & {41, 42}:
            what = f"G{min(g & {41, 42})}"
            blocking["trc"] = Construct(what, f"tool radius compensation {what}", n)
        if 40 in g:
            blocking.pop("trc", None)
        if 291 in g:
            blocking["iso"] = Construct("G291", "ISO dialect G291", n)
        if 290 in g:
            blocking.pop("iso", None)
        unknown = sorted(g - _G_KNOWN)
        if (unknown or odd_g is not None) and "unknown_g" not in blocking:
            what = f"G{unknown[0]}" if unknown or odd_g is None else f"G{odd_g.value_text[:20]}"
            blocking["unknown_g"] = Construct(what, f"{what}, a G code robopcs does not model", n)

    def _keywords(self, n: int, kw: frozenset[str], stmts: Sequence[Statement]) -> None:  # noqa: C901
        """Modal keywords: motion, orientation, transformations, PTP/CP, tool data."""
        st = self.st
        blocking = st.blocking
        for k in kw & _MOTION_KEYWORDS:
            st.motion, st.motion_known = k, True
        for k in sorted(kw & _ORI_GROUP50):
            if k != (st.ori_mode or self.convention.mode):  # the angles mean something else now
                self._invalidate(self.words6[3:], Construct(k, f"orientation mode {k}", n))
            st.ori_mode = k
        if "ORIMKS" in kw:
            blocking["orimks"] = Construct(
                "ORIMKS", "ORIMKS: orientation in machine coordinates", n
            )
        if "ORIWKS" in kw:
            blocking.pop("orimks", None)
        for k in sorted(kw & _COMPRESSOR_ON):
            blocking["compressor"] = Construct(k, f"{k}: the compressor moves block end points", n)
        if "COMPOF" in kw:
            blocking.pop("compressor", None)
        if "TOFFON" in kw:
            blocking["toff"] = Construct("TOFFON", "tool offset TOFFON", n)
        if "TOFFOF" in kw:
            blocking.pop("toff", None)
        if kw & {"DIAMON", "DIAM90"}:
            blocking["diam"] = Construct("DIAMON", "diameter programming", n)
        if "DIAMOF" in kw:
            blocking.pop("diam", None)
        for s in stmts:
            if s.kind == "assign" and s.name.startswith("$TC_"):
                blocking.setdefault("tool_data", Construct(s.name, f"tool data {s.name}=", n))
        if "TRAFOOF" in kw:
            st.trafo_off = True
            blocking.pop("trafo", None)
        if any(k.startswith("TRAORI") for k in kw):
            st.trafo_off = False
            blocking.pop("trafo", None)
            st.config_status = None  # the axes' positions decide it at selection
        for k in sorted(kw & _OTHER_TRANSFORMS):
            st.trafo_off = False
            blocking["trafo"] = Construct(k, f"transformation {k} (not TRAORI)", n)
        for k in ("PTPG0", "PTP", "CP"):
            if k in kw:
                st.ptp_mode = k

    def _other_words(self, n: int, others: Sequence[Word], notes: _BlockNotes) -> None:
        """STAT/TU, polar AP/RP, orientation words, corners, calls by L, offsets, axes."""
        st = self.st
        words6 = self.words6
        polar: list[str] = []
        ori: list[str] = []
        for w in others:
            a = w.address
            if a == "STAT":
                st.stat = parse_config_value(w)
            elif a == "TU":
                notes.turn = parse_config_value(w)
            elif a in ("AP", "RP"):
                polar.append(a)
            elif a == "L":
                why = Construct(f"L{w.value_text[:20]}", f"subprogram call L{w.value_text[:20]}", n)
                notes.here.append(why)
                notes.after.append((why, "all"))
            elif a in _CORNER_WORDS:
                notes.here.append(Construct(
                    a, f"{a}: the corner is rounded or chamfered, the block end is not reached", n,
                ))  # fmt: skip
            elif a in ("DL", "RNDM"):
                key = a.lower()
                if w.kind == "plain" and w.value == 0:
                    st.blocking.pop(key, None)
                else:
                    st.blocking[key] = Construct(a, f"{a}={w.value_text[:20]}", n)
            elif _ORIENTATION_WORD.match(a):
                ori.append(a)
            elif a in _EXTRA_AXES:
                notes.extra_axes.append(a)
        if polar:
            what = "/".join(dict.fromkeys(polar))
            why = Construct(what, f"polar coordinates {what}", n)
            notes.here.append(why)
            notes.after.append((why, "xyz"))
        if ori:
            what = "/".join(dict.fromkeys(ori))
            why = Construct(
                what, f"orientation words {what} (not the convention's "
                f"{' '.join(words6[3:])})", n,
            )  # fmt: skip
            notes.here.append(why)
            notes.after.append((why, "abc"))

    def _frames(self, line: Line, kw: frozenset[str], g: set[int]) -> bool:
        """Settable and programmable frames and frame variables; True for a frame block
        (whose axis words are frame values, not positions)."""
        st = self.st
        before = st.programmable_frame
        settable = [x for x in g if x == 500 or 54 <= x <= 57 or 505 <= x <= 599]
        if settable:
            new = f"G{settable[-1]}"
            if st.settable_ref is None:
                st.settable_ref = new
            if new != st.settable:
                for k in self.words6:  # same place, other coordinates: never programmed in these
                    st.last[k] = None
                    st.why.pop(k, None)
            st.settable = new
        frame_kw = kw & _FRAME_SET_ADD
        frame_line = bool(frame_kw) or bool(kw & _FRAME_OTHER) or bool(g & {58, 59})
        if frame_kw:
            args = [w for w in line.words if w.address != "N"]
            if not args and not (frame_kw & _FRAME_ADD):
                st.programmable_frame = None  # TRANS/ROT/SCALE/MIRROR alone: frame deleted
            else:
                st.programmable_frame = "/".join(sorted(frame_kw))
        if kw & _FRAME_OTHER:
            st.programmable_frame = "/".join(sorted(kw & _FRAME_OTHER))
        if g & {58, 59}:
            st.programmable_frame = f"G{min(g & {58, 59})}"
        for s in line.statements:
            name = s.name
            if s.kind == "assign" and name.startswith("$P_") and _FRAME_VAR.search(name):
                st.frame_var = name
        if st.programmable_frame != before and st.framed_moves:
            # values programmed in the old frame's coordinates mean other places now
            why = Construct(
                before or "frame", f"moves under the programmable frame {before}",
                line.line_no, "frame_not_modelled",
            )  # fmt: skip
            self._invalidate(self.words6, why)
            st.framed_moves = False
        return frame_line

    def _close_loops(self, n: int, closed: Sequence[str]) -> None:
        st = self.st
        for k in closed:
            if not st.loops or _LOOP_CLOSE[k] != st.loops[-1][0]:
                if st.nonlinear is None:
                    st.nonlinear = Construct(k, f"{k} without its loop", n)
                continue
            kind, start, key = st.loops.pop()
            loop = Construct(kind, f"the {kind} loop", start)
            if key != _state_key(st) and st.nonlinear is None:
                # the state after the loop depends on how often it ran
                st.nonlinear = replace(
                    loop, detail=f"the {kind} loop, which changes the modal state"
                )
            self._invalidate(self.words6, loop)
            st.config_status = None

    def steps(self, program: Program, *, deadline: float | None = None) -> Iterator[Step]:
        for line in program.lines:
            if line.line_no % _CHECK_EVERY == 0:
                check_deadline(deadline, f"modal scan, line {line.line_no}")
            yield self.feed(line)


# -- resolution ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class MarkedPoint:
    """A marked line resolved to its full pose, or refused (``pose_kuka`` None, ``refusal`` set).

    ``pose_nc``: the six NC values the block means ([X, Y, Z] WCS mm, three angles deg, the
    angle convention's order). ``pose_kuka``: the same TCP frame as a KUKA pose in the robot
    base frame (through ``base_T_wcs`` and the tool-axis change).

    ``status``/``turn``: the 840D configuration (STAT/TU bits) the robot is in at this block,
    None where the program does not say; ``configuration_source``: ``programmed`` (a PTP
    block, STAT from this or an earlier block, TU from this block), ``carried`` (a CP block
    keeps the STAT of the block before; its turn is None) or ``unknown`` (no STAT known).
    ``construct``: what an ``unresolved_construct`` refusal is about (``G111``, ``FOR``...).
    """

    line_no: int
    point_id: int | None
    block_number: int | None
    pose_kuka: NDArray[np.float64] | None
    pose_nc: NDArray[np.float64] | None
    mode: str
    incremental: tuple[bool, ...]
    programmed: tuple[bool, ...]
    """Which of the six words the block itself programs (the rest are modal)."""
    refusal: str | None = None
    detail: str = ""
    construct: str | None = None
    status: int | None = None
    turn: int | None = None
    configuration_source: ConfigurationSource = "unknown"


class _Configuration(TypedDict):
    """The configuration fields of :class:`MarkedPoint` (refused or not)."""

    status: int | None
    turn: int | None
    configuration_source: ConfigurationSource


def resolve(step: Step, convention: AngleConvention, base_T_wcs: ArrayLike | None) -> MarkedPoint:  # noqa: C901
    """The marked block of ``step`` resolved (or refused) through its modal state."""
    line, st, coords = step.line, step.modal, step.coords
    assert st is not None and line.mark is not None
    words6 = convention.words
    mode = st.ori_mode or convention.mode
    mark = line.mark
    programmed = tuple(k in coords for k in words6)
    incremental = tuple(
        k in coords and (coords[k].kind == "IC" or (coords[k].kind == "plain" and not st.absolute))
        for k in words6
    )
    config: _Configuration = {
        "status": step.status,
        "turn": step.turn,
        "configuration_source": step.configuration_source,
    }

    def refuse(code: str, detail: str, construct: str | None = None) -> MarkedPoint:
        return MarkedPoint(
            line.line_no, mark.point_id, line.block_number, None, None, mode, incremental,
            programmed, code, detail, construct, **config,
        )  # fmt: skip

    if mark.point_id is None:
        return refuse("bad_point_id", f"marker {mark.detail} is not an integer in 0..16777215")
    if step.constructs:
        first = step.constructs[0]
        more = "" if len(step.constructs) == 1 else f" (and {len(step.constructs) - 1} more)"
        return refuse(first.code, first.text + more, first.name)
    if step.issues:
        return refuse("frame_not_modelled", "; ".join(step.issues))
    if st.trafo_off:
        return refuse("transformation_off", NC_REFUSALS["transformation_off"])
    if mode not in ORIENTATION_MODES:
        return refuse("orientation_mode", f"{mode} active")
    if not coords:
        return refuse("no_position", NC_REFUSALS["no_position"])
    if st.motion_known and st.motion not in ("G0", "G1"):
        return refuse("not_linear", f"{st.motion} active")
    expr = [k for k, w in coords.items() if w.kind == "expr"]
    if expr:
        shown = ", ".join(f"{k}={coords[k].value_text[:40]}" for k in expr)
        return refuse("unresolved_expression", shown + " (kept as written)")
    ang_inc = [k for k, inc in zip(words6, incremental, strict=True) if inc and k in words6[3:]]
    if ang_inc:
        return refuse("incremental_orientation", f"{', '.join(ang_inc)} incremental")
    values = []
    for k, inc in zip(words6, incremental, strict=True):
        prev = st.last[k]
        if k not in coords or inc:
            if prev is None:
                why = st.why.get(k)
                if why is not None:
                    return refuse(
                        why.code,
                        f"{k} is not known after {why.text}; program {k} absolute here",
                        why.name,
                    )
                if k not in coords:
                    return refuse("unknown_coordinate", f"{k} not programmed before this line")
                return refuse("incremental_unknown", f"{k} incremental, no absolute value before")
            values.append(prev + (float(coords[k].value or 0.0) if inc else 0.0))
        else:
            v = coords[k].value
            assert v is not None  # expressions are refused above
            values.append(float(v))
    bad = [k for k, v in zip(words6, values, strict=True) if not math.isfinite(v)]
    bad += [k for k, v in zip(words6, values, strict=True) if k not in bad and abs(v) > VALUE_LIMIT]
    if bad:
        return refuse("value_out_of_range", f"{', '.join(bad)} beyond +-{VALUE_LIMIT:g}")
    pose_nc = np.asarray(values, dtype=float)
    conv = (
        convention if mode == convention.mode else replace(convention, mode=orientation_mode(mode))
    )
    pose_kuka = nc_to_kuka_pose(pose_nc, conv, base_T_wcs)
    return MarkedPoint(
        line.line_no, mark.point_id, line.block_number, pose_kuka, pose_nc, mode, incremental,
        programmed, **config,
    )  # fmt: skip


def marked_points(
    program: Program,
    convention: AngleConvention = DEFAULT_CONVENTION,
    base_T_wcs: ArrayLike | None = None,
    *,
    plane: str = "G17",
    deadline: float | None = None,
) -> list[MarkedPoint]:
    """Every marked line, resolved through the modal state to a KUKA pose in the robot base
    frame (``base_T_wcs`` maps the program's WCS, i.e. its settable frame, to {B}; identity
    if None) or refused with a code of :data:`NC_REFUSALS`. ``plane``: the configured working
    plane; ``deadline``: ``time.monotonic()`` seconds (raises NcBudgetError)."""
    out = []
    for step in Scanner(convention, plane=plane).steps(program, deadline=deadline):
        if step.line.mark is not None:
            out.append(resolve(step, convention, base_T_wcs))
    return out
