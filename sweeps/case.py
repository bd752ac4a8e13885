"""One case of a study = one co-simulation of the StewartPlatform FMU through fmpy, and its metrics.

Each Dask worker process keeps one :class:`WorkerFmu`: the FMU is written from the bytes the client
broadcast (:class:`FmuBlob`, so remote machines need no copy of it), extracted and instantiated once
as a :class:`pipelines.fmu_session.FmuSession`; each case resets it (:meth:`FmuSession.reset
<pipelines.fmu_session.FmuSession.reset>`: fmi2Reset, then the case's parameters), so a case costs
its steps and not an unzip and a library load.  After an fmi2Error/fmi2Fatal the next reset makes a
fresh instance from the same extracted files.

The FMU life cycle and the stepping are the runner's (the same FmuSession): setupExperiment,
parameters, the inputs of t = 0, enter/exit initialization, then at t_k = k h set the inputs
(:data:`pipelines.record.INPUT_NAMES`), ``fmi2DoStep(t_k, h)``, read the outputs
(:data:`pipelines.record.OUTPUT_NAMES`) -- the loads of the pose at t_k -- and ``status``.  A step
the FMU gives no valid outputs for (pose outside the stroke, near-singular, ...: fmi2Discard, or
fmi2Warning/fmi2OK with the outputs held and ``status`` set, per the study's
``infeasible_pose_policy``) is counted as discarded and left out of the metrics
(:func:`pipelines.record.valid_steps`).

:func:`run_case` never raises: an invalid case, an FMU error or a bug is returned as a result with
``error`` set, so the study goes on.
"""

from __future__ import annotations

import atexit
import hashlib
import os
import shutil
import socket
import tempfile
import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

import stewart_core as sc
from pipelines import record as rec
from pipelines.errors import FmuError
from pipelines.fmu_session import FmuSession
from pipelines.tuning import POLICY_NAMES

from .design import Case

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


# --------------------------------------------------------------------------------------------
# metrics (one place for their definitions; docs/sweeps.md repeats them for users)


def leg_metrics(force_N: np.ndarray, length_m: np.ndarray, rate_m_s: np.ndarray,
                stroke_m: tuple[float, float]) -> dict[str, float]:
    """Per-leg summary of valid steps: (n, 6) actuator force [N], leg length [m], leg rate [m/s].

    leg{i}.peak_force_N   max_k |F_i(t_k)|
    leg{i}.rms_force_N    sqrt(mean_k F_i(t_k)^2)
    leg{i}.peak_power_W   max_k |F_i(t_k) * dl_i/dt(t_k)|   (mechanical power of the actuator)
    leg{i}.min_length_m, leg{i}.max_length_m
    leg{i}.stroke_use     (max_k l_i - min_k l_i) / (stroke.max_length - stroke.min_length)
    and over the legs: peak_force_max_N, rms_force_max_N, peak_power_max_W, stroke_use_max,
    stroke_margin_m = min over legs and steps of the distance to the nearer stroke end (< 0: outside).
    With no valid step every value is NaN.
    """
    out: dict[str, float] = {}
    lo, hi = stroke_m
    if len(force_N) == 0:
        nan = np.full(N_LEGS, np.nan)
        peak = rms = power = lmin = lmax = use = nan
        margin = np.nan
    else:
        peak = np.max(np.abs(force_N), axis=0)
        rms = np.sqrt(np.mean(force_N * force_N, axis=0))
        power = np.max(np.abs(force_N * rate_m_s), axis=0)
        lmin, lmax = length_m.min(axis=0), length_m.max(axis=0)
        use = (lmax - lmin) / (hi - lo)
        margin = float(min(np.min(lmin - lo), np.min(hi - lmax)))
    for i in range(N_LEGS):
        leg = f"leg{i + 1}"
        out[f"{leg}.peak_force_N"] = float(peak[i])
        out[f"{leg}.rms_force_N"] = float(rms[i])
        out[f"{leg}.peak_power_W"] = float(power[i])
        out[f"{leg}.min_length_m"] = float(lmin[i])
        out[f"{leg}.max_length_m"] = float(lmax[i])
        out[f"{leg}.stroke_use"] = float(use[i])
    out["peak_force_max_N"] = float(np.max(peak))
    out["rms_force_max_N"] = float(np.max(rms))
    out["peak_power_max_W"] = float(np.max(power))
    out["stroke_use_max"] = float(np.max(use))
    out["stroke_margin_m"] = margin
    return out


#: Columns every case result has (besides its factors), in table order.
def result_columns() -> list[str]:
    metrics = list(leg_metrics(np.zeros((0, 6)), np.zeros((0, 6)), np.zeros((0, 6)), (0.0, 1.0)))
    return ["case", "case_id", "ok", "error", *metrics, "jacobian_cond_max", "status_flags", "infeasible_pose_policy",
            "steps", "valid_steps", "discarded_steps", "sim_time_s", "wall_s", "worker", "record_dir"]


# --------------------------------------------------------------------------------------------
# the per-worker FMU


