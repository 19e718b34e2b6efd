"""Your own system: ILC with trials of varying length on any Drake system.

A motor's speed (a Drake LinearSystem: J dw/dt = -b w + u, torque in, speed
out; J = 1 kg m^2, b = 0.2 N m s) learns the torque that makes it follow
y_d(t) = 0.3 (sin(2 pi t / Td) + 0.5 sin(4 pi t / Td)) rad/s, while each
trial runs at another pace (Gaussian periods around Td = 4 s, 0.2 s), with
the paper's stretch alignment and with zero-fill, the paper's learning rates
(C B = 1 / J = 1: bound (24) 0.2). The same trial loop, alignments, laws,
checkpoints and files as `scilc sim1`.

    python examples/own_system.py [--iterations 30] [--out results/own_system]
"""

import argparse

import numpy as np
from pydrake.systems.primitives import LinearSystem

from scilc_drake.core.results import first_iteration_below
from scilc_drake.experiments.scenario_fields import with_fields
from scilc_drake.experiments.scenarios import Sim1Settings
from scilc_drake.experiments.tracking import run_tracking

INERTIA_KG_M2, FRICTION_N_M_S = 1.0, 0.2
PERIOD_S = 4.0


def motor() -> LinearSystem:
    """x = y = w (rad/s), u = torque (N m)."""
    return LinearSystem(
        A=[[-FRICTION_N_M_S / INERTIA_KG_M2]],
        B=[[1.0 / INERTIA_KG_M2]],
        C=[[1.0]],
        D=[[0.0]],
    )


def desired_speed(task_time_s):
    w = 2 * np.pi / PERIOD_S
    t = np.asarray(task_time_s)
    return 0.3 * (np.sin(w * t) + 0.5 * np.sin(2 * w * t))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=30)
    parser.add_argument("--out", default=None, help="write each run's files here")
    args = parser.parse_args()
    print(
        "| method | max_error, iteration 1 (rad/s) | <= 5 % at | median of the last 10"
        " / iteration 1 | bound (24) |"
    )
    print("|---|---|---|---|---|")
    for method in ("stretch", "zero-fill"):
        scenario = with_fields(
            Sim1Settings(),
            method=method,
            iterations=args.iterations,
            desired_period_s=PERIOD_S,
            period_mean_s=PERIOD_S,
            period_std_s=0.2,
            integrator_accuracy=1e-6,
        )  # the paper's beta_0..beta_4 = 0.2, 0.18, 0.16, 0.14, 0.12
        summary, _ = run_tracking(
            motor(),
            desired_speed,
            scenario,
            initial_state=[0.0],
            name="motor",
            system_CB=1.0 / INERTIA_KG_M2,
            out=None if args.out is None else f"{args.out}/{method}",
        )
        errors = [r["max_error"] for r in summary["iterations"]]
        converged = first_iteration_below(errors, 0.05) or "never"
        tail = np.median(errors[-10:]) / errors[0]
        print(
            f"| {method} | {errors[0]:.3g} | {converged} | {tail:.3g} "
            f"| {summary['bound_24']:.3g} |"
        )


if __name__ == "__main__":
    main()
