"""Scenario files: YAML read with bounds, every field checked.

(0) yaml_safety: duplicate keys, alias bombs, recursive aliases, deep nesting,
long text, short messages. (1) scenario files go through those checks before
Drake's loader. Later sections: the fields a scenario is refused for.
"""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from scilc_drake.core import yaml_safety
from scilc_drake.core.errors import InputError
from scilc_drake.core.files import read_user_file
from scilc_drake.core.trajectories import MAX_CSV_BYTES, desired_from_csv
from scilc_drake.core.yaml_safety import MAX_CHARS, MAX_NODES, check_yaml, load_yaml
from scilc_drake.experiments.scenarios import load_scenario, parse_scenario
from tests.helpers import expect_bad_input, run_cli, scenario_file


def alias_bomb(levels: int = 9, width: int = 9) -> str:
    """``a0: &a0 [x, ...]``, ``a1: &a1 [*a0, ...]``...: width**levels nodes."""
    lines = ["a0: &a0 [" + ", ".join(["x"] * width) + "]"]
    for level in range(1, levels):
        previous = f"*a{level - 1}"
        lines.append(f"a{level}: &a{level} [" + ", ".join([previous] * width) + "]")
    return "\n".join(lines) + "\n"


# ---- yaml_safety -------------------------------------------------------------
@pytest.mark.parametrize("check", [load_yaml, check_yaml])
def test_an_alias_bomb_is_refused_at_once_in_one_short_line(check, monkeypatch):
    text = alias_bomb()  # 9**9 = 387 million nodes expanded, from 0.4 kB
    assert len(text) < 2048
    # The count walks the composed graph, where an alias is one shared node
    # (about 30 here), listing each node's children a bounded number of times;
    # expanding the aliases would list them hundreds of millions of times.
    listed = [0]  # a count (a yaml node's repr expands its aliases too)
    children = yaml_safety._children

    def counted_children(node):
        listed[0] += 1
        if listed[0] > 1000:
            raise AssertionError("the check expands the aliases")
        return children(node)

    monkeypatch.setattr(yaml_safety, "_children", counted_children)
    with pytest.raises(InputError) as caught:
        check(text, "bomb.yaml")
    message = str(caught.value)
    assert message.startswith("bomb.yaml: the document expands to more than ")
    assert f"{MAX_NODES:,} nodes" in message
    assert "\n" not in message and len(message) < 300


def test_a_document_below_the_node_cap_loads_with_its_aliases_expanded():
    data = load_yaml(alias_bomb(levels=3, width=4), "small.yaml")
    assert data["a2"] == [[["x"] * 4] * 4] * 4
    with pytest.raises(InputError, match="more than 20 nodes"):
        load_yaml(alias_bomb(levels=3, width=4), "small.yaml", max_nodes=20)


@pytest.mark.parametrize("check", [load_yaml, check_yaml])
def test_a_duplicate_key_is_refused_naming_it_and_its_lines(check):
    text = "method: stretch\nseed: 1\nmethod: zero-fill\n"
    with pytest.raises(InputError) as caught:
        check(text, "dup.yaml")
    assert str(caught.value) == (
        "dup.yaml: duplicate key 'method' at line 3 (first given at line 1)"
    )


def test_a_nested_duplicate_key_is_refused_and_merged_keys_may_be_overridden():
    with pytest.raises(InputError, match=r"duplicate key 'x' at line 3"):
        load_yaml("outer:\n  x: 1\n  x: 2\n", "n.yaml")
    merged = load_yaml("base: &b {x: 1, y: 2}\nd: {<<: *b, x: 3}\n", "m.yaml")
    assert merged["d"] == {"x": 3, "y": 2}


@pytest.mark.parametrize(
    "text, fragment",
    [
        ("a: &x [*x]\n", "recursive document"),
        ("[" * 150 + "]" * 150, "nested more than 100 levels deep"),
        ("[" * 5000, "nested too deeply"),
        ("a: 1\n---\nb: 2\n", "expected a single document"),
    ],
)
def test_recursive_deep_and_multi_document_yaml_is_refused(text, fragment):
    with pytest.raises(InputError, match=fragment):
        load_yaml(text, "x.yaml")


def test_long_text_is_refused_before_parsing_and_quotes_are_cut(monkeypatch):
    def parser(*args, **kwargs):
        raise AssertionError("the long text was handed to the parser")

    with monkeypatch.context() as patch, pytest.raises(InputError) as caught:
        patch.setattr(yaml_safety, "UniqueKeySafeLoader", parser)
        check_yaml("x" * 1_000_001, "long.yaml")
    assert str(caught.value) == (
        "long.yaml: 1,000,001 characters; at most 1,000,000 are allowed"
    )
    with pytest.raises(InputError) as caught:  # a parse error quoting a long line
        load_yaml("key: [" + "y" * 5000 + "\n", "cut.yaml")
    assert len(str(caught.value)) <= len("cut.yaml: ") + 200
    with pytest.raises(InputError) as caught:  # a duplicate long key
        load_yaml(f"{'k' * 5000}: 1\n{'k' * 5000}: 2\n", "key.yaml")
    assert len(str(caught.value)) < 300


def test_plain_yaml_loads_as_safe_load_does():
    text = "a: 1\nb: [1.5, two, null]\nc: {d: true}\n"
    assert load_yaml(text, "ok.yaml") == {
        "a": 1,
        "b": [1.5, "two", None],
        "c": {"d": True},
    }
    assert load_yaml("", "empty.yaml") is None
    assert check_yaml(text, "ok.yaml") is None
    with pytest.raises(InputError, match="python/object"):
        load_yaml("!!python/object:os.system {}\n", "unsafe.yaml")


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
    from scilc_drake.experiments import scenarios

    calls = []

    def loader(**kwargs):
        calls.append(kwargs)
        raise AssertionError("Drake's loader was reached")

    monkeypatch.setattr(scenarios, "yaml_load_typed", loader)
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
    keys = "".join(f"unknown_key_{i}: 1\n" for i in range(2000))
    path = scenario_file(tmp_path, "sim1", keys)
    status, _, err = run_cli(["show-scenario", "sim1", "--scenario", path], capsys)
    assert status == 2
    assert err.startswith(f"scilc: error: {path}: The fields ['unknown_key_0', ")
    assert err.endswith("...\n") and len(err) == len(f"scilc: error: {path}: ") + 201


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
