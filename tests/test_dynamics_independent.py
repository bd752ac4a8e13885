"""Independent physics proof of :func:`stewart_core.inverse_dynamics`.

The reference is :mod:`independent_dynamics` (Kane's method on exact Taylor jets), which shares no code
and no derivation with the library's Newton-Euler implementation.  Random irregular platforms and
random smooth motions are drawn with hypothesis (derandomized, so CI is reproducible).

Checked here:

* actuator forces of the ``full`` and ``massless_legs`` variants equal the Kane solution (1e-6 relative),
  and the reported leg lengths/rates/accelerations and S-joint positions equal the jets' values;
* power balance  sum F_i l_dot_i = d(T + V)/dt + dissipated power - external power;
* massless-leg statics equal J^-T applied to the platform's weight + external wrench;
* ``no_spin`` differs measurably from the exact model when legs have a large axial inertia and the
  platform yaws fast, while ``full`` still matches;
* S-joint reaction forces equal a per-leg Newton-Euler reconstruction and satisfy the platform's
  Newton-Euler equations; U-joint constraint moments equal the leg moment balance;
* batch and single-sample evaluation agree to 1e-12.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from independent_dynamics import (
    N_LEGS,
    dissipated_power_W,
    external_power_W,
    mechanical_energy,
    platform_newton_euler_residual,
    reference_inverse_dynamics,
    rotation_matrix_zyx,
    s_joint_forces_from_legs,
    static_actuator_forces,
    u_joint_constraint_moments,
)

import stewart_core as sc

#: Relative tolerance of model agreement (relative to the largest actuator force, plus a floor).
RTOL = 1e-6
#: Absolute floor of the force tolerance [N].
ATOL_N = 1e-9
#: Minimum |n_i x u_i| accepted for generated platforms and motions (distance from the U singularity).
MIN_UJOINT_SIN = 0.25

HYPOTHESIS = settings(max_examples=40, deadline=None, derandomize=True, database=None,
                      suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow])

finite = {"allow_nan": False, "allow_infinity": False}


def floats(lo: float, hi: float) -> st.SearchStrategy[float]:
    return st.floats(lo, hi, **finite)


def vectors(lo: float, hi: float, n: int = 3) -> st.SearchStrategy[np.ndarray]:
    return st.lists(floats(lo, hi), min_size=n, max_size=n).map(np.array)


# ---------------------------------------------------------------------------------------------
# strategies


@st.composite
def rotations(draw) -> np.ndarray:
    """A rotation matrix from three random Euler angles."""
    angles = draw(vectors(-math.pi, math.pi))
    return rotation_matrix_zyx(*angles)


@st.composite
def inertia_tensors(draw, lo_kg_m2: float, hi_kg_m2: float) -> np.ndarray:
    """SPD inertia with principal moments obeying the triangle inequality, in random axes."""
    a = draw(floats(lo_kg_m2, hi_kg_m2))
    b = draw(floats(lo_kg_m2, hi_kg_m2))
    t = draw(floats(0.05, 0.95))
    c = abs(a - b) + t * (a + b - abs(a - b))
    axes = draw(rotations())
    return axes @ np.diag([a, b, c]) @ axes.T


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


@st.composite
def irregular_platforms(draw) -> sc.PlatformParams:
    """A random, non-symmetric 6-UPS platform (validated by :func:`stewart_core.make_params`).

    Joints start from the classic 6-6 layout (base pairs around 0/120/240 deg, platform pairs around
    60/180/300 deg) and are perturbed independently in angle, radius and height; U axes are random
    unit vectors kept away from the legs; masses, centre-of-mass distances, inertias, friction, the
    platform's centre of mass and the gravity direction are all random.
    """
    base_radius = draw(floats(0.45, 0.7))
    top_radius = draw(floats(0.2, 0.4))
    height = draw(floats(0.6, 1.0))
    half_base = math.radians(draw(floats(8.0, 25.0)))
    half_top = math.radians(draw(floats(8.0, 25.0)))
    jitter = draw(st.lists(floats(-1.0, 1.0), min_size=6 * N_LEGS, max_size=6 * N_LEGS))
    jitter = np.array(jitter).reshape(N_LEGS, 6)
    base, top = [], []
    for i in range(N_LEGS):
        pair, side = divmod(i, 2)
        sign = 1.0 if side else -1.0
        ang_b = math.radians(120.0 * pair) + sign * half_base + math.radians(5.0) * jitter[i, 0]
        ang_p = math.radians(120.0 * pair + 60.0 * sign) - sign * half_top + math.radians(5.0) * jitter[i, 1]
        rb = base_radius * (1.0 + 0.1 * jitter[i, 2])
        rp = top_radius * (1.0 + 0.1 * jitter[i, 3])
        base.append([rb * math.cos(ang_b), rb * math.sin(ang_b), 0.03 * jitter[i, 4]])
        top.append([rp * math.cos(ang_p), rp * math.sin(ang_p), 0.03 * jitter[i, 5]])
    base, top = np.array(base), np.array(top)
    home = np.concatenate([draw(vectors(-0.03, 0.03)) + [0.0, 0.0, height], draw(vectors(-0.05, 0.05))])

    rot = rotation_matrix_zyx(*home[3:])
    legs = home[:3] + top @ rot.T - base
    lengths = np.linalg.norm(legs, axis=1)
    axes_u = []
    for i in range(N_LEGS):
        # random direction in the plane perpendicular to the home leg, tilted towards the leg by at
        # most atan(0.8) = 39 deg, so |n x u| >= 0.78 at home
        n = legs[i] / lengths[i]
        e1 = _unit(np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0]))
        e2 = np.cross(n, e1)
        phi = draw(floats(-math.pi, math.pi))
        axes_u.append(_unit(math.cos(phi) * e1 + math.sin(phi) * e2 + draw(floats(-0.8, 0.8)) * n))

    stroke_max = 1.6 * lengths.max()

    def part() -> sc.LegPart:
        return sc.LegPart(draw(floats(0.3, 8.0)), draw(floats(0.0, 0.6)),
                          draw(inertia_tensors(1e-3, 0.3)))

    lower = [part() for _ in range(N_LEGS)]
    upper = [part() for _ in range(N_LEGS)]
    try:
        return sc.make_params(
            name="hypothesis", base_joints_m=base, base_axes=np.array(axes_u), platform_joints_m=top,
            lower=lower, upper=upper, platform_mass_kg=draw(floats(10.0, 150.0)),
            platform_com_m=draw(vectors(-0.1, 0.1)), platform_inertia_kg_m2=draw(inertia_tensors(0.3, 8.0)),
            friction_universal_N_m_s=draw(floats(0.0, 3.0)), friction_spherical_N_m_s=draw(floats(0.0, 3.0)),
            friction_prismatic_N_s_m=draw(floats(0.0, 500.0)),
            gravity_m_s2=np.concatenate([draw(vectors(-1.0, 1.0, 2)), [-9.81]]),
            stroke_min_m=0.5 * lengths.min(), stroke_max_m=stroke_max, home_pose=home)
    except sc.ParameterError:
        assume(False)
        raise  # unreachable: assume(False) raises


@dataclass(frozen=True)
class Motion:
    """One sample of a smooth motion plus the external wrench (platform frame)."""

    pose: np.ndarray
    pose_dot: np.ndarray
    pose_ddot: np.ndarray
    f_ext_N: np.ndarray
    m_ext_N_m: np.ndarray


@st.composite
def motions(draw, params: sc.PlatformParams, max_yaw_rate_rad_s: float = 6.0) -> Motion:
    """Pose near home; velocities up to 0.8 m/s and 2 rad/s (yaw up to ``max_yaw_rate_rad_s``),
    accelerations up to 8 m/s^2 and 25 rad/s^2 (yaw 40 rad/s^2); wrench up to 300 N, 60 N m."""
    offset = np.concatenate([draw(vectors(-0.05, 0.05)), draw(vectors(-0.12, 0.12, 2)),
                             [draw(floats(-0.4, 0.4))]])
    rates = np.concatenate([draw(vectors(-0.8, 0.8)), draw(vectors(-2.0, 2.0, 2)),
                            [draw(floats(-max_yaw_rate_rad_s, max_yaw_rate_rad_s))]])
    accels = np.concatenate([draw(vectors(-8.0, 8.0)), draw(vectors(-25.0, 25.0, 2)),
                             [draw(floats(-40.0, 40.0))]])
    return Motion(params.home_pose + offset, rates, accels, draw(vectors(-300.0, 300.0)),
                  draw(vectors(-60.0, 60.0)))


@st.composite
def platform_and_motion(draw) -> tuple[sc.PlatformParams, Motion]:
    params = draw(irregular_platforms())
    return params, draw(motions(params))


def run(params: sc.PlatformParams, motion: Motion, variant: str) -> sc.InverseDynamicsResult:
    """Library call; discards samples the library flags (stroke, singularity, conditioning)."""
    result = sc.inverse_dynamics(params, motion.pose, motion.pose_dot, motion.pose_ddot,
                                 f_ext=motion.f_ext_N, m_ext=motion.m_ext_N_m, variant=variant)
    assume(result.status == 0)
    return result


def reference(params: sc.PlatformParams, motion: Motion, massless_legs: bool = False):
    ref = reference_inverse_dynamics(params, motion.pose, motion.pose_dot, motion.pose_ddot,
                                     motion.f_ext_N, motion.m_ext_N_m, massless_legs=massless_legs)
    n = ref.leg_frame[..., 0]
    assume(np.min(np.linalg.norm(np.cross(n, params.base_axes), axis=1)) > MIN_UJOINT_SIN)
    return ref


def force_tolerance(forces_N: np.ndarray) -> float:
    return RTOL * float(np.max(np.abs(forces_N))) + ATOL_N


# ---------------------------------------------------------------------------------------------
# the jets themselves


def test_jet_rotation_is_orthonormal_and_derivatives_match_finite_differences():
    """Sanity check of the reference's machinery: omega from the jets vs central differences."""
    from independent_dynamics import Jet, angular_velocity_jet, rotation_zyx

    angles, rates, accels = np.array([0.3, -0.2, 1.1]), np.array([0.7, -1.3, 4.0]), np.array([2.0, 5.0, -9.0])
    rot = rotation_zyx(*(Jet([angles[k], rates[k], accels[k]]) for k in range(3)))
    np.testing.assert_allclose(rot.value @ rot.value.T, np.eye(3), atol=1e-14)
    omega = angular_velocity_jet(rot)

    def omega_at(t: float) -> np.ndarray:
        a, r = angles + rates * t + 0.5 * accels * t**2, rates + accels * t
        jet = rotation_zyx(*(Jet([a[k], r[k]]) for k in range(3)))
        return angular_velocity_jet(jet).value

    h = 1e-5
    np.testing.assert_allclose(omega.value, omega_at(0.0), atol=1e-14)
    np.testing.assert_allclose(omega.derivs[1], (omega_at(h) - omega_at(-h)) / (2 * h), atol=1e-7)


