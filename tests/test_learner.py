"""The IterativeLearner system alone (systems.learner): its periods, its state,
its samples of one trial, what it learns and plays, checked through its
Context.
"""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Integrator, Sine

from scilc_drake.core.errors import InputError
from scilc_drake.core.ilc import (
    DTypeLaw,
    LearningGrid,
    PeriodVaryingILC,
    PhaseAlignment,
    StretchCompress,
    ZeroFill,
)
from scilc_drake.systems.learner import IterativeLearner

LEARNER_GRID = LearningGrid(1.0, 10)  # s = 0, 0.1, ..., 1


def small_ilc(alignment=None, rates=(0.5,)):
    return PeriodVaryingILC(
        LEARNER_GRID, alignment or StretchCompress(), DTypeLaw(rates)
    )


def test_learner_refuses_a_phase_method_without_a_phase_signal_and_a_negative_period():
    with pytest.raises(InputError) as raised:
        IterativeLearner(small_ilc(PhaseAlignment()), 0.0)
    assert str(raised.value) == "the 'phase' method needs a phase_signal input"
    learner = IterativeLearner(small_ilc(PhaseAlignment()), 0.0, phase_signal_size=1)
    assert learner.GetInputPort("phase_signal").size() == 1
    with pytest.raises(InputError) as raised:
        IterativeLearner(small_ilc(), 0.0, sample_period_s=-0.01)
    assert str(raised.value) == "sample period must be >= 0, got -0.01"
    IterativeLearner(small_ilc(), 0.0, sample_period_s=0.0)  # per step: valid


def test_learner_knows_whether_its_phase_template_was_given():
    ilc = small_ilc(PhaseAlignment())
    template = LEARNER_GRID.points[:, None]
    given = IterativeLearner(ilc, 0.0, phase_signal_size=1, phase_template=template)
    assert given.phase_template_given is True
    assert IterativeLearner(ilc, 0.0, phase_signal_size=1).phase_template_given is False


def test_learner_periods_default_to_td_and_take_a_playback_period():
    learner = IterativeLearner(small_ilc(), 0.0)
    context = learner.CreateDefaultContext()
    assert learner.trial_period(context) == 1.0 == learner.playback_period(context)
    learner = IterativeLearner(small_ilc(), 0.0, initial_period_s=0.8)
    context = learner.CreateDefaultContext()
    assert learner.trial_period(context) == 0.8 == learner.playback_period(context)
    assert learner.GetOutputPort("trial_period").Eval(context)[0] == 0.8
    learner.set_trial_period(context, 1.2, 0.9)
    assert (learner.trial_period(context), learner.playback_period(context)) == (
        1.2,
        0.9,
    )
    assert learner.GetOutputPort("trial_period").Eval(context)[0] == 1.2
    learner.set_trial_period(context, 1.1)  # the playback period is T_i
    assert learner.playback_period(context) == 1.1


@pytest.mark.parametrize(
    "periods, shown",
    [
        ((0.0, None), "0.0"),
        ((-1.0, None), "-1.0"),
        ((np.inf, None), "inf"),
        ((np.nan, None), "nan"),
        ((1.0, 0.0), "0.0"),
        ((1.0, np.inf), "inf"),
    ],
)
def test_learner_refuses_a_period_that_is_not_positive(periods, shown):
    learner = IterativeLearner(small_ilc(), 0.0)
    context = learner.CreateDefaultContext()
    with pytest.raises(InputError) as raised:
        learner.set_trial_period(context, *periods)
    assert str(raised.value) == f"trial period must be positive, got {shown}"


def test_learner_state_round_trips_and_refuses_a_wrong_shape_or_non_finite_signal():
    ilc = small_ilc()
    learner = IterativeLearner(ilc, np.zeros((11, 2)))
    context = learner.CreateDefaultContext()
    state = ilc.initial_state(
        np.column_stack([LEARNER_GRID.points, -LEARNER_GRID.points])
    )
    learner.set_learning_state(context, state)
    np.testing.assert_array_equal(
        learner.learning_state(context).signal_history, state.signal_history
    )
    context.SetTime(0.5)  # s = 0.5 at T_i = Td
    np.testing.assert_allclose(
        learner.GetOutputPort("signal").Eval(context), [0.5, -0.5]
    )
    wrong = ilc.initial_state(np.zeros((11, 3)))
    with pytest.raises(InputError) as raised:
        learner.set_learning_state(context, wrong)
    assert str(raised.value) == (
        "learning state has shape (1, 11, 3), the learner (1, 11, 2)"
    )
    bad = ilc.initial_state(np.full((11, 2), np.nan))
    with pytest.raises(RuntimeError, match="the learned signal is not finite"):
        learner.set_learning_state(context, bad)


