"""Running a study's cases on Dask: a local cluster or an existing scheduler, persisting every case.

* :func:`connect` gives a ``distributed.Client``: a ``LocalCluster`` of worker *processes* (one
  thread each: the FMU and the kernel are CPU-bound, and one FMU instance per process keeps the
  FMU's library state private), or the scheduler at ``tcp://HOST:8786``.
* :func:`run_cases` broadcasts the FMU's bytes to every worker once, submits the cases that are not
  finished yet, and writes each result as it arrives to ``<out>/cases/<case_id>.json`` (atomically),
  so an interrupted study loses only the cases in flight: running it again skips the finished ones.
  A case that fails is a finished case with its error (``--retry-failed`` runs those again); a
  worker that dies is recorded the same way, and the study goes on.

The client writes every file, so workers on other machines need the installed project but not the
output directory.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import shutil
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pipelines.errors import OutputError, UserError

from .case import FmuBlob, run_case
from .design import Case, Study

#: Default number of local worker processes: the cores, at most 8 (beyond, memory before speed).
MAX_DEFAULT_WORKERS = 8


class ClusterError(UserError):
    """The scheduler cannot be reached or the local cluster cannot start."""


@contextlib.contextmanager
def connect(scheduler: str | None = None, workers: int | None = None, timeout_s: float = 10.0) -> Iterator[Any]:
    """A ``distributed.Client`` for the study: the scheduler at ``scheduler`` (``tcp://HOST:8786``)
    or a new local cluster of ``workers`` processes (default: the cores, at most 8)."""
    from distributed import Client, LocalCluster

    if scheduler:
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
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                               silence_logs=logging.CRITICAL)
    except Exception as exc:   # ports, fork limits, ...: report, do not trace
        raise ClusterError(f"cannot start a local Dask cluster of {n} workers: {exc}") from None
    client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        cluster.close()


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

    def load(self) -> dict[str, dict[str, Any]]:
        """Finished cases by case id (a half-written file cannot exist: writes are atomic)."""
        out: dict[str, dict[str, Any]] = {}
        for f in self.dir.glob("*.json"):
            try:
                row = json.loads(f.read_text())
            except (OSError, json.JSONDecodeError):
                continue               # unreadable: the case runs again
            out[row["case_id"]] = row
        return out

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
# running


@dataclass
class StudyRun:
    """Outcome of :func:`run_cases`: every finished row (case order) and what this run did."""

    rows: list[dict[str, Any]]
    skipped: int            # finished before this run (resume)
    evaluated: int          # run now
    failed: int             # rows with an error (all, not only this run's)
    interrupted: bool
    wall_s: float
    workers: int


def failed_row(case: Case, error: str) -> dict[str, Any]:
    """The row of a case whose task never returned (its worker died, the task was lost)."""
    return {"case": case.index, "case_id": case.case_id, **case.factors, "ok": False, "error": error}


def run_cases(client: Any, study: Study, blob: FmuBlob, out_dir: Path, *, fresh: bool = False,
              retry_failed: bool = False, progress: bool = False,
              on_row: Callable[[dict[str, Any]], None] | None = None) -> StudyRun:
    """Run the unfinished cases of ``study`` on ``client`` (see the module docstring).

    client: a ``distributed.Client``, or a function returning a context manager that gives one
    (e.g. ``lambda: connect(None, 2)``), entered only if some case is left to run.  Ctrl-C cancels
    the cases in flight and returns with ``interrupted`` set; the finished ones are on disk.
    """
    store = CaseStore(out_dir)
    store.open(study, fresh, blob.sha256)
    done = store.load()
    wanted = {c.case_id for c in study.cases}
    done = {k: v for k, v in done.items() if k in wanted}
    pending = [c for c in study.cases if c.case_id not in done or (retry_failed and not done[c.case_id].get("ok"))]
    skipped = len(study.cases) - len(pending)
    record_root = str((Path(out_dir) / "cases").resolve()) if any(c.record for c in pending) else None
    t0 = time.perf_counter()
    evaluated, interrupted = 0, False
    pbar = _progress(progress, len(pending), skipped, len(study.cases))
    workers = 0
    if pending:
        with client() if callable(client) else contextlib.nullcontext(client) as cl:
            evaluated, interrupted = _submit(cl, pending, blob, record_root, store, done, on_row, pbar)
            workers = worker_count(cl)
    rows = sorted(done.values(), key=lambda r: r["case"])
    return StudyRun(rows, skipped, evaluated, sum(not r.get("ok") for r in rows), interrupted,
                    time.perf_counter() - t0, workers)


def _submit(client: Any, pending: list[Case], blob: FmuBlob, record_root: str | None, store: CaseStore,
            done: dict[str, dict[str, Any]], on_row, pbar) -> tuple[int, bool]:
    """Submit ``pending``, persist each row as it arrives; (cases evaluated, interrupted)."""
    from distributed import as_completed

    evaluated, interrupted = 0, False
    blob_future = client.scatter(blob, broadcast=True, hash=False)
    by_key: dict[str, Case] = {}
    futures = []
    for c in pending:
        key = f"stewart-case-{c.case_id}-{time.monotonic_ns()}"
        by_key[key] = c
        futures.append(client.submit(run_case, c, blob_future, record_root, key=key, pure=False))
    try:
        for fut in as_completed(futures):
            case = by_key[fut.key]
            try:
                row = fut.result()
            except Exception as exc:   # KilledWorker, lost task: recorded, the study goes on
                row = failed_row(case, f"{type(exc).__name__}: {exc}".replace("\n", " "))
            store.save(row)
            done[case.case_id] = row
            evaluated += 1
            if on_row is not None:
                on_row(row)
            if pbar is not None:
                pbar.update(1)
                if not row.get("ok"):
                    pbar.set_postfix_str(f"failed: {sum(not r.get('ok') for r in done.values())}")
    except KeyboardInterrupt:
        interrupted = True
        client.cancel(futures)
    finally:
        if pbar is not None:
            pbar.close()
    return evaluated, interrupted


def _progress(enabled: bool, total: int, skipped: int, n: int):
    if not enabled or total == 0:
        return None
    from tqdm import tqdm

    desc = f"cases ({skipped} of {n} already done)" if skipped else "cases"
    return tqdm(total=total, unit="case", file=sys.stderr, desc=desc, dynamic_ncols=True,
                mininterval=0.5, smoothing=0.3)
