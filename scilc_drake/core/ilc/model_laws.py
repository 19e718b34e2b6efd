"""Model-based learning laws on the s-grid, for trials of any length (issue 22).

The model says how an input change v moves the learning signal z of a trial,
one channel at a time (a diagonal model: a task coordinate, or a SISO plant):

    z_{i+1} = z_i - M_i v,     M_i the lifted model of trial i

with the sign convention of both learning signals: the output error e = y_d - y
falls by G v (Simulation I: M = G, the plant); the interaction force F'_h falls
by P v when the reference moves by v (Simulation II, eq. 13: P = Kh / (Kv d/dt +
Kp + Kh) per axis). A channel is a continuous-time state-space model
(:mod:`~scilc_drake.core.ilc.state_space`: re-timed to each trial's pace and
cut to its length) or an identified impulse response
(:mod:`~scilc_drake.core.ilc.impulse_response`); :class:`LearningModel` holds
one per channel.

The laws (their learning term L_i enters eq. 23 as every law's does):

- ``norm-optimal``: L = argmin_v  ||z_i - M_i v||^2 + w sigma^2 ||v||^2, the
  input-change weight w relative to sigma^2 = ||M_i||_2^2 (the contraction
  where the model's gain is largest is w / (1 + w));
- ``gradient``: L = (step / sigma^2) M_i^T z_i (the steepest descent of
  ||z||^2; monotone in the model for 0 < step < 2);
- ``inverse``: L = Q(M_i^-1 z_i): the model inverted (a relative-degree-1
  model), then a zero-phase low-pass Q at the law's cutoff.

No N x N matrix is formed: each law runs on its lifted model's recursions
(or convolutions); sigma is the *nominal* trial's (pace 1, the whole grid),
computed once per law and grid: the weights are fixed, as in norm-optimal
ILC, not renormalised per trial. ``benchmarks/model_laws.py`` times them.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import ClassVar, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from scilc_drake.core.errors import ConfigError
from scilc_drake.core.ilc.impulse_response import FirChannel
from scilc_drake.core.ilc.learning import (
    check_filter_cutoff,
    valid_prefix_length,
    zero_phase_lowpass,
)
from scilc_drake.core.ilc.learning import check_learning_rates as _check_learning_rates
from scilc_drake.core.ilc.mapping import LearningGrid
from scilc_drake.core.ilc.mapping import as_2d as _as_2d
from scilc_drake.core.ilc.state_space import ChannelModel, LiftedModel
from scilc_drake.core.typed import typed_fields

# a channel of the learning model: a state-space model or an impulse response
Channel = ChannelModel | FirChannel
FloatArray = NDArray[np.float64]  # a signal, a lifted model, a law as a matrix

DEFAULT_INPUT_CHANGE_WEIGHT = 0.01
DEFAULT_GRADIENT_STEP = 1.0
DEFAULT_INVERSE_CUTOFF_HZ = 2.0
# the laws' parameters' ranges (their variants' fields, scilc learn init):
# beyond them the update over- or underflows or means nothing (a weight of
# 1e-12 is an inverse; a step of 100 diverges)
MODEL_LAW_RANGES = {
    "input_change_weight": (1e-12, 1e6),
    "gradient_step": (1e-9, 100.0),
    "model_gain_factor": (1e-6, 1e6),
}
# the inverse law filters a trial of at least this many grid points (the
# forward-backward filter's edges need them); a shorter one is left unfiltered
MIN_FILTERED_POINTS = 16


@dataclass(frozen=True)
class LearningModel:
    """The learning model: one channel per channel of z (a
    :class:`~scilc_drake.core.ilc.state_space.ChannelModel` or an identified
    :class:`~scilc_drake.core.ilc.impulse_response.FirChannel`)."""

    channels: tuple[Channel, ...]

    def __post_init__(self) -> None:
        channels = tuple(self.channels)
        kinds = (ChannelModel, FirChannel)
        if not channels or not all(isinstance(c, kinds) for c in channels):
            raise ValueError(
                "a learning model needs one ChannelModel or FirChannel per channel"
            )
        object.__setattr__(self, "channels", channels)

    def scaled(self, gain: float) -> LearningModel:
        """Every channel's gain times ``gain`` (the model-error studies)."""
        if not (np.isfinite(gain) and gain > 0):
            raise ValueError(f"a model gain factor must be positive, got {gain}")
        return LearningModel(tuple(c.scaled(gain) for c in self.channels))


