"""Build the StewartPlatform FMU:  ``python -m fmu.build [--pythonfmu] [--out-dir DIR] [--check]``.

Two builds of the same interface (one table, :mod:`fmu.stewart_platform_interface`, generates
both modelDescriptions and the native C header):

* native (default) -> ``fmu/build/StewartPlatform.fmu``: the FMI framework and model in C
  (``fmu/native``) over the stewart_core C kernel, no Python on the host.  This machine's binary
  (linux64 with ``cc``), or with ``--all-platforms`` linux64, win64 and darwin64 with zig
  (:mod:`fmu.native_build`); ``sources/`` either way.  Every build command says which it holds.
* pythonfmu (``--pythonfmu``) -> ``fmu/build/pythonfmu/StewartPlatform.fmu``: the Python slave in
  embedded CPython (:mod:`fmu.pythonfmu_build`), linux64 only.

The FMI 3.0 FMU (``--fmi3``, :mod:`fmu.build3`) is the native build with the FMI 3.0 row of
:mod:`fmu.fmi_versions` (every function here takes ``fmi``, default FMI 2.0): its framework,
platform folders, file name and token attribute; the code path is this one.

Both archives are written reproducibly (sorted entries, fixed timestamps and permissions), and the
GUID is a hash of every input that determines the FMU (sources, build tooling, toolchain versions,
build kind), so the same sources give the same bytes, different builds get different GUIDs, and
:func:`is_stale` can tell whether a built FMU matches the current sources.
"""

from __future__ import annotations

import argparse
import functools
import hashlib
import importlib.util
import io
import os
import subprocess
import sys
import tempfile
import time
import uuid
import zipfile
from collections.abc import Callable
from pathlib import Path

from lxml import etree

from . import freshness, native_build
from .fmi_versions import FMI2, FmiVersion
from .model_description import BuildFacts
from .stewart_platform_interface import MODEL_IDENTIFIER

FMU_DIR = Path(__file__).resolve().parent
REPO = FMU_DIR.parent
DEFAULT_OUT_DIR = FMU_DIR / "build"
KINDS = ("native", "pythonfmu")
#: Zip timestamp of every entry (the earliest a zip can store): content, not build time, decides.
_ZIP_EPOCH = (1980, 1, 1, 0, 0, 0)


def fmu_path(out_dir: str | Path = DEFAULT_OUT_DIR, kind: str = "native", fmi: FmiVersion = FMI2) -> Path:
    """Where :func:`build_fmu` writes the FMU of ``kind`` for ``out_dir``."""
    out_dir = Path(out_dir)
    return (out_dir if kind == "native" else out_dir / kind) / f"{MODEL_IDENTIFIER}{fmi.fmu_suffix}.fmu"


def _tooling_files() -> list[Path]:
    """The build tooling and interface: every fmu/*.py (they write the modelDescription and
    documentation) and stewart_core's Python sources (parameter names and start values)."""
    files = sorted(FMU_DIR.glob("*.py"))
    files += sorted(p for p in (REPO / "stewart_core").rglob("*") if p.is_file() and "__pycache__" not in p.parts
                    and p.suffix in (".py", ".toml"))
    return files


