"""Stop a linked 64-bit Mach-O image from exporting some of its symbols, after the link, without
moving a byte: zig's linker exports ``__mh_dylib_header`` and ``___dso_handle`` from every dylib
it links (Apple's ld64 keeps them private) and has no option against it, and the darwin64 FMU
must export exactly the FMI functions.

What changes, in the formats Apple documents (``<mach-o/loader.h>``, ``<mach-o/nlist.h>``,
``<mach-o/fixup-chains.h>``, ``<kern/cs_blobs.h>``):

* the export trie (``LC_DYLD_INFO[_ONLY]``'s export part or ``LC_DYLD_EXPORTS_TRIE``), where dyld
  and ``dlsym`` look names up: rebuilt without the names, in the same place, padded with zeros to
  its old size (a minimal trie of fewer names is never larger, so no offset moves);
* the symbol table: each name's ``nlist_64`` loses ``N_EXT`` and gets ``N_PEXT``, which is what
  the linker itself writes for a symbol of hidden visibility ("was a private external"), and moves
  from ``LC_DYSYMTAB``'s external-definition range to the end of its local range (the ranges are
  contiguous); the indirect symbol table's indices follow the move;
* the code signature, if there is one (zig signs arm64 images ad hoc; Apple silicon maps no
  unsigned code): every CodeDirectory's page hashes are recomputed over the edited bytes, and its
  special slots over the signature's blobs they stand for; flags, identifier, sizes stay.

Anything beyond that (a CMS signature, relocations or other tables that index symbols, a hidden
name the image itself binds to, a newer CodeDirectory) is refused with a ValueError naming it.
"""

from __future__ import annotations

import hashlib
import os
import struct
from collections.abc import Collection

MH_MAGIC_64 = 0xFEEDFACF
# load commands (<mach-o/loader.h>)
LC_SYMTAB = 0x2
LC_DYSYMTAB = 0xB
LC_SEGMENT_64 = 0x19
LC_CODE_SIGNATURE = 0x1D
LC_DYLD_INFO = 0x22
LC_DYLD_INFO_ONLY = 0x80000022
LC_DYLD_EXPORTS_TRIE = 0x80000033
LC_DYLD_CHAINED_FIXUPS = 0x80000034
_READ_COMMANDS = {LC_SYMTAB, LC_DYSYMTAB, LC_CODE_SIGNATURE, LC_DYLD_INFO, LC_DYLD_INFO_ONLY,
                  LC_DYLD_EXPORTS_TRIE, LC_DYLD_CHAINED_FIXUPS}
# nlist_64.n_type bits (<mach-o/nlist.h>)
N_STAB, N_PEXT, N_TYPE, N_EXT, N_SECT = 0xE0, 0x10, 0x0E, 0x01, 0x0E
INDIRECT_SYMBOL_LOCAL, INDIRECT_SYMBOL_ABS = 0x80000000, 0x40000000
# code signing (<kern/cs_blobs.h>): big-endian blobs
CSMAGIC_EMBEDDED_SIGNATURE = 0xFADE0CC0
CSMAGIC_CODEDIRECTORY = 0xFADE0C02
CSSLOT_SIGNATURESLOT = 0x10000        # a CMS signature over the CodeDirectory (not ad hoc)
CS_ADHOC = 0x2
CS_SUPPORTSEXECSEG = 0x20400          # the newest CodeDirectory version read here
#: CodeDirectory hashType -> (hashlib name, digest bytes kept)
CS_HASHES = {1: ("sha1", 20), 2: ("sha256", 32), 3: ("sha256", 20), 4: ("sha384", 48)}

_SEGMENT = struct.Struct("<II16sQQQQiiII")      # segment_command_64
_SECTION = struct.Struct("<16s16sQQIIIIIIII")   # section_64
_NLIST = 16                                      # sizeof(struct nlist_64)


