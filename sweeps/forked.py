"""A function run in a forked child process while this one goes on: the second core of a small study.

A study small enough to run without Dask (:data:`sweeps.cluster.IN_PROCESS_STEPS`) still has two
jobs besides its cases that need no result of this process's next step: the cross-check's FMU
co-simulations (while the kernel runs the cases) and the PNG charts (while the table and the report
are written).  :func:`start` forks a child that inherits everything in memory (no pickling of the
study or the FMU's bytes, no interpreter start, no re-import) and sends back only the result,
pickled through a pipe.  :func:`start_waiting` forks the child before the job is known and sends the
rest of its arguments later: the study's second process is forked before the study is planned, so
that its own imports (fmpy) overlap the planning; then it takes further jobs
(:meth:`Waiting.submit`: the study's table) until :meth:`Waiting.finish`.  Its jobs are numbered (0
the first); their results come back in that order, and one may be taken before an earlier one, which
is then kept until it is asked for (the study's table, while its cross-check's result is left for
the report).  Messages both ways are pickled objects, each led by its length.  A child that sent its
last result leaves by itself and is reaped later, not waited for.  :class:`JobNumbers` and
:func:`claims` share a list of jobs (cases, charts) between this process and a child: each takes the
next one until none is left.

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
from collections.abc import Callable, Iterator
from typing import Any


class ChildFailed(RuntimeError):
    """The child process ended without a result (killed by a signal, out of memory)."""


class Forked:
    """A function running in a forked child; :meth:`result` waits for it and returns its value or
    raises its exception.  Use :meth:`cancel` (or ``with``) to end a child whose result is not wanted."""

    def __init__(self, pid: int, read_fd: int, what: str, job_fd: int | None = None):
        self.pid, self._fd, self.what = pid, read_fd, what
        self._job_fd = job_fd          # a child of start_waiting: where its jobs are sent
        self._ended = False            # reaped, or ending by itself (its pipes closed here)

    def result(self) -> Any:
        """Its value (or its exception, raised); the child leaves after it."""
        if self._ended:
            raise RuntimeError(f"the result of {self.what} was already taken")
        ok, value = self._read_outcome()
        self._end()
        if ok:
            return value
        raise value

    def _read_outcome(self) -> tuple[bool, Any]:
        """The next ``(ok, value)`` the child sent; ChildFailed when it ended without one."""
        try:
            got, payload = _read_message(self._fd)
        except BaseException:          # interrupted while waiting: the child's work is not wanted
            self.cancel()
            raise
        if not got:
            self._close_pipes()
            self._ended = True
            _, status = os.waitpid(self.pid, 0)
            how = (f"killed by signal {os.WTERMSIG(status)}" if os.WIFSIGNALED(status)
                   else f"exit status {os.waitstatus_to_exitcode(status)}")
            raise ChildFailed(f"the process of {self.what} ended without a result ({how})")
        return payload

    def cancel(self) -> None:
        """Kill the child (if it still runs) and reap it."""
        if self._ended:
            return
        self._ended = True
        try:
            os.kill(self.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        self._close_pipes()
        os.waitpid(self.pid, 0)

    def _end(self) -> None:
        """The child leaves by itself: its exit (the teardown of its copy of this memory, 3-5 ms) is
        not waited for (:func:`_reap_ended`)."""
        self._ended = True
        self._close_pipes()
        _ENDING.append(self.pid)
        _reap_ended()

    def _close_pipes(self) -> None:
        for fd in (self._fd, self._job_fd):
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self._fd = self._job_fd = None  # type: ignore[assignment]

    def __enter__(self) -> Forked:
        return self

    def __exit__(self, *exc: object) -> None:
        self.cancel()


#: Children that sent their result and were ending then, not yet reaped: :func:`_reap_ended` does it
#: when the next child is forked or a result is taken (a zombie until then; none outlives this process).
_ENDING: list[int] = []


def _reap_ended() -> None:
    for pid in list(_ENDING):
        try:
            done, _ = os.waitpid(pid, os.WNOHANG)
        except ChildProcessError:            # reaped elsewhere
            done = pid
        if done:
            _ENDING.remove(pid)


def can_fork() -> bool:
    """True where :func:`start` forks: Linux (macOS has ``os.fork``, but its system libraries are not
    safe in a forked child without exec: Python's multiprocessing spawns there) and a process that
    runs no other thread."""
    return hasattr(os, "fork") and sys.platform.startswith("linux") and threading.active_count() == 1


class JobNumbers:
    """The numbers 0..n-1 of a list of jobs, shared with the children forked after it is made: written
    into a pipe, 4 bytes each, which this process and its children read, one number a read, until it
    is empty.  Each number goes to exactly one reader (on Linux a pipe's reads do not interleave: a
    read of 4 bytes gets the 4 bytes of one number), the faster reader takes more, a reader that is
    killed takes no more, and there is no lock that a killed process could leave held.  It does what a
    ``multiprocessing.Value`` and its lock did, without importing multiprocessing (10-15 ms of a
    study's start).  The pipe holds at most :meth:`fill`'s capacity (1 MiB: 262 144 jobs)."""

    _SIZE = 4

    def __init__(self) -> None:
        self._read, self._write = os.pipe()
        os.set_blocking(self._read, False)        # an empty pipe: no job left (not: wait for one)

    def fill(self, n: int) -> bool:
        """Put the numbers 0..n-1 in (once, before any reader takes one); False if they do not fit."""
        import array

        size = n * self._SIZE
        if not _fit_pipe(self._write, size):      # above the system's pipe-max-size
            return False
        data = array.array("I", range(n)).tobytes()      # 4 bytes each (checked here), native order
        return len(data) == size and (os.write(self._write, data) == size if n else True)

    def take(self) -> int | None:
        """The next job's number, or None when none is left."""
        try:
            got = os.read(self._read, self._SIZE)
        except BlockingIOError:
            return None
        return int.from_bytes(got, sys.byteorder) if len(got) == self._SIZE else None

    def close(self) -> None:
        for fd in (self._read, self._write):
            try:
                os.close(fd)
            except OSError:
                pass
        self._read = self._write = -1


def job_numbers(n: int) -> JobNumbers | None:
    """The :class:`JobNumbers` 0..n-1 for this process and the children it forks next; None where
    :func:`can_fork` is False or they do not fit (then this process does every job itself)."""
    if not can_fork():
        return None
    numbers = JobNumbers()
    if not numbers.fill(n):
        numbers.close()
        return None
    return numbers


def claims(numbers: JobNumbers | None, n: int) -> Iterator[int]:
    """The job numbers this process takes, one at a time from ``numbers`` (shared with a forked
    process: each number goes to one of them), or all of 0..n-1 without them."""
    if numbers is None:
        yield from range(n)
        return
    while (k := numbers.take()) is not None:
        yield k


def start(fn: Callable[..., Any], *args: Any, what: str = "a background job") -> Forked | None:
    """``fn(*args)`` in a forked child, or None where :func:`can_fork` is False (run it yourself).
    ``what`` names the job in the error of a child that died."""
    if not can_fork():
        return None
    return _fork(fn, args, None, None, what)


def start_waiting(fn: Callable[..., Any], *args: Any, prepare: Callable[[], Any] | None = None,
                  what: str = "a background job") -> Waiting | None:
    """A child forked now that runs ``prepare()`` at once and ``fn(*args, *more)`` when
    :meth:`Waiting.send` gives it ``more``: forked before this process knows the rest of the job, so
    the child's slow preparation (its imports) overlaps this process's work (planning the study).
    ``args`` are inherited, not pickled (the :class:`JobNumbers` shared with the child), ``more``
    is pickled.  An error in ``prepare`` is ignored (``fn`` meets it again, and it is raised there).
    A child that is never sent its job ends when :meth:`Waiting.finish` or :meth:`Waiting.cancel`
    kills it.  None where :func:`can_fork` is False."""
    if not can_fork():
        return None
    job_read, job_write = os.pipe()
    try:
        child = _fork(fn, args, prepare, (job_read, job_write), what)
    finally:
        os.close(job_read)
    if child is None:
        os.close(job_write)
        return None
    return Waiting(child.pid, child._fd, job_write, what)


class Waiting(Forked):
    """A child of :func:`start_waiting`: :meth:`send` the rest of its first job's arguments (job 0),
    :meth:`submit` more jobs (1, 2, ...), take each job's :meth:`result` (by its number, or the
    oldest one not taken), :meth:`finish` when done."""

    def __init__(self, pid: int, read_fd: int, job_fd: int, what: str):
        super().__init__(pid, read_fd, what, job_fd)
        self._sent = False
        self._posted = 0                 # jobs sent: their numbers are 0 .. _posted - 1
        self._read = 0                   # the number of the next job whose outcome is to be read
        self._kept: dict[int, tuple[bool, Any]] = {}   # outcomes read before they were asked for
        self._taken: set[int] = set()

    def send(self, *more: Any) -> int:
        """Give the child the rest of its arguments (once); it starts ``fn`` when they arrive.  Returns
        the job's number, 0."""
        if self._sent:
            raise RuntimeError(f"the job of {self.what} was already sent")
        self._sent = True
        return self._post(more)

    def submit(self, fn: Callable[..., Any], *args: Any) -> int:
        """A further job: ``fn(*args)`` in the child once its earlier jobs are done (``fn`` a
        module-level function; both are pickled).  Returns its number, for :meth:`result`."""
        if not self._sent:
            raise RuntimeError(f"the first job of {self.what} was not sent yet")
        return self._post((fn, args))

    def _post(self, message: Any) -> int:
        if self._ended:
            raise RuntimeError(f"{self.what} has ended")
        # the child reads its job only when its preparation is done: a job larger than the pipe
        # (64 KiB; the study's cases and its FMU's bytes are about 0.16 MB) would block this process
        # until then (30 ms of the payload example).  A pipe that holds it all lets this one go on
        try:
            _write_message(self._job_fd, message)
        except BrokenPipeError:          # the child died: result() says how
            pass
        self._posted += 1
        return self._posted - 1

    def result(self, job: int | None = None) -> Any:
        """The value of job ``job`` (default: the oldest one whose result was not taken), or its
        exception, raised.  The results of the jobs before it that were not taken yet are read on
        the way and kept for their own call.  ChildFailed if the child ended before it sent it."""
        if job is None:
            job = next((k for k in range(self._posted) if k not in self._taken), self._posted)
        if not 0 <= job < self._posted or job in self._taken:
            raise RuntimeError(f"the result of job {job} of {self.what} was "
                               + ("already taken" if job in self._taken else "never asked for"))
        while job not in self._kept:
            if self._ended:
                raise ChildFailed(f"the process of {self.what} ended before the result of job {job}")
            self._kept[self._read] = self._read_outcome()
            self._read += 1
        self._taken.add(job)
        ok, value = self._kept.pop(job)
        if ok:
            return value
        raise value

    @property
    def _due(self) -> int:
        """Jobs sent whose results were not taken yet."""
        return self._posted - len(self._taken)

    @property
    def idle(self) -> bool:
        """Its first job was sent, every result taken, and it waits for another (:meth:`submit`)."""
        return self._sent and not self._due and not self._ended

    @property
    def working(self) -> bool:
        """Its first job was sent and it has not ended: it runs or waits for jobs (:meth:`submit`)."""
        return self._sent and not self._ended

    def finish(self) -> None:
        """No more jobs: the child leaves, not waited for.  One never sent its job, or with a result
        still due (whose work is not wanted), is killed and reaped (:meth:`cancel`)."""
        if self._ended:
            return
        if not self._sent or self._due:
            self.cancel()
        else:
            self._end()


def _fit_pipe(fd: int, size: int) -> bool:
    """Grow the pipe written through ``fd`` to hold ``size`` bytes (Linux: ``F_SETPIPE_SZ``, up to
    the system's pipe-max-size, 1 MiB by default); False where it cannot (a write may then block)."""
    try:
        import fcntl

        if size > fcntl.fcntl(fd, fcntl.F_GETPIPE_SZ):
            fcntl.fcntl(fd, fcntl.F_SETPIPE_SZ, size)
        return True
    except (ImportError, AttributeError, OSError):
        return False


#: A message on a pipe: its length (8 bytes, little-endian), then the pickled object.
_HEADER = 8


def _write_message(fd: int, obj: Any) -> None:
    """Write ``obj`` pickled (an unpicklable job raises here); raises BrokenPipeError when the reader
    is gone."""
    _write_pickled(fd, pickle.dumps(obj))


def _write_outcome(fd: int, outcome: tuple[bool, Any]) -> None:
    """The child's ``(ok, value)`` of a job; an unpicklable value or exception goes as its text."""
    try:
        data = pickle.dumps(outcome)
    except Exception as exc:  # noqa: BLE001 -- its text, as a failure of the job
        data = pickle.dumps((False, RuntimeError(f"{type(exc).__name__}: {exc}")))
    _write_pickled(fd, data)


def _write_pickled(fd: int, data: bytes) -> None:
    framed = memoryview(len(data).to_bytes(_HEADER, "little") + data)
    _fit_pipe(fd, len(framed))
    while framed:
        framed = framed[os.write(fd, framed):]


def _read_message(fd: int) -> tuple[bool, Any]:
    """(True, the next object) or (False, None) when the pipe ended first (its writer closed or died)."""
    head = _read_exactly(fd, _HEADER)
    body = None if head is None else _read_exactly(fd, int.from_bytes(head, "little"))
    return (False, None) if body is None else (True, pickle.loads(body))


def _read_exactly(fd: int, n: int) -> bytes | None:
    chunks, got = [], 0
    while got < n:
        chunk = os.read(fd, min(n - got, 1 << 20))
        if not chunk:
            return None
        chunks.append(chunk)
        got += len(chunk)
    return b"".join(chunks)


def _outcome(fn: Callable[..., Any], args: tuple) -> tuple[bool, Any]:
    try:
        return True, fn(*args)
    except BaseException as exc:  # noqa: BLE001 -- every failure goes back to the parent
        return False, exc


def _fork(fn: Callable[..., Any], args: tuple, prepare: Callable[[], Any] | None,
          job_pipe: tuple[int, int] | None, what: str) -> Forked | None:
    sys.stdout.flush()
    sys.stderr.flush()
    _reap_ended()
    read_fd, write_fd = os.pipe()
    pid = os.fork()
    if pid == 0:                     # the child: compute, send, leave without the parent's exit handlers
        code = 0
        try:
            os.close(read_fd)
            signal.signal(signal.SIGINT, signal.SIG_IGN)   # Ctrl-C is the parent's to handle (it kills us)
            more: Any = ()
            if job_pipe is not None:
                os.close(job_pipe[1])    # else the job pipe never ends here
                if prepare is not None:
                    try:
                        prepare()
                    except Exception:  # noqa: BLE001, S110 -- an optimisation only: fn meets the error again
                        pass
                got, more = _read_message(job_pipe[0])
                if not got:              # no job came (the parent went on without us)
                    os._exit(0)
            _write_outcome(write_fd, _outcome(fn, (*args, *more)))
            while job_pipe is not None:  # a waiting child's further jobs, until the parent closes the pipe
                got, job = _read_message(job_pipe[0])
                if not got:
                    break
                _write_outcome(write_fd, _outcome(*job))
        except BaseException:  # noqa: BLE001 -- a broken pipe (the parent is gone): nothing to tell
            code = 1
        finally:
            os._exit(code)
    os.close(write_fd)
    return Forked(pid, read_fd, what)
