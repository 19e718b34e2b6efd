"""The benchmarks' numbers in the docs, rendered from the scripts' own JSON.

Every benchmark script writes what it measured with ``--json FILE`` (the run's
command line, date, machine and versions beside the figures); the files the
docs cite live in ``docs/data/benchmarks/``. Nothing measured is typed by hand:

- a table: the directive ``scilc-benchmark FILE.json TABLE`` (FILE relative to
  the page, as Sphinx resolves paths; TABLE one of :data:`TABLES`)::

      ```{scilc-benchmark} ../data/benchmarks/panda_benchmark.json trial
      ```

- a number in prose: the role ``bench``, ``NAME:KEY[:SPEC]`` with NAME a file
  of ``docs/data/benchmarks/`` (without ``.json``), KEY a dotted path into it
  (list items by index; ``A/B`` the quotient of two), SPEC a format
  specification (``.2f``; ending in `` %``: the value x 100 and " %")::

      Drake / SciPy: {bench}`benchmark:ratio:.2f`.

The tables are built by :func:`table_lines` (Markdown lines, no Sphinx
needed: tests/test_docs_benchmarks.py checks them against the JSON).
"""

from __future__ import annotations

import json
import re
from pathlib import Path

DATA = Path(__file__).resolve().parent / "data" / "benchmarks"


def load(path: str | Path) -> dict:
    return json.loads(Path(path).read_text())


def lookup(data, key: str):
    """``data``'s value at a dotted ``key`` (``a.b.0.c``); ``A/B``: A's over B's."""
    if "/" in key:
        numerator, denominator = key.split("/", 1)
        return lookup(data, numerator) / lookup(data, denominator)
    value = data
    for part in key.split("."):
        if isinstance(value, list):
            value = value[int(part)]
        elif isinstance(value, dict) and part in value:
            value = value[part]
        else:
            raise KeyError(f"{key!r}: no {part!r}")
    return value


def formatted(value, spec: str = "") -> str:
    """``format(value, spec)``; a spec ending in " %" shows 100 x value and " %"
    ("+.1f %": +1.2 %); None is "-"."""
    if value is None:
        return "-"
    if spec.endswith(" %"):
        return f"{format(100 * value, spec[:-2])} %"
    return format(value, spec)


def figure(data, text: str) -> str:
    """The role's text without its file: ``KEY[:SPEC]`` of ``data``."""
    key, _, spec = text.partition(":")
    return formatted(lookup(data, key), spec)


def parse_role(text: str) -> tuple[Path, str]:
    """The role's ``NAME:KEY[:SPEC]`` -> (the JSON file, ``KEY[:SPEC]``)."""
    name, _, rest = text.strip().partition(":")
    if not name or not rest or not re.fullmatch(r"[\w.-]+", name):
        raise ValueError(f"{text!r}: expected NAME:KEY[:SPEC]")
    return DATA / f"{name.removesuffix('.json')}.json", rest


# -- the tables --------------------------------------------------------------


def _row(*cells) -> str:
    return "| " + " | ".join(str(cell) for cell in cells) + " |"


def _header(*names) -> list[str]:
    return [_row(*names), "|" + "---|" * len(names)]


def trial_lines(data: dict) -> list[str]:
    """panda_benchmark.py's and benchmark.py's trial: the diagram against the
    hand-written model at matched accuracy."""
    baseline = (
        "Pinocchio + SciPy"
        if data["run"]["script"].endswith("panda_benchmark.py")
        else "SciPy"
    )
    lines = _header(
        "what",
        "wall time (s)",
        "real-time factor",
        "steps",
        "derivative evaluations",
        "per evaluation (us)",
        "largest error vs fine reference (m)",
    )
    for name, part in (
        ("Drake diagram, one trial", data["drake"]),
        (
            f"{baseline} RK45 rtol {part_rtol(data)} (matched accuracy)",
            data["scipy"],
        ),
    ):
        lines.append(
            _row(
                name,
                f"{part['wall_s']:.4f}",
                f"{part['realtime_factor']:.0f}",
                part["steps"],
                part["derivative_evaluations"],
                f"{part['us_per_evaluation']:.0f}",
                f"{part['largest_error_m']:.2e}",
            )
        )
    return lines


def part_rtol(data: dict) -> str:
    return format(data["scipy"]["rtol"], "g")


