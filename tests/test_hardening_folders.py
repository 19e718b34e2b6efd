"""The folders a command writes and what the command line reports.

Classes, closed for every command that writes (sim1, sim2, reproduce,
robustness, sweep, learn): (1) the lock follows no link and is a regular file;
(2) a folder says what it is (``.scilc.json``) and a command refuses a folder
of another kind; (3) ``--force`` removes only what scilc wrote; (4) a refused
or failed command leaves no folder behind; (5) a resumed run leaves a whole
run folder; (6) only bad input is exit 2, a bug is a bug (exit 3).
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from scilc_drake.core.results import (
    FOLDER_ID_FILE,
    LOCK_FILE,
    RunFolderError,
    RunFolderLock,
    StudyFolder,
)
from tests.helpers import expect_bad_input, run_cli, scenario_file


def sim1_run(out: Path, capsys, iterations: int = 2, *extra) -> None:
    args = ["sim1", "--iterations", str(iterations), "--out", out, "--quiet", *extra]
    status, _, err = run_cli(args, capsys)
    assert status == 0, err


# ---- (1) the lock ---------------------------------------------------------------
def test_a_lock_that_is_a_symlink_is_refused_and_its_target_kept(tmp_path, capsys):
    victim = tmp_path / "victim"
    victim.write_text("precious\n")
    out = tmp_path / "out"
    out.mkdir()
    (out / LOCK_FILE).symlink_to(victim)
    expect_bad_input(
        ["sim1", "--iterations", "1", "--out", out], capsys, "symbolic link"
    )
    assert victim.read_text() == "precious\n"  # not overwritten with a PID
    assert not (out / "summary.json").exists()


def test_a_lock_that_is_a_fifo_is_refused_without_hanging(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    os.mkfifo(out / LOCK_FILE)
    with pytest.raises(RunFolderError, match="not a regular file"):
        RunFolderLock(out)


def test_a_held_lock_names_its_process(tmp_path):
    with RunFolderLock(tmp_path / "out", kind="run"):
        with pytest.raises(RunFolderError, match=f"process {os.getpid()}"):
            RunFolderLock(tmp_path / "out", kind="run")


# ---- (2) identity -----------------------------------------------------------------
def test_a_folder_of_another_kind_is_refused_even_with_force(tmp_path, capsys):
    out = tmp_path / "study"
    with RunFolderLock(out, kind="sweep"):
        (out / "report.md").write_text("a sweep's report\n")
    assert json.loads((out / FOLDER_ID_FILE).read_text())["kind"] == "sweep"
    expect_bad_input(
        ["sim1", "--iterations", "1", "--out", out, "--force"],
        capsys,
        "is a scilc sweep folder",
    )
    assert (out / "report.md").read_text() == "a sweep's report\n"


def test_a_run_folder_says_it_is_one(tmp_path, capsys):
    sim1_run(tmp_path / "run", capsys, 1)
    identity = json.loads((tmp_path / "run" / FOLDER_ID_FILE).read_text())
    assert identity == {"tool": "scilc", "kind": "run"}


# ---- (3) --force removes only what scilc wrote -------------------------------------
def test_force_keeps_files_scilc_did_not_write(tmp_path, capsys):
    out = tmp_path / "run"
    sim1_run(out, capsys, 2)
    (out / "notes.txt").write_text("mine\n")
    (out / ".ssh").mkdir()
    (out / ".ssh" / "id").write_text("key\n")
    (out / "iterations" / "mine.npz").write_bytes(b"not scilc's")
    (out / "iterations" / "123notes.npz").write_bytes(b"not scilc's either")
    sim1_run(out, capsys, 1, "--force")
    assert (out / "iterations" / "123notes.npz").read_bytes() == b"not scilc's either"
    assert (out / "notes.txt").read_text() == "mine\n"
    assert (out / ".ssh" / "id").read_text() == "key\n"
    assert (out / "iterations" / "mine.npz").read_bytes() == b"not scilc's"
    assert sorted(p.name for p in (out / "iterations").glob("[0-9]*.npz")) == [
        "001.npz",
        "123notes.npz",
    ]
    assert len(json.loads((out / "summary.json").read_text())["iterations"]) == 1


def run_like_folder(folder: Path) -> None:
    """What `scilc sim1 --out folder` leaves (without running it)."""
    with RunFolderLock(folder, kind="run"):
        for name in ("checkpoint.npz", "summary.json", "trajectories.npz"):
            (folder / name).write_bytes(b"a run's file")
        (folder / "iterations").mkdir()
        (folder / "iterations" / "003.npz").write_bytes(b"a run's iteration")


def test_reproduce_refuses_a_run_folder_it_did_not_write(tmp_path, capsys):
    from scilc_drake.studies.reproduce import study_spec

    name = study_spec().all_run_names()[0]
    run_like_folder(tmp_path / name)
    expect_bad_input(
        ["reproduce", "--out", tmp_path, "--sim1-iterations", "1"],
        capsys,
        "holds a run that reproduce did not write",
    )
    assert (tmp_path / name / "checkpoint.npz").read_bytes() == b"a run's file"


def test_study_force_removes_the_foreign_run_and_only_what_scilc_wrote(tmp_path):
    from scilc_drake.core.results import ITERATION_PATTERNS, WRITTEN_FILES

    run_like_folder(tmp_path / "a")
    (tmp_path / "a" / "mine.txt").write_text("mine\n")
    (tmp_path / "report.md").write_text("an old report\n")
    (tmp_path / "sim1").mkdir()  # another command's folder beside the study's
    (tmp_path / "sim1" / "summary.json").write_text("{}")
    arguments = ("reproduce", ["report.md"], ["a", "b"], WRITTEN_FILES)
    with pytest.raises(RunFolderError, match="holds a run"):
        StudyFolder(tmp_path, *arguments, ITERATION_PATTERNS)
    with StudyFolder(tmp_path, *arguments, ITERATION_PATTERNS, force=True):
        left = sorted(p.name for p in (tmp_path / "a").iterdir())
        assert left == [LOCK_FILE, "mine.txt"], left  # the run's files gone
        assert not (tmp_path / "report.md").exists()
        assert (tmp_path / "sim1" / "summary.json").read_text() == "{}"


def test_a_second_study_into_one_folder_is_refused(tmp_path):
    arguments = ("robustness", ["robustness.md"], ["a"])
    with StudyFolder(tmp_path, *arguments):  # two at once: the lock
        with pytest.raises(
            RunFolderError, match="being written by another scilc command"
        ):
            StudyFolder(tmp_path, *arguments)
        (tmp_path / "robustness.md").write_text("the first study\n")
    with pytest.raises(RunFolderError, match="holds a robustness study already"):
        StudyFolder(tmp_path, *arguments)  # one after the other: no silent mix
    StudyFolder(tmp_path, *arguments, force=True).release()


def test_robustness_is_guarded_like_a_run(tmp_path, capsys):
    from scilc_drake.studies.robustness import study_spec

    run_like_folder(tmp_path / study_spec().all_run_names()[0])
    expect_bad_input(
        ["robustness", "--out", tmp_path, "--quiet"],
        capsys,
        "holds a run that robustness did not write",
    )


# ---- (4) nothing left behind -------------------------------------------------------
def test_a_refused_run_leaves_no_folder(tmp_path, capsys):
    # refused after the options were read, where the folder used to be made
    path = scenario_file(tmp_path, "sim2", "task: {start_point_m: [100.0, 100.0]}\n")
    out = tmp_path / "new" / "deeper"
    expect_bad_input(["sim2", "--scenario", path, "--out", out], capsys, "reach")
    assert not (tmp_path / "new").exists()


def test_a_lock_that_wrote_nothing_leaves_nothing(tmp_path):
    RunFolderLock(tmp_path / "a" / "b", kind="run").release()
    assert list(tmp_path.iterdir()) == []
    (tmp_path / "kept").mkdir()
    RunFolderLock(tmp_path / "kept", kind="run").release()
    assert list((tmp_path / "kept").iterdir()) == []  # no .lock, no identity
    assert (tmp_path / "kept").is_dir()  # the user's folder stays


@pytest.mark.parametrize("option", ["--out", "--record"])
def test_an_unwritable_figure_or_recording_is_refused_before_the_run(
    tmp_path, capsys, option
):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    target = blocker / ("x.png" if option == "--out" else "x.html")
    if option == "--out":
        sim1_run(tmp_path / "run", capsys, 1)
        args = ["plot", tmp_path / "run", "--out", target]
    else:
        args = ["sim2", "--iterations", "1", "--out", tmp_path / "o", "--record"]
        args.append(target)
    expect_bad_input(args, capsys, "is a file")
    assert not (tmp_path / "o").exists()  # refused before the run


def test_a_recording_into_proc_is_refused_before_the_run(tmp_path, capsys):
    args = ["sim2", "--iterations", "1", "--out", tmp_path / "o", "--record"]
    expect_bad_input([*args, "/proc/scilc.html"], capsys, "cannot write into")
    assert not (tmp_path / "o").exists()


# ---- (5) resume ---------------------------------------------------------------------
def test_resume_into_a_new_folder_makes_a_whole_run(tmp_path, capsys):
    done = tmp_path / "done"
    sim1_run(done, capsys, 2)
    new = tmp_path / "new"
    status, _, err = run_cli(
        ["sim1", "--resume", done, "--iterations", "3", "--out", new, "--quiet"],
        capsys,
    )
    assert status == 0, err
    summary = json.loads((new / "summary.json").read_text())
    assert [r["iteration"] for r in summary["iterations"]] == [1, 2, 3]
    before = json.loads((done / "summary.json").read_text())["iterations"]
    assert summary["iterations"][:2] == before
    assert sorted(p.name for p in (new / "iterations").iterdir()) == [
        "001.npz",
        "002.npz",
        "003.npz",
    ]
    with (
        np.load(new / "trajectories.npz") as data,
        np.load(done / "trajectories.npz") as old,
    ):
        np.testing.assert_array_equal(data["output_002"], old["output_002"])
    # and the new folder resumes on its own
    status, _, err = run_cli(["sim1", "--resume", new, "--quiet"], capsys)
    assert status == 0, err


def test_resume_of_a_finished_run_into_a_new_folder_copies_it(tmp_path, capsys):
    done, new = tmp_path / "done", tmp_path / "new"
    sim1_run(done, capsys, 2)
    status, _, err = run_cli(["sim1", "--resume", done, "--out", new], capsys)
    assert status == 0, err
    for name in ("summary.json", "checkpoint.npz", "trajectories.npz"):
        assert (new / name).is_file(), name
    assert (new / "summary.json").read_text() == (done / "summary.json").read_text()


def test_resume_repairs_a_damaged_summary_of_a_finished_run(tmp_path, capsys):
    out = tmp_path / "run"
    sim1_run(out, capsys, 2)
    good = json.loads((out / "summary.json").read_text())
    (out / "summary.json").write_text('{"iterations": [')  # torn by hand
    status, _, err = run_cli(["sim1", "--resume", out, "--quiet"], capsys)
    assert status == 0, err
    assert json.loads((out / "summary.json").read_text()) == good


# ---- (6) what the command line reports ----------------------------------------------
def test_an_internal_error_is_a_bug_not_bad_input(monkeypatch, capsys):
    import scilc_drake.app.cli as cli

    def broken(args):
        raise ValueError("an internal mistake")

    monkeypatch.setitem(cli.__dict__, "_show_scenario", broken)
    status = cli.main(["show-scenario", "sim1"])
    err = capsys.readouterr().err
    assert status == 3, err
    assert "Traceback" in err and "internal error" in err


@pytest.mark.parametrize("speed", ["nan", "inf", "-inf"])
def test_a_meshcat_speed_must_be_finite(tmp_path, capsys, speed):
    expect_bad_input(
        ["sim2", "--meshcat", f"--meshcat-speed={speed}", "--out", tmp_path / "o"],
        capsys,
        "finite",
    )


def test_plot_of_a_learn_folder_says_what_it_is(tmp_path, capsys):
    from scilc_drake.app.learn import main as learn_main

    folder = tmp_path / "learn"
    assert learn_main(["init", str(folder), "--desired-period-s", "1",
                       "--learning-rates", "0.5"]) == 0  # fmt: skip
    trial = tmp_path / "trial.csv"
    times = np.linspace(0.0, 1.0, 11)
    trial.write_text(
        "time_s,u\n" + "".join(f"{t!r},{float(np.sin(t))!r}\n" for t in times.tolist())
    )
    assert learn_main(["add", str(folder), str(trial)]) == 0
    capsys.readouterr()
    expect_bad_input(["plot", folder], capsys, "is a 'scilc learn' folder")


def test_help_and_choice_errors_list_learn_and_show_no_markup(capsys):
    from scilc_drake.app.cli import build_parser

    text = build_parser().format_help()
    assert "learn" in text and "``" not in text and ":class:" not in text
    expect_bad_input(["nonsense"], capsys, "'learn'")
    result = subprocess.run(
        [sys.executable, "-m", "scilc_drake.app.cli", "learn", "--help"],
        capture_output=True,
        text=True,
    )
    assert result.returncode == 0 and "init" in result.stdout


def test_resume_of_a_file_says_it_is_not_a_folder(tmp_path, capsys):
    path = tmp_path / "a_file"
    path.write_text("")
    expect_bad_input(["sim1", "--resume", path], capsys, "is not a folder")


# ---- a cutoff the filter design cannot take (found by a field-by-field sweep) --------
def test_the_lowpass_refuses_a_cutoff_its_design_cannot_take():
    from scilc_drake.core.ilc.learning import zero_phase_lowpass

    values = np.sin(np.linspace(0.0, 10.0, 1001))[:, None]
    with pytest.raises(ValueError, match="filter cutoff must be in"):
        zero_phase_lowpass(values, 0.01, 1e-300)  # butter: a singular matrix
    smooth = zero_phase_lowpass(values, 0.01, 50.0 * 1e-6)  # the lowest it takes
    assert np.all(np.isfinite(smooth))


@pytest.mark.parametrize("name", ["q_filter_cutoff_hz", "derivative_filter_cutoff_hz"])
def test_a_tiny_cutoff_in_a_scenario_is_bad_input(tmp_path, capsys, name):
    path = scenario_file(tmp_path, "sim1", f"ilc: {{{name}: 1.0e-300}}\n")
    expect_bad_input(
        ["sim1", "--scenario", path, "--iterations", "1", "--out", tmp_path / "o"],
        capsys,
        f"ilc.{name}: filter cutoff must be in",
    )


def test_a_tiny_cutoff_at_learn_init_is_bad_input(tmp_path, capsys):
    from scilc_drake.app.learn import main as learn_main

    status = learn_main(["init", str(tmp_path / "l"), "--desired-period-s", "4",
                         "--learning-rates", "0.3", "--filter-cutoff-hz", "1e-300"])  # fmt: skip
    err = capsys.readouterr().err
    assert status == 2 and "filter cutoff must be in" in err, err


def test_a_robot_model_that_is_a_folder_says_so(tmp_path, capsys):
    folder = tmp_path / "arm.urdf"
    folder.mkdir()
    path = scenario_file(
        tmp_path, "sim2", f"robot: {{model: {folder}, base_frame: a, "
        "end_effector_frame: b}\n"
    )  # fmt: skip
    expect_bad_input(
        ["sim2", "--scenario", path, "--out", tmp_path / "o"], capsys, "is a folder"
    )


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


# ---- what slipped through: links, subfolders, folders of another kind -------------
def test_a_symlinked_subfolder_is_never_written_through(tmp_path, capsys):
    from scilc_drake.app.learn import main as learn_main

    victim = tmp_path / "victim"
    victim.mkdir()
    (victim / "002.npz").write_bytes(b"another folder's file")
    for command, link in (
        (["sim1", "--iterations", "1", "--out"], "iterations"),
        (["sweep", "SPEC", "--workers", "1", "--quiet", "--out"], "cells"),
        (
            [
                "reproduce",
                "--iterations",
                "1",
                "--only",
                "simulation=sim1",
                "--only",
                "method=stretch",
                "--quiet",
                "--out",
            ],
            "cells",
        ),
    ):
        out = tmp_path / command[0]
        out.mkdir()
        (out / link).symlink_to(victim)
        if command[0] == "sweep":
            spec = tmp_path / "spec.yaml"
            spec.write_text(
                "simulation: sim1\nset: {iterations: 1}\naxes: {seed: [0]}\n"
            )
            command = ["sweep", spec, *command[2:]]
        expect_bad_input([*command, out], capsys, "is a symbolic link")
    learn = tmp_path / "learn"
    assert learn_main(["init", str(learn), "--desired-period-s", "1",
                       "--learning-rates", "0.5"]) == 0  # fmt: skip
    for path in (learn / "states").iterdir():
        path.unlink()
    (learn / "states").rmdir()
    (learn / "states").symlink_to(victim)
    capsys.readouterr()
    assert learn_main(["undo", str(learn)]) == 2
    assert "is a symbolic link" in capsys.readouterr().err
    assert (victim / "002.npz").read_bytes() == b"another folder's file"
    assert sorted(p.name for p in victim.iterdir()) == ["002.npz"]


def test_a_study_refuses_a_run_subfolder_that_is_a_link(tmp_path):
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (elsewhere / "summary.json").write_text("mine\n")
    (tmp_path / "study").mkdir()
    (tmp_path / "study" / "a").symlink_to(elsewhere)
    with pytest.raises(RunFolderError, match="is a symbolic link"):
        StudyFolder(tmp_path / "study", "reproduce", ["report.md"], ["a"], force=True)
    assert (elsewhere / "summary.json").read_text() == "mine\n"


def test_a_folder_with_files_not_scilcs_is_refused_and_left_as_it_was(tmp_path, capsys):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "summary.json").write_text("mine\n")
    for extra in ([], ["--force"]):
        expect_bad_input(
            ["sim1", "--iterations", "1", "--out", out, *extra],
            capsys,
            "holds files that are not a scilc run's (summary.json)",
        )
    assert sorted(p.name for p in out.iterdir()) == ["summary.json"]  # no lock
    assert (out / "summary.json").read_text() == "mine\n"


@pytest.mark.parametrize("period", ["5e-324", "1e-300", "1e300"])
def test_learn_bounds_a_trial_period_it_plays_or_adds(tmp_path, capsys, period):
    from scilc_drake.app.learn import main as learn_main

    folder = tmp_path / "l"
    assert learn_main(["init", str(folder), "--desired-period-s", "1",
                       "--learning-rates", "0.5,0.3"]) == 0  # fmt: skip
    capsys.readouterr()
    args = ["play", str(folder), "--period-s", period, "--out", str(tmp_path / "p.csv")]
    assert learn_main(args) == 2
    assert "--period-s must be between" in capsys.readouterr().err
    trial = tmp_path / "trial.csv"
    trial.write_text(f"time_s,u\n0.0,0.0\n{float(period)!r},0.0\n")
    assert learn_main(["add", str(folder), str(trial)]) == 2
    assert "its length must be between" in capsys.readouterr().err


def test_a_bug_in_scilc_learn_is_exit_3(monkeypatch, capsys):
    import scilc_drake.app.learn as learn_module

    def broken(args):
        raise IndexError("an internal mistake")

    monkeypatch.setattr(learn_module, "show", broken)
    assert learn_module.main(["show", "anything"]) == 3
    err = capsys.readouterr().err
    assert "Traceback" in err and "internal error" in err


def test_learn_init_refuses_gains_its_law_ignores(tmp_path, capsys):
    from scilc_drake.app.learn import main as learn_main

    args = ["init", str(tmp_path / "l"), "--desired-period-s", "1",
            "--learning-rates", "0.5", "--law", "eq27", "--human-stiffness", "1"]  # fmt: skip
    assert learn_main(args) == 2
    assert "--human-stiffness is for --law impedance-inverse" in capsys.readouterr().err
    assert not (tmp_path / "l").exists()


def test_an_output_file_is_never_put_in_another_scilc_folder_or_replaced_unasked(
    tmp_path, capsys
):
    from scilc_drake.app.learn import main as learn_main

    run, other = tmp_path / "run", tmp_path / "other"
    sim1_run(run, capsys, 1)
    sim1_run(other, capsys, 1)
    learn = tmp_path / "learn"
    assert learn_main(["init", str(learn), "--desired-period-s", "1",
                       "--learning-rates", "0.5"]) == 0  # fmt: skip
    capsys.readouterr()
    keep = tmp_path / "keep.png"
    keep.write_bytes(b"mine")
    for target, fragment in (
        (other / "run.png", "inside scilc's run folder"),
        (learn / "x.png", "inside scilc's learn folder"),
        (keep, "exists; add --force"),
        (tmp_path / "nowhere" / "x.png", "does not exist"),
    ):
        expect_bad_input(["plot", run, "--out", target], capsys, fragment)
    assert keep.read_bytes() == b"mine"
    assert not (tmp_path / "nowhere").exists()
    assert run_cli(["plot", run, "--out", keep, "--force"], capsys)[0] == 0
    assert keep.read_bytes().startswith(b"\x89PNG")
    assert run_cli(["plot", run, "--out", run / "again.png"], capsys)[0] == 0  # its own
    # learn play: into another scilc folder, even with --force
    settings = other / "scenario.yaml"
    before = settings.read_bytes()
    capsys.readouterr()
    args = ["play", str(learn), "--period-s", "1", "--out", str(settings), "--force"]
    assert learn_main(args) == 2
    assert "inside scilc's run folder" in capsys.readouterr().err
    assert settings.read_bytes() == before
    # sim2 --record onto an existing file: refused before the run
    html = tmp_path / "keep.html"
    html.write_text("mine")
    expect_bad_input(
        ["sim2", "--iterations", "1", "--out", tmp_path / "s2", "--record", html],
        capsys,
        "exists; add --force",
    )
    assert html.read_text() == "mine" and not (tmp_path / "s2").exists()


def test_an_update_that_overflows_stops_the_run_as_diverged(tmp_path, capsys):
    path = scenario_file(tmp_path, "sim1", "plant: {initial_state: 1.0e+308}\n")
    status, _, err = run_cli(
        ["sim1", "--scenario", path, "--iterations", "2", "--out", tmp_path / "o"],
        capsys,
    )
    assert status == 1, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "the learned signal is not finite" in lines[0], err


def test_a_joint_welded_outside_its_limits_is_refused(tmp_path):
    from pydrake.multibody.plant import MultibodyPlant

    from scilc_drake.core.errors import InputError
    from scilc_drake.systems.robot import RobotSpec, add_robot

    text = (
        Path(__file__).resolve().parent.parent / "urdf" / "two_link_arm.urdf"
    ).read_text()
    text = text.replace(
        '<joint name="elbow" type="continuous">',
        '<joint name="elbow" type="revolute">\n'
        '    <limit lower="-1.0" upper="1.0" effort="100" velocity="10"/>',
    )
    urdf = tmp_path / "limited.urdf"
    urdf.write_text(text)
    for positions, fragment in (
        ({"elbow": 100.0}, "fixed_joint_positions['elbow'] 100 is outside its limits"),
        ({"elbow": -1.5}, "is outside its limits [-1, 1]"),
    ):
        spec = RobotSpec(model=str(urdf), task_joints=["shoulder"],
                         fixed_joint_positions=positions)  # fmt: skip
        with pytest.raises(InputError, match=fragment.replace("[", r"\[")):
            add_robot(MultibodyPlant(0.0), spec)
    spec = RobotSpec(model=str(urdf), task_joints=["shoulder"],
                     fixed_joint_positions={"elbow": 0.5})  # fmt: skip
    add_robot(MultibodyPlant(0.0), spec)  # inside: welded


def test_paths_that_exist_are_not_said_to_be_missing(tmp_path, capsys):
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    afile = tmp_path / "afile"
    afile.write_text("")
    for path in (fifo, afile):
        expect_bad_input(["plot", path], capsys, "is not a folder")
    spec = tmp_path / "spec.yaml"
    spec.write_text("simulation: sim1\naxes: {seed: [0]}\n")
    expect_bad_input(
        ["sweep", spec, "--scheduler", "tls://127.0.0.1:1", "--scheduler-ca", fifo,
         "--scheduler-cert", afile, "--out", tmp_path / "o"],
        capsys,
        "is a FIFO (named pipe), not a file",
    )  # fmt: skip


@pytest.mark.parametrize(
    "old, new, fragment",
    [
        ('iyy="1.0"', 'iyy="-1.0"', "principal moments -1, 0.01, 1"),
        ('izz="1.0"', 'izz="5.0"', "at most the sum of the other two"),
        ('<cylinder radius="0.05" length="2.0"/>', '<box size="0 0 0"/>',
         "Drake refused it ('std::isfinite(width) && width > 0' failed"),
    ],
)  # fmt: skip
def test_a_model_drake_would_repair_or_abort_on_is_one_line(
    tmp_path, capsys, old, new, fragment
):
    text = (
        Path(__file__).resolve().parent.parent / "urdf" / "two_link_arm.urdf"
    ).read_text()
    assert old in text
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(text.replace(old, new))
    path = scenario_file(tmp_path, "sim2", f"robot: {{model: {urdf}}}\n")
    expect_bad_input(
        ["sim2", "--scenario", path, "--iterations", "1", "--out", tmp_path / "o"],
        capsys,
        fragment,
    )
    assert not (tmp_path / "o").exists()


def test_a_base_position_past_any_workspace_is_refused(tmp_path, capsys):
    path = scenario_file(
        tmp_path, "sim2", "robot: {base_position_m: [1.0e+308, 0, 0]}\n"
    )
    expect_bad_input(
        ["sim2", "--scenario", path, "--out", tmp_path / "o"], capsys, "within +-1e+06"
    )


def test_a_trial_error_control_would_never_finish_stops_as_diverged(tmp_path):
    # plant.input_gain 1e12: the step estimate does not see the plant's gain, error
    # control cut the steps ever smaller, and iteration 2 ran for hours (in a
    # child with a timeout, so a regression fails here instead of hanging)
    path = scenario_file(tmp_path, "sim1", "plant: {input_gain: 1.0e+12}\n")
    result = subprocess.run(
        [sys.executable, "-m", "scilc_drake.app.cli", "sim1", "--scenario", str(path),
         "--iterations", "3", "--out", str(tmp_path / "o"), "--quiet"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert result.returncode == 1, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "smaller than minimum allowed" in lines[0], lines


def test_a_run_folder_from_before_identities_is_still_a_run(tmp_path, capsys):
    out = tmp_path / "old"
    sim1_run(out, capsys, 1)
    (out / FOLDER_ID_FILE).unlink()  # as a scilc before this round left it
    expect_bad_input(
        ["sim1", "--iterations", "1", "--out", out], capsys, "holds another run"
    )
    sim1_run(out, capsys, 2, "--force")  # replaced like any run
    assert len(json.loads((out / "summary.json").read_text())["iterations"]) == 2


@pytest.mark.parametrize("text", ["", "# only a comment\n", "- a list\n", "3\n"])
def test_a_scenario_that_is_not_a_mapping_says_so(tmp_path, capsys, text):
    path = scenario_file(tmp_path, "sim1", text)
    expect_bad_input(
        ["sim1", "--scenario", path, "--out", tmp_path / "o"],
        capsys,
        "is not a mapping of scenario fields",
    )


def test_a_failed_drake_assertion_is_reported_as_a_bug(monkeypatch, capsys):
    import scilc_drake.app.cli as cli

    def drake_fails(args):  # what pydrake raises for a DRAKE_DEMAND
        raise SystemExit(
            "Failure at geometry/shape.cc:110 in Box(): condition 'x' failed."
        )

    monkeypatch.setitem(cli.__dict__, "_show_scenario", drake_fails)
    assert cli.main(["show-scenario", "sim1"]) == 3
    err = capsys.readouterr().err
    assert "Failure at geometry" in err and "internal error" in err
