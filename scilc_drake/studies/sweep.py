"""``scilc sweep SPEC.yaml``: grids of scenarios x seeds on Dask, with statistics.

A spec names a simulation, an optional base scenario, fields fixed for every
cell (``set``) and axes crossed into cells (each cell is one run)::

    simulation: sim1                      # or sim2
    scenario: scenarios/paper_sim1.yaml   # optional; the defaults otherwise
    set: {iterations: 30}                 # optional
    axes:
      method: [stretch, zero-fill]
      variation: [speed, truncation]
      seed: {range: [0, 100]}             # 0, 1, ..., 99 ({linspace: [a, b, n]} too)

Fields are the scenario's (``scilc show-scenario``), nested ones dotted
(``force_sensor.noise_std_n``). The cells run on :mod:`scilc_drake.studies.engine`;
each finished cell is written to ``DIR/cells/KEY.json`` at once (atomically),
KEY the hash of the simulation, the base scenario and the cell's values, so
running the same command again runs only the cells not yet done (a killed
sweep, a grown axis). The tables ``iterations.parquet|csv`` (one row per run x
iteration) and ``runs.parquet|csv`` (one row per run), ``report.md`` and the
figures are written from the finished cells as they arrive (at most every few
seconds) and at the end.

"Converged" is *staying* at or below 5 % of iteration 1 from some iteration
on (``stays_below_5pct_from``), not touching it once (``iterations_to_5pct``):
a lucky dip is not convergence.
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import hashlib
import io
import itertools
import json
import math
import re
import time
import typing
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from scilc_drake.core.errors import InputError
from scilc_drake.core.results import (
    FOLDER_ID_FILE,
    LOCK_FILE,
    RunFolderError,
    RunFolderLock,
    atomic_write,
    first_iteration_below,
    write_json,
    write_text,
)
from scilc_drake.core.yaml_safety import shorten

CONVERGED = 0.05  # of iteration 1's max_error
SPEC_KEYS = ("simulation", "scenario", "set", "axes", "keep_trajectories")
SWEEP_FILE = "sweep.json"  # the folder's identity: see SweepSpec.identity
CELLS_FOLDER = "cells"
TABLE_REFRESH_S = 5.0
ITERATION_COLUMNS = ("iteration", "period", "max_error", "rms_error", "max_force")
RUN_COLUMNS = (
    "iterations_to_5pct",
    "stays_below_5pct_from",
    "tail_ratio",
    "final_max_error",
    "iterations",
    "status",
    "message",
)
STAY_WINDOW = 10  # converged: at or below 5 % through at least the last 10
INVOCATIONS_FILE = "invocations.json"
MAX_CELLS = 100_000  # cells in one sweep (counted before any is made)
INT64 = 2**63  # integers in a spec: in [-2**63, 2**63) (the tables' int64)
STATUSES = ("ok", "diverged", "failed")
# what a sweep writes in its folder, all that --force may remove (and the
# temporary files of an interrupted atomic write of them, ".NAME.*")
OWN_FILES = (
    SWEEP_FILE,
    INVOCATIONS_FILE,
    "report.md",
    "iterations.parquet",
    "iterations.csv",
    "runs.parquet",
    "runs.csv",
    "convergence.png",
    "iterations_to_5pct.png",
)
MAX_CELL_BYTES = 64 * 2**20  # a cell file read back (a few kB per iteration)
CELL_FILE = re.compile(r"\.?[0-9a-f]{20}\.(json|npz)(\..*)?")  # KEY.json|npz (.tmp)


class SweepError(InputError):
    """A spec or an output folder the sweep cannot use (one line, for the user)."""


# ---- the spec ------------------------------------------------------------------------
@dataclass
class SweepSpec:
    """A validated sweep: see the module docstring."""

    simulation: str
    base_yaml: str  # the base scenario, every field (relative paths made absolute)
    fixed: dict = field(default_factory=dict)  # 'set'
    axes: dict = field(default_factory=dict)  # name -> list of values, in order
    keep_trajectories: bool = False
    source: str = "spec"
    _base_iterations: int | None = field(default=None, repr=False, compare=False)

    def cells(self) -> list[dict]:
        """Every cell's axis values, the axes crossed in the spec's order."""
        names = list(self.axes)
        return [
            dict(zip(names, values, strict=True))
            for values in itertools.product(*(self.axes[n] for n in names))
        ]

    def cell_key(self, values: dict) -> str:
        """The hash of the cell's full scenario: simulation, base, set, values."""
        text = json.dumps(
            [
                self.simulation,
                self.base_yaml,
                self.fixed,
                values,
                self.keep_trajectories,
            ],
            sort_keys=True,
        )
        return hashlib.sha256(text.encode()).hexdigest()[:20]

    def identity(self) -> dict:
        """What makes a folder this sweep's (``sweep.json``): the simulation,
        the axis names in order, and ``study``, a hash of everything that makes
        a cell's scenario but the axis values (the simulation, the base
        scenario's content, ``set``, the axis names, keep_trajectories).

        The axis values are not in it: an axis may grow (more seeds) or lose
        values and the same folder resumes, the cells being keyed by their
        values and the tables holding only the spec's cells."""
        study = json.dumps(
            [
                self.simulation,
                self.base_yaml,
                self.fixed,
                list(self.axes),
                self.keep_trajectories,
            ],
            sort_keys=True,
        )
        return {
            "simulation": self.simulation,
            "axes": list(self.axes),
            "study": hashlib.sha256(study.encode()).hexdigest()[:20],
        }

    def cell_iterations(self, values: dict) -> int:
        """The number of iterations the cell's scenario runs."""
        if "iterations" in values:
            return values["iterations"]
        if "iterations" in self.fixed:
            return self.fixed["iterations"]
        if self._base_iterations is None:
            from scilc_drake.experiments.scenarios import parse_scenario

            base = parse_scenario(self.simulation, self.base_yaml, self.source)
            self._base_iterations = base.iterations
        return self._base_iterations


