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
from scilc_drake.systems.panda_lcm import WallClockPandaCommandSender
from tests.helpers import short_scenario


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
