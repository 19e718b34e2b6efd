"""The study metrics and the one converged rule, on sequences worked out by hand."""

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
