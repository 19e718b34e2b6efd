"""A scenario's fields set by name: what the command line's options, a study
spec's axes and :func:`with_fields` change a scenario through.

A name is a dotted path (``ilc.method``), a flat name of scilc 0.3
(:data:`~scilc_drake.experiments.scenario_layout.FLAT_NAMES`) or a name
scilc 0.4 moved; a variant's field is reached through the variant, and a
disturbance is switched on and off by ``disturbances.NAME.enabled``.
"""

import copy
import dataclasses
import typing

from scilc_drake.core.yaml_safety import shorten
from scilc_drake.experiments.checks import ScenarioError
from scilc_drake.experiments.scenario_layout import field_path


def set_field(scenario, name: str, value) -> None:
    """Set field ``name`` (dotted, a flat name of FLAT_NAMES, or a moved name of
    scilc 0.4) to a copy of ``value``.

    A variant's field takes a name (``ilc.law``: ``"norm-optimal"``, its
    defaults, or the variant there kept when it is that law) or a variant; a
    variant's own field is reached through it (``ilc.law.input_change_weight``)
    and refused, naming the variant, when it has no such field. A
    disturbance is turned on or off by ``disturbances.NAME.enabled`` (true:
    its block with its defaults; false: null)."""
    dotted = field_path(scenario.SIMULATION, name)
    parts = dotted.split(".")
    shown = name if dotted == name else f"{name} ({dotted})"
    if len(parts) == 3 and parts[0] == "disturbances" and parts[2] == "enabled":
        _switch_disturbance(scenario, name, parts[1], value)
        return
    if dotted == "periods.listed_s":  # scilc 0.4: listed periods replace the schedule
        scenario.periods.listed_s = copy.deepcopy(value)
        return
    target = scenario
    for depth, part in enumerate(parts):
        # a name that is no field is refused, not set as a new attribute (nor
        # over a method)
        if dataclasses.is_dataclass(target):
            names = {f.name for f in dataclasses.fields(target)}
        else:  # Drake's SimulatorConfig
            names = {f.name for f in getattr(target, "__fields__", ())}
        if part not in names:
            above = ".".join(parts[:depth])
            kind = getattr(type(target), "name", None)
            if kind is not None and depth:  # a variant
                raise ScenarioError(
                    f"{shown}: {above} is {kind!r} (!{type(target).__name__}), "
                    f"which has no field {part}"
                    + (f" (its fields: {', '.join(sorted(names))})" if names else "")
                )
            raise ScenarioError(
                f"unknown scenario field {name!r} ({'.'.join(parts[: depth + 1])} "
                "does not exist)"
            )
        if depth < len(parts) - 1:
            child = getattr(target, part)
            if child is None:  # a disturbance that is off
                block = ".".join(parts[: depth + 1])
                raise ScenarioError(
                    f"{shown}: {block} is off (null); turn it on first "
                    f"({block}.enabled: true, or its block in the scenario)"
                )
            target = child
    setattr(target, parts[-1], copy.deepcopy(value))


def switch_field_type(dotted: str):
    """The type a name that set_field takes but that is no field holds: a
    disturbance's switch (``disturbances.NAME.enabled``: bool) and the listed
    periods of scilc 0.4 (``periods.listed_s``); None for any other name."""
    parts = dotted.split(".")
    if len(parts) == 3 and parts[0] == "disturbances" and parts[2] == "enabled":
        return bool
    if dotted == "periods.listed_s":
        return list[float]
    return None


def _switch_disturbance(scenario, name: str, block: str, value) -> None:
    blocks = getattr(scenario, "disturbances", None)
    fields = {f.name: f for f in dataclasses.fields(blocks)} if blocks else {}
    if block not in fields:
        raise ScenarioError(f"unknown scenario field {name!r}")
    if not isinstance(value, bool):
        raise ScenarioError(f"{name} must be true or false, got {shorten(repr(value))}")
    if not value:
        setattr(blocks, block, None)
    elif getattr(blocks, block) is None:  # its block's class: Optional[X]'s X
        (kind,) = [
            t for t in typing.get_args(fields[block].type) if t is not type(None)
        ]
        setattr(blocks, block, kind())


def with_fields(scenario, settings: dict | None = None, **fields):
    """A copy of ``scenario`` with fields set: ``settings`` by dotted name
    (``{"ilc.method": "phase"}``), ``fields`` by flat name (``iterations=3``).

        with_fields(Sim1Settings(), iterations=3, method="phase")
    """
    scenario = copy.deepcopy(scenario)
    for name, value in {**(settings or {}), **fields}.items():
        set_field(scenario, name, value)
    return scenario
