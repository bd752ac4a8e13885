"""Stepping the built FMU with fmpy: outputs equal stewart_core's, direct feedthrough, variable
steps, derivative estimation, FMU state, reset and independent instances."""

from __future__ import annotations

import numpy as np
import pytest
from fmpy import simulate_fmu
from test_fmu_support import (
    INPUT_NAMES,
    KINDS,
    REAL_OUTPUT_NAMES,
    Slave,
    built_fmu,
    core_outputs,
    trajectory,
    variable_steps,
    wrench,
)

import stewart_core as sc
from fmu import stewart_platform_derivatives as deriv
from fmu import stewart_platform_interface as spi

REF = sc.builtin_params("reference")
TOL = dict(rtol=1e-12, atol=1e-12)


pytestmark = pytest.mark.parametrize("kind", KINDS)


def test_outputs_valid_right_after_initialization(slave):
    slave.init()
    expected, status = core_outputs(REF, REF.home_pose)
    np.testing.assert_allclose(slave.outputs(), expected, **TOL)
    assert slave.status() == status == 0


def test_outputs_are_valid_in_initialization_mode(slave):
    """Outputs are initial unknowns: a master may read them before exitInitializationMode."""
    irr = sc.builtin_params("irregular")
    slave.fmu.setupExperiment(startTime=0.0)
    slave.fmu.enterInitializationMode()
    slave.set(**{n.replace(".", "__"): x for n, x in sc.flatten_params(irr).items()})
    pose, pose_d, pose_dd = trajectory(0.3, irr.home_pose)
    slave.set_inputs(pose, pose_d, pose_dd)
    expected, _ = core_outputs(irr, pose, pose_d, pose_dd)
    np.testing.assert_allclose(slave.outputs(), expected, **TOL)
    # a parameter changed later in initialization mode is taken into account
    slave.set(platform__mass=irr.platform_mass_kg + 10.0)
    heavier = irr.replace(platform_mass_kg=irr.platform_mass_kg + 10.0)
    np.testing.assert_allclose(slave.outputs(), core_outputs(heavier, pose, pose_d, pose_dd)[0], **TOL)
    slave.fmu.exitInitializationMode()
    np.testing.assert_allclose(slave.outputs(), core_outputs(heavier, pose, pose_d, pose_dd)[0], **TOL)


@pytest.mark.parametrize("variant", list(range(len(spi.VARIANTS))))
def test_trajectory_with_variable_steps_equals_core(slave, variant):
    slave.init(variant=variant)
    t = 0.0
    for h in variable_steps(60, seed=variant):
        pose, pose_d, pose_dd = trajectory(t, REF.home_pose)
        f, m = wrench(t)
        slave.set_inputs(pose, pose_d, pose_dd, f, m)
        # direct feedthrough: the outputs belong to the inputs just set, before doStep
        expected, status = core_outputs(REF, pose, pose_d, pose_dd, f, m, spi.VARIANTS[variant][0])
        np.testing.assert_allclose(slave.outputs(), expected, **TOL)
        assert slave.status() == status == 0
        slave.fmu.doStep(t, h)
        np.testing.assert_allclose(slave.outputs(), expected, **TOL)   # unchanged by the step
        t += h
    assert slave.messages == [] or all(s == 0 for s, _, _ in slave.messages)


def test_other_platform_parameters_are_applied(slave):
    irr = sc.builtin_params("irregular")
    slave.init(**{n.replace(".", "__"): x for n, x in sc.flatten_params(irr).items()})
    pose, pose_d, pose_dd = trajectory(0.4, irr.home_pose)
    slave.set_inputs(pose, pose_d, pose_dd)
    expected, _ = core_outputs(irr, pose, pose_d, pose_dd)
    np.testing.assert_allclose(slave.outputs(), expected, **TOL)


def test_simulate_fmu_with_input_signal(kind):
    times = np.linspace(0.0, 0.5, 51)
    rows = []
    for t in times:
        pose, pose_d, pose_dd = trajectory(t, REF.home_pose)
        f, m = wrench(t)
        rows.append((t, *pose, *pose_d, *pose_dd, *f, *m))
    signals = np.array(rows, dtype=[("time", float)] + [(n, float) for n in INPUT_NAMES])
    result = simulate_fmu(str(built_fmu(kind)), start_time=0.0, stop_time=0.5, output_interval=0.01,
                          input=signals, output=REAL_OUTPUT_NAMES + ["status"])
    assert len(result) == len(times)
    # fmpy applies the inputs at t_k, calls doStep(t_k, h) and records at t_k + h: row k holds the
    # outputs of the inputs of row k - 1 (row 0: the inputs at the start time).
    for k in range(len(result)):
        src = signals[max(k - 1, 0)]
        u = [src[n] for n in INPUT_NAMES]
        expected, status = core_outputs(REF, u[0:6], u[6:12], u[12:18], u[18:21], u[21:24])
        got = np.array([result[n][k] for n in REAL_OUTPUT_NAMES])
        np.testing.assert_allclose(got, expected, **TOL)
        assert result["status"][k] == status


