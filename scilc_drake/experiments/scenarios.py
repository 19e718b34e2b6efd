"""Scenarios: every parameter of a run as plain data, loaded from YAML, validated.

    scenario = load_scenario("sim2", "scenarios/paper_sim2.yaml")
    print(dump_scenario(scenario))   # loads back unchanged

Loading uses ``pydrake.common.yaml.yaml_load_typed``, as Drake's own examples
do: an unknown key, a wrong type or YAML that does not parse is an error.

A scenario is data: this module imports the NumPy core (to build the ILC a
scenario describes) and config entries (:class:`~scilc_drake.systems.robot.RobotSpec`,
the paths), never a diagram builder or a runner. The simulations
(:mod:`scilc_drake.experiments.sim1`, :mod:`scilc_drake.experiments.sim2`) import it, not the reverse.
The names a scenario may give (methods, laws, period schedules) are read from
one registry each: :data:`~scilc_drake.core.ilc.ALIGNMENTS`, :data:`SIM2_LAWS`,
:data:`SIM2_PERIOD_SCHEDULES`; the command line reads the same tables.
"""

import dataclasses
import importlib.resources
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

import numpy as np
import yaml
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed

from scilc_drake.core.errors import InputError
from scilc_drake.core.files import describe_path, physical_memory_bytes, read_user_file
from scilc_drake.core.ilc import (
    ALIGNMENTS,
    Law,
    LawConfig,
    LearningGrid,
    OnlinePhaseEstimator,
    PeriodVaryingILC,
    PhaseAlignment,
    TimeWarp,
    Variation,
    check_filter_cutoff,
    gaussian_periods,
    laws_for,
    make_alignment,
    make_law,
    table1_periods,
    warp_coefficients,
)
from scilc_drake.core.task_space import TASK_SPACES, TaskSpace
from scilc_drake.core.trajectories import (
    TaskPath,
    desired_from_csv,
    first_reference,
    human_desired,
)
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
from scilc_drake.systems.robot import RobotSpec

METHODS = tuple(ALIGNMENTS)
PERIOD_KNOWLEDGE = tuple(PERIOD_KNOWLEDGE_KINDS)  # the strategies' names


@dataclass
class OnlinePhaseSpec:
    """The online phase estimate (period knowledge 'online'; ilc.phase)."""

    # the estimate's update period (a sensor's rate) (s)
    update_period_s: float = OnlinePhaseEstimator.update_period_s
    # the alpha-beta tracker's position gain (beta = alpha^2 / (2 - alpha))
    alpha: float = OnlinePhaseEstimator.alpha
    # the nearest-point search's half-width around the predicted phase (s)
    window_s: float = OnlinePhaseEstimator.window_s
    # the measurement's noise, in units of the template's spread per axis
    measurement_std: float = OnlinePhaseEstimator.measurement_std
    # the prior's spread around the predicted phase (s)
    prior_std_s: float = OnlinePhaseEstimator.prior_std_s
    # the phase rate's bounds, as fractions of the nominal Td / T
    rate_min: float = OnlinePhaseEstimator.rate_min
    rate_max: float = OnlinePhaseEstimator.rate_max

    def validate(self, grid_step_s: float) -> None:
        """The core estimator's checks, naming this block (on a grid of two
        steps: only the step matters to them, and a long task's grid could be
        too large to allocate before the resource checks have run)."""
        grid = LearningGrid(2.0 * grid_step_s, 2)
        try:
            OnlinePhaseEstimator(
                grid, np.zeros(grid.num_points), **dataclasses.asdict(self)
            )
        except ValueError as error:  # the core's check is this field's verdict
            raise ScenarioError(f"online_phase: {shorten(error)}") from None


