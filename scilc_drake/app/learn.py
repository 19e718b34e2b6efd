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
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import hashlib
import io
import json
import math
import os
import stat
import sys
import time
import warnings
import zipfile
from pathlib import Path

import numpy as np

from scilc_drake.app.learn_settings import (  # noqa: F401 (re-exported)
    CHANNEL_RULE,
    FIR_COPIES,
    FORMAT_VERSION,
    IDENTIFICATION_TRIALS,
    MAX_FIR_WORK,
    MAX_GRID_POINTS,
    MAX_PERIOD_S,
    METHODS,
    MIN_PERIOD_S,
    SETTINGS_FILE,
    SETTINGS_MAX_BYTES,
    STATE_COPIES,
    LearnError,
    LearningSettings,
    as_options,
    check_channels,
    check_memory,
    load_settings_text,
    memory_budget,
    parse_settings,
    settings_text,
)
from scilc_drake.core.errors import InputError
from scilc_drake.core.files import file_kind, read_user_file
from scilc_drake.core.ilc import (
    DEFAULT_PACE_RIDGE,
    MODEL_MATRICES,
    PACE_BASES,
    IlcConfig,
    LearningState,
    PeriodVaryingILC,
    check_pace_state,
    law_variant,
    make_alignment,
)
from scilc_drake.core.ilc import LAWS as ILC_LAWS
from scilc_drake.core.ilc.impulse_response import (
    MAX_TAPS,
    identify_impulse_response,
)
from scilc_drake.core.results import (
    FOLDER_ID_FILE,
    LOCK_FILE,
    RunFolderError,
    RunFolderLock,
    atomic_write,
    check_output_file,
    error_metrics,
)
from scilc_drake.core.typed import field_comments

STATES_FOLDER = "states"
SUMMARY_FILE = "summary.json"
LAWS = tuple(ILC_LAWS)  # the one registry (core.ilc.laws); any signal may be logged


def law_options() -> dict[str, tuple[list[str], float, str]]:
    """init's options for the law variants' own settings, from the registry:
    field name -> (the laws that have it, its default, its comment)."""
    options: dict[str, tuple[list[str], float, str]] = {}
    for name, entry in ILC_LAWS.items():
        comments = field_comments(entry.variant)
        defaults = entry.variant()
        for item in dataclasses.fields(entry.variant):
            laws, _, _ = options.setdefault(
                item.name,
                (
                    [],
                    getattr(defaults, item.name),
                    " ".join(line.lstrip("# ") for line in comments.get(item.name, [])),
                ),
            )
            laws.append(name)
    return options


PAUSE_ENV = "SCILC_LEARN_PAUSE_BEFORE_COMMIT_S"  # tests: a window to kill -9 in
# Sizes, bounded before anything is allocated; the memory budget is the runs'
# (core.files.MEMORY_FRACTION of the machine's physical memory).
MAX_ROWS = 10_000_000  # of a trial file and of a played signal
CSV_CELL_BYTES = 32  # a number as text and its comma (repr(float): <= 24 chars)
CSV_READ_FACTOR = 6  # the file, its text, the table: bytes per byte of a CSV
WORK_BYTES_PER_CELL = 64  # a trial's or a played signal's float and its copies
IDENTIFICATION_MEMBERS = ("identification_inputs", "identification_signals")
NPZ_MEMBER_OVERHEAD = 4096  # a member's zip entry and .npy header


# ---- sizes and files -------------------------------------------------------------
def _reason(error: BaseException) -> str:
    text = getattr(error, "strerror", None) or str(error) or type(error).__name__
    return " ".join(str(text).split())[:200]


def read_regular(path: Path, what: str, max_bytes: float, missing: str = "") -> bytes:
    """The bytes of ``path``, a regular file of at most ``max_bytes``
    (:func:`scilc_drake.core.files.read_user_file`: a folder, FIFO or device is
    named as such and never read, a file too big is refused by its size)."""
    if missing and not os.path.lexists(path):
        raise LearnError(missing)
    return read_user_file(path, what, int(max_bytes), binary=True)


def npz_members(data: bytes, path: Path) -> dict[str, tuple[tuple, np.dtype]]:
    """{name: (shape, dtype)} of an npz, from its .npy headers: nothing loaded."""
    members = {}
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as archive:
            for info in archive.infolist():
                if not info.filename.endswith(".npy"):
                    raise LearnError(f"{path}: {info.filename!r} is not an array")
                with archive.open(info) as stream:
                    version = np.lib.format.read_magic(stream)
                    if version == (1, 0):
                        header = np.lib.format.read_array_header_1_0(stream)
                    else:
                        header = np.lib.format.read_array_header_2_0(stream)
                shape, _, dtype = header
                size = math.prod(shape) * dtype.itemsize
                if info.file_size > size + NPZ_MEMBER_OVERHEAD:
                    raise LearnError(
                        f"{path}: {info.filename} holds {info.file_size:,} bytes "
                        f"for an array of {size:,}"
                    )
                members[info.filename[: -len(".npy")]] = (tuple(shape), dtype)
    except LearnError:
        raise
    except Exception as error:  # BadZipFile, ValueError (a bad header), EOFError
        raise LearnError(f"{path} is unreadable ({_reason(error)})") from None
    return members


