"""Simulation II: a human guides an arm along a path; the ILC learns X_r.

The paper's case is a 2-DOF arm in the x-z plane (the defaults); any serial
arm a :class:`~scilc_drake.systems.robot.RobotSpec` names, in a 2-D or 3-D task space,
runs through the same diagram: plant (from its URDF/SDF) + human spring +
the learning impedance controller (learner, impedance controller, force
filter: :class:`~scilc_drake.systems.learning_controller.LearningImpedanceController`,
the diagram ``scilc hardware`` runs against a robot).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Context, Diagram, DiagramBuilder
from pydrake.systems.primitives import LinearSystem

from scilc_drake.core.errors import InputError
from scilc_drake.core.ilc import Variation
from scilc_drake.core.results import error_metrics, iteration_key
from scilc_drake.experiments.builders import add_loggers, make_learner, make_simulator
from scilc_drake.experiments.experiment import (
    PHASE,
    PLAYED,
    PartsExperiment,
    TrialLog,
    TrialStoppedError,
    run_learning,
)
from scilc_drake.experiments.scenarios import Sim2Settings
from scilc_drake.systems.arm import ArmKinematics
from scilc_drake.systems.human import HumanPartner
from scilc_drake.systems.impedance import ImpedanceController
from scilc_drake.systems.learner import IterativeLearner
from scilc_drake.systems.learning_controller import LearningImpedanceController
from scilc_drake.systems.phase_estimator import PhaseEstimator
from scilc_drake.systems.robot import Robot, add_robot

__all__ = [
    "Sim2Settings",
    "Sim2Diagram",
    "Sim2Experiment",
    "build_sim2_diagram",
    "check_reachable",
    "end_effector_positions",
    "make_learning_controller",
    "run_sim2",
    "start_configuration",
]


@dataclass
class Sim2Diagram:
    """Simulation II's diagram and the parts the trial loop reaches into."""

    diagram: Diagram
    plant: MultibodyPlant
    learning_controller: LearningImpedanceController
    human: HumanPartner
    kinematics: ArmKinematics
    loggers: dict
    robot: Robot
    # the disturbances' systems by scenario block (force_sensor: a ForceSensor)
    disturbances: dict = field(default_factory=dict)

    @property
    def learner(self) -> IterativeLearner:
        """The learner, inside ``learning_controller`` (its state in the Context)."""
        return self.learning_controller.learner()

    @property
    def controller(self) -> ImpedanceController:
        """The impedance controller, inside ``learning_controller``."""
        return self.learning_controller.impedance_controller()

    @property
    def force_filter(self) -> LinearSystem:
        """The force filter of eq. (12), inside ``learning_controller``."""
        return self.learning_controller.force_filter()

    @property
    def phase_estimator(self) -> PhaseEstimator | None:
        """The online phase estimate (period knowledge online), or None."""
        return self.learning_controller.phase_estimator()


def add_arm(settings: Sim2Settings, plant: MultibodyPlant):
    """The scenario's arm into ``plant`` (finalized here): (Robot, ArmKinematics),
    the robot's joint names in the plant's velocity order."""
    robot = add_robot(plant, settings.robot)
    plant.Finalize()
    robot.joint_names.sort(  # the plant's velocity order
        key=lambda name: plant.GetJointByName(
            name, robot.model_instance
        ).velocity_start()
    )
    kinematics = ArmKinematics(
        plant, robot.end_effector, settings.task_space, robot.end_effector_offset_m
    )
    return robot, kinematics


def make_controller(
    settings: Sim2Settings, robot: Robot, kinematics: ArmKinematics
) -> ImpedanceController:
    """The scenario's impedance controller (eq. 6/7) on ``kinematics``' plant."""
    spec = settings.controller
    return ImpedanceController(
        kinematics.plant,
        robot.end_effector,
        settings.Kp,
        settings.Kv,
        spec.constraint_rate,
        kinematics,
        holding_rate=spec.holding_rate,
        settle_time_s=spec.constraint_settle_s,
        posture_stiffness=spec.posture_stiffness,
        posture_damping=spec.posture_damping,
    )


