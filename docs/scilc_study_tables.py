"""Tables and numbers of the docs pages, from the runs' own outputs.

``scilc-study-table NAME``: a study's table from ``docs/data/studies/NAME/runs.csv``
(what ``scripts/docs_results.py`` published), its statistics those of the
sweep's report (:func:`scilc_drake.studies.report.summarize`, called on the
rows)::

    ```{scilc-study-table} pace_spread
    :group: pace_basis, period_std_s        (default: every axis but seed)
    :where: robot=paper arm; periods.schedule=table1
    :columns: runs, converged, median_stays_from, tail
    :headers: ...; ...                      (optional: one per column)
    ```

    ```{scilc-study-table} model_error
    :where: robot=paper arm; periods.schedule=table1
    :pivot: model_law.model_gain_factor, model_law.input_change_weight
    :cell: {stays} ({median_tail})
    :headers: f; w = {value}                (the corner; each column's)
    ```

A column is a grouping axis, a statistic of ``summarize`` (``runs``,
``converged``, ``lucky_dips``, ``median_stays_from``, ``median_tail``,
``tail_q1``, ``tail_q3``, ``diverged``, ``failed``), ``tail`` (median [q1,
q3]), ``stays`` (the median iteration it stays <= 5 % from; ``diverges``
when every run diverged) or ``STAT:COLUMN`` over the group's runs (``min``,
``max``, ``range``, ``median``, ``values`` of a runs.csv column or of
``converged_from`` (the report's rule per run); ``count<=V`` (or ``<``,
``>=``, ``>``, ``==``) the runs whose value is;
``first_step`` of an iterations.csv column: iteration 2 / iteration 1, the
median over the runs).

``{scilc-study}`NAME|STAT|FILTERS[|FORMAT]```: one number in prose, the
statistic over the runs the filters keep (one group), e.g.
``{scilc-study}`pace_basis|median_tail|pace_basis=none|%.2g``` (``%``: in
per cent).

``scilc-analysis-table NAME``: a table of ``docs/data/analysis/NAME.json``
(what ``scripts/docs_analysis.py`` wrote from ``scilc analyze --json``); its
content is YAML: ``label`` (the first column's title), ``columns`` (a list
of ``[title, template]``) and ``rows`` (each ``key``: the JSON row, ``label``,
and a template per column that differs). A template's ``{field}`` or
``{field:FORMAT}`` is the row's analysis figure; ``{NAME|STAT|FILTERS}`` is
a measurement from a study, as in the role.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from types import SimpleNamespace

try:
    from docutils import nodes
    from docutils.parsers.rst import directives
    from sphinx.util.docutils import SphinxDirective, SphinxRole
except ImportError:  # the table functions run without Sphinx (make test's venv)
    nodes = None
    directives = SimpleNamespace(unchanged=None)
    SphinxDirective = SphinxRole = object

# report statistics a prose number may take over several groups (the count)
POOLED_STATS = ("runs",)
NUMBER_FORMAT = ".3g"  # the sweep report's (scilc_drake.studies.report)
ANALYSIS_FORMAT = ".4g"
# runs.csv's columns that are not axes (scilc_drake.studies.tables)
RESULT_COLUMNS = {
    "iterations_to_5pct", "stays_below_5pct_from", "force_iterations_to_5pct",
    "tail_ratio", "final_max_error", "iterations", "status", "message", "run",
}  # fmt: skip
ITERATION_COLUMNS = {"iteration", "period", "max_error", "rms_error", "max_force"}
HEADERS = {
    "runs": "runs",
    "converged": "converged",
    "lucky_dips": "lucky dips",
    "median_stays_from": "median iteration it stays <= 5 % from",
    "stays": "median iteration it stays <= 5 % from",
    "tail": "tail: median [q1, q3]",
    "median_tail": "tail (median)",
    "tail_q1": "tail q1",
    "tail_q3": "tail q3",
    "diverged": "diverged",
    "failed": "failed",
}
STATS = ("min", "max", "range", "median", "values", "first_step")
COUNT = re.compile(r"count(<=|>=|<|>|==)(.+)")
PLACEHOLDER = re.compile(r"\{([^{}]+)\}")


class TableError(ValueError):
    """A table or number the data cannot give (one line)."""


# ---- the data -----------------------------------------------------------------------
def read_csv(path: Path) -> list[dict]:
    """A study's table as the sweep wrote it (pyarrow's CSV: an empty unquoted
    field is None, true/false booleans, numbers typed per column)."""
    import pyarrow.csv as pa_csv

    return pa_csv.read_csv(path).to_pylist()


def parse_value(text: str):
    """A filter's value as runs.csv's reader types it."""
    text = text.strip()
    if text in ("", "None", "null"):
        return None
    if text in ("true", "false"):
        return text == "true"
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def parse_filters(text: str | None) -> dict:
    """``a=1; b=paper arm; c=[0.4, 0.5]`` -> {'a': 1, 'b': 'paper arm',
    'c': (0.4, 0.5)} (a list: any of its values); a value in double quotes
    is that text as it is (``d="[0.00096, 0.00096]"``: a list-valued axis)."""
    where = {}
    for item in (text or "").split(";"):
        if not item.strip():
            continue
        name, equals, value = item.partition("=")
        if not equals:
            raise TableError(f"filter {item.strip()!r} is not NAME=VALUE")
        value = value.strip()
        if len(value) >= 2 and value[0] == value[-1] == '"':
            where[name.strip()] = value[1:-1]
        elif value.startswith("[") and value.endswith("]"):
            where[name.strip()] = tuple(parse_value(v) for v in value[1:-1].split(","))
        else:
            where[name.strip()] = parse_value(value)
    return where


def _matches(value, wanted) -> bool:
    return value in wanted if isinstance(wanted, tuple) else value == wanted


def select(runs: list[dict], where: dict) -> list[dict]:
    if runs:
        missing = sorted(set(where) - set(runs[0]))
        if missing:
            raise TableError(f"the table has no column {missing[0]!r}")
    return [r for r in runs if all(_matches(r[k], v) for k, v in where.items())]


def axes_of(runs: list[dict]) -> list[str]:
    return [c for c in (runs[0] if runs else {}) if c not in RESULT_COLUMNS]


def groups(runs: list[dict], group: list[str]) -> list[tuple[dict, list[dict]]]:
    """summarize's rows, each with its runs (same grouping, same order)."""
    from scilc_drake.studies.report import summarize

    members: dict[tuple, list[dict]] = {}
    for run in runs:
        members.setdefault(tuple(run[n] for n in group if n != "seed"), []).append(run)
    spec = SimpleNamespace(axes=dict.fromkeys(group))  # what summarize reads
    names = [n for n in group if n != "seed"]
    return [
        (row, members[tuple(row[n] for n in names)]) for row in summarize(spec, runs)
    ]


