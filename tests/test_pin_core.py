"""Tests that pin the pure-NumPy core's behaviour (scilc_drake/core/ilc/).

Each test names the edit it kills: an edit of the core that left the rest of
the suite green, or a mutant mutmut left alive (``make
mutation``). Expected values are derived independently: closed forms, small
cases by hand, or a NumPy computation written out here again.
"""

import math
import re

import numpy as np
import pytest

from scilc_drake.core.ilc import (
    DTypeLaw,
    ImpedanceInverseLaw,
    LearningGrid,
    OnlinePhaseEstimator,
    PeriodVaryingILC,
    PhaseAlignment,
    Playback,
    StretchCompress,
    TimeWarp,
    Variation,
    ZeroFill,
    estimate_warp,
    evaluate_spline_derivatives,
    gaussian_periods,
    grid_derivative,
    iteration_average,
    make_alignment,
    padded,
    play_at,
    spline_coefficients,
    spline_rows,
    table1_periods,
    warp_coefficients,
    warp_from_parameter,
)
from scilc_drake.core.ilc.learning import check_filter_cutoff, filter_cutoff_range
from scilc_drake.core.ilc.phase import _spread, resample_trial

GRID = LearningGrid(10.0, 1000)


def circle(s):
    angle = 2 * np.pi * np.asarray(s) / 10.0
    return np.column_stack([0.1 * np.cos(angle), 0.1 * np.sin(angle)])


# --- the online phase tracker ------------------------------------------------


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


# --- resampling a trial --------------------------------------------------------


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


# --- the learning update -------------------------------------------------------


def test_the_q_filter_filters_the_whole_update():
    """Kills edit 4 (Q applied to Phi only, not to Phi + sum beta L).

    u_1 = 1 + 0.5 sin(2 pi 4 s), and the trial's learning signal z with
    dz/ds = sin(2 pi 4 s), so Phi + beta L = 1 + (0.5 + beta) sin(2 pi 4 s)
    (central differences scale the sine by sin(w h) / (w h)). The zero-phase
    2nd-order Butterworth at f_c = 1 Hz passes a sine of f with gain
    1 / (1 + (f / f_c)^4) (its magnitude squared), 1/257 at 4 Hz, and a
    constant with gain 1."""
    beta, f, h = 0.8, 4.0, GRID.step_s
    s = GRID.points
    wave = np.sin(2 * np.pi * f * s)
    ilc = PeriodVaryingILC(GRID, StretchCompress(), DTypeLaw((beta,)), 1.0)
    state = ilc.initial_state(1.0 + 0.5 * wave)
    trial = -np.cos(2 * np.pi * f * s) / (2 * np.pi * f)
    updated = ilc.update(state, s, trial, 10.0).next_signal[:, 0]
    difference = np.sin(2 * np.pi * f * h) / (2 * np.pi * f * h)
    amplitude = (0.5 + beta * difference) / (1 + f**4)
    inner = slice(200, -200)  # away from the filter's end transients
    np.testing.assert_allclose(
        updated[inner], 1.0 + amplitude * wave[inner], atol=0.05 * amplitude
    )


def test_where_a_short_trial_has_no_data_phi_averages_the_signal_it_meant():
    """Kills edit 5 (played[~valid] = next_signal[~valid] -> = 0).

    Zero-fill, a 6 s trial that played 5 - t, learning signal 0 (L = 0), m = 0:
    u_2 is what was played on [0, 6] and u_1 = 2 + s / 10 past 6 s."""
    s = GRID.points
    ilc = PeriodVaryingILC(GRID, ZeroFill(), DTypeLaw((0.5,)))
    state = ilc.initial_state(2.0 + s / 10.0)
    times = np.linspace(0.0, 6.0, 301)
    updated = ilc.update(
        state, times, 0.0 * times, 6.0, played=Playback(signal=5.0 - times)
    ).next_signal[:, 0]
    short = s <= 6.0
    np.testing.assert_allclose(updated[short], 5.0 - s[short], atol=1e-12)
    np.testing.assert_allclose(updated[~short], 2.0 + s[~short] / 10.0, atol=1e-12)


