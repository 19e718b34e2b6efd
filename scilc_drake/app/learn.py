"""scilc learn: ILC between a real robot's trials, from files; no simulator.

The robot's own controller plays a signal and logs the trial; this tool reads
the log and writes the next signal. A learning folder holds the learning
state of PeriodVaryingILC (scilc_drake.core.ilc) on disk:

    DIR/settings.yaml      what was given to `init` (format_version, Td, beta, ...)
    DIR/states/000.npz     the state before the first trial; NNN.npz after trial
                           NNN (three digits or more: 1000.npz follows 999.npz;
                           signal and learning-term histories, with a pace
                           basis the window's thetas and paces, and the
                           summary records so far): the highest is the current
    DIR/summary.json       the same schema as `scilc sim1`'s (a view of it)
    DIR/.lock              held by the verb that writes the folder

`add` commits by writing the next states/NNN.npz atomically (a kill at any
moment leaves the old or the new state, never a mix); `undo` removes the last
one. Every verb that writes the folder (init, add, undo, and play/show when
they repair summary.json) holds the folder's lock for its whole
read-modify-write: a second writer at the same time is refused in one line
(exit 2) and changes nothing. Every file read is checked to be a regular file
of a bounded size before it is opened for reading, and every array is bounded
(half this machine's memory, like the runs) before it is allocated. This
module imports no Drake: a robot PC does not pay for it.

    scilc learn init DIR --desired-period-s TD --learning-rates B0,B1,...
    scilc learn play DIR --period-s T [--rate-hz R] --out FILE.csv [--force]
    scilc learn add  DIR TRIAL.csv
    scilc learn undo DIR
    scilc learn show DIR
    scilc learn identify DIR --taps K --out FILE.csv [--force]

The model-based laws (norm-optimal, gradient, inverse) learn with an impulse
response per channel on the grid (``init --impulse-response FILE``), which
``identify`` fits to the folder's last trials: each state keeps the grid
signals the last IDENTIFICATION_TRIALS trials played and their learning
signals on the grid (``identification_inputs`` / ``identification_signals``).

This module is the command's parser and entry point (:func:`main`); the verbs
are :mod:`scilc_drake.app.learn_commands` and
:mod:`scilc_drake.app.learn_identify`, the folder's files
:mod:`scilc_drake.app.learn_files`, the trial and signal files
:mod:`scilc_drake.app.learn_series`, the settings
:mod:`scilc_drake.app.learn_settings`.
"""

from __future__ import annotations

import argparse
import os
import sys

from scilc_drake.app.learn_commands import add, init, law_options, play, show, undo
from scilc_drake.app.learn_identify import DEFAULT_TAPS, identify
from scilc_drake.app.learn_settings import CHANNEL_RULE, IDENTIFICATION_TRIALS, METHODS
from scilc_drake.core.errors import InputError
from scilc_drake.core.ilc import DEFAULT_PACE_RIDGE, PACE_BASES
from scilc_drake.core.ilc import LAWS as ILC_LAWS

LAWS = tuple(ILC_LAWS)  # the one registry (core.ilc.laws); any signal may be logged


def _add_out_options(verb, path_type) -> None:
    """--out FILE.csv and --force, as play and identify take them."""
    verb.add_argument(
        "--out",
        type=path_type,
        required=True,
        metavar="FILE.csv",
        help="the file to write, outside DIR (an existing one only with --force)",
    )
    verb.add_argument(
        "--force", action="store_true", help="replace an existing --out file"
    )


