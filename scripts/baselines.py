"""Record the paper scenarios' and the variants' numbers, and compare two records.

A structural change must keep the numbers (the refactor rule): record before,
record after, compare.

    python scripts/baselines.py record /tmp/bl/before        # ~4 min on 2 cores
    python scripts/baselines.py record /tmp/bl/after --only sim1_
    python scripts/baselines.py compare /tmp/bl/before /tmp/bl/after [--rtol 1e-9]

Each run is a ``scilc`` command line into ``DIR/NAME`` (its own run folder);
the scenarios that need more than options are written in the layout that
scilc 0.4 loaded (untagged short forms: ``law: d-type``, ``model_law:``,
``period_knowledge: {kind: ...}``, ``disturbances.force_sensor.enabled``), so
recording also checks that those files still load. ``compare`` reads every
run's ``summary.json`` (every number, by its path) and ``trajectories.npz``
(every array) and prints one line per run: ``equal``, ``within rtol`` with the
largest relative difference, or what differs. Exit status 1 when a run
differs beyond ``--rtol`` (default 0: bit-identical).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

SCILC = str(Path(sys.executable).with_name("scilc"))

# scenarios in the layout of scilc 0.4 (they must keep loading)
SCENARIOS = {
    "sim1_warp_phase.yaml": """
iterations: 12
ilc: {method: phase}
periods: {variation: warp, warp_size: 0.2, std_s: 0.5}
""",
    "sim1_pace_rate.yaml": """
iterations: 12
ilc: {method: stretch, pace_basis: rate, pace_ridge: 0.001}
periods: {std_s: 1.0}
""",
    "sim1_norm_optimal.yaml": """
iterations: 8
ilc: {law: norm-optimal, memory_m: 0, learning_rates: [1.0]}
model_law: {input_change_weight: 0.05}
""",
    "sim1_gradient.yaml": """
iterations: 8
ilc: {law: gradient, memory_m: 0, learning_rates: [1.0]}
model_law: {gradient_step: 0.8, model_gain_factor: 1.2}
""",
    "sim1_inverse.yaml": """
iterations: 8
ilc: {law: inverse, memory_m: 0, learning_rates: [1.0]}
model_law: {inverse_filter_cutoff_hz: 1.5}
""",
    "sim1_listed_predicted.yaml": """
iterations: 6
periods: {listed_s: [10.0, 9.5, 10.4, 9.8, 10.9, 9.1]}
period_knowledge: {kind: predicted, predictor: mean}
""",
    "sim2_online.yaml": """
iterations: 4
ilc: {method: phase}
periods: {variation: warp, warp_size: 0.15}
period_knowledge:
  kind: online
  predictor: last
  online: {alpha: 0.25}
""",
    "sim2_oracle_phase.yaml": """
iterations: 4
periods: {variation: warp, warp_size: 0.15, warp_harmonics: 2}
period_knowledge: {kind: oracle-phase}
""",
    "sim2_sensor.yaml": """
iterations: 3
ilc: {q_filter_cutoff_hz: 2.0}
disturbances:
  force_sensor:
    enabled: true
    noise_std_n: [0.002, 0.002]
    bias_n: [0.001, 0.0]
    rate_hz: 200.0
    lowpass_hz: 30.0
""",
    "sim2_norm_optimal.yaml": """
