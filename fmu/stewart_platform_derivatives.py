"""Estimate pose velocity and acceleration from the pose at past communication points.

Used by the FMU when ``estimate_derivatives`` is true.  With the current point (t0, q0) and the two
previous accepted points (t1, q1), (t2, q2), h1 = t0 - t1 > 0, h2 = t1 - t2 > 0, the estimates are
the derivatives at t0 of the quadratic through the three points (variable-step backward
differences):

    q'(t0)  ~ q0 (2 h1 + h2) / (h1 (h1 + h2)) - q1 (h1 + h2) / (h1 h2) + q2 h1 / (h2 (h1 + h2))
    q''(t0) ~ 2 [q0 / (h1 (h1 + h2)) - q1 / (h1 h2) + q2 / (h2 (h1 + h2))]

Lag: q' is second-order accurate at t0 (no first-order lag); q'' is first-order accurate and is
effectively the acceleration at t0 - (2 h1 + h2) / 3, i.e. it lags by one step for a constant step.
With only two points q' is the first backward difference (lag h1 / 2) and q'' = 0; with one point
both are 0.  Units follow the pose: m, rad -> m/s, rad/s -> m/s2, rad/s2.

Pure Python on tuples: the FMU calls this once per evaluation and numpy's per-call overhead would
dominate for six components.
"""

from __future__ import annotations

_ZERO6 = (0.0,) * 6


def estimate(t0: float, q0: tuple[float, ...], history: list[tuple[float, tuple[float, ...]]]
             ) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """(pose_dot, pose_ddot) at time t0 [s] for pose q0, given ``history`` = accepted earlier points
    ``(t, pose)`` in increasing time, all strictly before t0 (only the last two are used)."""
    if not history:
        return _ZERO6, _ZERO6
    t1, q1 = history[-1]
    h1 = t0 - t1
    if len(history) == 1:
        return tuple((a - b) / h1 for a, b in zip(q0, q1, strict=True)), _ZERO6
    t2, q2 = history[-2]
    h2 = t1 - t2
    s = h1 + h2
    c0, c1, c2 = (2.0 * h1 + h2) / (h1 * s), s / (h1 * h2), h1 / (h2 * s)
    d0, d1, d2 = 2.0 / (h1 * s), 2.0 / (h1 * h2), 2.0 / (h2 * s)
    vel = tuple(c0 * a - c1 * b + c2 * c for a, b, c in zip(q0, q1, q2, strict=True))
    acc = tuple(d0 * a - d1 * b + d2 * c for a, b, c in zip(q0, q1, q2, strict=True))
    return vel, acc


def push(history: list[tuple[float, tuple[float, ...]]], t: float, q: tuple[float, ...]) -> None:
    """Record the accepted point (t, q) in place, keeping the last three points (two for the
    estimate, one more so that a repeated step can roll the newest back).  A point at the time of
    the last entry replaces it."""
    if history and history[-1][0] == t:
        history[-1] = (t, q)
    else:
        history.append((t, q))
        del history[:-3]
