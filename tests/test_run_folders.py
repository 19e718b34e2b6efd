"""The folders the commands write (sim1, sim2, reproduce, robustness, sweep):
the lock (no link, no FIFO, the process holding it named), what --force may
remove (only what scilc wrote, never a folder of another kind), --resume
(checkpoints checked, extended, copied to a new folder, a damaged summary
repaired), and output files never put inside another scilc folder.
"""

import json
import subprocess
import time

import numpy as np
import pytest

from tests.helpers import SCILC, expect_bad_input, finished_run, run_cli


@pytest.mark.parametrize(
    "damage, fragment",
    [
        ("checkpoint.npz", "checkpoint.npz is unreadable"),
        ("iterations/001.npz", "001.npz is unreadable"),
    ],
)
def test_a_damaged_file_is_named_on_resume(tmp_path, capsys, damage, fragment):
    out = finished_run(tmp_path, capsys)
    path = out / damage
    path.write_bytes(path.read_bytes()[: len(path.read_bytes()) // 2])  # truncated
    expect_bad_input(["sim1", "--resume", out], capsys, fragment)


def test_resume_refuses_a_scenario_edited_after_the_checkpoint(tmp_path, capsys):
    out = finished_run(tmp_path, capsys)
    scenario = out / "scenario.yaml"
    text = scenario.read_text()
    assert "\n  method: stretch\n" in text  # ilc.method
    scenario.write_text(
        text.replace("\n  method: stretch\n", "\n  method: zero-fill\n")
    )
    expect_bad_input(["sim1", "--resume", out], capsys, "was changed after the run")


# ---- a run folder belongs to one run ----------------------------------------
def test_a_folder_holding_a_run_is_not_overwritten_without_force(tmp_path, capsys):
    out = finished_run(tmp_path, capsys)
    before = (out / "summary.json").read_bytes()
    expect_bad_input(
        ["sim1", "--iterations", "1", "--out", out], capsys, "holds another run"
    )
    assert (out / "summary.json").read_bytes() == before  # nothing lost
    args = ["sim1", "--iterations", "1", "--out", out, "--force", "--quiet"]
    assert run_cli(args, capsys)[0] == 0
    assert len(json.loads((out / "summary.json").read_text())["iterations"]) == 1
    assert sorted(p.name for p in (out / "iterations").iterdir()) == ["001.npz"]


def test_two_runs_cannot_write_one_folder_at_once(tmp_path):
    out = tmp_path / "shared"
    first = subprocess.Popen(
        [*SCILC, "sim1", "--iterations", "2000", "--out", str(out), "--quiet"]
    )
    try:
        deadline = time.monotonic() + 60
        while not (out / "summary.json").exists() and time.monotonic() < deadline:
            time.sleep(0.02)
        second = subprocess.run(
            [*SCILC, "sim1", "--iterations", "2", "--out", str(out), "--force"],
            capture_output=True,
            text=True,
        )
        assert first.poll() is None, "the first run ended before the second started"
        assert second.returncode == 2, second.stderr
        assert "being written by another scilc command" in second.stderr
        assert str(first.pid) in second.stderr
    finally:
        first.kill()
        first.wait()


def test_an_empty_output_folder_name_is_refused(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    expect_bad_input(["sim1", "--iterations", "1", "--out", ""], capsys, "needs a name")
    assert list(tmp_path.iterdir()) == []


def test_resume_with_more_iterations_extends_to_the_unbroken_numbers(tmp_path, capsys):
    short = finished_run(tmp_path, capsys, iterations=2)
    assert (
        run_cli(["sim1", "--resume", short, "--iterations", "4", "--quiet"], capsys)[0]
        == 0
    )
    whole = tmp_path / "whole"
    assert (
        run_cli(["sim1", "--iterations", "4", "--out", whole, "--quiet"], capsys)[0]
        == 0
    )
    assert (short / "summary.json").read_bytes() == (
        whole / "summary.json"
    ).read_bytes()
    with (
        np.load(short / "trajectories.npz") as a,
        np.load(whole / "trajectories.npz") as b,
    ):
        assert sorted(a.files) == sorted(b.files)
        for key in a.files:
            np.testing.assert_array_equal(a[key], b[key])
    expect_bad_input(
        ["sim1", "--resume", short, "--iterations", "3"], capsys, "would drop some"
    )


def test_the_checkpoint_does_not_grow_with_the_run(tmp_path, capsys):
    # It held every iteration's arrays and was rewritten (compressed) after each
    # one, so a run slowed with every iteration; now it holds the learner's state.
    sizes = {}
    for iterations in (2, 8):
        out = tmp_path / f"run{iterations}"
        args = ["sim1", "--iterations", str(iterations), "--out", out, "--quiet"]
        assert run_cli(args, capsys)[0] == 0
        sizes[iterations] = (out / "checkpoint.npz").stat().st_size
        assert len(list((out / "iterations").glob("*.npz"))) == iterations
    assert sizes[8] < 1.1 * sizes[2], sizes
