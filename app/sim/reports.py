"""What the fake laser tracker's runs produce: plain result objects with markdown tables.

:mod:`app.adapters.tracker_client` (the HTTP client that drives a service) fills them; they
hold numpy arrays and the service's JSON as dicts, nothing that talks to the outside world.
Units: mm and degrees; poses ``[x, y, z, a, b, c]`` with KUKA A, B, C.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from app.analysis.stats import ErrorStats
from app.sim.tables import SEED_TABLE3_MM

UploadFormat = Literal["json", "csv", "mixed"]
ToolKind = Literal["default", "region", "adjacent"]


@dataclass(frozen=True)
class BaseCalibration:
    """The stored base frame and how far it is from the simulator's truth (diagnostics only)."""

    base_frame: dict[str, Any]
    """The service's BaseFrameOut (``world_T_base``, ``diagnostics.rms_mm`` ...)."""
    world_T_base: NDArray[np.float64]
    """Stored World_T_BR (4x4, mm)."""
    targets_world: NDArray[np.float64]
    """The three measured target positions (3, 3), world frame, mm."""
    error_mm: float
    """|stored - true| translation of World_T_BR (mm)."""
    error_deg: float
    """Geodesic angle between stored and true World_T_BR rotations (deg)."""


@dataclass(frozen=True)
class RegionToolReport:
    """Calibrated region tools WR_T_TDR (W_T_T poses, mm/deg) and their origin distances."""

    default_tool: NDArray[np.float64]
    tools: dict[str, NDArray[np.float64]]
    joints_deg: dict[str, NDArray[np.float64]]
    """Axis values at each region centre the frames were measured at."""
    measured_world: dict[str, NDArray[np.float64]]
    """The 6-DoF probe's World_T_TDR poses."""

    def distances_mm(self) -> dict[tuple[str, str], float]:
        """|origin_i - origin_j| (mm) over ``default`` and every region tool (Li et al. 2023, Table
        3)."""
        names = ["default", *self.tools]
        origin = {"default": self.default_tool[:3], **{k: v[:3] for k, v in self.tools.items()}}
        return {
            (a, b): float(np.linalg.norm(origin[a] - origin[b]))
            for i, a in enumerate(names)
            for b in names[i + 1 :]
        }

    def markdown(self) -> str:
        lines = [
            "| tool | x | y | z | a | b | c |",
            "|---|---|---|---|---|---|---|",
            "| default (Omega_0) | " + " | ".join(f"{v:.2f}" for v in self.default_tool) + " |",
        ]
        lines += [
            f"| {k} | " + " | ".join(f"{x:.2f}" for x in v) + " |" for k, v in self.tools.items()
        ]
        lines += ["", "| tool origins | distance (mm) | seed Table 3 (mm) |", "|---|---|---|"]
        for (a, b), d in self.distances_mm().items():
            ref = SEED_TABLE3_MM.get((a, b))
            lines.append(f"| {a} - {b} | {d:.2f} | {'' if ref is None else f'{ref:.2f}'} |")
        return "\n".join(lines)


@dataclass(frozen=True)
class CampaignRecord:
    """One uploaded campaign, with exactly what the simulated tracker measured."""

    id: int
    name: str
    region: str
    """Region the points sample."""
    tool_kind: ToolKind
    tool_region: str | None
    """Whose region tool was active (None: the default tool)."""
    tool_pose: NDArray[np.float64]
    """Controller tool data active while measuring (W_T_T pose)."""
    joints_deg: NDArray[np.float64]
    """(n, 6) commanded axis values."""
    measured_world: NDArray[np.float64]
    """(n, 3) tracker measurements, world frame, mm: the raw uploaded points."""
    labels: tuple[str, ...]
    upload_format: Literal["json", "csv"]
    refused: dict[str, int] = field(default_factory=dict)
    """Plan poses the controller refused (nominal IK), by code; not uploaded."""
    errors: dict[str, Any] | None = None
    """The service's |measured - nominal| statistics of the campaign."""


