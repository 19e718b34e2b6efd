"""Tests that pin behaviour of the commands: each test names
the edit of the code it kills (each edit applied alone and seen failing).

The sweep is tested through its public face only (``scilc sweep`` and the
files it writes: cells/, runs.csv, iterations.csv, report.md), so that its
modules may be restructured freely; ``scilc learn`` through its command line
and its folder; the engine through :func:`run_parallel` on a real local
Dask cluster.
"""

import csv
import errno
import functools
import io
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from scilc_drake.app.cli import main as scilc
from scilc_drake.app.learn import main as learn

# A Simulation I scenario whose trials are short (a 2 s task on a 0.02 s grid:
# a cell runs its iterations in well under a second).
FAST_SIM1 = (
    "periods: {desired_period_s: 2.0, mean_s: 2.0, std_s: 0.1}\n"
    "ilc: {grid_step_s: 0.02}\n"
)
# the same fields by their short names, for a study spec's set
FAST_SIM1_SET = (
    "desired_period_s: 2.0, period_mean_s: 2.0, period_std_s: 0.1, grid_step_s: 0.02"
)


def run_cli(args, capsys) -> tuple[int, str, str]:
    status = scilc([str(a) for a in args])
    captured = capsys.readouterr()
    return status, captured.out, captured.err


def read_csv(path: Path) -> list[dict]:
    with open(path, newline="") as stream:
        return list(csv.DictReader(stream))


def report_table(report: str) -> list[dict]:
    """report.md's table of groups: one {header: cell} per row."""
    lines = [line for line in report.splitlines() if line.startswith("|")]
    header = [cell.strip() for cell in lines[0].strip("|").split("|")]
    return [
        dict(zip(header, (c.strip() for c in line.strip("|").split("|")), strict=True))
        for line in lines[2:]
    ]


def column(row: dict, word: str) -> str:
    """The cell of the one column whose header starts with ``word``."""
    (name,) = [name for name in row if name.startswith(word)]
    return row[name]


# ---- the sweep: a cell is keyed by its base scenario ---------------------------------
def sim1_errors(tmp_path, capsys, scenario: Path, seed: int, iterations: int) -> list:
    """max_error per iteration of ``scilc sim1`` (not the sweep) on a scenario."""
    out = tmp_path / f"sim1_{scenario.stem}_{seed}"
    status, _, err = run_cli(
        ["sim1", "--scenario", scenario, "--seed", seed, "--iterations", iterations,
         "--out", out, "--quiet"], capsys,
    )  # fmt: skip
    assert status == 0, err
    summary = json.loads((out / "summary.json").read_text())
    return [record["max_error"] for record in summary["iterations"]]


def test_an_edited_base_scenario_never_reuses_the_cells_of_the_old_one(
    tmp_path, capsys
):
    """Kills: the cell's hash computed without the base scenario.

    Cells are keyed by everything that makes their scenario, the base
    scenario's content included: the cells of the base before an edit are
    not the edited base's, not even when they sit in the same cells/ folder
    (a merge of two sweeps' cells, or cells kept from before a --force)."""
    old_base = FAST_SIM1 + "plant: {input_gain: 12.0}\n"
    new_base = FAST_SIM1 + "plant: {input_gain: 6.0}\n"  # another plant: other errors
    (tmp_path / "old.yaml").write_text(old_base)
    (tmp_path / "new.yaml").write_text(new_base)
    old_errors = sim1_errors(tmp_path, capsys, tmp_path / "old.yaml", 0, 2)
    new_errors = sim1_errors(tmp_path, capsys, tmp_path / "new.yaml", 0, 2)
    assert old_errors[-1] != pytest.approx(new_errors[-1], rel=1e-3)

    base = tmp_path / "base.yaml"
    base.write_text(old_base)
    spec = tmp_path / "spec.yaml"
    spec.write_text(
        "simulation: sim1\nscenario: base.yaml\nset: {iterations: 2}\n"
        "axes:\n  seed: [0]\n"
    )
    out = tmp_path / "out"
    sweep = ["sweep", spec, "--out", out, "--workers", "1", "--quiet"]
    status, _, err = run_cli(sweep, capsys)
    assert status == 0, err
    (run,) = read_csv(out / "runs.csv")
    assert float(run["final_max_error"]) == pytest.approx(old_errors[-1], rel=1e-9)
    old_cells = tmp_path / "old_cells"
    shutil.copytree(out / "cells", old_cells)

    base.write_text(new_base)  # the user edits the base scenario
    status, _, err = run_cli(sweep, capsys)
    assert status == 2 and "another study" in err, err
    status, _, err = run_cli([*sweep, "--force"], capsys)
    assert status == 0, err
    (run,) = read_csv(out / "runs.csv")
    assert float(run["final_max_error"]) == pytest.approx(new_errors[-1], rel=1e-9)
    new_names = {p.name for p in (out / "cells").glob("*.json")}
    old_names = {p.name for p in old_cells.glob("*.json")}
    assert len(new_names) == len(old_names) == 1
    assert new_names.isdisjoint(old_names)  # another base: another key

    # the old base's cells put back beside the new ones are not taken for them
    for path in old_cells.iterdir():
        shutil.copy(path, out / "cells" / path.name)
    status, _, err = run_cli(sweep[:-1], capsys)
    assert status == 0, err
    assert "1 already done" in err and "0 to run" in err
    (run,) = read_csv(out / "runs.csv")
    assert float(run["final_max_error"]) == pytest.approx(new_errors[-1], rel=1e-9)
    errors = [float(row["max_error"]) for row in read_csv(out / "iterations.csv")]
    assert errors == pytest.approx(new_errors, rel=1e-9)


