"""``scilc reproduce``: every run of the paper, its figures, Table I and a report.

Runs (independent, so in parallel processes):
- Simulation I, seed 0: {zero-fill, stretch} x {speed, truncation};
- Simulation II, Table I, speed: {impedance-inverse, eq27} x {stretch, zero-fill}.
Each writes ``DIR/<run>/summary.json`` and ``trajectories.npz``; the figures,
``table1_periods.md`` and ``report.md`` are made from those files only, and
every measured number in the report is read from a summary.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np

from scilc_drake.core.results import (
    StudyFolder,
    first_iteration_below,
    write_json,
    write_npz,
    write_text,
)

PAPER_CLAIMS = {
    "sim1_proposed_iterations": 28,  # "we only need 28 iterations"
    "sim1_existing_iterations": 45,  # "after 45 iterations"
    "sim2_iterations": 20,  # "accurately track ... after 20 iterations"
}
CONVERGED_FRACTION = 0.05  # "converged": max_error at 5 % of iteration 1's


@dataclass(frozen=True)
class RunSpec:
    simulation: str  # 'sim1' or 'sim2'
    method: str
    variation: str = "speed"
    law: str | None = None
    iterations: int = 30
    seed: int = 0

    @property
    def name(self) -> str:
        if self.simulation == "sim1":
            return f"sim1_{self.method}_{self.variation}"
        return f"sim2_{self.law}_{self.method}"


def paper_runs(sim1_iterations: int = 60, sim2_iterations: int = 30) -> list[RunSpec]:
    runs = [
        RunSpec("sim1", method, variation, iterations=sim1_iterations)
        for variation in ("speed", "truncation")
        for method in ("zero-fill", "stretch")
    ]
    runs += [
        RunSpec("sim2", method, "speed", law=law, iterations=sim2_iterations)
        for law in ("impedance-inverse", "eq27")
        for method in ("stretch", "zero-fill")
    ]
    return runs


def _run(spec: RunSpec, out: str) -> tuple[str, dict]:
    shared = dict(
        method=spec.method,
        variation=spec.variation,
        iterations=spec.iterations,
        seed=spec.seed,
    )
    if spec.simulation == "sim1":
        from scilc_drake.experiments.sim1 import Sim1Settings, run_sim1

        summary, trajectories = run_sim1(Sim1Settings(**shared))
    else:
        from scilc_drake.experiments.sim2 import Sim2Settings, run_sim2

        summary, trajectories = run_sim2(Sim2Settings(law=spec.law, **shared))
    folder = Path(out) / spec.name
    write_npz(folder / "trajectories.npz", trajectories)
    write_json(folder / "summary.json", summary)
    return spec.name, summary


def finished_summary(spec: RunSpec, out: Path) -> dict | None:
    """The summary of ``spec``'s run in ``out`` if it finished as asked, else None."""
    folder = Path(out) / spec.name
    try:
        summary = json.loads((folder / "summary.json").read_text())
        with np.load(folder / "trajectories.npz") as data:
            complete = f"time_{spec.iterations:03d}" in data.files
    except (OSError, ValueError, KeyError, EOFError):
        return None
    expected = {"method": spec.method, "variation": spec.variation}
    if spec.law is not None:
        expected["law"] = spec.law
    matches = all(summary.get(key) == value for key, value in expected.items())
    if matches and complete and len(summary.get("iterations", [])) == spec.iterations:
        return summary
    return None


def run_all(
    specs: list[RunSpec],
    out: Path,
    workers: int | None = None,
    progress=None,
    resume: bool = False,
):
    """Run every spec (in parallel processes); returns {name: summary}.

    With ``resume``, a spec whose run already finished in ``out`` (same method,
    variation, law and number of iterations) is kept, not run again.
    """
    summaries = {}
    if resume:
        for spec in specs:
            summary = finished_summary(spec, out)
            if summary is not None:
                summaries[spec.name] = summary
                if progress:
                    progress(spec.name)
        todo = [spec for spec in specs if spec.name not in summaries]
        if not todo:
            return {spec.name: summaries[spec.name] for spec in specs}
        specs_to_run = todo
    else:
        specs_to_run = specs
    workers = workers or min(len(specs_to_run), os.cpu_count() or 1)
    # Longest runs first, so the two workers finish together.
    order = sorted(
        specs_to_run, key=lambda s: -s.iterations * (5 if s.simulation == "sim2" else 1)
    )
    if workers <= 1:
        results = (_run(spec, str(out)) for spec in order)
        for name, summary in results:
            summaries[name] = summary
            if progress:
                progress(name)
    else:  # on the project's one engine (dask.distributed), as they finish
        from scilc_drake.studies.engine import run_parallel

        for _, (name, summary) in run_parallel(
            partial(_run, out=str(out)), order, workers=workers
        ):
            summaries[name] = summary
            if progress:
                progress(name)
    return {spec.name: summaries[spec.name] for spec in specs}


