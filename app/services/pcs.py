"""The 840D sl side: the R-parameter exchange and the compensation of marked NC programs, on
top of :mod:`app.pcs` (pure codecs and parser). The compensation engine
(:mod:`app.services.engine`) calls these with two callbacks, ``prepared()`` (the model's
preparation, or the refusal that becomes the block's code) and ``answer(prep, pose, hint)``
(the engine's answer), so every 840D answer goes through the engine's guards.

Frames: the NC speaks X/Y/Z in the program's workpiece frame (WCS, mm) and three angle words
(deg) under the robot's ``angle_convention``; robopcs compensates KUKA poses in the robot base
frame. ``base_T_wcs`` (per robot, or per program request) maps the WCS to the base frame; the
answer is mapped back with the angle branch of the request (docs/design.md, "Workpiece frames").

Exchange policy (the NC must always get something it can branch on): whatever the block
holds (a bad handshake, NaN, a missing slot, a string, an unknown key) the answer is the R
values to write back, with a negative code in R[B+0] and R[B+15]; a refusal of the
compensation is the same with the refusal's code (-1..-14), and any failure of robopcs itself
is -99. The block is layout version 2 (:mod:`app.pcs.rparams`): the request's STAT/TU and
axis values choose the configuration, the answer carries the configuration it was solved in
and echoes the request's epoch and sequence; a reported active frame or D number that does
not match the settings is refused (:mod:`app.pcs.conventions`). Only a request the HMI
cannot have built from an NC block (wrong credentials, an unknown robot, a body that is not
``{"r": map or list}``) is an HTTP error. Every exchange, answered or not, goes to the audit
log with the reason in words.

Settings live in :mod:`app.services.pcs_settings`.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from app.compensation.hints import Hint
from app.errors import ProblemError
from app.kinematics import poses
from app.pcs import conventions, rparams
from app.pcs.angles import kuka_pose_to_nc, nc_to_kuka_pose
from app.pcs.nc import check_deadline, marked_points, parse_program, rewrite_program
from app.pcs.rparams import RBlockLayout
from app.services.pcs_settings import PcsSettings

Prepared = Any
"""The engine's preparation (``app.services.engine.Prepared``): ``model_id``, ``plan``."""
Answer = Callable[[Prepared, Sequence[float], Hint], dict[str, Any]]
"""The engine's answer for one KUKA pose (base frame) in a configuration; raises ProblemError."""

log = logging.getLogger("robopcs.pcs")

AUDIT_EXCHANGE = "pcs/840d/exchange"
AUDIT_PROGRAM = "pcs/840d/nc-programs/compensate"


# ---------------------------------------------------------------- exchange


@dataclass(frozen=True)
class ExchangeResult:
    """The answer to one block. ``values``: R number -> value in write order (R[B+0] last).

    ``outcome``: ``ok``, ``refused`` (the compensation refused the pose), ``protocol_error``
    (the block was not a valid request) or ``error`` (robopcs failed: code internal_error).
    """

    values: dict[int, float]
    layout: RBlockLayout
    outcome: Literal["ok", "refused", "protocol_error", "error"]
    code: str | None
    detail: str
    seq: int
    point_id: int | None
    region: str | None = None
    epoch: int = -1
    part_serial: int | None = None
    region_code: int = 0
    model_id: int | None = None
    pose_kuka: list[float] | None = None
    result_kuka: list[float] | None = None

    @property
    def handshake(self) -> float:
        return self.values[self.layout.handshake]

    def as_json(self) -> dict[str, float]:
        """The exchange answer's ``r``: string keys in write order (R[B+0] last)."""
        return rparams.as_json_block(self.layout, self.values)


def _clean_number(v: object) -> object:
    """What the codec can take: ints too large for a REAL become inf (-> not_finite)."""
    if isinstance(v, int) and not isinstance(v, bool):
        try:
            float(v)
        except OverflowError:
            return math.inf
    return v


