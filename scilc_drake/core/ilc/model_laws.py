"""Model-based learning laws on the s-grid, for trials of any length (issue 22).

The model says how an input change v moves the learning signal z of a trial,
one channel at a time (a diagonal model: a task coordinate, or a SISO plant):

    z_{i+1} = z_i - M_i v,     M_i the lifted model of trial i

with the sign convention of both learning signals: the output error e = y_d - y
falls by G v (Simulation I: M = G, the plant); the interaction force F'_h falls
by P v when the reference moves by v (Simulation II, eq. 13: P = Kh / (Kv d/dt +
Kp + Kh) per axis). A channel is a continuous-time state-space model in the
plant's time, dx/dt = A x + B v, M v = C x, time-invariant or time-varying
along the grid (a linearisation along the task). Trial i's lifted model is the
nominal one *re-timed to the trial's pace and cut to its length*: on the
s-grid of step ds at phase rate r = ds/dt, dx/ds = (A x + B v) / r, held over
each step (ZOH; the same discretisation as :mod:`~scilc_drake.core.ilc.analysis`),
and only the grid points the trial reached (its valid prefix) are used.

The laws (their learning term L_i enters eq. 23 as every law's does):

- ``norm-optimal``: L = argmin_v  ||z_i - M_i v||^2 + w sigma^2 ||v||^2, the
  input-change weight w relative to sigma^2 = ||M_i||_2^2 (the contraction
  where the model's gain is largest is w / (1 + w));
- ``gradient``: L = (step / sigma^2) M_i^T z_i (the steepest descent of
  ||z||^2; monotone in the model for 0 < step < 2);
- ``inverse``: L = Q(M_i^-1 z_i): the model inverted (a relative-degree-1
  model), then a zero-phase low-pass Q at the law's cutoff.

Long trials: no N x N matrix is formed. Every operation is a recursion over
the model's state, O(N n^3) per channel: the norm-optimal solve is the LQ
problem's backward Riccati sweep and forward pass (Amann, Owens & Rogers 1996),
the gradient the adjoint (backward) recursion, the inverse a forward one;
sigma is the *nominal* trial's (pace 1, the whole grid; Lanczos on M^T M
with the same recursions, once per law and grid): the weights are fixed,
as in norm-optimal ILC, not renormalised per trial. Scalar
channels (n = 1: Simulation I's linearisation, Simulation II's axes) run on
Python floats, which for these short loops beats NumPy's per-call overhead;
so does the sweep of order n > 1 (written out for n = 2), and a
time-invariant model of order > 1 is applied, adjointed and inverted as a
filter (scipy.signal.lfilter). An identified impulse response
(:class:`FirChannel`) uses convolutions (FFT for long ones) and a banded
Cholesky solve. ``benchmarks/model_laws.py`` times them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from scilc_drake.core.errors import ConfigError
from scilc_drake.core.ilc.learning import (
    check_filter_cutoff,
    valid_prefix_length,
    zero_phase_lowpass,
)
from scilc_drake.core.ilc.learning import check_learning_rates as _check_learning_rates
from scilc_drake.core.ilc.mapping import LearningGrid
from scilc_drake.core.ilc.mapping import as_2d as _as_2d
from scilc_drake.core.typed import typed_fields

# power iterations for sigma = ||M||_2 when ARPACK does not converge
NORM_ITERATIONS = 30
DEFAULT_INPUT_CHANGE_WEIGHT = 0.01
DEFAULT_GRADIENT_STEP = 1.0
DEFAULT_INVERSE_CUTOFF_HZ = 2.0
# the laws' parameters' ranges (their variants' fields, scilc learn init):
# beyond them the update over- or underflows or means nothing (a weight of
# 1e-12 is an inverse; a step of 100 diverges)
MODEL_LAW_RANGES = {
    "input_change_weight": (1e-12, 1e6),
    "gradient_step": (1e-9, 100.0),
    "model_gain_factor": (1e-6, 1e6),
}
# the inverse law filters a trial of at least this many grid points (the
# forward-backward filter's edges need them); a shorter one is left unfiltered
MIN_FILTERED_POINTS = 16
# an inverse refuses a model whose first Markov parameter C B_d is this small
# relative to the largest (a relative degree above 1: its inverse is not causal)
MIN_RELATIVE_MARKOV = 1e-9


@dataclass(frozen=True)
class ChannelModel:
    """One channel of the learning model, continuous time in the plant's time:
    dx/dt = A x + B v, and the learning signal falls by C x.

    Args:
        A: (n, n), or (N - 1, n, n) along the grid's steps (time-varying).
        B: (n,) / (n, 1), or (N - 1, n, 1) along the grid's steps.
        C: (n,) / (1, n), constant.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray

    def __post_init__(self) -> None:
        A = np.asarray(self.A, dtype=float)
        B = np.asarray(self.B, dtype=float)
        C = np.asarray(self.C, dtype=float).reshape(1, -1)
        n = C.shape[1]
        if A.ndim <= 2:
            A = A.reshape(n, n)
            B = B.reshape(n, 1)
        elif A.ndim == 3:
            if A.shape[1:] != (n, n) or B.reshape(A.shape[0], -1).shape[1] != n:
                raise ValueError(
                    f"a time-varying model needs A (T, {n}, {n}) and B (T, {n}, 1), "
                    f"got {A.shape} and {B.shape}"
                )
            B = B.reshape(A.shape[0], n, 1)
        else:
            raise ValueError(f"A must be (n, n) or (T, n, n), got {A.shape}")
        for name, value in (("A", A), ("B", B), ("C", C)):
            if not np.all(np.isfinite(value)):
                raise ValueError(f"the model's {name} must be finite")
        object.__setattr__(self, "A", A)
        object.__setattr__(self, "B", B)
        object.__setattr__(self, "C", C)

    @property
    def time_varying(self) -> bool:
        return self.A.ndim == 3

    @property
    def order(self) -> int:
        return self.C.shape[1]

    def scaled(self, gain: float) -> ChannelModel:
        """The model with its gain times ``gain`` (a model error of gain - 1)."""
        return ChannelModel(self.A, self.B * gain, self.C)

    def discretise(self, step: float, rate: float, steps: int) -> DiscreteChannel:
        """The ZOH model over ``steps`` grid steps of ``step`` at phase rate
        ``rate`` (dx/ds = (A x + B v) / rate)."""
        if self.time_varying and self.A.shape[0] < steps:
            raise ValueError(
                f"the time-varying model covers {self.A.shape[0]} steps, "
                f"the trial needs {steps}"
            )
        n = self.order
        A = self.A[:steps] if self.time_varying else self.A[None]
        B = self.B[:steps] if self.time_varying else self.B[None]
        scale = step / rate
        if n == 1:  # exact scalar ZOH: a_d = e^(a h), b_d = (e^(a h) - 1) / a b
            from scilc_drake.core.ilc.analysis import scalar_zoh_input_gain

            a_d = np.exp(A[:, 0, 0] * scale)
            b_d = scalar_zoh_input_gain(A[:, 0, 0] / rate, B[:, 0, 0] / rate, step)
            a_d = a_d[:, None, None]
            b_d = b_d[:, None, None]
        else:
            from scipy.linalg import expm

            a_d = np.empty_like(A)
            b_d = np.empty_like(B)
            for k in range(A.shape[0]):
                block = np.zeros((n + 1, n + 1))
                block[:n, :n], block[:n, n:] = A[k] * scale, B[k] * scale
                exponential = expm(block)
                a_d[k], b_d[k] = exponential[:n, :n], exponential[:n, n:]
        if not self.time_varying:
            a_d = np.broadcast_to(a_d, (steps, n, n))
            b_d = np.broadcast_to(b_d, (steps, n, 1))
        return DiscreteChannel(a_d, b_d, self.C)