def _field_types(schema) -> dict:
    return typing.get_type_hints(schema)


def resolve_field(simulation: str, name: str):
    """The type of (dotted) field ``name`` of ``simulation``'s scenario."""
    from scilc_drake.experiments.scenarios import SIMULATIONS

    schema = SIMULATIONS[simulation]
    parts = name.split(".")
    current = schema
    for depth, part in enumerate(parts):
        types = _field_types(current)
        if part not in types:
            if depth == 0:
                others = [
                    other
                    for other, cls in SIMULATIONS.items()
                    if other != simulation and part in _field_types(cls)
                ]
                if others:
                    raise SweepError(
                        f"{name!r} is a field of {others[0]}, not of {simulation}"
                    )
                raise SweepError(
                    f"{name!r} is not a field of the {simulation} scenario "
                    f"(scilc show-scenario {simulation} lists them)"
                )
            raise SweepError(
                f"{name!r}: {'.'.join(parts[:depth])} has no field {part!r}"
            )
        current = types[part]
        if depth < len(parts) - 1 and not dataclasses.is_dataclass(current):
            raise SweepError(f"{name!r}: {'.'.join(parts[: depth + 1])} has no fields")
    return current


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
    if kind is str:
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


def load_spec(path) -> SweepSpec:
    """Read and validate a sweep spec (SweepError naming what is wrong)."""
    from scilc_drake.experiments.scenarios import (
        SIMULATIONS,
        ScenarioError,
        dump_scenario,
        load_scenario,
    )

    path = Path(path)
    data = _read_spec(path)
    if not isinstance(data, dict):
        raise SweepError(f"{path}: a sweep spec is a mapping (simulation, axes, ...)")
    unknown = [key for key in data if key not in SPEC_KEYS]
    if unknown:
        raise SweepError(
            f"{path}: unknown key {unknown[0]!r}; a spec has {', '.join(SPEC_KEYS)}"
        )
    simulation = data.get("simulation")
    if simulation not in SIMULATIONS:
        raise SweepError(
            f"{path}: simulation must be one of {', '.join(SIMULATIONS)}, "
            f"got {simulation!r}"
        )
    scenario_path = data.get("scenario")
    if scenario_path is not None:
        if not isinstance(scenario_path, str):
            raise SweepError(f"{path}: scenario must be a file name")
        beside = path.parent / scenario_path
        scenario_path = str(beside) if beside.is_file() else scenario_path
    try:
        base = load_scenario(simulation, scenario_path)
    except ScenarioError as error:
        raise SweepError(str(error)) from None
    fixed = data.get("set") or {}
    axes_given = data.get("axes")
    if not isinstance(fixed, dict):
        raise SweepError(f"{path}: set must be a mapping of fields to values")
    if not isinstance(axes_given, dict) or not axes_given:
        raise SweepError(f"{path}: axes must name at least one field to sweep")
    keep = data.get("keep_trajectories", False)
    if not isinstance(keep, bool):
        raise SweepError(f"{path}: keep_trajectories must be true or false")

    def normalized(name, value, label=None):
        return normalize_value(label or name, resolve_field(simulation, name), value)

    fixed = {name: normalized(name, value) for name, value in fixed.items()}
    forms = {}
    for name, given in axes_given.items():
        if not isinstance(name, str):
            raise SweepError(
                f"axis names are field names, got {shorten(repr(name), 60)}"
            )
        if name in fixed:
            raise SweepError(f"{name} is both in set and in axes")
        resolve_field(simulation, name)
        forms[name] = _axis_form(name, given)
        if forms[name][0] == 0:
            raise SweepError(f"axis {name} is empty: it would give no cells")
    cells = math.prod(count for count, _ in forms.values())
    if cells > MAX_CELLS:
        raise SweepError(
            f"{path}: the axes give {cells:,} cells ("
            + " x ".join(f"{name} {count:,}" for name, (count, _) in forms.items())
            + f"); at most {MAX_CELLS:,} in one sweep"
        )
    axes = {}
    for name, (_, make) in forms.items():
        axes[name] = [normalized(name, value, f"axis {name}") for value in make()]
        if len({json.dumps(v, sort_keys=True) for v in axes[name]}) != len(axes[name]):
            raise SweepError(f"axis {name} repeats a value")
    spec = SweepSpec(
        simulation, dump_scenario(base), fixed, axes, keep, source=str(path)
    )
    # Each value on the base (with set) must make a valid scenario: one line
    # naming the axis and the value if not.
    first = spec.cells()[0]
    for name, values in axes.items():
        for value in values:
            try:
                cell_scenario(spec, {**first, name: value})
            except ValueError as error:
                raise SweepError(
                    f"axis {name} = {value!r}: {' '.join(str(error).split())}"
                ) from None
    if "seed" in axes and not cell_scenario(spec, first).uses_seed():
        raise SweepError(
            "axis seed has no effect: the scenario's periods draw nothing at random "
            "(use periods: gaussian, or a warp)"
        )
    return spec


