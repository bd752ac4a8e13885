"""Behaviour both builds must have, each found in a real importer: an infeasible pose never ends a
simulation, a step repeated from the last accepted point is accepted, the infeasible-pose policy,
non-finite results are never fmi2OK, and corrupted FMU states are rejected atomically."""

from __future__ import annotations

import json
import math
import re
import struct

import numpy as np
import pytest
from fmpy import simulate_fmu
from test_fmu_support import KINDS, REAL_OUTPUT_NAMES, Slave, built_fmu, core_outputs, status_of, trajectory, unzipped

import stewart_core as sc
from fmu import stewart_platform_interface as spi

REF = sc.builtin_params("reference")
OK, WARNING, DISCARD, ERROR = 0, 1, 2, 3
FMI2_TERMINATED = 3          # fmi2StatusKind
TOL = dict(rtol=1e-12, atol=1e-12)

pytestmark = pytest.mark.parametrize("kind", KINDS)


def _out_of_stroke():
    pose = list(REF.home_pose)
    pose[2] = 1.25
    return pose


DISCARD_POLICY, WARNING_POLICY, HOLD_POLICY = 0, 1, 2


def test_discard_never_reports_terminated(slave):
    slave.init(infeasible_pose_policy=DISCARD_POLICY)
    slave.set_inputs(_out_of_stroke())
    assert status_of(slave.fmu.doStep, 0.0, 0.01) == DISCARD
    assert slave.fmu.getBooleanStatus(FMI2_TERMINATED) is False
    assert slave.fmu.getRealStatus(2) == 0.0          # fmi2LastSuccessfulTime: not advanced


def test_simulate_fmu_through_an_out_of_stroke_segment_reaches_stop_time(kind):
    times = np.round(np.arange(0.0, 0.3 + 1e-9, 0.01), 10)
    rows = []
    for t in times:
        pose = list(REF.home_pose)
        pose[2] += 0.5 if 0.1 <= t < 0.2 else 0.02 * math.sin(5 * t)   # 0.1-0.2 s out of the stroke
        rows.append((t, *pose))
    names = ["pose.x", "pose.y", "pose.z", "pose.roll", "pose.pitch", "pose.yaw"]
    signals = np.array(rows, dtype=[("time", float)] + [(n, float) for n in names])
    result = simulate_fmu(str(built_fmu(kind)), start_time=0.0, stop_time=0.3, output_interval=0.01,
                          input=signals, output=["actuator_force[1]", "status"], logger=lambda *a: None)
    assert result["time"][-1] == pytest.approx(0.3)
    assert set(result["status"]) >= {0, sc.Status.STROKE_LIMIT}
    # after the segment the outputs are those of the core again: the last row (t = 0.3) holds the
    # outputs of the inputs applied at 0.29 (fmpy also records a row for each discarded attempt)
    pose = [signals[n][-2] for n in names]
    assert result["actuator_force[1]"][-1] == pytest.approx(core_outputs(REF, pose)[0][0], rel=1e-12)


def test_repeated_step_rolls_back_the_derivative_history(kind):
    """A master retries doStep from the last accepted point with a smaller step (another FMU
    discarded it): accepted, and the estimates then equal those of a run that took the small step."""
    def run(steps):
        s = Slave(kind=kind)
        try:
            s.init(estimate_derivatives=True)
            for t, h in steps:
                s.set_inputs(trajectory(t, REF.home_pose)[0])
                s.outputs()
                assert status_of(s.fmu.doStep, t, h) == OK, s.texts(1)
            t_end = steps[-1][0] + steps[-1][1]
            s.set_inputs(trajectory(t_end, REF.home_pose)[0])
            return s.outputs()
        finally:
            s.free()

    retried = run([(0.0, 0.01), (0.01, 0.01), (0.02, 0.01), (0.02, 0.004)])
    direct = run([(0.0, 0.01), (0.01, 0.01), (0.02, 0.004)])
    np.testing.assert_array_equal(retried, direct)


def test_warning_policy_holds_last_valid_outputs_and_advances(slave):
    slave.init(infeasible_pose_policy=WARNING_POLICY)
    slave.set_inputs(REF.home_pose)
    valid = slave.outputs()
    slave.fmu.doStep(0.0, 0.01)
    slave.messages.clear()
    slave.set_inputs(_out_of_stroke())
    assert status_of(slave.fmu.doStep, 0.01, 0.01) == OK          # fmpy raises only above warning
    assert slave.fmu.getRealStatus(2) == pytest.approx(0.02)      # the step was accepted
    assert any(s == WARNING and "outside the stroke" in m for s, _, m in slave.messages), slave.messages
    assert not slave.texts(DISCARD)
    np.testing.assert_array_equal(slave.outputs(), valid)
    assert slave.status() == sc.Status.STROKE_LIMIT
    slave.set_inputs(REF.home_pose)
    np.testing.assert_allclose(slave.outputs(), valid, **TOL)
    assert slave.status() == 0


