"""The StewartController FMU's interface: leg-space PD feedback plus feedforward, direct feedthrough.

    feedback_force[i] = kp (leg_length_ref[i] - leg_length[i]) + kd (leg_rate_ref[i] - leg_rate[i])
    actuator_force[i] = feedforward_gain feedforward_force[i] + feedback_force[i]

The same gains for every leg.  In the closed loop the feedforward and the references come from the
inverse-dynamics FMU (StewartPlatform), the measured leg lengths and rates from the plant
(StewartPlatformPlant).  This table generates modelDescription.xml and
``fmu/native/controller/sp_variables.h`` (``python -m fmu.c_header``).
"""

from __future__ import annotations

import functools

from .model_interface import ModelInterface, leg_group
from .stewart_platform_interface import Variable

MODEL_IDENTIFIER = "StewartController"
DESCRIPTION = ("Leg-space PD controller with feedforward for a 6-UPS Stewart platform: actuator forces from the "
               "inverse dynamics' forces and the leg length and rate errors")

#: Default gains: with about 30 kg of effective mass per leg of the reference platform, a natural frequency
#: near 9 Hz and a damping ratio near 0.6 (the closed loop's documented gains live with the system files).
DEFAULT_KP = 1.0e5
DEFAULT_KD = 2.0e3

#: status bits (stewart_core.vocabulary.STATUS_FLAGS' INVALID_INPUT and NON_FINITE)
INVALID_INPUT, NON_FINITE = 8, 16


@functools.lru_cache(maxsize=1)
def interface() -> ModelInterface:
    spec = leg_group("feedforward_force", "input", "continuous",
                     "feedforward force of leg {i} (the inverse dynamics' actuator force)", "N", 0.0, kind="input")
    spec += leg_group("leg_length_ref", "input", "continuous", "commanded length of leg {i}", "m", 0.0, kind="input")
    spec += leg_group("leg_rate_ref", "input", "continuous", "commanded rate of leg {i}", "m/s", 0.0, kind="input")
    spec += leg_group("leg_length", "input", "continuous", "measured length of leg {i}", "m", 0.0, kind="input")
    spec += leg_group("leg_rate", "input", "continuous", "measured rate of leg {i}", "m/s", 0.0, kind="input")
    spec += [Variable("kp", "Real", "parameter", "tunable", "proportional gain on the leg length error (every leg)",
                      "N/m", DEFAULT_KP, 0.0, kind="gain"),
             Variable("kd", "Real", "parameter", "tunable", "derivative gain on the leg rate error (every leg)",
                      "N.s/m", DEFAULT_KD, 0.0, kind="gain"),
             Variable("feedforward_gain", "Real", "parameter", "tunable",
                      "weight of the feedforward force: 1 feedforward on, 0 feedback alone", "1", 1.0, kind="gain")]
    spec += leg_group("actuator_force", "output", "continuous",
                      "actuator force of leg {i}: feedforward_gain * feedforward_force + feedback_force", "N",
                      kind="output")
    spec += leg_group("feedback_force", "output", "continuous",
                      "PD force of leg {i}: kp * (leg_length_ref - leg_length) + kd * (leg_rate_ref - leg_rate)", "N",
                      kind="output")
    spec.append(Variable("status", "Integer", "output", "discrete",
                         f"0 ok, {INVALID_INPUT} invalid input (a non-finite input: the outputs hold their last valid "
                         f"values), {NON_FINITE} non-finite result (an overflow: held as well)", kind="status"))
    inputs = ("feedforward_force", "leg_length_ref", "leg_rate_ref", "leg_length", "leg_rate")
    deps = {"actuator_force": inputs, "feedback_force": inputs[1:], "status": inputs}
    return ModelInterface(MODEL_IDENTIFIER, DESCRIPTION, tuple(spec), deps,
                          c_defines=(f"#define SP_INVALID_INPUT {INVALID_INPUT}",
                                     f"#define SP_NON_FINITE {NON_FINITE}"),
                          extra_units=(("N/m", (("kg", 1), ("s", -2))),))
