"""Scenarios: every parameter of a run as plain data (dataclasses), validated.

    scenario = Sim2Settings()        # the paper's; a file: scenario_files.load_scenario
    scenario.validate()
    print(dump_scenario(scenario))   # loads back unchanged

A scenario is nested blocks, the way Drake's ``hardware_sim`` scenario is
(:mod:`scilc_drake.experiments.scenario_blocks`): ``ilc``, ``periods``,
``period_knowledge``, ``simulator`` (Drake's ``SimulatorConfig``) and each
simulation's own. A field is named by its dotted path (``ilc.method``,
``periods.std_s``); :data:`~scilc_drake.experiments.scenario_layout.FLAT_NAMES`
maps the flat names of scilc 0.3 to them, so those files still load (with one
warning line) and the command line's options and study specs may keep the
short names.

Scenario files are read and written by
:mod:`~scilc_drake.experiments.scenario_files`, fields set by name by
:mod:`~scilc_drake.experiments.scenario_fields`; the checks across blocks
(the run's cost among them) are :mod:`~scilc_drake.experiments.scenario_checks`.

A scenario is data: this module imports the NumPy core (to build the ILC a
scenario describes) and config entries (:class:`~scilc_drake.systems.robot.RobotSpec`,
the paths), never a diagram builder or a runner. The simulations
(:mod:`scilc_drake.experiments.sim1`, :mod:`scilc_drake.experiments.sim2`) import it, not the reverse.
The names a scenario may give (methods, laws, period schedules) are read from
one registry each: :data:`~scilc_drake.core.ilc.ALIGNMENTS`, the law registry
:data:`~scilc_drake.core.ilc.laws.LAWS`, :data:`PERIOD_SCHEDULES`; the command
line reads the same tables.
"""

import dataclasses
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
from pydrake.common.yaml import yaml_dump_typed
from pydrake.systems.analysis import SimulatorConfig

from scilc_drake.core.errors import InputError
from scilc_drake.core.ilc import (
    ChannelModel,
    Law,
    LawContext,
    LearningGrid,
    LearningModel,
    PeriodVaryingILC,
    TimeWarp,
    laws_for,
    make_ilc,
    make_law,
    warp_coefficients,
)
from scilc_drake.core.task_space import TaskSpace
from scilc_drake.core.trajectories import desired_from_csv, sim1_desired_output
from scilc_drake.core.yaml_safety import shorten
from scilc_drake.experiments.checks import (  # noqa: F401 (re-exported)
    INTEGRATOR_ACCURACY_RANGE,
    MAX_STEPS_PER_TRIAL,
    MAX_TIME_S,
    MIN_TIME_STEP_S,
    RATE_RANGE,
    ScenarioError,
    check_choice,
    check_rate,
    check_time,
)
from scilc_drake.experiments.disturbances import (  # noqa: F401 (re-exported)
    Disturbance,
    ForceSensorSpec,
)
from scilc_drake.experiments.period_knowledge import (
    PERIOD_KNOWLEDGE,
    Oracle,
    PeriodKnowledge,
    knowledge_variant,
)
from scilc_drake.experiments.periods import PERIOD_SCHEDULES, Gaussian, Listed
from scilc_drake.experiments.scenario_blocks import (  # noqa: F401 (re-exported)
    METHODS,
    DisturbancesSpec,
    HumanSpec,
    IlcSpec,
    ImpedanceControllerSpec,
    LcmSpec,
    PeriodsSpec,
    Sim1PlantSpec,
    Sim1TaskSpec,
    Sim2TaskSpec,
    VisualizationSpec,
    check_positive_diagonal,
    simulator_config,
    simulator_fields,
)
from scilc_drake.experiments.scenario_checks import (
    check_ignored_settings,
    check_resources,
    check_trial_periods,
    validate_common,
)
from scilc_drake.experiments.scenario_layout import (  # noqa: F401 (re-exported)
    FLAT_NAMES,
    field_comments,
)
from scilc_drake.systems.linearisation import linearise_along
from scilc_drake.systems.robot import RobotSpec
from scilc_drake.systems.scalar_plant import symbolic_scalar_plant

