"""A pace basis for the learned signal (issue 21, first step: the estimator).

Why: the plant runs in real time, so the input a task needs depends on its
pace. For dx/dt = f(x) + B u, y = C x following y_d(s(t)), the exact input is

    u*(t) = a(s) + r b(s),   a = -f(y_d / C) / B,  b = y_d'(s) / (C B),

with r = ds/dt the trial's phase rate: two signals on the s-grid weighted by
the rate, not one signal. A second-order plant (M y'' + D y' + K y + g(y) = u)
needs u* = a(s) + r b(s) + r^2 c(s) + (dr/dt) d(s). So the learned object is K
signals theta_k(s) and a basis phi(r, dr/dt) with phi_0 = 1:

    u(t) = sum_k phi_k(t) theta_k(s(t)).

The estimator (what Phi of eq. 22 becomes). Today's law is

    u_{i+1} = (1/(m+1)) sum_j u_{i-j} + sum_j beta_j L_{i-j}
            = mean_j v_j,   v_j = u_{i-j} + (m+1) beta_j L_{i-j}           (22-23)

the mean of the window's *corrected signals* v_j. With a basis, per grid point
s, theta(s) is the ridge regression of v_j(s) on phi_j(s) over the window,
the ridge on the non-constant terms only:

    theta = argmin  sum_j (v_j - phi_j^T theta)^2 + lambda |theta_{1..K-1}|^2

Solved centred: theta' = (Pc^T Pc + lambda I)^-1 Pc^T vc for the non-constant
terms (Pc, vc: phi and v minus their window means), theta_0 = mean(v) -
mean(phi')^T theta'. When every trial of the window had the nominal pace
(phi' = 0 for all: Table I's long runs of T_i = Td) theta' is 0 and theta_0 is
the window's mean computed as :func:`iteration_average` computes it: today's
eq. (22)-(23) to the last bit. The ridge also keeps theta' bounded when the
window's paces barely differ.

Pure NumPy (no Drake): this module fits and plays;
:class:`~scilc_drake.core.ilc.learning.PeriodVaryingILC` (``pace=``) learns
with it. The rate fed to the basis is the task's phase rate r = ds/dt of the
trial (:func:`trial_rates`), for every alignment: for stretch the grid is s,
for zero-fill the grid is t but the task still ran at r. The nominal rate r0
is 1 (the task at Td).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from scilc_drake.core.ilc.mapping import LearningGrid, _nonuniform, trial_length


@dataclass(frozen=True)
class PaceBasis:
    """A basis phi(r, dr/dt) of the phase rate, phi_0 = 1 first.

    Attributes:
        name: its scenario name (``pace_basis``).
        terms: the names of its terms, "1" first.
        features: (rate, rate_rate, nominal_rate) -> the non-constant terms,
            each an array of the rate's shape (the constant is added by
            :meth:`design`).
    """

    name: str
    terms: tuple[str, ...]
    features: Callable[[np.ndarray, np.ndarray, float], list[np.ndarray]]

    @property
    def size(self) -> int:
        """K, the number of learned signals."""
        return len(self.terms)

    def design(self, rate, rate_rate, nominal_rate: float) -> np.ndarray:
        """phi at each point: (..., K) from the rate r and dr/dt (same shape).

        Every non-constant term is zero at the nominal pace (r = r0, dr/dt = 0):
        the basis then plays theta_0 alone, today's single signal.
        """
        rate = np.asarray(rate, dtype=float)
        rate_rate = np.broadcast_to(np.asarray(rate_rate, dtype=float), rate.shape)
        columns = [np.ones_like(rate), *self.features(rate, rate_rate, nominal_rate)]
        return np.stack(columns, axis=-1)


PACE_BASES: dict[str, PaceBasis] = {
    # today's single signal (the default)
    "none": PaceBasis("none", ("1",), lambda r, rdot, r0: []),
    # first-order plants: u* = a(s) + r b(s)
    "rate": PaceBasis("rate", ("1", "r - r0"), lambda r, rdot, r0: [r - r0]),
    # second-order plants: + r^2 c(s) + (dr/dt) d(s)
    "rate2": PaceBasis(
        "rate2",
        ("1", "r - r0", "r^2 - r0^2", "dr/dt"),
        lambda r, rdot, r0: [r - r0, r * r - r0 * r0, rdot],
    ),
}


def pace_basis(name: str) -> PaceBasis:
    """The basis called ``name`` (ValueError naming the choices)."""
    try:
        return PACE_BASES[name]
    except KeyError:
        raise ValueError(
            f"unknown pace_basis {name!r}; choose one of {', '.join(PACE_BASES)}"
        ) from None


def fit_pace_signals(
    signal_history: np.ndarray,
    term_history: np.ndarray,
    learning_rates,
    design: np.ndarray,
    ridge: float,
) -> np.ndarray:
    """theta per grid point: the ridge regression of the window's corrected
    signals v_j = u_{i-j} + (m+1) beta_j L_{i-j} on the basis (see the module).
    The window is the law's memory, m + 1 trials.

    Args:
        signal_history: u_{i-j} on the grid, (m+1, N, dim) (what Phi averages).
        term_history: L_{i-j}, (m+1, N, dim).
        learning_rates: beta_0 .. beta_m.
        design: phi of each of those trials at each grid point, (m+1, N, K),
            phi_0 = 1 (:meth:`PaceBasis.design` of the rate each trial had).
        ridge: lambda >= 0 on the non-constant terms (0: plain least squares;
            a point where the window's paces do not determine the slopes then
            gets none, theta' = 0).
    Returns:
        theta, (K, N, dim). When every trial had the nominal pace, theta_0 is
        today's next signal to the last bit, Phi{u} + sum_j beta_j L_j
        (eq. 22-23, as :meth:`PeriodVaryingILC.update` computes it), and the
        other thetas are 0.
    """
    signals = np.asarray(signal_history, dtype=float)
    terms = np.asarray(term_history, dtype=float)
    design = np.asarray(design, dtype=float)
    rates = np.asarray(learning_rates, dtype=float)
    if signals.ndim != 3 or terms.shape != signals.shape or design.ndim != 3:
        raise ValueError(
            "signal and term histories must be (m+1, N, dim), design (m+1, N, K)"
        )
    window, points, dim = signals.shape
    if design.shape[:2] != (window, points) or rates.shape != (window,):
        raise ValueError(
            f"design {design.shape} and {rates.size} learning rates do not match "
            f"the histories {signals.shape}"
        )
    if not (np.isfinite(ridge) and ridge >= 0):
        raise ValueError(f"the ridge must be finite and >= 0, got {ridge}")
    if not np.all(design[..., 0] == 1.0):
        raise ValueError("the basis' first term must be the constant 1")
    size = design.shape[2]
    theta = np.zeros((size, points, dim))
    others = design[..., 1:]  # (W, N, K-1)
    if size == 1 or not others.any():  # every trial at the nominal pace
        # eq. (22)-(23) exactly as the core's update computes it
        # (iteration_average's mean: learning.py imports this module)
        theta[0] = signals.mean(axis=0) + np.tensordot(rates, terms, axes=1)
        return theta
    corrected = signals + (window * rates)[:, None, None] * terms  # v_j
    mean_v = corrected.mean(axis=0)  # (N, dim)
    mean_p = others.mean(axis=0)  # (N, K-1)
    pc = others - mean_p  # (W, N, K-1)
    vc = corrected - mean_v  # (W, N, dim)
    # per grid point: (Pc^T Pc + lambda I) theta' = Pc^T vc
    normal = np.einsum("wnk,wnl->nkl", pc, pc) + ridge * np.eye(size - 1)
    right = np.einsum("wnk,wnd->nkd", pc, vc)
    solvable = np.linalg.matrix_rank(normal) == size - 1  # (N,)
    slopes = np.zeros((points, size - 1, dim))
    if solvable.any():
        slopes[solvable] = np.linalg.solve(normal[solvable], right[solvable])
    theta[1:] = slopes.transpose(1, 0, 2)
    theta[0] = mean_v - np.einsum("nk,nkd->nd", mean_p, slopes)
    return theta


def play_pace(theta: np.ndarray, design: np.ndarray) -> np.ndarray:
    """u = sum_k phi_k theta_k at each grid point: theta (K, N, dim), design
    (N, K) -> (N, dim). At the nominal pace (phi = [1, 0, ...]) it is theta_0."""
    theta = np.asarray(theta, dtype=float)
    design = np.asarray(design, dtype=float)
    if design.shape != (theta.shape[1], theta.shape[0]):
        raise ValueError(
            f"design has shape {design.shape}, needs (N, K) = "
            f"{(theta.shape[1], theta.shape[0])}"
        )
    if theta.shape[0] == 1 or not design[:, 1:].any():
        return theta[0].copy()  # the nominal pace: the single signal itself
    return np.einsum("nk,knd->nd", design, theta)


def trial_rates(grid: LearningGrid, alignment, timing) -> tuple[np.ndarray, np.ndarray]:
    """The task's phase rate r = ds/dt and dr/dt at each grid point for a trial
    of ``timing`` (T_i: r = Td / T_i everywhere, dr/dt = 0; a TimeWarp: the
    warp's rate at the time the grid point stands for, s_i^-1(s) on an s-grid
    or t itself on zero-fill's time grid, and dr/dt = r dr/ds there)."""
    warp = _nonuniform(timing)
    points = grid.points
    if warp is None:
        rate = np.full(points.shape, grid.desired_period_s / trial_length(timing))
        return rate, np.zeros(points.shape)
    times = warp.time_of(points) if alignment.grid_is_phase else points
    rate = np.asarray(warp.rate(times), dtype=float).reshape(points.shape)
    if alignment.grid_is_phase:  # dr/dt = (dr/ds) (ds/dt)
        rate_rate = np.gradient(rate, grid.step_s) * rate
    else:  # the grid is t
        rate_rate = np.gradient(rate, grid.step_s)
    return rate, rate_rate