def _load_npz(data: bytes, path: Path) -> dict[str, np.ndarray]:
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as arrays:
            return {name: arrays[name] for name in arrays.files}
    except Exception as error:  # zipfile.BadZipFile, OSError, ValueError
        raise LearnError(f"{path} is unreadable ({_reason(error)})") from None


def _write(path: Path, write) -> None:
    """atomic_write, an OSError (a full disk, a read-only folder) in one line."""
    try:
        atomic_write(path, write)
    except OSError as error:
        raise LearnError(f"cannot write {path} ({_reason(error)})") from None


def _lock(folder: Path) -> RunFolderLock:
    """The folder's lock, held by the verb that writes it; busy: one line.

    The lock (which opens no link and no FIFO) also gives the folder its
    identity: a run's or a sweep's folder is refused."""
    try:
        return RunFolderLock(folder, kind="learn")
    except RunFolderError as error:
        if "being written" not in str(error):
            raise LearnError(str(error)) from None
        raise LearnError(
            f"{error}; scilc learn changes a folder one command at a time: "
            "try again when it has finished"
        ) from None
    except OSError as error:
        raise LearnError(f"cannot lock {folder} ({_reason(error)})") from None


# ---- settings --------------------------------------------------------------------
def _numbers(text: str, label: str) -> list[float]:
    try:
        if "_" in text:  # Python's float() reads 1_0 as 10
            raise ValueError(text)
        values = [float(x) for x in text.split(",")]
    except ValueError:
        raise LearnError(
            f"{label} needs comma-separated numbers, got {text!r}"
        ) from None
    if not values or not all(np.isfinite(values)):
        raise LearnError(f"{label} must be finite numbers, got {text!r}")
    return values


def read_settings(folder: Path) -> LearningSettings:
    """The folder's settings (format 1 or 2), every rule checked: one line
    naming the file when it is missing, unreadable or damaged."""
    try:
        mode = os.stat(folder).st_mode
    except OSError:
        raise LearnError(
            f"{folder} is not a learning folder (no such folder)"
        ) from None
    if not stat.S_ISDIR(mode):
        raise LearnError(f"{folder} is not a learning folder (it is {file_kind(mode)})")
    path = folder / SETTINGS_FILE
    data = read_regular(
        path,
        "settings",
        SETTINGS_MAX_BYTES,
        missing=f"{folder} is not a learning folder ({path} is missing)",
    )
    from scilc_drake.core.yaml_safety import check_yaml

    try:
        text = data.decode()
        check_yaml(text, str(path))
        plain = load_settings_text(text, str(path))
    except (UnicodeDecodeError, InputError) as error:
        raise LearnError(f"{path} is unreadable ({_reason(error)})") from None
    version = plain.get("format_version")
    if not isinstance(version, int) or version > FORMAT_VERSION:
        raise LearnError(
            f"{folder} was written by format version {version}; this scilc reads "
            f"up to {FORMAT_VERSION} (a newer scilc wrote it)"
        )
    try:
        settings = parse_settings(plain, str(path))
        settings.validate()
    except LearnError as error:
        raise LearnError(f"{path} is damaged ({error})") from None
    return settings


# ---- states ----------------------------------------------------------------------
def _state_path(folder: Path, index: int) -> Path:
    return folder / STATES_FOLDER / f"{index:03d}.npz"


def _state_index(name: str) -> int | None:
    """NNN of a state file's name (three digits or more, as _state_path writes)."""
    stem, dot, suffix = name.partition(".")
    if dot and suffix == "npz" and stem.isascii() and stem.isdigit():
        index = int(stem)
        if f"{index:03d}" == stem:
            return index
    return None


def state_indices(folder: Path) -> list[int]:
    """The indices of the folder's states, sorted numerically (999 < 1000)."""
    try:
        with os.scandir(folder / STATES_FOLDER) as entries:
            found = [_state_index(entry.name) for entry in entries]
    except FileNotFoundError:
        return []
    except OSError as error:
        raise LearnError(
            f"{folder / STATES_FOLDER} is unreadable ({_reason(error)})"
        ) from None
    return sorted(index for index in found if index is not None)


def _summary_text(summary: dict) -> str:
    """summary.json's text; never NaN or Infinity (JSON has neither)."""
    try:
        return json.dumps(summary, indent=2, allow_nan=False) + "\n"
    except ValueError:
        raise LearnError(
            "the learning summary holds a number that is not finite (NaN or "
            "infinity); 'scilc learn undo' drops the trial that brought it"
        ) from None


def write_state(
    folder: Path,
    index: int,
    state: LearningState,
    summary: dict,
    identification: dict | None = None,
) -> None:
    text = json.dumps(summary, allow_nan=False)
    identification = identification or {}

    def save(stream):
        pace = dict(identification)
        if state.pace_history is not None:  # a pace basis: the window's thetas
            pace = {
                "pace_history": state.pace_history,
                "pace_design": state.pace_design,
            }
        np.savez(
            stream,
            signal_history=state.signal_history,
            term_history=state.term_history,
            iteration=np.array(state.iteration),
            summary_json=np.array(text),
            **pace,
        )

    pause = float(os.environ.get(PAUSE_ENV, "0") or 0)
    if pause > 0:
        time.sleep(pause)
    _write(_state_path(folder, index), save)


