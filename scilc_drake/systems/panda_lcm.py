"""The Panda's LCM contract, as drake-franka-driver keeps it (the pieces a
controller needs first): a command sender stamped with the *wall clock*, and the rules
by which the driver takes or drops a command.

drake-franka-driver takes ``lcmt_panda_command`` on ``PANDA_COMMAND`` in
torque mode: ``control_mode_expected`` must say torque (the driver throws
otherwise), the torques must be one per joint, and a command older than
``--expire_sec`` (0.05-0.1 s; ``utime`` in microseconds since the epoch,
against the driver's wall clock) is dropped, the arm falling back to gravity
compensation with damping. pydrake's own ``PandaCommandSender`` stamps
``utime`` with the *simulation* time (a few thousand microseconds into a
run), so every command it sends a real driver is expired:
:class:`WallClockPandaCommandSender` is the sender to use, and
:func:`check_command` is the driver's rule a simulated robot applies.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from drake import lcmt_panda_command, lcmt_panda_status
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import Context, LeafSystem

PANDA_JOINTS = 7
# the driver's --expire_sec default range (s); robot-sim's default
DEFAULT_EXPIRE_S = 0.1
CONTROL_MODE_TORQUE = lcmt_panda_status.CONTROL_MODE_TORQUE


def wall_clock_us() -> int:
    """Microseconds since the epoch: the clock the driver's expiry reads."""
    return time.time_ns() // 1000


class WallClockPandaCommandSender(LeafSystem):
    """Torques in, ``lcmt_panda_command`` out (torque mode), stamped with the
    wall clock when the message is computed (not the simulation time, which
    the driver would read as a command from 1970).

    .. pydrake_system::

        name: WallClockPandaCommandSender
        input_ports:
        - torque
        output_ports:
        - lcmt_panda_command

    Args:
        num_joints: the arm's joints (7 for the Panda).
        clock: microseconds since the epoch (tests inject their own).
    """

    def __init__(
        self,
        num_joints: int = PANDA_JOINTS,
        clock: Callable[[], int] = wall_clock_us,
    ):
        super().__init__()
        self._num_joints = int(num_joints)
        self._clock = clock
        self.DeclareVectorInputPort("torque", self._num_joints)
        self.DeclareAbstractOutputPort(
            "lcmt_panda_command",
            lambda: AbstractValue.Make(lcmt_panda_command()),
            self._calc_command,
        )

    def _calc_command(self, context: Context, output) -> None:
        message = lcmt_panda_command()
        message.utime = int(self._clock())
        message.control_mode_expected = CONTROL_MODE_TORQUE
        message.num_joint_position = 0
        message.joint_position = []
        message.num_joint_velocity = 0
        message.joint_velocity = []
        torque = self.get_input_port(0).Eval(context)
        message.num_joint_torque = self._num_joints
        message.joint_torque = [float(value) for value in torque]
        output.set_value(message)


@dataclass(frozen=True)
class CommandVerdict:
    """What the driver does with a command: ``torque`` to apply (None: not
    applied) and why (``ok``, ``expired``: the damping fallback; ``mode``,
    ``size``: the driver refuses the command stream and stops)."""

    torque: np.ndarray | None
    reason: str
    age_s: float

    @property
    def fatal(self) -> bool:
        return self.reason in REFUSED


# the verdicts of a command the driver refuses (the real one throws or
# reflexes): not decodable, another mode, another size, a non-finite torque,
# a torque beyond the arm's limits
REFUSED = ("junk", "mode", "size", "nonfinite", "limit")
# a decoded message's utime when its bytes were not a command (SafePandaCommand)
UNDECODABLE_UTIME = -1


class SafePandaCommand(lcmt_panda_command):
    """``lcmt_panda_command`` whose decode never raises: bytes that are not a
    command decode to a message marked undecodable (``utime`` -1), which
    :func:`check_command` refuses as "junk" (an LcmSubscriberSystem's handler
    that raised would stop the whole simulation)."""

    @staticmethod
    def decode(data):
        try:
            return lcmt_panda_command.decode(data)
        except Exception:  # another type on the channel, torn bytes
            message = lcmt_panda_command()
            message.utime = UNDECODABLE_UTIME
            return message


