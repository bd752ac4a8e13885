"""Parameter model of an arbitrary (non-symmetric) 6-UPS Stewart platform.

Conventions (see README.md, "Conventions"):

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
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass
from functools import cached_property
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

N_LEGS = 6

#: Triangle-inequality tolerance, relative to the trace of the inertia tensor (rounding slack).
_TRIANGLE_RTOL = 1e-9
#: Tolerance on |u_i| = 1.
_UNIT_TOL = 1e-6
#: Two joints closer than this (m) are called coincident.
_COINCIDENT_M = 1e-6


class ParameterError(ValueError):
    """A parameter set is invalid.  ``field`` names the offending parameter, ``value`` its value."""

    def __init__(self, field_name: str, value: Any, reason: str):
        self.field = field_name
        self.value = value
        super().__init__(f"invalid parameter {field_name} = {_fmt(value)}: {reason}")


def _fmt(value: Any) -> str:
    if isinstance(value, np.ndarray):
        return np.array2string(value, precision=6, separator=", ").replace("\n", "")
    return repr(value)


@dataclass(frozen=True)
class LegPart:
    """One rigid part of a leg (lower cylinder or upper piston).

    mass_kg: mass [kg].
    com_distance_m: distance of the centre of mass along the leg from the part's own joint [m]
        (lower part: from the U joint b_i; upper part: from the S joint).
    inertia_kg_m2: 3x3 inertia about the part's own centre of mass, in the leg frame [n v c'].
    """

    mass_kg: float
    com_distance_m: float
    inertia_kg_m2: np.ndarray


@dataclass(frozen=True, eq=False)  # identity hash: used as a cache key by the algorithms
class PlatformParams:
    """Immutable, validated parameters of one 6-UPS platform (SI units throughout).

    Build with :func:`make_params` (validates), :func:`load_params` or :func:`builtin_params`.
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

    def replace(self, **changes: Any) -> PlatformParams:
        """A validated copy with some fields changed."""
        values = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.init}
        values.update(changes)
        return make_params(**values)


# --------------------------------------------------------------------------------------------
# construction and validation


