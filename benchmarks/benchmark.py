"""Speed of scilc-drake against a plain SciPy model, with accuracy checked.

    .venv/bin/python benchmarks/benchmark.py [--repeats 9] [--reproduce]
                                             [--json FILE]

One 10 s Simulation II trial, the scenario's defaults:
- the Drake diagram (built once; the timed part is `simulate_trial`: reset,
  Initialize, AdvanceTo, read the logs; no learning update) and
  benchmarks/scipy_arm.py (one solve_ivp call, RK45), each one's largest
  end-effector error against a fine SciPy reference (DOP853, rtol 1e-12);
- SciPy at matched accuracy: the loosest rtol on a fine ladder (1, 2, 3 and 5
  per decade) whose error is no larger than the diagram's;
- the two timed alternately, --repeats pairs after a warm-up, so a machine
  whose speed drifts slows both alike; medians of each and the median of the
  per-pair ratios; steps and derivative evaluations of each.
Also a whole Simulation II ILC iteration (trial + learning update) and a
Simulation I iteration from 10-iteration runs, and with --reproduce the full
`scilc reproduce` and a 30-iteration `scilc sim2` (subprocesses, the command
line as a user runs it). Prints Markdown tables; --json FILE also writes every
figure with the run's record (docs/results/performance.md renders from it).
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import scipy_arm  # noqa: E402
from run_record import (  # noqa: E402
    Parser,
    add_json_option,
    at_least,
    check_json_path,
    write_json,
)
from timing import SCIPY_LADDER, time_alternately, trial_figures  # noqa: E402

from scilc_drake.experiments.experiment import simulate_trial, trial_configuration  # noqa: E402
from scilc_drake.experiments.scenario_fields import with_fields  # noqa: E402
from scilc_drake.experiments.sim1 import Sim1Settings, run_sim1  # noqa: E402
from scilc_drake.experiments.sim2 import (  # noqa: E402
    Sim2Experiment,
    Sim2Settings,
    end_effector_positions,
    run_sim2,
)

PERIOD_S = 10.0
COMMAND_ITERATIONS = 30  # the command line's run: scilc sim2 --iterations 30


def median_time(function, repeats: int) -> tuple[float, object]:
    result = function()  # warm-up (imports, first-call costs)
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        result = function()
        times.append(time.perf_counter() - started)
    return statistics.median(times), result


def drake_trial_factory(settings: Sim2Settings):
    """A function that simulates one trial of a diagram built once.

    Returns (trial function -> (t, plant states), q0, the simulator).
    """
    experiment = Sim2Experiment.build(settings)
    parts, simulator = experiment.parts, experiment.simulator
    q0 = experiment.start_positions
    reset = experiment.reset_physical_state
    config = trial_configuration(simulator)

    def one_trial():
        signals = simulate_trial(
            parts.diagram,
            simulator,
            parts.learner,
            parts.loggers,
            PERIOD_S,
            reset,
            config,
        )
        return signals["state"]

    def end_effector(states):
        return end_effector_positions(parts.kinematics, states)

    return one_trial, end_effector, q0, simulator


def largest_error(times, X, reference_solution) -> float:
    X_reference = np.array(
        [scipy_arm.forward_kinematics(y[:2]) for y in reference_solution.sol(times).T]
    )
    return float(np.abs(X - X_reference).max())


def learning_accuracy(iterations: int) -> list[tuple[int, float, float]]:
    """The default run against a fine-step run of the same scenario.

    For each iteration: (i, the largest end-effector difference (m) at the
    default run's logged times, the fine run interpolated there; the difference
    of the iteration's max_error). The fine run: accuracy 1e-9, steps <= 1 ms.
    """
    default_summary, default = run_sim2(Sim2Settings(iterations=iterations))
    fine_summary, fine = run_sim2(
        with_fields(
            Sim2Settings(),
            iterations=iterations,
            integrator_accuracy=1e-9,
            max_step_s=1e-3,
        )
    )
    rows = []
    for i in range(1, iterations + 1):
        times, X = default[f"time_{i:03d}"], default[f"X_{i:03d}"]
        fine_times, fine_X = fine[f"time_{i:03d}"], fine[f"X_{i:03d}"]
        fine_at = np.column_stack(
            [np.interp(times, fine_times, fine_X[:, k]) for k in range(2)]
        )
        rows.append(
            (
                i,
                float(np.abs(X - fine_at).max()),
                abs(
                    default_summary["iterations"][i - 1]["max_error"]
                    - fine_summary["iterations"][i - 1]["max_error"]
                ),
            )
        )
    return rows


def command_seconds(arguments: list[str]) -> float:
    """Wall time of ``scilc ARGUMENTS --out TMP --quiet`` as a subprocess."""
    scilc = Path(sys.executable).with_name("scilc")
    with tempfile.TemporaryDirectory() as folder:
        started = time.perf_counter()
        subprocess.run([str(scilc), *arguments, "--out", folder, "--quiet"], check=True)
        return time.perf_counter() - started


def main() -> None:
    parser = Parser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=at_least(1), default=9)
    parser.add_argument(
        "--reproduce",
        action="store_true",
        help="also time scilc reproduce and a 30-iteration scilc sim2",
    )
    parser.add_argument(
        "--accuracy-iterations",
        type=at_least(0),
        default=0,
        help="also compare this many learning iterations with a fine-step run",
    )
    add_json_option(parser)
    args = parser.parse_args()
    check_json_path(parser, args.json)

    settings = Sim2Settings()
    drake_trial, end_effector, q0, simulator = drake_trial_factory(settings)
    reference = scipy_arm.run_trial(
        settings, q0, PERIOD_S, rtol=1e-12, atol=1e-14, method="DOP853"
    )
    drake_times, drake_states = drake_trial()
    drake_X = end_effector(drake_states)
    drake_error = largest_error(drake_times, drake_X, reference)
    integrator = simulator.get_integrator()
    drake_steps = integrator.get_num_steps_taken()
    drake_evaluations = integrator.get_num_derivative_evaluations()

    def scipy_trial(rtol):
        return scipy_arm.run_trial(settings, q0, PERIOD_S, rtol=rtol, atol=rtol * 1e-3)

    def scipy_error(solution):
        X = np.array([scipy_arm.forward_kinematics(y[:2]) for y in solution.y.T])
        return largest_error(solution.t, X, reference)

    # Matched accuracy: the loosest SciPy tolerance whose error is no larger than
    # the diagram's (a tighter one would only cost SciPy time).
    looser = []
    for rtol in SCIPY_LADDER:
        solution = scipy_trial(rtol)
        error = scipy_error(solution)
        if error <= drake_error:
            break
        looser.append((rtol, error))
    scipy_at_drake = np.array(
        [scipy_arm.forward_kinematics(y[:2]) for y in solution.sol(drake_times).T]
    )
    difference = float(np.abs(drake_X - scipy_at_drake).max())

    # Alternate the two, so that a drift in the machine's speed slows both alike.
    drake_s, scipy_s, ratio = time_alternately(
        drake_trial, lambda: scipy_trial(rtol), args.repeats
    )

    iterations = 10
    whole_runs = max(1, args.repeats // 3)
    sim2_s, _ = median_time(
        lambda: run_sim2(Sim2Settings(iterations=iterations)), whole_runs
    )
    sim1_s, _ = median_time(
        lambda: run_sim1(Sim1Settings(iterations=iterations)), whole_runs
    )

    print(
        f"Simulation II trial: {PERIOD_S:.0f} s, medians of {args.repeats} "
        "alternating runs\n"
    )
    print(
        "| what | wall time (s) | real-time factor | steps | derivative evaluations "
        "| largest error vs fine reference (m) |"
    )
    print("|---|---|---|---|---|---|")
    print(
        f"| Drake diagram, one trial | {drake_s:.4f} | {PERIOD_S / drake_s:.0f} "
        f"| {drake_steps} | {drake_evaluations} | {drake_error:.2e} |"
    )
    print(
        f"| SciPy RK45 rtol {rtol:g} (matched accuracy) | {scipy_s:.4f} "
        f"| {PERIOD_S / scipy_s:.0f} | {len(solution.t) - 1} | {solution.nfev} "
        f"| {scipy_error(solution):.2e} |"
    )
    if looser:
        other_rtol, other_error = looser[-1]
        print(
            f"\n(SciPy's next looser rtol, {other_rtol:g}, has error "
            f"{other_error:.2e} m: less accurate than the diagram.)"
        )
    print(
        f"\nDrake / SciPy wall-time ratio at matched accuracy: {ratio:.2f} "
        "(median of the per-pair ratios)"
    )
    print(f"Largest end-effector difference Drake vs SciPy: {difference:.2e} m\n")
    print(
        "| whole iteration (trial + update), 10-iteration runs | wall time per iteration (s) |"
    )
    print("|---|---|")
    print(f"| Simulation II | {sim2_s / iterations:.3f} |")
    print(f"| Simulation I | {sim1_s / iterations:.3f} |")
    figures = {
        **trial_figures(
            PERIOD_S,
            args.repeats,
            (drake_s, drake_steps, drake_evaluations, drake_error),
            (rtol, scipy_s, solution, scipy_error(solution)),
            looser,
            ratio,
            difference,
        ),  # fmt: skip
        "whole_iteration": {
            "iterations": iterations,
            "runs": whole_runs,
            "sim2_s": sim2_s / iterations,
            "sim1_s": sim1_s / iterations,
        },
        "reproduce_s": None,
        "command_line": None,
        "accuracy": None,
    }
    if args.reproduce:
        reproduce_s = command_seconds(["reproduce"])
        print(f"| scilc reproduce (whole run, once) | {reproduce_s:.1f} |")
        runs = [
            command_seconds(["sim2", "--iterations", str(COMMAND_ITERATIONS)])
            for _ in range(3)
        ]
        print(
            f"| scilc sim2 --iterations {COMMAND_ITERATIONS} (whole command, median "
            f"of 3; per iteration) | {statistics.median(runs) / COMMAND_ITERATIONS:.3f} |"
        )
        print(
            f"\nscilc sim2 --iterations {COMMAND_ITERATIONS}: "
            + ", ".join(f"{run:.2f}" for run in runs)
            + " s"
        )
        figures["reproduce_s"] = reproduce_s
        figures["command_line"] = {
            "command": f"scilc sim2 --iterations {COMMAND_ITERATIONS}",
            "iterations": COMMAND_ITERATIONS,
            "runs_s": runs,
            "median_s": statistics.median(runs),
            "fastest_s": min(runs),
            "slowest_s": max(runs),
        }

    if args.accuracy_iterations > 0:
        rows = learning_accuracy(args.accuracy_iterations)
        figures["accuracy"] = [
            {"iteration": i, "x_difference_m": d, "max_error_difference_m": e}
            for i, d, e in rows
        ]
        print(
            "\n| iteration | largest X difference to the fine run (m) "
            "| max_error difference (m) |"
        )
        print("|---|---|---|")
        for i, difference, max_error_difference in rows:
            print(f"| {i} | {difference:.2e} | {max_error_difference:.2e} |")
        print(
            f"\nOver {len(rows)} iterations: X within "
            f"{max(row[1] for row in rows):.2e} m of the fine run, max_error within "
            f"{max(row[2] for row in rows):.2e} m."
        )
    write_json(args.json, __file__, figures)


if __name__ == "__main__":
    main()
