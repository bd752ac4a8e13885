"""The FMU's interface: every FMI variable of the StewartPlatform FMU, in value-reference order.

This table is the single source of truth for both builds of the FMU: it generates the
modelDescription.xml (:mod:`fmu.model_description`) and the C value-reference header of the native
FMU (``fmu/native/sp_variables.h``, written by ``python -m fmu.c_header``); the pythonfmu slave
registers exactly these variables (the value reference of a variable is its index here) and copies
the outputs in :data:`OUTPUTS` order; ``python -m fmu.interface --markdown --collapse`` prints it for
docs/fmu.md.  The parameters are :data:`stewart_core.PARAM_SPECS`; the variant codes, status bits
and texts and the pose axis names are :mod:`stewart_core.vocabulary`'s.

The module ships inside the FMU (``resources/``), next to the slave script, so it depends only on
the standard library and ``stewart_core``.  Its module name carries the project prefix because all
pythonfmu FMUs loaded into one process share a single ``sys.modules``.
"""

from __future__ import annotations

import functools
import math
import re
from dataclasses import dataclass
from typing import NamedTuple

import stewart_core as sc
from stewart_core.results import RESULT_FIELDS
from stewart_core.vocabulary import POSE_AXES, STATUS_FLAGS, VARIANTS, XYZ

#: Model identifier, class name of the slave and base name of the FMU file.
MODEL_IDENTIFIER = "StewartPlatform"

#: Unit name -> SI base-unit exponents (FMI 2.0 BaseUnit attributes kg, m, s, A, K, mol, cd, rad).
UNITS: dict[str, dict[str, int]] = {
    "1": {},
    "m": {"m": 1},
    "rad": {"rad": 1},
    "s": {"s": 1},
    "kg": {"kg": 1},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "kg.m2": {"kg": 1, "m": 2},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "rad/s": {"rad": 1, "s": -1},
    "rad/s2": {"rad": 1, "s": -2},
    "N.s/m": {"kg": 1, "s": -1},
    "N.m.s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1},
}

#: Display units: unit name -> (display unit, factor) with display value = factor * value.
DISPLAY_UNITS: dict[str, tuple[str, float]] = {
    "rad": ("deg", 180.0 / math.pi),
    "rad/s": ("deg/s", 180.0 / math.pi),
    "rad/s2": ("deg/s2", 180.0 / math.pi),
}

# The values of the Integer ``variant`` parameter are stewart_core.vocabulary.VARIANTS (code, name,
# description; an Integer, not an Enumeration: libcosim's FMI library ignores Enumeration variables),
# the bits of the ``status`` output are stewart_core.vocabulary.STATUS_FLAGS (plus nothing: the
# FMU's flags are the core's).  Both are re-exported here for the slave and the generators.
__all__ = ["POSE_AXES", "STATUS_FLAGS", "VARIANTS", "XYZ"]

#: Values of the Integer ``infeasible_pose_policy`` parameter: how an evaluation that gives no valid
#: outputs (pose outside the stroke, near-singular or ill-conditioned, non-finite input or result)
#: is reported.  Either way the outputs keep their last valid values (before any valid evaluation:
#: the static solution at the home pose), ``status`` gives the reason, and the getters return
#: fmi2OK (FMI 2.0 allows fmi2Discard in Co-Simulation only from fmi2DoStep, the setters and the
#: status getters).
POLICIES: tuple[tuple[str, str], ...] = (
    ("discard", "fmi2DoStep returns fmi2Discard and the step is not accepted, for masters that retry or "
                "reduce the step; a doStep repeated unchanged from the point it discarded is then accepted "
                "with fmi2OK, outputs held"),
    ("warning", "fmi2DoStep returns fmi2Warning; the step is accepted and time advances"),
    ("hold", "every call returns fmi2OK; the step is accepted and time advances, and the status output "
             "(and a logStatusWarning message at the start and end of each infeasible segment) tells; the "
             "default, for hosts that end a run at any status other than fmi2OK (OMSimulator, libcosim, "
             "fmusim, the FMU Compliance Checker)"),
)

#: The default ``infeasible_pose_policy``: ``hold`` reaches the stop time in every host of
#: docs/compatibility.md, while ``status`` marks every held step.
DEFAULT_POLICY = 2

#: FMI min is inclusive, so a parameter whose bound is exclusive (ParamSpec.min_exclusive, min 0: masses,
#: stroke lengths) gets the smallest positive double as min (x >= 5e-324 is x > 0 for doubles).
_POSITIVE = 5e-324

_WRENCH_DEPS = ("pose", "pose_dot", "pose_ddot", "f_ext", "m_ext")


