"""scilc hardware against scilc robot-sim, the two programs together: one
process over memq:// (tick by tick, deterministic) and two processes over UDP
multicast in a private network namespace; the agreement with scilc sim2, the
watchdog and resume, what a careless user or an attacker sends. Each program
on its own: test_robot_sim.py, test_hardware_controller.py; their messages:
test_trial_protocol.py.

The short scenario is panda_circle at Td = 2 s (its paths' rates with it),
trials of 2.0, 1.9 and 2.1 s: the arm, gains and learning of the Panda
scenario in a few seconds of real time.
"""

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from drake import lcmt_panda_command
from pydrake.lcm import DrakeLcm

from scilc_drake.app.cli import main
from scilc_drake.experiments.run_folder import load_checkpoint
from scilc_drake.experiments.scenarios import (
    ScenarioError,
    dump_scenario,
)
from scilc_drake.experiments.sim2 import run_sim2
from scilc_drake.hardware.controller import HardwareController
from scilc_drake.hardware.lockstep import run_lockstep
from scilc_drake.hardware.protocol import (
    LcmRobotError,
    LockstepClock,
    TrialChannel,
)
from scilc_drake.hardware.robot_sim import RobotSim
from tests.helpers import LCM_PERIODS, LCM_TD, short_scenario, with_online_warp

TD, PERIODS = LCM_TD, LCM_PERIODS


@pytest.fixture(scope="module")
def sim2_records():
    summary, _ = run_sim2(short_scenario())
    return summary["iterations"]


@pytest.fixture(scope="module")
def lockstep(tmp_path_factory):
    out = tmp_path_factory.mktemp("lockstep") / "run"
    hardware, robot = run_lockstep(short_scenario(), out=out)
    return out, hardware.checkpoint.summary["iterations"], robot.report()


def test_one_process_agrees_with_sim2_and_learns(lockstep, sim2_records):
    """The 1 kHz sampled loop over LCM (ZOH torques, one tick of latency each
    way, the force from tau_ext through a 30 Hz low-pass) against the
    continuous diagram of scilc sim2: within 3 % per trial here (measured
    1.6 % at this Td of 2 s, 0.2 % at 4 s and at the paper's 10 s)."""
    out, records, report = lockstep
    assert [r["iteration"] for r in records] == [1, 2, 3]
    for record, robot_trial, truth in zip(
        records, report["trials"], sim2_records, strict=True
    ):
        assert record["period"] == pytest.approx(truth["period"], abs=1e-9)
        # what the robot's human felt, and what the controller estimated
        assert robot_trial["max_force"] == pytest.approx(truth["max_force"], rel=0.03)
        assert robot_trial["max_error"] == pytest.approx(truth["max_error"], rel=0.03)
        assert record["max_force"] == pytest.approx(robot_trial["max_force"], rel=0.03)
    forces = [r["max_force"] for r in records]
    assert forces[2] < forces[1] < forces[0]  # the learning converges
    assert forces[2] < 0.7 * forces[0]
    # the controller's commands pass the driver's rules: only a trial's first
    # ticks see a command from before it (the rest between trials), expired
    for trial in report["trials"]:
        commands = trial["commands"]
        assert commands["ok"] >= trial["status_published"] - 3
        assert commands["mode"] == commands["size"] == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["simulation"] == "hardware"
    assert load_checkpoint(out)[1].learning_state.iteration == 3


def _tick_all(systems_steps, rounds, clock):
    for _ in range(rounds):
        for steps in systems_steps:
            next(steps, None)
        clock.advance()


