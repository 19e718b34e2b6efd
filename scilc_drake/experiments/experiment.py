"""The trial loop shared by both simulations (the one Simulator of repeated trials).

One Simulator per experiment. Per iteration i (``simulate_trial``): start the
learner's trial (T_i, an empty sample log), set time 0, reset the physical
state (never what the learner learned), clear the loggers, reset the
integrator, ``Initialize()``, ``AdvanceTo(T_i)``, log the end point; then read
the signal the learner played and fire its forced update (``run_trials``). The
learned state never leaves the learner's Context.
"""

from __future__ import annotations

import copy
import hashlib
import json
import os
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np
from pydrake.systems.analysis import (
    ApplySimulatorConfig,
    ExtractSimulatorConfig,
    Simulator,
    SimulatorConfig,
)
from pydrake.systems.framework import Context, Diagram, DiagramBuilder, TriggerType
from pydrake.systems.primitives import LogVectorOutput, VectorLogSink

from scilc_drake.core.errors import InputError
from scilc_drake.core.files import read_user_file
from scilc_drake.core.ilc import LearningState, PeriodVaryingILC, TimeWarp, Variation
from scilc_drake.core.results import (
    CHECKPOINT,
    ITERATION_PATTERNS,
    ITERATIONS_FOLDER,
    RUN_FILES,
    SCENARIO_FILE,
    SUMMARY_FILE,
    TRAJECTORIES_FILE,
    WRITTEN_FILES,
    RunFolderError,
    RunFolderLock,
    remove_written,
    write_json,
    write_npz,
    write_text,
)
from scilc_drake.core.yaml_safety import MAX_CHARS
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


# ---- what every experiment's diagram is built with -----------------------------
def make_learner(
    scenario: CommonScenario,
    ilc: PeriodVaryingILC,
    initial_signal,
    phase_signal_size: int = 0,
    phase_template=None,
    trajectory_playback: bool = False,
) -> IterativeLearner:
    """The IterativeLearner for ``ilc`` with the scenario's sampling; with a
    ``phase_signal`` input of ``phase_signal_size`` when the scenario uses one
    (method phase, period knowledge online) and a ``phase`` input when its
    period knowledge estimates the phase online; ``trajectory_playback``: the
    per-step path in C++ (see IterativeLearner)."""
    uses_phase = scenario.uses_phase_signal
    return IterativeLearner(
        ilc,
        initial_signal,
        sample_period_s=scenario.ilc.sample_period_s,
        phase_signal_size=phase_signal_size if uses_phase else 0,
        phase_template=phase_template if uses_phase else None,
        online_phase=scenario.knowledge().online,
        trajectory_playback=trajectory_playback,
        warp_harmonics=(
            scenario.periods.warp_harmonics if scenario.knowledge().knows_phase else 0
        ),
    )


def connect_phase_signal(
    scenario: CommonScenario,
    builder: DiagramBuilder,
    learner: IterativeLearner,
    phase_signal,
) -> PhaseEstimator | None:
    """Wire the phase signal (an output port) into the learner, and through the
    period knowledge's estimator (online: a PhaseEstimator) into its ``phase``.

    Returns the estimator (None unless online): the trial loop starts it with
    the learner (``run_trials``' ``phase_estimator``). Nothing is added when
    the scenario uses no phase signal.
    """
    if not scenario.uses_phase_signal:
        return None
    builder.Connect(phase_signal, learner.GetInputPort("phase_signal"))
    estimator = scenario.knowledge().add_estimator(
        builder, learner.ilc.grid, phase_signal
    )
    if estimator is not None:
        builder.Connect(estimator.GetOutputPort("phase"), learner.GetInputPort("phase"))
    return estimator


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


def add_loggers(scenario: CommonScenario, builder: DiagramBuilder, ports: dict) -> dict:
    """Loggers on ``ports`` (name -> output port) that record when the learner
    samples (every period, or every step) and on forced publish (t = T_i)."""
    sampling = (
        TriggerType.kPeriodic
        if scenario.ilc.sample_period_s > 0
        else TriggerType.kPerStep
    )
    triggers = {sampling, TriggerType.kForced}
    return {
        name: LogVectorOutput(port, builder, triggers, scenario.ilc.sample_period_s)
        for name, port in ports.items()
    }


# Steps a trial may take at most: ten times what the scenario's step estimate
# allows (MAX_STEPS_PER_TRIAL), so only a trial the estimate got badly wrong
# meets it (about a minute of wall time at ~20 us a step)
MAX_STEPS_TAKEN_PER_TRIAL = 10 * MAX_STEPS_PER_TRIAL


def make_simulator(scenario: CommonScenario, diagram: Diagram) -> Simulator:
    """A Simulator for ``diagram`` with the scenario's ``simulator`` (Drake's
    SimulatorConfig: error-controlled RK3 unless the scenario says otherwise)."""
    simulator = Simulator(diagram)
    apply_simulator_config(scenario.simulator, simulator)
    return simulator


