"""Security rules of the service, one test (at least) per rule.

Keys hashed at rest (SHA-256 of a random 256-bit token: docs/design.md, "API keys"), the
bootstrap key compared in constant time, a per-key token bucket on the hot routes (429 +
Retry-After), the body-size limit (413), CORS off unless configured, no key in any log line,
the audit log append-only for non-admins; and the outage rules that go with them (503 for a
write while the database is down, the spool and the caches keeping their last good state).
"""

from __future__ import annotations

import base64
import hashlib
import hmac
import io
import json
import logging
import secrets
from collections.abc import Iterator
from datetime import UTC, datetime, timedelta

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import create_engine, text
from sqlalchemy.exc import OperationalError

from app.api.ratelimit import TokenBuckets
from app.db.base import Base
from app.db.session import make_sessionmaker
from app.main import create_app
from app.observability import REDACTED, JsonFormatter, RedactSecrets, redact_headers
from app.services import keys as key_service
from app.services.audit import AuditSpool
from app.services.keys import KeyCache, Principal, authenticate, hash_key
from app.services.models import ModelCache
from tests.conftest import ADMIN_KEY, _truncate, make_settings
from tests.helpers import assert_problem, make_robot

ADMIN = {"X-API-Key": ADMIN_KEY}
# nothing listens on port 1: connecting is refused at once, as with a stopped server
DEAD_DB = "postgresql+psycopg://postgres@127.0.0.1:1/none?connect_timeout=2"


@pytest.fixture
def make_client(database_url: str) -> Iterator:  # type: ignore[type-arg]
    """A client factory for apps with overridden settings (rate limits, CORS, body size)."""
    made: list[tuple[TestClient, object]] = []

    def factory(url: str | None = None, raise_errors: bool = True, **overrides: object):  # type: ignore[no-untyped-def]
        if url is None:
            _truncate(database_url)
        application = create_app(make_settings(url or database_url, **overrides))
        c = TestClient(application, headers=ADMIN, raise_server_exceptions=raise_errors)
        c.__enter__()
        made.append((c, application))
        return c

    yield factory
    for c, application in made:
        c.__exit__(None, None, None)
        application.state.engine.dispose()  # type: ignore[attr-defined]


def _key(client: TestClient, name: str, role: str) -> dict:
    r = client.post("/api/v1/api-keys", json={"name": name, "role": role})
    assert r.status_code == 201, r.text
    return r.json()


# --- keys at rest and in comparison --------------------------------------------------------


def test_keys_hashed_at_rest_and_256_bit(client, app) -> None:
    made = _key(client, "hmi-rest", "hmi")
    token = made["key"]
    # 256 bits of randomness: the url-safe base64 body decodes to 32 bytes
    body = token.removeprefix("rpcs_")
    assert len(base64.urlsafe_b64decode(body + "=" * (-len(body) % 4))) == 32
    with app.state.engine.connect() as conn:
        stored = conn.execute(
            text("SELECT key_hash FROM api_keys WHERE id = :i"), {"i": made["id"]}
        ).scalar_one()
        # the token appears in no column of any table, in any form but its SHA-256
        dump = " ".join(
            str(row)
            for t in Base.metadata.sorted_tables
            for row in conn.execute(text(f"SELECT * FROM {t.name}"))
        )
    assert stored == hashlib.sha256(token.encode()).hexdigest()
    assert token not in dump and body not in dump
    assert client.get("/api/v1/robots", headers={"X-API-Key": token}).status_code == 200


def test_bootstrap_key_compared_in_constant_time(anon, monkeypatch) -> None:
    calls: list[tuple[str, str]] = []
    real = hmac.compare_digest

    def spy(a, b):  # type: ignore[no-untyped-def]
        calls.append((a, b))
        return real(a, b)

    monkeypatch.setattr(key_service.hmac, "compare_digest", spy)
    expected = hash_key(ADMIN_KEY)
    assert anon.get("/api/v1/robots", headers=ADMIN).status_code == 200
    wrong = "test-admin-key-0123456780"  # differs in the last character only
    assert_problem(anon.get("/api/v1/robots", headers={"X-API-Key": wrong}), 401)
    # both decisions went through compare_digest, on digests (fixed length), never the keys
    assert (hash_key(ADMIN_KEY), expected) in calls
    assert (hash_key(wrong), expected) in calls
    assert all(len(a) == len(b) == 64 for a, b in calls)


