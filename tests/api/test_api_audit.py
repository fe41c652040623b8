"""The audit log on a real database (SQLite, or ``ROBOPCS_TEST_DATABASE_URL``): JSON that is
always readable, batches as bounded summaries, and the durable spool (killed processes,
duplicates, torn lines, the byte bound, shutdown during an outage, batched fsync)."""

from __future__ import annotations

import hashlib
import json
import logging
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from sqlalchemy import create_engine, text

from app.db.migrate import upgrade
from app.db.models import AnalysisJob
from app.db.session import make_sessionmaker
from app.devserver import REPO
from app.services.audit import AuditSpool, encode_entry
from app.services.audit import spool as spool_module
from tests.api.test_api_compensate import CENTRE, _pose_at, _trained
from tests.api.test_api_migrations import _empty_database
from tests.helpers import make_robot

DEAD_DB = "postgresql+psycopg://postgres@127.0.0.1:1/none?connect_timeout=2"


def _entry(i: int, **extra: object) -> dict:
    return dict(
        robot_id=1,
        model_id=None,
        api_key_name="hmi",
        route="compensate",
        outcome="ok",
        code=None,
        request={"i": i},
        response={"pad": "x" * 200},
        **extra,
    )


def _stored(app) -> list[tuple[str, int]]:  # type: ignore[no-untyped-def]
    """(uuid, request i) of every audit row, in id order."""
    with app.state.engine.connect() as conn:
        rows = conn.execute(text("SELECT uuid, request FROM audit_log ORDER BY id")).all()
    out = []
    for uid, req in rows:
        req = json.loads(req) if isinstance(req, str) else req  # SQLite: JSON text
        out.append((str(uid).replace("-", ""), req.get("i")))
    return out


def _dead_spool(directory: Path, **kw: object) -> AuditSpool:
    """A spool whose database (an unreachable one) is down."""
    return AuditSpool(make_sessionmaker(create_engine(DEAD_DB)), directory=directory, **kw)


def _in_outage(spool: AuditSpool) -> AuditSpool:
    """``spool`` (of the test database) with that database down from now on."""
    spool._sessions = make_sessionmaker(create_engine(DEAD_DB))
    return spool


# --- JSON-safe everywhere -------------------------------------------------------------------


def test_exchange_with_a_lone_surrogate_key_keeps_the_audit_readable(client) -> None:
    """A lone surrogate or a NUL in an exchange block's key answered 200, was stored raw and
    made every GET /audit page including it a 500. The body guard now refuses such a key
    with a problem naming it, before anything is audited; the JSON-safe storage behind it is
    covered by the next test and by tests/unit/test_unit_json_safe.py."""
    robot = make_robot(client)
    url = f"/api/v1/pcs/840d/{robot['id']}/exchange"
    for raw, field in (
        ('{"r": {"\\ud800": 1}}', "\\ud800"),
        ('{"r": {"\\u0000": 1, "\\udfff\\ud800": 2}}', "r"),
    ):
        r = client.post(url, content=raw, headers={"content-type": "application/json"})
        assert r.status_code == 422, r.text
        assert r.headers["content-type"].startswith("application/problem+json")
        assert field in r.json()["detail"], r.text
    page = client.get("/api/v1/audit", params={"robot_id": robot["id"]})
    assert page.status_code == 200, page.text
    assert page.json()["entries"] == []  # refused before the exchange, so nothing audited
    assert client.get("/api/v1/audit", params={"limit": 1}).status_code == 200


def test_a_bad_row_stored_before_is_read_readably(client, app) -> None:
    """Rows written before the fix (raw escapes in the JSON text) read back escaped."""
    bad = '{"r": {"\\ud800": 1}, "s": "a\\u0000b"}'
    cast = "CAST(:j AS json)" if app.state.engine.dialect.name == "postgresql" else ":j"
    with app.state.engine.begin() as conn:
        conn.execute(
            text(
                "INSERT INTO audit_log (robot_id, at, route, outcome, request, response, uuid) "
                f"VALUES (NULL, CURRENT_TIMESTAMP, 'compensate', 'ok', {cast}, {cast}, :u)"
            ),
            {"j": bad, "u": "1" * 32},
        )
    r = client.get("/api/v1/audit")
    assert r.status_code == 200, r.text
    assert r.json()["entries"][0]["request"] == {"r": {"\\ud800": 1}, "s": "a\\u0000b"}


