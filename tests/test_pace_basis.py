"""The pace basis' estimator (core, pure NumPy): closed forms of linear plants,
today's law at the nominal pace to the last bit, the window's own learning not
read as pace."""

import dataclasses

import numpy as np
import pytest

from scilc_drake.core.ilc import LearningGrid, iteration_average
from scilc_drake.core.ilc.mapping import make_alignment
from scilc_drake.core.ilc.pace import (
    PACE_BASES,
    check_pace_state,
    pace_basis,
    play_pace,
    trial_rates,
)
from scilc_drake.core.ilc.pace import fit_pace_signals as _fit_pace_signals
from tests.helpers import exactly

GRID = LearningGrid.from_step(10.0, 0.01)
S = GRID.points
W = 2 * np.pi / 5.0
Y_D, DY_D, DDY_D = np.sin(W * S), W * np.cos(W * S), -(W**2) * np.sin(W * S)
R0 = 1.0  # the nominal rate Td / Td


def fit_pace_signals(history, terms, rates, design, ridge, thetas=None):
    """The estimator with a window whose thetas are 0 unless given: the
    innovations are then the corrected signals u_j + (m+1) beta_j L_j."""
    if thetas is None:
        thetas = np.zeros((history.shape[0], design.shape[2], *history.shape[1:]))
    return _fit_pace_signals(history, terms, rates, design, ridge, thetas)


def _histories(signals: list[np.ndarray]):
    history = np.stack([u[:, None] for u in signals])  # (W, N, 1)
    return history, np.zeros_like(history), np.zeros(len(signals))


def _design(basis, rates, rate_rates=None):
    rate_rates = [0.0] * len(rates) if rate_rates is None else rate_rates
    return np.stack(
        [
            basis.design(np.full(S.shape, r), np.full(S.shape, rd), R0)
            for r, rd in zip(rates, rate_rates, strict=True)
        ]
    )


def test_the_bases_terms_vanish_at_the_nominal_pace():
    rate = np.array([0.8, 1.0, 1.25])
    rate_rate = np.array([0.1, 0.0, -0.2])
    np.testing.assert_array_equal(
        pace_basis("rate").design(rate, rate_rate, R0),
        np.stack([np.ones(3), rate - R0], axis=-1),
    )
    np.testing.assert_array_equal(
        pace_basis("rate2").design(rate, rate_rate, R0),
        np.stack([np.ones(3), rate - R0, rate**2 - R0**2, rate_rate], axis=-1),
    )
    for basis in PACE_BASES.values():
        nominal = basis.design(np.array([R0]), np.array([0.0]), R0)
        assert nominal.tolist() == [[1.0] + [0.0] * (basis.size - 1)]
    with pytest.raises(ValueError, match="unknown pace_basis 'speed'; choose one of"):
        pace_basis("speed")


def test_a_first_order_plant_at_two_paces_gives_a_and_b_and_every_other_pace():
    # dx/dt = -a x + b u, y = x, following y_d(s), s = r t: the exact input is
    # u*(t) = (a y_d(s) + r y_d'(s)) / b = A(s) + r B(s). Two converged trials
    # at two paces determine A and B; the basis then plays any third pace.
    a, b = 0.7, 2.0
    exact = {r: (a * Y_D + r * DY_D) / b for r in (0.9, 1.15, 1.05)}
    basis = pace_basis("rate")
    history, terms, rates = _histories([exact[0.9], exact[1.15]])
    theta = fit_pace_signals(history, terms, rates, _design(basis, [0.9, 1.15]), 0.0)
    np.testing.assert_allclose(theta[0, :, 0], (a * Y_D + R0 * DY_D) / b, atol=1e-12)
    np.testing.assert_allclose(theta[1, :, 0], DY_D / b, atol=1e-12)  # B(s)
    third = basis.design(np.full(S.shape, 1.05), np.zeros(S.shape), R0)
    np.testing.assert_allclose(play_pace(theta, third)[:, 0], exact[1.05], atol=1e-12)
    # the single signal ("none") can only average the two: wrong at any pace
    none = fit_pace_signals(
        history, terms, rates, _design(pace_basis("none"), [0.9, 1.15]), 0.0
    )
    assert np.abs(none[0, :, 0] - exact[1.05]).max() > 0.01


