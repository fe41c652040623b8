"""ErrorStats (app.analysis.stats): one summary of error magnitudes, from values or sums."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.analysis.stats import ErrorStats


def test_error_stats_of_values_and_of_sums_agree() -> None:
    v = np.random.default_rng(3).gamma(2.0, 0.1, 101)
    a = ErrorStats.of(v)
    b = ErrorStats.of_sums([len(v), v.sum(), v @ v, v.min(), v.max()])
    assert a.n == b.n == 101 and (a.min, a.max) == (b.min, b.max) == (v.min(), v.max())
    assert a.mean == pytest.approx(v.mean(), rel=1e-15) and b.mean == pytest.approx(a.mean)
    assert a.rms == pytest.approx(np.sqrt(np.mean(v**2)), rel=1e-15)
    assert b.rms == pytest.approx(a.rms, rel=1e-12)
    assert a.plain("mean", "rms") == {"mean": a.mean, "rms": a.rms}
    assert set(a.mm()) == {"n", "mean_mm", "min_mm", "max_mm", "rms_mm"}
    empty = ErrorStats.of([])
    assert empty.n == 0 and math.isnan(empty.mean) and math.isnan(empty.rms)