def read_state(
    folder: Path,
    settings: dict,
    below: int | None = None,
    identification: dict | None = None,
) -> tuple[int, LearningState, dict]:
    """(index, state, summary) of the folder's current state (or the last one
    before index ``below``), its arrays' shapes checked against the settings
    before they are loaded; ``identification``, when given, is filled with
    the state's identification arrays (empty when it has none)."""
    indices = [i for i in state_indices(folder) if below is None or i < below]
    if not indices:
        raise LearnError(f"{folder} has no learning state ({STATES_FOLDER}/ is empty)")
    path = _state_path(folder, indices[-1])
    grid = settings.grid
    history = (
        len(settings.ilc.learning_rates),
        grid.num_points,
        len(settings.channels),
    )
    data = read_regular(path, "state", memory_budget())
    members = npz_members(data, path)
    expected = {"signal_history": history, "term_history": history, "iteration": ()}
    terms = PACE_BASES[settings.ilc.pace_basis].size
    if terms > 1:  # (m+1, K, N, dim) thetas, (m+1, N, K) their paces
        expected["pace_history"] = (history[0], terms, *history[1:])
        expected["pace_design"] = (history[0], history[1], terms)
    for name, shape in expected.items():
        if name not in members or members[name][0] != shape:
            raise LearnError(
                f"{path} is damaged ({name} is not an array of shape {shape})"
            )
        # real numbers only: a complex array would lose its imaginary part
        # (with a warning) and an object array is not data
        if members[name][1].kind not in "fiu" or members[name][1].hasobject:
            raise LearnError(
                f"{path} is damaged ({name} holds {members[name][1]} values, not "
                "real numbers)"
            )
    if members.get("summary_json", ((None,), None))[0] != ():
        raise LearnError(f"{path} is damaged (no summary)")
    kept = [members.get(name) for name in IDENTIFICATION_MEMBERS]
    if any(kept):  # optional (states before them, init's): both or neither
        shapes = {m[0] if m else None for m in kept}
        (shape,) = shapes if len(shapes) == 1 else (None,)
        if (
            shape is None
            or len(shape) != 3
            or not 1 <= shape[0] <= IDENTIFICATION_TRIALS
            or shape[1:] != history[1:]
            or any(m[1].kind != "f" for m in kept)
        ):
            raise LearnError(
                f"{path} is damaged (identification_inputs and _signals are not "
                f"two float arrays of shape (1 to {IDENTIFICATION_TRIALS}, "
                f"{history[1]}, {history[2]}))"
            )
    arrays = _load_npz(data, path)
    if any(kept) and not (
        np.all(np.isfinite(arrays["identification_inputs"]))
        and not np.any(np.isinf(arrays["identification_signals"]))
    ):  # the signals are NaN where a trial did not reach, never infinite
        raise LearnError(f"{path} is damaged (non-finite identification arrays)")
    try:
        state = LearningState(
            np.asarray(arrays["signal_history"], float),
            np.asarray(arrays["term_history"], float),
            int(arrays["iteration"]),
            pace_history=(
                np.asarray(arrays["pace_history"], float) if terms > 1 else None
            ),
            pace_design=np.asarray(arrays["pace_design"], float) if terms > 1 else None,
        )
        if terms > 1:  # what the fit needs of them (else a trial gets the blame)
            check_pace_state(state.pace_history, state.pace_design)
        summary = json.loads(str(arrays["summary_json"]))
        assert isinstance(summary, dict) and isinstance(summary["iterations"], list)
    except Exception as error:  # ValueError, TypeError, KeyError, AssertionError
        raise LearnError(f"{path} is damaged ({_reason(error)})") from None
    if identification is not None:  # the caller's dict gets them
        identification.clear()
        if any(kept):
            identification.update(
                {
                    name: np.asarray(arrays[name], float)
                    for name in IDENTIFICATION_MEMBERS
                }
            )
    return indices[-1], state, summary


def _sync_summary(folder: Path, summary: dict) -> None:
    """summary.json is a view of the current state (repaired after a kill)."""
    path = folder / SUMMARY_FILE
    text = _summary_text(summary)
    if _reads_as(path, text):
        return
    _write(path, lambda stream: stream.write(text.encode()))


def _reads_as(path: Path, text: str) -> bool:
    """Whether ``path`` is a regular file holding ``text`` (read only if it may)."""
    expected = text.encode()
    try:
        return read_regular(path, "summary", len(expected)) == expected
    except InputError:  # missing, not a regular file, another size
        return False


def _repair_summary(folder: Path, settings: LearningSettings, summary: dict) -> None:
    """play/show: rewrite a summary.json a kill left behind, under the lock.

    Skipped while another command holds the lock (it syncs the summary
    itself) or when the folder cannot be locked (read-only): these verbs read.
    """
    if _reads_as(folder / SUMMARY_FILE, _summary_text(summary)):
        return
    try:
        lock = _lock(folder)
    except LearnError:
        return
    try:
        _, _, summary = read_state(folder, settings)  # the current one, locked
        _sync_summary(folder, summary)
    finally:
        lock.release()


