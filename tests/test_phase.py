"""The phase a trial followed: DTW after the trial, the online estimate during it."""

import math

import numpy as np
import pytest

from scilc_drake.core.ilc import (
    DTypeLaw,
    ImpedanceInverseLaw,
    LearningGrid,
    OnlinePhaseEstimator,
    PeriodVaryingILC,
    PhaseAlignment,
    StretchCompress,
    TimeWarp,
    estimate_warp,
    warp_coefficients,
)
from scilc_drake.core.ilc.phase import _spread, resample_trial
from tests.helpers import circle, exactly, online_bound

GRID = LearningGrid(10.0, 1000)


def sim1_yd(s):
    return np.sin(0.5 * np.pi * s) + np.sin(2 * np.pi * s / 7)


def irregular_times(period_s, count=700, seed=1):
    inside = np.random.default_rng(seed).uniform(0.0, period_s, count)
    return np.sort(np.concatenate([[0.0, period_s], inside]))


def test_a_uniform_warp_inverts_as_stretch_does_and_a_warp_inverts_exactly():
    uniform = TimeWarp(10.0, 10.7, ())
    assert np.array_equal(uniform.time_of(GRID.points), GRID.points * (10.7 / 10.0))
    warp = TimeWarp(10.0, 10.7, warp_coefficients(0.6, 3, 4, 2))
    times = np.linspace(0.0, 10.7, 301)
    assert np.max(np.abs(warp.time_of(warp.phase(times)) - times)) < 1e-12


@pytest.mark.parametrize("signal", [sim1_yd, circle], ids=["scalar", "circle"])
def test_dtw_finds_the_uniform_pace_exactly(signal):
    times = irregular_times(10.7)
    warp = estimate_warp(
        GRID, signal(GRID.points), times, signal(times * 10.0 / 10.7), 10.7
    )
    assert warp.coefficients == ()  # DTW's path is the diagonal


@pytest.mark.parametrize("signal", [sim1_yd, circle], ids=["scalar", "circle"])
@pytest.mark.parametrize("size", [0.1, 0.3, 0.6])
def test_dtw_recovers_a_known_warp(signal, size):
    truth = TimeWarp(10.0, 10.7, warp_coefficients(size, 3, 0, 5))
    times = irregular_times(10.7)
    estimate = estimate_warp(
        GRID, signal(GRID.points), times, signal(truth.phase(times)), 10.7
    )
    check = np.linspace(0.0, 10.7, 500)
    # DTW's staircase is one grid step (0.01 s) wide; the smooth fit averages it
    assert np.max(np.abs(estimate.phase(check) - truth.phase(check))) < 0.01
    assert estimate.size == pytest.approx(size, abs=0.02)


def test_phase_equals_stretch_bit_for_bit_under_a_uniform_pace():
    times = irregular_times(9.3)
    task = times * 10.0 / 9.3
    force = circle(task) * 3.0
    law = ImpedanceInverseLaw(
        [0.5, 0.3], np.eye(2) * 0.12, np.eye(2) * 20, np.eye(2) * 7
    )
    stretch = PeriodVaryingILC(GRID, StretchCompress(), law)
    phase = PeriodVaryingILC(GRID, PhaseAlignment(), law)
    initial = circle(GRID.points)
    template = circle(GRID.points) + 0.02
    a = stretch.update(stretch.initial_state(initial), times, force, 9.3)
    b = phase.update(
        phase.initial_state(initial, template),
        times,
        force,
        9.3,
        phase_signal=circle(task) + 0.02,
    )
    assert b.trial_warp == ()
    assert np.array_equal(a.next_signal, b.next_signal)
    assert np.array_equal(a.term_history, b.term_history)


