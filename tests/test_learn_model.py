"""scilc learn with a model-based law: the model is an impulse response
identified from the folder's own logged trials (`identify`), then used by
norm-optimal ILC on a robot whose plant the tool never sees (here a
first-order system integrated by SciPy, its trials of varying length)."""

import re

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.interpolate import interp1d

from scilc_drake.app.learn import main
from tests.helpers import exactly


def learn(args) -> int:
    return main([str(a) for a in args])


TD = 2.0  # s
STEP = 0.02  # the grid step (s)


def desired(task_time):
    return np.sin(np.pi * task_time) + 0.5 * np.sin(2 * np.pi * task_time / TD)


def run_trial(folder, tmp_path, period, index):
    """Play the folder's signal for a trial of ``period`` on dx/dt = -3 x + 4 u,
    y = x (x(0) = 0, u linearly interpolated), log e = y_d(s) - y as a trial."""
    played = tmp_path / f"u_{index}.csv"
    assert learn(["play", folder, "--period-s", str(period), "--out", played]) == 0
    table = np.loadtxt(played, delimiter=",", skiprows=1)
    times, inputs = table[:, 0], table[:, 1]
    signal = interp1d(times, inputs, fill_value="extrapolate")
    solution = solve_ivp(
        lambda t, x: -3.0 * x + 4.0 * signal(t), (0.0, times[-1]), [0.0],
        t_eval=times, rtol=1e-10, atol=1e-12, max_step=STEP / 4,
    )  # fmt: skip
    error = desired(times * TD / period) - solution.y[0]
    trial = tmp_path / f"trial_{index}.csv"
    rows = "\n".join(
        f"{float(t)!r},{float(e)!r}" for t, e in zip(times, error, strict=True)
    )
    trial.write_text("time_s,u\n" + rows + "\n")
    assert learn(["add", folder, trial]) == 0
    return float(np.max(np.abs(error)))


PERIODS = [2.0, 2.1, 1.9, 2.05, 1.95, 2.0]


def test_identify_then_norm_optimal_learns_the_robot_in_one_trial(tmp_path, capsys):
    explore = tmp_path / "explore"
    common = ["--desired-period-s", str(TD), "--grid-step-s", str(STEP)]
    assert learn(["init", explore, *common, "--learning-rates", "0.5"]) == 0
    explored = [run_trial(explore, tmp_path, p, k) for k, p in enumerate(PERIODS[:3])]
    response = tmp_path / "response.csv"
    assert learn(["identify", explore, "--taps", "60", "--out", response]) == 0
    assert "residual" in capsys.readouterr().out
    taps = np.loadtxt(response, delimiter=",", skiprows=1)
    # the plant's ZOH impulse response on the grid: h_k = (4/3)(1 - e^-3h) e^-3hk
    pole = np.exp(-3.0 * STEP)
    exact = (4.0 / 3.0) * (1.0 - pole) * pole ** np.arange(60)
    assert taps[:, 0] == pytest.approx(np.arange(60) * STEP)
    # the trials played splines, not held steps, and ran at other paces: the
    # fit is the plant's response to within a few per cent of its peak
    assert np.max(np.abs(taps[:, 1] - exact)) < 0.1 * exact.max()
    model = tmp_path / "model"
    assert learn(["init", model, *common, "--learning-rates", "1", "--law",
                  "norm-optimal", "--impulse-response", response,
                  "--input-change-weight", "0.001"]) == 0  # fmt: skip
    errors = [run_trial(model, tmp_path, p, 10 + k) for k, p in enumerate(PERIODS)]
    assert errors[1] < 0.05 * errors[0], errors  # one update: below 5 %
    # then a floor of a few per cent: the periods change by 5-10 % from trial
    # to trial and the plant runs in real time (the pace basis's subject)
    assert max(errors[1:]) < 0.1 * errors[0], errors
    # the D-type law of the exploration folder was still at half after 2
    assert explored[2] > 0.3 * explored[0]
    assert learn(["show", model]) == 0
    assert "impulse response of 60 taps" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["--law", "norm-optimal"], "needs --impulse-response"),
        (["--input-change-weight", "0.1"], "--input-change-weight is not for --law d-type"),
        (["--law", "gradient", "--impulse-response", "RESPONSE",
          "--input-change-weight", "0.1"], "is not for --law gradient"),
        (["--law", "norm-optimal", "--impulse-response", "RESPONSE",
          "--input-change-weight", "-1"], "--input-change-weight must be in [1e-12, 1e+06], got -1.0"),
        (["--impulse-response", "RESPONSE"], "is for the model-based laws"),
        (["--law", "gradient", "--impulse-response", "RESPONSE", "--gradient-step",
          "1e300"], "must be in [1e-09, 100]"),
        (["--law", "inverse", "--impulse-response", "BADLAGS"], "time_s must be 0"),
    ],
)  # fmt: skip
def test_bad_model_settings_are_one_line_and_exit_two(tmp_path, capsys, args, fragment):
    response = tmp_path / "response.csv"
    response.write_text("time_s,u\n0,0.1\n0.02,0.05\n")
    bad = tmp_path / "bad.csv"
    bad.write_text("time_s,u\n0,0.1\n0.5,0.05\n")
    args = [str(response) if a == "RESPONSE" else str(bad) if a == "BADLAGS" else a
            for a in args]  # fmt: skip
    status = learn(["init", tmp_path / "f", "--desired-period-s", "1",
                    "--grid-step-s", "0.02", "--learning-rates", "1", *args])  # fmt: skip
    err = capsys.readouterr().err
    assert status == 2, err
    assert len(err.strip().splitlines()) == 1 and fragment in err, err
    assert not (tmp_path / "f").exists()


