"""The force sensor: its statistics, its seed, its derivative, and 'off' = today."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from scilc_drake.experiments.scenarios import ForceSensorSpec, Sim2Settings, with_fields
from scilc_drake.experiments.sim2 import run_sim2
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
    readings, _ = sensed(seed=0, iteration=1)
    n = readings.shape[0]
    assert n >= 9900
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
    raw, _ = sensed(0, 1, rate=200.0)
    smooth, rates = sensed(0, 1, rate=200.0, lowpass=2.0)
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
    noisy_run, noisy_data = run_sim2(
        with_fields(Sim2Settings(), iterations=2, force_sensor=noisy)
    )
    assert (
        noisy_run["iterations"][1]["max_error"]
        != sensed_run["iterations"][1]["max_error"]
    )
    # the logged force is the measured one: noisy around the exact
    assert np.std(np.diff(noisy_data["F_h_001"][:, 0])) > 3 * np.std(
        np.diff(data["F_h_001"][:, 0])
    )
