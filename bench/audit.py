"""Cost of the durable audit spool: ``record()`` per entry, /compensate over HTTP, replay.

The durable spool (app/services/audit) appends every entry to a local file before the answer
leaves (one ``write``, fsync batched every second); the baseline is the spool it replaced,
which appended to a list in memory (lost on a kill) and flushed the same way. Rows:

1. ``record()`` in process, one call after the other, on a realistic /compensate entry
   (pose, joints, correction, predicted error at full precision): wall time per call
   (median, p99, mean) and CPU time per call, no background thread running, best of 3
   passes of ``--entries`` calls; then the CPU time per entry of one ``flush()`` of them
   into a SQLite database in a temporary directory (on the same disk as the data
   directory). The durable spool's line size is the sizing figure (bytes per entry).
2. /compensate over HTTP: two uvicorn servers (one worker each, SQLite, rate limit off)
   serving an active IDW model (400 simulated points), one with the durable spool and one
   with the baseline (``bench.audit:memory_app``), running at the same time; ``--requests``
   keep-alive requests to each, alternating between the two one request at a time (so both
   see the same load on a shared machine): latency median / p99 and the **server's** CPU
   time per request (/proc utime + stime).
3. Replay after an outage: ``--replay`` entries spooled while the database was down,
   then stored once it is back (entries/s), the catch-up rate of a restarted process.

Run: .venv/bin/python bench/audit.py [--entries 20000] [--requests 2000] [--replay 50000]
Writes bench/results/audit.json and bench/results/audit.md.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime as _dt
import json
import os
import platform
import sys
import tempfile
import threading
import time
from collections import deque
from pathlib import Path
from typing import Any

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import httpx
import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "bench"))

from sqlalchemy import create_engine  # noqa: E402

from app.db.base import utcnow  # noqa: E402
from app.db.migrate import upgrade  # noqa: E402
from app.db.session import make_engine, make_sessionmaker  # noqa: E402
from app.services.audit import AuditSpool, encode_entry  # noqa: E402

RESULTS = REPO / "bench" / "results"
DEAD_DB = "postgresql+psycopg://postgres@127.0.0.1:1/none?connect_timeout=2"


class MemorySpool(AuditSpool):
    """The baseline: the in-memory spool the durable one replaced (``record`` appends to a
    deque; a thread inserts batches, the same INSERT ... ON CONFLICT). Lost on a kill."""

    def __init__(self, sessions: Any, directory: Path, **kw: Any) -> None:
        super().__init__(sessions, directory=directory, **kw)  # never written
        self._queue: deque[dict[str, Any]] = deque()
        self._qlock = threading.Lock()

    def record(self, **entry: Any) -> str:
        entry.setdefault("at", utcnow())
        with self._qlock:
            self._queue.append(entry)
        return ""

    def flush(self) -> int:
        with self._qlock:
            chunk = list(self._queue)
            self._queue.clear()
        if chunk:
            import uuid

            for e in chunk:
                e.setdefault("uuid", uuid.uuid4().hex)
            self._insert([{c: e.get(c) for c in e} for e in chunk])
        return len(chunk)

    def _run_sync(self) -> None:  # nothing on disk
        self._stop.wait()


def memory_app():  # type: ignore[no-untyped-def]
    """uvicorn factory: the service with the baseline (in-memory) audit spool."""
    from app.main import create_app

    app = create_app()
    app.state.audit = MemorySpool(app.state.sessionmaker, app.state.settings.audit_spool_path)
    return app


def _entry(rng: np.random.Generator) -> dict[str, Any]:
    """A /compensate entry as the route records it (full-precision floats)."""
    pose = dict(zip("xyzabc", rng.uniform(-1500, 1500, 6).tolist(), strict=True))
    out = {
        "pose": dict(zip("xyzabc", rng.uniform(-1500, 1500, 6).tolist(), strict=True)),
        "correction": rng.normal(0, 0.5, 3).tolist(),
        "predicted_error": rng.normal(0, 0.5, 3).tolist(),
        "tool_change": None,
        "region": "region-1",
        "model_id": 3,
        "joints": rng.uniform(-90, 90, 6).tolist(),
        "iterations": 4,
    }
    return dict(
        robot_id=1,
        model_id=3,
        api_key_name="hmi-cell-1",
        route="compensate",
        outcome="ok",
        code=None,
        request={"pose": pose, "joints_hint": rng.uniform(-90, 90, 6).tolist()},
        response=out,
    )


def _record_pass(spool: AuditSpool, entries: list[dict[str, Any]]) -> dict[str, float]:
    """``record()`` of each entry (no background thread running: the call alone), then one
    ``flush()`` of them all into the database (what the flusher thread does)."""
    times = np.empty(len(entries))
    cpu0 = time.process_time()
    for i, e in enumerate(entries):
        t = time.perf_counter_ns()
        spool.record(**e)
        times[i] = time.perf_counter_ns() - t
    cpu = time.process_time() - cpu0
    cpu1 = time.process_time()
    stored = spool.flush()
    flush_cpu = time.process_time() - cpu1
    if stored != len(entries):
        raise RuntimeError(f"{stored} of {len(entries)} entries stored")
    n = len(entries)
    return {
        "median_us": float(np.median(times)) / 1e3,
        "p99_us": float(np.percentile(times, 99)) / 1e3,
        "mean_us": float(times.mean()) / 1e3,
        "cpu_us": cpu / n * 1e6,
        "flush_cpu_us": flush_cpu / n * 1e6,
    }


def in_process(n: int) -> dict[str, Any]:
    rng = np.random.default_rng(0)
    out: dict[str, Any] = {"entries": n}
    with tempfile.TemporaryDirectory(prefix="robopcs-bench-audit-") as tmp:
        url = f"sqlite:///{Path(tmp) / 'bench.db'}"
        upgrade(url)
        engine = make_engine(url)
        sessions = make_sessionmaker(engine)
        for name, make in (
            ("memory", lambda: MemorySpool(sessions, Path(tmp) / "unused")),
            ("durable", lambda: AuditSpool(sessions, directory=Path(tmp) / "spool")),
        ):
            spool = make()
            best: dict[str, float] | None = None
            for _ in range(3):
                res = _record_pass(spool, [_entry(rng) for _ in range(n)])
                if best is None or res["median_us"] < best["median_us"]:
                    best = res
            spool.stop()
            out[name] = {k: round(v, 2) for k, v in (best or {}).items()}
        engine.dispose()
    line = encode_entry({**_entry(rng), "uuid": "0" * 32, "at": utcnow()})
    out["line_bytes"] = len(line)
    print(f"  record(): {out}", flush=True)
    return out


def _cpu_s(pid: int) -> float:
    """utime + stime of ``pid`` and its children threads (/proc, clock ticks)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _interleaved(
    servers: dict[str, tuple[str, str, str]], body: dict, n: int
) -> dict[str, np.ndarray]:
    """``n`` requests to each server, alternating between them one request at a time (the
    order swapped every request), so both see the same load on a shared machine; latency of
    each request (s) per server."""
    names = list(servers)
    times = {name: np.empty(n) for name in names}
    clients = {
        name: httpx.Client(base_url=url, headers={"X-API-Key": key}, timeout=30.0)
        for name, (url, key, _path) in servers.items()
    }
    try:
        for i in range(n):
            for name in names if i % 2 == 0 else names[::-1]:
                t = time.perf_counter()
                r = clients[name].post(servers[name][2], json=body)
                times[name][i] = time.perf_counter() - t
                if r.status_code != 200:
                    raise RuntimeError(r.text[:300])
    finally:
        for c in clients.values():
            c.close()
    return times