def _scaled_norm(channel: LiftedModel) -> float:
    """||M||_2 computed on M / g, g the size of its response to ones (so
    the Lanczos iteration neither under- nor overflows), times g."""
    probe = np.ones(channel.steps + 1)
    with np.errstate(over="ignore", under="ignore", invalid="ignore"):
        response = channel.apply(probe)
    gain = float(np.max(np.abs(response))) if np.all(np.isfinite(response)) else 0.0
    if gain == 0.0 or not np.isfinite(gain):  # a scale from the first column
        unit = np.zeros(channel.steps + 1)
        unit[0] = 1.0
        with np.errstate(over="ignore", under="ignore", invalid="ignore"):
            column = channel.apply(unit)
        gain = float(np.max(np.abs(column))) if np.all(np.isfinite(column)) else 0.0
    if gain == 0.0 or not np.isfinite(gain):
        return gain
    return gain * channel.scaled(1.0 / gain).norm()


def _uniform_rate(grid_rate: FloatArray | float) -> float:
    """A trial's one phase rate dsigma/dt: the model-based laws re-time the
    model to a uniform pace (a rate per grid point, a phase map's, is refused)."""
    if isinstance(grid_rate, np.ndarray):
        raise ValueError(
            "the model-based laws need a trial's uniform pace (one grid rate), "
            f"got one per grid point {grid_rate.shape}"
        )
    return grid_rate


@dataclass(frozen=True)
class _ModelLaw(ABC):
    """What the model-based laws share: the model, re-timed and cut per trial;
    each law says what it does with a trial's model (:meth:`channel_term`)
    and as a matrix (:meth:`channel_matrix`)."""

    learning_rates: tuple[float, ...]
    model: LearningModel
    # sigma per channel, by grid (nominal_norms)
    _nominal_norms: dict[tuple[float, int], list[float]] = field(
        default_factory=dict, init=False, repr=False, compare=False
    )

    @property
    @abstractmethod
    def name(self) -> str:
        """The law's name (each law's field)."""

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "learning_rates", _check_learning_rates(self.learning_rates)
        )
        if not isinstance(self.model, LearningModel):
            raise ValueError(f"law {self.name} needs a LearningModel")

    @abstractmethod
    def channel_term(
        self, grid: LearningGrid, channel: LiftedModel, signal: FloatArray, sigma: float
    ) -> FloatArray:
        """One channel's learning term from its signal on the trial's valid
        prefix, ``channel`` the trial's model and ``sigma`` its nominal norm."""

    @abstractmethod
    def channel_matrix(
        self, grid: LearningGrid, model: FloatArray, sigma: float
    ) -> FloatArray:
        """:meth:`channel_term` as a matrix, ``model`` the trial's dense M."""

    def nominal_norms(self, grid: LearningGrid) -> list[float]:
        """sigma per channel: ||M||_2 of the nominal trial (pace 1, every
        grid point), computed once per grid."""
        key = (grid.step_s, grid.num_points)
        cache = self._nominal_norms
        if key not in cache:
            norms = []
            for channel in self.model.channels:
                nominal = channel.discretise(grid.step_s, 1.0, grid.num_points - 1)
                norms.append(_scaled_norm(nominal))
                if not (np.isfinite(norms[-1]) and norms[-1] > 0.0):
                    raise ValueError(
                        "the model's gain is zero or not finite: the law would "
                        "learn nothing"
                    )
            cache[key] = norms
        return cache[key]

    @property
    def memory(self) -> int:
        return len(self.learning_rates) - 1

    def trial_channels(
        self, grid: LearningGrid, count: int, grid_rate: float
    ) -> list[LiftedModel]:
        """Trial i's model, one lifted model per channel: re-timed to the
        trial's pace (grid_rate = dsigma/dt) and cut to its ``count`` points."""
        return [
            c.discretise(grid.step_s, grid_rate, max(count - 1, 0))
            for c in self.model.channels
        ]

    def learning_term(
        self,
        grid: LearningGrid,
        aligned_signal: FloatArray,
        valid: NDArray[np.bool_],
        grid_rate: FloatArray | float,
    ) -> FloatArray:
        values, was_1d = _as_2d(aligned_signal)
        if values.shape[1] != len(self.model.channels):
            raise ValueError(
                f"the model has {len(self.model.channels)} channels, the learning "
                f"signal {values.shape[1]}"
            )
        count = valid_prefix_length(valid)
        term = np.zeros_like(values)
        if count >= 2:
            norms = self.nominal_norms(grid)
            channels = self.trial_channels(grid, count, _uniform_rate(grid_rate))
            for k, channel in enumerate(channels):
                term[:count, k] = self.channel_term(
                    grid, channel, values[:count, k], norms[k]
                )
        return term[:, 0] if was_1d else term

    def bound(self, CB: ArrayLike) -> float:
        """Bound (24) does not describe a model-based law: NaN (scilc
        analyze's lifted figures do)."""
        return float("nan")

    def lifted_matrices(
        self, grid: LearningGrid, grid_rate: float, count: int | None = None
    ) -> list[FloatArray]:
        """The law as matrices, one per channel: L with learning_term's column
        k = L @ z_k, N x N, zero outside the first ``count`` points (the
        trial's valid prefix; all by default). Dense: for the analysis and
        the tests (which check it against learning_term's recursions)."""
        size = grid.num_points
        count = size if count is None else int(count)
        matrices = []
        norms = self.nominal_norms(grid)
        for k, channel in enumerate(self.trial_channels(grid, count, grid_rate)):
            full = np.zeros((size, size))
            if count >= 2:
                full[:count, :count] = self.channel_matrix(
                    grid, channel.dense(), norms[k]
                )
            matrices.append(full)
        return matrices