@dataclass(frozen=True)
class MeasureReport:
    """Everything a ``sim measure`` run did."""

    scenario: str
    robot: dict[str, Any]
    base: BaseCalibration
    regions: dict[str, dict[str, Any]]
    tools: RegionToolReport | None
    campaigns: tuple[CampaignRecord, ...]
    seconds: float

    def markdown(self) -> str:
        b = self.base
        rms = b.base_frame["diagnostics"].get("rms_mm", float("nan"))
        out = [
            f"robot {self.robot['name']} (id {self.robot['id']}, preset {self.robot['preset']})",
            f"base frame: target fit rms {rms:.4f} mm; "
            f"stored vs true World_T_BR: {b.error_mm:.4f} mm, {b.error_deg:.5f} deg",
            "",
        ]
        if self.tools is not None:
            out += [
                "Region tools (eq. 20-21 from a 6-DoF frame at each centre):",
                "",
                self.tools.markdown(),
                "",
            ]
        out += [
            "| campaign | id | region | tool | format | points | refused | mean |e| | max |e| |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for c in self.campaigns:
            e = c.errors or {}
            tool = c.tool_kind if c.tool_region is None else f"{c.tool_kind} ({c.tool_region})"
            refused = sum(c.refused.values())
            out.append(
                f"| {c.name} | {c.id} | {c.region} | {tool} | {c.upload_format} | "
                f"{len(c.joints_deg)} | {refused} | {_fmt(e.get('mean_mm'))} "
                f"| {_fmt(e.get('max_mm'))} |"
            )
        out.append(f"\n{len(self.campaigns)} campaigns in {self.seconds:.1f} s")
        return "\n".join(out)


def _fmt(v: float | None, digits: int = 3) -> str:
    return "" if v is None else f"{v:.{digits}f}"


@dataclass(frozen=True)
class RegionDrill:
    """Drill residuals of one region: measured - desired (mm, stored base frame)."""

    region: str
    n_poses: int
    residuals_mm: NDArray[np.float64]
    """(n_ok, 3) for the poses that were drilled."""
    refused: dict[str, int]
    """Poses not drilled, by refusal code (service codes; ``controller:<code>`` for the cell)."""
    model_id: int | None = None
    other_branch: int = 0
    """Answers solved in another configuration than the one the robot moved in (joints that
    differ from the commanded ones): each is a silent wrong correction."""

    @property
    def norms_mm(self) -> NDArray[np.float64]:
        return np.linalg.norm(self.residuals_mm, axis=-1)

    @property
    def n_refused(self) -> int:
        return int(sum(self.refused.values()))

    def summary(self) -> dict[str, float]:
        """n, mean, min, max, RMS of |residual| (mm); NaN when nothing was drilled."""
        return ErrorStats.of(self.norms_mm).plain()


@dataclass(frozen=True)
class DrillReport:
    """Per-region drill results; ``label`` says what was commanded."""

    label: str
    regions: tuple[RegionDrill, ...]

    def region(self, name: str) -> RegionDrill:
        for r in self.regions:
            if r.region == name:
                return r
        raise KeyError(name)

    def markdown(self, reference: dict[str, tuple[float, float]] | None = None) -> str:
        """Table of |residual| per region; ``reference`` adds a seed [min, max] column."""
        head = "| region | model | n | refused | mean | min | max | RMS |"
        sep = "|---|---|---|---|---|---|---|---|"
        if reference is not None:
            head += " seed [min, max] |"
            sep += "---|"
        lines = [f"{self.label}: |measured - desired| (mm, base frame)", "", head, sep]
        for r in self.regions:
            s = r.summary()
            refused = (
                ", ".join(f"{k}: {v}" for k, v in sorted(r.refused.items())) if r.refused else "0"
            )
            model = "-" if r.model_id is None else str(r.model_id)
            row = (
                f"| {r.region} | {model} | {s['n']}/{r.n_poses} | {refused} | {s['mean']:.4f} "
                f"| {s['min']:.4f} | {s['max']:.4f} | {s['rms']:.4f} |"
            )
            if reference is not None:
                ref = reference.get(r.region)
                row += f" {'' if ref is None else f'[{ref[0]}, {ref[1]}]'} |"
            lines.append(row)
        return "\n".join(lines)
