"""`scilc sweep`: specs, tables, resume, and a real Dask cluster."""

import json
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from scilc_drake.core.errors import InputError
from scilc_drake.core.metrics import run_metrics
from scilc_drake.studies import engine, sweep
from scilc_drake.studies.cells import cell_problem, run_cell, tasks_of
from scilc_drake.studies.folders import SweepFolder
from scilc_drake.studies.report import converged_from
from scilc_drake.studies.spec import cell_scenario
from scilc_drake.studies.spec_fields import axis_form, normalize_value
from scilc_drake.studies.tables import table_rows
from tests.helpers import (
    FAST_SIM1,
    ONE_CELL,
    one_line_exit_2,
    read_csv,
    run_cli,
    spec_file,
)

SCILC = [sys.executable, "-m", "scilc_drake.app.cli"]


ONE_SEED = "simulation: sim1\naxes:\n  seed: [0]\n"
SMALL = """\
simulation: sim1
set: {iterations: 4}
axes:
  method: [stretch, zero-fill]
  seed: {range: [0, 3]}
"""


# ---- the spec --------------------------------------------------------------------
def test_a_spec_crosses_its_axes_in_order(tmp_path):
    spec = sweep.load_spec(spec_file(tmp_path, SMALL))
    cells = spec.cells()
    assert len(cells) == 6
    assert cells[0] == {"method": "stretch", "seed": 0}
    assert cells[3] == {"method": "zero-fill", "seed": 0}
    assert len({spec.cell_key(c) for c in cells}) == 6
    assert spec.fixed == {"iterations": 4}


def test_an_int_for_a_float_field_is_the_same_cell(tmp_path):
    a = sweep.load_spec(
        spec_file(tmp_path, "simulation: sim1\naxes:\n  period_std_s: [1]\n")
    )
    b = sweep.load_spec(
        spec_file(
            tmp_path, "simulation: sim1\naxes:\n  period_std_s: [1.0]\n", "b.yaml"
        )
    )
    assert a.cell_key(a.cells()[0]) == b.cell_key(b.cells()[0])


def test_linspace_and_dotted_fields(tmp_path):
    text = (
        "simulation: sim2\nset: {periods: gaussian, force_sensor.enabled: true}\naxes:\n"
        "  period_std_s: {linspace: [0, 2, 5]}\n  force_sensor.rate_hz: [100, 200]\n"
    )
    spec = sweep.load_spec(spec_file(tmp_path, text))
    assert spec.axes["period_std_s"] == [0.0, 0.5, 1.0, 1.5, 2.0]
    scenario = cell_scenario(spec, spec.cells()[-1])
    assert (
        scenario.disturbances.force_sensor.rate_hz == 200.0
        and scenario.periods.schedule.std_s == 2.0
    )


@pytest.mark.parametrize(
    "text, fragment",
    [
        (
            "simulation: sim1\naxes:\n  bogus: [1]\n",
            "'bogus' is not a field of the sim1",
        ),
        (
            "simulation: sim1\naxes:\n  task_space: [xy]\n",
            "'task_space' is a field of sim2, not of sim1",
        ),
        ("simulation: sim1\naxes:\n  iterations: [3.5]\n", "3.5 is not an integer"),
        ("simulation: sim1\naxes:\n  period_std_s: [fast]\n", "'fast' is not a number"),
        ("simulation: sim1\naxes:\n  method: []\n", "axis method is empty"),
        ("simulation: sim1\naxes:\n  seed: {range: [3, 3]}\n", "axis seed is empty"),
        (
            "simulation: sim1\naxes:\n  method: [nope]\n",
            "unknown ilc.method 'nope'",
        ),
        ("simulation: sim1\naxes: {}\n", "axes must name at least one field"),
        ("simulation: sim3\naxes:\n  seed: [1]\n", "simulation must be one of"),
        ("simulation: sim1\nextra: 1\naxes:\n  seed: [1]\n", "unknown key 'extra'"),
        ("simulation: sim2\naxes:\n  seed: [1, 2]\n", "seed would be ignored"),
        ("simulation: sim1\naxes:\n  seed: [1, 1]\n", "repeats a value"),
        ("simulation: sim1\naxes:\n  human_path: [1]\n", "field of sim2"),
        ("simulation: sim1\naxes:\n  seed: [1\n", "expected ',' or ']'"),
        (f"{ONE_SEED}files: {{a.png: {{draw: nope}}}}\n", "draw must be one of"),
        (
            f"{ONE_SEED}files: {{../a.png: {{draw: summaries}}}}\n",
            "files: ../a.png is not a file name the study may write",
        ),
        (
            f"{ONE_SEED}files: {{a.png: {{draw: summaries, x: 1}}}}\n",
            "unexpected keyword argument 'x'",
        ),
        (
            f"{ONE_SEED}report: {{template: nope.md}}\n",
            "report template nope.md: No such file",
        ),
        (f"{ONE_SEED}report: {{template: bad.md}}\n", "the study has no run '0_1'"),
        (f"{ONE_SEED}report: {{template: bad2.md}}\n", "runs table has no 'nope'"),
        (f"{ONE_SEED}metrics: [tail_ratio, nope]\n", "unknown metric 'nope'"),
    ],
)
def test_bad_specs_are_one_line_and_exit_2(tmp_path, capsys, text, fragment):
    path = spec_file(tmp_path, text)
    (tmp_path / "bad.md").write_text("{{ 0_1.tail_ratio }}\n")  # seed 1: not in it
    (tmp_path / "bad2.md").write_text("{{ 0.nope }}\n")
    out = tmp_path / "out"
    code, _, err = run_cli(["sweep", path, "--out", out], capsys)
    assert code == 2
    assert err.count("\n") == 1 and "Traceback" not in err
    assert fragment in err
    assert not (out / "runs.csv").exists()