@functools.lru_cache(maxsize=16)
def source_digest(kind: str = "native", model: str = "stewart", platforms: str = "host",
                  fmi: FmiVersion = FMI2) -> str:
    """SHA-256 over the inputs of a build of ``kind``: tooling, sources, toolchains (native: those
    of ``platforms``, so a host-only and an all-platform build have different GUIDs), FMI version."""
    h = hashlib.sha256(f"stewart-fmu build {kind} {fmi.digest_tag}{model}\n".encode())
    files = list(_tooling_files())
    if kind == "native":
        h.update(native_build.input_digest(model, platforms, fmi).encode())
    else:
        from . import pythonfmu_build

        h.update(pythonfmu_build.digest_extra())
        files += pythonfmu_build.input_files()
    for path in sorted(set(files)):
        h.update(path.relative_to(REPO).as_posix().encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()


def expected_guid(kind: str = "native", model: str = "stewart", platforms: str = "host",
                  fmi: FmiVersion = FMI2) -> str:
    """The GUID (FMI 3.0: instantiationToken) a build of the current sources gets: a UUID made of
    the source digest."""
    return "{" + str(uuid.UUID(source_digest(kind, model, "host" if kind != "native" else platforms,
                                             fmi)[:32])) + "}"


def built_platforms(fmu: str | Path, fmi: FmiVersion = FMI2) -> tuple[str, ...]:
    """The platform folders under ``binaries/`` of a built FMU, in build order; () if unreadable."""
    try:
        with zipfile.ZipFile(fmu) as zf:
            found = {n.split("/")[1] for n in zf.namelist() if n.startswith("binaries/") and n.count("/") >= 2}
    except (OSError, zipfile.BadZipFile):
        return ()
    known = tuple(fmi.zig_targets)
    return tuple(p for p in known if p in found) + tuple(sorted(found - set(known)))


def platform_set(fmu: str | Path, fmi: FmiVersion = FMI2) -> str | None:
    """Which build a native FMU's binaries are (``host`` or ``all``), None if neither."""
    held = built_platforms(fmu, fmi)
    for platforms in native_build.PLATFORM_SETS:
        if held == native_build.platforms_of(platforms, fmi):
            return platforms
    return None


def describe_platforms(fmu: str | Path) -> str:
    """One line saying which binaries the FMI 2.0 ``fmu`` holds, and which it lacks."""
    held = built_platforms(fmu)
    lacking = [p for p in FMI2.zig_targets if p not in held]
    if not lacking:
        return f"binaries: {', '.join(held)} (every platform)"
    return (f"binaries: {', '.join(held) or 'none'} only -- no {', '.join(lacking)}: "
            "`stewart build-fmu --all-platforms` builds the distributable FMU")


def built_guid(fmu: str | Path, fmi: FmiVersion = FMI2) -> str | None:
    """The GUID (FMI 3.0: instantiationToken) in a built FMU's modelDescription.xml, None if it
    cannot be read."""
    try:
        with zipfile.ZipFile(fmu) as zf:
            return etree.fromstring(zf.read("modelDescription.xml")).get(fmi.token_attribute)
    except (OSError, KeyError, zipfile.BadZipFile, etree.XMLSyntaxError):
        return None


def is_stale(fmu: str | Path | None = None, kind: str = "native", platforms: str | None = None,
             model: str = "stewart", fmi: FmiVersion = FMI2) -> bool:
    """True if ``fmu`` (default: the ``kind`` FMU in fmu/build) is missing or was built from other
    sources than the current ones (its GUID differs from :func:`expected_guid`).  A native FMU is
    compared with the build of the binaries it holds (host only or every platform; neither: stale),
    or with a build of ``platforms`` if given (an FMU holding other platforms is stale)."""
    fmu = fmu_path(kind=kind, fmi=fmi) if fmu is None else fmu
    if kind == "native":
        check = freshness.check_name(kind, model, fmi.digest_tag)
        if freshness.still_fresh(fmu, check, platforms):
            return False
        held = platform_set(fmu, fmi)
        if held is None or (platforms is not None and held != platforms):
            return True
        stale = built_guid(fmu, fmi) != expected_guid(kind, model, held, fmi)
        if stale:
            freshness.forget(fmu)
        else:
            freshness.record(fmu, check, held, input_files(model, fmi), native_build.toolchain_executables(held, fmi))
        return stale
    return built_guid(fmu) != expected_guid(kind)


def input_files(model: str = "stewart", fmi: FmiVersion = FMI2) -> list[Path]:
    """Every file :func:`source_digest` reads for a native build of ``model``."""
    return _tooling_files() + native_build.source_files(model, fmi)


@functools.cache
def _inputs_commit_time() -> str | None:
    """Commit time (seconds) of the last commit that changed fmu/ or stewart_core/ (the build's
    inputs), None outside a git checkout of this project (an installed package).  Not HEAD's time:
    a commit of docs or tests would change the FMU's bytes; and looked up once per process, so the
    builds of one run (a test session's FMU and its rebuild) carry one stamp while commits land."""
    def git(*args: str) -> str:
        return subprocess.run(["git", "-C", str(REPO), *args], check=True, capture_output=True, text=True,
                              timeout=30).stdout.strip()

    try:
        if Path(git("rev-parse", "--show-toplevel")).resolve() != REPO.resolve():
            return None           # an install inside another repository (a venv in a project)
        return git("log", "-1", "--format=%ct", "--", "fmu", "stewart_core") or None
    except (OSError, subprocess.SubprocessError):
        return None


def _generation_time() -> str:
    """UTC time stamp for generationDateAndTime: SOURCE_DATE_EPOCH if set (reproducible-builds
    convention), else the time of the last commit that changed the build's inputs, else the zip
    epoch."""
    epoch = os.environ.get("SOURCE_DATE_EPOCH") or _inputs_commit_time()
    seconds = int(epoch) if epoch else 315532800
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(seconds))


