"""Kinematics (paper eqs 1-26) against finite differences of positions and orientations.

Nothing here reuses the library's derivative formulas: lengths and leg orientations are rebuilt
from the pose with plain geometry, then differentiated numerically along an analytic trajectory.
"""

from __future__ import annotations

import numpy as np
import pytest

import stewart_core as sc
from stewart_core.kinematics import angular_velocity_acceleration, leg_kinematics, platform_motion

H_S = 1e-4  # finite-difference step [s]
TIMES_S = (0.0, 0.37, 1.21)


def fd1(f, t, h=H_S):
    """Fourth-order central first derivative."""
    return (-f(t + 2 * h) + 8 * f(t + h) - 8 * f(t - h) + f(t - 2 * h)) / (12 * h)


def fd2(f, t, h=H_S * 10):
    """Fourth-order central second derivative."""
    return (-f(t + 2 * h) + 16 * f(t + h) - 30 * f(t) + 16 * f(t - h) - f(t - 2 * h)) / (12 * h * h)


def geometric_leg_frames(params: sc.PlatformParams, pose) -> np.ndarray:
    """(6, 3, 3) leg frames [n v c'] from geometry only: n along b->a, v = n x u / |n x u|."""
    roll, pitch, yaw = pose[3:6]
    cr, sr, cp, sp, cy, sy = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    R = Rz @ Ry @ Rx
    a = pose[:3] + params.platform_joints_m @ R.T
    n = a - params.base_joints_m
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    v = np.cross(n, params.base_axes)
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    return np.stack([n, v, np.cross(n, v)], axis=-1)


def rotation(pose) -> np.ndarray:
    return sc.rotation_matrix(*pose[3:6])


def vee(skew: np.ndarray) -> np.ndarray:
    return np.array([skew[..., 2, 1], skew[..., 0, 2], skew[..., 1, 0]]).T


def leg_state(params, motion, t, spin=True):
    """The reference's leg kinematics at time t, all legs at once (arrays (6,) and (6, 3))."""
    mot = platform_motion(*(np.asarray(f(t), dtype=float)[None] for f in (motion.pose, motion.pose_dot,
                                                                         motion.pose_ddot)))
    k = leg_kinematics(mot, params.base_joints_m, params.base_axes, params.platform_joints_m, spin)
    return type(k)(*(np.asarray(x)[0] for x in k))


def test_rotation_is_rz_ry_rx():
    # a pure yaw of 90 deg maps x to y; a pure pitch of 90 deg maps z to x; composition order
    assert np.allclose(sc.rotation_matrix(0, 0, np.pi / 2) @ [1, 0, 0], [0, 1, 0])
    assert np.allclose(sc.rotation_matrix(0, np.pi / 2, 0) @ [0, 0, 1], [1, 0, 0])
    r, p, y = 0.3, -0.2, 0.7
    Rx = sc.rotation_matrix(r, 0, 0)
    Ry = sc.rotation_matrix(0, p, 0)
    Rz = sc.rotation_matrix(0, 0, y)
    assert np.allclose(sc.rotation_matrix(r, p, y), Rz @ Ry @ Rx)


@pytest.mark.parametrize("t", TIMES_S)
def test_platform_angular_velocity_and_acceleration_match_rotation_derivative(sine_motion, t):
    m = sine_motion
    w, al = angular_velocity_acceleration(m.pose(t)[3:6], m.pose_dot(t)[3:6], m.pose_ddot(t)[3:6])
    R = rotation(m.pose(t))
    w_fd = vee(fd1(lambda s: rotation(m.pose(s)), t) @ R.T)
    assert np.allclose(w, w_fd, rtol=0, atol=1e-9)

    def omega(s):
        return np.array(angular_velocity_acceleration(m.pose(s)[3:6], m.pose_dot(s)[3:6], m.pose_ddot(s)[3:6])[0])

    assert np.allclose(al, fd1(omega, t), rtol=0, atol=1e-8)


