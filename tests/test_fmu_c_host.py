"""The FMU in a non-Python host: a small C program (tests/c_host/fmu_host.c) compiled with the C
compiler against the standard FMI 2.0 headers, loading the FMU's binary with dlopen.

The native FMU needs nothing: no environment variables, any unzip folder (spaces, ``(1)``, ``a+b``,
``50%``, a non-ASCII letter, ~200 characters), and it is clean under valgrind's memcheck.  The
pythonfmu build embeds CPython, so its host needs libpython3.11.so loaded before the FMU
(LD_PRELOAD), PYTHONHOME and numpy importable (PYTHONPATH); with those it runs from the same
awkward folders (the status shim decodes the resource URI for pythonfmu).
"""

from __future__ import annotations

import os
import site
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import numpy as np
import pytest
from system_tools import require
from test_fmu_support import built_fmu, core_outputs, unzipped

import stewart_core as sc

HOST_SOURCE = Path(__file__).parent / "c_host" / "fmu_host.c"
FMI_HEADERS = Path(__file__).resolve().parents[1] / "fmu" / "native" / "fmi2"
REF = sc.builtin_params("reference")
#: unzip-folder names a host must cope with (each once crashed a host in fmi2Instantiate)
AWKWARD = ["with space", "copy (1)", "a+b", "50%", "Grüße", "x" * 120 + "_long"]


def host_environment() -> dict[str, str]:
    """Environment for a C host process that loads the pythonfmu build (see the module docstring)."""
    libpython = Path(sysconfig.get_config_var("LIBDIR")) / sysconfig.get_config_var("LDLIBRARY")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONSTARTUP")}
    env["LD_PRELOAD"] = str(libpython)
    env["PYTHONHOME"] = sys.base_prefix
    env["PYTHONPATH"] = os.pathsep.join(site.getsitepackages())   # numpy
    return env


@pytest.fixture(scope="module")
def host_binary(tmp_path_factory):
    cc = require("cc")
    exe = tmp_path_factory.mktemp("c_host") / "fmu_host"
    subprocess.run([*cc, "-std=c99", "-g", "-Wall", "-Werror", f"-I{FMI_HEADERS}", "-o", str(exe), str(HOST_SOURCE),
                    "-ldl", "-lm"], check=True, timeout=120)
    return exe


def _run_host(host_binary, directory: Path, md, cwd: Path, env: dict[str, str], prefix: tuple[str, ...] = ()):
    vr = {v.name: v.valueReference for v in md.modelVariables}
    return subprocess.run(
        [*prefix, str(host_binary), str(directory), md.coSimulation.modelIdentifier, md.guid,
         str(vr["pose.z"]), str(vr["pose.roll"]), str(vr["actuator_force[1]"]), str(vr["status"]), "40"],
        capture_output=True, text=True, timeout=300, env=env, cwd=cwd)


def _check_output(proc, allowed_rc=(0,)) -> None:
    assert proc.returncode in allowed_rc, proc.stderr[-3000:]
    lines = proc.stdout.strip().splitlines()
    assert len(lines) == 42
    for line in lines[:-1]:
        values = [float(x) for x in line.split(",")]
        t, z, roll = values[:3]
        pose = list(REF.home_pose)
        pose[2], pose[3] = z, roll
        expected, status = core_outputs(REF, pose)
        np.testing.assert_allclose(values[3:9], expected[:6], rtol=1e-12, atol=1e-12)
        assert values[9] == status == 0 and values[10] == 0
    # a NaN input: fmi2GetReal holds the last valid outputs (fmi2OK), the default policy (hold)
    # accepts the step (fmi2OK), and the notice that opens the held segment names the input
    assert lines[-1] == "nan,0,0"
    assert "pose.z = nan" in proc.stderr and "infeasible from here" in proc.stderr


def _unzip_under(kind: str, root: Path, name: str) -> Path:
    target = root / name / "StewartPlatform"
    with zipfile.ZipFile(built_fmu(kind)) as zf:
        zf.extractall(target)
    for so in target.glob("binaries/linux64/*.so"):
        so.chmod(0o755)
    return target


@pytest.mark.parametrize("name", AWKWARD)
def test_native_fmu_in_c_host_without_environment_from_awkward_folders(host_binary, tmp_path, name):
    directory = _unzip_under("native", tmp_path, name)
    if name.endswith("_long"):
        assert len(str(directory)) >= 190
    env = {"PATH": "/usr/bin:/bin"}                   # nothing else: no PYTHON*, no LD_*
    _check_output(_run_host(host_binary, directory, unzipped("native")[1], tmp_path, env))


def test_native_fmu_is_clean_under_valgrind(host_binary, tmp_path):
    valgrind = require("valgrind")[0]
    directory = _unzip_under("native", tmp_path, "Grüße (1)")
    proc = _run_host(host_binary, directory, unzipped("native")[1], tmp_path, {"PATH": "/usr/bin:/bin"},
                     prefix=(valgrind, "--error-exitcode=99", "--leak-check=full", "--errors-for-leak-kinds=all",
                             "--track-origins=yes", "-q"))
    assert "ERROR SUMMARY" not in proc.stderr or "ERROR SUMMARY: 0 errors" in proc.stderr, proc.stderr[-3000:]
    _check_output(proc)


@pytest.mark.parametrize("name", ["plain", "copy (1)", "50% a+b Grüße"])
def test_pythonfmu_build_in_c_host_with_its_python_environment(host_binary, tmp_path, name):
    if not sysconfig.get_config_var("Py_ENABLE_SHARED"):
        pytest.skip("this Python has no shared libpython to preload")
    directory = _unzip_under("pythonfmu", tmp_path, name)
    run_dir = tmp_path / "cwd"         # not the repository: stewart_core must come from the FMU
    run_dir.mkdir()
    # Limit of the pythonfmu build: pythonfmu's interpreter finalization corrupts the heap when the
    # instance is freed from a folder path longer than ~26 characters, so the host aborts (SIGABRT,
    # "free(): corrupted unsorted chunks") after all its output; pythonfmu's code, not the shim's.
    _check_output(_run_host(host_binary, directory, unzipped("pythonfmu")[1], run_dir, host_environment()),
                  allowed_rc=(0, -6))