# a robot's joints, when its start guess does not say (the resource estimate)
MAX_JOINTS_ESTIMATE = 10


@dataclass
class CommonScenario:
    """The fields and checks both simulations share (their scenarios extend it)."""

    SIMULATION: ClassVar[str]  # 'sim1' or 'sim2'
    LEARNING_SIGNAL: ClassVar[str]  # 'error' or 'force': the laws it may use

    # number of trials
    iterations: int = 30
    # seeds everything drawn at random (Gaussian periods, warps, sensor noise)
    seed: int = 0
    # a run stops when max_error turns non-finite or exceeds this
    divergence_max_error: float = 10.0
    # the learning: alignment, law (and its own settings), memory, grid, filters
    ilc: IlcSpec = field(default_factory=IlcSpec)
    # Td, the trials' periods and how a trial varies
    periods: PeriodsSpec = field(default_factory=PeriodsSpec)
    # what the robot knows of T_i while a trial runs: !Oracle {} (T_i, given
    # before the trial: the paper), !OraclePhase {} (the trial's phase map
    # s_i(t) is given before it: under the 'warp' variation it plays at the
    # human's warp and learns with it), !Predicted {predictor} (it plays at a
    # period predicted from the trials before; the trial ends when the human's
    # motion ends, at T_i, and T_i is what it learns with) or !Online
    # {predictor, estimator} (it estimates the task's phase while the trial
    # runs and plays the reference at that phase, starting at the predicted
    # rate); or the kind's name alone (oracle, oracle-phase, predicted, online)
    period_knowledge: object = field(default_factory=Oracle)
    # the integrator: Drake's SimulatorConfig (error-controlled RK3)
    simulator: SimulatorConfig = field(default_factory=lambda: simulator_config(1e-3))

    def __setattr__(self, name: str, value) -> None:
        """``period_knowledge`` may be set by a kind's name: its variant with
        its defaults (the variant already there when it is that kind)."""
        if name == "period_knowledge" and isinstance(value, str):
            current = self.__dict__.get("period_knowledge")
            if getattr(current, "name", None) != value:
                value = knowledge_variant(value)
            else:
                value = current
        super().__setattr__(name, value)

    def __eq__(self, other) -> bool:
        """Field by field, as YAML (Drake's SimulatorConfig has no == of its own)."""
        if type(other) is not type(self):
            return NotImplemented
        return dump_scenario(self) == dump_scenario(other)

    @property
    def uses_phase_signal(self) -> bool:
        """Whether the learner needs a phase signal (method phase, or online)."""
        return self.ilc.method == "phase" or self.knowledge().online

    def knowledge(self) -> PeriodKnowledge:
        """The period knowledge's strategy: the block's variant itself
        (experiments.period_knowledge); ScenarioError when it is none."""
        return knowledge_variant(self.period_knowledge)

    def alignment(self):
        """The method's alignment (the phase method with ilc.phase_harmonics)."""
        check_choice("ilc.method", self.ilc.method, METHODS)
        return self.ilc.alignment()

    def law_context(self, model: LearningModel | None = None) -> LawContext:
        """What the law is built from (a simulation adds its model matrices;
        a model-based law gets ``model``, or the scenario's learning model:
        its variant applies its own gain error)."""
        if self.ilc.model_based:
            return self.ilc.law_context(model=model or self.learning_model())
        return self.ilc.law_context()

    def learning_model(self) -> LearningModel:
        """The model the model-based laws learn with (the simulation's)."""
        raise NotImplementedError

    def make_law(self, model: LearningModel | None = None) -> Law:
        """The scenario's law, from the one registry (core.ilc.laws.LAWS);
        ``model``: a model-based law's model (default: the scenario's)."""
        check_choice("ilc.law", self.ilc.law_name, laws_for(self.LEARNING_SIGNAL))
        try:
            return make_law(self.ilc.law, self.law_context(model), self.LEARNING_SIGNAL)
        except ValueError as error:  # the core's verdict on this field
            raise ScenarioError(f"ilc.law: {shorten(error)}") from None

    def make_ilc(self, model: LearningModel | None = None) -> PeriodVaryingILC:
        """Grid + alignment + law + Q-filter: the ILC this scenario describes
        (``model``: a model-based law's model, default the scenario's)."""
        try:
            return make_ilc(
                self.ilc,
                self.periods.desired_period_s,
                self.law_context(model),
                self.LEARNING_SIGNAL,
            )
        except ValueError as error:  # the core's verdict on this field
            raise ScenarioError(shorten(error)) from None

    def trial_warp(self, iteration: int, period_s: float) -> TimeWarp | None:
        """Iteration ``iteration``'s warp (variation 'warp'), from the seed; or None.

        None also for size 0: the 'speed' variation's own arithmetic, so its
        numbers are the same to the last bit.
        """
        periods = self.periods
        if periods.variation.name != "warp" or periods.warp_size == 0.0:
            return None
        coefficients = warp_coefficients(
            periods.warp_size, periods.warp_harmonics, self.seed, iteration
        )
        return TimeWarp(periods.desired_period_s, float(period_s), coefficients)

    def validate(self) -> None:
        """Raises ScenarioError (an InputError) in one line for the first bad field."""
        validate_common(self)
        self.validate_own()
        for name, block in self.disturbance_blocks().items():
            block.validate(f"disturbances.{name}", self.signal_dimension())
        check_ignored_settings(self)
        check_resources(self)
        check_trial_periods(self)

    def validate_own(self) -> None:
        """The simulation's own blocks' checks."""
        raise NotImplementedError

    # ---- options the other settings ignore are errors ---------------------------
    def gaussian_schedule(self) -> bool:
        """Whether the periods are drawn from N(mean_s, std_s) (!Gaussian)."""
        return isinstance(self.periods.schedule, Gaussian)

    def schedule_name(self) -> str:
        if isinstance(self.periods.schedule, Listed):
            return "listed periods (periods.schedule !Listed)"
        return f"{getattr(self.periods.schedule, 'name', '?')!r} periods"

    def check_own_ignored(self) -> None:
        """The simulation's own settings that another one switches off."""

    def fixed_step_s(self, period_s: float) -> float | None:
        """The fixed step of a trial played at ``period_s``, when the scenario
        steps at the playback's knots (Simulation I's ``step_at_knots``);
        None: the simulator block's own steps."""
        return None

    def trial_periods(self) -> np.ndarray:
        """T_1 .. T_iterations: the schedule's (listed, drawn or Table I's)."""
        schedule = self.periods.schedule
        return schedule.periods(
            self.iterations, self.seed, self.periods.desired_period_s
        )

    # ---- what a run costs, estimated before it allocates anything --------------
    def longest_period_s(self) -> float:
        """An upper bound of the run's longest trial (s)."""
        return self.periods.schedule.longest_s(
            self.iterations, self.periods.desired_period_s
        )

    def fastest_rate(self) -> float:
        """The closed loop's fastest rate (1/s), which bounds an explicit step."""
        return 1.0

    def signal_dimension(self) -> int:
        return 1

    def logged_columns(self) -> int:
        """Floats kept per logged sample of a trial (all signals of the run files)."""
        return 4

    def disturbance_blocks(self) -> dict[str, Disturbance]:
        """The disturbances the scenario gives (each one on), by name, in the
        registry's order (experiments.disturbances)."""
        blocks = getattr(self, "disturbances", None)
        if blocks is None:  # Simulation I: nothing is measured
            return {}
        return {
            f.name: getattr(blocks, f.name)
            for f in dataclasses.fields(blocks)
            if getattr(blocks, f.name) is not None
        }

    def uses_seed(self) -> bool:
        """Whether the seed draws anything (Gaussian periods, warps, sensor noise)."""
        if self.periods.warp_size > 0:
            return True
        if any(block.draws_from_seed() for block in self.disturbance_blocks().values()):
            return True
        return self.gaussian_schedule()

    def grid(self) -> LearningGrid:
        return LearningGrid.from_step(
            self.periods.desired_period_s, self.ilc.grid_step_s
        )


