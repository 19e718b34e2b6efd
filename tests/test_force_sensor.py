"""The force sensor: its statistics, its seed, its derivative, and 'off' = today."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from scilc_drake.core.errors import InputError
from scilc_drake.experiments.scenario_fields import with_fields
from scilc_drake.experiments.scenarios import ForceSensorSpec, Sim2Settings
from scilc_drake.experiments.sim2 import run_sim2
from scilc_drake.systems import force_sensor as force_sensor_module
from scilc_drake.systems.force_sensor import ForceSensor

FORCE = np.array([2.0, -1.0, 0.5])
STD = np.array([0.3, 0.1, 0.05])
BIAS = np.array([0.4, 0.0, -0.2])


def sensed(seed, iteration, duration=100.0, rate=100.0, lowpass=0.0):
    """The sensor's readings at its sample times under a constant true force."""
    builder = DiagramBuilder()
    source = builder.AddSystem(ConstantVectorSource(FORCE))
    sensor = builder.AddSystem(ForceSensor(3, STD, BIAS, rate, lowpass, 20.0))
    builder.Connect(source.get_output_port(), sensor.GetInputPort("interaction_force"))
    logger = LogVectorOutput(
        sensor.GetOutputPort("measured_force"), builder, 1.0 / rate
    )
    rate_logger = LogVectorOutput(
        sensor.GetOutputPort("measured_force_rate"), builder, 1.0 / rate
    )
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    sensor_context = sensor.GetMyMutableContextFromRoot(context)
    sensor.start_trial(sensor_context, seed, iteration, duration)
    sensor.reset(sensor_context)
    simulator.AdvanceTo(duration)
    return logger.FindLog(context).data().T, rate_logger.FindLog(context).data().T


def test_readings_have_the_bias_and_noise_they_are_given():
    # 40 s at 100 Hz: 4,001 readings (the bounds below held for seeds 0-9)
    readings, _ = sensed(seed=0, iteration=1, duration=40.0)
    n = readings.shape[0]
    assert n >= 3990
    assert np.all(np.abs(readings.mean(axis=0) - (FORCE + BIAS)) < 4 * STD / np.sqrt(n))
    np.testing.assert_allclose(readings.std(axis=0), STD, rtol=0.05)
    # white: successive samples uncorrelated
    centred = readings - readings.mean(axis=0)
    lag1 = (centred[1:] * centred[:-1]).mean(axis=0) / centred.var(axis=0)
    assert np.all(np.abs(lag1) < 0.05)


def test_the_same_seed_and_iteration_give_the_same_samples():
    a, _ = sensed(0, 1, duration=5.0)
    b, _ = sensed(0, 1, duration=5.0)
    c, _ = sensed(0, 2, duration=5.0)
    d, _ = sensed(1, 1, duration=5.0)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c) and not np.allclose(a, d)


def test_the_low_pass_cuts_the_noise_by_its_closed_form():
    # white noise held at rate r through a first-order low-pass at f_c: variance
    # falls by ~ pi f_c / r (f_c << r): the noise power in the filter's band
    # 30 s: ~375 of the filter's correlation times (the ratio over seeds 0-9
    # was within 13 % of the closed form)
    raw, _ = sensed(0, 1, duration=30.0, rate=200.0)
    smooth, rates = sensed(0, 1, duration=30.0, rate=200.0, lowpass=2.0)
    ratio = smooth[500:].std(axis=0) / raw.std(axis=0)
    np.testing.assert_allclose(ratio, np.sqrt(np.pi * 2.0 / 200.0), rtol=0.15)
    assert np.abs(rates[500:].mean(axis=0)).max() < 0.05  # a constant force: no rate


def test_a_sensor_that_is_off_changes_nothing():
    plain, _ = run_sim2(Sim2Settings(iterations=2))
    off, _ = run_sim2(with_fields(Sim2Settings(), iterations=2, force_sensor=None))
    assert off["iterations"] == plain["iterations"]


