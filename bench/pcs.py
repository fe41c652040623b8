"""840D round-trip latency per point: the HMI exchange route (HTTP on loopback) and the OPC UA
bridge on loopback (simulated NC server + ``robopcs bridge opcua`` process + a fake NC loop).

Setup: a fresh SQLite database, a KR500 robot, an IDW model on 150 synthetic points (a smooth
error field around one configuration), a WCS; requests are desired frames near the training
data (every one compensated, none refused). The service runs under uvicorn in a subprocess.

* ``http_exchange``: POST /api/v1/pcs/840d/{id}/exchange with keep-alive, one point after the
  other (what an HMI does): request sent -> R values received.
* ``http_compensate``: the same frames, as base-frame poses, through POST
  /api/v1/robots/{id}/compensate: the compensation without the R-block and WCS handling.
* ``opcua_nc_100ms``: the NC side as PCS_COMP.SPF does it (R100 = 1, then G4 F0.1 + STOPRE
  rounds of 100 ms); the bridge polls R100 every 100 ms: R100 = 1 written -> R100 = 3 seen.
* ``opcua_nc_10ms``: the same with the NC checking every 10 ms, to show the bridge's own part
  (one 100 ms poll + read + compute + writes).

Run: ``.venv/bin/python bench/pcs.py [--points 60]`` (prints a markdown table, writes
bench/results/pcs.json).
"""

from __future__ import annotations

import argparse
import asyncio
import datetime as dt
import json
import os
import platform
import tempfile
import time
from pathlib import Path

import httpx
import numpy as np

from app import devserver
from app.db.migrate import upgrade
from app.kinematics.dh import fk_dh
from app.kinematics.poses import matrix_to_pose, pose_to_matrix
from app.kinematics.presets import PRESETS
from app.pcs.angles import kuka_pose_to_nc
from app.pcs.bridge import NCSimulator

REPO = Path(__file__).resolve().parents[1]
KEY = "bench-admin-key-0123456789"
CENTRE = np.array([20.0, -60.0, 70.0, 10.0, 50.0, -20.0])
WCS = [1500.0, -200.0, 800.0, 30.0, 0.0, 0.0]


def _setup(
    http: httpx.Client, rng: np.random.Generator
) -> tuple[int, list[list[float]], list[list[float]]]:
    """Robot, IDW model on a smooth synthetic error field, WCS; desired NC frames and the same
    frames as KUKA base-frame poses."""
    preset = PRESETS["kuka-kr500-2830"]
    tool = pose_to_matrix(preset.default_tool)
    rid = http.post("/api/v1/robots", json={"name": "kr500", "preset": preset.name}).json()["id"]
    joints = CENTRE + rng.uniform(-10, 10, (150, 6))
    nominal = fk_dh(preset.kinematics, joints, tool)[:, :3, 3]
    err = np.stack(
        [
            0.8 * np.sin(np.radians(joints[:, 0] * 3)),
            0.5 * np.cos(np.radians(joints[:, 1] * 2)),
            0.3 * np.sin(np.radians(joints[:, 2] + joints[:, 4])),
        ],
        axis=1,
    )
    cid = http.post("/api/v1/campaigns", json={"robot_id": rid, "name": "bench"}).json()["id"]
    pts = [
        {"joints": list(q), "measured": list(p)} for q, p in zip(joints, nominal + err, strict=True)
    ]
    http.post(f"/api/v1/campaigns/{cid}/measurements", json={"frame": "base", "points": pts})
    mid = http.post(
        "/api/v1/models", json={"robot_id": rid, "kind": "idw", "campaign_ids": [cid]}
    ).json()["id"]
    while http.get(f"/api/v1/models/{mid}").json()["status"] not in ("ready", "failed"):
        time.sleep(0.2)
    http.post(f"/api/v1/models/{mid}/activate").raise_for_status()
    wcs = {"base_T_wcs": dict(zip("xyzabc", WCS, strict=True))}
    http.put(f"/api/v1/pcs/840d/{rid}/settings", json=wcs).raise_for_status()
    q_test = CENTRE + rng.uniform(-7, 7, (400, 6))
    T = fk_dh(preset.kinematics, q_test, tool)
    kuka = [matrix_to_pose(t).tolist() for t in T]
    nc = [list(kuka_pose_to_nc(k, base_T_wcs=pose_to_matrix(WCS))) for k in kuka]
    return rid, nc, kuka


def _stats(ms: list[float]) -> dict[str, float]:
    a = np.asarray(ms)
    return {
        "n": len(a),
        "mean_ms": float(a.mean()),
        "p50_ms": float(np.percentile(a, 50)),
        "p99_ms": float(np.percentile(a, 99)),
        "max_ms": float(a.max()),
    }


def bench_http(http: httpx.Client, rid: int, nc: list[list[float]], n: int) -> dict:
    url = f"/api/v1/pcs/840d/{rid}/exchange"
    ms, codes = [], {}
    for seq, v in enumerate(nc[: n + 5], start=1):
        t0 = time.perf_counter()
        r = http.post(url, json={"r": [1.0, float(seq), float(seq), *v]})
        dt_ms = 1e3 * (time.perf_counter() - t0)
        code = r.json().get("code") or r.status_code
        if seq > 5:  # warm-up: model load, first IK
            ms.append(dt_ms)
            codes[code] = codes.get(code, 0) + 1
    return {**_stats(ms), "refused": len(ms) - codes.get(200, 0), "codes": codes}