@pytest.mark.parametrize("backend", ["c", "python"])
@pytest.mark.parametrize("t", TIMES_S)
def test_leg_length_rate_and_acceleration(platform, sine_motion, t, backend):
    m = sine_motion
    res = sc.inverse_dynamics(platform, m.pose(t), m.pose_dot(t), m.pose_ddot(t), backend=backend)

    def length(s):
        return sc.leg_vectors(platform, m.pose(s))[0]

    assert np.allclose(res.leg_length_m, length(t), rtol=0, atol=1e-14)
    assert np.allclose(res.leg_rate_m_s, fd1(length, t), rtol=0, atol=1e-9)
    assert np.allclose(res.leg_accel_m_s2, fd2(length, t), rtol=0, atol=2e-6)


@pytest.mark.parametrize("t", TIMES_S)
def test_leg_angular_velocity_and_acceleration_from_leg_orientation(platform, sine_motion, t):
    """omega_i (with its spin about n_i) is the angular velocity of the leg frame [n v c']."""
    m = sine_motion
    k = leg_state(platform, m, t)
    T = geometric_leg_frames(platform, m.pose(t))
    T_dot = fd1(lambda s: geometric_leg_frames(platform, m.pose(s)), t)
    w_fd = vee(T_dot @ np.swapaxes(T, 1, 2))
    w_lib = k.w_leg
    assert np.allclose(w_lib, w_fd, rtol=0, atol=1e-8)
    # the spin is genuinely there (otherwise this test would not distinguish the models)
    spin = np.einsum("ij,ij->i", w_lib, k.n)
    assert np.max(np.abs(spin)) > 1e-3

    def omega_fd(s):
        Ts = geometric_leg_frames(platform, m.pose(s))
        return vee(fd1(lambda r: geometric_leg_frames(platform, m.pose(r)), s, h=1e-5) @ np.swapaxes(Ts, 1, 2))

    assert np.allclose(k.a_leg, fd1(omega_fd, t, h=1e-3), rtol=0, atol=1e-5)


@pytest.mark.parametrize("t", TIMES_S)
def test_no_spin_variant_drops_only_the_axial_component(platform, sine_motion, t):
    k_full = leg_state(platform, sine_motion, t, spin=True)
    k_nospin = leg_state(platform, sine_motion, t, spin=False)
    n = k_full.n
    w_full, w_ns = k_full.w_leg, k_nospin.w_leg
    assert np.allclose(np.einsum("ij,ij->i", w_ns, n), 0, atol=1e-12)
    assert np.allclose(w_full - np.einsum("ij,ij->i", w_full, n)[:, None] * n, w_ns, atol=1e-12)
    # the full model's omega satisfies the U-joint constraint omega . c = 0, the no-spin one does not
    c = k_full.c
    assert np.allclose(np.einsum("ij,ij->i", w_full, c), 0, atol=1e-12)


@pytest.mark.parametrize("t", TIMES_S)
def test_centre_of_mass_accelerations(platform, sine_motion, t):
    """L_d'' = e_d n'' and L_u'' = d2/dt2 [(l - e_u) n] (eqs 25, 26) against positions."""
    m = sine_motion
    k = leg_state(platform, m, t)
    e_d = np.array([part.com_distance_m for part in platform.lower])
    e_u = np.array([part.com_distance_m for part in platform.upper])

    def com_lower(s):
        _, n = sc.leg_vectors(platform, m.pose(s))
        return platform.base_joints_m + e_d[:, None] * n

    def com_upper(s):
        length, n = sc.leg_vectors(platform, m.pose(s))
        return platform.base_joints_m + (length - e_u)[:, None] * n

    ndd, nd, n = k.ndd, k.nd, k.n
    l, ld, ldd = k.l, k.ld, k.ldd
    acc_lower = e_d[:, None] * ndd
    acc_upper = (l - e_u)[:, None] * ndd + 2 * ld[:, None] * nd + ldd[:, None] * n
    assert np.allclose(acc_lower, fd2(com_lower, t), rtol=0, atol=2e-6)
    assert np.allclose(acc_upper, fd2(com_upper, t), rtol=0, atol=2e-6)
