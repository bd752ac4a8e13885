"""Newton-Euler inverse dynamics of the 6-UPS platform: paper eqs (25)-(38).

Per leg (both rigid parts together), Euler's equation about the fixed U-joint centre b_i gives the
universal-joint moment m_i c_i and the force F_i of the platform on the leg up to its component
along the leg (eqs 27-32); the piston's equation along the leg links that component to the
actuator force (eq 33); the platform's Newton and Euler equations (eqs 36-38) then give the six
axial components from a 6x6 linear system whose matrix is the transposed leg Jacobian.

Euler's equation of a part about b_i is written with the inertia about the part's own centre of
mass, I_cm alpha + omega x I_cm omega + m L x L'' (``model-notes.md``): the appendix's
parallel-axis shift combined with eq 27's m L x L'' would count the transport term twice.

Sign conventions: the actuator force is positive when it pushes the platform away from the base
(extends the leg).  ``joint_force_N`` is the force of the platform on leg i at its S joint, and
``ujoint_moment_N_m`` the moment m_i c_i of the base on leg i through its U joint, both in {W}.
The external force and moment act on the platform at its origin and are given in {P}.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, NamedTuple

import numpy as np

from . import vec3 as v3
from .kinematics import (
    LegGeometry,
    LegKinematics,
    PlatformMotion,
    leg_kinematics,
    leg_vectors,
    platform_motion,
    rotation_matrix,
)
from .params import N_LEGS, PlatformParams


class Variant(enum.StrEnum):
    """Model variants.  ``FULL`` is the paper's model; the others exist to quantify its claims."""

    FULL = "full"                 # every term, with the leg spin implied by the U joint
    NO_SPIN = "no_spin"           # earlier literature: omega_i . n_i = alpha_i . n_i = 0
    MASSLESS_LEGS = "massless_legs"  # legs without mass or inertia (friction kept)


class Status(enum.IntFlag):
    """Per-sample status flags (bitwise OR); 0 is OK."""

    OK = 0
    STROKE_LIMIT = 1       # a leg length is outside [stroke_min_m, stroke_max_m]
    NEAR_SINGULAR = 2      # a universal joint is near its singularity: |n_i x u_i| < UJOINT_MIN_SIN
    ILL_CONDITIONED = 4    # the scaled Jacobian's 1-norm condition number exceeds JACOBIAN_MAX_COND
    INVALID_INPUT = 8      # NaN or infinite input (only reported by callers that do not raise)


_STROKE_LIMIT, _NEAR_SINGULAR, _ILL_CONDITIONED = (int(Status.STROKE_LIMIT), int(Status.NEAR_SINGULAR),
                                                   int(Status.ILL_CONDITIONED))

#: |n_i x u_i| = sin(angle between the leg and its fixed U axis) below which a sample is flagged
#: NEAR_SINGULAR (about 1.15 degrees).  The leg's spin rate grows like 1/sin of that angle.
UJOINT_MIN_SIN = 0.02
#: Condition number (1-norm) of the scaled Jacobian above which a sample is flagged ILL_CONDITIONED.
#: The Jacobian has rows [n_i, (q_i x n_i) / L_c] with L_c = params.characteristic_length_m, so it is
#: dimensionless; well-designed platforms stay below ~20 in their workspace.
JACOBIAN_MAX_COND = 1.0e3
#: Below this |n_i x u_i| the forces (which grow like 1/|n_i x u_i|^2) are numerically meaningless:
#: they are returned as NaN, with NEAR_SINGULAR set.
UJOINT_DEGENERATE_SIN = 1.0e-9


