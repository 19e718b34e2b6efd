"""A study's tables, from its finished cells: ``iterations.parquet|csv`` (one
row per run x iteration) and ``runs.parquet|csv`` (one row per run: its axis
values, the spec's metrics and summary fields, status, message)."""

from __future__ import annotations

import json
from pathlib import Path

from scilc_drake.core.metrics import run_metrics
from scilc_drake.core.results import atomic_write
from scilc_drake.studies.spec import StudySpec

ITERATION_COLUMNS = ("iteration", "period", "max_error", "rms_error", "max_force")
RUN_NAME_COLUMN = "run"  # a study whose spec names its runs: the name first


def table_value(value):
    return json.dumps(value) if isinstance(value, list | dict) else value


def _named(spec: StudySpec) -> bool:
    return any(part.run is not None for part in spec.parts)


def run_columns(spec: StudySpec) -> list[str]:
    head = [RUN_NAME_COLUMN] if _named(spec) else []
    return [*head, *spec.axes, *spec.metrics, *spec.summary_fields, "status", "message"]


def iteration_columns(spec: StudySpec) -> list[str]:
    forces = "sim2" in spec.simulations
    return [*spec.axes, *ITERATION_COLUMNS[: 5 if forces else 4]]


def table_rows(spec: StudySpec, results: dict[str, dict]) -> tuple[list, list]:
    """(iteration rows, run rows) of the spec's finished cells, in grid order."""
    axis_names = list(spec.axes)
    measures = iteration_columns(spec)[len(axis_names) :]
    iteration_rows, run_rows = [], []
    for values in spec.cells():
        result = results.get(spec.cell_key(values))
        if result is None:
            continue
        axes = {name: table_value(values.get(name)) for name in axis_names}
        records = result["iterations"]
        for record in records:
            iteration_rows.append(
                {**axes, **{column: record.get(column) for column in measures}}
            )
        run = {RUN_NAME_COLUMN: spec.run_name(values)} if _named(spec) else {}
        run.update(axes)
        run.update(run_metrics(records, spec.metrics))
        summary = result.get("summary", {})
        for name in spec.summary_fields:
            run[name] = table_value(summary.get(name))
        run["status"], run["message"] = result["status"], result["message"]
        run_rows.append(run)
    for name in spec.summary_fields:  # a matrix in one run, a number in another
        if any(isinstance(row[name], str) for row in run_rows):
            for row in run_rows:
                if row[name] is not None and not isinstance(row[name], str):
                    row[name] = json.dumps(row[name])
    return iteration_rows, run_rows


def write_tables(out: Path, spec: StudySpec, results: dict[str, dict]) -> None:
    """DIR/iterations.parquet|csv and DIR/runs.parquet|csv, each atomically."""
    import pyarrow as pa
    import pyarrow.csv as pa_csv
    import pyarrow.parquet as pq

    iteration_rows, run_rows = table_rows(spec, results)
    columns = {"iterations": iteration_columns(spec), "runs": run_columns(spec)}
    for name, rows in (("iterations", iteration_rows), ("runs", run_rows)):
        table = (
            pa.Table.from_pylist(rows)
            if rows
            else pa.table({column: pa.array([], pa.null()) for column in columns[name]})
        )
        for target, writer in (
            (out / f"{name}.parquet", lambda t, s: pq.write_table(t, s)),
            (out / f"{name}.csv", lambda t, s: pa_csv.write_csv(t, s)),
        ):
            sink = pa.BufferOutputStream()
            writer(table, sink)
            data = sink.getvalue().to_pybytes()
            atomic_write(target, lambda stream, data=data: stream.write(data))


def read_table(out: Path, name: str) -> list[dict]:
    """The rows of DIR/NAME.parquet ('runs' or 'iterations')."""
    import pyarrow.parquet as pq

    return pq.read_table(Path(out) / f"{name}.parquet").to_pylist()


class StudyRuns:
    """A study's finished runs, by name, for its report and figures: each
    run's values, its summary (summary.json's content) and its trajectories
    (read from where the folder stores them)."""

    def __init__(self, spec: StudySpec, results: dict[str, dict], folder):
        from scilc_drake.studies.cells import summary_of

        self.spec, self._folder = spec, folder
        self._results, self.values, self._summaries = {}, {}, {}
        for values in spec.cells():
            result = results.get(spec.cell_key(values))
            if result is not None:
                name = spec.run_name(values)
                self._results[name], self.values[name] = result, values
                self._summaries[name] = summary_of(result)

    def names(self, **where) -> list[str]:
        """The finished runs (in the spec's order) whose axes have the values
        ``where`` gives."""
        return [
            name
            for name, values in self.values.items()
            if all(values.get(axis) == value for axis, value in where.items())
        ]

    def summary(self, name: str) -> dict:
        return self._summaries[name]

    def status(self, name: str) -> str:
        return self._results[name]["status"]

    def trajectories(self, name: str) -> dict | None:
        """The run's trajectories, None when it kept none (or did not finish)."""
        import numpy as np

        path = self._folder.trajectories_path(self._results[name])
        if not path.is_file():
            return None
        with np.load(path) as data:
            return dict(data)
