"""Model accuracy reports (JSON, one PNG, one self-contained HTML page) from the stored data.

The numerics and figures are :mod:`app.analysis.report` and :mod:`app.analysis.plots`; this
module reads the database and calls them.

Reports recompute the k-fold cross-validation in process (the residual array is not stored,
only its summary in ``metrics.cv``): the same folds (k and seed of the stored run) on the
model's campaigns, so on unchanged campaigns the recomputed mean equals the stored one.
Reports are cached per (model, campaign sizes, last audit entry, active model, tolerance),
since models are immutable.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from typing import Any

import numpy as np
from sqlalchemy import select
from sqlalchemy.orm import Session

from app.analysis import plots
from app.analysis.iso9283 import campaign_figures
from app.analysis.report import (
    UNCOMPENSATED,
    acceptance,
    model_report,
    report_html,
    report_pngs,
)
from app.compensation.crossval import CVResult, cross_validate_model
from app.db.models import ActiveModel, AuditEntry, Campaign, ErrorModelRow
from app.errors import ProblemError
from app.services.audit.batch import desired_positions, drill_norms, merge_norms, norm_stats
from app.services.campaigns import campaign_arrays
from app.services.models import get_model_row
from app.services.training import CV_FOLDS, build_model, training_set

CV_DRILL_ROW = "Expected after compensation (CV residual)"
MAX_AUDIT_ENTRIES = 20_000
"""Newest audit entries of a model a report reads (a drill run is a few hundred poses)."""


def _cv_settings(row: ErrorModelRow) -> tuple[int, int]:
    cv = (row.metrics or {}).get("cv") or {}
    return int(cv.get("k", CV_FOLDS)), int(cv.get("seed", 0))


def _report_inputs(db: Session, row: ErrorModelRow) -> dict[str, Any]:
    """Per-point arrays of the model's training campaigns and their held-out CV errors,
    cross-validated as trained (folds within each region when the samples carry regions):
    one column per sampled region when every campaign samples one, else one per campaign."""
    k, seed = _cv_settings(row)
    ts = training_set(db, list(row.campaign_ids))
    n = len(ts.joints)
    if n < 2:
        raise ProblemError(409, f"model {row.id}: its campaigns hold {n} point(s)")
    model = build_model(db, row, ts)
    try:
        cv: CVResult = cross_validate_model(
            model,
            ts.joints,
            ts.nominal,
            ts.errors,
            k=min(k, n),
            seed=seed,
            sample_regions=ts.region_ids,
        )
    except ValueError as exc:
        raise ProblemError(409, f"model {row.id}: no cross-validation possible: {exc}") from None
    if ts.region_ids is not None:
        names = ts.region_names
        labels = np.array([names[int(r)] for r in ts.region_ids], dtype=object)
        columns_are, strata = "regions", "within each region"
    else:
        labels = np.array([f"campaign {int(c)}" for c in ts.campaign_ids], dtype=object)
        columns_are, strata = "campaigns", "over the pooled campaigns"
    return {
        "nominal": ts.nominal,
        "errors": ts.errors,
        "predicted": cv.predicted_mm,
        "residuals": cv.residuals_mm,
        "labels": labels,
        "order": list(dict.fromkeys(labels.tolist())),
        "columns_are": columns_are,
        "cv_source": f"recomputed in process: {min(k, n)}-fold (seed {seed}) {strata}, as trained",
        "notes": [],
    }


def _audit_entries(db: Session, model_id: int) -> list[AuditEntry]:
    q = (
        select(AuditEntry)
        .where(AuditEntry.model_id == model_id)
        .where(AuditEntry.route.in_(("compensate", "compensate/batch")))
        .order_by(AuditEntry.id.desc())
        .limit(MAX_AUDIT_ENTRIES)
    )
    return list(reversed(list(db.scalars(q))))


def drill_run(
    entries: list[AuditEntry], cv_cells: dict[str, dict[str, Any] | None]
) -> dict[str, Any] | None:
    """Summary of a model's /compensate answers: per region (or ``all``) the error the model
    predicted for the uncompensated robot at each answered pose, the correction applied, and
    the CV residual expected after compensation; refusals by code. None without answers.

    A batch entry carries its answers' norm sums (``norms``, app.services.audit.batch), so
    every pose of every batch counts; the map of desired positions has the poses whose
    answers the log keeps (single answers and short batches)."""
    if not entries:
        return None
    sums: dict[str, dict[str, list[float]]] = {}
    detailed: list[dict[str, Any]] = []
    refused: dict[str, int] = {}

    def refuse(code: str | None, count: int = 1) -> None:
        refused[code or "error"] = refused.get(code or "error", 0) + count

    for entry in entries:
        response = entry.response or {}
        if entry.route == "compensate":
            if entry.outcome == "ok":
                detailed.append(response)
                merge_norms(sums, drill_norms([response]))
            else:
                refuse(entry.code)
            continue
        items = response.get("results", [])
        answers = [it["result"] for it in items if it.get("result") is not None]
        detailed += answers
        if "norms" in response:  # every pose of the batch, answered or refused
            merge_norms(sums, response["norms"])
            for code, count in (response.get("refused") or {}).items():
                refuse(code, int(count))
            continue
        merge_norms(sums, drill_norms(answers))  # an entry written before the sums
        for it in items:
            if it.get("result") is None:
                refuse((it.get("error") or {}).get("code"))
    columns = [c for c in sums if c != "all"] or ["all"]
    if columns != ["all"]:
        columns.append("all")
    total: dict[str, list[float]] = {}
    for by_norm in sums.values():
        merge_norms({"all": total}, {"all": by_norm})

    def cells(name: str) -> list[dict[str, float | int] | None]:
        return [norm_stats((total if c == "all" else sums[c]).get(name)) for c in columns]

    return {
        "audit_entries": len(entries),
        "first_at": entries[0].at.isoformat(),
        "last_at": entries[-1].at.isoformat(),
        "answered": int(total["predicted"][0]) if total else 0,
        "refused": dict(sorted(refused.items())),
        "columns": columns,
        "rows": [
            {"what": "Predicted error e(q) at the model's TCP", "cells": cells("predicted")},
            {"what": "Position correction c - p", "cells": cells("correction")},
            {
                "what": "Command shift |command - desired| (with the Step 5 tool change)",
                "cells": cells("shift"),
            },
            {"what": CV_DRILL_ROW, "cells": [cv_cells.get(c) for c in columns]},
        ],
        "desired_xyz_mm": desired_positions(detailed[:2000]).tolist(),
        "note": "The audit log holds what the service answered, not where the drill landed: "
        "'before' is what the service corrected at each answered pose (the model's predicted "
        "error, and the whole command shift including a region's tool change), 'after' the "
        "cross-validated residual expected of the model. Measure the drilled holes (a "
        "verification campaign) for the real after-compensation error.",
    }


_cache: OrderedDict[tuple, dict[str, Any]] = OrderedDict()
_cache_lock = threading.Lock()
_CACHE_SIZE = 8


def _cache_key(db: Session, row: ErrorModelRow) -> tuple:
    sizes = tuple(
        (c.id, c.point_count)
        for c in db.scalars(select(Campaign).where(Campaign.id.in_(list(row.campaign_ids))))
    )
    last = db.scalar(
        select(AuditEntry.id)
        .where(AuditEntry.model_id == row.id)
        .order_by(AuditEntry.id.desc())
        .limit(1)
    )
    act = db.get(ActiveModel, row.robot_id)
    return (row.id, sizes, last, act.model_id if act else None)


def _iso_figures(db: Session, row: ErrorModelRow) -> list[dict[str, Any]]:
    """ISO 9283 pose accuracy and repeatability of each training campaign (uncompensated
    robot), or the labelled fallback (:func:`app.analysis.iso9283.campaign_figures`)."""
    out = []
    for cid in row.campaign_ids:
        data = campaign_arrays(db=db, campaign_id=cid)
        figures = campaign_figures(data["joints"], data["measured"], data["nominal"])
        out.append({"campaign_id": int(cid), **figures})
    return out


def model_report_data(
    *, db: Session, model_id: int, tolerance_mm: float | None = None
) -> dict[str, Any]:
    """The model's report as a JSON-able dict (see :class:`app.schemas.analysis.ModelReportOut`);
    404 unknown model, 409 not ready. ``tolerance_mm``: judge each region's cross-validated
    residual against it (``acceptance``: PASS when every point's |e| is within it)."""
    row = get_model_row(db=db, model_id=model_id)
    if row.status != "ready":
        raise ProblemError(409, f"model {model_id} is {row.status}, not ready", code="not_ready")
    key = (*_cache_key(db, row), tolerance_mm)
    with _cache_lock:
        hit = _cache.get(key)
        if hit is not None:
            _cache.move_to_end(key)
            return hit
    inp = _report_inputs(db, row)
    n = len(inp["errors"])
    notes = list(inp["notes"])
    if row.n_points is not None and row.n_points != n:
        notes.append(
            f"the campaigns hold {n} points now, the model was trained on {row.n_points}: "
            "the cross-validation ran on the current points"
        )
    act = db.get(ActiveModel, row.robot_id)
    cv = (row.metrics or {}).get("cv") or {}
    info = {
        "model": row.id,
        "kind": row.kind,
        "robot": row.robot_id,
        "campaigns": ", ".join(str(c) for c in row.campaign_ids),
        "report columns": inp["columns_are"],
        "active": "yes" if act is not None and act.model_id == row.id else "no",
        "trained points": row.n_points,
        "stored CV mean / max (mm)": (
            f"{cv['mean_mm']:.4f} / {cv['max_mm']:.4f}" if "mean_mm" in cv else "-"
        ),
        "correction limit (mm)": (
            f"{row.correction_limit_mm:.4f}" if row.correction_limit_mm is not None else "-"
        ),
        "finished": row.finished_at.isoformat(timespec="seconds") if row.finished_at else "-",
        "CV residuals": inp["cv_source"],
    }
    method = "CV-predicted residual"
    report = model_report(
        nominal_xyz_mm=inp["nominal"],
        uncompensated_mm=inp["errors"],
        compensated_mm={method: inp["errors"] - inp["predicted"]},
        regions=inp["labels"],
        region_order=inp["order"],
        cv_residuals_mm=inp["residuals"],
        title=f"Model {row.id} ({row.kind}) accuracy report",
        columns_are=inp["columns_are"],
        info=info,
    )
    columns = report["table"]["columns"]
    cv_cells = dict(zip(columns, report["table"]["rows"][1]["cells"], strict=True))
    drill = drill_run(_audit_entries(db, row.id), cv_cells)
    if drill is None:
        notes.append(
            "no drill run: the audit log has no /compensate answers of this model yet, so the "
            "before/after section is left out"
        )
    elif inp["columns_are"] == "campaigns":
        drill["rows"][-1]["cells"] = [cv_cells.get("all") for _ in drill["columns"]]
    report.update(
        acceptance=acceptance(report, tolerance_mm, method=method),
        iso9283=_iso_figures(db, row),
        model_id=row.id,
        cv_source=inp["cv_source"],
        columns_are=inp["columns_are"],
        drill_run=drill,
        orientation=((row.metrics or {}).get("cv") or {}).get("orientation"),
        notes=notes,
    )
    with _cache_lock:
        _cache[key] = report
        while len(_cache) > _CACHE_SIZE:
            _cache.popitem(last=False)
    return report


def model_report_png(report: dict[str, Any]) -> bytes:
    """One summary figure: mean and [min, max] |e| per region (or campaign), uncompensated
    against the CV-predicted residual (the Table 4 numbers as bars)."""
    return plots.before_after_png(report)


_DRILL_TEMPLATE = None


def model_report_page(report: dict[str, Any]) -> str:
    """The self-contained HTML page: :func:`app.analysis.report.report_html` (table, CV,
    figures, images inline) plus the drill-run section and the notes."""
    import jinja2

    from app.analysis.report import format_mm

    global _DRILL_TEMPLATE
    if _DRILL_TEMPLATE is None:
        env = jinja2.Environment(
            loader=jinja2.PackageLoader("app", "templates"),
            autoescape=True,
            undefined=jinja2.StrictUndefined,
        )
        _DRILL_TEMPLATE = env.get_template("report_extra.html")
    page = report_html(report, report_pngs(report))
    extra = _DRILL_TEMPLATE.render(report=report, fmt=format_mm, uncompensated=UNCOMPENSATED)
    head, sep, tail = page.rpartition("</body>")
    return head + extra + sep + tail if sep else page + extra
