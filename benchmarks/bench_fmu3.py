"""The FMI 3.0 FMU against the FMI 2.0 FMU, one step each, side by side in one run.

    python benchmarks/bench_fmu3.py [--steps N] [--reps R]

One step, as the runner makes it: all inputs set (FMI 2.0: fmi2SetReal of 24 scalars; FMI 3.0:
one fmi3SetFloat64 of the five arrays pose[6], pose_dot[6], pose_ddot[6], f_ext[3], m_ext[3]),
doStep, all outputs got (fmi2GetReal of 61 scalars; one fmi3GetFloat64 of actuator_force[6],
leg_length[6], leg_rate[6], leg_accel[6], joint_force[6,3], ujoint_moment[6,3], jacobian_cond)
and status (fmi2GetInteger / fmi3GetInt32), through fmpy's typed C functions with preallocated
ctypes arrays.  The same steps for the do-nothing model (nothing_model.c) under each framework
isolate what the FMI calls cost; the same loop in C hosts (tests/c_host/bench_host.c and
bench3_host.c) measures the FMUs without Python's ctypes.  The four FMUs are stepped in turn
within each repetition (so a busy machine slows them alike); printed: microseconds per step
(median) and the ratios FMI 3 / FMI 2.
Builds the FMUs (host platform) into a temporary folder.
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
from fmpy.fmi3 import FMU3Slave  # noqa: E402

import stewart_core as sc  # noqa: E402
from fmu.build import build_fmu  # noqa: E402
from fmu.build3 import build_fmu3  # noqa: E402
from fmu.fmi3_interface import variables3  # noqa: E402

#: the FMI 3.0 arrays of one step and their sizes, from the interface table (the FMI 2.0 scalars are
#: their elements: value references vr .. vr + size - 1)
_V3 = variables3()
IN3 = [v.value_reference for v in _V3 if v.causality == "input"]
OUT3 = [v.value_reference for v in _V3 if v.causality == "output" and v.type == "Float64"]
STATUS = next(v.value_reference for v in _V3 if v.name == "status")
N_IN = sum(v.size for v in _V3 if v.causality == "input")
N_OUT = sum(v.size for v in _V3 if v.causality == "output" and v.type == "Float64")


def poses(n: int, home) -> np.ndarray:
    t = np.arange(n) * 1e-3
    a = np.array([0.02, -0.015, 0.03, 0.05, -0.04, 0.1])
    w = np.array([2.6, 1.8, 4.2, 3.4, 2.2, 1.4])
    arg = np.outer(t, w)
    return np.hstack([home + a * np.sin(arg), a * w * np.cos(arg), -a * w**2 * np.sin(arg), np.full((n, 6), 10.0)])


class Stepper:
    """One initialised instance and a closure that makes one step from a ctypes row."""

    def __init__(self, fmu: Path):
        md = read_model_description(str(fmu))
        self.fmi3 = md.fmiVersion.startswith("3")
        cls = FMU3Slave if self.fmi3 else FMU2Slave
        self.slave = s = cls(guid=md.guid, unzipDirectory=extract(str(fmu)), modelIdentifier="StewartPlatform",
                             instanceName="bench")
        s.instantiate(loggingOn=False)
        if self.fmi3:
            s.enterInitializationMode(startTime=0.0)
        else:
            s.setupExperiment(startTime=0.0)
            s.enterInitializationMode()
        s.exitInitializationMode()
        self.t = 0.0
        self.out = (ctypes.c_double * N_OUT)()
        self.status = (ctypes.c_int32 * 1)()
        c, out, st = s.component, self.out, self.status
        if self.fmi3:
            vin, vout = (ctypes.c_uint32 * len(IN3))(*IN3), (ctypes.c_uint32 * len(OUT3))(*OUT3)
            vst, n_in3, n_out3 = (ctypes.c_uint32 * 1)(STATUS), len(IN3), len(OUT3)
            e, term, early, last = ctypes.c_bool(), ctypes.c_bool(), ctypes.c_bool(), ctypes.c_double()
            refs = (ctypes.byref(e), ctypes.byref(term), ctypes.byref(early), ctypes.byref(last))
            f = s.dll
            set3, do3, get3, geti3 = f.fmi3SetFloat64, f.fmi3DoStep, f.fmi3GetFloat64, f.fmi3GetInt32

            def step(row, t):
                set3(c, vin, n_in3, row, N_IN)
                do3(c, t, 1e-3, True, *refs)
                get3(c, vout, n_out3, out, N_OUT)
                geti3(c, vst, 1, st, 1)
        else:
            vin, vout = (ctypes.c_uint * N_IN)(*range(N_IN)), (ctypes.c_uint * N_OUT)(*range(OUT3[0], OUT3[0] + N_OUT))
            vst = (ctypes.c_uint * 1)(STATUS)
            f = s.dll
            set2, do2, get2, geti2 = f.fmi2SetReal, f.fmi2DoStep, f.fmi2GetReal, f.fmi2GetInteger

            def step(row, t):
                set2(c, vin, N_IN, row)
                do2(c, t, 1e-3, 1)
                get2(c, vout, N_OUT, out)
                geti2(c, vst, 1, st)
        self.step = step

    def run(self, rows) -> float:
        step, t = self.step, self.t
        start = time.perf_counter()
        for row in rows:
            step(row, t)
            t += 1e-3
        self.t = t
        return (time.perf_counter() - start) / len(rows)


def c_host_us(fmus: dict[str, Path], steps: int, reps: int, work: Path) -> dict[str, float] | None:
    """Microseconds per step of each FMU in a C host loop (tests/c_host/bench_host.c for FMI 2.0,
    bench3_host.c for FMI 3.0: the same inputs and calls without Python), in turn per repetition."""
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        return None
    exes = {}
    for version, source in (("2", "bench_host.c"), ("3", "bench3_host.c")):
        exes[version] = work / f"bench{version}_host"
        subprocess.run([cc, "-O2", "-std=c99", f"-I{REPO / 'fmu' / 'native' / f'fmi{version}'}", "-o",
                        str(exes[version]), str(REPO / "tests" / "c_host" / source), "-ldl", "-lm"], check=True)
    commands = {}
    for name, fmu in fmus.items():
        md = read_model_description(str(fmu))
        version = md.fmiVersion[0]
        extra = [str(OUT3[0]), str(STATUS)] if version == "2" else []
        commands[name] = [str(exes[version]), extract(str(fmu)), "StewartPlatform", md.guid, str(steps), *extra]
    figures: dict[str, list[float]] = {k: [] for k in commands}
    for _ in range(reps):
        for name, cmd in commands.items():
            figures[name].append(float(subprocess.run(cmd, check=True, capture_output=True, text=True).stdout))
    return {k: statistics.median(v) for k, v in figures.items()}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000, help="steps per repetition")
    parser.add_argument("--reps", type=int, default=7)
    args = parser.parse_args(argv)
    u = poses(args.steps, np.asarray(sc.builtin_params("reference").home_pose))
    rows = [(ctypes.c_double * N_IN)(*r) for r in u.tolist()]
    with tempfile.TemporaryDirectory(prefix="bench_fmu3_") as tmpd:
        work = Path(tmpd)
        fmus = {"fmi2": build_fmu(dest=work / "2" / "StewartPlatform.fmu"),
                "fmi2 nothing": build_fmu(model="nothing", dest=work / "2n" / "StewartPlatform.fmu"),
                "fmi3": build_fmu3(dest=work / "3" / "StewartPlatform-fmi3.fmu"),
                "fmi3 nothing": build_fmu3(model="nothing", dest=work / "3n" / "StewartPlatform-fmi3.fmu")}
        steppers = {k: Stepper(p) for k, p in fmus.items()}
        for s in steppers.values():        # warm-up
            s.run(rows[:200])
        times: dict[str, list[float]] = {k: [] for k in steppers}
        for _ in range(args.reps):
            for k, s in steppers.items():
                times[k].append(s.run(rows))
        us = {k: statistics.median(v) * 1e6 for k, v in times.items()}
        c_us = c_host_us(fmus, args.steps * 10, args.reps, work)
    print(f"per step: all inputs set, doStep, all outputs and status got (median of {args.reps} x {args.steps} "
          "steps, fmpy's typed C functions, ctypes arrays)")
    print(f"  FMI 2.0 FMU (24 + 61 scalars): {us['fmi2']:7.2f} us, do-nothing model {us['fmi2 nothing']:6.2f} us")
    print(f"  FMI 3.0 FMU (5 + 7 arrays):    {us['fmi3']:7.2f} us, do-nothing model {us['fmi3 nothing']:6.2f} us")
    print(f"  FMI 3.0 / FMI 2.0: {us['fmi3'] / us['fmi2']:.2f} (model), "
          f"{us['fmi3 nothing'] / us['fmi2 nothing']:.2f} (do-nothing: the calls alone)")
    if c_us is not None:
        print(f"  C host loop: FMI 2.0 {c_us['fmi2']:.3f} us (do-nothing {c_us['fmi2 nothing']:.3f}), "
              f"FMI 3.0 {c_us['fmi3']:.3f} us (do-nothing {c_us['fmi3 nothing']:.3f}); FMI 3.0 / FMI 2.0: "
              f"{c_us['fmi3'] / c_us['fmi2']:.2f} (model), {c_us['fmi3 nothing'] / c_us['fmi2 nothing']:.2f} (calls)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