def test_a_second_order_plant_needs_rate2_and_rate2_recovers_it():
    # M y'' + D y' + K y = u along y_d(s(t)): u* = K y_d + D r y_d' +
    # M (r^2 y_d'' + (dr/dt) y_d'); four trials of distinct (r, dr/dt)
    mass, damping, stiffness = 1.5, 0.4, 3.0
    paces = [(0.9, 0.0), (1.1, 0.05), (1.2, -0.1), (0.95, 0.2)]

    def exact(r, rd):
        return stiffness * Y_D + damping * r * DY_D + mass * (r * r * DDY_D + rd * DY_D)

    history, terms, rates = _histories([exact(*p) for p in paces])
    basis = pace_basis("rate2")
    design = _design(basis, [p[0] for p in paces], [p[1] for p in paces])
    theta = fit_pace_signals(history, terms, rates, design, 0.0)
    expected = [
        stiffness * Y_D + damping * R0 * DY_D + mass * R0**2 * DDY_D,  # 1
        damping * DY_D,  # r - r0
        mass * DDY_D,  # r^2 - r0^2
        mass * DY_D,  # dr/dt
    ]
    for k, signal in enumerate(expected):
        np.testing.assert_allclose(theta[k, :, 0], signal, atol=1e-9, err_msg=str(k))
    new = basis.design(np.full(S.shape, 1.07), np.full(S.shape, -0.03), R0)
    np.testing.assert_allclose(
        play_pace(theta, new)[:, 0], exact(1.07, -0.03), atol=1e-9
    )
    # 'rate' misses the r^2 and dr/dt terms: it cannot play a new pace exactly
    rate = fit_pace_signals(
        history, terms, rates, _design(pace_basis("rate"), [p[0] for p in paces]), 0.0
    )
    played = play_pace(rate, pace_basis("rate").design(np.full(S.shape, 1.07), 0.0, R0))
    assert np.abs(played[:, 0] - exact(1.07, -0.03)).max() > 0.01


def test_at_the_nominal_pace_it_is_todays_law_to_the_last_bit():
    rng = np.random.default_rng(7)
    history = rng.normal(size=(5, GRID.num_points, 2))
    terms = rng.normal(size=(5, GRID.num_points, 2))
    rates = np.array([0.2, 0.18, 0.16, 0.14, 0.12])
    today = iteration_average(history) + np.tensordot(rates, terms, axes=1)  # (23)
    for basis in PACE_BASES.values():
        design = _design(basis, [R0] * 5)
        thetas = rng.normal(size=(5, basis.size, GRID.num_points, 2))
        theta = fit_pace_signals(history, terms, rates, design, 0.5, thetas)
        assert np.array_equal(theta[0], today)
        # the slopes learned before keep their window mean (eq. 22 on them)
        np.testing.assert_allclose(theta[1:], thetas[:, 1:].mean(axis=0), atol=1e-15)
        assert np.array_equal(play_pace(theta, design[0]), today)


def test_the_windows_own_learning_is_not_read_as_pace():
    # every trial played what its thetas meant at its pace and learned nothing
    # new (L = 0): the next thetas are the window's mean, whatever the paces.
    # A regression of the played signals on the paces (the first estimator)
    # reads the thetas' differences as slopes, 1 / (pace spread) times over.
    rng = np.random.default_rng(11)
    basis = pace_basis("rate")
    paces = [0.97, 0.99, 1.0, 1.01, 1.03]
    design = _design(basis, paces)
    thetas = rng.normal(size=(5, 2, GRID.num_points, 1))
    played = np.einsum("wnk,wknd->wnd", design, thetas)
    terms = np.zeros_like(played)
    rates = np.array([0.2, 0.18, 0.16, 0.14, 0.12])
    theta = fit_pace_signals(played, terms, rates, design, 0.0, thetas)
    np.testing.assert_allclose(theta, thetas.mean(axis=0), atol=1e-12)
    regressed = fit_pace_signals(played, terms, rates, design, 0.0)  # thetas 0
    assert np.abs(regressed[1] - thetas[:, 1].mean(axis=0)).max() > 10.0
    # a learning term moves theta by its innovation at its own pace: one trial
    # (the newest) with L_0 = c, the others 0, at paces whose mean is 1: delta
    # fits (m+1) beta_0 c at r_0 and 0 elsewhere
    terms[0] = 1.0
    moved = fit_pace_signals(played, terms, rates, design, 0.0, thetas)
    pc = np.array(paces) - np.mean(paces)
    slope = (5 * 0.2) * pc[0] / (pc @ pc)
    np.testing.assert_allclose(moved[1] - theta[1], slope, atol=1e-9)
    np.testing.assert_allclose(moved[0] - theta[0], 0.2, atol=1e-9)


def test_the_corrected_signals_weigh_each_term_as_todays_law_does():
    # with the paces differing, theta_0 at the window's mean pace is today's
    # next signal: the mean of v_j = u_j + (m+1) beta_j L_j (eq. 22-23)
    rng = np.random.default_rng(3)
    history = rng.normal(size=(3, GRID.num_points, 1))
    terms = rng.normal(size=(3, GRID.num_points, 1))
    rates = np.array([0.3, 0.2, 0.1])
    paces = [0.9, 1.0, 1.2]
    basis = pace_basis("rate")
    theta = fit_pace_signals(history, terms, rates, _design(basis, paces), 0.0)
    at_mean = basis.design(np.full(S.shape, np.mean(paces)), 0.0, R0)
    today = iteration_average(history) + np.tensordot(rates, terms, axes=1)
    np.testing.assert_allclose(play_pace(theta, at_mean), today, atol=1e-12)


