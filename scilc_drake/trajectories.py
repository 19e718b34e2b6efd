"""Planar task trajectories with closed-form derivatives (no Drake import)."""

import math
from dataclasses import dataclass, field

import numpy as np


@dataclass
class EllipseTrajectory:
    """X(t) = centre + [a cos(w t), b sin(w t)] (m), the paper's circles.

    Args:
        center_m: the centre (x, y).
        semi_axes_m: (a, b); a circle when equal.
        angular_rate: w (rad/s); the paper's 0.2 pi is one turn in Td = 10 s.
    """

    center_m: list[float] = field(default_factory=lambda: [0.4, 0.0])
    semi_axes_m: list[float] = field(default_factory=lambda: [0.2, 0.2])
    angular_rate: float = 0.2 * np.pi

    def _phase(self, time_s):
        return self.angular_rate * np.asarray(time_s, dtype=float)

    def position(self, time_s) -> np.ndarray:
        """(2,) for a scalar time, (n, 2) for n times."""
        a, b = self.semi_axes_m
        if np.ndim(time_s) == 0:  # one time (a closed-form model's RHS): no stacking
            phase = self.angular_rate * float(time_s)
            return np.array(
                [
                    self.center_m[0] + a * np.cos(phase),
                    self.center_m[1] + b * np.sin(phase),
                ]
            )
        phase = self._phase(time_s)
        return np.stack(
            [
                self.center_m[0] + a * np.cos(phase),
                self.center_m[1] + b * np.sin(phase),
            ],
            axis=-1,
        )

    def velocity(self, time_s) -> np.ndarray:
        a, b = self.semi_axes_m
        w = self.angular_rate
        if np.ndim(time_s) == 0:
            phase = w * float(time_s)
            return np.array([-a * w * np.sin(phase), b * w * np.cos(phase)])
        phase = self._phase(time_s)
        return np.stack([-a * w * np.sin(phase), b * w * np.cos(phase)], axis=-1)

    def position_and_velocity(
        self, time_s: float, rate: float = 1.0
    ) -> tuple[float, float, float, float]:
        """(x, y, dx/dt, dy/dt) at one time, as floats (the per-step path).

        The derivatives are multiplied by ``rate``, d(time_s)/dt, when the path is
        played at another pace.
        """
        a, b = self.semi_axes_m
        w = self.angular_rate
        phase = w * time_s
        cos, sin = math.cos(phase), math.sin(phase)
        return (
            self.center_m[0] + a * cos,
            self.center_m[1] + b * sin,
            -rate * a * w * sin,
            rate * b * w * cos,
        )

    def acceleration(self, time_s) -> np.ndarray:
        phase, w = self._phase(time_s), self.angular_rate
        a, b = self.semi_axes_m
        return np.stack([-a * w**2 * np.cos(phase), -b * w**2 * np.sin(phase)], axis=-1)

    def validate(self, label: str) -> None:
        if len(self.center_m) != 2 or len(self.semi_axes_m) != 2:
            raise ValueError(f"{label}: center_m and semi_axes_m need two entries each")
        if not np.all(
            np.isfinite([*self.center_m, *self.semi_axes_m, self.angular_rate])
        ):
            raise ValueError(f"{label}: every entry must be finite")


# Simulation II of the paper.
def human_desired() -> EllipseTrajectory:
    """X_h = X_d = [0.2 cos(0.2 pi t) + 0.4, 0.2 sin(0.2 pi t)] m."""
    return EllipseTrajectory([0.4, 0.0], [0.2, 0.2], 0.2 * np.pi)


def first_reference() -> EllipseTrajectory:
    """X_r(1) = [0.1 cos(0.2 pi t) + 0.5, 0.12 sin(0.2 pi t)] m."""
    return EllipseTrajectory([0.5, 0.0], [0.1, 0.12], 0.2 * np.pi)


HUMAN_DESIRED = human_desired()