class InverseDynamicsResult(NamedTuple):
    """Result of :func:`inverse_dynamics` (shapes for one pose) or :func:`inverse_dynamics_batch`
    (a leading sample axis N).  Vectors are in the world frame {W}."""

    actuator_force_N: np.ndarray      # (6,)   along n_i, positive extends the leg     eq (33)
    leg_length_m: np.ndarray          # (6,)                                              eq (3)
    leg_rate_m_s: np.ndarray          # (6,)                                              eq (7)
    leg_accel_m_s2: np.ndarray        # (6,)                                              eq (8)
    joint_force_N: np.ndarray         # (6, 3) force of the platform on leg i (S joint)   eq (32)
    ujoint_moment_N_m: np.ndarray     # (6, 3) U-joint reaction moment m_i c_i on leg i   eqs (28), (31)
    platform_joints_m: np.ndarray     # (6, 3) S-joint centres a_i in {W}                 eq (2)
    jacobian_cond: Any                # ()     1-norm condition number of the scaled Jacobian
    status: Any                       # ()     int, :class:`Status` flags


class InputError(ValueError):
    """An input is NaN or infinite.  ``name`` names it (e.g. ``pose_ddot[4]``), ``value`` its value."""

    def __init__(self, name: str, value: float, sample: int | None = None):
        self.name = name
        self.value = value
        self.sample = sample
        where = "" if sample is None else f" at sample {sample}"
        super().__init__(f"input {name}{where} is {value!r}: inputs must be finite numbers")


_POSE_NAMES = ("x", "y", "z", "roll", "pitch", "yaw")


@dataclass(frozen=True)
class _LegInertia:
    """Per-leg mass properties for one variant: floats (leg i) or (6,) arrays (all legs)."""

    m_d: Any
    m_u: Any
    e_d: Any
    e_u: Any
    inertia: tuple  # I_d + I_u about the respective centres of mass, leg frame: xx yy zz xy xz yz


@dataclass(frozen=True)
class _Model:
    """Everything a call needs, derived once per (params, variant): the 'model data'."""

    geom: tuple            # LegGeometry per leg (floats) + all legs (arrays) at index 6
    inertia: tuple         # _LegInertia likewise
    spin: bool
    m_p: float
    r_o: v3.Vec
    inertia_p: tuple       # platform inertia about its COM, {P}: xx yy zz xy xz yz
    g: v3.Vec
    c_u: float
    c_s: float
    c_p: float
    l_c: float             # characteristic length scaling the Jacobian's rotational columns
    l_min: float
    l_max: float


def _sym6(m: np.ndarray) -> tuple:
    return (float(m[0, 0]), float(m[1, 1]), float(m[2, 2]), float(m[0, 1]), float(m[0, 2]), float(m[1, 2]))


@lru_cache(maxsize=64)
def _model(params: PlatformParams, variant: Variant) -> _Model:
    massless = variant is Variant.MASSLESS_LEGS
    k = 0.0 if massless else 1.0
    per_leg = []
    for i in range(N_LEGS):
        lo, up = params.lower[i], params.upper[i]
        per_leg.append(_LegInertia(k * lo.mass_kg, k * up.mass_kg, lo.com_distance_m, up.com_distance_m,
                                   tuple(k * x for x in _sym6(lo.inertia_kg_m2 + up.inertia_kg_m2))))
    all_legs = _LegInertia(*(np.array([getattr(leg, f) for leg in per_leg]) for f in ("m_d", "m_u", "e_d", "e_u")),
                           tuple(np.array([leg.inertia[j] for leg in per_leg]) for j in range(6)))
    geom = tuple(LegGeometry.of(params, i) for i in range(N_LEGS)) + (LegGeometry.of(params),)
    return _Model(
        geom=geom, inertia=tuple(per_leg) + (all_legs,), spin=variant is not Variant.NO_SPIN,
        m_p=params.platform_mass_kg, r_o=tuple(float(x) for x in params.platform_com_m),
        inertia_p=_sym6(params.platform_inertia_kg_m2), g=tuple(float(x) for x in params.gravity_m_s2),
        c_u=params.friction_universal_N_m_s, c_s=params.friction_spherical_N_m_s,
        c_p=params.friction_prismatic_N_s_m, l_c=params.characteristic_length_m,
        l_min=params.stroke_min_m, l_max=params.stroke_max_m,
    )


