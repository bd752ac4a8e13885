"""Inverse kinematics of the 6-UPS platform: paper eqs (1)-(26) and the appendix rotation.

Pose convention: ``pose = (x, y, z, roll, pitch, yaw)`` [m, rad]: the platform origin in {W}
and R = Rz(yaw) Ry(pitch) Rx(roll).  ``pose_dot`` and ``pose_ddot`` are the plain time
derivatives of those six numbers (Euler-angle rates, *not* angular velocity; see
:func:`angular_velocity_acceleration`).

The leg algorithm (:func:`leg_kinematics`) is written on component tuples (:mod:`.vec3`), so it
runs unchanged on Python floats (one leg, fast single pose) and on numpy arrays (all legs of N
poses at once).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from . import vec3 as v3
from .params import N_LEGS, PlatformParams


class PlatformMotion(NamedTuple):
    """Platform motion in {W} for one pose (floats) or N poses (arrays of shape (N, 1))."""

    X: v3.Vec        # position of the platform origin [m]
    Xd: v3.Vec       # its velocity [m/s]
    Xdd: v3.Vec      # its acceleration [m/s^2]
    R: tuple         # rotation {P} -> {W}, row-major, 9 components
    w: v3.Vec        # angular velocity omega [rad/s]
    al: v3.Vec       # angular acceleration alpha [rad/s^2]


def rotation_components(roll: Any, pitch: Any, yaw: Any, sin=math.sin, cos=math.cos) -> tuple:
    """R = Rz(yaw) Ry(pitch) Rx(roll) (paper, appendix), row-major 9-tuple."""
    cx, sx = cos(roll), sin(roll)
    cy, sy = cos(pitch), sin(pitch)
    cz, sz = cos(yaw), sin(yaw)
    return (cz * cy, -sz * cx + cz * sy * sx, sz * sx + cz * sy * cx,
            sz * cy, cz * cx + sz * sy * sx, -cz * sx + sz * sy * cx,
            -sy, cy * sx, cy * cx)


def rotation_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """3x3 rotation matrix R = Rz(yaw) Ry(pitch) Rx(roll).

    >>> np.allclose(rotation_matrix(0, 0, np.pi / 2) @ [1, 0, 0], [0, 1, 0])
    True
    """
    return np.array(rotation_components(roll, pitch, yaw)).reshape(3, 3)


def angular_velocity_acceleration(rpy: Any, rpy_d: Any, rpy_dd: Any, sin=math.sin, cos=math.cos):
    """Platform angular velocity and acceleration in {W} from Euler angles and their rates.

    For R = Rz(psi) Ry(theta) Rx(phi): omega = E(theta, psi) [phi', theta', psi'] with the columns of
    E equal to Rz Ry e_x, Rz e_y, e_z; alpha = E [phi'', theta'', psi''] + E' [phi', theta', psi'].
    Returns (omega, alpha) as component tuples.
    """
    _, pitch, yaw = rpy
    dphi, dth, dpsi = rpy_d
    ddphi, ddth, ddpsi = rpy_dd
    cth, sth = cos(pitch), sin(pitch)
    cps, sps = cos(yaw), sin(yaw)
    e0 = (cps * cth, sps * cth, -sth)      # Rz Ry e_x
    e1 = (-sps, cps, 0.0 * cps)            # Rz e_y
    w = (e0[0] * dphi + e1[0] * dth,
         e0[1] * dphi + e1[1] * dth,
         e0[2] * dphi + dpsi)
    # time derivatives of the columns
    de0 = (-sps * dpsi * cth - cps * sth * dth, cps * dpsi * cth - sps * sth * dth, -cth * dth)
    de1 = (-cps * dpsi, -sps * dpsi)
    al = (e0[0] * ddphi + e1[0] * ddth + de0[0] * dphi + de1[0] * dth,
          e0[1] * ddphi + e1[1] * ddth + de0[1] * dphi + de1[1] * dth,
          e0[2] * ddphi + ddpsi + de0[2] * dphi)
    return w, al


def platform_motion(pose, pose_d, pose_dd, sin=math.sin, cos=math.cos) -> PlatformMotion:
    """:class:`PlatformMotion` from pose, pose rates and pose accelerations (6 components each:
    floats, or arrays for a batch)."""
    R = rotation_components(pose[3], pose[4], pose[5], sin, cos)
    w, al = angular_velocity_acceleration(pose[3:6], pose_d[3:6], pose_dd[3:6], sin, cos)
    return PlatformMotion(tuple(pose[0:3]), tuple(pose_d[0:3]), tuple(pose_dd[0:3]), R, w, al)


class LegKinematics(NamedTuple):
    """Kinematics of one leg (floats) or all legs of N poses (arrays (N, 6)); vectors in {W}."""

    q: v3.Vec        # R p_i: platform joint relative to the platform origin [m]
    L: v3.Vec        # leg vector a_i - b_i [m]                                 eq (1), (6)
    l: Any           # leg length [m]                                           eq (3)
    n: v3.Vec        # unit leg vector                                          eq (4)
    ld: Any          # leg length rate [m/s]                                    eq (7)
    ldd: Any         # leg length acceleration [m/s^2]                          eq (8)
    v: v3.Vec        # second U-joint axis, n x u / |n x u|
    c: v3.Vec        # normal of the (u, v) plane, u x v
    cp: v3.Vec       # normal of the (v, n) plane, n x v  (leg frame T = [n v c'])
    s: Any           # |n x u| = n . c  (0 at the universal-joint singularity)
    w_leg: v3.Vec    # leg angular velocity omega_i [rad/s]                     eqs (11)-(16)
    a_leg: v3.Vec    # leg angular acceleration alpha_i [rad/s^2]              eqs (17)-(24)
    w_u: Any         # omega_i . u_i  [rad/s]                                   eq (12)
    w_v: Any         # omega_i . v_i  [rad/s]                                   eq (13)
    nd: v3.Vec       # dn/dt = omega_i x n_i [1/s]
    ndd: v3.Vec      # d2n/dt2 = alpha_i x n_i + omega_i x dn/dt [1/s^2]


def leg_kinematics(m: PlatformMotion, b: v3.Vec, u: v3.Vec, p: v3.Vec, spin: bool = True,
                   sqrt=math.sqrt) -> LegKinematics:
    """Kinematics of a leg with U joint at ``b`` (axis ``u``) and S joint at ``p`` (platform frame).

    ``spin=False`` is the earlier literature's assumption omega_i . n_i = alpha_i . n_i = 0.

    Written out in components (not with :mod:`.vec3` calls) because this is the innermost loop of
    the single-pose path, where Python call overhead would dominate; each block names its equation.
    """
    R = m.R
    px, py, pz = p
    # appendix: q_i = R p_i
    qx = R[0] * px + R[1] * py + R[2] * pz
    qy = R[3] * px + R[4] * py + R[5] * pz
    qz = R[6] * px + R[7] * py + R[8] * pz
    # eqs (1), (2), (6): L_i = X + q_i - b_i;  (3) l_i = |L_i|;  (4) n_i = L_i / l_i
    Lx, Ly, Lz = m.X[0] + qx - b[0], m.X[1] + qy - b[1], m.X[2] + qz - b[2]
    l = sqrt(Lx * Lx + Ly * Ly + Lz * Lz)
    inv_l = 1.0 / l
    nx, ny, nz = Lx * inv_l, Ly * inv_l, Lz * inv_l
    # velocity and acceleration of a_i: L' = X' + w x q,  L'' = X'' + alpha x q + w x (w x q)
    wx, wy, wz = m.w
    wqx, wqy, wqz = wy * qz - wz * qy, wz * qx - wx * qz, wx * qy - wy * qx
    Ldx, Ldy, Ldz = m.Xd[0] + wqx, m.Xd[1] + wqy, m.Xd[2] + wqz
    ax_, ay_, az_ = m.al
    Lddx = m.Xdd[0] + (ay_ * qz - az_ * qy) + (wy * wqz - wz * wqy)
    Lddy = m.Xdd[1] + (az_ * qx - ax_ * qz) + (wz * wqx - wx * wqz)
    Lddz = m.Xdd[2] + (ax_ * qy - ay_ * qx) + (wx * wqy - wy * wqx)
    # eq (7): l' = n . L'
    ld = nx * Ldx + ny * Ldy + nz * Ldz
    # universal-joint frame: v = n x u / |n x u| (second axis), c = u x v, c' = n x v; n . c = |n x u|
    ux, uy, uz = u
    wvx, wvy, wvz = ny * uz - nz * uy, nz * ux - nx * uz, nx * uy - ny * ux
    s = sqrt(wvx * wvx + wvy * wvy + wvz * wvz)
    inv_s = 1.0 / s
    vx, vy, vz = wvx * inv_s, wvy * inv_s, wvz * inv_s
    cx, cy, cz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
    cpx, cpy, cpz = ny * vz - nz * vy, nz * vx - nx * vz, nx * vy - ny * vx
    # eq (15): the angular velocity perpendicular to the leg, n x L' / l
    opx = (ny * Ldz - nz * Ldy) * inv_l
    opy = (nz * Ldx - nx * Ldz) * inv_l
    opz = (nx * Ldy - ny * Ldx) * inv_l
    if spin:
        # eqs (14), (16): the spin about n fixed by omega_i . c_i = 0
        w_n = -(opx * cx + opy * cy + opz * cz) * inv_s
        olx, oly, olz = opx + w_n * nx, opy + w_n * ny, opz + w_n * nz
    else:
        olx, oly, olz = opx, opy, opz
    # eqs (11)-(13): omega_i = w_u u_i + w_v v_i
    w_u = olx * ux + oly * uy + olz * uz
    w_v = olx * vx + oly * vy + olz * vz
    # n' = omega_i x n_i  (= (L' - l' n) / l)
    ndx, ndy, ndz = oly * nz - olz * ny, olz * nx - olx * nz, olx * ny - oly * nx
    # eq (8) from L = l n differentiated twice: l'' = n . L'' + l |n'|^2
    nd2 = ndx * ndx + ndy * ndy + ndz * ndz
    ldd = nx * Lddx + ny * Lddy + nz * Lddz + l * nd2
    # eq (22): alpha_perp = n x (L'' - w x (w x L) - 2 l' w x n) / l, with w x L = l n'
    kx = l * (oly * ndz - olz * ndy) + 2.0 * ld * ndx
    ky = l * (olz * ndx - olx * ndz) + 2.0 * ld * ndy
    kz = l * (olx * ndy - oly * ndx) + 2.0 * ld * ndz
    rx, ry, rz = Lddx - kx, Lddy - ky, Lddz - kz
    apx = (ny * rz - nz * ry) * inv_l
    apy = (nz * rx - nx * rz) * inv_l
    apz = (nx * ry - ny * rx) * inv_l
    if spin:
        # eqs (17), (21), (23), (24): alpha_i . c_i = w_u w_v fixes the axial part
        a_n = (w_u * w_v - (apx * cx + apy * cy + apz * cz)) * inv_s
        alx, aly, alz = apx + a_n * nx, apy + a_n * ny, apz + a_n * nz
    else:
        alx, aly, alz = apx, apy, apz
    # n'' = alpha_i x n_i + omega_i x n'
    nddx = (aly * nz - alz * ny) + (oly * ndz - olz * ndy)
    nddy = (alz * nx - alx * nz) + (olz * ndx - olx * ndz)
    nddz = (alx * ny - aly * nx) + (olx * ndy - oly * ndx)
    return LegKinematics((qx, qy, qz), (Lx, Ly, Lz), l, (nx, ny, nz), ld, ldd, (vx, vy, vz), (cx, cy, cz),
                         (cpx, cpy, cpz), s, (olx, oly, olz), (alx, aly, alz), w_u, w_v, (ndx, ndy, ndz),
                         (nddx, nddy, nddz))


@dataclass(frozen=True)
class LegGeometry:
    """Per-leg constant vectors as component tuples: floats for leg ``i`` or (6,) arrays."""

    b: v3.Vec
    u: v3.Vec
    p: v3.Vec

    @staticmethod
    def of(params: PlatformParams, leg: int | None = None) -> LegGeometry:
        def comp(a: np.ndarray) -> v3.Vec:
            if leg is None:
                return (a[:, 0].copy(), a[:, 1].copy(), a[:, 2].copy())
            return (float(a[leg, 0]), float(a[leg, 1]), float(a[leg, 2]))

        return LegGeometry(comp(params.base_joints_m), comp(params.base_axes), comp(params.platform_joints_m))


def leg_vectors(params: PlatformParams, pose) -> tuple[np.ndarray, np.ndarray]:
    """Leg lengths (6,) [m] and unit leg vectors (6, 3) at one pose (eqs 1-4).

    >>> from stewart_core import builtin_params
    >>> p = builtin_params("reference")
    >>> lengths, _ = leg_vectors(p, p.home_pose)
    >>> bool(np.all((lengths > p.stroke_min_m) & (lengths < p.stroke_max_m)))
    True
    """
    pose = np.asarray(pose, dtype=float)
    R = rotation_matrix(*pose[3:6])
    L = pose[:3] + params.platform_joints_m @ R.T - params.base_joints_m
    lengths = np.linalg.norm(L, axis=1)
    return lengths, L / lengths[:, None]


__all__ = ["N_LEGS", "LegGeometry", "LegKinematics", "PlatformMotion", "angular_velocity_acceleration",
           "leg_kinematics", "leg_vectors", "platform_motion", "rotation_matrix"]
