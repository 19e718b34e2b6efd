"""Files a user names, read with bounds: a regular file, of a bounded size (no Drake).

    text = read_user_file(path, "scenario file", max_bytes=1_000_000)

A FIFO, a device (``/dev/zero``), a socket or a folder is refused before
anything is read from it, in one line saying what it is: the file is opened
without blocking (``O_NONBLOCK``: opening a FIFO does not wait for a writer)
and checked with ``fstat`` on the opened descriptor, so what is checked is
what is read. A file larger than ``max_bytes`` is refused before it is read.
Every refusal is an :class:`~scilc_drake.core.errors.InputError`.
"""

import os
import stat
from pathlib import Path
from typing import Literal, overload

from scilc_drake.core.errors import InputError

KINDS = (
    (stat.S_ISDIR, "a folder"),
    (stat.S_ISFIFO, "a FIFO (named pipe)"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
    (stat.S_ISLNK, "a symbolic link"),  # an lstat's mode
)


def file_kind(mode: int) -> str:
    """What a ``st_mode`` is, in words ('a regular file', 'a folder', ...)."""
    if stat.S_ISREG(mode):
        return "a regular file"
    for test, name in KINDS:
        if test(mode):
            return name
    return "not a regular file"


def describe_path(path: Path | str) -> str | None:
    """What is at ``path`` when it is not a regular file ('a folder', ...);
    None for a regular file or nothing at all (``os.stat``: nothing is opened)."""
    try:
        mode = os.stat(path).st_mode
    except (OSError, ValueError):
        return None
    return None if stat.S_ISREG(mode) else file_kind(mode)


def megabytes(size: int) -> str:
    return f"{size / 1e6:.3g} MB"


@overload
def read_user_file(
    path: Path | str, what: str, max_bytes: int, *, binary: Literal[False] = False
) -> str: ...
@overload
def read_user_file(
    path: Path | str, what: str, max_bytes: int, *, binary: Literal[True]
) -> bytes: ...


def read_user_file(
    path: Path | str, what: str, max_bytes: int, *, binary: bool = False
) -> str | bytes:
    """The contents of the regular file ``path`` (UTF-8 text unless ``binary``).

    Args:
        what: how messages name the file ('scenario file', 'desired_output_csv').
        max_bytes: the largest file read (its size is checked before reading).

    Raises:
        InputError: one line: not found, not a regular file (what it is),
            unreadable, larger than ``max_bytes``, not UTF-8 text.
    """
    path = Path(path)
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0)
    try:
        descriptor = os.open(path, flags)
    except FileNotFoundError:
        raise InputError(f"{what} not found: {path}") from None
    except OSError as error:
        kind = describe_path(path)
        if kind is not None:
            raise InputError(f"{what} {path} is {kind}, not a file") from None
        reason = error.strerror or str(error)
        raise InputError(f"cannot read {what} {path}: {reason}") from None
    except ValueError as error:  # an embedded NUL
        raise InputError(f"cannot read {what} {path!r}: {error}") from None
    try:
        status = os.fstat(descriptor)
        if not stat.S_ISREG(status.st_mode):
            raise InputError(
                f"{what} {path} is {file_kind(status.st_mode)}, not a file"
            )
        if status.st_size > max_bytes:
            raise InputError(
                f"{what} {path} is {status.st_size:,} bytes; at most "
                f"{max_bytes:,} ({megabytes(max_bytes)}) are read"
            )
        chunks, size = [], 0
        while size <= max_bytes:  # a file growing while it is read stays bounded
            chunk = os.read(descriptor, max_bytes + 1 - size)
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
    except OSError as error:
        reason = error.strerror or str(error)
        raise InputError(f"cannot read {what} {path}: {reason}") from None
    finally:
        os.close(descriptor)
    if size > max_bytes:
        raise InputError(
            f"{what} {path} grew past {megabytes(max_bytes)} while it was read"
        )
    data = b"".join(chunks)
    if binary:
        return data
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        raise InputError(f"{what} {path} is not UTF-8 text") from None


__all__ = ["describe_path", "file_kind", "read_user_file"]


# What a run may ask of the machine's memory (scenarios and scilc learn check
# their arrays against it before allocating them).
MEMORY_FRACTION = 0.5


def physical_memory_bytes() -> float:
    """This machine's physical memory (bytes); 8 GiB where it cannot be read."""
    try:
        return float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):  # not POSIX: assume 8 GiB
        return 8.0 * 2**30