def test_identify_needs_two_kept_trials(tmp_path, capsys):
    folder = tmp_path / "f"
    assert learn(["init", folder, "--desired-period-s", str(TD), "--grid-step-s",
                  str(STEP), "--learning-rates", "0.5"]) == 0  # fmt: skip
    out = tmp_path / "r.csv"
    assert learn(["identify", folder, "--out", out]) == 2
    assert "keeps no trials" in capsys.readouterr().err
    run_trial(folder, tmp_path, 2.0, 0)
    assert learn(["identify", folder, "--out", out]) == 2
    assert "identify needs two or more" in capsys.readouterr().err
    run_trial(folder, tmp_path, 2.0, 1)
    assert learn(["identify", folder, "--taps", "0", "--out", out]) == 2
    assert "--taps must be 1 to" in capsys.readouterr().err
    assert not out.exists()


def test_identify_refuses_a_tampered_state_and_a_one_tap_response_loads(
    tmp_path, capsys
):
    folder = tmp_path / "f"
    assert learn(["init", folder, "--desired-period-s", str(TD), "--grid-step-s",
                  str(STEP), "--learning-rates", "0.5"]) == 0  # fmt: skip
    for k, period in enumerate((2.0, 2.1)):
        run_trial(folder, tmp_path, period, k)
    one = tmp_path / "one.csv"
    assert learn(["identify", folder, "--taps", "1", "--out", one]) == 0
    # a 1-tap response is an impulse response too (it read as "a trial needs
    # at least two samples")
    assert learn(["init", tmp_path / "g", "--desired-period-s", str(TD),
                  "--grid-step-s", str(STEP), "--learning-rates", "1", "--law",
                  "norm-optimal", "--impulse-response", one]) == 0  # fmt: skip
    capsys.readouterr()
    # the last state with a NaN input kept for identify: damaged, one line
    state = sorted((folder / "states").glob("*.npz"))[-1]
    with np.load(state) as data:
        arrays = {name: data[name] for name in data.files}
    arrays["identification_inputs"][0, 3, 0] = np.nan
    np.savez(state, **arrays)
    out = tmp_path / "r.csv"
    assert learn(["identify", folder, "--out", out]) == 2
    err = capsys.readouterr().err
    assert "damaged (non-finite identification arrays)" in err and not out.exists()
    # --out inside the folder names what identify writes
    assert learn(["identify", folder, "--out", folder / "h.csv"]) == 2
    assert "write the impulse response elsewhere" in capsys.readouterr().err