class _LegTerms(NamedTuple):
    k: LegKinematics
    f_perp: v3.Vec   # component of F_i perpendicular to the leg [N]           eq (32)
    m_u_joint: Any   # m_i [N m], U-joint moment about c_i                     eq (31)
    h: Any           # F_act,i + n_i . F_i: the part of eq (33) known from the motion [N]
    col_f: v3.Vec    # n_i            (force rows of the platform equations, eq 37)
    col_m: v3.Vec    # q_i x n_i      (moment rows, eq 38)


def _leg_terms(mot: PlatformMotion, geo: LegGeometry, ine: _LegInertia, md: _Model, sqrt) -> _LegTerms:
    """Eqs (25)-(33) for one leg (floats) or all legs (arrays), written in components for speed."""
    k = leg_kinematics(mot, geo.b, geo.u, geo.p, md.spin, sqrt)
    nx, ny, nz = k.n
    vx, vy, vz = k.v
    cpx, cpy, cpz = k.cp
    wx, wy, wz = k.w_leg
    ax, ay, az = k.a_leg
    # Euler's equation of both parts about their own centres of mass, evaluated in the leg frame
    # T = [n v c'] where the inertias are constant: h = I alpha + omega x I omega.
    w0, w1, w2 = nx * wx + ny * wy + nz * wz, vx * wx + vy * wy + vz * wz, cpx * wx + cpy * wy + cpz * wz
    a0, a1, a2 = nx * ax + ny * ay + nz * az, vx * ax + vy * ay + vz * az, cpx * ax + cpy * ay + cpz * az
    ixx, iyy, izz, ixy, ixz, iyz = ine.inertia
    iw0 = ixx * w0 + ixy * w1 + ixz * w2
    iw1 = ixy * w0 + iyy * w1 + iyz * w2
    iw2 = ixz * w0 + iyz * w1 + izz * w2
    h0 = ixx * a0 + ixy * a1 + ixz * a2 + (w1 * iw2 - w2 * iw1)
    h1 = ixy * a0 + iyy * a1 + iyz * a2 + (w2 * iw0 - w0 * iw2)
    h2 = ixz * a0 + iyz * a1 + izz * a2 + (w0 * iw1 - w1 * iw0)
    # Centres of mass on the leg axis: L_d = e_d n, L_u = (l - e_u) n (eqs 25, 26), hence
    # L_d x L_d'' = e_d^2 n x n'' and L_u x L_u'' = (l - e_u) [(l - e_u) n x n'' + 2 l' n x n'].
    lu = k.l - ine.e_u
    transport = ine.m_d * ine.e_d * ine.e_d + ine.m_u * lu * lu
    coriolis = 2.0 * ine.m_u * lu * k.ld
    first_moment = ine.m_u * lu + ine.m_d * ine.e_d
    ndx, ndy, ndz = k.nd
    nddx, nddy, nddz = k.ndd
    gx, gy, gz = md.g
    # the moment terms that are all "n x something": transport, Coriolis and gravity
    tx = transport * nddx + coriolis * ndx - first_moment * gx
    ty = transport * nddy + coriolis * ndy - first_moment * gy
    tz = transport * nddz + coriolis * ndz - first_moment * gz
    fr = md.c_u + md.c_s
    ox, oy, oz = mot.w
    # N_i of eq (30): everything in the leg's Euler equation about b_i except the joint reactions.
    Nx = h0 * nx + h1 * vx + h2 * cpx + (ny * tz - nz * ty) + fr * wx - md.c_s * ox
    Ny = h0 * ny + h1 * vy + h2 * cpy + (nz * tx - nx * tz) + fr * wy - md.c_s * oy
    Nz = h0 * nz + h1 * vz + h2 * cpz + (nx * ty - ny * tx) + fr * wz - md.c_s * oz
    m_i = (Nx * nx + Ny * ny + Nz * nz) / k.s                # eq (31), with c_i . n_i = s_i
    # eq (32): F_perp = (N x n - m_i c x n) / l
    cx, cy, cz = k.c
    inv_l = 1.0 / k.l
    Mx, My, Mz = Nx - m_i * cx, Ny - m_i * cy, Nz - m_i * cz
    f_perp = ((My * nz - Mz * ny) * inv_l, (Mz * nx - Mx * nz) * inv_l, (Mx * ny - My * nx) * inv_l)
    # eq (33): F_act = -(n . F_i) + m_u n . (L_u'' - G) + C_p l', with n . L_u'' = l'' - (l - e_u)|n'|^2
    h = ine.m_u * (k.ldd - lu * (ndx * ndx + ndy * ndy + ndz * ndz) - (nx * gx + ny * gy + nz * gz)) \
        + md.c_p * k.ld
    qx, qy, qz = k.q
    return _LegTerms(k, f_perp, m_i, h, k.n, (qy * nz - qz * ny, qz * nx - qx * nz, qx * ny - qy * nx))


