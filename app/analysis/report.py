"""Accuracy reports of a model or a campaign: a JSON-able dict, its PNGs, one HTML page.

The residual table follows Li et al. 2023's Table 4: one row per method
(``Uncompensated`` first, then each compensation), one column per region, each cell the
|e| statistics of the test points of that region (n, mean, min, max, rms; mm), plus a column
``all``. ``improvement`` is Li et al. 2023's "accuracy improved by 91.06 %":
``(max_uncompensated - max_method) / max_uncompensated`` per region (and the same on the mean).

Inputs are arrays (the service layer reads them from the database): nominal positions and
errors in the robot base frame, mm. A campaign report is a model report without
compensated rows.

:func:`report_html` renders ONE self-contained page: inline CSS, the PNGs as base64 data
URIs, no scripts, no external URL.
"""

from __future__ import annotations

import base64
import datetime as dt
from collections.abc import Mapping, Sequence
from typing import Any, TypedDict

import jinja2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from app.analysis import plots
from app.analysis.stats import ErrorStats

UNCOMPENSATED = "Uncompensated"
ALL = "all"


def _vec(a: ArrayLike, n: int | None, name: str) -> NDArray[np.float64]:
    v = np.asarray(a, dtype=float)
    if v.ndim != 2 or v.shape[1] != 3 or (n is not None and len(v) != n):
        want = f"({n}, 3)" if n is not None else "(n, 3)"
        raise ValueError(f"{name} must be {want}, got shape {v.shape}")
    return v


class Cell(TypedDict):
    """|e| statistics of one table cell (the test points of one method and region), mm."""

    n: int
    mean_mm: float
    min_mm: float
    max_mm: float
    rms_mm: float


class Row(TypedDict):
    """One method's row of the residual table: a cell per column (None: no points)."""

    method: str
    cells: list[Cell | None]


def _stats(norms: NDArray[np.float64]) -> Cell | None:
    if norms.size == 0:
        return None
    st = ErrorStats.of(norms)
    return {"n": st.n, "mean_mm": st.mean, "min_mm": st.min, "max_mm": st.max, "rms_mm": st.rms}


def _histogram(values: NDArray[np.float64], edges: NDArray[np.float64]) -> dict[str, Any]:
    counts, _ = np.histogram(values, bins=edges)
    return {"edges_mm": edges.tolist(), "counts": counts.tolist()}


