"""The forward dynamics (sc.forward_dynamics, sc.mass_matrix; kernel/sk_forward.c and the numpy reference).

What is proven here:

* FD(ID(q, q', q'')) = q'' to 1e-10 on random platforms (hypothesis-generated irregular ones and the
  built-ins with perturbed mass properties and geometry) and random motions, every variant, both
  backends; the error is measured in m/s^2 (rotation components times L_c) relative to
  max(|g|, the largest of those accelerations);
* ID(q, q', q'') = M q'' + h, and the kernel's M (forward-mode tangents of sk_jacobian.c) equals the
  reference's (complex step of the numpy model): two independent computations;
* massless legs: M equals the rigid-body expression of the platform alone, M = B^-1 M_O T, derived
  here from Newton-Euler of the platform (B: columns [n_i; q_i x n_i]; M_O: the platform's spatial
  inertia about its origin; T = diag(1, E), E from dR/dtheta R^T), not from the model's code;
* M itself is not symmetric (rows: leg forces, columns: pose accelerations), but J_l^T M, J_l = d l / d q
  (differentiated here from the rotation matrix), is the Lagrangian mass matrix of the mechanism:
  symmetric positive definite for the full and the massless-legs variants; for no_spin it is not
  symmetric (the spin neglected is kinetic energy neglected inconsistently), which is stated, not hidden;
* status: MASS_MATRIX_SINGULAR exactly when cond > MASS_MATRIX_MAX_COND (towards pitch = 90 deg, where
  the Euler rates do not determine omega), NaN and NEAR_SINGULAR at a degenerate leg, the same in
  both backends; batch == single bitwise; bad shapes and NaN inputs are clear errors.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from test_dynamics_independent import HYPOTHESIS, floats, irregular_platforms, motions
from test_kernel import cases

import stewart_core as sc
from stewart_core import vocabulary

BACKENDS = ("c", "python")
FD_RTOL = 1e-10
G_M_S2 = 9.81
BAD = sc.Status.NEAR_SINGULAR | sc.Status.ILL_CONDITIONED | sc.MASS_MATRIX_SINGULAR


# ---------------------------------------------------------------------------------------------
# platforms


@st.composite
def perturbed_builtins(draw) -> sc.PlatformParams:
    """A shipped platform with every mass, inertia and centre of mass scaled or moved and the joints
    moved by up to 1 cm (re-validated by make_params)."""
    p = sc.builtin_params(draw(st.sampled_from(sc.BUILTIN_PLATFORMS)))

    def part(lp: sc.LegPart) -> sc.LegPart:
        return sc.LegPart(lp.mass_kg * draw(floats(0.3, 3.0)), lp.com_distance_m * draw(floats(0.5, 1.5)),
                          lp.inertia_kg_m2 * draw(floats(0.2, 5.0)))

    def jitter(a: np.ndarray, size: float) -> np.ndarray:
        return a + np.array(draw(st.lists(floats(-size, size), min_size=a.size, max_size=a.size))).reshape(a.shape)

    try:
        return p.replace(lower=tuple(part(x) for x in p.lower), upper=tuple(part(x) for x in p.upper),
                         platform_mass_kg=p.platform_mass_kg * draw(floats(0.3, 3.0)),
                         platform_com_m=jitter(p.platform_com_m, 0.05),
                         platform_inertia_kg_m2=p.platform_inertia_kg_m2 * draw(floats(0.3, 3.0)),
                         base_joints_m=jitter(p.base_joints_m, 0.01),
                         platform_joints_m=jitter(p.platform_joints_m, 0.01))
    except sc.ParameterError:
        assume(False)
        raise


platforms = st.one_of(irregular_platforms(), perturbed_builtins())


def accel_error(params: sc.PlatformParams, got: np.ndarray, want: np.ndarray) -> float:
    """max |got - want| in m/s^2 (rotations times L_c) / max(|g|, largest such |want|)."""
    s = np.array([1.0, 1.0, 1.0] + [params.characteristic_length_m] * 3)
    return float(np.max(np.abs((got - want) * s)) / max(G_M_S2, float(np.max(np.abs(want * s)))))


# ---------------------------------------------------------------------------------------------
# independent rigid-body expressions (own derivation, plain numpy)


def rotation(roll: float, pitch: float, yaw: float) -> tuple[np.ndarray, list[np.ndarray]]:
    """R = Rz(yaw) Ry(pitch) Rx(roll) and its three partial derivatives d R / d(roll, pitch, yaw)."""
    def rx(a, d=0):
        c, s = math.cos(a), math.sin(a)
        return np.array([[0, 0, 0], [0, -s, -c], [0, c, -s]]) if d else np.array([[1, 0, 0], [0, c, -s], [0, s, c]])

    def ry(a, d=0):
        c, s = math.cos(a), math.sin(a)
        return np.array([[-s, 0, c], [0, 0, 0], [-c, 0, -s]]) if d else np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])

    def rz(a, d=0):
        c, s = math.cos(a), math.sin(a)
        return np.array([[-s, -c, 0], [c, -s, 0], [0, 0, 0]]) if d else np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])

    R = rz(yaw) @ ry(pitch) @ rx(roll)
    return R, [rz(yaw) @ ry(pitch) @ rx(roll, 1), rz(yaw) @ ry(pitch, 1) @ rx(roll), rz(yaw, 1) @ ry(pitch) @ rx(roll)]


def skew(a: np.ndarray) -> np.ndarray:
    return np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])


def leg_geometry(params: sc.PlatformParams, pose: np.ndarray):
    """q_i = R p_i, n_i, and J_l = d l / d pose (l_i = |X + R p_i - b_i|: d l_i = n_i . d(X + R p_i))."""
    R, dR = rotation(*pose[3:])
    q = params.platform_joints_m @ R.T
    L = pose[:3] + q - params.base_joints_m
    n = L / np.linalg.norm(L, axis=1, keepdims=True)
    J = np.concatenate([n, np.stack([np.einsum("ij,ij->i", n, params.platform_joints_m @ d.T) for d in dR], 1)], 1)
    return q, n, J


def massless_legs_mass_matrix(params: sc.PlatformParams, pose: np.ndarray) -> np.ndarray:
    """Legs without mass only push along n_i (friction is a velocity term): the platform's Newton-Euler
    equations about its origin, in their q''-linear part, are
        sum_i F_i n_i          = m (X'' - r x alpha)
        sum_i F_i q_i x n_i    = m r x X'' + (R I_p R^T - m [r]x [r]x) alpha,     alpha = E theta'' + ...
    i.e. B F = M_O T q'', so M = B^-1 M_O T; E's columns are vee(dR/dtheta_k R^T)."""
    R, dR = rotation(*pose[3:])
    q, n, _ = leg_geometry(params, pose)
    B = np.concatenate([n, np.cross(q, n)], axis=1).T
    m, r = params.platform_mass_kg, R @ params.platform_com_m
    M_O = np.block([[m * np.eye(3), -m * skew(r)],
                    [m * skew(r), R @ params.platform_inertia_kg_m2 @ R.T - m * skew(r) @ skew(r)]])
    E = np.stack([np.array([w[2, 1], w[0, 2], w[1, 0]]) for w in (d @ R.T for d in dR)], axis=1)
    T = np.block([[np.eye(3), np.zeros((3, 3))], [np.zeros((3, 3)), E]])
    return np.linalg.solve(B, M_O @ T)