def test_the_ridge_pulls_the_slopes_to_their_mean_and_a_point_without_spread_keeps_it():
    a, b = 0.7, 2.0
    signals = [(a * Y_D + r * DY_D) / b for r in (0.9, 1.1)]
    history, terms, rates = _histories(signals)
    design = _design(pace_basis("rate"), [0.9, 1.1])
    exact = fit_pace_signals(history, terms, rates, design, 0.0)
    shrunk = fit_pace_signals(history, terms, rates, design, 0.02)
    # ridge lambda on sum (r_j - mean r)^2 = 0.02: the slope shrinks by half
    np.testing.assert_allclose(shrunk[1], 0.5 * exact[1], atol=1e-12)
    huge = fit_pace_signals(history, terms, rates, design, 1e12)
    assert np.abs(huge[1]).max() < 1e-9
    # at points where both trials had the same rate the slope is undetermined:
    # it keeps the window's mean there (plain least squares)
    same = design.copy()
    same[:, :100, 1] = 0.1
    thetas = np.zeros((2, 2, GRID.num_points, 1))
    thetas[:, 1] = 0.25
    partial = fit_pace_signals(history, terms, rates, same, 0.0, thetas)
    np.testing.assert_array_equal(partial[1, :100], 0.25)
    assert np.abs(partial[1, 100:] - 0.25).max() > 0.1


def test_the_first_trials_learn_as_todays_law_and_slopes_start_once_k_have_run():
    # the window's copies of u_1 before the first trial carry no pace: after
    # one trial (pace r = 1.2, L = 1) the next signal is u_1 + beta_0 L at
    # every pace (eq. 23), not a slope L / (r - 1) that the next trial at
    # another pace plays the wrong way
    rates = np.array([0.2, 0.18, 0.16, 0.14, 0.12])
    basis = pace_basis("rate")
    thetas = np.zeros((5, 2, GRID.num_points, 1))
    design = _design(basis, [1.2, 1.0, 1.0, 1.0, 1.0])
    played = np.zeros((5, GRID.num_points, 1))
    terms = np.zeros_like(played)
    terms[0] = 1.0
    first = _fit_pace_signals(played, terms, rates, design, 0.0, thetas, real_trials=1)
    for pace in (0.8, 1.0, 1.2):
        at = basis.design(np.full(S.shape, pace), 0.0, R0)
        np.testing.assert_allclose(play_pace(first, at), 0.2, atol=1e-15)
    # two trials: the slope from them, at their share of the window (2 / 5)
    design = _design(basis, [1.2, 0.9, 1.0, 1.0, 1.0])
    terms[1] = -0.5
    second = _fit_pace_signals(played, terms, rates, design, 0.0, thetas, real_trials=2)
    innovations = np.array([5 * 0.2 * 1.0, 5 * 0.18 * -0.5])
    slope = (innovations[0] - innovations[1]) / (1.2 - 0.9)
    np.testing.assert_allclose(second[1], 0.4 * slope, atol=1e-12)
    at_first = basis.design(np.full(S.shape, 1.2), 0.0, R0)
    np.testing.assert_allclose(play_pace(second, at_first), 0.4 * innovations[0])
    # the same window read as five real trials (the first estimator's view)
    # makes the first trial's correction a slope: the wrong way at r = 0.8
    read_as_real = fit_pace_signals(played, terms * [[[1]], [[0]], [[0]], [[0]], [[0]]],
                                    rates, _design(basis, [1.2, 1.0, 1.0, 1.0, 1.0]),
                                    0.0, thetas)  # fmt: skip
    at_slow = basis.design(np.full(S.shape, 0.8), 0.0, R0)
    assert np.all(play_pace(read_as_real, at_slow) < -0.5)


def test_a_term_without_spread_does_not_stop_the_others():
    # rate2 under uniform paces: dr/dt is 0 in every trial, so that slope is
    # undetermined; the r and r^2 slopes are learned (least norm), not dropped
    stiffness, damping, mass = 3.0, 0.4, 1.5
    paces = [0.8, 0.9, 1.0, 1.1, 1.25]

    def exact(r):
        return stiffness * Y_D + damping * r * DY_D + mass * r * r * DDY_D

    history, terms, rates = _histories([exact(r) for r in paces])
    basis = pace_basis("rate2")
    theta = fit_pace_signals(history, terms, rates, _design(basis, paces), 0.0)
    np.testing.assert_allclose(theta[1, :, 0], damping * DY_D, atol=1e-8)
    np.testing.assert_allclose(theta[2, :, 0], mass * DDY_D, atol=1e-8)
    assert not theta[3].any()


