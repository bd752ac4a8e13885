"""What a host adapter hands back: the host's identity (:class:`HostInfo`) and a run's raw result
(:class:`Outcome`); the matrix judges the rows with :func:`compat.scenario.evaluate`."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class HostInfo:
    name: str
    version: str
    #: every tool behind the host, name -> version / tag / commit (the report's versions table)
    tools: dict[str, str]
    #: adapter-private facts (paths of executables, ...)
    extra: dict = field(default_factory=dict)
    #: the communication step this host runs at (1 ms unless the host is too slow for it)
    step_s: float = 0.001


@dataclass
class Outcome:
    """One run as the host left it: the recorded rows (``None`` if nothing ran), whether the host
    ended the run as a success, its last message, and the time it says it reached."""
    table: dict[str, np.ndarray] | None
    host_ok: bool
    message: str
    time_reached_s: float | None = None

    @classmethod
    def failed(cls, message: str) -> Outcome:
        return cls(None, False, message)

    @classmethod
    def from_table(cls, table: dict[str, np.ndarray], host_ok: bool, message: str,
                   time_reached_s: float | None = None) -> Outcome:
        return cls(table, host_ok, message, time_reached_s)


def last_line(text: str, limit: int = 240) -> str:
    """The last non-empty line of a tool's output, shortened for a table cell."""
    lines = [ln.strip() for ln in (text or "").splitlines() if ln.strip()]
    return lines[-1][:limit] if lines else ""


def rows_to_table(names: tuple[str, ...], times: list[float], rows: list[list[float]]) -> dict[str, np.ndarray]:
    data = np.array(rows, dtype=float).reshape(-1, len(names))
    return {"time": np.array(times, dtype=float), **{n: data[:, i] for i, n in enumerate(names)}}
