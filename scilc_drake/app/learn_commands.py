"""The verbs of scilc learn that change or read a learning folder: init, play,
add, undo, show (identify: :mod:`scilc_drake.app.learn_identify`).

Each takes the parsed options (:func:`scilc_drake.app.learn.build_parser`)
and returns the line it prints. ``init`` makes the folder and tries its
settings once on a unit trial; ``add`` learns from a trial file and commits
by writing the next state atomically; ``undo`` removes the last one;
``play`` writes the signal for a trial of period T; ``show`` prints the
state. The writers hold the folder's lock for their whole
read-modify-write (:mod:`scilc_drake.app.learn_files`). Imports no Drake.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import math
import os
import stat
from pathlib import Path

import numpy as np

from scilc_drake.app.learn_files import (
    STATES_FOLDER,
    SUMMARY_FILE,
    lock_folder,
    read_settings,
    read_state,
    reason,
    repair_summary,
    state_indices,
    state_path,
    summary_text,
    sync_summary,
    write_file,
    write_state,
)
from scilc_drake.app.learn_identify import identification_after, read_impulse_response
from scilc_drake.app.learn_series import (
    MAX_ROWS,
    WORK_BYTES_PER_CELL,
    output_target,
    read_series,
    write_series,
)
from scilc_drake.app.learn_settings import (
    MAX_PERIOD_S,
    MIN_PERIOD_S,
    SETTINGS_FILE,
    LearnError,
    LearningSettings,
    as_options,
    check_channels,
    check_memory,
    settings_text,
)
from scilc_drake.core.files import file_kind
from scilc_drake.core.ilc import LAWS as ILC_LAWS
from scilc_drake.core.ilc import (
    MODEL_MATRICES,
    IlcConfig,
    LearningState,
    PeriodVaryingILC,
    law_variant,
    make_alignment,
)
from scilc_drake.core.results import FOLDER_ID_FILE, LOCK_FILE, error_metrics
from scilc_drake.core.typed import field_comments


def law_options() -> dict[str, tuple[list[str], float, str]]:
    """init's options for the law variants' own settings, from the registry:
    field name -> (the laws that have it, its default, its comment)."""
    options: dict[str, tuple[list[str], float, str]] = {}
    for name, entry in ILC_LAWS.items():
        comments = field_comments(entry.variant)
        defaults = entry.variant()
        for item in dataclasses.fields(entry.variant):
            laws, _, _ = options.setdefault(
                item.name,
                (
                    [],
                    getattr(defaults, item.name),
                    " ".join(line.lstrip("# ") for line in comments.get(item.name, [])),
                ),
            )
            laws.append(name)
    return options


# ---- init's options as settings ----------------------------------------------
def _numbers(text: str, label: str) -> list[float]:
    try:
        if "_" in text:  # Python's float() reads 1_0 as 10
            raise ValueError(text)
        values = [float(x) for x in text.split(",")]
    except ValueError:
        raise LearnError(
            f"{label} needs comma-separated numbers, got {text!r}"
        ) from None
    if not values or not all(np.isfinite(values)):
        raise LearnError(f"{label} must be finite numbers, got {text!r}")
    return values


def _finite_state(state: LearningState) -> bool:
    return bool(
        np.all(np.isfinite(state.signal_history))
        and np.all(np.isfinite(state.term_history))
        and (state.pace_history is None or np.all(np.isfinite(state.pace_history)))
    )


# ---- the verbs -------------------------------------------------------------------
def _initial_summary(settings: LearningSettings) -> dict:
    return {
        "simulation": "learn",
        "method": settings.ilc.method,
        "law": settings.ilc.law_name,
        "channels": settings.channels,
        "bound_24": settings.bound(),
        # as the simulations' summaries: named only when there is one
        **(
            {"pace_basis": settings.ilc.pace_basis}
            if settings.ilc.pace_basis != "none"
            else {}
        ),
        "iterations": [],
    }


def _dry_run(ilc: PeriodVaryingILC, n: int) -> None:
    """init: what add and play will do, done once on a unit-amplitude trial of
    Td, so settings every later verb would refuse are refused now (learning
    rates or gains so large that the update overflows, a grid the spline of
    play cannot take)."""
    grid = ilc.grid
    times = grid.points
    values = np.repeat(np.sin(2 * np.pi * times / grid.desired_period_s)[:, None], n, 1)
    overflow = LearnError(
        "these settings overflow on a trial of amplitude 1 (the learning rates "
        "or the gains are too large)"
    )
    try:
        with np.errstate(all="ignore"):
            state = ilc.update(
                ilc.initial_state(np.zeros(n)), times, values, grid.desired_period_s
            )
    except ValueError as error:
        raise LearnError(f"these settings cannot learn ({reason(error)})") from None
    if not _finite_state(state) or _playable(ilc, state, times) is None:
        raise overflow


def _playable(ilc: PeriodVaryingILC, state: LearningState, times) -> np.ndarray | None:
    """The state's signal at ``times`` (a trial of Td's), None if not finite."""
    period = times[-1]
    try:
        with np.errstate(all="ignore"):
            values = ilc.signal_at(state, times, period)
    except ValueError:  # the spline of a signal near the float range's edge
        return None
    return values if np.all(np.isfinite(values)) else None


def _settings_from(args) -> LearningSettings:
    """init's options as settings (their syntax; LearningSettings.validate
    does the rest, with the scenarios' rules for the ilc block)."""
    rates = _numbers(args.learning_rates, "--learning-rates")
    if any(rate < 0 for rate in rates):
        raise LearnError(f"--learning-rates must be >= 0, got {args.learning_rates}")
    if args.memory_m is not None and args.memory_m < 0:
        raise LearnError(f"--memory-m must be >= 0, got {args.memory_m}")
    if args.memory_m is not None and len(rates) != args.memory_m + 1:
        raise LearnError(
            f"--learning-rates needs m + 1 = {args.memory_m + 1} entries for "
            f"--memory-m {args.memory_m}, got {len(rates)}"
        )
    text = "u" if args.channels is None else args.channels
    channels = check_channels([name.strip() for name in text.split(",")])
    law = law_variant(args.law)
    own = {f.name for f in dataclasses.fields(law)}
    for name in law_options():
        value = getattr(args, name)
        if value is None:
            continue
        if name not in own:  # ignored options are errors
            raise LearnError(
                f"--{name.replace('_', '-')} is not for --law {args.law} (its "
                f"variant !{type(law).__name__} has no {name})"
            )
        setattr(law, name, value)
    if args.pace_ridge is not None and args.pace_basis == "none":
        raise LearnError("--pace-ridge is for --pace-basis rate or rate2; drop it")
    ilc = IlcConfig(
        method=args.method,
        law=law,
        memory_m=len(rates) - 1,
        learning_rates=rates,
        grid_step_s=float(args.grid_step_s),
        derivative_filter_cutoff_hz=(
            0.0 if args.filter_cutoff_hz is None else args.filter_cutoff_hz
        ),
        pace_basis=args.pace_basis,
    )
    if args.pace_ridge is not None:
        ilc.pace_ridge = args.pace_ridge
    settings = LearningSettings(
        channels=channels, desired_period_s=float(args.desired_period_s), ilc=ilc
    )
    n = len(channels)
    for name in MODEL_MATRICES:
        text = getattr(args, name)
        if text is not None:
            setattr(settings, name, _numbers(text, f"--{name.replace('_', '-')}"))
    if args.cb is not None:
        cb = _numbers(args.cb, "--cb")
        settings.system_CB = cb * n if len(cb) == 1 else cb
    if args.impulse_response is not None:
        settings.impulse_response = read_impulse_response(
            args.impulse_response, channels, float(args.grid_step_s)
        )
    return settings