# period_knowledge is typed by the registered kinds (a new kind follows)
PERIOD_KNOWLEDGE.type_field(
    next(f for f in dataclasses.fields(CommonScenario) if f.name == "period_knowledge")
)


# ---- Simulation I ----------------------------------------------------------------
KNOT_STEP_MARGIN = 1e-10  # see Sim1Settings.fixed_step_s


# Drake's linearisations of Simulation I's plant, by (plant, task, grid)
_LINEARISATIONS: dict[str, tuple] = {}
MAX_LINEARISATIONS = 8


@dataclass(eq=False)  # CommonScenario's ==
class Sim1Settings(CommonScenario):
    """The Simulation I scenario: the paper's values, plus the choices it leaves open.

    The shared blocks (ilc, periods, period_knowledge, simulator) are
    CommonScenario's. Loaded from YAML with ``yaml_load_typed``.
    """

    SIMULATION: ClassVar[str] = "sim1"
    LEARNING_SIGNAL: ClassVar[str] = "error"  # what its laws learn from

    iterations: int = 60
    divergence_max_error: float = 1e3
    # the integrator: Drake's SimulatorConfig (error-controlled RK3)
    simulator: SimulatorConfig = field(default_factory=lambda: simulator_config(1e-5))
    # integrate every trial with fixed steps at the playback's knots: the step
    # is ilc.grid_step_s x T_i / Td (stretch, phase) or ilc.grid_step_s
    # (zero-fill), in simulator.integration_scheme; false: the simulator
    # block's own steps (error control at simulator.accuracy)
    step_at_knots: bool = False
    # the plant (15)
    plant: Sim1PlantSpec = field(default_factory=Sim1PlantSpec)
    # y_d, the output it should follow
    task: Sim1TaskSpec = field(default_factory=Sim1TaskSpec)

    def validate_own(self) -> None:
        csv = self.task.desired_output_csv
        if csv:
            desired = desired_from_csv(csv)
            if desired.end_time_s < self.periods.desired_period_s * (1 - 1e-9):
                raise ScenarioError(
                    f"{csv}: its samples end at {desired.end_time_s} s, before Td = "
                    f"{self.periods.desired_period_s} s"
                )
        self.plant.validate()

    def check_own_ignored(self) -> None:
        """step_at_knots steps at the playback's knots: the simulator block's
        error control, accuracy and largest step are then not used; and a
        known warp's knots are not evenly spaced in time."""
        if not self.step_at_knots:
            return
        default = simulator_fields(type(self)().simulator)
        given = simulator_fields(self.simulator)
        for name in ("use_error_control", "accuracy", "max_step_size"):
            if given[name] != default[name]:
                raise ScenarioError(
                    f"simulator.{name} would be ignored: step_at_knots is true "
                    "(fixed steps at the playback's knots); remove it or change "
                    "that setting"
                )
        if self.knowledge().knows_phase and self.periods.warp_size > 0:
            raise ScenarioError(
                "step_at_knots would be ignored: period_knowledge is 'oracle-phase' "
                "under a warp (the playback's knots are not evenly spaced in "
                "time); remove it or change that setting"
            )

    def fixed_step_s(self, period_s: float) -> float | None:
        if not self.step_at_knots:
            return None
        ilc = self.make_ilc()
        knot_spacing_s = ilc.grid.step_s / ilc.alignment.grid_rate(
            ilc.grid, float(period_s)
        )
        # a hair (1e-10) longer: the steps' rounding then ends the last one at
        # T_i (cut to it), with no sliver of a step of ~1e-15 s after it
        return knot_spacing_s * (1.0 + KNOT_STEP_MARGIN)

    def desired_output(self):
        """y_d: the paper's, or the samples in task.desired_output_csv."""
        if self.task.desired_output_csv:
            return desired_from_csv(self.task.desired_output_csv)
        return sim1_desired_output

    def symbolic_plant(self):
        """The plant of eq. (15) as Drake's C++ ``SymbolicVectorSystem``."""
        plant = self.plant
        return symbolic_scalar_plant(
            plant.sin_coefficient,
            plant.cos_coefficient,
            plant.input_gain,
            plant.output_gain,
        )

    def linearisation(self) -> tuple[np.ndarray, np.ndarray, float]:
        """(A_k, B_k at the grid points s_0 .. s_{N-2}, C) of the plant (15)
        linearised by Drake along the task x_d(s) = y_d(s) / C (pydrake's
        ``FirstOrderTaylorApproximation``; the plant is affine in u: any u).
        Computed once per plant, task and grid (a run builds its ILC more
        than once)."""
        key = repr(
            (self.plant, self.task, self.ilc.grid_step_s,
             self.periods.desired_period_s)
        )  # fmt: skip
        if key not in _LINEARISATIONS:
            grid = self.grid()
            states = np.asarray(self.desired_output()(grid.points), dtype=float)
            states = states[:-1] / self.plant.output_gain
            a, b, c, _ = linearise_along(self.symbolic_plant(), states[:, None], 0.0)
            a, b = a[:, 0, 0].copy(), b[:, 0, 0].copy()
            a.setflags(write=False)
            b.setflags(write=False)
            if len(_LINEARISATIONS) >= MAX_LINEARISATIONS:
                _LINEARISATIONS.clear()
            _LINEARISATIONS[key] = (a, b, float(c[0, 0, 0]))
        return _LINEARISATIONS[key]

    def learning_model(self) -> LearningModel:
        """The plant (15) linearised along the task (:meth:`linearisation`): a
        time-varying scalar model over the grid's steps; the error falls by
        G v."""
        a, b, c = self.linearisation()
        return LearningModel((ChannelModel(a[:, None, None], b[:, None, None], [c]),))

    def system_CB(self) -> float:
        """C B of the plant (15): 0.05 * 12 = 0.6 in the paper."""
        return self.plant.output_gain * self.plant.input_gain

    def bound(self) -> float | None:
        """Bound (24) of the chosen law with C B (the D-type law: eq. 24
        itself); None for a model-based law (it is not its figure)."""
        return finite_or_none(self.make_law().bound(self.system_CB()))


