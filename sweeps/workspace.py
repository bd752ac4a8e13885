"""Workspace mode (no FMU): the batch kernel over a grid of poses with velocity/acceleration envelopes.

A workspace file (format: ``docs/sweeps.md``)::

    [workspace]
    name = "reference"
    platform = "reference"            # built-in name or a platform TOML (relative to this file)
    variant = "full"
    origin = "home"                   # grid values are offsets from the home pose ("zero": absolute)
    poses_per_task = 2000             # poses per Dask task

    [workspace.grid]                  # per axis a fixed value or {from, to, num}; [m] and [rad] ("10deg" ok)
    x = { from = -0.1, to = 0.1, num = 21 }
    y = { from = -0.1, to = 0.1, num = 21 }
    yaw = { from = "-10deg", to = "10deg", num = 3 }

    [workspace.envelope]              # |pose_dot_j| <= velocity_j, |pose_ddot_j| <= acceleration_j
    velocity = [0.2, 0.2, 0.2, 0.5, 0.5, 0.5]          # [m/s, rad/s]
    acceleration = [2.0, 2.0, 2.0, 5.0, 5.0, 5.0]      # [m/s^2, rad/s^2]
    velocity_points = "exact"         # the exact worst case over the box; "axes", "corners": sampled

Per pose, what the actuators must deliver inside the envelope.  The inverse dynamics are affine in
pose_ddot, with a coefficient that depends on the pose alone: in eqs 25-38 the accelerations (X'', the
platform's alpha from the Euler-angle rates, L'' and the legs' angular accelerations) enter linearly,
multiplied by masses, inertias and geometry; velocities enter only the remainder (Coriolis and
centripetal terms, friction).  So F_i(q, qd, qdd) = F_i(q, qd, 0) + sum_j qdd_j D_ij(q), and the
largest |F_i| over the box |pose_ddot_j| <= a_j is exactly

    |F_i(q, qd, 0)| + sum_j |F_i(q, 0, a_j e_j) - F_i(q, 0, 0)|          (e_j: unit vector of axis j)

The remainder F_i(q, qd, 0) is exactly quadratic in qd (products of two rates, plus viscous friction,
linear), so with ``velocity_points = "exact"`` it is identified from 1 + 2d + d(d-1)/2 evaluations and
maximised over the velocity box face by face (:func:`quadratic_extremes`, :func:`evaluate_poses_exact`);
``axes`` and ``corners`` sample the velocities instead (:func:`evaluate_poses`: lower bounds).

Maps (per pose): ``required_force_N`` per leg (the worst case above), ``required_speed_m_s``,
``required_power_W`` and ``power_bound_W`` (docs/sweeps.md), ``stroke_excursion`` = max_i |l_i - l_mid| / (half the
stroke) (0 at mid-stroke, 1 at an end, > 1 outside), ``singularity_margin`` = min_i |n_i x u_i| (the
kernel flags NEAR_SINGULAR below :data:`stewart_core.UJOINT_MIN_SIN`), and ``jacobian_cond``, the
1-norm condition number of the scaled Jacobian (ILL_CONDITIONED above
:data:`stewart_core.JACOBIAN_MAX_COND`).
"""

from __future__ import annotations

import itertools
import math
import sys
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

import stewart_core as sc
from pipelines.tuning import VARIANT_NAMES as VARIANTS

from .design import SweepError, read_toml, resolve_platform
from .metrics import singularity_margin

AXES = sc.vocabulary.POSE_AXES
AXIS_UNITS = sc.vocabulary.POSE_UNITS
N_LEGS = sc.N_LEGS
#: Kernel evaluations below which a grid without --scheduler/--workers is mapped in the command's process.
IN_PROCESS_EVALUATIONS = 300_000
#: Flags that make a pose unusable (the FMU would discard it).
INFEASIBLE = int(sc.Status.STROKE_LIMIT | sc.Status.NEAR_SINGULAR | sc.Status.ILL_CONDITIONED | sc.Status.NON_FINITE)
VELOCITY_POINTS = ("exact", "axes", "corners")
_KEYS = {"name", "platform", "variant", "origin", "poses_per_task", "grid", "envelope", "f_ext", "m_ext"}
MAX_POSES = 5_000_000