def test_the_phase_method_learns_at_the_phase_with_the_rate_at_each_grid_point():
    """ImpedanceInverseLaw with a warp timing: dF'/dt = (ds/dt)(s) dF'/ds per grid
    point, against the closed form F' = sin(t), dF'/dt = cos(t)."""
    warp = TimeWarp(10.0, 10.7, warp_coefficients(0.4, 3, 2, 3))
    times = irregular_times(10.7, 3000)
    force = np.column_stack([np.sin(times), 2 * np.sin(times)])
    Kh, Kp, Kv = np.diag([0.12, 0.14]), np.diag([20.0, 30.0]), np.diag([6.8, 7.5])
    law = ImpedanceInverseLaw([1.0], Kh, Kp, Kv)
    term = PeriodVaryingILC(GRID, PhaseAlignment(), law).learning_term(
        times, force, warp
    )
    t_of_s = warp.time_of(GRID.points)
    exact_force = np.column_stack([np.sin(t_of_s), 2 * np.sin(t_of_s)])
    exact_rate = np.column_stack([np.cos(t_of_s), 2 * np.cos(t_of_s)])
    expected = np.linalg.solve(Kh, (exact_rate @ Kv.T + exact_force @ (Kp + Kh).T).T).T
    assert np.max(np.abs(term - expected)) < 1e-3 * np.abs(expected).max()


def test_the_phase_method_needs_a_phase_signal():
    ilc = PeriodVaryingILC(GRID, PhaseAlignment(), DTypeLaw([0.5]))
    with pytest.raises(ValueError, match="phase signal"):
        ilc.update(ilc.initial_state(0.0), GRID.points, GRID.points, 10.0)


def test_the_first_trial_gives_the_template_at_its_uniform_pace():
    ilc = PeriodVaryingILC(GRID, PhaseAlignment(), DTypeLaw([0.5]))
    times = irregular_times(8.0)
    state = ilc.update(
        ilc.initial_state(0.0), times, 0 * times, 8.0, phase_signal=sim1_yd(times)
    )
    expected = sim1_yd(GRID.points * 8.0 / 10.0)
    assert np.max(np.abs(state.phase_template[:, 0] - expected)) < 1e-6


@pytest.mark.parametrize("size", [0.1, 0.3])
def test_the_online_estimate_tracks_a_known_warp_within_its_bound(size):
    truth = TimeWarp(10.0, 10.7, warp_coefficients(size, 3, 0, 5))
    estimator = OnlinePhaseEstimator(GRID, circle(GRID.points), update_period_s=0.01)
    times = np.linspace(0.0, 10.7, 5000)
    phases = estimator.track(times, circle(truth.phase(times)), nominal_period_s=10.0)
    at = np.arange(phases.size) * 0.01
    error = np.abs(phases - truth.phase(at))
    # measurement: half a grid step (the parabola does better); after 1 s, the
    # start at the nominal rate (10 s for a 10.7 s trial) has been corrected
    bound = online_bound(size, 3, 10.7, estimator, GRID.step_s / 2)
    assert error[at >= 1.0].max() < bound
    assert np.all(np.diff(phases) >= 0)  # the phase never goes back


def test_the_online_estimate_of_a_scalar_signal_holds_through_its_extremes():
    """Where a scalar template is flat the prior on the predicted phase decides;
    the stated looser bound (0.02 s) for Simulation I's y_d."""
    truth = TimeWarp(10.0, 10.7, warp_coefficients(0.3, 3, 0, 5))
    estimator = OnlinePhaseEstimator(GRID, sim1_yd(GRID.points))
    times = np.linspace(0.0, 10.7, 5000)
    phases = estimator.track(times, sim1_yd(truth.phase(times)), 10.0)
    at = np.arange(phases.size) * 0.01
    assert np.abs(phases - truth.phase(at)).max() < 0.02


def test_online_estimator_input_is_checked():
    with pytest.raises(ValueError, match="alpha"):
        OnlinePhaseEstimator(GRID, circle(GRID.points), alpha=0.0)
    with pytest.raises(ValueError, match="rate bounds"):
        OnlinePhaseEstimator(GRID, circle(GRID.points), rate_min=1.5)
    with pytest.raises(ValueError, match="template"):
        OnlinePhaseEstimator(GRID, circle(GRID.points[:-1]))


