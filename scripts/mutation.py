"""Mutation testing of one package with mutmut 3, and its score.

    python scripts/mutation.py [--package core|systems|lcm|analysis|hardware|learn] [--only GLOB] [COMMAND ...]

``make mutation`` runs it (``make mutation PACKAGE=systems``). COMMAND is
mutmut's (default ``run``; also ``results``, ``show NAME``, ``browse``...)
or ``score`` (the last run's score),
with the package's configuration: mutmut reads one ``[tool.mutmut]`` table
from pyproject.toml (the core's), so this script overrides, per package, the
files mutated, the tests run and the mutants folder (``mutants/<package>/``:
mutmut copies the tree there and runs the tests from the copy; one folder per
package keeps each one's results apart). After ``run`` it prints the score:
mutants killed / total, per file and in all.

Not part of ``make test``: a run on the core takes minutes.
"""

from __future__ import annotations

import argparse
import fnmatch
import json
import os
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

# package -> (files mutated, tests that run against the mutants): each
# package's own tests. The core's are pyproject.toml's [tool.mutmut] (what a
# plain `mutmut run` does).
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["mutmut"]
PACKAGES = {
    "core": (
        PYPROJECT["only_mutate"][0],
        PYPROJECT["pytest_add_cli_args_test_selection"],
    ),
    "systems": (
        "scilc_drake/systems/*",
        [
            "tests/test_sim1_systems.py",
            "tests/test_sim2_systems.py",
            "tests/test_phase_systems.py",
            "tests/test_force_sensor.py",
            "tests/test_learner.py",
            "tests/test_arm.py",
            "tests/test_impedance.py",
            "tests/test_human.py",
            "tests/test_paced_signal.py",
            "tests/test_robots.py",  # robot.py: every arm from a URDF
            "tests/test_period_knowledge.py",  # the phase estimator's wiring
            "tests/test_disturbances.py",
            "tests/test_panda_lcm.py",  # the Panda's LCM contract (panda_lcm.py)
            # the controller's and the simulated robot's sides of it
            # (panda_lcm_controller.py, panda_lcm_robot.py), built in-process
            "tests/test_hardware_controller.py",
            "tests/test_robot_sim.py",
        ],
    ),
    # the Panda's LCM systems (the contract, the controller's and the robot's
    # sides) against their own tests only: `systems`' sixteen files collect
    # coverage for ~15 minutes before the first mutant
    "lcm": (
        "scilc_drake/systems/panda_lcm*",
        [
            "tests/test_panda_lcm.py",
            "tests/test_hardware_controller.py",
            "tests/test_robot_sim.py",
            "tests/test_lockstep.py",
        ],
    ),
    # the analysis of a law (scilc analyze): its numbers and its report
    "analysis": (
        "scilc_drake/experiments/analysis.py",
        ["tests/test_analysis.py", "tests/test_analysis_drake.py"],
    ),
    # scilc hardware and scilc robot-sim: the controller, the robot simulator,
    # the trial protocol, in-process (a subprocess does not report to mutmut)
    "hardware": (
        "scilc_drake/hardware/*",
        [
            "tests/test_hardware_controller.py",
            "tests/test_trial_protocol.py",
            "tests/test_robot_sim.py",
            "tests/test_learning_controller.py",
            "tests/test_lockstep.py",  # both in one process, on a tiny task
        ],
    ),
    # scilc learn: its commands (identify, the trial loop) and its settings
    "learn": (
        "scilc_drake/app/learn*",
        ["tests/test_learn.py", "tests/test_learn_model.py"],
    ),
}

# tests left out of every mutation run: each takes over ~10 s alone, and a
# mutant runs every test that calls the function it changed (a survivor runs
# them all), so these would cost hours. The score is then a lower bound: the
# suite kills at least what the run reports.
SLOW_TESTS = [
    "tests/test_pace_basis.py::test_with_the_online_phase_the_basis_plays_at_the_estimate_and_learns",
    "tests/test_pace_basis.py::test_a_first_order_plant_learns_both_paces_with_rate_and_not_without",
    "tests/test_pace_basis.py::test_a_second_order_plant_converges_with_rate2_and_not_with_none",
    "tests/test_learn_model.py::test_the_last_ten_trials_are_kept_and_a_short_one_is_nan_past_its_end",
    "tests/test_learn_model.py::test_identify_then_norm_optimal_learns_the_robot_in_one_trial",
    # the lifted analysis on 300 samples (test_analysis.py's short-grid tests
    # pin the same functions in milliseconds)
    "tests/test_analysis.py::test_a_gradient_law_monotone_at_full_length_is_not_once_trials_are_cut",
    "tests/test_analysis.py::test_the_law_summary_for_both_alignments",
    # four scilc learn processes racing for a folder's lock (~15 s; a
    # subprocess reports no coverage to mutmut)
    "tests/test_learn.py::test_a_second_writer_is_refused_while_an_add_commits",
]

# the package's links to the top-level folders (urdf/, scenarios/, studies/):
# mutmut copies files, not links to folders, so the copy gets links to the
# originals; and the top-level folders themselves, which tests read by path
# (tests/test_robots.py runs scenarios/panda_circle.yaml, tests/test_learn.py
# examples/robot_loop.py: without it the learn package's stats failed)
LINKS = {
    "urdf": "urdf",
    "shipped_scenarios": "scenarios",
    "studies/shipped": "studies",
}
TOP_LEVEL = ("urdf", "scenarios", "studies", "examples")