def iterations_lines(data: dict) -> list[str]:
    """benchmark.py's whole iterations and (with --reproduce) the commands."""
    whole = data["whole_iteration"]
    lines = _header("what", "wall time (s)")
    runs = f"{whole['iterations']}-iteration runs, median of {whole['runs']}"
    lines.append(
        _row(f"Simulation II, one iteration ({runs})", f"{whole['sim2_s']:.3f}")
    )
    lines.append(
        _row(f"Simulation I, one iteration ({runs})", f"{whole['sim1_s']:.3f}")
    )
    if data.get("command_line"):
        command = data["command_line"]
        lines.append(
            _row(
                f"`{command['command']}`, the whole command (median of "
                f"{len(command['runs_s'])}; fastest / slowest)",
                f"{command['median_s']:.2f} ({command['fastest_s']:.2f} / "
                f"{command['slowest_s']:.2f})",
            )
        )
    if data.get("reproduce_s") is not None:
        lines.append(
            _row(
                "`scilc reproduce`, the whole run (once)", f"{data['reproduce_s']:.1f}"
            )
        )
    return lines


# what a profiled function is, in words (by its name, or a lambda by where it
# is: an output port's); one not here is shown by its name only
PROFILE_LABELS = {
    "ImpedanceController._calc_general": "the impedance controller",
    "HumanPartner._calc_spatial_force": "the human's spatial force on the arm",
    "IterativeLearner._record_sample": "the learner's sample log",
    "ArmKinematics.motion": "task-space kinematics",
    "ArmKinematics.bias_acceleration": "J-dot v",
    "PyCapsule.CalcInverseDynamics": "inverse dynamics",
    "PyCapsule.CalcMassMatrix": "the mass matrix",
    "PyCapsule.CalcForceElementsContribution": "force elements",
    "PyCapsule.Eval": "cache and port evaluations",
    "<lambda> (human.py:130)": "the human's force (its output port)",
    "<lambda> (human.py:138)": "the human's force rate (its output port)",
    "<lambda> (learner.py:314)": "the learner's playback (its output port)",
}


def _profile_name(name: str, top: bool) -> str:
    if name == "[self]":
        return (
            "Drake's C++ (`AdvanceTo`: the integrator, the plant's dynamics)"
            if top
            else "its own code"
        )
    label = PROFILE_LABELS.get(name) or PROFILE_LABELS.get(name.split(" (")[0])
    return f"{label}: `{name}`" if label else f"`{name}`"


def profile_lines(data: dict) -> list[str]:
    """panda_benchmark.py --profile: where the diagram's trials spend their time
    (pyinstrument, two levels under ``simulate_trial``, parts >= 1 %)."""
    profile = data["profile"]
    lines = _header("part", "of which", f"share of {profile['trials']} trials")
    for part in profile["parts"]:
        lines.append(
            _row(
                _profile_name(part["name"], True), "", formatted(part["share"], ".0f %")
            )
        )
        for child in part["children"]:
            lines.append(
                _row(
                    "",
                    _profile_name(child["name"], False),
                    formatted(child["share"], ".0f %"),
                )
            )
    return lines


def sim1_paths_lines(data: dict) -> list[str]:
    lines = _header(
        f"{data['iterations']}-iteration cell",
        "C++ path (s)",
        "Python path (s)",
        "Python / C++",
    )
    for method, timing in data["timing"].items():
        lines.append(
            _row(
                method,
                f"{timing['drake_s']:.3f}",
                f"{timing['python_s']:.3f}",
                f"{timing['ratio']:.1f}",
            )
        )
    return lines


def sim1_agreement_lines(data: dict) -> list[str]:
    """The two paths' largest relative difference over the iterations."""
    lines = _header("method", "max_error", "rms_error")
    for method, differences in data["agreement"].items():
        lines.append(
            _row(
                method,
                f"{differences['max_error']:.1e}",
                f"{differences['rms_error']:.1e}",
            )
        )
    return lines


def sim1_fine_lines(data: dict) -> list[str]:
    """Each path against the fine reference (largest relative deviation)."""
    lines = _header(
        "method", "path", "max_error vs fine reference", "rms_error vs fine reference"
    )
    names = {"drake": "C++", "python": "Python"}
    for method, paths in data["against_fine"].items():
        for path, deviations in paths.items():
            lines.append(
                _row(
                    method,
                    names.get(path, path),
                    f"{deviations['max_error']:.1e}",
                    f"{deviations['rms_error']:.1e}",
                )
            )
    return lines


