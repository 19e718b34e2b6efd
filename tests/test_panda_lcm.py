"""The Panda's LCM contract: the wall-clock command
sender over memq:// LCM, and the driver's rules, which expire every command
pydrake's own sender stamps with the simulation time (the timestamp trap)."""

import time

import numpy as np
import pytest
from drake import lcmt_panda_command
from pydrake.lcm import DrakeLcm
from pydrake.manipulation import PandaCommandSender, PandaControlMode
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.lcm import LcmPublisherSystem
from pydrake.systems.primitives import ConstantVectorSource

from scilc_drake.systems.panda_lcm import (
    CONTROL_MODE_TORQUE,
    WallClockPandaCommandSender,
    check_command,
    wall_clock_us,
)

TORQUE = np.arange(7.0) - 3.0


def published(sender, channel: str, *, cpp: bool, until_s: float = 0.01) -> list:
    """The commands ``sender`` publishes over memq:// LCM every 1 ms of
    simulated time, as a subscriber decodes them."""
    lcm = DrakeLcm("memq://")
    received = []
    lcm.Subscribe(
        channel, lambda data: received.append(lcmt_panda_command.decode(data))
    )
    builder = DiagramBuilder()
    source = builder.AddSystem(ConstantVectorSource(TORQUE))
    sender = builder.AddSystem(sender)
    publisher = builder.AddSystem(
        LcmPublisherSystem.Make(
            channel=channel, lcm_type=lcmt_panda_command, lcm=lcm,
            publish_period=0.001, use_cpp_serializer=cpp,
        )
    )  # fmt: skip
    builder.Connect(source.get_output_port(), sender.get_input_port())
    builder.Connect(sender.get_output_port(), publisher.get_input_port())
    Simulator(builder.Build()).AdvanceTo(until_s)
    lcm.HandleSubscriptions(0)
    return received


def test_the_wall_clock_sender_passes_the_drivers_rules_over_lcm():
    messages = published(WallClockPandaCommandSender(), "PANDA_COMMAND", cpp=False)
    assert len(messages) >= 10  # one per 1 ms of the 10 ms run
    now = wall_clock_us()
    for message in messages:
        verdict = check_command(message, now)
        assert verdict.reason == "ok", verdict
        assert 0.0 <= verdict.age_s < 1.0  # stamped a moment ago, not in 1970
        np.testing.assert_array_equal(verdict.torque, TORQUE)
    assert messages[-1].control_mode_expected == CONTROL_MODE_TORQUE


def test_pydrakes_sender_stamps_simulation_time_so_the_driver_expires_it():
    # the trap: PandaCommandSender's utime is the simulation time in us
    messages = published(
        PandaCommandSender(7, PandaControlMode.kTorque), "PANDA_COMMAND", cpp=True
    )
    assert [m.utime for m in messages[:3]] == [0, 1000, 2000]
    verdicts = [check_command(m, wall_clock_us()) for m in messages]
    assert {v.reason for v in verdicts} == {"expired"}
    assert all(v.torque is None and v.age_s > 1e9 for v in verdicts)  # ~56 years


def test_the_drivers_rules_mode_size_and_expiry():
    clock = iter([1_000_000, 1_000_000])
    sender = WallClockPandaCommandSender(clock=lambda: next(clock))
    (message, *_) = published(sender, "C", cpp=False, until_s=0.0)
    assert message.utime == 1_000_000
    assert check_command(message, 1_000_000 + 100_000).reason == "ok"  # 0.1 s: kept
    assert check_command(message, 1_000_000 + 100_001).reason == "expired"
    assert check_command(message, 1_050_001, expire_s=0.05).reason == "expired"
    wrong = lcmt_panda_command()
    wrong.utime, wrong.control_mode_expected = 1_000_000, 2  # position mode
    wrong.num_joint_torque, wrong.joint_torque = 7, [0.0] * 7
    verdict = check_command(wrong, 1_000_000)
    assert verdict.reason == "mode" and verdict.fatal
    wrong.control_mode_expected, wrong.num_joint_torque = CONTROL_MODE_TORQUE, 6
    wrong.joint_torque = [0.0] * 6
    assert check_command(wrong, 1_000_000).reason == "size"


def test_the_wall_clock_is_microseconds_since_the_epoch():
    before = time.time_ns() // 1000
    now = wall_clock_us()
    after = time.time_ns() // 1000
    assert isinstance(now, int) and before <= now <= after


