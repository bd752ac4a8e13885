"""Shared memory through which the runner hands each batch to its log writers (sink_host.py).

Why: a batch of 1,000 steps is ~1.4 MB of arrays (the StepBatch and its SceneBatch).  Pickled and
sent through each writer's pipe it cost the runner ~3 us a step and each writer another copy and
unpickling; written once into shared memory it costs one copy, and the writers read it in place.

The ring is one anonymous ``MAP_SHARED`` mapping of ``SLOTS`` slots of ``SLOT_BYTES``, created in
the runner before its first log writer is forked, so every writer (a later one too) shares it; no
name, nothing left behind when the processes end.  The runner copies batch k into slot k mod
SLOTS, after every writer has acknowledged the batch that used the slot before (sink_host), and
sends the writers the layout (which array is where); a writer builds read-only numpy views on it,
valid only while it writes that batch (the sinks copy what they keep).  A batch that does not fit
into a slot goes through the pipe as before.
"""

from __future__ import annotations

import dataclasses
import mmap

import numpy as np

from .record import StepBatch
from .scene import SceneBatch

#: Slots: how many batches the runner may be ahead of the slowest writer.
SLOTS = 3
#: Bytes per slot: a batch of up to ~5,000 steps (1.4 kB a step); larger ones use the pipe.
SLOT_BYTES = 8 << 20
#: Each array starts on a cache line.
_ALIGN = 64

#: The array fields of a StepBatch (its ``messages`` list goes with the layout) and of a SceneBatch.
_STEP_ARRAYS = tuple(f.name for f in dataclasses.fields(StepBatch) if f.name != "messages")
_SCENE_ARRAYS = tuple(f.name for f in dataclasses.fields(SceneBatch))

#: Where one array of a batch is: (owner "step" or "scene", field, dtype, shape, byte offset).
Layout = list[tuple[str, str, str, tuple[int, ...], int]]


class BatchRing:
    """The shared slots (see the module docstring)."""

    def __init__(self, slots: int | None = None, slot_bytes: int | None = None):
        self.slots = SLOTS if slots is None else slots
        self.slot_bytes = SLOT_BYTES if slot_bytes is None else slot_bytes
        self.buf = mmap.mmap(-1, self.slots * self.slot_bytes, flags=mmap.MAP_SHARED,
                             prot=mmap.PROT_READ | mmap.PROT_WRITE)

    def put(self, slot: int, batch: StepBatch, scene: SceneBatch) -> Layout | None:
        """Copy the arrays of ``batch`` and ``scene`` into ``slot``; their layout, or None if they
        do not fit (nothing is copied then)."""
        arrays = [("step", name, np.asarray(getattr(batch, name))) for name in _STEP_ARRAYS]
        arrays += [("scene", name, np.asarray(getattr(scene, name))) for name in _SCENE_ARRAYS]
        if sum(_aligned(a.nbytes) for _, _, a in arrays) > self.slot_bytes:
            return None
        layout: Layout = []
        offset = slot * self.slot_bytes
        for owner, name, a in arrays:
            np.ndarray(a.shape, a.dtype, buffer=self.buf, offset=offset)[...] = a
            layout.append((owner, name, a.dtype.str, a.shape, offset))
            offset += _aligned(a.nbytes)
        return layout

    def take(self, layout: Layout, messages: list[tuple[int, str]]) -> tuple[StepBatch, SceneBatch]:
        """Read-only views of a batch that :meth:`put` copied (valid until its slot is reused)."""
        fields: dict[str, dict[str, np.ndarray]] = {"step": {}, "scene": {}}
        for owner, name, dtype, shape, offset in layout:
            view = np.ndarray(shape, np.dtype(dtype), buffer=self.buf, offset=offset)
            view.flags.writeable = False
            fields[owner][name] = view
        return StepBatch(**fields["step"], messages=messages), SceneBatch(**fields["scene"])


def _aligned(n: int) -> int:
    return -(-n // _ALIGN) * _ALIGN
