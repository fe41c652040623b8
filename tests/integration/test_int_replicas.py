"""Scale-out: two API processes and one ``robopcs worker`` on one
PostgreSQL and the Redis job queue.

Own resources only: a fresh database ``robopcs_replicas_<hex>`` created here and dropped at
the end (never the shared ``test`` database), and a Redis key namespace
``robopcs-test-<hex>`` whose keys are deleted at the end. No skips: without PostgreSQL or
Redis (both run on the test machines and in CI) the test fails.

Checks: a job POSTed to either replica waits in Redis until a worker exists (no in-process
execution), the worker runs training and kinematic identification, an activation on API 1
is what API 2 compensates with within 1 s (ModelCache TTL 0.5 s), and a job whose worker
died mid-run is marked failed rather than run twice or left "running".
"""

from __future__ import annotations

import contextlib
import json
import os
import secrets
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import httpx
import numpy as np
import psycopg
import pytest
import redis
from sqlalchemy.engine import make_url

from app import devserver
from app.db.migrate import upgrade
from app.devserver import Running
from app.errors import ProblemError
from app.services.jobs import QUEUE_NAME, BrokerJobRunner, resolve_job
from app.services.training import run_training
from tests.api.test_api_compensate import CENTRE, _pose_at
from tests.api.test_api_models import PERTURBED, _campaign_with_smooth_errors
from tests.helpers import KR500_TOOL, make_robot, random_joints, reference_tcp, wait_done

pytestmark = pytest.mark.integration

ADMIN_KEY = "replicas-admin-key-0123456789"
PG_SERVER_URL = os.environ.get(
    "ROBOPCS_TEST_PG_SERVER_URL", "postgresql+psycopg://postgres@127.0.0.1:5432/postgres"
)
REDIS_URL = os.environ.get("ROBOPCS_TEST_REDIS_URL", "redis://127.0.0.1:6379/0")
#: Activation -> the other replica answers with the new model (the issue's bound).
PROPAGATION_BOUND_S = 1.0
#: SIGTERM -> exit; the worker's clean stop (exit code 0) is asserted, so give it time.
STOP_TIMEOUT_S = 20.0


@dataclass
class Cell:
    """One PostgreSQL database and one Redis namespace; ``extra_env`` (broker, namespace, log
    level) is what every process of the cell gets on top of :func:`devserver.service_env`."""

    database_url: str
    namespace: str
    extra_env: dict[str, str]
    tmp: Path
    redis: redis.Redis

    def api(self, name: str) -> contextlib.AbstractContextManager[Running]:
        """An API replica, healthy, for a ``with`` block (RuntimeError with its log if it never
        is: the fixture, and so the test, errors)."""
        return devserver.server_process(
            self.database_url,
            admin_key=ADMIN_KEY,
            tmp=self.tmp,
            extra_env=self.extra_env,
            name=name,
            stop_timeout_s=STOP_TIMEOUT_S,
        )

    def worker(self) -> Running:
        """A ``robopcs worker`` on the cell's database and queue; the caller stops it."""
        env = devserver.service_env(
            self.database_url,
            admin_key=ADMIN_KEY,
            data_dir=self.tmp / "data",
            extra_env=self.extra_env,
        )
        log_path = self.tmp / f"worker-{secrets.token_hex(2)}.log"
        proc = devserver.start_python(["-m", "app.cli", "worker"], env=env, log_path=log_path)
        return Running(proc, log_path)

    def queued_messages(self) -> list[dict]:
        raw = self.redis.hvals(f"{self.namespace}:{QUEUE_NAME}.msgs")
        return [json.loads(m) for m in raw]

    def started_jobs(self) -> int:
        return sum(1 for _ in self.redis.scan_iter(f"{self.namespace}:robopcs.started.*"))


