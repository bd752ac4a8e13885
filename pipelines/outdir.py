"""The output directory of a run: one writer at a time, and a finished run is never destroyed.

* **Lock.** ``<parent>/.<name>.lock`` is locked with ``fcntl.flock`` (exclusive, non-blocking) for
  the whole run, so a second run on the same directory fails at once instead of interleaving its
  records into the same files.  The lock file sits beside the directory (not in it) because a
  replacement swaps the directory itself.  The kernel drops the lock when the process dies, so a
  killed run leaves at most a stale, unlocked lock file, which the next run reuses.  (:class:`DirLock`;
  a study locks its output directory the same way.)
* **Refuse.** A directory that already holds a run (``run.mcap``, ``run.rrd`` or ``summary.json``)
  or anything else is refused unless ``replace`` is asked for; ``replace`` only replaces a
  directory that holds nothing but run files.
* **Replace after success.** A replacing run writes into ``<name>.replacing`` beside the
  directory; only when it has finished (not failed, not interrupted) is the old directory moved
  aside, the new one renamed into place and the old one deleted.  A failed replacement leaves the
  earlier run untouched and the new partial logs in ``<name>.replacing``.
"""

from __future__ import annotations

import errno
import os
import shutil
from pathlib import Path

from .errors import OutputError

#: Files a run directory may hold (anything else: not a run directory, never replaced).
RUN_FILES = frozenset({"run.mcap", "run.rrd", "summary.json", "summary.json.tmp", ".write-test"})


class OutputDir:
    """Claim ``final`` for one run.  ``write_dir`` is where the sinks write; call :meth:`commit`
    when the run is over (``success`` decides whether a replacement happens) and :meth:`release`
    always (idempotent)."""

    def __init__(self, final: Path, replace: bool = False):
        self.final = Path(final)
        self.replacing = False
        self.created = False              # whether this run created ``final`` (then abandon removes it)
        self._lock = DirLock(self.final, "stewart run")
        try:
            self.write_dir = self._prepare(replace)
            _probe(self.write_dir)
        except BaseException:
            self.release()
            raise

    def _prepare(self, replace: bool) -> Path:
        final = self.final
        if final.exists() and not final.is_dir():
            raise OutputError(f"cannot create the output directory {final}: a file of that name exists")
        entries = sorted(p.name for p in final.iterdir()) if final.is_dir() else []
        if not entries:
            try:
                self.created = not final.exists()
                final.mkdir(exist_ok=True)
            except OSError as exc:
                raise OutputError(f"cannot create the output directory {final}: {exc.strerror or exc}") from None
            return final
        foreign = [e for e in entries if e not in RUN_FILES]
        if foreign:
            raise OutputError(f"{final} is not empty and is not a run directory (it holds {foreign[0]!r}"
                              f"{f' and {len(foreign) - 1} more' if len(foreign) > 1 else ''}); choose another --out")
        if not replace:
            raise OutputError(f"{final} already holds a run; choose another --out, or add --replace to replace it "
                              "once the new run has finished")
        self.replacing = True
        staging = final.with_name(final.name + ".replacing")
        shutil.rmtree(staging, ignore_errors=True)     # left by an earlier failed replacement (we hold the lock)
        try:
            staging.mkdir()
        except OSError as exc:
            raise OutputError(f"cannot create {staging}: {exc.strerror or exc}") from None
        return staging

    def commit(self, success: bool) -> str:
        """Finish the directory switch.  Returns a note for the user ('' if none)."""
        if not self.replacing:
            return ""
        if not success:
            return (f"the earlier run in {self.final} was kept; this run's logs are in {self.write_dir}")
        old = self.final.with_name(self.final.name + f".old-{os.getpid()}")
        try:
            os.rename(self.final, old)
            os.rename(self.write_dir, self.final)
        except OSError as exc:
            if old.exists() and not self.final.exists():
                os.rename(old, self.final)
            raise OutputError(f"replacing {self.final} failed ({exc.strerror or exc}); the new run's logs are in "
                              f"{self.write_dir}") from None
        self.write_dir = self.final
        shutil.rmtree(old, ignore_errors=True)
        return ""

    def abandon(self) -> None:
        """The run never started (e.g. the FMU failed to load): remove what this run created."""
        for name in RUN_FILES:
            (self.write_dir / name).unlink(missing_ok=True)
        if self.replacing or self.created:
            try:
                self.write_dir.rmdir()
            except OSError:
                pass

    def release(self) -> None:
        self._lock.release()

    def __enter__(self) -> OutputDir:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


class DirLock:
    """``<parent>/.<name>.lock`` of ``directory``, locked with ``fcntl.flock`` (exclusive,
    non-blocking) until :meth:`release` (idempotent) or the process's death: one writer at a time
    (``who`` names it in the refusal: "stewart run", "study").  The parent directory is created."""

    def __init__(self, directory: Path, who: str):
        self.directory = Path(directory)
        self.who = who
        self.path = self.directory.parent / f".{self.directory.name}.lock"
        self._fd: int | None = None
        try:
            self.directory.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OutputError(f"cannot create the output directory {self.directory}: {exc.strerror or exc}") from None
        self._acquire()

    def _acquire(self) -> None:
        import fcntl

        while True:
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            except OSError as exc:
                raise OutputError(f"cannot create the lock file {self.path}: {exc.strerror or exc}") from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as exc:
                holder = _read_pid(fd)
                os.close(fd)
                if exc.errno in (errno.EWOULDBLOCK, errno.EACCES):
                    raise OutputError(f"another {self.who} is writing to {self.directory} (lock {self.path} held"
                                      f"{f' by pid {holder}' if holder else ''}); wait for it or choose "
                                      "another --out") from None
                raise OutputError(f"cannot lock {self.path}: {exc.strerror or exc}") from None
            # the file may have been unlinked by its previous holder between our open and flock:
            # then we hold a lock nobody else can see; start over on the current file
            try:
                same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if same:
                self._fd = fd
                try:
                    os.ftruncate(fd, 0)
                    os.write(fd, f"{os.getpid()}\n".encode())   # who holds it, for the message above
                except OSError as exc:                          # a full disk: the writer could not write either
                    self.release()                              # (removes the file we could not write)
                    raise OutputError(f"cannot write the lock file {self.path}: {exc.strerror or exc}") from None
                return
            os.close(fd)

    def release(self) -> None:
        fd, self._fd = self._fd, None
        if fd is None:
            return
        try:
            os.unlink(self.path)    # while still holding it: see _acquire for the race this closes
        except OSError:
            pass
        os.close(fd)

    def __enter__(self) -> DirLock:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


def _probe(path: Path) -> None:
    probe = path / ".write-test"
    try:
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise OutputError(f"the output directory {path} is not writable: {exc.strerror or exc}") from None


def _read_pid(fd: int) -> str:
    try:
        return os.pread(fd, 32, 0).decode("ascii", "replace").strip()
    except OSError:
        return ""