def run_row(errors: list[float]) -> dict:
    """The runs-table metrics of a run with these max_errors."""
    return run_metrics([{"max_error": e} for e in errors])


def test_a_lucky_dip_is_not_convergence():
    metrics = run_row([1.0, 0.04, 0.4, 0.3, 0.45])
    assert metrics["iterations_to_5pct"] == 2
    assert metrics["stays_below_5pct_from"] is None
    metrics = run_row([1.0, 0.5, 0.04, 0.2, 0.03, 0.02])
    assert (metrics["iterations_to_5pct"], metrics["stays_below_5pct_from"]) == (3, 5)


# ---- running ---------------------------------------------------------------------
def in_process_rows(spec):
    """The same cells run one after another in this process (no Dask)."""
    results = {}
    for task in tasks_of(spec):
        results[task["key"]] = run_cell(task)
    return table_rows(spec, results)


def read_rows(out: Path, name: str) -> list[dict]:
    import pyarrow.parquet as pq

    return pq.read_table(out / f"{name}.parquet").to_pylist()


def test_a_local_sweep_gives_the_in_process_numbers_and_resumes(tmp_path, capsys):
    path = spec_file(tmp_path, SMALL)
    out = tmp_path / "out"
    code, _, err = run_cli(["sweep", path, "--out", out, "--workers", "2"], capsys)
    assert code == 0, err
    spec = sweep.load_spec(path)
    iterations, runs = in_process_rows(spec)
    assert read_rows(out, "iterations") == iterations
    assert read_rows(out, "runs") == runs
    assert len(iterations) == 6 * 4
    header = (out / "runs.csv").read_text().splitlines()[0]
    assert header == (
        '"method","seed","iterations_to_5pct","stays_below_5pct_from","tail_ratio",'
        '"final_max_error","iterations","status","message"'
    )
    report = (out / "report.md").read_text()
    assert "| stretch | 3 |" in report and (out / "convergence.png").is_file()
    # the same command again runs nothing; a grown axis runs only the new cells
    code, _, err = run_cli(["sweep", path, "--out", out, "--workers", "1"], capsys)
    assert code == 0 and "6 already done" in err and "0 to run" in err
    path.write_text(SMALL.replace("range: [0, 3]", "range: [0, 4]"))
    code, _, err = run_cli(["sweep", path, "--out", out, "--workers", "1"], capsys)
    assert code == 0 and "6 already done" in err and "2 to run" in err
    assert len(read_rows(out, "runs")) == 8


def test_a_cell_that_diverges_is_recorded_not_fatal(tmp_path, capsys):
    text = (
        "simulation: sim1\nset: {iterations: 6}\naxes:\n"
        "  divergence_max_error: [1.0e-3, 100.0]\n"
    )
    out = tmp_path / "out"
    code, _, err = run_cli(["sweep", spec_file(tmp_path, text), "--out", out,
                            "--workers", "1"], capsys)  # fmt: skip
    assert code == 0, err
    runs = read_rows(out, "runs")
    assert [r["status"] for r in runs] == ["diverged", "ok"]
    assert "exceeds the scenario's divergence_max_error" in runs[0]["message"]


