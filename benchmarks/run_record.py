"""What every benchmark script shares for its ``--json FILE``: the run's record
(command line, date, machine, versions) beside the figures it measured, and
its command line's checks (bad input: one line on stderr, exit 2).

The docs render their benchmark tables and the numbers their prose quotes
from these files (docs/scilc_benchmarks.py), so nothing there is typed by
hand.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import subprocess
import sys
from importlib import metadata
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent


class Parser(argparse.ArgumentParser):
    """argparse, but a bad argument is one line on stderr (no usage block)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message}\n")


def at_least(lowest: int):
    """An argparse type: an integer >= ``lowest``."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
        if value < lowest:
            raise argparse.ArgumentTypeError(f"must be >= {lowest}, got {value}")
        return value

    return parse


def add_json_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--json",
        type=Path,
        metavar="FILE",
        help="also write what was measured, with the run's command line, date, "
        "machine and versions, to FILE (the docs render from "
        "docs/data/benchmarks/*.json)",
    )


def check_json_path(parser: argparse.ArgumentParser, path: Path | None) -> None:
    """Before a long run: --json's file must be writable (its folder is made)."""
    if path is None:
        return
    if path.is_dir():
        parser.error(f"--json {path}: is a folder, not a file")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        parser.error(f"--json {path}: cannot make its folder ({error.strerror})")
    if not os.access(path.parent, os.W_OK):
        parser.error(f"--json {path}: its folder is not writable")


def _version(package: str) -> str | None:
    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return None


def _commit() -> str | None:
    try:
        head = subprocess.run(
            ["git", "-C", str(REPO), "rev-parse", "HEAD"],
            capture_output=True, text=True, check=True,
        ).stdout.strip()  # fmt: skip
        dirty = subprocess.run(
            # the code's changes (not the docs: the JSON a run is rewriting)
            ["git", "-C", str(REPO), "status", "--porcelain", "--untracked-files=no",
             "--", ".", ":(exclude)docs"],
            capture_output=True, text=True, check=True,
        ).stdout.strip()  # fmt: skip
    except (OSError, subprocess.CalledProcessError):
        return None
    return head + ("+changes" if dirty else "")


def run_record(script: str) -> dict:
    """The run: its command line, date (UTC), machine and versions."""
    return {
        "script": f"benchmarks/{Path(script).name}",
        "command": " ".join(
            ["python", f"benchmarks/{Path(script).name}", *sys.argv[1:]]
        ),
        "argv": sys.argv[1:],
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "cores": os.cpu_count(),
        "machine": platform.machine(),
        "python": platform.python_version(),
        "drake": _version("drake"),
        "numpy": _version("numpy"),
        "scipy": _version("scipy"),
        "commit": _commit(),
    }


def write_json(path: Path | None, script: str, figures: dict) -> None:
    """Write ``{"run": run_record(script), **figures}`` to ``path`` (atomically)."""
    if path is None:
        return
    from scilc_drake.core.results import write_text

    write_text(
        path, json.dumps({"run": run_record(script), **figures}, indent=2) + "\n"
    )
    print(f"-> {path}")