@dataclass(frozen=True)
class LearningModel:
    """The learning model: one :class:`ChannelModel` per channel of z."""

    channels: tuple[ChannelModel, ...]

    def __post_init__(self) -> None:
        channels = tuple(self.channels)
        kinds = (ChannelModel, FirChannel)
        if not channels or not all(isinstance(c, kinds) for c in channels):
            raise ValueError(
                "a learning model needs one ChannelModel or FirChannel per channel"
            )
        object.__setattr__(self, "channels", channels)

    def scaled(self, gain: float) -> LearningModel:
        """Every channel's gain times ``gain`` (the model-error studies)."""
        if not (np.isfinite(gain) and gain > 0):
            raise ValueError(f"a model gain factor must be positive, got {gain}")
        return LearningModel(tuple(c.scaled(gain) for c in self.channels))


@dataclass(frozen=True)
class DiscreteChannel:
    """x_{t+1} = a_t x_t + b_t v_t (t = 0 .. T-1), the signal's fall at grid
    point t+1 is C x_{t+1}; x_0 = 0: the lifted M (T+1 x T+1) is strictly
    lower triangular (the input at the last point moves nothing in the trial)."""

    a: np.ndarray  # (T, n, n)
    b: np.ndarray  # (T, n, 1)
    C: np.ndarray  # (1, n)

    @property
    def steps(self) -> int:
        return self.a.shape[0]

    def scaled(self, factor: float) -> DiscreteChannel:
        """M times ``factor`` (b scaled; a time-invariant model stays one)."""
        if self.invariant:
            b = np.broadcast_to(self.b[0] * factor, self.b.shape)
            return DiscreteChannel(self.a, b, self.C)
        return DiscreteChannel(self.a, self.b * factor, self.C)

    @property
    def scalar(self) -> bool:
        return self.C.shape[1] == 1

    @property
    def invariant(self) -> bool:
        """One (a, b) for every step (a time-invariant model, broadcast)."""
        return self.a.strides[0] == 0 and self.b.strides[0] == 0

    def _transfer(self):
        """(numerator, denominator) of C (zI - a)^-1 b (scipy.signal.ss2tf),
        for a time-invariant model of order n > 1: M v is then lfilter's."""
        from scipy.signal import ss2tf

        numerator, denominator = ss2tf(self.a[0], self.b[0], self.C, np.zeros((1, 1)))
        return numerator[0], denominator

    def _scalars(self):
        return self.a[:, 0, 0].tolist(), self.b[:, 0, 0].tolist(), float(self.C[0, 0])

    def apply(self, v: np.ndarray) -> np.ndarray:
        """M v: the signal's fall at the T + 1 grid points (0 at the first)."""
        out = np.zeros(self.steps + 1)
        if self.scalar:
            a, b, c = self._scalars()
            x = 0.0
            values = np.asarray(v, float).tolist()
            for t in range(self.steps):
                x = a[t] * x + b[t] * values[t]
                out[t + 1] = c * x
            return out
        if self.invariant and self.steps:  # a filter: lfilter, in C
            from scipy.signal import lfilter

            numerator, denominator = self._transfer()
            return lfilter(numerator, denominator, np.asarray(v, float))
        x = np.zeros((self.C.shape[1], 1))
        for t in range(self.steps):
            x = self.a[t] @ x + self.b[t] * v[t]
            out[t + 1] = (self.C @ x)[0, 0]
        return out

    def adjoint(self, w: np.ndarray) -> np.ndarray:
        """M^T w (the backward, adjoint recursion); 0 at the last point."""
        out = np.zeros(self.steps + 1)
        values = np.asarray(w, float).tolist()
        if self.scalar:
            a, b, c = self._scalars()
            costate = 0.0  # lambda_{t+1} = C^T w_{t+1} + a_{t+1}^T lambda_{t+2}
            for t in range(self.steps - 1, -1, -1):
                following = a[t + 1] * costate if t + 1 < self.steps else 0.0
                costate = c * values[t + 1] + following
                out[t] = b[t] * costate
            return out
        if self.invariant and self.steps:  # the filter on the reversed signal
            from scipy.signal import lfilter

            numerator, denominator = self._transfer()
            reverse = np.asarray(w, float)[::-1]
            return lfilter(numerator, denominator, reverse)[::-1].copy()
        costate = np.zeros((self.C.shape[1], 1))
        for t in range(self.steps - 1, -1, -1):
            following = self.a[t + 1].T @ costate if t + 1 < self.steps else 0.0
            costate = self.C.T * values[t + 1] + following
            out[t] = (self.b[t].T @ costate)[0, 0]
        return out

    def norm(self) -> float:
        """sigma = ||M||_2: the largest eigenvalue of M^T M by Lanczos (ARPACK,
        from the deterministic start ones; matrix-free, the recursions), to
        1e-10; power iteration if ARPACK does not converge."""
        from scipy.sparse.linalg import ArpackError, LinearOperator, eigsh

        size = self.steps + 1
        if self.steps == 0:
            return 0.0
        if size <= 3:  # ARPACK needs k < size - 1: the dense norm
            return float(np.linalg.norm(self.dense(), ord=2))
        operator = LinearOperator(
            (size, size), matvec=lambda v: self.adjoint(self.apply(np.ravel(v))),
            dtype=float,
        )  # fmt: skip
        try:
            value = eigsh(
                operator, k=1, which="LA", v0=np.ones(size), tol=1e-10,
                return_eigenvectors=False,
            )[0]  # fmt: skip
        except ArpackError:
            v = np.ones(size)
            for _ in range(NORM_ITERATIONS):
                length = float(np.linalg.norm(v))
                if length == 0.0:
                    return 0.0
                v = operator.matvec(v / length)
            value = float(np.linalg.norm(v))
        return float(np.sqrt(max(value, 0.0)))

    def norm_optimal(self, z: np.ndarray, input_weight: float) -> np.ndarray:
        """argmin_v ||z - M v||^2 + input_weight ||v||^2 (input_weight > 0):
        the LQ problem's Riccati sweep; the last point holds the one before."""
        s = float(input_weight)
        z_values = np.asarray(z, float).tolist()
        T = self.steps
        if self.scalar:
            a, b, c = self._scalars()
            gain_fb = [0.0] * T
            gain_ff = [0.0] * T
            P, p = c * c, c * z_values[T]  # the value's x^T P x - 2 p x at x_T
            for t in range(T - 1, -1, -1):
                den = s + b[t] * b[t] * P
                gain_fb[t] = b[t] * P * a[t] / den
                gain_ff[t] = b[t] * p / den
                stage_P, stage_p = (c * c, c * z_values[t]) if t > 0 else (0.0, 0.0)
                P = stage_P + a[t] * a[t] * P * s / den
                p = stage_p + a[t] * p * s / den
            out = [0.0] * (T + 1)
            x = 0.0
            for t in range(T):
                v = gain_ff[t] - gain_fb[t] * x
                out[t] = v
                x = a[t] * x + b[t] * v
            out[T] = out[T - 1] if T > 0 else 0.0
            return np.asarray(out)
        return self._norm_optimal_small(z_values, s)

    def _norm_optimal_small(self, z_values: list, s: float) -> np.ndarray:
        """The Riccati sweep of :meth:`norm_optimal` for n > 1 on Python
        floats (n x n lists): for the small n of a learning model, NumPy's
        per-call overhead on 2 x 2 products cost 1.7x more (42 against 24 ms
        at N = 1001, n = 2, measured on a loaded machine)."""
        T, n = self.steps, self.C.shape[1]
        rng = range(n)
        c = self.C[0].tolist()
        invariant = self.a.strides[0] == 0 and self.b.strides[0] == 0
        if invariant:  # broadcast: one matrix for every step
            a_all, b_all = [self.a[0].tolist()], [self.b[0, :, 0].tolist()]
        else:
            a_all, b_all = self.a.tolist(), self.b[:, :, 0].tolist()
        if n == 2:
            return self._norm_optimal_two(z_values, s, a_all, b_all, c, invariant)
        CtC = [[c[i] * c[j] for j in rng] for i in rng]
        P = [row[:] for row in CtC]  # the value's x^T P x - 2 p^T x at x_T
        p = [c[i] * z_values[T] for i in rng]
        gain_fb = [None] * T
        gain_ff = [0.0] * T
        for t in range(T - 1, -1, -1):
            a = a_all[0 if invariant else t]
            b = b_all[0 if invariant else t]
            Pb = [sum([P[i][j] * b[j] for j in rng]) for i in rng]
            den = s + sum([b[i] * Pb[i] for i in rng])
            K = [sum([Pb[i] * a[i][j] for i in rng]) / den for j in rng]  # P = P^T
            gain_fb[t] = K
            gain_ff[t] = sum([b[i] * p[i] for i in rng]) / den
            closed = [[a[i][j] - b[i] * K[j] for j in rng] for i in rng]
            Pc = [
                [sum([P[i][k] * closed[k][j] for k in rng]) for j in rng] for i in rng
            ]
            new_P = [[sum([a[k][i] * Pc[k][j] for k in rng]) for j in rng] for i in rng]
            new_p = [sum([closed[k][i] * p[k] for k in rng]) for i in rng]
            if t > 0:  # the stage cost at grid point t
                for i in rng:
                    new_p[i] += c[i] * z_values[t]
                    for j in rng:
                        new_P[i][j] += CtC[i][j]
            P = [[0.5 * (new_P[i][j] + new_P[j][i]) for j in rng] for i in rng]
            p = new_p
        out = [0.0] * (T + 1)
        x = [0.0] * n
        for t in range(T):
            a = a_all[0 if invariant else t]
            b = b_all[0 if invariant else t]
            K = gain_fb[t]
            v = gain_ff[t] - sum([K[i] * x[i] for i in rng])
            out[t] = v
            x = [sum([a[i][j] * x[j] for j in rng]) + b[i] * v for i in rng]
        out[T] = out[T - 1] if T > 0 else 0.0
        return np.asarray(out)

    def _norm_optimal_two(self, z, s, a_all, b_all, c, invariant) -> np.ndarray:
        """:meth:`_norm_optimal_small` written out for n = 2 (a second-order
        plant's model: 1.5 us a step against the general lists' ~24 us at n
        = 3; ``benchmarks/model_laws.py``)."""
        T = self.steps
        c0, c1 = c
        cc00, cc01, cc11 = c0 * c0, c0 * c1, c1 * c1
        p00, p01, p11 = cc00, cc01, cc11
        q0, q1 = c0 * z[T], c1 * z[T]
        gains = [None] * T
        (a00, a01), (a10, a11) = a_all[0]
        b0, b1 = b_all[0]
        for t in range(T - 1, -1, -1):
            if not invariant:
                (a00, a01), (a10, a11) = a_all[t]
                b0, b1 = b_all[t]
            pb0 = p00 * b0 + p01 * b1
            pb1 = p01 * b0 + p11 * b1
            den = s + b0 * pb0 + b1 * pb1
            k0 = (pb0 * a00 + pb1 * a10) / den
            k1 = (pb0 * a01 + pb1 * a11) / den
            gains[t] = (k0, k1, (b0 * q0 + b1 * q1) / den)
            f00, f01 = a00 - b0 * k0, a01 - b0 * k1  # the closed loop a - b K
            f10, f11 = a10 - b1 * k0, a11 - b1 * k1
            m00, m01 = p00 * f00 + p01 * f10, p00 * f01 + p01 * f11
            m10, m11 = p01 * f00 + p11 * f10, p01 * f01 + p11 * f11
            n00 = a00 * m00 + a10 * m10
            n01 = 0.5 * (a00 * m01 + a10 * m11 + a01 * m00 + a11 * m10)
            n11 = a01 * m01 + a11 * m11
            q0, q1 = f00 * q0 + f10 * q1, f01 * q0 + f11 * q1
            if t > 0:  # the stage cost at grid point t
                n00, n01, n11 = n00 + cc00, n01 + cc01, n11 + cc11
                q0, q1 = q0 + c0 * z[t], q1 + c1 * z[t]
            p00, p01, p11 = n00, n01, n11
        out = [0.0] * (T + 1)
        x0 = x1 = 0.0
        (a00, a01), (a10, a11) = a_all[0]
        b0, b1 = b_all[0]
        for t in range(T):
            if not invariant:
                (a00, a01), (a10, a11) = a_all[t]
                b0, b1 = b_all[t]
            k0, k1, feed = gains[t]
            v = feed - k0 * x0 - k1 * x1
            out[t] = v
            x0, x1 = a00 * x0 + a01 * x1 + b0 * v, a10 * x0 + a11 * x1 + b1 * v
        out[T] = out[T - 1] if T > 0 else 0.0
        return np.asarray(out)

    def invert(self, z: np.ndarray) -> np.ndarray:
        """v with M v = z at grid points 1..T (relative degree 1: C b_t != 0);
        the last point holds the one before."""
        first = np.einsum("ij,tjk->t", self.C, self.b)  # C b_t, every step
        if np.min(np.abs(first)) <= MIN_RELATIVE_MARKOV * max(
            np.max(np.abs(first)), np.finfo(float).tiny
        ):
            raise ValueError(
                "the inverse law needs a model of relative degree 1 (C B != 0)"
            )
        z_values = np.asarray(z, float).tolist()
        out = np.zeros(self.steps + 1)
        if self.scalar:
            a, b, c = self._scalars()
            x = 0.0
            for t in range(self.steps):
                v = (z_values[t + 1] - c * a[t] * x) / (c * b[t])
                out[t] = v
                x = a[t] * x + b[t] * v
        elif self.invariant and self.steps:  # the inverse filter, one step ahead
            from scipy.signal import lfilter

            numerator, denominator = self._transfer()
            out[:-1] = lfilter(denominator, numerator[1:], np.asarray(z, float)[1:])
        else:
            x = np.zeros((self.C.shape[1], 1))
            for t in range(self.steps):
                free = (self.C @ self.a[t] @ x)[0, 0]
                v = (z_values[t + 1] - free) / first[t]
                out[t] = v
                x = self.a[t] @ x + self.b[t] * v
        if self.steps:
            out[-1] = out[-2]
        return out

    def dense(self) -> np.ndarray:
        """The lifted M, (T+1) x (T+1) (tests, analysis): M[i, j] = C a_{i-1}
        ... a_{j+1} b_j for i > j. Scalar: c exp(S_i - S_{j+1}) b_j with S_k
        the sum of log a_t over t < k (a_t = e^(a h) > 0); time-invariant:
        the impulse response's Toeplitz; otherwise column by column."""
        size = self.steps + 1
        lifted = np.zeros((size, size))
        if self.steps == 0:
            return lifted
        rows, cols = np.tril_indices(size, -1)
        a_flat = self.a[:, 0, 0] if self.scalar else None
        if self.scalar and np.all(a_flat > 0):
            logs = np.concatenate([[0.0], np.cumsum(np.log(a_flat))])  # S_k
            b = self.b[:, 0, 0]
            lifted[rows, cols] = (
                self.C[0, 0] * np.exp(logs[rows] - logs[cols + 1]) * b[cols]
            )
            return lifted
        if np.all(self.a == self.a[0]) and np.all(self.b == self.b[0]):
            unit = np.zeros(size)
            unit[0] = 1.0
            response = self.apply(unit)  # M[k, 0]: the impulse response
            lifted[rows, cols] = response[rows - cols]
            return lifted
        for j in range(self.steps):
            unit = np.zeros(size)
            unit[j] = 1.0
            lifted[:, j] = self.apply(unit)
        return lifted


