"""How a batch answer is audited: a summary and digests, bounded in size whatever the batch.

A 100 000-pose batch answered in full would make a 47 MB audit row (and a 60 MB page of
``GET /audit``). Its entry holds instead:

- ``request``: the pose count, the model asked for, and the SHA-256 and size of the request
  body as received;
- ``response``: the model that answered, the counts (answered, refused by code), the
  per-pose outcomes run-length encoded (``runs``: ``[code, count]`` pairs in pose order,
  ``code`` null for an answer; at most :data:`MAX_RUNS` pairs, the rest counted in
  ``runs_truncated``), and the SHA-256 and size of the response body as sent, so a client's
  copy of the answers can be checked against the log. Models are immutable: the answers can
  be recomputed from the request and the model.
- a short batch (at most :data:`DETAIL_MAX_POSES` poses) also keeps its ``results`` as
  answered, like a single /compensate entry.

The entry is a few kB at most, and the rate limit can charge the batch by its pose count
(:attr:`BatchAudit.items`).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from app.db.base import json_safe

DETAIL_MAX_POSES = 10
"""A batch of at most this many poses keeps each answer in its audit entry."""
MAX_RUNS = 100
"""Run-length pairs kept per entry (alternating outcomes would otherwise list every pose)."""


@dataclass(frozen=True)
class BatchAudit:
    """The ``outcome``, ``request`` and ``response`` of a batch's audit entry, and
    ``items``: the poses it answered (what a rate limit should charge)."""

    outcome: str
    request: dict[str, Any]
    response: dict[str, Any]
    items: int


def body_digest(body: bytes | Mapping[str, Any] | Sequence[Any] | None) -> dict[str, Any]:
    """``sha256`` and ``bytes`` of a body: the bytes as given, or a JSON value's canonical
    text (sorted keys, no spaces, UTF-8)."""
    if body is None:
        return {"sha256": None, "bytes": None}
    if not isinstance(body, bytes | bytearray | memoryview):
        text = json.dumps(json_safe(body, max_bytes=None), sort_keys=True, separators=(",", ":"))
        body = text.encode("utf-8")
    body = bytes(body)
    return {"sha256": hashlib.sha256(body).hexdigest(), "bytes": len(body)}


def run_lengths(codes: Sequence[str | None], max_runs: int = MAX_RUNS) -> tuple[list, int]:
    """``[[code, count], ...]`` of consecutive equal codes (the first ``max_runs`` runs),
    and how many runs were left out."""
    runs: list[list[Any]] = []
    total = 0
    prev: object = object()  # equal to no code
    for code in codes:
        if code == prev:
            if total <= max_runs:
                runs[-1][1] += 1
            continue
        prev = code
        total += 1
        if total <= max_runs:
            runs.append([code, 1])
    return runs, total - len(runs)


def batch_audit(
    *,
    codes: Sequence[str | None],
    model_id: int | None,
    requested_model_id: int | None,
    request_body: bytes | Mapping[str, Any] | None,
    response_body: bytes | Mapping[str, Any] | None,
    results: Sequence[Any] | None = None,
) -> BatchAudit:
    """The audit of one batch answer.

    ``codes``: per pose, in order, None when answered, else the refusal code; ``model_id``:
    the model that answered, ``requested_model_id`` the one the request named (None: the
    active one); ``request_body`` / ``response_body``: the bodies as received and sent
    (bytes; a JSON value is digested in canonical form); ``results``: the answers as the
    response lists them (dicts, or pydantic models dumped without their None fields), kept
    when the batch has at most :data:`DETAIL_MAX_POSES` poses."""
    n = len(codes)
    refused: dict[str, int] = {}
    for code in codes:
        if code is not None:
            refused[code] = refused.get(code, 0) + 1
    n_refused = sum(refused.values())
    runs, left_out = run_lengths(codes)
    response: dict[str, Any] = {
        "model_id": model_id,
        "poses": n,
        "answered": n - n_refused,
        "refused": dict(sorted(refused.items())),
        "runs": runs,
        **({"runs_truncated": left_out} if left_out else {}),
        **body_digest(response_body),
    }
    if results is not None and n <= DETAIL_MAX_POSES:
        response["results"] = [
            r.model_dump(exclude_none=True) if hasattr(r, "model_dump") else r for r in results
        ]
    request = {"poses": n, "model_id": requested_model_id, **body_digest(request_body)}
    outcome = "ok" if n_refused == 0 else ("refused" if n_refused == n else "partial")
    return BatchAudit(outcome=outcome, request=request, response=response, items=n)