#: The result fields the outputs copy, by name (their shape and unit are stated there, once).
_RESULT_FIELDS = {f.name: f for f in RESULT_FIELDS}


class Output(NamedTuple):
    """One group of Real outputs: FMI name, the :class:`stewart_core.InverseDynamicsResult` (and C
    ``sk_result``) field it copies, description (``{i}`` leg, ``{ax}`` axis), the input groups it
    depends on (ModelStructure).  Shape and unit are the result field's (``stewart_core.results.RESULT_FIELDS``)."""

    name: str
    field: str
    description: str
    depends_on: tuple[str, ...]

    @property
    def shape(self) -> str:
        """``leg``: ``name[i]``; ``leg_xyz``: ``name[i].x``; ``scalar``: ``name``."""
        f = _RESULT_FIELDS[self.field]
        return ("leg_xyz" if f.components == 3 else "leg") if f.per_leg else "scalar"

    @property
    def unit(self) -> str:
        """The result field's SI unit in FMI's spelling (``N.m``: a product is written with a dot)."""
        return _RESULT_FIELDS[self.field].unit.replace(" ", ".")


#: The Real outputs in value-reference order (then the Integer ``status``): the one list that the
#: variables, the slave's and the native model's output copy (``SP_FOR_EACH_REAL_OUTPUT``), the
#: ModelStructure and the cross-check read.
OUTPUTS: tuple[Output, ...] = (
    Output("actuator_force", "actuator_force_N",
           "actuator force of leg {i} along the leg (positive extends the leg)", _WRENCH_DEPS),
    Output("leg_length", "leg_length_m",
           "length of leg {i} (universal-joint centre to spherical-joint centre)", ("pose",)),
    Output("leg_rate", "leg_rate_m_s", "rate of change of the length of leg {i}", ("pose", "pose_dot")),
    Output("leg_accel", "leg_accel_m_s2", "second time derivative of the length of leg {i}",
           ("pose", "pose_dot", "pose_ddot")),
    Output("joint_force", "joint_force_N",
           "force of the platform on leg {i} at its spherical joint, {ax} in the world frame", _WRENCH_DEPS),
    Output("ujoint_moment", "ujoint_moment_N_m",
           "reaction moment of the base on leg {i} through its universal joint, {ax} in the world frame",
           _WRENCH_DEPS),
    Output("jacobian_cond", "jacobian_cond",
           "1-norm condition number of the scaled leg Jacobian (dimensionless)", ("pose",)),
)

#: Input groups an output depends on (ModelStructure): names of input prefixes.
OUTPUT_DEPENDENCIES: dict[str, tuple[str, ...]] = {
    **{o.name: o.depends_on for o in OUTPUTS}, "status": _WRENCH_DEPS}


def output_values(result) -> list[float]:
    """The Real outputs of one :class:`stewart_core.InverseDynamicsResult`, in value-reference order."""
    out: list[float] = []
    for o in OUTPUTS:
        value = getattr(result, o.field)
        out += [float(value)] if o.shape == "scalar" else value.ravel().tolist()
    return out


#: Default communication step of the DefaultExperiment [s].
DEFAULT_STEP_SIZE = 0.001


@dataclass(frozen=True)
class Variable:
    """One FMI scalar variable.

    type: ``Real``, ``Integer`` or ``Boolean``.
    causality/variability: FMI 2.0 attribute values (a ``tunable`` parameter may be set between
    communication points during a run; it applies from the next evaluation, as an input does).
    unit: FMI unit name (Real only); its display unit, if any, is in :data:`DISPLAY_UNITS`.
    start: start value (inputs and parameters), None for outputs.  min/max: the accepted range
    where FMI can express it.  kind: which part of the slave owns the value (``input``, ``param``,
    ``variant``, ``estimate``, ``policy``, ``output``, ``status``).
    """

    name: str
    type: str
    causality: str
    variability: str
    description: str
    unit: str | None = None
    start: float | int | bool | None = None
    min: float | None = None
    max: float | None = None
    kind: str = ""


