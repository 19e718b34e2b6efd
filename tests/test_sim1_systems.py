"""Simulation I's Drake systems, one at a time, against independent values."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Integrator, Sine
from scipy.integrate import solve_ivp

from scilc_drake.core.errors import InputError
from scilc_drake.core.ilc import (
    DTypeLaw,
    LearningGrid,
    PeriodVaryingILC,
    StretchCompress,
    Variation,
    ZeroFill,
)
from scilc_drake.experiments.scenarios import with_fields
from scilc_drake.experiments.sim1 import Sim1Settings, run_sim1, sim1_desired_output
from scilc_drake.systems.learner import IterativeLearner
from scilc_drake.systems.paced_signal import PacedSignal
from scilc_drake.systems.scalar_plant import ScalarNonlinearPlant


@pytest.mark.parametrize("x, u", [(0.0, 0.0), (0.7, -0.3), (-2.0, 1.5)])
def test_plant_derivatives_match_eq15(x, u):
    plant = ScalarNonlinearPlant()
    context = plant.CreateDefaultContext()
    context.SetContinuousState([x])
    plant.GetInputPort("input").FixValue(context, [u])
    derivative = plant.EvalTimeDerivatives(context).CopyToVector()[0]
    assert derivative == pytest.approx(0.5 * np.sin(x) + 0.8 * np.cos(x) + 12 * u)
    output = plant.GetOutputPort("output").Eval(context)[0]
    assert output == pytest.approx(0.05 * x)


def test_plant_default_state_is_x0():
    context = ScalarNonlinearPlant(initial_state=0.25).CreateDefaultContext()
    assert context.get_continuous_state_vector()[0] == 0.25


@pytest.mark.parametrize("variation, expected", [("speed", 5.0), ("truncation", 4.0)])
def test_paced_signal_plays_the_task_at_the_trial_pace(variation, expected):
    system = PacedSignal(lambda t: np.array([t]), 1, 10.0, Variation.parse(variation))
    context = system.CreateDefaultContext()
    system.GetInputPort("trial_period").FixValue(context, [8.0])
    context.SetTime(4.0)
    assert system.GetOutputPort("desired").Eval(context)[0] == pytest.approx(expected)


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


def _independent_sim1(settings, periods):
    """Simulation I's trial loop with SciPy's integrator and the core's law only."""
    ilc = settings.make_ilc()
    state = ilc.initial_state(0.0)
    errors = []
    for period_s in periods:

        def input_at(t, state=state, period_s=period_s):
            return ilc.signal_at(state, t, period_s)[0]

        def dynamics(t, x, input_at=input_at):
            return 0.5 * np.sin(x) + 0.8 * np.cos(x) + 12 * input_at(t)

        times = np.arange(0.0, period_s, settings.ilc.grid_step_s)
        times = np.append(times, period_s)
        solution = solve_ivp(
            dynamics, (0, period_s), [0.0], t_eval=times, rtol=1e-10, atol=1e-12,
            max_step=0.005,
        )  # fmt: skip
        output = 0.05 * solution.y[0]
        desired = sim1_desired_output(times * 10.0 / period_s)  # speed variation
        error = desired - output
        errors.append(np.max(np.abs(error)))
        state = ilc.update(state, times, error, period_s)
    return np.array(errors)


def test_short_sim1_run_learns_and_matches_an_independent_integration():
    settings = with_fields(
        Sim1Settings(), method="stretch", variation="speed", iterations=6, seed=1
    )
    summary, trajectories = run_sim1(settings)
    drake_errors = np.array([r["max_error"] for r in summary["iterations"]])
    reference = _independent_sim1(settings, trajectories["periods"])
    np.testing.assert_allclose(drake_errors, reference, rtol=2e-3)
    # The error falls: iteration 6 is well below iteration 1.
    assert drake_errors[-1] < 0.5 * drake_errors[0]
    assert np.all(np.diff(drake_errors[1:]) < 0)