# an identified impulse response has at most this many taps (its banded
# normal equations cost N taps^2)
MAX_TAPS = 2000


@dataclass(frozen=True)
class FirChannel:
    """One channel as an impulse response on the grid at the nominal pace
    (identified from logged trials: :func:`identify_impulse_response`): the
    learning signal at grid point j + 1 + k falls by ``impulse_response[k]``
    per unit input change at point j.

    A trial at pace r sees it re-timed: its step response S (S_0 = 0, S_k =
    h_0 + .. + h_{k-1}) read at the trial's steps, S_r(k) = S(k / r) (linear
    between the nominal lags, S_K after the last), h_r[k] = S_r(k + 1) -
    S_r(k): the same response in the plant's time, as the continuous
    models' (A / r, B / r), its DC gain S_K kept.

    Args:
        impulse_response: h_0 .. h_{K-1}, K <= MAX_TAPS.
        step_s: the grid step it was identified on (s).
    """

    impulse_response: np.ndarray
    step_s: float

    def __post_init__(self) -> None:
        taps = np.asarray(self.impulse_response, dtype=float).ravel()
        if not 1 <= taps.size <= MAX_TAPS:
            raise ValueError(
                f"an impulse response needs 1 to {MAX_TAPS} taps, got {taps.size}"
            )
        if not np.all(np.isfinite(taps)):
            raise ValueError("the impulse response must be finite")
        if not np.any(taps):
            raise ValueError(
                "the impulse response is all zeros (the input would move nothing)"
            )
        if not (np.isfinite(self.step_s) and self.step_s > 0):
            raise ValueError(
                f"the impulse response's step must be > 0, got {self.step_s}"
            )
        object.__setattr__(self, "impulse_response", taps)

    time_varying = False

    def scaled(self, gain: float) -> FirChannel:
        return FirChannel(self.impulse_response * gain, self.step_s)

    def discretise(self, step: float, rate: float, steps: int) -> DiscreteFir:
        if not np.isclose(step, self.step_s, rtol=1e-9, atol=0.0):
            raise ValueError(
                f"the impulse response was identified on a grid step of "
                f"{self.step_s} s, the grid's is {step} s"
            )
        taps = self.impulse_response
        if rate == 1.0:
            return DiscreteFir(taps[: max(steps, 1)], steps)
        # the step response S at the nominal lags 0, 1, .., K (S_0 = 0), read
        # at the trial's lags k / r (linear between, S_K after): its
        # differences are the trial's taps; the DC gain S_K is kept
        step_response = np.concatenate([[0.0], np.cumsum(taps)])
        count = max(1, int(np.ceil(taps.size * rate - 1e-9)))
        lags = np.arange(count + 1) / rate
        sampled = np.interp(lags, np.arange(taps.size + 1), step_response)
        return DiscreteFir(np.diff(sampled)[: max(steps, 1)], steps)


