"""Hypothesis fuzz of the FMU's inputs and parameters, both builds: no crash, no fmi2Fatal, the
getters always fmi2OK and never with a non-finite output (huge finite inputs such as pose_dot =
1e154 or a platform mass of 1e308 overflow: the outputs are then held and ``status`` says so), and
the outputs with ``status`` 0 are stewart_core's."""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_fmu_support import INPUT_NAMES, KINDS, REAL_OUTPUT_NAMES, Slave

import stewart_core as sc

REF = sc.builtin_params("reference")
FATAL = 4

pytestmark = pytest.mark.parametrize("kind", KINDS)

#: any double, with extra weight on the edges: huge, tiny, non-finite
_number = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                    st.sampled_from([0.0, 1e154, -1e154, 1e306, 1e308, -1e308, 5e-324, math.nan, math.inf]))
_offsets = st.lists(st.floats(-0.3, 0.3), min_size=6, max_size=6)


@pytest.fixture(scope="module")
def slaves():
    made = {}
    yield made
    for s in made.values():
        s.fmu.freeInstance()


def _status(call, *args) -> int:
    try:
        call(*args)
    except FMICallException as exc:
        return exc.status
    return 0


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(offsets=_offsets, which=st.lists(st.integers(0, 23), max_size=4), values=st.lists(_number, min_size=4,
       max_size=4), mass=st.sampled_from([REF.platform_mass_kg, 1e308, 1e-300]),
       gravity_z=st.sampled_from([-9.81, -1e308, 0.0]))
def test_fuzzed_inputs_and_parameters(kind, slaves, offsets, which, values, mass, gravity_z):
    if kind not in slaves:
        slaves[kind] = Slave(kind=kind, logging_on=False)
    s = slaves[kind]
    s.fmu.reset()
    s.messages.clear()
    s.fmu.setupExperiment(startTime=0.0)
    s.fmu.enterInitializationMode()
    s.set_named({"platform.mass": mass, "gravity.z": gravity_z})
    assert _status(s.fmu.exitInitializationMode) == 0
    u = [*(np.asarray(REF.home_pose) + offsets)] + [0.0] * 18
    for i, x in zip(which, values, strict=False):
        u[i] = x
    s.set_named(dict(zip(INPUT_NAMES, u, strict=True)))
    status = _status(s.fmu.getReal, [s.vr[n] for n in REAL_OUTPUT_NAMES])
    assert status == 0                                   # a getter never discards (FMI 2.0 2.1.3)
    outputs = s.outputs()
    assert np.all(np.isfinite(outputs)), (u, outputs)
    if s.status() == 0:
        params = REF.replace(platform_mass_kg=mass, gravity_m_s2=(0.0, 0.0, gravity_z))
        r = sc.inverse_dynamics(params, u[0:6], u[6:12], u[12:18], u[18:21], u[21:24])
        assert r.status == 0
        np.testing.assert_allclose(outputs[:6], r.actuator_force_N, rtol=1e-12, atol=1e-9)
    step = _status(s.fmu.doStep, 0.0, 1e-3)
    assert step == 0                                     # the default policy (hold) accepts every step