def inverse_by_hand(warp_b, period_s, phases):
    """t = s^-1(phase) of s(t) = Td g(t / Ti), g(x) = x + sum b_k sin(k pi x) / (k pi),
    from a dense table of g (strictly increasing), written out again."""
    x = np.linspace(0.0, 1.0, 200001)
    g = x + sum(
        b * np.sin(k * np.pi * x) / (k * np.pi) for k, b in enumerate(warp_b, start=1)
    )
    return np.interp(np.asarray(phases) / 10.0, g, x) * period_s


def test_under_a_warp_phi_averages_the_signal_as_the_trial_played_it():
    """Kills edit 6 (update's nonuniform_warp(timing) branch dropped).

    The phase method maps a warped trial by the warp it estimated; the trial
    played u_1 at the uniform pace (s = Td t / Ti), so on the grid the signal
    it played is u_1(Td t(s) / Ti), t(s) the estimated warp's inverse. With
    L = 0 and m = 0 that is u_2."""
    truth = TimeWarp(10.0, 10.7, (0.3, -0.1, 0.05))
    times = np.linspace(0.0, 10.7, 2001)

    def u1(s):
        return np.sin(2 * np.pi * s / 10.0) + 0.1 * s

    ilc = PeriodVaryingILC(GRID, PhaseAlignment(harmonics=3), DTypeLaw((0.5,)))
    state = ilc.initial_state(u1(GRID.points), circle(GRID.points))
    updated = ilc.update(
        state, times, 0.0 * times, 10.7, phase_signal=circle(truth.phase(times))
    )
    estimate = updated.trial_warp
    assert len(estimate) == 3
    assert np.allclose(estimate, truth.coefficients, atol=0.02)
    t_of_s = inverse_by_hand(estimate, 10.7, GRID.points)
    expected = u1(10.0 * t_of_s / 10.7)
    np.testing.assert_allclose(updated.next_signal[:, 0], expected, atol=1e-5)
    # and it is not u_1 itself (the signal as meant): they differ by ~0.2
    assert np.abs(updated.next_signal[:, 0] - u1(GRID.points)).max() > 0.1


def test_inverse_by_hand_inverts_g():
    """The helper above against math.sin, at a few points."""
    b = (0.3, -0.1, 0.05)
    for t in (0.7, 3.3, 9.1):
        x = t / 10.7
        phase = 10.0 * (
            x
            + sum(
                bk * math.sin(k * math.pi * x) / (k * math.pi)
                for k, bk in enumerate(b, 1)
            )
        )
        assert inverse_by_hand(b, 10.7, phase) == pytest.approx(t, abs=1e-6)


# --- warps (mutants mutmut left alive) --------------------------------------


def exactly(message):
    """pytest.raises' match for exactly ``message`` (the whole line)."""
    return "^" + re.escape(message) + "$"


B3 = (0.3, -0.1, 0.05)


def g_by_hand(x, b=B3):
    return x + sum(
        bk * math.sin(k * math.pi * x) / (k * math.pi) for k, bk in enumerate(b, 1)
    )


def g_prime_by_hand(x, b=B3):
    return 1 + sum(bk * math.cos(k * math.pi * x) for k, bk in enumerate(b, 1))


@pytest.mark.parametrize(
    ("desired", "period"), [(0.0, 10.0), (10.0, 0.0), (-1.0, 10.0), (10.0, -1.0)]
)
def test_a_warp_needs_both_periods_positive(desired, period):
    with pytest.raises(ValueError, match=exactly("a warp needs positive periods")):
        TimeWarp(desired, period, B3)


def test_a_warp_of_short_periods_and_of_size_just_below_1_is_fine():
    warp = TimeWarp(0.5, 0.25, (0.6, -0.3999))
    assert warp.size == pytest.approx(0.9999)
    message = exactly("a warp's size (sum |b_k|) must be below 1")
    with pytest.raises(ValueError, match=message):
        TimeWarp(10.0, 10.0, (0.5, -0.5))  # size exactly 1: g' = 0 at x = 0
    with pytest.raises(ValueError, match=message):
        TimeWarp(10.0, 10.0, (1.5,))


