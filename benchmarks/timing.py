"""What both benchmark scripts time with: the SciPy tolerance ladder, the
alternating pairs (this machine's speed drifts; a drift slows both alike) and
the trial's figures they write as JSON."""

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


def trial_figures(period_s, repeats, drake, scipy, looser, ratio, difference) -> dict:
    """The JSON figures of one trial, the diagram against SciPy at matched accuracy.

    Args:
        drake: (median wall s, steps, derivative evaluations, largest error m).
        scipy: (rtol, median wall s, its solve_ivp solution, largest error m).
        looser: the ladder's (rtol, error) pairs looser than ``rtol``, or [].
    """
    drake_s, steps, evaluations, drake_error = drake
    rtol, scipy_s, solution, scipy_error = scipy
    return {
        "period_s": period_s,
        "repeats": repeats,
        "drake": {
            "wall_s": drake_s,
            "realtime_factor": period_s / drake_s,
            "steps": steps,
            "derivative_evaluations": evaluations,
            "largest_error_m": drake_error,
            "us_per_evaluation": 1e6 * drake_s / evaluations,
        },
        "scipy": {
            "rtol": rtol,
            "wall_s": scipy_s,
            "realtime_factor": period_s / scipy_s,
            "steps": len(solution.t) - 1,
            "derivative_evaluations": int(solution.nfev),
            "largest_error_m": scipy_error,
            "us_per_evaluation": 1e6 * scipy_s / solution.nfev,
        },
        "scipy_next_looser": (
            {"rtol": looser[-1][0], "largest_error_m": looser[-1][1]}
            if looser
            else None
        ),
        "ratio": ratio,
        "difference_m": difference,
    }
