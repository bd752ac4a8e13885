"""Build the FMI 3.0 FMU:  ``python -m fmu.build3 [--all-platforms] [--out-dir DIR] [--check]``
(also ``python -m fmu.build --fmi3``).

``fmu/build/StewartPlatform-fmi3.fmu``: the FMI 3.0 framework (``fmu/native/fmu_framework3.c``)
over the same model (``stewart_model.c``) and kernel as the FMI 2.0 FMU, its modelDescription from
the same interface table (:mod:`fmu.model_description3`), binaries in FMI 3.0 platform tuples
(:mod:`fmu.native_build3`), ``sources/`` with ``buildDescription.xml``.  Written reproducibly like
the FMI 2.0 archive; the instantiationToken is a hash of every input, as the FMI 2.0 GUID is.
"""

from __future__ import annotations

import argparse
import functools
import hashlib
import html
import sys
import tempfile
import uuid
import zipfile
from pathlib import Path

from lxml import etree

from . import build, native_build3
from .fmi3_interface import start_text, variables3
from .model_description import BuildFacts
from .model_description3 import LOG_CATEGORIES3, generate3, schema_problems3
from .stewart_platform_interface import MODEL_IDENTIFIER

FMU_NAME = f"{MODEL_IDENTIFIER}-fmi3.fmu"


def fmu_path3(out_dir: str | Path = build.DEFAULT_OUT_DIR) -> Path:
    return Path(out_dir) / FMU_NAME


