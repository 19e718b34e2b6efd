"""The ``scilc`` study commands: reproduce, robustness, sweep.

Each runs a study's cells on the Dask engine (local workers or
``--scheduler``) with a progress bar over its cells; the options they share
(``--only``, ``--workers``, ``--scheduler`` and its certificates) are checked
here before anything runs. Each handler takes the parsed options and returns
the exit status.
"""

import sys
import time
from pathlib import Path

from scilc_drake.app.cli_common import Progress, UsageError, writable_folder


def _only(args) -> dict[str, list[str]]:
    """--only AXIS=VALUE[,VALUE] options as {axis: [value texts]}."""
    only: dict[str, list[str]] = {}
    for given in args.only or []:
        axis, equals, values = given.partition("=")
        axis = axis.strip()
        if not equals or not axis or not values.strip():
            raise UsageError(f"--only needs AXIS=VALUE[,VALUE...], got {given!r}")
        if axis in only:
            raise UsageError(f"--only {axis}=... is given twice; list its values once")
        only[axis] = [values]
    return only


def _engine(args) -> dict:
    """The engine's options (workers, scheduler, its certificates), checked."""
    if args.workers is not None and args.scheduler is not None:
        raise UsageError("give --workers or --scheduler, not both")
    certificates = (args.scheduler_ca, args.scheduler_cert, args.scheduler_key)
    security = None
    if any(path is not None for path in certificates):
        from scilc_drake.studies.engine import scheduler_security

        if args.scheduler is None:
            raise UsageError("--scheduler-ca/-cert/-key are for a --scheduler")
        security = scheduler_security(*certificates)
    return {"workers": args.workers, "scheduler": args.scheduler, "security": security}


def _run_study(args, out: Path, label: str, run) -> dict:
    """Run a study command: ``run(progress=..., on_start=...)``; a progress
    bar over its cells (those finished before counted)."""
    progress = None

    def on_start(done: int, todo: int) -> None:
        nonlocal progress
        if not args.quiet and label == "sweep":
            print(
                f"sweep: {done + todo} cells, {done} already done in {out}, "
                f"{todo} to run",
                file=sys.stderr,
            )
        progress = Progress(done + todo, args.quiet, label, initial=done, unit="cell")

    try:
        result = run(progress=lambda name: progress.step(name), on_start=on_start)
    finally:
        if progress is not None:
            progress.close()
    if not args.quiet and result.get("damaged"):
        print(
            f"{label}: ran again {len(result['damaged'])} damaged cell file(s) "
            f"(first: {result['damaged'][0]})",
            file=sys.stderr,
        )
    return result


def run_robustness(args) -> int:
    from scilc_drake.studies import robustness as study

    if args.resume and args.force:
        raise UsageError("give --resume (keep the finished runs) or --force, not both")
    engine, only = _engine(args), _only(args)
    out = writable_folder(args.out)
    started = time.perf_counter()
    _run_study(
        args,
        out,
        "robustness",
        lambda **hooks: study.robustness(
            out, force=args.force, resume=args.resume, only=only,
            iterations=args.iterations, **engine, **hooks,
        ),
    )  # fmt: skip
    if not args.quiet:
        print(
            f"robustness: {time.perf_counter() - started:.0f} s -> {out}/robustness.md"
        )
    return 0


def run_sweep(args) -> int:
    from scilc_drake.studies.sweep import load_spec, run_sweep

    engine, only = _engine(args), _only(args)
    spec = load_spec(args.spec).narrowed(None, args.iterations)
    cells = spec.narrowed(only)  # what runs; the tables hold all that finished
    out = writable_folder(args.out or Path("results/sweeps") / args.spec.stem)
    result = _run_study(
        args,
        out,
        "sweep",
        lambda **hooks: run_sweep(
            spec, out, force=args.force, only=cells, **engine, **hooks
        ),
    )
    report = (spec.report or {}).get("file", "report.md")
    if not args.quiet:
        print(
            f"sweep: ran {result['ran']} of {result['cells']} cells in "
            f"{result['wall_s']:.1f} s on {result['where']} -> {out}/{report}"
        )
    return 0


def run_reproduce(args) -> int:
    from scilc_drake.studies import reproduce as study

    if args.resume and args.force:
        raise UsageError("give --resume (keep the finished runs) or --force, not both")
    if args.iterations is not None and (args.sim1_iterations or args.sim2_iterations):
        raise UsageError(
            "give --iterations (every run) or --sim1-/--sim2-iterations, not both"
        )
    engine, only = _engine(args), _only(args)
    out = writable_folder(args.out)
    started = time.perf_counter()
    _run_study(
        args,
        out,
        "reproduce",
        lambda **hooks: study.reproduce(
            out, args.sim1_iterations, args.sim2_iterations, resume=args.resume,
            force=args.force, only=only, iterations=args.iterations, **engine,
            **hooks,
        ),
    )  # fmt: skip
    if not args.quiet:
        print(f"reproduce: {time.perf_counter() - started:.1f} s -> {out}/report.md")
    return 0
