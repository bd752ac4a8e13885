"""Vectorised protobuf wire encoding of many fixed-layout messages at once (numpy).

Why: building 10,000 ``foxglove.FrameTransforms`` with the protobuf runtime costs about 60 us
each (14 transforms, ~170 field assignments); the runner's budget for *everything* per step is
~200 us.  The messages the runner writes every step have a fixed layout -- constant strings,
doubles (fixed 64-bit on the wire), small enums and a ``google.protobuf.Timestamp`` -- so a batch
of them is a 2-D uint8 array: one row per message, one column block per field.  Only the
timestamp's varints change length from row to row, so rows are grouped by timestamp length and
each group is assembled with a few numpy operations.

The output is standard protobuf (fields in number order, lengths exact); the tests decode it with
the official generated classes (foxglove-schemas-protobuf) and compare field by field.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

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
    v = values.astype(np.uint64)
    out = np.empty((v.shape[0], width), dtype=np.uint8)
    for j in range(width):
        byte = (v >> np.uint64(7 * j)) & np.uint64(0x7F)
        out[:, j] = byte | (np.uint64(0x80) if j < width - 1 else np.uint64(0))
    return out


def _varint_width(values: np.ndarray) -> np.ndarray:
    """Bytes each value needs as a varint (>= 1)."""
    v = values.astype(np.uint64)
    width = np.ones(v.shape, dtype=np.int64)
    for j in range(1, 10):
        width += v >= np.uint64(1 << (7 * j))
    return width


class Rows:
    """Builder of one group of ``n`` rows: append column blocks, then :meth:`messages`."""

    def __init__(self, n: int):
        self.n = n
        self.blocks: list[np.ndarray] = []

    @property
    def width(self) -> int:
        return sum(b.shape[1] for b in self.blocks)

    def const(self, data: bytes) -> Rows:
        if data:
            self.blocks.append(np.broadcast_to(np.frombuffer(data, dtype=np.uint8), (self.n, len(data))))
        return self

    def raw(self, block: np.ndarray) -> Rows:
        """Append a (n, w) uint8 block verbatim."""
        self.blocks.append(block)
        return self

    def double(self, field: int, values: np.ndarray) -> Rows:
        """``double`` field (wire type I64) with one value per row."""
        key = tag(field, WIRE_I64)
        block = np.empty((self.n, len(key) + 8), dtype=np.uint8)
        block[:, :len(key)] = np.frombuffer(key, dtype=np.uint8)
        block[:, len(key):] = np.ascontiguousarray(values, dtype="<f8").view(np.uint8).reshape(self.n, 8)
        self.blocks.append(block)
        return self

    def packed_doubles(self, field: int, values: np.ndarray) -> Rows:
        """``repeated double`` field (packed) with ``values.shape[1]`` values per row."""
        k = values.shape[1]
        head = tag(field, WIRE_LEN) + varint(8 * k)
        block = np.empty((self.n, len(head) + 8 * k), dtype=np.uint8)
        block[:, :len(head)] = np.frombuffer(head, dtype=np.uint8)
        block[:, len(head):] = np.ascontiguousarray(values, dtype="<f8").view(np.uint8).reshape(self.n, 8 * k)
        self.blocks.append(block)
        return self

    def small_uint(self, field: int, values: np.ndarray) -> Rows:
        """Varint field whose values are all in [0, 127] (one byte): enums, flags, bools."""
        vals = np.asarray(values)
        if vals.size and (vals.min() < 0 or vals.max() > 127):
            raise ValueError(f"field {field}: values outside [0, 127]")
        key = tag(field, WIRE_VARINT)
        block = np.empty((self.n, len(key) + 1), dtype=np.uint8)
        block[:, :len(key)] = np.frombuffer(key, dtype=np.uint8)
        block[:, len(key)] = vals.astype(np.uint8)
        self.blocks.append(block)
        return self

    def sub(self, field: int, inner: Rows) -> Rows:
        """Length-delimited sub-message field whose rows all have the same width."""
        self.const(tag(field, WIRE_LEN) + varint(inner.width))
        self.blocks.extend(inner.blocks)
        return self

    def matrix(self) -> np.ndarray:
        return np.concatenate(self.blocks, axis=1) if self.blocks else np.empty((self.n, 0), np.uint8)

    def messages(self) -> list[bytes]:
        """One ``bytes`` per row."""
        mat = np.ascontiguousarray(self.matrix())
        width = mat.shape[1]
        flat = mat.tobytes()
        return [flat[i * width:(i + 1) * width] for i in range(self.n)]


def string_field(field: int, text: str) -> bytes:
    data = text.encode("utf-8")
    return tag(field, WIRE_LEN) + varint(len(data)) + data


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
    for k in np.unique(key):
        idx = np.nonzero(key == k)[0]
        w_s, w_n = int(k) // 16, int(k) % 16
        body = np.empty((idx.size, 2 + w_s + w_n), dtype=np.uint8)
        body[:, 0] = tag(1, WIRE_VARINT)[0]
        body[:, 1:1 + w_s] = _varint_array(sec[idx], w_s)
        body[:, 1 + w_s] = tag(2, WIRE_VARINT)[0]
        body[:, 2 + w_s:] = _varint_array(nanos[idx], w_n)
        groups.append((idx, body))
    return groups


def encode_batch(ns: np.ndarray, build: Callable[[np.ndarray, np.ndarray], Rows]) -> list[bytes]:
    """Encode one message per row of a batch.

    ``build(idx, ts)`` gets the row indices of a group and their (g, w) Timestamp bodies and returns
    the :class:`Rows` of those messages; the results are put back in row order.
    """
    out: list[bytes] = [b""] * len(ns)
    for idx, ts in timestamp_groups(ns):
        for i, msg in zip(idx.tolist(), build(idx, ts).messages(), strict=True):
            out[i] = msg
    return out
