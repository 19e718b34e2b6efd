"""The Simulation I diagram as "the robot", driven only through `scilc learn`.

Each trial: `scilc learn play DIR --period-s T --out signal.csv` writes the
input to play; the robot (the scalar plant of eq. 15 in a Drake diagram, its
input a cubic spline through signal.csv) runs for T and logs its tracking
error e = y_d - y at its integrator's steps into trial.csv; `scilc learn add
DIR trial.csv` learns from it. Nothing but files passes between the two.
At the end the folder's summary is compared with the in-process
`scilc sim1` run of the same periods: equal numbers mean the file path loses
nothing.

    python examples/robot_loop.py [--iterations 10] [--folder DIR]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import ApplySimulatorConfig
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import Adder, Gain
from scipy.interpolate import CubicSpline

from scilc_drake.core.ilc import Variation
from scilc_drake.experiments.builders import add_loggers, make_simulator
from scilc_drake.experiments.experiment import read_log, trial_configuration
from scilc_drake.experiments.scenarios import Sim1Settings
from scilc_drake.experiments.sim1 import run_sim1, sim1_desired_output
from scilc_drake.systems.paced_signal import PacedSignal
from scilc_drake.systems.scalar_plant import ScalarNonlinearPlant

SCILC = [sys.executable, "-m", "scilc_drake.app.cli", "learn"]


class PlayedSignal(LeafSystem):
    """The robot's input: a not-a-knot cubic spline through the rows of a CSV."""

    def __init__(self):
        super().__init__()
        self.spline = None  # set per trial, between simulations
        self.DeclareVectorOutputPort("signal", 1, self._calc)

    def load(self, path: Path) -> None:
        table = np.loadtxt(path, delimiter=",", skiprows=1)
        self.spline = CubicSpline(table[:, 0], table[:, 1], bc_type="not-a-knot")

    def _calc(self, context, output: BasicVector) -> None:
        output.SetAtIndex(0, float(self.spline(context.get_time())))


class Robot:
    """The scalar plant, its played input, y_d at the trial's pace, e = y_d - y."""

    def __init__(self, settings: Sim1Settings):
        self.settings = settings
        builder = DiagramBuilder()
        self.plant = builder.AddSystem(
            ScalarNonlinearPlant(
                settings.plant.sin_coefficient,
                settings.plant.cos_coefficient,
                settings.plant.input_gain,
                settings.plant.output_gain,
                settings.plant.initial_state,
            )
        )
        self.played = builder.AddSystem(PlayedSignal())
        self.desired = builder.AddSystem(
            PacedSignal(
                sim1_desired_output,
                1,
                settings.periods.desired_period_s,
                Variation.parse(settings.periods.variation),
            )
        )
        negate, error = builder.AddSystem(Gain(-1.0, 1)), builder.AddSystem(Adder(2, 1))
        builder.Connect(self.played.get_output_port(), self.plant.GetInputPort("input"))
        builder.Connect(self.plant.GetOutputPort("output"), negate.get_input_port())
        builder.Connect(self.desired.GetOutputPort("desired"), error.get_input_port(0))
        builder.Connect(negate.get_output_port(), error.get_input_port(1))
        self.loggers = add_loggers(
            settings, builder, {"error": error.get_output_port()}
        )
        self.diagram = builder.Build()
        self.simulator = make_simulator(settings, self.diagram)
        self.config = trial_configuration(self.simulator)

    def run_trial(self, signal_csv: Path, period_s: float, log_csv: Path) -> None:
        self.played.load(signal_csv)
        context = self.simulator.get_mutable_context()
        context.SetTime(0.0)
        self.desired.GetInputPort("trial_period").FixValue(
            self.desired.GetMyMutableContextFromRoot(context), [period_s]
        )
        self.plant.GetMyMutableContextFromRoot(context).SetContinuousState(
            [self.settings.plant.initial_state]
        )
        logger = self.loggers["error"]
        logger.FindMutableLog(context).Clear()
        self.simulator.get_mutable_integrator().Reset()
        ApplySimulatorConfig(self.config, self.simulator)
        self.simulator.Initialize()
        self.simulator.AdvanceTo(period_s)
        self.diagram.ForcedPublish(context)
        times, values = read_log(logger, context)
        rows = ["time_s,u"] + [
            f"{t!r},{e!r}"
            for t, e in zip(times.tolist(), values[:, 0].tolist(), strict=True)
        ]
        log_csv.write_text("\n".join(rows) + "\n")


def learn(*args) -> str:
    result = subprocess.run([*SCILC, *map(str, args)], capture_output=True, text=True)
    if result.returncode != 0:
        raise SystemExit(result.stderr.strip())
    return result.stdout


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=10)
    parser.add_argument("--folder", type=Path, default=None)
    args = parser.parse_args()
    settings = Sim1Settings(iterations=args.iterations)
    periods = settings.trial_periods()
    folder = args.folder or Path(tempfile.mkdtemp()) / "learning"
    rates = ",".join(repr(b) for b in settings.ilc.learning_rates)
    learn("init", folder, "--desired-period-s", settings.periods.desired_period_s,
          "--learning-rates", rates, "--cb", settings.system_CB(), "--force")  # fmt: skip
    robot = Robot(settings)
    started = time.perf_counter()
    add_seconds = []
    for period_s in periods:
        signal_csv, log_csv = folder.parent / "signal.csv", folder.parent / "trial.csv"
        learn(
            "play", folder, "--period-s", repr(float(period_s)),
            "--out", signal_csv, "--force",  # the next trial's signal replaces the last
        )  # fmt: skip
        robot.run_trial(signal_csv, float(period_s), log_csv)
        before = time.perf_counter()
        learn("add", folder, log_csv)
        add_seconds.append(time.perf_counter() - before)
    loop_s = time.perf_counter() - started
    through_files = json.loads((folder / "summary.json").read_text())["iterations"]
    in_process, _ = run_sim1(settings)
    worst = 0.0
    print("| iteration | period (s) | max_error, files | max_error, scilc sim1 |")
    print("|---|---|---|---|")
    for a, b in zip(through_files, in_process["iterations"], strict=True):
        for key in ("max_error", "rms_error"):
            worst = max(worst, abs(a[key] - b[key]) / abs(b[key]))
        print(f"| {a['iteration']} | {a['period']:.4f} | {a['max_error']:.10g} "
              f"| {b['max_error']:.10g} |")  # fmt: skip
    print(f"\nlargest relative difference (max_error, rms_error): {worst:.3g}")
    print(f"scilc learn add: {np.median(add_seconds):.3f} s median (a process each); "
          f"whole loop {loop_s:.1f} s")  # fmt: skip
    if worst > 1e-9:
        raise SystemExit("the file path changed the numbers")


if __name__ == "__main__":
    main()
