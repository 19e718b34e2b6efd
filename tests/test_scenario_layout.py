"""The scenario as nested blocks: the flat layout's migration, dotted and
flat names, Drake's SimulatorConfig as the simulator block, the disturbances
block made from its registry, and show-scenario's comments at every depth.

Scenario input, every field checked: duplicate keys and alias bombs refused
before Drake's loader, seeds and times in range, a field the other settings
ignore refused, the files a scenario names regular and bounded, every check
an InputError (exit 2, one line)."""

import copy
import dataclasses
import logging
import os
import pickle
import subprocess
import sys
from pathlib import Path
from typing import Optional

import numpy as np
import pytest
import yaml
from pydrake.systems.analysis import RungeKutta2Integrator, SimulatorConfig

from scilc_drake.core.errors import InputError
from scilc_drake.core.files import read_user_file
from scilc_drake.core.trajectories import MAX_CSV_BYTES, desired_from_csv
from scilc_drake.core.yaml_safety import MAX_CHARS
from scilc_drake.experiments.builders import make_simulator
from scilc_drake.experiments.disturbances import DISTURBANCES, ForceSensorSpec
from scilc_drake.experiments.period_knowledge import Online, OnlinePhaseSpec, Predicted
from scilc_drake.experiments.periods import Gaussian, Table1
from scilc_drake.experiments.scenario_blocks import (
    DisturbancesSpec,
    simulator_fields,
)
from scilc_drake.experiments.scenario_checks import check_resources
from scilc_drake.experiments.scenario_fields import set_field, with_fields
from scilc_drake.experiments.scenario_files import (
    dump_scenario_with_comments,
    load_scenario,
    parse_scenario,
)
from scilc_drake.experiments.scenario_layout import (
    FLAT_NAMES,
    field_comments,
    field_path,
)
from scilc_drake.experiments.scenarios import (
    ScenarioError,
    Sim1Settings,
    Sim2Settings,
    dump_scenario,
)
from scilc_drake.experiments.sim1 import build_sim1_diagram
from scilc_drake.studies.spec_fields import resolve_field
from tests.helpers import alias_bomb, expect_bad_input, run_cli, scenario_file

DATA = Path(__file__).parent / "data"
SCENARIOS = Path(__file__).parents[1] / "scenarios"


@pytest.mark.parametrize(
    ("simulation", "flat", "nested", "moved"),
    [
        ("sim1", "flat_paper_sim1.yaml", "paper_sim1.yaml", 17),
        ("sim2", "flat_paper_sim2.yaml", "paper_sim2.yaml", 26),
        ("sim2", "flat_panda_realistic.yaml", "panda_realistic.yaml", 19),
    ],
)
def test_a_flat_file_of_scilc_0_3_loads_as_its_nested_twin_with_one_warning(
    simulation, flat, nested, moved, caplog
):
    # the shipped files were the flat ones until this layout (kept in
    # tests/data as they were): each migrates to the very scenario its
    # rewritten twin describes, field for field
    with caplog.at_level(logging.WARNING, logger="scilc_drake"):
        migrated = load_scenario(simulation, DATA / flat)
    assert [r.getMessage() for r in caplog.records] == [
        f"{DATA / flat}: the flat layout of scilc 0.3 ({moved} fields moved into "
        f"blocks, e.g. {next(iter(_first_flat_key(DATA / flat, simulation)))}); "
        f"scilc show-scenario {simulation} --scenario {DATA / flat} prints it in "
        "the nested layout"
    ]
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="scilc_drake"):
        rewritten = load_scenario(simulation, SCENARIOS / nested)
    assert caplog.records == []  # the shipped files are nested: no warning
    assert dump_scenario(migrated) == dump_scenario(rewritten)


def _first_flat_key(path: Path, simulation: str):
    table = FLAT_NAMES[simulation]
    for key in yaml.safe_load(path.read_text()):
        if key in table:
            yield f"{key} -> {table[key]}"


def test_the_migration_moves_values_tags_and_whole_blocks_into_place():
    text = (
        "method: phase\n"
        "periods: gaussian\n"  # the flat schedule: a scalar
        "period_std_s: 0.25\n"
        "period_knowledge: online\n"  # the flat kind: a scalar
        "online_phase: {alpha: 0.3}\n"  # a whole block moves
        "integrator_accuracy: 1.0e-4\n"
        "force_sensor: {enabled: true, rate_hz: 500.0}\n"
        "human_path: !LissajousTrajectory\n"
        "  center_m: [0.4, 0.0]\n"
        "  amplitudes_m: [0.1, 0.05]\n"
        "  angular_rates: [0.6283185307179586, 1.2566370614359172]\n"
        "  phases_rad: [0.0, 0.0]\n"
        "urdf_path: arm.urdf\n"
    )
    scenario = parse_scenario("sim2", text)
    assert scenario.ilc.method == "phase"
    assert scenario.periods.schedule == Gaussian(std_s=0.25)
    assert scenario.period_knowledge == Online(estimator=OnlinePhaseSpec(alpha=0.3))
    assert scenario.simulator.accuracy == 1e-4
    assert scenario.disturbances.force_sensor == ForceSensorSpec(rate_hz=500.0)
    assert type(scenario.human.path).__name__ == "LissajousTrajectory"
    assert scenario.human.path.amplitudes_m == [0.1, 0.05]
    assert scenario.robot.model == "arm.urdf"
    assert scenario.robot.start_joint_guess == [1.4, -2.8]  # the block's default