def unexport(image: bytes, names: Collection[str]) -> bytes:
    """``image`` (a thin little-endian 64-bit Mach-O) with ``names`` (as the export trie spells
    them, e.g. ``___dso_handle``) no longer exported; same size and layout, signature renewed."""
    out = bytearray(image)
    commands = _load_commands(out)
    hide = set(names)
    trie_at, trie_size = _export_trie_span(out, commands)
    exports = read_export_trie(bytes(out[trie_at:trie_at + trie_size]))
    if missing := sorted(hide - exports.keys()):
        raise ValueError(f"not exported by this image, so nothing to hide: {', '.join(missing)}")
    if bound := sorted(hide & _bound_names(out, commands)):
        raise ValueError(f"the image binds to {', '.join(bound)} by name: without the export, dyld "
                         "could not resolve that binding")
    trie = export_trie({name: info for name, info in exports.items() if name not in hide})
    if len(trie) > trie_size:
        raise ValueError(f"the rebuilt export trie ({len(trie)} bytes) is larger than the linker's "
                         f"({trie_size}): it cannot replace it in place")
    out[trie_at:trie_at + trie_size] = trie + bytes(trie_size - len(trie))
    _make_symbols_local(out, commands, hide)
    if LC_CODE_SIGNATURE in commands:
        _resign(out, commands[LC_CODE_SIGNATURE])
    return bytes(out)


# ------------------------------------------------------------------ load commands

def _span(image: bytearray, offset: int, size: int, what: str) -> None:
    if offset + size > len(image):
        raise ValueError(f"{what} ({size} bytes at {offset}) lies beyond the image's {len(image)} bytes")


def _load_commands(image: bytearray) -> dict[int, int]:
    """{cmd: file offset} of the load commands this module reads; checks the segments' sections."""
    if len(image) < 32 or struct.unpack_from("<I", image, 0)[0] != MH_MAGIC_64:
        raise ValueError("not a thin little-endian 64-bit Mach-O image (mach_header_64 magic 0xfeedfacf)")
    ncmds, sizeofcmds = struct.unpack_from("<II", image, 16)
    _span(image, 32, sizeofcmds, "the load commands")
    found: dict[int, int] = {}
    at = 32
    for _ in range(ncmds):
        cmd, cmdsize = struct.unpack_from("<II", image, at)
        if cmdsize < 8 or at + cmdsize > 32 + sizeofcmds:
            raise ValueError(f"load command {cmd:#x} at offset {at} has a bad cmdsize {cmdsize}")
        if cmd == LC_SEGMENT_64:
            _refuse_relocations(image, at, cmdsize)
        elif cmd in _READ_COMMANDS:
            if cmd in found:
                raise ValueError(f"load command {cmd:#x} appears twice")
            found[cmd] = at
        at += cmdsize
    for needed, name in ((LC_SYMTAB, "LC_SYMTAB"), (LC_DYSYMTAB, "LC_DYSYMTAB")):
        if needed not in found:
            raise ValueError(f"no {name}: not a linked image this module can edit")
    return found


def _refuse_relocations(image: bytearray, at: int, cmdsize: int) -> None:
    """Relocations name symbols by index, which the symbol move would invalidate; a linked image
    has none (its fixups are dyld's rebase and bind information)."""
    segment = _SEGMENT.unpack_from(image, at)
    if _SEGMENT.size + segment[9] * _SECTION.size > cmdsize:
        raise ValueError(f"LC_SEGMENT_64 at offset {at}: {segment[9]} sections do not fit its cmdsize {cmdsize}")
    for k in range(segment[9]):
        section = _SECTION.unpack_from(image, at + _SEGMENT.size + k * _SECTION.size)
        if section[7]:
            where = ",".join(raw.rstrip(b"\0").decode() for raw in (segment[2], section[0]))
            raise ValueError(f"section {where} has {section[7]} relocations, which are not rewritten here")