# ---- Simulation II ---------------------------------------------------------------
# Learning laws of Simulation II: the registry's laws that learn from the force
# (a new law is a class and one LAWS line in scilc_drake.core.ilc.laws).
SIM2_LAWS = laws_for("force")
SIM1_LAWS = laws_for("error")
RECOMMENDED_LAW = "impedance-inverse"


@dataclass(eq=False)  # CommonScenario's ==
class Sim2Settings(CommonScenario):
    """The Simulation II scenario: the paper's values, plus the choices it leaves open.

    The shared blocks (ilc, periods, period_knowledge, simulator) are
    CommonScenario's. Loaded from YAML with ``yaml_load_typed``. The defaults
    are the paper's 2-DOF arm in the x-z plane; ``robot`` and ``task.space``
    put any arm in a 2-D or 3-D task (``scenarios/panda_circle.yaml``).
    """

    SIMULATION: ClassVar[str] = "sim2"
    LEARNING_SIGNAL: ClassVar[str] = "force"  # what its laws learn from

    # the learning: alignment, law, memory, grid, filters
    ilc: IlcSpec = field(
        default_factory=lambda: IlcSpec(
            law=RECOMMENDED_LAW, learning_rates=[0.25, 0.2, 0.18, 0.16, 0.14]
        )
    )
    # Td, the trials' periods (the paper's Table I) and how a trial varies
    periods: PeriodsSpec = field(default_factory=lambda: PeriodsSpec(schedule="table1"))
    # the human partner: stiffness and desired path
    human: HumanSpec = field(default_factory=HumanSpec)
    # the arm: model file, packages, base pose, end effector, task joints, the
    # start posture's guess (the paper arm's [1.4, -2.8] rad by default)
    robot: RobotSpec = field(
        default_factory=lambda: RobotSpec(start_joint_guess=[1.4, -2.8])
    )
    # the impedance controller
    controller: ImpedanceControllerSpec = field(default_factory=ImpedanceControllerSpec)
    # the task's coordinates, start point and first reference
    task: Sim2TaskSpec = field(default_factory=Sim2TaskSpec)
    # Meshcat's drawing
    visualization: VisualizationSpec = field(default_factory=VisualizationSpec)
    # the disturbances of what the robot measures (a force sensor, ...)
    disturbances: DisturbancesSpec = field(default_factory=DisturbancesSpec)
    # the robot over LCM (scilc robot-sim and scilc hardware; sim2 ignores it)
    lcm: LcmSpec = field(default_factory=LcmSpec)

    @property
    def task_space(self) -> TaskSpace:
        return TaskSpace(self.task.space)

    def validate_own(self) -> None:
        n = self.task.validate()
        self.human.validate(n)
        self.controller.validate(n)
        self.visualization.validate()
        self.lcm.validate()
        try:
            self.robot.validate()
        except InputError as error:
            raise ScenarioError(str(error)) from None

    def fastest_rate(self) -> float:
        """Lambda(0), the impedance model's (Kp + Kh) / Kv, and every enabled
        disturbance's rates (a sensor's filters and sampling)."""
        model = (
            np.asarray(self.controller.stiffness) + np.asarray(self.human.stiffness)
        ) / np.asarray(self.controller.damping)
        rates = [self.controller.constraint_rate, float(model.max())]
        for block in self.disturbance_blocks().values():
            rates += block.rates()
        return float(max(rates))

    def signal_dimension(self) -> int:
        return len(self.task.space)

    def logged_columns(self) -> int:
        # time, X, X_r, X_h, F_h (n each), q (one per joint: ~the start guess)
        joints = len(self.robot.start_joint_guess) or MAX_JOINTS_ESTIMATE
        return 1 + 4 * len(self.task.space) + joints

    @property
    def Kh(self) -> np.ndarray:
        return np.diag(self.human.stiffness)

    @property
    def Kp(self) -> np.ndarray:
        return np.diag(self.controller.stiffness)

    @property
    def Kv(self) -> np.ndarray:
        return np.diag(self.controller.damping)

    def law_context(self, model: LearningModel | None = None) -> LawContext:
        return dataclasses.replace(
            super().law_context(model),
            human_stiffness=self.Kh,
            impedance_stiffness=self.Kp,
            impedance_damping=self.Kv,
        )

    def learning_model(self) -> LearningModel:
        """The impedance model, eq. (13), per task axis: F'_h falls by P v when
        X_r moves by v, P = Kh / (Kv d/dt + Kp + Kh)."""
        gains = zip(np.diag(self.Kh), np.diag(self.Kp), np.diag(self.Kv), strict=True)
        return LearningModel(
            tuple(
                ChannelModel([[-(kp + kh) / kv]], [kh / kv], [1.0])
                for kh, kp, kv in gains
            )
        )

    def system_CB(self) -> np.ndarray:
        """C B of the learning system (14): B = K_h K_v^-1, C = I."""
        return self.Kh @ np.linalg.inv(self.Kv)

    def bound(self) -> float | None:
        """Bound (24) of the chosen law; None for a model-based law."""
        return finite_or_none(self.make_law().bound(self.system_CB()))


def finite_or_none(value: float) -> float | None:
    """``value``, or None when it is NaN (a figure the law does not have)."""
    value = float(value)
    return None if np.isnan(value) else value


def dump_scenario(scenario) -> str:
    return yaml_dump_typed(scenario)


def bound_warning(scenario) -> str | None:
    """A warning when bound (24) is 1 or more (allowed: divergence can be studied)."""
    bound = scenario.bound()
    if bound is not None and bound >= 1.0:
        return f"bound (24) is {bound:.4g} >= 1: convergence is not guaranteed"
    return None


__all__ = [
    "FLAT_NAMES",
    "METHODS",
    "PERIOD_SCHEDULES",
    "RECOMMENDED_LAW",
    "SIM1_LAWS",
    "SIM2_LAWS",
    "CommonScenario",
    "ScenarioError",
    "Sim1Settings",
    "Sim2Settings",
    "bound_warning",
    "check_positive_diagonal",
    "dump_scenario",
]
