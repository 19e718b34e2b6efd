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
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy.integrate import solve_ivp
from scipy.interpolate import CubicSpline

import scilc_drake.app.learn as learn_module
from scilc_drake.app.cli import main as scilc
from scilc_drake.app.learn import main as learn
from scilc_drake.core.ilc import (
    DTypeLaw,
    LearningGrid,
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
        played = tmp_path / f"signal_{k}.csv"
        result = cli("play", folder, "--period-s", repr(float(period)), "--out", played)
        assert result.returncode == 0, result.stderr
        times, error = robot_trial(played, float(period), tmp_path / f"trial_{k}.csv")
        result = cli("add", folder, tmp_path / f"trial_{k}.csv")
        assert result.returncode == 0, result.stderr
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
        state = ilc.update(state, times, error, float(times[-1]))
    assert np.abs(state.pace_signals[1]).max() > 1e-3  # a slope was learned
    with np.load(sorted((folder / "states").glob("*.npz"))[-1]) as data:
        np.testing.assert_array_equal(data["pace_history"], state.pace_history)
        np.testing.assert_array_equal(data["pace_design"], state.pace_design)
        np.testing.assert_array_equal(data["signal_history"], state.signal_history)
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
    written = learn_module.read_settings(folder)
    assert written.ilc.derivative_filter_cutoff_hz == 10.0
    (folder / "settings.yaml").write_text(FORMAT_1_SETTINGS)
    assert learn_module.read_settings(folder) == written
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
    with pytest.raises(learn_module.LearnError, match="gradient_step is not for"):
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
