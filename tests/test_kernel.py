"""The C kernel (backend "c") against the Python reference (backend "python") and the independent
Kane formulation, on hypothesis-generated irregular platforms and motions.

Agreement rule for "equal to 1e-12 relative": per sample and field, NaN and inf at the same places
(same sign), and every finite value within 1e-12 * max(1, largest |value| of that field in that
sample, SI units); the status identical.  The max(1, .) floor handles values that are zero up to
rounding (e.g. a rate of 1e-17 m/s at rest) without an absolute tolerance per field.

Near the U-joint singularity (NEAR_SINGULAR samples, s = min |n_i x u_i| < 0.02) the problem itself
amplifies rounding: the spin rate grows like 1/s and the forces like 1/s^2, so a difference of one
rounding in an intermediate (the two backends sum in different orders) grows by about 1/s.  There
the bound is 1e-12 * 0.02 / s (at most 20x, for s >= 1e-3); the leg direction n_i and the U-joint
axis v_i, where the amplification is worst, are computed bitwise identically by both backends.

Sample kinds: regular motions, near the U-joint singularity (1e-3 <= |n x u| < 0.02), exactly at it
(u_i set to the leg's direction), a zero-length leg (a_i = b_i exactly), out of stroke, and an
ill-conditioned Jacobian (1e3 < cond < 5e3).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from independent_dynamics import reference_inverse_dynamics, s_joint_forces_from_legs, u_joint_constraint_moments
from test_dynamics_independent import HYPOTHESIS, floats, irregular_platforms, motions

import stewart_core as sc
from stewart_core import kernel

FIELDS = sc.InverseDynamicsResult._fields[:-1]   # every output but status
RTOL = 1e-12
KANE_RTOL = 1e-9
KINDS = ("regular", "near_singular", "singular", "zero_length", "stroke", "ill_conditioned")


# ---------------------------------------------------------------------------------------------
# comparison


def singularity_factor(params: sc.PlatformParams, poses: np.ndarray) -> np.ndarray:
    """max(1, 0.02 / s) per sample (capped at 20), s = min_i |n_i x u_i| from plain geometry."""
    with np.errstate(divide="ignore", invalid="ignore"):   # a zero-length leg has no direction
        s = np.array([np.min(np.linalg.norm(np.cross(sc.leg_vectors(params, pose)[1], params.base_axes), axis=1))
                      for pose in poses])
        return np.clip(np.nan_to_num(sc.UJOINT_MIN_SIN / s, nan=20.0, posinf=20.0), 1.0, 20.0)


def assert_fields_agree(a: sc.InverseDynamicsResult, b: sc.InverseDynamicsResult, rtol: float = RTOL,
                        what: str = "", factor: np.ndarray | float = 1.0) -> None:
    """The agreement rule of the module docstring, for batch results (leading axis N); ``factor``
    (per sample) widens the bound near the U-joint singularity."""
    np.testing.assert_array_equal(np.asarray(a.status), np.asarray(b.status), err_msg=f"{what} status")
    n = len(np.asarray(a.status))
    factor = np.broadcast_to(np.asarray(factor, dtype=float), (n,))[:, None]
    for name in FIELDS:
        x = np.asarray(getattr(a, name), dtype=float).reshape(n, -1)
        y = np.asarray(getattr(b, name), dtype=float).reshape(n, -1)
        np.testing.assert_array_equal(np.isnan(x), np.isnan(y), err_msg=f"{what} {name}: NaN positions")
        np.testing.assert_array_equal(np.where(np.isinf(x), x, 0), np.where(np.isinf(y), y, 0),
                                      err_msg=f"{what} {name}: inf positions")
        finite = np.isfinite(y)
        scale = np.maximum(1.0, np.max(np.where(finite, np.abs(y), 0.0), axis=1, keepdims=True))
        with np.errstate(invalid="ignore"):
            err = np.where(finite, np.abs(x - y), 0.0) / (scale * factor)
        assert np.max(err) <= rtol, f"{what} {name}: relative error {np.max(err):.3e} > {rtol:g} (sample " \
                                    f"{int(np.argmax(np.max(err, axis=1)))})"


def assert_bitwise_equal(single: sc.InverseDynamicsResult, batch: sc.InverseDynamicsResult, k: int) -> None:
    assert int(single.status) == int(batch.status[k])
    for name in FIELDS:
        a = np.ascontiguousarray(getattr(single, name), dtype=float)
        b = np.ascontiguousarray(np.asarray(getattr(batch, name))[k], dtype=float)
        assert a.tobytes() == b.tobytes(), f"{name}, sample {k}: single {a} != batch {b}"


# ---------------------------------------------------------------------------------------------
# strategies


def leg_direction(params: sc.PlatformParams, pose: np.ndarray, leg: int) -> np.ndarray:
    return sc.leg_vectors(params, pose)[1][leg]


def with_axis(params: sc.PlatformParams, leg: int, axis: np.ndarray) -> sc.PlatformParams:
    axes = params.base_axes.copy()
    axes[leg] = axis
    try:
        return params.replace(base_axes=axes)
    except sc.ParameterError:     # e.g. the new axis is parallel to the leg at the home pose
        assume(False)
        raise


def exact_zero_length_pose(params: sc.PlatformParams, leg: int) -> np.ndarray:
    """Zero angles and X with (X + p_i) - b_i == 0 exactly in floating point (the kernel's order)."""
    b, p = params.base_joints_m[leg], params.platform_joints_m[leg]
    x = b - p
    for j in range(3):
        for _ in range(8):
            if (x[j] + p[j]) - b[j] == 0.0:
                break
            x[j] = np.nextafter(x[j], np.inf if (x[j] + p[j]) - b[j] < 0 else -np.inf)
        assume((x[j] + p[j]) - b[j] == 0.0)
    return np.concatenate([x, [0.0, 0.0, 0.0]])


def ill_conditioned_platform(params: sc.PlatformParams, jitter: np.ndarray) -> sc.PlatformParams:
    """Legs almost vertical (base joints below the platform joints, offset by eps * jitter): the
    Jacobian is singular for eps = 0 and its condition number grows like 1/eps; eps is tuned so that
    cond is about 2000 at the home pose (measured with numpy on the plain geometry)."""
    top = params.platform_joints_m
    height = 0.5 * (params.stroke_min_m + params.stroke_max_m)
    home = np.array([0.0, 0.0, height, 0.0, 0.0, 0.0])
    axes = np.column_stack([-top[:, 1], top[:, 0], np.zeros(6)])
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)        # horizontal, far from the vertical legs
    eps = 1e-3
    for _ in range(20):
        base = top + eps * jitter
        base[:, 2] = 0.0
        L = home[:3] + top - base
        n = L / np.linalg.norm(L, axis=1, keepdims=True)
        A = np.concatenate([n, np.cross(top, n) / params.characteristic_length_m], axis=1).T
        cond = np.linalg.cond(A, 1)
        assume(np.isfinite(cond))           # a jitter that leaves the legs exactly singular
        if 1600.0 < cond < 2500.0:          # the base above is the one measured: stop here
            break
        eps *= cond / 2000.0
    else:
        assume(False)                       # a jitter for which cond does not follow 1/eps
    try:
        return params.replace(base_joints_m=base, base_axes=axes, home_pose=home)
    except sc.ParameterError:
        assume(False)
        raise


