"""One case of a study = one co-simulation of the StewartPlatform FMU through fmpy, and its metrics.

Each Dask worker process keeps one :class:`WorkerFmu`: the FMU is written from the bytes the client
broadcast (:class:`FmuBlob`, so remote machines need no copy of it), extracted once
(``fmpy.extract``) and instantiated once; between cases the instance is reset (``fmi2Reset``) and
gets the case's parameters, so a case costs its steps and not an unzip and a library load.  After
an fmi2Error/fmi2Fatal the instance is freed and a fresh one made from the same extracted files.

The FMU life cycle per case is the runner's (:mod:`pipelines.fmu_session`): setupExperiment,
parameters, the inputs of t = 0, enter/exit initialization, then at t_k = k h set the inputs
(:data:`pipelines.record.INPUT_NAMES`), ``fmi2DoStep(t_k, h)``, read the outputs
(:data:`pipelines.record.OUTPUT_NAMES`) -- the loads of the pose at t_k -- and ``status``.  A step
the FMU discards (fmi2Discard: pose outside the stroke, near-singular, ...) is counted and left out
of the metrics (the FMU then keeps its previous outputs).

:func:`run_case` never raises: an invalid case, an FMU error or a bug is returned as a result with
``error`` set, so the study goes on.
"""

from __future__ import annotations

import atexit
import ctypes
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
from pipelines.fmu_session import VARIANTS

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
    return ["case", "case_id", "ok", "error", *metrics, "jacobian_cond_max", "status_flags", "steps",
            "valid_steps", "discarded_steps", "sim_time_s", "wall_s", "worker", "record_dir"]


# --------------------------------------------------------------------------------------------
# the per-worker FMU


