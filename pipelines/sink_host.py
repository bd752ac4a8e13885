"""Where the sinks run: in log-writer processes beside the FMU loop (default on Linux), or in-process.

Why child processes: stepping the FMU is Python-bound and so is part of the logging (encoding the
messages, rerun's column conversion, and ~0.5 s of importing rerun, foxglove and protobuf).  Each
sink has its own writer process (:class:`SplitProcessSinks`), so the runner and the two writers
share the machine's cores and logging costs the run little wall time (benchmarks/bench_runner.py).

Protocol over one ``multiprocessing`` pipe per writer (parent -> writer): ``("run", specs, drawing,
scale, SinkSetup)`` starts a run -- the writer makes its sinks and prepares them at once (creates the
files and writes what needs no run info, while the parent is still loading the FMU) -- then
``("open", RunInfo)``, per batch ``("batch_shm", layout, messages,
events)`` (the arrays are in the shared ring of batch_ring.py; a batch too large for a slot goes as
``("batch", StepBatch, SceneBatch, events)``), then ``("close", result)``; the writer answers
``("ack", {sink: steps})`` after each batch it has written and flushed, ``("error", text)`` as
soon as a sink fails and ``("closed", [errors], {sink: steps})`` after closing.  The step counts
are what each file holds for sure: the summary reports those, not what was handed over.  The ring
is the back-pressure: before reusing a slot the parent waits until every writer has acknowledged
the batch that used it (so it is at most ``batch_ring.SLOTS`` batches ahead).

Every wait is bounded, so a writer stuck in a library call (rerun on a full disk, a hung network
filesystem) can never hang the run: a ``send``, or a wait for a free slot, blocked for
``SEND_TIMEOUT_S`` kills the writer,
and ``close`` waits ``CLOSE_TIMEOUT_S`` (``FAILED_CLOSE_TIMEOUT_S`` once a sink has failed) before
it kills the writer.

Lifetime: a writer is forked before the first run's FMU is loaded and before any rerun recording
exists (:func:`prestart_writers`, at the start of ``runner.run``, so that its imports overlap with
the run's planning), and serves the runs of its parent one after another: after a run that closed
cleanly it waits for the next ``run``; after any failure it ends and the next run forks a fresh
one.  It ignores SIGINT/SIGTERM -- a Ctrl-C in the terminal reaches the whole process group, but
only the parent decides when to stop, then sends ``close``.  If the parent dies, whatever kills it,
the writer reads EOF, finalises the files of the current run with what it has received, and exits:
every batch handed over is kept.  An idle writer reads EOF when its parent exits (an exit handler
closes the pipe) and ends at once.  It never outlives its parent by more than ``ORPHAN_GRACE_S``:
a watchdog thread learns of the parent's death at once (Linux: ``prctl(PR_SET_PDEATHSIG)``;
elsewhere by polling ``getppid``) and ends the process if finalising has not finished by then.
"""

from __future__ import annotations

import atexit
import contextlib
import multiprocessing as mp
import os
import re
import signal
import sys
import threading
import time
import traceback
from dataclasses import dataclass
from multiprocessing.reduction import ForkingPickler as _ForkingPickler
from pathlib import Path
from typing import Any

from .batch_ring import BatchRing
from .errors import OutputError
from .record import MCAP_COMPRESSIONS, RunInfo, StatusEvent, StepBatch
from .scene import PlatformDrawing, RunScales, SceneBatch

#: Seconds a ``send`` to the writer may block before the writer is presumed stuck and killed.
SEND_TIMEOUT_S = 20.0
#: Seconds the parent waits for the writer to finalise the files after ``close`` ...
CLOSE_TIMEOUT_S = 60.0
#: ... and after a sink has already reported a failure (the files are broken anyway).
FAILED_CLOSE_TIMEOUT_S = 5.0
#: Seconds an orphaned writer gets to finalise the files before it ends itself.
ORPHAN_GRACE_S = 20.0
#: Exit code of a writer ended by its watchdog.
ORPHAN_EXIT = 3


@dataclass(frozen=True)
class SinkSetup:
    """What the sinks of one run need before its RunInfo exists: the run id (the rrd's recording
    id) and the MCAP chunk compression (a name of ``record.MCAP_COMPRESSIONS``)."""

    run_id: str
    mcap_compression: str = MCAP_COMPRESSIONS[0]


def _quiet_libraries() -> None:
    """Before rerun is imported: rerun's own log lines (ANSI-coloured, several per failure) would
    bury the runner's one-line error; its failures reach the runner as exceptions anyway.
    RUST_LOG=warn brings them back."""
    os.environ.setdefault("RUST_LOG", "off")