def _check_init_target(folder: Path, force: bool) -> None:
    try:
        mode = os.stat(folder).st_mode
    except FileNotFoundError:
        return
    except OSError as error:
        raise LearnError(f"cannot use {folder} ({reason(error)})") from None
    if not stat.S_ISDIR(mode):
        raise LearnError(
            f"{folder} is {file_kind(mode)}, not a folder; choose a folder"
        )
    try:
        names = {entry.name for entry in os.scandir(folder)} - {
            LOCK_FILE,
            FOLDER_ID_FILE,
        }
    except OSError as error:
        raise LearnError(f"cannot use {folder} ({reason(error)})") from None
    if names and not force:
        raise LearnError(f"{folder} is not empty; choose a new folder or add --force")


def _remove_written(folder: Path) -> None:
    """What `init` writes and nothing else: settings.yaml, summary.json,
    states/NNN.npz (files or links, never what a link points to), then
    states/ if that leaves it empty."""
    for name in (SETTINGS_FILE, SUMMARY_FILE):
        path = folder / name
        if path.is_symlink() or path.is_file():
            path.unlink()
    states = folder / STATES_FOLDER
    if states.is_symlink() or not states.is_dir():
        return
    for index in state_indices(folder):
        path = state_path(folder, index)
        if path.is_symlink() or path.is_file():
            path.unlink()
    with contextlib.suppress(OSError):
        states.rmdir()


