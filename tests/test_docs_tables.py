"""The methods page's generated tables (docs/scilc_study_tables.py): on a
tiny hand-made runs.csv the table-building functions give the numbers
worked out by hand (medians, counts, the pivot, one number for prose), and
every data file docs/learning.md cites exists."""

import json
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
sys.path.insert(0, str(DOCS))

import scilc_study_tables as tables  # noqa: E402

# pyarrow's CSV as a sweep writes it: quoted strings, an empty field is None
RUNS = """\
"basis","spread","seed","iterations_to_5pct","stays_below_5pct_from","tail_ratio","final_max_error","iterations","status","message"
"none",0.5,0,5,,0.1,0.2,20,"ok",""
"none",0.5,1,4,,0.3,0.2,20,"ok",""
"none",0.5,2,,,0.2,0.2,20,"ok",""
"none",1,0,6,12,0.4,0.2,20,"ok",""
"rate",0.5,0,3,3,0.01,0.1,20,"ok",""
"rate",0.5,1,4,5,0.03,0.1,20,"ok",""
"rate",0.5,2,2,11,0.02,0.1,20,"ok",""
"rate",1,0,,,5,3,8,"diverged","boom"
"""
ITERATIONS = """\
"basis","spread","seed","iteration","period","max_error","rms_error","max_force"
"rate",0.5,0,1,10,1,1,2
"rate",0.5,0,2,10,0.5,0.5,1
"rate",0.5,1,1,10,1,1,4
"rate",0.5,1,2,10,0.5,0.5,1
"rate",0.5,2,1,10,1,1,1
"rate",0.5,2,2,10,0.5,0.5,0.5
"""


@pytest.fixture
def study(tmp_path):
    folder = tmp_path / "tiny"
    folder.mkdir()
    (folder / "runs.csv").write_text(RUNS)
    (folder / "iterations.csv").write_text(ITERATIONS)
    (folder / "report.md").write_text(
        "# Sweep\n\n8 of 8 cells finished (sim1; axes basis (2)); cells run in "
        "1 invocation(s), 42 s in all (the last ...).\n"
    )
    return tables.StudyData(tmp_path)


def test_the_csv_is_read_as_the_sweep_wrote_it(study):
    runs = study.table("tiny")
    assert runs[0]["stays_below_5pct_from"] is None  # empty: None
    assert runs[3]["spread"] == 1.0 and isinstance(runs[3]["spread"], float)
    assert runs[0]["seed"] == 0 and runs[0]["message"] == ""


def test_the_table_by_hand(study):
    titles, rows = tables.study_table(
        study.table("tiny"),
        columns=["runs", "converged", "lucky_dips", "stays", "tail", "diverged"],
    )
    assert titles[:3] == ["basis", "spread", "runs"]
    assert rows == [
        # none 0.5: no run stays; two touched 5 % (lucky dips); tails 0.1 0.2 0.3
        ["none", "0.5", "3", "0 (0 %)", "2", "never", "0.2 [0.15, 0.25]", "0"],
        # none 1: stays from 12 of 20 is 9 iterations, under the rule's 10: a dip
        ["none", "1.0", "1", "0 (0 %)", "1", "never", "0.4 [0.4, 0.4]", "0"],
        # rate 0.5: stays from 3, 5, 11 (20 - 11 + 1 = 10: converged), median 5
        ["rate", "0.5", "3", "3 (100 %)", "0", "5", "0.02 [0.015, 0.025]", "0"],
        ["rate", "1.0", "1", "0 (0 %)", "0", "diverges", "5 [5, 5]", "1"],
    ]


def test_grouping_filters_and_stats(study):
    runs = study.table("tiny")
    titles, rows = tables.study_table(
        runs,
        group=["basis"],
        where=tables.parse_filters("spread=0.5"),
        columns=[
            "runs",
            "median_tail",
            "range:iterations_to_5pct",
            "count<=4:iterations_to_5pct",
        ],
    )
    assert rows == [
        ["none", "3", "0.2", "4-5 (1 never)", "1"],
        ["rate", "3", "0.02", "2-4", "3"],
    ]
    assert (
        tables.study_table(runs, where={"basis": ("rate",), "spread": (1.0,)})[1][0][0]
        == "rate"
    )
    with pytest.raises(tables.TableError):
        tables.study_table(runs, where={"basis": "nothing"})
    with pytest.raises(tables.TableError):
        tables.study_table(runs, where={"no_such_axis": 1})