def test_an_impulse_response_too_costly_for_the_grid_is_refused(tmp_path, capsys):
    response = tmp_path / "long.csv"
    rows = "\n".join(f"{k * 0.001!r},{0.5**k!r}" for k in range(2000))
    response.write_text("time_s,u\n" + rows + "\n")
    # 100 s on a 1 ms grid: 100,001 points x 2000^2 = 4e11 operations a trial
    status = learn(["init", tmp_path / "f", "--desired-period-s", "100",
                    "--grid-step-s", "0.001", "--learning-rates", "1", "--law",
                    "norm-optimal", "--impulse-response", response])  # fmt: skip
    err = capsys.readouterr().err
    assert status == 2 and "operations per trial" in err, err
    assert not (tmp_path / "f").exists()


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["--law", "norm-optimal", "--input-change-weight", "0"], "must be in [1e-12, 1e+06], got 0.0"),
        (["--law", "inverse", "--inverse-filter-cutoff-hz", "30"],
         "--inverse-filter-cutoff-hz:"),  # above the 0.02 s grid's 25 Hz
    ],
)  # fmt: skip
def test_a_model_laws_parameter_is_checked_at_init(tmp_path, capsys, args, fragment):
    response = tmp_path / "response.csv"
    response.write_text("time_s,u\n0,0.1\n0.02,0.05\n")
    status = learn(["init", tmp_path / "f", "--desired-period-s", "1",
                    "--grid-step-s", "0.02", "--learning-rates", "1",
                    "--impulse-response", response, *args])  # fmt: skip
    err = capsys.readouterr().err
    assert status == 2 and fragment in err, err


def kept(folder):
    """The identification arrays of the folder's current state."""
    state = sorted((folder / "states").glob("*.npz"))[-1]
    with np.load(state) as data:
        return {name: data[name] for name in data.files}, state


def test_the_last_ten_trials_are_kept_and_a_short_one_is_nan_past_its_end(
    tmp_path, capsys
):
    folder = tmp_path / "f"
    assert learn(["init", folder, "--desired-period-s", str(TD), "--grid-step-s",
                  str(STEP), "--learning-rates", "0.5", "--method",
                  "zero-fill"]) == 0  # fmt: skip
    for k in range(11):
        played_before = kept(folder)[0]["signal_history"][0].copy()
        run_trial(folder, tmp_path, 1.5 if k == 10 else 2.0, k)
    arrays, state = kept(folder)
    inputs, signals = arrays["identification_inputs"], arrays["identification_signals"]
    assert inputs.shape[0] == 10  # the last ten of eleven
    np.testing.assert_array_equal(inputs[-1], played_before)  # trial 11's signal
    # zero-fill: the 1.5 s trial reached 76 of the 101 grid points
    assert np.isnan(signals[-1, 76:]).all() and np.isfinite(signals[-1, :76]).all()
    capsys.readouterr()
    out = tmp_path / "r.csv"
    assert learn(["identify", folder, "--taps", "101", "--out", out]) == 2
    assert "--taps must be 1 to 100" in capsys.readouterr().err
    # an infinite learning signal, or arrays of another grid: a damaged state
    for damage in ("inf", "shape"):
        broken = dict(arrays)
        if damage == "inf":
            broken["identification_signals"] = signals.copy()
            broken["identification_signals"][0, 3, 0] = np.inf
        else:
            broken["identification_inputs"] = np.zeros((10, 102, 1))
            broken["identification_signals"] = np.zeros((10, 102, 1))
        np.savez(state, **broken)
        assert learn(["identify", folder, "--out", out]) == 2
        assert "is damaged" in capsys.readouterr().err, damage
    assert not out.exists()