def _server_pid(url: str) -> int:
    port = url.rsplit(":", 1)[1]
    for conn in Path("/proc/net/tcp").read_text().splitlines()[1:]:
        parts = conn.split()
        if parts[1].endswith(f":{int(port):04X}") and parts[3] == "0A":  # LISTEN
            inode = parts[9]
            for fd in Path("/proc").glob("[0-9]*/fd/*"):
                with contextlib.suppress(OSError):
                    if os.readlink(fd) == f"socket:[{inode}]":
                        return int(fd.parent.parent.name)
    raise RuntimeError("server process not found")


def over_http(n: int) -> dict[str, Any]:
    from accuracy import local_server  # bench/accuracy.py: uvicorn + SQLite in a temp dir

    from app.adapters.tracker_client import TrackerClient
    from app.sim.scenarios import get_scenario, region_seed_joints

    sc = get_scenario("elm2018")
    region = sc.regions[0]
    seed = region_seed_joints(sc.make_cell(), region)
    pose = dict(zip("xyzabc", region.plan_poses[1500].tolist(), strict=True))
    body = {"pose": pose, "joints_hint": seed.tolist()}
    env = {"ROBOPCS_RATE_LIMIT_PER_S": "0"}
    out: dict[str, Any] = {"requests": n}
    with contextlib.ExitStack() as stack:
        servers: dict[str, tuple[str, str, str]] = {}
        pids: dict[str, int] = {}
        for name, factory in (
            ("memory", "bench.audit:memory_app"),
            ("durable", "app.main:create_app"),
        ):
            url, key = stack.enter_context(local_server(env, factory=factory))
            client = stack.enter_context(TrackerClient(url, key, sc.make_cell(), sc))
            client.ensure_robot("bench-audit")
            client.calibrate_base()
            client.define_regions()
            camp = client.measure_campaign(region.name, indices=np.arange(400))
            model = client.train_model("idw", [camp.id])
            client.activate_model(model["id"])
            servers[name] = (url, key, f"/api/v1/robots/{client.robot_id}/compensate")
            pids[name] = _server_pid(url)
        _interleaved(servers, body, 200)  # warm up (model load, key cache)
        cpu0 = {name: _cpu_s(pid) for name, pid in pids.items()}
        times = _interleaved(servers, body, n)
        for name, pid in pids.items():
            t = times[name]
            out[name] = {
                "median_ms": round(float(np.median(t)) * 1e3, 3),
                "p99_ms": round(float(np.percentile(t, 99)) * 1e3, 3),
                "server_cpu_us": round((_cpu_s(pid) - cpu0[name]) / n * 1e6, 1),
            }
    print(f"  http: {out}", flush=True)
    return out


