"""Does writing a run's files cost the same at iteration 300 as at iteration 10?

    .venv/bin/python benchmarks/long_run.py [--iterations 300] [--simulation sim2]

Runs one long run twice, with its files written (as `scilc` does) and without,
and prints the wall time per iteration around iteration 10 and around the last
(medians of five iterations each), from the progress callback's timestamps.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time

from scilc_drake.experiments.scenarios import Sim1Settings, Sim2Settings
from scilc_drake.experiments.sim1 import run_sim1
from scilc_drake.experiments.sim2 import run_sim2


def per_iteration(run, settings, out) -> list[float]:
    stamps = [time.perf_counter()]
    run(settings, progress=lambda record: stamps.append(time.perf_counter()), out=out)
    return [b - a for a, b in zip(stamps, stamps[1:], strict=False)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=300)
    parser.add_argument("--simulation", choices=["sim1", "sim2"], default="sim2")
    args = parser.parse_args()
    if args.iterations < 17:  # iterations 8-12 and the last five, apart
        parser.error("--iterations must be at least 17")
    run, schema = (run_sim1, Sim1Settings) if args.simulation == "sim1" else (
        run_sim2, Sim2Settings)  # fmt: skip
    settings = schema(iterations=args.iterations)
    if args.simulation == "sim2":
        settings.periods.schedule = "gaussian"  # Table I repeats every 20: any length
    rows = []
    for label in ("with the run's files", "without files"):
        with tempfile.TemporaryDirectory() as folder:
            durations = per_iteration(
                run, settings, folder if "with" in label else None
            )
        early = statistics.median(durations[7:12])
        late = statistics.median(durations[-5:])
        rows.append((label, early, late, sum(durations)))
    print(f"{args.simulation}, {args.iterations} iterations\n")
    print(
        "| run | s / iteration near 10 | s / iteration near the last | whole run (s) |"
    )
    print("|---|---|---|---|")
    for label, early, late, total in rows:
        print(f"| {label} | {early:.4f} | {late:.4f} | {total:.1f} |")


if __name__ == "__main__":
    main()
