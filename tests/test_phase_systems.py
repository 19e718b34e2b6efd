"""The phase method and the online phase estimate in the Drake diagrams."""

from __future__ import annotations

import json

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from scilc_drake.core.ilc import (
    LearningGrid,
    OnlinePhaseEstimator,
    TimeWarp,
    Variation,
    warp_coefficients,
)
from scilc_drake.experiments.scenario_fields import with_fields
from scilc_drake.experiments.scenarios import Sim1Settings, Sim2Settings
from scilc_drake.experiments.sim1 import run_sim1
from scilc_drake.experiments.sim2 import run_sim2
from scilc_drake.systems.arm import (
    ArmKinematics,
)
from scilc_drake.systems.paced_signal import PacedSignal
from scilc_drake.systems.phase_estimator import HumanTargetEstimate, PhaseEstimator
from tests.helpers import (
    circle,
    hand_position,
    make_plant,
    online_bound,
    run_cli,
    scenario_file,
)

GRID = LearningGrid(10.0, 1000)


def max_errors(summary):
    return [record["max_error"] for record in summary["iterations"]]


def test_phase_gives_stretchs_numbers_under_a_uniform_pace():
    """Simulation I (template y_d): DTW finds the diagonal, so every number is
    stretch's, to the last bit."""
    stretch, _ = run_sim1(Sim1Settings(iterations=4))
    phase, _ = run_sim1(with_fields(Sim1Settings(), iterations=4, method="phase"))
    assert max_errors(phase) == max_errors(stretch)
    assert all(r["phase_error_s"] < 1e-12 for r in phase["iterations"])


def test_the_phase_estimator_system_tracks_a_known_warp():
    """PhaseEstimator in a diagram, measuring a circle played at a known warp."""
    period_s, size = 10.7, 0.3
    coefficients = warp_coefficients(size, 3, 0, 5)
    builder = DiagramBuilder()
    source = builder.AddSystem(
        PacedSignal(lambda s: circle(s)[0], 2, 10.0, Variation.WARP, 3)
    )
    period = builder.AddSystem(ConstantVectorSource([period_s]))
    estimator = builder.AddSystem(PhaseEstimator(GRID, 2, update_period_s=0.01))
    builder.Connect(period.get_output_port(), source.GetInputPort("trial_period"))
    builder.Connect(
        source.GetOutputPort("desired"), estimator.GetInputPort("measurement")
    )
    logger = LogVectorOutput(estimator.GetOutputPort("phase"), builder, 0.01)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    source.set_warp(source.GetMyMutableContextFromRoot(context), coefficients)
    estimator.start_trial(
        estimator.GetMyMutableContextFromRoot(context), 10.0, circle(GRID.points)
    )
    simulator.AdvanceTo(period_s)
    log = logger.FindLog(context)
    times, phase = log.sample_times(), log.data()[0]
    truth = TimeWarp(10.0, period_s, coefficients).phase(times)
    bound = online_bound(
        size, 3, period_s, OnlinePhaseEstimator(GRID, circle(GRID.points)), 0.005
    )
    assert np.abs(phase - truth)[times >= 1.0].max() < bound
    assert np.all(np.diff(phase) >= -1e-12)


