"""A run's folder: its files written after every iteration, read back to resume.

:class:`RunWriter` writes a run's files (``iterations/NNN.npz``,
``checkpoint.npz``, ``summary.json``, at the end ``trajectories.npz``), each
atomically, under the folder's lock; :func:`load_checkpoint` reads them back
as the :class:`Checkpoint` a resumed run continues from. The trial loop
(:mod:`scilc_drake.experiments.experiment`) calls both; this module runs no
simulation and imports no Drake.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from scilc_drake.core.errors import InputError
from scilc_drake.core.files import read_user_file
from scilc_drake.core.ilc import LearningState
from scilc_drake.core.results import (
    CHECKPOINT,
    ITERATION_PATTERNS,
    ITERATIONS_FOLDER,
    SCENARIO_FILE,
    SUMMARY_FILE,
    TRAJECTORIES_FILE,
    WRITTEN_FILES,
    RunFolderError,
    RunFolderLock,
    remove_temporaries,
    remove_written,
    write_json,
    write_npz,
    write_text,
)
from scilc_drake.core.yaml_safety import MAX_CHARS


@dataclass
class Checkpoint:
    """A run's state after its last completed iteration (what --resume reads).

    ``scenario_sha256`` is the hash of the scenario.yaml the run was written
    with (None for runs written before it was kept).
    """

    summary: dict
    trajectories: dict
    learning_state: LearningState | None = None
    scenario_sha256: str | None = None
    folder: Path | None = None  # where it was read from (None: not from a folder)


def scenario_hash(scenario_yaml: str) -> str:
    return hashlib.sha256(scenario_yaml.encode()).hexdigest()


def holds_a_run(out) -> bool:
    """Whether folder ``out`` holds a file a run writes (its figure too: a
    user's run.png was overwritten) or a started run's iterations."""
    out = Path(out)
    return any(os.path.lexists(out / name) for name in WRITTEN_FILES) or any(
        (out / ITERATIONS_FOLDER).glob("*.npz")
    )


def iteration_file(out: Path, iteration: int) -> Path:
    return Path(out) / ITERATIONS_FOLDER / f"{iteration:03d}.npz"


class RunWriter:
    """Writes a run's files, each atomically, at a cost that does not grow.

    After every iteration: ``iterations/007.npz`` (that iteration's arrays,
    uncompressed), then ``checkpoint.npz`` (the summary, the periods and the
    learner's state: what --resume reads, of constant size), then
    ``summary.json``. When the run ends (finished, stopped or interrupted),
    :meth:`finish` writes ``trajectories.npz``, every iteration in one file.
    A kill at any moment leaves every file old or new, never torn, and
    ``iterations/`` holds every completed iteration's arrays.
    """

    def __init__(
        self,
        out,
        scenario_yaml: str,
        force: bool = False,
        resume: Checkpoint | None = None,
    ):
        """Lock ``out`` and write scenario.yaml.

        ``resume``: the checkpoint a resumed run continues. In its own folder
        its summary.json and trajectories.npz are written again from it (a
        damaged one is repaired); into another folder every finished
        iteration is copied first, so the new folder is a whole run.

        Raises:
            RunFolderError: ``out`` is locked by another run, holds another
                run and is neither resumed in place nor ``force`` given
                (``force`` deletes only that run's files), or is a folder of
                another kind (a sweep's, a study's).
        """
        self.out = Path(out)
        in_place = resume is not None and (
            resume.folder is None or Path(resume.folder).resolve() == self.out.resolve()
        )
        self.lock = RunFolderLock(self.out, kind="run")
        try:
            if self.lock.identified_before:  # a killed writer's temporaries
                remove_temporaries(self.out, WRITTEN_FILES, ITERATION_PATTERNS)
            if not in_place and holds_a_run(self.out):
                legacy = all(  # a run of a scilc from before identities
                    (self.out / name).is_file()
                    for name in (SUMMARY_FILE, SCENARIO_FILE)
                )
                if not (self.lock.identified_before or legacy):
                    found = [n for n in WRITTEN_FILES if os.path.lexists(self.out / n)]
                    raise RunFolderError(
                        f"{self.out} holds files that are not a scilc run's "
                        f"({', '.join(found) or ITERATIONS_FOLDER}); scilc does not "
                        "replace them (not even with --force): choose another --out"
                    )
                if not force:
                    raise RunFolderError(
                        f"{self.out} holds another run: continue it with --resume "
                        f"{self.out}, replace it with --force, or choose another --out"
                    )
                remove_written(self.out, WRITTEN_FILES, ITERATION_PATTERNS)
            self.scenario_sha256 = scenario_hash(scenario_yaml)
            write_text(self.out / SCENARIO_FILE, scenario_yaml)
            if resume is not None:
                self._write_resumed(resume, copy=not in_place)
        except BaseException:
            self.lock.release(discard=True)  # the lock and identity it made go
            raise

    def _write_resumed(self, checkpoint: Checkpoint, copy: bool) -> None:
        done = len(checkpoint.summary["iterations"])
        if copy:
            for iteration in range(1, done + 1):
                suffix = f"_{iteration:03d}"
                arrays = {
                    key: value
                    for key, value in checkpoint.trajectories.items()
                    if key.endswith(suffix)
                }
                write_npz(iteration_file(self.out, iteration), arrays, compressed=False)
        if done:  # trajectories.npz follows in finish(), as after any run
            self._write_checkpoint(checkpoint)

    def write(self, checkpoint: Checkpoint, iteration: int, arrays: dict) -> None:
        write_npz(iteration_file(self.out, iteration), arrays, compressed=False)
        self._write_checkpoint(checkpoint)

    def _write_checkpoint(self, checkpoint: Checkpoint) -> None:
        state = checkpoint.learning_state
        header = {"summary_json": np.array(json.dumps(checkpoint.summary))}
        header["periods"] = np.asarray(checkpoint.trajectories["periods"])
        header["scenario_sha256"] = np.array(self.scenario_sha256)
        if state is not None:
            header["learner/signal_history"] = state.signal_history
            header["learner/term_history"] = state.term_history
            header["learner/iteration"] = np.array(state.iteration)
            if state.phase_template is not None:
                header["learner/phase_template"] = state.phase_template
            header["learner/trial_warp"] = np.asarray(state.trial_warp, dtype=float)
            if state.pace_history is not None:  # a pace basis (ilc.pace_basis)
                header["learner/pace_history"] = state.pace_history
                header["learner/pace_design"] = state.pace_design
        write_npz(self.out / CHECKPOINT, header, compressed=False)
        write_json(self.out / SUMMARY_FILE, checkpoint.summary)

    def finish(self, checkpoint: Checkpoint) -> None:
        try:
            if checkpoint.summary["iterations"]:
                write_npz(self.out / TRAJECTORIES_FILE, checkpoint.trajectories)
        finally:
            self.lock.release()


def load_checkpoint(out) -> tuple[str, Checkpoint]:
    """(scenario YAML, checkpoint) of an interrupted run in folder ``out``.

    Reads ``checkpoint.npz`` and the arrays of its completed iterations from
    ``iterations/`` (or, for a run written before that folder existed, from
    the checkpoint itself). Every file is checked; a damaged one is named.
    """
    out = Path(out)
    if not out.is_dir():
        what = "does not exist" if not os.path.lexists(out) else "is not a folder"
        raise InputError(f"cannot resume: {out} {what}")
    scenario_path, checkpoint_path = out / SCENARIO_FILE, out / CHECKPOINT
    for path in (scenario_path, checkpoint_path):
        if not path.is_file():
            raise InputError(f"cannot resume: {path} is missing")
    try:
        with np.load(checkpoint_path) as data:
            summary = json.loads(str(data["summary_json"]))
            trajectories = {
                k.removeprefix("trajectory/"): data[k]
                for k in data.files
                if k.startswith("trajectory/")
            }
            if "periods" in data.files:
                trajectories["periods"] = data["periods"]
            stored_hash = (
                str(data["scenario_sha256"])
                if "scenario_sha256" in data.files
                else None
            )
            state = None
            if "learner/iteration" in data.files:
                state = LearningState(
                    data["learner/signal_history"],
                    data["learner/term_history"],
                    int(data["learner/iteration"]),
                    data["learner/phase_template"]
                    if "learner/phase_template" in data.files
                    else None,
                    tuple(data["learner/trial_warp"].tolist())
                    if "learner/trial_warp" in data.files
                    else (),
                    data["learner/pace_history"]
                    if "learner/pace_history" in data.files
                    else None,
                    data["learner/pace_design"]
                    if "learner/pace_design" in data.files
                    else None,
                )
    except Exception as error:  # zipfile.BadZipFile, OSError, ValueError, KeyError
        raise InputError(
            f"cannot resume: {checkpoint_path} is unreadable ({error})"
        ) from None
    done = len(summary.get("iterations", []))
    for iteration in range(1, done + 1):
        path = iteration_file(out, iteration)
        if f"time_{iteration:03d}" in trajectories and not path.is_file():
            continue  # an old-format checkpoint holds the arrays itself
        try:
            with np.load(path) as data:
                trajectories.update({k: data[k] for k in data.files})
        except Exception as error:
            raise InputError(f"cannot resume: {path} is unreadable ({error})") from None
    try:
        scenario_yaml = read_user_file(scenario_path, "scenario file", MAX_CHARS)
    except (OSError, UnicodeDecodeError) as error:
        raise InputError(
            f"cannot resume: {scenario_path} is unreadable ({error})"
        ) from None
    if stored_hash is not None and scenario_hash(scenario_yaml) != stored_hash:
        raise InputError(
            f"cannot resume: {scenario_path} was changed after the run wrote its "
            f"checkpoint (the iterations so far ran another scenario); restore it, "
            "or start a new run"
        )
    return scenario_yaml, Checkpoint(summary, trajectories, state, stored_hash, out)