def apply_simulator_config(config: SimulatorConfig, simulator: Simulator) -> None:
    """Drake's ApplySimulatorConfig, leaving an integrator that can be read back.

    An error-controlled scheme run with fixed steps (``use_error_control:
    false``) gets no accuracy from Apply, and Drake 1.51.1's
    ExtractSimulatorConfig then aborts the whole process (its accuracy in use is
    NaN). Fixed steps ignore the accuracy, so setting the config's is harmless.
    """
    ApplySimulatorConfig(config, simulator)
    integrator = simulator.get_mutable_integrator()
    if integrator.get_fixed_step_mode():
        try:
            integrator.set_target_accuracy(config.accuracy)
        except RuntimeError:  # a scheme without error estimation: nothing to read
            pass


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


@dataclass
class Checkpoint:
    """A run's state after its last completed iteration (what --resume reads).

    ``scenario_sha256`` is the hash of the scenario.yaml the run was written
    with (None for runs written before it was kept).
    """

    summary: dict
    trajectories: dict
    learning_state: LearningState | None = None
    scenario_sha256: str | None = None
    folder: Path | None = None  # where it was read from (None: not from a folder)


def scenario_hash(scenario_yaml: str) -> str:
    return hashlib.sha256(scenario_yaml.encode()).hexdigest()


def holds_a_run(out) -> bool:
    """Whether folder ``out`` holds a run's files (or a started run's iterations)."""
    out = Path(out)
    return any((out / name).exists() for name in RUN_FILES) or any(
        (out / ITERATIONS_FOLDER).glob("*.npz")
    )


def iteration_file(out: Path, iteration: int) -> Path:
    return Path(out) / ITERATIONS_FOLDER / f"{iteration:03d}.npz"


class RunWriter:
    """Writes a run's files, each atomically, at a cost that does not grow.

    After every iteration: ``iterations/007.npz`` (that iteration's arrays,
    uncompressed), then ``checkpoint.npz`` (the summary, the periods and the
    learner's state: what --resume reads, of constant size), then
    ``summary.json``. When the run ends (finished, stopped or interrupted),
    :meth:`finish` writes ``trajectories.npz``, every iteration in one file.
    A kill at any moment leaves every file old or new, never torn, and
    ``iterations/`` holds every completed iteration's arrays.
    """

    def __init__(
        self,
        out,
        scenario_yaml: str,
        force: bool = False,
        resume: Checkpoint | None = None,
    ):
        """Lock ``out`` and write scenario.yaml.

        ``resume``: the checkpoint a resumed run continues. In its own folder
        its summary.json and trajectories.npz are written again from it (a
        damaged one is repaired); into another folder every finished
        iteration is copied first, so the new folder is a whole run.

        Raises:
            RunFolderError: ``out`` is locked by another run, holds another
                run and is neither resumed in place nor ``force`` given
                (``force`` deletes only that run's files), or is a folder of
                another kind (a sweep's, a study's).
        """
        self.out = Path(out)
        in_place = resume is not None and (
            resume.folder is None or Path(resume.folder).resolve() == self.out.resolve()
        )
        self.lock = RunFolderLock(self.out, kind="run")
        try:
            if not in_place and holds_a_run(self.out):
                legacy = all(  # a run of a scilc from before identities
                    (self.out / name).is_file()
                    for name in (SUMMARY_FILE, SCENARIO_FILE)
                )
                if not (self.lock.identified_before or legacy):
                    found = [n for n in RUN_FILES if os.path.lexists(self.out / n)]
                    raise RunFolderError(
                        f"{self.out} holds files that are not a scilc run's "
                        f"({', '.join(found) or ITERATIONS_FOLDER}); scilc does not "
                        "replace them (not even with --force): choose another --out"
                    )
                if not force:
                    raise RunFolderError(
                        f"{self.out} holds another run: continue it with --resume "
                        f"{self.out}, replace it with --force, or choose another --out"
                    )
                remove_written(self.out, WRITTEN_FILES, ITERATION_PATTERNS)
            self.scenario_sha256 = scenario_hash(scenario_yaml)
            write_text(self.out / SCENARIO_FILE, scenario_yaml)
            if resume is not None:
                self._write_resumed(resume, copy=not in_place)
        except BaseException:
            self.lock.release(discard=True)  # the lock and identity it made go
            raise

    def _write_resumed(self, checkpoint: Checkpoint, copy: bool) -> None:
        done = len(checkpoint.summary["iterations"])
        if copy:
            for iteration in range(1, done + 1):
                suffix = f"_{iteration:03d}"
                arrays = {
                    key: value
                    for key, value in checkpoint.trajectories.items()
                    if key.endswith(suffix)
                }
                write_npz(iteration_file(self.out, iteration), arrays, compressed=False)
        if done:  # trajectories.npz follows in finish(), as after any run
            self._write_checkpoint(checkpoint)

    def write(self, checkpoint: Checkpoint, iteration: int, arrays: dict) -> None:
        write_npz(iteration_file(self.out, iteration), arrays, compressed=False)
        self._write_checkpoint(checkpoint)

    def _write_checkpoint(self, checkpoint: Checkpoint) -> None:
        state = checkpoint.learning_state
        header = {"summary_json": np.array(json.dumps(checkpoint.summary))}
        header["periods"] = np.asarray(checkpoint.trajectories["periods"])
        header["scenario_sha256"] = np.array(self.scenario_sha256)
        if state is not None:
            header["learner/signal_history"] = state.signal_history
            header["learner/term_history"] = state.term_history
            header["learner/iteration"] = np.array(state.iteration)
            if state.phase_template is not None:
                header["learner/phase_template"] = state.phase_template
            header["learner/trial_warp"] = np.asarray(state.trial_warp, dtype=float)
            if state.pace_history is not None:  # a pace basis (ilc.pace_basis)
                header["learner/pace_history"] = state.pace_history
                header["learner/pace_design"] = state.pace_design
        write_npz(self.out / CHECKPOINT, header, compressed=False)
        write_json(self.out / SUMMARY_FILE, checkpoint.summary)

    def finish(self, checkpoint: Checkpoint) -> None:
        try:
            if checkpoint.summary["iterations"]:
                write_npz(self.out / TRAJECTORIES_FILE, checkpoint.trajectories)
        finally:
            self.lock.release()


