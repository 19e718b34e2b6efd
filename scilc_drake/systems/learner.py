"""The ILC learner: a discrete LeafSystem whose Context holds what it has learned."""

from __future__ import annotations

import weakref
from dataclasses import dataclass, field, replace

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
from pydrake.trajectories import PiecewisePolynomial

from scilc_drake.core.errors import InputError
from scilc_drake.core.ilc import (
    LearningState,
    PeriodVaryingILC,
    Playback,
    TimeWarp,
    check_pace_state,
    evaluate_spline_derivatives,
    play_at,
    spline_coefficients,
    spline_knots,
    spline_rows,
    spline_values,
)

# two samples closer than this in time are one (rounding, not a step), s
SAME_SAMPLE_TIME_S = 1e-12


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
    phase_rates: list[float] = field(default_factory=list)  # and its rate

    def clear(self) -> None:
        self.times, self.values, self.phase_signal, self.phases = [], [], [], []
        self.phase_rates = []


@dataclass(frozen=True)
class _Learned:
    """The learner's abstract state: what it learned, and the next trial's spline.

    Immutable: its arrays are read-only copies and it is replaced, never
    changed, by the learning update. Drake clones abstract state with
    ``copy.deepcopy`` (the unrestricted update's scratch state, copying it
    back, a context's clone): three deep copies of the playback table per
    update, ~60 % of Simulation I's update. Sharing an immutable value is the
    same value, so a copy is the object itself.
    """

    state: LearningState
    playback: np.ndarray  # spline_coefficients of state.next_signal
    playback_rows: list | None  # the same as nested lists (spline_rows), for
    # the per-step playback (None with trajectory playback)
    # a pace basis played at the online phase estimate: each theta_k's spline
    # (coefficients, rows), weighed by the basis at the estimate's rate
    pace_playback: tuple = ()
    pace_rates: tuple = (1.0, 1.0)  # the rates the window learned from (min, max)
    # the running trial's phase map when the trial loop told it (oracle-phase;
    # set by start_trial, so the per-step playback builds no TimeWarp)
    warp: TimeWarp | None = None

    def __copy__(self) -> _Learned:
        return self

    def __deepcopy__(self, memo) -> _Learned:
        return self


def _read_only(array: np.ndarray | None) -> np.ndarray | None:
    """A read-only copy of ``array`` (None stays None)."""
    if array is None:
        return None
    array = np.array(array, dtype=float)
    array.setflags(write=False)
    return array


def _frozen(state: LearningState) -> LearningState:
    """``state`` with read-only copies of its arrays (what _Learned holds)."""
    return replace(
        state,
        signal_history=_read_only(state.signal_history),
        term_history=_read_only(state.term_history),
        phase_template=_read_only(state.phase_template),
        pace_history=_read_only(state.pace_history),
        pace_design=_read_only(state.pace_design),
    )


