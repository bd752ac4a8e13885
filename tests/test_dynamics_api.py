"""Entry points of the inverse dynamics, both backends: bad input, per-sample status, batch == single."""

from __future__ import annotations

import math

import numpy as np
import pytest

import stewart_core as sc

ZERO6 = np.zeros(6)


@pytest.fixture(params=["c", "python"])
def backend(request) -> str:
    return request.param


def test_nan_and_inf_inputs_raise_naming_the_input(backend):
    p = sc.builtin_params("reference")
    pose = p.home_pose.copy()
    pose[3] = np.nan
    with pytest.raises(sc.InputError, match=r"pose\[3\] \(roll\).*nan") as info:
        sc.inverse_dynamics(p, pose, ZERO6, ZERO6, backend=backend)
    assert info.value.name.startswith("pose[3]") and math.isnan(info.value.value)
    with pytest.raises(sc.InputError, match=r"pose_ddot\[5\] \(yaw\).*inf"):
        sc.inverse_dynamics(p, p.home_pose, ZERO6, [0, 0, 0, 0, 0, np.inf], backend=backend)
    with pytest.raises(sc.InputError, match=r"m_ext\[1\] \(y\)"):
        sc.inverse_dynamics(p, p.home_pose, ZERO6, ZERO6, m_ext=[0, -np.inf, 0], backend=backend)


def test_batch_nan_names_sample_and_column(backend):
    p = sc.builtin_params("reference")
    poses = np.tile(p.home_pose, (10, 1))
    dots = np.zeros((10, 6))
    dots[7, 2] = np.nan
    with pytest.raises(sc.InputError, match=r"pose_dot\[2\] \(z\) at sample 7"):
        sc.inverse_dynamics_batch(p, poses, dots, np.zeros((10, 6)), backend=backend)


def test_wrong_shapes_are_rejected(backend):
    p = sc.builtin_params("reference")
    with pytest.raises(ValueError, match="6 components"):
        sc.inverse_dynamics(p, [0, 0, 1], ZERO6, ZERO6, backend=backend)
    with pytest.raises(ValueError, match=r"shape \(N, 6\)"):
        sc.inverse_dynamics_batch(p, np.zeros((4, 5)), np.zeros((4, 6)), np.zeros((4, 6)), backend=backend)
    with pytest.raises(ValueError, match="variant|valid"):
        sc.inverse_dynamics(p, p.home_pose, ZERO6, ZERO6, variant="bogus", backend=backend)


def test_home_pose_is_ok_and_forces_hold_the_platform_up(platform, backend):
    res = sc.inverse_dynamics(platform, platform.home_pose, ZERO6, ZERO6, backend=backend)
    assert res.status == sc.Status.OK
    assert 1.0 < res.jacobian_cond < sc.JACOBIAN_MAX_COND
    # vertical balance of the platform with massless legs: sum F_act n_z = m_p g
    light = sc.inverse_dynamics(platform.replace(friction_universal_N_m_s=0.0, friction_spherical_N_m_s=0.0),
                                platform.home_pose, ZERO6, ZERO6, variant="massless_legs", backend=backend)
    _, n = sc.leg_vectors(platform, platform.home_pose)
    weight = -platform.platform_mass_kg * platform.gravity_m_s2[2]
    assert np.sum(light.actuator_force_N * n[:, 2]) == pytest.approx(weight, rel=1e-12)


def test_stroke_limit_is_flagged_per_sample(backend):
    p = sc.builtin_params("reference")
    poses = np.tile(p.home_pose, (3, 1))
    poses[1, 2] += 0.5     # far above the workspace: legs too long
    poses[2, 2] -= 0.3     # too low: legs too short
    res = sc.inverse_dynamics_batch(p, poses, np.zeros((3, 6)), np.zeros((3, 6)), backend=backend)
    assert res.status.tolist() == [0, sc.Status.STROKE_LIMIT, sc.Status.STROKE_LIMIT]
    assert np.all(np.isfinite(res.actuator_force_N))  # the physics is still defined; the flag says why


