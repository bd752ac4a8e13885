"""OMSimulator (OpenModelica/OMSimulator with its OMSimulator-3rdParty submodule), built from source;
the PyPI package downloads binaries when it installs, which cannot work here.

Run: a Lua script for the OMSimulator command: a weakly coupled system of the pose source and the
StewartPlatform, the 18 connections, a fixed step, every signal in the CSV result file (the inputs
the FMU saw too).  With its default event emission OMSimulator writes two rows per communication
point (999 repeated time stamps in this scenario), so the script runs it with ``--emitEvents=false``:
a row per point.  The FMU's discard and warning messages reach OMSimulator's log as errors; its run
status stays ok.
"""

from __future__ import annotations

import csv
import subprocess
from pathlib import Path

from compat import scenario
from compat.hosts.base import HostInfo, Outcome, last_line
from compat.pose_source import SCENARIO_PARAMETERS, pose_source_fmu
from compat.toolchain import Cache, ToolUnavailable, checkout, cmake_build, commit_of, progress

NAME = "omsimulator"
PIP = False
FMI3 = "OMSimulator's releases import FMI 2.0 FMUs only"   #: no rows for the FMI 3.0 FMU
OMSIMULATOR = ("OpenModelica/OMSimulator", "v3.0.0")
THIRD_PARTY = "OpenModelica/OMSimulator-3rdParty"
PREFIX = "model.root.sp."


def _submodule_commit(src: Path) -> str:
    out = subprocess.run(["git", "ls-tree", "HEAD", "3rdParty"], cwd=src, capture_output=True, text=True)
    parts = out.stdout.split()
    if len(parts) < 3 or parts[1] != "commit":
        raise ToolUnavailable(f"OMSimulator {OMSIMULATOR[1]} has no 3rdParty submodule entry")
    return parts[2]


def prepare(cache: Cache) -> HostInfo:
    # the mirror lacks the test suite's large binaries: the checkout leaves testsuite/ out
    src = checkout(cache, *OMSIMULATOR, exclude=("testsuite",))
    third = src / "3rdParty"
    commit = _submodule_commit(src)
    if not (third / ".compat-ref").exists():
        if third.exists() and not any(third.iterdir()):
            third.rmdir()
        checkout(cache, THIRD_PARTY, commit, name="OMSimulator/3rdParty")
    exe = cache.install("omsimulator") / "bin" / "OMSimulator"
    if not exe.exists():
        cmake_build(cache, "omsimulator", src, [])
    if not exe.exists():
        raise ToolUnavailable(f"the OMSimulator build finished without {exe} (log {cache.log('omsimulator')})")
    versions = {"OpenModelica/OMSimulator": f"{OMSIMULATOR[1]} ({commit_of(src)})",
                "OpenModelica/OMSimulator-3rdParty": commit[:10]}
    return HostInfo(NAME, OMSIMULATOR[1], versions,
                    {"exe": str(exe), "pose_source": str(pose_source_fmu(cache.root))})


def _script(info: HostInfo, fmu: Path, policy: int | None, result: Path) -> str:
    # no extra result rows at event points (each step would be written twice); parameters in the
    # result file (the policy read back)
    lines = ['oms_setCommandLineOption("--emitEvents=false --addParametersToCSV=true")',
             'oms_setTempDirectory("./tmp")', 'oms_newModel("model")', 'oms_addSystem("model.root", oms_system_wc)',
             f'oms_addSubModel("model.root.src", "{info.extra["pose_source"]}")',
             f'oms_addSubModel("model.root.sp", "{fmu}")']
    lines += [f'oms_addConnection("model.root.src.{n}", "{PREFIX}{n}")' for n in scenario.INPUTS]
    lines += [f'oms_setReal("model.root.src.{k}", {v!r})' for k, v in SCENARIO_PARAMETERS.items()]
    if policy is not None:
        lines.append(f'oms_setInteger("{PREFIX}{scenario.POLICY_PARAMETER}", {policy})')
    lines += [f'oms_setResultFile("model", "{result}")', 'oms_addSignalsToResults("model", ".*")',
              f'oms_setStopTime("model", {scenario.STOP_S!r})',
              f'oms_setFixedStepSize("model.root", {info.step_s!r})',
              f'oms_setLoggingInterval("model", {info.step_s!r})',
              'oms_instantiate("model")',
              'status = oms_initialize("model")', 'print("compat: initialize status " .. status)',
              'status = oms_simulate("model")', 'print("compat: simulate status " .. status)',
              'oms_terminate("model")', 'oms_delete("model")']
    return "\n".join(lines) + "\n"


def run(info: HostInfo, fmu: Path, policy: int | None, work: Path) -> Outcome:
    result = work / "result.csv"
    result.unlink(missing_ok=True)
    script = work / "run.lua"
    script.write_text(_script(info, fmu, policy, result))
    progress(f"omsimulator policy {scenario.policy_label(policy)}")
    proc = subprocess.run([info.extra["exe"], str(script)], cwd=work, capture_output=True, text=True, timeout=900)
    out = proc.stdout + proc.stderr
    (work / "omsimulator.log").write_text(out)
    # oms_status_ok = 0 from initialize and simulate is success; errors logged on the way (the FMU's
    # discard messages reach OMSimulator's log as errors) are reported beside it
    statuses = [ln for ln in out.splitlines() if ln.startswith("compat:")]
    ok = proc.returncode == 0 and len(statuses) == 2 and all(ln.endswith(" 0") for ln in statuses)
    own = sorted({ln.strip() for ln in out.splitlines() if ln.startswith("error:") and "[fmi2logger]" not in ln})
    fmu_errors = sum(1 for ln in out.splitlines() if ln.startswith("error:") and "[fmi2logger]" in ln)
    message = "; ".join(own + ([f"{fmu_errors} FMU messages logged as errors"] if fmu_errors else []))
    if not ok:
        message = "; ".join(filter(None, [*statuses, message, last_line(out)]))
    if not result.exists() or result.stat().st_size == 0:
        return Outcome.failed(f"exit {proc.returncode}: {message}")
    with open(result, newline="") as f:
        rows = list(csv.reader(f))
    header = [h.strip().strip('"').removeprefix(PREFIX) for h in rows[0]]
    return Outcome.from_table(scenario.table_from_rows(header, rows[1:]), ok, message)