def overrides(package: str, only: str | None) -> dict:
    pattern, tests = PACKAGES[package]
    return {
        "source_paths": ["scilc_drake"],
        "only_mutate": [only or pattern],
        "pytest_add_cli_args_test_selection": [t for t in tests if (ROOT / t).exists()],
        "mutants_dir": f"mutants/{package}",
        "pytest_add_cli_args": [
            *PYPROJECT["pytest_add_cli_args"],
            *(f"--deselect={test}" for test in SLOW_TESTS),
        ],
    }


def link_top_level_folders(mutants_dir: Path) -> None:
    package = mutants_dir / "scilc_drake"
    package.mkdir(parents=True, exist_ok=True)
    for name, target in LINKS.items():
        link = package / name
        if not link.is_symlink():
            link.parent.mkdir(parents=True, exist_ok=True)
            link.symlink_to(os.path.relpath(ROOT / target, link.parent))
    for name in TOP_LEVEL:
        link = mutants_dir / name
        if not link.exists() and not link.is_symlink():
            link.symlink_to(ROOT / name)


ONLY_FILE = "scilc-only.txt"  # the --only glob of the package's last run


def forget_another_glob(mutants_dir: Path, pattern: str) -> None:
    """Before a run whose --only differs from the last run's in this package:
    mutmut keeps the files it copied without mutating them (they are newer
    than their sources, so it would not mutate them now) and its coverage of
    the last run (which saw none of them), and then finds no test for any
    mutant. Removes those plain copies of the files ``pattern`` now mutates
    (a mutated copy has a .meta file and keeps its results) and the coverage."""
    record = mutants_dir / ONLY_FILE
    last = record.read_text() if record.is_file() else None
    if last is not None and last != pattern:
        for source in ROOT.glob("scilc_drake/**/*.py"):
            relative = source.relative_to(ROOT)
            copy = mutants_dir / relative
            if fnmatch.fnmatch(str(relative), pattern) and copy.is_file():
                if not copy.with_name(copy.name + ".meta").exists():
                    copy.unlink()
        (mutants_dir / "mutmut-stats.json").unlink(missing_ok=True)
    record.write_text(pattern)


def configure_mutmut(values: dict) -> None:
    """mutmut's configuration with ``values`` in place of pyproject.toml's."""
    import mutmut.configuration as configuration

    read_pyproject = configuration._config_reader

    def reader():
        read = read_pyproject()
        return lambda key, default: values.get(key, read(key, default))

    configuration._config_reader = reader
    configuration.reset_config()


def score(mutants_dir: Path, pattern: str) -> tuple[int, int]:
    """Prints killed / total per mutated file and in all; returns the totals."""
    from mutmut.stats import status_by_exit_code

    rows = []
    for meta in sorted(mutants_dir.glob("scilc_drake/**/*.py.meta")):
        source = meta.relative_to(mutants_dir).with_suffix("")
        if not fnmatch.fnmatch(str(source), pattern):
            continue
        codes = json.loads(meta.read_text())["exit_code_by_key"].values()
        statuses = [status_by_exit_code[c] for c in codes]
        rows.append((str(source), statuses))
    columns = ("killed", "timeout", "survived")
    print(
        f"\n{'file':40}"
        + "".join(f"{c:>9}" for c in columns)
        + "    total    score  other"
    )
    killed_all = total_all = 0
    counts_all = dict.fromkeys(columns, 0)
    for source, statuses in rows:
        if not statuses:
            continue
        counts = {c: statuses.count(c) for c in columns}
        killed = counts["killed"] + counts["timeout"]
        total = len(statuses)
        other = sorted(set(statuses) - set(columns))
        text = ", ".join(f"{statuses.count(s)} {s}" for s in other)
        print(
            f"{source:40}"
            + "".join(f"{counts[c]:9d}" for c in columns)
            + f"{total:9d} {killed / total:8.1%}  {text}"
        )
        killed_all += killed
        total_all += total
        for c in columns:
            counts_all[c] += counts[c]
    print(
        f"{'total':40}"
        + "".join(f"{counts_all[c]:9d}" for c in columns)
        + f"{total_all:9d} {killed_all / max(total_all, 1):8.1%}"
    )
    print("score = (killed + timeout) / total: a mutant that hangs the tests is caught")
    return killed_all, total_all


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--package", default="core", choices=sorted(PACKAGES))
    parser.add_argument(
        "--only", help="mutate only the files matching this glob (inside the package)"
    )
    parser.add_argument("command", nargs=argparse.REMAINDER, help="mutmut's command")
    args = parser.parse_args(argv)
    values = overrides(args.package, args.only)
    pattern = values["only_mutate"][0]
    if not pattern.startswith(PACKAGES[args.package][0].rstrip("*")):
        parser.error(f"--only must be inside {PACKAGES[args.package][0]}")
    os.chdir(ROOT)
    mutants_dir = ROOT / values["mutants_dir"]
    link_top_level_folders(mutants_dir)
    configure_mutmut(values)
    from mutmut.__main__ import cli

    command = args.command or ["run"]
    if command == ["score"]:  # the last run's score, without running
        score(mutants_dir, pattern)
        return 0
    if command[0] == "run":
        forget_another_glob(mutants_dir, pattern)
    try:
        cli(command, standalone_mode=False)
    except SystemExit as stop:
        if stop.code:
            return int(stop.code) if isinstance(stop.code, int) else 1
    if command[0] == "run":
        score(mutants_dir, pattern)
    return 0


if __name__ == "__main__":
    sys.exit(main())
