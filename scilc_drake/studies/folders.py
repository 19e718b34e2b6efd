"""A study's output folder: locked, identified, its finished cells (resume).

Every study keeps each finished cell in ``DIR/cells/KEY.json`` (written at
once, atomically): running the same study again runs only the cells not
yet there. Two kinds of folder hold them:

- :class:`SweepFolder` (``scilc sweep``): the folder is the sweep's alone
  (``sweep.json`` its identity); a cell's trajectories, when kept, are
  ``cells/KEY.npz``.
- :class:`StudyRunsFolder` (``scilc reproduce``, ``scilc robustness``): a
  :class:`~scilc_drake.core.results.StudyFolder` (``results/`` is every
  command's default: only the study's own names are its); each cell is also
  a run folder ``DIR/NAME/`` (``summary.json``, ``trajectories.npz``).
"""

from __future__ import annotations

import contextlib
import json
from pathlib import Path

from scilc_drake.core.results import (
    FOLDER_ID_FILE,
    LOCK_FILE,
    RunFolderError,
    RunFolderLock,
    StudyFolder,
    atomic_write,
    remove_written,
    write_json,
)
from scilc_drake.core.yaml_safety import shorten
from scilc_drake.studies.cells import cell_problem, summary_of
from scilc_drake.studies.spec import StudySpec

SWEEP_FILE = "sweep.json"  # a sweep folder's identity: see StudySpec.identity
CELLS_FOLDER = "cells"
INVOCATIONS_FILE = "invocations.json"
TABLE_FILES = ("iterations.parquet", "iterations.csv", "runs.parquet", "runs.csv")
# what a sweep writes in its folder, all that --force may remove (and the
# temporary files of an interrupted atomic write of them, ".NAME.*")
OWN_FILES = (SWEEP_FILE, INVOCATIONS_FILE, "report.md", *TABLE_FILES,
             "convergence.png", "iterations_to_5pct.png")  # fmt: skip
MAX_CELL_BYTES = 64 * 2**20  # a cell file read back (a few kB per iteration)
CELL_PATTERN = r"\.?[0-9a-f]{20}\.(json|npz)(\..*)?"  # KEY.json|npz (.tmp)


def study_files(spec: StudySpec) -> tuple[str, ...]:
    """The names a study writes at the top of its folder (besides cells/)."""
    report = (spec.report or {}).get("file", "report.md")
    return tuple(dict.fromkeys((INVOCATIONS_FILE, report, *TABLE_FILES, *spec.files)))


class _CellStore:
    """The finished cells of ``spec`` in ``out/cells`` (read back, stored)."""

    out: Path
    spec: StudySpec

    @property
    def cells_dir(self) -> Path:
        return self.out / CELLS_FOLDER

    def trajectories_path(self, result: dict) -> Path:
        return self.cells_dir / f"{result['key']}.npz"

    def done(self) -> tuple[dict[str, dict], list[str]]:
        """(the finished cells in the folder that belong to the spec, by key;
        the names of cell files that are damaged: they are re-run)."""
        found: dict[str, dict] = {}
        damaged: list[str] = []
        if not self.cells_dir.is_dir():
            return found, damaged
        expected = {self.spec.cell_key(values): values for values in self.spec.cells()}
        for path in self.cells_dir.glob("*.json"):
            if path.stem not in expected:
                continue  # another value of an axis, or not a cell
            try:
                if path.stat().st_size > MAX_CELL_BYTES:
                    raise ValueError("too large")
                result = json.loads(path.read_text())
                problem = cell_problem(
                    result, path.stem, expected[path.stem], self.spec
                ) or self._check_exports(result)
            except (OSError, ValueError, RecursionError) as error:  # too deep
                problem = " ".join(str(error).split())[:80] or "unreadable"
            if problem is None:
                found[path.stem] = result
            else:
                damaged.append(f"{path.name} ({problem})")
        return found, damaged

    def _check_exports(self, result: dict) -> str | None:
        """What a finished cell lacks beside its file (None: nothing)."""
        return None

    def store(self, result: dict) -> None:
        npz = result.pop("trajectories_npz", None)
        if npz is not None:
            atomic_write(self.trajectories_path(result), lambda s: s.write(npz))
        write_json(self.cells_dir / f"{result['key']}.json", result)

    def release(self) -> None:
        self.lock.release()


