"""Simulation I: the scalar nonlinear system, proposed (stretch) vs zero-fill."""

import numpy as np

from scilc_drake.core.trajectories import desired_from_csv
from scilc_drake.experiments.scenarios import Sim1Settings
from scilc_drake.experiments.tracking import (
    TrackingDiagram,
    build_tracking_diagram,
    run_tracking,
)
from scilc_drake.systems.scalar_plant import ScalarNonlinearPlant

__all__ = ["Sim1Settings", "build_sim1_diagram", "run_sim1"]


def sim1_desired_output(task_time_s):
    """y_d(t) = sin(0.5 pi t) + sin(2 pi t / 7) (Simulation I)."""
    return np.sin(0.5 * np.pi * task_time_s) + np.sin(2 * np.pi * task_time_s / 7)


Sim1Diagram = TrackingDiagram  # plant (eq. 15), learner, desired signal, loggers


def sim1_desired(settings: Sim1Settings):
    """y_d of the scenario: the paper's, or the samples in task.desired_output_csv."""
    if settings.task.desired_output_csv:
        return desired_from_csv(settings.task.desired_output_csv)
    return sim1_desired_output


def sim1_plant(settings: Sim1Settings) -> ScalarNonlinearPlant:
    """The scalar plant of eq. (15) with the scenario's coefficients."""
    return ScalarNonlinearPlant(
        sin_coefficient=settings.plant.sin_coefficient,
        cos_coefficient=settings.plant.cos_coefficient,
        input_gain=settings.plant.input_gain,
        output_gain=settings.plant.output_gain,
        initial_state=settings.plant.initial_state,
    )


def build_sim1_diagram(settings: Sim1Settings) -> Sim1Diagram:
    """The scalar plant of eq. (15) in the output-tracking diagram (see tracking)."""
    return build_tracking_diagram(  # u_0 = 0
        sim1_plant(settings), sim1_desired(settings), settings, "input", "output"
    )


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
    return run_tracking(
        sim1_plant(settings),
        sim1_desired(settings),
        settings,
        input_port="input",
        output_port="output",
        initial_state=[settings.plant.initial_state],
        name="sim1",
        system_CB=settings.system_CB(),  # 0.05 * 12 = 0.6 in the paper
        progress=progress,
        out=out,
        resume=resume,
        force=force,
    )