def model_report(  # noqa: C901
    *,
    nominal_xyz_mm: ArrayLike,
    uncompensated_mm: ArrayLike,
    compensated_mm: ArrayLike | Mapping[str, ArrayLike] | None = None,
    regions: Sequence[object] | NDArray[Any] | None = None,
    region_order: Sequence[str] | None = None,
    cv_residuals_mm: ArrayLike | None = None,
    histogram_bins: int = 20,
    max_vectors: int = 2000,
    title: str = "Accuracy report",
    info: Mapping[str, Any] | None = None,
    seed: int = 0,
    columns_are: str = "regions",
) -> dict[str, Any]:
    """Build the report dict (JSON-able) from per-point arrays.

    ``nominal_xyz_mm`` (n, 3) test positions, ``uncompensated_mm`` (n, 3) their errors
    without compensation, ``compensated_mm`` (n, 3) the errors left after compensation, or a
    mapping ``{method name: (n, 3)}`` for several (e.g. Li et al. 2023's "proposed, corresponding
    tool" and "adjacent region's tool"). ``regions`` (n,) a region name per point (``None``:
    one region ``all``); ``region_order`` the column order (default: first appearance).
    ``cv_residuals_mm`` (m,) cross-validated residuals |predicted - measured| of the model on
    its training campaign. At most ``max_vectors`` error vectors are kept (a seeded random
    subset, flagged) so the JSON stays small. ``info``: model metadata shown as given.
    ``columns_are``: what the labels name (``regions`` or ``campaigns``), for the captions.
    """
    p = _vec(nominal_xyz_mm, None, "nominal_xyz_mm")
    n = len(p)
    e0 = _vec(uncompensated_mm, n, "uncompensated_mm")
    methods: dict[str, NDArray[np.float64]] = {UNCOMPENSATED: e0}
    if compensated_mm is not None:
        if isinstance(compensated_mm, Mapping):
            for name, arr in compensated_mm.items():
                if name == UNCOMPENSATED:
                    raise ValueError(f"method name {UNCOMPENSATED!r} is reserved")
                methods[str(name)] = _vec(arr, n, f"compensated_mm[{name!r}]")
        else:
            methods["Compensated"] = _vec(compensated_mm, n, "compensated_mm")
    if regions is None:
        labels = np.full(n, ALL, dtype=object)
    else:
        labels = np.asarray([str(r) for r in regions], dtype=object)
        if len(labels) != n:
            raise ValueError(f"regions must have {n} labels, got {len(labels)}")
    seen = list(dict.fromkeys(labels.tolist()))
    if region_order is None:
        columns = seen
    else:
        columns = [str(r) for r in region_order]
        missing = set(seen) - set(columns)
        if missing:
            raise ValueError(f"region_order lacks regions {sorted(missing)}")
    if columns != [ALL]:
        columns = [*columns, ALL]
    masks = {c: (labels == c) if c != ALL else np.ones(n, dtype=bool) for c in columns}
    norms = {m: np.linalg.norm(e, axis=1) for m, e in methods.items()}

    rows: list[Row] = [
        {"method": m, "cells": [_stats(norms[m][masks[c]]) for c in columns]} for m in methods
    ]
    improvement: dict[str, dict[str, dict[str, float] | None]] = {}
    base = rows[0]["cells"]
    for row in rows[1:]:
        per: dict[str, dict[str, float] | None] = {}
        for c, b, cell in zip(columns, base, row["cells"], strict=True):
            if b is None or cell is None or b["max_mm"] <= 0 or b["mean_mm"] <= 0:
                per[c] = None
                continue
            per[c] = {
                "max_pct": 100.0 * (b["max_mm"] - cell["max_mm"]) / b["max_mm"],
                "mean_pct": 100.0 * (b["mean_mm"] - cell["mean_mm"]) / b["mean_mm"],
            }
        improvement[row["method"]] = per

    top = max(float(v.max()) for v in norms.values()) if n else 1.0
    edges = np.linspace(0.0, top if top > 0 else 1.0, histogram_bins + 1)
    error_histograms = {m: _histogram(v, edges) for m, v in norms.items()}

    cv_hist = None
    if cv_residuals_mm is not None:
        r = np.asarray(cv_residuals_mm, dtype=float).ravel()
        if r.size:
            cv_edges = np.linspace(0.0, float(r.max()) if r.max() > 0 else 1.0, histogram_bins + 1)
            cv_hist = {
                **_histogram(r, cv_edges),
                "n": int(r.size),
                "mean_mm": float(r.mean()),
                "max_mm": float(r.max()),
                "rms_mm": float(np.sqrt(np.mean(r**2))),
                "p95_mm": float(np.quantile(r, 0.95)),
            }

    keep = np.arange(n)
    subsampled = n > max_vectors
    if subsampled:
        keep = np.sort(np.random.default_rng(seed).choice(n, size=max_vectors, replace=False))
    axis_stats = {
        m: {
            ax: {"mean_mm": float(e[:, k].mean()), "std_mm": float(e[:, k].std())}
            for k, ax in enumerate("xyz")
        }
        for m, e in methods.items()
        if n
    }
    spread = np.ptp(p, axis=0) if n else np.zeros(3)
    plane = [("x", "y", "z")[k] for k in sorted(np.argsort(spread, kind="stable")[-2:])]
    return {
        "title": title,
        "generated_at": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
        "info": dict(info or {}),
        "n_points": n,
        "columns_are": columns_are,
        "methods": list(methods),
        "table": {"columns": columns, "rows": rows},
        "improvement": improvement,
        "axis_stats": axis_stats,
        "error_histograms": error_histograms,
        "cv_histogram": cv_hist,
        "error_vectors": {
            "subsampled": subsampled,
            "plane": plane,
            "nominal_xyz_mm": p[keep].tolist(),
            "region": labels[keep].tolist(),
            "errors_mm": {m: e[keep].tolist() for m, e in methods.items()},
        },
    }


