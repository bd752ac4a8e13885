"""Run a system file (the SSP package or the OSP system structure of :mod:`systems.ssp` /
:mod:`systems.osp`) on an existing co-simulation engine: libcosim through libcosimpy (the default;
loads SSP and OSP) or Ecos through ecospy (loads SSP).  Both run their fixed-step algorithm at the
same step; both hand every output to the connected inputs after all components stepped (Jacobi), so
the two give the same numbers (tests/test_system_engines.py).

Recorded at every communication point from t0: libcosim through a time-series observer (its own
buffer, read once after the run), Ecos through its getters after every step.  A run that the engine
ends early (a component's error) returns what was recorded up to there, with the engine's message."""

from __future__ import annotations

import math
import os
import shutil
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from stewart_core.vocabulary import POSE_AXES
from systems import osp, ssp
from systems.loop import COMPONENTS, LEGS, Loop, Value, platform_from_values
from systems.result import SystemResult

ENGINES = ("libcosim", "ecos")
DEFAULT_ENGINE = "libcosim"

#: SystemResult array -> (instance, variables); Reals
REAL_SIGNALS: dict[str, tuple[str, tuple[str, ...]]] = {
    "pose_ref": ("source", tuple(f"pose.{k}" for k in POSE_AXES)),
    "pose_ref_dot": ("source", tuple(f"pose_dot.{k}" for k in POSE_AXES)),
    "pose_plant": ("plant", tuple(f"pose.{k}" for k in POSE_AXES)),
    "pose_plant_dot": ("plant", tuple(f"pose_dot.{k}" for k in POSE_AXES)),
    "leg_length_ref": ("inverse", tuple(f"leg_length[{i}]" for i in LEGS)),
    "leg_length_plant": ("plant", tuple(f"leg_length[{i}]" for i in LEGS)),
    "force_feedback": ("controller", tuple(f"feedback_force[{i}]" for i in LEGS)),
    "force_total": ("controller", tuple(f"actuator_force[{i}]" for i in LEGS)),
}
INT_SIGNALS: dict[str, tuple[str, str]] = {"status_inverse": ("inverse", "status"), "status_plant": ("plant", "status")}
#: the signals of direct-feedthrough outputs (the inverse's and the controller's outputs, the plant's
#: status, which depends on its input forces).  Ecos re-reads every output after handing the values on,
#: so at a communication point its getters give these for the inputs just received, while libcosim's
#: observer gives the outputs of the step just taken -- the values that were handed on.  Ecos' are
#: reported in libcosim's convention: one point later (the first point is the same in both).
FEEDTHROUGH = ("leg_length_ref", "force_feedback", "force_total", "status_inverse", "status_plant")


class SystemFileError(ValueError):
    """A system file or a run request that cannot be run (one line; the CLI exits 2)."""


class EngineUnavailable(RuntimeError):
    """The engine's Python package (or a library it needs) is not installed."""


@dataclass(frozen=True)
class SystemFile:
    path: Path
    kind: str                                   #: "ssp" (package, its directory or .ssd) | "osp"
    loop: Loop                                  #: the file's parameter values, step and stop time
    sources: dict[str, str] = field(default_factory=dict)   #: instance -> FMU source in the file


def open_system(path: Path) -> SystemFile:
    """Read a system file: an .ssp package, an unpacked package's directory (SystemStructure.ssd),
    an .ssd file, an OspSystemStructure.xml or its directory."""
    path = Path(path)
    if not path.exists():
        raise SystemFileError(f"no such system file: {path}")
    if path.is_dir():
        if (path / ssp.SSD_NAME).is_file():
            kind = "ssp"
        elif (path / osp.FILE_NAME).is_file():
            kind = "osp"
        else:
            raise SystemFileError(f"{path}: neither {ssp.SSD_NAME} nor {osp.FILE_NAME} in the directory")
    elif path.suffix in (".ssp", ".ssd"):
        kind = "ssp"
    elif path.suffix == ".xml":
        kind = "osp"
    else:
        raise SystemFileError(f"{path}: not a system file (.ssp, .ssd, OspSystemStructure.xml or their directory)")
    try:
        loop, sources = (ssp.read if kind == "ssp" else osp.read)(path)
    except (ET.ParseError, OSError, ValueError, KeyError, zipfile.BadZipFile) as exc:   # a damaged file
        raise SystemFileError(f"{path}: cannot read the system description ({type(exc).__name__}: {exc})") from exc
    missing = [i for i in COMPONENTS if i not in loop.parameters]
    if missing:
        raise SystemFileError(f"{path}: not the closed loop of docs/system.md: no component named {', '.join(missing)}")
    if path.suffix != ".ssp":    # an unpacked file: its FMUs lie beside it (an engine's own message names none)
        base = path if path.is_dir() else path.parent
        for instance in COMPONENTS:
            source = sources.get(instance)
            if source and not source.startswith("file:") and not (base / source).is_file():
                raise SystemFileError(f"{path}: the FMU of component {instance!r} ({base / source}) is missing "
                                      "(`stewart system build` writes the shipped loop's)")
    return SystemFile(path, kind, loop, sources)