# --- rate limit ----------------------------------------------------------------------------


def test_token_bucket_refills_at_rate() -> None:
    now = [100.0]
    b = TokenBuckets(rate_per_s=4.0, burst=3, clock=lambda: now[0])
    assert [b.take("k").allowed for _ in range(4)] == [True, True, True, False]
    d = b.take("k")
    assert not d.allowed and d.retry_after_s == pytest.approx(0.25)  # one token = 1/rate
    now[0] += 0.25
    assert b.take("k").allowed and not b.take("k").allowed
    now[0] += 10.0  # refill caps at the burst
    assert sum(b.take("k").allowed for _ in range(10)) == 3
    assert b.take("other").allowed  # per key


def test_token_bucket_table_is_bounded() -> None:
    b = TokenBuckets(rate_per_s=1.0, burst=1, max_keys=100)
    for i in range(1000):
        b.take(f"made-up-{i}")
    assert len(b._buckets) == 100


def test_per_key_rate_limit_is_429_with_retry_after(make_client) -> None:
    c = make_client(rate_limit_per_s=0.5, rate_limit_burst=3)
    robot = make_robot(c)
    hmi = _key(c, "hmi-rl", "hmi")["key"]
    url = f"/api/v1/robots/{robot['id']}/compensate"
    body = {"pose": {"x": 1500, "y": 0, "z": 1500, "a": 0, "b": 90, "c": 0}}
    codes = [c.post(url, json=body, headers={"X-API-Key": hmi}).status_code for _ in range(3)]
    assert 429 not in codes  # within the burst (422: no active model)
    r = c.post(url, json=body, headers={"X-API-Key": hmi})
    assert_problem(r, 429, "rate limit")
    assert r.json()["code"] == "rate_limited"
    assert 1 <= int(r.headers["Retry-After"]) <= 2  # 1 token at 0.5/s: 2 s at most
    # the batch route and the 840D exchange share the key's bucket
    poses = {"poses": [body["pose"]]}
    assert c.post(f"{url}/batch", json=poses, headers={"X-API-Key": hmi}).status_code == 429
    exchange = f"/api/v1/pcs/840d/{robot['id']}/exchange"
    assert c.post(exchange, json={"r": {}}, headers={"X-API-Key": hmi}).status_code == 429
    # other keys and other routes are not affected
    assert c.post(url, json=body).status_code != 429
    assert c.get("/api/v1/robots", headers={"X-API-Key": hmi}).status_code == 200


def test_rate_limit_declared_and_can_be_turned_off(make_client) -> None:
    c = make_client(rate_limit_per_s=0)
    robot = make_robot(c)
    url = f"/api/v1/robots/{robot['id']}/compensate"
    body = {"pose": {"x": 1500, "y": 0, "z": 1500, "a": 0, "b": 90, "c": 0}}
    assert all(c.post(url, json=body).status_code == 422 for _ in range(250))
    spec = c.get("/openapi.json").json()["paths"]
    assert "429" in spec["/api/v1/robots/{robot_id}/compensate"]["post"]["responses"]
    assert "429" in spec["/api/v1/robots/{robot_id}/compensate/batch"]["post"]["responses"]


# --- body size, CORS -----------------------------------------------------------------------


