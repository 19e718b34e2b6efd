"""What the robot knows of T_i while a trial runs: one variant per kind.

A scenario's ``period_knowledge`` is one variant, a dataclass carrying only
its own fields, written as a tagged YAML value (``period_knowledge: !Online
{predictor: last, estimator: {alpha: 0.25}}``; the short form
``period_knowledge: online`` is the variant with its defaults). The variant
is the strategy: it owns what differs between the kinds:

- **playback**: the period each trial's signal is played at
  (:meth:`PeriodKnowledge.playback_periods`; None: T_i itself, known before
  the trial);
- **wiring**: whether the learner has a ``phase`` input, and the system that
  feeds it (:meth:`PeriodKnowledge.add_estimator`); whether the trial loop
  tells the learner each trial's phase map before it runs (``knows_phase``:
  oracle-phase, the phase the simulated human will follow);
- **what is learned**: the learner always learns with T_i (stretch) or the
  fitted phase map (method phase), known once the trial has ended; what an
  online robot *played* is the signal at its estimated phase, and that is what
  Phi averages (the learner's ``phase`` input).

A new kind is one class (here or in a file of its own) and one
:func:`register_period_knowledge` line (or the decorator).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
from pydrake.systems.framework import DiagramBuilder, OutputPort

from scilc_drake.core.ilc import LearningGrid, OnlinePhaseEstimator
from scilc_drake.core.typed import VariantRegistry, typed_fields
from scilc_drake.core.yaml_safety import shorten
from scilc_drake.experiments.checks import (
    MIN_TIME_STEP_S,
    ScenarioError,
    check_choice,
    check_time,
)
from scilc_drake.systems.phase_estimator import PhaseEstimator

PERIOD_PREDICTORS = ("last", "mean")


@typed_fields
@dataclass
class OnlinePhaseSpec:
    """The online phase estimate (period knowledge !Online; core.ilc.phase)."""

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

    def validate(self, grid_step_s: float, block: str) -> None:
        """The core estimator's checks, naming this block (on a grid of two
        steps: only the step matters to them, and a long task's grid could be
        too large to allocate before the resource checks have run)."""
        check_time(f"{block}.update_period_s", self.update_period_s, MIN_TIME_STEP_S)
        for name in ("window_s", "prior_std_s"):
            check_time(f"{block}.{name}", getattr(self, name), 0.0)
        grid = LearningGrid(2.0 * grid_step_s, 2)
        try:
            OnlinePhaseEstimator(
                grid, np.zeros(grid.num_points), **dataclasses.asdict(self)
            )
        except ValueError as error:  # the core's check is this field's verdict
            raise ScenarioError(f"{block}: {shorten(error)}") from None


class PeriodKnowledge:
    """What every kind shares (the defaults: T_i known, no phase input)."""

    name: ClassVar[str]
    online: ClassVar[bool] = False  # the learner plays at an online phase estimate
    knows_phase: ClassVar[bool] = False  # told each trial's phase map before it

    def validate(self, block: str, grid_step_s: float) -> None:
        """The kind's own fields' checks (ScenarioError naming ``block.FIELD``)."""

    def playback_periods(self, periods_s, desired_period_s: float) -> np.ndarray | None:
        """The period each trial is played at; None: at T_i itself."""
        return None

    def add_estimator(
        self, builder: DiagramBuilder, grid: LearningGrid, phase_signal: OutputPort
    ) -> PhaseEstimator | None:
        """The system that feeds the learner's ``phase`` input (None: no input)."""
        return None


@dataclass
class KnowledgeNotTagged(PeriodKnowledge):
    """A ``period_knowledge`` mapping without a tag: refused (give !Oracle {}, ...)."""

    name: ClassVar[str] = "untagged"


# kind name -> its variant (a scenario's period_knowledge holds one)
PERIOD_KNOWLEDGE = VariantRegistry("period knowledge", KnowledgeNotTagged)


