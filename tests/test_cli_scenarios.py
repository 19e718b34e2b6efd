"""Scenarios, bad input (exit 2, one line, no traceback), divergence, resume, determinism."""

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

from scilc_drake.app.cli import main
from scilc_drake.experiments.scenarios import (
    dump_scenario,
    load_scenario,
    parse_scenario,
)

REPO = Path(__file__).resolve().parent.parent
SCENARIOS = REPO / "scenarios"


def run_cli(args, capsys):
    status = main([str(a) for a in args])
    captured = capsys.readouterr()
    return status, captured.out, captured.err


def expect_bad_input(args, capsys, fragment):
    status, _, err = run_cli(args, capsys)
    assert status == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("scilc: error:"), err
    assert "Traceback" not in err
    assert fragment.lower() in lines[0].lower(), lines[0]


def scenario_file(tmp_path, simulation, text):
    path = tmp_path / f"{simulation}.yaml"
    path.write_text(text)
    return path


@pytest.mark.parametrize("simulation", ["sim1", "sim2"])
def test_scenario_files_round_trip_through_show_scenario(simulation, capsys):
    path = SCENARIOS / f"paper_{simulation}.yaml"
    status, out, err = run_cli(
        ["show-scenario", simulation, "--scenario", path], capsys
    )
    assert status == 0 and err == ""
    assert parse_scenario(simulation, out) == load_scenario(simulation, path)
    # The shipped file is what show-scenario prints (below its comments); the
    # paper's files predate later fields (other robots and tasks, y_d as data),
    # which show-scenario prints too (their defaults are the paper's).
    body = "".join(
        line
        for line in path.read_text().splitlines(keepends=True)
        if not line.startswith("#")
    )
    fields = "".join(
        line
        for line in out.splitlines(keepends=True)
        if not line.lstrip().startswith("#")
    )  # show-scenario writes each field's comment above it
    printed = iter(fields.splitlines())
    assert all(line in printed for line in body.splitlines())  # in order
    # ...and it is the paper's scenario, the defaults.
    assert load_scenario(simulation, path) == load_scenario(simulation)
    assert dump_scenario(parse_scenario(simulation, out)) == fields


BAD_YAML = [
    ("sim1", "bogus_key: 1\n", "bogus_key"),
    ("sim1", "iterations: many\n", "many"),
    ("sim1", "learning_rates: [0.2, 0.18\n", "scenario"),  # does not parse
    ("sim1", "desired_period_s: 0.0\n", "desired_period_s must be in [0.001,"),
    (
        "sim1",
        "periods_s: [10.0, -1.0]\niterations: 2\n",
        "every period in periods_s must be in",
    ),
    ("sim1", "iterations: 0\n", "iterations must be an integer >= 1"),
    ("sim1", "seed: 1.5\n", "seed"),
    ("sim1", "method: warp\n", "unknown method"),
    ("sim1", "variation: sideways\n", "unknown variation"),
    ("sim2", "law: magic\n", "unknown law"),
    ("sim1", "learning_rates: [0.2, 0.1]\n", "m + 1 = 5 entries"),
    ("sim1", "learning_rates: [0.2, -0.1, 0.1, 0.1, 0.1]\n", ">= 0"),
    (
        "sim2",
        "impedance_stiffness: [20.0, -1.0]\n",
        "impedance_stiffness must be positive definite",
    ),
    (
        "sim2",
        "impedance_damping: [0.0, 7.5]\n",
        "impedance_damping must be positive definite",
    ),
    (
        "sim2",
        "human_stiffness: [0.12, 0.0]\n",
        "human_stiffness must be positive definite",
    ),
    ("sim2", "urdf_path: /no/such/arm.urdf\n", "not found: /no/such/arm.urdf"),
]


@pytest.mark.parametrize("simulation, text, fragment", BAD_YAML)
def test_bad_scenarios_are_one_line_and_exit_2(
    simulation, text, fragment, tmp_path, capsys
):
    path = scenario_file(tmp_path, simulation, text)
    expect_bad_input(
        [simulation, "--scenario", path, "--out", tmp_path / "out", "--quiet"],
        capsys,
        fragment,
    )
    assert not (tmp_path / "out" / "summary.json").exists()


