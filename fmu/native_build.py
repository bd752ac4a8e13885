"""Compile the native FMU's binaries (``fmu/native`` + the stewart_core kernel) for each platform.

Toolchains, chosen once per build:

* a ``host`` build (the default, what `stewart run` builds): this machine's platform only, on Linux
  with the host's ``cc`` (``$CC`` if set) -- seconds, where zig's first build takes minutes;
* an ``all`` build (``--all-platforms``, the distributable FMU, CI) with zig (the ``[cross]`` extra):
  linux64 ``-target x86_64-linux-gnu.2.17`` (loads on glibc >= 2.17), win64 (``x86_64-windows-gnu``),
  darwin64 (``x86_64-macos.11.0`` and ``aarch64-macos.11.0``, each image rid of the two header
  symbols zig exports by :mod:`fmu.macho_exports`, then joined into one universal dylib by
  :mod:`fmu.macho_fat`).

Either way the FMU carries its ``sources/``, from which any importer can compile it.

Every binary is built from the staged ``sources/`` folder that goes into the FMU, so what ships
compiles.  Flags: C99, -O2, warnings as errors, symbols hidden except the fmi2* functions (the
FMI headers mark them exported), stripped; no timestamps or paths end up in the output, so the
same sources and toolchain give the same bytes.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.util
import os
import shlex
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

from . import macho_exports, macho_fat
from .c_header import c_header

FMU_DIR = Path(__file__).resolve().parent
REPO = FMU_DIR.parent
NATIVE_DIR = FMU_DIR / "native"
KERNEL_DIR = REPO / "stewart_core" / "kernel"

#: The FMU's C sources (sources/ in the FMU; <SourceFiles> lists the .c files).  The framework
#: and model files, and the kernel.  nothing_model.c replaces stewart_model.c in the benchmark's
#: do-nothing FMU.
MODEL_SOURCES = {"stewart": "stewart_model.c", "nothing": "nothing_model.c"}
FRAMEWORK_SOURCES = ("fw_common.c", "fmu_framework.c")  # fw_common.c: shared with the FMI 3.0 framework
KERNEL_SOURCES = ("stewart_kernel.c", "sk_params.c", "sk_jacobian.c", "sk_forward.c")
HEADERS = ("fmu_model.h", "fw_common.h", "sp_variables.h", "fmi2/fmi2Functions.h", "fmi2/fmi2FunctionTypes.h",
           "fmi2/fmi2TypesPlatform.h")  # staged flat: sources/fmi2Functions.h, ...
KERNEL_HEADERS = ("stewart_kernel.h", "sk_param_layout.h", "sk_result_layout.h", "sk_internal.h")
# -ffp-contract=off: no fused multiply-add, so every platform's binary rounds like stewart_core's
# extension (same flag in setup.py) and results are bitwise reproducible
CFLAGS = ("-std=c99", "-O2", "-ffp-contract=off", "-Wall", "-Wextra", "-Werror", "-fvisibility=hidden")

#: FMI platform folder -> (zig target of each image, library suffix).  darwin64 is one universal
#: dylib: FMI 2.0 has one folder for both Mac CPUs, and a host on Apple silicon loads it into an
#: arm64 process.  macOS 11.0 is the first release on arm64; zig's linker signs the arm64 image
#: ad hoc (LC_CODE_SIGNATURE, also with -s), without which Apple silicon refuses to map its code.
ZIG_TARGETS = {"linux64": (("x86_64-linux-gnu.2.17",), ".so"), "win64": (("x86_64-windows-gnu",), ".dll"),
               "darwin64": (("x86_64-macos.11.0", "aarch64-macos.11.0"), ".dylib")}
#: zig's Mach-O linker exports these linker-defined symbols from every dylib (Apple's ld64 keeps
#: them private) and no option stops it; the darwin64 images are edited after the link so they
#: export the fmi2* functions only
ZIG_DYLIB_HEADER_SYMBOLS = ("__mh_dylib_header", "___dso_handle")


@dataclass(frozen=True)
class Toolchain:
    """How one platform's binary is compiled: the command prefix and a text identifying the
    compiler (its version), which is part of the GUID."""

    platform: str
    command: tuple[str, ...]
    identity: str
    suffix: str
    #: ``-target`` of each image; several = one Mach-O universal binary; () = the compiler's own
    targets: tuple[str, ...] = ()

    def compile(self, sources: Path, names: list[str], dest: Path) -> None:
        if len(self.targets) <= 1:
            self._compile_image(sources, names, dest, self.targets)
            return
        images = []
        for target in self.targets:   # same file name in its own folder: the signature names the file
            image = dest.parent / target / dest.name
            image.parent.mkdir(parents=True, exist_ok=True)
            self._compile_image(sources, names, image, (target,))
            images.append(macho_exports.unexport(image.read_bytes(), ZIG_DYLIB_HEADER_SYMBOLS))
        dest.write_bytes(macho_fat.universal_binary(images))

    def _compile_image(self, sources: Path, names: list[str], dest: Path, target: tuple[str, ...]) -> None:
        target_args = ["-target", *target] if target else []
        cmd = [*self.command, *target_args, "-shared", *CFLAGS, "-s", "-I.", "-o", str(dest), *names, "-lm"]
        if self.platform == "linux64":
            cmd[-1:-1] = ["-fPIC", "-Wl,--no-undefined"]
        elif self.platform == "darwin64":   # else the (temporary) output path becomes the install name
            cmd[-1:-1] = [f"-Wl,-install_name,@rpath/{dest.name}"]
        # relative paths from inside sources/: nothing of the build machine's layout gets in
        result = subprocess.run(cmd, cwd=sources, capture_output=True, text=True, timeout=600)
        if result.returncode != 0:
            raise RuntimeError(f"compiling the native FMU for {self.platform} failed:\n{shlex.join(cmd)}\n"
                               f"{result.stdout}{result.stderr}")


def zig_available() -> bool:
    """Whether the ``ziglang`` package (the ``[cross]`` extra) is importable."""
    try:
        return importlib.util.find_spec("ziglang") is not None
    except (ImportError, ValueError):
        return False


def _version(cmd: list[str]) -> str:
    try:
        out = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
    except (OSError, subprocess.SubprocessError) as exc:
        raise RuntimeError(f"cannot run {shlex.join(cmd)}: {exc}") from exc
    return (out.stdout or out.stderr).strip().splitlines()[0] if (out.stdout or out.stderr).strip() else "?"


def _host_cc() -> list[str]:
    if os.environ.get("CC"):
        return shlex.split(os.environ["CC"])
    for name in ("cc", "gcc", "clang"):
        if shutil.which(name):
            return [name]
    raise RuntimeError("the native FMU needs a C compiler: install cc/gcc/clang (or set $CC), or "
                       "`pip install ziglang`")


#: which binaries a build makes: ``host`` this machine's platform only (seconds, what `stewart run`
#: needs), ``all`` every platform of :data:`ZIG_TARGETS` (the distributable FMU, cross-compiled with zig)
PLATFORM_SETS = ("host", "all")
_FMI_PLATFORM_OF = {"linux": "linux64", "darwin": "darwin64", "win32": "win64"}


def host_platform() -> str:
    """The FMI platform folder of this machine (the x86_64/arm64 desktop systems FMI 2.0 names)."""
    if sys.platform not in _FMI_PLATFORM_OF:
        raise RuntimeError(f"no FMI 2.0 platform for {sys.platform}: build with --all-platforms")
    return _FMI_PLATFORM_OF[sys.platform]


def platforms_of(platforms: str) -> tuple[str, ...]:
    """The platform folders a build of ``platforms`` (one of :data:`PLATFORM_SETS`) holds."""
    if platforms not in PLATFORM_SETS:
        raise ValueError(f"unknown platform set {platforms!r}: use one of {', '.join(PLATFORM_SETS)}")
    return tuple(ZIG_TARGETS) if platforms == "all" else (host_platform(),)


def _zig_toolchain(plat: str) -> Toolchain:
    targets, suffix = ZIG_TARGETS[plat]
    version = "zig " + _version([sys.executable, "-m", "ziglang", "version"])
    return Toolchain(plat, (sys.executable, "-m", "ziglang", "cc"), f"{version} -target {' + '.join(targets)}",
                     suffix, targets)


@functools.lru_cache(maxsize=4)
def toolchains(platforms: str = "host") -> tuple[Toolchain, ...]:
    """The toolchains of a build of ``platforms``: ``all`` = zig for every platform (RuntimeError
    without the ``ziglang`` package); ``host`` on Linux = the host's cc (``$CC``; zig's linux64 only
    without one), elsewhere zig for the host's platform."""
    if platforms_of(platforms) == ("linux64",):
        has_cc = bool(os.environ.get("CC")) or any(shutil.which(n) for n in ("cc", "gcc", "clang"))
        if has_cc or not zig_available():     # the host's compiler: seconds, where zig's first build takes minutes
            cc = _host_cc()
            return (Toolchain("linux64", tuple(cc), _version([*cc, "--version"]), ".so"),)
    if not zig_available():
        raise RuntimeError("the win64 and darwin64 binaries are cross-compiled with zig: "
                           "pip install -e '.[cross]' (the ziglang package)")
    return tuple(_zig_toolchain(plat) for plat in platforms_of(platforms))


