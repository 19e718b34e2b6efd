"""A study's report, its numbers read from its runs table (``runs.parquet``).

A sweep's report is its statistics over seeds (:func:`sweep_report`). A
study whose spec has a ``report`` section fills a Markdown template
(``scilc_drake/studies/templates/NAME.md``) whose placeholders are the only
numbers in it::

    {{ sim1_stretch_speed.iterations_to_5pct }}    a run's metric (runs table)
    {{ sim2_eq27_stretch.bound_24 | .3g }}         ... with a format
    {{ sim2_eq27_stretch.C_B | nonzero }}          a matrix's nonzero entries
    {{ panda_stretch_noise_high | stopped }}       '' or '; the run stopped: why'
    {{ table sim1 }}                               a table of the spec's report
    {{ study.wall_s | .0f }}                       the study's time, cores, ...

A run the study did not run (run smaller: ``--only``) prints ``n/a``; a
metric that is None prints its ``when_none`` ('never' for an iteration never
reached).
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np

from scilc_drake.core.errors import InputError
from scilc_drake.core.metrics import METRICS, STAY_WINDOW, TAIL_ITERATIONS
from scilc_drake.core.metrics import converged_from as converged_rule
from scilc_drake.core.results import write_text
from scilc_drake.studies.spec import StudySpec

PLACEHOLDER = re.compile(r"\{\{\s*(.*?)\s*\}\}")
TEMPLATES = Path(__file__).resolve().parent / "templates"


class TemplateError(InputError):
    """A report template names what the study does not have (one line)."""


# ---- a sweep's statistics -------------------------------------------------------------
def group_axes(spec: StudySpec) -> list[str]:
    """The axes a statistic is taken over seeds within (all but seed)."""
    return [name for name in spec.axes if name != "seed"]


def converged_from(run: dict) -> int | None:
    """The converged rule (:func:`scilc_drake.core.metrics.converged_from`)
    on a runs-table row."""
    return converged_rule(run["stays_below_5pct_from"], run["iterations"])


def summarize(spec: StudySpec, runs: list[dict]) -> list[dict]:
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


def timing(info: dict) -> str:
    ran = [i for i in info["invocations"] if i["ran"]]
    if ran:
        return (
            f"cells run in {len(ran)} invocation(s), {sum(i['wall_s'] for i in ran):.0f} s "
            f"in all (the last to run cells: {ran[-1]['ran']} cells in "
            f"{ran[-1]['wall_s']:.0f} s on {ran[-1]['where']})"
        )
    return f"{info['elapsed_s']:.0f} s on {info['where']}"


def sweep_report(spec: StudySpec, runs: list[dict], info: dict) -> list[str]:
    """The lines of a sweep's report.md (before its figures)."""
    groups = summarize(spec, runs)
    names = group_axes(spec)
    seeds = len(spec.axes.get("seed", [None]))
    lines = [
        f"# Sweep: {Path(spec.source).name}",
        "",
        f"{len(runs)} of {len(spec.cells())} cells finished "
        f"({', '.join(spec.simulations)}; axes "
        + ", ".join(f"{n} ({len(v)})" for n, v in spec.axes.items())
        + f"); {timing(info)}. Numbers read from `runs.parquet`.",
        "",
        '"Converged" counts the runs whose max_error *stays* at or below 5 % of '
        "iteration 1 from some iteration to the last, through at least the last "
        f"{STAY_WINDOW} iterations (the last half of a shorter run); a run that "
        "touches 5 % and rises again, or "
        'dips below it only at the end, is a "lucky dip", not convergence. The '
        f"tail is the median of the last {TAIL_ITERATIONS} iterations over "
        f"iteration 1 (median and interquartile range over the {seeds} seed(s)).",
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
    return lines


# ---- a template's report ---------------------------------------------------------------
def format_number(value, number_format: str = ".4g", when_none: str = "never") -> str:
    """How a report prints a value (tests parse it back)."""
    if value is None:
        return when_none
    if isinstance(value, bool) or isinstance(value, int) or isinstance(value, str):
        return str(value)
    return f"{value:{number_format}}"


def _filtered(value, column: str, filters: list[str], row: dict, default: str):
    when_none = METRICS[column].when_none if column in METRICS else "n/a"
    number_format = default
    for name in filters:
        if name == "nonzero":  # a matrix (JSON text): its nonzero entries
            matrix = json.loads(value) if isinstance(value, str) else value
            entries = [] if matrix is None else np.ravel(matrix).tolist()
            return ", ".join(format_number(v, number_format) for v in entries if v != 0)
        if name == "ok_or_stopped":
            return "ok" if value == "ok" else "stopped"
        if name == "code":
            return f"`{value}`"
        if name == "stopped":
            if row["status"] == "ok":
                return ""
            return f"; the run stopped: {str(row['message'])[:160]}"
        if re.fullmatch(r"\.\d+[efg%]", name):
            number_format = name
            continue
        raise TemplateError(f"report template: unknown filter {name!r}")
    return format_number(value, number_format, when_none)


def _expression(text: str) -> tuple[str, list[str]]:
    head, *filters = (piece.strip() for piece in text.split("|"))
    return head, filters


def _cell(row: dict, expression: str, default: str, finished_only=False) -> str:
    column, filters = _expression(expression)
    if column == "." or column == "":
        value = None
    elif column not in row:
        raise TemplateError(f"report template: the runs table has no {column!r}")
    elif finished_only and column in METRICS and row["status"] != "ok":
        return "never"  # a run that stopped reached no result
    else:
        value = row[column]
    return _filtered(value, column, filters, row, default)


def _table(rows: list[dict], table: dict, default: str, finished_only=False) -> str:
    where = table.get("rows", {})
    columns = table["columns"]
    lines = [
        "| " + " | ".join(title for title, _ in columns) + " |",
        "|" + "---|" * len(columns),
    ]
    for row in rows:
        if all(row.get(axis) == value for axis, value in where.items()):
            cells = [
                _cell(row, source, default, finished_only) for _, source in columns
            ]
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def render(template: str, spec: StudySpec, rows: list[dict], info: dict) -> str:
    """``template`` with each ``{{ ... }}`` filled from the runs table ``rows``
    (each with its run's name) and ``info`` (the study's: wall_s, where, cores)."""
    report = spec.report or {}
    default = report.get("number_format", ".4g")
    finished_only = report.get("finished_only", False)  # metrics of 'ok' runs only
    by_name = {row["run"]: row for row in rows}

    def fill(match) -> str:
        text = match.group(1)
        if text.startswith("table "):
            name = text.split(None, 1)[1].strip()
            if name not in report.get("tables", {}):
                raise TemplateError(f"report template: no table {name!r} in the spec")
            return _table(rows, report["tables"][name], default, finished_only)
        head, filters = _expression(text)
        run, _, column = head.partition(".")
        if run == "study":
            return _filtered(info.get(column), column, filters, {}, default)
        if run not in by_name:
            if run not in spec.all_run_names():
                raise TemplateError(f"report template: the study has no run {run!r}")
            return "n/a"  # not run this time (--only)
        expression = "|".join([column or ".", *filters])
        return _cell(by_name[run], expression, default, finished_only)

    return PLACEHOLDER.sub(fill, template)


def check_report(spec: StudySpec) -> None:
    """The spec's report section and template are whole: every placeholder
    names a run, a column, a table and filters the study has (rendered once on
    empty rows). TemplateError otherwise."""
    from scilc_drake.studies.tables import RUN_NAME_COLUMN, run_columns

    report = spec.report
    if not isinstance(report.get("template"), str):
        raise TemplateError("report: template must name a file in studies/templates")
    tables = report.get("tables", {})
    for name, table in tables.items() if isinstance(tables, dict) else [(0, 0)]:
        columns = table.get("columns") if isinstance(table, dict) else None
        if not (
            isinstance(columns, list)
            and all(isinstance(c, list) and len(c) == 2 for c in columns)
            and isinstance(table.get("rows", {}), dict)
        ):
            raise TemplateError(
                f"report table {name}: columns is a list of [title, field] "
                "and rows a mapping of axes to values"
            )
    empty = dict.fromkeys(run_columns(spec))
    rows = [
        {**empty, **values, RUN_NAME_COLUMN: spec.run_name(values), "status": "ok",
         "message": ""}
        for values in spec.cells()
    ]  # fmt: skip
    info = dict.fromkeys(["wall_s", "where", "cores", "converged_fraction"])
    render(template_text(spec), spec, rows, info)


def template_text(spec: StudySpec) -> str:
    """The spec's template: a file beside the spec, else one of the package's
    (``scilc_drake/studies/templates``)."""
    name = spec.report["template"]
    beside = Path(spec.source).parent / name
    path = beside if beside.is_file() else TEMPLATES / name
    try:
        return path.read_text()
    except (OSError, UnicodeDecodeError) as error:
        why = getattr(error, "strerror", None) or "not UTF-8 text"
        raise TemplateError(f"report template {name}: {why}") from None


# ---- the files a study writes from its runs ------------------------------------------
def period_table(runs, path: Path) -> Path | None:
    """Every run's periods (from its trajectories), a column per run."""
    periods = {}
    for name in runs.names():
        data = runs.trajectories(name)
        if data is not None and "periods" in data:
            periods[name] = data["periods"]
    if not periods:
        return None
    names = list(periods)
    lines = ["# Periods every run used (s)", ""]
    lines.append("| iteration | " + " | ".join(f"`{n}`" for n in names) + " |")
    lines.append("|---|" + "---|" * len(names))
    for i in range(max(len(p) for p in periods.values())):
        cells = [f"{periods[n][i]:.4f}" if i < len(periods[n]) else "" for n in names]
        lines.append(f"| {i + 1} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "Simulation II uses Table I of the paper for the even iterations; the odd",
        "ones last Td = 10 s and the table repeats after iteration 20.",
    ]
    write_text(path, "\n".join(lines) + "\n")
    return path


def summaries(runs, path: Path) -> Path | None:
    """Every run's summary.json in one file, by run name (for readers and tests)."""
    data = {name: runs.summary(name) for name in runs.names()}
    write_text(path, json.dumps(data, indent=2) + "\n")
    return path


FILE_WRITERS = {"period_table": period_table, "summaries": summaries}
