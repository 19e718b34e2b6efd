"""``scilc reproduce``: every run of the paper, its figures, Table I and a report.

The study is the spec ``studies/reproduce.yaml`` (Simulation I, seed 0:
{zero-fill, stretch} x {speed, truncation}; Simulation II, Table I, speed:
{impedance-inverse, eq27} x {stretch, zero-fill}), run as every study runs
(:func:`scilc_drake.studies.study.run_study`: cells, resume, Dask). Each run
is also written to ``DIR/<run>/summary.json`` and ``trajectories.npz``; the
figures, ``table1_periods.md``, ``summaries.json`` and ``report.md``
(``templates/reproduce.md``) are made from the runs only.
"""

from __future__ import annotations

from pathlib import Path

from scilc_drake.studies.folders import StudyRunsFolder
from scilc_drake.studies.loading import shipped_spec
from scilc_drake.studies.spec import StudySpec
from scilc_drake.studies.study import run_study

KIND = "reproduce"  # the folder's identity (.scilc.json)


def study_spec() -> StudySpec:
    """The whole study, as shipped."""
    return shipped_spec(KIND)


def reproduce(
    out: Path,
    sim1_iterations: int | None = None,
    sim2_iterations: int | None = None,
    progress=None,
    resume: bool = False,
    force: bool = False,
    only: dict | None = None,
    iterations: int | None = None,
    workers: int | None = None,
    on_start=None,
    **engine,
) -> dict:
    """Every paper run (or those ``only`` keeps) into ``out``, then the
    figures, tables and report; returns :func:`run_study`'s account.

    Args:
        sim1_iterations, sim2_iterations: each Simulation I (II) run's trials
            (None: the spec's, 60 and 30); ``iterations``: every run's.
        only: {axis: [values as text]} (``--only``), see StudySpec.narrowed.
        resume: keep the runs already finished in ``out``.
    Raises:
        RunFolderError: ``out`` is busy, or holds a reproduce study (without
            ``resume`` or ``force``) or another command's run where a paper
            run goes (without ``force``).
    """
    by_part = {"sim1": sim1_iterations, "sim2": sim2_iterations}
    counts = {part: count for part, count in by_part.items() if count is not None}
    shipped = study_spec()
    names = shipped.all_run_names()
    whole = shipped.narrowed(
        None, iterations if iterations is not None else counts or None
    )
    return run_study(
        whole,
        out,
        lambda: StudyRunsFolder(out, whole, KIND, names, force=force, resume=resume),
        only=whole.narrowed(only),
        workers=workers,
        progress=progress,
        on_start=on_start,
        **engine,
    )
