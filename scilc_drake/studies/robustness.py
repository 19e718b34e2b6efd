"""``scilc robustness``: what breaks the methods when the human is a real partner.

Simulation I, Simulation II (the paper's arm) and the Panda, each with the
methods stretch, zero-fill and phase, against disturbances: none; a pace that
changes within the trial (warp 0.3 and 0.6); a robot that does not know T_i
(predicted from the last trial, or the phase estimated online); a warp with
the online phase; a noisy force sensor (two levels; Simulation II only:
Simulation I has no force); and all together (with a predicted period, and
with the online phase). Every run in a folder
of its own (its summary and figure); `robustness.md` with the table, the
figures and text written from the numbers.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from functools import partial
from pathlib import Path

from scilc_drake.core.results import StudyFolder, write_json, write_npz, write_text

CONVERGED = 0.05


def _warp(size):
    def apply(settings):
        settings.variation, settings.warp_size = "warp", size

    return apply


def _predicted(settings):
    settings.period_knowledge, settings.period_predictor = "predicted", "last"


def _online(settings):
    settings.period_knowledge, settings.period_predictor = "online", "last"


def _warp_online(settings):
    _warp(0.3)(settings)
    _online(settings)


def _noise(level):
    def apply(settings):
        if not hasattr(settings, "force_sensor"):
            raise NotImplementedError("no force in Simulation I")
        n = settings.task.dimension
        # relative to the scenario's force: 4 % and 20 % of iteration 1's peak
        scale = {"low": 0.04, "high": 0.2}[level] * _first_peak_force(settings)
        settings.force_sensor.enabled = True
        settings.force_sensor.noise_std_n = [scale] * n
        settings.force_sensor.bias_n = [0.5 * scale] + [0.0] * (n - 1)
        settings.force_sensor.rate_hz = 200.0

    return apply


def _first_peak_force(settings) -> float:
    """Iteration 1's peak force of the undisturbed scenario (N), by scenario."""
    return {"paper": 0.0239, "panda": 20.0}[
        "panda" if settings.robot_spec().model else "paper"
    ]


def _all(settings):
    _warp(0.3)(settings)
    _predicted(settings)
    if hasattr(settings, "force_sensor"):
        _noise("low")(settings)


def _all_online(settings):
    _warp(0.3)(settings)
    _online(settings)
    if hasattr(settings, "force_sensor"):
        _noise("low")(settings)


DISTURBANCES = {
    "none": lambda settings: None,
    "warp 0.3": _warp(0.3),
    "warp 0.6": _warp(0.6),
    "predicted T_i": _predicted,
    "online phase": _online,
    "warp 0.3 + online phase": _warp_online,
    "noise low": _noise("low"),
    "noise high": _noise("high"),
    "all (warp 0.3, predicted, noise low)": _all,
    "all online (warp 0.3, online phase, noise low)": _all_online,
}
METHODS = ("stretch", "zero-fill", "phase")
SIMULATIONS = {"sim1": ("sim1", None, 60), "sim2": ("sim2", None, 30),
               "panda": ("sim2", "panda_circle", 20)}  # fmt: skip


@dataclass(frozen=True)
class Cell:
    simulation: str
    method: str
    disturbance: str

    @property
    def name(self) -> str:
        safe = (
            self.disturbance.split(" (")[0]
            .replace(" + ", "_")
            .replace(" ", "_")
            .replace(".", "")
        )
        return f"{self.simulation}_{self.method}_{safe}"


def cells() -> list[Cell]:
    out = []
    for simulation in SIMULATIONS:
        for disturbance in DISTURBANCES:
            if simulation == "sim1" and disturbance.startswith("noise"):
                continue
            for method in METHODS:
                out.append(Cell(simulation, method, disturbance))
    return out


