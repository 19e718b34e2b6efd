"""Simulation II: a human guides a 2-DOF arm along a circle; the ILC learns X_r."""

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import LinearSystem

from scilc_drake.arm import DEFAULT_URDF, ArmKinematics, add_arm
from scilc_drake.ilc import (
    DTypeLaw,
    ImpedanceInverseLaw,
    LearningGrid,
    PeriodVaryingILC,
    Variation,
    make_alignment,
    table1_periods,
)
from scilc_drake.scenarios import CommonScenario
from scilc_drake.systems.human import HumanPartner
from scilc_drake.systems.impedance import ImpedanceController
from scilc_drake.systems.learner import IterativeLearner
from scilc_drake.trajectories import EllipseTrajectory, first_reference, human_desired

LAWS = ("impedance-inverse", "eq27")
RECOMMENDED_LAW = "impedance-inverse"


@dataclass
class Sim2Settings(CommonScenario):
    """The Simulation II scenario: the paper's values, plus the choices it leaves open.

    The shared fields (method, variation, periods, grid, integrator, ...) are
    CommonScenario's. Loaded from YAML with ``yaml_load_typed``.
    """

    # learning law: 'impedance-inverse' (the project's, recommended) or 'eq27'
    law: str = RECOMMENDED_LAW
    # period schedule: 'table1' (the paper) or 'gaussian'
    periods: str = "table1"
    # beta_0 .. beta_m
    learning_rates: list[float] = field(
        default_factory=lambda: [0.25, 0.2, 0.18, 0.16, 0.14]
    )
    # diagonals of K_h (N/m), K_p (N/m), K_v (N s/m)
    human_stiffness: list[float] = field(default_factory=lambda: [0.12, 0.14])
    impedance_stiffness: list[float] = field(default_factory=lambda: [20.0, 30.0])
    impedance_damping: list[float] = field(default_factory=lambda: [6.8, 7.5])
    # Lambda (1/s): how fast the controller pulls the arm onto the model (7) at a
    # trial's start; it fades (time constant constraint_settle_s) to
    # holding_rate, which only has to hold z = 0 once it is reached
    constraint_rate: float = 100.0
    holding_rate: float = 10.0
    constraint_settle_s: float = 0.1
    # X_h (the human's desired path) and X_r(1), in task time
    human_path: EllipseTrajectory = field(default_factory=human_desired)
    first_reference: EllipseTrajectory = field(default_factory=first_reference)
    # A: every trial starts here, at rest (m)
    start_point_m: list[float] = field(default_factory=lambda: [0.6, 0.0])
    # joint angles (rad) to start the start point's inverse kinematics: the branch
    start_joint_guess: list[float] = field(default_factory=lambda: [1.4, -2.8])
    # the arm's URDF; empty means the bundled urdf/two_link_arm.urdf
    urdf_path: str = ""
    end_effector_frame: str = "end_effector"

    @property
    def urdf(self) -> str:
        return self.urdf_path or str(DEFAULT_URDF)

    def validate(self) -> None:
        """Raises ValueError with a one-line message for the first bad field."""
        from scilc_drake.scenarios import check_positive_diagonal

        self.validate_common()
        if self.law not in LAWS:
            raise ValueError(
                f"unknown law {self.law!r}; choose one of {', '.join(LAWS)}"
            )
        if self.periods not in ("table1", "gaussian"):
            raise ValueError(
                f"unknown periods {self.periods!r}; choose table1 or gaussian"
            )
        for name in ("human_stiffness", "impedance_stiffness", "impedance_damping"):
            check_positive_diagonal(name, getattr(self, name))
        if not np.isfinite(self.constraint_rate) or self.constraint_rate <= 0:
            raise ValueError(
                f"constraint_rate must be positive, got {self.constraint_rate}"
            )
        if not 0 < self.holding_rate <= self.constraint_rate:
            raise ValueError(
                f"holding_rate must be in (0, constraint_rate], got {self.holding_rate}"
            )
        if not np.isfinite(self.constraint_settle_s) or self.constraint_settle_s <= 0:
            raise ValueError(
                f"constraint_settle_s must be positive, got {self.constraint_settle_s}"
            )
        self.human_path.validate("human_path")
        self.first_reference.validate("first_reference")
        for name in ("start_point_m", "start_joint_guess"):
            if len(getattr(self, name)) != 2:
                raise ValueError(f"{name} needs two entries")
        if not Path(self.urdf).is_file():
            raise ValueError(f"URDF not found: {self.urdf}")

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
        listed = self.listed_periods()
        if listed is not None:
            return listed
        if self.periods == "table1":
            return table1_periods(self.iterations, self.desired_period_s)
        if self.periods == "gaussian":
            return self.gaussian()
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


