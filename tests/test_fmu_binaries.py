"""The native FMU's three binaries, read back with LIEF (an ELF, PE and Mach-O reader independent of
the toolchain that wrote them): each exports exactly the FMI 2.0 Co-Simulation functions, as the
standard's own fmi2Functions.h declares them, and needs only the platform's C runtime; linux64 loads
on glibc 2.17; darwin64 is one universal dylib for Intel and Apple silicon, minimum macOS 11.0,
whose arm64 image carries a valid ad-hoc code signature (Apple silicon maps no unsigned code);
fmu.macho_exports, which hides zig's two header symbols in it, read back the same way."""

from __future__ import annotations

import hashlib
import re
import struct
import subprocess
from pathlib import Path

import lief
import pytest
from system_tools import find, missing_reason
from test_fmu_support import unzipped

from fmu import macho_exports, macho_fat, native_build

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
MACHO_FMI2_NAMES = {"_" + name for name in FMI2_CS_FUNCTIONS}      # C names get a leading _ on Mach-O
#: what the win64 DLL may import: Windows' kernel32 and the Universal C Runtime's API sets (on
#: every Windows 10 and later; the UCRT update before that)
WIN64_SYSTEM_DLLS = {"kernel32.dll"} | {f"api-ms-win-crt-{part}-l1-1-0.dll" for part in (
    "conio", "convert", "environment", "filesystem", "heap", "locale", "math", "multibyte", "private",
    "process", "runtime", "stdio", "string", "time", "utility")}
MACOS_MIN_VERSION = [11, 0, 0]     # the first macOS on Apple silicon
LIBSYSTEM = "/usr/lib/libSystem.B.dylib"


def _binary(platform: str) -> Path:
    if not native_build.zig_available():
        pytest.fail("ziglang is a [test] dependency (the [cross] extra): the FMU's win64 and darwin64 binaries "
                    "are built with it")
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
CS_LINKER_SIGNED = 0x20000
CS_HASHTYPE_SHA256 = 2
N_EXT = 0x01                                 # <mach-o/nlist.h>: visible outside the image


def code_directory(signature: bytes) -> int:
    """Offset in ``signature`` (an embedded-signature SuperBlob) of its one CodeDirectory."""
    magic, _length, count = struct.unpack_from(">III", signature, 0)
    assert magic == CSMAGIC_EMBEDDED_SIGNATURE
    blobs = [struct.unpack_from(">II", signature, 12 + 8 * i)[1] for i in range(count)]
    directories = [off for off in blobs if struct.unpack_from(">I", signature, off)[0] == CSMAGIC_CODEDIRECTORY]
    assert len(directories) == 1
    return directories[0]


