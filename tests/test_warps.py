"""Pace that changes within a trial (variation 'warp'): the warp model and its runs."""

import math

import numpy as np
import pytest

from scilc_drake.core.ilc import (
    TimeWarp,
    padded,
    warp_coefficients,
    warp_from_parameter,
)
from scilc_drake.experiments.scenario_fields import with_fields
from scilc_drake.experiments.scenarios import Sim1Settings, Sim2Settings
from scilc_drake.experiments.sim1 import run_sim1, sim1_desired_output
from scilc_drake.experiments.sim2 import run_sim2
from tests.helpers import B3, exactly, g_by_hand_b3


def g_by_hand(x, b):
    """g(x) = x + sum_k b_k sin(k pi x) / (k pi), written out again."""
    return x + sum(
        bk * math.sin((k + 1) * math.pi * x) / ((k + 1) * math.pi)
        for k, bk in enumerate(b)
    )


@pytest.mark.parametrize("size", [0.0, 0.3, 0.6, 0.95])
@pytest.mark.parametrize("seed", [0, 1, 17])
def test_warps_are_strictly_increasing_from_0_to_td(size, seed):
    for iteration, period in ((1, 9.3), (2, 10.7), (5, 10.0)):
        b = warp_coefficients(size, 4, seed, iteration)
        assert sum(abs(x) for x in b) == pytest.approx(size)
        warp = TimeWarp(10.0, period, b)
        t = np.linspace(0.0, period, 4001)
        s = warp.phase(t)
        assert s[0] == 0.0 and s[-1] == pytest.approx(10.0, abs=1e-12)
        assert np.all(np.diff(s) > 0)
        rate = warp.rate(t)
        assert rate.min() >= (10.0 / period) * (1 - size) - 1e-12
        # the rate is the phase's derivative: its integral gives the phase back
        integral = np.concatenate(
            [[0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * np.diff(t))]
        )
        np.testing.assert_allclose(integral, s, atol=1e-6)
        for x in (0.13, 0.5, 0.77):  # and the phase is the formula's
            assert warp.phase(x * period) == pytest.approx(
                10.0 * g_by_hand(x, b), abs=1e-12
            )
        assert warp.phase(float(0.3 * period)) == pytest.approx(
            float(warp.phase(np.array([0.3 * period]))[0])
        )
        # d2s/dt2 is the rate's derivative (central differences), both paths
        inner = t[1:-1]
        differences = (rate[2:] - rate[:-2]) / (t[2:] - t[:-2])
        np.testing.assert_allclose(warp.rate_rate(inner), differences, atol=1e-5)
        for time_s in (0.0, 0.37 * period, float(period)):
            assert warp.rate_rate(float(time_s)) == pytest.approx(
                float(warp.rate_rate(np.array([time_s]))[0]), abs=1e-15
            )
        assert warp.rate_rate(1.5 * period) == 0.0  # past the end: uniform


def test_the_same_seed_draws_the_same_warps():
    assert warp_coefficients(0.5, 3, 4, 7) == warp_coefficients(0.5, 3, 4, 7)
    assert warp_coefficients(0.5, 3, 4, 7) != warp_coefficients(0.5, 3, 4, 8)
    assert warp_coefficients(0.5, 3, 4, 7) != warp_coefficients(0.5, 3, 5, 7)
    assert warp_coefficients(0.0, 3, 4, 7) == ()
    with pytest.raises(ValueError, match="below 1"):
        TimeWarp(10.0, 10.0, (0.7, -0.4))


def test_warp_of_size_0_is_the_speed_variation():
    speed, _ = run_sim1(Sim1Settings(iterations=3))
    warp, _ = run_sim1(
        with_fields(Sim1Settings(), iterations=3, variation="warp", warp_size=0.0)
    )
    assert warp["iterations"] == speed["iterations"]
    speed2, _ = run_sim2(Sim2Settings(iterations=2))
    warp2, _ = run_sim2(with_fields(Sim2Settings(), iterations=2, variation="warp"))
    assert warp2["iterations"] == speed2["iterations"]


