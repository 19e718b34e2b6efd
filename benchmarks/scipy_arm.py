"""What a user would write instead of the Drake diagram: the same Simulation II
trial as one SciPy ``solve_ivp`` call on the 2-link arm's closed-form dynamics.

Same arm (m = 2 kg, l = 2 m, lc = 1 m, I = 1 kg m^2, gravity along the paper's
-Y), same impedance controller (the computed-torque realisation of eq. 7 with
Lambda(t)), same human spring (eq. 5) and the first reference X_r(1), all in
plain NumPy. Nothing here imports Drake.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

MASS, LENGTH, COM, INERTIA, GRAVITY = 2.0, 2.0, 1.0, 1.0, 9.81


def forward_kinematics(q):
    q1, q12 = q[0], q[0] + q[1]
    return np.array(
        [LENGTH * (np.cos(q1) + np.cos(q12)), LENGTH * (np.sin(q1) + np.sin(q12))]
    )


def jacobian(q):
    s1, c1 = np.sin(q[0]), np.cos(q[0])
    s12, c12 = np.sin(q[0] + q[1]), np.cos(q[0] + q[1])
    return LENGTH * np.array([[-s1 - s12, -s12], [c1 + c12, c12]])


def jacobian_bias(q, v):
    """Jdot v."""
    c1, s1 = np.cos(q[0]), np.sin(q[0])
    c12, s12 = np.cos(q[0] + q[1]), np.sin(q[0] + q[1])
    w1, w12 = v[0], v[0] + v[1]
    return -LENGTH * np.array([c1 * w1**2 + c12 * w12**2, s1 * w1**2 + s12 * w12**2])


def mass_matrix(q):
    c2 = np.cos(q[1])
    m11 = (
        2 * INERTIA
        + MASS * COM**2
        + MASS * (LENGTH**2 + COM**2 + 2 * LENGTH * COM * c2)
    )
    m12 = INERTIA + MASS * (COM**2 + LENGTH * COM * c2)
    return np.array([[m11, m12], [m12, INERTIA + MASS * COM**2]])


def coriolis(q, v):
    """C(q, v) v."""
    h = -MASS * LENGTH * COM * np.sin(q[1])
    return np.array([h * (2 * v[0] * v[1] + v[1] ** 2), -h * v[0] ** 2])


def gravity_torque(q):
    """tau_g = -dV/dq."""
    c1, c12 = np.cos(q[0]), np.cos(q[0] + q[1])
    return -GRAVITY * np.array(
        [(MASS * COM + MASS * LENGTH) * c1 + MASS * COM * c12, MASS * COM * c12]
    )


def closed_loop(settings, reference, human_path, period_s):
    """The right-hand side d[q, v]/dt of one trial (speed variation)."""
    Kh, Kp, Kv = settings.Kh, settings.Kp, settings.Kv
    Kv_inverse = np.linalg.inv(Kv)
    Lam0, Lam1 = settings.constraint_rate, settings.holding_rate
    settle_s = settings.constraint_settle_s
    pace = settings.desired_period_s / period_s

    def rhs(t, y):
        q, v = y[:2], y[2:]
        J = jacobian(q)
        X, Xdot = forward_kinematics(q), J @ v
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
        task_acceleration = Xddot_r + Kv_inverse @ (
            force_rate - Kp @ edot - Lam * residual
        )
        joint_acceleration = np.linalg.solve(J, task_acceleration - jacobian_bias(q, v))
        M = mass_matrix(q)
        torque = (
            M @ joint_acceleration + coriolis(q, v) - gravity_torque(q) - J.T @ force
        )
        # The arm: M vdot + C v = tau_g + u + J^T F_h.
        vdot = np.linalg.solve(
            M, gravity_torque(q) + torque + J.T @ force - coriolis(q, v)
        )
        return np.concatenate([v, vdot])

    return rhs


def run_trial(settings, q0, period_s, rtol=1e-6, atol=1e-9, method="RK45", t_eval=None):
    """One trial from rest at q0; returns the solve_ivp solution (dense output on)."""
    rhs = closed_loop(settings, settings.first_reference, settings.human_path, period_s)
    return solve_ivp(
        rhs,
        (0.0, period_s),
        np.concatenate([q0, np.zeros(2)]),
        method=method,
        rtol=rtol,
        atol=atol,
        dense_output=True,
        t_eval=t_eval,
    )