def _platform_rhs(mot: PlatformMotion, md: _Model, f_ext: v3.Vec, m_ext: v3.Vec):
    """Right-hand sides of eqs (37), (38) before the leg terms: the wrench the legs must supply
    (about the platform origin), from the platform's inertia, gravity and the external wrench."""
    R, w, al = mot.R, mot.w, mot.al
    r = v3.rotate(R, md.r_o)                                # appendix: r = R r_o
    xg_dd = v3.add(v3.add(mot.Xdd, v3.cross(al, r)), v3.cross(w, v3.cross(w, r)))   # eq (36)
    inertial = v3.scale(md.m_p, v3.sub(md.g, xg_dd))        # m_p (G - X_g'')
    force = v3.add(inertial, v3.rotate(R, f_ext))
    w_p, a_p = v3.rotate_t(R, w), v3.rotate_t(R, al)        # Euler's equation in {P}, where I_p is constant
    euler_p = v3.add(v3.sym_mul(md.inertia_p, a_p), v3.cross(w_p, v3.sym_mul(md.inertia_p, w_p)))
    moment = v3.sub(v3.add(v3.cross(r, inertial), v3.rotate(R, m_ext)), v3.rotate(R, euler_p))
    return force, moment


def _check_finite_single(pose, pose_dot, pose_ddot, f_ext, m_ext) -> None:
    for label, vals, names in (("pose", pose, _POSE_NAMES), ("pose_dot", pose_dot, _POSE_NAMES),
                               ("pose_ddot", pose_ddot, _POSE_NAMES), ("f_ext", f_ext, "xyz"),
                               ("m_ext", m_ext, "xyz")):
        for j, x in enumerate(vals):
            if not math.isfinite(x):
                raise InputError(f"{label}[{j}] ({names[j]})", x)


def _as6(name: str, x: Any, size: int) -> tuple:
    try:
        out = tuple(float(e) for e in x)
    except TypeError:
        raise InputError(f"{name} (not a sequence of numbers)", float("nan")) from None
    if len(out) != size:
        raise ValueError(f"{name} must have {size} components, got {len(out)}")
    return out


