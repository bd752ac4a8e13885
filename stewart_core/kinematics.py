"""Inverse kinematics of the 6-UPS platform, paper eqs (1)-(24) and the appendix (Python reference).

This is the readable reference of the C kernel (``kernel/stewart_kernel.c``, same names, same
order): plain vector algebra with numpy, one function per equation group.  Every array has a
leading sample axis N; per-leg quantities have shape (N, 6) (scalars) or (N, 6, 3) (vectors).

Pose convention (stated in :mod:`stewart_core.geometry`, with the rotation and the legs at one pose):
``pose = (x, y, z, roll, pitch, yaw)`` [m, rad]: the platform origin X in {W} and
R = Rz(yaw) Ry(pitch) Rx(roll).  ``pose_dot`` and ``pose_ddot`` are the plain time
derivatives of those six numbers (Euler-angle rates, *not* angular velocity; see
:func:`angular_velocity_acceleration`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .geometry import legs_at_pose, rotation_components, rotation_matrix
from .params import PlatformParams
from .vocabulary import N_LEGS


def dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a . b = a_x b_x + a_y b_y + a_z b_z over the last axis (summed in this order, like the kernel:
    the leg direction n_i must round identically in both backends, because near the U-joint
    singularity the results depend on it like 1/|n_i x u_i|^2)."""
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2]


