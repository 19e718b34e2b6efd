"""One cell of a study: its task, its run on a worker, its result checked when
read back.

A task is a plain dict (it travels to a Dask worker): the simulation, the
base scenario's YAML, the fields to set, the cell's values and key. A result
is the cell file ``cells/KEY.json``: key, values, status (``ok``,
``diverged``, ``failed``), message, the iterations' records, wall_s, and the
run's summary without its records when the study keeps summaries.
"""

from __future__ import annotations

import gc
import io
import math
import time

import numpy as np

from scilc_drake.core.yaml_safety import shorten
from scilc_drake.studies.spec import StudySpec, scenario_of

STATUSES = ("ok", "diverged", "failed")
# Short cells travel to a worker in batches of about this cost (StudySpec.cost
# units: one iteration of Simulation I is 1, ~8 ms on its C++ path), so that
# a task is ~1 s of work and the engine's per-task cost (scheduling, the
# result's transfer) stays small beside it; a longer cell is a task alone.
BATCH_COST = 120.0
BATCHES_PER_WORKER = 4  # at least this many tasks per worker (the tail balances)


def tasks_of(spec: StudySpec) -> list[dict]:
    """Every cell's task, in the spec's order."""
    summaries = bool(spec.summary_fields) or any(p.run for p in spec.parts)
    tasks = []
    for values in spec.cells():
        part = spec.part_of(values)
        tasks.append(
            {
                "simulation": part.simulation,
                "base_yaml": part.base_yaml,
                "settings": part.settings(values),
                "values": values,
                "key": spec.cell_key(values),
                "keep": spec.keep_trajectories,
                "summary": summaries,
            }
        )
    return tasks


def batches_of(tasks: list[dict], spec: StudySpec, workers: int) -> list[list[dict]]:
    """``tasks`` (in their order: longest first) grouped into batches of
    consecutive cells of summed cost up to BATCH_COST, and into at least
    BATCHES_PER_WORKER * ``workers`` batches while there are cells enough."""
    if not tasks:
        return []
    limit = BATCH_COST
    enough = BATCHES_PER_WORKER * max(1, workers)
    total = sum(spec.cost(task["values"]) for task in tasks)
    limit = min(limit, max(total / enough, 0.0))
    batches: list[list[dict]] = []
    batch_cost = 0.0
    for task in tasks:
        cost = spec.cost(task["values"])
        if batches and batch_cost + cost <= limit:
            batches[-1].append(task)
            batch_cost += cost
        else:
            batches.append([task])
            batch_cost = cost
    return batches


def run_cells(tasks: list[dict]) -> list[dict]:
    """Run a batch of cells on one worker, one after the other (see
    :func:`run_cell`); what a cell built is freed before the next.

    A diagram is a reference cycle (pydrake's ``ref_cycle``): without a full
    collection each cell's would stay alive until the collector's next one.
    A full collection scans every object (~80,000 after pydrake's import,
    ~30 ms, a tenth of a short cell), so what survives it is frozen
    (``gc.freeze``): the next collection scans only what the next cell made
    (~0.3 ms). What survives a collection is alive or immortal (pydrake
    never frees a Python LeafSystem: Drake #22515), never garbage yet.
    """
    results = []
    for task in tasks:
        results.append(run_cell(task))
        gc.collect()
        gc.freeze()
    return results


def run_cell(task: dict) -> dict:
    """Run one cell (on a Dask worker): its iterations' records, status, message.

    A cell that diverges or fails is a result, not an error: the records of
    the iterations before it are kept.
    """
    from scilc_drake.experiments.experiment import DivergenceError, RunStoppedError
    from scilc_drake.studies.simulations import run_scenario

    records: list[dict] = []
    started = time.perf_counter()
    status, message, summary, trajectories = "ok", "", None, None
    try:
        scenario = scenario_of(task["simulation"], task["base_yaml"], task["settings"])
        summary, trajectories = run_scenario(
            task["simulation"], scenario, progress=records.append
        )
    except DivergenceError as error:
        status, message = "diverged", " ".join(str(error).split())
    except RunStoppedError as error:  # it left the joint limits, say: its words
        status, message = "failed", " ".join(str(error).split())[:500]
    except Exception as error:  # noqa: BLE001 - a failed cell is recorded
        status = "failed"
        message = f"{type(error).__name__}: {' '.join(str(error).split())}"[:500]
    result = {
        "key": task["key"],
        "values": task["values"],
        "status": status,
        "message": message,
        "iterations": records,
        "wall_s": time.perf_counter() - started,
    }
    if task.get("summary") and summary is not None:
        result["summary"] = {k: v for k, v in summary.items() if k != "iterations"}
    if task["keep"] and trajectories:
        buffer = io.BytesIO()
        np.savez_compressed(buffer, **trajectories)
        result["trajectories_npz"] = buffer.getvalue()
    return result


def summary_of(result: dict) -> dict:
    """The run's summary.json: its summary fields, then its records."""
    return {**result.get("summary", {}), "iterations": result["iterations"]}


def _number(value, minimum=None) -> bool:
    return (
        isinstance(value, int | float)
        and not isinstance(value, bool)
        and math.isfinite(value)
        and (minimum is None or value >= minimum)
    )


def cell_problem(result, key: str, values: dict, spec: StudySpec) -> str | None:
    """What is wrong with a cell file read back (None: it is a finished cell of
    the spec): its fields and their types, its values the key's, its iterations
    numbered 1, 2, ... with finite errors (and periods, forces), all of the
    scenario's iterations when it is 'ok' and at most as many otherwise."""
    if not isinstance(result, dict):
        return "not a mapping"
    for name, kind in (("key", str), ("values", dict), ("status", str),
                       ("message", str), ("iterations", list)):  # fmt: skip
        if not isinstance(result.get(name), kind):
            return (
                f"no {name}"
                if name not in result
                else f"{name} is not a {kind.__name__}"
            )
    if result["key"] != key or result["values"] != values:
        return "its values are not its key's"
    if result["status"] not in STATUSES:
        return f"status {shorten(result['status'], 20)!r}"
    if "summary" in result and not isinstance(result["summary"], dict):
        return "summary is not a mapping"
    records = result["iterations"]
    wanted = spec.cell_iterations(values)
    if result["status"] == "ok" and len(records) != wanted:
        return f"'ok' with {len(records)} of {wanted} iterations"
    if len(records) > wanted:
        return f"{len(records)} iterations, more than the scenario's {wanted}"
    columns = ["period", "max_error", "rms_error"]
    if spec.cell_simulation(values) == "sim2":
        columns.append("max_force")
    if "wall_s" in result and not _number(result["wall_s"], 0):
        return "wall_s is not a finite number >= 0"
    for number, record in enumerate(records, start=1):
        if not isinstance(record, dict) or type(record.get("iteration")) is not int:
            return f"iteration {number} is missing or misnumbered"
        if record["iteration"] != number:
            return f"iteration {number} is missing or misnumbered"
        for column in columns:
            if not _number(record.get(column), 0):
                return f"iteration {number}: {column} is not a finite number >= 0"
        for name, value in record.items():  # every other measure: a number too
            if name != "iteration" and value is not None and not _number(value):
                return f"iteration {number}: {shorten(name, 40)} is not a number"
    return None
