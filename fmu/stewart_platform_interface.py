"""The FMU's interface: every FMI variable of the StewartPlatform FMU, in value-reference order.

This table is the single source of truth: the slave script registers exactly these variables (the
value reference of a variable is its index here), the build's modelDescription post-processing
takes units, descriptions and ModelStructure from it, and ``python -m fmu.interface --markdown``
prints it for the README.

The module ships inside the FMU (``resources/``), next to the slave script, so it depends only on
the standard library and ``stewart_core``.  Its module name carries the project prefix because all
pythonfmu FMUs loaded into one process share a single ``sys.modules``.
"""

from __future__ import annotations

from dataclasses import dataclass

import stewart_core as sc

#: Model identifier, class name of the slave and base name of the FMU file.
MODEL_IDENTIFIER = "StewartPlatform"

_POSE_KEYS = ("x", "y", "z", "roll", "pitch", "yaw")
_XYZ = ("x", "y", "z")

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

#: Values of the ``variant`` parameter, in order (Enumeration item i has value i).
VARIANTS: tuple[tuple[str, str], ...] = (
    ("full", "the paper's model: every term, with the leg spin implied by the universal joint"),
    ("no_spin", "earlier literature: leg spin about its own axis neglected"),
    ("massless_legs", "legs without mass or inertia (friction kept)"),
)
VARIANT_TYPE = "StewartPlatform.Variant"


@dataclass(frozen=True)
class Variable:
    """One FMI scalar variable.

    type: ``Real``, ``Integer``, ``Boolean`` or ``Enumeration`` (declared type :data:`VARIANT_TYPE`).
    causality/variability: FMI 2.0 attribute values.  unit: FMI unit name (Real only).
    start: start value (inputs and parameters), None for outputs.  kind: which part of the slave
    owns the value (``input``, ``param``, ``variant``, ``estimate``, ``output``, ``status``).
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
        for key, unit, start in zip(_POSE_KEYS, units, starts, strict=True):
            out.append(Variable(f"{prefix}.{key}", "Real", "input", "continuous", text.format(k=key),
                                unit, float(start), kind="input"))
    for prefix, unit, what in (("f_ext", "N", "external force"), ("m_ext", "N.m", "external moment")):
        for ax in _XYZ:
            out.append(Variable(f"{prefix}.{ax}", "Real", "input", "continuous",
                                f"{what} on the platform at its origin, {ax} in the platform frame",
                                unit, 0.0, kind="input"))
    return out


def _parameters(flat: dict[str, float]) -> list[Variable]:
    out = [Variable(s.name, "Real", "parameter", "fixed", s.description, s.unit, float(flat[s.name]),
                    s.min, s.max, kind="param") for s in sc.PARAM_SPECS]
    out.append(Variable("variant", "Enumeration", "parameter", "fixed",
                        "model variant: " + ", ".join(f"{i} {n}" for i, (n, _) in enumerate(VARIANTS)),
                        start=0, min=0, max=len(VARIANTS) - 1, kind="variant"))
    out.append(Variable("estimate_derivatives", "Boolean", "parameter", "fixed",
                        "if true, ignore the pose_dot/pose_ddot inputs and estimate them from the pose "
                        "at the last three communication points (backward differences, variable step)",
                        start=False, kind="estimate"))
    return out


def _outputs() -> list[Variable]:
    out: list[Variable] = []
    per_leg = (
        ("actuator_force", "N", "actuator force of leg {i} along the leg (positive extends the leg)"),
        ("leg_length", "m", "length of leg {i} (universal-joint centre to spherical-joint centre)"),
        ("leg_rate", "m/s", "rate of change of the length of leg {i}"),
        ("leg_accel", "m/s2", "second time derivative of the length of leg {i}"),
    )
    for prefix, unit, text in per_leg:
        for i in range(1, sc.N_LEGS + 1):
            out.append(Variable(f"{prefix}[{i}]", "Real", "output", "continuous", text.format(i=i), unit,
                                kind="output"))
    per_leg_vec = (
        ("joint_force", "N", "force of the platform on leg {i} at its spherical joint, {ax} in the world frame"),
        ("ujoint_moment", "N.m", "reaction moment of the base on leg {i} through its universal joint, "
                                 "{ax} in the world frame"),
    )
    for prefix, unit, text in per_leg_vec:
        for i in range(1, sc.N_LEGS + 1):
            for ax in _XYZ:
                out.append(Variable(f"{prefix}[{i}].{ax}", "Real", "output", "continuous",
                                    text.format(i=i, ax=ax), unit, kind="output"))
    out.append(Variable("jacobian_cond", "Real", "output", "continuous",
                        "1-norm condition number of the scaled leg Jacobian (dimensionless)", "1",
                        kind="output"))
    out.append(Variable("status", "Integer", "output", "discrete",
                        "status flags of the last evaluation (bitwise OR): 0 ok, 1 stroke limit, "
                        "2 near-singular universal joint, 4 ill-conditioned Jacobian, 8 invalid input",
                        kind="status"))
    return out


def variables() -> tuple[Variable, ...]:
    """All variables in value-reference order: inputs, parameters, outputs."""
    ref = sc.builtin_params("reference")
    flat = sc.flatten_params(ref)
    return tuple(_inputs(tuple(float(x) for x in ref.home_pose)) + _parameters(flat) + _outputs())


#: Number of Real inputs (pose, pose_dot, pose_ddot, f_ext, m_ext).
N_INPUTS = 24
#: Number of Real outputs before the Integer ``status`` output (the last variable).
N_REAL_OUTPUTS = 4 * sc.N_LEGS + 2 * 3 * sc.N_LEGS + 1
