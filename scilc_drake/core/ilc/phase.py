"""The phase a trial followed: estimated after the trial (DTW) or while it runs.

The ``stretch`` alignment assumes a trial ran at one pace, s = Td t / Ti
(eq. 19). A person speeds up and slows down inside one motion, and then the
sample at time t belongs to the phase s_i(t) the person was at, not to
Td t / Ti. Two estimators of s_i(t), both from a *phase signal* (a measured
signal that says where in the task the trial is: in Simulation I the trial's
desired output y_d,i(t); in Simulation II the human's target estimated from
the robot's motion and the force, X + Kh^-1 F_h) and a *template* (the same
signal as a function of the phase, on the grid):

**After the trial** (:func:`estimate_warp`, the ``phase`` alignment): the
trial's phase signal, resampled at N uniform times on [0, Ti], is aligned to
the template by dynamic time warping (DTW; Sakoe & Chiba 1978, with their
band constraint; the library ``dtaidistance``, Apache-2.0, a C
implementation: ~2 ms for 1001 x 1001 samples). DTW's path is a staircase;
the phase map is the smooth warp of :mod:`scilc_drake.core.ilc.warps` fitted to it
by linear least squares, s(t) = Td (x + sum_k b_k sin(k pi x) / (k pi)),
x = t / Ti, which is strictly increasing with the right end points whatever
the fit (its size is capped below 1). Under a uniform pace the resampled
signal *is* the template, DTW's path is the diagonal, every b_k is 0 and the
alignment is ``stretch``'s to the last bit.

**While the trial runs** (:class:`OnlinePhaseEstimator`, period knowledge
``online``): at every sensor sample the nearest point of the template to the
measured phase signal, searched in a window around the predicted phase, is a
measurement of the phase; an alpha-beta tracker (Benedict & Bordner 1962:
beta = alpha^2 / (2 - alpha)) filters it into a phase and a phase rate, the
rate kept in [rate_min, rate_max] times the nominal Td / T (positive: the
phase never goes back). Nearest-point phase estimation on a learned path is
the method of path-following and phase-estimation work in pHRI (e.g. Maeda,
Neumann, Ewerton, Lioutikov, Kroemer, Peters, "Probabilistic movement
primitives for coordination of multiple human-robot collaborative tasks",
Autonomous Robots 2017, estimate the phase of a partial human motion against
a learned template); the alpha-beta filter makes it causal, smooth and
rate-limited. See the class for its error bound.

Pure NumPy (``dtaidistance`` for the DTW), no Drake.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from scilc_drake.core.ilc.mapping import (
    ALIGNMENTS,
    LearningGrid,
    StretchCompress,
    TrialTiming,
    as_2d,
    check_trial,
    interp_columns,
    trial_length,
)
from scilc_drake.core.ilc.warps import TimeWarp

MAX_WARP_SIZE = 0.95  # a fitted warp's sum |b_k| is capped here (monotone: < 1)


def _spread(template: np.ndarray) -> np.ndarray:
    """Each coordinate's spread in the template (1 where it is constant): the
    signals are divided by it, so every axis counts."""
    scale: np.ndarray = template.std(axis=0)
    scale[scale <= 1e-12 * max(1.0, float(np.abs(template).max()))] = 1.0
    return scale


def resample_trial(
    times_new: ArrayLike, times: ArrayLike, values: ArrayLike
) -> np.ndarray:
    """Each column of ``values`` (samples x dim) at ``times_new``, through the
    cubic spline of ``interp_columns``, with samples closer than 1e-9 of the
    trial's length merged first (the later kept).

    A phase signal built from a sampled-and-held force jumps at every sensor
    sample, and the trial's samples then come in pairs a hair apart (1e-17 s)
    on either side of the jump, through which a spline rings without bound;
    merged, the jump spans a normal step. A smooth signal is resampled to
    the spline's accuracy, which keeps a uniform pace's DTW path the diagonal.
    """
    times = np.asarray(times, dtype=float)
    values = np.asarray(values, dtype=float)
    gap = 1e-9 * max(1.0, times[-1] - times[0])
    keep = np.append(np.diff(times) > gap, True)
    return interp_columns(np.asarray(times_new, dtype=float), times[keep], values[keep])


def estimate_warp(
    grid: LearningGrid,
    template: np.ndarray,
    trial_time_s: np.ndarray,
    phase_signal: np.ndarray,
    period_s: float,
    harmonics: int = 8,
    band_fraction: float = 0.2,
) -> TimeWarp:
    """The phase map s_i(t) a trial followed, from its phase signal (see the module).

    Args:
        grid: the learning grid (the template's).
        template: the phase signal as a function of the phase, on the grid,
            (N,) or (N, dim).
        trial_time_s: the trial's sample times on [0, Ti].
        phase_signal: the trial's phase signal at those times.
        period_s: Ti.
        harmonics: K, the fitted warp's number of harmonics.
        band_fraction: DTW's Sakoe-Chiba band, as a fraction of the samples.
    Returns:
        A TimeWarp with no coefficients when the path is the diagonal.
    """
    from dtaidistance import dtw, dtw_ndim  # lazy: only the phase alignment needs it

    template, _ = as_2d(template)
    values, _ = as_2d(phase_signal)
    trial_time_s = np.asarray(trial_time_s, dtype=float)
    check_trial(trial_time_s, values, period_s)
    if template.shape != (grid.num_points, values.shape[1]):
        raise ValueError(
            f"the phase template has shape {template.shape}, expected "
            f"({grid.num_points}, {values.shape[1]})"
        )
    if harmonics < 1:
        raise ValueError(f"the warp needs >= 1 harmonics, got {harmonics}")
    if not 0 < band_fraction <= 1:
        raise ValueError(f"band_fraction must be in (0, 1], got {band_fraction}")
    count = grid.num_points
    resampled = resample_trial(np.linspace(0.0, period_s, count), trial_time_s, values)
    scale = _spread(template)
    template, resampled = template / scale, resampled / scale
    window = max(2, int(band_fraction * count))
    if values.shape[1] == 1:  # dtaidistance's n-dimensional path wants dim >= 2
        path = dtw.warping_path(
            np.ascontiguousarray(resampled[:, 0]),
            np.ascontiguousarray(template[:, 0]),
            window=window,
            use_c=True,
        )
    else:
        path = dtw_ndim.warping_path(
            np.ascontiguousarray(resampled),
            np.ascontiguousarray(template),
            window=window,
            use_c=True,
        )
    path = np.asarray(path, dtype=float)
    x = path[:, 0] / (count - 1)  # t / Ti
    offset = path[:, 1] / (count - 1) - x  # s / Td - t / Ti
    if not offset.any():  # the diagonal: the uniform pace, exactly
        return TimeWarp(grid.desired_period_s, period_s, ())
    k = np.arange(1, harmonics + 1)
    basis = np.sin(np.pi * np.outer(x, k)) / (np.pi * k)
    coefficients, *_ = np.linalg.lstsq(basis, offset, rcond=None)
    size = np.abs(coefficients).sum()
    if size > MAX_WARP_SIZE:  # keep s(t) strictly increasing
        coefficients *= MAX_WARP_SIZE / size
    return TimeWarp(
        grid.desired_period_s, period_s, tuple(float(b) for b in coefficients)
    )


@dataclass(frozen=True)
class PhaseAlignment(StretchCompress):
    """The ``phase`` method: each trial is put on the s-grid by the phase it followed.

    A trial's timing is the TimeWarp :func:`estimate_warp` finds from its
    phase signal; with that timing, ``to_grid`` and ``grid_rate`` are
    ``stretch``'s with s_i(t) in place of Td t / Ti (so a uniform pace gives
    ``stretch``'s numbers). Playback is ``stretch``'s: the next trial's warp
    is not known before it runs (unless its phase is estimated online).

    Args:
        harmonics: K of the fitted warps.
        band_fraction: DTW's Sakoe-Chiba band (fraction of the samples).
    """

    name: str = "phase"
    harmonics: int = 8
    band_fraction: float = 0.2
    needs_phase_signal = True

    def trial_timing(
        self,
        grid: LearningGrid,
        template: np.ndarray,
        trial_time_s: np.ndarray,
        phase_signal: np.ndarray,
        period_s: TrialTiming,
    ) -> TimeWarp:
        """The phase map the trial followed (see :func:`estimate_warp`)."""
        return estimate_warp(
            grid,
            template,
            trial_time_s,
            phase_signal,
            trial_length(period_s),
            self.harmonics,
            self.band_fraction,
        )


@dataclass(frozen=True)
class OnlinePhaseEstimator:
    """Estimates the task phase while a trial runs (see the module docstring).

    Every ``update_period_s`` (dt), with the state (sigma, omega):

        sigma_p = sigma + omega dt                          (prediction)
        z = argmin_{|s - sigma_p| <= window_s} |template(s) - y|   (nearest point)
        sigma = max(sigma, sigma_p + alpha (z - sigma_p))   (monotone)
        omega = clip(omega + beta (z - sigma_p) / dt, [rate_min, rate_max] nominal)

    z is refined between grid points by a parabola through the three nearest
    distances. The phase the robot *plays* is continuous (a reference that
    jumped at every update would have jumps in its derivatives, which the
    impedance controller feeds forward): from its value at t_k it runs
    linearly to the estimate's prediction sigma + omega dt at t_{k+1} (see
    :meth:`played_rate`), held at Td. It is the predicted estimate at every
    update, one correction behind the corrected one.

    Error bound: with an exact measurement z = s(t), an alpha-beta tracker
    follows a phase of bounded acceleration |s''| <= a with a steady-state
    error at most a dt^2 (1 - alpha) / beta (Kalata 1984, "The tracking index:
    a generalized parameter for alpha-beta and alpha-beta-gamma target
    trackers", IEEE Trans. AES 20(2)), plus the measurement's own error (a
    fraction of a grid step for a smooth path with the parabola, more where
    the template's slope is small, as at the extremes of a scalar signal), plus
    the between-update extrapolation error a dt^2 / 2. A warp of size S with
    K harmonics has a <= (Td / Ti^2) pi S K (see :mod:`warps`).

    Args:
        grid: the learning grid.
        template: the phase signal on the grid, (N,) or (N, dim).
        update_period_s: dt, the sensor sample period.
        alpha: the tracker's position gain (0, 1]; beta = alpha^2 / (2 - alpha).
        window_s: half-width of the nearest-point search around sigma_p (s of
            phase); a path that comes back near itself needs it below the
            time between the visits.
        rate_min, rate_max: the phase rate's bounds, as fractions of the nominal
            rate Td / T (T the predicted period).
    """

    grid: LearningGrid
    template: np.ndarray
    update_period_s: float = 0.01
    alpha: float = 0.2
    window_s: float = 0.5
    measurement_std: float = 0.05
    prior_std_s: float = 0.1
    rate_min: float = 0.5
    rate_max: float = 2.0
    if TYPE_CHECKING:  # set by __post_init__; not fields at run time
        _scale: np.ndarray = field(init=False)
        _scaled_template: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        template, _ = as_2d(self.template)
        if template.shape[0] != self.grid.num_points:
            raise ValueError(
                f"the phase template has {template.shape[0]} samples, the grid "
                f"{self.grid.num_points}"
            )
        if not 0 < self.update_period_s < np.inf:
            raise ValueError(
                f"update_period_s must be positive, got {self.update_period_s}"
            )
        if not 0 < self.alpha <= 1:
            raise ValueError(f"alpha must be in (0, 1], got {self.alpha}")
        for name in ("measurement_std", "prior_std_s"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise ValueError(f"{name} must be positive, got {value}")
        if not 0 < self.rate_min < 1 < self.rate_max < np.inf:
            raise ValueError(
                "the rate bounds need 0 < rate_min < 1 < rate_max, got "
                f"{self.rate_min}, {self.rate_max}"
            )
        if not self.window_s >= self.grid.step_s:
            raise ValueError(
                f"window_s must be at least a grid step ({self.grid.step_s}), got "
                f"{self.window_s}"
            )
        scale = _spread(template)
        object.__setattr__(self, "_scale", scale)
        object.__setattr__(self, "_scaled_template", template / scale)

    @property
    def beta(self) -> float:
        return self.alpha**2 / (2.0 - self.alpha)  # Benedict & Bordner

    def start(self, nominal_period_s: float) -> tuple[float, float, float]:
        """The state at a trial's start: (sigma 0, omega Td / T, nominal rate)."""
        rate = self.grid.desired_period_s / nominal_period_s
        return (0.0, rate, rate)

    def nearest_phase(self, measurement: ArrayLike, around: float) -> float:
        """z: the phase of the template's point nearest ``measurement`` near ``around``."""
        grid = self.grid
        y = np.atleast_1d(np.asarray(measurement, dtype=float)) / self._scale
        step = grid.step_s
        low = max(0, int(math.floor((around - self.window_s) / step)))
        high = min(grid.num_intervals, int(math.ceil((around + self.window_s) / step)))
        if high <= low:
            low, high = max(0, high - 1), max(1, high)
        segment = self._scaled_template[low : high + 1]
        # squared distance in measurement-noise units, plus the prior on the
        # phase around the prediction (where the template is flat, as at a
        # scalar signal's extremes, the prior decides)
        phases = np.arange(low, high + 1) * step
        distance = ((segment - y) ** 2).sum(axis=1) / self.measurement_std**2 + (
            (phases - around) / self.prior_std_s
        ) ** 2
        j = int(np.argmin(distance))
        offset = 0.0
        if 0 < j < distance.size - 1:  # a parabola through the three nearest
            d0, d1, d2 = distance[j - 1], distance[j], distance[j + 1]
            curvature = d0 - 2.0 * d1 + d2
            if curvature > 0:
                offset = 0.5 * (d0 - d2) / curvature
        return (low + j + offset) * step

    def step(
        self, state: tuple[float, float, float], measurement: ArrayLike
    ) -> tuple[float, float, float]:
        """One update with the sensor's ``measurement``; state (sigma, omega, nominal)."""
        sigma, omega, nominal = state
        dt = self.update_period_s
        Td = self.grid.desired_period_s
        predicted = sigma + omega * dt
        residual = self.nearest_phase(measurement, predicted) - predicted
        sigma = min(Td, max(sigma, predicted + self.alpha * residual))
        omega = min(
            self.rate_max * nominal,
            max(self.rate_min * nominal, omega + self.beta * residual / dt),
        )
        return (sigma, omega, nominal)

    def played_rate(
        self, state: tuple[float, float, float], played_phase: float
    ) -> float:
        """The played phase's rate until the next update: from ``played_phase``
        (its value now, just after the update to ``state``) to the prediction
        sigma + omega dt (never backwards; to at most Td)."""
        sigma, omega, _ = state
        dt = self.update_period_s
        target = min(self.grid.desired_period_s, sigma + omega * dt)
        return max(0.0, (target - played_phase) / dt)

    def track(
        self, times_s: ArrayLike, measurements: ArrayLike, nominal_period_s: float
    ) -> np.ndarray:
        """The phase estimate at the updates t_k = k dt <= times_s[-1], from
        measurements sampled at ``times_s`` (interpolated): (n,) phases."""
        times_s = np.asarray(times_s, dtype=float)
        values, _ = as_2d(measurements)
        updates = np.arange(1, int(times_s[-1] / self.update_period_s) + 1)
        at = updates * self.update_period_s
        sampled = interp_columns(at, times_s, values)
        state = self.start(nominal_period_s)
        phases = np.empty(updates.size + 1)
        phases[0] = state[0]
        for index, measurement in enumerate(sampled, start=1):
            state = self.step(state, measurement)
            phases[index] = state[0]
        return phases


# The registry of alignments lives with the first two (mapping); the phase
# alignment joins it here, where it is defined (importing scilc_drake.core.ilc
# imports this module).
ALIGNMENTS["phase"] = PhaseAlignment()
