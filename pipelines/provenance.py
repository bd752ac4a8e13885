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


_GIT_REV = ("rev-parse", "HEAD")
_GIT_STATUS = ("status", "--porcelain", "--untracked-files=no")
#: Revisions being found (:func:`start_project_revision`): {repo: (the pid that started them, its 2 gits)}.
_PENDING: dict[Path, tuple[int, Any, Any]] = {}


def start_project_revision(repo: Path = PROJECT_ROOT) -> None:
    """Start the two ``git`` commands of :func:`project_revision` now, in the background: a command
    that needs the revision at its end (a study's table) does not wait for them then (5-10 ms), and
    they run on a core that is idle while the command starts.  Nothing happens where git is missing."""
    repo = Path(repo)
    if repo in _PENDING:
        return
    try:
        procs = [subprocess.Popen(["git", "-C", str(repo), *args], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                                  stdin=subprocess.DEVNULL, text=True) for args in (_GIT_REV, _GIT_STATUS)]
    except OSError:
        return
    _PENDING[repo] = (os.getpid(), *procs)


def _git(repo: Path, args: tuple[str, ...], started: Any) -> tuple[int, str]:
    """(exit status, output) of ``git -C repo args``: the process ``started`` for it, else a new one."""
    if started is not None:
        try:
            out, _ = started.communicate(timeout=10)
            return started.returncode, out
        except subprocess.TimeoutExpired:
            started.kill()
            started.communicate()
            raise
    done = subprocess.run(["git", "-C", str(repo), *args], capture_output=True, text=True, timeout=10)
    return done.returncode, done.stdout


def project_revision(repo: Path = PROJECT_ROOT) -> dict[str, Any]:
    """The stewart-fmu checkout that ran: ``revision`` (git commit, or "unknown" outside a git
    checkout or without git) and ``dirty`` (tracked files modified; None if unknown).  Uses the git
    commands :func:`start_project_revision` started, if this process started them."""
    repo = Path(repo)
    pid, *started = _PENDING.pop(repo, (None, None, None))
    if pid != os.getpid():            # started by the process this one was forked from: not ours to wait for
        started = [None, None]
    try:
        code, rev = _git(repo, _GIT_REV, started[0])
        if code != 0:
            if started[1] is not None:
                _git(repo, _GIT_STATUS, started[1])      # reaped
            return {"revision": "unknown", "dirty": None}
        code, status = _git(repo, _GIT_STATUS, started[1])
    except (OSError, subprocess.SubprocessError):
        return {"revision": "unknown", "dirty": None}
    return {"revision": rev.strip(), "dirty": bool(status.strip()) if code == 0 else None}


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
