"""Speed of scilc-drake against a plain SciPy model, with accuracy checked.

    .venv/bin/python benchmarks/benchmark.py [--repeats 5] [--reproduce]

Times (median of --repeats runs, after one warm-up):
- one 10 s Simulation II trial of the Drake diagram (simulation only, the
  diagram built once) and of benchmarks/scipy_arm.py (one solve_ivp call);
  each one's largest end-effector error against a fine SciPy reference
  (DOP853, rtol 1e-12), their largest difference, real-time factors, ratio;
- a whole Simulation II ILC iteration (trial + learning update) and a
  Simulation I iteration, from 10-iteration runs;
- with --reproduce, the full `scilc reproduce` (a subprocess).
Prints a Markdown table.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import scipy_arm  # noqa: E402

from scilc_drake.experiment import run_trials  # noqa: E402
from scilc_drake.sim1 import Sim1Settings, run_sim1  # noqa: E402
from scilc_drake.sim2 import (  # noqa: E402
    Sim2Settings,
    build_sim2_diagram,
    end_effector_positions,
    run_sim2,
    start_configuration,
)

PERIOD_S = 10.0


def median_time(function, repeats: int) -> tuple[float, object]:
    result = function()  # warm-up (imports, first-call costs)
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        result = function()
        times.append(time.perf_counter() - started)
    return statistics.median(times), result


def drake_trial_factory(settings: Sim2Settings):
    """A function that runs one trial of a diagram built once; returns (t, X)."""
    parts = build_sim2_diagram(settings, max_period_s=1.01 * PERIOD_S)  # as run_sim2
    simulator = settings.make_simulator(parts.diagram)
    q0 = start_configuration(settings, parts.kinematics)

    def reset(context):
        plant_context = parts.plant.GetMyMutableContextFromRoot(context)
        parts.plant.SetPositions(plant_context, q0)
        parts.plant.SetVelocities(plant_context, np.zeros(2))
        parts.force_filter.GetMyMutableContextFromRoot(context).SetContinuousState(
            np.zeros(2)
        )

    learner_context = parts.learner.GetMyMutableContextFromRoot(
        simulator.get_mutable_context()
    )
    first_learned = parts.learner.learning_state(learner_context)

    def one_trial():
        # Every repetition is trial 1: put the learner back to its first state.
        parts.learner.set_learning_state(learner_context, first_learned)
        (trial,) = run_trials(
            parts.diagram, simulator, parts.learner, parts.loggers, [PERIOD_S], reset
        )
        return trial.times("state"), end_effector_positions(
            parts.kinematics, trial.values("state")
        )

    return one_trial, q0


def largest_error(times, X, reference_solution) -> float:
    X_reference = np.array(
        [scipy_arm.forward_kinematics(y[:2]) for y in reference_solution.sol(times).T]
    )
    return float(np.abs(X - X_reference).max())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument(
        "--reproduce", action="store_true", help="also time scilc reproduce"
    )
    args = parser.parse_args()

    settings = Sim2Settings()
    drake_trial, q0 = drake_trial_factory(settings)
    reference = scipy_arm.run_trial(
        settings, q0, PERIOD_S, rtol=1e-12, atol=1e-14, method="DOP853"
    )
    drake_s, (drake_times, drake_X) = median_time(drake_trial, args.repeats)
    drake_error = largest_error(drake_times, drake_X, reference)

    def scipy_at(rtol):
        seconds, solution = median_time(
            lambda: scipy_arm.run_trial(
                settings, q0, PERIOD_S, rtol=rtol, atol=rtol * 1e-3
            ),
            args.repeats,
        )
        X = np.array([scipy_arm.forward_kinematics(y[:2]) for y in solution.y.T])
        return rtol, seconds, solution, largest_error(solution.t, X, reference)

    # Matched accuracy: the loosest SciPy tolerance whose error is no larger than
    # the diagram's (a tighter one would only cost SciPy time).
    candidates = []
    for rtol in (1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8):
        candidates.append(scipy_at(rtol))
        if candidates[-1][3] <= drake_error:
            break
    rtol, scipy_s, scipy_solution, scipy_error = candidates[-1]
    scipy_at_drake = np.array(
        [scipy_arm.forward_kinematics(y[:2]) for y in scipy_solution.sol(drake_times).T]
    )
    difference = float(np.abs(drake_X - scipy_at_drake).max())

    iterations = 10
    sim2_s, _ = median_time(
        lambda: run_sim2(Sim2Settings(iterations=iterations)), max(1, args.repeats // 2)
    )
    sim1_s, _ = median_time(
        lambda: run_sim1(Sim1Settings(iterations=iterations)), max(1, args.repeats // 2)
    )

    print(f"Simulation II trial: {PERIOD_S:.0f} s, median of {args.repeats} runs\n")
    print(
        "| what | wall time (s) | real-time factor | largest error vs fine reference (m) |"
    )
    print("|---|---|---|---|")
    print(
        f"| Drake diagram, one trial | {drake_s:.3f} | {PERIOD_S / drake_s:.1f} "
        f"| {drake_error:.2e} |"
    )
    for other_rtol, seconds, _, error in candidates[:-1]:
        print(
            f"| SciPy RK45 rtol {other_rtol:g} (less accurate than the diagram) "
            f"| {seconds:.3f} | {PERIOD_S / seconds:.1f} | {error:.2e} |"
        )
    print(
        f"| SciPy RK45 rtol {rtol:g} (matched accuracy) | {scipy_s:.3f} "
        f"| {PERIOD_S / scipy_s:.1f} | {scipy_error:.2e} |"
    )
    print(
        f"\nDrake / SciPy wall-time ratio at matched accuracy: {drake_s / scipy_s:.2f}"
    )
    print(f"Largest end-effector difference Drake vs SciPy: {difference:.2e} m\n")
    print(
        "| whole iteration (trial + update), 10-iteration runs | wall time per iteration (s) |"
    )
    print("|---|---|")
    print(f"| Simulation II | {sim2_s / iterations:.3f} |")
    print(f"| Simulation I | {sim1_s / iterations:.3f} |")
    if args.reproduce:
        with tempfile.TemporaryDirectory() as folder:
            scilc = Path(sys.executable).with_name("scilc")
            started = time.perf_counter()
            subprocess.run(
                [str(scilc), "reproduce", "--out", folder, "--quiet"], check=True
            )
            print(
                f"| scilc reproduce (whole run, once) | {time.perf_counter() - started:.1f} |"
            )


if __name__ == "__main__":
    main()
