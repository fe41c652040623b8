"""Declarative base with a constraint naming convention (stable names for Alembic), and the
column types every table uses: UTC timestamps and JSON that is always safe to store and read."""

from __future__ import annotations

import hashlib
import json
import math
import re
from collections.abc import Mapping
from datetime import UTC, date, datetime
from typing import Any, ClassVar

import pydantic_core
from sqlalchemy import JSON, DateTime, MetaData
from sqlalchemy.orm import DeclarativeBase
from sqlalchemy.types import TypeDecorator

NAMING = {
    "ix": "ix_%(column_0_label)s",
    "uq": "uq_%(table_name)s_%(column_0_name)s",
    "ck": "ck_%(table_name)s_%(constraint_name)s",
    "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
}

# --- JSON that can always be stored, read back and sent ------------------------------------

MAX_JSON_DEPTH = 64
"""Containers nested deeper are replaced by a marker string (no stored value nests this deep;
a deeper one would risk a RecursionError wherever it is read)."""

MAX_JSON_BYTES = 64 * 1024 * 1024
"""Default bound on a stored JSON value's text (UTF-8): more than anything robopcs stores
(request bodies are limited to 32 MiB); a larger value is shrunk (see :func:`json_safe`)."""

_BAD_CHAR = re.compile("[\ud800-\udfff\x00]")
_LONG_DIGITS = re.compile(rb"\d{4301}")  # Python reads no integer longer than 4300 digits


def _escape(m: re.Match[str]) -> str:
    return f"\\u{ord(m.group()):04x}"


def safe_text(s: str) -> str:
    """``s`` with each lone surrogate and NUL written visibly as the six characters of its
    escape (``\\ud800``, ``\\u0000``): UTF-8 cannot encode a lone surrogate and PostgreSQL
    text cannot hold NUL, so either would break whoever stores, reads or sends it."""
    return s if _BAD_CHAR.search(s) is None else _BAD_CHAR.sub(_escape, s)


def json_text(value: Any) -> str:
    """The JSON text of ``value`` as the engines store it (``create_engine(json_serializer=)``,
    app.db.session): pydantic's Rust encoder, faster than ``json.dumps`` on float-heavy
    values; non-finite floats as strings."""
    return pydantic_core.to_json(value, inf_nan_mode="strings").decode()


def _parse_int(text: str) -> int | str:
    return int(text) if len(text) <= 4300 else f"<integer of {len(text)} digits>"


def json_value(text: str | bytes) -> Any:
    """Parse stored JSON text (``create_engine(json_deserializer=)``): pydantic's Rust
    parser, or the standard one for what it refuses (an escaped lone surrogate, an integer
    too long for Python: kept as a description), which :class:`SafeJSON` then escapes."""
    try:
        return pydantic_core.from_json(text, allow_inf_nan=True)
    except ValueError:
        return json.loads(text, parse_int=_parse_int)


def _int(v: int) -> int | str:
    try:
        str(v)  # JSON has no integer bound, but Python reads none over 4300 digits
    except ValueError:
        return f"<integer of {v.bit_length()} bits>"
    return v


def _key(k: Any) -> str:
    """An object key as JSON text names it (as :func:`json_text` would)."""
    if isinstance(k, str):
        return safe_text(k)
    if isinstance(k, bool):
        return "true" if k else "false"
    if isinstance(k, int):
        v = _int(k)
        return v if isinstance(v, str) else str(v)
    return safe_text(str(k))[:200]


def _walk(v: Any, depth: int, max_depth: int) -> Any:
    if isinstance(v, str):
        return safe_text(v)
    if v is None or isinstance(v, bool):
        return v
    if isinstance(v, float):
        if math.isfinite(v):
            return float(v)  # numpy's float64 is a float too
        return "NaN" if v != v else ("Infinity" if v > 0 else "-Infinity")
    if isinstance(v, int):
        return _int(v)
    if isinstance(v, Mapping | list | tuple | set | frozenset):
        if depth >= max_depth:
            return f"<nested deeper than {max_depth} levels>"
        if isinstance(v, Mapping):
            return {_key(k): _walk(x, depth + 1, max_depth) for k, x in v.items()}
        return [_walk(x, depth + 1, max_depth) for x in v]
    if isinstance(v, datetime | date):
        return v.isoformat()
    tolist = getattr(v, "tolist", None)  # numpy arrays and scalars
    if callable(tolist):
        try:
            return _walk(tolist(), depth, max_depth)
        except Exception:  # anything exotic becomes its repr below
            pass
    return safe_text(repr(v))[:200]