def _export_trie_span(image: bytearray, commands: dict[int, int]) -> tuple[int, int]:
    spans = [struct.unpack_from("<II", image, commands[cmd] + 40)          # export_off, export_size
             for cmd in (LC_DYLD_INFO, LC_DYLD_INFO_ONLY) if cmd in commands]
    if LC_DYLD_EXPORTS_TRIE in commands:
        spans.append(struct.unpack_from("<II", image, commands[LC_DYLD_EXPORTS_TRIE] + 8))
    spans = [(offset, size) for offset, size in spans if size]
    if len(spans) != 1:
        raise ValueError(f"{len(spans)} export tries (LC_DYLD_INFO[_ONLY] export part, LC_DYLD_EXPORTS_TRIE): "
                         "exactly one is edited here")
    _span(image, *spans[0], "the export trie")
    return spans[0]


# ------------------------------------------------------------------ export trie
# A node: ULEB128 size of its terminal information (0: no symbol ends here), that information
# (ULEB128 flags, then e.g. the address, kept as stored), a byte counting its edges, and per edge
# a NUL-terminated label and the ULEB128 offset of the node it leads to.

def _read_uleb(data: bytes | bytearray, pos: int, end: int) -> tuple[int, int]:
    value = shift = 0
    while True:
        if pos >= end:
            raise ValueError("a ULEB128 number runs past the end of its table")
        byte = data[pos]
        pos += 1
        value |= (byte & 0x7F) << shift
        if byte < 0x80:
            return value, pos
        shift += 7
        if shift > 63:
            raise ValueError("a ULEB128 number longer than 64 bits")


def _uleb(value: int) -> bytes:
    out = bytearray()
    while True:
        byte, value = value & 0x7F, value >> 7
        out.append(byte | (0x80 if value else 0))
        if not value:
            return bytes(out)


def read_export_trie(trie: bytes) -> dict[str, bytes]:
    """{name: terminal information as stored} of every symbol in an export trie."""
    exports: dict[str, bytes] = {}
    visited: set[int] = set()
    pending = [(0, b"")]
    while pending:
        node, prefix = pending.pop()
        if node >= len(trie) or node in visited:
            raise ValueError(f"export trie edge to node offset {node}: " +
                             ("outside the trie" if node >= len(trie) else "reached twice"))
        visited.add(node)
        size, pos = _read_uleb(trie, node, len(trie))
        if pos + size >= len(trie):
            raise ValueError(f"export trie node at {node} runs past the end of the trie")
        if size:
            exports[prefix.decode("utf-8", "surrogateescape")] = trie[pos:pos + size]
        pos += size
        count, pos = trie[pos], pos + 1
        for _ in range(count):
            end = trie.find(b"\0", pos)
            if end <= pos:
                raise ValueError(f"export trie node at {node} has an edge without a label or its NUL")
            child, next_pos = _read_uleb(trie, end + 1, len(trie))
            pending.append((child, prefix + trie[pos:end]))
            pos = next_pos
    return exports


class _Node:
    __slots__ = ("info", "edges")

    def __init__(self, info: bytes | None = None) -> None:
        self.info = info
        self.edges: dict[bytes, _Node] = {}


def _insert(node: _Node, name: bytes, info: bytes) -> None:
    """Add ``name`` below ``node``, splitting an edge where ``name`` leaves its label (labels
    under one node start with distinct bytes, so at most one shares a prefix)."""
    while name:
        label = next((label for label in node.edges if label[0] == name[0]), None)
        if label is None:
            node.edges[name] = _Node(info)
            return
        common = len(os.path.commonprefix([label, name]))
        child = node.edges[label]
        if common < len(label):
            del node.edges[label]
            middle = node.edges[label[:common]] = _Node()
            middle.edges[label[common:]] = child
            child = middle
        node, name = child, name[common:]
    node.info = info


