"""Defects of the simulation commands, one test each (each failed before its fix), by class.

Classes: (1) a cost that explodes (steps, memory) is refused before anything
is allocated; (2) every file read back is validated and named; (3) a run
folder is owned by one run at a time and never silently replaced; (4) options
the scenario would ignore are errors, and the summary says what was used;
(5) outputs are checked before simulating.
"""

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from tests.helpers import expect_bad_input, run_cli, scenario_file

SCILC = [sys.executable, "-m", "scilc_drake.app.cli"]
REPO_URDF = Path(__file__).resolve().parent.parent / "urdf" / "two_link_arm.urdf"


@pytest.fixture
def runs_started(monkeypatch):
    """run_sim1 and run_sim2 replaced by a stand-in that records the call and
    fails it: a refusal "at once" comes before any diagram is built, any grid
    allocated or any trial simulated, so the list stays empty."""
    from scilc_drake.experiments import sim1, sim2

    started = []

    def run(*args, **kwargs):
        started.append(args)
        raise AssertionError("the run started: refused too late")

    monkeypatch.setattr(sim1, "run_sim1", run)
    monkeypatch.setattr(sim2, "run_sim2", run)
    return started


# ---- (1) costs that cannot fit: refused at once, with the number ---------------
@pytest.mark.parametrize(
    "simulation, text, fragment",
    [
        ("sim2", "periods: {desired_period_s: 1.0e9}\n", "integrator steps"),
        ("sim2", "periods: {desired_period_s: 1.0e6}\n", "integrator steps"),
        ("sim2", "controller: {constraint_rate: 1.0e9}\n", "fastest rate 1e+09"),
        ("sim1", "ilc: {grid_step_s: 1.0e-7}\n", "a grid of 1e+08 points"),
        ("sim1", "ilc: {sample_period_s: 1.0e-7}\n", "samples a trial"),
        ("sim2", "ilc: {sample_period_s: 100.0}\n", "fewer than 20 samples"),
        (
            "sim2",
            "robot: {start_joint_guess: [.nan, 0]}\n",
            "robot.start_joint_guess must be finite",
        ),
    ],
)
def test_a_scenario_that_cannot_run_is_refused_at_once(
    tmp_path, capsys, simulation, text, fragment, runs_started
):
    path = scenario_file(tmp_path, simulation, text)
    expect_bad_input(
        [simulation, "--scenario", path, "--out", tmp_path / "o"], capsys, fragment
    )
    assert runs_started == []  # refused from the numbers, before the run
    assert not (tmp_path / "o" / "summary.json").exists()


def test_a_huge_iteration_count_is_refused_with_the_memory_it_needs(tmp_path, capsys):
    expect_bad_input(
        ["sim1", "--iterations", "1000000000000", "--out", tmp_path / "o"],
        capsys,
        "1,000,000,000,000 iterations",
    )


# ---- (2) files read back: damaged ones are named --------------------------------
def finished_run(tmp_path, capsys, iterations=2) -> Path:
    out = tmp_path / "run"
    args = ["sim1", "--iterations", str(iterations), "--out", out, "--quiet"]
    assert run_cli(args, capsys)[0] == 0
    return out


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


# ---- (3) a run folder belongs to one run ----------------------------------------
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


# ---- (4) what the run used is what the summary says -----------------------------
def test_options_the_schedule_ignores_are_errors(tmp_path, capsys):
    listed = scenario_file(
        tmp_path, "sim2", "periods: {listed_s: [9.0, 10.0, 11.0]}\niterations: 3\n"
    )
    expect_bad_input(
        [
            "sim2",
            "--scenario",
            listed,
            "--periods",
            "gaussian",
            "--out",
            tmp_path / "a",
        ],
        capsys,
        "would be ignored",
    )
    expect_bad_input(
        ["sim2", "--seed", "3", "--out", tmp_path / "b"], capsys, "--seed has no effect"
    )


def test_the_summary_says_listed_periods_and_no_seed(tmp_path, capsys):
    listed = scenario_file(
        tmp_path, "sim1", "periods: {listed_s: [9.0, 11.0]}\niterations: 2\n"
    )
    out = tmp_path / "o"
    assert (
        run_cli(["sim1", "--scenario", listed, "--out", out, "--quiet"], capsys)[0] == 0
    )
    summary = json.loads((out / "summary.json").read_text())
    assert summary["periods"] == "listed" and summary["seed"] is None
    assert [r["period"] for r in summary["iterations"]] == [9.0, 11.0]


# ---- (5) outputs checked before simulating --------------------------------------
def test_a_folder_given_as_the_recording_is_refused_before_the_run(
    tmp_path, capsys, runs_started
):
    folder = tmp_path / "run.html"
    folder.mkdir()
    out = tmp_path / "o"
    expect_bad_input(
        ["sim2", "--iterations", "2", "--record", folder, "--out", out],
        capsys,
        "is a folder",
    )
    assert runs_started == []  # refused before any trial
    assert not (out / "summary.json").exists()


# ---- what a newcomer missed ------------------------------------------------------
def test_every_run_folder_gets_a_figure_and_plot_draws_one(tmp_path, capsys):
    from matplotlib import image

    out = finished_run(tmp_path, capsys, iterations=3)
    assert image.imread(out / "run.png").shape[1] > 800
    target = tmp_path / "again.png"
    assert run_cli(["plot", out, "--out", target], capsys)[0] == 0
    assert image.imread(target).shape == image.imread(out / "run.png").shape
    expect_bad_input(["plot", tmp_path / "nothing"], capsys, "holds no run")
    (out / "summary.json").write_text("{not json")
    expect_bad_input(["plot", out], capsys, "summary.json is unreadable")


