"""Error metrics, atomic writing of results (summary.json, trajectories.npz) and
the rules of every folder a command writes (lock, identity, what --force removes)."""

from __future__ import annotations

import contextlib
import json
import os
import re
import stat
import tempfile
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import IO, Any, Self

import numpy as np

from scilc_drake.core.errors import InputError

# a path as the functions here take it: a str or a Path
StrPath = str | os.PathLike[str]


def error_metrics(error: np.ndarray) -> dict[str, float]:
    """max |e| and the RMS of |e| over a trial's samples (e: (n,) or (n, dim))."""
    error = np.asarray(error, dtype=float)
    magnitude = np.abs(error) if error.ndim == 1 else np.linalg.norm(error, axis=1)
    return {
        "max_error": float(np.max(magnitude)),
        "rms_error": float(np.sqrt(np.mean(magnitude**2))),
    }


def atomic_write(path: StrPath, write: Callable[[IO[bytes]], object]) -> None:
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


def write_json(path: StrPath, data: Mapping[str, Any]) -> None:
    """Write beside, then rename: a reader never sees a half-written file."""
    text = json.dumps(data, indent=2, sort_keys=False) + "\n"
    atomic_write(path, lambda stream: stream.write(text.encode()))


def write_text(path: Path, text: str) -> None:
    atomic_write(path, lambda stream: stream.write(text.encode()))


def write_printed_table(path: Path | str, lines: list[str], argv: list[str]) -> None:
    """A script's printed Markdown table as a file the docs include: a line
    naming the command (and date) that printed it, then the table."""
    import datetime
    import shlex

    command = " ".join(shlex.quote(word) for word in ["python", *argv])
    today = datetime.date.today().isoformat()
    cores = os.cpu_count()
    write_text(
        Path(path),
        f"Printed by `{command}` on {today} ({cores} cores).\n\n"
        + "\n".join(lines)
        + "\n",
    )


def write_npz(
    path: Path, arrays: dict[str, np.ndarray], compressed: bool = True
) -> None:
    save = np.savez_compressed if compressed else np.savez
    # numpy's stub reads **arrays as its allow_pickle keyword too
    atomic_write(path, lambda stream: save(stream, **arrays))  # type: ignore[arg-type]


def iteration_key(name: str, iteration: int) -> str:
    """The npz key of one iteration's signal, e.g. ``output_007``."""
    return f"{name}_{iteration:03d}"


def iterations_in(trajectories: Iterable[str], name: str = "time") -> list[int]:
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


# A run's folder (scilc sim1|sim2 --out): its files
CHECKPOINT = "checkpoint.npz"
SCENARIO_FILE = "scenario.yaml"
SUMMARY_FILE = "summary.json"
TRAJECTORIES_FILE = "trajectories.npz"
ITERATIONS_FOLDER = "iterations"  # one npz per iteration while a run writes
RUN_FILES = (CHECKPOINT, SUMMARY_FILE, TRAJECTORIES_FILE, SCENARIO_FILE)
# What a run writes, so what --force may remove (nothing else in the folder)
WRITTEN_FILES = (*RUN_FILES, "run.png")
# (subfolder, file-name pattern): iterations/NNN.npz, digits only (a glob's
# [0-9][0-9][0-9]* also matched a user's iterations/123notes.npz)
ITERATION_PATTERNS = ((ITERATIONS_FOLDER, r"[0-9]{3,}\.npz"),)

LOCK_FILE = ".lock"
FOLDER_ID_FILE = ".scilc.json"  # what kind of folder scilc made of it (its identity)
# The subfolders each kind of folder writes into: never a symbolic link (a
# write or a delete through one would land in a folder the lock does not hold)
SUBFOLDERS: dict[str, tuple[str, ...]] = {
    "run": (ITERATIONS_FOLDER,),
    "learn": ("states",),
    "sweep": ("cells",),
}


class RunFolderError(InputError):
    """The output folder cannot take this run (busy, or holding another run)."""