def test_an_exact_sensor_is_close_to_no_sensor_and_noise_moves_the_numbers():
    exact = ForceSensorSpec(rate_hz=500.0, derivative_hz=50.0)
    plain, _ = run_sim2(Sim2Settings(iterations=2))
    sensed_run, data = run_sim2(
        with_fields(Sim2Settings(), iterations=2, force_sensor=exact)
    )
    for a, b in zip(plain["iterations"], sensed_run["iterations"], strict=True):
        assert b["max_error"] == pytest.approx(a["max_error"], rel=0.02)
    noisy = ForceSensorSpec(noise_std_n=[0.01, 0.01], rate_hz=200.0)
    # one trial: the noise reaches the controller within it
    noisy_run, noisy_data = run_sim2(
        with_fields(Sim2Settings(), iterations=1, force_sensor=noisy)
    )
    assert (
        noisy_run["iterations"][0]["max_error"]
        != sensed_run["iterations"][0]["max_error"]
    )
    # the logged force is the measured one: noisy around the exact
    assert np.std(np.diff(noisy_data["F_h_001"][:, 0])) > 3 * np.std(
        np.diff(data["F_h_001"][:, 0])
    )


BIAS_2D = np.array([0.4, -0.25])


STEP = np.array([1.5, -0.8])  # the true force, constant from t = 0


def sensor_run(force, lowpass_hz, derivative_hz=20.0, rate_hz=1000.0):
    """A noiseless sensor alone, its input fixed, its trial started and reset."""
    sensor = ForceSensor(2, 0.0, BIAS_2D, rate_hz, lowpass_hz, derivative_hz)
    simulator = Simulator(sensor)
    simulator.get_mutable_integrator().set_target_accuracy(1e-10)
    context = simulator.get_mutable_context()
    sensor.GetInputPort("interaction_force").FixValue(context, force)
    sensor.start_trial(context, seed=0, iteration=1, period_s=1.0)
    sensor.reset(context)
    simulator.Initialize()  # the initialization event samples F_h(0)
    return sensor, simulator, context


def readings(sensor, simulator, context, times):
    measured, rates = [], []
    for t in times:
        simulator.AdvanceTo(t)
        measured.append(sensor.GetOutputPort("measured_force").Eval(context))
        rates.append(sensor.GetOutputPort("measured_force_rate").Eval(context))
    return np.array(measured), np.array(rates)


TIMES = np.array([0.0, 0.002, 0.01, 0.03, 0.08])


def test_sensor_rate_of_a_step_is_the_filtered_derivatives_closed_form():
    # No low-pass: F_meas = bias + F (held), z(0) = bias, dz/dt = w (F_meas - z):
    # the rate w (F_meas - z) = w F exp(-w t), positive for a positive step.
    w = 2 * np.pi * 20.0
    sensor, simulator, context = sensor_run(STEP, lowpass_hz=0.0)
    measured, rates = readings(sensor, simulator, context, TIMES)
    np.testing.assert_allclose(measured, np.tile(BIAS_2D + STEP, (len(TIMES), 1)))
    expected = w * np.outer(np.exp(-w * TIMES), STEP)
    np.testing.assert_allclose(rates, expected, rtol=1e-6, atol=1e-6)
    assert rates[0, 0] > 100.0  # w F: a step reads as a large positive rate


def test_sensor_rate_with_a_low_pass_is_the_cascades_closed_form():
    # Low-pass a, derivative w in cascade, from the bias: y = b + F (1 - e^-at),
    # rate = L^-1[w s / (s + w) Y] = F a w / (w - a) (e^-at - e^-wt): zero at t = 0
    # (the derivative of the low-passed reading, not of the raw held step).
    a, w = 2 * np.pi * 5.0, 2 * np.pi * 20.0
    sensor, simulator, context = sensor_run(STEP, lowpass_hz=5.0)
    measured, rates = readings(sensor, simulator, context, TIMES)
    np.testing.assert_allclose(
        measured, BIAS_2D + np.outer(1 - np.exp(-a * TIMES), STEP), rtol=1e-7, atol=1e-7
    )
    shape = a * w / (w - a) * (np.exp(-a * TIMES) - np.exp(-w * TIMES))
    np.testing.assert_allclose(rates, np.outer(shape, STEP), rtol=1e-6, atol=1e-6)
    assert np.abs(rates[2]).min() > 1.0


