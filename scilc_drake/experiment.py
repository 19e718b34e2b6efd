"""The trial loop shared by both simulations (DESIGN.md, "The trial loop").

One Simulator per experiment. Per iteration i: set the learner's period T_i,
set time 0, reset the physical state (never the learner's), clear the loggers,
``Initialize()``, ``AdvanceTo(T_i)``, log the end point, then fire the learner's
forced update. The learned state never leaves the learner's Context.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Context, Diagram
from pydrake.systems.primitives import VectorLogSink

from scilc_drake.systems.learner import IterativeLearner


@dataclass
class TrialLog:
    """What one trial recorded: logger name -> (times (n,), values (n, dim))."""

    iteration: int
    period_s: float
    signals: dict[str, tuple[np.ndarray, np.ndarray]]

    def times(self, name: str) -> np.ndarray:
        return self.signals[name][0]

    def values(self, name: str) -> np.ndarray:
        return self.signals[name][1]


def read_log(logger: VectorLogSink, context: Context) -> tuple[np.ndarray, np.ndarray]:
    """A logger's samples as (times, values (n, dim)), a repeated end time dropped."""
    log = logger.FindLog(context)
    times = np.array(log.sample_times())
    values = np.array(log.data()).T
    keep = np.concatenate([[True], np.diff(times) > 0])
    return times[keep], values[keep]


def run_trials(
    diagram: Diagram,
    simulator: Simulator,
    learner: IterativeLearner,
    loggers: dict[str, VectorLogSink],
    periods_s: Iterable[float],
    reset_physical_state: Callable[[Context], None],
    first_iteration: int = 1,
) -> Iterator[TrialLog]:
    """Run one trial per period; yields each trial's log after its learning update.

    Args:
        diagram: the experiment's diagram.
        simulator: its Simulator (the one and only).
        learner: the diagram's learner.
        loggers: the loggers to read after each trial, by name.
        periods_s: T_i for each trial to run.
        reset_physical_state: puts the plant (and any filter) at its start state
            in the root context; must not touch the learner.
        first_iteration: the number of the first trial yielded.
    """
    context = simulator.get_mutable_context()
    learner_context = learner.GetMyMutableContextFromRoot(context)
    for offset, period_s in enumerate(periods_s):
        period_s = float(period_s)
        learner.set_trial_period(learner_context, period_s)
        context.SetTime(0.0)
        reset_physical_state(context)
        for logger in loggers.values():
            logger.FindMutableLog(context).Clear()
        simulator.Initialize()
        simulator.AdvanceTo(period_s)
        diagram.ForcedPublish(context)  # loggers record t = T_i
        signals = {name: read_log(lg, context) for name, lg in loggers.items()}
        learner.ExecuteForcedEvents(learner_context, publish=False)  # eq. (23)/(27)
        yield TrialLog(first_iteration + offset, period_s, signals)
