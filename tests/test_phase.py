"""The phase a trial followed: DTW after the trial, the online estimate during it."""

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
from tests.helpers import circle, online_bound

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