def test_a_field_given_in_both_layouts_is_refused_naming_both():
    with pytest.raises(ScenarioError, match=r"^s: urdf_path .* and robot.model are "):
        parse_scenario("sim2", "urdf_path: a.urdf\nrobot: {model: b.urdf}\n", "s")
    with pytest.raises(ScenarioError, match="method .* and ilc.method are both"):
        parse_scenario("sim1", "method: phase\nilc: {method: stretch}\n")


def test_the_nested_blocks_of_periods_and_period_knowledge_are_not_flat_names():
    scenario = parse_scenario(
        "sim1", "periods: {schedule: table1}\nperiod_knowledge: {kind: predicted}\n"
    )
    assert scenario.periods.schedule == Table1()
    assert scenario.period_knowledge == Predicted()


@pytest.mark.parametrize(
    ("simulation", "name", "path"),
    [
        ("sim1", "method", "ilc.method"),
        ("sim1", "period_std_s", "periods.schedule.std_s"),  # 0.3 -> 0.4 -> now
        ("sim1", "periods", "periods.schedule"),
        ("sim1", "periods.schedule.std_s", "periods.schedule.std_s"),  # itself
        ("sim1", "periods.std_s", "periods.schedule.std_s"),  # 0.4's name
        ("sim1", "online_phase.alpha", "period_knowledge.estimator.alpha"),
        ("sim1", "model_law.gradient_step", "ilc.law.gradient_step"),
        ("sim1", "period_knowledge.kind", "period_knowledge"),
        ("sim1", "initial_state", "plant.initial_state"),
        ("sim2", "force_sensor.noise_std_n", "disturbances.force_sensor.noise_std_n"),
        ("sim2", "human_path.center_m", "human.path.center_m"),
        ("sim2", "task_space", "task.space"),
        ("sim2", "iterations", "iterations"),
        ("sim1", "human_stiffness", "human_stiffness"),  # not Simulation I's
    ],
)
def test_field_path_maps_a_flat_name_to_its_dotted_path(simulation, name, path):
    assert field_path(simulation, name) == path


def test_every_flat_name_resolves_to_a_field_of_its_simulation():
    for simulation, table in FLAT_NAMES.items():
        for flat, dotted in table.items():
            assert resolve_field(simulation, flat) == resolve_field(simulation, dotted)


def test_with_fields_sets_flat_and_dotted_names_on_a_copy():
    base = Sim2Settings()
    changed = with_fields(base, {"controller.damping": [1.0, 2.0]}, method="phase")
    assert changed.ilc.method == "phase" and changed.controller.damping == [1.0, 2.0]
    assert base.ilc.method == "stretch" and base.controller.damping == [6.8, 7.5]
    with pytest.raises(ScenarioError, match="disturbances.force_sensor is off"):
        set_field(base, "force_sensor.rate_hz", 400.0)
    set_field(base, "force_sensor.enabled", True)
    set_field(base, "force_sensor.rate_hz", 400.0)
    assert base.disturbances.force_sensor == ForceSensorSpec(rate_hz=400.0)
    set_field(base, "force_sensor.enabled", False)
    assert base.disturbances.force_sensor is None


def test_the_simulator_block_is_drakes_simulator_config_and_is_applied():
    scenario = parse_scenario(
        "sim1",
        "simulator: {integration_scheme: runge_kutta2, use_error_control: false,"
        " max_step_size: 0.001}\n",
    )
    assert isinstance(scenario.simulator, SimulatorConfig)
    scenario.validate()
    simulator = make_simulator(scenario, build_sim1_diagram(scenario).diagram)
    integrator = simulator.get_integrator()
    assert isinstance(integrator, RungeKutta2Integrator)
    assert integrator.get_maximum_step_size() == 0.001
    assert integrator.get_fixed_step_mode()  # use_error_control false
    # each simulation's default: error-controlled RK3, the paper's accuracies
    assert simulator_fields(Sim1Settings().simulator)["accuracy"] == 1e-5
    assert simulator_fields(Sim2Settings().simulator)["accuracy"] == 1e-3


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (
            "integration_scheme: rk4",
            "unknown simulator.integration_scheme .rk4.; choose",
        ),
        ("start_time: 1.0", "simulator.start_time must be 0"),
        ("target_realtime_rate: -1.0", "simulator.target_realtime_rate must be >= 0"),
        ("accuracy: 2.0", r"simulator.accuracy must be in \[1e-10, 1\], got 2"),
        ("max_step_size: 0.0", "simulator.max_step_size"),
    ],
)
def test_a_bad_simulator_field_is_refused_by_name(text, message):
    scenario = parse_scenario("sim1", f"simulator: {{{text}}}\n")
    with pytest.raises(ScenarioError, match=message):
        scenario.validate()


