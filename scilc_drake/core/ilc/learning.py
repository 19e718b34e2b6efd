"""The iteration-average operator, the learning laws and the convergence bound.

A period-varying ILC is three values put together (cf. IterativeLearningControl2.jl):
a :class:`LearningGrid`, an alignment (``StretchCompress`` or ``ZeroFill``) and a
learning law. :class:`PeriodVaryingILC` combines them; its state is a plain
:class:`LearningState` of NumPy arrays, so a user drives it by hand on logged
trials, and the Drake learner keeps the same arrays in its Context.

The law, for either alignment (sigma is s for stretch, t for zero-fill):

    u_{i+1}(sigma) = Phi{u_i}(sigma) + sum_{j=0}^{m} beta_j L_{i-j}(sigma)   eq. (23)

where Phi averages the last m+1 signals (eq. 22) and L_k is trial k's *learning
term*, which the law computes from trial k's aligned learning signal z_k:
the laws (:mod:`scilc_drake.core.ilc.laws`, one registry ``LAWS``) give it:
``DTypeLaw`` L = Gamma dz/dsigma (eq. 23 / 27), ``ImpedanceInverseLaw`` the
estimate of e' from eq. (13).

Over the first m iterations fewer than m+1 signals exist. Decision: the history
starts as m+1 copies of the initial signal u_1 and m+1 zero learning terms, i.e.
u_{1-m} = ... = u_0 = u_1 and L_{1-m} = ... = L_0 = 0. The recursion is then the
same linear recursion from the first update on, the one bound (24) is about.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Protocol, cast, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike

from scilc_drake.core.ilc.mapping import (
    Alignment,
    EstimatesTiming,
    LearningGrid,
    TrialTiming,
    as_2d,
    nonuniform_warp,
    trial_length,
)
from scilc_drake.core.ilc.pace import (
    DEFAULT_PACE_RIDGE,
    PaceBasis,
    fit_pace_signals,
    play_pace,
    trial_rates,
)
from scilc_drake.core.ilc.phase import resample_trial


def iteration_average(signal_history: np.ndarray) -> np.ndarray:
    """Phi of eq. (22): the mean of the last m+1 signals (axis 0 of the history)."""
    signal_history = np.asarray(signal_history, dtype=float)
    if signal_history.ndim < 1 or signal_history.shape[0] < 1:
        raise ValueError("the history must hold at least one signal")
    average: np.ndarray = signal_history.mean(axis=0)
    return average


def check_learning_rates(learning_rates: ArrayLike) -> tuple[float, ...]:
    """The learning rates beta_0..beta_m as a tuple of floats; ValueError
    unless there is at least one and each is finite and >= 0."""
    rates = tuple(float(b) for b in np.atleast_1d(learning_rates))
    if len(rates) < 1:
        raise ValueError("beta needs at least one learning rate (m + 1 >= 1)")
    if not all(np.isfinite(b) and b >= 0 for b in rates):
        raise ValueError(f"learning rates beta_j must be finite and >= 0, got {rates}")
    return rates


def convergence_bound(learning_rates: ArrayLike, CB: ArrayLike) -> float:
    """Bound (24): sum_j || I/(m+1) - beta_j C B ||, induced 2-norm.

    Args:
        learning_rates: beta_0 .. beta_m.
        CB: the product C B, a scalar or a square matrix (for a law with a learning
            gain Gamma, pass Gamma C B).
    Returns:
        The bound; the paper's condition for convergence is that it is below 1.
    """
    rates = check_learning_rates(learning_rates)
    CB = np.atleast_2d(np.asarray(CB, dtype=float))
    if CB.shape[0] != CB.shape[1]:
        raise ValueError(f"C B must be square, got shape {CB.shape}")
    identity = np.eye(CB.shape[0])
    m_plus_1 = len(rates)
    return float(
        sum(np.linalg.norm(identity / m_plus_1 - b * CB, ord=2) for b in rates)
    )


def valid_prefix_length(valid: ArrayLike) -> int:
    """How many grid points a trial reached: its ``valid`` mask's length of
    leading True; ValueError unless the valid points form that prefix."""
    valid = np.asarray(valid, dtype=bool)
    count = int(np.argmin(valid)) if not valid.all() else valid.size
    if valid[count:].any():
        raise ValueError("the valid grid points must form a prefix of the grid")
    return count


def grid_derivative(
    grid: LearningGrid,
    values: np.ndarray,
    valid: np.ndarray,
    filter_cutoff: float | None = None,
) -> np.ndarray:
    """d/dsigma of a grid signal over its valid prefix; zero where there is no data.

    Second-order central differences (one-sided second order at the ends). With
    ``filter_cutoff`` (in cycles per grid unit, i.e. Hz for a grid in seconds) the
    signal first goes through a zero-phase 2nd-order Butterworth (a Q-filter), which
    tames the noise amplification of differentiating measured data.
    """
    values, was_1d = as_2d(values)
    count = valid_prefix_length(valid)
    derivative = np.zeros_like(values)
    if count >= 3:
        segment = values[:count]
        if filter_cutoff is not None:
            segment = zero_phase_lowpass(segment, grid.step_s, filter_cutoff)
        derivative[:count] = np.gradient(segment, grid.step_s, axis=0, edge_order=2)
    return derivative[:, 0] if was_1d else derivative


# Below this fraction of the Nyquist rate the filter's design is singular in
# floating point (butter(2, 1e-10): lfilter_zi's "Singular matrix"; at 1e-8 its
# output already drifts): such a cutoff is refused, not computed wrongly.
MIN_CUTOFF_FRACTION_OF_NYQUIST = 1e-6


def filter_cutoff_range(step: float) -> tuple[float, float]:
    """The (lowest, highest) low-pass cutoff a grid of ``step`` takes (both
    exclusive at the top: the Nyquist rate 1 / (2 step))."""
    nyquist = 0.5 / step
    return MIN_CUTOFF_FRACTION_OF_NYQUIST * nyquist, nyquist


def check_filter_cutoff(cutoff: float, step: float) -> None:
    """Raises ValueError unless ``cutoff`` is in :func:`filter_cutoff_range`."""
    lowest, nyquist = filter_cutoff_range(step)
    if not (np.isfinite(cutoff) and lowest <= cutoff < nyquist):
        raise ValueError(
            f"filter cutoff must be in [{lowest:.3g}, {nyquist:.6g}) Hz (from 1e-6 "
            f"of the grid's Nyquist frequency 1/(2 grid step) = {nyquist:.6g} Hz "
            f"to below it), got {cutoff}"
        )


def zero_phase_lowpass(values: np.ndarray, step: float, cutoff: float) -> np.ndarray:
    """A zero-phase (forward-backward) 2nd-order Butterworth low-pass, per column."""
    from scipy import signal as scipy_signal  # lazy: scipy.signal costs ~1 s to import

    check_filter_cutoff(cutoff, step)
    b, a = scipy_signal.butter(2, cutoff, fs=1.0 / step)
    padlen = min(3 * max(len(a), len(b)), values.shape[0] - 1)
    filtered: np.ndarray = scipy_signal.filtfilt(b, a, values, axis=0, padlen=padlen)
    return filtered


@dataclass(frozen=True)
class LearningState:
    """What a period-varying ILC remembers, as plain arrays.

    Attributes:
        signal_history: (m+1, N, dim); [0] is the signal the next trial plays,
            [j] the one j trials before it.
        term_history: (m+1, N, dim); [j] is the learning term of the trial j
            trials before the next one (zeros before the first trial).
        iteration: how many trials have been learned from.
        phase_template: (N, dim) the phase signal as a function of the phase,
            for the ``phase`` alignment and the online phase estimate; given
            (Simulation I: y_d) or taken from the first trial with a phase
            signal (put on the grid at its uniform pace: it fixes the phase's
            origin). None when nothing needs it.
        trial_warp: the warp coefficients b_k the ``phase`` alignment estimated
            for the last trial (empty: the uniform pace).
        pace_history: with a pace basis (:mod:`scilc_drake.core.ilc.pace`):
            the thetas of the window, (m+1, K, N, dim): [0] the next trial's K
            signals (``next_signal`` is theta_0, what it plays at the nominal
            pace), [j] those of the trial j trials before it (as
            ``signal_history``); None without a basis.
        pace_design: with a pace basis: phi of each trial of the window at
            each grid point, (m+1, N, K), [j] the trial j trials before the
            next one (as ``term_history``); the trials before the first are
            at the nominal pace.
    """

    signal_history: np.ndarray
    term_history: np.ndarray
    iteration: int = 0
    phase_template: np.ndarray | None = None
    trial_warp: tuple[float, ...] = ()
    pace_history: np.ndarray | None = None
    pace_design: np.ndarray | None = None

    @property
    def next_signal(self) -> np.ndarray:
        """The grid signal the next trial plays, (N, dim)."""
        signal: np.ndarray = self.signal_history[0]
        return signal

    @property
    def pace_signals(self) -> np.ndarray | None:
        """theta, the next trial's K signals (K, N, dim); None without a basis."""
        return None if self.pace_history is None else self.pace_history[0]


