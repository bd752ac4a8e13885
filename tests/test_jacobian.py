"""The kernel's exact Jacobian (sk_evaluate_jacobian, sk.inverse_dynamics_jacobian) against an
independent derivative of the numpy reference (backend "python").

Reference derivative: the complex step.  The reference evaluated at x + i h e_j (h = 1e-30) gives
d out / d x_j = Im(out) / h to machine precision (no subtraction, no step-size error); it runs the
reference's own formulas (kinematics.py, dynamics.py), not the kernel's tangents.  The condition
number (a max of absolute column sums) is not analytic, so its row is checked against central
differences of the reference (step 1e-6, truncation error ~1e-12 relative).

Agreement: every entry within 1e-7 of the largest |entry| of its row in the reference (rows mix
units per input group, so a row's scale is its largest derivative; entries that are zero up to
rounding then do not need an absolute tolerance).
"""

from __future__ import annotations

import numpy as np
import pytest

import stewart_core as sc
from fmu.stewart_platform_interface import OUTPUTS
from stewart_core import kernel
from stewart_core.dynamics import assemble, model_data
from stewart_core.jacobian import COLS, INPUT_COLUMNS, ROWS

RTOL = 1e-7
COMPLEX_STEP = 1e-30
COND_STEP = 1e-6
VARIANTS = [v.value for v in sc.Variant]


def random_sample(params: sc.PlatformParams, rng: np.random.Generator) -> np.ndarray:
    """24 inputs (pose, pose_dot, pose_ddot, f_ext, m_ext) of a feasible sample (status 0)."""
    while True:
        x = np.concatenate([params.home_pose + rng.normal(scale=[0.02, 0.02, 0.02, 0.05, 0.05, 0.1]),
                            rng.normal(scale=0.3, size=6), rng.normal(scale=3.0, size=6),
                            rng.normal(scale=30.0, size=3), rng.normal(scale=5.0, size=3)])
        if sc.inverse_dynamics(params, *split(x)).status == 0:
            return x


def split(x):
    return x[:6], x[6:12], x[12:18], x[18:21], x[21:]


def reference_outputs(md, x) -> np.ndarray:
    """The reference's real outputs at x (real or complex), in the Jacobian's row order."""
    r = assemble(md, *(a[None] for a in split(x)))
    return np.concatenate([np.ravel(np.asarray(field)[0]) for field in r[:-1]])


def reference_jacobian(params: sc.PlatformParams, variant: str, x: np.ndarray) -> np.ndarray:
    md = model_data(params, sc.Variant(variant))
    jac = np.empty((len(ROWS), len(COLS)))
    for j in range(len(COLS)):
        xc = x.astype(complex)
        xc[j] += 1j * COMPLEX_STEP
        jac[:, j] = reference_outputs(md, xc).imag / COMPLEX_STEP
    cond = ROWS.index("jacobian_cond")
    for j in range(len(COLS)):
        e = np.zeros(len(COLS))
        e[j] = COND_STEP
        up, down = (sc.inverse_dynamics(params, *split(x + s * e), variant=variant, backend="python").jacobian_cond
                    for s in (1.0, -1.0))
        jac[cond, j] = (up - down) / (2.0 * COND_STEP)
    return jac


def assert_jacobians_agree(jac: np.ndarray, ref: np.ndarray, what: str) -> None:
    scale = np.abs(ref).max(axis=1, keepdims=True)
    err = np.abs(jac - ref) / np.where(scale > 0.0, scale, 1.0)
    worst = np.unravel_index(np.argmax(err), err.shape)
    assert err.max() <= RTOL, (f"{what}: d {ROWS[worst[0]]} / d {COLS[worst[1]]} = {jac[worst]!r}, "
                               f"reference {ref[worst]!r} (relative to the row: {err.max():.3g})")


def dependency_mask() -> np.ndarray:
    """True where an output may depend on an input: the FMU interface's declared dependencies
    (OUTPUTS.depends_on), and the pose only for the S-joint positions (not an FMU output)."""
    deps = {o.field: o.depends_on for o in OUTPUTS} | {"platform_joints_m": ("pose",)}
    mask = np.zeros((len(ROWS), len(COLS)), dtype=bool)
    for r, name in enumerate(ROWS):
        field = name.split("[")[0]
        for group in deps[field]:
            mask[r, INPUT_COLUMNS[group]] = True
    return mask


# ---------------------------------------------------------------------------------------------
# the derivative


