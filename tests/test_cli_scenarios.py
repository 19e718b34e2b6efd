"""Scenarios, bad input (exit 2, one line, no traceback), divergence, resume, determinism."""

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from scilc_drake.experiments.scenario_files import load_scenario, parse_scenario
from scilc_drake.experiments.scenarios import dump_scenario
from tests.helpers import (
    FAST_SIM1,
    SCENARIOS,
    SCILC,
    expect_bad_input,
    finished_run,
    run_cli,
    scenario_file,
)


@pytest.mark.parametrize("simulation", ["sim1", "sim2"])
def test_scenario_files_round_trip_through_show_scenario(simulation, capsys):
    path = SCENARIOS / f"paper_{simulation}.yaml"
    status, out, err = run_cli(
        ["show-scenario", simulation, "--scenario", path], capsys
    )
    assert status == 0 and err == ""  # nested: no warning of the flat layout
    assert parse_scenario(simulation, out) == load_scenario(simulation, path)
    # The shipped file is what show-scenario prints, to the byte, below a
    # header of comments: every field at every depth, each block's fields
    # under the block with their comments indented above them.
    text = path.read_text()
    assert text.endswith(out)
    header = text[: len(text) - len(out)].splitlines()
    assert header and all(line.startswith("# ") for line in header), header
    assert "\nilc:\n  # " in out  # a block's fields' comments, under the block
    if simulation == "sim1":  # a block's variant's too (sim2's has no fields)
        assert "\n  schedule: !Gaussian\n    # " in out
    assert "\n  law: !" in out and "\nperiod_knowledge: !Oracle {}\n" in out
    # ...and it is the paper's scenario, the defaults.
    assert load_scenario(simulation, path) == load_scenario(simulation)
    fields = "".join(
        line
        for line in out.splitlines(keepends=True)
        if not line.lstrip().startswith("#")
    )  # show-scenario writes each field's comment above it, at every depth
    assert dump_scenario(parse_scenario(simulation, out)) == fields


