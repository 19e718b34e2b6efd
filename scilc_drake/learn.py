"""``scilc learn``: ILC between a real robot's trials, from files; no simulator.

The robot's own controller plays a signal and logs the trial; this tool reads
the log and writes the next signal. A learning folder holds the learning
state of :class:`~scilc_drake.ilc.PeriodVaryingILC` on disk:

    DIR/settings.yaml      what was given to `init` (format_version, Td, beta, ...)
    DIR/states/000.npz     the state before the first trial; NNN.npz after trial
                           NNN (signal and learning-term histories, and the
                           summary records so far): the highest is the current
    DIR/summary.json       the same schema as `scilc sim1`'s (a view of it)

`add` commits by writing the next states/NNN.npz atomically (a kill at any
moment leaves the old or the new state, never a mix); `undo` removes the last
one. This module imports no Drake: a robot PC does not pay for it.

    scilc learn init DIR --desired-period-s TD --learning-rates B0,B1,...
    scilc learn play DIR --period-s T [--rate-hz R] --out FILE.csv
    scilc learn add  DIR TRIAL.csv
    scilc learn undo DIR
    scilc learn show DIR
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from scilc_drake.errors import InputError
from scilc_drake.ilc import (
    ALIGNMENTS,
    DTypeLaw,
    ImpedanceInverseLaw,
    LearningGrid,
    LearningState,
    PeriodVaryingILC,
    make_alignment,
)
from scilc_drake.results import atomic_write, error_metrics, write_json, write_text

FORMAT_VERSION = 1
SETTINGS_FILE = "settings.yaml"
STATES_FOLDER = "states"
SUMMARY_FILE = "summary.json"
LAWS = ("d-type", "eq27", "impedance-inverse")
PAUSE_ENV = "SCILC_LEARN_PAUSE_BEFORE_COMMIT_S"  # tests: a window to kill -9 in


class LearnError(InputError):
    """Bad input to `scilc learn`: one line, exit 2, the folder untouched."""


# ---- settings --------------------------------------------------------------------
def _numbers(text: str, label: str) -> list[float]:
    try:
        values = [float(x) for x in text.split(",")]
    except ValueError:
        raise LearnError(
            f"{label} needs comma-separated numbers, got {text!r}"
        ) from None
    if not values or not all(np.isfinite(values)):
        raise LearnError(f"{label} must be finite numbers, got {text!r}")
    return values


def make_ilc(settings: dict) -> PeriodVaryingILC:
    grid = LearningGrid.from_step(settings["desired_period_s"], settings["grid_step_s"])
    rates = settings["learning_rates"]
    cutoff = settings.get("filter_cutoff_hz")
    if settings["law"] == "impedance-inverse":
        law = ImpedanceInverseLaw(
            rates,
            np.diag(settings["human_stiffness"]),
            np.diag(settings["impedance_stiffness"]),
            np.diag(settings["impedance_damping"]),
            derivative_filter_cutoff=cutoff,
        )
    else:  # d-type (eq. 23), eq27 (the same law on the filtered force)
        law = DTypeLaw(rates, derivative_filter_cutoff=cutoff)
    return PeriodVaryingILC(grid, make_alignment(settings["method"]), law)


def read_settings(folder: Path) -> dict:
    import yaml

    if not folder.is_dir():
        raise LearnError(f"{folder} is not a learning folder (no such folder)")
    path = folder / SETTINGS_FILE
    try:
        settings = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise LearnError(
            f"{folder} is not a learning folder ({path} is missing)"
        ) from None
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as error:
        reason = " ".join(str(error).split())[:200]
        raise LearnError(f"{path} is unreadable ({reason})") from None
    if not isinstance(settings, dict):
        raise LearnError(f"{path} is not a settings mapping")
    version = settings.get("format_version")
    if not isinstance(version, int) or version > FORMAT_VERSION:
        raise LearnError(
            f"{folder} was written by format version {version}; this scilc reads "
            f"up to {FORMAT_VERSION} (a newer scilc wrote it)"
        )
    try:
        make_ilc(settings)
        channels = settings["channels"]
        assert isinstance(channels, list) and channels
    except (KeyError, TypeError, ValueError, AssertionError) as error:
        raise LearnError(f"{path} is damaged ({error})") from None
    return settings


# ---- states ----------------------------------------------------------------------
def _state_path(folder: Path, index: int) -> Path:
    return folder / STATES_FOLDER / f"{index:03d}.npz"


def _state_indices(folder: Path) -> list[int]:
    names = (folder / STATES_FOLDER).glob("[0-9][0-9][0-9].npz")
    return sorted(int(path.stem) for path in names)


def write_state(folder: Path, index: int, state: LearningState, summary: dict) -> None:
    def save(stream):
        np.savez(
            stream,
            signal_history=state.signal_history,
            term_history=state.term_history,
            iteration=np.array(state.iteration),
            summary_json=np.array(json.dumps(summary)),
        )

    pause = float(os.environ.get(PAUSE_ENV, "0") or 0)
    if pause > 0:
        time.sleep(pause)
    atomic_write(_state_path(folder, index), save)


def read_state(folder: Path) -> tuple[int, LearningState, dict]:
    """(index, state, summary) of the folder's current state."""
    indices = _state_indices(folder)
    if not indices:
        raise LearnError(f"{folder} has no learning state ({STATES_FOLDER}/ is empty)")
    path = _state_path(folder, indices[-1])
    try:
        with np.load(path) as data:
            state = LearningState(
                data["signal_history"], data["term_history"], int(data["iteration"])
            )
            summary = json.loads(str(data["summary_json"]))
    except Exception as error:  # zipfile.BadZipFile, OSError, KeyError, ValueError
        raise LearnError(f"{path} is unreadable ({error})") from None
    return indices[-1], state, summary