@dataclass
class CommonScenario:
    """The fields and checks both simulations share (their scenarios extend it)."""

    LEARNING_SIGNAL: ClassVar[str]  # 'error' or 'force': the laws it may use

    # alignment: 'stretch' (the paper), 'zero-fill' (Li, Xu & Huang) or
    # 'phase' (each trial by the phase it followed, estimated after it by DTW)
    method: str = "stretch"
    # how an iteration varies: 'speed' (another pace), 'truncation' (cut short
    # or run long) or 'warp' (the pace changes within the trial)
    variation: str = "speed"
    # number of trials
    iterations: int = 30
    # seeds the Gaussian periods
    seed: int = 0
    # Td (s), the desired task's period
    desired_period_s: float = 10.0
    # Gaussian periods: T_i ~ N(period_mean_s, period_std_s) (s)
    period_mean_s: float = 10.0
    period_std_s: float = 0.5
    # explicit periods (s); when not empty they replace the schedule
    periods_s: list[float] = field(default_factory=list)
    # m: the law averages and learns from the last m + 1 trials
    memory_m: int = 4
    # the learning s-grid's step (s)
    grid_step_s: float = 0.01
    # learner and loggers sampling period (s); 0 samples once per integrator step
    sample_period_s: float = 0.0
    # the error-controlled RK3 integrator
    integrator_accuracy: float = 1e-3
    max_step_s: float = 0.1
    # a run stops when max_error turns non-finite or exceeds this
    divergence_max_error: float = 10.0
    # variation 'warp': the size sum |b_k| of each trial's time warp (0: the
    # uniform pace of 'speed'; below 1) and its number of harmonics K
    warp_size: float = 0.0
    warp_harmonics: int = 3
    # noise: a zero-phase low-pass (Hz on the s-grid) of the learning signal
    # before the D-type derivative, and the Q-filter on every updated signal;
    # 0 is off (the paper)
    derivative_filter_cutoff_hz: float = 0.0
    q_filter_cutoff_hz: float = 0.0
    # what the robot knows of T_i while a trial runs: 'oracle' (T_i, given
    # before the trial: the paper) or 'predicted' (it plays at a period
    # predicted from the trials before: period_predictor 'last' or 'mean',
    # Td for the first; the trial ends when the human's motion ends, at T_i,
    # and T_i is what it learns with) or 'online' (it estimates the task's
    # phase while the trial runs and plays the reference at that phase,
    # starting at the predicted rate; see online_phase)
    period_knowledge: str = "oracle"
    period_predictor: str = "last"
    # method 'phase': the harmonics K of the warp fitted to each trial's DTW path
    phase_harmonics: int = 8
    # period knowledge 'online': the phase estimator
    online_phase: OnlinePhaseSpec = field(default_factory=OnlinePhaseSpec)

    @property
    def uses_phase_signal(self) -> bool:
        """Whether the learner needs a phase signal (method phase, or online)."""
        return self.method == "phase" or self.knowledge().online

    def knowledge(self) -> Oracle:
        """The period knowledge's strategy (experiments.period_knowledge)."""
        check_choice("period_knowledge", self.period_knowledge, PERIOD_KNOWLEDGE)
        check_choice("period_predictor", self.period_predictor, PERIOD_PREDICTORS)
        return PERIOD_KNOWLEDGE_KINDS[self.period_knowledge](self)

    def alignment(self):
        """The method's alignment (the phase method with phase_harmonics)."""
        check_choice("method", self.method, METHODS)
        if self.method == "phase":
            return PhaseAlignment(harmonics=self.phase_harmonics)
        return make_alignment(self.method)

    def law_config(self) -> LawConfig:
        """What the law is built from (a simulation adds its model matrices)."""
        return LawConfig(self.learning_rates, self.filter_cutoffs()[0])

    def make_law(self) -> Law:
        """The scenario's law, from the one registry (core.ilc.laws.LAWS)."""
        check_choice("law", self.law, laws_for(self.LEARNING_SIGNAL))
        try:
            return make_law(self.law, self.law_config(), self.LEARNING_SIGNAL)
        except ValueError as error:  # the core's verdict on this field
            raise ScenarioError(f"law: {shorten(error)}") from None

    def make_ilc(self) -> PeriodVaryingILC:
        """Grid + alignment + law + Q-filter: the ILC this scenario describes."""
        return PeriodVaryingILC(
            self.grid(), self.alignment(), self.make_law(), self.filter_cutoffs()[1]
        )

    def filter_cutoffs(self) -> tuple[float | None, float | None]:
        """(derivative filter, Q-filter) cutoffs for the core; None when off."""
        return (
            self.derivative_filter_cutoff_hz or None,
            self.q_filter_cutoff_hz or None,
        )

    def trial_warp(self, iteration: int, period_s: float) -> TimeWarp | None:
        """Iteration ``iteration``'s warp (variation 'warp'), from the seed; or None.

        None also for size 0: the 'speed' variation's own arithmetic, so its
        numbers are the same to the last bit.
        """
        if self.variation != "warp" or self.warp_size == 0.0:
            return None
        coefficients = warp_coefficients(
            self.warp_size, self.warp_harmonics, self.seed, iteration
        )
        return TimeWarp(self.desired_period_s, float(period_s), coefficients)

    def validate_common(self) -> None:
        """Checks shared by both simulations; raises ScenarioError naming the field."""
        check_choice("method", self.method, METHODS)
        try:
            Variation.parse(self.variation)
        except ValueError as error:  # the core's parse is this field's verdict
            raise ScenarioError(shorten(error)) from None
        check_choice("period_knowledge", self.period_knowledge, PERIOD_KNOWLEDGE)
        check_choice("period_predictor", self.period_predictor, PERIOD_PREDICTORS)
        if (
            not isinstance(self.phase_harmonics, int)
            or not 1 <= self.phase_harmonics <= 50
        ):
            raise ScenarioError(
                "phase_harmonics must be an integer in [1, 50], got "
                f"{self.phase_harmonics}"
            )
        # every time first: the checks below divide by them
        for name in ("desired_period_s", "period_mean_s"):
            check_time(name, getattr(self, name), MIN_PERIOD_S)
        check_time("grid_step_s", self.grid_step_s, MIN_TIME_STEP_S)
        check_time("max_step_s", self.max_step_s, MIN_TIME_STEP_S)
        check_time("sample_period_s", self.sample_period_s, MIN_TIME_STEP_S, True)
        check_time("period_std_s", self.period_std_s, 0.0)
        for period in self.periods_s:
            check_time("every period in periods_s", period, MIN_PERIOD_S)
        check_time(
            "online_phase.update_period_s",
            self.online_phase.update_period_s,
            MIN_TIME_STEP_S,
        )
        for name in ("window_s", "prior_std_s"):
            check_time(f"online_phase.{name}", getattr(self.online_phase, name), 0.0)
        if self.grid_step_s >= self.desired_period_s / 2:
            raise ScenarioError("grid_step_s must be well below desired_period_s")
        self.online_phase.validate(self.grid_step_s)
        for name in ("derivative_filter_cutoff_hz", "q_filter_cutoff_hz"):
            value = getattr(self, name)
            if value == 0:  # off
                continue
            try:
                check_filter_cutoff(value, self.grid_step_s)
            except ValueError as error:
                raise ScenarioError(f"{name}: {error}, or 0 (off)") from None
        if not np.isfinite(self.warp_size) or not 0.0 <= self.warp_size < 1.0:
            raise ScenarioError(f"warp_size must be in [0, 1), got {self.warp_size}")
        if (
            not isinstance(self.warp_harmonics, int)
            or not 1 <= self.warp_harmonics <= 20
        ):
            raise ScenarioError(
                f"warp_harmonics must be an integer in [1, 20], got {self.warp_harmonics}"
            )
        if not isinstance(self.iterations, int) or self.iterations < 1:
            raise ScenarioError(
                f"iterations must be an integer >= 1, got {self.iterations}"
            )
        if (
            not isinstance(self.seed, int)
            or isinstance(self.seed, bool)
            or not 0 <= self.seed < SEED_LIMIT
        ):
            raise ScenarioError(
                f"seed must be an integer in [0, 2**32), got {shorten(repr(self.seed))}"
            )
        low, high = INTEGRATOR_ACCURACY_RANGE
        if not np.isfinite(self.integrator_accuracy) or not (
            low <= self.integrator_accuracy <= high
        ):
            raise ScenarioError(
                f"integrator_accuracy must be in [{low:g}, {high:g}], got "
                f"{self.integrator_accuracy}"
            )
        if not np.isfinite(self.divergence_max_error) or self.divergence_max_error <= 0:
            raise ScenarioError(
                f"divergence_max_error must be positive, got {self.divergence_max_error}"
            )
        if self.sample_period_s > self.desired_period_s / MIN_SAMPLES_PER_TRIAL:
            raise ScenarioError(
                f"sample_period_s {self.sample_period_s} s gives fewer than "
                f"{MIN_SAMPLES_PER_TRIAL} samples in a trial of Td = "
                f"{self.desired_period_s} s: the learning signal would not be seen"
            )
        if not isinstance(self.memory_m, int) or self.memory_m < 0:
            raise ScenarioError(
                f"memory_m must be an integer >= 0, got {self.memory_m}"
            )
        rates = list(self.learning_rates)
        if len(rates) != self.memory_m + 1:
            raise ScenarioError(
                f"learning_rates (beta) must have m + 1 = {self.memory_m + 1} entries, "
                f"got {len(rates)}"
            )
        if any(not np.isfinite(b) or b < 0 for b in rates):
            raise ScenarioError(
                f"learning_rates (beta) must be finite and >= 0, got {shorten(str(rates))}"
            )

    # ---- options the other settings ignore are errors ---------------------------
    def gaussian_schedule(self) -> bool:
        """Whether the periods are drawn from N(period_mean_s, period_std_s)."""
        return not self.periods_s and getattr(self, "periods", "gaussian") == "gaussian"

    def schedule_name(self) -> str:
        if self.periods_s:
            return "listed periods (periods_s)"
        return f"periods: {getattr(self, 'periods', 'gaussian')}"

    def ignored_settings(self) -> list[tuple[str, str]]:
        """(field, the setting that ignores it) for every field given a value
        other than its default that the scenario's other settings ignore."""
        rules = [
            (("warp_size", "warp_harmonics"), self.variation != "warp",
             f"variation is {self.variation!r}, not 'warp'"),
            (("phase_harmonics",), self.method != "phase",
             f"method is {self.method!r}, not 'phase'"),
            (("period_predictor",), not self.knowledge().uses_predictor,
             "period_knowledge is 'oracle' (T_i is known)"),
            (tuple(f"online_phase.{f.name}" for f in dataclasses.fields(OnlinePhaseSpec)),
             not self.knowledge().online,
             f"period_knowledge is {self.period_knowledge!r}, not 'online'"),
            (("period_mean_s", "period_std_s"), not self.gaussian_schedule(),
             f"the {self.schedule_name()} are not drawn at random"),
            (("seed",), not self.uses_seed(), "nothing is random (the "
             f"{self.schedule_name()}, no warp, no sensor noise)"),
        ]  # fmt: skip
        return [
            (name, why)
            for names, ignored, why in rules
            if ignored
            for name in names
            if self._differs_from_default(name)
        ]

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
                f"{MIN_PERIOD_S:g} s; lower period_std_s or raise the periods"
            )

    def listed_periods(self) -> np.ndarray | None:
        """``periods_s`` for the run's iterations, or None when the list is empty."""
        if not self.periods_s:
            return None
        if len(self.periods_s) < self.iterations:
            raise ScenarioError(
                f"periods_s lists {len(self.periods_s)} periods for "
                f"{self.iterations} iterations"
            )
        return np.asarray(self.periods_s[: self.iterations], dtype=float)

    # ---- what a run costs, estimated before it allocates anything --------------
    def longest_period_s(self) -> float:
        """An upper bound of the run's longest trial (s)."""
        if self.periods_s:
            return float(max(self.periods_s[: self.iterations]))
        return self.period_mean_s + 6.0 * self.period_std_s  # Gaussian, 6 sigma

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
        steps = longest * max(1.0 / self.max_step_s, rate / RK3_STABILITY)
        if steps > MAX_STEPS_PER_TRIAL:
            raise ScenarioError(
                f"a trial of {longest:.4g} s needs ~{steps:.3g} integrator steps "
                f"(the loop's fastest rate {rate:.3g} 1/s allows steps of "
                f"{RK3_STABILITY / rate:.3g} s); at most {MAX_STEPS_PER_TRIAL:,} "
                "are allowed: lower the rate or shorten the trial"
            )
        samples = steps + (
            longest / self.sample_period_s if self.sample_period_s else 0
        )
        grid_points = self.desired_period_s / self.grid_step_s + 1
        dim = self.signal_dimension()
        depth = self.memory_m + 1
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
        events = {"sample_period_s": self.sample_period_s}
        if self.knowledge().online:
            events["online_phase.update_period_s"] = self.online_phase.update_period_s
        counts = {name: longest / period for name, period in events.items() if period}
        if counts and steps + sum(counts.values()) > MAX_STEPS_PER_TRIAL:
            name = max(counts, key=counts.get)
            raise ScenarioError(
                f"{name} {events[name]:g} s makes a trial of {longest:.4g} s take "
                f"~{steps + sum(counts.values()):.3g} steps (an event each); at "
                f"most {MAX_STEPS_PER_TRIAL:,} are allowed: raise {name}"
            )

    def disturbances(self, enabled_only: bool = True) -> dict[str, Disturbance]:
        """The scenario's disturbance blocks by field name (experiments.disturbances)."""
        blocks = {name: getattr(self, name, None) for name in DISTURBANCES}
        return {
            name: block
            for name, block in blocks.items()
            if block is not None and (block.enabled or not enabled_only)
        }

    def uses_seed(self) -> bool:
        """Whether the seed draws anything (Gaussian periods, warps, sensor noise)."""
        if self.variation == "warp" and self.warp_size > 0:
            return True
        if any(block.draws_from_seed() for block in self.disturbances().values()):
            return True
        return not self.periods_s and getattr(self, "periods", "gaussian") == "gaussian"

    def gaussian(self) -> np.ndarray:
        return gaussian_periods(
            self.iterations, self.period_mean_s, self.period_std_s, self.seed
        )

    def grid(self) -> LearningGrid:
        return LearningGrid.from_step(self.desired_period_s, self.grid_step_s)