def test_every_json_column_is_stored_json_safe(app) -> None:
    bad = {"\ud800": [float("nan"), float("inf")], "note": "a\x00b", "big": 10**5000}
    with app.state.sessionmaker() as db:
        job = AnalysisJob(kind="tcp_uncertainty", params=bad, status="done", result=bad)
        db.add(job)
        db.commit()
        jid = job.id
    with app.state.engine.connect() as conn:
        raw = conn.execute(
            text("SELECT CAST(params AS TEXT) FROM analysis_jobs WHERE id = :i"), {"i": jid}
        ).scalar_one()

    def no_constants(name: str) -> None:
        raise AssertionError(f"{name} stored")

    stored = json.loads(raw, parse_constant=no_constants)  # no NaN, no Infinity
    assert stored == {
        "\\ud800": ["NaN", "Infinity"],
        "note": "a\\u0000b",
        "big": stored["big"],
    } and stored["big"].startswith("<integer of")
    with app.state.sessionmaker() as db:
        assert db.get(AnalysisJob, jid).result == stored  # type: ignore[union-attr]


# --- batches ----------------------------------------------------------------------------------


def test_a_batch_is_audited_as_a_bounded_summary(client) -> None:
    robot, m = _trained(client)
    client.post(f"/api/v1/models/{m['id']}/activate")
    url = f"/api/v1/robots/{robot['id']}/compensate/batch"
    base = _pose_at(CENTRE)
    rng = np.random.default_rng(1)
    poses = []
    for i in range(5_000):
        p = {k: v + float(rng.uniform(-1, 1)) for k, v in base.items()}
        poses.append({**p, "x": 9000.0} if i % 7 == 3 else p)
    raw = json.dumps({"poses": poses}).encode()
    r = client.post(url, content=raw, headers={"content-type": "application/json"})
    assert r.status_code == 200, r.text[:300]
    results = r.json()["results"]
    unreachable = sum(1 for it in results if it["error"] and it["error"]["code"] == "unreachable")
    assert unreachable == len(range(3, 5_000, 7))

    page = client.get("/api/v1/audit", params={"limit": 100})
    assert page.status_code == 200 and len(page.content) < 16_000, len(page.content)
    entry = page.json()["entries"][0]
    assert entry["route"] == "compensate/batch" and entry["outcome"] == "partial"
    assert entry["request"] == {
        "poses": 5_000,
        "model_id": None,
        "sha256": hashlib.sha256(raw).hexdigest(),
        "bytes": len(raw),
    }
    resp = entry["response"]
    assert resp["sha256"] == hashlib.sha256(r.content).hexdigest()
    assert resp["bytes"] == len(r.content) and resp["model_id"] == m["id"]
    assert resp["poses"] == 5_000 and resp["answered"] == 5_000 - sum(resp["refused"].values())
    assert resp["refused"]["unreachable"] == unreachable
    assert resp["runs"][:2] == [[None, 3], ["unreachable", 1]] and resp["runs_truncated"] > 0
    assert "results" not in resp


# --- the durable spool ------------------------------------------------------------------------

_KILLED = textwrap.dedent(
    """
    import os, signal, sys
    from app.db.session import make_engine, make_sessionmaker
    from app.services.audit import AuditSpool

    url, directory, n, flushed = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
    spool = AuditSpool(make_sessionmaker(make_engine(url)), directory=directory)
    def entry(i):
        return dict(robot_id=1, model_id=None, api_key_name="hmi", route="compensate",
                    outcome="ok", code=None, request={"i": i}, response={})
    for i in range(flushed):
        spool.record(**entry(i))
    assert spool.flush() == flushed
    for i in range(flushed, n):
        spool.record(**entry(i))
    print(spool.owner, flush=True)
    os.kill(os.getpid(), signal.SIGKILL)  # no clean shutdown, nothing flushed after
    """
)


