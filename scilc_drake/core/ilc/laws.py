"""The learning laws, their scenario variants and their one registry ``LAWS``
(the protocol the laws meet, :class:`Law`, is the learner's:
:mod:`scilc_drake.core.ilc.learning`).

A law turns trial k's aligned learning signal z_k into its learning term L_k of

    u_{i+1}(sigma) = Phi{u_i}(sigma) + sum_{j=0}^{m} beta_j L_{i-j}(sigma)   eq. (23)

and says what bound (24) becomes for it. A scenario's (and ``scilc learn``'s)
``ilc.law`` is one *variant*, a small dataclass carrying only that law's own
settings, written as a tagged YAML value (``law: !NormOptimal
{input_change_weight: 0.05}``; the short form ``law: norm-optimal`` is the
variant with its defaults). A variant builds its law from a
:class:`LawContext` (the learning rates and what the simulation knows: its
model matrices, its learning model). A new law is its class and its variant
(here or in a file of its own) plus one :func:`register_law` line.
"""

from dataclasses import dataclass, field
from typing import ClassVar, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from scilc_drake.core.ilc.learning import (
    Law,
    convergence_bound,
    grid_derivative,
)
from scilc_drake.core.ilc.learning import check_learning_rates as _check_learning_rates
from scilc_drake.core.ilc.mapping import LearningGrid
from scilc_drake.core.ilc.mapping import as_2d as _as_2d
from scilc_drake.core.ilc.model_laws import (
    Gradient,
    Inverse,
    LearningModel,
    NormOptimal,
)
from scilc_drake.core.typed import VariantRegistry

# What a law learns from: "error" (y_d - y, output tracking: Simulation I, any
# Drake system) or "force" (the filtered interaction force F'_h: Simulation II).
LEARNING_SIGNALS = ("error", "force")
# The model matrices a law may need, as LawContext names them.
MODEL_MATRICES = ("human_stiffness", "impedance_stiffness", "impedance_damping")
# The model-based laws need LawContext.model (a LearningModel).
MODEL_BASED = ("model",)


@dataclass(frozen=True)
class LawContext:
    """What a law is built from besides its own settings (a scenario or
    ``scilc learn``'s folder fills it). Matrices are (dim x dim)."""

    learning_rates: tuple[float, ...]
    derivative_filter_cutoff: float | None = None
    human_stiffness: np.ndarray | None = None  # Kh as the learner believes it
    impedance_stiffness: np.ndarray | None = None  # Kp of eq. (7)
    impedance_damping: np.ndarray | None = None  # Kv of eq. (7)
    # the model-based laws' learning model (core.ilc.model_laws), nominal: a
    # variant's model_gain_factor scales it
    model: LearningModel | None = None


class LawVariant(Protocol):
    """A law's scenario variant: its own settings, its checks, its law."""

    name: ClassVar[str]

    def validate(self, block: str, grid_step_s: float) -> None: ...

    def build(self, context: LawContext) -> Law: ...


@dataclass(frozen=True)
class DTypeLaw:
    """The D-type law of eq. (23) (Simulation I) and eq. (27) (Simulation II).

    Learning term L_k(sigma) = Gamma dz_k/dsigma, with z_k trial k's learning signal
    on the grid: the output error e* = y_d - y in eq. (23); the filtered force F'_h
    in eq. (27).

    Args:
        learning_rates: beta_0 .. beta_m (m = len - 1).
        gain: Gamma, a (dim x dim) learning gain; identity when None (the paper).
        derivative_filter_cutoff: optional Q-filter cutoff for the derivative, see
            :func:`grid_derivative`. None (the paper) differentiates unfiltered.
    """

    learning_rates: tuple[float, ...]
    gain: NDArray[np.float64] | None = None
    derivative_filter_cutoff: float | None = None
    name: str = field(default="d-type")

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "learning_rates", _check_learning_rates(self.learning_rates)
        )

    @property
    def memory(self) -> int:
        """m: the law uses the last m + 1 trials."""
        return len(self.learning_rates) - 1

    def learning_term(
        self,
        grid: LearningGrid,
        aligned_signal: NDArray[np.float64],
        valid: NDArray[np.bool_],
        grid_rate: NDArray[np.float64] | float,
    ) -> NDArray[np.float64]:
        derivative = grid_derivative(
            grid, aligned_signal, valid, self.derivative_filter_cutoff
        )
        if self.gain is None:
            return derivative
        term: NDArray[np.float64] = derivative @ np.atleast_2d(self.gain).T
        return term

    def bound(self, CB: ArrayLike) -> float:
        """Bound (24) with Gamma C B in place of C B."""
        CB = np.atleast_2d(np.asarray(CB, dtype=float))
        gain = np.eye(CB.shape[0]) if self.gain is None else np.atleast_2d(self.gain)
        return convergence_bound(self.learning_rates, gain @ CB)


