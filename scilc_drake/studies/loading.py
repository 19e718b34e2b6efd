"""A study spec read from its YAML file and checked before any cell runs.

:func:`load_spec` reads a spec (the format: :mod:`scilc_drake.studies.spec`),
checks every part's fields and values against the scenario
(:mod:`scilc_drake.studies.spec_fields`), its run names, and the files and
report it asks for (the drawers of ``scilc_drake.studies.study_figures``
and ``scilc_drake.studies.report``, the file names of
``scilc_drake.studies.folders``): it stands above those modules, which
import the spec's data only. :func:`shipped_spec` loads a spec shipped in the
package.
"""

from __future__ import annotations

import copy
import math
from pathlib import Path

from scilc_drake.core.errors import InputError
from scilc_drake.core.metrics import METRICS, RUN_METRICS
from scilc_drake.core.yaml_safety import shorten
from scilc_drake.studies.spec import (
    MAX_CELLS,
    PART_KEYS,
    RUN_NAME,
    SPEC_KEYS,
    STUDY_KEYS,
    Part,
    StudySpec,
    SweepError,
    value_key,
)
from scilc_drake.studies.spec_fields import (
    axis_form,
    is_named_axis,
    normalize_value,
    resolve_field,
)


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
    from scilc_drake.experiments.scenario_files import SIMULATIONS, load_scenario
    from scilc_drake.experiments.scenarios import ScenarioError, dump_scenario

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
        if is_named_axis(given):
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
        forms[axis] = axis_form(axis, given)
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
        if len({value_key(v) for v in axes[axis]}) != len(axes[axis]):
            raise SweepError(f"axis {axis} repeats a value")
    part = Part(simulation, dump_scenario(base), fixed, axes, named, name, run, cost)
    _check_part(part, str(path))
    return part


def _check_part(part: Part, source: str) -> None:
    """Each value on the base (with set) must make a valid scenario: one line
    naming the axis and the value if not."""
    from scilc_drake.experiments.scenario_fields import set_field
    from scilc_drake.experiments.scenario_files import parse_scenario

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
    from scilc_drake.studies import folders, report, study_figures

    drawers = {**study_figures.STUDY_FIGURES, **report.FILE_WRITERS}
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
