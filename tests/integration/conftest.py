"""A real robopcs service under uvicorn in a subprocess, on a free loopback port.

The service uses the session database (``database_url`` of tests/conftest.py: SQLite by
default, ``ROBOPCS_TEST_DATABASE_URL`` for PostgreSQL), emptied first. The subprocess and its
process group (the training worker) are killed at teardown whatever happened.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

from app.devserver import local_server
from tests.conftest import ADMIN_KEY, _truncate


@dataclass(frozen=True)
class Server:
    url: str
    admin_key: str
    log_path: Path

    def log(self) -> str:
        return self.log_path.read_text(errors="replace")[-4000:]


@pytest.fixture(scope="module")
def server(database_url: str, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    _truncate(database_url)
    tmp = tmp_path_factory.mktemp("uvicorn")
    with local_server(database_url, admin_key=ADMIN_KEY, tmp=tmp) as (url, log_path):
        yield Server(url, ADMIN_KEY, log_path)