def test_the_human_force_is_recovered_from_the_drivers_external_torque():
    # on the Panda: a force F at the hand, as Drake computes the joint
    # torques it causes (MultibodyForces + CalcGeneralizedForces, not J^T F),
    # reported with the driver's sign (tau_ext = -tau): F comes back
    from pydrake.multibody.math import SpatialForce
    from pydrake.multibody.plant import MultibodyPlant
    from pydrake.multibody.tree import JacobianWrtVariable, MultibodyForces

    from scilc_drake.systems.panda_lcm import human_force_from_external_torque
    from scilc_drake.systems.robot import add_robot, example_robot_data_folder
    from tests.helpers import READY, panda_spec

    if example_robot_data_folder() is None:
        pytest.skip("the 'robots' extra is not installed")
    plant = MultibodyPlant(0.0)
    robot = add_robot(plant, panda_spec())
    plant.Finalize()
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, robot.model_instance, READY)
    force = np.array([12.0, -7.0, 30.0])  # N, in the world frame
    hand = robot.end_effector
    body = hand.body()
    # the held point 6 cm off the hand body's origin (a moment arm: the
    # torques then depend on where the force acts)
    offset_B = np.array([0.06, 0.0, 0.02])
    X_WB = plant.EvalBodyPoseInWorld(context, body)
    forces = MultibodyForces(plant)
    body.AddInForce(
        context, p_BP_E=X_WB.rotation() @ offset_B,  # expressed in the world
        F_Bp_E=SpatialForce(np.zeros(3), force), frame_E=plant.world_frame(),
        forces=forces,
    )  # fmt: skip
    assert plant.num_velocities() == 7  # the fingers are welded at 0.02 m
    tau_drake = plant.CalcGeneralizedForces(context, forces)
    jacobian = plant.CalcJacobianTranslationalVelocity(
        context, JacobianWrtVariable.kV, body.body_frame(), offset_B.reshape(3, 1),
        plant.world_frame(), plant.world_frame(),
    )  # fmt: skip
    columns = jacobian  # (3, 7)
    estimate = human_force_from_external_torque(columns, -tau_drake)
    np.testing.assert_allclose(estimate, force, rtol=1e-9, atol=1e-9)
    # Drake's own sign would give the force backwards
    np.testing.assert_allclose(
        human_force_from_external_torque(columns, tau_drake), -force, rtol=1e-9
    )


# ---- the contract's pieces, one by one --------------------------------------------
def test_the_sender_fills_a_torque_mode_command_of_its_joints():
    sender = WallClockPandaCommandSender(num_joints=3, clock=lambda: 1234.9)
    assert sender.get_input_port().size() == 3
    # its ports by the names a diagram connects them by
    assert sender.get_input_port() == sender.GetInputPort("torque")
    assert sender.get_output_port() == sender.GetOutputPort("lcmt_panda_command")
    context = sender.CreateDefaultContext()
    sender.get_input_port().FixValue(context, [1.5, -2.0, 0.25])
    message = sender.get_output_port().Eval(context)
    assert message.utime == 1234  # the clock's microseconds, whole
    assert message.control_mode_expected == CONTROL_MODE_TORQUE
    assert message.num_joint_position == 0 and list(message.joint_position) == []
    assert message.num_joint_velocity == 0 and list(message.joint_velocity) == []
    assert message.num_joint_torque == 3
    assert list(message.joint_torque) == [1.5, -2.0, 0.25]
    assert all(type(value) is float for value in message.joint_torque)
    lcmt_panda_command.decode(message.encode())  # a message LCM can send
    default = WallClockPandaCommandSender()
    assert default.get_input_port().size() == 7  # the Panda's
    context = default.CreateDefaultContext()
    default.get_input_port().FixValue(context, TORQUE)
    before = wall_clock_us()
    stamp = default.get_output_port().Eval(context).utime
    assert before <= stamp <= wall_clock_us()  # the wall clock by default


def _command(utime=1_000_000, torque=TORQUE, mode=CONTROL_MODE_TORQUE):
    message = lcmt_panda_command()
    message.utime = utime
    message.control_mode_expected = mode
    message.num_joint_torque = len(torque)
    message.joint_torque = [float(v) for v in torque]
    return message


def test_a_verdict_is_fatal_when_the_driver_refuses_the_stream():
    from scilc_drake.systems.panda_lcm import CommandVerdict

    for reason in ("junk", "mode", "size", "nonfinite", "limit"):
        assert CommandVerdict(None, reason, 0.0).fatal, reason
    for reason in ("ok", "expired"):
        assert not CommandVerdict(None, reason, 0.0).fatal, reason


def test_safe_decode_marks_bytes_that_are_not_a_command():
    from scilc_drake.systems.panda_lcm import SafePandaCommand

    message = SafePandaCommand.decode(_command(utime=42).encode())
    assert message.utime == 42 and list(message.joint_torque) == list(TORQUE)
    junk = SafePandaCommand.decode(b"\x00\x01 not a command")
    assert isinstance(junk, lcmt_panda_command) and junk.utime == -1
    verdict = check_command(junk, 1_000_000)
    assert (verdict.reason, verdict.torque) == ("junk", None) and verdict.fatal