@pytest.mark.parametrize("x", [0.0, 0.2, 0.5, 0.9, 1.0])
def test_the_phase_and_its_rate_are_the_formula_on_the_float_and_array_paths(x):
    """s = Td g(x), ds/dt = (Td / Ti) g'(x), x = t / Ti, at the ends too."""
    warp = TimeWarp(10.0, 10.7, B3)
    t = x * 10.7
    assert warp.phase(t) == pytest.approx(10.0 * g_by_hand(x), abs=1e-12)
    assert warp.phase(np.array([t]))[0] == pytest.approx(10.0 * g_by_hand(x), abs=1e-12)
    rate = 10.0 / 10.7 * g_prime_by_hand(x)
    assert isinstance(warp.rate(t), float)
    assert warp.rate(t) == pytest.approx(rate, rel=1e-12)
    assert warp.rate(np.array([t]))[0] == pytest.approx(rate, rel=1e-12)


@pytest.mark.parametrize("x", [-0.5, -0.01, 1.01, 1.5, 2.5])
def test_past_the_trial_the_phase_runs_at_the_average_pace(x):
    warp = TimeWarp(10.0, 10.7, B3)
    t = x * 10.7
    assert warp.phase(t) == pytest.approx(10.0 * x, rel=1e-12)
    assert warp.phase(np.array([t, 0.3 * 10.7]))[0] == pytest.approx(
        10.0 * x, rel=1e-12
    )
    assert warp.rate(t) == pytest.approx(10.0 / 10.7, rel=1e-12)
    assert warp.rate(np.array([t, 0.3]))[0] == pytest.approx(10.0 / 10.7, rel=1e-12)
    assert warp.time_of(np.array([10.0 * x]))[0] == pytest.approx(t, rel=1e-12)


def test_time_of_inverts_a_large_warp_to_rounding():
    """size 0.95, 8 harmonics (g' down to 0.05): phase(time_of(s)) = s to 1e-12."""
    b = tuple(0.95 * c for c in (0.3, -0.2, 0.1, -0.1, 0.1, -0.05, 0.1, -0.05))
    warp = TimeWarp(10.0, 9.3, b)
    phases = np.linspace(0.0, 10.0, 5001)
    times = warp.time_of(phases)
    assert times[0] == 0.0 and times[-1] == pytest.approx(9.3, abs=1e-12)
    np.testing.assert_allclose(warp.phase(times), phases, atol=1e-12)
    x = times / 9.3
    np.testing.assert_allclose([10.0 * g_by_hand(v, b) for v in x], phases, atol=1e-11)


def test_a_uniform_warp_is_the_uniform_pace_exactly():
    warp = TimeWarp(10.0, 8.0, ())
    t = np.array([0.0, 2.0, 8.0, 9.0])
    np.testing.assert_array_equal(warp.phase(t), t * 10.0 / 8.0)
    np.testing.assert_array_equal(warp.rate(t), np.full(4, 1.25))
    assert warp.rate(2.0) == 1.25
    np.testing.assert_array_equal(warp.time_of(np.array([0.0, 5.0])), [0.0, 4.0])
    assert TimeWarp(10.0, 8.0, (0.0, 0.0)).time_of(5.0) == 4.0


def test_warp_coefficients_scale_normal_draws_to_the_size():
    """b = z size / sum |z|, z the generator [0x5741, seed, iteration]'s normals."""
    z = np.random.default_rng([0x5741, 4, 7]).normal(size=3)
    expected = z * 0.5 / np.abs(z).sum()
    assert warp_coefficients(0.5, 3, 4, 7) == pytest.approx(tuple(expected), rel=1e-15)
    assert len(warp_coefficients(0.2, 1, 0, 1)) == 1
    assert warp_coefficients(0.2, 1, 0, 1)[0] == pytest.approx(
        0.2
    ) or warp_coefficients(0.2, 1, 0, 1)[0] == pytest.approx(-0.2)


@pytest.mark.parametrize(
    ("size", "harmonics", "message"),
    [
        (1.0, 3, "warp size must be in [0, 1), got 1.0"),
        (-0.1, 3, "warp size must be in [0, 1), got -0.1"),
        (0.5, 0, "warp harmonics must be >= 1, got 0"),
    ],
)
def test_warp_coefficients_check_their_input(size, harmonics, message):
    with pytest.raises(ValueError, match=exactly(message)):
        warp_coefficients(size, harmonics, 0, 1)