def test_a_warped_trial_plays_the_task_at_the_warped_phase():
    settings = with_fields(
        Sim1Settings(), iterations=2, variation="warp", warp_size=0.6, seed=3
    )
    summary, data = run_sim1(settings)
    period = summary["iterations"][1]["period"]
    b = warp_coefficients(0.6, settings.periods.warp_harmonics, 3, 2)
    t = data["time_002"]
    phase = np.array([10.0 * g_by_hand(x, b) for x in t / period])
    np.testing.assert_allclose(
        data["desired_002"], sim1_desired_output(phase), atol=1e-12
    )
    speed_phase = 10.0 * t / period
    assert np.abs(data["desired_002"] - sim1_desired_output(speed_phase)).max() > 0.1
    # Simulation II: the human walks the circle at the warped phase
    settings2 = with_fields(
        Sim2Settings(), iterations=1, variation="warp", warp_size=0.6, seed=3
    )
    _, data2 = run_sim2(settings2)
    b1 = warp_coefficients(0.6, settings2.periods.warp_harmonics, 3, 1)
    t1 = data2["time_001"]
    phase1 = np.array([10.0 * g_by_hand(x, b1) for x in t1 / 10.0])
    np.testing.assert_allclose(
        data2["X_h_001"], settings2.human.path.position(phase1), atol=1e-12
    )


def test_a_robot_that_predicts_plays_at_the_prediction_and_learns_with_t_i():
    from scilc_drake.experiments.experiment import run_learning
    from scilc_drake.experiments.sim2 import Sim2Experiment

    first = Sim2Settings(iterations=1)  # T_1 = 10 = Td: the first prediction
    experiment = Sim2Experiment.build(first)
    after_one = run_learning(
        experiment, first.trial_periods(), first, {}
    ).learning_state
    predicted = with_fields(Sim2Settings(), iterations=2, period_knowledge="predicted")
    summary, data = run_sim2(predicted)
    record = summary["iterations"][1]
    assert record["period"] == 9.5 and record["played_period"] == 10.0
    t = data["time_002"]
    assert t[-1] == 9.5  # the trial lasts the human's T_i
    ilc = predicted.make_ilc()
    np.testing.assert_allclose(
        data["X_r_002"], ilc.signal_at(after_one, t, 10.0), atol=1e-12
    )
    oracle, _ = run_sim2(Sim2Settings(iterations=2))
    assert oracle["iterations"][0] == {
        k: v for k, v in summary["iterations"][0].items() if k != "played_period"
    }
    assert oracle["iterations"][1]["max_error"] != record["max_error"]


def g_prime_by_hand(x, b=B3):
    return 1 + sum(bk * math.cos(k * math.pi * x) for k, bk in enumerate(b, 1))


@pytest.mark.parametrize(
    ("desired", "period"), [(0.0, 10.0), (10.0, 0.0), (-1.0, 10.0), (10.0, -1.0)]
)
def test_a_warp_needs_both_periods_positive(desired, period):
    with pytest.raises(ValueError, match=exactly("a warp needs positive periods")):
        TimeWarp(desired, period, B3)


def test_a_warp_of_short_periods_and_of_size_just_below_1_is_fine():
    warp = TimeWarp(0.5, 0.25, (0.6, -0.3999))
    assert warp.size == pytest.approx(0.9999)
    message = exactly("a warp's size (sum |b_k|) must be below 1")
    with pytest.raises(ValueError, match=message):
        TimeWarp(10.0, 10.0, (0.5, -0.5))  # size exactly 1: g' = 0 at x = 0
    with pytest.raises(ValueError, match=message):
        TimeWarp(10.0, 10.0, (1.5,))


@pytest.mark.parametrize("x", [0.0, 0.2, 0.5, 0.9, 1.0])
def test_the_phase_and_its_rate_are_the_formula_on_the_float_and_array_paths(x):
    """s = Td g(x), ds/dt = (Td / Ti) g'(x), x = t / Ti, at the ends too."""
    warp = TimeWarp(10.0, 10.7, B3)
    t = x * 10.7
    assert warp.phase(t) == pytest.approx(10.0 * g_by_hand_b3(x), abs=1e-12)
    assert warp.phase(np.array([t]))[0] == pytest.approx(
        10.0 * g_by_hand_b3(x), abs=1e-12
    )
    rate = 10.0 / 10.7 * g_prime_by_hand(x)
    assert isinstance(warp.rate(t), float)
    assert warp.rate(t) == pytest.approx(rate, rel=1e-12)
    assert warp.rate(np.array([t]))[0] == pytest.approx(rate, rel=1e-12)


