"""Iteration average (22), learning laws (23)/(27), bound (24): hand and closed-form values."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from scilc_drake.core.ilc import (
    DTypeLaw,
    ImpedanceInverseLaw,
    LearningGrid,
    PeriodVaryingILC,
    Playback,
    StretchCompress,
    ZeroFill,
    convergence_bound,
    iteration_average,
)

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