#: RUST_LOG in a log writer (unless the user set one): rerun's log off but for its encoder's and
#: file writer's warnings, among them the line that says a write failed.  On a full disk rerun's
#: file-writer thread then dies, and rerun's later calls on the stream (``save`` with a blueprint,
#: ``disconnect``) may block for ever, holding the GIL: the line is the only sign, and the parent,
#: which reads the writer's stderr (:meth:`_WriterProcess._pump_stderr`), makes it the run's error
#: at once (and waits only FAILED_CLOSE_TIMEOUT_S for the writer to finalise).
_WRITER_RUST_LOG = "off,re_log_encoding=warn"
_FILE_WRITER_FAILED = re.compile(r"re_log_encoding::\S+.*?Failed to write: (.+)$")
_ANSI = re.compile(rb"\x1b\[[0-9;]*m")


def make_sinks(specs: list[tuple[str, Path]], drawing: PlatformDrawing, scale: RunScales,
               setup: SinkSetup) -> list[Any]:
    """Sink objects for ``(kind, path)`` specs of a run (imports the heavy modules only here).
    A sink's life: ``prepare()`` (file and content that need no run info), ``open(RunInfo)``,
    ``write(...)`` per batch, ``close(result)``."""
    _quiet_libraries()
    sinks: list[Any] = []
    for kind, path in specs:
        if kind == "mcap":
            from .mcap_sink import McapSink

            sinks.append(McapSink(path, drawing, scale, compression=setup.mcap_compression))
        elif kind == "rrd":
            from .rerun_sink import RerunSink

            sinks.append(RerunSink(path, drawing, scale, setup.run_id))
        else:
            raise ValueError(f"unknown sink {kind!r}")
    return sinks


def _close_all(sinks: list[Any], result: dict | None) -> list[str]:
    errors = []
    for s in sinks:
        try:
            s.close(result)
        except (OSError, OutputError) as exc:  # close every sink even if one fails
            text = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
            errors.append(text if str(s.path) in text else f"finalising {s.path} failed: {text}")
    return errors


def _write_all(sinks: list[Any], batch: StepBatch, scene: SceneBatch, events: list[StatusEvent]) -> None:
    for s in sinks:
        try:
            s.write(batch, scene, events)
        except OSError as exc:
            raise OutputError(f"writing {s.path} failed: {exc.strerror or exc}") from None


def _written(sinks: list[Any]) -> dict[str, int]:
    return {s.name: int(s.steps_written) for s in sinks}


class LocalSinks:
    """Sinks in this process (no parallelism; for platforms without fork and for debugging)."""

    def __init__(self, specs: list[tuple[str, Path]], drawing: PlatformDrawing, scale: RunScales, setup: SinkSetup):
        self.sinks = make_sinks(specs, drawing, scale, setup)
        self.logged_steps: dict[str, int] = {kind: 0 for kind, _ in specs}

    def open(self, info: RunInfo) -> None:
        for s in self.sinks:
            s.prepare()
            s.open(info)

    def write(self, batch: StepBatch, scene: SceneBatch, events: list[StatusEvent]) -> None:
        _write_all(self.sinks, batch, scene, events)
        self.logged_steps = _written(self.sinks)

    def close(self, result: dict | None) -> list[str]:
        errors = _close_all(self.sinks, result)
        self.logged_steps = _written(self.sinks)
        return errors


# --------------------------------------------------------------------------------------------
# the log-writer process


def _watch_parent(parent_pid: int, done: threading.Event) -> None:
    """Watchdog thread of the writer: end the process ``ORPHAN_GRACE_S`` after the parent died
    unless the main thread has finished by then (it normally sees EOF and finalises at once)."""
    use_signal = hasattr(signal, "sigtimedwait") and sys.platform.startswith("linux")
    while not done.is_set():
        if use_signal:
            signal.sigtimedwait([signal.SIGUSR1], 0.5)
        else:
            done.wait(0.5)
        if os.getppid() != parent_pid:
            break
    if not done.wait(ORPHAN_GRACE_S):
        os._exit(ORPHAN_EXIT)


