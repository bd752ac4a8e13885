"""Stage and compile a native FMU's sources (``fmu/native`` + the stewart_core kernel) for each platform,
for FMI 2.0 or FMI 3.0 (the row of :mod:`fmu.fmi_versions` every function takes: the framework, FMI
headers and platform folders of that version; the default ``FMI2``).

Toolchains, chosen once per build:

* a ``host`` build (the default, what `stewart run` builds): this machine's platform only, on Linux
  with the host's ``cc`` (``$CC`` if set) -- seconds, where zig's first build takes minutes;
* an ``all`` build (``--all-platforms``, the distributable FMU, CI) with zig (the ``[cross]`` extra):
  FMI 2.0's linux64 ``-target x86_64-linux-gnu.2.17`` (loads on glibc >= 2.17), win64
  (``x86_64-windows-gnu``), darwin64 (``x86_64-macos.11.0`` and ``aarch64-macos.11.0`` joined into
  one universal dylib by :mod:`fmu.macho_fat`); FMI 3.0's x86_64/aarch64-linux, x86_64-windows,
  x86_64/aarch64-darwin, one image each.  Every Mach-O image is rid of the two header symbols zig
  exports by :mod:`fmu.macho_exports`.

Either way the FMU carries its ``sources/``, from which any importer can compile it.

Every binary is built from the staged ``sources/`` folder that goes into the FMU, so what ships
compiles.  Flags: C99, -O2, warnings as errors, symbols hidden except the fmi2* / fmi3* functions
(the FMI headers mark them exported), stripped; no timestamps or paths end up in the output, so the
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
from .fmi_versions import FMI2, FmiVersion

FMU_DIR = Path(__file__).resolve().parent
REPO = FMU_DIR.parent
NATIVE_DIR = FMU_DIR / "native"
KERNEL_DIR = REPO / "stewart_core" / "kernel"

#: The FMU's sources (sources/ in the FMU, staged flat: sources/fmi2Functions.h, ...; <SourceFiles>
#: and buildDescription.xml list the .c files), for every model and both FMI versions:
#: SHARED_SOURCES + the version's framework (FmiVersion.framework) + the model file [+ the kernel's
#: KERNEL_SOURCES], compiled in that order (:func:`_c_files`); COMMON_HEADERS + the version's headers.
SHARED_SOURCES = ("fw_common.c",)          # fmu/native/: the code both FMI frameworks share
COMMON_HEADERS = ("fmu_model.h", "fw_common.h", "sp_variables.h")
#: The inverse FMU's and the benchmark's do-nothing FMU's model files (the closed loop's: fmu.models)
MODEL_SOURCES = {"stewart": "stewart_model.c", "nothing": "nothing_model.c"}
KERNEL_SOURCES = ("stewart_kernel.c", "sk_params.c", "sk_jacobian.c", "sk_forward.c")
KERNEL_HEADERS = ("stewart_kernel.h", "sk_param_layout.h", "sk_result_layout.h", "sk_internal.h")
# -ffp-contract=off: no fused multiply-add, so every platform's binary rounds like stewart_core's
# extension (same flag in setup.py) and results are bitwise reproducible
CFLAGS = ("-std=c99", "-O2", "-ffp-contract=off", "-Wall", "-Wextra", "-Werror", "-fvisibility=hidden")

#: zig's Mach-O linker exports these linker-defined symbols from every dylib (Apple's ld64 keeps
#: them private) and no option stops it; the Mach-O images are edited after the link so they
#: export the fmi2* / fmi3* functions only
ZIG_DYLIB_HEADER_SYMBOLS = ("__mh_dylib_header", "___dso_handle")


@dataclass(frozen=True)
class Toolchain:
    """How one platform's binary is compiled: the command prefix and a text identifying the
    compiler (its version), which is part of the GUID.  The platform's kind is its library's
    suffix: .so Linux, .dylib macOS, .dll Windows."""

    platform: str
    command: tuple[str, ...]
    identity: str
    suffix: str
    #: ``-target`` of each image; several = one Mach-O universal binary; () = the compiler's own
    targets: tuple[str, ...] = ()
    label: str = FMI2.compile_label      # what failed to compile, in the error

    def compile(self, sources: Path, names: list[str], dest: Path) -> None:
        if len(self.targets) <= 1:
            self._compile_image(sources, names, dest, self.targets)
            return
        images = []
        for target in self.targets:   # same file name in its own folder: the signature names the file
            image = dest.parent / target / dest.name
            image.parent.mkdir(parents=True, exist_ok=True)
            self._compile_image(sources, names, image, (target,))
            images.append(image.read_bytes())
        dest.write_bytes(macho_fat.universal_binary(images))

    def _compile_image(self, sources: Path, names: list[str], dest: Path, target: tuple[str, ...]) -> None:
        target_args = ["-target", *target] if target else []
        cmd = [*self.command, *target_args, "-shared", *CFLAGS, "-s", "-I.", "-o", str(dest), *names, "-lm"]
        if self.suffix == ".so":
            cmd[-1:-1] = ["-fPIC", "-Wl,--no-undefined"]
        elif self.suffix == ".dylib":   # else the (temporary) output path becomes the install name
            cmd[-1:-1] = [f"-Wl,-install_name,@rpath/{dest.name}"]
        # relative paths from inside sources/: nothing of the build machine's layout gets in
        result = subprocess.run(cmd, cwd=sources, capture_output=True, text=True, timeout=600)
        if result.returncode != 0:
            raise RuntimeError(f"compiling the {self.label} for {self.platform} failed:\n{shlex.join(cmd)}\n"
                               f"{result.stdout}{result.stderr}")
        if self.suffix == ".dylib":
            dest.write_bytes(macho_exports.unexport(dest.read_bytes(), ZIG_DYLIB_HEADER_SYMBOLS))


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


def host_cc() -> list[str] | None:
    """The host's C compiler command: ``$CC``, else the first of cc, gcc, clang on PATH; None without one."""
    if os.environ.get("CC"):
        return shlex.split(os.environ["CC"])
    for name in ("cc", "gcc", "clang"):
        if shutil.which(name):
            return [name]
    return None


