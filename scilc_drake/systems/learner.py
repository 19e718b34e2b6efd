"""The ILC learner: a discrete LeafSystem whose Context holds what it has learned."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import (
    BasicVector,
    Context,
    LeafSystem,
    NumericParameterIndex,
    State,
    ValueProducer,
)

from scilc_drake.core.errors import InputError
from scilc_drake.core.ilc import (
    LearningState,
    PeriodVaryingILC,
    Playback,
    evaluate_spline_derivatives,
    play_at,
    spline_coefficients,
    spline_rows,
)


@dataclass
class _TrialSamples:
    """The running trial's samples of ``learning_signal``: a log, not state.

    Kept where a VectorLogSink keeps its log: in a cache entry of the Context
    that never goes out of date, written by publish events. It grows with the
    steps the integrator takes (no buffer to size) and costs no discrete
    update (which would copy all discrete state and invalidate what depends
    on it) per step.
    """

    times: list[float] = field(default_factory=list)
    values: list[list[float]] = field(default_factory=list)
    phase_signal: list[list[float]] = field(default_factory=list)  # if connected
    phases: list[float] = field(default_factory=list)  # the online phase estimate

    def clear(self) -> None:
        for samples in (self.times, self.values, self.phase_signal, self.phases):
            samples.clear()


@dataclass(frozen=True)
class _Learned:
    """The learner's abstract state: what it learned, and the next trial's spline."""

    state: LearningState
    playback: np.ndarray  # spline_coefficients of state.next_signal
    playback_rows: list  # the same as nested lists (spline_rows), for playback


class IterativeLearner(LeafSystem):
    """Plays the learned signal at the running trial's pace; learns between trials.

    .. pydrake_system::

        name: IterativeLearner
        input_ports:
        - learning_signal
        - phase_signal (optional)
        - phase (optional)
        output_ports:
        - signal
        - signal_with_derivatives
        - trial_period

    During a trial it samples ``learning_signal`` every ``sample_period_s``
    (a periodic publish event, from t = 0), or, with ``sample_period_s=0``, at
    t = 0 and at the end of every integrator step (a per-step publish event: the
    error-controlled integrator then samples densely where the signal changes
    fast and takes long steps elsewhere, since no timed event cuts them). It
    outputs ``signal`` (u_i(t) in Simulation I, X_r(t) in Simulation II), mapped
    from the learning grid by the ILC's alignment at the trial's pace, and
    ``signal_with_derivatives``, the signal and its first two time derivatives
    stacked [y; dy/dt; d2y/dt2] (3 dim; the layout of a TrajectorySource with
    output_derivative_order=2). Its forced unrestricted update, fired by the
    trial loop at t = T_i, records the last sample, hands the trial to the
    core's :meth:`PeriodVaryingILC.update` (eq. 23 or 27) and clears the
    samples. ``trial_period`` outputs T_i for the systems that play the task at
    the trial's pace (the simulated human); the signal is played at the
    *playback period*, T_i or the robot's prediction of it.

    All of it lives in the Context: abstract state holds what was learned (the
    core's LearningState: signal history (m+1, N, dim), learning-term history,
    iteration count; and the next trial's playback spline); T_i is a numeric
    parameter; the running trial's samples are a log in a cache entry, as a
    VectorLogSink keeps its log.

    Two optional inputs (:mod:`scilc_drake.core.ilc.phase`): ``phase_signal`` (a
    signal that says where in the task the trial is; sampled with the
    learning signal, it gives the ``phase`` method the phase map each trial
    followed, and the template of the phase estimate), and ``phase`` ([sigma,
    dsigma/dt] from a :class:`~scilc_drake.systems.phase_estimator.PhaseEstimator`):
    when connected, an s-grid signal is played at the estimated phase instead
    of at Td t / T (period knowledge ``online``; zero-fill's grid is time and
    it plays by time), and what was played is what Phi averages.

    Args:
        ilc: the period-varying ILC (grid, alignment, law).
        initial_signal: the first trial's signal on the grid, (N, dim), or a
            constant of size dim.
        sample_period_s: the learning signal's sampling period (s); 0 samples
            once per integrator step.
        initial_period_s: T_1; defaults to Td.
        phase_signal_size: declares ``phase_signal`` of this size (0: none).
        phase_template: the phase signal on the grid when it is known (else
            the first trial's gives it).
        online_phase: declares ``phase`` (the online phase estimate; the trial
            loop starts the system that feeds it).
    """

    def __init__(
        self,
        ilc: PeriodVaryingILC,
        initial_signal,
        sample_period_s: float = 0.01,
        initial_period_s: float | None = None,
        phase_signal_size: int = 0,
        phase_template=None,
        online_phase: bool = False,
    ):
        super().__init__()
        self._ilc = ilc
        grid = ilc.grid
        initial_state = ilc.initial_state(initial_signal, phase_template)
        if ilc.needs_phase_signal and not phase_signal_size:
            raise InputError(
                f"the {ilc.alignment.name!r} method needs a phase_signal input"
            )
        # the phase template was given (else the first trial gives it)
        self.phase_template_given = phase_template is not None
        self._history_shape = initial_state.signal_history.shape
        self._dim = self._history_shape[2]
        if sample_period_s < 0:
            raise InputError(f"sample period must be >= 0, got {sample_period_s}")

        # What is learned (the core's LearningState and the next trial's playback
        # spline) is abstract state: it changes once per trial, in the forced
        # unrestricted update. The running trial's samples are a log in a cache
        # entry (see _TrialSamples), appended to by publish events.
        self._learned_index = self.DeclareAbstractState(
            AbstractValue.Make(self._learned(initial_state))
        )
        self._samples = self.DeclareCacheEntry(
            description="the running trial's samples (a log)",
            value_producer=ValueProducer(
                allocate=lambda: AbstractValue.Make(_TrialSamples()),
                calc=lambda context, value: None,  # never computed: only written
            ),
            prerequisites_of_calc={self.nothing_ticket()},
        )
        # [T_i, the period the signal is played at] as a numeric parameter, not
        # state: set between trials. They differ when the robot does not know
        # T_i in advance and plays at a predicted period (the learning uses T_i).
        first_period = initial_period_s or grid.desired_period_s
        self._period_index = self.DeclareNumericParameter(
            BasicVector([first_period, first_period])
        )

        self._learning_signal_port = self.DeclareVectorInputPort(
            name="learning_signal", size=self._dim
        )
        self._phase_signal_port = (
            self.DeclareVectorInputPort(name="phase_signal", size=phase_signal_size)
            if phase_signal_size
            else None
        )
        self._phase_port = (
            self.DeclareVectorInputPort(name="phase", size=2) if online_phase else None
        )
        # the online phase plays an s-grid; zero-fill's grid is time
        self._plays_phase = online_phase and ilc.alignment.grid_is_phase
        period_ticket = {
            self.numeric_parameter_ticket(NumericParameterIndex(self._period_index))
        }
        playback_tickets = {
            self.time_ticket(),
            self.abstract_state_ticket(self._learned_index),
            *period_ticket,
        }
        if self._plays_phase:
            playback_tickets.add(self._phase_port.ticket())
        # Each port computes its value itself (Drake caches it per time): no
        # cache entry and relay ports, which cost a Python call each per stage.
        self.DeclareVectorOutputPort(
            "signal",
            self._dim,
            lambda c, o: o.SetFromVector(self._playback(c)[0]),
            playback_tickets,
        )
        self.DeclareVectorOutputPort(
            "signal_with_derivatives",
            3 * self._dim,
            lambda c, o: o.SetFromVector(self._playback(c).ravel()),
            playback_tickets,
        )
        self.DeclareVectorOutputPort(
            "trial_period", 1, self._calc_trial_period, period_ticket
        )
        if sample_period_s > 0:
            self.DeclarePeriodicPublishEvent(
                period_sec=sample_period_s, offset_sec=0.0, publish=self._record_sample
            )
        else:  # at Initialize (t = 0) and at the end of every step
            self.DeclarePerStepPublishEvent(self._record_sample)
        self.DeclareForcedUnrestrictedUpdateEvent(self._learn_from_trial)

    # ---- the ILC and its state -------------------------------------------------
    @property
    def ilc(self) -> PeriodVaryingILC:
        return self._ilc

    def learning_state(self, context: Context) -> LearningState:
        """The core's LearningState, read from this system's context."""
        return context.get_abstract_state(self._learned_index).get_value().state

    def set_learning_state(self, context: Context, state: LearningState) -> None:
        """Put a saved LearningState into this system's context (to resume a run)."""
        if state.signal_history.shape != self._history_shape:
            raise InputError(
                f"learning state has shape {state.signal_history.shape}, the learner "
                f"{self._history_shape}"
            )
        context.SetAbstractState(self._learned_index, self._learned(state))

    def _learned(self, state: LearningState) -> _Learned:
        if not np.all(np.isfinite(state.next_signal)):  # the update overflowed
            # a RuntimeError, as the integrator's: the run stops as diverged
            raise RuntimeError(
                "the learned signal is not finite (the update overflowed)"
            )
        table = self._playback_table(state.next_signal)
        return _Learned(state, table, spline_rows(table))

    def played_signal(self, context: Context, time_s) -> np.ndarray:
        """What ``signal`` plays in the running trial at trial times (n,): (n, dim).

        Vectorised, from the context's learned state (call it before the forced
        update): the trial loop uses it instead of a logger of ``signal``, which
        would evaluate the port once more at the end of every step. With the
        online phase, at the sampled phase estimate (interpolated).
        """
        if self._plays_phase:
            samples = self._trial_log(context)
            phases = np.interp(time_s, samples.times, samples.phases)
            return play_at(
                self._ilc.grid, self.learning_state(context).next_signal, phases
            )
        return self._ilc.signal_at(
            self.learning_state(context), time_s, self.playback_period(context)
        )

    def trial_samples(self, context: Context) -> tuple[np.ndarray, np.ndarray]:
        """The running trial's samples so far: (times (n,), values (n, dim))."""
        samples = self._trial_log(context)
        return (
            np.array(samples.times, dtype=float),
            np.array(samples.values, dtype=float).reshape(-1, self._dim),
        )

    def _trial_log(self, context: Context) -> _TrialSamples:
        return self._samples.get_mutable_cache_entry_value(
            context
        ).GetMutableValueOrThrow()

    def trial_period(self, context: Context) -> float:
        """T_i, the running trial's length (what the learning uses)."""
        return context.get_numeric_parameter(self._period_index).GetAtIndex(0)

    def playback_period(self, context: Context) -> float:
        """The period the signal is played at: T_i, or the robot's prediction of it."""
        return context.get_numeric_parameter(self._period_index).GetAtIndex(1)

    def set_trial_period(
        self, context: Context, period_s: float, playback_period_s: float | None = None
    ) -> None:
        """Set T_i of the trial about to run (the trial loop calls this), and the
        period to play the signal at (T_i when None)."""
        playback_period_s = period_s if playback_period_s is None else playback_period_s
        for value in (period_s, playback_period_s):
            if not np.isfinite(value) or value <= 0:
                raise InputError(f"trial period must be positive, got {value}")
        context.get_mutable_numeric_parameter(self._period_index).SetFromVector(
            [period_s, playback_period_s]
        )

    def start_trial(
        self, context: Context, period_s: float, playback_period_s: float | None = None
    ) -> None:
        """Set T_i of the trial about to run (and the playback period) and empty
        the sample log.

        The forced update empties the log too; this makes a trial start clean
        even when the one before it was simulated without learning from it.
        """
        self.set_trial_period(context, period_s, playback_period_s)
        self._clear_samples(context)

    def _clear_samples(self, context: Context) -> None:
        self._trial_log(context).clear()

    # ---- events ----------------------------------------------------------------
    def _record_sample(self, context: Context) -> None:
        samples = self._trial_log(context)
        time_s = context.get_time()
        if samples.times:
            if time_s == samples.times[-1]:
                return  # a step of zero length: no new sample
            if time_s < samples.times[-1]:  # time went back: a trial restarted
                self._clear_samples(context)  # without start_trial or learning
        samples.times.append(time_s)
        samples.values.append(self._learning_signal_port.Eval(context).tolist())
        if self._phase_signal_port is not None:
            samples.phase_signal.append(self._phase_signal_port.Eval(context).tolist())
        if self._plays_phase:
            samples.phases.append(float(self._phase_port.Eval(context)[0]))

    def _learn_from_trial(self, context: Context, state: State):
        end_time = context.get_time()
        samples = self._trial_log(context)
        if not samples.times or end_time > samples.times[-1] + 1e-9:
            self._record_sample(context)  # the trial's last sample, at T_i
        times, values = self.trial_samples(context)
        phase_signal = played = None
        if self._phase_signal_port is not None:
            phase_signal = np.array(samples.phase_signal, dtype=float)
        if self._plays_phase:  # what was played: the signal at the estimated phase
            played = play_at(
                self._ilc.grid,
                self.learning_state(context).next_signal,
                np.array(samples.phases),
            ).reshape(values.shape)
        period_s = self.trial_period(context)
        if abs(end_time - period_s) > 1e-6 * period_s:
            raise RuntimeError(
                f"learning at t = {end_time} s but the trial period is {period_s} s"
            )
        new_state = self._ilc.update(
            self.learning_state(context),
            times,
            values,
            period_s,
            phase_signal=phase_signal,
            # what was played: at the playback period (T_i or a prediction),
            # sampled when played at the online phase estimate
            played=Playback(self.playback_period(context), played),
        )  # eq. (23) / (27)
        state.get_mutable_abstract_state(self._learned_index).set_value(
            self._learned(new_state)
        )
        self._clear_samples(context)

    # ---- outputs ---------------------------------------------------------------
    def _playback_table(self, signal: np.ndarray) -> np.ndarray:
        """The next signal's cubic spline on the grid, (4, N-1, dim) coefficients."""
        return spline_coefficients(self._ilc.grid, signal)

    def _playback(self, context: Context) -> np.ndarray:
        """(3, dim): the signal and its first two time derivatives now."""
        grid, alignment = self._ilc.grid, self._ilc.alignment
        learned = context.get_abstract_state(self._learned_index).get_value()
        if self._plays_phase:  # at the online estimate of the phase
            phase, rate = self._phase_port.Eval(context)
            return evaluate_spline_derivatives(
                grid, learned.playback, phase, rate, learned.playback_rows
            )
        period_s = self.playback_period(context)
        return evaluate_spline_derivatives(
            grid,
            learned.playback,
            alignment.grid_coordinate(grid, context.get_time(), period_s),
            alignment.grid_rate(grid, period_s),  # d/dt = rate d/dsigma
            learned.playback_rows,
        )

    def _calc_trial_period(self, context: Context, output: BasicVector) -> None:
        output.SetAtIndex(0, self.trial_period(context))
