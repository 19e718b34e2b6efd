"""``scilc sweep SPEC.yaml``: grids of scenarios x seeds on Dask, with statistics.

The spec (:mod:`scilc_drake.studies.spec`) names a simulation, an optional
base scenario, fields fixed for every cell (``set``) and axes crossed into
cells (each cell is one run)::

    simulation: sim1                      # or sim2
    scenario: scenarios/paper_sim1.yaml   # optional; the defaults otherwise
    set: {iterations: 30}                 # optional
    axes:
      method: [stretch, zero-fill]
      variation: [speed, truncation]
      seed: {range: [0, 100]}             # 0, 1, ..., 99 ({linspace: [a, b, n]} too)

The cells run as every study runs (:func:`scilc_drake.studies.study.run_study`):
each finished cell is written to ``DIR/cells/KEY.json`` at once (atomically),
KEY the hash of the simulation, the base scenario and the cell's values, so
running the same command again runs only the cells not yet done (a killed
sweep, a grown axis). The tables ``iterations.parquet|csv`` (one row per run x
iteration) and ``runs.parquet|csv`` (one row per run), ``report.md`` and the
figures are written from the finished cells as they arrive (at most every few
seconds) and at the end.

"Converged" is *staying* at or below 5 % of iteration 1 from some iteration
on (``stays_below_5pct_from``), through at least the last 10 iterations, not
touching it once (``iterations_to_5pct``): a lucky dip is not convergence
(:mod:`scilc_drake.core.metrics`).
"""

from scilc_drake.experiments.scenario_fields import set_field
from scilc_drake.studies.loading import load_spec
from scilc_drake.studies.spec import SweepError
from scilc_drake.studies.study import run_sweep

__all__ = ["SweepError", "load_spec", "run_sweep", "set_field"]
