"""A channel of the model-based laws' learning model as a state-space model,
and its lifted form on the s-grid (the laws: :mod:`~scilc_drake.core.ilc.model_laws`).

A channel is a continuous-time state-space model in the plant's time, dx/dt =
A x + B v, M v = C x (:class:`ChannelModel`), time-invariant or time-varying
along the grid (a linearisation along the task). Trial i's lifted model M_i is
the nominal one *re-timed to the trial's pace and cut to its length*: on the
s-grid of step ds at phase rate r = ds/dt, dx/ds = (A x + B v) / r, held over
each step (ZOH; the same discretisation as :mod:`~scilc_drake.core.ilc.analysis`),
and only the grid points the trial reached (its valid prefix) are used
(:class:`DiscreteChannel`).

Long trials: no N x N matrix is formed. Every operation is a recursion over
the model's state, O(N n^3): the norm-optimal solve is the LQ problem's
backward Riccati sweep and forward pass (Amann, Owens & Rogers 1996), the
gradient the adjoint (backward) recursion, the inverse a forward one; sigma =
||M||_2 is Lanczos on M^T M with the same recursions (:func:`lifted_norm`).
Scalar channels (n = 1: Simulation I's linearisation, Simulation II's axes)
run on Python floats, which for these short loops beats NumPy's per-call
overhead; so does the sweep of order n > 1 (written out for n = 2), and a
time-invariant model of order > 1 is applied, adjointed and inverted as a
filter (scipy.signal.lfilter). ``benchmarks/model_laws.py`` times them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

# power iterations for sigma = ||M||_2 when ARPACK does not converge
NORM_ITERATIONS = 30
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

    # array-likes, held as float arrays of the shapes above (__post_init__)
    A: NDArray[np.float64]
    B: NDArray[np.float64]
    C: NDArray[np.float64]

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
        return int(self.C.shape[1])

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
        a_d: NDArray[np.float64]
        b_d: NDArray[np.float64]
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
class DiscreteChannel:
    """x_{t+1} = a_t x_t + b_t v_t (t = 0 .. T-1), the signal's fall at grid
    point t+1 is C x_{t+1}; x_0 = 0: the lifted M (T+1 x T+1) is strictly
    lower triangular (the input at the last point moves nothing in the trial)."""

    a: NDArray[np.float64]  # (T, n, n)
    b: NDArray[np.float64]  # (T, n, 1)
    C: NDArray[np.float64]  # (1, n)

    @property
    def steps(self) -> int:
        return int(self.a.shape[0])

    def scaled(self, factor: float) -> DiscreteChannel:
        """M times ``factor`` (b scaled; a time-invariant model stays one)."""
        if self.invariant:
            b = np.broadcast_to(self.b[0] * factor, self.b.shape)
            return DiscreteChannel(self.a, b, self.C)
        return DiscreteChannel(self.a, self.b * factor, self.C)

    @property
    def scalar(self) -> bool:
        return bool(self.C.shape[1] == 1)

    @property
    def invariant(self) -> bool:
        """One (a, b) for every step (a time-invariant model, broadcast)."""
        return bool(self.a.strides[0] == 0 and self.b.strides[0] == 0)

    def _transfer(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(numerator, denominator) of C (zI - a)^-1 b (scipy.signal.ss2tf),
        for a time-invariant model of order n > 1: M v is then lfilter's."""
        from scipy.signal import ss2tf

        numerator, denominator = ss2tf(self.a[0], self.b[0], self.C, np.zeros((1, 1)))
        return numerator[0], denominator

    def _scalars(self) -> tuple[list[float], list[float], float]:
        a: list[float] = self.a[:, 0, 0].tolist()
        b: list[float] = self.b[:, 0, 0].tolist()
        return a, b, float(self.C[0, 0])

    def apply(self, v: ArrayLike) -> NDArray[np.float64]:
        """M v: the signal's fall at the T + 1 grid points (0 at the first)."""
        out = np.zeros(self.steps + 1)
        if self.scalar:
            a, b, c = self._scalars()
            x = 0.0
            values: list[float] = np.asarray(v, float).tolist()
            for t in range(self.steps):
                x = a[t] * x + b[t] * values[t]
                out[t + 1] = c * x
            return out
        if self.invariant and self.steps:  # a filter: lfilter, in C
            from scipy.signal import lfilter

            numerator, denominator = self._transfer()
            filtered: NDArray[np.float64] = lfilter(
                numerator, denominator, np.asarray(v, float)
            )
            return filtered
        inputs = np.asarray(v, float)
        state = np.zeros((self.C.shape[1], 1))
        for t in range(self.steps):
            state = self.a[t] @ state + self.b[t] * inputs[t]
            out[t + 1] = (self.C @ state)[0, 0]
        return out

    def adjoint(self, w: ArrayLike) -> NDArray[np.float64]:
        """M^T w (the backward, adjoint recursion); 0 at the last point."""
        out = np.zeros(self.steps + 1)
        values: list[float] = np.asarray(w, float).tolist()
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
            filtered: NDArray[np.float64] = lfilter(numerator, denominator, reverse)
            return filtered[::-1].copy()
        costates = np.zeros((self.C.shape[1], 1))
        for t in range(self.steps - 1, -1, -1):
            ahead: NDArray[np.float64] | float = (
                self.a[t + 1].T @ costates if t + 1 < self.steps else 0.0
            )
            costates = self.C.T * values[t + 1] + ahead
            out[t] = (self.b[t].T @ costates)[0, 0]
        return out

    def norm(self) -> float:
        """sigma = ||M||_2 (:func:`lifted_norm`, on the recursions)."""
        return lifted_norm(self)

    def norm_optimal(self, z: ArrayLike, input_weight: float) -> NDArray[np.float64]:
        """argmin_v ||z - M v||^2 + input_weight ||v||^2 (input_weight > 0):
        the LQ problem's Riccati sweep; the last point holds the one before."""
        s = float(input_weight)
        z_values: list[float] = np.asarray(z, float).tolist()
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

    def _norm_optimal_small(
        self, z_values: list[float], s: float
    ) -> NDArray[np.float64]:
        """The Riccati sweep of :meth:`norm_optimal` for n > 1 on Python
        floats (n x n lists): for the small n of a learning model, NumPy's
        per-call overhead on 2 x 2 products cost 1.7x more (42 against 24 ms
        at N = 1001, n = 2, measured on a loaded machine)."""
        T, n = self.steps, int(self.C.shape[1])
        rng = range(n)
        c: list[float] = self.C[0].tolist()
        invariant = self.invariant
        a_all: list[list[list[float]]]  # a_t as lists, b_t as lists
        b_all: list[list[float]]
        if invariant:  # broadcast: one matrix for every step
            a_all, b_all = [self.a[0].tolist()], [self.b[0, :, 0].tolist()]
        else:
            a_all, b_all = self.a.tolist(), self.b[:, :, 0].tolist()
        if n == 2:
            return self._norm_optimal_two(z_values, s, a_all, b_all, c, invariant)
        CtC = [[c[i] * c[j] for j in rng] for i in rng]
        P = [row[:] for row in CtC]  # the value's x^T P x - 2 p^T x at x_T
        p = [c[i] * z_values[T] for i in rng]
        gain_fb: list[list[float]] = [[]] * T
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

    def _norm_optimal_two(
        self,
        z: list[float],
        s: float,
        a_all: list[list[list[float]]],
        b_all: list[list[float]],
        c: list[float],
        invariant: bool,
    ) -> NDArray[np.float64]:
        """:meth:`_norm_optimal_small` written out for n = 2 (a second-order
        plant's model: 1.5 us a step against the general lists' ~24 us at n
        = 3; ``benchmarks/model_laws.py``)."""
        T = self.steps
        c0, c1 = c
        cc00, cc01, cc11 = c0 * c0, c0 * c1, c1 * c1
        p00, p01, p11 = cc00, cc01, cc11
        q0, q1 = c0 * z[T], c1 * z[T]
        gains: list[tuple[float, float, float]] = [(0.0, 0.0, 0.0)] * T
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

    def invert(self, z: ArrayLike) -> NDArray[np.float64]:
        """v with M v = z at grid points 1..T (relative degree 1: C b_t != 0);
        the last point holds the one before."""
        first: NDArray[np.float64] = np.einsum("ij,tjk->t", self.C, self.b)  # C b_t
        if np.min(np.abs(first)) <= MIN_RELATIVE_MARKOV * max(
            np.max(np.abs(first)), np.finfo(float).tiny
        ):
            raise ValueError(
                "the inverse law needs a model of relative degree 1 (C B != 0)"
            )
        z_values: list[float] = np.asarray(z, float).tolist()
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
            state = np.zeros((self.C.shape[1], 1))
            for t in range(self.steps):
                free = (self.C @ self.a[t] @ state)[0, 0]
                v = (z_values[t + 1] - free) / first[t]
                out[t] = v
                state = self.a[t] @ state + self.b[t] * v
        if self.steps:
            out[-1] = out[-2]
        return out

    def dense(self) -> NDArray[np.float64]:
        """The lifted M, (T+1) x (T+1) (tests, analysis): M[i, j] = C a_{i-1}
        ... a_{j+1} b_j for i > j. Scalar: c exp(S_i - S_{j+1}) b_j with S_k
        the sum of log a_t over t < k (a_t = e^(a h) > 0); time-invariant:
        the impulse response's Toeplitz; otherwise column by column."""
        size = self.steps + 1
        lifted = np.zeros((size, size))
        if self.steps == 0:
            return lifted
        rows, cols = np.tril_indices(size, -1)
        if self.scalar and np.all(self.a[:, 0, 0] > 0):
            a_flat = self.a[:, 0, 0]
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


