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
from tests.helpers import exactly, short_scenario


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
    try:  # the solver's own reason, quoted on one line
        hardware.kinematics.solve_positions([2.0, 0.0, 0.45], hardware.start_positions)
    except InputError as error:
        reason = " ".join(str(error).split())
    with pytest.raises(
        LcmRobotError,
        match=exactly(
            f"the learned reference leaves the workspace at s = 0 s ({reason}); "
            "not played"
        ),
    ):
        hardware.check_reference(context)
    # nothing was said on the bus: no 'ready' for a reference not checked
    heard = TrialChannel(lcm, scenario.lcm.trial_channel, LockstepClock(1e-3))
    steps = hardware.steps()
    with pytest.raises(LcmRobotError):
        next(steps)
    lcm.HandleSubscriptions(0)
    assert not heard.received


def test_force_estimate_inverts_the_drivers_external_torque(controller_parts):
    _, _, q, kinematics = controller_parts
    estimate = ExternalForceEstimate(kinematics, cutoff_hz=30.0, period_s=1e-3)
    context = estimate.CreateDefaultContext()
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
    np.testing.assert_allclose(command.GetOutputPort("torque").Eval(context), 0.5)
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


# ---- the controller's side of the LCM contract, system by system ------------------
@pytest.fixture(scope="module")
def controller_parts():
    """(the scenario, the controller's plant, its start posture, its kinematics)."""
    scenario = short_scenario(1)
    hardware = HardwareController(scenario, DrakeLcm("memq://"), LockstepClock(1e-3))
    kinematics = ArmKinematics(
        hardware.plant, hardware.robot.end_effector, scenario.task_space,
        hardware.robot.end_effector_offset_m,
    )  # fmt: skip
    return scenario, hardware.plant, hardware.start_positions, kinematics


def test_the_force_estimate_updates_every_period_from_zero(controller_parts):
    _, _, q, kinematics = controller_parts
    estimate = ExternalForceEstimate(kinematics, cutoff_hz=5.0, period_s=0.01)
    assert estimate.GetInputPort("position_measured").size() == 7
    assert estimate.GetInputPort("torque_external").size() == 7
    assert estimate.GetOutputPort("force").size() == 3
    context = estimate.CreateDefaultContext()
    force = np.array([-2.0, 1.0, 6.0])
    jacobian = kinematics.jacobian(kinematics.set_positions(q))
    estimate.GetInputPort("position_measured").FixValue(context, q)
    estimate.GetInputPort("torque_external").FixValue(context, -jacobian.T @ force)
    np.testing.assert_array_equal(estimate.GetOutputPort("force").Eval(context), 0)
    simulator = Simulator(estimate, context)
    simulator.AdvanceTo(0.025)  # updates at 0, 10 and 20 ms
    alpha = 1 - math.exp(-2 * math.pi * 5.0 * 0.01)
    filtered = (1 - (1 - alpha) ** 3) * force
    np.testing.assert_allclose(
        estimate.GetOutputPort("force").Eval(context), filtered, rtol=1e-9
    )
    # the state: [F_raw, F_f]
    np.testing.assert_allclose(
        context.get_discrete_state_vector().CopyToVector(),
        np.concatenate([force, filtered]),
        rtol=1e-9,
    )
    np.testing.assert_allclose(
        estimate.GetOutputPort("force_rate").Eval(context),
        2 * math.pi * 5.0 * (force - filtered),
        rtol=1e-9,
    )
    default = ExternalForceEstimate(kinematics, cutoff_hz=5.0)  # 1 ms by default
    context = default.CreateDefaultContext()
    default.GetInputPort("position_measured").FixValue(context, q)
    default.GetInputPort("torque_external").FixValue(context, -jacobian.T @ force)
    Simulator(default, context).AdvanceTo(1.5e-3)
    alpha = 1 - math.exp(-2 * math.pi * 5.0 * 1e-3)
    np.testing.assert_allclose(
        default.GetOutputPort("force").Eval(context),
        (1 - (1 - alpha) ** 2) * force,
        rtol=1e-9,
    )