def _sync_summary(folder: Path, summary: dict) -> None:
    """summary.json is a view of the current state (repaired after a kill)."""
    path = folder / SUMMARY_FILE
    text = json.dumps(summary, indent=2) + "\n"
    try:
        if path.read_text() == text:
            return
    except OSError:
        pass
    write_json(path, summary)


# ---- time series files -----------------------------------------------------------
def read_series(path: Path, channels: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """(times (n,), values (n, channels)) of a CSV or .npz trial log.

    CSV: a header row ``time_s,NAME,...`` (the folder's channels, any order),
    commas between numbers. npz: arrays ``time_s`` and one per channel.
    """
    if not path.is_file():
        raise LearnError(f"trial file not found: {path}")
    if path.suffix.lower() == ".npz":
        try:
            with np.load(path) as data:
                columns = {name: np.asarray(data[name], float) for name in data.files}
        except Exception as error:
            raise LearnError(f"{path} is unreadable ({error})") from None
        header = list(columns)
        if "time_s" not in columns:
            raise LearnError(f"{path}: no time_s array (it has {', '.join(header)})")
        table = None
    else:
        try:
            lines = [line for line in path.read_text().splitlines() if line.strip()]
        except (OSError, UnicodeDecodeError) as error:
            raise LearnError(f"{path} is unreadable ({error})") from None
        if not lines:
            raise LearnError(f"{path} is empty")
        header = [name.strip() for name in lines[0].split(",")]
        if len(header) == 1 and any(mark in lines[0] for mark in ";\t| "):
            raise LearnError(f"{path}: the columns must be separated by commas")
        if header[0] != "time_s":
            raise LearnError(
                f"{path}: no header row starting with time_s (got {lines[0][:60]!r})"
            )
        if "" in header:
            raise LearnError(f"{path}: an empty column name (a trailing comma?)")
        try:
            table = np.array(
                [[float(cell) for cell in line.split(",")] for line in lines[1:]]
            )
        except ValueError:
            raise LearnError(f"{path}: a value that is not a number") from None
        if table.size and (table.ndim != 2 or table.shape[1] != len(header)):
            raise LearnError(f"{path}: every row needs {len(header)} values")
        columns = (
            {name: table[:, k] for k, name in enumerate(header)} if table.size else {}
        )
    unknown = [name for name in header if name != "time_s" and name not in channels]
    missing = [name for name in channels if name not in header]
    if unknown or missing:
        raise LearnError(
            f"{path}: channels must be {', '.join(channels)}"
            + (f"; unknown {', '.join(unknown)}" if unknown else "")
            + (f"; missing {', '.join(missing)}" if missing else "")
        )
    if len(set(header)) != len(header):
        raise LearnError(f"{path}: a column name appears twice")
    times = columns.get("time_s", np.array([]))
    if times.size < 2:
        raise LearnError(f"{path}: a trial needs at least two samples")
    values = np.column_stack([columns[name] for name in channels])
    if not (np.all(np.isfinite(times)) and np.all(np.isfinite(values))):
        raise LearnError(f"{path}: NaN or infinite values")
    if times[0] != 0.0:
        raise LearnError(f"{path}: time_s must start at 0, starts at {times[0]}")
    if np.any(np.diff(times) <= 0):
        k = int(np.argmax(np.diff(times) <= 0))
        raise LearnError(f"{path}: time_s must increase strictly (row {k + 2})")
    return times, values


def write_series(path: Path, times, values, channels: list[str]) -> None:
    rows = ["time_s," + ",".join(channels)]
    rows += [
        ",".join(repr(float(x)) for x in (t, *row))
        for t, row in zip(times, np.atleast_2d(values), strict=True)
    ]  # repr: a float read back is the float written
    write_text(path, "\n".join(rows) + "\n")


# ---- the verbs -------------------------------------------------------------------
def _initial_summary(settings: dict) -> dict:
    return {
        "simulation": "learn",
        "method": settings["method"],
        "law": settings["law"],
        "channels": settings["channels"],
        "bound_24": _bound(settings),
        "iterations": [],
    }


def _bound(settings: dict) -> float | None:
    cb = settings.get("system_CB")
    if cb is None:
        return None
    return float(make_ilc(settings).law.bound(np.diag(cb)))


def init(args) -> str:
    folder = args.folder
    if folder.exists() and any(folder.iterdir()) and not args.force:
        raise LearnError(f"{folder} is not empty; choose a new folder or add --force")
    rates = _numbers(args.learning_rates, "--learning-rates")
    if any(rate < 0 for rate in rates):
        raise LearnError(f"--learning-rates must be >= 0, got {args.learning_rates}")
    if args.memory_m is not None and len(rates) != args.memory_m + 1:
        raise LearnError(
            f"--learning-rates needs m + 1 = {args.memory_m + 1} entries for "
            f"--memory-m {args.memory_m}, got {len(rates)}"
        )
    for label, value in (("--desired-period-s", args.desired_period_s),
                         ("--grid-step-s", args.grid_step_s)):  # fmt: skip
        if not np.isfinite(value) or value <= 0:
            raise LearnError(f"{label} must be positive, got {value}")
    if args.grid_step_s >= args.desired_period_s / 2:
        raise LearnError("--grid-step-s must be well below --desired-period-s")
    if args.desired_period_s / args.grid_step_s > 1e6:
        raise LearnError("--grid-step-s gives more than a million grid points")
    channels = [name.strip() for name in (args.channels or "u").split(",")]
    if not all(channels) or "time_s" in channels or len(set(channels)) != len(channels):
        raise LearnError(f"--channels must be distinct names, got {args.channels!r}")
    settings = {
        "format_version": FORMAT_VERSION,
        "desired_period_s": float(args.desired_period_s),
        "grid_step_s": float(args.grid_step_s),
        "learning_rates": rates,
        "memory_m": len(rates) - 1,
        "method": args.method,
        "law": args.law,
        "channels": channels,
        "filter_cutoff_hz": args.filter_cutoff_hz,
        "system_CB": None,
    }
    n = len(channels)
    if args.law == "impedance-inverse":
        for name in ("human_stiffness", "impedance_stiffness", "impedance_damping"):
            text = getattr(args, name)
            if text is None:
                raise LearnError(
                    f"--law impedance-inverse needs --{name.replace('_', '-')}"
                )
            values = _numbers(text, f"--{name.replace('_', '-')}")
            if len(values) != n or any(v <= 0 for v in values):
                raise LearnError(
                    f"--{name.replace('_', '-')} needs {n} positive values"
                )
            settings[name] = values
    if args.cb is not None:
        cb = _numbers(args.cb, "--cb")
        settings["system_CB"] = cb * n if len(cb) == 1 else cb
        if len(settings["system_CB"]) != n:
            raise LearnError(f"--cb needs 1 or {n} values")
    try:
        ilc = make_ilc(settings)
    except ValueError as error:
        raise LearnError(str(error)) from None
    if args.first is not None:
        times, values = read_series(args.first, channels)
        first = make_alignment("stretch").to_grid(ilc.grid, times, values, times[-1])[0]
    else:
        first = np.zeros((ilc.grid.num_points, n))
    import yaml

    folder.mkdir(parents=True, exist_ok=True)
    for path in (folder / STATES_FOLDER).glob("*.npz"):  # --force: a new folder
        path.unlink()
    write_text(folder / SETTINGS_FILE, yaml.safe_dump(settings, sort_keys=False))
    summary = _initial_summary(settings)
    write_state(folder, 0, ilc.initial_state(first), summary)
    _sync_summary(folder, summary)
    return f"learn: {folder} ready ({n} channel(s): {', '.join(channels)})"


def play(args) -> str:
    settings = read_settings(args.folder)
    _, state, summary = read_state(args.folder)
    _sync_summary(args.folder, summary)
    period = args.period_s
    if not np.isfinite(period) or period <= 0:
        raise LearnError(f"--period-s must be positive, got {period}")
    ilc = make_ilc(settings)
    if args.rate_hz is None:  # the grid step scaled to T: the grid's own points
        count = ilc.grid.num_intervals
    else:
        if not np.isfinite(args.rate_hz) or args.rate_hz <= 0:
            raise LearnError(f"--rate-hz must be positive, got {args.rate_hz}")
        count = int(np.ceil(period * args.rate_hz - 1e-9))
        if count > 10_000_000:
            raise LearnError("--rate-hz gives more than ten million rows")
    times = np.linspace(0.0, period, count + 1)  # the last row at exactly T
    values = ilc.signal_at(state, times, period)
    write_series(args.out, times, values, settings["channels"])
    return f"learn: {args.out} ({count + 1} rows, T = {period} s)"


def add(args) -> str:
    folder = args.folder
    settings = read_settings(folder)
    index, state, summary = read_state(folder)
    times, values = read_series(args.trial, settings["channels"])
    digest = hashlib.sha256(args.trial.read_bytes()).hexdigest()
    records = summary["iterations"]
    if records and records[-1].get("trial_sha256") == digest and not args.force:
        raise LearnError(
            f"{args.trial} is the trial added last (the same file); add it again "
            "with --force"
        )
    period = float(times[-1])
    ilc = make_ilc(settings)
    try:
        new_state = ilc.update(state, times, values, period)  # eq. (23)
    except ValueError as error:
        raise LearnError(f"{args.trial}: {error}") from None
    record = {"iteration": len(records) + 1, "period": period}
    record.update(error_metrics(values[:, 0] if values.shape[1] == 1 else values))
    record["trial_sha256"] = digest
    new_summary = {**summary, "iterations": [*records, record]}
    write_state(folder, index + 1, new_state, new_summary)  # the commit
    _sync_summary(folder, new_summary)
    return (
        f"learn: iteration {record['iteration']} added (T = {period:.6g} s, "
        f"max_error {record['max_error']:.4g}); next: scilc learn play {folder} "
        "--period-s T --out FILE.csv"
    )


def undo(args) -> str:
    settings = read_settings(args.folder)
    del settings
    index, _, summary = read_state(args.folder)
    if index == 0:
        raise LearnError(f"{args.folder} has no trial to undo")
    _state_path(args.folder, index).unlink()
    _, _, summary = read_state(args.folder)
    _sync_summary(args.folder, summary)
    return f"learn: iteration {index} undone; {len(summary['iterations'])} remain"


def show(args) -> str:
    settings = read_settings(args.folder)
    _, state, summary = read_state(args.folder)
    _sync_summary(args.folder, summary)
    records = summary["iterations"]
    lines = [
        f"{args.folder}: {len(records)} iteration(s); method {settings['method']}, "
        f"law {settings['law']}, Td {settings['desired_period_s']} s, "
        f"channels {', '.join(settings['channels'])}",
        f"learning rates {settings['learning_rates']} (m = {settings['memory_m']})",
    ]
    for record in records[-3:]:
        lines.append(
            f"  iteration {record['iteration']}: T = {record['period']:.6g} s, "
            f"max_error {record['max_error']:.4g}, rms_error {record['rms_error']:.4g}"
        )
    bound = summary.get("bound_24")
    lines.append(
        f"bound (24): {bound:.4g}" if bound is not None
        else "bound (24): give C B at init (--cb) to compute it"
    )  # fmt: skip
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    from scilc_drake.cli_common import _Parser, _path

    parser = _Parser(prog="scilc learn", description=__doc__.splitlines()[0])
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
        help="Td, the desired task's period (s)",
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
        # 'phase' needs each trial's phase signal, which the trial files do not hold
        choices=[
            name
            for name, alignment in ALIGNMENTS.items()
            if not getattr(alignment, "needs_phase_signal", False)
        ],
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
        help="the signal's channels (default: one, named u)",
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
        help="d-type (eq. 23), eq27 (the same law on F'_h), "
        "impedance-inverse (needs the three gains below)",
    )
    init_.add_argument("--human-stiffness", metavar="K,...", help="K_h diagonal (N/m)")
    init_.add_argument(
        "--impedance-stiffness", metavar="K,...", help="K_p diagonal (N/m)"
    )
    init_.add_argument(
        "--impedance-damping", metavar="D,...", help="K_v diagonal (N s/m)"
    )
    init_.add_argument(
        "--filter-cutoff-hz",
        type=float,
        help="zero-phase low-pass before the derivative (Hz; default none)",
    )
    init_.add_argument(
        "--cb",
        metavar="C,...",
        help="the plant's C B (diagonal), for the bound (24) in show",
    )
    init_.add_argument("--force", action="store_true", help="replace a non-empty DIR")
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
    play_.add_argument("--out", type=_path, required=True, metavar="FILE.csv")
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
    return parser


def main(argv: list[str]) -> int:
    from scilc_drake.cli_common import EXIT_BAD_INPUT, UsageError

    try:
        args = build_parser().parse_args(argv)
        handler = {"init": init, "play": play, "add": add, "undo": undo, "show": show}
        print(handler[args.verb](args))
        return 0
    except (LearnError, UsageError) as error:
        print(f"scilc learn: error: {' '.join(str(error).split())}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except BrokenPipeError:  # `scilc learn show DIR | head`: the reader left
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
