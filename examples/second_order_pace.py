"""A second-order plant at many paces: where `rate` is not enough and `rate2` is.

A nonlinear mass-spring-damper (M q'' + D q' + K q + k3 q^3 = u, force in,
position out; M = 1 kg, D = 0.5 N s/m, K = 2 N/m, k3 = 1 N/m^3; a Drake
SymbolicVectorSystem) learns the force that makes q follow

    y_d(s) = 0.2 (1 - cos(2 pi s / Td)) + 0.1 (1 - cos(4 pi s / Td)) m,

starting and ending at rest, Td = 10 s, while the human's pace changes from
trial to trial (periods N(10 s, 1 s)) and within each trial (a warp of size
0.3, known before the trial: period knowledge oracle-phase). The force the
task needs is

    u* = M (r^2 y_d'' + (dr/dt) y_d') + D r y_d' + K y_d + k3 y_d^3,

r = ds/dt: its r^2 and dr/dt terms are outside the `rate` basis {1, r - 1}
and inside `rate2` {1, r - 1, r^2 - 1, dr/dt}.

The law. The plant has relative degree 2 (C B = 0: the D-type law of eq. 23
does not see u). The D-type law one derivative up (L = d^2 e / d sigma^2)
converges in the lambda-norm only: on this lightly damped plant its error
grew from iteration 1 (5.4 times in 15 trials at a constant period). So this
example brings a model-based law of its own, registered with register_law
(one class, one entry): the inverse of the plant's *linear* model along the
trial, L = M r^2 e'' + D r e' + K e (the cubic spring and the M (dr/dt) e'
term left out: the model's error, and a law sees r alone), an estimate of
u* - u; eq. (23) then moves u by beta_j of it (bound
(24) with C B = 1). The core's model-based laws (norm-optimal, gradient,
inverse: core/ilc/model_laws.py) are the other way to use a model.

    python examples/second_order_pace.py [--iterations 60] [--seeds 3] [--json FILE]

``--json FILE`` also writes the table's rows (and the command) as JSON: the
docs' numbers of this example are read from it (docs/data/examples/).
"""

import argparse
import json
import shlex
import sys
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
from pydrake.symbolic import Variable
from pydrake.systems.primitives import SymbolicVectorSystem

from scilc_drake.core.ilc import (
    DTypeLaw,
    LawContext,
    LawEntry,
    grid_derivative,
    register_law,
)
from scilc_drake.core.results import first_iteration_below
from scilc_drake.experiments.scenario_fields import with_fields
from scilc_drake.experiments.scenarios import Sim1Settings
from scilc_drake.experiments.tracking import run_tracking

MASS_KG, DAMPING_N_S_M, STIFFNESS_N_M, CUBIC_N_M3 = 1.0, 0.5, 2.0, 1.0
PERIOD_S = 10.0
BASES = ("none", "rate", "rate2")
LAW = "linear-model-inverse"


@dataclass(frozen=True)
class LinearModelInverseLaw(DTypeLaw):
    """L = M z'' r^2 + D z' r + K z on the grid (z = e, ' = d/dsigma, r =
    dsigma/dt of the trial: Td / T_i, or a known warp's rate at each point):
    the linear model's force for the error, an estimate of u* - u."""

    name: str = field(default=LAW)

    def learning_term(self, grid, aligned_signal, valid, grid_rate):
        rate = np.asarray(grid_rate, dtype=float)
        first = grid_derivative(grid, aligned_signal, valid)
        second = grid_derivative(grid, first, valid)
        error = np.asarray(aligned_signal, dtype=float).reshape(first.shape)
        return (
            MASS_KG * rate**2 * second + DAMPING_N_S_M * rate * first
            + STIFFNESS_N_M * error
        )  # fmt: skip


