"""The Jacobian of one sample: its rows and columns by name (what :func:`inverse_dynamics_jacobian` returns).

The kernel's ``sk_evaluate_jacobian`` (``kernel/sk_jacobian.c``) computes the derivative of every
real output field of :class:`~stewart_core.InverseDynamicsResult` w.r.t. the 24 inputs, exactly
(forward mode, not differences).  The layout is the kernel's (``stewart_kernel.h``), stated here
once for Python from the result table and the pose axes:

* rows (:data:`ROWS`, 79): the real fields of :data:`stewart_core.results.RESULT_FIELDS` in order,
  each flattened, legs counted from 1 as in the FMU: ``actuator_force_N[1]`` ... ``[6]``,
  ``leg_length_m[1]``, ``leg_rate_m_s[1]``, ``leg_accel_m_s2[1]``, ``joint_force_N[1].x``, ``.y``,
  ``.z``, ..., ``ujoint_moment_N_m[1].x``, ..., ``platform_joints_m[1].x``, ..., ``jacobian_cond``;
* columns (:data:`COLS`, 24): ``pose.x`` ... ``pose.yaw``, ``pose_dot.*``, ``pose_ddot.*``,
  ``f_ext.x|y|z``, ``m_ext.x|y|z``.

Entry (r, c) is d row / d column in SI units: the row's unit over the column's (e.g.
``actuator_force_N[1]`` / ``pose.roll`` in N/rad, ``leg_rate_m_s[2]`` / ``pose_dot.x`` in 1,
``joint_force_N[3].z`` / ``m_ext.y`` in 1/m).  Outside the dependencies an entry is exactly 0.0
(``leg_length``, ``platform_joints``, ``jacobian_cond``: the pose only; ``leg_rate``: pose,
pose_dot; ``leg_accel``: pose, pose_dot, pose_ddot; forces and moments: all 24).
``jacobian_cond`` is only piecewise smooth (a max of column sums of absolute values): its row is
the derivative of the active columns, one-sided at a tie.  Rows of non-finite outputs (the forces
of a sample with a degenerate leg) are NaN over their dependencies.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .results import RESULT_FIELDS, InverseDynamicsResult
from .vocabulary import N_LEGS, POSE_AXES, XYZ


def _row_names() -> tuple[str, ...]:
    rows: list[str] = []
    for f in RESULT_FIELDS:
        if f.dtype != "float64":
            continue
        legs = [f"[{i}]" for i in range(1, N_LEGS + 1)] if f.per_leg else [""]
        axes = [f".{ax}" for ax in XYZ] if f.components == 3 else [""]
        rows += [f"{f.name}{leg}{ax}" for leg in legs for ax in axes]
    return tuple(rows)


#: Row names, in the kernel's row order.
ROWS: tuple[str, ...] = _row_names()
#: Column names (the inputs), in the kernel's column order.
COLS: tuple[str, ...] = tuple([f"{g}.{a}" for g in ("pose", "pose_dot", "pose_ddot") for a in POSE_AXES]
                              + [f"{g}.{a}" for g in ("f_ext", "m_ext") for a in XYZ])
#: Input groups -> their column slice.
INPUT_COLUMNS: dict[str, slice] = {"pose": slice(0, 6), "pose_dot": slice(6, 12), "pose_ddot": slice(12, 18),
                                   "f_ext": slice(18, 21), "m_ext": slice(21, 24)}


def _field_rows() -> dict[str, tuple[slice, tuple[int, ...]]]:
    out, start = {}, 0
    for f in RESULT_FIELDS:
        if f.dtype == "float64":
            size = int(np.prod(f.shape)) if f.shape else 1
            out[f.name] = (slice(start, start + size), f.shape)
            start += size
    return out


_FIELD_ROWS = _field_rows()


class Jacobian(NamedTuple):
    """d outputs / d inputs of one sample: ``matrix`` (79, 24) float64, rows :data:`ROWS`, columns
    :data:`COLS` (units: the row's over the column's, SI)."""

    matrix: np.ndarray

    def entry(self, row: str, col: str) -> float:
        """One entry by names, e.g. ``entry("actuator_force_N[1]", "pose.z")`` [N/m]."""
        return float(self.matrix[ROWS.index(row), COLS.index(col)])

    def block(self, field: str, inputs: str) -> np.ndarray:
        """The derivative of one result field w.r.t. one input group: shape field shape + (group
        width,), e.g. ``block("joint_force_N", "pose")`` is (6, 3, 6)."""
        rows, shape = _FIELD_ROWS[field]
        cols = INPUT_COLUMNS[inputs]
        return self.matrix[rows, cols].reshape(shape + (cols.stop - cols.start,))


class JacobianResult(NamedTuple):
    """:func:`stewart_core.inverse_dynamics_jacobian`'s return value."""

    result: InverseDynamicsResult
    jacobian: Jacobian


__all__ = ["COLS", "INPUT_COLUMNS", "ROWS", "Jacobian", "JacobianResult"]