def test_watchdog_stops_commanding_and_the_run_resumes(tmp_path, lockstep):
    """robot-sim dies in trial 2: the controller stops within lcm.watchdog_s
    (plus a tick) with one line, the folder holds trial 1, and a resumed run
    gives trial 2 as the unbroken run did."""
    scenario = short_scenario(2)
    out = tmp_path / "run"
    lcm = DrakeLcm("memq://")
    clock = LockstepClock(1e-3)
    robot = RobotSim(scenario, lcm, clock)
    hardware = HardwareController(scenario, lcm, clock, out=out)
    robot_steps, hardware_steps = robot.steps(), hardware.steps()
    try:
        while len(robot.reports) < 1 or robot._in_trial is False:
            next(robot_steps)
            next(hardware_steps)
            clock.advance()
        _tick_all([robot_steps, hardware_steps], 500, clock)  # 0.5 s into trial 2
        died = clock.monotonic()
        with pytest.raises(LcmRobotError, match="watchdog: no PANDA_STATUS") as error:
            for _ in range(10_000):
                next(hardware_steps)
                clock.advance()
        stopped_after_s = clock.monotonic() - died
        assert stopped_after_s <= scenario.lcm.watchdog_s + 2e-3
        assert "in trial 2" in str(error.value)
    finally:
        hardware.finish()
    _, checkpoint = load_checkpoint(out)
    assert len(checkpoint.summary["iterations"]) == 1
    resumed, _ = run_lockstep(scenario, 2, out=out, resume=checkpoint)
    records = resumed.checkpoint.summary["iterations"]
    unbroken = lockstep[1]
    assert [r["iteration"] for r in records] == [1, 2]
    for key in ("max_force", "max_error", "period"):
        assert records[1][key] == pytest.approx(unbroken[1][key], rel=1e-9)


# ---- the scenario's lcm block and the command line ------------------------------
@pytest.mark.parametrize(
    "field, value, message",
    [
        ("url", "tcp://x", "the scheme must be one of"),
        ("url", "udpm://239.255.76.67:99999", "a port in 1-65535"),
        ("url", "udpm://localhost:7667", "not an IPv4 multicast group"),
        ("url", "udpm://239.255.76.67:7667?foo=1", "LCM takes ttl"),
        # digits of other scripts: int() reads them, LCM's parser does not
        ("url", "udpm://239.255.76.67:\u0667\u0666\u0666\u0667?ttl=0", "ASCII"),
        ("url", "udpm://239.255.76.67:7667?ttl=\u00b2", "ASCII"),
        ("url", "udpm://239.255.76.67:7667?ttl=\uff10", "ASCII"),
        ("watchdog_s", 0.0015, "at least two ticks"),
        ("status_channel", "PANDA_COMMAND", "three channels must differ"),
        ("rate_hz", 0.0, "lcm.rate_hz must be in"),
        ("watchdog_s", float("nan"), "lcm.watchdog_s must be in"),
        ("torque_limits_nm", [-1.0], "lcm.torque_limits_nm must be positive"),
        ("torque_limits_nm", [87.0] * 6 + [1e308], "at most 1000 N m per joint"),
        ("wait_s", 0.2, r"lcm.wait_s \(0.2 s\) must be longer than lcm.rest_s"),
        ("force_filter_cutoff_hz", 600.0, "must be in|below half"),
    ],
)
def test_bad_lcm_fields_are_refused_in_one_line(field, value, message):
    scenario = short_scenario(1)
    setattr(scenario.lcm, field, value)
    with pytest.raises(ScenarioError, match=message):
        scenario.validate()