def test_a_warp_from_a_parameter_vector_and_back():
    assert warp_from_parameter(10.0, 9.0, np.zeros(4)) is None
    warp = warp_from_parameter(10.0, 9.0, np.array([0.2, 0.0, -0.1, 0.0]))
    assert warp == TimeWarp(10.0, 9.0, (0.2, 0.0, -0.1, 0.0))
    np.testing.assert_array_equal(padded((0.2, -0.1), 4), [0.2, -0.1, 0.0, 0.0])
    np.testing.assert_array_equal(padded((), 2), [0.0, 0.0])


# --- period schedules ---------------------------------------------------------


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


# --- the grid and the alignments ----------------------------------------------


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
        StretchCompress().to_grid(GRID, [0.0, 1.0, 2.0], np.zeros((3, 2, 2)), 2.0)


def test_a_trial_is_checked():
    stretch = StretchCompress()
    two = exactly("a trial needs at least two samples")
    with pytest.raises(ValueError, match=two):
        stretch.to_grid(GRID, [0.0], [1.0], 1.0)
    with pytest.raises(ValueError, match=two):  # times that are not a vector
        stretch.to_grid(GRID, [[0.0, 1.0], [2.0, 3.0]], np.zeros((2, 3)), 3.0)
    with pytest.raises(ValueError, match=exactly("3 sample times but 2 sample values")):
        stretch.to_grid(GRID, [0.0, 1.0, 2.0], np.zeros((2, 5)), 2.0)
    with pytest.raises(
        ValueError, match=exactly("trial sample times must increase strictly")
    ):
        stretch.to_grid(GRID, [0.0, 1.0, 1.0], [0.0, 1.0, 2.0], 2.0)
    with pytest.raises(
        ValueError, match=exactly("trial period must be positive, got 0.0")
    ):
        stretch.to_grid(GRID, [0.0, 1.0], [0.0, 1.0], 0.0)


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


def test_stretch_grid_coordinate_float_array_and_warp():
    stretch = StretchCompress()
    assert stretch.grid_coordinate(GRID, 2.0, 8.0) == 2.5
    assert isinstance(stretch.grid_coordinate(GRID, 2.0, 8.0), float)
    np.testing.assert_array_equal(
        stretch.grid_coordinate(GRID, [0, 4], 8.0), [0.0, 5.0]
    )
    warp = TimeWarp(10.0, 10.7, B3)
    for t in (1.0, 5.5):
        assert stretch.grid_coordinate(GRID, t, warp) == pytest.approx(
            10.0 * g_by_hand(t / 10.7), abs=1e-12
        )


def test_zero_fill_keeps_the_grid_point_on_the_trials_end_to_a_millionth_of_a_step():
    """A trial ending at 6 s - 1e-9 (rounding) keeps the point 6 s; one ending
    half a hundredth of a step before it (6 - 5e-5 s) does not."""
    zero_fill = ZeroFill()
    for end, keeps in ((6.0 - 1e-9, True), (6.0 - 5e-5, False), (6.0, True)):
        times = np.linspace(0.0, end, 200)
        _, valid = zero_fill.to_grid(GRID, times, times, end)
        assert valid[600] == keeps
        assert valid[:600].all() and not valid[601:].any()


def test_zero_fill_plays_time_itself():
    zero_fill = ZeroFill()
    assert zero_fill.grid_coordinate(GRID, 3.25, 7.0) == 3.25
    np.testing.assert_array_equal(
        zero_fill.grid_coordinate(GRID, [1, 2], 7.0), [1.0, 2.0]
    )
    values = np.sin(GRID.points)
    np.testing.assert_allclose(
        zero_fill.from_grid(GRID, values, np.array([1.0, 2.5]), 7.0),
        np.sin([1.0, 2.5]),
        atol=1e-9,
    )
    assert zero_fill.grid_rate(GRID, 7.0) == 1.0


def scipy_spline(values):
    from scipy.interpolate import CubicSpline

    return CubicSpline(GRID.points, values, axis=0, bc_type="not-a-knot")