def test_the_pivot(study):
    titles, rows = tables.study_table(
        study.table("tiny"),
        pivot=("spread", "basis"),
        cell="{stays} ({median_tail})",
        headers=["spread", "basis {value}"],
    )
    assert titles == ["spread", "basis none", "basis rate"]
    assert rows == [
        ["0.5", "never (0.2)", "5 (0.02)"],
        ["1.0", "never (0.4)", "diverges (5)"],
    ]


def test_first_step_and_prose_numbers(study):
    # max_force 2 -> 1, 4 -> 1, 1 -> 0.5: factors 0.5, 0.25, 0.5; median 0.5
    assert study.number("tiny|first_step:max_force|basis=rate; spread=0.5") == "0.5"
    # one group's statistic: tails 0.1 0.2 0.3 -> 0.2, in per cent
    assert study.number("tiny|median_tail|basis=none; spread=0.5|%.2g") == "20"
    assert study.number("tiny|converged|basis=rate; spread=0.5") == "3 (100 %)"
    # filters that leave two groups would pool them (0.1 .. 0.4 -> 0.25): refused
    with pytest.raises(tables.TableError, match="leave spread at 2 values"):
        study.number("tiny|median_tail|basis=none")
    assert study.number("tiny|runs|basis=none") == "4"  # a count may pool
    assert study.number("tiny|range:converged_from|basis=rate") == "3-11 (1 never)"
    assert study.number("tiny|wall_s|") == "42"
    with pytest.raises(tables.TableError):
        study.number("tiny|median_tail")  # no filters field


def test_an_analysis_table(study, tmp_path):
    data = {"rows": [{"key": "a", "command": "scilc analyze sim1 --json",
                      "result": {"expected_spectral_radius": 0.82579, "frequency_peak": 1.3502}}]}  # fmt: skip
    spec = {
        "label": "row",
        "columns": [
            ["radius", "radius", "{expected_spectral_radius:.3g}"],
            ["measured", "measured", "{$median_tail} ({$runs} runs)"],
        ],
        "rows": [
            {
                "key": "a",
                "label": "A",
                "study": "tiny",
                "where": "basis=rate; spread=0.5",
            },
            {"key": "a", "label": "B"},
        ],
    }
    titles, rows = tables.analysis_table(data, spec, study)
    assert titles == ["row", "radius", "measured"]
    assert rows == [["A", "0.826", "0.02 (3 runs)"], ["B", "0.826", tables.NO_RUN]]
    path = tmp_path / "a.json"
    path.write_text(json.dumps(data))
    assert tables.json_number(path, "a|frequency_peak|.2f") == "1.35"


# ---- the page's data -----------------------------------------------------------------
PAGE = (DOCS / "learning.md").read_text()


def cited_files():
    data = DOCS / "data"
    for name in re.findall(r"```\{scilc-study-table\} (\S+)", PAGE):
        yield data / "studies" / name / "runs.csv"
    for name in re.findall(r"\{scilc-study\}`([^|`]+)\|", PAGE):
        yield data / "studies" / name / "runs.csv"
    for name in re.findall(r"```\{scilc-analysis-table\} (\S+)", PAGE):
        yield data / "analysis" / f"{name}.json"
    for name in re.findall(r"\{scilc-analysis\}`([^|`]+)\|", PAGE):
        yield data / "analysis" / f"{name}.json"
    for name in re.findall(r"\{scilc-example\}`([^|`]+)\|", PAGE):
        yield data / "examples" / f"{name}.json"
    if "first_step:" in PAGE:  # read from the iterations of the studies that have it
        for name in ("model_error", "model_laws"):
            yield data / "studies" / name / "iterations.csv"
    for link in re.findall(r"\]\((results/[^)]+)\)", PAGE):
        yield DOCS / link