def _vec(name: str, value: Any, shape: tuple[int, ...]) -> np.ndarray:
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ParameterError(name, value, f"not numeric ({exc})") from None
    if arr.shape != shape:
        raise ParameterError(name, value, f"expected shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ParameterError(name, arr, "must be finite")
    arr.setflags(write=False)
    return arr


def _scalar(name: str, value: Any) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ParameterError(name, value, "not a number") from None
    if not math.isfinite(x):
        raise ParameterError(name, value, "must be finite")
    return x


def _check_inertia(name: str, inertia: np.ndarray) -> None:
    if not np.allclose(inertia, inertia.T, rtol=1e-9, atol=1e-12):
        raise ParameterError(name, inertia, "inertia tensor is not symmetric")
    eig = np.linalg.eigvalsh(inertia)
    if eig[0] <= 0.0:
        raise ParameterError(name, inertia, f"inertia tensor is not positive definite "
                                            f"(principal moments {eig.tolist()})")
    tol = _TRIANGLE_RTOL * float(np.sum(eig))
    if eig[0] + eig[1] < eig[2] - tol:
        raise ParameterError(name, inertia, f"principal moments {eig.tolist()} violate the triangle "
                                            "inequality I1 + I2 >= I3 (no rigid body has them)")


def _check_part(prefix: str, part: LegPart) -> LegPart:
    mass = _scalar(f"{prefix}.mass", part.mass_kg)
    if mass <= 0.0:
        raise ParameterError(f"{prefix}.mass", mass, "mass must be positive")
    com = _scalar(f"{prefix}.com_distance", part.com_distance_m)
    if com < 0.0:
        raise ParameterError(f"{prefix}.com_distance", com, "must be >= 0 (measured along the leg)")
    inertia = _vec(f"{prefix}.inertia", part.inertia_kg_m2, (3, 3))
    _check_inertia(f"{prefix}.inertia", inertia)
    return LegPart(mass, com, inertia)


def make_params(
    *,
    name: str,
    base_joints_m: Any,
    base_axes: Any,
    platform_joints_m: Any,
    lower: Any,
    upper: Any,
    platform_mass_kg: Any,
    platform_com_m: Any,
    platform_inertia_kg_m2: Any,
    friction_universal_N_m_s: Any,
    friction_spherical_N_m_s: Any,
    friction_prismatic_N_s_m: Any,
    gravity_m_s2: Any,
    stroke_min_m: Any,
    stroke_max_m: Any,
    home_pose: Any,
    description: str = "",
) -> PlatformParams:
    """Validate and build a :class:`PlatformParams`.  Raises :class:`ParameterError` naming the
    field (in the flat names of :func:`flatten_params`) and its value."""
    b = _vec("base_joints", base_joints_m, (N_LEGS, 3))
    u = _vec("base_axes", base_axes, (N_LEGS, 3))
    p = _vec("platform_joints", platform_joints_m, (N_LEGS, 3))
    for i in range(N_LEGS):
        norm = float(np.linalg.norm(u[i]))
        if abs(norm - 1.0) > _UNIT_TOL:
            raise ParameterError(f"leg[{i + 1}].base_axis", u[i], f"must be a unit vector (norm {norm:.9g})")
    for pts, label in ((b, "base_joint"), (p, "platform_joint")):
        for i in range(N_LEGS):
            for j in range(i):
                if np.linalg.norm(pts[i] - pts[j]) < _COINCIDENT_M:
                    raise ParameterError(f"leg[{i + 1}].{label}", pts[i],
                                         f"coincides with leg[{j + 1}].{label}")
    # The six leg lines must be able to span the wrench space: no three collinear base or
    # platform joints all lying on one point etc. is checked through the home-pose Jacobian below.
    if len(lower) != N_LEGS or len(upper) != N_LEGS:
        raise ParameterError("legs", (len(lower), len(upper)), "need exactly 6 lower and 6 upper parts")
    lower_t = tuple(_check_part(f"leg[{i + 1}].lower", part) for i, part in enumerate(lower))
    upper_t = tuple(_check_part(f"leg[{i + 1}].upper", part) for i, part in enumerate(upper))
    mp = _scalar("platform.mass", platform_mass_kg)
    if mp <= 0.0:
        raise ParameterError("platform.mass", mp, "mass must be positive")
    r_o = _vec("platform.com", platform_com_m, (3,))
    ip = _vec("platform.inertia", platform_inertia_kg_m2, (3, 3))
    _check_inertia("platform.inertia", ip)
    cu = _scalar("friction.universal", friction_universal_N_m_s)
    cs = _scalar("friction.spherical", friction_spherical_N_m_s)
    cp = _scalar("friction.prismatic", friction_prismatic_N_s_m)
    for nm, val in (("friction.universal", cu), ("friction.spherical", cs), ("friction.prismatic", cp)):
        if val < 0.0:
            raise ParameterError(nm, val, "viscous coefficient must be >= 0")
    g = _vec("gravity", gravity_m_s2, (3,))
    lmin = _scalar("stroke.min_length", stroke_min_m)
    lmax = _scalar("stroke.max_length", stroke_max_m)
    if lmin <= 0.0:
        raise ParameterError("stroke.min_length", lmin, "must be positive")
    if lmax <= lmin:
        raise ParameterError("stroke.max_length", lmax, f"must exceed stroke.min_length = {lmin}")
    for i in range(N_LEGS):
        if lower_t[i].com_distance_m > lmax:
            raise ParameterError(f"leg[{i + 1}].lower.com_distance", lower_t[i].com_distance_m,
                                 f"beyond the maximum leg length {lmax}")
        if upper_t[i].com_distance_m > lmax:
            raise ParameterError(f"leg[{i + 1}].upper.com_distance", upper_t[i].com_distance_m,
                                 f"beyond the maximum leg length {lmax}")
    home = _vec("home", home_pose, (6,))
    params = PlatformParams(
        name=str(name), base_joints_m=b, base_axes=u, platform_joints_m=p, lower=lower_t, upper=upper_t,
        platform_mass_kg=mp, platform_com_m=r_o, platform_inertia_kg_m2=ip,
        friction_universal_N_m_s=cu, friction_spherical_N_m_s=cs, friction_prismatic_N_s_m=cp,
        gravity_m_s2=g, stroke_min_m=lmin, stroke_max_m=lmax, home_pose=home, description=str(description),
    )
    _check_home(params)
    return params


def _check_home(params: PlatformParams) -> None:
    # imported here: kinematics imports this module
    from .kinematics import leg_vectors

    lengths, unit = leg_vectors(params, params.home_pose)
    for i, length in enumerate(lengths):
        if not (params.stroke_min_m <= length <= params.stroke_max_m):
            raise ParameterError(
                "home", params.home_pose,
                f"leg {i + 1} length {length:.6g} m at the home pose is outside the stroke "
                f"[{params.stroke_min_m}, {params.stroke_max_m}] m")
        s = float(np.linalg.norm(np.cross(unit[i], params.base_axes[i])))
        if s < 1e-3:
            raise ParameterError(f"leg[{i + 1}].base_axis", params.base_axes[i],
                                 "is parallel to the leg at the home pose (universal-joint singularity)")


# --------------------------------------------------------------------------------------------
# flat, structured names (used by the FMU parameters and by the TOML files' error messages)

_AXES = ("x", "y", "z")
_INERTIA_KEYS = (("xx", 0, 0), ("yy", 1, 1), ("zz", 2, 2), ("xy", 0, 1), ("xz", 0, 2), ("yz", 1, 2))


@dataclass(frozen=True)
class ParamSpec:
    """One scalar parameter in flat form: name, unit, description, bounds (None = unbounded)."""

    name: str
    unit: str
    description: str
    min: float | None = None
    max: float | None = None


def _build_specs() -> tuple[ParamSpec, ...]:
    specs: list[ParamSpec] = []
    for i in range(1, N_LEGS + 1):
        for ax in _AXES:
            specs.append(ParamSpec(f"leg[{i}].base_joint.{ax}", "m",
                                   f"leg {i}: universal-joint centre b_{i}, {ax} in the world frame"))
        for ax in _AXES:
            specs.append(ParamSpec(f"leg[{i}].base_axis.{ax}", "1",
                                   f"leg {i}: fixed universal-joint axis u_{i} (unit), {ax} in the world frame",
                                   -1.0, 1.0))
        for ax in _AXES:
            specs.append(ParamSpec(f"leg[{i}].platform_joint.{ax}", "m",
                                   f"leg {i}: spherical-joint centre p_{i}, {ax} in the platform frame"))
        for part, label, origin in (("lower", "lower part (cylinder)", "the universal joint"),
                                    ("upper", "upper part (piston)", "the spherical joint")):
            specs.append(ParamSpec(f"leg[{i}].{part}.mass", "kg", f"leg {i}: mass of the {label}", 0.0))
            specs.append(ParamSpec(f"leg[{i}].{part}.com_distance", "m",
                                   f"leg {i}: centre of mass of the {label}, distance along the leg "
                                   f"from {origin}", 0.0))
            for key, _, _ in _INERTIA_KEYS:
                specs.append(ParamSpec(f"leg[{i}].{part}.inertia.{key}", "kg.m2",
                                       f"leg {i}: inertia {key} of the {label} about its centre of "
                                       "mass, leg frame [n v c']"))
    specs.append(ParamSpec("platform.mass", "kg", "mass of the platform with its payload", 0.0))
    for ax in _AXES:
        specs.append(ParamSpec(f"platform.com.{ax}", "m",
                               f"platform centre of mass r_o, {ax} in the platform frame"))
    for key, _, _ in _INERTIA_KEYS:
        specs.append(ParamSpec(f"platform.inertia.{key}", "kg.m2",
                               f"platform inertia {key} about its centre of mass, platform frame"))
    specs.append(ParamSpec("friction.universal", "N.m.s/rad",
                           "viscous coefficient C_u of the universal joints (torque -C_u w_i on the leg)", 0.0))
    specs.append(ParamSpec("friction.spherical", "N.m.s/rad",
                           "viscous coefficient C_s of the spherical joints (torque -C_s (w_i - w) on the leg)",
                           0.0))
    specs.append(ParamSpec("friction.prismatic", "N.s/m",
                           "viscous coefficient C_p of the prismatic joints (force -C_p dl_i/dt on the piston)",
                           0.0))
    for ax in _AXES:
        specs.append(ParamSpec(f"gravity.{ax}", "m/s2", f"gravitational acceleration, {ax} in the world frame"))
    specs.append(ParamSpec("stroke.min_length", "m", "minimum leg length (U centre to S centre)", 0.0))
    specs.append(ParamSpec("stroke.max_length", "m", "maximum leg length (U centre to S centre)", 0.0))
    for key, unit, what in (("x", "m", "x"), ("y", "m", "y"), ("z", "m", "z"),
                            ("roll", "rad", "roll (about x)"), ("pitch", "rad", "pitch (about y)"),
                            ("yaw", "rad", "yaw (about z)")):
        specs.append(ParamSpec(f"home.{key}", unit, f"home pose, {what}; must lie within the stroke"))
    return tuple(specs)


#: Every scalar parameter in flat form, in a fixed order.
PARAM_SPECS: tuple[ParamSpec, ...] = _build_specs()


def flatten_params(params: PlatformParams) -> dict[str, float]:
    """Flat ``{structured name: value}`` of every scalar parameter, in :data:`PARAM_SPECS` order.

    >>> flat = flatten_params(builtin_params("reference"))
    >>> flat["platform.mass"] > 0
    True
    """
    out: dict[str, float] = {}
    for i in range(N_LEGS):
        k = i + 1
        for j, ax in enumerate(_AXES):
            out[f"leg[{k}].base_joint.{ax}"] = float(params.base_joints_m[i, j])
        for j, ax in enumerate(_AXES):
            out[f"leg[{k}].base_axis.{ax}"] = float(params.base_axes[i, j])
        for j, ax in enumerate(_AXES):
            out[f"leg[{k}].platform_joint.{ax}"] = float(params.platform_joints_m[i, j])
        for part_name, part in (("lower", params.lower[i]), ("upper", params.upper[i])):
            out[f"leg[{k}].{part_name}.mass"] = float(part.mass_kg)
            out[f"leg[{k}].{part_name}.com_distance"] = float(part.com_distance_m)
            for key, a, b in _INERTIA_KEYS:
                out[f"leg[{k}].{part_name}.inertia.{key}"] = float(part.inertia_kg_m2[a, b])
    out["platform.mass"] = float(params.platform_mass_kg)
    for j, ax in enumerate(_AXES):
        out[f"platform.com.{ax}"] = float(params.platform_com_m[j])
    for key, a, b in _INERTIA_KEYS:
        out[f"platform.inertia.{key}"] = float(params.platform_inertia_kg_m2[a, b])
    out["friction.universal"] = params.friction_universal_N_m_s
    out["friction.spherical"] = params.friction_spherical_N_m_s
    out["friction.prismatic"] = params.friction_prismatic_N_s_m
    for j, ax in enumerate(_AXES):
        out[f"gravity.{ax}"] = float(params.gravity_m_s2[j])
    out["stroke.min_length"] = params.stroke_min_m
    out["stroke.max_length"] = params.stroke_max_m
    for j, key in enumerate(("x", "y", "z", "roll", "pitch", "yaw")):
        out[f"home.{key}"] = float(params.home_pose[j])
    return out


def _sym(flat: dict[str, float], prefix: str) -> np.ndarray:
    m = np.empty((3, 3))
    for key, a, b in _INERTIA_KEYS:
        m[a, b] = m[b, a] = flat[f"{prefix}.{key}"]
    return m


def unflatten_params(flat: dict[str, float], name: str = "custom", description: str = "") -> PlatformParams:
    """Inverse of :func:`flatten_params`; validates.  Missing names raise :class:`ParameterError`."""
    missing = [s.name for s in PARAM_SPECS if s.name not in flat]
    if missing:
        raise ParameterError(missing[0], None, f"missing ({len(missing)} parameters missing)")
    for s in PARAM_SPECS:
        _scalar(s.name, flat[s.name])
    b = np.array([[flat[f"leg[{i}].base_joint.{ax}"] for ax in _AXES] for i in range(1, 7)])
    u = np.array([[flat[f"leg[{i}].base_axis.{ax}"] for ax in _AXES] for i in range(1, 7)])
    p = np.array([[flat[f"leg[{i}].platform_joint.{ax}"] for ax in _AXES] for i in range(1, 7)])
    parts = {}
    for part_name in ("lower", "upper"):
        parts[part_name] = [
            LegPart(flat[f"leg[{i}].{part_name}.mass"], flat[f"leg[{i}].{part_name}.com_distance"],
                    _sym(flat, f"leg[{i}].{part_name}.inertia"))
            for i in range(1, 7)
        ]
    return make_params(
        name=name, description=description, base_joints_m=b, base_axes=u, platform_joints_m=p,
        lower=parts["lower"], upper=parts["upper"], platform_mass_kg=flat["platform.mass"],
        platform_com_m=[flat[f"platform.com.{ax}"] for ax in _AXES],
        platform_inertia_kg_m2=_sym(flat, "platform.inertia"),
        friction_universal_N_m_s=flat["friction.universal"],
        friction_spherical_N_m_s=flat["friction.spherical"],
        friction_prismatic_N_s_m=flat["friction.prismatic"],
        gravity_m_s2=[flat[f"gravity.{ax}"] for ax in _AXES],
        stroke_min_m=flat["stroke.min_length"], stroke_max_m=flat["stroke.max_length"],
        home_pose=[flat[f"home.{k}"] for k in ("x", "y", "z", "roll", "pitch", "yaw")],
    )


# --------------------------------------------------------------------------------------------
# TOML


def _require(table: dict, key: str, where: str) -> Any:
    if key not in table:
        raise ParameterError(f"{where}.{key}" if where else key, None, "missing")
    return table[key]


def params_from_dict(doc: dict, default_name: str = "custom") -> PlatformParams:
    """Build from the TOML document structure (see ``platforms/reference.toml``)."""
    legs = _require(doc, "legs", "")
    if not isinstance(legs, list) or len(legs) != N_LEGS:
        raise ParameterError("legs", legs if not isinstance(legs, list) else len(legs),
                             "need exactly 6 [[legs]] tables")
    plat = _require(doc, "platform", "")
    fric = _require(doc, "friction", "")
    stroke = _require(doc, "stroke", "")

    def part(leg: dict, key: str, i: int) -> LegPart:
        t = _require(leg, key, f"leg[{i}]")
        return LegPart(_require(t, "mass_kg", f"leg[{i}].{key}"),
                       _require(t, "com_distance_m", f"leg[{i}].{key}"),
                       _require(t, "inertia_kg_m2", f"leg[{i}].{key}"))

    return make_params(
        name=doc.get("name", default_name),
        description=doc.get("description", ""),
        base_joints_m=[_require(leg, "base_joint_m", f"leg[{i + 1}]") for i, leg in enumerate(legs)],
        base_axes=[_require(leg, "base_axis", f"leg[{i + 1}]") for i, leg in enumerate(legs)],
        platform_joints_m=[_require(leg, "platform_joint_m", f"leg[{i + 1}]") for i, leg in enumerate(legs)],
        lower=[part(leg, "lower", i + 1) for i, leg in enumerate(legs)],
        upper=[part(leg, "upper", i + 1) for i, leg in enumerate(legs)],
        platform_mass_kg=_require(plat, "mass_kg", "platform"),
        platform_com_m=_require(plat, "com_m", "platform"),
        platform_inertia_kg_m2=_require(plat, "inertia_kg_m2", "platform"),
        friction_universal_N_m_s=_require(fric, "universal_N_m_s_per_rad", "friction"),
        friction_spherical_N_m_s=_require(fric, "spherical_N_m_s_per_rad", "friction"),
        friction_prismatic_N_s_m=_require(fric, "prismatic_N_s_per_m", "friction"),
        gravity_m_s2=_require(doc, "gravity_m_s2", ""),
        stroke_min_m=_require(stroke, "min_length_m", "stroke"),
        stroke_max_m=_require(stroke, "max_length_m", "stroke"),
        home_pose=_require(doc, "home_pose", ""),
    )


def params_to_dict(params: PlatformParams) -> dict:
    """The TOML document structure of ``params`` (inverse of :func:`params_from_dict`)."""

    def part(pt: LegPart) -> dict:
        return {"mass_kg": pt.mass_kg, "com_distance_m": pt.com_distance_m,
                "inertia_kg_m2": pt.inertia_kg_m2.tolist()}

    return {
        "name": params.name,
        "description": params.description,
        "gravity_m_s2": params.gravity_m_s2.tolist(),
        "home_pose": params.home_pose.tolist(),
        "stroke": {"min_length_m": params.stroke_min_m, "max_length_m": params.stroke_max_m},
        "friction": {"universal_N_m_s_per_rad": params.friction_universal_N_m_s,
                     "spherical_N_m_s_per_rad": params.friction_spherical_N_m_s,
                     "prismatic_N_s_per_m": params.friction_prismatic_N_s_m},
        "platform": {"mass_kg": params.platform_mass_kg, "com_m": params.platform_com_m.tolist(),
                     "inertia_kg_m2": params.platform_inertia_kg_m2.tolist()},
        "legs": [
            {"base_joint_m": params.base_joints_m[i].tolist(), "base_axis": params.base_axes[i].tolist(),
             "platform_joint_m": params.platform_joints_m[i].tolist(),
             "lower": part(params.lower[i]), "upper": part(params.upper[i])}
            for i in range(N_LEGS)
        ],
    }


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
    try:
        return params_from_dict(doc, default_name=path.stem)
    except ParameterError as exc:
        raise ParameterError(exc.field, exc.value, f"{exc.args[0].split(': ', 1)[-1]} (in {path})") from None


def save_params(params: PlatformParams, path: str | Path) -> None:
    """Write ``params`` as TOML (round-trips exactly through :func:`load_params`)."""
    import tomli_w

    Path(path).write_text(tomli_w.dumps(params_to_dict(params)))


BUILTIN_PLATFORMS = ("reference", "irregular")


def builtin_params(name: str = "reference") -> PlatformParams:
    """One of the shipped platforms: ``reference`` (documented in its TOML) or ``irregular``."""
    if name not in BUILTIN_PLATFORMS:
        raise ParameterError("platform", name, f"unknown built-in platform; choose from {BUILTIN_PLATFORMS}")
    ref = resources.files("stewart_core").joinpath("platforms", f"{name}.toml")
    with ref.open("rb") as fh:
        return params_from_dict(tomllib.load(fh), default_name=name)
