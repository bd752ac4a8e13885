"""The StewartPlatformPlant FMU's interface: forward dynamics of the platform, integrated inside.

Inputs the six actuator forces and the external wrench (the inverse FMU's names and meanings);
parameters every platform parameter of the inverse FMU (same names, same start values, same
tunability), its ``variant``, the initial state and the integrator's sub-step bound; outputs the
state (pose, pose_dot), pose_ddot, the legs' lengths and rates, the energies and ``status``.
docs/plant.md describes the behaviour; this table generates modelDescription.xml and
``fmu/native/plant/sp_variables.h`` (``python -m fmu.c_header``).
"""

from __future__ import annotations

import functools

import stewart_core as sc
from stewart_core.vocabulary import MASS_MATRIX_FLAG, STATUS_FLAGS, XYZ

from . import stewart_platform_interface as spi
from .model_interface import POSE_DDOT_UNITS, POSE_DOT_UNITS, ModelInterface, c_name, leg_group, pose_group
from .stewart_platform_interface import Variable

MODEL_IDENTIFIER = "StewartPlatformPlant"
DESCRIPTION = ("Forward dynamics of a 6-UPS Stewart platform (the inverse-dynamics model of the StewartPlatform "
               "FMU solved for the accelerations), integrated with fixed-step RK4: the motion under actuator forces")

#: Default bound of the RK4 sub-step [s]: a communication step h is split into ceil(h / max_substep) equal steps.
DEFAULT_MAX_SUBSTEP = 1e-3
#: At most this many RK4 sub-steps in one fmi2DoStep (a larger h / max_substep is refused: never a hang).
MAX_SUBSTEPS_PER_STEP = 1_000_000
#: The highest order of input derivative fmi2SetRealInputDerivatives takes (canInterpolateInputs): over a step
#: the inputs follow their Taylor polynomial of orders 1..3 in the time since the step's start, so forces a
#: master knows to third order keep the integration fourth order.
MAX_INPUT_DERIVATIVE_ORDER = 3

#: The status bits of the plant: the inverse dynamics' flags and the forward dynamics' mass-matrix flag.
PLANT_STATUS_FLAGS = (*STATUS_FLAGS, MASS_MATRIX_FLAG)

#: Values of ``infeasible_state_policy``: what fmi2DoStep does when the state cannot be integrated over a
#: step (non-finite input or acceleration, a degenerate leg, a singular mass matrix at some RK4 stage).
POLICIES: tuple[tuple[str, str], ...] = (
    ("discard", "fmi2DoStep returns fmi2Discard and the state stays at the start of the step (for masters that "
                "retry or reduce the step); the same step repeated with nothing changed is then accepted, held"),
    ("warning", "fmi2DoStep returns fmi2Warning; the step is accepted with the state held"),
    ("hold", "fmi2DoStep returns fmi2OK; time advances with the state held (pose and pose_dot keep their values) "
             "and status says why; the default, for hosts that stop at any status other than fmi2OK"),
)
DEFAULT_POLICY = 2


def _inputs() -> list[Variable]:
    out = leg_group("actuator_force", "input", "continuous",
                    "actuator force of leg {i} along the leg (positive extends the leg)", "N", 0.0, kind="input")
    for prefix, unit, what in (("f_ext", "N", "external force"), ("m_ext", "N.m", "external moment")):
        out += [Variable(f"{prefix}.{ax}", "Real", "input", "continuous",
                         f"{what} on the platform at its origin, {ax} in the platform frame", unit, 0.0, kind="input")
                for ax in XYZ]
    return out


def _parameters() -> list[Variable]:
    platform = [v for v in spi.variables() if v.kind in ("param", "variant")]
    home = sc.builtin_params("reference").home_pose
    out = list(platform)
    out += pose_group("initial_pose", "parameter", "fixed",
                      "initial pose.{k} (default: the reference platform's home pose)", starts=home, kind="initial")
    out += pose_group("initial_pose_dot", "parameter", "fixed", "initial pose_dot.{k}", POSE_DOT_UNITS,
                      (0.0,) * 6, kind="initial")
    out.append(Variable("max_substep", "Real", "parameter", "fixed",
                        "bound of the RK4 sub-step: a communication step h is integrated in ceil(h / max_substep) "
                        f"equal RK4 steps (at most {MAX_SUBSTEPS_PER_STEP} per step)", "s", DEFAULT_MAX_SUBSTEP,
                        spi._POSITIVE, kind="substep"))
    out.append(Variable("infeasible_state_policy", "Integer", "parameter", "tunable",
                        "how a step whose state cannot be integrated is reported (the getters always return fmi2OK "
                        "with finite values): " + "; ".join(f"{i} {n}: {t}" for i, (n, t) in enumerate(POLICIES)),
                        start=DEFAULT_POLICY, min=0, max=len(POLICIES) - 1, kind="policy"))
    return out


