"""Simulation II for every law x method (speed variation, Table I periods).

Prints the iteration at which max_error and max_force first fall to 5 % of
iteration 1's, the final values, the bound (24) and the wall time per trial.
The model-based laws (norm-optimal, gradient, inverse) run with their own
update, m = 0 and beta = 1; the others with the scenario's memory and betas.

    python examples/sim2_law_table.py [--iterations 30] [--scenario FILE.yaml]

With --scenario (e.g. scenarios/panda_circle.yaml) the table is of that
scenario; the paper's Simulation II otherwise.
"""

import argparse
import sys
import time
from itertools import product

from scilc_drake.core.ilc import MODEL_BASED_LAWS
from scilc_drake.core.metrics import first_at_or_below
from scilc_drake.core.results import write_printed_table
from scilc_drake.experiments.scenario_files import load_scenario
from scilc_drake.experiments.scenarios import SIM2_LAWS
from scilc_drake.experiments.sim2 import run_sim2
from scilc_drake.studies.engine import run_parallel


def one_run(job):
    law, method, iterations, scenario = job
    settings = load_scenario("sim2", scenario)
    settings.ilc.law, settings.ilc.method, settings.iterations = law, method, iterations
    if law in MODEL_BASED_LAWS:  # their own update: m = 0, beta = 1
        settings.ilc.memory_m, settings.ilc.learning_rates = 0, [1.0]
    started = time.perf_counter()
    summary, _ = run_sim2(settings)
    wall_per_trial = (time.perf_counter() - started) / iterations
    records = summary["iterations"]
    errors = [r["max_error"] for r in records]
    forces = [r["max_force"] for r in records]
    return (
        job,
        first_at_or_below(errors),
        first_at_or_below(forces),
        errors[-1],
        forces[-1],
        summary["bound_24"],
        wall_per_trial,
    )


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--iterations", type=int, default=30)
    parser.add_argument("--scenario", default=None, help="a Simulation II scenario")
    parser.add_argument(
        "--out", default=None, help="also write the table to this Markdown file"
    )
    args = parser.parse_args()
    jobs = list(
        product(SIM2_LAWS, ["stretch", "zero-fill"], [args.iterations], [args.scenario])
    )
    lines = [
        "| law | method | max_error <= 5 % at | max_force <= 5 % at | final max_error (m) "
        "| final max_force (N) | bound (24) | wall s / trial |",
        "|---|---|---|---|---|---|---|---|",
    ]
    # on the project's engine (dask.distributed), two worker processes
    finished = dict(run_parallel(one_run, jobs, workers=2))
    for job in jobs:
        (law, method, *_), e5, f5, e, f, bound, wall = finished[job]
        lines.append(
            f"| {law} | {method} | {e5 or 'never'} | {f5 or 'never'} | {e:.3g} "
            f"| {f:.3g} | {'-' if bound is None else f'{bound:.4f}'} | {wall:.2f} |"
        )
    print("\n".join(lines))
    if args.out:
        write_printed_table(args.out, lines, sys.argv)


if __name__ == "__main__":
    main()