# ---------------------------------------------------------------------------------------------
# actuator forces


@pytest.mark.parametrize("variant", ["full", "massless_legs"])
@HYPOTHESIS
@given(case=platform_and_motion())
def test_actuator_forces_match_kane_formulation(variant, case):
    params, motion = case
    result = run(params, motion, variant)
    ref = reference(params, motion, massless_legs=(variant == "massless_legs"))
    tol = force_tolerance(ref.actuator_force_N)
    err = np.max(np.abs(result.actuator_force_N - ref.actuator_force_N))
    assert err <= tol, (f"{variant}: max |F_lib - F_kane| = {err:.3e} N, tolerance {tol:.3e} N; "
                        f"F_kane = {ref.actuator_force_N}, F_lib = {result.actuator_force_N}")
    np.testing.assert_allclose(result.leg_length_m, ref.leg_length_m, rtol=0, atol=1e-12)
    np.testing.assert_allclose(result.leg_rate_m_s, ref.leg_rate_m_s, rtol=0, atol=1e-11)
    np.testing.assert_allclose(result.leg_accel_m_s2, ref.leg_accel_m_s2, rtol=0, atol=1e-9)
    np.testing.assert_allclose(result.platform_joints_m, ref.platform_joints_m, rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", sc.BUILTIN_PLATFORMS)
@pytest.mark.parametrize("variant", ["full", "massless_legs"])
def test_builtin_platforms_match_kane_formulation(name, variant):
    """The shipped platforms, five seeded random motions each (fast yaw included)."""
    params = sc.builtin_params(name)
    rng = np.random.default_rng(20240601)
    for _ in range(5):
        pose = params.home_pose + rng.uniform(-1, 1, 6) * [0.04, 0.04, 0.04, 0.1, 0.1, 0.3]
        pose_dot = rng.uniform(-1, 1, 6) * [0.5, 0.5, 0.5, 1.5, 1.5, 6.0]
        pose_ddot = rng.uniform(-1, 1, 6) * [5.0, 5.0, 5.0, 20.0, 20.0, 40.0]
        f_ext, m_ext = rng.uniform(-200, 200, 3), rng.uniform(-40, 40, 3)
        result = sc.inverse_dynamics(params, pose, pose_dot, pose_ddot, f_ext=f_ext, m_ext=m_ext,
                                     variant=variant)
        assert result.status == 0
        ref = reference_inverse_dynamics(params, pose, pose_dot, pose_ddot, f_ext, m_ext,
                                         massless_legs=(variant == "massless_legs"))
        np.testing.assert_allclose(result.actuator_force_N, ref.actuator_force_N, rtol=0,
                                   atol=force_tolerance(ref.actuator_force_N))


@pytest.mark.parametrize("variant", ["full", "massless_legs"])
@HYPOTHESIS
@given(case=platform_and_motion())
def test_power_balance(variant, case):
    """sum F_i l_dot_i = dT/dt + dV/dt + P_dissipated - P_external (library forces, reference energy)."""
    params, motion = case
    massless = variant == "massless_legs"
    result = run(params, motion, variant)
    ref = reference(params, motion, massless_legs=massless)
    energy = mechanical_energy(params, motion.pose, motion.pose_dot, motion.pose_ddot, massless_legs=massless)
    p_act = float(result.actuator_force_N @ ref.leg_rate_m_s)
    p_diss = dissipated_power_W(params, ref)
    p_ext = external_power_W(ref, motion.pose_dot, motion.f_ext_N, motion.m_ext_N_m)
    p_balance = energy.kinetic_rate_W + energy.potential_rate_W + p_diss - p_ext
    scale_W = (float(np.sum(np.abs(result.actuator_force_N * ref.leg_rate_m_s))) + abs(energy.kinetic_rate_W)
               + abs(energy.potential_rate_W) + p_diss + abs(p_ext))
    assert abs(p_act - p_balance) <= RTOL * scale_W + 1e-9, (
        f"actuator power {p_act:.9g} W vs dT/dt {energy.kinetic_rate_W:.6g} + dV/dt "
        f"{energy.potential_rate_W:.6g} + P_diss {p_diss:.6g} - P_ext {p_ext:.6g} = {p_balance:.9g} W")


@HYPOTHESIS
@given(params=irregular_platforms(), data=st.data())
def test_massless_statics_equal_inverse_jacobian_transpose(params, data):
    """Zero friction, zero velocity and acceleration, massless legs: F = -J^-T (weight + external)."""
    params = params.replace(friction_universal_N_m_s=0.0, friction_spherical_N_m_s=0.0,
                            friction_prismatic_N_s_m=0.0)
    motion = data.draw(motions(params))
    still = np.zeros(6)
    result = sc.inverse_dynamics(params, motion.pose, still, still, f_ext=motion.f_ext_N,
                                 m_ext=motion.m_ext_N_m, variant="massless_legs")
    assume(result.status == 0)
    expected = static_actuator_forces(params, motion.pose, motion.f_ext_N, motion.m_ext_N_m)
    np.testing.assert_allclose(result.actuator_force_N, expected, rtol=0, atol=force_tolerance(expected))


# ---------------------------------------------------------------------------------------------
# the no-spin approximation


def spinning_leg_platform() -> sc.PlatformParams:
    """The irregular platform with legs whose axial inertia (about n) is large: I_nn = 1.8 kg m^2 =
    0.9 (I_vv + I_cc), the largest principal moment (still a physical body)."""
    base = sc.builtin_params("irregular")
    axial = np.diag([1.8, 1.0, 1.0])

    def heavy(part: sc.LegPart) -> sc.LegPart:
        return sc.LegPart(part.mass_kg, part.com_distance_m, axial)

    return base.replace(lower=tuple(heavy(p) for p in base.lower), upper=tuple(heavy(p) for p in base.upper))


def test_no_spin_differs_from_full_model_with_large_axial_inertia_and_fast_yaw():
    """The no-spin approximation drops the legs' spin about n.  With I_nn large and the platform
    yawing fast (8 rad/s) the forces change by far more than 1 %: measured on this case,
    max |F_no_spin - F_kane| = 15.1 % of max |F_kane| = 375 N, while "full" matches the Kane solution
    to rounding (~4e-16 relative)."""
    params = spinning_leg_platform()
    motion = Motion(params.home_pose + [0.0, 0.0, 0.0, 0.0, 0.0, 0.2],
                    np.array([0.1, -0.05, 0.0, 0.3, -0.2, 8.0]),
                    np.array([0.5, 0.0, -1.0, 2.0, 1.0, 0.0]), np.zeros(3), np.zeros(3))
    full = sc.inverse_dynamics(params, motion.pose, motion.pose_dot, motion.pose_ddot, variant="full")
    no_spin = sc.inverse_dynamics(params, motion.pose, motion.pose_dot, motion.pose_ddot, variant="no_spin")
    assert full.status == 0 and no_spin.status == 0
    ref = reference_inverse_dynamics(params, motion.pose, motion.pose_dot, motion.pose_ddot)
    scale = float(np.max(np.abs(ref.actuator_force_N)))
    assert np.max(np.abs(full.actuator_force_N - ref.actuator_force_N)) <= force_tolerance(ref.actuator_force_N)
    deviation = float(np.max(np.abs(no_spin.actuator_force_N - ref.actuator_force_N))) / scale
    assert deviation > 0.05, f"no_spin deviates only {100 * deviation:.3f} % of the force scale {scale:.4g} N"
    assert deviation < 0.5, f"no_spin deviates {100 * deviation:.3f} % (implausibly large)"


# ---------------------------------------------------------------------------------------------
# joint reactions


@pytest.mark.parametrize("variant", ["full", "massless_legs"])
@HYPOTHESIS
@given(case=platform_and_motion())
def test_joint_reactions(variant, case):
    """S-joint forces (on the legs, world frame) vs the legs' own Newton-Euler, the platform's
    Newton-Euler equations, and the U joints' constraint moments vs the whole-leg moment balance."""
    params, motion = case
    massless = variant == "massless_legs"
    result = run(params, motion, variant)
    ref = reference(params, motion, massless_legs=massless)
    s_forces = s_joint_forces_from_legs(params, ref)
    force_tol = force_tolerance(result.joint_force_N)
    np.testing.assert_allclose(result.joint_force_N, s_forces, rtol=0, atol=force_tol)

    force_res, moment_res = platform_newton_euler_residual(params, ref, result.joint_force_N,
                                                           motion.f_ext_N, motion.m_ext_N_m)
    lever_m = float(np.max(np.linalg.norm(ref.platform_joints_m - ref.states.com_m[0], axis=1)))
    assert np.max(np.abs(force_res)) <= force_tol, f"platform force residual {force_res} N"
    assert np.max(np.abs(moment_res)) <= force_tol * lever_m + ATOL_N, f"platform moment residual {moment_res}"

    moments = u_joint_constraint_moments(params, ref, s_forces)
    moment_tol = force_tol * float(np.max(ref.leg_length_m)) + ATOL_N
    np.testing.assert_allclose(result.ujoint_moment_N_m, moments, rtol=0, atol=moment_tol)


# ---------------------------------------------------------------------------------------------
# batch vs single


FIELDS = ("actuator_force_N", "leg_length_m", "leg_rate_m_s", "leg_accel_m_s2", "joint_force_N",
          "ujoint_moment_N_m", "platform_joints_m", "jacobian_cond")


@pytest.mark.parametrize("variant", ["full", "no_spin", "massless_legs"])
@settings(HYPOTHESIS, max_examples=15)
@given(params=irregular_platforms(), data=st.data())
def test_batch_matches_single(variant, params, data):
    samples = [data.draw(motions(params)) for _ in range(4)]
    stack = {name: np.array([getattr(m, name) for m in samples])
             for name in ("pose", "pose_dot", "pose_ddot", "f_ext_N", "m_ext_N_m")}
    batch = sc.inverse_dynamics_batch(params, stack["pose"], stack["pose_dot"], stack["pose_ddot"],
                                      f_ext=stack["f_ext_N"], m_ext=stack["m_ext_N_m"], variant=variant)
    for k, m in enumerate(samples):
        single = sc.inverse_dynamics(params, m.pose, m.pose_dot, m.pose_ddot, f_ext=m.f_ext_N,
                                     m_ext=m.m_ext_N_m, variant=variant)
        assert int(batch.status[k]) == int(single.status)
        for name in FIELDS:
            a, b = np.asarray(getattr(batch, name))[k], np.asarray(getattr(single, name))
            scale = float(np.max(np.abs(b))) if np.all(np.isfinite(b)) else 1.0
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-12 * scale + 1e-300, err_msg=f"{name}, sample {k}")