def test_body_limit_is_413_declared_or_streamed(make_client) -> None:
    c = make_client(max_body_bytes=2000)
    robot = make_robot(c)
    camp = c.post("/api/v1/campaigns", json={"robot_id": robot["id"], "name": "big"}).json()
    url = f"/api/v1/campaigns/{camp['id']}/measurements"
    csv = "j1,j2,j3,j4,j5,j6,x,y,z\n" + "10,-60,70,10,50,-20,1500,0,1500\n" * 200
    assert len(csv) > 2000
    r = c.post(url, content=csv, headers={"content-type": "text/csv"})
    assert_problem(r, 413, "2000 bytes")

    def chunks() -> Iterator[bytes]:  # no Content-Length: counted while streaming
        yield b"j1,j2,j3,j4,j5,j6,x,y,z\n"
        for _ in range(100):
            yield b"10,-60,70,10,50,-20,1500,0,1500\n"

    r = c.post(url, content=chunks(), headers={"content-type": "text/csv"})
    assert_problem(r, 413, "2000 bytes")
    assert c.get(f"/api/v1/campaigns/{camp['id']}").json()["point_count"] == 0


def test_cors_absent_by_default(client) -> None:
    origin = {"Origin": "https://evil.example"}
    r = client.get("/api/v1/robots", headers=origin)
    assert r.status_code == 200 and "access-control-allow-origin" not in r.headers
    pre = client.options(
        "/api/v1/robots",
        headers={**origin, "Access-Control-Request-Method": "GET"},
    )
    assert "access-control-allow-origin" not in pre.headers


def test_cors_present_when_configured(make_client) -> None:
    c = make_client(cors_origins=["https://hmi.example"])
    pre = c.options(
        "/api/v1/robots",
        headers={
            "Origin": "https://hmi.example",
            "Access-Control-Request-Method": "GET",
            "Access-Control-Request-Headers": "x-api-key",
        },
    )
    assert pre.status_code == 200
    assert pre.headers["access-control-allow-origin"] == "https://hmi.example"
    assert "x-api-key" in pre.headers["access-control-allow-headers"].lower()
    r = c.get("/api/v1/robots", headers={"Origin": "https://hmi.example"})
    assert r.headers["access-control-allow-origin"] == "https://hmi.example"
    other = c.get("/api/v1/robots", headers={"Origin": "https://evil.example"})
    assert "access-control-allow-origin" not in other.headers


# --- logs ----------------------------------------------------------------------------------


def test_keys_never_in_logs(make_client, monkeypatch) -> None:
    c = make_client(raise_errors=False)
    buf = io.StringIO()
    logging.getLogger("robopcs").setLevel(logging.DEBUG)  # every line the service can write
    handler = logging.getLogger("robopcs").handlers[0]
    handler.setStream(buf)  # what the service writes to stderr ...
    handler.setFormatter(JsonFormatter())  # ... as JSON lines, the production default
    hmi = _key(c, "hmi-logs", "hmi")["key"]
    bad = "rpcs_" + secrets.token_urlsafe(32)
    odd = "not-a-robopcs-key-" + secrets.token_hex(8)
    for key in (ADMIN_KEY, hmi, bad, odd):
        h = {"X-API-Key": key}
        c.get("/api/v1/robots", headers=h)  # 200 or 401
        c.post("/api/v1/campaigns", json={"robot_id": 1, "name": "x"}, headers=h)  # 403 / 404
        c.get(f"/api/v1/robots/{key}", headers=h)  # the key in a path: 422
    # a failure whose message carries the key (a careless exception) is scrubbed too
    from app.services import robots as robot_service

    def boom(**_: object) -> None:
        raise RuntimeError(f"broken while holding {hmi} and {ADMIN_KEY}")

    monkeypatch.setattr(robot_service, "list_robots", boom)
    assert c.get("/api/v1/robots", headers={"X-API-Key": hmi}).status_code == 500
    out = buf.getvalue()
    assert "hmi-logs" in out and "bootstrap-admin" in out  # the key's *name* is logged
    assert "broken while holding" in out and REDACTED in out
    for key in (ADMIN_KEY, hmi, bad):
        assert key not in out
    assert odd not in out.replace(f"/api/v1/robots/{odd}", "")  # only as the path it was sent in


def test_redaction_helpers() -> None:
    hdrs = redact_headers([(b"x-api-key", b"rpcs_secret123456"), ("Accept", "text/csv")])
    assert hdrs == {"x-api-key": REDACTED, "Accept": "text/csv"}
    f = RedactSecrets(["bootstrap-secret"])
    assert f.scrub("a bootstrap-secret b rpcs_abcdefghijklmnop c") == (
        f"a {REDACTED} b {REDACTED} c"
    )