@dataclass(frozen=True)
class DiscreteFir:
    """A trial's FIR model: M[i, j] = h[i - j - 1] for i > j, (T+1) x (T+1);
    the operations of :class:`DiscreteChannel` by convolutions and a banded
    solve (scipy.linalg.solveh_banded: O(T K^2))."""

    taps: np.ndarray
    steps: int

    def scaled(self, factor: float) -> DiscreteFir:
        return DiscreteFir(self.taps * factor, self.steps)

    def apply(self, v: np.ndarray) -> np.ndarray:
        out = np.zeros(self.steps + 1)
        if self.steps:
            out[1:] = _convolve(np.asarray(v, float)[:-1], self.taps)[: self.steps]
        return out

    def adjoint(self, w: np.ndarray) -> np.ndarray:
        out = np.zeros(self.steps + 1)
        if self.steps:
            reverse = np.asarray(w, float)[1:][::-1]
            out[:-1] = _convolve(reverse, self.taps)[: self.steps][::-1]
        return out

    norm = DiscreteChannel.norm  # Lanczos on the convolutions

    def dense(self) -> np.ndarray:
        """The lifted M, (T+1) x (T+1): lower triangular Toeplitz of h."""
        size = self.steps + 1
        lifted = np.zeros((size, size))
        rows, cols = np.tril_indices(size, -1)
        lag = rows - cols - 1
        inside = lag < self.taps.size
        lifted[rows[inside], cols[inside]] = self.taps[lag[inside]]
        return lifted

    def norm_optimal(self, z: np.ndarray, input_weight: float) -> np.ndarray:
        """argmin ||z - M v||^2 + w ||v||^2 from the banded normal equations
        (G^T G + w I) v = G^T z[1:], G = M[1:, :-1] (T x T, bandwidth K)."""
        from scipy.linalg import solveh_banded

        T, h = self.steps, self.taps
        out = np.zeros(T + 1)
        if T == 0:
            return out
        K = min(h.size, T)
        h = h[:K]
        # (G^T G)[j, j + d] = sum_{l = d}^{min(K-1, T-1-j)} h_l h_{l-d}
        upper = np.zeros((K, T))  # solveh_banded's upper form: row K-1-d
        rows = np.arange(T)
        for d in range(K):
            products = np.cumsum(h[d:] * h[: K - d])  # c_d(L), L = d .. K-1
            last = np.minimum(K - 1, T - 1 - rows[: T - d])  # L for row j
            values = np.where(last >= d, products[np.maximum(last - d, 0)], 0.0)
            upper[K - 1 - d, d:] = values
        upper[K - 1] += input_weight
        rhs = self.adjoint(z)[:-1]
        out[:-1] = solveh_banded(upper, rhs)
        out[-1] = out[-2]
        return out

    def invert(self, z: np.ndarray) -> np.ndarray:
        from scipy.signal import lfilter

        if abs(self.taps[0]) <= MIN_RELATIVE_MARKOV * max(
            np.max(np.abs(self.taps)), np.finfo(float).tiny
        ):
            raise ValueError(
                "the inverse law needs a model of relative degree 1 (h_0 != 0)"
            )
        out = np.zeros(self.steps + 1)
        if self.steps:
            out[:-1] = lfilter([1.0], self.taps, np.asarray(z, float)[1:])
            out[-1] = out[-2]
        return out


