"""The human partner: a spring towards the path they want, eq. (5)."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce, MultibodyPlant
from pydrake.multibody.tree import Frame
from pydrake.systems.framework import BasicVector, Context, LeafSystem, ValueProducer

from scilc_drake.core.errors import InputError
from scilc_drake.core.ilc import TimeWarp, Variation
from scilc_drake.core.trajectories import TaskPath
from scilc_drake.systems.arm import ArmKinematics
from scilc_drake.systems.warped_pace import WarpedPace


class HumanPartner(WarpedPace, LeafSystem):
    """F_h = -K_h (X - X_h,i(t)) (eq. 5), applied to the arm at its end effector.

    .. pydrake_system::

        name: HumanPartner
        input_ports:
        - estimated_state
        - trial_period
        output_ports:
        - interaction_force
        - interaction_force_rate
        - applied_spatial_force
        - desired_position

    The human's path X_h is played at trial i's pace (``speed``:
    X_h(Td t / T_i); ``truncation``: X_h(t)). ``applied_spatial_force`` goes to
    the plant's port of that name, so the human pushes the arm through the
    physics; ``interaction_force`` is what a force sensor at the end effector
    reads, and ``interaction_force_rate`` its time derivative
    -K_h (Xdot - Xdot_h,i). Vectors are in the task space of ``kinematics``
    (n = 2 or 3 coordinates); the applied force is zero off the task's axes.

    Args:
        plant: the arm's finalized plant (kinematics on a scratch context).
        end_effector: where the human holds the arm.
        stiffness: K_h (n x n), positive definite.
        desired_path: X_h as a function of task time (a path of
            :mod:`scilc_drake.core.trajectories`: ``position(t)`` and ``velocity(t)``
            vectorised, ``position_and_velocity(t, rate)`` at one time as floats).
        desired_period_s: Td.
        variation: how trial i's pace relates to Td.
        kinematics: an ArmKinematics to share with the controller (computes the
            kinematics of each state once); a private one when None.
    """

    def __init__(
        self,
        plant: MultibodyPlant,
        end_effector: Frame,
        stiffness: np.ndarray,
        desired_path: TaskPath,
        desired_period_s: float,
        variation: Variation,
        kinematics: ArmKinematics | None = None,
        warp_harmonics: int = 3,
    ):
        super().__init__()
        self._kinematics = kinematics or ArmKinematics(plant, end_effector)
        self._plant = plant
        task_space = self._kinematics.task_space
        dimension = task_space.dimension
        self._rows = task_space.rows
        self._body_index = end_effector.body().index()
        X_BE = end_effector.GetFixedPoseInBodyFrame()
        offset = self._kinematics.offset_m
        self._p_BoEo_B = (
            X_BE.translation()
            if offset is None or not np.any(offset)
            else X_BE.multiply(np.asarray(offset, float))
        )  # the point the human holds, in the body frame
        self.stiffness = np.atleast_2d(np.asarray(stiffness, dtype=float))
        if self.stiffness.shape != (dimension, dimension):
            raise InputError(
                f"human stiffness must be {dimension} x {dimension} for the "
                f"{task_space.axes} task, got {self.stiffness.shape}"
            )
        if desired_path.dimension != dimension:
            raise InputError(
                f"a {desired_path.dimension}-D desired path for a {dimension}-D task"
            )
        self._dimension = dimension
        self._stiffness_list = self.stiffness.tolist()
        self._applied = ExternallyAppliedSpatialForce()
        self._applied.body_index = self._body_index
        self._applied.p_BoBq_B = self._p_BoEo_B
        self._applied_list = [self._applied]
        self._zero_torque = np.zeros(3)
        self._force_world = np.zeros(3)
        self._desired_path = desired_path
        # X_h and its rate at one time, in floats (the per-step path)
        self._path_state = desired_path.float_evaluator()
        self._desired_period_s = desired_period_s
        self._variation = variation
        self.declare_warp(warp_harmonics)  # the trial's warp (variation 'warp')
        self._state_port = self.DeclareVectorInputPort(
            "estimated_state", plant.num_multibody_states()
        )
        self._trial_period_port = self.DeclareVectorInputPort("trial_period", 1)
        # F_h and dF_h/dt together, computed once per (time, state) for all outputs.
        interaction_tickets = {
            self.time_ticket(),
            self._state_port.ticket(),
            self._trial_period_port.ticket(),
            self.warp_ticket(),
        }
        self._interaction = self.DeclareCacheEntry(
            description="interaction force and its rate",
            value_producer=ValueProducer(
                allocate=AbstractValue.Make(np.zeros((2, dimension))).Clone,
                calc=(
                    self._calc_interaction
                    if dimension == 2
                    else self._calc_interaction_3d
                ),
            ),
            prerequisites_of_calc=interaction_tickets,
        )
        self.DeclareVectorOutputPort(
            "interaction_force",
            dimension,
            lambda context, output: output.SetFromVector(
                self._interaction.Eval(context)[0]
            ),
            {self._interaction.ticket()},
        )
        self.DeclareVectorOutputPort(
            "interaction_force_rate",
            dimension,
            lambda context, output: output.SetFromVector(
                self._interaction.Eval(context)[1]
            ),
            {self._interaction.ticket()},
        )
        self.DeclareAbstractOutputPort(
            "applied_spatial_force",
            lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            self._calc_spatial_force,
            {self._interaction.ticket()},
        )
        self.DeclareVectorOutputPort(
            "desired_position",
            dimension,
            self._calc_desired_position,
            {
                self.time_ticket(),
                self._trial_period_port.ticket(),
                self.warp_ticket(),
            },
        )

    def desired_at(
        self, time_s, period_s: float, warp: TimeWarp | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """X_h,i and its time derivative at trial time(s) ``time_s`` of a trial of T_i.

        Vectorised: (k,) times give (k, n) arrays (used to evaluate logged trials).
        ``warp``: the trial's warp (variation 'warp').
        """
        task_time = self._variation.task_time(
            time_s, period_s, self._desired_period_s, warp
        )
        rate = self._variation.task_rate(period_s, self._desired_period_s, time_s, warp)
        if np.ndim(rate) == 1:
            rate = np.asarray(rate)[:, None]
        return (
            self._desired_path.position(task_time),
            rate * self._desired_path.velocity(task_time),
        )

    def interaction_force_at(
        self, time_s, period_s: float, positions, warp: TimeWarp | None = None
    ) -> np.ndarray:
        """F_h (eq. 5) at logged times (k,) and end-effector positions (k, n).

        The same expression the ``interaction_force`` port computes, vectorised: a
        run computes the force of a logged trial from its logged state rather
        than logging the port (a logger evaluates it once more per step).
        """
        desired_position, _ = self.desired_at(time_s, period_s, warp)
        return (desired_position - np.asarray(positions)) @ self.stiffness.T

    def desired(self, context: Context) -> tuple[np.ndarray, np.ndarray]:
        """X_h,i(t) and its time derivative at the context's time."""
        period_s = self._trial_period_port.Eval(context)[0]
        return self.desired_at(
            context.get_time(), period_s, self.warp(context, period_s)
        )

    def _calc_interaction_3d(self, context: Context, value: AbstractValue) -> None:
        # A 3-D task, at every integrator stage: 3-vector arithmetic in plain
        # floats (a third of the time NumPy takes on 3-vectors).
        position, _, velocity = self._kinematics.motion(self._state_port.Eval(context))
        (x, y, z), (vx, vy, vz) = position.tolist(), velocity.tolist()
        period_s = self._trial_period_port.Eval(context)[0]
        Td = self._desired_period_s
        time_s, warp = context.get_time(), self.warp(context, period_s)
        x_h, y_h, z_h, vx_h, vy_h, vz_h = self._path_state(
            self._variation.task_time(time_s, period_s, Td, warp),
            self._variation.task_rate(period_s, Td, time_s, warp),
        )  # X_h,i and dX_h,i/dt
        dx, dy, dz = x_h - x, y_h - y, z_h - z
        dvx, dvy, dvz = vx_h - vx, vy_h - vy, vz_h - vz
        (k00, k01, k02), (k10, k11, k12), (k20, k21, k22) = self._stiffness_list
        # eq. (5): F_h = -K_h (X - X_h,i); its rate -K_h (Xdot - Xdot_h,i)
        value.set_value(
            np.array(
                [
                    [
                        k00 * dx + k01 * dy + k02 * dz,
                        k10 * dx + k11 * dy + k12 * dz,
                        k20 * dx + k21 * dy + k22 * dz,
                    ],
                    [
                        k00 * dvx + k01 * dvy + k02 * dvz,
                        k10 * dvx + k11 * dvy + k12 * dvz,
                        k20 * dvx + k21 * dvy + k22 * dvz,
                    ],
                ]
            )
        )

    def _calc_interaction(self, context: Context, value: AbstractValue) -> None:
        # A 2-D task, at every integrator stage: 2-vector arithmetic in plain floats.
        position, _, velocity = self._kinematics.motion(self._state_port.Eval(context))
        (x, y), (vx, vy) = position.tolist(), velocity.tolist()
        period_s = self._trial_period_port.Eval(context)[0]
        Td = self._desired_period_s
        time_s, warp = context.get_time(), self.warp(context, period_s)
        x_h, y_h, vx_h, vy_h = self._desired_path.position_and_velocity(
            self._variation.task_time(time_s, period_s, Td, warp),
            self._variation.task_rate(period_s, Td, time_s, warp),
        )  # X_h,i and dX_h,i/dt
        dx, dy, dvx, dvy = x_h - x, y_h - y, vx_h - vx, vy_h - vy
        (k00, k01), (k10, k11) = self._stiffness_list
        # eq. (5): F_h = -K_h (X - X_h,i); its rate -K_h (Xdot - Xdot_h,i)
        value.set_value(
            np.array(
                [
                    [k00 * dx + k01 * dy, k10 * dx + k11 * dy],
                    [k00 * dvx + k01 * dvy, k10 * dvx + k11 * dvy],
                ]
            )
        )

    def _calc_spatial_force(self, context: Context, output: AbstractValue) -> None:
        # One ExternallyAppliedSpatialForce, reused: only its force changes.
        self._force_world[self._rows] = self._interaction.Eval(context)[
            0
        ]  # e.g. [X, 0, Y]
        self._applied.F_Bq_W = SpatialForce(tau=self._zero_torque, f=self._force_world)
        output.set_value(self._applied_list)

    def _calc_desired_position(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self.desired(context)[0])