# ---- formatting ----------------------------------------------------------------------
def fmt(value, number_format: str = NUMBER_FORMAT) -> str:
    """As the sweep's report prints (None: 'never')."""
    if value is None:
        return "never"
    if isinstance(value, bool | int | str):
        return str(value)
    if number_format.startswith("%"):
        return f"{100 * value:{number_format[1:] or NUMBER_FORMAT}}"
    return f"{value:{number_format}}"


def _range(values: list, number_format: str = NUMBER_FORMAT) -> str:
    known = [v for v in values if v is not None]
    if not known:
        return "never"
    low, high = min(known), max(known)
    text = (
        fmt(low, number_format)
        if low == high
        else f"{fmt(low, number_format)}-{fmt(high, number_format)}"
    )
    missing = len(values) - len(known)
    return text + (f" ({missing} never)" if missing else "")


def first_step(iterations: list[dict], runs: list[dict], column: str) -> float:
    """Iteration 2's ``column`` over iteration 1's, the median over ``runs``."""
    import numpy as np

    if not runs:
        raise TableError("first_step: no run matches")
    axes = [c for c in iterations[0] if c not in ITERATION_COLUMNS]
    wanted = {tuple(r[a] for a in axes) for r in runs}
    by_run: dict[tuple, dict] = {}
    for row in iterations:
        key = tuple(row[a] for a in axes)
        if key in wanted:
            by_run.setdefault(key, {})[row["iteration"]] = row[column]
    ratios = [
        values[2] / values[1]
        for values in by_run.values()
        if values.get(1) and values.get(2) is not None
    ]
    if len(ratios) != len(wanted):
        raise TableError(f"first_step: a run has no iteration 2 of {column!r}")
    return float(np.median(ratios))


