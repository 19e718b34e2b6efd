"""The one way a study runs (``scilc sweep``, ``reproduce``, ``robustness``).

The spec's cells not yet finished in the folder run on
:mod:`scilc_drake.studies.engine` (Dask), the longest first; each finished
cell is stored at once (a killed study resumes with the cells not done);
the tables ``iterations.parquet|csv`` and ``runs.parquet|csv`` are written
from the finished cells as they arrive (at most every few seconds) and at the
end, and then the report and the files the spec draws from its runs.
"""

from __future__ import annotations

import contextlib
import json
import os
import time
from pathlib import Path

from scilc_drake.core.metrics import CONVERGED_FRACTION
from scilc_drake.core.results import write_json, write_text
from scilc_drake.studies.cells import batches_of, run_cells, tasks_of
from scilc_drake.studies.folders import INVOCATIONS_FILE, SweepFolder
from scilc_drake.studies.spec import StudySpec
from scilc_drake.studies.tables import StudyRuns, read_table, write_tables

TABLE_REFRESH_S = 5.0


def run_study(
    spec: StudySpec,
    out,
    open_folder,
    workers: int | None = None,
    scheduler: str | None = None,
    progress=None,
    on_start=None,
    security=None,
    only: StudySpec | None = None,
) -> dict:
    """Run the spec's cells not yet in ``out`` (those of ``only``, a
    :meth:`~StudySpec.narrowed` spec, when given); returns {done_before, ran,
    cells, wall_s, where, damaged} (damaged: the cell files found damaged,
    re-run). The tables and the report hold every finished cell of ``spec``.

    Args:
        open_folder: makes the locked folder (a SweepFolder or a
            StudyRunsFolder), after the engine's options are checked.
        progress: called with a label after each finished cell.
        on_start: called with (cells done before, cells to run) before running.
        security: how to reach a tls:// ``scheduler``
            (:func:`scilc_drake.studies.engine.scheduler_security`).
    Raises:
        RunFolderError: the folder refuses the study (busy, another study's).
        EngineError: no cluster (an unreachable scheduler, a protocol without
            credentials, too many workers); nothing is written.
    """
    from scilc_drake.studies.engine import (
        check_workers,
        dask_client,
        default_workers,
        run_parallel,
        scheduler_address,
    )

    # the engine's options checked before the folder is made
    if workers is not None:
        check_workers(workers)
    if scheduler is not None:
        scheduler_address(scheduler, security)
    out = Path(out)
    started = time.perf_counter()
    folder = open_folder()  # makes it (and removes it if unused)
    try:
        tasks = tasks_of(spec if only is None else only)
        results, damaged = ({}, []) if folder.replacing else folder.done()
        keys = {task["key"] for task in tasks}
        damaged = [name for name in damaged if name[:20] in keys]  # re-run here
        todo = [task for task in tasks if task["key"] not in results]
        todo.sort(key=lambda task: -spec.cost(task["values"]))  # longest first
        before = len(tasks) - len(todo)
        if on_start is not None:
            on_start(before, len(todo))
        where = "no cluster (nothing to run)"
        if workers is None and scheduler is None:
            workers = max(1, min(len(todo), default_workers()))
        refreshed = time.monotonic()
        with contextlib.ExitStack() as stack:
            # connect (or start the cluster) before writing anything: an
            # unreachable scheduler leaves the folder as it was
            client = (
                stack.enter_context(dask_client(workers, scheduler, security))
                if todo
                else None
            )
            folder.claim()
            try:
                if client is not None:
                    where = _describe(client, scheduler)
                    batches = batches_of(todo, spec, _worker_count(client))
                    for batch, batch_results in run_parallel(
                        run_cells, batches, client=client
                    ):
                        for task, result in zip(batch, batch_results, strict=True):
                            folder.store(result)
                            results[task["key"]] = result
                            if progress is not None:
                                progress(_label(spec, result))
                        if time.monotonic() - refreshed > TABLE_REFRESH_S:
                            write_tables(out, spec, results)
                            refreshed = time.monotonic()
            finally:  # finished or interrupted: the tables hold every finished cell
                write_tables(out, spec, results)
                elapsed = time.perf_counter() - started
                ran = sum(1 for t in todo if t["key"] in results)
                invocations = [
                    *read_invocations(out),
                    {"ran": ran, "wall_s": elapsed, "where": where},
                ]
                write_json(out / INVOCATIONS_FILE, invocations)
                info = study_info(invocations, elapsed, where)
                write_outputs(out, spec, StudyRuns(spec, results, folder), info)
        return {
            "done_before": before,
            "ran": len(todo),
            "cells": len(tasks),
            "wall_s": time.perf_counter() - started,
            "where": where,
            "damaged": damaged,
        }
    finally:
        folder.release()