@runtime_checkable
class Law(Protocol):
    """What :class:`~scilc_drake.core.ilc.learning.PeriodVaryingILC` asks of a law."""

    @property
    def learning_rates(self) -> tuple[float, ...]:
        """The learning rates beta_0 .. beta_m (read-only, as a frozen law's field)."""

    @property
    def memory(self) -> int:
        """m: the law uses the last m + 1 trials."""

    def learning_term(
        self,
        grid: LearningGrid,
        aligned_signal: np.ndarray,
        valid: np.ndarray,
        grid_rate: np.ndarray | float,
    ) -> np.ndarray:
        """L_k on the grid from z_k (zero where ``valid`` is False); ``grid_rate``
        is dsigma/dt of the trial (Td / T_k for stretch, 1 for zero-fill; at
        each grid point, (N, 1), for a trial's phase map)."""

    def bound(self, CB: ArrayLike) -> float:
        """Bound (24) for this law and a plant's C B (< 1: it converges)."""


@dataclass(frozen=True)
class Playback:
    """How a trial's signal was played when not as meant (at T_i, mapped by the
    alignment); :meth:`PeriodVaryingILC.update` averages what was played.

    Attributes:
        period_s: the timing it was played at, when not the trial's own: a
            period (a prediction of T_i) or the phase map the robot knew (a
            TimeWarp); None: T_i.
        signal: what it played, at the trial's sample times (the online phase
            estimate plays the signal at its own phase); None: not sampled.
    """

    period_s: TrialTiming | None = None
    signal: np.ndarray | None = None


