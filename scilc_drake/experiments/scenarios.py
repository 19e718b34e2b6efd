"""Scenarios: every parameter of a run as plain data, loaded from YAML, validated.

    scenario = load_scenario("sim2", "scenarios/paper_sim2.yaml")
    print(dump_scenario(scenario))   # loads back unchanged

A scenario is nested blocks, the way Drake's ``hardware_sim`` scenario is
(:mod:`scilc_drake.experiments.scenario_blocks`): ``ilc``, ``periods``,
``period_knowledge``, ``simulator`` (Drake's ``SimulatorConfig``) and each
simulation's own. A field is named by its dotted path (``ilc.method``,
``periods.std_s``); :data:`~scilc_drake.experiments.scenario_layout.FLAT_NAMES`
maps the flat names of scilc 0.3 to them, so those files still load (with one
warning line) and the command line's options and study specs may keep the
short names.

Loading uses ``pydrake.common.yaml.yaml_load_typed``, as Drake's own examples
do: an unknown key, a wrong type or YAML that does not parse is an error.

A scenario is data: this module imports the NumPy core (to build the ILC a
scenario describes) and config entries (:class:`~scilc_drake.systems.robot.RobotSpec`,
the paths), never a diagram builder or a runner. The simulations
(:mod:`scilc_drake.experiments.sim1`, :mod:`scilc_drake.experiments.sim2`) import it, not the reverse.
The names a scenario may give (methods, laws, period schedules) are read from
one registry each: :data:`~scilc_drake.core.ilc.ALIGNMENTS`, the law registry
:data:`~scilc_drake.core.ilc.laws.LAWS`, :data:`PERIOD_SCHEDULES`; the command
line reads the same tables.
"""

import copy
import dataclasses
import importlib.resources
import inspect
import logging
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

import numpy as np
import yaml
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.systems.analysis import SimulatorConfig

from scilc_drake.core.errors import InputError
from scilc_drake.core.files import describe_path, physical_memory_bytes, read_user_file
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
from scilc_drake.core.yaml_safety import MAX_CHARS, check_yaml, shorten
from scilc_drake.experiments.checks import (  # noqa: F401 (re-exported)
    INTEGRATOR_ACCURACY_RANGE,
    MAX_STEPS_PER_TRIAL,
    MAX_TIME_S,
    MEMORY_FRACTION,
    MIN_PERIOD_S,
    MIN_SAMPLES_PER_TRIAL,
    MIN_TIME_STEP_S,
    RATE_RANGE,
    RK3_STABILITY,
    SEED_LIMIT,
    ScenarioError,
    check_choice,
    check_rate,
    check_time,
)
from scilc_drake.experiments.disturbances import (  # noqa: F401 (re-exported)
    DISTURBANCES,
    Disturbance,
    ForceSensorSpec,
)
from scilc_drake.experiments.period_knowledge import (
    PERIOD_KNOWLEDGE,
    Oracle,
    PeriodKnowledge,
    knowledge_variant,
)
from scilc_drake.experiments.periods import (
    PERIOD_SCHEDULES,
    VARIATIONS,
    Gaussian,
    Listed,
)
from scilc_drake.experiments.scenario_blocks import (  # noqa: F401 (re-exported)
    IMPLICIT_SCHEMES,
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
    check_integer,
    check_positive_diagonal,
    simulator_config,
    simulator_fields,
    validate_simulator,
)
from scilc_drake.experiments.scenario_layout import (
    FLAT_NAMES,
    dump_with_comments,
    field_comments,  # noqa: F401 (re-exported)
    field_path,
    migrate_flat_layout,
    migrate_variants,
    scalar_knowledge_to_block,
)
from scilc_drake.systems.linearisation import linearise_along
from scilc_drake.systems.robot import RobotSpec
from scilc_drake.systems.scalar_plant import symbolic_scalar_plant