def float_array(a) -> np.ndarray:
    """``a`` as a float64 array, or as complex128 if it is complex: the reference also evaluates at
    complex inputs x + i h dx, whose imaginary part / h is the exact derivative (complex step; the
    tests check the kernel's Jacobian with it).  Real inputs give the same arrays as dtype=float."""
    a = np.asarray(a)
    return a.astype(complex if np.iscomplexobj(a) else float, copy=False)


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b over the last axis (broadcasting)."""
    a, b = np.broadcast_arrays(a, b)
    return np.cross(a, b)


def norm(a: np.ndarray) -> np.ndarray:
    return np.sqrt(dot(a, a))


def rotate(R: np.ndarray, a: np.ndarray) -> np.ndarray:
    """R a for R (N, 3, 3) and a (N, 3) or (N, legs, 3) (rows of R dotted with a, see :func:`dot`)."""
    R = R.reshape(R.shape[:1] + (1,) * (a.ndim - 2) + (3, 3))
    return np.stack([dot(R[..., i, :], a) for i in range(3)], axis=-1)


# ---------------------------------------------------------------------------------------------
# the platform: appendix


def angular_velocity_acceleration(rpy, rpy_d, rpy_dd) -> tuple[np.ndarray, np.ndarray]:
    """Platform angular velocity omega and acceleration alpha in {W} from the Euler angles and their
    rates, (..., 3) each.

    For R = Rz(yaw) Ry(pitch) Rx(roll): omega = E [roll', pitch', yaw'] where the columns of E are
    Rz Ry e_x, Rz e_y, e_z; alpha = E [roll'', pitch'', yaw''] + E' [roll', pitch', yaw'].
    """
    rpy, rpy_d, rpy_dd = (float_array(a) for a in (rpy, rpy_d, rpy_dd))
    pitch, yaw = rpy[..., 1], rpy[..., 2]
    pitch_d, yaw_d = rpy_d[..., 1], rpy_d[..., 2]
    cy, sy, cz, sz = np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    zero, one = np.zeros_like(cy), np.ones_like(cy)
    E = np.stack([np.stack([cz * cy, sz * cy, -sy], -1),          # Rz Ry e_x
                  np.stack([-sz, cz, zero], -1),                  # Rz e_y
                  np.stack([zero, zero, one], -1)], -1)           # e_z
    E_d = np.stack([np.stack([-sz * yaw_d * cy - cz * sy * pitch_d, cz * yaw_d * cy - sz * sy * pitch_d,
                              -cy * pitch_d], -1),
                    np.stack([-cz * yaw_d, -sz * yaw_d, zero], -1),
                    np.stack([zero, zero, zero], -1)], -1)
    def times(M, x):   # M x as the sum of M's columns weighted by x (the kernel's order of operations)
        return M[..., :, 0] * x[..., 0, None] + M[..., :, 1] * x[..., 1, None] + M[..., :, 2] * x[..., 2, None]

    omega = times(E, rpy_d)
    alpha = times(E, rpy_dd) + times(E_d, rpy_d)
    return omega, alpha


class PlatformMotion(NamedTuple):
    """Platform motion in {W}, N samples."""

    X: np.ndarray      # (N, 3) position of the platform origin [m]
    Xd: np.ndarray     # (N, 3) its velocity [m/s]
    Xdd: np.ndarray    # (N, 3) its acceleration [m/s^2]
    R: np.ndarray      # (N, 3, 3) rotation {P} -> {W}
    w: np.ndarray      # (N, 3) angular velocity omega [rad/s]
    al: np.ndarray     # (N, 3) angular acceleration alpha [rad/s^2]


def platform_motion(pose: np.ndarray, pose_dot: np.ndarray, pose_ddot: np.ndarray) -> PlatformMotion:
    """:class:`PlatformMotion` from poses, pose rates and pose accelerations, (N, 6) each."""
    R = np.stack(rotation_components(pose[:, 3], pose[:, 4], pose[:, 5], np.sin, np.cos), -1).reshape(-1, 3, 3)
    w, al = angular_velocity_acceleration(pose[:, 3:], pose_dot[:, 3:], pose_ddot[:, 3:])
    return PlatformMotion(pose[:, :3], pose_dot[:, :3], pose_ddot[:, :3], R, w, al)


# ---------------------------------------------------------------------------------------------
# the legs: eqs (1)-(24)


class LegKinematics(NamedTuple):
    """Kinematics of all legs of N samples, (N, 6) scalars and (N, 6, 3) vectors in {W}."""

    q: np.ndarray      # R p_i: S joint relative to the platform origin [m]       appendix
    n: np.ndarray      # unit leg vector                                           eq (4)
    l: np.ndarray      # leg length [m]                                            eq (3)
    ld: np.ndarray     # leg length rate [m/s]                                     eq (7)
    ldd: np.ndarray    # leg length acceleration [m/s^2]                           eq (8)
    nd: np.ndarray     # dn/dt [1/s]
    ndd: np.ndarray    # d2n/dt2 [1/s^2]
    v: np.ndarray      # second U-joint axis, n x u / |n x u|
    c: np.ndarray      # u x v: normal of the (u, v) plane, direction of the U-joint moment
    cp: np.ndarray     # n x v: normal of the (v, n) plane (leg frame T = [n v c'])
    s: np.ndarray      # |n x u| = n . c  (0 at the universal-joint singularity)
    w_leg: np.ndarray  # leg angular velocity omega_i [rad/s]                      eqs (11)-(16)
    a_leg: np.ndarray  # leg angular acceleration alpha_i [rad/s^2]               eqs (17)-(24)


def leg_vectors_batch(m: PlatformMotion, b: np.ndarray, p: np.ndarray):
    """Eqs (1)-(6) and the appendix: q_i = R p_i, L_i = X + q_i - b_i, l_i = |L_i|, n_i = L_i / l_i;
    and the first two derivatives of L_i (velocity and acceleration of the S joint a_i):
    L' = X' + omega x q,  L'' = X'' + alpha x q + omega x (omega x q)."""
    q = rotate(m.R, np.broadcast_to(p, (len(m.R), N_LEGS, 3)))
    L = m.X[:, None] + q - b
    l = norm(L)
    n = L / l[..., None]
    w, al = m.w[:, None], m.al[:, None]
    Ld = m.Xd[:, None] + cross(w, q)
    Ldd = m.Xdd[:, None] + cross(al, q) + cross(w, cross(w, q))
    return q, L, l, n, Ld, Ldd


def leg_length_rates(l, n, Ld, Ldd):
    """Eq (7): l' = n . L';  n' = (L' - l' n) / l (from L = l n);
    eq (8), from L = l n differentiated twice: l'' = n . L'' + l |n'|^2."""
    ld = dot(n, Ld)
    nd = (Ld - ld[..., None] * n) / l[..., None]
    ldd = dot(n, Ldd) + l * dot(nd, nd)
    return ld, nd, ldd


