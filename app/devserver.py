"""The service under uvicorn in a subprocess on a free loopback port, for the integration
tests and the benchmarks that talk to a real server (not used by the service itself).

Every subprocess started here gets its own process group: the training worker that uvicorn
spawns (and uvicorn's ``--workers`` children) live in it, so stopping the group leaves
nothing behind. Besides uvicorn, :func:`start_python` starts the other processes of a cell
(``robopcs worker``, ``robopcs bridge opcua``) with the same environment, so that several
processes can share one database, one data directory and one job queue.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import httpx

REPO = Path(__file__).resolve().parents[1]
START_TIMEOUT_S = 60.0
STOP_TIMEOUT_S = 15.0


@dataclass(frozen=True)
class Running:
    """A started subprocess: its handle, the file its output goes to, and its base URL
    (``http://127.0.0.1:<port>``) when it serves HTTP, else ``""``."""

    proc: subprocess.Popen[bytes]
    log_path: Path
    url: str = ""

    def log(self, chars: int = 4000) -> str:
        """The last ``chars`` characters of its output (for assertion messages)."""
        return self.log_path.read_text(errors="replace")[-chars:]


def free_port() -> int:
    """A loopback TCP port that was free a moment ago (another process may still take it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def service_env(
    database_url: str,
    *,
    admin_key: str,
    data_dir: Path,
    extra_env: Mapping[str, str | None] | None = None,
) -> dict[str, str]:
    """This process's environment plus the service settings; in ``extra_env`` a value
    overrides and ``None`` removes a variable (e.g. an inherited ``ROBOPCS_JOB_BROKER_URL``)."""
    env: dict[str, str | None] = {
        **os.environ,
        "ROBOPCS_DATABASE_URL": database_url,
        "ROBOPCS_ADMIN_KEY": admin_key,
        "ROBOPCS_DATA_DIR": str(data_dir),
        "ROBOPCS_LOG_LEVEL": "WARNING",
        "ROBOPCS_LOG_JSON": "false",
        **(extra_env or {}),
    }
    return {k: v for k, v in env.items() if v is not None}


def start_python(
    args: Sequence[str], *, env: Mapping[str, str], log_path: Path
) -> subprocess.Popen[bytes]:
    """Start ``python <args>`` (this interpreter) in the repository, in a new process group;
    stdout and stderr go to ``log_path`` (truncated)."""
    with log_path.open("wb") as log:
        return subprocess.Popen(
            [sys.executable, *args], cwd=REPO, env=dict(env), stdout=log,
            stderr=subprocess.STDOUT, start_new_session=True,
        )  # fmt: skip


def start_uvicorn(
    database_url: str,
    *,
    admin_key: str,
    data_dir: Path,
    log_path: Path,
    port: int,
    extra_env: Mapping[str, str | None] | None = None,
    factory: str = "app.main:create_app",
    workers: int | None = None,
) -> subprocess.Popen[bytes]:
    """Start ``uvicorn <factory> --factory`` on 127.0.0.1:``port`` (``--workers`` when
    given); output to ``log_path``."""
    env = service_env(database_url, admin_key=admin_key, data_dir=data_dir, extra_env=extra_env)
    args = ["-m", "uvicorn", factory, "--factory", "--host", "127.0.0.1", "--port", str(port),
            "--log-level", "warning", "--no-access-log"]  # fmt: skip
    if workers is not None:
        args += ["--workers", str(workers)]
    return start_python(args, env=env, log_path=log_path)


def wait_healthy(
    proc: subprocess.Popen[bytes], url: str, timeout_s: float = START_TIMEOUT_S
) -> bool:
    """True once ``url``/health answers 200; False if the process exits or time runs out."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            return False
        with contextlib.suppress(httpx.TransportError):
            if httpx.get(f"{url}/health", timeout=2.0).status_code == 200:
                return True
        time.sleep(0.1)
    return False


def stop_process(proc: subprocess.Popen[bytes], timeout_s: float = STOP_TIMEOUT_S) -> None:
    """SIGTERM (uvicorn and ``robopcs worker`` shut down cleanly, exit code 0), SIGKILL if it
    is still running after ``timeout_s`` seconds; then SIGKILL to the whole group."""
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=15)
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(proc.pid, signal.SIGKILL)


@contextlib.contextmanager
def server_process(
    database_url: str,
    *,
    admin_key: str,
    tmp: Path,
    extra_env: Mapping[str, str | None] | None = None,
    factory: str = "app.main:create_app",
    workers: int | None = None,
    name: str = "uvicorn",
    attempts: int = 3,
    start_timeout_s: float = START_TIMEOUT_S,
    stop_timeout_s: float = STOP_TIMEOUT_S,
) -> Iterator[Running]:
    """A healthy uvicorn for the ``with`` block, stopped (with its group) after it.

    Data directory ``tmp``/data, output in ``tmp``/``<name>-<port>.log``: several servers on
    one database and ``tmp`` (replicas) share the data directory and keep their own logs.
    Retries on another free port when the first one was taken before uvicorn could bind it;
    RuntimeError with the log's end when no attempt became healthy in ``start_timeout_s``.
    """
    log_path = tmp / f"{name}.log"
    for _attempt in range(attempts):
        port = free_port()
        log_path = tmp / f"{name}-{port}.log"
        proc = start_uvicorn(database_url, admin_key=admin_key, data_dir=tmp / "data",
                             log_path=log_path, port=port, extra_env=extra_env,
                             factory=factory, workers=workers)  # fmt: skip
        url = f"http://127.0.0.1:{port}"
        try:
            healthy = wait_healthy(proc, url, start_timeout_s)
        except BaseException:
            stop_process(proc)
            raise
        if healthy:
            try:
                yield Running(proc, log_path, url)
            finally:
                stop_process(proc, stop_timeout_s)
            return
        stop_process(proc)
    raise RuntimeError(
        f"{name} did not become healthy:\n{log_path.read_text(errors='replace')[-3000:]}"
    )


@contextlib.contextmanager
def local_server(
    database_url: str,
    *,
    admin_key: str,
    tmp: Path,
    extra_env: Mapping[str, str | None] | None = None,
    factory: str = "app.main:create_app",
    attempts: int = 3,
) -> Iterator[tuple[str, Path]]:
    """:func:`server_process` for callers that need only (url, log path)."""
    with server_process(
        database_url, admin_key=admin_key, tmp=tmp, extra_env=extra_env, factory=factory,
        attempts=attempts,
    ) as srv:  # fmt: skip
        yield srv.url, srv.log_path
