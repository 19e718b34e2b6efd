"""Iteration average (22), learning laws (23)/(27), bound (24): hand and closed-form values."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from scilc_drake.core.ilc import (
    DTypeLaw,
    ImpedanceInverseLaw,
    LearningGrid,
    PeriodVaryingILC,
    PhaseAlignment,
    Playback,
    StretchCompress,
    TimeWarp,
    ZeroFill,
    convergence_bound,
    grid_derivative,
    iteration_average,
)
from scilc_drake.core.ilc.learning import check_filter_cutoff, filter_cutoff_range
from tests.helpers import circle, exactly

GRID = LearningGrid(10.0, 1000)
SIM1_BETA = (0.2, 0.18, 0.16, 0.14, 0.12)


def test_average_of_equal_signals_is_that_signal():
    signal = np.sin(GRID.points)
    history = np.repeat(signal[None], 5, axis=0)
    np.testing.assert_allclose(iteration_average(history), signal, atol=1e-15)


def test_average_is_the_plain_mean():
    history = np.array([[1.0, 2.0], [3.0, 6.0], [5.0, 10.0]])
    np.testing.assert_allclose(iteration_average(history), [3.0, 6.0])


def test_sim1_bound_matches_hand_value():
    # C B = 0.05 * 12 = 0.6; |0.2 - 0.6 beta_j| = 0.08, 0.092, 0.104, 0.116, 0.128.
    assert convergence_bound(SIM1_BETA, 0.05 * 12) == pytest.approx(0.52, abs=1e-12)


def test_sim2_eq27_bound_matches_hand_value():
    # C B = Kh Kv^-1 = diag(0.12/6.8, 0.14/7.5); diagonal, so the 2-norm of each
    # term is its larger entry, the x axis: sum_j (0.2 - beta_j 0.12/6.8).
    beta = (0.25, 0.2, 0.18, 0.16, 0.14)
    CB = np.diag([0.12 / 6.8, 0.14 / 7.5])
    hand = sum(0.2 - b * 0.12 / 6.8 for b in beta)
    assert convergence_bound(beta, CB) == pytest.approx(hand, abs=1e-12)
    assert hand == pytest.approx(0.983588, abs=1e-6)


def test_bound_rejects_negative_rates_and_non_square():
    with pytest.raises(ValueError, match=">= 0"):
        convergence_bound((0.1, -0.1), 1.0)
    with pytest.raises(ValueError, match="square"):
        convergence_bound((0.1,), np.ones((2, 3)))


def test_m0_equal_periods_is_the_classic_d_type_law():
    # eq. (18): u_{i+1}(t) = u_i(t) + beta de_i/dt when m = 0 and Ti = Td.
    beta = 0.3
    ilc = PeriodVaryingILC(GRID, StretchCompress(), DTypeLaw((beta,)))
    u_1 = np.cos(0.7 * GRID.points)
    state = ilc.initial_state(u_1)
    t = GRID.points
    error = np.sin(2 * t)
    state = ilc.update(state, t, error, 10.0)
    expected = u_1 + beta * 2 * np.cos(2 * t)
    np.testing.assert_allclose(state.next_signal[:, 0], expected, atol=1e-4)


def test_first_update_uses_the_padded_history():
    # History starts as m+1 copies of u_1 and zero terms: u_2 = u_1 + beta_0 L_1.
    ilc = PeriodVaryingILC(GRID, StretchCompress(), DTypeLaw(SIM1_BETA))
    state = ilc.initial_state(2.0)
    t = GRID.points
    state = ilc.update(state, t, 0.5 * t, 10.0)  # de/ds = 0.5
    np.testing.assert_allclose(state.next_signal, 2.0 + 0.2 * 0.5, atol=1e-12)
    assert state.iteration == 1


def test_two_updates_by_hand_with_m1():
    # m = 1, beta = (0.5, 0.25). Errors with constant slopes a, b.
    ilc = PeriodVaryingILC(GRID, StretchCompress(), DTypeLaw((0.5, 0.25)))
    t = GRID.points
    state = ilc.initial_state(1.0)
    state = ilc.update(state, t, 2.0 * t, 10.0)  # u_2 = 1 + 0.5*2 = 2
    state = ilc.update(state, t, 4.0 * t, 10.0)  # u_3 = (2+1)/2 + 0.5*4 + 0.25*2
    np.testing.assert_allclose(state.next_signal, 4.0, atol=1e-12)


def test_stretch_derivative_is_with_respect_to_s():
    # e(t) = t on a trial of Ti = 5: e(s) = Ti s / Td = s / 2, de/ds = 0.5 (eq. 21).
    ilc = PeriodVaryingILC(GRID, StretchCompress(), DTypeLaw((1.0,)))
    t = np.linspace(0, 5.0, 501)
    state = ilc.update(ilc.initial_state(0.0), t, t, 5.0)
    np.testing.assert_allclose(state.next_signal, 0.5, atol=1e-12)


def test_zero_fill_learns_nothing_where_the_trial_was_missing():
    ilc = PeriodVaryingILC(GRID, ZeroFill(), DTypeLaw((1.0,)))
    t = np.linspace(0, 6.0, 601)
    state = ilc.update(ilc.initial_state(0.0), t, 3.0 * t, 6.0)
    learned = state.next_signal[:, 0]
    np.testing.assert_allclose(learned[GRID.points <= 6.0], 3.0, atol=1e-12)
    np.testing.assert_array_equal(learned[GRID.points > 6.0], 0.0)


def test_q_filter_removes_noise_from_the_derivative():
    rng = np.random.default_rng(3)
    t = GRID.points
    noisy = np.sin(t) + 1e-3 * rng.standard_normal(t.size)
    raw = PeriodVaryingILC(GRID, StretchCompress(), DTypeLaw((1.0,)))
    filtered = PeriodVaryingILC(
        GRID, StretchCompress(), DTypeLaw((1.0,), derivative_filter_cutoff=2.0)
    )
    error_raw = raw.update(raw.initial_state(0.0), t, noisy, 10.0).next_signal[:, 0]
    error_filtered = filtered.update(
        filtered.initial_state(0.0), t, noisy, 10.0
    ).next_signal[:, 0]
    inner = slice(50, -50)
    raw_rms = np.sqrt(np.mean((error_raw - np.cos(t))[inner] ** 2))
    filtered_rms = np.sqrt(np.mean((error_filtered - np.cos(t))[inner] ** 2))
    assert filtered_rms < raw_rms / 5


def test_impedance_inverse_law_recovers_e_prime_from_eq13():
    # For a constant e' = c, eq. (13) Kv dF'/dt + (Kp+Kh) F' = Kh c, F'(0) = 0 has
    # F'(t) = Kh c/(Kp+Kh) (1 - exp(-(Kp+Kh) t / Kv)) per axis. The law must give c.
    Kh, Kp, Kv = np.diag([0.12, 0.14]), np.diag([20.0, 30.0]), np.diag([6.8, 7.5])
    c = np.array([0.05, -0.03])
    t = np.linspace(0.0, 9.0, 9001)
    k_hat = np.diag(Kp + Kh)
    force_filtered = (np.diag(Kh) * c / k_hat) * (
        1 - np.exp(-np.outer(t, k_hat / np.diag(Kv)))
    )
    law = ImpedanceInverseLaw((1.0,), Kh, Kp, Kv)
    ilc = PeriodVaryingILC(GRID, StretchCompress(), law)
    term = ilc.learning_term(t, force_filtered, 9.0)
    np.testing.assert_allclose(term[5:], np.broadcast_to(c, term[5:].shape), atol=2e-4)


def test_impedance_inverse_bound_is_sum_of_distances_to_beta():
    Kh, Kp, Kv = np.diag([0.12, 0.14]), np.diag([20.0, 30.0]), np.diag([6.8, 7.5])
    beta = (0.25, 0.2, 0.18, 0.16, 0.14)
    law = ImpedanceInverseLaw(beta, Kh, Kp, Kv)
    # Gamma C B = Kh^-1 Kv Kh Kv^-1 = I: sum |0.2 - beta_j| = 0.05+0+0.02+0.04+0.06.
    assert law.bound(Kh @ np.linalg.inv(Kv)) == pytest.approx(0.17, abs=1e-12)


@settings(max_examples=30, deadline=None)
@given(
    a=st.floats(min_value=-2, max_value=2),
    b=st.floats(min_value=-2, max_value=2),
    period_s=st.floats(min_value=8.0, max_value=12.0),
)
def test_learning_term_is_linear_in_the_signal(a, b, period_s):
    t = np.linspace(0.0, period_s, 800)
    f, g = np.sin(t), t**2
    for alignment in (StretchCompress(), ZeroFill()):
        ilc = PeriodVaryingILC(GRID, alignment, DTypeLaw(SIM1_BETA))
        combined = ilc.learning_term(t, a * f + b * g, period_s)
        separate = a * ilc.learning_term(t, f, period_s) + b * ilc.learning_term(
            t, g, period_s
        )
        np.testing.assert_allclose(combined, separate, atol=1e-9)


def test_the_q_filter_halves_a_sinusoid_at_its_cutoff_and_keeps_slow_ones():
    # filtfilt of a 2nd-order digital Butterworth (bilinear, prewarped at f_c):
    # gain |H(f)|^2 = 1 / (1 + (tan(pi f / fs) / tan(pi f_c / fs))^4): 1/2 at f_c.
    from scilc_drake.core.ilc import (
        DTypeLaw,
        LearningGrid,
        PeriodVaryingILC,
        StretchCompress,
    )

    grid = LearningGrid.from_step(100.0, 0.01)
    cutoff = 2.0
    filtered = PeriodVaryingILC(grid, StretchCompress(), DTypeLaw([0.0]), cutoff)
    s = grid.points
    fs = 1.0 / grid.step_s

    def gain(f):
        return 1.0 / (1.0 + (np.tan(np.pi * f / fs) / np.tan(np.pi * cutoff / fs)) ** 4)

    for frequency in (cutoff, 0.05, 10.0):
        signal = np.sin(2 * np.pi * frequency * s)
        state = filtered.initial_state(signal)
        # beta = 0: the update is Phi{u} = u, then the Q-filter
        new = filtered.update(state, np.array([0.0, 100.0]), np.zeros(2), 100.0)
        middle = slice(grid.num_points // 4, 3 * grid.num_points // 4)  # no edges
        basis = np.column_stack(
            [
                np.sin(2 * np.pi * frequency * s[middle]),
                np.cos(2 * np.pi * frequency * s[middle]),
            ]
        )
        (a, b), *_ = np.linalg.lstsq(basis, new.next_signal[middle, 0], rcond=None)
        assert np.hypot(a, b) == pytest.approx(gain(frequency), rel=1e-3), frequency
        assert abs(b) < 1e-6 * max(abs(a), 1e-3)  # zero phase
    unfiltered = PeriodVaryingILC(grid, StretchCompress(), DTypeLaw([0.0]))
    state = unfiltered.initial_state(np.sin(2 * np.pi * cutoff * s))
    new = unfiltered.update(state, np.array([0.0, 100.0]), np.zeros(2), 100.0)
    np.testing.assert_array_equal(new.next_signal, state.next_signal)  # off: as before


def test_a_signal_played_at_a_predicted_period_is_learned_as_played():
    # Played at T^ in a trial of T_i, stretch's phase s = Td t / T_i saw
    # u(Td t / T^) = u(s T_i / T^) (held at Td): Phi must average that.
    from scilc_drake.core.ilc import (
        DTypeLaw,
        LearningGrid,
        PeriodVaryingILC,
        StretchCompress,
    )

    grid = LearningGrid.from_step(10.0, 0.01)
    ilc = PeriodVaryingILC(grid, StretchCompress(), DTypeLaw([0.5]))
    u = grid.points.copy()  # u(s) = s: a spline reproduces it exactly
    for period, played in ((9.0, 10.0), (10.0, 9.0)):
        expected = np.minimum(grid.points * period / played, 10.0)
        np.testing.assert_allclose(
            ilc.as_played(u, period, played), expected, atol=1e-9
        )
    state = ilc.initial_state(u)
    times = np.linspace(0.0, 9.0, 50)
    zero_error = np.zeros(50)
    meant = ilc.update(state, times, zero_error, 9.0)
    as_played = ilc.update(
        state, times, zero_error, 9.0, played=Playback(period_s=10.0)
    )
    np.testing.assert_allclose(meant.next_signal[:, 0], u, atol=1e-12)  # beta e = 0
    np.testing.assert_allclose(as_played.next_signal[:, 0], 0.9 * u, atol=1e-9)  # m = 0


def test_zero_fill_plays_the_same_whatever_the_period():
    from scilc_drake.core.ilc import DTypeLaw, LearningGrid, PeriodVaryingILC, ZeroFill

    grid = LearningGrid.from_step(10.0, 0.01)
    ilc = PeriodVaryingILC(grid, ZeroFill(), DTypeLaw([0.5]))
    u = np.sin(grid.points)
    np.testing.assert_array_equal(ilc.as_played(u, 9.0, 10.0), u)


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


def test_the_iteration_average_of_scalars_and_its_input_check():
    assert iteration_average([1.0, 3.0]) == 2.0  # a history of m + 1 scalars
    np.testing.assert_array_equal(iteration_average(np.ones((3, 0))), np.zeros(0))
    message = exactly("the history must hold at least one signal")
    for empty in (np.float64(2.0), np.zeros((0, 4))):
        with pytest.raises(ValueError, match=message):
            iteration_average(empty)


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


def test_the_q_filter_pads_the_signals_ends():
    """Regression pin (measured, not derived): a ramp through the Q-filter
    (1 Hz) keeps its first 50 samples within 0.061 of it with filtfilt's odd
    padding of 3 x (filter order + 1) = 9 samples (0.169 without padding)."""
    s = GRID.points
    ilc = PeriodVaryingILC(GRID, StretchCompress(), DTypeLaw((1.0,)), 1.0)
    updated = ilc.update(ilc.initial_state(3.0 * s), s, 0 * s, 10.0).next_signal
    assert np.abs(updated[:50, 0] - 3.0 * s[:50]).max() < 0.07


# ---- a cutoff the filter design cannot take (found by a field-by-field sweep) --------
def test_the_lowpass_refuses_a_cutoff_its_design_cannot_take():
    from scilc_drake.core.ilc.learning import zero_phase_lowpass

    values = np.sin(np.linspace(0.0, 10.0, 1001))[:, None]
    with pytest.raises(ValueError, match="filter cutoff must be in"):
        zero_phase_lowpass(values, 0.01, 1e-300)  # butter: a singular matrix
    smooth = zero_phase_lowpass(values, 0.01, 50.0 * 1e-6)  # the lowest it takes
    assert np.all(np.isfinite(smooth))