def build_sim2_diagram(settings: Sim2Settings, meshcat=None) -> Sim2Diagram:
    """Arm (MultibodyPlant from the URDF) + human + impedance controller + learner.

    The learner's ``learning_signal`` is F'_h = F_h / (Kv s + Kp) (eq. 12), from a
    LinearSystem filter of the measured force; its ``signal`` is X_r(t).

    Args:
        settings: the scenario.
        meshcat: a Meshcat instance to draw the arm in, or None.
    """
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    end_effector = add_arm(
        plant, settings.urdf, end_effector_frame=settings.end_effector_frame
    )
    plant.Finalize()
    kinematics = ArmKinematics(plant, end_effector)
    Td = settings.desired_period_s
    variation = Variation.parse(settings.variation)

    ilc = settings.make_ilc()
    initial_reference = settings.first_reference.position(ilc.grid.points)  # X_r(1)(s)
    learner = builder.AddNamedSystem(
        "learner",
        settings.make_learner(ilc, initial_reference),
    )
    human = builder.AddNamedSystem(
        "human",
        HumanPartner(
            plant,
            end_effector,
            settings.Kh,
            settings.human_path,
            Td,
            variation,
            kinematics,
        ),
    )
    controller = builder.AddNamedSystem(
        "controller",
        ImpedanceController(
            plant,
            end_effector,
            settings.Kp,
            settings.Kv,
            settings.constraint_rate,
            kinematics,
            holding_rate=settings.holding_rate,
            settle_time_s=settings.constraint_settle_s,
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
    builder.Connect(
        learner.GetOutputPort("signal_with_derivatives"),
        controller.GetInputPort("reference"),
    )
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

    loggers = settings.add_loggers(
        builder,
        {
            "state": state,
        },
    )
    if meshcat is not None:
        from scilc_drake.visualization import (
            ForceArrowVisualizer,
            add_arm_visualization,
        )

        add_arm_visualization(builder, scene_graph, meshcat)
        arrow = builder.AddNamedSystem(
            "force_arrow",
            ForceArrowVisualizer(meshcat, ArmKinematics(plant, end_effector)),
        )
        builder.Connect(
            human.GetOutputPort("interaction_force"),
            arrow.GetInputPort("interaction_force"),
        )
        builder.Connect(state, arrow.GetInputPort("estimated_state"))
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


def check_reachable(settings: Sim2Settings, kinematics: ArmKinematics) -> np.ndarray:
    """Joint angles at A; raises ValueError if A or a path point is out of reach."""
    try:
        q = start_configuration(settings, kinematics)
    except ValueError:
        raise ValueError(
            f"the arm cannot reach the start point {list(settings.start_point_m)} m"
        ) from None
    times = np.linspace(0.0, settings.desired_period_s, 41)
    for label, path in (("human_path", settings.human_path),
                        ("first_reference", settings.first_reference)):  # fmt: skip
        guess = q
        for point in path.position(times):
            try:
                guess = kinematics.solve_positions(point, guess)
            except ValueError:
                raise ValueError(
                    f"the arm cannot reach {label} at {np.round(point, 4).tolist()} m"
                ) from None
    return q


def run_sim2(
    settings: Sim2Settings,
    progress=None,
    meshcat=None,
    on_trial=None,
    out=None,
    resume=None,
) -> tuple[dict, dict]:
    """Run Simulation II; returns (summary, trajectories).

    Args:
        settings: the scenario (validated here).
        progress: optional callable(iteration_record) after each trial.
        meshcat: optional Meshcat to draw in.
        on_trial: optional callable(trial_log, X, parts) after each trial (drawing).
        out: a folder to write the run's files into after every iteration.
        resume: a Checkpoint to continue from.
    Raises:
        DivergenceError: a trial diverged (the files hold every iteration before).
    """
    from scilc_drake.experiment import PLAYED, run_learning
    from scilc_drake.results import error_metrics, iteration_key

    settings.validate()
    periods = settings.trial_periods()
    parts = build_sim2_diagram(settings, meshcat=meshcat)
    simulator = settings.make_simulator(parts.diagram)
    start_positions = check_reachable(settings, parts.kinematics)
    num_positions = parts.plant.num_positions()

    def reset_physical_state(context):
        plant_context = parts.plant.GetMyMutableContextFromRoot(context)
        parts.plant.SetPositions(plant_context, start_positions)
        parts.plant.SetVelocities(plant_context, np.zeros(parts.plant.num_velocities()))
        filter_context = parts.force_filter.GetMyMutableContextFromRoot(context)
        filter_context.SetContinuousState(np.zeros(2))  # F'_h(0) = 0

    latest_X = {}

    def measure(trial):
        states = trial.values("state")
        X = end_effector_positions(parts.kinematics, states)
        # X_h,i and F_h at the logged times, from the human's own path and the
        # logged state (not logged: a logger evaluating them at the end of every
        # step costs Python calls at a state no integrator stage asks for).
        X_h, _ = parts.human.desired_at(trial.times("state"), trial.period_s)
        F_h = parts.human.interaction_force_at(trial.times("state"), trial.period_s, X)
        record = {"iteration": trial.iteration, "period": trial.period_s}
        record.update(error_metrics(X - X_h))
        record["max_force"] = float(np.max(np.linalg.norm(F_h, axis=1)))
        i = trial.iteration
        latest_X["X"] = X
        arrays = {
            iteration_key("time", i): trial.times("state"),
            iteration_key("X", i): X,
            iteration_key("X_r", i): trial.values(PLAYED),
            iteration_key("X_h", i): X_h,
            iteration_key("F_h", i): F_h,
            iteration_key("q", i): states[:, :num_positions],
        }
        return record, arrays

    header = {
        "simulation": "sim2",
        "law": settings.law,
        "method": settings.method,
        "variation": settings.variation,
        "periods": settings.periods,
        "seed": settings.seed,
        "bound_24": settings.bound(),
        "C_B": settings.system_CB().tolist(),  # of system (14): Kh Kv^-1
        "constraint_rate": settings.constraint_rate,
    }
    checkpoint = run_learning(
        parts.diagram,
        simulator,
        parts.learner,
        parts.loggers,
        periods,
        reset_physical_state,
        measure,
        settings,
        header,
        out=out,
        resume=resume,
        progress=progress,
        on_trial=(lambda trial: on_trial(trial, latest_X["X"], parts))
        if on_trial
        else None,
    )
    return checkpoint.summary, checkpoint.trajectories