class LiftedModel(Protocol):
    """A trial's lifted model M, (T+1) x (T+1), by its operations (a
    :class:`DiscreteChannel`, an identified
    :class:`~scilc_drake.core.ilc.impulse_response.DiscreteFir`): what the
    model-based laws ask of it."""

    @property
    def steps(self) -> int:
        """The trial's number of grid steps, T."""
        ...

    def scaled(self, factor: float) -> LiftedModel:
        """M times ``factor``."""
        ...

    def apply(self, v: ArrayLike) -> NDArray[np.float64]:
        """M v."""
        ...

    def adjoint(self, w: ArrayLike) -> NDArray[np.float64]:
        """M^T w."""
        ...

    def norm(self) -> float:
        """||M||_2."""
        ...

    def norm_optimal(self, z: ArrayLike, input_weight: float) -> NDArray[np.float64]:
        """argmin_v ||z - M v||^2 + input_weight ||v||^2."""
        ...

    def invert(self, z: ArrayLike) -> NDArray[np.float64]:
        """v with M v = z at grid points 1..T."""
        ...

    def dense(self) -> NDArray[np.float64]:
        """M as a matrix."""
        ...


def lifted_norm(model: LiftedModel) -> float:
    """sigma = ||M||_2: the largest eigenvalue of M^T M by Lanczos (ARPACK,
    from the deterministic start ones; matrix-free, the model's recursions or
    convolutions), to 1e-10; power iteration if ARPACK does not converge."""
    from scipy.sparse.linalg import ArpackError, LinearOperator, eigsh

    size = model.steps + 1
    if model.steps == 0:
        return 0.0
    if size <= 3:  # ARPACK needs k < size - 1: the dense norm
        return float(np.linalg.norm(model.dense(), ord=2))
    operator = LinearOperator(
        (size, size), matvec=lambda v: model.adjoint(model.apply(np.ravel(v))),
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
