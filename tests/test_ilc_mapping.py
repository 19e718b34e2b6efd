"""The time mapping of eq. (19) and the two alignments, against hand values."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from scilc_drake.core.ilc import LearningGrid, StretchCompress, Variation, ZeroFill

GRID = LearningGrid(desired_period_s=10.0, num_intervals=100)


def trial_times(period_s, step_s=0.01):
    times = np.arange(0.0, period_s, step_s)
    return np.append(times, period_s) if period_s - times[-1] > 1e-12 else times


@pytest.mark.parametrize("period_s", [8.6, 10.0, 11.2])
def test_linear_ramp_maps_exactly(period_s):
    # y(t) = 3 t + 1 on [0, Ti] is y(s) = 3 Ti s / Td + 1 in the s-domain (eq. 19).
    t = trial_times(period_s)
    on_grid, valid = StretchCompress().to_grid(GRID, t, 3 * t + 1, period_s)
    expected = 3 * period_s * GRID.points / GRID.desired_period_s + 1
    np.testing.assert_allclose(on_grid, expected, rtol=0, atol=1e-12)
    assert valid.all()


def test_identity_when_period_equals_desired():
    t = GRID.points.copy()
    values = np.sin(t) + t**2
    on_grid, _ = StretchCompress().to_grid(GRID, t, values, 10.0)
    np.testing.assert_allclose(on_grid, values, rtol=0, atol=1e-12)
    back = StretchCompress().from_grid(GRID, on_grid, t, 10.0)
    np.testing.assert_allclose(back, values, rtol=0, atol=1e-12)


def test_stretch_of_short_trial_and_compress_of_long_trial():
    # A short trial (Ti = 5) ending at t = 5 lands on s = Td = 10: it is stretched.
    t = trial_times(5.0)
    on_grid, _ = StretchCompress().to_grid(GRID, t, t, 5.0)
    assert on_grid[-1] == pytest.approx(5.0)
    assert on_grid[50] == pytest.approx(2.5)  # s = 5 <-> t = 2.5
    # A long trial (Ti = 20) is compressed: s = 5 <-> t = 10.
    t = trial_times(20.0)
    on_grid, _ = StretchCompress().to_grid(GRID, t, t, 20.0)
    assert on_grid[50] == pytest.approx(10.0)


def test_from_grid_plays_at_the_trial_pace():
    grid_values = GRID.points * 2.0  # u(s) = 2 s
    # Played in a trial of Ti = 8: u(t) = 2 Td t / Ti = 2.5 t.
    t = np.array([0.0, 1.0, 4.0, 8.0])
    played = StretchCompress().from_grid(GRID, grid_values, t, 8.0)
    np.testing.assert_allclose(played, 2.5 * t, atol=1e-12)


def test_zero_fill_pads_a_short_trial_with_zeros():
    t = trial_times(7.25)
    on_grid, valid = ZeroFill().to_grid(GRID, t, t + 1.0, 7.25)
    inside = GRID.points <= 7.25
    np.testing.assert_allclose(on_grid[inside], GRID.points[inside] + 1.0, atol=1e-12)
    np.testing.assert_array_equal(on_grid[~inside], 0.0)
    np.testing.assert_array_equal(valid, inside)
    assert valid.sum() == 73  # grid points 0.0, 0.1, ..., 7.2


def test_zero_fill_drops_samples_past_td():
    t = trial_times(12.0)
    values = np.where(t <= 10.0, t, 1e6)  # anything past Td must not leak in
    on_grid, valid = ZeroFill().to_grid(GRID, t, values, 12.0)
    assert valid.all()
    np.testing.assert_allclose(on_grid, GRID.points, atol=1e-12)


def test_zero_fill_holds_the_last_value_past_td():
    played = ZeroFill().from_grid(GRID, GRID.points, np.array([5.0, 10.0, 11.5]), 11.5)
    np.testing.assert_allclose(played, [5.0, 10.0, 10.0])


def test_grid_rates():
    assert StretchCompress().grid_rate(GRID, 8.0) == pytest.approx(1.25)
    assert ZeroFill().grid_rate(GRID, 8.0) == 1.0


def test_vector_signals_map_per_column():
    t = trial_times(9.0)
    values = np.column_stack([t, -2 * t])
    on_grid, _ = StretchCompress().to_grid(GRID, t, values, 9.0)
    np.testing.assert_allclose(on_grid[:, 1], -2 * on_grid[:, 0], atol=1e-12)


def test_variation_task_time():
    assert Variation.SPEED.task_time(4.0, 8.0, 10.0) == pytest.approx(5.0)
    assert Variation.TRUNCATION.task_time(4.0, 8.0, 10.0) == 4.0
    assert Variation.parse("speed") is Variation.SPEED
    assert Variation.parse("warp") is Variation.WARP
    assert Variation.WARP.task_time(4.0, 8.0, 10.0) == pytest.approx(5.0)  # no warp
    with pytest.raises(ValueError, match="unknown variation"):
        Variation.parse("sideways")


@pytest.mark.parametrize(
    "bad",
    [
        dict(period_s=0.0),
        dict(period_s=-1.0),
        dict(period_s=float("nan")),
    ],
)
def test_bad_periods_are_rejected(bad):
    t = trial_times(5.0)
    with pytest.raises(ValueError, match="period"):
        StretchCompress().to_grid(GRID, t, t, **bad)


def test_non_increasing_times_are_rejected():
    with pytest.raises(ValueError, match="increase"):
        StretchCompress().to_grid(GRID, np.array([0.0, 1.0, 1.0]), np.zeros(3), 1.0)


@settings(max_examples=50, deadline=None)
@given(
    period_s=st.floats(min_value=5.0, max_value=15.0),
    slope=st.floats(min_value=-5, max_value=5),
    offset=st.floats(min_value=-5, max_value=5),
)
def test_round_trip_of_affine_signals_is_exact(period_s, slope, offset):
    # Linear interpolation reproduces affine signals, so t -> s -> t is exact.
    t = np.linspace(0.0, period_s, 37)
    values = slope * t + offset
    on_grid, _ = StretchCompress().to_grid(GRID, t, values, period_s)
    back = StretchCompress().from_grid(GRID, on_grid, t, period_s)
    np.testing.assert_allclose(back, values, atol=1e-9)


@settings(max_examples=50, deadline=None)
@given(
    period_s=st.floats(min_value=5.0, max_value=15.0),
    a=st.floats(min_value=-3, max_value=3),
    b=st.floats(min_value=-3, max_value=3),
)
def test_mapping_is_linear(period_s, a, b):
    t = np.linspace(0.0, period_s, 53)
    f, g = np.sin(t), np.cos(3 * t)
    for alignment in (StretchCompress(), ZeroFill()):
        combined, _ = alignment.to_grid(GRID, t, a * f + b * g, period_s)
        f_grid, _ = alignment.to_grid(GRID, t, f, period_s)
        g_grid, _ = alignment.to_grid(GRID, t, g, period_s)
        np.testing.assert_allclose(combined, a * f_grid + b * g_grid, atol=1e-12)
