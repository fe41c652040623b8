"""PNG renderers for the analysis results (matplotlib, Agg canvas, no pyplot state).

Every function builds its own :class:`matplotlib.figure.Figure` on a ``FigureCanvasAgg`` and
returns PNG bytes: no global pyplot figure registry, so the functions are safe to call from
a web server's worker threads. Units are in every axis label (mm, mm^2, deg).
"""

from __future__ import annotations

import functools
import io
import textwrap
from collections.abc import Mapping, Sequence
from types import ModuleType
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.spatial.distance import pdist

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from app.analysis.semivariogram import SemivariogramResult
    from app.analysis.tcp_uncertainty import TcpUncertaintyResult

AXIS_COLOURS = {"x": "tab:red", "y": "tab:green", "z": "tab:blue", "norm": "tab:purple"}


def variance_label(value: float, scale: float) -> str:
    """A variance in mm² to 3 significant digits; below 1e-6 of ``scale`` (the sill) or
    1e-9 mm² it is shown as 0 (a fitted nugget of 1e-20 mm² is zero within the fit)."""
    if abs(value) < max(1e-6 * abs(scale), 1e-9):
        return "0 mm²"
    return f"{value:.3g} mm²"


@functools.cache
def _matplotlib() -> ModuleType:
    """matplotlib with the Agg backend, imported on the first picture: it is a large share of
    the service's start-up, and only the report and picture routes draw."""
    import matplotlib

    matplotlib.use("Agg")  # no display on the service host; before anything imports pyplot
    import matplotlib.backends.backend_agg
    import matplotlib.figure

    return matplotlib


def _new_figure(**kwargs: Any) -> Figure:
    """A :class:`matplotlib.figure.Figure` on its own Agg canvas (no pyplot state)."""
    mpl = _matplotlib()
    fig = mpl.figure.Figure(**kwargs)
    mpl.backends.backend_agg.FigureCanvasAgg(fig)
    return fig


def _png(fig: Figure, dpi: int = 110) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


def semivariogram_figure_png(result: SemivariogramResult, title: str | None = None) -> bytes:
    """Empirical semivariogram points (marker area ~ pair count) and the fitted model."""
    fig = _new_figure(figsize=(6.4, 4.2), layout="constrained")
    ax = fig.add_subplot()
    ok = result.counts > 0
    colour = AXIS_COLOURS.get(result.axis, "k")
    if np.any(ok):
        sizes = 12 + 60 * result.counts[ok] / result.counts[ok].max()
        ax.scatter(
            result.bin_centres_deg[ok],
            result.gamma_mm2[ok],
            s=sizes,
            color=colour,
            alpha=0.8,
            label="empirical (marker ~ pairs)",
            zorder=3,
        )
    if result.fit is not None:
        m = result.fit.model
        ax.plot(
            result.curve_h_deg,
            result.curve_gamma_mm2,
            color="k",
            lw=1.5,
            label=(
                f"{m.kind}: nugget {variance_label(m.nugget, m.sill)}, "
                f"sill {variance_label(m.sill, m.sill)}, range {m.len_scale:.3g}°"
            ),
        )
    ax.axhline(result.variance_mm2, color="0.5", ls="--", lw=1, label="sample variance")
    ax.set_xlim(0, result.max_lag_deg)
    ax.set_ylim(bottom=0)
    ax.set_xlabel("joint distance h (deg)")
    label = "‖Δe‖²" if result.axis == "norm" else f"e_{result.axis}"
    ax.set_ylabel(f"semivariance γ(h) of {label} (mm²)")
    ax.set_title(
        textwrap.fill(title or f"Semivariogram, axis {result.axis} (n = {result.n_points})", 60),
        fontsize=10,
    )
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    return _png(fig)