# taps above which a convolution goes by FFT (overlap-add) rather than directly
DIRECT_CONVOLUTION_TAPS = 64


def _convolve(signal: np.ndarray, taps: np.ndarray) -> np.ndarray:
    """The full convolution: direct for short responses, overlap-add FFT
    (scipy.signal.oaconvolve, O(N log K)) for long ones."""
    if taps.size <= DIRECT_CONVOLUTION_TAPS or signal.size <= DIRECT_CONVOLUTION_TAPS:
        return np.convolve(signal, taps)
    from scipy.signal import oaconvolve

    return oaconvolve(signal, taps)


def identify_impulse_response(
    inputs: np.ndarray, signals: np.ndarray, taps: int, ridge: float = 1e-9
) -> tuple[np.ndarray, float]:
    """h_0 .. h_{taps-1} of one channel from logged trials, by least squares
    on consecutive trials' differences (what the trials shared, the task and
    the disturbances that repeat, cancels):

        z_{j+1}[t] - z_j[t] = -sum_k h_k (u_{j+1}[t-1-k] - u_j[t-1-k])

    Args:
        inputs: (trials, N) the grid signals the trials played.
        signals: (trials, N) their learning signals on the grid (NaN where a
            trial did not reach: those points are left out).
        taps: K, at most MAX_TAPS.
        ridge: Tikhonov weight relative to the mean diagonal of X^T X.

    Returns:
        (h, relative residual ||r|| / ||dz||). ValueError when the trials do
        not excite the channel (fewer than two, or inputs that do not change).
    """
    inputs = np.asarray(inputs, dtype=float)
    signals = np.asarray(signals, dtype=float)
    if inputs.shape != signals.shape or inputs.ndim != 2:
        raise ValueError(
            f"inputs and signals must both be (trials, N), got {inputs.shape} and "
            f"{signals.shape}"
        )
    if not 1 <= taps <= MAX_TAPS:
        raise ValueError(f"taps must be 1 to {MAX_TAPS}, got {taps}")
    trials, size = inputs.shape
    if trials < 2:
        raise ValueError("identification needs at least two trials")
    normal = np.zeros((taps, taps))
    moment = np.zeros(taps)
    rows = 0

    def pairs():
        for j in range(trials - 1):
            du = inputs[j + 1] - inputs[j]
            target = (signals[j + 1] - signals[j])[1:]
            # X[t, k] = -du[t - 1 - k], t = 1 .. N-1
            lagged = np.zeros((size - 1, taps))
            for k in range(min(taps, size - 1)):
                lagged[k:, k] = -du[: size - 1 - k]
            keep = np.isfinite(target)
            yield lagged[keep], target[keep]

    for lagged, target in pairs():
        normal += lagged.T @ lagged
        moment += lagged.T @ target
        rows += target.size
    scale = float(np.trace(normal)) / taps
    if rows == 0 or scale <= 0.0:
        raise ValueError("the trials' inputs do not change: nothing to identify from")
    impulse = np.linalg.solve(normal + ridge * scale * np.eye(taps), moment)
    energy = residual = 0.0  # computed from the rows (not from the normal
    for lagged, target in pairs():  # equations: that cancels to ~1e-8)
        energy += float(target @ target)
        error = target - lagged @ impulse
        residual += float(error @ error)
    relative = float(np.sqrt(residual / energy)) if energy > 0 else 0.0
    return impulse, relative


