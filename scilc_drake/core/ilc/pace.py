"""A pace basis for the learned signal (its estimator; the learner plays it).

Why: the plant runs in real time, so the input a task needs depends on its
pace. For dx/dt = f(x) + B u, y = C x following y_d(s(t)), the exact input is

    u*(t) = a(s) + r b(s),   a = -f(y_d / C) / B,  b = y_d'(s) / (C B),

with r = ds/dt the trial's phase rate: two signals on the s-grid weighted by
the rate, not one signal. A second-order plant (M y'' + D y' + K y + g(y) = u)
needs u* = a(s) + r b(s) + r^2 c(s) + (dr/dt) d(s). So the learned object is K
signals theta_k(s) and a basis phi(r, dr/dt) with phi_0 = 1:

    u(t) = sum_k phi_k(t) theta_k(s(t)).

The estimator (what Phi of eq. 22 becomes). Today's law is

    u_{i+1} = (1/(m+1)) sum_j u_{i-j} + sum_j beta_j L_{i-j}          (22-23)

an average of the window's signals plus its learning terms. With a basis,
each trial j of the window (j = 0..m) played with the signals theta_j at its
pace phi_j, and says how the signal at *its* pace should move: its
innovation

    d_j = (u_j - phi_j^T theta_j) + (m+1) beta_j L_j,

the learning term plus whatever the trial played other than phi_j^T theta_j
(a predicted period, the online phase estimate: u_j is what was played, as
Phi averages it today). The update averages the window's thetas, as Phi
averages its signals, and adds the ridge regression of the innovations on
the basis, per grid point s, the ridge on the non-constant terms only::

    theta_{i+1} = (1/(m+1)) sum_j theta_j + delta,
    delta = argmin sum_j (d_j - phi_j^T delta)^2 + lambda |delta_{1..K-1}|^2.

Solved centred: delta' = (Pc^T Pc + lambda I)^-1 Pc^T dc for the non-constant
terms (Pc, dc: phi and d minus their window means), delta_0 = mean(d) -
mean(phi')^T delta'. Why the innovations and not the signals themselves: the
window's thetas differ (they are learning), and a regression of the signals
u_j on the paces reads those differences as the pace's effect, amplified by
1 / (the paces' spread) where the paces barely differ; under a warp inside
the trial the rate crosses the nominal one somewhere, and that point's slope
blew up (measured: Simulation I, warp 0.3, oracle phase, 40 iterations: a
tail of 0.61 of iteration 1, worse than one signal's 0.33, against 0.0065
with the innovations). The ridge (lambda, in
units of rate^2 for the rate term; default 1e-3, a rate spread of ~0.03
over the window) keeps delta' small where the window's paces barely
determine it; a term with no spread at all (dr/dt under uniform paces)
gets the least-norm solution, 0 along it.

The first trials. Before the first trial the window holds m copies of u_1
and zero learning terms (eq. 23's convention). They carry no pace: the fit
uses the trials that ran, and scales the result by their share of the
window, as their zero terms scale eq. (23)'s first steps; slopes start once
K trials have run. (Read as trials at the nominal pace with nothing to
learn, they made the first real trial's whole correction a slope: up to
(m+1) beta_0 L at the next trial, the wrong way when its pace crossed Td;
measured, Simulation I under warp 0.3: 1.5-3.0 times iteration 1's error at
iteration 2.)

When every trial of the window had the nominal pace (phi' = 0 for all:
Table I's long runs of T_i = Td) delta' = 0, the slopes keep their window
mean, and theta_0 is computed as :func:`iteration_average` and eq. (23)
compute it: today's law to the last bit.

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
from numpy.typing import ArrayLike

from scilc_drake.core.ilc.mapping import (
    Alignment,
    LearningGrid,
    TrialTiming,
    nonuniform_warp,
    trial_length,
)

# lambda of the fit (rate^2): a spread of the window's rates of ~0.03 (sqrt)
# determines a slope; below it the ridge holds the slopes (see the module)
DEFAULT_PACE_RIDGE = 1e-3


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

    def design(
        self, rate: ArrayLike, rate_rate: ArrayLike, nominal_rate: float
    ) -> np.ndarray:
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
    learning_rates: ArrayLike,
    design: np.ndarray,
    ridge: float,
    theta_history: np.ndarray,
    real_trials: int | None = None,
) -> np.ndarray:
    """The next thetas: the window's mean theta plus the ridge regression of its
    innovations d_j = u_j - phi_j^T theta_j + (m+1) beta_j L_j on the basis (see
    the module). The window is the law's memory, m + 1 trials.

    Args:
        signal_history: u_j on the grid, what each trial of the window played
            (m+1, N, dim) (what Phi averages).
        term_history: L_j, (m+1, N, dim).
        learning_rates: beta_0 .. beta_m.
        design: phi of each of those trials at each grid point, (m+1, N, K),
            phi_0 = 1 (:meth:`PaceBasis.design` of the rate each trial had).
        ridge: lambda >= 0 on the non-constant terms (0: plain least squares;
            a point where the window's paces do not determine the slopes then
            keeps their window mean).
        theta_history: theta_j, the signals each trial of the window played
            with, (m+1, K, N, dim).
        real_trials: how many of the window's trials ran ([0] the newest;
            None: all). The others are the m copies of u_1 before the first
            trial: innovation 0 at every pace, they carry no pace and count
            only in the step size, as their zero learning terms do in eq. (23).
    Returns:
        theta, (K, N, dim). When every trial had the nominal pace, theta_0 is
        today's next signal to the last bit, Phi{u} + sum_j beta_j L_j
        (eq. 22-23, as :meth:`PeriodVaryingILC.update` computes it), and the
        other thetas their window mean.
    """
    signals, terms, design, thetas, rates = (
        np.asarray(values, dtype=float)
        for values in (
            signal_history, term_history, design, theta_history, learning_rates
        )
    )  # fmt: skip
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
    size = design.shape[2]
    if thetas.shape != (window, size, points, dim):
        raise ValueError(
            f"theta history has shape {thetas.shape}, needs (m+1, K, N, dim) = "
            f"{(window, size, points, dim)}"
        )
    if not (np.isfinite(ridge) and ridge >= 0):
        raise ValueError(f"the ridge must be finite and >= 0, got {ridge}")
    if not np.all(design[..., 0] == 1.0):
        raise ValueError("the basis' first term must be the constant 1")
    theta: np.ndarray = thetas.mean(axis=0)  # Phi on the thetas (eq. 22)
    others = design[..., 1:]  # (W, N, K-1)
    if size == 1 or not others.any():  # every trial at the nominal pace
        # eq. (22)-(23) exactly as the core's update computes it
        # (iteration_average's mean: learning.py imports this module)
        theta[0] = signals.mean(axis=0) + np.tensordot(rates, terms, axes=1)
        return theta
    real = window if real_trials is None else int(real_trials)
    if not 1 <= real <= window:
        raise ValueError(f"real_trials must be in [1, {window}], got {real_trials}")
    modelled = np.einsum("wnk,wknd->wnd", design, thetas)  # phi_j^T theta_j
    innovations = signals - modelled + (window * rates)[:, None, None] * terms
    # the fit on the trials that ran, scaled by their share of the window: the
    # copies before the first trial add innovation 0 at every pace
    innovations, others = innovations[:real], others[:real]
    mean_d = innovations.mean(axis=0)  # (N, dim)
    mean_p = others.mean(axis=0)  # (N, K-1)
    slopes = np.zeros((points, size - 1, dim))
    if real >= size:  # K trials determine K - 1 slopes and the mean
        pc = others - mean_p  # (R, N, K-1)
        dc = innovations - mean_d  # (R, N, dim)
        # per grid point: (Pc^T Pc + lambda I) delta' = Pc^T dc
        normal = np.einsum("wnk,wnl->nkl", pc, pc) + ridge * np.eye(size - 1)
        right = np.einsum("wnk,wnd->nkd", pc, dc)
        solvable = np.linalg.matrix_rank(normal) == size - 1  # (N,)
        if solvable.any():
            slopes[solvable] = np.linalg.solve(normal[solvable], right[solvable])
        if not solvable.all():  # a term without spread (dr/dt at uniform
            # paces): the least-norm solution, 0 along what it cannot tell
            slopes[~solvable] = np.linalg.pinv(normal[~solvable]) @ right[~solvable]
    share = real / window
    theta[1:] += share * slopes.transpose(1, 0, 2)
    theta[0] += share * (mean_d - np.einsum("nk,nkd->nd", mean_p, slopes))
    return theta


def check_pace_state(
    pace_history: np.ndarray | None, pace_design: np.ndarray | None
) -> None:
    """ValueError unless a state's pace arrays are what the fit needs: both
    present, finite, and the design's first term the constant 1 (a loaded
    checkpoint or learning state, checked before it is learned from)."""
    for name, array in (("pace_history", pace_history), ("pace_design", pace_design)):
        if array is None:
            raise ValueError(f"{name} is missing")
        if not np.all(np.isfinite(array)):
            raise ValueError(f"{name} holds a value that is not finite")
    if not np.all(np.asarray(pace_design)[..., 0] == 1.0):
        raise ValueError("pace_design's first term is not the constant 1")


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
        nominal: np.ndarray = theta[0].copy()  # the single signal itself
        return nominal
    played: np.ndarray = np.einsum("nk,knd->nd", design, theta)
    return played


def trial_rates(
    grid: LearningGrid, alignment: Alignment, timing: TrialTiming
) -> tuple[np.ndarray, np.ndarray]:
    """The task's phase rate r = ds/dt and dr/dt at each grid point for a trial
    of ``timing`` (T_i: r = Td / T_i everywhere, dr/dt = 0; a TimeWarp: the
    warp's rate at the time the grid point stands for, s_i^-1(s) on an s-grid
    or t itself on zero-fill's time grid, and its dr/dt there)."""
    warp = nonuniform_warp(timing)
    points = grid.points
    if warp is None:
        rate = np.full(points.shape, grid.desired_period_s / trial_length(timing))
        return rate, np.zeros(points.shape)
    times = warp.time_of(points) if alignment.grid_is_phase else points
    rate = np.asarray(warp.rate(times), dtype=float).reshape(points.shape)
    rate_rate = np.asarray(warp.rate_rate(times), dtype=float).reshape(points.shape)
    return rate, rate_rate