def test_learner_signal_with_derivatives_stacks_value_rate_and_acceleration():
    # u(s) = (s^2, s^3) on s = Td t / T_i (stretch), T_i = 0.8: ds/dt = 1.25
    points = LEARNER_GRID.points
    learner = IterativeLearner(small_ilc(), np.column_stack([points**2, points**3]))
    context = learner.CreateDefaultContext()
    learner.set_trial_period(context, 0.8)
    context.SetTime(0.4)  # s = 0.5
    r = 1.25
    np.testing.assert_allclose(
        learner.GetOutputPort("signal_with_derivatives").Eval(context),
        [0.25, 0.125, r * 1.0, r * 0.75, r**2 * 2.0, r**2 * 3.0],
        rtol=1e-9,
        atol=2e-3,  # the spline of s^3 on a 0.1 grid: its acceleration is near
    )
    # played at the playback period, not at T_i
    learner.set_trial_period(context, 2.0, 0.8)
    np.testing.assert_allclose(
        learner.GetOutputPort("signal").Eval(context), [0.25, 0.125], rtol=1e-9
    )
    np.testing.assert_allclose(
        learner.played_signal(context, [0.4]), [[0.25, 0.125]], rtol=1e-9
    )


def learner_trial(learner, period_s, value=2.0, playback_period_s=None):
    """The learner alone, its learning signal fixed at ``value``, for one trial."""
    simulator = Simulator(learner)
    context = simulator.get_mutable_context()
    learner.GetInputPort("learning_signal").FixValue(context, [value])
    learner.start_trial(context, period_s, playback_period_s)
    simulator.Initialize()
    simulator.AdvanceTo(period_s)
    return simulator, context


def test_learner_samples_every_period_from_zero_and_learns_from_the_trial():
    ilc = small_ilc(rates=(0.5,))
    learner = IterativeLearner(ilc, 1.0, sample_period_s=0.25)
    simulator, context = learner_trial(learner, 1.0, value=2.0)
    times, values = learner.trial_samples(context)
    assert times[0] == 0.0
    np.testing.assert_allclose(np.diff(times), 0.25)
    assert times[-1] >= 0.75 - 1e-12
    np.testing.assert_array_equal(values, 2.0)
    assert values.shape == (times.size, 1)
    learner.ExecuteForcedEvents(context, publish=False)
    # a constant error e = 2 has e' = 0: the D-type term is 0 and the P... the
    # law is the core's; the learner gives it the samples, the end one at T_i
    state = learner.learning_state(context)
    expected = ilc.update(
        ilc.initial_state(1.0), np.arange(5) * 0.25, np.full((5, 1), 2.0), 1.0
    )
    np.testing.assert_allclose(state.next_signal, expected.next_signal, atol=1e-12)
    assert state.iteration == 1
    assert learner.trial_samples(context)[0].size == 0  # cleared


def test_learner_refuses_to_learn_at_another_time_than_the_trial_period():
    learner = IterativeLearner(small_ilc(), 1.0, sample_period_s=0.25)
    simulator, context = learner_trial(learner, 1.0)
    learner.set_trial_period(context, 1.0 + 2e-6)  # off by 2e-6 T
    with pytest.raises(RuntimeError) as raised:
        learner.ExecuteForcedEvents(context, publish=False)
    assert str(raised.value) == (
        "learning at t = 1.0 s but the trial period is 1.000002 s"
    )
    learner = IterativeLearner(small_ilc(), 1.0, sample_period_s=0.25)
    simulator, context = learner_trial(learner, 1.0)
    learner.set_trial_period(context, 1.0 + 5e-7)  # within 1e-6 T: learns
    learner.ExecuteForcedEvents(context, publish=False)
    assert learner.learning_state(context).iteration == 1


