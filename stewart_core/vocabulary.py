"""The project's vocabulary: every name, code, text and threshold that more than one place uses.

Pose axes, status flags, model variants and the kernel's thresholds are stated here once; every
consumer reads them from this module: :mod:`stewart_core.results` (the ``Status`` and ``Variant``
enums), the numpy reference, the C kernel (``kernel/sk_param_layout.h`` is generated from this
module by ``python -m stewart_core.kernel.layout``), the FMU's interface table, both FMU builds
and their documentation.

This module depends on nothing else in the package (standard library only), so anything may
import it.
"""

from __future__ import annotations

from typing import NamedTuple

#: Number of legs of a 6-UPS platform.
N_LEGS = 6

#: The six pose coordinates, in order: platform origin in {W} [m], then R = Rz(yaw) Ry(pitch) Rx(roll) [rad].
POSE_AXES: tuple[str, ...] = ("x", "y", "z", "roll", "pitch", "yaw")
#: SI unit of each pose coordinate (same order as :data:`POSE_AXES`).
POSE_UNITS: tuple[str, ...] = ("m", "m", "m", "rad", "rad", "rad")
#: Cartesian axes of a 3-vector.
XYZ: tuple[str, ...] = ("x", "y", "z")
#: The six independent components of a symmetric 3x3 tensor: (name, row, column).
INERTIA_COMPONENTS: tuple[tuple[str, int, int], ...] = (
    ("xx", 0, 0), ("yy", 1, 1), ("zz", 2, 2), ("xy", 0, 1), ("xz", 0, 2), ("yz", 1, 2))


class StatusFlag(NamedTuple):
    """One per-sample status flag: enum name, bit value, one-line text (FMU messages), short label
    (plots, event lists)."""

    name: str
    bit: int
    text: str
    label: str


#: Per-sample status flags (bitwise OR; 0 is OK), in bit order.
STATUS_FLAGS: tuple[StatusFlag, ...] = (
    StatusFlag("STROKE_LIMIT", 1, "leg length outside the stroke", "stroke limit"),
    StatusFlag("NEAR_SINGULAR", 2, "universal joint near its singularity", "near singular"),
    StatusFlag("ILL_CONDITIONED", 4, "ill-conditioned Jacobian", "ill-conditioned Jacobian"),
    StatusFlag("INVALID_INPUT", 8, "invalid input", "invalid input"),
    StatusFlag("NON_FINITE", 16, "non-finite result", "non-finite result"),
)


#: The forward dynamics' own flag (``stewart_core.forward_dynamics``, the kernel's sk_forward_dynamics): set
#: with the inverse dynamics' flags above when the mass matrix M = dF/dpose_ddot is singular or its condition
#: number exceeds :data:`MASS_MATRIX_MAX_COND`.  Not in STATUS_FLAGS: the inverse dynamics (and the FMU's
#: ``status`` output, which carries exactly those bits) never sets it.
MASS_MATRIX_FLAG = StatusFlag("MASS_MATRIX_SINGULAR", 32, "singular or ill-conditioned mass matrix",
                              "singular mass matrix")


class VariantInfo(NamedTuple):
    """One model variant: name (``Variant`` value), integer code (kernel and FMU), description."""

    name: str
    code: int
    description: str


#: Model variants in code order (the FMU's Integer ``variant`` parameter is the code).
VARIANTS: tuple[VariantInfo, ...] = (
    VariantInfo("full", 0, "the paper's model: every term, with the leg spin implied by the universal joint"),
    VariantInfo("no_spin", 1, "earlier literature: leg spin about its own axis neglected"),
    VariantInfo("massless_legs", 2, "legs without mass or inertia (friction kept)"),
)

