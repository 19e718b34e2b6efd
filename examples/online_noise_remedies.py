"""What mends the online phase under a noisy force sensor (the Panda).

The robustness study's "all online" row (warp 0.3, the phase estimated
online, the low sensor noise: 4 % of the first peak force, a bias of half
that, 200 Hz, no filter) with the phase method, and the same with remedies:
a low-pass in the sensor, a slower phase tracker, the Q-filter. Prints the
tail (median of the last 10 iterations over iteration 1) and the largest
online phase error.

    python examples/online_noise_remedies.py [--iterations 20] [--remedy NAME ...]

Runs on the project's engine (dask.distributed), two worker processes.
"""

import argparse
import sys

import numpy as np

from scilc_drake.core.results import write_printed_table
from scilc_drake.studies.engine import run_parallel

REMEDIES = {
    "none": {},
    "tracker alpha 0.08": {"online_phase.alpha": 0.08},
    "sensor low-pass 10 Hz": {"force_sensor.lowpass_hz": 10.0},
    "low-pass 10 Hz + alpha 0.08": {
        "force_sensor.lowpass_hz": 10.0,
        "online_phase.alpha": 0.08,
    },
    "low-pass 10 Hz + Q-filter 2 Hz": {
        "force_sensor.lowpass_hz": 10.0,
        "q_filter_cutoff_hz": 2.0,
    },
}


def one_run(job):
    name, iterations = job
    from scilc_drake.experiments.scenario_fields import with_fields
    from scilc_drake.experiments.scenario_files import load_scenario
    from scilc_drake.experiments.sim2 import run_sim2
    from scilc_drake.studies.robustness import disturbance

    # the study's row, as studies/robustness.yaml sets it on the Panda
    study_row = disturbance("panda", "all online (warp 0.3, online phase, noise low)")
    settings = with_fields(
        load_scenario("sim2", "panda_circle"),
        {**study_row, **REMEDIES[name]},
        method="phase",
        iterations=iterations,
    )
    summary, _ = run_sim2(settings)
    records = summary["iterations"]
    errors = [r["max_error"] for r in records]
    online = max(r["online_phase_error_s"] for r in records[1:])
    return float(np.median(errors[-10:]) / errors[0]), online


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--iterations", type=int, default=20)
    parser.add_argument(
        "--remedy", choices=list(REMEDIES), action="append",
        help="run only this remedy (repeatable; default: all)",
    )  # fmt: skip
    parser.add_argument(
        "--out", default=None, help="also write the table to this Markdown file"
    )
    args = parser.parse_args()
    if args.iterations < 2:  # the first trial plays at Td: nothing estimated yet
        parser.error("--iterations must be at least 2")
    jobs = [(name, args.iterations) for name in args.remedy or REMEDIES]
    finished = dict(run_parallel(one_run, jobs, workers=2))
    lines = [
        "| remedy | tail / iteration 1 | largest online phase error (s) |",
        "|---|---|---|",
    ]
    for job in jobs:
        tail, online = finished[job]
        lines.append(f"| {job[0]} | {tail:.3g} | {online:.3g} |")
    print("\n".join(lines))
    if args.out:
        write_printed_table(args.out, lines, sys.argv)


if __name__ == "__main__":
    main()
