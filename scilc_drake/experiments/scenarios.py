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
import logging
from collections.abc import Callable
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
    MODEL_BASED_LAWS,
    ChannelModel,
    Law,
    LawConfig,
    LearningGrid,
    LearningModel,
    PeriodVaryingILC,
    PhaseAlignment,
    TimeWarp,
    gaussian_periods,
    laws_for,
    make_alignment,
    make_law,
    pace_basis,
    table1_periods,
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
    PERIOD_KNOWLEDGE as PERIOD_KNOWLEDGE_KINDS,
)
from scilc_drake.experiments.period_knowledge import PERIOD_PREDICTORS, Oracle
from scilc_drake.experiments.scenario_blocks import (  # noqa: F401 (re-exported)
    IMPLICIT_SCHEMES,
    METHODS,
    DisturbancesSpec,
    HumanSpec,
    IlcSpec,
    ImpedanceControllerSpec,
    LcmSpec,
    ModelLawSpec,
    OnlinePhaseSpec,
    PeriodKnowledgeSpec,
    PeriodsSpec,
    Sim1PlantSpec,
    Sim1TaskSpec,
    Sim2TaskSpec,
    VisualizationSpec,
    check_integer,
    check_positive_diagonal,
    simulator_config,
    validate_simulator,
)
from scilc_drake.experiments.scenario_blocks import PERIOD_SCHEDULES as SCHEDULE_NAMES
from scilc_drake.experiments.scenario_layout import (
    FLAT_NAMES,
    dump_with_comments,
    field_comments,  # noqa: F401 (re-exported)
    field_path,
    migrate_flat_layout,
)
from scilc_drake.systems.linearisation import linearise_along
from scilc_drake.systems.robot import RobotSpec
from scilc_drake.systems.scalar_plant import symbolic_scalar_plant

