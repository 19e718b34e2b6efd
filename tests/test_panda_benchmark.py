"""The Panda benchmark runs, and the diagram agrees with Pinocchio's dynamics.

No timing is asserted (speed is the benchmark's to measure): the diagram's
Panda trial and an independent model of the same closed loop (Pinocchio's
kinematics and dynamics, SciPy's integrator) must give the same motion.
"""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent

if not os.environ.get("SCILC_REQUIRE_ROBOTS"):  # CI: make test installs 'bench'
    pytest.importorskip("pinocchio")
    pytest.importorskip("cmeel")


def test_panda_benchmark_runs_and_agrees_with_pinocchio():
    result = subprocess.run(
        [
            sys.executable,
            str(REPO / "benchmarks" / "panda_benchmark.py"),
            "--repeats",
            "1",
        ],
        capture_output=True,
        text=True,
        check=True,
    )
    out = result.stdout
    difference = float(re.search(r"Drake vs Pinocchio: ([0-9.e+-]+) m", out).group(1))
    assert difference < 5e-5, out
    drake_error = float(
        re.search(
            r"\| Drake diagram, one trial \|[^\n]*\| ([0-9.e+-]+) \|\n", out
        ).group(1)
    )
    assert drake_error < 5e-5, out
