"""Output-tracking ILC on any Drake system: your plant, the paper's learning.

Simulation I is one instance (the scalar plant of eq. 15 and its y_d); any
Drake system with a vector input port u and a vector output port y of the
same size runs through the same diagram, trial loop, alignments, laws,
checkpoints and files::

    from scilc_drake.experiments.scenario_fields import with_fields
    from scilc_drake.experiments.scenarios import Sim1Settings
    from scilc_drake.experiments.tracking import run_tracking

    summary, trajectories = run_tracking(
        my_plant,                      # e.g. a LinearSystem, a Diagram
        lambda t: np.sin(0.5 * t),     # y_d(task time), or desired_from_csv(...)
        with_fields(Sim1Settings(), learning_rates=[0.5], memory_m=0),  # ILC, periods
        initial_state=[0.0, 0.0],      # the plant's state at every trial start
        out="results/mine",
    )

The learner's learning signal is e* = y_d,i - y (eq. 17/20) and its signal
the plant's input u_i(t); the D-type law (23) learns with the scenario's
beta_j (identity learning gain: the plant's C B should be positive definite
for the bound (24) to be below 1).

**The per-step path is Drake's C++** (``per_step="drake"``, the default): the
trial's input is a ``TrajectorySource`` holding the learned grid's cubic at
the trial's playback period (the learner sets it before each trial), one
logger records y, and y_d,i and e* are computed after the trial from the
logged times (NumPy): no Python runs during a trial's steps unless the plant
itself is Python. The learner owns what it learned and updates between trials
as before. ``per_step="python"`` keeps the learner in the loop (it plays
``signal`` and samples e* from an Adder at every step), the path the online
phase always takes (its timing is known only during the trial). Both give
the same numbers up to rounding (tests/test_tracking_paths.py).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import (
    Context,
    Diagram,
    DiagramBuilder,
    InputPort,
    OutputPort,
    System,
)
from pydrake.systems.primitives import Adder, Gain, TrajectorySource

from scilc_drake.core.errors import InputError
from scilc_drake.core.ilc import (
    ChannelModel,
    LearningModel,
    Variation,
)
from scilc_drake.core.results import error_metrics, iteration_key
from scilc_drake.experiments.builders import (
    add_loggers,
    connect_phase_signal,
    make_learner,
    make_simulator,
)
from scilc_drake.experiments.experiment import (
    PHASE,
    PLAYED,
    PartsExperiment,
    TrialLog,
    run_learning,
    true_phase,
)
from scilc_drake.experiments.scenarios import CommonScenario, finite_or_none
from scilc_drake.systems.learner import IterativeLearner
from scilc_drake.systems.linearisation import linearised_model
from scilc_drake.systems.paced_signal import PacedSignal
from scilc_drake.systems.phase_estimator import PhaseEstimator

PER_STEP_PATHS = ("drake", "python")


@dataclass
class TrackingDiagram:
    """The tracking diagram's parts.

    ``playback`` is the TrajectorySource the learner plays through on the C++
    per-step path (None on the Python path, where ``desired`` is the paced
    y_d system instead); ``learning_samples`` (C++ path) computes y_d,i and
    e* from the logged output after a trial, for the trial loop. On the C++
    path the learner is not in ``diagram``: ``learner_context`` is its own
    context (pass it to the trial loop's functions).
    """

    diagram: Diagram
    plant: System
    learner: IterativeLearner
    loggers: dict
    desired: PacedSignal | None = None
    phase_estimator: PhaseEstimator | None = None  # online period knowledge
    playback: TrajectorySource | None = None
    learning_samples: Callable | None = None
    learner_context: Context | None = None  # the learner's own (C++ path)


def _port(system: System, given, kind: str):
    ports = (
        [system.get_input_port(k) for k in range(system.num_input_ports())]
        if kind == "input"
        else [system.get_output_port(k) for k in range(system.num_output_ports())]
    )
    if given is not None:
        if isinstance(given, InputPort | OutputPort):
            return given
        names = [port.get_name() for port in ports]
        if given not in names:
            raise InputError(
                f"the plant has no {kind} port {given!r}; its {kind} ports: "
                + ", ".join(names)
            )
        return ports[names.index(given)]
    if len(ports) != 1:
        raise InputError(
            f"the plant has {len(ports)} {kind} ports; name the one to use "
            f"({kind}_port=...)"
        )
    return ports[0]


def build_tracking_diagram(
    plant: System,
    desired_output: Callable,
    scenario: CommonScenario,
    input_port: str | None = None,
    output_port: str | None = None,
    initial_input=0.0,
    per_step: str = "drake",
    learning_model=None,
) -> TrackingDiagram:
    """Plant + learner (+ paced desired signal + error), with loggers.

    The learner's learning signal is e* = y_d,i - y (eq. 17/20), its signal
    the plant's input u_i(t). ``per_step``: "drake" plays the input through a
    TrajectorySource and logs y only (the learning signal follows from the
    log after the trial); "python" wires the learner into the loop. The
    online phase always takes the Python path.
    """
    if per_step not in PER_STEP_PATHS:
        raise InputError(
            f"per_step must be one of {', '.join(PER_STEP_PATHS)}, got {per_step!r}"
        )
    in_cpp = per_step == "drake" and not scenario.knowledge().online
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("plant", plant)
    plant_input = _port(plant, input_port, "input")
    plant_output = _port(plant, output_port, "output")
    size = plant_output.size()
    if plant_input.size() != size:
        raise InputError(
            f"the plant's input ({plant_input.size()}) and output ({size}) must "
            "have the same size for the D-type law"
        )
    ilc = scenario.make_ilc(model=learning_model)
    # the phase signal (method phase, online) is the trial's y_d,i(t); its
    # template y_d(s) on the grid is known
    learner = make_learner(
        scenario,
        ilc,
        initial_input,
        phase_signal_size=size,
        phase_template=np.reshape(
            desired_output(ilc.grid.points), (ilc.grid.num_points, size)
        )
        if scenario.uses_phase_signal
        else None,
        trajectory_playback=in_cpp,
    )
    if in_cpp:
        return _finish_cpp_path(
            builder, scenario, plant, plant_input, plant_output, learner, desired_output
        )
    learner = builder.AddNamedSystem("learner", learner)
    desired = builder.AddNamedSystem(
        "desired",
        PacedSignal(
            desired_output,
            size,
            scenario.periods.desired_period_s,
            Variation.parse(scenario.periods.variation),
            scenario.periods.warp_harmonics,
        ),
    )
    negate = builder.AddNamedSystem("negate_output", Gain(-1.0, size))
    error = builder.AddNamedSystem("error", Adder(2, size))
    builder.Connect(learner.GetOutputPort("signal"), plant_input)
    builder.Connect(
        learner.GetOutputPort("trial_period"), desired.GetInputPort("trial_period")
    )
    builder.Connect(plant_output, negate.get_input_port())
    builder.Connect(desired.GetOutputPort("desired"), error.get_input_port(0))
    builder.Connect(negate.get_output_port(), error.get_input_port(1))
    builder.Connect(error.get_output_port(), learner.GetInputPort("learning_signal"))
    logged = {"output": plant_output, "desired": desired.GetOutputPort("desired")}
    estimator = connect_phase_signal(
        scenario, builder, learner, desired.GetOutputPort("desired")
    )
    if estimator is not None:
        logged[PHASE] = estimator.GetOutputPort("phase")
    loggers = add_loggers(scenario, builder, logged)
    return TrackingDiagram(builder.Build(), plant, learner, loggers, desired, estimator)


def _finish_cpp_path(
    builder, scenario, plant, plant_input, plant_output, learner, desired_output
) -> TrackingDiagram:
    """The C++ per-step path: TrajectorySource -> plant -> logger, and the
    learner beside the diagram with a context of its own: it takes no part in
    a trial's steps, and a diagram holding a Python LeafSystem is never freed
    in pydrake 1.51.1 (Drake issue #23161: a sweep's worker would grow by
    ~0.7 MB a cell); this diagram holds none."""
    size = plant_output.size()
    learner_context = learner.CreateDefaultContext()
    playback = builder.AddNamedSystem(
        "playback", TrajectorySource(learner.playback_trajectory(learner_context))
    )
    learner.play_through(playback)
    builder.Connect(playback.get_output_port(), plant_input)
    loggers = add_loggers(scenario, builder, {"output": plant_output})
    uses_phase_signal = scenario.uses_phase_signal

    def learning_samples(iteration: int, period_s: float, signals: dict):
        """y_d,i at the logged times (the task at the trial's pace, its warp
        included), e* = y_d,i - y (eq. 17/20), and y_d,i as the phase signal."""
        times, output = signals["output"]
        task_time = true_phase(scenario, iteration, period_s, times)
        desired = np.reshape(desired_output(task_time), (times.size, size))
        signals["desired"] = (times, desired)
        return times, desired - output, desired if uses_phase_signal else None

    return TrackingDiagram(
        builder.Build(),
        plant,
        learner,
        loggers,
        playback=playback,
        learning_samples=learning_samples,
        learner_context=learner_context,
    )


@dataclass
class TrackingExperiment(PartsExperiment):
    """Output tracking as the trial loop runs it (see experiment.Experiment).

    Args:
        scenario: the ILC, the periods, the integrator (a CommonScenario with
            ``learning_rates``, ``make_ilc`` and ``bound``, e.g. Sim1Settings).
        parts: the diagram (:func:`build_tracking_diagram`).
        simulator: its Simulator.
        initial_state: the plant's continuous state at every trial's start, or
            ``reset_state(plant_context)`` for anything else.
        name: the summary's ``simulation``.
        system_CB: the plant's C B, for the bound (24) in the summary (left
            out when None).
    """

    scenario: CommonScenario
    parts: TrackingDiagram
    simulator: Simulator
    initial_state: Sequence[float] | None = None
    reset_state: Callable[[Context], None] | None = None
    name: str = "tracking"
    system_CB: float | np.ndarray | None = None

    def start_trial(self, context: Context, iteration: int, period_s: float) -> None:
        """Set the trial's warp (variation 'warp') in the desired signal."""
        warp = self.scenario.trial_warp(iteration, period_s)
        if warp is not None and self.parts.desired is not None:
            desired = self.parts.desired
            desired.set_warp(
                desired.GetMyMutableContextFromRoot(context), warp.coefficients
            )

    @property
    def learning_samples(self):
        """The C++ path's samples after a trial (None on the Python path)."""
        return self.parts.learning_samples

    @property
    def learner_context(self):
        """The learner's own context, on the C++ path; None when it is in the diagram."""
        return self.parts.learner_context

    def reset_physical_state(self, context: Context) -> None:
        plant_context = self.parts.plant.GetMyMutableContextFromRoot(context)
        if self.reset_state is not None:
            self.reset_state(plant_context)
        elif self.initial_state is not None:
            plant_context.SetContinuousState(list(self.initial_state))

    def measure(self, trial: TrialLog) -> tuple[dict, dict]:
        output, desired = trial.values("output"), trial.values("desired")
        played = trial.values(PLAYED)
        if output.shape[1] == 1:  # a scalar plant: (n,) arrays, as Simulation I
            output, desired, played = output[:, 0], desired[:, 0], played[:, 0]
        record = {"iteration": trial.iteration, "period": trial.period_s}
        record.update(error_metrics(desired - output))
        i = trial.iteration
        arrays = {
            iteration_key("time", i): trial.times("output"),
            iteration_key("output", i): output,
            iteration_key("desired", i): desired,
            iteration_key("input", i): played,
        }
        return record, arrays

    def summary_header(self) -> dict:
        scenario = self.scenario
        header = {
            "simulation": self.name,
            "method": scenario.ilc.method,
            "variation": scenario.periods.variation.name,
            "periods": "listed" if scenario.periods.listed_s else "gaussian",
            "seed": scenario.seed if scenario.uses_seed() else None,  # only if used
        }
        if scenario.ilc.pace_basis != "none":  # (absent: the single signal)
            header["pace_basis"] = scenario.ilc.pace_basis
        if self.system_CB is not None:
            # None for a model-based law (bound 24 is the D-type's)
            header["bound_24"] = finite_or_none(
                self.parts.learner.ilc.law.bound(self.system_CB)
            )
            header["C_B"] = (
                self.system_CB.tolist()
                if isinstance(self.system_CB, np.ndarray)
                else self.system_CB
            )
        return header


