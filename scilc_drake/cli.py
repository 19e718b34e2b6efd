"""The ``scilc`` command line: ``scilc sim1``, ``scilc sim2``, ``scilc reproduce``.

Bad input gets one line on stderr and exit status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

EXIT_BAD_INPUT = 2


class UsageError(Exception):
    """A mistake in what the user asked for: reported in one line, exit 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, not argparse's usage block
        raise UsageError(message)


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def _integer(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None


def _writable_folder(path: Path) -> Path:
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise UsageError(
            f"cannot create output folder {path}: {error.strerror}"
        ) from None
    if not os.access(path, os.W_OK | os.X_OK):
        raise UsageError(f"output folder {path} is not writable")
    return path


def _add_common(parser: argparse.ArgumentParser, default_out: str, iterations: int):
    parser.add_argument(
        "--method", choices=["stretch", "zero-fill"], default="stretch",
        help="alignment of trials of varying length (default: stretch, the paper's)",
    )  # fmt: skip
    parser.add_argument(
        "--variation", choices=["speed", "truncation"], default="speed",
        help="how an iteration varies: another pace, or cut short / run long",
    )  # fmt: skip
    parser.add_argument(
        "--iterations", type=_positive_int, default=iterations,
        help=f"number of trials (default: {iterations})",
    )  # fmt: skip
    parser.add_argument("--seed", type=_integer, default=0, help="seed (default: 0)")
    parser.add_argument(
        "--out", type=Path, default=Path(default_out),
        help=f"output folder (default: {default_out})",
    )  # fmt: skip
    parser.add_argument("--quiet", action="store_true", help="no progress output")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="scilc", description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(
        dest="command", required=True, parser_class=_Parser
    )
    sim1 = commands.add_parser("sim1", help="Simulation I: the scalar nonlinear system")
    _add_common(sim1, "results/sim1", 60)
    sim2 = commands.add_parser(
        "sim2", help="Simulation II: the human-robot diagram (arm, human, ILC)"
    )
    sim2.add_argument(
        "--law", choices=["impedance-inverse", "eq27"], default="impedance-inverse",
        help="learning law (default: impedance-inverse, the project's; eq27 is the paper's)",
    )  # fmt: skip
    sim2.add_argument(
        "--periods", choices=["table1", "gaussian"], default="table1",
        help="period schedule (default: table1; gaussian draws N(10 s, 0.5 s))",
    )  # fmt: skip
    sim2.add_argument("--meshcat", action="store_true", help="draw live in Meshcat")
    sim2.add_argument(
        "--record", type=Path, metavar="FILE.html",
        help="save the run as a self-contained Meshcat HTML recording",
    )  # fmt: skip
    _add_common(sim2, "results/sim2", 30)
    reproduce = commands.add_parser(
        "reproduce", help="every run of the paper, its figures, Table I and report.md"
    )
    reproduce.add_argument(
        "--out",
        type=Path,
        default=Path("results"),
        help="output folder (default: results)",
    )
    reproduce.add_argument(
        "--sim1-iterations", type=_positive_int, default=60,
        help="iterations of each Simulation I run (default: 60)",
    )  # fmt: skip
    reproduce.add_argument(
        "--sim2-iterations", type=_positive_int, default=30,
        help="iterations of each Simulation II run (default: 30)",
    )  # fmt: skip
    reproduce.add_argument("--quiet", action="store_true", help="no progress output")
    return parser


class _Progress:
    """A tqdm bar over iterations on stderr, with the latest errors."""

    def __init__(self, total: int, quiet: bool, label: str):
        self._bar = None
        if not quiet:
            from tqdm import tqdm

            self._bar = tqdm(total=total, desc=label, unit="it", file=sys.stderr)

    def __call__(self, record: dict) -> None:
        if self._bar is None:
            return
        postfix = {"max_error": f"{record['max_error']:.3g}"}
        if "max_force" in record:
            postfix["max_force"] = f"{record['max_force']:.3g}"
        self._bar.set_postfix(postfix, refresh=False)
        self._bar.update(1)

    def step(self, label: str) -> None:
        """One unit of work done, named ``label``."""
        if self._bar is not None:
            self._bar.set_postfix_str(label, refresh=False)
            self._bar.update(1)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


def _run_sim1(args) -> int:
    from scilc_drake.results import write_json, write_npz
    from scilc_drake.sim1 import Sim1Settings, run_sim1

    settings = Sim1Settings(
        method=args.method,
        variation=args.variation,
        iterations=args.iterations,
        seed=args.seed,
    )
    out = _writable_folder(args.out)
    progress = _Progress(settings.iterations, args.quiet, "sim1")
    try:
        summary, trajectories = run_sim1(settings, progress=progress)
    finally:
        progress.close()
    write_npz(out / "trajectories.npz", trajectories)
    write_json(out / "summary.json", summary)
    if not args.quiet:
        last = summary["iterations"][-1]
        print(
            f"sim1 {settings.method}/{settings.variation}: iteration "
            f"{last['iteration']} max_error {last['max_error']:.4g} -> {out}"
        )
    return 0


def _start_meshcat():
    from pydrake.geometry import Meshcat, MeshcatParams

    return Meshcat(MeshcatParams(port=0, host="localhost"))


def _run_sim2(args) -> int:
    from scilc_drake.results import write_json, write_npz
    from scilc_drake.sim2 import Sim2Settings, run_sim2

    settings = Sim2Settings(
        law=args.law,
        method=args.method,
        variation=args.variation,
        periods=args.periods,
        iterations=args.iterations,
        seed=args.seed,
    )
    out = _writable_folder(args.out)
    if args.record is not None:
        _writable_folder(args.record.parent if str(args.record.parent) else Path("."))
        if args.record.suffix.lower() != ".html":
            raise UsageError(f"--record needs an .html file name, got {args.record}")
    meshcat = _start_meshcat() if args.meshcat else None
    on_trial = None
    if meshcat is not None:
        from scilc_drake.visualization import draw_desired_path, draw_trial_paths

        print(f"Meshcat: {meshcat.web_url()}", file=sys.stderr)
        draw_desired_path(meshcat, settings.human_path, settings.desired_period_s)

        def on_trial(trial, X, parts):
            draw_trial_paths(meshcat, "paths/latest", trial.values("reference"), X)

    progress = _Progress(settings.iterations, args.quiet, "sim2")
    try:
        summary, trajectories = run_sim2(
            settings, progress=progress, meshcat=meshcat, on_trial=on_trial
        )
    finally:
        progress.close()
    write_npz(out / "trajectories.npz", trajectories)
    write_json(out / "summary.json", summary)
    if args.record is not None:
        from scilc_drake.visualization import record_run

        record_run(meshcat or _start_meshcat(), settings, trajectories, args.record)
    if not args.quiet:
        last = summary["iterations"][-1]
        print(
            f"sim2 {settings.law}/{settings.method}/{settings.variation}: iteration "
            f"{last['iteration']} max_error {last['max_error']:.4g} m, "
            f"max_force {last['max_force']:.4g} N -> {out}"
        )
    return 0


def _run_reproduce(args) -> int:
    import time

    from scilc_drake.reproduce import paper_runs, reproduce

    out = _writable_folder(args.out)
    started = time.perf_counter()
    progress = _Progress(len(paper_runs()), args.quiet, "reproduce")

    try:
        reproduce(
            out, args.sim1_iterations, args.sim2_iterations, progress=progress.step
        )
    finally:
        progress.close()
    if not args.quiet:
        print(f"reproduce: {time.perf_counter() - started:.1f} s -> {out}/report.md")
    return 0


def main(argv: list[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
        if getattr(args, "quiet", False):
            import logging

            logging.getLogger("drake").setLevel(logging.WARNING)  # errors only
        handlers = {"sim1": _run_sim1, "sim2": _run_sim2, "reproduce": _run_reproduce}
        return handlers[args.command](args)
    except UsageError as error:
        print(f"scilc: error: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except ValueError as error:  # invalid settings found by the library
        print(f"scilc: error: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("scilc: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