@st.composite
def cases(draw, kind: str | None = None):
    """(params, poses, pose_dots, pose_ddots, f_ext, m_ext, variant) with 4 samples of one kind."""
    params = draw(irregular_platforms())
    kind = kind or draw(st.sampled_from(KINDS))
    variant = draw(st.sampled_from(list(sc.Variant)))
    leg = draw(st.integers(0, 5))
    if kind == "ill_conditioned":
        params = ill_conditioned_platform(params, np.array(draw(st.lists(floats(-1, 1), min_size=18,
                                                                         max_size=18))).reshape(6, 3))
    samples = [draw(motions(params)) for _ in range(4)]
    poses = np.array([m.pose for m in samples])
    dots = np.array([m.pose_dot for m in samples])
    ddots = np.array([m.pose_ddot for m in samples])
    f_ext = np.array([m.f_ext_N for m in samples])
    m_ext = np.array([m.m_ext_N_m for m in samples])
    if kind == "ill_conditioned":
        poses = params.home_pose + 1e-4 * (poses - params.home_pose)
        dots *= 0.1
    elif kind in ("near_singular", "singular"):
        # leg `leg`'s U axis at angle theta from that leg's direction in sample 0
        n = leg_direction(params, poses[0], leg)
        e = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
        e /= np.linalg.norm(e)
        theta = 0.0 if kind == "singular" else math.asin(draw(floats(1e-3, 0.019)))
        params = with_axis(params, leg, math.cos(theta) * n + math.sin(theta) * e)
        poses[1:] = poses[0]           # a few rates and accelerations at that pose
    elif kind == "zero_length":
        poses[0] = exact_zero_length_pose(params, leg)
    elif kind == "stroke":
        # a stroke just wider than the home pose needs: the motion leaves it (checked geometrically)
        lengths = sc.leg_vectors(params, params.home_pose)[0]
        try:
            params = params.replace(stroke_min_m=0.999 * lengths.min(), stroke_max_m=1.001 * lengths.max())
        except sc.ParameterError:
            assume(False)
        for pose in poses:
            lengths = sc.leg_vectors(params, pose)[0]
            assume(np.any((lengths < params.stroke_min_m) | (lengths > params.stroke_max_m)))
    return params, poses, dots, ddots, f_ext, m_ext, variant, kind