def test_a_folder_holding_another_sweep_is_refused_and_kept(tmp_path, capsys):
    out = tmp_path / "out"
    first = spec_file(
        tmp_path, "simulation: sim1\nset: {iterations: 2}\naxes:\n  seed: [0]\n"
    )
    assert run_cli(["sweep", first, "--out", out, "--workers", "1"], capsys)[0] == 0
    before = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    other = spec_file(
        tmp_path, "simulation: sim1\nset: {iterations: 2}\naxes:\n  method: [stretch]\n",
        "other.yaml",
    )  # fmt: skip
    code, _, err = run_cli(["sweep", other, "--out", out], capsys)
    assert code == 2 and "holds a sim1 sweep over seed" in err
    assert {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()} == before
    run_folder = tmp_path / "run"
    assert run_cli(["sim1", "--iterations", "1", "--out", run_folder, "--quiet"],
                   capsys)[0] == 0  # fmt: skip
    code, _, err = run_cli(["sweep", other, "--out", run_folder], capsys)
    assert code == 2 and "is a scilc run folder, not a sweep folder" in err
    assert (run_folder / "summary.json").is_file()


def test_an_unreachable_scheduler_is_one_line_within_seconds(
    tmp_path, capsys, monkeypatch
):
    with socket.socket() as probe:  # a port nothing listens on
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    import distributed.comm

    from scilc_drake.studies.engine import CONNECT_TIMEOUT_S

    attempts = []  # the timeout of each connection attempt
    connect = distributed.comm.connect

    async def bounded_connect(address, timeout=None, **kwargs):
        attempts.append(timeout)
        assert timeout is not None, "an unbounded connection attempt"
        return await connect(address, timeout=timeout, **kwargs)

    monkeypatch.setattr(distributed.comm, "connect", bounded_connect)
    out = tmp_path / "out"
    code, _, err = run_cli(
        ["sweep", spec_file(tmp_path, SMALL), "--out", out, "--scheduler",
         f"tcp://127.0.0.1:{port}"], capsys,
    )  # fmt: skip
    assert code == 2 and "cannot reach the Dask scheduler" in err
    assert f"within {CONNECT_TIMEOUT_S:g} s" in err
    assert attempts == [CONNECT_TIMEOUT_S]  # one attempt, bounded
    assert not (out / "sweep.json").exists()


# ---- a real cluster --------------------------------------------------------------
def _start(args, **kwargs):
    return subprocess.Popen(
        args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        start_new_session=True, **kwargs,
    )  # fmt: skip


def _stop(process):
    if process.poll() is None:
        os.killpg(process.pid, signal.SIGTERM)
        try:
            process.wait(20)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()