def near_singular_params(angle_rad: float) -> sc.PlatformParams:
    """Reference platform with leg 1's U axis at ``angle_rad`` from the leg at the home pose."""
    p = sc.builtin_params("reference")
    _, n = sc.leg_vectors(p, p.home_pose)
    perp = np.cross(n[0], [0.0, 0.0, 1.0])
    perp /= np.linalg.norm(perp)
    axes = p.base_axes.copy()
    axes[0] = math.cos(angle_rad) * n[0] + math.sin(angle_rad) * perp
    return p.replace(base_axes=axes)


def test_near_universal_joint_singularity_is_flagged(backend):
    p = near_singular_params(math.radians(0.5))
    res = sc.inverse_dynamics(p, p.home_pose, ZERO6, ZERO6, backend=backend)
    assert res.status & sc.Status.NEAR_SINGULAR
    safe = near_singular_params(math.radians(10))
    assert not sc.inverse_dynamics(safe, safe.home_pose, ZERO6, ZERO6, backend=backend).status & sc.Status.NEAR_SINGULAR


def test_exact_universal_joint_singularity_gives_nan_not_garbage(backend):
    p = near_singular_params(math.radians(10))
    _, n = sc.leg_vectors(p, p.home_pose)
    # find the pose where leg 1 lies exactly along its axis: move the platform so a_1 - b_1 || u_1
    length = sc.leg_vectors(p, p.home_pose)[0][0]
    a1 = p.base_joints_m[0] + length * p.base_axes[0]
    pose = p.home_pose.copy()
    pose[:3] += a1 - (p.home_pose[:3] + p.platform_joints_m[0])
    single = sc.inverse_dynamics(p, pose, [0.1] * 6, ZERO6, backend=backend)
    batch = sc.inverse_dynamics_batch(p, pose[None], [0.1] * 6, ZERO6, backend=backend)
    for res in (single, batch):
        assert np.asarray(res.status).reshape(-1)[0] & sc.Status.NEAR_SINGULAR
        assert np.all(np.isnan(res.actuator_force_N))


def test_ill_conditioned_jacobian_is_flagged(backend):
    """All legs vertical: no leg can resist a horizontal force, the Jacobian is singular."""
    p = sc.builtin_params("reference")
    base = p.platform_joints_m.copy()
    vertical = p.replace(base_joints_m=base, home_pose=[0, 0, 0.8, 0, 0, 0])
    res = sc.inverse_dynamics(vertical, vertical.home_pose, ZERO6, ZERO6, backend=backend)
    assert res.status & sc.Status.ILL_CONDITIONED
    assert not res.jacobian_cond <= sc.JACOBIAN_MAX_COND


@pytest.mark.parametrize("variant", list(sc.Variant))
def test_batch_equals_single(platform, sine_motion, variant, backend):
    times = np.linspace(0, 2, 57)
    poses = np.array([sine_motion.pose(t) for t in times])
    dots = np.array([sine_motion.pose_dot(t) for t in times])
    ddots = np.array([sine_motion.pose_ddot(t) for t in times])
    f_ext = np.column_stack([np.sin(times), np.cos(times), 5 + times])
    m_ext = np.column_stack([0.1 * times, -0.2 * np.ones_like(times), np.sin(3 * times)])
    batch = sc.inverse_dynamics_batch(platform, poses, dots, ddots, f_ext, m_ext, variant=variant, chunk=16,
                                      backend=backend)
    for s in range(len(times)):
        one = sc.inverse_dynamics(platform, poses[s], dots[s], ddots[s], f_ext[s], m_ext[s], variant=variant,
                                  backend=backend)
        for name, a, b in zip(sc.InverseDynamicsResult._fields, one, batch, strict=True):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b)[s], err_msg=f"{name}, sample {s}")  # bitwise


def test_variants_differ_where_they_should(platform, sine_motion, backend):
    t = 0.4
    args = (sine_motion.pose(t), sine_motion.pose_dot(t), sine_motion.pose_ddot(t))
    full = sc.inverse_dynamics(platform, *args, backend=backend).actuator_force_N
    massless = sc.inverse_dynamics(platform, *args, variant="massless_legs", backend=backend).actuator_force_N
    nospin = sc.inverse_dynamics(platform, *args, variant=sc.Variant.NO_SPIN, backend=backend).actuator_force_N
    assert np.max(np.abs(full - massless)) > 1.0          # legs of several kg matter, N
    assert 0 < np.max(np.abs(full - nospin))              # the spin changes the forces at all