def check_command(
    message: lcmt_panda_command,
    now_us: int,
    expire_s: float = DEFAULT_EXPIRE_S,
    num_joints: int = PANDA_JOINTS,
    torque_limits_nm=None,
) -> CommandVerdict:
    """The driver's rules for a torque-mode command received at ``now_us``
    (microseconds since the epoch): decodable, the mode, one finite torque
    per joint within ``torque_limits_nm`` (when given), and an age (now -
    utime) of at most ``expire_s``."""
    age_us = int(now_us) - int(message.utime)  # integers: the boundary exact
    age_s = age_us * 1e-6
    if message.utime == UNDECODABLE_UTIME:
        return CommandVerdict(None, "junk", age_s)
    if message.control_mode_expected != CONTROL_MODE_TORQUE:
        return CommandVerdict(None, "mode", age_s)
    if (
        message.num_joint_torque != num_joints
        or len(message.joint_torque) != num_joints
    ):
        return CommandVerdict(None, "size", age_s)
    torque = np.asarray(message.joint_torque, dtype=float)
    if not np.all(np.isfinite(torque)):
        return CommandVerdict(None, "nonfinite", age_s)
    if torque_limits_nm is not None and np.any(np.abs(torque) > torque_limits_nm):
        return CommandVerdict(None, "limit", age_s)
    if age_us > round(expire_s * 1e6):
        return CommandVerdict(None, "expired", age_s)
    return CommandVerdict(torque, "ok", age_s)


# above this condition number of J J^T, F_h comes from the SVD's pseudo-inverse
FORCE_GRAM_MAX_CONDITION = 1e8


def human_force_from_external_torque(
    translational_jacobian: np.ndarray, joint_torque_external: np.ndarray
) -> np.ndarray:
    """F_h, the force the human applies at the held point, from the driver's
    ``joint_torque_external`` (libfranka's tau_ext_hat_filtered), whose sign
    is opposite to Drake's: the driver reports tau_ext = -J^T F_h, so

        F_h = -(J^T)^+ tau_ext,    J = d p / d q (3 x n, the held point)

    (least squares: the joint torques a force at the hand can explain; a
    singular posture's lost direction is left at 0 by the pseudo-inverse)."""
    jacobian = np.atleast_2d(np.asarray(translational_jacobian, dtype=float))
    torque = np.asarray(joint_torque_external, dtype=float).reshape(-1)
    if jacobian.shape[1] != torque.size:
        raise ValueError(
            f"the Jacobian has {jacobian.shape[1]} joint columns, tau_ext "
            f"{torque.size} values"
        )
    # (J^T)^+ = (J J^T)^-1 J for J of full row rank (a 3 x 3 solve: a tenth
    # of an SVD's time at 1 kHz); the SVD's pseudo-inverse near a singularity
    gram = jacobian @ jacobian.T
    eigenvalues = np.linalg.eigvalsh(gram)  # ascending; a tenth of an SVD's time
    if eigenvalues[0] * FORCE_GRAM_MAX_CONDITION > eigenvalues[-1]:
        return -np.linalg.solve(gram, jacobian @ torque)
    return -np.linalg.pinv(jacobian.T) @ torque


# ---- the robot's side (scilc robot-sim): the driver's rules, its status ------
COMMAND_VERDICTS = ("ok", "expired", "none", *REFUSED)