def load_checkpoint(out) -> tuple[str, Checkpoint]:
    """(scenario YAML, checkpoint) of an interrupted run in folder ``out``.

    Reads ``checkpoint.npz`` and the arrays of its completed iterations from
    ``iterations/`` (or, for a run written before that folder existed, from
    the checkpoint itself). Every file is checked; a damaged one is named.
    """
    out = Path(out)
    if not out.is_dir():
        what = "does not exist" if not os.path.lexists(out) else "is not a folder"
        raise InputError(f"cannot resume: {out} {what}")
    scenario_path, checkpoint_path = out / SCENARIO_FILE, out / CHECKPOINT
    for path in (scenario_path, checkpoint_path):
        if not path.is_file():
            raise InputError(f"cannot resume: {path} is missing")
    try:
        with np.load(checkpoint_path) as data:
            summary = json.loads(str(data["summary_json"]))
            trajectories = {
                k.removeprefix("trajectory/"): data[k]
                for k in data.files
                if k.startswith("trajectory/")
            }
            if "periods" in data.files:
                trajectories["periods"] = data["periods"]
            stored_hash = (
                str(data["scenario_sha256"])
                if "scenario_sha256" in data.files
                else None
            )
            state = None
            if "learner/iteration" in data.files:
                state = LearningState(
                    data["learner/signal_history"],
                    data["learner/term_history"],
                    int(data["learner/iteration"]),
                    data["learner/phase_template"]
                    if "learner/phase_template" in data.files
                    else None,
                    tuple(data["learner/trial_warp"].tolist())
                    if "learner/trial_warp" in data.files
                    else (),
                    data["learner/pace_history"]
                    if "learner/pace_history" in data.files
                    else None,
                    data["learner/pace_design"]
                    if "learner/pace_design" in data.files
                    else None,
                )
    except Exception as error:  # zipfile.BadZipFile, OSError, ValueError, KeyError
        raise InputError(
            f"cannot resume: {checkpoint_path} is unreadable ({error})"
        ) from None
    done = len(summary.get("iterations", []))
    for iteration in range(1, done + 1):
        path = iteration_file(out, iteration)
        if f"time_{iteration:03d}" in trajectories and not path.is_file():
            continue  # an old-format checkpoint holds the arrays itself
        try:
            with np.load(path) as data:
                trajectories.update({k: data[k] for k in data.files})
        except Exception as error:
            raise InputError(f"cannot resume: {path} is unreadable ({error})") from None
    try:
        scenario_yaml = read_user_file(scenario_path, "scenario file", MAX_CHARS)
    except (OSError, UnicodeDecodeError) as error:
        raise InputError(
            f"cannot resume: {scenario_path} is unreadable ({error})"
        ) from None
    if stored_hash is not None and scenario_hash(scenario_yaml) != stored_hash:
        raise InputError(
            f"cannot resume: {scenario_path} was changed after the run wrote its "
            f"checkpoint (the iterations so far ran another scenario); restore it, "
            "or start a new run"
        )
    return scenario_yaml, Checkpoint(summary, trajectories, state, stored_hash, out)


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
