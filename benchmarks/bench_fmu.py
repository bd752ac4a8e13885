"""Per-step cost of the StewartPlatform FMU builds, measured side by side in one run.

    python benchmarks/bench_fmu.py [--steps N] [--reps R]

One step = set the 24 Real inputs + fmi2DoStep + get the 61 Real outputs and the Integer status.
Measured for: (a) the native FMU through fmpy's low-level fmi2* calls with preallocated ctypes
arrays; (b) a do-nothing native FMU (same framework and variables, no model: built here) through
the same calls; (c) the native FMU through fmpy's FMU2Slave (lists); (d) the pythonfmu build through
FMU2Slave; (e) the native and do-nothing FMUs in a C host loop (tests/c_host/bench_host.c).
Prints microseconds per step (median of the repetitions) and the ratio (a)/(b): target <= 2.
Builds the FMUs first if they are stale.
"""

from __future__ import annotations

import argparse
import ctypes
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from fmpy import extract, read_model_description  # noqa: E402
from fmpy.fmi2 import FMU2Slave  # noqa: E402

import stewart_core as sc  # noqa: E402
from fmu.build import build_fmu, fmu_path, is_stale  # noqa: E402
from fmu.stewart_platform_interface import variables  # noqa: E402


def poses(n: int, home) -> np.ndarray:
    t = np.arange(n) * 1e-3
    a = np.array([0.02, -0.015, 0.03, 0.05, -0.04, 0.1])
    w = np.array([2.6, 1.8, 4.2, 3.4, 2.2, 1.4])
    arg = np.outer(t, w)
    return np.hstack([home + a * np.sin(arg), a * w * np.cos(arg), -a * w**2 * np.sin(arg),
                      np.zeros((n, 6))])


def _open(fmu: Path):
    md = read_model_description(str(fmu))
    directory = extract(str(fmu))
    slave = FMU2Slave(guid=md.guid, unzipDirectory=directory, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName="bench")
    slave.instantiate(loggingOn=False)
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    vr = {v.name: v.valueReference for v in md.modelVariables}
    spec = variables()
    in_vr = [vr[v.name] for v in spec if v.causality == "input"]
    out_vr = [vr[v.name] for v in spec if v.causality == "output" and v.type == "Real"]
    return slave, md, directory, in_vr, out_vr, [vr["status"]]


def bench_low_level(fmu: Path, u: np.ndarray, reps: int) -> float:
    """fmpy's fmi2* function wrappers with preallocated ctypes arrays."""
    slave, _, _, in_vr, out_vr, status_vr = _open(fmu)
    c = slave.component
    vin = (ctypes.c_uint * len(in_vr))(*in_vr)
    vout = (ctypes.c_uint * len(out_vr))(*out_vr)
    vst = (ctypes.c_uint * 1)(*status_vr)
    values = [(ctypes.c_double * len(in_vr))(*row) for row in u.tolist()]
    out = (ctypes.c_double * len(out_vr))()
    st = (ctypes.c_int * 1)()
    n_in, n_out = len(in_vr), len(out_vr)
    h, t, times = 1e-3, 0.0, []
    for _ in range(reps):
        start = time.perf_counter()
        for row in values:
            slave.fmi2SetReal(c, vin, n_in, row)
            slave.fmi2DoStep(c, t, h, 1)
            slave.fmi2GetReal(c, vout, n_out, out)
            slave.fmi2GetInteger(c, vst, 1, st)
            t += h
        times.append((time.perf_counter() - start) / len(values))
    slave.terminate()
    slave.freeInstance()
    return statistics.median(times) * 1e6


def bench_slave(fmu: Path, u: np.ndarray, reps: int) -> float:
    """fmpy's FMU2Slave methods with Python lists."""
    slave, _, _, in_vr, out_vr, status_vr = _open(fmu)
    rows = [list(map(float, row)) for row in u]
    h, t, times = 1e-3, 0.0, []
    for _ in range(reps):
        start = time.perf_counter()
        for row in rows:
            slave.setReal(in_vr, row)
            slave.doStep(t, h)
            slave.getReal(out_vr)
            slave.getInteger(status_vr)
            t += h
        times.append((time.perf_counter() - start) / len(rows))
    slave.terminate()
    slave.freeInstance()
    return statistics.median(times) * 1e6


def bench_c_host(fmu: Path, steps: int, reps: int, work: Path) -> float | None:
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        return None
    exe = work / "bench_host"
    if not exe.exists():
        subprocess.run([cc, "-O2", "-std=c99", f"-I{REPO / 'fmu' / 'native' / 'fmi2'}", "-o", str(exe),
                        str(REPO / "tests" / "c_host" / "bench_host.c"), "-ldl", "-lm"], check=True)
    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    directory = extract(str(fmu))
    figures = [float(subprocess.run([str(exe), directory, md.coSimulation.modelIdentifier, md.guid, str(steps),
                                     str(vr["actuator_force[1]"]), str(vr["status"])], check=True,
                                    capture_output=True, text=True).stdout) for _ in range(reps)]
    return statistics.median(figures)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000, help="steps per repetition")
    parser.add_argument("--reps", type=int, default=5)
    args = parser.parse_args(argv)
    native = fmu_path()
    if is_stale(native):
        native = build_fmu()
    pyfmu = fmu_path(kind="pythonfmu")
    if is_stale(pyfmu, "pythonfmu"):
        pyfmu = build_fmu(kind="pythonfmu")
    with tempfile.TemporaryDirectory(prefix="bench_fmu_") as tmpd:
        work = Path(tmpd)
        nothing = build_fmu(model="nothing", dest=work / "nothing" / "StewartPlatform.fmu")
        u = poses(args.steps, np.asarray(sc.builtin_params("reference").home_pose))
        low = bench_low_level(native, u, args.reps)
        low0 = bench_low_level(nothing, u, args.reps)
        slave = bench_slave(native, u, args.reps)
        slave0 = bench_slave(nothing, u, args.reps)
        py = bench_slave(pyfmu, u[: max(args.steps // 4, 100)], args.reps)
        c_native = bench_c_host(native, args.steps * 10, args.reps, work)
        c_nothing = bench_c_host(nothing, args.steps * 10, args.reps, work)
    print("per step: set 24 inputs + doStep + get 61 outputs + status (median of "
          f"{args.reps} x {args.steps} steps)")
    print(f"  native FMU, fmpy low-level fmi2* calls, ctypes arrays: {low:8.2f} us")
    print(f"  do-nothing native FMU, same calls:                     {low0:8.2f} us   "
          f"-> native / do-nothing = {low / low0:.2f} (target <= 2)")
    print(f"  native FMU, fmpy FMU2Slave:                            {slave:8.2f} us   (do-nothing {slave0:.2f} us)")
    print(f"  pythonfmu build, fmpy FMU2Slave:                       {py:8.2f} us   "
          f"-> {py / slave:.1f}x the native FMU through FMU2Slave")
    if c_native is not None:
        print(f"  native FMU, C host loop:                               {c_native:8.3f} us   "
              f"(do-nothing {c_nothing:.3f} us)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
