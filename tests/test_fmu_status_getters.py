"""The FMI 2.0 status getters of the native FMU: the two kinds it has (fmi2LastSuccessfulTime,
fmi2Terminated) are fmi2OK with their values; every other kind, and fmi2GetStatus,
fmi2GetIntegerStatus and fmi2GetStringStatus, are fmi2Discard (nothing asynchronous is ever
pending) with a message naming the call and the kind asked for."""

from __future__ import annotations

import ctypes

import pytest
from fmpy.fmi1 import FMICallException
from test_fmu_support import Slave

OK, DISCARD = 0, 2
DO_STEP_STATUS, PENDING_STATUS, LAST_SUCCESSFUL_TIME, TERMINATED = 0, 1, 2, 3  # fmi2StatusKind


def _raw(call, *args) -> int:
    """The status of a raw fmpy fmi2* call (fmpy raises above fmi2Warning)."""
    try:
        return int(call(*args))
    except FMICallException as exc:
        return exc.status


@pytest.fixture
def slave():
    s = Slave(kind="native")
    s.init()
    s.fmu.doStep(0.0, 0.01)
    s.messages.clear()
    yield s
    s.free()


def test_the_kinds_it_has_are_ok_with_their_values(slave):
    real, flag = ctypes.c_double(-1.0), ctypes.c_int(7)
    assert _raw(slave.fmu.fmi2GetRealStatus, slave.fmu.component, LAST_SUCCESSFUL_TIME, ctypes.byref(real)) == OK
    assert real.value == 0.01
    assert _raw(slave.fmu.fmi2GetBooleanStatus, slave.fmu.component, TERMINATED, ctypes.byref(flag)) == OK
    assert flag.value == 0
    assert slave.texts(1) == []


@pytest.mark.parametrize("getter, kind, value, text", [
    ("fmi2GetStatus", DO_STEP_STATUS, ctypes.c_int, "fmi2GetStatus(0): no asynchronous step is ever pending"),
    ("fmi2GetRealStatus", DO_STEP_STATUS, ctypes.c_double,
     "fmi2GetRealStatus(0): only fmi2LastSuccessfulTime is available"),
    ("fmi2GetIntegerStatus", PENDING_STATUS, ctypes.c_int, "fmi2GetIntegerStatus(1): no integer status is defined"),
    ("fmi2GetBooleanStatus", LAST_SUCCESSFUL_TIME, ctypes.c_int,
     "fmi2GetBooleanStatus(2): only fmi2Terminated is available"),
    ("fmi2GetStringStatus", PENDING_STATUS, ctypes.c_char_p,
     "fmi2GetStringStatus(1): no asynchronous step is ever pending"),
])
def test_every_other_kind_is_a_discard_naming_the_call_and_the_kind(slave, getter, kind, value, text):
    out = value()
    assert _raw(getattr(slave.fmu, getter), slave.fmu.component, kind, ctypes.byref(out)) == DISCARD
    assert slave.texts(DISCARD) == [text]