@dataclass(frozen=True)
class PeriodVaryingILC:
    """ILC for trials of varying length: grid + alignment + law.

    Args:
        grid: the learning grid on [0, Td].
        alignment: ``StretchCompress()`` (the paper) or ``ZeroFill()``.
        law: a :class:`~scilc_drake.core.ilc.laws.Law` (``learning_rates``,
            ``memory``, ``learning_term``, ``bound``).
        q_filter_cutoff: the standard ILC remedy for noise, a Q-filter: a
            zero-phase low-pass (2nd-order Butterworth, forward and backward)
            on every updated signal, u_{i+1} = Q(Phi{u_i} + sum beta_j L_{i-j}),
            cutoff in cycles per grid unit (Hz on an s-grid in seconds). None
            (the paper) filters nothing. Its gain at the cutoff is 1/2 (the
            Butterworth's 1/sqrt(2), twice).
        pace: a pace basis (:class:`~scilc_drake.core.ilc.pace.PaceBasis`):
            the learned object becomes K signals theta_k(s), fitted over the
            law's window by :func:`~scilc_drake.core.ilc.pace.fit_pace_signals`
            and played as sum_k phi_k theta_k at the trial's rate; None (the
            default, and ``none``) is today's single signal, bit for bit.
        pace_ridge: the fit's ridge on the non-constant terms (>= 0, in
            units of rate^2; default 1e-3).
    """

    grid: LearningGrid
    alignment: Alignment
    law: Law
    q_filter_cutoff: float | None = None
    pace: PaceBasis | None = None
    pace_ridge: float = DEFAULT_PACE_RIDGE

    @property
    def uses_pace(self) -> bool:
        """Whether a pace basis with more than the constant term is learned."""
        return self.pace is not None and self.pace.size > 1

    def trial_pace_design(self, timing: TrialTiming) -> np.ndarray:
        """phi at each grid point for a trial of ``timing`` (T_i, or the phase
        map it followed), (N, K): the task's phase rate r = ds/dt there (Td /
        T_i, or the warp's rate at the grid point's time) and dr/dt."""
        if self.pace is None:
            raise ValueError("a trial's pace design needs a pace basis")
        rate, rate_rate = trial_rates(self.grid, self.alignment, timing)
        return self.pace.design(rate, rate_rate, 1.0)

    def pace_signal(self, state: LearningState, design: np.ndarray) -> np.ndarray:
        """The grid signal the pace basis plays for a trial of ``design``
        ((N, K), :meth:`trial_pace_design`): sum_k phi_k theta_k; the state's
        next signal without a basis."""
        if not self.uses_pace or state.pace_signals is None:
            return state.next_signal
        return play_pace(state.pace_signals, design)

    def initial_state(
        self, initial_signal: ArrayLike, phase_template: ArrayLike | None = None
    ) -> LearningState:
        """History before the first trial: m+1 copies of u_1, zero learning terms.

        Args:
            initial_signal: u_1 on the grid, shape (N,) or (N, dim); a scalar or a
                (dim,) vector means a constant signal.
            phase_template: the phase signal on the grid when it is known (see
                LearningState); None takes it from the first trial.
        """
        initial = np.asarray(initial_signal, dtype=float)
        if initial.ndim <= 1 and initial.shape != (self.grid.num_points,):
            initial = np.broadcast_to(
                np.atleast_1d(initial), (self.grid.num_points, initial.size)
            )
        initial, _ = as_2d(initial)
        if initial.shape[0] != self.grid.num_points:
            raise ValueError(
                f"initial signal has {initial.shape[0]} samples, "
                f"the grid has {self.grid.num_points}"
            )
        depth = self.law.memory + 1
        if phase_template is not None:
            phase_template, _ = as_2d(phase_template)
            if phase_template.shape[0] != self.grid.num_points:
                raise ValueError(
                    f"the phase template has {phase_template.shape[0]} samples, "
                    f"the grid {self.grid.num_points}"
                )
        pace_history = pace_design = None
        if self.pace is not None and self.uses_pace:  # theta_0 = u_1, no slope;
            # the window at the nominal pace
            pace_signals = np.zeros((self.pace.size, *initial.shape))
            pace_signals[0] = initial
            pace_history = np.repeat(pace_signals[None], depth, axis=0)
            nominal = self.trial_pace_design(self.grid.desired_period_s)
            pace_design = np.repeat(nominal[None], depth, axis=0)
        return LearningState(
            signal_history=np.repeat(initial[None], depth, axis=0),
            term_history=np.zeros((depth, *initial.shape)),
            iteration=0,
            phase_template=phase_template,
            pace_history=pace_history,
            pace_design=pace_design,
        )

    @property
    def needs_phase_signal(self) -> bool:
        """Whether the alignment maps a trial by the phase it followed."""
        return bool(getattr(self.alignment, "needs_phase_signal", False))

    def trial_timing(
        self,
        state: LearningState,
        trial_time_s: ArrayLike,
        phase_signal: ArrayLike | None,
        period_s: TrialTiming,
    ) -> tuple[LearningState, TrialTiming]:
        """The trial's timing for the alignment, and the state with its template.

        Without a phase signal the timing is T_i. With one, the first trial
        gives the template (at its uniform pace) if there is none yet; the
        ``phase`` alignment then estimates the phase map the trial followed.
        A ``period_s`` that is a phase map (a TimeWarp the robot knew: period
        knowledge ``oracle-phase``) is the timing, estimated by no one.
        """
        if nonuniform_warp(period_s) is not None:
            return state, period_s
        period_s = trial_length(period_s)
        if phase_signal is None:
            if self.needs_phase_signal:
                raise ValueError(
                    f"the {self.alignment.name!r} method needs the trial's phase "
                    "signal (phase_signal)"
                )
            return state, period_s
        if state.phase_template is None:  # this trial's, at its uniform pace
            values, _ = as_2d(phase_signal)
            template = resample_trial(
                self.grid.points * (period_s / self.grid.desired_period_s),
                np.asarray(trial_time_s, dtype=float),
                values,
            )
            return replace(state, phase_template=template), period_s
        if not self.needs_phase_signal:
            return state, period_s
        # an alignment that needs the phase signal estimates the timing
        estimator = cast(EstimatesTiming, self.alignment)
        warp = estimator.trial_timing(
            self.grid, state.phase_template, trial_time_s, phase_signal, period_s
        )
        return replace(state, trial_warp=warp.coefficients), warp

    def learning_term(
        self, trial_time_s: np.ndarray, trial_signal: ArrayLike, period_s: TrialTiming
    ) -> np.ndarray:
        """Trial's learning term L on the grid, (N, dim); ``period_s`` is the
        trial's timing (T_i or the phase map it followed)."""
        values, _ = as_2d(trial_signal)
        aligned, valid = self.alignment.to_grid(
            self.grid, trial_time_s, values, period_s
        )
        rate = self.alignment.grid_rate(self.grid, period_s)
        return self.law.learning_term(self.grid, aligned, valid, rate)

    def update(
        self,
        state: LearningState,
        trial_time_s: np.ndarray,
        trial_signal: np.ndarray,
        period_s: float,
        *,
        phase_signal: np.ndarray | None = None,
        played: Playback | None = None,
    ) -> LearningState:
        """One learning step, eq. (23): trial i's samples -> the signal of trial i+1.

        Args:
            state: the state before trial i was learned from.
            trial_time_s: trial i's sample times on [0, Ti], increasing.
            trial_signal: the learning signal at those times, (n,) or (n, dim).
            period_s: Ti, or the phase map the trial followed when it is known
                (a TimeWarp: it aligns the trial, and a pace basis learns
                with its rate).
            phase_signal: the trial's phase signal at ``trial_time_s`` (see
                :mod:`scilc_drake.core.ilc.phase`): needed by the ``phase`` method,
                and gives the template when the state has none.
            played: how the trial's signal was played when not as meant (at a
                predicted period, or sampled as played): Phi averages the
                signal as played (:meth:`played_on_grid`).
        """
        state, timing = self.trial_timing(state, trial_time_s, phase_signal, period_s)
        if self.uses_pace:  # what was meant: the basis at the pace it was played at
            played_timing = (
                period_s
                if played is None or played.period_s is None
                else played.period_s
            )
            meant = self.pace_signal(state, self.trial_pace_design(played_timing))
            state = replace(
                state,
                signal_history=np.concatenate([meant[None], state.signal_history[1:]]),
            )
        averaged = self.played_on_grid(state, trial_time_s, timing, period_s, played)
        state = replace(
            state,
            signal_history=np.concatenate([averaged[None], state.signal_history[1:]]),
        )
        term = self.learning_term(trial_time_s, trial_signal, timing)
        if term.shape != state.term_history.shape[1:]:
            raise ValueError(
                f"learning signal has dimension {term.shape[1:]}, the history "
                f"{state.term_history.shape[2:]}"
            )
        term_history = np.concatenate([term[None], state.term_history[:-1]])
        rates = np.asarray(self.law.learning_rates)
        pace_history = pace_design = None
        if self.uses_pace:  # the window's innovations fitted on the basis
            if state.pace_design is None or state.pace_history is None:
                raise ValueError("a pace basis needs the state's pace arrays")
            pace_design = np.concatenate(
                [self.trial_pace_design(timing)[None], state.pace_design[:-1]]
            )
            pace_signals = fit_pace_signals(
                state.signal_history,
                term_history,
                rates,
                pace_design,
                self.pace_ridge,
                state.pace_history,
                real_trials=min(state.iteration + 1, len(rates)),
            )
            if self.q_filter_cutoff is not None:  # Q on every signal (it is linear)
                pace_signals = np.stack(
                    [
                        zero_phase_lowpass(
                            theta, self.grid.step_s, self.q_filter_cutoff
                        )
                        for theta in pace_signals
                    ]
                )
            next_signal = pace_signals[0]
            pace_history = np.concatenate([pace_signals[None], state.pace_history[:-1]])
        else:
            next_signal = iteration_average(state.signal_history) + np.tensordot(
                rates, term_history, axes=1
            )  # eq. (23)
            if self.q_filter_cutoff is not None:  # u_{i+1} = Q(...)
                next_signal = zero_phase_lowpass(
                    next_signal, self.grid.step_s, self.q_filter_cutoff
                )
        signal_history = np.concatenate([next_signal[None], state.signal_history[:-1]])
        return replace(
            state,
            signal_history=signal_history,
            term_history=term_history,
            iteration=state.iteration + 1,
            pace_history=pace_history,
            pace_design=pace_design,
        )

    def played_on_grid(
        self,
        state: LearningState,
        trial_time_s: np.ndarray,
        timing: TrialTiming,
        period_s: float,
        played: Playback | None = None,
    ) -> np.ndarray:
        """What Phi averages for trial i: its signal as it was played, on the grid
        by the trial's timing (T_i or the phase map it followed), as the learning
        term is; the signal meant where the trial has no data. Three cases:

        - ``played.signal``, what the trial played at its sample times (the
          online phase estimate plays the signal at its own phase): put on the
          grid like the learning signal;
        - played at another period than T_i (``played.period_s``, a
          prediction), or the trial followed a non-uniform phase map: the
          meant signal as that playback maps it (:meth:`as_played`);
        - otherwise the signal meant (the paper's case).
        """
        meant = state.next_signal
        if played is not None and played.signal is not None:
            on_grid, valid = self.alignment.to_grid(
                self.grid, trial_time_s, played.signal, timing
            )
            on_grid = np.array(on_grid, dtype=float).reshape(meant.shape)
            on_grid[~valid] = meant[~valid]
            return on_grid
        played_timing = (
            period_s if played is None or played.period_s is None else played.period_s
        )
        if played_timing != timing:  # a prediction, or not at the map it followed
            return self.as_played(meant, timing, played_timing)
        return meant

    def as_played(
        self,
        grid_signal: np.ndarray,
        period_s: TrialTiming,
        played_period_s: TrialTiming,
    ) -> np.ndarray:
        """A grid signal played at ``played_period_s`` (a period or a phase
        map) in a trial of ``period_s``, on the grid as the alignment maps that
        trial (where the trial has no data, unchanged).

        ``period_s`` is the trial's timing: T_i, or the phase map it followed.
        """
        grid, alignment = self.grid, self.alignment
        if (
            nonuniform_warp(period_s) is None
            and nonuniform_warp(played_period_s) is None
            and alignment.grid_rate(grid, period_s)
            == alignment.grid_rate(grid, played_period_s)
        ):
            return np.asarray(grid_signal)  # the mapping ignores the period (zero-fill)
        times = np.linspace(0.0, trial_length(period_s), grid.num_points)
        played = alignment.from_grid(grid, grid_signal, times, played_period_s)
        aligned, valid = self.alignment.to_grid(self.grid, times, played, period_s)
        aligned = np.array(aligned, dtype=float)
        aligned[~valid] = np.asarray(grid_signal)[~valid]
        return aligned

    def signal_at(
        self, state: LearningState, time_s: np.ndarray | float, period_s: TrialTiming
    ) -> np.ndarray:
        """The next trial's signal at trial times ``time_s`` for a trial of length Ti
        (with a pace basis: the basis at that trial's rate)."""
        return self.alignment.from_grid(
            self.grid, self.grid_signal_for(state, period_s), time_s, period_s
        )

    def grid_signal_for(
        self, state: LearningState, period_s: TrialTiming
    ) -> np.ndarray:
        """The grid signal the next trial plays when it is played at
        ``period_s`` (T_i, a prediction, or a phase map): the state's next
        signal; with a pace basis, sum_k phi_k theta_k at that trial's rate."""
        if not self.uses_pace:
            return state.next_signal
        return self.pace_signal(state, self.trial_pace_design(period_s))