# ---- what the report measures ------------------------------------------------------
def run_metrics(summary: dict) -> dict:
    """The numbers the report shows for one run, read from its summary."""
    records = summary["iterations"]
    errors = [r["max_error"] for r in records]
    metrics = {
        "iterations": len(records),
        "first_max_error": errors[0],
        "converged_at": first_iteration_below(errors, CONVERGED_FRACTION),
        "final_max_error": errors[-1],
        "tail_ratio": float(np.median(errors[-10:]) / errors[0]),
        "bound_24": summary["bound_24"],
    }
    if "max_force" in records[0]:
        forces = [r["max_force"] for r in records]
        metrics["first_max_force"] = forces[0]
        metrics["force_converged_at"] = first_iteration_below(
            forces, CONVERGED_FRACTION
        )
        metrics["final_max_force"] = forces[-1]
    return metrics


def format_number(value) -> str:
    """How the report prints a measured number (tests parse it back)."""
    if value is None:
        return "never"
    if isinstance(value, int):
        return str(value)
    return f"{value:.4g}"


SIM1_COLUMNS = [
    ("run", None),
    ("iterations", "iterations"),
    ("max_error, iteration 1", "first_max_error"),
    ("first iteration <= 5 %", "converged_at"),
    ("final max_error", "final_max_error"),
    ("median of last 10 / iteration 1", "tail_ratio"),
    ("bound (24)", "bound_24"),
]
SIM2_COLUMNS = SIM1_COLUMNS[:4] + [
    ("max_force (N), iteration 1", "first_max_force"),
    ("first iteration force <= 5 %", "force_converged_at"),
    ("final max_error (m)", "final_max_error"),
    ("final max_force (N)", "final_max_force"),
    ("bound (24)", "bound_24"),
]