def both(params, poses, dots, ddots, f_ext, m_ext, variant):
    c = sc.inverse_dynamics_batch(params, poses, dots, ddots, f_ext, m_ext, variant=variant)
    py = sc.inverse_dynamics_batch(params, poses, dots, ddots, f_ext, m_ext, variant=variant, backend="python")
    return c, py


# ---------------------------------------------------------------------------------------------
# kernel == reference


@settings(HYPOTHESIS, max_examples=120)
@given(case=cases())
def test_kernel_matches_python_reference(case):
    params, poses, dots, ddots, f_ext, m_ext, variant, kind = case
    c, py = both(params, poses, dots, ddots, f_ext, m_ext, variant)
    assert_fields_agree(c, py, what=f"{kind}/{variant}", factor=singularity_factor(params, poses))


@pytest.mark.parametrize("kind", KINDS)
@settings(HYPOTHESIS, max_examples=6)
@given(data=st.data())
def test_every_sample_kind_is_exercised_and_agrees(kind, data):
    """Each kind really produces its condition (so the comparison above covers it)."""
    params, poses, dots, ddots, f_ext, m_ext, variant, _ = data.draw(cases(kind))
    c, py = both(params, poses, dots, ddots, f_ext, m_ext, variant)
    assert_fields_agree(c, py, what=f"{kind}/{variant}", factor=singularity_factor(params, poses))
    s0 = int(py.status[0])
    if kind == "near_singular":
        assert s0 & sc.Status.NEAR_SINGULAR and np.all(np.isfinite(py.actuator_force_N[0]))
    elif kind in ("singular", "zero_length"):
        assert s0 & sc.Status.NEAR_SINGULAR and np.all(np.isnan(py.actuator_force_N[0]))
        if kind == "zero_length":
            assert py.leg_length_m[0].min() == 0.0 and s0 & sc.Status.STROKE_LIMIT
    elif kind == "stroke":
        assert np.all(py.status & sc.Status.STROKE_LIMIT)
    elif kind == "ill_conditioned":
        assert np.all(py.status & sc.Status.ILL_CONDITIONED) and np.all(py.jacobian_cond < 5e3)


@settings(HYPOTHESIS, max_examples=40)
@given(case=cases())
def test_kernel_single_equals_kernel_batch_bitwise(case):
    params, poses, dots, ddots, f_ext, m_ext, variant, _ = case
    batch = sc.inverse_dynamics_batch(params, poses, dots, ddots, f_ext, m_ext, variant=variant)
    shared_wrench = sc.inverse_dynamics_batch(params, poses, dots, ddots, f_ext[0], m_ext[0], variant=variant)
    for k in range(len(poses)):
        assert_bitwise_equal(sc.inverse_dynamics(params, poses[k], dots[k], ddots[k], f_ext[k], m_ext[k],
                                                 variant=variant), batch, k)
        assert_bitwise_equal(sc.inverse_dynamics(params, list(poses[k]), tuple(dots[k]), ddots[k], f_ext[0],
                                                 m_ext[0].tolist(), variant=variant), shared_wrench, k)


# ---------------------------------------------------------------------------------------------
# kernel == independent Kane formulation


@pytest.mark.parametrize("variant", ["full", "massless_legs"])
@settings(HYPOTHESIS, max_examples=30)
@given(params=irregular_platforms(), data=st.data())
def test_kernel_matches_kane_formulation(variant, params, data):
    motion = data.draw(motions(params))
    massless = variant == "massless_legs"
    ref = reference_inverse_dynamics(params, motion.pose, motion.pose_dot, motion.pose_ddot, motion.f_ext_N,
                                     motion.m_ext_N_m, massless_legs=massless)
    n = ref.leg_frame[..., 0]
    assume(np.min(np.linalg.norm(np.cross(n, params.base_axes), axis=1)) > 0.1)
    res = sc.inverse_dynamics(params, motion.pose, motion.pose_dot, motion.pose_ddot, motion.f_ext_N,
                              motion.m_ext_N_m, variant=variant)
    assume(res.status == 0)
    s_forces = s_joint_forces_from_legs(params, ref)
    expected = {"actuator_force_N": ref.actuator_force_N, "leg_length_m": ref.leg_length_m,
                "leg_rate_m_s": ref.leg_rate_m_s, "leg_accel_m_s2": ref.leg_accel_m_s2,
                "joint_force_N": s_forces, "ujoint_moment_N_m": u_joint_constraint_moments(params, ref, s_forces),
                "platform_joints_m": ref.platform_joints_m}
    for name, want in expected.items():
        got = getattr(res, name)
        scale = max(1.0, float(np.max(np.abs(want))))
        err = float(np.max(np.abs(got - want))) / scale
        assert err <= KANE_RTOL, f"{variant} {name}: relative error {err:.3e} vs Kane"