def clean_block(block: Mapping[Any, Any] | Sequence[Any]) -> Mapping[Any, Any] | Sequence[Any]:
    """The block with integers too large for a REAL made infinite (-> not_finite)."""
    if isinstance(block, Mapping):
        return {k: _clean_number(v) for k, v in block.items()}
    if isinstance(block, Sequence) and not isinstance(block, str | bytes):
        return [_clean_number(v) for v in block]
    return block


def json_safe(value: Any) -> Any:
    """JSON for the audit log: non-finite floats as strings (PostgreSQL's JSON has no NaN),
    anything exotic as its repr."""
    if isinstance(value, float):
        return value if math.isfinite(value) else repr(value)
    if isinstance(value, bool | int | str) or value is None:
        return value
    if isinstance(value, Mapping):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    if isinstance(value, np.generic):
        return json_safe(value.item())
    return repr(value)[:200]


def _region_code(prep: Prepared, region: str | None) -> int:
    """1-based number of the answering region in the model's route order; 0 for a model
    without regions (one route for the whole workspace)."""
    names = [r.region for r in prep.plan.routes]
    if region is None or len(names) < 2:
        return 0
    return names.index(region) + 1 if region in names else 0


def _refusal(code: str, detail: str) -> ProblemError:
    return ProblemError(422, detail, code=code, title="Compensation refused")


def audit_exchange(
    audit: Any,
    robot_id: int,
    st: PcsSettings,
    lay: RBlockLayout,
    block: Mapping[Any, Any] | Sequence[Any],
    res: ExchangeResult,
    api_key_name: str | None,
    source: str,
) -> None:
    """The exchange's audit entry: the block as read, the answer written, the reason."""
    audit.record(
        robot_id=robot_id,
        model_id=res.model_id,
        api_key_name=api_key_name,
        route=AUDIT_EXCHANGE,
        outcome=res.outcome,
        code=res.code,
        request=json_safe(
            {
                "source": source,
                "r": block,
                "seq": res.seq,
                "epoch": res.epoch,
                "point_id": res.point_id,
                "part_serial": res.part_serial,
                "pose": res.pose_kuka,
                "layout_base": lay.base,
            }
        ),
        response=json_safe(
            {
                "r": res.as_json(),
                "detail": res.detail,
                "region": res.region,
                "pose": res.result_kuka,
            }
        ),
    )


