"""Parameter model of an arbitrary (non-symmetric) 6-UPS Stewart platform.

Conventions (see docs/model.md, "Conventions"):

* World frame {W}: fixed to the base, z up for the shipped platforms (gravity is a parameter).
* Platform frame {P}: fixed to the moving platform; its origin is the point whose position X the
  pose gives.
* Leg i: universal joint (U) at ``b_i`` (world) with fixed axis ``u_i`` (world, unit), prismatic
  actuator along the leg, spherical joint (S) at ``p_i`` (platform frame).
* Leg frame T_i = [n_i v_i c'_i] (paper, appendix): n_i along the leg from b_i to the platform,
  v_i = n_i x u_i / |n_i x u_i| the second U axis, c'_i = n_i x v_i.  The leg-part inertias are
  given about each part's own centre of mass in this frame.
* The lower part (cylinder, index d in the paper) has its centre of mass at ``com_distance_m``
  from b_i along n_i; the upper part (piston, index u) at ``com_distance_m`` from the S joint
  towards the base, i.e. at (l_i - com_distance_m) from b_i.
* Viscous friction: U joint torque -C_u w_i on the leg, S joint torque -C_s (w_i - w) on the leg
  (the opposite on the platform), prismatic force -C_p dl_i/dt on the piston.

All quantities are SI: m, kg, kg m^2, s, N, N m, rad.

The model (this module) is separate from the per-call data: :class:`PlatformParams` is immutable
and validated once; the algorithms in :mod:`stewart_core.kinematics` and
:mod:`stewart_core.dynamics` are plain functions of (params, motion).

The parameter structure is stated once, in :data:`FIELDS` (one row per field; the per-leg fields
one row each, expanded to the six legs): the dataclass attribute, the flat name (FMU parameters,
kernel layout, error messages), the TOML key, the unit, the description and the bound.  The flat
form (:data:`PARAM_SPECS`, :func:`flatten_params`, :func:`unflatten_params`), the TOML form
(:func:`params_from_dict`, :func:`params_to_dict`, :func:`save_params`) and the validation all walk
that table.  The rules no single row states (unit axes, distinct joints, stroke order, the home
pose inside the stroke, ...) are the rows of :data:`CROSS_RULES` beside it; with the rows' own
bounds they make :data:`CHECKS`, the one ordered list of checks that :func:`make_params` walks and
that ``python -m stewart_core.kernel.layout`` generates into the C kernel's ``sk_checks``.

Import graph: this module depends only on :mod:`stewart_core.vocabulary` and
:mod:`stewart_core.geometry` (the pose convention and the legs at one pose, eqs 1-4), which the
home-pose check needs to know what the home pose means; kinematics and dynamics build on this
module, never the other way round (no circle, no formula kept twice).
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import tomllib
from collections.abc import Iterator
from dataclasses import dataclass
from functools import cached_property
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from .geometry import legs_at_pose
from .vocabulary import (
    COINCIDENT_M,
    HOME_MIN_SIN,
    INERTIA_COMPONENTS,
    N_LEGS,
    PARAM_RULES,
    POSE_AXES,
    POSE_UNITS,
    TRIANGLE_RTOL,
    UNIT_TOL,
    XYZ,
)


class ParameterError(ValueError):
    """A parameter set is invalid.  ``field`` names the offending parameter, ``value`` its value."""

    def __init__(self, field_name: str, value: Any, reason: str):
        self.field = field_name
        self.value = value
        self.reason = reason
        super().__init__(f"invalid parameter {field_name} = {_fmt(value)}: {reason}")


def _fmt(value: Any) -> str:
    if isinstance(value, np.ndarray) and value.dtype.kind == "f":
        return repr(value.tolist())     # [a, b, c] of reprs, nested for a tensor: sk_params.c's very text
    text = repr(value)
    return text if len(text) <= 80 else text[:76] + " ..."      # a whole table would swamp the line


@dataclass(frozen=True, eq=False)
class LegPart:
    """One rigid part of a leg (lower cylinder or upper piston).

    mass_kg: mass [kg].
    com_distance_m: distance of the centre of mass along the leg from the part's own joint [m]
        (lower part: from the U joint b_i; upper part: from the S joint).
    inertia_kg_m2: 3x3 inertia about the part's own centre of mass, in the leg frame [n v c'].

    ``==`` compares the values (the inertia element by element); equal parts hash equal.
    """

    mass_kg: float
    com_distance_m: float
    inertia_kg_m2: np.ndarray

    def _key(self) -> tuple:
        return (float(self.mass_kg), float(self.com_distance_m),
                tuple(np.asarray(self.inertia_kg_m2, dtype=float).ravel().tolist()))

    def __eq__(self, other: object) -> bool:
        return self._key() == other._key() if isinstance(other, LegPart) else NotImplemented

    def __hash__(self) -> int:
        return hash(self._key())


@dataclass(frozen=True, eq=False)
class PlatformParams:
    """Immutable, validated parameters of one 6-UPS platform (SI units throughout).

    Build with :func:`make_params` (validates), :func:`load_params` or :func:`builtin_params`.
    ``==`` compares every value (name, description and all 174 flat parameters); equal
    parameter sets hash equal, so the algorithms' caches (keyed by params) share their entries.
    """

    name: str
    base_joints_m: np.ndarray          # (6, 3) U-joint centres b_i in {W}
    base_axes: np.ndarray              # (6, 3) unit fixed U-joint axes u_i in {W}
    platform_joints_m: np.ndarray      # (6, 3) S-joint centres p_i in {P}
    lower: tuple[LegPart, ...]         # 6 lower parts (cylinders)
    upper: tuple[LegPart, ...]         # 6 upper parts (pistons)
    platform_mass_kg: float            # platform with payload
    platform_com_m: np.ndarray         # (3,) centre of mass r_o in {P}
    platform_inertia_kg_m2: np.ndarray  # (3, 3) about the centre of mass, {P} axes
    friction_universal_N_m_s: float    # C_u  [N m s / rad]
    friction_spherical_N_m_s: float    # C_s  [N m s / rad]
    friction_prismatic_N_s_m: float    # C_p  [N s / m]
    gravity_m_s2: np.ndarray           # (3,) in {W}
    stroke_min_m: float                # minimum leg length l_i (U centre to S centre)
    stroke_max_m: float                # maximum leg length
    home_pose: np.ndarray              # (6,) x, y, z [m], roll, pitch, yaw [rad]
    description: str = ""

    @cached_property
    def characteristic_length_m(self) -> float:
        """Mean distance of the S joints from the platform origin; scales the Jacobian's rotational
        columns so that its condition number is dimensionless."""
        return float(np.mean(np.linalg.norm(self.platform_joints_m, axis=1)))

    @cached_property
    def _flat(self) -> dict[str, float]:
        """The flat form, made once per parameter set: a run hands it to the FMU, the logs, the
        tuning schedule and the hash (:func:`flatten_params` gives out copies)."""
        return _flatten(self)

    @cached_property
    def _value_key(self) -> tuple:
        return (self.name, self.description, tuple(self._flat.values()))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, PlatformParams):
            return NotImplemented
        return self is other or self._value_key == other._value_key

    @cached_property
    def _value_hash(self) -> int:
        # cached: the caches hash params on every call (hashing 176 values each time costs ~4 us)
        return hash(self._value_key)

    def __hash__(self) -> int:
        return self._value_hash

    def replace(self, **changes: Any) -> PlatformParams:
        """A validated copy with some fields changed."""
        values = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.init}
        values.update(changes)
        return make_params(**values)


# --------------------------------------------------------------------------------------------
# the parameter table: the one place that states the structure

#: Shape of a field's value -> its components (name suffix, index into the value).
_COMPONENTS: dict[str, tuple[tuple[str, tuple[int, ...]], ...]] = {
    "scalar": (("", ()),),
    "xyz": tuple((f".{ax}", (j,)) for j, ax in enumerate(XYZ)),
    "inertia": tuple((f".{key}", (a, b)) for key, a, b in INERTIA_COMPONENTS),
    "pose": tuple((f".{ax}", (j,)) for j, ax in enumerate(POSE_AXES)),
}
_SHAPES = {"scalar": (), "xyz": (3,), "inertia": (3, 3), "pose": (6,)}
#: How a component appears in the descriptions ({c}).
_POSE_LABELS = {"roll": "roll (about x)", "pitch": "pitch (about y)", "yaw": "yaw (about z)"}


@dataclass(frozen=True)
class Field:
    """One field of the parameter structure (a per-leg field stands for its six copies).

    attr: :class:`PlatformParams` attribute; for per-leg fields ``base_joints_m`` (row i of a (6, 3)
        array) or ``lower.mass_kg`` (an attribute of the i-th :class:`LegPart`).
    flat: flat name (per-leg without the ``leg[i].`` prefix); the FMU parameter names, the kernel
        layout and the error messages use it.
    toml: dotted key in the TOML document (per-leg: inside each ``[[legs]]`` table).
    shape: ``scalar``, ``xyz`` (3-vector), ``inertia`` (symmetric 3x3, six components) or ``pose``.
    unit: FMI unit name (``pose``: :data:`stewart_core.vocabulary.POSE_UNITS`).
    description: ``{i}`` is the leg number, ``{c}`` the component.
    min/max: bounds of each component (None: unbounded); ``min_exclusive``: the bound is ``> min``.
    reason: error text when a component violates ``min`` (empty: the bound is only the FMU's, a
        rule of :data:`CROSS_RULES` checks it).
    tunable: the value may change during a run (the FMU parameter is ``variability="tunable"``): a
        change means the same as a new run with the new value (payload, friction, gravity, stroke
        limits, the legs' mass properties).  Not tunable: the geometry (joint positions and axes: a
        platform does not change its joints mid-run) and the home pose (where the run starts).
    """

    attr: str
    flat: str
    toml: str
    shape: str
    unit: str
    description: str
    min: float | None = None
    max: float | None = None
    min_exclusive: bool = False
    reason: str = ""
    per_leg: bool = False
    tunable: bool = False


def _leg_fields() -> tuple[Field, ...]:
    rows = [
        Field("base_joints_m", "base_joint", "base_joint_m", "xyz", "m",
              "leg {i}: universal-joint centre b_{i}, {c} in the world frame", per_leg=True),
        Field("base_axes", "base_axis", "base_axis", "xyz", "1",
              "leg {i}: fixed universal-joint axis u_{i} (unit), {c} in the world frame", -1.0, 1.0, per_leg=True),
        Field("platform_joints_m", "platform_joint", "platform_joint_m", "xyz", "m",
              "leg {i}: spherical-joint centre p_{i}, {c} in the platform frame", per_leg=True),
    ]
    for part, label, origin in (("lower", "lower part (cylinder)", "the universal joint"),
                                ("upper", "upper part (piston)", "the spherical joint")):
        rows += [
            Field(f"{part}.mass_kg", f"{part}.mass", f"{part}.mass_kg", "scalar", "kg",
                  f"leg {{i}}: mass of the {label}", 0.0, min_exclusive=True, reason="mass must be positive",
                  per_leg=True, tunable=True),
            Field(f"{part}.com_distance_m", f"{part}.com_distance", f"{part}.com_distance_m", "scalar", "m",
                  f"leg {{i}}: centre of mass of the {label}, distance along the leg from {origin}", 0.0,
                  reason="must be >= 0 (measured along the leg)", per_leg=True, tunable=True),
            Field(f"{part}.inertia_kg_m2", f"{part}.inertia", f"{part}.inertia_kg_m2", "inertia", "kg.m2",
                  f"leg {{i}}: inertia {{c}} of the {label} about its centre of mass, leg frame [n v c']",
                  per_leg=True, tunable=True),
        ]
    return tuple(rows)


_VISCOUS = "viscous coefficient must be >= 0"

#: Every field, in the flat order (:data:`PARAM_SPECS`, the kernel's ``double[174]``): the six
#: legs' fields leg by leg, then the platform-wide fields.
FIELDS: tuple[Field, ...] = _leg_fields() + (
    Field("platform_mass_kg", "platform.mass", "platform.mass_kg", "scalar", "kg",
          "mass of the platform with its payload", 0.0, min_exclusive=True, reason="mass must be positive",
          tunable=True),
    Field("platform_com_m", "platform.com", "platform.com_m", "xyz", "m",
          "platform centre of mass r_o, {c} in the platform frame", tunable=True),
    Field("platform_inertia_kg_m2", "platform.inertia", "platform.inertia_kg_m2", "inertia", "kg.m2",
          "platform inertia {c} about its centre of mass, platform frame", tunable=True),
    Field("friction_universal_N_m_s", "friction.universal", "friction.universal_N_m_s_per_rad", "scalar",
          "N.m.s/rad", "viscous coefficient C_u of the universal joints (torque -C_u w_i on the leg)", 0.0,
          reason=_VISCOUS, tunable=True),
    Field("friction_spherical_N_m_s", "friction.spherical", "friction.spherical_N_m_s_per_rad", "scalar",
          "N.m.s/rad", "viscous coefficient C_s of the spherical joints (torque -C_s (w_i - w) on the leg)", 0.0,
          reason=_VISCOUS, tunable=True),
    Field("friction_prismatic_N_s_m", "friction.prismatic", "friction.prismatic_N_s_per_m", "scalar", "N.s/m",
          "viscous coefficient C_p of the prismatic joints (force -C_p dl_i/dt on the piston)", 0.0,
          reason=_VISCOUS, tunable=True),
    Field("gravity_m_s2", "gravity", "gravity_m_s2", "xyz", "m/s2",
          "gravitational acceleration, {c} in the world frame", tunable=True),
    Field("stroke_min_m", "stroke.min_length", "stroke.min_length_m", "scalar", "m",
          "minimum leg length (U centre to S centre)", 0.0, min_exclusive=True, reason="must be positive",
          tunable=True),
    # (> 0 follows from > stroke.min_length, checked below with its own message: no reason here)
    Field("stroke_max_m", "stroke.max_length", "stroke.max_length_m", "scalar", "m",
          "maximum leg length (U centre to S centre)", 0.0, min_exclusive=True, tunable=True),
    Field("home_pose", "home", "home_pose", "pose", "",
          "home pose, {c}; must lie within the stroke"),
)

_LEG_FIELDS = tuple(f for f in FIELDS if f.per_leg)
_GLOBAL_FIELDS = tuple(f for f in FIELDS if not f.per_leg)
#: The LegPart attributes, for building parts from per-leg values.
_PART_ATTRS = tuple(f.name for f in dataclasses.fields(LegPart))


@dataclass(frozen=True)
class ParamSpec:
    """One scalar parameter in flat form.

    name: flat name (FMU parameter, kernel layout, error messages), e.g. ``leg[2].lower.inertia.xy``.
    unit, description: as in the FMU.  min/max: bounds (None = unbounded); ``min_exclusive``: the
    bound is ``> min`` (masses, stroke lengths).  toml: path of the value in the loaded TOML document
    (keys and 0-based indices), e.g. ``("legs", 1, "lower", "inertia_kg_m2", 0, 1)``.  tunable: may
    change during a run (:attr:`Field.tunable`).
    """

    name: str
    unit: str
    description: str
    min: float | None = None
    max: float | None = None
    min_exclusive: bool = False
    toml: tuple[str | int, ...] = ()
    tunable: bool = False


def _expand(f: Field, leg: int | None) -> Iterator[tuple[str, tuple[int, ...], ParamSpec]]:
    """(flat name, index into the field's value, spec) of each component of one field (leg 0-based)."""
    prefix = "" if leg is None else f"leg[{leg + 1}]."
    toml_base: tuple[str | int, ...] = (() if leg is None else ("legs", leg)) + tuple(f.toml.split("."))
    for suffix, index in _COMPONENTS[f.shape]:
        key = suffix[1:]
        if f.shape == "pose":
            unit, label = POSE_UNITS[index[0]], _POSE_LABELS.get(key, key)
        else:
            unit, label = f.unit, key
        name = f"{prefix}{f.flat}{suffix}"
        desc = f.description.format(i="" if leg is None else leg + 1, c=label)
        yield name, index, ParamSpec(name, unit, desc, f.min, f.max, f.min_exclusive, toml_base + index, f.tunable)


def _walk() -> Iterator[tuple[Field, int | None]]:
    """Every (field, leg) in flat order (leg 0-based, None for platform-wide fields)."""
    for leg in range(N_LEGS):
        for f in _LEG_FIELDS:
            yield f, leg
    for f in _GLOBAL_FIELDS:
        yield f, None


#: Every scalar parameter in flat form, in a fixed order (the kernel's and the FMU's).
PARAM_SPECS: tuple[ParamSpec, ...] = tuple(spec for f, leg in _walk() for _, _, spec in _expand(f, leg))


@dataclass(frozen=True)
class Rule:
    """One check across rows: a rule no single row of :data:`FIELDS` states.

    kind: what is computed (:data:`RULE_KINDS`).  field: the parameter it checks and the message
    names (flat name; per-leg without ``leg[i].``).  message: key of
    :data:`stewart_core.vocabulary.PARAM_RULES`.  against: the parameters it is checked against (flat
    names; per-leg ones without ``leg[i].``, meaning the same leg; ``distinct``: none, the field of
    every other leg).
    """

    kind: str
    field: str
    message: str
    against: tuple[str, ...] = ()


#: Each kind of check: what fails it, and the printf conversions of its message's arguments (the
#: generator checks every message against them, as C's varargs cannot).
RULE_KINDS: dict[str, tuple[str, tuple[str, ...]]] = {
    "bound": ("a row's own lower bound (min, min_exclusive, reason of its Field)", ()),
    "inertia_definite": ("a tensor's smallest principal moment <= 0 (args: the moments)", ("s",)),
    "inertia_triangle": ("principal moments I1 + I2 < I3 beyond TRIANGLE_RTOL * trace (args: the moments)",
                         ("s",)),
    "unit_norm": ("| |field| - 1 | > UNIT_TOL (args: the norm)", ("g",)),
    "distinct": ("field of leg i closer than COINCIDENT_M to the same field of a leg j < i (args: its name)",
                 ("s",)),
    "greater": ("field <= against[0] (args: against[0]'s value)", ("s",)),
    "at_most": ("field > against[0] (args: against[0]'s value)", ("s",)),
    "home_in_stroke": ("the leg at the home pose (field; against: its base and platform joints) shorter than "
                       "against[2] or longer than against[3] (args: leg number, length, both limits)",
                       ("d", "g", "s", "s")),
    "home_off_singularity": ("|n x u| < HOME_MIN_SIN for the leg's direction n at the home pose (against: "
                             "home, the leg's base and platform joints) and its axis u (field)", ()),
}

#: The rows' own checks (bounds, tensors) in FIELDS order: the place in :data:`CROSS_RULES` where
#: they are made.
ROWS = "rows"

#: Every check across rows, in the order they are made (which decides the message when several
#: fail).  Each entry is a group, checked leg by leg (every rule of the group for leg 1, then leg 2,
#: ...), or :data:`ROWS`.  Expanded into :data:`CHECKS`; the C kernel walks the same list, generated
#: into sk_param_layout.h as ``sk_checks`` by ``python -m stewart_core.kernel.layout``.
CROSS_RULES: tuple[tuple[Rule, ...] | str, ...] = (
    (Rule("unit_norm", "base_axis", "UNIT_AXIS"),),
    (Rule("distinct", "base_joint", "COINCIDENT"),),
    (Rule("distinct", "platform_joint", "COINCIDENT"),),
    ROWS,
    (Rule("greater", "stroke.max_length", "STROKE_ORDER", ("stroke.min_length",)),),
    (Rule("at_most", "lower.com_distance", "COM_IN_STROKE", ("stroke.max_length",)),
     Rule("at_most", "upper.com_distance", "COM_IN_STROKE", ("stroke.max_length",))),
    (Rule("home_in_stroke", "home", "HOME_IN_STROKE",
          ("base_joint", "platform_joint", "stroke.min_length", "stroke.max_length")),
     Rule("home_off_singularity", "base_axis", "HOME_OFF_SINGULARITY", ("home", "base_joint", "platform_joint"))),
)


@dataclass(frozen=True)
class Check:
    """One check of one value, as :func:`make_params` and sk_params.c make it: a :class:`Rule` for
    one leg (or one pair of legs), or a row's bound or tensor.  field: the flat name the message
    names (a vector or tensor without its component); index: the flat index of its first component;
    against, against_index: the same for the values it is checked against; leg: 0-based, -1 if
    platform-wide; message: the key of PARAM_RULES (``bound``: none, the row's ``reason``)."""

    kind: str
    field: str
    index: int
    message: str = ""
    against: tuple[str, ...] = ()
    against_index: tuple[int, ...] = ()
    leg: int = -1
    min: float = 0.0
    min_exclusive: bool = False
    reason: str = ""


def _checks() -> tuple[Check, ...]:
    """:data:`CROSS_RULES` expanded to the legs, with the rows' own checks at :data:`ROWS` (the leg
    parts: all lower parts, then all upper parts; then the platform-wide fields)."""
    index = {s.name: k for k, s in enumerate(PARAM_SPECS)}
    per_leg = {f.flat for f in _LEG_FIELDS}
    firsts: dict[str, int] = {}         # "a.b" -> the index of the first spec named "a.b.<...>"
    for k, s in enumerate(PARAM_SPECS):
        parts = s.name.split(".")
        for j in range(1, len(parts)):
            firsts.setdefault(".".join(parts[:j]), k)

    def first(name: str) -> int:        # a vector's or tensor's first component, or the scalar
        return index[name] if name in index else firsts[name]

    def named(flat: str, leg: int) -> str:
        return f"leg[{leg + 1}].{flat}" if flat in per_leg else flat

    checks: list[Check] = []
    for group in CROSS_RULES:
        if group == ROWS:
            order = [(f, leg) for which in ("lower", "upper") for leg in range(N_LEGS)
                     for f in _LEG_FIELDS if f.attr.startswith(which + ".")] + [(f, None) for f in _GLOBAL_FIELDS]
            for f, leg in order:
                name = ("" if leg is None else f"leg[{leg + 1}].") + f.flat
                if f.shape == "scalar" and f.reason:
                    checks.append(Check("bound", name, index[name], min=float(f.min), min_exclusive=f.min_exclusive,
                                        reason=f.reason))
                elif f.shape == "inertia":
                    checks += [Check(kind, name, first(name), message) for kind, message in
                               (("inertia_definite", "INERTIA_DEFINITE"), ("inertia_triangle", "INERTIA_TRIANGLE"))]
            continue
        for leg in range(N_LEGS) if any(r.field in per_leg for r in group) else (-1,):
            for r in group:
                name = named(r.field, leg)
                if r.kind == "distinct":       # against each earlier leg's same field
                    operands = [(named(r.field, j),) for j in range(leg)]
                else:
                    operands = [tuple(named(a, leg) for a in r.against)]
                for against in operands:
                    checks.append(Check(r.kind, name, first(name), r.message, against,
                                        tuple(first(a) for a in against), leg))
    return tuple(checks)


#: Every check of a parameter set that its flat form can fail, in order: what :func:`make_params`
#: makes after the shapes (the C kernel gets no shapes: it checks finiteness, then these).
CHECKS: tuple[Check, ...] = _checks()
#: (field, leg) of each flat name without its component, for the checks' values.
_BY_FLAT: dict[str, tuple[Field, int | None]] = {("" if leg is None else f"leg[{leg + 1}].") + f.flat: (f, leg)
                                                 for f, leg in _walk()}


def _get(params: PlatformParams, f: Field, leg: int | None) -> Any:
    """The value of one field (of one leg) in ``params``."""
    if leg is None:
        return getattr(params, f.attr)
    head, _, part_attr = f.attr.partition(".")
    value = getattr(params, head)[leg]
    return getattr(value, part_attr) if part_attr else value


def _structured(values: dict[tuple[str, int | None], Any]) -> dict[str, Any]:
    """make_params keyword arguments from {(field attr, leg): value}."""
    out: dict[str, Any] = {}
    for f in _GLOBAL_FIELDS:
        out[f.attr] = values[(f.attr, None)]
    heads = dict.fromkeys(f.attr.partition(".")[0] for f in _LEG_FIELDS)
    for head in heads:
        rows = []
        for leg in range(N_LEGS):
            if head in ("lower", "upper"):
                rows.append(LegPart(*(values[(f"{head}.{a}", leg)] for a in _PART_ATTRS)))
            else:
                rows.append(values[(head, leg)])
        out[head] = rows
    return out


# --------------------------------------------------------------------------------------------
# construction and validation


def _not_a_number(value: Any) -> str:
    """What makes ``value`` (a number or nested sequence of numbers) not numeric: a boolean or a
    text anywhere in it, which ``float`` and numpy would take as 1.0 or parse; empty if none."""
    if isinstance(value, bool | np.bool_):
        return "a boolean"
    if isinstance(value, str | bytes):
        return "a text"
    if isinstance(value, list | tuple):
        return next((what for v in value if (what := _not_a_number(v))), "")
    return ""


def _vec(name: str, value: Any, shape: tuple[int, ...]) -> np.ndarray:
    if what := _not_a_number(value):
        raise ParameterError(name, value, f"must hold numbers, not {what}")
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ParameterError(name, value, f"not numeric ({exc})") from None
    if arr.shape != shape:
        raise ParameterError(name, value, f"expected shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ParameterError(name, arr, PARAM_RULES["FINITE"])
    arr.setflags(write=False)
    return arr


def _scalar(name: str, value: Any) -> float:
    if what := _not_a_number(value):
        raise ParameterError(name, value, f"must be a number, not {what}")
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ParameterError(name, value, "not a number") from None
    if not math.isfinite(x):
        raise ParameterError(name, value, PARAM_RULES["FINITE"])
    return x


def _shaped(f: Field, name: str, value: Any) -> Any:
    """One field's value in its shape: numbers, finite, a tensor symmetric (what the flat form cannot
    say: it holds one number per component); its rules are :data:`CHECKS`."""
    if f.shape == "scalar":
        return _scalar(name, value)
    arr = _vec(name, value, _SHAPES[f.shape])
    if f.shape == "inertia" and not np.allclose(arr, arr.T, rtol=1e-9, atol=1e-12):
        raise ParameterError(name, arr, "inertia tensor is not symmetric")
    return arr


def make_params(*, name: str, description: str = "", **fields: Any) -> PlatformParams:
    """Validate and build a :class:`PlatformParams` from its fields (the dataclass attributes:
    ``base_joints_m``, ``lower``, ``platform_mass_kg``, ... as in :data:`FIELDS`).  Raises
    :class:`ParameterError` naming the field (in the flat names of :func:`flatten_params`) and its
    value: first a value that is not a number of its shape, then the first of :data:`CHECKS` that
    fails."""
    expected = {f.attr.partition(".")[0] for f in FIELDS}
    unknown = sorted(set(fields) - expected)
    if unknown:
        raise TypeError(f"make_params() got unexpected keyword argument(s) {unknown}")
    missing = sorted(expected - set(fields))
    if missing:
        raise TypeError(f"make_params() missing keyword argument(s) {missing}")
    values: dict[str, Any] = {}
    # per-leg vectors: one (6, 3) array each, named by the field's plural (e.g. "base_joints")
    for f in _LEG_FIELDS:
        if f.shape == "xyz":
            rows = fields[f.attr]
            for i, row in enumerate(rows if isinstance(rows, list | tuple) else ()):
                if what := _not_a_number(row):
                    raise ParameterError(f"leg[{i + 1}].{f.flat}", row, f"must hold numbers, not {what}")
            values[f.attr] = _vec(f.attr.removesuffix("_m"), fields[f.attr], (N_LEGS, 3))
    lower, upper = fields["lower"], fields["upper"]
    if len(lower) != N_LEGS or len(upper) != N_LEGS:
        raise ParameterError("legs", (len(lower), len(upper)), "need exactly 6 lower and 6 upper parts")
    for which, parts in (("lower", lower), ("upper", upper)):
        values[which] = tuple(LegPart(*(_shaped(f, f"leg[{i + 1}].{f.flat}", getattr(part, f.attr.partition(".")[2]))
                                        for f in _LEG_FIELDS if f.attr.startswith(which + ".")))
                              for i, part in enumerate(parts))
    for f in _GLOBAL_FIELDS:
        values[f.attr] = _shaped(f, f.flat, fields[f.attr])
    params = PlatformParams(name=str(name), description=str(description), **values)
    _Checking(params).run(CHECKS)
    return params


class _Checking:
    """The checks of :data:`CHECKS` on one parameter set (sk_params.c computes the same): each kind
    of :data:`RULE_KINDS` one method, a failed check a :class:`ParameterError` naming the value."""

    def __init__(self, params: PlatformParams):
        self.params = params
        self._eig: dict[str, np.ndarray] = {}

    def run(self, checks: tuple[Check, ...]) -> None:
        for check in checks:
            getattr(self, check.kind)(check)

    def value(self, flat: str) -> Any:
        """The value of a flat name without its component (``leg[2].base_axis``, ``home``)."""
        f, leg = _BY_FLAT[flat]
        return _get(self.params, f, leg)

    def fail(self, check: Check, value: Any, *args: Any) -> None:
        raise ParameterError(check.field, value, PARAM_RULES[check.message] % args)

    def bound(self, check: Check) -> None:
        x = self.value(check.field)
        if x <= check.min if check.min_exclusive else x < check.min:
            raise ParameterError(check.field, x, check.reason)

    def moments(self, check: Check) -> np.ndarray:
        if check.field not in self._eig:
            self._eig[check.field] = np.linalg.eigvalsh(self.value(check.field))
        return self._eig[check.field]

    def inertia_definite(self, check: Check) -> None:
        eig = self.moments(check)
        if eig[0] <= 0.0:
            self.fail(check, self.value(check.field), eig.tolist())

    def inertia_triangle(self, check: Check) -> None:
        eig = self.moments(check)
        if eig[0] + eig[1] < eig[2] - TRIANGLE_RTOL * float(np.sum(eig)):
            self.fail(check, self.value(check.field), eig.tolist())

    def unit_norm(self, check: Check) -> None:
        u = self.value(check.field)
        norm = float(np.linalg.norm(u))
        if abs(norm - 1.0) > UNIT_TOL:
            self.fail(check, u, norm)

    def distinct(self, check: Check) -> None:
        a = self.value(check.field)
        if np.linalg.norm(a - self.value(check.against[0])) < COINCIDENT_M:
            self.fail(check, a, check.against[0])

    def greater(self, check: Check) -> None:
        x, limit = self.value(check.field), self.value(check.against[0])
        if x <= limit:
            self.fail(check, x, limit)

    def at_most(self, check: Check) -> None:
        x, limit = self.value(check.field), self.value(check.against[0])
        if x > limit:
            self.fail(check, x, limit)

    @cached_property
    def home_legs(self) -> tuple[np.ndarray, np.ndarray]:
        """Lengths and unit vectors of the legs at the home pose (eqs 1-4), all six at once."""
        p = self.params
        return legs_at_pose(p.base_joints_m, p.platform_joints_m, p.home_pose)

    def home_in_stroke(self, check: Check) -> None:
        length = self.home_legs[0][check.leg]
        lmin, lmax = (self.value(a) for a in check.against[2:4])
        if not (lmin <= length <= lmax):
            self.fail(check, self.value(check.field), check.leg + 1, length, lmin, lmax)

    def home_off_singularity(self, check: Check) -> None:
        u = self.value(check.field)
        if float(np.linalg.norm(np.cross(self.home_legs[1][check.leg], u))) < HOME_MIN_SIN:
            self.fail(check, u)


# --------------------------------------------------------------------------------------------
# flat form (the FMU parameters, the kernel's double[174])


def flatten_params(params: PlatformParams) -> dict[str, float]:
    """Flat ``{structured name: value}`` of every scalar parameter, in :data:`PARAM_SPECS` order.

    >>> flat = flatten_params(builtin_params("reference"))
    >>> flat["platform.mass"] > 0
    True
    """
    return dict(params._flat)       # a copy: the caller may change it


def _flatten(params: PlatformParams) -> dict[str, float]:
    out: dict[str, float] = {}
    for f, leg in _walk():
        value = _get(params, f, leg)
        for name, index, _ in _expand(f, leg):
            out[name] = float(value[index] if index else value)
    return out


def unflatten_params(flat: dict[str, float], name: str = "custom", description: str = "") -> PlatformParams:
    """Inverse of :func:`flatten_params`; validates.  Missing names raise :class:`ParameterError`."""
    missing = [s.name for s in PARAM_SPECS if s.name not in flat]
    if missing:
        raise ParameterError(missing[0], None, f"missing ({len(missing)} parameters missing)")
    for s in PARAM_SPECS:
        _scalar(s.name, flat[s.name])
    values: dict[tuple[str, int | None], Any] = {}
    for f, leg in _walk():
        if f.shape == "scalar":
            values[(f.attr, leg)] = flat[next(_expand(f, leg))[0]]
            continue
        arr = np.zeros(_SHAPES[f.shape])
        for cname, index, _ in _expand(f, leg):
            arr[index] = arr[index[::-1]] = flat[cname]     # inertia: fill both triangles
        values[(f.attr, leg)] = arr
    params = make_params(name=name, description=description, **_structured(values))
    # its flat form is the one given (the structure holds these very doubles): not made again
    params.__dict__["_flat"] = {s.name: float(flat[s.name]) for s in PARAM_SPECS}
    return params


# --------------------------------------------------------------------------------------------
# TOML form


def _require(table: dict, key: str, where: str) -> Any:
    if not isinstance(table, dict):      # e.g. ``legs = [1, 2, ...]`` instead of [[legs]] tables
        raise ParameterError(where or "document", table, f"must be a table holding {key!r}")
    if key not in table:
        raise ParameterError(f"{where}.{key}" if where else key, None, "missing")
    return table[key]


def _lookup(table: dict, dotted: str, where: str) -> Any:
    """``table["lower"]["mass_kg"]`` for ``lower.mass_kg``; a missing key is named (``where.lower``)."""
    for key in dotted.split("."):
        table = _require(table, key, where)
        where = f"{where}.{key}" if where else key
    return table


def _key_tree(fields: Iterator[Field] | tuple[Field, ...], *extra: str) -> dict[str, Any]:
    """The keys a TOML table may hold, as nested dicts (a leaf is ``None``): the dotted ``toml``
    keys of ``fields`` plus ``extra``."""
    tree: dict[str, Any] = dict.fromkeys(extra)
    for f in fields:
        *path, leaf = f.toml.split(".")
        table = tree
        for key in path:
            table = table.setdefault(key, {})
        table[leaf] = None
    return tree


#: Every key a platform file may hold (``legs`` holds six tables of :data:`_LEG_KEYS`).
_DOC_KEYS = _key_tree(_GLOBAL_FIELDS, "name", "description", "legs")
_LEG_KEYS = _key_tree(_LEG_FIELDS)


def _check_keys(table: dict, allowed: dict[str, Any], where: str) -> None:
    """Refuse a key the table may not hold (a misspelt key would leave its field at a value the
    user did not write), naming it; recurse into the sub-tables the table may hold."""
    for key, value in table.items():
        name = f"{where}.{key}" if where else key
        if key not in allowed:
            raise ParameterError(name, value, f"unknown key ({where or 'the top level'} of a platform file "
                                              f"may hold only {', '.join(allowed)})")
        if isinstance(allowed[key], dict) and isinstance(value, dict):
            _check_keys(value, allowed[key], name)


def params_from_dict(doc: dict, default_name: str = "custom") -> PlatformParams:
    """Build from the TOML document structure (see ``platforms/reference.toml``).  Every key must
    be one :data:`FIELDS` names (or ``name``, ``description``, ``legs``), every value a number."""
    legs = _require(doc, "legs", "")
    if not isinstance(legs, list) or len(legs) != N_LEGS:
        raise ParameterError("legs", legs if not isinstance(legs, list) else len(legs),
                             "need exactly 6 [[legs]] tables")
    values = {(f.attr, leg): _lookup(doc, f.toml, "") if leg is None else _lookup(legs[leg], f.toml, f"leg[{leg + 1}]")
              for f, leg in _walk()}
    _check_keys(doc, _DOC_KEYS, "")
    for leg, table in enumerate(legs):
        _check_keys(table, _LEG_KEYS, f"leg[{leg + 1}]")
    texts = {"name": doc.get("name", default_name), "description": doc.get("description", "")}
    for key, text in texts.items():
        if not isinstance(text, str):
            raise ParameterError(key, text, "must be a text (a TOML string)")
    return make_params(**texts, **_structured(values))


def params_to_dict(params: PlatformParams) -> dict:
    """The TOML document structure of ``params`` (inverse of :func:`params_from_dict`)."""
    doc: dict[str, Any] = {"name": params.name, "description": params.description}
    legs: list[dict[str, Any]] = [{} for _ in range(N_LEGS)]
    for f, leg in _walk():
        value = _get(params, f, leg)
        table = doc if leg is None else legs[leg]
        *path, key = f.toml.split(".")
        for k in path:
            table = table.setdefault(k, {})
        table[key] = value.tolist() if isinstance(value, np.ndarray) else float(value)
    doc["legs"] = legs
    return doc


def _toml_value(value: Any, indent: str) -> str:
    """Floats as repr (round-trip exact), a vector on one line, a matrix one row per line."""
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)     # a JSON string is a TOML basic string
    if isinstance(value, list) and value and isinstance(value[0], list):
        rows = "".join(f"{indent}    {_toml_value(row, indent)},\n" for row in value)
        return f"[\n{rows}{indent}]"
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(x, indent) for x in value) + "]"
    return repr(float(value))


