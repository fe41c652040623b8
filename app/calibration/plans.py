"""Sampling plans for measurement campaigns."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray


def latin_hypercube_box(
    center_mm: ArrayLike, size_mm: ArrayLike, n: int, *, seed: int | None = 0
) -> NDArray[np.float64]:
    """``n`` Latin hypercube positions (n, 3) in mm inside an axis-aligned box.

    The box is centred on ``center_mm`` with edge lengths ``size_mm`` along the axes of the
    frame both are given in (the robot base frame for a region's sampling box; Li et al. 2023 use
    300 x 300 x 500 mm and 100 points per region). scipy's optimized LHS ("random-cd")
    spreads the points more evenly than a plain one.
    """
    c = np.asarray(center_mm, dtype=float).reshape(3)
    s = np.asarray(size_mm, dtype=float).reshape(3)
    if n < 1:
        raise ValueError("n must be >= 1")
    if np.any(s < 0):
        raise ValueError("box sizes must be >= 0")
    # scipy.stats is imported here, not at module level: it is a large share of a service
    # start, and only a sampling plan needs it
    from scipy.stats import qmc

    unit = qmc.LatinHypercube(d=3, optimization="random-cd", rng=seed).random(n)
    return c - s / 2.0 + unit * s
