"""The FMU runs in a non-Python host: a small C program (tests/c_host/fmu_host.c) compiled with gcc
against fmpy's FMI 2.0 headers, loading the FMU's binary with dlopen.

What such a host needs (pythonfmu embeds CPython): libpython3.11.so loaded into the process before
the FMU (here LD_PRELOAD; the FMU's library does not link it), PYTHONHOME pointing at the Python
installation (the embedded interpreter cannot derive it from the host executable), and numpy
importable by that interpreter (PYTHONPATH to its site-packages if it is not the installation's
own).  stewart_core itself comes from the FMU's resources: the repository is not on the path.
"""

from __future__ import annotations

import os
import shutil
import site
import subprocess
import sys
import sysconfig
from pathlib import Path

import fmpy
import numpy as np
import pytest
from test_fmu_support import core_outputs, unzipped

import stewart_core as sc

HOST_SOURCE = Path(__file__).parent / "c_host" / "fmu_host.c"
REF = sc.builtin_params("reference")


def host_environment() -> dict[str, str]:
    """Environment for a C host process that loads the FMU (see the module docstring)."""
    libpython = Path(sysconfig.get_config_var("LIBDIR")) / sysconfig.get_config_var("LDLIBRARY")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONSTARTUP")}
    env["LD_PRELOAD"] = str(libpython)
    env["PYTHONHOME"] = sys.base_prefix
    env["PYTHONPATH"] = os.pathsep.join(site.getsitepackages())   # numpy
    return env


@pytest.fixture(scope="module")
def host_binary(tmp_path_factory):
    gcc = shutil.which("gcc") or shutil.which("cc")
    if gcc is None:
        pytest.skip("no C compiler")
    if not sysconfig.get_config_var("Py_ENABLE_SHARED"):
        pytest.skip("this Python has no shared libpython to preload")
    exe = tmp_path_factory.mktemp("c_host") / "fmu_host"
    include = Path(fmpy.__file__).parent / "c-code"
    subprocess.run([gcc, "-std=c99", "-Wall", "-Werror", f"-I{include}", "-o", str(exe), str(HOST_SOURCE),
                    "-ldl", "-lm"], check=True, timeout=120)
    return exe


def test_c_host_steps_the_fmu(host_binary, tmp_path):
    directory, md = unzipped()
    vr = {v.name: v.valueReference for v in md.modelVariables}
    run_dir = tmp_path / "cwd"         # not the repository: stewart_core must come from the FMU
    run_dir.mkdir()
    proc = subprocess.run(
        [str(host_binary), str(Path(directory).resolve()), md.coSimulation.modelIdentifier, md.guid,
         str(vr["pose.z"]), str(vr["pose.roll"]), str(vr["actuator_force[1]"]), str(vr["status"]), "40"],
        capture_output=True, text=True, timeout=120, env=host_environment(), cwd=run_dir)
    assert proc.returncode == 0, proc.stderr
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
    assert lines[-1] == "nan,2,2"        # fmi2Discard from fmi2GetReal and fmi2DoStep
    assert "pose.z = nan" in proc.stderr
