"""The sweep engine's cost: overhead per cell, 1 -> 2 workers, workers' memory.

    python benchmarks/sweep_benchmark.py [--pairs 12] [--cells 64]
        [--iterations 30] [--memory-cells 400] [--loud] [--json FILE]

The cells are Simulation I runs (the paper's scenario, ``--iterations``
trials, seeds 0, 1, ...). Measured:

1. **Overhead per cell**, the way that isolates it: the same cell run in a
   worker of the engine's LocalCluster (1 worker) and in a clean process
   (a spawned Python that only runs cells), alternately, ``--pairs`` times,
   each warmed up by one cell first; a cell's time is its own ``wall_s``
   (measured inside run_cell, so scheduling is not in it). The overhead is
   the median of the per-pair ratios worker / clean minus 1 (goal < 5 %).
   ``--loud`` also measures it with Dask's default worker settings (the
   profiler, a 20 ms tick, the system monitor and its GIL probe), i.e.
   without ``engine.QUIET_WORKERS``.
2. **Speed-up 1 -> 2 workers**: ``--cells`` cells through the study path's
   batches (``cells.batches_of`` + ``run_cells``) on a 1-worker and a
   2-worker cluster, each warmed up; wall times (goal >= 1.9x).
3. **Workers' memory**: their resident set size before and after
   ``--memory-cells`` cells (goal: growth < 50 MB).
4. The whole ``scilc sweep`` path for the ``--cells`` cells, 2 workers
   (cluster start, cell store, tables, report and figures).

--json FILE also writes every figure with the run's record
(docs/results/performance.md renders from it).
"""

from __future__ import annotations

import multiprocessing
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from run_record import (  # noqa: E402
    Parser,
    add_json_option,
    at_least,
    check_json_path,
    write_json,
)

from scilc_drake.studies import engine, sweep  # noqa: E402
from scilc_drake.studies.cells import (  # noqa: E402
    batches_of,
    run_cell,
    run_cells,
    tasks_of,
)

GOALS = {"overhead": 0.05, "speed_up": 1.9, "memory_mb": 50.0}


def spec_text(cells: int, iterations: int) -> str:
    return (
        "simulation: sim1\n"
        f"set: {{iterations: {iterations}, method: stretch}}\n"
        f"axes:\n  seed: {{range: [0, {cells}]}}\n"
    )


def _clean_process(connection) -> None:
    """A process that only runs cells: task in, the cell's wall_s out."""
    while True:
        task = connection.recv()
        if task is None:
            return
        connection.send(run_cell(task)["wall_s"])


def _rss_bytes() -> int:
    import psutil

    return psutil.Process().memory_info().rss


def overhead(tasks: list[dict], pairs: int) -> tuple[float, float, float]:
    """(median cell s in the worker, in the clean process, median ratio)."""
    context = multiprocessing.get_context("spawn")
    ours, theirs = context.Pipe()
    clean = context.Process(target=_clean_process, args=(theirs,), daemon=True)
    clean.start()
    try:
        with engine.dask_client(1) as client:
            client.submit(run_cell, tasks[0], pure=False).result()  # warm-up
            ours.send(tasks[0])
            ours.recv()
            in_worker, in_clean = [], []
            for k in range(pairs):
                task = tasks[1 + k % (len(tasks) - 1)]
                result = client.submit(run_cell, task, pure=False).result()
                in_worker.append(result["wall_s"])
                ours.send(task)
                in_clean.append(ours.recv())
    finally:
        ours.send(None)
        clean.join(timeout=30)
    ratio = statistics.median(w / c for w, c in zip(in_worker, in_clean, strict=True))
    return statistics.median(in_worker), statistics.median(in_clean), ratio


def batched_wall_s(tasks: list[dict], spec, workers: int) -> float:
    """The cells' wall time on a fresh cluster of ``workers``, each warmed up."""
    with engine.dask_client(workers) as client:
        client.run(run_cell, tasks[0])  # every worker's warm-up cell
        batches = batches_of(tasks, spec, workers)
        began = time.perf_counter()
        for _ in engine.run_parallel(run_cells, batches, client=client):
            pass
        return time.perf_counter() - began