# ---- Simulation I ----------------------------------------------------------------
@dataclass
class Sim1Settings(CommonScenario):
    """The Simulation I scenario: the paper's values, plus the choices it leaves open.

    The shared fields (method, variation, periods, grid, integrator, ...) are
    CommonScenario's. Loaded from YAML with ``yaml_load_typed``.
    """

    LEARNING_SIGNAL: ClassVar[str] = "error"  # what its laws learn from

    iterations: int = 60
    integrator_accuracy: float = 1e-5
    divergence_max_error: float = 1e3
    # learning law: 'd-type' (eq. 23, the paper)
    law: str = "d-type"
    # beta_0 .. beta_m
    learning_rates: list[float] = field(
        default_factory=lambda: [0.2, 0.18, 0.16, 0.14, 0.12]
    )
    # the plant dx/dt = a sin x + b cos x + B u, y = C x, eq. (15)
    sin_coefficient: float = 0.5
    cos_coefficient: float = 0.8
    input_gain: float = 12.0
    output_gain: float = 0.05
    # x(0)
    initial_state: float = 0.0
    # y_d as data: a CSV (header time_s,y; samples over [0, Td]); empty is the
    # paper's y_d(t) = sin(0.5 pi t) + sin(2 pi t / 7)
    desired_output_csv: str = ""

    def validate(self) -> None:
        """Raises ScenarioError (an InputError) in one line for the first bad field."""
        self.validate_common()
        check_choice("law", self.law, laws_for(self.LEARNING_SIGNAL))
        if self.desired_output_csv:
            desired = desired_from_csv(self.desired_output_csv)
            if desired.end_time_s < self.desired_period_s * (1 - 1e-9):
                raise ScenarioError(
                    f"{self.desired_output_csv}: its samples end at "
                    f"{desired.end_time_s} s, before Td = {self.desired_period_s} s"
                )
        for name in ("input_gain", "output_gain", "sin_coefficient", "cos_coefficient",
                     "initial_state"):  # fmt: skip
            if not np.isfinite(getattr(self, name)):
                raise ScenarioError(f"{name} must be finite")
        self.check_ignored_settings()
        self.check_resources()
        self.check_trial_periods()

    def trial_periods(self) -> np.ndarray:
        listed = self.listed_periods()
        return self.gaussian() if listed is None else listed

    def system_CB(self) -> float:
        """C B of the plant (15): 0.05 * 12 = 0.6 in the paper."""
        return self.output_gain * self.input_gain

    def bound(self) -> float:
        """Bound (24) of the chosen law with C B (the D-type law: eq. 24 itself)."""
        return self.make_law().bound(self.system_CB())


