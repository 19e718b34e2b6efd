"""The folders the commands write (sim1, sim2, reproduce, robustness, sweep):
the lock (no link, no FIFO, the process holding it named), what --force may
remove (only what scilc wrote, never a folder of another kind), --resume
(checkpoints checked, extended, copied to a new folder, a damaged summary
repaired), and output files never put inside another scilc folder.
"""

import json
import os
import subprocess
import time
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
from tests.helpers import SCILC, expect_bad_input, finished_run, run_cli, scenario_file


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


def sim1_run(out: Path, capsys, iterations: int = 2, *extra) -> None:
    args = ["sim1", "--iterations", str(iterations), "--out", out, "--quiet", *extra]
    status, _, err = run_cli(args, capsys)
    assert status == 0, err


# ---- the lock ---------------------------------------------------------------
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


# ---- identity -----------------------------------------------------------------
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


# ---- --force removes only what scilc wrote -------------------------------------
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


# ---- nothing left behind -------------------------------------------------------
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


# ---- resume ---------------------------------------------------------------------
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


def test_resume_of_a_file_says_it_is_not_a_folder(tmp_path, capsys):
    path = tmp_path / "a_file"
    path.write_text("")
    expect_bad_input(["sim1", "--resume", path], capsys, "is not a folder")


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


def test_a_run_folder_from_before_identities_is_still_a_run(tmp_path, capsys):
    out = tmp_path / "old"
    sim1_run(out, capsys, 1)
    (out / FOLDER_ID_FILE).unlink()  # as a scilc before this round left it
    expect_bad_input(
        ["sim1", "--iterations", "1", "--out", out], capsys, "holds another run"
    )
    sim1_run(out, capsys, 2, "--force")  # replaced like any run
    assert len(json.loads((out / "summary.json").read_text())["iterations"]) == 2
