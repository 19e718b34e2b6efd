"""A study spec: the cells every study command runs (``scilc sweep``,
``reproduce``, ``robustness``), read from YAML and checked before any runs.

A spec names a simulation, an optional base scenario, fields fixed for every
cell (``set``) and axes crossed into cells (each cell is one run)::

    simulation: sim1                      # or sim2
    scenario: scenarios/paper_sim1.yaml   # optional; the defaults otherwise
    set: {iterations: 30}                 # optional
    axes:
      method: [stretch, zero-fill]
      variation: [speed, truncation]
      seed: {range: [0, 100]}             # 0, 1, ..., 99 ({linspace: [a, b, n]} too)
      disturbance:                        # a named axis: each value sets fields
        none: {}
        warp 0.3: {variation: warp, warp_size: 0.3}

Fields are the scenario's (``scilc show-scenario``), nested ones dotted
(``force_sensor.noise_std_n``). A study of several simulations has ``parts``
instead: each part is such a spec (simulation, scenario, set, axes) of its
own, its name the value of the axis ``part_axis``; the parts' cells follow
each other. Beside the cells a spec may say:

- ``run``: each cell's name, from its values (``"sim1_{method}_{variation}"``;
  a value is shortened to a folder-safe slug, :func:`slug`); a study command
  writes each run to a folder of that name;
- ``metrics``: the columns of its runs table (names in
  :data:`scilc_drake.core.metrics.METRICS`; the report's own, RUN_METRICS,
  are added after them when missing), ``summary``: the fields of a
  run's summary.json copied to it (``bound_24``);
- ``report``: its report's template and tables; ``files``: the figures and
  other files drawn from its runs (:mod:`scilc_drake.studies.artifacts`);
- ``shared``: anything, not read (a place for YAML anchors the parts share).

:meth:`StudySpec.narrowed` makes a spec smaller (``--only AXIS=VALUES``,
``--iterations N``).
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import itertools
import json
import math
import re
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from scilc_drake.core.errors import InputError
from scilc_drake.core.metrics import METRICS, RUN_METRICS
from scilc_drake.core.yaml_safety import shorten

PART_KEYS = ("simulation", "scenario", "set", "axes", "run", "cost")
SPEC_KEYS = ("simulation", "scenario", "set", "axes", "keep_trajectories")
STUDY_KEYS = (*SPEC_KEYS, "parts", "part_axis", "run", "metrics", "summary",
              "report", "files", "shared")  # fmt: skip
MAX_CELLS = 100_000  # cells in one sweep (counted before any is made)
INT64 = 2**63  # integers in a spec: in [-2**63, 2**63) (the tables' int64)
# the relative time of one iteration, to run the longest cells first
ITERATION_COST = {"sim1": 1.0, "sim2": 5.0}
RUN_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._+-]{0,199}")


class SweepError(InputError):
    """A spec or an output folder the study cannot use (one line, for the user)."""


StudyError = SweepError


def slug(value) -> str:
    """A value as it goes in a run's folder name: the text before ' (', ' + '
    and spaces made '_', dots dropped ('warp 0.3 + online phase' ->
    'warp_03_online_phase')."""
    text = value if isinstance(value, str) else json.dumps(value)
    return (
        text.split(" (")[0]
        .replace(" + ", "_")
        .replace(" ", "_")
        .replace(".", "")
        .replace(",", "_")
    )


# ---- the spec ------------------------------------------------------------------------
@dataclass
class Part:
    """One simulation's cells: a base scenario, ``set`` and axes crossed."""

    simulation: str
    base_yaml: str  # the base scenario, every field (relative paths made absolute)
    fixed: dict = field(default_factory=dict)  # 'set'
    axes: dict = field(default_factory=dict)  # name -> list of values, in order
    named: dict = field(default_factory=dict)  # named axis -> {label: {field: value}}
    name: str | None = None  # the value of the study's part_axis
    run: str | None = None  # the cells' names, e.g. "sim1_{method}_{variation}"
    cost: float | None = None  # one iteration's relative time
    _base_iterations: int | None = field(default=None, repr=False, compare=False)

    def settings(self, values: dict) -> dict:
        """The fields a cell sets on the base: ``set``, then each axis in
        order (a named axis: the fields of its value)."""
        settings = dict(self.fixed)
        for axis in self.axes:
            if axis in self.named:
                settings.update(self.named[axis][values[axis]])
            else:
                settings[axis] = values[axis]
        return settings

    def iterations(self, values: dict, source: str = "spec") -> int:
        """The number of iterations the cell's scenario runs."""
        settings = self.settings(values)
        if "iterations" in settings:
            return settings["iterations"]
        if self._base_iterations is None:
            from scilc_drake.experiments.scenarios import parse_scenario

            base = parse_scenario(self.simulation, self.base_yaml, source)
            self._base_iterations = base.iterations
        return self._base_iterations


@dataclass
class StudySpec:
    """A validated study: see the module docstring. A spec of one part (a
    sweep's) reads as that part (``simulation``, ``base_yaml``, ``fixed``,
    ``axes``)."""

    parts: list[Part]
    part_axis: str | None = None
    keep_trajectories: bool = False
    source: str = "spec"
    metrics: tuple = RUN_METRICS
    summary_fields: tuple = ()
    report: dict | None = None
    files: dict = field(default_factory=dict)
    # the whole study's run names, kept by narrowed() (what a report may name)
    whole_run_names: list | None = field(default=None, repr=False, compare=False)

    # one part: the sweep's view
    @property
    def only_part(self) -> Part:
        if len(self.parts) != 1:
            raise AttributeError("a spec of several parts has no single simulation")
        return self.parts[0]

    simulation = property(lambda self: self.only_part.simulation)
    base_yaml = property(lambda self: self.only_part.base_yaml)
    fixed = property(lambda self: self.only_part.fixed)

    @property
    def axes(self) -> dict:
        """Every axis and its values over the parts (the part axis first)."""
        axes: dict[str, list] = {}
        if self.part_axis is not None:
            axes[self.part_axis] = [part.name for part in self.parts]
        for part in self.parts:
            for name, values in part.axes.items():
                known = axes.setdefault(name, [])
                known += [v for v in values if v not in known]
        return axes

    @property
    def simulations(self) -> list[str]:
        return list(dict.fromkeys(part.simulation for part in self.parts))

    def part_of(self, values: dict) -> Part:
        if self.part_axis is None:
            return self.parts[0]
        return next(p for p in self.parts if p.name == values[self.part_axis])

    def cells(self) -> list[dict]:
        """Every cell's axis values: per part, its axes crossed in order."""
        cells = []
        for part in self.parts:
            names = list(part.axes)
            head = {} if self.part_axis is None else {self.part_axis: part.name}
            cells += [
                {**head, **dict(zip(names, values, strict=True))}
                for values in itertools.product(*(part.axes[n] for n in names))
            ]
        return cells

    def cell_key(self, values: dict) -> str:
        """The hash of the cell's full scenario: simulation, base, set, values
        (and what its named values set)."""
        part = self.part_of(values)
        content = [part.simulation, part.base_yaml, part.fixed, values,
                   self.keep_trajectories]  # fmt: skip
        if part.named:
            content.append(part.settings(values))
        text = json.dumps(content, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:20]

    def cell_iterations(self, values: dict) -> int:
        return self.part_of(values).iterations(values, self.source)

    def cell_simulation(self, values: dict) -> str:
        return self.part_of(values).simulation

    def run_name(self, values: dict) -> str:
        """The cell's name (its run folder's): the spec's ``run`` template, or
        its values joined."""
        part = self.part_of(values)
        if part.run is None:
            return "_".join(slug(value) for value in values.values())
        return part.run.format(**{name: slug(v) for name, v in values.items()})

    def identity(self) -> dict:
        """What makes a folder this study's (``sweep.json``): the simulation,
        the axis names in order, and ``study``, a hash of everything that makes
        a cell's scenario but the axis values (the simulation, the base
        scenario's content, ``set``, the axis names, keep_trajectories; a
        named axis's values and what they set; the parts).

        The axis values are not in it: an axis may grow (more seeds) or lose
        values and the same folder resumes, the cells being keyed by their
        values and the tables holding only the spec's cells."""
        if len(self.parts) == 1 and self.part_axis is None:
            part = self.parts[0]
            content = [part.simulation, part.base_yaml, part.fixed, list(part.axes),
                       self.keep_trajectories]  # fmt: skip
            if part.named:
                content.append(part.named)
        else:
            content = [
                self.part_axis,
                self.keep_trajectories,
                [[p.name, p.simulation, p.base_yaml, p.fixed, list(p.axes), p.named]
                 for p in self.parts],
            ]  # fmt: skip
        study = json.dumps(content, sort_keys=True)
        return {
            "simulation": ", ".join(self.simulations),
            "axes": list(self.axes),
            "study": hashlib.sha256(study.encode()).hexdigest()[:20],
        }

    def all_run_names(self) -> list[str]:
        """The names of the whole study's runs (before :meth:`narrowed`)."""
        if self.whole_run_names is not None:
            return self.whole_run_names
        return [self.run_name(values) for values in self.cells()]

    def cost(self, values: dict) -> float:
        """A cell's relative time (to run the longest first)."""
        part = self.part_of(values)
        per_iteration = part.cost or ITERATION_COST.get(part.simulation, 1.0)
        return per_iteration * self.cell_iterations(values)

    # ---- smaller --------------------------------------------------------------------
    def narrowed(self, only: dict | None = None, iterations=None) -> StudySpec:
        """This spec with fewer cells: ``only`` {axis: [value texts]} keeps the
        cells whose axis has one of the values (a part without the axis goes);
        ``iterations`` (an int, or {part name: int}) sets every part's (or
        those parts') iterations. SweepError naming an unknown axis or value."""
        spec = copy.deepcopy(self)
        spec.whole_run_names = self.all_run_names()
        for axis, texts in (only or {}).items():
            spec._keep_only(axis, texts)
        if iterations is not None:
            spec._set_iterations(iterations)
        return spec

    def _keep_only(self, axis: str, texts: list[str]) -> None:
        axes = self.axes
        if axis not in axes:
            raise SweepError(
                f"--only {axis}=...: the study has no axis {axis!r} "
                f"(its axes: {', '.join(axes)})"
            )
        wanted = parse_values(self, axis, texts)
        if axis == self.part_axis:
            self.parts = [p for p in self.parts if p.name in wanted]
            return
        kept = []
        for part in self.parts:
            if axis not in part.axes:
                continue
            keys = {_value_key(v) for v in wanted}
            part.axes[axis] = [v for v in part.axes[axis] if _value_key(v) in keys]
            if part.axes[axis]:
                kept.append(part)
        self.parts = kept

    def _set_iterations(self, iterations) -> None:
        by_part = (
            iterations
            if isinstance(iterations, dict)
            else {part.name: iterations for part in self.parts}
        )
        for part in self.parts:
            if part.name not in by_part:
                continue
            if "iterations" in part.axes:
                raise SweepError(
                    "--iterations: iterations is an axis of the study; "
                    "use --only iterations=N"
                )
            count = by_part[part.name]
            if isinstance(count, bool) or not isinstance(count, int) or count < 1:
                raise SweepError(f"--iterations must be an integer >= 1, got {count!r}")
            part.fixed["iterations"] = count
            part._base_iterations = None


def _value_key(value) -> str:
    return json.dumps(value, sort_keys=True)


def parse_values(spec: StudySpec, axis: str, texts: list[str]) -> list:
    """The values of ``axis`` that the texts name (each text one value or
    several separated by commas; a value holding commas is matched whole)."""
    values = spec.axes[axis]

    def match(text: str):
        text = text.strip()
        for value in values:
            if isinstance(value, str) and value == text:
                return value
        try:
            import yaml

            parsed = yaml.safe_load(text)
        except yaml.YAMLError:
            return None
        if isinstance(parsed, int | float) and not isinstance(parsed, bool):
            for value in values:
                if isinstance(value, int | float) and not isinstance(value, bool):
                    if value == parsed:
                        return value
        for value in values:
            if _value_key(value) == _value_key(parsed):
                return value
        return None

    found = []
    for text in texts:
        pieces, start = text.split(","), 0
        while start < len(pieces):
            for end in range(len(pieces), start, -1):  # the longest match first
                value = match(",".join(pieces[start:end]))
                if value is not None:
                    found.append(value)
                    start = end
                    break
            else:
                shown = ", ".join(shorten(str(v), 40) for v in values[:12])
                more = f", ... ({len(values)} in all)" if len(values) > 12 else ""
                raise SweepError(
                    f"--only {axis}={shorten(text, 60)}: "
                    f"{shorten(pieces[start].strip(), 40)!r} is not a value of "
                    f"axis {axis} (its values: {shown}{more})"
                )
    return found


# ---- fields and values -----------------------------------------------------------------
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
    from scilc_drake.experiments.scenarios import (
        SIMULATIONS,
        field_path,
        switch_field_type,
    )

    dotted = field_path(simulation, name)
    switch = switch_field_type(dotted)
    if switch is not None:
        return switch, None
    parts = dotted.split(".")
    current = SIMULATIONS[simulation]
    for depth, part in enumerate(parts):
        if depth and not _has_fields(current):
            return None, f"{name!r}: {'.'.join(parts[:depth])} has no fields"
        types = _field_types(current)
        if part not in types:
            if not depth:
                return None, ""
            return None, f"{name!r}: {'.'.join(parts[:depth])} has no field {part!r}"
        current = types[part]
    return current, None


def resolve_field(simulation: str, name: str):
    """The type of field ``name`` of ``simulation``'s scenario: a dotted path
    (``ilc.method``) or a flat name of scilc 0.3 (``method``; FLAT_NAMES)."""
    from scilc_drake.experiments.scenarios import SIMULATIONS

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


def _axis_form(name: str, given):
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


def _is_named_axis(given) -> bool:
    """A mapping of labels to mappings of fields (``{none: {}, warp: {...}}``)."""
    return (
        isinstance(given, dict)
        and bool(given)
        and all(isinstance(v, dict) for v in given.values())
    )


def scenario_of(simulation: str, base_yaml: str, settings: dict, source="spec"):
    """The base scenario with ``settings`` (field: value) set; validated."""
    from scilc_drake.experiments.scenarios import parse_scenario, set_field

    scenario = parse_scenario(simulation, base_yaml, source)
    for name, value in settings.items():
        set_field(scenario, name, value)
    scenario.validate()
    return scenario


def cell_scenario(spec: StudySpec, values: dict):
    """The cell's scenario: the base, ``set``, the cell's values; validated."""
    part = spec.part_of(values)
    return scenario_of(part.simulation, part.base_yaml, part.settings(values),
                       spec.source)  # fmt: skip


# ---- reading -----------------------------------------------------------------------------
def _read_spec(path: Path):
    """The spec file's YAML (bounded size, no duplicate key, no alias bomb)."""
    from scilc_drake.core.yaml_safety import MAX_CHARS, load_yaml

    try:
        size = path.stat().st_size
        if not path.is_file():
            raise SweepError(f"{path} is not a file")
        if size > 4 * MAX_CHARS:  # more bytes than load_yaml's characters
            raise SweepError(
                f"{path}: {size:,} bytes; a sweep spec has at most {MAX_CHARS:,}"
            )
        text = path.read_text()
    except OSError as error:
        raise SweepError(f"cannot read {path}: {error.strerror}") from None
    except UnicodeDecodeError:
        raise SweepError(f"{path}: not YAML (not UTF-8 text)") from None
    try:
        return load_yaml(text, label=str(path))
    except InputError as error:
        raise SweepError(str(error)) from None


def _load_part(path: Path, data: dict, where: str, name=None, run=None) -> Part:
    """One part (a sweep spec's top level, or an entry of ``parts``)."""
    from scilc_drake.experiments.scenarios import (
        SIMULATIONS,
        ScenarioError,
        dump_scenario,
        load_scenario,
    )

    simulation = data.get("simulation")
    if simulation not in SIMULATIONS:
        raise SweepError(
            f"{where}: simulation must be one of {', '.join(SIMULATIONS)}, "
            f"got {shorten(repr(simulation), 40)}"
        )
    scenario_path = data.get("scenario")
    if scenario_path is not None:
        if not isinstance(scenario_path, str):
            raise SweepError(f"{where}: scenario must be a file name")
        beside = path.parent / scenario_path
        scenario_path = str(beside) if beside.is_file() else scenario_path
    try:
        base = load_scenario(simulation, scenario_path)
    except ScenarioError as error:
        raise SweepError(str(error)) from None
    fixed = data.get("set") or {}
    axes_given = data.get("axes")
    if not isinstance(fixed, dict):
        raise SweepError(f"{where}: set must be a mapping of fields to values")
    if not isinstance(axes_given, dict) or not axes_given:
        raise SweepError(f"{where}: axes must name at least one field to sweep")
    run = data.get("run", run)
    if run is not None and not isinstance(run, str):
        raise SweepError(f"{where}: run must be a text like 'sim1_{{method}}'")
    cost = data.get("cost")
    if cost is not None and not (
        isinstance(cost, int | float) and not isinstance(cost, bool) and cost > 0
    ):
        raise SweepError(f"{where}: cost must be a number > 0")

    def normalized(field_name, value, label=None):
        kind = resolve_field(simulation, field_name)
        return normalize_value(label or field_name, kind, value)

    fixed = {name_: normalized(name_, value) for name_, value in fixed.items()}
    forms, named = {}, {}
    for axis, given in axes_given.items():
        if not isinstance(axis, str):
            raise SweepError(
                f"axis names are field names, got {shorten(repr(axis), 60)}"
            )
        if axis in fixed:
            raise SweepError(f"{axis} is both in set and in axes")
        if _is_named_axis(given):
            named[axis] = {}
            for label, settings in given.items():
                if not isinstance(label, str):
                    raise SweepError(
                        f"axis {axis}: a value's name must be a text, got "
                        f"{shorten(repr(label), 40)}"
                    )
                named[axis][label] = {
                    field_name: normalized(field_name, value, f"axis {axis} = {label}: {field_name}")
                    for field_name, value in settings.items()
                }  # fmt: skip
            forms[axis] = (len(given), lambda labels=list(given): labels)
            continue
        resolve_field(simulation, axis)
        forms[axis] = _axis_form(axis, given)
        if forms[axis][0] == 0:
            raise SweepError(f"axis {axis} is empty: it would give no cells")
    cells = math.prod(count for count, _ in forms.values())
    if cells > MAX_CELLS:
        raise SweepError(
            f"{path}: the axes give {cells:,} cells ("
            + " x ".join(f"{axis} {count:,}" for axis, (count, _) in forms.items())
            + f"); at most {MAX_CELLS:,} in one sweep"
        )
    axes = {}
    for axis, (_, make) in forms.items():
        if axis in named:
            axes[axis] = make()
            continue
        axes[axis] = [normalized(axis, value, f"axis {axis}") for value in make()]
        if len({_value_key(v) for v in axes[axis]}) != len(axes[axis]):
            raise SweepError(f"axis {axis} repeats a value")
    part = Part(simulation, dump_scenario(base), fixed, axes, named, name, run, cost)
    _check_part(part, str(path))
    return part


def _check_part(part: Part, source: str) -> None:
    """Each value on the base (with set) must make a valid scenario: one line
    naming the axis and the value if not."""
    from scilc_drake.experiments.scenarios import parse_scenario, set_field

    base = parse_scenario(part.simulation, part.base_yaml, source)  # parsed once

    def scenario(values):
        cell = copy.deepcopy(base)
        for name, value in part.settings(values).items():
            set_field(cell, name, value)
        cell.validate()
        return cell

    first = {axis: values[0] for axis, values in part.axes.items()}
    for axis, values in part.axes.items():
        for value in values:
            try:
                scenario({**first, axis: value})
            except ValueError as error:
                raise SweepError(
                    f"axis {axis} = {value!r}: {' '.join(str(error).split())}"
                ) from None
    if "seed" in part.axes and not scenario(first).uses_seed():
        raise SweepError(
            "axis seed has no effect: the scenario's periods draw nothing at random "
            "(use periods.schedule: gaussian, or a warp)"
        )


def load_spec(path) -> StudySpec:
    """Read and validate a study spec (SweepError naming what is wrong)."""
    path = Path(path)
    data = _read_spec(path)
    if not isinstance(data, dict):
        raise SweepError(f"{path}: a sweep spec is a mapping (simulation, axes, ...)")
    known = (*SPEC_KEYS, *STUDY_KEYS[7:])
    if "parts" in data:
        known = (*known, "parts", "part_axis")
    unknown = [key for key in data if key not in known]
    if unknown:
        raise SweepError(
            f"{path}: unknown key {unknown[0]!r}; a spec has {', '.join(known)}"
        )
    keep = data.get("keep_trajectories", False)
    if not isinstance(keep, bool):
        raise SweepError(f"{path}: keep_trajectories must be true or false")
    run = data.get("run")
    if "parts" in data:
        inline = [key for key in PART_KEYS[:4] if key in data]
        if inline:
            raise SweepError(f"{path}: {inline[0]} goes in each part, not beside parts")
        given, part_axis = data["parts"], data.get("part_axis", "part")
        if not isinstance(given, dict) or not given:
            raise SweepError(f"{path}: parts must map each part's name to its spec")
        if not isinstance(part_axis, str):
            raise SweepError(f"{path}: part_axis must be a name")
        parts = []
        for name, part in given.items():
            where = f"{path}: part {shorten(str(name), 40)}"
            if not isinstance(name, str) or not isinstance(part, dict):
                raise SweepError(f"{where}: a part is a name and a mapping")
            unknown = [key for key in part if key not in PART_KEYS]
            if unknown:
                raise SweepError(
                    f"{where}: unknown key {unknown[0]!r}; a part has "
                    f"{', '.join(PART_KEYS)}"
                )
            parts.append(_load_part(path, part, where, name, run))
            if part_axis in parts[-1].axes:
                raise SweepError(f"{where}: {part_axis} is the part axis")
    else:
        part_axis = None
        parts = [_load_part(path, data, str(path), run=run)]
    metrics = data.get("metrics", list(RUN_METRICS))
    if not isinstance(metrics, list) or not all(isinstance(m, str) for m in metrics):
        raise SweepError(f"{path}: metrics must be a list of metric names")
    bad = [m for m in metrics if m not in METRICS]
    if bad:
        raise SweepError(
            f"{path}: unknown metric {bad[0]!r} (the metrics: {', '.join(METRICS)})"
        )
    # the report's statistics read RUN_METRICS: always in the runs table
    metrics = list(dict.fromkeys([*metrics, *RUN_METRICS]))
    summary = data.get("summary", [])
    if not isinstance(summary, list) or not all(isinstance(s, str) for s in summary):
        raise SweepError(f"{path}: summary must be a list of summary.json fields")
    report, files = data.get("report"), data.get("files", {})
    if report is not None and not isinstance(report, dict):
        raise SweepError(f"{path}: report must be a mapping (template, tables)")
    if not isinstance(files, dict):
        raise SweepError(f"{path}: files must map file names to what draws them")
    spec = StudySpec(
        parts=parts,
        part_axis=part_axis,
        keep_trajectories=keep,
        source=str(path),
        metrics=tuple(metrics),
        summary_fields=tuple(summary),
        report=report,
        files=files,
    )
    _check_names(spec, path)
    _check_outputs(spec, path)
    return spec


def _check_outputs(spec: StudySpec, path: Path) -> None:
    """The files the spec draws and its report: known drawers, their
    arguments, file names that are the study's own, a whole template."""
    import inspect

    if not spec.files and spec.report is None:
        return
    from scilc_drake.studies import folders, plots, report

    drawers = {**plots.STUDY_FIGURES, **report.FILE_WRITERS}
    taken = {folders.SWEEP_FILE, folders.INVOCATIONS_FILE, *folders.TABLE_FILES,
             folders.CELLS_FOLDER, *spec.all_run_names()}  # fmt: skip
    for name, entry in spec.files.items():
        where = f"{path}: files: {shorten(str(name), 40)}"
        if not isinstance(name, str) or not RUN_NAME.fullmatch(name) or name in taken:
            raise SweepError(f"{where} is not a file name the study may write")
        if not isinstance(entry, dict) or entry.get("draw") not in drawers:
            raise SweepError(f"{where}: draw must be one of {', '.join(drawers)}")
        arguments = {k: v for k, v in entry.items() if k != "draw"}
        try:
            inspect.signature(drawers[entry["draw"]]).bind(None, None, **arguments)
        except TypeError as error:
            raise SweepError(f"{where}: {error}") from None
    if spec.report is not None:
        file = spec.report.get("file", "report.md")
        if not isinstance(file, str) or not RUN_NAME.fullmatch(file):
            raise SweepError(f"{path}: report: file must be a file name")
        try:
            report.check_report(spec)
        except InputError as error:
            raise SweepError(f"{path}: {error}") from None


def _check_names(spec: StudySpec, path: Path) -> None:
    """Run names (when the spec gives them): each a folder-safe name, one per cell."""
    if all(part.run is None for part in spec.parts):
        return
    seen: dict[str, dict] = {}
    for values in spec.cells():
        try:
            name = spec.run_name(values)
        except (KeyError, IndexError, ValueError) as error:
            raise SweepError(f"{path}: run {error} is not an axis") from None
        if not RUN_NAME.fullmatch(name):
            raise SweepError(
                f"{path}: run name {shorten(name, 60)!r} is not a folder name"
            )
        if name in seen:
            raise SweepError(f"{path}: two cells are named {name!r}")
        seen[name] = values


# the specs the study commands run, shipped with the package
def shipped_spec(name: str) -> StudySpec:
    """The spec ``studies/NAME.yaml`` shipped in the package (reproduce, robustness)."""
    import importlib.resources

    folder = Path(str(importlib.resources.files("scilc_drake.studies") / "shipped"))
    return load_spec(folder / f"{name}.yaml")