def test_cli_bad_input_is_one_line_and_status_2(tmp_path, capsys):
    scenario = short_scenario(1)
    scenario.lcm.torque_limits_nm = [10.0, 10.0]
    path = tmp_path / "two_limits.yaml"
    path.write_text(dump_scenario(scenario))
    arguments = ["--scenario", str(path), "--with-robot-sim"]
    assert main(["hardware", *arguments, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "lcm.torque_limits_nm lists 2 limits" in err[0]
    assert main(["robot-sim", "--lcm-url", "carrier-pigeon://"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "the scheme must be one of" in err[0]
    sim2_run = tmp_path / "sim2_run"
    assert main(["sim2", "--iterations", "1", "--out", str(sim2_run), "--quiet"]) == 0
    assert main(["hardware", "--resume", str(sim2_run)]) == 2
    assert "not a scilc hardware run" in capsys.readouterr().err


# ---- two processes over UDP multicast --------------------------------------------
def _namespace_works() -> bool:
    if os.geteuid() != 0 or shutil.which("unshare") is None:
        return False
    probe = subprocess.run(
        ["unshare", "-n", "sh", "-c", "ip link set lo up && ip route add 224.0.0.0/4 dev lo"],
        capture_output=True,
    )  # fmt: skip
    return probe.returncode == 0


needs_namespace = pytest.mark.skipif(
    not _namespace_works(), reason="needs root and unshare -n (a private network)"
)
SCILC = [sys.executable, "-m", "scilc_drake.app.cli"]
URL = "udpm://239.255.76.121:7733?ttl=0"  # the tests' own group, in their namespace


def _in_namespace(script: str, tmp_path: Path, timeout_s: float, route=True):
    """Run ``script`` (bash; $SCILC, $URL, $SCENARIO set) in a private network
    namespace: lo up and, with ``route``, a multicast route on it."""
    setup = "ip link set lo up\n" + (
        "ip route add 224.0.0.0/4 dev lo\n" if route else ""
    )
    env = dict(os.environ, DRAKE_ALLOW_NETWORK="package_map:lcm", MPLBACKEND="Agg")
    env["SCILC"] = " ".join(SCILC)
    env["URL"] = URL
    scenario = short_scenario(2)
    # two real-time processes on a machine whose cores another job keeps
    # busy can each pause for more than the default 0.1 s: the watchdog
    # would stop a healthy run (what it must do on a real robot); 2 s still
    # tells a killed robot from a slow one
    scenario.lcm.watchdog_s = 2.0
    path = tmp_path / "short.yaml"
    path.write_text(dump_scenario(scenario))
    env["SCENARIO"] = str(path)
    return subprocess.run(
        ["unshare", "-n", "bash", "-c", setup + script],
        capture_output=True, text=True, timeout=timeout_s, env=env, cwd=tmp_path,
    )  # fmt: skip


@needs_namespace
def test_a_robot_started_after_the_controller_still_gets_its_ready(tmp_path):
    """scilc hardware first, robot-sim 2 s later: the controller's first
    'ready' went out before the robot listened (LCM keeps nothing for a late
    reader), so the controller says it again while it waits for 'start';
    both trials run and both processes exit 0."""
    script = """
$SCILC hardware --scenario $SCENARIO --lcm-url $URL --out run --quiet &
HARDWARE=$!
until [ -f run/scenario.yaml ] || ! kill -0 $HARDWARE 2>/dev/null; do sleep 0.05; done
sleep 2
$SCILC robot-sim --scenario $SCENARIO --lcm-url $URL --quiet
echo "robot $?"
wait $HARDWARE
echo "hardware $?"
"""
    result = _in_namespace(script, tmp_path, 240)
    assert "robot 0" in result.stdout and "hardware 0" in result.stdout, (
        result.stdout + result.stderr
    )
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert [r["iteration"] for r in summary["iterations"]] == [1, 2]


@needs_namespace
def test_two_processes_over_udp_multicast(tmp_path, lockstep):
    """Both trials run, every status arrives, one command per tick, the force
    estimate is the robot's own, and, when both processes kept real time, the
    numbers of the memq run; a status stream that does not arrive fails the
    test (UDP losses are silent). Nothing here asserts a wall-clock rate (a
    busy machine slows both processes, which changes no behaviour checked
    here): benchmarks/lcm_loop.py measures the rates and the command period."""
    script = """
$SCILC robot-sim --scenario $SCENARIO --lcm-url $URL --report robot.json --quiet &
ROBOT=$!
$SCILC hardware --scenario $SCENARIO --lcm-url $URL --out run --quiet
echo "hardware $?"
wait $ROBOT
echo "robot $?"
"""
    result = _in_namespace(script, tmp_path, 240)
    assert "hardware 0" in result.stdout and "robot 0" in result.stdout, result.stderr
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    report = json.loads((tmp_path / "robot.json").read_text())
    rate_hz = short_scenario().lcm.rate_hz
    memq = lockstep[1]
    assert [r["iteration"] for r in summary["iterations"]] == [1, 2]
    assert [t["iteration"] for t in report["trials"]] == [1, 2]
    for record, robot_trial, together in zip(
        summary["iterations"], report["trials"], memq, strict=False
    ):
        # delivery: what the robot sent in the trial arrived (a reader thread
        # takes every datagram; losses would be silent)
        sent = robot_trial["status_published"]
        assert record["statuses_received"] >= 0.95 * sent, (record, robot_trial)
        # one command per tick of the controller's own trial (its time, not
        # the wall clock's: a slow machine sends them later, not fewer)
        ticks = record["period"] * rate_hz
        assert record["commands_sent"] == pytest.approx(ticks, abs=2), record
        # the controller's force estimate is the robot's true force, always
        assert record["max_force"] == pytest.approx(robot_trial["max_force"], rel=0.01)
        robot_pace = robot_trial["realtime_rate"]
        if min(robot_pace, record["realtime_rate"]) > 0.97:  # both in real time
            # a lag of a few % delays the loop: 0.1-3.2 % from memq measured
            assert record["period"] == pytest.approx(together["period"], abs=0.05)
            assert robot_trial["max_force"] == pytest.approx(
                together["max_force"], rel=0.05
            )
    assert report["expired_share"] < 0.01


@needs_namespace
def test_no_multicast_route_is_one_line_not_silence(tmp_path):
    result = _in_namespace(
        "$SCILC robot-sim --scenario $SCENARIO --lcm-url $URL; echo \"rc $?\"",
        tmp_path, 120, route=False,
    )  # fmt: skip
    assert "rc 2" in result.stdout
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, lines  # before LCM's own warning, no traceback
    assert "no route to the multicast group 239.255.76.121" in lines[0]
    assert "ip route add 224.0.0.0/4" in lines[0]


@needs_namespace
def test_killed_robot_stops_the_controller_which_resumes(tmp_path):
    """kill -9 of robot-sim in trial 2: scilc hardware exits 1 with the
    watchdog's line, in trial 2, and the folder resumes against a new robot
    (how soon the watchdog stops is checked on the lockstep clock, in
    test_watchdog_stops_commanding_and_the_run_resumes; no wall-clock time
    is asserted here)."""
    script = """
$SCILC robot-sim --scenario $SCENARIO --lcm-url $URL --quiet &
ROBOT=$!
$SCILC hardware --scenario $SCENARIO --lcm-url $URL --out run --quiet 2> hardware.err &
HARDWARE=$!
until [ -f run/iterations/001.npz ] || ! kill -0 $HARDWARE 2>/dev/null; do sleep 0.05; done
sleep 0.8
kill -9 $ROBOT
wait $HARDWARE
echo "hardware $?"
$SCILC robot-sim --scenario $SCENARIO --lcm-url $URL --quiet &
$SCILC hardware --resume run --quiet; echo "resumed $?"
"""
    result = _in_namespace(script, tmp_path, 240)
    assert "hardware 1" in result.stdout, result.stdout + result.stderr
    err = (tmp_path / "hardware.err").read_text().strip().splitlines()
    assert "watchdog: no PANDA_STATUS" in err[-1] and "in trial 2" in err[-1]
    assert "resume with --resume DIR" in err[-1]
    assert "resumed 0" in result.stdout, result.stderr
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert [r["iteration"] for r in summary["iterations"]] == [1, 2]


def lockstep_against_sim2(scenario):
    """(the lockstep run's HardwareController, its records, sim2's records)."""
    truth = run_sim2(scenario)[0]["iterations"]
    hardware, _ = run_lockstep(scenario)
    return hardware, hardware.checkpoint.summary["iterations"], truth


def test_the_phase_method_learns_over_lcm_as_in_sim2():
    """ilc.method phase: its phase signal, X + Kh^-1 F_h, from the measured
    motion and the force estimated from tau_ext (measured 1.5 % from sim2)."""
    scenario = short_scenario(2)
    scenario.ilc.method = "phase"
    scenario.validate()
    hardware, records, truth = lockstep_against_sim2(scenario)
    for record, expected in zip(records, truth, strict=True):
        assert record["max_force"] == pytest.approx(expected["max_force"], rel=0.03)
    assert records[1]["max_force"] < 0.8 * records[0]["max_force"]


def test_ctrl_c_stops_commanding_and_keeps_the_run(tmp_path):
    """SIGINT (Ctrl-C) in trial 2: exit 130 and one line, the folder holds
    trial 1 and resumes."""
    scenario = tmp_path / "short.yaml"
    scenario.write_text(dump_scenario(short_scenario(2)))
    env = dict(os.environ, DRAKE_ALLOW_NETWORK="package_map", MPLBACKEND="Agg")
    command = [*SCILC, "hardware", "--with-robot-sim", "--scenario", str(scenario)]
    process = subprocess.Popen(
        [*command, "--out", str(tmp_path / "run")],
        stderr=subprocess.PIPE, text=True, env=env,
    )  # fmt: skip
    first = tmp_path / "run" / "iterations" / "001.npz"
    deadline = time.monotonic() + 120
    while not first.exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(0.5)
    process.send_signal(signal.SIGINT)
    _, err = process.communicate(timeout=60)
    assert process.returncode == 130, err
    lines = err.strip().splitlines()
    assert lines[-1].startswith("scilc: interrupted; stopped commanding")
    assert "resume with --resume DIR" in lines[-1]
    _, checkpoint = load_checkpoint(tmp_path / "run")
    assert len(checkpoint.summary["iterations"]) == 1
    resumed = subprocess.run(
        [*SCILC, "hardware", "--with-robot-sim", "--resume", str(tmp_path / "run"),
         "--quiet"], capture_output=True, text=True, env=env, timeout=120,
    )  # fmt: skip
    assert resumed.returncode == 0, resumed.stderr
    _, checkpoint = load_checkpoint(tmp_path / "run")
    assert len(checkpoint.summary["iterations"]) == 2


def test_the_online_phase_over_lcm_learns_as_in_sim2():
    """period_knowledge online under a warp: the estimator started per trial
    with the learner's phase template, the reference played at the estimated
    phase. Three trials: before the learner took samples closer than 1e-12 s
    as one, two samples 7e-18 s apart (an estimator event at
    0.30000000000000004 s after a tick ended at 0.3) made the third
    reference 4e8 m, which the workspace check refused."""
    scenario = with_online_warp(short_scenario(3))
    hardware, records, truth = lockstep_against_sim2(scenario)
    for record, expected in zip(records, truth, strict=True):
        assert record["max_force"] == pytest.approx(expected["max_force"], rel=0.03)
        assert record["period"] == pytest.approx(expected["period"], abs=1e-9)
    # the estimate as it ran is kept with the trial (sigma, dsigma/dt)
    estimate = hardware.checkpoint.trajectories["phase_estimate_002"]
    assert estimate.shape[1] == 2 and 0.9 * TD < estimate[-1, 0] <= TD
    hardware.check_reference(hardware.simulator.get_mutable_context())


# ---- what a careless user or an attacker sends (the red-team's findings) --------
def _lockstep_pair(scenario, out=None):
    lcm = DrakeLcm("memq://")
    clock = LockstepClock(1e-3)
    robot = RobotSim(scenario, lcm, clock)
    hardware = HardwareController(scenario, lcm, clock, out=out)
    return lcm, clock, robot, hardware


def _run_until(robot, hardware, clock, ticks, inject=None):
    """Both sides for ``ticks`` rounds; ``inject(k)`` in round k between the
    robot's tick and the controller's (what it publishes is the latest the
    controller sees: a Drake subscription keeps one message)."""
    robot_steps, hardware_steps = robot.steps(), hardware.steps()
    for k in range(ticks):
        next(robot_steps, None)
        if inject is not None:
            inject(k)
        next(hardware_steps, None)
        clock.advance()


def _status_bytes(positions, external):
    from scilc_drake.systems.panda_lcm_robot import status_message

    n = len(positions)
    return status_message(1, positions, [0.0] * n, [0.0] * n, [0.0] * n, external)


@pytest.mark.parametrize(
    "bad, line",
    [
        ("nan", "non-finite value"),
        ("joints", "the robot reports 6 joints, the scenario's arm has 7"),
        ("reflex", "the driver reports a reflex"),
    ],
)
def test_a_bad_status_stops_commanding_in_one_line(bad, line):
    """A status with NaN in tau_ext (it went out as NaN torques), another
    joint count (pydrake's C++ receiver aborted the process) or a reflex
    stops the controller before anything is sent from it."""
    scenario = short_scenario(1)
    lcm, clock, robot, hardware = _lockstep_pair(scenario)
    sent = []
    lcm.Subscribe(
        scenario.lcm.command_channel,
        lambda data: sent.append(lcmt_panda_command.decode(data).joint_torque),
    )
    q = list(robot.start_positions)
    message = _status_bytes(q, [0.0] * 7)
    if bad == "nan":
        message.joint_torque_external = [float("nan")] * 7
    elif bad == "joints":
        message = _status_bytes(q[:6], [0.0] * 6)
    else:
        message.robot_mode = message.kReflex

    def inject(k):
        if k >= 700:  # in trial 1, from then on (the controller checks the
            # status it uses: the latest of each tick)
            lcm.Publish(scenario.lcm.status_channel, message.encode())

    with pytest.raises(LcmRobotError, match=line + ".*stopped commanding"):
        _run_until(robot, hardware, clock, 3000, inject)
    assert sent and all(np.all(np.isfinite(torque)) for torque in sent)


def test_junk_on_the_status_channel_is_ignored_and_counted():
    scenario = short_scenario(1)
    lcm, clock, robot, hardware = _lockstep_pair(scenario)

    def inject(k):
        if k % 100 == 50:
            lcm.Publish(scenario.lcm.status_channel, b"\x01\x02junk")

    _run_until(robot, hardware, clock, 1500, inject)
    assert hardware.mailbox.refused["junk"] == 15
    assert hardware.mailbox.fault is None


def test_the_trial_channel_takes_only_this_trials_end_and_a_plausible_start():
    """A stray 'end' of another trial ended trial 1 at 0.8 s; a 'start' with
    a period of 1e9 s was played. Both are ignored now (counted)."""
    scenario = short_scenario(1)
    lcm, clock, robot, hardware = _lockstep_pair(scenario)
    channel = TrialChannel(lcm, scenario.lcm.trial_channel, clock)

    def inject(k):
        if k == 5:
            channel.publish("start", 1, 1e9)  # before robot-sim's own start
        if k == 1200:
            channel.publish("end", 99, 2.0)

    _run_until(robot, hardware, clock, 2700, inject)
    records = hardware.checkpoint.summary["iterations"]
    assert [r["period"] for r in records] == [PERIODS[0]]
    assert hardware.channel.ignored >= 2


def test_a_second_run_into_the_same_folder_needs_force(tmp_path, capsys):
    """scilc hardware replaced an existing run without --force (the force
    estimate's system was passed as RunWriter's force)."""
    path = tmp_path / "short.yaml"
    scenario = short_scenario(1)
    scenario.periods.listed_s = [1.0]
    path.write_text(dump_scenario(scenario))
    arguments = ["hardware", "--with-robot-sim", "--scenario", str(path), "--quiet"]
    assert main([*arguments, "--out", str(tmp_path / "run")]) == 0
    before = (tmp_path / "run" / "summary.json").read_text()
    assert main([*arguments, "--out", str(tmp_path / "run")]) == 2
    assert "holds another run" in capsys.readouterr().err
    assert (tmp_path / "run" / "summary.json").read_text() == before


def test_a_lockstep_resume_keeps_the_runs_own_bus(tmp_path):
    """--with-robot-sim --resume wrote memq:// into the run's scenario.yaml,
    so the run could no longer continue on its real bus."""
    scenario = short_scenario(2)
    scenario.lcm.url = URL
    out = tmp_path / "run"
    run_lockstep(scenario, 1, out=out)
    _, checkpoint = load_checkpoint(out)
    run_lockstep(scenario, 2, out=out, resume=checkpoint)
    yaml_text, checkpoint = load_checkpoint(out)
    assert URL in yaml_text and "memq" not in yaml_text
    assert len(checkpoint.summary["iterations"]) == 2


def test_memq_without_the_other_side_in_process_is_refused(capsys):
    for command in (["robot-sim"], ["hardware", "--out", "/tmp/never_written"]):
        assert main([*command, "--lcm-url", "memq://"]) == 2
        assert "memq:// is in-process" in capsys.readouterr().err


def test_resume_with_another_scenario_is_refused(tmp_path, capsys):
    args = ["hardware", "--resume", str(tmp_path), "--scenario", "paper_sim2"]
    assert main(args) == 2
    assert "--resume reads the scenario from DIR; drop --scenario" in (
        capsys.readouterr().err
    )


def test_a_stale_done_does_not_end_robot_sim():
    """A 'done' naming no trial the controller ran (iteration 0, or one
    before the robot's last) is ignored; the controller's own ends it."""
    scenario = short_scenario(1)
    scenario.periods.listed_s = [1.0]
    lcm, clock, robot, hardware = _lockstep_pair(scenario)
    channel = TrialChannel(lcm, scenario.lcm.trial_channel, clock)
    _run_until(
        robot, hardware, clock, 1800,
        lambda k: channel.publish("done", 0) if k == 0 else None,
    )  # fmt: skip
    assert len(robot.reports) == 1 and not robot.done_by_controller
    assert len(hardware.checkpoint.summary["iterations"]) == 1