# ---- the sweep: "converged" stays through at least the last 10 iterations ------------
STAY_RULE = 10  # the documented window (report.md and the module's docstring)


def documented_converged_from(errors: list[float]) -> int | None:
    """The iteration a run stays at or below 5 % of iteration 1's max_error
    from, to its last iteration, if that is at least the last 10 iterations
    (the last half of a run shorter than 20); None otherwise."""
    stays = None
    for k in range(len(errors), 0, -1):
        if errors[k - 1] > 0.05 * errors[0]:
            break
        stays = k
    window = max(1, min(STAY_RULE, len(errors) // 2))
    if stays is None or len(errors) - stays + 1 < window:
        return None
    return stays


def test_converged_means_staying_below_5_percent_through_the_last_10(tmp_path, capsys):
    """Kills: the window halved (converged after staying 5 iterations).

    Two real cells of 20 iterations whose files are then given errors that
    stay at or below 5 % of iteration 1 for exactly the last 10 (seed 0:
    converged from iteration 11) and the last 9 (seed 1: a lucky dip); the
    same command again runs nothing and reports from the files."""
    spec = tmp_path / "spec.yaml"
    spec.write_text(
        "simulation: sim1\nset: {iterations: 20, "
        + FAST_SIM1_SET
        + "}\naxes:\n  seed: [0, 1]\n"
    )
    out = tmp_path / "out"
    status, _, err = run_cli(
        ["sweep", spec, "--out", out, "--workers", "1", "--quiet"], capsys
    )
    assert status == 0, err
    stays = {0: 10, 1: 9}  # seed: iterations at the end at or below 5 %
    cells = sorted((out / "cells").glob("*.json"))
    assert len(cells) == 2
    for path in cells:
        cell = json.loads(path.read_text())
        below = stays[cell["values"]["seed"]]
        for k, record in enumerate(cell["iterations"]):
            record["max_error"] = 0.04 if k >= 20 - below else 1.0 - 0.01 * k
        path.write_text(json.dumps(cell))
    status, _, err = run_cli(["sweep", spec, "--out", out, "--workers", "1"], capsys)
    assert status == 0, err
    assert "2 already done" in err and "0 to run" in err

    runs = {int(r["seed"]): r for r in read_csv(out / "runs.csv")}
    assert int(runs[0]["stays_below_5pct_from"]) == 11
    assert int(runs[1]["stays_below_5pct_from"]) == 12
    errors: dict[int, list[float]] = {0: [], 1: []}
    for row in read_csv(out / "iterations.csv"):
        errors[int(row["seed"])].append(float(row["max_error"]))
    assert documented_converged_from(errors[0]) == 11
    assert documented_converged_from(errors[1]) is None

    (row,) = report_table((out / "report.md").read_text())
    assert column(row, "runs") == "2"
    assert column(row, "converged") == "1 (50 %)"
    assert column(row, "lucky dips") == "1"
    assert float(column(row, "median iteration it stays")) == 11


# ---- scilc learn: a state is written atomically --------------------------------------
def learn_ok(*args) -> None:
    status = learn([str(a) for a in args])
    assert status == 0, args


def learn_folder(tmp_path) -> tuple[Path, Path]:
    """A learning folder (Td = 2 s) with one trial added; and a second trial."""
    folder = tmp_path / "learning"
    learn_ok("init", folder, "--desired-period-s", 2, "--learning-rates", "0.5,0.2")
    first, second = tmp_path / "first.csv", tmp_path / "second.csv"
    for path, scale in ((first, 1.0), (second, 0.5)):
        times = np.linspace(0.0, 2.1, 43)
        path.write_text(
            "time_s,u\n"
            + "".join(f"{float(t)!r},{float(scale * np.sin(3 * t))!r}\n" for t in times)
        )
    learn_ok("add", folder, first)
    return folder, second


def folder_files(folder: Path) -> dict:
    """Every file of the folder but the hidden ones (the lock, temporaries)."""
    return {
        str(path.relative_to(folder)): path.read_bytes()
        for path in sorted(folder.rglob("*"))
        if path.is_file() and not path.name.startswith(".")
    }


def played(folder: Path, tmp_path: Path) -> str:
    out = tmp_path / "played.csv"
    learn_ok("play", folder, "--period-s", 2.0, "--out", out, "--force")
    return out.read_text()


def test_a_state_write_that_fails_halfway_leaves_the_previous_state(
    tmp_path, monkeypatch, capsys
):
    """Kills: `learn add` writing states/NNN.npz in place (not beside, then
    renamed): a write that fails halfway (a full disk) left half an npz as
    the current state."""
    folder, second = learn_folder(tmp_path)
    before, signal_before = folder_files(folder), played(folder, tmp_path)
    written = []
    real_savez = np.savez

    def half_then_disk_full(file, *args, **kwargs):
        whole = io.BytesIO()
        real_savez(whole, *args, **kwargs)
        data = whole.getvalue()
        file.write(data[: len(data) // 2])
        file.flush()
        written.append(len(data))
        raise OSError(errno.ENOSPC, "No space left on device")

    with monkeypatch.context() as patch:
        patch.setattr(np, "savez", half_then_disk_full)
        capsys.readouterr()
        assert learn(["add", str(folder), str(second)]) == 2
    assert written, "the state was not written through np.savez"
    err = capsys.readouterr().err
    assert "No space left on device" in err and err.count("\n") == 1
    assert folder_files(folder) == before  # the previous state, whole
    assert learn(["show", str(folder)]) == 0
    assert "1 iteration(s)" in capsys.readouterr().out
    assert played(folder, tmp_path) == signal_before
    learn_ok("add", folder, second)  # and the next add commits
    assert "iteration 2 added" in capsys.readouterr().out


KILLED_INSIDE_THE_WRITE = """
import io, os, sys
import numpy as np
real_savez = np.savez
def half_then_killed(file, *args, **kwargs):
    whole = io.BytesIO()
    real_savez(whole, *args, **kwargs)
    data = whole.getvalue()
    file.write(data[: len(data) // 2])
    file.flush()
    os.fsync(file.fileno())
    os._exit(137)  # as kill -9: no cleanup of any kind
np.savez = half_then_killed
from scilc_drake.app.learn import main
sys.exit(main(sys.argv[1:]))
"""


def test_a_kill_inside_the_state_write_leaves_the_previous_state(tmp_path, capsys):
    """Kills: the state written in place, even one removed on an error: a
    process killed in the middle of writing the new state's bytes."""
    folder, second = learn_folder(tmp_path)
    before, signal_before = folder_files(folder), played(folder, tmp_path)
    killed = subprocess.run(
        [sys.executable, "-c", KILLED_INSIDE_THE_WRITE, "add", str(folder),
         str(second)], capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert killed.returncode == 137, killed.stderr
    assert folder_files(folder) == before
    capsys.readouterr()
    assert learn(["show", str(folder)]) == 0
    assert "1 iteration(s)" in capsys.readouterr().out
    assert played(folder, tmp_path) == signal_before
    learn_ok("add", folder, second)
    assert "iteration 2 added" in capsys.readouterr().out


# ---- scilc learn show: repairs a summary.json a kill left stale ----------------------
def test_show_repairs_a_stale_torn_or_missing_summary(tmp_path, capsys):
    """Kills: `learn show` not repairing summary.json (a kill between the
    state's commit and the summary's update left the summary of before)."""
    folder = tmp_path / "learning"
    learn_ok("init", folder, "--desired-period-s", 2, "--learning-rates", "0.5")
    summary_path = folder / "summary.json"
    stale = summary_path.read_text()  # as init wrote it: no iteration
    trial = tmp_path / "trial.csv"
    trial.write_text("time_s,u\n0.0,0.5\n1.0,-0.25\n2.0,0.0\n")
    learn_ok("add", folder, trial)
    current = json.loads(summary_path.read_text())
    assert len(current["iterations"]) == 1
    assert current["iterations"][0]["max_error"] == pytest.approx(0.5)  # by hand
    for damage in (stale, stale[: len(stale) // 2], None):
        if damage is None:
            summary_path.unlink()
        else:
            summary_path.write_text(damage)
        capsys.readouterr()
        assert learn(["show", str(folder)]) == 0
        assert "1 iteration(s)" in capsys.readouterr().out
        assert json.loads(summary_path.read_text()) == current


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


# ---- uses_seed: a noisy force sensor draws from the seed ------------------------------
def test_a_noisy_sensor_makes_table_one_runs_depend_on_the_seed(tmp_path, capsys):
    """Kills: uses_seed ignoring the force sensor's noise (Table I's periods
    are listed, so only the noise draws from the seed): the summary recorded
    seed null and --seed was refused."""
    scenario = tmp_path / "noisy.yaml"
    scenario.write_text(
        "periods: {schedule: table1}\n"
        "disturbances:\n"
        "  force_sensor: {enabled: true, noise_std_n: [0.05, 0.05], rate_hz: 20.0}\n"
    )
    summaries = {}
    for seed in (3, 4):
        out = tmp_path / f"seed{seed}"
        status, _, err = run_cli(
            ["sim2", "--scenario", scenario, "--seed", seed, "--iterations", 1,
             "--out", out, "--quiet"], capsys,
        )  # fmt: skip
        assert status == 0, err
        summaries[seed] = json.loads((out / "summary.json").read_text())
    assert summaries[3]["seed"] == 3 and summaries[4]["seed"] == 4
    assert summaries[3]["periods"] == "table1"
    (first,), (second,) = summaries[3]["iterations"], summaries[4]["iterations"]
    assert first["period"] == second["period"]  # Table I's, not drawn
    assert first["max_force"] != second["max_force"]  # the noise is the seed's


# ---- main: bad input is exit 2 and one line; a bug is exit 3 with its traceback ------
def test_an_internal_value_error_deep_in_a_run_is_a_bug(tmp_path, capsys, monkeypatch):
    """Kills: scilc's main catching ValueError (InputError is one) as bad input."""
    from scilc_drake.core.ilc import PeriodVaryingILC

    def broken(self, *args, **kwargs):
        raise ValueError("an internal mistake deep in the learning update")

    monkeypatch.setattr(PeriodVaryingILC, "update", broken)
    scenario = tmp_path / "fast.yaml"
    scenario.write_text(FAST_SIM1)
    status, _, err = run_cli(
        ["sim1", "--scenario", scenario, "--iterations", 2, "--out", tmp_path / "run",
         "--quiet"], capsys,
    )  # fmt: skip
    assert status == 3, err
    assert "Traceback" in err and "internal error" in err
    assert "an internal mistake deep in the learning update" in err
    # and bad input stays one line, exit 2
    status, _, err = run_cli(["sim1", "--iterations", -3], capsys)
    assert status == 2 and err.count("\n") == 1 and "Traceback" not in err, err


def test_an_internal_value_error_in_scilc_learn_is_a_bug(tmp_path, capsys, monkeypatch):
    """Kills: scilc learn's main catching ValueError as bad input."""
    import scilc_drake.app.learn as learn_module

    folder = tmp_path / "learning"
    learn_ok("init", folder, "--desired-period-s", 2, "--learning-rates", "0.5")
    capsys.readouterr()
    with monkeypatch.context() as patch:

        def broken(*args, **kwargs):
            raise ValueError("an internal mistake reading the state")

        patch.setattr(learn_module, "read_state", broken)
        assert scilc(["learn", "show", str(folder)]) == 3
    err = capsys.readouterr().err
    assert "Traceback" in err and "internal error" in err
    assert "an internal mistake reading the state" in err
    assert scilc(["learn", "show", str(tmp_path / "nowhere")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert "is not a learning folder" in err
