"""The ``scilc`` commands of one run: sim1, sim2, show-scenario, analyze, plot.

sim1 and sim2 run a scenario (``--scenario`` or the paper's, the run options
applied, or a run resumed from its folder) with a progress bar, sim2 also in
Meshcat or recorded; show-scenario prints that scenario and analyze what the
lifted analysis predicts for it; plot draws a run folder's figure or
animation. Each handler takes the parsed options
(:func:`scilc_drake.app.cli_parser.build_parser`) and returns the exit
status; what it imports of Drake, it imports when it runs.
"""

import json
import sys
import time
from pathlib import Path

from scilc_drake.app.cli_common import (
    Progress,
    UsageError,
    draw_run,
    writable_file,
    writable_folder,
)
from scilc_drake.app.cli_parser import OVERRIDES


def _scenario_for(args):
    """(scenario, checkpoint or None, output folder) from the options."""
    from scilc_drake.experiments.run_folder import load_checkpoint
    from scilc_drake.experiments.scenario_files import parse_scenario

    checkpoint = None
    if args.resume is not None:
        if args.scenario is not None:
            raise UsageError("--resume reads the scenario from DIR; drop --scenario")
        given = [
            name
            for name in OVERRIDES
            if name != "iterations" and getattr(args, name, None) is not None
        ]
        if given:
            raise UsageError(f"--resume continues the run as it was; drop --{given[0]}")
        if args.force:
            raise UsageError("--resume continues the run in DIR; drop --force")
        scenario_yaml, checkpoint = load_checkpoint(args.resume)
        held = checkpoint.summary.get("simulation")
        if held != args.command:  # before its scenario is read as this one's
            raise UsageError(
                f"{args.resume} holds a {held} run"
                + (
                    f"; resume it with scilc {held} --resume {args.resume}"
                    if held in ("sim1", "sim2")
                    else ""
                )
            )
        scenario = parse_scenario(args.command, scenario_yaml, str(args.resume))
        done = len(checkpoint.summary["iterations"])
        if args.iterations is not None:  # extend the run
            if args.iterations < done:
                raise UsageError(
                    f"{args.resume} has run {done} iterations already; "
                    f"--iterations {args.iterations} would drop some"
                )
            scenario.iterations = args.iterations
        out = args.out or args.resume
    else:
        scenario = _scenario_with_options(args, args.command)
        out = args.out or Path(f"results/{args.command}")
    scenario.validate()
    return scenario, checkpoint, writable_folder(out)


def _check_schedule_options(args, scenario) -> None:
    """Options the scenario's period schedule would silently ignore are errors."""
    listed = bool(scenario.periods.listed_s)
    if listed and getattr(args, "periods", None) is not None:
        raise UsageError(
            f"the scenario lists its periods (periods.schedule !Listed); --periods {args.periods} "
            "would be ignored"
        )


def _check_seed_option(args, scenario) -> None:
    """--seed is an error when nothing draws from it (read after the other
    options are applied: a warp or a noisy sensor draws from the seed too)."""
    if getattr(args, "seed", None) is not None and not scenario.uses_seed():
        raise UsageError(
            f"--seed has no effect with {scenario.schedule_name()}, no warp and no "
            "sensor noise: nothing is random"
        )


def run_simulation(args) -> int:
    import numpy as np

    from scilc_drake.experiments.experiment import RunStoppedError
    from scilc_drake.experiments.scenarios import bound_warning

    scenario, checkpoint, out = _scenario_for(args)
    warning = bound_warning(scenario)
    if warning and not args.quiet:
        print(f"scilc: warning: {warning}", file=sys.stderr)
    done = len(checkpoint.summary["iterations"]) if checkpoint else 0
    progress = Progress(scenario.iterations, args.quiet, args.command, initial=done)
    try:
        # overflow and the like end as a divergence stop (non-finite errors or
        # learned signal), in one line: numpy's warnings on the way say nothing more
        with np.errstate(all="ignore"):
            summary, _ = _simulate(args, scenario, checkpoint, out, progress)
    except RunStoppedError:
        draw_run(out)  # the iterations before it, drawn too
        raise
    finally:
        progress.close()
    draw_run(out)
    if not args.quiet:
        last = summary["iterations"][-1] if summary["iterations"] else None
        text = f"{args.command}: {len(summary['iterations'])} iterations -> {out}"
        if last is not None:
            text += f"; last max_error {last['max_error']:.4g}"
            if "max_force" in last:
                text += f" m, max_force {last['max_force']:.4g} N"
        print(text)
    return 0


