"""The benchmark script runs, and its two models agree (no timing is asserted)."""

import re
import subprocess
import sys
from pathlib import Path

BENCHMARK = Path(__file__).resolve().parent.parent / "benchmarks" / "benchmark.py"


def test_benchmark_runs_and_the_diagram_agrees_with_the_closed_form_arm():
    result = subprocess.run(
        [sys.executable, str(BENCHMARK), "--repeats", "1"],
        capture_output=True,
        text=True,
        timeout=600,
        check=True,
    )
    out = result.stdout
    # The diagram (URDF in a MultibodyPlant) and scipy_arm.py (the arm's
    # closed-form M, C, g written by hand) integrate the same closed loop: their
    # end-effector paths agree to the integrators' errors.
    difference = float(re.search(r"difference Drake vs SciPy: (\S+) m", out)[1])
    assert difference < 5e-5, out
    rows = re.findall(r"^\| (Drake diagram|SciPy RK45)[^|]*\|(.*)\|$", out, re.M)
    assert [name for name, _ in rows] == ["Drake diagram", "SciPy RK45"], out
    for _, cells in rows:
        error = float(cells.split("|")[-1])
        assert error < 5e-5, out  # against the DOP853 rtol-1e-12 reference
    assert re.search(r"wall-time ratio at matched accuracy: \d+\.\d\d", out), out
    assert re.search(r"\| Simulation II \| \d+\.\d{3} \|", out), out
