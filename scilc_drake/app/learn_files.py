"""A learning folder on disk: its settings, its states, its summary, its lock.

The layout (``settings.yaml``, ``states/NNN.npz``, ``summary.json``,
``.lock``) is :mod:`scilc_drake.app.learn`'s. Every file is checked to be a
regular file of a bounded size before it is opened for reading
(:func:`read_regular`), an npz's arrays by their headers before they are
loaded (:func:`npz_members`), and a state's shapes against the folder's
settings (:func:`read_state`); every write is atomic (:func:`write_file`),
and a verb that writes holds the folder's lock (:func:`lock_folder`), under
which :func:`sync_summary` keeps summary.json a view of the current state.
Imports no Drake.
"""

from __future__ import annotations

import io
import json
import math
import os
import stat
import time
import zipfile
from pathlib import Path

import numpy as np

from scilc_drake.app.learn_settings import (
    FORMAT_VERSION,
    IDENTIFICATION_TRIALS,
    SETTINGS_FILE,
    SETTINGS_MAX_BYTES,
    LearnError,
    LearningSettings,
    load_settings_text,
    memory_budget,
    parse_settings,
)
from scilc_drake.core.errors import InputError
from scilc_drake.core.files import file_kind, read_user_file
from scilc_drake.core.ilc import PACE_BASES, LearningState, check_pace_state
from scilc_drake.core.results import RunFolderError, RunFolderLock, atomic_write

STATES_FOLDER = "states"
SUMMARY_FILE = "summary.json"
PAUSE_ENV = "SCILC_LEARN_PAUSE_BEFORE_COMMIT_S"  # tests: a window to kill -9 in
# tests: hold the lock before the commit until this file exists (however busy
# the machine, the other commands then meet the lock; 120 s is a hang guard)
HOLD_ENV = "SCILC_LEARN_HOLD_BEFORE_COMMIT_UNTIL"
HOLD_GUARD_S = 120.0
IDENTIFICATION_MEMBERS = ("identification_inputs", "identification_signals")
NPZ_MEMBER_OVERHEAD = 4096  # a member's zip entry and .npy header


# ---- sizes and files -------------------------------------------------------------
def reason(error: BaseException) -> str:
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
        raise LearnError(f"{path} is unreadable ({reason(error)})") from None
    return members


def load_npz(data: bytes, path: Path) -> dict[str, np.ndarray]:
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as arrays:
            return {name: arrays[name] for name in arrays.files}
    except Exception as error:  # zipfile.BadZipFile, OSError, ValueError
        raise LearnError(f"{path} is unreadable ({reason(error)})") from None


def write_file(path: Path, write) -> None:
    """atomic_write, an OSError (a full disk, a read-only folder) in one line."""
    try:
        atomic_write(path, write)
    except OSError as error:
        raise LearnError(f"cannot write {path} ({reason(error)})") from None


def lock_folder(folder: Path) -> RunFolderLock:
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
        raise LearnError(f"cannot lock {folder} ({reason(error)})") from None


# ---- settings --------------------------------------------------------------------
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
        raise LearnError(f"{path} is unreadable ({reason(error)})") from None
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
def state_path(folder: Path, index: int) -> Path:
    return folder / STATES_FOLDER / f"{index:03d}.npz"


def _state_index(name: str) -> int | None:
    """NNN of a state file's name (three digits or more, as state_path writes)."""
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
            f"{folder / STATES_FOLDER} is unreadable ({reason(error)})"
        ) from None
    return sorted(index for index in found if index is not None)


def summary_text(summary: dict) -> str:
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
        extra = dict(identification)  # the trials `learn identify` fits
        if state.pace_history is not None:  # a pace basis: the window's thetas
            extra["pace_history"] = state.pace_history
            extra["pace_design"] = state.pace_design
        np.savez(
            stream,
            signal_history=state.signal_history,
            term_history=state.term_history,
            iteration=np.array(state.iteration),
            summary_json=np.array(text),
            **extra,
        )

    pause = float(os.environ.get(PAUSE_ENV, "0") or 0)
    if pause > 0:
        time.sleep(pause)
    release = os.environ.get(HOLD_ENV)
    if release:
        deadline = time.monotonic() + HOLD_GUARD_S
        while not Path(release).exists() and time.monotonic() < deadline:
            time.sleep(0.02)
    write_file(state_path(folder, index), save)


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
    path = state_path(folder, indices[-1])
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
    arrays = load_npz(data, path)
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
        raise LearnError(f"{path} is damaged ({reason(error)})") from None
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


def sync_summary(folder: Path, summary: dict) -> None:
    """summary.json is a view of the current state (repaired after a kill)."""
    path = folder / SUMMARY_FILE
    text = summary_text(summary)
    if _reads_as(path, text):
        return
    write_file(path, lambda stream: stream.write(text.encode()))


def _reads_as(path: Path, text: str) -> bool:
    """Whether ``path`` is a regular file holding ``text`` (read only if it may)."""
    expected = text.encode()
    try:
        return read_regular(path, "summary", len(expected)) == expected
    except InputError:  # missing, not a regular file, another size
        return False


def repair_summary(folder: Path, settings: LearningSettings, summary: dict) -> None:
    """play/show: rewrite a summary.json a kill left behind, under the lock.

    Skipped while another command holds the lock (it syncs the summary
    itself) or when the folder cannot be locked (read-only): these verbs read.
    """
    if _reads_as(folder / SUMMARY_FILE, summary_text(summary)):
        return
    try:
        lock = lock_folder(folder)
    except LearnError:
        return
    try:
        _, _, summary = read_state(folder, settings)  # the current one, locked
        sync_summary(folder, summary)
    finally:
        lock.release()