def _simulate(args, scenario, checkpoint, out, progress):
    if args.command == "sim1":
        from scilc_drake.experiments.sim1 import run_sim1

        return run_sim1(
            scenario, progress=progress, out=out, resume=checkpoint, force=args.force
        )
    return _run_sim2(args, scenario, checkpoint, out, progress)


def plot_run(args) -> int:
    from scilc_drake.studies.plots import run_figure

    if args.animation is not None:
        from scilc_drake.studies.animation import run_animation

        if args.out is not None:
            raise UsageError("give --out (a figure) or --animation (a GIF), not both")
        if args.animation.suffix.lower() != ".gif":
            raise UsageError(
                f"--animation needs a .gif file name, got {args.animation}"
            )
        if args.every < 1:
            raise UsageError(f"--every must be a positive count, got {args.every}")
        writable_file(args.animation, "--animation", args.force, allowed=args.folder)
        print(f"plot: {run_animation(args.folder, args.animation, every=args.every)}")
        return 0
    if args.out is not None and args.out.suffix.lower() != ".png":
        raise UsageError(f"--out needs a .png file name, got {args.out}")
    if args.out is not None:
        writable_file(args.out, "--out", args.force, allowed=args.folder)
    path = run_figure(args.folder, args.out)
    print(f"plot: {path}")
    return 0


def _start_meshcat(port: int | None = None):
    """A Meshcat server on localhost (``port``, or the first free one from 7000)."""
    import logging

    from pydrake.geometry import Meshcat, MeshcatParams

    drake_log = logging.getLogger("drake")
    level = drake_log.level
    drake_log.setLevel(logging.WARNING)  # its "listening at" line: we print one URL
    try:
        return Meshcat(MeshcatParams(port=port, host="localhost"))
    except RuntimeError as error:  # a port in use, or DRAKE_ALLOW_NETWORK forbids it
        raise UsageError(
            f"cannot start Meshcat: {' '.join(str(error).split())}"
        ) from None
    finally:
        drake_log.setLevel(level)


def _run_sim2(args, scenario, checkpoint, out, progress):
    from scilc_drake.experiments.sim2 import run_sim2

    if args.record is not None and args.record.suffix.lower() != ".html":
        raise UsageError(f"--record needs an .html file name, got {args.record}")
    if args.record is not None:  # checked before the run, not after it
        writable_file(args.record, "--record", args.force, allowed=out)
    live = args.meshcat or args.meshcat_keep or args.meshcat_port is not None
    if not live and args.meshcat_speed is not None:
        raise UsageError("--meshcat-speed replays trials in Meshcat: add --meshcat")
    if args.meshcat_speed is not None and args.meshcat_speed < 0:
        raise UsageError(f"--meshcat-speed must be >= 0, got {args.meshcat_speed}")
    # Started before the run, so a failure to start costs no simulation time.
    meshcat = _start_meshcat(args.meshcat_port) if live else None
    record_meshcat = meshcat or (_start_meshcat() if args.record else None)
    if (
        meshcat is not None
    ):  # the URL is the point of --meshcat: shown even with --quiet
        print(f"Meshcat: {meshcat.web_url()}", file=sys.stderr, flush=True)
    summary, trajectories = run_sim2(
        scenario,
        progress=progress,
        meshcat=meshcat,
        out=out,
        resume=checkpoint,
        force=args.force,
        meshcat_speed=1.0 if args.meshcat_speed is None else args.meshcat_speed,
    )
    if args.record is not None:
        from scilc_drake.systems.visualization import ArmDrawing, ArmScene, record_run

        drawing = ArmDrawing(
            robot=scenario.robot,
            task_space=scenario.task_space,
            desired_path=scenario.human.path,
            desired_period_s=scenario.periods.desired_period_s,
            force_arrow_m_per_n=scenario.visualization.force_arrow_m_per_n,
        )
        record_run(record_meshcat, drawing, trajectories, args.record)
        if meshcat is not None:  # the live scene again, after the recording
            ArmScene(meshcat, drawing).replay(
                trajectories, max(_iterations(trajectories)), speed=0
            )
    if args.meshcat_keep:
        _wait_for_interrupt("Meshcat stays open; Ctrl-C ends it")
    return summary, trajectories


