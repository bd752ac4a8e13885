"""fmusim, the command-line simulator of modelica/Reference-FMUs, built from source with CVODE.

Build: zlib (whose minizip sources fmusim compiles in), libxml2 and CVODE (LLNL/sundials) as static
libraries, laid where fmusim's CMakeLists expects them (``build/<lib>-x86_64-linux/install``), then
Reference-FMUs with ``WITH_FMUSIM=ON``.  Run: the scenario's inputs as an input CSV (fmusim samples
them at the communication points), every variable the evaluation needs recorded as an output
variable, the policy as ``--start-value``.  fmusim answers an fmi2Discard from doStep by resuming
from ``fmi2LastSuccessfulTime`` (so a discarded point appears twice in the result), and ends the run
at any other status but fmi2OK, fmi2Warning included.  fmusim loads FMI 3.0 as well: the FMI 3.0 FMU
gets the inputs as its arrays (one CSV column per array, the elements separated by spaces, as fmusim
reads and writes arrays) and records its arrays; its FMI 3.0 loop ends the run at a discard too (no
resume from the last successful time as with FMI 2.0).
"""

from __future__ import annotations

import csv
import subprocess
from pathlib import Path

import numpy as np

from compat import fmi3 as fmi3_scenario
from compat import scenario
from compat.hosts.base import HostInfo, Outcome, last_line
from compat.toolchain import Cache, ToolUnavailable, checkout, cmake_build, commit_of, progress

NAME = "fmusim"
PIP = False
FMI3 = True                 #: runs the FMI 3.0 FMU too
REFERENCE_FMUS = ("modelica/Reference-FMUs", "v0.0.39")
#: the dependency versions fmusim's own build scripts (build/build_*.py) use at that tag
ZLIB = ("madler/zlib", "v1.3.1")
LIBXML2 = ("GNOME/libxml2", "v2.14.1")
SUNDIALS = ("LLNL/sundials", "v7.3.0")
PLATFORM = "x86_64-linux"


def _dependencies(cache: Cache, ref_fmus: Path) -> dict[str, str]:
    laid = ref_fmus / "build"
    versions = {}
    zlib_src = checkout(cache, *ZLIB)
    if not (cache.install("zlib") / "lib" / "libz.a").exists():
        cmake_build(cache, "zlib", zlib_src, ["-DZLIB_BUILD_EXAMPLES=OFF"])
    versions["madler/zlib"] = f"{ZLIB[1]} ({commit_of(zlib_src)})"
    xml_src = checkout(cache, *LIBXML2)
    if not (cache.install("libxml2") / "lib" / "libxml2.a").exists():
        cmake_build(cache, "libxml2", xml_src, [
            "-DBUILD_SHARED_LIBS=OFF", "-DLIBXML2_WITH_ICONV=OFF", "-DLIBXML2_WITH_LZMA=OFF",
            "-DLIBXML2_WITH_PYTHON=OFF", "-DLIBXML2_WITH_THREADS=OFF", "-DLIBXML2_WITH_ZLIB=OFF",
            "-DLIBXML2_WITH_TESTS=OFF", "-DLIBXML2_WITH_PROGRAMS=OFF"])
    versions["GNOME/libxml2"] = f"{LIBXML2[1]} ({commit_of(xml_src)})"
    sun_src = checkout(cache, *SUNDIALS)
    if not (cache.install("cvode") / "lib" / "libsundials_cvode.a").exists():
        cmake_build(cache, "cvode", sun_src, [
            "-DBUILD_SHARED_LIBS=OFF", "-DBUILD_STATIC_LIBS=ON", "-DBUILD_TESTING=OFF", "-DEXAMPLES_INSTALL=OFF",
            "-DEXAMPLES_ENABLE_C=OFF", "-DSUNDIALS_ENABLE_ERROR_CHECKS=OFF", "-DBUILD_CVODE=ON",
            "-DBUILD_CVODES=OFF", "-DBUILD_ARKODE=OFF", "-DBUILD_IDA=OFF", "-DBUILD_IDAS=OFF",
            "-DBUILD_KINSOL=OFF"])
    versions["LLNL/sundials (CVODE)"] = f"{SUNDIALS[1]} ({commit_of(sun_src)})"
    # where fmusim/CMakeLists.txt looks for them
    for lib in ("zlib", "libxml2", "cvode"):
        link = laid / f"{lib}-{PLATFORM}" / "install"
        link.parent.mkdir(exist_ok=True)
        if not link.exists():
            link.symlink_to(cache.install(lib))
    if not (laid / "zlib-1.3.1").exists():
        (laid / "zlib-1.3.1").symlink_to(zlib_src)
    return versions