# ---------------------------------------------------------------------------------------------
# FD(ID) = identity


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("variant", list(sc.Variant))
@settings(HYPOTHESIS, max_examples=15)
@given(params=platforms, data=st.data())
def test_forward_dynamics_inverts_the_inverse_dynamics(params, data, variant, backend):
    m = data.draw(motions(params))
    inv = sc.inverse_dynamics(params, m.pose, m.pose_dot, m.pose_ddot, m.f_ext_N, m.m_ext_N_m, variant=variant,
                              backend=backend)
    assume(not inv.status & BAD)
    fd = sc.forward_dynamics(params, m.pose, m.pose_dot, inv.actuator_force_N, m.f_ext_N, m.m_ext_N_m,
                             variant=variant, backend=backend)
    assume(not fd.status & BAD)
    assert fd.status == inv.status
    assert accel_error(params, fd.pose_ddot, m.pose_ddot) <= FD_RTOL


@pytest.mark.parametrize("variant", list(sc.Variant))
@settings(HYPOTHESIS, max_examples=10)
@given(params=platforms, data=st.data())
def test_mass_matrix_and_bias_reproduce_the_inverse_and_agree_across_backends(params, data, variant):
    """F = M q'' + h; the kernel's M (forward-mode tangents) and the reference's (complex step) agree."""
    m = data.draw(motions(params))
    out = {}
    for backend in BACKENDS:
        r = sc.mass_matrix(params, m.pose, m.pose_dot, m.f_ext_N, m.m_ext_N_m, variant=variant, backend=backend)
        inv = sc.inverse_dynamics(params, m.pose, m.pose_dot, m.pose_ddot, m.f_ext_N, m.m_ext_N_m, variant=variant,
                                  backend=backend)
        assume(not inv.status & BAD)
        assert np.isnan(r.pose_ddot).all()
        force = r.mass_matrix @ m.pose_ddot + r.bias_force_N
        assert np.max(np.abs(force - inv.actuator_force_N)) <= 1e-11 * max(1.0, np.max(np.abs(inv.actuator_force_N)))
        out[backend] = r
    c, py = out["c"], out["python"]
    assert c.status == py.status
    assert np.max(np.abs(c.mass_matrix - py.mass_matrix)) <= 1e-12 * np.max(np.abs(py.mass_matrix))
    assert np.max(np.abs(c.bias_force_N - py.bias_force_N)) <= 1e-12 * max(1.0, np.max(np.abs(py.bias_force_N)))
    assert abs(c.mass_matrix_cond - py.mass_matrix_cond) <= 1e-9 * py.mass_matrix_cond


