"""A run converging, as an animated GIF (``scilc plot --animation``): one
frame per iteration, the iteration's paths (or output) beside the errors so far."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from scilc_drake.core.errors import InputError
from scilc_drake.core.metrics import CONVERGED_FRACTION
from scilc_drake.core.results import iteration_key
from scilc_drake.studies.figures import plt, trajectory_iterations
from scilc_drake.studies.plots import load_run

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
    iterations = [i for i in trajectory_iterations(data) if i in known]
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