def _merged(system: SystemFile, changes: dict[str, dict[str, Value]]) -> dict[str, dict[str, Value]]:
    merged = {i: dict(v) for i, v in system.loop.parameters.items()}
    for instance, values in changes.items():
        merged.setdefault(instance, {}).update(values)
    return merged


def _plan(system: SystemFile, step_s: float | None, stop_s: float | None) -> tuple[float, int]:
    step = step_s if step_s is not None else system.loop.step_s
    stop = stop_s if stop_s is not None else system.loop.stop_s
    if step is None or not (step > 0 and math.isfinite(step)):
        raise SystemFileError(f"{system.path}: no usable step size ({step}): give --step")
    if stop is None or not (stop > 0 and math.isfinite(stop)):
        raise SystemFileError(f"{system.path}: no usable stop time ({stop}): give --stop")
    n = round(stop / step)
    if n < 1 or n > 10_000_000:
        raise SystemFileError(f"stop time {stop} s at step {step} s is {n} steps (1 to 10^7)")
    return float(step), int(n)


def run_system(path: Path, engine: str = DEFAULT_ENGINE, step_s: float | None = None, stop_s: float | None = None,
               changes: dict[str, dict[str, Value]] | None = None, record: bool = True,
               replace: dict | None = None) -> SystemResult | int:
    """Run the system file on ``engine`` for round(stop / step) steps, with ``changes`` (instance ->
    name -> value) applied over the file's parameter values and ``replace`` (instance -> f(the file's
    FMU, dest) -> the FMU to use) over its FMUs.  Returns the SystemResult, or with ``record=False``
    (the benchmark) only the number of steps taken."""
    system = open_system(path)
    step, n = _plan(system, step_s, stop_s)
    changes = changes or {}
    unknown = [i for i in (replace or {}) if i not in system.sources]
    if unknown:
        raise SystemFileError(f"{system.path}: no component {', '.join(unknown)} to replace")
    if engine == "libcosim":
        out = _run_libcosim(system, step, n, changes, record, replace)
    elif engine == "ecos":
        out = _run_ecos(system, step, n, changes, record, replace)
    else:
        raise SystemFileError(f"unknown engine {engine!r}: choose from {', '.join(ENGINES)}")
    if not record:
        return out
    columns, message = out
    return _result(system, engine, step, columns, message, _merged(system, changes))


def _result(system: SystemFile, engine: str, step: float, columns: dict[str, np.ndarray], message: str,
            parameters: dict) -> SystemResult:
    total, feedback = columns["force_total"], columns["force_feedback"]
    try:
        rel = os.path.relpath(system.path)
    except ValueError:                          # another drive (Windows)
        rel = str(system.path)
    return SystemResult(
        time_s=columns["time_s"], **{k: columns[k] for k in (*REAL_SIGNALS, *INT_SIGNALS)},
        force_feedforward=total - feedback, engine=engine, step_s=step, system_file=rel,
        platform=platform_from_values(parameters["plant"]),
        fmu_paths={i: Path(system.sources.get(i, f"{m}.fmu")).name for i, m in COMPONENTS.items()},
        parameters=parameters, message=message)


# --------------------------------------------------------------------------------------------
# libcosim


def _import_libcosim():
    try:
        from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    except (ImportError, OSError) as exc:
        raise EngineUnavailable(f"libcosimpy does not load: {exc}") from exc
    log_output_level(CosimLogLevel.ERROR)       # libcosim logs every FMI call at its default level