@dataclass(frozen=True)
class ImpedanceInverseLaw:
    """The project's law for Simulation II: learn e' itself, inverted from eq. (13).

    Eq. (13) says Kv dF'_h/dt + (Kp + Kh) F'_h = Kh e', with e' = X_h - X_r. So the
    trial's measured F'_h gives e' exactly (for a known Kh):

        L_k = Kh^-1 (Kv dF'_h/dt + (Kp + Kh) F'_h),     dF'_h/dt = (dsigma/dt) dF'_h/dsigma

    and X_r(i+1) = Phi{X_r(i)} + sum_j beta_j L_{i-j}. It is eq. (23)'s D-type law
    with the learning gain Gamma = Kh^-1 Kv (plus a proportional term that cancels
    the drift A of eq. 14), so bound (24) applies with Gamma C B = Kh_model^-1 Kh,
    which is I when the model stiffness is right. Equivalently
    L = Kh^-1 F_h + (X - X_r): the human's target, estimated from the force.

    Args:
        learning_rates: beta_0 .. beta_m.
        human_stiffness: Kh as the learner believes it (dim x dim).
        impedance_stiffness: Kp of the impedance model (7).
        impedance_damping: Kv of the impedance model (7).
        derivative_filter_cutoff: optional Q-filter, see :func:`grid_derivative`.
    """

    learning_rates: tuple[float, ...]
    # array-likes, held as (dim x dim) float arrays (__post_init__)
    human_stiffness: NDArray[np.float64]
    impedance_stiffness: NDArray[np.float64]
    impedance_damping: NDArray[np.float64]
    derivative_filter_cutoff: float | None = None
    name: str = field(default="impedance-inverse")

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "learning_rates", _check_learning_rates(self.learning_rates)
        )
        for label in ("human_stiffness", "impedance_stiffness", "impedance_damping"):
            object.__setattr__(
                self, label, np.atleast_2d(np.asarray(getattr(self, label), float))
            )

    @property
    def memory(self) -> int:
        return len(self.learning_rates) - 1

    def learning_term(
        self,
        grid: LearningGrid,
        aligned_signal: NDArray[np.float64],
        valid: NDArray[np.bool_],
        grid_rate: NDArray[np.float64] | float,
    ) -> NDArray[np.float64]:
        values, was_1d = _as_2d(aligned_signal)
        rate = grid_derivative(grid, values, valid, self.derivative_filter_cutoff)
        rate = rate * grid_rate  # dF'/dt = (dsigma/dt) dF'/dsigma
        Kh, Kp, Kv = (
            self.human_stiffness,
            self.impedance_stiffness,
            self.impedance_damping,
        )
        # eq. (13) solved for e': e' = Kh^-1 (Kv dF'/dt + (Kp + Kh) F')
        combined = rate @ Kv.T + values @ (Kp + Kh).T
        term: NDArray[np.float64] = np.linalg.solve(Kh, combined.T).T
        term[~np.asarray(valid, bool)] = 0.0
        return term[:, 0] if was_1d else term

    def bound(self, CB: ArrayLike) -> float:
        """Bound (24) with Gamma C B, Gamma = Kh_model^-1 Kv."""
        gain = np.linalg.solve(self.human_stiffness, self.impedance_damping)
        return convergence_bound(self.learning_rates, gain @ np.atleast_2d(CB))


# ---- the variants: what a scenario's ilc.law holds ---------------------------------
class _DTypeVariant:
    """What d-type and eq27 share: no settings of their own, the D-type law
    (not in the union itself: each subclass is its own tag)."""

    def validate(self, block: str, grid_step_s: float) -> None:
        """Nothing of its own to check."""

    def build(self, context: LawContext) -> Law:
        return DTypeLaw(
            context.learning_rates,
            derivative_filter_cutoff=context.derivative_filter_cutoff,
        )


@dataclass
class DType(_DTypeVariant):
    """eq. (23): L = d e / d sigma, the output error's derivative (Simulation I)."""

    name: ClassVar[str] = "d-type"


@dataclass
class Eq27(_DTypeVariant):  # a sibling of DType, not a subclass: each its own tag
    """eq. (27) as printed: the D-type law on the filtered force F'_h."""

    name: ClassVar[str] = "eq27"


