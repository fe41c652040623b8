"""Fault tests against real uvicorn processes.

- PostgreSQL stopped while serving: on a PRIVATE PostgreSQL this test starts itself (initdb +
  pg_ctl in a temporary directory, docs/design.md: the machine's shared server is never stopped):
  /compensate and the 840D exchange keep answering from the cached active model, settings and
  key, a write gets 503 with a
  reason, and every audit entry queued during the outage reaches the database once it is back.
- the audit spool through an outage: the service stopped (SIGTERM) and killed (SIGKILL) while
  the database is down; after restarts every answer is in the audit log exactly once.
- the training worker killed mid-training: the job is failed with a reason, nothing of it is
  stored, and the next job runs.
- the service killed (SIGKILL) mid-upload: after a restart the campaign has no points or all.
- concurrent activations of one robot's models: no 5xx, exactly one active row, one of them;
  on SQLite and on PostgreSQL.
"""

from __future__ import annotations

import contextlib
import glob
import os
import shutil
import signal
import socket
import subprocess
import tempfile
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import httpx
import numpy as np
import pytest
from sqlalchemy import create_engine, text

from app.db.migrate import upgrade
from app.devserver import free_port, server_process, stop_process
from app.pcs import rparams
from app.pcs.angles import kuka_pose_to_nc
from tests.api.test_api_compensate import _pose_at
from tests.api.test_api_models import _campaign_with_smooth_errors, _wait
from tests.conftest import ADMIN_KEY, _truncate
from tests.helpers import KR500_TOOL, make_robot, random_joints, reference_tcp
from tests.integration.conftest import Server

POSE = _pose_at([22.0, -58.0, 72.0, 8.0, 48.0, -18.0])
HINT = [20.0, -60.0, 70.0, 10.0, 50.0, -20.0]


# --- a private PostgreSQL ------------------------------------------------------------------


def _pg_bindir() -> Path:
    found = sorted(glob.glob("/usr/lib/postgresql/*/bin/pg_ctl"))
    if not found:
        pytest.fail("no PostgreSQL binaries under /usr/lib/postgresql/*/bin")
    return Path(found[-1]).parent


@dataclass
class PrivatePostgres:
    """A throw-away cluster on a free port, socket and data in one temporary directory."""

    root: Path
    port: int
    bindir: Path

    @property
    def data(self) -> Path:
        return self.root / "data"

    def _run(self, *args: str, check: bool = True) -> subprocess.CompletedProcess[str]:
        cmd = [str(self.bindir / args[0]), *args[1:]]
        if os.geteuid() == 0:  # PostgreSQL refuses to run as root
            cmd = ["runuser", "-u", "postgres", "--", *cmd]
        return subprocess.run(cmd, check=check, capture_output=True, text=True, timeout=120)

    def init(self) -> None:
        self._run("initdb", "-D", str(self.data), "-U", "postgres", "-A", "trust", "--no-sync")

    def start(self) -> None:
        opts = (
            f"-p {self.port} -k {self.root} -c listen_addresses=127.0.0.1 "
            "-c fsync=off -c synchronous_commit=off -c full_page_writes=off"
        )
        self._run("pg_ctl", "-D", str(self.data), "-o", opts, "-l", str(self.root / "pg.log"),
                  "-w", "-t", "60", "start")  # fmt: skip

    def stop(self) -> None:
        self._run("pg_ctl", "-D", str(self.data), "-m", "fast", "-w", "stop", check=False)

    def url(self, db: str = "postgres") -> str:
        return f"postgresql+psycopg://postgres@127.0.0.1:{self.port}/{db}"

    def create_database(self, name: str) -> str:
        engine = create_engine(self.url(), isolation_level="AUTOCOMMIT")
        try:
            with engine.connect() as conn:
                conn.execute(text(f'DROP DATABASE IF EXISTS "{name}"'))
                conn.execute(text(f'CREATE DATABASE "{name}"'))
        finally:
            engine.dispose()
        upgrade(self.url(name))
        return self.url(name)


