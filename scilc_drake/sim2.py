"""Simulation II: a human guides a 2-DOF arm along a circle; the ILC learns X_r."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import Diagram, DiagramBuilder, TriggerType
from pydrake.systems.primitives import LinearSystem, LogVectorOutput

from scilc_drake.arm import DEFAULT_URDF, ArmKinematics, add_arm
from scilc_drake.ilc import (
    DTypeLaw,
    ImpedanceInverseLaw,
    LearningGrid,
    PeriodVaryingILC,
    Variation,
    gaussian_periods,
    make_alignment,
    table1_periods,
)
from scilc_drake.systems.human import HumanPartner
from scilc_drake.systems.impedance import ImpedanceController
from scilc_drake.systems.learner import IterativeLearner
from scilc_drake.trajectories import FIRST_REFERENCE, HUMAN_DESIRED, EllipseTrajectory

LAWS = ("impedance-inverse", "eq27")
RECOMMENDED_LAW = "impedance-inverse"


@dataclass
class Sim2Settings:
    """Simulation II as printed in the paper, plus the choices it leaves open."""

    law: str = RECOMMENDED_LAW  # 'impedance-inverse' (recommended) or 'eq27'
    method: str = "stretch"  # 'stretch' (paper) or 'zero-fill'
    variation: str = "speed"  # 'speed' or 'truncation'
    periods: str = "table1"  # 'table1' or 'gaussian'
    iterations: int = 30
    seed: int = 0  # seeds the 'gaussian' periods
    desired_period_s: float = 10.0  # Td
    period_mean_s: float = 10.0
    period_std_s: float = 0.5
    learning_rates: tuple[float, ...] = (0.25, 0.2, 0.18, 0.16, 0.14)  # m = 4
    human_stiffness: tuple[float, float] = (0.12, 0.14)  # diag K_h (N/m)
    impedance_stiffness: tuple[float, float] = (20.0, 30.0)  # diag K_p (N/m)
    impedance_damping: tuple[float, float] = (6.8, 7.5)  # diag K_v (N s/m)
    constraint_rate: float = 100.0  # Lambda of the controller (1/s)
    human_path: EllipseTrajectory = HUMAN_DESIRED
    first_reference: EllipseTrajectory = FIRST_REFERENCE
    start_point_m: tuple[float, float] = (0.6, 0.0)  # A
    start_joint_guess: tuple[float, float] = (1.4, -2.8)  # picks the elbow-up branch
    urdf_path: str = str(DEFAULT_URDF)
    end_effector_frame: str = "end_effector"
    grid_step_s: float = 0.01  # the learning s-grid
    sample_period_s: float = 0.0  # learner and loggers: 0 = once per integrator step
    max_samples_per_second: float = 500.0  # the learner's buffer when sampling per step
    integrator_accuracy: float = 1e-4
    max_step_s: float = 0.1  # accuracy, not this cap, sets the steps
    periods_s: list[float] = field(default_factory=list)  # overrides the schedule

    @property
    def Kh(self) -> np.ndarray:
        return np.diag(self.human_stiffness)

    @property
    def Kp(self) -> np.ndarray:
        return np.diag(self.impedance_stiffness)

    @property
    def Kv(self) -> np.ndarray:
        return np.diag(self.impedance_damping)

    def trial_periods(self) -> np.ndarray:
        if self.periods_s:
            return np.asarray(self.periods_s[: self.iterations], dtype=float)
        if self.periods == "table1":
            return table1_periods(self.iterations, self.desired_period_s)
        if self.periods == "gaussian":
            return gaussian_periods(
                self.iterations, self.period_mean_s, self.period_std_s, self.seed
            )
        raise ValueError(f"unknown periods {self.periods!r}; choose table1 or gaussian")

    def make_law(self):
        if self.law == "eq27":
            return DTypeLaw(self.learning_rates)  # eq. (27): + sum beta_j dF'_h/ds
        if self.law == "impedance-inverse":
            return ImpedanceInverseLaw(self.learning_rates, self.Kh, self.Kp, self.Kv)
        raise ValueError(f"unknown law {self.law!r}; choose one of {', '.join(LAWS)}")

    def make_ilc(self) -> PeriodVaryingILC:
        grid = LearningGrid.from_step(self.desired_period_s, self.grid_step_s)
        return PeriodVaryingILC(grid, make_alignment(self.method), self.make_law())

    def system_CB(self) -> np.ndarray:
        """C B of the learning system (14): B = K_h K_v^-1, C = I."""
        return self.Kh @ np.linalg.inv(self.Kv)

    def bound(self) -> float:
        """Bound (24) of the chosen law."""
        return self.make_law().bound(self.system_CB())


@dataclass
class Sim2Diagram:
    diagram: Diagram
    plant: MultibodyPlant
    learner: IterativeLearner
    human: HumanPartner
    controller: ImpedanceController
    force_filter: LinearSystem
    kinematics: ArmKinematics
    loggers: dict


def build_sim2_diagram(
    settings: Sim2Settings, max_period_s: float | None = None, meshcat=None
) -> Sim2Diagram:
    """Arm (MultibodyPlant from the URDF) + human + impedance controller + learner.

    The learner's ``learning_signal`` is F'_h = F_h / (Kv s + Kp) (eq. 12), from a
    LinearSystem filter of the measured force; its ``signal`` is X_r(t).

    Args:
        settings: the scenario.
        max_period_s: the longest trial the learner must hold (default 2 Td).
        meshcat: a Meshcat instance to draw the arm in, or None.
    """
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    end_effector = add_arm(
        plant, settings.urdf_path, end_effector_frame=settings.end_effector_frame
    )
    plant.Finalize()
    kinematics = ArmKinematics(plant, end_effector)
    Td = settings.desired_period_s
    variation = Variation.parse(settings.variation)

    ilc = settings.make_ilc()
    initial_reference = settings.first_reference.position(ilc.grid.points)  # X_r(1)(s)
    learner = builder.AddNamedSystem(
        "learner",
        IterativeLearner(
            ilc,
            initial_reference,
            sample_period_s=settings.sample_period_s,
            max_samples_per_second=settings.max_samples_per_second,
            max_period_s=max_period_s,
        ),
    )
    human = builder.AddNamedSystem(
        "human",
        HumanPartner(
            plant, end_effector, settings.Kh, settings.human_path, Td, variation
        ),
    )
    controller = builder.AddNamedSystem(
        "controller",
        ImpedanceController(
            plant, end_effector, settings.Kp, settings.Kv, settings.constraint_rate
        ),
    )
    # F'_h: Kv dF'/dt + Kp F' = F_h, i.e. dF'/dt = -Kv^-1 Kp F' + Kv^-1 F_h (eq. 12).
    Kv_inverse = np.linalg.inv(settings.Kv)
    force_filter = builder.AddNamedSystem(
        "force_filter",
        LinearSystem(
            A=-Kv_inverse @ settings.Kp, B=Kv_inverse, C=np.eye(2), D=np.zeros((2, 2))
        ),
    )
    state = plant.get_state_output_port()
    builder.Connect(state, human.GetInputPort("estimated_state"))
    builder.Connect(state, controller.GetInputPort("estimated_state"))
    builder.Connect(
        learner.GetOutputPort("trial_period"), human.GetInputPort("trial_period")
    )
    for name, port in (
        ("reference", "signal"),
        ("reference_rate", "signal_rate"),
        ("reference_acceleration", "signal_acceleration"),
    ):
        builder.Connect(learner.GetOutputPort(port), controller.GetInputPort(name))
    builder.Connect(
        human.GetOutputPort("interaction_force"),
        controller.GetInputPort("interaction_force"),
    )
    builder.Connect(
        human.GetOutputPort("interaction_force_rate"),
        controller.GetInputPort("interaction_force_rate"),
    )
    builder.Connect(
        human.GetOutputPort("applied_spatial_force"),
        plant.get_applied_spatial_force_input_port(),
    )
    builder.Connect(
        controller.GetOutputPort("actuation"), plant.get_actuation_input_port()
    )
    builder.Connect(
        human.GetOutputPort("interaction_force"), force_filter.get_input_port()
    )
    builder.Connect(
        force_filter.get_output_port(), learner.GetInputPort("learning_signal")
    )

    # Loggers record when the learner samples: every period, or every step.
    sampling = (
        TriggerType.kPeriodic if settings.sample_period_s > 0 else TriggerType.kPerStep
    )
    triggers = {sampling, TriggerType.kForced}
    loggers = {
        name: LogVectorOutput(port, builder, triggers, settings.sample_period_s)
        for name, port in {
            "state": state,
            "reference": learner.GetOutputPort("signal"),
            "desired": human.GetOutputPort("desired_position"),
            "force": human.GetOutputPort("interaction_force"),
        }.items()
    }
    if meshcat is not None:
        from scilc_drake.visualization import add_arm_visualization

        add_arm_visualization(builder, scene_graph, meshcat)
    return Sim2Diagram(
        builder.Build(),
        plant,
        learner,
        human,
        controller,
        force_filter,
        kinematics,
        loggers,
    )


def make_simulator(settings: Sim2Settings, parts: Sim2Diagram) -> Simulator:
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
    return simulator


def start_configuration(
    settings: Sim2Settings, kinematics: ArmKinematics
) -> np.ndarray:
    """Joint angles that put the end effector at the start point A."""
    return kinematics.solve_positions(
        settings.start_point_m, settings.start_joint_guess
    )


def end_effector_positions(kinematics: ArmKinematics, states: np.ndarray) -> np.ndarray:
    """X for each logged plant state, (n, 2)."""
    return np.array([kinematics.position(kinematics.set_state(x)) for x in states])


def run_sim2(
    settings: Sim2Settings, progress=None, meshcat=None, on_trial=None
) -> tuple[dict, dict]:
    """Run Simulation II; returns (summary, trajectories).

    Args:
        settings: the scenario.
        progress: optional callable(iteration_record) after each trial.
        meshcat: optional Meshcat to draw in.
        on_trial: optional callable(trial_log, X, parts) after each trial (drawing).
    """
    from scilc_drake.experiment import run_trials
    from scilc_drake.results import error_metrics, iteration_key

    periods = settings.trial_periods()
    parts = build_sim2_diagram(
        settings, max_period_s=max(1.01 * periods.max(), 2 * settings.desired_period_s),
        meshcat=meshcat,
    )  # fmt: skip
    simulator = make_simulator(settings, parts)
    start_positions = start_configuration(settings, parts.kinematics)
    num_positions = parts.plant.num_positions()

    def reset_physical_state(context):
        plant_context = parts.plant.GetMyMutableContextFromRoot(context)
        parts.plant.SetPositions(plant_context, start_positions)
        parts.plant.SetVelocities(plant_context, np.zeros(parts.plant.num_velocities()))
        filter_context = parts.force_filter.GetMyMutableContextFromRoot(context)
        filter_context.SetContinuousState(np.zeros(2))  # F'_h(0) = 0

    summary = {
        "simulation": "sim2",
        "law": settings.law,
        "method": settings.method,
        "variation": settings.variation,
        "periods": settings.periods,
        "seed": settings.seed,
        "bound_24": settings.bound(),
        "C_B": settings.system_CB().tolist(),  # of system (14): Kh Kv^-1
        "constraint_rate": settings.constraint_rate,
        "iterations": [],
    }
    trajectories = {"periods": periods}
    for trial in run_trials(
        parts.diagram,
        simulator,
        parts.learner,
        parts.loggers,
        periods,
        reset_physical_state,
    ):
        states = trial.values("state")
        X = end_effector_positions(parts.kinematics, states)
        X_h = trial.values("desired")
        F_h = trial.values("force")
        record = {"iteration": trial.iteration, "period": trial.period_s}
        record.update(error_metrics(X - X_h))
        record["max_force"] = float(np.max(np.linalg.norm(F_h, axis=1)))
        summary["iterations"].append(record)
        i = trial.iteration
        trajectories[iteration_key("time", i)] = trial.times("state")
        trajectories[iteration_key("X", i)] = X
        trajectories[iteration_key("X_r", i)] = trial.values("reference")
        trajectories[iteration_key("X_h", i)] = X_h
        trajectories[iteration_key("F_h", i)] = F_h
        trajectories[iteration_key("q", i)] = states[:, :num_positions]
        if on_trial is not None:
            on_trial(trial, X, parts)
        if progress is not None:
            progress(record)
    return summary, trajectories