def _closed_loop_model(model: str):
    """The :class:`fmu.models.NativeModel` of a closed-loop FMU, None for ``stewart``/``nothing``."""
    if model in MODEL_SOURCES:
        return None
    from .models import native_model

    return native_model(model)


def _variables_header(model: str) -> str:
    """The text of the model's generated ``sp_variables.h``."""
    spec = _closed_loop_model(model)
    if spec is None:
        return c_header()
    from .c_header import model_header

    return model_header(spec.interface(), f"fmu/{spec.interface_module}.py")


def _model_file(model: str) -> Path:
    spec = _closed_loop_model(model)
    return NATIVE_DIR / MODEL_SOURCES[model] if spec is None else spec.source_dir / spec.c_source


def _uses_kernel(model: str) -> bool:
    spec = _closed_loop_model(model)
    return model == "stewart" if spec is None else spec.uses_kernel


def _kernel_headers(model: str) -> bool:
    """Whether sources/ holds the kernel's headers: the inverse FMU and the do-nothing FMU (as they always
    did), and a closed-loop model that links the kernel."""
    return model in MODEL_SOURCES or _uses_kernel(model)


def model_identifier(model: str) -> str:
    """The modelIdentifier (binary and FMU name) of ``model``."""
    from .stewart_platform_interface import MODEL_IDENTIFIER

    spec = _closed_loop_model(model)
    return MODEL_IDENTIFIER if spec is None else spec.model_identifier


