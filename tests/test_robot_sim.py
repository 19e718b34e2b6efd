"""scilc robot-sim on its own (hardware.robot_sim): the simulated driver's
rules (the timestamp trap, the damping fallback, bad commands refused) and
its checks of the scenario."""

import numpy as np
import pytest
from drake import lcmt_panda_command
from pydrake.lcm import DrakeLcm
from pydrake.manipulation import PandaCommandSender, PandaControlMode
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.lcm import LcmPublisherSystem
from pydrake.systems.primitives import ConstantVectorSource

from scilc_drake.core.errors import InputError
from scilc_drake.hardware.protocol import LockstepClock, TrialChannel
from scilc_drake.hardware.robot_sim import RobotSim
from scilc_drake.systems.panda_lcm import WallClockPandaCommandSender, wall_clock_us
from tests.helpers import exactly, short_scenario


def test_the_timestamp_trap_commands_stamped_with_simulation_time_expire():
    """pydrake's PandaCommandSender stamps utime with the simulation time: the
    simulated driver (on the wall clock's epoch) expires every command and
    holds the damping fallback; the wall-clock sender's commands pass."""
    scenario = short_scenario(1)
    scenario.periods.listed_s = [1.0]
    counts = {}
    for name in ("pydrake", "wall-clock"):
        lcm = DrakeLcm("memq://")
        clock = LockstepClock(1e-3)
        robot = RobotSim(scenario, lcm, clock)
        builder = DiagramBuilder()
        source = builder.AddSystem(ConstantVectorSource(np.zeros(7)))
        if name == "pydrake":
            sender = builder.AddSystem(PandaCommandSender(7, PandaControlMode.kTorque))
            cpp = True
        else:
            sender = builder.AddSystem(WallClockPandaCommandSender(clock=clock.us))
            cpp = False
        publisher = builder.AddSystem(
            LcmPublisherSystem.Make(
                scenario.lcm.command_channel, lcmt_panda_command, lcm, 1e-3,
                use_cpp_serializer=cpp,
            )
        )  # fmt: skip
        builder.Connect(source.get_output_port(), sender.get_input_port(0))
        builder.Connect(sender.get_output_port(), publisher.get_input_port())
        controller = Simulator(builder.Build())
        TrialChannel(lcm, scenario.lcm.trial_channel, clock).publish("ready", 1)
        steps = robot.steps()
        for k in range(1, 3000):
            next(steps)
            controller.AdvanceTo(k * 1e-3)
            clock.advance()
            if robot.reports:
                break
        assert len(robot.reports) == 1
        counts[name] = robot.reports[0].commands
    ticks = 1000
    assert counts["pydrake"]["ok"] == 0
    assert counts["pydrake"]["expired"] >= ticks - 2  # all but the first ticks'
    assert counts["wall-clock"]["expired"] == 0
    assert counts["wall-clock"]["ok"] >= ticks - 2


def test_simulated_driver_applies_ok_commands_and_falls_back_to_damping():
    scenario = short_scenario(1)
    lcm = DrakeLcm("memq://")
    clock = LockstepClock(1e-3)
    robot = RobotSim(scenario, lcm, clock)
    plant, driver = robot.plant, robot.driver
    q, v = robot.start_positions, np.linspace(-0.3, 0.3, 7)
    scratch = plant.CreateDefaultContext()
    plant.SetPositions(scratch, q)
    gravity = plant.CalcGravityGeneralizedForces(scratch)
    message = lcmt_panda_command()
    message.control_mode_expected = lcmt_panda_command().control_mode_expected
    cases = {
        "ok": (clock.us() - 50_000, 4, np.arange(7.0)),  # 50 ms old: taken
        "expired": (clock.us() - 100_001, 4, -5.0 * v),  # beyond 0.1 s: damping
        "mode": (clock.us(), 1, -5.0 * v),  # position mode: refused
    }
    for reason, (utime, mode, held) in cases.items():
        message.utime, message.control_mode_expected = utime, mode
        message.num_joint_torque = 7
        message.joint_torque = list(np.arange(7.0))
        context = driver.CreateDefaultContext()
        state = np.concatenate([q, v])
        driver.GetInputPort("estimated_state").FixValue(context, state)
        driver.GetInputPort("lcmt_panda_command").FixValue(context, message)
        driver.reset_counts()
        Simulator(driver, context).AdvanceTo(0.0)  # the driver's tick at t = 0
        assert driver.counts[reason] == 1, (reason, driver.counts)
        np.testing.assert_allclose(
            driver.GetOutputPort("commanded_torque").Eval(context), held
        )
        np.testing.assert_allclose(  # gravity compensated by "the robot"
            driver.GetOutputPort("generalized_force").Eval(context), held - gravity
        )