LOG = logging.getLogger("scilc_drake")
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

    def validate_common(self) -> None:
        """Checks shared by both simulations; raises ScenarioError naming the field."""
        check_integer("iterations", self.iterations, 1)
        check_integer("seed", self.seed, 0, SEED_LIMIT - 1)
        if not np.isfinite(self.divergence_max_error) or self.divergence_max_error <= 0:
            raise ScenarioError(
                f"divergence_max_error must be positive, got {self.divergence_max_error}"
            )
        # every time first: the checks below divide by them
        self.periods.validate()
        desired = self.periods.desired_period_s
        self.ilc.validate("ilc", desired, self.LEARNING_SIGNAL)
        validate_simulator(self.simulator)
        self.knowledge().validate("period_knowledge", self.ilc.grid_step_s)
        if self.knowledge().knows_phase and self.ilc.method == "phase":
            raise ScenarioError(
                "ilc.method 'phase' estimates the phase map that "
                "period_knowledge !OraclePhase gives: use method stretch "
                "with oracle-phase, or another period_knowledge"
            )
        if self.ilc.sample_period_s > desired / MIN_SAMPLES_PER_TRIAL:
            raise ScenarioError(
                f"ilc.sample_period_s {self.ilc.sample_period_s} s gives fewer than "
                f"{MIN_SAMPLES_PER_TRIAL} samples in a trial of Td = {desired} s: the "
                "learning signal would not be seen"
            )

    def validate(self) -> None:
        """Raises ScenarioError (an InputError) in one line for the first bad field."""
        self.validate_common()
        self.validate_own()
        for name, block in self.disturbance_blocks().items():
            block.validate(f"disturbances.{name}", self.signal_dimension())
        self.check_ignored_settings()
        self.check_resources()
        self.check_trial_periods()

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

    def check_ignored_settings(self) -> None:
        """Refuse the one setting no variant can hold apart: a seed when nothing
        is random (the variants carry only their own fields, so no other
        field can be given and ignored); and the simulation's own
        (:meth:`check_own_ignored`). One line: which, why."""
        if self.seed != type(self)().seed and not self.uses_seed():
            raise ScenarioError(
                f"seed would be ignored: nothing is random (the "
                f"{self.schedule_name()}, no warp, no sensor noise); remove it or "
                "change that setting"
            )
        self.check_own_ignored()

    def check_own_ignored(self) -> None:
        """The simulation's own settings that another one switches off."""

    def fixed_step_s(self, period_s: float) -> float | None:
        """The fixed step of a trial played at ``period_s``, when the scenario
        steps at the playback's knots (Simulation I's ``step_at_knots``);
        None: the simulator block's own steps."""
        return None

    def check_trial_periods(self) -> None:
        """Every trial's period (listed, drawn or the schedule's) in range."""
        try:
            periods = self.trial_periods()
        except ValueError as error:  # the core's draw is the schedule's verdict
            raise ScenarioError(f"the period schedule: {error}") from None
        short = periods[~(periods >= MIN_PERIOD_S)]
        if short.size:
            raise ScenarioError(
                f"a trial period of {short[0]:.4g} s ({self.schedule_name()}) is below "
                f"{MIN_PERIOD_S:g} s; lower periods.schedule.std_s or raise the periods"
            )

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

    def check_resources(self) -> None:
        """Refuse a scenario whose run cannot fit this machine (one line, the numbers).

        Raises:
            ScenarioError: too many integrator steps per trial, or too much memory
                (the learning grid, the samples of a trial, the run's arrays).
        """
        longest = self.longest_period_s()
        rate = self.fastest_rate()
        max_step = self.fixed_step_s(longest) or self.simulator.max_step_size
        stable = 0.0 if self.simulator.integration_scheme in IMPLICIT_SCHEMES else 1.0
        steps = longest * max(1.0 / max_step, stable * rate / RK3_STABILITY)
        if steps > MAX_STEPS_PER_TRIAL:
            raise ScenarioError(
                f"a trial of {longest:.4g} s needs ~{steps:.3g} integrator steps "
                f"(the loop's fastest rate {rate:.3g} 1/s allows steps of "
                f"{RK3_STABILITY / rate:.3g} s); at most {MAX_STEPS_PER_TRIAL:,} "
                "are allowed: lower the rate or shorten the trial"
            )
        sample_period = self.ilc.sample_period_s
        samples = steps + (longest / sample_period if sample_period else 0)
        grid_points = self.periods.desired_period_s / self.ilc.grid_step_s + 1
        dim = self.signal_dimension()
        depth = self.ilc.memory_m + 1
        # learner: 2 histories (depth), the spline (4) and its nested lists (~128 B
        # a coefficient); a trial's sample log (~32 B a float); the run's arrays
        learner = grid_points * dim * (16 * depth + 32 + 128)
        trial = samples * (dim + 1) * 32
        run = self.iterations * (8 + samples * self.logged_columns() * 8)
        needed = learner + trial + run
        available = MEMORY_FRACTION * physical_memory_bytes()
        if needed > available:
            raise ScenarioError(
                f"this run needs ~{needed / 1e9:.3g} GB (a grid of {grid_points:.3g} "
                f"points, ~{samples:.3g} samples a trial, {self.iterations:,} "
                f"iterations); at most {available / 1e9:.3g} GB (half this machine's "
                "memory) are allowed"
            )
        # periodic events end an integrator step each: the learner's samples and
        # the online phase estimate's updates
        events = {"ilc.sample_period_s": sample_period}
        if self.knowledge().online:
            events["period_knowledge.estimator.update_period_s"] = (
                self.knowledge().estimator.update_period_s
            )
        counts = {name: longest / period for name, period in events.items() if period}
        if counts and steps + sum(counts.values()) > MAX_STEPS_PER_TRIAL:
            name = max(counts, key=counts.get)
            raise ScenarioError(
                f"{name} {events[name]:g} s makes a trial of {longest:.4g} s take "
                f"~{steps + sum(counts.values()):.3g} steps (an event each); at "
                f"most {MAX_STEPS_PER_TRIAL:,} are allowed: raise {name}"
            )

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