def prepared(system: SystemFile, step: float, changes: dict, tmp: Path, replace: dict | None = None) -> Path:
    """The file to give the engine: the system file itself, or with ``changes`` (and for OSP another
    base step: libcosim reads the step from the file) a rewritten copy in ``tmp`` -- both engines then
    read the same parameter values from their standard file, as a user's edited file would give.
    ``replace``: instance -> f(the file's FMU, dest) writing the FMU to use instead (a CSV pose source)."""
    replace = replace or {}
    if system.kind == "ssp":
        src = system.path.parent if system.path.suffix == ".ssd" else system.path    # Ecos reads a directory
        if not changes and not replace:
            return src
        out = tmp / "system"
        if src.is_dir():
            shutil.copytree(src, out)
        else:
            with zipfile.ZipFile(src) as zf:
                zf.extractall(out)
        ssd_path = out / ssp.SSD_NAME
        ssd_path.write_text(ssp.with_parameters(ssd_path.read_text(), changes))
        for instance, write in replace.items():
            fmu = out / system.sources[instance]
            shutil.copyfile(write(fmu, tmp / f"{instance}.fmu"), fmu)
        return out
    same_step = system.loop.step_s is not None and abs(system.loop.step_s - step) <= 1e-15
    if not changes and not replace and same_step:
        return osp.file_of(system.path)
    base = osp.file_of(system.path).resolve().parent
    sources = {i: write(base / system.sources[i], tmp / f"{i}.fmu") for i, write in replace.items()}
    out = tmp / osp.FILE_NAME
    out.write_text(osp.rewritten(osp.file_of(system.path), step, changes, sources))
    return out


def _run_libcosim(system: SystemFile, step: float, n: int, changes: dict, record: bool, replace=None):
    _import_libcosim()
    from libcosimpy._internal import get_last_error_message
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimObserver import CosimObserver

    step_ns = round(step * 1e9)
    if abs(step_ns * 1e-9 - step) > 1e-12 * step:
        raise SystemFileError(f"libcosim counts time in ns: step {step} s is not a whole number of ns")
    with tempfile.TemporaryDirectory(prefix="stewart-system-") as tmp:
        path = prepared(system, step, changes, Path(tmp), replace)
        try:
            if system.kind == "ssp":
                execution = CosimExecution.from_ssp_file(str(path), step_size=step_ns)
            else:
                execution = CosimExecution.from_osp_config_file(str(path))
        except AssertionError as exc:           # libcosimpy asserts on a load failure
            raise SystemFileError(f"libcosim cannot load {system.path}: {exc}") from exc
        index = {i.name.decode(): i.index for i in execution.slave_infos()}
        variables = {name: {v.name.decode(): v for v in execution.slave_variables(idx)} for name, idx in index.items()}

        def ref(instance: str, name: str):
            try:
                return index[instance], variables[instance][name].reference
            except KeyError:
                raise SystemFileError(f"{system.path}: no variable {instance}.{name}") from None

        observer = None
        if record:
            observer = CosimObserver.create_time_series(n + 1)
            execution.add_observer(observer)
            for instance, names in REAL_SIGNALS.values():
                for name in names:
                    observer.start_time_series(*ref(instance, name), CosimVariableType.REAL)
            for instance, name in INT_SIGNALS.values():
                observer.start_time_series(*ref(instance, name), CosimVariableType.INTEGER)
        ok = execution.simulate_until(n * step_ns)
        message = "" if ok else f"libcosim ended the run: {get_last_error_message().strip()}"
        done = execution.status().current_time // step_ns
        if not record:
            if not ok:
                raise RuntimeError(message)
            return int(done)
        columns = _libcosim_columns(observer, ref, int(done) + 1)
        return columns, message


