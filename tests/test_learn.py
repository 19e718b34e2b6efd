"""`scilc learn`: ILC between a robot's trials, from files, with no simulator.

The robot here is written independently in the test (a two-channel linear
plant integrated by SciPy, not a project module); the loop runs through the
real command line and files only, and its state must equal the NumPy core
run in memory on the same trials.
"""

import errno
import io
import json
import os
import signal
import stat
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy.integrate import solve_ivp
from scipy.interpolate import CubicSpline

import scilc_drake.app.learn_commands as learn_commands
import scilc_drake.app.learn_files as learn_files
import scilc_drake.app.learn_series as learn_series
import scilc_drake.app.learn_settings as learn_settings
from scilc_drake.app.cli import main as scilc
from scilc_drake.app.learn import main as learn
from scilc_drake.core.ilc import (
    DTypeLaw,
    LearningGrid,
    LearningState,
    PeriodVaryingILC,
    StretchCompress,
)
from tests.helpers import expect_bad_input, snapshot

SCILC_LEARN = [sys.executable, "-m", "scilc_drake.app.cli", "learn"]
RATES = [0.3, 0.25, 0.2]
A = np.array([[-0.3, 0.1], [0.0, -0.5]])  # dx/dt = A x + B u, y = x: C B = B
B = np.diag([1.0, 0.8])
TD = 4.0


def desired(task_time):
    w = 2 * np.pi / TD
    t = np.asarray(task_time)
    return np.stack([0.2 * np.sin(w * t), 0.1 * (1 - np.cos(w * t))], axis=-1)


def robot_trial(signal_csv: Path, period_s: float, log_csv: Path) -> tuple:
    """The plant plays the CSV's signal for a trial of T at another pace; logs e."""
    table = np.loadtxt(signal_csv, delimiter=",", skiprows=1)
    assert table[0, 0] == 0.0 and table[-1, 0] == period_s
    u = CubicSpline(table[:, 0], table[:, 1:], axis=0)
    times = np.append(np.arange(0.0, period_s, 0.01), period_s)
    solution = solve_ivp(
        lambda t, x: A @ x + B @ u(t), (0, period_s), [0.0, 0.0], t_eval=times,
        rtol=1e-10, atol=1e-12,
    )  # fmt: skip
    error = desired(TD * times / period_s) - solution.y.T  # speed variation
    rows = ["time_s,left,right"] + [
        ",".join(repr(float(x)) for x in (t, *e))
        for t, e in zip(times, error, strict=True)
    ]
    log_csv.write_text("\n".join(rows) + "\n")
    return times, error


def cli(*args, env=None):
    return subprocess.run(
        [*SCILC_LEARN, *map(str, args)], capture_output=True, text=True, env=env
    )


def init_folder(folder: Path, *extra) -> None:
    status = learn(["init", str(folder), "--desired-period-s", str(TD),
                    "--learning-rates", ",".join(map(str, RATES)),
                    "--channels", "left,right", "--cb", "1.0,0.8", *extra])  # fmt: skip
    assert status == 0


def test_the_loop_through_files_equals_the_core_in_memory(tmp_path):
    folder = tmp_path / "learning"
    assert cli("init", folder, "--desired-period-s", TD, "--learning-rates",
               ",".join(map(str, RATES)), "--channels", "left,right",
               "--cb", "1.0,0.8").returncode == 0  # fmt: skip
    periods = np.random.default_rng(7).normal(TD, 0.3, 8)
    ilc = PeriodVaryingILC(
        LearningGrid.from_step(TD, 0.01), StretchCompress(), DTypeLaw(RATES)
    )
    state = ilc.initial_state(np.zeros(2))
    for k, period in enumerate(periods):
        # the first two trials through `scilc learn` processes, as a lab's
        # script runs them; the rest through the same main in this process
        # (a process start is ~1.3 s)
        played = tmp_path / f"signal_{k}.csv"
        play = ["play", folder, "--period-s", repr(float(period)), "--out", played]
        trial = tmp_path / f"trial_{k}.csv"
        if k < 2:
            result = cli(*play)
            assert result.returncode == 0, result.stderr
        else:
            assert learn(list(map(str, play))) == 0
        times, error = robot_trial(played, float(period), trial)
        if k < 2:
            result = cli("add", folder, trial)
            assert result.returncode == 0, result.stderr
        else:
            assert learn(["add", str(folder), str(trial)]) == 0
        state = ilc.update(state, times, error, float(times[-1]))  # the core, in memory
    with np.load(sorted((folder / "states").glob("*.npz"))[-1]) as data:
        np.testing.assert_array_equal(data["signal_history"], state.signal_history)
        np.testing.assert_array_equal(data["term_history"], state.term_history)
    summary = json.loads((folder / "summary.json").read_text())
    errors = [record["max_error"] for record in summary["iterations"]]
    assert [r["period"] for r in summary["iterations"]] == pytest.approx(periods)
    assert errors[-1] < 0.4 * errors[0]  # it learns the plant's input (0.30 after 8)
    assert summary["bound_24"] == pytest.approx(
        DTypeLaw(RATES).bound(np.diag([1.0, 0.8]))
    )
    shown = cli("show", folder)
    assert "8 iteration(s)" in shown.stdout and "bound (24)" in shown.stdout


