"""The pythonfmu build of the FMU (``python -m fmu.build --pythonfmu``): same variables as the
native build, but the model is the Python slave ``fmu/stewart_platform_fmu.py`` run by pythonfmu's
embedded CPython.

pythonfmu packs the slave, its three helper modules and the ``stewart_core`` package into
``resources/``; its modelDescription is replaced by the one generated from the interface table
(after checking that pythonfmu registered the same variables); the status shim (:mod:`fmu.shim`)
becomes the linux64 entry point.  pythonfmu's stock win64 DLL is dropped: without the shim it
cannot return the documented statuses (use the native build on Windows and macOS).
"""

from __future__ import annotations

import sys
import zipfile
from pathlib import Path

import pythonfmu

from . import model_description, shim

FMU_DIR = Path(__file__).resolve().parent
REPO = FMU_DIR.parent
SLAVE_SCRIPT = FMU_DIR / "stewart_platform_fmu.py"
#: Modules shipped next to the slave script in resources/ (top-level imports of the script).
SLAVE_MODULES = (FMU_DIR / "stewart_platform_framework.py", FMU_DIR / "stewart_platform_interface.py",
                 FMU_DIR / "stewart_platform_derivatives.py")
CORE_PACKAGE = REPO / "stewart_core"
CAPABILITIES = {"canGetAndSetFMUstate": True, "canSerializeFMUstate": True,
                "canHandleVariableCommunicationStepSize": True}

FACTS = model_description.BuildFacts(
    generation_tool=f"stewart-fmu (pythonfmu {pythonfmu.__version__} + status shim)",
    needs_execution_tool=True,
    log_categories=(("logStatusWarning", "Log messages with fmi2Warning status."),
                    ("logStatusDiscard", "Log messages with fmi2Discard status."),
                    ("logStatusError", "Log messages with fmi2Error status."),
                    ("logStatusFatal", "Log messages with fmi2Fatal status."),
                    ("logAll", "Log all messages.")),
    uses_memory_callbacks=False)


def input_files() -> list[Path]:
    """Every file whose content determines this build besides the build tooling."""
    files = [SLAVE_SCRIPT, *SLAVE_MODULES, shim.SOURCE]
    # stewart_core is packed whole, its compiled kernel extension (.so) and kernel sources included:
    # the slave runs stewart_core's default C backend, so they determine the FMU's behaviour too
    files += sorted(p for p in CORE_PACKAGE.rglob("*") if p.is_file() and "__pycache__" not in p.parts
                    and p.suffix in (".py", ".toml", ".c", ".h", ".so"))
    return files


def digest_extra() -> bytes:
    return f"pythonfmu {pythonfmu.__version__}\n".encode()


def _pythonfmu_build(tmp: Path) -> Path:
    """Run pythonfmu's builder; returns the raw FMU it wrote into ``tmp``."""
    from pythonfmu.builder import FmuBuilder

    saved = list(sys.path)   # pythonfmu imports the script by module name from its folder
    try:
        return Path(FmuBuilder.build_FMU(SLAVE_SCRIPT, dest=tmp,
                                         project_files=[*SLAVE_MODULES, CORE_PACKAGE], **CAPABILITIES))
    finally:
        sys.path[:] = saved


def build_entries(tmp: Path, guid: str, generation_time: str, use_shim: bool = True) -> dict[str, bytes]:
    """The archive entries of the pythonfmu build, without documentation/."""
    raw = _pythonfmu_build(tmp)
    with zipfile.ZipFile(raw) as zf:
        entries = {i.filename: zf.read(i) for i in zf.infolist() if not i.is_dir()
                   and "__pycache__" not in i.filename}
    model_description.check_pythonfmu_variables(entries["modelDescription.xml"])
    entries = {n: b for n, b in entries.items() if not n.startswith("binaries/win64/")}
    entries["modelDescription.xml"] = model_description.generate(guid, generation_time, FACTS)
    if use_shim:
        entries.update(shim.binary_entries(entries, tmp))
    return entries
