"""Running a study's cases on Dask: a local cluster or an existing scheduler, persisting every case.

* :func:`connect` gives a ``distributed.Client``: a ``LocalCluster`` of worker *processes* (one
  thread each: the FMU and the kernel are CPU-bound, and one FMU instance per process keeps the
  FMU's library state private), or the scheduler at ``tcp://HOST:8786``.
* :func:`run_cases` broadcasts the FMU's bytes to every worker once, submits the cases that are not
  finished yet, and writes each result as it arrives to ``<out>/cases/<case_id>.json`` (atomically),
  so an interrupted study loses only the cases in flight: running it again skips the finished ones.
  A case that fails is a finished case with its error (``--retry-failed`` runs those again); a
  task whose worker is lost runs again (:func:`_submit`), and the study goes on.
* What the client keeps of each finished case is its :class:`Summaries` entry (the row without its
  force-speed fronts, about 1 KB); the whole rows stay on disk and :meth:`StudyRun.table` streams
  them back for the results table, so the client's memory per case is small and fixed.

The client writes every file, so workers on other machines need the installed project but not the
output directory.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
import sys
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pipelines.errors import OutputError, UserError

from . import SCHEDULER_TIMEOUT_S
from .case import FmuBlob, run_batch
from .design import Case, Study

#: Default number of local worker processes: the cores, at most 8 (beyond, memory before speed).
MAX_DEFAULT_WORKERS = 8


class ClusterError(UserError):
    """The scheduler cannot be reached or the local cluster cannot start."""


@contextlib.contextmanager
def connect(scheduler: str | None = None, workers: int | None = None,
            timeout_s: float = SCHEDULER_TIMEOUT_S) -> Iterator[Any]:
    """A ``distributed.Client`` for the study: the scheduler at ``scheduler`` (``tcp://HOST:8786``),
    which must answer within ``timeout_s`` (:func:`_probe_scheduler`), or a new local cluster of
    ``workers`` processes (default: the cores, at most 8)."""
    import logging  # here: a study run without Dask does not import it

    from distributed import Client, LocalCluster

    if scheduler:
        _probe_scheduler(scheduler, timeout_s)
        try:
            client = Client(scheduler, timeout=f"{timeout_s}s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise ClusterError(f"--scheduler {scheduler}: cannot connect ({exc})") from None
        try:
            yield client
        finally:
            client.close()
        return
    n = workers or max(1, min(os.cpu_count() or 1, MAX_DEFAULT_WORKERS))
    try:
        with _sigint_ignored():
            # no dashboard, and its HTTP server on a free port: 8787 may be another cluster's
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address="127.0.0.1:0",
                                   scheduler_kwargs={"dashboard": False}, silence_logs=logging.CRITICAL)
    except Exception as exc:   # ports, fork limits, ...: report, do not trace
        raise ClusterError(f"cannot start a local Dask cluster of {n} workers: {exc}") from None
    client = Client(cluster)
    try:
        yield client
    finally:
        # the in-process scheduler logs every task cancelled by Ctrl-C as CRITICAL: not the user's news;
        # and a second Ctrl-C during the close is ignored: interrupting it left the scheduler running
        # with its logs on again, and it logged tracebacks of writes to the closed client
        quiet = logging.getLogger("distributed")
        level = quiet.level
        quiet.setLevel(logging.CRITICAL + 1)
        try:
            with _sigint_ignored():
                client.close()
                cluster.close()
        finally:
            quiet.setLevel(level)


def _probe_scheduler(address: str, timeout_s: float) -> None:
    """Ask ``address`` for its identity, all of it within ``timeout_s``: a port that accepts and never
    answers would hang ``distributed.Client`` for ever (its handshake has no timeout), and another
    service's reply makes it read a frame length out of text (a MemoryError)."""
    import asyncio

    async def identity() -> Any:
        from distributed.comm import connect as comm_connect

        comm = await comm_connect(address, timeout=timeout_s)
        try:
            await comm.write({"op": "identity", "reply": True})
            return await comm.read()
        finally:
            comm.abort()

    why = f"no Dask scheduler answered within {timeout_s:g} s"
    try:
        reply = asyncio.run(asyncio.wait_for(identity(), timeout_s))
    except (Exception, MemoryError) as exc:  # noqa: BLE001 -- whatever a wrong peer makes the comm raise
        detail = "" if isinstance(exc, asyncio.TimeoutError | TimeoutError) else f": {type(exc).__name__}"
        raise ClusterError(f"--scheduler {address}: {why}{detail} (is the address that of a running "
                           "`dask scheduler`?)") from None
    if not (isinstance(reply, dict) and reply.get("type") == "Scheduler"):
        raise ClusterError(f"--scheduler {address}: {why} (it answered, but not as a Dask scheduler)")


@contextlib.contextmanager
def _sigint_ignored() -> Iterator[None]:
    """SIGINT ignored while the local workers start: they inherit it (an ignored signal stays ignored
    across exec, and Python then installs no KeyboardInterrupt handler), so Ctrl-C in a terminal --
    which signals the whole process group -- reaches only the client, which cancels the cases and
    closes the cluster: one line, no traceback of every worker."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def worker_count(client: Any) -> int:
    return len(client.scheduler_info(n_workers=-1).get("workers", {})) if hasattr(client, "scheduler_info") else 0


# --------------------------------------------------------------------------------------------
# per-case persistence


class CaseStore:
    """``<out>/cases/<case_id>.json``, one per finished case, plus ``<out>/study.json``."""

    def __init__(self, out_dir: Path):
        self.out_dir = Path(out_dir)
        self.dir = self.out_dir / "cases"

    def open(self, study: Study, fresh: bool, fmu_sha256: str = "") -> None:
        """Create the directory; refuse one that holds another study, or results of another FMU
        build (unless ``fresh``): finished cases are only reused for the same study and FMU."""
        try:
            self.dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OutputError(f"cannot create {self.dir}: {exc.strerror or exc}") from None
        meta = self.out_dir / "study.json"
        if meta.exists() and not fresh:
            try:
                old = json.loads(meta.read_text())
            except (OSError, json.JSONDecodeError):
                old = {}
            if old.get("digest") != study.digest:
                raise OutputError(f"{self.out_dir} holds the results of another study (or an edited sweep file: "
                                  f"{old.get('sweep_file', '?')}); use --fresh to discard them or --out elsewhere")
            if fmu_sha256 and old.get("fmu_sha256", fmu_sha256) != fmu_sha256:
                raise OutputError(f"{self.out_dir} holds results of another FMU build (sha256 "
                                  f"{old['fmu_sha256'][:12]}, now {fmu_sha256[:12]}); use --fresh to run the study "
                                  "again or --out elsewhere")
        if fresh:                  # the rows and the per-case recordings
            shutil.rmtree(self.dir, ignore_errors=True)
            self.dir.mkdir(parents=True, exist_ok=True)
        self._write(meta, {"name": study.name, "sweep_file": str(study.path), "digest": study.digest,
                           "fmu_sha256": fmu_sha256,
                           "design": study.design, "seed": study.seed, "cases": len(study.cases),
                           "factors": [f.name for f in study.factors], "base": study.base})

    def load(self, warn: Callable[[str], None] | None = None, wanted: set[str] | None = None) -> Summaries:
        """Finished cases (of ``wanted`` case ids, default all) as :class:`Summaries` (a half-written file
        cannot exist: writes are atomic).  A file that is not a finished case -- unreadable, not UTF-8,
        not JSON, not a row of this file's case id (damaged by hand or by a disk) -- is reported
        through ``warn`` and its case runs again."""
        out = Summaries()
        for f in sorted(self.dir.glob("*.json")):
            if wanted is not None and f.stem not in wanted:
                continue
            row, problem = self._read(f)
            if problem:
                if warn is not None:
                    warn(f"{f}: not a finished case ({problem}); the case runs again")
                continue
            out.add(row)
        return out

    @staticmethod
    def _read(f: Path) -> tuple[dict[str, Any], str]:
        """(the row in ``f``, '') or ({}, what is wrong with it)."""
        try:
            row = json.loads(f.read_text(encoding="utf-8"))
        except OSError as exc:
            return {}, f"cannot read it ({exc.strerror or exc})"
        except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
            return {}, f"not JSON text ({type(exc).__name__})"
        if isinstance(row, dict) and row.get("case_id") == f.stem and isinstance(row.get("case"), int):
            return row, ""
        return {}, "not a row with this case id and its case number"

    def read(self, case_id: str) -> dict[str, Any]:
        """The whole row of a finished case (its fronts included)."""
        row, problem = self._read(self.dir / f"{case_id}.json")
        if problem:
            raise OutputError(f"{self.dir / f'{case_id}.json'}: {problem}")
        return row

    def table(self, case_ids: list[str], group: int = 2000) -> Iterator[list[dict[str, Any]]]:
        """The whole rows of ``case_ids`` (in that order), ``group`` at a time: the results table
        streamed from the case files in bounded memory."""
        for i in range(0, len(case_ids), group):
            yield [self.read(cid) for cid in case_ids[i:i + group]]

    def save(self, row: dict[str, Any]) -> None:
        self._write(self.dir / f"{row['case_id']}.json", row)

    @staticmethod
    def _write(path: Path, doc: dict[str, Any]) -> None:
        tmp = path.with_name(path.name + ".tmp")
        try:
            tmp.write_text(json.dumps(doc, default=_jsonable, allow_nan=True))
            tmp.replace(path)
        except OSError as exc:
            raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None


def _jsonable(x: Any) -> Any:
    if hasattr(x, "item"):
        return x.item()
    if hasattr(x, "tolist"):
        return x.tolist()
    return str(x)


# --------------------------------------------------------------------------------------------
# what the client keeps of the finished cases


#: A row's columns a summary leaves out: the force-speed fronts, most of a row's size (6 x 16 pairs
#: as Python lists: about 20 of its 30 KB), merged into :attr:`Summaries.fronts` as the rows arrive.
FRONT_COLUMNS = tuple(f"leg{i + 1}.force_speed" for i in range(6))


#: Points of case fronts :class:`Summaries` collects before merging them into the study's fronts.
MERGE_POINTS = 20_000


class Summaries:
    """The finished cases as the report needs them, in a small, fixed memory per case: a row
    without its fronts, its float columns in ``array('d')`` (8 bytes a value, not a 24-byte float
    object and a dict slot), the others in lists; the study's force-speed front per leg merged as
    rows arrive.  The whole rows stay on disk (``OUT/cases``, the table streams from there).

    A finished case is kept as a :class:`SummaryRow` (a read-only mapping of its columns), a
    failed one as its (small) dict."""

    def __init__(self) -> None:
        import numpy as np

        self._slot: dict[str, int] = {}           # case_id -> slot
        self._cols: dict[str, Any] = {}           # column -> array('d') or list, one entry per slot
        self._failed: dict[int, dict[str, Any]] = {}
        self._case: list[int] = []                # the case number of each slot
        self._fronts = [np.zeros((0, 2)) for _ in FRONT_COLUMNS]
        self._pending: list[list[Any]] = [[] for _ in FRONT_COLUMNS]   # case fronts not merged yet
        self._pending_points = 0

    @property
    def fronts(self) -> list[Any]:
        """Per leg, the force-speed front over the ok cases kept, (k, 2) [m/s, N] by rising speed."""
        self._merge()
        return self._fronts

    def _merge(self) -> None:
        import numpy as np

        from .metrics import force_speed_front

        for i, parts in enumerate(self._pending):
            if parts:
                self._fronts[i] = force_speed_front(np.vstack([self._fronts[i], *parts]))
                parts.clear()
        self._pending_points = 0

    def __len__(self) -> int:
        return len(self._slot)

    def __contains__(self, case_id: str) -> bool:
        return case_id in self._slot

    def add(self, row: dict[str, Any]) -> None:
        """Keep ``row`` (replacing an earlier row of its case: a failed case run again)."""
        from array import array

        import numpy as np

        slot = self._slot.get(row["case_id"])
        if slot is None:
            slot = self._slot[row["case_id"]] = len(self._case)
            self._case.append(row["case"])
            for col in self._cols.values():
                col.append(math.nan if isinstance(col, array) else None)
        self._failed.pop(slot, None)
        if not row.get("ok"):
            self._failed[slot] = {k: v for k, v in row.items() if k not in FRONT_COLUMNS}
            return
        for i, key in enumerate(FRONT_COLUMNS):     # merged a few thousand points at a time (bounded)
            pts = row.get(key)
            if pts:
                self._pending[i].append(np.asarray(pts, dtype=float).reshape(-1, 2))
                self._pending_points += len(pts)
        if self._pending_points > MERGE_POINTS:
            self._merge()
        for key, value in row.items():
            if key in FRONT_COLUMNS:
                continue
            col = self._cols.get(key)
            if col is None:
                col = self._cols[key] = array("d", [math.nan]) * len(self._case) if type(value) is float \
                    else [None] * len(self._case)
            if isinstance(col, array) and type(value) is not float:
                col = self._cols[key] = list(col)        # not a float column after all
            if type(value) is str and key != "case_id":
                value = sys.intern(value)                # engine, worker, policy: one object, not one a case
            col[slot] = value

    def get(self, case_id: str) -> Mapping[str, Any] | None:
        slot = self._slot.get(case_id)
        return None if slot is None else self._row(slot)

    def _row(self, slot: int) -> Mapping[str, Any]:
        return self._failed.get(slot) or SummaryRow(self._cols, slot)

    def rows(self) -> list[Mapping[str, Any]]:
        """Every kept row, in case order."""
        return [self._row(slot) for slot in sorted(range(len(self._case)), key=self._case.__getitem__)]

    def failed(self) -> int:
        return len(self._failed)


class SummaryRow(Mapping):
    """One finished case's columns (but its fronts) in :class:`Summaries`: reads like its dict."""

    __slots__ = ("_cols", "_slot")

    def __init__(self, cols: dict[str, Any], slot: int):
        self._cols, self._slot = cols, slot

    def __getitem__(self, key: str) -> Any:
        return self._cols[key][self._slot]

    def __iter__(self) -> Iterator[str]:
        return iter(self._cols)

    def __len__(self) -> int:
        return len(self._cols)

    def __repr__(self) -> str:
        return f"SummaryRow({dict(self)!r})"


# --------------------------------------------------------------------------------------------
# running


@dataclass
class StudyRun:
    """Outcome of :func:`run_cases`: the finished cases (case order) as the report needs them, and
    what this run did.  ``rows`` are summaries (a row without its force-speed fronts, :class:`Summaries`);
    the study's fronts are ``fronts``, and :meth:`table` gives the whole rows from disk."""

    rows: list[Mapping[str, Any]]
    skipped: int            # finished before this run (resume)
    evaluated: int          # run now
    failed: int             # rows with an error (all, not only this run's)
    interrupted: bool
    wall_s: float
    workers: int
    tasks: int = 0          # Dask tasks this run submitted (resubmissions included)
    resubmitted: int = 0    # tasks run again because their worker was lost
    #: the cross-check, or a function that finishes it (its FMU runs still going on in the study's
    #: second process when the cases were done: :attr:`crosscheck` waits for them)
    crosscheck_due: CrossCheck | Callable[[], CrossCheck] | None = None
    fronts: list[Any] = field(default_factory=list)   # per leg, the study's force-speed front (k, 2) [m/s, N]
    store: CaseStore | None = None
    processes: int = 1      # without Dask: this process, and a forked second one where it ran
    #: the whole rows in case order when this run ran every case of the study without Dask (and
    #: they are few: :data:`HELD_ROWS`): the table is written from them, not read back from OUT/cases
    held_rows: list[dict[str, Any]] | None = None

    @property
    def crosscheck(self) -> CrossCheck | None:
        """The cross-check's cases and mismatches (None without one); the first use may wait for
        the FMU runs of a study's second process."""
        if callable(self.crosscheck_due):
            self.crosscheck_due = self.crosscheck_due()
        return self.crosscheck_due

    @property
    def violations(self) -> list[Mapping[str, Any]]:
        return [r for r in self.rows if r.get("ok") and r.get("violation")]

    def table(self, group: int = 2000) -> Iterator[list[dict[str, Any]]]:
        """The whole rows (fronts included), case order, ``group`` at a time: :attr:`held_rows`, or
        read from ``OUT/cases``."""
        if self.held_rows is not None:
            return (self.held_rows[i:i + group] for i in range(0, len(self.held_rows), group))
        assert self.store is not None
        return self.store.table([r["case_id"] for r in self.rows], group)

    def full_rows(self) -> list[dict[str, Any]]:
        """Every whole row in one list (small studies and tests)."""
        return [r for chunk in self.table() for r in chunk]


@dataclass
class CrossCheck:
    """Cases of this run evaluated again on the FMU; ``mismatches`` (case, column, kernel, fmu) must be empty."""

    cases: list[int]
    mismatches: list[tuple[int, str, Any, Any]]


#: Commanded steps per Dask task (with the kernel about half a second of work): enough to make the
#: scheduling round trip negligible, few enough to keep every worker busy and a lost task cheap.
STEPS_PER_TASK = 200_000
#: Tasks per worker the cases are split into at least (the last tasks finish close together).
TASKS_PER_WORKER = 4
#: Commanded steps below which a study without --scheduler/--workers runs in this process (about a
#: second of kernel work: less than starting a local cluster).
IN_PROCESS_STEPS = 300_000
#: How often a single-case task is run again after its worker was lost before the case is failed.
MAX_LOST = 2
#: At most this many whole rows are kept in memory for the table (:attr:`StudyRun.held_rows`).
HELD_ROWS = 2000


def failed_row(case: Case, error: str) -> dict[str, Any]:
    """The row of a case whose task never returned (its worker died, the task was lost)."""
    return {"case": case.index, "case_id": case.case_id, **case.factors, "ok": False, "error": error}


def batches(cases: list[Case], workers: int, cases_per_task: int | None = None) -> list[list[Case]]:
    """Split ``cases`` into Dask tasks: ``cases_per_task`` each, or by default as many as fit in
    :data:`STEPS_PER_TASK` steps (the first case's length) while giving every worker
    :data:`TASKS_PER_WORKER` tasks."""
    if not cases:
        return []
    if cases_per_task is None:
        try:
            steps = max(1, cases[0].n_steps)
        except UserError:
            steps = 1
        by_steps = max(1, STEPS_PER_TASK // steps)
        cases_per_task = max(1, min(by_steps, -(-len(cases) // (TASKS_PER_WORKER * max(1, workers)))))
    return [cases[i:i + cases_per_task] for i in range(0, len(cases), cases_per_task)]


def run_cases(client: Any, study: Study, blob: FmuBlob | None, out_dir: Path, *, fresh: bool = False,
              retry_failed: bool = False, progress: bool = False,
              on_row: Callable[[dict[str, Any]], None] | None = None, engine: str = "kernel",
              cases_per_task: int | None = None, crosscheck: int = 0, say: Callable[[str], None] | None = None,
              second: SecondProcess | None = None) -> StudyRun:
    """Run the unfinished cases of ``study`` on ``client`` (see the module docstring).

    client: a ``distributed.Client``, or a function returning a context manager that gives one
    (e.g. ``lambda: connect(None, 2)``), entered only if some case is left to run; None runs the
    cases without Dask, in this process and a forked second one (:func:`_run_here`: for studies
    smaller than a cluster's start).  Ctrl-C cancels
    the cases in flight and returns with ``interrupted`` set; the finished ones are on disk.
    crosscheck: with the kernel engine, run that many of this run's cases (a seeded random sample)
    on the FMU as well and compare every metric bitwise (:class:`CrossCheck`).
    second: the second process of a study without Dask, forked before the study was planned
    (:func:`prestart_second_process`); by default it is forked here.
    """
    store = CaseStore(out_dir)
    store.open(study, fresh, blob.sha256 if blob is not None else "")
    done = store.load(lambda m: say(f"stewart-sweep: warning: {m}") if say is not None else None,
                      {c.case_id for c in study.cases})
    pending = [c for c in study.cases
               if c.case_id not in done or (retry_failed and not done.get(c.case_id).get("ok"))]
    skipped = len(study.cases) - len(pending)
    record_root = str((Path(out_dir) / "cases").resolve()) if any(c.record for c in pending) else None
    t0 = time.perf_counter()
    evaluated, interrupted, tasks, again = 0, False, 0, 0
    workers, processes = 0, 1
    check, held_rows = None, None
    if pending and client is None:       # in this process: a small study is done before a cluster starts
        pick = []
        if crosscheck and engine == "kernel" and blob is not None:
            # the sample is drawn before the cases run: its FMU runs go first in the second process
            pick = _sample(study, [c for c in pending if not c.estimate_derivatives], crosscheck)
        held = [] if not skipped and len(pending) <= HELD_ROWS else None
        evaluated, interrupted, fmu_rows, processes = _run_here(pending, blob, record_root, store, done, on_row,
                                                                progress, (skipped, len(study.cases)), engine, pick,
                                                                second, held)
        if held is not None and not interrupted and len(held) == len(study.cases):
            held_rows = sorted(held, key=lambda r: r["case"])
        if pick and not interrupted and isinstance(fmu_rows, _Later):
            later = fmu_rows

            def check() -> CrossCheck:     # StudyRun.crosscheck: when the report needs it
                return _crosscheck(None, study, pending, done, store, blob, crosscheck, (pick, later.rows()))
        elif pick and not interrupted:
            check = _crosscheck(None, study, pending, done, store, blob, crosscheck, (pick, fmu_rows))
    elif pending:
        pbar = _progress(progress, len(pending), skipped, len(study.cases))
        with client() if callable(client) else contextlib.nullcontext(client) as cl:
            workers = worker_count(cl)
            groups = batches(pending, workers, cases_per_task)
            evaluated, interrupted, tasks, again = _submit(cl, groups, blob, record_root, store, done, on_row, pbar,
                                                           engine, say)
            workers = max(workers, worker_count(cl))
            if crosscheck and engine == "kernel" and not interrupted:
                check = _crosscheck(cl, study, pending, done, store, blob, crosscheck)
    return StudyRun(done.rows(), skipped, evaluated, done.failed(), interrupted, time.perf_counter() - t0, workers,
                    tasks, again, check, done.fronts, store, processes, held_rows)


def _is_cancel(exc: BaseException) -> bool:
    return type(exc).__name__ in ("CancelledError", "FutureCancelledError")


def _submit(client: Any, groups: list[list[Case]], blob: FmuBlob | None, record_root: str | None,
            store: CaseStore, done: Summaries, on_row, pbar, engine: str,
            say) -> tuple[int, bool, int, int]:
    """Submit the task groups, persist each row as it arrives; (cases evaluated, interrupted, tasks
    submitted, tasks resubmitted).

    A task whose worker was lost (the worker died, every worker left, the task was cancelled by the
    scheduler) is run again, not failed: a task of several cases as one task per case (so a case that
    kills its worker is found), a one-case task up to :data:`MAX_LOST` times, waiting for a worker to
    come back when none is left.  Only then is the case recorded as failed."""
    from distributed import as_completed

    count, interrupted, submitted, again = [0], False, 0, 0
    # the FMU travels only where it runs: the fmu engine, recording, or derivative estimation
    needs_fmu = engine == "fmu" or any(c.record or c.estimate_derivatives for g in groups for c in g)
    blob_future = client.scatter(blob, broadcast=True, hash=False) if blob is not None and needs_fmu else None
    groups_by_key: dict[str, tuple[list[Case], int]] = {}
    live: dict[str, Any] = {}        # the futures not read yet (a read one is released: its rows are on disk)

    def submit(group: list[Case], lost: int) -> Any:
        nonlocal submitted
        key = f"stewart-cases-{group[0].case_id}-{len(group)}-{time.monotonic_ns()}"
        groups_by_key[key] = (group, lost)
        submitted += 1
        fut = live[key] = client.submit(run_batch, group, blob_future, record_root, engine, key=key, pure=False)
        return fut

    for g in groups:
        submit(g, 0)
    ac = as_completed(list(live.values()))
    try:
        for fut in ac:
            group, lost = groups_by_key.pop(fut.key)
            live.pop(fut.key, None)
            try:
                rows = fut.result()
                fut.release()            # neither the scheduler nor this client keeps a read result
            except Exception as exc:   # KilledWorker, a lost or cancelled task: run it again
                reason = f"{type(exc).__name__}: {exc}".replace("\n", " ")
                if len(group) > 1 or lost < MAX_LOST:
                    again += 1
                    _wait_for_workers(client, say)
                    if _is_cancel(exc) and blob_future is not None:   # the broadcast FMU may be gone with its workers
                        blob_future = client.scatter(blob, broadcast=True, hash=False)
                    for part in ([[c] for c in group] if len(group) > 1 else [group]):
                        ac.add(submit(part, lost + (len(group) == 1)))
                    continue
                rows = [failed_row(group[0], reason)]
            _keep(rows, store, done, on_row, pbar, count)
    except KeyboardInterrupt:
        interrupted = True
        client.cancel(list(live.values()))
    finally:
        if pbar is not None:
            pbar.close()
    return count[0], interrupted, submitted, again


def _keep(rows: list[dict[str, Any]], store: CaseStore, done: Summaries, on_row, pbar,
          count: list[int]) -> None:
    """Persist finished rows (one file each, atomically), count them in ``count[0]`` (as they are
    saved: a Ctrl-C in ``on_row`` leaves the count right) and report them."""
    for row in rows:
        store.save(row)
        done.add(row)
        count[0] += 1
        if on_row is not None:
            on_row(row)
        if pbar is not None:
            pbar.update(1)
            if not row.get("ok"):
                pbar.set_postfix_str(f"failed: {done.failed()}")


@dataclass
class SecondProcess:
    """The second process of a study run without Dask, forked and waiting for its cases
    (:func:`prestart_second_process`), and the case counter it shares with this process."""

    child: Any                 # forked.Waiting
    next_case: Any             # forked.JobNumbers: the case numbers, filled when the cases are known

    @property
    def taking_jobs(self) -> Any:
        """The child, once it was sent its cases and while it has not ended: it takes further jobs
        after them (the study's table: :func:`sweeps.results.write_all`); else None."""
        return self.child if self.child.working else None

    def close(self) -> None:
        """End it: unused (a study run on Dask, an error before the cases), or done.  A child that
        finished its jobs leaves by itself; one still at work is killed."""
        self.child.finish()
        self.next_case.close()


def prestart_second_process(crosscheck: bool) -> SecondProcess | None:
    """Fork the study's second process now, before the study is planned and its FMU checked: while
    this process does that, it imports what its first job needs (with ``crosscheck``: fmpy and the
    FMU session, 0.05 s), then waits for :func:`run_cases` to give it its cases.  None where this
    process cannot fork (:mod:`sweeps.forked`) or has no shared memory; the caller closes it (it is
    killed if no case ran there)."""
    from . import forked

    if not forked.can_fork():
        return None
    numbers = forked.JobNumbers()            # filled with the case numbers once they are known
    child = forked.start_waiting(_second_process, numbers, prepare=_prepare_fmu if crosscheck else None,
                                 what="the study's second process")
    if child is None:
        numbers.close()
        return None
    return SecondProcess(child, numbers)


def _prepare_fmu() -> None:
    """The imports of the cross-check's FMU runs, done while the parent plans the study."""
    import fmpy.fmi2  # noqa: F401

    import pipelines.fmu_session  # noqa: F401


def _run_here(pending: list[Case], blob: FmuBlob | None, record_root: str | None, store: CaseStore,
              done: Summaries, on_row, progress: bool, counts: tuple[int, int], engine: str,
              fmu_sample: list[Case], second: SecondProcess | None = None,
              held: list[dict[str, Any]] | None = None) -> tuple[int, bool, list[dict[str, Any]] | None, int]:
    """The cases without Dask: in this process and, where it can fork (:mod:`sweeps.forked`), in a
    second process on the other core (``second``, forked before the study was planned, or forked
    here).  The second process first runs ``fmu_sample`` on the FMU (the cross-check: loading the
    FMU included, 0.04 s for the payload example's 2 cases), then both take the next case from one
    shared counter until none is left (so the faster one does more); its rows are saved here when it
    ends, and a case it did not finish (it was killed) is run here after it.  Ctrl-C keeps the rows
    saved so far (this process's: the second one's are lost, and run again on resume).  Returns
    (cases evaluated, interrupted, the sample's FMU rows -- a :class:`_Later` when every case ran
    here, so that they are taken from the second process only when the cross-check is needed; None
    where they were not run: the cross-check runs them -- processes used).  counts: (cases skipped,
    cases in the study) for the progress bar; ``held``: a list that gets every row (see
    :attr:`StudyRun.held_rows`).  A second process forked before the study (``second``) is left
    waiting for another job when its cases are done: its owner ends it."""
    from . import forked

    count = [0]
    wanted = len(pending) > 1 or bool(fmu_sample)
    helper, next_case = None, None
    if second is not None and wanted and second.next_case.fill(len(pending)):
        helper, next_case = second.child, second.next_case
        # rows held here: the table is its next job (sweeps.results.write_all), its libraries loaded now
        helper.send(pending, blob, record_root, engine, fmu_sample, held is not None)
    elif second is not None:
        second.close()
    elif wanted:
        next_case = forked.job_numbers(len(pending))
        if next_case is not None:
            helper = forked.start(_second_process, next_case, pending, blob, record_root, engine, fmu_sample,
                                  what="the study's second process")
    if helper is None and next_case is not None:
        next_case.close()
        next_case = None
    pbar = _progress(progress, len(pending), *counts)     # after the fork: its monitor thread would forbid it
    fmu_rows = None
    kept = held.extend if held is not None else (lambda _rows: None)

    def keep(rows: list[dict[str, Any]]) -> None:
        _keep(rows, store, done, on_row, pbar, count)
        kept(rows)

    finished = False
    try:
        mine = 0
        for k in forked.claims(next_case, len(pending)):
            keep(run_batch([pending[k]], blob, record_root, engine))
            mine += 1
        if helper is not None and second is not None and mine == len(pending):
            # every case ran here, so the second process has none (each number goes to one reader):
            # what it still owes is the sample's FMU rows, taken when the cross-check is needed
            # (StudyRun.crosscheck: by the report), not now; until then it goes on to its next job
            # (the table), and this process to the charts, instead of waiting on it
            fmu_rows = _Later(helper, len(fmu_sample))
        elif helper is not None:
            fmu_rows, rows = _second_result(helper, len(fmu_sample))
            keep(rows)
        for case in pending:             # the cases of a second process that died
            if case.case_id not in done:
                keep(run_batch([case], blob, record_root, engine))
        finished = True
    except KeyboardInterrupt:
        return count[0], True, None, 1 + (helper is not None)
    finally:
        if helper is not None:
            if not (finished and second is not None):
                helper.cancel()          # an interrupted run: the second process ends now (else a no-op)
            next_case.close()
        if pbar is not None:
            pbar.close()
    return count[0], False, fmu_rows, 1 + (helper is not None)


def _second_result(helper: Any, n_fmu: int,
                   job: int | None = None) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """(the sample's FMU rows, the rows of the cases it ran) from :func:`_second_process`; a process
    that died gives an error row for each FMU case (the cross-check fails on them) and no rows."""
    from . import forked

    try:
        return helper.result() if job is None else helper.result(job)
    except forked.ChildFailed as exc:
        return [{"ok": False, "error": str(exc)} for _ in range(n_fmu)], []


class _Later:
    """The FMU rows of the second process's first job, taken from it on first use."""

    def __init__(self, helper: Any, n_fmu: int):
        self.helper, self.n_fmu, self._rows = helper, n_fmu, None

    def rows(self) -> list[dict[str, Any]]:
        if self._rows is None:
            self._rows, case_rows = _second_result(self.helper, self.n_fmu, 0)
            if case_rows:              # impossible: every case number was this process's
                raise RuntimeError("the study's second process ran cases this process ran too")
        return self._rows


def _second_process(next_case: Any, pending: list[Case], blob: FmuBlob | None, record_root: str | None,
                    engine: str, fmu_sample: list[Case], table_next: bool = False
                    ) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """The second process of :func:`_run_here`: the sample's FMU rows, then the rows of the cases it
    took.  ``table_next``: the study's table is its next job; it loads the table's libraries first
    (while this process runs cases), so that the table is not a long chain of work after the last
    case, beside the charts, at the end of the command."""
    from . import forked
    from .case import own_worker_fmus

    with own_worker_fmus():
        fmu_rows = _fmu_rows(fmu_sample, blob) if fmu_sample and blob is not None else []
        if table_next:
            from .results import load_table_writer

            load_table_writer()
        rows = [row for k in forked.claims(next_case, len(pending))
                for row in run_batch([pending[k]], blob, record_root, engine)]
    return fmu_rows, rows


def _wait_for_workers(client: Any, say) -> None:
    """Block until the cluster has a worker again (an external cluster's workers may be restarting)."""
    if worker_count(client):
        return
    if say is not None:
        say("stewart-sweep: no worker left: waiting for workers to join (Ctrl-C stops; finished cases are kept)")
    while not worker_count(client):
        time.sleep(0.2)


def _sample(study: Study, cases: list[Case], n: int) -> list[Case]:
    """``n`` of ``cases`` (a random sample seeded by the study's seed), in case order.  Python's
    generator, not numpy's: a study of fixed levels (a full factorial) imports no numpy.random."""
    import random

    if not cases:
        return []
    picks = random.Random(study.seed).sample(range(len(cases)), min(n, len(cases)))
    return [cases[i] for i in sorted(picks)]


def _fmu_rows(cases: list[Case], blob: FmuBlob) -> list[dict[str, Any]]:
    return [run_batch([c], blob, None, "fmu")[0] for c in cases]


def _crosscheck(client: Any, study: Study, pending: list[Case], done: Summaries, store: CaseStore,
                blob: FmuBlob | None, n: int, early: tuple[list[Case], Any] | None = None) -> CrossCheck:
    """Run ``n`` of this run's kernel cases (seeded random sample) on the FMU; compare every metric.
    early: (the sample, its FMU rows or None) drawn before the cases ran (without Dask: the rows from
    :func:`_run_here`'s second process, None where it did not run them); a case of it that failed on
    the kernel is not compared."""
    import math

    from .case import RUN_COLUMNS

    def ran(c: Case) -> bool:
        row = done.get(c.case_id)
        return row is not None and bool(row.get("ok")) and row.get("engine") == "kernel"

    if blob is None:
        return CrossCheck([], [])
    if early is not None:
        pick, fmu_rows = early
        if fmu_rows is None:
            fmu_rows = _fmu_rows(pick, blob)
        kept = [(c, r) for c, r in zip(pick, fmu_rows, strict=True) if ran(c)]
        pick, fmu_rows = [c for c, _ in kept], [r for _, r in kept]
    else:
        pick = _sample(study, [c for c in pending if ran(c)], n)
        if client is None:
            fmu_rows = _fmu_rows(pick, blob)
        else:
            blob_future = client.scatter(blob, broadcast=True, hash=False)
            futures = [client.submit(run_batch, [c], blob_future, None, "fmu", pure=False) for c in pick]
            fmu_rows = [f.result()[0] for f in futures]
    mismatches = []
    for case, fmu_row in zip(pick, fmu_rows, strict=True):
        kernel_row = store.read(case.case_id)          # the whole row: the fronts are compared too
        if not fmu_row.get("ok"):
            mismatches.append((case.index, "ok", True, fmu_row.get("error")))
            continue
        for col, value in kernel_row.items():
            if col in RUN_COLUMNS:
                continue
            other = fmu_row.get(col)
            same = value == other or (isinstance(value, float) and isinstance(other, float)
                                      and math.isnan(value) and math.isnan(other))
            if not same:
                mismatches.append((case.index, col, value, other))
    return CrossCheck([c.index for c in pick], mismatches)


def _progress(enabled: bool, total: int, skipped: int, n: int):
    if not enabled or total == 0:
        return None
    from tqdm import tqdm

    desc = f"cases ({skipped} of {n} already done)" if skipped else "cases"
    return tqdm(total=total, unit="case", file=sys.stderr, desc=desc, dynamic_ncols=True,
                mininterval=0.5, smoothing=0.3)
