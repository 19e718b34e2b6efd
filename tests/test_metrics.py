"""The study metrics and the one converged rule, on sequences worked out by hand."""

import json

import pytest

from scilc_drake.core import metrics
from scilc_drake.core.metrics import (
    METRICS,
    RUN_METRICS,
    converged_from,
    first_at_or_below,
    run_metrics,
    stays_at_or_below_from,
    tail_ratio,
)
from tests.helpers import read_csv, run_cli


def records(errors, forces=None, **measures):
    rows = [{"iteration": k + 1, "max_error": e} for k, e in enumerate(errors)]
    for k, row in enumerate(rows):
        if forces is not None:
            row["max_force"] = forces[k]
        for name, values in measures.items():
            if values[k] is not None:
                row[name] = values[k]
    return rows


@pytest.mark.parametrize(
    "errors, first, stays",
    [
        ([1.0, 0.5, 0.04, 0.2, 0.03, 0.02], 3, 5),  # touches at 3, rises, stays from 5
        ([1.0, 0.04, 0.03], 2, 2),
        ([1.0, 0.5, 0.2], None, None),
        ([1.0, 0.04, 0.4, 0.3, 0.45], 2, None),  # a lucky dip: it ends above
        ([2.0, 0.1, 0.05], 2, 2),  # 5 % of 2.0 is 0.1: at it counts
        ([2.0, 0.10000001], None, None),
    ],
)
def test_first_and_stays(errors, first, stays):
    assert first_at_or_below(errors) == first
    assert stays_at_or_below_from(errors) == stays
    row = run_metrics(records(errors))
    assert (row["iterations_to_5pct"], row["stays_below_5pct_from"]) == (first, stays)


def test_the_tail_is_the_median_of_the_last_ten_over_the_first():
    errors = [4.0] + [1.0] * 5 + [0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 2.0, 3.0]
    # the last 10: 1.0 1.0 0.5 0.6 0.7 0.8 0.9 1.0 2.0 3.0 -> sorted, the 5th and
    # 6th are 0.9 and 1.0: median 0.95, over 4.0
    assert tail_ratio(errors) == pytest.approx(0.95 / 4.0, rel=1e-15)
    assert tail_ratio([2.0, 1.0, 3.0]) == pytest.approx(2.0 / 2.0)  # all three
    assert tail_ratio([]) is None


@pytest.mark.parametrize(
    "stays, iterations, expected",
    [
        (11, 20, 11),  # the last 10 iterations: 11..20
        (12, 20, None),  # only 9
        (19, 20, None),  # a dip in the last two is not convergence
        (3, 4, 3),  # a run of 4: its last half, 2 iterations (3, 4)
        (4, 4, None),
        (1, 1, 1),  # a run of 1: the window is 1
        (None, 20, None),
        (50, 60, 50),  # the window stays 10 in a long run
        (52, 60, None),
    ],
)
def test_the_converged_rule(stays, iterations, expected):
    assert converged_from(stays, iterations) == expected


def test_the_converged_metric_applies_the_rule_to_the_records():
    late = [1.0] + [0.5] * 17 + [0.04, 0.03]  # stays from 19 of 20: 2 < 10
    assert METRICS["converged_from"].compute(records(late)) is None
    early = [1.0, 0.5] + [0.04] * 18  # stays from 3: 18 iterations
    assert METRICS["converged_from"].compute(records(early)) == 3


def test_force_and_phase_metrics():
    rows = records(
        [1.0, 0.5, 0.2],
        forces=[10.0, 0.5, 0.4],
        phase_error_s=[9.0, 0.25, 0.5],  # iteration 1's is not counted
        online_phase_error_s=[None, 0.1, None],
    )
    row = run_metrics(rows, list(METRICS))
    assert row["first_max_force"] == 10.0 and row["final_max_force"] == 0.4
    assert row["force_iterations_to_5pct"] == 2  # 0.5 <= 5 % of 10
    assert row["largest_phase_error_s"] == 0.5
    assert row["largest_online_phase_error_s"] == 0.1
    assert (row["first_max_error"], row["final_max_error"], row["iterations"]) == (
        1.0, 0.2, 3,
    )  # fmt: skip
    no_force = run_metrics(records([1.0, 0.5]), list(METRICS))
    assert no_force["first_max_force"] is None
    assert no_force["largest_phase_error_s"] is None


