"""Every figure scilc draws: a run's (``scilc plot``), the paper's (from the
runs' trajectories and summaries), a sweep's statistics, and the study
figures a spec's ``files`` name (:data:`STUDY_FIGURES`)."""

from __future__ import annotations

import os
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.cm import ScalarMappable
from matplotlib.colors import Normalize
from matplotlib.figure import Figure

from scilc_drake.core.errors import InputError
from scilc_drake.core.metrics import CONVERGED_FRACTION, TAIL_ITERATIONS
from scilc_drake.core.results import iteration_key, iterations_in

FIGURE_DPI = 110
ITERATION_COLORMAP = "viridis"  # dark = early iterations, yellow = late


class _Figures:
    """Figures without pyplot: a ``matplotlib.figure.Figure`` saves itself as
    PNG (Agg) with no GUI, no global figure registry to close and none of
    pyplot's import (~0.6 s of a command's start)."""

    @staticmethod
    def subplots(nrows=1, ncols=1, *, figsize=None, constrained_layout=False, **kw):
        figure = Figure(
            figsize=figsize, layout="constrained" if constrained_layout else None
        )
        return figure, figure.subplots(nrows, ncols, **kw)

    @staticmethod
    def get_cmap(name: str):
        return matplotlib.colormaps[name]

    rcParams = matplotlib.rcParams


plt = _Figures  # the few pyplot calls this module makes, on Figure objects


def _iterations(trajectories) -> list[int]:
    return sorted(
        int(key.split("_")[-1]) for key in trajectories if key.startswith("time_")
    )


def _shown(iterations: list[int], count: int = 8) -> list[int]:
    """About ``count`` iterations spread from the first to the last."""
    if len(iterations) <= count:
        return iterations
    picks = np.unique(np.round(np.linspace(0, len(iterations) - 1, count)).astype(int))
    return [iterations[k] for k in picks]


def _iteration_colorbar(figure, axes, norm):
    mappable = ScalarMappable(norm=norm, cmap=ITERATION_COLORMAP)
    bar = figure.colorbar(mappable, ax=axes, fraction=0.03, pad=0.02)
    bar.set_label("iteration")
    return bar