@pytest.mark.parametrize("lowpass_hz", [0.0, 5.0])
def test_sensor_filters_and_their_rates_through_the_context(lowpass_hz):
    # State [y (low-pass, if any); z], discrete state the held reading h:
    #   y' = a (h - y),  z' = w (F_meas - z),  rate = w (F_meas - z),
    # F_meas = y with the low-pass, h without.
    a, w = 2 * np.pi * lowpass_hz, 2 * np.pi * 20.0
    sensor = ForceSensor(2, 0.0, BIAS_2D, 1000.0, lowpass_hz, 20.0)
    context = sensor.CreateDefaultContext()
    held, y, z = np.array([3.0, -2.0]), np.array([1.0, 0.5]), np.array([-0.5, 2.0])
    context.SetDiscreteState(held)
    context.SetContinuousState(np.concatenate([y, z]) if lowpass_hz else z)
    measured = y if lowpass_hz else held
    np.testing.assert_allclose(
        sensor.GetOutputPort("measured_force").Eval(context), measured
    )
    np.testing.assert_allclose(
        sensor.GetOutputPort("measured_force_rate").Eval(context),
        w * (measured - z),
        rtol=1e-14,
    )
    derivatives = sensor.AllocateTimeDerivatives()
    sensor.CalcTimeDerivatives(context, derivatives)
    expected = [w * (measured - z)]
    if lowpass_hz:
        expected.insert(0, a * (held - y))
    np.testing.assert_allclose(
        derivatives.CopyToVector(), np.concatenate(expected), rtol=1e-14
    )


@pytest.mark.parametrize("lowpass_hz", [0.0, 5.0])
def test_sensor_starts_at_the_bias_a_zero_force_reads_steadily(lowpass_hz):
    sensor, simulator, context = sensor_run(np.zeros(2), lowpass_hz)
    filters = 2 if lowpass_hz else 1
    np.testing.assert_array_equal(
        context.get_continuous_state_vector().CopyToVector(), np.tile(BIAS_2D, filters)
    )
    measured, rates = readings(sensor, simulator, context, TIMES)
    np.testing.assert_allclose(measured, np.tile(BIAS_2D, (len(TIMES), 1)), atol=1e-12)
    np.testing.assert_allclose(rates, 0.0, atol=1e-9)  # no start transient


STD_2D = np.array([0.3, 0.1])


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
    sensor = ForceSensor(2, STD_2D, BIAS_2D, 100.0)
    context = sensor.CreateDefaultContext()
    sensor.start_trial(context, seed=7, iteration=3, period_s=0.255)
    rows = math.ceil(0.255 * 100.0) + 2  # 26 + 2
    draws = np.random.default_rng([0x5345, 7, 3]).normal(size=(rows, 2))
    np.testing.assert_array_equal(sensor.noise(context), draws * STD_2D)


def test_sensor_samples_force_plus_bias_plus_the_noise_of_its_sample_index():
    sensor = ForceSensor(2, STD_2D, BIAS_2D, 100.0)
    context = sensor.CreateDefaultContext()
    sensor.start_trial(context, seed=1, iteration=1, period_s=0.05)
    noise = sensor.noise(context)
    assert noise.shape == (7, 2)  # ceil(5) + 2
    force = np.array([2.0, -1.0])
    for time_s, k in ((0.0, 0), (0.01, 1), (0.03, 3), (0.0299999, 3), (0.05, 5)):
        held = sample_now(sensor, context, force, time_s)
        np.testing.assert_allclose(held, force + BIAS_2D + noise[k], rtol=1e-15)
    # past the drawn samples (a trial longer than announced): the last row
    for time_s in (0.06, 0.07, 1.0):
        held = sample_now(sensor, context, force, time_s)
        np.testing.assert_allclose(held, force + BIAS_2D + noise[-1], rtol=1e-15)


def test_sensor_samples_every_period_from_zero_and_at_initialization():
    sensor = ForceSensor(2, 0.0, BIAS_2D, 250.0)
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
        np.array([1.0, 2.0]) + BIAS_2D,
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
