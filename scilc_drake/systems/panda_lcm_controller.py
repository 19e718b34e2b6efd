"""The controller's side of the Panda's LCM contract (scilc hardware): what it
reads of the driver's status and what it sends back.

:class:`StatusMailbox` keeps the latest status that passes the checks (and
says when the driver stopped following); :class:`PandaStatusSource` puts it
into the diagram; :class:`ExternalForceEstimate` turns its
``joint_torque_external`` into the human's force F_h, filtered;
:class:`TorqueCommand` makes the torque sent (without gravity, rate-limited
and clipped), sent by
:class:`~scilc_drake.systems.panda_lcm.WallClockPandaCommandSender`. The
simulated robot's side is :mod:`scilc_drake.systems.panda_lcm_robot`.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from drake import lcmt_panda_status
from pydrake.systems.framework import Context, LeafSystem

from scilc_drake.systems.panda_lcm import human_force_from_external_torque


class ExternalForceEstimate(LeafSystem):
    """F_h on the task coordinates from the driver's ``joint_torque_external``:
    F_raw = -(J^T)^+ tau_ext
    (:func:`~scilc_drake.systems.panda_lcm.human_force_from_external_torque`),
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