def run_cell(
    cell: Cell, out: str, simulations=None, disturbances=None
) -> tuple[str, dict]:
    """One cell's run (on a worker); ``simulations`` and ``disturbances`` are the
    study's tables as the caller sees them (the module's when None)."""
    from scilc_drake.experiments.scenarios import load_scenario

    kind, scenario, iterations = (simulations or SIMULATIONS)[cell.simulation]
    settings = load_scenario(kind, scenario)
    settings.iterations, settings.method = iterations, cell.method
    (disturbances or DISTURBANCES)[cell.disturbance](settings)
    started = time.perf_counter()
    try:
        if kind == "sim1":
            from scilc_drake.experiments.sim1 import run_sim1

            summary, trajectories = run_sim1(settings)
        else:
            from scilc_drake.experiments.sim2 import run_sim2

            summary, trajectories = run_sim2(settings)
        summary["status"] = "ok"
    except RuntimeError as error:  # diverged or stopped
        summary, trajectories = {"iterations": [], "status": str(error)}, {}
    summary["wall_s"] = time.perf_counter() - started
    folder = Path(out) / cell.name
    write_json(folder / "summary.json", summary)
    if trajectories:
        write_npz(folder / "trajectories.npz", trajectories)
    return cell.name, summary


def metrics(summary: dict) -> dict:
    """first <= 5 %, stays <= 5 % from, tail: the sweep's per-run metrics."""
    from scilc_drake.studies.sweep import cell_metrics

    m = cell_metrics([r["max_error"] for r in summary["iterations"]])
    return {
        "converged_at": m["iterations_to_5pct"],
        "stays_from": m["stays_below_5pct_from"],
        "tail": m["tail_ratio"],
        "status": summary["status"],
    }


def _fmt(value) -> str:
    if value is None:
        return "never"
    return f"{value:.3g}" if isinstance(value, float) else str(value)


