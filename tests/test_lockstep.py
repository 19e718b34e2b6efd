"""scilc hardware against scilc robot-sim in one process (hardware.lockstep),
on the tiny LCM task (tests.helpers.tiny_lcm_scenario: 0.4 s trials at
100 Hz): the rounds, the clock they share, the progress and the run folder.
How well the pair learns, against scilc sim2: test_lcm_robot.py."""

import numpy as np
import pytest

from scilc_drake.core.errors import InputError
from scilc_drake.experiments.run_folder import load_checkpoint
from scilc_drake.hardware.lockstep import run_lockstep
from scilc_drake.hardware.protocol import LockstepClock
from tests.helpers import TINY_PERIODS, TINY_TD, tiny_lcm_scenario, with_online_warp

URL = "udpm://239.255.76.99:7691?ttl=0"


def test_three_trials_in_one_process(tmp_path):
    """Three trials into a run folder, the scenario on a udpm:// bus of its own
    (one test: a mutant runs only the tests that call run_lockstep, not those
    sharing a fixture that did)."""
    scenario = tiny_lcm_scenario(3)
    scenario.lcm.url = URL
    out = tmp_path / "run"
    shown = []
    hardware, robot = run_lockstep(scenario, out=out, progress=shown.append)
    both_sides_run_every_trial_on_one_clock(hardware, robot)
    the_callers_scenario_and_the_runs_bus_are_kept(scenario, out)
    progress_gets_each_record_once_in_order(out, hardware, shown)
    the_controller_records_each_trial_as_it_ran(scenario, hardware)


def both_sides_run_every_trial_on_one_clock(hardware, robot):
    records = hardware.checkpoint.summary["iterations"]
    assert [r["iteration"] for r in records] == [1, 2, 3]
    assert [r["period"] for r in records] == pytest.approx(TINY_PERIODS, abs=1e-9)
    assert [r.iteration for r in robot.reports] == [1, 2, 3]
    clock = hardware.clock
    assert isinstance(clock, LockstepClock) and robot.clock is clock
    # one tick of the driver's rate per round
    assert clock._tick_us == 10_000
    assert clock.ticks > sum(round(p / 0.01) for p in TINY_PERIODS)
    # the pair spoke over memq://, both on the same bus
    assert hardware.lcm is robot.lcm
    assert hardware.lcm.get_lcm_url() == "memq://"
    assert hardware.settings.lcm.url == "memq://"
    # every tick of a trial, the robot took the controller's command
    for report in robot.reports:
        assert report.commands["ok"] >= report.status_published - 2


def the_callers_scenario_and_the_runs_bus_are_kept(scenario, out):
    assert scenario.lcm.url == URL  # the caller's settings: not changed
    assert scenario.iterations == 3
    yaml_text, checkpoint = load_checkpoint(out)
    assert URL in yaml_text and "memq" not in yaml_text
    assert len(checkpoint.summary["iterations"]) == 3


def progress_gets_each_record_once_in_order(out, hardware, shown):
    assert shown == hardware.checkpoint.summary["iterations"]
    assert (out / "trajectories.npz").is_file()  # the folder was finished


def test_iterations_caps_both_sides_and_a_resume_shows_only_its_own(tmp_path):
    scenario = tiny_lcm_scenario(3)
    out = tmp_path / "run"
    shown = []
    hardware, robot = run_lockstep(scenario, 1, out=out, progress=shown.append)
    assert [r["iteration"] for r in shown] == [1]
    assert len(robot.periods) == 1 and [r.iteration for r in robot.reports] == [1]
    assert hardware.last_iteration == 1
    assert scenario.iterations == 3  # the caller's settings: not changed
    with pytest.raises(InputError, match="holds another run"):
        run_lockstep(scenario, 1, out=out)  # not replaced without force
    shown.clear()
    run_lockstep(scenario, 1, out=out, force=True, progress=shown.append)
    assert [r["iteration"] for r in shown] == [1]  # replaced with force
    _, checkpoint = load_checkpoint(out)
    shown.clear()
    resumed, robot = run_lockstep(
        scenario, 2, out=out, resume=checkpoint, progress=shown.append
    )
    assert [r["iteration"] for r in shown] == [2]
    assert [r.iteration for r in robot.reports] == [2]
    assert [r["iteration"] for r in resumed.checkpoint.summary["iterations"]] == [1, 2]


