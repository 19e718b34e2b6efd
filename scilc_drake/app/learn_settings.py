"""A learning folder's settings (``DIR/settings.yaml``): typed, checked, its ILC.

The learning is the scenarios' own ``ilc`` block,
:class:`~scilc_drake.core.ilc.config.IlcConfig` (the law a tagged variant with
its own settings); a folder adds what a robot's trials need: the channels'
names, Td, and the law's model (impedance-inverse's gains, the model-based
laws' impulse response, C B for bound (24)). Every rule of the ``ilc`` block is
the core's (:meth:`IlcConfig.validate`); this module checks only what a folder
adds, and names a field as ``init``'s option when the user gave an option
(:func:`as_options`). Format 2 writes the block; a folder of format 1 (flat
settings: ``law: norm-optimal``, ``input_change_weight: ...``) still opens.

No Drake (a robot PC does not pay for it): the YAML is PyYAML's, the typed
reading the core's (:func:`~scilc_drake.core.typed.from_plain`).
"""

import math
import re
from dataclasses import dataclass, field

import numpy as np
import yaml

from scilc_drake.core.errors import ConfigError, InputError
from scilc_drake.core.files import MEMORY_FRACTION, physical_memory_bytes
from scilc_drake.core.ilc import (
    ALIGNMENTS,
    LAWS,
    MODEL_MATRICES,
    PACE_BASES,
    IlcConfig,
    LearningGrid,
    LearningModel,
    PeriodVaryingILC,
    law_variant,
    make_ilc,
)
from scilc_drake.core.ilc.impulse_response import MAX_TAPS, FirChannel
from scilc_drake.core.typed import TaggedDumper, TaggedLoader, from_plain, to_plain

FORMAT_VERSION = 2
SETTINGS_FILE = "settings.yaml"
SETTINGS_MAX_BYTES = 1 << 20
METHODS = tuple(  # 'phase' needs each trial's phase signal, which trial files lack
    name
    for name, alignment in ALIGNMENTS.items()
    if not getattr(alignment, "needs_phase_signal", False)
)
CHANNEL_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_.-]{0,63}")  # a CSV/npz-safe name
CHANNEL_RULE = "a letter or _, then letters, digits, _ . or -, at most 64 characters"
MAX_GRID_POINTS = 1_000_000
MIN_PERIOD_S, MAX_PERIOD_S = 1e-6, 1e7  # Td: a microsecond to four months
STATE_COPIES = 6  # the two histories (m+1, N, dim), held ~3 times during an add
# the trials a state keeps for `identify` (played grid signal, learning signal)
IDENTIFICATION_TRIALS = 10
# an impulse response's work per trial, N K^2 (the banded solve; ~1 s at 1e10)
# and the copies of its (K, N) band the solve holds
MAX_FIR_WORK = 1e10
FIR_COPIES = 3
# a field of the settings -> the init option that gives it (messages name
# what the user gave)
OPTIONS = {
    "ilc.law.input_change_weight": "--input-change-weight",
    "ilc.law.gradient_step": "--gradient-step",
    "ilc.law.inverse_filter_cutoff_hz": "--inverse-filter-cutoff-hz",
    "ilc.law.model_gain_factor": "--model-gain-factor",
    "ilc.derivative_filter_cutoff_hz": "--filter-cutoff-hz",
    "ilc.learning_rates": "--learning-rates",
    "ilc.grid_step_s": "--grid-step-s",
    "ilc.pace_basis": "--pace-basis",
    "ilc.pace_ridge": "--pace-ridge",
    "ilc.memory_m": "--memory-m",
    "ilc.method": "--method",
    "ilc.law": "--law",
    "desired_period_s": "--desired-period-s",
    "human_stiffness": "--human-stiffness",
    "impedance_stiffness": "--impedance-stiffness",
    "impedance_damping": "--impedance-damping",
    "impulse_response": "--impulse-response",
    "system_CB": "--cb",
    "channels": "--channels",
}
# a dotted field's name anywhere; a plain one (channels, system_CB) only as
# the subject of a sentence, not inside a phrase ("the model has 2 channels")
_FIELD_NAME = re.compile(
    "|".join(
        rf"(?<![\w.-]){re.escape(name)}(?![\w])"
        if "." in name
        else rf"(?:(?<=needs )|(?<![\w.-])(?=\S+(?::| must| needs| is | has | gives| entries))){re.escape(name)}(?![\w.])"
        for name in sorted(OPTIONS, key=len, reverse=True)
    )
)