def sim1_integrator_lines(data: dict) -> list[str]:
    lines = _header(
        "integrator",
        "method",
        f"steps in {data['iterations']} trials",
        "time (s), one run",
        "max_error vs fine reference",
    )
    for row in data["integrator"]:
        name = "RK3 at the knots" if row["step_at_knots"] else row["integrator"]
        lines.append(
            _row(
                name,
                row["method"],
                f"{row['steps']:,}",
                f"{row['seconds']:.3f}",
                f"{row['max_error_vs_fine']:.1e}",
            )
        )
    return lines


def sweep_lines(data: dict) -> list[str]:
    """sweep_benchmark.py: the engine's overhead, speed-up, memory, whole path."""
    goals, overhead, speed = data["goals"], data["overhead"], data["speed_up"]
    lines = _header("what", "measured", "goal")
    lines.append(
        _row(
            f"overhead per cell ({data['pairs']} alternating pairs, a cell of "
            f"{data['iterations']} iterations; median ratio)",
            f"{formatted(overhead['overhead'], '+.1f %')} (in the worker "
            f"{overhead['worker_s']:.3f} s, in a clean process {overhead['clean_s']:.3f} s)",
            f"< {formatted(goals['overhead'], '.0f %')}",
        )
    )
    if data.get("loud_overhead"):
        loud = data["loud_overhead"]
        lines.append(
            _row(
                "the same with Dask's default worker settings (`--loud`)",
                f"{formatted(loud['overhead'], '+.1f %')} (in the worker "
                f"{loud['worker_s']:.3f} s, clean {loud['clean_s']:.3f} s)",
                "",
            )
        )
    lines.append(
        _row(
            f"{data['cells']} cells in {speed['batches']} batches: 1 worker / 2 workers",
            f"{speed['one_worker_s']:.2f} s / {speed['two_workers_s']:.2f} s: speed-up "
            f"{speed['speed_up']:.2f}x",
            f">= {goals['speed_up']:g}x",
        )
    )
    lines.append(
        _row(
            f"workers' memory over {data['memory_cells']} cells",
            ", ".join(f"{growth:+.1f} MB" for growth in data["memory"]["growth_mb"]),
            f"< {goals['memory_mb']:g} MB",
        )
    )
    whole = data["whole_sweep"]
    lines.append(
        _row(
            f"`scilc sweep`'s whole path, {data['cells']} cells, 2 workers (start, store, "
            "tables, report, figures)",
            f"{whole['seconds']:.2f} s = the 2-worker cells + {whole['beyond_cells_s']:.2f} s",
            "",
        )
    )
    return lines


def _short_model(name: str) -> str:
    return name.split(" (")[0]


def model_laws_lines(data: dict) -> list[str]:
    """model_laws.py: one update per model, law and N (bold: above the target
    for its N), sigma once per law, the dense solution where it fits."""
    sizes = data["sizes"]
    rows = {(row["model"], row["law"], row["N"]): row for row in data["rows"]}
    dense_sizes = [size for size in sizes if size <= data["dense_limit"]]
    lines = [
        _row(
            "model",
            "law",
            *(f"N = {size}" for size in sizes),
            f"sigma, once per law (N = {' / '.join(map(str, sizes))})",
            *(f"dense, N = {size}" for size in dense_sizes),
            "max rel. diff",
        ),
        "|---|---|" + "---:|" * (len(sizes) + 1 + len(dense_sizes) + 1),
    ]
    pairs = list(dict.fromkeys((row["model"], row["law"]) for row in data["rows"]))
    previous = None
    for model, law in pairs:
        cells = [model if model != previous else _short_model(model), law]
        previous = model
        for size in sizes:
            update = rows[model, law, size]
            milliseconds = update["update_ms"]
            text = (
                f"{milliseconds:.2g} ms"
                if milliseconds < 100
                else f"{milliseconds:.0f} ms"
            )
            target = update.get("target_ms")
            if target is not None and milliseconds > target:
                text = f"**{text}**"
            cells.append(text)
        cells.append(
            " / ".join(f"{rows[model, law, size]['sigma_ms']:.0f}" for size in sizes)
            + " ms"
        )
        for size in dense_sizes:
            cells.append(f"{rows[model, law, size]['dense_ms']:.0f} ms")
        differences = [rows[model, law, size]["max_rel_diff"] for size in dense_sizes]
        cells.append(" / ".join(f"{d:.1e}" for d in differences) or "-")
        lines.append(_row(*cells))
    return lines