# ---- time series files -----------------------------------------------------------
def _trial_limit(path: Path, channels: list[str], rows: int | None = None) -> float:
    """The largest trial file read: ``rows`` (MAX_ROWS) rows of time and
    every channel."""
    cells = (MAX_ROWS if rows is None else rows) * (len(channels) + 1)
    if path.suffix.lower() == ".npz":
        return cells * 8 + (len(channels) + 1) * NPZ_MEMBER_OVERHEAD
    return cells * CSV_CELL_BYTES + SETTINGS_MAX_BYTES  # and a header row


def read_series(
    path: Path,
    channels: list[str],
    what: str = "trial file",
    max_rows: int | None = None,
    min_rows: int = 2,
) -> tuple[np.ndarray, np.ndarray, bytes]:
    """(times (n,), values (n, channels), the file's bytes) of a CSV or .npz log.

    CSV: a header row ``time_s,NAME,...`` (the folder's channels, any order),
    commas between numbers. npz: 1-D arrays ``time_s`` and one per channel, of
    one length. Sizes are bounded before anything is allocated: the file's
    bytes, an npz member's shape (read from its header), and the rows.
    """
    max_rows = MAX_ROWS if max_rows is None else max_rows  # (read at the call)
    limit = _trial_limit(path, channels, max_rows)
    npz = path.suffix.lower() == ".npz"
    try:
        size = os.stat(path).st_size
    except OSError:
        size = 0  # read_regular says why
    if size <= limit:  # (over it: read_regular says so)
        factor = 2 if npz else CSV_READ_FACTOR  # the bytes, the arrays (the text)
        check_memory(factor * size, f"reading {path} ({size:,} bytes)")
    data = read_regular(path, what, limit)
    header, columns = (_npz_columns if npz else _csv_columns)(path, data, channels)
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
    if times.size < min_rows:
        raise LearnError(
            f"{path}: a trial needs at least two samples"
            if min_rows == 2
            else f"{path}: a {what} needs at least {min_rows} row(s)"
        )
    if times.size > max_rows:
        raise LearnError(f"{path}: {times.size:,} rows; at most {max_rows:,}")
    check_memory(
        times.size * (len(channels) + 1) * WORK_BYTES_PER_CELL,
        f"learning from {path} ({times.size:,} rows x {len(channels)} channel(s))",
    )
    values = np.column_stack([columns[name] for name in channels])
    if not (np.all(np.isfinite(times)) and np.all(np.isfinite(values))):
        raise LearnError(f"{path}: NaN or infinite values")
    if times[0] != 0.0:
        raise LearnError(f"{path}: time_s must start at 0, starts at {times[0]}")
    if np.any(np.diff(times) <= 0):
        k = int(np.argmax(np.diff(times) <= 0))
        raise LearnError(f"{path}: time_s must increase strictly (row {k + 2})")
    return times, values, data


def _npz_columns(path: Path, data: bytes, channels: list[str]):
    members = npz_members(data, path)
    header = list(members)
    if "time_s" not in members:
        raise LearnError(f"{path}: no time_s array (it has {', '.join(header)})")
    if any(name != "time_s" and name not in channels for name in header):
        return header, {}  # read_series names the unknown ones
    rows = members["time_s"][0]
    for name, (shape, dtype) in members.items():
        if len(shape) != 1:
            raise LearnError(
                f"{path}: {name} must be a 1-D array, it has shape {shape}"
            )
        if dtype.kind not in "iuf":
            raise LearnError(f"{path}: {name} is not an array of numbers ({dtype})")
        if shape[0] > MAX_ROWS:
            raise LearnError(
                f"{path}: {name} has {shape[0]:,} rows; at most {MAX_ROWS:,}"
            )
        if shape != rows:
            raise LearnError(
                f"{path}: {name} has {shape[0]} values, time_s has {rows[0]}"
            )
    arrays = _load_npz(data, path)
    return header, {name: np.asarray(a, float) for name, a in arrays.items()}


def _csv_columns(path: Path, data: bytes, channels: list[str]):
    del channels  # the header names them; read_series compares
    try:
        text = data.decode()
    except UnicodeDecodeError as error:
        raise LearnError(f"{path} is unreadable ({_reason(error)})") from None
    del data
    first = next((line for line in io.StringIO(text) if line.strip()), None)
    if first is None:
        raise LearnError(f"{path} is empty")
    first = first.rstrip("\r\n")
    header = [name.strip() for name in first.split(",")]
    if len(header) == 1 and any(mark in first for mark in ";\t| "):
        raise LearnError(f"{path}: the columns must be separated by commas")
    if header[0] != "time_s":
        raise LearnError(
            f"{path}: no header row starting with time_s (got {first[:60]!r})"
        )
    if "" in header:
        raise LearnError(f"{path}: an empty column name (a trailing comma?)")

    def rows():  # the data rows, blank lines skipped
        lines = (line for line in io.StringIO(text) if line.strip())
        next(lines)
        return lines

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "input contained no data"
            table = np.loadtxt(
                rows(), delimiter=",", comments=None, ndmin=2, dtype=float
            )
    except ValueError as error:
        raise LearnError(_csv_error(path, rows(), len(header), error)) from None
    if table.size and table.shape[1] != len(header):
        raise LearnError(f"{path}: every row needs {len(header)} values (row 2)")
    columns = {name: table[:, k] for k, name in enumerate(header)} if table.size else {}
    return header, columns


