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
  other files drawn from its runs (the drawers of
  :data:`scilc_drake.studies.study_figures.STUDY_FIGURES` and
  :data:`scilc_drake.studies.report.FILE_WRITERS`);
- ``shared``: anything, not read (a place for YAML anchors the parts share).

:meth:`StudySpec.narrowed` makes a spec smaller (``--only AXIS=VALUES``,
``--iterations N``).

This module holds the spec's data (:class:`StudySpec`, :class:`Part`) and what
a cell is made of; :mod:`scilc_drake.studies.loading` reads and checks a spec
file (:func:`~scilc_drake.studies.loading.load_spec`), and
:mod:`scilc_drake.studies.spec_fields` checks a field's values against the
scenario's types. Every other module of the studies imports this one, and this
one imports none of them.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import re
from dataclasses import dataclass, field

from scilc_drake.core.errors import InputError
from scilc_drake.core.metrics import RUN_METRICS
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
            from scilc_drake.experiments.scenario_files import parse_scenario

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
            keys = {value_key(v) for v in wanted}
            part.axes[axis] = [v for v in part.axes[axis] if value_key(v) in keys]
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


def value_key(value) -> str:
    """A value as a text that compares as the value does (1 and 1.0 apart,
    mappings whatever their order): to find a value among an axis's."""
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
            if value_key(value) == value_key(parsed):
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


def scenario_of(simulation: str, base_yaml: str, settings: dict, source="spec"):
    """The base scenario with ``settings`` (field: value) set; validated."""
    from scilc_drake.experiments.scenario_fields import set_field
    from scilc_drake.experiments.scenario_files import parse_scenario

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
