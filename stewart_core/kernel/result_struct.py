"""The memory layout of the kernel's ``sk_result``, computed from :data:`stewart_core.results.RESULT_FIELDS`.

``python -m stewart_core.kernel.layout`` writes the struct with exactly these members (padding
included) into ``sk_result_layout.h``; :mod:`stewart_core.kernel` reads the kernel's output buffer
at these offsets and refuses an extension whose compiled ``offsetof``/``sizeof`` (its
``RESULT_FIELDS``) differ.  ``tests/test_results_layout.py`` compiles the generated struct and
compares the C compiler's offsets with these.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from ..results import RESULT_FIELDS, ResultField

#: C type and size [bytes] of each ResultField dtype.
_C_TYPES = {"float64": ("double", 8), "int32": ("int32_t", 4)}


class ResultMember(NamedTuple):
    """One field of ``sk_result`` where the compiled struct has it (``field`` None: padding)."""

    name: str
    field: ResultField | None
    ctype: str
    count: int        # elements (doubles or int32s)
    offset: int       # bytes from the start of the struct


def result_members(fields: tuple[ResultField, ...]) -> tuple[tuple[ResultMember, ...], int]:
    """The members in table order with explicit padding, and sizeof(sk_result).

    Every member lies at a multiple of its element size (so no compiler adds padding of its own);
    a field of 3-vectors also at a multiple of one row (3 doubles) from the start, so that the C
    binding views it as whole rows of the buffer reshaped to (-1, 3) (one numpy call per field,
    see _kernelmodule.c).  The padding members are named ``padding<k>_`` and are always 0 (the
    kernel zeroes them: SK_RESULT_ZERO_PADDING), so that a result's bytes are reproducible."""
    members: list[ResultMember] = []
    offset = 0

    def pad_to(multiple: int) -> None:
        nonlocal offset
        gap = -offset % multiple
        if gap:
            members.append(ResultMember(f"padding{sum(m.field is None for m in members)}_", None, "int32_t",
                                        gap // 4, offset))
            offset += gap

    for f in fields:
        if f.dtype not in _C_TYPES:
            raise ValueError(f"result field {f.name}: dtype must be one of {sorted(_C_TYPES)}, got {f.dtype!r}")
        if f.dtype != "float64" and f.shape:
            raise ValueError(f"result field {f.name}: an {f.dtype} field must be a scalar (the kernel's buffer "
                             "is read as float64 rows)")
        ctype, size = _C_TYPES[f.dtype]
        pad_to(size * (f.components if f.per_leg else 1))
        members.append(ResultMember(f.name, f, ctype, math.prod(f.shape), offset))
        offset += size * math.prod(f.shape)
    pad_to(8)  # the struct's alignment (doubles): sk_result arrays are back to back
    return tuple(members), offset


RESULT_MEMBERS, RESULT_BYTES = result_members(RESULT_FIELDS)
#: name -> (byte offset, dtype, shape for one pose) of every result field.
RESULT_LAYOUT: dict[str, tuple[int, str, tuple[int, ...]]] = {
    m.name: (m.offset, m.field.dtype, m.field.shape) for m in RESULT_MEMBERS if m.field is not None}