def test_a_pace_basis_through_files_equals_the_core_in_memory(tmp_path, capsys):
    # init --pace-basis rate: play plays the basis at each trial's rate, add
    # learns with the trial's T_i; the states hold the window's thetas
    from scilc_drake.core.ilc import pace_basis

    folder = tmp_path / "learning"
    init_folder(folder, "--pace-basis", "rate", "--pace-ridge", "0.002")
    periods = np.random.default_rng(5).normal(TD, 0.4, 5)
    ilc = PeriodVaryingILC(
        LearningGrid.from_step(TD, 0.01),
        StretchCompress(),
        DTypeLaw(RATES),
        pace=pace_basis("rate"),
        pace_ridge=0.002,
    )
    state = ilc.initial_state(np.zeros(2))
    grid_played = []
    for k, period in enumerate(periods):
        played = tmp_path / f"signal_{k}.csv"
        assert learn(["play", str(folder), "--period-s", repr(float(period)),
                      "--out", str(played)]) == 0  # fmt: skip
        table = np.loadtxt(played, delimiter=",", skiprows=1)
        np.testing.assert_allclose(
            table[:, 1:], ilc.signal_at(state, table[:, 0], float(period)), atol=1e-12
        )
        times, error = robot_trial(played, float(period), tmp_path / f"trial_{k}.csv")
        assert learn(["add", str(folder), str(tmp_path / f"trial_{k}.csv")]) == 0
        # what the trial played on the grid: the basis at its rate (kept for
        # `learn identify`), not the state's next signal
        grid_played.append(
            ilc.pace_signal(state, ilc.trial_pace_design(float(times[-1])))
        )
        state = ilc.update(state, times, error, float(times[-1]))
    assert np.abs(state.pace_signals[1]).max() > 1e-3  # a slope was learned
    with np.load(sorted((folder / "states").glob("*.npz"))[-1]) as data:
        np.testing.assert_allclose(
            data["identification_inputs"], grid_played, rtol=1e-12, atol=1e-15
        )
        assert not np.allclose(grid_played[-1], state.pace_signals[0])
        np.testing.assert_array_equal(data["pace_history"], state.pace_history)
        np.testing.assert_array_equal(data["pace_design"], state.pace_design)
        np.testing.assert_array_equal(data["signal_history"], state.signal_history)
    # so a folder with a pace basis can be identified (it kept no trials)
    response = tmp_path / "h.csv"
    assert learn(["identify", str(folder), "--taps", "5", "--out", str(response)]) == 0
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["pace_basis"] == "rate"
    assert learn(["show", str(folder)]) == 0
    assert "pace basis rate (ridge 0.002)" in capsys.readouterr().out
    # a state without its thetas is damaged, named, and nothing is written
    last = sorted((folder / "states").glob("*.npz"))[-1]
    with np.load(last) as data:
        arrays = {k: data[k] for k in data.files if k != "pace_history"}
    np.savez(last, **arrays)
    capsys.readouterr()
    assert learn(["play", str(folder), "--period-s", "4", "--out",
                  str(tmp_path / "x.csv")]) == 2  # fmt: skip
    assert (
        "is damaged (pace_history is not an array of shape" in capsys.readouterr().err
    )
    assert not (tmp_path / "x.csv").exists()
    # a damaged design is the state's fault, named (not the trial's)
    with np.load(last) as data:
        arrays = {k: data[k] for k in data.files}
    np.savez(last, **{**arrays, "pace_history": state.pace_history})
    arrays["pace_design"] = arrays["pace_design"].copy()
    arrays["pace_design"][0, 0, 0] = 3.0
    np.savez(last, **{**arrays, "pace_history": state.pace_history})
    capsys.readouterr()
    assert learn(["add", str(folder), str(tmp_path / "trial_0.csv"), "--force"]) == 2
    err = capsys.readouterr().err
    assert "is damaged (pace_design's first term is not the constant 1)" in err
    # complex values in a state are refused, not cast with a warning
    np.savez(last, **{**arrays, "pace_history": state.pace_history.astype(complex)})
    capsys.readouterr()
    assert learn(["show", str(folder)]) == 2
    err = capsys.readouterr().err
    assert "pace_history holds complex128 values, not real numbers" in err
    assert len(err.strip().splitlines()) == 1
    # settings edited to a basis that is not a name: one line, exit 2
    settings = folder / "settings.yaml"
    settings.write_text(
        settings.read_text().replace("pace_basis: rate", "pace_basis: [rate]")
    )
    assert learn(["show", str(folder)]) == 2
    assert "ilc.pace_basis must be text, got ['rate']" in capsys.readouterr().err
    # a ridge without a basis is refused (an ignored option)
    assert learn(["init", str(tmp_path / "other"), "--desired-period-s", "4",
                  "--learning-rates", "0.3", "--pace-ridge", "0.1"]) == 2  # fmt: skip
    assert "--pace-ridge is for --pace-basis rate or rate2" in capsys.readouterr().err