def tcp_uncertainty_figure_png(result: TcpUncertaintyResult, *, max_points: int = 4000) -> bytes:
    """3 rows (x, y, z) x one column per TCP error level: |Δe_k| over joint distance h for a
    random subsample of the pairs, and the binned rms |Δe_k| = sqrt(2 γ) (Li et al. 2023, Figs
    3-5)."""
    levels = result.levels
    q = result.joints_deg
    h = pdist(q)
    ii, jj = np.triu_indices(len(q), 1)
    rng = np.random.default_rng(0)
    pick = rng.choice(len(h), size=min(max_points, len(h)), replace=False)
    centres = result.bin_centres_deg
    fig = _new_figure(figsize=(3.6 * len(levels) + 0.6, 8.4), layout="constrained")
    axes = fig.subplots(3, len(levels), squeeze=False, sharex=True)
    for c, lv in enumerate(levels):
        for k, name in enumerate(("x", "y", "z")):
            ax = axes[k, c]
            d = np.abs(lv.errors_mm[ii[pick], k] - lv.errors_mm[jj[pick], k])
            ax.scatter(h[pick], d, s=2, alpha=0.25, color=AXIS_COLOURS[name], rasterized=True)
            ax.plot(
                centres,
                np.sqrt(2.0 * lv.binned_gamma_mm2[k]),
                color="k",
                lw=1.4,
                label="rms |Δe| per lag bin",
            )
            ax.axvline(result.small_lag_deg, color="0.4", ls=":", lw=1, label="small-lag threshold")
            if k == 0 and c == 0:
                ax.legend(fontsize=7, loc="center right", framealpha=0.9)
            ax.set_ylim(bottom=0)
            ax.grid(alpha=0.3)
            ax.text(
                0.02,
                0.97,
                f"γ small-lag ×{lv.ratio_vs_no_error[k]:.2f} vs no TCP error\n"
                f"small/large lag {lv.similarity_index[k]:.2f}",
                transform=ax.transAxes,
                va="top",
                fontsize=7.5,
                bbox={"facecolor": "white", "alpha": 0.8, "edgecolor": "none"},
            )
            if k == 0:
                rot = f", ±{lv.tcp_rotation_error_deg:g}°" if lv.tcp_rotation_error_deg else ""
                ax.set_title(f"TCP error ±{lv.tcp_error_mm:g} mm{rot}", fontsize=10)
            if k == 2:
                ax.set_xlabel("joint distance h (deg)")
            if c == 0:
                ax.set_ylabel(f"|Δe_{name}| (mm)")
    fig.suptitle(
        f"Error similarity under TCP calibration error (n = {result.n}, joint errors "
        f"±{result.joint_error_deg:g}°, {result.joint_errors.replace('_', ' ')})",
        fontsize=11,
    )
    return _png(fig, dpi=90)


# ---------------------------------------------------------------- report figures


def residual_histogram_png(report: Mapping[str, Any]) -> bytes:
    """Histogram of the cross-validated residuals |predicted - measured| (mm), or of the
    error norms before/after compensation when the report has no CV residuals."""
    fig = _new_figure(figsize=(6.4, 3.8), layout="constrained")
    ax = fig.add_subplot()
    cv = report.get("cv_histogram")
    if cv is not None:
        edges = np.asarray(cv["edges_mm"])
        ax.stairs(cv["counts"], edges, fill=True, alpha=0.6, color="tab:blue", label="CV")
        ax.axvline(cv["mean_mm"], color="k", ls="--", lw=1, label=f"mean {cv['mean_mm']:.3f} mm")
        ax.axvline(cv["max_mm"], color="tab:red", ls=":", lw=1, label=f"max {cv['max_mm']:.3f} mm")
        ax.set_title("Cross-validated residuals |e| (mm)")
    if cv is None:
        for name, hist in report.get("error_histograms", {}).items():
            ax.stairs(hist["counts"], np.asarray(hist["edges_mm"]), alpha=0.7, label=name)
        ax.set_title("Positioning error |e| per method")
    ax.set_xlabel("residual |e| (mm)")
    ax.set_ylabel("points")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _png(fig)


def before_after_png(report: Mapping[str, Any]) -> bytes:
    """Grouped bars per region: mean (bar) and max (whisker top) of |e| for every method row
    of the Table 4 layout (uncompensated first)."""
    table = report["table"]
    regions: Sequence[str] = table["columns"]
    rows = table["rows"]
    x = np.arange(len(regions))
    width = 0.8 / max(len(rows), 1)
    fig = _new_figure(figsize=(max(6.4, 1.6 * len(regions) + 2), 4.0), layout="constrained")
    ax = fig.add_subplot()
    for r, row in enumerate(rows):
        mean = np.array([np.nan if c is None else c["mean_mm"] for c in row["cells"]])
        lo = np.array([np.nan if c is None else c["min_mm"] for c in row["cells"]])
        hi = np.array([np.nan if c is None else c["max_mm"] for c in row["cells"]])
        pos = x - 0.4 + width * (r + 0.5)
        ax.bar(pos, mean, width * 0.9, label=row["method"], alpha=0.8)
        ax.errorbar(pos, mean, yerr=[mean - lo, hi - mean], fmt="none", ecolor="k", lw=1)
    ax.set_xticks(x, list(regions))
    ax.set_yscale("log")
    what = str(report.get("columns_are", "regions"))[:-1]
    ax.set_xlabel(what)
    ax.set_ylabel(f"|e| per {what}: mean, [min, max] (mm)")
    ax.set_title("Before / after compensation")
    ax.grid(alpha=0.3, axis="y", which="both")
    ax.legend(fontsize=8)
    return _png(fig)