# --- audit log append-only -----------------------------------------------------------------


def test_audit_append_only_for_non_admins(client, anon) -> None:
    robot = make_robot(client)
    hmi = {"X-API-Key": _key(client, "hmi-audit", "hmi")["key"]}
    eng = {"X-API-Key": _key(client, "eng-audit", "engineer")["key"]}
    url = f"/api/v1/robots/{robot['id']}/compensate"
    body = {"pose": {"x": 1500, "y": 0, "z": 1500, "a": 0, "b": 90, "c": 0}}
    for _ in range(3):  # refused (no active model), and audited
        assert anon.post(url, json=body, headers=hmi).status_code == 422
    # no route modifies an entry; the only non-read route on the log is the admin prune
    paths = client.get("/openapi.json").json()["paths"]
    audit_ops = {(p, m) for p, ops in paths.items() if "audit" in p for m in ops}
    assert audit_ops == {("/api/v1/audit", "get"), ("/api/v1/audit", "delete")}
    future = (datetime.now(UTC) + timedelta(days=1)).isoformat()
    for who in (hmi, eng):
        for method in ("DELETE", "PUT", "PATCH", "POST"):
            r = anon.request(method, "/api/v1/audit", params={"before": future}, headers=who)
            assert r.status_code in (403, 405), (method, r.status_code)
    assert_problem(anon.get("/api/v1/audit", headers=hmi), 403, "hmi")
    before = client.get("/api/v1/audit").json()
    assert before["total"] == 3
    assert all(e["api_key_name"] == "hmi-audit" for e in before["entries"])
    # entries are unchanged by everything above
    assert client.get("/api/v1/audit").json()["entries"] == before["entries"]


def test_admin_prune_is_admin_only_and_audited(client) -> None:
    robot = make_robot(client)
    url = f"/api/v1/robots/{robot['id']}/compensate"
    body = {"pose": {"x": 1500, "y": 0, "z": 1500, "a": 0, "b": 90, "c": 0}}
    for _ in range(4):
        client.post(url, json=body)
    entries = client.get("/api/v1/audit").json()["entries"]
    assert len(entries) == 4
    cut = max(datetime.fromisoformat(e["at"]) for e in entries) + timedelta(microseconds=1)
    r = client.delete("/api/v1/audit", params={"before": cut.isoformat()})
    assert r.status_code == 200, r.text
    assert r.json()["deleted"] == 4
    left = client.get("/api/v1/audit").json()
    assert left["total"] == 1
    (entry,) = left["entries"]
    assert entry["route"] == "audit/prune" and entry["api_key_name"] == "bootstrap-admin"
    assert entry["response"] == {"deleted": 4} and entry["id"] == r.json()["audit_id"]


# --- the database down ---------------------------------------------------------------------


def test_write_with_database_down_is_503_with_reason(make_client) -> None:
    c = make_client(url=DEAD_DB)
    r = c.post("/api/v1/robots", json={"name": "r", "preset": "kuka-kr500-2830"})
    body = assert_problem(r, 503, "database unavailable", "not applied")
    assert body["code"] == "database_unavailable" and int(r.headers["Retry-After"]) > 0
    assert c.get("/health").status_code == 503


class _DownSession:
    def scalar(self, *_: object, **__: object) -> None:
        raise OperationalError("SELECT", {}, ConnectionRefusedError("refused"))

    def get(self, *_: object, **__: object) -> None:
        self.scalar()