class LearnError(InputError):
    """Bad input to `scilc learn`: one line, exit 2, the folder untouched."""


def as_options(message: str) -> str:
    """``message`` with each settings field named as init's option
    (``ilc.grid_step_s`` -> ``--grid-step-s``)."""
    return _FIELD_NAME.sub(lambda match: OPTIONS[match.group(0)], message)


def memory_budget() -> float:
    return MEMORY_FRACTION * physical_memory_bytes()


def check_memory(needed: float, what: str) -> None:
    available = memory_budget()
    if needed > available:
        raise LearnError(
            f"{what} needs ~{needed / 1e9:.3g} GB; at most {available / 1e9:.3g} GB "
            "(half this machine's memory) are allowed"
        )


def _is_number(value) -> bool:
    return (
        isinstance(value, int | float)
        and not isinstance(value, bool)
        and math.isfinite(value)
    )


def check_channels(channels) -> list[str]:
    if not isinstance(channels, list) or not channels:
        raise LearnError(f"channels needs at least one name, got {channels!r}")
    for name in channels:
        if not isinstance(name, str) or not CHANNEL_NAME.fullmatch(name):
            raise LearnError(
                f"channels: {name!r} is not a channel name ({CHANNEL_RULE})"
            )
    if "time_s" in channels or len(set(channels)) != len(channels):
        raise LearnError(
            f"channels must be distinct names other than time_s, got {channels!r}"
        )
    return channels