@pytest.fixture(scope="module")
def cell(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Cell]:
    r = redis.Redis.from_url(REDIS_URL)
    try:
        r.ping()
    except redis.RedisError as exc:
        pytest.fail(f"Redis at {REDIS_URL} is required (CI runs it): {exc!r}")
    suffix = secrets.token_hex(4)
    server = make_url(PG_SERVER_URL)
    dbname = f"robopcs_replicas_{suffix}"
    admin_dsn = server.set(drivername="postgresql").render_as_string(hide_password=False)
    with psycopg.connect(admin_dsn, autocommit=True) as conn:
        conn.execute(f'CREATE DATABASE "{dbname}"')
    database_url = server.set(database=dbname).render_as_string(hide_password=False)
    namespace = f"robopcs-test-{suffix}"
    tmp = tmp_path_factory.mktemp("replicas")
    extra_env = {
        "ROBOPCS_LOG_LEVEL": "INFO",
        "ROBOPCS_JOB_BROKER_URL": REDIS_URL,
        "ROBOPCS_JOB_NAMESPACE": namespace,
    }
    try:
        upgrade(database_url)
        yield Cell(database_url, namespace, extra_env, tmp, r)
    finally:
        for key in r.scan_iter(f"{namespace}:*"):
            r.delete(key)
        with psycopg.connect(admin_dsn, autocommit=True) as conn:
            conn.execute(f'DROP DATABASE IF EXISTS "{dbname}" WITH (FORCE)')
        r.close()


@pytest.fixture(scope="module")
def replicas(cell: Cell) -> Iterator[tuple[Running, Running]]:
    with cell.api("api1") as api1, cell.api("api2") as api2:
        yield api1, api2


def _client(p: Running) -> httpx.Client:
    return httpx.Client(base_url=p.url, headers={"X-API-Key": ADMIN_KEY}, timeout=30)


def _wait(c: httpx.Client, url: str) -> dict:
    return wait_done(c, url, poll_s=0.1)


def _compensated_by(c: httpx.Client, robot_id: int) -> int:
    r = c.post(
        f"/api/v1/robots/{robot_id}/compensate",
        json={"pose": _pose_at([22.0, -58.0, 72.0, 8.0, 48.0, -18.0]), "joints_hint": CENTRE},
    )
    assert r.status_code == 200, r.text
    return int(r.json()["model_id"])


def test_job_refs_name_only_service_functions() -> None:
    assert resolve_job("app.services.training:run_training") is run_training
    for ref in ("os:system", "app.services.training:os", "app.services.training:Path", "x"):
        with pytest.raises((ValueError, ModuleNotFoundError)):
            resolve_job(ref)


def test_broker_down_is_503_and_the_row_is_marked() -> None:
    runner = BrokerJobRunner("redis://127.0.0.1:1/0", database_url="sqlite:///x.db")
    crashed: list[BaseException] = []
    with pytest.raises(ProblemError) as err:
        runner.submit(run_training, "sqlite:///x.db", 7, on_crash=crashed.append)
    assert err.value.status == 503 and err.value.code == "queue_down"
    assert len(crashed) == 1 and isinstance(crashed[0], redis.ConnectionError)
    with pytest.raises(ValueError, match="database URL"):  # the URL never goes to Redis
        runner.submit(run_training, "postgresql://u:secret@h/db", 7)
    runner.shutdown()


