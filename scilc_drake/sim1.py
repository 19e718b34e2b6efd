"""Simulation I: the scalar nonlinear system, proposed (stretch) vs zero-fill."""

from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import Adder, Gain

from scilc_drake.ilc import (
    DTypeLaw,
    LearningGrid,
    PeriodVaryingILC,
    Variation,
    convergence_bound,
    make_alignment,
)
from scilc_drake.scenarios import CommonScenario
from scilc_drake.systems.learner import IterativeLearner
from scilc_drake.systems.paced_signal import PacedSignal
from scilc_drake.systems.scalar_plant import ScalarNonlinearPlant


def sim1_desired_output(task_time_s):
    """y_d(t) = sin(0.5 pi t) + sin(2 pi t / 7) (Simulation I)."""
    return np.sin(0.5 * np.pi * task_time_s) + np.sin(2 * np.pi * task_time_s / 7)


@dataclass
class Sim1Settings(CommonScenario):
    """The Simulation I scenario: the paper's values, plus the choices it leaves open.

    The shared fields (method, variation, periods, grid, integrator, ...) are
    CommonScenario's. Loaded from YAML with ``yaml_load_typed``.
    """

    iterations: int = 60
    integrator_accuracy: float = 1e-5
    divergence_max_error: float = 1e3
    # beta_0 .. beta_m
    learning_rates: list[float] = field(
        default_factory=lambda: [0.2, 0.18, 0.16, 0.14, 0.12]
    )
    # the plant dx/dt = a sin x + b cos x + B u, y = C x, eq. (15)
    sin_coefficient: float = 0.5
    cos_coefficient: float = 0.8
    input_gain: float = 12.0
    output_gain: float = 0.05
    # x(0)
    initial_state: float = 0.0

    def validate(self) -> None:
        """Raises ValueError with a one-line message for the first bad field."""
        self.validate_common()
        for name in ("input_gain", "output_gain", "sin_coefficient", "cos_coefficient",
                     "initial_state"):  # fmt: skip
            if not np.isfinite(getattr(self, name)):
                raise ValueError(f"{name} must be finite")

    def trial_periods(self) -> np.ndarray:
        listed = self.listed_periods()
        return self.gaussian() if listed is None else listed

    def make_ilc(self) -> PeriodVaryingILC:
        grid = LearningGrid.from_step(self.desired_period_s, self.grid_step_s)
        return PeriodVaryingILC(
            grid, make_alignment(self.method), DTypeLaw(self.learning_rates)
        )

    def bound(self) -> float:
        """Bound (24) with C B (0.05 * 12 = 0.6 in the paper)."""
        return convergence_bound(
            self.learning_rates, self.output_gain * self.input_gain
        )


@dataclass
class Sim1Diagram:
    diagram: Diagram
    plant: ScalarNonlinearPlant
    learner: IterativeLearner
    loggers: dict


def build_sim1_diagram(settings: Sim1Settings) -> Sim1Diagram:
    """Plant + learner + paced desired signal + error, with loggers.

    ``learning_signal`` of the learner is e* = y_d,i - y (eq. 17/20), its
    ``signal`` the plant's input u_i(t).
    """
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem(
        "plant",
        ScalarNonlinearPlant(
            sin_coefficient=settings.sin_coefficient,
            cos_coefficient=settings.cos_coefficient,
            input_gain=settings.input_gain,
            output_gain=settings.output_gain,
            initial_state=settings.initial_state,
        ),
    )
    learner = builder.AddNamedSystem(
        "learner",
        settings.make_learner(settings.make_ilc(), 0.0),  # u_0 = 0
    )
    desired = builder.AddNamedSystem(
        "desired",
        PacedSignal(
            sim1_desired_output,
            1,
            settings.desired_period_s,
            Variation.parse(settings.variation),
        ),
    )
    negate = builder.AddNamedSystem("negate_output", Gain(-1.0, 1))
    error = builder.AddNamedSystem("error", Adder(2, 1))
    builder.Connect(learner.GetOutputPort("signal"), plant.GetInputPort("input"))
    builder.Connect(
        learner.GetOutputPort("trial_period"), desired.GetInputPort("trial_period")
    )
    builder.Connect(plant.GetOutputPort("output"), negate.get_input_port())
    builder.Connect(desired.GetOutputPort("desired"), error.get_input_port(0))
    builder.Connect(negate.get_output_port(), error.get_input_port(1))
    builder.Connect(error.get_output_port(), learner.GetInputPort("learning_signal"))

    loggers = settings.add_loggers(
        builder,
        {
            "output": plant.GetOutputPort("output"),
            "desired": desired.GetOutputPort("desired"),
        },
    )
    return Sim1Diagram(builder.Build(), plant, learner, loggers)


def run_sim1(
    settings: Sim1Settings, progress=None, out=None, resume=None
) -> tuple[dict, dict]:
    """Run Simulation I; returns (summary, trajectories).

    Args:
        settings: the scenario (validated here).
        progress: optional callable(iteration_record) called after each trial.
        out: a folder to write summary.json, trajectories.npz, scenario.yaml and
            checkpoint.npz into after every iteration; None writes nothing.
        resume: a Checkpoint to continue from (see experiment.load_checkpoint).
    Raises:
        DivergenceError: a trial diverged (the files hold every iteration before).
    """
    from scilc_drake.experiment import PLAYED, run_learning
    from scilc_drake.results import error_metrics, iteration_key

    settings.validate()
    periods = settings.trial_periods()
    parts = build_sim1_diagram(settings)
    simulator = settings.make_simulator(parts.diagram)

    def reset_plant(context):
        plant_context = parts.plant.GetMyMutableContextFromRoot(context)
        plant_context.SetContinuousState([settings.initial_state])

    def measure(trial):
        output, desired = trial.values("output")[:, 0], trial.values("desired")[:, 0]
        record = {"iteration": trial.iteration, "period": trial.period_s}
        record.update(error_metrics(desired - output))
        i = trial.iteration
        arrays = {
            iteration_key("time", i): trial.times("output"),
            iteration_key("output", i): output,
            iteration_key("desired", i): desired,
            iteration_key("input", i): trial.values(PLAYED)[:, 0],
        }
        return record, arrays

    header = {
        "simulation": "sim1",
        "method": settings.method,
        "variation": settings.variation,
        "seed": settings.seed,
        "bound_24": settings.bound(),
        "C_B": settings.output_gain * settings.input_gain,
    }
    checkpoint = run_learning(
        parts.diagram,
        simulator,
        parts.learner,
        parts.loggers,
        periods,
        reset_plant,
        measure,
        settings,
        header,
        out=out,
        resume=resume,
        progress=progress,
    )
    return checkpoint.summary, checkpoint.trajectories
