"""Coverage of the 95 % error bound on held-out data, per model kind.

Data sets (train / held-out):

- ``elm2018``: the simulated elm2018 cell as in ``bench/latency.py`` (plan poses commanded
  and measured with tracker noise and repeatability; errors = measured - nominal in the
  nominal base frame, centred): the first 400 plan poses / the next 1000;
- ``li2023``: the li2023 cell, its four regions' plan poses (4 x 100, each region in its own
  configuration) / their test poses (186), commanded with the default tool and measured the
  same way; global models (no regions);
- ``ur10-planes``, ``ur10-random50``: the real IPA UR10 Series A (``ROBOPCS_IPA_DATA``, as in
  ``bench/real_ipa.py``: registered on the training split, its splits), subsampled with seed
  0 to ``--ur10-train`` training and ``--ur10-test`` held-out points (kriging's fit and
  variance are cubic in n). Skipped when ROBOPCS_IPA_DATA is not set.

Each kind is fitted on the training points, calibrated on its 5-fold CV predictions
(:func:`app.compensation.crossval.calibrate_uncertainty`) and evaluated on the held-out
points, which no fit or calibration saw. Measured errors carry tracker noise, so the coverage
is checked against measured residuals |e_measured - e_predicted|.

Reported per kind: held-out coverage of bound_95_mm (target 0.92-0.98), coverage per quintile
of the bound (target 0.90-0.99 each), the top quintile's mean residual over the bottom's
(target >= 2), the mean bound; and for a tolerance of 0.25 mm the share refused and the max
residual among the answered against answering everything.

Run: ROBOPCS_IPA_DATA=/path/to/ipa-ur10 .venv/bin/python bench/uncertainty.py
     [--kinds kriging,elm,idw,kinematic,hybrid] [--datasets elm2018,li2023,ur10-planes,...]
Writes bench/results/uncertainty.json and bench/results/uncertainty.md.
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
from latency import _data

from app.compensation.base import ModelFitError
from app.compensation.crossval import calibrate_uncertainty, cross_validate_model
from app.compensation.registry import create_model
from app.compensation.uncertainty import bound95

RESULTS = Path(__file__).resolve().parent / "results"
TOLERANCE_MM = 0.25


def elm2018() -> dict[str, Any]:
    d = _data()
    tr, te = np.arange(400), np.arange(400, 1400)
    return {**d, "train": tr, "test": te, "how": "plan poses 1-400 / 401-1400"}


def li2023() -> dict[str, Any]:
    from app.kinematics import poses
    from app.kinematics.model import KinematicModel
    from app.kinematics.presets import PRESETS
    from app.sim.scenarios import get_scenario, region_seed_joints

    sc = get_scenario("li2023")
    cell = sc.make_cell()
    preset = PRESETS[sc.robot_preset]
    kin = KinematicModel(preset.kinematics)
    T0 = poses.pose_to_matrix(preset.default_tool)
    qs, es, ps, is_test = [], [], [], []
    for spec in sc.regions:
        seed = region_seed_joints(cell, spec)
        for poses_, test in ((spec.plan_poses, False), (spec.test_poses, True)):
            q = cell.command(poses_, seed_joints_deg=seed)
            pw = cell.measure_tcp(q)
            nominal = kin.fk(q, T0)[:, :3, 3]
            base = poses.transform_points(np.linalg.inv(cell.world_T_base_nominal), pw)
            qs.append(q)
            ps.append(nominal)
            es.append(base - nominal)
            is_test.append(np.full(len(q), test))
    e = np.concatenate(es)
    mask = np.concatenate(is_test)
    e -= e[~mask].mean(axis=0)
    return {
        "q": np.concatenate(qs),
        "nominal": np.concatenate(ps),
        "errors": e,
        "robot": preset.kinematics,
        "T0": T0,
        "train": np.flatnonzero(~mask),
        "test": np.flatnonzero(mask),
        "how": "4 regions' plan poses / their test poses",
    }


def ur10(split: str, n_train: int, n_test: int) -> dict[str, Any] | None:
    import os

    import real_ipa

    if not os.environ.get(real_ipa.DATA_ENV):
        return None
    from app.calibration.registration import campaign_errors
    from app.kinematics.poses import pose_to_matrix
    from app.kinematics.presets import PRESETS

    preset = PRESETS[real_ipa.PRESET]
    robot = preset.kinematics
    a, _ = real_ipa.load(real_ipa.SERIES_A)
    tr, te, how = real_ipa.splits(a)[split]
    reg = real_ipa.register(robot, a, tr, pose_to_matrix(preset.default_tool))
    err = campaign_errors(
        robot, reg.world_T_base, reg.tool, a.joints_deg, a.measured_xyz_mm, a.measured_abc_deg
    )
    rng = np.random.default_rng(0)
    tr = np.sort(rng.choice(tr, size=min(n_train, len(tr)), replace=False))
    te = np.sort(rng.choice(te, size=min(n_test, len(te)), replace=False))
    return {
        "q": a.joints_deg,
        "nominal": err.nominal_xyz_mm,
        "errors": err.errors_mm,
        "robot": robot,
        "T0": reg.tool,
        "train": tr,
        "test": te,
        "how": f"{how}; subsampled (seed 0)",
    }


def evaluate(kind: str, d: dict[str, Any]) -> dict[str, Any]:
    q, p, e = d["q"], d["nominal"], d["errors"]
    tr, te = d["train"], d["test"]
    m = create_model(kind, {}, kinematics=(d["robot"], d["T0"]))
    m.fit(q[tr], p[tr], e[tr])
    cv = cross_validate_model(m.clone(), q[tr], p[tr], e[tr], k=5, uncertainty=True)
    cal = calibrate_uncertainty(m, cv)
    R = bound95(m.predict_cov(q[te], p[te]))
    r = np.linalg.norm(m.predict(q[te], p[te]) - e[te], axis=1)
    inside = r <= R
    edges = np.quantile(R, [0.2, 0.4, 0.6, 0.8])
    quint = np.searchsorted(edges, R, side="right")
    per_q = [float(inside[quint == k].mean()) for k in range(5)]
    mean_q = [float(r[quint == k].mean()) for k in range(5)]
    ok = R <= TOLERANCE_MM
    return {
        "kind": kind,
        "method": cal.method,
        "scale": round(cal.scale, 4),
        "cv_coverage_raw": round(cal.coverage_raw, 4),
        "heldout_coverage": round(float(inside.mean()), 4),
        "coverage_per_quintile": [round(c, 3) for c in per_q],
        "top_bottom_error_ratio": round(mean_q[4] / mean_q[0], 3),
        "mean_bound_mm": round(float(R.mean()), 4),
        "rms_residual_mm": round(float(np.sqrt(np.mean(r**2))), 4),
        "tol_refused_share": round(float(1 - ok.mean()), 4),
        "tol_max_answered_mm": round(float(r[ok].max()), 4) if ok.any() else None,
        "max_all_mm": round(float(r.max()), 4),
        "n_train": len(tr),
        "n_test": len(r),
    }


def markdown(res: dict[str, Any]) -> str:
    lines = [
        f"Tolerance {TOLERANCE_MM} mm. Targets: held-out coverage 0.92-0.98, each bound "
        "quintile 0.90-0.99, top/bottom quintile mean error >= 2.",
        "",
    ]
    for name, ds in res["datasets"].items():
        lines.append(f"- {name}: {ds['how']}; {ds['n_train']} train / {ds['n_test']} held out")
    lines += [
        "",
        "| data | kind | method | scale | CV coverage raw | held-out coverage | "
        "per bound quintile | top/bottom error | mean bound mm | RMS mm | refused at 0.25 | "
        "max answered mm | max all mm |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in res["rows"]:
        if "error" in r:
            lines.append(f"| {r['data']} | {r['kind']} | fit failed: {r['error']} |" + " |" * 10)
            continue
        lines.append(
            f"| {r['data']} | {r['kind']} | {r['method']} | {r['scale']} | "
            f"{r['cv_coverage_raw']} | "
            f"{r['heldout_coverage']} | {' / '.join(map(str, r['coverage_per_quintile']))} | "
            f"{r['top_bottom_error_ratio']} | {r['mean_bound_mm']} | {r['rms_residual_mm']} | "
            f"{r['tol_refused_share']} | {r['tol_max_answered_mm']} | {r['max_all_mm']} |"
        )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--kinds", default="kriging,elm,idw,kinematic,hybrid")
    ap.add_argument("--datasets", default="elm2018,li2023,ur10-planes,ur10-random50")
    ap.add_argument("--ur10-train", type=int, default=600)
    ap.add_argument("--ur10-test", type=int, default=2000)
    args = ap.parse_args(argv)
    loaders = {
        "elm2018": elm2018,
        "li2023": li2023,
        "ur10-planes": lambda: ur10("planes", args.ur10_train, args.ur10_test),
        "ur10-random50": lambda: ur10("random50", args.ur10_train, args.ur10_test),
    }
    rows = []
    datasets: dict[str, Any] = {}
    for name in args.datasets.split(","):
        d = loaders[name]()
        if d is None:
            print(f"{name}: skipped (ROBOPCS_IPA_DATA not set)", flush=True)
            continue
        datasets[name] = {"how": d["how"], "n_train": len(d["train"]), "n_test": len(d["test"])}
        for kind in args.kinds.split(","):
            try:
                row = {"data": name, **evaluate(kind, d)}
            except ModelFitError as exc:  # reported, not hidden
                row = {"data": name, "kind": kind, "error": str(exc)}
            print(row, flush=True)
            rows.append(row)
    res = {
        "date": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "command": "python bench/uncertainty.py"
        + ("" if args.kinds == "kriging,elm,idw,kinematic,hybrid" else f" --kinds {args.kinds}")
        + (
            ""
            if args.datasets == "elm2018,li2023,ur10-planes,ur10-random50"
            else f" --datasets {args.datasets}"
        ),
        "datasets": datasets,
        "rows": rows,
    }
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "uncertainty.json").write_text(json.dumps(res, indent=2) + "\n")
    md = markdown(res)
    (RESULTS / "uncertainty.md").write_text(md)
    print(md)
    return res


if __name__ == "__main__":
    main()