@pytest.fixture(scope="module")
def private_pg() -> Iterator[PrivatePostgres]:
    root = Path(tempfile.mkdtemp(prefix="robopcs-pg-"))
    if os.geteuid() == 0:
        shutil.chown(root, "postgres", "postgres")
    os.chmod(root, 0o700)
    pg = PrivatePostgres(root=root, port=free_port(), bindir=_pg_bindir())
    try:
        pg.init()
        pg.start()
        yield pg
    finally:
        pg.stop()
        shutil.rmtree(root, ignore_errors=True)


# --- servers -------------------------------------------------------------------------------


@contextlib.contextmanager
def running_server(
    database_url: str, tmp: Path, **env: str
) -> Iterator[tuple[subprocess.Popen[bytes], Server]]:
    """A uvicorn process on ``database_url`` (already migrated) with ``env`` added to its
    environment, killed with its group after; retried on another port if one was taken."""
    with contextlib.ExitStack() as stack:
        try:
            run = stack.enter_context(
                server_process(database_url, admin_key=ADMIN_KEY, tmp=tmp, extra_env=env)
            )
        except RuntimeError as exc:  # no attempt became healthy: fail, with the log's end
            pytest.fail(str(exc))
        yield run.proc, Server(run.url, ADMIN_KEY, run.log_path)


def _client(srv: Server, key: str = ADMIN_KEY) -> httpx.Client:
    return httpx.Client(base_url=srv.url, headers={"X-API-Key": key}, timeout=60.0)


def _trained_idw(c: httpx.Client) -> tuple[dict, dict]:
    robot = make_robot(c)
    cid, _ = _campaign_with_smooth_errors(c, robot["id"])
    r = c.post(
        "/api/v1/models", json={"robot_id": robot["id"], "kind": "idw", "campaign_ids": [cid]}
    )
    m = _wait(c, r.json()["id"])
    assert m["status"] == "ready", m["error"]
    return robot, m


def _audit_total(c: httpx.Client) -> int:
    return int(c.get("/api/v1/audit", params={"limit": 1}).json()["total"])


# --- PostgreSQL stopped while serving --------------------------------------------------------


