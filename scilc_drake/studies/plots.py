"""A run's figure (``scilc plot``), the paper's figures (from the runs'
trajectories and summaries), the warps, robustness and frequency figures.
A sweep's statistics and the figures a spec's ``files`` name are in
:mod:`scilc_drake.studies.study_figures`; a run's animation in
:mod:`scilc_drake.studies.animation`."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from matplotlib.colors import Normalize

from scilc_drake.core.errors import InputError
from scilc_drake.core.metrics import CONVERGED_FRACTION
from scilc_drake.core.results import iteration_key, iterations_in
from scilc_drake.studies.figures import (
    ITERATION_COLORMAP,
    iteration_colorbar,
    plt,
    save_png,
    shown_iterations,
    trajectory_iterations,
)


def fig3_sim1(existing: dict, proposed: dict, path: Path, variation: str) -> None:
    """Fig. 3 (a)-(d): outputs with each iteration's end marked, and the errors."""
    figure, axes = plt.subplots(
        2, 2, figsize=(11, 7.5), sharex=True, constrained_layout=True
    )
    columns = [
        ("existing: zero-fill (Li, Xu & Huang)", existing),
        ("proposed: stretch", proposed),
    ]
    iterations = trajectory_iterations(proposed)
    norm = Normalize(min(iterations), max(iterations))
    cmap = plt.get_cmap(ITERATION_COLORMAP)
    for column, (title, data) in enumerate(columns):
        tracking, errors = axes[0, column], axes[1, column]
        for i in shown_iterations(trajectory_iterations(data)):
            t, y, y_d = (
                data[iteration_key("time", i)],
                data[iteration_key("output", i)],
                data[iteration_key("desired", i)],
            )
            color = cmap(norm(i))
            tracking.plot(t, y, color=color, lw=1.1)
            tracking.plot(t[-1], y[-1], "o", color=color, ms=4)
            errors.plot(t, y_d - y, color=color, lw=1.1)
            errors.plot(t[-1], (y_d - y)[-1], "o", color=color, ms=4)
        last = trajectory_iterations(data)[-1]
        tracking.plot(
            data[iteration_key("time", last)], data[iteration_key("desired", last)],
            "r:", lw=1.6,
            label=f"desired y_d (iteration {last})",
        )  # fmt: skip
        tracking.set_title(f"({'ac'[column]}) tracking, {title}")
        errors.set_title(f"({'bd'[column]}) tracking error, {title}")
        tracking.set_ylabel("output y")
        errors.set_ylabel("error y_d - y")
        errors.set_xlabel("time t (s)")
        tracking.legend(loc="lower left", fontsize=8)
        tracking.grid(alpha=0.3)
        errors.grid(alpha=0.3)
    iteration_colorbar(figure, axes, norm)
    figure.suptitle(
        f"Simulation I ({variation} variation): dots mark the end of each iteration"
    )
    save_png(figure, path)


def fig4_sim2_tracking(runs: dict[str, dict], desired_path, path: Path) -> None:
    """Fig. 4: the arm's path in the X-Y plane over the iterations, per law."""
    figure, axes = plt.subplots(
        1,
        len(runs),
        figsize=(5.5 * len(runs), 5),
        constrained_layout=True,
        squeeze=False,
    )
    cmap = plt.get_cmap(ITERATION_COLORMAP)
    circle = desired_path.position(
        np.linspace(0, 2 * np.pi / desired_path.angular_rate, 300)
    )
    norm = None
    for axis, (title, data) in zip(axes[0], runs.items(), strict=True):
        iterations = trajectory_iterations(data)
        norm = Normalize(min(iterations), max(iterations))
        for i in shown_iterations(iterations):
            X = data[iteration_key("X", i)]
            axis.plot(X[:, 0], X[:, 1], color=cmap(norm(i)), lw=1.2)
        axis.plot(circle[:, 0], circle[:, 1], "r:", lw=2.0, label="human's desired X_d")
        axis.set_aspect("equal")
        axis.set_xlabel("X (m)")
        axis.set_ylabel("Y (m)")
        axis.set_title(title)
        axis.grid(alpha=0.3)
        axis.legend(loc="upper right", fontsize=8)
    iteration_colorbar(figure, axes, norm)
    figure.suptitle("Simulation II: end-effector path X over the iterations")
    save_png(figure, path)