def test_the_torque_command_limits_both_ways_and_resets(controller_parts):
    scenario, plant, q, _ = controller_parts
    limits = np.array(scenario.lcm.torque_limits_nm)
    command = TorqueCommand(plant, limits, 2000.0)  # 1 ms by default: 2 N m a tick
    assert command.get_output_port().size() == 7
    context = command.CreateDefaultContext()
    scratch = plant.CreateDefaultContext()
    plant.SetPositions(scratch, q)
    gravity = plant.CalcGravityGeneralizedForces(scratch)
    command.GetInputPort("generalized_force").FixValue(context, -gravity - 100.0)
    command.GetInputPort("position_measured").FixValue(context, q)
    simulator = Simulator(command, context)
    simulator.AdvanceTo(1.5e-3)  # the updates at 0 and 1 ms
    np.testing.assert_allclose(command.get_output_port().Eval(context), -4.0)
    assert command.saturations == 2
    simulator.AdvanceTo(0.2)
    np.testing.assert_allclose(command.get_output_port().Eval(context), -limits)
    command.reset(context)
    np.testing.assert_array_equal(command.get_output_port().Eval(context), 0.0)
    assert command.saturations == 0
    # a torque within both limits is sent as it is, and not counted
    command.GetInputPort("generalized_force").FixValue(context, -gravity + 1.5)
    simulator.AdvanceTo(0.2 + 1e-3)
    np.testing.assert_allclose(command.get_output_port().Eval(context), 1.5)
    assert command.saturations == 0


def test_the_torque_command_refuses_bad_limits_and_a_non_finite_torque(
    controller_parts,
):
    from scilc_drake.systems.panda_lcm_controller import NonFiniteCommandError

    _, plant, q, _ = controller_parts
    with pytest.raises(ValueError, match="^the torque limits need 7 values, got 6$"):
        TorqueCommand(plant, [10.0] * 6, 100.0)
    command = TorqueCommand(plant, [10.0] * 7, 100.0)
    context = command.CreateDefaultContext()
    force = np.zeros(7)
    force[3] = np.nan
    command.GetInputPort("generalized_force").FixValue(context, force)
    command.GetInputPort("position_measured").FixValue(context, q)
    with pytest.raises(
        NonFiniteCommandError,
        match="^the controller computed a non-finite joint torque$",
    ):
        Simulator(command, context).AdvanceTo(0.0)


def _status(n=7, mode=None, **arrays):
    q = arrays.get("q", np.linspace(0.1, 0.7, n))
    v = arrays.get("v", np.linspace(-0.3, 0.3, n))
    tau = arrays.get("tau", np.arange(n) - 2.0)
    message = status_message(5, q, v, np.zeros(n), np.zeros(n), tau)
    if mode is not None:
        message.robot_mode = mode
    return message


def test_the_mailbox_keeps_the_latest_checked_status():
    times = iter([1.25, 2.5])
    mailbox = StatusMailbox(7, lambda: next(times))
    assert mailbox.latest is None and mailbox.last_s is None
    assert (mailbox.count, mailbox.fresh, mailbox.fault) == (0, False, None)
    assert mailbox.refused == {"junk": 0, "size": 0, "nonfinite": 0}
    first = _status()
    mailbox.handle(first.encode())
    q, v, tau = mailbox.latest
    np.testing.assert_array_equal(q, first.joint_position)
    np.testing.assert_array_equal(v, first.joint_velocity)
    np.testing.assert_array_equal(tau, first.joint_torque_external)
    assert (mailbox.count, mailbox.fresh, mailbox.last_s) == (1, True, 1.25)
    mailbox.fresh = False
    mailbox.handle(b"\x07 torn bytes")
    assert mailbox.refused["junk"] == 1 and mailbox.fault is None
    mailbox.handle(b"")  # counted, not just flagged
    assert mailbox.refused["junk"] == 2
    assert (mailbox.count, mailbox.fresh, mailbox.last_s) == (1, False, 1.25)
    second = _status(q=np.full(7, 0.5))
    mailbox.handle(second.encode())
    np.testing.assert_array_equal(mailbox.latest[0], 0.5)
    assert (mailbox.count, mailbox.fresh, mailbox.last_s) == (2, True, 2.5)


