"""Temporary directories under $TMPDIR that outlive no process: each is named
``<prefix><pid>_<random>``, so a later command can remove those of processes that no longer run
(a SIGKILL or a crash in native code cannot clean up after itself)."""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path


def owned_prefix(prefix: str, pid: int | None = None) -> str:
    """The name prefix of ``pid``'s (default: this process's) directories of kind ``prefix``."""
    return f"{prefix}{os.getpid() if pid is None else pid}_"


def make_owned_dir(prefix: str) -> Path:
    """A new directory of kind ``prefix`` owned by this process."""
    return Path(tempfile.mkdtemp(prefix=owned_prefix(prefix)))


def pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:          # another user's process
        return True
    return True


def remove_stale(prefix: str, pid: int | None = None) -> int:
    """Remove the directories of kind ``prefix`` of processes that no longer run, or all of
    ``pid``'s.  Returns how many were removed."""
    removed = 0
    for path in Path(tempfile.gettempdir()).glob(f"{prefix}*_*"):
        owner = path.name[len(prefix):].split("_", 1)[0]
        if not owner.isdigit() or not path.is_dir():
            continue
        if (pid is not None and int(owner) == pid) or (pid is None and not pid_alive(int(owner))):
            shutil.rmtree(path, ignore_errors=True)
            removed += 1
    return removed
