"""What an inverse-dynamics evaluation returns, shared by both backends (C kernel, Python reference).

:class:`Variant` and :class:`Status` are built from :mod:`stewart_core.vocabulary`, which also
generates the kernel's ``SK_VARIANT_*`` and ``SK_STATUS_*`` constants.
"""

from __future__ import annotations

import enum
from typing import Any, NamedTuple

import numpy as np

from .vocabulary import JACOBIAN_MAX_COND, STATUS_FLAGS, UJOINT_DEGENERATE_SIN, UJOINT_MIN_SIN, VARIANTS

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


class InverseDynamicsResult(NamedTuple):
    """Result of :func:`inverse_dynamics` (shapes for one pose) or :func:`inverse_dynamics_batch`
    (a leading sample axis N).  Vectors are in the world frame {W}."""

    actuator_force_N: np.ndarray      # (6,)   along n_i, positive extends the leg     eq (33)
    leg_length_m: np.ndarray          # (6,)                                              eq (3)
    leg_rate_m_s: np.ndarray          # (6,)                                              eq (7)
    leg_accel_m_s2: np.ndarray        # (6,)                                              eq (8)
    joint_force_N: np.ndarray         # (6, 3) force of the platform on leg i (S joint)   eq (32)
    ujoint_moment_N_m: np.ndarray     # (6, 3) U-joint reaction moment m_i c_i on leg i   eqs (28), (31)
    platform_joints_m: np.ndarray     # (6, 3) S-joint centres a_i in {W}                 eq (2)
    jacobian_cond: Any                # ()     1-norm condition number of the scaled Jacobian
    status: Any                       # ()     int, :class:`Status` flags


class InputError(ValueError):
    """An input is NaN or infinite.  ``name`` names it (e.g. ``pose_ddot[4]``), ``value`` its value."""

    def __init__(self, name: str, value: float, sample: int | None = None):
        self.name = name
        self.value = value
        self.sample = sample
        where = "" if sample is None else f" at sample {sample}"
        super().__init__(f"input {name}{where} is {value!r}: inputs must be finite numbers")


__all__ = ["JACOBIAN_MAX_COND", "UJOINT_DEGENERATE_SIN", "UJOINT_MIN_SIN", "VARIANT_CODES", "InputError",
           "InverseDynamicsResult", "Status", "Variant"]
