"""VDMCheck2 (INTO-CPS-Association/FMI-VDM-Model) from Maven Central: a static check of
modelDescription.xml against the VDM-SL model of the FMI 2.0 standard.  It runs nothing, so its
row is the same for every policy: one row, "policy" n/a.

Install: a pom in the cache that depends on ``org.into-cps.vdmcheck.fmi2:vdmcheck2``; Maven copies
it and its dependencies (VDMJ, the models) into ``install/vdmcheck2/lib`` without version suffixes,
and the folder is laid out like the project's distribution zip (which Maven Central does not
serve): the static model and the FMI 2.0 schema unpacked beside the jars, which VDMCheck runs as
``java -jar xsd2vdm.jar`` and ``java -cp vdmj.jar:annotations.jar`` from its own folder.
"""

from __future__ import annotations

import shutil
import subprocess
import zipfile
from pathlib import Path

from compat.hosts.base import HostInfo, Outcome, last_line
from compat.toolchain import Cache, ToolUnavailable, progress, run_logged

NAME = "vdmcheck2"
PIP = False
#: VDMCheck3, the project's FMI 3.0 checker, for the FMI 3.0 FMU: not served where VDMCheck2 comes from
FMI3_NAME = "vdmcheck3"
FMI3 = ("VDMCheck3 (INTO-CPS-Association/FMI-VDM-Model, the FMI 3.0 checker beside VDMCheck2) is not on Maven "
        "Central: org.into-cps.vdmcheck.fmi3:vdmcheck3:1.1.3 (the version of the vdmcheck2 used here) does not "
        "resolve, and the registry list of this machine names no other; fmpy's validation and the FMI 3.0 XSD "
        "check the modelDescription instead (tests/test_fmu3.py)")
STATIC = True                       #: a static check: one run, no policy
ARTIFACT = ("org.into-cps.vdmcheck.fmi2", "vdmcheck2", "1.1.3")
MAIN_CLASS = "VDMCheck"

_POM = """<?xml version="1.0" encoding="UTF-8"?>
<project xmlns="http://maven.apache.org/POM/4.0.0">
  <modelVersion>4.0.0</modelVersion>
  <groupId>local.stewart-fmu</groupId><artifactId>vdmcheck2-install</artifactId><version>1</version>
  <dependencies><dependency>
    <groupId>{0}</groupId><artifactId>{1}</artifactId><version>{2}</version>
  </dependency></dependencies>
</project>
"""


def prepare(cache: Cache) -> HostInfo:
    for tool in ("mvn", "java"):
        if shutil.which(tool) is None:
            raise ToolUnavailable(f"{tool} is not installed (Debian maven / a JDK)")
    lib = cache.install("vdmcheck2") / "lib"
    jar = lib / f"{ARTIFACT[1]}.jar"
    if not (lib / "fmi2schema").exists():
        src = cache.src("vdmcheck2-install")
        src.mkdir(parents=True, exist_ok=True)
        (src / "pom.xml").write_text(_POM.format(*ARTIFACT))
        progress(f"fetching {':'.join(ARTIFACT)} and its dependencies with Maven")
        run_logged(["mvn", "-q", "-B", "dependency:copy-dependencies", f"-DoutputDirectory={lib}",
                    "-Dmdep.stripVersion=true"], cache.log("vdmcheck2"), cwd=src, timeout_s=900)
        _unpack(lib / "static-model.jar", lib, lambda n: not n.startswith(("Tests/", "META-INF/")))
        _unpack(jar, lib, lambda n: n.startswith("fmi2schema/"))
    if not jar.exists() or not (lib / "fmi2schema").exists():
        raise ToolUnavailable(f"Maven finished without {jar} (log {cache.log('vdmcheck2')})")
    java = subprocess.run(["java", "-version"], capture_output=True, text=True).stderr.splitlines()[0]
    return HostInfo(NAME, ARTIFACT[2], {f"{ARTIFACT[0]}:{ARTIFACT[1]} (Maven Central)": ARTIFACT[2], "java": java},
                    {"classpath": f"{lib}/*"})


def _unpack(jar: Path, into: Path, keep) -> None:
    if not jar.exists():
        raise ToolUnavailable(f"Maven did not bring {jar.name}")
    with zipfile.ZipFile(jar) as zf:
        zf.extractall(into, [n for n in zf.namelist() if keep(n)])


def run(info: HostInfo, fmu: Path, policy: int | None, work: Path) -> Outcome:
    progress("vdmcheck2 (static check of modelDescription.xml)")
    proc = subprocess.run(["java", "-cp", info.extra["classpath"], MAIN_CLASS, str(fmu)], cwd=work,
                          capture_output=True, text=True, timeout=600)
    text = (proc.stdout + proc.stderr).strip()
    (work / "vdmcheck2.log").write_text(text)
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    ok = proc.returncode == 0 and any("No errors found" in ln for ln in lines)
    findings = [ln for ln in lines if "error" in ln.lower() or "warning" in ln.lower()]
    message = "; ".join(findings)[:400] if findings else last_line(text)
    return Outcome(None, ok, message)