@dataclass
class Workspace:
    """A parsed workspace file: the grid (levels per axis), the envelope, the platform."""

    path: Path
    name: str
    platform: str
    params: dict[str, float]       # flat parameters (stewart_core.flatten_params)
    variant: str
    levels: tuple[np.ndarray, ...]  # per axis, absolute pose values [m, rad]
    velocity: np.ndarray           # (6,) envelope |pose_dot| [m/s, rad/s]
    acceleration: np.ndarray       # (6,) envelope |pose_ddot| [m/s^2, rad/s^2]
    velocity_points: str
    poses_per_task: int
    f_ext: np.ndarray
    m_ext: np.ndarray

    @property
    def n_poses(self) -> int:
        return math.prod(len(lv) for lv in self.levels)

    @property
    def n_motions(self) -> int:
        """Kernel evaluations per pose."""
        if self.velocity_points == "exact":
            return len(quadratic_probes(self.velocity)[1]) + 6
        return len(velocity_set(self.velocity, self.velocity_points)) + 1 + 6

    @property
    def n_tasks(self) -> int:
        return -(-self.n_poses // self.poses_per_task)

    def poses(self) -> np.ndarray:
        """(n_poses, 6) the grid, C order over the axes x, y, z, roll, pitch, yaw."""
        mesh = np.meshgrid(*self.levels, indexing="ij")
        return np.stack([m.ravel() for m in mesh], axis=1)


def _angle_or_number(value: Any, where: str) -> float:
    """A number, or for convenience a string with a ``deg`` suffix (converted to rad)."""
    if isinstance(value, str) and value.strip().lower().endswith("deg"):
        try:
            return math.radians(float(value.strip()[:-3]))
        except ValueError:
            raise SweepError(f"{where} = {value!r}: not a number of degrees") from None
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise SweepError(f"{where} = {value!r}: expected a finite number (or a string like \"10deg\")")
    return float(value)


def _six(value: Any, where: str, positive: bool = False) -> np.ndarray:
    if not isinstance(value, list) or len(value) != 6:
        raise SweepError(f"{where} = {value!r}: expected 6 numbers ({', '.join(AXES)})")
    out = np.array([_angle_or_number(v, f"{where}[{AXES[i]}]") for i, v in enumerate(value)])
    if positive and np.any(out < 0):
        raise SweepError(f"{where} = {value!r}: envelope bounds must be >= 0")
    return out


def load_workspace(path: str | Path) -> Workspace:
    """Parse and validate a workspace file (the ``[workspace]`` table).  Raises :class:`SweepError`."""
    path = Path(path)
    doc = read_toml(path, "workspace")
    where = f"{path}: workspace"
    table = doc.get("workspace")
    if not isinstance(table, dict):
        raise SweepError(f"{path}: no [workspace] table (a workspace file needs [workspace] and [workspace.grid])")
    bad = set(table) - _KEYS
    if bad:
        raise SweepError(f"{where}: unknown key {sorted(bad)[0]!r} (keys: {', '.join(sorted(_KEYS))})")
    platform = resolve_platform(table.get("platform", "reference"), path.parent, f"{where}.platform")
    from pipelines.run_inputs import load_platform

    try:
        params = load_platform(platform)
    except sc.ParameterError as exc:
        raise SweepError(f"{where}.platform: {exc}") from None
    variant = table.get("variant", "full")
    if variant not in VARIANTS:
        raise SweepError(f"{where}.variant: unknown variant {variant!r} (choose from {', '.join(VARIANTS)})")
    origin = table.get("origin", "home")
    if origin not in ("home", "zero"):
        raise SweepError(f"{where}.origin = {origin!r}: expected \"home\" or \"zero\"")
    per_task = table.get("poses_per_task", 2000)
    if isinstance(per_task, bool) or not isinstance(per_task, int) or per_task < 1:
        raise SweepError(f"{where}.poses_per_task = {per_task!r}: expected an integer >= 1")
    grid = table.get("grid", {})
    if not isinstance(grid, dict):
        raise SweepError(f"{where}.grid = {grid!r}: expected a table [workspace.grid]")
    unknown = set(grid) - set(AXES)
    if unknown:
        raise SweepError(f"{where}.grid: unknown axis {sorted(unknown)[0]!r} (axes: {', '.join(AXES)})")
    base = params.home_pose if origin == "home" else np.zeros(6)
    levels = []
    for j, axis in enumerate(AXES):
        spec = grid.get(axis, 0.0)
        label = f"{where}.grid.{axis}"
        if isinstance(spec, dict):
            if set(spec) != {"from", "to", "num"}:
                raise SweepError(f"{label} = {spec!r}: expected {{from, to, num}} or a number")
            lo, hi = (_angle_or_number(spec[k], f"{label}.{k}") for k in ("from", "to"))
            num = spec["num"]
            if isinstance(num, bool) or not isinstance(num, int) or num < 1:
                raise SweepError(f"{label}.num = {num!r}: expected an integer >= 1")
            if num > 1 and not lo < hi:
                raise SweepError(f"{label}: empty range from {lo} to {hi} (need from < to)")
            values = np.linspace(lo, hi, num)
        else:
            values = np.array([_angle_or_number(spec, label)])
        levels.append(base[j] + values)
    n = math.prod(len(lv) for lv in levels)
    if n > MAX_POSES:
        raise SweepError(f"{where}.grid: {n} poses (more than {MAX_POSES}); use fewer points")
    env = table.get("envelope", {})
    if not isinstance(env, dict):
        raise SweepError(f"{where}.envelope = {env!r}: expected a table [workspace.envelope]")
    bad = set(env) - {"velocity", "acceleration", "velocity_points"}
    if bad:
        raise SweepError(f"{where}.envelope: unknown key {sorted(bad)[0]!r} "
                         "(keys: velocity, acceleration, velocity_points)")
    velocity = _six(env.get("velocity", [0.0] * 6), f"{where}.envelope.velocity", positive=True)
    acceleration = _six(env.get("acceleration", [0.0] * 6), f"{where}.envelope.acceleration", positive=True)
    vpoints = env.get("velocity_points", "exact")
    if vpoints not in VELOCITY_POINTS:
        raise SweepError(f"{where}.envelope.velocity_points = {vpoints!r}: choose from {', '.join(VELOCITY_POINTS)}")
    loads = []
    for key in ("f_ext", "m_ext"):
        v = table.get(key, [0.0, 0.0, 0.0])
        if not isinstance(v, list) or len(v) != 3:
            raise SweepError(f"{where}.{key} = {v!r}: expected 3 numbers")
        loads.append(np.array([_angle_or_number(x, f"{where}.{key}") for x in v]))
    name = str(table.get("name", path.stem))
    return Workspace(path.resolve(), name, platform, sc.flatten_params(params), variant, tuple(levels), velocity,
                     acceleration, vpoints, per_task, loads[0], loads[1])


def quadratic_probes(velocity: np.ndarray) -> tuple[list[int], np.ndarray]:
    """The active axes (v_j > 0) and the pose_dot rows that identify the force's quadratic in the
    scaled velocity y = pose_dot / v on them: 0, +-e_j and e_j + e_k (j < k), 1 + 2d + d(d-1)/2 rows."""
    active = [j for j in range(6) if velocity[j] > 0.0]
    rows = [np.zeros(6)]
    for j in active:
        for s in (1.0, -1.0):
            v = np.zeros(6)
            v[j] = s * velocity[j]
            rows.append(v)
    for a, b in itertools.combinations(active, 2):
        v = np.zeros(6)
        v[a], v[b] = velocity[a], velocity[b]
        rows.append(v)
    return active, np.array(rows)


def _face_candidates(d: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """For each face of the cube [-1, 1]^d: (free axes, the fixed axes' values (2^(d-k), d-k))."""
    out = []
    for free in itertools.product((False, True), repeat=d):
        free_idx = np.array([j for j in range(d) if free[j]], dtype=int)
        n_fixed = d - len(free_idx)
        values = np.array(list(itertools.product((-1.0, 1.0), repeat=n_fixed)), dtype=float)
        out.append((free_idx, values.reshape(len(values), n_fixed)))
    return out


def corner_values(c: np.ndarray, b: np.ndarray, Q: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """f(y) = c + b.y + y'Qy of M quadratics at the P points Y (P, d): (M, P)."""
    M, d = b.shape
    outer = (Y[:, :, None] * Y[:, None, :]).reshape(len(Y), d * d)
    # einsum, not a matrix product: BLAS blocks by the number of rows, and a pose's numbers must not
    # depend on how many poses share its task
    return c[:, None] + np.einsum("md,pd->mp", b, Y) + np.einsum("mk,pk->mp", Q.reshape(M, d * d), outer)


def quadratic_extremes(c: np.ndarray, b: np.ndarray, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact max and min of f(y) = c + b.y + y'Qy over the cube y in [-1, 1]^d, for M quadratics at once.

    c (M,), b (M, d), Q (M, d, d) symmetric.  A continuous function on a cube takes its extremes at a
    point of some face (a vertex, an edge, ..., the interior) where its restriction to that face is
    stationary; on the face with free axes S and the others at +-1 that point solves
    2 Q_SS y_S = -(b_S + 2 Q_SF y_F).  The candidates inside the cube are evaluated; the best is the
    exact extreme.  Two facts keep this cheap and exact:

    * along an axis j with Q_jj >= 0, f is convex, so moving y_j to an end never lowers it: some
      maximiser has every such axis at +-1, and only faces whose free axes all have Q_jj < 0 are
      searched for the max (Q_jj > 0 for the min);
    * at a stationary point y_j is free only if b_j + 2 (Q y)_j = 0, impossible in the cube when
      |b_j| > 2 sum_k |Q_jk|: such an axis is never free (at a pose the velocity terms are small
      against the linear ones, so most faces go);
    * a face whose Q_SS is singular is skipped without loss: at an extreme inside it the gradient
      vanishes, so f is constant along Q_SS's null direction and the same value lies on the face's
      boundary.
    """
    M, d = b.shape
    hi, lo = c.copy(), c.copy()
    diag = np.diagonal(Q, axis1=1, axis2=2)                                # (M, d)
    # y_j can be free at a stationary point in the cube only if b_j + 2 (Q y)_j = 0 for some |y| <= 1
    possible = np.abs(b) <= 2.0 * np.sum(np.abs(Q), axis=2) * (1.0 + 1e-9)
    up, down = possible & (diag < 0.0), possible & (diag > 0.0)
    for free, fixed_values in _face_candidates(d):
        for_max = np.all(up[:, free], axis=1)
        for_min = np.all(down[:, free], axis=1)
        rows = np.nonzero(for_max | for_min)[0]
        if not len(rows):
            continue
        if not len(free):      # the vertices, for every row: one matrix product
            f = corner_values(c, b, Q, fixed_values)
            hi, lo = np.maximum(hi, f.max(axis=1)), np.minimum(lo, f.min(axis=1))
            continue
        cm, bm, Qm = c[rows], b[rows], Q[rows]
        fixed = np.array([j for j in range(d) if j not in set(free.tolist())], dtype=int)
        m, P = len(rows), len(fixed_values)
        y = np.zeros((m, P, d))
        y[:, :, fixed] = fixed_values[None, :, :]
        ok = np.ones((m, P), dtype=bool)
        if len(free):
            Qss = Qm[:, free[:, None], free[None, :]]                      # (m, k, k)
            Qsf = Qm[:, free[:, None], fixed[None, :]]                     # (m, k, d-k)
            rhs = -(bm[:, None, free] / 2.0 + y[:, :, fixed] @ Qsf.transpose(0, 2, 1))    # (m, P, k)
            scale = np.max(np.abs(Qss), axis=(1, 2))
            det = np.linalg.det(Qss / np.where(scale > 0, scale, 1.0)[:, None, None])
            regular = np.abs(det) > 1e-12
            inv = np.linalg.inv(np.where(regular[:, None, None], Qss, np.eye(len(free))[None]))
            ys = rhs @ inv.transpose(0, 2, 1)                              # (m, P, k)
            ok = regular[:, None] & np.all(np.abs(ys) <= 1.0 + 1e-12, axis=2)
            y[:, :, free] = np.clip(ys, -1.0, 1.0)
        f = cm[:, None] + np.sum(y * (bm[:, None, :] + y @ Qm), axis=2)
        best_hi = np.max(np.where(ok, f, -np.inf), axis=1)
        best_lo = np.min(np.where(ok, f, np.inf), axis=1)
        hi[rows] = np.where(for_max[rows], np.maximum(hi[rows], best_hi), hi[rows])
        lo[rows] = np.where(for_min[rows], np.minimum(lo[rows], best_lo), lo[rows])
    return hi, lo


def velocity_set(velocity: np.ndarray, points: str) -> np.ndarray:
    """The pose_dot values the envelope is evaluated at, (V, 6): zero and +-v_j on each axis alone
    (``axes``), or every sign combination of the nonzero bounds (``corners``, zero included)."""
    active = [j for j in range(6) if velocity[j] > 0.0]
    out = [np.zeros(6)]
    if points == "axes":
        for j in active:
            for s in (1.0, -1.0):
                v = np.zeros(6)
                v[j] = s * velocity[j]
                out.append(v)
    else:
        for signs in itertools.product((1.0, -1.0), repeat=len(active)):
            v = np.zeros(6)
            v[active] = np.array(signs) * velocity[active]
            out.append(v)
    return np.array(out)


# --------------------------------------------------------------------------------------------
# one task

_PARAMS_CACHE: dict[int, sc.PlatformParams] = {}


def _params(flat: dict[str, float]) -> sc.PlatformParams:
    key = hash(tuple(sorted(flat.items())))
    p = _PARAMS_CACHE.get(key)
    if p is None:
        p = _PARAMS_CACHE[key] = sc.unflatten_params(flat, name="workspace")
    return p


def evaluate_poses(flat: dict[str, float], variant: str, poses: np.ndarray, velocity_points: np.ndarray,
                   acceleration: np.ndarray, f_ext: np.ndarray, m_ext: np.ndarray) -> dict[str, np.ndarray]:
    """The workspace quantities of ``poses`` (m, 6) (one Dask task): see the module docstring.

    Returns arrays with a leading axis m: required_force_N (m, 6), required_power_W (m, 6),
    leg_length_m (m, 6), stroke_excursion, singularity_margin, jacobian_cond, status (m,).
    """
    params = _params(flat)
    m, V = len(poses), len(velocity_points)
    # per pose: the V velocity points at zero acceleration, then zero velocity with pose_ddot = 0
    # and a_j e_j (the acceleration response, which depends on the pose only)
    S = V + 1 + 6
    qd_rows = np.vstack([velocity_points, np.zeros((7, 6))])
    qdd_rows = np.vstack([np.zeros((V + 1, 6)), np.diag(acceleration)])
    q = np.repeat(poses, S, axis=0)
    qd = np.tile(qd_rows, (m, 1))
    qdd = np.tile(qdd_rows, (m, 1))
    r = sc.inverse_dynamics_batch(params, q, qd, qdd, f_ext, m_ext, variant=variant)
    F = r.actuator_force_N.reshape(m, S, N_LEGS)
    F_v = F[:, :V, :]                                              # (m, V, legs) at pose_ddot = 0
    dF = F[:, V + 1:, :] - F[:, V:V + 1, :]                        # (m, 6 axes, legs): a_j dF/dqdd_j
    fmax = np.abs(F_v) + np.sum(np.abs(dF), axis=1)[:, None, :]    # max over the acceleration box
    rate = r.leg_rate_m_s.reshape(m, S, N_LEGS)[:, :V, :]
    out = _pose_quantities(params, r, slice(0, None, S), m, S)
    force = fmax.max(axis=1)
    speed = np.abs(rate).max(axis=1)
    out.update({"required_force_N": force, "required_power_W": (fmax * np.abs(rate)).max(axis=1),
                "required_speed_m_s": speed, "power_bound_W": force * speed})
    return out


def evaluate_poses_exact(flat: dict[str, float], variant: str, poses: np.ndarray, velocity: np.ndarray,
                         acceleration: np.ndarray, f_ext: np.ndarray, m_ext: np.ndarray) -> dict[str, np.ndarray]:
    """The workspace quantities of ``poses`` (m, 6) over the whole envelope box (``velocity_points =
    "exact"``, one Dask task).

    At a pose q, with pose_ddot = 0 the actuator force is exactly quadratic in pose_dot (velocities
    enter the dynamics through products of two rates -- Coriolis, centripetal, the Euler-angle rate
    terms -- and linearly through viscous friction), and the acceleration adds A(q) pose_ddot.  So in
    the scaled velocity y = pose_dot / v in [-1, 1]^d (the d axes with v_j > 0),
    F_i = c_i + b_i.y + y'Q_i y + A_i pose_ddot, identified from 1 + 2d + d(d-1)/2 kernel evaluations
    (0, +-e_j, e_j + e_k: exact up to rounding), and

    * ``required_force_N`` = max over the box of |F_i| = max(max_y f_i, -min_y f_i) + sum_j |A_ij| a_j,
      the first term exact by :func:`quadratic_extremes`, the second exact because F is affine in
      pose_ddot (corners of the acceleration box);
    * ``required_speed_m_s`` = max |dl_i/dt| = sum_j |dl_i/dt(e_j)| (the leg rate is linear in pose_dot);
    * ``required_power_W`` = max over the velocity box's corners of (|f_i(y)| + sum_j |A_ij| a_j) |dl_i/dt(y)|:
      a power the envelope really asks for (a lower bound of the peak power), and
      ``power_bound_W`` = required force x required speed, an upper bound of it.
    """
    params = _params(flat)
    active, qd_rows = quadratic_probes(velocity)
    d, R = len(active), len(qd_rows)
    m = len(poses)
    S = R + 6
    qd_all = np.vstack([qd_rows, np.zeros((6, 6))])
    qdd_all = np.vstack([np.zeros((R, 6)), np.diag(acceleration)])
    r = sc.inverse_dynamics_batch(params, np.repeat(poses, S, axis=0), np.tile(qd_all, (m, 1)),
                                  np.tile(qdd_all, (m, 1)), f_ext, m_ext, variant=variant)
    F = r.actuator_force_N.reshape(m, S, N_LEGS).transpose(0, 2, 1).reshape(m * N_LEGS, S)   # (M, S)
    rate = r.leg_rate_m_s.reshape(m, S, N_LEGS).transpose(0, 2, 1).reshape(m * N_LEGS, S)
    c = F[:, 0]
    plus, minus = F[:, 1:1 + 2 * d:2], F[:, 2:2 + 2 * d:2]                 # (M, d) at +e_j, -e_j
    b = (plus - minus) / 2.0
    Q = np.zeros((len(c), d, d))
    idx = np.arange(d)
    Q[:, idx, idx] = (plus + minus) / 2.0 - c[:, None]
    for k, (j, l) in enumerate(itertools.combinations(range(d), 2)):
        Q[:, j, l] = Q[:, l, j] = (F[:, 1 + 2 * d + k] - c - b[:, j] - b[:, l] - Q[:, j, j] - Q[:, l, l]) / 2.0
    accel = np.sum(np.abs(F[:, R:] - c[:, None]), axis=1)                 # sum_j |A_ij| a_j
    if d:
        hi, lo = quadratic_extremes(c, b, Q)
    else:
        hi = lo = c
    force = np.maximum(hi, -lo) + accel
    r_lin = (rate[:, 1:1 + 2 * d:2] - rate[:, 2:2 + 2 * d:2]) / 2.0       # (M, d): dl/dt at e_j
    speed = np.sum(np.abs(r_lin), axis=1)
    corners = np.array(list(itertools.product((-1.0, 1.0), repeat=d)), dtype=float).reshape(2 ** d, d)
    power = np.max((np.abs(corner_values(c, b, Q, corners)) + accel[:, None])
                   * np.abs(np.einsum("md,pd->mp", r_lin, corners)), axis=1)
    first = slice(0, None, S)                            # one sample per pose: pose-only quantities
    out = _pose_quantities(params, r, first, m, S)
    shape = (m, N_LEGS)
    out.update({"required_force_N": force.reshape(shape), "required_speed_m_s": speed.reshape(shape),
                "required_power_W": power.reshape(shape), "power_bound_W": (force * speed).reshape(shape)})
    return out


def _pose_quantities(params: sc.PlatformParams, r: sc.InverseDynamicsResult, first: slice, m: int,
                     S: int) -> dict[str, np.ndarray]:
    """Leg lengths, stroke excursion, singularity margin, condition number and status per pose (of
    the evaluations ``first``, one per pose; the status ORed over a pose's ``S`` evaluations)."""
    length = r.leg_length_m[first]
    margin = singularity_margin(params, r.platform_joints_m[first])     # the study's definition, once
    lo, hi = params.stroke_min_m, params.stroke_max_m
    use = np.max(np.abs(length - 0.5 * (lo + hi)), axis=1) / (0.5 * (hi - lo))
    status = np.bitwise_or.reduce(np.asarray(r.status).reshape(m, S), axis=1)
    return {"leg_length_m": length, "stroke_excursion": use, "singularity_margin": margin,
            "jacobian_cond": np.asarray(r.jacobian_cond)[first], "status": status.astype(np.int64)}


# --------------------------------------------------------------------------------------------
# the whole grid on Dask


@dataclass
class WorkspaceResult:
    poses: np.ndarray
    values: dict[str, np.ndarray]
    wall_s: float
    workers: int
    tasks: int


def run_workspace(client: Any, ws: Workspace, progress: bool = False) -> WorkspaceResult:
    """Split the grid into tasks of ``poses_per_task`` poses, evaluate them on ``client`` (None: in
    this process, one after the other), gather."""
    from distributed import as_completed

    from .cluster import worker_count

    poses = ws.poses()
    if ws.velocity_points == "exact":
        fn, velocity = evaluate_poses_exact, ws.velocity
    else:
        fn, velocity = evaluate_poses, velocity_set(ws.velocity, ws.velocity_points)
    chunks = [poses[i:i + ws.poses_per_task] for i in range(0, len(poses), ws.poses_per_task)]
    t0 = time.perf_counter()
    if client is None:              # in this process (a small grid: less work than starting a cluster)
        parts = [fn(ws.params, ws.variant, c, velocity, ws.acceleration, ws.f_ext, ws.m_ext) for c in chunks]
        values = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
        return WorkspaceResult(poses, values, time.perf_counter() - t0, 0, len(chunks))
    futures = [client.submit(fn, ws.params, ws.variant, c, velocity, ws.acceleration, ws.f_ext, ws.m_ext,
                             pure=False) for c in chunks]
    index = {f.key: i for i, f in enumerate(futures)}
    parts: list[dict[str, np.ndarray] | None] = [None] * len(chunks)
    pbar = None
    if progress:
        from tqdm import tqdm

        pbar = tqdm(total=len(poses), unit="pose", unit_scale=True, file=sys.stderr, desc="workspace")
    try:
        for fut in as_completed(futures):
            i = index[fut.key]
            parts[i] = fut.result()
            if pbar is not None:
                pbar.update(len(chunks[i]))
    finally:
        if pbar is not None:
            pbar.close()
    wall = time.perf_counter() - t0
    values = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}   # type: ignore[index]
    return WorkspaceResult(poses, values, wall, worker_count(client), len(chunks))


# --------------------------------------------------------------------------------------------
# outputs


def workspace_table(ws: Workspace, res: WorkspaceResult) -> dict[str, np.ndarray]:
    """Columns of workspace.parquet: the pose, then per leg and overall quantities."""
    v = res.values
    cols: dict[str, np.ndarray] = {axis: res.poses[:, j] for j, axis in enumerate(AXES)}
    for i in range(N_LEGS):
        cols[f"leg{i + 1}.required_force_N"] = v["required_force_N"][:, i]
    for i in range(N_LEGS):
        cols[f"leg{i + 1}.required_speed_m_s"] = v["required_speed_m_s"][:, i]
    for i in range(N_LEGS):
        cols[f"leg{i + 1}.required_power_W"] = v["required_power_W"][:, i]
    for i in range(N_LEGS):
        cols[f"leg{i + 1}.power_bound_W"] = v["power_bound_W"][:, i]
    for i in range(N_LEGS):
        cols[f"leg{i + 1}.length_m"] = v["leg_length_m"][:, i]
    cols["required_force_max_N"] = v["required_force_N"].max(axis=1)
    cols["required_speed_max_m_s"] = v["required_speed_m_s"].max(axis=1)
    cols["required_power_max_W"] = v["required_power_W"].max(axis=1)
    cols["power_bound_max_W"] = v["power_bound_W"].max(axis=1)
    for k in ("stroke_excursion", "singularity_margin", "jacobian_cond", "status"):
        cols[k] = v[k]
    cols["feasible"] = (v["status"] & INFEASIBLE) == 0
    return cols


def map_axes_of(ws: Workspace) -> list[int]:
    """The two grid axes with the most points (fewer when fewer vary): the axes of the maps."""
    shape = tuple(len(lv) for lv in ws.levels)
    varying = [j for j in range(6) if shape[j] > 1]
    return sorted(sorted(varying, key=lambda j: -shape[j])[:2])


def map_cells(ws: Workspace, cols: dict[str, np.ndarray], key: str, how: str) -> np.ndarray:
    """The map of column ``key`` over the two map axes: each cell the worst (``how`` = max or min)
    over the *feasible* poses it covers, NaN (grey) when it covers none -- so every cell with a
    feasible pose is coloured and the map's extremes are the report's (both over the feasible poses)."""
    shape = tuple(len(lv) for lv in ws.levels)
    reduce_axes = tuple(j for j in range(6) if j not in map_axes_of(ws))
    arr = np.where(cols["feasible"].reshape(shape), cols[key].reshape(shape).astype(float), np.nan)
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)           # all-NaN cells stay NaN
        return np.nanmax(arr, axis=reduce_axes) if how == "max" else np.nanmin(arr, axis=reduce_axes)


def _pyplot():
    """matplotlib's pyplot on the Agg backend (the maps' colour scales and contours; a study's
    charts are drawn by :mod:`sweeps.raster`)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def write_workspace(ws: Workspace, res: WorkspaceResult, out_dir: Path) -> dict[str, Path]:
    """workspace.parquet, workspace_maps.png, workspace_force_per_leg.png and workspace.md."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    out_dir.mkdir(parents=True, exist_ok=True)
    cols = workspace_table(ws, res)
    files: dict[str, Path] = {}
    from .schema import provenance, with_docs

    table = pa.table(cols)
    extra = {"workspace": ws.name, "variant": ws.variant, "velocity_points": ws.velocity_points,
             "velocity": ws.velocity.tolist(), "acceleration": ws.acceleration.tolist(), "poses": ws.n_poses}
    table = with_docs(table, list(cols), {}, provenance("workspace", {"workspace_file": ws.path,
                                                                     "platform_file": ws.platform}, extra))
    tmp = out_dir / "workspace.parquet.tmp"
    pq.write_table(table, tmp)
    tmp.replace(out_dir / "workspace.parquet")
    files["workspace table"] = out_dir / "workspace.parquet"
    plt = _pyplot()
    shape = tuple(len(lv) for lv in ws.levels)
    map_axes = map_axes_of(ws)
    quantities = [("required_force_max_N", "required actuator force, max over legs [N]", "max", "viridis"),
                  ("stroke_excursion", "stroke excursion max_i |l_i - l_mid| / half-stroke [1]", "max", "magma"),
                  ("singularity_margin", "singularity margin min_i |n_i x u_i| [1]", "min", "viridis_r"),
                  ("jacobian_cond", "Jacobian condition number (1-norm) [1]", "max", "plasma")]
    note = ""
    if len(map_axes) == 2:
        reduce_axes = tuple(j for j in range(6) if j not in map_axes)
        others = [AXES[j] for j in reduce_axes if shape[j] > 1]
        note = f"worst case over the feasible poses of {', '.join(others)}; " if others else ""
        xa, ya = ws.levels[map_axes[0]], ws.levels[map_axes[1]]

        def reduced(key: str, how: str) -> np.ndarray:
            return map_cells(ws, cols, key, how)

        def draw(ax, grid: np.ndarray, title: str, cmap: str, log: bool = False, limits=(None, None)):
            from matplotlib.colors import LogNorm

            finite = grid[np.isfinite(grid)]
            wide = finite.size and finite.min() > 0 and finite.max() > 20 * finite.min()
            norm = LogNorm() if log and wide else None    # log only when the range spans decades
            vmin, vmax = (None, None) if norm is not None else limits
            mesh = ax.pcolormesh(xa, ya, grid.T, shading="nearest", cmap=cmap, norm=norm, vmin=vmin, vmax=vmax)
            ax.set_facecolor("#d0d0d0")
            ax.set_xlabel(f"{AXES[map_axes[0]]} [{AXIS_UNITS[map_axes[0]]}]")
            ax.set_ylabel(f"{AXES[map_axes[1]]} [{AXIS_UNITS[map_axes[1]]}]")
            ax.set_title(title, fontsize=9)
            plt.colorbar(mesh, ax=ax)
            return mesh

        fig, axs = plt.subplots(2, 2, figsize=(11, 9), dpi=110)
        for ax, (key, title, how, cmap) in zip(axs.ravel(), quantities, strict=True):
            grid = reduced(key, how)
            draw(ax, grid, title, cmap, log=(key == "jacobian_cond"))
            if key == "singularity_margin" and np.any(np.isfinite(grid)):
                try:
                    ax.contour(xa, ya, grid.T, levels=[sc.UJOINT_MIN_SIN], colors="r", linewidths=1)
                except ValueError:
                    pass
        fig.suptitle(f"{ws.name}: workspace maps ({note}grey: no feasible pose -- outside the stroke, "
                     "near-singular or ill-conditioned)", fontsize=10)
        fig.tight_layout()
        fig.savefig(out_dir / "workspace_maps.png")
        plt.close(fig)
        files["workspace maps"] = out_dir / "workspace_maps.png"
        fig, axs = plt.subplots(2, 3, figsize=(14, 8), dpi=100)
        per_leg = [reduced(f"leg{i + 1}.required_force_N", "max") for i in range(N_LEGS)]
        finite = np.concatenate([g[np.isfinite(g)] for g in per_leg])
        limits = (float(finite.min()), float(finite.max())) if finite.size else (None, None)   # one scale
        for i, ax in enumerate(axs.ravel()):
            draw(ax, per_leg[i], f"leg {i + 1}: required force [N]", "viridis", limits=limits)
        fig.suptitle(f"{ws.name}: required actuator force per leg ({note}envelope v = {ws.velocity.tolist()}, "
                     f"a = {ws.acceleration.tolist()})", fontsize=10)
        fig.tight_layout()
        fig.savefig(out_dir / "workspace_force_per_leg.png")
        plt.close(fig)
        files["required force per leg"] = out_dir / "workspace_force_per_leg.png"
    elif len(map_axes) == 1:
        j = map_axes[0]
        fig, axs = plt.subplots(1, 4, figsize=(16, 4), dpi=100)
        for ax, (key, title, _how, _cmap) in zip(axs, quantities, strict=True):
            y = np.where(cols["feasible"], cols[key].astype(float), np.nan)
            ax.plot(ws.levels[j], y, "o-", ms=3)
            ax.set_xlabel(f"{AXES[j]} [{AXIS_UNITS[j]}]")
            ax.set_title(title, fontsize=9)
            ax.grid(True, alpha=0.3)
        fig.tight_layout()
        fig.savefig(out_dir / "workspace_maps.png")
        plt.close(fig)
        files["workspace maps"] = out_dir / "workspace_maps.png"
    files["report"] = _report(ws, res, cols, out_dir, files)
    return files


def feasibility_line(ws: Workspace, cols: dict[str, np.ndarray]) -> str:
    """One line: how many poses of the grid are feasible (or that none is, and why)."""
    feas = cols["feasible"]
    rule = f"in the stroke, |n x u| >= {sc.UJOINT_MIN_SIN}, cond <= {sc.JACOBIAN_MAX_COND:g}"
    if feas.any():
        return f"Feasible poses ({rule}): {int(feas.sum())} of {len(feas)}."
    flags = int(np.bitwise_or.reduce(cols["status"])) if len(feas) else 0
    return (f"No feasible pose in the grid: all {len(feas)} poses fail ({rule}; flags: "
            f"{sc.vocabulary.status_labels(flags)}); move the grid (origin, from/to) or the stroke.")


def _report(ws: Workspace, res: WorkspaceResult, cols: dict[str, np.ndarray], out_dir: Path,
            files: dict[str, Path]) -> Path:
    feas = cols["feasible"]
    how = {"exact": "the exact worst case over the velocity and acceleration box (docs/sweeps.md)",
           "axes": "sampled: zero and +-v_j on each velocity axis alone (a lower bound of the worst case)",
           "corners": "sampled: the velocity box's corners (a lower bound of the worst case)"}[ws.velocity_points]
    lines = [f"# Workspace `{ws.name}`", "", feasibility_line(ws, cols), "",
             f"File `{ws.path}`; platform `{ws.platform}`, variant `{ws.variant}`.",
             f"{ws.n_poses} poses x {ws.n_motions} kernel evaluations "
             + (f"in {res.tasks} Dask tasks on {res.workers} workers" if res.workers else "in this process")
             + f": {res.wall_s:.2f} s, {ws.n_poses / max(res.wall_s, 1e-9):,.0f} poses/s.",
             f"Envelope: |pose_dot| <= {ws.velocity.tolist()} [m/s, rad/s], |pose_ddot| <= "
             f"{ws.acceleration.tolist()} [m/s^2, rad/s^2]; velocity_points `{ws.velocity_points}`: {how}.", ""]
    if feas.any():
        lines += ["| over the feasible poses (the maps show the same) | min | max |", "|---|---|---|"]
        for key in ("required_force_max_N", "required_speed_max_m_s", "required_power_max_W", "power_bound_max_W",
                    "stroke_excursion", "singularity_margin", "jacobian_cond"):
            v = cols[key][feas]
            lines.append(f"| `{key}` | {np.min(v):.4g} | {np.max(v):.4g} |")
    lines += ["", "## Files", ""] + [f"* {k}: [`{p.name}`]({p.name})" for k, p in files.items()] + [""]
    lines += [f"![{k}]({p.name})" for k, p in files.items() if p.suffix == ".png"] + [""]
    path = out_dir / "workspace.md"
    path.write_text("\n".join(lines))
    return path