# ---------------------------------------------------------------------------------------------
# the structure of M


@pytest.mark.parametrize("backend", BACKENDS)
@settings(HYPOTHESIS, max_examples=12)
@given(params=platforms, data=st.data())
def test_massless_legs_mass_matrix_is_the_platform_rigid_body(params, data, backend):
    m = data.draw(motions(params))
    r = sc.mass_matrix(params, m.pose, m.pose_dot, m.f_ext_N, m.m_ext_N_m, variant="massless_legs", backend=backend)
    assume(not r.status & BAD)
    want = massless_legs_mass_matrix(params, m.pose)
    assert np.max(np.abs(r.mass_matrix - want)) <= 1e-10 * np.max(np.abs(want))
    # and the velocities, gravity, friction and wrench are all in h: M does not depend on them
    r0 = sc.mass_matrix(params, m.pose, np.zeros(6), variant="massless_legs", backend=backend)
    np.testing.assert_allclose(r0.mass_matrix, r.mass_matrix, rtol=0, atol=1e-12 * np.max(np.abs(want)))


@pytest.mark.parametrize("variant", ["full", "massless_legs"])
@settings(HYPOTHESIS, max_examples=12)
@given(params=platforms, data=st.data())
def test_lagrangian_mass_matrix_is_symmetric_positive_definite(params, data, variant):
    """J_l^T M is the mass matrix of the kinetic energy in pose coordinates (the virtual power of the
    actuator forces is F . J_l dq'): symmetric, positive definite.  M alone is not symmetric."""
    m = data.draw(motions(params))
    r = sc.mass_matrix(params, m.pose, m.pose_dot, variant=variant)
    assume(not r.status & BAD)
    S = leg_geometry(params, m.pose)[2].T @ r.mass_matrix
    assert np.max(np.abs(S - S.T)) <= 1e-10 * np.max(np.abs(S))
    assert np.linalg.eigvalsh(0.5 * (S + S.T)).min() > 0.0
    assert np.max(np.abs(r.mass_matrix - r.mass_matrix.T)) > 1e-3 * np.max(np.abs(r.mass_matrix))


