"""VDMCheck2 and VDMCheck3 (INTO-CPS-Association/FMI-VDM-Model): static checks of
modelDescription.xml against the VDM-SL models of the FMI 2.0 and FMI 3.0 standards.  They run
nothing, so a row is the same for every policy: one row, "policy" n/a.  VDMCheck2 checks the FMI 2.0
FMU, VDMCheck3 the FMI 3.0 one.

Install: a pom in the cache that depends on ``org.into-cps.vdmcheck.fmi2:vdmcheck2``; Maven copies
it and its dependencies (VDMJ, the models) into ``install/vdmcheck2/lib`` without version suffixes,
and the folder is laid out like the project's distribution zip (which Maven Central does not
serve): the static model and the FMI 2.0 schema unpacked beside the jars, which VDMCheck runs as
``java -jar xsd2vdm.jar`` and ``java -cp vdmj.jar:annotations.jar`` from its own folder.

VDMCheck3 is not on Maven Central, so it is built from the project's sources at the tag of the same
release (Release/1.1.3) with Maven, with two changes: its pom asks for VDMJ ``4.5.0-P``, which only
the project's snapshot repository serves (not reachable here), so it is built against the released
VDMJ 4.5.0 that VDMCheck2 uses too; and one line of its annotation code reads an integer literal
through the 4.5.0-P API (``value.longValue()``), which in 4.5.0 is the ``long`` itself.  The build's
distribution zip is unpacked into ``install/vdmcheck3`` and run with its own ``VDMCheck3.sh``.  Both
checkers were seen to report "Errors found." for a modelDescription with a duplicated value
reference, so their "No errors found." means something.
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
#: VDMCheck3, the project's FMI 3.0 checker, for the FMI 3.0 FMU (built from source, see above)
FMI3_NAME = "vdmcheck3"
FMI3 = True
VDMCHECK3_REPO, VDMCHECK3_TAG = "INTO-CPS-Association/FMI-VDM-Model", "Release/1.1.3"
#: (file, text of the release, text built here): see the module docstring
VDMCHECK3_PATCHES = (
    ("fmi3/vdmcheck/pom.xml", "<vdmj.version>4.5.0-P</vdmj.version>", "<vdmj.version>4.5.0</vdmj.version>"),
    ("fmi3/vdmcheck/src/main/java/vdmcheck/annotations/in/INOnFailAnnotation.java",
     "Long.valueOf(num.value.value.longValue())", "Long.valueOf(num.value.value)"),
)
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
    tools = {f"{ARTIFACT[0]}:{ARTIFACT[1]} (Maven Central)": ARTIFACT[2], "java": java}
    extra = {"classpath": f"{lib}/*"}
    try:
        extra["vdmcheck3"] = _prepare_vdmcheck3(cache)
        tools[f"vdmcheck3 ({VDMCHECK3_REPO} {VDMCHECK3_TAG}, built from source against VDMJ 4.5.0)"] = \
            VDMCHECK3_TAG.split("/")[1]
    except ToolUnavailable as exc:          # VDMCheck2's rows do not depend on it
        extra["vdmcheck3_unavailable"] = str(exc)
    return HostInfo(NAME, ARTIFACT[2], tools, extra)


def _prepare_vdmcheck3(cache: Cache) -> Path:
    """The unpacked VDMCheck3 distribution (its folder holds VDMCheck3.sh), built once."""
    from compat.toolchain import checkout

    install = cache.install("vdmcheck3")
    script = next(install.glob("*/VDMCheck3.sh"), None)
    if script is not None:
        script.chmod(0o755)     # it finds its folder with `which $0`; the zip keeps no modes
        return script.parent
    src = checkout(cache, VDMCHECK3_REPO, VDMCHECK3_TAG, name="FMI-VDM-Model-vdmcheck3")
    for rel, old, new in VDMCHECK3_PATCHES:
        path = src / rel
        text = path.read_text()
        if old in text:
            path.write_text(text.replace(old, new))
        elif new not in text:
            raise ToolUnavailable(f"{rel} of {VDMCHECK3_TAG} does not hold the text to change ({old!r})")
    progress(f"building VDMCheck3 ({VDMCHECK3_TAG}) with Maven")
    run_logged(["mvn", "-q", "-B", "-DskipTests", "-pl", "fmi3/vdmcheck", "-am", "package"], cache.log("vdmcheck3"),
               cwd=src, timeout_s=1800)
    dist = next((src / "fmi3" / "vdmcheck" / "target").glob("vdmcheck3-*-distribution*.zip"), None)
    if dist is None:
        raise ToolUnavailable(f"Maven built no VDMCheck3 distribution zip (log {cache.log('vdmcheck3')})")
    with zipfile.ZipFile(dist) as zf:
        zf.extractall(install)
    script = next(install.glob("*/VDMCheck3.sh"), None)
    if script is None:
        raise ToolUnavailable(f"{dist.name} holds no VDMCheck3.sh")
    script.chmod(0o755)
    return script.parent


def _unpack(jar: Path, into: Path, keep) -> None:
    if not jar.exists():
        raise ToolUnavailable(f"Maven did not bring {jar.name}")
    with zipfile.ZipFile(jar) as zf:
        zf.extractall(into, [n for n in zf.namelist() if keep(n)])


def _fmi_version(fmu: Path) -> str:
    import re

    with zipfile.ZipFile(fmu) as zf:
        head = zf.read("modelDescription.xml")[:4000].decode("utf-8", "replace")
    found = re.search(r'fmiVersion="([^"]+)"', head)
    return found.group(1) if found else "?"


def run(info: HostInfo, fmu: Path, policy: int | None, work: Path) -> Outcome:
    if _fmi_version(fmu).startswith("3"):
        if "vdmcheck3" not in info.extra:
            return Outcome.failed(f"VDMCheck3 unavailable: {info.extra.get('vdmcheck3_unavailable', '?')}")
        progress("vdmcheck3 (static check of modelDescription.xml)")
        tool = "vdmcheck3"
        proc = subprocess.run(["bash", str(Path(info.extra["vdmcheck3"]) / "VDMCheck3.sh"), str(fmu.resolve())],
                              cwd=work, capture_output=True, text=True, timeout=600)
    else:
        progress("vdmcheck2 (static check of modelDescription.xml)")
        tool = "vdmcheck2"
        proc = subprocess.run(["java", "-cp", info.extra["classpath"], MAIN_CLASS, str(fmu)], cwd=work,
                              capture_output=True, text=True, timeout=600)
    text = (proc.stdout + proc.stderr).strip()
    (work / f"{tool}.log").write_text(text)
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    ok = proc.returncode == 0 and any("No errors found" in ln for ln in lines)
    findings = [ln for ln in lines if "error" in ln.lower() or "warning" in ln.lower()]
    message = "; ".join(findings)[:400] if findings else last_line(text)
    return Outcome(None, ok, message)