def prepare(cache: Cache) -> HostInfo:
    src = checkout(cache, *REFERENCE_FMUS, exclude=("fmusim-gui",))
    versions = _dependencies(cache, src)
    exe = cache.install("fmusim") / "fmusim"
    if not exe.exists():
        cmake_build(cache, "fmusim", src,
                    ["-DWITH_FMUSIM=ON", "-DFMI_VERSION=2", f'-DFMUSIM_VERSION="{REFERENCE_FMUS[1]}"'])
        found = list(cache.build("fmusim").rglob("fmusim")) if not exe.exists() else []
        for f in found:
            if f.is_file():
                exe.parent.mkdir(parents=True, exist_ok=True)
                exe.write_bytes(f.read_bytes())
                exe.chmod(0o755)
                break
    if not exe.exists():
        raise ToolUnavailable(f"the fmusim build finished without {exe} (log {cache.log('fmusim')})")
    versions = {"modelica/Reference-FMUs (fmusim)": f"{REFERENCE_FMUS[1]} ({commit_of(src)})", **versions}
    return HostInfo(NAME, REFERENCE_FMUS[1], versions, {"exe": str(exe)})


def _simulate(info: HostInfo, fmu: Path, input_csv: Path | None, recorded, start_values: dict, stop_s: float,
              step_s: float, work: Path):
    """Run fmusim; (header, rows, exit code, message), rows None without a result file."""
    out = work / "result.csv"
    out.unlink(missing_ok=True)
    cmd = [info.extra["exe"], "--interface-type", "cs", "--stop-time", str(stop_s),
           "--output-interval", str(step_s), "--output-file", str(out)]
    if input_csv is not None:
        cmd += ["--input-file", str(input_csv)]
    for name in recorded:
        cmd += ["--output-variable", name]
    for name, value in start_values.items():
        cmd += ["--start-value", name, str(value)]
    proc = subprocess.run(cmd + [str(fmu)], capture_output=True, text=True, timeout=600)
    message = last_line(proc.stderr) or last_line(proc.stdout)
    if not out.exists() or out.stat().st_size == 0:
        return None, None, proc.returncode, message
    with open(out, newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], rows[1:], proc.returncode, message


def _is_fmi3(fmu: Path) -> bool:
    from fmpy import read_model_description
    return read_model_description(str(fmu), validate=False).fmiVersion.startswith("3")


def run(info: HostInfo, fmu: Path, policy: int | None, work: Path) -> Outcome:
    fmi3 = _is_fmi3(fmu)
    input_csv = work / "input.csv"
    (fmi3_scenario.write_input_csv3 if fmi3 else scenario.write_input_csv)(input_csv, info.step_s)
    progress(f"fmusim policy {scenario.policy_label(policy)}")
    header, rows, code, message = _simulate(
        info, fmu, input_csv, fmi3_scenario.RECORDED3 if fmi3 else scenario.RECORDED,
        {} if policy is None else {scenario.POLICY_PARAMETER: policy}, scenario.STOP_S, info.step_s, work)
    if rows is None:
        return Outcome.failed(f"exit {code}: {message}")
    table = (fmi3_scenario.table_from_rows3 if fmi3 else scenario.table_from_rows)(header, rows)
    return Outcome.from_table(table, code == 0, message if code else "")


def run_case(info: HostInfo, fmu: Path, case, work: Path) -> Outcome:
    """A closed-loop model's case (compat/models.py): its inputs as a CSV (FMI 3.0: one column per array)."""
    from compat import models

    fmi3 = _is_fmi3(fmu)
    t = case.times()
    values = case.signal(t)
    input_csv = None
    if case.inputs:
        input_csv = work / "input.csv"
        groups = models.arrays(case.inputs) if fmi3 else {n: [n] for n in case.inputs}
        column = {n: i for i, n in enumerate(case.inputs)}
        with open(input_csv, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["time", *groups])
            for k, tk in enumerate(t):
                w.writerow([repr(float(tk)), *(" ".join(repr(float(values[k, column[e]])) for e in elements)
                                               for elements in groups.values())])
    recorded = (*case.reals, *case.integers)
    names = list(models.arrays(recorded)) if fmi3 else list(recorded)
    header, rows, code, message = _simulate(info, fmu, input_csv, names, {}, case.stop_s, case.step_s, work)
    if rows is None:
        return Outcome.failed(f"exit {code}: {message}")
    names = [h.strip().strip('"') for h in header]
    table = {n: np.array([[float(x) for x in r[i].split()] for r in rows if r]) for i, n in enumerate(names)}
    table = models.to_scalars(table, recorded) if fmi3 else {n: v[:, 0] for n, v in table.items()}
    return Outcome.from_table(table, code == 0, message if code else "")
