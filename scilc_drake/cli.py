"""The ``scilc`` command line: sim1, sim2, reproduce, show-scenario.

Bad input gets one line on stderr and exit status 2, never a traceback; a run
that diverges gets one line and exit status 1, its completed iterations kept.
"""

import argparse
import logging
import os
import sys
import time
from pathlib import Path

EXIT_DIVERGED = 1
EXIT_BAD_INPUT = 2


class UsageError(Exception):
    """A mistake in what the user asked for: reported in one line, exit 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, not argparse's usage block
        raise UsageError(message)


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def _path(text: str) -> Path:
    """A path option; an empty one is an error (Path('') would be the current folder)."""
    if not text.strip():
        raise argparse.ArgumentTypeError(f"needs a name, got {text!r}")
    return Path(text)


def _port(text: str) -> int:
    port = _integer(text)
    if not 1 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"a port is 1-65535, got {port}")
    return port


def _integer(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None


def _writable_folder(path: Path) -> Path:
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise UsageError(
            f"cannot create output folder {path}: {error.strerror}"
        ) from None
    if not os.access(path, os.W_OK | os.X_OK):
        raise UsageError(f"output folder {path} is not writable")
    return path


# Options that override one scenario field each; None means "keep the scenario's".
def _add_run_options(parser, simulation: str, default_out: str) -> None:
    # The names come from the registries the scenarios validate against.
    from scilc_drake.ilc import Variation
    from scilc_drake.scenarios import METHODS, SIM2_LAWS, SIM2_PERIOD_SCHEDULES

    parser.add_argument(
        "--scenario", type=_path, metavar="FILE.yaml",
        help="the scenario to run (default: the paper's); options below override it",
    )  # fmt: skip
    parser.add_argument(
        "--resume", type=_path, metavar="DIR",
        help="continue the interrupted run in DIR (its scenario.yaml is used)",
    )  # fmt: skip
    if simulation == "sim2":
        parser.add_argument(
            "--law", choices=list(SIM2_LAWS),
            help="learning law (default: impedance-inverse; eq27 is the paper's)",
        )  # fmt: skip
    parser.add_argument(
        "--method", choices=list(METHODS),
        help="alignment of trials of varying length (default: stretch, the paper's)",
    )  # fmt: skip
    parser.add_argument(
        "--variation", choices=[variation.value for variation in Variation],
        help="how an iteration varies: another pace (default), or cut short / run long",
    )  # fmt: skip
    if simulation == "sim2":
        parser.add_argument(
            "--periods", choices=list(SIM2_PERIOD_SCHEDULES),
            help="period schedule (default: table1; gaussian draws N(10 s, 0.5 s))",
        )  # fmt: skip
    parser.add_argument(
        "--iterations", type=_positive_int,
        help=f"number of trials (default: {60 if simulation == 'sim1' else 30})",
    )  # fmt: skip
    parser.add_argument(
        "--seed", type=_integer, help="seed of the periods (default: 0)"
    )
    if simulation == "sim2":
        parser.add_argument(
            "--meshcat", action="store_true",
            help="draw in Meshcat: each trial replayed after it ran (the URL is printed)",
        )  # fmt: skip
        parser.add_argument(
            "--meshcat-port", type=_port, metavar="PORT",
            help="Meshcat's port (default: the first free one from 7000); implies --meshcat",
        )  # fmt: skip
        parser.add_argument(
            "--meshcat-speed", type=float, metavar="FACTOR",
            help="replay speed, x real time (default: 1; 0 shows each trial's end)",
        )  # fmt: skip
        parser.add_argument(
            "--meshcat-keep", action="store_true",
            help="keep Meshcat open after the run, until Ctrl-C; implies --meshcat",
        )  # fmt: skip
        parser.add_argument(
            "--record", type=_path, metavar="FILE.html",
            help="save the run as a self-contained Meshcat HTML recording",
        )  # fmt: skip
    parser.add_argument(
        "--out", type=_path,
        help=f"output folder (default: {default_out}; with --resume, DIR)",
    )  # fmt: skip
    parser.add_argument(
        "--force", action="store_true",
        help="write into an output folder that holds another run (deleting it)",
    )  # fmt: skip
    parser.add_argument(
        "--quiet", action="store_true", help="no progress; only errors on stderr"
    )


OVERRIDES = ("law", "method", "variation", "periods", "iterations", "seed")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="scilc", description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(
        dest="command", required=True, parser_class=_Parser
    )
    sim1 = commands.add_parser("sim1", help="Simulation I: the scalar nonlinear system")
    _add_run_options(sim1, "sim1", "results/sim1")
    sim2 = commands.add_parser("sim2", help="Simulation II: the human-robot diagram")
    _add_run_options(sim2, "sim2", "results/sim2")
    reproduce = commands.add_parser(
        "reproduce", help="every run of the paper, its figures, Table I and report.md"
    )
    reproduce.add_argument(
        "--out",
        type=_path,
        default=Path("results"),
        help="output folder (default: results)",
    )
    reproduce.add_argument(
        "--sim1-iterations", type=_positive_int, default=60,
        help="iterations of each Simulation I run (default: 60)",
    )  # fmt: skip
    reproduce.add_argument(
        "--sim2-iterations", type=_positive_int, default=30,
        help="iterations of each Simulation II run (default: 30)",
    )  # fmt: skip
    reproduce.add_argument("--quiet", action="store_true", help="no progress output")
    from scilc_drake.scenarios import SIMULATIONS

    show = commands.add_parser(
        "show-scenario",
        help="print the effective scenario as YAML (loads back unchanged)",
    )
    show.add_argument("simulation", choices=list(SIMULATIONS))
    show.add_argument("--scenario", type=_path, metavar="FILE.yaml")
    return parser


class _Progress:
    """A tqdm bar over iterations on stderr, with the latest errors."""

    def __init__(self, total: int, quiet: bool, label: str, initial: int = 0):
        self._bar = None
        self._options = (
            None if quiet else dict(total=total, initial=initial, desc=label)
        )

    def _ensure_bar(self) -> None:
        # Opened at the first finished unit, so a run refused before its first
        # trial (bad input) prints nothing but its error line.
        if self._bar is None and self._options is not None:
            from tqdm import tqdm

            self._bar = tqdm(unit="it", file=sys.stderr, **self._options)

    def __call__(self, record: dict) -> None:
        self._ensure_bar()
        if self._bar is None:
            return
        postfix = {"max_error": f"{record['max_error']:.3g}"}
        if "max_force" in record:
            postfix["max_force"] = f"{record['max_force']:.3g}"
        self._bar.set_postfix(postfix, refresh=False)
        self._bar.update(1)

    def step(self, label: str) -> None:
        """One unit of work done, named ``label``."""
        self._ensure_bar()
        if self._bar is not None:
            self._bar.set_postfix_str(label, refresh=False)
            self._bar.update(1)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


def _scenario_for(args):
    """(scenario, checkpoint or None, output folder) from the options."""
    from scilc_drake.experiment import load_checkpoint
    from scilc_drake.scenarios import load_scenario, parse_scenario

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
        scenario = parse_scenario(args.command, scenario_yaml, str(args.resume))
        if checkpoint.summary.get("simulation") != args.command:
            raise UsageError(
                f"{args.resume} holds a {checkpoint.summary.get('simulation')} run"
            )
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
        scenario = load_scenario(args.command, args.scenario)
        _check_schedule_options(args, scenario)
        for name in OVERRIDES:
            value = getattr(args, name, None)
            if value is not None:
                setattr(scenario, name, value)
        out = args.out or Path(f"results/{args.command}")
    scenario.validate()
    return scenario, checkpoint, _writable_folder(out)


def _check_schedule_options(args, scenario) -> None:
    """Options the scenario's period schedule would silently ignore are errors."""
    listed = bool(scenario.periods_s)
    periods = getattr(args, "periods", None) or getattr(scenario, "periods", "gaussian")
    if listed and getattr(args, "periods", None) is not None:
        raise UsageError(
            f"the scenario lists its periods (periods_s); --periods {args.periods} "
            "would be ignored"
        )
    if args.seed is not None and (listed or periods != "gaussian"):
        schedule = "listed periods (periods_s)" if listed else f"{periods} periods"
        raise UsageError(f"--seed has no effect with {schedule}: nothing is random")


