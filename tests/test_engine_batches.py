"""The engine's batches of short cells, and its quiet workers."""

import pytest

from scilc_drake.studies import sweep
from scilc_drake.studies.cells import BATCH_COST, batches_of, run_cells, tasks_of
from scilc_drake.studies.engine import QUIET_WORKERS, dask_client
from tests.helpers import spec_file


def _spec(tmp_path, text):
    return sweep.load_spec(spec_file(tmp_path, text))


def test_short_cells_are_batched_in_order_up_to_the_batch_cost(tmp_path):
    spec = _spec(
        tmp_path,
        "simulation: sim1\nset: {iterations: 60}\naxes:\n  seed: {range: [0, 10]}\n",
    )
    tasks = tasks_of(spec)
    assert [spec.cost(t["values"]) for t in tasks] == [60.0] * 10
    one = batches_of(tasks, spec, workers=1)
    # 600 in all: at least 4 batches for one worker, each at most BATCH_COST
    assert [len(batch) for batch in one] == [2] * 5
    assert [task for batch in one for task in batch] == tasks  # order kept
    assert all(sum(spec.cost(t["values"]) for t in b) <= BATCH_COST for b in one)
    # two workers want 8 batches at least: a cell each (75 > 60 but < 120)
    assert [len(batch) for batch in batches_of(tasks, spec, workers=2)] == [1] * 10
    assert batches_of([], spec, workers=2) == []


def test_a_long_cell_is_a_batch_of_its_own(tmp_path):
    spec = _spec(
        tmp_path,
        "simulation: sim1\nset: {iterations: 200}\naxes:\n  seed: {range: [0, 3]}\n",
    )
    tasks = tasks_of(spec)
    assert [len(b) for b in batches_of(tasks, spec, workers=1)] == [1, 1, 1]


def test_a_batch_runs_its_cells_as_run_cell_does(tmp_path):
    spec = _spec(
        tmp_path,
        "simulation: sim1\nset: {iterations: 2}\naxes:\n  seed: {range: [0, 2]}\n",
    )
    results = run_cells(tasks_of(spec))
    assert [r["values"]["seed"] for r in results] == [0, 1]
    assert all(r["status"] == "ok" and len(r["iterations"]) == 2 for r in results)


def test_the_local_clusters_workers_are_quiet():
    import dask

    def settings():
        return {name: dask.config.get(name) for name in QUIET_WORKERS}

    with dask_client(1) as client:
        (worker_settings,) = client.run(settings).values()
    assert worker_settings == QUIET_WORKERS
    assert QUIET_WORKERS["distributed.worker.profile.enabled"] is False
    assert pytest.approx(1.0) == dask.utils.parse_timedelta(
        QUIET_WORKERS["distributed.admin.tick.interval"]
    )
