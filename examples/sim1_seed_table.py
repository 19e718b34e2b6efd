"""Simulation I for seeds 0-2 and every method x variation: the convergence table.

Prints, per run, the iteration at which max_error first falls to 5 % of
iteration 1's and the median of the last 10 iterations' max_error over
iteration 1's. Runs the four pairs in parallel processes.

    python examples/sim1_seed_table.py [--iterations 60] [--seeds 0 1 2]
"""

import argparse
from itertools import product

from scilc_drake.core.metrics import first_at_or_below, tail_ratio
from scilc_drake.experiments.scenario_fields import with_fields
from scilc_drake.experiments.sim1 import Sim1Settings, run_sim1
from scilc_drake.studies.engine import run_parallel


def one_run(job):
    method, variation, seed, iterations = job
    summary, _ = run_sim1(
        with_fields(
            Sim1Settings(),
            method=method,
            variation=variation,
            iterations=iterations,
            seed=seed,
        )
    )
    errors = [r["max_error"] for r in summary["iterations"]]
    return job, first_at_or_below(errors), tail_ratio(errors)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--iterations", type=int, default=60)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    args = parser.parse_args()
    jobs = [
        (method, variation, seed, args.iterations)
        for method, variation, seed in product(
            ["stretch", "zero-fill"], ["speed", "truncation"], args.seeds
        )
    ]
    print(
        "| method | variation | seed | first iteration <= 5 % | median last 10 / first |"
    )
    print("|---|---|---|---|---|")
    # on the project's engine (dask.distributed), two worker processes
    finished = dict(run_parallel(one_run, jobs, workers=2))
    for job in jobs:
        (method, variation, seed, _), first, ratio = finished[job]
        print(f"| {method} | {variation} | {seed} | {first or 'never'} | {ratio:.4f} |")


if __name__ == "__main__":
    main()