def _run_simulation(args) -> int:
    from scilc_drake.scenarios import bound_warning

    scenario, checkpoint, out = _scenario_for(args)
    warning = bound_warning(scenario)
    if warning and not args.quiet:
        print(f"scilc: warning: {warning}", file=sys.stderr)
    done = len(checkpoint.summary["iterations"]) if checkpoint else 0
    progress = _Progress(scenario.iterations, args.quiet, args.command, initial=done)
    try:
        if args.command == "sim1":
            from scilc_drake.sim1 import run_sim1

            summary, trajectories = run_sim1(
                scenario,
                progress=progress,
                out=out,
                resume=checkpoint,
                force=args.force,
            )
        else:
            summary, trajectories = _run_sim2(args, scenario, checkpoint, out, progress)
    finally:
        progress.close()
    if not args.quiet:
        last = summary["iterations"][-1] if summary["iterations"] else None
        text = f"{args.command}: {len(summary['iterations'])} iterations -> {out}"
        if last is not None:
            text += f"; last max_error {last['max_error']:.4g}"
            if "max_force" in last:
                text += f" m, max_force {last['max_force']:.4g} N"
        print(text)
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
    from scilc_drake.sim2 import run_sim2

    if args.record is not None and args.record.suffix.lower() != ".html":
        raise UsageError(f"--record needs an .html file name, got {args.record}")
    if args.record is not None:
        _writable_folder(args.record.parent)
        if args.record.is_dir():
            raise UsageError(f"--record {args.record} is a folder, not a file")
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
        from scilc_drake.visualization import record_run

        record_run(record_meshcat, scenario, trajectories, args.record)
        if meshcat is not None:  # the live scene again, after the recording
            from scilc_drake.visualization import ArmScene

            ArmScene(meshcat, scenario).replay(
                trajectories, max(_iterations(trajectories)), speed=0
            )
    if args.meshcat_keep:
        print("Meshcat stays open; Ctrl-C ends it", file=sys.stderr, flush=True)
        _wait_for_interrupt()
    return summary, trajectories


