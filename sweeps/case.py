"""One case of a study and its metrics (:mod:`sweeps.metrics`), by one of two engines.

* ``kernel`` (the default): :func:`stewart_core.inverse_dynamics_batch` over the case's commanded
  steps, chunk by chunk -- the same C kernel the FMU evaluates, without the FMI calls;
* ``fmu``: one co-simulation of the StewartPlatform FMU through fmpy, by the runner's own
  :class:`pipelines.fmu_session.FmuSession` (setupExperiment, parameters, the inputs of t = 0,
  enter/exit initialization, then at t_k = k h set the inputs, ``fmi2DoStep(t_k, h)``, read the
  outputs -- the loads of the pose at t_k -- and ``status``).  Each Dask worker process keeps one
  :class:`WorkerFmu`: written from the bytes the client broadcast (:class:`FmuBlob`), extracted and
  instantiated once, reset for each case.  A case with ``estimate_derivatives`` always runs on the FMU
  (the estimator is the FMU's).

Both engines give the same metrics, bitwise: the loads of the steps with valid outputs, and the
limits of every commanded step from the kernel's kinematics (a step the FMU discards or holds still
counts against the stroke).  ``stewart sweep --crosscheck`` runs a sample of cases on the FMU to
prove it for each study.

:func:`run_case` and :func:`run_batch` (a Dask task of several cases) never raise: an invalid case,
an FMU error or a bug is returned as a row with ``error`` set, so the study goes on.
"""

from __future__ import annotations

import atexit
import contextlib
import hashlib
import os
import shutil
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

import stewart_core as sc
from pipelines import record as rec
from pipelines.errors import FmuError, UserError
from pipelines.tempdirs import make_owned_dir, owned_prefix, remove_stale
from pipelines.tuning import POLICY_NAMES
from stewart_core import kernel as sc_kernel

from .design import Case
from .metrics import CaseMetrics, metric_columns

N_LEGS = sc.N_LEGS
#: Steps per trajectory evaluation (bounds the memory of a long case).
CHUNK_STEPS = 20_000


@dataclass(frozen=True)
class FmuBlob:
    """An FMU file's bytes and their SHA-256: shipped once to every worker (``scatter(broadcast=True)``)."""

    name: str
    sha256: str
    data: bytes

    @classmethod
    def read(cls, path: Path) -> FmuBlob:
        data = Path(path).read_bytes()
        return cls(Path(path).name, hashlib.sha256(data).hexdigest(), data)


#: Engines (``study --engine``): the C kernel's batch, or a co-simulation of the FMU.
ENGINES = ("kernel", "fmu")

#: Columns of a row that describe how a case ran, not what it gave (left out of the cross-check).
RUN_COLUMNS = ("engine", "wall_s", "worker", "record_dir")


def result_columns() -> list[str]:
    """Columns every case result has (besides its factors), in table order."""
    return ["case", "case_id", "ok", "error", *metric_columns(), "infeasible_pose_policy", *RUN_COLUMNS]


def _commanded(case: Case, k0: int, k1: int) -> tuple[np.ndarray, np.ndarray]:
    """t (n,) and the FMU's input rows (n, 24) of steps k0..k1-1 (t_k = k h exactly, as the runner)."""
    t = np.arange(k0, k1) * case.step_size_s
    pose, pose_dot, pose_ddot = case.trajectory.sample(t)
    extra = np.array([*case.f_ext_N, *case.m_ext_N_m], dtype=float)
    return t, np.hstack([pose, pose_dot, pose_ddot, np.broadcast_to(extra, (len(t), 6))])


def _kernel(case: Case, inputs: np.ndarray) -> sc.InverseDynamicsResult:
    """The kernel on the case's input rows: what :func:`stewart_core.inverse_dynamics_batch` computes
    (the same C call on the same model), with the case's model built once per parameter set."""
    cols = [np.ascontiguousarray(inputs[:, c]) for c in (rec.POSE, rec.POSE_DOT, rec.POSE_DDOT, rec.F_EXT, rec.M_EXT)]
    block = sc_kernel.new_result_block(len(inputs))
    if sc_kernel.evaluate_batch(case.model, *cols, block) >= 0:
        # a non-finite input: the API names the first one
        sc.inverse_dynamics_batch(case.platform, *cols, variant=case.variant)
    return sc_kernel.batch_result(block)


def kernel_valid(r: sc.InverseDynamicsResult) -> np.ndarray:
    """(n,) the steps whose loads the FMU would report as its own (status 0, every output finite):
    the kernel's side of :func:`pipelines.record.valid_steps`."""
    n = len(r.status)
    fields = (r.actuator_force_N, r.joint_force_N, r.ujoint_moment_N_m, r.leg_length_m, r.leg_rate_m_s,
              r.leg_accel_m_s2, r.jacobian_cond)
    ok = np.asarray(r.status) == 0
    if all(np.isfinite(f).all() for f in fields):      # the usual case: one pass a field, not one a row
        return ok
    for f in fields:
        ok &= np.isfinite(np.asarray(f).reshape(n, -1)).all(axis=1)
    return ok


