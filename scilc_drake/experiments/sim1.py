"""Simulation I: the scalar nonlinear system, proposed (stretch) vs zero-fill."""

from pydrake.systems.primitives import SymbolicVectorSystem

from scilc_drake.core.trajectories import sim1_desired_output  # noqa: F401 (API)
from scilc_drake.experiments.scenarios import Sim1Settings
from scilc_drake.experiments.tracking import (
    TrackingDiagram,
    build_tracking_diagram,
    run_tracking,
)
from scilc_drake.systems.scalar_plant import ScalarNonlinearPlant

__all__ = ["Sim1Settings", "build_sim1_diagram", "run_sim1"]


Sim1Diagram = TrackingDiagram  # plant (eq. 15), learner, desired signal, loggers


def sim1_desired(settings: Sim1Settings):
    """y_d of the scenario: the paper's, or the samples in task.desired_output_csv."""
    return settings.desired_output()


def sim1_plant(settings: Sim1Settings) -> ScalarNonlinearPlant:
    """The scalar plant of eq. (15) with the scenario's coefficients."""
    return ScalarNonlinearPlant(
        sin_coefficient=settings.plant.sin_coefficient,
        cos_coefficient=settings.plant.cos_coefficient,
        input_gain=settings.plant.input_gain,
        output_gain=settings.plant.output_gain,
        initial_state=settings.plant.initial_state,
    )


def sim1_symbolic_plant(settings: Sim1Settings) -> SymbolicVectorSystem:
    """The plant of eq. (15) as Drake's C++ ``SymbolicVectorSystem`` (see
    :func:`~scilc_drake.systems.scalar_plant.symbolic_scalar_plant`)."""
    return settings.symbolic_plant()


def _plant_and_ports(settings: Sim1Settings, per_step: str):
    """The plant for the per-step path: C++ (symbolic) or Python (LeafSystem)."""
    if per_step == "python":
        return sim1_plant(settings), "input", "output"
    return sim1_symbolic_plant(settings), None, None


def build_sim1_diagram(settings: Sim1Settings, per_step: str = "drake") -> Sim1Diagram:
    """The scalar plant of eq. (15) in the output-tracking diagram (see
    tracking; ``per_step`` "drake": every system of a trial's steps is C++)."""
    plant, input_port, output_port = _plant_and_ports(settings, per_step)
    return build_tracking_diagram(  # u_0 = 0
        plant,
        sim1_desired(settings),
        settings,
        input_port,
        output_port,
        per_step=per_step,
    )


def run_sim1(
    settings: Sim1Settings,
    progress=None,
    out=None,
    resume=None,
    force=False,
    per_step: str = "drake",
) -> tuple[dict, dict]:
    """Run Simulation I; returns (summary, trajectories).

    Args:
        settings: the scenario (validated here).
        progress: optional callable(iteration_record) called after each trial.
        out: a folder to write summary.json, trajectories.npz, scenario.yaml and
            checkpoint.npz into after every iteration; None writes nothing.
        resume: a Checkpoint to continue from (see run_folder.load_checkpoint).
        force: write into ``out`` even if it holds another run (deleting it).
        per_step: "drake": the plant as a SymbolicVectorSystem, the input as a
            TrajectorySource, the error after the trial (every system of the
            trial's steps in C++); "python": the LeafSystem plant and the
            learner in the loop (see tracking). Equal up to rounding.
    Raises:
        DivergenceError: a trial diverged (the files hold every iteration before).
    """
    plant, input_port, output_port = _plant_and_ports(settings, per_step)
    return run_tracking(
        plant,
        sim1_desired(settings),
        settings,
        input_port=input_port,
        output_port=output_port,
        initial_state=[settings.plant.initial_state],
        name="sim1",
        system_CB=settings.system_CB(),  # 0.05 * 12 = 0.6 in the paper
        progress=progress,
        out=out,
        resume=resume,
        force=force,
        per_step=per_step,
        # a model-based law: Drake's linearisation along the task (the scenario's)
        learning_model=(
            settings.learning_model() if settings.ilc.model_based else None
        ),
    )