def test_bad_inputs_are_refused():
    history, terms, rates = _histories([Y_D, Y_D])
    design = _design(pace_basis("rate"), [0.9, 1.1])
    with pytest.raises(ValueError, match="ridge must be finite and >= 0"):
        fit_pace_signals(history, terms, rates, design, -1.0)
    bad = design.copy()
    bad[..., 0] = 2.0
    with pytest.raises(ValueError, match="first term must be the constant 1"):
        fit_pace_signals(history, terms, rates, bad, 0.0)
    with pytest.raises(ValueError, match="do not match"):
        fit_pace_signals(history, terms, np.zeros(3), design, 0.0)
    with pytest.raises(ValueError, match="theta history has shape"):
        _fit_pace_signals(history, terms, rates, design, 0.0, np.zeros((2, 1, 5, 1)))
    with pytest.raises(ValueError, match="needs \\(N, K\\)"):
        play_pace(np.zeros((2, 5, 1)), np.zeros((5, 3)))


def test_each_refusal_is_its_own_line_naming_what_is_wrong():
    history, terms, rates = _histories([Y_D, Y_D])
    design = _design(pace_basis("rate"), [0.9, 1.1])
    shapes = "signal and term histories must be (m+1, N, dim), design (m+1, N, K)"
    # each of the three shape checks alone (the others hold)
    with pytest.raises(ValueError, match=exactly(shapes)):
        fit_pace_signals(history, terms[:, :-1], rates, design, 0.0)
    with pytest.raises(ValueError, match=exactly(shapes)):
        fit_pace_signals(history[..., 0], terms[..., 0], rates, design, 0.0)
    with pytest.raises(ValueError, match=exactly(shapes)):
        _fit_pace_signals(
            history, terms, rates, design[..., 0], 0.0, np.zeros((2, 2, S.size, 1))
        )
    bad = design.copy()
    bad[..., 0] = 2.0
    with pytest.raises(
        ValueError, match=exactly("the basis' first term must be the constant 1")
    ):
        fit_pace_signals(history, terms, rates, bad, 0.0)
    with pytest.raises(
        ValueError, match=exactly("real_trials must be in [1, 2], got 3")
    ):
        _fit_pace_signals(
            history, terms, rates, design, 0.0, np.zeros((2, 2, S.size, 1)), 3
        )
    # play_pace: theta (K=2, N=5, dim=1) wants a design (N, K) = (5, 2)
    with pytest.raises(
        ValueError, match=exactly("design has shape (5, 3), needs (N, K) = (5, 2)")
    ):
        play_pace(np.zeros((2, 5, 1)), np.zeros((5, 3)))
    with pytest.raises(
        ValueError,
        match=exactly("unknown pace_basis 'speed'; choose one of none, rate, rate2"),
    ):
        pace_basis("speed")


def test_a_state_without_its_pace_arrays_is_refused_by_name():
    design = np.ones((2, 5, 2))
    history = np.zeros((2, 2, 5, 1))
    with pytest.raises(ValueError, match=exactly("pace_history is missing")):
        check_pace_state(None, design)
    with pytest.raises(ValueError, match=exactly("pace_design is missing")):
        check_pace_state(history, None)
    nan = history.copy()
    nan[0, 0, 0, 0] = np.nan
    with pytest.raises(
        ValueError, match=exactly("pace_history holds a value that is not finite")
    ):
        check_pace_state(nan, design)
    not_one = design.copy()
    not_one[1, 3, 0] = 0.5
    with pytest.raises(
        ValueError, match=exactly("pace_design's first term is not the constant 1")
    ):
        check_pace_state(history, not_one)
    check_pace_state(history, design)  # a sound state passes


def test_the_design_of_a_window_is_one_row_of_terms_per_trial_and_point():
    """rate2 by hand for two trials of three points: [1, r - 1, r^2 - 1, dr/dt]
    (the terms last, whatever the rate's shape)."""
    rate = np.array([[1.0, 1.1, 1.2], [0.9, 1.0, 1.0]])
    rate_rate = np.array([[0.0, 0.5, 0.0], [0.0, 0.0, -0.2]])
    design = pace_basis("rate2").design(rate, rate_rate, 1.0)
    assert design.shape == (2, 3, 4)
    assert design[0, 1] == pytest.approx([1.0, 0.1, 0.21, 0.5])
    assert design[1, 2] == pytest.approx([1.0, 0.0, 0.0, -0.2])