def error_vectors_png(report: Mapping[str, Any], *, method: str = "Uncompensated") -> bytes:
    """3D quiver of error vectors at their nominal positions (base frame), coloured by |e|;
    arrows scaled so the largest is ~8 % of the workspace extent (the scale is printed)."""
    import mpl_toolkits.mplot3d  # noqa: F401  registers the 3d projection
    from matplotlib import colormaps

    vec = report["error_vectors"]
    p = np.asarray(vec["nominal_xyz_mm"], dtype=float).reshape(-1, 3)
    e = np.asarray(vec["errors_mm"][method], dtype=float).reshape(-1, 3)
    fig = _new_figure(figsize=(6.8, 5.6), layout="constrained")
    ax = fig.add_subplot(projection="3d")
    if len(p):
        mag = np.linalg.norm(e, axis=1)
        extent = float(np.max(np.ptp(p, axis=0))) or 1.0
        scale = 0.08 * extent / (float(mag.max()) or 1.0)
        cmap = colormaps["viridis"]
        norm_mag = mag / (mag.max() or 1.0)
        ax.quiver(
            p[:, 0],
            p[:, 1],
            p[:, 2],
            e[:, 0] * scale,
            e[:, 1] * scale,
            e[:, 2] * scale,
            colors=cmap(norm_mag),
            linewidth=0.8,
        )
        sm = _matplotlib().cm.ScalarMappable(
            norm=_matplotlib().colors.Normalize(0, float(mag.max())), cmap=cmap
        )
        fig.colorbar(sm, ax=ax, shrink=0.6, label=f"|e| {method} (mm)")
        ax.set_title(f"Error vectors ({method}), arrows ×{scale:.3g}", fontsize=10)
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_zlabel("z (mm)")
    return _png(fig)


def axis_heatmaps_png(report: Mapping[str, Any], *, method: str = "Uncompensated") -> bytes:
    """Per-axis maps: error component e_x, e_y, e_z (colour, mm, symmetric scale) over the
    nominal positions projected on the report's ``plane`` (the two base-frame coordinates
    that spread most: x-y for a table, y-z for a barrel skin)."""
    vec = report["error_vectors"]
    p = np.asarray(vec["nominal_xyz_mm"], dtype=float).reshape(-1, 3)
    e = np.asarray(vec["errors_mm"][method], dtype=float).reshape(-1, 3)
    names = ("x", "y", "z")
    plane = vec.get("plane") or ["x", "y"]
    u, v = names.index(plane[0]), names.index(plane[1])
    fig = _new_figure(figsize=(13.5, 4.2), layout="constrained")
    from matplotlib.layout_engine import ConstrainedLayoutEngine  # loaded by _new_figure

    engine = fig.get_layout_engine()
    assert isinstance(engine, ConstrainedLayoutEngine)  # layout="constrained"
    engine.set(wspace=0.08)  # room between a colorbar and the next panel
    axes = fig.subplots(1, 3, squeeze=False)[0]
    for k, name in enumerate(names):
        ax = axes[k]
        lim = float(np.max(np.abs(e[:, k]))) if len(e) else 1.0
        sc = ax.scatter(p[:, u], p[:, v], c=e[:, k], s=14, cmap="coolwarm", vmin=-lim, vmax=lim)
        bar = fig.colorbar(sc, ax=ax, fraction=0.05, pad=0.02)
        bar.set_label(f"e_{name} (mm)", labelpad=2)
        ax.set_xlabel(f"{names[u]} (mm)")
        ax.set_ylabel(f"{names[v]} (mm)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(f"e_{name} over {names[u]}-{names[v]} ({method})", fontsize=10)
    fig.suptitle(f"Error components over the nominal {names[u]}-{names[v]} positions (base frame)")
    return _png(fig)
