"""The OPC UA bridge end to end: an asyncua server modelling the NC's R parameters (node ids
``ns=2;s=/Channel/Parameter/R[u1,<n>]`` and ``R[u1,<first>,#<count>]``, Double writes without
timestamps only), a fake NC loop running a marked drilling program through the handshake
(write the request, R100 = 1, wait in 100 ms rounds, read the result, R100 = 0), and
``robopcs bridge opcua`` as a real process, killed and restarted in the middle."""

from __future__ import annotations

import asyncio
import os
import re
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from fastapi.testclient import TestClient
from sqlalchemy import create_engine, select
from sqlalchemy.orm import Session

from app.db.models import AuditEntry
from app.devserver import Running, start_python, stop_process
from app.kinematics.poses import pose_to_matrix
from app.main import create_app
from app.pcs import rparams
from app.pcs.bridge import Bridge, BridgeConfig, NCSimulator
from app.pcs.programs import Hole, drilling_program
from tests.api.test_api_compensate import _pose_at
from tests.api.test_api_models import _campaign_with_smooth_errors, _wait
from tests.api.test_api_pcs import WCS, geodesic_deg, ref_nc_to_kuka_T
from tests.conftest import ADMIN_KEY, _truncate, make_settings
from tests.helpers import make_robot, pose_matrix

pytestmark = pytest.mark.integration

N_HOLES = 8
KILL_AT = 4  # the bridge is killed after 4 answered points, before the 5th request
NC_WAIT_S = 60.0  # the fake NC's patience per point (a restarted bridge needs a few s)


def _marked(program: str) -> list[tuple[int, list[float]]]:
    """(H10 id, X Y Z A2 B2 C2) of the marked blocks, read with a plain regex."""
    out = []
    for line in program.splitlines():
        code = line.split(";")[0]
        m = re.search(r"\bH10=([0-9]+)", code)
        if m:
            vals = [
                float(re.search(rf"\b{w}=(-?[0-9.]+)", code).group(1))  # type: ignore[union-attr]
                for w in ("X", "Y", "Z", "A2", "B2", "C2")
            ]
            out.append((int(m.group(1)), vals))
    return out


def _setup(database_url: str) -> tuple[int, str, list[dict[str, float]], list[dict]]:
    """Robot with an active IDW model and a WCS; a marked program over holes near the
    campaign; the HMI route's answer (and /compensate's pose) for each of its requests."""
    _truncate(database_url)
    app = create_app(make_settings(database_url))
    try:
        with TestClient(app, headers={"X-API-Key": ADMIN_KEY}) as c:
            rid = make_robot(c)["id"]
            cid, _ = _campaign_with_smooth_errors(c, rid)
            r = c.post(
                "/api/v1/models", json={"robot_id": rid, "kind": "idw", "campaign_ids": [cid]}
            )
            m = _wait(c, r.json()["id"])
            assert m["status"] == "ready", m["error"]
            assert c.post(f"/api/v1/models/{m['id']}/activate").status_code == 200
            wcs = {"base_T_wcs": dict(zip("xyzabc", WCS, strict=True))}
            assert c.put(f"/api/v1/pcs/840d/{rid}/settings", json=wcs).status_code == 200
            rng = np.random.default_rng(3)
            holes = []
            for i in range(N_HOLES):
                q = np.array([20.0, -60.0, 70.0, 10.0, 50.0, -20.0]) + rng.uniform(-6, 6, 6)
                p = _pose_at(list(q))
                holes.append(Hole(i + 1, np.array([p[k] for k in "xyzabc"])))
            program = drilling_program("OPCUA_TEST", holes, base_T_wcs=pose_to_matrix(WCS))
            expected, compensated = [], []
            for seq, (pid, nc) in enumerate(_marked(program), start=1):
                blk = [1.0, float(seq), float(pid), *nc]
                out = c.post(f"/api/v1/pcs/840d/{rid}/exchange", json={"r": blk}).json()
                assert out["outcome"] == "ok", out
                expected.append({int(k): v for k, v in out["r"].items()})
                T = ref_nc_to_kuka_T(nc, WCS)
                from scipy.spatial.transform import Rotation

                abc = Rotation.from_matrix(T[:3, :3]).as_euler("ZYX", degrees=True)
                pose = dict(zip("xyzabc", [*T[:3, 3], *abc], strict=True))
                compensated.append(
                    c.post(f"/api/v1/robots/{rid}/compensate", json={"pose": pose}).json()
                )
    finally:
        app.state.engine.dispose()
    return rid, program, expected, compensated