def _toml_table(table: dict, header: str | None, lines: list[str]) -> None:
    if header is not None:
        lines += ["", header]
    subtables = []
    for key, value in table.items():
        if isinstance(value, dict):
            subtables.append((key, value))
        elif isinstance(value, list) and value and isinstance(value[0], dict):
            subtables.append((key, value))
        else:
            lines.append(f"{key} = {_toml_value(value, '')}")
    for key, value in subtables:
        name = key if header is None else f"{header.split('#')[0].strip().strip('[]')}.{key}"
        if isinstance(value, dict):
            _toml_table(value, f"[{name}]", lines)
        else:
            for k, item in enumerate(value):     # e.g. "[[legs]]  # leg 3": which leg a table is
                _toml_table(item, f"[[{name}]]  # {name.rstrip('s')} {k + 1}", lines)


def params_to_toml(params: PlatformParams, comment: str = "") -> str:
    """The TOML text :func:`save_params` writes: ``comment`` as ``#`` lines at the top, then one line
    per scalar and per 3-vector, one line per inertia row, one ``[[legs]]`` table per leg."""
    lines = [f"# {line}".rstrip() for line in comment.splitlines()]
    lines += [""] if lines else []
    _toml_table(params_to_dict(params), None, lines)
    return "\n".join(lines) + "\n"


