"""Speed of a 7-DOF arm in the diagram against Pinocchio + SciPy, accuracy checked.

    .venv/bin/python benchmarks/panda_benchmark.py [--repeats 9] [--profile]
                                                   [--json FILE]

One 10 s Simulation II trial of ``scenarios/panda_circle.yaml`` at the
scenario's accuracy (RK3, accuracy 1e-3, steps of at most 0.1 s):
- the Drake diagram (built once; the timed part is ``simulate_trial``: reset,
  Initialize, AdvanceTo, read the logs) and benchmarks/pinocchio_arm.py (one
  solve_ivp RK45 call on Pinocchio's dynamics), each one's largest
  end-effector error against a fine reference (the Pinocchio model, DOP853,
  rtol 1e-12);
- SciPy at matched accuracy: the loosest rtol on a 1-2-3-5 ladder whose error
  is no larger than the diagram's;
- timed alternately, --repeats pairs after a warm-up; medians and the median of
  the per-pair ratios; steps and derivative evaluations of each.
Also one whole iteration from the command line's path (trial + learning +
files), and with --profile where the diagram's time goes (pyinstrument).
--json FILE: every figure, with the run's record (docs/results/performance.md
renders from it). Needs the extras 'robots' (example-robot-data) and 'bench'
(pin).
"""

from __future__ import annotations

import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import pinocchio_arm  # noqa: E402
from run_record import (  # noqa: E402
    Parser,
    add_json_option,
    at_least,
    check_json_path,
    write_json,
)
from timing import SCIPY_LADDER, time_alternately, trial_figures  # noqa: E402

from scilc_drake.experiments.experiment import simulate_trial, trial_configuration  # noqa: E402
from scilc_drake.experiments.scenario_files import load_scenario  # noqa: E402
from scilc_drake.experiments.sim2 import (  # noqa: E402
    Sim2Experiment,
    end_effector_positions,
    run_sim2,
)
from scilc_drake.systems.robot import example_robot_data_folder  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
SCENARIO = REPO / "scenarios" / "panda_circle.yaml"
PERIOD_S = 10.0


def drake_trial_factory(settings):
    experiment = Sim2Experiment.build(settings)
    config = trial_configuration(experiment.simulator)

    def one_trial():
        signals = simulate_trial(
            experiment.diagram,
            experiment.simulator,
            experiment.learner,
            experiment.loggers,
            PERIOD_S,
            experiment.reset_physical_state,
            config,
        )
        return signals["state"]

    return experiment, one_trial


def largest_error(times, X, arm, reference_solution) -> float:
    X_reference = pinocchio_arm.end_effector_positions(
        arm, reference_solution.sol(times).T
    )
    return float(np.abs(X - X_reference).max())


def _frame_name(frame) -> str:
    if frame.function == "[self]":
        return "[self]"
    name = (
        f"{frame.class_name}.{frame.function}" if frame.class_name else frame.function
    )
    if frame.file_path_short in (None, "<built-in>"):
        return name
    return f"{name} ({Path(frame.file_path_short).name}:{frame.line_no})"


def profile_tree(frame, total: float, depth: int, smallest: float = 0.01) -> list:
    """A pyinstrument frame's children as [{name, share, children}], each share a
    fraction of ``total``; down to ``depth`` levels, the ones >= ``smallest``."""
    rows = []
    for child in sorted(frame.children, key=lambda c: -c.time):
        share = child.time / total
        if share < smallest:
            continue
        rows.append(
            {
                "name": _frame_name(child),
                "share": share,
                "children": profile_tree(child, total, depth - 1, smallest)
                if depth > 1
                else [],
            }
        )
    return rows


