"""fmi2GetDirectionalDerivative of the native FMU (through fmpy's FMU2Slave.getDirectionalDerivative):
equal to stewart_core's Jacobian (inverse_dynamics_jacobian, itself checked against the complex step
of the numpy reference in test_jacobian.py), zero outside the ModelStructure's dependencies, the
derivative estimator of estimate_derivatives, held outputs, and the errors.  The pythonfmu build
declares providesDirectionalDerivative="false" and is not called."""

from __future__ import annotations

import zipfile

import numpy as np
import pytest
from lxml import etree
from test_fmu_support import INPUT_NAMES, REAL_OUTPUT_NAMES, Slave, built_fmu, status_of

import stewart_core as sc
from fmu import stewart_platform_interface as spi
from stewart_core.jacobian import ROWS

REF = sc.builtin_params("reference")
OK, WARNING, ERROR = 0, 1, 3
RTOL = 1e-12
FIELD = {o.name: o.field for o in spi.OUTPUTS}


def api_row(output_name: str) -> int:
    """The Jacobian row of an FMU output: ``joint_force[2].y`` is ``joint_force_N[2].y``."""
    group = spi.input_group(output_name)
    return ROWS.index(FIELD[group] + output_name[len(group):])


API_ROWS = [api_row(n) for n in REAL_OUTPUT_NAMES]


def sample(rng) -> np.ndarray:
    while True:
        x = np.concatenate([REF.home_pose + rng.normal(scale=[0.02, 0.02, 0.02, 0.05, 0.05, 0.1]),
                            rng.normal(scale=0.3, size=6), rng.normal(scale=3.0, size=6),
                            rng.normal(scale=30.0, size=3), rng.normal(scale=5.0, size=3)])
        if sc.inverse_dynamics(REF, x[:6], x[6:12], x[12:18], x[18:21], x[21:]).status == 0:
            return x


def api_jacobian(x) -> np.ndarray:
    """(61, 24): the FMU's Real outputs x its inputs, from the Python API."""
    _, jac = sc.inverse_dynamics_jacobian(REF, x[:6], x[6:12], x[12:18], x[18:21], x[21:])
    return jac.matrix[API_ROWS]


@pytest.fixture
def slave():
    s = Slave(kind="native")
    yield s
    s.free()


def derivative(s: Slave, unknowns, knowns, dv) -> np.ndarray:
    return np.array(s.fmu.getDirectionalDerivative([s.vr[n] for n in unknowns], [s.vr[n] for n in knowns], dv))


def test_native_build_declares_directional_derivatives_and_pythonfmu_does_not():
    for kind, expected in (("native", "true"), ("pythonfmu", "false")):
        with zipfile.ZipFile(built_fmu(kind)) as zf:
            cs = etree.fromstring(zf.read("modelDescription.xml")).find("CoSimulation")
        assert cs.get("providesDirectionalDerivative") == expected, kind


def test_random_subsets_equal_the_python_jacobian(slave):
    slave.init()
    rng = np.random.default_rng(2)
    for _ in range(8):
        x = sample(rng)
        slave.set_inputs(x[:6], x[6:12], x[12:18], x[18:21], x[21:])
        rows = rng.choice(len(REAL_OUTPUT_NAMES), size=rng.integers(1, 20), replace=False)
        cols = rng.choice(len(INPUT_NAMES), size=rng.integers(1, 10), replace=False)
        dv = rng.normal(size=len(cols))
        got = derivative(slave, [REAL_OUTPUT_NAMES[r] for r in rows], [INPUT_NAMES[c] for c in cols], dv)
        block = api_jacobian(x)[np.ix_(rows, cols)]
        want = block @ dv
        scale = np.abs(block) @ np.abs(dv)        # the size of the sum's terms
        assert np.all(np.abs(got - want) <= RTOL * np.maximum(scale, 1e-300)), (got, want)
    assert not slave.texts(WARNING)


