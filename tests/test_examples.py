"""Every example runs (a smaller run of it): they import the package's API, so
a change there that forgets them fails here, not in a user's hands."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

# example -> (arguments for a small run, a line its output must hold)
RUNS = {
    "core_on_logged_data.py": ([], "trial 25: T = "),
    "own_system.py": (["--iterations", "2"], "| stretch |"),
    "second_order_pace.py": (["--iterations", "2", "--seeds", "1"], "| rate2 | 0 |"),
    "sim1_seed_table.py": (
        ["--iterations", "2", "--seeds", "0"],
        "| zero-fill | speed | 0 |",
    ),
    "sim2_law_table.py": (
        ["--iterations", "1", "--out", "table.md"],
        "| eq27 | stretch |",
    ),
    "robot_loop.py": (["--iterations", "2"], "largest relative difference"),
    "online_noise_remedies.py": (
        ["--iterations", "2", "--remedy", "low-pass 10 Hz + Q-filter 2 Hz"]
        + ["--out", "table.md"],
        "| low-pass 10 Hz + Q-filter 2 Hz |",
    ),
}


def test_every_example_is_run_here():
    assert sorted(RUNS) == sorted(p.name for p in EXAMPLES.glob("*.py"))


@pytest.mark.parametrize("name", sorted(RUNS))
def test_the_example_runs(name, tmp_path):
    arguments, expected = RUNS[name]
    done = subprocess.run(
        [sys.executable, str(EXAMPLES / name), *arguments],
        capture_output=True, text=True, timeout=600, cwd=tmp_path,
        env={**os.environ, "MPLBACKEND": "Agg"},
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]
    assert expected in done.stdout, done.stdout[-2000:]
    if "--out" in arguments:  # the table the docs include, with its command
        written = (tmp_path / "table.md").read_text().splitlines()
        assert written[0].startswith(f"Printed by `python {EXAMPLES / name} ")
        table = [line for line in done.stdout.splitlines() if line.startswith("|")]
        assert written[2:] == table