def acceptance(
    report: Mapping[str, Any], tolerance_mm: float | None, *, method: str | None = None
) -> dict[str, Any]:
    """Pass/fail per column (region) of ``method``'s row (default: the last, i.e. the
    residual after compensation) against ``tolerance_mm``: a region passes when every point's
    |e| is within the tolerance (max |e| <= tolerance). The verdict is PASS when every region
    passes. Without a tolerance: ``{"tolerance_mm": None, "verdict": None}``."""
    rows = report["table"]["rows"]
    row = rows[-1] if method is None else next(r for r in rows if r["method"] == method)
    out: dict[str, Any] = {
        "tolerance_mm": tolerance_mm,
        "method": row["method"],
        "criterion": "max |e| <= tolerance (every point of the region)",
        "regions": [],
        "verdict": None,
    }
    if tolerance_mm is None:
        return out
    for column, cell in zip(report["table"]["columns"], row["cells"], strict=True):
        if column == ALL or cell is None:
            continue
        out["regions"].append(
            {
                "region": column,
                "n": cell["n"],
                "mean_mm": cell["mean_mm"],
                "max_mm": cell["max_mm"],
                "margin_mm": tolerance_mm - cell["max_mm"],
                "pass": cell["max_mm"] <= tolerance_mm,
            }
        )
    out["verdict"] = "PASS" if all(r["pass"] for r in out["regions"]) else "FAIL"
    return out


def report_pngs(report: Mapping[str, Any]) -> dict[str, bytes]:
    """The report's figures as PNG bytes, keyed by name (insertion order = page order):
    ``before_after`` (bars per region), ``histogram`` (CV residuals, or |e| before/after),
    ``error_vectors`` (3D quiver, uncompensated), ``heatmaps`` (e_x, e_y, e_z over the plane
    of the two widest-spread coordinates, uncompensated) and, with a compensation,
    ``heatmaps_compensated`` (the last method)."""
    out: dict[str, bytes] = {}
    if report["n_points"] == 0:
        return out
    methods = report["methods"]
    out["before_after"] = plots.before_after_png(report)
    out["histogram"] = plots.residual_histogram_png(report)
    out["error_vectors"] = plots.error_vectors_png(report, method=UNCOMPENSATED)
    out["heatmaps"] = plots.axis_heatmaps_png(report, method=UNCOMPENSATED)
    if len(methods) > 1:
        out["heatmaps_compensated"] = plots.axis_heatmaps_png(report, method=methods[-1])
    return out


def captions(report: Mapping[str, Any]) -> dict[str, str]:
    """Figure captions naming what the figures really show (columns, projection plane)."""
    what = report.get("columns_are", "regions")
    u, v = report["error_vectors"].get("plane", ["x", "y"])
    return {
        "before_after": f"Mean |e| per {what[:-1]} (bars) with [min, max] (whiskers), "
        "log scale, mm.",
        "histogram": "Distribution of the cross-validated residuals |e| (mm)."
        if report.get("cv_histogram")
        else "Distribution of |e| per method (mm).",
        "error_vectors": "Uncompensated error vectors at the nominal positions (base frame, "
        "mm; arrows scaled as printed).",
        "heatmaps": f"Uncompensated error components e_x, e_y, e_z (mm) over the nominal "
        f"{u}-{v} positions (base frame).",
        "heatmaps_compensated": f"Error components left after compensation (mm) over the "
        f"nominal {u}-{v} positions.",
    }


_ENV = jinja2.Environment(
    loader=jinja2.PackageLoader("app", "templates"),
    autoescape=True,
    undefined=jinja2.StrictUndefined,
)
_PAGE = _ENV.get_template("report.html")  # package data beside the console's templates


def format_mm(value: float) -> str:
    """The page's number format: 4 decimals, as Li et al. 2023's Table 4."""
    return f"{value:.4f}"


def png_data_uri(png: bytes) -> str:
    """``data:image/png;base64,...`` for an inline <img>."""
    return "data:image/png;base64," + base64.b64encode(png).decode("ascii")


def report_html(report: Mapping[str, Any], pngs: Mapping[str, bytes]) -> str:
    """One self-contained HTML page: inline CSS, every PNG inline (data URI), no scripts,
    no external references."""
    images = [(name, png_data_uri(data)) for name, data in pngs.items()]
    return _PAGE.render(report=report, images=images, captions=captions(report), fmt=format_mm)
