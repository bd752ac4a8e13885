"""The pose-source FMU (tests/c_host/pose_source.c) for the hosts that take the StewartPlatform's
inputs from another FMU: compiled with the system C compiler and zipped once per source content
into the cache.  Its parameters for the scenario: :data:`SCENARIO_PARAMETERS`."""

from __future__ import annotations

import hashlib
import shutil
import subprocess
import zipfile
from pathlib import Path

from compat import scenario
from compat.toolchain import ToolUnavailable

ROOT = Path(__file__).resolve().parents[1]
SOURCE = ROOT / "tests" / "c_host" / "pose_source.c"
FMI_HEADERS = ROOT / "fmu" / "native" / "fmi2"
MODEL = "PoseSource"
#: value references of pose_source.c: the outputs in scenario.INPUTS order, then its parameters
OUTPUT_VRS = (*range(0, 6), *range(7, 13), *range(13, 19))
PARAMETERS = {"home_z": (6, 0.75), "jump_m": (19, 0.5), "lift_m": (20, 0.0), "lift_period_s": (21, 1.0)}
#: the scenario's motion: no step, the smooth lift over the run
SCENARIO_PARAMETERS = {"home_z": float(scenario.params().home_pose[2]), "jump_m": 0.0,
                       "lift_m": scenario.LIFT_M, "lift_period_s": scenario.STOP_S}


def _model_description() -> str:
    outputs = "".join(f'<ScalarVariable name="{n}" valueReference="{vr}" causality="output" '
                      f'variability="continuous" initial="calculated"><Real/></ScalarVariable>'
                      for n, vr in zip(scenario.INPUTS, OUTPUT_VRS, strict=True))
    params = "".join(f'<ScalarVariable name="{n}" valueReference="{vr}" causality="parameter" '
                     f'variability="fixed"><Real start="{start!r}"/></ScalarVariable>'
                     for n, (vr, start) in PARAMETERS.items())
    unknowns = "".join(f'<Unknown index="{i + 1}"/>' for i in range(len(OUTPUT_VRS)))
    return ('<?xml version="1.0" encoding="UTF-8"?>\n<fmiModelDescription fmiVersion="2.0" '
            f'modelName="{MODEL}" guid="{{7e3c2a10-0000-4000-8000-000000000002}}" '
            'variableNamingConvention="structured">'
            f'<CoSimulation modelIdentifier="{MODEL}" canHandleVariableCommunicationStepSize="true"/>'
            f'<ModelVariables>{outputs}{params}</ModelVariables>'
            f'<ModelStructure><Outputs>{unknowns}</Outputs></ModelStructure></fmiModelDescription>\n')


def pose_source_fmu(cache_dir: Path) -> Path:
    """PoseSource.fmu built from the current pose_source.c (linux64), reused while the source is unchanged."""
    digest = hashlib.sha256(SOURCE.read_bytes() + _model_description().encode()).hexdigest()[:12]
    fmu = Path(cache_dir) / f"{MODEL}-{digest}.fmu"
    if fmu.exists():
        return fmu
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        raise ToolUnavailable("no C compiler (cc/gcc) for the pose-source FMU")
    root = Path(cache_dir) / f"{MODEL}-{digest}"
    (root / "binaries" / "linux64").mkdir(parents=True, exist_ok=True)
    proc = subprocess.run([cc, "-shared", "-fPIC", "-O2", "-std=c99", f"-I{FMI_HEADERS}", "-o",
                           str(root / "binaries" / "linux64" / f"{MODEL}.so"), str(SOURCE), "-lm"],
                          capture_output=True, text=True, timeout=300)
    if proc.returncode != 0:
        raise ToolUnavailable(f"pose_source.c does not compile: {proc.stderr.strip()[-300:]}")
    (root / "modelDescription.xml").write_text(_model_description())
    tmp = fmu.with_suffix(".part")
    with zipfile.ZipFile(tmp, "w") as zf:
        for p in sorted(root.rglob("*")):
            if p.is_file():
                zf.write(p, p.relative_to(root).as_posix())
    tmp.replace(fmu)
    return fmu