def test_identify_bounds_its_work_and_learn_refuses_underscored_numbers(
    tmp_path, capsys, monkeypatch
):
    import scilc_drake.app.learn_identify as learn_identify

    folder = tmp_path / "f"
    assert learn(["init", folder, "--desired-period-s", str(TD), "--grid-step-s",
                  str(STEP), "--learning-rates", "0.5"]) == 0  # fmt: skip
    for k, period in enumerate((2.0, 2.1)):
        run_trial(folder, tmp_path, period, k)
    capsys.readouterr()
    monkeypatch.setattr(learn_identify, "MAX_IDENTIFY_WORK", 1e5)
    out = tmp_path / "r.csv"
    assert learn(["identify", folder, "--taps", "60", "--out", out]) == 2
    assert "operations (at most 1e+05)" in capsys.readouterr().err
    assert not out.exists()
    # Python's float() reads 1_0 as 10: not a learning rate
    assert learn(["init", tmp_path / "g", "--desired-period-s", "1",
                  "--learning-rates", "1_0"]) == 2  # fmt: skip
    assert "needs comma-separated numbers" in capsys.readouterr().err


# ---- identify on a plant it can fit exactly -------------------------------------------
FIR = np.array([0.5, 0.25, 0.125])  # the learning signal at j + 1 + k per unit at j


def fir_trial(folder, tmp_path, index, taps=FIR, channels=1):
    """Play the folder's signal for a trial of Td on the grid's FIR plant
    y_j = sum_k taps_k u_{j-1-k} (channel c's taps times c + 1), and add
    e = sin(pi t) - y as a trial."""
    played = tmp_path / f"u_{index}.csv"
    assert learn(["play", folder, "--period-s", str(TD), "--out", played]) == 0
    table = np.loadtxt(played, delimiter=",", skiprows=1, ndmin=2)
    times, inputs = table[:, 0], table[:, 1:]
    columns = []
    for c in range(channels):
        y = np.convolve(inputs[:, c], (c + 1) * np.asarray(taps))[: times.size]
        y = np.concatenate([[0.0], y[:-1]])  # one step of delay
        columns.append(np.sin(np.pi * times) - y)
    rows = "\n".join(
        ",".join(f"{float(v)!r}" for v in (t, *values))
        for t, values in zip(times, np.column_stack(columns), strict=True)
    )
    names = ",".join(f"u{c}" for c in range(channels)) if channels > 1 else "u"
    trial = tmp_path / f"trial_{index}.csv"
    trial.write_text(f"time_s,{names}\n{rows}\n")
    assert learn(["add", folder, trial]) == 0


def test_identify_recovers_an_fir_plants_taps_per_channel(tmp_path, capsys):
    folder = tmp_path / "f"
    assert learn(["init", folder, "--desired-period-s", str(TD), "--grid-step-s",
                  str(STEP), "--learning-rates", "0.5,0.25",
                  "--channels", "u0,u1"]) == 0  # fmt: skip
    for k in range(3):
        fir_trial(folder, tmp_path, k, channels=2)
    capsys.readouterr()
    out = tmp_path / "h.csv"
    assert learn(["identify", folder, "--taps", "3", "--out", out]) == 0
    line = capsys.readouterr().out.strip()
    assert re.fullmatch(
        rf"learn: impulse response of 3 taps from 3 trials -> {re.escape(str(out))} "
        r"\(u0 residual [-+.e\d]+; u1 residual [-+.e\d]+: the part of the trials' "
        r"changes it does not explain\); use it with scilc learn init --law "
        r"norm-optimal --impulse-response FILE",
        line,
    ), line
    residuals = [float(r) for r in re.findall(r"residual ([-+.e\d]+)", line)]
    assert all(0 <= r < 1e-6 for r in residuals)
    assert out.read_text().splitlines()[0] == "time_s,u0,u1"
    table = np.loadtxt(out, delimiter=",", skiprows=1)
    np.testing.assert_allclose(table[:, 0], [0.0, STEP, 2 * STEP], rtol=1e-12)
    np.testing.assert_allclose(table[:, 1], FIR, rtol=1e-6)
    np.testing.assert_allclose(table[:, 2], 2 * FIR, rtol=1e-6)
    # --force replaces the file; without it, it is kept
    assert learn(["identify", folder, "--taps", "2", "--out", out]) == 2
    assert learn(["identify", folder, "--taps", "2", "--out", out, "--force"]) == 0
    assert np.loadtxt(out, delimiter=",", skiprows=1).shape == (2, 3)


def _error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