def simulate_kernel(case: Case) -> dict[str, Any]:
    """The case's metrics from the C kernel's batch, chunk by chunk."""
    acc = CaseMetrics(case.geometry)
    for k0 in range(0, case.n_steps, CHUNK_STEPS):
        t, inputs = _commanded(case, k0, min(case.n_steps, k0 + CHUNK_STEPS))
        r = _kernel(case, inputs)
        acc.add_commanded(t, r)
        acc.add_loads(kernel_valid(r), r.actuator_force_N, r.leg_rate_m_s, r.status)
    return acc.result(case.step_size_s)


# --------------------------------------------------------------------------------------------
# the per-worker FMU


class WorkerFmu:
    """One extracted FMU and one reusable instance (see the module docstring): a
    :class:`~pipelines.fmu_session.FmuSession` that every case of this worker resets."""

    def __init__(self, fmu_file: Path):
        from pipelines.fmu_session import FmuSession  # here: a kernel study's process never loads an FMU

        self.fmu_file = Path(fmu_file)
        # a copy of the study's FMU: checked by the client (checked_model_description, when the user
        # gave it) or this project's own build (generated from the interface table, checked fresh by
        # ensure_fmu), so each worker checks its variables, not its XML against the FMI schema again
        self.session = FmuSession.instantiated(self.fmu_file, validate=False)

    @property
    def instances(self) -> int:
        """How many times the FMU was instantiated (once per worker, again after a failed case)."""
        return self.session.instances

    @property
    def resets(self) -> int:
        return self.session.resets

    @property
    def unzip_dir(self) -> str | None:
        return self.session._unzip_dir

    def simulate(self, case: Case) -> dict[str, Any]:
        """Run one case; returns the metrics.  Raises FmuError with the FMU's message on failure."""
        session = self.session
        h, n = case.step_size_s, case.n_steps
        _, first = _commanded(case, 0, 1)
        try:
            # the case's parameters in their flat form, written as they are: the FMU validates them
            session.reset(case.params, h, variant=case.variant, estimate_derivatives=case.estimate_derivatives,
                          stop_time=n * h, first_inputs=first[0], policy=case.policy)
        except FmuError as exc:   # the worker's copy of the FMU is no news in the results table
            raise FmuError(str(exc).removeprefix(f"{self.fmu_file}: ")) from None
        acc = CaseMetrics(case.geometry)
        for k0 in range(0, n, CHUNK_STEPS):
            k1 = min(n, k0 + CHUNK_STEPS)
            t, inp = _commanded(case, k0, k1)
            outputs = np.zeros((k1 - k0, len(rec.OUTPUT_NAMES)))
            status = np.zeros(k1 - k0, dtype=np.int32)
            fmi_status = np.zeros(k1 - k0, dtype=np.int8)
            session.step_batch(k0, t, inp, outputs, status, fmi_status)
            session.take_messages()           # why steps were discarded: not kept by a study
            acc.add_commanded(t, _kernel(case, inp))    # the limits of every commanded step
            valid = rec.valid_steps(fmi_status, status, outputs)   # discarded or held steps: no loads
            acc.add_loads(valid, outputs[:, rec.FORCE], outputs[:, rec.RATE], status)
        return acc.result(h)

    def close(self) -> None:
        self.session.close()


#: The worker process's FMUs by SHA-256 (module state survives between the tasks of one worker).
_WORKER_FMUS: dict[str, WorkerFmu] = {}
#: Where they are written: ``stewart_sweep_<pid>_<random>`` (:mod:`pipelines.tempdirs`), None until the first.
_WORKER_DIR: Path | None = None
WORKER_DIR_PREFIX = "stewart_sweep_"


def worker_fmu(blob: FmuBlob) -> WorkerFmu:
    """This process's :class:`WorkerFmu` for ``blob``, written and extracted on first use (and
    removed when the worker process exits; the folders of workers that were killed are removed by
    the next process that writes one)."""
    global _WORKER_DIR
    fmu = _WORKER_FMUS.get(blob.sha256)
    if fmu is None:
        if _WORKER_DIR is None:
            remove_stale(WORKER_DIR_PREFIX)
            _WORKER_DIR = make_owned_dir(WORKER_DIR_PREFIX)
            atexit.register(_remove_worker_files)
        path = _WORKER_DIR / f"{blob.sha256[:16]}-{blob.name}"
        path.write_bytes(blob.data)
        fmu = _WORKER_FMUS[blob.sha256] = WorkerFmu(path)
    return fmu