LOG = logging.getLogger("scilc_drake")
# a robot's joints, when its start guess does not say (the resource estimate)
MAX_JOINTS_ESTIMATE = 10
# Period schedules: name -> T_1 .. T_iterations.
PERIOD_SCHEDULES: dict[str, Callable[["CommonScenario"], np.ndarray]] = {
    "gaussian": lambda s: gaussian_periods(
        s.iterations, s.periods.mean_s, s.periods.std_s, s.seed
    ),
    "table1": lambda s: table1_periods(s.iterations, s.periods.desired_period_s),
}
assert tuple(PERIOD_SCHEDULES) == SCHEDULE_NAMES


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
    # the learning: alignment, law, memory, grid, filters
    ilc: IlcSpec = field(default_factory=IlcSpec)
    # the model-based laws' weights, step, filter and model error
    model_law: ModelLawSpec = field(default_factory=ModelLawSpec)
    # Td, the trials' periods and how a trial varies
    periods: PeriodsSpec = field(default_factory=PeriodsSpec)
    # what the robot knows of T_i while a trial runs
    period_knowledge: PeriodKnowledgeSpec = field(default_factory=PeriodKnowledgeSpec)
    # the integrator: Drake's SimulatorConfig (error-controlled RK3)
    simulator: SimulatorConfig = field(default_factory=lambda: simulator_config(1e-3))

    def __eq__(self, other) -> bool:
        """Field by field, as YAML (Drake's SimulatorConfig has no == of its own)."""
        if type(other) is not type(self):
            return NotImplemented
        return dump_scenario(self) == dump_scenario(other)

    @property
    def uses_phase_signal(self) -> bool:
        """Whether the learner needs a phase signal (method phase, or online)."""
        return self.ilc.method == "phase" or self.knowledge().online

    def knowledge(self) -> Oracle:
        """The period knowledge's strategy (experiments.period_knowledge)."""
        kinds = tuple(PERIOD_KNOWLEDGE_KINDS)  # the live registry
        check_choice("period_knowledge.kind", self.period_knowledge.kind, kinds)
        check_choice(
            "period_knowledge.predictor",
            self.period_knowledge.predictor,
            PERIOD_PREDICTORS,
        )
        return PERIOD_KNOWLEDGE_KINDS[self.period_knowledge.kind](self.period_knowledge)

    def alignment(self):
        """The method's alignment (the phase method with ilc.phase_harmonics)."""
        check_choice("ilc.method", self.ilc.method, METHODS)
        if self.ilc.method == "phase":
            return PhaseAlignment(harmonics=self.ilc.phase_harmonics)
        return make_alignment(self.ilc.method)

    def law_config(self, model: LearningModel | None = None) -> LawConfig:
        """What the law is built from (a simulation adds its model matrices;
        a model-based law gets ``model``, or the scenario's learning model,
        its gain times model_law.model_gain_factor)."""
        model_law = self.model_law
        if self.ilc.law not in MODEL_BASED_LAWS:
            model = None
        else:
            model = (model or self.learning_model()).scaled(model_law.model_gain_factor)
        return LawConfig(
            self.ilc.learning_rates,
            self.ilc.filter_cutoffs()[0],
            model=model,
            input_change_weight=model_law.input_change_weight,
            gradient_step=model_law.gradient_step,
            inverse_filter_cutoff_hz=model_law.inverse_filter_cutoff_hz,
        )

    def learning_model(self) -> LearningModel:
        """The model the model-based laws learn with (the simulation's)."""
        raise NotImplementedError

    def make_law(self, model: LearningModel | None = None) -> Law:
        """The scenario's law, from the one registry (core.ilc.laws.LAWS);
        ``model``: a model-based law's model (default: the scenario's)."""
        check_choice("ilc.law", self.ilc.law, laws_for(self.LEARNING_SIGNAL))
        try:
            return make_law(self.ilc.law, self.law_config(model), self.LEARNING_SIGNAL)
        except ValueError as error:  # the core's verdict on this field
            raise ScenarioError(f"ilc.law: {shorten(error)}") from None

    def make_ilc(self, model: LearningModel | None = None) -> PeriodVaryingILC:
        """Grid + alignment + law + Q-filter: the ILC this scenario describes
        (``model``: a model-based law's model, default the scenario's)."""
        pace = (
            None if self.ilc.pace_basis == "none" else pace_basis(self.ilc.pace_basis)
        )
        return PeriodVaryingILC(
            self.grid(),
            self.alignment(),
            self.make_law(model),
            self.ilc.filter_cutoffs()[1],
            pace,
            self.ilc.pace_ridge,
        )

    def trial_warp(self, iteration: int, period_s: float) -> TimeWarp | None:
        """Iteration ``iteration``'s warp (variation 'warp'), from the seed; or None.

        None also for size 0: the 'speed' variation's own arithmetic, so its
        numbers are the same to the last bit.
        """
        periods = self.periods
        if periods.variation != "warp" or periods.warp_size == 0.0:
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
        self.ilc.validate()
        validate_simulator(self.simulator)
        self.period_knowledge.validate(self.ilc.grid_step_s)
        if self.knowledge().knows_phase and self.ilc.method == "phase":
            raise ScenarioError(
                "ilc.method 'phase' estimates the phase map that "
                "period_knowledge.kind 'oracle-phase' gives: use method stretch "
                "with oracle-phase, or another period_knowledge.kind"
            )
        check_choice("ilc.law", self.ilc.law, laws_for(self.LEARNING_SIGNAL))
        self.model_law.validate(self.ilc.grid_step_s, self.ilc.law)
        desired = self.periods.desired_period_s
        if self.ilc.grid_step_s >= desired / 2:
            raise ScenarioError(
                "ilc.grid_step_s must be well below periods.desired_period_s"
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
        for name, block in self.disturbance_blocks(enabled_only=False).items():
            block.validate(f"disturbances.{name}", self.signal_dimension())
        self.check_ignored_settings()
        self.check_resources()
        self.check_trial_periods()

    def validate_own(self) -> None:
        """The simulation's own blocks' checks."""
        raise NotImplementedError

    # ---- options the other settings ignore are errors ---------------------------
    def gaussian_schedule(self) -> bool:
        """Whether the periods are drawn from N(periods.mean_s, periods.std_s)."""
        return not self.periods.listed_s and self.periods.schedule == "gaussian"

    def schedule_name(self) -> str:
        if self.periods.listed_s:
            return "listed periods (periods.listed_s)"
        return f"{self.periods.schedule!r} periods"

    def ignored_settings(self) -> list[tuple[str, str]]:
        """(field, the setting that ignores it) for every field given a value
        other than its default that the scenario's other settings ignore."""
        periods, knowledge = self.periods, self.period_knowledge
        online_fields = dataclasses.fields(OnlinePhaseSpec)
        rules = [
            (("periods.warp_size", "periods.warp_harmonics"), periods.variation != "warp",
             f"periods.variation is {periods.variation!r}, not 'warp'"),
            (("ilc.phase_harmonics",), self.ilc.method != "phase",
             f"ilc.method is {self.ilc.method!r}, not 'phase'"),
            (("ilc.pace_ridge",), self.ilc.pace_basis == "none",
             "ilc.pace_basis is 'none'"),
            (tuple(f"model_law.{f.name}" for f in dataclasses.fields(ModelLawSpec)),
             self.ilc.law not in MODEL_BASED_LAWS,
             f"ilc.law is {self.ilc.law!r}, not a model-based law"),
            (("model_law.input_change_weight",), self.ilc.law != "norm-optimal",
             f"ilc.law is {self.ilc.law!r}, not 'norm-optimal'"),
            (("model_law.gradient_step",), self.ilc.law != "gradient",
             f"ilc.law is {self.ilc.law!r}, not 'gradient'"),
            (("model_law.inverse_filter_cutoff_hz",), self.ilc.law != "inverse",
             f"ilc.law is {self.ilc.law!r}, not 'inverse'"),
            (("period_knowledge.predictor",), not self.knowledge().uses_predictor,
             f"period_knowledge.kind is {knowledge.kind!r} (T_i is known)"),
            (tuple(f"period_knowledge.online.{f.name}" for f in online_fields),
             not self.knowledge().online,
             f"period_knowledge.kind is {knowledge.kind!r}, not 'online'"),
            (("periods.mean_s", "periods.std_s"), not self.gaussian_schedule(),
             f"the {self.schedule_name()} are not drawn at random"),
            (("periods.schedule",), bool(periods.listed_s),
             "the scenario lists its periods (periods.listed_s)"),
            (("seed",), not self.uses_seed(), "nothing is random (the "
             f"{self.schedule_name()}, no warp, no sensor noise)"),
        ]  # fmt: skip
        rules += self.own_ignored_rules()
        for name, block in self.disturbance_blocks(enabled_only=False).items():
            rules.append((
                tuple(f"disturbances.{name}.{f.name}" for f in dataclasses.fields(block)
                      if f.name != "enabled"),
                not block.enabled, f"disturbances.{name}.enabled is false",
            ))  # fmt: skip
        return [
            (name, why)
            for names, ignored, why in rules
            if ignored
            for name in names
            if self._differs_from_default(name)
        ]

    def own_ignored_rules(self) -> list[tuple[tuple[str, ...], bool, str]]:
        """The simulation's own (fields, ignored?, why) rules (see ignored_settings)."""
        return []

    def fixed_step_s(self, period_s: float) -> float | None:
        """The fixed step of a trial played at ``period_s``, when the scenario
        steps at the playback's knots (Simulation I's ``step_at_knots``);
        None: the simulator block's own steps."""
        return None

    def _differs_from_default(self, dotted: str) -> bool:
        default, value = type(self)(), self
        for part in dotted.split("."):
            default, value = getattr(default, part), getattr(value, part)
        return value != default

    def check_ignored_settings(self) -> None:
        """Refuse a field the scenario would silently ignore (one line: which, why)."""
        ignored = self.ignored_settings()
        if ignored:
            name, why = ignored[0]
            raise ScenarioError(
                f"{name} would be ignored: {why}; remove it or change that setting"
            )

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
                f"{MIN_PERIOD_S:g} s; lower periods.std_s or raise the periods"
            )

    def listed_periods(self) -> np.ndarray | None:
        """``periods.listed_s`` for the run's iterations, or None when it is empty."""
        listed = self.periods.listed_s
        if not listed:
            return None
        if len(listed) < self.iterations:
            raise ScenarioError(
                f"periods.listed_s lists {len(listed)} periods for "
                f"{self.iterations} iterations"
            )
        return np.asarray(listed[: self.iterations], dtype=float)

    def trial_periods(self) -> np.ndarray:
        """T_1 .. T_iterations: the listed periods, or the schedule's."""
        listed = self.listed_periods()
        if listed is not None:
            return listed
        check_choice("periods.schedule", self.periods.schedule, SCHEDULE_NAMES)
        return PERIOD_SCHEDULES[self.periods.schedule](self)

    # ---- what a run costs, estimated before it allocates anything --------------
    def longest_period_s(self) -> float:
        """An upper bound of the run's longest trial (s)."""
        periods = self.periods
        if periods.listed_s:
            return float(max(periods.listed_s[: self.iterations]))
        if periods.schedule == "gaussian":
            return periods.mean_s + 6.0 * periods.std_s  # Gaussian, 6 sigma
        return max(float(np.max(table1_periods(20, periods.desired_period_s))), 0.0)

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
            events["period_knowledge.online.update_period_s"] = (
                self.period_knowledge.online.update_period_s
            )
        counts = {name: longest / period for name, period in events.items() if period}
        if counts and steps + sum(counts.values()) > MAX_STEPS_PER_TRIAL:
            name = max(counts, key=counts.get)
            raise ScenarioError(
                f"{name} {events[name]:g} s makes a trial of {longest:.4g} s take "
                f"~{steps + sum(counts.values()):.3g} steps (an event each); at "
                f"most {MAX_STEPS_PER_TRIAL:,} are allowed: raise {name}"
            )

    def disturbance_blocks(self, enabled_only: bool = True) -> dict[str, Disturbance]:
        """The scenario's disturbance blocks by name (experiments.disturbances)."""
        blocks = getattr(self, "disturbances", None)
        if blocks is None:  # Simulation I: nothing is measured
            return {}
        return {
            f.name: getattr(blocks, f.name)
            for f in dataclasses.fields(blocks)
            if getattr(blocks, f.name).enabled or not enabled_only
        }

    def uses_seed(self) -> bool:
        """Whether the seed draws anything (Gaussian periods, warps, sensor noise)."""
        if self.periods.variation == "warp" and self.periods.warp_size > 0:
            return True
        if any(block.draws_from_seed() for block in self.disturbance_blocks().values()):
            return True
        return self.gaussian_schedule()

    def grid(self) -> LearningGrid:
        return LearningGrid.from_step(
            self.periods.desired_period_s, self.ilc.grid_step_s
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

    def own_ignored_rules(self) -> list[tuple[tuple[str, ...], bool, str]]:
        return [
            (
                (
                    "simulator.use_error_control",
                    "simulator.accuracy",
                    "simulator.max_step_size",
                ),
                self.step_at_knots,
                "step_at_knots is true (fixed steps at the playback's knots)",
            ),
            (  # a known warp's knots are not evenly spaced in time
                ("step_at_knots",),
                self.knowledge().knows_phase
                and self.periods.variation == "warp"
                and self.periods.warp_size > 0,
                "period_knowledge.kind is 'oracle-phase' under a warp (the "
                "playback's knots are not evenly spaced in time)",
            ),
        ]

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

    def law_config(self, model: LearningModel | None = None) -> LawConfig:
        return dataclasses.replace(
            super().law_config(model),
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
    """Set field ``name`` (dotted, or a flat name of FLAT_NAMES) to a copy of ``value``."""
    parts = field_path(scenario.SIMULATION, name).split(".")
    target = scenario
    for depth, part in enumerate(parts):
        # a name that is no field is refused, not set as a new attribute (nor
        # over a method)
        if dataclasses.is_dataclass(target):
            names = {f.name for f in dataclasses.fields(target)}
        else:  # Drake's SimulatorConfig
            names = {f.name for f in getattr(target, "__fields__", ())}
        if part not in names:
            raise ScenarioError(
                f"unknown scenario field {name!r} ({'.'.join(parts[: depth + 1])} "
                "does not exist)"
            )
        if depth < len(parts) - 1:
            target = getattr(target, part)
    setattr(target, parts[-1], copy.deepcopy(value))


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
    moved = migrate_flat_layout(simulation, root, label)
    if moved:
        text = yaml.serialize(root)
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
    "with_fields",
]
