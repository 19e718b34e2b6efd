"""Simulation I: the scalar nonlinear system, proposed (stretch) vs zero-fill."""

import numpy as np

from scilc_drake.experiment import make_simulator, run_learning
from scilc_drake.scenarios import Sim1Settings
from scilc_drake.systems.scalar_plant import ScalarNonlinearPlant
from scilc_drake.tracking import (
    TrackingDiagram,
    TrackingExperiment,
    build_tracking_diagram,
)
from scilc_drake.trajectories import desired_from_csv

__all__ = ["Sim1Settings", "Sim1Experiment", "build_sim1_diagram", "run_sim1"]


def sim1_desired_output(task_time_s):
    """y_d(t) = sin(0.5 pi t) + sin(2 pi t / 7) (Simulation I)."""
    return np.sin(0.5 * np.pi * task_time_s) + np.sin(2 * np.pi * task_time_s / 7)


Sim1Diagram = TrackingDiagram  # plant (eq. 15), learner, desired signal, loggers


def sim1_desired(settings: Sim1Settings):
    """y_d of the scenario: the paper's, or the samples in desired_output_csv."""
    if settings.desired_output_csv:
        return desired_from_csv(settings.desired_output_csv)
    return sim1_desired_output


def build_sim1_diagram(settings: Sim1Settings) -> Sim1Diagram:
    """The scalar plant of eq. (15) in the output-tracking diagram (see tracking)."""
    plant = ScalarNonlinearPlant(
        sin_coefficient=settings.sin_coefficient,
        cos_coefficient=settings.cos_coefficient,
        input_gain=settings.input_gain,
        output_gain=settings.output_gain,
        initial_state=settings.initial_state,
    )
    return build_tracking_diagram(  # u_0 = 0
        plant, sim1_desired(settings), settings, "input", "output"
    )


class Sim1Experiment(TrackingExperiment):
    """Simulation I as the trial loop runs it (see experiment.Experiment)."""

    def __init__(self, settings: Sim1Settings, parts: Sim1Diagram, simulator):
        super().__init__(
            settings,
            parts,
            simulator,
            initial_state=[settings.initial_state],
            name="sim1",
            system_CB=settings.system_CB(),  # 0.05 * 12 = 0.6 in the paper
        )

    @property
    def settings(self) -> Sim1Settings:
        return self.scenario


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
