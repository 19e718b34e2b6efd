"""What the command lines (`scilc`, `scilc learn`) share; imports no Drake."""

import argparse
from pathlib import Path

from scilc_drake.core.errors import InputError

EXIT_DIVERGED = 1
EXIT_BAD_INPUT = 2
EXIT_INTERNAL = 3  # an exception that is not bad input: a bug, with its traceback


class UsageError(InputError):
    """A mistake in what the user asked for: reported in one line, exit 2."""


class OneLineParser(argparse.ArgumentParser):
    """An argument parser whose errors are one line (a UsageError), not
    argparse's usage block: every scilc command's parser."""

    def error(self, message: str):  # one line, not argparse's usage block
        raise UsageError(message)


def path_argument(text: str) -> Path:
    """A path option; an empty one is an error (Path('') would be the current folder)."""
    if not text.strip():
        raise argparse.ArgumentTypeError(f"needs a name, got {text!r}")
    return Path(text)


def draw_run(out: Path) -> None:
    """The run folder's figure, run.png (a run without iterations has none)."""
    from scilc_drake.studies.plots import run_figure

    if (out / "summary.json").is_file():
        try:
            run_figure(out)
        except ValueError:  # no finished iteration to draw
            pass


def one_line(error: BaseException, limit: int = 500) -> str:
    """An error's message on one line, cut to ``limit`` characters."""
    text = " ".join(str(error).split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


def plain_text(text: str) -> str:
    """Docstring text for a terminal: RST roles and literals as plain words."""
    import re

    text = re.sub(r":[a-z]+:`~?([^`]+)`", lambda m: m.group(1).split(".")[-1], text)
    return text.replace("``", "")


def report_internal_error(prog: str) -> int:
    """An exception that is not bad input: its traceback, one line saying it is
    a bug in scilc, and :data:`EXIT_INTERNAL` (call it from an ``except``)."""
    import sys
    import traceback

    traceback.print_exc()
    print(
        f"{prog}: internal error (a bug in scilc, not in what you gave; the "
        "traceback above says where)",
        file=sys.stderr,
    )
    return EXIT_INTERNAL