def test_postgres_stopped_while_serving(private_pg: PrivatePostgres, tmp_path: Path) -> None:
    url = private_pg.create_database("outage")
    # short cache lifetimes, so the outage outlasts them and the last-good fallbacks answer
    with running_server(url, tmp_path, ROBOPCS_KEY_CACHE_TTL_S="0.5") as (_proc, srv):
        admin = _client(srv)
        robot, m = _trained_idw(admin)
        assert admin.post(f"/api/v1/models/{m['id']}/activate").status_code == 200
        hmi = _client(
            srv, admin.post("/api/v1/api-keys", json={"name": "hmi-1", "role": "hmi"}).json()["key"]
        )
        comp = f"/api/v1/robots/{robot['id']}/compensate"
        body = {"pose": POSE, "joints_hint": HINT}
        before = hmi.post(comp, json=body)
        assert before.status_code == 200, before.text
        # the 840D exchange of the same frame (default settings: ORIRPY, WCS = base frame)
        nc = kuka_pose_to_nc([POSE[k] for k in "xyzabc"]).tolist()
        exchange = f"/api/v1/pcs/840d/{robot['id']}/exchange"

        def block(seq: int) -> dict:
            lay = rparams.DEFAULT_LAYOUT
            r = rparams.request_block(lay, seq=seq, epoch=1, point_id=seq, pose_nc=nc)
            return {"r": {str(n): v for n, v in r.items()}}

        ex_before = admin.post(exchange, json=block(1))
        assert ex_before.status_code == 200 and ex_before.json()["outcome"] == "ok", ex_before.text
        sent = 2

        private_pg.stop()
        time.sleep(1.0)  # longer than the active-model (0.5 s) and key (0.5 s) cache TTLs
        assert admin.get("/health").status_code == 503
        answers = []
        for i in range(30):
            who = hmi if i % 2 else admin
            r = who.post(comp, json=body)
            assert r.status_code == 200, r.text
            answers.append(r.json())
        batch = hmi.post(f"{comp}/batch", json={"poses": [POSE, POSE]})
        assert batch.status_code == 200, batch.text
        # the exchange answers from the settings and model it kept, with the same R values
        for seq in range(2, 7):
            ex = admin.post(exchange, json=block(seq))
            assert ex.status_code == 200, ex.text
            assert ex.json()["outcome"] == "ok" and ex.json()["model_id"] == m["id"]
            got = [ex.json()["r"][str(n)] for n in range(109, 115)]
            want = [ex_before.json()["r"][str(n)] for n in range(109, 115)]
            assert np.allclose(got, want, atol=1e-9)
        sent += 31 + 5
        # the same model answers, with the same correction as before the outage
        assert {a["model_id"] for a in answers} == {m["id"]}
        for a in answers:
            assert np.allclose(a["correction"], before.json()["correction"], atol=1e-9)
        # a write is refused with a reason, not a 500
        r = admin.post("/api/v1/robots", json={"name": "during", "preset": "kuka-kr500-2830"})
        assert r.status_code == 503, r.text
        assert r.headers["content-type"].startswith("application/problem+json")
        assert r.json()["code"] == "database_unavailable" and "database" in r.json()["detail"]
        assert r.headers.get("Retry-After")
        # the outage's entries wait in the spool (its size is a metric: no database needed)
        time.sleep(0.6)  # one flush attempt after the last record
        metrics = admin.get("/metrics").text
        pending = [ln for ln in metrics.splitlines() if ln.startswith("robopcs_audit_pending ")]
        assert pending and float(pending[0].split()[1]) >= 36, pending

        private_pg.start()
        deadline = time.monotonic() + 30
        total = -1
        while time.monotonic() < deadline:
            with contextlib.suppress(httpx.HTTPError, ValueError, KeyError):
                total = _audit_total(admin)
                if total >= sent:
                    break
            time.sleep(0.25)
        assert total == sent, f"audit entries: {total} of {sent}\n{srv.log()}"
        entries = admin.get("/api/v1/audit", params={"limit": 1000}).json()["entries"]
        assert sorted(e["api_key_name"] for e in entries).count("hmi-1") == 1 + 15 + 1
        assert (
            admin.post(
                "/api/v1/robots", json={"name": "after", "preset": "kuka-kr500-2830"}
            ).status_code
            == 201
        )


# --- the audit spool: shut down and killed during an outage ---------------------------------


def _answer_in_outage(srv: Server, key: str, path: str, n: int) -> None:
    with _client(srv, key) as hmi:
        for _ in range(n):
            r = hmi.post(path, json={"pose": POSE, "joints_hint": HINT})
            assert r.status_code == 200, r.text


def _audit_rows(url: str) -> tuple[int, int, int]:
    """(rows, distinct uuids, rows of the hmi key) of the audit log."""
    engine = create_engine(url)
    try:
        with engine.connect() as conn:
            total, distinct = conn.execute(
                text("SELECT COUNT(*), COUNT(DISTINCT uuid) FROM audit_log")
            ).one()
            hmi = conn.execute(
                text("SELECT COUNT(*) FROM audit_log WHERE api_key_name = 'hmi-1'")
            ).scalar_one()
    finally:
        engine.dispose()
    return int(total), int(distinct), int(hmi)


def _wait_audit_total(c: httpx.Client, want: int, srv: Server) -> None:
    deadline, total = time.monotonic() + 30, -1
    while time.monotonic() < deadline:
        with contextlib.suppress(httpx.HTTPError, ValueError, KeyError):
            total = _audit_total(c)
            if total >= want:
                break
        time.sleep(0.25)
    assert total == want, f"audit entries: {total} of {want}\n{srv.log()}"