def test_discarded_step_repeated_unchanged_is_accepted_with_ok_and_held_outputs(slave):
    """fmusim retries a discarded step from fmi2LastSuccessfulTime and ends the run at any status but
    fmi2OK; fmpy retries it forever: the unchanged repeat must return fmi2OK itself (not a warning)."""
    slave.init(infeasible_pose_policy=DISCARD_POLICY)
    slave.set_inputs(REF.home_pose)
    valid = slave.outputs()
    slave.fmu.doStep(0.0, 0.01)
    slave.set_inputs(_out_of_stroke())
    assert status_of(slave.fmu.fmi2DoStep, slave.fmu.component, 0.01, 0.01, 1) == DISCARD
    assert slave.fmu.getRealStatus(2) == pytest.approx(0.01)       # fmi2LastSuccessfulTime: not advanced
    slave.messages.clear()
    slave.set_inputs(_out_of_stroke())                              # the host applies the same inputs again
    assert slave.fmu.fmi2DoStep(slave.fmu.component, 0.01, 0.01, 1) == OK
    assert slave.fmu.getRealStatus(2) == pytest.approx(0.02)
    assert not slave.texts(WARNING) and not slave.texts(DISCARD)
    assert any(c == "logStatusWarning" and "repeated after its discard" in m for _, c, m in slave.messages), \
        slave.messages
    np.testing.assert_array_equal(slave.outputs(), valid)
    assert slave.status() == sc.Status.STROKE_LIMIT
    slave.set_inputs(_out_of_stroke())                              # the next infeasible point is discarded again
    assert status_of(slave.fmu.fmi2DoStep, slave.fmu.component, 0.02, 0.01, 1) == DISCARD


@pytest.mark.parametrize("change", ["another infeasible pose", "a parameter"])
def test_discarded_step_repeated_with_new_values_is_evaluated_anew(slave, change):
    """OK only for a step repeated with unchanged inputs: a master that tries other values at the
    point just discarded is told whether they are feasible, not that they are."""
    slave.init(infeasible_pose_policy=DISCARD_POLICY)
    slave.set_inputs(REF.home_pose)
    slave.outputs()
    slave.fmu.doStep(0.0, 0.01)
    slave.set_inputs(_out_of_stroke())
    assert status_of(slave.fmu.fmi2DoStep, slave.fmu.component, 0.01, 0.01, 1) == DISCARD
    slave.messages.clear()
    if change == "a parameter":
        slave.set(platform__mass=90.0)
        slave.set_inputs(_out_of_stroke())
    else:
        pose = _out_of_stroke()
        pose[2] = 1.3
        slave.set_inputs(pose)
    assert status_of(slave.fmu.fmi2DoStep, slave.fmu.component, 0.01, 0.01, 1) == DISCARD
    assert any("discarded" in m and "outside the stroke" in m for m in slave.texts(DISCARD)), slave.messages
    assert slave.fmu.getRealStatus(2) == pytest.approx(0.01)       # still not advanced
    slave.set_inputs(REF.home_pose)                                 # a feasible retry is accepted
    assert slave.fmu.fmi2DoStep(slave.fmu.component, 0.01, 0.01, 1) == OK
    assert slave.status() == 0


def test_hold_policy_returns_ok_with_held_outputs_and_a_warning_message(slave):
    """Policy 2 is for hosts that end a run at any status but fmi2OK (fmusim): the raw calls
    return fmi2OK, the outputs are held, and the status output and a warning message say why."""
    slave.init(infeasible_pose_policy=HOLD_POLICY)
    slave.set_inputs(REF.home_pose)
    valid = slave.outputs()
    slave.fmu.doStep(0.0, 0.01)
    slave.messages.clear()
    slave.set_inputs(_out_of_stroke())
    raw = slave.fmu.fmi2DoStep(slave.fmu.component, 0.01, 0.01, 1)   # the status itself, not fmpy's view
    assert raw == OK
    assert slave.fmu.getRealStatus(2) == pytest.approx(0.02)
    assert any(c == "logStatusWarning" and "outside the stroke" in m for _, c, m in slave.messages), slave.messages
    assert not slave.texts(DISCARD) and not slave.texts(WARNING)
    np.testing.assert_array_equal(slave.outputs(), valid)
    assert slave.status() == sc.Status.STROKE_LIMIT