@pytest.mark.parametrize(
    "status, refused, fault",
    [
        (_status(6), "size", "the robot reports 6 joints, the scenario's arm has 7"),
        (
            _status(q=[0.1, 0.2, np.nan, 0.0, 0.0, 0.0, 0.0]),
            "nonfinite",
            "the robot's status holds a non-finite value",
        ),
        (
            _status(v=[0.0] * 6 + [np.inf]),
            "nonfinite",
            "the robot's status holds a non-finite value",
        ),
        (
            _status(tau=[-np.inf] + [0.0] * 6),
            "nonfinite",
            "the robot's status holds a non-finite value",
        ),
    ],
)
def test_a_status_the_controller_cannot_use_is_refused_and_faults(
    status, refused, fault
):
    mailbox = StatusMailbox(7, lambda: 1.0)
    mailbox.handle(status.encode())
    assert mailbox.refused[refused] == 1
    assert mailbox.fault == fault
    assert mailbox.latest is None and mailbox.count == 0 and not mailbox.fresh
    mailbox.handle(status.encode())  # counted, not just flagged
    assert mailbox.refused[refused] == 2
    mailbox.handle(_status(6).encode())  # the first fault is the one kept
    mailbox.handle(_status(mode=status.kReflex).encode())
    assert mailbox.fault == fault


@pytest.mark.parametrize(
    "mode, what",
    [
        ("kReflex", "a reflex"),
        ("kUserStopped", "the user stop"),
        ("kAutomaticErrorRecovery", "automatic error recovery"),
    ],
)
def test_a_driver_that_stopped_following_faults_the_mailbox(mode, what):
    from drake import lcmt_panda_status

    code = getattr(lcmt_panda_status, mode)
    mailbox = StatusMailbox(7, lambda: 3.0)
    mailbox.handle(_status(mode=code).encode())
    assert mailbox.fault == f"the driver reports {what} (robot_mode {code})"
    assert mailbox.count == 1  # the status itself is good: kept
    for other in ("kIdle", "kMove", "kGuiding", "kOther"):
        clean = StatusMailbox(7, lambda: 3.0)
        clean.handle(_status(mode=getattr(lcmt_panda_status, other)).encode())
        assert clean.fault is None, other


def test_the_status_source_outputs_the_mailboxs_latest():
    from scilc_drake.systems.panda_lcm_controller import PandaStatusSource

    source = PandaStatusSource(3)
    context = source.CreateDefaultContext()
    mailbox = StatusMailbox(3, lambda: 0.0)
    source.set_status(context, mailbox)  # nothing yet: nothing set
    for name in ("position_measured", "velocity_measured", "torque_external"):
        assert source.GetOutputPort(name).size() == 3
        np.testing.assert_array_equal(source.GetOutputPort(name).Eval(context), 0)
    mailbox.handle(
        _status(3, q=[1.0, 2.0, 3.0], v=[4.0, 5.0, 6.0], tau=[7.0, 8.0, 9.0]).encode()
    )
    assert mailbox.fresh
    source.set_status(context, mailbox)
    assert mailbox.fresh is False  # taken (a flag: False, not just falsy)
    for name, values in (
        ("position_measured", [1.0, 2.0, 3.0]),
        ("velocity_measured", [4.0, 5.0, 6.0]),
        ("torque_external", [7.0, 8.0, 9.0]),
    ):
        np.testing.assert_array_equal(source.GetOutputPort(name).Eval(context), values)


# ---- the controller's own pieces: timing, periods, the status path ----------------
def test_a_trials_timing_figures_from_its_command_stamps():
    from scilc_drake.hardware.controller import HardwareTiming

    timing = HardwareTiming(
        status_received=300, wall_s=0.5, command_stamps=[1000, 2000, 4000, 5000]
    )
    figures = timing.record(0.4, 7, lockstep=False)
    intervals = np.array([1.0, 2.0, 1.0])  # ms
    assert figures == {
        "status_rate_hz": 600.0,
        "realtime_rate": 0.8,
        "statuses_received": 300,
        "commands_sent": 4,
        "torque_limited_ticks": 7,
        "command_period_ms_mean": pytest.approx(intervals.mean()),
        "command_period_ms_std": pytest.approx(intervals.std()),
        "command_period_ms_max": 2.0,
    }
    # in lockstep nothing was measured on the wall clock
    lockstep = timing.record(0.4, 0, lockstep=True)
    assert lockstep["realtime_rate"] is None
    assert all(
        lockstep[f"command_period_ms_{n}"] is None for n in ("mean", "std", "max")
    )
    assert lockstep["status_rate_hz"] == 600.0
    # no wall time: the rate over the period; one stamp: no interval
    empty = HardwareTiming(status_received=40, command_stamps=[7]).record(0.4, 0, False)
    assert empty["status_rate_hz"] == pytest.approx(100.0)
    assert empty["realtime_rate"] is None and empty["command_period_ms_max"] is None
    assert HardwareTiming().command_stamps == []
    # each condition on its own: one stamp; one interval; no wall time
    one = HardwareTiming(status_received=40, wall_s=0.5, command_stamps=[7])
    assert one.record(0.4, 0, False)["realtime_rate"] is None
    two = HardwareTiming(status_received=40, wall_s=0.5, command_stamps=[7, 1007])
    assert two.record(0.4, 0, False)["command_period_ms_max"] == 1.0
    unclocked = HardwareTiming(status_received=40, command_stamps=[7, 1007, 2007])
    assert unclocked.record(0.4, 0, False)["command_period_ms_mean"] is None


