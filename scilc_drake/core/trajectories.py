"""Task-space paths with closed-form derivatives, in 2-D or 3-D (no Drake import).

A path is X(t) in task coordinates (the task space's n axes, see
:mod:`scilc_drake.core.task_space`), played in task time. Every path class has the
same methods, so the human, the learner's first reference and the plots take
any of them:

- ``position(t)``, ``velocity(t)``, ``acceleration(t)``: vectorised, (n,) for a
  scalar time and (k, n) for k times;
- ``position_and_velocity(t, rate)``: one time, as 2n plain floats (the
  per-step path of a simulation: positions, then velocities times ``rate``);
- ``dimension`` and ``validate(label, dimension)``.

A scenario picks one with a YAML tag (``!LissajousTrajectory {...}``); an
untagged mapping is an :class:`EllipseTrajectory` (the paper's circles).
"""

import math
import pathlib
import typing
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from scilc_drake.core.errors import InputError
from scilc_drake.core.files import read_user_file


def _plane_axes(
    first_axis: Sequence[float], second_axis: Sequence[float], dimension: int
) -> tuple[np.ndarray, np.ndarray]:
    """The two unit vectors spanning a path's plane; the task's first two axes when empty."""
    first = (
        np.eye(dimension)[0] if len(first_axis) == 0 else np.asarray(first_axis, float)
    )
    second = (
        np.eye(dimension)[1]
        if len(second_axis) == 0
        else np.asarray(second_axis, float)
    )
    return first, second


def _check_plane(
    label: str,
    center: Sequence[float],
    first_axis: Sequence[float],
    second_axis: Sequence[float],
    dimension: int | None,
) -> None:
    n = len(center)
    if n not in (2, 3):
        raise InputError(f"{label}: center_m needs 2 or 3 entries, got {n}")
    if dimension is not None and n != dimension:
        raise InputError(
            f"{label}: a {n}-D path for a {dimension}-D task (center_m has {n} entries)"
        )
    for name, axis in (("first_axis", first_axis), ("second_axis", second_axis)):
        if len(axis) not in (0, n):
            raise InputError(
                f"{label}: {name} needs {n} entries (or none), got {len(axis)}"
            )
        if len(axis) and not np.all(np.isfinite(axis)):
            raise InputError(f"{label}: {name} must be finite")
    first, second = _plane_axes(first_axis, second_axis, n)
    for name, unit in (("first_axis", first), ("second_axis", second)):
        if abs(np.linalg.norm(unit) - 1.0) > 1e-6:
            raise InputError(
                f"{label}: {name} must be a unit vector, got {unit.tolist()}"
            )
    if abs(float(first @ second)) > 1e-6:
        raise InputError(f"{label}: first_axis and second_axis must be orthogonal")


_UNIT_AXES = {2: ([1.0, 0.0], [0.0, 1.0]), 3: ([1.0, 0.0, 0.0], [0.0, 1.0, 0.0])}


def _in_plane(
    path: "EllipseTrajectory | LissajousTrajectory",
    first: float,
    second: float,
    first_rate: float,
    second_rate: float,
) -> tuple[float, ...]:
    """c + first u1 + second u2 and first_rate u1 + second_rate u2, as 2n floats.

    The per-step path of a simulation: plain floats, no NumPy call.
    """
    default_first, default_second = _UNIT_AXES[len(path.center_m)]
    u1 = path.first_axis or default_first
    u2 = path.second_axis or default_second
    return (
        *[
            c + first * x + second * y
            for c, x, y in zip(path.center_m, u1, u2, strict=True)
        ],
        *[first_rate * x + second_rate * y for x, y in zip(u1, u2, strict=True)],
    )