# ---- Simulation II ---------------------------------------------------------------
# Learning laws of Simulation II: the registry's laws that learn from the force
# (a new law is a class and one LAWS line in scilc_drake.core.ilc.laws).
SIM2_LAWS = laws_for("force")
RECOMMENDED_LAW = "impedance-inverse"
# Period schedules of Simulation II: name -> T_1 .. T_iterations.
SIM2_PERIOD_SCHEDULES: dict[str, Callable[["Sim2Settings"], np.ndarray]] = {
    "table1": lambda s: table1_periods(s.iterations, s.desired_period_s),
    "gaussian": lambda s: s.gaussian(),
}


def check_positive_diagonal(name: str, diagonal, size: int = 2) -> None:
    """A diagonal gain matrix is positive definite iff every entry is positive."""
    values = list(diagonal)
    if len(values) != size:
        raise ScenarioError(
            f"{name} needs {size} diagonal entries (one per task coordinate), "
            f"got {len(values)}"
        )
    if any(not np.isfinite(v) or v <= 0 for v in values):
        raise ScenarioError(
            f"{name} must be positive definite (entries > 0), got {values}"
        )


@dataclass
class Sim2Settings(CommonScenario):
    """The Simulation II scenario: the paper's values, plus the choices it leaves open.

    The shared fields (method, variation, periods, grid, integrator, ...) are
    CommonScenario's. Loaded from YAML with ``yaml_load_typed``. The defaults
    are the paper's 2-DOF arm in the x-z plane; ``robot`` and ``task_space``
    put any arm in a 2-D or 3-D task (``scenarios/panda_circle.yaml``).
    """

    LEARNING_SIGNAL: ClassVar[str] = "force"  # what its laws learn from

    # learning law: 'impedance-inverse' (the project's, recommended) or 'eq27'
    law: str = RECOMMENDED_LAW
    # period schedule: 'table1' (the paper) or 'gaussian'
    periods: str = "table1"
    # beta_0 .. beta_m
    learning_rates: list[float] = field(
        default_factory=lambda: [0.25, 0.2, 0.18, 0.16, 0.14]
    )
    # diagonals of K_h (N/m), K_p (N/m), K_v (N s/m), one entry per task coordinate
    human_stiffness: list[float] = field(default_factory=lambda: [0.12, 0.14])
    impedance_stiffness: list[float] = field(default_factory=lambda: [20.0, 30.0])
    impedance_damping: list[float] = field(default_factory=lambda: [6.8, 7.5])
    # Lambda (1/s): how fast the controller pulls the arm onto the model (7) at a
    # trial's start; it fades (time constant constraint_settle_s) to
    # holding_rate, which only has to hold z = 0 once it is reached
    constraint_rate: float = 100.0
    holding_rate: float = 10.0
    constraint_settle_s: float = 0.1
    # X_h (the human's desired path) and X_r(1), in task time and task
    # coordinates; untagged: an ellipse, or !LissajousTrajectory {...}
    human_path: TaskPath = field(default_factory=human_desired)
    first_reference: TaskPath = field(default_factory=first_reference)
    # A: every trial starts here, at rest (m, task coordinates)
    start_point_m: list[float] = field(default_factory=lambda: [0.6, 0.0])
    # joint angles (rad) that start the start point's inverse kinematics (they
    # pick the branch), one per task joint in the plant's order
    start_joint_guess: list[float] = field(default_factory=lambda: [1.4, -2.8])
    # the paper arm's URDF (empty: the bundled urdf/two_link_arm.urdf) and
    # end-effector frame; kept for the paper's scenario file, robot.* is the
    # general form (give one or the other)
    urdf_path: str = ""
    end_effector_frame: str = "end_effector"
    # the arm: model file, packages, base pose, end effector, task joints
    robot: RobotSpec = field(default_factory=RobotSpec)
    # task coordinates: world axes 'xz' (the paper's plane), 'xy', 'yz' or 'xyz'
    task_space: str = "xz"
    # redundant arms: the null-space posture term's stiffness (1/s^2) and damping
    # (1/s), pulling towards the start posture without disturbing the task
    posture_stiffness: float = 25.0
    posture_damping: float = 10.0
    # the run stops when the smallest singular value of J (m/rad) falls below this
    singular_value_min: float = 1e-3
    # Meshcat: the force arrow's length per newton (m/N)
    force_arrow_m_per_n: float = 10.0
    # the force sensor (off by default)
    force_sensor: ForceSensorSpec = field(default_factory=ForceSensorSpec)

    def robot_spec(self) -> RobotSpec:
        """``robot``, with the paper's ``urdf_path``/``end_effector_frame`` applied."""
        default = RobotSpec()
        spec = RobotSpec(**{**self.robot.__dict__})
        if self.urdf_path:
            if self.robot.model:
                raise ScenarioError("give urdf_path or robot.model, not both")
            spec.model = self.urdf_path
        if self.end_effector_frame != default.end_effector_frame:
            if self.robot.end_effector_frame != default.end_effector_frame:
                raise ScenarioError(
                    "give end_effector_frame or robot.end_effector_frame, not both"
                )
            spec.end_effector_frame = self.end_effector_frame
        return spec

    @property
    def task(self) -> TaskSpace:
        return TaskSpace(self.task_space)

    def validate(self) -> None:
        """Raises ScenarioError (an InputError) in one line for the first bad field."""
        self.validate_common()
        check_choice("law", self.law, laws_for(self.LEARNING_SIGNAL))
        check_choice("periods", self.periods, SIM2_PERIOD_SCHEDULES)
        check_choice("task_space", self.task_space, TASK_SPACES)
        n = self.task.dimension
        for name in ("human_stiffness", "impedance_stiffness", "impedance_damping"):
            check_positive_diagonal(name, getattr(self, name), n)
        check_rate("constraint_rate", self.constraint_rate)
        check_rate("holding_rate", self.holding_rate)
        check_time("constraint_settle_s", self.constraint_settle_s, MIN_TIME_STEP_S)
        if not 0 < self.holding_rate <= self.constraint_rate:
            raise ScenarioError(
                f"holding_rate must be in (0, constraint_rate], got {self.holding_rate}"
            )
        if not np.isfinite(self.force_arrow_m_per_n) or self.force_arrow_m_per_n <= 0:
            raise ScenarioError(
                f"force_arrow_m_per_n must be positive, got {self.force_arrow_m_per_n}"
            )
        for name in ("posture_stiffness", "posture_damping", "singular_value_min"):
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0:
                raise ScenarioError(f"{name} must be >= 0, got {value}")
        self.human_path.validate("human_path", n)
        self.first_reference.validate("first_reference", n)
        if len(self.start_point_m) != n:
            raise ScenarioError(
                f"start_point_m needs {n} entries for the {self.task_space} task, "
                f"got {len(self.start_point_m)}"
            )
        for name in ("start_point_m", "start_joint_guess"):
            if not np.all(np.isfinite(getattr(self, name))):
                raise ScenarioError(f"{name} must be finite")
        self.robot_spec().validate()
        for name, block in self.disturbances(enabled_only=False).items():
            block.validate(name, n)
        self.check_ignored_settings()
        self.check_resources()
        self.check_trial_periods()

    def ignored_settings(self) -> list[tuple[str, str]]:
        ignored = super().ignored_settings()
        if self.periods_s and self._differs_from_default("periods"):
            ignored.append(("periods", "the scenario lists its periods (periods_s)"))
        for name, block in self.disturbances(enabled_only=False).items():
            if not block.enabled:
                ignored += [
                    (f"{name}.{f.name}", f"{name}.enabled is false")
                    for f in dataclasses.fields(block)
                    if f.name != "enabled"
                    and self._differs_from_default(f"{name}.{f.name}")
                ]
        return ignored

    def longest_period_s(self) -> float:
        if self.periods_s or self.periods == "gaussian":
            return super().longest_period_s()
        return max(float(np.max(table1_periods(20, self.desired_period_s))), 0.0)

    def fastest_rate(self) -> float:
        """Lambda(0), the impedance model's (Kp + Kh) / Kv, and every enabled
        disturbance's rates (a sensor's filters and sampling)."""
        model = (
            np.asarray(self.impedance_stiffness) + np.asarray(self.human_stiffness)
        ) / np.asarray(self.impedance_damping)
        rates = [self.constraint_rate, float(model.max())]
        for block in self.disturbances().values():
            rates += block.rates()
        return float(max(rates))

    def signal_dimension(self) -> int:
        return len(self.task_space)

    def logged_columns(self) -> int:
        # time, X, X_r, X_h, F_h (n each), q (one per joint: ~the start guess)
        return 1 + 4 * len(self.task_space) + len(self.start_joint_guess)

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
        return SIM2_PERIOD_SCHEDULES[self.periods](self)

    def law_config(self) -> LawConfig:
        return dataclasses.replace(
            super().law_config(),
            human_stiffness=self.Kh,
            impedance_stiffness=self.Kp,
            impedance_damping=self.Kv,
        )

    def system_CB(self) -> np.ndarray:
        """C B of the learning system (14): B = K_h K_v^-1, C = I."""
        return self.Kh @ np.linalg.inv(self.Kv)

    def bound(self) -> float:
        """Bound (24) of the chosen law."""
        return self.make_law().bound(self.system_CB())


