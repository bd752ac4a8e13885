"""Build ``fmu/build/StewartPlatform.fmu`` with pythonfmu:  ``python -m fmu.build [--out-dir DIR]``.

Steps: pythonfmu packs the slave script, the interface and derivative modules and the
``stewart_core`` package into ``resources/`` (so a host needs only Python + numpy); the
modelDescription.xml is then completed (:mod:`fmu.model_description`), the binary shim replaces
pythonfmu's library entry point (:mod:`fmu.shim`), and the archive is rewritten reproducibly:
sorted entries, fixed timestamps and permissions.  The GUID is a hash of every build input, so
:func:`is_stale` can tell whether a built FMU matches the current sources.
"""

from __future__ import annotations

import argparse
import hashlib
import io
import os
import subprocess
import sys
import tempfile
import time
import uuid
import zipfile
from pathlib import Path

import pythonfmu
from lxml import etree

from . import model_description, shim
from .stewart_platform_interface import MODEL_IDENTIFIER

FMU_DIR = Path(__file__).resolve().parent
REPO = FMU_DIR.parent
DEFAULT_OUT_DIR = FMU_DIR / "build"
SLAVE_SCRIPT = FMU_DIR / "stewart_platform_fmu.py"
#: Modules shipped next to the slave script in resources/ (top-level imports of the script).
SLAVE_MODULES = (FMU_DIR / "stewart_platform_interface.py", FMU_DIR / "stewart_platform_derivatives.py")
CORE_PACKAGE = REPO / "stewart_core"
#: FMU capability flags passed to pythonfmu (it writes them into <CoSimulation>).
CAPABILITIES = {"canGetAndSetFMUstate": True, "canSerializeFMUstate": True,
                "canHandleVariableCommunicationStepSize": True}
#: Zip timestamp of every entry (the earliest a zip can store): content, not build time, decides.
_ZIP_EPOCH = (1980, 1, 1, 0, 0, 0)


def fmu_path(out_dir: str | Path = DEFAULT_OUT_DIR) -> Path:
    """Where :func:`build_fmu` writes the FMU for ``out_dir``."""
    return Path(out_dir) / f"{MODEL_IDENTIFIER}.fmu"


def _source_files() -> list[Path]:
    """Every file whose content determines the FMU: build tooling, slave, core, shim source."""
    files = sorted(FMU_DIR.glob("*.py")) + sorted((FMU_DIR / "shim").glob("*.c"))
    files += sorted(p for p in CORE_PACKAGE.rglob("*") if p.is_file() and "__pycache__" not in p.parts
                    and p.suffix in (".py", ".toml"))
    return files


def source_digest() -> str:
    """SHA-256 over the build inputs (relative paths and contents) and the pythonfmu version."""
    h = hashlib.sha256()
    h.update(f"pythonfmu {pythonfmu.__version__}\n".encode())
    for path in _source_files():
        h.update(path.relative_to(REPO).as_posix().encode() + b"\0")
        h.update(path.read_bytes() + b"\0")
    return h.hexdigest()


def expected_guid() -> str:
    """The GUID a build of the current sources gets: a UUID made of the source digest."""
    return "{" + str(uuid.UUID(source_digest()[:32])) + "}"


def built_guid(fmu: str | Path) -> str | None:
    """The GUID in a built FMU's modelDescription.xml, None if it cannot be read."""
    try:
        with zipfile.ZipFile(fmu) as zf:
            return etree.fromstring(zf.read("modelDescription.xml")).get("guid")
    except (OSError, KeyError, zipfile.BadZipFile, etree.XMLSyntaxError):
        return None


def is_stale(fmu: str | Path | None = None) -> bool:
    """True if ``fmu`` (default ``fmu/build/StewartPlatform.fmu``) is missing or was built from other
    sources than the current ones (its GUID differs from :func:`expected_guid`)."""
    return built_guid(fmu_path() if fmu is None else fmu) != expected_guid()


def _generation_time() -> str:
    """UTC time stamp for generationDateAndTime: SOURCE_DATE_EPOCH if set (reproducible-builds
    convention), else the time of the git HEAD commit, else the zip epoch."""
    epoch = os.environ.get("SOURCE_DATE_EPOCH")
    if epoch is None:
        try:
            epoch = subprocess.run(["git", "-C", str(REPO), "log", "-1", "--format=%ct"], check=True,
                                   capture_output=True, text=True, timeout=10).stdout.strip() or None
        except (OSError, subprocess.SubprocessError):
            epoch = None
    seconds = int(epoch) if epoch else 315532800
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(seconds))


def _pythonfmu_build(tmp: Path) -> Path:
    """Run pythonfmu's builder; returns the raw FMU it wrote into ``tmp``."""
    from pythonfmu.builder import FmuBuilder

    # pythonfmu imports the script by module name from its folder; keep sys.path as it was.
    saved = list(sys.path)
    try:
        return Path(FmuBuilder.build_FMU(SLAVE_SCRIPT, dest=tmp,
                                         project_files=[*SLAVE_MODULES, CORE_PACKAGE], **CAPABILITIES))
    finally:
        sys.path[:] = saved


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
    tmp = dest.with_suffix(".fmu.tmp")
    tmp.write_bytes(buf.getvalue())
    tmp.replace(dest)             # atomic: a reader never sees a half-written FMU


def build_fmu(out_dir: str | Path = DEFAULT_OUT_DIR, use_shim: bool = True) -> Path:
    """Build the FMU into ``out_dir``; returns its path.  ``use_shim=False`` keeps pythonfmu's binary
    as the entry point (then fmi2GetReal and fmi2ExitInitializationMode always return fmi2OK)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    guid, stamp = expected_guid(), _generation_time()
    with tempfile.TemporaryDirectory(prefix="stewart_fmu_") as tmpd:
        raw = _pythonfmu_build(Path(tmpd))
        with zipfile.ZipFile(raw) as zf:
            entries = {i.filename: zf.read(i) for i in zf.infolist() if not i.is_dir()
                       and "__pycache__" not in i.filename}
        xml = model_description.complete(entries["modelDescription.xml"], guid, stamp)
        problems = model_description.schema_problems(xml)
        if problems:
            raise RuntimeError("modelDescription.xml does not validate against the FMI 2.0 schema:\n"
                               + "\n".join(problems))
        entries["modelDescription.xml"] = xml
        if use_shim:
            entries.update(shim.binary_entries(entries, Path(tmpd)))
    dest = fmu_path(out_dir)
    _write_reproducible(entries, dest)
    return dest


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m fmu.build", description=__doc__.splitlines()[0])
    parser.add_argument("--out-dir", default=str(DEFAULT_OUT_DIR), help="output folder (default fmu/build)")
    parser.add_argument("--check", action="store_true",
                        help="only report whether the FMU in --out-dir is stale (exit status 1 if so)")
    parser.add_argument("--no-shim", action="store_true", help="keep pythonfmu's binary unwrapped")
    args = parser.parse_args(argv)
    if args.check:
        stale = is_stale(fmu_path(args.out_dir))
        print(f"{fmu_path(args.out_dir)}: {'stale' if stale else 'up to date'}")
        return 1 if stale else 0
    path = build_fmu(args.out_dir, use_shim=not args.no_shim)
    print(f"built {path} (guid {built_guid(path)})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