def _csv_error(path: Path, lines, width: int, error: ValueError) -> str:
    """The first bad row's message (np.loadtxt's is about its own row count)."""
    for row, line in enumerate(lines, start=2):
        cells = line.split(",")
        if len(cells) != width:
            return (
                f"{path}: every row needs {width} values (row {row} has {len(cells)})"
            )
        for cell in cells:
            try:
                float(cell)
            except ValueError:
                return f"{path}: a value that is not a number (row {row}: {cell.strip()[:40]!r})"
    return f"{path}: a value that is not a number ({_reason(error)})"


def write_series(path: Path, times, values, channels: list[str]) -> None:
    """The CSV play writes, streamed (no text of the whole table in memory)."""
    values = np.asarray(values, float).reshape(len(times), -1)

    def write(stream):
        stream.write(("time_s," + ",".join(channels) + "\n").encode())
        for start in range(0, len(times), 10_000):
            rows = [
                ",".join(repr(float(x)) for x in (t, *row))
                for t, row in zip(
                    times[start : start + 10_000],
                    values[start : start + 10_000],
                    strict=True,
                )
            ]  # repr: a float read back is the float written
            stream.write(("\n".join(rows) + "\n").encode())

    _write(path, write)


def _finite_state(state: LearningState) -> bool:
    return bool(
        np.all(np.isfinite(state.signal_history))
        and np.all(np.isfinite(state.term_history))
        and (state.pace_history is None or np.all(np.isfinite(state.pace_history)))
    )


# ---- the verbs -------------------------------------------------------------------
def _initial_summary(settings: LearningSettings) -> dict:
    return {
        "simulation": "learn",
        "method": settings.ilc.method,
        "law": settings.ilc.law_name,
        "channels": settings.channels,
        "bound_24": settings.bound(),
        # as the simulations' summaries: named only when there is one
        **(
            {"pace_basis": settings.ilc.pace_basis}
            if settings.ilc.pace_basis != "none"
            else {}
        ),
        "iterations": [],
    }


def _dry_run(ilc: PeriodVaryingILC, n: int) -> None:
    """init: what add and play will do, done once on a unit-amplitude trial of
    Td, so settings every later verb would refuse are refused now (learning
    rates or gains so large that the update overflows, a grid the spline of
    play cannot take)."""
    grid = ilc.grid
    times = grid.points
    values = np.repeat(np.sin(2 * np.pi * times / grid.desired_period_s)[:, None], n, 1)
    overflow = LearnError(
        "these settings overflow on a trial of amplitude 1 (the learning rates "
        "or the gains are too large)"
    )
    try:
        with np.errstate(all="ignore"):
            state = ilc.update(
                ilc.initial_state(np.zeros(n)), times, values, grid.desired_period_s
            )
    except ValueError as error:
        raise LearnError(f"these settings cannot learn ({_reason(error)})") from None
    if not _finite_state(state) or _playable(ilc, state, times) is None:
        raise overflow


def _playable(ilc: PeriodVaryingILC, state: LearningState, times) -> np.ndarray | None:
    """The state's signal at ``times`` (a trial of Td's), None if not finite."""
    period = times[-1]
    try:
        with np.errstate(all="ignore"):
            values = ilc.signal_at(state, times, period)
    except ValueError:  # the spline of a signal near the float range's edge
        return None
    return values if np.all(np.isfinite(values)) else None


def _settings_from(args) -> LearningSettings:
    """init's options as settings (their syntax; LearningSettings.validate
    does the rest, with the scenarios' rules for the ilc block)."""
    rates = _numbers(args.learning_rates, "--learning-rates")
    if any(rate < 0 for rate in rates):
        raise LearnError(f"--learning-rates must be >= 0, got {args.learning_rates}")
    if args.memory_m is not None and args.memory_m < 0:
        raise LearnError(f"--memory-m must be >= 0, got {args.memory_m}")
    if args.memory_m is not None and len(rates) != args.memory_m + 1:
        raise LearnError(
            f"--learning-rates needs m + 1 = {args.memory_m + 1} entries for "
            f"--memory-m {args.memory_m}, got {len(rates)}"
        )
    text = "u" if args.channels is None else args.channels
    channels = check_channels([name.strip() for name in text.split(",")])
    law = law_variant(args.law)
    own = {f.name for f in dataclasses.fields(law)}
    for name in law_options():
        value = getattr(args, name)
        if value is None:
            continue
        if name not in own:  # ignored options are errors
            raise LearnError(
                f"--{name.replace('_', '-')} is not for --law {args.law} (its "
                f"variant !{type(law).__name__} has no {name})"
            )
        setattr(law, name, value)
    if args.pace_ridge is not None and args.pace_basis == "none":
        raise LearnError("--pace-ridge is for --pace-basis rate or rate2; drop it")
    ilc = IlcConfig(
        method=args.method,
        law=law,
        memory_m=len(rates) - 1,
        learning_rates=rates,
        grid_step_s=float(args.grid_step_s),
        derivative_filter_cutoff_hz=(
            0.0 if args.filter_cutoff_hz is None else args.filter_cutoff_hz
        ),
        pace_basis=args.pace_basis,
    )
    if args.pace_ridge is not None:
        ilc.pace_ridge = args.pace_ridge
    settings = LearningSettings(
        channels=channels, desired_period_s=float(args.desired_period_s), ilc=ilc
    )
    n = len(channels)
    for name in MODEL_MATRICES:
        text = getattr(args, name)
        if text is not None:
            setattr(settings, name, _numbers(text, f"--{name.replace('_', '-')}"))
    if args.cb is not None:
        cb = _numbers(args.cb, "--cb")
        settings.system_CB = cb * n if len(cb) == 1 else cb
    if args.impulse_response is not None:
        settings.impulse_response = _read_impulse_response(
            args.impulse_response, channels, float(args.grid_step_s)
        )
    return settings