@functools.lru_cache(maxsize=8)
def source_digest3(model: str = "stewart", platforms: str = "host") -> str:
    h = hashlib.sha256(f"stewart-fmu build native fmi3 {model}\n".encode())
    h.update(native_build3.input_digest3(model, platforms).encode())
    for path in sorted(set(build._tooling_files())):
        h.update(path.relative_to(build.REPO).as_posix().encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()


def expected_token3(model: str = "stewart", platforms: str = "host") -> str:
    """The instantiationToken a build of the current sources gets."""
    return "{" + str(uuid.UUID(source_digest3(model, platforms)[:32])) + "}"


def built_token3(fmu: str | Path) -> str | None:
    try:
        with zipfile.ZipFile(fmu) as zf:
            return etree.fromstring(zf.read("modelDescription.xml")).get("instantiationToken")
    except (OSError, KeyError, zipfile.BadZipFile, etree.XMLSyntaxError):
        return None


def built_platforms3(fmu: str | Path) -> tuple[str, ...]:
    try:
        with zipfile.ZipFile(fmu) as zf:
            names = zf.namelist()
        return tuple(sorted({n.split("/")[1] for n in names if n.startswith("binaries/") and n.count("/") == 2}))
    except (OSError, zipfile.BadZipFile):
        return ()


def is_stale3(fmu: str | Path | None = None) -> bool:
    """True if the FMI 3.0 FMU is missing or was built from other sources (host or all platforms)."""
    fmu = fmu_path3() if fmu is None else fmu
    held = built_platforms3(fmu)
    platforms = "all" if len(held) == len(native_build3.ZIG_TARGETS3) else "host"
    return built_token3(fmu) != expected_token3(platforms=platforms)


def index_html3() -> bytes:
    """documentation/index.html: the FMI 3.0 variables; the behaviour is the FMI 2.0 FMU's."""
    rows = []
    for v in variables3():
        dims = "".join(f"[{d}]" for d in v.dims)
        rows.append("<tr>" + "".join(f"<td>{html.escape(str(x))}</td>" for x in (
            v.value_reference, v.name + dims, v.causality, v.variability, v.type, v.unit or "",
            start_text(v) or "", v.description)) + "</tr>")
    text = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{MODEL_IDENTIFIER} FMU (FMI 3.0)</title></head>
<body>
<h1>{MODEL_IDENTIFIER}: inverse dynamics of a 6-UPS Stewart platform (FMI 3.0 Co-Simulation)</h1>
<p>The same model as the FMI 2.0 FMU, with the inputs and per-leg outputs as arrays (element order
row-major: <code>joint_force[i][k]</code> is leg i+1, component x, y, z). Outputs are bit-identical to the
FMI 2.0 FMU's on the same inputs. Co-Simulation only; no event mode, clocks or intermediate update.
<code>fmi3DoStep</code> reports an infeasible pose per <code>infeasible_pose_policy</code> (0 discard: fmi3Discard,
nothing changes, <code>lastSuccessfulTime</code> stays at the communication point; 1 warning; 2 hold, the
default); the getters return fmi3OK with the last valid outputs and <code>status</code> tells why.
Tunable parameters, FMU states with serialization, <code>fmi3GetDirectionalDerivative</code> and
<code>fmi3GetAdjointDerivative</code> (the kernel's exact Jacobian). Plain C binaries (libc and libm only),
<code>sources/buildDescription.xml</code> for a source build; no environment variables, no resources.</p>
<table border="1" cellspacing="0" cellpadding="2">
<tr><th>vr</th><th>name</th><th>causality</th><th>variability</th><th>type</th><th>unit</th><th>start</th>
<th>description</th></tr>
{chr(10).join(rows)}
</table>
</body></html>
"""
    return text.encode()


def build_fmu3(out_dir: str | Path = build.DEFAULT_OUT_DIR, model: str = "stewart", dest: str | Path | None = None,
               platforms: str = "host") -> Path:
    """Build the FMI 3.0 FMU into ``out_dir`` (or ``dest``); returns its path.  ``model="nothing"``
    builds the benchmark's do-nothing FMU with the same variables; ``plant`` (``controller``,
    ``pose_source``; with ``dest``) a closed-loop FMU (:func:`fmu.models.build_model_fmu3`)."""
    token, stamp = expected_token3(model, platforms), build._generation_time()
    with tempfile.TemporaryDirectory(prefix="stewart_fmu3_") as tmpd:
        tmp = Path(tmpd)
        sources = tmp / "sources"
        c_files = native_build3.stage_sources3(sources, token, model)
        entries = native_build3.compile_binaries3(sources, c_files, tmp / "bin", platforms, model)
        for path in sorted(sources.iterdir()):
            entries[f"sources/{path.name}"] = path.read_bytes()
    tools = "; ".join(t.identity for t in native_build3.toolchains3(platforms))
    facts = BuildFacts(generation_tool=f"stewart-fmu native C, FMI 3.0 ({tools})", needs_execution_tool=False,
                       log_categories=LOG_CATEGORIES3)
    closed_loop = native_build3.native_build._closed_loop_model(model)   # plant, controller, pose source
    entries["modelDescription.xml"] = generate3(token, stamp, facts, None if closed_loop is None else
                                                closed_loop.interface())
    for name, schema in (("modelDescription.xml", "fmi3ModelDescription.xsd"),
                         ("sources/buildDescription.xml", "fmi3BuildDescription.xsd")):
        problems = schema_problems3(entries[name], schema)
        if problems:
            raise RuntimeError(f"{name} does not validate against the FMI 3.0 schema:\n" + "\n".join(problems))
    if closed_loop is None:           # the closed loop's FMUs are documented in docs/plant.md
        entries["documentation/index.html"] = index_html3()
    target = Path(dest) if dest is not None else fmu_path3(out_dir)
    build._write_reproducible(entries, target)
    return target


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m fmu.build3", description=__doc__.splitlines()[0])
    parser.add_argument("--out-dir", default=str(build.DEFAULT_OUT_DIR), help="output folder (default fmu/build)")
    parser.add_argument("--all-platforms", action="store_true",
                        help="binaries for x86_64/aarch64 Linux, x86_64 Windows, x86_64/aarch64 macOS (zig)")
    parser.add_argument("--check", action="store_true", help="exit status 1 if the FMU is stale")
    parser.add_argument("--model", choices=("plant", "controller", "pose_source"), default=None,
                        help="a closed-loop FMU instead -> OUT_DIR/<modelIdentifier>-fmi3.fmu (docs/plant.md)")
    args = parser.parse_args(argv)
    if args.model is not None:
        from . import models

        if args.check:
            stale = models.is_model_stale3(args.model, models.model_fmu_path3(args.model, args.out_dir))
            print(f"{models.model_fmu_path3(args.model, args.out_dir)}: {'stale' if stale else 'up to date'}")
            return 1 if stale else 0
        try:
            path = models.build_model_fmu3(args.model, args.all_platforms, args.out_dir, force=True)
        except RuntimeError as exc:
            print(f"python -m fmu.build3: {exc}", file=sys.stderr)
            return 2
        print(f"built {path} (instantiationToken {built_token3(path)})")
        return 0
    target = fmu_path3(args.out_dir)
    if args.check:
        stale = is_stale3(target)
        print(f"{target}: {'stale' if stale else 'up to date'}")
        return 1 if stale else 0
    try:
        path = build_fmu3(args.out_dir, platforms="all" if args.all_platforms else "host")
    except RuntimeError as exc:
        print(f"python -m fmu.build3: {exc}", file=sys.stderr)
        return 2
    print(f"built {path} (instantiationToken {built_token3(path)})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