def test_derivatives_outside_the_model_structure_are_exactly_zero(slave):
    slave.init()
    x = sample(np.random.default_rng(4))
    slave.set_inputs(x[:6], x[6:12], x[12:18], x[18:21], x[21:])
    depends = spi.output_dependencies()            # value reference -> the inputs it depends on
    for known in INPUT_NAMES:
        column = derivative(slave, REAL_OUTPUT_NAMES, [known], [1.0])
        for name, value in zip(REAL_OUTPUT_NAMES, column, strict=True):
            if slave.vr[known] not in depends[slave.vr[name]]:
                assert value == 0.0 and not np.signbit(value), (name, known, value)
    # and the declared dependencies are real: leg_rate moves with pose_dot, the forces with f_ext
    assert derivative(slave, ["leg_rate[1]"], ["pose_dot.x", "pose_dot.z"], [1.0, 1.0])[0] != 0.0
    assert derivative(slave, ["actuator_force[4]"], ["f_ext.z"], [1.0])[0] != 0.0


def test_in_initialization_mode_and_after_terminate_at_the_current_inputs(slave):
    slave.fmu.setupExperiment(startTime=0.0)
    slave.fmu.enterInitializationMode()
    x = sample(np.random.default_rng(6))
    slave.set_inputs(x[:6], x[6:12], x[12:18], x[18:21], x[21:])
    got = derivative(slave, REAL_OUTPUT_NAMES, ["pose.roll"], [1.0])
    np.testing.assert_allclose(got, api_jacobian(x)[:, 3], rtol=RTOL, atol=0)
    slave.fmu.exitInitializationMode()
    slave.fmu.doStep(0.0, 0.01)
    slave.fmu.terminate()
    got = derivative(slave, ["actuator_force[2]", "jacobian_cond"], ["pose.x"], [2.0])
    np.testing.assert_allclose(got, 2.0 * api_jacobian(x)[[1, 60], 0], rtol=RTOL, atol=0)
    slave.fmu.reset()       # (the fixture terminates again)
    slave.init()


def lagrange_weights(t0: float, points: list[float]) -> tuple[float, float]:
    """Weights of the current point's value q(t0) in the first and second derivative at t0 of the
    polynomial through (t0, q0) and the history ``points`` (up to two earlier times)."""
    if not points:
        return 0.0, 0.0
    if len(points) == 1:
        return 1.0 / (t0 - points[0]), 0.0
    t1, t2 = points[-1], points[-2]
    return 1.0 / (t0 - t1) + 1.0 / (t0 - t2), 2.0 / ((t0 - t1) * (t0 - t2))


def lagrange_derivatives(t0: float, q0, history: list[tuple[float, np.ndarray]]):
    """The estimate of pose_dot and pose_ddot at t0 (the same interpolating polynomial)."""
    if not history:
        return np.zeros(6), np.zeros(6)
    if len(history) == 1:
        (t1, q1), = history
        return (q0 - q1) / (t0 - t1), np.zeros(6)
    (t2, q2), (t1, q1) = history[-2:]
    times, values = np.array([t0, t1, t2]), np.array([q0, q1, q2])
    coeffs = np.polyfit(times - t0, values, 2)    # exact through three points
    return coeffs[1], 2.0 * coeffs[0]


