"""Shared fixtures. API tests run against SQLite by default, or the database named by
``ROBOPCS_TEST_DATABASE_URL`` (CI runs them once per database)."""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from hypothesis import settings
from sqlalchemy import create_engine, inspect, make_url, text

from app.config import Settings
from app.db.base import Base
from app.db.migrate import downgrade, upgrade
from app.main import create_app
from tests.helpers import HYPOTHESIS_PROFILE

# Hypothesis profiles, chosen by HYPOTHESIS_PROFILE: ``ci`` (make test and CI) runs every
# example a test asks for (tests.helpers.examples) and the library's default elsewhere;
# ``dev`` (the default) is a quick local run. Neither has a deadline: the machines are shared.
settings.register_profile("ci", deadline=None, print_blob=True)
settings.register_profile("dev", max_examples=20, deadline=None)
settings.load_profile(HYPOTHESIS_PROFILE)

ADMIN_KEY = "test-admin-key-0123456789"


def _reset(url: str) -> None:
    """Empty database at the head revision, whatever state an earlier run left."""
    engine = create_engine(url)
    try:
        if url.startswith("postgresql"):
            with engine.begin() as conn:
                conn.execute(text("DROP SCHEMA IF EXISTS public CASCADE"))
                conn.execute(text("CREATE SCHEMA public"))
        else:
            names = inspect(engine).get_table_names()
            if names:
                downgrade(url, "base")
    finally:
        engine.dispose()
    upgrade(url)


def _worker_database(url: str) -> str:
    """Under pytest-xdist each worker gets its own PostgreSQL database (``<name>_gw0``, ...,
    created on the same server when missing): the session fixture empties its database, so
    workers must not share one. SQLite files are per worker already (tmp_path_factory)."""
    worker = os.environ.get("PYTEST_XDIST_WORKER")
    if not worker or not url.startswith("postgresql"):
        return url
    u = make_url(url)
    name = f"{u.database}_{worker}"
    server = create_engine(u.set(database="postgres"), isolation_level="AUTOCOMMIT")
    try:
        with server.connect() as conn:
            exists = conn.scalar(text("SELECT 1 FROM pg_database WHERE datname = :n"), {"n": name})
            if not exists:
                conn.execute(text(f'CREATE DATABASE "{name}"'))
    finally:
        server.dispose()
    return u.set(database=name).render_as_string(hide_password=False)


@pytest.fixture(scope="session")
def database_url(tmp_path_factory: pytest.TempPathFactory) -> str:
    url = os.environ.get("ROBOPCS_TEST_DATABASE_URL")
    if not url:
        url = f"sqlite:///{tmp_path_factory.mktemp('db') / 'robopcs-test.db'}"
    url = _worker_database(url)
    _reset(url)
    return url


def _truncate(url: str) -> None:
    engine = create_engine(url)
    try:
        with engine.begin() as conn:
            tables = [t.name for t in reversed(Base.metadata.sorted_tables)]
            if url.startswith("postgresql"):
                conn.execute(text(f"TRUNCATE {', '.join(tables)} RESTART IDENTITY CASCADE"))
            else:
                for t in tables:
                    conn.execute(text(f"DELETE FROM {t}"))
    finally:
        engine.dispose()


_SPOOLS = Path(tempfile.mkdtemp(prefix="robopcs-test-audit-"))
atexit.register(shutil.rmtree, _SPOOLS, ignore_errors=True)


def make_settings(database_url: str, **overrides: object) -> Settings:
    # each app its own audit spool directory: a spool left by one test (a database outage
    # it simulates) must not be replayed by the next test's app into its database
    overrides.setdefault("audit_spool_dir", Path(tempfile.mkdtemp(dir=_SPOOLS)))
    return Settings(
        database_url=database_url,
        admin_key=ADMIN_KEY,
        log_json=False,
        log_level="WARNING",
        **overrides,
    )


@pytest.fixture
def app(database_url: str):  # type: ignore[no-untyped-def]
    _truncate(database_url)
    application = create_app(make_settings(database_url))
    yield application
    application.state.engine.dispose()


@pytest.fixture
def client(app) -> Iterator[TestClient]:  # type: ignore[no-untyped-def]
    with TestClient(app, headers={"X-API-Key": ADMIN_KEY}) as c:
        yield c


@pytest.fixture
def anon(app) -> Iterator[TestClient]:  # type: ignore[no-untyped-def]
    with TestClient(app) as c:
        yield c


def table_counts(app) -> dict[str, int]:  # type: ignore[no-untyped-def]
    """Row count per table: tests compare before/after a rejected request."""
    with app.state.engine.connect() as conn:
        return {
            t.name: int(conn.execute(text(f"SELECT COUNT(*) FROM {t.name}")).scalar_one())
            for t in Base.metadata.sorted_tables
        }


DATA = Path(__file__).parent / "data"


@pytest.fixture
def counts(app):  # type: ignore[no-untyped-def]
    return lambda: table_counts(app)