iterations: 6
ilc: {law: norm-optimal, memory_m: 0, learning_rates: [1.0]}
model_law: {input_change_weight: 0.02}
""",
}

# name -> the scilc arguments (before --out); {dir} is the scenarios' folder
RUNS = {
    "sim1_stretch_speed": ["sim1", "--iterations", "60"],
    "sim1_zerofill_speed": ["sim1", "--iterations", "60", "--method", "zero-fill"],
    "sim1_stretch_truncation": ["sim1", "--iterations", "60", "--variation", "truncation"],
    "sim1_zerofill_truncation": [
        "sim1", "--iterations", "60", "--method", "zero-fill", "--variation", "truncation",
    ],
    "sim1_warp_phase": ["sim1", "--scenario", "{dir}/sim1_warp_phase.yaml"],
    "sim1_pace_rate": ["sim1", "--scenario", "{dir}/sim1_pace_rate.yaml"],
    "sim1_norm_optimal": ["sim1", "--scenario", "{dir}/sim1_norm_optimal.yaml"],
    "sim1_gradient": ["sim1", "--scenario", "{dir}/sim1_gradient.yaml"],
    "sim1_inverse": ["sim1", "--scenario", "{dir}/sim1_inverse.yaml"],
    "sim1_listed_predicted": ["sim1", "--scenario", "{dir}/sim1_listed_predicted.yaml"],
    "sim2_ii_stretch": ["sim2", "--iterations", "30"],
    "sim2_eq27_stretch": ["sim2", "--iterations", "30", "--law", "eq27"],
    "sim2_ii_zerofill": ["sim2", "--iterations", "30", "--method", "zero-fill"],
    "sim2_norm_optimal": ["sim2", "--scenario", "{dir}/sim2_norm_optimal.yaml"],
    "sim2_online": ["sim2", "--scenario", "{dir}/sim2_online.yaml"],
    "sim2_oracle_phase": ["sim2", "--scenario", "{dir}/sim2_oracle_phase.yaml"],
    "sim2_sensor": ["sim2", "--scenario", "{dir}/sim2_sensor.yaml"],
    "panda_circle": ["sim2", "--scenario", "panda_circle", "--iterations", "5"],
    "panda_realistic": ["sim2", "--scenario", "panda_realistic", "--iterations", "2"],
}  # fmt: skip


def record(folder: Path, only: str | None) -> int:
    folder.mkdir(parents=True, exist_ok=True)
    scenarios = folder / "scenarios"
    scenarios.mkdir(exist_ok=True)
    for name, text in SCENARIOS.items():
        (scenarios / name).write_text(text.lstrip())
    env = {**os.environ, "MPLBACKEND": "Agg", "DRAKE_ALLOW_NETWORK": "package_map"}
    failed = 0
    for name, arguments in RUNS.items():
        if only and not name.startswith(only):
            continue
        command = [SCILC, *(a.format(dir=scenarios) for a in arguments)]
        command += ["--out", str(folder / name), "--force", "--quiet"]
        done = subprocess.run(command, env=env, capture_output=True, text=True)
        status = "ok" if done.returncode == 0 else f"exit {done.returncode}"
        print(f"{name}: {status} {done.stderr.strip()[-300:]}", flush=True)
        failed += done.returncode != 0
    return 1 if failed else 0


def _numbers(value, path=""):
    """(path, number) for every number in a JSON value; strings by equality."""
    if isinstance(value, dict):
        for key, item in value.items():
            yield from _numbers(item, f"{path}.{key}")
    elif isinstance(value, list):
        for index, item in enumerate(value):
            yield from _numbers(item, f"{path}[{index}]")
    else:
        yield path, value


def _relative(a: np.ndarray, b: np.ndarray) -> float:
    scale = np.maximum(np.abs(a), np.abs(b))
    difference = np.abs(a - b)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.where(scale > 0, difference / scale, 0.0)
    return float(np.nanmax(ratio)) if ratio.size else 0.0


def compare_run(before: Path, after: Path, rtol: float) -> tuple[bool, str]:
    if not (after / "summary.json").is_file():
        return False, "no summary.json after"
    left = dict(_numbers(json.loads((before / "summary.json").read_text())))
    right = dict(_numbers(json.loads((after / "summary.json").read_text())))
    if set(left) != set(right):
        return False, f"summary fields differ: {sorted(set(left) ^ set(right))[:6]}"
    worst = 0.0
    for key, value in left.items():
        other = right[key]
        if isinstance(value, (int, float)) and isinstance(other, (int, float)):
            worst = max(
                worst, _relative(np.array(value, float), np.array(other, float))
            )
        elif value != other:
            return False, f"{key}: {value!r} -> {other!r}"
    with (
        np.load(before / "trajectories.npz") as a,
        np.load(after / "trajectories.npz") as b,
    ):
        if set(a.files) != set(b.files):
            return (
                False,
                f"trajectory arrays differ: {sorted(set(a.files) ^ set(b.files))}",
            )
        for key in a.files:
            x, y = a[key], b[key]
            if x.shape != y.shape:
                return False, f"trajectories {key}: shape {x.shape} -> {y.shape}"
            if x.dtype.kind in "fc":
                worst = max(worst, _relative(x, y))
            elif not np.array_equal(x, y):
                return False, f"trajectories {key} differ"
    if worst == 0.0:
        return True, "equal"
    if worst <= rtol:
        return True, f"within rtol (largest relative difference {worst:.3g})"
    return False, f"largest relative difference {worst:.3g} > rtol {rtol:g}"


def compare(before: Path, after: Path, rtol: float) -> int:
    bad = 0
    for name in RUNS:
        if not (before / name / "summary.json").is_file():
            continue
        ok, what = compare_run(before / name, after / name, rtol)
        print(f"{name}: {what}")
        bad += not ok
    return 1 if bad else 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    verbs = parser.add_subparsers(dest="verb", required=True)
    rec = verbs.add_parser("record")
    rec.add_argument("folder", type=Path)
    rec.add_argument("--only", help="the runs whose name starts with this")
    cmp = verbs.add_parser("compare")
    cmp.add_argument("before", type=Path)
    cmp.add_argument("after", type=Path)
    cmp.add_argument("--rtol", type=float, default=0.0)
    args = parser.parse_args()
    if args.verb == "record":
        return record(args.folder, args.only)
    return compare(args.before, args.after, args.rtol)


if __name__ == "__main__":
    sys.exit(main())