# name -> (the fields it reads, the function building its Markdown lines)
TABLES = {
    "trial": (("run.script", "drake", "scipy", "scipy.rtol"), trial_lines),
    "iterations": (("whole_iteration",), iterations_lines),
    "profile": (("profile.trials", "profile.parts"), profile_lines),
    "sim1-paths": (("iterations", "timing"), sim1_paths_lines),
    "sim1-agreement": (("agreement",), sim1_agreement_lines),
    "sim1-fine": (("against_fine",), sim1_fine_lines),
    "sim1-integrator": (("iterations", "integrator"), sim1_integrator_lines),
    "sweep": (
        ("goals", "overhead", "speed_up", "memory.growth_mb", "whole_sweep"),
        sweep_lines,
    ),
    "model-laws": (("sizes", "dense_limit", "rows"), model_laws_lines),
}


def missing_fields(data: dict, table: str) -> list[str]:
    """The fields ``table`` needs that ``data`` lacks (or holds as null)."""
    missing = []
    for key in ("run", *TABLES[table][0]):
        try:
            if lookup(data, key) is None:
                missing.append(key)
        except (KeyError, IndexError, ValueError, TypeError):
            missing.append(key)
    return missing


def table_lines(data: dict, table: str) -> list[str]:
    """The Markdown lines of ``table`` (one of TABLES) from a script's JSON."""
    if table not in TABLES:
        raise KeyError(f"no table {table!r} (one of {', '.join(TABLES)})")
    missing = missing_fields(data, table)
    if missing:
        raise KeyError(f"table {table!r}: the JSON has no {', '.join(missing)}")
    return TABLES[table][1](data)


def caption(data: dict) -> str:
    """Where a table's numbers come from: the command and when it ran."""
    run = data["run"]
    return (
        f"`{run['command']}`, {run['date'][:10]}, {run['cores']} cores, "
        f"drake {run['drake']}, Python {run['python']}"
    )


# -- Sphinx ------------------------------------------------------------------


def _sphinx_parts():
    """The directive and the role (Sphinx imported here: the functions above
    work without it, for the tests)."""
    from docutils import nodes
    from docutils.statemachine import StringList
    from sphinx.util.docutils import SphinxDirective, SphinxRole

    class BenchmarkTable(SphinxDirective):
        """``scilc-benchmark FILE.json TABLE``: a table from a benchmark's JSON,
        with the command and date it was measured on below it."""

        required_arguments = 2

        def run(self):
            path = Path(self.env.relfn2path(self.arguments[0])[1])
            self.env.note_dependency(str(path))
            try:
                data = load(path)
                lines = table_lines(data, self.arguments[1])
            except (OSError, ValueError, KeyError) as error:
                raise self.error(
                    f"scilc-benchmark {self.arguments[0]}: {error}"
                ) from None
            lines += ["", f"Measured by {caption(data)}."]
            node = nodes.container(classes=["scilc-benchmark"])
            self.state.nested_parse(
                StringList(lines, source=str(path)), self.content_offset, node
            )
            return node.children

    class BenchmarkFigure(SphinxRole):
        """``{bench}`NAME:KEY[:SPEC]```: one number of a benchmark's JSON."""

        def run(self):
            try:
                path, rest = parse_role(self.text)
                self.env.note_dependency(str(path))
                text = figure(load(path), rest)
            except (
                OSError,
                ValueError,
                KeyError,
                IndexError,
                TypeError,
                ZeroDivisionError,
            ) as error:
                message = self.inliner.reporter.error(
                    f"bench: {error}", line=self.lineno
                )
                problem = self.inliner.problematic(self.rawtext, self.rawtext, message)
                return [problem], [message]
            return [nodes.Text(text)], []

    return BenchmarkTable, BenchmarkFigure


def setup(app):
    table, role = _sphinx_parts()
    app.add_directive("scilc-benchmark", table)
    app.add_role("bench", role())
    return {"parallel_read_safe": True, "parallel_write_safe": True}