def ramp_estimator(**options):
    """An estimator whose template is the phase itself: template(s) = s."""
    return OnlinePhaseEstimator(GRID, np.array(GRID.points), **options)


def nearest_by_hand(estimator, measurement, around):
    """The nearest point of the ramp template, in closed form.

    The searched distance is (s - y)^2 / (c m)^2 + (s - a)^2 / p^2 (c the
    template's spread, m the measurement std, p the prior std): a parabola in
    s, so its minimiser is the weighted mean of y and a, and the three-point
    parabola through grid samples of it finds it exactly.
    """
    spread = np.std(GRID.points)  # population std of 0, 0.01, ..., 10
    w_measure = 1.0 / (spread * estimator.measurement_std) ** 2
    w_prior = 1.0 / estimator.prior_std_s**2
    return (w_measure * measurement + w_prior * around) / (w_measure + w_prior)


def step_by_hand(estimator, state, measurement):
    """The class docstring's update, written out again."""
    sigma, omega, nominal = state
    dt, alpha = estimator.update_period_s, estimator.alpha
    beta = alpha**2 / (2 - alpha)
    predicted = sigma + omega * dt
    residual = nearest_by_hand(estimator, measurement, predicted) - predicted
    sigma_new = min(10.0, max(sigma, predicted + alpha * residual))
    low, high = estimator.rate_min * nominal, estimator.rate_max * nominal
    omega_new = min(high, max(low, omega + beta * residual / dt))
    return sigma_new, omega_new, nominal


def measurement_for_residual(estimator, around, residual):
    """The measurement y whose nearest phase is ``around + residual``."""
    spread = np.std(GRID.points)
    w_measure = 1.0 / (spread * estimator.measurement_std) ** 2
    w_prior = 1.0 / estimator.prior_std_s**2
    return around + residual * (w_measure + w_prior) / w_measure


@pytest.mark.parametrize("around", [2.0, 3.337, 6.5021])
@pytest.mark.parametrize("offset", [-0.4, -0.05, 0.0, 0.17, 0.9])
def test_nearest_phase_is_the_closed_form_minimiser(around, offset):
    """Kills: the parabola refinement dropped or its sign flipped, the prior's
    or the measurement's weight changed, the template not scaled."""
    estimator = ramp_estimator()
    y = around + offset
    z = estimator.nearest_phase(y, around)
    assert z == pytest.approx(nearest_by_hand(estimator, y, around), abs=1e-9)


def test_nearest_phase_without_a_prior_is_the_measurement():
    """A wide prior: z is y to 1e-9 (the measurement alone decides)."""
    estimator = ramp_estimator(prior_std_s=1e6)
    for y in (1.234567, 4.5, 7.00123):
        assert estimator.nearest_phase(y, y + 0.3) == pytest.approx(y, abs=1e-6)


@pytest.mark.parametrize("period_s", [4.0, 20.0])
def test_a_measurement_on_the_prediction_keeps_the_nominal_rate(period_s):
    """omega starts at Td / T and a zero residual leaves it there, whatever T.

    Kills edit 1 (the rate clipped to [rate_min, rate_max] instead of that
    times the nominal rate): for T = 4 s the nominal rate 2.5 is above
    rate_max = 2; for T = 20 s, 0.5 is at rate_min... and below 1."""
    estimator = ramp_estimator()
    state = estimator.start(period_s)
    assert state == (0.0, 10.0 / period_s, 10.0 / period_s)
    state = (2.0, *state[1:])  # inside the grid (at 0 no parabola refines z)
    for _ in range(5):
        predicted = state[0] + state[1] * 0.01
        state = estimator.step(state, predicted)
    assert state[1] == pytest.approx(10.0 / period_s, abs=1e-9)
    assert state[0] == pytest.approx(2.0 + 5 * 0.01 * 10.0 / period_s, abs=1e-9)


