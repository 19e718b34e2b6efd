"""Time mapping between a trial of length T_i and the fixed learning grid on [0, Td].

The learning grid is the domain in which iteration-to-iteration learning happens.
For the paper's method it is the s-domain of eq. (19), s = (Td / Ti) t, so every
trial, whatever its length, covers the whole grid: a short trial is stretched, a
long one compressed. For Li, Xu & Huang's zero-fill method the grid is plain time
t on [0, Td]: where a trial is short the grid is filled with zeros, and samples
of a long trial past Td are dropped.

Both are *alignments*, objects with the same three methods, so a learning law
and a Drake learner take either one without knowing which.

Everything here is pure NumPy (no Drake import).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from enum import StrEnum
from functools import cached_property
from typing import ClassVar, Protocol

import numpy as np
from numpy.typing import ArrayLike

from scilc_drake.core.ilc.warps import TimeWarp

# How a trial's time relates to the grid: its length T_i (s; the pace is
# uniform), or the phase map s_i(t) it followed (a TimeWarp, e.g. estimated
# from the trial's signals by the ``phase`` alignment).
TrialTiming = float | TimeWarp


def trial_length(timing: TrialTiming) -> float:
    """T_i of a trial timing."""
    return timing.period_s if isinstance(timing, TimeWarp) else timing


def nonuniform_warp(timing: TrialTiming) -> TimeWarp | None:
    """The timing's warp when it is not the uniform pace; None otherwise."""
    if isinstance(timing, TimeWarp) and any(timing.coefficients):
        return timing
    return None


@dataclass(frozen=True)
class LearningGrid:
    """The fixed, uniform grid on [0, Td] on which learned signals live.

    Args:
        desired_period_s: Td, the period of the desired task (s).
        num_intervals: the grid has ``num_intervals + 1`` points, step
            ``Td / num_intervals``.
    """

    desired_period_s: float
    num_intervals: int

    def __post_init__(self) -> None:
        if not np.isfinite(self.desired_period_s) or self.desired_period_s <= 0:
            raise ValueError(
                f"desired period Td must be positive, got {self.desired_period_s}"
            )
        if int(self.num_intervals) != self.num_intervals or self.num_intervals < 2:
            raise ValueError(
                f"num_intervals must be an integer >= 2, got {self.num_intervals}"
            )

    @classmethod
    def from_step(cls, desired_period_s: float, step_s: float) -> LearningGrid:
        """A grid whose step is ``step_s`` (rounded so Td is a whole number of steps)."""
        if step_s <= 0:
            raise ValueError(f"grid step must be positive, got {step_s}")
        return cls(desired_period_s, max(2, round(desired_period_s / step_s)))

    @property
    def num_points(self) -> int:
        return self.num_intervals + 1

    @property
    def step_s(self) -> float:
        return self.desired_period_s / self.num_intervals

    @cached_property
    def points(self) -> np.ndarray:
        """The grid coordinates (s or t), shape (num_points,); read-only."""
        points = np.linspace(0.0, self.desired_period_s, self.num_points)
        points.flags.writeable = False
        return points


def as_2d(values: ArrayLike) -> tuple[np.ndarray, bool]:
    """(a signal as samples x dim floats, whether it was 1-D): every law and
    alignment works on columns; the flag gives a 1-D signal back as it came.
    ValueError for more than two dimensions."""
    values = np.asarray(values, dtype=float)
    if values.ndim == 1:
        return values[:, None], True
    if values.ndim != 2:
        raise ValueError(
            f"signal must be 1-D or 2-D (samples x dim), got {values.shape}"
        )
    return values, False