def test_no_spin_variant_has_no_symmetric_lagrangian_mass_matrix():
    """What the no-spin simplification costs structurally: its J_l^T M is not symmetric (the leg spin
    it drops carries kinetic energy), measured on the shipped irregular platform (~1e-4 relative)."""
    p = sc.builtin_params("irregular")
    pose = p.home_pose + np.array([0.01, -0.02, 0.01, 0.05, -0.04, 0.1])
    asym = {}
    for variant in ("full", "no_spin"):
        S = leg_geometry(p, pose)[2].T @ sc.mass_matrix(p, pose, np.zeros(6), variant=variant).mass_matrix
        asym[variant] = np.max(np.abs(S - S.T)) / np.max(np.abs(S))
    assert asym["full"] < 1e-12 < 1e-6 < asym["no_spin"]


# ---------------------------------------------------------------------------------------------
# status


@pytest.mark.parametrize("backend", BACKENDS)
def test_mass_matrix_flag_towards_the_euler_angle_singularity(backend):
    """pitch -> 90 deg: omega = E(pitch) rates loses rank, cond(M) grows like 1/cos(pitch); the flag is
    set exactly when cond > MASS_MATRIX_MAX_COND; at home it is clear."""
    p = sc.builtin_params("reference")
    home = sc.mass_matrix(p, p.home_pose, np.zeros(6), backend=backend)
    assert home.status == 0 and home.mass_matrix_cond < 1e3
    conds = []
    for k in range(1, 13):
        pose = p.home_pose.copy()
        pose[4] = math.pi / 2 - 10.0 ** -k
        r = sc.forward_dynamics(p, pose, np.zeros(6), home.bias_force_N, backend=backend)
        assert bool(r.status & sc.MASS_MATRIX_SINGULAR) == (r.mass_matrix_cond > vocabulary.MASS_MATRIX_MAX_COND)
        assert r.status & ~sc.MASS_MATRIX_SINGULAR == sc.inverse_dynamics(p, pose, np.zeros(6), np.zeros(6),
                                                                          backend=backend).status
        conds.append(r.mass_matrix_cond)
    growth = np.array(conds[1:]) / np.array(conds[:-1])
    assert np.all((growth > 5.0) & (growth < 20.0))            # ~10x per decade: 1/cos(pitch)
    assert conds[0] < vocabulary.MASS_MATRIX_MAX_COND < conds[-1]
    at = p.home_pose.copy()
    at[4] = math.pi / 2
    assert sc.mass_matrix(p, at, np.zeros(6), backend=backend).status & sc.MASS_MATRIX_SINGULAR


@settings(HYPOTHESIS, max_examples=10)
@given(case=cases(kind="singular"))
def test_degenerate_leg_gives_nan_and_the_inverse_status(case):
    params, poses, dots, ddots, f_ext, m_ext, variant, _ = case
    res = {}
    for backend in BACKENDS:
        inv = sc.inverse_dynamics(params, poses[0], dots[0], np.zeros(6), f_ext[0], m_ext[0], variant=variant,
                                  backend=backend)
        assert inv.status & sc.Status.NEAR_SINGULAR and np.isnan(inv.actuator_force_N).all()
        r = sc.forward_dynamics(params, poses[0], dots[0], np.ones(6), f_ext[0], m_ext[0], variant=variant,
                                backend=backend)
        assert r.status == inv.status
        for field in ("pose_ddot", "mass_matrix", "bias_force_N", "mass_matrix_cond"):
            assert np.isnan(getattr(r, field)).all(), field
        res[backend] = r.status
    assert res["c"] == res["python"]