class WorkerFmu:
    """One extracted FMU and one reusable instance (see the module docstring): a
    :class:`~pipelines.fmu_session.FmuSession` that every case of this worker resets."""

    def __init__(self, fmu_file: Path):
        self.fmu_file = Path(fmu_file)
        self.session = FmuSession.instantiated(self.fmu_file)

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
        extra = np.array([*case.f_ext_N, *case.m_ext_N_m], dtype=float)

        def inputs(k0: int, k1: int) -> tuple[np.ndarray, np.ndarray]:
            t = np.arange(k0, k1) * h         # t_k = k h exactly, as the runner does
            pose, pose_dot, pose_ddot = case.trajectory.sample(t)
            return t, np.hstack([pose, pose_dot, pose_ddot, np.broadcast_to(extra, (len(t), 6))])

        _, first = inputs(0, 1)
        try:
            # the case's parameters in their flat form, written as they are: the FMU validates them
            session.reset(case.params, h, variant=case.variant, estimate_derivatives=case.estimate_derivatives,
                          stop_time=n * h, first_inputs=first[0], policy=case.policy)
        except FmuError as exc:   # the worker's copy of the FMU is no news in the results table
            raise FmuError(str(exc).removeprefix(f"{self.fmu_file}: ")) from None
        outputs = np.zeros((n, len(rec.OUTPUT_NAMES)))
        status = np.zeros(n, dtype=np.int32)
        fmi_status = np.zeros(n, dtype=np.int8)
        for k0 in range(0, n, CHUNK_STEPS):
            k1 = min(n, k0 + CHUNK_STEPS)
            t, inp = inputs(k0, k1)
            session.step_batch(k0, t, inp, outputs[k0:k1], status[k0:k1], fmi_status[k0:k1])
            session.take_messages()           # why steps were discarded: not kept by a study
        valid = rec.valid_steps(fmi_status, status, outputs)   # discarded or held steps left out
        ok = outputs[valid]
        lo, hi = case.params["stroke.min_length"], case.params["stroke.max_length"]
        metrics = leg_metrics(ok[:, rec.FORCE], ok[:, rec.LENGTH], ok[:, rec.RATE], (lo, hi))
        metrics["jacobian_cond_max"] = float(np.max(ok[:, rec.COND])) if len(ok) else float("nan")
        metrics["status_flags"] = int(np.bitwise_or.reduce(status)) if n else 0
        metrics["steps"] = n
        metrics["valid_steps"] = int(valid.sum())
        metrics["discarded_steps"] = int(n - valid.sum())
        metrics["sim_time_s"] = n * h
        return metrics

    def close(self) -> None:
        self.session.close()


#: The worker process's FMUs by SHA-256 (module state survives between the tasks of one worker).
_WORKER_FMUS: dict[str, WorkerFmu] = {}


def worker_fmu(blob: FmuBlob) -> WorkerFmu:
    """This process's :class:`WorkerFmu` for ``blob``, written and extracted on first use (and
    removed when the worker process exits)."""
    fmu = _WORKER_FMUS.get(blob.sha256)
    if fmu is None:
        folder = Path(tempfile.gettempdir()) / f"stewart_sweep_{os.getpid()}"
        if not _WORKER_FMUS:
            atexit.register(_remove_worker_files, folder)
        folder.mkdir(exist_ok=True)
        path = folder / f"{blob.sha256[:16]}-{blob.name}"
        path.write_bytes(blob.data)
        fmu = _WORKER_FMUS[blob.sha256] = WorkerFmu(path)
    return fmu


def _remove_worker_files(folder: Path) -> None:
    for fmu in _WORKER_FMUS.values():
        fmu.close()
    _WORKER_FMUS.clear()
    shutil.rmtree(folder, ignore_errors=True)


# --------------------------------------------------------------------------------------------
# the task


def run_case(case: Case, blob: FmuBlob, record_root: str | None = None) -> dict[str, Any]:
    """Run ``case`` on this worker's FMU; the result row (factors + metrics).  Never raises.

    record_root: where the per-case MCAP/rrd go (``<record_root>/<case_id>/``) when the study asks
    for them (``study.record``); they are written by the ``stewart run`` runner on the worker.
    """
    t0 = time.perf_counter()
    row: dict[str, Any] = {"case": case.index, "case_id": case.case_id, **case.factors,
                           "ok": False, "error": "", "worker": f"{socket.gethostname()}:{os.getpid()}",
                           "record_dir": "", "infeasible_pose_policy": POLICY_NAMES[case.policy]}
    try:
        fmu = worker_fmu(blob)
        row.update(fmu.simulate(case))
        row["ok"] = True
        if case.record and record_root is not None:
            row["record_dir"] = record_case(case, fmu.fmu_file, Path(record_root))
    except Exception as exc:   # recorded with the case; the study goes on
        detail = str(exc) or type(exc).__name__
        if not isinstance(exc, (FmuError, RuntimeError)):
            detail = f"{type(exc).__name__}: {detail} [{traceback.extract_tb(exc.__traceback__)[-1].name}]"
        row["error"] = detail.replace("\n", " ")
        row["ok"] = False
    row["wall_s"] = time.perf_counter() - t0
    return row


def record_case(case: Case, fmu_file: Path, root: Path) -> str:
    """MCAP and/or rrd of one case through the ``stewart run`` runner (same inputs, same FMU)."""
    from pipelines.runner import RunConfig, run

    out = root / case.case_id                      # the runner creates it (and refuses a foreign one)
    root.mkdir(parents=True, exist_ok=True)
    platform_file = root / f"{case.case_id}.platform.toml"
    sc.save_params(sc.unflatten_params(case.params, name=f"case{case.index}"), platform_file)
    cfg = RunConfig(trajectory=case.traj_spec, traj_options=dict(case.traj_options), platform=str(platform_file),
                    step_size=case.step_size_s, duration=case.n_steps * case.step_size_s, out_dir=out,
                    sinks=tuple(case.record), quiet=True, progress=False, fmu_path=fmu_file, variant=case.variant,
                    estimate_derivatives=case.estimate_derivatives, policy=POLICY_NAMES[case.policy],
                    f_ext=case.f_ext_N, m_ext=case.m_ext_N_m,
                    sink_process=False, command=f"stewart sweep (case {case.index})")
    run(cfg, log=lambda _msg: None)
    return str(out)
