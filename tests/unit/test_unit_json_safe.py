"""JSON that is always safe to store and read back (``app.db.base.json_safe``)."""

from __future__ import annotations

import hashlib
import json
import math
from datetime import UTC, datetime

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from app.db.base import MAX_JSON_DEPTH, json_safe, json_text, json_value, safe_text


def _strings(v: object) -> list[str]:
    if isinstance(v, dict):
        return [s for k, x in v.items() for s in [k, *_strings(x)]]
    if isinstance(v, list):
        return [s for x in v for s in _strings(x)]
    return [v] if isinstance(v, str) else []


def _strict(value: object) -> str:
    """What a strict reader requires: JSON without NaN, encodable as UTF-8, no NUL."""
    text = json.dumps(value, allow_nan=False, ensure_ascii=False)
    text.encode("utf-8")  # raises on a lone surrogate
    assert not any("\x00" in s for s in _strings(value))
    return text


def _depth(v: object) -> int:
    if isinstance(v, dict):
        return 1 + max((_depth(x) for x in v.values()), default=0)
    if isinstance(v, list):
        return 1 + max((_depth(x) for x in v), default=0)
    return 0


# --- json_safe ------------------------------------------------------------------------------


def test_lone_surrogates_and_nul_are_escaped_visibly() -> None:
    got = json_safe({"r": {"\ud800": 1, "k": "a\x00b\udfff"}, "ok": "é😀"})
    assert got == {"r": {"\\ud800": 1, "k": "a\\u0000b\\udfff"}, "ok": "é😀"}
    _strict(got)
    assert safe_text("plain") == "plain"


def test_non_finite_floats_and_exotic_values_become_strings() -> None:
    got = json_safe(
        {
            "nan": math.nan,
            "inf": [math.inf, -math.inf],
            "big": 10**5000,
            "np": np.float64(2.5),
            "arr": np.arange(3),
            "at": datetime(2026, 1, 2, tzinfo=UTC),
            "obj": object(),
            7: "int key",
            None: "null key",
        }
    )
    assert got["nan"] == "NaN" and got["inf"] == ["Infinity", "-Infinity"]
    assert got["big"].startswith("<integer of ") and got["np"] == 2.5
    assert got["arr"] == [0, 1, 2] and got["at"] == "2026-01-02T00:00:00+00:00"
    assert got["obj"].startswith("<object object")
    assert got["7"] == "int key" and got["None"] == "null key"  # as json_text names them
    _strict(got)


def test_depth_is_bounded() -> None:
    deep: list = []
    inner = deep
    for _ in range(500):
        inner.append([])
        inner = inner[0]
    got = json_safe({"deep": deep})
    assert _depth(got) <= MAX_JSON_DEPTH + 1
    _strict(got)


def test_size_is_bounded_keeping_the_small_members() -> None:
    value = {"poses": 3, "model_id": 7, "lines": [{"i": i, "c": [0.1] * 3} for i in range(5000)]}
    got = json_safe(value, max_bytes=10_000)
    assert got["poses"] == 3 and got["model_id"] == 7
    text = json.dumps(value["lines"], ensure_ascii=False, separators=(",", ":")).encode()
    assert got["lines"] == {
        "truncated": True,
        "json_bytes": len(text),
        "sha256": hashlib.sha256(text).hexdigest(),
    }
    assert len(json.dumps(got)) < 10_000
    whole = json_safe(["x" * 100] * 200, max_bytes=1000)
    assert whole["truncated"] is True and whole["json_bytes"] > 1000


def test_a_clean_value_is_returned_as_it_is() -> None:
    value = {"pose": {"x": 1.5, "y": -2.0}, "joints": [1.0] * 6, "region": None, "n": 3}
    assert json_safe(value) is value


# any code point, surrogates included, and often the ones that break a store
_chars = st.characters(codec=None, exclude_categories=()) | st.sampled_from("\ud800\udfff\x00")
_leaf = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(alphabet=_chars),
)


@settings(max_examples=300, deadline=None)
@given(
    st.recursive(
        _leaf,
        lambda inner: (
            st.lists(inner, max_size=4)
            | st.dictionaries(st.text(alphabet=_chars), inner, max_size=4)
        ),
        max_leaves=30,
    )
)
def test_json_safe_output_is_always_strict_json(value: object) -> None:
    got = json_safe(value)
    _strict(got)
    assert json_safe(got) == got  # idempotent: reading a stored value changes nothing


def test_the_engine_codec_round_trips_and_reads_what_it_refuses() -> None:
    value = {"pose": {"x": 1e-7, "y": 123456789.12345679}, "n": [1, 2], "s": "é😀"}
    assert json_value(json_text(value)) == value
    assert json_value('{"a": "\\ud800"}') == {"a": "\ud800"}  # the Rust parser refuses it
    assert json_value('{"n": ' + "9" * 5000 + "}") == {"n": "<integer of 5000 digits>"}