class SimulatedPandaDriver(LeafSystem):
    """What drake-franka-driver does with ``PANDA_COMMAND`` in torque mode, for a
    simulated Panda: every ``period_s`` (its 1 kHz loop) it takes the latest
    command by :func:`check_command` against the wall clock and holds its
    torques; an expired command, or none yet, holds the fallback, damping
    -``damping`` v; a command of the wrong mode or size is refused (the driver
    throws; here it is counted and the fallback holds). The plant gets the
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


# ---- the controller's side (scilc hardware) ----------------------------------
class ExternalForceEstimate(LeafSystem):
    """F_h on the task coordinates from the driver's ``joint_torque_external``:
    F_raw = -(J^T)^+ tau_ext (:func:`human_force_from_external_torque`),
    low-passed every ``period_s`` by a first-order filter of cutoff
    ``cutoff_hz`` (F_f += (1 - exp(-w dt)) (F_raw - F_f), w = 2 pi f_c).
    ``force`` is F_f; ``force_rate`` is the filter's own derivative,
    w (F_raw - F_f): the controller's dF_h/dt without differencing noise.

    .. pydrake_system::

        name: ExternalForceEstimate
        input_ports:
        - position_measured
        - torque_external
        output_ports:
        - force
        - force_rate

    Args:
        kinematics: an ArmKinematics of the controller's model of the arm.
        cutoff_hz: the filter's cutoff (Hz).
        period_s: the update period (s), the status rate.
    """

    def __init__(self, kinematics, cutoff_hz: float, period_s: float = 1e-3):
        super().__init__()
        self._kinematics = kinematics
        num_joints = kinematics.plant.num_positions()
        self._num_joints = num_joints
        n = kinematics.task_space.dimension
        self._n = n
        self._omega = 2.0 * np.pi * float(cutoff_hz)
        self._alpha = 1.0 - float(np.exp(-self._omega * period_s))
        self._position_port = self.DeclareVectorInputPort(
            "position_measured", num_joints
        )
        self._torque_port = self.DeclareVectorInputPort("torque_external", num_joints)
        self._state = self.DeclareDiscreteState(2 * n)  # [F_raw, F_f]
        self.DeclarePeriodicDiscreteUpdateEvent(period_s, 0.0, self._update)
        ticket = {self.discrete_state_ticket(self._state)}
        self.DeclareVectorOutputPort(
            "force",
            n,
            lambda context, output: output.SetFromVector(self._filtered(context)[1]),
            ticket,
        )
        self.DeclareVectorOutputPort(
            "force_rate",
            n,
            lambda context, output: output.SetFromVector(
                self._omega * np.subtract(*self._filtered(context))
            ),
            ticket,
        )

    def _filtered(self, context: Context) -> tuple[np.ndarray, np.ndarray]:
        value = context.get_discrete_state(self._state).get_value()
        return value[: self._n], value[self._n :]

    def _update(self, context: Context, discrete_state) -> None:
        positions = self._position_port.Eval(context)
        context_q = self._kinematics.set_positions(positions)
        raw = human_force_from_external_torque(
            self._kinematics.jacobian(context_q), self._torque_port.Eval(context)
        )
        _, filtered = self._filtered(context)
        filtered = filtered + self._alpha * (raw - filtered)
        discrete_state.get_mutable_vector(self._state).SetFromVector(
            np.concatenate([raw, filtered])
        )


class NonFiniteCommandError(RuntimeError):
    """A command that would not be finite (raised before it is sent)."""


class TorqueCommand(LeafSystem):
    """The torque sent to the driver: the controller's joint torque u without
    gravity (u + tau_g(q): the driver adds the compensation), every
    ``period_s`` moved towards it by at most ``rate_limit_nm_per_s`` dt per
    joint and clipped to +-``torque_limits_nm``. ``saturations`` counts the
    updates a limit changed (since :meth:`reset`).

    .. pydrake_system::

        name: TorqueCommand
        input_ports:
        - generalized_force
        - position_measured
        output_ports:
        - torque

    Args:
        plant: the controller's model of the arm (gravity).
        torque_limits_nm: per joint (N m).
        rate_limit_nm_per_s: the largest change per second (N m / s).
        period_s: the command period (s).
    """

    def __init__(self, plant, torque_limits_nm, rate_limit_nm_per_s, period_s=1e-3):
        super().__init__()
        self._plant = plant
        self._scratch = plant.CreateDefaultContext()
        num_joints = plant.num_velocities()
        self._limits = np.asarray(torque_limits_nm, dtype=float)
        if self._limits.shape != (num_joints,):
            raise ValueError(
                f"the torque limits need {num_joints} values, got {self._limits.size}"
            )
        self._step = float(rate_limit_nm_per_s) * float(period_s)
        self.saturations = 0
        self._force_port = self.DeclareVectorInputPort("generalized_force", num_joints)
        self._position_port = self.DeclareVectorInputPort(
            "position_measured", num_joints
        )
        self._torque = self.DeclareDiscreteState(num_joints)
        self.DeclarePeriodicDiscreteUpdateEvent(period_s, 0.0, self._update)
        self.DeclareVectorOutputPort(
            "torque",
            num_joints,
            lambda context, output: output.SetFromVector(
                context.get_discrete_state(self._torque).get_value()
            ),
            {self.discrete_state_ticket(self._torque)},
        )

    def reset(self, context: Context) -> None:
        """A trial's start: no torque held, no saturation counted."""
        context.get_mutable_discrete_state(self._torque).SetFromVector(
            np.zeros(self._limits.size)
        )
        self.saturations = 0

    def _update(self, context: Context, discrete_state) -> None:
        self._plant.SetPositions(self._scratch, self._position_port.Eval(context))
        gravity = self._plant.CalcGravityGeneralizedForces(self._scratch)  # tau_g
        wanted = self._force_port.Eval(context) + gravity
        if not np.all(np.isfinite(wanted)):  # never sent: the trial loop stops
            raise NonFiniteCommandError(
                "the controller computed a non-finite joint torque"
            )
        last = context.get_discrete_state(self._torque).get_value()
        torque = np.clip(
            np.clip(wanted, last - self._step, last + self._step),
            -self._limits,
            self._limits,
        )
        if not np.array_equal(torque, wanted):
            self.saturations += 1
        discrete_state.get_mutable_vector(self._torque).SetFromVector(torque)


