"""Three-vectors as tuples of components (structure of arrays).

Each component may be a Python float (one leg of one pose: the fast single-pose path) or a numpy
array of any broadcastable shape (all legs of N poses: the batch path).  Only +, -, *, / are used,
so both paths execute the same IEEE operations in the same order and agree to the last bit.
"""

from __future__ import annotations

from typing import Any

Vec = tuple[Any, Any, Any]


def add(a: Vec, b: Vec) -> Vec:
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def sub(a: Vec, b: Vec) -> Vec:
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def scale(s: Any, a: Vec) -> Vec:
    return (s * a[0], s * a[1], s * a[2])


def add_scaled(a: Vec, s: Any, b: Vec) -> Vec:
    """a + s b"""
    return (a[0] + s * b[0], a[1] + s * b[1], a[2] + s * b[2])


def cross(a: Vec, b: Vec) -> Vec:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def rotate(r: tuple, a: Vec) -> Vec:
    """R a for R given row-major as 9 components."""
    return (r[0] * a[0] + r[1] * a[1] + r[2] * a[2],
            r[3] * a[0] + r[4] * a[1] + r[5] * a[2],
            r[6] * a[0] + r[7] * a[1] + r[8] * a[2])


def rotate_t(r: tuple, a: Vec) -> Vec:
    """R^T a for R given row-major as 9 components."""
    return (r[0] * a[0] + r[3] * a[1] + r[6] * a[2],
            r[1] * a[0] + r[4] * a[1] + r[7] * a[2],
            r[2] * a[0] + r[5] * a[1] + r[8] * a[2])


def sym_mul(i6: tuple, a: Vec) -> Vec:
    """I a for a symmetric I given as (xx, yy, zz, xy, xz, yz)."""
    xx, yy, zz, xy, xz, yz = i6
    return (xx * a[0] + xy * a[1] + xz * a[2],
            xy * a[0] + yy * a[1] + yz * a[2],
            xz * a[0] + yz * a[1] + zz * a[2])
