"""The audit spool: every entry is appended to a local file before the answer leaves, and
flushed from there to the database in batches.

Write path (:meth:`AuditSpool.record`, on the event loop for /compensate): the entry gets a
UUID and its time, is encoded as one JSON line and appended to this process's current spool
segment with **one** ``write`` (``O_APPEND``, no fsync). Once ``record`` returns the entry is
in the kernel: it survives any kill of the process. A housekeeping thread fsyncs the segment
(and the directory, after a new segment) every ``fsync_interval_s``: a power loss or a kernel
crash loses at most the entries of one fsync interval.

Flush path (a background thread, and :meth:`AuditSpool.flush`): segments are read back in
order and inserted in batches with ``ON CONFLICT (uuid) DO NOTHING``, so an entry replayed
twice (a kill between the commit and the truncation of its segment) is stored once. Through a
database outage the segments keep growing and the flusher retries every ``interval_s``; a
fully flushed segment is truncated (or, when large, replaced by a new one and deleted).

Files, in ``directory`` (a local disk; a mounted volume in Docker), per process ("owner"):

- ``<owner>.lock``: held with ``flock`` for the process's lifetime (the kernel releases it when
  the process dies, however it dies). It appears already locked (created under a temporary
  name, locked, then renamed), so no other process can mistake a starting one for a dead one.
- ``<owner>.<n>.jsonl``: the segments, one JSON entry per line.

The owner name starts with a fingerprint of the database URL, so a process only replays
spools written for its own database. At start, after an outage and every ``scan_every_s``, a
process takes the lock of every other owner whose lock it can get (a dead process: the lock
arbitrates between replicas sharing the directory), replays its segments oldest first and
deletes them, then the lock file. A torn last line (a kill in the middle of a ``write``) is
skipped and counted (``unreadable``).

The spool is bounded by ``max_bytes`` over everything it holds (its own and adopted
segments): beyond, whole oldest segments are dropped, their entries counted in ``dropped``
and logged. Size it for the longest outage to ride out: a /compensate entry is about 1 kB,
so the default of 8 GiB holds 24 h at 100 answers/s (README, "Audit log").

A clean :meth:`AuditSpool.stop` flushes what it can; what the database did not take stays in
the files for the next start, and the counts are logged either way.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import hashlib
import logging
import os
import re
import secrets
import socket
import threading
import time
import uuid
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Any, cast

import pydantic_core
from prometheus_client import Counter, Gauge
from sqlalchemy import Table, insert
from sqlalchemy.dialects import postgresql, sqlite
from sqlalchemy.exc import DBAPIError, InterfaceError, OperationalError
from sqlalchemy.exc import TimeoutError as SQLAlchemyTimeoutError
from sqlalchemy.orm import Session, sessionmaker

from app.db.base import json_safe, json_value, utcnow
from app.db.models import AUDIT_PAYLOAD_MAX_BYTES, AuditEntry
from app.services.audit.batch import BatchAudit, batch_audit

log = logging.getLogger("robopcs.audit")

PENDING = Gauge("robopcs_audit_pending", "audit entries spooled, not yet in the database")
SPOOL_BYTES = Gauge("robopcs_audit_spool_bytes", "bytes of audit spool files held")
DROPPED = Counter(
    "robopcs_audit_dropped", "audit entries dropped: spool over its byte bound (oldest first)"
)

GiB = 1024**3
DEFAULT_MAX_BYTES = 8 * GiB
MAX_ENTRY_BYTES = 2 * AUDIT_PAYLOAD_MAX_BYTES + 4096
"""An entry's line is at most this long: a larger request or response is replaced by its
digest (size and SHA-256) before it is written."""
TRUNCATE_MAX_BYTES = 256 * 1024
"""A fully flushed segment up to this size is truncated in place (the usual case, cheap);
a larger one is replaced by a new segment and deleted off the write path."""
READ_CHUNK_BYTES = 4 * 1024 * 1024
MEMORY_MAX_ENTRIES = 100_000
"""Entries kept in memory when the spool file cannot be written (disk full, I/O error)."""

COLUMNS = frozenset(
    ("uuid", "at", "robot_id", "model_id", "api_key_name", "route", "outcome", "code",
     "request", "response")
)  # fmt: skip
_OWNER = re.compile(r"^[0-9a-f]{8}-[A-Za-z0-9_-]+$")


def _unreachable(exc: BaseException) -> bool:
    """The database cannot be reached (or is busy) now: keep everything and retry."""
    if isinstance(exc, OperationalError | InterfaceError | SQLAlchemyTimeoutError):
        return True
    return isinstance(exc, DBAPIError) and bool(exc.connection_invalidated)


def _fallback(value: Any) -> Any:
    """JSON for what ``pydantic_core.to_json`` does not know (numpy arrays, ...)."""
    return json_safe(value, max_bytes=None)


def encode_entry(entry: dict[str, Any], max_bytes: int = MAX_ENTRY_BYTES) -> bytes:
    """One spool line (UTF-8 JSON and a newline) for ``entry`` (``at`` a datetime or text).

    The common case is one call into pydantic's Rust encoder; an entry it refuses (a lone
    surrogate, nesting deeper than it allows) is made :func:`json_safe` first, and a request
    or response making the line longer than ``max_bytes`` is shrunk to
    ``AUDIT_PAYLOAD_MAX_BYTES`` (its large members replaced by their size and SHA-256)."""
    try:
        line = pydantic_core.to_json(entry, inf_nan_mode="strings", fallback=_fallback)
    except (ValueError, TypeError, RecursionError):
        entry = json_safe(entry, max_bytes=None)
        line = pydantic_core.to_json(entry, inf_nan_mode="strings")
    if len(line) > max_bytes:
        entry = json_safe(entry, max_bytes=None)
        for key in ("request", "response"):
            if key in entry:
                entry[key] = json_safe(entry[key], max_bytes=AUDIT_PAYLOAD_MAX_BYTES)
        line = pydantic_core.to_json(entry)
    return line + b"\n"


def decode_entry(line: bytes) -> dict[str, Any] | None:
    """The row of one spool line, or None when it is not an entry (torn, corrupt)."""
    try:
        d = json_value(line)
    except (ValueError, RecursionError):
        return None
    if not isinstance(d, dict) or not isinstance(d.get("uuid"), str):
        return None
    at = d.get("at")
    try:
        d["at"] = datetime.fromisoformat(at) if isinstance(at, str) else utcnow()
    except ValueError:
        d["at"] = utcnow()
    return d


def _row(d: dict[str, Any]) -> dict[str, Any]:
    """An insert row: every column (a batch insert needs the same keys in every row)."""
    return {c: d.get(c) for c in COLUMNS}


def database_fingerprint(sessions: sessionmaker[Session]) -> str:
    """8 hex digits naming the database ``sessions`` writes to (the URL, password hidden)."""
    bind = sessions.kw.get("bind")
    url = bind.url.render_as_string(hide_password=True) if bind is not None else "?"
    return hashlib.sha256(url.encode()).hexdigest()[:8]


@dataclass(eq=False)
class _Segment:
    """One spool file, replayed from ``done`` to ``size``."""

    path: Path
    owner: str
    size: int = 0  # bytes to replay: complete lines (own segment), the whole file (adopted)
    lines: int = 0  # complete lines in [0, size)
    done: int = 0  # bytes replayed (stored, refused or unreadable)
    done_lines: int = 0
    wfd: int | None = None  # the segment this process appends to
    rfd: int | None = None
    dropped: bool = False


class AuditSpool:
    """The audit log's write side: :meth:`record` appends to a local file, a thread flushes.

    ``directory``: where the spool files live (created). ``interval_s``: flush period;
    ``batch``: entries per insert; ``max_bytes``: bound on the spool files held;
    ``fsync_interval_s``: the power-loss window. Counters: ``stored`` (this run),
    ``dropped`` (over the bound), ``rejected`` (refused by a reachable database: logged at
    ERROR, skipped so one bad entry cannot block the log), ``unreadable`` (torn or corrupt
    lines), ``failures`` (flush attempts during outages), ``disk_errors``.
    """

    def __init__(
        self,
        sessions: sessionmaker[Session],
        *,
        directory: Path | str,
        interval_s: float = 0.5,
        batch: int = 500,
        max_bytes: int = DEFAULT_MAX_BYTES,
        fsync_interval_s: float = 1.0,
        scan_every_s: float = 60.0,
        log_every_s: float = 30.0,
    ) -> None:
        self._sessions = sessions
        self.directory = Path(directory)
        self.interval_s = interval_s
        self.batch = batch
        self.max_bytes = int(max_bytes)
        self.segment_bytes = min(64 * 1024**2, max(64 * 1024, self.max_bytes // 64))
        self.fsync_interval_s = fsync_interval_s
        self.scan_every_s = scan_every_s
        self.log_every_s = log_every_s
        host = re.sub(r"[^A-Za-z0-9_-]", "_", socket.gethostname())[:40] or "host"
        self.owner = f"{database_fingerprint(sessions)}-{host}-{os.getpid()}-{secrets.token_hex(4)}"
        self.stored = self.dropped = self.rejected = self.unreadable = 0
        self.failures = self.disk_errors = 0
        self._lock = threading.Lock()  # the write path: segments, counters
        self._flush_lock = threading.RLock()
        self._segments: list[_Segment] = []  # replay order: adopted first, then own
        self._current: _Segment | None = None
        self._seq = 0
        self._lock_fd: int | None = None
        self._adopted: dict[str, int] = {}  # owner -> fd holding its lock
        self._memory: deque[bytes] = deque()  # lines the disk refused
        self._to_sync: list[int] = []  # write fds of retired segments: fsync, close
        self._to_delete: list[_Segment] = []  # dropped segments: close, unlink
        self._dirty = False  # written since the last fsync
        self._dir_dirty = False  # a segment created since the last directory fsync
        self._outage_since: float | None = None
        self._last_log = 0.0
        self._last_drop_log = 0.0
        self._scan_due = True
        self._last_scan = 0.0
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []

    @classmethod
    def from_settings(cls, sessions: sessionmaker[Session], settings: Any) -> AuditSpool:
        """The spool configured by ``settings`` (``ROBOPCS_AUDIT_SPOOL_*``)."""
        return cls(
            sessions,
            directory=settings.audit_spool_path,
            max_bytes=settings.audit_spool_max_bytes,
            fsync_interval_s=settings.audit_fsync_interval_s,
        )

    # -- write path ------------------------------------------------------------------------

    def record(self, **entry: Any) -> str:
        """Append one entry (columns of :class:`AuditEntry`); returns its UUID. Never raises
        for a disk error: the entry is then kept in memory (counted, logged)."""
        entry.setdefault("at", utcnow())
        uid = entry.setdefault("uuid", uuid.uuid4().hex)
        line = encode_entry(entry)
        with self._lock:
            self._append(line)
        return str(uid)

    def record_batch(
        self,
        *,
        robot_id: int | None,
        api_key_name: str | None,
        codes: Sequence[str | None],
        model_id: int | None,
        requested_model_id: int | None,
        request_body: bytes | Mapping[str, Any] | None,
        response_body: bytes | Mapping[str, Any] | None,
        results: Sequence[Any] | None = None,
        norms: Mapping[str, Any] | None = None,
        route: str = "compensate/batch",
    ) -> BatchAudit:
        """Record a batch answer as its summary (:func:`~app.services.audit.batch.batch_audit`:
        the arguments are its; ``results`` may hold pydantic models, dumped only for a short
        batch); returns the summary (``items``: the poses, what a rate limit charges)."""
        summary = batch_audit(
            codes=codes,
            model_id=model_id,
            requested_model_id=requested_model_id,
            request_body=request_body,
            response_body=response_body,
            results=results,
            norms=norms,
        )
        self.record(
            robot_id=robot_id,
            model_id=model_id,
            api_key_name=api_key_name,
            route=route,
            outcome=summary.outcome,
            code=None,
            request=summary.request,
            response=summary.response,
        )
        return summary

    def _append(self, line: bytes) -> None:
        seg = self._current
        try:
            if seg is None or seg.size >= self.segment_bytes:
                seg = self._new_segment()
            fd = seg.wfd
            assert fd is not None  # the current segment is open for appending
            n = os.write(fd, line)
            while n < len(line):  # a short write: a full disk, the next write says why
                n += os.write(fd, line[n:])
        except OSError as exc:
            self.disk_errors += 1
            if self.disk_errors == 1 or self.disk_errors % 10_000 == 0:
                log.error("audit spool in %s not writable (%r): %d entries kept in memory "
                          "only", self.directory, exc, len(self._memory) + 1)  # fmt: skip
            if seg is not None and seg is self._current:
                self._retire_current()  # a torn line may end it: never append after one
            self._memory.append(line)
            if len(self._memory) > MEMORY_MAX_ENTRIES:
                self._memory.popleft()
                self._count_dropped(1)
            return
        seg.size += len(line)
        seg.lines += 1
        self._dirty = True

    def _open(self) -> None:
        """The directory and this owner's lock file (appearing already locked)."""
        self.directory.mkdir(parents=True, exist_ok=True)
        final = self.directory / f"{self.owner}.lock"
        tmp = self.directory / f".{self.owner}.lock.tmp"
        fd = os.open(tmp, os.O_RDWR | os.O_CREAT | os.O_TRUNC | os.O_CLOEXEC, 0o600)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
            os.write(fd, f"pid {os.getpid()} since {utcnow().isoformat()}\n".encode())
            os.rename(tmp, final)
        except BaseException:
            os.close(fd)
            raise
        self._lock_fd = fd
        self._dir_dirty = True

    def _new_segment(self) -> _Segment:
        if self._lock_fd is None:
            self._open()
        if self._current is not None:
            self._retire_current()
        self._seq += 1
        path = self.directory / f"{self.owner}.{self._seq:08d}.jsonl"
        wfd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_APPEND | os.O_CLOEXEC, 0o600)
        # the flusher reads through its own descriptor of the same file, so what was written
        # is stored even if the file's name goes (deleted by hand, a cleaned-up directory)
        seg = _Segment(path, self.owner, wfd=wfd, rfd=os.dup(wfd))
        self._segments.append(seg)
        self._current = seg
        self._dir_dirty = True
        self._enforce_bound()
        return seg

    def _retire_current(self) -> None:
        """No more appends to the current segment (its fd is fsynced and closed later)."""
        seg = self._current
        if seg is not None and seg.wfd is not None:
            self._to_sync.append(seg.wfd)
            seg.wfd = None
        self._current = None

    def _enforce_bound(self) -> None:
        """Drop whole oldest segments until the others leave room for a full current one."""
        total = sum(s.size for s in self._segments)
        while total + self.segment_bytes > self.max_bytes:
            victim = next((s for s in self._segments if s is not self._current), None)
            if victim is None:
                break
            self._segments.remove(victim)
            victim.dropped = True
            total -= victim.size
            self._count_dropped(victim.lines - victim.done_lines)
            # now, not at the next flush (which an unreachable database may hold up): the
            # bound is on the disk; a reader's open fd keeps the data until it closes it
            with contextlib.suppress(OSError):
                os.unlink(victim.path)
            self._to_delete.append(victim)

    def _count_dropped(self, n: int) -> None:
        if n <= 0:
            return
        self.dropped += n
        DROPPED.inc(n)
        now = time.monotonic()
        if self._last_drop_log == 0.0 or now - self._last_drop_log > self.log_every_s:
            self._last_drop_log = now
            log.error("audit spool over its bound of %d bytes: %d oldest entries dropped so far",
                      self.max_bytes, self.dropped)  # fmt: skip

    # -- state -----------------------------------------------------------------------------

    @property
    def pending(self) -> int:
        """Entries spooled (own and adopted) that are not yet in the database."""
        with self._lock:
            return sum(s.lines - s.done_lines for s in self._segments) + len(self._memory)

    @property
    def spool_bytes(self) -> int:
        with self._lock:
            return sum(s.size for s in self._segments)

    # -- fsync -----------------------------------------------------------------------------

    def sync(self) -> None:
        """fsync what was written since the last call (and the directory after a new
        segment), close retired segments. The housekeeping thread calls it periodically."""
        with self._lock:
            fd = self._current.wfd if self._current is not None else None
            dirty = self._dirty
            retired, self._to_sync = self._to_sync, []
            dir_dirty, self._dirty, self._dir_dirty = self._dir_dirty, False, False
        try:
            if fd is not None and dirty:
                os.fsync(fd)  # only this thread closes write fds: fd stays open meanwhile
            if fd is not None and os.fstat(fd).st_nlink == 0:
                # its name is gone: new entries go to a new file (a kill would lose them
                # here); what is in this one is still flushed through its read descriptor
                log.error("audit spool file of this process was deleted; starting a new one")
                with self._lock:
                    if self._current is not None and self._current.wfd == fd:
                        self._retire_current()
            for r in retired:
                with contextlib.suppress(OSError):
                    os.fsync(r)
                os.close(r)
            if dir_dirty:
                dfd = os.open(self.directory, os.O_RDONLY | os.O_DIRECTORY)
                try:
                    os.fsync(dfd)
                finally:
                    os.close(dfd)
        except OSError as exc:
            log.error("audit spool fsync failed in %s: %r", self.directory, exc)

    # -- adopting the spools of dead processes -----------------------------------------------

    def adopt_dead(self) -> int:
        """Take over the spool of every dead process (of this database) in the directory;
        returns how many entries were adopted. Its segments are replayed by :meth:`flush`."""
        self._last_scan, self._scan_due = time.monotonic(), False
        try:
            names = os.listdir(self.directory)
        except FileNotFoundError:
            return 0
        prefix = self.owner.split("-", 1)[0] + "-"
        owners = set()
        for name in names:
            if name.startswith(".") and name.endswith(".lock.tmp"):
                self._remove_stale_tmp(name)  # a process that died starting
                continue
            owner = name.split(".", 1)[0]
            if owner.startswith(prefix) and _OWNER.match(owner):
                owners.add(owner)
        with self._lock:
            taken = set(self._adopted)
        adopted = 0
        for owner in sorted(owners - {self.owner} - taken):
            adopted += self._adopt(owner)
        return adopted

    def _remove_stale_tmp(self, name: str) -> None:
        """A lock file never renamed a minute after its creation: its process died between
        the two (a younger one may belong to a process starting now)."""
        path = self.directory / name
        try:
            if time.time() - path.stat().st_mtime < 60:
                return
            fd = os.open(path, os.O_RDWR | os.O_CLOEXEC)
        except OSError:
            return
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            with contextlib.suppress(OSError):
                os.unlink(path)
        except OSError:
            pass
        finally:
            os.close(fd)

    def _adopt(self, owner: str) -> int:
        lock_path = self.directory / f"{owner}.lock"
        try:
            fd = os.open(lock_path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o600)
        except OSError:
            return 0
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            os.close(fd)
            if exc.errno not in (errno.EAGAIN, errno.EACCES):
                log.error("audit spool lock %s: %r", lock_path, exc)
            return 0  # alive (or being adopted by another process)
        segments = []
        for path in sorted(self.directory.glob(f"{owner}.*.jsonl")):
            try:
                data_fd = os.open(path, os.O_RDONLY | os.O_CLOEXEC)
            except FileNotFoundError:
                continue
            seg = _Segment(path, owner, rfd=data_fd, size=os.fstat(data_fd).st_size)
            seg.lines = self._count_lines(data_fd, seg.size)
            segments.append(seg)
        n = sum(s.lines for s in segments)
        with self._lock:
            self._adopted[owner] = fd
            at = sum(1 for s in self._segments if s.owner != self.owner)
            self._segments[at:at] = segments
            if segments:
                self._enforce_bound()
        if n:
            log.warning("audit: replaying %d entries (%d bytes) spooled by process %s",
                        n, sum(s.size for s in segments), owner)  # fmt: skip
        return n

    @staticmethod
    def _count_lines(fd: int, size: int) -> int:
        n, off = 0, 0
        while off < size:
            data = os.pread(fd, min(READ_CHUNK_BYTES, size - off), off)
            if not data:
                break
            n += data.count(b"\n")
            off += len(data)
        return n

    # -- flush -------------------------------------------------------------------------------

    def flush(self) -> int:
        """Replay what is spooled into the database; returns the entries stored (or found
        there already). Stops at the first sign of an outage, keeping the rest."""
        done = 0
        with self._flush_lock:
            try:
                while True:
                    chunk = self._next_chunk()
                    if chunk is None:
                        break
                    seg, lines, nbytes, unread = chunk
                    unreadable = unread
                    rows, foreign = [], []
                    for line in lines:
                        d = decode_entry(line)
                        if d is None:
                            unreadable += 1
                        elif not d.keys() <= COLUMNS:
                            foreign.append(d)
                        else:
                            rows.append(_row(d))
                    stored = self._store(rows) if rows else 0
                    if stored is None:
                        break  # unreachable: nothing consumed, retried later
                    for d in foreign:
                        self._reject(d, f"unknown fields {sorted(d.keys() - COLUMNS)}")
                    if unreadable:
                        self.unreadable += unreadable
                        where = seg.path if seg is not None else "memory"
                        log.error("audit spool %s: %d unreadable lines skipped (torn by a "
                                  "kill, or corrupt)", where, unreadable)  # fmt: skip
                    self._advance(seg, nbytes, len(lines) + unread)
                    done += stored
            finally:
                self._collect()
                PENDING.set(self.pending)
                SPOOL_BYTES.set(self.spool_bytes)
        return done

    def _next_chunk(self) -> tuple[_Segment | None, list[bytes], int, int] | None:
        """(segment, up to ``batch`` complete lines, the bytes they span, entries lost in
        those bytes besides the lines: torn, corrupt or unreadable) of the first segment with
        something left; memory last."""
        with self._lock:
            seg = next((s for s in self._segments if s.done < s.size), None)
            if seg is None:
                if not self._memory:
                    return None
                n = min(self.batch, len(self._memory))
                return None, [self._memory[i] for i in range(n)], 0, 0
            start, end = seg.done, seg.size
        try:
            if seg.rfd is None:
                seg.rfd = os.open(seg.path, os.O_RDONLY | os.O_CLOEXEC)
            data = os.pread(seg.rfd, min(READ_CHUNK_BYTES, end - start), start)
        except OSError as exc:  # deleted or unreadable behind our back: what is left is lost
            log.error("audit spool %s cannot be read: %r", seg.path, exc)
            data = b""
        if not data:  # (or shorter than it was)
            return seg, [], end - start, max(1, seg.lines - seg.done_lines)
        cut = data.rfind(b"\n")
        if cut < 0:
            if start + len(data) >= end:  # a last line without its newline: torn by a kill
                return seg, [], len(data), 1
            skip = self._skip_line(seg, start + len(data), end)  # a line too long: corrupt
            return seg, [], skip - start, 1
        lines = data[:cut].split(b"\n")
        if len(lines) > self.batch:
            lines = lines[: self.batch]
            return seg, lines, sum(len(x) + 1 for x in lines), 0
        return seg, lines, cut + 1, 0

    @staticmethod
    def _skip_line(seg: _Segment, off: int, end: int) -> int:
        """The offset just past the next newline at or after ``off`` (or ``end``)."""
        fd = seg.rfd
        assert fd is not None  # the caller opened it to read the line's start
        while off < end:
            data = os.pread(fd, min(READ_CHUNK_BYTES, end - off), off)
            if not data:
                return end
            i = data.find(b"\n")
            if i >= 0:
                return off + i + 1
            off += len(data)
        return end

    def _advance(self, seg: _Segment | None, nbytes: int, nlines: int) -> None:
        with self._lock:
            if seg is None:  # memory
                for _ in range(min(nlines, len(self._memory))):
                    self._memory.popleft()
                return
            seg.done += nbytes
            seg.done_lines = min(seg.lines, seg.done_lines + nlines)
            if seg.dropped:  # counted as dropped when its file went: they made it after all
                self.dropped -= nlines
                return
            if seg is self._current and seg.done >= seg.size:
                if seg.size <= TRUNCATE_MAX_BYTES and seg.wfd is not None:
                    try:
                        os.ftruncate(seg.wfd, 0)  # O_APPEND: the next write lands at 0
                        seg.size = seg.lines = seg.done = seg.done_lines = 0
                        return
                    except OSError:
                        pass
                self._retire_current()  # the next record starts a new segment

    def _store(self, rows: list[dict[str, Any]]) -> int | None:
        """Insert ``rows`` (duplicates by uuid skipped); returns how many were stored, None
        when the database is unreachable (nothing consumed). A batch the database refuses
        while reachable is retried row by row: the rows it refuses are logged, skipped."""
        stored = 0
        try:
            try:
                self._insert(rows)
                stored = len(rows)
            except Exception as exc:
                if _unreachable(exc):
                    raise
                log.warning("audit batch refused (%r), writing entry by entry", exc)
                for row in rows:
                    try:
                        self._insert([row])
                    except Exception as one:
                        if _unreachable(one):
                            raise
                        self._reject(row, repr(one))
                        continue
                    stored += 1
        except Exception as exc:  # the database is down: keep everything, retry later
            self._outage(exc, len(rows))
            return None
        self.stored += stored
        self._recovered()
        return stored

    def _reject(self, row: dict[str, Any], why: str) -> None:
        self.rejected += 1
        shown = {k: row.get(k) for k in ("uuid", "at", "route", "outcome", "code")}
        log.error("audit entry refused by the database, not stored: %r (%s)", shown, why)

    def _insert(self, rows: list[dict[str, Any]]) -> None:
        with self._sessions() as db:
            db.execute(_insert_ignoring_duplicates(db.get_bind().dialect.name), rows)
            db.commit()

    def _collect(self) -> None:
        """Delete fully replayed and dropped segments, release finished adoptions."""
        with self._lock:
            finished = [s for s in self._segments if s is not self._current and s.done >= s.size]
            for s in finished:
                self._segments.remove(s)
            finished += self._to_delete
            self._to_delete = []
            owners_left = {s.owner for s in self._segments}
            released = [
                (o, self._adopted.pop(o)) for o in list(self._adopted) if o not in owners_left
            ]
        for s in finished:
            if s.rfd is not None:
                os.close(s.rfd)
                s.rfd = None
            with contextlib.suppress(FileNotFoundError):
                os.unlink(s.path)
        if not self._threads and self._to_sync:
            self.sync()  # no fsync thread (not started): close retired segments here
        for owner, fd in released:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(self.directory / f"{owner}.lock")  # segments first, then the lock
            os.close(fd)

    def _outage(self, exc: BaseException, n: int) -> None:
        self.failures += 1
        now = time.monotonic()
        if self._outage_since is None or now - self._last_log > self.log_every_s:
            log.warning("audit flush failed, %d+ entries kept in %s: %r", n, self.directory, exc)
            self._last_log = now
        if self._outage_since is None:
            self._outage_since = now

    def _recovered(self) -> None:
        if self._outage_since is not None:
            log.warning(
                "audit flush works again after %.1f s", time.monotonic() - self._outage_since
            )
            self._outage_since = None
            self._scan_due = True  # a sibling may have died during the outage

    # -- lifecycle -----------------------------------------------------------------------------

    def start(self) -> None:
        """Start the flusher (which first adopts dead processes' spools) and the fsync
        thread."""
        if self._threads:
            return
        self._stop.clear()
        self._threads = [
            threading.Thread(target=self._run_flusher, name="audit-flush", daemon=True),
            threading.Thread(target=self._run_sync, name="audit-fsync", daemon=True),
        ]
        for t in self._threads:
            t.start()

    def _run_flusher(self) -> None:
        while True:
            try:
                if self._scan_due or time.monotonic() - self._last_scan > self.scan_every_s:
                    self.adopt_dead()
                self.flush()
            except Exception:  # keep flushing whatever one pass hit (a disk error...)
                log.exception("audit flush pass failed")
            if self._stop.wait(self.interval_s):
                return

    def _run_sync(self) -> None:
        while not self._stop.wait(self.fsync_interval_s):
            self.sync()

    def stop(self) -> None:
        """Stop the threads, flush and fsync. When the database has everything, this
        process's files are deleted; else they stay for the next start (or any other
        process of the same database) to replay. Logs the counts. A later :meth:`record`
        starts a new spool under a new owner name."""
        self._stop.set()
        for t in self._threads:
            t.join(timeout=10)
        self._threads = []
        try:
            self.flush()
        except Exception:
            log.exception("audit: last flush failed")
        with self._flush_lock:
            with self._lock:
                self._retire_current()
                left = sum(s.lines - s.done_lines for s in self._segments)
                memory = len(self._memory)
            self.sync()  # fsync what stays, close the write fds
            self._collect()  # delete what was replayed
            with self._lock:
                kept, self._segments = self._segments, []  # the next start's now
            for seg in kept:
                if seg.rfd is not None:
                    os.close(seg.rfd)
            if self._lock_fd is not None:
                if not any(s.owner == self.owner for s in kept):
                    with contextlib.suppress(FileNotFoundError):
                        os.unlink(self.directory / f"{self.owner}.lock")
                os.close(self._lock_fd)  # releases the lock: the files are adoptable now
                self._lock_fd = None
            with self._lock:
                unfinished, self._adopted = list(self._adopted.values()), {}
            for fd in unfinished:  # released: the next start (or another process) retries
                os.close(fd)
            self.owner = self.owner.rsplit("-", 1)[0] + "-" + secrets.token_hex(4)
        msg = ("audit spool closed: %d entries stored this run, %d left in %s for the next "
               "start, %d dropped, %d refused by the database, %d unreadable")  # fmt: skip
        args = (self.stored, left, self.directory, self.dropped, self.rejected,
                self.unreadable)  # fmt: skip
        (log.warning if left or self.dropped or self.rejected else log.info)(msg, *args)
        if memory:
            log.error("audit: %d entries only in memory (the spool could not be written) are "
                      "lost", memory)  # fmt: skip


_INSERTS: dict[str, Any] = {}


def _insert_ignoring_duplicates(dialect: str) -> Any:
    """INSERT INTO audit_log ... ON CONFLICT (uuid) DO NOTHING, for this dialect."""
    stmt = _INSERTS.get(dialect)
    if stmt is None:
        table = cast(Table, AuditEntry.__table__)
        if dialect == "postgresql":
            stmt = postgresql.insert(table).on_conflict_do_nothing(index_elements=["uuid"])
        elif dialect == "sqlite":
            stmt = sqlite.insert(table).on_conflict_do_nothing(index_elements=["uuid"])
        else:  # no ON CONFLICT: the unique index still refuses a duplicate
            stmt = insert(table)
        _INSERTS[dialect] = stmt
    return stmt
