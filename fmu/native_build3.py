"""Compile the FMI 3.0 FMU's binaries: the FMI 3.0 framework over the same model and kernel.

The sources are the FMI 2.0 build's (:mod:`fmu.native_build`) with ``fmu_framework3.c`` in place
of ``fmu_framework.c``, the FMI 3.0 headers (``fmu/native/fmi3/``, the standard's, 2-clause BSD)
and the generated array table ``sp_arrays.h`` (:mod:`fmu.fmi3_interface`); the compiler flags are
the same, so every output is the same double as the FMI 2.0 build's.  Binaries go into FMI 3.0's
platform tuples, one image each (FMI 3.0 names the Apple-silicon binary, so no universal dylib):

* ``host`` (the default): x86_64-linux with the host's ``cc`` (zig without one);
* ``all``: x86_64-linux and aarch64-linux (glibc >= 2.17), x86_64-windows, x86_64-darwin and
  aarch64-darwin (macOS >= 11.0, zig's two header symbols made local by :mod:`fmu.macho_exports`;
  zig's linker signs the arm64 image ad hoc) with zig.

``sources/`` carries a ``buildDescription.xml`` (FMI 3.0 source code FMU).
"""

from __future__ import annotations

import functools
import hashlib
import os
import shlex
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

from . import macho_exports, native_build
from .c_header import c_header
from .fmi3_interface import c_header3
from .model_description3 import build_description

NATIVE_DIR = native_build.NATIVE_DIR
KERNEL_DIR = native_build.KERNEL_DIR
REPO = native_build.REPO
FRAMEWORK_SOURCES3 = ("fw_common.c", "fmu_framework3.c")
HEADERS3 = ("fmu_model.h", "fw_common.h", "sp_variables.h", "sp_arrays.h", "fmi3/fmi3Functions.h",
            "fmi3/fmi3FunctionTypes.h", "fmi3/fmi3PlatformTypes.h")
_GENERATED = {"sp_variables.h": c_header, "sp_arrays.h": c_header3}

#: FMI 3.0 platform tuple -> (zig target, library suffix).
ZIG_TARGETS3 = {
    "x86_64-linux": ("x86_64-linux-gnu.2.17", ".so"),
    "aarch64-linux": ("aarch64-linux-gnu.2.17", ".so"),
    "x86_64-windows": ("x86_64-windows-gnu", ".dll"),
    "x86_64-darwin": ("x86_64-macos.11.0", ".dylib"),
    "aarch64-darwin": ("aarch64-macos.11.0", ".dylib"),
}
PLATFORM_SETS = ("host", "all")


@dataclass(frozen=True)
class Toolchain3:
    """One platform tuple's compiler: command prefix, zig target (None: the host's cc), identity."""

    platform: str
    command: tuple[str, ...]
    target: str | None
    identity: str
    suffix: str

    def compile(self, sources: Path, names: list[str], dest: Path) -> None:
        target_args = ["-target", self.target] if self.target else []
        cmd = [*self.command, *target_args, "-shared", *native_build.CFLAGS, "-s", "-I.", "-o", str(dest), *names,
               "-lm"]
        if self.platform.endswith("-linux"):
            cmd[-1:-1] = ["-fPIC", "-Wl,--no-undefined"]
        elif self.platform.endswith("-darwin"):
            cmd[-1:-1] = [f"-Wl,-install_name,@rpath/{dest.name}"]
        result = subprocess.run(cmd, cwd=sources, capture_output=True, text=True, timeout=600)
        if result.returncode != 0:
            raise RuntimeError(f"compiling the FMI 3.0 FMU for {self.platform} failed:\n{shlex.join(cmd)}\n"
                               f"{result.stdout}{result.stderr}")
        if self.platform.endswith("-darwin"):
            dest.write_bytes(macho_exports.unexport(dest.read_bytes(), native_build.ZIG_DYLIB_HEADER_SYMBOLS))


def _zig(platform: str) -> Toolchain3:
    target, suffix = ZIG_TARGETS3[platform]
    version = "zig " + native_build._version([sys.executable, "-m", "ziglang", "version"])
    return Toolchain3(platform, (sys.executable, "-m", "ziglang", "cc"), target, f"{version} -target {target}",
                      suffix)