def test_key_cache_keeps_last_good_principal_when_database_down() -> None:
    cache = KeyCache(ttl_s=0.0)  # every entry is already stale
    token = "rpcs_" + secrets.token_urlsafe(32)
    cache.put(hash_key(token), Principal("hmi-1", "hmi"))
    got = authenticate(db=_DownSession(), key=token, bootstrap_hash=None, cache=cache)  # type: ignore[arg-type]
    assert got == Principal("hmi-1", "hmi")
    with pytest.raises(OperationalError):  # a key never verified is not let in
        authenticate(db=_DownSession(), key="rpcs_unknown", bootstrap_hash=None, cache=cache)  # type: ignore[arg-type]
    cache.clear()  # what a revocation does: no stale fallback left
    with pytest.raises(OperationalError):
        authenticate(db=_DownSession(), key=token, bootstrap_hash=None, cache=cache)  # type: ignore[arg-type]


def test_active_model_cache_keeps_last_good_id_when_database_down() -> None:
    cache = ModelCache(active_ttl_s=0.0)
    cache._active[7] = (42, 0.0)
    assert cache.active_model_id(_DownSession(), 7) == 42  # type: ignore[arg-type]
    with pytest.raises(OperationalError):
        cache.active_model_id(_DownSession(), 8)  # type: ignore[arg-type]


def _entry(i: int, **extra: object) -> dict:
    return dict(
        robot_id=1,
        model_id=None,
        api_key_name="hmi",
        route="compensate",
        outcome="refused",
        code="no_active_model",
        request={"i": i},
        response={"status": 422},
        **extra,
    )


def test_audit_spool_keeps_entries_through_an_outage(app, database_url, tmp_path) -> None:
    dead = create_engine(DEAD_DB)
    spool = AuditSpool(make_sessionmaker(dead), directory=tmp_path)
    for i in range(1200):  # more than two batches
        spool.record(**_entry(i))
    assert spool.flush() == 0 and spool.pending == 1200 and spool.failures == 1
    dead.dispose()
    spool._sessions = app.state.sessionmaker  # the database is back
    assert spool.flush() == 1200 and spool.pending == 0
    with app.state.engine.connect() as conn:
        got = [r[0] for r in conn.execute(text("SELECT request FROM audit_log ORDER BY id"))]
    got = [json.loads(g) if isinstance(g, str) else g for g in got]  # SQLite: JSON text
    assert [g["i"] for g in got] == list(range(1200))  # all of them, in order


def test_audit_spool_one_bad_entry_does_not_block_the_log(app, tmp_path) -> None:
    spool = AuditSpool(app.state.sessionmaker, directory=tmp_path)
    spool.record(**_entry(0))
    bad = _entry(1)
    bad["route"] = None  # NOT NULL: the database refuses this one entry
    spool.record(**bad)
    spool.record(**_entry(2))
    assert spool.flush() == 2 and spool.pending == 0 and spool.rejected == 1
    with app.state.engine.connect() as conn:
        assert conn.execute(text("SELECT COUNT(*) FROM audit_log")).scalar_one() == 2


# --- the rate limit shared through Redis -----------------------------------------------------


def test_rate_limit_is_shared_across_replicas_through_redis(database_url: str) -> None:
    import os

    import redis

    url = os.environ.get("ROBOPCS_TEST_REDIS_URL", "redis://127.0.0.1:6379/0")
    namespace = f"robopcs-test-rl-{secrets.token_hex(4)}"
    _truncate(database_url)
    made = [
        create_app(
            make_settings(
                database_url,
                rate_limit_per_s=0.1,  # a 40 s window: the first answer may wait for kernels
                rate_limit_burst=4,
                rate_limit_redis_url=url,
                job_namespace=namespace,
            )
        )
        for _ in range(2)
    ]
    try:
        with TestClient(made[0], headers=ADMIN) as a, TestClient(made[1], headers=ADMIN) as b:
            robot = make_robot(a)
            hmi = {"X-API-Key": _key(a, "hmi-shared", "hmi")["key"]}
            path = f"/api/v1/robots/{robot['id']}/compensate"
            body = {"pose": {"x": 1500, "y": 0, "z": 1500, "a": 0, "b": 90, "c": 0}}
            codes = [(a if i % 2 else b).post(path, json=body, headers=hmi).status_code
                     for i in range(4)]  # fmt: skip
            assert 429 not in codes, codes  # the burst of 4, split over both replicas
            r = a.post(path, json=body, headers=hmi)
            assert_problem(r, 429, "rate limit")  # each replica alone would still allow it
            assert 1 <= int(r.headers["Retry-After"]) <= 40
            assert b.post(path, json=body, headers=hmi).status_code == 429
    finally:
        for application in made:
            application.state.engine.dispose()
        client = redis.Redis.from_url(url)
        for key in client.scan_iter(f"{namespace}:*"):
            client.delete(key)
        client.close()