def plant_learning_model(
    plant: System, input_port, output_port, initial_state, initial_input
) -> LearningModel:
    """A model-based law's model of ``plant``: Drake's linearisation
    (FirstOrderTaylorApproximation) at the initial state with the input at
    u_1's mean, one SISO channel (the error falls by C x, dx/dt = A x + B v).
    InputError, in one line, for a plant Drake cannot differentiate, one
    with several inputs and outputs, or one with direct feedthrough."""
    if np.ndim(initial_input) > 1 and np.shape(initial_input)[1] > 1:
        raise InputError("the model-based laws linearise SISO plants only")
    u_port, y_port = (
        _port(plant, input_port, "input"),
        _port(plant, output_port, "output"),
    )
    if u_port.size() != 1 or y_port.size() != 1:
        raise InputError(
            "the model-based laws linearise SISO plants only (give run_tracking "
            "a learning_model= for this one)"
        )
    try:
        A, B, C, D = linearised_model(
            plant, u_port, y_port, initial_state, float(np.mean(initial_input))
        )
    except RuntimeError as error:
        raise InputError(
            "the model-based laws need the plant linearised, and Drake cannot "
            f"({' '.join(str(error).split())[:160]}); give run_tracking a "
            "learning_model="
        ) from None
    if np.any(D):
        raise InputError(
            "the plant feeds its input straight through (D != 0): the model-based "
            "laws' models are strictly proper; give run_tracking a learning_model="
        )
    if A.size == 0:
        raise InputError("the plant has no continuous state to linearise")
    return LearningModel((ChannelModel(A, B[:, :1], C[:1]),))