def make_learning_controller(
    settings: Sim2Settings,
    robot: Robot,
    kinematics: ArmKinematics,
    force_filter_period_s: float = 0.0,
) -> LearningImpedanceController:
    """The scenario's LearningImpedanceController (for sim2 and scilc hardware).

    Its ILC and first reference X_r(1)(s), its impedance controller, the force
    filter of eq. (12) (continuous for ``force_filter_period_s`` 0, else held
    over each period) and, with a phase signal, the human's target estimate
    and the period knowledge's phase estimator.

    Args:
        settings: the scenario.
        robot: the arm in ``kinematics``' plant.
        kinematics: the controller's model of the arm.
        force_filter_period_s: 0 or the control loop's period (s).
    """
    ilc = settings.make_ilc()
    initial_reference = settings.task.first_reference.position(
        ilc.grid.points
    )  # X_r(1)(s)
    learner = make_learner(
        settings,
        ilc,
        initial_reference,
        phase_signal_size=settings.task_space.dimension,
    )
    return LearningImpedanceController(
        learner,
        make_controller(settings, robot, kinematics),
        kinematics,
        force_filter_period_s=force_filter_period_s,
        knowledge=settings.knowledge(),
        human_stiffness=settings.Kh,
    )


def build_sim2_diagram(settings: Sim2Settings) -> Sim2Diagram:
    """Arm (MultibodyPlant from its URDF/SDF) + human + learning impedance controller.

    The :class:`~scilc_drake.systems.learning_controller.LearningImpedanceController`
    holds the learner, the impedance
    controller and the force filter (the learner's ``learning_signal`` is
    F'_h = F_h / (Kv s + Kp), eq. 12; its signal X_r(t)); the controller's
    joint torques go to the plant's ``applied_generalized_force`` (no
    actuators needed), the human's force to ``applied_spatial_force``. The
    force the controller sees is the human's, or what the scenario's
    disturbances (a force sensor) make of it.

    Nothing for drawing is part of it (see :mod:`scilc_drake.systems.visualization`).

    Args:
        settings: the scenario.
    """
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    robot, kinematics = add_arm(settings, plant)
    n = settings.task_space.dimension
    Td = settings.periods.desired_period_s
    variation = Variation.parse(settings.periods.variation)
    controller = builder.AddNamedSystem(
        "learning_controller", make_learning_controller(settings, robot, kinematics)
    )
    human = builder.AddNamedSystem(
        "human",
        HumanPartner(
            plant,
            robot.end_effector,
            settings.Kh,
            settings.human.path,
            Td,
            variation,
            kinematics,
            settings.periods.warp_harmonics,
        ),
    )
    # What the controller and the learner see of F_h: the human's exact force,
    # or what the enabled disturbances (a force sensor) make of it, in turn
    force = human.GetOutputPort("interaction_force")
    force_rate = human.GetOutputPort("interaction_force_rate")
    disturbances = {}
    for name, block in settings.disturbance_blocks().items():
        disturbances[name], force, force_rate = block.add_to(
            builder, name, n, force, force_rate
        )
    state = plant.get_state_output_port()
    builder.Connect(state, human.GetInputPort("estimated_state"))
    builder.Connect(state, controller.GetInputPort("estimated_state"))
    builder.Connect(
        controller.GetOutputPort("trial_period"), human.GetInputPort("trial_period")
    )
    builder.Connect(force, controller.GetInputPort("interaction_force"))
    builder.Connect(force_rate, controller.GetInputPort("interaction_force_rate"))
    builder.Connect(
        human.GetOutputPort("applied_spatial_force"),
        plant.get_applied_spatial_force_input_port(),
    )
    builder.Connect(
        controller.GetOutputPort("generalized_force"),
        plant.get_applied_generalized_force_input_port(),
    )
    logged = {"state": state}
    if disturbances:  # the measured force is what is learned: log it
        logged["measured_force"] = force
    if controller.phase_estimator() is not None:
        logged[PHASE] = controller.GetOutputPort("phase")
    loggers = add_loggers(settings, builder, logged)
    return Sim2Diagram(
        builder.Build(),
        plant,
        controller,
        human,
        kinematics,
        loggers,
        robot,
        disturbances,
    )


def start_configuration(
    settings: Sim2Settings, kinematics: ArmKinematics
) -> np.ndarray:
    """Joint angles that put the end effector at the start point A."""
    guess = np.asarray(settings.robot.start_joint_guess, dtype=float)
    num_positions = kinematics.plant.num_positions()
    if guess.size == 0:  # the model's default positions
        guess = kinematics.plant.GetDefaultPositions()
    if guess.shape != (num_positions,):
        raise InputError(
            f"robot.start_joint_guess needs {num_positions} entries (one per task joint), "
            f"got {guess.size}"
        )
    return kinematics.solve_positions(settings.task.start_point_m, guess)


def end_effector_positions(kinematics: ArmKinematics, states: np.ndarray) -> np.ndarray:
    """X for each logged plant state, (k, n)."""
    return np.array([kinematics.position(kinematics.set_state(x)) for x in states])