#: which binaries a build makes: ``host`` this machine's platform only (seconds, what `stewart run`
#: needs), ``all`` every platform of the version's zig_targets (the distributable FMU, cross-compiled with zig)
PLATFORM_SETS = ("host", "all")


def host_platform(fmi: FmiVersion = FMI2) -> str:
    """The platform folder of this machine in an ``fmi`` FMU (FMI 2.0 names the x86_64/arm64 desktop
    systems; the FMI 3.0 host build is x86_64-linux)."""
    if sys.platform not in fmi.host_platforms:
        raise RuntimeError(f"no {fmi.name} platform for {sys.platform}: build with --all-platforms")
    return fmi.host_platforms[sys.platform]


def platforms_of(platforms: str, fmi: FmiVersion = FMI2) -> tuple[str, ...]:
    """The platform folders a build of ``platforms`` (one of :data:`PLATFORM_SETS`) holds."""
    if platforms not in PLATFORM_SETS:
        raise ValueError(f"unknown platform set {platforms!r}: use one of {', '.join(PLATFORM_SETS)}")
    return tuple(fmi.zig_targets) if platforms == "all" else (host_platform(fmi),)


def _zig_toolchain(plat: str, fmi: FmiVersion) -> Toolchain:
    targets, suffix = fmi.zig_targets[plat]
    version = "zig " + _version([sys.executable, "-m", "ziglang", "version"])
    return Toolchain(plat, (sys.executable, "-m", "ziglang", "cc"), f"{version} -target {' + '.join(targets)}",
                     suffix, targets, fmi.compile_label)


@functools.lru_cache(maxsize=8)
def toolchains(platforms: str = "host", fmi: FmiVersion = FMI2) -> tuple[Toolchain, ...]:
    """The toolchains of a build of ``platforms``: ``all`` = zig for every platform (RuntimeError
    without the ``ziglang`` package); ``host`` on Linux = the host's cc (``$CC``; zig's only
    without one), elsewhere zig for the host's platform."""
    held = platforms_of(platforms, fmi)
    if platforms == "host" and sys.platform == "linux":
        cc = host_cc()
        if cc is not None or not zig_available():    # the host's cc: seconds, where zig's first build takes minutes
            if cc is None:
                raise RuntimeError("the native FMU needs a C compiler: install cc/gcc/clang (or set $CC), or "
                                   "`pip install ziglang`")
            return (Toolchain(held[0], tuple(cc), _version([*cc, "--version"]), fmi.zig_targets[held[0]][1],
                              label=fmi.compile_label),)
    if not zig_available():
        raise RuntimeError(f"{fmi.cross_compiled} are cross-compiled with zig: "
                           "pip install -e '.[cross]' (the ziglang package)")
    return tuple(_zig_toolchain(plat, fmi) for plat in held)


def toolchain_executables(platforms: str = "host", fmi: FmiVersion = FMI2) -> list[Path]:
    """The executables behind :func:`toolchains` (what their versions come from): the host's
    compiler as found on PATH, or the Python that runs zig and the ``ziglang`` package's zig."""
    found: list[Path] = []
    for tc in toolchains(platforms, fmi):
        for word in tc.command:      # every word that is a program ($CC="ccache gcc": both)
            exe = shutil.which(word) if not word.startswith("-") else None
            if exe is not None:
                found.append(Path(exe))
        if tc.command[1:3] == ("-m", "ziglang"):
            spec = importlib.util.find_spec("ziglang")
            for folder in (spec.submodule_search_locations or []) if spec is not None else []:
                zig = Path(folder) / ("zig.exe" if sys.platform == "win32" else "zig")
                if zig.is_file():
                    found.append(zig)
    return found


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


