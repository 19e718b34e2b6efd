"""One update of each model-based law (core.ilc.model_laws) at N grid points.

    .venv/bin/python benchmarks/model_laws.py [--repeats 7] [--sizes 1001,10001]

For each law (norm-optimal, gradient, inverse) and model (Simulation II's
axis, eq. 13: a scalar time-invariant channel; Simulation I's kind, a scalar
time-varying one; a second-order channel, n = 2; a third-order one that
changes at every step, n = 3) it times ``learning_term``
on a trial at pace 1.1 (the model re-timed to it), the median of
``--repeats`` after a warm-up, and separately the once-per-law-and-grid
sigma (the nominal model's norm by Lanczos, cached afterwards). Beside it,
the dense solution the recursions replace ((M^T M + w sigma^2 I)^-1 M^T z
with an N x N matrix: its build and LU), for N where it fits (<= 4001), and
the largest difference between the two. Prints a Markdown table.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from scilc_drake.core.ilc import (
    ChannelModel,
    GradientLaw,
    InverseLaw,
    LearningGrid,
    LearningModel,
    NormOptimalLaw,
)

MODELS = {
    "scalar LTI (Sim II axis)": lambda steps: ChannelModel(
        [[-(20.0 + 0.12) / 6.8]], [0.12 / 6.8], [1.0]
    ),
    "scalar LTV (Sim I kind)": lambda steps: ChannelModel(
        (
            0.5 * np.cos(np.linspace(0, 20, steps))
            - 0.8 * np.sin(np.linspace(0, 20, steps))
        )[:, None, None],
        np.full((steps, 1, 1), 12.0),
        [0.05],
    ),
    "2nd-order LTI (n = 2)": lambda steps: ChannelModel(
        [[0.0, 1.0], [-40.0, -3.0]], [0.0, 5.0], [1.0, 0.0]
    ),
    # a third-order model that changes at every step: discretised step by
    # step (expm) at each trial's pace, and the general sweep
    "3rd-order LTV (n = 3)": lambda steps: ChannelModel(
        np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-6.0, -11.0, -6.0]])[None]
        + 0.5 * np.sin(np.linspace(0, 20, steps))[:, None, None] * np.eye(3),
        np.tile([[0.0], [0.0], [1.0]], (steps, 1, 1)),
        [1.0, 0.5, 0.0],
    ),
}
LAWS = {
    "norm-optimal": lambda model: NormOptimalLaw((1.0,), model, 0.01),
    "gradient": lambda model: GradientLaw((1.0,), model, 1.0),
    "inverse": lambda model: InverseLaw((1.0,), model, 2.0),
}
DENSE_LIMIT = 4001


def median_time(call, repeats: int) -> float:
    call()
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        call()
        times.append(time.perf_counter() - started)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--sizes", default="1001,10001")
    args = parser.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]
    rng = np.random.default_rng(0)
    print("| model | law | N | one update (ms) | sigma once (ms) | dense (ms) | "
          "max rel. diff |")  # fmt: skip
    print("|---|---|---:|---:|---:|---:|---:|")
    for size in sizes:
        grid = LearningGrid(10.0, size - 1)
        signal = rng.normal(size=size)
        valid = np.ones(size, bool)
        rows = []  # every update timed first: a dense N x N solve leaves
        # BLAS threads spinning that slowed the next timing 25-fold here
        for model_name, make in MODELS.items():
            model = LearningModel((make(size - 1),))
            for law_name, build in LAWS.items():
                law = build(model)
                started = time.perf_counter()
                law.nominal_norms(grid)  # computed once, then cached
                sigma_ms = 1e3 * (time.perf_counter() - started)
                update = median_time(
                    lambda law=law, g=grid, z=signal, ok=valid: law.learning_term(
                        g, z, ok, 1.1
                    ),
                    args.repeats,
                )
                rows.append((model_name, law_name, law, update, sigma_ms))
        for model_name, law_name, law, update, sigma_ms in rows:
            dense_ms, difference = "-", "-"
            if size <= DENSE_LIMIT:
                term = law.learning_term(grid, signal, valid, 1.1)
                started = time.perf_counter()
                matrix = law.lifted_matrices(grid, 1.1)[0]
                dense = matrix @ signal
                dense_ms = f"{1e3 * (time.perf_counter() - started):.0f}"
                difference = f"{np.abs(term - dense).max() / np.abs(dense).max():.1e}"
            print(f"| {model_name} | {law_name} | {size} | {1e3 * update:.2f} | "
                  f"{sigma_ms:.0f} | {dense_ms} | {difference} |")  # fmt: skip


if __name__ == "__main__":
    main()
