"""What only the native build promises (its binaries' exports and dependencies: test_fmu_binaries.py):
its sources/ compile; instantiate/free does not leak; a libcosim co-simulation of two FMUs runs through an
out-of-stroke segment with forces equal to the core; and the win64 DLL steps under wine."""

from __future__ import annotations

import ctypes
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import psutil
import pytest
from fmpy.fmi2 import FMU2Slave
from system_tools import require
from test_fmu_support import built_fmu, core_outputs, unzipped

import stewart_core as sc
from fmu import native_build

REF = sc.builtin_params("reference")
FMI_HEADERS = Path(__file__).resolve().parents[1] / "fmu" / "native" / "fmi2"
POSE_SOURCE = Path(__file__).parent / "c_host" / "pose_source.c"
def _entries() -> dict[str, bytes]:
    with zipfile.ZipFile(built_fmu("native")) as zf:
        return {n: zf.read(n) for n in zf.namelist()}


def test_sources_compile_into_a_working_fmu(tmp_path):
    """An importer compiles sources/ with only `-I sources`: the result steps like the shipped binary."""
    cc = require("cc")
    sources = tmp_path / "sources"
    sources.mkdir()
    for name, data in _entries().items():
        if name.startswith("sources/"):
            (sources / name[len("sources/"):]).write_bytes(data)
    lib = tmp_path / "rebuilt.so"
    subprocess.run([*cc, "-shared", "-fPIC", "-O2", f"-I{sources}", "-o", str(lib),
                    *sorted(str(p) for p in sources.glob("*.c")), "-lm"], check=True, timeout=120)
    directory, md = unzipped("native")
    copy = tmp_path / "fmu"
    shutil.copytree(directory, copy)
    shutil.copyfile(lib, copy / "binaries" / "linux64" / "StewartPlatform.so")
    slave = FMU2Slave(guid=md.guid, unzipDirectory=str(copy), modelIdentifier="StewartPlatform", instanceName="src")
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    vr = {v.name: v.valueReference for v in md.modelVariables}
    force = slave.getReal([vr[f"actuator_force[{i}]"] for i in range(1, 7)])
    np.testing.assert_allclose(force, core_outputs(REF, REF.home_pose)[0][:6], rtol=1e-12)
    slave.terminate()
    slave.freeInstance()


def test_instantiate_free_cycles_do_not_grow_memory():
    directory, md = unzipped("native")
    lib = ctypes.CDLL(str(Path(directory) / "binaries" / "linux64" / "StewartPlatform.so"))
    from fmpy.fmi2 import calloc as fmpy_calloc
    from fmpy.fmi2 import (
        fmi2CallbackAllocateMemoryTYPE,
        fmi2CallbackFreeMemoryTYPE,
        fmi2CallbackFunctions,
        fmi2CallbackLoggerTYPE,
    )
    from fmpy.fmi2 import free as fmpy_free

    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(lambda *a: None)
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy_calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy_free)
    lib.fmi2Instantiate.restype = ctypes.c_void_p
    lib.fmi2Instantiate.argtypes = [ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p,
                                    ctypes.POINTER(fmi2CallbackFunctions), ctypes.c_int, ctypes.c_int]
    for name in ("fmi2FreeInstance", "fmi2SetupExperiment", "fmi2EnterInitializationMode",
                 "fmi2ExitInitializationMode", "fmi2DoStep"):
        getattr(lib, name).argtypes = [ctypes.c_void_p] + {
            "fmi2SetupExperiment": [ctypes.c_int, ctypes.c_double, ctypes.c_double, ctypes.c_int, ctypes.c_double],
            "fmi2DoStep": [ctypes.c_double, ctypes.c_double, ctypes.c_int]}.get(name, [])
    guid = md.guid.encode()
    pose_z_nan = (ctypes.c_uint * 1)(2)

    def cycle(n):
        for _ in range(n):
            c = lib.fmi2Instantiate(b"cycle", 1, guid, None, ctypes.byref(cb), 0, 0)
            assert c
            lib.fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0)
            lib.fmi2EnterInitializationMode(c)
            lib.fmi2ExitInitializationMode(c)
            lib.fmi2SetReal(ctypes.c_void_p(c), pose_z_nan, ctypes.c_size_t(1), (ctypes.c_double * 1)(float("nan")))
            assert lib.fmi2DoStep(c, 0.0, 0.001, 1) == 0          # held (the default policy), with its logged notice
            lib.fmi2FreeInstance(c)

    process = psutil.Process()
    cycle(200)                                                     # warm up the allocator
    before = process.memory_info().rss
    cycle(1000)
    growth = process.memory_info().rss - before
    assert growth < 256 * 1024, f"RSS grew {growth} bytes over 1,000 instantiate/free cycles"


# ------------------------------------------------------------------ libcosim co-simulation