def _killed_process(database_url: str, directory: Path, n: int, flushed: int = 0) -> str:
    """Run a process that records ``n`` entries (the first ``flushed`` of them stored),
    then is SIGKILLed; returns its owner name."""
    proc = subprocess.run(
        [sys.executable, "-c", _KILLED, database_url, str(directory), str(n), str(flushed)],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "PYTHONPATH": str(REPO)},
    )
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    return proc.stdout.strip()


def test_a_killed_process_spool_is_replayed_exactly_once(app, database_url, tmp_path) -> None:
    owner = _killed_process(database_url, tmp_path, n=300, flushed=120)
    assert _stored(app) and len(_stored(app)) == 120
    assert (tmp_path / f"{owner}.lock").exists()
    spool = AuditSpool(app.state.sessionmaker, directory=tmp_path)
    assert spool.adopt_dead() == 180  # the file was truncated after the flush
    assert spool.flush() == 180 and spool.pending == 0
    rows = _stored(app)
    assert sorted(i for _, i in rows) == list(range(300))
    assert len({u for u, _ in rows}) == 300
    assert sorted(os.listdir(tmp_path)) == []  # replayed: segments and lock removed
    spool.stop()


def test_replayed_duplicates_are_stored_once_and_a_torn_line_is_skipped(app, tmp_path) -> None:
    live = AuditSpool(app.state.sessionmaker, directory=tmp_path)
    uids = [live.record(**_entry(i)) for i in range(5)]
    assert live.flush() == 5
    live.stop()
    # a dead process's segment holding those 5 again (killed between the commit and the
    # truncation), 3 new ones and a line torn by the kill
    owner = live.owner.split("-", 1)[0] + "-host-1-deadbeef"
    lines = [
        encode_entry({**_entry(i), "uuid": u, "at": "2026-12-18T08:00:00+00:00"})
        for i, u in enumerate(uids)
    ]
    lines += [encode_entry({**_entry(i), "uuid": f"{i:032x}"}) for i in range(5, 8)]
    torn = encode_entry({**_entry(8), "uuid": f"{8:032x}"})[:40]
    (tmp_path / f"{owner}.00000001.jsonl").write_bytes(b"".join(lines) + torn)
    spool = AuditSpool(app.state.sessionmaker, directory=tmp_path)
    assert spool.adopt_dead() == 8
    spool.flush()
    assert sorted(i for _, i in _stored(app)) == list(range(8))
    assert spool.unreadable == 1 and spool.rejected == 0
    assert os.listdir(tmp_path) == []
    spool.stop()


def test_a_live_process_spool_is_not_adopted(app, tmp_path) -> None:
    alive = _dead_spool(tmp_path)
    alive.record(**_entry(0))
    other = _dead_spool(tmp_path)
    assert other.adopt_dead() == 0 and other.pending == 0
    # a spool of another database is never adopted either, even once its owner is gone
    foreign = AuditSpool(app.state.sessionmaker, directory=tmp_path)
    assert foreign.adopt_dead() == 0
    alive._sessions = app.state.sessionmaker  # the database is back
    alive.stop()
    assert [i for _, i in _stored(app)] == [0]


def test_the_spool_is_bounded_by_bytes_dropping_the_oldest(app, tmp_path, caplog) -> None:
    spool = _dead_spool(tmp_path, max_bytes=1024 * 1024)  # 16 segments of 64 KiB
    line = len(encode_entry({**_entry(0), "uuid": "0" * 32, "at": "x" * 32}))
    n = 3 * 1024 * 1024 // line
    with caplog.at_level(logging.ERROR, "robopcs.audit"):
        for i in range(n):
            spool.record(**_entry(i))
    on_disk = sum(p.stat().st_size for p in tmp_path.glob("*.jsonl"))
    assert on_disk <= 1024 * 1024 and spool.spool_bytes == on_disk
    assert spool.dropped > 0 and spool.pending + spool.dropped == n
    assert any("dropped" in r.message for r in caplog.records)
    spool._sessions = app.state.sessionmaker
    spool.flush()
    kept = [i for _, i in _stored(app)]
    assert kept == list(range(spool.dropped, n))  # the newest, in order
    spool.stop()