def statistic(
    name: str, summary: dict, members: list[dict], iterations=None, number_format=None
) -> str:
    """One cell: a summarize field, tail, stays or STAT:COLUMN."""
    number_format = number_format or NUMBER_FORMAT
    if ":" in name:
        stat, _, column = name.partition(":")
        counted = COUNT.fullmatch(stat)
        if counted:  # count<=5:COLUMN: the runs whose value is <= 5 (None: not)
            bound = float(counted.group(2))
            compare = {
                "<=": lambda v: v <= bound, ">=": lambda v: v >= bound,
                "<": lambda v: v < bound, ">": lambda v: v > bound,
                "==": lambda v: v == bound,
            }[counted.group(1)]  # fmt: skip
            if members and column not in members[0]:
                raise TableError(f"the runs table has no column {column!r}")
            values = [m[column] for m in members]
            return str(sum(1 for v in values if v is not None and compare(v)))
        if stat not in STATS:
            raise TableError(f"unknown statistic {stat!r} (one of {', '.join(STATS)})")
        if stat == "first_step":
            if iterations is None:
                raise TableError("first_step needs the study's iterations.csv")
            return fmt(first_step(iterations, members, column), number_format)
        if column == "converged_from":  # the report's rule, per run
            from scilc_drake.studies.report import converged_from

            values = [converged_from(m) for m in members]
        elif members and column not in members[0]:
            raise TableError(f"the runs table has no column {column!r}")
        else:
            values = [m[column] for m in members]
        if stat == "range":
            return _range(values, number_format)
        if stat == "values":
            return ", ".join(dict.fromkeys(fmt(v, number_format) for v in values))
        known = [v for v in values if v is not None]
        if not known:
            return fmt(None)
        if stat == "median":
            import numpy as np

            return fmt(float(np.median(known)), number_format)
        return fmt(min(known) if stat == "min" else max(known), number_format)
    if name == "tail":
        return (
            f"{fmt(summary['median_tail'], number_format)} "
            f"[{fmt(summary['tail_q1'], number_format)}, "
            f"{fmt(summary['tail_q3'], number_format)}]"
        )
    if name == "converged":
        share = 100 * summary["converged"] / summary["runs"]
        return f"{summary['converged']} ({share:.0f} %)"
    if name == "stays":
        if summary["diverged"] == summary["runs"]:
            return "diverges"
        return fmt(summary["median_stays_from"])
    if name not in summary:
        raise TableError(f"unknown column {name!r}")
    return fmt(summary[name], number_format)


# ---- the tables, callable without Sphinx ---------------------------------------------
def study_table(
    runs: list[dict],
    *,
    group: list[str] | None = None,
    where: dict | None = None,
    columns: list[str] | None = None,
    headers: list[str] | None = None,
    pivot: tuple[str, str] | None = None,
    cell: str = "{stays} ({median_tail})",
    iterations: list[dict] | None = None,
) -> tuple[list[str], list[list[str]]]:
    """A study's table: (headers, rows of cells), from its runs.csv rows."""
    kept = select(runs, where or {})
    if not kept:
        raise TableError(f"no run matches {where}")
    if pivot is not None:
        return _pivot(kept, pivot, cell, headers, iterations)
    group = list(group if group is not None else axes_of(runs))
    group = [g for g in group if g != "seed"]
    columns = list(columns or ["runs", "converged", "lucky_dips", "stays", "tail"])
    titles = [*group, *(HEADERS.get(c, c) for c in columns)]
    if headers:
        if len(headers) != len(titles):
            raise TableError(f"{len(headers)} headers for {len(titles)} columns")
        titles = headers
    rows = [
        [*(str(summary[g]) for g in group),
         *(statistic(c, summary, members, iterations) for c in columns)]
        for summary, members in groups(kept, group)
    ]  # fmt: skip
    return titles, rows


