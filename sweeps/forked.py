"""A function run in a forked child process while this one goes on: the second core of a small study.

A study small enough to run without Dask (:data:`sweeps.cluster.IN_PROCESS_STEPS`) still has two
jobs besides its cases that need no result of this process's next step: the cross-check's FMU
co-simulations (while the kernel runs the cases) and the PNG charts (while the table and the report
are written).  :func:`start` forks a child that inherits everything in memory (no pickling of the
study or the FMU's bytes, no interpreter start, no re-import) and sends back only the result, pickled
through a pipe.

Forking is used only where it is safe and cheap: Linux (``os.fork``; not macOS, whose system libraries
a forked child may not use) and a process that runs no other thread (a Dask client's event loop, a
thread pool: a lock held by another thread at the fork would stay held in the child).  Elsewhere
:func:`start` returns None and the caller runs the function itself.  The child never runs this
process's exit handlers or ``finally`` blocks (it leaves with ``os._exit``): a lock file or a
worker's files stay the parent's to remove.
"""

from __future__ import annotations

import os
import pickle
import signal
import sys
import threading
from collections.abc import Callable
from typing import Any


class ChildFailed(RuntimeError):
    """The child process ended without a result (killed by a signal, out of memory)."""


class Forked:
    """A function running in a forked child; :meth:`result` waits for it and returns its value or
    raises its exception.  Use :meth:`cancel` (or ``with``) to end a child whose result is not wanted."""

    def __init__(self, pid: int, read_fd: int, what: str):
        self.pid, self._fd, self.what = pid, read_fd, what
        self._done = False

    def result(self) -> Any:
        if self._done:
            raise RuntimeError(f"the result of {self.what} was already taken")
        self._done = True
        chunks = []
        try:
            with os.fdopen(self._fd, "rb") as pipe:
                while chunk := pipe.read(1 << 16):
                    chunks.append(chunk)
        finally:
            _, status = os.waitpid(self.pid, 0)
        if not chunks:
            how = (f"killed by signal {os.WTERMSIG(status)}" if os.WIFSIGNALED(status)
                   else f"exit status {os.waitstatus_to_exitcode(status)}")
            raise ChildFailed(f"the process of {self.what} ended without a result ({how})")
        ok, value = pickle.loads(b"".join(chunks))
        if ok:
            return value
        raise value

    def cancel(self) -> None:
        """Kill the child (if it still runs) and reap it."""
        if self._done:
            return
        self._done = True
        try:
            os.kill(self.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        os.close(self._fd)
        os.waitpid(self.pid, 0)

    def __enter__(self) -> Forked:
        return self

    def __exit__(self, *exc: object) -> None:
        self.cancel()


def can_fork() -> bool:
    """True where :func:`start` forks: Linux (macOS has ``os.fork``, but its system libraries are not
    safe in a forked child without exec: Python's multiprocessing spawns there) and a process that
    runs no other thread."""
    return hasattr(os, "fork") and sys.platform.startswith("linux") and threading.active_count() == 1


def start(fn: Callable[..., Any], *args: Any, what: str = "a background job") -> Forked | None:
    """``fn(*args)`` in a forked child, or None where :func:`can_fork` is False (run it yourself).
    ``what`` names the job in the error of a child that died."""
    if not can_fork():
        return None
    sys.stdout.flush()
    sys.stderr.flush()
    read_fd, write_fd = os.pipe()
    pid = os.fork()
    if pid == 0:                     # the child: compute, send, leave without the parent's exit handlers
        code = 0
        try:
            os.close(read_fd)
            signal.signal(signal.SIGINT, signal.SIG_IGN)   # Ctrl-C is the parent's to handle (it kills us)
            try:
                payload = (True, fn(*args))
            except BaseException as exc:  # noqa: BLE001 -- every failure goes back to the parent
                payload = (False, exc)
            try:
                data = pickle.dumps(payload)
            except Exception as exc:  # noqa: BLE001 -- an unpicklable exception: its text
                data = pickle.dumps((False, RuntimeError(f"{type(exc).__name__}: {exc}")))
            with os.fdopen(write_fd, "wb") as pipe:
                pipe.write(data)
        except BaseException:  # noqa: BLE001 -- a broken pipe (the parent is gone): nothing to tell
            code = 1
        finally:
            os._exit(code)
    os.close(write_fd)
    return Forked(pid, read_fd, what)