def _scaled_norm(channel) -> float:
    """||M||_2 computed on M / g, g the size of its response to ones (so
    the Lanczos iteration neither under- nor overflows), times g."""
    probe = np.ones(channel.steps + 1)
    with np.errstate(over="ignore", under="ignore", invalid="ignore"):
        response = channel.apply(probe)
    gain = float(np.max(np.abs(response))) if np.all(np.isfinite(response)) else 0.0
    if gain == 0.0 or not np.isfinite(gain):  # a scale from the first column
        unit = np.zeros(channel.steps + 1)
        unit[0] = 1.0
        with np.errstate(over="ignore", under="ignore", invalid="ignore"):
            column = channel.apply(unit)
        gain = float(np.max(np.abs(column))) if np.all(np.isfinite(column)) else 0.0
    if gain == 0.0 or not np.isfinite(gain):
        return gain
    return gain * channel.scaled(1.0 / gain).norm()


@dataclass(frozen=True)
class _ModelLaw:
    """What the model-based laws share: the model, re-timed and cut per trial."""

    learning_rates: tuple[float, ...]
    model: LearningModel

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "learning_rates", _check_learning_rates(self.learning_rates)
        )
        if not isinstance(self.model, LearningModel):
            raise ValueError(f"law {self.name} needs a LearningModel")
        object.__setattr__(self, "_nominal_norms", {})

    def nominal_norms(self, grid: LearningGrid) -> list[float]:
        """sigma per channel: ||M||_2 of the nominal trial (pace 1, every
        grid point), computed once per grid."""
        key = (grid.step_s, grid.num_points)
        cache = self._nominal_norms
        if key not in cache:
            norms = []
            for channel in self.model.channels:
                nominal = channel.discretise(grid.step_s, 1.0, grid.num_points - 1)
                norms.append(_scaled_norm(nominal))
                if not (np.isfinite(norms[-1]) and norms[-1] > 0.0):
                    raise ValueError(
                        "the model's gain is zero or not finite: the law would "
                        "learn nothing"
                    )
            cache[key] = norms
        return cache[key]

    @property
    def memory(self) -> int:
        return len(self.learning_rates) - 1

    def trial_channels(self, grid: LearningGrid, count: int, grid_rate: float):
        """Trial i's model, one DiscreteChannel per channel: re-timed to the
        trial's pace (grid_rate = dsigma/dt) and cut to its ``count`` points."""
        return [
            c.discretise(grid.step_s, grid_rate, max(count - 1, 0))
            for c in self.model.channels
        ]

    def learning_term(self, grid, aligned_signal, valid, grid_rate):
        values, was_1d = _as_2d(aligned_signal)
        if values.shape[1] != len(self.model.channels):
            raise ValueError(
                f"the model has {len(self.model.channels)} channels, the learning "
                f"signal {values.shape[1]}"
            )
        count = valid_prefix_length(valid)
        term = np.zeros_like(values)
        if count >= 2:
            norms = self.nominal_norms(grid)
            for k, channel in enumerate(self.trial_channels(grid, count, grid_rate)):
                term[:count, k] = self.channel_term(
                    grid, channel, values[:count, k], norms[k]
                )
        return term[:, 0] if was_1d else term

    def bound(self, CB) -> float:
        """Bound (24) does not describe a model-based law: NaN (scilc
        analyze's lifted figures do)."""
        return float("nan")

    def lifted_matrices(
        self, grid: LearningGrid, grid_rate: float, count: int | None = None
    ) -> list[np.ndarray]:
        """The law as matrices, one per channel: L with learning_term's column
        k = L @ z_k, N x N, zero outside the first ``count`` points (the
        trial's valid prefix; all by default). Dense: for the analysis and
        the tests (which check it against learning_term's recursions)."""
        size = grid.num_points
        count = size if count is None else int(count)
        matrices = []
        norms = self.nominal_norms(grid)
        for k, channel in enumerate(self.trial_channels(grid, count, grid_rate)):
            full = np.zeros((size, size))
            if count >= 2:
                full[:count, :count] = self.channel_matrix(
                    grid, channel.dense(), norms[k]
                )
            matrices.append(full)
        return matrices


