"""Per-step cost of the StewartPlatform FMU through fmpy, next to the core's single-pose call.

    python benchmarks/bench_fmu.py [--steps N]

Measures, in one process: (a) set all 24 Real inputs + fmi2DoStep + get all 61 Real outputs and
the status through fmpy's FMU2Slave (ctypes -> status shim -> pythonfmu -> Python slave), and
(b) one ``stewart_core.inverse_dynamics`` call on the same poses.  Prints microseconds per step
(median of 5 repetitions); the target for (a) is <= 150 us.  Builds the FMU first if it is stale.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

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


def bench_fmu(fmu: Path, u: np.ndarray, reps: int) -> float:
    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    spec = variables()
    in_vr = [vr[v.name] for v in spec if v.causality == "input"]
    out_vr = [vr[v.name] for v in spec if v.causality == "output" and v.type == "Real"]
    status_vr = [vr["status"]]
    slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu)),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="bench")
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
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


def bench_core(u: np.ndarray, reps: int) -> float:
    p = sc.builtin_params("reference")
    rows = [(row[0:6], row[6:12], row[12:18], row[18:21], row[21:24]) for row in u.tolist()]
    times = []
    for _ in range(reps):
        start = time.perf_counter()
        for a, b, c, d, e in rows:
            sc.inverse_dynamics(p, a, b, c, d, e)
        times.append((time.perf_counter() - start) / len(rows))
    return statistics.median(times) * 1e6


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000, help="steps per repetition")
    parser.add_argument("--reps", type=int, default=5)
    args = parser.parse_args(argv)
    fmu = fmu_path()
    if is_stale(fmu):
        fmu = build_fmu()
    u = poses(args.steps, np.asarray(sc.builtin_params("reference").home_pose))
    core = bench_core(u, args.reps)
    step = bench_fmu(fmu, u, args.reps)
    print(f"core sc.inverse_dynamics (one pose):                  {core:8.1f} us")
    print(f"FMU via fmpy (set 24 inputs + doStep + get 62 outputs): {step:8.1f} us per step "
          f"(target <= 150 us; FMU overhead {step - core:.1f} us)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
