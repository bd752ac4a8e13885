"""Exceptions the runner raises for conditions a user can fix or must know about.

The CLI prints these as one-line messages (no traceback); anything else is a bug and keeps its
traceback.
"""

from __future__ import annotations


class UserError(Exception):
    """A mistake in the command line or an input file (exit code 2)."""


class TrajectoryError(UserError):
    """A trajectory cannot be built: bad option, bad file, bad value.

    The message names the file, line and column (CSV) or the option (CLI/TOML) at fault.
    """


class OutputError(UserError):
    """The output directory or a log file cannot be created or written."""


class FmuError(Exception):
    """The FMU cannot be built, loaded or stepped (exit code 1)."""
