"""Simulation I on its two per-step paths, and its integrator options.

    .venv/bin/python benchmarks/sim1_paths.py [--repeats 7] [--iterations 30]

1. One cell (``run_sim1``, the paper's scenario, ``--iterations`` trials, no
   files) on the C++ path (``per_step="drake"``: SymbolicVectorSystem plant,
   TrajectorySource input, one logger, the error after the trial) and on the
   Python path (the LeafSystem plant, the learner in the loop), timed
   alternately (``timing.time_alternately``: medians, the median per-pair
   ratio); their agreement, per summary field, as the largest relative
   difference over the iterations, for stretch and zero-fill.
2. The integrator: today's error-controlled RK3 (accuracy 1e-5) against
   ``step_at_knots`` (fixed RK3 steps at the playback's knot spacing): the
   steps a run takes (the logger records one sample per step), its time, and
   each iteration's max_error against a fine reference (RK3, accuracy 1e-10),
   the largest relative deviation over the run.
3. Where a C++-path cell's time goes (cProfile, own time by function).
Prints Markdown tables.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from timing import time_alternately  # noqa: E402

from scilc_drake.experiments.scenarios import Sim1Settings, with_fields  # noqa: E402
from scilc_drake.experiments.sim1 import run_sim1  # noqa: E402

FIELDS = ("max_error", "rms_error")


def largest_relative_difference(a: dict, b: dict, field: str) -> float:
    x = np.array([r[field] for r in a["iterations"]])
    y = np.array([r[field] for r in b["iterations"]])
    return float(np.max(np.abs(x - y) / np.abs(x)))


def steps_of(trajectories: dict) -> int:
    return sum(v.size for k, v in trajectories.items() if k.startswith("time_"))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--iterations", type=int, default=30)
    args = parser.parse_args()
    base = with_fields(Sim1Settings(), iterations=args.iterations)

    print(f"| {args.iterations}-iteration cell | C++ path (s) | Python path (s) | "
          "Python / C++ |")  # fmt: skip
    print("|---|---|---|---|")
    agreement = {}
    for method in ("stretch", "zero-fill"):
        scenario = with_fields(base, method=method)
        python_s, drake_s, ratio = time_alternately(
            lambda s=scenario: run_sim1(s, per_step="python"),
            lambda s=scenario: run_sim1(s, per_step="drake"),
            args.repeats,
        )
        print(f"| {method} | {drake_s:.3f} | {python_s:.3f} | {ratio:.1f} |")
        python, _ = run_sim1(scenario, per_step="python")
        drake, _ = run_sim1(scenario, per_step="drake")
        agreement[method] = {
            f: largest_relative_difference(python, drake, f) for f in FIELDS
        }
    print("\n| method | " + " | ".join(f"{f}: largest relative difference"
          for f in FIELDS) + " |")  # fmt: skip
    print("|---|" + "---|" * len(FIELDS))
    for method, differences in agreement.items():
        print(f"| {method} | " + " | ".join(f"{differences[f]:.1e}" for f in FIELDS)
              + " |")  # fmt: skip

    print("\n| integrator | method | steps in the run | time (s) | max_error vs "
          "fine reference (largest relative deviation) |")  # fmt: skip
    print("|---|---|---|---|---|")
    for method in ("stretch", "zero-fill"):
        scenario = with_fields(base, method=method)
        fine, _ = run_sim1(with_fields(scenario, {"simulator.accuracy": 1e-10}))
        for name, option in (
            ("RK3, accuracy 1e-5 (default)", scenario),
            ("RK3 at the knots (step_at_knots)", with_fields(scenario, step_at_knots=True)),
        ):  # fmt: skip
            started = time.perf_counter()
            summary, trajectories = run_sim1(option)
            took = time.perf_counter() - started
            deviation = largest_relative_difference(fine, summary, "max_error")
            print(f"| {name} | {method} | {steps_of(trajectories)} | {took:.3f} | "
                  f"{deviation:.1e} |")  # fmt: skip

    profile = cProfile.Profile()
    run_sim1(base)
    profile.enable()
    run_sim1(base)
    profile.disable()
    stream = io.StringIO()
    pstats.Stats(profile, stream=stream).sort_stats("tottime").print_stats(12)
    print("\nA C++-path cell's own time by function (cProfile):\n```")
    print("\n".join(line for line in stream.getvalue().splitlines()[6:] if line))
    print("```")


if __name__ == "__main__":
    main()
