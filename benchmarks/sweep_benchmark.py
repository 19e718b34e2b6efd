"""The sweep engine's cost: overhead per cell, and the speed-up from 1 to 2 workers.

    python benchmarks/sweep_benchmark.py [--cells 16] [--iterations 30]

The cells are Simulation I runs (the paper's scenario, `iterations` trials,
seeds 0..cells-1). Measured on the same cells:

1. in one process, one after another (``run_cell``, no Dask), after
   one warm-up cell (pydrake's and SciPy's imports are nobody's cell time):
   the reference time per cell;
2. the engine (``engine.run_parallel`` on a LocalCluster of 1, then 2
   worker processes), each worker warmed up the same way first: the overhead
   per cell is (engine time - sequential time) / cells with 1 worker (goal:
   under 5 % of a cell's time); the speed-up is the 1-worker time over the
   2-worker time (goal: >= 1.8 on 2 cores);
3. the whole ``scilc sweep`` path (``sweep.run_sweep``: the cluster's start,
   the cell store, the tables, the report and its figures), 2 workers, for
   the one-off costs around the engine.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from scilc_drake.studies import sweep
from scilc_drake.studies.cells import run_cell, tasks_of
from scilc_drake.studies.engine import dask_client, run_parallel


def spec_text(cells: int, iterations: int) -> str:
    return (
        "simulation: sim1\n"
        f"set: {{iterations: {iterations}, method: stretch}}\n"
        f"axes:\n  seed: {{range: [0, {cells}]}}\n"
    )


def engine_time(tasks: list[dict], workers: int) -> tuple[float, float]:
    """(start and warm-up s, the cells' wall time s) on a fresh LocalCluster."""
    started = time.perf_counter()
    with dask_client(workers) as client:
        client.run(run_cell, tasks[0])  # each worker's warm-up cell
        warm = time.perf_counter() - started
        began = time.perf_counter()
        for _ in run_parallel(run_cell, tasks, client=client):
            pass
        return warm, time.perf_counter() - began


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cells", type=int, default=16)
    parser.add_argument("--iterations", type=int, default=30)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        folder = Path(folder)
        path = folder / "spec.yaml"
        path.write_text(spec_text(args.cells, args.iterations))
        spec = sweep.load_spec(path)
        tasks = tasks_of(spec)
        run_cell(tasks[0])  # warm-up: imports, caches
        started = time.perf_counter()
        for task in tasks:
            run_cell(task)
        sequential = time.perf_counter() - started
        per_cell = sequential / len(tasks)
        engine = {workers: engine_time(tasks, workers) for workers in (1, 2)}
        began = time.perf_counter()
        sweep.run_sweep(spec, folder / "out", workers=2)
        whole = time.perf_counter() - began
    print(
        f"{len(tasks)} cells of Simulation I ({args.iterations} iterations each); "
        f"in one process: {sequential:.2f} s, {per_cell:.3f} s per cell"
    )
    print(
        "| workers | cluster start + warm-up cell (s) | the cells on the engine (s) |"
    )
    print("|---|---|---|")
    for workers, (warm, cells) in engine.items():
        print(f"| {workers} | {warm:.2f} | {cells:.2f} |")
    overhead = (engine[1][1] - sequential) / len(tasks)
    print(
        f"engine overhead per cell (1 worker): {overhead * 1e3:.1f} ms = "
        f"{100 * overhead / per_cell:.1f} % of a cell (goal < 5 %)"
    )
    print(f"speed-up 1 -> 2 workers: {engine[1][1] / engine[2][1]:.2f}x (goal >= 1.8x)")
    print(
        f"scilc sweep's whole path, 2 workers (start, store, tables, report, "
        f"figures): {whole:.2f} s = the 2-worker cells + {whole - engine[2][1]:.2f} s"
    )


if __name__ == "__main__":
    main()