def test_a_one_point_grid_plays_the_basis_at_its_pace():
    """N = 1: u = theta_0 + (r - 1) theta_1 at r = 1.5, not theta_0 alone."""
    theta = np.array([[[2.0]], [[4.0]]])  # (K=2, N=1, dim=1)
    design = pace_basis("rate").design(np.array([1.5]), np.array([0.0]), 1.0)
    assert play_pace(theta, design) == pytest.approx(np.array([[2.0 + 0.5 * 4.0]]))


def test_on_zero_fills_time_grid_the_rate_is_the_warps_at_that_time():
    """zero-fill learns on t: r(t) = (Td/Ti)(1 + b cos(pi t / Ti)) at the grid's
    own times, not at the time the phase s would be reached (stretch's)."""
    grid = LearningGrid(10.0, 100)
    warp = TimeWarp(10.0, 10.0, (0.3,))
    rate, rate_rate = trial_rates(grid, make_alignment("zero-fill"), warp)
    t = grid.points
    assert rate == pytest.approx(1.0 + 0.3 * np.cos(np.pi * t / 10.0))
    assert rate_rate == pytest.approx(-0.3 * np.pi / 10.0 * np.sin(np.pi * t / 10.0))
    stretched, _ = trial_rates(grid, make_alignment("stretch"), warp)
    assert stretched == pytest.approx(warp.rate(warp.time_of(t)))
    assert np.abs(stretched - rate).max() > 0.05  # the two grids differ


# ---- the core's ILC with a pace basis -----------------------------------------
from scilc_drake.core.ilc import (  # noqa: E402
    DTypeLaw,
    PeriodVaryingILC,
    StretchCompress,
    TimeWarp,
    spline_coefficients,
    spline_values,
)


def _ilc(pace=None, rates=(0.2, 0.18, 0.16, 0.14, 0.12), q=None, ridge=0.0):
    return PeriodVaryingILC(
        GRID, StretchCompress(), DTypeLaw(tuple(rates)), q, pace, ridge
    )


def _trial(period_s, seed):
    times = np.linspace(0.0, period_s, 1501)
    values = (
        np.random.default_rng(seed).normal(size=1)[0]
        * np.sin(W * times * 10.0 / period_s)
        + 0.1 * times
    )
    return times, values


@pytest.mark.parametrize("q", [None, 2.0])
def test_with_every_trial_at_td_the_pace_ilc_is_todays_to_the_last_bit(q):
    plain, paced = _ilc(q=q), _ilc(pace_basis("rate2"), q=q)
    a = plain.initial_state(np.cos(S))
    b = paced.initial_state(np.cos(S))
    for k in range(7):
        times, values = _trial(10.0, k)
        a = plain.update(a, times, values, 10.0)
        b = paced.update(b, times, values, 10.0)
        assert np.array_equal(a.signal_history, b.signal_history), k
        assert np.array_equal(a.term_history, b.term_history), k
        assert not b.pace_signals[1:].any()
    # and "none" is the plain ILC itself (no basis state)
    assert _ilc(pace_basis("none")).initial_state(0.0).pace_signals is None


def test_after_one_trial_the_basis_plays_todays_next_signal_at_every_pace():
    plain, paced = _ilc(), _ilc(pace_basis("rate"))
    times, values = _trial(8.0, 3)
    a = plain.update(plain.initial_state(np.cos(S)), times, values, 8.0)
    b = paced.update(paced.initial_state(np.cos(S)), times, values, 8.0)
    for period in (8.0, 10.0, 12.5):
        np.testing.assert_allclose(
            paced.grid_signal_for(b, period), a.next_signal, rtol=0, atol=1e-14
        )
    assert not b.pace_signals[1].any()


def test_the_basis_learns_from_the_rate_the_trial_had():
    ilc = _ilc(pace_basis("rate2"))
    state = ilc.initial_state(0.0)
    times, values = _trial(8.0, 1)
    state = ilc.update(state, times, values, 8.0)
    np.testing.assert_array_equal(state.pace_design[0, :, 1], np.full(S.shape, 0.25))
    np.testing.assert_array_equal(state.pace_design[1:, :, 1:], 0.0)  # the prior
    # a warped trial: the warp's own rate at each grid point's time, and dr/dt
    warp = TimeWarp(10.0, 10.0, (0.3, 0.0, 0.0))
    times_of_s = warp.time_of(S)
    design = ilc.trial_pace_design(warp)
    np.testing.assert_allclose(design[:, 1] + 1.0, warp.rate(times_of_s), atol=1e-12)
    # dr/dt: the warp's own d2s/dt2 there, against differences of its rate
    expected = np.gradient(warp.rate(times_of_s), times_of_s)
    np.testing.assert_allclose(design[:, 3][5:-5], expected[5:-5], atol=1e-3)
    np.testing.assert_allclose(design[:, 3], warp.rate_rate(times_of_s), atol=1e-12)