def test_a_scenario_copies_and_pickles_whole():
    scenario = parse_scenario("sim2", "simulator: {accuracy: 2.0e-4}\n")
    for copied in (copy.deepcopy(scenario), pickle.loads(pickle.dumps(scenario))):
        assert dump_scenario(copied) == dump_scenario(scenario)
        assert copied.simulator is not scenario.simulator


def test_the_disturbances_block_has_one_field_per_registered_disturbance():
    fields = {f.name: f.type for f in dataclasses.fields(DisturbancesSpec)}
    assert fields == {name: Optional[kind] for name, kind in DISTURBANCES.items()}  # noqa: UP045
    assert Sim2Settings().disturbance_blocks() == {}  # all off by default
    on = with_fields(Sim2Settings(), {"disturbances.force_sensor.enabled": True})
    assert list(on.disturbance_blocks()) == ["force_sensor"]


def _dataclass_blocks(value, path=()):
    """(path, block) for every dataclass in a scenario, at every depth."""
    if dataclasses.is_dataclass(value):
        yield path, value
        for f in dataclasses.fields(value):
            yield from _dataclass_blocks(getattr(value, f.name), (*path, f.name))


@pytest.mark.parametrize("schema", [Sim1Settings, Sim2Settings])
def test_show_scenario_prints_every_commented_field_with_its_comment(schema):
    # every field of every block, at its depth, has its comment right above it
    # (a field without one of its own shares the comment of the field above:
    # then the comment is above that one)
    lines = dump_scenario_with_comments(schema()).splitlines()
    checked = 0
    for path, block in _dataclass_blocks(schema()):
        indent = "  " * len(path)
        keys = [f"{indent}{f.name}:" for f in dataclasses.fields(block)]
        at = _block_start(lines, path)
        for name, comment in field_comments(type(block)).items():
            if getattr(block, name, None) is None:  # an Optional left out: not dumped
                continue
            row = next(
                k
                for k in range(at, len(lines))
                if lines[k].startswith(f"{indent}{name}:")
            )
            above = lines[row - len(comment) : row]
            assert above == [indent + c for c in comment], (path, name)
            checked += 1
        assert keys or not dataclasses.fields(block)  # a block with fields
    assert checked > (25 if schema is Sim1Settings else 50)
    # Drake's SimulatorConfig has no Python source: its comments are ours
    start = lines.index("simulator:")
    row = next(
        k for k in range(start, len(lines)) if lines[k].startswith("  accuracy:")
    )
    assert lines[row - 1] == "  # the error control's target accuracy (relative)"


def _block_start(lines: list[str], path: tuple) -> int:
    at = 0
    for depth, name in enumerate(path):
        at = next(
            k
            for k in range(at, len(lines))
            if lines[k].startswith("  " * depth + f"{name}:")
        )
    return at


def test_scenarios_compare_field_by_field_the_simulator_too():
    assert Sim1Settings() == Sim1Settings() and Sim2Settings() == Sim2Settings()
    other = Sim1Settings()
    other.simulator.accuracy = 1e-4
    assert other != Sim1Settings()
    assert with_fields(Sim1Settings(), method="phase") != Sim1Settings()
    assert Sim1Settings() != Sim2Settings()