def exchange_block(
    st: PcsSettings,
    lay: RBlockLayout,
    block: Mapping[Any, Any] | Sequence[Any],
    prepared: Callable[[], Prepared],
    answer: Answer,
) -> ExchangeResult:
    """The R block answered (module doc: the exchange policy); ``prepared()`` gives the
    active model's preparation (or raises the refusal that becomes the block's code)."""
    try:
        req = rparams.decode_request(lay, block)
    except rparams.PcsProtocolError as exc:
        epoch, seq = rparams.request_id_of(lay, block)
        refusal = rparams.encode_refusal(lay, None, exc.code, seq=seq, epoch=epoch)
        return ExchangeResult(
            values=dict(rparams.write_order(lay, refusal)),
            layout=lay,
            outcome="protocol_error",
            code=exc.code,
            detail=exc.detail,
            seq=seq,
            point_id=None,
            epoch=epoch,
        )
    pose_kuka: list[float] | None = None
    model_id: int | None = None
    # Every answer says when the WCS is taken as the robot base frame (base_T_wcs unset).
    wcs_note = "" if st.base_T_wcs_pose is not None else f" ({_WCS_UNSET})"
    try:
        pk = nc_to_kuka_pose(req.pose_nc, st.convention, st.base_T_wcs)
        pose_kuka = [float(v) for v in pk]
        frame = conventions.frame_mismatch(req.frame_nc, st.base_T_wcs)
        if frame is not None:
            raise _refusal(frame.code, frame.detail)
        prep = prepared()
        model_id = prep.model_id
        tool = conventions.tool_mismatch(req.d_number, st.tools, prep.plan.T0)
        if tool is not None:
            raise _refusal(tool.code, tool.detail)
        hint = Hint(
            joints=None if req.axes_deg is None else req.axes_deg.tolist(),
            status=req.status,
            turn=req.turn,
        )
        out = answer(prep, pose_kuka, hint)
        result = [float(out["pose"][k]) for k in "xyzabc"]
        nc_after = kuka_pose_to_nc(
            result, st.convention, st.base_T_wcs, ref_angles_deg=req.pose_nc[3:]
        )
        region = out.get("region")
        code_no = _region_code(prep, region)
        # the configuration the answer was solved in (the engine names it): the NC commands it
        values = rparams.encode_result(
            lay,
            req,
            nc_after,
            code_no,
            status=int(out["status"]),
            turn=int(out["turn"]),
            axes_deg=np.asarray(out["joints"], dtype=float),
            bound_95_mm=out.get("bound_95_mm"),
            orientation_rotvec_deg=out.get("orientation_correction"),
        )
    except ProblemError as exc:
        code = exc.code if exc.code in rparams.REFUSAL_HANDSHAKE else "internal_error"
        detail = exc.detail if exc.code == code else f"{exc.code or exc.status}: {exc.detail}"
        return ExchangeResult(
            values=dict(rparams.write_order(lay, rparams.encode_refusal(lay, req, code))),
            layout=lay,
            outcome="refused" if code != "internal_error" else "error",
            code=code,
            detail=detail + wcs_note,
            seq=req.seq,
            point_id=req.point_id,
            model_id=model_id,
            pose_kuka=pose_kuka,
            epoch=req.epoch,
            part_serial=req.part_serial,
        )
    except Exception as exc:  # the NC must get an answer; the reason goes to the audit log
        log.exception("exchange failed for seq %s", req.seq)
        return ExchangeResult(
            values=dict(
                rparams.write_order(lay, rparams.encode_refusal(lay, req, "internal_error"))
            ),
            layout=lay,
            outcome="error",
            code="internal_error",
            detail=f"{type(exc).__name__}: {exc}"[:500],
            seq=req.seq,
            point_id=req.point_id,
            model_id=model_id,
            pose_kuka=pose_kuka,
            epoch=req.epoch,
            part_serial=req.part_serial,
        )
    return ExchangeResult(
        values=dict(rparams.write_order(lay, values)),
        layout=lay,
        outcome="ok",
        code=None,
        detail=wcs_note.strip(" ()"),
        seq=req.seq,
        point_id=req.point_id,
        region=region,
        region_code=code_no,
        model_id=model_id,
        pose_kuka=pose_kuka,
        result_kuka=result,
        epoch=req.epoch,
        part_serial=req.part_serial,
    )


_WCS_UNSET = "base_T_wcs is not set: the WCS is taken as the robot base frame"


# ---------------------------------------------------------------- marked NC programs


@dataclass(frozen=True)
class ProgramLine:
    """The report of one marked line (mm, deg; ``correction`` = c - p in the base frame)."""

    line: int
    block_number: int | None
    point_id: int | None
    status: str
    region: str | None
    correction: list[float] | None
    correction_mm: float | None
    rotation_deg: float | None
    refusal: str | None
    detail: str
    warnings: list[str]
    nc_before: list[float] | None
    nc_after: list[float] | None
    construct: str | None = None
    configuration: dict[str, Any] | None = None


@dataclass(frozen=True)
class ProgramResult:
    program: str
    lines: list[ProgramLine]
    model_id: int | None

    @property
    def rewritten(self) -> int:
        return sum(ln.status == "rewritten" for ln in self.lines)

    @property
    def refused(self) -> int:
        return sum(ln.status == "refused" for ln in self.lines)


