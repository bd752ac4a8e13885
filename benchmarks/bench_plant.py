"""Steps per second of the plant FMU alone against the inverse-dynamics FMU, side by side in one run.

    python benchmarks/bench_plant.py [--steps N] [--reps R] [--step S] [--max-substep S]

One step of each FMU through fmpy's low-level fmi2* calls with preallocated ctypes arrays:
* inverse (StewartPlatform): set its 24 Real inputs (a sine motion) + fmi2DoStep + get its Real outputs;
* plant (StewartPlatformPlant): set its 12 Real inputs (static forces plus 1 N of sine) + fmi2DoStep (RK4 with
  ceil(step / max_substep) sub-steps, 4 forward-dynamics evaluations each) + get its Real outputs.
Prints steps per second of each (median of the repetitions, interleaved so that load affects both alike) and
the ratio inverse / plant.  Builds the FMUs into a temporary folder first (this machine's binary).
"""

from __future__ import annotations

import argparse
import ctypes
import statistics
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
from fmu.build import build_fmu  # noqa: E402
from fmu.models import native_model  # noqa: E402


class Runner:
    """One initialized FMU with the value references and ctypes buffers of one step."""

    def __init__(self, fmu: Path, params: dict[str, float]):
        md = read_model_description(str(fmu))
        self.name = md.coSimulation.modelIdentifier
        self.slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu)),
                               modelIdentifier=md.coSimulation.modelIdentifier, instanceName="bench")
        self.slave.instantiate(loggingOn=False)
        self.slave.setupExperiment(startTime=0.0)
        self.slave.enterInitializationMode()
        vr = {v.name: v.valueReference for v in md.modelVariables}
        for name, value in params.items():
            self.slave.setReal([vr[name]], [value])
        self.slave.exitInitializationMode()
        ins = [v.valueReference for v in md.modelVariables if v.causality == "input"]
        outs = [v.valueReference for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
        self.in_vr = (ctypes.c_uint * len(ins))(*ins)
        self.out_vr = (ctypes.c_uint * len(outs))(*outs)
        self.n_in, self.n_out = len(ins), len(outs)
        self.out = (ctypes.c_double * len(outs))()
        self.status_vr = vr["status"]
        self.start = self.slave.getFMUState()   # every repetition from here: the same motion each time

    def run(self, inputs: np.ndarray, h: float) -> float:
        """Seconds for len(inputs) steps from the initial state; raises if a step was not an ordinary one."""
        s = self.slave
        s.setFMUState(self.start)
        self.t = 0.0
        bufs = [(ctypes.c_double * self.n_in)(*row) for row in inputs]
        start = time.perf_counter()
        for buf in bufs:
            s.fmi2SetReal(s.component, self.in_vr, self.n_in, buf)
            s.fmi2DoStep(s.component, self.t, h, 1)
            s.fmi2GetReal(s.component, self.out_vr, self.n_out, self.out)
            self.t += h
        elapsed = time.perf_counter() - start
        if s.getInteger([self.status_vr])[0] != 0:   # a held (cheap) step would flatter the figure
            raise RuntimeError(f"{self.name}: status {s.getInteger([self.status_vr])[0]} at t = {self.t}")
        return elapsed


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000, help="steps per repetition (default %(default)s)")
    parser.add_argument("--reps", type=int, default=5, help="repetitions (default %(default)s)")
    parser.add_argument("--step", type=float, default=1e-3, help="communication step [s] (default %(default)s)")
    parser.add_argument("--max-substep", type=float, default=1e-3,
                        help="the plant's RK4 sub-step bound [s] (default %(default)s: one RK4 step per step)")
    args = parser.parse_args()
    params = sc.builtin_params("reference")
    home = np.asarray(params.home_pose, dtype=float)
    with tempfile.TemporaryDirectory(prefix="bench_plant_") as tmp:
        inverse_fmu = build_fmu(Path(tmp) / "inverse")
        plant_fmu = build_fmu(model="plant", dest=Path(tmp) / f"{native_model('plant').model_identifier}.fmu")
        t = np.arange(args.steps) * args.step
        a, w = np.array([0.02, -0.015, 0.03, 0.05, -0.04, 0.1]), np.array([2.6, 1.8, 4.2, 3.4, 2.2, 1.4])
        arg = np.outer(t, w)
        inverse_in = np.hstack([home + a * np.sin(arg), a * w * np.cos(arg), -a * w**2 * np.sin(arg),
                                np.zeros((args.steps, 6))])
        static = sc.inverse_dynamics(params, home, np.zeros(6), np.zeros(6)).actuator_force_N
        plant_in = np.hstack([static + 1.0 * np.sin(arg), np.zeros((args.steps, 6))])   # open loop: stays near home
        inverse, plant = Runner(inverse_fmu, {}), Runner(plant_fmu, {"max_substep": args.max_substep})
        times_inv, times_plant = [], []
        for _ in range(args.reps):          # interleaved: a load spike hits both
            times_inv.append(inverse.run(inverse_in, args.step))
            times_plant.append(plant.run(plant_in, args.step))
        sps_inv = args.steps / statistics.median(times_inv)
        sps_plant = args.steps / statistics.median(times_plant)
        substeps = int(np.ceil(args.step / args.max_substep))
        print(f"inverse-dynamics FMU: {sps_inv:10.0f} steps/s")
        print(f"plant FMU           : {sps_plant:10.0f} steps/s  ({substeps} RK4 sub-step(s) of "
              f"{args.step / substeps:g} s per {args.step:g} s step)")
        print(f"ratio inverse / plant: {sps_inv / sps_plant:.2f}")
        for r in (inverse, plant):
            r.slave.terminate()
            r.slave.freeInstance()
    return 0


if __name__ == "__main__":
    sys.exit(main())
