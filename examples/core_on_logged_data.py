"""The learning core on "logged" trials, without Drake: what a user does with a real robot.

The robot here is a stand-in (a scalar nonlinear system integrated with NumPy); with a
real one, replace `run_robot` by "play this input, log the output". Each trial
lasts a different time, as when a person sets the pace.

    python examples/core_on_logged_data.py
"""

import numpy as np

from scilc_drake.core.ilc import (
    DTypeLaw,
    LearningGrid,
    PeriodVaryingILC,
    StretchCompress,
)

DESIRED_PERIOD_S = 4.0
PERIOD_STD_S = (
    0.1  # larger spreads leave a larger floor: the input a pace needs differs
)


def desired_output(task_time_s):
    return np.sin(2 * np.pi * task_time_s / DESIRED_PERIOD_S) ** 2


def run_robot(times, inputs):
    """Stand-in robot: dy/dt = 0.5 sin y + 3 u, y(0) = 0 (Euler). Returns the logged y."""
    outputs = np.zeros_like(times)
    for k in range(1, times.size):
        step = times[k] - times[k - 1]
        y = outputs[k - 1]
        outputs[k] = y + step * (0.5 * np.sin(y) + 3.0 * inputs[k - 1])
    return outputs


def main():
    # C B = 3 here; beta_j C B close to 1/(m+1) makes bound (24) small.
    law = DTypeLaw([0.09, 0.07, 0.05])
    ilc = PeriodVaryingILC(LearningGrid(DESIRED_PERIOD_S, 400), StretchCompress(), law)
    print(f"bound (24): {law.bound(3.0):.3f}")
    state = ilc.initial_state(0.0)
    periods = np.random.default_rng(1).normal(DESIRED_PERIOD_S, PERIOD_STD_S, 25)
    for iteration, period_s in enumerate(periods, start=1):
        times = np.linspace(0.0, period_s, int(period_s / 0.002) + 1)
        inputs = ilc.signal_at(state, times, period_s)[:, 0]  # trial i at its pace
        outputs = run_robot(times, inputs)
        error = desired_output(times * DESIRED_PERIOD_S / period_s) - outputs  # speed
        print(
            f"trial {iteration:2d}: T = {period_s:.2f} s, max |e| = {np.abs(error).max():.4f}"
        )
        state = ilc.update(state, times, error, period_s)  # eq. (23)


if __name__ == "__main__":
    main()
