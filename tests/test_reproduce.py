"""A reduced `scilc reproduce`: every artefact, image sizes, and report numbers."""

import json
import re

import numpy as np
import pytest
from matplotlib import image as mpimg

from scilc_drake.app.cli import main
from tests.helpers import run_cli

ARTEFACTS = [
    "fig3_sim1.png",
    "fig3_sim1_truncation.png",
    "summaries.json",
    "runs.csv",
    "fig4_sim2_tracking.png",
    "fig5_sim2_force.png",
    "convergence.png",
    "table1_periods.md",
    "report.md",
]
# Each figure's size in pixels (width, height) at the plots' dpi.
EXPECTED_SIZES = {
    "fig3_sim1.png": (1210, 825),
    "fig3_sim1_truncation.png": (1210, 825),
    "fig4_sim2_tracking.png": (1210, 550),
    "fig5_sim2_force.png": (1210, 462),
    "convergence.png": (1320, 495),
}


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    status = main(
        ["reproduce", "--out", str(out), "--sim1-iterations", "3", "--sim2-iterations", "2",
         "--quiet"]
    )  # fmt: skip
    assert status == 0
    return out


def test_every_artefact_exists(reproduced):
    for name in ARTEFACTS:
        assert (reproduced / name).is_file(), name
        assert (reproduced / name).stat().st_size > 0


@pytest.mark.parametrize("name", sorted(EXPECTED_SIZES))
def test_figures_are_images_of_the_expected_size(reproduced, name):
    picture = mpimg.imread(reproduced / name)
    height, width = picture.shape[:2]
    assert (width, height) == EXPECTED_SIZES[name]
    assert picture[..., :3].std() > 0.05  # not a blank canvas


def _first_below(values, fraction=0.05):
    for index, value in enumerate(values):
        if value <= fraction * values[0]:
            return index + 1
    return None


def _expected_cells(summary):
    """The report's numbers for one run, recomputed here from its summary.json."""
    errors = [r["max_error"] for r in summary["iterations"]]
    cells = {
        "iterations": len(errors),
        "first": errors[0],
        "converged": _first_below(errors),
        "final": errors[-1],
        "bound": summary["bound_24"],
    }
    if "max_force" in summary["iterations"][0]:
        forces = [r["max_force"] for r in summary["iterations"]]
        cells.update(force_first=forces[0], force_converged=_first_below(forces),
                     force_final=forces[-1])  # fmt: skip
    else:
        cells["tail"] = float(np.median(errors[-10:]) / errors[0])
    return cells


def _parse(cell: str):
    return None if cell == "never" else float(cell)


def test_every_number_in_the_report_tables_comes_from_the_summaries(reproduced):
    report = (reproduced / "report.md").read_text()
    rows = re.findall(r"^\| `(sim[12]_[^`]+)` \| (.+) \|$", report, flags=re.MULTILINE)
    assert len(rows) == 8
    for name, rest in rows:
        summary = json.loads((reproduced / name / "summary.json").read_text())
        cells = [_parse(cell.strip()) for cell in rest.split("|")]
        expected = _expected_cells(summary)
        if name.startswith("sim1"):
            order = ["iterations", "first", "converged", "final", "tail", "bound"]
        else:
            order = ["iterations", "first", "converged", "force_first", "force_converged",
                     "final", "force_final", "bound"]  # fmt: skip
        assert len(cells) == len(order), name
        for key, value in zip(order, cells, strict=True):
            want = expected[key]
            if want is None or value is None:
                assert want == value, (name, key)
            else:
                assert value == pytest.approx(want, rel=5e-4), (name, key, value, want)


def test_period_table_lists_every_run(reproduced):
    table = (reproduced / "table1_periods.md").read_text()
    header = table.splitlines()[2]
    assert header.count("`sim") == 8
    # Table I's T2 = 9.5 s in every Simulation II column of row 2.
    row2 = next(line for line in table.splitlines() if line.startswith("| 2 |"))
    cells = [c.strip() for c in row2.split("|")[2:-1]]
    sim2_cells = [
        c for c, n in zip(cells, header.split("|")[2:-1], strict=True) if "sim2" in n
    ]
    assert sim2_cells == ["9.5000"] * 4


