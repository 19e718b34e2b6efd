"""What a user would write instead of the Drake diagram: the same Simulation II
trial as one SciPy ``solve_ivp`` call on the 2-link arm's closed-form dynamics.

Same arm (m = 2 kg, l = 2 m, lc = 1 m, I = 1 kg m^2, gravity along the paper's
-Y), same impedance controller (the computed-torque realisation of eq. 7 with
Lambda(t)), same human spring (eq. 5) and the first reference X_r(1), written
as a careful user would: closed forms in plain floats, Cramer's rule for the
2 x 2 solves (forward_kinematics gives the benchmark the path of a
solution). Nothing here imports Drake.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp

MASS, LENGTH, COM, INERTIA, GRAVITY = 2.0, 2.0, 1.0, 1.0, 9.81


def forward_kinematics(q):
    q1, q12 = q[0], q[0] + q[1]
    return np.array(
        [LENGTH * (np.cos(q1) + np.cos(q12)), LENGTH * (np.sin(q1) + np.sin(q12))]
    )


def closed_loop(settings, reference, human_path, period_s):
    """The right-hand side d[q, v]/dt of one trial (speed variation).

    Written as a careful user would for a 2-link arm: closed-form kinematics and
    dynamics in plain floats, the 2 x 2 solves by Cramer's rule, one NumPy array
    per call (the one solve_ivp needs).
    """
    (kh0, _), (_, kh1) = settings.Kh.tolist()
    (kp0, _), (_, kp1) = settings.Kp.tolist()
    (kv0, _), (_, kv1) = settings.Kv.tolist()
    Lam0, Lam1 = settings.controller.constraint_rate, settings.controller.holding_rate
    settle_s = settings.controller.constraint_settle_s
    pace = settings.periods.desired_period_s / period_s
    (cr0, cr1), (ar, br), wr = (
        reference.center_m,
        reference.semi_axes_m,
        reference.angular_rate,
    )
    human = human_path.position_and_velocity
    m, length, lc, inertia, g = MASS, LENGTH, COM, INERTIA, GRAVITY
    m11_constant = 2 * inertia + m * lc**2 + m * (length**2 + lc**2)
    m22 = inertia + m * lc**2
    cos, sin, exp = math.cos, math.sin, math.exp

    def rhs(t, y):
        q1, q2, v1, v2 = y.tolist()
        c1, s1, c12, s12 = cos(q1), sin(q1), cos(q1 + q2), sin(q1 + q2)
        c2, s2 = cos(q2), sin(q2)
        # kinematics: X, J, Xdot, Jdot v
        x, z = length * (c1 + c12), length * (s1 + s12)
        j00, j01 = -length * (s1 + s12), -length * s12
        j10, j11 = length * (c1 + c12), length * c12
        w1, w12 = v1, v1 + v2
        vx, vz = j00 * v1 + j01 * v2, j10 * v1 + j11 * v2
        bx = -length * (c1 * w1 * w1 + c12 * w12 * w12)
        bz = -length * (s1 * w1 * w1 + s12 * w12 * w12)
        # the paths at task time
        tau = pace * t
        xh, zh, vxh, vzh = human(tau, pace)
        phase = wr * tau
        cp, sp = cos(phase), sin(phase)
        xr, zr = cr0 + ar * cp, cr1 + br * sp
        vxr, vzr = -pace * ar * wr * sp, pace * br * wr * cp
        axr, azr = -pace * pace * ar * wr * wr * cp, -pace * pace * br * wr * wr * sp
        # eq. (5) and the controller (diagonal gains)
        fx, fz = kh0 * (xh - x), kh1 * (zh - z)
        dfx, dfz = kh0 * (vxh - vx), kh1 * (vzh - vz)
        ex, ez, dex, dez = x - xr, z - zr, vx - vxr, vz - vzr
        Lam = Lam1 + (Lam0 - Lam1) * exp(-t / settle_s)  # the controller's Lambda(t)
        ax = axr + (dfx - kp0 * dex - Lam * (kv0 * dex + kp0 * ex - fx)) / kv0 - bx
        az = azr + (dfz - kp1 * dez - Lam * (kv1 * dez + kp1 * ez - fz)) / kv1 - bz
        det = j00 * j11 - j01 * j10
        a1, a2 = (j11 * ax - j01 * az) / det, (j00 * az - j10 * ax) / det
        # M, C v, tau_g in closed form
        m11 = m11_constant + 2 * m * length * lc * c2
        m12 = inertia + m * (lc**2 + length * lc * c2)
        h = -m * length * lc * s2
        cv1, cv2 = h * (2 * v1 * v2 + v2 * v2), -h * v1 * v1
        g1 = -g * ((m * lc + m * length) * c1 + m * lc * c12)
        g2 = -g * m * lc * c12
        jf1, jf2 = j00 * fx + j10 * fz, j01 * fx + j11 * fz  # J^T F_h
        u1 = m11 * a1 + m12 * a2 + cv1 - g1 - jf1
        u2 = m12 * a1 + m22 * a2 + cv2 - g2 - jf2
        # The arm: M vdot + C v = tau_g + u + J^T F_h, solved by Cramer's rule.
        r1, r2 = g1 + u1 + jf1 - cv1, g2 + u2 + jf2 - cv2
        det_m = m11 * m22 - m12 * m12
        return np.array(
            [v1, v2, (m22 * r1 - m12 * r2) / det_m, (m11 * r2 - m12 * r1) / det_m]
        )

    return rhs


def run_trial(settings, q0, period_s, rtol=1e-6, atol=1e-9, method="RK45", t_eval=None):
    """One trial from rest at q0; returns the solve_ivp solution (dense output on)."""
    rhs = closed_loop(
        settings, settings.task.first_reference, settings.human.path, period_s
    )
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