# ---- loading ---------------------------------------------------------------------
SIMULATIONS = {"sim1": Sim1Settings, "sim2": Sim2Settings}


def scenario_class(simulation: str):
    try:
        return SIMULATIONS[simulation]
    except KeyError:
        raise ScenarioError(
            f"unknown simulation {simulation!r}; choose one of {', '.join(SIMULATIONS)}"
        ) from None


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
    Relative paths inside it (robot model, package folders, ``urdf_path``)
    are relative to the file's folder, and made absolute here. The file must be
    a regular file of at most :data:`~scilc_drake.core.yaml_safety.MAX_CHARS` bytes.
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
        scenario.desired_output_csv = absolute(scenario.desired_output_csv)
    if isinstance(scenario, Sim2Settings):
        scenario.urdf_path = absolute(scenario.urdf_path)
        scenario.robot.model = absolute(scenario.robot.model)
        scenario.robot.packages = {
            name: absolute(value) for name, value in scenario.robot.packages.items()
        }


def parse_scenario(simulation: str, text: str, label: str = "scenario"):
    """The scenario of ``simulation`` from YAML ``text``; ScenarioError naming
    ``label`` when it does not load.

    The text passes :func:`~scilc_drake.core.yaml_safety.check_yaml` first (bounded
    size, no duplicate key, no alias bomb: Drake's loader keeps the last of two
    equal keys, and expanded a bomb into gigabytes); quoted errors are cut.
    """
    schema = scenario_class(simulation)
    try:
        check_yaml(text, label)
    except InputError as error:
        raise ScenarioError(str(error)) from None
    # composed only: Drake's tags (!LissajousTrajectory) need no constructor
    if not isinstance(yaml.compose(text, Loader=yaml.SafeLoader), yaml.MappingNode):
        raise ScenarioError(
            f"{label} is not a mapping of scenario fields (an empty file, a "
            "list, a single value); leave out --scenario for the defaults"
        )
    try:
        return yaml_load_typed(schema=schema, data=text, defaults=schema())
    except Exception as error:  # PyYAML, Drake's schema checks, type conversions
        raise ScenarioError(f"{label}: {shorten(error)}") from None