class WorkerFmu:
    """One extracted FMU and one reusable instance (see the module docstring)."""

    def __init__(self, fmu_file: Path):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave, defaultCallbacks, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE

        self.fmu_file = Path(fmu_file)
        self.md = read_model_description(str(self.fmu_file))
        self.unzip_dir = extract(str(self.fmu_file), unzipdir=tempfile.mkdtemp(prefix="stewart_sweep_fmu_"))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        missing = [n for n in (*rec.INPUT_NAMES, *rec.OUTPUT_NAMES, "status", "variant", "estimate_derivatives")
                   if n not in self.vr]
        if missing:
            raise RuntimeError(f"{self.fmu_file} lacks the variables {missing[:3]} (not a StewartPlatform FMU?)")
        self.param_names = [s.name for s in sc.PARAM_SPECS]
        self.messages: list[str] = []

        def log(_env, _instance, _status, _category, message):
            self.messages.append(message.decode("utf-8", "replace") if message else "")

        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = fmi2CallbackLoggerTYPE(log)
        self._callbacks.allocateMemory = defaultCallbacks.allocateMemory
        self._callbacks.freeMemory = defaultCallbacks.freeMemory
        self._slave_cls = FMU2Slave
        self.slave: Any = None
        self.fresh = False            # instantiated and not used since: no reset needed
        self.instances = 0            # how many times instantiated (tests: once per worker)
        self.resets = 0
        self._new_instance()
        c_uint = ctypes.c_uint
        self._in_vr = (c_uint * len(rec.INPUT_NAMES))(*(self.vr[n] for n in rec.INPUT_NAMES))
        self._out_vr = (c_uint * len(rec.OUTPUT_NAMES))(*(self.vr[n] for n in rec.OUTPUT_NAMES))
        self._status_vr = (c_uint * 1)(self.vr["status"])
        self._param_vr = [self.vr[n] for n in self.param_names]

    def _new_instance(self) -> None:
        self.slave = self._slave_cls(guid=self.md.guid, unzipDirectory=self.unzip_dir,
                                     modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName="sweep")
        self.slave.instantiate(callbacks=self._callbacks, loggingOn=False)
        self.instances += 1
        self.fresh = True

    def _free_instance(self) -> None:
        if self.slave is not None:
            try:
                self.slave.freeInstance()
            except Exception:   # an FMU that failed may refuse; the instance is gone either way
                pass
            self.slave = None

    def _prepare(self) -> None:
        """A clean instance: reset the used one, or make a new one if reset fails."""
        if self.slave is None:
            self._new_instance()
        elif not self.fresh:
            rc = self.slave.fmi2Reset(self.slave.component)
            self.resets += 1
            if rc > rec.FMI_WARNING:
                self._free_instance()
                self._new_instance()
        self.fresh = False
        self.messages.clear()

    def _why(self) -> str:
        bad = [m for m in self.messages if m]
        return f" (FMU says: {bad[-1]})" if bad else ""

    def simulate(self, case: Case) -> dict[str, Any]:
        """Run one case; returns the metrics.  Raises RuntimeError with the FMU's message on failure."""
        from fmpy.fmi2 import fmi2Real

        self._prepare()
        slave = self.slave
        h, n = case.step_size_s, case.n_steps
        extra = np.array([*case.f_ext_N, *case.m_ext_N_m], dtype=float)

        def inputs(k0: int, k1: int) -> tuple[np.ndarray, np.ndarray]:
            t = np.arange(k0, k1) * h         # t_k = k h exactly, as the runner does
            pose, pose_dot, pose_ddot = case.trajectory.sample(t)
            return t, np.ascontiguousarray(np.hstack([pose, pose_dot, pose_ddot, np.broadcast_to(extra, (len(t), 6))]))

        try:
            slave.setupExperiment(startTime=0.0, stopTime=n * h)
            slave.setReal(self._param_vr, [case.params[name] for name in self.param_names])
            slave.setInteger([self.vr["variant"]], [VARIANTS.index(case.variant)])
            slave.setBoolean([self.vr["estimate_derivatives"]], [case.estimate_derivatives])
            _, first = inputs(0, 1)
            slave.setReal(list(self._in_vr), list(first[0]))
            slave.enterInitializationMode()
            slave.exitInitializationMode()
        except Exception as exc:
            self._free_instance()
            raise RuntimeError(f"initialisation failed: {exc}{self._why()}") from None

        dll, comp = slave.dll, slave.component
        set_real, get_real, get_integer, do_step = dll.fmi2SetReal, dll.fmi2GetReal, dll.fmi2GetInteger, dll.fmi2DoStep
        n_in, n_out = len(rec.INPUT_NAMES), len(rec.OUTPUT_NAMES)
        in_vr, out_vr, st_vr = self._in_vr, self._out_vr, self._status_vr
        out_buf = np.zeros(n_out)
        out_ptr = out_buf.ctypes.data_as(ctypes.POINTER(fmi2Real))
        st_buf = (ctypes.c_int * 1)()
        outputs = np.zeros((n, n_out))
        valid = np.zeros(n, dtype=bool)
        flags = 0
        for k0 in range(0, n, CHUNK_STEPS):
            k1 = min(n, k0 + CHUNK_STEPS)
            t, inp = inputs(k0, k1)
            for j in range(k1 - k0):
                row = inp[j]
                rc = set_real(comp, in_vr, n_in, row.ctypes.data_as(ctypes.POINTER(fmi2Real)))
                if rc < rec.FMI_ERROR:
                    rc = max(rc, do_step(comp, float(t[j]), h, 1))
                if rc >= rec.FMI_ERROR:
                    self._free_instance()
                    raise RuntimeError(f"the FMU failed at t = {t[j]:.6g} s (fmi2Status {rc}){self._why()}")
                get_real(comp, out_vr, n_out, out_ptr)
                get_integer(comp, st_vr, 1, st_buf)
                outputs[k0 + j] = out_buf
                valid[k0 + j] = rc <= rec.FMI_WARNING
                flags |= int(st_buf[0])
        slave.terminate()
        ok = outputs[valid]
        lo, hi = case.params["stroke.min_length"], case.params["stroke.max_length"]
        metrics = leg_metrics(ok[:, rec.FORCE], ok[:, rec.LENGTH], ok[:, rec.RATE], (lo, hi))
        metrics["jacobian_cond_max"] = float(np.max(ok[:, rec.COND])) if len(ok) else float("nan")
        metrics["status_flags"] = flags
        metrics["steps"] = n
        metrics["valid_steps"] = int(valid.sum())
        metrics["discarded_steps"] = int(n - valid.sum())
        metrics["sim_time_s"] = n * h
        return metrics

    def close(self) -> None:
        self._free_instance()
        shutil.rmtree(self.unzip_dir, ignore_errors=True)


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
                           "record_dir": ""}
    try:
        fmu = worker_fmu(blob)
        row.update(fmu.simulate(case))
        row["ok"] = True
        if case.record and record_root is not None:
            row["record_dir"] = record_case(case, fmu.fmu_file, Path(record_root))
    except Exception as exc:   # recorded with the case; the study goes on
        detail = str(exc) or type(exc).__name__
        if not isinstance(exc, RuntimeError):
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
                    estimate_derivatives=case.estimate_derivatives, f_ext=case.f_ext_N, m_ext=case.m_ext_N_m,
                    sink_process=False, command=f"stewart sweep (case {case.index})")
    run(cfg, log=lambda _msg: None)
    return str(out)
