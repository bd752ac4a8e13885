"""The error policy of the commands (``stewart`` and ``stewart-sweep``): the exceptions for
conditions a user can fix or must know about, the exit codes, and :func:`run_command`, the one
place that turns them into a one-line message and an exit code.  Anything else is a bug and keeps
its traceback.
"""

from __future__ import annotations

import atexit
import gc
import os
import sys
import threading
from collections.abc import Callable
from typing import NoReturn

import stewart_core as sc

#: Exit codes of every command: done; the FMU or a tool failed; bad usage or input; interrupted.
EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130


class UserError(Exception):
    """A mistake in the command line or an input file (exit code 2)."""


class TrajectoryError(UserError):
    """A trajectory cannot be built: bad option, bad file, bad value.

    The message names the file, line and column (CSV) or the option (CLI/TOML) at fault.
    """


class OutputError(UserError):
    """The output directory or a log file cannot be created or written."""


class FmuError(Exception):
    """The FMU cannot be built, loaded or stepped (exit code 1)."""


def run_command(prog: str, command: Callable[[], int], *, too_large: str) -> int:
    """Run ``command()`` and return its exit code, under the error policy.

    :class:`UserError` and :class:`stewart_core.ParameterError` (bad usage or input): one line
    ``PROG: error: ...`` on stderr, exit 2.  :class:`FmuError`: ``PROG: FMU error: ...``, exit 1.
    MemoryError: ``PROG: error: out of memory (TOO_LARGE)``, exit 2 -- ``too_large`` says what was
    too large and what to try.  Ctrl-C: ``PROG: interrupted``, exit 130.  A closed output pipe
    (``| head``): exit 1 and no message.  Any other exception is a bug: it propagates with its
    traceback.
    """
    try:
        return command()
    except (UserError, sc.ParameterError) as exc:
        print(f"{prog}: error: {first_line(exc)}", file=sys.stderr)
        return EXIT_USAGE
    except FmuError as exc:
        print(f"{prog}: FMU error: {first_line(exc)}", file=sys.stderr)
        return EXIT_FAILED
    except MemoryError:
        print(f"{prog}: error: out of memory ({too_large})", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:    # output piped into `head` and closed: not an error of the command
        return EXIT_FAILED


def exit_process(code: int) -> NoReturn:
    """End a command's process with exit status ``code`` (its scripts and ``python -m``): the exit
    handlers run and the standard streams are flushed, as by ``sys.exit``, and then the process
    ends (``os._exit``) without the interpreter's teardown: with numpy, pyarrow and Pillow loaded,
    freeing every module and object was most of a study's exit (the ``exit`` phase of
    ``benchmarks/bench_sweep_phases.py``: 16 ms of the payload example's 0.4 s), spent on memory the
    system takes back anyway.  The files a command writes are closed when it returns, so nothing
    waits on that teardown.  Where another thread still runs, the interpreter's own exit (which
    waits for it) is used.  Not for a process that goes on (a test calling ``main``)."""
    if threading.active_count() > 1:
        gc.freeze()                # the final collection skips the objects alive now
        sys.exit(code)
    try:
        atexit._run_exitfuncs()    # what Py_Finalize would run first: temporary files, logging
    finally:
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):   # a closed pipe (`| head`), a closed stream
                pass
        os._exit(code)


def first_line(exc: BaseException) -> str:
    """The first line of an exception's message (an error message is one line), or its type name."""
    lines = str(exc).strip().splitlines()
    return lines[0] if lines else type(exc).__name__


def described(exc: BaseException) -> str:
    """``Type: first line of the message`` (just ``Type`` for an empty message): an exception from a
    library, named in one line."""
    lines = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {lines[0]}" if lines else type(exc).__name__