BAD_YAML = [
    ("sim1", "bogus_key: 1\n", "bogus_key"),
    ("sim1", "iterations: many\n", "many"),
    ("sim1", "ilc:\n  learning_rates: [0.2, 0.18\n", "scenario"),  # does not parse
    (
        "sim1",
        "periods: {desired_period_s: 0.0}\n",
        "periods.desired_period_s must be in [0.001,",
    ),
    (
        "sim1",
        "periods: {listed_s: [10.0, -1.0]}\niterations: 2\n",
        "every period in periods.schedule.periods_s must be in",
    ),
    ("sim1", "iterations: 0\n", "iterations must be an integer >= 1"),
    ("sim1", "seed: 1.5\n", "seed"),
    ("sim1", "ilc: {method: warp}\n", "unknown ilc.method"),
    ("sim1", "periods: {variation: sideways}\n", "unknown periods.variation"),
    ("sim2", "ilc: {law: magic}\n", "unknown ilc.law"),
    ("sim1", "ilc: {learning_rates: [0.2, 0.1]}\n", "m + 1 = 5 entries"),
    ("sim1", "ilc: {learning_rates: [0.2, -0.1, 0.1, 0.1, 0.1]}\n", ">= 0"),
    (
        "sim2",
        "controller: {stiffness: [20.0, -1.0]}\n",
        "controller.stiffness must be positive definite",
    ),
    (
        "sim2",
        "controller: {damping: [0.0, 7.5]}\n",
        "controller.damping must be positive definite",
    ),
    (
        "sim2",
        "human: {stiffness: [0.12, 0.0]}\n",
        "human.stiffness must be positive definite",
    ),
    ("sim2", "robot: {model: /no/such/arm.urdf}\n", "not found: /no/such/arm.urdf"),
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
    far = scenario_file(tmp_path, "sim2", "task: {start_point_m: [5.0, 0.0]}\n")
    expect_bad_input(
        ["sim2", "--scenario", far, "--out", tmp_path / "a"], capsys, "start point"
    )
    path = scenario_file(
        tmp_path,
        "sim2",
        "human: {path: {center_m: [3.5, 0.0], semi_axes_m: [1.0, 1.0]}}\n",
    )
    expect_bad_input(
        ["sim2", "--scenario", path, "--out", tmp_path / "b"], capsys, "human.path"
    )


def test_urdf_without_the_end_effector_frame_is_bad_input(tmp_path, capsys):
    path = scenario_file(tmp_path, "sim2", "robot: {end_effector_frame: hand}\n")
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
    bad = scenario_file(tmp_path, "sim1", "ilc: {method: warp}\n")
    expect_bad_input(
        ["sim1", "--scenario", bad, "--out", out], capsys, "unknown ilc.method"
    )
    assert (out / "summary.json").read_bytes() == before


def test_bound_above_one_is_a_warning_not_an_error(tmp_path, capsys):
    path = scenario_file(
        tmp_path,
        "sim1",
        "ilc: {learning_rates: [2.0, 0.0, 0.0, 0.0, 0.0]}\niterations: 1\n",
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
        "ilc: {learning_rates: [3.2, 0.0, 0.0, 0.0, 0.0]}\niterations: 12\n"
        "divergence_max_error: 4.0\n",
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
    # what a kill inside a write leaves (atomic_write's temporaries) goes on
    # resume; files of the same look that it did not write stay
    leftovers = [broken / ".trajectories.npz.k1ll3d_0", broken / "iterations" /
                 f".{killed_at + 1:03d}.npz.abcdefgh"]  # fmt: skip
    kept = [broken / ".summary.json.notmine", broken / "iterations" / "notes.txt"]
    for path in leftovers + kept:
        path.write_bytes(b"x")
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
    assert not any(path.exists() for path in leftovers)
    assert all(path.read_bytes() == b"x" for path in kept)


def test_sigterm_stops_a_run_like_ctrl_c_and_it_resumes(tmp_path):
    out = tmp_path / "run"
    process = subprocess.Popen(
        [*SCILC, "sim1", "--iterations", "40", "--quiet", "--out", str(out)],
        stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    deadline = time.monotonic() + 120
    while _completed(out) < 2 and process.poll() is None:
        assert time.monotonic() < deadline
        time.sleep(0.01)
    process.terminate()  # SIGTERM: a service manager's, a cluster's stop
    _, err = process.communicate(timeout=120)
    assert process.returncode == 143, err
    assert err == "scilc: terminated; resume with --resume DIR\n"
    finished = _completed(out)
    assert 2 <= finished < 40
    assert not [p for p in out.rglob(".*") if p.name not in (".lock", ".scilc.json")]
    summary = json.loads((out / "summary.json").read_text())
    assert len(summary["iterations"]) == finished
    resumed = subprocess.run(
        [*SCILC, "sim1", "--resume", str(out), "--iterations", str(finished + 1),
         "--quiet"], capture_output=True, text=True,
    )  # fmt: skip
    assert resumed.returncode == 0, resumed.stderr


def test_resume_refuses_overrides(tmp_path, capsys):
    out = tmp_path / "o"
    assert (
        run_cli(["sim1", "--iterations", "1", "--out", out, "--quiet"], capsys)[0] == 0
    )
    expect_bad_input(["sim1", "--resume", out, "--seed", "3"], capsys, "drop --seed")
    # the other simulation's resume names what the folder holds (it listed the
    # unknown fields of the other schema)
    status, _, err = run_cli(["sim2", "--resume", out, "--quiet"], capsys)
    assert (status, err) == (
        2,
        f"scilc: error: {out} holds a sim1 run; resume it with scilc sim1 --resume "
        f"{out}\n",
    )


def test_a_real_process_exits_2_with_one_line(tmp_path):
    result = subprocess.run(
        [sys.executable, "-m", "scilc_drake.app.cli", "sim1", "--iterations", "-3"],
        capture_output=True,
        text=True,
    )
    assert result.returncode == 2
    assert result.stderr.count("\n") == 1 and "Traceback" not in result.stderr


@pytest.mark.parametrize(
    "text",
    [  # the warp draws from the seed; the noise too
        "periods: {schedule: table1, variation: warp, warp_size: 0.3}\n",
        "periods: {schedule: table1}\n"
        "disturbances:\n  force_sensor: {enabled: true, noise_std_n: [0.01, 0.01]}\n",
    ],
)
def test_seed_is_accepted_where_it_draws_something(tmp_path, capsys, text):
    # Table I's periods are listed, but a warp or a noisy sensor still draws
    # from the seed: --seed must be taken, and reach the scenario.
    path = scenario_file(tmp_path, "sim2", text)
    code, out, err = run_cli(
        ["show-scenario", "sim2", "--scenario", path, "--seed", "7"], capsys
    )
    assert code == 0, err
    assert "\nseed: 7\n" in "\n" + out


def test_seed_is_refused_where_nothing_is_random(tmp_path, capsys):
    path = scenario_file(tmp_path, "sim2", "periods: {schedule: table1}\n")
    expect_bad_input(
        ["show-scenario", "sim2", "--scenario", path, "--seed", "7"],
        capsys,
        "nothing is random",
    )


def blocks_of(value, path=()):
    """(path, block) of the scenario and of every block in it, at every depth: its
    fields that are dataclasses or Drake structs (the simulator's config)."""
    import dataclasses

    yield path, value
    if dataclasses.is_dataclass(value):
        names = [f.name for f in dataclasses.fields(value)]
    else:
        names = [f.name for f in value.__fields__]
    for name in names:
        child = getattr(value, name)
        if dataclasses.is_dataclass(child) or hasattr(child, "__fields__"):
            yield from blocks_of(child, (*path, name))


def block_lines(out: str, path) -> list[str]:
    """The lines show-scenario prints for block ``path``, under its key."""
    lines = out.splitlines()
    for depth, name in enumerate(path):
        indent = "  " * depth
        start = 1 + next(  # a block's key line; a variant's carries its tag
            k
            for k, line in enumerate(lines)
            if line == f"{indent}{name}:" or line.startswith(f"{indent}{name}: !")
        )
        end = next(
            (k for k in range(start, len(lines)) if not lines[k].startswith(indent + "  ")),
            len(lines),
        )  # fmt: skip
        lines = lines[start:end]
    return lines


@pytest.mark.parametrize("simulation", ["sim1", "sim2"])
def test_show_scenario_comments_every_blocks_fields(simulation, capsys):
    # Every field, at every depth, carries the comment written above it in its
    # block's class (robot, a variant such as periods.schedule alike; the
    # simulator's from SIMULATOR_COMMENTS), right above the field and indented
    # as the field is, under its block; and no other comment (a disturbance
    # left out, None, is not printed, nor its comments).
    import dataclasses

    from scilc_drake.experiments.scenario_blocks import SIMULATOR_COMMENTS
    from scilc_drake.experiments.scenarios import field_comments

    code, out, err = run_cli(["show-scenario", simulation], capsys)
    assert code == 0, err
    scenario = load_scenario(simulation)
    checked, printed = {}, 0
    for path, block in blocks_of(scenario):
        if dataclasses.is_dataclass(block) and all(
            getattr(block, f.name) is None for f in dataclasses.fields(block)
        ):
            continue  # on one line: `law: !Eq27 {}`, `disturbances: {}`
        if dataclasses.is_dataclass(block):
            comments = field_comments(type(block))
        else:  # a Drake struct: SimulatorConfig
            comments = {k: [f"# {v}"] for k, v in SIMULATOR_COMMENTS.items()}
        text = "\n" + "\n".join(block_lines(out, path)) + "\n"
        indent = "  " * len(path)
        for name, comment in comments.items():
            if dataclasses.is_dataclass(block) and getattr(block, name) is None:
                continue
            above = "".join(f"\n{indent}{line}" for line in comment)
            assert f"{above}\n{indent}{name}:" in text, (path, name)
            printed += len(comment)
        checked[".".join(path)] = comments
    assert printed == sum(line.lstrip().startswith("#") for line in out.splitlines())
    blocks = ["", "ilc", "periods", "simulator"]
    if simulation == "sim2":
        blocks += ["human", "robot", "controller", "task", "visualization"]
    else:
        blocks += ["plant", "task", "periods.schedule"]  # !Gaussian's fields
    for name in blocks:
        assert checked.get(name), name  # checked, and it has comments


# ---- uses_seed: a noisy force sensor draws from the seed ------------------------------
def test_a_noisy_sensor_makes_table_one_runs_depend_on_the_seed(tmp_path, capsys):
    """Kills: uses_seed ignoring the force sensor's noise (Table I's periods
    are listed, so only the noise draws from the seed): the summary recorded
    seed null and --seed was refused."""
    scenario = tmp_path / "noisy.yaml"
    scenario.write_text(
        "periods: {schedule: table1}\n"
        "disturbances:\n"
        "  force_sensor: {enabled: true, noise_std_n: [0.05, 0.05], rate_hz: 20.0}\n"
    )
    summaries = {}
    for seed in (3, 4):
        out = tmp_path / f"seed{seed}"
        status, _, err = run_cli(
            ["sim2", "--scenario", scenario, "--seed", seed, "--iterations", 1,
             "--out", out, "--quiet"], capsys,
        )  # fmt: skip
        assert status == 0, err
        summaries[seed] = json.loads((out / "summary.json").read_text())
    assert summaries[3]["seed"] == 3 and summaries[4]["seed"] == 4
    assert summaries[3]["periods"] == "table1"
    (first,), (second,) = summaries[3]["iterations"], summaries[4]["iterations"]
    assert first["period"] == second["period"]  # Table I's, not drawn
    assert first["max_force"] != second["max_force"]  # the noise is the seed's


# ---- main: bad input is exit 2 and one line; a bug is exit 3 with its traceback ------
def test_an_internal_value_error_deep_in_a_run_is_a_bug(tmp_path, capsys, monkeypatch):
    """Kills: scilc's main catching ValueError (InputError is one) as bad input."""
    from scilc_drake.core.ilc import PeriodVaryingILC

    def broken(self, *args, **kwargs):
        raise ValueError("an internal mistake deep in the learning update")

    monkeypatch.setattr(PeriodVaryingILC, "update", broken)
    scenario = tmp_path / "fast.yaml"
    scenario.write_text(FAST_SIM1)
    status, _, err = run_cli(
        ["sim1", "--scenario", scenario, "--iterations", 2, "--out", tmp_path / "run",
         "--quiet"], capsys,
    )  # fmt: skip
    assert status == 3, err
    assert "Traceback" in err and "internal error" in err
    assert "an internal mistake deep in the learning update" in err
    # and bad input stays one line, exit 2
    status, _, err = run_cli(["sim1", "--iterations", -3], capsys)
    assert status == 2 and err.count("\n") == 1 and "Traceback" not in err, err


REPO_URDF = Path(__file__).resolve().parent.parent / "urdf" / "two_link_arm.urdf"


@pytest.fixture
def runs_started(monkeypatch):
    """run_sim1 and run_sim2 replaced by a stand-in that records the call and
    fails it: a refusal "at once" comes before any diagram is built, any grid
    allocated or any trial simulated, so the list stays empty."""
    from scilc_drake.experiments import sim1, sim2

    started = []

    def run(*args, **kwargs):
        started.append(args)
        raise AssertionError("the run started: refused too late")

    monkeypatch.setattr(sim1, "run_sim1", run)
    monkeypatch.setattr(sim2, "run_sim2", run)
    return started


# ---- costs that cannot fit: refused at once, with the number ---------------
@pytest.mark.parametrize(
    "simulation, text, fragment",
    [
        ("sim2", "periods: {desired_period_s: 1.0e9}\n", "integrator steps"),
        ("sim2", "periods: {desired_period_s: 1.0e6}\n", "integrator steps"),
        ("sim2", "controller: {constraint_rate: 1.0e9}\n", "fastest rate 1e+09"),
        ("sim1", "ilc: {grid_step_s: 1.0e-7}\n", "a grid of 1e+08 points"),
        ("sim1", "ilc: {sample_period_s: 1.0e-7}\n", "samples a trial"),
        ("sim2", "ilc: {sample_period_s: 100.0}\n", "fewer than 20 samples"),
        (
            "sim2",
            "robot: {start_joint_guess: [.nan, 0]}\n",
            "robot.start_joint_guess must be finite",
        ),
    ],
)
def test_a_scenario_that_cannot_run_is_refused_at_once(
    tmp_path, capsys, simulation, text, fragment, runs_started
):
    path = scenario_file(tmp_path, simulation, text)
    expect_bad_input(
        [simulation, "--scenario", path, "--out", tmp_path / "o"], capsys, fragment
    )
    assert runs_started == []  # refused from the numbers, before the run
    assert not (tmp_path / "o" / "summary.json").exists()


def test_a_huge_iteration_count_is_refused_with_the_memory_it_needs(tmp_path, capsys):
    expect_bad_input(
        ["sim1", "--iterations", "1000000000000", "--out", tmp_path / "o"],
        capsys,
        "1,000,000,000,000 iterations",
    )


# ---- what the run used is what the summary says -----------------------------
def test_options_the_schedule_ignores_are_errors(tmp_path, capsys):
    listed = scenario_file(
        tmp_path, "sim2", "periods: {listed_s: [9.0, 10.0, 11.0]}\niterations: 3\n"
    )
    expect_bad_input(
        [
            "sim2",
            "--scenario",
            listed,
            "--periods",
            "gaussian",
            "--out",
            tmp_path / "a",
        ],
        capsys,
        "would be ignored",
    )
    expect_bad_input(
        ["sim2", "--seed", "3", "--out", tmp_path / "b"], capsys, "--seed has no effect"
    )


def test_the_summary_says_listed_periods_and_no_seed(tmp_path, capsys):
    listed = scenario_file(
        tmp_path, "sim1", "periods: {listed_s: [9.0, 11.0]}\niterations: 2\n"
    )
    out = tmp_path / "o"
    assert (
        run_cli(["sim1", "--scenario", listed, "--out", out, "--quiet"], capsys)[0] == 0
    )
    summary = json.loads((out / "summary.json").read_text())
    assert summary["periods"] == "listed" and summary["seed"] is None
    assert [r["period"] for r in summary["iterations"]] == [9.0, 11.0]


# ---- outputs checked before simulating --------------------------------------
def test_a_folder_given_as_the_recording_is_refused_before_the_run(
    tmp_path, capsys, runs_started
):
    folder = tmp_path / "run.html"
    folder.mkdir()
    out = tmp_path / "o"
    expect_bad_input(
        ["sim2", "--iterations", "2", "--record", folder, "--out", out],
        capsys,
        "is a folder",
    )
    assert runs_started == []  # refused before any trial
    assert not (out / "summary.json").exists()


# ---- what a newcomer missed ------------------------------------------------------
def test_every_run_folder_gets_a_figure_and_plot_draws_one(tmp_path, capsys):
    from matplotlib import image

    out = finished_run(tmp_path, capsys, iterations=3)
    assert image.imread(out / "run.png").shape[1] > 800
    target = tmp_path / "again.png"
    assert run_cli(["plot", out, "--out", target], capsys)[0] == 0
    assert image.imread(target).shape == image.imread(out / "run.png").shape
    expect_bad_input(["plot", tmp_path / "nothing"], capsys, "holds no run")
    (out / "summary.json").write_text("{not json")
    expect_bad_input(["plot", out], capsys, "summary.json is unreadable")


def test_paths_in_a_scenario_are_relative_to_its_file(tmp_path, capsys, monkeypatch):
    folder = tmp_path / "setup"
    (folder / "arms").mkdir(parents=True)
    (folder / "arms" / "arm.urdf").write_text(REPO_URDF.read_text())
    scenario = folder / "mine.yaml"
    scenario.write_text(
        "iterations: 1\nperiods: {listed_s: [1.0]}\nrobot: {model: arms/arm.urdf}\n"
    )
    monkeypatch.chdir(tmp_path)  # not the scenario's folder
    assert (
        run_cli(["sim2", "--scenario", scenario, "--out", "o", "--quiet"], capsys)[0]
        == 0
    )
    saved = (tmp_path / "o" / "scenario.yaml").read_text()
    assert str(folder / "arms" / "arm.urdf") in saved  # absolute in the run's copy


def test_drake_warnings_follow_quiet(tmp_path):
    urdf = tmp_path / "arm.urdf"  # a tag Drake warns about
    urdf.write_text(
        REPO_URDF.read_text().replace(
            '<joint name="elbow" type="continuous">',
            '<joint name="elbow" type="continuous"><calibration rising="0.0"/>',
        )
    )
    scenario = scenario_file(
        tmp_path,
        "sim2",
        f"iterations: 1\nperiods: {{listed_s: [0.5]}}\nrobot: {{model: {urdf}}}\n",
    )
    common = [*SCILC, "sim2", "--scenario", str(scenario), "--force"]
    loud = subprocess.run(
        [*common, "--out", str(tmp_path / "a")], capture_output=True, text=True
    )
    quiet = subprocess.run(
        [*common, "--out", str(tmp_path / "b"), "--quiet"],
        capture_output=True,
        text=True,
    )
    assert loud.returncode == quiet.returncode == 0, loud.stderr + quiet.stderr
    assert "calibration" in loud.stderr  # Drake's warning, shown without --quiet
    assert quiet.stderr == ""


def test_progress_is_plain_lines_in_a_log(tmp_path):
    result = subprocess.run(
        [*SCILC, "sim1", "--iterations", "3", "--out", str(tmp_path / "o")],
        capture_output=True,
        text=True,
    )  # stderr is a pipe, not a terminal
    assert result.returncode == 0, result.stderr
    assert "\r" not in result.stderr
    lines = result.stderr.strip().splitlines()
    assert [line.split()[1] for line in lines] == ["1/3", "2/3", "3/3"], lines


def test_help_version_and_show_scenario_comments(capsys):
    import re

    from scilc_drake.app.cli_parser import build_parser

    with pytest.raises(SystemExit):
        build_parser().parse_args(["--version"])
    assert re.match(r"scilc \d+\.\d+", capsys.readouterr().out)
    parser = build_parser()
    subcommands = parser._subparsers._group_actions[0].choices
    for name, sub in subcommands.items():
        assert sub.description, name
    sim2_help = subcommands["sim2"].format_help()
    for fragment in ("count", "integer", "x real time", "(file)"):
        assert fragment in sim2_help, fragment
    status, out, _ = run_cli(["show-scenario", "sim2", "--law", "eq27"], capsys)
    assert status == 0 and "\n  law: !Eq27 {}\n" in out  # ilc.law
    assert "  # the diagonal of K_h (N/m)" in out  # human's fields
    assert "  # the diagonals of K_p (N/m) and K_v (N s/m)" in out  # controller's
    assert "  # the frame welded to the world" in out  # robot's fields too
    expect_bad_input(  # Simulation I's laws learn from the error, not a force
        ["show-scenario", "sim1", "--law", "eq27"], capsys, "choose one of d-type"
    )


# ---- what the command line reports ----------------------------------------------
def test_an_internal_error_is_a_bug_not_bad_input(monkeypatch, capsys):
    import scilc_drake.app.cli as cli

    def broken(args):
        raise ValueError("an internal mistake")

    monkeypatch.setitem(cli.__dict__, "show_scenario", broken)
    status = cli.main(["show-scenario", "sim1"])
    err = capsys.readouterr().err
    assert status == 3, err
    assert "Traceback" in err and "internal error" in err


@pytest.mark.parametrize("speed", ["nan", "inf", "-inf"])
def test_a_meshcat_speed_must_be_finite(tmp_path, capsys, speed):
    expect_bad_input(
        ["sim2", "--meshcat", f"--meshcat-speed={speed}", "--out", tmp_path / "o"],
        capsys,
        "finite",
    )


def test_help_and_choice_errors_list_learn_and_show_no_markup(capsys):
    from scilc_drake.app.cli_parser import build_parser

    text = build_parser().format_help()
    assert "learn" in text and "``" not in text and ":class:" not in text
    expect_bad_input(["nonsense"], capsys, "'learn'")
    result = subprocess.run(
        [sys.executable, "-m", "scilc_drake.app.cli", "learn", "--help"],
        capture_output=True,
        text=True,
    )
    assert result.returncode == 0 and "init" in result.stdout


def test_an_update_that_overflows_stops_the_run_as_diverged(tmp_path, capsys):
    path = scenario_file(tmp_path, "sim1", "plant: {initial_state: 1.0e+308}\n")
    status, _, err = run_cli(
        ["sim1", "--scenario", path, "--iterations", "2", "--out", tmp_path / "o"],
        capsys,
    )
    assert status == 1, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "the learned signal is not finite" in lines[0], err


def test_paths_that_exist_are_not_said_to_be_missing(tmp_path, capsys):
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    afile = tmp_path / "afile"
    afile.write_text("")
    for path in (fifo, afile):
        expect_bad_input(["plot", path], capsys, "is not a folder")
    spec = tmp_path / "spec.yaml"
    spec.write_text("simulation: sim1\naxes: {seed: [0]}\n")
    expect_bad_input(
        ["sweep", spec, "--scheduler", "tls://127.0.0.1:1", "--scheduler-ca", fifo,
         "--scheduler-cert", afile, "--out", tmp_path / "o"],
        capsys,
        "is a FIFO (named pipe), not a file",
    )  # fmt: skip


def test_a_trial_error_control_would_never_finish_stops_as_diverged(tmp_path):
    # plant.input_gain 1e12: the step estimate does not see the plant's gain, error
    # control cut the steps ever smaller, and iteration 2 ran for hours (in a
    # child with a timeout, so a regression fails here instead of hanging)
    path = scenario_file(tmp_path, "sim1", "plant: {input_gain: 1.0e+12}\n")
    result = subprocess.run(
        [sys.executable, "-m", "scilc_drake.app.cli", "sim1", "--scenario", str(path),
         "--iterations", "3", "--out", str(tmp_path / "o"), "--quiet"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert result.returncode == 1, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "smaller than minimum allowed" in lines[0], lines


def test_a_failed_drake_assertion_is_reported_as_a_bug(monkeypatch, capsys):
    import scilc_drake.app.cli as cli

    def drake_fails(args):  # what pydrake raises for a DRAKE_DEMAND
        raise SystemExit(
            "Failure at geometry/shape.cc:110 in Box(): condition 'x' failed."
        )

    monkeypatch.setitem(cli.__dict__, "show_scenario", drake_fails)
    assert cli.main(["show-scenario", "sim1"]) == 3
    err = capsys.readouterr().err
    assert "Failure at geometry" in err and "internal error" in err


@pytest.mark.parametrize(
    "command",
    [
        ["sim2", "--scenario", "LONG.yaml"],
        ["analyze", "sim1", "--scenario", "LONG.yaml"],
        ["sim1", "--resume", "LONG"],
        ["plot", "LONG"],
    ],
)
def test_an_input_path_longer_than_the_system_allows_is_one_line(
    command, tmp_path, capsys
):
    long = str(tmp_path / ("a" * 5000))
    args = [a.replace("LONG", long) for a in command]
    status, out, err = run_cli(args, capsys)
    assert status == 2 and out == ""
    assert err == (
        f"scilc: error: {long[:60]}...{args[-1][-17:]}: the path or one of its "
        f"names is longer than this system allows ({len(args[-1]):,} characters; "
        "File name too long)\n"
    )


def test_a_users_figure_in_the_output_folder_is_kept(tmp_path, capsys):
    # run.png is a file a run writes; one the tool did not write stays, with
    # --force too (it was overwritten: only summary.json and the like counted)
    out = tmp_path / "mine"
    out.mkdir()
    (out / "run.png").write_bytes(b"my figure")
    for force in ([], ["--force"]):
        status, _, err = run_cli(
            ["sim1", "--iterations", "1", "--out", out, "--quiet", *force], capsys
        )
        assert (status, err) == (
            2,
            f"scilc: error: {out} holds files that are not a scilc run's (run.png); "
            "scilc does not replace them (not even with --force): choose another "
            "--out\n",
        )
        assert sorted(p.name for p in out.iterdir()) == ["run.png"]
        assert (out / "run.png").read_bytes() == b"my figure"