def test_the_next_trial_plays_the_basis_at_its_own_rate():
    ilc = _ilc(pace_basis("rate"))
    state = ilc.initial_state(0.0)
    theta = np.stack([np.sin(S)[:, None], np.cos(S)[:, None]])
    state = dataclasses.replace(state, pace_history=np.repeat(theta[None], 5, axis=0))
    times = np.linspace(0.0, 8.0, 333)
    played = ilc.signal_at(state, times, 8.0)  # r = 10 / 8
    # the basis at r = 1.25: theta_0 + 0.25 theta_1, through the grid's spline
    expected = ilc.alignment.from_grid(GRID, np.sin(S) + 0.25 * np.cos(S), times, 8.0)
    np.testing.assert_allclose(played[:, 0], expected, atol=1e-12)


def _first_order_run(pace, iterations):
    """dx/dt = -a x + b u, y = x, x(0) = y_d(0), learning y_d at two paces
    (T alternating 8.5 s and 11.5 s); the last two trials' max |e|."""
    from scipy.integrate import solve_ivp

    a, b = 0.5, 2.0
    ilc = _ilc(pace, rates=(0.15, 0.1), ridge=1e-6)
    state = ilc.initial_state(0.0)
    errors = []
    for i in range(iterations):
        period = 8.5 if i % 2 else 11.5
        times = np.linspace(0.0, period, 1201)

        # what signal_at plays (the basis at this trial's rate), its spline once
        table = spline_coefficients(GRID, ilc.grid_signal_for(state, period))

        def field(t, x, table=table, period=period):
            u = spline_values(GRID, table, t * 10.0 / period)[0, 0]
            return [-a * x[0] + b * u]

        solution = solve_ivp(
            field, (0.0, period), [np.sin(0.0)], t_eval=times, rtol=1e-9, atol=1e-11
        )
        error = np.sin(W * times * 10.0 / period) - solution.y[0]
        errors.append(np.abs(error).max())
        state = ilc.update(state, times, error, period)
    return errors


def test_a_first_order_plant_learns_both_paces_with_rate_and_not_without():
    # the claim in miniature: one u(s) cannot serve two paces of a
    # real-time plant; u = theta_0(s) + (r - 1) theta_1(s) can
    # (measured: none stops at 0.162 of iteration 1 from iteration ~40, rate
    # falls on, 0.0048 at iteration 64 and 0.0018 at 72)
    with_rate = _first_order_run(pace_basis("rate"), iterations=64)
    without = _first_order_run(None, iterations=64)
    assert min(without[-10:]) > 0.1 * without[0]  # the floor of one signal
    assert max(with_rate[-2:]) < 0.1 * max(without[-2:])
    assert max(with_rate[-2:]) < 0.02 * with_rate[0]


# ---- in the simulations ------------------------------------------------------------
def test_simulation_i_with_the_rate_basis_learns_every_pace():
    # the paper's Simulation I (N(10 s, 0.5 s) periods): one signal stops at
    # ~5 % of iteration 1 (the pace floor); the rate basis goes on (measured
    # for seeds 0-2: 0.0482-0.0518 against 0.0001-0.0002)
    from scilc_drake.experiments.scenario_fields import with_fields
    from scilc_drake.experiments.scenarios import Sim1Settings
    from scilc_drake.experiments.sim1 import run_sim1

    def tail(**changes):
        summary, _ = run_sim1(with_fields(Sim1Settings(), iterations=60, **changes))
        errors = np.array([r["max_error"] for r in summary["iterations"]])
        return np.median(errors[-10:]) / errors[0], summary

    floor, plain = tail()
    learned, paced = tail(pace_basis="rate")
    assert floor > 0.03 and learned < 0.005
    assert paced["pace_basis"] == "rate" and "pace_basis" not in plain


def test_a_second_order_plant_converges_with_rate2_and_not_with_none():
    # examples/second_order_pace.py: a mass-spring-damper under warps and a
    # period spread needs the r^2 and dr/dt terms (measured, seeds 0-4, 60
    # iterations: none 0.107-0.148, rate 0.034-0.057, rate2 0.0035-0.0049)
    import importlib.util
    from pathlib import Path

    path = Path(__file__).parents[1] / "examples" / "second_order_pace.py"
    spec = importlib.util.spec_from_file_location("second_order_pace", path)
    from scilc_drake.core.ilc import LAWS

    example = importlib.util.module_from_spec(spec)
    tails = {}
    try:
        spec.loader.exec_module(example)  # registers its law in LAWS
        for basis in example.BASES:
            errors = np.array(example.run(basis, 60, seed=2))
            tails[basis] = np.median(errors[-10:]) / errors[0]
    finally:  # the registry as the other tests know it
        LAWS.pop("linear-model-inverse", None)
    assert tails["none"] > 0.08
    assert tails["rate2"] < 0.02 and tails["rate2"] < 0.5 * tails["rate"]


