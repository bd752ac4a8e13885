"""Arrow columns of a study's table, built from Python values without importing pandas.

``pyarrow.array`` asks pandas whether its argument is a pandas object, which imports pandas: 0.3 s
to start and 0.1 s to tear down, more than the payload example's whole study.  The table's
columns are of five kinds only, so they are built from their buffers (``pyarrow.Array.from_buffers``:
values, validity bitmap, offsets), which never looks at pandas.  A ``None`` is a null in every kind.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

#: The column kinds of a study's table.
KINDS = ("float64", "int64", "bool", "string", "pairs")


def arrow_type(kind: str):
    import pyarrow as pa

    return {"float64": pa.float64(), "int64": pa.int64(), "bool": pa.bool_(), "string": pa.string(),
            "pairs": pa.list_(pa.list_(pa.float64()))}[kind]


def _validity(values: list[Any]):
    """The validity bitmap (None: null) and the null count; no bitmap when nothing is null."""
    import pyarrow as pa

    valid = np.fromiter((v is not None for v in values), dtype=bool, count=len(values))
    if valid.all():
        return None, 0
    return pa.py_buffer(np.packbits(valid, bitorder="little")), int(len(values) - valid.sum())


def _offsets(lengths: np.ndarray):
    import pyarrow as pa

    return pa.py_buffer(np.concatenate([[0], np.cumsum(lengths, dtype=np.int64)]).astype(np.int32))


def column(values: list[Any], kind: str):
    """A ``pyarrow.Array`` of ``kind`` (:data:`KINDS`) holding ``values``.

    float64: numbers (NaN and inf kept); int64: whole numbers; bool; string: text (anything else
    as ``str``); pairs: a list of [a, b] number pairs (a force-speed front)."""
    import pyarrow as pa

    n = len(values)
    bitmap, nulls = _validity(values)
    if kind == "float64":
        data = np.fromiter((math.nan if v is None else v for v in values), dtype=np.float64, count=n)
        return pa.Array.from_buffers(pa.float64(), n, [bitmap, pa.py_buffer(data)], null_count=nulls)
    if kind == "int64":
        data = np.fromiter((0 if v is None else int(v) for v in values), dtype=np.int64, count=n)
        return pa.Array.from_buffers(pa.int64(), n, [bitmap, pa.py_buffer(data)], null_count=nulls)
    if kind == "bool":
        bits = np.packbits(np.fromiter((bool(v) for v in values), dtype=bool, count=n), bitorder="little")
        return pa.Array.from_buffers(pa.bool_(), n, [bitmap, pa.py_buffer(bits)], null_count=nulls)
    if kind == "string":
        encoded = [b"" if v is None else (v if isinstance(v, str) else str(v)).encode() for v in values]
        lengths = np.fromiter((len(b) for b in encoded), dtype=np.int64, count=n)
        return pa.Array.from_buffers(pa.string(), n, [bitmap, _offsets(lengths), pa.py_buffer(b"".join(encoded))],
                                     null_count=nulls)
    if kind == "pairs":
        fronts = [np.zeros((0, 2)) if v is None else np.asarray(v, dtype=np.float64).reshape(-1, 2) for v in values]
        points = np.concatenate([*fronts, np.zeros((0, 2))]).reshape(-1)
        counts = np.fromiter((len(f) for f in fronts), dtype=np.int64, count=n)
        flat = pa.Array.from_buffers(pa.float64(), len(points), [None, pa.py_buffer(np.ascontiguousarray(points))])
        pair = pa.Array.from_buffers(pa.list_(pa.float64()), int(counts.sum()),
                                     [None, _offsets(np.full(int(counts.sum()), 2))], children=[flat])
        return pa.Array.from_buffers(arrow_type("pairs"), n, [bitmap, _offsets(counts)], null_count=nulls,
                                     children=[pair])
    raise ValueError(f"unknown column kind {kind!r}; expected one of {', '.join(KINDS)}")
