"""Where a log or a table came from: the project's git revision and the installed package versions.

One place for both facts, used by a run's summary and MCAP metadata (:mod:`pipelines.runner`) and by
a study's Parquet metadata (:mod:`sweeps.schema`).
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

#: The checkout this code runs from (a git work tree, or an installed copy without one).
PROJECT_ROOT = Path(__file__).resolve().parents[1]


def project_revision(repo: Path = PROJECT_ROOT) -> dict[str, Any]:
    """The stewart-fmu checkout that ran: ``revision`` (git commit, or "unknown" outside a git
    checkout or without git) and ``dirty`` (tracked files modified; None if unknown)."""
    try:
        rev = subprocess.run(["git", "-C", str(repo), "rev-parse", "HEAD"], capture_output=True, text=True,
                             timeout=10)
        if rev.returncode != 0:
            return {"revision": "unknown", "dirty": None}
        st = subprocess.run(["git", "-C", str(repo), "status", "--porcelain", "--untracked-files=no"],
                            capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return {"revision": "unknown", "dirty": None}
    return {"revision": rev.stdout.strip(), "dirty": bool(st.stdout.strip()) if st.returncode == 0 else None}


def _normalized(name: str) -> str:
    """A distribution name as the packaging specifications compare them (``Stewart_FMU`` ==
    ``stewart-fmu``: PEP 503)."""
    return re.sub(r"[-_.]+", "-", name).lower()


def package_versions(names: tuple[str, ...] | list[str]) -> dict[str, str]:
    """The installed version of each distribution in ``names`` ("-" where none is installed).

    Read from the names of the ``{name}-{version}.dist-info`` directories on ``sys.path`` (the
    layout the binary distribution format and PEP 376 fix; the first one on the path wins, as at
    import), not through ``importlib.metadata``: importing it (its email parser) and reading each
    METADATA file took 23 ms, 5 % of the payload example's whole command, for the same strings."""
    wanted = {_normalized(n) for n in names}
    found: dict[str, str] = {}
    for entry in sys.path:
        try:
            listing = os.listdir(entry or ".")
        except OSError:              # a zip file, a directory removed since
            continue
        for item in listing:
            if not item.endswith(".dist-info"):
                continue
            name, sep, version = item[:-len(".dist-info")].partition("-")
            key = _normalized(name)
            if sep and key in wanted and key not in found:
                found[key] = version
    return {n: found.get(_normalized(n), "-") for n in names}
