"""A channel of the model-based laws' learning model as an impulse response
identified from logged trials (:func:`identify_impulse_response`,
:class:`FirChannel`), and its lifted form on a trial (:class:`DiscreteFir`):
the operations of :class:`~scilc_drake.core.ilc.state_space.DiscreteChannel`
by convolutions (FFT for long ones) and a banded Cholesky solve. The laws:
:mod:`~scilc_drake.core.ilc.model_laws`.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from scilc_drake.core.ilc.state_space import MIN_RELATIVE_MARKOV, lifted_norm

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

    impulse_response: NDArray[np.float64]  # an array-like, held as floats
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
    the operations of :class:`~scilc_drake.core.ilc.state_space.DiscreteChannel`
    by convolutions and a banded solve (scipy.linalg.solveh_banded: O(T K^2))."""

    taps: NDArray[np.float64]
    steps: int

    def scaled(self, factor: float) -> DiscreteFir:
        return DiscreteFir(self.taps * factor, self.steps)

    def apply(self, v: ArrayLike) -> NDArray[np.float64]:
        out = np.zeros(self.steps + 1)
        if self.steps:
            out[1:] = _convolve(np.asarray(v, float)[:-1], self.taps)[: self.steps]
        return out

    def adjoint(self, w: ArrayLike) -> NDArray[np.float64]:
        out = np.zeros(self.steps + 1)
        if self.steps:
            reverse = np.asarray(w, float)[1:][::-1]
            out[:-1] = _convolve(reverse, self.taps)[: self.steps][::-1]
        return out

    def norm(self) -> float:
        """||M||_2 (:func:`~scilc_drake.core.ilc.state_space.lifted_norm`: Lanczos
        on the convolutions)."""
        return lifted_norm(self)

    def dense(self) -> NDArray[np.float64]:
        """The lifted M, (T+1) x (T+1): lower triangular Toeplitz of h."""
        size = self.steps + 1
        lifted = np.zeros((size, size))
        rows, cols = np.tril_indices(size, -1)
        lag = rows - cols - 1
        inside = lag < self.taps.size
        lifted[rows[inside], cols[inside]] = self.taps[lag[inside]]
        return lifted

    def norm_optimal(self, z: ArrayLike, input_weight: float) -> NDArray[np.float64]:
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

    def invert(self, z: ArrayLike) -> NDArray[np.float64]:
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


def _convolve(
    signal: NDArray[np.float64], taps: NDArray[np.float64]
) -> NDArray[np.float64]:
    """The full convolution: direct for short responses, overlap-add FFT
    (scipy.signal.oaconvolve, O(N log K)) for long ones."""
    if taps.size <= DIRECT_CONVOLUTION_TAPS or signal.size <= DIRECT_CONVOLUTION_TAPS:
        return np.convolve(signal, taps)
    from scipy.signal import oaconvolve

    convolved: NDArray[np.float64] = oaconvolve(signal, taps)
    return convolved


def identify_impulse_response(
    inputs: NDArray[np.float64],
    signals: NDArray[np.float64],
    taps: int,
    ridge: float = 1e-9,
) -> tuple[NDArray[np.float64], float]:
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

    def pairs() -> Iterator[tuple[NDArray[np.float64], NDArray[np.float64]]]:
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
    impulse = np.asarray(
        np.linalg.solve(normal + ridge * scale * np.eye(taps), moment), dtype=float
    )
    energy = residual = 0.0  # computed from the rows (not from the normal
    for lagged, target in pairs():  # equations: that cancels to ~1e-8)
        energy += float(target @ target)
        error = target - lagged @ impulse
        residual += float(error @ error)
    relative = float(np.sqrt(residual / energy)) if energy > 0 else 0.0
    return impulse, relative
