"""`scilc learn` against hostile input: each test reproduces a defect found by attacking it.

Each test names the class it closes: concurrent writers, state indexing past
999, play's --out, init's folder handling, channel names, init values a later
verb would refuse, overflow, malformed and oversized trial files, sizes
bounded before allocation, messages about what a path is, the help texts.
"""

import json
import os
import stat
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

import scilc_drake.app.learn as learn_module
import scilc_drake.app.learn_settings as learn_settings
from scilc_drake.app.learn import main as learn
from scilc_drake.core.ilc import LearningState
from tests.helpers import snapshot

SCILC_LEARN = [sys.executable, "-m", "scilc_drake.app.cli", "learn"]
GOOD = "time_s,left,right\n0,0.1,0.2\n2,0.3,0.1\n4,0.0,0.0\n"


def cli(*args, env=None, timeout=60):
    return subprocess.run(
        [*SCILC_LEARN, *map(str, args)],
        capture_output=True,
        text=True,
        env=env,
        timeout=timeout,
    )


def init_folder(folder: Path, *extra) -> None:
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


# ---- 1: one writer at a time -----------------------------------------------------
def test_a_second_writer_is_refused_while_an_add_commits(tmp_path):
    folder = tmp_path / "f"
    init_folder(folder)
    assert learn(["add", str(folder), str(trial(tmp_path / "a.csv"))]) == 0
    slow = {**os.environ, learn_module.PAUSE_ENV: "6"}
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
    shown = cli("show", folder)  # a reader is not refused
    assert first.poll() is None, "the machine was too slow for the 6 s window"
    for status, err in outcomes:
        lines = err.strip().splitlines()
        assert status == 2 and len(lines) == 1, err
        assert "being written by another" in lines[0] and str(first.pid) in lines[0]
    assert shown.returncode == 0 and "1 iteration(s)" in shown.stdout, shown.stderr
    assert first.wait(timeout=60) == 0, first.stderr.read()
    records = summary(folder)["iterations"]
    assert [r["iteration"] for r in records] == [1, 2]  # a's, then b's: none lost
    assert records[1]["max_error"] == pytest.approx(2 * np.hypot(np.sin(2), 0.5))
    assert learn_module.state_indices(folder) == [0, 1, 2]


# ---- 2: states past 999 ------------------------------------------------------------
def test_state_indexing_goes_past_999(tmp_path, capsys):
    folder = tmp_path / "f"
    init_folder(folder)
    with np.load(folder / "states" / "000.npz") as data:
        state = LearningState(data["signal_history"], data["term_history"], 999)
        start = json.loads(str(data["summary_json"]))
    records = [{"iteration": i, "period": 4.0, "max_error": 1.0, "rms_error": 1.0}
               for i in range(1, 1000)]  # fmt: skip
    learn_module.write_state(folder, 999, state, {**start, "iterations": records})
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
    assert learn_module._state_index("0001.npz") is None
    assert learn_module._state_index("1000.npz") == 1000
    assert learn_module._state_index("012.npz") == 12


# ---- 3: play --out ---------------------------------------------------------------
def test_play_out_never_writes_into_the_folder_or_onto_a_non_file(tmp_path, capsys):
    folder = tmp_path / "f"
    init_folder(folder)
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
    init_folder(folder)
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


# ---- 4: init's folder --------------------------------------------------------------
def test_init_force_removes_only_what_scilc_wrote(tmp_path):
    folder = tmp_path / "f"
    init_folder(folder)
    assert learn(["add", str(folder), str(trial(tmp_path / "a.csv"))]) == 0
    (folder / "notes.txt").write_text("mine")
    (folder / "states" / "keep.txt").write_text("mine too")
    np.savez(folder / "states" / "calibration.npz", x=np.arange(3))
    np.savez(folder / "states" / "0002.npz", x=np.arange(3))  # not a name it writes
    init_folder(folder, "--force")
    assert (folder / "notes.txt").read_text() == "mine"
    assert (folder / "states" / "keep.txt").read_text() == "mine too"
    assert (folder / "states" / "calibration.npz").is_file()
    assert (folder / "states" / "0002.npz").is_file()
    assert not (folder / "states" / "001.npz").exists()
    assert learn_module.state_indices(folder) == [0]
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
    real = learn_module.atomic_write

    def disk_full(path, write):
        if Path(path).suffix == ".npz":
            raise OSError(28, "No space left on device")
        real(path, write)

    monkeypatch.setattr(learn_module, "atomic_write", disk_full)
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
    monkeypatch.setattr(learn_module, "atomic_write", real)
    assert learn(["init", str(folder), "--desired-period-s", "4",
                  "--learning-rates", "0.2", "--channels", "a b"]) == 2  # fmt: skip
    assert sorted(p.name for p in tmp_path.iterdir()) == ["empty", "kept"]


# ---- 5, 6: init values a later verb would refuse ---------------------------------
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
    init_folder(folder, "--filter-cutoff-hz", "49")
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


# ---- 7: overflow ---------------------------------------------------------------------
@pytest.mark.parametrize("value", ["1e308", "1e200", "-1.7e308"])
def test_a_trial_that_overflows_is_refused(tmp_path, value):
    folder = tmp_path / "f"
    init_folder(folder)
    before = snapshot(folder)
    bad = tmp_path / "t.csv"
    bad.write_text(f"time_s,left,right\n0,{value},0\n2,0,{value}\n4,0,0\n")
    result = cli("add", folder, bad)
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 2 and len(lines) == 1, result.stderr  # no warnings
    assert "are too large" in lines[0] and str(bad) in lines[0]
    assert snapshot(folder) == before
    assert "Infinity" not in (folder / "summary.json").read_text()


def test_a_summary_never_holds_infinity(tmp_path, capsys):
    folder = tmp_path / "f"
    init_folder(folder)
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


# ---- 8, 9: malformed and oversized trial files -------------------------------------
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
    init_folder(folder)
    before = snapshot(folder)
    capsys.readouterr()
    assert learn(["add", str(folder), str(_npz(tmp_path / "t.npz", **arrays))]) == 2
    one_error(capsys, fragment)
    assert snapshot(folder) == before


def test_a_ragged_csv_names_the_row(tmp_path, capsys):
    folder = tmp_path / "f"
    init_folder(folder)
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
    init_folder(folder)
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
    init_folder(folder)
    monkeypatch.setattr(learn_module, "MAX_ROWS", 1000, raising=False)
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


# ---- 10, 11: memory bounded before allocation ------------------------------------
def test_play_bounds_rows_times_channels(tmp_path, capsys, monkeypatch):
    folder = tmp_path / "f"
    init_folder(folder)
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

    monkeypatch.setattr(learn_module, "_playable", playable)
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


# ---- 12: say what a path is; a FIFO never hangs ------------------------------------
def test_paths_that_are_not_files_are_named_so(tmp_path, capsys):
    folder = tmp_path / "f"
    init_folder(folder)
    fifo = tmp_path / "trial.csv"
    os.mkfifo(fifo)
    a_dir = tmp_path / "dir.csv"
    a_dir.mkdir()
    for path, fragment in ((a_dir, "is a folder"), (fifo, "is a FIFO")):
        capsys.readouterr()
        assert learn(["add", str(folder), str(path)]) == 2
        assert "not found" not in one_error(capsys, fragment)
    result = cli("add", folder, fifo, timeout=30)  # no hang: never opened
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