def memory_growth_mb(tasks: list[dict], spec) -> list[float]:
    """Each worker's resident set growth (MB) over the cells, after a warm-up."""
    with engine.dask_client(2) as client:
        client.run(run_cells, tasks[:2])
        before = client.run(_rss_bytes)
        for _ in engine.run_parallel(
            run_cells, batches_of(tasks, spec, 2), client=client
        ):
            pass
        after = client.run(_rss_bytes)
    return [(after[w] - before[w]) / 1e6 for w in sorted(before)]


def main() -> None:
    parser = Parser(description=__doc__.splitlines()[0])
    parser.add_argument("--pairs", type=at_least(1), default=12)
    parser.add_argument("--cells", type=at_least(2), default=64)
    parser.add_argument("--iterations", type=at_least(1), default=30)
    parser.add_argument("--memory-cells", type=at_least(2), default=400)
    parser.add_argument("--loud", action="store_true")
    add_json_option(parser)
    args = parser.parse_args()
    check_json_path(parser, args.json)
    figures = {
        "pairs": args.pairs,
        "cells": args.cells,
        "iterations": args.iterations,
        "memory_cells": args.memory_cells,
        "goals": GOALS,
    }
    with tempfile.TemporaryDirectory() as folder:
        folder = Path(folder)
        path = folder / "spec.yaml"
        path.write_text(spec_text(max(args.cells, args.memory_cells), args.iterations))
        spec = sweep.load_spec(path)
        all_tasks = tasks_of(spec)
        tasks = all_tasks[: args.cells]
        worker_s, clean_s, ratio = overhead(tasks, args.pairs)
        print(
            f"overhead per cell ({args.pairs} alternating pairs, a cell of "
            f"{args.iterations} iterations): in the worker {worker_s:.3f} s, in a "
            f"clean process {clean_s:.3f} s, median ratio {ratio:.3f} -> "
            f"{100 * (ratio - 1):+.1f} % (goal < 5 %)"
        )
        figures["overhead"] = {
            "worker_s": worker_s, "clean_s": clean_s, "ratio": ratio,
            "overhead": ratio - 1,
        }  # fmt: skip
        figures["loud_overhead"] = None
        if args.loud:
            quiet = dict(engine.QUIET_WORKERS)
            engine.QUIET_WORKERS.clear()
            try:
                worker_s, clean_s, ratio = overhead(tasks, args.pairs)
            finally:
                engine.QUIET_WORKERS.update(quiet)
            print(
                f"  with Dask's default worker settings: in the worker {worker_s:.3f}"
                f" s, clean {clean_s:.3f} s, ratio {ratio:.3f} -> "
                f"{100 * (ratio - 1):+.1f} %"
            )
            figures["loud_overhead"] = {
                "worker_s": worker_s, "clean_s": clean_s, "ratio": ratio,
                "overhead": ratio - 1,
            }  # fmt: skip
        walls = {workers: batched_wall_s(tasks, spec, workers) for workers in (1, 2)}
        print(
            f"{len(tasks)} cells in {len(batches_of(tasks, spec, 2))} batches: 1 "
            f"worker {walls[1]:.2f} s, 2 workers {walls[2]:.2f} s, speed-up "
            f"{walls[1] / walls[2]:.2f}x (goal >= 1.9x)"
        )
        figures["speed_up"] = {
            "batches": len(batches_of(tasks, spec, 2)),
            "one_worker_s": walls[1],
            "two_workers_s": walls[2],
            "speed_up": walls[1] / walls[2],
        }
        growth = memory_growth_mb(all_tasks[: args.memory_cells], spec)
        print(
            f"workers' memory over {args.memory_cells} cells: "
            + ", ".join(f"{g:+.1f} MB" for g in growth)
            + " (goal < 50 MB)"
        )
        figures["memory"] = {"growth_mb": growth, "largest_growth_mb": max(growth)}
        small_path = folder / "small.yaml"
        small_path.write_text(spec_text(args.cells, args.iterations))
        small = sweep.load_spec(small_path)
        began = time.perf_counter()
        sweep.run_sweep(small, folder / "out", workers=2)
        whole = time.perf_counter() - began
        print(
            f"scilc sweep's whole path, {args.cells} cells, 2 workers (start, store, "
            f"tables, report, figures): {whole:.2f} s = the 2-worker cells + "
            f"{whole - walls[2]:.2f} s"
        )
        figures["whole_sweep"] = {"seconds": whole, "beyond_cells_s": whole - walls[2]}
    write_json(args.json, __file__, figures)


if __name__ == "__main__":
    main()