class SweepFolder(_CellStore):
    """A sweep's output folder: its identity, its finished cells, its tables."""

    def __init__(self, out, spec: StudySpec, force: bool = False):
        self.out = Path(out)
        self.spec = spec
        self.own_files = (*OWN_FILES, *study_files(spec))
        self._replace = False
        self.lock = RunFolderLock(self.out, kind="sweep")
        try:
            self._check(force)
        except BaseException:
            self.lock.release(discard=True)
            raise

    def _check(self, force: bool) -> None:
        """Refuse a folder holding another sweep unless forced, and a folder
        holding anything but a sweep even if forced."""
        identity_path = self.out / SWEEP_FILE
        identity = self.spec.identity()
        if identity_path.is_file():
            try:
                held = json.loads(identity_path.read_text())
            except (OSError, ValueError):
                held = None
            if held != identity and not force:
                raise RunFolderError(
                    f"{self.out} holds {self._describe(held, identity)}; use "
                    "another --out, or --force to replace it (only the sweep's "
                    "own files)"
                )
            self._replace = held != identity
            return
        others = sorted(
            p.name
            for p in self.out.iterdir()
            if p.name not in (LOCK_FILE, FOLDER_ID_FILE)
        )
        if others:
            shown = ", ".join(shorten(name, 40) for name in others[:4])
            more = f" and {len(others) - 4} more" if len(others) > 4 else ""
            raise RunFolderError(
                f"{self.out} holds other files ({shown}{more}) and no {SWEEP_FILE}: "
                "it is not a sweep's folder, and is never cleared (not even with "
                "--force); use another --out"
            )

    @staticmethod
    def _describe(held, identity: dict) -> str:
        if not (
            isinstance(held, dict)
            and isinstance(held.get("simulation"), str)
            and isinstance(held.get("axes"), list)
        ):
            return f"an unreadable or foreign {SWEEP_FILE}"
        what = (
            f"a {shorten(held['simulation'], 20)} sweep over "
            f"{shorten(', '.join(map(str, held['axes'])), 80)}"
        )
        if (held["simulation"], held["axes"]) == (
            identity["simulation"],
            identity["axes"],
        ):
            what += " of another study (its base scenario, set or keep_trajectories)"
        return what

    def claim(self) -> None:
        """Make the folder this sweep's (what --force replaces goes now)."""
        if self._replace:
            self._clear()
            self._replace = False
        write_json(self.out / SWEEP_FILE, self.spec.identity())

    @property
    def replacing(self) -> bool:
        return self._replace

    def _clear(self) -> None:
        """Remove what a sweep writes (its own files, cells/KEY.json|npz, their
        temporary files) and nothing else: a file of the user's stays, and so
        does the folder cells/ if it holds one."""

        def own(name: str) -> bool:
            return name in self.own_files or any(
                name.startswith(f".{own_name}.") for own_name in self.own_files
            )

        for path in self.out.iterdir():
            if own(path.name) and (path.is_symlink() or path.is_file()):
                path.unlink()
        remove_written(self.out, (), ((CELLS_FOLDER, CELL_PATTERN),))


class StudyRunsFolder(_CellStore):
    """A study command's folder (kind ``reproduce``, ``robustness``): a
    :class:`~scilc_drake.core.results.StudyFolder` over the study's files and
    every run name the whole study has (``all_runs``: a smaller run of it
    still clears them all with ``force``), its cells in ``cells/`` and each
    run exported to ``DIR/NAME/``.

    Raises:
        RunFolderError: as StudyFolder; and ``cells/`` is a symbolic link.
    """

    def __init__(self, out, spec: StudySpec, kind: str, all_runs, extra_files=(),
                 force: bool = False, resume: bool = False):  # fmt: skip
        self.out = Path(out)
        self.spec = spec
        self.replacing = False
        self._names = {spec.cell_key(values): spec.run_name(values)
                       for values in spec.cells()}  # fmt: skip
        self._folder = StudyFolder(self.out, kind, (*study_files(spec), *extra_files),
                                   list(all_runs), force=force, resume=resume)  # fmt: skip
        self.lock = self._folder.lock
        try:
            if self.cells_dir.is_symlink():
                raise RunFolderError(
                    f"{self.cells_dir} is a symbolic link; scilc does not write "
                    "through it (remove it, or choose another output folder)"
                )
            if force:
                remove_written(self.out, (), ((CELLS_FOLDER, CELL_PATTERN),))
        except BaseException:
            self.lock.release(discard=True)
            raise

    def claim(self) -> None:
        pass

    def run_folder(self, result: dict) -> Path:
        return self.out / self._names[result["key"]]

    def trajectories_path(self, result: dict) -> Path:
        return self.run_folder(result) / "trajectories.npz"

    def _check_exports(self, result: dict) -> str | None:
        if (
            self.spec.keep_trajectories
            and result["status"] == "ok"
            and not self.trajectories_path(result).is_file()
        ):
            return "its run's trajectories.npz is missing"
        if not (self.run_folder(result) / "summary.json").is_file():
            write_json(self.run_folder(result) / "summary.json", summary_of(result))
        return None

    def store(self, result: dict) -> None:
        folder = self.run_folder(result)
        with contextlib.suppress(FileNotFoundError):  # an earlier run's
            (folder / "trajectories.npz").unlink()
        super().store(result)
        write_json(folder / "summary.json", summary_of(result))
