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
- ``response.norms``: for the model report's drill run, per region (``all`` for a global
  model) the count, sum, sum of squares, min and max of three norms over the answered poses:
  the predicted error, the correction and the command shift (:func:`drill_norms`), so that
  the report's mean, RMS, min and max cover every pose of every batch;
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

import numpy as np
from numpy.typing import NDArray

from app.analysis.stats import ErrorStats
from app.db.base import json_safe
from app.kinematics import poses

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


DRILL_NORMS = ("predicted", "correction", "shift")
"""The norms of :func:`drill_norms`, in order: |predicted error|, |c - p| and |command -
desired| (with a region's Step 5 tool change), all mm."""


def desired_positions(answers: Sequence[Mapping[str, Any]]) -> NDArray[np.float64]:
    """The desired positions p (n, 3) mm of answers: c - correction, c the commanded position
    before Step 5's tool change (command = T . tool_change, so T = command . tool_change^-1)."""
    if not answers:
        return np.zeros((0, 3))
    command = poses.pose_to_matrix([[a["pose"][k] for k in "xyzabc"] for a in answers])
    correction = np.array([a["correction"] for a in answers], dtype=float).reshape(-1, 3)
    changes: dict[tuple[float, ...], list[int]] = {}
    for i, a in enumerate(answers):
        if a.get("tool_change"):
            changes.setdefault(tuple(a["tool_change"][k] for k in "xyzabc"), []).append(i)
    for change, rows in changes.items():  # one change per region: a few groups
        command[rows] = command[rows] @ poses.invert(poses.pose_to_matrix(change))
    return command[:, :3, 3] - correction


def answer_norms(
    answers: Sequence[Mapping[str, Any]], desired: NDArray[np.float64] | None = None
) -> NDArray[np.float64]:
    """The :data:`DRILL_NORMS` (n, 3) of answers (mm); ``desired`` (n, 3) defaults to
    :func:`desired_positions`."""
    if not answers:
        return np.zeros((0, 3))
    p = desired_positions(answers) if desired is None else desired
    command = np.array([[a["pose"][k] for k in "xyz"] for a in answers], dtype=float)
    predicted = np.array([a["predicted_error"] for a in answers], dtype=float).reshape(-1, 3)
    correction = np.array([a["correction"] for a in answers], dtype=float).reshape(-1, 3)
    return np.stack(
        [np.linalg.norm(v, axis=1) for v in (predicted, correction, command - p)], axis=1
    )


def drill_norms(answers: Sequence[Mapping[str, Any]]) -> dict[str, dict[str, list[float]]]:
    """``{region: {norm: [n, sum, sum of squares, min, max]}}`` over the answers (mm, mm²):
    sums that merge across entries into a mean, RMS, min and max (:func:`merge_norms`)."""
    norms = answer_norms(answers)
    labels = np.array([str(a.get("region") or "all") for a in answers], dtype=object)
    out: dict[str, dict[str, list[float]]] = {}
    for label in dict.fromkeys(labels.tolist()):
        v = norms[labels == label]
        out[label] = {
            name: [
                len(col),
                float(col.sum()),
                float(col @ col),
                float(col.min()),
                float(col.max()),
            ]
            for name, col in zip(DRILL_NORMS, v.T, strict=True)
        }
    return out


def merge_norms(into: dict[str, dict[str, list[float]]], more: Mapping[str, Any]) -> None:
    """Add the :func:`drill_norms` sums ``more`` into ``into`` (per region and norm)."""
    for label, cells in more.items():
        mine = into.setdefault(str(label), {})
        for name, c in cells.items():
            m = mine.get(name)
            if m is None:
                mine[name] = [float(x) for x in c]
            else:
                m[0] += c[0]
                m[1] += c[1]
                m[2] += c[2]
                m[3] = min(m[3], c[3])
                m[4] = max(m[4], c[4])


def norm_stats(c: Sequence[float] | None) -> dict[str, float | int] | None:
    """``n``, ``mean_mm``, ``min_mm``, ``max_mm``, ``rms_mm`` of merged sums; None for none."""
    if not c or c[0] == 0:
        return None
    return ErrorStats.of_sums(c).mm()


def batch_audit(
    *,
    codes: Sequence[str | None],
    model_id: int | None,
    requested_model_id: int | None,
    request_body: bytes | Mapping[str, Any] | None,
    response_body: bytes | Mapping[str, Any] | None,
    results: Sequence[Any] | None = None,
    norms: Mapping[str, Any] | None = None,
) -> BatchAudit:
    """The audit of one batch answer.

    ``codes``: per pose, in order, None when answered, else the refusal code; ``model_id``:
    the model that answered, ``requested_model_id`` the one the request named (None: the
    active one); ``request_body`` / ``response_body``: the bodies as received and sent
    (bytes; a JSON value is digested in canonical form); ``results``: the answers as the
    response lists them (dicts, or pydantic models dumped without their None fields), kept
    when the batch has at most :data:`DETAIL_MAX_POSES` poses; ``norms``: the answers'
    :func:`drill_norms`."""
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
    if norms is not None:
        response["norms"] = dict(norms)
    if results is not None and n <= DETAIL_MAX_POSES:
        response["results"] = [
            r.model_dump(exclude_none=True) if hasattr(r, "model_dump") else r for r in results
        ]
    request = {"poses": n, "model_id": requested_model_id, **body_digest(request_body)}
    outcome = "ok" if n_refused == 0 else ("refused" if n_refused == n else "partial")
    return BatchAudit(outcome=outcome, request=request, response=response, items=n)
