"""Write an FMI cross-check folder for a reference trajectory:  ``python -m fmu.crosscheck OUTDIR``.

Layout (FMI cross-check repository rules): ``OUTDIR/fmus/2.0/cs/linux64/stewart-fmu/<version>/
StewartPlatform/`` with the FMU, ``StewartPlatform_in.csv`` (inputs), ``StewartPlatform_ref.csv``
(reference outputs from :func:`stewart_core.inverse_dynamics`, computed independently of the FMU),
``StewartPlatform_ref.opt`` and ``ReadMe.txt``.  The reference rows follow the cross-check
convention that the output at t_k belongs to the input at t_k; the trajectory is a smooth,
slowly varying motion, sampled every 10 ms over 2 s.
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

import numpy as np

import stewart_core as sc

from .build import build_fmu, fmu_path, is_stale
from .stewart_platform_interface import MODEL_IDENTIFIER, output_values, variables

START, STOP, STEP = 0.0, 2.0, 0.01
#: version of the exporting tool (this project) in the cross-check path
TOOL_VERSION = "0.1.0"
#: Outputs written to the reference file (a representative subset keeps the files small).
REF_OUTPUTS = ([f"actuator_force[{i}]" for i in range(1, 7)] + [f"leg_length[{i}]" for i in range(1, 7)]
               + ["jacobian_cond"])


def reference_inputs(times: np.ndarray, params: sc.PlatformParams) -> np.ndarray:
    """Inputs (pose, exact pose_dot/pose_ddot, zero wrench) at ``times`` [s]: shape (N, 24)."""
    a = np.array([0.02, -0.015, 0.03, 0.05, -0.04, 0.1])
    w = np.array([1.3, 0.9, 2.1, 1.7, 1.1, 0.7]) * 2.0
    phi = np.array([0.0, 0.5, 0.2, 1.0, -0.3, 0.8])
    arg = np.outer(times, w) + phi
    pose = np.asarray(params.home_pose) + a * np.sin(arg)
    return np.hstack([pose, a * w * np.cos(arg), -a * w**2 * np.sin(arg), np.zeros((len(times), 6))])


def write_crosscheck(out_dir: str | Path, fmu: Path | None = None) -> Path:
    """Write the cross-check model folder under ``out_dir``; returns the model folder."""
    if fmu is None:
        fmu = fmu_path()
        if is_stale(fmu):
            fmu = build_fmu()
    model_dir = Path(out_dir) / "fmus" / "2.0" / "cs" / "linux64" / "stewart-fmu" / TOOL_VERSION / MODEL_IDENTIFIER
    model_dir.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(fmu, model_dir / f"{MODEL_IDENTIFIER}.fmu")

    params = sc.builtin_params("reference")
    times = np.round(np.arange(START, STOP + STEP / 2, STEP), 12)
    u = reference_inputs(times, params)
    input_names = [v.name for v in variables() if v.causality == "input"]
    _write_csv(model_dir / f"{MODEL_IDENTIFIER}_in.csv", ["time", *input_names], np.column_stack([times, u]))

    index = {name: i for i, name in enumerate(v.name for v in variables() if v.causality == "output")}
    rows = []
    for t, row in zip(times, u, strict=True):
        r = sc.inverse_dynamics(params, row[0:6], row[6:12], row[12:18], row[18:21], row[21:24])
        flat = output_values(r)
        rows.append([t, *(flat[index[n]] for n in REF_OUTPUTS)])
    _write_csv(model_dir / f"{MODEL_IDENTIFIER}_ref.csv", ["time", *REF_OUTPUTS], np.array(rows))

    (model_dir / f"{MODEL_IDENTIFIER}_ref.opt").write_text(
        f"StartTime,{START}\nStopTime,{STOP}\nStepSize,{STEP}\nRelTol,1e-6\n")
    (model_dir / "ReadMe.txt").write_text(
        f"{MODEL_IDENTIFIER}: inverse dynamics of a 6-UPS Stewart platform (reference platform).\n"
        "Inputs: pose, its exact first and second derivatives (smooth sinusoidal motion about the home\n"
        "pose), zero external wrench; see StewartPlatform_in.csv.  Reference outputs computed with\n"
        "stewart_core.inverse_dynamics (not through the FMU); the FMU reproduces them to round-off.\n"
        "Outputs are direct feedthrough: the output at t belongs to the input at t.\n"
        "Co-simulation, communication step 0.01 s; native C FMU (no Python or other runtime needed).\n")
    return model_dir


def _write_csv(path: Path, header: list[str], data: np.ndarray) -> None:
    lines = [",".join(f'"{h}"' if ("[" in h or "." in h) else h for h in header)]
    lines += [",".join(repr(float(x)) for x in row) for row in data]
    path.write_text("\n".join(lines) + "\n")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m fmu.crosscheck", description=__doc__.splitlines()[0])
    parser.add_argument("out_dir", help="root of the cross-check tree to write")
    args = parser.parse_args(argv)
    print(write_crosscheck(args.out_dir))
    return 0


if __name__ == "__main__":
    sys.exit(main())