def export_trie(exports: dict[str, bytes]) -> bytes:
    """The export trie of {name: terminal information}: one node per branch point or name, nodes
    in depth-first order with edges sorted; offsets are ULEB128, so their sizes are settled by
    repeating the layout until no offset changes (they only grow, so this ends)."""
    root = _Node()
    for name, info in exports.items():
        _insert(root, name.encode("utf-8", "surrogateescape"), info)
    nodes: list[_Node] = []
    stack = [root]
    while stack:
        node = stack.pop()
        nodes.append(node)
        stack.extend(node.edges[label] for label in sorted(node.edges, reverse=True))
    offset = {id(node): 0 for node in nodes}

    def encode(node: _Node) -> bytes:
        parts = [_uleb(len(node.info)) + node.info if node.info else b"\0", bytes([len(node.edges)])]
        parts += [label + b"\0" + _uleb(offset[id(child)]) for label, child in sorted(node.edges.items())]
        return b"".join(parts)

    while True:
        at, moved = 0, False
        for node in nodes:
            moved |= offset[id(node)] != at
            offset[id(node)] = at
            at += len(encode(node))
        if not moved:
            return b"".join(encode(node) for node in nodes)


# ------------------------------------------------------------------ names the image binds to

def _bound_names(image: bytearray, commands: dict[int, int]) -> set[str]:
    """Every symbol name in the image's bind, weak-bind and lazy-bind opcode streams and its
    chained-fixup imports: a name it binds to might be one it expects to find in itself."""
    names: set[str] = set()
    for cmd in (LC_DYLD_INFO, LC_DYLD_INFO_ONLY):
        if cmd in commands:
            fields = struct.unpack_from("<6I", image, commands[cmd] + 16)     # bind, weak_bind, lazy_bind
            for offset, size in zip(fields[0::2], fields[1::2], strict=True):
                _span(image, offset, size, "a bind opcode stream")
                names |= _bind_stream_names(bytes(image[offset:offset + size]))
    if LC_DYLD_CHAINED_FIXUPS in commands:
        names |= _chained_import_names(image, *struct.unpack_from("<II", image, commands[LC_DYLD_CHAINED_FIXUPS] + 8))
    return names


def _bind_stream_names(stream: bytes) -> set[str]:
    names, pos = set(), 0
    while pos < len(stream):
        opcode, imm = stream[pos] & 0xF0, stream[pos] & 0x0F
        pos += 1
        if opcode == 0x40:                                    # SET_SYMBOL_TRAILING_FLAGS_IMM: a name
            end = stream.find(b"\0", pos)
            if end < 0:
                raise ValueError("a bind opcode's symbol name has no terminating NUL")
            names.add(stream[pos:end].decode("utf-8", "surrogateescape"))
            pos = end + 1
        elif opcode in (0x20, 0x60, 0x70, 0x80, 0xA0) or (opcode == 0xD0 and imm == 0):   # one (S)LEB128
            pos = _read_uleb(stream, pos, len(stream))[1]
        elif opcode == 0xC0:                                  # DO_BIND_ULEB_TIMES_SKIPPING_ULEB
            pos = _read_uleb(stream, _read_uleb(stream, pos, len(stream))[1], len(stream))[1]
        elif opcode not in (0x00, 0x10, 0x30, 0x50, 0x90, 0xB0) and not (opcode == 0xD0 and imm == 1):
            raise ValueError(f"unknown bind opcode {stream[pos - 1]:#04x}")
    return names


def _chained_import_names(image: bytearray, dataoff: int, datasize: int) -> set[str]:
    _span(image, dataoff, datasize, "the chained fixups")
    _version, _starts, imports_at, symbols_at, count, imports_format, symbols_format = struct.unpack_from(
        "<7I", image, dataoff)
    sizes = {1: 4, 2: 8, 3: 16}             # DYLD_CHAINED_IMPORT, _ADDEND, _ADDEND64
    if imports_format not in sizes or symbols_format != 0:
        raise ValueError(f"chained-fixup imports of format {imports_format} (symbols {symbols_format}): not read here")
    names = set()
    for k in range(count):
        entry = dataoff + imports_at + k * sizes[imports_format]
        name_at = (struct.unpack_from("<Q", image, entry)[0] >> 32 if imports_format == 3
                   else struct.unpack_from("<I", image, entry)[0] >> 9)
        start = dataoff + symbols_at + name_at
        names.add(bytes(image[start:image.index(b"\0", start)]).decode("utf-8", "surrogateescape"))
    return names