#: |n_i x u_i| = sin(angle between the leg and its fixed U axis) below which a sample is flagged
#: NEAR_SINGULAR (about 1.15 degrees).  The leg's spin rate grows like 1/sin of that angle.
UJOINT_MIN_SIN = 0.02
#: Below this |n_i x u_i| (or for a zero-length leg) a leg is *degenerate*: the forces, which grow
#: like 1/|n_i x u_i|^2, are numerically meaningless and are returned as NaN (see
#: :func:`stewart_core.dynamics.assemble` for the whole rule).
UJOINT_DEGENERATE_SIN = 1.0e-9
#: Condition number (1-norm) of the scaled Jacobian above which a sample is flagged ILL_CONDITIONED.
#: The Jacobian has rows [n_i, (q_i x n_i) / L_c] with L_c = params.characteristic_length_m, so it is
#: dimensionless; well-designed platforms stay below ~20 in their workspace.
JACOBIAN_MAX_COND = 1.0e3
#: 1-norm condition number of the scaled mass matrix M diag(1, 1, 1, 1/L_c, 1/L_c, 1/L_c) (every entry in kg)
#: above which the forward dynamics sets MASS_MATRIX_SINGULAR: the solve for pose_ddot then keeps fewer than
#: about 16 - log10(1e8) = 8 significant digits.  It is reached at the Euler-angle singularity
#: (|cos(pitch)| below ~1e-7) or next to a singular leg Jacobian; well-conditioned poses have ~10-1e3.
MASS_MATRIX_MAX_COND = 1.0e8

# tolerances of the parameter checks (make_params and the kernel's sk_params.c)
#: |n_i x u_i| at the home pose below which a parameter set is rejected: a leg (nearly) along its
#: fixed U axis there is a design error.
HOME_MIN_SIN = 1.0e-3
#: Triangle-inequality tolerance of an inertia tensor, relative to its trace (rounding slack).
TRIANGLE_RTOL = 1.0e-9
#: Tolerance on |u_i| = 1 for a U-joint axis.
UNIT_TOL = 1.0e-6
#: Two joints closer than this [m] are called coincident.
COINCIDENT_M = 1.0e-6

#: Thresholds the C kernel needs, as (C macro suffix, value, comment) for the generated header.
C_THRESHOLDS: tuple[tuple[str, float, str], ...] = (
    ("UJOINT_MIN_SIN", UJOINT_MIN_SIN, "NEAR_SINGULAR threshold on |n_i x u_i|"),
    ("UJOINT_DEGENERATE_SIN", UJOINT_DEGENERATE_SIN, "below this (or a zero-length leg) forces are NaN"),
    ("JACOBIAN_MAX_COND", JACOBIAN_MAX_COND, "ILL_CONDITIONED threshold"),
    ("MASS_MATRIX_MAX_COND", MASS_MATRIX_MAX_COND, "forward dynamics: MASS_MATRIX_SINGULAR threshold"),
    ("HOME_MIN_SIN", HOME_MIN_SIN, "parameter check: minimum |n_i x u_i| at the home pose"),
    ("TRIANGLE_RTOL", TRIANGLE_RTOL, "parameter check: inertia triangle inequality, relative to the trace"),
    ("UNIT_TOL", UNIT_TOL, "parameter check: | |u_i| - 1 |"),
    ("COINCIDENT_M", COINCIDENT_M, "parameter check: two joints closer than this [m] are coincident"),
)


#: The parameter checks that span more than one row of the parameter table (or more than one
#: component of a row), each named once with its message: a printf format that stewart_core.params
#: fills with ``%`` and sk_params.c with printf (generated into sk_param_layout.h as SK_RULE_<NAME>),
#: so both refuse a parameter set with the very same text.  The per-row bounds (masses > 0, ...)
#: are data in params.FIELDS (min, min_exclusive, reason); which check uses which message is
#: params.CROSS_RULES (both generated into sk_checks).
PARAM_RULES: dict[str, str] = {
    "FINITE": "must be finite",
    "UNIT_AXIS": "must be a unit vector (norm %.9g)",
    "COINCIDENT": "coincides with %s",
    "INERTIA_DEFINITE": "inertia tensor is not positive definite (principal moments %s)",
    "INERTIA_TRIANGLE": "principal moments %s violate the triangle inequality I1 + I2 >= I3 (no rigid body has them)",
    "STROKE_ORDER": "must exceed stroke.min_length = %s",
    "COM_IN_STROKE": "beyond the maximum leg length %s",
    "HOME_IN_STROKE": "leg %d length %.6g m at the home pose is outside the stroke [%s, %s] m",
    "HOME_OFF_SINGULARITY": "is parallel to the leg at the home pose (universal-joint singularity)",
}


def status_text(status: int) -> str:
    """``"; "``-joined texts of the flags set in ``status`` (empty for 0)."""
    return "; ".join(f.text for f in STATUS_FLAGS if int(status) & f.bit)


def status_labels(status: int) -> str:
    """``" + "``-joined short labels of the flags set in ``status``, ``"ok"`` for 0."""
    return " + ".join(f.label for f in STATUS_FLAGS if int(status) & f.bit) or "ok"
