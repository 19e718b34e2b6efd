"""The paced signal (systems.paced_signal.PacedSignal): a signal of the trial's
phase under its warp, in closed form.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from scilc_drake.core.ilc import (
    Variation,
)
from scilc_drake.systems.paced_signal import PacedSignal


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


@pytest.mark.parametrize("variation, expected", [("speed", 5.0), ("truncation", 4.0)])
def test_paced_signal_plays_the_task_at_the_trial_pace(variation, expected):
    system = PacedSignal(lambda t: np.array([t]), 1, 10.0, Variation.parse(variation))
    context = system.CreateDefaultContext()
    system.GetInputPort("trial_period").FixValue(context, [8.0])
    context.SetTime(4.0)
    assert system.GetOutputPort("desired").Eval(context)[0] == pytest.approx(expected)
