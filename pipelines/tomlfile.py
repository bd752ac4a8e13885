"""Reading a user's TOML file (trajectory, sweep or workspace file) with one-line errors.

One reader, so every such file fails the same way: a missing file, a file that is not UTF-8 text,
a TOML syntax error (tomllib's message gives the line and column) or a read error each become one
:class:`~pipelines.errors.UserError` (or the subclass the caller names) that starts with the path.
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from .errors import UserError


def read_toml(path: Path, what: str, error: type[UserError] = UserError) -> dict[str, Any]:
    """The TOML document in ``path``.  ``what`` names the kind of file in the "no such ... file"
    message (``sweep``, ``trajectory``, ...); failures raise ``error`` (a UserError subclass)."""
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise error(f"{path}: no such {what} file") from None
    except tomllib.TOMLDecodeError as exc:      # "... (at line L, column C)"
        raise error(f"{path}: not valid TOML ({exc})") from None
    except UnicodeDecodeError as exc:           # tomllib decodes the bytes as UTF-8
        raise error(f"{path}: not valid TOML (not UTF-8 text: {exc})") from None
    except OSError as exc:                      # a directory, no permission, an I/O error
        raise error(f"{path}: cannot read ({exc.strerror or exc})") from None