# ---------------------------------------------------------------------------------------------
# the singularity case of issue 7


def issue_singularity_case():
    """Reference platform, pose = home + (0.05, 0.02, 0.03, 0.05, 0.02, 0.2), leg 1's base axis set
    to that leg's direction, pose_dot = 0.1, pose_ddot = 0.2 everywhere."""
    p = sc.builtin_params("reference")
    pose = p.home_pose + np.array([0.05, 0.02, 0.03, 0.05, 0.02, 0.2])
    axes = p.base_axes.copy()
    axes[0] = sc.leg_vectors(p, pose)[1][0]
    return p.replace(base_axes=axes), pose, np.full(6, 0.1), np.full(6, 0.2)


@pytest.mark.parametrize("backend", ["c", "python"])
def test_exact_ujoint_singularity_of_the_issue_every_field(backend):
    params, pose, dot, ddot = issue_singularity_case()
    single = sc.inverse_dynamics(params, pose, dot, ddot, backend=backend)
    batch = sc.inverse_dynamics_batch(params, pose[None], dot, ddot, backend=backend)
    # the rule: forces NaN, NEAR_SINGULAR; kinematics and the condition number kept
    assert single.status == sc.Status.NEAR_SINGULAR and batch.status.tolist() == [sc.Status.NEAR_SINGULAR]
    for name in ("actuator_force_N", "joint_force_N", "ujoint_moment_N_m"):
        assert np.all(np.isnan(getattr(single, name))) and np.all(np.isnan(getattr(batch, name))), name

    def pose_at(t):   # the motion through `pose` with these rates and accelerations
        return pose + dot * t + 0.5 * ddot * t * t

    def lengths(t):
        return sc.leg_vectors(params, pose_at(t))[0]

    h = 1e-4
    rate = (lengths(-2 * h) - 8 * lengths(-h) + 8 * lengths(h) - lengths(2 * h)) / (12 * h)
    h2 = 1e-3
    accel = (-lengths(2 * h2) + 16 * lengths(h2) - 30 * lengths(0) + 16 * lengths(-h2) - lengths(-2 * h2)) / (
        12 * h2 * h2)
    _, n = sc.leg_vectors(params, pose)
    R = sc.rotation_matrix(*pose[3:])
    q = params.platform_joints_m @ R.T
    A = np.concatenate([n, np.cross(q, n) / params.characteristic_length_m], axis=1).T
    for res in (single, batch):
        np.testing.assert_allclose(np.reshape(res.leg_length_m, 6), lengths(0.0), rtol=0, atol=1e-15)
        np.testing.assert_allclose(np.reshape(res.leg_rate_m_s, 6), rate, rtol=0, atol=1e-9)
        np.testing.assert_allclose(np.reshape(res.leg_accel_m_s2, 6), accel, rtol=0, atol=1e-6)
        np.testing.assert_allclose(np.reshape(res.platform_joints_m, (6, 3)), pose[:3] + q, rtol=0, atol=1e-15)
        assert float(np.reshape(res.jacobian_cond, ())) == pytest.approx(np.linalg.cond(A, 1), rel=1e-12)
    assert_fields_agree(sc.inverse_dynamics_batch(params, pose[None], dot, ddot, backend="c"),
                        sc.inverse_dynamics_batch(params, pose[None], dot, ddot, backend="python"))


# ---------------------------------------------------------------------------------------------
# NON_FINITE


HUGE = [("pose_dot", dict(pose_dot=np.full(6, 1e154))), ("m_ext", dict(m_ext=np.full(3, 1e308))),
("pose_ddot", dict(pose_ddot=np.full(6, 1e308))),
        ("pose", dict(pose=np.full(6, 1e300)))]


