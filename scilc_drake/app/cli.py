"""The ``scilc`` command line: sim1, sim2, reproduce, robustness, sweep, plot, learn.

Bad input gets one line on stderr and exit status 2, never a traceback; a run
that diverges gets one line and exit status 1, its completed iterations kept.
"""

import argparse
import json
import logging
import math
import os
import sys
import time
from pathlib import Path

from scilc_drake.app.cli_common import (
    EXIT_BAD_INPUT,
    EXIT_DIVERGED,
    EXIT_INTERNAL,
    OneLineParser,
    UsageError,
    one_line,
    path_argument,
    plain_text,
    report_internal_error,
)
from scilc_drake.app.cli_common import draw_run as _draw_run
from scilc_drake.core.errors import InputError


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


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
    """An output folder the command may write (checked; made only by its lock)."""
    from scilc_drake.core.results import check_writable_folder

    return check_writable_folder(path)


def _writable_file(
    path: Path, option: str, force: bool, allowed=None, suffix: str | None = None
) -> Path:
    """Where ``option``'s file goes, checked before the run (see
    :func:`scilc_drake.core.results.check_output_file`)."""
    from scilc_drake.core.results import check_output_file

    return check_output_file(path, option, force, allowed, suffix)


def _finite_float(text: str) -> float:
    shown = text if len(text) <= 40 else text[:40] + "..."
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {shown!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {shown!r}")
    return value


# at most this many beta_j on the command line (m + 1): a bounded list
MAX_LEARNING_RATES = 50


def _learning_rates(text: str) -> list[float]:
    """beta_0,beta_1,...: comma-separated finite numbers >= 0 (m + 1 of them)."""
    parts = text.split(",")
    if len(parts) > MAX_LEARNING_RATES:
        raise argparse.ArgumentTypeError(
            f"at most {MAX_LEARNING_RATES} learning rates, got {len(parts)}"
        )
    rates = []
    for part in parts:
        if "_" in part:  # Python's float() reads 1_0 as 10
            raise argparse.ArgumentTypeError(f"expected a number, got {part[:40]!r}")
        value = _finite_float(part.strip())
        if value < 0:
            raise argparse.ArgumentTypeError(f"a learning rate is >= 0, got {value}")
        rates.append(value)
    return rates


def _positive_float(text: str) -> float:
    value = _finite_float(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {value}")
    return value


# Options that override one scenario field each; None means "keep the scenario's".
def _add_run_options(parser, simulation: str, default_out: str) -> None:
    """The options of a run; ``simulation`` 'show' gives show-scenario's subset
    (--scenario and the overrides of both simulations)."""
    # The names come from the registries the scenarios validate against.
    from scilc_drake.core.ilc import Variation
    from scilc_drake.experiments.scenarios import (
        METHODS,
        PERIOD_SCHEDULES,
        SIM1_LAWS,
        SIM2_LAWS,
    )

    show = simulation == "show"

    parser.add_argument(
        "--scenario", type=path_argument, metavar="FILE.yaml",
        help="the scenario to run (default: the paper's); options below override it",
    )  # fmt: skip
    if not show:
        parser.add_argument(
            "--resume", type=path_argument, metavar="DIR",
            help="continue the run in DIR (its scenario.yaml); with --iterations, "
            "extend it",
        )  # fmt: skip
    laws = {"sim1": SIM1_LAWS, "sim2": SIM2_LAWS}.get(
        simulation, tuple(dict.fromkeys(SIM1_LAWS + SIM2_LAWS))
    )
    parser.add_argument(
        "--law", choices=list(laws),
        help="learning law (default: Simulation I d-type, eq. 23; Simulation II "
        "impedance-inverse, eq27 the paper's; norm-optimal, gradient and inverse "
        "learn with the scenario's model; their settings: ilc.law's variant, "
        "scilc show-scenario --variants)",
    )  # fmt: skip
    parser.add_argument(
        "--learning-rates", type=_learning_rates, metavar="B0,B1,...",
        help="beta_0 .. beta_m of eq. (23), comma-separated (sets ilc.memory_m to "
        "their count - 1; norm-optimal ILC itself is 1)",
    )  # fmt: skip
    parser.add_argument(
        "--model-gain-factor", type=_positive_float, metavar="F",
        help="a model-based law's model gain, x the scenario's (1.2: 20 %% too "
        "high; ilc.law.model_gain_factor)",
    )  # fmt: skip
    parser.add_argument(
        "--method", choices=list(METHODS),
        help="alignment of trials of varying length (default: stretch, the paper's)",
    )  # fmt: skip
    parser.add_argument(
        "--variation", choices=[variation.value for variation in Variation],
        help="how an iteration varies: another pace (default), or cut short / run long",
    )  # fmt: skip
    if simulation in ("sim2", "show"):
        parser.add_argument(
            "--periods",
            choices=[name for name in PERIOD_SCHEDULES.variants if name != "listed"],
            help="period schedule (default: table1; gaussian draws T_i ~ "
            "N(mean_s, std_s) of periods.schedule !Gaussian, 10 s and 0.5 s)",
        )  # fmt: skip
    parser.add_argument(
        "--iterations", type=_positive_int,
        help="number of trials (count; default: the scenario's, the paper's 60 in "
        "Simulation I, 30 in Simulation II)",
    )  # fmt: skip
    parser.add_argument(
        "--seed", type=_integer,
        help="seed of the Gaussian periods (integer; default: 0)",
    )  # fmt: skip
    if show:
        return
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
            "--meshcat-speed", type=_finite_float, metavar="FACTOR",
            help="replay speed, x real time (default: 1; 0 shows each trial's end)",
        )  # fmt: skip
        parser.add_argument(
            "--meshcat-keep", action="store_true",
            help="keep Meshcat open after the run, until Ctrl-C; implies --meshcat",
        )  # fmt: skip
        parser.add_argument(
            "--record", type=path_argument, metavar="FILE.html",
            help="save the run as a self-contained Meshcat HTML recording (file) "
            "(an existing one is replaced only with --force)",
        )  # fmt: skip
    parser.add_argument(
        "--out", type=path_argument,
        help=f"output folder (default: {default_out}; with --resume, DIR)",
    )  # fmt: skip
    parser.add_argument(
        "--force", action="store_true",
        help="write into an output folder that holds another run (deleting that "
        "run's files, nothing else)",
    )  # fmt: skip
    parser.add_argument(
        "--quiet", action="store_true", help="no progress; only errors on stderr"
    )


# the run options that set a scenario field (by its flat name, FLAT_NAMES)
OVERRIDES = ("law", "method", "variation", "periods", "iterations", "seed")


SUBCOMMANDS = {
    "sim1": (
        "Simulation I: the scalar nonlinear system",
        "Simulation I of the paper: the scalar nonlinear system of eq. (15) learns "
        "y_d over trials of varying length (stretch vs zero-fill).",
    ),
    "sim2": (
        "Simulation II: the human-robot diagram",
        "Simulation II: a human guides an arm (the paper's 2-DOF arm, or any URDF "
        "in --scenario) through an impedance controller; the ILC learns the "
        "human's path from the interaction force.",
    ),
    "reproduce": (
        "every run of the paper, its figures, Table I and report.md",
        "Run all of the paper's runs (the study studies/reproduce.yaml, on the "
        "local Dask cluster) and write their folders, the figures, "
        "table1_periods.md and report.md. --only and --iterations run part of it "
        "(its axes: simulation sim1|sim2, variation, method, law).",
    ),
    "analyze": (
        "what the lifted analysis predicts for a scenario's law",
        "The convergence figures of the scenario's law, alignment and periods on "
        "the plant linearised along the task (Drake's FirstOrderTaylorApproximation): "
        "bound (24), the expected error operator's spectral radius (convergence in "
        "expectation), the worst lifted window norm over the paces or lengths that "
        "occur (monotonic convergence) and sup abs(1 - L P) (the frequency view).",
    ),
    "show-scenario": (
        "print the effective scenario as YAML (loads back unchanged)",
        "Print the scenario a run would use, every field with its meaning and "
        "units as a YAML comment; --scenario and the run options change it as "
        "they would change a run.",
    ),
    "robustness": (
        "what breaks the methods: warps, predicted periods, sensor noise",
        "Run Simulation I, II and the Panda with stretch, zero-fill and phase "
        "against a pace that changes within the trial, a robot that predicts T_i, "
        "a noisy force sensor and all together (the study "
        "studies/robustness.yaml); write robustness.md, the table and figures. "
        "--only and --iterations run part of it (its axes: simulation "
        "sim1|sim2|panda, disturbance, method): minutes instead of half an hour.",
    ),
    "sweep": (
        "a grid of scenarios x seeds on Dask: tables, statistics, figures",
        "Run every cell of SPEC.yaml's grid (axes crossed; each cell one run) on "
        "a local Dask cluster or an existing one (--scheduler); write "
        "iterations.parquet|csv, runs.parquet|csv, report.md and figures. Running "
        "it again runs only the cells not yet finished.",
    ),
    "robot-sim": (
        "a simulated Panda over LCM, for scilc hardware to run against",
        "Be the robot over LCM: the scenario's arm (a MultibodyPlant) and its "
        "simulated human, publishing lcmt_panda_status at lcm.rate_hz with "
        "wall-clock stamps and tau_ext in the driver's sign, taking "
        "lcmt_panda_command in torque mode by drake-franka-driver's rules "
        "(mode, size, expiry -> damping fallback, counted), announcing the "
        "human's trials on lcm.trial_channel.",
    ),
    "hardware": (
        "Simulation II's controller and learner against a Panda over LCM",
        "Run the impedance controller and the learner against a Panda's driver "
        "(or scilc robot-sim) over LCM in real time: the human's force from "
        "tau_ext, torques without gravity stamped with the wall clock, the "
        "learning update between the trials the trigger channel announces; "
        "the run folder, checkpoints and --resume as scilc sim2 writes them.",
    ),
    "plot": (
        "draw a run folder's figure (convergence, tracking, force)",
        "Draw a finished or interrupted run's figure from its files: max_error "
        "(and max_force) per iteration, the tracking of selected iterations, the "
        "interaction force.",
    ),
}


def _add_study_options(parser, example: str) -> None:
    """The options every study command has: run it smaller, and where."""
    parser.add_argument(
        "--iterations", type=_positive_int, metavar="N",
        help="trials in every run (count; default: the study's): a quicker try",
    )  # fmt: skip
    parser.add_argument(
        "--only", action="append", metavar="AXIS=VALUE[,VALUE]",
        help=f"run only the cells whose AXIS has one of the values (e.g. {example}); "
        "repeat it for other axes",
    )  # fmt: skip
    parser.add_argument(
        "--workers", type=_positive_int, metavar="N",
        help="local worker processes, one thread each (default: one per core)",
    )  # fmt: skip
    parser.add_argument(
        "--scheduler", metavar="ADDRESS",
        help="run on the Dask cluster at tls://HOST:PORT (certificates from "
        "--scheduler-ca/-cert/-key or DASK_DISTRIBUTED__COMM__TLS__*) or "
        "tcp://HOST:PORT (unauthenticated: whoever reaches it runs code as its "
        "workers); started with 'dask scheduler' and 'dask worker'",
    )  # fmt: skip
    parser.add_argument(
        "--scheduler-ca", type=path_argument, metavar="FILE",
        help="for a tls:// scheduler: the CA that signed its certificate",
    )  # fmt: skip
    parser.add_argument(
        "--scheduler-cert", type=path_argument, metavar="FILE",
        help="for a tls:// scheduler: this client's certificate",
    )  # fmt: skip
    parser.add_argument(
        "--scheduler-key", type=path_argument, metavar="FILE",
        help="for a tls:// scheduler: the certificate's key (if not in its file)",
    )  # fmt: skip


def _version() -> str:
    import importlib.metadata

    try:
        return importlib.metadata.version("scilc-drake")
    except importlib.metadata.PackageNotFoundError:  # a source tree, not installed
        return "unknown"


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(
        prog="scilc", description=plain_text(__doc__.splitlines()[0])
    )
    parser.add_argument("--version", action="version", version=f"scilc {_version()}")
    commands = parser.add_subparsers(
        dest="command", required=True, parser_class=OneLineParser
    )

    def command(name):
        help_text, description = SUBCOMMANDS[name]
        return commands.add_parser(name, help=help_text, description=description)

    # dispatched to scilc_drake.app.learn before parsing (it imports no Drake);
    # here so that the help and the invalid-choice error list it
    commands.add_parser(
        "learn",
        help="ILC between a real robot's trials, from files (scilc learn --help)",
        description="ILC between a real robot's trials, from files: init, play, "
        "add, undo, show (scilc learn --help).",
        add_help=False,
    )
    _add_run_options(command("sim1"), "sim1", "results/sim1")
    _add_run_options(command("sim2"), "sim2", "results/sim2")
    reproduce = command("reproduce")
    reproduce.add_argument(
        "--out",
        type=path_argument,
        default=Path("results"),
        help="output folder (default: results)",
    )
    reproduce.add_argument(
        "--sim1-iterations", type=_positive_int, metavar="N",
        help="trials in each Simulation I run (count; default: 60)",
    )  # fmt: skip
    reproduce.add_argument(
        "--sim2-iterations", type=_positive_int, metavar="N",
        help="trials in each Simulation II run (count; default: 30)",
    )  # fmt: skip
    reproduce.add_argument(
        "--resume", action="store_true",
        help="keep the runs already finished in --out (same iterations), run the rest",
    )  # fmt: skip
    reproduce.add_argument(
        "--force", action="store_true",
        help="replace a reproduce study in --out (removes only the files it wrote)",
    )  # fmt: skip
    _add_study_options(reproduce, "simulation=sim1 or method=stretch")
    reproduce.add_argument("--quiet", action="store_true", help="no progress output")
    from scilc_drake.experiments.scenario_files import SIMULATIONS

    show = command("show-scenario")
    show.add_argument("simulation", choices=list(SIMULATIONS))
    _add_run_options(show, "show", "")
    show.add_argument(
        "--variants",
        action="store_true",
        help="print instead every variant the tagged fields take (ilc.law, "
        "period_knowledge, the disturbances), each with its fields and defaults",
    )
    analyze = command("analyze")
    analyze.add_argument("simulation", choices=["sim1", "sim2"])
    _add_run_options(analyze, "show", "")
    analyze.add_argument(
        "--json", action="store_true", help="print one JSON object instead of text"
    )
    analyze.add_argument(
        "--figure", type=path_argument, metavar="FILE.png",
        help="draw abs(Q (1 - L P)) over frequency with the unit line (.png; an "
        "existing file is replaced only with --force)",
    )  # fmt: skip
    analyze.add_argument(
        "--force", action="store_true", help="replace an existing --figure file"
    )
    robust = command("robustness")
    robust.add_argument(
        "--out", type=path_argument, default=Path("results/robustness"),
        help="output folder (default: results/robustness)",
    )  # fmt: skip
    robust.add_argument(
        "--resume", action="store_true",
        help="keep the runs already finished in --out, run the rest",
    )  # fmt: skip
    robust.add_argument(
        "--force", action="store_true",
        help="replace a robustness study in --out (removes only the files it wrote)",
    )  # fmt: skip
    _add_study_options(robust, "simulation=sim2 or 'disturbance=none,warp 0.3'")
    robust.add_argument("--quiet", action="store_true", help="no progress output")
    sweep = command("sweep")
    sweep.add_argument(
        "spec", type=path_argument, metavar="SPEC.yaml", help="the sweep spec"
    )
    sweep.add_argument(
        "--out", type=path_argument, metavar="DIR",
        help="output folder (default: results/sweeps/SPEC's name)",
    )  # fmt: skip
    sweep.add_argument(
        "--force", action="store_true",
        help="replace DIR's sweep if it is another study's (only the files a "
        "sweep writes)",
    )  # fmt: skip
    _add_study_options(sweep, "method=stretch or seed=0,1")
    sweep.add_argument("--quiet", action="store_true", help="no progress output")
    for name in ("robot-sim", "hardware"):
        robot = command(name)
        robot.add_argument(
            "--scenario", type=path_argument,
            metavar="FILE.yaml|NAME",
            help="the scenario (its robot, human, periods and lcm block; "
            "default: panda_circle)",
        )  # fmt: skip
        robot.add_argument(
            "--lcm-url", metavar="URL",
            help="the LCM URL (lcm.url; default Drake's udpm://239.255.76.67:7667"
            "?ttl=0)",
        )  # fmt: skip
        robot.add_argument(
            "--iterations", type=_positive_int, metavar="N",
            help="trials to run (count; default: the scenario's)",
        )  # fmt: skip
        robot.add_argument(
            "--force", action="store_true",
            help="replace an existing --report file"
            if name == "robot-sim"
            else "replace another run in --out (only the files a run writes)",
        )  # fmt: skip
        robot.add_argument("--quiet", action="store_true", help="no progress output")
        if name == "robot-sim":
            robot.add_argument(
                "--report", type=path_argument, metavar="FILE.json",
                help="write what the robot saw (the true max_error and max_force, "
                "the command verdicts per trial) to FILE.json",
            )  # fmt: skip
            continue
        robot.add_argument(
            "--out", type=path_argument, metavar="DIR",
            help="the run folder (default: results/hardware)",
        )  # fmt: skip
        robot.add_argument(
            "--resume", type=path_argument, metavar="DIR",
            help="continue the run in DIR (its scenario.yaml); with --iterations, "
            "extend it",
        )  # fmt: skip
        robot.add_argument(
            "--with-robot-sim", action="store_true",
            help="run robot-sim in this process too, tick by tick over memq:// "
            "(deterministic; no network)",
        )  # fmt: skip
    plot = command("plot")
    plot.add_argument("folder", type=path_argument, metavar="DIR", help="a run folder")
    plot.add_argument(
        "--out", type=path_argument, metavar="FILE.png",
        help="where to write the figure (default: DIR/run.png; an existing file "
        "only with --force, never in another scilc folder)",
    )  # fmt: skip
    plot.add_argument(
        "--animation", type=path_argument, metavar="FILE.gif",
        help="draw the run converging instead, one frame per iteration, as an "
        "animated GIF (Simulation II: the path in the task plane with the "
        "desired path, the reference, the actual path and the force)",
    )  # fmt: skip
    plot.add_argument(
        "--every", type=int, default=1, metavar="N",
        help="with --animation: draw every N-th iteration (the last always)",
    )  # fmt: skip
    plot.add_argument(
        "--force", action="store_true",
        help="replace an existing --out or --animation file",
    )  # fmt: skip
    return parser


class _Progress:
    """A tqdm bar over iterations on stderr, with the latest errors.

    When stderr is not a terminal (a log file, a pipe), one plain line per
    unit instead: a bar's carriage-return redraws would flood the log.
    """

    def __init__(
        self, total: int, quiet: bool, label: str, initial: int = 0, unit: str = "it"
    ):
        self._bar = None
        self._options = (
            None if quiet else dict(total=total, initial=initial, desc=label, unit=unit)
        )
        self._lines = not quiet and not sys.stderr.isatty()
        self._label, self._total, self._done = label, total, initial

    def _line(self, text: str) -> None:
        self._done += 1
        print(f"{self._label}: {self._done}/{self._total} {text}", file=sys.stderr)

    def _ensure_bar(self) -> None:
        # Opened at the first finished unit, so a run refused before its first
        # trial (bad input) prints nothing but its error line.
        if self._bar is None and self._options is not None and not self._lines:
            from tqdm import tqdm

            self._bar = tqdm(file=sys.stderr, **self._options)

    def __call__(self, record: dict) -> None:
        postfix = {"max_error": f"{record['max_error']:.3g}"}
        if "max_force" in record:
            postfix["max_force"] = f"{record['max_force']:.3g}"
        if self._lines:
            self._line(" ".join(f"{k}={v}" for k, v in postfix.items()))
            return
        self._ensure_bar()
        if self._bar is None:
            return
        self._bar.set_postfix(postfix, refresh=False)
        self._bar.update(1)

    def step(self, label: str) -> None:
        """One unit of work done, named ``label``."""
        if self._lines:
            self._line(label)
            return
        self._ensure_bar()
        if self._bar is not None:
            self._bar.set_postfix_str(label, refresh=False)
            self._bar.update(1)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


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
        scenario = _scenario_with_options(args, args.command)
        out = args.out or Path(f"results/{args.command}")
    scenario.validate()
    return scenario, checkpoint, _writable_folder(out)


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


def _run_simulation(args) -> int:
    import numpy as np

    from scilc_drake.experiments.experiment import RunStoppedError
    from scilc_drake.experiments.scenarios import bound_warning

    scenario, checkpoint, out = _scenario_for(args)
    warning = bound_warning(scenario)
    if warning and not args.quiet:
        print(f"scilc: warning: {warning}", file=sys.stderr)
    done = len(checkpoint.summary["iterations"]) if checkpoint else 0
    progress = _Progress(scenario.iterations, args.quiet, args.command, initial=done)
    try:
        # overflow and the like end as a divergence stop (non-finite errors or
        # learned signal), in one line: numpy's warnings on the way say nothing more
        with np.errstate(all="ignore"):
            summary, _ = _simulate(args, scenario, checkpoint, out, progress)
    except RunStoppedError:
        _draw_run(out)  # the iterations before it, drawn too
        raise
    finally:
        progress.close()
    _draw_run(out)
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


def _only(args) -> dict[str, list[str]]:
    """--only AXIS=VALUE[,VALUE] options as {axis: [value texts]}."""
    only: dict[str, list[str]] = {}
    for given in args.only or []:
        axis, equals, values = given.partition("=")
        axis = axis.strip()
        if not equals or not axis or not values.strip():
            raise UsageError(f"--only needs AXIS=VALUE[,VALUE...], got {given!r}")
        if axis in only:
            raise UsageError(f"--only {axis}=... is given twice; list its values once")
        only[axis] = [values]
    return only


def _engine(args) -> dict:
    """The engine's options (workers, scheduler, its certificates), checked."""
    if args.workers is not None and args.scheduler is not None:
        raise UsageError("give --workers or --scheduler, not both")
    certificates = (args.scheduler_ca, args.scheduler_cert, args.scheduler_key)
    security = None
    if any(path is not None for path in certificates):
        from scilc_drake.studies.engine import scheduler_security

        if args.scheduler is None:
            raise UsageError("--scheduler-ca/-cert/-key are for a --scheduler")
        security = scheduler_security(*certificates)
    return {"workers": args.workers, "scheduler": args.scheduler, "security": security}


def _run_study(args, out: Path, label: str, run) -> dict:
    """Run a study command: ``run(progress=..., on_start=...)``; a progress
    bar over its cells (those finished before counted)."""
    progress = None

    def on_start(done: int, todo: int) -> None:
        nonlocal progress
        if not args.quiet and label == "sweep":
            print(
                f"sweep: {done + todo} cells, {done} already done in {out}, "
                f"{todo} to run",
                file=sys.stderr,
            )
        progress = _Progress(done + todo, args.quiet, label, initial=done, unit="cell")

    try:
        result = run(progress=lambda name: progress.step(name), on_start=on_start)
    finally:
        if progress is not None:
            progress.close()
    if not args.quiet and result.get("damaged"):
        print(
            f"{label}: ran again {len(result['damaged'])} damaged cell file(s) "
            f"(first: {result['damaged'][0]})",
            file=sys.stderr,
        )
    return result


def _run_robustness(args) -> int:
    from scilc_drake.studies import robustness as study

    if args.resume and args.force:
        raise UsageError("give --resume (keep the finished runs) or --force, not both")
    engine, only = _engine(args), _only(args)
    out = _writable_folder(args.out)
    started = time.perf_counter()
    _run_study(
        args,
        out,
        "robustness",
        lambda **hooks: study.robustness(
            out, force=args.force, resume=args.resume, only=only,
            iterations=args.iterations, **engine, **hooks,
        ),
    )  # fmt: skip
    if not args.quiet:
        print(
            f"robustness: {time.perf_counter() - started:.0f} s -> {out}/robustness.md"
        )
    return 0


def _run_sweep(args) -> int:
    from scilc_drake.studies.sweep import load_spec, run_sweep

    engine, only = _engine(args), _only(args)
    spec = load_spec(args.spec).narrowed(None, args.iterations)
    cells = spec.narrowed(only)  # what runs; the tables hold all that finished
    out = _writable_folder(args.out or Path("results/sweeps") / args.spec.stem)
    result = _run_study(
        args,
        out,
        "sweep",
        lambda **hooks: run_sweep(
            spec, out, force=args.force, only=cells, **engine, **hooks
        ),
    )
    report = (spec.report or {}).get("file", "report.md")
    if not args.quiet:
        print(
            f"sweep: ran {result['ran']} of {result['cells']} cells in "
            f"{result['wall_s']:.1f} s on {result['where']} -> {out}/{report}"
        )
    return 0


def _plot(args) -> int:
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
        _writable_file(args.animation, "--animation", args.force, allowed=args.folder)
        print(f"plot: {run_animation(args.folder, args.animation, every=args.every)}")
        return 0
    if args.out is not None and args.out.suffix.lower() != ".png":
        raise UsageError(f"--out needs a .png file name, got {args.out}")
    if args.out is not None:
        _writable_file(args.out, "--out", args.force, allowed=args.folder)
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
        _writable_file(args.record, "--record", args.force, allowed=out)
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


def _run_reproduce(args) -> int:
    from scilc_drake.studies import reproduce as study

    if args.resume and args.force:
        raise UsageError("give --resume (keep the finished runs) or --force, not both")
    if args.iterations is not None and (args.sim1_iterations or args.sim2_iterations):
        raise UsageError(
            "give --iterations (every run) or --sim1-/--sim2-iterations, not both"
        )
    engine, only = _engine(args), _only(args)
    out = _writable_folder(args.out)
    started = time.perf_counter()
    _run_study(
        args,
        out,
        "reproduce",
        lambda **hooks: study.reproduce(
            out, args.sim1_iterations, args.sim2_iterations, resume=args.resume,
            force=args.force, only=only, iterations=args.iterations, **engine,
            **hooks,
        ),
    )  # fmt: skip
    if not args.quiet:
        print(f"reproduce: {time.perf_counter() - started:.1f} s -> {out}/report.md")
    return 0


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


def _show_scenario(args) -> int:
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


def _analyze(args) -> int:
    from scilc_drake.experiments.analysis import analyze_sim1, analyze_sim2

    scenario = _scenario_with_options(args, args.simulation)
    figure = None
    if args.figure is not None:  # checked before the analysis runs
        figure = _writable_file(args.figure, "--figure", args.force, suffix=".png")
    analyze = analyze_sim1 if args.simulation == "sim1" else analyze_sim2
    figures = analyze(scenario, curve=figure is not None)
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


def _robot_process(args) -> int:
    """scilc robot-sim / scilc hardware (scilc_drake.hardware)."""
    from scilc_drake.app.robot_process import run_robot_process

    return run_robot_process(args)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else [str(a) for a in argv]
    if argv[:1] == ["learn"]:  # before anything that imports Drake
        from scilc_drake.app.learn import main as learn_main

        return learn_main(argv[1:])
    from scilc_drake.experiments.experiment import RunStoppedError

    try:
        args = build_parser().parse_args(argv)
        # Drake's log follows the tool's verbosity: its warnings are shown,
        # except with --quiet (errors only).
        if getattr(args, "quiet", False):
            logging.getLogger("drake").setLevel(logging.ERROR)
            logging.getLogger("scilc_drake").setLevel(logging.ERROR)  # repairs
        handlers = {
            "sim1": _run_simulation,
            "sim2": _run_simulation,
            "reproduce": _run_reproduce,
            "show-scenario": _show_scenario,
            "analyze": _analyze,
            "plot": _plot,
            "robustness": _run_robustness,
            "sweep": _run_sweep,
            "robot-sim": _robot_process,
            "hardware": _robot_process,
        }
        return handlers[args.command](args)
    except InputError as error:  # bad input: options, scenario values, files
        print(f"scilc: error: {one_line(error)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except RunStoppedError as error:  # diverged, or left the joint limits
        print(
            f"scilc: stopped: {error}; the iterations before it are saved",
            file=sys.stderr,
        )
        return EXIT_DIVERGED
    except KeyboardInterrupt:
        command = getattr(locals().get("args"), "command", None)
        hint = {
            "reproduce": "run it again with --resume to keep the runs already finished",
            "robustness": "run it again with --resume to keep the runs already finished",
            "sim1": "resume with --resume DIR",
            "sim2": "resume with --resume DIR",
            "hardware": "stopped commanding (the driver's fallback holds the arm); "
            "resume with --resume DIR",
            "robot-sim": "its --report holds the trials before",
            "sweep": "run the same command again to run the cells not finished",
        }.get(command, "nothing was left half-written")
        print(f"scilc: interrupted; {hint}", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `scilc show-scenario sim1 | head`: the reader left
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except SystemExit as error:  # pydrake raises Drake's failed assertions so
        if not str(error.code).startswith("Failure at"):
            raise
        print(str(error.code), file=sys.stderr)
        print(
            "scilc: internal error (Drake's assertion above failed: a check scilc "
            "should have made first)",
            file=sys.stderr,
        )
        return EXIT_INTERNAL
    except Exception:  # not the user's input: a bug in scilc, reported as one
        return report_internal_error("scilc")


if __name__ == "__main__":
    sys.exit(main())
