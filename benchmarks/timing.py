"""What both benchmark scripts time with: the SciPy tolerance ladder and the
alternating pairs (this machine's speed drifts; a drift slows both alike)."""

from __future__ import annotations

import statistics
import time

# SciPy's rtol candidates: 1-2-3-5 per decade, loosest first
SCIPY_LADDER = [k * 10.0**-e for e in range(2, 9) for k in (5, 3, 2, 1)]


def time_alternately(first, second, repeats: int) -> tuple[float, float, float]:
    """(median of first, median of second, median of the per-pair ratios), after a
    warm-up of each; the two are called one after the other, ``repeats`` times."""
    first()
    second()
    first_s, second_s = [], []
    for _ in range(repeats):
        started = time.perf_counter()
        first()
        first_s.append(time.perf_counter() - started)
        started = time.perf_counter()
        second()
        second_s.append(time.perf_counter() - started)
    ratio = statistics.median(a / b for a, b in zip(first_s, second_s, strict=True))
    return statistics.median(first_s), statistics.median(second_s), ratio
