"""What a run's iterations say: the study metrics and the one "converged" rule.

Pure NumPy, no Drake: a run's per-iteration records (``summary.json``'s
``iterations``, a sweep cell's, a real robot's log) are a list of mappings
with ``max_error`` (and ``max_force``, ``phase_error_s``, ...) per iteration,
the first being iteration 1.

"Converged" is *staying* at or below :data:`CONVERGED_FRACTION` of iteration
1's ``max_error`` from some iteration to the last, through at least the last
:data:`STAY_WINDOW` iterations (the last half of a shorter run): touching it
once and rising again, or dipping below it only at the end, is a lucky dip.

Every study's tables and reports read :data:`METRICS`, name -> :class:`Metric`.
A new metric is one function here plus one line in :data:`METRICS`; a study's
runs table holds the metrics its spec names (``metrics:``; by default
:data:`RUN_METRICS`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

# one iteration's record of a run (summary.json's 'iterations': max_error, ...)
Record = Mapping[str, Any]

CONVERGED_FRACTION = 0.05  # of iteration 1's max_error
STAY_WINDOW = 10  # converged: at or below it through at least the last 10
TAIL_ITERATIONS = 10  # the tail: the median of the last 10 over iteration 1


# ---- on one sequence ---------------------------------------------------------------
def first_at_or_below(
    values: Sequence[float], fraction: float = CONVERGED_FRACTION
) -> int | None:
    """The first iteration (1-based) whose value is <= ``fraction`` x the first's."""
    if not len(values):
        return None
    threshold = fraction * values[0]
    for index, value in enumerate(values):
        if value <= threshold:
            return index + 1
    return None


def stays_at_or_below_from(
    values: Sequence[float], fraction: float = CONVERGED_FRACTION
) -> int | None:
    """The iteration (1-based) from which every value to the last is <=
    ``fraction`` x the first's; None when the last is above it."""
    if not len(values):
        return None
    threshold = fraction * values[0]
    stays = None
    for index in range(len(values) - 1, -1, -1):  # the last run of values below
        if values[index] > threshold:
            break
        stays = index + 1
    return stays


def tail_ratio(values: Sequence[float], count: int = TAIL_ITERATIONS) -> float | None:
    """The median of the last ``count`` values over the first (None: no values)."""
    if not len(values):
        return None
    return float(np.median(values[-count:]) / values[0])


def converged_from(
    stays_from: int | None, iterations: int, window: int = STAY_WINDOW
) -> int | None:
    """The rule: ``stays_from`` if the run stays at or below the threshold
    through at least the last ``window`` iterations (the last half of a run
    shorter than 2 ``window``), else None."""
    if stays_from is None:
        return None
    window = max(1, min(window, iterations // 2))
    return stays_from if iterations - stays_from + 1 >= window else None


# ---- on a run's records ------------------------------------------------------------
def measure(records: Sequence[Record], name: str) -> list[float]:
    """The values of measure ``name`` over the iterations that have it."""
    return [record[name] for record in records if record.get(name) is not None]


def _errors(records: Sequence[Record]) -> list[float]:
    return measure(records, "max_error")


def _forces(records: Sequence[Record]) -> list[float]:
    return measure(records, "max_force")


def _first(values: Sequence[float]) -> float | None:
    return values[0] if values else None


def _last(values: Sequence[float]) -> float | None:
    return float(values[-1]) if values else None


def _largest_after_first(name: str) -> Callable[[Sequence[Record]], float | None]:
    def largest(records: Sequence[Record]) -> float | None:
        values = measure(records[1:], name)
        return float(max(values)) if values else None

    return largest


def _converged_from(records: Sequence[Record]) -> int | None:
    errors = _errors(records)
    return converged_from(stays_at_or_below_from(errors), len(errors))


@dataclass(frozen=True)
class Metric:
    """One number per run, from its records (None: not defined for the run).

    ``when_none``: how a report prints None ('never' for an iteration that
    was never reached)."""

    compute: Callable[[Sequence[Record]], float | int | None]
    doc: str
    when_none: str = "n/a"


PERCENT = f"{CONVERGED_FRACTION:.0%}"
METRICS: dict[str, Metric] = {
    "iterations_to_5pct": Metric(
        lambda r: first_at_or_below(_errors(r)),
        f"the first iteration whose max_error is <= {PERCENT} of iteration 1's",
        "never",
    ),
    "stays_below_5pct_from": Metric(
        lambda r: stays_at_or_below_from(_errors(r)),
        f"the iteration from which max_error stays <= {PERCENT} of iteration 1's",
        "never",
    ),
    "converged_from": Metric(
        _converged_from,
        "stays_below_5pct_from if it holds through the last "
        f"{STAY_WINDOW} iterations (the converged rule)",
        "never",
    ),
    "tail_ratio": Metric(
        lambda r: tail_ratio(_errors(r)),
        f"the median max_error of the last {TAIL_ITERATIONS} iterations / iteration 1's",
    ),
    "first_max_error": Metric(lambda r: _first(_errors(r)), "iteration 1's max_error"),
    "final_max_error": Metric(lambda r: _last(_errors(r)), "the last max_error"),
    "iterations": Metric(lambda r: len(_errors(r)), "iterations run"),
    "first_max_force": Metric(lambda r: _first(_forces(r)), "iteration 1's max_force"),
    "force_iterations_to_5pct": Metric(
        lambda r: first_at_or_below(_forces(r)),
        f"the first iteration whose max_force is <= {PERCENT} of iteration 1's",
        "never",
    ),
    "final_max_force": Metric(lambda r: _last(_forces(r)), "the last max_force"),
    "largest_phase_error_s": Metric(
        _largest_after_first("phase_error_s"),
        "the largest phase_error_s after iteration 1 (the fitted phase's error)",
    ),
    "largest_online_phase_error_s": Metric(
        _largest_after_first("online_phase_error_s"),
        "the largest online_phase_error_s after iteration 1 (the online estimate's)",
    ),
}
# a runs table's metrics when its spec names none (the sweep's runs.csv columns)
RUN_METRICS = (
    "iterations_to_5pct",
    "stays_below_5pct_from",
    "tail_ratio",
    "final_max_error",
    "iterations",
)


def run_metrics(
    records: Sequence[Record], names: Sequence[str] = RUN_METRICS
) -> dict[str, float | int | None]:
    """{name: value} of the metrics ``names`` of one run's records."""
    return {name: METRICS[name].compute(records) for name in names}