def _iterations(trajectories) -> list[int]:
    from scilc_drake.core.results import iterations_in

    return iterations_in(trajectories) or [0]


def _wait_for_interrupt(announcement: str) -> None:
    """Say ``announcement`` on stderr, then wait until Ctrl-C.

    Printed inside the ``try``: a Ctrl-C sent as soon as the line shows ends
    the wait too (printed before it, that Ctrl-C escaped to main as an
    interrupted run, exit 130, on a loaded machine, as under CI).
    """
    try:
        print(announcement, file=sys.stderr, flush=True)
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        pass


def _scenario_with_options(args, simulation: str):
    """The scenario of ``--scenario`` (or the paper's) with the run options
    applied: what sim1/sim2, show-scenario and analyze start from."""
    from scilc_drake.experiments.scenario_fields import set_field
    from scilc_drake.experiments.scenario_files import load_scenario

    scenario = load_scenario(simulation, args.scenario)
    _check_schedule_options(args, scenario)
    for name in OVERRIDES:
        value = getattr(args, name, None)
        if value is not None:
            set_field(scenario, name, value)
    rates = getattr(args, "learning_rates", None)
    if rates is not None:  # the memory follows the rates' count
        set_field(scenario, "ilc.learning_rates", rates)
        set_field(scenario, "ilc.memory_m", len(rates) - 1)
    factor = getattr(args, "model_gain_factor", None)
    if factor is not None:
        set_field(scenario, "model_law.model_gain_factor", factor)
    _check_seed_option(args, scenario)
    return scenario


def show_scenario(args) -> int:
    from scilc_drake.experiments.scenario_files import (
        dump_scenario_with_comments,
        variants_reference,
    )

    if args.variants:
        sys.stdout.write(variants_reference(args.simulation))
        return 0
    scenario = _scenario_with_options(args, args.simulation)
    scenario.validate()
    sys.stdout.write(dump_scenario_with_comments(scenario))
    return 0


def analyze_scenario(args) -> int:
    from scilc_drake.experiments.analysis import analyze_sim1, analyze_sim2

    scenario = _scenario_with_options(args, args.simulation)
    figure = None
    if args.figure is not None:  # checked before the analysis runs
        figure = writable_file(args.figure, "--figure", args.force, suffix=".png")
    analyze = analyze_sim1 if args.simulation == "sim1" else analyze_sim2
    figures = analyze(scenario, curve=figure is not None)  # (refuses an overflow)
    curve = figures.pop("frequency_curve", None)
    if figure is not None:
        from scilc_drake.studies.plots import frequency_figure

        frequency_figure(figure, curve, figures)
    if args.json:
        print(json.dumps(figures))
        return 0
    bound = figures["bound_24"]
    lines = [
        f"{args.simulation}, method {figures['method']}, law {figures['law']}",
        f"  bound (24): {bound:.4g}"
        if bound is not None
        else "  bound (24): none (it is the D-type law's; a model-based law has the "
        "lifted figures below)",
        f"  expected spectral radius: {figures['expected_spectral_radius']:.4g} "
        "(below 1: converges in expectation)",
        f"  worst window norm: {figures['worst_monotonic_norm']:.4g} at T = "
        f"{figures['worst_length_s']:.4g} s (at most 1: monotonic)",
        f"  sup |1 - L P|: {figures['frequency_peak']:.4g} at "
        f"{figures['frequency_peak_hz']:.4g} Hz"
        + (f" (axis {figures['axis']})" if "axis" in figures else ""),
        f"  |1 - L P| at the task's frequency 1/Td: "
        f"{figures['task_frequency_factor']:.4g} (what a trial leaves of an error "
        "shaped like the task)",
        f"  model: {figures['model']}",
    ]
    if figure is not None:
        lines.append(f"  figure: {figure}")
    print("\n".join(lines))
    return 0