def test_without_a_template_the_phase_runs_at_the_nominal_rate():
    builder = DiagramBuilder()
    source = builder.AddSystem(ConstantVectorSource([0.0, 0.0]))
    estimator = builder.AddSystem(PhaseEstimator(GRID, 2, update_period_s=0.02))
    builder.Connect(source.get_output_port(), estimator.GetInputPort("measurement"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    estimator_context = estimator.GetMyMutableContextFromRoot(context)
    estimator.start_trial(estimator_context, 8.0)  # Td / T = 1.25
    simulator.AdvanceTo(4.03)
    phase, rate = estimator.GetOutputPort("phase").Eval(estimator_context)
    assert phase == pytest.approx(1.25 * 4.03, rel=1e-12)
    assert rate == 1.25
    simulator.AdvanceTo(8.5)  # past Td: held
    phase, rate = estimator.GetOutputPort("phase").Eval(estimator_context)
    assert (phase, rate) == (10.0, 0.0)


def tail(summary, count=5):
    errors = np.array(max_errors(summary))
    return float(np.median(errors[-count:]) / errors[0])


def test_phase_with_the_online_estimate_copes_with_a_warp_stretch_does_not():
    """Simulation II, warp 0.3: stretch (the human's pace known, uniform) stays
    far from the human's path; the phase method with the online phase converges
    (the impedance model makes e' independent of the pace, so one X_r(s) serves
    every warp once it is played at the human's phase)."""
    # measured at 11 iterations: the tails are 0.44 and 0.032 (0.006 at 14)
    common = dict(iterations=11, variation="warp", warp_size=0.3)
    stretch, _ = run_sim2(with_fields(Sim2Settings(), **common))
    coping, _ = run_sim2(
        with_fields(Sim2Settings(), **common, method="phase", period_knowledge="online")
    )
    assert tail(stretch) > 0.15
    assert tail(coping) < 0.05
    later = coping["iterations"][1:]  # the first gives the template
    assert max(r["online_phase_error_s"] for r in later) < 0.05
    assert max(r["phase_error_s"] for r in later) < 0.05


def test_a_phase_run_resumes_to_the_unbroken_numbers(tmp_path, capsys):
    """The template (from the first trial) is saved and read back with the state."""
    text = (
        "ilc: {method: phase}\nperiods: {variation: warp, warp_size: 0.3}\n"
        "period_knowledge: {kind: online}\n"
    )
    path = scenario_file(tmp_path, "sim2", text)
    short, whole = tmp_path / "short", tmp_path / "whole"
    base = ["sim2", "--scenario", path, "--quiet"]
    assert run_cli([*base, "--iterations", "2", "--out", short], capsys)[0] == 0
    resumed = ["sim2", "--resume", short, "--iterations", "3", "--quiet"]
    assert run_cli(resumed, capsys)[0] == 0
    assert run_cli([*base, "--iterations", "3", "--out", whole], capsys)[0] == 0
    a = json.loads((short / "summary.json").read_text())["iterations"]
    b = json.loads((whole / "summary.json").read_text())["iterations"]
    assert a == b


PHASE_GRID = LearningGrid(10.0, 1000)


def phase_now(estimator, context, time_s):
    context.SetTime(time_s)
    return estimator.GetOutputPort("phase").Eval(context).copy()


def test_phase_estimator_updates_every_period_from_one_period_on():
    estimator = PhaseEstimator(PHASE_GRID, 1, update_period_s=0.02)
    timing = estimator.GetUniquePeriodicDiscreteUpdateAttribute()
    assert (timing.period_sec(), timing.offset_sec()) == (0.02, 0.02)
    assert estimator.update_period_s == 0.02
    default = PhaseEstimator(PHASE_GRID, 1)
    assert default.update_period_s == OnlinePhaseEstimator.update_period_s == 0.01
    timing = default.GetUniquePeriodicDiscreteUpdateAttribute()
    assert (timing.period_sec(), timing.offset_sec()) == (0.01, 0.01)
    assert estimator.GetInputPort("measurement").size() == 1
    assert PhaseEstimator(PHASE_GRID, 3).GetInputPort("measurement").size() == 3


def test_phase_estimator_without_a_template_runs_at_the_nominal_rate_to_td():
    estimator = PhaseEstimator(PHASE_GRID, 1, update_period_s=0.5)
    context = estimator.CreateDefaultContext()
    estimator.GetInputPort("measurement").FixValue(context, [0.0])
    estimator.start_trial(context, nominal_period_s=8.0)
    rate = 10.0 / 8.0
    np.testing.assert_array_equal(
        context.get_discrete_state(0).value(), [0.0, rate, rate, 0.0, 0.0, rate]
    )
    # linear between updates: sigma = rate t
    np.testing.assert_allclose(phase_now(estimator, context, 0.3), [0.3 * rate, rate])
    # an update at t = 4: sigma = 0 + rate dt (state), played = rate t
    context.SetTime(4.0)
    update = estimator.EvalUniquePeriodicDiscreteUpdate(context).value()
    np.testing.assert_allclose(update, [0.5 * rate, rate, rate, 4.0, 5.0, rate])
    # past Td: held at Td, rate 0 (the played phase reaches Td at t = 8)
    np.testing.assert_allclose(phase_now(estimator, context, 8.0), [10.0, 0.0])
    np.testing.assert_allclose(phase_now(estimator, context, 9.0), [10.0, 0.0])
    context.SetDiscreteState(0, [9.9, rate, rate, 8.0, 10.0, rate])
    context.SetTime(8.5)
    update = estimator.EvalUniquePeriodicDiscreteUpdate(context).value()
    # sigma capped at Td; the played phase is Td: its rate is 0
    np.testing.assert_allclose(update, [10.0, rate, rate, 8.5, 10.0, 0.0])
    context.SetDiscreteState(0, [2.0, rate, rate, 1.0, 9.0, 1.5])
    context.SetTime(1.4)  # played = 9 + 1.5 * 0.4 = 9.6 < Td
    np.testing.assert_allclose(phase_now(estimator, context, 1.4), [9.6, 1.5])
    update = estimator.EvalUniquePeriodicDiscreteUpdate(context).value()
    np.testing.assert_allclose(update, [2.0 + 0.5 * rate, rate, rate, 1.4, 9.6, rate])


def test_phase_estimator_with_a_template_steps_the_core_estimator():
    template = np.column_stack([np.sin(0.3 * PHASE_GRID.points), PHASE_GRID.points])
    options = dict(update_period_s=0.01, alpha=0.4)
    estimator = PhaseEstimator(PHASE_GRID, 2, **options)
    context = estimator.CreateDefaultContext()
    estimator.start_trial(context, 9.0, template)
    core = OnlinePhaseEstimator(PHASE_GRID, template, **options)
    measurement = np.array([np.sin(0.3 * 2.04), 2.04])
    estimator.GetInputPort("measurement").FixValue(context, measurement)
    state = (2.0, 1.1, 10.0 / 9.0)
    context.SetDiscreteState(0, [*state, 1.99, 1.98, 1.2])
    context.SetTime(2.0)
    played = 1.98 + 1.2 * 0.01
    expected_state = core.step(state, measurement)
    expected_rate = core.played_rate(expected_state, played)
    update = estimator.EvalUniquePeriodicDiscreteUpdate(context).value()
    np.testing.assert_allclose(
        update, [*expected_state, 2.0, played, expected_rate], rtol=1e-12
    )
    assert expected_state != state  # the measurement moved it
    # a new trial without a template forgets the estimator
    estimator.start_trial(context, 9.0)
    update = estimator.EvalUniquePeriodicDiscreteUpdate(context).value()
    rate = 10.0 / 9.0
    np.testing.assert_allclose(update, [0.01 * rate, rate, rate, 2.0, 2.0 * rate, rate])


def test_human_target_estimate_is_the_position_plus_the_compliance_times_the_force():
    _, plant, end_effector = make_plant()
    kinematics = ArmKinematics(plant, end_effector)
    stiffness = np.array([[0.3, 0.05], [0.05, 0.2]])
    system = HumanTargetEstimate(kinematics, stiffness)
    context = system.CreateDefaultContext()
    q, v = np.array([0.3, 0.5]), np.array([0.1, -0.2])
    force = np.array([0.7, -0.4])
    system.GetInputPort("estimated_state").FixValue(context, np.concatenate([q, v]))
    system.GetInputPort("interaction_force").FixValue(context, force)
    np.testing.assert_allclose(
        system.GetOutputPort("human_target").Eval(context),
        hand_position(q) + np.linalg.solve(stiffness, force),
        atol=1e-12,
    )
