"""The one exception class of bad input; imports nothing.

Every check of what a user gave (options, scenario fields, files read back,
output folders) raises :class:`InputError` or a subclass; the command lines
turn exactly these into one line on stderr and exit status 2. Any other
exception is a bug in scilc and is reported as one (a traceback, exit 3).
``InputError`` is a ``ValueError``, so code that calls the library and
catches ``ValueError`` keeps working.
"""


class InputError(ValueError):
    """A mistake in what the user gave: reported in one line, exit status 2."""


class ConfigError(InputError):
    """A configuration field that is wrong (its message names ``BLOCK.FIELD``)."""