@dataclass(frozen=True)
class NormOptimalLaw(_ModelLaw):
    """Norm-optimal ILC: L = argmin ||z - M_i v||^2 + w sigma_i^2 ||v||^2.

    Args:
        learning_rates: beta_0 .. beta_m of eq. (23) (norm-optimal ILC itself is
            m = 0, beta = 1).
        model: the learning model (:class:`LearningModel`).
        input_change_weight: w > 0, relative to sigma_i^2 = ||M_i||_2^2: the
            error left per iteration where the model's gain is largest is
            w / (1 + w); smaller learns faster and trusts the model more.
    """

    input_change_weight: float = DEFAULT_INPUT_CHANGE_WEIGHT
    name: str = field(default="norm-optimal")

    def __post_init__(self) -> None:
        super().__post_init__()
        if not (np.isfinite(self.input_change_weight) and self.input_change_weight > 0):
            raise ValueError(
                f"the input-change weight must be > 0, got {self.input_change_weight}"
            )

    def channel_term(
        self, grid: LearningGrid, channel: LiftedModel, signal: FloatArray, sigma: float
    ) -> FloatArray:
        # on M / sigma (whatever the model's scale: no over- or underflow of
        # sigma^2): v = argmin ||z - (M / sigma) u||^2 + w ||u||^2, / sigma
        unit = channel.scaled(1.0 / sigma)
        return unit.norm_optimal(signal, self.input_change_weight) / sigma

    def channel_matrix(
        self, grid: LearningGrid, model: FloatArray, sigma: float
    ) -> FloatArray:
        """(M^T M + w sigma^2 I)^-1 M^T, its last row holding the one before."""
        unit = model / sigma
        matrix = (
            np.linalg.solve(
                unit.T @ unit + self.input_change_weight * np.eye(model.shape[0]),
                unit.T,
            )
            / sigma
        )
        matrix[-1] = matrix[-2]
        return matrix


@dataclass(frozen=True)
class GradientLaw(_ModelLaw):
    """Gradient ILC: L = (step / sigma_i^2) M_i^T z (0 < step < 2: monotone
    in the model's norm)."""

    step: float = DEFAULT_GRADIENT_STEP
    name: str = field(default="gradient")

    def __post_init__(self) -> None:
        super().__post_init__()
        if not (np.isfinite(self.step) and self.step > 0):
            raise ValueError(f"the gradient step must be > 0, got {self.step}")

    def channel_term(
        self, grid: LearningGrid, channel: LiftedModel, signal: FloatArray, sigma: float
    ) -> FloatArray:
        unit = channel.scaled(1.0 / sigma)  # (step / sigma) (M / sigma)^T z
        return (self.step / sigma) * unit.adjoint(signal)

    def channel_matrix(
        self, grid: LearningGrid, model: FloatArray, sigma: float
    ) -> FloatArray:
        return (self.step / sigma) * (model / sigma).T


@dataclass(frozen=True)
class InverseLaw(_ModelLaw):
    """Plant inversion with a Q-filter: L = Q(M_i^-1 z), Q a zero-phase
    low-pass at ``filter_cutoff_hz`` (cycles per grid unit; the Q of
    :func:`~scilc_drake.core.ilc.learning.zero_phase_lowpass`)."""

    filter_cutoff_hz: float = DEFAULT_INVERSE_CUTOFF_HZ
    name: str = field(default="inverse")

    def channel_term(
        self, grid: LearningGrid, channel: LiftedModel, signal: FloatArray, sigma: float
    ) -> FloatArray:
        check_filter_cutoff(self.filter_cutoff_hz, grid.step_s)
        raw = channel.invert(signal)
        return self._filtered(grid, raw)

    def _filtered(self, grid: LearningGrid, raw: FloatArray) -> FloatArray:
        if raw.shape[0] < MIN_FILTERED_POINTS:  # too short for the filter's edges
            return raw
        return zero_phase_lowpass(raw, grid.step_s, self.filter_cutoff_hz)

    def channel_matrix(
        self, grid: LearningGrid, model: FloatArray, sigma: float
    ) -> FloatArray:
        """Q [G^-1 on points 1..T, the last row holding the one before]."""
        check_filter_cutoff(self.filter_cutoff_hz, grid.step_s)
        size = model.shape[0]
        raw = np.zeros((size, size))
        raw[:-1, 1:] = np.linalg.inv(model[1:, :-1])
        raw[-1] = raw[-2]
        return self._filtered(grid, raw)