def test_audit_survives_shutdown_and_kill_during_an_outage(
    private_pg: PrivatePostgres, tmp_path: Path
) -> None:
    """Answers given while the database is down are in the spool before they leave: a
    SIGTERM leaves them there (and says so), a SIGKILL loses none; the next start replays
    them, each exactly once."""
    url = private_pg.create_database("spool")
    env = {"ROBOPCS_KEY_CACHE_TTL_S": "0.5"}  # the outage outlasts the caches
    n_term, n_kill = 40, 60
    spool_dir = tmp_path / "data" / "audit-spool"  # the servers share tmp_path/data
    with running_server(url, tmp_path, **env) as (proc, srv):
        admin = _client(srv)
        robot, m = _trained_idw(admin)
        assert admin.post(f"/api/v1/models/{m['id']}/activate").status_code == 200
        key = admin.post("/api/v1/api-keys", json={"name": "hmi-1", "role": "hmi"}).json()["key"]
        comp = f"/api/v1/robots/{robot['id']}/compensate"
        _answer_in_outage(srv, key, comp, 1)  # database up: key and model cached
        _wait_audit_total(admin, 1, srv)
        private_pg.stop()
        time.sleep(1.0)  # past the key and active-model cache lifetimes
        _answer_in_outage(srv, key, comp, n_term)
        stop_process(proc)  # SIGTERM: a clean shutdown, the database still down
        log = srv.log()
        assert f"{n_term} left in {spool_dir}" in log, log
    assert _audit_rows_when_up(private_pg, url) == (1, 1, 1)

    with running_server(url, tmp_path, **env) as (proc, srv):  # replays the first's spool
        admin = _client(srv)
        _wait_audit_total(admin, 1 + n_term, srv)
        _answer_in_outage(srv, key, comp, 1)
        _wait_audit_total(admin, 1 + n_term + 1, srv)
        private_pg.stop()
        time.sleep(1.0)
        _answer_in_outage(srv, key, comp, n_kill)
        with _client(srv, key) as hmi:
            r = hmi.post(f"{comp}/batch", json={"poses": [POSE, POSE]})
            assert r.status_code == 200, r.text
        os.killpg(proc.pid, signal.SIGKILL)  # right after the last answer: no shutdown
        proc.wait(timeout=10)
    private_pg.start()

    want = 1 + n_term + 1 + n_kill + 1
    with running_server(url, tmp_path, **env) as (_proc, srv):
        admin = _client(srv)
        _wait_audit_total(admin, want, srv)
        time.sleep(1.5)  # three more flush passes: nothing arrives twice
        assert _audit_total(admin) == want
    assert _audit_rows(url) == (want, want, want)
    assert sorted(p.name for p in spool_dir.iterdir()) == []  # all replayed, all removed


def _audit_rows_when_up(pg: PrivatePostgres, url: str) -> tuple[int, int, int]:
    pg.start()
    return _audit_rows(url)


# --- the worker killed mid-training ----------------------------------------------------------


def _children(pid: int) -> list[tuple[int, str]]:
    """(pid, command line) of the direct children of ``pid``, from /proc."""
    out = []
    for stat in glob.glob("/proc/[0-9]*/stat"):
        with contextlib.suppress(OSError, ValueError, IndexError):
            fields = Path(stat).read_text().rsplit(")", 1)[1].split()
            if int(fields[1]) == pid:
                child = int(Path(stat).parent.name)
                cmd = Path(f"/proc/{child}/cmdline").read_bytes().replace(b"\0", b" ").decode()
                out.append((child, cmd))
    return out


def _big_campaign(c: httpx.Client, robot_id: int, n: int) -> int:
    joints = random_joints(n, seed=5)
    measured = np.array([reference_tcp(list(q), KR500_TOOL) for q in joints])
    measured += np.random.default_rng(6).normal(0, 0.05, measured.shape)
    camp = c.post("/api/v1/campaigns", json={"robot_id": robot_id, "name": f"big{n}"}).json()
    r = c.post(
        f"/api/v1/campaigns/{camp['id']}/measurements",
        json={
            "frame": "base",
            "points": [
                {"joints": list(q), "measured": list(p)}
                for q, p in zip(joints, measured, strict=True)
            ],
        },
    )
    assert r.status_code == 201, r.text
    return int(camp["id"])