async def nc_request(
    sim: NCSimulator, seq: int, pid: int, nc: list[float], *, timeout_s: float = NC_WAIT_S
) -> dict[int, float]:
    """One PCS_COMP.SPF round: request values, R100 = 1 last, wait in 100 ms rounds for
    R100 = 3 or < 0, read R100..R115, R100 = 0."""
    for n, v in zip(range(101, 109), [seq, pid, *nc], strict=True):
        await sim.set(n, float(v))
    await sim.set(100, 1.0)
    deadline = time.monotonic() + timeout_s
    while True:
        await asyncio.sleep(0.1)  # G4 F0.1 + STOPRE
        hs = sim.get(100)
        if hs == 3.0 or hs < 0:
            break
        assert time.monotonic() < deadline, f"no answer for seq {seq} (R100 = {hs})"
    out = {n: sim.get(n) for n in range(100, 116)}
    await sim.set(100, 0.0)
    return out


def _bridge_process(endpoint: str, robot_id: int, database_url: str, log: Path) -> Running:
    """``robopcs bridge opcua`` polling every 100 ms, in its own process group; its output
    goes to ``log`` (truncated: one file a process)."""
    env = {
        **os.environ,
        "ROBOPCS_DATABASE_URL": database_url,
        "ROBOPCS_LOG_LEVEL": "WARNING",
        "ROBOPCS_LOG_JSON": "false",
    }
    args = ["-m", "app.cli", "bridge", "opcua", "--endpoint", endpoint,
            "--robot-id", str(robot_id), "--poll-ms", "100"]  # fmt: skip
    return Running(start_python(args, env=env, log_path=log), log)


def test_marked_program_through_the_bridge_survives_a_kill(
    database_url: str, tmp_path: Path
) -> None:
    rid, program, expected, compensated = _setup(database_url)
    points = _marked(program)
    assert len(points) == N_HOLES
    bridges: list[Running] = []  # the first one and its restart, each with its own log

    async def run() -> tuple[list[dict[int, float]], NCSimulator]:
        sim = NCSimulator()
        await sim.start()
        try:
            bridges.append(_bridge_process(sim.endpoint, rid, database_url, tmp_path / "b0.log"))
            results = []
            for seq, (pid, nc) in enumerate(points, start=1):
                if seq == KILL_AT + 1:
                    bridges[0].proc.send_signal(signal.SIGKILL)
                    bridges[0].proc.wait(timeout=10)
                    writes_before = len(sim.writes)
                    task = asyncio.create_task(nc_request(sim, seq, pid, nc))
                    await asyncio.sleep(1.5)  # no bridge: the NC keeps waiting, R100 = 1
                    assert sim.get(100) == 1.0 and not task.done()
                    assert len(sim.writes) == writes_before
                    log = tmp_path / "b1.log"
                    bridges.append(_bridge_process(sim.endpoint, rid, database_url, log))
                    results.append(await task)
                else:
                    results.append(await nc_request(sim, seq, pid, nc))
            bridges[-1].proc.send_signal(signal.SIGTERM)  # graceful: flushes its audit spool
            assert bridges[-1].proc.wait(timeout=30) == 0, bridges[-1].log(3000)
            return results, sim
        finally:
            await sim.stop()

    try:
        results, sim = asyncio.run(run())
    finally:
        for b in bridges:
            stop_process(b.proc)  # already exited unless the test failed
    # every point answered, in order, with its own sequence number and the HMI route's values
    for seq, ((pid, _nc), got, want, comp) in enumerate(
        zip(points, results, expected, compensated, strict=True), start=1
    ):
        assert got[100] == 3.0 and got[101] == seq and got[102] == pid, got
        for n, v in want.items():
            assert abs(got[n] - v) < 1e-9, (seq, n, got[n], v)
        T = ref_nc_to_kuka_T([got[n] for n in range(109, 115)], WCS)
        T_want = pose_matrix([comp["pose"][k] for k in "xyzabc"])
        assert np.abs(T[:3, 3] - T_want[:3, 3]).max() < 1e-6
        assert geodesic_deg(T[:3, :3], T_want[:3, :3]) < 1e-6
        assert got[115] == 0.0  # a global model: no region number
    # the NC's write rules: Double, no timestamps, R100 alone in the last Write call
    assert sim.refused_writes == 0 and sim.writes
    assert all(w.source_timestamp is None and w.server_timestamp is None for w in sim.writes)
    calls: dict[int, list[str]] = {}
    for w in sim.writes:
        calls.setdefault(w.request, []).append(w.node_id)
    hs_node = rparams.opcua_r_node_id(100)
    ordered = list(calls.values())
    assert [ids for ids in ordered if hs_node in ids] == [[hs_node]] * N_HOLES
    assert all(hs_node in ordered[i + 1] for i, ids in enumerate(ordered) if hs_node not in ids)
    # the restarted bridge audited its answers (the killed one may lose its last 0.5 s)
    engine = create_engine(database_url)
    try:
        with Session(engine) as db:
            rows = db.scalars(select(AuditEntry).where(AuditEntry.route == "pcs/840d/exchange"))
            bridge_rows = [r for r in rows if r.request.get("source") == "opcua"]
    finally:
        engine.dispose()
    seqs = sorted(r.request["seq"] for r in bridge_rows)
    assert set(range(KILL_AT + 1, N_HOLES + 1)) <= set(seqs)
    assert all(r.outcome == "ok" and r.api_key_name == "opcua-bridge" for r in bridge_rows)