def inverse_dynamics(params: PlatformParams, pose, pose_dot, pose_ddot, f_ext=(0.0, 0.0, 0.0),
                     m_ext=(0.0, 0.0, 0.0), variant: Variant | str = Variant.FULL) -> InverseDynamicsResult:
    """Actuator forces and joint reactions for one pose (the FMU's per-step path).

    pose = (x, y, z, roll, pitch, yaw) [m, rad], pose_dot and pose_ddot its first and second time
    derivatives [m/s, rad/s; m/s^2, rad/s^2]; f_ext [N], m_ext [N m] act on the platform at its
    origin and are given in the platform frame.  Raises :class:`InputError` for NaN/inf inputs;
    stroke, singularity and conditioning problems are reported in ``status``.

    >>> from stewart_core import builtin_params
    >>> p = builtin_params("reference")
    >>> res = inverse_dynamics(p, p.home_pose, [0] * 6, [0] * 6)
    >>> bool(res.actuator_force_N.sum() > 0)   # holding the platform up against gravity
    True
    """
    pose, pose_dot, pose_ddot = (_as6(nm, x, 6) for nm, x in (("pose", pose), ("pose_dot", pose_dot),
                                                              ("pose_ddot", pose_ddot)))
    f_ext, m_ext = _as6("f_ext", f_ext, 3), _as6("m_ext", m_ext, 3)
    # fast path: a finite sum means every input is finite; otherwise find and name the culprit
    if not math.isfinite(sum(pose) + sum(pose_dot) + sum(pose_ddot) + sum(f_ext) + sum(m_ext)):
        _check_finite_single(pose, pose_dot, pose_ddot, f_ext, m_ext)
    md = _model(params, variant if isinstance(variant, Variant) else Variant(variant))
    mot = platform_motion(pose, pose_dot, pose_ddot)
    force, moment = _platform_rhs(mot, md, f_ext, m_ext)
    status = 0  # plain int: IntFlag arithmetic costs microseconds on this path
    try:
        legs = [_leg_terms(mot, md.geom[i], md.inertia[i], md, math.sqrt) for i in range(N_LEGS)]
    except ZeroDivisionError:
        # a leg of zero length or exactly along its U axis: report, never return garbage
        return _degenerate_single(params, pose, md)
    fx, fy, fz = force
    mx, my, mz = moment
    ox, oy, oz = mot.w
    c_s = md.c_s
    inv_lc = 1.0 / md.l_c
    s_min = min([t.k.s for t in legs])
    for t in legs:  # subtract each leg's perpendicular force and add its S-joint friction torque
        px, py, pz = t.f_perp
        qx, qy, qz = t.k.q
        wx, wy, wz = t.k.w_leg
        fx, fy, fz = fx - px, fy - py, fz - pz
        mx = mx - (qy * pz - qz * py) + c_s * (wx - ox)
        my = my - (qz * px - qx * pz) + c_s * (wy - oy)
        mz = mz - (qx * py - qy * px) + c_s * (wz - oz)
    if s_min < UJOINT_DEGENERATE_SIN:
        return _degenerate_single(params, pose, md)
    force, moment = (fx, fy, fz), (mx, my, mz)
    # one array of every per-leg scalar (a single numpy call is far cheaper than many)
    table = np.array([(*t.col_f, t.col_m[0] * inv_lc, t.col_m[1] * inv_lc, t.col_m[2] * inv_lc, t.h,
                       t.k.l, t.k.ld, t.k.ldd, t.k.s, *t.f_perp,
                       t.m_u_joint * t.k.c[0], t.m_u_joint * t.k.c[1], t.m_u_joint * t.k.c[2],
                       t.k.q[0] + pose[0], t.k.q[1] + pose[1], t.k.q[2] + pose[2]) for t in legs])
    A = table[:, 0:6].T
    wrench = np.array((force[0], force[1], force[2], moment[0] * inv_lc, moment[1] * inv_lc, moment[2] * inv_lc))
    try:
        A_inv = np.linalg.inv(A)
    except np.linalg.LinAlgError:  # singular Jacobian: NaN forces, flagged ILL_CONDITIONED below
        A_inv = np.full((6, 6), np.nan)
    f_axial = A_inv @ wrench                                # eqs (37), (38): sum f_i [n_i; q_i x n_i] = wrench
    cond = float(np.abs(A).sum(axis=0).max() * np.abs(A_inv).sum(axis=0).max())  # ||A||_1 ||A^-1||_1
    if cond != cond:  # NaN: singular Jacobian
        cond = math.inf
    f_act = table[:, 6] - f_axial                            # eq (33)
    lengths = table[:, 7]
    if lengths.min() < md.l_min or lengths.max() > md.l_max:
        status |= _STROKE_LIMIT
    if s_min < UJOINT_MIN_SIN:
        status |= _NEAR_SINGULAR
    if not cond <= JACOBIAN_MAX_COND:
        status |= _ILL_CONDITIONED
    joint_force = f_axial[:, None] * table[:, 0:3] + table[:, 11:14]       # eq (32)
    return InverseDynamicsResult(f_act, lengths, table[:, 8], table[:, 9], joint_force, table[:, 14:17],
                                 table[:, 17:20], cond, status)