@dataclass
class LearningSettings:
    """What ``scilc learn init`` was given: a folder's ``settings.yaml``."""

    # the format of the file (2: the ilc block)
    format_version: int = FORMAT_VERSION
    # the signal's channels, one name each (a trial file's columns)
    channels: list[str] = field(default_factory=lambda: ["u"])
    # Td, the desired task's period (s)
    desired_period_s: float = 1.0
    # the learning: the scenarios' ilc block (method, law and its own
    # settings, memory, rates, grid, filters, pace basis)
    ilc: IlcConfig = field(default_factory=IlcConfig)
    # impedance-inverse's model: the diagonals of K_h, K_p, K_v (one per channel)
    human_stiffness: list[float] | None = None
    impedance_stiffness: list[float] | None = None
    impedance_damping: list[float] | None = None
    # the model-based laws' model: an impulse response per channel on the grid
    impulse_response: list[list[float]] | None = None
    # C B, one per channel, for bound (24) (none: no bound)
    system_CB: list[float] | None = None

    @property
    def grid(self) -> LearningGrid:
        return LearningGrid.from_step(
            float(self.desired_period_s), float(self.ilc.grid_step_s)
        )

    def validate(self) -> PeriodVaryingILC:
        """Every rule, sizes before any allocation (the core's for the ilc
        block); LearnError naming the field; the learner they make."""
        n = len(check_channels(self.channels))
        td = self.desired_period_s
        if not _is_number(td) or not MIN_PERIOD_S <= td <= MAX_PERIOD_S:
            raise LearnError(
                f"desired_period_s must be between {MIN_PERIOD_S:g} and "
                f"{MAX_PERIOD_S:g} s, got {td!r}"
            )
        try:
            self.ilc.validate("ilc", td)
        except ConfigError as error:
            raise LearnError(str(error)) from None
        if self.ilc.method not in METHODS:
            raise LearnError(
                f"ilc.method must be one of {', '.join(METHODS)} (a trial file has "
                f"no phase signal), got {self.ilc.method!r}"
            )
        if td / self.ilc.grid_step_s > MAX_GRID_POINTS:
            raise LearnError("ilc.grid_step_s gives more than a million grid points")
        grid = self.grid  # no array yet
        rates = len(self.ilc.learning_rates)
        terms = PACE_BASES[self.ilc.pace_basis].size
        check_memory(
            8.0
            * grid.num_points
            * n
            * (rates * STATE_COPIES * (1 + terms) + 4 * IDENTIFICATION_TRIALS),
            f"the learning state ({grid.num_points:,} grid points x {n} channel(s) x "
            f"{rates} learning rates"
            + (f" x {terms} pace terms" if terms > 1 else "")
            + f", and {IDENTIFICATION_TRIALS} trials kept for identify)",
        )
        self._check_model(n, grid)
        if self.system_CB is not None:
            cb = self.system_CB
            if not isinstance(cb, list) or len(cb) != n or not all(map(_is_number, cb)):
                raise LearnError(
                    f"system_CB needs 1 or {n} values" if n > 1 else
                    "system_CB needs 1 value"
                )  # fmt: skip
            if any(v == 0 for v in cb):
                # C B = 0: u does not reach dy/dt, the D-type law (23) cannot
                # learn (its bound (24) would be 1 whatever the rates)
                raise LearnError(
                    "system_CB entries must be nonzero (C B = 0: the input does not "
                    "reach the output's derivative, so the law cannot learn)"
                )
        try:
            return self.make_ilc()
        except (ValueError, TypeError, np.linalg.LinAlgError) as error:
            text = (
                getattr(error, "strerror", None) or str(error) or type(error).__name__
            )
            raise LearnError(" ".join(str(text).split())[:200]) from None

    def _check_model(self, n: int, grid: LearningGrid) -> None:
        """The law's model: impedance-inverse's three gains, a model-based
        law's impulse response; refused for a law that does not use it."""
        name = self.ilc.law_name
        needs = LAWS[name].needs
        for matrix in MODEL_MATRICES:
            values = getattr(self, matrix)
            if matrix not in needs:
                if values is not None:
                    raise LearnError(f"{matrix} is for ilc.law impedance-inverse")
                continue
            if values is None:
                raise LearnError(f"ilc.law impedance-inverse needs {matrix}")
            if (
                not isinstance(values, list)
                or len(values) != n
                or not all(_is_number(v) and v > 0 for v in values)
            ):
                raise LearnError(f"{matrix} needs {n} positive values")
        response = self.impulse_response
        if "model" not in needs:
            if response is not None:
                raise LearnError(
                    "impulse_response is for the model-based laws (norm-optimal, "
                    "gradient, inverse); drop it"
                )
            return
        if response is None:
            raise LearnError(
                f"ilc.law {name} needs impulse_response FILE (the model; 'scilc "
                "learn identify' fits one to a folder's trials)"
            )
        if (
            not isinstance(response, list)
            or len(response) != n
            or not all(
                isinstance(taps, list)
                and 1 <= len(taps) <= MAX_TAPS
                and all(_is_number(h) for h in taps)
                for taps in response
            )
        ):
            raise LearnError(
                f"the impulse response needs {n} channel(s) of 1 to {MAX_TAPS} finite "
                "numbers"
            )
        taps = max(len(t) for t in response)
        check_memory(
            8.0 * taps * grid.num_points * FIR_COPIES,
            f"the norm-optimal law's banded normal equations ({taps} taps x "
            f"{grid.num_points:,} grid points)",
        )
        if grid.num_points * taps**2 > MAX_FIR_WORK:
            raise LearnError(
                f"an impulse response of {taps} taps on {grid.num_points:,} grid "
                f"points costs N K^2 = {grid.num_points * taps**2:.3g} operations per "
                f"trial (at most {MAX_FIR_WORK:.0e}): use fewer taps or a coarser grid"
            )

    def learning_model(self) -> LearningModel | None:
        if self.impulse_response is None:
            return None
        return LearningModel(
            tuple(
                FirChannel(taps, self.ilc.grid_step_s) for taps in self.impulse_response
            )
        )

    def make_ilc(self) -> PeriodVaryingILC:
        """The folder's ILC: the core's make_ilc of its ilc block, the law built
        with the folder's model (gains, impulse response)."""
        matrices = {
            name: np.diag(getattr(self, name))
            for name in MODEL_MATRICES
            if getattr(self, name) is not None
        }
        context = self.ilc.law_context(**matrices, model=self.learning_model())
        return make_ilc(self.ilc, float(self.desired_period_s), context)

    def bound(self) -> float | None:
        """Bound (24) with the folder's C B (None without one, or for a law it
        does not describe)."""
        if self.system_CB is None:
            return None
        bound = float(self.make_ilc().law.bound(np.diag(self.system_CB)))
        return bound if math.isfinite(bound) else None