def _quadratic(t):
    c0 = np.array(REF.home_pose)
    c1 = np.array([0.05, -0.02, 0.03, 0.1, -0.05, 0.2])
    c2 = np.array([-0.3, 0.2, 0.1, 0.4, 0.3, -0.5])
    return c0 + c1 * t + c2 * t * t, c1 + 2 * c2 * t, 2 * c2


def test_estimated_derivatives_are_exact_for_a_quadratic_pose(slave):
    slave.init(estimate_derivatives=True)
    t, history = 0.0, []
    for k, h in enumerate(variable_steps(12, seed=7)):
        pose, pose_d, pose_dd = _quadratic(t)
        slave.set_inputs(pose, pose_dot=[99.0] * 6, pose_ddot=[-99.0] * 6)   # ignored inputs
        if k >= 2:
            # the three-point variable-step backward differences are exact for a quadratic
            expected, _ = core_outputs(REF, pose, pose_d, pose_dd)
            np.testing.assert_allclose(slave.outputs(), expected, rtol=1e-7, atol=1e-7)
        est_d, est_dd = deriv.estimate(t, tuple(pose), history)
        expected, _ = core_outputs(REF, pose, est_d, est_dd)
        np.testing.assert_allclose(slave.outputs(), expected, **TOL)
        slave.fmu.doStep(t, h)
        deriv.push(history, t, tuple(pose))
        t += h


def test_fmu_state_restores_outputs_and_derivative_history(slave):
    slave.init(estimate_derivatives=True)
    t = 0.0
    steps = variable_steps(10, seed=3)
    for h in steps[:4]:
        slave.set_inputs(trajectory(t, REF.home_pose)[0])
        slave.fmu.doStep(t, h)
        t += h
    state = slave.fmu.getFMUstate()
    serialized = slave.fmu.serializeFMUstate(state)
    t_saved = t

    def run(t):
        out = []
        for h in steps[4:]:
            slave.set_inputs(trajectory(t, REF.home_pose)[0])
            out.append(slave.outputs())
            slave.fmu.doStep(t, h)
            t += h
        return np.array(out)

    first = run(t)
    slave.fmu.setFMUstate(state)
    np.testing.assert_array_equal(run(t_saved), first)
    restored = slave.fmu.deSerializeFMUstate(serialized)
    slave.fmu.setFMUstate(restored)
    np.testing.assert_array_equal(run(t_saved), first)
    slave.fmu.freeFMUstate(state)
    slave.fmu.freeFMUstate(restored)


def test_reset_returns_to_a_fresh_instance(slave):
    slave.init(**{"platform__mass": 120.0})
    slave.set_inputs(trajectory(0.2, REF.home_pose)[0])
    slave.fmu.doStep(0.0, 0.01)
    slave.fmu.reset()
    slave.init()
    expected, _ = core_outputs(REF, REF.home_pose)
    np.testing.assert_allclose(slave.outputs(), expected, **TOL)


def test_two_instances_are_independent(kind):
    a, b = Slave("a", kind=kind), Slave("b", kind=kind)
    try:
        a.init()
        b.init(**{"platform__mass": 150.0}, variant=2)
        heavy = REF.replace(platform_mass_kg=150.0)
        for k, t in enumerate((0.0, 0.1, 0.2)):
            pose_a, pose_b = trajectory(t, REF.home_pose)[0], trajectory(t + 1.0, REF.home_pose)[0]
            a.set_inputs(pose_a)
            b.set_inputs(pose_b)
            np.testing.assert_allclose(a.outputs(), core_outputs(REF, pose_a)[0], **TOL)
            np.testing.assert_allclose(b.outputs(), core_outputs(heavy, pose_b, variant="massless_legs")[0],
                                       **TOL)
            a.fmu.doStep(t, 0.1)
            if k < 2:
                b.fmu.doStep(t, 0.1)
    finally:
        a.free()
        b.free()
