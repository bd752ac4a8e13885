"""What the closed-loop FMUs (plant, controller, pose source; FMI 2.0) refuse alike, through the helpers
they share (fw_common.c): a step size that is not a finite number > 0, a communication point before
the last accepted one (the controller and the pose source; the plant checks its own time), a
directional derivative (none of them provides one), invalid parameters at
fmi2ExitInitializationMode (the plant's and the inverse FMU's kernel errors name the parameter), and
an invalid tunable parameter while stepping.  Each an fmi2Error with the one message naming the value."""

from __future__ import annotations

import pytest
from model_fmu_support import ModelSlave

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