def _read_impulse_response(path: Path, channels: list[str], step: float) -> list:
    """An impulse-response file (``identify`` writes one): time_s = 0, step,
    2 step, ... (the grid's step), one column h_0, h_1, ... per channel."""
    times, values, _ = read_series(
        path, channels, "--impulse-response file", max_rows=MAX_TAPS, min_rows=1
    )
    lags = np.arange(times.size) * step
    if not np.allclose(times, lags, rtol=1e-9, atol=1e-9 * step):
        raise LearnError(
            f"{path}: time_s must be 0, {step:g}, {2 * step:g}, ... (the grid step "
            "--grid-step-s; one row per tap)"
        )
    return [values[:, k].tolist() for k in range(values.shape[1])]


def _check_init_target(folder: Path, force: bool) -> None:
    try:
        mode = os.stat(folder).st_mode
    except FileNotFoundError:
        return
    except OSError as error:
        raise LearnError(f"cannot use {folder} ({_reason(error)})") from None
    if not stat.S_ISDIR(mode):
        raise LearnError(
            f"{folder} is {file_kind(mode)}, not a folder; choose a folder"
        )
    try:
        names = {entry.name for entry in os.scandir(folder)} - {
            LOCK_FILE,
            FOLDER_ID_FILE,
        }
    except OSError as error:
        raise LearnError(f"cannot use {folder} ({_reason(error)})") from None
    if names and not force:
        raise LearnError(f"{folder} is not empty; choose a new folder or add --force")


def _remove_written(folder: Path) -> None:
    """What `init` writes and nothing else: settings.yaml, summary.json,
    states/NNN.npz (files or links, never what a link points to), then
    states/ if that leaves it empty."""
    for name in (SETTINGS_FILE, SUMMARY_FILE):
        path = folder / name
        if path.is_symlink() or path.is_file():
            path.unlink()
    states = folder / STATES_FOLDER
    if states.is_symlink() or not states.is_dir():
        return
    for index in state_indices(folder):
        path = _state_path(folder, index)
        if path.is_symlink() or path.is_file():
            path.unlink()
    with contextlib.suppress(OSError):
        states.rmdir()


def init(args) -> str:
    folder = args.folder
    _check_init_target(folder, args.force)  # early: before reading anything
    try:
        settings = _settings_from(args)
        ilc = settings.validate()
    except LearnError as error:  # name the options the user gave
        raise LearnError(as_options(str(error))) from None
    channels, n = settings.channels, len(settings.channels)
    if args.first is not None:
        times, values, _ = read_series(args.first, channels, "--first file")
        with np.errstate(all="ignore"):
            first = make_alignment("stretch").to_grid(
                ilc.grid, times, values, times[-1]
            )[0]
        if not np.all(np.isfinite(first)):
            raise LearnError(f"{args.first}: its values overflow on the grid")
    else:
        first = np.zeros((ilc.grid.num_points, n))
    _dry_run(ilc, n)
    summary = _initial_summary(settings)
    text = settings_text(settings)
    writing = False
    lock = _lock(folder)  # makes the folder; on release, removes what it made
    try:  # if nothing else is left, as after a failed init
        _check_init_target(folder, args.force)  # again, now that it is ours
        writing = True
        if args.force:
            _remove_written(folder)
        _write(folder / SETTINGS_FILE, lambda s: s.write(text.encode()))
        write_state(folder, 0, ilc.initial_state(first), summary)
        _sync_summary(folder, summary)
    except BaseException:
        if writing:  # what this init wrote (the lock keeps any other init out)
            _remove_written(folder)
        lock.release(discard=True)
        raise
    lock.release()
    return f"learn: {folder} ready ({n} channel(s): {', '.join(channels)})"


def _play_target(out: Path, folder: Path, force: bool, what: str = "signal") -> Path:
    """The file play writes: never in the learning folder (nor in any folder
    scilc identifies), never a folder, device or FIFO (or a link to one), an
    existing file only with --force (a link to one: the file it points to,
    replaced atomically); see :func:`scilc_drake.core.results.check_output_file`."""
    try:
        target, home = out.resolve(), folder.resolve()
    except (OSError, RuntimeError) as error:  # a loop of links
        raise LearnError(f"--out {out}: {_reason(error)}") from None
    if target == home or home in target.parents:  # also one from before identities
        raise LearnError(
            f"--out {out} is inside the learning folder {folder}; write the "
            f"{what} elsewhere"
        )
    return check_output_file(out, "--out", force)


