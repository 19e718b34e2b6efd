"""The impedance controller of eq. (6), realising the impedance model (7)."""

from __future__ import annotations

import math

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Frame, MultibodyForces
from pydrake.systems.framework import BasicVector, Context, LeafSystem

from scilc_drake.arm import ArmKinematics


class ImpedanceController(LeafSystem):
    """Joint torques that make the arm obey Kv de/dt + Kp e = F_h (eq. 7), e = X - X_r.

    .. pydrake_system::

        name: ImpedanceController
        input_ports:
        - estimated_state
        - reference
        - interaction_force
        - interaction_force_rate
        output_ports:
        - actuation

    **How (7) is realised.** Eq. (6) as printed,
    F = He e'' - Kv e' - Kp e + Ce e' + Ge, needs the acceleration e'' that the
    torque it computes will cause: put into (4) it cancels to the *constraint*
    Kv e' + Kp e = F_h, not to a torque. A first-order model on a second-order
    arm fixes e', so it fixes e'' = Kv^-1 (dF_h/dt - Kp e'). This controller
    commands that acceleration plus a term that pulls the state onto the
    constraint: with z = Kv e' + Kp e - F_h,

        e''_cmd = Kv^-1 (dF_h/dt - Kp e' - Lambda z)     =>   dz/dt = -Lambda z,

    so (7) holds exactly once z = 0 and z decays otherwise (at the start of a
    trial the arm is at rest while (7) asks for e' = Kv^-1 F_h). Lambda(t) starts
    at ``constraint_rate`` and fades to ``holding_rate`` with time constant
    ``settle_time_s``: a high rate is needed only while z is far from 0, and a
    rate held high makes the closed loop stiff for the whole trial (an explicit
    integrator's step is then bounded near 2.5 / Lambda).
    The task-space command X''_cmd = X_r'' + e''_cmd becomes joint torques through
    the plant's own model (computed torque, the joint-space form of eq. 6):

        u = M(q) J^-1 (X''_cmd - Jdot v) + C(q, v) v - tau_g(q) - J^T F_h,

    where M vdot + C v - tau_g is the plant's inverse dynamics with its force
    elements (gravity, and any spring a user's URDF adds) as applied forces.

    ``reference`` is [X_r; dX_r/dt; d2X_r/dt2] (6), the layout of the learner's
    ``signal_with_derivatives`` and of a TrajectorySource with
    output_derivative_order=2. ``interaction_force_rate`` is dF_h/dt: on a
    robot, a filtered derivative of the force sensor; here the human system's
    exact rate. The arm must have 2 DOF (the task plane is 2-D, J is square).

    Args:
        plant: the arm's finalized plant (used through a scratch context only).
        end_effector: the frame where the human holds the arm.
        stiffness: Kp (2 x 2), positive definite.
        damping: Kv (2 x 2), positive definite.
        constraint_rate: Lambda at t = 0 (1/s), how fast z decays at a trial start.
        holding_rate: Lambda long after t = 0 (1/s); ``constraint_rate`` if None
            (a constant rate).
        settle_time_s: the time constant of the fade between the two.
        kinematics: an ArmKinematics to share with the human system; a private
            one when None.
    """

    def __init__(
        self,
        plant: MultibodyPlant,
        end_effector: Frame,
        stiffness: np.ndarray,
        damping: np.ndarray,
        constraint_rate: float = 100.0,
        kinematics: ArmKinematics | None = None,
        holding_rate: float | None = None,
        settle_time_s: float = 0.1,
    ):
        super().__init__()
        self._kinematics = kinematics or ArmKinematics(plant, end_effector)
        self._plant = plant
        self._force_elements = MultibodyForces(plant)  # scratch, refilled per call
        actuation_matrix = plant.MakeActuationMatrix()  # generalized force = B u
        if actuation_matrix.shape[0] != actuation_matrix.shape[1]:
            raise ValueError("the impedance controller needs a fully actuated arm")
        if plant.num_velocities() != 2:
            raise ValueError(
                "the impedance controller works in the 2-D task plane and needs a "
                f"2-DOF arm; this plant has {plant.num_velocities()} velocities"
            )
        # u = B^-1 tau; skipped when B = I (one actuator per joint, in order).
        self._actuation_matrix_inverse = (
            None
            if np.array_equal(actuation_matrix, np.eye(2))
            else np.linalg.inv(actuation_matrix)
        )
        self.stiffness = np.atleast_2d(np.asarray(stiffness, dtype=float))
        self.damping = np.atleast_2d(np.asarray(damping, dtype=float))
        damping_inverse = np.linalg.inv(self.damping)
        # Kv^-1 and Kv^-1 Kp as nested lists: the per-stage arithmetic is in floats
        self._damping_inverse_list = damping_inverse.tolist()
        self._damping_inverse_stiffness_list = (
            damping_inverse @ self.stiffness
        ).tolist()
        if constraint_rate <= 0:
            raise ValueError(f"constraint rate must be positive, got {constraint_rate}")
        self.constraint_rate = float(constraint_rate)
        self.holding_rate = float(
            constraint_rate if holding_rate is None else holding_rate
        )
        if not 0 < self.holding_rate <= self.constraint_rate:
            raise ValueError("holding_rate must be in (0, constraint_rate]")
        if settle_time_s <= 0:
            raise ValueError(f"settle_time_s must be positive, got {settle_time_s}")
        self.settle_time_s = float(settle_time_s)
        state_size = plant.num_multibody_states()
        self._state_port = self.DeclareVectorInputPort("estimated_state", state_size)
        # [X_r; dX_r/dt; d2X_r/dt2], as a TrajectorySource with
        # output_derivative_order=2 (or the learner's signal_with_derivatives) gives
        self._reference_port = self.DeclareVectorInputPort("reference", 6)
        self._force_port = self.DeclareVectorInputPort("interaction_force", 2)
        self._force_rate_port = self.DeclareVectorInputPort("interaction_force_rate", 2)
        self.DeclareVectorOutputPort(
            "actuation", plant.num_actuators(), self._calc_actuation
        )

    def rate_at(self, time_s: float) -> float:
        """Lambda(t) = holding + (constraint - holding) exp(-t / settle_time)."""
        if self.holding_rate == self.constraint_rate:
            return self.constraint_rate
        fade = math.exp(-time_s / self.settle_time_s)
        return self.holding_rate + (self.constraint_rate - self.holding_rate) * fade

    def _calc_actuation(self, context: Context, output: BasicVector) -> None:
        # Runs at every integrator stage. The task-space arithmetic is on
        # 2-vectors, in plain floats: a NumPy call on a 2-vector costs about a
        # microsecond, a float operation a few tens of nanoseconds.
        plant, kinematics = self._plant, self._kinematics
        position, J, velocity = kinematics.motion(self._state_port.Eval(context))
        plant_context = kinematics.scratch_context  # now at this state
        x_r, y_r, vx_r, vy_r, ax_r, ay_r = self._reference_port.Eval(context).tolist()
        fx, fy = self._force_port.Eval(context).tolist()
        dfx, dfy = self._force_rate_port.Eval(context).tolist()
        (x, y), (vx, vy) = position.tolist(), velocity.tolist()
        ex, ey, dex, dey = x - x_r, y - y_r, vx - vx_r, vy - vy_r  # e, e'
        rate = self.rate_at(context.get_time())
        # e''_cmd = Kv^-1 (dF_h/dt - Kp e' - Lambda z), z = Kv e' + Kp e - F_h, as
        # Kv^-1 (dF_h/dt + Lambda F_h) - Kv^-1 Kp (e' + Lambda e) - Lambda e'.
        (a00, a01), (a10, a11) = self._damping_inverse_list
        (b00, b01), (b10, b11) = self._damping_inverse_stiffness_list
        px, py = dfx + rate * fx, dfy + rate * fy
        qx, qy = dex + rate * ex, dey + rate * ey
        bias_x, bias_y = kinematics.bias_acceleration(plant_context).tolist()  # Jdot v
        task_acceleration = (  # X''_cmd - Jdot v = X_r'' + e''_cmd - Jdot v
            ax_r + a00 * px + a01 * py - b00 * qx - b01 * qy - rate * dex - bias_x,
            ay_r + a10 * px + a11 * py - b10 * qx - b11 * qy - rate * dey - bias_y,
        )
        # M(q) vdot + C(q, v) v - tau_g(q) in one call: inverse dynamics with the
        # plant's force elements (gravity) as the applied forces; minus J^T F_h.
        plant.CalcForceElementsContribution(plant_context, self._force_elements)
        J_rows = J.tolist()
        torque = plant.CalcInverseDynamics(
            plant_context, solve_2x2(J_rows, task_acceleration), self._force_elements
        )
        (j00, j01), (j10, j11) = J_rows
        torque[0] -= j00 * fx + j10 * fy
        torque[1] -= j01 * fx + j11 * fy
        if self._actuation_matrix_inverse is not None:
            torque = self._actuation_matrix_inverse @ torque
        output.SetFromVector(torque)


def solve_2x2(A, b) -> np.ndarray:
    """x with A x = b for a 2 x 2 A (rows of floats), by Cramer's rule.

    np.linalg.solve costs ~6 us on a 2 x 2; this, on floats, well under one.

    Raises:
        ValueError: A is singular (the arm is at a kinematic singularity).
    """
    (a00, a01), (a10, a11) = A
    b0, b1 = b
    determinant = a00 * a11 - a01 * a10
    if determinant == 0.0:
        raise ValueError("the arm is at a singular configuration (det J = 0)")
    return np.array(
        [(a11 * b0 - a01 * b1) / determinant, (a00 * b1 - a10 * b0) / determinant]
    )