def _fill(template: str, value) -> str:
    return PLACEHOLDER.sub(lambda m: value(m.group(1).strip()), template)


def _pivot(runs, pivot, cell, headers, iterations):
    across, down = pivot  # rows, columns
    cells = {
        (summary[across], summary[down]): _fill(
            cell, lambda name, s=summary, m=members: statistic(name, s, m, iterations)
        )
        for summary, members in groups(runs, [across, down])
    }
    row_values = list(dict.fromkeys(k[0] for k in cells))
    column_values = list(dict.fromkeys(k[1] for k in cells))
    corner, column_title = (headers or [across, f"{down} = {{value}}"])[:2]
    titles = [corner, *(column_title.replace("{value}", str(v)) for v in column_values)]
    rows = [
        [str(r), *(cells.get((r, c), "") for c in column_values)] for r in row_values
    ]
    return titles, rows


class StudyData:
    """The studies' files under ``docs/data/studies`` (each read once)."""

    def __init__(self, root: Path, note=None):
        self.root = Path(root)
        self.note = note or (lambda path: None)
        self._cache: dict[Path, list[dict]] = {}

    def table(self, study: str, name: str = "runs") -> list[dict]:
        path = self.root / study / f"{name}.csv"
        if not path.is_file():
            raise TableError(f"no {path.name} for study {study!r} ({path})")
        self.note(path)
        if path not in self._cache:
            self._cache[path] = read_csv(path)
        return self._cache[path]

    def wall_s(self, study: str) -> str:
        """The seconds the sweep's report gives (all its invocations')."""
        path = self.root / study / "report.md"
        self.note(path)
        found = re.search(
            r"(\d+) s in all|finished \([^)]*\); (\d+) s on", path.read_text()
        )
        if found is None:
            raise TableError(f"{path}: no time in the report")
        return found.group(1) or found.group(2)

    def number(self, text: str) -> str:
        """``NAME|STAT|FILTERS[|FORMAT]``: one statistic of the runs kept
        (``wall_s``: the sweep's time, from its report)."""
        parts = [p.strip() for p in text.split("|")]
        if not 3 <= len(parts) <= 4:
            raise TableError(f"{text!r} is not NAME|STAT|FILTERS[|FORMAT]")
        study, stat, filters = parts[:3]
        if stat == "wall_s":
            return self.wall_s(study)
        runs = select(self.table(study), parse_filters(filters))
        if not runs:
            raise TableError(f"{text!r}: no run matches")
        # a report's statistic (median_tail, converged, ...) is of one group:
        # filters that leave several would silently pool them; a range, min,
        # max or count over the runs kept (STAT:COLUMN) may span groups
        if stat not in POOLED_STATS and ":" not in stat:
            for axis in axes_of(runs):
                values = {repr(run[axis]) for run in runs}
                if axis != "seed" and len(values) > 1:
                    raise TableError(
                        f"{text!r}: the filters leave {axis} at {len(values)} "
                        "values; name one (a statistic is of one group)"
                    )
        iterations = self.table(study, "iterations") if "first_step" in stat else None
        ((summary, members),) = groups(runs, [])
        return statistic(
            stat, summary, members, iterations, parts[3] if len(parts) == 4 else None
        )


NO_RUN = "(no study has the run)"


