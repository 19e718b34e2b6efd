"""The Dask engine (studies.engine): the local cluster admits only its own
client, schedulers it cannot use are one line, TLS certificates from the
command line and the Dask configuration, the worker count, and run_parallel
cancelling pending tasks when one fails, its loop is left or Ctrl-C comes.
"""

import functools
import os
import signal
import threading
import time
from pathlib import Path

import pytest

from tests.helpers import expect_bad_input

# ---- the engine: what has not finished is cancelled ----------------------------------
# Every task but the first waits at a gate (a file) the test opens once the
# loop is over; a task left pending then must never run. One may already be
# running at the gate (a worker cannot stop it): it alone passes.
GATED = 6


def _gated_task(item: str, folder: str) -> str:
    """Runs on a Dask worker: 'fail' raises, 'first' returns at once, any
    other item waits for the gate, then leaves a file named after it."""
    if item == "fail":
        raise ValueError("this cell is broken")
    if item != "first":
        deadline = time.monotonic() + 60
        while not Path(folder, "gate").exists() and time.monotonic() < deadline:
            time.sleep(0.01)
        Path(folder, f"ran_{item}").touch()
    return item


@pytest.fixture(scope="module")
def dask_client():
    from scilc_drake.studies.engine import dask_client as make

    # a cluster that outlives the loop, as a --scheduler's does; two workers,
    # so "first" runs even if the scheduler hands a gated item out before it
    # (with one, a gated item could hold the only thread until its deadline)
    with make(workers=2) as client:
        yield client


def gated(first: str, folder: Path) -> tuple:
    """(the task, its items: ``first`` then GATED gated ones)."""
    task = functools.partial(_gated_task, folder=str(folder))
    return task, [first, *(f"item{k}" for k in range(GATED))]


def ran_past_the_gate(folder: Path) -> list[str]:
    """The gated items that ran once the gate opened (cancelled ones do not)."""
    time.sleep(0.5)  # the cancellation reaches the worker
    (folder / "gate").touch()
    time.sleep(1.5)  # time for every gated task to run, had it not been cancelled
    return sorted(p.name for p in folder.glob("ran_*"))


def test_a_failed_task_cancels_the_pending_ones(dask_client, tmp_path):
    """Kills: run_parallel not cancelling pending futures when a task fails."""
    from scilc_drake.studies.engine import run_parallel

    task, items = gated("fail", tmp_path)
    with pytest.raises(ValueError, match="this cell is broken"):
        for _ in run_parallel(task, items, client=dask_client):
            pass
    assert len(ran_past_the_gate(tmp_path)) <= 2  # one at the gate per worker


def test_a_loop_left_early_cancels_the_pending_ones(dask_client, tmp_path):
    """Kills: run_parallel not cancelling when its loop is left (a break)."""
    from scilc_drake.studies.engine import run_parallel

    task, items = gated("first", tmp_path)
    results = run_parallel(task, items, client=dask_client)
    assert next(results) == ("first", "first")
    results.close()  # what a break does to the loop's generator
    assert len(ran_past_the_gate(tmp_path)) <= 2  # one at the gate per worker


def test_an_interrupt_cancels_the_pending_ones(dask_client, tmp_path):
    """Kills: run_parallel not cancelling on Ctrl-C (SIGINT while it waits)."""
    from scilc_drake.studies.engine import run_parallel

    task, items = gated("first", tmp_path)
    timer = threading.Timer(0.3, os.kill, (os.getpid(), signal.SIGINT))
    try:
        with pytest.raises(KeyboardInterrupt):
            for item, _ in run_parallel(task, items, client=dask_client):
                assert item == "first"
                timer.start()  # Ctrl-C while it waits for the gated ones
    finally:
        timer.cancel()
    assert len(ran_past_the_gate(tmp_path)) <= 2  # one at the gate per worker


def test_sweep_passes_the_scheduler_certificates_from_the_command_line(
    tmp_path, capsys, monkeypatch, tls_scheduler
):
    """Against a TLS `dask scheduler` with no worker: without the files the
    sweep is refused for want of certificates, with them it gets as far as
    finding no worker (so the command line handed them to the engine)."""
    import scilc_drake.studies.engine as engine

    monkeypatch.setattr(engine, "WORKERS_WAIT_S", 1.0)
    spec = tmp_path / "spec.yaml"
    spec.write_text("simulation: sim1\nset: {iterations: 2}\naxes: {seed: [0, 1]}\n")
    out = tmp_path / "o"
    address, ca, cert, key = tls_scheduler
    expect_bad_input(
        ["sweep", spec, "--scheduler-ca", ca, "--out", out],
        capsys,
        "are for a --scheduler",
    )
    args = ["sweep", spec, "--scheduler", address, "--out", out, "--quiet"]
    expect_bad_input(args, capsys, "needs certificates")
    certificates = ["--scheduler-ca", ca, "--scheduler-cert", cert]
    expect_bad_input(
        [*args, *certificates, "--scheduler-key", key], capsys, "has no workers"
    )
    assert not out.exists()  # nothing left behind