@functools.lru_cache(maxsize=4)
def toolchains3(platforms: str = "host") -> tuple[Toolchain3, ...]:
    """``all``: zig for every platform tuple (RuntimeError without the ``ziglang`` package);
    ``host``: x86_64-linux with the host's cc, or zig's when there is none."""
    if platforms not in PLATFORM_SETS:
        raise ValueError(f"unknown platform set {platforms!r}: use one of {', '.join(PLATFORM_SETS)}")
    if platforms == "host":
        if sys.platform != "linux":
            raise RuntimeError("the FMI 3.0 host build is for Linux; elsewhere build with --all-platforms")
        has_cc = bool(os.environ.get("CC")) or any(shutil.which(n) for n in ("cc", "gcc", "clang"))
        if has_cc or not native_build.zig_available():
            cc = native_build._host_cc()
            return (Toolchain3("x86_64-linux", tuple(cc), None, native_build._version([*cc, "--version"]), ".so"),)
        return (_zig("x86_64-linux"),)
    if not native_build.zig_available():
        raise RuntimeError("the FMI 3.0 binaries for other platforms are cross-compiled with zig: "
                           "pip install -e '.[cross]' (the ziglang package)")
    return tuple(_zig(p) for p in ZIG_TARGETS3)


def _generated(model: str) -> dict[str, str]:
    """The generated headers of ``model``: the inverse FMU's, or a closed-loop model's (fmu.models)."""
    spec = native_build._closed_loop_model(model)
    if spec is None:
        return {name: gen() for name, gen in _GENERATED.items()}
    source = f"fmu/{spec.interface_module}.py"
    return {"sp_variables.h": native_build._variables_header(model),
            "sp_arrays.h": c_header3(spec.interface(), source)}


def stage_sources3(dest: Path, guid: str, model: str = "stewart") -> list[str]:
    """Write the FMI 3.0 FMU's sources/ into ``dest`` (flat, with the generated headers, the GUID
    header and buildDescription.xml); returns the .c file names."""
    dest.mkdir(parents=True, exist_ok=True)
    generated = _generated(model)
    for name in HEADERS3:
        text = generated[name] if name in generated else (NATIVE_DIR / name).read_text()
        (dest / Path(name).name).write_text(text)
    for name in native_build.KERNEL_HEADERS if native_build._kernel_headers(model) else ():
        shutil.copyfile(KERNEL_DIR / name, dest / name)
    for name in FRAMEWORK_SOURCES3:
        shutil.copyfile(NATIVE_DIR / name, dest / name)
    model_file = native_build._model_file(model)
    shutil.copyfile(model_file, dest / model_file.name)
    c_files = [*FRAMEWORK_SOURCES3, model_file.name]
    if native_build._uses_kernel(model):
        for name in native_build.KERNEL_SOURCES:
            shutil.copyfile(KERNEL_DIR / name, dest / name)
        c_files += list(native_build.KERNEL_SOURCES)
    (dest / "fmu_guid.h").write_text(
        "/* generated by fmu/native_build3.py: the instantiationToken of this build (hash of its inputs) */\n"
        f'#define FMU_GUID "{guid}"\n')
    (dest / "buildDescription.xml").write_bytes(build_description(tuple(c_files), native_build.model_identifier(model)))
    return c_files


def input_digest3(model: str = "stewart", platforms: str = "host") -> str:
    """SHA-256 over what determines the FMI 3.0 binaries: sources, flags, toolchain identities."""
    h = hashlib.sha256(f"fmi3 model {model}\nflags {' '.join(native_build.CFLAGS)}\n".encode())
    for tc in toolchains3(platforms):
        h.update(f"toolchain {tc.platform}: {tc.identity}\n".encode())
    files = [NATIVE_DIR / n for n in (*HEADERS3, *FRAMEWORK_SOURCES3) if n not in _GENERATED]
    files += [native_build._model_file(model)]
    files += [KERNEL_DIR / n for n in native_build.KERNEL_HEADERS] if native_build._kernel_headers(model) else []
    if native_build._uses_kernel(model):
        files += [KERNEL_DIR / n for n in native_build.KERNEL_SOURCES]
    for path in files:
        h.update(path.relative_to(REPO).as_posix().encode() + b"\0" + path.read_bytes() + b"\0")
    for name, text in sorted(_generated(model).items()):
        h.update(name.encode() + b"\0" + text.encode())
    return h.hexdigest()


def compile_binaries3(sources: Path, c_files: list[str], work: Path, platforms: str = "host",
                      model: str = "stewart") -> dict[str, bytes]:
    """Compile the staged sources for each platform tuple; returns {zip entry name: bytes}."""
    MODEL_IDENTIFIER = native_build.model_identifier(model)
    out: dict[str, bytes] = {}
    for tc in toolchains3(platforms):
        dest = work / tc.platform / f"{MODEL_IDENTIFIER}{tc.suffix}"
        dest.parent.mkdir(parents=True, exist_ok=True)
        tc.compile(sources, c_files, dest)
        out[f"binaries/{tc.platform}/{MODEL_IDENTIFIER}{tc.suffix}"] = dest.read_bytes()
    return out