def register_period_knowledge(variant: type) -> type:
    """Make ``variant`` a choice of every scenario's ``period_knowledge`` (by its
    ``name`` and its tag); a class decorator."""
    return PERIOD_KNOWLEDGE.register(variant)


@register_period_knowledge
@dataclass
class Oracle(PeriodKnowledge):
    """T_i is given before the trial (the paper)."""

    name: ClassVar[str] = "oracle"


@register_period_knowledge
@dataclass
class OraclePhase(PeriodKnowledge):
    """The trial's phase map s_i(t) is given before the trial (under the
    ``warp`` variation, the warp the simulated human will follow; under
    ``speed`` it is T_i, the same as oracle): the learner plays its s-grid
    signal at s_i(t), a pace basis at the map's own rate, and learns with the
    map. The best case of every phase method, as oracle is of T_i."""

    name: ClassVar[str] = "oracle-phase"
    knows_phase: ClassVar[bool] = True


def predicted_periods(predictor: str, periods_s, desired_period_s: float) -> np.ndarray:
    """The period each trial is played at when it is predicted from the trials
    before ('last': T_{i-1}, 'mean': their mean; Td for the first)."""
    periods = np.asarray(periods_s, dtype=float)
    if predictor == "last":
        return np.concatenate([[desired_period_s], periods[:-1]])
    counts = np.arange(len(periods))
    return np.concatenate(
        [[desired_period_s], np.cumsum(periods)[:-1] / np.maximum(counts[1:], 1)]
    )


@register_period_knowledge
@typed_fields
@dataclass
class Predicted(PeriodKnowledge):
    """The robot plays each trial at a period predicted from the trials before
    ('last': T_{i-1}, 'mean': their mean; Td for the first). The trial ends
    when the human's motion ends, at T_i, and T_i is what it learns with."""

    name: ClassVar[str] = "predicted"
    # the prediction: 'last' (T_{i-1}) or 'mean' (of the trials before); Td for
    # the first
    predictor: str = "last"

    def validate(self, block: str, grid_step_s: float) -> None:
        check_choice(f"{block}.predictor", self.predictor, PERIOD_PREDICTORS)

    def playback_periods(self, periods_s, desired_period_s: float) -> np.ndarray:
        return predicted_periods(self.predictor, periods_s, desired_period_s)


@register_period_knowledge
@typed_fields
@dataclass
class Online(PeriodKnowledge):
    """The robot estimates the task's phase while the trial runs (a
    PhaseEstimator on the phase signal) and plays its reference at that phase,
    starting at the predicted rate."""

    name: ClassVar[str] = "online"
    online: ClassVar[bool] = True
    # the prediction the estimate starts from: 'last' (T_{i-1}) or 'mean'
    predictor: str = "last"
    # the phase estimator
    estimator: OnlinePhaseSpec = field(default_factory=OnlinePhaseSpec)

    def validate(self, block: str, grid_step_s: float) -> None:
        check_choice(f"{block}.predictor", self.predictor, PERIOD_PREDICTORS)
        self.estimator.validate(grid_step_s, f"{block}.estimator")

    def playback_periods(self, periods_s, desired_period_s: float) -> np.ndarray:
        return predicted_periods(self.predictor, periods_s, desired_period_s)

    def add_estimator(self, builder, grid, phase_signal):
        estimator = builder.AddNamedSystem(
            "phase_estimator",
            PhaseEstimator(
                grid, phase_signal.size(), **dataclasses.asdict(self.estimator)
            ),
        )
        builder.Connect(phase_signal, estimator.GetInputPort("measurement"))
        return estimator


def knowledge_variant(choice, block: str = "period_knowledge") -> PeriodKnowledge:
    """The variant ``choice`` names (a kind's name: its defaults), or the
    variant itself; ScenarioError naming ``block`` otherwise."""
    try:
        return PERIOD_KNOWLEDGE.variant(choice, block)
    except ValueError as error:
        raise ScenarioError(str(error)) from None
