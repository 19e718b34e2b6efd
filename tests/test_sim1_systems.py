"""Simulation I's Drake systems, one at a time, against independent values."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from scipy.integrate import solve_ivp
from scipy.interpolate import CubicSpline

from scilc_drake.core.ilc import (
    DTypeLaw,
    LearningGrid,
    PeriodVaryingILC,
    StretchCompress,
)
from scilc_drake.experiments.scenario_fields import with_fields
from scilc_drake.experiments.sim1 import Sim1Settings, run_sim1, sim1_desired_output
from scilc_drake.systems.learner import IterativeLearner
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


def _independent_sim1(settings, periods):
    """Simulation I's trial loop with SciPy's integrator and the core's law only."""
    ilc = settings.make_ilc()
    grid = ilc.grid
    state = ilc.initial_state(0.0)
    errors = []
    for period_s in periods:
        # the next signal played through its not-a-knot cubic spline at
        # s = (Td / Ti) t, eq. (19), held at the grid's ends; one spline a trial
        spline = CubicSpline(grid.points, state.next_signal[:, 0], bc_type="not-a-knot")

        def input_at(t, spline=spline, period_s=period_s):
            s = min(
                max(grid.desired_period_s * t / period_s, 0.0), grid.desired_period_s
            )
            return float(spline(s))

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
