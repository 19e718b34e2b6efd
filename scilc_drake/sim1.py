"""Simulation I: the scalar nonlinear system, proposed (stretch) vs zero-fill."""

from dataclasses import dataclass

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Context, Diagram, DiagramBuilder
from pydrake.systems.primitives import Adder, Gain

from scilc_drake.experiment import (
    PLAYED,
    TrialLog,
    add_loggers,
    make_learner,
    make_simulator,
    run_learning,
)
from scilc_drake.ilc import Variation
from scilc_drake.results import error_metrics, iteration_key
from scilc_drake.scenarios import Sim1Settings
from scilc_drake.systems.learner import IterativeLearner
from scilc_drake.systems.paced_signal import PacedSignal
from scilc_drake.systems.scalar_plant import ScalarNonlinearPlant

__all__ = ["Sim1Settings", "Sim1Experiment", "build_sim1_diagram", "run_sim1"]


def sim1_desired_output(task_time_s):
    """y_d(t) = sin(0.5 pi t) + sin(2 pi t / 7) (Simulation I)."""
    return np.sin(0.5 * np.pi * task_time_s) + np.sin(2 * np.pi * task_time_s / 7)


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
        make_learner(settings, settings.make_ilc(), 0.0),  # u_0 = 0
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

    loggers = add_loggers(
        settings,
        builder,
        {
            "output": plant.GetOutputPort("output"),
            "desired": desired.GetOutputPort("desired"),
        },
    )
    return Sim1Diagram(builder.Build(), plant, learner, loggers)


@dataclass
class Sim1Experiment:
    """Simulation I as the trial loop runs it (see experiment.Experiment)."""

    settings: Sim1Settings
    parts: Sim1Diagram
    simulator: Simulator

    @property
    def diagram(self) -> Diagram:
        return self.parts.diagram

    @property
    def learner(self) -> IterativeLearner:
        return self.parts.learner

    @property
    def loggers(self) -> dict:
        return self.parts.loggers

    def reset_physical_state(self, context: Context) -> None:
        plant_context = self.parts.plant.GetMyMutableContextFromRoot(context)
        plant_context.SetContinuousState([self.settings.initial_state])

    def measure(self, trial: TrialLog) -> tuple[dict, dict]:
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

    def summary_header(self) -> dict:
        settings = self.settings
        return {
            "simulation": "sim1",
            "method": settings.method,
            "variation": settings.variation,
            "periods": "listed" if settings.periods_s else "gaussian",
            "seed": settings.seed if settings.uses_seed() else None,  # only if used
            "bound_24": settings.bound(),
            "C_B": settings.system_CB(),
        }


def run_sim1(
    settings: Sim1Settings, progress=None, out=None, resume=None, force=False
) -> tuple[dict, dict]:
    """Run Simulation I; returns (summary, trajectories).

    Args:
        settings: the scenario (validated here).
        progress: optional callable(iteration_record) called after each trial.
        out: a folder to write summary.json, trajectories.npz, scenario.yaml and
            checkpoint.npz into after every iteration; None writes nothing.
        resume: a Checkpoint to continue from (see experiment.load_checkpoint).
        force: write into ``out`` even if it holds another run (deleting it).
    Raises:
        DivergenceError: a trial diverged (the files hold every iteration before).
    """
    settings.validate()
    periods = settings.trial_periods()
    parts = build_sim1_diagram(settings)
    experiment = Sim1Experiment(
        settings, parts, make_simulator(settings, parts.diagram)
    )
    checkpoint = run_learning(
        experiment,
        periods,
        settings,
        experiment.summary_header(),
        out=out,
        resume=resume,
        progress=progress,
        force=force,
    )
    return checkpoint.summary, checkpoint.trajectories
