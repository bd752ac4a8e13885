"""Join single-architecture Mach-O images into one universal ("fat") file, from which macOS's loader
takes the image of the process's CPU: the darwin64 binary of the native FMU holds an Intel and an
Apple-silicon image this way.  Apple's ``lipo -create`` does this on a Mac; zig has no lipo.

The container, as Apple's ``<mach-o/fat.h>`` documents it (every field a big-endian uint32, whatever
the images' own byte order):

* ``fat_header``: magic ``0xcafebabe`` (FAT_MAGIC, 32-bit offsets), ``nfat_arch``;
* ``nfat_arch`` times ``fat_arch``: ``cputype``, ``cpusubtype`` (copied from the image's own
  ``mach_header_64``), ``offset`` and ``size`` of the image in the file, ``align`` (log2 of the
  offset's alignment);
* each image, unchanged, at an offset that is a multiple of its page size (4 KiB on x86_64, 16 KiB
  on arm64), so the loader maps its segments straight from the file; zeros in between.

An image's code signature covers that image's bytes only (its offsets count from the image's
start), so wrapping keeps the arm64 signature valid.
"""

from __future__ import annotations

import struct

FAT_MAGIC = 0xCAFEBABE
MH_MAGIC_64 = 0xFEEDFACF          # a 64-bit image, read in its own (little-endian) byte order
CPU_TYPE_X86_64 = 0x01000007      # CPU_TYPE_X86 | CPU_ARCH_ABI64 (<mach/machine.h>)
CPU_TYPE_ARM64 = 0x0100000C       # CPU_TYPE_ARM | CPU_ARCH_ABI64
#: log2 of each CPU's page size: the alignment of its image in the file
PAGE_ALIGN_LOG2 = {CPU_TYPE_X86_64: 12, CPU_TYPE_ARM64: 14}
_FAT_HEADER = struct.Struct(">II")
_FAT_ARCH = struct.Struct(">iiIII")


def _cpu(image: bytes) -> tuple[int, int]:
    """(cputype, cpusubtype) of a little-endian 64-bit Mach-O image."""
    if len(image) < 32 or struct.unpack_from("<I", image, 0)[0] != MH_MAGIC_64:
        raise ValueError("not a little-endian 64-bit Mach-O image (mach_header_64 magic 0xfeedfacf)")
    cputype, cpusubtype = struct.unpack_from("<ii", image, 4)
    if cputype not in PAGE_ALIGN_LOG2:
        raise ValueError(f"Mach-O image of cputype {cputype:#x}: only x86_64 and arm64 are known here")
    return cputype, cpusubtype


def universal_binary(images: list[bytes]) -> bytes:
    """The fat file holding ``images`` (one per CPU type), in the order given."""
    cpus = [_cpu(image) for image in images]
    if len({cputype for cputype, _ in cpus}) != len(cpus):
        raise ValueError("a universal binary holds one image per CPU type")
    offset = _FAT_HEADER.size + _FAT_ARCH.size * len(images)
    header = [_FAT_HEADER.pack(FAT_MAGIC, len(images))]
    body = bytearray()
    for image, (cputype, cpusubtype) in zip(images, cpus, strict=True):
        align = PAGE_ALIGN_LOG2[cputype]
        start = -(-offset // (1 << align)) << align          # round up to the page
        body += bytes(start - offset)
        if start + len(image) > 0xFFFFFFFF:
            raise ValueError("image beyond 4 GiB: FAT_MAGIC's offsets are 32-bit")
        header.append(_FAT_ARCH.pack(cputype, cpusubtype, start, len(image), align))
        body += image
        offset = start + len(image)
    return b"".join(header) + bytes(body)