@dataclass
class LinearModelInverse:
    """Its scenario variant (``ilc.law: !LinearModelInverse {}``, or its name):
    the law has no settings of its own."""

    name: ClassVar[str] = LAW

    def validate(self, block: str, grid_step_s: float) -> None:
        """Nothing of its own to check."""

    def build(self, context: LawContext) -> LinearModelInverseLaw:
        return LinearModelInverseLaw(context.learning_rates)


# one registry line makes it a scenario's ilc.law
register_law(
    LawEntry(
        LinearModelInverse,
        ("error",),
        summary="the linear model's inverse along the trial "
        "(examples/second_order_pace.py)",
    )
)


def mass_spring_damper() -> SymbolicVectorSystem:
    """State [q (m), v (m/s)], input u (N), output q (m)."""
    q, v, u = Variable("q"), Variable("v"), Variable("u")
    return SymbolicVectorSystem(
        state=[q, v],
        input=[u],
        dynamics=[
            v,
            (u - DAMPING_N_S_M * v - STIFFNESS_N_M * q - CUBIC_N_M3 * q**3) / MASS_KG,
        ],
        output=[q],
    )


def desired_position(task_time_s):
    w = 2 * np.pi / PERIOD_S
    t = np.asarray(task_time_s)
    return 0.2 * (1 - np.cos(w * t)) + 0.1 * (1 - np.cos(2 * w * t))


def scenario(pace_basis: str, iterations: int, seed: int):
    return with_fields(
        Sim1Settings(),
        law=LAW,
        pace_basis=pace_basis,
        iterations=iterations,
        seed=seed,
        desired_period_s=PERIOD_S,
        period_mean_s=PERIOD_S,
        period_std_s=1.0,
        variation="warp",
        warp_size=0.3,
        period_knowledge="oracle-phase",
        integrator_accuracy=1e-7,
        # four terms from a window of five trials need more ridge than the
        # default 1e-3 (measured, 5 seeds, before the first-trials fix:
        # median tail of rate2 0.034 at 1e-2, 0.017 at 3e-2, 0.009 at 0.1;
        # rate 0.041-0.045 at all three; with it, at 0.1: 0.0035-0.0049)
        **({} if pace_basis == "none" else {"pace_ridge": 0.1}),
    )  # the paper's beta_0..beta_4


def run(pace_basis: str, iterations: int, seed: int) -> list[float]:
    summary, _ = run_tracking(
        mass_spring_damper(),
        desired_position,
        scenario(pace_basis, iterations, seed),
        initial_state=[0.0, 0.0],
        name="mass_spring_damper",
        system_CB=1.0,  # the law estimates u* - u itself: bound (24) with C B = 1
    )
    return [r["max_error"] for r in summary["iterations"]]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=60)
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--json", metavar="FILE", help="also write the rows as JSON")
    args = parser.parse_args()
    if args.iterations < 1 or args.seeds < 1:
        parser.error("--iterations and --seeds must be at least 1")
    print(
        "| pace_basis | seed | max_error, iteration 1 (m) | <= 5 % from | median of "
        "the last 10 / iteration 1 |"
    )
    print("|---|---|---|---|---|")
    rows = []
    for pace_basis in BASES:
        for seed in range(args.seeds):
            errors = run(pace_basis, args.iterations, seed)
            converged = first_iteration_below(errors, 0.05) or "never"
            tail = np.median(errors[-10:]) / errors[0]
            print(
                f"| {pace_basis} | {seed} | {errors[0]:.3g} | {converged} | {tail:.3g} |"
            )
            rows.append(
                {"pace_basis": pace_basis, "seed": seed, "first_max_error": errors[0],
                 "below_5pct_from": first_iteration_below(errors, 0.05),
                 "tail_ratio": float(tail), "iterations": len(errors)}
            )  # fmt: skip
    if args.json:
        command = shlex.join(["python", "examples/second_order_pace.py", *sys.argv[1:]])
        with open(args.json, "w") as out:
            json.dump({"command": command, "rows": rows}, out, indent=1)
            out.write("\n")


if __name__ == "__main__":
    main()