def test_what_a_pace_basis_cannot_combine_with_is_refused():
    from scilc_drake.experiments.scenario_fields import with_fields
    from scilc_drake.experiments.scenarios import ScenarioError, Sim1Settings

    with pytest.raises(ScenarioError, match="^ilc.pace_ridge would be ignored"):
        with_fields(Sim1Settings(), pace_ridge=0.1).validate()
    with pytest.raises(
        ScenarioError, match="unknown ilc.pace_basis .speed.; choose one"
    ):
        with_fields(Sim1Settings(), pace_basis="speed").validate()
    with pytest.raises(ScenarioError, match="^ilc.method 'phase' estimates the phase"):
        with_fields(
            Sim1Settings(), method="phase", period_knowledge="oracle-phase"
        ).validate()
    warped = {"variation": "warp", "warp_size": 0.3, "period_knowledge": "oracle-phase"}
    with pytest.raises(ScenarioError, match="^step_at_knots would be ignored.*not"):
        with_fields(Sim1Settings(), step_at_knots=True, **warped).validate()
    with pytest.raises(
        ScenarioError, match=r"is 'oracle-phase' \(!OraclePhase\), which has no"
    ):
        with_fields(
            Sim1Settings(), period_knowledge="oracle-phase", period_predictor="mean"
        ).validate()
    # a name that is no field is refused, not set as a new attribute (nor
    # over a method or a class attribute)
    for name in ("kind", "bound", "SIMULATION", "ilc.validate", "ilc.__class__"):
        with pytest.raises(ScenarioError, match="unknown scenario field"):
            with_fields(Sim1Settings(), {name: 1})


def _warped_sim1(tmp_path, iterations, **changes):
    """Simulation I under warp 0.3 with ``changes``: (max errors, the learner's
    last design (N, K) from the checkpoint, T_i, the scenario)."""
    from scilc_drake.experiments.scenario_fields import with_fields
    from scilc_drake.experiments.scenarios import Sim1Settings
    from scilc_drake.experiments.sim1 import run_sim1

    fields = {"variation": "warp", "warp_size": 0.3, "pace_basis": "rate"}
    scenario = with_fields(Sim1Settings(), iterations=iterations, **fields | changes)
    out = tmp_path / f"run{len(list(tmp_path.iterdir()))}"
    summary, _ = run_sim1(scenario, out=out)
    with np.load(out / "checkpoint.npz") as checkpoint:
        paced = "learner/pace_design" in checkpoint.files
        design = checkpoint["learner/pace_design"][0] if paced else None
        periods = checkpoint["periods"]
    errors = np.array([r["max_error"] for r in summary["iterations"]])
    return errors, design, periods, scenario


def _true_rate_on_grid(scenario, iteration, period_s):
    """The simulated human's phase rate ds/dt at each grid point's time."""
    warp = scenario.trial_warp(iteration, period_s)
    return warp.rate(warp.time_of(S))


@pytest.mark.parametrize(
    "knowledge, method, tolerance",
    [
        ("oracle-phase", "stretch", 1e-12),
        ("oracle", "phase", 0.05),
        ("online", "phase", 0.05),
    ],
)
def test_the_rate_fed_to_the_basis_is_the_one_the_trial_had(
    tmp_path, knowledge, method, tolerance
):
    # oracle-phase: the human's own warp, exactly; the phase method: the map
    # it fitted to the trial (the warp, within its fit: measured 0.003-0.03),
    # also when the trial was played at the online estimate
    _, design, periods, scenario = _warped_sim1(
        tmp_path, 2, period_knowledge=knowledge, method=method
    )
    truth = _true_rate_on_grid(scenario, 2, float(periods[1]))
    assert np.abs(design[:, 1] + 1.0 - truth).max() < tolerance
    uniform = 10.0 / float(periods[1])  # what stretch at T_i would have fed it
    assert np.abs(truth - uniform).max() > 0.2


def test_a_predicted_period_plays_at_the_prediction_and_learns_with_t_i(tmp_path):
    from scilc_drake.experiments.scenario_fields import with_fields
    from scilc_drake.experiments.scenarios import Sim1Settings
    from scilc_drake.experiments.sim1 import run_sim1

    out = tmp_path / "run"
    run_sim1(
        with_fields(
            Sim1Settings(),
            iterations=3,
            pace_basis="rate",
            period_knowledge="predicted",
        ),
        out=out,
    )
    with np.load(out / "checkpoint.npz") as checkpoint:
        design, periods = checkpoint["learner/pace_design"], checkpoint["periods"]
    # [j]: trial 3 - j; each learned with its own T_i, not T_{i-1} it played at
    for j, period in enumerate(periods[2::-1]):
        np.testing.assert_allclose(design[j, :, 1], 10.0 / period - 1.0, rtol=1e-12)


