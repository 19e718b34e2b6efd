"""Tests that pin the pure-NumPy core's behaviour (scilc_drake/core/ilc/).

Each test names the edit it kills: an edit of the core that left the rest of
the suite green (issue 19.5), or a mutant mutmut left alive (``make
mutation``). Expected values are derived independently: closed forms, small
cases by hand, or a NumPy computation written out here again.
"""

import math

import numpy as np
import pytest

from scilc_drake.core.ilc import (
    DTypeLaw,
    LearningGrid,
    OnlinePhaseEstimator,
    PeriodVaryingILC,
    PhaseAlignment,
    StretchCompress,
    TimeWarp,
    ZeroFill,
)
from scilc_drake.core.ilc.phase import resample_trial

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
        state, times, 0.0 * times, 6.0, played_signal=5.0 - times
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
    """Kills edit 6 (update's _nonuniform(timing) branch dropped).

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