def test_a_trial_does_not_depend_on_the_trials_before_it():
    # One Simulator reused: a trial run after another (the learner put back to its
    # first state) gives the same samples as the first. This is what makes a
    # resumed run equal an unbroken one; it broke once when a re-applied
    # integrator config carried the last trial's end time as its start time.
    from scilc_drake.experiments.experiment import run_trials
    from scilc_drake.experiments.sim1 import build_sim1_diagram

    settings = Sim1Settings()
    parts = build_sim1_diagram(settings)
    simulator = Simulator(parts.diagram)
    simulator.get_mutable_integrator().set_target_accuracy(1e-5)
    learner_context = parts.learner_context  # its own: not in the diagram
    first_learned = parts.learner.learning_state(learner_context)

    def reset(context):
        parts.plant.GetMyMutableContextFromRoot(context).SetContinuousState([0.0])

    logs = []
    for _ in range(2):
        parts.learner.set_learning_state(learner_context, first_learned)
        (trial,) = run_trials(
            parts.diagram,
            simulator,
            parts.learner,
            parts.loggers,
            [9.3],
            reset,
            learning_samples=parts.learning_samples,
            learner_context=learner_context,
        )
        logs.append(trial)
    np.testing.assert_array_equal(logs[0].times("output"), logs[1].times("output"))
    np.testing.assert_array_equal(logs[0].values("output"), logs[1].values("output"))
    assert logs[0].times("output")[-1] == pytest.approx(9.3)


def test_a_pace_basis_at_the_online_phase_plays_within_the_rates_it_learned():
    # the played phase's rate jumps where it catches up with an update of the
    # estimate; the basis is played at it kept within [min, max] of the
    # window's rates (here 0.9-1.1), not extrapolated to 3 or 0.5
    import dataclasses

    from scilc_drake.core.ilc import pace_basis

    grid = LearningGrid(10.0, 100)
    ilc = PeriodVaryingILC(
        grid, StretchCompress(), DTypeLaw((0.5, 0.3)), pace=pace_basis("rate")
    )
    learner = IterativeLearner(ilc, 0.0, online_phase=True)
    context = learner.CreateDefaultContext()
    state = ilc.initial_state(0.0)
    thetas = np.zeros_like(state.pace_history)
    thetas[:, 0, :, 0] = grid.points  # theta_0(s) = s
    thetas[:, 1] = 1.0  # theta_1 = 1
    design = state.pace_design.copy()
    design[0, :, 1], design[1, :, 1] = 0.1, -0.1  # rates 1.1 and 0.9
    learner.set_learning_state(
        context,
        dataclasses.replace(
            state, pace_history=thetas, pace_design=design, signal_history=thetas[:, 0]
        ),  # fmt: skip
    )
    port = learner.GetInputPort("phase")
    for rate, expected in ((3.0, 5.1), (0.5, 4.9), (1.05, 5.05)):
        port.FixValue(context, [5.0, rate])
        assert learner.GetOutputPort("signal").Eval(context)[0] == pytest.approx(
            expected
        ), rate


def test_scalar_plant_is_eq15_with_its_own_coefficients_and_x0():
    a, b, B, C, x0 = 0.3, -1.1, 4.0, 2.5, 0.4
    plant = ScalarNonlinearPlant(a, b, B, C, x0)
    assert (plant.sin_coefficient, plant.cos_coefficient) == (a, b)
    assert (plant.input_gain, plant.output_gain, plant.initial_state) == (B, C, x0)
    context = plant.CreateDefaultContext()
    assert context.get_continuous_state_vector().CopyToVector().tolist() == [x0]
    plant.GetInputPort("input").FixValue(context, [0.7])
    assert plant.EvalTimeDerivatives(context).CopyToVector()[0] == pytest.approx(
        a * math.sin(x0) + b * math.cos(x0) + B * 0.7, rel=1e-15
    )
    assert plant.GetOutputPort("output").Eval(context)[0] == pytest.approx(C * x0)
    assert plant.GetOutputPort("state").Eval(context)[0] == x0
    x = np.array([0.0, 1.0, -2.0])
    np.testing.assert_allclose(plant.drift(x), a * np.sin(x) + b * np.cos(x))


def test_scalar_plant_defaults_are_the_papers():
    plant = ScalarNonlinearPlant()
    assert (plant.sin_coefficient, plant.cos_coefficient) == (0.5, 0.8)
    assert (plant.input_gain, plant.output_gain, plant.initial_state) == (
        12.0,
        0.05,
        0.0,
    )
    assert all(
        isinstance(v, float)
        for v in (
            plant.sin_coefficient,
            plant.cos_coefficient,
            plant.input_gain,
            plant.output_gain,
            plant.initial_state,
        )
    )
    context = plant.CreateDefaultContext()
    context.SetContinuousState([1.0])  # the output follows the state (its ticket)
    assert plant.GetOutputPort("output").Eval(context)[0] == pytest.approx(0.05)
    context.SetContinuousState([2.0])
    assert plant.GetOutputPort("output").Eval(context)[0] == pytest.approx(0.1)