def _die_with_parent() -> None:
    """Linux: have the kernel send SIGUSR1 when the parent dies (blocked, so the watchdog
    thread takes it with sigtimedwait; the main thread never sees it)."""
    if not sys.platform.startswith("linux"):
        return
    import ctypes

    signal.pthread_sigmask(signal.SIG_BLOCK, [signal.SIGUSR1])   # before any thread starts: all inherit it
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        pr_set_pdeathsig = 1
        libc.prctl(pr_set_pdeathsig, int(signal.SIGUSR1), 0, 0, 0)
    except (OSError, AttributeError):
        pass             # the getppid poll still catches it


def _child_main(conn: Any, parent_end: Any, parent_pid: int, kinds: tuple[str, ...], others: list[Any],
                stderr_fd: int) -> None:
    """The log-writer process: serves runs one after another until the parent closes the pipe.
    Its stderr is ``stderr_fd``, a pipe the parent reads."""
    sys.stderr.flush()
    os.dup2(stderr_fd, 2)
    os.close(stderr_fd)
    parent_end.close()           # so that EOF arrives when the parent dies ...
    for other in others:         # ... or closes the pipe, also for the writers forked before this one
        other.close()
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    _die_with_parent()
    done = threading.Event()
    threading.Thread(target=_watch_parent, args=(parent_pid, done), name="parent-watchdog", daemon=True).start()
    try:
        if os.getppid() != parent_pid:
            return               # the parent died before we got here: nothing will come
        if "rrd" in kinds and os.environ.get("RUST_LOG", "off") == "off":
            os.environ["RUST_LOG"] = _WRITER_RUST_LOG
        _preload(kinds)
        while True:
            try:
                msg = conn.recv()
            except (EOFError, OSError):
                return           # the parent is done with us (or gone) between runs
            if msg[0] != "run" or _serve_run(conn, *msg[1:]):
                return
    finally:
        conn.close()
        done.set()


def _preload(kinds: tuple[str, ...]) -> None:
    """Import the libraries of the sinks ``kinds`` (rerun ~0.4 s; foxglove and protobuf ~0.2 s) at
    once, while the parent is still planning its first run; never in the parent, because rerun
    starts threads on import."""
    _quiet_libraries()
    try:
        if "mcap" in kinds:
            from . import mcap_sink  # noqa: F401
        if "rrd" in kinds:
            from . import rerun_sink  # noqa: F401
    except ImportError:
        pass                     # make_sinks reports it for the run that needs the sink


def _output_failure(exc: OSError | OutputError) -> str:
    """The one-line report of a sink that could not write."""
    return str(exc) if isinstance(exc, OutputError) else f"writing the logs failed: {exc.strerror or exc}"


def _serve_run(conn: Any, specs: list[tuple[str, Path]], drawing: PlatformDrawing, scale: RunScales,
               setup: SinkSetup) -> bool:
    """One run: open, batches, close.  Returns True when this process should end: the parent is
    gone, or a sink failed (a writer that failed once is not trusted with another run)."""
    sinks: list[Any] = []
    failed = gone = False
    result: dict | None = {"interrupted": True, "failed": "the runner process ended without closing the logs"}
    try:
        sinks = make_sinks(specs, drawing, scale, setup)
        try:
            for s in sinks:
                s.prepare()      # overlaps with the parent loading the FMU
        except (OSError, OutputError) as exc:
            failed = True
            _send(conn, ("error", _output_failure(exc)))
        while True:
            try:
                msg = conn.recv()
            except (EOFError, OSError):
                gone = True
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
                    _write_all(sinks, *msg[1:])
                    _send(conn, ("ack", _written(sinks)))
                elif msg[0] == "batch_shm":          # (layout, messages, events): the arrays in the ring
                    batch, scene = _RING.take(msg[1], msg[2])
                    _write_all(sinks, batch, scene, msg[3])
                    del batch, scene                  # views of a slot the runner will reuse
                    _send(conn, ("ack", _written(sinks)))
            except (OSError, OutputError) as exc:
                failed = True
                _send(conn, ("error", _output_failure(exc)))
            except Exception as exc:   # a bug in a sink: keep its traceback, and tell the parent
                failed = True
                traceback.print_exc(file=sys.stderr)
                _send(conn, ("error", f"the log writer failed: {type(exc).__name__}: {exc}"))
    except Exception as exc:           # make_sinks failed (a missing library): say so, end the process
        failed = True
        traceback.print_exc(file=sys.stderr)
        _send(conn, ("error", f"the log writer failed: {type(exc).__name__}: {exc}"))
    finally:
        errors = _close_all(sinks, result)
        _send(conn, ("closed", errors, _written(sinks)))
    return gone or failed or bool(errors)


def _send(conn: Any, msg: tuple) -> None:
    try:
        conn.send(msg)
    except (OSError, EOFError):
        pass