def _write_reproducible(entries: dict[str, bytes], dest: Path) -> None:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for name in sorted(entries):
            info = zipfile.ZipInfo(name, date_time=_ZIP_EPOCH)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.create_system = 3                                   # unix permissions below
            mode = 0o755 if name.startswith("binaries/") else 0o644
            info.external_attr = (0o100000 | mode) << 16
            zf.writestr(info, entries[name], compresslevel=9)
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = dest.with_suffix(".fmu.tmp")
    tmp.write_bytes(buf.getvalue())
    tmp.replace(dest)             # atomic: a reader never sees a half-written FMU


def _native_entries(tmp: Path, guid: str, stamp: str, model: str, platforms: str,
                    fmi: FmiVersion) -> dict[str, bytes]:
    sources = tmp / "sources"
    c_files = native_build.stage_sources(sources, guid, model, fmi)
    entries = native_build.compile_binaries(sources, c_files, tmp / "bin", platforms, model, fmi)
    for path in sorted(sources.iterdir()):
        entries[f"sources/{path.name}"] = path.read_bytes()
    tools = "; ".join(t.identity for t in native_build.toolchains(platforms, fmi))
    facts = BuildFacts(generation_tool=f"{fmi.generation_tool} ({tools})", needs_execution_tool=False,
                       log_categories=fmi.log_categories, source_files=tuple(c_files),
                       provides_directional_derivative=model in native_build.MODEL_SOURCES)
    closed_loop = native_build._closed_loop_model(model)    # plant, controller, pose source: fmu.models
    iface = None if closed_loop is None else closed_loop.interface()
    entries["modelDescription.xml"] = fmi.generate(guid, stamp, facts, iface)
    return entries


def build_fmu(out_dir: str | Path = DEFAULT_OUT_DIR, use_shim: bool = True, kind: str = "native",
              model: str = "stewart", dest: str | Path | None = None, platforms: str = "host",
              fmi: FmiVersion = FMI2) -> Path:
    """Build the FMU of ``kind`` (``native`` or ``pythonfmu``) into ``out_dir``; returns its path
    (:func:`fmu_path`, or ``dest`` if given).  ``platforms`` (native only): ``host`` this machine's
    binary only, ``all`` every platform (zig).  ``use_shim=False`` (pythonfmu only) keeps pythonfmu's
    binary as the entry point.  ``model="nothing"`` (native only) builds the benchmark's do-nothing
    FMU with the same variables; ``plant``, ``controller``, ``pose_source`` (native only, with ``dest``)
    the closed loop's FMUs (:func:`fmu.models.build_model_fmu` is their entry point).  ``fmi``: the
    version (:data:`fmu.fmi_versions.FMI3`: the FMI 3.0 FMU, native only)."""
    if kind not in KINDS:
        raise ValueError(f"unknown FMU build kind {kind!r}: use one of {', '.join(KINDS)}")
    if kind != "native" and fmi is not FMI2:
        raise ValueError(f"the {kind} build is FMI 2.0 only")
    native_build.platforms_of(platforms, fmi)         # an unknown set fails here, before any work
    guid, stamp = expected_guid(kind, model, platforms, fmi), _generation_time()
    with tempfile.TemporaryDirectory(prefix="stewart_fmu_") as tmpd:
        if kind == "native":
            entries = _native_entries(Path(tmpd), guid, stamp, model, platforms, fmi)
        else:
            from . import pythonfmu_build

            entries = pythonfmu_build.build_entries(Path(tmpd), guid, stamp, use_shim=use_shim)
    for name, problems_of in fmi.schemas:
        problems = problems_of(entries[name])
        if problems:
            raise RuntimeError(f"{name} does not validate against the {fmi.name} schema:\n" + "\n".join(problems))
    if model in native_build.MODEL_SOURCES:    # the closed loop's FMUs are documented in docs/plant.md
        entries["documentation/index.html"] = fmi.documentation(kind)
    target = Path(dest) if dest is not None else fmu_path(out_dir, kind, fmi)
    _write_reproducible(entries, target)
    return target