def _table(names: list[str], metrics: dict[str, dict], columns) -> str:
    lines = [
        "| " + " | ".join(title for title, _ in columns) + " |",
        "|" + "---|" * len(columns),
    ]
    for name in names:
        cells = [f"`{name}`"] + [
            format_number(metrics[name][key]) for _, key in columns[1:]
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def write_report(out: Path, summaries: dict[str, dict]) -> str:
    metrics = {name: run_metrics(summary) for name, summary in summaries.items()}
    sim1 = [name for name in summaries if name.startswith("sim1")]
    sim2 = [name for name in summaries if name.startswith("sim2")]
    f = format_number

    def m(name, key):
        return f(metrics[name][key]) if name in metrics else "n/a"

    def c(name):  # C B of the run's learning system, from its summary
        if name not in summaries:
            return "n/a"
        return ", ".join(
            f(value)
            for value in np.ravel(summaries[name]["C_B"]).tolist()
            if value != 0
        )

    claims = PAPER_CLAIMS
    text = f"""# Reproduction report

Made by `scilc reproduce`; every measured number below is read from the
`summary.json` of the run named in its row (folders beside this file). The
paper's claims are quoted from the paper. "Converged" means `max_error` at
{CONVERGED_FRACTION:.0%} of iteration 1's or less; `never` means not within the run.

## Simulation I (seed 0, periods from N(10 s, 0.5 s))

Paper: the proposed (stretch) method tracks well after {claims["sim1_proposed_iterations"]}
iterations, the existing (zero-fill) one after {claims["sim1_existing_iterations"]}.

{_table(sim1, metrics, SIM1_COLUMNS)}

**Speed variation** (the task repeated at another pace, the pHRI case):
stretch converges (first at {m("sim1_stretch_speed", "converged_at")}), zero-fill
does not (median of its last 10 iterations at {m("sim1_zero-fill_speed", "tail_ratio")}
of iteration 1). Zero-fill compares trial i's output at time t with the input
learned at time t, but at another pace time t is another phase of the task, so
its corrections land in the wrong place. Stretch compares the same phase s.
Stretch does not reach zero: it levels off near {m("sim1_stretch_speed", "tail_ratio")}
of iteration 1, because the input the task needs depends on the pace. In the
s-domain dx/ds = (Ti/Td)(f(x) + B u), so the ideal u(s) = ((Td/Ti) dx_d/ds - f(x_d))/B
changes from one period to the next, and one learned u(s) cannot be exact for
every Ti. The averaging operator (22) over the last m+1 iterations keeps this
floor small but cannot remove it.

**Truncation variation** (the task keeps its pace and is cut short or runs long,
Li, Xu & Huang's setting): the ranking reverses. Zero-fill converges (first at
{m("sim1_zero-fill_truncation", "converged_at")}, final max_error
{m("sim1_zero-fill_truncation", "final_max_error")}); stretch does not
({m("sim1_stretch_truncation", "tail_ratio")}), since it squeezes a trial that
kept the task's pace onto [0, Td] and misplaces the corrections in time.
Zero-fill's error jumps up again in iterations longer than Td: past Td it has
never learned anything (those samples are dropped and the input is held), and
`max_error` covers the whole trial [0, Ti].

So the paper's claim (stretch 28 vs zero-fill 45 iterations) holds in the sense
that stretch is the method that works when the human changes pace; neither
number is reached exactly. The bound (24) is {m("sim1_stretch_speed", "bound_24")}
for these gains (C B = {c("sim1_stretch_speed")}), so the printed parameters satisfy the paper's
condition; the condition does not see the pace dependence above.

## Simulation II (Table I periods, speed variation)

Paper: tracking after about {claims["sim2_iterations"]} iterations, force reduced
to zero.

{_table(sim2, metrics, SIM2_COLUMNS)}

**Eq. (27) as printed does not reach the paper's result.** Its bound (24) is
{m("sim2_eq27_stretch", "bound_24")}: below 1, but C B = Kh Kv^-1 = diag({c("sim2_eq27_stretch")}),
so the bound's terms shrink the error by only sum_j beta_j C B per iteration,
and the real progress is smaller still: at the task's low frequency the
derivative dF'_h/ds of the lag-filtered force is a small fraction of e'. After
{m("sim2_eq27_stretch", "iterations")} iterations max_error is
{m("sim2_eq27_stretch", "final_max_error")} m against
{m("sim2_eq27_stretch", "first_max_error")} m at iteration 1.

**The recommended law `impedance-inverse`** solves eq. (13) for e' = X_h - X_r:
e' = Kh^-1 (Kv dF'_h/dt + (Kp + Kh) F'_h), the D-type law (23) with learning gain
Kh^-1 Kv, whose bound (24) is {m("sim2_impedance-inverse_stretch", "bound_24")}.
With stretch it converges at iteration
{m("sim2_impedance-inverse_stretch", "converged_at")} (force at
{m("sim2_impedance-inverse_stretch", "force_converged_at")}), within the paper's
claim of tracking after about {claims["sim2_iterations"]} iterations with the
force gone. What is left
(final max_error {m("sim2_impedance-inverse_stretch", "final_max_error")} m,
max_force {m("sim2_impedance-inverse_stretch", "final_max_force")} N) sits at the
start of each trial: the arm starts at rest at A while the human already moves,
and the controller's realisation of (7) closes that gap at its start rate
Lambda(0) = {f(summaries["sim2_impedance-inverse_stretch"]["constraint_rate"]) if "sim2_impedance-inverse_stretch" in summaries else "n/a"} 1/s. Zero-fill under the same speed variation does not converge
({m("sim2_impedance-inverse_zero-fill", "tail_ratio")} of iteration 1), for the
same reason as in Simulation I.

## Figures
![Fig. 3](fig3_sim1.png)
![Fig. 4](fig4_sim2_tracking.png)
![Fig. 5](fig5_sim2_force.png)
![Convergence](convergence.png)
"""
    write_text(out / "report.md", text)
    return text


def write_period_table(out: Path, runs: dict[str, dict]) -> None:
    """table1_periods.md: every run's periods (from its trajectories)."""
    lines = ["# Periods every run used (s)", ""]
    periods_by_run = {name: data["periods"] for name, data in runs.items()}
    longest = max(len(p) for p in periods_by_run.values())
    names = list(periods_by_run)
    lines.append("| iteration | " + " | ".join(f"`{n}`" for n in names) + " |")
    lines.append("|---|" + "---|" * len(names))
    for i in range(longest):
        cells = [
            f"{periods_by_run[n][i]:.4f}" if i < len(periods_by_run[n]) else ""
            for n in names
        ]
        lines.append(f"| {i + 1} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "Simulation II uses Table I of the paper for the even iterations; the odd",
        "ones last Td = 10 s and the table repeats after iteration 20.",
    ]
    write_text(out / "table1_periods.md", "\n".join(lines) + "\n")


def make_artifacts(out: Path, summaries: dict[str, dict]) -> None:
    from scilc_drake.core.trajectories import HUMAN_DESIRED
    from scilc_drake.studies import plots

    def load(name):
        with np.load(out / name / "trajectories.npz") as data:
            return dict(data)

    data = {name: load(name) for name in summaries}
    plots.fig3_sim1(
        data["sim1_zero-fill_speed"],
        data["sim1_stretch_speed"],
        out / "fig3_sim1.png",
        "speed",
    )
    if "sim1_stretch_truncation" in data:
        plots.fig3_sim1(
            data["sim1_zero-fill_truncation"],
            data["sim1_stretch_truncation"],
            out / "fig3_sim1_truncation.png",
            "truncation",
        )
    sim2_panels = {
        "recommended law (impedance-inverse), stretch": data[
            "sim2_impedance-inverse_stretch"
        ],
        "eq. (27) as printed, stretch": data["sim2_eq27_stretch"],
    }
    plots.fig4_sim2_tracking(sim2_panels, HUMAN_DESIRED, out / "fig4_sim2_tracking.png")
    plots.fig5_sim2_force(sim2_panels, out / "fig5_sim2_force.png")
    plots.convergence(
        {n: s for n, s in summaries.items() if n.startswith("sim1")},
        {n: s for n, s in summaries.items() if n.startswith("sim2")},
        out / "convergence.png",
    )
    write_period_table(out, data)
    write_report(out, summaries)
    write_text(
        out / "summaries.json", json.dumps(summaries, indent=2) + "\n"
    )  # all runs in one file, for readers and tests


# What reproduce writes beside its run folders (what --force may replace)
REPRODUCE_FILES = (
    "report.md",
    "summaries.json",
    "table1_periods.md",
    "fig3_sim1.png",
    "fig3_sim1_truncation.png",
    "fig4_sim2_tracking.png",
    "fig5_sim2_force.png",
    "convergence.png",
)


def study_folder(out: Path, force: bool = False, resume: bool = False) -> StudyFolder:
    """``out`` locked for reproduce (see :class:`~scilc_drake.core.results.StudyFolder`)."""
    return StudyFolder(
        out,
        "reproduce",
        REPRODUCE_FILES,
        [spec.name for spec in paper_runs()],
        force=force,
        resume=resume,
    )


def reproduce(
    out: Path,
    sim1_iterations: int = 60,
    sim2_iterations: int = 30,
    progress=None,
    resume: bool = False,
    force: bool = False,
) -> dict[str, dict]:
    """Every paper run into ``out``, then the figures, tables and report.

    Raises:
        RunFolderError: ``out`` is busy, or holds a reproduce study (without
            ``resume`` or ``force``) or another command's run where a paper
            run goes (without ``force``).
    """
    out = Path(out)
    with study_folder(out, force=force, resume=resume):
        summaries = run_all(
            paper_runs(sim1_iterations, sim2_iterations),
            out,
            progress=progress,
            resume=resume,
        )
        make_artifacts(out, summaries)
    return summaries