# robot_mode values after which the driver does not follow commands (a
# reflex, the user stop, the automatic recovery): a controller stops
STOPPED_ROBOT_MODES = {
    lcmt_panda_status.kReflex: "a reflex",
    lcmt_panda_status.kUserStopped: "the user stop",
    lcmt_panda_status.kAutomaticErrorRecovery: "automatic error recovery",
}


class StatusMailbox:
    """The latest ``lcmt_panda_status`` of a subscription that passes the
    checks (decodable, the arm's joint count in every per-joint array, finite
    q, v and tau_ext), as arrays; what does not is counted by why and kept
    out. A status that says the driver stopped following (``robot_mode``:
    a reflex, the user stop) or that the robot has another number of joints
    sets ``fault``: a controller must stop.

    Args:
        num_joints: the arm's joints.
        clock: seconds (monotonic) of a status's arrival.
    """

    def __init__(self, num_joints: int, clock: Callable[[], float]):
        self._num_joints = int(num_joints)
        self._clock = clock
        self.latest: tuple | None = None  # (q, v, tau_ext) of the last one taken
        self.count = 0  # statuses taken
        self.fresh = False  # one arrived since take()
        self.last_s: float | None = None
        self.refused = dict.fromkeys(("junk", "size", "nonfinite"), 0)
        self.fault: str | None = None

    def handle(self, data: bytes) -> None:
        try:
            message = lcmt_panda_status.decode(data)
        except Exception:  # another type on the channel, torn bytes
            self.refused["junk"] += 1
            return
        n = self._num_joints
        arrays = (
            message.joint_position,
            message.joint_velocity,
            message.joint_torque_external,
        )
        if message.num_joints != n or any(len(a) != n for a in arrays):
            self.refused["size"] += 1
            self.fault = self.fault or (
                f"the robot reports {message.num_joints} joints, the scenario's "
                f"arm has {n}"
            )
            return
        values = [np.asarray(a, dtype=float) for a in arrays]
        if not all(np.all(np.isfinite(v)) for v in values):
            self.refused["nonfinite"] += 1
            self.fault = self.fault or "the robot's status holds a non-finite value"
            return
        if message.robot_mode in STOPPED_ROBOT_MODES:
            self.fault = self.fault or (
                f"the driver reports {STOPPED_ROBOT_MODES[message.robot_mode]} "
                f"(robot_mode {message.robot_mode})"
            )
        self.latest = tuple(values)  # one assignment: a reader thread's safe
        self.count += 1
        self.fresh = True
        self.last_s = self._clock()


class PandaStatusSource(LeafSystem):
    """The latest checked status (a :class:`StatusMailbox`'s), set into the
    context between steps by the trial loop (:meth:`set_status`): what
    pydrake's PandaStatusReceiver outputs, for a status checked first (the
    C++ receiver aborts the process on a status of another joint count).

    .. pydrake_system::

        name: PandaStatusSource
        output_ports:
        - position_measured
        - velocity_measured
        - torque_external
    """

    def __init__(self, num_joints: int):
        super().__init__()
        n = self._num_joints = int(num_joints)
        self._state = self.DeclareDiscreteState(3 * n)  # [q, v, tau_ext]
        ticket = {self.discrete_state_ticket(self._state)}
        for index, name in enumerate(
            ("position_measured", "velocity_measured", "torque_external")
        ):
            self.DeclareVectorOutputPort(
                name,
                n,
                lambda context, output, k=index: output.SetFromVector(
                    context.get_discrete_state(self._state).get_value()[
                        k * n : (k + 1) * n
                    ]
                ),
                ticket,
            )

    def set_status(self, context: Context, mailbox: StatusMailbox) -> None:
        """The mailbox's latest status into ``context`` (outside a step)."""
        latest = mailbox.latest
        if latest is None:
            return
        mailbox.fresh = False
        context.get_mutable_discrete_state(self._state).SetFromVector(
            np.concatenate(latest)
        )