def _importable(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):
        return False


def check_or_build(prog: str, target: Path, check: bool, stale: Callable[[], bool], build: Callable[[], Path],
                   fmi: FmiVersion = FMI2) -> int:
    """The end of a build command (``prog``): with ``check`` say whether ``target`` is stale (exit
    status 1 if so), else build it (exit status 2 and one line for a RuntimeError) and say what was
    built: its token (FMI 2.0: and the binaries it holds)."""
    if check:
        is_old = stale()
        print(f"{target}: {'stale' if is_old else 'up to date'}")
        return 1 if is_old else 0
    try:
        path = build()
    except RuntimeError as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return 2
    holds = f"; {describe_platforms(path)}" if fmi is FMI2 else ""
    print(f"built {path} ({fmi.token_attribute} {built_guid(path, fmi)}){holds}")
    return 0


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if "--fmi3" in argv:   # the FMI 3.0 FMU from the same sources (fmu/build3.py)
        from . import build3

        return build3.main([a for a in argv if a != "--fmi3"])
    parser = argparse.ArgumentParser(prog="python -m fmu.build", description=__doc__.splitlines()[0],
                                     epilog="Default: the native C FMU -> fmu/build/StewartPlatform.fmu.")
    parser.add_argument("--out-dir", default=str(DEFAULT_OUT_DIR), help="output folder (default fmu/build)")
    parser.add_argument("--pythonfmu", action="store_true",
                        help="build the pythonfmu variant instead -> OUT_DIR/pythonfmu/StewartPlatform.fmu")
    parser.add_argument("--check", action="store_true",
                        help="only report whether the FMU in --out-dir is stale (exit status 1 if so)")
    parser.add_argument("--no-shim", action="store_true", help="with --pythonfmu: keep pythonfmu's binary unwrapped")
    parser.add_argument("--fmi3", action="store_true",
                        help="build the FMI 3.0 FMU instead -> OUT_DIR/StewartPlatform-fmi3.fmu (python -m fmu.build3)")
    parser.add_argument("--all-platforms", action="store_true",
                        help="native: linux64, win64 and darwin64 binaries, cross-compiled with zig (the "
                             "distributable FMU; pip install -e '.[cross]'); default: this machine's only")
    args = parser.parse_args(argv)
    kind = "pythonfmu" if args.pythonfmu else "native"
    platforms = "all" if args.all_platforms else "host"
    if kind == "pythonfmu" and not args.check and not _importable("pythonfmu"):
        print("python -m fmu.build: --pythonfmu needs the [pythonfmu] extra: pip install -e '.[pythonfmu]'",
              file=sys.stderr)
        return 2
    target = fmu_path(args.out_dir, kind)
    return check_or_build("python -m fmu.build", target, args.check,
                          lambda: is_stale(target, kind, platforms if args.all_platforms else None),
                          lambda: build_fmu(args.out_dir, use_shim=not args.no_shim, kind=kind, platforms=platforms))


if __name__ == "__main__":
    sys.exit(main())