@pytest.mark.parametrize("backend", BACKENDS)
def test_ill_conditioned_leg_jacobian_carries_over(backend):
    """Near a singular leg Jacobian the inverse's ILL_CONDITIONED flag is the forward's, and M, which is
    A^-1 times inertia, is ill-conditioned with it."""
    p = sc.builtin_params("reference")
    top = p.platform_joints_m
    base = top.copy()
    base[:, 2] = 0.0
    base[:, :2] += 2e-4 * np.array([[1, 0], [0, 1], [-1, 0], [0, -1], [1, 1], [-1, 1]])   # legs almost vertical
    axes = np.column_stack([-top[:, 1], top[:, 0], np.zeros(6)])
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    height = 0.5 * (p.stroke_min_m + p.stroke_max_m)
    q = p.replace(base_joints_m=base, base_axes=axes, home_pose=np.array([0, 0, height, 0, 0, 0.0]))
    r = sc.mass_matrix(q, q.home_pose, np.zeros(6), backend=backend)
    assert r.status & sc.Status.ILL_CONDITIONED
    assert r.mass_matrix_cond > 1e3 * sc.mass_matrix(p, p.home_pose, np.zeros(6), backend=backend).mass_matrix_cond


# ---------------------------------------------------------------------------------------------
# batch, shapes, inputs


def _samples(p: sc.PlatformParams, n: int, seed: int = 3):
    rng = np.random.default_rng(seed)
    poses = p.home_pose + rng.normal(scale=[0.02, 0.02, 0.02, 0.05, 0.05, 0.1], size=(n, 6))
    return poses, rng.normal(scale=0.5, size=(n, 6)), rng.normal(scale=200.0, size=(n, 6)) + 300.0, \
        rng.normal(scale=20.0, size=(n, 3)), rng.normal(scale=5.0, size=(n, 3))


@pytest.mark.parametrize("backend", BACKENDS)
def test_batch_is_bitwise_single_calls(backend):
    """The kernel's batch is bitwise its single calls.  The reference's is not quite: numpy's matmul
    (``a_p @ inertia_p.T`` in dynamics.platform_wrench, the inverse dynamics' own batch too) rounds
    differently with the number of rows, so there it is held to 1e-13 of each field's largest value."""
    p = sc.builtin_params("irregular")
    poses, dots, forces, f_ext, m_ext = _samples(p, 7)
    poses[3, 4] = math.pi / 2                                          # one MASS_MATRIX_SINGULAR sample
    for variant in sc.Variant:
        fb = sc.forward_dynamics_batch(p, poses, dots, forces, f_ext, m_ext, variant=variant, backend=backend)
        mb = sc.mass_matrix_batch(p, poses, dots, f_ext[0], m_ext[0], variant=variant, backend=backend)
        assert fb.status[3] & sc.MASS_MATRIX_SINGULAR
        for k in range(len(poses)):
            f1 = sc.forward_dynamics(p, poses[k], dots[k], forces[k], f_ext[k], m_ext[k], variant=variant,
                                     backend=backend)
            m1 = sc.mass_matrix(p, poses[k], dots[k], f_ext[0], m_ext[0], variant=variant, backend=backend)
            for batch, single in ((fb, f1), (mb, m1)):
                for name in sc.ForwardDynamicsResult._fields:
                    a = np.ascontiguousarray(getattr(single, name))
                    b = np.ascontiguousarray(np.asarray(getattr(batch, name))[k]).astype(a.dtype)
                    if backend == "c" or name == "status":
                        assert a.tobytes() == b.tobytes(), (variant, k, name)
                    else:
                        np.testing.assert_array_equal(np.isnan(a), np.isnan(b))
                        big = np.nanmax(np.abs(np.where(np.isinf(a), np.nan, a)), initial=1.0)
                        with np.errstate(invalid="ignore"):     # inf - inf at the singular sample
                            err = np.nanmax(np.abs(np.where(np.isinf(a), 0.0, a - b)), initial=0.0)
                        assert err <= 1e-13 * big, (variant, k, name)


