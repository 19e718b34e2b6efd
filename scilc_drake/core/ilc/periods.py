"""Period schedules: how long iteration i lasts.

Table I of the paper prints only the even iterations' periods. Decision: odd
iterations last Td = 10 s (the paper gives X_r(1) "its period is T = 10 s"), and
past iteration 20 the 20-iteration schedule repeats.
"""

from __future__ import annotations

import numpy as np

# Table I: T2, T4, ..., T20 in seconds.
TABLE_I_EVEN_PERIODS_S: tuple[float, ...] = (
    9.5, 9.0, 10.4, 10.2, 9.6, 8.6, 11.0, 11.2, 9.6, 10.5,
)  # fmt: skip


def table1_periods(num_iterations: int, odd_period_s: float = 10.0) -> np.ndarray:
    """Periods of iterations 1..N from Table I (odd ones ``odd_period_s``)."""
    _check_count(num_iterations)
    cycle = np.empty(2 * len(TABLE_I_EVEN_PERIODS_S))
    cycle[0::2] = odd_period_s
    cycle[1::2] = TABLE_I_EVEN_PERIODS_S
    return np.resize(cycle, num_iterations)


def gaussian_periods(
    num_iterations: int, mean_s: float = 10.0, std_s: float = 0.5, seed: int = 0
) -> np.ndarray:
    """Periods drawn from N(mean, std) with NumPy's PCG64 generator seeded by ``seed``."""
    _check_count(num_iterations)
    if mean_s <= 0 or std_s < 0:
        raise ValueError(f"need mean > 0 and std >= 0, got {mean_s}, {std_s}")
    periods = np.random.default_rng(seed).normal(mean_s, std_s, num_iterations)
    if np.any(periods <= 0):
        raise ValueError("a drawn period is not positive; lower the std")
    return periods


def _check_count(num_iterations: int) -> None:
    if int(num_iterations) != num_iterations or num_iterations < 1:
        raise ValueError(f"iterations must be an integer >= 1, got {num_iterations}")
