"""Vectorised protobuf wire encoding of many fixed-layout messages at once (numpy).

Why: building 10,000 ``foxglove.FrameTransforms`` with the protobuf runtime costs about 60 us
each (14 transforms, ~170 field assignments); the runner's budget for *everything* per step is
~200 us.  The messages the runner writes every step have a fixed layout -- constant strings,
doubles (fixed 64-bit on the wire), small enums and a ``google.protobuf.Timestamp`` -- so a batch
of them is a 2-D uint8 array: one row per message, one column block per field.  Only the
timestamp's varints change length from row to row, so rows are grouped by timestamp length and
each group is assembled with a few numpy operations: a template row and blocks of per-row values
(:meth:`Rows.layout`), which the compiled ``pipelines._pbpack`` writes into one bytes object per
message (:meth:`Rows.messages`; :meth:`Rows.matrix` is the numpy equivalent, for nested messages
and as the tests' reference).

The output is standard protobuf (fields in number order, lengths exact); the tests decode it with
the official generated classes (foxglove-schemas-protobuf) and compare field by field.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

try:
    from . import _pbpack
except ImportError as exc:     # not built: say how to get it instead of a bare ImportError
    raise ImportError(f"pipelines._pbpack, pbwire's compiled part, cannot be loaded ({exc}); build it with "
                      "`python -m pip install -e .` (needs a C compiler)") from exc

WIRE_VARINT, WIRE_I64, WIRE_LEN = 0, 1, 2


def varint(value: int) -> bytes:
    """Protobuf base-128 varint of a non-negative int."""
    out = bytearray()
    while True:
        byte = value & 0x7F
        value >>= 7
        if value:
            out.append(byte | 0x80)
        else:
            out.append(byte)
            return bytes(out)


def tag(field: int, wire: int) -> bytes:
    """Field key: varint of (field number << 3 | wire type)."""
    return varint((field << 3) | wire)


def _varint_array(values: np.ndarray, width: int) -> np.ndarray:
    """(n, width) uint8 varints of ``values`` (all of which need exactly ``width`` bytes)."""
    # int64: the values here (times in ns, counts) are < 2**63, and numpy shifts int64 faster
    groups = (values.astype(np.int64)[:, None] >> _VARINT_SHIFTS[None, :width]) & 0x7F
    return (groups | _CONTINUATION[width]).astype(np.uint8)


#: The shifts of the 7-bit groups of a varint of up to 63 bits, and the continuation bits of a
#: varint of each width (0x80 on every byte but the last).
_VARINT_SHIFTS = np.arange(0, 63, 7, dtype=np.int64)
_CONTINUATION = [np.array([0x80] * (w - 1) + [0], dtype=np.int64) for w in range(10)]


#: Smallest value needing 2, 3, ..., 10 varint bytes.
_VARINT_LIMITS = np.array([1 << (7 * j) for j in range(1, 10)], dtype=np.uint64)


def _varint_width(values: np.ndarray) -> np.ndarray:
    """Bytes each value needs as a varint (>= 1)."""
    return 1 + np.searchsorted(_VARINT_LIMITS, values.astype(np.uint64), side="right")


class Rows:
    """Builder of one group of ``n`` rows: append fields, then :meth:`messages`.

    The parts are kept as they come -- ``bytes`` that are the same in every row (keys, lengths,
    constant fields; adjacent ones merged) and (n, w) uint8 views of per-row values -- and copied
    once into the (n, width) matrix at the end: one numpy assignment per part, whatever ``n``.
    """

    def __init__(self, n: int):
        self.n = n
        self.parts: list[bytes | np.ndarray] = []
        self._width = 0          # kept as parts come: sub() asks an inner message's width

    @property
    def width(self) -> int:
        return self._width

    def const(self, data: bytes) -> Rows:
        """Append bytes that are the same in every row."""
        if data:
            self._width += len(data)
            if self.parts and isinstance(self.parts[-1], bytes):
                self.parts[-1] += data
            else:
                self.parts.append(bytes(data))
        return self

    def raw(self, block: np.ndarray) -> Rows:
        """Append a (n, w) uint8 block verbatim."""
        if block.shape[0] != self.n or block.dtype != np.uint8:
            raise ValueError(f"raw block of shape {block.shape} and dtype {block.dtype} for {self.n} uint8 rows")
        self.parts.append(block)
        self._width += block.shape[1]
        return self

    def _doubles(self, values: np.ndarray, k: int) -> np.ndarray:
        return np.ascontiguousarray(values, dtype="<f8").view(np.uint8).reshape(self.n, 8 * k)

    def double(self, field: int, values: np.ndarray) -> Rows:
        """``double`` field (wire type I64) with one value per row."""
        return self.const(tag(field, WIRE_I64)).raw(self._doubles(values, 1))

    def doubles(self, first_field: int, values: np.ndarray) -> Rows:
        """``double`` fields ``first_field``, ``first_field + 1``, ... (< 16: one-byte keys), one
        per column of the (n, k) ``values``: the same bytes as k :meth:`double` calls, built as
        one block (a Vector3 or Quaternion is one part, not six or eight)."""
        n, k = values.shape
        if first_field + k > 16:
            raise ValueError(f"fields {first_field}..{first_field + k - 1}: keys of more than one byte")
        block = np.empty((n, 9 * k), dtype=np.uint8)
        block.reshape(n, k, 9)[:, :, 0] = [tag(first_field + j, WIRE_I64)[0] for j in range(k)]
        if n:
            dst = np.ndarray((n, k), dtype="V8", buffer=block, offset=1, strides=(9 * k, 9))
            dst[...] = np.ascontiguousarray(values, dtype="<f8").view("V8")
        return self.raw(block)

    def packed_doubles(self, field: int, values: np.ndarray) -> Rows:
        """``repeated double`` field (packed) with ``values.shape[1]`` values per row."""
        k = values.shape[1]
        return self.const(tag(field, WIRE_LEN) + varint(8 * k)).raw(self._doubles(values, k))

    def small_uint(self, field: int, values: np.ndarray) -> Rows:
        """Varint field whose values are all in [0, 127] (one byte): enums, flags, bools."""
        vals = np.asarray(values)
        if vals.size and (vals.min() < 0 or vals.max() > 127):
            raise ValueError(f"field {field}: values outside [0, 127]")
        return self.const(tag(field, WIRE_VARINT)).raw(vals.astype(np.uint8).reshape(self.n, 1))

    def sub(self, field: int, inner: Rows) -> Rows:
        """Length-delimited sub-message field whose rows all have the same width."""
        self.const(tag(field, WIRE_LEN) + varint(inner.width))
        return self.sub_parts(inner)

    def sub_parts(self, inner: Rows) -> Rows:
        """Append the fields of ``inner`` (already encoded fields of this message) as they are."""
        if inner.n != self.n:
            raise ValueError(f"{inner.n} rows appended to {self.n}")
        for part in inner.parts:
            if isinstance(part, bytes):
                self.const(part)
            else:
                self.parts.append(part)
                self._width += part.shape[1]
        return self

    def layout(self) -> tuple[bytes, list[tuple[int, int, np.ndarray]]]:
        """The template row (the constant parts in place, zeros where values go) and the blocks of
        per-row values as (offset, width, (n, width) C-contiguous uint8)."""
        template = bytearray(self.width)
        blocks, col = [], 0
        for part in self.parts:
            if isinstance(part, bytes):
                template[col:col + len(part)] = part
                col += len(part)
            else:
                w = part.shape[1]
                blocks.append((col, w, np.ascontiguousarray(part)))
                col += w
        return bytes(template), blocks

    def matrix(self) -> np.ndarray:
        """The (n, width) uint8 rows (for a message nested in another, and the reference for
        :meth:`messages`).

        The template row is broadcast to all rows at once; each block of per-row values is then
        copied as ``n`` opaque items of its width (numpy dtype ``V<w>``: one small memcpy a row) --
        2.5x faster than a (n, w) uint8 copy, which numpy does byte by byte."""
        n, width = self.n, self.width
        mat = np.empty((n, width), dtype=np.uint8)
        if n == 0 or width == 0:
            return mat
        template, blocks = self.layout()
        mat[...] = np.frombuffer(template, dtype=np.uint8)
        for col, w, block in blocks:
            if w:
                rows = np.ndarray((n,), dtype=f"V{w}", buffer=mat, offset=col, strides=(width,))
                rows[...] = block.view(f"V{w}").reshape(n)
        return mat

    def messages(self) -> list[bytes]:
        """One ``bytes`` per row, each written directly by the compiled :mod:`pipelines._pbpack`
        (the same bytes as the rows of :meth:`matrix`, in half the time of matrix + slicing)."""
        template, blocks = self.layout()
        return _pbpack.pack(template, self.n, blocks)


def string_field(field: int, text: str) -> bytes:
    data = text.encode("utf-8")
    return tag(field, WIRE_LEN) + varint(len(data)) + data


def timestamp_body(ns: int) -> bytes:
    """One ``google.protobuf.Timestamp`` message body of ``ns`` nanoseconds, both fields present
    (as in :func:`timestamp_groups`)."""
    sec, nanos = divmod(int(ns), 1_000_000_000)
    if sec < 0:
        raise ValueError("negative timestamps are not supported")
    return tag(1, WIRE_VARINT) + varint(sec) + tag(2, WIRE_VARINT) + varint(nanos)


def timestamp_groups(ns: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """Split nanosecond times into groups of equal ``google.protobuf.Timestamp`` encoding width.

    Returns (row indices, (g, w) uint8 Timestamp message bodies: seconds = 1, nanos = 2, both
    always present) per group.
    """
    ns = np.asarray(ns, dtype=np.int64)
    sec, nanos = np.divmod(ns, 1_000_000_000)
    if sec.size and sec.min() < 0:
        raise ValueError("negative timestamps are not supported")
    ws, wn = _varint_width(sec), _varint_width(nanos)
    key = ws * 16 + wn
    groups = []
    for k in np.flatnonzero(np.bincount(key)).tolist():     # the few distinct widths (np.unique sorts)
        idx = np.flatnonzero(key == k)
        w_s, w_n = k // 16, k % 16
        body = np.empty((idx.size, 2 + w_s + w_n), dtype=np.uint8)
        body[:, 0] = tag(1, WIRE_VARINT)[0]
        body[:, 1:1 + w_s] = _varint_array(sec[idx], w_s)
        body[:, 1 + w_s] = tag(2, WIRE_VARINT)[0]
        body[:, 2 + w_s:] = _varint_array(nanos[idx], w_n)
        groups.append((idx, body))
    return groups


def encode_batch(ns: np.ndarray | list[tuple[np.ndarray, np.ndarray]],
                 build: Callable[[np.ndarray, np.ndarray], Rows]) -> list[bytes]:
    """Encode one message per row of a batch.

    ``ns``: the rows' nanosecond times, or their :func:`timestamp_groups` (computed once when
    several topics of one batch are encoded).  ``build(idx, ts)`` gets the row indices of a group
    and their (g, w) Timestamp bodies and returns the :class:`Rows` of those messages; the results
    are put back in row order.
    """
    groups = timestamp_groups(ns) if isinstance(ns, np.ndarray) else ns
    out: list[bytes] = [b""] * sum(idx.size for idx, _ in groups)
    for idx, ts in groups:
        for i, msg in zip(idx.tolist(), build(idx, ts).messages(), strict=True):
            out[i] = msg
    return out
