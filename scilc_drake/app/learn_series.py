"""The time-series files scilc learn reads and writes: a trial's log, the
signal to play, an impulse response.

CSV (a header row ``time_s,NAME,...``) or .npz (1-D arrays ``time_s`` and
one per channel). Reading bounds the file's bytes, an npz member's shape
(from its header) and the rows before anything is allocated, and checks the
channels and times (:func:`read_series`); writing streams the rows, each
float as ``repr`` writes it (:func:`write_series`), to a file outside the
learning folder (:func:`output_target`). Imports no Drake.
"""

from __future__ import annotations

import io
import os
import warnings
from pathlib import Path

import numpy as np

from scilc_drake.app.learn_files import (
    NPZ_MEMBER_OVERHEAD,
    load_npz,
    npz_members,
    read_regular,
    reason,
    write_file,
)
from scilc_drake.app.learn_settings import SETTINGS_MAX_BYTES, LearnError, check_memory
from scilc_drake.core.results import check_output_file

# Sizes, bounded before anything is allocated; the memory budget is the runs'
# (core.files.MEMORY_FRACTION of the machine's physical memory).
MAX_ROWS = 10_000_000  # of a trial file and of a played signal
CSV_CELL_BYTES = 32  # a number as text and its comma (repr(float): <= 24 chars)
CSV_READ_FACTOR = 6  # the file, its text, the table: bytes per byte of a CSV
WORK_BYTES_PER_CELL = 64  # a trial's or a played signal's float and its copies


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
    arrays = load_npz(data, path)
    return header, {name: np.asarray(a, float) for name, a in arrays.items()}


def _csv_columns(path: Path, data: bytes, channels: list[str]):
    del channels  # the header names them; read_series compares
    try:
        text = data.decode()
    except UnicodeDecodeError as error:
        raise LearnError(f"{path} is unreadable ({reason(error)})") from None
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
    return f"{path}: a value that is not a number ({reason(error)})"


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

    write_file(path, write)


def output_target(out: Path, folder: Path, force: bool, what: str = "signal") -> Path:
    """The file play writes: never in the learning folder (nor in any folder
    scilc identifies), never a folder, device or FIFO (or a link to one), an
    existing file only with --force (a link to one: the file it points to,
    replaced atomically); see :func:`scilc_drake.core.results.check_output_file`."""
    try:
        target, home = out.resolve(), folder.resolve()
    except (OSError, RuntimeError) as error:  # a loop of links
        raise LearnError(f"--out {out}: {reason(error)}") from None
    if target == home or home in target.parents:  # also one from before identities
        raise LearnError(
            f"--out {out} is inside the learning folder {folder}; write the "
            f"{what} elsewhere"
        )
    checked = check_output_file(out, "--out", force)
    if out.suffix.lower() != ".csv":  # (x.npz held CSV text)
        raise LearnError(
            f"--out {out}: the {what} is written as a CSV table; name it "
            f"{out.with_suffix('.csv').name}"
        )
    return checked
