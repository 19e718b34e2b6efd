"""Simulation I: the scalar nonlinear system, proposed (stretch) vs zero-fill."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Diagram, DiagramBuilder, TriggerType
from pydrake.systems.primitives import Adder, Gain, LogVectorOutput

from scilc_drake.ilc import (
    DTypeLaw,
    LearningGrid,
    PeriodVaryingILC,
    Variation,
    convergence_bound,
    gaussian_periods,
    make_alignment,
)
from scilc_drake.systems.learner import IterativeLearner
from scilc_drake.systems.paced_signal import PacedSignal
from scilc_drake.systems.scalar_plant import ScalarNonlinearPlant


def sim1_desired_output(task_time_s):
    """y_d(t) = sin(0.5 pi t) + sin(2 pi t / 7) (Simulation I)."""
    return np.sin(0.5 * np.pi * task_time_s) + np.sin(2 * np.pi * task_time_s / 7)


@dataclass
class Sim1Settings:
    """Simulation I as printed in the paper, plus the choices it leaves open."""

    method: str = (
        "stretch"  # alignment: 'stretch' (paper) or 'zero-fill' (Li, Xu & Huang)
    )
    variation: str = "speed"  # 'speed' or 'truncation' (DESIGN.md)
    iterations: int = 60
    seed: int = 0  # seeds the Gaussian periods
    desired_period_s: float = 10.0  # Td
    period_mean_s: float = 10.0
    period_std_s: float = 0.5
    learning_rates: tuple[float, ...] = (0.2, 0.18, 0.16, 0.14, 0.12)  # beta, m = 4
    input_gain: float = 12.0  # B
    output_gain: float = 0.05  # C
    initial_state: float = 0.0  # x(0)
    grid_step_s: float = 0.01  # the learning s-grid
    sample_period_s: float = 0.0  # learner and loggers: 0 = once per integrator step
    max_samples_per_second: float = 500.0  # the learner's buffer when sampling per step
    integrator_accuracy: float = 1e-5
    max_step_s: float = 0.1  # accuracy, not this cap, sets the steps
    periods_s: list[float] = field(default_factory=list)  # overrides the draw

    def trial_periods(self) -> np.ndarray:
        if self.periods_s:
            return np.asarray(self.periods_s[: self.iterations], dtype=float)
        return gaussian_periods(
            self.iterations, self.period_mean_s, self.period_std_s, self.seed
        )

    def make_ilc(self) -> PeriodVaryingILC:
        grid = LearningGrid.from_step(self.desired_period_s, self.grid_step_s)
        return PeriodVaryingILC(
            grid, make_alignment(self.method), DTypeLaw(self.learning_rates)
        )

    def bound(self) -> float:
        """Bound (24) with C B = 0.05 * 12 = 0.6."""
        return convergence_bound(
            self.learning_rates, self.output_gain * self.input_gain
        )


@dataclass
class Sim1Diagram:
    diagram: Diagram
    plant: ScalarNonlinearPlant
    learner: IterativeLearner
    loggers: dict


def build_sim1_diagram(settings: Sim1Settings, max_period_s: float) -> Sim1Diagram:
    """Plant + learner + paced desired signal + error, with loggers.

    ``learning_signal`` of the learner is e* = y_d,i - y (eq. 17/20), its
    ``signal`` the plant's input u_i(t).
    """
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem(
        "plant",
        ScalarNonlinearPlant(
            input_gain=settings.input_gain,
            output_gain=settings.output_gain,
            initial_state=settings.initial_state,
        ),
    )
    learner = builder.AddNamedSystem(
        "learner",
        IterativeLearner(
            settings.make_ilc(),
            initial_signal=0.0,  # u_0 = 0
            sample_period_s=settings.sample_period_s,
            max_samples_per_second=settings.max_samples_per_second,
            max_period_s=max_period_s,
        ),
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

    # Loggers record when the learner samples: every period, or every step.
    sampling = (
        TriggerType.kPeriodic if settings.sample_period_s > 0 else TriggerType.kPerStep
    )
    triggers = {sampling, TriggerType.kForced}
    loggers = {
        name: LogVectorOutput(port, builder, triggers, settings.sample_period_s)
        for name, port in {
            "output": plant.GetOutputPort("output"),
            "desired": desired.GetOutputPort("desired"),
            "input": learner.GetOutputPort("signal"),
        }.items()
    }
    return Sim1Diagram(builder.Build(), plant, learner, loggers)


def run_sim1(settings: Sim1Settings, progress=None) -> tuple[dict, dict]:
    """Run Simulation I; returns (summary, trajectories) as written to disk.

    Args:
        settings: the scenario.
        progress: optional callable(iteration_record) called after each trial.
    """
    from pydrake.systems.analysis import ApplySimulatorConfig, SimulatorConfig

    from scilc_drake.experiment import run_trials
    from scilc_drake.results import error_metrics, iteration_key

    periods = settings.trial_periods()
    parts = build_sim1_diagram(settings, max_period_s=max(periods.max() * 1.01, 1.0))
    simulator = Simulator(parts.diagram)
    ApplySimulatorConfig(
        SimulatorConfig(
            integration_scheme="runge_kutta3",
            accuracy=settings.integrator_accuracy,
            max_step_size=settings.max_step_s,
            use_error_control=True,
        ),
        simulator,
    )

    def reset_plant(context):
        plant_context = parts.plant.GetMyMutableContextFromRoot(context)
        plant_context.SetContinuousState([settings.initial_state])

    summary = {
        "simulation": "sim1",
        "method": settings.method,
        "variation": settings.variation,
        "seed": settings.seed,
        "bound_24": settings.bound(),
        "C_B": settings.output_gain * settings.input_gain,
        "iterations": [],
    }
    trajectories = {"periods": periods}
    for trial in run_trials(
        parts.diagram, simulator, parts.learner, parts.loggers, periods, reset_plant
    ):
        output, desired = trial.values("output")[:, 0], trial.values("desired")[:, 0]
        record = {"iteration": trial.iteration, "period": trial.period_s}
        record.update(error_metrics(desired - output))
        summary["iterations"].append(record)
        i = trial.iteration
        trajectories[iteration_key("time", i)] = trial.times("output")
        trajectories[iteration_key("output", i)] = output
        trajectories[iteration_key("desired", i)] = desired
        trajectories[iteration_key("input", i)] = trial.values("input")[:, 0]
        if progress is not None:
            progress(record)
    return summary, trajectories
