"""Kills the meaningful surviving mutants of scilc_drake/systems/.

Each test evaluates a LeafSystem through its Context (fast), against values
derived independently (closed forms, NumPy, Drake's MultibodyPlant).
``make mutation PACKAGE=systems`` runs this file with the systems' tests.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from scilc_drake.core.errors import InputError
from scilc_drake.core.ilc import (
    DTypeLaw,
    LearningGrid,
    OnlinePhaseEstimator,
    PeriodVaryingILC,
    PhaseAlignment,
    StretchCompress,
    Variation,
    ZeroFill,
)
from scilc_drake.core.task_space import TaskSpace
from scilc_drake.core.trajectories import EllipseTrajectory
from scilc_drake.systems import force_sensor as force_sensor_module
from scilc_drake.systems.arm import (
    MAX_CONDITION,
    PLANE_SLICE,
    ArmKinematics,
    plane_to_world,
)
from scilc_drake.systems.force_sensor import ForceSensor
from scilc_drake.systems.human import HumanPartner
from scilc_drake.systems.impedance import (
    ImpedanceController,
    SingularConfigurationError,
    _task_acceleration_3d,
    solve_2x2,
)
from scilc_drake.systems.learner import IterativeLearner
from scilc_drake.systems.paced_signal import PacedSignal
from scilc_drake.systems.phase_estimator import HumanTargetEstimate, PhaseEstimator
from scilc_drake.systems.robot import RobotSpec
from scilc_drake.systems.scalar_plant import ScalarNonlinearPlant
from tests.helpers import (
    THREE_LINK_URDF,
    Kh,
    hand_jacobian,
    hand_position,
    load,
    make_plant,
)

# ---------------------------------------------------------------- the force sensor

STD = np.array([0.3, 0.1])
BIAS = np.array([0.4, -0.25])


def sample_now(sensor, context, force, time_s):
    """The periodic sample the sensor takes at ``time_s`` (its discrete update)."""
    sensor.GetInputPort("interaction_force").FixValue(context, force)
    context.SetTime(time_s)
    return sensor.EvalUniquePeriodicDiscreteUpdate(context).get_vector().CopyToVector()


def test_sensor_noise_is_the_seeded_streams_draws_times_the_std():
    # The documented stream: default_rng([0x5345, seed, iteration]), standard
    # normals scaled per axis; ceil(T rate) + 2 rows (one per sample time from
    # t = 0 to t = T, and one spare). Fixing the stream fixes the studies' numbers.
    assert force_sensor_module.SENSOR_STREAM == 0x5345
    sensor = ForceSensor(2, STD, BIAS, 100.0)
    context = sensor.CreateDefaultContext()
    sensor.start_trial(context, seed=7, iteration=3, period_s=0.255)
    rows = math.ceil(0.255 * 100.0) + 2  # 26 + 2
    draws = np.random.default_rng([0x5345, 7, 3]).normal(size=(rows, 2))
    np.testing.assert_array_equal(sensor.noise(context), draws * STD)


def test_sensor_samples_force_plus_bias_plus_the_noise_of_its_sample_index():
    sensor = ForceSensor(2, STD, BIAS, 100.0)
    context = sensor.CreateDefaultContext()
    sensor.start_trial(context, seed=1, iteration=1, period_s=0.05)
    noise = sensor.noise(context)
    assert noise.shape == (7, 2)  # ceil(5) + 2
    force = np.array([2.0, -1.0])
    for time_s, k in ((0.0, 0), (0.01, 1), (0.03, 3), (0.0299999, 3), (0.05, 5)):
        held = sample_now(sensor, context, force, time_s)
        np.testing.assert_allclose(held, force + BIAS + noise[k], rtol=1e-15)
    # past the drawn samples (a trial longer than announced): the last row
    for time_s in (0.06, 0.07, 1.0):
        held = sample_now(sensor, context, force, time_s)
        np.testing.assert_allclose(held, force + BIAS + noise[-1], rtol=1e-15)


def test_sensor_samples_every_period_from_zero_and_at_initialization():
    sensor = ForceSensor(2, 0.0, BIAS, 250.0)
    timing = sensor.GetUniquePeriodicDiscreteUpdateAttribute()
    assert timing.period_sec() == pytest.approx(1 / 250.0, rel=1e-15)
    assert timing.offset_sec() == 0.0
    context = sensor.CreateDefaultContext()
    sensor.GetInputPort("interaction_force").FixValue(context, [1.0, 2.0])
    # the initialization event samples before the first step
    simulator = Simulator(sensor, context)
    simulator.Initialize()
    np.testing.assert_allclose(
        sensor.GetOutputPort("measured_force").Eval(context),
        np.array([1.0, 2.0]) + BIAS,
    )


def test_sensor_broadcasts_a_scalar_std_and_bias_per_axis():
    sensor = ForceSensor(3, 0.2, 0.5, 100.0)
    np.testing.assert_array_equal(sensor.noise_std_n, [0.2, 0.2, 0.2])
    np.testing.assert_array_equal(sensor.bias_n, [0.5, 0.5, 0.5])
    assert sensor.rate_hz == 100.0 and isinstance(sensor.rate_hz, float)
    integers = ForceSensor(2, 1, 2, 100)  # integers (a YAML "1") become floats
    assert integers.noise_std_n.dtype == float and integers.bias_n.dtype == float
    assert sensor.num_continuous_states() == 3  # no low-pass: z only
    assert ForceSensor(3, 0.2, 0.5, 100.0, 4.0).num_continuous_states() == 6
    context = sensor.CreateDefaultContext()
    sensor.reset(context)
    np.testing.assert_array_equal(
        context.get_continuous_state_vector().CopyToVector(), [0.5, 0.5, 0.5]
    )


def test_sensor_rate_bandwidth_defaults_to_20_hz():
    # rate = w_d (F_meas - z), w_d = 2 pi 20 by default; no low-pass by default
    sensor = ForceSensor(2, 0.0, 0.0, 100.0)
    context = sensor.CreateDefaultContext()
    context.SetDiscreteState(np.array([1.0, -2.0]))
    context.SetContinuousState(np.array([0.5, 0.5]))
    np.testing.assert_allclose(
        sensor.GetOutputPort("measured_force_rate").Eval(context),
        2 * np.pi * 20.0 * np.array([0.5, -2.5]),
        rtol=1e-15,
    )


@pytest.mark.parametrize(
    "options, message",
    [
        (dict(rate_hz=0.0), "sensor rate_hz must be positive, got 0.0"),
        (dict(rate_hz=-5.0), "sensor rate_hz must be positive, got -5.0"),
        (dict(rate_hz=np.inf), "sensor rate_hz must be positive, got inf"),
        (dict(rate_hz=np.nan), "sensor rate_hz must be positive, got nan"),
        (dict(derivative_hz=0.0), "sensor derivative_hz must be positive, got 0.0"),
        (dict(derivative_hz=np.inf), "sensor derivative_hz must be positive"),
        (dict(lowpass_hz=-1.0), "sensor lowpass_hz must be >= 0, got -1.0"),
        (dict(lowpass_hz=np.inf), "sensor lowpass_hz must be >= 0, got inf"),
        (dict(noise_std_n=-0.1), "sensor noise_std_n must be finite and >= 0"),
        (dict(noise_std_n=[0.1, np.inf]), "sensor noise_std_n must be finite"),
        (dict(noise_std_n=[np.nan, 0.1]), "sensor noise_std_n must be finite"),
    ],
)
def test_sensor_refuses_bad_settings_in_one_line(options, message):
    settings = dict(noise_std_n=0.1, bias_n=0.0, rate_hz=100.0) | options
    with pytest.raises(InputError) as raised:
        ForceSensor(2, **settings)
    assert str(raised.value).startswith(message)


def test_sensor_accepts_the_edge_values():
    # a noiseless sensor without low-pass is valid (0 is allowed for both)
    sensor = ForceSensor(2, 0.0, 0.0, 1e-3, 0.0, 1e-3)
    assert sensor.num_continuous_states() == 2


# ---------------------------------------------------------------- the learner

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


# ------------------------------------------------- the paced signal, the warp


def paced(variation, harmonics=3, size=1):
    def signal(task_time):  # y_d(t) = t: reads the task time
        return np.full(size, task_time)

    return PacedSignal(signal, size, 10.0, variation, harmonics)


def test_paced_signal_follows_the_trials_warp_in_closed_form():
    # s(t) = Td (x + sum b_k sin(k pi x) / (k pi)), x = t / T_i
    system = paced(Variation.WARP)
    context = system.CreateDefaultContext()
    system.GetInputPort("trial_period").FixValue(context, [8.0])
    context.SetTime(2.0)  # x = 1/4
    # no warp set: the uniform pace, Td t / T_i
    assert system.GetOutputPort("desired").Eval(context)[0] == pytest.approx(2.5)
    system.set_warp(context, [0.3, -0.2])  # padded to 3 coefficients
    np.testing.assert_array_equal(
        context.get_numeric_parameter(0).get_value(), [0.3, -0.2, 0.0]
    )
    x = 0.25
    expected = 10.0 * (
        x
        + 0.3 * math.sin(math.pi * x) / math.pi
        - 0.2 * math.sin(2 * math.pi * x) / (2 * math.pi)
    )
    assert system.GetOutputPort("desired").Eval(context)[0] == pytest.approx(
        expected, rel=1e-14
    )
    warp = system.warp(context, 8.0)
    assert (warp.desired_period_s, warp.period_s) == (10.0, 8.0)
    assert warp.coefficients == (0.3, -0.2, 0.0)


def test_paced_signal_ignores_a_warp_unless_its_variation_is_warp():
    for variation, expected in ((Variation.SPEED, 2.5), (Variation.TRUNCATION, 2.0)):
        system = paced(variation)
        context = system.CreateDefaultContext()
        system.GetInputPort("trial_period").FixValue(context, [8.0])
        system.set_warp(context, [0.3])
        assert system.warp(context, 8.0) is None
        context.SetTime(2.0)
        assert system.GetOutputPort("desired").Eval(context)[0] == pytest.approx(
            expected
        )


def test_paced_signal_sizes_and_harmonics():
    system = paced(Variation.WARP, harmonics=5, size=2)
    assert system.GetOutputPort("desired").size() == 2
    assert system.GetInputPort("trial_period").size() == 1
    context = system.CreateDefaultContext()
    np.testing.assert_array_equal(
        context.get_numeric_parameter(0).get_value(), [0.0] * 5
    )
    system.GetInputPort("trial_period").FixValue(context, [10.0])
    context.SetTime(3.0)
    np.testing.assert_allclose(
        system.GetOutputPort("desired").Eval(context), [3.0, 3.0]
    )
    assert (
        paced(Variation.WARP).CreateDefaultContext().get_numeric_parameter(0).size()
        == 3
    )


def test_paced_signal_depends_on_time_and_the_trial_period_only():
    # its output is cached on time and T_i: a new time or period is seen
    system = paced(Variation.SPEED)
    context = system.CreateDefaultContext()
    port = system.GetInputPort("trial_period")
    port.FixValue(context, [10.0])
    context.SetTime(1.0)
    assert system.GetOutputPort("desired").Eval(context)[0] == pytest.approx(1.0)
    context.SetTime(4.0)
    assert system.GetOutputPort("desired").Eval(context)[0] == pytest.approx(4.0)
    port.FixValue(context, [5.0])
    assert system.GetOutputPort("desired").Eval(context)[0] == pytest.approx(8.0)


# ---------------------------------------------------------------- the scalar plant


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


# ---------------------------------------------------------------- the human


def human_at(variation=Variation.WARP, time_s=2.0, period_s=8.0, **options):
    _, plant, end_effector = make_plant()
    path = EllipseTrajectory((0.4, 0.0), (0.2, 0.2), 0.2 * np.pi)
    human = HumanPartner(plant, end_effector, Kh, path, 10.0, variation, **options)
    context = human.CreateDefaultContext()
    context.SetTime(time_s)
    q, v = np.array([0.3, 0.5]), np.array([0.1, -0.2])
    human.GetInputPort("estimated_state").FixValue(context, np.concatenate([q, v]))
    human.GetInputPort("trial_period").FixValue(context, [period_s])
    return human, context, path, q, v


def test_human_follows_the_warp_set_after_an_evaluation():
    # s(t) = Td (x + b sin(pi x) / pi), ds/dt = (Td / T_i)(1 + b cos(pi x)), x = t / T_i.
    # The warp is a parameter: setting it must invalidate what the ports cached.
    human, context, path, q, v = human_at()
    human.GetOutputPort("interaction_force").Eval(context)  # cached, no warp
    human.GetOutputPort("desired_position").Eval(context)
    human.set_warp(context, [0.4])
    x = 2.0 / 8.0
    s = 10.0 * (x + 0.4 * math.sin(math.pi * x) / math.pi)
    rate = 10.0 / 8.0 * (1 + 0.4 * math.cos(math.pi * x))
    X_h = np.asarray(path.position(s))
    Xdot_h = rate * np.asarray(path.velocity(s))
    np.testing.assert_allclose(
        human.GetOutputPort("desired_position").Eval(context), X_h, atol=1e-12
    )
    np.testing.assert_allclose(
        human.GetOutputPort("interaction_force").Eval(context),
        -Kh @ (hand_position(q) - X_h),
        atol=1e-12,
    )
    np.testing.assert_allclose(
        human.GetOutputPort("interaction_force_rate").Eval(context),
        -Kh @ (hand_jacobian(q) @ v - Xdot_h),
        atol=1e-12,
    )


# ---------------------------------------------------------------- the phase estimator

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


# ---------------------------------------------------------------- the impedance controller

KP_GOOD, KV_GOOD = np.diag([20.0, 30.0]), np.diag([6.8, 7.5])


def controller(**options):
    _, plant, end_effector = make_plant()
    settings = dict(stiffness=KP_GOOD, damping=KV_GOOD) | options
    return ImpedanceController(plant, end_effector, **settings)


@pytest.mark.parametrize(
    "options, message",
    [
        (
            dict(stiffness=np.eye(3)),
            "impedance stiffness must be 2 x 2 for the xz task, got (3, 3)",
        ),
        (
            dict(damping=np.eye(3)),
            "impedance damping must be 2 x 2 for the xz task, got (3, 3)",
        ),
        (
            dict(stiffness=np.diag([1.0, 0.0])),
            "impedance stiffness must be positive definite",
        ),
        (
            dict(damping=np.diag([1.0, -1.0])),
            "impedance damping must be positive definite",
        ),
        (dict(constraint_rate=0.0), "constraint rate must be positive, got 0.0"),
        (dict(constraint_rate=-1.0), "constraint rate must be positive, got -1.0"),
        (dict(holding_rate=0.0), "holding_rate must be in (0, constraint_rate]"),
        (dict(holding_rate=100.5), "holding_rate must be in (0, constraint_rate]"),
        (dict(settle_time_s=0.0), "settle_time_s must be positive, got 0.0"),
        (dict(posture_stiffness=-1.0), "posture_stiffness must be >= 0, got -1.0"),
        (dict(posture_stiffness=np.inf), "posture_stiffness must be >= 0, got inf"),
        (dict(posture_damping=-0.5), "posture_damping must be >= 0, got -0.5"),
        (dict(posture_damping=np.nan), "posture_damping must be >= 0, got nan"),
    ],
)
def test_impedance_controller_refuses_bad_settings_in_one_line(options, message):
    with pytest.raises(InputError) as raised:
        controller(**options)
    assert str(raised.value) == message


def test_impedance_controller_accepts_its_edge_values_and_keeps_them_as_floats():
    # the symmetric part decides definiteness; holding == constraint is valid
    skew = np.array([[2.0, 3.0], [-3.0, 2.0]])  # x^T A x = 2 |x|^2 > 0
    system = controller(
        stiffness=skew,
        constraint_rate=50,
        holding_rate=50,
        settle_time_s=1e-3,
        posture_stiffness=0,
        posture_damping=0,
    )
    assert (system.constraint_rate, system.holding_rate) == (50.0, 50.0)
    assert (system.posture_stiffness, system.posture_damping) == (0.0, 0.0)
    assert isinstance(system.constraint_rate, float)
    assert isinstance(system.holding_rate, float)
    assert isinstance(system.settle_time_s, float)
    default = controller()
    assert default.constraint_rate == 100.0 == default.holding_rate
    assert default.settle_time_s == 0.1
    assert (default.posture_stiffness, default.posture_damping) == (25.0, 10.0)
    assert default.GetInputPort("reference").size() == 6
    assert default.GetOutputPort("generalized_force").size() == 2


def test_impedance_rate_fades_from_the_constraint_to_the_holding_rate():
    system = controller(constraint_rate=80.0, holding_rate=8.0, settle_time_s=0.2)
    for t in (0.0, 0.2, 0.5, 3.0):
        assert system.rate_at(t) == pytest.approx(
            8.0 + 72.0 * math.exp(-t / 0.2), rel=1e-15
        )
    assert controller(constraint_rate=30.0).rate_at(5.0) == 30.0


def test_impedance_nominal_posture_is_checked_and_kept():
    system = controller()
    context = system.CreateDefaultContext()
    system.set_nominal_posture(context, [0.1, -0.2])
    np.testing.assert_array_equal(
        context.get_numeric_parameter(0).get_value(), [0.1, -0.2]
    )
    for bad in ([0.1], [0.1, np.nan], [0.1, 0.2, 0.3]):
        with pytest.raises(InputError) as raised:
            system.set_nominal_posture(context, bad)
        assert str(raised.value) == "nominal posture must be 2 finite values"


def test_solve_2x2_is_cramers_rule_and_refuses_a_singular_matrix():
    A = [[2.0, -1.0], [0.5, 3.0]]
    b = [1.5, -2.0]  # no entry 1: a product by it is not a quotient
    np.testing.assert_allclose(solve_2x2(A, b), np.linalg.solve(A, b), rtol=1e-15)
    with pytest.raises(ValueError) as raised:
        solve_2x2([[1.0, 2.0], [2.0, 4.0]], b)
    assert str(raised.value) == "the arm is at a singular configuration (det J = 0)"


# ---------------------------------------------------------------- the arm's kinematics


def paper_arm():
    _, plant, end_effector = make_plant()
    return plant, ArmKinematics(plant, end_effector)


def test_the_papers_plane_is_the_world_x_z_plane():
    np.testing.assert_array_equal(plane_to_world([1.5, -2.0]), [1.5, 0.0, -2.0])
    assert list(np.arange(3)[PLANE_SLICE]) == [0, 2]
    assert MAX_CONDITION == 1e4


def test_bias_acceleration_is_jdot_v_by_central_differences():
    plant, kinematics = paper_arm()
    q, v = np.array([0.4, -1.1]), np.array([0.7, 0.3])
    context = kinematics.set_state(np.r_[q, v])
    h = 1e-6
    Jdot_v = (hand_jacobian(q + h * v) - hand_jacobian(q - h * v)) @ v / (2 * h)
    np.testing.assert_allclose(kinematics.bias_acceleration(context), Jdot_v, atol=1e-7)
    np.testing.assert_allclose(
        kinematics.position(context), hand_position(q), atol=1e-12
    )
    np.testing.assert_allclose(
        kinematics.jacobian(context), hand_jacobian(q), atol=1e-12
    )


def test_motion_puts_the_scratch_context_back_at_its_state():
    # memoised motion: after set_positions moved the scratch context elsewhere,
    # motion(state) must put it back there (callers read further quantities)
    plant, kinematics = paper_arm()
    state = np.array([0.4, -1.1, 0.7, 0.3])
    kinematics.motion(state)
    kinematics.set_positions(np.array([1.0, 1.0]))
    X, J, Xdot = kinematics.motion(state)
    np.testing.assert_array_equal(
        plant.GetPositionsAndVelocities(kinematics.scratch_context), state
    )
    np.testing.assert_allclose(X, hand_position(state[:2]), atol=1e-12)
    np.testing.assert_allclose(Xdot, hand_jacobian(state[:2]) @ state[2:], atol=1e-12)
    other = np.array([0.1, 0.2, 0.0, 0.0])
    np.testing.assert_allclose(
        kinematics.motion(other)[0], hand_position(other[:2]), atol=1e-12
    )


@pytest.mark.parametrize("guess, elbow_sign", [((0.3, 1.0), 1), ((1.5, -1.0), -1)])
def test_solve_positions_reaches_the_target_on_the_guessed_branch(guess, elbow_sign):
    _, kinematics = paper_arm()
    target = np.array([1.0, 2.5])
    q = kinematics.solve_positions(target, guess)
    np.testing.assert_allclose(hand_position(q), target, atol=1e-11)
    # |X|^2 = 8 + 8 cos q2 (two links of 2 m): q2 = +-acos(|X|^2 / 8 - 1)
    assert q[1] == pytest.approx(elbow_sign * math.acos(target @ target / 8 - 1))


def test_solve_positions_refuses_an_ill_conditioned_or_unreachable_target():
    _, kinematics = paper_arm()
    target = np.array([1.0, 2.5])
    q = kinematics.solve_positions(target, (0.3, 1.0))
    singular_values = np.linalg.svd(hand_jacobian(q), compute_uv=False)
    condition = singular_values[0] / singular_values[1]
    assert 1.5 < condition < 1e4
    with pytest.raises(InputError) as raised:
        kinematics.solve_positions(target, (0.3, 1.0), max_condition=1.5)
    assert str(raised.value) == (
        "the arm reaches [1.0, 2.5] m only at a singular configuration (the task "
        f"Jacobian's condition number {condition:.3g} > 1.5): move the point away "
        "from the arm's base and its reach"
    )
    kinematics.solve_positions(target, (0.3, 1.0), max_condition=condition * 1.01)
    with pytest.raises(InputError) as raised:
        kinematics.solve_positions([5.0, 0.0], (0.3, 1.0))
    assert str(raised.value) == "the arm cannot reach [5.0, 0.0] m"
    with pytest.raises(InputError, match="cannot reach"):  # too few steps
        kinematics.solve_positions(target, (0.3, 1.0), max_steps=1)
    # a loose tolerance stops early: not on the target to 1e-11
    loose = kinematics.solve_positions(target, (0.3, 1.0), tolerance_m=0.5)
    assert np.linalg.norm(hand_position(loose) - target) > 1e-11


def test_human_force_with_a_full_stiffness_in_2d_and_3d():
    # eq. (5) with off-diagonal K_h (the per-element float arithmetic), 2-D and
    # 3-D (the point P at an offset), against Drake's kinematics by hand
    K2 = np.array([[0.3, 0.07], [-0.05, 0.2]])
    K3 = np.array([[0.3, 0.07, 0.02], [-0.05, 0.2, 0.04], [0.01, -0.03, 0.25]])
    offset = [0.3, 0.2, -0.15]
    q, v = np.array([0.3, 0.5]), np.array([0.1, -0.2])
    for task, K, center, point in (
        ("xz", K2, [0.4, 0.0], None),
        ("xyz", K3, [0.4, 0.1, 0.2], offset),
    ):
        _, plant, end_effector = make_plant()
        kinematics = ArmKinematics(plant, end_effector, TaskSpace(task), point)
        path = EllipseTrajectory(center, (0.2, 0.1), 0.2 * np.pi)
        human = HumanPartner(
            plant, end_effector, K, path, 10.0, Variation.SPEED, kinematics
        )
        context = human.CreateDefaultContext()
        context.SetTime(2.5)
        human.GetInputPort("estimated_state").FixValue(context, np.r_[q, v])
        human.GetInputPort("trial_period").FixValue(context, [8.0])
        X, J, Xdot = ArmKinematics(plant, end_effector, TaskSpace(task), point).motion(
            np.r_[q, v]
        )
        s = 10.0 * 2.5 / 8.0
        X_h, Xdot_h = path.position(s), (10.0 / 8.0) * path.velocity(s)
        force = -K @ (X - X_h)
        np.testing.assert_allclose(
            human.GetOutputPort("interaction_force").Eval(context), force, atol=1e-12
        )
        np.testing.assert_allclose(
            human.GetOutputPort("interaction_force_rate").Eval(context),
            -K @ (Xdot - Xdot_h),
            atol=1e-12,
        )
        np.testing.assert_allclose(
            human.GetOutputPort("desired_position").Eval(context), X_h, atol=1e-12
        )
        (applied,) = human.GetOutputPort("applied_spatial_force").Eval(context)
        world = np.zeros(3)
        world[TaskSpace(task).rows] = force
        np.testing.assert_allclose(applied.F_Bq_W.translational(), world, atol=1e-12)
        np.testing.assert_array_equal(applied.F_Bq_W.rotational(), np.zeros(3))
        assert applied.body_index == end_effector.body().index()
        X_BE = end_effector.GetFixedPoseInBodyFrame()
        expected_point = X_BE.multiply(np.asarray(point or [0, 0, 0], float))
        np.testing.assert_allclose(applied.p_BoBq_B, expected_point, atol=1e-15)
        # the vectorised force of a logged trial is the same expression
        np.testing.assert_allclose(
            human.interaction_force_at(np.array([2.5]), 8.0, X[None]),
            force[None],
            atol=1e-12,
        )


@pytest.mark.parametrize(
    "stiffness, center, message",
    [
        (
            np.eye(3),
            [0.4, 0.0],
            "human stiffness must be 2 x 2 for the xz task, got (3, 3)",
        ),
        (np.eye(2), [0.4, 0.0, 0.1], "a 3-D desired path for a 2-D task"),
    ],
)
def test_human_refuses_a_stiffness_or_path_of_another_dimension(
    stiffness, center, message
):
    _, plant, end_effector = make_plant()
    path = EllipseTrajectory(center, (0.2, 0.1), 0.2 * np.pi)
    with pytest.raises(InputError) as raised:
        HumanPartner(plant, end_effector, stiffness, path, 10.0, Variation.SPEED)
    assert str(raised.value) == message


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


def law_context(system, state, time_s=0.07, force=(0.5, -0.3)):
    n = system.GetInputPort("interaction_force").size()
    context = system.CreateDefaultContext()
    context.SetTime(time_s)
    system.GetInputPort("estimated_state").FixValue(context, state)
    system.GetInputPort("reference").FixValue(context, np.linspace(0.1, 0.9, 3 * n))
    system.GetInputPort("interaction_force").FixValue(context, np.resize(force, n))
    system.GetInputPort("interaction_force_rate").FixValue(context, np.ones(n))
    return context


def test_fast_path_at_a_singular_configuration_raises_the_documented_error():
    # The paper's arm stretched out (q2 = 0): det J = 4 sin q2 = 0. The class
    # documents SingularConfigurationError (a RuntimeError: the trial loop stops
    # the run, naming the iteration), as the general path raises.
    system = controller()
    context = law_context(system, np.zeros(4))
    with pytest.raises(SingularConfigurationError) as raised:
        system.GetOutputPort("generalized_force").Eval(context)
    assert str(raised.value) == (
        "the arm is at a singular configuration at t = 0.07 s (det J = 0)"
    )


def three_link_arm(tmp_path, task):
    path = tmp_path / "three_link.urdf"
    path.write_text(THREE_LINK_URDF)
    plant, robot = load(RobotSpec(model=str(path), end_effector_frame="grip"))
    kinematics = ArmKinematics(plant, robot.end_effector, TaskSpace(task))
    n = kinematics.task_space.dimension
    return plant, ImpedanceController(
        plant, robot.end_effector, np.eye(n) * 20, np.eye(n) * 7, kinematics=kinematics
    )


@pytest.mark.parametrize("task", ["xz", "xyz"])
def test_general_path_at_a_singular_configuration_raises(tmp_path, task):
    # "xz", redundant, stretched along x: J's x row is 0, J M^-1 J^T singular;
    # "xyz" with three joints: a square J of a planar arm (no y motion)
    plant, system = three_link_arm(tmp_path, task)
    state = np.zeros(6) if task == "xz" else np.r_[0.3, 0.6, -0.4, np.zeros(3)]
    context = law_context(system, state, time_s=1.25)
    with pytest.raises(SingularConfigurationError) as raised:
        system.GetOutputPort("generalized_force").Eval(context)
    assert str(raised.value) == (
        "the arm is at a singular configuration at t = 1.25 s "
        "(J M^-1 J^T cannot be inverted)"
    )


def test_task_acceleration_3d_is_the_commanded_error_acceleration():
    # X''_cmd - Jdot v = X_r'' + Kv^-1 (F' + L F) - Kv^-1 Kp (e' + L e) - L e' - b
    rng = np.random.default_rng(5)
    X, V, F, dF, b = rng.normal(size=(5, 3))
    reference = rng.normal(size=9)
    Kv = np.array([[7.0, 0.5, 0.1], [0.2, 6.0, -0.3], [0.0, 0.4, 8.0]])
    Kp = np.array([[20.0, 1.0, 0.0], [-2.0, 25.0, 0.5], [0.3, 0.0, 30.0]])
    rate = 37.0
    Kv_inv = np.linalg.inv(Kv)
    e, de = X - reference[:3], V - reference[3:6]
    expected = (
        reference[6:]
        + Kv_inv @ (dF + rate * F)
        - Kv_inv @ Kp @ (de + rate * e)
        - rate * de
        - b
    )
    got = _task_acceleration_3d(
        X.tolist(), V.tolist(), reference.tolist(), F.tolist(), dF.tolist(),
        b.tolist(), rate, Kv_inv.tolist(), (Kv_inv @ Kp).tolist(),
    )  # fmt: skip
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12)


def test_fast_path_torque_is_the_computed_torque_of_the_commanded_acceleration():
    # The paper's arm (no joint damping), full Kp, Kv, Lambda fading (t > 0):
    #   e''_cmd = Kv^-1 (dF - Kp e' - L z), z = Kv e' + Kp e - F,
    #   vdot = J^-1 (X_r'' + e''_cmd - Jdot v),
    #   u = M vdot + C v - tau_g - J^T F  (Drake's M, C v, tau_g; J by hand)
    Kp = np.array([[20.0, 3.0], [-2.0, 30.0]])
    Kv = np.array([[6.8, 0.9], [0.4, 7.5]])
    _, plant, end_effector = make_plant()
    system = ImpedanceController(
        plant, end_effector, Kp, Kv, 80.0, holding_rate=8.0, settle_time_s=0.1
    )
    q, v = np.array([0.4, -1.1]), np.array([0.7, 0.3])
    reference = np.array([2.1, 2.3, 0.2, -0.4, 0.5, -0.7])
    force, force_rate = np.array([1.2, -0.6]), np.array([-3.0, 2.5])
    context = system.CreateDefaultContext()
    context.SetTime(0.07)
    system.GetInputPort("estimated_state").FixValue(context, np.r_[q, v])
    system.GetInputPort("reference").FixValue(context, reference)
    system.GetInputPort("interaction_force").FixValue(context, force)
    system.GetInputPort("interaction_force_rate").FixValue(context, force_rate)
    torque = system.GetOutputPort("generalized_force").Eval(context)
    rate = 8.0 + 72.0 * math.exp(-0.07 / 0.1)
    J = hand_jacobian(q)
    h = 1e-6
    Jdot_v = (hand_jacobian(q + h * v) - hand_jacobian(q - h * v)) @ v / (2 * h)
    e, de = hand_position(q) - reference[:2], J @ v - reference[2:4]
    z = Kv @ de + Kp @ e - force
    command = np.linalg.solve(Kv, force_rate - Kp @ de - rate * z)
    vdot = np.linalg.solve(J, reference[4:] + command - Jdot_v)
    plant_context = plant.CreateDefaultContext()
    plant.SetPositionsAndVelocities(plant_context, np.r_[q, v])
    expected = (
        plant.CalcMassMatrix(plant_context) @ vdot
        + plant.CalcBiasTerm(plant_context)
        - plant.CalcGravityGeneralizedForces(plant_context)
        - J.T @ force
    )
    np.testing.assert_allclose(torque, expected, rtol=1e-7, atol=1e-7)