def write_report(out: Path, results: dict[Cell, dict], elapsed_s: float) -> str:
    from scilc_drake.studies import plots

    table = {cell: metrics(summary) for cell, summary in results.items()}
    lines = [
        "# Robustness: what breaks the methods, and what does not",
        "",
        f"Made by `scilc robustness` in {elapsed_s:.0f} s ({os.cpu_count()} cores, "
        "two processes). Each row is one run; its folder beside this file holds "
        'its summary. "Converged" is max_error at 5 % of iteration 1\'s; '
        '"stays" the first iteration from which every later one stays there; '
        "the tail is the median of the last 10 iterations over iteration 1.",
        "",
        "| simulation | disturbance | method | first <= 5 % | stays <= 5 % from "
        "| tail / iteration 1 | status |",
        "|---|---|---|---|---|---|---|",
    ]
    for cell, m in table.items():
        lines.append(
            f"| {cell.simulation} | {cell.disturbance} | {cell.method} | "
            f"{_fmt(m['converged_at'])} | {_fmt(m['stays_from'])} | {_fmt(m['tail'])} "
            f"| {m['status'] if m['status'] == 'ok' else 'stopped'} |"
        )

    def stopped(simulation, disturbance):
        cell = Cell(simulation, "stretch", disturbance)
        status = results.get(cell, {}).get("status", "ok")
        return "" if status == "ok" else f"; the run stopped: {status[:160]}"

    def tail(simulation, method, disturbance):
        m = table.get(Cell(simulation, method, disturbance))
        return _fmt(m["tail"]) if m else "n/a"

    W, ON = "warp 0.3", "online phase"
    WO, P = "warp 0.3 + online phase", "predicted T_i"
    ALL = "all (warp 0.3, predicted, noise low)"
    ALLO = "all online (warp 0.3, online phase, noise low)"

    def tails(method, disturbance, simulations=("sim1", "sim2", "panda")):
        return ", ".join(
            f"{tail(sim, method, disturbance)} ({label})"
            for sim, label in zip(simulations, ("I", "II", "Panda"), strict=False)
        )

    def phase_error(simulation, disturbance, key="phase_error_s"):
        summary = results.get(Cell(simulation, "phase", disturbance), {})
        values = [r[key] for r in summary.get("iterations", [])[1:] if key in r]
        return f"{max(values):.3g} s" if values else "n/a"

    text = f"""
## What the numbers say

**No disturbance** reproduces the paper's claim: stretch converges (tails
{tails("stretch", "none")}), zero-fill under the speed variation does not
({tails("zero-fill", "none")}). The phase method gives stretch's numbers
({tails("phase", "none")}): under a uniform pace DTW's path is the diagonal
and every fitted warp coefficient is 0.

**A pace that changes within the trial breaks stretch and zero-fill, and the
phase method alone does not mend it.** Warp 0.3: stretch
{tails("stretch", W)}; zero-fill {tails("zero-fill", W)}; phase
{tails("phase", W)}; at 0.6 stretch {tails("stretch", "warp 0.6")}. Stretch
maps trial time to the phase by Td/T_i, uniformly, so a warped trial's
samples land at the wrong phase. The phase method puts them at the right one
(its fitted map is within {phase_error("sim2", W)} of the true phase in
Simulation II, {phase_error("panda", W)} on the Panda), but the next trial is
still *played* at a uniform pace, and its warp is not known before it runs.

**The phase method with the online phase copes with the warp in Simulation
II.** Warp 0.3 with the online phase: phase {tail("sim2", "phase", WO)} (II)
and {tail("panda", "phase", WO)} (Panda); stretch with the same online
playback {tail("sim2", "stretch", WO)} and {tail("panda", "stretch", WO)}:
it plays at the estimated phase but learns as if the pace were uniform, so
what it learns lands at the wrong phase. The online estimate stays within
{phase_error("sim2", WO, "online_phase_error_s")} (II) and
{phase_error("panda", WO, "online_phase_error_s")} (Panda) of the human's
phase. In Simulation I nothing copes (phase with the online phase
{tail("sim1", "phase", WO)}, stretch {tail("sim1", "stretch", WO)}, although
the phase is estimated within {phase_error("sim1", WO, "online_phase_error_s")}):
the plant (15) has its own dynamics in real time, and the input that makes y
follow y_d(s(t)) depends on ds/dt, so no single u(s) serves every pace. In
Simulation II the impedance model (13) makes e' depend on the path and not on
the pace, which is why one X_r(s) serves every warp once it is played at the
human's phase.

**A robot that does not know T_i**: playing at the last trial's length breaks
stretch ({tails("stretch", P)}) and phase, which plays the same way
({tails("phase", P)}); zero-fill never plays by T_i and does not notice
({tails("zero-fill", P)}). The online phase removes the damage: stretch
{tails("stretch", ON)}, phase {tails("phase", ON)}. Stretch plays X_r(Td t / T^),
at the wrong pace by |T_i - T^| / T_i, an error of the trial itself that no
learning removes; the online estimate plays it where the human is.

**A noisy, biased force sensor** (Simulation II; noise 4 % and 20 % of the
first peak force, a bias of half that, sampled at 200 Hz): stretch's tail
{tail("sim2", "stretch", "noise low")} and {tail("sim2", "stretch", "noise high")}
(paper arm), {tail("panda", "stretch", "noise low")} and
{tail("panda", "stretch", "noise high")} (Panda{stopped("panda", "noise high")});
phase {tail("sim2", "phase", "noise low")} and {tail("sim2", "phase", "noise high")}
(paper arm), {tail("panda", "phase", "noise low")} and
{tail("panda", "phase", "noise high")} (Panda). A bias b in F_h is learned as
an offset of the reference, K_h^-1 b (the law cannot tell it from the human's
wish), and the noise passes through the derivative of the D-type term; no
Q-filter here (its trade-off is a study of its own, see the README).

**All together.** With the predicted period (warp 0.3, predicted T_i, low
noise): stretch {tails("stretch", ALL)}, phase {tails("phase", ALL)},
zero-fill {tails("zero-fill", ALL)}. With the online phase instead: phase
{tails("phase", ALLO)}, stretch {tails("stretch", ALLO)}, zero-fill
{tails("zero-fill", ALLO)}. **The noise breaks the online phase**: its
measurement, the human's target X + K_h^-1 F_h, carries K_h^-1 times the
sensor's noise (on the paper's arm, K_h = 0.12 N/m, 8 mm per sample at the
low level), and the raw 200 Hz noise makes the estimate wander (online phase
error up to {phase_error("sim2", ALLO, "online_phase_error_s")} (II) and
{phase_error("panda", ALLO, "online_phase_error_s")} (Panda), against
{phase_error("sim2", WO, "online_phase_error_s")} and
{phase_error("panda", WO, "online_phase_error_s")} without noise): the
reference is played at a jittering phase. What copes is the online phase
with filtering: measured apart on the Panda (the README), a 10 Hz low-pass
in the sensor brings phase's tail from 0.598 to 0.170, with a slower tracker
(alpha 0.08) to 0.098, with the Q-filter at 2 Hz instead to 0.059;
`scenarios/panda_realistic.yaml` is that set-up.

## Figures
![Simulation I](robustness_sim1.png)
![Simulation II](robustness_sim2.png)
![Panda](robustness_panda.png)
"""
    report = "\n".join(lines) + "\n" + text
    for simulation in SIMULATIONS:
        runs = {
            f"{cell.method}, {cell.disturbance}": summary
            for cell, summary in results.items()
            if cell.simulation == simulation and summary["iterations"]
        }
        plots.robustness_figure(runs, out / f"robustness_{simulation}.png", simulation)
    write_text(out / "robustness.md", report)
    return report