@pytest.fixture(scope="module")
def tiny_controller():
    from tests.helpers import tiny_lcm_scenario

    scenario = tiny_lcm_scenario(2)
    return HardwareController(scenario, DrakeLcm("memq://"), LockstepClock(0.01))


def test_an_announced_period_is_plausible_in_a_task_of_td(tiny_controller):
    plausible = tiny_controller._plausible_period  # Td = 0.4 s
    assert plausible(1e-3) and plausible(1.2) and plausible(0.4)
    assert not plausible(0.999e-3) and not plausible(1.2000001)
    assert not plausible(float("nan")) and not plausible(float("inf"))
    assert not plausible(-0.4)


def test_the_playback_period_is_the_knowledges(tiny_controller):
    scenario = tiny_controller.settings
    assert scenario.knowledge().name == "oracle"
    assert tiny_controller._playback_period(0.38) == 0.38  # T_i itself
    predicted = short_scenario(1)
    predicted.period_knowledge = "predicted"
    predicted.validate()
    hardware = HardwareController(predicted, DrakeLcm("memq://"), LockstepClock(1e-3))
    assert predicted.period_knowledge.predictor == "last"
    assert hardware._playback_period(1.9) == 2.0  # no trial yet: Td
    hardware.checkpoint.trajectories["periods"] = np.array([2.1])
    assert hardware._playback_period(1.9) == 2.1  # the last trial's


def test_the_status_path_keeps_the_latest_of_the_right_type(tiny_controller):
    from drake import lcmt_drake_signal

    hardware = tiny_controller
    before = dict(hardware.mailbox.refused)
    received = hardware.status_count
    hardware._on_status(lcmt_drake_signal().encode())  # another LCM type
    assert hardware.mailbox.refused["junk"] == before["junk"] + 1
    assert hardware.status_count == received
    q = hardware.start_positions
    first = status_message(1, q, np.zeros(7), np.zeros(7), np.zeros(7), np.zeros(7))
    second = status_message(2, q, np.ones(7), np.zeros(7), np.zeros(7), np.zeros(7))
    hardware._on_status(first.encode())
    hardware._on_status(second.encode())
    assert hardware.status_count == received + 2
    context = hardware.simulator.get_mutable_context()
    hardware._take_status(context)  # the latest, into the diagram
    status_context = hardware.status.GetMyContextFromRoot(context)
    np.testing.assert_array_equal(
        hardware.status.GetOutputPort("velocity_measured").Eval(status_context), 1.0
    )
    assert not hardware.mailbox.fresh
    count = hardware.mailbox.count
    hardware._take_status(context)  # nothing new: nothing handled
    assert hardware.mailbox.count == count
    assert hardware.last_status_s == hardware.mailbox.last_s


def test_a_status_fault_stops_the_controller_in_one_line(tiny_controller):
    hardware = HardwareController(
        tiny_controller.settings, DrakeLcm("memq://"), LockstepClock(0.01)
    )
    six = status_message(1, [0.0] * 6, [0.0] * 6, [0.0] * 6, [0.0] * 6, [0.0] * 6)
    hardware._on_status(six.encode())
    with pytest.raises(
        LcmRobotError,
        match=exactly(
            "the robot reports 6 joints, the scenario's arm has 7; stopped "
            "commanding (the driver's fallback holds the arm)"
        ),
    ):
        hardware._take_status(hardware.simulator.get_mutable_context())


