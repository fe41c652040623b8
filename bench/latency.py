"""Latency of /compensate: in process, batched, over HTTP against a trivial endpoint; fit time.

Data: the simulated elm2018 cell (KR210 R2700): plan poses commanded with the default tool and
measured; errors = measured - nominal in the nominal base frame, centred (the models' inputs
and scale are those of a real campaign). Models trained on the first 400 / 1000 points;
queries are 400 other plan poses (desired frames), each answered by the solver
(``app.compensation.solver.solve_one``, the engine's numerics) twice: with the region's seed
joints as ``joints_hint`` (as the fake tracker drills) and with no hint (the branch nearest the
training joints, the no-hint path). Per-frame figures are the best of 3 passes over the 400
queries, CPU time of this process (``time.process_time``: robust to other load on this shared
2-core machine) and wall time, with BLAS on one thread (OPENBLAS_NUM_THREADS=1 unless set: the
hot path is single-threaded, and spinning OpenBLAS workers would count as CPU time).
``--previous FILE`` (a latency.json of an earlier run, e.g. the committed one) adds each row's
CPU time of that run and the ratio.

Batch: ``solve_batch`` on 10 000 poses (the 2000 plan poses, each at 5 offsets of up to 2 mm)
without hints and with each item's hint, in process, and ``POST /compensate/batch`` over
HTTP (no hints).

HTTP: uvicorn (one worker, as ``robopcs serve``) on a free loopback port with a fresh SQLite
database; the app is ``create_app()`` plus one trivial route ``POST /bench/noop`` (async,
matched before every other route, no auth, no database, returns ``{"ok": true}``: the target's
baseline) and, as in the earlier runs, ``POST /bench/noop-sync`` (a plain ``def``, after every
route) in the same process. One httpx client per thread,
keep-alive, ``--threads`` threads, the same request count against /compensate (kriging on
400 points, active model) and /bench/noop, alternated twice; throughput = requests / s.

Run: .venv/bin/python bench/latency.py [--previous bench/results/latency.json]
Writes bench/results/latency.json and bench/results/latency.md.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime as _dt
import json
import os
import platform
import sys
import threading
import time
from pathlib import Path
from typing import Any

# One BLAS thread for the whole bench (before numpy loads OpenBLAS): the hot path is
# single-threaded, and OpenBLAS workers left spinning by a fit count as this process's CPU
# time (threadpoolctl limits new work, not spinning threads). Fits are timed the same way.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import httpx
import numpy as np
from threadpoolctl import threadpool_limits

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "bench"))

from app.compensation import create_model, solver  # noqa: E402
from app.compensation.solver import NO_HINT, Hint, Plan  # noqa: E402
from app.kinematics import poses  # noqa: E402
from app.kinematics.model import KinematicModel  # noqa: E402
from app.kinematics.presets import PRESETS  # noqa: E402
from app.sim.scenarios import get_scenario, region_seed_joints  # noqa: E402

RESULTS = REPO / "bench" / "results"
KINDS = ("kriging", "elm", "idw", "kinematic", "hybrid")
SIZES = (400, 1000)
TARGETS = {
    "per_frame_us": 100.0,
    "no_hint_ratio": 1.25,
    "slower_than_previous": 1.10,
    "batch_10k_s": 1.0,
    "http_ratio": 0.8,
    "kriging_fit_400_s": 0.5,
}


def bench_app():  # type: ignore[no-untyped-def]
    """uvicorn factory: the service plus a trivial endpoint in the same process, as cheap
    as FastAPI makes one: ``async`` (no thread-pool hop), matched first (before the
    service's routes), no auth, no database, ``{"ok": true}``."""
    from app.main import create_app

    app = create_app()

    @app.post("/bench/noop", include_in_schema=False)
    async def noop() -> dict[str, bool]:
        return {"ok": True}

    app.router.routes.insert(0, app.router.routes.pop())

    # the baseline of the earlier runs: a plain ``def`` (thread-pool hop) after every route
    @app.post("/bench/noop-sync", include_in_schema=False)
    def noop_sync() -> dict[str, bool]:
        return {"ok": True}

    return app


def _data() -> dict[str, Any]:
    sc = get_scenario("elm2018")
    cell = sc.make_cell()
    region = sc.regions[0]
    seed = region_seed_joints(cell, region)
    q = cell.command(region.plan_poses, seed_joints_deg=seed)
    pw = cell.measure_tcp(q)
    preset = PRESETS[sc.robot_preset]
    kin = KinematicModel(preset.kinematics)
    T0 = poses.pose_to_matrix(preset.default_tool)
    nominal = kin.fk(q, T0)[:, :3, 3]
    err = poses.transform_points(np.linalg.inv(cell.world_T_base_nominal), pw) - nominal
    err -= err.mean(axis=0)
    return {
        "q": q,
        "nominal": nominal,
        "errors": err,
        "poses": region.plan_poses,
        "seed": seed,
        "kin": kin,
        "robot": preset.kinematics,
        "T0": T0,
        "tool_pose": preset.default_tool,
    }


def _fit(kind: str, d: dict[str, Any], n: int) -> tuple[Any, float]:
    m = create_model(kind, {}, kinematics=(d["robot"], d["T0"]))
    t = time.perf_counter()
    m.fit(d["q"][:n], d["nominal"][:n], d["errors"][:n])
    return m, time.perf_counter() - t


def _plan(model: Any, d: dict[str, Any]) -> Plan:
    return Plan.build(
        kin=d["kin"], T0=d["T0"], model=model, campaign_tool_T=d["T0"], model_id=1,
        correction_limit_mm=None,
    )  # fmt: skip


def _per_frame(plan: Plan, queries: list[list[float]], hint: Hint) -> dict:
    for pose in queries[:20]:
        solver.solve_one(plan, pose, hint)
    cpu, wall = [], []
    # One BLAS thread: the hot path is single-threaded, and OpenBLAS workers left spinning
    # by a preceding fit would count as this process's CPU time.
    with threadpool_limits(1):
        for _ in range(3):
            t, w = time.process_time(), time.perf_counter()
            outs = [solver.solve_one(plan, pose, hint) for pose in queries]
            cpu.append((time.process_time() - t) / len(queries))
            wall.append((time.perf_counter() - w) / len(queries))
    return {
        "cpu_us": round(min(cpu) * 1e6, 1),
        "wall_us": round(min(wall) * 1e6, 1),
        "iterations_mean": round(float(np.mean([o["iterations"] for o in outs])), 2),
        "outs": outs,
    }


def _previous_rows(previous: dict[str, Any] | None) -> dict[tuple[str, int], float]:
    if not previous:
        return {}
    return {(r["kind"], r["n_train"]): r["cpu_us"] for r in previous["in_process"]["rows"]}


def in_process(d: dict[str, Any], previous: dict[str, Any] | None) -> dict[str, Any]:
    queries = [p.tolist() for p in d["poses"][1000:1400]]
    hint = Hint(joints=d["seed"].tolist())
    before = _previous_rows(previous)
    rows = []
    for n in SIZES:
        for kind in KINDS:
            model, fit_s = _fit(kind, d, n)
            plan = _plan(model, d)
            hinted = _per_frame(plan, queries, hint)
            free = _per_frame(plan, queries, NO_HINT)
            row = {
                "kind": kind,
                "n_train": n,
                "input": model.input_space,
                "fit_s": round(fit_s, 3),
                "cpu_us": hinted["cpu_us"],
                "wall_us": hinted["wall_us"],
                "no_hint_cpu_us": free["cpu_us"],
                "no_hint_ratio": round(free["cpu_us"] / hinted["cpu_us"], 3),
                "iterations_mean": hinted["iterations_mean"],
                # the no-hint answer is the hinted one (one branch lies within the data)
                "no_hint_max_diff_joints_deg": float(
                    max(
                        np.abs(np.subtract(a["joints"], b["joints"])).max()
                        for a, b in zip(hinted["outs"], free["outs"], strict=True)
                    )
                ),
            }
            if (kind, n) in before:
                row["previous_cpu_us"] = before[(kind, n)]
                row["ratio_to_previous"] = round(row["cpu_us"] / before[(kind, n)], 3)
            rows.append(row)
            print(f"  {kind} n={n}: {row}", flush=True)
    return {"queries": len(queries), "rows": rows}


def batch(d: dict[str, Any]) -> tuple[dict[str, Any], list[list[float]]]:
    rng = np.random.default_rng(7)
    base = np.repeat(d["poses"], 5, axis=0)
    base[:, :3] += rng.uniform(-2.0, 2.0, (len(base), 3))
    P = base.tolist()
    out: dict[str, Any] = {"n": len(P)}
    hints = [Hint(joints=d["seed"].tolist())] * len(P)
    for kind in [k for k in ("kriging", "elm") if k in KINDS]:
        model, _ = _fit(kind, d, 1000)
        plan = _plan(model, d)
        solver.solve_batch(plan, P[:100])
        with threadpool_limits(1):  # as in _per_frame
            t, w = time.process_time(), time.perf_counter()
            res = solver.solve_batch(plan, P)
            cpu, wall = time.process_time() - t, time.perf_counter() - w
            t = time.process_time()
            hinted = solver.solve_batch(plan, P, hints)
            cpu_hinted = time.process_time() - t
        out[kind] = {
            "n_train": 1000,
            "cpu_s": round(cpu, 3),
            "wall_s": round(wall, 3),
            "hinted_cpu_s": round(cpu_hinted, 3),
            "refused": sum(1 for r in res if not isinstance(r, dict)),
            "hinted_refused": sum(1 for r in hinted if not isinstance(r, dict)),
        }
        # the batch answers as the single path does (no hint: the branch nearest the data)
        one = [solver.solve_one(plan, P[i]) for i in range(0, len(P), 500)]
        diffs = [
            np.abs(np.subtract(a["joints"], res[i]["joints"])).max()
            for a, i in zip(one, range(0, len(P), 500), strict=True)
            if isinstance(res[i], dict)
        ]
        out[kind]["max_abs_diff_vs_single_joints_deg"] = float(max(diffs))
        print(f"  batch {kind}: {out[kind]}", flush=True)
    return out, P


def _hammer(url: str, path: str, body: dict | None, key: str, n: int, threads: int) -> float:
    """Requests per second for ``n`` POSTs spread over ``threads`` keep-alive clients."""
    per = n // threads
    errors: list[str] = []

    def work() -> None:
        with httpx.Client(base_url=url, headers={"X-API-Key": key}, timeout=30.0) as c:
            for _ in range(per):
                r = c.post(path, json=body)
                if r.status_code != 200:
                    errors.append(r.text[:200])

    ts = [threading.Thread(target=work) for _ in range(threads)]
    t = time.perf_counter()
    for th in ts:
        th.start()
    for th in ts:
        th.join()
    dt = time.perf_counter() - t
    if errors:
        raise RuntimeError(f"{len(errors)} failed requests on {path}: {errors[0]}")
    return per * threads / dt


def over_http(d: dict[str, Any], batch_poses: list[list[float]], n: int, threads: int) -> dict:
    from accuracy import local_server  # bench/accuracy.py: uvicorn + SQLite in a temp dir

    from app.adapters.tracker_client import TrackerClient

    sc = get_scenario("elm2018")
    out: dict[str, Any] = {"requests": n, "threads": threads}
    env = {"ROBOPCS_RATE_LIMIT_PER_S": "0"}
    with contextlib.ExitStack() as stack:
        url, key = stack.enter_context(local_server(env, factory="bench.latency:bench_app"))
        client = stack.enter_context(TrackerClient(url, key, sc.make_cell(), sc))
        client.ensure_robot("bench-latency")
        client.calibrate_base()
        client.define_regions()
        region = sc.regions[0]
        camp = client.measure_campaign(region.name, indices=np.arange(400))
        model = client.train_model("kriging", [camp.id])
        client.activate_model(model["id"])
        pose = dict(zip("xyzabc", d["poses"][1500].tolist(), strict=True))
        body = {"pose": pose, "joints_hint": d["seed"].tolist()}
        path = f"/api/v1/robots/{client.robot_id}/compensate"
        _hammer(url, path, body, key, 200, threads)  # warm up (model load, key cache)
        _hammer(url, "/bench/noop", None, key, 200, threads)
        _hammer(url, "/bench/noop-sync", None, key, 200, threads)
        comp, noop, noop_sync = [], [], []
        for _ in range(2):
            comp.append(_hammer(url, path, body, key, n, threads))
            noop.append(_hammer(url, "/bench/noop", None, key, n, threads))
            noop_sync.append(_hammer(url, "/bench/noop-sync", None, key, n, threads))
        out["compensate_rps"] = round(float(np.mean(comp)), 1)
        out["noop_rps"] = round(float(np.mean(noop)), 1)
        out["ratio"] = round(out["compensate_rps"] / out["noop_rps"], 3)
        out["noop_sync_rps"] = round(float(np.mean(noop_sync)), 1)
        out["ratio_vs_sync"] = round(out["compensate_rps"] / out["noop_sync_rps"], 3)
        with httpx.Client(base_url=url, headers={"X-API-Key": key}, timeout=300.0) as c:
            body_b = {"poses": [dict(zip("xyzabc", p, strict=True)) for p in batch_poses]}
            t = time.perf_counter()
            r = c.post(f"{path}/batch", json=body_b)
            out["batch_10k_http_s"] = round(time.perf_counter() - t, 3)
            r.raise_for_status()
            res = r.json()["results"]
            out["batch_10k_http_refused"] = sum(1 for it in res if it.get("error"))
    print(f"  http: {out}", flush=True)
    return out


def markdown(res: dict[str, Any]) -> str:
    t = res["targets"]
    lines = [
        "# /compensate latency (bench/latency.py)",
        "",
        f"{res['date']}; `{res['command']}`; {res['machine']['cores']} cores, load average "
        f"{res['machine']['loadavg_start']} at start (a shared machine: CPU time is the "
        "figure to compare).",
        "",
        "In process, one frame (`solve_one`, 400 queries, best of 3): with the region seed "
        f"joints as hint, target <= {t['per_frame_us']:.0f} us; without a hint (the branch "
        f"nearest the training joints), target <= {t['no_hint_ratio']} x the hinted time; "
        f"previous = the run given by --previous, target <= {t['slower_than_previous']} x:",
        "",
        "| model | n train | input | fit (s) | CPU us/frame | wall us/frame | no hint: CPU us"
        " (ratio) | previous CPU us (ratio) | iterations |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in res["in_process"]["rows"]:
        prev = (
            f"{r['previous_cpu_us']} ({r['ratio_to_previous']})" if "previous_cpu_us" in r else "-"
        )
        lines.append(
            f"| {r['kind']} | {r['n_train']} | {r['input']} | {r['fit_s']} | {r['cpu_us']} | "
            f"{r['wall_us']} | {r['no_hint_cpu_us']} ({r['no_hint_ratio']}) | {prev} | "
            f"{r['iterations_mean']} |"
        )
    b = res["batch"]
    lines += [
        "",
        f"Batch of {b['n']} poses (`solve_batch`, 1000 training points), target "
        f"<= {t['batch_10k_s']} s:",
        "",
        "| model | no hints: CPU s | wall s | refused | hinted: CPU s | refused "
        "| max joint diff vs single path (deg) |",
        "|---|---|---|---|---|---|---|",
    ]
    for kind in [k for k in ("kriging", "elm") if k in b]:
        r = b[kind]
        lines.append(
            f"| {kind} | {r['cpu_s']} | {r['wall_s']} | {r['refused']} | {r['hinted_cpu_s']} | "
            f"{r['hinted_refused']} | {r['max_abs_diff_vs_single_joints_deg']:.1e} |"
        )
    h = res.get("http")
    if h:
        lines += [
            "",
            f"Over HTTP (uvicorn, 1 worker, SQLite; {h['threads']} keep-alive httpx clients, "
            f"{h['requests']} requests x 2 each), target ratio >= {t['http_ratio']}:",
            "",
            "| endpoint | requests/s |",
            "|---|---|",
            f"| POST /bench/noop (trivial: async, matched first) | {h['noop_rps']} |",
            f"| POST /bench/noop-sync (trivial: def, after every route) | {h['noop_sync_rps']} |",
            f"| POST /robots/{{id}}/compensate (kriging, 400 points) | {h['compensate_rps']} |",
            f"| ratio to the async noop (the target) | {h['ratio']} |",
            f"| ratio to the sync noop | {h['ratio_vs_sync']} |",
            f"| POST /compensate/batch, {b['n']} poses | {h['batch_10k_http_s']} s |",
        ]
    k = next(r for r in res["in_process"]["rows"] if r["kind"] == "kriging" and r["n_train"] == 400)
    lines += [
        "",
        f"Kriging fit on 400 points: {k['fit_s']} s (target <= {t['kriging_fit_400_s']} s).",
    ]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--previous", type=Path, help="latency.json of an earlier run to compare")
    ap.add_argument("--requests", type=int, default=2000)
    ap.add_argument("--threads", type=int, default=4)
    ap.add_argument("--no-http", action="store_true")
    ap.add_argument("--kinds", help="comma-separated model kinds (default: all)")
    ap.add_argument("--results-dir", type=Path, help="write latency.json/.md there instead")
    args = ap.parse_args(argv)
    global KINDS, RESULTS
    if args.kinds:
        KINDS = tuple(k for k in args.kinds.split(",") if k)
    if args.results_dir:
        RESULTS = args.results_dir
    cmd = "python bench/latency.py" + (f" --previous {args.previous}" if args.previous else "")
    res: dict[str, Any] = {
        "date": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "command": cmd,
        "machine": {
            "python": platform.python_version(),
            "numpy": np.__version__,
            "cores": os.cpu_count(),
            "loadavg_start": [round(x, 2) for x in os.getloadavg()],
        },
        "targets": TARGETS,
    }
    d = _data()
    previous = json.loads(args.previous.read_text()) if args.previous else None
    res["in_process"] = in_process(d, previous)
    res["batch"], P = batch(d)
    if not args.no_http:
        res["http"] = over_http(d, P, args.requests, args.threads)
    res["machine"]["loadavg_end"] = [round(x, 2) for x in os.getloadavg()]
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "latency.json").write_text(json.dumps(res, indent=2) + "\n")
    md = markdown(res)
    (RESULTS / "latency.md").write_text(md)
    print(md)
    return res


if __name__ == "__main__":
    main()