def test_stop_during_an_outage_leaves_the_spool_for_the_next_start(app, tmp_path, caplog) -> None:
    spool = _in_outage(AuditSpool(app.state.sessionmaker, directory=tmp_path))
    for i in range(40):
        spool.record(**_entry(i))
    with caplog.at_level(logging.WARNING, "robopcs.audit"):
        spool.stop()
    closing = [r.getMessage() for r in caplog.records if "spool closed" in r.getMessage()]
    assert closing and "0 entries stored this run, 40 left in" in closing[0], closing
    assert any(p.suffix == ".jsonl" for p in tmp_path.iterdir())
    nxt = AuditSpool(app.state.sessionmaker, directory=tmp_path, interval_s=0.05)
    nxt.start()  # replays at start
    nxt.stop()
    assert [i for _, i in _stored(app)] == list(range(40))
    assert os.listdir(tmp_path) == []


def test_fsync_is_batched_not_per_entry(app, tmp_path, monkeypatch) -> None:
    calls: list[int] = []
    real = os.fsync
    monkeypatch.setattr(spool_module.os, "fsync", lambda fd: (calls.append(fd), real(fd)))
    spool = _dead_spool(tmp_path)
    for i in range(200):
        spool.record(**_entry(i))
    assert calls == []  # record() writes, never syncs
    spool.sync()
    assert 1 <= len(calls) <= 2  # the segment, and the directory after its creation
    calls.clear()
    spool.sync()
    assert calls == []  # nothing written since
    spool._sessions = app.state.sessionmaker
    spool.stop()


def test_an_unwritable_spool_keeps_entries_in_memory(app, tmp_path) -> None:
    blocked = tmp_path / "not-a-dir"
    blocked.write_text("a file where the spool directory should be")
    spool = AuditSpool(app.state.sessionmaker, directory=blocked)
    for i in range(3):
        spool.record(**_entry(i))  # never raises: the answer must leave
    assert spool.disk_errors == 3 and spool.pending == 3
    assert spool.flush() == 3 and spool.pending == 0
    assert [i for _, i in _stored(app)] == [0, 1, 2]
    spool.stop()


def test_a_spool_file_deleted_behind_its_back_loses_nothing_while_it_lives(app, tmp_path) -> None:
    spool = _in_outage(AuditSpool(app.state.sessionmaker, directory=tmp_path))
    for i in range(4):
        spool.record(**_entry(i))
    for seg in tmp_path.glob("*.jsonl"):
        seg.unlink()  # a clean-up run by hand, say
    spool.sync()  # notices: the next entry goes to a new file, one a kill would not lose
    spool.record(**_entry(4))
    assert len(list(tmp_path.glob("*.jsonl"))) == 1
    spool._sessions = app.state.sessionmaker
    assert spool.flush() == 5 and spool.pending == 0 and spool.unreadable == 0
    assert [i for _, i in _stored(app)] == list(range(5))
    spool.stop()


# --- the migration --------------------------------------------------------------------------


def test_migration_0005_gives_existing_entries_unique_uuids(database_url, tmp_path) -> None:
    url, drop = _empty_database(database_url, tmp_path)
    try:
        upgrade(url, "0004")
        engine = create_engine(url)
        with engine.begin() as conn:
            for i in range(3):
                conn.execute(
                    text(
                        "INSERT INTO audit_log (at, route, outcome, request, response) "
                        "VALUES (CURRENT_TIMESTAMP, 'compensate', 'ok', :r, '{}')"
                    ),
                    {"r": json.dumps({"i": i})},
                )
        upgrade(url)
        with engine.connect() as conn:
            uids = [r[0] for r in conn.execute(text("SELECT uuid FROM audit_log"))]
        assert len(uids) == 3 and None not in uids and len(set(uids)) == 3
        with pytest.raises(Exception, match=r"(?i)unique|duplicate"), engine.begin() as conn:
            conn.execute(
                text(
                    "INSERT INTO audit_log (at, route, outcome, request, response, uuid) "
                    "VALUES (CURRENT_TIMESTAMP, 'compensate', 'ok', '{}', '{}', :u)"
                ),
                {"u": uids[0]},
            )
        engine.dispose()
    finally:
        drop()