def _pose_source_fmu(tmp_path: Path) -> Path:
    cc = require("cc")
    root = tmp_path / "PoseSource"
    (root / "binaries" / "linux64").mkdir(parents=True)
    subprocess.run([*cc, "-shared", "-fPIC", "-O2", "-std=c99", f"-I{FMI_HEADERS}", "-o",
                    str(root / "binaries" / "linux64" / "PoseSource.so"), str(POSE_SOURCE), "-lm"],
                   check=True, timeout=120)
    names = ["pose.x", "pose.y", "pose.z", "pose.roll", "pose.pitch", "pose.yaw"]
    variables = "".join(f'<ScalarVariable name="{n}" valueReference="{i}" causality="output" '
                        f'variability="continuous" initial="calculated"><Real/></ScalarVariable>'
                        for i, n in enumerate(names))
    variables += ('<ScalarVariable name="home_z" valueReference="6" causality="parameter" variability="fixed">'
                  '<Real start="0.75"/></ScalarVariable>')
    outputs = "".join(f'<Unknown index="{i + 1}"/>' for i in range(6))
    (root / "modelDescription.xml").write_text(
        '<?xml version="1.0" encoding="UTF-8"?>\n<fmiModelDescription fmiVersion="2.0" modelName="PoseSource" '
        'guid="{7e3c2a10-0000-4000-8000-000000000001}" variableNamingConvention="structured">'
        '<CoSimulation modelIdentifier="PoseSource" canHandleVariableCommunicationStepSize="true"/>'
        f'<ModelVariables>{variables}</ModelVariables><ModelStructure><Outputs>{outputs}</Outputs>'
        '</ModelStructure></fmiModelDescription>\n')
    fmu = tmp_path / "PoseSource.fmu"
    with zipfile.ZipFile(fmu, "w") as zf:
        for p in root.rglob("*"):
            if p.is_file():
                zf.write(p, p.relative_to(root).as_posix())
    return fmu


def test_libcosim_two_fmus_through_an_out_of_stroke_segment(tmp_path):
    """libcosim (libcosimpy 0.0.6, fixed-step algorithm) puts the execution into ERROR on any
    fmi2Discard, so with libcosim the FMU runs with infeasible_pose_policy = 1 (warning, outputs
    held): the execution then runs through the segment (README, "The FMU")."""
    policy = 1
    from libcosimpy.CosimEnums import CosimExecutionState
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    md = unzipped("native")[1]
    vr = {v.name: v.valueReference for v in md.modelVariables}
    execution = CosimExecution.from_step_size(step_size=int(5e6))             # 5 ms, in ns
    src = execution.add_local_slave(CosimLocalSlave(fmu_path=str(_pose_source_fmu(tmp_path)), instance_name="src"))
    sp = execution.add_local_slave(CosimLocalSlave(fmu_path=str(built_fmu("native")), instance_name="sp"))
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    execution.integer_initial_value(sp, vr["infeasible_pose_policy"], policy)
    pose_vrs = [vr[f"pose.{k}"] for k in ("x", "y", "z", "roll", "pitch", "yaw")]
    for i, target in enumerate(pose_vrs):
        assert execution.connect_real_variables(src, i, sp, target) == 0     # C convention: 0 = success
    force_vrs = [vr[f"actuator_force[{i}]"] for i in range(1, 7)]
    statuses = []
    for _ in range(60):                      # 0.3 s; 0.1-0.2 s out of the stroke
        assert execution.step(), execution.status()
        statuses.append(observer.last_integer_values(sp, [vr["status"]])[0])
        pose = observer.last_real_values(sp, pose_vrs)
        forces = observer.last_real_values(sp, force_vrs)
        if statuses[-1] == 0:
            np.testing.assert_allclose(forces, core_outputs(REF, pose)[0][:6], rtol=1e-12, atol=1e-9)
    assert CosimExecutionState(execution.status().state) != CosimExecutionState.ERROR
    assert execution.status().current_time == pytest.approx(0.3e9, abs=1)
    assert sc.Status.STROKE_LIMIT in statuses and statuses[-1] == 0


def test_win64_binary_steps_under_wine(tmp_path):
    """The win64 DLL, loaded by a Windows host (tests/c_host/win_host.c, cross-compiled with zig)
    under wine: outputs equal the core's.  .ci/run installs wine64."""
    wine = require("wine")[0]
    assert native_build.zig_available(), "ziglang is a [test] dependency (via [cross]): pip install -e '.[test]'"
    exe = tmp_path / "win_host.exe"
    subprocess.run([sys.executable, "-m", "ziglang", "cc", "-target", "x86_64-windows-gnu", "-O2", "-std=c99",
                    "-Wall", "-Werror", f"-I{FMI_HEADERS}", "-o", str(exe),
                    str(Path(__file__).parent / "c_host" / "win_host.c")], check=True, timeout=600)
    directory = tmp_path / "fmu (1)"
    with zipfile.ZipFile(built_fmu("native")) as zf:
        zf.extractall(directory)
    md = unzipped("native")[1]
    vr = {v.name: v.valueReference for v in md.modelVariables}
    proc = subprocess.run([wine, str(exe), "Z:" + str(directory).replace("/", "\\"), "StewartPlatform", md.guid,
                           str(vr["pose.z"]), str(vr["actuator_force[1]"]), str(vr["status"]), "20"],
                          capture_output=True, text=True, timeout=600, env={**os.environ, "WINEDEBUG": "-all"})
    assert proc.returncode == 0, proc.stderr[-2000:]
    lines = [ln for ln in proc.stdout.splitlines() if ln.count(",") == 8]
    assert len(lines) == 20
    for line in lines:
        values = [float(x) for x in line.split(",")]
        pose = list(REF.home_pose)
        pose[2] = values[1]
        np.testing.assert_allclose(values[2:8], core_outputs(REF, pose)[0][:6], rtol=1e-12)
        assert values[8] == 0
