"""What a user would write instead of the Drake diagram for a 7-DOF arm: the same
Simulation II trial on the Panda as one SciPy ``solve_ivp`` call, with
Pinocchio (PyPI ``pin``) for the kinematics and dynamics.

Same URDF (example-robot-data's Panda, fingers locked at the scenario's
positions, its joint damping), same impedance controller (the computed-torque
realisation of eq. 7 with Lambda(t), the dynamically consistent null-space
posture term), same human spring (eq. 5) and first reference X_r(1). Nothing
here imports Drake; the scenario object is plain data.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from scipy.integrate import solve_ivp

LOCAL_WORLD_ALIGNED = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


class PinocchioArm:
    """The arm of a Simulation II scenario, in Pinocchio.

    Args:
        urdf_path: the model file.
        settings: the scenario (robot: task joints, fixed joints, EE frame).
    """

    def __init__(self, urdf_path, settings):
        full = pin.buildModelFromUrdf(str(urdf_path))
        spec = settings.robot
        task = set(spec.task_joints) or None
        locked, reference = [], pin.neutral(full)
        for joint_id in range(1, full.njoints):
            name = full.names[joint_id]
            if task is not None and name not in task:
                locked.append(joint_id)
                index = full.joints[joint_id].idx_q
                reference[index] = spec.fixed_joint_positions.get(name, 0.0)
        self.model = pin.buildReducedModel(full, locked, reference)
        self.data = self.model.createData()
        self.frame = self.model.getFrameId(spec.end_effector_frame)
        self.damping = np.asarray(self.model.damping)  # <dynamics damping>
        self.rows = slice(0, 3)  # the xyz task

    def kinematics(self, q, v):
        """(X, J, Xdot, Jdot v) of the end-effector frame's origin, world-aligned."""
        model, data = self.model, self.data
        pin.forwardKinematics(model, data, q, v, np.zeros(model.nv))
        pin.updateFramePlacements(model, data)
        X = data.oMf[self.frame].translation.copy()
        J = pin.computeFrameJacobian(model, data, q, self.frame, LOCAL_WORLD_ALIGNED)[
            self.rows
        ]
        bias = pin.getFrameClassicalAcceleration(
            model, data, self.frame, LOCAL_WORLD_ALIGNED
        ).linear  # Jdot v (a = 0)
        return X, J, J @ v, bias


def closed_loop(arm: PinocchioArm, settings, q_nominal, period_s):
    """The right-hand side d[q, v]/dt of one trial (speed variation)."""
    Kh, Kp, Kv = settings.Kh, settings.Kp, settings.Kv
    Kv_inverse = np.linalg.inv(Kv)
    Lam0, Lam1 = settings.controller.constraint_rate, settings.controller.holding_rate
    settle_s = settings.controller.constraint_settle_s
    kp_null, kd_null = (
        settings.controller.posture_stiffness,
        settings.controller.posture_damping,
    )
    pace = settings.periods.desired_period_s / period_s
    reference, human_path = settings.task.first_reference, settings.human.path
    model, data, nq = arm.model, arm.data, arm.model.nq

    def rhs(t, y):
        q, v = y[:nq], y[nq:]
        X, J, Xdot, bias = arm.kinematics(q, v)
        tau = pace * t
        X_h, Xdot_h = human_path.position(tau), pace * human_path.velocity(tau)
        X_r = reference.position(tau)
        Xdot_r = pace * reference.velocity(tau)
        Xddot_r = pace**2 * reference.acceleration(tau)
        force = -Kh @ (X - X_h)  # eq. (5)
        force_rate = -Kh @ (Xdot - Xdot_h)
        e, edot = X - X_r, Xdot - Xdot_r
        residual = Kv @ edot + Kp @ e - force
        Lam = Lam1 + (Lam0 - Lam1) * np.exp(-t / settle_s)  # the controller's Lambda(t)
        task_acceleration = (
            Xddot_r + Kv_inverse @ (force_rate - Kp @ edot - Lam * residual) - bias
        )
        # The dynamically consistent inverse and the null-space posture term.
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        posture = -kp_null * (q - q_nominal) - kd_null * v
        M_inv_JT = np.linalg.solve(M, J.T)
        joint_acceleration = posture + M_inv_JT @ np.linalg.solve(
            J @ M_inv_JT, task_acceleration - J @ posture
        )
        torque = (
            pin.rnea(model, data, q, v, joint_acceleration)
            + arm.damping * v
            - J.T @ force
        )
        # The arm: M vdot + C v - tau_g + D v = u + J^T F_h.
        vdot = pin.aba(model, data, q, v, torque + J.T @ force - arm.damping * v)
        return np.concatenate([v, vdot])

    return rhs


def run_trial(arm, settings, q0, period_s, rtol=1e-6, atol=1e-9, method="RK45"):
    """One trial from rest at q0; returns the solve_ivp solution (dense output on)."""
    rhs = closed_loop(arm, settings, q0, period_s)
    return solve_ivp(
        rhs,
        (0.0, period_s),
        np.concatenate([q0, np.zeros(arm.model.nv)]),
        method=method,
        rtol=rtol,
        atol=atol,
        dense_output=True,
    )


def end_effector_positions(arm: PinocchioArm, states) -> np.ndarray:
    nq = arm.model.nq
    return np.array(
        [
            arm.kinematics(y[:nq], np.zeros(arm.model.nv))[0]
            for y in np.atleast_2d(states)
        ]
    )