def test_the_watchdog_waits_for_a_first_status_then_for_each_next(tiny_controller):
    scenario = tiny_controller.settings  # wait_s 5, watchdog_s 0.05
    clock = LockstepClock(0.01)
    hardware = HardwareController(scenario, DrakeLcm("memq://"), clock)
    hardware._waiting_since = clock.monotonic()
    for _ in range(500):  # 5 s without a status: still waiting
        clock.advance()
    hardware._watchdog("while waiting")
    clock.advance()
    with pytest.raises(
        LcmRobotError,
        match=exactly(
            "no PANDA_STATUS in 5 s (lcm.wait_s): is the robot (its driver, or "
            "scilc robot-sim) on the same lcm.url?"
        ),
    ):
        hardware._watchdog("while waiting")
    q = hardware.start_positions
    hardware._on_status(status_message(1, q, q, q, q, q).encode())
    hardware._take_status(hardware.simulator.get_mutable_context())
    for _ in range(5):  # 50 ms since the status: at the limit
        clock.advance()
    hardware._watchdog("in trial 1")
    clock.advance()
    with pytest.raises(
        LcmRobotError,
        match=exactly(
            "watchdog: no PANDA_STATUS for 60 ms (lcm.watchdog_s 50 ms) in trial 1; "
            "stopped commanding (the driver's fallback holds the arm)"
        ),
    ):
        hardware._watchdog("in trial 1")


def test_a_reference_beyond_the_joint_limits_is_not_played(monkeypatch):
    import scilc_drake.hardware.controller as controller_module

    scenario = short_scenario(1)
    hardware = HardwareController(scenario, DrakeLcm("memq://"), LockstepClock(1e-3))
    context = hardware.simulator.get_mutable_context()
    hardware.check_reference(context)  # the first reference: inside
    seen = []

    def violation(plant, positions):
        seen.append(positions.shape)
        return "joint 'panda_joint4' left its limits [-3.07, -0.07] at sample 0 (q = 0)"

    monkeypatch.setattr(controller_module, "joint_limit_violation", violation)
    with pytest.raises(
        LcmRobotError,
        match=exactly(
            "the learned reference needs joint 'panda_joint4' left its limits "
            "[-3.07, -0.07] at s = 0 s; not played"
        ),
    ):
        hardware.check_reference(context)
    assert seen == [(1, 7)]  # one posture at a time


def test_the_sample_bound_is_of_three_trials_of_three_td():
    import gc

    scenario = short_scenario(1)
    scenario.periods.desired_period_s = 100.0
    scenario.periods.listed_s = [100.0]
    scenario.ilc.sample_period_s = 4.5e-4  # 900 s / 4.5e-4 s: 2e6 samples, allowed
    from scilc_drake.hardware.controller import _check_samples

    _check_samples(scenario)
    scenario.ilc.sample_period_s = 4.4e-4
    with pytest.raises(
        InputError,
        match=exactly(
            "a trial of up to 900 s (3 x 3 Td) sampled every 0.00044 s would log "
            "2.05e+06 samples, more than 2e+06: raise ilc.sample_period_s or lower "
            "lcm.rate_hz"
        ),
    ):
        _check_samples(scenario)
    scenario.ilc.sample_period_s = None  # then the driver's tick
    scenario.lcm.rate_hz = 2000.0
    _check_samples(scenario)  # 900 s x 2 kHz = 1.8e6
    scenario.lcm.rate_hz = 2300.0
    with pytest.raises(InputError, match="every 0.000434783 s would log 2.07e\\+06"):
        _check_samples(scenario)
    assert gc.isenabled()


def test_a_new_controller_names_its_parts_and_has_seen_nothing(tiny_controller):
    # its own controller: a mutant runs the tests that built one, and the
    # module's fixture was built by another test
    hardware = HardwareController(
        tiny_controller.settings, DrakeLcm("memq://"), LockstepClock(0.01)
    )
    # the names a diagram's graph (and a reader of it) shows
    names = {system.get_name() for system in hardware.diagram.GetSystems()}
    assert {
        "status", "state", "force_estimate", "learning_controller",
        "torque_command", "command_sender", "command_publisher",
    } <= names  # fmt: skip
    assert hardware.status_count == 0 and hardware.interrupted_trial is None
    hardware._take_status(hardware.simulator.get_mutable_context())  # none yet
    assert hardware.mailbox.refused == {"junk": 0, "size": 0, "nonfinite": 0}
    assert hardware.mailbox.latest is None