def _degenerate_single(params: PlatformParams, pose, md: _Model) -> InverseDynamicsResult:
    lengths, _ = leg_vectors(params, pose)
    a = np.asarray(pose[:3]) + params.platform_joints_m @ rotation_matrix(*pose[3:6]).T
    status = Status.NEAR_SINGULAR
    if np.any(lengths < md.l_min) or np.any(lengths > md.l_max):
        status |= Status.STROKE_LIMIT
    nan6, nan63 = np.full(6, np.nan), np.full((6, 3), np.nan)
    return InverseDynamicsResult(nan6, lengths, nan6.copy(), nan6.copy(), nan63, nan63.copy(), a,
                                 float("inf"), int(status))


def _column(x: Any, n: int, name: str, width: int) -> np.ndarray:
    arr = np.asarray(x, dtype=float)
    if arr.shape == (width,):
        arr = np.broadcast_to(arr, (n, width))
    if arr.shape != (n, width):
        raise ValueError(f"{name} must have shape ({n}, {width}) or ({width},), got {arr.shape}")
    return arr


#: Samples per chunk in the batch path: keeps the (chunk, 6) temporaries in the CPU cache.
BATCH_CHUNK = 2048


def inverse_dynamics_batch(params: PlatformParams, poses, pose_dots, pose_ddots, f_ext=(0.0, 0.0, 0.0),
                           m_ext=(0.0, 0.0, 0.0), variant: Variant | str = Variant.FULL,
                           chunk: int = BATCH_CHUNK) -> InverseDynamicsResult:
    """:func:`inverse_dynamics` for N samples at once, vectorized over samples and legs.

    poses, pose_dots, pose_ddots: (N, 6); f_ext, m_ext: (N, 3) or (3,).  Every field of the result
    gains a leading axis N; ``status`` is an int array (N,).  Raises :class:`InputError` naming
    the first non-finite input and its sample index.
    """
    poses = np.asarray(poses, dtype=float)
    if poses.ndim != 2 or poses.shape[1] != 6:
        raise ValueError(f"poses must have shape (N, 6), got {poses.shape}")
    n_samples = poses.shape[0]
    cols = {"pose": poses, "pose_dot": _column(pose_dots, n_samples, "pose_dots", 6),
            "pose_ddot": _column(pose_ddots, n_samples, "pose_ddots", 6),
            "f_ext": _column(f_ext, n_samples, "f_ext", 3), "m_ext": _column(m_ext, n_samples, "m_ext", 3)}
    for label, arr in cols.items():
        bad = ~np.isfinite(arr)
        if bad.any():
            s, j = np.argwhere(bad)[0]
            names = "xyz" if arr.shape[1] == 3 else _POSE_NAMES
            raise InputError(f"{label}[{j}] ({names[j]})", float(arr[s, j]), int(s))
    md = _model(params, Variant(variant))
    out = {f: [] for f in InverseDynamicsResult._fields}
    for start in range(0, n_samples, chunk):
        sl = slice(start, start + chunk)
        part = _batch_chunk(md, *(cols[k][sl] for k in ("pose", "pose_dot", "pose_ddot", "f_ext", "m_ext")))
        for f, val in zip(InverseDynamicsResult._fields, part, strict=True):
            out[f].append(val)
    if n_samples == 0:
        empty = _batch_chunk(md, *(np.zeros((0, w)) for w in (6, 6, 6, 3, 3)))
        return empty
    return InverseDynamicsResult(*(np.concatenate(out[f]) for f in InverseDynamicsResult._fields))