def _save(figure, path: Path) -> None:
    from scilc_drake.core.results import atomic_write

    atomic_write(
        path, lambda stream: figure.savefig(stream, format="png", dpi=FIGURE_DPI)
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
    iterations = _iterations(proposed)
    norm = Normalize(min(iterations), max(iterations))
    cmap = plt.get_cmap(ITERATION_COLORMAP)
    for column, (title, data) in enumerate(columns):
        tracking, errors = axes[0, column], axes[1, column]
        for i in _shown(_iterations(data)):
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
        last = _iterations(data)[-1]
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
    _iteration_colorbar(figure, axes, norm)
    figure.suptitle(
        f"Simulation I ({variation} variation): dots mark the end of each iteration"
    )
    _save(figure, path)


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
        iterations = _iterations(data)
        norm = Normalize(min(iterations), max(iterations))
        for i in _shown(iterations):
            X = data[iteration_key("X", i)]
            axis.plot(X[:, 0], X[:, 1], color=cmap(norm(i)), lw=1.2)
        axis.plot(circle[:, 0], circle[:, 1], "r:", lw=2.0, label="human's desired X_d")
        axis.set_aspect("equal")
        axis.set_xlabel("X (m)")
        axis.set_ylabel("Y (m)")
        axis.set_title(title)
        axis.grid(alpha=0.3)
        axis.legend(loc="upper right", fontsize=8)
    _iteration_colorbar(figure, axes, norm)
    figure.suptitle("Simulation II: end-effector path X over the iterations")
    _save(figure, path)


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
        iterations = _iterations(data)
        norm = Normalize(min(iterations), max(iterations))
        for i in _shown(iterations):
            force = np.linalg.norm(data[iteration_key("F_h", i)], axis=1)
            axis.plot(
                data[iteration_key("time", i)], force, color=cmap(norm(i)), lw=1.2
            )
        axis.set_xlabel("time t (s)")
        axis.set_ylabel("interaction force |F_h| (N)")
        axis.set_title(title)
        axis.grid(alpha=0.3)
        axis.set_ylim(bottom=0)
    _iteration_colorbar(figure, axes, norm)
    figure.suptitle("Simulation II: interaction force over the iterations")
    _save(figure, path)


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
    _save(figure, path)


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
    iterations = [i for i in _iterations(data) if i <= records[-1]["iteration"]]
    shown = _shown(iterations, 5)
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
    _iteration_colorbar(figure, list(axes[1:]), norm)
    label = summary.get("simulation", "run")
    figure.suptitle(
        f"{label}: {summary.get('method', '')}, {summary.get('variation', '')}"
        + (f", {summary['law']}" if "law" in summary else "")
        + f", iterations {', '.join(map(str, shown))}"
    )
    _save(figure, path)
    return path


# an animation's bounds: every frame is one iteration's picture, held in memory
MAX_ANIMATION_FRAMES = 200
ANIMATION_DPI = 80


def _plane_coordinates(data: dict, iterations: list[int]):
    """A function mapping (k, n) task points to (k, 2) drawing coordinates.

    A planar task (n = 2) is drawn as it is; a 3-D task in the plane of its
    desired path (the human's target X_h of every iteration): the two largest
    principal axes, about their mean.
    """
    sample = data[iteration_key("X_h", iterations[0])]
    if sample.shape[1] == 2:
        return lambda points: np.asarray(points)[:, :2], ("X (m)", "Y (m)")
    targets = np.concatenate([data[iteration_key("X_h", i)] for i in iterations])
    mean = targets.mean(axis=0)
    _, _, axes = np.linalg.svd(targets - mean, full_matrices=False)
    basis = axes[:2].T  # (n, 2): the plane of the desired path
    return (
        lambda points: (np.asarray(points) - mean) @ basis,
        ("first axis of the path's plane (m)", "second axis (m)"),
    )


def _every(iterations: list[int], every: int) -> list[int]:
    """Every ``every``-th iteration from the first, and the last always."""
    drawn = iterations[::every]
    return drawn if drawn[-1] == iterations[-1] else [*drawn, iterations[-1]]


def _checked_records(folder, records) -> list[dict]:
    """A run's records (load_run checked their form) with finite errors (and
    forces, Simulation II), which the animation's scales need, or one line."""
    names = ("max_error", "max_force") if "max_force" in records[0] else ("max_error",)
    for index, record in enumerate(records):
        if not all(
            isinstance(record.get(n), int | float)
            and not isinstance(record.get(n), bool)
            and np.isfinite(record[n])
            for n in names
        ):
            raise InputError(
                f"{folder}: summary.json's record {index + 1} needs finite "
                f"{' and '.join(names)}"
            )
    return records


def run_animation(
    folder: Path, path: Path, frames_per_second: float = 4.0, every: int = 1
) -> Path:
    """A run converging, as an animated GIF: one frame per iteration.

    Simulation II: left, the iteration's path in the task plane -- the
    human's target X_h (the desired path at the human's pace), the robot's
    reference X_r and the actual path X -- with the force F_h drawn as
    arrows along X; right, max_error and max_force per iteration up to this
    one. Simulation I: its output y against the desired y_d over the
    iteration's time, and max_error per iteration.

    Args:
        folder: a run folder (``scilc sim1``/``sim2``/``reproduce`` runs).
        path: the ``.gif`` to write (atomically).
        frames_per_second: the GIF's frame rate (iterations per second).
        every: draw every ``every``-th iteration (the last is always drawn).

    Raises:
        InputError: the folder holds no run, or more than
            :data:`MAX_ANIMATION_FRAMES` frames would be drawn.
    """
    import io

    from PIL import Image

    from scilc_drake.core.results import atomic_write

    if not np.isfinite(frames_per_second) or not 0.1 <= frames_per_second <= 50:
        raise InputError(
            f"frames per second must be within 0.1-50, got {frames_per_second}"
        )
    if every < 1:
        raise InputError(f"every must be a positive count, got {every}")
    summary, data = load_run(folder)
    records = _checked_records(folder, summary["iterations"])
    sim2 = "max_force" in records[0]
    known = {r["iteration"] for r in records}
    iterations = [i for i in _iterations(data) if i in known]
    if not iterations:
        raise InputError(f"{folder}: no iteration has both a record and a trajectory")
    drawn = _every(iterations, every)
    if len(drawn) > MAX_ANIMATION_FRAMES:
        fewer = next(
            k for k in range(2, len(iterations) + 1)
            if len(_every(iterations, k)) <= MAX_ANIMATION_FRAMES
        )  # fmt: skip
        raise InputError(
            f"{len(drawn)} frames is more than {MAX_ANIMATION_FRAMES}: give "
            f"--every {fewer} (or more)"
        )
    names = ("X", "X_h", "X_r", "F_h") if sim2 else ("output", "desired")
    for i in iterations:
        for name in ("time", *names):
            values = data.get(iteration_key(name, i))
            if values is None or not np.all(np.isfinite(values)):
                what = "missing" if values is None else "not finite"
                raise InputError(
                    f"{folder}: iteration {i}'s {name} is {what} in its trajectories"
                )
        if sim2 and data[iteration_key("X", i)].ndim != 2:
            raise InputError(f"{folder}: iteration {i}'s X is not (samples, n)")
    numbers = [r["iteration"] for r in records]
    errors = [r["max_error"] for r in records]
    forces = [r["max_force"] for r in records] if sim2 else None
    if sim2:
        to_plane, labels = _plane_coordinates(data, iterations)
        everything = np.concatenate(
            [to_plane(data[iteration_key(k, i)]) for i in iterations for k in ("X", "X_h", "X_r")]
        )  # fmt: skip
        low, high = everything.min(axis=0), everything.max(axis=0)
        margin = 0.08 * float(np.max(high - low))
        limits = (low - margin, high + margin)
        largest_force = max(
            float(np.max(np.linalg.norm(data[iteration_key("F_h", i)], axis=1)))
            for i in iterations
        )
        # the largest force is drawn as an arrow a fifth of the picture long
        arrow_m_per_n = 0.2 * float(np.max(high - low)) / max(largest_force, 1e-12)
    else:  # fixed axes (from every iteration): a frame shows its iteration only
        longest_s = max(float(data[iteration_key("time", i)][-1]) for i in iterations)
        values = np.concatenate(
            [
                data[iteration_key(k, i)]
                for i in iterations
                for k in ("output", "desired")
            ]
        )
        spread = float(np.ptp(values)) or 1.0
        output_limits = (values.min() - 0.05 * spread, values.max() + 0.05 * spread)
    frames = []
    for i in drawn:
        figure, (left, right) = plt.subplots(1, 2, figsize=(10, 4.8))
        figure.subplots_adjust(left=0.08, right=0.9, bottom=0.24, top=0.87, wspace=0.35)
        record = next(r for r in records if r["iteration"] == i)
        if sim2:
            X = to_plane(data[iteration_key("X", i)])
            left.plot(*to_plane(data[iteration_key("X_h", i)]).T, ":", color="tab:red",
                      lw=2.0, label="desired: the human's target X_h")  # fmt: skip
            left.plot(*X.T, color="tab:green", lw=2.4, label="actual X")
            left.plot(*to_plane(data[iteration_key("X_r", i)]).T, "--",
                      color="tab:blue", lw=1.2, label="reference X_r (learned)")  # fmt: skip
            force = to_plane(data[iteration_key("X", i)] + arrow_m_per_n
                             * data[iteration_key("F_h", i)]) - X  # fmt: skip
            step = max(1, len(X) // 24)
            left.quiver(X[::step, 0], X[::step, 1], force[::step, 0], force[::step, 1],
                        color="tab:purple", angles="xy", scale_units="xy", scale=1,
                        width=0.004, label="force F_h")  # fmt: skip
            left.set_xlim(limits[0][0], limits[1][0])
            left.set_ylim(limits[0][1], limits[1][1])
            left.set_aspect("equal", adjustable="box")
            left.set_xlabel(labels[0])
            left.set_ylabel(labels[1])
            left.legend(loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2,
                        fontsize=7)  # fmt: skip
            left.set_title(f"iteration {i}: T_i = {record['period']:.2f} s, "
                           f"max |F_h| = {record['max_force']:.3g} N")  # fmt: skip
        else:
            time_s = data[iteration_key("time", i)]
            left.plot(time_s, data[iteration_key("desired", i)], ":", color="tab:red",
                      lw=2.0, label="desired y_d,i")  # fmt: skip
            left.plot(time_s, data[iteration_key("output", i)], color="tab:green",
                      lw=1.4, label="output y")  # fmt: skip
            left.set_xlim(0.0, longest_s)
            left.set_ylim(*output_limits)
            left.set_xlabel("time t (s)")
            left.set_ylabel("y")
            left.legend(loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2,
                        fontsize=7)  # fmt: skip
            left.set_title(f"iteration {i}: T_i = {record['period']:.2f} s")
        left.grid(alpha=0.3)
        shown = [k for k, n in enumerate(numbers) if n <= i]
        right.semilogy(numbers, errors, color="0.85", lw=1)
        right.semilogy([numbers[k] for k in shown], [errors[k] for k in shown], "o-",
                       ms=3, color="tab:green", label="max_error" + (" (m)" if sim2 else ""))  # fmt: skip
        right.axhline(CONVERGED_FRACTION * errors[0], color="0.5", ls="--", lw=0.8,
                      label=f"{CONVERGED_FRACTION:.0%} of iteration 1")  # fmt: skip
        if sim2:
            force_axis = right.twinx()
            force_axis.semilogy(numbers, forces, color="0.9", lw=1)
            force_axis.semilogy([numbers[k] for k in shown], [forces[k] for k in shown],
                                "s--", ms=3, color="tab:purple", label="max_force (N)")  # fmt: skip
            force_axis.set_ylabel("max_force (N)")
            force_axis.legend(loc="upper right", fontsize=7)
        right.set_xlabel("iteration")
        right.set_ylabel("max_error")
        right.legend(loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2,
                     fontsize=7)  # fmt: skip
        right.grid(alpha=0.3, which="both")
        right.set_title("convergence")
        figure.suptitle(
            f"{summary.get('simulation', 'run')}: {summary.get('method', '')}, "
            f"{summary.get('variation', '')}"
            + (f", {summary['law']}" if "law" in summary else "")
        )
        buffer = io.BytesIO()
        figure.savefig(buffer, format="png", dpi=ANIMATION_DPI)
        frames.append(Image.open(buffer).convert("P", palette=Image.Palette.ADAPTIVE))
    duration_ms = int(round(1000 / frames_per_second))
    durations = [duration_ms] * (len(frames) - 1) + [4 * duration_ms]  # rest at the end
    atomic_write(
        Path(path),
        lambda stream: frames[0].save(
            stream, format="GIF", save_all=True, append_images=frames[1:],
            duration=durations, loop=0, optimize=False,
        ),
    )  # fmt: skip
    return Path(path)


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
    _save(figure, Path(path))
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
    _save(figure, Path(path))
    return Path(path)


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
    _save(figure, paths[0])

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
        _save(figure, paths[-1])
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
    _save(figure, path)