def digest(raw: bytes) -> dict[str, Any]:
    """What replaces a JSON value whose text is over its bound: its size and SHA-256."""
    return {"truncated": True, "json_bytes": len(raw), "sha256": hashlib.sha256(raw).hexdigest()}


def _encoded(value: Any) -> bytes:
    return pydantic_core.to_json(value)


def _shrink(value: Any, raw: bytes, max_bytes: int) -> Any:
    """``value`` (safe; its JSON ``raw`` over ``max_bytes``) within the bound: an object
    keeps its small members and has its large ones replaced by their digests; whatever is
    still too large is digested whole."""
    if isinstance(value, dict):
        out = {}
        for k, v in value.items():
            member = _encoded(v)
            out[k] = digest(member) if len(member) > max_bytes // 8 else v
        if len(_encoded(out)) <= max_bytes:
            return out
    return digest(raw)


def _suspect(raw: bytes, max_depth: int) -> bool:
    """Might ``raw`` (JSON from the fast encoder) hold something :func:`json_safe` changes?
    False alarms (a string containing "NaN", brackets in strings) only cost the slow path."""
    return (
        b"NaN" in raw
        or b"Infinity" in raw
        or b"\\u0000" in raw
        or raw.count(b"[") + raw.count(b"{") > max_depth  # a bound on the nesting depth
        or (len(raw) > 4300 and _LONG_DIGITS.search(raw) is not None)
    )


def json_safe(
    value: Any, *, max_depth: int = MAX_JSON_DEPTH, max_bytes: int | None = MAX_JSON_BYTES
) -> Any:
    """``value`` as JSON any database stores and any reader reads back and sends unchanged.

    - lone surrogates and NUL in strings and keys are written visibly as their escapes
      (``"\\ud800"`` becomes the six characters ``\\ud800``);
    - non-finite floats become the strings ``"NaN"``, ``"Infinity"``, ``"-Infinity"`` (JSON
      has no such numbers, PostgreSQL refuses them);
    - integers too long for Python to read back, objects that are not JSON (numpy values
      become lists and numbers, dates ISO 8601 text, anything else its ``repr``) become
      strings;
    - containers nested deeper than ``max_depth`` become a marker string;
    - a value whose JSON text is longer than ``max_bytes`` (UTF-8) is shrunk: an object keeps
      its small members and has its large ones replaced by their :func:`digest` (size and
      SHA-256), anything else is replaced by its digest.

    A value that needs none of this is returned as it is, after one call into pydantic's
    Rust encoder (the values :func:`json_text` then stores the same way)."""
    try:
        raw: bytes | None = pydantic_core.to_json(value, inf_nan_mode="constants")
    except (ValueError, TypeError, RecursionError):  # surrogates, unknown types, depth
        raw = None
    if raw is None or _suspect(raw, max_depth):
        value = _walk(value, 0, max_depth)
        if max_bytes is None:
            return value
        raw = _encoded(value)
    if max_bytes is not None and len(raw) > max_bytes:
        return _shrink(value, raw, max_bytes)
    return value


class SafeJSON(TypeDecorator[Any]):
    """JSON made :func:`json_safe` where it is stored (at most ``max_bytes`` of JSON text)
    and where it is read (so a row stored before, e.g. one holding a lone surrogate, is read
    with its bad characters escaped rather than breaking every page that includes it)."""

    impl = JSON
    cache_ok = True
    should_evaluate_none = True  # as JSON's default: Python None is stored as JSON null

    def __init__(self, max_bytes: int | None = MAX_JSON_BYTES) -> None:
        super().__init__()
        self.max_bytes = max_bytes

    def process_bind_param(self, value: Any, dialect: Any) -> Any:
        return None if value is None else json_safe(value, max_bytes=self.max_bytes)

    def process_result_value(self, value: Any, dialect: Any) -> Any:
        return None if value is None else json_safe(value, max_bytes=None)


class Base(DeclarativeBase):
    metadata = MetaData(naming_convention=NAMING)
    type_annotation_map: ClassVar[dict[Any, Any]] = {dict: SafeJSON, list: SafeJSON}


def utcnow() -> datetime:
    return datetime.now(UTC)


class UTCDateTime(TypeDecorator[datetime]):
    """Timezone-aware UTC timestamps on every backend (SQLite returns naive values)."""

    impl = DateTime(timezone=True)
    cache_ok = True

    def process_bind_param(self, value: datetime | None, dialect: Any) -> datetime | None:
        if value is not None and value.tzinfo is None:
            value = value.replace(tzinfo=UTC)
        return value

    def process_result_value(self, value: datetime | None, dialect: Any) -> datetime | None:
        if value is not None and value.tzinfo is None:
            value = value.replace(tzinfo=UTC)
        return value