# ---- loading ---------------------------------------------------------------------
SIMULATIONS = {"sim1": Sim1Settings, "sim2": Sim2Settings}


def scenario_class(simulation: str):
    try:
        return SIMULATIONS[simulation]
    except KeyError:
        raise ScenarioError(
            f"unknown simulation {simulation!r}; choose one of {', '.join(SIMULATIONS)}"
        ) from None


def set_field(scenario, name: str, value) -> None:
    """Set field ``name`` (dotted, a flat name of FLAT_NAMES, or a moved name of
    scilc 0.4) to a copy of ``value``.

    A variant's field takes a name (``ilc.law``: ``"norm-optimal"``, its
    defaults, or the variant there kept when it is that law) or a variant; a
    variant's own field is reached through it (``ilc.law.input_change_weight``)
    and refused, naming the variant, when it has no such field. A
    disturbance is turned on or off by ``disturbances.NAME.enabled`` (true:
    its block with its defaults; false: null)."""
    dotted = field_path(scenario.SIMULATION, name)
    parts = dotted.split(".")
    shown = name if dotted == name else f"{name} ({dotted})"
    if len(parts) == 3 and parts[0] == "disturbances" and parts[2] == "enabled":
        _switch_disturbance(scenario, name, parts[1], value)
        return
    if dotted == "periods.listed_s":  # scilc 0.4: listed periods replace the schedule
        scenario.periods.listed_s = copy.deepcopy(value)
        return
    target = scenario
    for depth, part in enumerate(parts):
        # a name that is no field is refused, not set as a new attribute (nor
        # over a method)
        if dataclasses.is_dataclass(target):
            names = {f.name for f in dataclasses.fields(target)}
        else:  # Drake's SimulatorConfig
            names = {f.name for f in getattr(target, "__fields__", ())}
        if part not in names:
            above = ".".join(parts[:depth])
            kind = getattr(type(target), "name", None)
            if kind is not None and depth:  # a variant
                raise ScenarioError(
                    f"{shown}: {above} is {kind!r} (!{type(target).__name__}), "
                    f"which has no field {part}"
                    + (f" (its fields: {', '.join(sorted(names))})" if names else "")
                )
            raise ScenarioError(
                f"unknown scenario field {name!r} ({'.'.join(parts[: depth + 1])} "
                "does not exist)"
            )
        if depth < len(parts) - 1:
            child = getattr(target, part)
            if child is None:  # a disturbance that is off
                block = ".".join(parts[: depth + 1])
                raise ScenarioError(
                    f"{shown}: {block} is off (null); turn it on first "
                    f"({block}.enabled: true, or its block in the scenario)"
                )
            target = child
    setattr(target, parts[-1], copy.deepcopy(value))


def switch_field_type(dotted: str):
    """The type a name that set_field takes but that is no field holds: a
    disturbance's switch (``disturbances.NAME.enabled``: bool) and the listed
    periods of scilc 0.4 (``periods.listed_s``); None for any other name."""
    parts = dotted.split(".")
    if len(parts) == 3 and parts[0] == "disturbances" and parts[2] == "enabled":
        return bool
    if dotted == "periods.listed_s":
        return list[float]
    return None