def test_report_numbers_in_the_text_are_from_the_summaries(reproduced):
    report = (reproduced / "report.md").read_text()
    eq27 = json.loads((reproduced / "sim2_eq27_stretch" / "summary.json").read_text())
    assert f"{eq27['bound_24']:.4g}" in report
    assert "28" in report and "45" in report  # the paper's claims, quoted


def test_summaries_json_holds_every_runs_summary(reproduced):
    summaries = json.loads((reproduced / "summaries.json").read_text())
    assert len(summaries) == 8
    for name, summary in summaries.items():
        assert summary == json.loads((reproduced / name / "summary.json").read_text())
        assert len(summary["iterations"]) == (3 if name.startswith("sim1") else 2)


def _small(out, *more):
    """A reproduce of two Simulation I runs (stretch), 2 iterations each."""
    return ["reproduce", "--out", out, "--iterations", "2", "--only",
            "simulation=sim1", "--only", "method=stretch", "--quiet", *more]  # fmt: skip


def test_a_smaller_reproduce_runs_only_its_cells_and_says_n_a(tmp_path, capsys):
    out = tmp_path / "small"
    code, _, err = run_cli(_small(out), capsys)
    assert code == 0, err
    folders = sorted(p.name for p in out.iterdir() if (p / "summary.json").is_file())
    assert folders == ["sim1_stretch_speed", "sim1_stretch_truncation"]
    report = (out / "report.md").read_text()
    rows = re.findall(r"^\| `(sim[12]_[^`]+)` \|", report, flags=re.MULTILINE)
    assert rows == folders  # the table holds what ran
    assert "Its bound (24) is\nn/a" in report  # eq. (27)'s run did not run
    assert not (out / "fig4_sim2_tracking.png").exists()
    # --iterations and --sim1-iterations together are refused
    code, _, err = run_cli([*_small(tmp_path / "o"), "--sim1-iterations", "3"], capsys)
    assert code == 2 and "not both" in err


def test_resume_keeps_finished_runs_and_reruns_what_is_missing(tmp_path, capsys):
    out = tmp_path / "study"
    assert run_cli(_small(out), capsys)[0] == 0
    kept = out / "sim1_stretch_speed" / "summary.json"
    before = kept.stat().st_mtime_ns
    (out / "sim1_stretch_truncation" / "trajectories.npz").unlink()  # unfinished
    code, _, err = run_cli(_small(out), capsys)
    assert code == 2 and "continue it with --resume" in err
    assert run_cli([*_small(out), "--resume"], capsys)[0] == 0
    assert kept.stat().st_mtime_ns == before  # not run again
    assert (out / "sim1_stretch_truncation" / "trajectories.npz").is_file()
    # more iterations are other cells: run again, the folders replaced
    args = [a if a != "2" else "3" for a in _small(out, "--resume")]
    assert run_cli(args, capsys)[0] == 0
    assert len(json.loads(kept.read_text())["iterations"]) == 3


def test_reproduce_resume_keeps_finished_runs(tmp_path, capsys):
    # A part of the study first (stretch only), then --resume runs the rest and
    # leaves the finished runs' files as they were.
    common = ["reproduce", "--out", tmp_path, "--iterations", "2", "--workers", "1",
              "--only", "simulation=sim1", "--only", "variation=speed", "--quiet"]  # fmt: skip
    assert run_cli([*common, "--only", "method=stretch"], capsys)[0] == 0
    kept = tmp_path / "sim1_stretch_speed" / "summary.json"
    before = kept.stat().st_mtime_ns
    assert not (tmp_path / "sim1_zero-fill_speed").exists()
    assert run_cli([*common, "--resume"], capsys)[0] == 0
    assert kept.stat().st_mtime_ns == before  # not run again
    assert (tmp_path / "sim1_zero-fill_speed" / "trajectories.npz").is_file()


def test_an_interrupted_reproduce_says_how_to_go_on(tmp_path, capsys, monkeypatch):
    import scilc_drake.studies.reproduce as reproduce_module
    from scilc_drake.app.cli import main

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(reproduce_module, "reproduce", interrupted)
    assert main(["reproduce", "--out", str(tmp_path / "r"), "--quiet"]) == 130
    assert "again with --resume" in capsys.readouterr().err
