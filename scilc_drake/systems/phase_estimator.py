"""The task's phase, estimated while a trial runs (period knowledge 'online')."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem

from scilc_drake.core.ilc import LearningGrid, OnlinePhaseEstimator


class PhaseEstimator(LeafSystem):
    """sigma(t), the task's phase, from a measured phase signal (see ilc.phase).

    .. pydrake_system::

        name: PhaseEstimator
        input_ports:
        - measurement
        output_ports:
        - phase

    A periodic discrete update every ``update_period_s`` (a sensor's rate)
    runs one step of the core's :class:`~scilc_drake.core.ilc.OnlinePhaseEstimator`
    (nearest point of the template + alpha-beta tracker) on ``measurement``;
    ``phase`` outputs the phase to play and its rate [sigma, dsigma/dt]:
    continuous, linear between updates towards the estimate's prediction,
    held at Td. The output depends on the state and time only (no direct
    feedthrough). Before a template exists (Simulation II's first trial) the
    phase runs at the nominal rate Td / T.

    Discrete state: [sigma, omega, nominal rate, time of the last update,
    played phase then, its rate].
    The estimator (its template) is an abstract parameter, set per trial by
    :meth:`start_trial`.

    Args:
        grid: the learning grid.
        dimension: the measurement's size.
        options: the core estimator's keyword arguments (update_period_s,
            alpha, window_s, measurement_std, prior_std_s, rate_min,
            rate_max; its defaults otherwise).
    """

    def __init__(self, grid: LearningGrid, dimension: int, **options):
        super().__init__()
        self._grid = grid
        self._options = options
        # checks the options now (a flat template stands in for the real one)
        checked = OnlinePhaseEstimator(grid, np.zeros(grid.num_points), **options)
        update_period_s = checked.update_period_s
        self._measurement = self.DeclareVectorInputPort("measurement", dimension)
        self._state_index = self.DeclareDiscreteState(6)
        self._estimator_index = self.DeclareAbstractParameter(
            AbstractValue.Make((None,))  # (OnlinePhaseEstimator or None,)
        )
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=update_period_s, offset_sec=update_period_s, update=self._update
        )
        self.DeclareVectorOutputPort(
            "phase",
            2,
            self._calc_phase,
            {self.time_ticket(), self.xd_ticket(), self.all_parameters_ticket()},
        )

    @property
    def update_period_s(self) -> float:
        return self._options.get(
            "update_period_s", OnlinePhaseEstimator.update_period_s
        )

    def start_trial(
        self, context: Context, nominal_period_s: float, template=None
    ) -> None:
        """Reset to phase 0 at the nominal rate Td / T, with the phase template
        (None: no template yet; the phase runs at the nominal rate)."""
        estimator = None
        if template is not None:
            estimator = OnlinePhaseEstimator(self._grid, template, **self._options)
        context.get_mutable_abstract_parameter(self._estimator_index).set_value(
            (estimator,)
        )
        rate = self._grid.desired_period_s / nominal_period_s
        context.SetDiscreteState(self._state_index, [0.0, rate, rate, 0.0, 0.0, rate])

    def _estimator(self, context: Context) -> OnlinePhaseEstimator | None:
        return context.get_abstract_parameter(self._estimator_index).get_value()[0]

    def _played(self, context: Context) -> float:
        _, _, _, updated, played, rate = context.get_discrete_state(
            self._state_index
        ).value()
        return min(
            self._grid.desired_period_s, played + rate * (context.get_time() - updated)
        )

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        sigma, omega, nominal, *_ = context.get_discrete_state(
            self._state_index
        ).value()
        played = self._played(context)
        estimator = self._estimator(context)
        Td = self._grid.desired_period_s
        if estimator is None:  # no template: the nominal rate
            sigma = min(Td, sigma + omega * self.update_period_s)
            rate = omega if played < Td else 0.0
        else:
            sigma, omega, nominal = estimator.step(
                (sigma, omega, nominal), self._measurement.Eval(context)
            )
            rate = estimator.played_rate((sigma, omega, nominal), played)
        discrete_state.set_value(
            self._state_index,
            [sigma, omega, nominal, context.get_time(), played, rate],
        )

    def _calc_phase(self, context: Context, output: BasicVector) -> None:
        rate = context.get_discrete_state(self._state_index).value()[5]
        played = self._played(context)
        if played >= self._grid.desired_period_s:
            output.SetFromVector([self._grid.desired_period_s, 0.0])
        else:
            output.SetFromVector([played, rate])


class HumanTargetEstimate(LeafSystem):
    """X + Kh^-1 F_h: where the human wants the hand, from the robot's motion and
    the measured force (the phase signal of Simulation II).

    .. pydrake_system::

        name: HumanTargetEstimate
        input_ports:
        - estimated_state
        - interaction_force
        output_ports:
        - human_target

    For the spring human of eq. (5), F_h = Kh (X_h - X), it is X_h exactly
    (with the model's Kh; with a noisy sensor, plus Kh^-1 times the noise).

    Args:
        kinematics: the arm's ArmKinematics (task position of a state).
        human_stiffness: Kh as the robot believes it (n x n).
    """

    def __init__(self, kinematics, human_stiffness: np.ndarray):
        super().__init__()
        self._kinematics = kinematics
        self._compliance = np.linalg.inv(np.atleast_2d(human_stiffness))
        n = self._compliance.shape[0]
        size = kinematics.plant.num_multibody_states()
        self._state = self.DeclareVectorInputPort("estimated_state", size)
        self._force = self.DeclareVectorInputPort("interaction_force", n)
        self.DeclareVectorOutputPort("human_target", n, self._calc_target)

    def _calc_target(self, context: Context, output: BasicVector) -> None:
        position, _, _ = self._kinematics.motion(self._state.Eval(context))
        output.SetFromVector(position + self._compliance @ self._force.Eval(context))
