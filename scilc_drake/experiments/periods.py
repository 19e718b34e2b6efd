"""The trials' periods: the schedule of T_i and how a trial varies, as variants.

A scenario's ``periods`` block holds Td and two tagged variants, each with
only its own fields:

    periods:
      desired_period_s: 10.0
      schedule: !Gaussian {mean_s: 10.0, std_s: 0.5}   # !Table1 {}, !Listed {periods_s: [...]}
      variation: !Warp {size: 0.2, harmonics: 3}       # !Speed {}, !Truncation {}

A kind's name alone (``schedule: table1``, ``variation: speed``) is its
variant with its defaults. A new schedule or variation is one class and one
``register`` line (:data:`PERIOD_SCHEDULES`, :data:`VARIATIONS`); a variation
must also be one the core's :class:`~scilc_drake.core.ilc.Variation` plays.
"""

from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from scilc_drake.core.ilc import Variation, gaussian_periods, table1_periods
from scilc_drake.core.typed import VariantRegistry
from scilc_drake.experiments.checks import MIN_PERIOD_S, ScenarioError, check_time

# Table I repeats every 20 iterations: its longest period is in the first 20
TABLE1_CYCLE = 20


def _check_integer(name: str, value, low: int, high: int) -> None:
    if (
        not isinstance(value, int)
        or isinstance(value, bool)
        or not low <= value <= high
    ):
        raise ScenarioError(
            f"{name} must be an integer in [{low}, {high}], got {value!r}"
        )


# ---- schedules: T_1, T_2, ... -----------------------------------------------------
@dataclass
class ScheduleNotTagged:
    """A ``periods.schedule`` mapping without a tag: refused (give !Gaussian {}, ...)."""

    name: ClassVar[str] = "untagged"


PERIOD_SCHEDULES = VariantRegistry("period schedule", ScheduleNotTagged)


@PERIOD_SCHEDULES.register
@dataclass
class Gaussian:
    """T_i ~ N(mean_s, std_s), drawn from the scenario's seed."""

    name: ClassVar[str] = "gaussian"
    # the mean and the standard deviation of T_i (s)
    mean_s: float = 10.0
    std_s: float = 0.5

    def validate(self, block: str) -> None:
        check_time(f"{block}.mean_s", self.mean_s, MIN_PERIOD_S)
        check_time(f"{block}.std_s", self.std_s, 0.0)

    def periods(
        self, iterations: int, seed: int, desired_period_s: float
    ) -> np.ndarray:
        return gaussian_periods(iterations, self.mean_s, self.std_s, seed)

    def longest_s(self, iterations: int, desired_period_s: float) -> float:
        return self.mean_s + 6.0 * self.std_s  # Gaussian, 6 sigma

    def draws_from_seed(self) -> bool:
        return True


@PERIOD_SCHEDULES.register
@dataclass
class Table1:
    """The paper's Table I (its even iterations; the odd ones at Td)."""

    name: ClassVar[str] = "table1"

    def validate(self, block: str) -> None:
        """Nothing of its own to check."""

    def periods(
        self, iterations: int, seed: int, desired_period_s: float
    ) -> np.ndarray:
        return table1_periods(iterations, desired_period_s)

    def longest_s(self, iterations: int, desired_period_s: float) -> float:
        return max(float(np.max(table1_periods(TABLE1_CYCLE, desired_period_s))), 0.0)

    def draws_from_seed(self) -> bool:
        return False


@PERIOD_SCHEDULES.register
@dataclass
class Listed:
    """The periods listed, one per iteration at least."""

    name: ClassVar[str] = "listed"
    # T_1, T_2, ... (s)
    periods_s: list[float] = field(default_factory=list)

    def validate(self, block: str) -> None:
        if not self.periods_s:
            raise ScenarioError(f"{block}.periods_s must list the periods (s)")
        for period in self.periods_s:
            check_time(f"every period in {block}.periods_s", period, MIN_PERIOD_S)

    def periods(
        self, iterations: int, seed: int, desired_period_s: float
    ) -> np.ndarray:
        if len(self.periods_s) < iterations:
            raise ScenarioError(
                f"periods.schedule.periods_s lists {len(self.periods_s)} periods for "
                f"{iterations} iterations"
            )
        return np.asarray(self.periods_s[:iterations], dtype=float)

    def longest_s(self, iterations: int, desired_period_s: float) -> float:
        return float(max(self.periods_s[:iterations]))

    def draws_from_seed(self) -> bool:
        return False


# ---- variations: how a trial differs from the task ---------------------------------
@dataclass
class VariationNotTagged:
    """A ``periods.variation`` mapping without a tag: refused (give !Speed {}, ...)."""

    name: ClassVar[str] = "untagged"


VARIATIONS = VariantRegistry("variation", VariationNotTagged)
DEFAULT_WARP_HARMONICS = 3


class _Uniform:
    """What the variations without a warp share."""

    # the number of harmonics a known phase map may have (the learner is
    # sized for it; a uniform pace has none, the default warp's K)
    harmonics: ClassVar[int] = DEFAULT_WARP_HARMONICS
    size: ClassVar[float] = 0.0

    def validate(self, block: str) -> None:
        """Nothing of its own to check."""

    @property
    def variation(self) -> Variation:
        return Variation(self.name)


@VARIATIONS.register
@dataclass
class Speed(_Uniform):
    """The task at another pace: y_d(Td t / T_i) on [0, T_i] (the paper's pHRI case)."""

    name: ClassVar[str] = "speed"


@VARIATIONS.register
@dataclass
class Truncation(_Uniform):
    """The task at its pace, cut short or run long: y_d(t) on [0, T_i] (Li, Xu & Huang)."""

    name: ClassVar[str] = "truncation"


@VARIATIONS.register
@dataclass
class Warp:
    """The pace changes within the trial: y_d(s_i(t)), s_i a smooth warp from
    0 to Td (core.ilc.warps), drawn per trial from the seed."""

    name: ClassVar[str] = "warp"
    # the size sum |b_k| of each trial's time warp (0: the uniform pace of
    # speed; below 1)
    size: float = 0.0
    # its number of harmonics K
    harmonics: int = DEFAULT_WARP_HARMONICS

    def validate(self, block: str) -> None:
        if (
            isinstance(self.size, bool)
            or not isinstance(self.size, int | float)
            or not np.isfinite(self.size)
            or not 0.0 <= self.size < 1.0
        ):
            raise ScenarioError(f"{block}.size must be in [0, 1), got {self.size!r}")
        _check_integer(f"{block}.harmonics", self.harmonics, 1, 20)

    @property
    def variation(self) -> Variation:
        return Variation.WARP
