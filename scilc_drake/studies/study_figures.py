"""A study's figures: a sweep's statistics (:func:`sweep_figures`) and the
figures a spec's ``files`` name (:data:`STUDY_FIGURES`), drawn from the
study's runs with the paper's figures of :mod:`scilc_drake.studies.plots`."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from scilc_drake.core.metrics import CONVERGED_FRACTION, TAIL_ITERATIONS
from scilc_drake.studies.figures import plt, save_png
from scilc_drake.studies.plots import (
    convergence,
    fig3_sim1,
    fig4_sim2_tracking,
    fig5_sim2_force,
    robustness_figure,
)


# ---- a sweep's statistics ------------------------------------------------------------
def _swept_axis(spec, names) -> str | None:
    """The numeric non-seed axis with the most values (x of the second figure)."""
    numeric = [
        n
        for n in names
        if all(isinstance(v, int | float) and not isinstance(v, bool)
               for v in spec.axes[n]) and len(spec.axes[n]) > 1
    ]  # fmt: skip
    return max(numeric, key=lambda n: len(spec.axes[n])) if numeric else None


def sweep_figures(
    out: Path, spec, runs: list[dict], iterations: list[dict]
) -> list[Path]:
    """convergence.png (median and IQR over seeds of max_error / iteration 1 per
    group) and iterations_to_5pct.png (against the swept axis), from the
    sweep's runs and iterations tables."""
    from scilc_drake.studies.report import converged_from, group_axes

    if not runs:
        return []
    names = group_axes(spec)
    curves: dict[tuple, dict] = {}
    for row in iterations:
        group = tuple(row[n] for n in names)
        run = tuple(row[n] for n in spec.axes)
        curves.setdefault(group, {}).setdefault(run, []).append(row["max_error"])
    figure, axis = plt.subplots(figsize=(7.5, 4.5))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for index, (group, members) in enumerate(curves.items()):
        length = max(len(e) for e in members.values())
        relative = np.full((len(members), length), np.nan)
        for k, errors in enumerate(members.values()):
            relative[k, : len(errors)] = np.asarray(errors) / errors[0]
        x = np.arange(1, length + 1)
        median = np.nanmedian(relative, axis=0)
        q1, q3 = np.nanpercentile(relative, [25, 75], axis=0)
        color = colors[index % len(colors)]
        label = ", ".join(f"{n}={v}" for n, v in zip(names, group, strict=True))
        axis.semilogy(x, median, color=color, label=label or "all")
        axis.fill_between(x, q1, q3, color=color, alpha=0.2)
    axis.axhline(CONVERGED_FRACTION, color="grey", linestyle=":", linewidth=1)
    axis.set_xlabel("iteration")
    axis.set_ylabel("max_error / iteration 1")
    axis.set_title("median and interquartile range over seeds")
    if len(curves) <= 12:
        axis.legend(fontsize=7)
    figure.tight_layout()
    paths = [out / "convergence.png"]
    save_png(figure, paths[0])

    swept = _swept_axis(spec, names)
    if swept is not None:
        others = [n for n in names if n != swept]
        groups: dict[tuple, list[dict]] = {}
        for run in runs:
            groups.setdefault(tuple(run[n] for n in others), []).append(run)
        figure, (left, right, floor) = plt.subplots(1, 3, figsize=(14, 4))
        for index, (group, members) in enumerate(groups.items()):
            xs = sorted({r[swept] for r in members})
            fraction, medians, low, high, tail = [], [], [], [], []
            for x in xs:
                at = [r for r in members if r[swept] == x]
                converged = [converged_from(r) for r in at]
                converged = [c for c in converged if c is not None]
                fraction.append(len(converged) / len(at))
                tails = [r["tail_ratio"] for r in at if r["tail_ratio"] is not None]
                tail.append(np.median(tails) if tails else np.nan)
                if converged:
                    q = np.percentile(converged, [25, 50, 75])
                    low.append(q[1] - q[0])
                    medians.append(q[1])
                    high.append(q[2] - q[1])
                else:
                    low.append(0)
                    medians.append(np.nan)
                    high.append(0)
            color = colors[index % len(colors)]
            label = ", ".join(f"{n}={v}" for n, v in zip(others, group, strict=True))
            left.plot(xs, fraction, "o-", color=color, label=label or "all")
            right.errorbar(xs, medians, yerr=[low, high], fmt="o-", color=color,
                           capsize=3, label=label or "all")  # fmt: skip
            floor.semilogy(xs, tail, "o-", color=color, label=label or "all")
        left.set_xlabel(swept)
        left.set_ylabel("fraction of seeds that converge (stay <= 5 %)")
        left.set_ylim(-0.05, 1.05)
        right.set_xlabel(swept)
        right.set_ylabel("iteration from which it stays <= 5 %")
        right.set_title("median and IQR over the seeds that converge", fontsize=9)
        floor.set_xlabel(swept)
        floor.set_ylabel(f"tail: median of the last {TAIL_ITERATIONS} / iteration 1")
        floor.set_title("median over seeds", fontsize=9)
        left.legend(fontsize=7)
        figure.tight_layout()
        paths.append(out / "iterations_to_5pct.png")
        save_png(figure, paths[-1])
    return paths