def test_stale_answers_are_dropped_and_the_bridge_reconnects() -> None:
    """In-process bridge with a compute that blocks until released (codec only, no model):
    the NC gives up on seq 1 and asks seq 2 meanwhile; the bridge must not answer seq 1.
    Then the NC's server goes away and comes back on the same port."""
    lay = rparams.DEFAULT_LAYOUT
    entered, release = threading.Event(), threading.Event()
    computed: list[int] = []

    def compute(blk):  # type: ignore[no-untyped-def]
        req = rparams.decode_request(lay, blk)
        computed.append(req.seq)
        if req.seq == 1:
            entered.set()
            release.wait(timeout=30)
        return rparams.encode_result(lay, req.seq, req.pose_nc + 0.5, 2)

    async def run() -> None:
        sim = NCSimulator()
        await sim.start()
        config = BridgeConfig(sim.endpoint, read_mode="nodes", backoff_min_s=0.2)
        bridge = Bridge(config, compute)
        task = asyncio.create_task(bridge.run())
        try:
            for n, v in zip(range(101, 109), [1, 11, 1, 2, 3, 4, 5, 6], strict=True):
                await sim.set(n, float(v))
            await sim.set(100, 1.0)
            while not entered.is_set():
                await asyncio.sleep(0.02)
            # the NC moves on: a new request (seq 2) while the bridge computes seq 1
            for n, v in zip(range(101, 109), [2, 12, 10, 20, 30, 40, 50, 60], strict=True):
                await sim.set(n, float(v))
            release.set()
            deadline = time.monotonic() + 20
            while sim.get(100) != 3.0:
                assert time.monotonic() < deadline, "seq 2 never answered"
                await asyncio.sleep(0.05)
            assert sim.get(101) == 2.0 and sim.get(115) == 2.0
            assert [sim.get(n) for n in range(109, 115)] == [10.5, 20.5, 30.5, 40.5, 50.5, 60.5]
            assert bridge.stats.dropped_stale == 1 and computed == [1, 2]
            seq_writes = [w.value for w in sim.writes if w.node_id.endswith("R[u1,101]")]
            assert seq_writes == [2.0]  # nothing was ever written for seq 1
            # the NC's OPC UA server restarts (same port): backoff, reconnect, answer
            port = sim.port
            await sim.stop()
            await asyncio.sleep(1.0)
            sim = NCSimulator(port=port)
            await sim.start()
            reply = await nc_request(sim, 3, 13, [1, 1, 1, 0, 0, 0], timeout_s=30)
            assert reply[100] == 3.0 and reply[101] == 3.0 and reply[109] == 1.5
            assert bridge.stats.connection_errors >= 1 and bridge.stats.connects >= 2
        finally:
            bridge.stop()
            await asyncio.wait_for(task, timeout=20)
            await sim.stop()

    asyncio.run(run())
