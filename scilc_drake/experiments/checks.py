"""The checks every scenario block shares: one error class, choices, ranges.

A scenario block (scenarios, period knowledge, disturbances) checks its fields
with these and raises :class:`ScenarioError` naming the field; the command
lines print it as one line (exit status 2).
"""

import numpy as np

from scilc_drake.core.errors import InputError
from scilc_drake.core.files import MEMORY_FRACTION  # noqa: F401 (re-exported)
from scilc_drake.core.yaml_safety import shorten


class ScenarioError(InputError):
    """A scenario that cannot be loaded or is invalid (one line, for the user)."""


def check_choice(field_name: str, value, choices) -> None:
    """A field naming one of ``choices`` (a registry's keys); ScenarioError otherwise."""
    if value not in choices:
        raise ScenarioError(
            f"unknown {field_name} {shorten(repr(value))}; choose one of "
            f"{', '.join(choices)}"
        )


# What a run may ask of the machine (checked before anything is allocated).
MAX_STEPS_PER_TRIAL = 200_000  # explicit RK3 steps; ~1 min of wall time a trial
MIN_SAMPLES_PER_TRIAL = 20  # a trial must be sampled at least this often
RK3_STABILITY = 2.5  # an explicit RK3 step is stable up to ~2.5 / (fastest rate)
# The range of every time a scenario gives (checked before any arithmetic on it:
# a subnormal period made 1 / T infinite and the run a traceback).
MIN_PERIOD_S = 1e-3  # a trial, Td, the Gaussian mean
MIN_TIME_STEP_S = 1e-9  # a step or sample period: the grid, integrator, sampling
MAX_TIME_S = 1e12  # any time (s); what a run can afford is check_resources' call
RATE_RANGE = (1e-12, 1e15)  # 1/s or Hz: no subnormal, no infinite period
SEED_LIMIT = 2**32  # 0 <= seed < 2**32 (NumPy's default_rng takes any of them)
INTEGRATOR_ACCURACY_RANGE = (1e-10, 1.0)


def _check_range(name, value, low, high, unit: str, zero_allowed: bool) -> None:
    """A number (not a bool) finite and in [low, high] (or 0 when allowed)."""
    if zero_allowed and value == 0:
        return
    if (
        isinstance(value, bool)
        or not isinstance(value, int | float)
        or not np.isfinite(value)
        or not low <= value <= high
    ):
        allowed = "0 or " if zero_allowed else ""
        raise ScenarioError(
            f"{name} must be {allowed}in [{low:g}, {high:g}] {unit}, got {value}"
        )


def check_rate(name: str, value, zero_allowed: bool = False, unit: str = "1/s") -> None:
    """A rate (1/s or Hz) finite and in :data:`RATE_RANGE` (or 0 when allowed);
    what a run can afford is check_resources' call (the fastest rate's steps)."""
    _check_range(name, value, *RATE_RANGE, unit, zero_allowed)


def check_time(name: str, value, minimum: float, zero_allowed: bool = False) -> None:
    """A time (s) that is finite and in [minimum, MAX_TIME_S] (or 0 when allowed)."""
    _check_range(name, value, minimum, MAX_TIME_S, "s", zero_allowed)