def run_tracking(
    plant: System,
    desired_output: Callable,
    scenario: CommonScenario,
    *,
    input_port: str | None = None,
    output_port: str | None = None,
    initial_state: Sequence[float] | None = None,
    reset_state: Callable[[Context], None] | None = None,
    initial_input=0.0,
    name: str = "tracking",
    system_CB=None,
    progress=None,
    out=None,
    resume=None,
    force: bool = False,
    per_step: str = "drake",
    learning_model=None,
) -> tuple[dict, dict]:
    """Learn to track ``desired_output`` with ``plant``; returns (summary, trajectories).

    Args:
        plant: a Drake system (LeafSystem or Diagram) with the input u and the
            output y (ports named by ``input_port``/``output_port`` when it has
            several).
        desired_output: y_d(task time), vectorised, e.g. :func:`desired_from_csv`.
        scenario: the ILC, periods and integrator (validated here).
        initial_state / reset_state: the plant's state at every trial's start.
        initial_input: u_1, a constant or the grid signal.
        name: the summary's ``simulation`` field.
        system_CB: the plant's C B (scalar or matrix): the summary then holds
            the bound (24) of the scenario's law for it.
        progress, out, resume, force: as for :func:`scilc_drake.experiments.sim1.run_sim1`.
        per_step: "drake" (the trial's steps in C++, see the module) or
            "python" (the learner in the loop).
        learning_model: a model-based law's model (a
            :class:`~scilc_drake.core.ilc.LearningModel`); None: the plant
            linearised by Drake at its initial state and input
            (:func:`plant_learning_model`).
    """
    scenario.validate()
    periods = scenario.trial_periods()
    if scenario.ilc.model_based and learning_model is None:
        learning_model = plant_learning_model(
            plant, input_port, output_port, initial_state, initial_input
        )
    parts = build_tracking_diagram(
        plant,
        desired_output,
        scenario,
        input_port,
        output_port,
        initial_input,
        per_step,
        learning_model,
    )
    experiment = TrackingExperiment(
        scenario,
        parts,
        make_simulator(scenario, parts.diagram),
        initial_state,
        reset_state,
        name,
        system_CB,
    )
    checkpoint = run_learning(
        experiment,
        periods,
        scenario,
        experiment.summary_header(),
        out=out,
        resume=resume,
        progress=progress,
        force=force,
    )
    return checkpoint.summary, checkpoint.trajectories