def set_field(scenario, name: str, value) -> None:
    parts = name.split(".")
    target = scenario
    for part in parts[:-1]:
        target = getattr(target, part)
    setattr(target, parts[-1], copy.deepcopy(value))


def cell_scenario(spec: SweepSpec, values: dict):
    """The cell's scenario: the base, ``set``, the cell's values; validated."""
    from scilc_drake.experiments.scenarios import parse_scenario

    scenario = parse_scenario(spec.simulation, spec.base_yaml, spec.source)
    for name, value in {**spec.fixed, **values}.items():
        set_field(scenario, name, value)
    scenario.validate()
    return scenario


# ---- one cell, on a worker -----------------------------------------------------------
def run_cell(task: dict) -> dict:
    """Run one cell (on a Dask worker): its iterations' records, status, message.

    A cell that diverges or fails is a result, not an error: the records of
    the iterations before it are kept.
    """
    from scilc_drake.experiments.experiment import DivergenceError

    spec = SweepSpec(
        task["simulation"], task["base_yaml"], task["fixed"], {}, task["keep"]
    )
    records: list[dict] = []
    started = time.perf_counter()
    status, message, trajectories = "ok", "", None
    try:
        scenario = cell_scenario(spec, task["values"])
        if spec.simulation == "sim1":
            from scilc_drake.experiments.sim1 import run_sim1

            _, trajectories = run_sim1(scenario, progress=records.append)
        else:
            from scilc_drake.experiments.sim2 import run_sim2

            _, trajectories = run_sim2(scenario, progress=records.append)
    except DivergenceError as error:
        status, message = "diverged", " ".join(str(error).split())
    except Exception as error:  # noqa: BLE001 - a failed cell is recorded
        status = "failed"
        message = f"{type(error).__name__}: {' '.join(str(error).split())}"[:500]
    result = {
        "key": task["key"],
        "values": task["values"],
        "status": status,
        "message": message,
        "iterations": records,
        "wall_s": time.perf_counter() - started,
    }
    if task["keep"] and trajectories:
        buffer = io.BytesIO()
        np.savez_compressed(buffer, **trajectories)
        result["trajectories_npz"] = buffer.getvalue()
    return result


def cell_metrics(errors: list[float]) -> dict:
    """iterations_to_5pct, stays_below_5pct_from, tail_ratio, final_max_error."""
    if not errors:
        return {**dict.fromkeys(RUN_COLUMNS[:4]), "iterations": 0}
    threshold = CONVERGED * errors[0]
    stays = None
    for k in range(len(errors) - 1, -1, -1):  # the last run of values <= 5 %
        if errors[k] > threshold:
            break
        stays = k + 1
    return {
        "iterations_to_5pct": first_iteration_below(errors, CONVERGED),
        "stays_below_5pct_from": stays,
        "tail_ratio": float(np.median(errors[-10:]) / errors[0]),
        "final_max_error": float(errors[-1]),
        "iterations": len(errors),
    }