def analysis_table(
    data: dict, spec: dict, studies: StudyData
) -> tuple[list[str], list[list[str]]]:
    """An analysis table from ``docs/data/analysis/NAME.json`` and its spec:
    ``label`` (the first column's title), ``columns`` ([id, title, template]
    each) and ``rows`` (``key``, ``label``, ``study`` and ``where``: the runs
    a ``{$STAT[|FORMAT]}`` measures; a template per column id that differs).
    A row without a study shows NO_RUN where a template measures."""
    results = {row["key"]: row["result"] for row in data["rows"]}
    columns = spec["columns"]
    titles = [spec.get("label", ""), *(title for _, title, _ in columns)]
    rows = []
    for row in spec["rows"]:
        if row["key"] not in results:
            raise TableError(f"the analysis has no row {row['key']!r}")
        result = results[row["key"]]

        def value(name, result=result, row=row):
            if name.startswith("$"):
                stat, _, number_format = name[1:].partition("|")
                text = f"{row['study']}|{stat}|{row.get('where', '')}"
                return studies.number(
                    text + (f"|{number_format}" if number_format else "")
                )
            if "|" in name:
                return studies.number(name)
            field, _, number_format = name.partition(":")
            if field not in result:
                raise TableError(f"the analysis has no figure {field!r}")
            return fmt(result[field], number_format or ANALYSIS_FORMAT)

        cells = []
        for key, _, template in columns:
            template = str(row.get(key, template))
            if "{$" in template and "study" not in row:
                cells.append(NO_RUN)
            else:
                cells.append(_fill(template, value))
        rows.append([row.get("label", row["key"]), *cells])
    return titles, rows


# ---- Sphinx --------------------------------------------------------------------------
def table_node(titles: list[str], rows: list[list[str]]) -> nodes.table:
    table = nodes.table(classes=["scilc-generated"])
    group = nodes.tgroup(cols=len(titles))
    table += group
    for _ in titles:
        group += nodes.colspec(colwidth=1)

    def line(cells):
        row = nodes.row()
        for text in cells:
            entry = nodes.entry()
            entry += nodes.paragraph(text, text)
            row += entry
        return row

    head = nodes.thead()
    head += line(titles)
    body = nodes.tbody()
    for cells in rows:
        body += line(cells)
    group += head
    group += body
    return table


def _list(text: str | None, separator: str = ",") -> list[str] | None:
    if text is None:
        return None
    return [item.strip() for item in text.split(separator) if item.strip()]


class _Data:
    def studies(self) -> StudyData:
        root = Path(self.env.srcdir) / "data" / "studies"
        return StudyData(root, lambda path: self.env.note_dependency(str(path)))


class StudyTable(_Data, SphinxDirective):
    required_arguments = 1  # the study's name
    option_spec = {
        "group": directives.unchanged,
        "where": directives.unchanged,
        "columns": directives.unchanged,
        "headers": directives.unchanged,
        "pivot": directives.unchanged,
        "cell": directives.unchanged,
    }

    def run(self):
        studies = self.studies()
        name = self.arguments[0]
        try:
            pivot = _list(self.options.get("pivot"))
            if pivot is not None and len(pivot) != 2:
                raise TableError(":pivot: is ROW_AXIS, COLUMN_AXIS")
            columns = _list(self.options.get("columns"))
            wants_iterations = "first_step" in " ".join(
                [*(columns or []), self.options.get("cell", "")]
            )
            titles, rows = study_table(
                studies.table(name),
                group=_list(self.options.get("group")),
                where=parse_filters(self.options.get("where")),
                columns=columns,
                headers=_list(self.options.get("headers"), ";"),
                pivot=tuple(pivot) if pivot else None,
                cell=self.options.get("cell", "{stays} ({median_tail})"),
                iterations=studies.table(name, "iterations")
                if wants_iterations
                else None,
            )
        except TableError as error:
            raise self.error(f"scilc-study-table {name}: {error}") from None
        return [table_node(titles, rows)]


