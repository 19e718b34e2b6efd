"""Scenarios: the dataclasses of sim1/sim2 as YAML, with validation.

    scenario = load_scenario("sim2", "scenarios/paper_sim2.yaml")
    print(dump_scenario(scenario))   # loads back unchanged

Loading uses ``pydrake.common.yaml.yaml_load_typed``, as Drake's own examples
do: an unknown key, a wrong type or YAML that does not parse is an error.
"""

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed

from scilc_drake.ilc import Variation, gaussian_periods


class ScenarioError(ValueError):
    """A scenario that cannot be loaded or is invalid (one line, for the user)."""


def scenario_class(simulation: str):
    if simulation == "sim1":
        from scilc_drake.sim1 import Sim1Settings

        return Sim1Settings
    if simulation == "sim2":
        from scilc_drake.sim2 import Sim2Settings

        return Sim2Settings
    raise ScenarioError(f"unknown simulation {simulation!r}; choose sim1 or sim2")


def load_scenario(simulation: str, path: Path | str | None = None):
    """The scenario of ``simulation`` from a YAML file (defaults when None)."""
    schema = scenario_class(simulation)
    if path is None:
        return schema()
    path = Path(path)
    if not path.is_file():
        raise ScenarioError(f"scenario file not found: {path}")
    try:
        text = path.read_text()
    except OSError as error:
        raise ScenarioError(f"cannot read scenario {path}: {error.strerror}") from None
    return parse_scenario(simulation, text, label=str(path))


def parse_scenario(simulation: str, text: str, label: str = "scenario"):
    schema = scenario_class(simulation)
    try:
        return yaml_load_typed(schema=schema, data=text, defaults=schema())
    except Exception as error:  # PyYAML, Drake's schema checks, type conversions
        message = " ".join(str(error).split())
        raise ScenarioError(f"{label}: {message}") from None


def dump_scenario(scenario) -> str:
    return yaml_dump_typed(scenario)


METHODS = ("stretch", "zero-fill")


@dataclass
class CommonScenario:
    """The fields and checks both simulations share (their scenarios extend it)."""

    # alignment: 'stretch' (the paper) or 'zero-fill' (Li, Xu & Huang)
    method: str = "stretch"
    # how an iteration varies: 'speed' (another pace) or 'truncation' (cut/long)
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

    def validate_common(self) -> None:
        """Checks shared by both simulations; raises ValueError naming the field."""
        if self.method not in METHODS:
            raise ValueError(
                f"unknown method {self.method!r}; choose one of {', '.join(METHODS)}"
            )
        Variation.parse(self.variation)
        if not isinstance(self.iterations, int) or self.iterations < 1:
            raise ValueError(
                f"iterations must be an integer >= 1, got {self.iterations}"
            )
        if not isinstance(self.seed, int) or isinstance(self.seed, bool):
            raise ValueError(f"seed must be an integer, got {self.seed!r}")
        for name in ("desired_period_s", "period_mean_s", "grid_step_s", "max_step_s",
                     "integrator_accuracy",
                     "divergence_max_error"):  # fmt: skip
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise ValueError(f"{name} must be positive, got {value}")
        if not np.isfinite(self.period_std_s) or self.period_std_s < 0:
            raise ValueError(f"period_std_s must be >= 0, got {self.period_std_s}")
        if not np.isfinite(self.sample_period_s) or self.sample_period_s < 0:
            raise ValueError(
                f"sample_period_s must be >= 0, got {self.sample_period_s}"
            )
        if any(not np.isfinite(p) or p <= 0 for p in self.periods_s):
            raise ValueError(
                f"every period in periods_s must be positive, got {self.periods_s}"
            )
        if self.grid_step_s >= self.desired_period_s / 2:
            raise ValueError("grid_step_s must be well below desired_period_s")
        if not isinstance(self.memory_m, int) or self.memory_m < 0:
            raise ValueError(f"memory_m must be an integer >= 0, got {self.memory_m}")
        rates = list(self.learning_rates)
        if len(rates) != self.memory_m + 1:
            raise ValueError(
                f"learning_rates (beta) must have m + 1 = {self.memory_m + 1} entries, "
                f"got {len(rates)}"
            )
        if any(not np.isfinite(b) or b < 0 for b in rates):
            raise ValueError(
                f"learning_rates (beta) must be finite and >= 0, got {rates}"
            )

    def listed_periods(self) -> np.ndarray | None:
        """``periods_s`` for the run's iterations, or None when the list is empty."""
        if not self.periods_s:
            return None
        if len(self.periods_s) < self.iterations:
            raise ValueError(
                f"periods_s lists {len(self.periods_s)} periods for "
                f"{self.iterations} iterations"
            )
        return np.asarray(self.periods_s[: self.iterations], dtype=float)

    def gaussian(self) -> np.ndarray:
        return gaussian_periods(
            self.iterations, self.period_mean_s, self.period_std_s, self.seed
        )

    def make_learner(self, ilc, initial_signal):
        """The IterativeLearner for ``ilc`` with this scenario's sampling."""
        from scilc_drake.systems.learner import IterativeLearner

        return IterativeLearner(
            ilc,
            initial_signal,
            sample_period_s=self.sample_period_s,
        )

    def add_loggers(self, builder, ports: dict) -> dict:
        """Loggers on ``ports`` (name -> output port) that record when the learner
        samples (every period, or every step) and on forced publish (t = T_i)."""
        from pydrake.systems.framework import TriggerType
        from pydrake.systems.primitives import LogVectorOutput

        sampling = (
            TriggerType.kPeriodic if self.sample_period_s > 0 else TriggerType.kPerStep
        )
        triggers = {sampling, TriggerType.kForced}
        return {
            name: LogVectorOutput(port, builder, triggers, self.sample_period_s)
            for name, port in ports.items()
        }

    def make_simulator(self, diagram):
        """A Simulator for ``diagram`` with this scenario's integrator."""
        from pydrake.systems.analysis import (
            ApplySimulatorConfig,
            Simulator,
            SimulatorConfig,
        )

        simulator = Simulator(diagram)
        ApplySimulatorConfig(
            SimulatorConfig(
                integration_scheme="runge_kutta3",
                accuracy=self.integrator_accuracy,
                max_step_size=self.max_step_s,
                use_error_control=True,
            ),
            simulator,
        )
        return simulator


def check_positive_diagonal(name: str, diagonal) -> None:
    """A diagonal gain matrix is positive definite iff every entry is positive."""
    values = list(diagonal)
    if len(values) != 2:
        raise ValueError(f"{name} needs two diagonal entries, got {len(values)}")
    if any(not np.isfinite(v) or v <= 0 for v in values):
        raise ValueError(
            f"{name} must be positive definite (entries > 0), got {values}"
        )


def bound_warning(scenario) -> str | None:
    """A warning when bound (24) is 1 or more (allowed: divergence can be studied)."""
    bound = scenario.bound()
    if bound >= 1.0:
        return f"bound (24) is {bound:.4g} >= 1: convergence is not guaranteed"
    return None


__all__ = [
    "ScenarioError",
    "bound_warning",
    "CommonScenario",
    "check_positive_diagonal",
    "dump_scenario",
    "load_scenario",
    "parse_scenario",
    "scenario_class",
]
