"""The learning impedance controller: one Diagram for Simulation II and the robot.

The learner plays X_r into the impedance controller (eq. 6/7); the measured
force, filtered to F' = F_h / (Kv s + Kp) (eq. 12), is what it learns from;
a learner with a phase signal gets the human's target estimate X + Kh^-1 F_h,
and, under online period knowledge, the phase estimated from it. Simulation
II wires it to the simulated arm and human, ``scilc hardware`` to the
robot's status and its torque command: the same diagram, the same numbers.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
from pydrake.systems.framework import (
    Context,
    Diagram,
    DiagramBuilder,
    OutputPort,
)
from pydrake.systems.primitives import LinearSystem
from scipy.linalg import expm

from scilc_drake.core.errors import InputError
from scilc_drake.core.ilc import LearningGrid
from scilc_drake.systems.arm import ArmKinematics
from scilc_drake.systems.impedance import ImpedanceController
from scilc_drake.systems.learner import IterativeLearner
from scilc_drake.systems.phase_estimator import HumanTargetEstimate, PhaseEstimator

__all__ = [
    "LearningImpedanceController",
    "PhaseEstimatorFactory",
    "impedance_force_filter",
]


class PhaseEstimatorFactory(Protocol):
    """What adds the system that feeds a learner's ``phase`` input (a period
    knowledge strategy: None when it estimates nothing)."""

    def add_estimator(
        self, builder: DiagramBuilder, grid: LearningGrid, phase_signal: OutputPort
    ) -> PhaseEstimator | None: ...


def impedance_force_filter(
    stiffness: np.ndarray, damping: np.ndarray, period_s: float = 0.0
) -> LinearSystem:
    """F' from F_h by eq. (12), Kv dF'/dt + Kp F' = F_h.

    Continuous for ``period_s`` 0: dF'/dt = -Kv^-1 Kp F' + Kv^-1 F_h;
    otherwise the same held over each period (zero-order hold, exact), a
    discrete system of that period.

    Args:
        stiffness: Kp (n x n).
        damping: Kv (n x n).
        period_s: 0 (continuous) or the discrete period (s).
    """
    stiffness = np.atleast_2d(stiffness)
    n = stiffness.shape[0]
    damping_inverse = np.linalg.inv(damping)
    A, B = -damping_inverse @ stiffness, damping_inverse
    if period_s == 0:
        return LinearSystem(A=A, B=B, C=np.eye(n), D=np.zeros((n, n)))
    if not period_s > 0:
        raise InputError(f"the force filter's period must be >= 0, got {period_s}")
    block = np.zeros((2 * n, 2 * n))
    block[:n, :n], block[:n, n:] = A * period_s, B * period_s
    exponential = expm(block)
    return LinearSystem(
        exponential[:n, :n], exponential[:n, n:], np.eye(n), np.zeros((n, n)), period_s
    )


class LearningImpedanceController(Diagram):
    """The learner, the impedance controller and the force filter, wired once.

    .. pydrake_system::

        name: LearningImpedanceController
        input_ports:
        - estimated_state
        - interaction_force
        - interaction_force_rate
        output_ports:
        - generalized_force
        - reference
        - filtered_force
        - trial_period
        - phase (optional)

    Inside: ``learner`` (an IterativeLearner) feeds its
    ``signal_with_derivatives`` [X_r; dX_r/dt; d2X_r/dt2] to
    ``impedance_controller``'s ``reference`` (exported as ``reference``);
    ``interaction_force`` F_h goes to the controller and to ``force_filter``
    (eq. 12), whose output F' (exported as ``filtered_force``) is the
    learner's ``learning_signal``; ``interaction_force_rate`` dF_h/dt and
    ``estimated_state`` [q; v] go to the controller, whose
    ``generalized_force`` (joint torques, eq. 6/7) is exported.
    ``trial_period`` is the learner's (T_i, for a simulated human that plays
    the task at the trial's pace).

    A learner with a ``phase_signal`` input (method phase, period knowledge
    online) gets ``human_target_estimate``'s X + Kh^-1 F_h, from
    ``estimated_state`` and ``interaction_force``; a learner with a ``phase``
    input gets the phase that ``phase_estimator`` (added by ``knowledge``)
    estimates from it, exported as ``phase`` [sigma, dsigma/dt].

    Everything that changes lives in the Context: what the learner learned,
    the filter's state, the controller's nominal posture. Reach the parts
    through the accessors (GetSubsystemByName) and their contexts through
    ``GetMyMutableContextFromRoot`` or this diagram's
    ``GetMutableSubsystemContext``.

    Args:
        learner: the IterativeLearner (its signal is the task-space reference).
        controller: the ImpedanceController; its Kp and Kv are the filter's.
        kinematics: the arm's kinematics, for the human's target estimate.
        force_filter_period_s: 0: a continuous force filter (a simulation);
            the loop's period for one held over each tick (a robot's driver).
        knowledge: adds the learner's phase estimator (a period knowledge
            strategy); needed for a learner with a ``phase`` input.
        human_stiffness: Kh as the robot believes it (n x n); needed for a
            learner with a ``phase_signal`` input.
    """

    def __init__(
        self,
        learner: IterativeLearner,
        controller: ImpedanceController,
        kinematics: ArmKinematics,
        force_filter_period_s: float = 0.0,
        knowledge: PhaseEstimatorFactory | None = None,
        human_stiffness: np.ndarray | None = None,
    ):
        super().__init__()
        builder = DiagramBuilder()
        builder.AddNamedSystem("learner", learner)
        builder.AddNamedSystem("impedance_controller", controller)
        force_filter = builder.AddNamedSystem(
            "force_filter",
            impedance_force_filter(
                controller.stiffness, controller.damping, force_filter_period_s
            ),
        )
        self._force_filter_period_s = float(force_filter_period_s)
        builder.ExportInput(
            controller.GetInputPort("estimated_state"), "estimated_state"
        )
        builder.ExportInput(
            controller.GetInputPort("interaction_force"), "interaction_force"
        )
        builder.ExportInput(
            controller.GetInputPort("interaction_force_rate"),
            "interaction_force_rate",
        )
        builder.Connect(
            learner.GetOutputPort("signal_with_derivatives"),
            controller.GetInputPort("reference"),
        )
        builder.ConnectInput("interaction_force", force_filter.get_input_port())
        builder.Connect(
            force_filter.get_output_port(), learner.GetInputPort("learning_signal")
        )
        builder.ExportOutput(
            controller.GetOutputPort("generalized_force"), "generalized_force"
        )
        builder.ExportOutput(
            learner.GetOutputPort("signal_with_derivatives"), "reference"
        )
        builder.ExportOutput(force_filter.get_output_port(), "filtered_force")
        builder.ExportOutput(learner.GetOutputPort("trial_period"), "trial_period")
        self._has_phase_estimator = False
        if learner.HasInputPort("phase_signal"):
            self._has_phase_estimator = self._add_phase_signal(
                builder, learner, kinematics, knowledge, human_stiffness
            )
        builder.BuildInto(self)

    @staticmethod
    def _add_phase_signal(builder, learner, kinematics, knowledge, human_stiffness):
        """The human's target estimate into the learner's ``phase_signal``, and
        through ``knowledge``'s estimator (if any) into its ``phase``."""
        if human_stiffness is None:
            raise InputError(
                "a learner with a phase signal needs human_stiffness (Kh) for "
                "the human's target estimate"
            )
        target = builder.AddNamedSystem(
            "human_target_estimate", HumanTargetEstimate(kinematics, human_stiffness)
        )
        builder.ConnectInput("estimated_state", target.GetInputPort("estimated_state"))
        builder.ConnectInput(
            "interaction_force", target.GetInputPort("interaction_force")
        )
        phase_signal = target.GetOutputPort("human_target")
        builder.Connect(phase_signal, learner.GetInputPort("phase_signal"))
        estimator = (
            None
            if knowledge is None
            else knowledge.add_estimator(builder, learner.ilc.grid, phase_signal)
        )
        if estimator is None:
            if learner.HasInputPort("phase"):
                raise InputError(
                    "a learner with a phase input needs a period knowledge that "
                    "adds its phase estimator (online)"
                )
            return False
        builder.Connect(estimator.GetOutputPort("phase"), learner.GetInputPort("phase"))
        builder.ExportOutput(estimator.GetOutputPort("phase"), "phase")
        return True

    # ---- the parts ---------------------------------------------------------------
    def learner(self) -> IterativeLearner:
        """The IterativeLearner (what it learned is in its context)."""
        return self.GetSubsystemByName("learner")

    def impedance_controller(self) -> ImpedanceController:
        """The ImpedanceController."""
        return self.GetSubsystemByName("impedance_controller")

    def force_filter(self) -> LinearSystem:
        """The force filter of eq. (12)."""
        return self.GetSubsystemByName("force_filter")

    def phase_estimator(self) -> PhaseEstimator | None:
        """The online phase estimator (the trial loop starts it), or None."""
        if not self._has_phase_estimator:
            return None
        return self.GetSubsystemByName("phase_estimator")

    # ---- between trials --------------------------------------------------------
    def set_nominal_posture(self, context: Context, positions: np.ndarray) -> None:
        """q_0 of the controller's null-space posture term, in this diagram's
        ``context``."""
        controller = self.impedance_controller()
        controller.set_nominal_posture(
            self.GetMutableSubsystemContext(controller, context), positions
        )

    def reset_force_filter(self, context: Context) -> None:
        """F' = 0, as at the start of a trial, in this diagram's ``context``."""
        force_filter = self.force_filter()
        filter_context = self.GetMutableSubsystemContext(force_filter, context)
        zeros = np.zeros(force_filter.get_output_port().size())
        if self._force_filter_period_s > 0:
            filter_context.SetDiscreteState(zeros)
        else:
            filter_context.SetContinuousState(zeros)