# ---- the folder ----------------------------------------------------------------------
def _table_value(value):
    return json.dumps(value) if isinstance(value, list | dict) else value


class SweepFolder:
    """A sweep's output folder: its identity, its finished cells, its tables."""

    def __init__(self, out, spec: SweepSpec, force: bool = False):
        self.out = Path(out)
        self.spec = spec
        self.cells_dir = self.out / CELLS_FOLDER
        self._replace = False
        self.lock = RunFolderLock(self.out, kind="sweep")
        try:
            self._check(force)
        except BaseException:
            self.lock.release(discard=True)
            raise

    def _check(self, force: bool) -> None:
        """Refuse a folder holding another sweep unless forced, and a folder
        holding anything but a sweep even if forced."""
        identity_path = self.out / SWEEP_FILE
        identity = self.spec.identity()
        if identity_path.is_file():
            try:
                held = json.loads(identity_path.read_text())
            except (OSError, ValueError):
                held = None
            if held != identity and not force:
                raise RunFolderError(
                    f"{self.out} holds {self._describe(held, identity)}; use "
                    "another --out, or --force to replace it (only the sweep's "
                    "own files)"
                )
            self._replace = held != identity
            return
        others = sorted(
            p.name
            for p in self.out.iterdir()
            if p.name not in (LOCK_FILE, FOLDER_ID_FILE)
        )
        if others:
            shown = ", ".join(shorten(name, 40) for name in others[:4])
            more = f" and {len(others) - 4} more" if len(others) > 4 else ""
            raise RunFolderError(
                f"{self.out} holds other files ({shown}{more}) and no {SWEEP_FILE}: "
                "it is not a sweep's folder, and is never cleared (not even with "
                "--force); use another --out"
            )

    @staticmethod
    def _describe(held, identity: dict) -> str:
        if not (
            isinstance(held, dict)
            and isinstance(held.get("simulation"), str)
            and isinstance(held.get("axes"), list)
        ):
            return f"an unreadable or foreign {SWEEP_FILE}"
        what = (
            f"a {shorten(held['simulation'], 20)} sweep over "
            f"{shorten(', '.join(map(str, held['axes'])), 80)}"
        )
        if (held["simulation"], held["axes"]) == (
            identity["simulation"],
            identity["axes"],
        ):
            what += " of another study (its base scenario, set or keep_trajectories)"
        return what

    def claim(self) -> None:
        """Make the folder this sweep's (what --force replaces goes now)."""
        if self._replace:
            self._clear()
            self._replace = False
        write_json(self.out / SWEEP_FILE, self.spec.identity())

    @property
    def replacing(self) -> bool:
        return self._replace

    def _clear(self) -> None:
        """Remove what a sweep writes (OWN_FILES, cells/KEY.json|npz, their
        temporary files) and nothing else: a file of the user's stays, and so
        does the folder cells/ if it holds one."""

        def own(name: str) -> bool:
            return name in OWN_FILES or any(
                name.startswith(f".{own_name}.") for own_name in OWN_FILES
            )

        for path in self.out.iterdir():
            if own(path.name) and (path.is_symlink() or path.is_file()):
                path.unlink()
        cells = self.cells_dir
        if cells.is_dir() and not cells.is_symlink():
            for path in cells.iterdir():
                if CELL_FILE.fullmatch(path.name) and (
                    path.is_symlink() or path.is_file()
                ):
                    path.unlink()
            with contextlib.suppress(OSError):  # not empty: the user's files stay
                cells.rmdir()

    def done(self) -> tuple[dict[str, dict], list[str]]:
        """(the finished cells in the folder that belong to the spec, by key;
        the names of cell files that are damaged: they are re-run)."""
        found: dict[str, dict] = {}
        damaged: list[str] = []
        if not self.cells_dir.is_dir():
            return found, damaged
        expected = {self.spec.cell_key(values): values for values in self.spec.cells()}
        for path in self.cells_dir.glob("*.json"):
            if path.stem not in expected:
                continue  # another value of an axis, or not a cell
            try:
                if path.stat().st_size > MAX_CELL_BYTES:
                    raise ValueError("too large")
                result = json.loads(path.read_text())
                problem = cell_problem(
                    result, path.stem, expected[path.stem], self.spec
                )
            except (OSError, ValueError, RecursionError) as error:  # too deep
                problem = " ".join(str(error).split())[:80] or "unreadable"
            if problem is None:
                found[path.stem] = result
            else:
                damaged.append(f"{path.name} ({problem})")
        return found, damaged

    def store(self, result: dict) -> None:
        npz = result.pop("trajectories_npz", None)
        if npz is not None:
            atomic_write(
                self.cells_dir / f"{result['key']}.npz", lambda s: s.write(npz)
            )
        write_json(self.cells_dir / f"{result['key']}.json", result)

    def release(self) -> None:
        self.lock.release()


