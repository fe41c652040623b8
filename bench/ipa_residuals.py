"""Anisotropic residual models on real data (IPA UR10, Series A), in process.

Splits as bench/real_ipa.py (``planes``: train on every other plane of constant commanded y,
test on the planes between; ``random50``: a random half, seed 0); the campaign of each split
is registered on its training points only (World_T_base + tool), the errors of every point
follow from that registration. Rows: the kinematic identification, kriging, IDW and gp-ard
(one RBF length scale per joint and error axis) alone, and the hybrid (identification + a
residual model) with each residual and with ``residual_model=auto`` (chosen on a holdout of
the training split). Each row: held-out mean / max / RMS of |e - e_hat| (mm) on the test
split, the fit time (wall and CPU time of this process; the machine is shared, so wall time
varies with the other load), and for the auto hybrid which residual it chose, its holdout
scores and whether its held-out mean is within 0.02 mm of the best row's.

Run: ROBOPCS_IPA_DATA=/path/to/ipa-ur10 .venv/bin/python bench/ipa_residuals.py
     [--splits planes,random50] [--rows NAME,...] [--merge]
     (writes bench/results/ipa_residuals.json and .md; ``--merge`` replaces only the rows
     run in the existing JSON, each row keeping the date it was measured)
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import real_ipa as ipa

from app.calibration.registration import campaign_errors
from app.compensation.registry import create_model
from app.kinematics.poses import pose_to_matrix
from app.kinematics.presets import PRESETS

ROWS: list[tuple[str, str, dict[str, Any]]] = [
    ("kinematic", "kinematic", {}),
    ("kriging", "kriging", {}),
    ("idw", "idw", {}),
    ("gp-ard", "gp-ard", {}),
    ("hybrid (kriging residual)", "hybrid", {"residual_model": "kriging"}),
    ("hybrid (idw residual)", "hybrid", {"residual_model": "idw"}),
    ("hybrid (gp-ard residual)", "hybrid", {"residual_model": "gp-ard"}),
    ("hybrid (auto residual)", "hybrid", {"residual_model": "auto"}),
]
PICK_MARGIN_MM = 0.02


def run_split(robot, tool0, a, split: str, rows) -> dict[str, Any]:  # type: ignore[no-untyped-def]
    tr, te, how = ipa.splits(a)[split]
    reg = ipa.register(robot, a, tr, tool0)
    err = campaign_errors(
        robot, reg.world_T_base, reg.tool, a.joints_deg, a.measured_xyz_mm, a.measured_abc_deg
    )
    q, nom, e = a.joints_deg, err.nominal_xyz_mm, err.errors_mm
    out: dict[str, Any] = {
        "how": how,
        "n_train": len(tr),
        "n_test": len(te),
        "before": ipa._stats(np.linalg.norm(e[te], axis=1)),
        "models": {},
    }
    for name, kind, params in rows:
        model = create_model(kind, params, kinematics=(robot, reg.tool))
        t0, c0 = time.perf_counter(), time.process_time()
        model.fit(q[tr], nom[tr], e[tr])
        fit_s, fit_cpu = time.perf_counter() - t0, time.process_time() - c0
        t0 = time.perf_counter()
        pred = model.predict(q[te], nom[te])
        pred_s = time.perf_counter() - t0
        row: dict[str, Any] = {
            "kind": kind,
            "params": params,
            "after": ipa._stats(np.linalg.norm(e[te] - pred, axis=1)),
            "fit_s": round(fit_s, 2),
            "fit_cpu_s": round(fit_cpu, 2),
            "predict_us_per_point": round(1e6 * pred_s / len(te), 2),
        }
        diag = model.diagnostics
        sel = diag.get("residual_selection")
        if sel is not None:
            row["residual_selection"] = sel
        axes = diag.get("axes") if kind == "gp-ard" else None
        if kind == "hybrid" and diag.get("residual", {}).get("kind") == "gp-ard":
            axes = diag["residual"]["diagnostics"]["axes"]
        if axes:
            row["length_scales_deg"] = {ax["axis"]: ax["length_scales"] for ax in axes}
            row["noise_std_mm"] = {ax["axis"]: round(ax["noise_std_mm"], 4) for ax in axes}
        out["models"][name] = row
        print(
            f"  {split:9s} {name:28s} mean {row['after']['mean_mm']:.4f} max "
            f"{row['after']['max_mm']:.4f}  fit {fit_s:6.1f} s (cpu {fit_cpu:6.1f} s)",
            flush=True,
        )
    return _ranked(out)


def _ranked(out: dict[str, Any]) -> dict[str, Any]:
    """The split's best row and how far the auto hybrid's pick lies from it."""
    best = min(out["models"], key=lambda k: out["models"][k]["after"]["mean_mm"])
    out["best"] = best
    auto = out["models"].get("hybrid (auto residual)")
    if auto is not None:
        gap = auto["after"]["mean_mm"] - out["models"][best]["after"]["mean_mm"]
        out["auto_pick"] = {
            "chosen_residual": auto["residual_selection"]["chosen"],
            "gap_to_best_mm": round(gap, 4),
            "within_margin": bool(gap <= PICK_MARGIN_MM),
            "margin_mm": PICK_MARGIN_MM,
        }
    return out


def _measured_note(res: dict[str, Any]) -> list[str]:
    """When rows were merged from several runs (``--merge``), which rows ran when."""
    when: dict[str, set[str]] = {}
    for row in res["splits"].values():
        for name, m in row["models"].items():
            when.setdefault(m.get("measured", "?"), set()).add(name)
    if len(when) < 2:
        return []
    runs = "; ".join(f"{d}: {', '.join(sorted(names))}" for d, names in sorted(when.items()))
    return [f"Rows from several runs ({runs}).", ""]


def markdown(res: dict[str, Any]) -> str:
    lines = [
        "# Anisotropic residual models on real data (IPA UR10, Series A, in process)",
        "",
        f"Generated by `bench/ipa_residuals.py` ({res['machine']['date']}, "
        f"{res['machine']['cpus']} CPUs shared with other work, total {res['total_s']} s). "
        "Held-out |e - e_hat| on the test split (mm); fit = training without the service's "
        "5-fold CV, wall and CPU seconds of this process.",
        "",
        *_measured_note(res),
        "| split | model | mean | max | RMS | fit s (cpu s) |",
        "|---|---|---|---|---|---|",
    ]
    for split, row in res["splits"].items():
        b = row["before"]
        lines.append(
            f"| A {split} ({row['n_train']}/{row['n_test']}) | before | {b['mean_mm']:.3f} | "
            f"{b['max_mm']:.3f} | {b['rms_mm']:.3f} | - |"
        )
        for name, m in row["models"].items():
            s = m["after"]
            mark = " **best**" if name == row["best"] else ""
            lines.append(
                f"| A {split} | {name}{mark} | {s['mean_mm']:.3f} | {s['max_mm']:.3f} | "
                f"{s['rms_mm']:.3f} | {m['fit_s']:.1f} ({m['fit_cpu_s']:.1f}) |"
            )
    lines.append("")
    for split, row in res["splits"].items():
        pick = row.get("auto_pick")
        if pick:
            sel = row["models"]["hybrid (auto residual)"]["residual_selection"]
            scores = ", ".join(f"{k} {v['holdout_mean_mm']:.3f}" for k, v in sel["scores"].items())
            lines.append(
                f"- A {split}: the auto hybrid chose **{pick['chosen_residual']}** (holdout "
                f"mean of {sel['n_holdout']} training samples: {scores} mm); its held-out mean "
                f"is {pick['gap_to_best_mm']:+.3f} mm from the best row "
                f"({'within' if pick['within_margin'] else 'outside'} "
                f"{pick['margin_mm']} mm)."
            )
        for name, m in row["models"].items():
            if "length_scales_deg" in m:
                ls = "; ".join(
                    f"{ax}: " + ", ".join(f"{j} {v:.3g}" for j, v in d.items())
                    for ax, d in m["length_scales_deg"].items()
                )
                lines.append(f"- A {split}, {name}: length scales (deg) {ls}.")
    lines.append("")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--splits", default="planes,random50")
    ap.add_argument("--rows", help="comma-separated row names (default: all)")
    ap.add_argument("--merge", action="store_true", help="replace these rows in the JSON")
    args = ap.parse_args()
    ipa.require_data()
    rows = ROWS
    if args.rows:
        keep = set(args.rows.split(","))
        rows = [r for r in ROWS if r[0] in keep]
    t0 = time.perf_counter()
    preset = PRESETS[ipa.PRESET]
    tool0 = pose_to_matrix(preset.default_tool)
    a, _ = ipa.load(ipa.SERIES_A)
    out = Path(__file__).resolve().parent / "results" / "ipa_residuals.json"
    res: dict[str, Any] = {"data": ipa.DATASET, "robot": ipa.PRESET, "splits": {}}
    old = json.loads(out.read_text()) if args.merge and out.exists() else None
    now = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
    for split in args.splits.split(","):
        row = run_split(preset.kinematics, tool0, a, split, rows)
        for m in row["models"].values():
            m["measured"] = now
        if old is not None and split in old["splits"]:
            merged = old["splits"][split]
            for m in merged["models"].values():
                m.setdefault("measured", old["machine"]["date"])
            merged["models"].update(row["models"])
            merged["models"] = {
                r[0]: merged["models"][r[0]] for r in ROWS if r[0] in merged["models"]
            }
            row = _ranked(merged)
        res["splits"][split] = row
    res["total_s"] = round(time.perf_counter() - t0, 1) + (old["total_s"] if old else 0.0)
    res["machine"] = {
        "python": platform.python_version(),
        "cpus": os.cpu_count(),
        "date": now,
    }
    md = markdown(res)
    print(md)
    out.write_text(json.dumps(res, indent=2) + "\n")
    out.with_suffix(".md").write_text(md)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