def _iterations(trajectories) -> list[int]:
    from scilc_drake.results import iterations_in

    return iterations_in(trajectories) or [0]


def _wait_for_interrupt() -> None:
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        pass


def _run_reproduce(args) -> int:
    from scilc_drake.reproduce import paper_runs, reproduce

    out = _writable_folder(args.out)
    started = time.perf_counter()
    progress = _Progress(len(paper_runs()), args.quiet, "reproduce")
    try:
        reproduce(
            out, args.sim1_iterations, args.sim2_iterations, progress=progress.step
        )
    finally:
        progress.close()
    if not args.quiet:
        print(f"reproduce: {time.perf_counter() - started:.1f} s -> {out}/report.md")
    return 0


def _show_scenario(args) -> int:
    from scilc_drake.scenarios import dump_scenario, load_scenario

    scenario = load_scenario(args.simulation, args.scenario)
    scenario.validate()
    sys.stdout.write(dump_scenario(scenario))
    return 0


def main(argv: list[str] | None = None) -> int:
    from scilc_drake.experiment import RunStoppedError

    try:
        args = build_parser().parse_args(argv)
        if getattr(args, "quiet", False):
            logging.getLogger("drake").setLevel(logging.WARNING)  # errors only
        handlers = {
            "sim1": _run_simulation,
            "sim2": _run_simulation,
            "reproduce": _run_reproduce,
            "show-scenario": _show_scenario,
        }
        return handlers[args.command](args)
    except (UsageError, ValueError) as error:  # ValueError: invalid scenario values
        print(f"scilc: error: {' '.join(str(error).split())}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except RunStoppedError as error:  # diverged, or left the joint limits
        print(
            f"scilc: stopped: {error}; the iterations before it are saved",
            file=sys.stderr,
        )
        return EXIT_DIVERGED
    except KeyboardInterrupt:
        print("scilc: interrupted; resume with --resume DIR", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
