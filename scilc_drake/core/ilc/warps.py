"""Pace that changes within a trial: smooth, strictly increasing time warps.

The `speed` variation plays trial i's task at one constant pace, s = Td t / Ti
(eq. 19). A person speeds up and slows down inside one motion. The `warp`
variation's task phase is

    s(t) = Td g(t / Ti),   g(x) = x + sum_{k=1}^{K} b_k sin(k pi x) / (k pi),

a uniform stretch (Td / Ti) times a smooth perturbation: g(0) = 0, g(1) = 1
(sin(k pi) = 0), and g'(x) = 1 + sum_k b_k cos(k pi x) >= 1 - sum_k |b_k| > 0,
so s is strictly increasing from s(0) = 0 to s(Ti) = Td. The warp's *size* is
sum_k |b_k| (0 is the `speed` variation; below 1); the b_k are drawn from a
standard normal and scaled to the size, from a generator seeded by the
scenario's seed and the iteration (so a resumed run draws the same warps).
Past Ti (a trial that runs on) the phase continues at the average pace.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import overload

import numpy as np
from numpy.typing import ArrayLike, NDArray

WARP_STREAM = 0x5741  # separates the warps' random stream from the periods'


@dataclass(frozen=True)
class TimeWarp:
    """s(t) = Td g(t / Ti) (see the module docstring).

    Args:
        desired_period_s: Td.
        period_s: Ti.
        coefficients: b_1 .. b_K, with sum |b_k| < 1.
    """

    desired_period_s: float
    period_s: float
    coefficients: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        if not self.period_s > 0 or not self.desired_period_s > 0:
            raise ValueError("a warp needs positive periods")
        if sum(abs(b) for b in self.coefficients) >= 1.0:
            raise ValueError("a warp's size (sum |b_k|) must be below 1")

    @property
    def size(self) -> float:
        return float(sum(abs(b) for b in self.coefficients))

    # a float gives a float (the per-step path), anything else an array
    @overload
    def phase(self, time_s: float) -> float: ...
    @overload
    def phase(self, time_s: ArrayLike) -> NDArray[np.float64]: ...

    def phase(self, time_s: float | ArrayLike) -> float | NDArray[np.float64]:
        """s at trial time(s) ``time_s`` (float in, float out: the per-step path)."""
        Td, Ti = self.desired_period_s, self.period_s
        if isinstance(time_s, float):
            x = time_s / Ti
            if not 0.0 <= x <= 1.0:
                return Td * x
            perturbation = sum(
                b * math.sin(k * math.pi * x) / (k * math.pi)
                for k, b in enumerate(self.coefficients, start=1)
            )
            return Td * (x + perturbation)
        x = np.asarray(time_s, dtype=float) / Ti
        inside = (x >= 0.0) & (x <= 1.0)
        perturbation = sum(
            b * np.sin(k * np.pi * x) / (k * np.pi)
            for k, b in enumerate(self.coefficients, start=1)
        )
        phases: NDArray[np.float64] = Td * (x + np.where(inside, perturbation, 0.0))
        return phases

    # a float gives a float (the per-step path), anything else an array
    @overload
    def rate(self, time_s: float) -> float: ...
    @overload
    def rate(self, time_s: ArrayLike) -> NDArray[np.float64]: ...

    def rate(self, time_s: float | ArrayLike) -> float | NDArray[np.float64]:
        """ds/dt at trial time(s) ``time_s``."""
        Td, Ti = self.desired_period_s, self.period_s
        if isinstance(time_s, float):
            x = time_s / Ti
            if not 0.0 <= x <= 1.0:
                return Td / Ti
            return (Td / Ti) * (
                1.0
                + sum(
                    b * math.cos(k * math.pi * x)
                    for k, b in enumerate(self.coefficients, start=1)
                )
            )
        x = np.asarray(time_s, dtype=float) / Ti
        inside = (x >= 0.0) & (x <= 1.0)
        shape = 1.0 + sum(
            b * np.cos(k * np.pi * x) for k, b in enumerate(self.coefficients, start=1)
        )
        return (Td / Ti) * np.where(inside, shape, 1.0)

    # a float gives a float (the per-step path), anything else an array
    @overload
    def rate_rate(self, time_s: float) -> float: ...
    @overload
    def rate_rate(self, time_s: ArrayLike) -> NDArray[np.float64]: ...

    def rate_rate(self, time_s: float | ArrayLike) -> float | NDArray[np.float64]:
        """d2s/dt2 at trial time(s) ``time_s`` (0 past the ends, where the pace
        is the average one): (Td / Ti^2) sum_k -b_k k pi sin(k pi t / Ti)."""
        Td, Ti = self.desired_period_s, self.period_s
        if isinstance(time_s, float):
            x = time_s / Ti
            if not 0.0 <= x <= 1.0:
                return 0.0
            return (Td / (Ti * Ti)) * sum(
                -b * k * math.pi * math.sin(k * math.pi * x)
                for k, b in enumerate(self.coefficients, start=1)
            )
        x = np.asarray(time_s, dtype=float) / Ti
        inside = (x >= 0.0) & (x <= 1.0)
        shape = sum(
            -b * k * np.pi * np.sin(k * np.pi * x)
            for k, b in enumerate(self.coefficients, start=1)
        )
        return (Td / (Ti * Ti)) * np.where(inside, shape, 0.0)

    def time_of(self, phase: ArrayLike) -> NDArray[np.float64]:
        """The trial time(s) at which the phase is ``phase`` (the inverse of
        :meth:`phase`; on [0, Td] the warp is strictly increasing).

        With no coefficients it is the uniform pace's t = Ti s / Td, in the
        arithmetic of the ``stretch`` alignment (so a uniform warp maps a
        trial to the grid exactly as ``stretch`` does). Otherwise x = t / Ti
        solves g(x) = s / Td: a table of g inverted by interpolation, polished
        by Newton steps (g' >= 1 - size > 0).
        """
        Td, Ti = self.desired_period_s, self.period_s
        phase = np.asarray(phase, dtype=float)
        if not any(self.coefficients):
            uniform: NDArray[np.float64] = phase * (Ti / Td)
            return uniform
        target = np.clip(phase / Td, 0.0, 1.0)
        table_x = np.linspace(0.0, 1.0, 4097)
        table_g = self.phase(table_x * Ti) / Td
        x = np.interp(target, table_g, table_x)
        for _ in range(3):
            x = np.clip(x - (self.phase(x * Ti) / Td - target) * Td
                        / (Ti * self.rate(x * Ti)), 0.0, 1.0)  # fmt: skip
        outside = (phase < 0.0) | (phase > Td)  # past the ends: the average pace
        times: NDArray[np.float64] = np.where(outside, phase * (Ti / Td), x * Ti)
        return times


def warp_coefficients(
    size: float, harmonics: int, seed: int, iteration: int
) -> tuple[float, ...]:
    """b_1 .. b_K of iteration ``iteration``'s warp: normal draws scaled to ``size``."""
    if not 0.0 <= size < 1.0:
        raise ValueError(f"warp size must be in [0, 1), got {size}")
    if harmonics < 1:
        raise ValueError(f"warp harmonics must be >= 1, got {harmonics}")
    if size == 0.0:
        return ()
    draws = np.random.default_rng([WARP_STREAM, seed, iteration]).normal(size=harmonics)
    return tuple(float(b) for b in draws * (size / np.abs(draws).sum()))


def warp_from_parameter(
    desired_period_s: float, period_s: float, values: ArrayLike
) -> TimeWarp | None:
    """The trial's warp from a system's coefficient parameter; None when all are
    zero (the uniform pace: the 'speed' variation's own arithmetic)."""
    values = np.asarray(values, dtype=float)
    if not values.any():
        return None
    return TimeWarp(desired_period_s, period_s, tuple(values.tolist()))


def padded(coefficients: Sequence[float], size: int) -> NDArray[np.float64]:
    """b_1 .. b_K in a parameter vector of ``size`` entries (zeros after)."""
    values = np.zeros(size)
    values[: len(coefficients)] = coefficients
    return values