def test_learner_start_trial_clears_the_log():
    learner = IterativeLearner(small_ilc(), 1.0, sample_period_s=0.25)
    simulator, context = learner_trial(learner, 1.0)
    assert learner.trial_samples(context)[0].size > 0
    learner.start_trial(context, 0.9, 0.7)
    assert learner.trial_samples(context)[0].size == 0
    assert (learner.trial_period(context), learner.playback_period(context)) == (
        0.9,
        0.7,
    )


def test_learner_with_the_online_phase_plays_at_the_estimate_an_s_grid_only():
    # u(s) = s^2 on an s-grid: at the phase input [sigma, dsigma/dt] it plays
    # [sigma^2, 2 sigma rate, 2 rate^2]; zero-fill's grid is time: it plays by time
    grid = LearningGrid(10.0, 100)
    initial = np.column_stack([grid.points**2])
    ilc = PeriodVaryingILC(grid, StretchCompress(), DTypeLaw((1.0,)))
    learner = IterativeLearner(ilc, initial, sample_period_s=0.5, online_phase=True)
    assert learner.GetInputPort("phase").size() == 2
    simulator = Simulator(learner)
    context = simulator.get_mutable_context()
    learner.GetInputPort("learning_signal").FixValue(context, [0.0])
    learner.GetInputPort("phase").FixValue(context, [5.0, 0.8])
    learner.start_trial(context, 8.0)
    context.SetTime(1.0)  # the time does not matter: the phase does
    np.testing.assert_allclose(
        learner.GetOutputPort("signal_with_derivatives").Eval(context),
        [25.0, 8.0, 1.28],
        rtol=1e-9,
    )
    context.SetTime(0.0)
    simulator.Initialize()
    simulator.AdvanceTo(1.0)  # samples the phase 5 at t = 0, 0.5, 1
    np.testing.assert_allclose(learner.played_signal(context, [0.2, 0.7]), [[25.0]] * 2)
    zero_fill = PeriodVaryingILC(grid, ZeroFill(), DTypeLaw((1.0,)))
    learner = IterativeLearner(zero_fill, initial, online_phase=True)
    context = learner.CreateDefaultContext()
    learner.GetInputPort("phase").FixValue(context, [5.0, 0.8])
    learner.set_trial_period(context, 8.0)
    context.SetTime(3.0)  # zero-fill: s = t
    np.testing.assert_allclose(
        learner.GetOutputPort("signal").Eval(context), [9.0], rtol=1e-9
    )