def fig5_sim2_force(runs: dict[str, dict], path: Path) -> None:
    """Fig. 5: |F_h| over time across the iterations, per law."""
    figure, axes = plt.subplots(
        1,
        len(runs),
        figsize=(5.5 * len(runs), 4.2),
        constrained_layout=True,
        squeeze=False,
    )
    cmap = plt.get_cmap(ITERATION_COLORMAP)
    norm = None
    for axis, (title, data) in zip(axes[0], runs.items(), strict=True):
        iterations = trajectory_iterations(data)
        norm = Normalize(min(iterations), max(iterations))
        for i in shown_iterations(iterations):
            force = np.linalg.norm(data[iteration_key("F_h", i)], axis=1)
            axis.plot(
                data[iteration_key("time", i)], force, color=cmap(norm(i)), lw=1.2
            )
        axis.set_xlabel("time t (s)")
        axis.set_ylabel("interaction force |F_h| (N)")
        axis.set_title(title)
        axis.grid(alpha=0.3)
        axis.set_ylim(bottom=0)
    iteration_colorbar(figure, axes, norm)
    figure.suptitle("Simulation II: interaction force over the iterations")
    save_png(figure, path)


def convergence(sim1: dict[str, dict], sim2: dict[str, dict], path: Path) -> None:
    """max_error per iteration, log axis, for every run."""
    figure, axes = plt.subplots(1, 2, figsize=(12, 4.5), constrained_layout=True)
    for axis, (runs, title, unit) in zip(
        axes,
        [
            (sim1, "Simulation I", "max |y_d - y|"),
            (sim2, "Simulation II", "max |X - X_h| (m)"),
        ],
        strict=True,
    ):
        for label, summary in runs.items():
            records = summary["iterations"]
            axis.semilogy(
                [r["iteration"] for r in records], [r["max_error"] for r in records],
                marker="o", ms=3, lw=1.2, label=label,
            )  # fmt: skip
        axis.set_xlabel("iteration")
        axis.set_ylabel(unit)
        axis.set_title(title)
        axis.grid(alpha=0.3, which="both")
        if runs:
            axis.legend(fontsize=8)
    figure.suptitle("Convergence: largest tracking error per iteration")
    save_png(figure, path)


def load_run(folder: Path) -> tuple[dict, dict]:
    """(summary, trajectories) of a run folder, finished or interrupted.

    Raises:
        ValueError: the folder holds no run, or a file is unreadable (named).
    """
    import json

    folder = Path(folder)
    summary_path = folder / "summary.json"
    if not folder.is_dir():
        what = "does not exist" if not os.path.lexists(folder) else "is not a folder"
        raise InputError(f"{folder} holds no run (it {what}): give a run's folder")
    if not summary_path.is_file():
        raise InputError(f"{folder} holds no run ({summary_path} is missing)")
    try:
        summary = json.loads(summary_path.read_text())
        records = summary["iterations"]
    except (OSError, ValueError, KeyError, TypeError) as error:
        raise InputError(f"{summary_path} is unreadable ({error})") from None
    if not isinstance(records, list) or not records:
        raise InputError(f"{folder} holds no finished iteration yet")
    for index, record in enumerate(records):  # what every figure reads
        if not (isinstance(record, dict) and isinstance(record.get("iteration"), int)):
            raise InputError(
                f"{summary_path}: record {index + 1} is not an iteration's record "
                "(an object with an integer 'iteration')"
            )
    if summary.get("simulation") == "learn":  # no trajectories: the robot's own log
        raise InputError(
            f"{folder} is a 'scilc learn' folder, not a run: it holds no "
            f"trajectories to draw ('scilc learn show {folder}' prints its state)"
        )
    paths = [folder / "trajectories.npz"]
    if not paths[0].is_file():  # interrupted: one file per iteration
        paths = sorted((folder / "iterations").glob("*.npz"))
    trajectories = {}
    for path in paths:
        try:
            with np.load(path) as data:
                trajectories.update({key: data[key] for key in data.files})
        except Exception as error:  # zipfile.BadZipFile, OSError, ValueError
            raise InputError(f"{path} is unreadable ({error})") from None
    if not iterations_in(trajectories):
        raise InputError(f"{folder} holds no trajectories (trajectories.npz)")
    return summary, trajectories


