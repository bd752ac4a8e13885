"""Compile the status shim (``fmu/shim/status_shim.c``) and place it as the FMU's binary.

The shim becomes ``binaries/linux64/<modelIdentifier>.so``; pythonfmu's own library moves to
``binaries/linux64/<modelIdentifier>_pythonfmu.so`` where the shim loads it.  See the C file for why
(pythonfmu 0.7 cannot return fmi2Error or fmi2Discard from most calls).  Needs a C compiler (``cc``,
or ``$CC``) at build time only; the FMI headers are the standard's, in ``fmu/native/fmi2``.
"""

from __future__ import annotations

import shlex
import subprocess
from pathlib import Path

from .native_build import host_cc
from .stewart_platform_interface import MODEL_IDENTIFIER

SOURCE = Path(__file__).resolve().parent / "shim" / "status_shim.c"
FMI_HEADERS = Path(__file__).resolve().parent / "native" / "fmi2"  # the standard FMI 2.0 headers
PLATFORM = "linux64"


def compiler() -> list[str]:
    """The C compiler command (``$CC`` or the first of cc/gcc/clang on PATH)."""
    cc = host_cc()
    if cc is not None:
        return cc
    raise RuntimeError("the FMU's status shim needs a C compiler (cc, gcc or clang, or set $CC); "
                       "or build with --no-shim")


def compile_shim(dest: Path) -> Path:
    """Compile the shim to the shared library ``dest``; returns ``dest``."""
    cmd = [*compiler(), "-shared", "-fPIC", "-O2", "-std=c99", "-Wall", "-Wextra", "-Werror",
           "-fvisibility=hidden", f"-I{FMI_HEADERS}", "-o", str(dest), str(SOURCE), "-ldl"]
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    if result.returncode != 0:
        raise RuntimeError(f"compiling the status shim failed:\n{shlex.join(cmd)}\n{result.stderr}")
    return dest


def binary_entries(entries: dict[str, bytes], work_dir: Path) -> dict[str, bytes]:
    """The zip entries that install the shim over pythonfmu's ``entries`` (linux64 only)."""
    lib = f"binaries/{PLATFORM}/{MODEL_IDENTIFIER}.so"
    if lib not in entries:
        raise RuntimeError(f"pythonfmu's FMU has no {lib}")
    shim = compile_shim(work_dir / f"{MODEL_IDENTIFIER}.so")
    return {f"binaries/{PLATFORM}/{MODEL_IDENTIFIER}_pythonfmu.so": entries[lib], lib: shim.read_bytes()}