def _learner_with_sine(alignment, period_s):
    grid = LearningGrid(10.0, 1000)
    ilc = PeriodVaryingILC(grid, alignment, DTypeLaw((0.2, 0.18, 0.16, 0.14, 0.12)))
    builder = DiagramBuilder()
    learner = builder.AddNamedSystem("learner", IterativeLearner(ilc, 0.3))
    sine = builder.AddSystem(Sine(amplitude=0.7, frequency=1.3, phase=0.2, size=1))
    builder.Connect(sine.get_output_port(0), learner.GetInputPort("learning_signal"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    learner_context = learner.GetMyMutableContextFromRoot(context)
    learner.set_trial_period(learner_context, period_s)
    simulator.Initialize()
    simulator.AdvanceTo(period_s)
    return ilc, learner, learner_context


@pytest.mark.parametrize("alignment", [StretchCompress(), ZeroFill()])
@pytest.mark.parametrize("period_s", [9.37, 10.6])
def test_learner_update_equals_the_core_on_the_same_samples(alignment, period_s):
    ilc, learner, learner_context = _learner_with_sine(alignment, period_s)
    times, values = learner.trial_samples(learner_context)
    # Samples every 10 ms from t = 0, of the sine it was fed.
    np.testing.assert_allclose(times, np.arange(times.size) * 0.01, atol=1e-9)
    np.testing.assert_allclose(
        values[:, 0], 0.7 * np.sin(1.3 * times + 0.2), atol=1e-12
    )
    before = learner.learning_state(learner_context)
    if times[-1] < period_s - 1e-9:  # the forced update adds the end sample
        times = np.append(times, period_s)
        values = np.vstack([values, [[0.7 * np.sin(1.3 * period_s + 0.2)]]])
    expected = ilc.update(before, times, values, period_s)
    learner.ExecuteForcedEvents(learner_context, publish=False)
    after = learner.learning_state(learner_context)
    np.testing.assert_allclose(
        after.signal_history, expected.signal_history, atol=1e-12
    )
    np.testing.assert_allclose(after.term_history, expected.term_history, atol=1e-12)
    assert after.iteration == 1
    assert learner.trial_samples(learner_context)[0].size == 0


def test_learner_plays_the_signal_at_the_trial_pace():
    grid = LearningGrid(10.0, 100)
    ilc = PeriodVaryingILC(grid, StretchCompress(), DTypeLaw((1.0,)))
    initial = np.column_stack([grid.points**2])  # u(s) = s^2
    learner = IterativeLearner(ilc, initial)
    context = learner.CreateDefaultContext()
    learner.set_trial_period(context, 8.0)
    context.SetTime(4.0)  # s = 5
    assert learner.GetOutputPort("signal").Eval(context)[0] == pytest.approx(25.0)
    # u = 25, du/dt = (Td/Ti) 2 s = 12.5; d2u/dt2 = (Td/Ti)^2 2 = 3.125
    np.testing.assert_allclose(
        learner.GetOutputPort("signal_with_derivatives").Eval(context),
        [25.0, 12.5, 3.125],
        rtol=1e-9,
    )
    assert learner.GetOutputPort("trial_period").Eval(context)[0] == 8.0


@pytest.mark.parametrize("trajectory_playback", [False, True])
def test_a_known_phase_map_is_played_and_learned_with(trajectory_playback):
    # u(s) = s^2 played at a known warp s(t): u = s^2, du/dt = 2 s r,
    # d2u/dt2 = 2 r^2 + 2 s dr/dt (the chain rule, r = ds/dt)
    from scilc_drake.core.ilc import TimeWarp

    grid = LearningGrid(10.0, 100)
    ilc = PeriodVaryingILC(grid, StretchCompress(), DTypeLaw((0.5, 0.3)))
    learner = IterativeLearner(
        ilc,
        np.column_stack([grid.points**2]),
        warp_harmonics=3,
        trajectory_playback=trajectory_playback,
    )
    context = learner.CreateDefaultContext()
    warp = TimeWarp(10.0, 8.0, (0.2, -0.1))
    learner.start_trial(context, 8.0, warp=warp)
    assert learner.known_warp(context) == TimeWarp(10.0, 8.0, (0.2, -0.1, 0.0))
    times = np.array([0.0, 0.7, 2.9, 4.0, 6.31, 8.0])
    s, r = warp.phase(times), warp.rate(times)
    np.testing.assert_allclose(learner.played_signal(context, times)[:, 0], s**2)
    if trajectory_playback:  # the TrajectorySource's cubic in t
        played = learner.playback_trajectory(context)
        values = np.array([played.value(t)[0, 0] for t in times])
        slopes = np.array([played.EvalDerivative(t, 1)[0, 0] for t in times])
        np.testing.assert_allclose(values, s**2, atol=1e-6)
        np.testing.assert_allclose(slopes, 2 * s * r, atol=1e-3)
    else:
        for time_s, s_t, r_t in zip(times, s, r, strict=True):
            context.SetTime(time_s)
            # dr/dt of s = Td g(t / Ti), g' = 1 + sum b_k cos(k pi x), by hand
            x = time_s / 8.0
            rate_rate = (10.0 / 64.0) * (
                -0.2 * np.pi * np.sin(np.pi * x) + 0.2 * np.pi * np.sin(2 * np.pi * x)
            )
            expected = [s_t**2, 2 * s_t * r_t, 2 * r_t**2 + 2 * s_t * rate_rate]
            np.testing.assert_allclose(
                learner.GetOutputPort("signal_with_derivatives").Eval(context),
                expected,
                rtol=1e-9,
                atol=1e-9,
            )
    # the update learns with the map: the core's update given the warp
    trial_times = np.linspace(0.0, 8.0, 801)
    error = np.sin(warp.phase(trial_times))
    before = learner.learning_state(context)
    learner.record_trial(context, trial_times, error)  # as the trial loop does
    context.SetTime(8.0)
    learner.ExecuteForcedEvents(context, publish=False)
    expected_state = ilc.update(before, trial_times, error, warp, played=None)
    np.testing.assert_allclose(
        learner.learning_state(context).signal_history,
        expected_state.signal_history,
        atol=1e-12,
    )
    stretched = ilc.update(before, trial_times, error, 8.0)
    assert np.abs(stretched.next_signal - expected_state.next_signal).max() > 1e-3
    # what it refuses: a map longer than it takes, of another trial, or none
    with pytest.raises(InputError, match="takes at most 3"):
        learner.start_trial(context, 8.0, warp=TimeWarp(10.0, 8.0, (0.1,) * 4))
    with pytest.raises(InputError, match="lasts 9.0 s, the trial 8.0 s"):
        learner.start_trial(context, 8.0, warp=TimeWarp(10.0, 9.0, (0.1,)))
    plain = IterativeLearner(ilc, 0.0)
    with pytest.raises(InputError, match="built without warp_harmonics"):
        plain.start_trial(plain.CreateDefaultContext(), 8.0, warp=warp)


def test_a_restarted_trial_starts_a_new_sample_log():
    # Simulating again from t = 0 without learning from the first trial must not
    # mix the two trials' samples: the second log holds the second trial only.
    grid = LearningGrid(10.0, 100)
    ilc = PeriodVaryingILC(grid, StretchCompress(), DTypeLaw((1.0,)))
    builder = DiagramBuilder()
    learner = builder.AddSystem(IterativeLearner(ilc, 0.0, sample_period_s=0.0))
    sine = builder.AddSystem(Sine(amplitude=1.0, frequency=2.0, phase=0.0, size=1))
    integral = builder.AddSystem(Integrator(1))  # continuous state: real steps
    builder.Connect(sine.get_output_port(0), integral.get_input_port())
    builder.Connect(integral.get_output_port(), learner.GetInputPort("learning_signal"))
    simulator = Simulator(builder.Build())
    simulator.get_mutable_integrator().set_maximum_step_size(0.1)
    context = simulator.get_mutable_context()
    learner_context = learner.GetMyContextFromRoot(context)
    logs = []
    for end_s in (3.0, 2.0):
        context.SetTime(0.0)
        integral.GetMyMutableContextFromRoot(context).SetContinuousState([0.0])
        simulator.Initialize()
        simulator.AdvanceTo(end_s)
        logs.append(learner.trial_samples(learner_context))
    times, values = logs[1]
    assert times[0] == 0.0 and times[-1] == pytest.approx(2.0)
    assert np.all(np.diff(times) > 0)
    assert times.size > 10 and logs[0][0][-1] == pytest.approx(3.0)
    np.testing.assert_allclose(values[:, 0], (1 - np.cos(2.0 * times)) / 2, atol=1e-6)


def test_played_signal_is_what_the_signal_port_plays():
    # The trial loop records X_r / u_i with played_signal instead of a logger:
    # it must equal the port at every time, inside and past the grid's end.
    grid = LearningGrid(10.0, 100)
    for alignment in (StretchCompress(), ZeroFill()):
        ilc = PeriodVaryingILC(grid, alignment, DTypeLaw((1.0,)))
        learned = np.column_stack([np.sin(grid.points), np.cos(0.3 * grid.points)])
        learner = IterativeLearner(ilc, learned)
        context = learner.CreateDefaultContext()
        learner.start_trial(context, 11.5)
        times = np.array([0.0, 0.013, 3.37, 9.999, 10.0, 11.2, 11.5])
        played = learner.played_signal(context, times)
        for time_s, expected in zip(times, played, strict=True):
            context.SetTime(time_s)
            np.testing.assert_allclose(
                learner.GetOutputPort("signal").Eval(context), expected, atol=1e-12
            )
        assert np.ptp(played[:, 0]) > 0.5  # a signal that varies
