"""The metrics of one case (one place for their definitions; docs/sweeps.md repeats them for users).

Two kinds of step, and two kinds of metric:

* every **commanded** step k (the trajectory's pose at t_k = k h, whatever the FMU did with it) is
  checked against the limits with the kernel's kinematics (:func:`stewart_core.inverse_dynamics_batch`
  on the commanded inputs): leg lengths against the stroke, the U-joint singularity margin
  min_i |n_i x u_i|, the Jacobian condition number and the kernel's status flags.  A step the FMU
  discards or holds is still a step the platform was asked to make, so it counts: ``stroke_margin_m``
  goes negative when a leg is driven past an end, and ``violation`` flags the case;
* the **loads** (force, its push/pull split, RMS force, power, leg speed, and the force-speed front
  an actuator's datasheet curve is compared with) are the loads of the *valid* steps, those whose
  outputs belong to their own pose (status 0, every output finite: :func:`pipelines.record.valid_steps`).
  Outside the stroke or at a singularity the mechanism cannot be in that pose, so there is no load to
  size an actuator for; such a case is flagged, not averaged in.

:class:`CaseMetrics` accumulates both over chunks of steps (a long case never holds all its steps), in
the same order for both engines, so the kernel engine and the FMU engine give bitwise equal metrics.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

import stewart_core as sc

N_LEGS = sc.N_LEGS
#: Every kernel flag is a limit violation of the commanded motion (stroke, near-singular,
#: ill-conditioned, invalid or non-finite input).
VIOLATION_FLAGS = int(sc.Status.STROKE_LIMIT | sc.Status.NEAR_SINGULAR | sc.Status.ILL_CONDITIONED
                      | sc.Status.INVALID_INPUT | sc.Status.NON_FINITE)

#: Per-leg metric suffixes, in table order (column ``leg{i}.<suffix>``).
LEG_METRICS = ("peak_force_N", "max_push_N", "max_pull_N", "rms_force_N", "peak_power_W", "peak_speed_m_s",
               "min_length_m", "max_length_m", "stroke_use", "force_speed")
#: Per-case metrics, in table order.
CASE_METRICS = ("violation", "violating_steps", "first_violation_s", "stroke_margin_m", "singularity_margin_min",
                "jacobian_cond_max", "peak_force_max_N", "rms_force_max_N", "peak_power_max_W", "peak_speed_max_m_s",
                "stroke_use_max", "status_flags", "steps", "valid_steps", "discarded_steps", "sim_time_s")


def metric_columns() -> list[str]:
    return [*(f"leg{i + 1}.{m}" for m in LEG_METRICS for i in range(N_LEGS)), *CASE_METRICS]


#: Points a case's force-speed front keeps per leg (a row stays small in a study of 100 000 cases).
FRONT_POINTS = 16


def coarse_front(front: np.ndarray, k: int = FRONT_POINTS) -> np.ndarray:
    """At most ``k`` points of a front (by rising speed), never below it: runs of consecutive points
    are replaced by their upper corner (the run's last speed, its first -- largest -- force)."""
    if len(front) <= k:
        return front
    edges = np.linspace(0, len(front), k + 1).astype(int)
    return np.column_stack([front[edges[1:] - 1, 0], front[edges[:-1], 1]])


def force_speed_front(points: np.ndarray) -> np.ndarray:
    """The operating points (|leg rate| [m/s], |force| [N]) no other point exceeds in both, (k, 2) by
    rising speed (so falling force): the staircase an actuator's force-speed curve must lie above.
    A point is kept when its force is above that of every point at least as fast."""
    if len(points) == 0:
        return np.zeros((0, 2))
    # the fastest point (the largest force among the fastest) is on the front and is sorted first: a
    # point of smaller force is below it, so it is dropped before the sort (most of a case's points)
    speed, force = points[:, 0], points[:, 1]
    fastest = speed == speed.max()
    points = points[force >= force[fastest].max()]
    order = np.lexsort((-points[:, 1], -points[:, 0]))     # fastest first; at equal speed the larger force
    p = points[order]
    best_after = np.concatenate([[-np.inf], np.maximum.accumulate(p[:, 1])[:-1]])
    keep = p[:, 1] > best_after
    return p[keep][::-1].copy()


def singularity_margin(platform, platform_joints_m: np.ndarray) -> np.ndarray:
    """(n,) min over the legs of |n_i x u_i|, the sine of the angle between leg i and its fixed U
    axis (the kernel flags NEAR_SINGULAR below :data:`stewart_core.UJOINT_MIN_SIN`).  ``platform``:
    anything with ``base_joints_m`` and ``base_axes`` (6, 3): a PlatformParams or a case's geometry.
    ``platform_joints_m``: (..., 6, 3) [m]."""
    # |n x u| = |l x n| / |l| for the leg vector l (n is a unit vector): squared, per component
    # (np.cross and np.linalg.norm cost 40 % of a case's limits in their generic code), and the
    # square root once, of the minimum.  On a batch, in (leg, xyz, step) order: each operation then
    # runs along the steps, contiguous (the kernel's rows are 80 doubles apart)
    b = np.asarray(platform.base_joints_m, dtype=float)
    n = np.asarray(platform.base_axes, dtype=float)
    joints = np.asarray(platform_joints_m, dtype=float)
    if joints.ndim == 3:
        p = np.ascontiguousarray(joints.transpose(1, 2, 0))          # (6, 3, n)
        b, n = b[:, :, None], n[:, :, None]
        lx, ly, lz = p[:, 0] - b[:, 0], p[:, 1] - b[:, 1], p[:, 2] - b[:, 2]   # (6, n)
        nx, ny, nz = n[:, 0], n[:, 1], n[:, 2]
        leg_axis = 0
    else:
        l = joints - b
        lx, ly, lz = l[..., 0], l[..., 1], l[..., 2]
        nx, ny, nz = n[:, 0], n[:, 1], n[:, 2]
        leg_axis = -1
    cx = ly * nz - lz * ny
    cy = lz * nx - lx * nz
    cz = lx * ny - ly * nx
    return np.sqrt(np.min((cx * cx + cy * cy + cz * cz) / (lx * lx + ly * ly + lz * lz), axis=leg_axis))


class CaseMetrics:
    """Accumulates a case's metrics over consecutive chunks of steps (see the module docstring)."""

    def __init__(self, platform):
        """``platform``: the case's :class:`sweeps.design.Geometry` (or a PlatformParams)."""
        self.platform = platform
        self.stroke = (platform.stroke_min_m, platform.stroke_max_m)
        self.steps = self.valid = self.violating = 0
        self.first_violation_s = math.nan
        self.status_flags = 0
        self.peak = np.zeros(N_LEGS)
        self.sumsq = np.zeros(N_LEGS)
        self.power = np.zeros(N_LEGS)
        self.speed = np.zeros(N_LEGS)
        self.lmin = np.full(N_LEGS, np.inf)
        self.lmax = np.full(N_LEGS, -np.inf)
        self.margin_sin = np.inf
        self.cond = -np.inf
        self.push = np.zeros(N_LEGS)
        self.pull = np.zeros(N_LEGS)
        self.front: list[np.ndarray] = [np.zeros((0, 2)) for _ in range(N_LEGS)]

    def add_commanded(self, t_s: np.ndarray, kernel: sc.InverseDynamicsResult) -> None:
        """The limits of the commanded steps at ``t_s``: the kernel's result on their inputs."""
        status = np.asarray(kernel.status)
        bad = (status & VIOLATION_FLAGS) != 0
        if bad.any() and self.violating == 0:
            self.first_violation_s = float(t_s[np.argmax(bad)])
        self.violating += int(bad.sum())
        self.steps += len(t_s)
        length = kernel.leg_length_m
        finite = np.isfinite(length).all(axis=1)
        if finite.any():
            seen = np.ascontiguousarray((length if finite.all() else length[finite]).T)    # (6, n): see add_loads
            self.lmin = np.minimum(self.lmin, seen.min(axis=1))
            self.lmax = np.maximum(self.lmax, seen.max(axis=1))
        margin = singularity_margin(self.platform, kernel.platform_joints_m)
        if np.isfinite(margin).any():
            self.margin_sin = min(self.margin_sin, float(np.nanmin(margin)))
        cond = np.asarray(kernel.jacobian_cond, dtype=float)
        if len(cond):
            # a singular Jacobian is an infinite condition number, not a missing one
            self.cond = max(self.cond, float(np.max(np.where(np.isnan(cond), np.inf, cond))))

    def add_loads(self, valid: np.ndarray, force_N: np.ndarray, rate_m_s: np.ndarray, status: np.ndarray) -> None:
        """The loads of the same steps from the engine: (n, 6) actuator force [N] and leg rate [m/s],
        ``valid`` (n,) which steps have outputs of their own pose, ``status`` (n,) the engine's flags."""
        if len(status):
            self.status_flags |= int(np.bitwise_or.reduce(np.asarray(status, dtype=np.int64)))
        n_valid = int(valid.sum())
        self.valid += n_valid
        if n_valid:
            # leg-major copies, (6, n): a reduction along the steps then runs over contiguous memory
            # (over the rows of an (n, 6) view of the kernel's or the FMU's outputs it took 6x longer)
            f = np.ascontiguousarray((force_N if n_valid == len(valid) else force_N[valid]).T)
            v = np.ascontiguousarray((rate_m_s if n_valid == len(valid) else rate_m_s[valid]).T)
            # max |x| = max(max x, -min x), and the push/pull split from the same extremes (exact)
            f_max, f_min = np.max(f, axis=1), np.min(f, axis=1)
            v_max, v_min = np.max(v, axis=1), np.min(v, axis=1)
            self.peak = np.maximum(self.peak, np.maximum(f_max, -f_min))
            self.sumsq += np.sum(f * f, axis=1)
            self.power = np.maximum(self.power, np.max(np.abs(f * v), axis=1))
            self.speed = np.maximum(self.speed, np.maximum(v_max, -v_min))
            self.push = np.maximum(self.push, np.maximum(f_max, 0.0))
            self.pull = np.maximum(self.pull, np.maximum(-f_min, 0.0))
            for i in range(N_LEGS):
                points = np.column_stack([np.abs(v[i]), np.abs(f[i])])      # (|rate|, |force|)
                self.front[i] = force_speed_front(np.concatenate([self.front[i], points]))

    def result(self, step_size_s: float) -> dict[str, Any]:
        """The metric columns (:func:`metric_columns`); loads are NaN without a valid step."""
        lo, hi = self.stroke
        nan = np.full(N_LEGS, np.nan)
        have = self.valid > 0
        peak, power, speed = (x if have else nan for x in (self.peak, self.power, self.speed))
        rms = np.sqrt(self.sumsq / self.valid) if have else nan
        seen = bool(np.all(np.isfinite(self.lmin)))
        lmin, lmax = (self.lmin, self.lmax) if seen else (nan, nan)
        use = (lmax - lmin) / (hi - lo)
        push, pull = (x if have else nan for x in (self.push, self.pull))
        per_leg = {"peak_force_N": peak, "max_push_N": push, "max_pull_N": pull, "rms_force_N": rms,
                   "peak_power_W": power, "peak_speed_m_s": speed, "min_length_m": lmin, "max_length_m": lmax,
                   "stroke_use": use}
        out: dict[str, Any] = {}
        for m in LEG_METRICS:
            for i in range(N_LEGS):
                out[f"leg{i + 1}.{m}"] = (coarse_front(self.front[i]).tolist() if m == "force_speed"
                                          else float(per_leg[m][i]))
        out.update({
            "violation": self.violating > 0, "violating_steps": self.violating,
            "first_violation_s": self.first_violation_s,
            # distance to the nearer stroke end over every commanded step: < 0 is past the end
            "stroke_margin_m": float(min(np.min(lmin - lo), np.min(hi - lmax))) if seen else math.nan,
            "singularity_margin_min": self.margin_sin if math.isfinite(self.margin_sin) else math.nan,
            "jacobian_cond_max": self.cond if self.steps else math.nan,
            "peak_force_max_N": float(np.max(peak)), "rms_force_max_N": float(np.max(rms)),
            "peak_power_max_W": float(np.max(power)), "peak_speed_max_m_s": float(np.max(speed)),
            "stroke_use_max": float(np.max(use)), "status_flags": self.status_flags, "steps": self.steps,
            "valid_steps": self.valid, "discarded_steps": self.steps - self.valid,
            "sim_time_s": self.steps * step_size_s})
        return out
