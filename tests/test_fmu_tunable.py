"""Tunable parameters of both builds: a change during a run means what a new run with the new value
means (the outputs of a fresh instance, and stewart_core's, to 1e-12), an invalid value is refused
whole with a message naming it, and FMU states carry the changed values."""

from __future__ import annotations

import numpy as np
import pytest
from test_fmu_support import KINDS, Slave, core_outputs, status_of, trajectory

import stewart_core as sc

REF = sc.builtin_params("reference")
OK, ERROR = 0, 3
TOL = dict(rtol=1e-12, atol=1e-12)
H = 0.01
CHANGE_STEP = 5

pytestmark = pytest.mark.parametrize("kind", KINDS)

#: FMU parameter, new value, the same platform for stewart_core (variant: the core's variant name)
CHANGES = {
    "platform.mass": (120.0, dict(platform_mass_kg=120.0)),
    "platform.com.z": (0.12, dict(platform_com_m=(0.0, 0.0, 0.12))),
    "platform.inertia.zz": (6.0, "inertia"),      # <= xx + yy (triangle inequality)
    "leg[3].upper.mass": (4.5, "leg"),
    "friction.prismatic": (250.0, dict(friction_prismatic_N_s_m=250.0)),
    "friction.universal": (1.5, dict(friction_universal_N_m_s=1.5)),
    "gravity.x": (1.2, dict(gravity_m_s2=(1.2, 0.0, -9.81))),
    "variant": (1, "no_spin"),
}


def _core_platform(name: str):
    value, change = CHANGES[name]
    if change == "inertia":
        inertia = np.array(REF.platform_inertia_kg_m2, float)
        inertia[2, 2] = value
        return REF.replace(platform_inertia_kg_m2=inertia), "full"
    if change == "leg":
        flat = sc.flatten_params(REF)
        flat[name] = value
        return sc.unflatten_params(flat, name="changed"), "full"
    if change == "no_spin":
        return REF, "no_spin"
    return REF.replace(**change), "full"


def _inputs(k: int):
    pose, pose_dot, pose_ddot = trajectory(k * H, REF.home_pose)
    return pose, pose_dot, pose_ddot


def _run(slave, n: int, change: tuple[str, object] | None = None) -> list[np.ndarray]:
    outputs = []
    for k in range(n):
        if change is not None and k == CHANGE_STEP:
            slave.set(**{change[0].replace(".", "__"): change[1]})
        slave.set_inputs(*_inputs(k))
        outputs.append(slave.outputs())
        slave.fmu.doStep(k * H, H)
    return outputs


@pytest.mark.parametrize("name", list(CHANGES))
def test_a_change_mid_run_gives_the_outputs_of_a_run_with_the_new_value(kind, name):
    value = CHANGES[name][0]
    changed, fresh = Slave(kind=kind), Slave(kind=kind)
    try:
        changed.init()
        got = _run(changed, 10, (name, value))
        fresh.init(**{name.replace(".", "__"): value})     # the new value from the start
        expected_fresh = _run(fresh, 10)
    finally:
        changed.free()
        fresh.free()
    platform, variant = _core_platform(name)
    for k in range(10):
        pose, pose_dot, pose_ddot = _inputs(k)
        if k < CHANGE_STEP:
            np.testing.assert_allclose(got[k], core_outputs(REF, pose, pose_dot, pose_ddot)[0], **TOL)
        else:
            np.testing.assert_allclose(got[k], expected_fresh[k], **TOL)
            np.testing.assert_allclose(got[k], core_outputs(platform, pose, pose_dot, pose_ddot,
                                                            variant=variant)[0], **TOL)
    # the change has an effect at all (else the comparison above proves nothing)
    assert not np.allclose(got[CHANGE_STEP][:6], core_outputs(REF, *_inputs(CHANGE_STEP))[0][:6], rtol=1e-9)


def test_stroke_limits_change_what_is_held(kind):
    s = Slave(kind=kind)
    try:
        s.init()
        pose = list(REF.home_pose)
        pose[2] += 0.2                        # inside [0.68, 1.05] m, outside [0.68, 0.9] m
        s.set_inputs(pose)
        assert s.status() == 0
        s.fmu.doStep(0.0, H)
        s.set(stroke__max_length=0.9)
        s.set_inputs(pose)
        assert s.status() == sc.Status.STROKE_LIMIT
        s.set(stroke__max_length=1.05)
        assert s.status() == 0
    finally:
        s.free()


@pytest.mark.parametrize("name, value, fragment", [
    ("platform.mass", -5.0, "platform.mass = -5.0"),
    ("friction.spherical", -1.0, "friction.spherical = -1.0"),
    ("stroke.min_length", 1.2, "stroke"),
    ("variant", 9, "variant = 9"),
    ("infeasible_pose_policy", 7, "infeasible_pose_policy = 7"),
])
def test_an_invalid_change_is_refused_and_changes_nothing(kind, name, value, fragment):
    s = Slave(kind=kind)
    try:
        s.init()
        before = _run(s, 3)
        s.messages.clear()
        setter = s.fmu.setInteger if isinstance(value, int) else s.fmu.setReal
        assert status_of(setter, [s.vr[name]], [value]) == ERROR
        assert any(fragment in m and "rejected" in m for m in s.texts(ERROR)), s.messages
        original = s.fmu.getInteger([s.vr[name]]) if isinstance(value, int) else s.fmu.getReal([s.vr[name]])
        assert original[0] != value
        # the instance goes on with the values from before
        s.set_inputs(*_inputs(3))
        np.testing.assert_allclose(s.outputs(), core_outputs(REF, *_inputs(3))[0], **TOL)
        assert status_of(s.fmu.doStep, 3 * H, H) == OK
        np.testing.assert_allclose(before[2], core_outputs(REF, *_inputs(2))[0], **TOL)
    finally:
        s.free()


def test_fmu_states_carry_the_changed_values(kind):
    s = Slave(kind=kind)
    try:
        s.init()
        _run(s, 2)
        s.set(platform__mass=150.0)
        state = s.fmu.getFMUstate()
        s.set(platform__mass=60.0)
        s.fmu.setFMUstate(state)
        s.fmu.freeFMUstate(state)
        assert s.fmu.getReal([s.vr["platform.mass"]]) == [150.0]
        s.set_inputs(*_inputs(2))
        np.testing.assert_allclose(s.outputs(), core_outputs(REF.replace(platform_mass_kg=150.0), *_inputs(2))[0],
                                   **TOL)
    finally:
        s.free()