@pytest.mark.parametrize(
    "payload, reason",
    [("junk", "junk"), ("nan", "nonfinite"), ("huge", "limit")],
)
def test_robot_sim_refuses_bad_commands_by_the_drivers_rules(payload, reason):
    """Junk bytes on PANDA_COMMAND (a decode error stopped robot-sim), NaN
    torques (robot-sim died on a NaN force) and 1e4 N m (applied as it was)
    are refused and counted; the fallback holds."""
    scenario = short_scenario(1)
    scenario.periods.listed_s = [1.0]
    lcm = DrakeLcm("memq://")
    clock = LockstepClock(1e-3)
    robot = RobotSim(scenario, lcm, clock)
    command = lcmt_panda_command()
    command.control_mode_expected = 4
    command.num_joint_torque = 7
    value = {"nan": float("nan"), "huge": 1e4}.get(payload, 0.0)
    command.joint_torque = [value] * 7
    TrialChannel(lcm, scenario.lcm.trial_channel, clock).publish("ready", 1)
    steps = robot.steps()
    for _ in range(3000):
        command.utime = clock.us()
        data = b"not a command" if payload == "junk" else command.encode()
        lcm.Publish(scenario.lcm.command_channel, data)
        next(steps)
        clock.advance()
        if robot.reports:
            break
    counts = robot.reports[0].commands
    assert counts[reason] >= 998 and counts["ok"] == 0


def test_an_unstable_fallback_damping_is_refused():
    import gc

    scenario = short_scenario(1)
    scenario.lcm.rate_hz = 100.0
    scenario.lcm.expire_s = 0.05
    scenario.lcm.force_filter_cutoff_hz = 10.0
    scenario.lcm.fallback_damping = 5.0
    with pytest.raises(InputError, match="fallback_damping 5 .* unstable"):
        RobotSim(scenario, DrakeLcm("memq://"), LockstepClock(0.01))
    assert gc.isenabled()  # no stop inside a trial left it off


# ---- the robot's side of the LCM contract, system by system ----------------------
@pytest.fixture(scope="module")
def robot_parts():
    """(the robot-sim, the gravity torque tau_g at its start posture)."""
    robot = RobotSim(short_scenario(1), DrakeLcm("memq://"), LockstepClock(1e-3))
    scratch = robot.plant.CreateDefaultContext()
    robot.plant.SetPositions(scratch, robot.start_positions)
    return robot, robot.plant.CalcGravityGeneralizedForces(scratch)


def _driver_tick(driver, message, state, at_s=0.0):
    """The driver's held outputs after its ticks up to ``at_s``."""
    context = driver.CreateDefaultContext()
    driver.GetInputPort("estimated_state").FixValue(context, state)
    driver.GetInputPort("lcmt_panda_command").FixValue(context, message)
    Simulator(driver, context).AdvanceTo(at_s)
    return (
        driver.GetOutputPort("commanded_torque").Eval(context),
        driver.GetOutputPort("generalized_force").Eval(context),
    )


