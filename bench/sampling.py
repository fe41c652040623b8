"""Accuracy against the number of measured points: Latin-hypercube-like (random) sampling
against uncertainty-driven sampling (:func:`app.compensation.sampling.greedy_uncertainty`).

Protocol per data set: a pool of measured candidates and a fixed held-out set. Both
strategies start from the same ``--start`` random pool points; at each size of ``--sizes`` a
global kriging model (joint input, default parameters) is fitted on the points chosen so far
and scored by the held-out mean |e - e_hat| (mm). ``random`` then adds pool points in a seeded
random order (the pool is itself a space-filling plan, so this is LHS thinned at random);
``uncertainty`` adds the pool points the current model knows least, greedily with the
variance update after each pick. Target: the same held-out mean with >= 30 % fewer points.

Data sets (bench/uncertainty.py describes the loading): ``elm2018`` (pool: plan poses 1-1500,
held out: 1501-2000), ``li2023`` (pool: the four regions' 400 plan poses, held out: their 186
test poses) and ``ur10`` (the real Series A, ``ROBOPCS_IPA_DATA``: pool the random50 training
half, held out 2000 points of the other half; skipped when unset).

Run: ROBOPCS_IPA_DATA=/path/to/ipa-ur10 .venv/bin/python bench/sampling.py
Writes bench/results/sampling.json and bench/results/sampling.md.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import uncertainty as unc_bench

from app.compensation.registry import create_model
from app.compensation.sampling import greedy_uncertainty

RESULTS = Path(__file__).resolve().parent / "results"


def _fit(d: dict[str, Any], idx: np.ndarray) -> Any:
    m = create_model("kriging", {"input": "joints"})
    return m.fit(d["q"][idx], d["nominal"][idx], d["errors"][idx])


def _score(m: Any, d: dict[str, Any]) -> float:
    te = d["test"]
    r = np.linalg.norm(m.predict(d["q"][te], d["nominal"][te]) - d["errors"][te], axis=1)
    return float(r.mean())


def curve(d: dict[str, Any], sizes: list[int], start: int, strategy: str) -> list[dict]:
    pool = np.asarray(d["pool"])
    rng = np.random.default_rng(0)
    order = rng.permutation(pool)
    chosen = list(order[:start])
    out = []
    for n in sizes:
        n = min(n, len(pool))
        if len(chosen) < n:
            if strategy == "random":
                rest = [i for i in order if i not in set(chosen)]
                chosen += rest[: n - len(chosen)]
            else:
                m = _fit(d, np.array(chosen))
                left = np.setdiff1d(pool, chosen)
                picks, _ = greedy_uncertainty(m, d["q"][left], d["nominal"][left], n - len(chosen))
                chosen += list(left[picks])
        m = _fit(d, np.array(chosen))
        out.append({"n": len(chosen), "heldout_mean_mm": round(_score(m, d), 4)})
        print(f"  {strategy} n={len(chosen)}: {out[-1]['heldout_mean_mm']}", flush=True)
    return out


def points_for(curve_: list[dict], target: float) -> float | None:
    """Fewest points (linear between sizes) whose held-out mean reaches ``target``."""
    prev = None
    for row in curve_:
        if row["heldout_mean_mm"] <= target:
            if prev is None:
                return float(row["n"])
            n0, m0 = prev["n"], prev["heldout_mean_mm"]
            n1, m1 = row["n"], row["heldout_mean_mm"]
            return float(n0 + (n1 - n0) * (m0 - target) / (m0 - m1)) if m0 != m1 else float(n1)
        prev = row
    return None


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--datasets", default="elm2018,li2023,ur10")
    ap.add_argument("--start", type=int, default=20)
    args = ap.parse_args(argv)
    res: dict[str, Any] = {
        "date": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "command": "python bench/sampling.py",
        "datasets": {},
    }
    for name in args.datasets.split(","):
        if name == "elm2018":
            d = unc_bench._data()
            d["pool"], d["test"] = np.arange(1500), np.arange(1500, 2000)
            sizes = [50, 100, 200, 300, 400]
        elif name == "li2023":
            d = unc_bench.li2023()
            d["pool"] = d["train"]
            sizes = [40, 80, 120, 200, 300, 400]
        else:
            u = unc_bench.ur10("random50", 10**9, 2000)
            if u is None:
                print("ur10: skipped (ROBOPCS_IPA_DATA not set)")
                continue
            d = u
            d["pool"] = d["train"]
            sizes = [50, 100, 200, 400, 600]
        print(name, flush=True)
        curves = {s: curve(d, sizes, args.start, s) for s in ("random", "uncertainty")}
        final = curves["random"][-1]
        need = points_for(curves["uncertainty"], final["heldout_mean_mm"])
        res["datasets"][name] = {
            "pool": len(d["pool"]),
            "heldout": len(d["test"]),
            "curves": curves,
            "random_final": final,
            "uncertainty_points_for_random_final": None if need is None else round(need, 1),
            "saving": None if need is None else round(1 - need / final["n"], 3),
        }
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "sampling.json").write_text(json.dumps(res, indent=2) + "\n")
    md = markdown(res)
    (RESULTS / "sampling.md").write_text(md)
    print(md)
    return res


def markdown(res: dict[str, Any]) -> str:
    lines = [
        "Global kriging (joint input), held-out mean |e - e_hat| (mm) against the number of "
        "measured points; target: the random curve's final mean with >= 30 % fewer points.",
        "",
        "| data | pool / held out | strategy | " + " | ".join(["n: mean mm"] * 1) + " |",
        "|---|---|---|---|",
    ]
    for name, ds in res["datasets"].items():
        for s, rows in ds["curves"].items():
            pts = ", ".join(f"{r['n']}: {r['heldout_mean_mm']}" for r in rows)
            lines.append(f"| {name} | {ds['pool']} / {ds['heldout']} | {s} | {pts} |")
    lines.append("")
    for name, ds in res["datasets"].items():
        lines.append(
            f"- {name}: random reaches {ds['random_final']['heldout_mean_mm']} mm with "
            f"{ds['random_final']['n']} points; uncertainty sampling needs "
            f"{ds['uncertainty_points_for_random_final']} (saving {ds['saving']})"
        )
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
