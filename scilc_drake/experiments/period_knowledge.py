"""What the robot knows of T_i while a trial runs: one strategy object per kind.

A scenario names its kind (``period_knowledge.kind``: oracle, oracle-phase,
predicted, online);
:data:`PERIOD_KNOWLEDGE` builds the strategy, which owns what differs between
them:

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

A new kind is one class here and one :data:`PERIOD_KNOWLEDGE` line.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from pydrake.systems.framework import DiagramBuilder, OutputPort

from scilc_drake.core.ilc import LearningGrid
from scilc_drake.systems.phase_estimator import PhaseEstimator

PERIOD_PREDICTORS = ("last", "mean")


@dataclass(frozen=True)
class Oracle:
    """T_i is given before the trial (the paper)."""

    name: ClassVar[str] = "oracle"
    online: ClassVar[bool] = False  # the learner plays at an online phase estimate
    uses_predictor: ClassVar[bool] = False  # reads period_knowledge.predictor
    knows_phase: ClassVar[bool] = False  # told each trial's phase map before it

    def playback_periods(self, periods_s, desired_period_s: float) -> np.ndarray | None:
        """The period each trial is played at; None: at T_i itself."""
        return None

    def add_estimator(
        self, builder: DiagramBuilder, grid: LearningGrid, phase_signal: OutputPort
    ) -> PhaseEstimator | None:
        """The system that feeds the learner's ``phase`` input (None: no input)."""
        return None


@dataclass(frozen=True)
class OraclePhase(Oracle):
    """The trial's phase map s_i(t) is given before the trial (under the
    ``warp`` variation, the warp the simulated human will follow; under
    ``speed`` it is T_i, the same as oracle): the learner plays its s-grid
    signal at s_i(t), a pace basis at the map's own rate, and learns with the
    map. The best case of every phase method, as oracle is of T_i."""

    name: ClassVar[str] = "oracle-phase"
    knows_phase: ClassVar[bool] = True


@dataclass(frozen=True)
class Predicted(Oracle):
    """The robot plays each trial at a period predicted from the trials before
    ('last': T_{i-1}, 'mean': their mean; Td for the first). The trial ends
    when the human's motion ends, at T_i, and T_i is what it learns with."""

    name: ClassVar[str] = "predicted"
    uses_predictor: ClassVar[bool] = True
    predictor: str = "last"

    def __post_init__(self) -> None:
        if self.predictor not in PERIOD_PREDICTORS:
            raise ValueError(
                f"period_knowledge.predictor must be one of {', '.join(PERIOD_PREDICTORS)}, "
                f"got {self.predictor!r}"
            )

    def playback_periods(self, periods_s, desired_period_s: float) -> np.ndarray:
        periods = np.asarray(periods_s, dtype=float)
        if self.predictor == "last":
            return np.concatenate([[desired_period_s], periods[:-1]])
        counts = np.arange(len(periods))
        return np.concatenate(
            [[desired_period_s], np.cumsum(periods)[:-1] / np.maximum(counts[1:], 1)]
        )


@dataclass(frozen=True)
class Online(Predicted):
    """The robot estimates the task's phase while the trial runs (a
    PhaseEstimator on the phase signal) and plays its reference at that phase,
    starting at the predicted rate."""

    name: ClassVar[str] = "online"
    online: ClassVar[bool] = True
    # the estimator's parameters (a scenario's period_knowledge.online: any dataclass
    # with PhaseEstimator's keyword arguments)
    estimator: object = None

    def add_estimator(self, builder, grid, phase_signal):
        parameters = dataclasses.asdict(self.estimator) if self.estimator else {}
        estimator = builder.AddNamedSystem(
            "phase_estimator",
            PhaseEstimator(grid, phase_signal.size(), **parameters),
        )
        builder.Connect(phase_signal, estimator.GetInputPort("measurement"))
        return estimator


# kind -> the strategy, from a scenario's period_knowledge block (its
# predictor, its online estimator's parameters)
PERIOD_KNOWLEDGE: dict[str, Callable[[object], Oracle]] = {
    "oracle": lambda block: Oracle(),
    "oracle-phase": lambda block: OraclePhase(),
    "predicted": lambda block: Predicted(block.predictor),
    "online": lambda block: Online(block.predictor, block.online),
}