def where_the_time_goes(session) -> dict:
    """The profile under ``simulate_trial`` (the timed trial), two levels deep;
    "[self]" of simulate_trial is the time in Drake's C++ (AdvanceTo). The
    tree the printed profile shows (its processors: repeated calls summed)."""
    from pyinstrument.renderers import ConsoleRenderer

    frames = [ConsoleRenderer().preprocess(session.root_frame())]
    while frames:
        frame = frames.pop()
        if frame.function == "simulate_trial":
            return {
                "seconds": frame.time,
                "parts": profile_tree(frame, frame.time, depth=2),
            }
        frames.extend(frame.children)
    raise RuntimeError("simulate_trial is not in the profile")


def main() -> None:
    parser = Parser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=at_least(1), default=9)
    parser.add_argument("--profile", action="store_true", help="profile 10 trials")
    add_json_option(parser)
    args = parser.parse_args()
    check_json_path(parser, args.json)

    settings = load_scenario("sim2", SCENARIO)
    urdf = example_robot_data_folder() / "robots/panda_description/urdf/panda.urdf"
    experiment, drake_trial = drake_trial_factory(settings)
    q0 = experiment.start_positions
    arm = pinocchio_arm.PinocchioArm(urdf, settings)
    reference = pinocchio_arm.run_trial(
        arm, settings, q0, PERIOD_S, rtol=1e-12, atol=1e-14, method="DOP853"
    )
    drake_times, drake_states = drake_trial()
    drake_X = end_effector_positions(experiment.parts.kinematics, drake_states)
    drake_error = largest_error(drake_times, drake_X, arm, reference)
    integrator = experiment.simulator.get_integrator()
    drake_steps = integrator.get_num_steps_taken()
    drake_evaluations = integrator.get_num_derivative_evaluations()

    def scipy_trial(rtol):
        return pinocchio_arm.run_trial(
            arm, settings, q0, PERIOD_S, rtol=rtol, atol=rtol * 1e-3
        )

    def scipy_error(solution):
        X = pinocchio_arm.end_effector_positions(arm, solution.y.T)
        return largest_error(solution.t, X, arm, reference)

    looser = []
    for rtol in SCIPY_LADDER:
        solution = scipy_trial(rtol)
        error = scipy_error(solution)
        if error <= drake_error:
            break
        looser.append((rtol, error))
    scipy_at_drake = pinocchio_arm.end_effector_positions(
        arm, solution.sol(drake_times).T
    )
    difference = float(np.abs(drake_X - scipy_at_drake).max())

    drake_s, scipy_s, ratio = time_alternately(
        drake_trial, lambda: scipy_trial(rtol), args.repeats
    )

    # One command-line iteration: trial + learning update + the run's files.
    iterations = 10
    stamps = []
    with tempfile.TemporaryDirectory() as folder:
        settings.iterations = iterations
        run_sim2(
            settings,
            progress=lambda record: stamps.append(time.perf_counter()),
            out=folder,
        )
    per_iteration = statistics.median(np.diff(stamps))

    print(f"Panda (7 DOF, 3-D task) trial: {PERIOD_S:.0f} s, medians of {args.repeats} "
          "alternating runs\n")  # fmt: skip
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
        f"| Pinocchio + SciPy RK45 rtol {rtol:g} (matched accuracy) | {scipy_s:.4f} "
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
        f"\nDrake / (Pinocchio + SciPy) wall-time ratio at matched accuracy: "
        f"{ratio:.2f} (median of the per-pair ratios)"
    )
    print(f"Largest end-effector difference Drake vs Pinocchio: {difference:.2e} m")
    print(
        f"One command-line iteration (trial + learning + files), median of "
        f"{iterations - 1}: {per_iteration:.4f} s"
    )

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
        "command_line_iteration_s": per_iteration,
        "command_line_iterations": iterations,
        "profile": None,
    }
    if args.profile:
        from pyinstrument import Profiler

        trials = 10
        profiler = Profiler(interval=0.0002)
        profiler.start()
        for _ in range(trials):
            drake_trial()
        session = profiler.stop()
        print(profiler.output_text(unicode=False, color=False))
        figures["profile"] = {"trials": trials, **where_the_time_goes(session)}
    write_json(args.json, __file__, figures)


if __name__ == "__main__":
    main()