def test_every_data_file_the_page_cites_exists():
    files = sorted(set(cited_files()))
    assert len(files) >= 10
    missing = [str(f.relative_to(ROOT)) for f in files if not f.is_file()]
    assert not missing


def test_every_analysis_file_records_its_commands():
    for path in sorted((DOCS / "data" / "analysis").glob("*.json")):
        for row in json.loads(path.read_text())["rows"]:
            assert row["command"].startswith("scilc analyze ") and row[
                "command"
            ].endswith(" --json")


def test_the_pages_claims_on_model_error_hold():
    """What docs/learning.md says of the tables it does not show: N(10, 0.5)
    periods give the same "stays" iterations as Table I's, tails within 10 %;
    the Panda the arm's iterations, tails within a factor 2."""
    runs = tables.read_csv(DOCS / "data" / "studies" / "model_error" / "runs.csv")

    def by(where):
        keep = tables.select(runs, where)
        return {
            (r["robot"], r["model_law.model_gain_factor"], r["model_law.input_change_weight"],
             r["periods.schedule"]): r
            for r in keep
        }  # fmt: skip

    table1, gaussian = (
        by({"periods.schedule": "table1"}),
        by({"periods.schedule": "gaussian"}),
    )
    for (robot, f, w, _), run in table1.items():
        other = gaussian[(robot, f, w, "gaussian")]
        assert other["stays_below_5pct_from"] == run["stays_below_5pct_from"]
        assert abs(other["tail_ratio"] / run["tail_ratio"] - 1) < 0.1
    arm, panda = by({"robot": "paper arm"}), by({"robot": "panda"})
    for (_, f, w, schedule), run in arm.items():
        other = panda[("panda", f, w, schedule)]
        assert other["stays_below_5pct_from"] == run["stays_below_5pct_from"]
        assert 0.5 < other["tail_ratio"] / run["tail_ratio"] < 2


def test_a_quoted_filter_value_is_the_text_of_a_list_valued_axis():
    where = tables.parse_filters('noise="[0.00096, 0.00096]"; cutoff=2.0; k=[1, 2]')
    assert where == {"noise": "[0.00096, 0.00096]", "cutoff": 2.0, "k": (1, 2)}
    runs = [{"noise": "[0.00096, 0.00096]", "cutoff": 2.0, "k": 1}]
    assert tables.select(runs, where) == runs


RUN_ROLE = re.compile(r"\{scilc-run\}`([^`|]+)\|([^`]+)`")


def test_every_single_run_number_the_pages_quote_is_its_runs_own():
    import numpy as np

    from scilc_drake.core.metrics import tail_ratio

    pages = [p for p in DOCS.rglob("*.md") if "_build" not in p.parts]
    quoted = [m for page in pages for m in RUN_ROLE.findall(page.read_text())]
    assert quoted, "the realistic Panda's paragraph quotes its run"
    for name, rest in quoted:
        path = DOCS / "data" / "runs" / f"{name}.json"
        assert tables.json_number(path, rest) not in ("", "never"), (name, rest)
    # the published metrics against the run's own records, worked out here
    published = json.loads(
        (DOCS / "data" / "runs" / "panda_realistic.json").read_text()
    )
    records = published["summary"]["iterations"]
    errors = [r["max_error"] for r in records]
    assert published["first_max_error"] == errors[0]
    assert published["final_max_error"] == errors[-1]
    assert published["tail_ratio"] == pytest.approx(np.median(errors[-10:]) / errors[0])
    assert published["tail_ratio"] == pytest.approx(tail_ratio(errors))
    assert published["largest_online_phase_error_s"] == max(
        r["online_phase_error_s"] for r in records[1:]
    )
    # in per cent, as the page shows it
    assert (
        tables.json_number(
            DOCS / "data" / "runs" / "panda_realistic.json", "tail_ratio|%.2g"
        )
        == f"{100 * published['tail_ratio']:.2g}"
    )
