"""Error metrics and atomic writing of results (summary.json, trajectories.npz)."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import numpy as np

from scilc_drake.errors import InputError


def error_metrics(error: np.ndarray) -> dict[str, float]:
    """max |e| and the RMS of |e| over a trial's samples (e: (n,) or (n, dim))."""
    error = np.asarray(error, dtype=float)
    magnitude = np.abs(error) if error.ndim == 1 else np.linalg.norm(error, axis=1)
    return {
        "max_error": float(np.max(magnitude)),
        "rms_error": float(np.sqrt(np.mean(magnitude**2))),
    }


def atomic_write(path: Path, write) -> None:
    """Write ``path`` through ``write(stream)`` beside it, then rename over it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    try:
        with os.fdopen(handle, "wb") as stream:
            write(stream)
            stream.flush()
            os.fsync(stream.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(temporary, 0o666 & ~umask)  # mkstemp makes 0600; files read as usual
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise


def write_json(path: Path, data: dict) -> None:
    """Write beside, then rename: a reader never sees a half-written file."""
    text = json.dumps(data, indent=2, sort_keys=False) + "\n"
    atomic_write(path, lambda stream: stream.write(text.encode()))


def write_text(path: Path, text: str) -> None:
    atomic_write(path, lambda stream: stream.write(text.encode()))


def write_npz(
    path: Path, arrays: dict[str, np.ndarray], compressed: bool = True
) -> None:
    save = np.savez_compressed if compressed else np.savez
    atomic_write(path, lambda stream: save(stream, **arrays))


def iteration_key(name: str, iteration: int) -> str:
    """The npz key of one iteration's signal, e.g. ``output_007``."""
    return f"{name}_{iteration:03d}"


def iterations_in(trajectories: dict, name: str = "time") -> list[int]:
    """The iterations a trajectories dict holds (from its ``time_007`` keys), sorted."""
    prefix = f"{name}_"
    return sorted(
        int(key[len(prefix) :])
        for key in trajectories
        if key.startswith(prefix) and key[len(prefix) :].isdigit()
    )


def first_iteration_below(values: list[float], fraction: float) -> int | None:
    """The first iteration (1-based) whose value is <= fraction * the first's."""
    threshold = fraction * values[0]
    for index, value in enumerate(values):
        if value <= threshold:
            return index + 1
    return None


LOCK_FILE = ".lock"


class RunFolderError(InputError):
    """The output folder cannot take this run (busy, or holding another run)."""


class RunFolderLock:
    """An exclusive lock on a run folder (``.lock``, flock), held while a run writes.

    Raises:
        RunFolderError: another process holds it (its PID is named).
    """

    def __init__(self, out):
        import fcntl

        path = Path(out) / LOCK_FILE
        path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(path, "a+")  # noqa: SIM115 - held until release()
        try:
            fcntl.flock(self._file, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self._file.seek(0)
            owner = self._file.read().strip() or "another process"
            self._file.close()
            raise RunFolderError(
                f"{out} is being written by another run (process {owner})"
            ) from None
        self._file.seek(0)
        self._file.truncate()
        self._file.write(str(os.getpid()))
        self._file.flush()

    def release(self) -> None:
        if not self._file.closed:
            self._file.close()  # closing releases the flock