def _switch_disturbance(scenario, name: str, block: str, value) -> None:
    blocks = getattr(scenario, "disturbances", None)
    fields = {f.name: f for f in dataclasses.fields(blocks)} if blocks else {}
    if block not in fields:
        raise ScenarioError(f"unknown scenario field {name!r}")
    if not isinstance(value, bool):
        raise ScenarioError(f"{name} must be true or false, got {shorten(repr(value))}")
    if not value:
        setattr(blocks, block, None)
    elif getattr(blocks, block) is None:  # its block's class: Optional[X]'s X
        (kind,) = [
            t for t in typing.get_args(fields[block].type) if t is not type(None)
        ]
        setattr(blocks, block, kind())


def with_fields(scenario, settings: dict | None = None, **fields):
    """A copy of ``scenario`` with fields set: ``settings`` by dotted name
    (``{"ilc.method": "phase"}``), ``fields`` by flat name (``iterations=3``).

        with_fields(Sim1Settings(), iterations=3, method="phase")
    """
    scenario = copy.deepcopy(scenario)
    for name, value in {**(settings or {}), **fields}.items():
        set_field(scenario, name, value)
    return scenario


def shipped_scenarios() -> dict[str, Path]:
    """The scenarios shipped inside the package, by name (``panda_circle``, ...)."""
    folder = Path(str(importlib.resources.files("scilc_drake") / "shipped_scenarios"))
    return {path.stem: path for path in sorted(folder.glob("*.yaml"))}


def find_scenario_file(path: Path | str) -> Path:
    """``path`` if it is a regular file, else the shipped scenario of that name.

    A folder, FIFO or device at ``path`` is named as what it is (not "not found").
    """
    path = Path(path)
    if path.is_file():
        return path
    shipped = shipped_scenarios()
    name = path.name.removesuffix(".yaml")
    if path.parent == Path(".") and name in shipped:
        return shipped[name]
    kind = describe_path(path)
    if kind is not None:
        raise ScenarioError(f"scenario file {path} is {kind}, not a file")
    raise ScenarioError(
        f"scenario file not found: {path} (shipped scenarios: {', '.join(shipped)})"
    )


def load_scenario(simulation: str, path: Path | str | None = None):
    """The scenario of ``simulation`` from a YAML file (defaults when None).

    ``path`` is a file, or the name of a shipped scenario (``panda_circle``).
    Relative paths inside it (robot model, package folders, the desired
    output's CSV) are relative to the file's folder, and made absolute here.
    The file must be a regular file of at most
    :data:`~scilc_drake.core.yaml_safety.MAX_CHARS` bytes.
    """
    schema = scenario_class(simulation)
    if path is None:
        return schema()
    path = find_scenario_file(path)
    try:
        text = read_user_file(path, "scenario file", MAX_CHARS)
    except InputError as error:
        raise ScenarioError(str(error)) from None
    scenario = parse_scenario(simulation, text, label=str(path))
    resolve_paths(scenario, path.resolve().parent)
    return scenario


def resolve_paths(scenario, folder: Path) -> None:
    """Make the scenario's relative file paths absolute, relative to ``folder``."""

    def absolute(text: str) -> str:
        if not text or "://" in text or Path(text).is_absolute():
            return text
        return str(folder / text)

    if isinstance(scenario, Sim1Settings):
        scenario.task.desired_output_csv = absolute(scenario.task.desired_output_csv)
    if isinstance(scenario, Sim2Settings):
        scenario.robot.model = absolute(scenario.robot.model)
        scenario.robot.packages = {
            name: absolute(value) for name, value in scenario.robot.packages.items()
        }