#: The parent's ends of the pipes of the writers that are alive (see _WriterProcess).
_PARENT_ENDS: list[Any] = []
#: The shared memory the batches go through (batch_ring.py), created before the first writer is
#: forked so that every writer shares it.
_RING: BatchRing | None = None


class _WriterProcess:
    """One forked log-writer process for the sinks ``kinds`` and the parent's end of its pipe."""

    def __init__(self, kinds: tuple[str, ...]) -> None:
        global _RING
        if _RING is None:
            _RING = BatchRing()
        self.kinds = kinds
        #: set by the stderr pump when the writer's library said that it can no longer write
        self.failure: str | None = None
        ctx = mp.get_context("fork")
        self.conn, child_end = ctx.Pipe(duplex=True)
        stderr_read, stderr_write = os.pipe()
        # the child also inherits the parent's ends of the earlier writers' pipes: it closes them,
        # or an earlier writer would not see EOF while this one lives
        others = [c for c in _PARENT_ENDS if not c.closed]
        self.proc = ctx.Process(target=_child_main, args=(child_end, self.conn, os.getpid(), kinds, others,
                                                          stderr_write),
                                name=f"stewart-sinks-{'-'.join(kinds)}", daemon=False)
        self.proc.start()
        child_end.close()
        os.close(stderr_write)
        threading.Thread(target=self._pump_stderr, args=(stderr_read,), name="sink-stderr", daemon=True).start()
        _PARENT_ENDS.append(self.conn)

    def _pump_stderr(self, fd: int) -> None:
        """Pass the writer's stderr on to ours, but for rerun's lines that a write failed
        (:data:`_FILE_WRITER_FAILED`): the first becomes :attr:`failure`.  Ends with the writer."""
        with os.fdopen(fd, "rb") as fh:
            for raw in fh:
                found = _FILE_WRITER_FAILED.search(_ANSI.sub(b"", raw).decode("utf-8", "replace").strip())
                if found is None:
                    with contextlib.suppress(OSError):
                        os.write(2, raw)
                elif self.failure is None:
                    self.failure = found.group(1)

    def close_pipe(self) -> None:
        try:
            self.conn.close()
        except OSError:
            pass
        if self.conn in _PARENT_ENDS:
            _PARENT_ENDS.remove(self.conn)

    def idle_and_alive(self) -> bool:
        """Alive and with nothing unread on the pipe (nothing left over from an earlier run)."""
        try:
            return self.proc.is_alive() and not self.conn.poll()
        except (OSError, EOFError, ValueError):
            return False

    def retire(self, timeout: float = 5.0) -> None:
        """Close the pipe (an idle writer then exits), wait ``timeout`` s, then kill."""
        self.close_pipe()
        self.proc.join(timeout)
        if self.proc.is_alive():
            self.proc.kill()
            self.proc.join()


#: The idle log writers of this process, by the sinks they write, ready for the next run.  Why
#: they are kept: forking a fresh writer costs every run the ~0.5 s of importing rerun and foxglove
#: in it (rerun starts threads on import, so the parent cannot import them for the child); a
#: process that does several runs (a notebook, a benchmark, a study) pays that once.  A writer is
#: handed back only after a run that closed cleanly; after any failure it is retired and the next
#: run forks a fresh one.
_idle_writers: dict[tuple[str, ...], _WriterProcess] = {}


def _take_writer(kinds: tuple[str, ...]) -> _WriterProcess:
    writer = _idle_writers.pop(kinds, None)
    if writer is not None:
        if writer.idle_and_alive():
            return writer
        writer.retire(timeout=0.0)
    writer = _WriterProcess(kinds)
    if not _retire_at_exit.registered:
        # registered after multiprocessing's own exit handler (which starting a process has
        # registered by now), so it runs before it: that one would wait for the idle writers forever
        atexit.register(_retire_at_exit)
        _retire_at_exit.registered = True
    return writer


def _give_back(writer: _WriterProcess) -> None:
    old = _idle_writers.pop(writer.kinds, None)
    if old is not None:
        old.retire(timeout=0.0)
    _idle_writers[writer.kinds] = writer


def _retire_at_exit() -> None:
    while _idle_writers:
        _idle_writers.popitem()[1].retire()


_retire_at_exit.registered = False


def prestart_writers(kinds: tuple[str, ...] | list[str]) -> None:
    """Fork the log writer of each sink kind now (unless one is idle), so that their imports
    overlap with what the parent does before the first batch.  Call before loading an FMU."""
    for kind in kinds:
        writer = _idle_writers.get((kind,))
        if writer is None or not writer.idle_and_alive():
            _give_back(_take_writer((kind,)))