def smallest_singular_values(
    kinematics: ArmKinematics, states: np.ndarray
) -> np.ndarray:
    """The smallest singular value of J (m/rad) at each logged plant state, (k,)."""
    jacobians = np.array([kinematics.jacobian(kinematics.set_state(x)) for x in states])
    return np.linalg.svd(jacobians, compute_uv=False)[:, -1]


def _why(error: Exception) -> str:
    """The kinematics' reason, when it says more than 'cannot reach'."""
    text = " ".join(str(error).split())
    return "" if "cannot reach" in text else f" ({text})"


def check_reachable(settings: Sim2Settings, kinematics: ArmKinematics) -> np.ndarray:
    """Joint angles at A; raises ValueError if A or a path point is out of reach."""
    try:
        q = start_configuration(settings, kinematics)
    except ValueError as error:
        if "robot.start_joint_guess" in str(error):
            raise
        raise InputError(
            f"the arm cannot reach the start point {list(settings.task.start_point_m)} m"
            + _why(error)
        ) from None
    times = np.linspace(0.0, settings.periods.desired_period_s, 41)
    for label, path in (("human.path", settings.human.path),
                        ("task.first_reference", settings.task.first_reference)):  # fmt: skip
        guess = q
        for time_s, point in zip(times, path.position(times), strict=True):
            try:
                guess = kinematics.solve_positions(point, guess)
            except ValueError as error:
                raise InputError(
                    f"the arm cannot reach {label} at t = {time_s:.4g} s, "
                    f"{np.round(point, 4).tolist()} m" + _why(error)
                ) from None
    return q


def joint_limit_violation(plant: MultibodyPlant, positions: np.ndarray) -> str | None:
    """A one-line description of the first logged q outside the joint limits, or None."""
    lower, upper = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
    outside = (positions < lower - 1e-9) | (positions > upper + 1e-9)
    if not outside.any():
        return None
    sample, coordinate = np.argwhere(outside)[0]
    names = {}
    for index in plant.GetJointIndices():
        joint = plant.get_joint(index)
        for k in range(joint.num_positions()):
            names[joint.position_start() + k] = joint.name()
    return (
        f"joint {names.get(coordinate, coordinate)!r} left its limits "
        f"[{lower[coordinate]:.4g}, {upper[coordinate]:.4g}] at sample {sample} "
        f"(q = {positions[sample, coordinate]:.4g})"
    )


