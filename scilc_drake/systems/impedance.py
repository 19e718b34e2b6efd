"""The impedance controller of eq. (6), realising the impedance model (7).

For any serial arm (N joints) and task space (n = 2 or 3 coordinates): the
2-DOF arm in a 2-D task (the paper's) runs a float-arithmetic fast path, any
other combination the general NumPy path; both compute the same law.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Frame, MultibodyForces
from pydrake.systems.framework import BasicVector, Context, LeafSystem
from scipy.linalg import lapack

from scilc_drake.core.errors import InputError
from scilc_drake.systems.arm import ArmKinematics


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
        - generalized_force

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

        u = M(q) vdot_cmd + C(q, v) v - tau_g(q) + D v - J^T F_h,
        J vdot_cmd = X''_cmd - Jdot v,

    where M vdot + C v - tau_g is the plant's inverse dynamics with its force
    elements as applied forces: gravity, any spring a user's URDF adds and
    its joint damping D v (``<dynamics damping>``; Drake counts it among them). ``generalized_force`` goes to the plant's
    ``applied_generalized_force`` input: no actuators are needed.

    **Redundancy (N > n).** vdot_cmd = J# (X''_cmd - Jdot v) + (I - J# J) a_0
    with the dynamically consistent inverse J# = M^-1 J^T (J M^-1 J^T)^-1
    (Khatib 1987): the task acceleration is exact, and the null-space part
    a_0 = -k_p (q - q_0) - k_d v pulls the posture towards q_0 (the
    ``nominal_posture``, set in the context) without disturbing the task;
    the torque it adds is N^T M a_0 with N = I - J# J. Without it the
    null-space joints drift.

    **Singularities.** At a singular configuration (J M^-1 J^T, or a square J,
    not invertible) the controller raises :class:`SingularConfigurationError`
    and the trial loop stops the run, naming the iteration. Near one, J# and
    the torques grow without bound: Simulation II also stops a run whose
    logged states come closer than its scenario's ``controller.singular_value_min`` (the
    smallest singular value of J, m/rad) to one, naming the iteration and the
    time: a check of the logged trial, not of every integrator stage, where an
    SVD would cost more than the rest of the controller.

    ``reference`` is [X_r; dX_r/dt; d2X_r/dt2] (6), the layout of the learner's
    ``signal_with_derivatives`` and of a TrajectorySource with
    output_derivative_order=2. ``interaction_force_rate`` is dF_h/dt: on a
    robot, a filtered derivative of the force sensor; here the human system's
    exact rate. The arm needs at least as many joints as task coordinates.

    Args:
        plant: the arm's finalized plant (used through a scratch context only).
        end_effector: the frame where the human holds the arm.
        stiffness: Kp (n x n), positive definite.
        damping: Kv (n x n), positive definite.
        constraint_rate: Lambda at t = 0 (1/s), how fast z decays at a trial start.
        holding_rate: Lambda long after t = 0 (1/s); ``constraint_rate`` if None
            (a constant rate).
        settle_time_s: the time constant of the fade between the two.
        kinematics: an ArmKinematics to share with the human system (its task
            space sets n); a private one (the paper's x-z plane) when None.
        posture_stiffness: k_p of the null-space posture term (1/s^2).
        posture_damping: k_d of the null-space posture term (1/s).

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
        posture_stiffness: float = 25.0,
        posture_damping: float = 10.0,
    ):
        super().__init__()
        self._kinematics = kinematics or ArmKinematics(plant, end_effector)
        self._plant = plant
        self._force_elements = MultibodyForces(plant)  # scratch, refilled per call
        num_joints = plant.num_velocities()
        dimension = self._kinematics.task_space.dimension
        self.stiffness = np.atleast_2d(np.asarray(stiffness, dtype=float))
        self.damping = np.atleast_2d(np.asarray(damping, dtype=float))
        for label, matrix in (("stiffness", self.stiffness), ("damping", self.damping)):
            if matrix.shape != (dimension, dimension):
                raise InputError(
                    f"impedance {label} must be {dimension} x {dimension} for the "
                    f"{self._kinematics.task_space.axes} task, got {matrix.shape}"
                )
            if not np.all(np.linalg.eigvalsh(0.5 * (matrix + matrix.T)) > 0):
                raise InputError(f"impedance {label} must be positive definite")
        if num_joints < dimension:
            raise InputError(
                f"the arm has {num_joints} task joints, fewer than the task's "
                f"{dimension} coordinates ({self._kinematics.task_space.axes})"
            )
        if plant.num_positions() != num_joints:
            raise InputError("the impedance controller needs q and v of equal size")
        self._dimension = dimension
        self._num_joints = num_joints
        # The paper's case: 2 joints, a 2-D task: J square, arithmetic in floats.
        self._fast = num_joints == 2 and dimension == 2
        damping_inverse = np.linalg.inv(self.damping)
        self._damping_inverse_stiffness = damping_inverse @ self.stiffness
        # Kv^-1 and Kv^-1 Kp as nested lists: the per-stage arithmetic is in floats
        self._damping_inverse_list = damping_inverse.tolist()
        self._damping_inverse_stiffness_list = self._damping_inverse_stiffness.tolist()
        # the general path's [Kv^-1, -Kv^-1 Kp] and its scratch right-hand side
        self._command_gain = np.hstack(
            [damping_inverse, -self._damping_inverse_stiffness]
        )
        if constraint_rate <= 0:
            raise InputError(f"constraint rate must be positive, got {constraint_rate}")
        self.constraint_rate = float(constraint_rate)
        self.holding_rate = float(
            constraint_rate if holding_rate is None else holding_rate
        )
        if not 0 < self.holding_rate <= self.constraint_rate:
            raise InputError("holding_rate must be in (0, constraint_rate]")
        if settle_time_s <= 0:
            raise InputError(f"settle_time_s must be positive, got {settle_time_s}")
        self.settle_time_s = float(settle_time_s)
        for label, value in (("posture_stiffness", posture_stiffness),
                             ("posture_damping", posture_damping)):  # fmt: skip
            if not np.isfinite(value) or value < 0:
                raise InputError(f"{label} must be >= 0, got {value}")
        self.posture_stiffness = float(posture_stiffness)
        self.posture_damping = float(posture_damping)
        # q_0 of the null-space posture term: a numeric parameter (set per run)
        self._posture_index = self.DeclareNumericParameter(
            BasicVector(np.zeros(plant.num_positions()))
        )
        state_size = plant.num_multibody_states()
        self._state_port = self.DeclareVectorInputPort("estimated_state", state_size)
        # [X_r; dX_r/dt; d2X_r/dt2], as a TrajectorySource with
        # output_derivative_order=2 (or the learner's signal_with_derivatives) gives
        self._reference_port = self.DeclareVectorInputPort("reference", 3 * dimension)
        self._force_port = self.DeclareVectorInputPort("interaction_force", dimension)
        self._force_rate_port = self.DeclareVectorInputPort(
            "interaction_force_rate", dimension
        )
        self.DeclareVectorOutputPort(
            "generalized_force",
            num_joints,
            self._calc_fast if self._fast else self._calc_general,
        )

    def set_nominal_posture(self, context: Context, positions) -> None:
        """q_0 of the null-space posture term (redundant arms), in ``context``."""
        positions = np.asarray(positions, dtype=float)
        if positions.shape != (self._plant.num_positions(),) or not np.all(
            np.isfinite(positions)
        ):
            raise InputError(
                f"nominal posture must be {self._plant.num_positions()} finite values"
            )
        context.get_mutable_numeric_parameter(self._posture_index).SetFromVector(
            positions
        )

    def rate_at(self, time_s: float) -> float:
        """Lambda(t) = holding + (constraint - holding) exp(-t / settle_time)."""
        if self.holding_rate == self.constraint_rate:
            return self.constraint_rate
        fade = math.exp(-time_s / self.settle_time_s)
        return self.holding_rate + (self.constraint_rate - self.holding_rate) * fade

    def _calc_fast(self, context: Context, output: BasicVector) -> None:
        # The paper's 2-DOF arm in a 2-D task, at every integrator stage. The
        # task-space arithmetic is on 2-vectors, in plain floats: a NumPy call on a 2-vector costs about a
        # microsecond, a float operation a few tens of nanoseconds.
        plant, kinematics = self._plant, self._kinematics
        state = self._state_port.Eval(context)
        position, J, velocity = kinematics.motion(state)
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
        try:
            accelerations = solve_2x2(J_rows, task_acceleration)
        except ValueError:  # det J = 0: the documented error, as the general path's
            raise SingularConfigurationError(
                f"the arm is at a singular configuration at t = "
                f"{context.get_time():.4g} s (det J = 0)"
            ) from None
        torque = plant.CalcInverseDynamics(
            plant_context, accelerations, self._force_elements
        )
        (j00, j01), (j10, j11) = J_rows
        torque[0] -= j00 * fx + j10 * fy
        torque[1] -= j01 * fx + j11 * fy
        output.SetFromVector(torque)

    def _calc_general(self, context: Context, output: BasicVector) -> None:
        # Any arm, any task dimension, at every integrator stage. Few NumPy calls
        # (each costs about a microsecond on small arrays): a 3-D task's
        # arithmetic in floats, the solves straight through LAPACK.
        plant, kinematics, n = self._plant, self._kinematics, self._dimension
        state = self._state_port.Eval(context)
        position, J, velocity = kinematics.motion(state)
        plant_context = kinematics.scratch_context  # now at this state
        reference = self._reference_port.Eval(context)
        force = self._force_port.Eval(context)
        rate = self.rate_at(context.get_time())
        bias = kinematics.bias_acceleration(plant_context)  # Jdot v
        if n == 3:
            task_acceleration = np.array(
                _task_acceleration_3d(
                    position.tolist(),
                    velocity.tolist(),
                    reference.tolist(),
                    force.tolist(),
                    self._force_rate_port.Eval(context).tolist(),
                    bias.tolist(),
                    rate,
                    self._damping_inverse_list,
                    self._damping_inverse_stiffness_list,
                )
            )
        else:
            error_rate = velocity - reference[n : 2 * n]  # e'
            # e''_cmd = Kv^-1 (dF_h/dt - Kp e' - Lambda z), z = Kv e' + Kp e - F_h,
            # as [Kv^-1, -Kv^-1 Kp] [dF_h/dt + Lambda F_h; e' + Lambda e] - Lambda e'
            stacked = np.concatenate(
                [
                    self._force_rate_port.Eval(context) + rate * force,
                    error_rate + rate * (position - reference[:n]),
                ]
            )
            task_acceleration = (
                reference[2 * n :]
                + self._command_gain @ stacked
                - rate * error_rate
                - bias
            )  # X''_cmd - Jdot v
        # LAPACK directly: dgesv, dposv cost ~1 us where np.linalg.solve costs ~5
        if self._num_joints == n:
            *_, accelerations, info = lapack.dgesv(J, task_acceleration)
        else:  # the dynamically consistent inverse, and the null-space posture
            num_positions = self._num_joints
            posture = context.get_numeric_parameter(self._posture_index).get_value()
            posture_acceleration = (
                -self.posture_stiffness * (state[:num_positions] - posture)
                - self.posture_damping * state[num_positions:]
            )  # a_0
            # vdot = a_0 + M^-1 J^T (J M^-1 J^T)^-1 (X''_cmd - Jdot v - J a_0)
            _, mass_inverse_JT, info = lapack.dposv(
                plant.CalcMassMatrix(plant_context), J.T
            )
            if info == 0:
                _, task_part, info = lapack.dposv(
                    J @ mass_inverse_JT, task_acceleration - J @ posture_acceleration
                )
                accelerations = posture_acceleration + mass_inverse_JT @ task_part
        if info != 0:
            raise SingularConfigurationError(
                f"the arm is at a singular configuration at t = "
                f"{context.get_time():.4g} s (J M^-1 J^T cannot be inverted)"
            )
        plant.CalcForceElementsContribution(plant_context, self._force_elements)
        torque = plant.CalcInverseDynamics(
            plant_context, accelerations, self._force_elements
        )
        torque -= J.T @ force
        output.SetFromVector(torque)


def _task_acceleration_3d(
    position, velocity, reference, force, force_rate, bias, rate, Kv_inv, Kv_inv_Kp
) -> list[float]:
    """X''_cmd - Jdot v for a 3-D task, in floats (the general path's arithmetic).

    e''_cmd = Kv^-1 (dF_h/dt + Lambda F_h) - Kv^-1 Kp (e' + Lambda e) - Lambda e'.
    """
    x, y, z = position
    vx, vy, vz = velocity
    x_r, y_r, z_r, vx_r, vy_r, vz_r, ax_r, ay_r, az_r = reference
    fx, fy, fz = force
    dfx, dfy, dfz = force_rate
    dex, dey, dez = vx - vx_r, vy - vy_r, vz - vz_r  # e'
    px, py, pz = dfx + rate * fx, dfy + rate * fy, dfz + rate * fz
    qx = dex + rate * (x - x_r)
    qy = dey + rate * (y - y_r)
    qz = dez + rate * (z - z_r)
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = Kv_inv
    (b00, b01, b02), (b10, b11, b12), (b20, b21, b22) = Kv_inv_Kp
    bx, by, bz = bias
    return [
        ax_r + a00 * px + a01 * py + a02 * pz - b00 * qx - b01 * qy - b02 * qz
        - rate * dex - bx,
        ay_r + a10 * px + a11 * py + a12 * pz - b10 * qx - b11 * qy - b12 * qz
        - rate * dey - by,
        az_r + a20 * px + a21 * py + a22 * pz - b20 * qx - b21 * qy - b22 * qz
        - rate * dez - bz,
    ]  # fmt: skip


class SingularConfigurationError(RuntimeError):
    """The arm came too close to a kinematic singularity for the task."""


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
