"""The LCM loop's timing: scilc hardware against scilc robot-sim as two
processes over UDP multicast, against scilc sim2 of the same scenario.

    python benchmarks/lcm_loop.py [--scenario panda_circle] [--iterations 3]
                                  [--out results/benchmarks/lcm_loop]

Prints, per trial, what the controller measured (the statuses it handled per
second, its real-time rate, the command period's mean, spread and largest
gap, the ticks a torque limit changed), what the robot counted (expired
commands, its own real-time rate) and the agreement with sim2 (max_force and
max_error, relative). Writes ``lcm_loop.json`` into --out.

The wall-clock figures are checked here, not in the tests (a busy machine
slows both processes): ``--check`` exits 1 when a trial missed real time as
tests/test_lcm_robot.py once required, i.e. a real-time rate of 0.6 or less
(controller or robot), fewer than 900 statuses per wall second at the
robot's pace, or a mean command period more than 0.05 ms from one tick; each
miss is one line.

As root with ``unshare`` it runs both processes in a private network namespace
with a multicast route on lo (nothing leaves the machine, nothing else on the
bus); otherwise on the machine's own network (its multicast route needed).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

URL = "udpm://239.255.76.131:7741?ttl=0"


def _namespace() -> bool:
    return os.geteuid() == 0 and shutil.which("unshare") is not None


def run_pair(scenario: str, iterations: int, folder: Path) -> tuple[dict, dict]:
    scilc = f"{sys.executable} -m scilc_drake.app.cli"
    script = (
        f"{scilc} robot-sim --scenario {scenario} --lcm-url '{URL}' "
        f"--iterations {iterations} --report {folder}/robot.json --quiet &\n"
        f"{scilc} hardware --scenario {scenario} --lcm-url '{URL}' "
        f"--iterations {iterations} --out {folder}/run --quiet\n"
        "wait\n"
    )
    if _namespace():
        script = "ip link set lo up\nip route add 224.0.0.0/4 dev lo\n" + script
        command = ["unshare", "-n", "bash", "-c", script]
    else:
        command = ["bash", "-c", script]
    env = dict(os.environ, MPLBACKEND="Agg", DRAKE_ALLOW_NETWORK="package_map:lcm")
    subprocess.run(command, check=True, env=env)
    summary = json.loads((folder / "run" / "summary.json").read_text())
    report = json.loads((folder / "robot.json").read_text())
    return summary, report


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="panda_circle")
    parser.add_argument("--iterations", type=int, default=3)
    parser.add_argument(
        "--memq", action="store_true",
        help="one process over memq:// (scilc hardware --with-robot-sim) instead",
    )  # fmt: skip
    parser.add_argument("--out", type=Path, default=Path("results/benchmarks/lcm_loop"))
    parser.add_argument(
        "--check", action="store_true",
        help="exit 1 when a trial missed real time (see the module docstring)",
    )  # fmt: skip
    args = parser.parse_args()
    from scilc_drake.experiments.scenario_files import load_scenario
    from scilc_drake.experiments.sim2 import run_sim2

    scenario = load_scenario("sim2", args.scenario)
    scenario.iterations = args.iterations
    truth = run_sim2(scenario)[0]["iterations"]
    if args.memq:  # both sides in one process, tick by tick (no timing)
        from scilc_drake.hardware.lockstep import run_lockstep

        hardware, robot = run_lockstep(scenario, args.iterations)
        summary, report = hardware.checkpoint.summary, robot.report()
    else:
        with tempfile.TemporaryDirectory() as folder:
            summary, report = run_pair(args.scenario, args.iterations, Path(folder))
    rows = []
    header = (
        "trial  T_i s  status/s  rt ctrl  rt robot  cmd ms mean/std/max  "
        "expired  limited  d max_force  d max_error"
    )
    print(header)
    for record, robot, expected in zip(
        summary["iterations"], report["trials"], truth, strict=True
    ):
        row = {
            "iteration": record["iteration"],
            "period": robot["period"],
            "measured_period": record["period"],
            "status_rate_hz": record["status_rate_hz"],
            "controller_realtime_rate": record["realtime_rate"],
            "robot_realtime_rate": robot["realtime_rate"],
            "command_period_ms": [
                record[f"command_period_ms_{name}"] for name in ("mean", "std", "max")
            ],
            "expired_share": robot["expired_share"],
            "torque_limited_ticks": record["torque_limited_ticks"],
            "max_force_vs_sim2": robot["max_force"] / expected["max_force"] - 1,
            "max_error_vs_sim2": robot["max_error"] / expected["max_error"] - 1,
            "estimated_force_vs_true": record["max_force"] / robot["max_force"] - 1,
        }
        rows.append(row)
        if args.memq:  # the rounds are the time: no wall-clock figures
            print(f"{row['iteration']:5d}  {row['period']:5.2f}  "
                  f"{100 * row['max_force_vs_sim2']:+9.2f}%  "
                  f"{100 * row['max_error_vs_sim2']:+9.2f}%")  # fmt: skip
            continue
        mean, std, largest = row["command_period_ms"]
        print(
            f"{row['iteration']:5d}  {row['period']:5.2f}  {row['status_rate_hz']:8.0f}"
            f"  {row['controller_realtime_rate']:7.3f}  {row['robot_realtime_rate']:8.3f}"
            f"  {mean:6.3f}/{std:5.3f}/{largest:6.2f}  {100 * row['expired_share']:6.3f}%"
            f"  {row['torque_limited_ticks']:7d}  {100 * row['max_force_vs_sim2']:+9.2f}%"
            f"  {100 * row['max_error_vs_sim2']:+9.2f}%"
        )
    args.out.mkdir(parents=True, exist_ok=True)
    result = {
        "scenario": args.scenario,
        "namespace": _namespace(),
        "trials": rows,
        "commands": report["commands"],
    }
    name = "lcm_loop_memq.json" if args.memq else "lcm_loop.json"
    result["memq"] = args.memq
    (args.out / name).write_text(json.dumps(result, indent=2))
    print(f"-> {args.out / name}")
    if args.check and not args.memq:
        tick_ms = 1e3 / scenario.lcm.rate_hz
        misses = [miss for row in rows for miss in realtime_misses(row, tick_ms)]
        for miss in misses:
            print(f"missed real time: {miss}")
        return 1 if misses else 0
    return 0


# what a trial of two processes in real time keeps (the figures
# tests/test_lcm_robot.py asserted before no test asserted a wall-clock rate)
MIN_REALTIME_RATE = 0.6
MIN_STATUS_SHARE = 0.9  # statuses per wall second / (rate_hz x the robot's pace)
COMMAND_PERIOD_TOLERANCE_MS = 0.05


def realtime_misses(row: dict, tick_ms: float) -> list[str]:
    """The wall-clock figures of one trial's row that missed real time."""
    misses = []
    trial = row["iteration"]
    robot_pace = row["robot_realtime_rate"]
    for side, rate in (("controller", row["controller_realtime_rate"]),
                       ("robot", robot_pace)):  # fmt: skip
        if not rate > MIN_REALTIME_RATE:
            misses.append(f"trial {trial}: {side} real-time rate {rate:.3f}")
    wanted_hz = MIN_STATUS_SHARE * (1e3 / tick_ms) * min(1.0, robot_pace)
    if not row["status_rate_hz"] >= wanted_hz:
        misses.append(
            f"trial {trial}: {row['status_rate_hz']:.0f} statuses/s, fewer than "
            f"{wanted_hz:.0f} at the robot's pace"
        )
    mean_ms = row["command_period_ms"][0]
    if not abs(mean_ms - tick_ms) <= COMMAND_PERIOD_TOLERANCE_MS:
        misses.append(f"trial {trial}: mean command period {mean_ms:.3f} ms")
    return misses


if __name__ == "__main__":
    sys.exit(main())