def _first_state(state: LearningState) -> LearningState:
    """The state before the first trial (m+1 copies of u_1, zero terms) as
    read-only broadcast views of one signal: the same values in 1/(m+1) of the
    memory. It is the abstract state's model value, which the system keeps as
    long as it lives (pydrake 1.51.1 keeps a Python LeafSystem that was added
    to a DiagramBuilder alive for the process's life: Drake issue #23161)."""
    frozen = _frozen(state)
    history, terms = frozen.signal_history, frozen.term_history
    if not (np.all(history == history[:1]) and not terms.any()):
        return frozen
    return replace(
        frozen,
        signal_history=np.broadcast_to(_read_only(history[:1]), history.shape),
        term_history=np.broadcast_to(np.zeros((1,) * terms.ndim), terms.shape),
    )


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
    it plays by time), and what was played is what Phi averages. A pace
    basis is then played at the estimate's rate dsigma/dt, kept within the
    rates its window learned from (the played rate jumps where it catches up
    with an update; measured, Simulation I, warp 0.6: unclipped, 9 of 10
    seeds diverged).

    **Trajectory playback** (``trajectory_playback=True``, the per-step path in
    C++): the learner then takes no part in a trial's steps. At each trial's
    start it puts the signal it would play, as a function of trial time (the
    grid's cubic at the playback period: :meth:`playback_trajectory`), into a
    ``TrajectorySource`` (:meth:`play_through`) that feeds the plant, and the
    trial loop hands it the trial's samples afterwards (:meth:`record_trial`,
    computed from a logger). It declares no sampling event and no
    ``phase_signal`` input; the learning update is the same. Not with the
    online phase (a timing known only during the trial).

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
        trajectory_playback: play through a TrajectorySource and take the
            samples from the trial loop (see above).
        warp_harmonics: the largest phase map (a TimeWarp of this many
            coefficients) the trial loop may tell the learner before a trial
            (period knowledge ``oracle-phase``: :meth:`start_trial`'s
            ``warp``); 0: none. A known map is played (s-grid signals at
            s_i(t), a pace basis at its rate) and learned with.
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
        trajectory_playback: bool = False,
        warp_harmonics: int = 0,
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
        if trajectory_playback and online_phase:
            raise InputError(
                "trajectory playback needs the trial's timing before the trial; "
                "the online phase is known only during it"
            )
        self._trajectory_playback = trajectory_playback
        self._playback_source = None  # the TrajectorySource (play_through)

        # What is learned (the core's LearningState and the next trial's playback
        # spline) is abstract state: it changes once per trial, in the forced
        # unrestricted update. The running trial's samples are a log in a cache
        # entry (see _TrialSamples), appended to by publish events.
        # the online phase plays an s-grid; zero-fill's grid is time
        self._plays_phase = online_phase and ilc.alignment.grid_is_phase
        self._learned_index = self.DeclareAbstractState(
            AbstractValue.Make(self._learned(initial_state, first=True))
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
        # the largest phase map the trial loop may tell (oracle-phase); the
        # map itself is abstract state (_Learned.warp), set per trial
        if int(warp_harmonics) != warp_harmonics or warp_harmonics < 0:
            raise InputError(f"warp_harmonics must be >= 0, got {warp_harmonics}")
        if warp_harmonics and online_phase:
            raise InputError(
                "a known phase map (warp_harmonics) and the online phase estimate "
                "are two answers to one question: choose one"
            )
        self._warp_harmonics = int(warp_harmonics)

        self._learning_signal_port = self.DeclareVectorInputPort(
            name="learning_signal", size=self._dim
        )
        self._phase_signal_port = (
            self.DeclareVectorInputPort(name="phase_signal", size=phase_signal_size)
            if phase_signal_size and not trajectory_playback
            else None
        )
        self._phase_port = (
            self.DeclareVectorInputPort(name="phase", size=2) if online_phase else None
        )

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
        if trajectory_playback:
            pass  # the trial loop hands over the samples (record_trial)
        elif sample_period_s > 0:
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
        if self._ilc.uses_pace:
            expected = (
                self._history_shape[0],
                self._ilc.pace.size,
                *self._history_shape[1:],
            )
            if state.pace_history is None:
                raise InputError(
                    "the learner learns a pace basis; the learning state has none"
                )
            design = (expected[0], expected[2], expected[1])
            for name, array, shape in (
                ("pace_history", state.pace_history, expected),
                ("pace_design", state.pace_design, design),
            ):
                if array is None or array.shape != shape:
                    found = "none" if array is None else f"shape {array.shape}"
                    raise InputError(
                        f"the learning state's {name} has {found}, the learner "
                        f"needs {shape}"
                    )
            try:
                check_pace_state(state.pace_history, state.pace_design)
            except ValueError as error:
                raise InputError(f"the learning state is damaged ({error})") from None
        context.SetAbstractState(self._learned_index, self._learned(state))

    def _learned(
        self,
        state: LearningState,
        first: bool = False,
        period_s=None,
        warp: TimeWarp | None = None,
    ) -> _Learned:
        if not np.all(np.isfinite(state.next_signal)):  # the update overflowed
            # a RuntimeError, as the integrator's: the run stops as diverged
            raise RuntimeError(
                "the learned signal is not finite (the update overflowed)"
            )
        # with a pace basis what is played depends on the trial's rate: the
        # table is rebuilt at each trial's start (start_trial), for its timing
        # (a period, or the phase map the trial loop knows)
        signal = self._ilc.grid_signal_for(
            state, period_s or self._ilc.grid.desired_period_s
        )
        table = _read_only(self._playback_table(signal))
        # the nested lists serve the per-step path only (a third of the update)
        rows = None if self._trajectory_playback else spline_rows(table)
        pace_playback, pace_rates = (), (1.0, 1.0)
        if self._plays_phase and self._ilc.uses_pace:  # the rate is known per step
            tables = [_read_only(self._playback_table(t)) for t in state.pace_signals]
            pace_playback = tuple((t, spline_rows(t)) for t in tables)
            learned_rates = state.pace_design[..., 1] + 1.0  # r - 1 -> r
            pace_rates = (float(learned_rates.min()), float(learned_rates.max()))
        return _Learned(
            _first_state(state) if first else _frozen(state),
            table,
            rows,
            pace_playback,
            pace_rates,
            warp,
        )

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
            rates = (
                np.interp(time_s, samples.times, samples.phase_rates)
                if len(samples.phase_rates)
                else None  # no basis: the phase alone
            )
            return self._played_at_phase(context, phases, rates)
        # the playback spline's own coefficients: the values signal_at gives
        # (the same spline of the same grid signal), without fitting it again
        grid, alignment = self._ilc.grid, self._ilc.alignment
        learned = context.get_abstract_state(self._learned_index).get_value()
        coordinates = alignment.grid_coordinate(
            grid, np.asarray(time_s, dtype=float), self.playback_timing(context)
        )
        return spline_values(grid, learned.playback, coordinates)

    @staticmethod
    def _online_rate(played_rate: float, learned: _Learned) -> float:
        """The rate a pace basis is played at with the online phase: the
        played phase's own rate, kept within the rates the window learned
        from (no extrapolation of the fit: the played rate jumps where it
        catches up with an update of the estimate)."""
        low, high = learned.pace_rates
        return min(high, max(low, played_rate))

    def signal_at_desired_pace(self, context: Context, time_s) -> np.ndarray:
        """What the next trial plays at trial times (n,) if it runs at Td's
        pace: (n, dim). Before a trial, with or without the online phase (a
        robot checks it against its workspace before playing it)."""
        if self._plays_phase:  # phase = t at Td's pace (the s-grid is in s)
            phases = np.asarray(time_s, dtype=float)
            rates = np.ones_like(phases) if self._ilc.uses_pace else None
            return self._played_at_phase(context, phases, rates)
        self.set_trial_period(context, self._ilc.grid.desired_period_s)
        return self.played_signal(context, time_s)

    def _played_at_phase(self, context: Context, phases, rates) -> np.ndarray:
        """The signal played at the online phase estimates ``phases`` (n,),
        with a pace basis at the estimate's ``rates``: sum_k phi_k(r) theta_k
        (dr/dt taken as 0: the estimate has no acceleration)."""
        state = self.learning_state(context)
        grid = self._ilc.grid
        if not self._ilc.uses_pace:
            return play_at(grid, state.next_signal, phases)
        learned = context.get_abstract_state(self._learned_index).get_value()
        low, high = learned.pace_rates
        rates = np.clip(np.asarray(rates, dtype=float), low, high)
        design = self._ilc.pace.design(rates, 0.0, 1.0)  # (n, K)
        return sum(
            design[:, [k]] * play_at(grid, theta, phases).reshape(len(phases), -1)
            for k, theta in enumerate(state.pace_signals)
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

    def known_warp(self, context: Context) -> TimeWarp | None:
        """The running trial's phase map s_i(t) when the trial loop told it
        (:meth:`start_trial`'s ``warp``); None: the uniform pace."""
        return context.get_abstract_state(self._learned_index).get_value().warp

    def playback_timing(self, context: Context):
        """What the signal is played at: the known phase map (a TimeWarp), else
        the playback period (T_i or its prediction)."""
        warp = self.known_warp(context)
        return self.playback_period(context) if warp is None else warp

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
        self,
        context: Context,
        period_s: float,
        playback_period_s: float | None = None,
        warp: TimeWarp | None = None,
    ) -> None:
        """Set T_i of the trial about to run (and the playback period, and the
        phase map ``warp`` when the trial loop knows it) and empty the sample
        log.

        The forced update empties the log too; this makes a trial start clean
        even when the one before it was simulated without learning from it.
        """
        self.set_trial_period(context, period_s, playback_period_s)
        warp = self._checked_warp(period_s, warp)
        self._clear_samples(context)
        learned = context.get_abstract_state(self._learned_index).get_value()
        if self._ilc.uses_pace:  # the basis at the rate the trial is played at
            timing = self.playback_period(context) if warp is None else warp
            learned = self._learned(learned.state, period_s=timing, warp=warp)
        elif learned.warp != warp:  # the same table, played at this map
            learned = replace(learned, warp=warp)
        context.SetAbstractState(self._learned_index, learned)
        source = self._playback_source() if self._playback_source else None
        if source is not None:
            # a system's trajectory, not context: one diagram, one simulator
            source.UpdateTrajectory(self.playback_trajectory(context))

    def _checked_warp(self, period_s: float, warp) -> TimeWarp | None:
        """``warp`` as the learner keeps it (its coefficients padded to
        warp_harmonics; None for the uniform pace), checked."""
        coefficients = () if warp is None else tuple(warp.coefficients)
        size = self._warp_harmonics
        if not size:
            if any(coefficients):
                raise InputError(
                    "this learner was built without warp_harmonics: it cannot "
                    "play a known phase map"
                )
            return None
        if len(coefficients) > size:
            raise InputError(
                f"the phase map has {len(coefficients)} coefficients, the learner "
                f"takes at most {size} (warp_harmonics)"
            )
        if warp is not None and abs(warp.period_s - period_s) > 1e-9 * period_s:
            raise InputError(
                f"the phase map lasts {warp.period_s} s, the trial {period_s} s"
            )
        if not any(coefficients):
            return None
        padded = tuple(float(b) for b in coefficients) + (0.0,) * (
            size - len(coefficients)
        )
        return TimeWarp(self._ilc.grid.desired_period_s, float(period_s), padded)

    # ---- trajectory playback (the per-step path in C++) ------------------------
    @property
    def trajectory_playback(self) -> bool:
        """Whether the learner plays through a TrajectorySource (see the class)."""
        return self._trajectory_playback

    def playback_trajectory(self, context: Context) -> PiecewisePolynomial:
        """What ``signal`` plays in the running trial, as a function of trial
        time: the learned grid's cubic spline with its knots at sigma_k / rate
        (rate = d sigma / dt at the playback period; 1 for zero-fill), a cubic
        Hermite through the spline's values and slopes there, so the same
        cubic up to rounding. Held (clamped) outside the knots, as the
        per-step path holds the grid's ends."""
        learned = context.get_abstract_state(self._learned_index).get_value()
        grid, alignment = self._ilc.grid, self._ilc.alignment
        values, slopes = spline_knots(grid, learned.playback)
        warp = self.known_warp(context)
        if warp is not None and alignment.grid_is_phase:
            # at the known phase map: knots at t_k = s_i^-1(s_k), slopes by
            # the chain rule (ds/dt there); a cubic in t between them
            knot_times = warp.time_of(grid.points)
            rates = np.asarray(warp.rate(knot_times), dtype=float)[:, None]
            return PiecewisePolynomial.CubicHermite(
                knot_times, values.T, (slopes * rates).T
            )
        rate = alignment.grid_rate(grid, self.playback_period(context))
        return PiecewisePolynomial.CubicHermite(
            grid.points / rate, values.T, (slopes * rate).T
        )

    def play_through(self, source) -> None:
        """Play the signal through ``source`` (a TrajectorySource of this
        learner's dimension), set from :meth:`playback_trajectory` at every
        trial start (:meth:`start_trial`), while the source lives."""
        if not self._trajectory_playback:
            raise InputError("play_through needs trajectory_playback=True")
        # weakly: pydrake 1.51.1 never frees a Python LeafSystem (Drake issues
        # #22515, #23161); a strong reference would keep the source's whole
        # diagram alive with it
        self._playback_source = weakref.ref(source)

    def record_trial(self, context: Context, times, values, phase_signal=None) -> None:
        """Hand over the trial's samples of the learning signal (trajectory
        playback): times (n,) from 0 to T_i, values (n, dim), and the phase
        signal at those times when the alignment or a missing template needs
        it. The forced update then learns from them as from its own samples."""
        times = np.asarray(times, dtype=float)
        values = np.asarray(values, dtype=float).reshape(times.size, self._dim)
        samples = self._trial_log(context)
        samples.clear()
        samples.times, samples.values = times, values
        if phase_signal is not None:
            samples.phase_signal = np.asarray(phase_signal, dtype=float).reshape(
                times.size, -1
            )

    def _clear_samples(self, context: Context) -> None:
        self._trial_log(context).clear()

    # ---- events ----------------------------------------------------------------
    def _record_sample(self, context: Context) -> None:
        samples = self._trial_log(context)
        time_s = context.get_time()
        if len(samples.times):
            if abs(time_s - samples.times[-1]) <= SAME_SAMPLE_TIME_S:
                # a step of zero length, or of a rounding's (an event at
                # 0.30000000000000004 s after a step ended at 0.3: a spline
                # through both samples has a slope of ~1e17): no new sample
                return
            if time_s < samples.times[-1]:  # time went back: a trial restarted
                self._clear_samples(context)  # without start_trial or learning
        samples.times.append(time_s)
        samples.values.append(self._learning_signal_port.Eval(context).tolist())
        if self._phase_signal_port is not None:
            samples.phase_signal.append(self._phase_signal_port.Eval(context).tolist())
        if self._plays_phase:
            samples.phases.append(float(self._phase_port.Eval(context)[0]))
            if self._ilc.uses_pace:
                samples.phase_rates.append(float(self._phase_port.Eval(context)[1]))

    def _learn_from_trial(self, context: Context, state: State):
        end_time = context.get_time()
        samples = self._trial_log(context)
        if self._trajectory_playback:
            if len(samples.times) == 0 or end_time > samples.times[-1] + 1e-9:
                raise RuntimeError(
                    f"the trial loop handed no samples up to t = {end_time} s "
                    "(trajectory playback: record_trial before the update)"
                )
        elif len(samples.times) == 0 or end_time > samples.times[-1] + 1e-9:
            self._record_sample(context)  # the trial's last sample, at T_i
        times, values = self.trial_samples(context)
        phase_signal = played = None
        if self._phase_signal_port is not None or (
            self._trajectory_playback and len(samples.phase_signal)
        ):
            phase_signal = np.array(samples.phase_signal, dtype=float)
        if self._plays_phase:  # what was played: the signal at the estimated phase
            played = self._played_at_phase(
                context, np.array(samples.phases), np.array(samples.phase_rates)
            ).reshape(values.shape)
        period_s = self.trial_period(context)
        if abs(end_time - period_s) > 1e-6 * period_s:
            raise RuntimeError(
                f"learning at t = {end_time} s but the trial period is {period_s} s"
            )
        warp = self.known_warp(context)
        new_state = self._ilc.update(
            self.learning_state(context),
            times,
            values,
            period_s if warp is None else warp,  # a known map aligns the trial
            phase_signal=phase_signal,
            # what was played: at the playback timing (T_i, a prediction or
            # the known map), sampled when played at the online phase estimate
            played=Playback(self.playback_timing(context), played),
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
            if learned.pace_playback:  # the basis at the estimate's rate
                weights = self._ilc.pace.design(
                    np.array([self._online_rate(rate, learned)]), 0.0, 1.0
                )[0]
                return sum(
                    weight * evaluate_spline_derivatives(grid, table, phase, rate, rows)
                    for weight, (table, rows) in zip(
                        weights, learned.pace_playback, strict=True
                    )
                )
            return evaluate_spline_derivatives(
                grid, learned.playback, phase, rate, learned.playback_rows
            )
        warp = learned.warp
        if warp is not None and alignment.grid_is_phase:  # at the known map
            time_s = context.get_time()
            return evaluate_spline_derivatives(
                grid,
                learned.playback,
                warp.phase(time_s),
                warp.rate(time_s),
                learned.playback_rows,
                warp.rate_rate(time_s),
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