def interp_columns(x_new: np.ndarray, x: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Interpolate each column of ``values`` (samples x dim) at ``x_new``.

    A cubic spline through the samples (not-a-knot; linear for fewer than four
    samples): trial samples need not be uniform (a learner may sample once per
    integrator step), and a cubic keeps the D-type derivative smooth where
    linear interpolation would put a kink at every sample. Affine and cubic
    signals are reproduced exactly. Outside the samples the end values hold.
    """
    x_new = np.clip(x_new, x[0], x[-1])
    if x.size < 4:
        return np.column_stack(
            [np.interp(x_new, x, values[:, k]) for k in range(values.shape[1])]
        )
    from scipy.interpolate import CubicSpline

    interpolated: np.ndarray = CubicSpline(x, values, axis=0, bc_type="not-a-knot")(
        x_new
    )
    return interpolated


def _check_period(period_s: TrialTiming) -> None:
    period_s = trial_length(period_s)
    if not np.isfinite(period_s) or period_s <= 0:
        raise ValueError(f"trial period must be positive, got {period_s}")


def check_trial(
    trial_time_s: np.ndarray, values: np.ndarray, period_s: TrialTiming
) -> None:
    """ValueError unless a trial is usable: a positive period, at least two
    samples, one value row per sample time, times strictly increasing."""
    _check_period(period_s)
    if trial_time_s.ndim != 1 or trial_time_s.size < 2:
        raise ValueError("a trial needs at least two samples")
    if trial_time_s.size != values.shape[0]:
        raise ValueError(
            f"{trial_time_s.size} sample times but {values.shape[0]} sample values"
        )
    if np.any(np.diff(trial_time_s) <= 0):
        raise ValueError("trial sample times must increase strictly")


class Alignment(Protocol):
    """How a trial of length T_i is put on the learning grid and played back."""

    @property
    def name(self) -> str: ...

    # the grid is the task's phase s (a signal can be played at an estimated
    # phase), not time t (zero-fill: it plays by time)
    grid_is_phase: ClassVar[bool]

    def to_grid(
        self,
        grid: LearningGrid,
        trial_time_s: np.ndarray,
        trial_values: np.ndarray,
        period_s: TrialTiming,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Samples of one trial -> (values on the grid, mask of grid points with data).

        ``period_s`` is the trial's timing: T_i, or the phase map it followed.
        """
        ...

    def from_grid(
        self,
        grid: LearningGrid,
        grid_values: np.ndarray,
        time_s: np.ndarray | float,
        period_s: TrialTiming,
    ) -> np.ndarray:
        """A grid signal -> its values at trial times ``time_s`` of a trial of length T_i.

        The grid signal is played through :func:`spline_coefficients`' spline.
        """
        ...

    def grid_coordinate(
        self, grid: LearningGrid, time_s: np.ndarray | float, period_s: TrialTiming
    ) -> np.ndarray | float:
        """The grid coordinate (s or t) that trial time ``time_s`` plays."""
        ...

    def grid_rate(
        self, grid: LearningGrid, period_s: TrialTiming
    ) -> np.ndarray | float:
        """d(grid coordinate)/dt during a trial of length T_i: a float, or for a
        non-uniform timing its value at each grid point, (N, 1)."""
        ...


class EstimatesTiming(Alignment, Protocol):
    """An alignment that maps a trial by the phase it followed (its
    ``needs_phase_signal`` is True): it estimates that phase map."""

    def trial_timing(
        self,
        grid: LearningGrid,
        template: np.ndarray | None,
        trial_time_s: ArrayLike,
        phase_signal: ArrayLike,
        period_s: TrialTiming,
    ) -> TimeWarp:
        """The phase map the trial followed, from its phase signal and the
        template (the phase signal as a function of the phase)."""
        ...


def _trial_columns(
    trial_time_s: np.ndarray, trial_values: np.ndarray, period_s: TrialTiming
) -> tuple[np.ndarray, np.ndarray, bool]:
    """A trial's sample times as floats and its values as columns (whether
    they were 1-D), checked (:func:`check_trial`)."""
    times = np.asarray(trial_time_s, dtype=float)
    values, was_1d = as_2d(trial_values)
    check_trial(times, values, period_s)
    return times, values, was_1d


class _PlaysOnGrid(ABC):
    """What the alignments share: a grid signal is played at the grid
    coordinate each trial time maps to (its spline, held outside [0, Td])."""

    @abstractmethod
    def grid_coordinate(
        self, grid: LearningGrid, time_s: np.ndarray | float, period_s: TrialTiming
    ) -> np.ndarray | float:
        """The grid coordinate (s or t) that trial time ``time_s`` plays."""

    def from_grid(
        self,
        grid: LearningGrid,
        grid_values: np.ndarray,
        time_s: np.ndarray | float,
        period_s: TrialTiming,
    ) -> np.ndarray:
        _check_period(period_s)
        return _from_grid_at(
            grid, grid_values, self.grid_coordinate(grid, time_s, period_s)
        )


@dataclass(frozen=True)
class StretchCompress(_PlaysOnGrid):
    """The paper's mapping, eq. (19): s = (Td / Ti) t.

    Trial i's sample at time t lands at s = Td t / Ti, so the trial always covers
    the whole grid. With Ti = Td this is the identity. Given a trial's phase
    map s_i(t) (a TimeWarp) instead of T_i, the sample at t lands at s_i(t).
    """

    name: str = "stretch"
    grid_is_phase: ClassVar[bool] = True

    def to_grid(
        self,
        grid: LearningGrid,
        trial_time_s: np.ndarray,
        trial_values: np.ndarray,
        period_s: TrialTiming,
    ) -> tuple[np.ndarray, np.ndarray]:
        trial_time_s, values, was_1d = _trial_columns(
            trial_time_s, trial_values, period_s
        )
        warp = nonuniform_warp(period_s)
        if warp is not None:  # the phase the trial followed: t = s_i^-1(s)
            t_of_s = warp.time_of(grid.points)
        else:  # value at s is the trial's value at t = Ti s / Td (eq. 19 inverted)
            t_of_s = grid.points * (trial_length(period_s) / grid.desired_period_s)
        on_grid = interp_columns(t_of_s, trial_time_s, values)
        valid = np.ones(grid.num_points, dtype=bool)
        return (on_grid[:, 0] if was_1d else on_grid), valid

    def grid_coordinate(
        self, grid: LearningGrid, time_s: np.ndarray | float, period_s: TrialTiming
    ) -> np.ndarray | float:
        warp = nonuniform_warp(period_s)
        if warp is not None:
            return warp.phase(time_s)
        scale = grid.desired_period_s / trial_length(period_s)
        if isinstance(time_s, float):
            return time_s * scale  # the per-step path: no array
        coordinates: np.ndarray = np.asarray(time_s, dtype=float) * scale
        return coordinates

    def grid_rate(
        self, grid: LearningGrid, period_s: TrialTiming
    ) -> np.ndarray | float:
        warp = nonuniform_warp(period_s)
        if warp is not None:  # ds/dt at each grid point's trial time
            rates: np.ndarray = warp.rate(warp.time_of(grid.points))[:, None]
            return rates
        return grid.desired_period_s / trial_length(period_s)  # ds/dt, eq. (19)


@dataclass(frozen=True)
class ZeroFill(_PlaysOnGrid):
    """Li, Xu & Huang's alignment: the grid is time t on [0, Td].

    Grid points past the end of a short trial get zero and are marked invalid;
    samples of a long trial past Td are dropped. A trial longer than Td plays the
    grid signal's last value (zero-order hold) for t > Td.
    """

    name: str = "zero-fill"
    grid_is_phase: ClassVar[bool] = False

    def to_grid(
        self,
        grid: LearningGrid,
        trial_time_s: np.ndarray,
        trial_values: np.ndarray,
        period_s: TrialTiming,
    ) -> tuple[np.ndarray, np.ndarray]:
        trial_time_s, values, was_1d = _trial_columns(
            trial_time_s, trial_values, period_s
        )
        end = min(trial_time_s[-1], grid.desired_period_s)
        # A tolerance of a millionth of a step keeps a grid point that sits on the
        # trial's end (up to rounding) inside the trial.
        valid = grid.points <= end + 1e-6 * grid.step_s
        on_grid = np.zeros((grid.num_points, values.shape[1]))
        on_grid[valid] = interp_columns(grid.points[valid], trial_time_s, values)
        return (on_grid[:, 0] if was_1d else on_grid), valid

    def grid_coordinate(
        self, grid: LearningGrid, time_s: np.ndarray | float, period_s: TrialTiming
    ) -> np.ndarray | float:
        if isinstance(time_s, float):
            return time_s
        return np.asarray(time_s, dtype=float)

    def grid_rate(
        self, grid: LearningGrid, period_s: TrialTiming
    ) -> np.ndarray | float:
        return 1.0


def spline_coefficients(grid: LearningGrid, grid_values: ArrayLike) -> np.ndarray:
    """A C2 cubic spline (not-a-knot) through a grid signal: (4, N-1, dim) coefficients.

    On interval k, value = c[0] d^3 + c[1] d^2 + c[2] d + c[3], d = sigma - sigma_k.
    Playing a learned signal through a spline gives a reference whose first two
    derivatives are continuous and consistent with it (the impedance controller
    needs X_r, dX_r/dt and d2X_r/dt2), and reproduces affine and cubic signals.
    """
    from scipy.interpolate import CubicSpline

    values, _ = as_2d(grid_values)
    if values.shape[0] != grid.num_points:
        raise ValueError(
            f"grid signal has {values.shape[0]} samples, grid has {grid.num_points}"
        )
    coefficients: np.ndarray = CubicSpline(
        grid.points, values, axis=0, bc_type="not-a-knot"
    ).c
    return coefficients


def _spline_values(
    grid: LearningGrid, coefficients: np.ndarray, coordinates: np.ndarray
) -> np.ndarray:
    """The spline's values at coordinates (n,), held outside [0, Td]: (n, dim)."""
    coordinates = np.clip(
        np.asarray(coordinates, dtype=float), 0.0, grid.desired_period_s
    )
    index = np.minimum((coordinates / grid.step_s).astype(int), grid.num_intervals - 1)
    d = (coordinates - index * grid.step_s)[:, None]
    c3, c2, c1, c0 = coefficients[:, index]
    values: np.ndarray = ((c3 * d + c2) * d + c1) * d + c0
    return values


def spline_values(
    grid: LearningGrid, coefficients: np.ndarray, coordinates: ArrayLike
) -> np.ndarray:
    """A spline (:func:`spline_coefficients`) at grid coordinates (n,), held
    outside [0, Td]: (n, dim); what :func:`play_at` gives for its grid signal,
    without fitting the spline again."""
    return _spline_values(grid, coefficients, np.atleast_1d(coordinates))


def spline_rows(coefficients: np.ndarray) -> list[list[list[float]]]:
    """The spline's coefficients as nested lists [interval][dimension][c3, c2, c1, c0].

    For :func:`evaluate_spline_derivatives`' per-step path: indexing a list costs
    tens of nanoseconds, slicing the (4, N-1, dim) array about a microsecond.
    """
    rows: list[list[list[float]]] = np.asarray(coefficients).transpose(1, 2, 0).tolist()
    return rows


def spline_knots(
    grid: LearningGrid, coefficients: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The spline's values and slopes d/dsigma at the grid points: two (N, dim).

    A cubic on an interval is fixed by its end values and slopes, so a cubic
    Hermite through these (Drake's ``PiecewisePolynomial.CubicHermite``) is the
    same spline up to rounding; with the knots at sigma_k / rate and the slopes
    times rate it is the spline played at d sigma / dt = rate.
    """
    coefficients = np.asarray(coefficients, dtype=float)
    c3, c2, c1, c0 = coefficients
    h = grid.step_s
    last_value = ((c3[-1] * h + c2[-1]) * h + c1[-1]) * h + c0[-1]
    last_slope = (3.0 * c3[-1] * h + 2.0 * c2[-1]) * h + c1[-1]
    values = np.concatenate([c0, last_value[None]])
    slopes = np.concatenate([c1, last_slope[None]])
    return values, slopes


def evaluate_spline_derivatives(
    grid: LearningGrid,
    coefficients: np.ndarray,
    coordinate: float,
    rate: float = 1.0,
    rows: list[list[list[float]]] | None = None,
    rate_rate: float = 0.0,
) -> np.ndarray:
    """(3, dim): the spline's value and first two time derivatives at one point.

    With sigma = ``coordinate``, d sigma / dt = ``rate`` and d2 sigma / dt2 =
    ``rate_rate`` (the chain rule), the rows are y, rate dy/dsigma, rate^2
    d2y/dsigma2 + rate_rate dy/dsigma. Outside [0, Td] the value is held and
    the derivatives are zero. Scalar, for the per-step path of a simulation;
    ``rows`` (from :func:`spline_rows`) saves a slice per call.
    """
    if coordinate > grid.desired_period_s or coordinate < 0.0:
        held = _spline_values(grid, coefficients, np.array([coordinate]))[0]
        return np.vstack([held, np.zeros((2, held.size))])
    step = grid.step_s
    index = min(int(coordinate / step), grid.num_intervals - 1)
    d = coordinate - index * step
    rate2 = rate * rate
    # per dimension: c3, c2, c1, c0
    columns = rows[index] if rows is not None else coefficients[:, index].T.tolist()
    # Horner on the interval's coefficients, column by column, in plain floats
    # (called at every integrator stage: NumPy calls on (4, dim) cost more).
    if rate_rate:  # a phase map's acceleration (a known warp)
        return np.array(
            [
                [((c3 * d + c2) * d + c1) * d + c0 for c3, c2, c1, c0 in columns],
                [
                    rate * ((3.0 * c3 * d + 2.0 * c2) * d + c1)
                    for c3, c2, c1, c0 in columns
                ],
                [
                    rate2 * (6.0 * c3 * d + 2.0 * c2)
                    + rate_rate * ((3.0 * c3 * d + 2.0 * c2) * d + c1)
                    for c3, c2, c1, c0 in columns
                ],
            ]
        )
    return np.array(
        [
            [((c3 * d + c2) * d + c1) * d + c0 for c3, c2, c1, c0 in columns],
            [rate * ((3.0 * c3 * d + 2.0 * c2) * d + c1) for c3, c2, c1, c0 in columns],
            [rate2 * (6.0 * c3 * d + 2.0 * c2) for c3, c2, c1, c0 in columns],
        ]
    )


def _from_grid_at(
    grid: LearningGrid, grid_values: ArrayLike, coordinate: ArrayLike
) -> np.ndarray:
    grid_values = np.asarray(grid_values, dtype=float)
    coefficients = spline_coefficients(grid, grid_values)
    out = _spline_values(grid, coefficients, np.atleast_1d(coordinate))
    if grid_values.ndim == 1:
        out = out[:, 0]
    return out[0] if np.ndim(coordinate) == 0 else out


def play_at(
    grid: LearningGrid, grid_values: ArrayLike, coordinates: ArrayLike
) -> np.ndarray:
    """A grid signal (through its spline) at grid coordinates, held outside [0, Td]."""
    return _from_grid_at(grid, grid_values, coordinates)


ALIGNMENTS: dict[str, Alignment] = {
    "stretch": StretchCompress(),
    "zero-fill": ZeroFill(),
}


def make_alignment(name: str) -> Alignment:
    """The alignment called ``name`` ('stretch' or 'zero-fill')."""
    try:
        return ALIGNMENTS[name]
    except KeyError:
        raise ValueError(
            f"unknown method {name!r}; choose one of {', '.join(ALIGNMENTS)}"
        ) from None


class Variation(StrEnum):
    """How iteration i differs from the desired task of period Td.

    ``speed``: the same task at another pace; trial i's desired signal is
    y_d(Td t / Ti) on [0, Ti] (the human repeats the motion faster or slower).
    ``truncation``: the task keeps its pace and the trial is cut short or runs
    long; trial i's desired signal is y_d(t) on [0, Ti] (Li, Xu & Huang).
    ``warp``: the pace changes within the trial; y_d(s_i(t)) with s_i a
    smooth increasing warp from 0 to Td (:mod:`scilc_drake.core.ilc.warps`); its
    task time and rate come from the trial's :class:`TimeWarp` (``warp``).
    """

    SPEED = "speed"
    TRUNCATION = "truncation"
    WARP = "warp"

    @classmethod
    def parse(cls, name: object) -> Variation:
        """The variation called ``name`` (or a scenario's variation variant,
        by its ``name``)."""
        name = str(getattr(name, "name", name))
        try:
            return cls(name)
        except ValueError:
            raise ValueError(
                f"unknown variation {name!r}; choose one of "
                + ", ".join(v.value for v in cls)
            ) from None

    def task_time(
        self,
        time_s: np.ndarray | float,
        period_s: float,
        desired_period_s: float,
        warp: TimeWarp | None = None,
    ) -> np.ndarray | float:
        """The time of the desired task that trial time ``time_s`` corresponds to."""
        if self is Variation.WARP:
            if warp is None:  # no warp drawn: the uniform pace (size 0)
                return Variation.SPEED.task_time(time_s, period_s, desired_period_s)
            return warp.phase(time_s)
        if self is Variation.SPEED:
            scale = desired_period_s / period_s
            if isinstance(time_s, float):
                return time_s * scale  # the per-step path: no array
            scaled: np.ndarray = np.asarray(time_s) * scale
            return scaled
        return time_s

    def task_rate(
        self,
        period_s: float,
        desired_period_s: float,
        time_s: float | None = None,
        warp: TimeWarp | None = None,
    ) -> float:
        """d(task time)/dt: multiplies the desired signal's derivatives."""
        if self is Variation.WARP:
            if warp is None:
                return desired_period_s / period_s
            if time_s is None:
                raise ValueError("a warp's rate needs the trial time")
            return warp.rate(time_s)
        if self is Variation.SPEED:
            return desired_period_s / period_s
        return 1.0