def _batch_chunk(md: _Model, pose, pose_d, pose_dd, f_ext, m_ext) -> InverseDynamicsResult:
    n = pose.shape[0]
    col = [pose[:, j:j + 1] for j in range(6)]
    col_d = [pose_d[:, j:j + 1] for j in range(6)]
    col_dd = [pose_dd[:, j:j + 1] for j in range(6)]
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        mot = platform_motion(col, col_d, col_dd, np.sin, np.cos)
        fe = tuple(f_ext[:, j:j + 1] for j in range(3))
        me = tuple(m_ext[:, j:j + 1] for j in range(3))
        force, moment = _platform_rhs(mot, md, fe, me)
        t = _leg_terms(mot, md.geom[N_LEGS], md.inertia[N_LEGS], md, np.sqrt)
        k = t.k
        # sum over legs, in leg order (same order as the single-pose path)
        for i in range(N_LEGS):
            fp_i = tuple(c[:, i:i + 1] for c in t.f_perp)
            q_i = tuple(c[:, i:i + 1] for c in k.q)
            dw_i = tuple(wl[:, i:i + 1] - w0 for wl, w0 in zip(k.w_leg, mot.w, strict=True))
            force = v3.sub(force, fp_i)
            moment = v3.add_scaled(v3.sub(moment, v3.cross(q_i, fp_i)), md.c_s, dw_i)
        inv_lc = 1.0 / md.l_c
        A = np.empty((n, 6, 6))
        for j in range(3):
            A[:, j, :] = t.col_f[j]
            A[:, 3 + j, :] = t.col_m[j] * inv_lc
        wrench = np.concatenate([*force, *(m * inv_lc for m in moment)], axis=1)
        A_inv, ok = _batched_inverse(A)
        f_axial = np.einsum("nij,nj->ni", A_inv, wrench)
        cond = np.abs(A).sum(axis=1).max(axis=1) * np.abs(A_inv).sum(axis=1).max(axis=1)
        cond[~ok] = np.inf
        f_act = t.h - f_axial
        nvec = np.stack(k.n, axis=-1)
        joint_force = f_axial[:, :, None] * nvec + np.stack(t.f_perp, axis=-1)
        ujoint = t.m_u_joint[:, :, None] * np.stack(k.c, axis=-1)
        a = np.stack(k.q, axis=-1) + pose[:, None, :3]
    status = np.zeros(n, dtype=np.int64)
    status[np.any((k.l < md.l_min) | (k.l > md.l_max), axis=1)] |= int(Status.STROKE_LIMIT)
    status[~np.all(k.s >= UJOINT_MIN_SIN, axis=1)] |= int(Status.NEAR_SINGULAR)
    status[~(cond <= JACOBIAN_MAX_COND)] |= int(Status.ILL_CONDITIONED)
    bad = ~np.all(k.s >= UJOINT_DEGENERATE_SIN, axis=1) | ~np.all(k.l > 0.0, axis=1)
    if bad.any():  # exactly degenerate legs: NaN, never a finite-looking number
        for arr in (f_act, joint_force, ujoint):
            arr[bad] = np.nan
    return InverseDynamicsResult(f_act, k.l, k.ld, k.ldd, joint_force, ujoint, a, cond, status)


def _batched_inverse(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of each 6x6 matrix; singular ones become NaN (flagged by the caller), not an error."""
    try:
        return np.linalg.inv(A), np.ones(A.shape[0], dtype=bool)
    except np.linalg.LinAlgError:
        out = np.empty_like(A)
        ok = np.ones(A.shape[0], dtype=bool)
        for s in range(A.shape[0]):
            try:
                out[s] = np.linalg.inv(A[s])
            except np.linalg.LinAlgError:
                out[s] = np.nan
                ok[s] = False
        return out, ok