def idle_writer_pids() -> dict[str, int]:
    """Sink kinds -> pid of their idle log writer (for tests and benchmarks)."""
    return {"+".join(kinds): w.proc.pid for kinds, w in _idle_writers.items()}


class ProcessSinks:
    """Sinks in a forked log-writer process (see the module docstring)."""

    def __init__(self, specs: list[tuple[str, Path]], drawing: PlatformDrawing, scale: RunScales, setup: SinkSetup):
        self._writer = _take_writer(tuple(kind for kind, _ in specs))
        self._specs = specs
        self._conn, self._proc = self._writer.conn, self._writer.proc
        self._error: str | None = None
        self._closed: list[str] | None = None
        self.logged_steps: dict[str, int] = {kind: 0 for kind, _ in specs}
        self.acked = 0                   # batches the writer has written and acknowledged
        # send watchdog: kills a writer that has not taken data for SEND_TIMEOUT_S
        self._send_since: float | None = None
        self._stop_watch = threading.Event()
        self._watch = threading.Thread(target=self._watch_sends, name="sink-send-watchdog", daemon=True)
        self._watch.start()
        self._put(("run", specs, drawing, scale, setup))

    def _watch_sends(self) -> None:
        while not self._stop_watch.wait(0.25):
            since = self._send_since
            if since is not None and time.monotonic() - since > SEND_TIMEOUT_S and self._proc.is_alive():
                if self._error is None:
                    self._error = (f"the log writer took no data for {SEND_TIMEOUT_S:.0f} s (stuck writing: is the "
                                   "disk full or the output directory on a hung filesystem?)")
                self._kill()

    def _kill(self) -> None:
        try:
            self._proc.kill()
        except (OSError, ValueError):
            pass

    def _handle(self, msg: tuple) -> None:
        if msg[0] == "ack":
            self.logged_steps = msg[1]
            self.acked += 1
        elif msg[0] == "error" and self._error is None:
            self._error = msg[1]
        elif msg[0] == "closed":
            self._closed = msg[1]
            self.logged_steps = msg[2]

    def _take_failure(self) -> None:
        """The writer's library said it can no longer write (see :data:`_FILE_WRITER_FAILED`)."""
        if self._error is None and self._writer.failure is not None:
            self._error = (f"writing {' and '.join(str(p) for _, p in self._specs)} failed: rerun: "
                           f"{self._writer.failure} (is the disk full or the directory gone?)")

    def _drain(self) -> None:
        self._take_failure()
        try:
            while self._conn.poll():
                self._handle(self._conn.recv())
        except (EOFError, OSError):
            if self._error is None and self._closed is None:
                self._error = "the log-writer process died"

    def check(self) -> None:
        """Raise :class:`OutputError` if the child reported a failure."""
        self._drain()
        if self._error is not None:
            raise OutputError(self._error)
        if not self._proc.is_alive() and self._closed is None:
            raise OutputError(f"the log-writer process died (exit code {self._proc.exitcode})")

    def _put(self, msg: tuple) -> None:
        self._put_pickled(_ForkingPickler.dumps(msg))

    def _put_pickled(self, data: bytes) -> None:
        """Send a message pickled by the caller (what ``Connection.send`` would send)."""
        self._send_since = time.monotonic()
        try:
            self._conn.send_bytes(data)
        except (BrokenPipeError, ConnectionResetError, EOFError, OSError):
            self._send_since = None
            self.check()
            raise OutputError("the log-writer process died") from None
        self._send_since = None

    def open(self, info: RunInfo) -> None:
        self._put(("open", info))

    def wait_acked(self, n: int) -> None:
        """Wait until the writer has acknowledged ``n`` batches (so their slots are free); bounded
        like a send: a writer that takes no data for SEND_TIMEOUT_S is killed by the watchdog."""
        self._send_since = time.monotonic()
        try:
            while self.acked < n:
                self.check()
                if self._conn.poll(0.25):
                    self._handle(self._conn.recv())
        except (EOFError, OSError):
            self.check()
            raise OutputError("the log-writer process died") from None
        finally:
            self._send_since = None

    def close(self, result: dict | None) -> list[str]:
        """Tell the child to finalise, wait for it (bounded); returns close errors (and an earlier
        failure)."""
        self._drain()
        if self._proc.is_alive():
            try:
                self._put(("close", result))
            except OutputError:
                pass
        deadline = time.monotonic() + (FAILED_CLOSE_TIMEOUT_S if self._error else CLOSE_TIMEOUT_S)
        try:
            while self._closed is None:
                if self._error is None:
                    self._take_failure()
                    if self._error is not None:      # failed while finalising: wait no longer for it
                        deadline = min(deadline, time.monotonic() + FAILED_CLOSE_TIMEOUT_S)
                left = deadline - time.monotonic()
                if left <= 0 or not self._conn.poll(min(left, 0.5)):
                    if left <= 0 or not self._proc.is_alive():
                        break
                    continue
                self._handle(self._conn.recv())
        except (EOFError, OSError):
            pass
        errors: list[str] = []
        if self._closed is not None and not self._closed and self._error is None:
            _give_back(self._writer)     # a clean run: the writer serves the next one
        else:
            self._proc.join(timeout=max(0.0, min(5.0, deadline - time.monotonic())))
            if self._proc.is_alive():
                if self._closed is None:
                    errors.append("the log writer did not finish finalising the files in time and was killed")
                self._kill()
                self._proc.join()
            elif self._closed is None:
                errors.append(f"the log-writer process died (exit code {self._proc.exitcode})")
            self._writer.close_pipe()
        errors.extend(self._closed or [])
        if self._error is not None:
            errors.insert(0, self._error)
        self._stop_watch.set()
        return errors