# ---- the file --------------------------------------------------------------------
def settings_text(settings: LearningSettings) -> str:
    """``settings.yaml``'s text (format 2; fields that are None left out)."""
    plain = {k: v for k, v in to_plain(settings).items() if v is not None}
    return yaml.dump(plain, Dumper=TaggedDumper, sort_keys=False)


def parse_settings(data: dict, label: str) -> LearningSettings:
    """A settings mapping read from a folder (format 1 or 2) as typed
    settings; LearnError naming the field. Not validated (the caller does)."""
    version = data.get("format_version")
    if not isinstance(version, int) or isinstance(version, bool):
        raise LearnError(f"{label}: format_version must be an integer, got {version!r}")
    if version == 1:
        data = _from_format_1(data, label)
    try:
        return from_plain(LearningSettings, data, "settings")
    except ConfigError as error:
        raise LearnError(str(error).removeprefix("settings.")) from None


def load_settings_text(text: str, label: str) -> dict:
    """The mapping of a settings file's text (tags kept as ``_tag``)."""
    try:
        data = yaml.load(text, Loader=TaggedLoader)  # noqa: S506 (a safe loader)
    except yaml.YAMLError as error:
        raise LearnError(" ".join(str(error).split())[:200]) from None
    if not isinstance(data, dict):
        raise LearnError(f"{label} is not a settings mapping")
    return data


# format 1's law settings, by law
_FORMAT_1_LAW_FIELDS = (
    "input_change_weight",
    "gradient_step",
    "inverse_filter_cutoff_hz",
)
_FORMAT_1_KEYS = {
    "format_version", "desired_period_s", "grid_step_s", "learning_rates",
    "memory_m", "method", "law", "channels", "filter_cutoff_hz", "system_CB",
    "pace_basis", "pace_ridge", "impulse_response", *MODEL_MATRICES,
    *_FORMAT_1_LAW_FIELDS,
}  # fmt: skip


def _from_format_1(data: dict, label: str) -> dict:
    """Format 1 (flat) as format 2's mapping: the ilc block, the law's own
    settings in its variant."""
    unknown = sorted(set(data) - _FORMAT_1_KEYS, key=str)
    if unknown:
        raise LearnError(f"{label} has an unknown field {unknown[0]!r}")
    name = data.get("law")
    if not isinstance(name, str) or name not in LAWS:
        raise LearnError(f"ilc.law must be one of {', '.join(LAWS)}, got {name!r}")
    variant = type(law_variant(name))
    own = [f for f in _FORMAT_1_LAW_FIELDS if data.get(f) is not None]
    law = {"_tag": f"!{variant.__name__}"}
    for key in own:
        if key not in {f.name for f in variant.__dataclass_fields__.values()}:
            raise LearnError(f"ilc.law.{key} is not for ilc.law {name}")
        law[key] = data[key]
    rates = data.get("learning_rates")
    ilc = {
        "method": data.get("method"),
        "law": law,
        "memory_m": data.get(
            "memory_m", len(rates) - 1 if isinstance(rates, list) else 0
        ),
        "learning_rates": rates,
        "grid_step_s": data.get("grid_step_s"),
        "derivative_filter_cutoff_hz": data.get("filter_cutoff_hz") or 0.0,
        "pace_basis": data.get("pace_basis", "none"),  # absent: before it existed
    }
    if "pace_ridge" in data:
        ilc["pace_ridge"] = data["pace_ridge"]
    converted = {
        "format_version": FORMAT_VERSION,
        "channels": data.get("channels"),
        "desired_period_s": data.get("desired_period_s"),
        "ilc": ilc,
    }
    for key in (*MODEL_MATRICES, "impulse_response", "system_CB"):
        if data.get(key) is not None:
            converted[key] = data[key]
    return converted