def toml_comment(path: str | Path) -> str:
    """The leading ``#`` comment block of a TOML file, without the ``# `` marks (for :func:`save_params`)."""
    out = []
    for line in Path(path).read_text().splitlines():
        if not line.startswith("#"):
            break
        out.append(line[2:] if line.startswith("# ") else line[1:])
    return "\n".join(out)


def load_params(path: str | Path) -> PlatformParams:
    """Load and validate a platform from a TOML file.  Errors name the file and the field."""
    path = Path(path)
    try:
        with path.open("rb") as fh:
            doc = tomllib.load(fh)
    except FileNotFoundError:
        raise ParameterError("file", str(path), "no such parameter file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError("file", str(path), f"not valid TOML: {exc}") from None
    except UnicodeDecodeError as exc:    # tomllib decodes UTF-8 itself and lets this through
        raise ParameterError("file", str(path), f"not a UTF-8 text file (byte {exc.start})") from None
    except OSError as exc:               # a directory, no permission, an I/O error
        raise ParameterError("file", str(path), f"cannot read it: {exc.strerror or exc}") from None
    try:
        return params_from_dict(doc, default_name=path.stem)
    except ParameterError as exc:
        raise ParameterError(exc.field, exc.value, f"{exc.reason} (in {path})") from None


def save_params(params: PlatformParams, path: str | Path, comment: str = "") -> None:
    """Write ``params`` as TOML laid out for people (see :func:`params_to_toml`), with ``comment``
    at the top; round-trips exactly through :func:`load_params`."""
    Path(path).write_text(params_to_toml(params, comment))


BUILTIN_PLATFORMS = ("reference", "irregular")


@functools.cache
def builtin_params(name: str = "reference") -> PlatformParams:
    """One of the shipped platforms: ``reference`` (documented in its TOML) or ``irregular``.  Read
    once per process (the parameters are immutable, their arrays read-only): the FMU's interface
    table, a run and a study's planning each ask for it."""
    if name not in BUILTIN_PLATFORMS:
        raise ParameterError("platform", name, f"unknown built-in platform; choose from {BUILTIN_PLATFORMS}")
    ref = resources.files("stewart_core").joinpath("platforms", f"{name}.toml")
    with ref.open("rb") as fh:
        return params_from_dict(tomllib.load(fh), default_name=name)