def compensate_program(
    st: PcsSettings,
    text: str,
    prepared: Callable[[], Prepared],
    answer: Answer,
    *,
    decimals: int = 3,
    angle_decimals: int | None = None,
    base_T_wcs: Sequence[float] | None = None,
    deadline: float | None = None,
) -> ProgramResult:
    """Rewrite the marked lines of ``text`` with compensated coordinates.

    One ``prepared()`` for the program, ``answer`` per resolvable marked line; a point the
    compensation refuses and a line the parser cannot resolve are report entries (the line
    keeps its text). A program without resolvable marks needs no model and comes back
    unchanged. No usable model at all (none active, not ready, another robot's) is the
    ProblemError of ``prepared()``: nothing could be compensated. ``base_T_wcs`` overrides
    the robot's setting for this program. ``deadline`` (``time.monotonic()`` seconds): past
    it, :class:`app.pcs.nc.NcBudgetError`; a program over the parser's caps raises
    :class:`app.pcs.nc.NcLimitError`.

    Configuration (840D semantics, :mod:`app.pcs.nc`): a PTP block's STAT/TU and a CP
    block's carried STAT are the line's configuration, passed to the engine as
    ``status``/``turn``; where the program sets none (``unknown``), the line is solved as
    every request without a hint is (the branch nearest the model's training joints, or a
    refusal: ``ambiguous_configuration`` when two branches lie within the data), and its
    report says which configuration it was solved in, with a warning to program STAT/TU.
    """
    B = st.base_T_wcs if base_T_wcs is None else poses.pose_to_matrix(list(base_T_wcs))
    program = parse_program(text, st.marker, deadline=deadline)
    all_points = marked_points(program, st.convention, B, deadline=deadline)
    points = [mp for mp in all_points if mp.pose_kuka is not None]
    results: dict[int, list[float]] = {}
    refusals: dict[int, tuple[str, str]] = {}
    answers: dict[int, dict[str, Any]] = {}
    used_model: int | None = None
    if points:
        prep = prepared()
        used_model = prep.model_id
        for i, mp in enumerate(points):
            assert mp.pose_kuka is not None
            check_deadline(deadline, f"compensation, point {i + 1} of {len(points)}")
            hint = Hint(status=mp.status, turn=mp.turn)
            try:
                out = answer(prep, [float(v) for v in mp.pose_kuka], hint)
            except ProblemError as exc:
                refusals[mp.line_no] = (exc.code or "internal_error", exc.detail)
                continue
            answers[mp.line_no] = out
            results[mp.line_no] = [float(out["pose"][k]) for k in "xyzabc"]
    rr = rewrite_program(
        program,
        results,
        st.convention,
        base_T_wcs=B,
        decimals=decimals,
        angle_decimals=angle_decimals,
        refusals=refusals,
        deadline=deadline,
        points=all_points,
    )
    lines = []
    for rep in rr.lines:
        ans = answers.get(rep.line_no) if rep.status == "rewritten" else None
        corr = None if ans is None else [float(v) for v in ans["correction"]]
        line = program.line(rep.line_no)
        warnings = list(rep.warnings)
        configuration = None if rep.configuration is None else dict(rep.configuration)
        if ans is not None:
            # the configuration the line was solved in: the one to command
            configuration = {
                **(configuration or {}),
                "solved_status": ans["status"],
                "solved_turn": ans["turn"],
            }
            if (rep.configuration or {}).get("source") == "unknown":
                warnings.append(
                    f"no STAT/TU programmed before this block: solved in S={ans['status']} "
                    f"T={ans['turn']} (the branch nearest the model's training data); "
                    "program STAT/TU to state the configuration"
                )
        lines.append(
            ProgramLine(
                line=rep.line_no,
                block_number=line.block_number,
                point_id=rep.point_id,
                status=rep.status,
                region=None if ans is None else ans.get("region"),
                correction=corr,
                correction_mm=None if corr is None else float(np.linalg.norm(corr)),
                rotation_deg=rep.rotation_deg,
                refusal=rep.refusal,
                detail=rep.detail,
                warnings=warnings,
                nc_before=None if rep.nc_before is None else rep.nc_before.tolist(),
                nc_after=None if rep.nc_after is None else rep.nc_after.tolist(),
                construct=rep.construct,
                configuration=configuration,
            )
        )
    return ProgramResult(program=rr.text, lines=lines, model_id=used_model)
