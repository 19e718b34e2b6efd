"""The trial loop shared by both simulations (the one Simulator of repeated trials).

One Simulator per experiment. Per iteration i (``simulate_trial``): start the
learner's trial (T_i, an empty sample log), set time 0, reset the physical
state (never what the learner learned), clear the loggers, reset the
integrator, ``Initialize()``, ``AdvanceTo(T_i)``, log the end point; then read
the signal the learner played and fire its forced update (``run_trials``). The
learned state never leaves the learner's Context.

:func:`run_learning` is the learning run over an :class:`Experiment`: the
trials, each one measured, checked for divergence and written to the run's
folder (:mod:`scilc_drake.experiments.run_folder`). The diagrams it runs are
built with :mod:`scilc_drake.experiments.builders`.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from pydrake.systems.analysis import ExtractSimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import Context, Diagram
from pydrake.systems.primitives import VectorLogSink

from scilc_drake.core.errors import InputError
from scilc_drake.core.ilc import LearningState, TimeWarp, Variation
from scilc_drake.experiments.builders import apply_simulator_config
from scilc_drake.experiments.run_folder import Checkpoint, RunWriter
from scilc_drake.experiments.scenarios import (
    MAX_STEPS_PER_TRIAL,
    CommonScenario,
    dump_scenario,
)
from scilc_drake.systems.learner import IterativeLearner
from scilc_drake.systems.phase_estimator import PhaseEstimator


@dataclass
class TrialLog:
    """What one trial recorded: logger name -> (times (n,), values (n, dim)).

    ``PLAYED`` names the learner's signal of the trial, at the loggers' times.
    """

    iteration: int
    period_s: float
    signals: dict[str, tuple[np.ndarray, np.ndarray]]

    def times(self, name: str) -> np.ndarray:
        return self.signals[name][0]

    def values(self, name: str) -> np.ndarray:
        return self.signals[name][1]


PLAYED = "played_signal"  # TrialLog's name for the signal the learner played
PHASE = "phase_estimate"  # TrialLog's name for the online phase estimate


def true_phase(
    scenario: CommonScenario, iteration: int, period_s: float, time_s: np.ndarray
) -> np.ndarray:
    """The phase trial ``iteration`` followed at times ``time_s`` (the simulated
    human's; for measuring estimates): s_i(t) of its variation."""
    variation = Variation.parse(scenario.periods.variation)
    warp = scenario.trial_warp(iteration, period_s)
    return np.asarray(
        variation.task_time(
            np.asarray(time_s, dtype=float),
            period_s,
            scenario.periods.desired_period_s,
            warp,
        ),
        dtype=float,
    )


def template_phase(
    scenario: CommonScenario,
    iteration: int,
    period_s: float,
    time_s: np.ndarray,
    template_period_s: float | None = None,
) -> np.ndarray:
    """The true phase of trial ``iteration`` at ``time_s`` in the coordinates of
    the phase template: the task's own phase when the template was given
    (``template_period_s`` None), else that of the first trial, which gave the
    template at its uniform pace: sigma = Td t_1(s_i(t)) / T_1, with t_1 the
    inverse of trial 1's phase map."""
    Td = scenario.periods.desired_period_s
    phase = np.clip(true_phase(scenario, iteration, period_s, time_s), 0.0, Td)
    if template_period_s is None:
        return phase
    first_times = np.linspace(0.0, template_period_s, 4001)
    first_phase = true_phase(scenario, 1, template_period_s, first_times)
    return Td * np.interp(phase, first_phase, first_times) / template_period_s


def phase_metrics(
    scenario: CommonScenario,
    trial: TrialLog,
    state: LearningState,
    template_period_s: float | None = None,
) -> dict:
    """How well the phase was estimated in ``trial`` (s of phase), for a summary,
    measured against the true phase in the template's coordinates (see
    :func:`template_phase`; ``template_period_s``: T_1 when the first trial
    gave the template).

    ``phase_error_s``: the phase method's fitted map (max over the trial; the
    first trial, giving the template, is uniform by definition);
    ``online_phase_error_s``: the online estimate's.
    """
    record = {}
    Td, Ti, i = scenario.periods.desired_period_s, trial.period_s, trial.iteration
    if scenario.ilc.method == "phase":
        times = np.linspace(0.0, Ti, 201)
        fitted = TimeWarp(Td, Ti, tuple(state.trial_warp)).phase(times)
        truth = template_phase(scenario, i, Ti, times, template_period_s)
        record["phase_error_s"] = float(np.abs(fitted - truth).max())
    if PHASE in trial.signals:
        times, phase = trial.signals[PHASE]
        truth = template_phase(scenario, i, Ti, times, template_period_s)
        record["online_phase_error_s"] = float(np.abs(phase[:, 0] - truth).max())
    return record


# Steps a trial may take at most: ten times what the scenario's step estimate
# allows (MAX_STEPS_PER_TRIAL), so only a trial the estimate got badly wrong
# meets it (about a minute of wall time at ~20 us a step)
MAX_STEPS_TAKEN_PER_TRIAL = 10 * MAX_STEPS_PER_TRIAL


class Experiment(Protocol):
    """What the trial loop needs of an experiment (Simulation I, II, a user's own).

    Attributes:
        diagram: the experiment's diagram; ``simulator`` its one Simulator.
        learner: the diagram's learner; ``loggers`` the loggers read per trial.
    """

    diagram: Diagram
    simulator: Simulator
    learner: IterativeLearner
    loggers: dict[str, VectorLogSink]

    def reset_physical_state(self, context: Context) -> None:
        """Put the plant (and any filter) at its start state; never the learner."""

    # optional: start_trial(context, iteration, period_s), before each trial;
    # phase_estimator, the diagram's online phase estimate (started per trial);
    # learning_samples (LearningSamples) and learner_context (its own Context),
    # for a learner with trajectory playback

    def measure(self, trial: TrialLog) -> tuple[dict, dict]:
        """A trial's summary record and its arrays {npz key: array}.

        Raises:
            TrialStoppedError: the trial shows the run cannot go on (joint limits).
        """


def read_log(logger: VectorLogSink, context: Context) -> tuple[np.ndarray, np.ndarray]:
    """A logger's samples as (times, values (n, dim)), a repeated end time dropped."""
    log = logger.FindLog(context)
    times = np.array(log.sample_times())
    values = np.array(log.data()).T
    keep = np.concatenate([[True], np.diff(times) > 0])
    return times[keep], values[keep]


def trial_configuration(simulator: Simulator) -> SimulatorConfig:
    """The simulator's configuration, starting at t = 0 (what every trial applies)."""
    config = ExtractSimulatorConfig(simulator)
    config.start_time = 0.0  # Apply sets the context's time from this
    return config


def learner_context_of(
    learner: IterativeLearner, root_context: Context, own: Context | None = None
) -> Context:
    """The learner's context: ``own`` when the learner has a context of its own
    (with trajectory playback it takes no part in a trial's steps and is not
    in the trial's diagram; see tracking), else its part of ``root_context``."""
    if own is not None:
        return own
    return learner.GetMyMutableContextFromRoot(root_context)


def simulate_trial(
    diagram: Diagram,
    simulator: Simulator,
    learner: IterativeLearner,
    loggers: dict[str, VectorLogSink],
    period_s: float,
    reset_physical_state: Callable[[Context], None],
    integration_config: SimulatorConfig | None = None,
    playback_period_s: float | None = None,
    phase_estimator: PhaseEstimator | None = None,
    learner_context: Context | None = None,
    known_warp: TimeWarp | None = None,
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Simulate one trial of T_i = ``period_s`` from the start state; no learning.

    Starts the learner's trial (its period, an empty sample log), sets time 0
    and the physical start state, clears the loggers, resets the integrator,
    ``Initialize()``, ``AdvanceTo(T_i)``, logs the end point. Returns what the
    loggers recorded, by name. The learner's samples of the trial stay in its
    context for its forced update. ``integration_config``: the simulator's
    configuration (read from it when None; a trial loop reads it once).
    ``learner_context``: the learner's own context when it is not in the
    diagram (trajectory playback, see :func:`learner_context_of`).
    ``known_warp``: the trial's phase map when the robot knows it
    (oracle-phase): the learner plays and learns with it.
    """
    context = simulator.get_mutable_context()
    period_s = float(period_s)
    own_context = learner_context
    learner_context = learner_context_of(learner, context, learner_context)
    if own_context is not None:
        own_context.SetTime(0.0)
    learner.start_trial(learner_context, period_s, playback_period_s, known_warp)
    estimator = phase_estimator
    if estimator is not None:  # online: phase 0 at the predicted (or known) rate
        estimator.start_trial(
            estimator.GetMyMutableContextFromRoot(context),
            playback_period_s or period_s,
            learner.learning_state(learner_context).phase_template,
        )
    context.SetTime(0.0)
    reset_physical_state(context)
    for logger in loggers.values():
        logger.FindMutableLog(context).Clear()
    # Forget the step size the last trial ended with, so a trial's numbers do
    # not depend on the trials before it (a resumed run equals an unbroken one).
    if integration_config is None:
        integration_config = trial_configuration(simulator)
    simulator.get_mutable_integrator().Reset()
    apply_simulator_config(integration_config, simulator)  # Reset() clears it
    # A trial that error control would cut into ever smaller steps (a stiff
    # loop the step estimate did not foresee, a gain of 1e12) stops as failed
    # once a step would be shorter than the budget allows, instead of running
    # for hours: the integrator throws, the run stops as diverged.
    integrator = simulator.get_mutable_integrator()
    integrator.set_requested_minimum_step_size(period_s / MAX_STEPS_TAKEN_PER_TRIAL)
    integrator.set_throw_on_minimum_step_size_violation(True)
    simulator.Initialize()
    simulator.AdvanceTo(period_s)
    diagram.ForcedPublish(context)  # loggers record t = T_i
    if own_context is not None:  # beside the diagram: its time follows the trial's
        own_context.SetTime(context.get_time())
    return {name: read_log(logger, context) for name, logger in loggers.items()}


# (iteration, T_i, the loggers' signals by name) -> (times, learning signal,
# phase signal or None): a trial's samples for IterativeLearner.record_trial
LearningSamples = Callable[
    [int, float, dict], tuple[np.ndarray, np.ndarray, np.ndarray | None]
]


def run_trials(
    diagram: Diagram,
    simulator: Simulator,
    learner: IterativeLearner,
    loggers: dict[str, VectorLogSink],
    periods_s: Iterable[float],
    reset_physical_state: Callable[[Context], None],
    first_iteration: int = 1,
    start_trial: Callable[[Context, int, float], None] | None = None,
    playback_periods_s: Sequence[float] | None = None,
    phase_estimator: PhaseEstimator | None = None,
    learning_samples: LearningSamples | None = None,
    fixed_step_s: Callable[[float], float | None] | None = None,
    learner_context: Context | None = None,
    known_warp: Callable[[int, float], TimeWarp | None] | None = None,
) -> Iterator[TrialLog]:
    """Run one trial per period; yields each trial's log after its learning update.

    Besides the loggers' signals, each log holds ``PLAYED`` (when there is a
    logger): the learner's signal at the loggers' sample times, read from the
    learner's state before it learns.

    Args:
        diagram: the experiment's diagram.
        simulator: its Simulator (the one and only).
        learner: the diagram's learner.
        loggers: the loggers to read after each trial, by name.
        periods_s: T_i for each trial to run.
        reset_physical_state: puts the plant (and any filter) at its start state
            in the root context; must not touch the learner.
        first_iteration: the number of the first trial yielded.
        start_trial: called with (root context, iteration, T_i) before each
            trial (e.g. to set the trial's warp); must not touch the learner.
        playback_periods_s: the period the learner plays each trial's signal
            at (the robot's prediction of T_i); T_i itself when None.
        phase_estimator: the diagram's online phase estimate (None: none).
        learning_samples: for a learner with trajectory playback: computes the
            learner's samples from the loggers' signals after each trial (and
            may add signals to them, e.g. the desired output); see
            :data:`LearningSamples`.
        fixed_step_s: the fixed step of a trial played at a period (the
            playback's knot spacing, see ``CommonScenario.fixed_step_s``), or
            None for the simulator's own configuration.
        learner_context: the learner's own context when it is not in the
            diagram (see :func:`learner_context_of`).
        known_warp: (iteration, T_i) -> the trial's phase map when the robot
            knows it before the trial (period knowledge oracle-phase), or None.
    """
    own_context = learner_context
    learner_context = learner_context_of(
        learner, simulator.get_mutable_context(), own_context
    )
    integration_config = trial_configuration(simulator)
    for offset, period_s in enumerate(periods_s):
        if start_trial is not None:
            start_trial(
                simulator.get_mutable_context(), first_iteration + offset, period_s
            )
        played_s = (
            None if playback_periods_s is None else float(playback_periods_s[offset])
        )
        warp = (
            None
            if known_warp is None
            else known_warp(first_iteration + offset, float(period_s))
        )
        config = integration_config
        step_s = None if fixed_step_s is None else fixed_step_s(played_s or period_s)
        if step_s is not None and warp is None:  # fixed steps at the playback's knots
            config = copy.copy(integration_config)
            config.use_error_control = False
            config.max_step_size = step_s
        signals = simulate_trial(
            diagram,
            simulator,
            learner,
            loggers,
            period_s,
            reset_physical_state,
            config,
            played_s,
            phase_estimator,
            own_context,
            warp,
        )
        if learning_samples is not None:  # the per-step path in C++
            learner.record_trial(
                learner_context,
                *learning_samples(first_iteration + offset, float(period_s), signals),
            )
        if signals:  # the loggers all sample at the same steps
            times = next(iter(signals.values()))[0]
            signals[PLAYED] = (times, learner.played_signal(learner_context, times))
        learner.ExecuteForcedEvents(learner_context, publish=False)  # eq. (23)/(27)
        yield TrialLog(first_iteration + offset, float(period_s), signals)


class PartsExperiment:
    """An Experiment whose diagram, learner and loggers are its ``parts``'."""

    @property
    def diagram(self) -> Diagram:
        return self.parts.diagram

    @property
    def learner(self) -> IterativeLearner:
        return self.parts.learner

    @property
    def loggers(self) -> dict:
        return self.parts.loggers

    @property
    def phase_estimator(self) -> PhaseEstimator | None:
        return self.parts.phase_estimator


class RunStoppedError(RuntimeError):
    """A run stopped at iteration ``iteration`` (the iterations before it are kept)."""

    verb = "stopped"

    def __init__(self, iteration: int, reason: str):
        super().__init__(f"iteration {iteration} {self.verb}: {reason}")
        self.iteration = iteration
        self.reason = reason


class DivergenceError(RunStoppedError):
    """Iteration ``iteration`` went non-finite or too large."""

    verb = "diverged"


class TrialStoppedError(RuntimeError):
    """Raised by ``measure``: this trial shows the run cannot go on (one line why)."""


def run_learning(
    experiment: Experiment,
    periods_s: np.ndarray,
    scenario: CommonScenario,
    summary_header: dict,
    out=None,
    resume: Checkpoint | None = None,
    progress: Callable[[dict], None] | None = None,
    on_trial: Callable[[TrialLog, dict], None] | None = None,
    force: bool = False,
) -> Checkpoint:
    """The learning run: trials from the next iteration to the last.

    Args:
        experiment: the diagram, its simulator and learner, how to reset and
            measure a trial (see :class:`Experiment`).
        periods_s: T_i of every iteration of the run.
        scenario: the run's scenario (its divergence_max_error; saved with the run).
        summary_header: the summary's fields before "iterations".
        out: a folder to write the run's files into after every iteration.
        resume: a Checkpoint to continue from (its learner state is put into the
            learner's context first); None starts afresh.
        progress: called with each iteration's summary record.
        on_trial: called with each trial's log and measured arrays (drawing).
        force: write into ``out`` even if it holds another run (deleting it).
    Raises:
        RunFolderError: ``out`` is locked by another run, or holds another run
            (without ``resume`` or ``force``).
        RunStoppedError: after writing every iteration before the one that stopped
            (DivergenceError when it diverged).
    """
    checkpoint = resume or Checkpoint(
        {**summary_header, "iterations": []}, {"periods": periods_s}
    )
    if resume is not None:  # the run may be extended: its finished part must agree
        done = len(resume.summary["iterations"])
        before = np.asarray(resume.trajectories.get("periods", periods_s))[:done]
        if before.shape != periods_s[:done].shape or not np.array_equal(
            before, periods_s[:done]
        ):
            raise InputError(
                "cannot resume: the scenario gives other periods for the "
                f"{done} iterations already run"
            )
        resume.trajectories["periods"] = periods_s
    simulator, learner = experiment.simulator, experiment.learner
    context = simulator.get_mutable_context()
    own_context = getattr(experiment, "learner_context", None)
    if checkpoint.learning_state is not None:  # checked before anything is written
        learner.set_learning_state(
            learner_context_of(learner, context, own_context),
            checkpoint.learning_state,
        )
    writer = (
        RunWriter(out, dump_scenario(scenario), force=force, resume=resume)
        if out is not None
        else None
    )
    first = len(checkpoint.summary["iterations"]) + 1
    knowledge = scenario.knowledge()
    # None: the robot knows T_i
    playback = knowledge.playback_periods(periods_s, scenario.periods.desired_period_s)
    trials = run_trials(
        experiment.diagram,
        simulator,
        learner,
        experiment.loggers,
        periods_s[first - 1 :],
        experiment.reset_physical_state,
        first_iteration=first,
        start_trial=getattr(experiment, "start_trial", None),
        playback_periods_s=None if playback is None else playback[first - 1 :],
        phase_estimator=getattr(experiment, "phase_estimator", None),
        learning_samples=getattr(experiment, "learning_samples", None),
        fixed_step_s=scenario.fixed_step_s,
        learner_context=own_context,
        known_warp=scenario.trial_warp if knowledge.knows_phase else None,
    )
    try:
        _learn(
            experiment, trials, first, checkpoint, writer, scenario, progress, on_trial
        )
    finally:  # finished, stopped or interrupted: trajectories.npz holds what ran
        if writer is not None:
            writer.finish(checkpoint)
    return checkpoint


def _learn(experiment, trials, first, checkpoint, writer, scenario, progress, on_trial):
    divergence_max_error = scenario.divergence_max_error
    learner = experiment.learner
    context = experiment.simulator.get_mutable_context()
    iteration = first
    while True:
        try:
            trial = next(trials)
        except StopIteration:
            break
        except RuntimeError as error:  # the integrator gave up: the state blew up
            reason = " ".join(str(error).split())[:300]
            raise DivergenceError(
                iteration, f"the simulation failed ({reason})"
            ) from None
        try:
            record, arrays = experiment.measure(trial)
        except TrialStoppedError as error:
            raise RunStoppedError(trial.iteration, str(error)) from None
        playback = scenario.knowledge().playback_periods(
            checkpoint.trajectories["periods"], scenario.periods.desired_period_s
        )
        if playback is not None:  # what the robot played the trial at
            record["played_period"] = float(playback[trial.iteration - 1])
        if not np.isfinite(record["max_error"]):
            raise DivergenceError(trial.iteration, "max_error is not finite")
        if record["max_error"] > divergence_max_error:
            raise DivergenceError(
                trial.iteration,
                f"max_error {record['max_error']:.4g} exceeds the scenario's "
                f"divergence_max_error {divergence_max_error:.4g}",
            )
        checkpoint.learning_state = learner.learning_state(
            learner_context_of(
                learner, context, getattr(experiment, "learner_context", None)
            )
        )
        record.update(
            phase_metrics(
                scenario,
                trial,
                checkpoint.learning_state,
                None
                if learner.phase_template_given
                else float(checkpoint.trajectories["periods"][0]),
            )
        )
        checkpoint.summary["iterations"].append(record)
        checkpoint.trajectories.update(arrays)
        if writer is not None:
            writer.write(checkpoint, trial.iteration, arrays)
        if on_trial is not None:
            on_trial(trial, arrays)
        if progress is not None:
            progress(record)
        iteration = trial.iteration + 1
