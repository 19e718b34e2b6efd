"""Simulation I on its two per-step paths, and its integrator options.

    .venv/bin/python benchmarks/sim1_paths.py [--repeats 7] [--iterations 30]
                                              [--json FILE]

1. One cell (``run_sim1``, the paper's scenario, ``--iterations`` trials, no
   files) on the C++ path (``per_step="drake"``: SymbolicVectorSystem plant,
   TrajectorySource input, one logger, the error after the trial) and on the
   Python path (the LeafSystem plant, the learner in the loop), timed
   alternately (``timing.time_alternately``: medians, the median per-pair
   ratio); their agreement, per summary field, as the largest relative
   difference over the iterations, for stretch and zero-fill; and each path's
   against a fine reference (RK3, accuracy 1e-10, the C++ path).
2. The integrator: today's error-controlled RK3 (accuracy 1e-5) against
   ``step_at_knots`` (fixed RK3 steps at the playback's knot spacing): the
   steps a run takes (the logger records one sample per step), its time, and
   each iteration's max_error against a fine reference (RK3, accuracy 1e-10),
   the largest relative deviation over the run.
3. Where a C++-path cell's time goes (cProfile, own time by function; and
   the shares of AdvanceTo, the learning update and the source's refill).
Prints Markdown tables; --json FILE also writes every figure with the run's
record (docs/results/performance.md renders from it).
"""

from __future__ import annotations

import cProfile
import io
import pstats
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from run_record import (  # noqa: E402
    Parser,
    add_json_option,
    at_least,
    check_json_path,
    write_json,
)
from timing import time_alternately  # noqa: E402

from scilc_drake.experiments.scenario_fields import with_fields
from scilc_drake.experiments.scenarios import Sim1Settings  # noqa: E402
from scilc_drake.experiments.sim1 import run_sim1  # noqa: E402

FIELDS = ("max_error", "rms_error")


def largest_relative_difference(a: dict, b: dict, field: str) -> float:
    x = np.array([r[field] for r in a["iterations"]])
    y = np.array([r[field] for r in b["iterations"]])
    return float(np.max(np.abs(x - y) / np.abs(x)))


def steps_of(trajectories: dict) -> int:
    return sum(v.size for k, v in trajectories.items() if k.startswith("time_"))


# a C++-path cell's parts in its profile: (name, file the function is in or
# "" for a C++ method, function names; cumulative time, summed)
PARTS = (
    ("advance_to", "", ("AdvanceTo",)),
    ("learning_update", "learner.py", ("_learn_from_trial",)),
    ("source_refill", "learner.py", ("playback_trajectory",)),
    ("source_refill", "", ("UpdateTrajectory",)),
)


def profile_shares(stats: pstats.Stats) -> dict[str, float]:
    """Each of PARTS' share of the profiled time (cumulative, so a part's
    callees are in it)."""
    shares = dict.fromkeys([name for name, _, _ in PARTS], 0.0)
    for (filename, _, function), (_, _, _, cumulative, _) in stats.stats.items():
        for name, file, functions in PARTS:
            in_file = Path(filename).name == file if file else filename == "~"
            if in_file and any(f in function for f in functions):
                shares[name] += cumulative / stats.total_tt
    return shares


def main() -> None:
    parser = Parser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=at_least(1), default=7)
    parser.add_argument("--iterations", type=at_least(2), default=30)
    add_json_option(parser)
    args = parser.parse_args()
    check_json_path(parser, args.json)
    base = with_fields(Sim1Settings(), iterations=args.iterations)

    print(f"| {args.iterations}-iteration cell | C++ path (s) | Python path (s) | "
          "Python / C++ |")  # fmt: skip
    print("|---|---|---|---|")
    agreement, timing, runs = {}, {}, {}
    for method in ("stretch", "zero-fill"):
        scenario = with_fields(base, method=method)
        python_s, drake_s, ratio = time_alternately(
            lambda s=scenario: run_sim1(s, per_step="python"),
            lambda s=scenario: run_sim1(s, per_step="drake"),
            args.repeats,
        )
        print(f"| {method} | {drake_s:.3f} | {python_s:.3f} | {ratio:.1f} |")
        timing[method] = {"drake_s": drake_s, "python_s": python_s, "ratio": ratio}
        python, _ = run_sim1(scenario, per_step="python")
        drake, _ = run_sim1(scenario, per_step="drake")
        runs[method] = {"python": python, "drake": drake}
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
    integrator, against_fine = [], {}
    for method in ("stretch", "zero-fill"):
        scenario = with_fields(base, method=method)
        fine, _ = run_sim1(with_fields(scenario, {"simulator.accuracy": 1e-10}))
        against_fine[method] = {
            path: {f: largest_relative_difference(fine, run, f) for f in FIELDS}
            for path, run in runs[method].items()
        }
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
            integrator.append({
                "integrator": name, "method": method,
                "step_at_knots": option is not scenario,
                "steps": steps_of(trajectories), "seconds": took,
                "max_error_vs_fine": deviation,
            })  # fmt: skip
    print("\n| method | path | " + " | ".join(f"{f} vs fine reference (largest "
          "relative deviation)" for f in FIELDS) + " |")  # fmt: skip
    print("|---|---|" + "---|" * len(FIELDS))
    for method, paths in against_fine.items():
        for path, deviations in paths.items():
            print(f"| {method} | {path} | " + " | ".join(
                f"{deviations[f]:.1e}" for f in FIELDS) + " |")  # fmt: skip

    profile = cProfile.Profile()
    run_sim1(base)
    profile.enable()
    _, trajectories = run_sim1(base)
    profile.disable()
    stream = io.StringIO()
    stats = pstats.Stats(profile, stream=stream)
    stats.sort_stats("tottime").print_stats(12)
    print("\nA C++-path cell's own time by function (cProfile):\n```")
    print("\n".join(line for line in stream.getvalue().splitlines()[6:] if line))
    print("```")
    shares = profile_shares(stats)
    print("Shares of the cell (cumulative): " + ", ".join(
        f"{name.replace('_', ' ')} {100 * share:.0f} %"
        for name, share in shares.items()))  # fmt: skip
    write_json(args.json, __file__, {
        "iterations": args.iterations,
        "repeats": args.repeats,
        "timing": timing,
        "agreement": agreement,
        "against_fine": against_fine,
        # how many times farther the paths are from the fine reference than
        # from each other (zero-fill's max_error)
        "zero_fill_fine_over_paths": against_fine["zero-fill"]["drake"]["max_error"]
        / agreement["zero-fill"]["max_error"],
        "integrator": integrator,
        "profile": {
            "seconds": stats.total_tt,
            "shares": shares,
            "steps_per_trial": steps_of(trajectories) / args.iterations,
            "refill_ms_per_trial": 1e3 * shares["source_refill"] * stats.total_tt
            / args.iterations,
        },
    })  # fmt: skip


if __name__ == "__main__":
    main()
