"""Task coordinates: which world axes the task uses (no Drake import).

The paper's task is its X-Y plane, here Drake's world x-z plane (a vertical
plane: gravity loads the joints); a 3-D task uses the end effector's whole
position. A task space is named by its world axes, in order: ``"xz"`` (the
paper), ``"xy"``, ``"yz"`` or ``"xyz"``. Task vector k is world axis
``axes[k]``; the other world axes are not part of the task.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

TASK_SPACES = {
    "xz": slice(0, 3, 2),
    "xy": slice(0, 2),
    "yz": slice(1, 3),
    "xyz": slice(0, 3),
}


@dataclass(frozen=True)
class TaskSpace:
    """The task's world axes (see the module docstring).

    Args:
        axes: ``"xz"``, ``"xy"``, ``"yz"`` or ``"xyz"``.
    """

    axes: str = "xz"

    def __post_init__(self) -> None:
        if self.axes not in TASK_SPACES:
            raise ValueError(
                f"unknown task space {self.axes!r}; choose one of {', '.join(TASK_SPACES)}"
            )

    @property
    def rows(self) -> slice:
        """The rows of a world 3-vector (or of a 3 x k Jacobian) the task uses."""
        return TASK_SPACES[self.axes]

    @property
    def dimension(self) -> int:
        return len(self.axes)

    @property
    def world_indices(self) -> list[int]:
        return list(range(3))[self.rows]

    def to_world(self, task_vector: ArrayLike) -> np.ndarray:
        """A task vector (n,) or (k, n) -> world vectors (3,) or (k, 3), zero off the task."""
        task_vector = np.asarray(task_vector, dtype=float)
        world = np.zeros((*task_vector.shape[:-1], 3))
        world[..., self.rows] = task_vector
        return world
