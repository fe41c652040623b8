"""Rewriting marked blocks with compensated poses; every other byte of the program is kept."""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import TypedDict

import numpy as np
from numpy.typing import ArrayLike, NDArray

from app.kinematics.poses import geodesic_angle_deg, pose_to_matrix
from app.pcs.angles import DEFAULT_CONVENTION, AngleConvention, kuka_pose_to_nc, orientation_mode
from app.pcs.nc.parser import Line, Program, Word
from app.pcs.nc.state import ConfigurationSource, MarkedPoint, Scanner, Step, resolve


@dataclass(frozen=True)
class LineReport:
    """What happened to one marked line. ``status``: ``rewritten``, ``refused`` (by this module
    or because the result is a refusal) or ``no_result`` (nothing given for it).

    ``correction_mm`` = |p_result - p_desired| in the base frame, ``rotation_deg`` the
    geodesic angle between the desired and the result orientation. ``construct``: what an
    ``unresolved_construct`` refusal is about; ``configuration``: the block's 840D
    configuration (``status``/``turn`` STAT/TU bits or None, ``source``), as in
    :class:`app.pcs.nc.MarkedPoint`.
    """

    line_no: int
    point_id: int | None
    status: str
    refusal: str | None
    detail: str
    pose_kuka: NDArray[np.float64] | None
    result_kuka: NDArray[np.float64] | None
    nc_before: NDArray[np.float64] | None
    nc_after: NDArray[np.float64] | None
    correction_mm: float | None = None
    rotation_deg: float | None = None
    warnings: tuple[str, ...] = ()
    construct: str | None = None
    configuration: dict[str, int | ConfigurationSource | None] | None = None


class _ReportCommon(TypedDict):
    """The :class:`LineReport` fields every outcome of a marked line shares."""

    line_no: int
    point_id: int | None
    pose_kuka: NDArray[np.float64] | None
    nc_before: NDArray[np.float64] | None
    construct: str | None
    configuration: dict[str, int | ConfigurationSource | None] | None


@dataclass(frozen=True)
class RewriteResult:
    text: str
    lines: tuple[LineReport, ...]

    @property
    def rewritten(self) -> int:
        return sum(r.status == "rewritten" for r in self.lines)

    @property
    def refused(self) -> int:
        return sum(r.status == "refused" for r in self.lines)


def format_number(value: float, decimals: int) -> str:
    """Fixed-point text at the controller's precision; never ``-0.000``."""
    s = f"{value:.{decimals}f}"
    if s.lstrip("-").strip("0.") == "":
        s = s.lstrip("-")
    return s


def _word_text(addr: str, value: str, *, eq: bool, absolute_override: bool) -> str:
    if absolute_override:
        return f"{addr}=AC({value})"
    return f"{addr}={value}" if eq else f"{addr}{value}"


def _rewrite_line(
    line: Line,
    coords: dict[str, Word],
    words6: Sequence[str],
    nc_after: NDArray[np.float64],
    incremental_block: bool,
    decimals: int,
    angle_decimals: int,
) -> str:
    text = line.text
    style_eq = any(w.has_eq for w in coords.values()) or not coords
    edits: list[tuple[int, int, str]] = []
    for i, k in enumerate(words6):
        if k not in coords:
            continue
        w = coords[k]
        val = format_number(nc_after[i], decimals if i < 3 else angle_decimals)
        abs_override = w.kind == "IC" or (w.kind == "plain" and incremental_block)
        if w.kind == "AC":
            new = f"{text[w.start : w.value_start]}AC({val})"
        elif abs_override:
            new = _word_text(k, val, eq=True, absolute_override=True)
        else:
            new = text[w.start : w.value_start] + val
        edits.append((w.start, w.end, new))
    missing = [i for i, k in enumerate(words6) if k not in coords]
    if missing:
        parts = []
        for i in missing:
            k = words6[i]
            val = format_number(nc_after[i], decimals if i < 3 else angle_decimals)
            eq = style_eq or k[-1].isdigit()
            parts.append(_word_text(k, val, eq=eq, absolute_override=incremental_block))
        at = max(w.end for w in coords.values())
        tail = "" if at >= line.code_end or text[at] in " \t" else " "  # compact blocks
        edits.append((at, at, " " + " ".join(parts) + tail))
    out = text
    for s, e, new in sorted(edits, key=lambda t: (t[0], t[1]), reverse=True):
        out = out[:s] + new + out[e:]
    return out