def _nearest_existing(path: Path) -> Path:
    while not os.path.lexists(path) and path != path.parent:
        path = path.parent
    return path


def check_writable_folder(out: StrPath) -> Path:
    """``out`` can be a folder this process writes into, checked without
    creating anything (a refused command leaves no empty folder behind).

    Raises:
        RunFolderError: ``out`` or the nearest folder above it that exists is
            not a folder, or is not writable.
    """
    out = Path(out)
    existing = _nearest_existing(out)
    if not existing.is_dir():
        what = "is a file" if existing.is_file() else "is not a folder"
        raise RunFolderError(f"cannot write into {out}: {existing} {what}")
    try:  # a real file, not os.access: root passes that, and /proc refuses files
        tempfile.TemporaryFile(dir=existing).close()
    except OSError as error:
        raise RunFolderError(
            f"cannot write into {out}: {existing}: {error.strerror or error}"
        ) from None
    return out


def folder_kind(folder: StrPath) -> str | None:
    """The kind a folder's ``.scilc.json`` names ('run', 'sweep', ...), or None."""
    path = Path(folder) / FOLDER_ID_FILE
    if path.is_symlink() or not path.is_file():
        return None
    try:
        kind = json.loads(path.read_text()).get("kind")
    except (OSError, ValueError, AttributeError):
        return "damaged"
    return kind if isinstance(kind, str) else "damaged"


# Folders whose whole tree is scilc's (a study's folder also holds other
# commands' folders: only a file right in it is its own)
WHOLE_TREE_KINDS = ("run", "learn", "sweep")


def check_output_file(
    path: StrPath,
    option: str,
    force: bool = False,
    allowed: StrPath | None = None,
    suffix: str | None = None,
) -> Path:
    """The file an option names (``--out FILE``, ``--record FILE``), checked
    before anything is computed; returns the path to write (a link: the file
    it points to, replaced atomically).

    Never inside a folder scilc identifies (a run's, a learning folder, a
    sweep's; ``allowed``: the one folder it may be in), never a folder, FIFO
    or device (or a link to one), an existing file only with ``force``; the
    folder it goes in must exist and take files. With ``suffix`` (".png"),
    the name and, for a link, the file it points to must end in it (a link
    named view.png is not a licence to replace notes.md).

    Raises:
        RunFolderError: one of those, in one line.
    """
    path = Path(path)
    if suffix is not None and path.suffix.lower() != suffix:
        raise RunFolderError(f"{option} {path}: the file written is a {suffix} file")
    try:
        target = path.resolve()
    except (OSError, RuntimeError) as error:  # a loop of links
        raise RunFolderError(f"{option} {path}: {error}") from None
    if suffix is not None and target.suffix.lower() != suffix:
        raise RunFolderError(
            f"{option} {path} links to {target}, which is not a {suffix} file"
        )
    allowed_folder = None if allowed is None else Path(allowed).resolve()
    for depth, folder in enumerate(target.parents):
        kind = folder_kind(folder)
        if kind is None or folder == allowed_folder:
            continue
        if depth == 0 or kind in WHOLE_TREE_KINDS:
            raise RunFolderError(
                f"{option} {path} is inside scilc's {kind} folder {folder}; "
                "write it elsewhere"
            )
    if not target.parent.is_dir():
        what = "is a file" if target.parent.exists() else "does not exist"
        raise RunFolderError(f"{option} {path}: {path.parent} {what}")
    check_writable_folder(target.parent)
    try:
        mode = os.stat(target).st_mode
    except FileNotFoundError:
        if os.path.islink(path):
            raise RunFolderError(
                f"{option} {path} is a symbolic link to nothing"
            ) from None
        return target
    except OSError as error:
        raise RunFolderError(f"{option} {path}: {error.strerror or error}") from None
    if not stat.S_ISREG(mode):
        from scilc_drake.core.files import file_kind

        raise RunFolderError(f"{option} {path} is {file_kind(mode)}, not a file")
    if not force:
        raise RunFolderError(f"{option} {path} exists; add --force to replace it")
    return target