# ------------------------------------------------------------------ symbol table

def _make_symbols_local(image: bytearray, commands: dict[int, int], hide: set[str]) -> None:
    symoff, nsyms, stroff, strsize = struct.unpack_from("<4I", image, commands[LC_SYMTAB] + 8)
    _span(image, symoff, nsyms * _NLIST, "the symbol table")
    _span(image, stroff, strsize, "the string table")
    dysymtab = commands[LC_DYSYMTAB]
    (ilocal, nlocal, iext, nextdef, iundef, nundef, _tocoff, ntoc, _modtaboff, nmodtab, _extrefoff, nextref,
     indirectoff, nindirect, _extreloff, nextrel, _locreloff, nlocrel) = struct.unpack_from("<18I", image, dysymtab + 8)
    if ntoc or nmodtab or nextref or nextrel or nlocrel:
        raise ValueError("LC_DYSYMTAB has a table of contents, module table, external references or "
                         "relocations: they index symbols and are not rewritten here")
    if (ilocal, iext, iundef, iundef + nundef) != (0, nlocal, nlocal + nextdef, nsyms):
        raise ValueError("the symbol table is not LC_DYSYMTAB's locals, external definitions, undefined in order")
    _span(image, indirectoff, 4 * nindirect, "the indirect symbol table")
    entries = [bytearray(image[symoff + _NLIST * k:symoff + _NLIST * (k + 1)]) for k in range(nsyms)]

    def name(entry: bytearray) -> str:
        start = stroff + struct.unpack_from("<I", entry, 0)[0]
        end = image.find(b"\0", start, stroff + strsize)
        if end < 0:
            raise ValueError("a symbol's name lies outside the string table")
        return bytes(image[start:end]).decode("utf-8", "surrogateescape")

    hidden = [k for k in range(iext, iundef) if name(entries[k]) in hide]
    if sorted(name(entries[k]) for k in hidden) != sorted(hide):
        raise ValueError(f"{', '.join(sorted(hide))}: each must be one external definition in the symbol table")
    for k in hidden:
        if entries[k][4] & (N_STAB | N_PEXT | N_TYPE | N_EXT) != N_SECT | N_EXT:
            raise ValueError(f"{name(entries[k])} has n_type {entries[k][4]:#04x}: not an external section symbol")
        entries[k][4] = (entries[k][4] & ~N_EXT) | N_PEXT
    order = [*range(iext), *hidden, *(k for k in range(iext, iundef) if k not in hidden), *range(iundef, nsyms)]
    new_index = {old: new for new, old in enumerate(order)}
    image[symoff:symoff + _NLIST * nsyms] = b"".join(entries[k] for k in order)
    struct.pack_into("<4I", image, dysymtab + 8, 0, nlocal + len(hidden), nlocal + len(hidden), nextdef - len(hidden))
    for k in range(nindirect):
        index = struct.unpack_from("<I", image, indirectoff + 4 * k)[0]
        if index & (INDIRECT_SYMBOL_LOCAL | INDIRECT_SYMBOL_ABS):
            continue
        if index >= nsyms:
            raise ValueError(f"indirect symbol {k} names symbol {index} of {nsyms}")
        struct.pack_into("<I", image, indirectoff + 4 * k, new_index[index])


# ------------------------------------------------------------------ code signature