def _inputs(home: tuple[float, ...]) -> list[Variable]:
    out: list[Variable] = []
    groups = (
        ("pose", ("m", "m", "m", "rad", "rad", "rad"), home,
         "platform pose {k} (x, y, z: platform origin in the world frame; roll, pitch, yaw: "
         "R = Rz(yaw) Ry(pitch) Rx(roll))"),
        ("pose_dot", ("m/s", "m/s", "m/s", "rad/s", "rad/s", "rad/s"), (0.0,) * 6,
         "time derivative of pose.{k}; ignored when estimate_derivatives is true"),
        ("pose_ddot", ("m/s2", "m/s2", "m/s2", "rad/s2", "rad/s2", "rad/s2"), (0.0,) * 6,
         "second time derivative of pose.{k}; ignored when estimate_derivatives is true"),
    )
    for prefix, units, starts, text in groups:
        for key, unit, start in zip(POSE_AXES, units, starts, strict=True):
            out.append(Variable(f"{prefix}.{key}", "Real", "input", "continuous", text.format(k=key),
                                unit, float(start), kind="input"))
    for prefix, unit, what in (("f_ext", "N", "external force"), ("m_ext", "N.m", "external moment")):
        for ax in XYZ:
            out.append(Variable(f"{prefix}.{ax}", "Real", "input", "continuous",
                                f"{what} on the platform at its origin, {ax} in the platform frame",
                                unit, 0.0, kind="input"))
    return out


def _parameters(flat: dict[str, float]) -> list[Variable]:
    out = [Variable(s.name, "Real", "parameter", "tunable" if s.tunable else "fixed", s.description, s.unit,
                    float(flat[s.name]), _POSITIVE if s.min_exclusive and s.min == 0.0 else s.min, s.max, kind="param")
           for s in sc.PARAM_SPECS]
    out.append(Variable("variant", "Integer", "parameter", "tunable",
                        "model variant: " + ", ".join(f"{v.code} {v.name}" for v in VARIANTS),
                        start=0, min=0, max=len(VARIANTS) - 1, kind="variant"))
    # fixed: switching the derivative source mid-run would make pose_dot and pose_ddot jump
    out.append(Variable("estimate_derivatives", "Boolean", "parameter", "fixed",
                        "if true, ignore the pose_dot/pose_ddot inputs and estimate them from the pose "
                        "at the last three communication points (backward differences, variable step)",
                        start=False, kind="estimate"))
    out.append(Variable("infeasible_pose_policy", "Integer", "parameter", "tunable",
                        "how an evaluation without valid outputs (infeasible pose, non-finite input or "
                        "result) is reported; the getters always return fmi2OK with the last valid outputs: "
                        + "; ".join(f"{i} {n}: {t}" for i, (n, t) in enumerate(POLICIES)),
                        start=DEFAULT_POLICY, min=0, max=len(POLICIES) - 1, kind="policy"))
    return out


def _outputs() -> list[Variable]:
    out: list[Variable] = []
    for o in OUTPUTS:
        if o.shape == "scalar":
            names = [(o.name, o.description)]
        elif o.shape == "leg":
            names = [(f"{o.name}[{i}]", o.description.format(i=i)) for i in range(1, sc.N_LEGS + 1)]
        else:
            names = [(f"{o.name}[{i}].{ax}", o.description.format(i=i, ax=ax))
                     for i in range(1, sc.N_LEGS + 1) for ax in XYZ]
        out += [Variable(n, "Real", "output", "continuous", d, o.unit, kind="output") for n, d in names]
    out.append(Variable("status", "Integer", "output", "discrete",
                        "status flags of the last evaluation (bitwise OR): 0 ok, "
                        + ", ".join(f"{f.bit} {f.text}" for f in STATUS_FLAGS),
                        kind="status"))
    return out


@functools.cache
def variables() -> tuple[Variable, ...]:
    """All variables in value-reference order: inputs, parameters, outputs.  Made once per process
    (frozen records: the table is read at the import of the recorder, the tuner and the builds, and
    each making parses the reference platform's TOML)."""
    ref = sc.builtin_params("reference")
    flat = sc.flatten_params(ref)
    return tuple(_inputs(tuple(float(x) for x in ref.home_pose)) + _parameters(flat) + _outputs())


#: Number of Real inputs (pose, pose_dot, pose_ddot, f_ext, m_ext).
N_INPUTS = 24
#: Number of Real outputs before the Integer ``status`` output (the last variable).
N_REAL_OUTPUTS = sum({"scalar": 1, "leg": sc.N_LEGS, "leg_xyz": 3 * sc.N_LEGS}[o.shape] for o in OUTPUTS)


def input_group(name: str) -> str:
    """``pose_dot.x`` -> ``pose_dot``; ``actuator_force[2]`` -> ``actuator_force``."""
    return re.split(r"[.\[]", name, maxsplit=1)[0]


def output_dependencies(spec: tuple[Variable, ...] | None = None) -> dict[int, tuple[int, ...]]:
    """Value reference of each output -> value references of the inputs it depends on."""
    spec = variables() if spec is None else spec
    inputs = [(vr, input_group(v.name)) for vr, v in enumerate(spec) if v.causality == "input"]
    return {vr: tuple(i for i, g in inputs if g in OUTPUT_DEPENDENCIES[input_group(v.name)])
            for vr, v in enumerate(spec) if v.causality == "output"}