@pytest.mark.parametrize(
    ("period_s", "residual", "alpha", "bound"),
    [
        (20.0, 0.4, 0.2, "max"),  # 0.5 + 0.889 > 2 * 0.5
        (4.0, 0.45, 0.5, "max"),  # 2.5 + 7.5 > 2 * 2.5
        (4.0, -0.3, 0.5, "min"),  # 2.5 - 5 < 0.5 * 2.5
        (20.0, -0.2, 0.5, "min"),  # 0.5 - 3.3 < 0.5 * 0.5
    ],
)
def test_the_rate_is_clipped_to_its_bounds_times_the_nominal_rate(
    period_s, residual, alpha, bound
):
    """Kills edit 1: the clip at [rate_min, rate_max] x Td / T, by hand."""
    estimator = ramp_estimator(alpha=alpha)
    nominal = 10.0 / period_s
    state = (3.0, nominal, nominal)
    predicted = 3.0 + nominal * 0.01
    y = measurement_for_residual(estimator, predicted, residual)
    sigma, omega, kept = estimator.step(state, y)
    expected = (0.5 if bound == "min" else 2.0) * nominal
    assert omega == pytest.approx(expected, rel=1e-12)
    assert kept == nominal
    assert sigma == pytest.approx(max(3.0, predicted + alpha * residual), abs=1e-9)
    assert (sigma, omega, kept) == pytest.approx(step_by_hand(estimator, state, y))


def test_inside_its_bounds_the_rate_moves_by_beta_residual_over_dt():
    """omega + beta r / dt, beta = alpha^2 / (2 - alpha) (Benedict & Bordner)."""
    estimator = ramp_estimator(alpha=0.3)
    state = (4.0, 1.1, 1.0)
    predicted = 4.0 + 1.1 * 0.01
    y = measurement_for_residual(estimator, predicted, 0.02)
    sigma, omega, _ = estimator.step(state, y)
    beta = 0.09 / 1.7
    assert estimator.beta == pytest.approx(beta, rel=1e-15)
    assert omega == pytest.approx(1.1 + beta * 0.02 / 0.01, abs=1e-9)
    assert sigma == pytest.approx(predicted + 0.3 * 0.02, abs=1e-9)


def test_a_measurement_behind_the_phase_does_not_move_it_back():
    """Kills edit 2 (the monotone guard sigma = max(sigma, ...) removed): the
    corrected phase 5.01 - 0.2 x 0.1 = 4.99 is behind sigma = 5, which holds."""
    estimator = ramp_estimator()
    state = (5.0, 1.0, 1.0)
    y = measurement_for_residual(estimator, 5.01, -0.1)
    sigma, omega, _ = estimator.step(state, y)
    assert sigma == 5.0
    assert omega == pytest.approx(1.0 + estimator.beta * -0.1 / 0.01, abs=1e-9)


def test_the_phase_stops_at_td():
    """Near the end a measurement ahead: the phase is held at Td = 10."""
    estimator = ramp_estimator()
    state = (9.995, 1.0, 1.0)
    sigma, _, _ = estimator.step(state, 10.0)
    assert sigma == 10.0


def test_a_tracked_phase_never_goes_back_when_the_motion_does():
    """Kills edit 2: the person goes back (phase 0 -> 6 s -> 4 s): the
    estimate holds still instead of following the measurement back."""
    estimator = OnlinePhaseEstimator(GRID, circle(GRID.points))
    times = np.linspace(0.0, 9.0, 9001)
    truth = np.where(times <= 6.0, times, 12.0 - times)  # back from t = 6 s
    phases = estimator.track(times, circle(truth), nominal_period_s=10.0)
    assert np.all(np.diff(phases) >= 0)
    assert phases.max() <= 10.0
    at = np.arange(phases.size) * 0.01
    # going forward it tracks; after the turn it never goes below its value then
    assert np.abs(phases[at <= 5.5] - at[at <= 5.5])[100:].max() < 0.02
    assert phases[-1] >= phases[np.searchsorted(at, 6.0)]