def test_under_a_warp_the_basis_played_at_the_known_phase_learns_it(tmp_path):
    # the target: Simulation I, warp 0.3, oracle phase, tail <= 3 %
    # (measured at 40 iterations: rate 0.0065 of iteration 1; one signal
    # played at the same phase 0.31, the floor of one u(s))
    paced, *_ = _warped_sim1(tmp_path, 40, period_knowledge="oracle-phase")
    plain, *_ = _warped_sim1(
        tmp_path, 40, period_knowledge="oracle-phase", pace_basis="none"
    )
    assert np.median(paced[-10:]) < 0.03 * paced[0]
    assert np.median(plain[-10:]) > 0.1 * plain[0]


def test_with_the_online_phase_the_basis_plays_at_the_estimate_and_learns(tmp_path):
    # the phase method's fitted map to learn with, the online estimate (and its
    # rate) to play at: warp 0.3 tail <= 5 % (measured, the median of the last
    # 5 at 30 iterations: 0.029); one signal stays above 0.2 through 30
    # (the median of iterations 11-15 0.28, of 26-30 0.41), so 15 show it
    paced, *_ = _warped_sim1(tmp_path, 30, period_knowledge="online", method="phase")
    plain, *_ = _warped_sim1(
        tmp_path, 15, period_knowledge="online", method="phase", pace_basis="none"
    )
    assert np.median(paced[-5:]) < 0.05 * paced[0]
    assert np.median(plain[-5:]) > 0.15 * plain[0]


def test_a_run_with_a_pace_basis_resumes_to_the_unbroken_numbers(tmp_path, capsys):
    # the checkpoint keeps theta and the window's design: a run resumed
    # after 3 iterations ends where an unbroken one does, to the byte
    from tests.helpers import run_cli

    scenario = tmp_path / "paced.yaml"
    scenario.write_text("ilc: {pace_basis: rate}\n")
    short, whole = tmp_path / "short", tmp_path / "whole"
    common = ["sim1", "--scenario", scenario, "--quiet"]
    assert run_cli([*common, "--iterations", "3", "--out", short], capsys)[0] == 0
    with np.load(short / "checkpoint.npz") as checkpoint:
        assert checkpoint["learner/pace_history"].shape == (
            5,
            2,
            GRID.num_points,
            1,
        )
        assert checkpoint["learner/pace_design"].shape == (5, GRID.num_points, 2)
    resumed = ["sim1", "--resume", short, "--iterations", "6", "--quiet"]
    assert run_cli(resumed, capsys)[0] == 0
    assert run_cli([*common, "--iterations", "6", "--out", whole], capsys)[0] == 0
    assert (short / "summary.json").read_bytes() == (
        whole / "summary.json"
    ).read_bytes()


def test_a_damaged_pace_design_is_refused_on_resume_and_nothing_is_written(
    tmp_path, capsys
):
    from tests.helpers import run_cli

    scenario = tmp_path / "paced.yaml"
    scenario.write_text("ilc: {pace_basis: rate}\n")
    out = tmp_path / "run"
    assert run_cli(["sim1", "--scenario", scenario, "--quiet", "--iterations", "2",
                    "--out", out], capsys)[0] == 0  # fmt: skip
    path = out / "checkpoint.npz"
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    for damage, message in (
        (lambda a: a["learner/pace_design"].__setitem__((0, 0, 0), 3.0), "first term"),
        (
            lambda a: a["learner/pace_history"].__setitem__((0, 1, 5, 0), np.nan),
            "finite",
        ),
        (lambda a: a.pop("learner/pace_design"), "pace_design has none"),
    ):
        broken = {k: v.copy() for k, v in arrays.items()}
        damage(broken)
        np.savez(path, **broken)
        before = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
        status, _, err = run_cli(
            ["sim1", "--resume", out, "--iterations", "4", "--quiet"], capsys
        )
        assert status == 2 and message in err and len(err.strip().splitlines()) == 1
        after = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
        assert after == before


def test_simulation_iis_summary_names_the_basis_only_when_there_is_one():
    from scilc_drake.experiments.scenario_fields import with_fields
    from scilc_drake.experiments.sim2 import Sim2Experiment, Sim2Settings

    paced = Sim2Experiment.build(with_fields(Sim2Settings(), pace_basis="rate"))
    assert paced.summary_header()["pace_basis"] == "rate"
    plain = Sim2Experiment.build(Sim2Settings())
    assert "pace_basis" not in plain.summary_header()