def _number(value, minimum=None) -> bool:
    return (
        isinstance(value, int | float)
        and not isinstance(value, bool)
        and math.isfinite(value)
        and (minimum is None or value >= minimum)
    )


def cell_problem(result, key: str, values: dict, spec: SweepSpec) -> str | None:
    """What is wrong with a cell file read back (None: it is a finished cell of
    the spec): its fields and their types, its values the key's, its iterations
    numbered 1, 2, ... with finite errors (and periods, forces), all of the
    scenario's iterations when it is 'ok' and at most as many otherwise."""
    if not isinstance(result, dict):
        return "not a mapping"
    for name, kind in (("key", str), ("values", dict), ("status", str),
                       ("message", str), ("iterations", list)):  # fmt: skip
        if not isinstance(result.get(name), kind):
            return (
                f"no {name}"
                if name not in result
                else f"{name} is not a {kind.__name__}"
            )
    if result["key"] != key or result["values"] != values:
        return "its values are not its key's"
    if result["status"] not in STATUSES:
        return f"status {shorten(result['status'], 20)!r}"
    records = result["iterations"]
    wanted = spec.cell_iterations(values)
    if result["status"] == "ok" and len(records) != wanted:
        return f"'ok' with {len(records)} of {wanted} iterations"
    if len(records) > wanted:
        return f"{len(records)} iterations, more than the scenario's {wanted}"
    columns = ["period", "max_error", "rms_error"]
    if spec.simulation == "sim2":
        columns.append("max_force")
    if "wall_s" in result and not _number(result["wall_s"], 0):
        return "wall_s is not a finite number >= 0"
    for number, record in enumerate(records, start=1):
        if not isinstance(record, dict) or type(record.get("iteration")) is not int:
            return f"iteration {number} is missing or misnumbered"
        if record["iteration"] != number:
            return f"iteration {number} is missing or misnumbered"
        for column in columns:
            if not _number(record.get(column), 0):
                return f"iteration {number}: {column} is not a finite number >= 0"
        for name, value in record.items():  # every other measure: a number too
            if name != "iteration" and value is not None and not _number(value):
                return f"iteration {number}: {shorten(name, 40)} is not a number"
    return None


def table_rows(spec: SweepSpec, results: dict[str, dict]) -> tuple[list, list]:
    """(iteration rows, run rows) of the spec's finished cells, in grid order."""
    simulation2 = spec.simulation == "sim2"
    iteration_rows, run_rows = [], []
    for values in spec.cells():
        result = results.get(spec.cell_key(values))
        if result is None:
            continue
        axes = {name: _table_value(value) for name, value in values.items()}
        records = result["iterations"]
        for record in records:
            row = dict(axes)
            for column in ITERATION_COLUMNS:
                if column == "max_force" and not simulation2:
                    continue
                row[column] = record.get(column)
            iteration_rows.append(row)
        run = dict(axes)
        run.update(cell_metrics([r["max_error"] for r in records]))
        run["status"], run["message"] = result["status"], result["message"]
        run_rows.append(run)
    return iteration_rows, run_rows


def write_tables(out: Path, spec: SweepSpec, results: dict[str, dict]) -> None:
    """DIR/iterations.parquet|csv and DIR/runs.parquet|csv, each atomically."""
    import pyarrow as pa
    import pyarrow.csv as pa_csv
    import pyarrow.parquet as pq

    iteration_rows, run_rows = table_rows(spec, results)
    columns = {
        "iterations": [
            *spec.axes,
            *ITERATION_COLUMNS[: 5 if spec.simulation == "sim2" else 4],
        ],
        "runs": [*spec.axes, *RUN_COLUMNS],
    }
    for name, rows in (("iterations", iteration_rows), ("runs", run_rows)):
        table = (
            pa.Table.from_pylist(rows)
            if rows
            else pa.table({column: pa.array([], pa.null()) for column in columns[name]})
        )
        for target, writer in (
            (out / f"{name}.parquet", lambda t, s: pq.write_table(t, s)),
            (out / f"{name}.csv", lambda t, s: pa_csv.write_csv(t, s)),
        ):
            sink = pa.BufferOutputStream()
            writer(table, sink)
            data = sink.getvalue().to_pybytes()
            atomic_write(target, lambda stream, data=data: stream.write(data))


# ---- the report ----------------------------------------------------------------------
def read_runs(out: Path) -> list[dict]:
    import pyarrow.parquet as pq

    return pq.read_table(Path(out) / "runs.parquet").to_pylist()


