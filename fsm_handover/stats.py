"""Small statistics for benchmark summaries."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np


def wilson_interval(
    successes: int, trials: int, z: float = 1.959963984540054
) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (95 % by default)."""
    if trials <= 0:
        return (0.0, 1.0)
    if not 0 <= successes <= trials:
        raise ValueError(f"successes must be in [0, {trials}], got {successes}")
    p = successes / trials
    z2 = z * z
    denom = 1.0 + z2 / trials
    centre = (p + z2 / (2 * trials)) / denom
    half = z * math.sqrt(p * (1 - p) / trials + z2 / (4 * trials * trials)) / denom
    # the bounds are exactly 0 / 1 at 0 / n successes (rounding would leave 1 - 1e-16 < p)
    return (0.0 if successes == 0 else max(0.0, centre - half),
            1.0 if successes == trials else min(1.0, centre + half))


def median_p95(values: Sequence[float]) -> dict[str, float | None]:
    """Median and 95th percentile (``None`` for an empty sequence)."""
    arr = np.asarray([v for v in values if v is not None], dtype=float)
    if arr.size == 0:
        return {"median": None, "p95": None}
    return {"median": float(np.median(arr)), "p95": float(np.percentile(arr, 95))}


def median_max(values: Sequence[float]) -> dict[str, float | None]:
    """Median and maximum (``None`` for an empty sequence)."""
    arr = np.asarray([v for v in values if v is not None], dtype=float)
    if arr.size == 0:
        return {"median": None, "max": None}
    return {"median": float(np.median(arr)), "max": float(np.max(arr))}