def test_the_played_rate_runs_to_the_prediction():
    """(sigma + omega dt - played) / dt, never negative, the target held at Td."""
    estimator = ramp_estimator()
    assert estimator.played_rate((4.0, 1.2, 1.0), 3.99) == pytest.approx(
        (4.0 + 0.012 - 3.99) / 0.01
    )
    assert estimator.played_rate((4.0, 1.2, 1.0), 4.5) == 0.0
    assert estimator.played_rate((9.999, 1.0, 1.0), 9.99) == pytest.approx(
        (10.0 - 9.99) / 0.01
    )


def test_track_returns_one_phase_per_update_from_zero():
    """Under the nominal pace with an exact ramp measurement, phase k dt."""
    estimator = ramp_estimator()
    times = np.linspace(0.0, 2.0, 201)
    phases = estimator.track(times, times, nominal_period_s=10.0)
    assert phases.shape == (201,)
    assert phases[0] == 0.0
    np.testing.assert_allclose(phases, np.arange(201) * 0.01, atol=1e-9)


def held_signal():
    """A sampled-and-held signal as a simulation logs it: samples every 10 ms,
    the value changes every 0.1 s, and at each change two samples a hair
    apart (1e-17 s) carry the old and the new value."""
    values = np.where(np.arange(10) % 2 == 0, 1.0, -1.0)  # +-1, the worst case
    times, samples = [], []
    for j in range(101):
        t = j * 0.01
        k = min(j // 10, 9)
        if j % 10 == 0 and 0 < j < 100:
            times += [t, np.nextafter(t, np.inf)]
            samples += [values[k - 1], values[k]]
        else:
            times.append(t)
            samples.append(values[k])
    return np.array(times), np.array(samples), values


def test_a_held_signal_resamples_without_ringing():
    """Kills edit 3 (resample_trial's merge of near-coincident samples removed).

    Merged, the samples are a uniform mesh holding values in [-1, 1]; the
    not-a-knot cubic spline's Lebesgue constant on a uniform mesh is below 2
    (1.97), so about the midpoint 0 the spline is within 2 x 1 = 2. Without
    the merge the spline rings through each 1e-17 s pair (~1e14)."""
    times, samples, _ = held_signal()
    assert np.diff(times).min() < 1e-16
    resampled = resample_trial(np.linspace(0.0, 1.0, 1001), times, samples[:, None])
    assert resampled.shape == (1001, 1)
    assert np.abs(resampled).max() <= 2.0


def test_a_merged_pair_keeps_the_later_sample():
    """At each change the value after the change is kept (the later sample)."""
    times, samples, values = held_signal()
    changes = np.arange(1, 10) * 0.1
    resampled = resample_trial(changes, times, samples[:, None])[:, 0]
    np.testing.assert_allclose(resampled, values[1:], atol=1e-9)


def test_resampling_a_cubic_is_exact_on_irregular_times():
    """Samples 0.5 ms apart or more are not merged: a cubic is reproduced."""
    rng = np.random.default_rng(2)
    times = np.sort(np.concatenate([[0.0, 3.0], rng.uniform(0.0, 3.0, 40)]))
    cubic = np.column_stack([times**3 - 2 * times, 1 + times**2])
    new = np.linspace(0.0, 3.0, 77)
    expected = np.column_stack([new**3 - 2 * new, 1 + new**2])
    np.testing.assert_allclose(resample_trial(new, times, cubic), expected, atol=1e-9)


def test_resampling_holds_the_end_values_outside_the_samples():
    """interp_columns clips to the samples: no spline extrapolation."""
    times = np.linspace(1.0, 3.0, 9)
    values = (times**3)[:, None]
    out = resample_trial([0.0, 0.5, 3.5, 9.0], times, values)[:, 0]
    np.testing.assert_allclose(out, [1.0, 1.0, 27.0, 27.0], rtol=1e-14)


def test_four_samples_are_a_cubic_and_three_are_piecewise_linear():
    times = np.array([0.0, 1.0, 2.5, 4.0])
    cubic = times**3 - times
    new = np.array([0.5, 1.7, 3.2])
    np.testing.assert_allclose(
        resample_trial(new, times, cubic[:, None])[:, 0], new**3 - new, atol=1e-12
    )
    three = resample_trial([0.5, 1.75], times[:3], cubic[:3, None])[:, 0]
    np.testing.assert_allclose(
        three, [0.0, 0.0 + (1.75 - 1.0) / 1.5 * 13.125], atol=1e-12
    )


def test_the_spread_is_the_std_and_1_for_a_coordinate_constant_to_1e_12():
    """Constant means a std within 1e-12 of max(1, |template|): a column of std
    1.5e-12 in a template within [-1, 1] keeps its std; one of std ~7e-8 in a
    template of size 1e6 is constant; a column of zeros is constant."""
    s = GRID.points
    small = np.column_stack([np.sin(s), 0.5 + 1.5e-12 * np.sign(np.sin(7 * s))])
    scale = _spread(small)
    assert scale[0] == pytest.approx(np.std(np.sin(s)), rel=1e-12)
    assert scale[1] == pytest.approx(np.std(small[:, 1]), rel=1e-9)
    assert 1e-12 < scale[1] < 2e-12
    large = np.column_stack([np.sin(s), 1e6 + 1e-7 * np.sin(s)])
    assert np.std(large[:, 1]) > 1e-8
    assert _spread(large)[1] == 1.0
    zeros = np.column_stack([np.sin(s), 0 * s])
    np.testing.assert_allclose(_spread(zeros), [np.std(np.sin(s)), 1.0], rtol=1e-12)


def test_a_constant_coordinate_of_a_large_value_does_not_steer_the_phase():
    """A template (circle, 1e6 + 1e-7 sin) measured as (circle, 1e6): the second
    coordinate is constant to 1e-12 of its size and counts as such."""
    s = GRID.points
    template = np.column_stack([circle(s), 1e6 + 1e-7 * np.sin(2 * np.pi * s / 10)])
    estimator = OnlinePhaseEstimator(GRID, template, prior_std_s=1e6)
    for phase in (2.0, 4.1, 7.3):
        measurement = np.append(circle([phase])[0], 1e6)
        assert estimator.nearest_phase(measurement, phase + 0.1) == pytest.approx(
            phase, abs=1e-3
        )


def pair_signal(times_before, pair_time, gap, end):
    """Samples of a signal that is 0 then 1 from ``pair_time``: the change as a
    pair of samples ``gap`` apart, (pair_time, 0) and (pair_time + gap, 1)."""
    # few samples next to the end: the one before it is near the pair
    after = np.array([pair_time + min(1.0, (end - pair_time) / 2), end])
    times = np.concatenate([times_before, [pair_time, pair_time + gap], after])
    values = np.concatenate([0 * times_before, [0.0, 1.0], 1 + 0 * after])
    return times, values[:, None]


@pytest.mark.parametrize(
    ("before", "gap", "end", "merged"),
    [
        # a 100 s trial: closer than 1e-9 x 100 = 1e-7 s is merged, whatever the
        # samples next to the ends
        (np.array([0.0, 40.0]), 7e-8, 100.0, True),
        (np.array([0.0, 40.0]), 2e-7, 100.0, False),
        # a 1 s trial: 1e-9 s (max(1, length))
        (np.array([0.0, 0.2]), 0.7e-9, 1.0, True),
        (np.array([0.0, 0.2]), 1.5e-9, 1.0, False),
        # a trial from 100 s to 101 s: its length, 1 s, not its end time
        (np.array([100.0, 100.2]), 1e-8, 101.0, False),
    ],
)
def test_samples_closer_than_1e_9_of_the_trial_are_merged(before, gap, end, merged):
    """Merged, the pair is its later sample: the value at the pair's first
    time is 1; kept, the spline passes through (pair time, 0)."""
    pair_time = before[-1] + (0.3 if end > 50 else 0.3 * (end - before[-1]))
    times, values = pair_signal(before, pair_time, gap, end)
    assert np.all(np.diff(times) > 0) and times[-1] == end
    at_pair = resample_trial([pair_time], times, values)[0, 0]
    if merged:
        assert at_pair == pytest.approx(1.0, abs=1e-6)
    else:
        assert at_pair == 0.0


def test_estimate_warp_checks_its_input():
    times = np.linspace(0.0, 10.0, 101)
    signal = circle(times)
    with pytest.raises(
        ValueError,
        match=exactly("the phase template has shape (1001, 1), expected (1001, 2)"),
    ):
        estimate_warp(GRID, np.zeros(1001), times, signal, 10.0)
    with pytest.raises(
        ValueError, match=exactly("the warp needs >= 1 harmonics, got 0")
    ):
        estimate_warp(GRID, circle(GRID.points), times, signal, 10.0, harmonics=0)
    for band in (0.0, 1.5):
        with pytest.raises(
            ValueError, match=exactly(f"band_fraction must be in (0, 1], got {band}")
        ):
            estimate_warp(GRID, circle(GRID.points), times, signal, 10.0, 3, band)


def test_one_harmonic_and_the_whole_band_are_allowed_and_8_is_the_default():
    truth = TimeWarp(10.0, 10.0, (0.3,))
    times = np.linspace(0.0, 10.0, 2001)
    signal = circle(truth.phase(times))
    template = circle(GRID.points)
    one = estimate_warp(
        GRID, template, times, signal, 10.0, harmonics=1, band_fraction=1.0
    )
    assert len(one.coefficients) == 1
    assert one.coefficients[0] == pytest.approx(0.3, abs=0.01)
    assert len(estimate_warp(GRID, template, times, signal, 10.0).coefficients) == 8


@pytest.mark.parametrize("dim", [1, 2])
def test_the_band_limits_how_far_dtw_goes_from_the_diagonal(dim):
    """A warp of b_1 = 0.9 goes 0.9 / pi = 0.286 of the trial off the uniform
    pace: with the whole band DTW follows it; in a band of 0.2 it cannot."""
    truth = TimeWarp(10.0, 10.0, (0.9,))
    times = np.linspace(0.0, 10.0, 3001)
    if dim == 2:
        template, signal = circle(GRID.points), circle(truth.phase(times))
    else:
        template, signal = GRID.points / 10.0, truth.phase(times) / 10.0
    x = GRID.points / 10.0

    def deviation(band):
        warp = estimate_warp(GRID, template, times, signal, 10.0, 3, band)
        return np.abs(warp.phase(GRID.points) / 10.0 - x).max()

    assert deviation(1.0) == pytest.approx(0.9 / np.pi, abs=0.005)
    assert deviation(0.2) < 0.2
    # the narrowest band is 2 (dtaidistance: within window - 1 = 1 sample of
    # the diagonal), whatever the fraction: the fit stays within ~1 sample
    assert 0.5e-3 < deviation(1e-4) < 1.5e-3
    follows = PhaseAlignment(harmonics=3, band_fraction=1.0).trial_timing(
        GRID, template, times, signal, 10.0
    )
    assert follows.coefficients[0] == pytest.approx(0.9, abs=0.01)


def test_a_fitted_warp_too_large_to_be_increasing_is_scaled_to_0_95():
    """A person who waits 4 s, then does the task in 6 s: the least-squares
    fit exceeds size 1; it is scaled to 0.95 (so s(t) still increases)."""
    times = np.linspace(0.0, 10.0, 3001)
    phase = np.clip((times - 4.0) / 6.0, 0.0, 1.0) * 10.0
    warp = estimate_warp(GRID, circle(GRID.points), times, circle(phase), 10.0)
    assert warp.size == pytest.approx(0.95, abs=1e-12)
    assert np.all(np.diff(warp.phase(np.linspace(0.0, 10.0, 2001))) > 0)


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"update_period_s": 0.0}, "update_period_s must be positive, got 0.0"),
        ({"update_period_s": math.inf}, "update_period_s must be positive, got inf"),
        ({"alpha": 1.5}, "alpha must be in (0, 1], got 1.5"),
        ({"alpha": 0.0}, "alpha must be in (0, 1], got 0.0"),
        ({"measurement_std": 0.0}, "measurement_std must be positive, got 0.0"),
        ({"measurement_std": math.inf}, "measurement_std must be positive, got inf"),
        ({"prior_std_s": -1.0}, "prior_std_s must be positive, got -1.0"),
        (
            {"rate_min": 0.0},
            "the rate bounds need 0 < rate_min < 1 < rate_max, got 0.0, 2.0",
        ),
        (
            {"rate_min": 1.0},
            "the rate bounds need 0 < rate_min < 1 < rate_max, got 1.0, 2.0",
        ),
        (
            {"rate_max": 1.0},
            "the rate bounds need 0 < rate_min < 1 < rate_max, got 0.5, 1.0",
        ),
        (
            {"rate_max": math.inf},
            "the rate bounds need 0 < rate_min < 1 < rate_max, got 0.5, inf",
        ),
        (
            {"window_s": 0.005},
            "window_s must be at least a grid step (0.01), got 0.005",
        ),
    ],
)
def test_the_online_estimators_input_is_checked(options, message):
    with pytest.raises(ValueError, match=exactly(message)):
        ramp_estimator(**options)


