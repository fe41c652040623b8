"""One summary of error magnitudes: count, mean, min, max and RMS.

Calibration residuals, campaign errors, cross-validated and drilled errors are all reported
by these five numbers; :class:`ErrorStats` computes them once, from the norms or from the
running sums an audit entry keeps, and writes them under the key names each report has
always used (``mean_mm`` in the API's tables, ``mean`` in calibration diagnostics and the
simulator's summaries). Units are the caller's: mm for positions, deg for angles.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike


@dataclass(frozen=True)
class ErrorStats:
    """``n`` values and their mean, min, max and RMS (NaN when ``n`` is 0)."""

    n: int
    mean: float
    min: float
    max: float
    rms: float

    @classmethod
    def of(cls, norms: ArrayLike) -> ErrorStats:
        """Of the values ``norms`` (any shape, flattened): error norms, residuals."""
        v = np.asarray(norms, dtype=float).ravel()
        if v.size == 0:
            return cls(0, math.nan, math.nan, math.nan, math.nan)
        return cls(
            int(v.size),
            float(v.mean()),
            float(v.min()),
            float(v.max()),
            float(np.sqrt(np.mean(v**2))),
        )

    @classmethod
    def of_sums(cls, sums: Sequence[float]) -> ErrorStats:
        """From running sums ``[n, sum, sum of squares, min, max]`` (mergeable across
        batches, as the audit keeps them)."""
        n = int(sums[0])
        if n == 0:
            return cls(0, math.nan, math.nan, math.nan, math.nan)
        return cls(n, sums[1] / n, float(sums[3]), float(sums[4]), math.sqrt(max(sums[2], 0.0) / n))

    def mm(self) -> dict[str, float | int]:
        """``n``, ``mean_mm``, ``min_mm``, ``max_mm``, ``rms_mm``: the API's table cells."""
        return {
            "n": self.n,
            "mean_mm": self.mean,
            "min_mm": self.min,
            "max_mm": self.max,
            "rms_mm": self.rms,
        }

    def plain(self, *keys: str) -> dict[str, float | int]:
        """``n``, ``mean``, ``min``, ``max``, ``rms`` (or only ``keys``): the calibration
        diagnostics' and the simulator's summaries."""
        out: dict[str, float | int] = {
            "n": self.n,
            "mean": self.mean,
            "min": self.min,
            "max": self.max,
            "rms": self.rms,
        }
        return {k: out[k] for k in keys} if keys else out