@pytest.mark.parametrize("variant", VARIANTS)
def test_jacobian_equals_the_complex_step_of_the_reference(platform, variant):
    rng = np.random.default_rng([sc.BUILTIN_PLATFORMS.index(platform.name), VARIANTS.index(variant)])
    for _ in range(3):
        x = random_sample(platform, rng)
        result, jac = sc.inverse_dynamics_jacobian(platform, *split(x), variant=variant)
        assert result.status == 0
        assert_jacobians_agree(jac.matrix, reference_jacobian(platform, variant, x), f"{platform.name} {variant}")


def test_jacobian_outside_the_declared_dependencies_is_exactly_zero(platform):
    mask = dependency_mask()
    rng = np.random.default_rng(7)
    for variant in VARIANTS:
        x = random_sample(platform, rng)
        m = sc.inverse_dynamics_jacobian(platform, *split(x), variant=variant).jacobian.matrix
        assert (m[~mask].view(np.uint64) == 0).all(), [(ROWS[r], COLS[c]) for r, c in np.argwhere((m != 0) & ~mask)]
        # and inside the declared pattern every block has a non-zero entry (full model), except the
        # U-joint moment w.r.t. the external wrench (it comes from the leg's own Euler equation)
        for r in range(len(ROWS) if variant == "full" else 0):
            for group, cols in INPUT_COLUMNS.items():
                if mask[r, cols].all() and not (ROWS[r].startswith("ujoint_moment") and group.endswith("_ext")):
                    assert np.any(m[r, cols] != 0.0), (ROWS[r], group)


def test_the_external_wrench_moves_the_forces_linearly():
    """f_ext and m_ext enter the platform equations only: their columns do not depend on them, and
    a finite step along one of them changes the forces by exactly that column times the step (to
    rounding)."""
    p = sc.builtin_params("irregular")
    x = random_sample(p, np.random.default_rng(3))
    jac = sc.inverse_dynamics_jacobian(p, *split(x)).jacobian.matrix
    step = np.zeros(24)
    step[18:] = [40.0, -25.0, 60.0, 4.0, -7.0, 3.0]
    moved = sc.inverse_dynamics_jacobian(p, *split(x + step)).jacobian.matrix
    np.testing.assert_allclose(moved[:, 18:], jac[:, 18:], rtol=0, atol=1e-12 * np.abs(jac[:, 18:]).max())
    md = model_data(p, sc.Variant.FULL)
    change = reference_outputs(md, x + step) - reference_outputs(md, x)
    np.testing.assert_allclose(change, jac @ step, rtol=0, atol=1e-9 * np.abs(change).max())


# ---------------------------------------------------------------------------------------------
# the result and the status


def test_result_is_bitwise_that_of_inverse_dynamics(platform):
    rng = np.random.default_rng(11)
    for variant in VARIANTS:
        x = random_sample(platform, rng)
        for inputs in (x, x + np.r_[0, 0, 0.5, np.zeros(21)]):   # feasible, and out of the stroke
            with_jac = sc.inverse_dynamics_jacobian(platform, *split(inputs), variant=variant).result
            plain = sc.inverse_dynamics(platform, *split(inputs), variant=variant)
            assert with_jac.status == plain.status
            for name, a, b in zip(sc.InverseDynamicsResult._fields, with_jac, plain, strict=True):
                assert np.asarray(a).tobytes() == np.asarray(b).tobytes(), name


def test_an_infeasible_sample_keeps_its_derivative_and_the_status_says_why():
    p = sc.builtin_params("reference")
    x = random_sample(p, np.random.default_rng(5))
    x[2] += 0.5                                                    # every leg beyond the stroke
    result, jac = sc.inverse_dynamics_jacobian(p, *split(x))
    assert result.status & sc.Status.STROKE_LIMIT
    assert_jacobians_agree(jac.matrix, reference_jacobian(p, "full", x), "out of stroke")


def test_a_degenerate_leg_gives_nan_force_rows_and_keeps_the_kinematic_rows():
    p = sc.builtin_params("reference")
    x = random_sample(p, np.random.default_rng(9))
    x[:6] = p.home_pose + np.array([0.05, 0.02, 0.03, 0.05, 0.02, 0.2])
    # leg 1's U-joint axis along that leg at this pose: |n x u| = 0, the forces are NaN
    axes = p.base_axes.copy()
    axes[0] = sc.leg_vectors(p, x[:6])[1][0]
    result, jac = sc.inverse_dynamics_jacobian(p.replace(base_axes=axes), *split(x))
    jac, mask = jac.matrix, dependency_mask()
    assert result.status & sc.Status.NEAR_SINGULAR
    forces = [r for r, name in enumerate(ROWS) if name.startswith(("actuator_force", "joint_force", "ujoint"))]
    assert np.isnan(result.actuator_force_N).all() and np.isnan(jac[forces]).all()
    kinematic = [r for r in range(len(ROWS)) if r not in forces and ROWS[r] != "jacobian_cond"]
    assert np.isfinite(jac[kinematic]).all() and (jac[kinematic][~mask[kinematic]] == 0.0).all()