def _resign(image: bytearray, command_at: int) -> None:
    """Renew the hashes of every CodeDirectory in the LC_CODE_SIGNATURE SuperBlob."""
    dataoff, datasize = struct.unpack_from("<II", image, command_at + 8)
    _span(image, dataoff, datasize, "the code signature")
    magic, length, count = struct.unpack_from(">III", image, dataoff)
    if magic != CSMAGIC_EMBEDDED_SIGNATURE or length > datasize or 12 + 8 * count > length:
        raise ValueError(f"the code signature is not an embedded-signature SuperBlob (magic {magic:#x})")
    blobs: dict[int, tuple[int, int, int]] = {}        # slot -> (file offset, length, magic)
    for k in range(count):
        slot, offset = struct.unpack_from(">II", image, dataoff + 12 + 8 * k)
        blob_magic, blob_length = struct.unpack_from(">II", image, dataoff + offset)
        if offset + blob_length > length:
            raise ValueError(f"code-signature blob of slot {slot:#x} runs past the SuperBlob")
        blobs[slot] = (dataoff + offset, blob_length, blob_magic)
    if CSSLOT_SIGNATURESLOT in blobs and blobs[CSSLOT_SIGNATURESLOT][1] > 8:
        raise ValueError("the image carries a CMS signature, which only its signer can renew")
    directories = [(at, size) for at, size, blob_magic in blobs.values() if blob_magic == CSMAGIC_CODEDIRECTORY]
    if not directories:
        raise ValueError("the code signature has no CodeDirectory")
    for at, size in directories:
        _rehash(image, at, size, dataoff, blobs)


def _rehash(image: bytearray, cd: int, size: int, code_limit_expected: int,
            blobs: dict[int, tuple[int, int, int]]) -> None:
    version, flags, hash_offset, _ident, n_special, n_code, code_limit = struct.unpack_from(">7I", image, cd + 8)
    hash_size, hash_type, _platform, page_log2 = image[cd + 36:cd + 40]
    if version > CS_SUPPORTSEXECSEG:
        raise ValueError(f"CodeDirectory version {version:#x} is newer than the {CS_SUPPORTSEXECSEG:#x} read here")
    if not flags & CS_ADHOC:
        raise ValueError(f"CodeDirectory flags {flags:#x} are not ad hoc: a signer's signature covers it")
    if version >= 0x20100 and struct.unpack_from(">I", image, cd + 44)[0]:
        raise ValueError("the CodeDirectory has a scatter vector, which is not read here")
    if version >= 0x20300 and struct.unpack_from(">Q", image, cd + 56)[0]:
        raise ValueError("the CodeDirectory has a 64-bit code limit, which is not read here")
    if CS_HASHES.get(hash_type, (None, None))[1] != hash_size:
        raise ValueError(f"CodeDirectory hash type {hash_type} of {hash_size} bytes is not known here")
    if code_limit != code_limit_expected:
        raise ValueError(f"the CodeDirectory covers {code_limit} bytes, not all up to the signature "
                         f"({code_limit_expected})")
    page = 1 << page_log2 if page_log2 else max(code_limit, 1)     # 0: the whole code is one page
    if n_code != -(-code_limit // page) or hash_offset < n_special * hash_size or \
            hash_offset + n_code * hash_size > size:
        raise ValueError(f"the CodeDirectory's {n_code} code and {n_special} special slots do not fit "
                         f"its {size} bytes and {code_limit} bytes of code")
    algorithm, kept = CS_HASHES[hash_type]

    def digest(data: bytes | bytearray) -> bytes:
        return hashlib.new(algorithm, data).digest()[:kept]

    slots = cd + hash_offset
    for k in range(n_code):
        image[slots + k * hash_size:slots + (k + 1) * hash_size] = digest(
            image[k * page:min((k + 1) * page, code_limit)])
    for slot in range(1, n_special + 1):     # slot n's hash sits n hashes before slot 0
        if slot in blobs:                    # else a file outside the image (Info.plist...) or none
            at, length, _ = blobs[slot]
            image[slots - slot * hash_size:slots - (slot - 1) * hash_size] = digest(image[at:at + length])
