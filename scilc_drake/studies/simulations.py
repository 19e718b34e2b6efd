"""The simulations a study runs, by name: one registry instead of an
``if sim1 ... else sim2`` at every caller.

Each entry names the module and function that run a scenario of that
simulation, ``run(scenario, progress=None) -> (summary, trajectories)``;
the module is imported when a run needs it (a worker imports Drake, the
client need not).
"""

from __future__ import annotations

import importlib

RUNNERS = {
    "sim1": ("scilc_drake.experiments.sim1", "run_sim1"),
    "sim2": ("scilc_drake.experiments.sim2", "run_sim2"),
}


def runner(simulation: str):
    """The function that runs a scenario of ``simulation``."""
    module, name = RUNNERS[simulation]
    return getattr(importlib.import_module(module), name)


def run_scenario(simulation: str, scenario, progress=None) -> tuple[dict, dict]:
    """(summary, trajectories) of ``scenario``'s run, nothing written."""
    return runner(simulation)(scenario, progress=progress)