def init(args) -> str:
    folder = args.folder
    _check_init_target(folder, args.force)  # early: before reading anything
    try:
        settings = _settings_from(args)
        ilc = settings.validate()
    except LearnError as error:  # name the options the user gave
        raise LearnError(as_options(str(error))) from None
    channels, n = settings.channels, len(settings.channels)
    if args.first is not None:
        times, values, _ = read_series(args.first, channels, "--first file")
        with np.errstate(all="ignore"):
            first = make_alignment("stretch").to_grid(
                ilc.grid, times, values, times[-1]
            )[0]
        if not np.all(np.isfinite(first)):
            raise LearnError(f"{args.first}: its values overflow on the grid")
    else:
        first = np.zeros((ilc.grid.num_points, n))
    _dry_run(ilc, n)
    summary = _initial_summary(settings)
    text = settings_text(settings)
    writing = False
    lock = lock_folder(folder)  # makes the folder; on release, removes what it made
    try:  # if nothing else is left, as after a failed init
        _check_init_target(folder, args.force)  # again, now that it is ours
        writing = True
        if args.force:
            _remove_written(folder)
        write_file(folder / SETTINGS_FILE, lambda s: s.write(text.encode()))
        write_state(folder, 0, ilc.initial_state(first), summary)
        sync_summary(folder, summary)
    except BaseException:
        if writing:  # what this init wrote (the lock keeps any other init out)
            _remove_written(folder)
        lock.release(discard=True)
        raise
    lock.release()
    return f"learn: {folder} ready ({n} channel(s): {', '.join(channels)})"


def _check_trial_period(period: float, label: str) -> float:
    """A trial's length T_i in the range Td may have (a subnormal T made the
    stretch factor Td / T infinite: an index overflow, a traceback)."""
    if not (np.isfinite(period) and MIN_PERIOD_S <= period <= MAX_PERIOD_S):
        raise LearnError(
            f"{label} must be between {MIN_PERIOD_S:g} and {MAX_PERIOD_S:g} s, "
            f"got {period}"
        )
    return period


def play(args) -> str:
    settings = read_settings(args.folder)
    _, state, summary = read_state(args.folder, settings)
    period = _check_trial_period(args.period_s, "--period-s")
    ilc = settings.make_ilc()
    if args.rate_hz is None:  # the grid step scaled to T: the grid's own points
        count = ilc.grid.num_intervals
    else:
        if not np.isfinite(args.rate_hz) or args.rate_hz <= 0:
            raise LearnError(f"--rate-hz must be positive, got {args.rate_hz}")
        rows = period * args.rate_hz
        if rows > MAX_ROWS:
            raise LearnError("--rate-hz gives more than ten million rows")
        count = max(1, int(np.ceil(rows - 1e-9)))
    n = len(settings.channels)
    check_memory(
        (count + 1) * (n + 1) * WORK_BYTES_PER_CELL,
        f"the signal ({count + 1:,} rows x {n} channel(s))",
    )
    out = output_target(args.out, args.folder, args.force)
    repair_summary(args.folder, settings, summary)
    times = np.linspace(0.0, period, count + 1)  # the last row at exactly T
    values = _playable(ilc, state, times)
    if values is None:
        raise LearnError(f"the signal for T = {period} s is not finite")
    write_series(out, times, values, settings.channels)
    return f"learn: {args.out} ({count + 1} rows, T = {period} s)"


def add(args) -> str:
    read_settings(args.folder)  # a learning folder, before its lock is taken
    lock = lock_folder(args.folder)
    try:
        return _add(args, read_settings(args.folder))  # the settings, locked
    finally:
        lock.release()