def _generated_headers(model: str, fmi: FmiVersion) -> dict[str, str]:
    """The model's generated headers in an ``fmi`` FMU: sp_variables.h (and FMI 3.0's sp_arrays.h)."""
    spec = _closed_loop_model(model)
    iface, source = (None, "fmu/stewart_platform_interface.py") if spec is None else \
        (spec.interface(), f"fmu/{spec.interface_module}.py")
    return {"sp_variables.h": _variables_header(model), **fmi.generated_headers(iface, source)}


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


def _c_files(model: str, fmi: FmiVersion) -> list[Path]:
    """The C files compiled into the FMU of ``model``, in compile order: the one list of them."""
    files = [NATIVE_DIR / n for n in (*SHARED_SOURCES, fmi.framework)] + [_model_file(model)]
    return files + ([KERNEL_DIR / n for n in KERNEL_SOURCES] if _uses_kernel(model) else [])


def c_sources(model: str = "stewart", fmi: FmiVersion = FMI2) -> list[str]:
    """The .c files of the FMU of ``model`` (flat names under sources/), in compile order."""
    return [path.name for path in _c_files(model, fmi)]


def _source_paths(model: str, fmi: FmiVersion, generated: dict[str, str]) -> list[Path]:
    """Every file of sources/ that is a copy (all but the ``generated`` headers), under fmu/native or the kernel."""
    files = [NATIVE_DIR / n for n in (*COMMON_HEADERS, *fmi.headers) if n not in generated]
    files += [KERNEL_DIR / n for n in KERNEL_HEADERS] if _kernel_headers(model) else []
    return files + _c_files(model, fmi)


def source_files(model: str = "stewart", fmi: FmiVersion = FMI2) -> list[Path]:
    """The files :func:`input_digest` reads (the staged copies: the generated headers are made from
    the interface tables, files of the build tooling)."""
    return _source_paths(model, fmi, _generated_headers(model, fmi))


def stage_sources(dest: Path, guid: str, model: str = "stewart", fmi: FmiVersion = FMI2) -> list[str]:
    """Write the FMU's sources/ into ``dest``, flat (an importer compiles it with only ``-I sources``),
    including the generated headers (the model's own ``sp_variables.h``: the inverse FMU's, or a
    closed-loop model's, :mod:`fmu.models`; FMI 3.0's ``sp_arrays.h``), ``fmu_guid.h`` (the token)
    and the version's further files (FMI 3.0's ``buildDescription.xml``); returns the .c file names."""
    dest.mkdir(parents=True, exist_ok=True)
    generated = _generated_headers(model, fmi)
    for name, text in generated.items():
        (dest / name).write_text(text)
    for path in _source_paths(model, fmi, generated):
        shutil.copyfile(path, dest / path.name)
    c_files = c_sources(model, fmi)
    (dest / "fmu_guid.h").write_text(
        f"/* generated by fmu/native_build.py: the {fmi.token_name} of this build (hash of its inputs) */\n"
        f'#define FMU_GUID "{guid}"\n')
    for name, data in fmi.extra_sources(tuple(c_files), model_identifier(model)).items():
        (dest / name).write_bytes(data)
    return c_files


def input_digest(model: str = "stewart", platforms: str = "host", fmi: FmiVersion = FMI2) -> str:
    """SHA-256 over what determines the binaries: the staged sources (without the token header),
    the compiler flags and the toolchains' identities (one per platform of ``platforms``)."""
    h = hashlib.sha256()
    h.update(f"{fmi.digest_tag}model {model}\nflags {' '.join(CFLAGS)}\n".encode())
    for tc in toolchains(platforms, fmi):
        h.update(f"toolchain {tc.platform}: {tc.identity}\n".encode())
    generated = _generated_headers(model, fmi)
    for path in _source_paths(model, fmi, generated):
        h.update(path.relative_to(REPO).as_posix().encode() + b"\0" + path.read_bytes() + b"\0")
    for name, text in sorted(generated.items()):
        h.update(name.encode() + b"\0" + text.encode())
    return h.hexdigest()


def compile_binaries(sources: Path, c_files: list[str], work: Path, platforms: str = "host",
                     model: str = "stewart", fmi: FmiVersion = FMI2) -> dict[str, bytes]:
    """Compile the staged sources for each platform of ``platforms``; returns {zip entry name: bytes}."""
    MODEL_IDENTIFIER = model_identifier(model)
    out: dict[str, bytes] = {}
    work.mkdir(parents=True, exist_ok=True)
    for tc in toolchains(platforms, fmi):
        dest = work / tc.platform / f"{MODEL_IDENTIFIER}{tc.suffix}"
        dest.parent.mkdir(parents=True, exist_ok=True)
        tc.compile(sources, c_files, dest)
        out[f"binaries/{tc.platform}/{MODEL_IDENTIFIER}{tc.suffix}"] = dest.read_bytes()
    return out
