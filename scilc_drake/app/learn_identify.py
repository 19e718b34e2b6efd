"""Model identification for scilc learn's model-based laws (norm-optimal,
gradient, inverse), from the trials a learning folder keeps.

Each state keeps the grid signals its last IDENTIFICATION_TRIALS trials
played and their learning signals on the grid (:func:`identification_after`,
at every ``add``); ``scilc learn identify`` fits an impulse response per
channel to them (:func:`identify`, with
:func:`~scilc_drake.core.ilc.impulse_response.identify_impulse_response`) and
writes it as the file ``init --impulse-response`` reads
(:func:`read_impulse_response`). Imports no Drake.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from scilc_drake.app.learn_files import read_settings, read_state, reason
from scilc_drake.app.learn_series import output_target, read_series, write_series
from scilc_drake.app.learn_settings import (
    IDENTIFICATION_TRIALS,
    LearnError,
    check_memory,
)
from scilc_drake.core.ilc.impulse_response import MAX_TAPS, identify_impulse_response

# identify's default number of taps, and its work bound (trials x N x K^2)
DEFAULT_TAPS = 100
MAX_IDENTIFY_WORK = 2e11


def read_impulse_response(path: Path, channels: list[str], step: float) -> list:
    """An impulse-response file (``identify`` writes one): time_s = 0, step,
    2 step, ... (the grid's step), one column h_0, h_1, ... per channel."""
    times, values, _ = read_series(
        path, channels, "--impulse-response file", max_rows=MAX_TAPS, min_rows=1
    )
    lags = np.arange(times.size) * step
    if not np.allclose(times, lags, rtol=1e-9, atol=1e-9 * step):
        raise LearnError(
            f"{path}: time_s must be 0, {step:g}, {2 * step:g}, ... (the grid step "
            "--grid-step-s; one row per tap)"
        )
    return [values[:, k].tolist() for k in range(values.shape[1])]


def identification_after(ilc, state, kept: dict, times, values, period) -> dict:
    """The identification arrays with this trial appended (the last
    IDENTIFICATION_TRIALS): the grid signal it played (as meant: at its
    period) and its learning signal on the grid (NaN where it did not reach)."""
    design = ilc.trial_pace_design(period) if ilc.uses_pace else None
    played = state.next_signal if design is None else ilc.pace_signal(state, design)
    aligned, valid = ilc.alignment.to_grid(ilc.grid, times, values, period)
    aligned = np.array(aligned, dtype=float)
    aligned[~np.asarray(valid, bool)] = np.nan
    inputs = kept.get("identification_inputs", np.zeros((0, *played.shape)))
    signals = kept.get("identification_signals", np.zeros((0, *aligned.shape)))
    return {
        "identification_inputs": np.concatenate([inputs, played[None]])[
            -IDENTIFICATION_TRIALS:
        ],
        "identification_signals": np.concatenate([signals, aligned[None]])[
            -IDENTIFICATION_TRIALS:
        ],
    }


def identify(args) -> str:
    """Fit an impulse response per channel to the folder's last trials
    (core.ilc.impulse_response.identify_impulse_response) and write it as a file
    init's --impulse-response reads."""
    settings = read_settings(args.folder)
    out = output_target(args.out, args.folder, args.force, "impulse response")
    identification: dict = {}
    read_state(args.folder, settings, identification=identification)
    if not identification:
        raise LearnError(
            f"{args.folder} keeps no trials to identify from yet (add trials "
            "first; states written before this version keep none)"
        )
    inputs = identification["identification_inputs"]
    signals = identification["identification_signals"]
    if inputs.shape[0] < 2:
        raise LearnError(
            f"{args.folder} keeps {inputs.shape[0]} trial; identify needs two or "
            "more with different inputs"
        )
    grid_points = inputs.shape[1]
    taps = args.taps
    if not 1 <= taps <= min(MAX_TAPS, grid_points - 1):
        raise LearnError(
            f"--taps must be 1 to {min(MAX_TAPS, grid_points - 1)} (the grid's "
            f"{grid_points} points), got {taps}"
        )
    if not (math.isfinite(args.ridge) and args.ridge >= 0):
        raise LearnError(f"--ridge must be >= 0, got {args.ridge}")
    check_memory(
        8.0 * grid_points * taps * 3,
        f"the identification ({grid_points:,} points x {taps} taps)",
    )
    work = (inputs.shape[0] - 1) * grid_points * taps**2
    if work > MAX_IDENTIFY_WORK:
        raise LearnError(
            f"identify: {inputs.shape[0]} trials x {grid_points:,} points x {taps}^2 "
            f"taps is {work:.3g} operations (at most {MAX_IDENTIFY_WORK:.0e}): use "
            "fewer taps"
        )
    channels = settings.channels
    columns, notes = [], []
    for k, name in enumerate(channels):
        try:
            impulse, residual = identify_impulse_response(
                inputs[:, :, k], signals[:, :, k], taps, args.ridge
            )
        except (ValueError, np.linalg.LinAlgError) as error:
            raise LearnError(f"identify, channel {name}: {reason(error)}") from None
        if not (np.all(np.isfinite(impulse)) and np.isfinite(residual)):
            raise LearnError(
                f"identify, channel {name}: the fit is not finite (the trials' "
                "values are too large)"
            )
        columns.append(impulse)
        notes.append(f"{name} residual {residual:.3g}")
    step = settings.ilc.grid_step_s
    write_series(out, np.arange(taps) * step, np.column_stack(columns), channels)
    return (
        f"learn: impulse response of {taps} taps from {inputs.shape[0]} trials -> "
        f"{out} ({'; '.join(notes)}: the part of the trials' changes it does not "
        "explain); use it with scilc learn init --law norm-optimal "
        "--impulse-response FILE"
    )
