"""SIGINT/SIGTERM as a flag: the one way the runner learns that it must stop, from the moment the
``stewart`` process starts (a Ctrl-C during its imports is kept, not a KeyboardInterrupt traceback)
until the run has finalised its logs.  No heavy imports here: :mod:`pipelines.cli` installs
:data:`EARLY` before it imports numpy.
"""

from __future__ import annotations

import os
import signal
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class StopFlag:
    """Set by SIGINT/SIGTERM; polled by the step loop.  Later signals are ignored: once stopping,
    the run finalises its logs whatever else arrives (a second Ctrl-C must not lose them)."""

    #: A second signal this soon after the first [s] is the same Ctrl-C arriving twice: the terminal
    #: signals the whole process group and ``stewart``'s waiting process forwards it to the worker.
    ECHO_S = 0.5

    def __init__(self) -> None:
        self.signal: int | None = None
        self._noted = False
        self._at = 0.0

    def __call__(self) -> bool:
        return self.signal is not None

    def _handle(self, signum, _frame) -> None:
        if self.signal is None:
            self.signal, self._at = signum, time.monotonic()
        elif not self._noted and time.monotonic() - self._at > self.ECHO_S:
            self._noted = True
            # os.write, not print: a handler may run in the middle of another print
            os.write(2, b"stewart: already stopping; finalising the logs (they stay complete up to the last step)\n")


#: The flag of the process's first moments (imports, option parsing, planning), installed by
#: :func:`install_early`; the run's own flag takes over what it holds (:func:`handling`).
EARLY = StopFlag()


def install_early() -> None:
    """Record SIGINT/SIGTERM in :data:`EARLY` from now on (main thread only)."""
    if threading.current_thread() is threading.main_thread():
        for s in STOP_SIGNALS:
            signal.signal(s, EARLY._handle)


def restore_defaults() -> None:
    """Back to Python's own handling (Ctrl-C raises KeyboardInterrupt, SIGTERM ends the process),
    for the commands that do not poll a flag; a signal :data:`EARLY` already holds is raised now."""
    if threading.current_thread() is not threading.main_thread():
        return
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    stop_if_asked()


def stop_if_asked() -> None:
    """KeyboardInterrupt if :data:`EARLY` holds a signal: for the points of a run before it has
    opened anything, where stopping means simply not going on."""
    if EARLY():
        raise KeyboardInterrupt


@contextmanager
def handling(flag: StopFlag) -> Iterator[None]:
    """SIGINT/SIGTERM set ``flag`` inside the block (main thread only), which starts out set if a
    flag installed before held a signal (one that came while the process was still starting)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    saved = {s: signal.signal(s, flag._handle) for s in STOP_SIGNALS}
    for handler in saved.values():
        earlier = getattr(handler, "__self__", None)
        if isinstance(earlier, StopFlag) and earlier() and flag.signal is None:
            flag.signal, flag._at = earlier.signal, earlier._at
    try:
        yield
    finally:
        for s, h in saved.items():
            signal.signal(s, h)
