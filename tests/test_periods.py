"""The period schedules (core.ilc.periods): Table I's periods and the Gaussian
draws, by hand and against NumPy's own generator, and their input checks.
"""

import numpy as np
import pytest

from scilc_drake.core.ilc import gaussian_periods, table1_periods
from tests.helpers import exactly


def test_table1_periods_by_hand():
    """Odd iterations last 10 s, even ones Table I's, the 20-cycle repeats."""
    even = [9.5, 9.0, 10.4, 10.2, 9.6, 8.6, 11.0, 11.2, 9.6, 10.5]
    cycle = [p for pair in zip([10.0] * 10, even, strict=True) for p in pair]
    np.testing.assert_array_equal(table1_periods(20), cycle)
    np.testing.assert_array_equal(table1_periods(45), (cycle * 3)[:45])
    np.testing.assert_array_equal(
        table1_periods(3, odd_period_s=12.0), [12.0, 9.5, 12.0]
    )
    np.testing.assert_array_equal(table1_periods(1), [10.0])


def test_gaussian_periods_are_numpys_pcg64_draws():
    np.testing.assert_array_equal(
        gaussian_periods(5), np.random.default_rng(0).normal(10.0, 0.5, 5)
    )
    np.testing.assert_array_equal(
        gaussian_periods(3, 8.0, 0.0, seed=4), [8.0, 8.0, 8.0]
    )
    np.testing.assert_array_equal(
        gaussian_periods(4, 0.5, 0.1, seed=9),
        np.random.default_rng(9).normal(0.5, 0.1, 4),
    )


@pytest.mark.parametrize(
    ("mean", "std"), [(0.0, 0.5), (-1.0, 0.5), (10.0, -0.1), (-1.0, -1.0)]
)
def test_gaussian_periods_need_a_positive_mean_and_a_std_of_at_least_0(mean, std):
    with pytest.raises(
        ValueError, match=exactly(f"need mean > 0 and std >= 0, got {mean}, {std}")
    ):
        gaussian_periods(3, mean, std)


def test_a_drawn_period_that_is_not_positive_is_refused():
    draws = np.random.default_rng(0).normal(1.0, 2.0, 50)
    assert draws.min() <= 0
    with pytest.raises(
        ValueError, match=exactly("a drawn period is not positive; lower the std")
    ):
        gaussian_periods(50, 1.0, 2.0)


@pytest.mark.parametrize("count", [0, -1, 2.5, 1.5])
def test_a_schedule_needs_a_whole_number_of_iterations(count):
    message = exactly(f"iterations must be an integer >= 1, got {count}")
    with pytest.raises(ValueError, match=message):
        table1_periods(count)
    with pytest.raises(ValueError, match=message):
        gaussian_periods(count)