def test_a_sweep_on_a_dask_scheduler_and_two_workers(tmp_path, capsys):
    """`dask scheduler` and `dask worker` processes on localhost (ephemeral
    ports), the sweep sent with --scheduler; its tables equal the same cells run
    in this process."""
    scheduler_file = tmp_path / "scheduler.json"
    scheduler = _start([sys.executable, "-m", "distributed.cli.dask_scheduler",
                        "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                        "--scheduler-file", str(scheduler_file)])  # fmt: skip
    workers = []
    try:
        deadline = time.monotonic() + 60
        while not scheduler_file.is_file() and time.monotonic() < deadline:
            time.sleep(0.2)
        address = json.loads(scheduler_file.read_text())["address"]
        for _ in range(2):
            workers.append(
                _start([sys.executable, "-m", "distributed.cli.dask_worker", address,
                        "--nthreads", "1", "--no-dashboard", "--host", "127.0.0.1"])
            )  # fmt: skip
        from distributed import Client

        with Client(address, timeout="30s") as client:
            client.wait_for_workers(2, timeout=60)
        path = spec_file(tmp_path, SMALL)
        out = tmp_path / "out"
        code, _, err = run_cli(["sweep", path, "--out", out, "--scheduler", address],
                               capsys)  # fmt: skip
        assert code == 0, err
        spec = sweep.load_spec(path)
        iterations, runs = in_process_rows(spec)
        assert read_rows(out, "iterations") == iterations
        assert read_rows(out, "runs") == runs
        assert "with 2 worker process(es)" in (out / "report.md").read_text()
    finally:
        for process in [*workers, scheduler]:
            _stop(process)


def test_a_killed_sweep_resumes_with_only_the_missing_cells(tmp_path):
    text = SMALL.replace("iterations: 4", "iterations: 12").replace(
        "range: [0, 3]", "range: [0, 5]"
    )
    path = spec_file(tmp_path, text)
    out = tmp_path / "killed"
    client = _start([*SCILC, "sweep", str(path), "--out", str(out), "--workers", "1",
                     "--quiet"])  # fmt: skip
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            done = (
                list((out / "cells").glob("*.json")) if (out / "cells").is_dir() else []
            )
            if len(done) >= 3:
                break
            time.sleep(0.05)
        os.kill(client.pid, signal.SIGKILL)  # the client, hard
        client.wait()
    finally:
        try:
            os.killpg(client.pid, signal.SIGKILL)  # and its worker processes
        except ProcessLookupError:
            pass
    finished = len(list((out / "cells").glob("*.json")))
    assert 3 <= finished < 10
    again = subprocess.run(
        [*SCILC, "sweep", str(path), "--out", str(out), "--workers", "1"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert again.returncode == 0, again.stderr
    assert f"{finished} already done" in again.stderr
    assert f"{10 - finished} to run" in again.stderr
    whole = tmp_path / "whole"
    unbroken = subprocess.run(
        [*SCILC, "sweep", str(path), "--out", str(whole), "--workers", "1", "--quiet"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert unbroken.returncode == 0, unbroken.stderr
    for name in ("runs.csv", "iterations.csv"):
        assert (out / name).read_bytes() == (whole / name).read_bytes()


def test_a_dip_at_the_end_is_not_convergence_either():
    late = {**run_row([1.0] + [0.5] * 17 + [0.04, 0.03])}
    assert late["stays_below_5pct_from"] == 19
    assert converged_from(late) is None  # 2 of the last 10
    early = run_row([1.0, 0.5] + [0.04] * 18)
    assert converged_from(early) == 3
    short = run_row([1.0, 0.5, 0.04, 0.03])
    assert converged_from(short) == 3  # the last half of a short run
    assert converged_from(run_row([1.0, 0.5, 0.3, 0.04])) is None


# ---- run smaller: --only, --iterations -------------------------------------------
def test_only_and_iterations_run_part_of_a_sweep_and_the_rest_resumes(tmp_path, capsys):
    path = spec_file(tmp_path, SMALL)
    out = tmp_path / "out"
    small = ["sweep", path, "--out", out, "--workers", "1", "--iterations", "2"]
    code, _, err = run_cli([*small, "--only", "method=zero-fill", "--only",
                            "seed=0,2"], capsys)  # fmt: skip
    assert code == 0, err
    runs = read_rows(out, "runs")
    assert [(r["method"], r["seed"], r["iterations"]) for r in runs] == [
        ("zero-fill", 0, 2), ("zero-fill", 2, 2),
    ]  # fmt: skip
    # the whole grid at the same size: the same study, only the rest runs
    code, _, err = run_cli(small, capsys)
    assert code == 0 and "2 already done" in err and "4 to run" in err
    assert len(read_rows(out, "runs")) == 6
    # a part run again: nothing to run, and the tables keep the whole study
    code, _, err = run_cli([*small, "--only", "method=stretch"], capsys)
    assert code == 0 and "3 already done" in err and "0 to run" in err
    assert len(read_rows(out, "runs")) == 6
    assert "6 of 6 cells finished" in (out / "report.md").read_text()
    # another number of iterations is another study (its cells' scenario)
    code, _, err = run_cli(small[:-1] + ["3"], capsys)
    assert code == 2 and "of another study" in err


@pytest.mark.parametrize(
    "options, fragment",
    [
        (["--only", "seed=7"], "'7' is not a value of axis seed (its values: 0, 1, 2)"),
        (["--only", "law=eq27"], "the study has no axis 'law' (its axes: method, seed)"),
        (["--only", "seed=0", "--only", "seed=1"], "--only seed=... is given twice"),
        (["--only", "seed"], "--only needs AXIS=VALUE[,VALUE...], got 'seed'"),
        (["--iterations", "0"], "must be >= 1"),
    ],
)  # fmt: skip
def test_a_bad_only_or_iterations_is_one_line_and_exit_2(tmp_path, capsys, options,
                                                          fragment):  # fmt: skip
    out = tmp_path / "out"
    code, _, err = run_cli(["sweep", spec_file(tmp_path, SMALL), "--out", out,
                            *options], capsys)  # fmt: skip
    assert code == 2, err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert fragment in err, err
    assert not out.exists()


def test_iterations_is_refused_when_it_is_an_axis(tmp_path, capsys):
    text = "simulation: sim1\naxes:\n  iterations: [2, 3]\n"
    code, _, err = run_cli(["sweep", spec_file(tmp_path, text), "--out",
                            tmp_path / "out", "--iterations", "4"], capsys)  # fmt: skip
    assert code == 2 and "iterations is an axis of the study" in err


def test_a_spec_naming_other_metrics_still_gets_its_report(tmp_path, capsys):
    # the report's statistics need iterations_to_5pct, stays_below_5pct_from,
    # tail_ratio and iterations: a spec listing other metrics crashed it
    text = (
        "simulation: sim1\nset: {iterations: 2}\nmetrics: [final_max_error]\n"
        "axes:\n  seed: [0]\n"
    )
    out = tmp_path / "out"
    code, _, err = run_cli(["sweep", spec_file(tmp_path, text), "--out", out,
                            "--workers", "1"], capsys)  # fmt: skip
    assert code == 0, err
    (run,) = read_rows(out, "runs")
    assert run["final_max_error"] > 0 and run["iterations"] == 2
    assert "| runs |" in (out / "report.md").read_text()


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


def test_sweep_and_engine_errors_are_input_errors():
    assert issubclass(sweep.SweepError, InputError)
    assert issubclass(engine.EngineError, InputError)


# ---- one study per folder; --force removes only a sweep's files -------------
def test_force_never_clears_a_folder_that_is_not_a_sweeps(tmp_path, capsys):
    out = tmp_path / "mine"
    (out / ".ssh").mkdir(parents=True)
    (out / ".ssh" / "keep").write_text("key")
    (out / "notes.txt").write_text("notes")
    code, _, err = run_cli(
        ["sweep", spec_file(tmp_path, ONE_CELL), "--out", out, "--force"], capsys
    )
    one_line_exit_2(code, err, "holds other files (.ssh, notes.txt) and no sweep.json")
    assert (out / ".ssh" / "keep").read_text() == "key"
    assert (out / "notes.txt").read_text() == "notes"
    assert sorted(p.name for p in out.iterdir() if p.name != ".lock") == [
        ".ssh",
        "notes.txt",
    ]


def test_one_study_per_folder_and_force_removes_only_the_sweeps_files(tmp_path, capsys):
    base = tmp_path / "base.yaml"
    base.write_text("iterations: 2\nilc: {method: stretch}\n")
    first = spec_file(
        tmp_path, "simulation: sim1\nscenario: base.yaml\naxes:\n  method: [stretch]\n"
    )
    key = sweep.load_spec(first).cell_key({"method": "stretch"})
    out = tmp_path / "out"
    code, _, err = run_cli(["sweep", first, "--out", out, "--workers", "1"], capsys)
    assert code == 0, err
    assert (out / "cells" / f"{key}.json").is_file()
    # an edited base scenario is another study: other cell keys, refused here
    base.write_text("iterations: 3\nilc: {method: stretch}\n")
    edited = sweep.load_spec(first)
    assert edited.cell_key({"method": "stretch"}) != key
    assert (
        edited.identity()["study"]
        != json.loads((out / "sweep.json").read_text())["study"]
    )
    before = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    code, _, err = run_cli(["sweep", first, "--out", out], capsys)
    one_line_exit_2(code, err, "holds a sim1 sweep over method of another study")
    # so is another set with the same axis names
    other_set = spec_file(
        tmp_path, ONE_CELL.replace("iterations: 2", "iterations: 3"), "other.yaml"
    )
    code, _, err = run_cli(["sweep", other_set, "--out", out], capsys)
    one_line_exit_2(code, err, "of another study")
    assert {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()} == before
    # --force replaces the sweep's own files and nothing else
    (out / "notes.txt").write_text("notes")
    (out / ".ssh").mkdir()
    (out / ".ssh" / "keep").write_text("key")
    (out / "cells" / "mine.txt").write_text("mine")
    code, _, err = run_cli(
        ["sweep", other_set, "--out", out, "--workers", "1", "--force"], capsys
    )
    assert code == 0, err
    assert (out / "notes.txt").read_text() == "notes"
    assert (out / ".ssh" / "keep").read_text() == "key"
    assert (out / "cells" / "mine.txt").read_text() == "mine"
    assert not (out / "cells" / f"{key}.json").exists()
    new_key = sweep.load_spec(other_set).cell_key({"method": "stretch"})
    assert len(json.loads((out / "cells" / f"{new_key}.json").read_text())[
        "iterations"]) == 3  # fmt: skip
    assert "1 of 1 cells finished" in (out / "report.md").read_text()


def test_a_changed_axis_value_resumes_in_the_same_folder(tmp_path):
    """The identity leaves out the axis values: the same study with more (or
    other) values is the same folder; the cells are keyed by their values."""
    a = sweep.load_spec(spec_file(tmp_path, ONE_CELL))
    b = sweep.load_spec(
        spec_file(tmp_path, ONE_CELL.replace("[stretch]", "[stretch, zero-fill]"), "b")
    )
    assert a.identity() == b.identity()
    assert a.cell_key({"method": "stretch"}) == b.cell_key({"method": "stretch"})


# ---- duplicate keys -------------------------------------------------------------
def test_a_duplicate_key_in_a_spec_is_refused(tmp_path, capsys):
    text = (
        "simulation: sim1\nset: {iterations: 2}\naxes:\n  method: [stretch]\n"
        "  method: [zero-fill]\n"
    )
    out = tmp_path / "out"
    code, _, err = run_cli(["sweep", spec_file(tmp_path, text), "--out", out], capsys)
    one_line_exit_2(code, err, "duplicate key 'method' at line 5")
    assert not out.exists()


# ---- cell files read back are checked ---------------------------------------
def read_back_cells(tmp_path, axes: str, cell_files):
    """A sim1 sweep folder over ``axes`` whose cells/ holds ``cell_files(tasks,
    good)`` ({key: file text}; good: a real finished cell of the first task),
    read back: (the spec, its tasks, the cells found good, the damaged ones)."""
    text = f"simulation: sim1\nset: {{iterations: 2}}\naxes:\n{axes}"
    spec = sweep.load_spec(spec_file(tmp_path, text))
    tasks = tasks_of(spec)
    good = run_cell(tasks[0])
    assert cell_problem(good, tasks[0]["key"], tasks[0]["values"], spec) is None
    out = tmp_path / "out"
    cells = out / "cells"
    cells.mkdir(parents=True)
    (out / "sweep.json").write_text(json.dumps(spec.identity()))
    for key, text in cell_files(tasks, good).items():
        (cells / f"{key}.json").write_text(text)
    folder = SweepFolder(out, spec)
    try:
        found, bad = folder.done()
    finally:
        folder.release()
    return spec, tasks, found, bad


def damaged(good: dict, task: dict, **changes) -> dict:
    """``good`` as ``task``'s cell, with ``changes`` (a None value: left out)."""
    result = {**good, "key": task["key"], "values": task["values"], **changes}
    return {k: v for k, v in result.items() if v is not None}


def test_damaged_cell_files_are_rerun_never_counted(tmp_path):
    def cell_files(tasks, good):
        record = good["iterations"][0]
        files = {
            tasks[0]["key"]: good,
            tasks[1]["key"]: damaged(good, tasks[1], iterations=[]),  # 'ok', none
            tasks[2]["key"]: {"key": tasks[2]["key"]},  # parses, lacks fields
            tasks[3]["key"]: damaged(
                good, tasks[3], iterations=[{**record, "max_error": math.nan}, record]
            ),
            tasks[4]["key"]: damaged(good, tasks[4], values=tasks[0]["values"]),
        }
        texts = {key: json.dumps(result) for key, result in files.items()}
        return {**texts, tasks[5]["key"]: "{not json"}

    axes = "  method: [stretch, zero-fill]\n  divergence_max_error: [100.0, 200.0, 300.0]\n"
    spec, tasks, found, bad = read_back_cells(tmp_path, axes, cell_files)
    assert list(found) == [tasks[0]["key"]]
    assert len(bad) == 5
    reasons = " ".join(bad)
    for reason in ("'ok' with 0 of 2 iterations", "no values", "max_error is not a "
                   "finite", "its values are not its key's"):  # fmt: skip
        assert reason in reasons, reasons
    iterations, runs = table_rows(spec, found)
    assert len(runs) == 1 and len(iterations) == 2


def test_a_tampered_cell_is_run_again(tmp_path, capsys):
    path = spec_file(tmp_path, ONE_CELL)
    spec = sweep.load_spec(path)
    (task,) = tasks_of(spec)
    out = tmp_path / "out"
    (out / "cells").mkdir(parents=True)
    (out / "sweep.json").write_text(json.dumps(spec.identity()))
    tampered = {"key": task["key"], "values": task["values"], "status": "ok",
                "message": "", "iterations": [], "wall_s": 0.0}  # fmt: skip
    (out / "cells" / f"{task['key']}.json").write_text(json.dumps(tampered))
    code, _, err = run_cli(["sweep", path, "--out", out, "--workers", "1"], capsys)
    assert code == 0, err
    assert "0 already done" in err and "1 to run" in err
    cell = json.loads((out / "cells" / f"{task['key']}.json").read_text())
    assert [r["iteration"] for r in cell["iterations"]] == [1, 2]


# ---- sizes bounded before anything is made -----------------------------------
def test_too_many_cells_are_refused_before_any_is_made(tmp_path, capsys, monkeypatch):
    from scilc_drake.studies import loading

    made = []  # the axes whose values were made (a list of 10**12 for memory_m)
    axis_form = loading.axis_form

    def counted_only(name, given):
        count, make = axis_form(name, given)

        def making():
            made.append(name)
            raise AssertionError(f"axis {name}'s values were made")

        return count, making

    monkeypatch.setattr(loading, "axis_form", counted_only)
    text = (
        "simulation: sim1\naxes:\n  method: [stretch, zero-fill]\n"
        "  memory_m: {range: [1, 1000000000000]}\n"
    )
    code, _, err = run_cli(
        ["sweep", spec_file(tmp_path, text), "--out", tmp_path / "out"], capsys
    )
    one_line_exit_2(
        code, err, "give 1,999,999,999,998 cells (method 2 x memory_m "
        "999,999,999,999); at most 100,000 in one sweep",
    )  # fmt: skip
    assert made == []  # counted, not made


@pytest.mark.parametrize(
    "arguments",
    [[0, 10], [3, 3], [5, 0], [0, 10, 3], [10, 0, -3], [0, 10, -1], [-7, 8, 4]],
)
def test_a_range_axis_is_counted_as_python_counts_it(arguments):
    count, make = axis_form("x", {"range": arguments})
    assert count == len(range(*arguments)) == len(make())


def test_integers_are_bounded_to_64_bits():
    assert normalize_value("memory_m", int, 2**63 - 1) == 2**63 - 1
    for value in (2**63, -(2**63) - 1, 10**30):
        with pytest.raises(sweep.SweepError, match="out of range"):
            normalize_value("memory_m", int, value)
    with pytest.raises(sweep.SweepError, match="out of range"):
        normalize_value("x", list[int], [1, 2**64])


def test_a_huge_spec_file_is_refused_before_it_is_read(tmp_path, capsys):
    path = tmp_path / "huge.yaml"
    with path.open("wb") as stream:
        stream.truncate(5 * 10**6)  # sparse: no disk
    code, _, err = run_cli(["sweep", path, "--out", tmp_path / "out"], capsys)
    one_line_exit_2(code, err, "5,000,000 bytes; a sweep spec has at most")


def test_cell_files_damaged_in_subtler_ways_are_rerun(tmp_path):
    """A bool iteration number, a non-finite wall_s, a measure that is not a
    number, a JSON nested past the recursion limit."""

    def cell_files(tasks, good):
        first, second = good["iterations"]
        return {
            tasks[0]["key"]: json.dumps(good),
            tasks[1]["key"]: json.dumps(
                damaged(
                    good, tasks[1], iterations=[{**first, "iteration": True}, second]
                )
            ),
            tasks[2]["key"]: json.dumps(damaged(good, tasks[2], wall_s=math.nan)),
            tasks[3]["key"]: json.dumps(
                damaged(
                    good, tasks[3], iterations=[{**first, "phase_error_s": "x"}, second]
                )
            ),
            tasks[4]["key"]: "[" * 100_000 + "]" * 100_000,
        }

    axes = "  divergence_max_error: [100.0, 200.0, 300.0, 400.0, 500.0]\n"
    _, tasks, found, bad = read_back_cells(tmp_path, axes, cell_files)
    assert list(found) == [tasks[0]["key"]]
    assert len(bad) == 4, bad