def study_folder(out: Path, force: bool = False) -> StudyFolder:
    """``out`` locked for the study (see :class:`~scilc_drake.core.results.StudyFolder`)."""
    files = ("robustness.md", "timing.json") + tuple(
        f"robustness_{simulation}.png" for simulation in SIMULATIONS
    )
    return StudyFolder(
        out,
        "robustness",
        files,
        [cell.name for cell in cells()],
        force=force,
    )


def robustness(
    out: Path, workers: int | None = None, progress=None, force: bool = False
) -> dict:
    """Every cell of the study into ``out``, then its report and figures.

    Raises:
        RunFolderError: ``out`` is busy, or holds a robustness study or
            another command's run where a cell goes (without ``force``).
    """
    out = Path(out)
    with study_folder(out, force=force):
        return _robustness(out, workers, progress)


def _robustness(out: Path, workers: int | None, progress) -> dict:
    started = time.perf_counter()
    todo = cells()
    workers = workers or min(2, os.cpu_count() or 1)
    results = {}
    # the slow ones (the Panda, the sensor's 200 Hz) first
    order = sorted(
        todo, key=lambda c: (c.simulation != "panda", "noise" not in c.disturbance)
    )
    from scilc_drake.studies.engine import (
        run_parallel,  # the project's one engine (Dask)
    )

    for cell, (_, summary) in run_parallel(
        partial(
            run_cell,
            out=str(out),
            simulations=SIMULATIONS,  # as this process sees them (a test's own)
            disturbances=DISTURBANCES,
        ),
        order,
        workers=workers,
    ):
        results[cell] = summary
        if progress:
            progress(cell.name)
    ordered = {cell: results[cell] for cell in todo}
    elapsed_s = time.perf_counter() - started
    write_json(out / "timing.json", {"elapsed_s": elapsed_s, "workers": workers})
    write_report(out, ordered, elapsed_s)
    return ordered


def rewrite_report(out: Path) -> str:
    """The report again from the runs a finished study left in ``out``."""
    import json

    out = Path(out)
    results = {
        cell: json.loads((out / cell.name / "summary.json").read_text())
        for cell in cells()
    }
    elapsed_s = json.loads((out / "timing.json").read_text())["elapsed_s"]
    return write_report(out, results, elapsed_s)
