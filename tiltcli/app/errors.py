"""The errors the commands raise for bad input (the CLI prints them as one line, exit 2)."""

from __future__ import annotations


class UsageError(ValueError):
    """Bad input detected outside the config schema: an option out of range, a conflicting
    pair, a file that is not what it should be. ``str(exc)`` is the one line the CLI prints
    after ``error:`` (exit code 2); a ``ValueError``, so the Python API raises it as one."""
