"""scilc hardware on its own (hardware.controller): the reference check before
a trial, the systems between the status and the command (the force from
tau_ext, the torque command), its checks of the scenario."""

import dataclasses
import math

import numpy as np
import pytest
from pydrake.lcm import DrakeLcm
from pydrake.systems.analysis import Simulator

from scilc_drake.core.errors import InputError
from scilc_drake.hardware.controller import HardwareController
from scilc_drake.hardware.protocol import LcmRobotError, LockstepClock, TrialChannel
from scilc_drake.systems.arm import ArmKinematics
from scilc_drake.systems.learning_controller import LearningImpedanceController
from scilc_drake.systems.panda_lcm_controller import (
    ExternalForceEstimate,
    StatusMailbox,
    TorqueCommand,
)
from scilc_drake.systems.panda_lcm_robot import status_message
from tests.helpers import short_scenario


def test_a_learned_reference_out_of_reach_is_not_played():
    scenario = short_scenario(1)
    lcm = DrakeLcm("memq://")
    hardware = HardwareController(scenario, lcm, LockstepClock(1e-3))
    context = hardware.simulator.get_mutable_context()
    learner_context = hardware.learner.GetMyMutableContextFromRoot(context)
    state = hardware.learner.learning_state(learner_context)
    far = state.signal_history.copy()
    far[:] = [2.0, 0.0, 0.45]  # 2 m from the base: beyond the Panda's reach
    hardware.learner.set_learning_state(
        learner_context, dataclasses.replace(state, signal_history=far)
    )
    with pytest.raises(LcmRobotError, match="leaves the workspace .* not played"):
        hardware.check_reference(context)
    # nothing was said on the bus: no 'ready' for a reference not checked
    heard = TrialChannel(lcm, scenario.lcm.trial_channel, LockstepClock(1e-3))
    steps = hardware.steps()
    with pytest.raises(LcmRobotError):
        next(steps)
    lcm.HandleSubscriptions(0)
    assert not heard.received


def test_force_estimate_inverts_the_drivers_external_torque():
    scenario = short_scenario(1)
    hardware = HardwareController(scenario, DrakeLcm("memq://"), LockstepClock(1e-3))
    kinematics = ArmKinematics(
        hardware.plant, hardware.robot.end_effector, scenario.task_space,
        hardware.robot.end_effector_offset_m,
    )  # fmt: skip
    estimate = ExternalForceEstimate(kinematics, cutoff_hz=30.0, period_s=1e-3)
    context = estimate.CreateDefaultContext()
    q = hardware.start_positions
    force = np.array([3.0, -4.0, 12.0])
    jacobian = kinematics.jacobian(kinematics.set_positions(q))
    estimate.GetInputPort("position_measured").FixValue(context, q)
    estimate.GetInputPort("torque_external").FixValue(context, -jacobian.T @ force)
    simulator = Simulator(estimate, context)
    simulator.AdvanceTo(1.5e-3)  # two updates (t = 0, 1 ms): 1 - (1 - a)^2 of it
    alpha = 1 - math.exp(-2 * math.pi * 30.0 * 1e-3)
    filtered = estimate.GetOutputPort("force").Eval(context)
    np.testing.assert_allclose(filtered, (1 - (1 - alpha) ** 2) * force, rtol=1e-9)
    rate = estimate.GetOutputPort("force_rate").Eval(context)
    np.testing.assert_allclose(rate, 2 * math.pi * 30.0 * (force - filtered), rtol=1e-9)
    simulator.AdvanceTo(0.5)  # 15 time constants: the force itself
    np.testing.assert_allclose(
        estimate.GetOutputPort("force").Eval(context), force, rtol=1e-6
    )