def ujoint_frame(n: np.ndarray, u: np.ndarray):
    """The universal joint's frame: v = n x u / |n x u| (second axis), c = u x v, c' = n x v, and
    s = |n x u| = n . c (the sine of the angle between the leg and its fixed U axis)."""
    nu = cross(n, u)
    s = norm(nu)
    v = nu / s[..., None]
    return v, cross(u, v), cross(n, v), s


def leg_angular_velocity(l, n, Ld, c, s, spin: bool):
    """Eqs (11)-(16).  Eq (15): the part perpendicular to the leg, omega_perp = n x L' / l.  Eqs (14),
    (16): the U joint confines omega_i to span(u_i, v_i), so omega_i . c_i = 0; with c . n = s that
    fixes the spin omega_i . n_i = -(omega_perp . c) / s.  The no-spin variant drops it."""
    w_perp = cross(n, Ld) / l[..., None]
    if not spin:
        return w_perp
    return w_perp - (dot(w_perp, c) / s)[..., None] * n


def leg_angular_acceleration(l, n, ld, nd, Ldd, u, v, c, s, w_leg, spin: bool):
    """Eqs (17)-(24).  Eq (22): alpha_perp = n x (L'' - 2 l' n' - l omega_i x n') / l (from L = l n
    and n'' = alpha_i x n + omega_i x n').  Eqs (17), (21), (23), (24) with the eq-20 correction
    (model notes): alpha_i = a_u u + a_v v + w_u w_v (u x v), so alpha_i . c_i = w_u w_v with
    w_u = omega_i . u_i, w_v = omega_i . v_i (eqs 11-13), which fixes the axial part."""
    r = Ldd - 2.0 * ld[..., None] * nd - l[..., None] * cross(w_leg, nd)
    a_perp = cross(n, r) / l[..., None]
    if not spin:
        return a_perp
    w_u, w_v = dot(w_leg, u), dot(w_leg, v)
    return a_perp + ((w_u * w_v - dot(a_perp, c)) / s)[..., None] * n


def leg_kinematics(m: PlatformMotion, b: np.ndarray, u: np.ndarray, p: np.ndarray, spin: bool = True) -> LegKinematics:
    """Eqs (1)-(24) for every leg: U joints at ``b`` with axes ``u`` ({W}), S joints at ``p`` ({P}),
    (6, 3) each.  ``spin=False`` is the earlier literature's omega_i . n_i = alpha_i . n_i = 0."""
    q, _, l, n, Ld, Ldd = leg_vectors_batch(m, b, p)
    ld, nd, ldd = leg_length_rates(l, n, Ld, Ldd)
    v, c, cp, s = ujoint_frame(n, u)
    w_leg = leg_angular_velocity(l, n, Ld, c, s, spin)
    a_leg = leg_angular_acceleration(l, n, ld, nd, Ldd, u, v, c, s, w_leg, spin)
    ndd = cross(a_leg, n) + cross(w_leg, nd)               # n'' = alpha_i x n + omega_i x n'
    return LegKinematics(q, n, l, ld, ldd, nd, ndd, v, c, cp, s, w_leg, a_leg)


def leg_vectors(params: PlatformParams, pose) -> tuple[np.ndarray, np.ndarray]:
    """Leg lengths (6,) [m] and unit leg vectors (6, 3) at one pose (eqs 1-4).

    >>> from stewart_core import builtin_params
    >>> p = builtin_params("reference")
    >>> lengths, _ = leg_vectors(p, p.home_pose)
    >>> bool(np.all((lengths > p.stroke_min_m) & (lengths < p.stroke_max_m)))
    True
    """
    return legs_at_pose(params.base_joints_m, params.platform_joints_m, pose)


__all__ = ["N_LEGS", "LegKinematics", "PlatformMotion", "angular_velocity_acceleration", "cross", "dot",
           "leg_kinematics", "leg_vectors", "norm", "platform_motion", "rotation_components", "rotation_matrix"]