def bench_http_compensate(http: httpx.Client, rid: int, kuka: list[list[float]], n: int) -> dict:
    """The same frames through POST /robots/{id}/compensate (base frame, no R block, no WCS):
    what the exchange costs beyond the compensation itself."""
    url = f"/api/v1/robots/{rid}/compensate"
    ms, codes = [], {}
    for k, pose in enumerate(kuka[: n + 5]):
        t0 = time.perf_counter()
        r = http.post(url, json={"pose": dict(zip("xyzabc", pose, strict=True))})
        dt_ms = 1e3 * (time.perf_counter() - t0)
        if k >= 5:
            ms.append(dt_ms)
            codes[r.status_code] = codes.get(r.status_code, 0) + 1
    return {**_stats(ms), "refused": len(ms) - codes.get(200, 0), "codes": codes}


async def _nc_points(sim: NCSimulator, nc: list[list[float]], n: int, nc_poll_s: float, seq0: int):
    ms, refused = [], 0
    for k, v in enumerate(nc[:n]):
        seq = seq0 + k
        for r, x in zip(range(101, 109), [seq, seq, *v], strict=True):
            await sim.set(r, float(x))
        t0 = time.perf_counter()
        await sim.set(100, 1.0)
        while True:
            await asyncio.sleep(nc_poll_s)
            hs = sim.get(100)
            if hs == 3.0 or hs < 0:
                break
        ms.append(1e3 * (time.perf_counter() - t0))
        refused += hs != 3.0 or sim.get(101) != seq
        await sim.set(100, 0.0)
    return ms, refused


def bench_opcua(env: dict[str, str], tmp: Path, rid: int, nc: list[list[float]], n: int) -> dict:
    """The OPC UA rows: ``robopcs bridge opcua`` (environment ``env``: the service's database)
    against the simulated NC, polled by the fake NC loop."""

    async def run() -> dict:
        sim = NCSimulator()
        await sim.start()
        proc = devserver.start_python(
            ["-m", "app.cli", "bridge", "opcua", "--endpoint", sim.endpoint,
             "--robot-id", str(rid), "--poll-ms", "100"],
            env=env, log_path=tmp / "bridge.log",
        )  # fmt: skip
        try:
            await _nc_points(sim, nc, 3, 0.1, 1)  # warm-up: connect, model load
            out = {}
            for name, poll, seq0 in (("opcua_nc_100ms", 0.1, 100), ("opcua_nc_10ms", 0.01, 1000)):
                ms, refused = await _nc_points(sim, nc[5:], n, poll, seq0)
                out[name] = {**_stats(ms), "refused": int(refused)}
            return out
        finally:
            devserver.stop_process(proc, timeout_s=30)
            await sim.stop()

    return asyncio.run(run())


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--points", type=int, default=60)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        db_url = f"sqlite:///{tmp / 'bench.db'}"
        upgrade(db_url)
        # the bridge runs with the service's environment: same database and settings
        env = devserver.service_env(db_url, admin_key=KEY, data_dir=tmp / "data")
        # rate limit off: one client sending back to back would meet /compensate's 100/s
        no_limit = {"ROBOPCS_RATE_LIMIT_PER_S": "0"}
        with devserver.server_process(db_url, admin_key=KEY, tmp=tmp, extra_env=no_limit) as srv:
            with httpx.Client(base_url=srv.url, headers={"X-API-Key": KEY}, timeout=30) as http:
                rid, nc, kuka = _setup(http, rng)
                rows = {
                    "http_exchange": bench_http(http, rid, nc, args.points * 3),
                    "http_compensate": bench_http_compensate(http, rid, kuka, args.points * 3),
                }
            rows.update(bench_opcua(env, tmp, rid, nc[200:], args.points))
    print("| path | n | mean ms | p50 ms | p99 ms | max ms | refused |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for name, r in rows.items():
        print(
            f"| {name} | {r['n']} | {r['mean_ms']:.1f} | {r['p50_ms']:.1f} | {r['p99_ms']:.1f} "
            f"| {r['max_ms']:.1f} | {r['refused']} |"
        )
    out = {
        "benchmark": "pcs",
        "date": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
        "machine": {
            "python": platform.python_version(),
            "cpus": os.cpu_count(),
            "platform": platform.platform(),
        },
        "setup": "KR500, IDW model on 150 synthetic points, SQLite, loopback, rate limit off; "
        "one keep-alive client, one request after the other; bridge polls "
        "R100 every 100 ms; NC loop polls every 100 ms (PCS_COMP.SPF) or 10 ms",
        "results": rows,
    }
    path = REPO / "bench" / "results" / "pcs.json"
    path.write_text(json.dumps(out, indent=2) + "\n")
    print(f"\nwrote {path.relative_to(REPO)}")


if __name__ == "__main__":
    main()
