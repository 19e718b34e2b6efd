"""What every figure module of the studies shares: figures without pyplot
(:data:`plt`), the iterations' colours, the iterations a run holds, and saving
a PNG atomically."""

from __future__ import annotations

from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.cm import ScalarMappable
from matplotlib.figure import Figure

FIGURE_DPI = 110
ITERATION_COLORMAP = "viridis"  # dark = early iterations, yellow = late


class Figures:
    """Figures without pyplot: a ``matplotlib.figure.Figure`` saves itself as
    PNG (Agg) with no GUI, no global figure registry to close and none of
    pyplot's import (~0.6 s of a command's start)."""

    @staticmethod
    def subplots(nrows=1, ncols=1, *, figsize=None, constrained_layout=False, **kw):
        figure = Figure(
            figsize=figsize, layout="constrained" if constrained_layout else None
        )
        return figure, figure.subplots(nrows, ncols, **kw)

    @staticmethod
    def get_cmap(name: str):
        return matplotlib.colormaps[name]

    rcParams = matplotlib.rcParams


plt = Figures  # the few pyplot calls the figure modules make, on Figure objects


def trajectory_iterations(trajectories) -> list[int]:
    """The iterations a run's trajectories hold (their ``time_NNN`` keys), sorted."""
    return sorted(
        int(key.split("_")[-1]) for key in trajectories if key.startswith("time_")
    )


def shown_iterations(iterations: list[int], count: int = 8) -> list[int]:
    """About ``count`` iterations spread from the first to the last."""
    if len(iterations) <= count:
        return iterations
    picks = np.unique(np.round(np.linspace(0, len(iterations) - 1, count)).astype(int))
    return [iterations[k] for k in picks]


def iteration_colorbar(figure, axes, norm):
    """A colour bar of the iterations (the colour map every figure uses for them)."""
    mappable = ScalarMappable(norm=norm, cmap=ITERATION_COLORMAP)
    bar = figure.colorbar(mappable, ax=axes, fraction=0.03, pad=0.02)
    bar.set_label("iteration")
    return bar


def save_png(figure, path: Path) -> None:
    """Save ``figure`` as a PNG at ``path``, atomically (a reader never sees half)."""
    from scilc_drake.core.results import atomic_write

    atomic_write(
        path, lambda stream: figure.savefig(stream, format="png", dpi=FIGURE_DPI)
    )
