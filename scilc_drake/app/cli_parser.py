"""The ``scilc`` command line: sim1, sim2, reproduce, robustness, sweep, plot, learn.

Its argument parser, :func:`build_parser`: every subcommand's options, their
types and help (what ``scilc --help`` and the docs' command-line reference
show); an option's value is checked here, before any handler runs. The
handlers are :mod:`scilc_drake.app.cli_runs` (one run) and
:mod:`scilc_drake.app.cli_studies` (a study); :mod:`scilc_drake.app.cli`
dispatches to them. Imports no Drake: the registries the choices come from
are imported when the parser is built.
"""

import argparse
import math
from pathlib import Path

from scilc_drake.app.cli_common import OneLineParser, path_argument, plain_text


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