@pytest.mark.parametrize("coordinate", [0.0, 0.003, 0.5, 4.2371, 9.995, 10.0])
@pytest.mark.parametrize("with_rows", [False, True])
def test_spline_derivatives_are_scipys_with_the_chain_rule(coordinate, with_rows):
    """y, r dy/ds, r^2 d2y/ds2 against scipy's own evaluation of the spline
    (PPoly with derivatives), for a signal that is not a polynomial."""
    values = np.column_stack([np.sin(GRID.points), np.exp(-0.3 * GRID.points)])
    coefficients = spline_coefficients(GRID, values)
    rows = spline_rows(coefficients) if with_rows else None
    rate = 1.7
    out = evaluate_spline_derivatives(GRID, coefficients, coordinate, rate, rows)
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
    default = evaluate_spline_derivatives(GRID, coefficients, coordinate)
    np.testing.assert_allclose(default[1], spline(coordinate, 1), rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize(("coordinate", "end"), [(-0.5, 0.0), (10.5, 10.0)])
def test_outside_the_grid_the_value_holds_with_zero_derivatives(coordinate, end):
    values = np.column_stack([np.sin(GRID.points), np.cos(GRID.points)])
    coefficients = spline_coefficients(GRID, values)
    out = evaluate_spline_derivatives(GRID, coefficients, coordinate, 2.0)
    np.testing.assert_allclose(out[0], [np.sin(end), np.cos(end)], atol=1e-12)
    np.testing.assert_array_equal(out[1:], np.zeros((2, 2)))


def test_play_at_is_the_spline_held_outside():
    values = np.sin(GRID.points)
    spline = scipy_spline(values)
    points = np.array([-1.0, 0.0, 3.3333, 9.996, 10.0, 12.0])
    expected = spline(np.clip(points, 0.0, 10.0))
    np.testing.assert_allclose(play_at(GRID, values, points), expected, atol=1e-12)
    one = play_at(GRID, values, 3.3333)
    assert np.ndim(one) == 0 and one == pytest.approx(float(spline(3.3333)), abs=1e-12)
    two = play_at(GRID, np.column_stack([values, 2 * values]), 9.996)
    np.testing.assert_allclose(two, [spline(9.996), 2 * spline(9.996)], atol=1e-12)


def test_spline_coefficients_need_one_value_per_grid_point():
    with pytest.raises(
        ValueError, match=exactly("grid signal has 5 samples, grid has 1001")
    ):
        spline_coefficients(GRID, np.zeros((5, 3)))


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


# --- the learning update (learning.py) ---------------------------------------


def test_the_iteration_average_of_scalars_and_its_input_check():
    assert iteration_average([1.0, 3.0]) == 2.0  # a history of m + 1 scalars
    np.testing.assert_array_equal(iteration_average(np.ones((3, 0))), np.zeros(0))
    message = exactly("the history must hold at least one signal")
    for empty in (np.float64(2.0), np.zeros((0, 4))):
        with pytest.raises(ValueError, match=message):
            iteration_average(empty)


def test_a_law_needs_a_learning_rate():
    with pytest.raises(
        ValueError, match=exactly("beta needs at least one learning rate (m + 1 >= 1)")
    ):
        DTypeLaw(())


def test_three_valid_points_are_differentiated_and_a_1d_signal_stays_1d():
    """np.gradient's second-order differences are exact on a quadratic; with
    fewer than three valid points there is no derivative (zeros)."""
    s = GRID.points
    valid = np.zeros(GRID.num_points, bool)
    valid[:3] = True
    derivative = grid_derivative(GRID, s**2, valid)
    assert derivative.shape == (GRID.num_points,)
    np.testing.assert_allclose(derivative[:3], 2 * s[:3], atol=1e-12)
    np.testing.assert_array_equal(derivative[3:], 0.0)
    valid[2] = False
    np.testing.assert_array_equal(grid_derivative(GRID, s**2, valid), 0.0)
    valid[5] = True
    with pytest.raises(
        ValueError,
        match=exactly("the valid grid points must form a prefix of the grid"),
    ):
        grid_derivative(GRID, s, valid)


def test_a_short_valid_prefix_is_filtered_with_the_padding_it_allows():
    """Five valid points through the Q-filter: the padding shrinks to 4 (scipy's
    default, 9, needs more than 9 samples)."""
    s = GRID.points
    valid = np.zeros(GRID.num_points, bool)
    valid[:5] = True
    derivative = grid_derivative(GRID, 3.0 * s, valid, filter_cutoff=5.0)
    assert np.all(np.isfinite(derivative[:5])) and np.any(derivative[:5] != 0.0)
    np.testing.assert_array_equal(derivative[5:], 0.0)


def test_the_filter_cutoff_range_is_from_1e_6_of_nyquist_to_below_it():
    lowest, nyquist = filter_cutoff_range(0.01)
    assert nyquist == 50.0 and lowest == pytest.approx(5e-5, rel=1e-12)
    check_filter_cutoff(lowest, 0.01)  # the lowest is taken
    check_filter_cutoff(49.99, 0.01)
    for bad in (50.0, math.inf, math.nan, 1e-5):
        with pytest.raises(
            ValueError,
            match=exactly(
                "filter cutoff must be in [5e-05, 50) Hz (from 1e-6 of the grid's "
                "Nyquist frequency 1/(2 grid step) = 50 Hz to below it), "
                f"got {bad}"
            ),
        ):
            check_filter_cutoff(bad, 0.01)


def test_the_initial_state_and_the_template_are_checked():
    ilc = PeriodVaryingILC(GRID, StretchCompress(), DTypeLaw((0.5,)))
    with pytest.raises(
        ValueError, match=exactly("initial signal has 5 samples, the grid has 1001")
    ):
        ilc.initial_state(np.zeros((5, 3)))
    with pytest.raises(
        ValueError, match=exactly("the phase template has 5 samples, the grid 1001")
    ):
        ilc.initial_state(0.0, np.zeros((5, 3)))
    state = ilc.initial_state([1.0, 2.0])  # a constant vector signal
    assert state.iteration == 0 and state.next_signal.shape == (1001, 2)
    np.testing.assert_array_equal(state.next_signal[7], [1.0, 2.0])


def test_a_learning_signal_of_another_dimension_is_refused():
    ilc = PeriodVaryingILC(GRID, StretchCompress(), DTypeLaw((0.5,)))
    times = np.linspace(0.0, 10.0, 50)
    with pytest.raises(
        ValueError,
        match=exactly("learning signal has dimension (3,), the history (1,)"),
    ):
        ilc.update(ilc.initial_state(0.0), times, np.zeros((50, 3)), 10.0)


def test_three_updates_with_m_2_by_hand():
    """m = 2, learning signal z_i = c_i s (L_i = c_i), u_1 = 1, equal periods:
    u_2 = 1 + b0 c1; u_3 = (u_2 + 1 + 1) / 3 + b0 c2 + b1 c1;
    u_4 = (u_3 + u_2 + 1) / 3 + b0 c3 + b1 c2 + b2 c1."""
    b0, b1, b2 = 0.5, 0.3, 0.2
    c = [1.0, 2.0, -1.0]
    ilc = PeriodVaryingILC(GRID, StretchCompress(), DTypeLaw((b0, b1, b2)))
    state = ilc.initial_state(1.0)
    s = GRID.points
    for ci in c:
        state = ilc.update(state, s, ci * s, 10.0)
    u2 = 1 + b0 * c[0]
    u3 = (u2 + 2) / 3 + b0 * c[1] + b1 * c[0]
    u4 = (u3 + u2 + 1) / 3 + b0 * c[2] + b1 * c[1] + b2 * c[0]
    assert state.signal_history.shape == (3, 1001, 1)
    np.testing.assert_allclose(state.signal_history[:, 500, 0], [u4, u3, u2], atol=1e-9)
    np.testing.assert_allclose(state.term_history[:, 500, 0], c[::-1], atol=1e-9)
    assert state.iteration == 3


def test_with_m_1_the_played_signal_replaces_only_the_newest():
    """m = 1, L = 0: u_2 = (played + u_0) / 2 with u_0 = u_1 = 2."""
    ilc = PeriodVaryingILC(GRID, StretchCompress(), DTypeLaw((0.5, 0.5)))
    state = ilc.initial_state(2.0)
    times = np.linspace(0.0, 10.0, 101)
    updated = ilc.update(
        state, times, 0 * times, 10.0, played=Playback(signal=4.0 + 0 * times)
    )
    assert updated.signal_history.shape == (2, 1001, 1)
    np.testing.assert_allclose(updated.next_signal, 3.0, atol=1e-12)
    np.testing.assert_allclose(updated.signal_history[1], 4.0, atol=1e-12)


# --- the laws (through the package's exports) -----------------------------------


def test_the_d_type_gain_multiplies_the_derivative_and_the_bound():
    gain = np.array([[2.0, 0.0], [1.0, 0.5]])
    law = DTypeLaw((0.4,), gain=gain)
    s = GRID.points
    z = np.column_stack([s, 3 * s])  # dz/ds = (1, 3)
    term = law.learning_term(GRID, z, np.ones(GRID.num_points, bool), 1.0)
    np.testing.assert_allclose(term[100], [2.0, 2.5], atol=1e-9)
    CB = np.diag([1.0, 2.0])
    expected = np.linalg.norm(np.eye(2) - 0.4 * gain @ CB, ord=2)
    assert law.bound(CB) == pytest.approx(expected, rel=1e-12)
    assert DTypeLaw((0.4,)).bound(CB) == pytest.approx(
        np.linalg.norm(np.eye(2) - 0.4 * CB, ord=2), rel=1e-12
    )


def test_the_impedance_inverse_term_by_hand_and_zero_where_no_data():
    """Scalar: L = (Kv r dF/ds + (Kp + Kh) F) / Kh on the valid prefix, 0 after;
    F = 2 s (dF/ds = 2), r = 1.25: L = (7 x 2.5 + 20.12 x 2 s) / 0.12."""
    Kh, Kp, Kv = 0.12, 20.0, 7.0
    law = ImpedanceInverseLaw([0.5, 0.3], [[Kh]], [[Kp]], [[Kv]])
    assert law.learning_rates == (0.5, 0.3)
    s = GRID.points
    valid = s <= 6.0
    term = law.learning_term(GRID, 2 * s, valid, 1.25)
    assert term.shape == (GRID.num_points,)
    expected = (Kv * 1.25 * 2.0 + (Kp + Kh) * 2 * s) / Kh
    np.testing.assert_allclose(term[valid], expected[valid], rtol=1e-9)
    np.testing.assert_array_equal(term[~valid], 0.0)


def test_the_impedance_inverse_law_filters_its_derivative():
    """With a cutoff the derivative goes through the Q-filter. F = 0.01 sin(2 pi
    40 s), Kh = Kv = 1, Kp = 0: L = dF/dt + F. Unfiltered, central differences
    give dF/dt the amplitude 0.01 sin(2 pi 40 h) / h = 0.59; filtered at 5 Hz it
    keeps 1 / (1 + 8^4) of it, and L is F to 1e-3."""
    s = GRID.points
    force = 0.01 * np.sin(2 * np.pi * 40.0 * s)
    raw = ImpedanceInverseLaw([1.0], [[1.0]], [[0.0]], [[1.0]])
    filtered = ImpedanceInverseLaw(
        [1.0], [[1.0]], [[0.0]], [[1.0]], derivative_filter_cutoff=5.0
    )
    valid = np.ones(GRID.num_points, bool)
    inner = slice(100, -100)
    noisy = raw.learning_term(GRID, force, valid, 1.0)[inner]
    clean = filtered.learning_term(GRID, force, valid, 1.0)[inner]
    assert np.abs(noisy).max() > 0.5
    np.testing.assert_allclose(clean, force[inner], atol=1e-3)


# --- phase.py: the spread, the merge's threshold, DTW's settings ----------------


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


# --- the online estimator's input and its search window -------------------------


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


def test_the_q_filter_pads_the_signals_ends():
    """Regression pin (measured, not derived): a ramp through the Q-filter
    (1 Hz) keeps its first 50 samples within 0.061 of it with filtfilt's odd
    padding of 3 x (filter order + 1) = 9 samples (0.169 without padding)."""
    s = GRID.points
    ilc = PeriodVaryingILC(GRID, StretchCompress(), DTypeLaw((1.0,)), 1.0)
    updated = ilc.update(ilc.initial_state(3.0 * s), s, 0 * s, 10.0).next_signal
    assert np.abs(updated[:50, 0] - 3.0 * s[:50]).max() < 0.07