@dataclass
class Sim2Experiment(PartsExperiment):
    """Simulation II as the trial loop runs it (see experiment.Experiment)."""

    settings: Sim2Settings
    parts: Sim2Diagram
    simulator: Simulator
    start_positions: np.ndarray

    @classmethod
    def build(cls, settings: Sim2Settings) -> Sim2Experiment:
        """Diagram, simulator and start posture (IK of A; the path checked)."""
        parts = build_sim2_diagram(settings)
        simulator = make_simulator(settings, parts.diagram)
        start_positions = check_reachable(settings, parts.kinematics)
        controller = parts.learning_controller
        controller.set_nominal_posture(
            controller.GetMyMutableContextFromRoot(simulator.get_mutable_context()),
            start_positions,
        )
        return cls(settings, parts, simulator, start_positions)

    def start_trial(self, context: Context, iteration: int, period_s: float) -> None:
        """Set the trial's warp (variation 'warp') and the disturbances' draws."""
        warp = self.settings.trial_warp(iteration, period_s)
        if warp is not None:
            human = self.parts.human
            human.set_warp(
                human.GetMyMutableContextFromRoot(context), warp.coefficients
            )
        for system in self.parts.disturbances.values():  # draws from the seed
            system.start_trial(
                system.GetMyMutableContextFromRoot(context),
                self.settings.seed,
                iteration,
                period_s,
            )

    def reset_physical_state(self, context: Context) -> None:
        plant = self.parts.plant
        plant_context = plant.GetMyMutableContextFromRoot(context)
        plant.SetPositions(plant_context, self.start_positions)
        plant.SetVelocities(plant_context, np.zeros(plant.num_velocities()))
        controller = self.parts.learning_controller
        controller.reset_force_filter(controller.GetMyMutableContextFromRoot(context))
        for system in self.parts.disturbances.values():
            system.reset(system.GetMyMutableContextFromRoot(context))

    def measure(self, trial: TrialLog) -> tuple[dict, dict]:
        parts = self.parts
        states = trial.values("state")
        num_positions = parts.plant.num_positions()
        violation = joint_limit_violation(parts.plant, states[:, :num_positions])
        if violation is not None:
            raise TrialStoppedError(violation)
        X = end_effector_positions(parts.kinematics, states)
        times = trial.times("state")
        if self.settings.controller.singular_value_min > 0:
            smallest = smallest_singular_values(parts.kinematics, states)
            if smallest.min() < self.settings.controller.singular_value_min:
                k = int(np.argmin(smallest))
                raise TrialStoppedError(
                    f"the arm came near a singular configuration at t = "
                    f"{times[k]:.4g} s (smallest singular value of J {smallest[k]:.3g}"
                    f" m/rad < singular_value_min {self.settings.controller.singular_value_min:.3g})"
                )
        # X_h,i and F_h at the logged times, from the human's own path and the
        # logged state (not logged: a logger evaluating them at the end of every
        # step costs Python calls at a state no integrator stage asks for).
        warp = self.settings.trial_warp(trial.iteration, trial.period_s)
        X_h, _ = parts.human.desired_at(times, trial.period_s, warp)
        if parts.disturbances:  # what was measured (and learned)
            F_h = trial.values("measured_force")
        else:
            F_h = parts.human.interaction_force_at(times, trial.period_s, X, warp)
        record = {"iteration": trial.iteration, "period": trial.period_s}
        record.update(error_metrics(X - X_h))
        record["max_force"] = float(np.max(np.linalg.norm(F_h, axis=1)))
        i = trial.iteration
        arrays = {
            iteration_key("time", i): times,
            iteration_key("X", i): X,
            iteration_key("X_r", i): trial.values(PLAYED),
            iteration_key("X_h", i): X_h,
            iteration_key("F_h", i): F_h,
            iteration_key("q", i): states[:, :num_positions],
        }
        return record, arrays

    def summary_header(self) -> dict:
        settings = self.settings
        pace = (
            {}
            if settings.ilc.pace_basis == "none"
            else {
                "pace_basis": settings.ilc.pace_basis  # (absent: the single signal)
            }
        )
        return {
            **pace,
            "simulation": "sim2",
            "law": settings.ilc.law_name,
            "method": settings.ilc.method,
            "variation": settings.periods.variation.name,
            "periods": "listed"
            if settings.periods.listed_s
            else settings.periods.schedule.name,
            "seed": settings.seed if settings.uses_seed() else None,  # only if used
            "bound_24": settings.bound(),
            "C_B": settings.system_CB().tolist(),  # of system (14): Kh Kv^-1
            "constraint_rate": settings.controller.constraint_rate,
            "task_space": settings.task.space,
            "joints": list(self.parts.robot.joint_names),
        }


def run_sim2(
    settings: Sim2Settings,
    progress=None,
    meshcat=None,
    on_trial=None,
    out=None,
    resume=None,
    force=False,
    meshcat_speed: float = 1.0,
) -> tuple[dict, dict]:
    """Run Simulation II; returns (summary, trajectories).

    Args:
        settings: the scenario (validated here).
        progress: optional callable(iteration_record) after each trial.
        meshcat: optional Meshcat to draw in: after each trial, its motion is
            replayed there at ``meshcat_speed`` x real time (0: its last frame);
            the simulation is the same with or without it.
        on_trial: optional callable(trial_log, arrays) after each trial (drawing);
            ``arrays`` are the trial's measured arrays (``X_007``, ...).
        out: a folder to write the run's files into after every iteration.
        resume: a Checkpoint to continue from.
        force: write into ``out`` even if it holds another run (deleting it).
    Raises:
        RunStoppedError: a trial diverged or left the joint limits (the files hold
            every iteration before).
    """
    settings.validate()
    periods = settings.trial_periods()
    experiment = Sim2Experiment.build(settings)
    if meshcat is not None:
        from scilc_drake.systems.visualization import ArmDrawing, ArmScene

        scene = ArmScene(
            meshcat,
            ArmDrawing(
                robot=settings.robot,
                task_space=settings.task_space,
                desired_path=settings.human.path,
                desired_period_s=settings.periods.desired_period_s,
                force_arrow_m_per_n=settings.visualization.force_arrow_m_per_n,
            ),
        )
        user_on_trial = on_trial

        def on_trial(trial, arrays):
            scene.replay(arrays, trial.iteration, meshcat_speed)
            if user_on_trial is not None:
                user_on_trial(trial, arrays)

    checkpoint = run_learning(
        experiment,
        periods,
        settings,
        experiment.summary_header(),
        out=out,
        resume=resume,
        progress=progress,
        on_trial=on_trial,
        force=force,
    )
    return checkpoint.summary, checkpoint.trajectories