def test_default_policy_holds_through_a_segment_with_one_message_at_each_end(kind):
    """The default (hold) reaches the stop time in hosts that end a run at any status but fmi2OK:
    every call returns fmi2OK, ``status`` marks each held step, and even with logging off the
    logger hears once where the segment begins (the leg, its length, the pose) and once where it ends."""
    s = Slave(kind=kind, logging_on=False)
    try:
        s.init()
        held, statuses = [], []
        for k in range(30):
            t = k * 0.01
            pose = list(REF.home_pose)
            pose[2] += 0.5 if 10 <= k < 20 else 0.002 * k         # steps 10-19 out of the stroke
            s.set_inputs(pose)
            values = s.outputs()
            statuses.append(s.status())
            assert np.all(np.isfinite(values))
            if 10 <= k < 20:
                held.append(values)
            assert s.fmu.fmi2DoStep(s.fmu.component, t, 0.01, 1) == OK
        assert s.fmu.getRealStatus(2) == pytest.approx(0.3)
        assert statuses == [0] * 10 + [sc.Status.STROKE_LIMIT] * 10 + [0] * 10
        assert all(np.array_equal(h, held[0]) for h in held)     # the outputs of step 9, held
        texts = [m for _, c, m in s.messages if c == "logStatusWarning"]
        assert len(s.messages) == len(texts) == 2, s.messages
        assert "t = 0.1: infeasible from here" in texts[0] and "leg_length[1] = " in texts[0]
        assert "outside the stroke [0.68, 1.05] m" in texts[0] and "pose.z = 1.25" in texts[0]
        assert texts[1] == "t = 0.2: feasible again after 10 held steps from t = 0.1"
    finally:
        s.free()


def test_outputs_before_any_valid_evaluation_are_the_home_solution(slave):
    """An infeasible start pose: no last valid outputs exist, so the getter holds the static
    solution at the home pose (fmi2OK, never NaN) and ``status`` says why."""
    slave.init()
    slave.set_inputs(_out_of_stroke())
    assert status_of(slave.fmu.getReal, [slave.vr["actuator_force[1]"]]) == OK
    np.testing.assert_allclose(slave.outputs(), core_outputs(REF, REF.home_pose)[0], **TOL)
    assert slave.status() == sc.Status.STROKE_LIMIT


def test_outputs_of_an_instance_with_invalid_parameters_are_an_error(slave):
    slave.fmu.setupExperiment(startTime=0.0)
    slave.fmu.enterInitializationMode()
    slave.set(platform__mass=-1.0)
    assert status_of(slave.fmu.exitInitializationMode) == ERROR
    slave.messages.clear()
    assert status_of(slave.fmu.getReal, [slave.vr["actuator_force[1]"]]) == ERROR
    assert any("outputs are not available" in m for m in slave.texts(ERROR)), slave.messages
    assert slave.fmu.getReal([slave.vr["platform.mass"]]) == [-1.0]     # parameters still readable


def test_invalid_policy_fails_initialization(slave):
    slave.fmu.setupExperiment(startTime=0.0)
    slave.fmu.enterInitializationMode()
    slave.set(infeasible_pose_policy=5)
    assert status_of(slave.fmu.exitInitializationMode) == ERROR
    assert any("infeasible_pose_policy = 5" in m for m in slave.texts(ERROR))


@pytest.mark.parametrize("name, value", [("pose_dot.roll", 1e154), ("pose_ddot.x", 1e306), ("m_ext.y", 1e308)])
def test_non_finite_result_from_finite_inputs_is_never_ok(slave, name, value):
    slave.init(infeasible_pose_policy=DISCARD_POLICY)
    slave.set_inputs(REF.home_pose)
    valid = slave.outputs()
    slave.set_named({name: value})
    assert status_of(slave.fmu.getReal, [slave.vr[n] for n in REAL_OUTPUT_NAMES]) == OK
    outputs = slave.outputs()
    assert np.all(np.isfinite(outputs))                 # fmi2OK: never a non-finite value
    if slave.status() == 0:                             # finite after all
        return
    assert slave.status() & 16
    np.testing.assert_array_equal(outputs, valid)       # held
    assert status_of(slave.fmu.doStep, 0.0, 0.01) == DISCARD
    text = " ".join(slave.texts(DISCARD))
    assert "non-finite result" in text and f"{name} = {value!r}" in text, text
    np.testing.assert_array_equal(slave.outputs(), valid)