def test_no_records_give_no_numbers():
    row = run_metrics([], list(METRICS))
    assert row["iterations"] == 0
    assert all(value is None for name, value in row.items() if name != "iterations")


def test_the_runs_table_holds_the_sweeps_columns_by_default():
    assert RUN_METRICS == ("iterations_to_5pct", "stays_below_5pct_from",
                           "tail_ratio", "final_max_error", "iterations")  # fmt: skip
    assert set(RUN_METRICS) <= set(METRICS)
    assert metrics.CONVERGED_FRACTION == 0.05 and metrics.STAY_WINDOW == 10
    assert METRICS["iterations_to_5pct"].when_none == "never"


# the same fields by their short names, for a study spec's set
FAST_SIM1_SET = (
    "desired_period_s: 2.0, period_mean_s: 2.0, period_std_s: 0.1, grid_step_s: 0.02"
)


def report_table(report: str) -> list[dict]:
    """report.md's table of groups: one {header: cell} per row."""
    lines = [line for line in report.splitlines() if line.startswith("|")]
    header = [cell.strip() for cell in lines[0].strip("|").split("|")]
    return [
        dict(zip(header, (c.strip() for c in line.strip("|").split("|")), strict=True))
        for line in lines[2:]
    ]


def column(row: dict, word: str) -> str:
    """The cell of the one column whose header starts with ``word``."""
    (name,) = [name for name in row if name.startswith(word)]
    return row[name]


# ---- the sweep: "converged" stays through at least the last 10 iterations ------------
STAY_RULE = 10  # the documented window (report.md and the module's docstring)


def documented_converged_from(errors: list[float]) -> int | None:
    """The iteration a run stays at or below 5 % of iteration 1's max_error
    from, to its last iteration, if that is at least the last 10 iterations
    (the last half of a run shorter than 20); None otherwise."""
    stays = None
    for k in range(len(errors), 0, -1):
        if errors[k - 1] > 0.05 * errors[0]:
            break
        stays = k
    window = max(1, min(STAY_RULE, len(errors) // 2))
    if stays is None or len(errors) - stays + 1 < window:
        return None
    return stays


def test_converged_means_staying_below_5_percent_through_the_last_10(tmp_path, capsys):
    """Kills: the window halved (converged after staying 5 iterations).

    Two real cells of 20 iterations whose files are then given errors that
    stay at or below 5 % of iteration 1 for exactly the last 10 (seed 0:
    converged from iteration 11) and the last 9 (seed 1: a lucky dip); the
    same command again runs nothing and reports from the files."""
    spec = tmp_path / "spec.yaml"
    spec.write_text(
        "simulation: sim1\nset: {iterations: 20, "
        + FAST_SIM1_SET
        + "}\naxes:\n  seed: [0, 1]\n"
    )
    out = tmp_path / "out"
    status, _, err = run_cli(
        ["sweep", spec, "--out", out, "--workers", "1", "--quiet"], capsys
    )
    assert status == 0, err
    stays = {0: 10, 1: 9}  # seed: iterations at the end at or below 5 %
    cells = sorted((out / "cells").glob("*.json"))
    assert len(cells) == 2
    for path in cells:
        cell = json.loads(path.read_text())
        below = stays[cell["values"]["seed"]]
        for k, record in enumerate(cell["iterations"]):
            record["max_error"] = 0.04 if k >= 20 - below else 1.0 - 0.01 * k
        path.write_text(json.dumps(cell))
    status, _, err = run_cli(["sweep", spec, "--out", out, "--workers", "1"], capsys)
    assert status == 0, err
    assert "2 already done" in err and "0 to run" in err

    runs = {int(r["seed"]): r for r in read_csv(out / "runs.csv")}
    assert int(runs[0]["stays_below_5pct_from"]) == 11
    assert int(runs[1]["stays_below_5pct_from"]) == 12
    errors: dict[int, list[float]] = {0: [], 1: []}
    for row in read_csv(out / "iterations.csv"):
        errors[int(row["seed"])].append(float(row["max_error"]))
    assert documented_converged_from(errors[0]) == 11
    assert documented_converged_from(errors[1]) is None

    (row,) = report_table((out / "report.md").read_text())
    assert column(row, "runs") == "2"
    assert column(row, "converged") == "1 (50 %)"
    assert column(row, "lucky dips") == "1"
    assert float(column(row, "median iteration it stays")) == 11