def run_sweep(
    spec: StudySpec,
    out,
    workers: int | None = None,
    scheduler: str | None = None,
    progress=None,
    force: bool = False,
    on_start=None,
    security=None,
    only: StudySpec | None = None,
) -> dict:
    """:func:`run_study` into a sweep's folder (:class:`SweepFolder`).

    Raises:
        RunFolderError: ``out`` is busy, holds another sweep (without force) or
            is not a sweep's folder (even with force).
    """
    return run_study(
        spec,
        out,
        lambda: SweepFolder(out, spec, force),
        workers=workers,
        scheduler=scheduler,
        progress=progress,
        on_start=on_start,
        security=security,
        only=only,
    )


def read_invocations(out: Path) -> list[dict]:
    try:
        data = json.loads((Path(out) / INVOCATIONS_FILE).read_text())
    except (OSError, ValueError):
        return []
    return data if isinstance(data, list) else []


def study_info(invocations: list[dict], elapsed_s: float, where: str) -> dict:
    """What a report says of the study as a whole (``{{ study.NAME }}``)."""
    ran = [i for i in invocations if isinstance(i, dict) and i.get("ran")]
    return {
        "invocations": ran,
        "elapsed_s": elapsed_s,
        "where": ran[-1]["where"] if ran else where,
        "wall_s": sum(i["wall_s"] for i in ran) if ran else elapsed_s,
        "cores": os.cpu_count(),
        "converged_fraction": CONVERGED_FRACTION,
    }


def write_outputs(out: Path, spec: StudySpec, runs: StudyRuns, info: dict) -> str:
    """The report (its numbers read back from runs.parquet) and the files the
    spec draws from its runs; returns the report."""
    from scilc_drake.studies import report, study_figures

    rows = read_table(out, "runs")
    drawers = {**study_figures.STUDY_FIGURES, **report.FILE_WRITERS}
    for name, entry in spec.files.items():
        arguments = {k: v for k, v in entry.items() if k != "draw"}
        drawers[entry["draw"]](runs, out / name, **arguments)
    if spec.report is not None:
        text = report.render(report.template_text(spec), spec, rows, info)
        write_text(out / spec.report.get("file", "report.md"), text)
        return text
    lines = report.sweep_report(spec, rows, info)
    figures = study_figures.sweep_figures(
        out, spec, rows, read_table(out, "iterations")
    )
    if figures:
        lines += ["", *(f"![{p.stem}]({p.name})" for p in figures)]
    text = "\n".join(lines) + "\n"
    write_text(out / "report.md", text)
    return text


def _label(spec: StudySpec, result: dict) -> str:
    if any(part.run for part in spec.parts):
        label = spec.run_name(result["values"])
    else:
        label = ", ".join(f"{k}={v}" for k, v in result["values"].items())
    return label if result["status"] == "ok" else f"{label}: {result['status']}"


def _worker_count(client) -> int:
    return len(client.scheduler_info().get("workers", {}))


def _describe(client, scheduler) -> str:
    count = _worker_count(client)
    where = f"the cluster at {scheduler}" if scheduler else "a local cluster"
    return f"{where} with {count} worker process(es)"