@dataclass(frozen=True)
class NormOptimalLaw(_ModelLaw):
    """Norm-optimal ILC: L = argmin ||z - M_i v||^2 + w sigma_i^2 ||v||^2.

    Args:
        learning_rates: beta_0 .. beta_m of eq. (23) (norm-optimal ILC itself is
            m = 0, beta = 1).
        model: the learning model (:class:`LearningModel`).
        input_change_weight: w > 0, relative to sigma_i^2 = ||M_i||_2^2: the
            error left per iteration where the model's gain is largest is
            w / (1 + w); smaller learns faster and trusts the model more.
    """

    input_change_weight: float = DEFAULT_INPUT_CHANGE_WEIGHT
    name: str = field(default="norm-optimal")

    def __post_init__(self) -> None:
        super().__post_init__()
        if not (np.isfinite(self.input_change_weight) and self.input_change_weight > 0):
            raise ValueError(
                f"the input-change weight must be > 0, got {self.input_change_weight}"
            )

    def channel_term(self, grid, channel, signal, sigma: float) -> np.ndarray:
        # on M / sigma (whatever the model's scale: no over- or underflow of
        # sigma^2): v = argmin ||z - (M / sigma) u||^2 + w ||u||^2, / sigma
        unit = channel.scaled(1.0 / sigma)
        return unit.norm_optimal(signal, self.input_change_weight) / sigma

    def channel_matrix(self, grid, model: np.ndarray, sigma: float) -> np.ndarray:
        """(M^T M + w sigma^2 I)^-1 M^T, its last row holding the one before."""
        unit = model / sigma
        matrix = (
            np.linalg.solve(
                unit.T @ unit + self.input_change_weight * np.eye(model.shape[0]),
                unit.T,
            )
            / sigma
        )
        matrix[-1] = matrix[-2]
        return matrix


