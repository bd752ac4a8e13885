"""The pose convention and the legs at one pose: the geometry that defines what a pose means.

``pose = (x, y, z, roll, pitch, yaw)`` [m, rad]: the platform origin X in {W} and the rotation
R = Rz(yaw) Ry(pitch) Rx(roll) of {P} into {W} (paper, appendix); at a pose, leg i runs from its
U joint b_i to its S joint X + R p_i (eqs 1-4).  These are stated here once, below both users:

* :mod:`stewart_core.params` checks with them that the home pose is reachable (every leg within
  the stroke and off its U-joint singularity): the parameter model needs what a pose means, not
  the kinematics or dynamics built on it;
* :mod:`stewart_core.kinematics` builds the rates and accelerations (eqs 5-24) on the same
  rotation.

So the import graph stays a line, ``vocabulary`` <- ``geometry`` <- ``params`` <- ``kinematics``
<- ``dynamics``, with no physics imported by the parameter module and no formula kept twice.
This module depends only on numpy.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def rotation_components(roll: Any, pitch: Any, yaw: Any, sin=math.sin, cos=math.cos) -> tuple:
    """R = Rz(yaw) Ry(pitch) Rx(roll) (paper, appendix), row-major 9-tuple (floats or arrays)."""
    cx, sx = cos(roll), sin(roll)
    cy, sy = cos(pitch), sin(pitch)
    cz, sz = cos(yaw), sin(yaw)
    return (cz * cy, -sz * cx + cz * sy * sx, sz * sx + cz * sy * cx,
            sz * cy, cz * cx + sz * sy * sx, -cz * sx + sz * sy * cx,
            -sy, cy * sx, cy * cx)


def rotation_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """3x3 rotation matrix R = Rz(yaw) Ry(pitch) Rx(roll).

    >>> np.allclose(rotation_matrix(0, 0, np.pi / 2) @ [1, 0, 0], [0, 1, 0])
    True
    """
    return np.array(rotation_components(roll, pitch, yaw)).reshape(3, 3)


def legs_at_pose(base_joints_m: np.ndarray, platform_joints_m: np.ndarray, pose) -> tuple[np.ndarray, np.ndarray]:
    """Leg lengths (6,) [m] and unit leg vectors (6, 3) at one pose (eqs 1-4): L_i = X + R p_i - b_i
    for U joints b_i ({W}) and S joints p_i ({P}), (6, 3) each."""
    pose = np.asarray(pose, dtype=float)
    R = rotation_matrix(*pose[3:6])
    L = pose[:3] + platform_joints_m @ R.T - base_joints_m
    lengths = np.linalg.norm(L, axis=1)
    return lengths, L / lengths[:, None]


__all__ = ["legs_at_pose", "rotation_components", "rotation_matrix"]