@dataclass
class EllipseTrajectory:
    """X(t) = c + a cos(w t) u1 + b sin(w t) u2 (m): the paper's circles, in any plane.

    Args:
        center_m: the centre c, 2 or 3 entries (the task's dimension).
        semi_axes_m: (a, b); a circle when equal.
        angular_rate: w (rad/s); the paper's 0.2 pi is one turn in Td = 10 s.
        first_axis, second_axis: the unit vectors u1, u2 (orthogonal) of the
            ellipse's plane, in task coordinates; empty means the task's first
            and second axes (the paper's X and Y).
    """

    center_m: list[float] = field(default_factory=lambda: [0.4, 0.0])
    semi_axes_m: list[float] = field(default_factory=lambda: [0.2, 0.2])
    angular_rate: float = 0.2 * np.pi
    first_axis: list[float] = field(default_factory=list)
    second_axis: list[float] = field(default_factory=list)

    @property
    def dimension(self) -> int:
        return len(self.center_m)

    def _planar_default(self) -> bool:
        return self.dimension == 2 and not self.first_axis and not self.second_axis

    def _combine(
        self, along_first: ArrayLike, along_second: ArrayLike, with_center: bool
    ) -> np.ndarray:
        """c + along_first u1 + along_second u2 (or without c), stacked per time."""
        u1, u2 = _plane_axes(self.first_axis, self.second_axis, self.dimension)
        center = np.asarray(self.center_m, float) if with_center else 0.0
        second = np.asarray(along_second, float)[..., None]
        first = np.asarray(along_first, float)[..., None]
        combined: np.ndarray = center + first * u1 + second * u2
        return combined

    def position(self, time_s: np.ndarray | float) -> np.ndarray:
        """(n,) for a scalar time, (k, n) for k times."""
        a, b = self.semi_axes_m
        if self._planar_default():
            if (
                np.ndim(time_s) == 0
            ):  # one time (a closed-form model's RHS): no stacking
                phase = self.angular_rate * float(time_s)
                return np.array(
                    [
                        self.center_m[0] + a * np.cos(phase),
                        self.center_m[1] + b * np.sin(phase),
                    ]
                )
            phase = self.angular_rate * np.asarray(time_s, dtype=float)
            return np.stack(
                [
                    self.center_m[0] + a * np.cos(phase),
                    self.center_m[1] + b * np.sin(phase),
                ],
                axis=-1,
            )
        phase = self.angular_rate * np.asarray(time_s, dtype=float)
        return self._combine(a * np.cos(phase), b * np.sin(phase), True)

    def velocity(self, time_s: np.ndarray | float) -> np.ndarray:
        a, b = self.semi_axes_m
        w = self.angular_rate
        if self._planar_default():
            if np.ndim(time_s) == 0:
                phase = w * float(time_s)
                return np.array([-a * w * np.sin(phase), b * w * np.cos(phase)])
            phase = w * np.asarray(time_s, dtype=float)
            return np.stack([-a * w * np.sin(phase), b * w * np.cos(phase)], axis=-1)
        phase = w * np.asarray(time_s, dtype=float)
        return self._combine(-a * w * np.sin(phase), b * w * np.cos(phase), False)

    def acceleration(self, time_s: ArrayLike) -> np.ndarray:
        a, b = self.semi_axes_m
        w = self.angular_rate
        phase = w * np.asarray(time_s, dtype=float)
        if self._planar_default():
            return np.stack(
                [-a * w**2 * np.cos(phase), -b * w**2 * np.sin(phase)], axis=-1
            )
        return self._combine(
            -a * w**2 * np.cos(phase), -b * w**2 * np.sin(phase), False
        )

    def float_evaluator(self) -> Callable[..., tuple[float, ...]]:
        """``position_and_velocity`` with the path's constants bound (per-step path).

        The same floats, a third of the time for a path in 3-D.
        """
        if self._planar_default() or self.dimension != 3:
            return self.position_and_velocity
        (c0, c1, c2) = map(float, self.center_m)
        (p0, p1, p2), (q0, q1, q2) = _plane_axes(self.first_axis, self.second_axis, 3)
        p0, p1, p2, q0, q1, q2 = map(float, (p0, p1, p2, q0, q1, q2))
        a, b = map(float, self.semi_axes_m)
        w = float(self.angular_rate)
        cos, sin = math.cos, math.sin

        def position_and_velocity(
            time_s: float, rate: float = 1.0
        ) -> tuple[float, ...]:
            phase = w * time_s
            A, B = a * cos(phase), b * sin(phase)
            dA, dB = -rate * a * w * sin(phase), rate * b * w * cos(phase)
            return (
                c0 + A * p0 + B * q0,
                c1 + A * p1 + B * q1,
                c2 + A * p2 + B * q2,
                dA * p0 + dB * q0,
                dA * p1 + dB * q1,
                dA * p2 + dB * q2,
            )

        return position_and_velocity

    def position_and_velocity(
        self, time_s: float, rate: float = 1.0
    ) -> tuple[float, ...]:
        """(x, y[, z], dx/dt, dy/dt[, dz/dt]) at one time, as floats.

        The derivatives are multiplied by ``rate``, d(time_s)/dt, when the path is
        played at another pace.
        """
        a, b = self.semi_axes_m
        w = self.angular_rate
        phase = w * time_s
        cos, sin = math.cos(phase), math.sin(phase)
        if self._planar_default():
            return (
                self.center_m[0] + a * cos,
                self.center_m[1] + b * sin,
                -rate * a * w * sin,
                rate * b * w * cos,
            )
        return _in_plane(
            self, a * cos, b * sin, -rate * a * w * sin, rate * b * w * cos
        )

    def validate(self, label: str, dimension: int | None = None) -> None:
        if len(self.semi_axes_m) != 2:
            raise InputError(f"{label}: semi_axes_m needs two entries")
        if not np.all(
            np.isfinite([*self.center_m, *self.semi_axes_m, self.angular_rate])
        ):
            raise InputError(f"{label}: every entry must be finite")
        _check_plane(label, self.center_m, self.first_axis, self.second_axis, dimension)


