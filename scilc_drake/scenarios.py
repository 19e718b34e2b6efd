"""Scenarios: the dataclasses of sim1/sim2 as YAML, with validation.

    scenario = load_scenario("sim2", "scenarios/paper_sim2.yaml")
    print(dump_scenario(scenario))   # loads back unchanged

Loading uses ``pydrake.common.yaml.yaml_load_typed``, as Drake's own examples
do: an unknown key, a wrong type or YAML that does not parse is an error.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed

from scilc_drake.ilc import Variation, convergence_bound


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


def check_common(scenario, methods: tuple[str, ...]) -> None:
    """Checks shared by both simulations; raises ValueError naming the field."""
    if scenario.method not in methods:
        raise ValueError(
            f"unknown method {scenario.method!r}; choose one of {', '.join(methods)}"
        )
    Variation.parse(scenario.variation)
    if not isinstance(scenario.iterations, int) or scenario.iterations < 1:
        raise ValueError(
            f"iterations must be an integer >= 1, got {scenario.iterations}"
        )
    if not isinstance(scenario.seed, int) or isinstance(scenario.seed, bool):
        raise ValueError(f"seed must be an integer, got {scenario.seed!r}")
    for name in ("desired_period_s", "period_mean_s", "grid_step_s", "max_step_s",
                 "integrator_accuracy", "max_samples_per_second", "divergence_max_error"):  # fmt: skip
        value = getattr(scenario, name)
        if not np.isfinite(value) or value <= 0:
            raise ValueError(f"{name} must be positive, got {value}")
    if not np.isfinite(scenario.period_std_s) or scenario.period_std_s < 0:
        raise ValueError(f"period_std_s must be >= 0, got {scenario.period_std_s}")
    if not np.isfinite(scenario.sample_period_s) or scenario.sample_period_s < 0:
        raise ValueError(
            f"sample_period_s must be >= 0, got {scenario.sample_period_s}"
        )
    if any(not np.isfinite(p) or p <= 0 for p in scenario.periods_s):
        raise ValueError(
            f"every period in periods_s must be positive, got {scenario.periods_s}"
        )
    if scenario.grid_step_s >= scenario.desired_period_s / 2:
        raise ValueError("grid_step_s must be well below desired_period_s")
    if not isinstance(scenario.memory_m, int) or scenario.memory_m < 0:
        raise ValueError(f"memory_m must be an integer >= 0, got {scenario.memory_m}")
    rates = list(scenario.learning_rates)
    if len(rates) != scenario.memory_m + 1:
        raise ValueError(
            f"learning_rates (beta) must have m + 1 = {scenario.memory_m + 1} entries, "
            f"got {len(rates)}"
        )
    if any(not np.isfinite(b) or b < 0 for b in rates):
        raise ValueError(f"learning_rates (beta) must be finite and >= 0, got {rates}")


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
    "check_common",
    "check_positive_diagonal",
    "convergence_bound",
    "dump_scenario",
    "load_scenario",
    "parse_scenario",
    "scenario_class",
]