def replay(n: int) -> dict[str, Any]:
    """``n`` entries spooled during an outage, then replayed into SQLite."""
    rng = np.random.default_rng(1)
    with tempfile.TemporaryDirectory(prefix="robopcs-bench-audit-") as tmp:
        url = f"sqlite:///{Path(tmp) / 'bench.db'}"
        upgrade(url)
        engine = make_engine(url)
        live = make_sessionmaker(engine)
        spool = AuditSpool(live, directory=Path(tmp) / "spool")
        spool._sessions = make_sessionmaker(create_engine(DEAD_DB))  # the outage
        for _ in range(n):
            spool.record(**_entry(rng))
        size = spool.spool_bytes
        spool._sessions = live  # back
        t0 = time.perf_counter()
        stored = spool.flush()
        dt = time.perf_counter() - t0
        spool.stop()
        engine.dispose()
    out = {
        "entries": n,
        "stored": stored,
        "spool_bytes": size,
        "bytes_per_entry": round(size / n, 1),
        "replay_entries_per_s": round(stored / dt, 1),
    }
    print(f"  replay: {out}", flush=True)
    return out


def markdown(res: dict[str, Any]) -> str:
    r = res["record"]
    lines = [
        "# Audit spool cost (bench/audit.py)",
        "",
        f"{res['date']}; `{res['command']}`; {res['machine']['cores']} cores, load average "
        f"{res['machine']['loadavg_start']} at start (a shared machine: CPU time is the figure "
        "to compare).",
        "",
        f"`record()` of a /compensate entry, in process ({r['entries']} calls, best of 3; "
        f"the durable spool's line is {r['line_bytes']} bytes), then one `flush()` of them "
        "into SQLite (the flusher thread's work, off the request path):",
        "",
        "| spool | record() median us | p99 us | mean us | CPU us | flush CPU us / entry |",
        "|---|---|---|---|---|---|",
    ]
    for name in ("memory", "durable"):
        x = r[name]
        lines.append(
            f"| {name} | {x['median_us']} | {x['p99_us']} | {x['mean_us']} | {x['cpu_us']} | "
            f"{x['flush_cpu_us']} |"
        )
    h = res.get("http")
    if h:
        lines += [
            "",
            f"POST /compensate over HTTP (two uvicorn servers, 1 worker each, SQLite, IDW on "
            f"400 points; {h['requests']} keep-alive requests to each, alternating between "
            "them one request at a time):",
            "",
            "| spool | median ms | p99 ms | server CPU us / request |",
            "|---|---|---|---|",
        ]
        for name in ("memory", "durable"):
            x = h[name]
            lines.append(f"| {name} | {x['median_ms']} | {x['p99_ms']} | {x['server_cpu_us']} |")
    p = res["replay"]
    backlog = 100 * 86_400  # a 24 h outage at 100 answers/s
    lines += [
        "",
        f"Replay after an outage: {p['entries']} entries ({p['spool_bytes']} bytes, "
        f"{p['bytes_per_entry']} bytes each) stored at {p['replay_entries_per_s']} entries/s "
        "(SQLite).",
        "",
        f"The durable spool adds {r['durable']['median_us'] - r['memory']['median_us']:.1f} us "
        "to `record()` (median; one `write` to the page cache) and "
        f"{r['durable']['flush_cpu_us'] - r['memory']['flush_cpu_us']:.1f} us of the flusher "
        "thread's CPU per entry (it reads the spool back).",
    ]
    if h:
        m, d = h["memory"], h["durable"]
        lines[-1] += (
            f" Over HTTP it adds {d['median_ms'] - m['median_ms']:.2f} ms to the median and "
            f"{d['server_cpu_us'] - m['server_cpu_us']:.0f} us of server CPU per request "
            f"({(d['server_cpu_us'] / m['server_cpu_us'] - 1) * 100:.1f} %)."
        )
    lines += [
        "",
        f"Sizing: a 24 h outage at 100 answers/s spools {backlog / 1e6:.2f} million entries, "
        f"{backlog * p['bytes_per_entry'] / 1024**3:.2f} GiB (the default bound is 8 GiB), "
        f"replayed in {backlog / p['replay_entries_per_s'] / 60:.0f} minutes at this rate.",
    ]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--entries", type=int, default=20_000)
    ap.add_argument("--requests", type=int, default=2000)
    ap.add_argument("--replay", type=int, default=50_000)
    ap.add_argument("--no-http", action="store_true")
    args = ap.parse_args(argv)
    res: dict[str, Any] = {
        "date": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "command": " ".join(["python bench/audit.py", *(sys.argv[1:] if argv is None else argv)]),
        "machine": {
            "python": platform.python_version(),
            "cores": os.cpu_count(),
            "loadavg_start": [round(x, 2) for x in os.getloadavg()],
        },
    }
    res["record"] = in_process(args.entries)
    if not args.no_http:
        res["http"] = over_http(args.requests)
    res["replay"] = replay(args.replay)
    res["machine"]["loadavg_end"] = [round(x, 2) for x in os.getloadavg()]
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "audit.json").write_text(json.dumps(res, indent=2) + "\n")
    md = markdown(res)
    (RESULTS / "audit.md").write_text(md)
    print(md)
    return res


if __name__ == "__main__":
    main()