def parse_scenario(simulation: str, text: str, label: str = "scenario"):
    """The scenario of ``simulation`` from YAML ``text``; ScenarioError naming
    ``label`` when it does not load.

    The text passes :func:`~scilc_drake.core.yaml_safety.check_yaml` first (bounded
    size, no duplicate key, no alias bomb: Drake's loader keeps the last of two
    equal keys, and expanded a bomb into gigabytes); quoted errors are cut. A
    file in the flat layout of scilc 0.3 is migrated, with one warning line.
    """
    schema = scenario_class(simulation)
    try:
        check_yaml(text, label)
    except InputError as error:
        raise ScenarioError(str(error)) from None
    # composed only: Drake's tags (!LissajousTrajectory) need no constructor
    root = yaml.compose(text, Loader=yaml.SafeLoader)
    if not isinstance(root, yaml.MappingNode):
        raise ScenarioError(
            f"{label} is not a mapping of scenario fields (an empty file, a "
            "list, a single value); leave out --scenario for the defaults"
        )
    scalar_knowledge_to_block(root)
    moved = migrate_flat_layout(simulation, root, label)
    variants_moved = migrate_variants(simulation, root, label, schema())
    text = yaml.serialize(root)
    if variants_moved and not moved:
        old, new = variants_moved[0]
        LOG.warning(
            f"{label}: the layout of scilc 0.4 ({len(variants_moved)} block"
            f"{'s' if len(variants_moved) > 1 else ''} moved into tagged variants, "
            f"e.g. {old} -> {new}); scilc show-scenario {simulation} --scenario "
            f"{label} prints it in the current layout"
        )
    if moved:
        flat, dotted = moved[0]
        LOG.warning(
            f"{label}: the flat layout of scilc 0.3 ({len(moved)} field"
            f"{'s' if len(moved) > 1 else ''} moved into blocks, e.g. {flat} -> "
            f"{dotted}); scilc show-scenario {simulation} --scenario {label} "
            "prints it in the nested layout"
        )
    try:
        return yaml_load_typed(schema=schema, data=text, defaults=schema())
    except Exception as error:  # PyYAML, Drake's schema checks, type conversions
        raise ScenarioError(f"{label}: {shorten(error)}") from None


def dump_scenario(scenario) -> str:
    return yaml_dump_typed(scenario)


def dump_scenario_with_comments(scenario) -> str:
    """:func:`dump_scenario` with each field's comment (meaning, units) above it.

    Loads back to the same scenario (YAML ignores comments).
    """
    return dump_with_comments(scenario, dump_scenario(scenario))


def variants_reference(simulation: str) -> str:
    """Every variant a ``simulation`` scenario's tagged fields may hold, as
    commented YAML (one entry per variant: its tag, its fields with their
    defaults and comments): ``ilc.law`` (the laws of its learning signal),
    ``period_knowledge`` and, in Simulation II, each disturbance's block."""
    from scilc_drake.core.ilc.laws import LAW_VARIANTS

    schema = scenario_class(simulation)
    laws = [LAW_VARIANTS.variants[n] for n in laws_for(schema.LEARNING_SIGNAL)]
    sections = [
        ("periods.schedule", "schedule", list(PERIOD_SCHEDULES.variants.values()), True),
        ("periods.variation", "variation", list(VARIATIONS.variants.values()), True),
        ("ilc.law", "law", laws, True),
        ("period_knowledge", "period_knowledge", list(PERIOD_KNOWLEDGE.variants.values()), True),
    ]  # fmt: skip
    if simulation == "sim2":
        for name, block in DISTURBANCES.items():
            sections.append((f"disturbances.{name}", name, [block], False))
    out: list[str] = []
    for path, key, variants, tagged in sections:
        out.append(f"# ---- {path}: " + ("one of these; its name alone gives its "
                   "defaults" if tagged else "give the block to turn it on") + " ----")  # fmt: skip
        for variant in variants:
            summary = (inspect.getdoc(variant) or "").split("\n\n")[0]
            name = getattr(variant, "name", key)
            out += [f"# {name}: {line}" for line in summary.splitlines()[:1]]
            out += [f"#   {line}" for line in summary.splitlines()[1:]]
            tag = f" !{variant.__name__}" if tagged else ""
            instance = variant()
            if not dataclasses.fields(instance):
                out.append(f"{key}:{tag} {{}}")
                continue
            body = dump_with_comments(instance, yaml_dump_typed(instance))
            out.append(f"{key}:{tag}")
            out += [f"  {line}" if line else line for line in body.splitlines()]
        out.append("")
    return "\n".join(out)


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
    "SIMULATIONS",
    "CommonScenario",
    "ScenarioError",
    "Sim1Settings",
    "Sim2Settings",
    "bound_warning",
    "check_positive_diagonal",
    "dump_scenario",
    "load_scenario",
    "parse_scenario",
    "scenario_class",
    "set_field",
    "switch_field_type",
    "with_fields",
]