def _check_trial_period(period: float, label: str) -> float:
    """A trial's length T_i in the range Td may have (a subnormal T made the
    stretch factor Td / T infinite: an index overflow, a traceback)."""
    if not (np.isfinite(period) and MIN_PERIOD_S <= period <= MAX_PERIOD_S):
        raise LearnError(
            f"{label} must be between {MIN_PERIOD_S:g} and {MAX_PERIOD_S:g} s, "
            f"got {period}"
        )
    return period


def play(args) -> str:
    settings = read_settings(args.folder)
    _, state, summary = read_state(args.folder, settings)
    period = _check_trial_period(args.period_s, "--period-s")
    ilc = settings.make_ilc()
    if args.rate_hz is None:  # the grid step scaled to T: the grid's own points
        count = ilc.grid.num_intervals
    else:
        if not np.isfinite(args.rate_hz) or args.rate_hz <= 0:
            raise LearnError(f"--rate-hz must be positive, got {args.rate_hz}")
        rows = period * args.rate_hz
        if rows > MAX_ROWS:
            raise LearnError("--rate-hz gives more than ten million rows")
        count = max(1, int(np.ceil(rows - 1e-9)))
    n = len(settings.channels)
    check_memory(
        (count + 1) * (n + 1) * WORK_BYTES_PER_CELL,
        f"the signal ({count + 1:,} rows x {n} channel(s))",
    )
    out = _play_target(args.out, args.folder, args.force)
    _repair_summary(args.folder, settings, summary)
    times = np.linspace(0.0, period, count + 1)  # the last row at exactly T
    values = _playable(ilc, state, times)
    if values is None:
        raise LearnError(f"the signal for T = {period} s is not finite")
    write_series(out, times, values, settings.channels)
    return f"learn: {args.out} ({count + 1} rows, T = {period} s)"


def add(args) -> str:
    read_settings(args.folder)  # a learning folder, before its lock is taken
    lock = _lock(args.folder)
    try:
        return _add(args, read_settings(args.folder))  # the settings, locked
    finally:
        lock.release()


def _identification_after(ilc, state, kept: dict, times, values, period) -> dict:
    """The identification arrays with this trial appended (the last
    IDENTIFICATION_TRIALS): the grid signal it played (as meant: at its
    period) and its learning signal on the grid (NaN where it did not reach)."""
    design = ilc.trial_pace_design(period) if ilc.uses_pace else None
    played = state.next_signal if design is None else ilc.pace_signal(state, design)
    aligned, valid = ilc.alignment.to_grid(ilc.grid, times, values, period)
    aligned = np.array(aligned, dtype=float)
    aligned[~np.asarray(valid, bool)] = np.nan
    inputs = kept.get("identification_inputs", np.zeros((0, *played.shape)))
    signals = kept.get("identification_signals", np.zeros((0, *aligned.shape)))
    return {
        "identification_inputs": np.concatenate([inputs, played[None]])[
            -IDENTIFICATION_TRIALS:
        ],
        "identification_signals": np.concatenate([signals, aligned[None]])[
            -IDENTIFICATION_TRIALS:
        ],
    }


def _add(args, settings: LearningSettings) -> str:
    folder = args.folder
    identification: dict = {}
    index, state, summary = read_state(folder, settings, identification=identification)
    times, values, data = read_series(args.trial, settings.channels)
    digest = hashlib.sha256(data).hexdigest()
    del data
    records = summary["iterations"]
    if records and records[-1].get("trial_sha256") == digest and not args.force:
        raise LearnError(
            f"{args.trial} is the trial added last (the same file); add it again "
            "with --force"
        )
    period = _check_trial_period(float(times[-1]), f"{args.trial}: its length")
    ilc = settings.make_ilc()
    try:
        with np.errstate(all="ignore"):  # overflow: refused below, by its result
            kept = _identification_after(
                ilc, state, identification, times, values, period
            )
            new_state = ilc.update(state, times, values, period)  # eq. (23)
            metrics = error_metrics(values[:, 0] if values.shape[1] == 1 else values)
    except ValueError as error:
        raise LearnError(f"{args.trial}: {error}") from None
    if not (
        _finite_state(new_state)
        and all(map(math.isfinite, metrics.values()))
        and _playable(ilc, new_state, ilc.grid.points) is not None
    ):
        raise LearnError(
            f"{args.trial}: its values (largest {np.max(np.abs(values)):.3g}) are too "
            "large: the next signal or its error metrics would not be finite"
        )
    record = {"iteration": len(records) + 1, "period": period, **metrics}
    record["trial_sha256"] = digest
    new_summary = {**summary, "iterations": [*records, record]}
    _summary_text(new_summary)  # JSON-safe, before anything is written
    write_state(folder, index + 1, new_state, new_summary, kept)  # the commit
    _sync_summary(folder, new_summary)
    return (
        f"learn: iteration {record['iteration']} added (T = {period:.6g} s, "
        f"max_error {record['max_error']:.4g}); next: scilc learn play {folder} "
        "--period-s T --out FILE.csv"
    )


