"""Error handling of the built FMU: the returned FMI status, the logged message (naming the
variable and its value), the ``status`` output, and that the instance stays usable.

Infeasible inputs are reported by fmi2DoStep (these tests choose the discard policy, 0, to see the
report as fmi2Discard); the getters answer fmi2OK with the last valid outputs (FMI 2.0 allows
fmi2Discard in Co-Simulation only from fmi2DoStep, the setters and the status getters)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_fmu_support import KINDS, core_outputs, status_of, trajectory

import stewart_core as sc

REF = sc.builtin_params("reference")
OK, DISCARD, ERROR = 0, 2, 3


pytestmark = pytest.mark.parametrize("kind", KINDS)


DISCARD_POLICY = 0


def _started(slave) -> np.ndarray:
    """Initialize with the discard policy, evaluate one valid pose and step once; returns the valid
    outputs."""
    slave.init(infeasible_pose_policy=DISCARD_POLICY)
    slave.set_inputs(trajectory(0.0, REF.home_pose)[0])
    valid = slave.outputs()
    slave.fmu.doStep(0.0, 0.01)
    slave.messages.clear()
    return valid


def _assert_recovers(slave, t: float) -> None:
    pose = trajectory(t, REF.home_pose)[0]
    slave.set_inputs(pose)
    np.testing.assert_allclose(slave.outputs(), core_outputs(REF, pose)[0], rtol=1e-12, atol=1e-12)
    assert slave.status() == 0
    slave.fmu.doStep(t, 0.01)


@pytest.mark.parametrize("name, value", [("pose.z", math.nan), ("pose_ddot.roll", math.inf),
                                         ("f_ext.y", -math.inf), ("m_ext.x", math.nan)])
def test_non_finite_input_is_held_by_get_and_discarded_by_do_step_with_message(slave, name, value):
    valid = _started(slave)
    slave.set_named({name: value})
    assert status_of(slave.fmu.getReal, [slave.vr["actuator_force[1]"]]) == OK
    np.testing.assert_array_equal(slave.outputs(), valid)
    assert status_of(slave.fmu.doStep, 0.01, 0.01) == DISCARD
    assert any(name in m and repr(value) in m for m in slave.texts(DISCARD)), slave.messages
    assert any("doStep" in m and name in m for m in slave.texts(DISCARD))
    assert slave.fmu.getInteger([slave.vr["status"]])[0] == sc.Status.INVALID_INPUT
    _assert_recovers(slave, 0.02)


def test_outputs_keep_last_valid_values_after_discard(slave):
    valid = _started(slave)
    slave.set_named({"pose.z": math.nan})
    vrs = [slave.vr["actuator_force[1]"], slave.vr["leg_length[6]"]]
    assert slave.fmu.getReal(vrs) == [valid[0], valid[11]]
    assert status_of(slave.fmu.doStep, 0.01, 0.01) == DISCARD
    assert slave.fmu.getReal(vrs) == [valid[0], valid[11]]


def test_pose_outside_stroke_is_discarded(slave):
    _started(slave)
    pose = list(REF.home_pose)
    pose[2] = 1.25
    slave.set_inputs(pose)
    assert status_of(slave.fmu.doStep, 0.01, 0.01) == DISCARD
    assert slave.fmu.getInteger([slave.vr["status"]])[0] & sc.Status.STROKE_LIMIT
    text = " ".join(slave.texts(DISCARD))
    assert "leg_length[1]" in text and "outside the stroke" in text and "pose.z = 1.25" in text
    # both builds name the flag with the vocabulary's text (the native one through sp_variables.h)
    stroke_text = next(f.text for f in sc.vocabulary.STATUS_FLAGS if f.bit == sc.Status.STROKE_LIMIT)
    assert f"{stroke_text}: leg_length[1]" in text
    _assert_recovers(slave, 0.01)


def _near_singular_setup():
    """A base axis for leg 1 at 2 degrees from the leg at home, and a pose (within the stroke) that
    brings the leg within 0.5 degrees of it (|n x u| < UJOINT_MIN_SIN)."""
    b, p = REF.base_joints_m[0], REF.platform_joints_m[0]
    home = np.array(REF.home_pose)
    n = home[:3] + sc.rotation_matrix(*home[3:]) @ p - b
    length = np.linalg.norm(n)
    n /= length
    e = np.cross(n, [1.0, 0.0, 0.0])
    e /= np.linalg.norm(e)
    ang = math.radians(2.0)
    u = math.cos(ang) * n + math.sin(ang) * e
    params = REF.replace(base_axes=np.vstack([u, REF.base_axes[1:]]))
    pose = home.copy()
    pose[:3] += e * length * math.radians(1.5)
    r = sc.inverse_dynamics(params, pose, [0] * 6, [0] * 6)
    assert r.status & sc.Status.NEAR_SINGULAR and not r.status & sc.Status.STROKE_LIMIT
    return params, pose


def test_near_singular_pose_is_discarded(slave):
    params, pose = _near_singular_setup()
    slave.init(infeasible_pose_policy=DISCARD_POLICY,
               **{f"leg[1].base_axis.{a}".replace(".", "__"): float(x)
                  for a, x in zip("xyz", params.base_axes[0], strict=True)})
    slave.set_inputs(params.home_pose)
    valid = slave.outputs()
    slave.fmu.doStep(0.0, 0.01)
    slave.set_inputs(pose)
    assert status_of(slave.fmu.getReal, [slave.vr["actuator_force[1]"]]) == OK
    assert slave.fmu.getInteger([slave.vr["status"]])[0] & sc.Status.NEAR_SINGULAR
    assert status_of(slave.fmu.doStep, 0.01, 0.01) == DISCARD
    text = " ".join(slave.texts(DISCARD))
    assert "leg 1: |n x u|" in text and "singularity" in text
    slave.set_inputs(params.home_pose)
    np.testing.assert_array_equal(slave.outputs(), valid)
    slave.fmu.doStep(0.01, 0.01)


@pytest.mark.parametrize("name, value, fragment", [
    ("platform.mass", -5.0, "platform.mass"),
    ("leg[1].base_axis.x", 0.5, "leg[1].base_axis"),
    ("leg[3].lower.inertia.xx", -1.0, "leg[3].lower.inertia"),
    ("stroke.max_length", 0.5, "stroke.max_length"),
])
def test_invalid_parameter_fails_exit_initialization(slave, name, value, fragment):
    slave.fmu.setupExperiment(startTime=0.0)
    slave.fmu.enterInitializationMode()
    slave.set_named({name: value})
    assert status_of(slave.fmu.exitInitializationMode) == ERROR
    errors = slave.texts(ERROR)
    assert any(fragment in m and "invalid parameter" in m for m in errors), slave.messages
    # the instance is alive: further calls are rejected with a message, not a crash
    assert status_of(slave.fmu.doStep, 0.0, 0.01) == ERROR
    assert any("parameters are invalid" in m for m in slave.texts(ERROR))
    slave.fmu.reset()
    slave.init()
    assert slave.status() == 0


def test_invalid_variant_fails_exit_initialization(slave):
    slave.fmu.setupExperiment(startTime=0.0)
    slave.fmu.enterInitializationMode()
    slave.fmu.setInteger([slave.vr["variant"]], [7])
    assert status_of(slave.fmu.exitInitializationMode) == ERROR
    assert any("variant = 7" in m for m in slave.texts(ERROR))


def test_do_step_before_initialization_is_rejected(slave):
    assert status_of(slave.fmu.doStep, 0.0, 0.01) == ERROR
    assert any("doStep" in m and "exitInitializationMode" in m for m in slave.texts(ERROR))
    slave.init()
    slave.fmu.doStep(0.0, 0.01)


@pytest.mark.parametrize("h", [-0.01, 0.0, math.nan])
def test_bad_step_size_is_rejected(slave, h):
    _started(slave)
    assert status_of(slave.fmu.doStep, 0.01, h) == ERROR
    assert any("communicationStepSize" in m and repr(h) in m for m in slave.texts(ERROR))
    _assert_recovers(slave, 0.01)


def test_time_going_backwards_is_rejected(slave):
    _started(slave)
    assert status_of(slave.fmu.doStep, -1.0, 0.01) == ERROR
    assert any("currentCommunicationPoint = -1.0" in m for m in slave.texts(ERROR))
    _assert_recovers(slave, 0.01)


def test_setting_fixed_parameters_after_initialization_or_outputs_is_rejected(slave):
    _started(slave)
    assert status_of(slave.fmu.setReal, [slave.vr["leg[2].base_joint.x"]], [1.0]) == ERROR
    assert status_of(slave.fmu.setBoolean, [slave.vr["estimate_derivatives"]], [True]) == ERROR
    assert status_of(slave.fmu.setReal, [slave.vr["actuator_force[2]"]], [1.0]) == ERROR
    assert status_of(slave.fmu.getReal, [slave.vr["status"]]) == ERROR
    assert status_of(slave.fmu.getReal, [99999]) == ERROR
    text = " ".join(slave.texts(ERROR))
    assert "leg[2].base_joint.x = 1.0" in text and "variability fixed" in text and "estimate_derivatives" in text
    assert "actuator_force[2]" in text and "99999" in text
    _assert_recovers(slave, 0.01)


def _ill_conditioned_setup():
    """The reference platform with a longer stroke, and a yaw (found with the core) where its
    Jacobian is ill-conditioned but every leg is inside the stroke."""
    params = REF.replace(stroke_max_m=1.3)
    for yaw in np.linspace(1.5, 1.9, 401):
        pose = np.array(REF.home_pose) + [0, 0, 0, 0, 0, yaw]
        r = sc.inverse_dynamics(params, pose, [0] * 6, [0] * 6)
        if r.status == sc.Status.ILL_CONDITIONED:
            return params, pose
    raise AssertionError("no ill-conditioned pose found for the test")


def test_ill_conditioned_pose_is_discarded(slave):
    params, pose = _ill_conditioned_setup()
    slave.init(stroke__max_length=params.stroke_max_m, infeasible_pose_policy=DISCARD_POLICY)
    slave.set_inputs(params.home_pose)
    valid = slave.outputs()
    slave.fmu.doStep(0.0, 0.01)
    slave.set_inputs(pose)
    assert status_of(slave.fmu.doStep, 0.01, 0.01) == DISCARD
    assert slave.status() == sc.Status.ILL_CONDITIONED
    text = " ".join(slave.texts(DISCARD))
    assert "jacobian_cond" in text and "ill-conditioned" in text and f"pose.yaw = {float(pose[5])!r}" in text
    np.testing.assert_array_equal(slave.outputs(), valid)      # last valid outputs kept
    slave.set_inputs(params.home_pose)
    assert slave.status() == 0
    slave.fmu.doStep(0.02, 0.01)


def test_invalid_parameter_is_reported_by_a_get_in_initialization_mode(slave):
    slave.fmu.setupExperiment(startTime=0.0)
    slave.fmu.enterInitializationMode()
    slave.set(platform__mass=-3.0)
    assert status_of(slave.fmu.getReal, [slave.vr["actuator_force[1]"]]) == ERROR
    assert any("platform.mass" in m and "-3.0" in m for m in slave.texts(ERROR)), slave.messages
    slave.set(platform__mass=50.0)                     # corrected before leaving initialization
    assert status_of(slave.fmu.exitInitializationMode) == OK
    expected, _ = core_outputs(REF.replace(platform_mass_kg=50.0), REF.home_pose)
    np.testing.assert_allclose(slave.outputs(), expected, rtol=1e-12, atol=1e-12)


def test_nan_in_ignored_derivative_inputs_is_accepted_when_estimating(slave):
    """With estimate_derivatives the pose_dot/pose_ddot inputs are unused: NaN there is harmless,
    while NaN in the pose is still refused."""
    slave.init(estimate_derivatives=True, infeasible_pose_policy=DISCARD_POLICY)
    slave.set_inputs(REF.home_pose, pose_dot=(math.nan,) * 6, pose_ddot=(math.inf,) * 6)
    np.testing.assert_allclose(slave.outputs(), core_outputs(REF, REF.home_pose)[0], rtol=1e-12, atol=1e-12)
    assert slave.status() == 0
    slave.set_named({"pose.x": math.nan})
    assert status_of(slave.fmu.doStep, 0.0, 0.01) == DISCARD
    assert any("pose.x" in m for m in slave.texts(DISCARD))