def test_the_drivers_rules_on_size_finiteness_and_limits():
    now = 1_000_000
    ok = check_command(_command(), now + 2500)
    assert ok.reason == "ok" and ok.age_s == pytest.approx(2.5e-3, abs=1e-12)
    assert ok.torque.dtype == float
    np.testing.assert_array_equal(ok.torque, TORQUE)
    assert check_command(_command(), now - 3000).age_s == pytest.approx(-3e-3)
    short = _command()
    short.joint_torque = list(TORQUE[:6])  # says 7, holds 6
    assert check_command(short, now).reason == "size"
    three = _command(torque=[0.0, 1.0, 2.0])
    assert check_command(three, now).reason == "size"  # the Panda's 7 by default
    assert check_command(three, now, num_joints=3).reason == "ok"
    for bad in (float("nan"), float("inf"), -float("inf")):
        torque = TORQUE.copy()
        torque[4] = bad
        verdict = check_command(_command(torque=torque), now + 1000)
        assert (verdict.reason, verdict.torque) == ("nonfinite", None)
        assert verdict.age_s == pytest.approx(1e-3)  # every verdict has its age
    assert check_command(short, now + 2000).age_s == pytest.approx(2e-3)
    junk = lcmt_panda_command()
    junk.utime = -1
    assert check_command(junk, 3_000_000).age_s == pytest.approx(3.000001)
    # torques held in memory as integers are taken as floats
    whole = _command()
    whole.joint_torque = [int(v) for v in TORQUE]
    taken = check_command(whole, now)
    assert taken.reason == "ok" and taken.torque.dtype == float
    # the expiry in whole microseconds: 10 s is 10,000,000 us, not one more
    assert check_command(_command(), now + 10_000_000, expire_s=10.0).reason == "ok"
    late = check_command(_command(), now + 10_000_001, expire_s=10.0)
    assert late.reason == "expired" and not late.fatal
    limits = np.full(7, 3.0)  # TORQUE reaches -3 and 3: at the limit, taken
    assert check_command(_command(), now, torque_limits_nm=limits).reason == "ok"
    beyond = TORQUE.copy()
    beyond[0] = -3.001
    verdict = check_command(
        _command(torque=beyond), now + 4000, torque_limits_nm=limits
    )
    assert (verdict.reason, verdict.torque) == ("limit", None) and verdict.fatal
    assert verdict.age_s == pytest.approx(4e-3)
    assert check_command(_command(torque=beyond * 1e3), now).reason == "ok"  # none
    # the refusals come before the expiry: an old command of the wrong mode
    verdict = check_command(_command(mode=2), now + 10_000_000)
    assert verdict.reason == "mode" and verdict.torque is None
    assert verdict.age_s == pytest.approx(10.0)


def test_the_human_force_from_tau_ext_is_least_squares_and_refuses_sizes():
    from scilc_drake.systems.panda_lcm import human_force_from_external_torque

    generator = np.random.default_rng(5)
    jacobian = generator.normal(size=(3, 7))
    tau = generator.normal(size=7)
    expected = -np.linalg.lstsq(jacobian.T, tau, rcond=None)[0]
    np.testing.assert_allclose(
        human_force_from_external_torque(jacobian, tau), expected, rtol=1e-10
    )
    # tau_ext as a column, the Jacobian as nested lists
    np.testing.assert_allclose(
        human_force_from_external_torque(jacobian.tolist(), tau.reshape(7, 1)),
        expected,
        rtol=1e-10,
    )
    # one task direction, a row: F = -(J tau) / (J J^T)
    row = np.array([1.0, 2.0, 2.0])
    assert human_force_from_external_torque(row, [3.0, 0.0, 0.0]) == pytest.approx(
        [-3.0 / 9.0]
    )
    with pytest.raises(
        ValueError, match="^the Jacobian has 7 joint columns, tau_ext 6 values$"
    ):
        human_force_from_external_torque(jacobian, tau[:6])


def test_at_a_singular_posture_the_lost_direction_of_the_force_is_zero():
    from scilc_drake.systems.panda_lcm import human_force_from_external_torque

    # the hand cannot move along z (the third row is 0): a force along z
    # makes no joint torque, so none is read back; x and y are exact
    jacobian = np.array([[1.0, 0.0, 0.5], [0.0, 2.0, 0.0], [0.0, 0.0, 0.0]])
    force = np.array([4.0, -1.0, 7.0])
    tau_ext = -jacobian.T @ force
    np.testing.assert_allclose(
        human_force_from_external_torque(jacobian, tau_ext), [4.0, -1.0, 0.0]
    )
    # nearly singular (condition of J J^T 1e10): the same, to the noise
    jacobian[2, 2] = 1e-5
    estimate = human_force_from_external_torque(jacobian, -jacobian.T @ force)
    np.testing.assert_allclose(estimate, force, rtol=1e-6)