def _open_lock_file(out: Path, path: Path, flags: int) -> int:
    """The lock file, opened without following a symbolic link; a regular file."""
    import errno

    try:
        fd = os.open(path, flags, 0o644)
    except OSError as error:
        if error.errno == errno.ELOOP:
            raise RunFolderError(
                f"{path} is a symbolic link; scilc does not write through it "
                "(remove it)"
            ) from None
        raise RunFolderError(
            f"cannot lock {out}: {path}: {error.strerror or error}"
        ) from None
    if not stat.S_ISREG(os.fstat(fd).st_mode):
        os.close(fd)
        raise RunFolderError(f"{path} is not a regular file (remove it)")
    return fd


def _same_file(fd: int, path: Path) -> bool:
    """Whether the open ``fd`` is still the file at ``path`` (not unlinked)."""
    try:
        there = os.stat(path, follow_symlinks=False)
    except OSError:
        return False
    mine = os.fstat(fd)
    return (there.st_dev, there.st_ino) == (mine.st_dev, mine.st_ino)


class RunFolderLock:
    """An exclusive lock on a folder a command writes (``.lock``, flock),
    held while it writes, and the folder's identity.

    The lock file is opened without following a symbolic link and must be a
    regular file (a planted ``.lock -> victim`` is refused, never written
    through). With ``kind`` (``"run"``, ``"sweep"``, ``"learn"``,
    ``"reproduce"``, ``"robustness"``), ``.scilc.json`` names what the folder
    is; a folder of another kind is refused, and so is one whose subfolders
    (:data:`SUBFOLDERS` of its kind, and ``subfolders``) are symbolic links. :meth:`release` removes the
    lock, the identity and the folders the lock created when nothing else
    was written: a refused or failed command leaves nothing behind.

    ``wait_s``: how long to wait for another process's lock (a shared cache)
    before refusing; 0, the default, refuses at once.

    Raises:
        RunFolderError: another process holds it (its PID is named), the
            folder cannot be made, its ``.lock`` is not a regular file, or it
            is a folder of another kind.
    """

    def __init__(
        self,
        out: StrPath,
        kind: str | None = None,
        subfolders: Iterable[str] = (),
        wait_s: float = 0.0,
    ) -> None:
        import fcntl
        import time

        self.out = out = Path(out)
        existing = _nearest_existing(out)
        self._created = None if existing == out else out
        if self._created is not None:  # the topmost folder this lock makes
            while self._created.parent != existing:
                self._created = self._created.parent
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as error:
            raise RunFolderError(
                f"cannot create output folder {out}: {error.strerror or error}"
            ) from None
        path = out / LOCK_FILE
        self._made = set() if os.path.lexists(path) else {LOCK_FILE}
        flags = os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC
        try:
            self._fd: int | None = _open_lock_file(out, path, flags)
        except RunFolderError:
            self._remove_created()
            raise
        deadline = time.monotonic() + wait_s  # a shared cache waits its turn
        while True:
            try:
                fcntl.flock(self._fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                if wait_s <= 0 or _same_file(self._fd, path):
                    break
                # the holder released and removed the lock file (and the
                # folders it made) while this process waited on it: lock the
                # one that is there now
                os.close(self._fd)
                with contextlib.suppress(OSError):
                    out.mkdir(parents=True, exist_ok=True)
                self._fd = _open_lock_file(out, path, flags)
                continue
            except BlockingIOError:
                if time.monotonic() < deadline:
                    time.sleep(0.05)
                    continue
                owner = os.pread(self._fd, 64, 0).decode(errors="replace").strip()
                os.close(self._fd)
                raise RunFolderError(
                    f"{out} is being written by another scilc command "
                    f"(process {owner or 'unknown'})"
                ) from None
        os.ftruncate(self._fd, 0)
        os.pwrite(self._fd, str(os.getpid()).encode(), 0)
        try:
            for name in (*SUBFOLDERS.get(kind or "", ()), *subfolders):
                if (out / name).is_symlink():
                    raise RunFolderError(
                        f"{out / name} is a symbolic link; scilc does not write "
                        "through it (remove it, or choose another output folder)"
                    )
            if kind is not None:
                self._identify(kind)
        except BaseException:
            self.release(discard=True)
            raise

    def _identify(self, kind: str) -> None:
        path = self.out / FOLDER_ID_FILE
        if os.path.lexists(path):
            try:
                if path.is_symlink() or not path.is_file():
                    raise ValueError("not a regular file")
                found = json.loads(path.read_text()).get("kind")
            except (OSError, ValueError, AttributeError) as error:
                raise RunFolderError(
                    f"{path} is damaged ({error}); remove it"
                ) from None
            if found != kind:
                raise RunFolderError(
                    f"{self.out} is a scilc {found} folder, not a {kind} folder; "
                    "choose another output folder"
                )
            return
        write_json(path, {"tool": "scilc", "kind": kind})
        self._made.add(FOLDER_ID_FILE)

    @property
    def identified_before(self) -> bool:
        """Whether the folder said what it was before this lock (else it is new
        to scilc, or was written by a scilc from before identities)."""
        return FOLDER_ID_FILE not in self._made

    def _remove_created(self) -> None:
        if self._created is None:
            return
        folder = self.out
        while True:  # the folders this lock made, innermost first, while empty
            try:
                folder.rmdir()
            except OSError:
                return
            if folder == self._created:
                return
            folder = folder.parent

    def release(self, discard: bool = False) -> None:
        """Unlock. With ``discard`` (the command failed and removed what it
        wrote), the lock and identity files this lock made go too, whatever
        else the folder holds; without it, only when the folder holds nothing
        else."""
        if self._fd is None:
            return
        ours = {LOCK_FILE, FOLDER_ID_FILE}
        try:
            empty = {entry.name for entry in os.scandir(self.out)} <= ours
        except OSError:
            empty = False
        if empty or discard:  # leave no trace (unlinked while still held)
            for name in ours if empty else self._made:
                with contextlib.suppress(OSError):
                    os.unlink(self.out / name)
            self._remove_created()
        os.close(self._fd)  # closing releases the flock
        self._fd = None

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


# atomic_write's temporaries: ".NAME." and mkstemp's eight characters
TEMPORARY_SUFFIX = r"\.[a-z0-9_]{8}"


def remove_temporaries(
    folder: StrPath,
    names: Iterable[str] = (),
    patterns: Iterable[tuple[str, str]] = (),
) -> None:
    """Remove the temporaries a killed writer left in ``folder`` (SIGKILL, a
    power cut: :func:`atomic_write` removes its own otherwise): ``.NAME.xxxxxxxx``
    beside each file named in ``names`` and, in each ``(subfolder, pattern)``,
    beside the files ``pattern`` matches. What the caller writes; call it with
    the folder's lock held (no writer of its own is running)."""
    beside = "|".join(map(re.escape, names))
    rules = [("", rf"\.(?:{beside}){TEMPORARY_SUFFIX}")] if beside else []
    rules += [(sub, rf"\.{pattern}{TEMPORARY_SUFFIX}") for sub, pattern in patterns]
    remove_written(folder, (), rules)


def remove_written(
    folder: StrPath,
    names: Iterable[str] = (),
    patterns: Iterable[tuple[str, str]] = (),
) -> None:
    """Remove what scilc wrote in ``folder``: the entries named ``names`` and,
    for each ``(subfolder, pattern)`` of ``patterns``, the files of that
    subfolder whose whole name matches the regular expression ``pattern``.
    Files or symbolic links only, never through a linked subfolder, nothing
    else; a subfolder left empty is removed (subfolder "" is ``folder``
    itself: kept)."""
    folder = Path(folder)
    for name in names:
        path = folder / name
        if path.is_symlink() or path.is_file():
            path.unlink()
    for subfolder, pattern in patterns:  # subfolder "": the folder itself
        inside = folder / subfolder
        if inside.is_symlink() or not inside.is_dir():
            continue  # never into a folder a link points to
        for entry in os.scandir(inside):
            if re.fullmatch(pattern, entry.name) and not entry.is_dir(
                follow_symlinks=False
            ):
                os.unlink(entry.path)
        if subfolder:
            with contextlib.suppress(OSError):  # the user's files there: it stays
                inside.rmdir()


class StudyFolder:
    """The folder of a study command (``reproduce``, ``robustness``): locked and
    identified as ``kind``, one subfolder per run (``summary.json`` and
    ``trajectories.npz`` each), report and figures beside them.

    A study's folder may also hold other commands' folders (``results/`` is
    every command's default): only the study's own names are looked at, and
    ``force`` removes only those. A run subfolder that holds a run the study
    did not write (a ``scilc sim1 --out`` there) is refused, and with
    ``force`` that run's own files are removed under its lock first.

    Args:
        out: the study's folder.
        kind: its identity (``.scilc.json``).
        files: the names the study writes at the top (report, figures, tables).
        runs: the names of its run subfolders.
        other_run_files, other_run_patterns: what a single run writes (names,
            and (subfolder, pattern) pairs as :func:`remove_written` takes
            them; a ``scilc sim1|sim2`` run's by default), i.e. what
            ``force`` removes from a run subfolder.
        force: replace what the study (or a run) wrote there before.
        resume: keep what a study of this kind wrote there before.
    Raises:
        RunFolderError: the folder is busy, of another kind, or holds what
            the study would overwrite (without ``force`` or ``resume``).
    """

    RUN_OUTPUTS = ("summary.json", "trajectories.npz")

    def __init__(
        self,
        out: StrPath,
        kind: str,
        files: Sequence[str],
        runs: Sequence[str],
        other_run_files: Sequence[str] = WRITTEN_FILES,
        other_run_patterns: Sequence[tuple[str, str]] = ITERATION_PATTERNS,
        force: bool = False,
        resume: bool = False,
    ) -> None:
        self.out = out = Path(out)
        self.lock = RunFolderLock(out, kind=kind, subfolders=runs)
        try:
            foreign = {}
            for name in runs:
                folder = out / name
                marks = [
                    mark
                    for mark in (FOLDER_ID_FILE, *other_run_files, "settings.yaml")
                    if mark not in self.RUN_OUTPUTS and os.path.lexists(folder / mark)
                ]
                if marks:
                    foreign[name] = marks[0]
            learn = [name for name, mark in foreign.items() if mark == "settings.yaml"]
            if (foreign and not force) or learn:
                name, mark = next(iter(foreign.items()))
                raise RunFolderError(
                    f"{out / name} holds a run that {kind} did not write ({mark}); "
                    "move it, choose another --out, or replace it with --force"
                )
            written = [name for name in files if os.path.lexists(out / name)] + [
                name for name in runs if os.path.lexists(out / name / "summary.json")
            ]
            if written and not (force or resume):
                raise RunFolderError(
                    f"{out} holds a {kind} study already ({written[0]}): continue it "
                    f"with --resume, replace it with --force, or choose another --out"
                    if kind == "reproduce"
                    else f"{out} holds a {kind} study already ({written[0]}): "
                    "replace it with --force, or choose another --out"
                )
            if force:
                remove_written(out, files)
                for name in runs:
                    folder = out / name
                    if not folder.is_dir() or folder.is_symlink():
                        continue
                    if name in foreign:
                        with RunFolderLock(folder, kind="run"):
                            remove_written(folder, other_run_files, other_run_patterns)
                            remove_written(folder, (FOLDER_ID_FILE,))
                    remove_written(folder, self.RUN_OUTPUTS)
        except BaseException:
            self.lock.release(discard=True)
            raise

    def release(self) -> None:
        self.lock.release()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()