def group_axes(spec: SweepSpec) -> list[str]:
    """The axes a statistic is taken over seeds within (all but seed)."""
    return [name for name in spec.axes if name != "seed"]


def converged_from(run: dict) -> int | None:
    """The iteration a run stays at or below 5 % from, if it stays so through at
    least the last STAY_WINDOW iterations (the last half of a shorter run): a
    dip in the last iteration or two is not convergence either."""
    stays = run["stays_below_5pct_from"]
    if stays is None:
        return None
    window = max(1, min(STAY_WINDOW, run["iterations"] // 2))
    return stays if run["iterations"] - stays + 1 >= window else None


def summarize(spec: SweepSpec, runs: list[dict]) -> list[dict]:
    """Per group (values of the non-seed axes): counts and medians over seeds."""
    groups: dict[tuple, list[dict]] = {}
    names = group_axes(spec)
    for run in runs:
        groups.setdefault(tuple(run[n] for n in names), []).append(run)
    rows = []
    for key, members in groups.items():
        stays = [converged_from(r) for r in members]
        touched = [r["iterations_to_5pct"] for r in members]
        tails = [r["tail_ratio"] for r in members if r["tail_ratio"] is not None]
        converged = [s for s in stays if s is not None]
        rows.append(
            {
                **dict(zip(names, key, strict=True)),
                "runs": len(members),
                "converged": len(converged),
                "lucky_dips": sum(
                    1 for s, t in zip(stays, touched, strict=True) if s is None and t
                ),
                "median_stays_from": float(np.median(converged)) if converged else None,
                "median_tail": float(np.median(tails)) if tails else None,
                "tail_q1": float(np.percentile(tails, 25)) if tails else None,
                "tail_q3": float(np.percentile(tails, 75)) if tails else None,
                "diverged": sum(1 for r in members if r["status"] == "diverged"),
                "failed": sum(1 for r in members if r["status"] == "failed"),
            }
        )
    return rows


def _fmt(value) -> str:
    if value is None:
        return "never"
    if isinstance(value, float):
        return f"{value:.3g}"
    return str(value)


def write_report(out: Path, spec: SweepSpec, elapsed_s: float, workers: str) -> str:
    """report.md, its numbers read back from runs.parquet; and the figures.

    ``elapsed_s`` and ``workers``: this invocation's; the earlier ones that ran
    cells are read from invocations.json."""
    runs = read_runs(out)
    invocations = _invocations(out)
    ran = [i for i in invocations if i["ran"]]
    if ran:
        timing = (
            f"cells run in {len(ran)} invocation(s), {sum(i['wall_s'] for i in ran):.0f} s "
            f"in all (the last to run cells: {ran[-1]['ran']} cells in "
            f"{ran[-1]['wall_s']:.0f} s on {ran[-1]['where']})"
        )
    else:
        timing = f"{elapsed_s:.0f} s on {workers}"
    groups = summarize(spec, runs)
    names = group_axes(spec)
    seeds = len(spec.axes.get("seed", [None]))
    lines = [
        f"# Sweep: {Path(spec.source).name}",
        "",
        f"{len(runs)} of {len(spec.cells())} cells finished ({spec.simulation}; axes "
        + ", ".join(f"{n} ({len(v)})" for n, v in spec.axes.items())
        + f"); {timing}. Numbers read from `runs.parquet`.",
        "",
        '"Converged" counts the runs whose max_error *stays* at or below 5 % of '
        "iteration 1 from some iteration to the last, through at least the last "
        f"{STAY_WINDOW} iterations (the last half of a shorter run); a run that "
        "touches 5 % and rises again, or "
        'dips below it only at the end, is a "lucky dip", not convergence. The '
        "tail is the median of the last 10 iterations over iteration 1 (median "
        f"and interquartile range over the {seeds} seed(s)).",
        "",
        "| "
        + " | ".join(
            [
                *names,
                "runs",
                "converged",
                "lucky dips",
                "median iteration it stays <= 5 % from",
                "tail: median [q1, q3]",
                "diverged",
                "failed",
            ]
        )  # fmt: skip
        + " |",
        "|" + "---|" * (len(names) + 7),
    ]
    for g in groups:
        lines.append(
            "| "
            + " | ".join(
                [
                    *(str(g[n]) for n in names),
                    str(g["runs"]),
                    f"{g['converged']} ({100 * g['converged'] / g['runs']:.0f} %)",
                    str(g["lucky_dips"]),
                    _fmt(g["median_stays_from"]),
                    f"{_fmt(g['median_tail'])} [{_fmt(g['tail_q1'])}, "
                    f"{_fmt(g['tail_q3'])}]",
                    str(g["diverged"]),
                    str(g["failed"]),
                ]
            )
            + " |"
        )
    failed = [r for r in runs if r["status"] != "ok"]
    if failed:
        lines += ["", "Runs that did not finish (first 5):", ""]
        for run in failed[:5]:
            label = ", ".join(f"{n}={run[n]}" for n in spec.axes)
            message = " ".join(str(run["message"]).split())[:200]  # one line
            lines.append(f"- {label}: {run['status']}: {message}")
    figures = draw_figures(out, spec, runs)
    if figures:
        lines += ["", *(f"![{p.stem}]({p.name})" for p in figures)]
    report = "\n".join(lines) + "\n"
    write_text(out / "report.md", report)
    return report


def _swept_axis(spec: SweepSpec) -> str | None:
    """The numeric non-seed axis with the most values (x of the second figure)."""
    numeric = [
        n
        for n in group_axes(spec)
        if all(isinstance(v, int | float) and not isinstance(v, bool)
               for v in spec.axes[n]) and len(spec.axes[n]) > 1
    ]  # fmt: skip
    return max(numeric, key=lambda n: len(spec.axes[n])) if numeric else None


def draw_figures(out: Path, spec: SweepSpec, runs: list[dict]) -> list[Path]:
    """convergence.png (median and IQR over seeds of max_error / iteration 1 per
    group) and iterations_to_5pct.png (against the swept axis)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pyarrow.parquet as pq

    if not runs:
        return []
    names = group_axes(spec)
    iterations = pq.read_table(out / "iterations.parquet").to_pylist()
    curves: dict[tuple, dict] = {}
    for row in iterations:
        group = tuple(row[n] for n in names)
        run = tuple(row[n] for n in spec.axes)
        curves.setdefault(group, {}).setdefault(run, []).append(row["max_error"])
    figure, axis = plt.subplots(figsize=(7.5, 4.5))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for index, (group, members) in enumerate(curves.items()):
        length = max(len(e) for e in members.values())
        relative = np.full((len(members), length), np.nan)
        for k, errors in enumerate(members.values()):
            relative[k, : len(errors)] = np.asarray(errors) / errors[0]
        x = np.arange(1, length + 1)
        median = np.nanmedian(relative, axis=0)
        q1, q3 = np.nanpercentile(relative, [25, 75], axis=0)
        color = colors[index % len(colors)]
        label = ", ".join(f"{n}={v}" for n, v in zip(names, group, strict=True))
        axis.semilogy(x, median, color=color, label=label or "all")
        axis.fill_between(x, q1, q3, color=color, alpha=0.2)
    axis.axhline(CONVERGED, color="grey", linestyle=":", linewidth=1)
    axis.set_xlabel("iteration")
    axis.set_ylabel("max_error / iteration 1")
    axis.set_title("median and interquartile range over seeds")
    if len(curves) <= 12:
        axis.legend(fontsize=7)
    figure.tight_layout()
    paths = [out / "convergence.png"]
    _save(figure, paths[0])
    plt.close(figure)

    swept = _swept_axis(spec)
    if swept is not None:
        others = [n for n in names if n != swept]
        groups: dict[tuple, list[dict]] = {}
        for run in runs:
            groups.setdefault(tuple(run[n] for n in others), []).append(run)
        figure, (left, right, floor) = plt.subplots(1, 3, figsize=(14, 4))
        for index, (group, members) in enumerate(groups.items()):
            xs = sorted({r[swept] for r in members})
            fraction, medians, low, high, tail = [], [], [], [], []
            for x in xs:
                at = [r for r in members if r[swept] == x]
                converged = [
                    converged_from(r) for r in at if converged_from(r) is not None
                ]
                fraction.append(len(converged) / len(at))
                tails = [r["tail_ratio"] for r in at if r["tail_ratio"] is not None]
                tail.append(np.median(tails) if tails else np.nan)
                if converged:
                    q = np.percentile(converged, [25, 50, 75])
                    low.append(q[1] - q[0])
                    medians.append(q[1])
                    high.append(q[2] - q[1])
                else:
                    low.append(0)
                    medians.append(np.nan)
                    high.append(0)
            color = colors[index % len(colors)]
            label = ", ".join(f"{n}={v}" for n, v in zip(others, group, strict=True))
            left.plot(xs, fraction, "o-", color=color, label=label or "all")
            right.errorbar(xs, medians, yerr=[low, high], fmt="o-", color=color,
                           capsize=3, label=label or "all")  # fmt: skip
            floor.semilogy(xs, tail, "o-", color=color, label=label or "all")
        left.set_xlabel(swept)
        left.set_ylabel("fraction of seeds that converge (stay <= 5 %)")
        left.set_ylim(-0.05, 1.05)
        right.set_xlabel(swept)
        right.set_ylabel("iteration from which it stays <= 5 %")
        right.set_title("median and IQR over the seeds that converge", fontsize=9)
        floor.set_xlabel(swept)
        floor.set_ylabel("tail: median of the last 10 / iteration 1")
        floor.set_title("median over seeds", fontsize=9)
        left.legend(fontsize=7)
        figure.tight_layout()
        paths.append(out / "iterations_to_5pct.png")
        _save(figure, paths[-1])
        plt.close(figure)
    return paths


def _save(figure, path: Path) -> None:
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=110)
    atomic_write(path, lambda stream: stream.write(buffer.getvalue()))


# ---- the sweep -----------------------------------------------------------------------
def tasks_of(spec: SweepSpec) -> list[dict]:
    return [
        {
            "simulation": spec.simulation,
            "base_yaml": spec.base_yaml,
            "fixed": spec.fixed,
            "values": values,
            "key": spec.cell_key(values),
            "keep": spec.keep_trajectories,
        }
        for values in spec.cells()
    ]


def run_sweep(
    spec: SweepSpec,
    out,
    workers: int | None = None,
    scheduler: str | None = None,
    progress=None,
    force: bool = False,
    on_start=None,
    security=None,
) -> dict:
    """Run the spec's cells not yet in ``out``; returns {done_before, ran, cells,
    wall_s, where, damaged} (damaged: the cell files found damaged, re-run).

    Args:
        progress: called with a label after each finished cell.
        on_start: called with (cells done before, cells to run) before running.
        security: how to reach a tls:// ``scheduler``
            (:func:`scilc_drake.studies.engine.scheduler_security`).
    Raises:
        RunFolderError: ``out`` is busy, holds another sweep (without force) or
            is not a sweep's folder (even with force).
        EngineError: no cluster (an unreachable scheduler, a protocol without
            credentials, too many workers); nothing is written.
    """
    from scilc_drake.studies.engine import (
        check_workers,
        dask_client,
        run_parallel,
        scheduler_address,
    )

    # the engine's options checked before the folder is made
    if workers is not None:
        check_workers(workers)
    if scheduler is not None:
        scheduler_address(scheduler, security)
    out = Path(out)
    started = time.perf_counter()
    folder = SweepFolder(out, spec, force)  # makes it (and removes it if unused)
    try:
        tasks = tasks_of(spec)
        results, damaged = ({}, []) if folder.replacing else folder.done()
        todo = [task for task in tasks if task["key"] not in results]
        before = len(tasks) - len(todo)
        if on_start is not None:
            on_start(before, len(todo))
        where = "no cluster (nothing to run)"
        refreshed = time.monotonic()
        with contextlib.ExitStack() as stack:
            # connect (or start the cluster) before writing anything: an
            # unreachable scheduler leaves the folder as it was
            client = (
                stack.enter_context(dask_client(workers, scheduler, security))
                if todo
                else None
            )
            folder.claim()
            try:
                if client is not None:
                    where = _describe(client, scheduler)
                    for task, result in run_parallel(run_cell, todo, client=client):
                        folder.store(result)
                        results[task["key"]] = result
                        if progress is not None:
                            progress(_label(result))
                        if time.monotonic() - refreshed > TABLE_REFRESH_S:
                            write_tables(out, spec, results)
                            refreshed = time.monotonic()
            finally:  # finished or interrupted: the tables hold every finished cell
                write_tables(out, spec, results)
                elapsed = time.perf_counter() - started
                ran = sum(1 for t in todo if t["key"] in results)
                write_json(
                    out / INVOCATIONS_FILE,
                    [
                        *_invocations(out),
                        {"ran": ran, "wall_s": elapsed, "where": where},
                    ],
                )
                write_report(out, spec, elapsed, where)
        return {
            "done_before": before,
            "ran": len(todo),
            "cells": len(tasks),
            "wall_s": time.perf_counter() - started,
            "where": where,
            "damaged": damaged,
        }
    finally:
        folder.release()


def _invocations(out: Path) -> list[dict]:
    try:
        data = json.loads((Path(out) / INVOCATIONS_FILE).read_text())
    except (OSError, ValueError):
        return []
    return data if isinstance(data, list) else []


def _label(result: dict) -> str:
    values = ", ".join(f"{k}={v}" for k, v in result["values"].items())
    return values if result["status"] == "ok" else f"{values}: {result['status']}"


def _describe(client, scheduler) -> str:
    count = len(client.scheduler_info().get("workers", {}))
    where = f"the cluster at {scheduler}" if scheduler else "a local cluster"
    return f"{where} with {count} worker process(es)"