def _add(args, settings: LearningSettings) -> str:
    folder = args.folder
    identification: dict = {}
    index, state, summary = read_state(folder, settings, identification=identification)
    times, values, data = read_series(args.trial, settings.channels)
    digest = hashlib.sha256(data).hexdigest()
    del data
    records = summary["iterations"]
    if records and records[-1].get("trial_sha256") == digest and not args.force:
        raise LearnError(
            f"{args.trial} is the trial added last (the same file); add it again "
            "with --force"
        )
    period = _check_trial_period(float(times[-1]), f"{args.trial}: its length")
    ilc = settings.make_ilc()
    try:
        with np.errstate(all="ignore"):  # overflow: refused below, by its result
            kept = identification_after(
                ilc, state, identification, times, values, period
            )
            new_state = ilc.update(state, times, values, period)  # eq. (23)
            metrics = error_metrics(values[:, 0] if values.shape[1] == 1 else values)
    except ValueError as error:
        raise LearnError(f"{args.trial}: {error}") from None
    if not (
        _finite_state(new_state)
        and all(map(math.isfinite, metrics.values()))
        and _playable(ilc, new_state, ilc.grid.points) is not None
    ):
        raise LearnError(
            f"{args.trial}: its values (largest {np.max(np.abs(values)):.3g}) are too "
            "large: the next signal or its error metrics would not be finite"
        )
    record = {"iteration": len(records) + 1, "period": period, **metrics}
    record["trial_sha256"] = digest
    new_summary = {**summary, "iterations": [*records, record]}
    summary_text(new_summary)  # JSON-safe, before anything is written
    write_state(folder, index + 1, new_state, new_summary, kept)  # the commit
    sync_summary(folder, new_summary)
    return (
        f"learn: iteration {record['iteration']} added (T = {period:.6g} s, "
        f"max_error {record['max_error']:.4g}); next: scilc learn play {folder} "
        "--period-s T --out FILE.csv"
    )


def undo(args) -> str:
    read_settings(args.folder)  # a learning folder, before its lock is taken
    lock = lock_folder(args.folder)
    try:
        settings = read_settings(args.folder)
        index, _, _ = read_state(args.folder, settings)
        if index == 0:
            raise LearnError(f"{args.folder} has no trial to undo")
        _, _, summary = read_state(args.folder, settings, below=index)
        try:
            state_path(args.folder, index).unlink()
        except OSError as error:
            raise LearnError(
                f"cannot remove {state_path(args.folder, index)} ({reason(error)})"
            ) from None
        sync_summary(args.folder, summary)
    finally:
        lock.release()
    return f"learn: iteration {index} undone; {len(summary['iterations'])} remain"


def show(args) -> str:
    settings = read_settings(args.folder)
    _, state, summary = read_state(args.folder, settings)
    repair_summary(args.folder, settings, summary)
    records = summary["iterations"]
    ilc = settings.ilc
    lines = [
        f"{args.folder}: {len(records)} iteration(s); method {ilc.method}, "
        f"law {ilc.law_name}, Td {settings.desired_period_s} s, "
        f"channels {', '.join(settings.channels)}",
        f"learning rates {ilc.learning_rates} (m = {ilc.memory_m})",
    ]
    if ilc.pace_basis != "none":
        lines.append(f"pace basis {ilc.pace_basis} (ridge {ilc.pace_ridge:g})")
    for record in records[-3:]:
        lines.append(
            f"  iteration {record['iteration']}: T = {record['period']:.6g} s, "
            f"max_error {record['max_error']:.4g}, rms_error {record['rms_error']:.4g}"
        )
    if settings.impulse_response is not None:
        taps = len(settings.impulse_response[0])
        own = "; ".join(
            f"{f.name.replace('_', ' ')} {getattr(ilc.law, f.name):g}"
            for f in dataclasses.fields(ilc.law)
        )
        lines.append(f"model: an impulse response of {taps} taps per channel; {own}")
    bound = summary.get("bound_24")
    lines.append(
        f"bound (24): {bound:.4g}" if bound is not None
        else "bound (24): give C B at init (--cb) to compute it"
    )  # fmt: skip
    return "\n".join(lines)
