"""One update of each model-based law (core.ilc.model_laws) at N grid points.

    .venv/bin/python benchmarks/model_laws.py [--repeats 7] [--sizes 1001,10001]
                                              [--json FILE]

For each law (norm-optimal, gradient, inverse) and model (Simulation II's
axis, eq. 13: a scalar time-invariant channel; Simulation I's kind, a scalar
time-varying one; a second-order channel, n = 2; a third-order one that
changes at every step, n = 3) it times ``learning_term``
on a trial at pace 1.1 (the model re-timed to it), the median of
``--repeats`` after a warm-up, and separately the once-per-law-and-grid
sigma (the nominal model's norm by Lanczos, cached afterwards). Beside it,
the dense solution the recursions replace ((M^T M + w sigma^2 I)^-1 M^T z
with an N x N matrix: its build and LU), for N where it fits (<= 4001), and
the largest difference between the two. Prints a Markdown table; --json FILE
also writes every figure with the run's record (docs/learning.md renders its
table from it).
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from run_record import (  # noqa: E402
    Parser,
    add_json_option,
    at_least,
    check_json_path,
    write_json,
)

from scilc_drake.core.ilc import (  # noqa: E402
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
# the project's targets for one update (ms) at N grid points (docs/learning.md)
TARGETS_MS = {1001: 10.0, 10001: 200.0}


def median_time(call, repeats: int) -> float:
    call()
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        call()
        times.append(time.perf_counter() - started)
    return statistics.median(times)


def grid_sizes(text: str) -> list[int]:
    """--sizes: comma-separated grid sizes N >= 2 (points, N - 1 steps)."""
    try:
        sizes = [int(size) for size in text.split(",")]
    except ValueError:
        raise ValueError(f"--sizes {text!r}: not comma-separated integers") from None
    if any(size < 2 for size in sizes):
        raise ValueError(f"--sizes {text!r}: every N must be >= 2")
    return sizes


def main() -> None:
    parser = Parser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=at_least(1), default=7)
    parser.add_argument("--sizes", default="1001,10001")
    add_json_option(parser)
    args = parser.parse_args()
    try:
        sizes = grid_sizes(args.sizes)
    except ValueError as error:
        parser.error(str(error))
    check_json_path(parser, args.json)
    results = []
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
            dense_ms = difference = None
            if size <= DENSE_LIMIT:
                term = law.learning_term(grid, signal, valid, 1.1)
                started = time.perf_counter()
                matrix = law.lifted_matrices(grid, 1.1)[0]
                dense = matrix @ signal
                dense_ms = 1e3 * (time.perf_counter() - started)
                difference = float(np.abs(term - dense).max() / np.abs(dense).max())
            print(f"| {model_name} | {law_name} | {size} | {1e3 * update:.2f} | "
                  f"{sigma_ms:.0f} | "
                  + ("-" if dense_ms is None else f"{dense_ms:.0f}")
                  + " | " + ("-" if difference is None else f"{difference:.1e}")
                  + " |")  # fmt: skip
            results.append({
                "model": model_name, "law": law_name, "N": size,
                "update_ms": 1e3 * update, "sigma_ms": sigma_ms,
                "dense_ms": dense_ms, "max_rel_diff": difference,
                "target_ms": TARGETS_MS.get(size),
            })  # fmt: skip
    write_json(args.json, __file__, {
        "repeats": args.repeats, "sizes": sizes, "pace": 1.1,
        "dense_limit": DENSE_LIMIT, "targets_ms": TARGETS_MS, "rows": results,
    })  # fmt: skip


if __name__ == "__main__":
    main()