class AnalysisTable(_Data, SphinxDirective):
    required_arguments = 1  # docs/data/analysis/NAME.json
    has_content = True

    def run(self):
        import yaml

        name = self.arguments[0]
        path = Path(self.env.srcdir) / "data" / "analysis" / f"{name}.json"
        try:
            if not path.is_file():
                raise TableError(f"no {path}")
            self.env.note_dependency(str(path))
            spec = yaml.safe_load("\n".join(self.content))
            titles, rows = analysis_table(
                json.loads(path.read_text()), spec, self.studies()
            )
        except (TableError, KeyError, TypeError, yaml.YAMLError) as error:
            raise self.error(f"scilc-analysis-table {name}: {error}") from None
        return [table_node(titles, rows)]


def json_number(path: Path, text: str) -> str:
    """``KEY|FIELD[|FORMAT]`` of an analysis file (its row KEY's figure),
    ``STAT:COLUMN|FILTERS[|FORMAT]`` of a file of rows (an example's) or
    ``FIELD|FORMAT`` of the file itself (an example's ``wall_s``)."""
    data = json.loads(Path(path).read_text())
    parts = [p.strip() for p in text.split("|")]
    if not 2 <= len(parts) <= 3:
        raise TableError(f"{text!r} is not KEY|FIELD[|FORMAT] or STAT:COLUMN|FILTERS")
    number_format = parts[2] if len(parts) == 3 else None
    if parts[0] in data and parts[0] != "rows":  # the file's own field (wall_s)
        return fmt(data[parts[0]], parts[1] or ANALYSIS_FORMAT)
    if ":" in parts[0]:  # rows
        members = select(data["rows"], parse_filters(parts[1]))
        if not members:
            raise TableError(f"{text!r}: no row matches")
        return statistic(parts[0], {}, members, None, number_format)
    if not all("key" in row for row in data.get("rows", [])):
        raise TableError(f"{Path(path).name} has no field {parts[0]!r}")
    results = {row["key"]: row["result"] for row in data["rows"]}
    if parts[0] not in results or parts[1] not in results[parts[0]]:
        raise TableError(f"{text!r}: no such row or figure in {Path(path).name}")
    return fmt(results[parts[0]][parts[1]], number_format or ANALYSIS_FORMAT)


class _Number(_Data, SphinxRole):
    def run(self):
        try:
            text = self.number(self.text)
        except (TableError, OSError, KeyError, ValueError, TypeError) as error:
            message = self.inliner.reporter.error(
                f"{self.name}: {error}", line=self.lineno
            )
            return [self.inliner.problematic(self.rawtext, self.rawtext, message)], [
                message
            ]
        return [nodes.Text(text)], []


class StudyNumber(_Number):
    """``{scilc-study}`NAME|STAT|FILTERS[|FORMAT]```."""

    def number(self, text):
        return self.studies().number(text)


class FileNumber(_Number):
    """``{scilc-analysis}`NAME|KEY|FIELD[|FORMAT]``` (docs/data/analysis) and
    ``{scilc-example}`NAME|STAT:COLUMN|FILTERS[|FORMAT]``` (docs/data/examples)
    and ``{scilc-run}`NAME|FIELD|FORMAT``` (docs/data/runs: a single run's
    metrics, what ``scripts/docs_results.py NAME`` published)."""

    def __init__(self, folder: str):
        self.folder = folder

    def number(self, text):
        name, _, rest = text.partition("|")
        path = Path(self.env.srcdir) / "data" / self.folder / f"{name.strip()}.json"
        if not path.is_file():
            raise TableError(f"no {path}")
        self.env.note_dependency(str(path))
        return json_number(path, rest)


def setup(app):
    app.add_directive("scilc-study-table", StudyTable)
    app.add_directive("scilc-analysis-table", AnalysisTable)
    app.add_role("scilc-study", StudyNumber())
    app.add_role("scilc-analysis", FileNumber("analysis"))
    app.add_role("scilc-example", FileNumber("examples"))
    app.add_role("scilc-run", FileNumber("runs"))  # a single run's metrics
    return {"parallel_read_safe": True, "parallel_write_safe": True}
