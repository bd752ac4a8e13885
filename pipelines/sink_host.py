"""Where the sinks run: in a child process beside the FMU loop (default on Linux), or in-process.

Why a child process: stepping the FMU is Python-bound (the FMU's slave is Python, in this
interpreter) and so is most of the logging (protobuf rows, the mcap writer, rerun's column
conversion, and 0.7 s of importing mcap/rerun/protobuf).  On a machine with two cores the child
does all of that while the parent steps the FMU, so logging costs the run almost no wall time.

Protocol over one ``multiprocessing`` pipe (parent -> child): ``("open", RunInfo)``,
``("batch", StepBatch, SceneBatch, events)`` per batch, ``("close", result)``; the child answers
``("error", text)`` as soon as a sink fails and ``("closed", [errors])`` after closing.  The pipe's
own buffer is the back-pressure: a parent that outruns the child blocks in ``send``.

Lifetime: the child is forked before the FMU is loaded and before any rerun recording exists, and
ignores SIGINT/SIGTERM -- a Ctrl-C in the terminal reaches the whole process group, but only the
parent decides when to stop, then sends ``close``.  If the parent dies (SIGKILL), the child reads
EOF, finalises the files with what it has received, and exits: every batch handed over is kept.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import sys
import traceback
from pathlib import Path
from typing import Any

from .errors import OutputError
from .record import RunInfo, StatusEvent, StepBatch
from .scene import PlatformDrawing, SceneBatch

#: Seconds the parent waits for the child to finalise the files after ``close``.
CLOSE_TIMEOUT_S = 300.0


def make_sinks(specs: list[tuple[str, Path]], drawing: PlatformDrawing, scale: float) -> list[Any]:
    """Sink objects for ``(kind, path)`` specs (imports the heavy modules only here)."""
    sinks: list[Any] = []
    for kind, path in specs:
        if kind == "mcap":
            from .mcap_sink import McapSink

            sinks.append(McapSink(path, drawing, scale))
        elif kind == "rrd":
            from .rerun_sink import RerunSink

            sinks.append(RerunSink(path, drawing, scale))
        else:
            raise ValueError(f"unknown sink {kind!r}")
    return sinks


def _close_all(sinks: list[Any], result: dict | None) -> list[str]:
    errors = []
    for s in sinks:
        try:
            s.close(result)
        except Exception as exc:  # close every sink even if one fails
            errors.append(f"{s.path}: {exc}")
    return errors


class LocalSinks:
    """Sinks in this process (no parallelism; for platforms without fork and for debugging)."""

    def __init__(self, specs: list[tuple[str, Path]], drawing: PlatformDrawing, scale: float):
        self.sinks = make_sinks(specs, drawing, scale)

    def open(self, info: RunInfo) -> None:
        for s in self.sinks:
            s.open(info)

    def write(self, batch: StepBatch, scene: SceneBatch, events: list[StatusEvent]) -> None:
        for s in self.sinks:
            try:
                s.write(batch, scene, events)
            except OSError as exc:
                raise OutputError(f"writing {s.path} failed: {exc.strerror or exc}") from None

    def check(self) -> None:
        """Raise if a sink has failed (nothing to do in-process: failures raise directly)."""

    def close(self, result: dict | None) -> list[str]:
        return _close_all(self.sinks, result)


def _child_main(conn: Any, parent_end: Any, specs: list[tuple[str, Path]], drawing: PlatformDrawing,
                scale: float) -> None:
    parent_end.close()           # so that EOF arrives when the parent dies
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    sinks: list[Any] = []
    failed = False
    result: dict | None = {"interrupted": True, "failed": "the runner process ended without closing the logs"}
    try:
        sinks = make_sinks(specs, drawing, scale)
        while True:
            try:
                msg = conn.recv()
            except (EOFError, OSError):
                break            # parent gone: finalise with what we have
            if msg[0] == "close":
                result = msg[1]
                break
            if failed:
                continue         # keep draining so the parent never blocks on a dead child
            try:
                if msg[0] == "open":
                    for s in sinks:
                        s.open(msg[1])
                elif msg[0] == "batch":
                    for s in sinks:
                        s.write(*msg[1:])
            except Exception as exc:
                failed = True
                text = (f"{exc}" if isinstance(exc, OutputError) else
                        f"writing the logs failed: {exc.strerror if isinstance(exc, OSError) else exc}")
                if not isinstance(exc, OSError | OutputError):
                    traceback.print_exc(file=sys.stderr)
                _send(conn, ("error", text))
    finally:
        errors = _close_all(sinks, result)
        _send(conn, ("closed", errors))
        conn.close()


def _send(conn: Any, msg: tuple) -> None:
    try:
        conn.send(msg)
    except (OSError, EOFError):
        pass


class ProcessSinks:
    """Sinks in a forked child process (see the module docstring)."""

    def __init__(self, specs: list[tuple[str, Path]], drawing: PlatformDrawing, scale: float):
        ctx = mp.get_context("fork")
        self._conn, child_end = ctx.Pipe(duplex=True)
        self._proc = ctx.Process(target=_child_main, args=(child_end, self._conn, specs, drawing, scale),
                                 name="stewart-sinks", daemon=False)
        self._proc.start()
        child_end.close()
        self._error: str | None = None
        self._closed: list[str] | None = None
        self.pid = self._proc.pid

    def _drain(self) -> None:
        while self._conn.poll():
            try:
                msg = self._conn.recv()
            except (EOFError, OSError):
                if self._error is None and self._closed is None:
                    self._error = "the log-writer process died"
                return
            if msg[0] == "error" and self._error is None:
                self._error = msg[1]
            elif msg[0] == "closed":
                self._closed = msg[1]

    def check(self) -> None:
        """Raise :class:`OutputError` if the child reported a failure."""
        self._drain()
        if self._error is not None:
            raise OutputError(self._error)
        if not self._proc.is_alive() and self._closed is None:
            raise OutputError(f"the log-writer process died (exit code {self._proc.exitcode})")

    def _put(self, msg: tuple) -> None:
        try:
            self._conn.send(msg)
        except (BrokenPipeError, ConnectionResetError, EOFError):
            self.check()
            raise OutputError("the log-writer process died") from None

    def open(self, info: RunInfo) -> None:
        self._put(("open", info))

    def write(self, batch: StepBatch, scene: SceneBatch, events: list[StatusEvent]) -> None:
        self.check()
        self._put(("batch", batch, scene, events))

    def close(self, result: dict | None) -> list[str]:
        """Tell the child to finalise, wait for it; returns close errors (and an earlier failure)."""
        try:
            self._conn.send(("close", result))
        except (OSError, EOFError):
            pass
        errors: list[str] = []
        if self._conn.poll(CLOSE_TIMEOUT_S):
            while self._closed is None:
                try:
                    msg = self._conn.recv()
                except (EOFError, OSError):
                    break
                if msg[0] == "error" and self._error is None:
                    self._error = msg[1]
                elif msg[0] == "closed":
                    self._closed = msg[1]
        self._proc.join(timeout=30)
        if self._proc.is_alive():
            errors.append("the log-writer process did not finish in time")
            self._proc.kill()
            self._proc.join()
        elif self._closed is None:
            errors.append(f"the log-writer process died (exit code {self._proc.exitcode})")
        errors.extend(self._closed or [])
        if self._error is not None:
            errors.insert(0, self._error)
        self._conn.close()
        return errors


def make_host(specs: list[tuple[str, Path]], drawing: PlatformDrawing, scale: float,
              use_process: bool | None = None) -> LocalSinks | ProcessSinks:
    """A :class:`ProcessSinks` where fork exists (unless ``use_process`` is False, or the
    ``STEWART_SINKS_IN_PROCESS`` environment variable is set), else :class:`LocalSinks`."""
    if use_process is None:
        use_process = (not os.environ.get("STEWART_SINKS_IN_PROCESS")
                       and "fork" in mp.get_all_start_methods() and bool(specs))
    if use_process:
        return ProcessSinks(specs, drawing, scale)
    return LocalSinks(specs, drawing, scale)
