"""The programs `stewart` runs come from its own install, never from PATH.

The rerun viewer and CLI is the binary the rerun-sdk wheel ships (``rerun_cli/rerun``), the very
version the logs are written with: a ``rerun`` found on PATH may be another version (or a wrapper
script -- with pyenv a shim -- that runs the binary as its child, out of reach of the death signal
:mod:`pipelines.screenshot` gives the viewer).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from .errors import UserError


def rerun_exe() -> str:
    """The path of the rerun binary of the installed rerun-sdk; UserError if the install lacks it."""
    try:
        import rerun_cli
    except ImportError:
        raise UserError("rerun-sdk is not installed (its rerun viewer is needed): pip install -e .") from None
    exe = Path(rerun_cli.__file__).parent / ("rerun.exe" if sys.platform == "win32" else "rerun")
    if not (exe.is_file() and os.access(exe, os.X_OK)):
        raise UserError(f"the rerun-sdk install has no rerun binary at {exe}: reinstall rerun-sdk")
    return str(exe)
