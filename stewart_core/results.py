"""What an inverse-dynamics evaluation returns, shared by both backends (C kernel, Python reference).

The values and thresholds here are the same numbers as in ``kernel/stewart_kernel.h`` (a test
checks that they agree): :class:`Variant` = ``SK_VARIANT_*``, :class:`Status` = ``SK_STATUS_*``.
"""

from __future__ import annotations

import enum
from typing import Any, NamedTuple

import numpy as np


class Variant(enum.StrEnum):
    """Model variants.  ``FULL`` is the paper's model; the others exist to quantify its claims."""

    FULL = "full"                 # every term, with the leg spin implied by the U joint
    NO_SPIN = "no_spin"           # earlier literature: omega_i . n_i = alpha_i . n_i = 0
    MASSLESS_LEGS = "massless_legs"  # legs without mass or inertia (friction kept)


#: Variant -> the kernel's integer code (SK_VARIANT_*, also the FMU's ``variant`` parameter).
VARIANT_CODES = {Variant.FULL: 0, Variant.NO_SPIN: 1, Variant.MASSLESS_LEGS: 2}


class Status(enum.IntFlag):
    """Per-sample status flags (bitwise OR); 0 is OK."""

    OK = 0
    STROKE_LIMIT = 1       # a leg length is outside [stroke_min_m, stroke_max_m]
    NEAR_SINGULAR = 2      # a universal joint is near its singularity: |n_i x u_i| < UJOINT_MIN_SIN
    ILL_CONDITIONED = 4    # the scaled Jacobian's 1-norm condition number exceeds JACOBIAN_MAX_COND
    INVALID_INPUT = 8      # NaN or infinite input (only reported by callers that do not raise)
    NON_FINITE = 16        # finite inputs but a result overflowed (or the Jacobian is exactly singular)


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