def test_train_on_one_replica_compensate_on_the_other(
    cell: Cell, replicas: tuple[Running, Running]
) -> None:
    api1, api2 = replicas
    with _client(api1) as c1, _client(api2) as c2:
        robot = make_robot(c1)
        rid = robot["id"]
        cid, _ = _campaign_with_smooth_errors(c1, rid)

        # no worker yet: the job waits in Redis (the replicas run nothing themselves)
        r = c1.post("/api/v1/models", json={"robot_id": rid, "kind": "idw", "campaign_ids": [cid]})
        assert r.status_code == 202, r.text
        model_a = r.json()["id"]
        messages = cell.queued_messages()
        assert len(messages) == 1
        assert messages[0]["args"] == ["app.services.training:run_training", [model_a]]
        assert cell.database_url not in json.dumps(messages)
        time.sleep(1.0)
        assert c2.get(f"/api/v1/models/{model_a}").json()["status"] == "queued"

        worker = cell.worker()
        try:
            m = _wait(c2, f"/api/v1/models/{model_a}")
            assert m["status"] == "ready", (m["error"], worker.log())
            assert cell.started_jobs() == 1 and cell.queued_messages() == []
            assert c1.post(f"/api/v1/models/{model_a}/activate").status_code == 200
            deadline = time.monotonic() + 10
            while _compensated_by(c2, rid) != model_a:
                assert time.monotonic() < deadline, "API 2 never used model A"
                time.sleep(0.02)

            # a second model, trained through API 2, activated on API 1
            r = c2.post(
                "/api/v1/models",
                json={"robot_id": rid, "kind": "kriging", "campaign_ids": [cid]},
            )
            model_b = r.json()["id"]
            assert _wait(c1, f"/api/v1/models/{model_b}")["status"] == "ready"
            assert _compensated_by(c2, rid) == model_a  # API 2 has A cached
            assert c1.post(f"/api/v1/models/{model_b}/activate").status_code == 200
            activated = time.monotonic()
            while (seen := _compensated_by(c2, rid)) != model_b:
                assert seen == model_a
                assert time.monotonic() - activated < PROPAGATION_BOUND_S + 5, "never switched"
                time.sleep(0.01)
            elapsed = time.monotonic() - activated
            assert elapsed < PROPAGATION_BOUND_S, f"API 2 switched after {elapsed:.3f} s"
            assert _compensated_by(c1, rid) == model_b

            # kinematic identification goes through the broker too
            joints = random_joints(200, seed=41)
            true = [reference_tcp(list(q), KR500_TOOL, PERTURBED) for q in joints]
            ident = c2.post("/api/v1/campaigns", json={"robot_id": rid, "name": "ident"}).json()
            r = c2.post(
                f"/api/v1/campaigns/{ident['id']}/measurements",
                json={
                    "frame": "base",
                    "points": [
                        {"joints": list(q), "measured": list(p)}
                        for q, p in zip(joints, true, strict=True)
                    ],
                },
            )
            assert r.status_code == 201, r.text
            r = c2.post(
                f"/api/v1/robots/{rid}/kinematic-calibrations",
                json={"campaign_ids": [ident["id"]]},
            )
            assert r.status_code == 202, r.text
            cal = _wait(c1, f"/api/v1/robots/{rid}/kinematic-calibrations/{r.json()['id']}")
            assert cal["status"] == "ready", (cal["error"], worker.log())
            # noise-free geometric data: the identified model reproduces them
            assert cal["result"]["residual_after"]["rms"] < 1e-5
            assert cal["result"]["residual_before"]["rms"] > 1.0
            assert cell.started_jobs() == 3
        finally:
            devserver.stop_process(worker.proc, STOP_TIMEOUT_S)
        assert worker.proc.returncode == 0, worker.log()  # SIGTERM is a clean stop

        # a worker died mid-job: Redis hands its message back; it is failed, not rerun
        r = c1.post("/api/v1/models", json={"robot_id": rid, "kind": "idw", "campaign_ids": [cid]})
        model_c = r.json()["id"]
        (message,) = cell.queued_messages()
        cell.redis.set(f"{cell.namespace}:robopcs.started.{message['message_id']}", "1", ex=600)
        worker = cell.worker()
        try:
            m = _wait(c1, f"/api/v1/models/{model_c}")
        finally:
            devserver.stop_process(worker.proc, STOP_TIMEOUT_S)
        assert m["status"] == "failed" and "worker died" in m["error"], m
        assert m["metrics"] is None or not m["metrics"]
        # the active model is untouched by the failed job
        assert _compensated_by(c2, rid) == model_b
        assert np.isfinite(cal["result"]["condition_number"])