@pytest.mark.parametrize("backend", BACKENDS)
def test_bad_shapes_and_inputs_are_clear_errors(backend):
    p = sc.builtin_params("reference")
    poses, dots, forces, f_ext, m_ext = _samples(p, 3)
    with pytest.raises(ValueError, match="pose must have 6 components, got 5"):
        sc.forward_dynamics(p, poses[0][:5], dots[0], forces[0], backend=backend)
    with pytest.raises(ValueError, match="actuator_force must have 6 components, got 7"):
        sc.forward_dynamics(p, poses[0], dots[0], np.ones(7), backend=backend)
    with pytest.raises(ValueError, match="f_ext must have 3 components"):
        sc.mass_matrix(p, poses[0], dots[0], f_ext=(1.0, 2.0), backend=backend)
    with pytest.raises(ValueError, match=r"actuator_forces must have shape \(3, 6\), got \(3, 5\)"):
        sc.forward_dynamics_batch(p, poses, dots, forces[:, :5], backend=backend)
    with pytest.raises(ValueError, match=r"poses must have shape \(N, 6\)"):
        sc.forward_dynamics_batch(p, poses[:, :4], dots, forces, backend=backend)
    with pytest.raises(ValueError, match=r"pose_dots must have shape \(3, 6\) or \(6,\)"):
        sc.mass_matrix_batch(p, poses, dots[:2], backend=backend)
    with pytest.raises(ValueError, match=r"m_ext must have shape \(3, 3\) or \(3,\)"):
        sc.forward_dynamics_batch(p, poses, dots, forces, f_ext, m_ext[:, :2], backend=backend)
    bad = forces.copy()
    bad[2, 4] = math.nan
    with pytest.raises(sc.InputError, match=r"actuator_force\[4\].* at sample 2"):
        sc.forward_dynamics_batch(p, poses, dots, bad, f_ext, m_ext, backend=backend)
    with pytest.raises(sc.InputError, match=r"actuator_force\[4\]"):
        sc.forward_dynamics(p, poses[2], dots[2], bad[2], backend=backend)
    with pytest.raises(sc.InputError, match=r"pose_dot\[1\] \(y\)"):
        sc.mass_matrix(p, poses[0], [0, math.inf, 0, 0, 0, 0], backend=backend)
    with pytest.raises(ValueError, match="backend must be"):
        sc.forward_dynamics(p, poses[0], dots[0], forces[0], backend="fortran")


def test_kernel_reports_invalid_input_itself():
    """The C entry point (what a plant FMU calls) flags a NaN force itself: every real field NaN."""
    from stewart_core import kernel
    p = sc.builtin_params("reference")
    block = np.empty(50)
    status = kernel.load().forward(kernel.model(p, "full"), p.home_pose, [0.0] * 6, [1, 2, math.nan, 4, 5, 6],
                                   [0.0] * 3, [0.0] * 3, block)
    assert status == sc.Status.INVALID_INPUT == block.view(np.int32)[98]
    assert np.isnan(block[:49]).all()


def test_results_of_two_calls_are_independent():
    p = sc.builtin_params("reference")
    a = sc.forward_dynamics(p, p.home_pose, np.zeros(6), np.full(6, 300.0))
    b = sc.forward_dynamics(p, p.home_pose, np.zeros(6), np.full(6, 400.0))
    assert not np.shares_memory(a.pose_ddot, b.pose_ddot) and not np.array_equal(a.pose_ddot, b.pose_ddot)


@pytest.mark.parametrize("compiler", ["cc", "zig-windows"])
def test_forward_kernel_compiles_warning_free(compiler, tmp_path):
    """sk_forward.c (and the sk_jacobian.c it calls into) as C99 with every warning, for the native FMU's
    builds: the host's cc and zig for Windows (as tests/test_kernel_layout.py does for the other files)."""
    import subprocess
    import sys

    from system_tools import require

    from stewart_core import kernel
    if compiler == "cc":
        cmd = [*require("cc"), "-std=c99", "-pedantic", "-Wall", "-Wextra", "-O2"]
    else:
        import ziglang  # noqa: F401 -- a [test] dependency (via [cross]): missing, the test fails
        cmd = [sys.executable, "-m", "ziglang", "cc", "-target", "x86_64-windows-gnu", "-std=c99", "-Wall", "-Wextra",
               "-O2"]
    for src in ("sk_forward.c", "sk_jacobian.c"):
        out = subprocess.run([*cmd, "-c", str(kernel.KERNEL_DIR / src), "-o", str(tmp_path / (src + ".o"))],
                             capture_output=True, text=True, timeout=300)
        assert out.returncode == 0 and not out.stderr.strip(), f"{' '.join(cmd)} {src}:\n{out.stderr}"
