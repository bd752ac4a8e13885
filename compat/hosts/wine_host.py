"""wine (Debian wine64) running the FMU's win64 DLL through compat/c_host/table_host.c, a strict
host cross-compiled with ``python -m ziglang cc -target x86_64-windows-gnu``: it sets the inputs of
each communication point, records, steps, and stops at the first status that is neither fmi2OK nor
fmi2Warning.  A wine prefix of its own lives in the cache."""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

from compat import scenario
from compat.hosts.base import HostInfo, Outcome, last_line
from compat.toolchain import Cache, ToolUnavailable, progress

NAME = "wine"
PIP = False
FMI3 = "the wine host (tests/c_host/win_host.c) is an FMI 2.0 host"   #: no rows for the FMI 3.0 FMU
ROOT = Path(__file__).resolve().parents[2]
HOST_SOURCE = ROOT / "compat" / "c_host" / "table_host.c"
FMI_HEADERS = ROOT / "fmu" / "native" / "fmi2"


def prepare(cache: Cache) -> HostInfo:
    wine = shutil.which("wine")
    if wine is None:
        raise ToolUnavailable("wine is not installed (Debian wine64)")
    try:
        import ziglang  # noqa: F401  (the cross-compiler, a PyPI package)
    except ImportError as exc:
        raise ToolUnavailable("the ziglang package (the win64 cross-compiler) is not installed") from exc
    digest = hashlib.sha256(HOST_SOURCE.read_bytes()).hexdigest()[:12]
    exe = cache.install("wine") / f"table_host-{digest}.exe"
    if not exe.exists():
        progress("cross-compiling compat/c_host/table_host.c for win64 (zig)")
        exe.parent.mkdir(parents=True, exist_ok=True)
        proc = subprocess.run([sys.executable, "-m", "ziglang", "cc", "-target", "x86_64-windows-gnu", "-O2",
                               "-std=c99", "-Wall", "-Werror", f"-I{FMI_HEADERS}", "-o", str(exe), str(HOST_SOURCE)],
                              capture_output=True, text=True, timeout=900)
        if proc.returncode != 0:
            raise ToolUnavailable(f"table_host.c does not cross-compile: {last_line(proc.stderr)}")
    version = subprocess.run([wine, "--version"], capture_output=True, text=True, timeout=60).stdout.strip()
    return HostInfo(NAME, version, {"wine (Debian wine64)": version, "compat/c_host/table_host.c": digest},
                    {"wine": wine, "exe": str(exe), "prefix": str(cache.root / "wineprefix")})


def _windows_path(path: Path) -> str:
    return "Z:" + str(path).replace("/", "\\")


def _play(info: HostInfo, fmu: Path, inputs, values, reals, integers, params, step_s: float, work: Path,
          ) -> Outcome:
    """Run table_host on the FMU's win64 DLL: ``values`` (n, len(inputs)) set at the n points, ``reals`` and
    ``integers`` recorded (names), ``params`` [(name, integer)] set before initialization."""
    from fmpy import read_model_description
    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzipped = work / "fmu"
    shutil.rmtree(unzipped, ignore_errors=True)
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(unzipped)
    dll = unzipped / "binaries" / "win64" / f"{md.coSimulation.modelIdentifier}.dll"
    if not dll.exists():
        return Outcome.failed(f"the FMU has no {dll.relative_to(unzipped)}")
    lines = [f"{_windows_path(dll)} {md.guid} file:///{_windows_path(unzipped / 'resources').replace(chr(92), '/')}",
             f"{step_s!r} {len(values) - 1}",
             " ".join(map(str, [len(inputs), *(vr[n] for n in inputs)])),
             " ".join(map(str, [len(reals), *(vr[n] for n in reals)])),
             " ".join(map(str, [len(integers), *(vr[n] for n in integers)])),
             " ".join(map(str, [len(params), *(x for name, value in params for x in (vr[name], value))]))]
    lines += [" ".join(repr(float(v)) for v in row) for row in values]
    plan = work / "plan.txt"
    plan.write_text("\n".join(lines) + "\n")
    proc = subprocess.run([info.extra["wine"], info.extra["exe"], _windows_path(plan)], capture_output=True,
                          text=True, timeout=900,
                          env={**os.environ, "WINEDEBUG": "-all", "WINEPREFIX": info.extra["prefix"]})
    (work / "stderr.log").write_text(proc.stderr)
    stops = [ln for ln in proc.stderr.splitlines() if ln.startswith("stopped at")]
    message = stops[-1] if stops else ("" if proc.returncode == 0 else f"exit {proc.returncode}: "
                                                                       f"{last_line(proc.stderr)}")
    rows = [ln.split(",") for ln in proc.stdout.splitlines() if ln and ln[0].isdigit()]
    if not rows:
        return Outcome.failed(message or "no output")
    table = scenario.table_from_rows(["time", *reals, *integers], rows)
    return Outcome.from_table(table, proc.returncode == 0, message)


def run(info: HostInfo, fmu: Path, policy: int | None, work: Path) -> Outcome:
    _, values = scenario.input_rows(info.step_s)
    params = [] if policy is None else [(scenario.POLICY_PARAMETER, policy)]
    progress(f"wine policy {scenario.policy_label(policy)}")
    return _play(info, fmu, scenario.INPUTS, values, (*scenario.INPUTS, *scenario.FORCES),
                 (scenario.STATUS, scenario.POLICY_PARAMETER), params, info.step_s, work)


def run_case(info: HostInfo, fmu: Path, case, work: Path) -> Outcome:
    """A closed-loop model's case (compat/models.py) on the win64 binary of its all-platforms build."""
    values = case.signal(case.times())
    return _play(info, fmu, case.inputs, values, case.reals, case.integers, [], case.step_s, work)
