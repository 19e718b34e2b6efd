"""The docs' benchmark numbers against the benchmarks' own JSON
(docs/scilc_benchmarks.py renders them; no Sphinx build needed here).

Every ``scilc-benchmark FILE TABLE`` directive and every ``{bench}`` role a
page holds names a JSON file that exists, parses, carries the run's record
and the fields its table reads; each table's cells are the JSON's numbers;
and the files the docs are to cite but a page does not yet (model_laws.json,
for docs/learning.md) are checked the same way.
"""

from __future__ import annotations

import importlib.util
import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
PAGES = [page for page in sorted(DOCS.rglob("*.md")) if "_build" not in page.parts]
DIRECTIVE = re.compile(r"^```\{scilc-benchmark\}\s+(\S+)\s+(\S+)\s*$", re.M)
ROLE = re.compile(r"\{bench\}`([^`]+)`")
# (file, table) the docs need whether or not a page cites them yet
EXPECTED = [
    ("panda_benchmark.json", "trial"),
    ("panda_benchmark.json", "profile"),
    ("benchmark.json", "trial"),
    ("benchmark.json", "iterations"),
    ("sim1_paths.json", "sim1-paths"),
    ("sim1_paths.json", "sim1-agreement"),
    ("sim1_paths.json", "sim1-fine"),
    ("sim1_paths.json", "sim1-integrator"),
    ("sweep_benchmark.json", "sweep"),
    ("model_laws.json", "model-laws"),
]
RUN_FIELDS = ("script", "command", "date", "cores", "python", "drake")


