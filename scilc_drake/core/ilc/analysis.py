"""Convergence analysis of a learning law for trials of varying length
(the lifted operators; pure NumPy/SciPy, no Drake).

The lifted system of one trial of N samples (step dt), relative degree 1:
y = H u with H the N x N lower-triangular Toeplitz matrix of the plant's
impulse response h_k = C A_d^k B_d (row i is y_{i+1}, column j is u_j; ZOH
discretisation, :func:`zoh_impulse_response`). A law u+ = u + L e gives the
error recursion e+ = (I - H L) e. With trials of varying length (Li & Xu
2015, "Lifted system framework for learning control with different trial
lengths"; Seel et al. 2016) a trial of N_k < N samples learns from its first
N_k errors only, L S_{N_k} with S_N = diag(1 (N times), 0, ...):

- **convergence in expectation** needs rho(I - H L diag(p)) < 1, p_t = Prob(
  N_k >= t) (:func:`expected_spectral_radius`);
- **monotonic convergence** (of ||e||_2, whatever lengths come) needs
  ||I - H L S_N||_2 <= 1 for every length N that can occur
  (:func:`worst_monotonic_norm`): a law monotone at full length need not be
  once trials are cut (the issue's counterexample, P = 2 / (s + 4), dt
  0.01 s, N on 180-300, the gradient law L = 2 H^T: 0.9998 at full length,
  1.0229 at N = 180 with this module's ZOH; the issue's 1.0243 came from a
  discretisation it did not state);
- the **frequency-domain** condition sup_w |Q(e^jw) (1 - L(e^jw) P(e^jw))|
  < 1 of the time-invariant view (:func:`frequency_peak`).

The lifted laws: P-type L = gamma I, D-type L = (gamma / dt) (I - shift)
(the paper's eq. 23 on a uniform grid, first differences), gradient L =
beta H^T (:func:`lifted_law`).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy.linalg import expm, toeplitz

# a frequency response: normalised frequencies w (rad/sample) -> complex values
FrequencyResponse = Callable[[np.ndarray], np.ndarray]

LIFTED_LAWS = ("p-type", "d-type", "gradient")


def zoh_impulse_response(
    A: ArrayLike, B: ArrayLike, C: ArrayLike, dt: float, samples: int
) -> np.ndarray:
    """h_k = C A_d^k B_d, k = 0 .. samples-1, of the ZOH discretisation of the
    SISO system dx/dt = A x + B u, y = C x at step ``dt`` (Van Loan's block
    exponential): y_{k+1} = sum_j h_{k-j} u_j."""
    A, B, C = (np.atleast_2d(np.asarray(m, dtype=float)) for m in (A, B, C))
    n = A.shape[0]
    if A.shape != (n, n) or B.shape != (n, 1) or C.shape != (1, n):
        raise ValueError(
            f"a SISO system needs A (n, n), B (n, 1), C (1, n); got {A.shape}, "
            f"{B.shape}, {C.shape}"
        )
    if not (np.isfinite(dt) and dt > 0) or int(samples) != samples or samples < 1:
        raise ValueError(f"dt must be positive and samples >= 1, got {dt}, {samples}")
    block = np.zeros((n + 1, n + 1))
    block[:n, :n], block[:n, n:] = A * dt, B * dt
    exponential = expm(block)
    a_d, b_d = exponential[:n, :n], exponential[:n, n:]
    response = np.empty(int(samples))
    state = b_d
    for k in range(int(samples)):
        response[k] = (C @ state)[0, 0]
        state = a_d @ state
    return response


def lifted_matrix(impulse_response: ArrayLike) -> np.ndarray:
    """H, the N x N lower-triangular Toeplitz matrix of h_0 .. h_{N-1}."""
    h = np.asarray(impulse_response, dtype=float)
    if h.ndim != 1 or h.size < 1:
        raise ValueError("the impulse response must be a non-empty 1-D array")
    lifted: np.ndarray = toeplitz(h, np.zeros(h.size))
    return lifted


def lifted_law(
    name: str, gain: float, lifted_plant: np.ndarray, dt: float
) -> np.ndarray:
    """L of a law on N samples: 'p-type' gamma I, 'd-type' (gamma / dt)
    (I - shift) (e_{t} - e_{t-1}, e_{-1} = 0), 'gradient' beta H^T."""
    n = lifted_plant.shape[0]
    if name == "p-type":
        return gain * np.eye(n)
    if name == "d-type":
        return (gain / dt) * (np.eye(n) - np.eye(n, k=-1))
    if name == "gradient":
        transposed: np.ndarray = gain * lifted_plant.T
        return transposed
    raise ValueError(f"law must be one of {', '.join(LIFTED_LAWS)}, got {name!r}")


def length_selector(samples: int, length: int) -> np.ndarray:
    """S_N: the diagonal 0/1 vector of a trial of ``length`` samples of N."""
    if not 0 <= length <= samples:
        raise ValueError(f"a trial length must be in [0, {samples}], got {length}")
    return (np.arange(samples) < length).astype(float)


def reach_probabilities(
    samples: int, lengths: Iterable[int], probabilities: ArrayLike | None = None
) -> np.ndarray:
    """p_t = Prob(N_k > t) for t = 0 .. N-1 (sample t is in a trial of N_k
    samples when t < N_k), from the lengths that can occur and their
    probabilities (equal when None)."""
    lengths = np.asarray(list(lengths), dtype=int)
    if lengths.size == 0 or lengths.min() < 0 or lengths.max() > samples:
        raise ValueError(f"lengths must lie in [0, {samples}]")
    weights = (
        np.full(lengths.size, 1.0 / lengths.size)
        if probabilities is None
        else np.asarray(probabilities, dtype=float)
    )
    if weights.shape != lengths.shape or weights.min() < 0:
        raise ValueError("one probability >= 0 per length")
    weights = weights / weights.sum()
    return np.array([weights[lengths > t].sum() for t in range(samples)])


def _causal(matrix: np.ndarray) -> bool:
    """Lower triangular (a causal law on a causal plant): its eigenvalues are
    its diagonal, exactly. A general eigensolver is not reliable there: the
    lifted operators of an LTI plant repeat one eigenvalue N times in a
    Jordan-like block, which perturbations of 1e-16 move by 1e-16^(1/N)."""
    return not np.triu(matrix, 1).any()


def expected_spectral_radius(
    lifted_plant: np.ndarray, law: np.ndarray, reach: ArrayLike
) -> float:
    """rho(I - H L diag(p)): below 1, the expected error converges."""
    operator = np.eye(lifted_plant.shape[0]) - lifted_plant @ law * np.asarray(reach)
    if _causal(operator):
        return float(np.max(np.abs(np.diag(operator))))
    return float(np.max(np.abs(np.linalg.eigvals(operator))))


def worst_monotonic_norm(
    lifted_plant: np.ndarray, law: np.ndarray, lengths: Iterable[int]
) -> tuple[float, int]:
    """(max over the lengths of ||I - H L S_N||_2, the length where it peaks):
    at most 1, ||e||_2 never grows whatever lengths come."""
    n = lifted_plant.shape[0]
    product = lifted_plant @ law
    worst, where = -np.inf, -1
    for length in lengths:
        norm = np.linalg.norm(
            np.eye(n) - product * length_selector(n, int(length)), ord=2
        )
        if norm > worst:
            worst, where = float(norm), int(length)
    return worst, where


def memory_frequency_factor(
    loop_gain: ArrayLike, learning_rates: ArrayLike, q: ArrayLike | None = None
) -> np.ndarray:
    """Per frequency, what the law with its memory leaves of that frequency
    each trial: the largest root modulus of z^(m+1) = Q sum_j (1/(m+1) -
    beta_j c) z^(m-j), c = L P there (eq. 22-23 on one frequency; m = 0:
    |Q (1 - beta_0 c)|)."""
    c = np.asarray(loop_gain, dtype=complex)
    rates = np.asarray(learning_rates, dtype=float)
    q_values = np.ones_like(c) if q is None else np.asarray(q, dtype=complex)
    window = rates.size
    if window == 1:
        factor: np.ndarray = np.abs(q_values * (1.0 - rates[0] * c))
        return factor
    factors = np.empty(c.size)
    for k in range(c.size):
        coefficients = q_values[k] * (1.0 / window - rates * c[k])
        factors[k] = np.max(np.abs(np.roots([1.0, *-coefficients])))
    return factors


def frequency_peak(
    impulse_response: ArrayLike,
    law_response: FrequencyResponse,
    dt: float,
    q_response: FrequencyResponse | None = None,
    points: int = 2048,
) -> tuple[float, float]:
    """(sup over w of |Q (1 - L P)|, its frequency in Hz) on [0, Nyquist]:
    P(e^jw) = sum_k h_k e^-jw(k+1) from the impulse response; ``law_response``
    and ``q_response`` map the normalised frequencies w (rad/sample) to L and
    Q (Q = 1 when None)."""
    curve = frequency_curve(impulse_response, law_response, dt, q_response, points)
    peak = int(np.argmax(curve["magnitude"]))
    return float(curve["magnitude"][peak]), float(curve["frequency_hz"][peak])


def frequency_curve(
    impulse_response: ArrayLike,
    law_response: FrequencyResponse,
    dt: float,
    q_response: FrequencyResponse | None = None,
    points: int = 2048,
    learning_rates: ArrayLike | None = None,
) -> dict[str, np.ndarray]:
    """|Q (1 - L P)| at ``points`` frequencies on [0, Nyquist] (see
    :func:`frequency_peak`): {"frequency_hz": [...], "magnitude": [...]};
    with ``learning_rates`` (beta_0 .. beta_m) the memory recursion's
    factor instead (:func:`memory_frequency_factor`)."""
    w = np.linspace(0.0, np.pi, points)
    gain = law_response(w) * plant_response(impulse_response, w)
    q = None if q_response is None else q_response(w)
    if learning_rates is not None:
        magnitude = memory_frequency_factor(gain, learning_rates, q)
    else:
        value = 1.0 - gain
        magnitude = np.abs(value if q is None else q * value)
    return {"frequency_hz": w / (2.0 * np.pi * dt), "magnitude": magnitude}


def plant_response(impulse_response: ArrayLike, w: np.ndarray) -> np.ndarray:
    """P(e^jw) = sum_k h_k e^-jw(k+1) (y_{k+1} = sum_j h_{k-j} u_j)."""
    h = np.asarray(impulse_response, dtype=float)
    response: np.ndarray = np.exp(-1j * np.outer(w, np.arange(1, h.size + 1))) @ h
    return response


def law_frequency_response(
    name: str, gain: float, impulse_response: ArrayLike, dt: float
) -> FrequencyResponse:
    """L(e^jw) of :func:`lifted_law`'s laws (the gradient's is beta P*)."""
    if name == "p-type":
        return lambda w: gain * np.ones_like(w, dtype=complex)
    if name == "d-type":
        return lambda w: (gain / dt) * (1.0 - np.exp(-1j * w))
    if name == "gradient":
        return lambda w: gain * np.conj(plant_response(impulse_response, w))
    raise ValueError(f"law must be one of {', '.join(LIFTED_LAWS)}, got {name!r}")


def analyze_law(
    A: ArrayLike,
    B: ArrayLike,
    C: ArrayLike,
    *,
    grid_step_s: float,
    desired_period_s: float,
    periods_s: Iterable[float],
    law: str,
    gain: float,
    alignment: str = "stretch",
) -> dict[str, Any]:
    """The convergence figures of a lifted law on the learning grid for the
    trials' periods ``periods_s`` (samples of their distribution), for the
    SISO model (A, B, C):

    - ``stretch``: every trial fills the s-grid; trial i's model is the
      nominal one re-timed to its pace (ZOH at dt = grid step / r, r = Td /
      T_i): e+ = (I - H_r L) e. Expected operator: the mean over the trials
      of I - H_r L; monotonic: the worst ||I - H_r L||.
    - ``zero-fill``: the grid is time; a trial of T_i fills its first
      round(T_i / step) + 1 points (at most all): e+ = (I - H L S_N) e.

    Returns ``expected_spectral_radius``, ``worst_monotonic_norm``,
    ``worst_length_s`` (the period where it peaks), ``frequency_peak`` and
    ``frequency_peak_hz`` (of the nominal model and law).
    """
    if alignment not in ("stretch", "zero-fill"):
        raise ValueError(f"alignment must be stretch or zero-fill, got {alignment!r}")
    periods = np.asarray(list(periods_s), dtype=float)
    if periods.size == 0 or not np.all(np.isfinite(periods)) or periods.min() <= 0:
        raise ValueError("periods must be positive numbers")
    samples = int(round(desired_period_s / grid_step_s)) + 1
    nominal = zoh_impulse_response(A, B, C, grid_step_s, samples)
    lifted = lifted_matrix(nominal)
    lifted_l = lifted_law(law, gain, lifted, grid_step_s)
    identity = np.eye(samples)
    if alignment == "stretch":
        operators = {}
        for period in np.unique(periods):
            rate = desired_period_s / period
            plant = lifted_matrix(
                zoh_impulse_response(A, B, C, grid_step_s / rate, samples)
            )
            operators[float(period)] = identity - plant @ lifted_l
        counts = {float(p): int(np.sum(periods == p)) for p in np.unique(periods)}
        expected = sum(counts[p] * op for p, op in operators.items()) / periods.size
        radius = float(np.max(np.abs(np.linalg.eigvals(expected))))
        norms = {p: float(np.linalg.norm(op, ord=2)) for p, op in operators.items()}
        worst_period = max(norms, key=norms.__getitem__)
        worst = norms[worst_period]
    else:
        lengths = np.minimum(np.round(periods / grid_step_s).astype(int) + 1, samples)
        reach = reach_probabilities(samples, lengths)
        radius = expected_spectral_radius(lifted, lifted_l, reach)
        worst, length = worst_monotonic_norm(lifted, lifted_l, np.unique(lengths))
        worst_period = float(periods[np.argmax(lengths == length)])
    peak, peak_hz = frequency_peak(
        nominal, law_frequency_response(law, gain, nominal, grid_step_s), grid_step_s
    )
    return {
        "expected_spectral_radius": radius,
        "worst_monotonic_norm": worst,
        "worst_length_s": worst_period,
        "frequency_peak": peak,
        "frequency_peak_hz": peak_hz,
    }


def memory_law_blocks(
    lifted_plant: np.ndarray,
    law: np.ndarray,
    learning_rates: ArrayLike,
    reach: ArrayLike | None = None,
) -> list[np.ndarray]:
    """The paper's law with memory, eq. (22)-(23), on a lifted model: with
    e_k = y_d - H u_k the update u_{i+1} = (1/(m+1)) sum_j u_{i-j} + sum_j
    beta_j L e_{i-j} gives the error recursion

        e_{i+1} = sum_j M_j e_{i-j},   M_j = I / (m+1) - beta_j H L diag(p)

    (``reach`` p: the trials' lengths in expectation, :func:`reach_probabilities`;
    None: every trial full). Returns M_0 .. M_m; bound (24) is sum_j ||M_j||
    with C B for H L."""
    rates = np.asarray(learning_rates, dtype=float)
    n = lifted_plant.shape[0]
    product = lifted_plant @ law
    if reach is not None:
        product = product * np.asarray(reach, dtype=float)
    window = rates.size
    return [np.eye(n) / window - beta * product for beta in rates]


def memory_law_radius(blocks: Sequence[np.ndarray]) -> float:
    """The spectral radius of the recursion e_{i+1} = sum_j M_j e_{i-j} (its
    block companion matrix): below 1, the error converges (in expectation
    when the blocks were built with the lengths' reach)."""
    window = len(blocks)
    n = blocks[0].shape[0]
    if all(_causal(block) for block in blocks):  # per sample: the roots of
        # z^(m+1) = sum_j (M_j)_tt z^(m-j), exactly (see _causal)
        diagonals = np.array([np.diag(block) for block in blocks])  # (m+1, N)
        return float(
            max(
                np.max(np.abs(np.roots([1.0, *-column])))
                for column in np.unique(diagonals.T, axis=0)
            )
        )
    companion = np.zeros((window * n, window * n))
    companion[:n, :] = np.hstack(blocks)
    companion[n:, :-n] = np.eye((window - 1) * n)
    return float(np.max(np.abs(np.linalg.eigvals(companion))))


def memory_law_norm_bound(blocks: Sequence[np.ndarray]) -> float:
    """sum_j ||M_j||_2: bound (24) on the lifted model (below 1: the error's
    largest norm over the window shrinks every iteration)."""
    return float(sum(np.linalg.norm(block, ord=2) for block in blocks))


def scalar_zoh_input_gain(a: ArrayLike, b: ArrayLike, dt: float) -> np.ndarray:
    """B_d = (e^(a dt) - 1) / a b of scalar steps dx/dt = a x + b u held over
    ``dt`` (elementwise; b dt (1 + a dt / 2) where a dt is below 1e-8).
    C B_d is the lifted model's diagonal: what a causal law's spectrum sees."""
    a_dt = np.asarray(a, dtype=float) * dt
    factor = np.where(
        np.abs(a_dt) > 1e-8,
        np.expm1(a_dt) / np.where(a_dt == 0.0, 1.0, a_dt),
        1.0 + 0.5 * a_dt,
    )
    gain: np.ndarray = factor * np.asarray(b, dtype=float) * dt
    return gain


def ltv_lifted_matrix(
    A_sequence: ArrayLike, B_sequence: ArrayLike, C_sequence: ArrayLike, dt: float
) -> np.ndarray:
    """H of a linear time-varying SISO model held constant over each step
    (ZOH): x_{k+1} = A_d,k x_k + B_d,k u_k, y_{k+1} = C_{k+1} x_{k+1}, with
    A_d,k, B_d,k the step's exact discretisation of (A_k, B_k). Row i is
    y_{i+1}, column j u_j: H[i, j] = C_{i+1} A_d,i ... A_d,j+1 B_d,j.

    A_sequence (N, n, n), B_sequence (N, n, 1), C_sequence (N + 1, 1, n):
    the model at the samples (the linearisation along a trajectory)."""
    A_seq = np.asarray(A_sequence, dtype=float)
    B_seq = np.asarray(B_sequence, dtype=float)
    C_seq = np.asarray(C_sequence, dtype=float)
    steps, n = A_seq.shape[0], A_seq.shape[1]
    if (
        A_seq.shape != (steps, n, n)
        or B_seq.shape != (steps, n, 1)
        or C_seq.shape != (steps + 1, 1, n)
    ):
        raise ValueError(
            "A (N, n, n), B (N, n, 1) and C (N + 1, 1, n) are needed, got "
            f"{A_seq.shape}, {B_seq.shape}, {C_seq.shape}"
        )
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be positive, got {dt}")
    lifted = np.zeros((steps, steps))
    if n == 1:  # scalar state: B_d = (e^(a dt) - 1) / a b; Phi = exp(dt sum A)
        b_d = scalar_zoh_input_gain(A_seq[:, 0, 0], B_seq[:, 0, 0], dt)[:, None, None]
        logs = np.concatenate([[0.0], np.cumsum(A_seq[:, 0, 0] * dt)])  # S_k
        # H[i, j] = C_{i+1} exp(dt (sum_{k=j+1..i} A_k)) B_d,j
        exponent = logs[1:, None] - logs[None, 1:]  # S_{i+1} - S_{j+1}
        lower = np.tril(np.ones((steps, steps), dtype=bool))
        lifted[lower] = (
            C_seq[1:, 0, 0][:, None] * np.exp(np.where(lower, exponent, 0.0))
            * b_d[:, 0, 0][None, :]
        )[lower]  # fmt: skip
        return lifted
    a_d = np.empty_like(A_seq)
    b_d = np.empty_like(B_seq)
    for k in range(steps):
        block = np.zeros((n + 1, n + 1))
        block[:n, :n], block[:n, n:] = A_seq[k] * dt, B_seq[k] * dt
        exponential = expm(block)
        a_d[k], b_d[k] = exponential[:n, :n], exponential[:n, n:]
    for j in range(steps):
        state = b_d[j]
        for i in range(j, steps):
            lifted[i, j] = (C_seq[i + 1] @ state)[0, 0]
            if i + 1 < steps:
                state = a_d[i + 1] @ state
    return lifted