@dataclass
class LissajousTrajectory:
    """X(t) = c + A1 sin(w1 t + phi1) u1 + A2 sin(w2 t + phi2) u2 (m), in any plane.

    With w2 = 2 w1 and phi1 = phi2 = 0 it is a figure-eight through c (the
    default: one figure-eight in 10 s). Starts at c + A1 sin(phi1) u1 + A2 sin(phi2) u2.

    Args:
        center_m: c, 2 or 3 entries.
        amplitudes_m: (A1, A2).
        angular_rates: (w1, w2) in rad/s.
        phases_rad: (phi1, phi2).
        first_axis, second_axis: u1, u2 as for :class:`EllipseTrajectory`.
    """

    center_m: list[float] = field(default_factory=lambda: [0.0, 0.0])
    amplitudes_m: list[float] = field(default_factory=lambda: [0.1, 0.05])
    angular_rates: list[float] = field(
        default_factory=lambda: [0.2 * np.pi, 0.4 * np.pi]
    )
    phases_rad: list[float] = field(default_factory=lambda: [0.0, 0.0])
    first_axis: list[float] = field(default_factory=list)
    second_axis: list[float] = field(default_factory=list)

    @property
    def dimension(self) -> int:
        return len(self.center_m)

    def _combine(
        self, along_first: ArrayLike, along_second: ArrayLike, with_center: bool
    ) -> np.ndarray:
        u1, u2 = _plane_axes(self.first_axis, self.second_axis, self.dimension)
        center = np.asarray(self.center_m, float) if with_center else 0.0
        combined: np.ndarray = (
            center
            + np.asarray(along_first, float)[..., None] * u1
            + np.asarray(along_second, float)[..., None] * u2
        )
        return combined

    def _phases(self, time_s: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        times = np.asarray(time_s, dtype=float)
        (w1, w2), (p1, p2) = self.angular_rates, self.phases_rad
        return w1 * times + p1, w2 * times + p2

    def position(self, time_s: ArrayLike) -> np.ndarray:
        (A1, A2), (phase1, phase2) = self.amplitudes_m, self._phases(time_s)
        return self._combine(A1 * np.sin(phase1), A2 * np.sin(phase2), True)

    def velocity(self, time_s: ArrayLike) -> np.ndarray:
        (A1, A2), (w1, w2) = self.amplitudes_m, self.angular_rates
        phase1, phase2 = self._phases(time_s)
        return self._combine(A1 * w1 * np.cos(phase1), A2 * w2 * np.cos(phase2), False)

    def acceleration(self, time_s: ArrayLike) -> np.ndarray:
        (A1, A2), (w1, w2) = self.amplitudes_m, self.angular_rates
        phase1, phase2 = self._phases(time_s)
        return self._combine(
            -A1 * w1**2 * np.sin(phase1), -A2 * w2**2 * np.sin(phase2), False
        )

    def float_evaluator(self) -> Callable[..., tuple[float, ...]]:
        return self.position_and_velocity

    def position_and_velocity(
        self, time_s: float, rate: float = 1.0
    ) -> tuple[float, ...]:
        (A1, A2), (w1, w2) = self.amplitudes_m, self.angular_rates
        (p1, p2) = self.phases_rad
        phase1, phase2 = w1 * time_s + p1, w2 * time_s + p2
        return _in_plane(
            self,
            A1 * math.sin(phase1),
            A2 * math.sin(phase2),
            rate * A1 * w1 * math.cos(phase1),
            rate * A2 * w2 * math.cos(phase2),
        )

    def validate(self, label: str, dimension: int | None = None) -> None:
        for name in ("amplitudes_m", "angular_rates", "phases_rad"):
            if len(getattr(self, name)) != 2:
                raise InputError(f"{label}: {name} needs two entries")
        values = [
            *self.center_m,
            *self.amplitudes_m,
            *self.angular_rates,
            *self.phases_rad,
        ]
        if not np.all(np.isfinite(values)):
            raise InputError(f"{label}: every entry must be finite")
        _check_plane(label, self.center_m, self.first_axis, self.second_axis, dimension)


# What a scenario's path field may hold (YAML: untagged = the first, an ellipse).
TaskPath = typing.Union[EllipseTrajectory, LissajousTrajectory]  # noqa: UP007 (Drake's YAML reads typing.Union)


MAX_CSV_BYTES = 16_000_000  # a desired output's samples: ~400k rows of two columns


def desired_from_csv(path: "pathlib.Path | str") -> Callable[[np.ndarray], np.ndarray]:
    """y_d(task time) from a CSV of samples: a header row, ``time_s`` first, then
    one column per output; a cubic spline through them, the last value held
    after the last time (and the first before 0).

    The file must be a regular file of at most :data:`MAX_CSV_BYTES` (checked
    before it is read: a FIFO or ``/dev/zero`` is refused at once).

    Raises:
        InputError: one line naming the file and what is wrong with it.
    """
    from scipy.interpolate import CubicSpline

    path = pathlib.Path(path)
    text = read_user_file(path, "desired_output_csv", MAX_CSV_BYTES)
    rows = [line.split(",") for line in text.splitlines() if line.strip()]
    if len(rows) < 3:
        raise InputError(f"{path}: needs a header row and at least two samples")
    header = [name.strip() for name in rows[0]]
    if header[0] != "time_s" or len(header) < 2 or not all(header[1:]):
        raise InputError(
            f"{path}: the header must be time_s,NAME[,NAME...], got {','.join(header)}"
        )
    if any(len(row) != len(header) for row in rows[1:]):
        raise InputError(f"{path}: every row needs {len(header)} columns")
    try:
        values = np.array([[float(cell) for cell in row] for row in rows[1:]])
    except ValueError:
        raise InputError(f"{path}: every sample must be numbers") from None
    if not np.all(np.isfinite(values)):
        raise InputError(f"{path}: NaN or infinite values")
    times = values[:, 0]
    if times[0] != 0.0 or np.any(np.diff(times) <= 0):
        raise InputError(f"{path}: time_s must start at 0 and increase strictly")
    spline = CubicSpline(times, values[:, 1:], axis=0)

    def desired(task_time_s: ArrayLike) -> np.ndarray:
        clipped = np.clip(task_time_s, 0.0, times[-1])
        out: np.ndarray = spline(clipped)
        return out[..., 0] if out.shape[-1] == 1 else out

    # the samples' last time, on the function (read by the scenario's checks)
    desired.end_time_s = float(times[-1])  # type: ignore[attr-defined]
    return desired


# Simulation II of the paper.
def sim1_desired_output(task_time_s: np.ndarray | float) -> np.ndarray | float:
    """y_d(t) = sin(0.5 pi t) + sin(2 pi t / 7) (Simulation I)."""
    output: np.ndarray | float = np.sin(0.5 * np.pi * task_time_s) + np.sin(
        2 * np.pi * task_time_s / 7
    )
    return output


def human_desired() -> EllipseTrajectory:
    """X_h = X_d = [0.2 cos(0.2 pi t) + 0.4, 0.2 sin(0.2 pi t)] m."""
    return EllipseTrajectory([0.4, 0.0], [0.2, 0.2], 0.2 * np.pi)


def first_reference() -> EllipseTrajectory:
    """X_r(1) = [0.1 cos(0.2 pi t) + 0.5, 0.12 sin(0.2 pi t)] m."""
    return EllipseTrajectory([0.5, 0.0], [0.1, 0.12], 0.2 * np.pi)


HUMAN_DESIRED = human_desired()