def the_controller_records_each_trial_as_it_ran(scenario, hardware):
    summary, arrays = hardware.checkpoint.summary, hardware.checkpoint.trajectories
    assert {k: summary[k] for k in ("simulation", "law", "method")} == {
        "simulation": "hardware",
        "law": scenario.ilc.law_name,
        "method": scenario.ilc.method,
    }
    assert summary["period_knowledge"] == "oracle"
    assert summary["lcm_url"] == "memq://" and summary["rate_hz"] == 100.0
    assert summary["task_space"] == "xyz"
    assert summary["joints"] == [f"panda_joint{k}" for k in range(1, 8)]
    assert summary["error_source"] == (
        "estimated: X_h = X + Kh^-1 F_h (the scenario's human stiffness; the "
        "robot does not see the human's path)"
    )
    np.testing.assert_allclose(arrays["periods"], TINY_PERIODS, atol=1e-9)
    assert hardware.checkpoint.learning_state.iteration == 3
    assert hardware.interrupted_trial is None  # every trial ended
    Kh = np.asarray(scenario.Kh)
    for record, period in zip(summary["iterations"], TINY_PERIODS, strict=True):
        i = record["iteration"]
        ticks = round(period / 0.01)
        # one command and one status per tick, at t = 0, 10 ms, ..., T
        assert record["commands_sent"] == ticks + 1
        assert record["statuses_received"] == ticks + 1
        assert record["status_rate_hz"] == pytest.approx((ticks + 1) / period)
        assert 0 <= record["torque_limited_ticks"] <= ticks + 1
        assert record["played_period"] == record["period"]  # the oracle's
        assert record["realtime_rate"] is None  # lockstep: nothing measured
        assert record["command_period_ms_max"] is None
        times = arrays[f"time_{i:03d}"]
        np.testing.assert_allclose(times, np.arange(ticks + 1) * 0.01, atol=1e-9)
        X, X_h, F_h = (arrays[f"{name}_{i:03d}"] for name in ("X", "X_h", "F_h"))
        assert X.shape == F_h.shape == arrays[f"X_r_{i:03d}"].shape == (ticks + 1, 3)
        assert arrays[f"q_{i:03d}"].shape == (ticks + 1, 7)
        np.testing.assert_allclose(Kh @ (X_h - X).T, F_h.T, atol=1e-9)
        assert record["max_force"] == pytest.approx(np.linalg.norm(F_h, axis=1).max())
        assert record["max_error"] == pytest.approx(
            np.linalg.norm(X - X_h, axis=1).max()
        )


def test_the_online_phase_in_lockstep_keeps_each_trials_estimate(tmp_path):
    """period_knowledge online under a warp, on the tiny task: the phase
    estimator starts each trial at phase 0 and the rate the learner plays
    (predicted from the last period: Td / T_(i-1), 1 for both here), and
    the estimate as it ran, [sigma, dsigma/dt], is kept with each trial."""
    scenario = with_online_warp(tiny_lcm_scenario(2))
    hardware, _ = run_lockstep(scenario, out=tmp_path / "run")
    arrays = hardware.checkpoint.trajectories
    assert hardware.checkpoint.summary["period_knowledge"] == "online"
    # trial 2 is played at trial 1's length (the predictor 'last'), and its
    # length is what the robot ran (0.38 s)
    records = hardware.checkpoint.summary["iterations"]
    assert [r["played_period"] for r in records] == pytest.approx([0.4, 0.4])
    assert [r["period"] for r in records] == pytest.approx(TINY_PERIODS[:2])
    assert sorted(k for k in arrays if k.startswith("phase_estimate")) == [
        "phase_estimate_001",
        "phase_estimate_002",
    ]
    for iteration in (1, 2):
        estimate = arrays[f"phase_estimate_{iteration:03d}"]
        assert estimate.ndim == 2 and estimate.shape[1] == 2
        assert estimate.shape[0] >= round(TINY_PERIODS[iteration - 1] / 0.01)
        np.testing.assert_allclose(estimate[0], [0.0, 1.0])
        assert 0.9 * TINY_TD < estimate[-1, 0] <= TINY_TD + 1e-12