def test_an_error_controlled_scheme_runs_with_fixed_steps(tmp_path):
    # Drake 1.51.1's ExtractSimulatorConfig aborts the process (not an
    # exception) for RK3 in fixed-step mode, and every trial reads the config
    # back: run in a process of its own, and its steps are the fixed ones
    scenario = tmp_path / "fixed.yaml"
    scenario.write_text(
        "iterations: 2\nsimulator: {use_error_control: false, max_step_size: 0.005}\n"
    )
    out = tmp_path / "run"
    done = subprocess.run(
        [sys.executable, "-m", "scilc_drake.app.cli", "sim1", "--scenario",
         str(scenario), "--out", str(out), "--quiet"],
        capture_output=True, text=True, timeout=300,
        env={**os.environ, "MPLBACKEND": "Agg"},
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    with np.load(out / "trajectories.npz") as data:
        for iteration in (1, 2):
            times = data[f"time_{iteration:03d}"]
            steps = np.diff(times)[:-1]  # the last one ends the trial at T_i
            np.testing.assert_allclose(steps, 0.005, rtol=1e-9)


def test_an_implicit_scheme_is_not_held_to_the_explicit_steps_stability():
    # a 1 kHz sensor makes Simulation II's fastest rate 2.5e3 1/s: an explicit
    # RK3 needs ~2.5 / 2.5e3 s steps, 10,000 a 10 s trial; a trial of 300 s is
    # over the 200,000-step budget, but not for an implicit scheme (its steps
    # are bounded by max_step_size only: 3,000)
    settings = {
        "periods.listed_s": [300.0],
        "iterations": 1,
        "disturbances.force_sensor.enabled": True,
        "disturbances.force_sensor.rate_hz": 1000.0,
    }
    explicit = with_fields(Sim2Settings(), settings)
    with pytest.raises(ScenarioError, match="integrator steps"):
        check_resources(explicit)
    implicit = with_fields(
        Sim2Settings(), {**settings, "simulator.integration_scheme": "radau3"}
    )
    check_resources(implicit)


@pytest.mark.parametrize("simulation", ["sim1", "sim2"])
def test_the_variants_reference_lists_each_variant_and_each_entry_loads(simulation):
    # scilc show-scenario --variants: every registered variant, and each entry
    # is YAML that loads, in its place, as that variant with its defaults
    from scilc_drake.core.ilc.laws import LAW_VARIANTS
    from scilc_drake.experiments.period_knowledge import PERIOD_KNOWLEDGE
    from scilc_drake.experiments.periods import PERIOD_SCHEDULES, VARIATIONS
    from scilc_drake.experiments.scenario_files import variants_reference
    from scilc_drake.experiments.scenarios import laws_for

    text = variants_reference(simulation)
    signal = "error" if simulation == "sim1" else "force"
    places = {  # an entry's key -> (the block it goes under, its variants)
        "schedule": ("periods", PERIOD_SCHEDULES.variants.values()),
        "variation": ("periods", VARIATIONS.variants.values()),
        "law": ("ilc", [LAW_VARIANTS.variants[n] for n in laws_for(signal)]),
        "period_knowledge": (None, PERIOD_KNOWLEDGE.variants.values()),
    }
    entries: list[list[str]] = []
    for line in text.splitlines():
        if line and not line.startswith(("#", " ")):
            entries.append([line])
        elif line.startswith(" ") and entries:
            entries[-1].append(line)
    loaded = set()
    for entry in entries:
        key = entry[0].split(":")[0]
        if key == "force_sensor":  # a disturbance: its block, on
            scenario = parse_scenario(
                "sim2", "disturbances:\n" + "".join(f"  {x}\n" for x in entry)
            )
            assert scenario.disturbances.force_sensor == ForceSensorSpec()
            loaded.add(ForceSensorSpec)
            continue
        block, variants = places[key]
        yaml_text = "\n".join(entry) + "\n"
        if block:
            yaml_text = f"{block}:\n" + "".join(f"  {x}\n" for x in entry)
        scenario = parse_scenario(simulation, yaml_text)
        value = (
            getattr(getattr(scenario, block), key) if block else scenario.knowledge()
        )
        assert type(value) in list(variants) and value == type(value)(), entry
        loaded.add(type(value))
    expected = {v for _, variants in places.values() for v in variants}
    if simulation == "sim2":
        expected.add(ForceSensorSpec)
    assert loaded == expected


@pytest.mark.parametrize("name", ["q_filter_cutoff_hz", "derivative_filter_cutoff_hz"])
def test_a_tiny_cutoff_in_a_scenario_is_bad_input(tmp_path, capsys, name):
    path = scenario_file(tmp_path, "sim1", f"ilc: {{{name}: 1.0e-300}}\n")
    expect_bad_input(
        ["sim1", "--scenario", path, "--iterations", "1", "--out", tmp_path / "o"],
        capsys,
        f"ilc.{name}: filter cutoff must be in",
    )


@pytest.mark.parametrize("text", ["", "# only a comment\n", "- a list\n", "3\n"])
def test_a_scenario_that_is_not_a_mapping_says_so(tmp_path, capsys, text):
    path = scenario_file(tmp_path, "sim1", text)
    expect_bad_input(
        ["sim1", "--scenario", path, "--out", tmp_path / "o"],
        capsys,
        "is not a mapping of scenario fields",
    )


# ---- scenario files: checked before Drake's loader, errors cut --------------
def show(simulation, text, tmp_path, capsys, fragment):
    path = scenario_file(tmp_path, simulation, text)
    expect_bad_input(
        ["show-scenario", simulation, "--scenario", path], capsys, fragment
    )


@pytest.fixture
def drakes_loader_calls(monkeypatch):
    """Drake's yaml_load_typed (which expands a bomb into gigabytes and keeps
    the last of two equal keys) replaced by a stand-in that records the call
    and fails it: text refused by the checks before it leaves the list empty."""
    from scilc_drake.experiments import scenario_files

    calls = []

    def loader(**kwargs):
        calls.append(kwargs)
        raise AssertionError("Drake's loader was reached")

    monkeypatch.setattr(scenario_files, "yaml_load_typed", loader)
    return calls


def test_an_alias_bomb_in_a_scenario_is_one_line_at_once(
    tmp_path, capsys, drakes_loader_calls
):
    show(
        "sim1", alias_bomb(levels=7, width=8), tmp_path, capsys, "expands to more than"
    )
    assert drakes_loader_calls == []


@pytest.mark.parametrize(
    "text, fragment",
    [
        (
            "seed: 1\nilc: {method: stretch}\nseed: 2\n",
            "duplicate key 'seed' at line 3",
        ),
        (
            "period_knowledge:\n  kind: online\n  online:\n    alpha: 0.5\n"
            "    alpha: 0.6\n",
            "duplicate key 'alpha' at line 5 (first given at line 4)",
        ),
    ],
)
def test_a_duplicate_key_in_a_scenario_is_refused(
    text, fragment, tmp_path, capsys, drakes_loader_calls
):
    # Drake's loader alone keeps the last value silently (seed 2, alpha 0.6).
    show("sim1", text, tmp_path, capsys, fragment)
    assert drakes_loader_calls == []


def test_drakes_error_text_is_cut(tmp_path, capsys):
    # Drake's SimulatorConfig is checked by Drake alone: its message, cut
    keys = "".join(f"  unknown_key_{i}: 1\n" for i in range(2000))
    path = scenario_file(tmp_path, "sim1", "simulator:\n" + keys)
    status, _, err = run_cli(["show-scenario", "sim1", "--scenario", path], capsys)
    assert status == 2
    assert err.startswith(f"scilc: error: {path}: The fields ['unknown_key_0', ")
    assert err.endswith("...\n") and len(err) == len(f"scilc: error: {path}: ") + 201


def test_an_unknown_field_is_named_with_the_fields_of_its_block(tmp_path, capsys):
    keys = "".join(f"unknown_key_{i}: 1\n" for i in range(2000))
    path = scenario_file(tmp_path, "sim1", keys)
    status, _, err = run_cli(["show-scenario", "sim1", "--scenario", path], capsys)
    assert (status, err) == (
        2,
        f"scilc: error: {path}: scenario has no field 'unknown_key_0' (its fields: "
        "iterations, seed, divergence_max_error, ilc, periods, period_knowledge, "
        "simulator, step_at_knots, plant, task)\n",
    )
    huge = "k" * 1000  # (YAML's longest simple key is 1,024 characters)
    path = scenario_file(tmp_path, "sim1", f"ilc:\n  {huge}: 1\n")
    status, _, err = run_cli(["show-scenario", "sim1", "--scenario", path], capsys)
    assert status == 2 and err.startswith(
        f"scilc: error: {path}: ilc has no field 'kkk"
    )
    assert err.endswith("...\n") and len(err) == len(f"scilc: error: {path}: ") + 401


@pytest.mark.parametrize(
    "text, message",
    [
        ("human: []\n", "human must be a mapping of fields, got []"),
        ("controller: {stiffness: 5}\n", "controller.stiffness must be a list, got 5"),
        ("ilc: {memory_m: 1e9}\n", "ilc.memory_m must be an integer, got '1e9'"),
        ("ilc: {memory_m: 2.5}\n", "ilc.memory_m must be an integer, got 2.5"),
        (
            "ilc: {law: !NormOptimal {input_change_weight: x}}\n",
            "ilc.law.input_change_weight must be a number, got 'x'",
        ),
        (
            "periods: {schedule: !Listed {periods_s: [9.5, a]}}\n",
            "periods.schedule.periods_s[1] must be a number, got 'a'",
        ),
        # an untagged path is the union's first kind (an ellipse), as in Drake
        (
            "human: {path: {semi_axes_m: x}}\n",
            "human.path.semi_axes_m must be a list, got 'x'",
        ),
        ("1: 2\n", "line 1: a key must be a field name, got '1'"),
        ("ilc:\n  memory_m: 2\n  [a]: b\n", "line 3: a key must be a field name"),
        ("task: {7: x}\n", "line 1: a key must be a field name, got '7'"),
    ],
)
def test_a_wrong_type_or_key_names_its_field(text, message, tmp_path, capsys):
    path = scenario_file(tmp_path, "sim2", text)
    status, _, err = run_cli(["show-scenario", "sim2", "--scenario", path], capsys)
    assert status == 2, err
    assert err.startswith(f"scilc: error: {path}: {message}"), err
    assert len(err.splitlines()) == 1 and "Traceback" not in err


# ---- seed --------------------------------------------------------------------
@pytest.mark.parametrize("seed", [-1, 2**32, 10**30])
def test_a_seed_out_of_range_is_refused_naming_the_field(seed, tmp_path, capsys):
    show(
        "sim1",
        f"seed: {seed}\n",
        tmp_path,
        capsys,
        "seed must be an integer in [0, 4294967295]",
    )


def test_the_largest_seed_is_accepted(tmp_path, capsys):
    path = scenario_file(tmp_path, "sim1", f"seed: {2**32 - 1}\n")
    status, out, _ = run_cli(["show-scenario", "sim1", "--scenario", path], capsys)
    assert status == 0 and f"\nseed: {2**32 - 1}\n" in out


# ---- a field the other settings ignore is an error ---------------------------
IGNORED = [
    ("sim1", "periods: {variation: speed, warp_size: 0.3}\n", "periods.warp_size would be ignored: periods.variation is 'speed'"),
    ("sim1", "periods: {variation: truncation, warp_harmonics: 5}\n", "periods.warp_harmonics would be ignored: periods.variation is 'truncation'"),
    ("sim1", "ilc: {phase_harmonics: 4}\n", "ilc.phase_harmonics would be ignored: ilc.method is 'stretch'"),
    ("sim1", "period_knowledge: {predictor: mean}\n", "period_knowledge.predictor would be ignored: period_knowledge is 'oracle' (!Oracle)"),
    ("sim1", "period_knowledge: {kind: predicted, online: {alpha: 0.5}}\n", "period_knowledge.online would be ignored"),
    ("sim1", "ilc: {pace_ridge: 0.5}\n", "ilc.pace_ridge would be ignored: ilc.pace_basis is 'none'"),
    ("sim1", "periods: {listed_s: [9.0, 11.0], std_s: 1.0}\niterations: 2\n", "periods.std_s would be ignored: the listed periods"),
    ("sim2", "periods: {mean_s: 9.0}\n", "periods.mean_s would be ignored: the 'table1' periods"),
    ("sim2", "seed: 3\n", "seed would be ignored: nothing is random"),
    ("sim1", "periods: {listed_s: [9.0, 11.0]}\niterations: 2\nseed: 3\n", "seed would be ignored"),
    ("sim2", "periods: {listed_s: [9.0, 11.0], schedule: gaussian}\niterations: 2\n", "periods.schedule would be ignored: the scenario lists its periods"),
    ("sim2", "disturbances: {force_sensor: {enabled: false, rate_hz: 500.0}}\n", "disturbances.force_sensor.rate_hz would be ignored: disturbances.force_sensor.enabled is false"),
]  # fmt: skip


@pytest.mark.parametrize("simulation, text, fragment", IGNORED)
def test_a_field_the_other_settings_ignore_is_refused(
    simulation, text, fragment, tmp_path, capsys
):
    show(simulation, text, tmp_path, capsys, fragment)


@pytest.mark.parametrize(
    "simulation, text",
    [
        ("sim1", "periods: {variation: warp, warp_size: 0.3, warp_harmonics: 5}\n"),
        ("sim1", "ilc: {method: phase, phase_harmonics: 4}\n"),
        ("sim1", "period_knowledge: {kind: online, predictor: mean, online: {alpha: 0.5}}\n"),
        ("sim2", "periods: {schedule: gaussian, mean_s: 9.0}\nseed: 3\n"),
        ("sim2", "disturbances:\n  force_sensor: {enabled: true, rate_hz: 500.0, noise_std_n: [0.01, 0.01]}\nseed: 3\n"),
        ("sim2", "panda_realistic"),
    ],
)  # fmt: skip
def test_the_same_fields_are_accepted_where_they_are_used(
    simulation, text, tmp_path, capsys
):
    path = (
        text if text == "panda_realistic" else scenario_file(tmp_path, simulation, text)
    )
    status, out, err = run_cli(
        ["show-scenario", simulation, "--scenario", path], capsys
    )
    assert status == 0, err
    assert parse_scenario(simulation, out) == load_scenario(simulation, path)


# ---- every time in range, before any arithmetic -------------------------------
TIMES = [
    ("sim1", "periods: {listed_s: [5.0e-324]}\niterations: 1\n", "every period in periods.schedule.periods_s must be in [0.001, 1e+12] s, got 5e-324"),
    ("sim1", "periods: {desired_period_s: 5.0e-324}\n", "periods.desired_period_s must be in [0.001"),
    ("sim1", "periods: {mean_s: 5.0e-324}\n", "periods.schedule.mean_s must be in [0.001"),
    ("sim1", "periods: {std_s: .inf}\n", "periods.schedule.std_s must be in [0, 1e+12] s, got inf"),
    ("sim1", "ilc: {grid_step_s: 5.0e-324}\n", "ilc.grid_step_s must be in [1e-09"),
    ("sim1", "simulator: {max_step_size: 5.0e-324}\n", "simulator.max_step_size must be in [1e-09"),
    ("sim1", "ilc: {sample_period_s: 5.0e-324}\n", "ilc.sample_period_s must be 0 or in [1e-09"),
    ("sim1", "period_knowledge: {kind: online, online: {update_period_s: 5.0e-324}}\n", "period_knowledge.estimator.update_period_s must be in [1e-09"),
    ("sim1", "period_knowledge: {kind: online, online: {prior_std_s: .nan}}\n", "period_knowledge.estimator.prior_std_s must be in"),
    ("sim1", "simulator: {accuracy: 5.0e-324}\n", "simulator.accuracy must be in [1e-10, 1]"),
    ("sim1", "periods: {std_s: 5.0}\n", "the period schedule: a drawn period is not positive"),
    ("sim2", "periods: {schedule: gaussian, mean_s: 0.01, std_s: 0.004}\n", "a trial period of 0.0006999 s ('gaussian' periods) is below 0.001 s"),
    ("sim2", "disturbances: {force_sensor: {enabled: true, rate_hz: 5.0e-324}}\n", "disturbances.force_sensor.rate_hz must be in [1e-12, 1e+15] Hz, got 5e-324"),
    ("sim2", "disturbances: {force_sensor: {enabled: true, lowpass_hz: .nan}}\n", "disturbances.force_sensor.lowpass_hz must be 0 or in"),
    ("sim2", "controller: {holding_rate: 5.0e-324}\n", "controller.holding_rate must be in [1e-12"),
    ("sim2", "controller: {constraint_settle_s: 5.0e-324}\n", "controller.constraint_settle_s must be in [1e-09"),
]  # fmt: skip


@pytest.mark.parametrize("simulation, text, fragment", TIMES)
def test_a_time_out_of_range_is_refused_naming_the_field(
    simulation, text, fragment, tmp_path, capsys
):
    show(simulation, text, tmp_path, capsys, fragment)


# ---- the online phase's updates count as steps --------------------------------
def test_a_tiny_online_update_period_is_refused_as_too_many_steps(tmp_path, capsys):
    show(
        "sim1",
        "period_knowledge: {kind: online, online: {update_period_s: 1.0e-9}}\n",
        tmp_path,
        capsys,
        "period_knowledge.estimator.update_period_s 1e-09 s makes a trial of 13 s take ~1.3e+10 "
        "steps (an event each); at most 200,000 are allowed",
    )


# ---- files a scenario names: regular, bounded, said what they are -------
def _desired_csv_scenario(tmp_path, target) -> Path:
    return scenario_file(tmp_path, "sim1", f"task:\n  desired_output_csv: {target}\n")


def test_a_fifo_as_the_desired_output_is_refused_without_waiting(tmp_path):
    fifo = tmp_path / "yd.csv"
    os.mkfifo(fifo)  # nobody writes: a blocking open would wait forever
    path = _desired_csv_scenario(tmp_path, fifo)
    result = subprocess.run(
        [sys.executable, "-m", "scilc_drake.app.cli", "show-scenario", "sim1",
         "--scenario", str(path)],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert result.returncode == 2, result.stderr
    assert result.stderr == (
        f"scilc: error: desired_output_csv {fifo} is a FIFO (named pipe), not a file\n"
    )


@pytest.mark.parametrize(
    "target, kind", [("/dev/zero", "a character device"), (".", "a folder")]
)
def test_a_device_or_folder_as_the_desired_output_says_what_it_is(
    target, kind, tmp_path, capsys
):
    target = tmp_path if target == "." else Path(target)
    path = _desired_csv_scenario(tmp_path, target)
    expect_bad_input(
        ["show-scenario", "sim1", "--scenario", path],
        capsys,
        f"desired_output_csv {target} is {kind}, not a file",
    )


def test_a_huge_desired_output_is_refused_before_it_is_read(tmp_path, capsys):
    big = tmp_path / "yd.csv"
    with open(big, "wb") as handle:  # sparse: no disk, no time
        handle.truncate(MAX_CSV_BYTES + 1)
    path = _desired_csv_scenario(tmp_path, big)
    expect_bad_input(
        ["show-scenario", "sim1", "--scenario", path],
        capsys,
        f"desired_output_csv {big} is 16,000,001 bytes; at most 16,000,000 (16 MB) are read",
    )
    with pytest.raises(InputError, match="desired_output_csv .* is 16,000,001 bytes"):
        desired_from_csv(big)  # the library call too


def test_a_scenario_path_that_is_a_folder_or_fifo_says_what_it_is(tmp_path, capsys):
    folder = tmp_path / "folder.yaml"
    folder.mkdir()
    expect_bad_input(
        ["sim1", "--scenario", folder],
        capsys,
        f"scenario file {folder} is a folder, not a file",
    )
    fifo = tmp_path / "fifo.yaml"
    os.mkfifo(fifo)
    expect_bad_input(
        ["show-scenario", "sim1", "--scenario", fifo],
        capsys,
        f"scenario file {fifo} is a FIFO (named pipe), not a file",
    )


def test_a_huge_scenario_file_is_refused_before_it_is_read(tmp_path, capsys):
    big = tmp_path / "big.yaml"
    with open(big, "wb") as handle:
        handle.truncate(MAX_CHARS + 1)
    expect_bad_input(
        ["show-scenario", "sim1", "--scenario", big],
        capsys,
        f"scenario file {big} is 1,000,001 bytes; at most 1,000,000 (1 MB) are read",
    )


def test_read_user_file_reads_a_regular_file_and_refuses_the_rest(tmp_path):
    plain = tmp_path / "a.txt"
    plain.write_text("héllo\n")
    assert read_user_file(plain, "the file", 100) == "héllo\n"
    assert read_user_file(plain, "the file", 100, binary=True) == "héllo\n".encode()
    with pytest.raises(
        InputError,
        match=r"the file .*a.txt is 7 bytes; at most 6 \(6e-06 MB\) are read",
    ):
        read_user_file(plain, "the file", 6)
    with pytest.raises(InputError, match=r"^the file not found: .*nothing$"):
        read_user_file(tmp_path / "nothing", "the file", 100)
    (tmp_path / "latin.txt").write_bytes(b"\xe9\n")
    with pytest.raises(InputError, match="is not UTF-8 text"):
        read_user_file(tmp_path / "latin.txt", "the file", 100)


# ---- every check of a scenario raises InputError -----------------------------
@pytest.mark.parametrize(
    "simulation, text, fragment",
    [
        ("sim1", "periods: {variation: sideways}\n", "unknown periods.variation"),  # the core's parse
        ("sim1", "period_knowledge: {kind: online, online: {alpha: 2.0}}\n",
         "period_knowledge.estimator: alpha must be in (0, 1]"),  # the core's estimator
        ("sim1", "ilc: {method: warp}\n", "unknown ilc.method"),
        ("sim1", "iterations: 0\n", "iterations must be"),
        ("sim1", "periods: {listed_s: [9.0]}\niterations: 2\n", "lists 1 periods for 2"),
        ("sim2", "human: {path: {center_m: [0.4, 0.0], semi_axes_m: [0.2]}}\n",
         "human.path: semi_axes_m needs two entries"),  # trajectories
        ("sim2", "controller: {damping: [0.0, 7.5]}\n", "positive definite"),
        ("sim2", "disturbances: {force_sensor: {bias_n: [1.0]}}\n",
         "disturbances.force_sensor.bias_n needs 2"),
    ],
)  # fmt: skip
def test_every_scenario_check_raises_input_error(simulation, text, fragment):
    with pytest.raises(InputError) as caught:  # a variant's name: when it loads
        parse_scenario(simulation, text).validate()
    assert fragment in str(caught.value)
    with pytest.raises(InputError):
        parse_scenario(simulation, "bogus_key: 1\n")


@pytest.mark.parametrize(
    ("text", "name"),
    [
        ("ilc:\n  method: ", "ilc.method"),
        ("periods:\n  variation: ", "periods.variation"),
        ("ilc:\n  law: ", "ilc.law"),
        ("period_knowledge: ", "period_knowledge"),
    ],
)
def test_a_long_unknown_name_is_cut_in_the_message(text, name):
    with pytest.raises(InputError) as caught:
        parse_scenario("sim1", f"{text}{'x' * 100_000}\n").validate()
    message = str(caught.value)
    assert f"unknown {name} 'xxx" in message and len(message) < 400


def test_a_bad_desired_output_csv_raises_input_error(tmp_path):
    csv = tmp_path / "yd.csv"
    for text, fragment in [
        ("t,y\n0,1\n1,2\n", "header must be time_s"),
        ("time_s,y\n0,1\n1\n", "every row needs 2 columns"),
        ("time_s,y\n0,1\n1,x\n", "every sample must be numbers"),
    ]:
        csv.write_text(text)
        with pytest.raises(InputError, match=fragment):
            desired_from_csv(csv)