@dataclass(frozen=True)
class GradientLaw(_ModelLaw):
    """Gradient ILC: L = (step / sigma_i^2) M_i^T z (0 < step < 2: monotone
    in the model's norm)."""

    step: float = DEFAULT_GRADIENT_STEP
    name: str = field(default="gradient")

    def __post_init__(self) -> None:
        super().__post_init__()
        if not (np.isfinite(self.step) and self.step > 0):
            raise ValueError(f"the gradient step must be > 0, got {self.step}")

    def channel_term(self, grid, channel, signal, sigma: float) -> np.ndarray:
        unit = channel.scaled(1.0 / sigma)  # (step / sigma) (M / sigma)^T z
        return (self.step / sigma) * unit.adjoint(signal)

    def channel_matrix(self, grid, model: np.ndarray, sigma: float) -> np.ndarray:
        return (self.step / sigma) * (model / sigma).T


@dataclass(frozen=True)
class InverseLaw(_ModelLaw):
    """Plant inversion with a Q-filter: L = Q(M_i^-1 z), Q a zero-phase
    low-pass at ``filter_cutoff_hz`` (cycles per grid unit; the Q of
    :func:`~scilc_drake.core.ilc.learning.zero_phase_lowpass`)."""

    filter_cutoff_hz: float = DEFAULT_INVERSE_CUTOFF_HZ
    name: str = field(default="inverse")

    def channel_term(self, grid, channel, signal, sigma: float) -> np.ndarray:
        check_filter_cutoff(self.filter_cutoff_hz, grid.step_s)
        raw = channel.invert(signal)
        return self._filtered(grid, raw)

    def _filtered(self, grid, raw: np.ndarray) -> np.ndarray:
        if raw.shape[0] < MIN_FILTERED_POINTS:  # too short for the filter's edges
            return raw
        return zero_phase_lowpass(raw, grid.step_s, self.filter_cutoff_hz)

    def channel_matrix(self, grid, model: np.ndarray, sigma: float) -> np.ndarray:
        """Q [G^-1 on points 1..T, the last row holding the one before]."""
        check_filter_cutoff(self.filter_cutoff_hz, grid.step_s)
        size = model.shape[0]
        raw = np.zeros((size, size))
        raw[:-1, 1:] = np.linalg.inv(model[1:, :-1])
        raw[-1] = raw[-2]
        return self._filtered(grid, raw)


# ---- the variants: a scenario's ilc.law (registered in core.ilc.laws) --------------
@typed_fields
@dataclass
class ModelBased:
    """What the model-based laws' variants share: the model's gain error."""

    # the model's gain as a multiple of the scenario's own (the model-error
    # studies: 1.2 is 20 % too high, 0.5 half); 1 is the scenario's model
    model_gain_factor: float = 1.0

    def validate(self, block: str, grid_step_s: float) -> None:
        """Each field in its range (MODEL_LAW_RANGES), named ``block.FIELD``."""
        for name, (low, high) in MODEL_LAW_RANGES.items():
            if not hasattr(self, name):
                continue
            value = getattr(self, name)
            if (
                not isinstance(value, (int, float))
                or isinstance(value, bool)
                or not (np.isfinite(value) and low <= value <= high)
            ):
                raise ConfigError(
                    f"{block}.{name} must be in [{low:g}, {high:g}], got {value!r}"
                )

    def model_for(self, model) -> LearningModel:
        """The nominal ``model`` with this variant's gain error."""
        if not isinstance(model, LearningModel):
            raise ValueError(f"law {self.name} needs a LearningModel")
        return model.scaled(self.model_gain_factor)


@typed_fields
@dataclass
class NormOptimal(ModelBased):
    """Norm-optimal ILC on the trial's model (:class:`NormOptimalLaw`)."""

    name: ClassVar[str] = "norm-optimal"
    # the weight w on the input change, relative to the nominal trial model's
    # largest gain squared; the error left per iteration where the model's
    # gain is largest is w / (1 + w) (smaller: faster, trusts the model more)
    input_change_weight: float = DEFAULT_INPUT_CHANGE_WEIGHT

    def build(self, context) -> NormOptimalLaw:
        return NormOptimalLaw(
            context.learning_rates,
            self.model_for(context.model),
            self.input_change_weight,
        )


@typed_fields
@dataclass
class Gradient(ModelBased):
    """Gradient ILC on the trial's model (:class:`GradientLaw`)."""

    name: ClassVar[str] = "gradient"
    # the step in units of 1 / sigma^2 (0 < step < 2 is monotone in the model)
    gradient_step: float = DEFAULT_GRADIENT_STEP

    def build(self, context) -> GradientLaw:
        return GradientLaw(
            context.learning_rates,
            self.model_for(context.model),
            self.gradient_step,
        )


@typed_fields
@dataclass
class Inverse(ModelBased):
    """The trial's model inverted, then a low-pass (:class:`InverseLaw`)."""

    name: ClassVar[str] = "inverse"
    # the Q-filter's cutoff (Hz on the s-grid) on the inverted model's input
    # change
    inverse_filter_cutoff_hz: float = DEFAULT_INVERSE_CUTOFF_HZ

    def validate(self, block: str, grid_step_s: float) -> None:
        super().validate(block, grid_step_s)
        try:
            check_filter_cutoff(self.inverse_filter_cutoff_hz, grid_step_s)
        except ValueError as error:
            raise ConfigError(f"{block}.inverse_filter_cutoff_hz: {error}") from None

    def build(self, context) -> InverseLaw:
        return InverseLaw(
            context.learning_rates,
            self.model_for(context.model),
            self.inverse_filter_cutoff_hz,
        )