def _libcosim_columns(observer, ref, count: int) -> dict[str, np.ndarray]:
    """Every recorded signal from step 0 (libcosimpy's own sample reader drops step 0's sample)."""
    from ctypes import POINTER, c_double, c_int, c_int64, c_size_t, c_uint32

    from libcosimpy._internal import libcosimc, wrap_function
    from libcosimpy.CosimObserver import CosimObserver

    ptr = observer._CosimObserver__ptr          # the observer's C handle (no public accessor)
    readers = {}
    for c_type, fname in ((c_double, "cosim_observer_slave_get_real_samples"),
                          (c_int, "cosim_observer_slave_get_integer_samples")):
        readers[c_type] = wrap_function(lib=libcosimc(), funcname=fname,
                                        argtypes=[POINTER(CosimObserver), c_int, c_uint32, c_int64, c_size_t,
                                                  c_type * count, c_int64 * count, c_int64 * count],
                                        restype=c_int64)

    def samples(c_type, slave: int, vr: int):
        values, steps, times = (c_type * count)(), (c_int64 * count)(), (c_int64 * count)()
        got = readers[c_type](ptr, slave, vr, 0, count, values, steps, times)
        if got != count:
            raise RuntimeError(f"libcosim's observer returned {got} samples of {count}")
        if list(steps) != list(range(count)):
            raise RuntimeError("libcosim's observer returned samples out of step order")
        return np.frombuffer(values, dtype=np.float64 if c_type is c_double else np.intc).copy(), \
            np.frombuffer(times, dtype=np.int64).copy()

    columns: dict[str, np.ndarray] = {}
    time_ns = None
    for key, (instance, names) in REAL_SIGNALS.items():
        cols = []
        for name in names:
            values, time_ns = samples(c_double, *ref(instance, name))
            cols.append(values)
        columns[key] = np.column_stack(cols)
    for key, (instance, name) in INT_SIGNALS.items():
        columns[key] = samples(c_int, *ref(instance, name))[0].astype(np.int64)
    columns["time_s"] = time_ns * 1e-9
    return columns


# --------------------------------------------------------------------------------------------
# Ecos


def _import_ecos():
    import shutil

    if shutil.which("unzip") is None:
        raise EngineUnavailable("Ecos unpacks FMUs with the unzip command, which is not installed (Debian unzip)")
    try:
        from ecospy.lib import EcosLib  # loads libecosc.so (needs libtbb.so.12)
    except (ImportError, OSError) as exc:
        raise EngineUnavailable(f"ecospy does not load: {exc}") from exc
    EcosLib.set_log_level("warn")


def _run_ecos(system: SystemFile, step: float, n: int, changes: dict, record: bool, replace=None):
    if system.kind != "ssp":
        raise SystemFileError(f"Ecos loads SSP packages, not OSP files ({system.path}): run it with --engine libcosim "
                           "or give the .ssp")
    _import_ecos()
    from ecospy import EcosSimulation
    from ecospy.lib import EcosLib

    tmp = tempfile.TemporaryDirectory(prefix="stewart-system-")
    try:
        path = prepared(system, step, changes, Path(tmp.name), replace)
    except Exception:
        tmp.cleanup()
        raise
    try:
        sim = EcosSimulation(step_size=step, ssp_path=str(path))
    except Exception as exc:                    # ecospy raises Exception with the library's last error
        tmp.cleanup()
        raise SystemFileError(f"Ecos cannot load {system.path}: {exc}") from exc
    try:
        if not sim.init(parameter_set=ssp.PARAMETER_SET):
            raise RuntimeError(f"Ecos init failed: {EcosLib.get_last_error()}")
        reals = [f"{instance}::{name}" for instance, names in REAL_SIGNALS.values() for name in names]
        ints = [f"{instance}::{name}" for instance, name in INT_SIGNALS.values()]
        get_real, get_int = sim.get_real, sim.get_integer
        rows_r, rows_i, times = [], [], []

        def sample():
            times.append(sim.get_time())
            rows_r.append([get_real(v) for v in reals])
            rows_i.append([get_int(v) for v in ints])

        message = ""
        if record:
            sample()
        for k in range(n):
            try:
                now = sim.step()
            except Exception as exc:
                message = f"Ecos ended the run at step {k + 1}: {exc}"
                break
            if not now > (k + 0.5) * step:
                message = f"Ecos did not advance at step {k + 1}: {EcosLib.get_last_error()}"
                break
            if record:
                sample()
        if not record:
            if message:
                raise RuntimeError(message)
            return n
        real = np.array(rows_r, dtype=float)
        columns: dict[str, np.ndarray] = {"time_s": np.array(times, dtype=float)}
        col = 0
        for key, (_, names) in REAL_SIGNALS.items():
            columns[key] = real[:, col:col + len(names)]
            col += len(names)
        integer = np.array(rows_i, dtype=np.int64)
        for j, key in enumerate(INT_SIGNALS):
            columns[key] = integer[:, j]
        for key in FEEDTHROUGH:
            columns[key] = np.concatenate([columns[key][:1], columns[key][:-1]])
        return columns, message
    finally:
        try:
            sim.terminate()
        finally:
            sim.free()
            tmp.cleanup()
