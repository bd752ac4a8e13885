"""Events of single legs: each leg as it leaves its stroke and as it comes back, for both logs.

The FMU's status events (record.EventDetector) come at a change of the *platform's* status, and
their text names the legs out of stroke at that step only: a leg that leaves later, while the
status stays "stroke limit", is in no event.  These events follow each leg of the *commanded*
pose (scene.SceneBatch.leg_length) against the stroke in effect at its step (a stroke changed
mid-run moves the limits, as for the summary's leg events), so every leg is named when it leaves
and when it re-enters.  Legs are numbered 1..6, as the FMU's variables (``leg_length[1]``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .record import StepBatch
from .scene import N_LEGS, SceneBatch


@dataclass(frozen=True)
class LegStrokeEvent:
    """Leg ``leg`` (1..6) left (``leaves``) or re-entered its stroke [lo, hi] at step ``step``
    (sim time ``t`` [s]), its commanded length then ``length_m`` [m]."""

    t: float
    step: int
    leg: int
    leaves: bool
    length_m: float
    stroke_m: tuple[float, float]

    #: the Log message's ``name`` in run.mcap's /events
    origin = "stewart.legs"

    @property
    def level(self) -> str:
        """WARN when the leg leaves the stroke, INFO when it is back."""
        return "WARN" if self.leaves else "INFO"

    @property
    def text(self) -> str:
        lo, hi = self.stroke_m
        if not self.leaves:
            return (f"t = {self.t:.4f} s: leg {self.leg} back in the stroke (commanded length {self.length_m:.4f} m "
                    f"in [{lo:g}, {hi:g}] m)")
        side, limit = ("<", lo) if self.length_m < lo else (">", hi)
        return (f"t = {self.t:.4f} s: leg {self.leg} leaves the stroke (commanded length {self.length_m:.4f} m "
                f"{side} {limit:g} m)")

    def as_dict(self) -> dict:
        return {"t_s": self.t, "step": self.step, "leg": self.leg, "leaves": self.leaves,
                "length_m": self.length_m, "stroke_m": list(self.stroke_m)}


class LegStrokeDetector:
    """Turns each leg's commanded length into :class:`LegStrokeEvent` s, carrying state across
    batches (a leg out of stroke at the end of one batch and in at the start of the next is one
    event, at the step it comes back)."""

    def __init__(self) -> None:
        self._out = np.zeros(N_LEGS, dtype=bool)

    def detect(self, batch: StepBatch, scene: SceneBatch, stroke_m: tuple[float, float]) -> list[LegStrokeEvent]:
        """The events of ``batch`` (``scene`` its drawing), with ``stroke_m`` = (lo, hi) [m] in effect."""
        if batch.n == 0:
            return []
        lo, hi = stroke_m
        out = (scene.leg_length < lo) | (scene.leg_length > hi)
        prev = np.vstack([self._out[None], out[:-1]])
        self._out = out[-1].copy()
        rows, legs = np.nonzero(out != prev)          # row-major: in step order, then by leg
        return [LegStrokeEvent(float(batch.t[k]), int(batch.step[k]), int(i) + 1, bool(out[k, i]),
                               float(scene.leg_length[k, i]), (float(lo), float(hi)))
                for k, i in zip(rows, legs, strict=True)]