def undo(args) -> str:
    read_settings(args.folder)  # a learning folder, before its lock is taken
    lock = _lock(args.folder)
    try:
        settings = read_settings(args.folder)
        index, _, _ = read_state(args.folder, settings)
        if index == 0:
            raise LearnError(f"{args.folder} has no trial to undo")
        _, _, summary = read_state(args.folder, settings, below=index)
        try:
            _state_path(args.folder, index).unlink()
        except OSError as error:
            raise LearnError(
                f"cannot remove {_state_path(args.folder, index)} ({_reason(error)})"
            ) from None
        _sync_summary(args.folder, summary)
    finally:
        lock.release()
    return f"learn: iteration {index} undone; {len(summary['iterations'])} remain"


# identify's default number of taps, and its work bound (trials x N x K^2)
DEFAULT_TAPS = 100
MAX_IDENTIFY_WORK = 2e11


def identify(args) -> str:
    """Fit an impulse response per channel to the folder's last trials
    (core.ilc.impulse_response.identify_impulse_response) and write it as a file
    init's --impulse-response reads."""
    settings = read_settings(args.folder)
    out = _play_target(args.out, args.folder, args.force, "impulse response")
    identification: dict = {}
    read_state(args.folder, settings, identification=identification)
    if not identification:
        raise LearnError(
            f"{args.folder} keeps no trials to identify from yet (add trials "
            "first; states written before this version keep none)"
        )
    inputs = identification["identification_inputs"]
    signals = identification["identification_signals"]
    if inputs.shape[0] < 2:
        raise LearnError(
            f"{args.folder} keeps {inputs.shape[0]} trial; identify needs two or "
            "more with different inputs"
        )
    grid_points = inputs.shape[1]
    taps = args.taps
    if not 1 <= taps <= min(MAX_TAPS, grid_points - 1):
        raise LearnError(
            f"--taps must be 1 to {min(MAX_TAPS, grid_points - 1)} (the grid's "
            f"{grid_points} points), got {taps}"
        )
    if not (math.isfinite(args.ridge) and args.ridge >= 0):
        raise LearnError(f"--ridge must be >= 0, got {args.ridge}")
    check_memory(
        8.0 * grid_points * taps * 3,
        f"the identification ({grid_points:,} points x {taps} taps)",
    )
    work = (inputs.shape[0] - 1) * grid_points * taps**2
    if work > MAX_IDENTIFY_WORK:
        raise LearnError(
            f"identify: {inputs.shape[0]} trials x {grid_points:,} points x {taps}^2 "
            f"taps is {work:.3g} operations (at most {MAX_IDENTIFY_WORK:.0e}): use "
            "fewer taps"
        )
    channels = settings.channels
    columns, notes = [], []
    for k, name in enumerate(channels):
        try:
            impulse, residual = identify_impulse_response(
                inputs[:, :, k], signals[:, :, k], taps, args.ridge
            )
        except (ValueError, np.linalg.LinAlgError) as error:
            raise LearnError(f"identify, channel {name}: {_reason(error)}") from None
        if not (np.all(np.isfinite(impulse)) and np.isfinite(residual)):
            raise LearnError(
                f"identify, channel {name}: the fit is not finite (the trials' "
                "values are too large)"
            )
        columns.append(impulse)
        notes.append(f"{name} residual {residual:.3g}")
    step = settings.ilc.grid_step_s
    write_series(out, np.arange(taps) * step, np.column_stack(columns), channels)
    return (
        f"learn: impulse response of {taps} taps from {inputs.shape[0]} trials -> "
        f"{out} ({'; '.join(notes)}: the part of the trials' changes it does not "
        "explain); use it with scilc learn init --law norm-optimal "
        "--impulse-response FILE"
    )


def show(args) -> str:
    settings = read_settings(args.folder)
    _, state, summary = read_state(args.folder, settings)
    _repair_summary(args.folder, settings, summary)
    records = summary["iterations"]
    ilc = settings.ilc
    lines = [
        f"{args.folder}: {len(records)} iteration(s); method {ilc.method}, "
        f"law {ilc.law_name}, Td {settings.desired_period_s} s, "
        f"channels {', '.join(settings.channels)}",
        f"learning rates {ilc.learning_rates} (m = {ilc.memory_m})",
    ]
    if ilc.pace_basis != "none":
        lines.append(f"pace basis {ilc.pace_basis} (ridge {ilc.pace_ridge:g})")
    for record in records[-3:]:
        lines.append(
            f"  iteration {record['iteration']}: T = {record['period']:.6g} s, "
            f"max_error {record['max_error']:.4g}, rms_error {record['rms_error']:.4g}"
        )
    if settings.impulse_response is not None:
        taps = len(settings.impulse_response[0])
        own = "; ".join(
            f"{f.name.replace('_', ' ')} {getattr(ilc.law, f.name):g}"
            for f in dataclasses.fields(ilc.law)
        )
        lines.append(f"model: an impulse response of {taps} taps per channel; {own}")
    bound = summary.get("bound_24")
    lines.append(
        f"bound (24): {bound:.4g}" if bound is not None
        else "bound (24): give C B at init (--cb) to compute it"
    )  # fmt: skip
    return "\n".join(lines)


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
    except Exception:  # not the user's input: a bug in scilc, reported as one
        from scilc_drake.app.cli_common import report_internal_error

        return report_internal_error("scilc learn")