@pytest.mark.parametrize(
    "args, fragment",
    [
        (["sim1", "--iterations", "0"], "must be >= 1"),
        (["sim1", "--seed", "x"], "expected an integer"),
        (["sim1", "--method", "warp"], "invalid choice"),
        (["sim2", "--law", "magic"], "invalid choice"),
        (["sim1", "--scenario", "/no/such/file.yaml"], "scenario file not found"),
        (["sim1", "--resume", "/no/such/run"], "cannot resume"),
    ],
)
def test_bad_options_are_one_line_and_exit_2(args, fragment, capsys):
    expect_bad_input(args, capsys, fragment)


def test_unreachable_start_and_path_are_bad_input(tmp_path, capsys):
    far = scenario_file(tmp_path, "sim2", "start_point_m: [5.0, 0.0]\n")
    expect_bad_input(
        ["sim2", "--scenario", far, "--out", tmp_path / "a"], capsys, "start point"
    )
    path = scenario_file(
        tmp_path,
        "sim2",
        "human_path: {center_m: [3.5, 0.0], semi_axes_m: [1.0, 1.0]}\n",
    )
    expect_bad_input(
        ["sim2", "--scenario", path, "--out", tmp_path / "b"], capsys, "human_path"
    )


def test_urdf_without_the_end_effector_frame_is_bad_input(tmp_path, capsys):
    path = scenario_file(tmp_path, "sim2", "end_effector_frame: hand\n")
    expect_bad_input(
        ["sim2", "--scenario", path, "--out", tmp_path / "o"], capsys, "'hand'"
    )


def test_unwritable_output_folder_is_bad_input(tmp_path, capsys):
    blocker = tmp_path / "a_file"
    blocker.write_text("keep me")
    expect_bad_input(
        ["sim1", "--out", blocker / "sub"],
        capsys,
        f"cannot write into {blocker / 'sub'}: {blocker} is a file",
    )
    assert blocker.read_text() == "keep me"


def test_bad_input_leaves_earlier_results_untouched(tmp_path, capsys):
    out = tmp_path / "run"
    assert (
        run_cli(["sim1", "--iterations", "1", "--out", out, "--quiet"], capsys)[0] == 0
    )
    before = (out / "summary.json").read_bytes()
    bad = scenario_file(tmp_path, "sim1", "method: warp\n")
    expect_bad_input(
        ["sim1", "--scenario", bad, "--out", out], capsys, "unknown method"
    )
    assert (out / "summary.json").read_bytes() == before


def test_bound_above_one_is_a_warning_not_an_error(tmp_path, capsys):
    path = scenario_file(
        tmp_path, "sim1", "learning_rates: [2.0, 0.0, 0.0, 0.0, 0.0]\niterations: 1\n"
    )
    status, _, err = run_cli(
        ["sim1", "--scenario", path, "--out", tmp_path / "o"], capsys
    )
    assert status == 0
    # |1/5 - 2.0 * 0.6| + 4 * |1/5 - 0| = 1.0 + 0.8 = 1.8
    assert "scilc: warning: bound (24) is 1.8 >= 1" in err


def test_divergence_stops_naming_the_iteration_and_keeps_the_earlier_ones(
    tmp_path, capsys
):
    # beta_0 = 3.2: |1/5 - 3.2 * 0.6| = 1.72 alone; the error grows every iteration.
    path = scenario_file(
        tmp_path,
        "sim1",
        "learning_rates: [3.2, 0.0, 0.0, 0.0, 0.0]\niterations: 12\ndivergence_max_error: 4.0\n",
    )
    out = tmp_path / "o"
    status, _, err = run_cli(
        ["sim1", "--scenario", path, "--out", out, "--quiet"], capsys
    )
    assert status == 1, err
    line = err.strip()
    assert line.startswith("scilc: stopped: iteration ") and "diverged" in line
    stopped_at = int(line.split("iteration ")[1].split()[0])
    summary = json.loads((out / "summary.json").read_text())
    assert [r["iteration"] for r in summary["iterations"]] == list(range(1, stopped_at))
    assert all(r["max_error"] <= 4.0 for r in summary["iterations"])
    assert stopped_at > 1


def test_quiet_writes_nothing_on_stderr(tmp_path, capsys):
    status, out, err = run_cli(
        ["sim1", "--iterations", "2", "--out", tmp_path, "--quiet"], capsys
    )
    assert status == 0 and err == "" and out == ""