@dataclass
class ImpedanceInverse:
    """eq. (13) solved for e': the human's target from the force (recommended)."""

    name: ClassVar[str] = "impedance-inverse"

    def validate(self, block: str, grid_step_s: float) -> None:
        """Nothing of its own to check."""

    def build(self, context: LawContext) -> Law:
        Kh, Kp, Kv = (
            context.human_stiffness,
            context.impedance_stiffness,
            context.impedance_damping,
        )
        if Kh is None or Kp is None or Kv is None:
            raise ValueError(f"law {self.name} needs {', '.join(MODEL_MATRICES)}")
        return ImpedanceInverseLaw(
            context.learning_rates,
            Kh,
            Kp,
            Kv,
            derivative_filter_cutoff=context.derivative_filter_cutoff,
        )


@dataclass(frozen=True)
class LawEntry:
    """One registry line: the law's variant and where it applies."""

    variant: type[LawVariant]  # the scenario variant (a dataclass)
    signals: tuple[str, ...]  # the learning signals it is for (LEARNING_SIGNALS)
    needs: tuple[str, ...] = ()  # the LawContext fields it needs
    summary: str = ""


@dataclass
class LawNotTagged:
    """An ``ilc.law`` mapping without a tag: refused (give !DType {}, ...)."""


# The laws, by the name scenarios, sweeps and command lines give; the name is
# the variant's ``name``. A new law: its class, its variant, one register_law.
LAWS: dict[str, LawEntry] = {}
# the variants, for the typed field ilc.law (config.IlcConfig)
LAW_VARIANTS = VariantRegistry("law", LawNotTagged)


def register_law(entry: LawEntry) -> None:
    """Add a law to the registry, under its variant's name; the scenarios'
    ``ilc.law`` then loads it by its tag (``!ClassName {...}``) or its name."""
    name = entry.variant.name
    if name in LAWS and LAWS[name].variant is not entry.variant:
        raise ValueError(f"law {name!r} is registered already")
    LAW_VARIANTS.register(entry.variant)
    LAWS[name] = entry


for _entry in (
    LawEntry(DType, ("error",), summary="eq. (23): L = d e / d sigma"),
    LawEntry(ImpedanceInverse, ("force",), needs=MODEL_MATRICES,
             summary="eq. (13) solved for e' (recommended)"),
    LawEntry(Eq27, ("force",),
             summary="eq. (27) as printed: the D-type law on F'_h (the class of d-type)"),
    LawEntry(NormOptimal, LEARNING_SIGNALS, needs=MODEL_BASED,
             summary="argmin ||z - M v||^2 + w sigma^2 ||v||^2 on the trial's model"),
    LawEntry(Gradient, LEARNING_SIGNALS, needs=MODEL_BASED,
             summary="(step / sigma^2) M^T z on the trial's model"),
    LawEntry(Inverse, LEARNING_SIGNALS, needs=MODEL_BASED,
             summary="Q(M^-1 z): the trial's model inverted, then a low-pass"),
):  # fmt: skip
    register_law(_entry)

# the laws a model makes (scenarios give them the model they know)
MODEL_BASED_LAWS = tuple(n for n, e in LAWS.items() if "model" in e.needs)


def unregister_law(name: str) -> None:
    """Remove law ``name`` from the registry (one a test or an experiment added)."""
    LAWS.pop(name, None)
    LAW_VARIANTS.unregister(name)


def laws_for(signal: str) -> tuple[str, ...]:
    """The names of the laws that learn from ``signal`` ("error" or "force")."""
    if signal not in LEARNING_SIGNALS:
        raise ValueError(f"signal must be one of {', '.join(LEARNING_SIGNALS)}")
    return tuple(name for name, entry in LAWS.items() if signal in entry.signals)


def law_variant(choice: object, block: str = "ilc.law") -> LawVariant:
    """The variant ``choice`` names: a law's name (its defaults), or a
    variant itself (returned as it is); ConfigError naming ``block``."""
    variant: LawVariant = LAW_VARIANTS.variant(choice, block)
    return variant


def make_law(choice: object, context: LawContext, signal: str | None = None) -> Law:
    """The law ``choice`` (a name, or a variant with its settings) built from
    ``context``; ValueError naming what is wrong (an unknown name, a law for
    another signal, a missing model matrix)."""
    choices = laws_for(signal) if signal is not None else tuple(LAWS)
    if isinstance(choice, str) and choice not in choices:
        raise ValueError(f"law must be one of {', '.join(choices)}, got {choice!r}")
    variant = law_variant(choice)
    name = variant.name
    if name not in choices:
        raise ValueError(f"law must be one of {', '.join(choices)}, got {name!r}")
    missing = [m for m in LAWS[name].needs if getattr(context, m) is None]
    if missing:
        raise ValueError(f"law {name} needs {', '.join(missing)}")
    return variant.build(context)