def test_estimate_derivatives_differentiates_the_estimator_too(slave):
    slave.init(estimate_derivatives=True)
    rng = np.random.default_rng(8)
    history: list[tuple[float, np.ndarray]] = []
    t = 0.0
    for h in (0.01, 0.004, 0.02, 0.01):
        x = sample(rng)
        pose = REF.home_pose + 0.1 * (x[:6] - REF.home_pose)        # a smooth-ish path near home
        slave.set_inputs(pose, x[6:12], x[12:18], x[18:21], x[21:])  # pose_dot, pose_ddot ignored
        vel, acc = lagrange_derivatives(t, pose, history)
        jac = api_jacobian(np.concatenate([pose, vel, acc, x[18:21], x[21:]]))
        w_vel, w_acc = lagrange_weights(t, [p for p, _ in history])
        for k in range(6):
            got = derivative(slave, REAL_OUTPUT_NAMES, [INPUT_NAMES[k]], [1.0])
            want = jac[:, k] + w_vel * jac[:, 6 + k] + w_acc * jac[:, 12 + k]
            scale = np.abs(jac[:, k]) + abs(w_vel) * np.abs(jac[:, 6 + k]) + abs(w_acc) * np.abs(jac[:, 12 + k])
            assert np.all(np.abs(got - want) <= 1e-9 * np.maximum(scale, 1e-300)), (len(history), k)
        ignored = derivative(slave, REAL_OUTPUT_NAMES, INPUT_NAMES[6:18], np.ones(12))
        assert (ignored == 0.0).all()
        assert status_of(slave.fmu.doStep, t, h) == OK
        history = (history + [(t, pose)])[-2:]
        t += h


def test_held_outputs_have_zero_derivatives_with_a_warning_message(slave):
    slave.init()
    slave.set_inputs(REF.home_pose)
    slave.outputs()
    slave.messages.clear()
    out_of_stroke = REF.home_pose + np.array([0.0, 0.0, 0.5, 0.0, 0.0, 0.0])
    slave.set_inputs(out_of_stroke)
    got = derivative(slave, REAL_OUTPUT_NAMES, ["pose.z", "pose_dot.x"], [1.0, 1.0])
    assert (got == 0.0).all()
    assert slave.status() == sc.Status.STROKE_LIMIT
    warnings = [m for s, c, m in slave.messages if s == OK and c == "logStatusWarning"]
    assert any("held" in m and "derivatives are 0" in m for m in warnings), slave.messages
    slave.set_inputs(REF.home_pose)                                   # valid again: derivatives again
    assert derivative(slave, ["leg_length[1]"], ["pose.z"], [1.0])[0] != 0.0


@pytest.mark.parametrize("unknown, known, text", [
    ("pose.x", "pose.y", "unknown value reference 0 (pose.x) is not a Real output"),
    ("status", "pose.y", "(status) is not a Real output"),
    ("actuator_force[1]", "leg_length[2]", "(leg_length[2]) is not a Real input"),
    ("actuator_force[1]", "platform.mass", "(platform.mass) is not a Real input"),
    ("actuator_force[1]", "variant", "(variant) is not a Real input"),
])
def test_a_wrong_value_reference_is_an_error_naming_it(slave, unknown, known, text):
    slave.init()
    call = slave.fmu.getDirectionalDerivative
    assert status_of(call, [slave.vr[unknown]], [slave.vr[known]], [1.0]) == ERROR
    assert any(text in m for m in slave.texts(ERROR)), slave.texts(ERROR)
    assert status_of(call, [9999], [0], [1.0]) == ERROR
    assert any("9999 (no such variable)" in m for m in slave.texts(ERROR))
    assert derivative(slave, ["leg_length[1]"], ["pose.z"], [1.0])[0] != 0.0   # the instance stays usable


def test_wrong_mode_null_arrays_non_finite_direction_and_empty_calls(slave):
    call = slave.fmu.getDirectionalDerivative
    f1 = [slave.vr["actuator_force[1]"]]
    assert status_of(call, f1, [0], [1.0]) == ERROR                   # instantiated: not allowed
    assert any("called in state 'instantiated'" in m for m in slave.texts(ERROR))
    slave.init()
    raw = slave.fmu.fmi2GetDirectionalDerivative
    assert status_of(raw, slave.fmu.component, None, 1, None, 0, None, None) == ERROR
    assert any("vUnknown_ref is NULL" in m for m in slave.texts(ERROR))
    assert status_of(call, f1, [0], [float("nan")]) == ERROR
    assert any("dvKnown[0] = nan (for pose.x) is not a finite number" in m for m in slave.texts(ERROR))
    assert call([], [0], [1.0]) == []                                 # nothing asked: fmi2OK
    assert call(f1, [], []) == [0.0]                                  # no direction: 0