def test_identifys_refusals_are_whole_lines(tmp_path, capsys):
    folder = tmp_path / "f"
    assert learn(["init", folder, "--desired-period-s", str(TD), "--grid-step-s",
                  str(STEP), "--learning-rates", "0.5"]) == 0  # fmt: skip
    out = tmp_path / "r.csv"
    capsys.readouterr()
    assert learn(["identify", folder, "--out", out]) == 2
    assert _error_line(capsys) == (
        f"scilc learn: error: {folder} keeps no trials to identify from yet (add "
        "trials first; states written before this version keep none)"
    )
    fir_trial(folder, tmp_path, 0)
    capsys.readouterr()
    assert learn(["identify", folder, "--out", out]) == 2
    assert _error_line(capsys) == (
        f"scilc learn: error: {folder} keeps 1 trial; identify needs two or more "
        "with different inputs"
    )
    fir_trial(folder, tmp_path, 1)
    capsys.readouterr()
    for taps in ("0", "101", "-3"):
        assert learn(["identify", folder, "--taps", taps, "--out", out]) == 2
        assert _error_line(capsys) == (
            "scilc learn: error: --taps must be 1 to 100 (the grid's 101 points), "
            f"got {taps}"
        )
    for ridge in ("-1e-9", "nan", "inf"):
        assert learn(["identify", folder, f"--ridge={ridge}", "--out", out]) == 2
        assert _error_line(capsys) == (
            f"scilc learn: error: --ridge must be >= 0, got {float(ridge)}"
        )
    # identify writes CSV: another suffix is refused before anything is written
    for name in ("r.npz", "r.json", "r"):
        assert learn(["identify", folder, "--out", tmp_path / name]) == 2
        assert _error_line(capsys) == (
            f"scilc learn: error: --out {tmp_path / name}: the impulse response is "
            "written as a CSV table; name it r.csv"
        )
        assert not (tmp_path / name).exists()
    # the largest taps and no ridge are allowed
    assert learn(["identify", folder, "--taps", "100", "--ridge", "0", "--out",
                  out]) == 0  # fmt: skip
    assert np.loadtxt(out, delimiter=",", skiprows=1).shape == (100, 2)
    # --ridge reaches the fit: a heavy one shrinks the taps
    heavy = tmp_path / "heavy.csv"
    assert learn(["identify", folder, "--taps", "100", "--ridge", "1e3", "--out",
                  heavy]) == 0  # fmt: skip
    free = np.loadtxt(out, delimiter=",", skiprows=1)[:, 1]
    shrunk = np.loadtxt(heavy, delimiter=",", skiprows=1)[:, 1]
    assert np.linalg.norm(shrunk) < 0.5 * np.linalg.norm(free)


def test_identifys_work_bound_counts_trial_pairs_points_and_taps(
    tmp_path, capsys, monkeypatch
):
    import scilc_drake.app.learn_identify as learn_identify

    folder = tmp_path / "f"
    assert learn(["init", folder, "--desired-period-s", str(TD), "--grid-step-s",
                  str(STEP), "--learning-rates", "0.5"]) == 0  # fmt: skip
    for k in range(3):
        fir_trial(folder, tmp_path, k)
    capsys.readouterr()
    out = tmp_path / "r.csv"
    # 2 differences x 101 points x 3^2 taps = 1818 operations: at the bound, run
    monkeypatch.setattr(learn_identify, "MAX_IDENTIFY_WORK", 1818)
    assert learn(["identify", folder, "--taps", "3", "--out", out]) == 0
    capsys.readouterr()
    monkeypatch.setattr(learn_identify, "MAX_IDENTIFY_WORK", 1817)
    assert learn(["identify", folder, "--taps", "3", "--out", out, "--force"]) == 2
    assert _error_line(capsys) == (
        "scilc learn: error: identify: 3 trials x 101 points x 3^2 taps is "
        "1.82e+03 operations (at most 2e+03): use fewer taps"
    )
    # the memory it needs: 8 bytes x points x taps x 3
    needed = []
    monkeypatch.setattr(
        learn_identify, "check_memory", lambda size, what: needed.append((size, what))
    )
    assert learn(["identify", folder, "--taps", "2", "--out", out, "--force"]) == 0
    assert needed == [(8.0 * 101 * 2 * 3, "the identification (101 points x 2 taps)")]