def _outputs() -> list[Variable]:
    out = pose_group("pose", "output", "continuous", "platform pose {k} (the integrator's state)", kind="output")
    out += pose_group("pose_dot", "output", "continuous", "time derivative of pose.{k} (the integrator's state)",
                      POSE_DOT_UNITS, kind="output")
    out += pose_group("pose_ddot", "output", "continuous",
                      "second time derivative of pose.{k} at the current state and inputs (forward dynamics)",
                      POSE_DDOT_UNITS, kind="output")
    out += leg_group("leg_length", "output", "continuous", "length of leg {i}", "m", kind="output")
    out += leg_group("leg_rate", "output", "continuous", "rate of change of the length of leg {i}", "m/s",
                     kind="output")
    for name, text in (
            ("kinetic_energy", "kinetic energy of the platform and of every leg part"),
            ("potential_energy", "gravitational potential energy of the platform and of every leg part "
                                 "(zero at the world origin)"),
            ("actuator_work", "work done by the six actuator forces since the start (integrated with the state)"),
            ("friction_loss", "energy dissipated by the joints' viscous friction since the start (integrated "
                              "with the state)")):
        out.append(Variable(name, "Real", "output", "continuous", text, "J", kind="output"))
    out.append(Variable("status", "Integer", "output", "discrete",
                        "status flags (bitwise OR) of the current state and inputs, and of the last step if it "
                        "could not be integrated: 0 ok, " + ", ".join(f"{f.bit} {f.text}" for f in PLANT_STATUS_FLAGS),
                        kind="status"))
    return out


_FLOW = ("actuator_force", "f_ext", "m_ext")


def _c_defines(spec: tuple[Variable, ...]) -> tuple[str, ...]:
    params = [vr for vr, v in enumerate(spec) if v.kind == "param"]
    p0 = params[0]
    assert params == list(range(p0, p0 + len(params))), "platform parameters must be contiguous"
    lines = [f"#define SP_VR_PARAMS {p0} /* the platform parameters, contiguous, in the kernel's order */",
             f"#define SP_N_PLATFORM_PARAMS {len(params)}",
             f"#define SP_N_VARIANT_VALUES {len(spi.VARIANTS)}",
             f"#define SP_N_POLICY_VALUES {len(POLICIES)}",
             '#define SP_VARIANT_CHOICES "' + ", ".join(f"{v.code} ({v.name})" for v in spi.VARIANTS) + '"',
             '#define SP_POLICY_CHOICES "' + ", ".join(f"{i} ({n})" for i, (n, _) in enumerate(POLICIES)) + '"',
             "#define SP_POLICY_DISCARD 0", "#define SP_POLICY_WARNING 1", "#define SP_POLICY_HOLD 2",
             f"#define SP_MAX_SUBSTEPS {MAX_SUBSTEPS_PER_STEP}",
             f"#define SP_MAX_INPUT_DERIVATIVE_ORDER {MAX_INPUT_DERIVATIVE_ORDER} /* canInterpolateInputs */",
             "#define SP_POSE_AXES {" + ", ".join(f'"{k}"' for k in spi.POSE_AXES) + "}",
             "/* index of each platform-wide parameter in the parameter vector */"]
    lines += [f"#define SP_P_{c_name(spec[vr].name)} {vr - p0}"
              for vr in params if not spec[vr].name.startswith("leg[")]
    lines += [f"#define SP_N_STATUS_FLAGS {len(PLANT_STATUS_FLAGS)}",
              "#define SP_STATUS_FLAG_TEXTS { \\"]
    lines += [f'    {{{f.bit}, "{f.text}"}}, \\' for f in PLANT_STATUS_FLAGS]
    lines += ["}"]
    return tuple(lines)


@functools.lru_cache(maxsize=1)
def interface() -> ModelInterface:
    spec = tuple(_inputs() + _parameters() + _outputs())
    deps = {"pose": (), "pose_dot": (), "leg_length": (), "leg_rate": (), "kinetic_energy": (),
            "potential_energy": (), "actuator_work": (), "friction_loss": (),
            "pose_ddot": _FLOW, "status": _FLOW}
    return ModelInterface(MODEL_IDENTIFIER, DESCRIPTION, spec, deps, c_defines=_c_defines(spec),
                          can_interpolate_inputs=True, extra_units=(("J", (("kg", 1), ("m", 2), ("s", -2))),))