def dump_scenario(scenario) -> str:
    return yaml_dump_typed(scenario)


def field_comments(schema) -> dict[str, list[str]]:
    """The comment lines written above each field of a dataclass (and its bases)."""
    import inspect

    comments: dict[str, list[str]] = {}
    for cls in reversed(schema.__mro__):
        if not dataclasses.is_dataclass(cls):
            continue
        lines, _ = inspect.getsourcelines(cls)
        block: list[str] = []
        for line in lines[1:]:
            text = line.strip()
            if text.startswith("#"):
                block.append(text)
                continue
            name = text.split(":", 1)[0].strip()
            if block and name.isidentifier() and ":" in text:
                comments[name] = block
            block = []
    return comments


def dump_scenario_with_comments(scenario) -> str:
    """:func:`dump_scenario` with each field's comment (meaning, units) above it.

    Loads back to the same scenario (YAML ignores comments).
    """
    top = field_comments(type(scenario))
    nested = {
        name: field_comments(type(getattr(scenario, name)))
        for name in top
        if dataclasses.is_dataclass(getattr(scenario, name, None))
    }
    out, section = [], None
    for line in dump_scenario(scenario).splitlines():
        stripped = line.lstrip()
        indent = len(line) - len(stripped)
        key = stripped.split(":", 1)[0]
        if indent == 0:
            section = key
            out.extend(top.get(key, []))
        elif indent == 2 and section in nested:
            out.extend("  " + comment for comment in nested[section].get(key, []))
        out.append(line)
    return "\n".join(out) + "\n"


def bound_warning(scenario) -> str | None:
    """A warning when bound (24) is 1 or more (allowed: divergence can be studied)."""
    bound = scenario.bound()
    if bound >= 1.0:
        return f"bound (24) is {bound:.4g} >= 1: convergence is not guaranteed"
    return None


__all__ = [
    "METHODS",
    "RECOMMENDED_LAW",
    "SIM2_LAWS",
    "SIM2_PERIOD_SCHEDULES",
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
]
