"""What an inverse-dynamics evaluation returns, shared by both backends (C kernel, Python reference).

:data:`RESULT_FIELDS` states the result's fields once (name, shape, unit, equation, text);
:class:`InverseDynamicsResult` and the kernel's ``sk_result`` are built from it.

:class:`Variant` and :class:`Status` are built from :mod:`stewart_core.vocabulary`, which also
generates the kernel's ``SK_VARIANT_*`` and ``SK_STATUS_*`` constants.
"""

from __future__ import annotations

import enum
from typing import Any, NamedTuple

import numpy as np

from .vocabulary import JACOBIAN_MAX_COND, N_LEGS, STATUS_FLAGS, UJOINT_DEGENERATE_SIN, UJOINT_MIN_SIN, VARIANTS

#: Model variants.  ``FULL`` is the paper's model; the others exist to quantify its claims (texts and
#: codes in :data:`stewart_core.vocabulary.VARIANTS`).
Variant = enum.StrEnum("Variant", [(v.name.upper(), v.name) for v in VARIANTS], module=__name__)
Variant.__doc__ = "Model variants: " + "; ".join(f"{v.name.upper()}: {v.description}" for v in VARIANTS)

#: Variant -> the kernel's integer code (SK_VARIANT_*, also the FMU's ``variant`` parameter).
VARIANT_CODES = {Variant(v.name): v.code for v in VARIANTS}

#: Per-sample status flags (bitwise OR); 0 is OK.  Bits and texts in
#: :data:`stewart_core.vocabulary.STATUS_FLAGS`.
Status = enum.IntFlag("Status", [("OK", 0)] + [(f.name, f.bit) for f in STATUS_FLAGS], module=__name__)
Status.__doc__ = "Per-sample status flags (bitwise OR); 0 is OK. " + "; ".join(
    f"{f.name} = {f.bit}: {f.text}" for f in STATUS_FLAGS)


class ResultField(NamedTuple):
    """One field of an inverse-dynamics result: of :class:`InverseDynamicsResult` (the same name, in
    the same order) and of the C kernel's ``sk_result`` struct (generated into
    ``kernel/sk_result_layout.h`` by ``python -m stewart_core.kernel.layout``)."""

    name: str          # with its unit suffix (_N, _m, ...): the tuple field and the C member
    per_leg: bool      # a leading axis of N_LEGS (row i is leg i + 1)
    components: int    # 3: a vector in {W}; 1: a scalar (per leg or not)
    unit: str          # SI unit; "1" dimensionless, "" for the flags
    equation: str      # the paper's equation(s) the value comes from, "" if none
    description: str
    dtype: str = "float64"  # "int32" only for a scalar (the status flags)

    @property
    def shape(self) -> tuple[int, ...]:
        """Shape for one pose (a batch adds a leading sample axis)."""
        return (N_LEGS,) * self.per_leg + (self.components,) * (self.components > 1)


#: Every output of one evaluation, in order: the one place the result's layout is stated.  The
#: tuple below, the kernel's ``sk_result`` (generated header), the offsets through which Python
#: reads the kernel's buffer (:mod:`stewart_core.kernel`) and the C binding's result views all
#: follow this table; the physics (``dynamics.assemble``, ``stewart_kernel.c``) fills each field
#: by hand.
RESULT_FIELDS: tuple[ResultField, ...] = (
    ResultField("actuator_force_N", True, 1, "N", "eq (33)", "actuator force along n_i, positive extends the leg"),
    ResultField("leg_length_m", True, 1, "m", "eq (3)", "leg length l_i"),
    ResultField("leg_rate_m_s", True, 1, "m/s", "eq (7)", "leg length rate dl_i/dt"),
    ResultField("leg_accel_m_s2", True, 1, "m/s2", "eq (8)", "leg length acceleration d2l_i/dt2"),
    ResultField("joint_force_N", True, 3, "N", "eq (32)", "force of the platform on leg i at its S joint"),
    ResultField("ujoint_moment_N_m", True, 3, "N m", "eqs (28), (31)", "U-joint reaction moment m_i c_i on leg i"),
    ResultField("platform_joints_m", True, 3, "m", "eq (2)", "S-joint centres a_i"),
    ResultField("jacobian_cond", False, 1, "1", "eqs (37), (38)",
                "1-norm condition number of the scaled Jacobian (+inf when singular)"),
    ResultField("status", False, 1, "", "", "Status flags, bitwise OR (0 is OK)", dtype="int32"),
)


def _result_doc() -> str:
    rows = [f"* ``{f.name}`` {f.shape}{f' [{f.unit}]' if f.unit else ''}: {f.description}"
            + (f" ({f.equation})" if f.equation else "") for f in RESULT_FIELDS]
    return ("Result of :func:`inverse_dynamics` (shapes for one pose) or :func:`inverse_dynamics_batch`\n"
            "(a leading sample axis N).  Vectors are in the world frame {W}.  Fields (from\n"
            ":data:`stewart_core.results.RESULT_FIELDS`; scalars are a float/int for one pose):\n\n"
            + "\n".join(rows))


#: The result tuple: its fields are :data:`RESULT_FIELDS`, in that order.
InverseDynamicsResult = NamedTuple(  # type: ignore[misc]  # built from the table, not spelt out
    "InverseDynamicsResult", [(f.name, np.ndarray if f.shape else Any) for f in RESULT_FIELDS])
InverseDynamicsResult.__doc__ = _result_doc()


def first_sample(batch: InverseDynamicsResult) -> InverseDynamicsResult:
    """Sample 0 of a batch result as a one-pose result (arrays lose the sample axis; scalar fields
    become a Python float or int)."""
    return InverseDynamicsResult(*(np.asarray(v)[0] if f.shape else np.asarray(v)[0].item()
                                   for f, v in zip(RESULT_FIELDS, batch, strict=True)))


class InputError(ValueError):
    """An input is NaN or infinite.  ``name`` names it (e.g. ``pose_ddot[4]``), ``value`` its value."""

    def __init__(self, name: str, value: float, sample: int | None = None):
        self.name = name
        self.value = value
        self.sample = sample
        where = "" if sample is None else f" at sample {sample}"
        super().__init__(f"input {name}{where} is {value!r}: inputs must be finite numbers")


__all__ = ["JACOBIAN_MAX_COND", "RESULT_FIELDS", "UJOINT_DEGENERATE_SIN", "UJOINT_MIN_SIN", "VARIANT_CODES",
           "InputError", "InverseDynamicsResult", "ResultField", "Status", "Variant", "first_sample"]