def test_a_non_finite_input_gives_an_all_nan_jacobian_at_the_kernel_and_an_error_at_the_api():
    p = sc.builtin_params("reference")
    x = random_sample(p, np.random.default_rng(1))
    x[9] = np.nan                                                  # pose_dot.roll
    block, jac = kernel.new_result_block(), np.zeros((kernel.JAC_ROWS, kernel.JAC_COLS))
    status = kernel.evaluate_jacobian(kernel.model(p, "full"), *split(x), block, jac)
    assert status == sc.Status.INVALID_INPUT and np.isnan(jac).all()
    with pytest.raises(sc.InputError, match=r"pose_dot\[3\] \(roll\)"):
        sc.inverse_dynamics_jacobian(p, *split(x))


@pytest.mark.parametrize("bad, message", [
    ({"pose": [0.0] * 5}, "pose must have 6 components, got 5"),
    ({"pose_ddot": [0.0] * 7}, "pose_ddot must have 6 components, got 7"),
    ({"f_ext": [0.0, 1.0]}, "f_ext must have 3 components, got 2"),
    ({"m_ext": np.zeros((1, 3))}, r"m_ext \(not a sequence of numbers\)"),
    ({"pose_dot": np.zeros((2, 6))}, r"pose_dot \(not a sequence of numbers\)"),
    ({"pose_dot": 0.5}, r"pose_dot \(not a sequence of numbers\)"),
])
def test_a_wrong_input_shape_is_a_clear_error(bad, message):
    p = sc.builtin_params("reference")
    args = {"pose": p.home_pose, "pose_dot": [0.0] * 6, "pose_ddot": [0.0] * 6, "f_ext": [0.0] * 3,
            "m_ext": [0.0] * 3} | bad
    with pytest.raises((ValueError, TypeError), match=message):
        sc.inverse_dynamics_jacobian(p, **args)


def test_kernel_binding_checks_its_buffers():
    p = sc.builtin_params("reference")
    model = kernel.model(p, "full")
    z6, z3 = [0.0] * 6, [0.0] * 3
    with pytest.raises(ValueError, match="jac is too small"):
        kernel.evaluate_jacobian(model, p.home_pose, z6, z6, z3, z3, kernel.new_result_block(), np.empty(100))
    with pytest.raises(TypeError, match="jac must be a contiguous buffer of float64"):
        kernel.evaluate_jacobian_result(model, p.home_pose, z6, z6, z3, z3,
                                         np.empty((kernel.JAC_ROWS, kernel.JAC_COLS), dtype=np.float32))


# ---------------------------------------------------------------------------------------------
# names


def test_rows_and_columns_are_named_in_the_kernels_order():
    # the counts come from the tables: one row per float value of a result field, one column per input
    float_values = sum((sc.N_LEGS if f.per_leg else 1) * f.components for f in sc.results.RESULT_FIELDS
                       if f.dtype == "float64")
    assert len(ROWS) == kernel.JAC_ROWS == kernel.load().JAC_ROWS == float_values
    n_inputs = sum(s.stop - s.start for s in INPUT_COLUMNS.values())
    assert len(COLS) == kernel.JAC_COLS == kernel.load().JAC_COLS == n_inputs
    assert ROWS[:2] == ("actuator_force_N[1]", "actuator_force_N[2]")
    assert ROWS[24:27] == ("joint_force_N[1].x", "joint_force_N[1].y", "joint_force_N[1].z")
    assert ROWS[-1] == "jacobian_cond"
    assert COLS[3] == "pose.roll" and COLS[6] == "pose_dot.x" and COLS[23] == "m_ext.z"
    # the row order is the result's: leg 3's S-joint z position moves with pose.z one to one
    p = sc.builtin_params("reference")
    jac = sc.inverse_dynamics_jacobian(p, p.home_pose, [0] * 6, [0] * 6).jacobian
    assert jac.entry("platform_joints_m[3].z", "pose.z") == 1.0
    assert jac.entry("platform_joints_m[3].x", "pose.z") == 0.0
    assert jac.block("joint_force_N", "pose").shape == (6, 3, 6)
    np.testing.assert_array_equal(jac.block("joint_force_N", "m_ext")[2, 1], jac.matrix[24 + 7, 21:])