@pytest.mark.parametrize("x", [-0.5, -0.01, 1.01, 1.5, 2.5])
def test_past_the_trial_the_phase_runs_at_the_average_pace(x):
    warp = TimeWarp(10.0, 10.7, B3)
    t = x * 10.7
    assert warp.phase(t) == pytest.approx(10.0 * x, rel=1e-12)
    assert warp.phase(np.array([t, 0.3 * 10.7]))[0] == pytest.approx(
        10.0 * x, rel=1e-12
    )
    assert warp.rate(t) == pytest.approx(10.0 / 10.7, rel=1e-12)
    assert warp.rate(np.array([t, 0.3]))[0] == pytest.approx(10.0 / 10.7, rel=1e-12)
    assert warp.time_of(np.array([10.0 * x]))[0] == pytest.approx(t, rel=1e-12)


def test_time_of_inverts_a_large_warp_to_rounding():
    """size 0.95, 8 harmonics (g' down to 0.05): phase(time_of(s)) = s to 1e-12."""
    b = tuple(0.95 * c for c in (0.3, -0.2, 0.1, -0.1, 0.1, -0.05, 0.1, -0.05))
    warp = TimeWarp(10.0, 9.3, b)
    phases = np.linspace(0.0, 10.0, 5001)
    times = warp.time_of(phases)
    assert times[0] == 0.0 and times[-1] == pytest.approx(9.3, abs=1e-12)
    np.testing.assert_allclose(warp.phase(times), phases, atol=1e-12)
    x = times / 9.3
    np.testing.assert_allclose(
        [10.0 * g_by_hand_b3(v, b) for v in x], phases, atol=1e-11
    )


def test_a_uniform_warp_is_the_uniform_pace_exactly():
    warp = TimeWarp(10.0, 8.0, ())
    t = np.array([0.0, 2.0, 8.0, 9.0])
    np.testing.assert_array_equal(warp.phase(t), t * 10.0 / 8.0)
    np.testing.assert_array_equal(warp.rate(t), np.full(4, 1.25))
    assert warp.rate(2.0) == 1.25
    np.testing.assert_array_equal(warp.time_of(np.array([0.0, 5.0])), [0.0, 4.0])
    assert TimeWarp(10.0, 8.0, (0.0, 0.0)).time_of(5.0) == 4.0


def test_warp_coefficients_scale_normal_draws_to_the_size():
    """b = z size / sum |z|, z the generator [0x5741, seed, iteration]'s normals."""
    z = np.random.default_rng([0x5741, 4, 7]).normal(size=3)
    expected = z * 0.5 / np.abs(z).sum()
    assert warp_coefficients(0.5, 3, 4, 7) == pytest.approx(tuple(expected), rel=1e-15)
    assert len(warp_coefficients(0.2, 1, 0, 1)) == 1
    assert warp_coefficients(0.2, 1, 0, 1)[0] == pytest.approx(
        0.2
    ) or warp_coefficients(0.2, 1, 0, 1)[0] == pytest.approx(-0.2)


@pytest.mark.parametrize(
    ("size", "harmonics", "message"),
    [
        (1.0, 3, "warp size must be in [0, 1), got 1.0"),
        (-0.1, 3, "warp size must be in [0, 1), got -0.1"),
        (0.5, 0, "warp harmonics must be >= 1, got 0"),
    ],
)
def test_warp_coefficients_check_their_input(size, harmonics, message):
    with pytest.raises(ValueError, match=exactly(message)):
        warp_coefficients(size, harmonics, 0, 1)


def test_a_warp_from_a_parameter_vector_and_back():
    assert warp_from_parameter(10.0, 9.0, np.zeros(4)) is None
    warp = warp_from_parameter(10.0, 9.0, np.array([0.2, 0.0, -0.1, 0.0]))
    assert warp == TimeWarp(10.0, 9.0, (0.2, 0.0, -0.1, 0.0))
    np.testing.assert_array_equal(padded((0.2, -0.1), 4), [0.2, -0.1, 0.0, 0.0])
    np.testing.assert_array_equal(padded((), 2), [0.0, 0.0])