def test_worker_killed_mid_training(database_url: str, tmp_path: Path) -> None:
    _truncate(database_url)
    with running_server(database_url, tmp_path) as (proc, srv):
        c = _client(srv)
        robot = make_robot(c)
        big = _big_campaign(c, robot["id"], 900)  # kriging: several seconds of fit + CV
        r = c.post(
            "/api/v1/models",
            json={"robot_id": robot["id"], "kind": "kriging", "campaign_ids": [big]},
        )
        mid = r.json()["id"]
        deadline = time.monotonic() + 60
        while c.get(f"/api/v1/models/{mid}").json()["status"] != "running":
            assert time.monotonic() < deadline, "training never started"
            time.sleep(0.05)
        workers = [
            pid
            for pid, cmd in _children(proc.pid)
            if "multiprocessing" in cmd and "resource_tracker" not in cmd
        ]
        assert len(workers) == 1, _children(proc.pid)
        os.kill(workers[0], signal.SIGKILL)

        m = _wait(c, mid, timeout_s=30)
        assert m["status"] == "failed" and "worker died" in m["error"], m
        assert m["artifact_sha256"] is None and m["n_points"] is None and m["metrics"] is None
        # the next job gets a fresh worker
        small, _ = _campaign_with_smooth_errors(c, robot["id"], n=60)
        r = c.post(
            "/api/v1/models", json={"robot_id": robot["id"], "kind": "idw", "campaign_ids": [small]}
        )
        assert _wait(c, r.json()["id"], timeout_s=60)["status"] == "ready"
    engine = create_engine(database_url)
    try:
        with engine.connect() as conn:
            stored = conn.execute(
                text("SELECT artifact FROM error_models WHERE id = :i"), {"i": mid}
            ).scalar_one()
    finally:
        engine.dispose()
    assert stored is None


# --- the service killed mid-upload -----------------------------------------------------------


def _csv(n: int) -> bytes:
    """``n`` base-frame points; the measured values need only be plausible numbers here."""
    joints = random_joints(n, seed=9)
    measured = np.random.default_rng(9).uniform(-2000, 2000, (n, 3))
    rows = ["j1,j2,j3,j4,j5,j6,x,y,z"]
    rows += [",".join(f"{v:.4f}" for v in (*q, *p)) for q, p in zip(joints, measured, strict=True)]
    return ("\n".join(rows) + "\n").encode()


def _raw_post(srv: Server, path: str, body: bytes) -> socket.socket:
    """Send the whole request on a raw socket and return it without reading the answer."""
    host, port = srv.url.removeprefix("http://").split(":")
    s = socket.create_connection((host, int(port)), timeout=30)
    head = (
        f"POST {path} HTTP/1.1\r\nHost: {host}\r\nX-API-Key: {srv.admin_key}\r\n"
        f"Content-Type: text/csv\r\nContent-Length: {len(body)}\r\n\r\n"
    ).encode()
    s.sendall(head + body)
    return s


def _points(database_url: str, campaign_id: int) -> int:
    engine = create_engine(database_url)
    try:
        with engine.connect() as conn:
            return int(
                conn.execute(
                    text("SELECT COUNT(*) FROM measurements WHERE campaign_id = :c"),
                    {"c": campaign_id},
                ).scalar_one()
            )
    finally:
        engine.dispose()