@pytest.mark.parametrize("backend", ["c", "python"])
@pytest.mark.parametrize("label,inputs", HUGE, ids=[h[0] for h in HUGE])
def test_overflow_of_finite_inputs_is_flagged_non_finite(backend, label, inputs):
    p = sc.builtin_params("reference")
    args = dict(pose=p.home_pose, pose_dot=np.zeros(6), pose_ddot=np.zeros(6), f_ext=np.zeros(3),
                m_ext=np.zeros(3)) | inputs
    res = sc.inverse_dynamics(p, args["pose"], args["pose_dot"], args["pose_ddot"], args["f_ext"], args["m_ext"],
                              backend=backend)
    assert not all(np.all(np.isfinite(f)) for f in res[:-1]), "the case should overflow"
    assert res.status & sc.Status.NON_FINITE, f"{label}: status {res.status!r}"
    batch = sc.inverse_dynamics_batch(p, *(np.asarray(args[k])[None] for k in ("pose", "pose_dot", "pose_ddot",
                                                                                "f_ext", "m_ext")),
                                      backend=backend)
    assert int(batch.status[0]) == int(res.status)


@settings(HYPOTHESIS, max_examples=60)
@given(exponents=st.lists(st.integers(-5, 308), min_size=24, max_size=24),
       signs=st.lists(st.sampled_from([-1.0, 1.0]), min_size=24, max_size=24))
def test_a_non_finite_output_is_always_explained_by_the_status(exponents, signs):
    """Finite inputs of any magnitude (the pose stays at home): an inf/NaN output always comes with
    NON_FINITE (no leg is degenerate here), in both backends."""
    p = sc.builtin_params("irregular")
    x = np.array(signs) * 10.0 ** np.array(exponents, dtype=float) * 0.37
    args = (p.home_pose + x[:6] * 1e-300, x[6:12], x[12:18], x[18:21], x[21:24])
    for backend in ("c", "python"):
        res = sc.inverse_dynamics(p, *args, backend=backend)
        finite = all(np.all(np.isfinite(f)) for f in res[:-1])
        assert bool(res.status & sc.Status.NON_FINITE) == (not finite), (backend, res.status)


# ---------------------------------------------------------------------------------------------
# invalid inputs and backends


@pytest.mark.parametrize("backend", ["c", "python"])
def test_nan_inputs_raise_input_error_naming_input_and_sample(backend):
    p = sc.builtin_params("reference")
    z = np.zeros(6)
    with pytest.raises(sc.InputError, match=r"pose_ddot\[4\] \(pitch\).*nan"):
        sc.inverse_dynamics(p, p.home_pose, z, [0, 0, 0, 0, math.nan, 0], backend=backend)
    with pytest.raises(sc.InputError, match=r"f_ext\[2\] \(z\).*inf"):
        sc.inverse_dynamics(p, p.home_pose, z, z, f_ext=(0, 0, math.inf), backend=backend)
    poses = np.tile(p.home_pose, (5, 1))
    m_ext = np.zeros((5, 3))
    m_ext[3, 1] = -math.inf
    with pytest.raises(sc.InputError, match=r"m_ext\[1\] \(y\) at sample 3"):
        sc.inverse_dynamics_batch(p, poses, z, z, m_ext=m_ext, backend=backend)
    with pytest.raises(sc.InputError, match="not a sequence"):
        sc.inverse_dynamics(p, 3.0, z, z, backend=backend)
    with pytest.raises(ValueError, match="backend"):
        sc.inverse_dynamics(p, p.home_pose, z, z, backend="fortran")


def test_kernel_reports_invalid_input_itself():
    """The native FMU sees the kernel's own INVALID_INPUT status (the Python API raises instead)."""
    p = sc.builtin_params("reference")
    m = kernel.model(p, "full")
    block = kernel.new_result_block()
    status = kernel.evaluate(m, p.home_pose, [0.0] * 6, [0, 0, math.nan, 0, 0, 0], (0, 0, 0), (0, 0, 0), block)
    assert status == sc.Status.INVALID_INPUT
    res = kernel.single_result(block)
    assert res.status == status
    assert all(np.all(np.isnan(f)) for f in res[:-1])


def test_results_are_independent_arrays_per_call():
    p = sc.builtin_params("reference")
    z = [0.0] * 6
    a = sc.inverse_dynamics(p, p.home_pose, z, z)
    before = a.actuator_force_N.copy()
    sc.inverse_dynamics(p, p.home_pose + 0.01, z, z)
    np.testing.assert_array_equal(a.actuator_force_N, before)
    assert a.joint_force_N.shape == (6, 3) and isinstance(a.jacobian_cond, float) and isinstance(a.status, int)
