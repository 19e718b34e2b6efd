"""`scilc robustness`: the study's cells (a spec), its report's numbers read
from its runs, and the study run smaller (--only, --iterations)."""

import json
import re

import numpy as np
import pytest

from scilc_drake.experiments.scenario_files import load_scenario
from scilc_drake.studies.robustness import study_spec
from scilc_drake.studies.spec import cell_scenario
from tests.helpers import run_cli

METHODS = ["stretch", "zero-fill", "phase"]
NOISE = {"noise low": 0.04, "noise high": 0.2}  # of iteration 1's peak force
# iteration 1's peak force without noise (N): the paper's arm, the Panda
PEAK_FORCE = {"sim2": 0.0239, "panda": 20.0}


def test_the_cells_cover_every_simulation_method_and_disturbance():
    spec = study_spec()
    cells = spec.cells()
    assert {c["simulation"] for c in cells} == {"sim1", "sim2", "panda"}
    assert not [
        c
        for c in cells
        if c["simulation"] == "sim1" and c["disturbance"].startswith("noise")
    ]
    assert len(cells) == 3 * (8 + 10 + 10)
    assert len(set(spec.all_run_names())) == len(cells)
    for c in cells:  # every disturbance with every method
        assert {m for m in METHODS} == {
            d["method"]
            for d in cells
            if (d["simulation"], d["disturbance"])
            == (c["simulation"], c["disturbance"])
        }


@pytest.mark.parametrize("simulation", ["sim2", "panda"])
@pytest.mark.parametrize("level", sorted(NOISE))
def test_the_sensor_noise_is_sized_to_each_robot(simulation, level):
    """Each robot's own peak force and task dimension (the study treated every
    robot that was not the paper's arm as the Panda)."""
    spec = study_spec()
    values = {"simulation": simulation, "disturbance": level, "method": "stretch"}
    sensor = cell_scenario(spec, values).disturbances.force_sensor
    base = load_scenario("sim2", "panda_circle" if simulation == "panda" else None)
    dimension = base.task_space.dimension
    scale = NOISE[level] * PEAK_FORCE[simulation]
    assert sensor is not None and sensor.rate_hz == 200.0
    np.testing.assert_allclose(sensor.noise_std_n, [scale] * dimension, rtol=1e-12)
    np.testing.assert_allclose(
        sensor.bias_n, [scale / 2] + [0.0] * (dimension - 1), rtol=1e-12
    )


def test_the_paper_arms_noise_is_sized_to_its_measured_first_peak_force():
    """0.0239 N, the base of the sim2 noise levels, is iteration 1's max_force."""
    from scilc_drake.experiments.sim2 import run_sim2

    scenario = load_scenario("sim2")
    scenario.iterations = 1
    summary, _ = run_sim2(scenario)
    assert f"{summary['iterations'][0]['max_force']:.3g}" == str(PEAK_FORCE["sim2"])


def _tail(summary):
    errors = [r["max_error"] for r in summary["iterations"]]
    return float(np.median(errors[-10:]) / errors[0])


def test_the_report_table_is_read_from_the_runs(tmp_path, capsys):
    out = tmp_path / "robustness"
    code, _, err = run_cli(
        ["robustness", "--out", out, "--iterations", "12", "--only", "simulation=sim1",
         "--only", "disturbance=none,warp 0.3", "--workers", "1", "--quiet"], capsys,
    )  # fmt: skip
    assert code == 0, err
    report = (out / "robustness.md").read_text()
    rows = [line for line in report.splitlines() if line.startswith("| sim1 |")]
    assert len(rows) == 2 * len(METHODS)
    tails = {}
    for method in METHODS:
        for disturbance, slug in (("none", "none"), ("warp 0.3", "warp_03")):
            summary = json.loads(
                (out / f"sim1_{method}_{slug}" / "summary.json").read_text()
            )
            assert len(summary["iterations"]) == 12
            tails[method, disturbance] = _tail(summary)
            row = next(r for r in rows if f"| {disturbance} | {method} |" in r)
            assert f"| {tails[method, disturbance]:.3g} |" in row
    assert tails["stretch", "warp 0.3"] > tails["stretch", "none"]  # the warp hurts
    assert "break" in report
    # the prose's numbers come from the runs too; a run not run prints n/a
    match = re.search(r"stretch converges \(tails\s+(\S+) \(I\), (\S+) \(II\)", report)
    assert match.groups() == (f"{tails['stretch', 'none']:.3g}", "n/a")
    assert (out / "robustness_sim1.png").is_file()
    assert not (out / "robustness_sim2.png").exists()


@pytest.mark.parametrize(
    "only, fragment",
    [
        ("bogus=1", "the study has no axis 'bogus' (its axes: simulation, "
         "disturbance, method)"),
        ("method=stretch,nope", "'nope' is not a value of axis method (its values: "
         "stretch, zero-fill, phase)"),
        ("simulation=", "--only needs AXIS=VALUE"),
        ("disturbance=warp 0.9", "'warp 0.9' is not a value of axis disturbance"),
    ],
)  # fmt: skip
def test_an_unknown_axis_or_value_is_one_line_and_exit_2(tmp_path, capsys, only,
                                                         fragment):  # fmt: skip
    out = tmp_path / "out"
    # small, in case the check broke: a mutant must not run the whole study
    small = ["--iterations", "1"]
    if not only.startswith("simulation"):
        small += ["--only", "simulation=sim1"]
    code, _, err = run_cli(["robustness", "--out", out, "--only", only, *small], capsys)
    assert code == 2, err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert fragment in err, err
    assert not out.exists()


def test_a_value_holding_commas_is_matched_whole():
    label = "all (warp 0.3, predicted, noise low)"
    spec = study_spec().narrowed({"disturbance": [f"none,{label}"]})
    assert {c["disturbance"] for c in spec.cells()} == {"none", label}
    assert len(spec.cells()) == 3 * 2 * 3


def test_a_run_that_stopped_shows_no_metrics_and_says_why():
    """As the study's first report did: a run that left the joint limits at
    iteration 14 has no first/stays/tail (its 13 iterations are in runs.csv)."""
    from scilc_drake.studies import report

    spec = study_spec()
    why = "iteration 14 stopped: joint 'panda_joint6' left its limits"
    rows = [
        {"run": "panda_stretch_noise_high", "simulation": "panda",
         "disturbance": "noise high", "method": "stretch", "iterations": 13,
         "iterations_to_5pct": 3, "stays_below_5pct_from": 4, "tail_ratio": 0.5,
         "status": "failed", "message": why},
        {"run": "panda_stretch_noise_low", "simulation": "panda",
         "disturbance": "noise low", "method": "stretch", "iterations": 20,
         "iterations_to_5pct": 3, "stays_below_5pct_from": None, "tail_ratio": 0.25,
         "status": "ok", "message": ""},
    ]  # fmt: skip
    info = {"wall_s": 1.0, "where": "here", "cores": 2, "converged_fraction": 0.05}
    text = report.render(report.template_text(spec), spec, rows, info)
    assert "| panda | noise high | stretch | never | never | never | stopped |" in text
    assert "| panda | noise low | stretch | 3 | never | 0.25 | ok |" in text
    assert f"(Panda; the run stopped: {why});" in text
    assert "0.25 and\nnever (Panda;" in text  # the prose's tails: low, high
