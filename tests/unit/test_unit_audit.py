"""The audit spool's line codec and the summary a batch is audited with. No database: see
tests/api/test_api_audit.py for those."""

from __future__ import annotations

import hashlib
import json
import math
from datetime import UTC, datetime

import numpy as np
import pytest

from app.db.models import AUDIT_PAYLOAD_MAX_BYTES
from app.services.audit import batch_audit, decode_entry, encode_entry
from app.services.audit.batch import DETAIL_MAX_POSES, MAX_RUNS, run_lengths
from app.services.audit.spool import MAX_ENTRY_BYTES

# --- spool lines ----------------------------------------------------------------------------


def _entry(**kw: object) -> dict:
    e = {
        "uuid": "0" * 32,
        "at": datetime(2026, 12, 18, 8, 0, tzinfo=UTC),
        "robot_id": 1,
        "model_id": None,
        "api_key_name": "hmi",
        "route": "pcs/840d/exchange",
        "outcome": "protocol_error",
        "code": "bad_index",
        "request": {"r": {"100": 1.0}},
        "response": {},
    }
    e.update(kw)
    return e


def test_an_entry_line_is_one_utf8_json_line_and_decodes_back() -> None:
    line = encode_entry(_entry(request={"r": {"\ud800": 1, "x": math.nan}, "a": np.arange(2)}))
    assert line.endswith(b"\n") and line.count(b"\n") == 1
    line.decode("utf-8")  # strict
    d = decode_entry(line)
    assert d is not None and d["at"] == datetime(2026, 12, 18, 8, 0, tzinfo=UTC)
    assert d["request"] == {"r": {"\\ud800": 1, "x": "NaN"}, "a": [0, 1]}
    assert decode_entry(line[:-10]) is None  # a torn line
    assert decode_entry(b'{"no": "uuid"}\n') is None


def test_an_entry_too_large_is_shrunk_to_its_bound() -> None:
    big = {"poses": 100_000, "results": [{"index": i, "result": [0.1] * 6} for i in range(30_000)]}
    line = encode_entry(_entry(response=big))
    assert len(line) <= MAX_ENTRY_BYTES
    d = decode_entry(line)
    assert d is not None and d["response"]["poses"] == 100_000
    assert d["response"]["results"]["truncated"] is True
    assert len(json.dumps(d["response"])) <= AUDIT_PAYLOAD_MAX_BYTES


def test_a_huge_integer_survives_the_round_trip() -> None:
    d = decode_entry(b'{"uuid": "x", "request": {"n": ' + b"9" * 5000 + b"}}\n")
    assert d is not None and d["request"]["n"] == "<integer of 5000 digits>"


# --- batch summaries ------------------------------------------------------------------------


def test_run_lengths() -> None:
    assert run_lengths([]) == ([], 0)
    assert run_lengths([None] * 5) == ([[None, 5]], 0)
    assert run_lengths([None, None, "u", "u", None, "e"]) == (
        [[None, 2], ["u", 2], [None, 1], ["e", 1]],
        0,
    )
    runs, left = run_lengths([None, "u"] * 100, max_runs=10)
    assert len(runs) == 10 and left == 190 and runs[-1] == ["u", 1]


def test_batch_summary_counts_digests_and_is_bounded() -> None:
    n = 100_000
    codes = [None if i % 7 else "unreachable" for i in range(n)]
    codes[5] = "extrapolation"
    request = b'{"poses": [...]}'
    response = b'{"results": [...]}'
    s = batch_audit(
        codes=codes,
        model_id=4,
        requested_model_id=None,
        request_body=request,
        response_body=response,
        results=[{"index": i} for i in range(n)],
    )
    refused = sum(1 for c in codes if c)
    assert s.items == n and s.outcome == "partial"
    assert s.response["poses"] == n and s.response["answered"] == n - refused
    assert s.response["refused"] == {"extrapolation": 1, "unreachable": refused - 1}
    assert len(s.response["runs"]) == MAX_RUNS and s.response["runs_truncated"] > 0
    assert s.response["runs"][:3] == [["unreachable", 1], [None, 4], ["extrapolation", 1]]
    assert s.response["sha256"] == hashlib.sha256(response).hexdigest()
    assert s.request == {
        "poses": n,
        "model_id": None,
        "sha256": hashlib.sha256(request).hexdigest(),
        "bytes": len(request),
    }
    assert "results" not in s.response  # a long batch keeps no answers
    assert len(json.dumps({"request": s.request, "response": s.response})) < 4000


@pytest.mark.parametrize(
    ("codes", "outcome"),
    [([None, None], "ok"), ([None, "unreachable"], "partial"), (["a", "b"], "refused")],
)
def test_batch_outcome_and_short_batches_keep_their_answers(codes: list, outcome: str) -> None:
    results = [{"index": i, "result": {"model_id": 1}} for i in range(len(codes))]
    s = batch_audit(
        codes=codes,
        model_id=1,
        requested_model_id=1,
        request_body={"poses": [{"x": 1}]},
        response_body=None,
        results=results,
    )
    assert s.outcome == outcome and s.response["results"] == results
    canonical = json.dumps({"poses": [{"x": 1}]}, sort_keys=True, separators=(",", ":"))
    assert s.request["sha256"] == hashlib.sha256(canonical.encode()).hexdigest()
    assert len(codes) <= DETAIL_MAX_POSES


def test_drill_norms_merge_into_the_statistics_of_all_answers() -> None:
    """Sums per region merged over entries give the mean, RMS, min and max of every norm,
    and a region's Step 5 tool change is undone to find the desired position."""
    from app.services.audit.batch import answer_norms, drill_norms, merge_norms, norm_stats

    rng = np.random.default_rng(7)

    def answer(region: str | None, change: dict | None) -> dict:
        values = [*rng.uniform(-900, 900, 3), *rng.uniform(-170, 170, 3)]
        pose = dict(zip("xyzabc", values, strict=True))
        out = {"pose": pose, "predicted_error": rng.normal(size=3).tolist(),
               "correction": rng.normal(size=3).tolist()}  # fmt: skip
        if region:
            out["region"] = region
        if change:
            out["tool_change"] = change
        return out

    change = {"x": 1.0, "y": -2.0, "z": 3.0, "a": 0.5, "b": -0.2, "c": 0.1}
    answers = [answer("r1", change) for _ in range(7)] + [answer("r2", None) for _ in range(5)]
    sums: dict = {}
    merge_norms(sums, drill_norms(answers[:4]))
    merge_norms(sums, drill_norms(answers[4:]))
    norms = answer_norms(answers)
    for label, rows in (("r1", slice(0, 7)), ("r2", slice(7, 12))):
        for k, name in enumerate(("predicted", "correction", "shift")):
            v = norms[rows, k]
            got = norm_stats(sums[label][name])
            assert got is not None and got["n"] == len(v)
            assert got["mean_mm"] == pytest.approx(v.mean(), rel=1e-12)
            assert got["rms_mm"] == pytest.approx(np.sqrt(np.mean(v**2)), rel=1e-12)
            assert (got["min_mm"], got["max_mm"]) == (v.min(), v.max())
    np.testing.assert_allclose(norms[:, 1], np.linalg.norm([a["correction"] for a in answers],
                                                           axis=1))  # fmt: skip
    # without a tool change the command moved by the correction alone
    np.testing.assert_allclose(norms[7:, 2], norms[7:, 1], rtol=1e-9)
    assert not np.allclose(norms[:7, 2], norms[:7, 1])  # the tool change moved them more
    assert norm_stats(None) is None