def run_figure(folder: Path, path: Path | None = None) -> Path:
    """One run's figure: convergence, tracking of selected iterations, force.

    Written to ``path`` (default ``folder/run.png``); returns the path.
    """
    summary, data = load_run(folder)
    path = Path(path) if path is not None else Path(folder) / "run.png"
    records = summary["iterations"]
    sim2 = "max_force" in records[0]
    iterations = [
        i for i in trajectory_iterations(data) if i <= records[-1]["iteration"]
    ]
    shown = shown_iterations(iterations, 5)
    panels = 3 if sim2 else 2
    # fixed margins: a constrained layout measures every tick label (most of
    # the drawing's time), and this figure's layout never changes
    figure, axes = plt.subplots(1, panels, figsize=(5.2 * panels, 4.2))
    figure.subplots_adjust(
        left=0.22 / panels, right=1 - 0.2 / panels, bottom=0.12, top=0.86,
        wspace=0.45,
    )  # fmt: skip
    numbers = [r["iteration"] for r in records]
    convergence = axes[0]
    convergence.semilogy(numbers, [r["max_error"] for r in records], "o-", ms=3,
                         label="max_error" + (" (m)" if sim2 else ""))  # fmt: skip
    if sim2:
        force_axis = convergence.twinx()
        force_axis.semilogy(numbers, [r["max_force"] for r in records], "s--",
                            ms=3, color="tab:purple", label="max_force (N)")  # fmt: skip
        force_axis.set_ylabel("max_force (N)")
        force_axis.legend(loc="upper right", fontsize=8)
    convergence.set_xlabel("iteration")
    convergence.set_ylabel("max_error")
    convergence.legend(loc="lower left", fontsize=8)
    convergence.grid(alpha=0.3, which="both")
    convergence.set_title("convergence per iteration")
    cmap = plt.get_cmap(ITERATION_COLORMAP)
    norm = Normalize(min(shown), max(max(shown), min(shown) + 1))
    tracking = axes[1]
    for i in shown:
        time_s = data[iteration_key("time", i)]
        if sim2:  # the task's first coordinate, the human's in dots
            tracking.plot(
                time_s, data[iteration_key("X", i)][:, 0], color=cmap(norm(i))
            )
            tracking.plot(time_s, data[iteration_key("X_h", i)][:, 0], ":",
                          color=cmap(norm(i)))  # fmt: skip
        else:
            tracking.plot(time_s, data[iteration_key("output", i)], color=cmap(norm(i)))
            tracking.plot(time_s, data[iteration_key("desired", i)], ":",
                          color=cmap(norm(i)))  # fmt: skip
    tracking.set_xlabel("time t (s)")
    tracking.set_ylabel("X, first coordinate (m)" if sim2 else "output y")
    tracking.set_title("tracking (dotted: desired)")
    tracking.grid(alpha=0.3)
    if sim2:
        force = axes[2]
        for i in shown:
            force.plot(
                data[iteration_key("time", i)],
                np.linalg.norm(data[iteration_key("F_h", i)], axis=1),
                color=cmap(norm(i)),
            )
        force.set_xlabel("time t (s)")
        force.set_ylabel("|F_h| (N)")
        force.set_title("interaction force")
        force.grid(alpha=0.3)
    iteration_colorbar(figure, list(axes[1:]), norm)
    label = summary.get("simulation", "run")
    figure.suptitle(
        f"{label}: {summary.get('method', '')}, {summary.get('variation', '')}"
        + (f", {summary['law']}" if "law" in summary else "")
        + f", iterations {', '.join(map(str, shown))}"
    )
    save_png(figure, path)
    return path


