"""The FMU Compliance Checker (modelica-tools/FMUComplianceChecker) with FMI Library 2.0.3
(modelon-community/fmi-library), built from source.

The checker's CMakeLists checks FMI Library out with svn into ``FMIL/``; here that folder is the
fmi-library clone at 2.0.3, and the cache's copy of the CMakeLists loses its svn download step.
Built with CMake 3 (FMI Library 2.0.3 needs a policy behaviour that CMake 4 removed).  Run:
``-i`` the scenario's input CSV (the checker also takes parameters from it, and sets them before
initialization and at every step, so the policy is a column), ``-f`` all variables in the output
(the inputs the FMU saw too), ``-h`` the step, ``-n 0`` a row per step.  On an fmi2Discard from doStep
the checker asks ``fmi2Terminated`` and, since the FMU says false, ends the loop with an error;
fmi2Warning counts as success.
"""

from __future__ import annotations

import csv
import re
import subprocess
from pathlib import Path

from compat import scenario
from compat.hosts.base import HostInfo, Outcome, last_line
from compat.toolchain import Cache, ToolUnavailable, checkout, cmake_build, commit_of, progress

NAME = "fmuchecker"
PIP = False
FMI3 = "the FMU Compliance Checker checks FMI 1.0 and 2.0 FMUs only"   #: no rows for the FMI 3.0 FMU
CHECKER = ("modelica-tools/FMUComplianceChecker", "2.0.4")
FMIL = ("modelon-community/fmi-library", "2.0.3")
#: the checker's own word on where the loop ended (its last row is written for the step it tried)
_TERMINATED_AT = re.compile(r"terminated at time ([-+0-9.eE]+)")
_SVN_LINE = re.compile(rb'SVN_REPOSITORY\s+"[^"]*"')
#: FMI Library 2.0.3 reads targets' LOCATION (policy CMP0026 OLD), which CMake 4 no longer allows:
#: it is built with an older CMake (Debian's cmake 3.25 in /usr/bin)
OLD_CMAKE = "/usr/bin/cmake"


def prepare(cache: Cache) -> HostInfo:
    src = checkout(cache, *CHECKER)
    fmil = checkout(cache, *FMIL, name="FMUComplianceChecker-FMIL")
    if not (src / "FMIL").exists():
        (src / "FMIL").symlink_to(fmil)
    lists = src / "CMakeLists.txt"
    text = lists.read_bytes()                   # bytes: CRLF lines and a cp1252 quote stay as they are
    if _SVN_LINE.search(text):                  # FMIL is there already: no download step
        lists.write_bytes(_SVN_LINE.sub(b'DOWNLOAD_COMMAND ""', text))
    install = cache.install("fmuchecker")
    exe = install / "fmuCheck.linux64"
    if not exe.exists():
        if not Path(OLD_CMAKE).exists():
            raise ToolUnavailable(f"{OLD_CMAKE} (CMake 3.x, Debian package cmake) is needed for FMI Library 2.0.3")
        cmake_build(cache, "fmuchecker", src, [f"-DFMUCHK_INSTALL_PREFIX={install}", "-DFMUCHK_TEST_FMUS_DIR="],
                    cmake=OLD_CMAKE)
        found = [p for p in install.rglob("fmuCheck.linux64") if p.is_file()]
        if found and found[0] != exe:
            exe.write_bytes(found[0].read_bytes())
            exe.chmod(0o755)
    if not exe.exists():
        raise ToolUnavailable(f"the checker build finished without {exe} (log {cache.log('fmuchecker')})")
    versions = {"modelica-tools/FMUComplianceChecker": f"{CHECKER[1]} ({commit_of(src)})",
                "modelon-community/fmi-library": f"{FMIL[1]} ({commit_of(fmil)})"}
    return HostInfo(NAME, CHECKER[1], versions, {"exe": str(exe)})


def _input_csv(path: Path, step_s: float, policy: int | None) -> None:
    scenario.write_input_csv(path, step_s)
    if policy is None:
        return
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    rows[0].append(scenario.POLICY_PARAMETER)
    for r in rows[1:]:
        r.append(str(policy))
    with open(path, "w", newline="") as f:
        csv.writer(f).writerows(rows)


def _check(info: HostInfo, fmu: Path, inputs: Path | None, step_s: float, stop_s: float, work: Path):
    """Run the checker; (header, rows, ok, message, time it says the loop ended), rows None without a result."""
    out, log = work / "result.csv", work / "checker.log"
    out.unlink(missing_ok=True)
    (work / "unzipped").mkdir(exist_ok=True)    # -z needs the folder to exist
    cmd = [info.extra["exe"], *(["-i", str(inputs)] if inputs else []), "-o", str(out), "-e", str(log), "-f",
           "-l", "3", "-h", str(step_s), "-s", str(stop_s), "-n", "0", "-z", str(work / "unzipped"), str(fmu)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    text = log.read_text(errors="replace") if log.exists() else proc.stderr
    fatal = [ln for ln in text.splitlines() if "FATAL" in ln or "ERROR" in ln]
    message = last_line(fatal[-1] if fatal else "") or last_line(text)
    if not out.exists() or out.stat().st_size == 0:
        return None, None, False, f"exit {proc.returncode}: {message}", None
    with open(out, newline="") as f:
        rows = list(csv.reader(f))
    at = _TERMINATED_AT.search(message)
    return (rows[0], rows[1:], proc.returncode == 0 and not fatal, message if fatal else "",
            float(at.group(1)) if at else None)


def run(info: HostInfo, fmu: Path, policy: int | None, work: Path) -> Outcome:
    inputs = work / "input.csv"
    _input_csv(inputs, info.step_s, policy)
    progress(f"fmuchecker policy {scenario.policy_label(policy)}")
    header, rows, ok, message, at = _check(info, fmu, inputs, info.step_s, scenario.STOP_S, work)
    if rows is None:
        return Outcome.failed(message)
    return Outcome.from_table(scenario.table_from_rows(header, rows), ok, message, at)


def run_case(info: HostInfo, fmu: Path, case, work: Path) -> Outcome:
    """A closed-loop model's case (compat/models.py): its inputs as the checker's input CSV."""
    inputs = None
    if case.inputs:
        inputs = work / "input.csv"
        t = case.times()
        with open(inputs, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["time", *case.inputs])
            w.writerows([repr(float(tk)), *(repr(float(v)) for v in row)] for tk, row in zip(t, case.signal(t),
                                                                                              strict=True))
    header, rows, ok, message, at = _check(info, fmu, inputs, case.step_s, case.stop_s, work)
    if rows is None:
        return Outcome.failed(message)
    return Outcome.from_table(scenario.table_from_rows(header, rows), ok, message, at)