def test_rate_limit_falls_back_to_the_process_when_redis_is_down(make_client) -> None:
    c = make_client(
        rate_limit_per_s=0.5, rate_limit_burst=2, rate_limit_redis_url="redis://127.0.0.1:1/0"
    )
    robot = make_robot(c)
    hmi = {"X-API-Key": _key(c, "hmi-fallback", "hmi")["key"]}
    url = f"/api/v1/robots/{robot['id']}/compensate"
    body = {"pose": {"x": 1500, "y": 0, "z": 1500, "a": 0, "b": 90, "c": 0}}
    codes = [c.post(url, json=body, headers=hmi).status_code for _ in range(3)]
    assert codes[:2] == [422, 422] and codes[2] == 429  # answered, and still limited


def test_token_bucket_charge_goes_below_zero_and_refills() -> None:
    now = [0.0]
    b = TokenBuckets(rate_per_s=2.0, burst=4, clock=lambda: now[0])
    assert b.take("k").allowed  # 3 left
    b.charge("k", 9.0)  # -6: admitted batch, the key now owes
    d = b.take("k")
    assert not d.allowed and d.retry_after_s == pytest.approx(3.5)  # (1 - -6) / 2
    now[0] = 3.5
    assert b.take("k").allowed
    assert not b.take("k").allowed


def test_a_batch_takes_a_token_per_batch_items_per_token(make_client) -> None:
    """A batch of n poses costs ceil(n / 10) tokens here: admitted whole, then the key
    waits; a batch within one token's items costs what a single request does."""
    c = make_client(rate_limit_per_s=0.5, rate_limit_burst=5, rate_limit_batch_items_per_token=10)
    robot = make_robot(c)
    hmi = _key(c, "hmi-batch", "hmi")["key"]
    url = f"/api/v1/robots/{robot['id']}/compensate"
    pose = {"x": 1500, "y": 0, "z": 1500, "a": 0, "b": 90, "c": 0}
    h = {"X-API-Key": hmi}
    r = c.post(f"{url}/batch", json={"poses": [pose] * 10}, headers=h)  # 1 token: 4 left
    assert r.status_code != 429, r.text
    r = c.post(f"{url}/batch", json={"poses": [pose] * 31}, headers=h)  # 4 tokens: 0 left
    assert r.status_code != 429, r.text
    r = c.post(url, json={"pose": pose}, headers=h)
    assert_problem(r, 429, "rate limit")
    assert int(r.headers["Retry-After"]) == 2  # one token at 0.5/s


def test_shared_limiter_charges_a_batch_in_redis() -> None:
    """In Redis the charge takes what the window has left: the next request is refused."""
    import asyncio
    import os

    import redis

    from app.api.ratelimit import SharedLimiter

    url = os.environ.get("ROBOPCS_TEST_REDIS_URL", "redis://127.0.0.1:6379/0")
    namespace = f"robopcs-test-charge-{secrets.token_hex(4)}"
    limiter = SharedLimiter(url, 0.1, 5, namespace=namespace, fallback=TokenBuckets(0.1, 5))

    async def run() -> list[bool]:
        first = (await limiter.take("k")).allowed
        await limiter.charge("k", 9.0)  # capped at the 4 left
        return [first, (await limiter.take("k")).allowed, (await limiter.take("other")).allowed]

    try:
        assert asyncio.run(run()) == [True, False, True]
        assert limiter.fallback._buckets == {}  # Redis answered: nothing counted in process
    finally:
        client = redis.Redis.from_url(url)
        for key in client.scan_iter(f"{namespace}:*"):
            client.delete(key)
        client.close()
