"""`scilc robustness`: the study's cells, its report's numbers read from its runs."""

import json

import pytest

import scilc_drake.studies.robustness as study


def test_the_cells_cover_every_simulation_method_and_disturbance():
    cells = study.cells()
    assert {c.simulation for c in cells} == {"sim1", "sim2", "panda"}
    assert not [
        c for c in cells if c.simulation == "sim1" and c.disturbance.startswith("noise")
    ]
    assert len(cells) == 3 * (8 + 10 + 10)
    assert len({c.name for c in cells}) == len(cells)


def test_the_report_table_is_read_from_the_runs(tmp_path, monkeypatch):
    monkeypatch.setattr(study, "SIMULATIONS", {"sim1": ("sim1", None, 12)})
    monkeypatch.setattr(
        study, "DISTURBANCES", {k: study.DISTURBANCES[k] for k in ("none", "warp 0.3")}
    )
    monkeypatch.setattr(
        "scilc_drake.studies.plots.robustness_figure", lambda runs, path, title: path
    )  # the figures are drawn by the full study
    results = study.robustness(tmp_path, workers=1)
    report = (tmp_path / "robustness.md").read_text()
    rows = [line for line in report.splitlines() if line.startswith("| sim1 |")]
    assert len(rows) == 2 * len(study.METHODS)
    for cell in results:
        summary = json.loads((tmp_path / cell.name / "summary.json").read_text())
        metrics = study.metrics(summary)
        row = next(r for r in rows if f"| {cell.disturbance} | {cell.method} |" in r)
        assert f"| {study._fmt(metrics['tail'])} |" in row
    stretch_warp = study.metrics(results[study.Cell("sim1", "stretch", "warp 0.3")])
    stretch = study.metrics(results[study.Cell("sim1", "stretch", "none")])
    assert stretch_warp["tail"] > stretch["tail"]  # the warp hurts stretch
    assert "break" in report


@pytest.mark.parametrize("errors, first, stays", [
    ([1.0, 0.5, 0.04, 0.2, 0.03, 0.02], 3, 5),
    ([1.0, 0.04, 0.03], 2, 2),
    ([1.0, 0.5, 0.2], None, None),
])  # fmt: skip
def test_a_lucky_dip_is_not_convergence(errors, first, stays):
    summary = {"iterations": [{"max_error": e} for e in errors], "status": "ok"}
    metrics = study.metrics(summary)
    assert metrics["converged_at"] == first and metrics["stays_from"] == stays
