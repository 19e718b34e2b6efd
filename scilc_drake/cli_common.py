"""What the command lines (`scilc`, `scilc learn`) share; imports no Drake."""

import argparse
from pathlib import Path

from scilc_drake.errors import InputError

EXIT_DIVERGED = 1
EXIT_BAD_INPUT = 2


class UsageError(InputError):
    """A mistake in what the user asked for: reported in one line, exit 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, not argparse's usage block
        raise UsageError(message)


def _path(text: str) -> Path:
    """A path option; an empty one is an error (Path('') would be the current folder)."""
    if not text.strip():
        raise argparse.ArgumentTypeError(f"needs a name, got {text!r}")
    return Path(text)
