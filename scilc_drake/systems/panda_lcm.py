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

Both sides are built on this contract: the simulated robot's
(:mod:`scilc_drake.systems.panda_lcm_robot`, scilc robot-sim) and the
controller's (:mod:`scilc_drake.systems.panda_lcm_controller`, scilc hardware).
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