class SplitProcessSinks:
    """One log-writer process per sink (:class:`ProcessSinks` each), fed the same batches.

    Why not one writer for both: the MCAP and the rrd writer then queue behind each other on one
    core while the parent, stepping the FMU, leaves part of the other idle; as two processes the
    three share both cores (benchmarks/bench_runner.py).  Each batch is pickled once for all."""

    def __init__(self, specs: list[tuple[str, Path]], drawing: PlatformDrawing, scale: RunScales, setup: SinkSetup):
        self.hosts: list[ProcessSinks] = []
        self._handed = 0                 # batches handed to the writers
        try:
            for spec in specs:
                self.hosts.append(ProcessSinks([spec], drawing, scale, setup))
        except BaseException:
            self.close(None)
            raise
        self._slot_batch = [-1] * _RING.slots   # the batch last put in each ring slot (the ring exists now)

    @property
    def logged_steps(self) -> dict[str, int]:
        return {kind: n for h in self.hosts for kind, n in h.logged_steps.items()}

    def open(self, info: RunInfo) -> None:
        for h in self.hosts:
            h.open(info)

    def write(self, batch: StepBatch, scene: SceneBatch, events: list[StatusEvent]) -> None:
        """Hand ``batch`` to every writer: its arrays through a slot of the shared ring when they fit
        (once every writer is done with the batch that used the slot before), else pickled."""
        self.check()
        slot = self._handed % _RING.slots
        if self._slot_batch[slot] >= 0:
            for h in self.hosts:
                h.wait_acked(self._slot_batch[slot] + 1)
        layout = _RING.put(slot, batch, scene)
        if layout is None:
            data = _ForkingPickler.dumps(("batch", batch, scene, events))
        else:
            data = _ForkingPickler.dumps(("batch_shm", layout, batch.messages, events))
            self._slot_batch[slot] = self._handed
        for h in self.hosts:
            h._put_pickled(data)
        self._handed += 1

    def check(self) -> None:
        for h in self.hosts:
            h.check()

    def close(self, result: dict | None) -> list[str]:
        return [err for h in self.hosts for err in h.close(result)]


def uses_process(kinds: list[str] | tuple[str, ...], use_process: bool | None = None) -> bool:
    """Whether sinks of ``kinds`` run in a log-writer process: where fork exists, unless
    ``use_process`` is False or the ``STEWART_SINKS_IN_PROCESS`` environment variable is set."""
    if use_process is None:
        return not os.environ.get("STEWART_SINKS_IN_PROCESS") and "fork" in mp.get_all_start_methods() and bool(kinds)
    return use_process


def make_host(specs: list[tuple[str, Path]], drawing: PlatformDrawing, scale: RunScales, setup: SinkSetup,
              use_process: bool | None = None) -> LocalSinks | SplitProcessSinks:
    """A :class:`SplitProcessSinks` when :func:`uses_process`, else :class:`LocalSinks`."""
    if uses_process([kind for kind, _ in specs], use_process):
        return SplitProcessSinks(specs, drawing, scale, setup)
    return LocalSinks(specs, drawing, scale, setup)