def test_torque_command_removes_gravity_and_limits_rate_and_size():
    scenario = short_scenario(1)
    hardware = HardwareController(scenario, DrakeLcm("memq://"), LockstepClock(1e-3))
    plant = hardware.plant
    limits = np.array(scenario.lcm.torque_limits_nm)
    command = TorqueCommand(plant, limits, 1000.0, 1e-3)
    context = command.CreateDefaultContext()
    q = hardware.start_positions
    scratch = plant.CreateDefaultContext()
    plant.SetPositions(scratch, q)
    gravity = plant.CalcGravityGeneralizedForces(scratch)  # tau_g
    u = -gravity + 0.5  # compensation plus 0.5 N m on each joint
    command.GetInputPort("generalized_force").FixValue(context, u)
    command.GetInputPort("position_measured").FixValue(context, q)
    simulator = Simulator(command, context)
    simulator.AdvanceTo(0.0)  # one update at t = 0: at most 1 N m moved
    np.testing.assert_allclose(command.get_output_port().Eval(context), 0.5)
    assert command.saturations == 0
    command.GetInputPort("generalized_force").FixValue(context, u + 100.0)
    # the updates at 1 and 2 ms (one at 3 ms waits for the next AdvanceTo):
    # 1 N m per tick towards 100.5, then the limits
    simulator.AdvanceTo(3e-3)
    torque = command.get_output_port().Eval(context)
    np.testing.assert_allclose(torque, 2.5)
    assert command.saturations == 2
    simulator.AdvanceTo(0.2)
    np.testing.assert_allclose(command.get_output_port().Eval(context), limits)


def test_too_many_samples_are_refused():
    import gc

    scenario = short_scenario(1)
    scenario.periods.desired_period_s = 600.0
    scenario.periods.listed_s = [600.0]
    scenario.lcm.rate_hz = 10000.0
    scenario.validate()
    with pytest.raises(InputError, match="would log .* samples"):
        HardwareController(scenario, DrakeLcm("memq://"), LockstepClock(1e-4))
    assert gc.isenabled()  # no stop inside a trial left it off


def test_the_controller_is_sim2s_learning_controller_fed_by_the_status():
    """Its LearningImpedanceController (the force filter held over a tick)
    sees [q; v] from the status and F_h, dF_h/dt from tau_ext; its torque
    goes to the torque command."""
    scenario = short_scenario(1)
    hardware = HardwareController(scenario, DrakeLcm("memq://"), LockstepClock(1e-3))
    controller = hardware.learning_controller
    assert isinstance(controller, LearningImpedanceController)
    assert hardware.learner is controller.learner()
    assert controller.force_filter().time_period() == pytest.approx(1e-3)
    context = hardware.simulator.get_mutable_context()
    q = hardware.start_positions
    v = np.linspace(-0.2, 0.2, 7)
    status = hardware.status
    status_context = status.GetMyMutableContextFromRoot(context)
    mailbox = StatusMailbox(7, lambda: 0.0)
    kinematics = ArmKinematics(
        hardware.plant, hardware.robot.end_effector, scenario.task_space,
        hardware.robot.end_effector_offset_m,
    )  # fmt: skip
    jacobian = kinematics.jacobian(kinematics.set_positions(q))
    force = np.array([3.0, -4.0, 12.0])
    mailbox.handle(
        status_message(1, q, v, np.zeros(7), np.zeros(7), -jacobian.T @ force).encode()
    )
    status.set_status(status_context, mailbox)
    estimate = hardware.force_estimate
    estimate_context = estimate.GetMyMutableContextFromRoot(context)
    estimate_context.SetDiscreteState(np.concatenate([force, 0.5 * force]))
    controller_context = controller.GetMyContextFromRoot(context)
    np.testing.assert_array_equal(
        controller.GetInputPort("estimated_state").Eval(controller_context),
        np.concatenate([q, v]),
    )
    for name, port in (("interaction_force", "force"),
                       ("interaction_force_rate", "force_rate")):  # fmt: skip
        np.testing.assert_array_equal(
            controller.GetInputPort(name).Eval(controller_context),
            estimate.GetOutputPort(port).Eval(estimate_context),
        )
    command = hardware.command
    np.testing.assert_array_equal(
        command.GetInputPort("generalized_force").Eval(
            command.GetMyContextFromRoot(context)
        ),
        controller.GetOutputPort("generalized_force").Eval(controller_context),
    )
