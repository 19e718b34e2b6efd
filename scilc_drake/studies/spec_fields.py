"""The fields a study spec sets or sweeps: a field's type in the scenario (a
dotted path or a flat name), a value checked against that type, and an axis's
values (a list, ``range`` or ``linspace``) counted before they are made."""

from __future__ import annotations

import dataclasses
import types
import typing

import numpy as np

from scilc_drake.core.yaml_safety import shorten
from scilc_drake.studies.spec import INT64, SweepError


def _field_types(schema) -> dict:
    if not dataclasses.is_dataclass(schema) and hasattr(schema, "__fields__"):
        return {f.name: f.type for f in schema.__fields__}  # a Drake struct
    if _variants(schema):  # a tagged field: the fields of all its variants
        types: dict = {}
        for variant in _variants(schema):
            hints = _field_types(variant)
            own = {f.name: hints[f.name] for f in dataclasses.fields(variant)}
            types = {**own, **types}
        return types
    hints = typing.get_type_hints(schema)
    for item in dataclasses.fields(schema):  # a variant field is typed at run time
        if not isinstance(item.type, str) and item.type is not object:
            hints[item.name] = item.type
    return hints


def _variants(kind) -> list:
    """The dataclasses a Union (or Optional) field may hold."""
    if typing.get_origin(kind) not in (typing.Union, types.UnionType):
        return []
    return [a for a in typing.get_args(kind) if dataclasses.is_dataclass(a)]


def _has_fields(kind) -> bool:
    return (
        dataclasses.is_dataclass(kind)
        or hasattr(kind, "__fields__")
        or bool(_variants(kind))
    )


def _field_type(simulation: str, name: str):
    """(the type of field ``name``, None) or (None, why not; '' at the top)."""
    from scilc_drake.experiments.scenario_fields import switch_field_type
    from scilc_drake.experiments.scenario_files import SIMULATIONS
    from scilc_drake.experiments.scenario_layout import field_path

    dotted = field_path(simulation, name)
    switch = switch_field_type(dotted)
    if switch is not None:  # a disturbance's switch, the listed periods of 0.4
        return switch, None
    parts = dotted.split(".")
    current = SIMULATIONS[simulation]
    for depth, part in enumerate(parts):
        if depth and not _has_fields(current):
            return None, f"{name!r}: {'.'.join(parts[:depth])} has no fields"
        fields = _field_types(current)
        if part not in fields:
            if not depth:
                return None, ""
            return None, f"{name!r}: {'.'.join(parts[:depth])} has no field {part!r}"
        current = fields[part]
    return current, None


def resolve_field(simulation: str, name: str):
    """The type of field ``name`` of ``simulation``'s scenario: a dotted path
    (``ilc.method``) or a flat name of scilc 0.3 (``method``; FLAT_NAMES)."""
    from scilc_drake.experiments.scenario_files import SIMULATIONS

    kind, why = _field_type(simulation, name)
    if kind is not None:
        return kind
    if why:
        raise SweepError(why)
    others = [
        other
        for other in SIMULATIONS
        if other != simulation and _field_type(other, name)[0] is not None
    ]
    if others:
        raise SweepError(f"{name!r} is a field of {others[0]}, not of {simulation}")
    raise SweepError(
        f"{name!r} is not a field of the {simulation} scenario "
        f"(scilc show-scenario {simulation} lists them)"
    )


def normalize_value(name: str, kind, value):
    """``value`` checked against the field's type (and a float field's int made
    a float, so 10 and 10.0 are the same cell); SweepError otherwise."""

    def wrong(expected):
        return SweepError(f"{name}: {shorten(repr(value), 60)} is not {expected}")

    if kind is bool:
        if not isinstance(value, bool):
            raise wrong("true or false")
        return value
    if kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise wrong("an integer")
        if not -INT64 <= value < INT64:
            raise SweepError(
                f"{name}: {shorten(str(value), 40)} is out of range "
                "(integers are 64-bit: within +-9.2e18)"
            )
        return value
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise wrong("a number")
        try:
            return float(value)
        except OverflowError:
            raise wrong("a float (it is too large)") from None
    if kind is str or _variants(kind):  # a variant field: by its name
        if not isinstance(value, str):
            raise wrong("a string")
        return value
    origin = typing.get_origin(kind)
    if origin is list:
        (item,) = typing.get_args(kind)
        if not isinstance(value, list):
            raise wrong("a list")
        return [normalize_value(f"{name}[{k}]", item, v) for k, v in enumerate(value)]
    if origin is dict:
        key_type, item = typing.get_args(kind)
        if not isinstance(value, dict):
            raise wrong("a mapping")
        return {
            normalize_value(name, key_type, k): normalize_value(f"{name}.{k}", item, v)
            for k, v in value.items()
        }
    raise SweepError(
        f"{name}: a whole {getattr(kind, '__name__', kind)} cannot be swept; "
        "sweep its fields (dotted names)"
    )


def axis_form(name: str, given):
    """(the number of values of axis ``name``, a function making them): the
    count is known before any value is made (``range: [0, 1e12]`` is refused
    by its count, not by the memory its list would take)."""
    if isinstance(given, dict):
        if len(given) != 1 or next(iter(given)) not in ("range", "linspace"):
            raise SweepError(
                f"axis {name}: a list of values, {{range: [start, stop(, step)]}} or "
                f"{{linspace: [start, stop, count]}}, got {shorten(repr(given), 80)}"
            )
        ((form, arguments),) = given.items()
        if not isinstance(arguments, list) or not all(
            isinstance(a, int | float) and not isinstance(a, bool) for a in arguments
        ):
            raise SweepError(f"axis {name}: {form} needs a list of numbers")
        if form == "range":
            if len(arguments) not in (2, 3) or not all(
                isinstance(a, int) for a in arguments
            ):
                raise SweepError(
                    f"axis {name}: range needs 2 or 3 integers [start, stop, step]"
                )
            if len(arguments) == 3 and arguments[2] == 0:
                raise SweepError(f"axis {name}: range's step must not be 0")
            start, stop, step = (*arguments, 1) if len(arguments) == 2 else arguments
            # len(range(...)) without the range (it overflows past 2**63)
            count = max(0, -((start - stop) // step))
            return count, lambda: list(range(start, stop, step))
        if len(arguments) != 3 or not isinstance(arguments[2], int) or arguments[2] < 1:
            raise SweepError(
                f"axis {name}: linspace needs [start, stop, count], count >= 1"
            )
        return arguments[2], lambda: [float(v) for v in np.linspace(*arguments)]
    if isinstance(given, list):
        return len(given), lambda: given
    raise SweepError(
        f"axis {name}: expected a list of values, got {shorten(repr(given), 80)}"
    )


def is_named_axis(given) -> bool:
    """A mapping of labels to mappings of fields (``{none: {}, warp: {...}}``)."""
    return (
        isinstance(given, dict)
        and bool(given)
        and all(isinstance(v, dict) for v in given.values())
    )