def test_identify_refuses_a_fit_that_fails_or_is_not_finite(
    tmp_path, capsys, monkeypatch
):
    import scilc_drake.app.learn_identify as learn_identify

    folder = tmp_path / "f"
    assert learn(["init", folder, "--desired-period-s", str(TD), "--grid-step-s",
                  str(STEP), "--learning-rates", "0.5"]) == 0  # fmt: skip
    for k in range(2):
        fir_trial(folder, tmp_path, k)
    capsys.readouterr()
    out = tmp_path / "r.csv"

    def singular(*args):
        raise np.linalg.LinAlgError("Singular   matrix")

    monkeypatch.setattr(learn_identify, "identify_impulse_response", singular)
    assert learn(["identify", folder, "--out", out]) == 2
    assert _error_line(capsys) == (
        "scilc learn: error: identify, channel u: Singular matrix"
    )
    for impulse, residual in (([np.inf], 0.0), ([1.0], np.nan)):
        monkeypatch.setattr(
            learn_identify,
            "identify_impulse_response",
            lambda *args, i=impulse, r=residual: (np.array(i), r),
        )
        assert learn(["identify", folder, "--taps", "1", "--out", out]) == 2
        assert _error_line(capsys) == (
            "scilc learn: error: identify, channel u: the fit is not finite (the "
            "trials' values are too large)"
        )
    assert not out.exists()


def test_an_impulse_response_file_reads_as_its_columns_at_the_grid_step(tmp_path):
    from scilc_drake.app.learn_identify import read_impulse_response
    from scilc_drake.app.learn_settings import LearnError

    path = tmp_path / "h.csv"
    path.write_text("time_s,a,b\n0,1,4\n0.5,2,5\n1.0,3,6\n")
    assert read_impulse_response(path, ["a", "b"], 0.5) == [[1, 2, 3], [4, 5, 6]]
    path.write_text("time_s,a\n0,1\n0.5,2\n1.5,3\n")
    with pytest.raises(
        LearnError,
        match=exactly(
            f"{path}: time_s must be 0, 0.5, 1, ... (the grid step --grid-step-s; "
            "one row per tap)"
        ),
    ):
        read_impulse_response(path, ["a"], 0.5)
    path.write_text("time_s,a\n0,1\n0.5000001,2\n")  # 2e-7 of a step off
    with pytest.raises(LearnError, match="time_s must be 0, 0.5, 1, ..."):
        read_impulse_response(path, ["a"], 0.5)
    path.write_text("time_s,a\n0,1\n0.5000000001,2\n")  # 2e-10 off: a step
    assert read_impulse_response(path, ["a"], 0.5) == [[1.0, 2.0]]
    # the tolerance is 1e-9 of a step plus 1e-9 of the lag (1e-9 s at 0.5),
    # not NumPy's default 1e-8
    path.write_text("time_s,a\n0,1\n0.5000000018,2\n")
    with pytest.raises(LearnError, match="time_s must be 0, 0.5, 1, ..."):
        read_impulse_response(path, ["a"], 0.5)
    path.write_text("time_s,a\n0,1.5\n")  # one tap: h_0 alone (a trial needs 2)
    assert read_impulse_response(path, ["a"], 0.5) == [[1.5]]
    path.write_text("time_s,a\n")
    with pytest.raises(
        LearnError,
        match=exactly(f"{path}: a --impulse-response file needs at least 1 row(s)"),
    ):
        read_impulse_response(path, ["a"], 0.5)
    from scilc_drake.core.ilc.impulse_response import MAX_TAPS

    rows = "".join(f"{k * 0.5!r},0\n" for k in range(MAX_TAPS + 1))
    path.write_text("time_s,a\n" + rows)  # more taps than a law takes
    with pytest.raises(
        LearnError,
        match=exactly(f"{path}: {MAX_TAPS + 1:,} rows; at most {MAX_TAPS:,}"),
    ):
        read_impulse_response(path, ["a"], 0.5)
    path.write_text("time_s,a\n" + rows.rsplit("\n", 2)[0] + "\n")
    assert len(read_impulse_response(path, ["a"], 0.5)[0]) == MAX_TAPS
