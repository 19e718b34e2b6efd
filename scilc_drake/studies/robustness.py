"""``scilc robustness``: what breaks the methods when the human is a real partner.

The study is the spec ``studies/robustness.yaml``: Simulation I, Simulation
II (the paper's arm) and the Panda, each with the methods stretch, zero-fill
and phase, against disturbances: none; a pace that changes within the trial
(warp 0.3 and 0.6); a robot that does not know T_i (predicted from the last
trial, or the phase estimated online); a warp with the online phase; a noisy
force sensor (two levels; Simulation II and the Panda: Simulation I has no
force); and all together (with a predicted period, and with the online
phase). It runs as every study runs (:func:`scilc_drake.studies.study.run_study`);
each run is also a folder of its own (summary.json, trajectories.npz);
``robustness.md`` fills ``templates/robustness.md`` from the runs table.
"""

from __future__ import annotations

from pathlib import Path

from scilc_drake.studies.folders import StudyRunsFolder
from scilc_drake.studies.loading import shipped_spec
from scilc_drake.studies.spec import StudySpec
from scilc_drake.studies.study import run_study

KIND = "robustness"  # the folder's identity (.scilc.json)
OLD_FILES = ("timing.json",)  # written by scilc before the study became a spec


def study_spec() -> StudySpec:
    """The whole study, as shipped."""
    return shipped_spec(KIND)


def disturbance(simulation: str, label: str) -> dict:
    """The fields the study's disturbance ``label`` sets on the scenario of
    ``simulation`` (sim1, sim2 or panda), e.g. to set them on a scenario
    of one's own with :func:`scilc_drake.experiments.scenario_fields.set_field`."""
    spec = study_spec()
    part = next(p for p in spec.parts if p.name == simulation)
    return dict(part.named["disturbance"][label])


def robustness(
    out: Path,
    workers: int | None = None,
    progress=None,
    force: bool = False,
    resume: bool = False,
    only: dict | None = None,
    iterations: int | None = None,
    on_start=None,
    **engine,
) -> dict:
    """Every cell of the study (or those ``only`` keeps) into ``out``, then its
    report and figures; returns :func:`run_study`'s account.

    Raises:
        RunFolderError: ``out`` is busy, or holds a robustness study (without
            ``resume`` or ``force``) or another command's run where a cell
            goes (without ``force``).
    """
    shipped = study_spec()
    names = shipped.all_run_names()
    whole = shipped.narrowed(None, iterations)
    return run_study(
        whole,
        out,
        lambda: StudyRunsFolder(
            out, whole, KIND, names, OLD_FILES, force=force, resume=resume
        ),  # fmt: skip
        only=whole.narrowed(only),
        workers=workers,
        progress=progress,
        on_start=on_start,
        **engine,
    )