def rewrite_program(
    program: Program,
    results: Mapping[int, ArrayLike | None],
    convention: AngleConvention = DEFAULT_CONVENTION,
    *,
    base_T_wcs: ArrayLike | None = None,
    decimals: int = 3,
    angle_decimals: int | None = None,
    refusals: Mapping[int, tuple[str, str]] | None = None,
    plane: str = "G17",
    deadline: float | None = None,
    points: Iterable[MarkedPoint] | None = None,
) -> RewriteResult:
    """Rewrite the marked lines with the compensated KUKA poses ``results[line_no]`` (base
    frame, mm / deg). A marked line keeps its text when it is refused here, when
    ``refusals[line_no] = (code, detail)`` says the compensation refused it, or when no result
    is given. Angles keep the programmed branch (nearest to the block's NC angles).

    Modal carry-over: a later block that omits a word, or programs it incrementally, moves
    from the compensated position (the NC's programmed position is now the rewritten one);
    the incremental case is reported as a warning on the rewritten line.

    ``points``: the :func:`marked_points` of this program with the same convention,
    ``base_T_wcs`` and ``plane``, when the caller has them (saves resolving every marked line
    a second time); ``deadline``: ``time.monotonic()`` seconds (raises NcBudgetError).
    """
    known = {mp.line_no: mp for mp in points} if points is not None else {}
    ad = decimals if angle_decimals is None else angle_decimals
    refusals = refusals or {}
    words6 = convention.words
    reports: list[LineReport] = []
    report_at: dict[int, int] = {}  # line_no -> index in reports
    new_text: list[str] = []
    rewritten_axes: dict[str, int] = {}  # axis word -> line_no of the last rewrite moving it
    for step in Scanner(convention, plane=plane).steps(program, deadline=deadline):
        line = step.line
        text = line.text
        rewritten = False
        if line.mark is not None:
            mp = known.get(line.line_no) or resolve(step, convention, base_T_wcs)
            report, text = _rewrite_marked(step, mp, convention, base_T_wcs, results, refusals,
                                           decimals, ad)  # fmt: skip
            rewritten = report.status == "rewritten"
            report_at[line.line_no] = len(reports)
            reports.append(report)
        if not rewritten:
            if rewritten_axes:
                for k, w in step.coords.items():
                    if k not in rewritten_axes:
                        continue
                    if w.kind == "IC" or (w.kind == "plain" and not step.absolute):
                        i = report_at[rewritten_axes[k]]
                        msg = (
                            f"line {line.line_no}: {k} incremental after this rewrite, it moves "
                            "relative to the compensated position"
                        )
                        reports[i] = replace(reports[i], warnings=(*reports[i].warnings, msg))
                    del rewritten_axes[k]  # an absolute or incremental word: reported once
        else:
            for k in words6:
                rewritten_axes[k] = line.line_no
        new_text.append(text + line.eol)
    return RewriteResult(text="".join(new_text), lines=tuple(reports))


def _rewrite_marked(
    step: Step,
    mp: MarkedPoint,
    convention: AngleConvention,
    base_T_wcs: ArrayLike | None,
    results: Mapping[int, ArrayLike | None],
    refusals: Mapping[int, tuple[str, str]],
    decimals: int,
    angle_decimals: int,
) -> tuple[LineReport, str]:
    line = step.line
    common: _ReportCommon = {
        "line_no": line.line_no,
        "point_id": mp.point_id,
        "pose_kuka": mp.pose_kuka,
        "nc_before": mp.pose_nc,
        "construct": mp.construct,
        "configuration": {
            "status": mp.status,
            "turn": mp.turn,
            "source": mp.configuration_source,
        },
    }
    warnings: tuple[str, ...] = ()
    if len(line.h_functions) > 3:  # at most 3 H functions per block on the 840D
        warnings = (f"{len(line.h_functions)} H functions in one block (840D: 3)",)

    def kept(status: str, refusal: str | None, detail: str) -> tuple[LineReport, str]:
        """The line as written, with its report (refused or no result)."""
        rep = LineReport(
            **common,
            status=status,
            refusal=refusal,
            detail=detail,
            result_kuka=None,
            nc_after=None,
            warnings=warnings,
        )
        return rep, line.text

    if mp.refusal is not None:
        return kept("refused", mp.refusal, mp.detail)
    if line.line_no in refusals:
        code, detail = refusals[line.line_no]
        return kept("refused", code, detail)
    res = results.get(line.line_no)
    if res is None:
        return kept("no_result", None, "")
    rk = np.asarray(res, dtype=float)
    if rk.shape != (6,) or not np.all(np.isfinite(rk)):
        raise ValueError(f"result for line {line.line_no} must be 6 finite values, got {res!r}")
    assert mp.pose_nc is not None and mp.pose_kuka is not None
    conv = (
        convention
        if mp.mode == convention.mode
        else replace(convention, mode=orientation_mode(mp.mode))
    )
    nc_after = kuka_pose_to_nc(rk, conv, base_T_wcs, ref_angles_deg=mp.pose_nc[3:])
    text = _rewrite_line(
        line, step.coords, convention.words, nc_after, not step.absolute, decimals, angle_decimals
    )
    rep = LineReport(
        **common,
        warnings=warnings,
        status="rewritten",
        refusal=None,
        detail="",
        result_kuka=rk,
        nc_after=nc_after,
        correction_mm=float(np.linalg.norm(rk[:3] - mp.pose_kuka[:3])),
        rotation_deg=float(geodesic_angle_deg(pose_to_matrix(mp.pose_kuka), pose_to_matrix(rk))),
    )
    return rep, text


def rewrite(
    program: Program,
    results: Mapping[int, ArrayLike | None],
    convention: AngleConvention = DEFAULT_CONVENTION,
    decimals: int = 3,
    *,
    base_T_wcs: ArrayLike | None = None,
) -> str:
    """Text of :func:`rewrite_program` (see there)."""
    return rewrite_program(
        program, results, convention, base_T_wcs=base_T_wcs, decimals=decimals
    ).text