def test_the_driver_holds_damping_until_a_command_and_refuses_beyond_limits(
    robot_parts,
):
    from scilc_drake.systems.panda_lcm_robot import (
        COMMAND_VERDICTS,
        SimulatedPandaDriver,
    )

    robot, gravity = robot_parts
    q, v = robot.start_positions, np.linspace(-0.3, 0.3, 7)
    state = np.concatenate([q, v])
    now = [5_000_000]
    driver = SimulatedPandaDriver(
        robot.plant, 2.0, period_s=0.01, expire_s=0.02,
        clock=lambda: now[0], torque_limits_nm=np.full(7, 4.0),
    )  # fmt: skip
    assert driver.GetInputPort("estimated_state").size() == 14
    assert driver.counts == dict.fromkeys(COMMAND_VERDICTS, 0)
    assert set(COMMAND_VERDICTS) == {
        "ok", "expired", "none", "junk", "mode", "size", "nonfinite", "limit"
    }  # fmt: skip
    nothing = lcmt_panda_command()  # utime 0: nothing received yet
    held, applied = _driver_tick(driver, nothing, state, at_s=0.025)  # 0, 10, 20 ms
    np.testing.assert_allclose(held, -2.0 * v)
    np.testing.assert_allclose(applied, -2.0 * v - gravity)
    assert driver.counts["none"] == 3
    command = lcmt_panda_command()
    command.control_mode_expected = 4
    command.num_joint_torque = 7
    command.utime = now[0] - 20_000  # 20 ms old: within this driver's expiry
    command.joint_torque = [4.0, -4.0, 1.0, 0.0, 0.0, 0.0, 0.5]  # at the limits
    driver.reset_counts()
    held, _ = _driver_tick(driver, command, state)
    np.testing.assert_allclose(held, command.joint_torque)
    assert driver.counts["ok"] == 1 and sum(driver.counts.values()) == 1
    command.utime = now[0] - 20_001
    driver.reset_counts()
    held, _ = _driver_tick(driver, command, state)
    np.testing.assert_allclose(held, -2.0 * v)
    assert driver.counts["expired"] == 1
    command.utime = now[0]
    command.joint_torque = [4.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    driver.reset_counts()
    held, _ = _driver_tick(driver, command, state)
    np.testing.assert_allclose(held, -2.0 * v)
    assert driver.counts["limit"] == 1


def test_the_driver_takes_the_panda_rules_by_default(robot_parts):
    from scilc_drake.systems.panda_lcm_robot import SimulatedPandaDriver

    robot, gravity = robot_parts
    q = robot.start_positions
    driver = SimulatedPandaDriver(robot.plant, 1.0)  # 1 kHz, 0.1 s, the wall clock
    command = lcmt_panda_command()
    command.control_mode_expected = 4
    command.num_joint_torque = 7
    command.joint_torque = [1e4] * 7  # no limits by default
    # stamped ahead of the wall clock (its age is negative: never expired)
    command.utime = wall_clock_us() + 3_600_000_000
    context = driver.CreateDefaultContext()
    driver.GetInputPort("estimated_state").FixValue(context, np.concatenate([q, q]))
    driver.GetInputPort("lcmt_panda_command").FixValue(context, command)
    Simulator(driver, context).AdvanceTo(1.5e-3)  # ticks at 0 and 1 ms
    assert driver.counts["ok"] == 2
    np.testing.assert_allclose(
        driver.GetOutputPort("generalized_force").Eval(context), 1e4 - gravity
    )
    command.utime = wall_clock_us() - 200_000  # 0.2 s old: beyond 0.1 s
    driver.GetInputPort("lcmt_panda_command").FixValue(context, command)
    driver.reset_counts()
    Simulator(driver, context).AdvanceTo(2.5e-3)
    assert driver.counts["expired"] >= 1 and driver.counts["ok"] == 0


def test_a_status_message_is_filled_as_the_driver_fills_it():
    from drake import lcmt_panda_status

    from scilc_drake.systems.panda_lcm import CONTROL_MODE_TORQUE
    from scilc_drake.systems.panda_lcm_robot import status_message

    message = status_message(
        77, [1, 2], [3, 4], [5, 6], [7, 8], [9, 10], success_rate=0.5
    )
    assert (message.utime, message.robot_utime, message.num_joints) == (77, 77, 2)
    assert list(message.joint_position) == [1.0, 2.0]
    assert list(message.joint_position_desired) == [1.0, 2.0]
    assert list(message.joint_velocity) == [3.0, 4.0]
    assert list(message.joint_velocity_desired) == [0.0, 0.0]
    assert list(message.joint_acceleration_desired) == [0.0, 0.0]
    assert list(message.joint_torque_desired) == [5.0, 6.0]  # commanded
    assert list(message.joint_torque) == [7.0, 8.0]  # measured
    assert list(message.joint_torque_external) == [9.0, 10.0]
    assert message.control_mode == CONTROL_MODE_TORQUE
    assert message.robot_mode == lcmt_panda_status.kMove
    assert message.control_command_success_rate == 0.5
    assert type(message.joint_position[0]) is float
    decoded = lcmt_panda_status.decode(message.encode())  # LCM can send it
    assert list(decoded.joint_torque_external) == [9.0, 10.0]
    assert status_message(1, [0], [0], [0], [0], [0]).control_command_success_rate == 1


def test_the_simulated_status_reports_tau_ext_in_the_drivers_sign(robot_parts):
    from scilc_drake.systems.panda_lcm_robot import SimulatedPandaStatus

    robot, gravity = robot_parts
    kinematics = robot.kinematics
    q, v = robot.start_positions, np.linspace(0.1, 0.7, 7)
    status = SimulatedPandaStatus(kinematics, clock=lambda: 31415)
    context = status.CreateDefaultContext()
    force = np.array([5.0, -2.0, 9.0])
    commanded = np.linspace(-1.0, 1.0, 7)
    status.GetInputPort("estimated_state").FixValue(context, np.concatenate([q, v]))
    status.GetInputPort("commanded_torque").FixValue(context, commanded)
    status.GetInputPort("interaction_force").FixValue(context, force)
    message = status.GetOutputPort("lcmt_panda_status").Eval(context)
    jacobian = kinematics.jacobian(kinematics.set_positions(q))
    assert message.utime == 31415
    np.testing.assert_allclose(message.joint_position, q)
    np.testing.assert_allclose(message.joint_velocity, v)
    np.testing.assert_allclose(message.joint_torque_external, -jacobian.T @ force)
    np.testing.assert_allclose(message.joint_torque_desired, commanded)
    np.testing.assert_allclose(message.joint_torque, commanded - gravity)
    # no noise: no update event at all; with noise, one draw a status (1 ms)
    assert status.GetUniquePeriodicDiscreteUpdateAttribute() is None
    noisy = SimulatedPandaStatus(kinematics, noise_std_nm=0.1)
    assert noisy.GetUniquePeriodicDiscreteUpdateAttribute().period_sec() == 1e-3
    Simulator(status, context).AdvanceTo(0.01)
    np.testing.assert_allclose(
        status.get_output_port().Eval(context).joint_torque_external,
        -jacobian.T @ force,
    )


def test_the_status_noise_is_drawn_every_period_from_the_trials_seed(robot_parts):
    from scilc_drake.systems.panda_lcm_robot import SimulatedPandaStatus

    robot, _ = robot_parts
    kinematics = robot.kinematics
    q = robot.start_positions
    status = SimulatedPandaStatus(kinematics, noise_std_nm=0.3, period_s=0.01)
    context = status.CreateDefaultContext()
    status.GetInputPort("estimated_state").FixValue(context, np.concatenate([q, q]))
    status.GetInputPort("commanded_torque").FixValue(context, np.zeros(7))
    status.GetInputPort("interaction_force").FixValue(context, np.zeros(3))
    context.SetDiscreteState(np.ones(7))
    status.start_trial(context, 11, 4)  # the noise of trial 4: none held yet
    np.testing.assert_array_equal(context.get_discrete_state_vector().value(), 0)
    Simulator(status, context).AdvanceTo(0.015)  # draws at 0 and 10 ms
    draws = np.random.default_rng([11, 4, 23]).normal(0.0, 0.3, (2, 7))
    np.testing.assert_allclose(
        status.get_output_port().Eval(context).joint_torque_external,
        draws[1],
        atol=1e-12,
    )
    # before any trial, the generator is seed 0's
    fresh = SimulatedPandaStatus(kinematics, noise_std_nm=0.3, period_s=0.01)
    fresh_context = fresh.CreateDefaultContext()
    for name, value in (
        ("estimated_state", np.concatenate([q, q])),
        ("commanded_torque", np.zeros(7)),
        ("interaction_force", np.zeros(3)),
    ):
        fresh.GetInputPort(name).FixValue(fresh_context, value)
    Simulator(fresh, fresh_context).AdvanceTo(0.0)
    np.testing.assert_allclose(
        fresh.get_output_port().Eval(fresh_context).joint_torque_external,
        np.random.default_rng(0).normal(0.0, 0.3, 7),
        atol=1e-12,
    )


# ---- robot-sim's own pieces: its reports, its idle status, its waits ---------------
def test_a_trial_report_and_the_totals_count_the_verdicts():
    from scilc_drake.hardware.robot_sim import RobotTrialReport
    from tests.helpers import tiny_lcm_scenario

    counts = {"ok": 6, "expired": 2, "none": 0, "junk": 0, "mode": 0, "size": 0,
              "nonfinite": 0, "limit": 0}  # fmt: skip
    report = RobotTrialReport(3, 0.4, 0.1, 0.05, 12.0, counts, 40)
    assert report.as_dict() == {
        "iteration": 3, "period": 0.4, "max_error": 0.1, "rms_error": 0.05,
        "max_force": 12.0, "commands": counts, "expired_share": 0.25,
        "status_published": 40, "realtime_rate": None,
    }  # fmt: skip
    assert report.as_dict()["commands"] is not counts  # a copy
    silent = RobotTrialReport(1, 0.4, 0.0, 0.0, 0.0, dict.fromkeys(counts, 0), 0)
    assert silent.as_dict()["expired_share"] == 0.0
    scenario = tiny_lcm_scenario(2)
    robot = RobotSim(scenario, DrakeLcm("memq://"), LockstepClock(0.01))
    assert robot.report() == {
        "url": scenario.lcm.url, "rate_hz": 100.0, "expire_s": 0.05, "trials": [],
        "commands": dict.fromkeys(counts, 0), "expired_share": 0.0,
        "commands_between_trials": 0, "ended_by_controller": False,
    }  # fmt: skip
    robot.reports = [report, RobotTrialReport(4, 0.4, 0, 0, 0, dict(counts), 40)]
    robot.idle_commands = 5
    totals = robot.report()
    assert totals["commands"]["ok"] == 12 and totals["commands"]["expired"] == 4
    assert totals["expired_share"] == 0.25
    assert totals["commands_between_trials"] == 5
    assert [t["iteration"] for t in totals["trials"]] == [3, 4]


def test_between_trials_the_status_is_the_arm_at_rest_at_a():
    from drake import lcmt_panda_status

    from tests.helpers import tiny_lcm_scenario

    clock = LockstepClock(0.01)
    robot = RobotSim(tiny_lcm_scenario(1), DrakeLcm("memq://"), clock)
    clock.advance()
    message = robot._idle_status()
    assert message.utime == message.robot_utime == clock.us()
    np.testing.assert_array_equal(message.joint_position, robot.start_positions)
    np.testing.assert_array_equal(message.joint_velocity, 0.0)
    np.testing.assert_array_equal(message.joint_torque_external, 0.0)
    scratch = robot.plant.CreateDefaultContext()
    robot.plant.SetPositions(scratch, robot.start_positions)
    gravity = robot.plant.CalcGravityGeneralizedForces(scratch)
    np.testing.assert_allclose(message.joint_torque, -gravity)  # holding it
    assert message.robot_mode == lcmt_panda_status.kMove
    clock.advance()
    later = robot._idle_status()  # a copy of the template, stamped anew
    assert later.utime == clock.us() and message.utime == clock.us() - 10_000


def test_robot_sim_waits_for_the_controllers_ready_then_stops_in_one_line():
    from scilc_drake.hardware.protocol import LcmRobotError
    from tests.helpers import tiny_lcm_scenario

    scenario = tiny_lcm_scenario(1)
    scenario.lcm.wait_s = 0.5
    lcm = DrakeLcm("memq://")
    clock = LockstepClock(0.01)
    robot = RobotSim(scenario, lcm, clock)
    statuses = []
    lcm.Subscribe(scenario.lcm.status_channel, statuses.append)
    steps = robot.steps()
    with pytest.raises(
        LcmRobotError,
        match=exactly(
            "robot-sim waited 0.5 s for the controller's 'ready' (trial > 0) "
            "(lcm.wait_s): is scilc hardware running on the same lcm.url?"
        ),
    ):
        for _ in range(1000):
            next(steps)
            clock.advance()
    assert clock.ticks == 51  # 0.5 s of ticks, then the one past it
    lcm.HandleSubscriptions(0)
    assert len(statuses) == 51  # its idle status every tick, in lockstep


@pytest.mark.parametrize(
    "said, runs",
    [
        ([("ready", 2)], None),  # no period for a trial 2 of one
        ([("ready", 0)], None),  # not a trial
        ([("done", 0)], None),  # a done of no trial
        ([("start", 1)], None),  # not the controller's to say
        ([("ready", 1)], 1),
        ([("done", 1)], "done"),
    ],
)
def test_robot_sim_takes_only_a_ready_it_can_run_or_a_done(said, runs):
    from scilc_drake.hardware.protocol import LcmRobotError
    from tests.helpers import tiny_lcm_scenario

    scenario = tiny_lcm_scenario(1)
    scenario.lcm.wait_s = 0.2
    lcm = DrakeLcm("memq://")
    clock = LockstepClock(0.01)
    robot = RobotSim(scenario, lcm, clock)
    channel = TrialChannel(lcm, scenario.lcm.trial_channel, clock)
    for event, iteration in said:
        channel.publish(event, iteration)
    try:
        for rounds, _ in enumerate(robot.steps()):
            clock.advance()
            assert rounds < 200
    except LcmRobotError as error:
        assert runs is None, error
        assert "waited 0.2 s" in str(error)
        return
    assert runs is not None
    if runs == "done":
        assert robot.done_by_controller and not robot.reports
    else:
        assert [r.iteration for r in robot.reports] == [1]
        assert not robot.done_by_controller


def test_the_fallback_damping_bound_is_d_h_lambda_max_of_m_inverse(robot_parts):
    from scilc_drake.hardware.robot_sim import _check_fallback_damping

    robot, _ = robot_parts
    context = robot.plant.CreateDefaultContext()
    robot.plant.SetPositions(context, robot.start_positions)
    largest = 1.0 / np.linalg.eigvalsh(robot.plant.CalcMassMatrix(context)).min()
    scenario = short_scenario(1)
    scenario.lcm.rate_hz = 100.0
    critical = 100.0 / largest  # d h lambda_max = 1
    scenario.lcm.fallback_damping = 0.999 * critical
    _check_fallback_damping(scenario, robot.plant, robot.start_positions)
    scenario.lcm.fallback_damping = 1.001 * critical
    factor = 1.001
    with pytest.raises(
        InputError,
        match=exactly(
            f"lcm.fallback_damping {1.001 * critical:g} N m s/rad held over a tick "
            f"of lcm.rate_hz 100 Hz is unstable on this arm (d h lambda_max(M^-1) "
            f"= {factor:.3g}, needs < 1): lower it below {critical:.3g} or raise "
            "the rate"
        ),
    ):
        _check_fallback_damping(scenario, robot.plant, robot.start_positions)
