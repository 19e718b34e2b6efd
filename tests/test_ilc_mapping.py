"""The time mapping of eq. (19) and the two alignments, against hand values."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from scilc_drake.core.ilc import (
    LearningGrid,
    StretchCompress,
    TimeWarp,
    Variation,
    ZeroFill,
    evaluate_spline_derivatives,
    make_alignment,
    play_at,
    spline_coefficients,
    spline_rows,
)
from tests.helpers import B3, exactly, g_by_hand_b3
from tests.helpers import GRID as FINE_GRID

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


@pytest.mark.parametrize("td", [0.0, -1.0, math.inf, math.nan])
def test_a_grid_needs_a_finite_positive_td(td):
    with pytest.raises(
        ValueError, match=exactly(f"desired period Td must be positive, got {td}")
    ):
        LearningGrid(td, 100)


@pytest.mark.parametrize("count", [2.5, 1, 0])
def test_a_grid_needs_a_whole_number_of_at_least_two_intervals(count):
    with pytest.raises(
        ValueError, match=exactly(f"num_intervals must be an integer >= 2, got {count}")
    ):
        LearningGrid(10.0, count)


def test_a_grid_from_a_step_rounds_and_has_at_least_two_intervals():
    assert LearningGrid.from_step(10.0, 0.01).num_intervals == 1000
    assert LearningGrid.from_step(10.0, 4.0).num_intervals == 2  # round(2.5) = 2
    assert LearningGrid.from_step(10.0, 100.0).num_intervals == 2
    for step in (0.0, -0.1):
        with pytest.raises(
            ValueError, match=exactly(f"grid step must be positive, got {step}")
        ):
            LearningGrid.from_step(10.0, step)


def test_a_signal_of_three_dimensions_is_refused():
    with pytest.raises(
        ValueError,
        match=exactly("signal must be 1-D or 2-D (samples x dim), got (3, 2, 2)"),
    ):
        StretchCompress().to_grid(FINE_GRID, [0.0, 1.0, 2.0], np.zeros((3, 2, 2)), 2.0)


def test_a_trial_is_checked():
    stretch = StretchCompress()
    two = exactly("a trial needs at least two samples")
    with pytest.raises(ValueError, match=two):
        stretch.to_grid(FINE_GRID, [0.0], [1.0], 1.0)
    with pytest.raises(ValueError, match=two):  # times that are not a vector
        stretch.to_grid(FINE_GRID, [[0.0, 1.0], [2.0, 3.0]], np.zeros((2, 3)), 3.0)
    with pytest.raises(ValueError, match=exactly("3 sample times but 2 sample values")):
        stretch.to_grid(FINE_GRID, [0.0, 1.0, 2.0], np.zeros((2, 5)), 2.0)
    with pytest.raises(
        ValueError, match=exactly("trial sample times must increase strictly")
    ):
        stretch.to_grid(FINE_GRID, [0.0, 1.0, 1.0], [0.0, 1.0, 2.0], 2.0)
    with pytest.raises(
        ValueError, match=exactly("trial period must be positive, got 0.0")
    ):
        stretch.to_grid(FINE_GRID, [0.0, 1.0], [0.0, 1.0], 0.0)


def test_stretch_grid_coordinate_float_array_and_warp():
    stretch = StretchCompress()
    assert stretch.grid_coordinate(FINE_GRID, 2.0, 8.0) == 2.5
    assert isinstance(stretch.grid_coordinate(FINE_GRID, 2.0, 8.0), float)
    np.testing.assert_array_equal(
        stretch.grid_coordinate(FINE_GRID, [0, 4], 8.0), [0.0, 5.0]
    )
    warp = TimeWarp(10.0, 10.7, B3)
    for t in (1.0, 5.5):
        assert stretch.grid_coordinate(FINE_GRID, t, warp) == pytest.approx(
            10.0 * g_by_hand_b3(t / 10.7), abs=1e-12
        )


def test_zero_fill_keeps_the_grid_point_on_the_trials_end_to_a_millionth_of_a_step():
    """A trial ending at 6 s - 1e-9 (rounding) keeps the point 6 s; one ending
    half a hundredth of a step before it (6 - 5e-5 s) does not."""
    zero_fill = ZeroFill()
    for end, keeps in ((6.0 - 1e-9, True), (6.0 - 5e-5, False), (6.0, True)):
        times = np.linspace(0.0, end, 200)
        _, valid = zero_fill.to_grid(FINE_GRID, times, times, end)
        assert valid[600] == keeps
        assert valid[:600].all() and not valid[601:].any()


def test_zero_fill_plays_time_itself():
    zero_fill = ZeroFill()
    assert zero_fill.grid_coordinate(FINE_GRID, 3.25, 7.0) == 3.25
    np.testing.assert_array_equal(
        zero_fill.grid_coordinate(FINE_GRID, [1, 2], 7.0), [1.0, 2.0]
    )
    values = np.sin(FINE_GRID.points)
    np.testing.assert_allclose(
        zero_fill.from_grid(FINE_GRID, values, np.array([1.0, 2.5]), 7.0),
        np.sin([1.0, 2.5]),
        atol=1e-9,
    )
    assert zero_fill.grid_rate(FINE_GRID, 7.0) == 1.0


def scipy_spline(values):
    from scipy.interpolate import CubicSpline

    return CubicSpline(FINE_GRID.points, values, axis=0, bc_type="not-a-knot")


@pytest.mark.parametrize("coordinate", [0.0, 0.003, 0.5, 4.2371, 9.995, 10.0])
@pytest.mark.parametrize("with_rows", [False, True])
def test_spline_derivatives_are_scipys_with_the_chain_rule(coordinate, with_rows):
    """y, r dy/ds, r^2 d2y/ds2 against scipy's own evaluation of the spline
    (PPoly with derivatives), for a signal that is not a polynomial."""
    values = np.column_stack(
        [np.sin(FINE_GRID.points), np.exp(-0.3 * FINE_GRID.points)]
    )
    coefficients = spline_coefficients(FINE_GRID, values)
    rows = spline_rows(coefficients) if with_rows else None
    rate = 1.7
    out = evaluate_spline_derivatives(FINE_GRID, coefficients, coordinate, rate, rows)
    spline = scipy_spline(values)
    expected = np.vstack(
        [
            spline(coordinate),
            rate * spline(coordinate, 1),
            rate**2 * spline(coordinate, 2),
        ]
    )
    assert out.shape == (3, 2)
    np.testing.assert_allclose(out, expected, rtol=1e-9, atol=1e-12)
    default = evaluate_spline_derivatives(FINE_GRID, coefficients, coordinate)
    np.testing.assert_allclose(default[1], spline(coordinate, 1), rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize(("coordinate", "end"), [(-0.5, 0.0), (10.5, 10.0)])
def test_outside_the_grid_the_value_holds_with_zero_derivatives(coordinate, end):
    values = np.column_stack([np.sin(FINE_GRID.points), np.cos(FINE_GRID.points)])
    coefficients = spline_coefficients(FINE_GRID, values)
    out = evaluate_spline_derivatives(FINE_GRID, coefficients, coordinate, 2.0)
    np.testing.assert_allclose(out[0], [np.sin(end), np.cos(end)], atol=1e-12)
    np.testing.assert_array_equal(out[1:], np.zeros((2, 2)))


def test_play_at_is_the_spline_held_outside():
    values = np.sin(FINE_GRID.points)
    spline = scipy_spline(values)
    points = np.array([-1.0, 0.0, 3.3333, 9.996, 10.0, 12.0])
    expected = spline(np.clip(points, 0.0, 10.0))
    np.testing.assert_allclose(play_at(FINE_GRID, values, points), expected, atol=1e-12)
    one = play_at(FINE_GRID, values, 3.3333)
    assert np.ndim(one) == 0 and one == pytest.approx(float(spline(3.3333)), abs=1e-12)
    two = play_at(FINE_GRID, np.column_stack([values, 2 * values]), 9.996)
    np.testing.assert_allclose(two, [spline(9.996), 2 * spline(9.996)], atol=1e-12)


def test_spline_coefficients_need_one_value_per_grid_point():
    with pytest.raises(
        ValueError, match=exactly("grid signal has 5 samples, grid has 1001")
    ):
        spline_coefficients(FINE_GRID, np.zeros((5, 3)))


def test_unknown_names_are_refused_with_the_choices():
    with pytest.raises(
        ValueError,
        match=exactly("unknown method 'skew'; choose one of stretch, zero-fill, phase"),
    ):
        make_alignment("skew")
    assert make_alignment("zero-fill") == ZeroFill()
    with pytest.raises(
        ValueError,
        match=exactly(
            "unknown variation 'skew'; choose one of speed, truncation, warp"
        ),
    ):
        Variation.parse("skew")


def test_task_time_and_rate_of_each_variation():
    times = np.array([0.0, 2.0, 4.0])
    np.testing.assert_allclose(
        Variation.SPEED.task_time(times, 8.0, 10.0), times * 1.25
    )
    assert Variation.SPEED.task_rate(8.0, 10.0) == 1.25
    assert Variation.TRUNCATION.task_rate(8.0, 10.0) == 1.0
    warp = TimeWarp(10.0, 10.7, B3)
    assert Variation.WARP.task_rate(10.7, 10.0) == pytest.approx(10.0 / 10.7)
    np.testing.assert_allclose(
        Variation.WARP.task_rate(10.7, 10.0, times, warp), warp.rate(times)
    )
    np.testing.assert_allclose(
        Variation.WARP.task_time(times, 10.7, 10.0, warp), warp.phase(times)
    )