def test_paths_in_a_scenario_are_relative_to_its_file(tmp_path, capsys, monkeypatch):
    folder = tmp_path / "setup"
    (folder / "arms").mkdir(parents=True)
    (folder / "arms" / "arm.urdf").write_text(REPO_URDF.read_text())
    scenario = folder / "mine.yaml"
    scenario.write_text(
        "iterations: 1\nperiods: {listed_s: [1.0]}\nrobot: {model: arms/arm.urdf}\n"
    )
    monkeypatch.chdir(tmp_path)  # not the scenario's folder
    assert (
        run_cli(["sim2", "--scenario", scenario, "--out", "o", "--quiet"], capsys)[0]
        == 0
    )
    saved = (tmp_path / "o" / "scenario.yaml").read_text()
    assert str(folder / "arms" / "arm.urdf") in saved  # absolute in the run's copy


def test_drake_warnings_follow_quiet(tmp_path):
    urdf = tmp_path / "arm.urdf"  # a tag Drake warns about
    urdf.write_text(
        REPO_URDF.read_text().replace(
            '<joint name="elbow" type="continuous">',
            '<joint name="elbow" type="continuous"><calibration rising="0.0"/>',
        )
    )
    scenario = scenario_file(
        tmp_path,
        "sim2",
        f"iterations: 1\nperiods: {{listed_s: [0.5]}}\nrobot: {{model: {urdf}}}\n",
    )
    common = [*SCILC, "sim2", "--scenario", str(scenario), "--force"]
    loud = subprocess.run(
        [*common, "--out", str(tmp_path / "a")], capture_output=True, text=True
    )
    quiet = subprocess.run(
        [*common, "--out", str(tmp_path / "b"), "--quiet"],
        capture_output=True,
        text=True,
    )
    assert loud.returncode == quiet.returncode == 0, loud.stderr + quiet.stderr
    assert "calibration" in loud.stderr  # Drake's warning, shown without --quiet
    assert quiet.stderr == ""


def test_progress_is_plain_lines_in_a_log(tmp_path):
    result = subprocess.run(
        [*SCILC, "sim1", "--iterations", "3", "--out", str(tmp_path / "o")],
        capture_output=True,
        text=True,
    )  # stderr is a pipe, not a terminal
    assert result.returncode == 0, result.stderr
    assert "\r" not in result.stderr
    lines = result.stderr.strip().splitlines()
    assert [line.split()[1] for line in lines] == ["1/3", "2/3", "3/3"], lines


def test_help_version_and_show_scenario_comments(capsys):
    import re

    from scilc_drake.app.cli import build_parser

    with pytest.raises(SystemExit):
        build_parser().parse_args(["--version"])
    assert re.match(r"scilc \d+\.\d+", capsys.readouterr().out)
    parser = build_parser()
    subcommands = parser._subparsers._group_actions[0].choices
    for name, sub in subcommands.items():
        assert sub.description, name
    sim2_help = subcommands["sim2"].format_help()
    for fragment in ("count", "integer", "x real time", "(file)"):
        assert fragment in sim2_help, fragment
    status, out, _ = run_cli(["show-scenario", "sim2", "--law", "eq27"], capsys)
    assert status == 0 and "\n  law: !Eq27 {}\n" in out  # ilc.law
    assert "  # the diagonal of K_h (N/m)" in out  # human's fields
    assert "  # the diagonals of K_p (N/m) and K_v (N s/m)" in out  # controller's
    assert "  # the frame welded to the world" in out  # robot's fields too
    expect_bad_input(  # Simulation I's laws learn from the error, not a force
        ["show-scenario", "sim1", "--law", "eq27"], capsys, "choose one of d-type"
    )


def test_reproduce_resume_keeps_finished_runs(tmp_path, capsys):
    # A part of the study first (stretch only), then --resume runs the rest and
    # leaves the finished runs' files as they were.
    common = ["reproduce", "--out", tmp_path, "--iterations", "2", "--workers", "1",
              "--only", "simulation=sim1", "--only", "variation=speed", "--quiet"]  # fmt: skip
    assert run_cli([*common, "--only", "method=stretch"], capsys)[0] == 0
    kept = tmp_path / "sim1_stretch_speed" / "summary.json"
    before = kept.stat().st_mtime_ns
    assert not (tmp_path / "sim1_zero-fill_speed").exists()
    assert run_cli([*common, "--resume"], capsys)[0] == 0
    assert kept.stat().st_mtime_ns == before  # not run again
    assert (tmp_path / "sim1_zero-fill_speed" / "trajectories.npz").is_file()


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


def test_the_readme_cites_the_paper_instead_of_a_path_a_clone_lacks():
    readme = (Path(__file__).resolve().parent.parent / "README.md").read_text()
    assert "../shared" not in readme
    assert (
        "Iterative\nlearning control based on stretch and compression mapping" in readme
    )


def test_an_interrupted_reproduce_says_how_to_go_on(tmp_path, capsys, monkeypatch):
    import scilc_drake.studies.reproduce as reproduce_module
    from scilc_drake.app.cli import main

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(reproduce_module, "reproduce", interrupted)
    assert main(["reproduce", "--out", str(tmp_path / "r"), "--quiet"]) == 130
    assert "again with --resume" in capsys.readouterr().err
