"""What the command lines share; imports no Drake.

Both (`scilc`, `scilc learn`): the exit statuses, the one-line errors and the
parser class that makes them. `scilc`'s handlers: the output checks made
before a run, the run folder's figure and the progress bar."""

import argparse
import sys
from pathlib import Path

from scilc_drake.core.errors import InputError

EXIT_DIVERGED = 1
EXIT_BAD_INPUT = 2
EXIT_INTERNAL = 3  # an exception that is not bad input: a bug, with its traceback


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where the process is, as a Ctrl-C is: every file being
    written is removed or finished, a run keeps its finished iterations."""


def raise_terminated(signum, frame):
    """The SIGTERM handler of the command line (:class:`Terminated`)."""
    raise Terminated()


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
    import traceback

    traceback.print_exc()
    print(
        f"{prog}: internal error (a bug in scilc, not in what you gave; the "
        "traceback above says where)",
        file=sys.stderr,
    )
    return EXIT_INTERNAL


def writable_folder(path: Path) -> Path:
    """An output folder the command may write (checked; made only by its lock)."""
    from scilc_drake.core.results import check_writable_folder

    return check_writable_folder(path)


def writable_file(
    path: Path, option: str, force: bool, allowed=None, suffix: str | None = None
) -> Path:
    """Where ``option``'s file goes, checked before the run (see
    :func:`scilc_drake.core.results.check_output_file`)."""
    from scilc_drake.core.results import check_output_file

    return check_output_file(path, option, force, allowed, suffix)


class Progress:
    """A tqdm bar over iterations on stderr, with the latest errors.

    When stderr is not a terminal (a log file, a pipe), one plain line per
    unit instead: a bar's carriage-return redraws would flood the log.
    """

    def __init__(
        self, total: int, quiet: bool, label: str, initial: int = 0, unit: str = "it"
    ):
        self._bar = None
        self._options = (
            None if quiet else dict(total=total, initial=initial, desc=label, unit=unit)
        )
        self._lines = not quiet and not sys.stderr.isatty()
        self._label, self._total, self._done = label, total, initial

    def _line(self, text: str) -> None:
        self._done += 1
        print(f"{self._label}: {self._done}/{self._total} {text}", file=sys.stderr)

    def _ensure_bar(self) -> None:
        # Opened at the first finished unit, so a run refused before its first
        # trial (bad input) prints nothing but its error line.
        if self._bar is None and self._options is not None and not self._lines:
            from tqdm import tqdm

            self._bar = tqdm(file=sys.stderr, **self._options)

    def __call__(self, record: dict) -> None:
        postfix = {"max_error": f"{record['max_error']:.3g}"}
        if "max_force" in record:
            postfix["max_force"] = f"{record['max_force']:.3g}"
        if self._lines:
            self._line(" ".join(f"{k}={v}" for k, v in postfix.items()))
            return
        self._ensure_bar()
        if self._bar is None:
            return
        self._bar.set_postfix(postfix, refresh=False)
        self._bar.update(1)

    def step(self, label: str) -> None:
        """One unit of work done, named ``label``."""
        if self._lines:
            self._line(label)
            return
        self._ensure_bar()
        if self._bar is not None:
            self._bar.set_postfix_str(label, refresh=False)
            self._bar.update(1)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
