"""What the closed-loop FMUs (plant, controller, pose source; FMI 2.0) refuse alike, through the helpers
they share (fw_common.c): a step size that is not a finite number > 0, a communication point before
the last accepted one (the controller and the pose source; the plant checks its own time), a
directional derivative (none of them provides one), invalid parameters at
fmi2ExitInitializationMode (the plant's and the inverse FMU's kernel errors name the parameter), and
an invalid tunable parameter while stepping.  Each an fmi2Error with the one message naming the value."""

from __future__ import annotations

import math

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi3 import FMU3Slave, fmi3Float64, fmi3ValueReference
from model_fmu_support import ModelSlave, built_model_fmu3

OK, ERROR = 0, 3
MODELS = ("plant", "controller", "pose_source")


@pytest.fixture
def stepped():
    slaves = []

    def make(name: str) -> ModelSlave:
        s = ModelSlave(name)
        slaves.append(s)
        assert s.init() == OK, s.errors()
        assert s.step(0.0, 0.01) == OK, s.errors()
        s.messages.clear()
        return s

    yield make
    for s in slaves:
        s.free()


@pytest.mark.parametrize("name", MODELS)
@pytest.mark.parametrize("h", [0.0, -0.01, float("nan"), float("inf")])
def test_a_step_size_that_is_not_a_finite_positive_number_is_an_error(stepped, name, h):
    s = stepped(name)
    assert s.step(0.01, h) == ERROR
    assert s.errors() == [f"doStep rejected: communicationStepSize = {h!r} must be a finite number > 0"]


@pytest.mark.parametrize("name", ["controller", "pose_source"])
@pytest.mark.parametrize("t", [-0.5, float("nan")])
def test_a_communication_point_before_the_last_accepted_one_is_an_error(stepped, name, t):
    s = stepped(name)
    assert s.step(t, 0.01) == ERROR
    assert s.errors() == [f"doStep rejected: currentCommunicationPoint = {t!r} does not follow the last accepted "
                          "communication point 0.0"]
    assert s.step(0.0, 0.01) == OK   # a repeat of the last accepted step is allowed


def test_the_pose_source_refuses_a_step_whose_end_is_not_finite(stepped):
    s = stepped("pose_source")
    assert s.step(1e308, 1e308) == ERROR
    assert s.errors() == ["doStep rejected: currentCommunicationPoint = 1e+308 does not follow the last accepted "
                          "communication point 0.0"]


@pytest.mark.parametrize("name", MODELS)
def test_no_model_provides_a_directional_derivative(stepped, name):
    s = stepped(name)
    output = next(v.valueReference for v in s.md.modelVariables if v.causality == "output" and v.type == "Real")
    given = [v.valueReference for v in s.md.modelVariables if v.causality == "input" and v.type == "Real"][:1]
    # the pose source has no inputs: no knowns
    status, _ = s.call(s.fmu.getDirectionalDerivative, [output], given, [1.0] * len(given))
    assert status == ERROR
    assert s.errors() == ["fmi2GetDirectionalDerivative: not provided by this FMU "
                          "(providesDirectionalDerivative=false)"]


@pytest.mark.parametrize("name, parameter, value, reason", [
    ("controller", "kp", -1.0, "invalid parameter kp = -1.0: must be a finite number >= 0"),
    ("plant", "platform.mass", -5.0, "platform.mass = -5.0"),
])
def test_an_invalid_tunable_parameter_is_refused_and_keeps_its_value(stepped, name, parameter, value, reason):
    s = stepped(name)
    before = s.get(parameter)
    assert s.set(**{parameter: value}) == ERROR
    (message,) = s.errors()
    assert message.startswith("tunable parameter change rejected, the parameters keep their values: "), message
    assert reason in message, message
    assert s.get(parameter) == before


@pytest.mark.parametrize("name, parameter, value, message", [
    ("plant", "platform.mass", -5.0,
     "invalid parameter platform.mass = -5.0: mass must be positive [parameter platform.mass = -5.0]"),
    ("inverse", "platform.mass", -5.0,
     "invalid parameter platform.mass = -5.0: mass must be positive [parameter platform.mass = -5.0]"),
    ("controller", "kp", -1.0, "invalid parameter kp = -1.0: must be a finite number >= 0"),
    ("pose_source", "trajectory", 9, "invalid parameter trajectory = 9: must be one of 0 (p2p), 1 (sine), 2 (csv)"),
])
def test_invalid_parameters_end_initialization_with_one_error_naming_them(name, parameter, value, message):
    s = ModelSlave(name)
    try:
        s.fmu.setupExperiment(startTime=0.0)
        s.fmu.enterInitializationMode()
        assert s.set(**{parameter: value}) == OK
        status, _ = s.call(s.fmu.exitInitializationMode)
        assert status == ERROR
        assert s.errors() == [message]
    finally:
        s.fmu.freeInstance()


def _size(v) -> int:
    return math.prod(int(d.start) for d in v.dimensions) if v.dimensions else 1


@pytest.mark.parametrize("name", ["controller", "plant"])
def test_fmi3_derivatives_are_refused_outside_their_modes_and_where_not_provided(name):
    """FMI 3.0: both derivative calls check the mode first (the framework), then the model says it
    provides none, naming the FMI 3.0 call."""
    fmu = built_model_fmu3(name)
    md = read_model_description(str(fmu))
    output = next(v for v in md.modelVariables if v.causality == "output" and v.type == "Float64")
    given = next(v for v in md.modelVariables if v.causality == "input" and v.type == "Float64")
    messages: list[tuple[int, str]] = []
    s = FMU3Slave(guid=md.guid, unzipDirectory=extract(str(fmu)), modelIdentifier=md.coSimulation.modelIdentifier)
    s.instantiate(logMessage=lambda env, status, category, message: messages.append((status, message.decode())))
    n_out, n_in = _size(output), _size(given)

    def call(function: str, n_seed: int, n_sensitivity: int) -> int:
        return getattr(s.dll, function)(s.component, (fmi3ValueReference * 1)(output.valueReference), 1,
                                        (fmi3ValueReference * 1)(given.valueReference), 1,
                                        (fmi3Float64 * n_seed)(*([1.0] * n_seed)), n_seed,
                                        (fmi3Float64 * n_sensitivity)(), n_sensitivity)

    try:
        for function in ("fmi3GetDirectionalDerivative", "fmi3GetAdjointDerivative"):
            messages.clear()
            assert call(function, 1, 1) == ERROR
            assert [m for st, m in messages if st >= ERROR] == [
                f"{function} called in state 'instantiated': not allowed there"]
        s.enterInitializationMode(startTime=0.0)
        s.exitInitializationMode()
        for function, n_seed, n_sensitivity in (("fmi3GetDirectionalDerivative", n_in, n_out),
                                                ("fmi3GetAdjointDerivative", n_out, n_in)):
            messages.clear()
            assert call(function, n_seed, n_sensitivity) == ERROR
            assert [m for st, m in messages if st >= ERROR] == [
                "fmi3GetDirectionalDerivative: not provided by this FMU (providesDirectionalDerivative=false)"]
    finally:
        s.freeInstance()