# ---- the variants: a scenario's ilc.law (registered in core.ilc.laws) --------------
class ModelLawContext(Protocol):
    """What a model-based law is built from (a
    :class:`~scilc_drake.core.ilc.laws.LawContext`: core.ilc.laws imports this
    module for its variants)."""

    @property
    def learning_rates(self) -> tuple[float, ...]:
        """beta_0 .. beta_m."""

    @property
    def model(self) -> LearningModel | None:
        """The nominal learning model."""


@typed_fields
@dataclass
class ModelBased:
    """What the model-based laws' variants share: the model's gain error, the
    range checks and :meth:`build`; each variant's :meth:`law_on` makes its
    law with its own settings."""

    name: ClassVar[str]  # each variant's
    # the model's gain as a multiple of the scenario's own (the model-error
    # studies: 1.2 is 20 % too high, 0.5 half); 1 is the scenario's model
    model_gain_factor: float = 1.0

    def validate(self, block: str, grid_step_s: float) -> None:
        """Each field in its range (MODEL_LAW_RANGES), named ``block.FIELD``."""
        for name, (low, high) in MODEL_LAW_RANGES.items():
            if not hasattr(self, name):
                continue
            value = getattr(self, name)
            if (
                not isinstance(value, (int, float))
                or isinstance(value, bool)
                or not (np.isfinite(value) and low <= value <= high)
            ):
                raise ConfigError(
                    f"{block}.{name} must be in [{low:g}, {high:g}], got {value!r}"
                )

    def model_for(self, model: LearningModel | None) -> LearningModel:
        """The nominal ``model`` with this variant's gain error."""
        if not isinstance(model, LearningModel):
            raise ValueError(f"law {self.name} needs a LearningModel")
        return model.scaled(self.model_gain_factor)

    def build(self, context: ModelLawContext) -> _ModelLaw:
        """The law on the context's model, with this variant's gain error."""
        return self.law_on(context.learning_rates, self.model_for(context.model))

    def law_on(
        self, learning_rates: tuple[float, ...], model: LearningModel
    ) -> _ModelLaw:
        """The variant's law (each variant's: its own settings) on ``model``."""
        raise NotImplementedError(f"{type(self).__name__} makes no law")


@typed_fields
@dataclass
class NormOptimal(ModelBased):
    """Norm-optimal ILC on the trial's model (:class:`NormOptimalLaw`)."""

    name: ClassVar[str] = "norm-optimal"
    # the weight w on the input change, relative to the nominal trial model's
    # largest gain squared; the error left per iteration where the model's
    # gain is largest is w / (1 + w) (smaller: faster, trusts the model more)
    input_change_weight: float = DEFAULT_INPUT_CHANGE_WEIGHT

    def law_on(
        self, learning_rates: tuple[float, ...], model: LearningModel
    ) -> NormOptimalLaw:
        return NormOptimalLaw(learning_rates, model, self.input_change_weight)


@typed_fields
@dataclass
class Gradient(ModelBased):
    """Gradient ILC on the trial's model (:class:`GradientLaw`)."""

    name: ClassVar[str] = "gradient"
    # the step in units of 1 / sigma^2 (0 < step < 2 is monotone in the model)
    gradient_step: float = DEFAULT_GRADIENT_STEP

    def law_on(
        self, learning_rates: tuple[float, ...], model: LearningModel
    ) -> GradientLaw:
        return GradientLaw(learning_rates, model, self.gradient_step)


@typed_fields
@dataclass
class Inverse(ModelBased):
    """The trial's model inverted, then a low-pass (:class:`InverseLaw`)."""

    name: ClassVar[str] = "inverse"
    # the Q-filter's cutoff (Hz on the s-grid) on the inverted model's input
    # change
    inverse_filter_cutoff_hz: float = DEFAULT_INVERSE_CUTOFF_HZ

    def validate(self, block: str, grid_step_s: float) -> None:
        super().validate(block, grid_step_s)
        try:
            check_filter_cutoff(self.inverse_filter_cutoff_hz, grid_step_s)
        except ValueError as error:
            raise ConfigError(f"{block}.inverse_filter_cutoff_hz: {error}") from None

    def law_on(
        self, learning_rates: tuple[float, ...], model: LearningModel
    ) -> InverseLaw:
        return InverseLaw(learning_rates, model, self.inverse_filter_cutoff_hz)
