"""The ILC configuration: one block of plain data, shared by every scenario and
by ``scilc learn``'s folders, and the one function that builds its ILC::

    config = IlcConfig(
        law=NormOptimal(input_change_weight=0.05), memory_m=0, learning_rates=[1.0]
    )
    config.validate(desired_period_s=10.0, signal="error")
    ilc = make_ilc(config, 10.0, config.law_context(model=model))

Drake-free (the core runs on logged data); Drake's typed YAML loads it as a
scenario's ``ilc`` block, where ``law`` is a tagged variant
(:mod:`scilc_drake.core.ilc.laws`). Every rule about these fields is written
here once: :meth:`IlcConfig.validate` raises
:class:`~scilc_drake.core.errors.ConfigError` naming
``BLOCK.FIELD``.
"""

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from scilc_drake.core.errors import ConfigError
from scilc_drake.core.ilc import laws
from scilc_drake.core.ilc.laws import DType, LawContext, laws_for
from scilc_drake.core.ilc.learning import PeriodVaryingILC, check_filter_cutoff
from scilc_drake.core.ilc.mapping import ALIGNMENTS, LearningGrid, make_alignment
from scilc_drake.core.ilc.pace import DEFAULT_PACE_RIDGE, PACE_BASES, pace_basis
from scilc_drake.core.ilc.phase import PhaseAlignment

METHODS = tuple(ALIGNMENTS)
# the smallest time a step may be (s): the grid's step
MIN_GRID_STEP_S = 1e-9
MAX_TIME_S = 1e12  # any time (s), as the scenarios' checks bound it
# the largest memory m (the law averages m + 1 trials)
MAX_MEMORY = 1000
DEFAULT_PHASE_HARMONICS = 8


@dataclass
class IlcConfig:
    """The learning: how trials are aligned, the law, its memory and grid."""

    # alignment: 'stretch' (the paper), 'zero-fill' (Li, Xu & Huang) or
    # 'phase' (each trial by the phase it followed, estimated after it by DTW)
    method: str = "stretch"
    # the learning law and its own settings, a variant of the registry
    # scilc_drake.core.ilc.laws.LAWS: !DType {} (eq. 23, Simulation I),
    # !ImpedanceInverse {} (Simulation II, recommended), !Eq27 {} (the paper's,
    # as printed), !NormOptimal {input_change_weight, model_gain_factor},
    # !Gradient {gradient_step, ...}, !Inverse {inverse_filter_cutoff_hz, ...};
    # or its name alone (law: norm-optimal) for its defaults
    law: object = field(default_factory=DType)
    # m: the law averages and learns from the last m + 1 trials
    memory_m: int = 4
    # beta_0 .. beta_m
    learning_rates: list[float] = field(
        default_factory=lambda: [0.2, 0.18, 0.16, 0.14, 0.12]
    )
    # the learning s-grid's step (s)
    grid_step_s: float = 0.01
    # noise: a zero-phase low-pass (Hz on the s-grid) of the learning signal
    # before the D-type derivative, and the Q-filter on every updated signal;
    # 0 is off (the paper)
    derivative_filter_cutoff_hz: float = 0.0
    q_filter_cutoff_hz: float = 0.0
    # method 'phase': the harmonics K of the warp fitted to each trial's DTW path
    phase_harmonics: int = DEFAULT_PHASE_HARMONICS
    # the learned object: 'none' (one signal, the paper), 'rate' (theta_0 +
    # (r - 1) theta_1, r = ds/dt the trial's phase rate: first-order plants)
    # or 'rate2' (+ (r^2 - 1) theta_2 + (dr/dt) theta_3: second order), fitted
    # over the last m + 1 trials (scilc_drake.core.ilc.pace)
    pace_basis: str = "none"
    # the fit's ridge on the non-constant terms (>= 0, in units of rate^2:
    # slopes need a spread of the window's rates of about its square root;
    # rate2's four terms from five trials wanted 0.1 in the second-order
    # example)
    pace_ridge: float = DEFAULT_PACE_RIDGE

    def __setattr__(self, name: str, value: Any) -> None:
        """``law`` may be set by name: the law's variant with its defaults (the
        variant already there when it is that law, its settings kept)."""
        if name == "law" and isinstance(value, str):
            current = self.__dict__.get("law")
            if getattr(current, "name", None) != value:
                value = laws.law_variant(value)
            else:
                value = current
        super().__setattr__(name, value)

    def validate(
        self,
        block: str = "ilc",
        desired_period_s: float | None = None,
        signal: str | None = None,
    ) -> None:
        """Every rule of these fields; ConfigError naming ``block.FIELD``.

        Args:
            block: the block's name in messages (``ilc``).
            desired_period_s: Td, when known: the grid must be well below it.
            signal: the learning signal ('error', 'force'): the law must learn
                from it.
        """
        _check_choice(f"{block}.method", self.method, METHODS)
        _check_choice(f"{block}.pace_basis", self.pace_basis, tuple(PACE_BASES))
        if not _is_number(self.pace_ridge) or self.pace_ridge < 0:
            raise ConfigError(
                f"{block}.pace_ridge must be finite and >= 0, got {self.pace_ridge!r}"
            )
        _check_integer(f"{block}.phase_harmonics", self.phase_harmonics, 1, 50)
        if (
            not _is_number(self.grid_step_s)
            or not MIN_GRID_STEP_S <= self.grid_step_s <= MAX_TIME_S
        ):
            raise ConfigError(
                f"{block}.grid_step_s must be in [{MIN_GRID_STEP_S:g}, {MAX_TIME_S:g}] "
                f"s, got {self.grid_step_s!r}"
            )
        for name in ("derivative_filter_cutoff_hz", "q_filter_cutoff_hz"):
            value = getattr(self, name)
            if value == 0:  # off
                continue
            try:
                check_filter_cutoff(value, self.grid_step_s)
            except (ValueError, TypeError) as error:
                raise ConfigError(f"{block}.{name}: {error}, or 0 (off)") from None
        _check_integer(f"{block}.memory_m", self.memory_m, 0, MAX_MEMORY)
        rates = list(self.learning_rates)
        if len(rates) != self.memory_m + 1:
            raise ConfigError(
                f"{block}.learning_rates (beta) must have m + 1 = "
                f"{self.memory_m + 1} entries ({block}.memory_m is {self.memory_m}), "
                f"got {len(rates)}"
            )
        if any(not _is_number(b) or b < 0 for b in rates):
            raise ConfigError(
                f"{block}.learning_rates (beta) must be finite and >= 0, got "
                f"{_short(rates)}"
            )
        variant = laws.law_variant(self.law, f"{block}.law")
        if signal is not None:
            _check_choice(f"{block}.law", variant.name, laws_for(signal))
        variant.validate(f"{block}.law", self.grid_step_s)
        if self.phase_harmonics != DEFAULT_PHASE_HARMONICS and self.method != "phase":
            raise ConfigError(
                f"{block}.phase_harmonics would be ignored: {block}.method is "
                f"{self.method!r}, not 'phase' (only phase fits harmonics); remove "
                "it or change that setting"
            )
        if self.pace_ridge != DEFAULT_PACE_RIDGE and self.pace_basis == "none":
            raise ConfigError(
                f"{block}.pace_ridge would be ignored: {block}.pace_basis is 'none'; "
                "remove it or change that setting"
            )
        if desired_period_s is not None and self.grid_step_s >= desired_period_s / 2:
            raise ConfigError(
                f"{block}.grid_step_s must be well below Td (the desired period, "
                f"{desired_period_s:g} s), got {self.grid_step_s:g}"
            )

    @property
    def law_name(self) -> str:
        """The law's registry name (``d-type``, ``norm-optimal``, ...)."""
        name: str = laws.law_variant(self.law).name
        return name

    @property
    def model_based(self) -> bool:
        """Whether the law learns with a model (LawContext.model)."""
        return "model" in laws.LAWS[self.law_name].needs

    def filter_cutoffs(self) -> tuple[float | None, float | None]:
        """(derivative filter, Q-filter) cutoffs for the core; None when off."""
        return (
            self.derivative_filter_cutoff_hz or None,
            self.q_filter_cutoff_hz or None,
        )

    def alignment(self) -> Any:
        """The method's alignment (the phase method with phase_harmonics)."""
        if self.method == "phase":
            return PhaseAlignment(harmonics=self.phase_harmonics)
        return make_alignment(self.method)

    def law_context(self, **simulation: Any) -> LawContext:
        """What the law is built from: the learning rates and the derivative
        filter, and ``simulation``'s model matrices and learning model
        (LawContext's fields)."""
        return LawContext(
            tuple(float(b) for b in self.learning_rates),
            self.filter_cutoffs()[0],
            **simulation,
        )


