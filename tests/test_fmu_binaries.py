"""The native FMU's three binaries, read back with LIEF (an ELF, PE and Mach-O reader independent of
the toolchain that wrote them): each exports exactly the FMI 2.0 Co-Simulation functions, as the
standard's own fmi2Functions.h declares them, and needs only the platform's C runtime; linux64 loads
on glibc 2.17; darwin64 is one universal dylib for Intel and Apple silicon, minimum macOS 11.0,
whose arm64 image carries a valid ad-hoc code signature (Apple silicon maps no unsigned code)."""

from __future__ import annotations

import hashlib
import re
import struct
from pathlib import Path

import lief
import pytest
from test_fmu_support import unzipped

from fmu import macho_fat, native_build

lief.logging.disable()
FMI2_FUNCTIONS_H = Path(__file__).resolve().parents[1] / "fmu" / "native" / "fmi2" / "fmi2Functions.h"


def fmi2_cs_functions() -> set[str]:
    """The functions an FMI 2.0 Co-Simulation FMU exports: the declarations (``FMI2_Export
    fmi2XTYPE fmi2X;``) under the header's "Common Functions" and "Functions for FMI2 for
    Co-Simulation" banners; the Model Exchange ones are not a co-simulation FMU's."""
    sections = re.split(r"/\*{10,}\n([^\n]+)\n", FMI2_FUNCTIONS_H.read_text())
    declared: dict[str, set[str]] = {}
    for title, body in zip(sections[1::2], sections[2::2], strict=True):
        declared.setdefault(title.strip(), set()).update(re.findall(r"FMI2_Export\s+\w+TYPE\s+(\w+)\s*;", body))
    return declared["Common Functions"] | declared["Functions for FMI2 for Co-Simulation"]


FMI2_CS_FUNCTIONS = fmi2_cs_functions()
#: zig's Mach-O linker defines these two header symbols global in every dylib it links (Apple's
#: ld64 makes them private) and offers no option to hide them; a host binds by two-level names
#: (this library + symbol), so they never stand in for another image's.
ZIG_MACHO_HEADER_SYMBOLS = {"__mh_dylib_header", "___dso_handle"}
#: what the win64 DLL may import: Windows' kernel32 and the Universal C Runtime's API sets (on
#: every Windows 10 and later; the UCRT update before that)
WIN64_SYSTEM_DLLS = {"kernel32.dll"} | {f"api-ms-win-crt-{part}-l1-1-0.dll" for part in (
    "conio", "convert", "environment", "filesystem", "heap", "locale", "math", "multibyte", "private",
    "process", "runtime", "stdio", "string", "time", "utility")}
MACOS_MIN_VERSION = [11, 0, 0]     # the first macOS on Apple silicon
LIBSYSTEM = "/usr/lib/libSystem.B.dylib"


def _binary(platform: str) -> Path:
    if not native_build.zig_available():
        pytest.fail("ziglang is a dependency of the project: the FMU's binaries are built with it")
    suffix = {"linux64": ".so", "win64": ".dll", "darwin64": ".dylib"}[platform]
    return Path(unzipped("native")[0]) / "binaries" / platform / f"StewartPlatform{suffix}"


def test_the_fmi2_header_declares_25_common_and_9_co_simulation_functions():
    assert len(FMI2_CS_FUNCTIONS) == 34
    assert {"fmi2GetDirectionalDerivative", "fmi2DoStep", "fmi2GetStringStatus"} <= FMI2_CS_FUNCTIONS
    assert "fmi2EnterEventMode" not in FMI2_CS_FUNCTIONS          # Model Exchange only


# ------------------------------------------------------------------ linux64 (ELF)

def check_linux64(path: Path) -> None:
    elf = lief.ELF.parse(str(path))
    assert elf is not None and elf.header.machine_type == lief.ELF.ARCH.X86_64
    exported = {s.name for s in elf.dynamic_symbols
                if s.shndx != 0 and s.binding in (lief.ELF.Symbol.BINDING.GLOBAL, lief.ELF.Symbol.BINDING.WEAK)
                and s.visibility in (lief.ELF.Symbol.VISIBILITY.DEFAULT, lief.ELF.Symbol.VISIBILITY.PROTECTED)}
    assert exported == FMI2_CS_FUNCTIONS, (exported - FMI2_CS_FUNCTIONS, FMI2_CS_FUNCTIONS - exported)
    needed = set(elf.libraries)
    assert "libc.so.6" in needed and needed <= {"libc.so.6", "libm.so.6"}, needed
    # every versioned symbol it imports exists in glibc 2.17 (zig's x86_64-linux-gnu.2.17 target)
    versions = {aux.name for req in elf.symbols_version_requirement for aux in req.get_auxiliary_symbols()}
    glibc = [tuple(int(x) for x in v.removeprefix("GLIBC_").split(".")) for v in versions if v.startswith("GLIBC_")]
    assert glibc and versions == {v for v in versions if v.startswith("GLIBC_")}, versions
    assert max(glibc) <= (2, 17), sorted(versions)


def test_linux64_exports_the_fmi_functions_needs_libc_and_libm_and_glibc_2_17():
    check_linux64(_binary("linux64"))


# ------------------------------------------------------------------ win64 (PE)