def test_service_killed_mid_upload(database_url: str, tmp_path: Path) -> None:
    _truncate(database_url)
    n = 20_000
    body = _csv(n)
    fractions = (0.25, 0.7)  # of a whole upload's duration: receiving or parsing, storing
    # each server is killed during an upload; the next one (the restart) checks that campaign
    with contextlib.ExitStack() as stack:
        proc, srv = stack.enter_context(running_server(database_url, tmp_path))
        c = _client(srv)
        robot = make_robot(c)
        camps = [
            c.post("/api/v1/campaigns", json={"robot_id": robot["id"], "name": f"u{i}"}).json()
            for i in range(len(fractions) + 1)
        ]
        t0 = time.perf_counter()  # how long a whole upload takes here, to kill inside it
        r = c.post(
            f"/api/v1/campaigns/{camps[0]['id']}/measurements",
            params={"frame": "base"},
            content=body,
            headers={"content-type": "text/csv"},
        )
        full_s = time.perf_counter() - t0
        assert r.status_code == 201, r.text
        assert _points(database_url, camps[0]["id"]) == n
    for fraction, camp in zip(fractions, camps[1:], strict=True):
        with running_server(database_url, tmp_path) as (proc, srv):
            if fraction != fractions[0]:
                previous = camps[camps.index(camp) - 1]["id"]
                got = _client(srv).get(f"/api/v1/campaigns/{previous}").json()["point_count"]
                assert got in (0, n), got
            sock = _raw_post(srv, f"/api/v1/campaigns/{camp['id']}/measurements?frame=base", body)
            time.sleep(fraction * full_s)
            os.killpg(proc.pid, signal.SIGKILL)  # no answer, no clean shutdown
            proc.wait(timeout=10)
            sock.settimeout(5)
            with contextlib.suppress(OSError):
                answer = sock.recv(100)
                assert not answer.startswith(b"HTTP/1.1 201"), "the upload finished before the kill"
            sock.close()
        assert _points(database_url, camp["id"]) in (0, n), fraction
    with running_server(database_url, tmp_path) as (_proc, srv):  # restarted after the last kill
        c = _client(srv)
        for camp in camps[1:]:
            got = c.get(f"/api/v1/campaigns/{camp['id']}/measurements", params={"limit": 1}).json()
            assert (
                got["total"] in (0, n)
                and c.get(f"/api/v1/campaigns/{camp['id']}").json()["point_count"] == got["total"]
            )


# --- concurrent activations ------------------------------------------------------------------


@pytest.mark.parametrize("engine_kind", ["sqlite", "postgresql"])
def test_concurrent_activation_races(
    engine_kind: str, private_pg: PrivatePostgres, tmp_path: Path
) -> None:
    if engine_kind == "sqlite":
        url = f"sqlite:///{tmp_path / 'race.db'}"
        upgrade(url)
    else:
        url = private_pg.create_database("race")
    with running_server(url, tmp_path) as (_proc, srv):
        c = _client(srv)
        robot = make_robot(c)
        cid, _ = _campaign_with_smooth_errors(c, robot["id"], n=40)
        ids = [
            c.post(
                "/api/v1/models",
                json={"robot_id": robot["id"], "kind": "idw", "campaign_ids": [cid]},
            ).json()["id"]
            for _ in range(6)
        ]
        assert all(_wait(c, i)["status"] == "ready" for i in ids)

        threads = 24
        barrier = threading.Barrier(threads)
        statuses: list[int] = []
        lock = threading.Lock()

        def activate(k: int) -> None:
            with _client(srv) as own:
                barrier.wait()
                r = own.post(f"/api/v1/models/{ids[k % len(ids)]}/activate")
            with lock:
                statuses.append(r.status_code)

        pool = [threading.Thread(target=activate, args=(k,)) for k in range(threads)]
        for t in pool:
            t.start()
        for t in pool:
            t.join(timeout=120)
        assert sorted(set(statuses)) == [200], statuses

        engine = create_engine(url)
        try:
            with engine.connect() as conn:
                rows = conn.execute(
                    text("SELECT model_id FROM active_models WHERE robot_id = :r"),
                    {"r": robot["id"]},
                ).all()
        finally:
            engine.dispose()
        assert len(rows) == 1 and rows[0][0] in ids
        assert c.get(f"/api/v1/robots/{robot['id']}/active-model").json()["model_id"] == rows[0][0]