def test_the_online_estimators_limits_are_allowed():
    estimator = ramp_estimator(alpha=1.0, window_s=0.01)
    assert estimator.beta == 1.0
    with pytest.raises(
        ValueError, match=exactly("the phase template has 5 samples, the grid 1001")
    ):
        OnlinePhaseEstimator(GRID, np.zeros((5, 3)))


def wide(**options):
    """A ramp estimator whose prior is negligible: z is the measurement's."""
    return ramp_estimator(prior_std_s=1e6, **options)


@pytest.mark.parametrize(
    ("measurement", "around", "expected"),
    [
        (0.0, 0.0, 0.0),  # the grid's first point: no parabola (j = 0)
        (0.013, 0.01, 0.013),  # j = 1: a parabola
        (9.993, 9.995, 9.993),  # j one before the window's last point
        (10.0, 10.0, 10.0),  # the grid's last point
    ],
)
def test_the_nearest_phase_at_the_grids_ends(measurement, around, expected):
    assert wide().nearest_phase(measurement, around) == pytest.approx(
        expected, abs=1e-9
    )


def test_the_window_is_searched_on_both_sides_of_the_prediction_only():
    """A template that comes back (a triangle: s, then 10 - s) takes the value
    3 at s = 3 and s = 7: around 7 the window finds 7, around 3 it finds 3."""
    s = GRID.points
    estimator = OnlinePhaseEstimator(GRID, np.minimum(s, 10.0 - s), prior_std_s=1e6)
    assert estimator.nearest_phase(3.0, 7.1) == pytest.approx(7.0, abs=1e-9)
    assert estimator.nearest_phase(3.0, 2.9) == pytest.approx(3.0, abs=1e-9)
    # a slower way back (5 - 0.9 (s - 5)): 2.0 is at s = 2 only; in the
    # window [6.6, 7.6] around 7.1 the nearest is its end, 7.6
    slower = OnlinePhaseEstimator(
        GRID, np.where(s <= 5.0, s, 5.0 - 0.9 * (s - 5.0)), prior_std_s=1e6
    )
    assert slower.nearest_phase(2.0, 7.1) == pytest.approx(7.6, abs=1e-9)
    assert slower.nearest_phase(2.0, 2.3) == pytest.approx(2.0, abs=1e-9)


@pytest.mark.parametrize(
    ("measurement", "around", "expected"),
    [
        # past the end (window [20.5, 21.5] outside the grid): the last two points
        (9.99, 21.0, 9.99),
        (9.98, 21.0, 9.99),
        (10.0, 21.0, 10.0),
        # the window's low edge on the last point: the last two points
        (9.99, 10.5, 9.99),
        # before the start: the first two points
        (0.01, -5.0, 0.01),
        (0.0, -5.0, 0.0),
        (0.02, -5.0, 0.01),
    ],
)
def test_a_prediction_off_the_grid_searches_its_nearest_two_points(
    measurement, around, expected
):
    assert wide().nearest_phase(measurement, around) == pytest.approx(
        expected, abs=1e-9
    )