def stage_sources(dest: Path, guid: str, model: str = "stewart") -> list[str]:
    """Write the FMU's sources/ into ``dest``, flat (an importer compiles it with only ``-I sources``),
    including the generated ``sp_variables.h`` (the model's own: the inverse FMU's, or a closed-loop
    model's, :mod:`fmu.models`) and ``fmu_guid.h``; returns the .c file names."""
    dest.mkdir(parents=True, exist_ok=True)
    for name in HEADERS:
        text = _variables_header(model) if name == "sp_variables.h" else (NATIVE_DIR / name).read_text()
        (dest / Path(name).name).write_text(text)
    for name in KERNEL_HEADERS if _kernel_headers(model) else ():
        shutil.copyfile(KERNEL_DIR / name, dest / name)
    for name in FRAMEWORK_SOURCES:
        shutil.copyfile(NATIVE_DIR / name, dest / name)
    model_file = _model_file(model)
    shutil.copyfile(model_file, dest / model_file.name)
    c_files = [*FRAMEWORK_SOURCES, model_file.name]
    if _uses_kernel(model):
        for name in KERNEL_SOURCES:
            shutil.copyfile(KERNEL_DIR / name, dest / name)
        c_files += list(KERNEL_SOURCES)
    (dest / "fmu_guid.h").write_text(
        "/* generated by fmu/native_build.py: the GUID of this build (hash of its inputs) */\n"
        f'#define FMU_GUID "{guid}"\n')
    return c_files


def input_digest(model: str = "stewart", platforms: str = "host") -> str:
    """SHA-256 over what determines the binaries: the staged sources (without the GUID header),
    the compiler flags and the toolchains' identities (one per platform of ``platforms``)."""
    h = hashlib.sha256()
    h.update(f"model {model}\nflags {' '.join(CFLAGS)}\n".encode())
    for tc in toolchains(platforms):
        h.update(f"toolchain {tc.platform}: {tc.identity}\n".encode())
    files = [NATIVE_DIR / n for n in (*HEADERS, *FRAMEWORK_SOURCES) if n != "sp_variables.h"] + [_model_file(model)]
    files += [KERNEL_DIR / n for n in KERNEL_HEADERS] if _kernel_headers(model) else []
    if _uses_kernel(model):
        files += [KERNEL_DIR / n for n in KERNEL_SOURCES]
    for path in files:
        h.update(path.relative_to(REPO).as_posix().encode() + b"\0" + path.read_bytes() + b"\0")
    h.update(b"sp_variables.h\0" + _variables_header(model).encode())
    return h.hexdigest()


def compile_binaries(sources: Path, c_files: list[str], work: Path, platforms: str = "host",
                     model: str = "stewart") -> dict[str, bytes]:
    """Compile the staged sources for each platform of ``platforms``; returns {zip entry name: bytes}."""
    MODEL_IDENTIFIER = model_identifier(model)
    out: dict[str, bytes] = {}
    work.mkdir(parents=True, exist_ok=True)
    for tc in toolchains(platforms):
        dest = work / tc.platform / f"{MODEL_IDENTIFIER}{tc.suffix}"
        dest.parent.mkdir(parents=True, exist_ok=True)
        tc.compile(sources, c_files, dest)
        out[f"binaries/{tc.platform}/{MODEL_IDENTIFIER}{tc.suffix}"] = dest.read_bytes()
    return out