def test_learn_does_not_import_drake(tmp_path):
    folder = tmp_path / "f"
    init_folder(folder)
    result = subprocess.run(
        [sys.executable, "-X", "importtime", "-m", "scilc_drake.app.cli", "learn", "show",
         str(folder)],
        capture_output=True, text=True,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert "pydrake" not in result.stderr and "scilc_drake.app.learn" in result.stderr


def test_play_writes_the_signal_at_the_trials_pace(tmp_path, capsys):
    folder = tmp_path / "f"
    init_folder(folder)
    out = tmp_path / "play.csv"
    assert learn(["play", str(folder), "--period-s", "3.7", "--out", str(out)]) == 0
    lines = out.read_text().splitlines()
    assert lines[0] == "time_s,left,right"
    assert len(lines) == 1 + 401  # the grid's 400 intervals, scaled to T
    assert lines[1].startswith("0.0,") and lines[-1].startswith("3.7,")
    assert learn(["play", str(folder), "--period-s", "3.7", "--rate-hz", "10",
                  "--out", str(out), "--force"]) == 0  # fmt: skip
    rows = out.read_text().splitlines()[1:]
    assert len(rows) == 38 and rows[-1].startswith("3.7,")


def test_undo_restores_the_folder_exactly(tmp_path):
    folder = tmp_path / "f"
    init_folder(folder)
    before = snapshot(folder)
    trial = tmp_path / "t.csv"
    trial.write_text("time_s,left,right\n0,0.1,0.2\n2,0.3,0.1\n4.2,0.0,0.0\n")
    assert learn(["add", str(folder), str(trial)]) == 0
    assert snapshot(folder) != before
    assert learn(["undo", str(folder)]) == 0
    assert snapshot(folder) == before
    assert learn(["undo", str(folder)]) == 2  # nothing left to undo


def test_an_npz_trial_is_accepted(tmp_path):
    folder = tmp_path / "f"
    init_folder(folder)
    trial = tmp_path / "t.npz"
    np.savez(trial, time_s=np.linspace(0, 4, 50), left=np.ones(50), right=np.zeros(50))
    assert learn(["add", str(folder), str(trial)]) == 0
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["iterations"][0]["max_error"] == pytest.approx(1.0)


GOOD = "time_s,left,right\n0,0.1,0.2\n2,0.3,0.1\n4,0.0,0.0\n"
BAD_TRIALS = [
    ("0,0.1,0.2\n2,0.3,0.1\n", "no header row"),
    ("time_s,left,up\n0,1,2\n1,1,2\n", "unknown up; missing right"),
    ("time_s,left\n0,1\n1,1\n", "missing right"),
    ("time_s,left,right\n0.5,1,2\n1,1,2\n", "must start at 0"),
    ("time_s,left,right\n0,1,2\n1,1,2\n1,1,2\n", "increase strictly"),
    ("time_s,left,right\n0,1,nan\n1,1,2\n", "nan or infinite"),
    ("time_s,left,right\n0,1,inf\n1,1,2\n", "nan or infinite"),
    ("time_s,left,right\n0,1,2\n", "at least two samples"),
    ("time_s;left;right\n0;1;2\n1;1;2\n", "separated by commas"),
    ("time_s,left,right,\n0,1,2,\n1,1,2,\n", "trailing comma"),
    ("time_s,left,right\n0,1,x\n1,1,2\n", "not a number"),
]


@pytest.mark.parametrize("text, fragment", BAD_TRIALS)
def test_a_bad_trial_is_one_line_and_leaves_the_folder(
    tmp_path, capsys, text, fragment
):
    folder = tmp_path / "f"
    init_folder(folder)
    before = snapshot(folder)
    trial = tmp_path / "t.csv"
    trial.write_text(text)
    capsys.readouterr()
    assert learn(["add", str(folder), str(trial)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and fragment in err[0].lower(), err
    assert snapshot(folder) == before


def test_other_bad_input_is_one_line_and_leaves_the_folder(tmp_path, capsys):
    folder = tmp_path / "f"
    init_folder(folder)
    trial = tmp_path / "t.csv"
    trial.write_text(GOOD)
    assert learn(["add", str(folder), str(trial)]) == 0
    before = snapshot(folder)
    cases = [
        (["add", str(folder), str(trial)], "the trial added last"),
        (
            ["play", str(tmp_path / "nowhere"), "--period-s", "1", "--out", "x.csv"],
            "not a learning folder",
        ),  # fmt: skip
        (["show", str(tmp_path)], "settings.yaml is missing"),
        (
            ["play", str(folder), "--period-s", "0", "--out", str(tmp_path / "p.csv")],
            "--period-s must be between",
        ),  # fmt: skip
        (
            [
                "play",
                str(folder),
                "--period-s",
                "nan",
                "--out",
                str(tmp_path / "p.csv"),
            ],
            "--period-s must be between",
        ),  # fmt: skip
        (
            [
                "play",
                str(folder),
                "--period-s",
                "inf",
                "--out",
                str(tmp_path / "p.csv"),
            ],
            "--period-s must be between",
        ),  # fmt: skip
        (
            [
                "init",
                str(tmp_path / "g"),
                "--desired-period-s",
                "4",
                "--learning-rates",
                "0.2,0.1,0.1,0.1,0.1",
                "--memory-m",
                "2",
            ],
            "m + 1 = 3 entries",
        ),  # fmt: skip
        (
            ["init", str(folder), "--desired-period-s", "4", "--learning-rates", "0.2"],
            "is not empty",
        ),  # fmt: skip
    ]
    for args, fragment in cases:
        capsys.readouterr()
        assert learn(args) == 2, args
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and fragment in err[0], (args, err)
        assert snapshot(folder) == before, args
    assert learn(["add", str(folder), str(trial), "--force"]) == 0  # allowed so
    settings = folder / "settings.yaml"
    settings.write_text(
        settings.read_text().replace("format_version: 2", "format_version: 3")
    )
    before = snapshot(folder)
    capsys.readouterr()
    assert learn(["show", str(folder)]) == 2
    assert "format version 3" in capsys.readouterr().err
    settings.write_text(":\n  - [unbalanced")
    assert learn(["show", str(folder)]) == 2
    assert "settings.yaml is unreadable" in capsys.readouterr().err


def test_a_kill_during_add_leaves_the_old_or_the_new_state(tmp_path):
    folder = tmp_path / "f"
    init_folder(folder)
    trial = tmp_path / "t.csv"
    trial.write_text(GOOD)
    old = snapshot(folder)
    # killed while the new state is ready but not committed: the old state
    slow = {**os.environ, "SCILC_LEARN_PAUSE_BEFORE_COMMIT_S": "30"}
    process = subprocess.Popen([*SCILC_LEARN, "add", str(folder), str(trial)], env=slow)
    time.sleep(1.5)
    process.send_signal(signal.SIGKILL)
    process.wait()
    assert snapshot(folder) == old
    # killed at moments all through an add: always whole, old or new
    for delay in np.linspace(0.05, 0.6, 8):
        process = subprocess.Popen([*SCILC_LEARN, "add", str(folder), str(trial)])
        time.sleep(delay)
        process.send_signal(signal.SIGKILL)
        process.wait()
        shown = cli("show", folder)
        assert shown.returncode == 0, shown.stderr
        summary = json.loads((folder / "summary.json").read_text())
        count = len(summary["iterations"])
        assert count in (0, 1)
        if count == 1:
            assert cli("undo", folder).returncode == 0
        assert snapshot(folder) == old
    assert cli("add", folder, trial).returncode == 0  # and a whole add works
    assert (
        json.loads((folder / "summary.json").read_text())["iterations"][0]["iteration"]
        == 1
    )


def test_the_robot_loop_example_equals_scilc_sim1(tmp_path):
    example = Path(__file__).resolve().parent.parent / "examples" / "robot_loop.py"
    result = subprocess.run(
        [
            sys.executable,
            str(example),
            "--iterations",
            "3",
            "--folder",
            str(tmp_path / "f"),
        ],
        capture_output=True,
        text=True,
    )
    assert result.returncode == 0, result.stderr  # it exits 1 past 1e-9
    difference = float(
        result.stdout.split("largest relative difference")[1].split(":")[1].split()[0]
    )
    assert difference <= 1e-9


FORMAT_1_SETTINGS = """\
format_version: 1
desired_period_s: 4.0
grid_step_s: 0.01
learning_rates: [0.3, 0.2]
memory_m: 1
method: stretch
law: d-type
channels: [u]
filter_cutoff_hz: 10.0
system_CB: [0.5]
pace_basis: rate
pace_ridge: 0.002
"""


def test_a_folder_of_format_1_opens_as_the_same_settings(tmp_path, capsys):
    # the flat settings scilc 0.4 wrote (format 1) read as the ilc block
    folder = tmp_path / "f"
    assert learn(["init", str(folder), "--desired-period-s", "4", "--learning-rates",
                  "0.3,0.2", "--filter-cutoff-hz", "10", "--pace-basis", "rate",
                  "--pace-ridge", "0.002", "--cb", "0.5"]) == 0  # fmt: skip
    written = learn_files.read_settings(folder)
    assert written.ilc.derivative_filter_cutoff_hz == 10.0
    (folder / "settings.yaml").write_text(FORMAT_1_SETTINGS)
    assert learn_files.read_settings(folder) == written
    capsys.readouterr()
    assert learn(["show", str(folder)]) == 0
    assert "pace basis rate (ridge 0.002)" in capsys.readouterr().out
    # a model-based law's own setting moves into its variant
    from scilc_drake.app.learn_settings import parse_settings
    from scilc_drake.core.ilc import NormOptimal
    from scilc_drake.core.typed import TaggedLoader

    old = yaml.load(
        FORMAT_1_SETTINGS.replace("law: d-type", "law: norm-optimal").replace(
            "pace_basis: rate\npace_ridge: 0.002\n", ""
        )
        + "input_change_weight: 0.05\nimpulse_response: [[0.1, 0.05]]\n",
        Loader=TaggedLoader,
    )
    settings = parse_settings(old, "old")
    assert settings.ilc.law == NormOptimal(input_change_weight=0.05)
    settings.validate()
    with pytest.raises(learn_settings.LearnError, match="gradient_step is not for"):
        parse_settings({**old, "gradient_step": 0.5}, "old")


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


def test_an_internal_value_error_in_scilc_learn_is_a_bug(tmp_path, capsys, monkeypatch):
    """Kills: scilc learn's main catching ValueError as bad input."""
    folder = tmp_path / "learning"
    learn_ok("init", folder, "--desired-period-s", 2, "--learning-rates", "0.5")
    capsys.readouterr()
    with monkeypatch.context() as patch:

        def broken(*args, **kwargs):
            raise ValueError("an internal mistake reading the state")

        patch.setattr(learn_commands, "read_state", broken)
        assert scilc(["learn", "show", str(folder)]) == 3
    err = capsys.readouterr().err
    assert "Traceback" in err and "internal error" in err
    assert "an internal mistake reading the state" in err
    assert scilc(["learn", "show", str(tmp_path / "nowhere")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert "is not a learning folder" in err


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


def test_a_tiny_cutoff_at_learn_init_is_bad_input(tmp_path, capsys):
    from scilc_drake.app.learn import main as learn_main

    status = learn_main(["init", str(tmp_path / "l"), "--desired-period-s", "4",
                         "--learning-rates", "0.3", "--filter-cutoff-hz", "1e-300"])  # fmt: skip
    err = capsys.readouterr().err
    assert status == 2 and "filter cutoff must be in" in err, err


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


def learn_cli(*args, env=None, timeout=60):
    return subprocess.run(
        [*SCILC_LEARN, *map(str, args)],
        capture_output=True,
        text=True,
        env=env,
        timeout=timeout,
    )


def init_folder_no_cb(folder: Path, *extra) -> None:
    assert learn(["init", str(folder), "--desired-period-s", "4",
                  "--learning-rates", "0.3,0.25,0.2", "--channels", "left,right",
                  *extra]) == 0  # fmt: skip


def one_error(capsys, fragment: str) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and fragment in err[0], err
    return err[0]


def summary(folder: Path) -> dict:
    return json.loads((folder / "summary.json").read_text())


def trial(path: Path, scale: float = 1.0) -> Path:
    path.write_text(
        "time_s,left,right\n"
        + "".join(
            f"{t},{float(scale * np.sin(t))!r},{scale * 0.5!r}\n" for t in range(5)
        )
    )
    return path


# ---- one writer at a time -----------------------------------------------------
def test_a_second_writer_is_refused_while_an_add_commits(tmp_path):
    folder = tmp_path / "f"
    init_folder_no_cb(folder)
    assert learn(["add", str(folder), str(trial(tmp_path / "a.csv"))]) == 0
    # the first add holds the lock, before its commit, until the test lets it
    # go: no time window a busy machine could miss
    release = tmp_path / "release"
    slow = {**os.environ, learn_files.HOLD_ENV: str(release)}
    first = subprocess.Popen(
        [*SCILC_LEARN, "add", str(folder), str(trial(tmp_path / "b.csv", 2.0))],
        env=slow,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 30
    lock = folder / ".lock"
    while not (lock.is_file() and lock.read_text() == str(first.pid)):
        assert time.monotonic() < deadline and first.poll() is None, "no lock taken"
        time.sleep(0.05)
    # inside its critical section (holding the lock, before its commit):
    racing = [
        subprocess.Popen([*SCILC_LEARN, *args], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
        for args in (["undo", str(folder)],
                     ["add", str(folder), str(trial(tmp_path / "c.csv", 3.0))],
                     ["init", str(folder), "--desired-period-s", "4",
                      "--learning-rates", "0.2", "--force"])
    ]  # fmt: skip
    outcomes = [(p.wait(timeout=60), p.stderr.read()) for p in racing]
    shown = learn_cli("show", folder)  # a reader is not refused
    assert first.poll() is None, "the first add did not wait for its release"
    release.touch()
    for status, err in outcomes:
        lines = err.strip().splitlines()
        assert status == 2 and len(lines) == 1, err
        assert "being written by another" in lines[0] and str(first.pid) in lines[0]
    assert shown.returncode == 0 and "1 iteration(s)" in shown.stdout, shown.stderr
    assert first.wait(timeout=60) == 0, first.stderr.read()
    records = summary(folder)["iterations"]
    assert [r["iteration"] for r in records] == [1, 2]  # a's, then b's: none lost
    assert records[1]["max_error"] == pytest.approx(2 * np.hypot(np.sin(2), 0.5))
    assert learn_files.state_indices(folder) == [0, 1, 2]


def test_sigterm_during_an_add_leaves_the_state_before_it(tmp_path):
    folder = tmp_path / "f"
    init_folder_no_cb(folder)
    release = tmp_path / "release"  # never made: the add waits at its commit
    held = {**os.environ, learn_files.HOLD_ENV: str(release)}
    add = subprocess.Popen(
        [*SCILC_LEARN, "add", str(folder), str(trial(tmp_path / "a.csv"))],
        env=held, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    deadline = time.monotonic() + 30
    lock = folder / ".lock"
    while not (lock.is_file() and lock.read_text() == str(add.pid)):
        assert time.monotonic() < deadline and add.poll() is None, "no lock taken"
        time.sleep(0.05)
    add.terminate()
    out, err = add.communicate(timeout=60)
    assert add.returncode == 143 and out == ""
    assert err == (
        "scilc learn: terminated; the folder holds the state before the command "
        "or after it, never half of one\n"
    )
    assert learn_files.state_indices(folder) == [0]
    assert learn(["add", str(folder), str(trial(tmp_path / "a.csv"))]) == 0


# ---- states past 999 ------------------------------------------------------------
def test_state_indexing_goes_past_999(tmp_path, capsys):
    folder = tmp_path / "f"
    init_folder_no_cb(folder)
    with np.load(folder / "states" / "000.npz") as data:
        state = LearningState(data["signal_history"], data["term_history"], 999)
        start = json.loads(str(data["summary_json"]))
    records = [{"iteration": i, "period": 4.0, "max_error": 1.0, "rms_error": 1.0}
               for i in range(1, 1000)]  # fmt: skip
    learn_files.write_state(folder, 999, state, {**start, "iterations": records})
    assert learn(["add", str(folder), str(trial(tmp_path / "a.csv"))]) == 0
    assert learn(["add", str(folder), str(trial(tmp_path / "b.csv", 2.0))]) == 0
    assert (folder / "states" / "1000.npz").is_file()
    assert (folder / "states" / "1001.npz").is_file()
    assert [r["iteration"] for r in summary(folder)["iterations"][-3:]] == [
        999,
        1000,
        1001,
    ]
    capsys.readouterr()
    assert learn(["show", str(folder)]) == 0
    assert "1001 iteration(s)" in capsys.readouterr().out
    assert learn(["undo", str(folder)]) == 0
    assert not (folder / "states" / "1001.npz").exists()
    assert len(summary(folder)["iterations"]) == 1000
    # names the tool does not write are not states
    assert learn_files._state_index("0001.npz") is None
    assert learn_files._state_index("1000.npz") == 1000
    assert learn_files._state_index("012.npz") == 12


# ---- play --out ---------------------------------------------------------------
def test_play_out_never_writes_into_the_folder_or_onto_a_non_file(tmp_path, capsys):
    folder = tmp_path / "f"
    init_folder_no_cb(folder)
    before = snapshot(folder)
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    (tmp_path / "to_fifo").symlink_to(fifo)
    (tmp_path / "to_settings.csv").symlink_to(folder / "settings.yaml")
    existing = tmp_path / "mine.csv"
    existing.write_text("my data\n")
    cases = [
        (folder / "settings.yaml", "inside the learning folder"),
        (folder / "states" / "000.npz", "inside the learning folder"),
        (folder / "signal.csv", "inside the learning folder"),
        (tmp_path / "to_settings.csv", "inside the learning folder"),
        (tmp_path, "is a folder, not a file"),
        (fifo, "is a FIFO (named pipe), not a file"),
        (tmp_path / "to_fifo", "is a FIFO (named pipe), not a file"),
        (existing, "exists; add --force"),
    ]
    for out, fragment in cases:
        capsys.readouterr()
        assert learn(["play", str(folder), "--period-s", "4", "--out", str(out)]) == 2
        one_error(capsys, fragment)
        assert snapshot(folder) == before, out
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)
    assert existing.read_text() == "my data\n"
    args = ["play", str(folder), "--period-s", "4", "--out", str(existing), "--force"]
    assert learn(args) == 0
    assert existing.read_text().startswith("time_s,left,right\n0.0,")
    link = tmp_path / "link.csv"
    link.symlink_to(existing)  # --force through a link: the file it points to
    assert learn([*args[:-2], str(link), "--force"]) == 0
    assert link.is_symlink() and existing.read_text().startswith("time_s,")


def test_play_out_onto_a_device_leaves_the_device(tmp_path, capsys):
    folder = tmp_path / "f"
    init_folder_no_cb(folder)
    device = tmp_path / "null"  # a /dev/null of our own: a slip costs no device
    try:
        os.mknod(device, stat.S_IFCHR | 0o666, os.makedev(1, 3))
    except PermissionError:
        pytest.skip("making a device node needs root")
    for force in ([], ["--force"]):
        capsys.readouterr()
        args = ["play", str(folder), "--period-s", "4", "--out", str(device), *force]
        assert learn(args) == 2
        one_error(capsys, "is a character device, not a file")
        assert stat.S_ISCHR(os.lstat(device).st_mode)


# ---- init's folder --------------------------------------------------------------
def test_init_force_removes_only_what_scilc_wrote(tmp_path):
    folder = tmp_path / "f"
    init_folder_no_cb(folder)
    assert learn(["add", str(folder), str(trial(tmp_path / "a.csv"))]) == 0
    (folder / "notes.txt").write_text("mine")
    (folder / "states" / "keep.txt").write_text("mine too")
    np.savez(folder / "states" / "calibration.npz", x=np.arange(3))
    np.savez(folder / "states" / "0002.npz", x=np.arange(3))  # not a name it writes
    init_folder_no_cb(folder, "--force")
    assert (folder / "notes.txt").read_text() == "mine"
    assert (folder / "states" / "keep.txt").read_text() == "mine too"
    assert (folder / "states" / "calibration.npz").is_file()
    assert (folder / "states" / "0002.npz").is_file()
    assert not (folder / "states" / "001.npz").exists()
    assert learn_files.state_indices(folder) == [0]
    assert summary(folder)["iterations"] == []


def test_init_onto_a_file_or_proc_is_one_line(tmp_path, capsys):
    a_file = tmp_path / "file"
    a_file.write_text("keep me")
    base = ["--desired-period-s", "4", "--learning-rates", "0.2"]
    for folder, fragment in (
        (a_file, "is a regular file, not a folder"),
        (
            Path("/proc/scilc-no-such/learn"),
            "cannot create output folder /proc/scilc-no-such",
        ),
    ):
        for force in ([], ["--force"]):
            capsys.readouterr()
            assert learn(["init", str(folder), *base, *force]) == 2
            one_error(capsys, fragment)
    assert a_file.read_text() == "keep me"


def test_a_failed_init_leaves_no_folder_behind(tmp_path, capsys, monkeypatch):
    real = learn_files.atomic_write

    def disk_full(path, write):
        if Path(path).suffix == ".npz":
            raise OSError(28, "No space left on device")
        real(path, write)

    monkeypatch.setattr(learn_files, "atomic_write", disk_full)
    folder = tmp_path / "new" / "deeper" / "f"
    capsys.readouterr()
    assert learn(["init", str(folder), "--desired-period-s", "4",
                  "--learning-rates", "0.2"]) == 2  # fmt: skip
    one_error(capsys, "No space left on device")
    assert list(tmp_path.iterdir()) == []  # not f, not its parents, not a .lock
    empty = tmp_path / "empty"  # a folder it did not make stays, as it was
    empty.mkdir()
    assert learn(["init", str(empty), "--desired-period-s", "4",
                  "--learning-rates", "0.2"]) == 2  # fmt: skip
    assert empty.is_dir() and list(empty.iterdir()) == []  # no .lock left either
    kept = tmp_path / "kept"  # --force: the user's files stay, scilc's are gone
    kept.mkdir()
    (kept / "notes.txt").write_text("mine")
    assert learn(["init", str(kept), "--desired-period-s", "4",
                  "--learning-rates", "0.2", "--force"]) == 2  # fmt: skip
    assert [p.name for p in kept.iterdir()] == ["notes.txt"]
    # refused options leave nothing either
    monkeypatch.setattr(learn_files, "atomic_write", real)
    assert learn(["init", str(folder), "--desired-period-s", "4",
                  "--learning-rates", "0.2", "--channels", "a b"]) == 2  # fmt: skip
    assert sorted(p.name for p in tmp_path.iterdir()) == ["empty", "kept"]


# ---- init values a later verb would refuse ---------------------------------
@pytest.mark.parametrize(
    "channels",
    ["", "a\nb", "a,b,", "x y", 'a"b', "a'b", "a\tb", "a\rb", "time_s", "a,a",
     "1x", "caf\u00e9", "x" * 65, "a;b"],
)  # fmt: skip
def test_channel_names_are_checked(tmp_path, capsys, channels):
    folder = tmp_path / "f"
    capsys.readouterr()
    assert learn(["init", str(folder), "--desired-period-s", "4",
                  "--learning-rates", "0.2", "--channels", channels]) == 2  # fmt: skip
    one_error(capsys, "--channels")
    assert not folder.exists()


def test_channel_names_the_rule_allows(tmp_path):
    folder = tmp_path / "f"
    assert learn(["init", str(folder), "--desired-period-s", "4", "--learning-rates",
                  "0.2", "--channels", " x.pos, joint-1 ,_u2"]) == 0  # fmt: skip
    assert summary(folder)["channels"] == ["x.pos", "joint-1", "_u2"]


def test_a_filter_cutoff_of_zero_is_off_as_in_a_scenario(tmp_path):
    # 0 is the ilc block's "off" (the scenarios' rule): the same settings as none
    for name, extra in (("zero", ["--filter-cutoff-hz", "0"]), ("none", [])):
        assert learn(["init", str(tmp_path / name), "--desired-period-s", "4",
                      "--learning-rates", "0.2", *extra]) == 0  # fmt: skip
    assert (tmp_path / "zero" / "settings.yaml").read_text() == (
        tmp_path / "none" / "settings.yaml"
    ).read_text()


@pytest.mark.parametrize("cutoff", ["-5", "nan", "inf", "1000", "50"])
def test_a_filter_cutoff_add_would_refuse_is_refused_at_init(tmp_path, capsys, cutoff):
    folder = tmp_path / "f"
    capsys.readouterr()
    assert learn(["init", str(folder), "--desired-period-s", "4", "--learning-rates",
                  "0.2", f"--filter-cutoff-hz={cutoff}"]) == 2  # fmt: skip
    one_error(capsys, "Nyquist frequency 1/(2 grid step) = 50 Hz")
    assert not folder.exists()


@pytest.mark.parametrize(
    "extra, fragment",
    [
        (["--learning-rates", "1e308,1e308"], "overflow on a trial of amplitude 1"),
        (["--learning-rates", "0.2", "--law", "impedance-inverse",
          "--human-stiffness", "1e-300", "--impedance-stiffness", "1e300",
          "--impedance-damping", "1e300"], "overflow on a trial of amplitude 1"),
        (["--learning-rates", "0.2", "--desired-period-s", "1e300",
          "--grid-step-s", "1e295"], "--desired-period-s must be between"),
        (["--learning-rates", "0.2", "--cb", "1,2"], "--cb needs 1 value"),
        (["--learning-rates", "0.2", "--cb", "0"], "--cb entries must be nonzero"),
        (["--learning-rates", "0.2", "--channels", "a,b", "--cb", "1,-0.0"],
         "--cb entries must be nonzero"),
        (["--learning-rates", "0.2", "--memory-m", "-1"], "--memory-m must be >= 0"),
    ],
)  # fmt: skip
def test_init_refuses_what_every_add_would_refuse(tmp_path, capsys, extra, fragment):
    folder = tmp_path / "f"
    capsys.readouterr()
    assert learn(["init", str(folder), "--desired-period-s", "4", *extra]) == 2
    one_error(capsys, fragment)
    assert not folder.exists()


def test_a_filter_cutoff_below_nyquist_learns(tmp_path, capsys):
    folder = tmp_path / "f"
    init_folder_no_cb(folder, "--filter-cutoff-hz", "49")
    assert learn(["add", str(folder), str(trial(tmp_path / "a.csv"))]) == 0
    settings = folder / "settings.yaml"  # a hand-edited one: refused by every verb
    settings.write_text(
        settings.read_text().replace(
            "derivative_filter_cutoff_hz: 49", "derivative_filter_cutoff_hz: 1000"
        )
    )
    for verb in ("show", "undo"):
        capsys.readouterr()
        assert learn([verb, str(folder)]) == 2
        one_error(capsys, "settings.yaml is damaged (ilc.derivative_filter_cutoff_hz")


# ---- overflow ---------------------------------------------------------------------
@pytest.mark.parametrize("value", ["1e308", "1e200", "-1.7e308"])
def test_a_trial_that_overflows_is_refused(tmp_path, value):
    folder = tmp_path / "f"
    init_folder_no_cb(folder)
    before = snapshot(folder)
    bad = tmp_path / "t.csv"
    bad.write_text(f"time_s,left,right\n0,{value},0\n2,0,{value}\n4,0,0\n")
    result = learn_cli("add", folder, bad)
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 2 and len(lines) == 1, result.stderr  # no warnings
    assert "are too large" in lines[0] and str(bad) in lines[0]
    assert snapshot(folder) == before
    assert "Infinity" not in (folder / "summary.json").read_text()


def test_a_summary_never_holds_infinity(tmp_path, capsys):
    folder = tmp_path / "f"
    init_folder_no_cb(folder)
    assert learn(["add", str(folder), str(trial(tmp_path / "a.csv"))]) == 0
    good = snapshot(folder)
    with np.load(folder / "states" / "001.npz") as data:
        arrays = dict(data)
    record = {"iteration": 2, "period": 4.0, "max_error": float("inf"),
              "rms_error": float("nan")}  # fmt: skip
    old = json.loads(str(arrays["summary_json"]))  # as an older scilc wrote it
    old["iterations"].append(record)
    arrays["summary_json"] = np.array(json.dumps(old))
    np.savez(folder / "states" / "002.npz", **arrays)
    capsys.readouterr()
    assert learn(["show", str(folder)]) == 2
    one_error(capsys, "not finite")
    assert "Infinity" not in (folder / "summary.json").read_text()
    assert "NaN" not in (folder / "summary.json").read_text()
    assert learn(["undo", str(folder)]) == 0  # the way out it names
    assert snapshot(folder) == good


# ---- malformed and oversized trial files -------------------------------------
def _npz(path: Path, **arrays) -> Path:
    np.savez(path, **arrays)
    return path


MALFORMED_NPZ = [
    ({"time_s": np.arange(5.0), "left": np.ones(4), "right": np.ones(5)},
     "left has 4 values, time_s has 5"),
    ({"time_s": np.array(0.0), "left": np.array(1.0), "right": np.array(1.0)},
     "must be a 1-D array, it has shape ()"),
    ({"time_s": np.zeros((5, 2)), "left": np.ones(5), "right": np.ones(5)},
     "time_s must be a 1-D array, it has shape (5, 2)"),
    ({"time_s": np.arange(3.0), "left": np.array(["1", "2", "3"]),
      "right": np.ones(3)}, "left is not an array of numbers"),
    ({"time_s": np.arange(3.0), "left": np.ones(3) * 1j, "right": np.ones(3)},
     "left is not an array of numbers"),
    ({"time_s": np.arange(3.0), "left": np.array([1, None, 2], dtype=object),
      "right": np.ones(3)}, "left is not an array of numbers"),
]  # fmt: skip


@pytest.mark.parametrize("arrays, fragment", MALFORMED_NPZ)
def test_a_malformed_npz_trial_is_one_line(tmp_path, capsys, arrays, fragment):
    folder = tmp_path / "f"
    init_folder_no_cb(folder)
    before = snapshot(folder)
    capsys.readouterr()
    assert learn(["add", str(folder), str(_npz(tmp_path / "t.npz", **arrays))]) == 2
    one_error(capsys, fragment)
    assert snapshot(folder) == before


def test_a_ragged_csv_names_the_row(tmp_path, capsys):
    folder = tmp_path / "f"
    init_folder_no_cb(folder)
    bad = tmp_path / "t.csv"
    bad.write_text("time_s,left,right\n0,1,2\n1,2\n2,1,1\n")
    capsys.readouterr()
    assert learn(["add", str(folder), str(bad)]) == 2
    one_error(capsys, "every row needs 3 values (row 3 has 2)")


def _lying_npz(path: Path, rows: int) -> Path:
    """An npz whose time_s header claims ``rows`` rows (holding 16 bytes)."""
    with zipfile.ZipFile(path, "w") as archive:
        for name in ("time_s", "left", "right"):
            with archive.open(f"{name}.npy", "w") as stream:
                np.lib.format.write_array_header_1_0(
                    stream, {"descr": "<f8", "fortran_order": False, "shape": (rows,)}
                )
                stream.write(bytes(16))
    return path


def test_an_npz_is_bounded_by_its_headers_before_loading(tmp_path, capsys):
    folder = tmp_path / "f"
    init_folder_no_cb(folder)
    capsys.readouterr()
    bomb = _lying_npz(tmp_path / "bomb.npz", 10**12)  # 8 TB if allocated
    assert learn(["add", str(folder), str(bomb)]) == 2
    one_error(capsys, "time_s has 1,000,000,000,000 rows; at most 10,000,000")
    compressed = tmp_path / "zeros.npz"  # 3 MB on disk, more rows than allowed
    with zipfile.ZipFile(compressed, "w", zipfile.ZIP_DEFLATED) as archive:
        with archive.open("time_s.npy", "w") as stream:
            np.lib.format.write_array(stream, np.zeros(10_000_001))
    assert compressed.stat().st_size < 1e6
    assert learn(["add", str(folder), str(compressed)]) == 2
    one_error(capsys, "10,000,001 rows; at most 10,000,000")


def test_a_trial_file_is_bounded_by_its_size_before_reading(
    tmp_path, capsys, monkeypatch
):
    folder = tmp_path / "f"
    init_folder_no_cb(folder)
    monkeypatch.setattr(learn_series, "MAX_ROWS", 1000, raising=False)
    big = tmp_path / "big.csv"  # sparse: no disk used, nothing read
    with open(big, "wb") as stream:
        stream.truncate(1000 * 3 * 32 + 2**20 + 1)
    capsys.readouterr()
    assert learn(["add", str(folder), str(big)]) == 2
    one_error(capsys, "is 1,144,577 bytes; at most 1,144,576 (1.14 MB) are read")
    rows = tmp_path / "rows.csv"  # under the byte limit, over the row limit
    rows.write_text("time_s,left,right\n" + "".join(f"{t},0,0\n" for t in range(1001)))
    assert learn(["add", str(folder), str(rows)]) == 2
    one_error(capsys, "1,001 rows; at most 1,000")


# ---- memory bounded before allocation ------------------------------------
def test_play_bounds_rows_times_channels(tmp_path, capsys, monkeypatch):
    folder = tmp_path / "f"
    init_folder_no_cb(folder)
    out = tmp_path / "p.csv"
    monkeypatch.setattr(learn_settings, "physical_memory_bytes", lambda: 1e6)
    capsys.readouterr()  # 4001 rows x 3 cells x 64 B > 0.5 MB
    args = ["play", str(folder), "--period-s", "4", "--rate-hz", "1000"]
    assert learn([*args, "--out", str(out)]) == 2
    one_error(capsys, "the signal (4,001 rows x 2 channel(s)) needs ~0.000768 GB")
    assert not out.exists()


def test_play_of_many_channels_is_refused_at_once(tmp_path, capsys, monkeypatch):
    folder = tmp_path / "f"
    channels = ",".join(f"c{k}" for k in range(1000))
    assert learn(["init", str(folder), "--desired-period-s", "4", "--learning-rates",
                  "0.2", "--channels", channels]) == 0  # fmt: skip
    made = []

    def playable(*args):  # what would compute the 80 GB signal
        made.append(args)
        raise AssertionError("the signal was computed")

    monkeypatch.setattr(learn_commands, "_playable", playable)
    capsys.readouterr()  # 10 million rows x 1000 channels: 80 GB of floats
    assert learn(["play", str(folder), "--period-s", "4", "--rate-hz", "2.5e6",
                  "--out", str(tmp_path / "p.csv")]) == 2  # fmt: skip
    one_error(capsys, "the signal (10,000,001 rows x 1000 channel(s)) needs ~")
    assert made == []  # refused from its size, before it is computed
    assert not (tmp_path / "p.csv").exists()


def test_init_bounds_the_learning_state(tmp_path, capsys, monkeypatch):
    folder = tmp_path / "f"
    monkeypatch.setattr(learn_settings, "physical_memory_bytes", lambda: 2e5)
    capsys.readouterr()  # 401 points x 2 channels x 3 rates x 8 B x 6 > 0.1 MB
    assert learn(["init", str(folder), "--desired-period-s", "4", "--learning-rates",
                  "0.3,0.2,0.1", "--channels", "a,b"]) == 2  # fmt: skip
    one_error(capsys, "the learning state (401 grid points x 2 channel(s) x 3")
    assert not folder.exists()


def test_init_refuses_a_state_beyond_this_machine_at_once(tmp_path, capsys):
    folder = tmp_path / "f"
    channels = ",".join(f"c{k}" for k in range(100))
    rates = ",".join(["0.01"] * 21)  # a million points x 100 x 21 x 8 B x 6: 1e11 B
    capsys.readouterr()
    assert learn(["init", str(folder), "--desired-period-s", "10000", "--learning-rates",
                  rates, "--channels", channels]) == 2  # fmt: skip
    one_error(capsys, "(half this machine's memory) are allowed")
    assert not folder.exists()


# ---- say what a path is; a FIFO never hangs ------------------------------------
def test_paths_that_are_not_files_are_named_so(tmp_path, capsys):
    folder = tmp_path / "f"
    init_folder_no_cb(folder)
    fifo = tmp_path / "trial.csv"
    os.mkfifo(fifo)
    a_dir = tmp_path / "dir.csv"
    a_dir.mkdir()
    for path, fragment in ((a_dir, "is a folder"), (fifo, "is a FIFO")):
        capsys.readouterr()
        assert learn(["add", str(folder), str(path)]) == 2
        assert "not found" not in one_error(capsys, fragment)
    result = learn_cli("add", folder, fifo, timeout=30)  # no hang: never opened
    assert result.returncode == 2 and "is a FIFO" in result.stderr
    a_file = tmp_path / "file"
    a_file.write_text("x")
    assert learn(["show", str(a_file)]) == 2
    one_error(capsys, "is not a learning folder (it is a regular file)")
    (folder / "settings.yaml").unlink()
    (folder / "settings.yaml").mkdir()
    assert learn(["show", str(folder)]) == 2
    one_error(capsys, "settings.yaml is a folder, not a file")


# ---- the help texts --------------------------------------------------------------
def test_the_help_texts_hold_no_raw_rst(capsys):
    texts = []
    for verb in ([], ["init"], ["play"], ["add"], ["undo"], ["show"]):
        with pytest.raises(SystemExit):
            learn([*verb, "--help"])
        texts.append(capsys.readouterr().out)
    assert "--channels" in texts[1] and "--force" in texts[2]
    for text in texts:
        for mark in ("``", ":class:", ":func:", ":mod:", ":meth:", ":data:"):
            assert mark not in text, (mark, text)