# ilc.law is typed by the registered variants (register_law keeps it so)
laws.LAW_VARIANTS.type_field(
    next(f for f in dataclasses.fields(IlcConfig) if f.name == "law")
)


def make_ilc(
    config: IlcConfig,
    desired_period_s: float,
    context: LawContext,
    signal: str | None = None,
) -> PeriodVaryingILC:
    """Grid + alignment + law + Q-filter + pace basis: the ILC ``config``
    describes, for a task of period ``desired_period_s`` (Td), its law built
    from ``context``. ValueError (a ConfigError) naming the field."""
    try:
        law = laws.make_law(config.law, context, signal)
    except ConfigError:
        raise
    except ValueError as error:  # the core's verdict on this field
        raise ConfigError(f"ilc.law: {_short(error)}") from None
    pace = None if config.pace_basis == "none" else pace_basis(config.pace_basis)
    return PeriodVaryingILC(
        LearningGrid.from_step(desired_period_s, config.grid_step_s),
        config.alignment(),
        law,
        config.filter_cutoffs()[1],
        pace,
        config.pace_ridge,
    )


# ---- checks ----------------------------------------------------------------------
def _is_number(value: Any) -> bool:
    return (
        isinstance(value, (int, float, np.floating, np.integer))
        and not isinstance(value, bool)
        and bool(np.isfinite(value))
    )


def _short(value: Any, limit: int = 120) -> str:
    text = str(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _check_choice(name: str, value: Any, choices: tuple[str, ...]) -> None:
    if value not in choices:
        raise ConfigError(
            f"unknown {name} {_short(repr(value))}; choose one of {', '.join(choices)}"
        )


def _check_integer(name: str, value: Any, low: int, high: int) -> None:
    if (
        not isinstance(value, (int, np.integer))
        or isinstance(value, bool)
        or not low <= value <= high
    ):
        raise ConfigError(
            f"{name} must be an integer in [{low}, {high}], got {_short(repr(value))}"
        )
