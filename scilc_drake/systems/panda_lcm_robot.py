"""The robot's side of the Panda's LCM contract (scilc robot-sim): a simulated
drake-franka-driver.

:class:`SimulatedPandaDriver` takes ``lcmt_panda_command`` by the driver's
rules (:func:`~scilc_drake.systems.panda_lcm.check_command`: mode, size,
expiry against the wall clock, the damping fallback) and holds the torque
plus gravity compensation for the plant; :class:`SimulatedPandaStatus`
publishes ``lcmt_panda_status`` as the driver fills it, with libfranka's
external-torque estimate in the driver's sign (:func:`status_message`). The
controller's side is :mod:`scilc_drake.systems.panda_lcm_controller`.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from drake import lcmt_panda_command, lcmt_panda_status
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import Context, LeafSystem

from scilc_drake.systems.panda_lcm import (
    CONTROL_MODE_TORQUE,
    DEFAULT_EXPIRE_S,
    REFUSED,
    check_command,
    wall_clock_us,
)

COMMAND_VERDICTS = ("ok", "expired", "none", *REFUSED)


class SimulatedPandaDriver(LeafSystem):
    """What drake-franka-driver does with ``PANDA_COMMAND`` in torque mode, for a
    simulated Panda: every ``period_s`` (its 1 kHz loop) it takes the latest
    command by :func:`~scilc_drake.systems.panda_lcm.check_command` against
    the wall clock and holds its torques; an expired command, or none yet,
    holds the fallback, damping -``damping`` v; a command of the wrong mode
    or size is refused (the driver throws; here it is counted and the
    fallback holds). The plant gets the
    held torque plus gravity compensation (the robot adds it: commands are
    torques *without* gravity).

    .. pydrake_system::

        name: SimulatedPandaDriver
        input_ports:
        - lcmt_panda_command
        - estimated_state
        output_ports:
        - generalized_force
        - commanded_torque

    ``counts`` tallies the loop's verdicts (:data:`COMMAND_VERDICTS`) since the
    last :meth:`reset_counts`: a process-wide tally a simulated robot reports,
    as the driver's log does.

    Args:
        plant: the arm's finalized plant (a scratch context for gravity).
        damping: the fallback's joint damping (N m s / rad).
        period_s: the driver loop's period (s).
        expire_s: a command older than this is dropped (the driver's --expire_sec).
        clock: microseconds since the epoch (tests inject their own).
    """

    def __init__(
        self,
        plant,
        damping: float,
        period_s: float = 1e-3,
        expire_s: float = DEFAULT_EXPIRE_S,
        clock: Callable[[], int] = wall_clock_us,
        torque_limits_nm=None,
    ):
        super().__init__()
        self._plant = plant
        self._scratch = plant.CreateDefaultContext()
        self._num_joints = plant.num_velocities()
        self._damping = float(damping)
        self._limits = (
            None if torque_limits_nm is None else np.asarray(torque_limits_nm, float)
        )
        self._expire_s = float(expire_s)
        self._clock = clock
        self.counts = dict.fromkeys(COMMAND_VERDICTS, 0)
        self._command_port = self.DeclareAbstractInputPort(
            "lcmt_panda_command", AbstractValue.Make(lcmt_panda_command())
        )
        self._state_port = self.DeclareVectorInputPort(
            "estimated_state", 2 * self._num_joints
        )
        # [the held torque, the gravity compensation at the tick's q]: both
        # held for a tick, as libfranka's 1 kHz cycle computes them
        self._held = self.DeclareDiscreteState(2 * self._num_joints)
        self.DeclarePeriodicDiscreteUpdateEvent(period_s, 0.0, self._tick)
        n, ticket = self._num_joints, {self.discrete_state_ticket(self._held)}
        self.DeclareVectorOutputPort(
            "generalized_force",
            n,
            lambda context, output: output.SetFromVector(
                np.add(*np.split(context.get_discrete_state(self._held).get_value(), 2))
            ),
            ticket,
        )
        self.DeclareVectorOutputPort(
            "commanded_torque",
            n,
            lambda context, output: output.SetFromVector(
                context.get_discrete_state(self._held).get_value()[:n]
            ),
            ticket,
        )

    def reset_counts(self) -> None:
        self.counts = dict.fromkeys(COMMAND_VERDICTS, 0)

    def _tick(self, context: Context, discrete_state) -> None:
        message = self._command_port.Eval(context)
        if message.utime == 0:  # nothing received yet
            reason, torque = "none", None
        else:
            verdict = check_command(
                message, self._clock(), self._expire_s, self._num_joints, self._limits
            )
            reason, torque = verdict.reason, verdict.torque
        self.counts[reason] += 1
        state = self._state_port.Eval(context)
        if torque is None:  # the fallback: gravity compensation with damping
            torque = -self._damping * state[self._num_joints :]
        self._plant.SetPositions(self._scratch, state[: self._num_joints])
        # tau_g is the generalized force gravity applies; compensation is -tau_g
        gravity = self._plant.CalcGravityGeneralizedForces(self._scratch)
        discrete_state.get_mutable_vector(self._held).SetFromVector(
            np.concatenate([torque, -gravity])
        )


def status_message(
    utime: int,
    positions,
    velocities,
    commanded_torque,
    measured_torque,
    external_torque,
    success_rate: float = 1.0,
) -> lcmt_panda_status:
    """An ``lcmt_panda_status`` as the driver fills it in torque mode (every
    per-joint array of the joints' size; ``joint_torque_external`` in the
    driver's sign, opposite to Drake's)."""
    message = lcmt_panda_status()
    message.utime = int(utime)
    message.robot_utime = int(utime)
    num_joints = len(positions)
    message.num_joints = num_joints
    zeros = [0.0] * num_joints
    message.joint_position = [float(v) for v in positions]
    message.joint_position_desired = list(message.joint_position)
    message.joint_velocity = [float(v) for v in velocities]
    message.joint_velocity_desired = zeros
    message.joint_acceleration_desired = zeros
    message.joint_torque = [float(v) for v in measured_torque]
    message.joint_torque_desired = [float(v) for v in commanded_torque]
    message.joint_torque_external = [float(v) for v in external_torque]
    message.control_mode = CONTROL_MODE_TORQUE
    message.robot_mode = lcmt_panda_status.kMove
    message.control_command_success_rate = float(success_rate)
    return message


class SimulatedPandaStatus(LeafSystem):
    """``lcmt_panda_status`` of a simulated Panda, stamped with the wall clock:
    q, v, the torque the driver holds, and libfranka's external-torque
    estimate in the driver's sign, tau_ext = -J^T F_h (J: the held point's
    task Jacobian) plus white noise of ``noise_std_nm`` per joint (drawn at
    every ``period_s`` from the generator :meth:`start_trial` seeds).

    .. pydrake_system::

        name: SimulatedPandaStatus
        input_ports:
        - estimated_state
        - commanded_torque
        - interaction_force
        output_ports:
        - lcmt_panda_status

    Args:
        kinematics: an ArmKinematics of the simulated arm (its own scratch).
        noise_std_nm: the external-torque estimate's noise (N m, per joint).
        period_s: the status period (s); the noise is drawn at this rate.
        clock: microseconds since the epoch.
    """

    def __init__(
        self,
        kinematics,
        noise_std_nm: float = 0.0,
        period_s: float = 1e-3,
        clock: Callable[[], int] = wall_clock_us,
    ):
        super().__init__()
        self._kinematics = kinematics
        plant = kinematics.plant
        self._num_joints = plant.num_velocities()
        self._noise_std = float(noise_std_nm)
        self._clock = clock
        self._generator = np.random.default_rng(0)
        self._gravity_context = plant.CreateDefaultContext()
        self._state_port = self.DeclareVectorInputPort(
            "estimated_state", 2 * self._num_joints
        )
        self._torque_port = self.DeclareVectorInputPort(
            "commanded_torque", self._num_joints
        )
        self._force_port = self.DeclareVectorInputPort(
            "interaction_force", kinematics.task_space.dimension
        )
        self._noise = self.DeclareDiscreteState(self._num_joints)
        if self._noise_std > 0:
            self.DeclarePeriodicDiscreteUpdateEvent(period_s, 0.0, self._draw)
        self.DeclareAbstractOutputPort(
            "lcmt_panda_status",
            lambda: AbstractValue.Make(lcmt_panda_status()),
            self._calc_status,
        )

    def start_trial(self, context: Context, seed: int, iteration: int) -> None:
        """The noise of trial ``iteration``, from the seed (deterministic)."""
        self._generator = np.random.default_rng([int(seed), int(iteration), 23])
        context.get_mutable_discrete_state(self._noise).SetFromVector(
            np.zeros(self._num_joints)
        )

    def _draw(self, context: Context, discrete_state) -> None:
        discrete_state.get_mutable_vector(self._noise).SetFromVector(
            self._generator.normal(0.0, self._noise_std, self._num_joints)
        )

    def _calc_status(self, context: Context, output) -> None:
        state = self._state_port.Eval(context)
        n = self._num_joints
        jacobian = self._kinematics.jacobian(self._kinematics.set_state(state))
        force = self._force_port.Eval(context)
        noise = context.get_discrete_state(self._noise).get_value()
        external = -(jacobian.T @ force) + noise  # the driver's sign
        commanded = self._torque_port.Eval(context)
        plant = self._kinematics.plant
        plant.SetPositions(self._gravity_context, state[:n])
        measured = commanded - plant.CalcGravityGeneralizedForces(self._gravity_context)
        output.set_value(
            status_message(
                self._clock(), state[:n], state[n:], commanded, measured, external
            )
        )