def check_code_signature(image: bytes, signature: bytes, signature_offset: int) -> None:
    """An embedded ad-hoc signature whose CodeDirectory hashes every page of ``image`` up to the
    signature (what the kernel checks as it maps the pages)."""
    cd = code_directory(signature)
    fields = struct.unpack_from(">7I", signature, cd + 8)
    _version, flags, hash_offset, _ident_offset, _special_slots, n_code_slots, code_limit = fields
    hash_size, hash_type, _platform, page_log2 = struct.unpack_from(">4B", signature, cd + 36)
    assert flags == CS_ADHOC | CS_LINKER_SIGNED and hash_type == CS_HASHTYPE_SHA256 and hash_size == 32
    assert code_limit == signature_offset                    # everything before the signature
    page = 1 << page_log2
    assert n_code_slots == -(-code_limit // page)
    for k in range(n_code_slots):
        stored = signature[cd + hash_offset + 32 * k: cd + hash_offset + 32 * (k + 1)]
        assert hashlib.sha256(image[k * page: min((k + 1) * page, code_limit)]).digest() == stored, f"page {k}"


def check_macho_exports(image: lief.MachO.Binary, expected: set[str]) -> None:
    """``image`` exports exactly ``expected``: in the export trie dyld and dlsym read, and in the
    symbol table (LC_DYSYMTAB's external-definition range, and the defined symbols with N_EXT)."""
    exported = {e.symbol.name for e in image.dyld_info.exports}
    assert exported == expected, (exported - expected, expected - exported)
    external = {s.name for s in image.symbols if s.category == lief.MachO.Symbol.CATEGORY.EXTERNAL}
    assert external == expected, (external - expected, expected - external)
    defined_ext = {s.name for s in image.symbols
                   if s.raw_type & N_EXT and s.type != lief.MachO.Symbol.TYPE.UNDEFINED}
    assert defined_ext == expected, (defined_ext - expected, expected - defined_ext)


def check_darwin64(path: Path) -> None:
    data = path.read_bytes()
    fat = lief.MachO.parse(str(path))
    assert data[:4] == b"\xca\xfe\xba\xbe", "not a universal (fat) Mach-O"
    slices = {image.header.cpu_type: image for image in fat}
    assert len(slices) == fat.size == 2, [image.header.cpu_type for image in fat]
    assert set(slices) == {lief.MachO.Header.CPU_TYPE.X86_64, lief.MachO.Header.CPU_TYPE.ARM64}
    for cpu, image in slices.items():
        arm64 = cpu == lief.MachO.Header.CPU_TYPE.ARM64
        assert image.fat_offset % (1 << (14 if arm64 else 12)) == 0, (cpu, image.fat_offset)   # the page size
        assert image.header.file_type == lief.MachO.Header.FILE_TYPE.DYLIB
        check_macho_exports(image, MACHO_FMI2_NAMES)        # not zig's __mh_dylib_header, ___dso_handle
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


@pytest.mark.skipif(find("llvm") is None, reason=missing_reason("llvm"))   # optional second reader
@pytest.mark.parametrize("arch", ["x86_64", "arm64"])
def test_llvm_reads_exactly_the_34_exports_from_each_slice(arch):
    """LLVM's Mach-O reader agrees with LIEF: the export trie and the defined external symbols."""
    path = str(_binary("darwin64"))
    trie = subprocess.run(["llvm-objdump", "--macho", f"--arch={arch}", "--exports-trie", path],
                          capture_output=True, text=True, check=True).stdout
    assert {line.split()[1] for line in trie.splitlines() if line.startswith("0x")} == MACHO_FMI2_NAMES
    nm = subprocess.run(["llvm-nm", f"--arch={arch}", "--extern-only", "--defined-only", "--just-symbol-name", path],
                        capture_output=True, text=True, check=True).stdout
    assert set(nm.split()) == MACHO_FMI2_NAMES


@pytest.mark.skipif(find("rcodesign") is None, reason=missing_reason("rcodesign"))   # optional second check
def test_rcodesign_finds_every_arm64_digest_right(tmp_path):
    """apple-codesign's verifier recomputes the CodeDirectory's digests: none differs (it reports
    the missing CMS signature of any ad-hoc image as a problem, so the exit status says nothing),
    while one changed byte on page 1 is a mismatch it names."""
    def verify(image: bytes) -> str:
        (tmp_path / "arm64.dylib").write_bytes(image)
        result = subprocess.run(["rcodesign", "verify", str(tmp_path / "arm64.dylib")], capture_output=True, text=True)
        return result.stdout + result.stderr

    image = darwin64_images()["arm64"]
    report = verify(image)
    assert "no cryptographic signature present" in report and "mismatch" not in report, report
    assert "code digest mismatch for entry 1;" in verify(_edit(image, 20000, bytes([image[20000] ^ 1])))


def test_universal_binary_refuses_what_it_cannot_hold():
    """Not a 64-bit little-endian Mach-O, a CPU without a known page size, two images of one CPU."""
    image = struct.pack("<Iii", macho_fat.MH_MAGIC_64, macho_fat.CPU_TYPE_ARM64, 0) + bytes(20)
    with pytest.raises(ValueError, match="not a little-endian 64-bit Mach-O"):
        macho_fat.universal_binary([b"\x7fELF" + bytes(60)])
    with pytest.raises(ValueError, match="cputype 0x12"):
        macho_fat.universal_binary([struct.pack("<Iii", macho_fat.MH_MAGIC_64, 0x12, 0) + bytes(20)])
    with pytest.raises(ValueError, match="one image per CPU type"):
        macho_fat.universal_binary([image, image])


# ------------------------------------------------------------------ fmu.macho_exports

def darwin64_images() -> dict[str, bytes]:
    """{"x86_64" | "arm64": thin image} of the built universal dylib, cut at its fat_arch offsets."""
    data = _binary("darwin64").read_bytes()
    names = {macho_fat.CPU_TYPE_X86_64: "x86_64", macho_fat.CPU_TYPE_ARM64: "arm64"}
    archs = [struct.unpack_from(">iiIII", data, 8 + 20 * k) for k in range(struct.unpack_from(">I", data, 4)[0])]
    return {names[cputype]: data[offset:offset + size] for cputype, _sub, offset, size, _align in archs}


def _parse(image: bytes, path: Path) -> lief.MachO.Binary:
    path.write_bytes(image)
    return lief.MachO.parse(str(path)).at(0)


@pytest.mark.parametrize("cpu", ["x86_64", "arm64"])
@pytest.mark.parametrize("hide", [{"_fmi2Reset"}, {"_fmi2GetReal"}, {"_fmi2GetRealStatus", "_fmi2DoStep"}],
                         ids=["leaf", "prefix-of-another", "two"])
def test_unexport_hides_names_from_trie_and_symbol_table_and_renews_the_signature(cpu, hide, tmp_path):
    """Read back by LIEF: the names gone from both tables, the other exports at their addresses,
    the size unchanged; on arm64 a signature valid for the new bytes (the old one is not).
    "_fmi2GetReal" ends at a trie node from which "_fmi2GetRealStatus" and others go on."""
    image = darwin64_images()[cpu]
    edited = macho_exports.unexport(image, hide)
    assert len(edited) == len(image)
    before, after = _parse(image, tmp_path / "before.dylib"), _parse(edited, tmp_path / "after.dylib")
    check_macho_exports(after, MACHO_FMI2_NAMES - hide)
    assert {e.symbol.name: e.address for e in after.dyld_info.exports} == {
        e.symbol.name: e.address for e in before.dyld_info.exports if e.symbol.name not in hide}
    assert {s.name: s.value for s in after.symbols if s.name in hide} == {
        s.name: s.value for s in before.symbols if s.name in hide}          # still there, local
    assert _indirect_names(after) == _indirect_names(before)
    if cpu == "arm64":
        signature, offset = bytes(after.code_signature.content), after.code_signature.data_offset
        check_code_signature(edited, signature, offset)
        with pytest.raises(AssertionError, match="page 0"):               # LC_DYSYMTAB changed
            check_code_signature(edited, bytes(before.code_signature.content), offset)
    with pytest.raises(ValueError, match="not exported by this image"):
        macho_exports.unexport(edited, hide)


def _indirect_names(binary: lief.MachO.Binary) -> list[str]:
    return [symbol.name for symbol in binary.dynamic_symbol_command.indirect_symbols]


def _edit(image: bytes, offset: int, new: bytes) -> bytes:
    return image[:offset] + new + image[offset + len(new):]


@pytest.mark.parametrize("cpu", ["x86_64", "arm64"])
def test_unexport_keeps_indirect_symbols_on_their_symbols(cpu, tmp_path):
    """The indirect symbol table indexes the symbol table, whose external definitions move when
    one becomes local: an entry naming an external definition still names it afterwards.  zig's
    entries name imports only (their indices do not move), so one is pointed at the first
    external definition (_fmi2CancelStep, before _fmi2Reset in the sorted range) for the test."""
    image = darwin64_images()[cpu]
    dysymtab = _parse(image, tmp_path / "image.dylib").dynamic_symbol_command
    first_ext = dysymtab.idx_external_define_symbol
    image = _edit(image, dysymtab.indirect_symbol_offset, struct.pack("<I", first_ext))
    before = _parse(image, tmp_path / "before.dylib")
    assert _indirect_names(before)[0] == "_fmi2CancelStep"
    after = _parse(macho_exports.unexport(image, {"_fmi2Reset"}), tmp_path / "after.dylib")
    assert after.dynamic_symbol_command.idx_external_define_symbol == first_ext + 1
    assert _indirect_names(after) == _indirect_names(before)


def test_unexport_refuses_what_it_cannot_edit(tmp_path):
    """Each refusal names its reason: a fat file, a name not exported, a name the image binds to,
    section relocations, a signature that is not ad hoc or of a newer CodeDirectory version."""
    images = darwin64_images()
    x86, arm = images["x86_64"], images["arm64"]
    with pytest.raises(ValueError, match="not a thin little-endian 64-bit Mach-O"):
        macho_exports.unexport(_binary("darwin64").read_bytes(), {"_fmi2Reset"})
    with pytest.raises(ValueError, match="nothing to hide: _nosuch"):
        macho_exports.unexport(x86, {"_fmi2Reset", "_nosuch"})
    # the bind stream's one name (dyld_stub_binder) replaced by an exported name of the same length
    bind_at, bind_size = _parse(x86, tmp_path / "x86.dylib").dyld_info.bind
    at = x86.index(b"@dyld_stub_binder\0", bind_at, bind_at + bind_size) + 1
    with pytest.raises(ValueError, match="binds to _fmi2GetFMUstate by name"):
        macho_exports.unexport(_edit(x86, at, b"_fmi2GetFMUstate"), {"_fmi2GetFMUstate"})
    # the first section of the first segment (__TEXT,__text) with a relocation: nreloc at 60
    assert struct.unpack_from("<I", x86, 32)[0] == macho_exports.LC_SEGMENT_64
    with pytest.raises(ValueError, match="__TEXT,__text has 1 relocations"):
        macho_exports.unexport(_edit(x86, 32 + 72 + 60, struct.pack("<I", 1)), {"_fmi2Reset"})
    signature_at = _parse(arm, tmp_path / "arm.dylib").code_signature.data_offset
    cd = signature_at + code_directory(arm[signature_at:])
    with pytest.raises(ValueError, match="flags 0x20000 are not ad hoc"):
        macho_exports.unexport(_edit(arm, cd + 12, struct.pack(">I", CS_LINKER_SIGNED)), {"_fmi2Reset"})
    with pytest.raises(ValueError, match="version 0x20500 is newer"):
        macho_exports.unexport(_edit(arm, cd + 8, struct.pack(">I", 0x20500)), {"_fmi2Reset"})


def test_the_signature_renewal_rehashes_pages_and_embedded_special_slots():
    """zig's CodeDirectory has no special slots, so a hand-made signature has two: slot 2 (the
    requirements, a blob of the SuperBlob) is recomputed, slot 1 (Info.plist, a file outside the
    image) kept; the code slots hash 4 KiB pages up to the signature, the last one short."""
    code_limit, n_special, ident = 10000, 2, b"test\0"
    n_code = -(-code_limit // 4096)
    image = bytearray(struct.pack("<4I", macho_exports.LC_CODE_SIGNATURE, 16, code_limit, 0))
    image += bytes(range(256)) * 39 + bytes(code_limit - len(image) - 256 * 39)
    requirements = struct.pack(">III", 0xFADE0C01, 12, 0)              # an empty requirement set
    cd_size = 88 + len(ident) + 32 * (n_special + n_code)
    cd = struct.pack(">9I4B2I2IQ3Q", CSMAGIC_CODEDIRECTORY, cd_size, 0x20400, CS_ADHOC, 88 + len(ident) + 32 * 2,
                     88, n_special, n_code, code_limit, 32, CS_HASHTYPE_SHA256, 0, 12, 0, 0, 0, 0, 0, 0, 0, 0)
    info_plist_hash = b"\x11" * 32
    cd += ident + bytes(32) + info_plist_hash + bytes(32 * n_code)       # special slots 2, 1; code slots
    superblob_size = 12 + 16 + len(cd) + len(requirements)
    image += struct.pack(">5I", CSMAGIC_EMBEDDED_SIGNATURE, superblob_size, 2, 0, 28)
    image += struct.pack(">2I", 2, 28 + len(cd)) + cd + requirements
    struct.pack_into("<I", image, 12, superblob_size)
    macho_exports._resign(image, 0)
    slots = code_limit + 28 + 88 + len(ident) + 32 * 2
    assert image[slots - 32:slots] == info_plist_hash
    assert image[slots - 64:slots - 32] == hashlib.sha256(requirements).digest()
    for k in range(n_code):
        page = image[4096 * k:min(4096 * (k + 1), code_limit)]
        assert image[slots + 32 * k:slots + 32 * (k + 1)] == hashlib.sha256(page).digest(), k