def test_huge_pose_rate_is_reported_as_non_finite(slave):
    """pose_dot = 1e154 squares to inf in the centripetal terms: never OK."""
    slave.init()
    slave.set_inputs(REF.home_pose, pose_dot=(0.0, 0.0, 0.0, 1e154, 0.0, 0.0))
    assert status_of(slave.fmu.getReal, [slave.vr["actuator_force[1]"]]) == OK
    assert slave.status() & 16
    assert np.all(np.isfinite(slave.outputs()))


# ------------------------------------------------------------------ corrupted FMU states

def _fnv1a64(data: bytes) -> int:
    h = 0xCBF29CE484222325
    for b in data:
        h = ((h ^ b) * 0x100000001B3) & 0xFFFFFFFFFFFFFFFF
    return h


def _reseal(kind: str, data: bytes) -> bytes:
    """Recompute the checksum of edited state bytes, so only the content check can reject them."""
    if kind == "native":
        return data[:-8] + struct.pack("<Q", _fnv1a64(data[:-8]))
    magic, guid, _digest, body = data.split(b"\n", 3)
    return b"\n".join([magic, guid, f"{_fnv1a64(body):016x}".encode(), body])


def _corruptions(kind: str, good: bytes) -> dict[str, bytes]:
    flipped = bytearray(good)
    flipped[len(good) // 2] ^= 0x5A
    out = {"truncated": good[: len(good) // 3], "empty": b"", "flipped byte": bytes(flipped),
           "one byte longer": good + b"\0"}
    if kind == "native":
        out["wrong version"] = _reseal(kind, good[:8] + struct.pack("<I", 99) + good[12:])
        guid_field = good[24:64]
        out["foreign GUID"] = _reseal(kind, good[:24] + b"{00000000-0000-0000-0000-000000000000}\0\0" + good[64:])
        assert len(guid_field) == 40
    else:
        out["wrong version"] = good.replace(b"pythonfmu state 1", b"pythonfmu state 9", 1)
        guid = good.split(b"\n")[1]
        out["foreign GUID"] = _reseal(kind, good.replace(guid, b"{00000000-0000-0000-0000-000000000000}"))
    return out


def _started(slave):
    slave.init()
    slave.set_inputs(trajectory(0.1, REF.home_pose)[0])
    expected = slave.outputs()
    slave.fmu.doStep(0.0, 0.01)
    return expected


def test_corrupted_serialized_states_are_rejected_and_the_instance_still_works(slave, kind):
    expected = _started(slave)
    state = slave.fmu.getFMUstate()
    good = bytes(slave.fmu.serializeFMUstate(state))
    for what, data in _corruptions(kind, good).items():
        slave.messages.clear()
        assert status_of(slave.fmu.deSerializeFMUstate, data) == ERROR, what
        assert any("rejected FMU state" in m for m in slave.texts(ERROR)), (what, slave.messages)
        # a second corrupted state right after (this crashed pythonfmu before)
        assert status_of(slave.fmu.deSerializeFMUstate, data) == ERROR, what
        np.testing.assert_array_equal(slave.outputs(), expected)
    restored = slave.fmu.deSerializeFMUstate(good)
    slave.fmu.setFMUstate(restored)
    slave.fmu.freeFMUstate(restored)
    slave.fmu.freeFMUstate(state)
    slave.set_inputs(trajectory(0.2, REF.home_pose)[0])
    np.testing.assert_allclose(slave.outputs(), core_outputs(REF, trajectory(0.2, REF.home_pose)[0])[0], **TOL)
    slave.fmu.doStep(0.01, 0.01)


def _invalid_content(kind: str, good: bytes) -> bytes:
    """A state with a valid checksum but an invalid parameter (platform.mass = -1) in stepping mode."""
    # the values are the inputs, then the parameters in the table's order (SP_VR_PARAMS + SP_P_PLATFORM_MASS)
    value_index = spi.N_INPUTS + [s.name for s in sc.PARAM_SPECS].index("platform.mass")
    if kind == "native":
        offset = 72 + 8 * value_index                  # after the 72-byte header
        assert struct.unpack("<d", good[offset:offset + 8])[0] == REF.platform_mass_kg
        return _reseal(kind, good[:offset] + struct.pack("<d", -1.0) + good[offset + 8:])
    magic, guid, _digest, body = good.split(b"\n", 3)
    state = json.loads(body)
    state["val"][value_index] = -1.0
    return _reseal(kind, b"\n".join([magic, guid, b"0" * 16, json.dumps(state).encode()]))


def test_set_fmu_state_validates_everything_before_applying_anything(slave, kind):
    expected = _started(slave)
    state = slave.fmu.getFMUstate()
    bad = slave.fmu.deSerializeFMUstate(_invalid_content(kind, bytes(slave.fmu.serializeFMUstate(state)))) \
        if kind == "pythonfmu" else None
    if kind == "native":
        # the native FMU checks the content already when deserializing
        assert status_of(slave.fmu.deSerializeFMUstate,
                          _invalid_content(kind, bytes(slave.fmu.serializeFMUstate(state)))) == ERROR
    else:
        assert status_of(slave.fmu.setFMUstate, bad) == ERROR
    assert any("platform.mass" in m for m in slave.texts(ERROR)), slave.messages
    # nothing was applied: same outputs, same parameters, still stepping
    np.testing.assert_array_equal(slave.outputs(), expected)
    assert slave.fmu.getReal([slave.vr["platform.mass"]]) == [REF.platform_mass_kg]
    slave.fmu.doStep(0.01, 0.01)
    slave.fmu.freeFMUstate(state)


def test_state_whose_outputs_are_nan_but_marked_valid_is_rejected(slave, kind):
    """A restored state is checked whole, outputs included: one that would make fmi2GetReal answer
    fmi2OK with NaN never gets in."""
    expected = _started(slave)
    state = slave.fmu.getFMUstate()
    good = bytes(slave.fmu.serializeFMUstate(state))
    first_output = next(i for i, v in enumerate(unzipped(kind)[1].modelVariables) if v.causality == "output")
    if kind == "native":
        offset = 72 + 8 * first_output
        assert struct.unpack("<d", good[offset:offset + 8])[0] == expected[0]
        crafted = _reseal(kind, good[:offset] + struct.pack("<d", math.nan) + good[offset + 8:])
        assert status_of(slave.fmu.deSerializeFMUstate, crafted) == ERROR
    else:
        magic, guid, _d, body = good.split(b"\n", 3)
        st = json.loads(body)
        assert st["val"][first_output] == expected[0] and st["have_valid"]
        st["val"][first_output] = math.nan
        crafted = _reseal(kind, b"\n".join([magic, guid, b"0" * 16, json.dumps(st).encode()]))
        assert status_of(slave.fmu.setFMUstate, slave.fmu.deSerializeFMUstate(crafted)) == ERROR
    assert any("actuator_force[1] = nan is not a finite number" in m for m in slave.texts(ERROR)), slave.messages
    np.testing.assert_array_equal(slave.outputs(), expected)
    slave.fmu.freeFMUstate(state)


def test_state_with_bogus_mode_is_rejected(slave, kind):
    _started(slave)
    state = slave.fmu.getFMUstate()
    good = bytes(slave.fmu.serializeFMUstate(state))
    if kind == "native":
        bogus = _reseal(kind, good[:64] + struct.pack("<i", 77) + good[68:])
        assert status_of(slave.fmu.deSerializeFMUstate, bogus) == ERROR
    else:
        magic, guid, _d, body = good.split(b"\n", 3)
        st = json.loads(body)
        st["mode"] = "bogus"
        bogus = _reseal(kind, b"\n".join([magic, guid, b"0" * 16, json.dumps(st).encode()]))
        assert status_of(slave.fmu.setFMUstate, slave.fmu.deSerializeFMUstate(bogus)) == ERROR
    assert any(re.search(r"state|mode", m) for m in slave.texts(ERROR))
    slave.fmu.doStep(0.01, 0.01)                 # still usable
    slave.fmu.freeFMUstate(state)


@pytest.mark.parametrize("location", [b"file:///nonexistent/folder/resources", b"http://example.com/x", None])
def test_a_resource_location_without_the_fmu_never_crashes_the_host(kind, location):
    """In a subprocess, so that a crash is a failure: the native FMU needs no resources (any
    location works); the pythonfmu build refuses one without its slave (NULL + fmi2Error message)
    instead of crashing in pythonfmu."""
    import subprocess
    import sys

    directory, md = unzipped(kind)
    code = f"""
import ctypes
from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
from fmpy.fmi2 import fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, calloc, free
s = FMU2Slave(guid={md.guid!r}, unzipDirectory={str(directory)!r}, modelIdentifier="StewartPlatform", instanceName="x")
messages = []
cb = fmi2CallbackFunctions()
cb.logger = fmi2CallbackLoggerTYPE(lambda env, inst, status, cat, msg: messages.append(msg))
cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
c = s.fmi2Instantiate(b"x", 1, {md.guid.encode()!r}, {location!r}, ctypes.byref(cb), 0, 0)
print("instance" if c else "null", b" ".join(messages).decode())
if c:
    s.fmi2FreeInstance(c)
"""
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    if kind == "native":
        assert proc.stdout.startswith("instance")
    else:
        assert proc.stdout.startswith("null") and "fmuResourceLocation" in proc.stdout