def _remove_worker_files() -> None:
    global _WORKER_DIR
    for fmu in _WORKER_FMUS.values():
        fmu.close()
    _WORKER_FMUS.clear()
    if _WORKER_DIR is not None and _WORKER_DIR.name.startswith(owned_prefix(WORKER_DIR_PREFIX)):
        shutil.rmtree(_WORKER_DIR, ignore_errors=True)
    _WORKER_DIR = None


@contextlib.contextmanager
def own_worker_fmus() -> Iterator[None]:
    """For a forked process (:mod:`sweeps.forked`): the FMUs it runs are its own, not the ones it
    inherited from its parent (their instances and files are the parent's), and they are closed and
    their folder removed when the block ends: such a process leaves with ``os._exit``, without the
    exit handler that does it for a worker."""
    global _WORKER_DIR
    _WORKER_FMUS.clear()          # the child's copies of the parent's entries: dropped, not closed
    _WORKER_DIR = None
    try:
        yield
    finally:
        _remove_worker_files()


# --------------------------------------------------------------------------------------------
# the task


def _hostname() -> str:
    """This machine's name, as ``socket.gethostname`` gives it (without importing socket: 3 ms of a
    small study's start, where the name is all it is needed for)."""
    if hasattr(os, "uname"):
        return os.uname().nodename
    import socket

    return socket.gethostname()


def run_case(case: Case, blob: FmuBlob | None, record_root: str | None = None,
             engine: str = "kernel") -> dict[str, Any]:
    """Run ``case`` with ``engine`` (the FMU for a case with ``estimate_derivatives``); the result row
    (factors + metrics).  Never raises.

    record_root: where the per-case MCAP/rrd go (``<record_root>/<case_id>/``) when the study asks
    for them (``study.record``); they are written by the ``stewart run`` runner on the worker.
    """
    t0 = time.perf_counter()
    if case.estimate_derivatives:
        engine = "fmu"
    row: dict[str, Any] = {"case": case.index, "case_id": case.case_id, **case.factors,
                           "ok": False, "error": "", "worker": f"{_hostname()}:{os.getpid()}",
                           "record_dir": "", "infeasible_pose_policy": POLICY_NAMES[case.policy], "engine": engine}
    try:
        case.check()          # the file's validation, wherever the case runs (one message for both engines)
        if engine == "kernel":
            row.update(simulate_kernel(case))
        else:
            if blob is None:
                raise RuntimeError("the fmu engine needs the FMU (no FMU was given)")
            row.update(worker_fmu(blob).simulate(case))
        row["ok"] = True
        if case.record and record_root is not None:
            if blob is None:
                raise RuntimeError("recording a case needs the FMU (no FMU was given)")
            row["record_dir"] = record_case(case, worker_fmu(blob).fmu_file, Path(record_root))
    except Exception as exc:   # recorded with the case; the study goes on
        detail = str(exc) or type(exc).__name__
        if not isinstance(exc, (FmuError, RuntimeError, UserError)):
            import traceback

            detail = f"{type(exc).__name__}: {detail} [{traceback.extract_tb(exc.__traceback__)[-1].name}]"
        row["error"] = detail.replace("\n", " ")
        row["ok"] = False
    row["wall_s"] = time.perf_counter() - t0
    return row


def run_batch(cases: list[Case], blob: FmuBlob | None, record_root: str | None = None,
              engine: str = "kernel") -> list[dict[str, Any]]:
    """Several cases in one Dask task (one scheduling round trip for all of them); their rows."""
    return [run_case(c, blob, record_root, engine) for c in cases]


def record_case(case: Case, fmu_file: Path, root: Path) -> str:
    """MCAP and/or rrd of one case through the ``stewart run`` runner (same inputs, same FMU)."""
    from pipelines.runner import RunConfig, run

    out = root / case.case_id                      # the runner creates it (and refuses a foreign one)
    root.mkdir(parents=True, exist_ok=True)
    platform_file = root / f"{case.case_id}.platform.toml"
    sc.save_params(case.platform, platform_file)
    cfg = RunConfig(trajectory=case.traj_spec, traj_options=dict(case.traj_options), platform=str(platform_file),
                    step_size=case.step_size_s, duration=case.n_steps * case.step_size_s, out_dir=out,
                    sinks=tuple(case.record), quiet=True, progress=False, fmu_path=fmu_file, variant=case.variant,
                    estimate_derivatives=case.estimate_derivatives, policy=POLICY_NAMES[case.policy],
                    f_ext=case.f_ext_N, m_ext=case.m_ext_N_m,
                    sink_process=False, command=f"stewart sweep (case {case.index})")
    run(cfg, log=lambda _msg: None)
    return str(out)