def warps_figure(path: Path, sizes=(0.3, 0.6, 0.9), harmonics: int = 3, count: int = 5):
    """A few warps s(t) / Td per size against the uniform pace (variation 'warp')."""
    from scilc_drake.core.ilc import TimeWarp, warp_coefficients

    figure, axes = plt.subplots(
        1,
        len(sizes),
        figsize=(4.2 * len(sizes), 3.8),
        constrained_layout=True,
        sharey=True,
    )
    x = np.linspace(0.0, 1.0, 400)
    for axis, size in zip(np.atleast_1d(axes), sizes, strict=True):
        axis.plot(x, x, "k:", lw=1.5, label="speed (uniform)")
        for iteration in range(1, count + 1):
            warp = TimeWarp(1.0, 1.0, warp_coefficients(size, harmonics, 0, iteration))
            axis.plot(x, warp.phase(x), lw=1.2, label=f"iteration {iteration}")
        axis.set_title(f"warp_size {size}, K = {harmonics}")
        axis.set_xlabel("t / T_i")
        axis.grid(alpha=0.3)
    np.atleast_1d(axes)[0].set_ylabel("s / Td")
    np.atleast_1d(axes)[0].legend(fontsize=7)
    figure.suptitle("variation 'warp': s(t) = Td g(t / T_i), seed 0")
    save_png(figure, Path(path))
    return Path(path)


def robustness_figure(
    runs: dict[str, dict],
    path: Path,
    title: str,
    methods=("stretch", "zero-fill", "phase"),
) -> Path:
    """max_error / iteration 1 per iteration: a panel per method, a line per
    disturbance (runs are named 'method, disturbance')."""
    present = [m for m in methods if any(k.startswith(m + ",") for k in runs)]
    figure, axes = plt.subplots(
        1, len(present), figsize=(6 * len(present), 4.5), constrained_layout=True,
        sharey=True, squeeze=False,
    )  # fmt: skip
    for axis, method in zip(axes[0], present, strict=True):
        for label, summary in runs.items():
            if not label.startswith(method + ","):
                continue
            errors = np.array([r["max_error"] for r in summary["iterations"]])
            axis.semilogy(np.arange(1, len(errors) + 1), errors / errors[0], lw=1.3,
                          label=label.split(", ", 1)[1])  # fmt: skip
        axis.axhline(CONVERGED_FRACTION, color="k", ls=":", lw=1)
        axis.set_title(f"{title}: {method}")
        axis.set_xlabel("iteration")
        axis.grid(alpha=0.3, which="both")
        axis.legend(fontsize=7)
    axes[0][0].set_ylabel("max_error / iteration 1")
    save_png(figure, Path(path))
    return Path(path)


def frequency_figure(path: Path, curve: dict, figures: dict) -> None:
    """``scilc analyze --figure``: what a trial leaves of each frequency,
    |Q (1 - beta_0 L P)| (with memory: the largest root of its recursion
    there), with the unit line (below it: the error shrinks there)."""
    figure, axes = plt.subplots(figsize=(7, 4), constrained_layout=True)
    hz = np.asarray(curve["frequency_hz"], dtype=float)
    magnitude = np.asarray(curve["magnitude"], dtype=float)
    axes.semilogx(hz[1:], magnitude[1:], label="per-trial factor")
    axes.axhline(1.0, color="k", linestyle="--", linewidth=1, label="1")
    axes.plot(
        [figures["frequency_peak_hz"]], [figures["frequency_peak"]], "o", color="C3",
        label=f"sup {figures['frequency_peak']:.3g} at "
        f"{figures['frequency_peak_hz']:.3g} Hz",
    )  # fmt: skip
    axes.set_xlabel("frequency on the s-grid (Hz)")
    axes.set_ylabel("|Q (1 - beta L P)| (memory: its largest root)")
    axes.set_title(
        f"{figures['simulation']}, {figures['method']}, law {figures['law']}"
    )
    axes.legend(loc="best")
    axes.grid(True, which="both", alpha=0.3)
    save_png(figure, path)