def test_same_scenario_and_seed_give_byte_identical_summaries(tmp_path, capsys):
    for name in ("a", "b"):
        args = [
            "sim1",
            "--iterations",
            "3",
            "--seed",
            "7",
            "--out",
            tmp_path / name,
            "--quiet",
        ]
        assert run_cli(args, capsys)[0] == 0
    assert (tmp_path / "a" / "summary.json").read_bytes() == (
        tmp_path / "b" / "summary.json"
    ).read_bytes()
    other = [
        "sim1",
        "--iterations",
        "3",
        "--seed",
        "8",
        "--out",
        tmp_path / "c",
        "--quiet",
    ]
    assert run_cli(other, capsys)[0] == 0
    assert (tmp_path / "a" / "summary.json").read_bytes() != (
        tmp_path / "c" / "summary.json"
    ).read_bytes()


def _completed(folder: Path) -> int:
    try:
        return len(json.loads((folder / "summary.json").read_text())["iterations"])
    except (OSError, ValueError):
        return 0


def test_resume_after_a_kill_gives_identical_numbers(tmp_path, capsys):
    scilc = [sys.executable, "-m", "scilc_drake.app.cli"]
    whole, broken = tmp_path / "whole", tmp_path / "broken"
    common = ["sim1", "--iterations", "10", "--quiet"]
    subprocess.run([*scilc, *common, "--out", str(whole)], check=True)
    process = subprocess.Popen([*scilc, *common, "--out", str(broken)])
    deadline = time.monotonic() + 120
    while (
        _completed(broken) < 3
        and process.poll() is None
        and time.monotonic() < deadline
    ):
        time.sleep(0.01)
    process.kill()  # SIGKILL: no clean-up runs
    process.wait()
    killed_at = _completed(broken)
    assert 3 <= killed_at < 10, f"the run was not interrupted mid-way ({killed_at})"
    # Every file the killed run left is readable.
    json.loads((broken / "summary.json").read_text())
    result = subprocess.run(
        [*scilc, "sim1", "--resume", str(broken), "--quiet"],
        capture_output=True,
        text=True,
    )
    assert result.returncode == 0, result.stderr
    assert result.stderr == ""
    assert (broken / "summary.json").read_bytes() == (
        whole / "summary.json"
    ).read_bytes()


def test_resume_refuses_overrides(tmp_path, capsys):
    out = tmp_path / "o"
    assert (
        run_cli(["sim1", "--iterations", "1", "--out", out, "--quiet"], capsys)[0] == 0
    )
    expect_bad_input(["sim1", "--resume", out, "--seed", "3"], capsys, "drop --seed")


def test_a_real_process_exits_2_with_one_line(tmp_path):
    result = subprocess.run(
        [sys.executable, "-m", "scilc_drake.app.cli", "sim1", "--iterations", "-3"],
        capture_output=True,
        text=True,
    )
    assert result.returncode == 2
    assert result.stderr.count("\n") == 1 and "Traceback" not in result.stderr


@pytest.mark.parametrize(
    "extra",
    [
        "variation: warp\nwarp_size: 0.3\n",  # the warp draws from the seed
        "force_sensor: {enabled: true, noise_std_n: [0.01, 0.01]}\n",  # the noise too
    ],
)
def test_seed_is_accepted_where_it_draws_something(tmp_path, capsys, extra):
    # Table I's periods are listed, but a warp or a noisy sensor still draws
    # from the seed: --seed must be taken, and reach the scenario.
    path = scenario_file(tmp_path, "sim2", "periods: table1\n" + extra)
    code, out, err = run_cli(
        ["show-scenario", "sim2", "--scenario", path, "--seed", "7"], capsys
    )
    assert code == 0, err
    assert "\nseed: 7\n" in "\n" + out


def test_seed_is_refused_where_nothing_is_random(tmp_path, capsys):
    path = scenario_file(tmp_path, "sim2", "periods: table1\n")
    expect_bad_input(
        ["show-scenario", "sim2", "--scenario", path, "--seed", "7"],
        capsys,
        "nothing is random",
    )


def test_show_scenario_comments_every_blocks_fields(capsys):
    # Each block's fields carry the comment written above them in its class
    # (robot, online_phase, force_sensor alike), indented under the block.
    import dataclasses

    from scilc_drake.experiments.scenarios import field_comments

    code, out, err = run_cli(["show-scenario", "sim2"], capsys)
    assert code == 0, err
    scenario = load_scenario("sim2")
    for block in ("robot", "online_phase", "force_sensor"):
        value = getattr(scenario, block)
        assert dataclasses.is_dataclass(value)
        section = out.split(f"\n{block}:\n", 1)[1].split("\n# ", 1)[0]
        for name, comment in field_comments(type(value)).items():
            assert "  " + "\n  ".join(comment) + f"\n  {name}:" in section, (
                block,
                name,
            )