# ---- a study's figures (a spec's files: {FILE.png: {draw: NAME, ...}}) ----------------
# Each takes the study's finished runs (scilc_drake.studies.tables.StudyRuns),
# the file to write and the entry's arguments; it draws what the runs given
# hold and returns the path, or None when they are not there (run smaller).
def _all_present(runs, names) -> bool:
    return all(name in runs.values for name in names)


def study_fig3(runs, path: Path, compare: list, variation: str) -> Path | None:
    if not _all_present(runs, compare):
        return None
    existing, proposed = (runs.trajectories(name) for name in compare)
    if existing is None or proposed is None:
        return None
    fig3_sim1(existing, proposed, path, variation)
    return path


def _panels(runs, panels: dict) -> dict | None:
    if not _all_present(runs, panels.values()):
        return None
    data = {title: runs.trajectories(name) for title, name in panels.items()}
    return None if any(d is None for d in data.values()) else data


def study_fig4(runs, path: Path, panels: dict) -> Path | None:
    from scilc_drake.core.trajectories import HUMAN_DESIRED

    data = _panels(runs, panels)
    if data is None:
        return None
    fig4_sim2_tracking(data, HUMAN_DESIRED, path)
    return path


def study_fig5(runs, path: Path, panels: dict) -> Path | None:
    data = _panels(runs, panels)
    if data is None:
        return None
    fig5_sim2_force(data, path)
    return path


def study_convergence(runs, path: Path, left: dict, right: dict) -> Path | None:
    """max_error per iteration of the runs ``left`` and ``right`` select
    (axis values), a panel each."""
    sides = [
        {n: runs.summary(n) for n in runs.names(**where)} for where in (left, right)
    ]
    if not any(sides):
        return None
    convergence(*sides, path)
    return path


def study_error_curves(runs, path: Path, where: dict, panel: str, line: str,
                       title: str) -> Path | None:  # fmt: skip
    """max_error / iteration 1: a panel per value of axis ``panel``, a line per
    value of axis ``line``, the runs ``where`` selects."""
    curves = {
        f"{runs.values[n][panel]}, {runs.values[n][line]}": runs.summary(n)
        for n in runs.names(**where)
        if runs.summary(n)["iterations"]
    }
    if not curves:
        return None
    panels = list(dict.fromkeys(runs.values[n][panel] for n in runs.names(**where)))
    return robustness_figure(curves, path, title, methods=tuple(panels))


STUDY_FIGURES = {
    "fig3_sim1": study_fig3,
    "fig4_sim2_tracking": study_fig4,
    "fig5_sim2_force": study_fig5,
    "convergence": study_convergence,
    "error_curves": study_error_curves,
}