def check_win64(path: Path) -> None:
    pe = lief.PE.parse(str(path))
    assert pe is not None and pe.header.machine == lief.PE.Header.MACHINE_TYPES.AMD64
    assert pe.header.has_characteristic(lief.PE.Header.CHARACTERISTICS.DLL)
    exported = {entry.name for entry in pe.get_export().entries}
    assert exported == FMI2_CS_FUNCTIONS, (exported - FMI2_CS_FUNCTIONS, FMI2_CS_FUNCTIONS - exported)
    imported = {imp.name.lower() for imp in pe.imports}
    assert "kernel32.dll" in imported and imported <= WIN64_SYSTEM_DLLS, imported - WIN64_SYSTEM_DLLS


def test_win64_exports_the_fmi_functions_and_imports_only_kernel32_and_the_ucrt():
    check_win64(_binary("win64"))


# ------------------------------------------------------------------ darwin64 (universal Mach-O)

CSMAGIC_EMBEDDED_SIGNATURE = 0xFADE0CC0      # Apple's <kern/cs_blobs.h>, all fields big-endian
CSMAGIC_CODEDIRECTORY = 0xFADE0C02
CS_ADHOC = 0x2
CS_HASHTYPE_SHA256 = 2


def check_code_signature(image: bytes, signature: bytes, signature_offset: int) -> None:
    """An embedded ad-hoc signature whose CodeDirectory hashes every page of ``image`` up to the
    signature (what the kernel checks as it maps the pages)."""
    magic, _length, count = struct.unpack_from(">III", signature, 0)
    assert magic == CSMAGIC_EMBEDDED_SIGNATURE
    blobs = [struct.unpack_from(">II", signature, 12 + 8 * i)[1] for i in range(count)]
    directories = [off for off in blobs if struct.unpack_from(">I", signature, off)[0] == CSMAGIC_CODEDIRECTORY]
    assert len(directories) == 1
    cd = directories[0]
    fields = struct.unpack_from(">7I", signature, cd + 8)
    _version, flags, hash_offset, _ident_offset, _special_slots, n_code_slots, code_limit = fields
    hash_size, hash_type, _platform, page_log2 = struct.unpack_from(">4B", signature, cd + 36)
    assert flags & CS_ADHOC and hash_type == CS_HASHTYPE_SHA256 and hash_size == 32
    assert code_limit == signature_offset                    # everything before the signature
    page = 1 << page_log2
    assert n_code_slots == -(-code_limit // page)
    for k in range(n_code_slots):
        stored = signature[cd + hash_offset + 32 * k: cd + hash_offset + 32 * (k + 1)]
        assert hashlib.sha256(image[k * page: min((k + 1) * page, code_limit)]).digest() == stored, f"page {k}"


def check_darwin64(path: Path) -> None:
    data = path.read_bytes()
    fat = lief.MachO.parse(str(path))
    assert data[:4] == b"\xca\xfe\xba\xbe", "not a universal (fat) Mach-O"
    slices = {image.header.cpu_type: image for image in fat}
    assert len(slices) == fat.size == 2, [image.header.cpu_type for image in fat]
    assert set(slices) == {lief.MachO.Header.CPU_TYPE.X86_64, lief.MachO.Header.CPU_TYPE.ARM64}
    expected_exports = {"_" + name for name in FMI2_CS_FUNCTIONS} | ZIG_MACHO_HEADER_SYMBOLS
    for cpu, image in slices.items():
        arm64 = cpu == lief.MachO.Header.CPU_TYPE.ARM64
        assert image.fat_offset % (1 << (14 if arm64 else 12)) == 0, (cpu, image.fat_offset)   # the page size
        assert image.header.file_type == lief.MachO.Header.FILE_TYPE.DYLIB
        exported = {e.symbol.name for e in image.dyld_info.exports}
        assert exported == expected_exports, (cpu, exported - expected_exports, expected_exports - exported)
        dylibs = [(c.command, c.name) for c in image.commands if isinstance(c, lief.MachO.DylibCommand)]
        id_dylib = (lief.MachO.LoadCommand.TYPE.ID_DYLIB, "@rpath/StewartPlatform.dylib")
        assert sorted(dylibs, key=str) == sorted([id_dylib, (lief.MachO.LoadCommand.TYPE.LOAD_DYLIB, LIBSYSTEM)],
                                                 key=str), (cpu, dylibs)
        assert image.has_build_version and not image.has_version_min, cpu
        assert image.build_version.platform == lief.MachO.BuildVersion.PLATFORMS.MACOS
        assert list(image.build_version.minos) == MACOS_MIN_VERSION, (cpu, image.build_version.minos)
        if arm64:
            assert image.has_code_signature, "the arm64 image is not signed: Apple silicon would not load it"
            sig = image.code_signature
            slice_bytes = data[image.fat_offset:]
            check_code_signature(slice_bytes, bytes(sig.content), sig.data_offset)


def test_darwin64_is_one_universal_dylib_for_intel_and_apple_silicon():
    check_darwin64(_binary("darwin64"))


def test_universal_binary_refuses_what_it_cannot_hold():
    """Not a 64-bit little-endian Mach-O, a CPU without a known page size, two images of one CPU."""
    image = struct.pack("<Iii", macho_fat.MH_MAGIC_64, macho_fat.CPU_TYPE_ARM64, 0) + bytes(20)
    with pytest.raises(ValueError, match="not a little-endian 64-bit Mach-O"):
        macho_fat.universal_binary([b"\x7fELF" + bytes(60)])
    with pytest.raises(ValueError, match="cputype 0x12"):
        macho_fat.universal_binary([struct.pack("<Iii", macho_fat.MH_MAGIC_64, 0x12, 0) + bytes(20)])
    with pytest.raises(ValueError, match="one image per CPU type"):
        macho_fat.universal_binary([image, image])