def build_parser() -> argparse.ArgumentParser:
    from scilc_drake.app.cli_common import OneLineParser as _Parser
    from scilc_drake.app.cli_common import path_argument as _path

    parser = _Parser(
        prog="scilc learn",
        description="ILC between a real robot's trials, from files; no simulator.",
    )
    verbs = parser.add_subparsers(dest="verb", required=True, parser_class=_Parser)
    init_ = verbs.add_parser(
        "init",
        help="make a learning folder",
        description=(
            "Make a learning folder: its settings and the first signal (zeros, or --first)."
        ),
    )
    init_.add_argument("folder", type=_path, metavar="DIR")
    init_.add_argument(
        "--desired-period-s",
        type=float,
        required=True,
        help="Td, the desired task's period (s; 1e-6 to 1e7)",
    )
    init_.add_argument(
        "--learning-rates",
        required=True,
        metavar="B0,B1,...",
        help="beta_0..beta_m of eq. (23) (m + 1 numbers)",
    )
    init_.add_argument("--memory-m", type=int, help="m, to check --learning-rates")
    init_.add_argument(
        "--method",
        choices=METHODS,
        default="stretch",
        help="alignment of trials of varying length (default: stretch)",
    )
    init_.add_argument(
        "--grid-step-s",
        type=float,
        default=0.01,
        help="the learning grid's step (s; default 0.01)",
    )
    init_.add_argument(
        "--channels",
        metavar="NAME,...",
        help=f"the signal's channels (default: one, named u); a name is {CHANNEL_RULE}",
    )
    init_.add_argument(
        "--first",
        type=_path,
        metavar="FILE.csv",
        help="the first signal, a time series over [0, Td] (default zeros)",
    )
    init_.add_argument(
        "--law",
        choices=LAWS,
        default="d-type",
        help="; ".join(
            f"{name}: {entry.summary}"
            + (
                " (needs --impulse-response)"
                if "model" in entry.needs
                else " (needs the three gains below)"
                if entry.needs
                else ""
            )
            for name, entry in ILC_LAWS.items()
        ),
    )
    init_.add_argument("--human-stiffness", metavar="K,...", help="K_h diagonal (N/m)")
    init_.add_argument(
        "--impedance-stiffness", metavar="K,...", help="K_p diagonal (N/m)"
    )
    init_.add_argument(
        "--impedance-damping", metavar="D,...", help="K_v diagonal (N s/m)"
    )
    init_.add_argument(
        "--impulse-response",
        type=_path,
        metavar="FILE.csv",
        help="the model-based laws' model: time_s = 0, grid step, 2 grid steps, "
        "...; per channel h_0, h_1, ...: the learning signal's fall k + 1 grid "
        "steps after a unit input change held over one step ('scilc learn "
        "identify' writes one)",
    )
    for name, (laws, default, comment) in law_options().items():
        init_.add_argument(
            f"--{name.replace('_', '-')}",
            type=float,
            help=f"{', '.join(laws)}: {comment} (default {default:g})".replace(
                "%", "%%"
            ),
        )
    init_.add_argument(
        "--pace-basis",
        choices=tuple(PACE_BASES),
        default="none",
        help="the learned signal's pace basis: none (one signal), rate (theta_0 + "
        "(r - 1) theta_1, r = Td / T_i of each trial) or rate2 (+ (r^2 - 1) "
        "theta_2; dr/dt is 0 for a trial of uniform pace); default none",
    )
    init_.add_argument(
        "--pace-ridge",
        type=float,
        help=f"the pace fit's ridge on the non-constant terms (>= 0; default "
        f"{DEFAULT_PACE_RIDGE:g})",
    )
    init_.add_argument(
        "--filter-cutoff-hz",
        type=float,
        help="zero-phase low-pass before the derivative (Hz, above 0 and below "
        "the grid's Nyquist frequency 1/(2 grid step); default none)",
    )
    init_.add_argument(
        "--cb",
        metavar="C,...",
        help="the plant's C B (diagonal), for the bound (24) in show",
    )
    init_.add_argument(
        "--force",
        action="store_true",
        help="reuse a non-empty DIR: what scilc learn wrote in it is replaced, "
        "other files are kept",
    )
    play_ = verbs.add_parser(
        "play",
        help="write the signal for a trial of period T",
        description="Write the signal to play in a trial of period T.",
    )
    play_.add_argument("folder", type=_path, metavar="DIR")
    play_.add_argument("--period-s", type=float, required=True, help="T (s)")
    play_.add_argument(
        "--rate-hz",
        type=float,
        help="rows per second (default: the grid step scaled to T)",
    )
    _add_out_options(play_, _path)
    add_ = verbs.add_parser(
        "add",
        help="learn from a logged trial",
        description="Learn from a logged trial (CSV or .npz): "
        "time_s from 0, then the learning signal per channel.",
    )
    add_.add_argument("folder", type=_path, metavar="DIR")
    add_.add_argument("trial", type=_path, metavar="TRIAL.csv")
    add_.add_argument(
        "--force", action="store_true", help="add the same file as the last trial again"
    )
    undo_ = verbs.add_parser(
        "undo",
        help="drop the last added trial",
        description="Drop the last added trial.",
    )
    undo_.add_argument("folder", type=_path, metavar="DIR")
    show_ = verbs.add_parser(
        "show",
        help="print the learning state",
        description="Print the learning state in a few lines.",
    )
    show_.add_argument("folder", type=_path, metavar="DIR")
    identify_ = verbs.add_parser(
        "identify",
        help="fit an impulse response to the folder's last trials",
        description=(
            "Fit an impulse response per channel to the folder's last "
            f"{IDENTIFICATION_TRIALS} trials (least squares on consecutive "
            "trials' differences) and write it for init --impulse-response."
        ),
    )
    identify_.add_argument("folder", type=_path, metavar="DIR")
    identify_.add_argument(
        "--taps",
        type=int,
        default=DEFAULT_TAPS,
        help=f"the impulse response's length in grid steps (default {DEFAULT_TAPS})",
    )
    identify_.add_argument(
        "--ridge",
        type=float,
        default=1e-9,
        help="Tikhonov weight, relative to the regression's mean diagonal "
        "(default 1e-9)",
    )
    _add_out_options(identify_, _path)
    return parser


def main(argv: list[str]) -> int:
    from scilc_drake.app.cli_common import EXIT_BAD_INPUT

    try:
        args = build_parser().parse_args(argv)
        handler = {
            "init": init, "play": play, "add": add, "undo": undo, "show": show,
            "identify": identify,
        }  # fmt: skip
        print(handler[args.verb](args))
        return 0
    except InputError as error:  # LearnError, UsageError, RunFolderError, ...
        print(f"scilc learn: error: {' '.join(str(error).split())}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except BrokenPipeError:  # `scilc learn show DIR | head`: the reader left
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except KeyboardInterrupt as stop:  # Ctrl-C, or SIGTERM (cli_common.Terminated)
        from scilc_drake.app.cli_common import Terminated

        how = "terminated" if isinstance(stop, Terminated) else "interrupted"
        print(
            f"scilc learn: {how}; the folder holds the state before the command "
            "or after it, never half of one",
            file=sys.stderr,
        )
        return 143 if isinstance(stop, Terminated) else 130
    except Exception:  # not the user's input: a bug in scilc, reported as one
        from scilc_drake.app.cli_common import report_internal_error

        return report_internal_error("scilc learn")