def test_a_controller_into_a_folder_holding_a_run_needs_force(tmp_path, capsys):
    from tests.helpers import finished_run, tiny_lcm_scenario

    out = finished_run(tmp_path, capsys, iterations=1)
    scenario = tiny_lcm_scenario(1)
    with pytest.raises(InputError, match="holds another run"):
        HardwareController(scenario, DrakeLcm("memq://"), LockstepClock(0.01), out=out)
    HardwareController(
        scenario, DrakeLcm("memq://"), LockstepClock(0.01), out=out, force=True
    )


def _waiting_controller(scenario):
    """A controller of ``scenario`` on a lockstep clock of 10 ms, its trial
    messages recorded, and one status that keeps its watchdog fed."""
    clock = LockstepClock(0.01)
    hardware = HardwareController(scenario, DrakeLcm("memq://"), clock)
    said = []
    publish = hardware.channel.publish
    hardware.channel.publish = lambda event, iteration, period_s=0.0: (
        said.append((event, iteration, round(clock.monotonic(), 6))),
        publish(event, iteration, period_s),
    )
    q = hardware.start_positions
    status = status_message(1, q, 0 * q, 0 * q, 0 * q, 0 * q).encode()
    return hardware, clock, said, status


def test_a_controller_without_a_start_says_ready_again_and_gives_up(
    tiny_controller,
):
    """'ready' again every 0.5 s (a robot that came late hears one), then after
    lcm.wait_s (5 s here) without a 'start' of the trial: one line."""
    hardware, clock, said, status = _waiting_controller(tiny_controller.settings)
    steps = hardware.steps()
    with pytest.raises(
        LcmRobotError,
        match=exactly("no 'start' of trial 1 on SCILC_TRIAL in 5 s (lcm.wait_s)"),
    ):
        while True:
            hardware._on_status(status)
            next(steps)
            clock.advance()
    assert 5.0 < clock.monotonic() <= 5.0 + 0.011  # gave up at the first tick past
    readies = [(event, i) for event, i, _ in said]
    assert readies == [("ready", 1)] * 11  # at 0, 0.5, ..., 5 s
    assert [t for *_, t in said] == pytest.approx([0.5 * k for k in range(11)])


def test_a_start_of_another_trial_or_an_implausible_period_is_ignored(
    tiny_controller,
):
    """A start of trial 2 is passed over; one of trial 1 at a period no
    trial of this task has is counted as ignored; trial 1's own start
    begins it."""
    hardware, clock, said, status = _waiting_controller(tiny_controller.settings)
    robot_side = TrialChannel(hardware.lcm, hardware.settings.lcm.trial_channel, clock)
    steps = hardware.steps()
    sends = {3: ("start", 2, 0.4), 6: ("start", 1, 40.0), 9: ("start", 1, 0.4)}
    started = None
    for k in range(40):
        if k in sends:
            robot_side.publish(*sends[k])
        hardware._on_status(status)
        next(steps)
        if hardware.interrupted_trial == 1 and started is None:
            started = k
        clock.advance()
    assert hardware.channel.ignored == 1
    assert started == 9  # the first round after its start arrived


def test_a_trial_without_its_end_stops_after_three_periods(tiny_controller):
    """An 'end' of another trial is passed over and counted; no 'end' of
    this one within 3 x its announced period (0.4 s): stopped, one line,
    the trial kept as the interrupted one."""
    hardware, clock, _, status = _waiting_controller(tiny_controller.settings)
    robot_side = TrialChannel(hardware.lcm, hardware.settings.lcm.trial_channel, clock)
    steps = hardware.steps()
    rounds = 0
    with pytest.raises(
        LcmRobotError,
        match=exactly(
            "trial 1 did not end within 1.2 s (no 'end' on SCILC_TRIAL); "
            "stopped commanding"
        ),
    ):
        while True:
            if rounds == 2:
                robot_side.publish("start", 1, 0.4)
            if rounds == 20:
                robot_side.publish("end", 2)
            hardware._on_status(status)
            next(steps)
            clock.advance()
            rounds += 1
    context = hardware.simulator.get_context()
    assert 1.2 < context.get_time() <= 1.2 + 0.011  # the first tick past 3 T
    assert hardware.channel.ignored == 1
    assert hardware.interrupted_trial == 1