def _extension():
    spec = importlib.util.spec_from_file_location(
        "scilc_benchmarks", DOCS / "scilc_benchmarks.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


bench = _extension()


def cited_tables() -> list[tuple[Path, str, str]]:
    """(the JSON file, the table, the page) of every directive in the docs."""
    found = []
    for page in PAGES:
        for target, table in DIRECTIVE.findall(page.read_text()):
            found.append(((page.parent / target).resolve(), table, page.name))
    return found


def cited_figures() -> list[tuple[str, str]]:
    return [
        (text, page.name) for page in PAGES for text in ROLE.findall(page.read_text())
    ]


def tables_to_check():
    seen = {(path, table) for path, table, _ in cited_tables()}
    seen |= {((bench.DATA / name).resolve(), table) for name, table in EXPECTED}
    return [
        pytest.param(path, table, id=f"{path.name}:{table}")
        for path, table in sorted(seen)
    ]


def test_the_docs_cite_the_benchmarks():
    cited = {(path.name, table) for path, table, _ in cited_tables()}
    # every expected table but model_laws' (docs/learning.md is to cite it)
    assert set(EXPECTED) - cited <= {("model_laws.json", "model-laws")}
    assert len(cited_figures()) >= 20


@pytest.mark.parametrize(("path", "table"), tables_to_check())
def test_each_table_has_its_json_and_its_fields(path, table):
    assert path.is_file(), path
    assert path.parent == bench.DATA, f"{path}: not in docs/data/benchmarks"
    data = json.loads(path.read_text())
    for field in RUN_FIELDS:
        assert data["run"].get(field) is not None, f"{path.name}: run.{field}"
    assert table in bench.TABLES, table
    assert bench.missing_fields(data, table) == [], path.name


def _cells(line: str) -> list[str]:
    return [cell.strip() for cell in line.strip().strip("|").split("|")]


def _check_shape(lines: list[str], rows: int) -> list[list[str]]:
    header, separator, *body = lines
    width = len(_cells(header))
    assert re.fullmatch(r"\|(-{3}:?\|)+", separator), separator
    assert separator.count("|") - 1 == width
    assert len(body) == rows, lines
    cells = [_cells(line) for line in body]
    assert all(len(row) == width for row in cells), lines
    return cells


def _load(name: str) -> dict:
    return json.loads((bench.DATA / name).read_text())


@pytest.mark.parametrize("name", ["panda_benchmark.json", "benchmark.json"])
def test_the_trial_table_is_the_json(name):
    data = _load(name)
    rows = _check_shape(bench.table_lines(data, "trial"), 2)
    for row, part in zip(rows, (data["drake"], data["scipy"]), strict=True):
        assert float(row[1]) == pytest.approx(part["wall_s"], abs=5e-5)
        assert float(row[2]) == pytest.approx(part["realtime_factor"], abs=0.5)
        assert int(row[3]) == part["steps"]
        assert int(row[4]) == part["derivative_evaluations"]
        assert float(row[5]) == pytest.approx(part["us_per_evaluation"], abs=0.5)
        assert float(row[6]) == pytest.approx(part["largest_error_m"], rel=5e-3)
        assert part["us_per_evaluation"] == pytest.approx(
            1e6 * part["wall_s"] / part["derivative_evaluations"]
        )
    assert f"rtol {data['scipy']['rtol']:g}" in rows[1][0]


def test_the_iterations_table_is_the_json():
    data = _load("benchmark.json")
    rows = _check_shape(bench.table_lines(data, "iterations"), 4)
    whole = data["whole_iteration"]
    assert float(rows[0][1]) == pytest.approx(whole["sim2_s"], abs=5e-4)
    assert float(rows[1][1]) == pytest.approx(whole["sim1_s"], abs=5e-4)
    command = data["command_line"]
    assert rows[2][1].startswith(f"{command['median_s']:.2f} ")
    assert command["median_s"] == sorted(command["runs_s"])[1]
    assert float(rows[3][1]) == pytest.approx(data["reproduce_s"], abs=0.05)


def test_the_profile_table_is_the_json():
    data = _load("panda_benchmark.json")
    parts = data["profile"]["parts"]
    rows = _check_shape(
        bench.table_lines(data, "profile"),
        len(parts) + sum(len(part["children"]) for part in parts),
    )
    shares = [part["share"] for part in parts]
    shares += [child["share"] for part in parts for child in part["children"]]
    tops = [row for row in rows if row[0]]
    assert [float(row[2].rstrip(" %")) for row in tops] == [
        round(100 * part["share"]) for part in parts
    ]
    assert 0.9 < sum(part["share"] for part in parts) <= 1 + 1e-9
    assert all(0 < share <= 1 for share in shares)


def test_the_sim1_tables_are_the_json():
    data = _load("sim1_paths.json")
    rows = _check_shape(bench.table_lines(data, "sim1-paths"), len(data["timing"]))
    for row, (method, timing) in zip(rows, data["timing"].items(), strict=True):
        assert row[0] == method
        assert float(row[1]) == pytest.approx(timing["drake_s"], abs=5e-4)
        assert float(row[2]) == pytest.approx(timing["python_s"], abs=5e-4)
        assert float(row[3]) == pytest.approx(timing["ratio"], abs=0.05)
    rows = _check_shape(bench.table_lines(data, "sim1-agreement"), 2)
    for row, (method, difference) in zip(rows, data["agreement"].items(), strict=True):
        assert row == [
            method,
            f"{difference['max_error']:.1e}",
            f"{difference['rms_error']:.1e}",
        ]
    rows = _check_shape(bench.table_lines(data, "sim1-fine"), 4)
    assert {float(row[2]) for row in rows} == {
        float(f"{paths[path]['max_error']:.1e}")
        for paths in data["against_fine"].values()
        for path in paths
    }
    rows = _check_shape(
        bench.table_lines(data, "sim1-integrator"), len(data["integrator"])
    )
    for row, run in zip(rows, data["integrator"], strict=True):
        assert row[1] == run["method"]
        assert int(row[2].replace(",", "")) == run["steps"]
        assert float(row[3]) == pytest.approx(run["seconds"], abs=5e-4)
        assert float(row[4]) == pytest.approx(run["max_error_vs_fine"], rel=0.05)


def test_the_sweep_table_is_the_json():
    data = _load("sweep_benchmark.json")
    lines = bench.table_lines(data, "sweep")
    rows = _check_shape(lines, 5 if data["loud_overhead"] else 4)
    assert rows[0][1].startswith(f"{100 * data['overhead']['overhead']:+.1f} %")
    speed = data["speed_up"]
    assert speed["speed_up"] == pytest.approx(
        speed["one_worker_s"] / speed["two_workers_s"]
    )
    assert f"speed-up {speed['speed_up']:.2f}x" in "\n".join(lines)
    for growth in data["memory"]["growth_mb"]:
        assert f"{growth:+.1f} MB" in rows[-2][1]


def test_the_model_laws_table_is_the_json():
    data = _load("model_laws.json")
    pairs = {(row["model"], row["law"]) for row in data["rows"]}
    rows = _check_shape(bench.table_lines(data, "model-laws"), len(pairs))
    assert len(data["rows"]) == len(pairs) * len(data["sizes"])
    by_key = {(row["model"], row["law"], row["N"]): row for row in data["rows"]}
    models = list(dict.fromkeys(row["model"] for row in data["rows"]))
    for row in rows:
        (model,) = [m for m in models if m.split(" (")[0] == row[0].split(" (")[0]]
        for k, size in enumerate(data["sizes"]):
            measured = by_key[model, row[1], size]
            shown = row[2 + k]
            bold = shown.startswith("**")
            value = float(shown.strip("*").removesuffix(" ms"))
            assert value == pytest.approx(measured["update_ms"], rel=0.06), row
            target = measured["target_ms"]
            assert bold == (target is not None and measured["update_ms"] > target)


def test_every_figure_the_prose_quotes_is_the_json():
    for text, page in cited_figures():
        path, rest = bench.parse_role(text)
        assert path.is_file(), f"{page}: {text}"
        data = json.loads(path.read_text())
        key, _, spec = rest.partition(":")
        shown = bench.figure(data, rest)  # raises on a key the JSON lacks
        value = bench.lookup(data, key)
        assert isinstance(value, int | float), f"{page}: {text}"
        number = float(shown.replace(",", "").removesuffix(" %"))
        if spec.endswith(" %"):
            number /= 100
        tolerance = 0.51 * 10.0 ** -int(re.search(r"\.(\d+)", spec or ".0")[1])
        if "e" in spec:
            assert number == pytest.approx(value, rel=0.05), f"{page}: {text}"
        else:
            scale = 100 if spec.endswith(" %") else 1
            assert abs(number - value) <= tolerance / scale + 1e-12, f"{page}: {text}"


def test_a_missing_field_is_named():
    data = _load("benchmark.json")
    del data["drake"]
    assert bench.missing_fields(data, "trial") == ["drake"]
    with pytest.raises(KeyError, match="drake"):
        bench.table_lines(data, "trial")
    with pytest.raises(KeyError, match="no table"):
        bench.table_lines(data, "no-such-table")
    with pytest.raises(ValueError, match="NAME:KEY"):
        bench.parse_role("ratio")


def test_the_role_formats():
    assert bench.formatted(0.0123, "+.1f %") == "+1.2 %"
    assert bench.formatted(1234.5, ",.0f") == "1,234"
    assert bench.formatted(None, ".2f") == "-"
    assert bench.lookup({"a": [{"b": 6.0}, {"b": 3.0}]}, "a.0.b/a.1.b") == 2.0
