"""The public entry points :func:`inverse_dynamics`, :func:`inverse_dynamics_batch` and
:func:`inverse_dynamics_jacobian`.

Two backends compute the same outputs (tests hold them to 1e-12 relative and the same status):

* ``backend="c"`` (default): the compiled C99 kernel (``kernel/stewart_kernel.c``) through the
  CPython extension ``stewart_core.kernel._kernel``.  If that module is missing or fails to load,
  :class:`stewart_core.kernel.KernelLoadError` names the file; there is no silent fallback.
* ``backend="python"``: the readable numpy reference (:func:`stewart_core.dynamics.assemble`).

This module only checks inputs, dispatches and shapes results; the physics lives in the kernel
and in the reference.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from . import kernel
from .dynamics import assemble, model_data
from .jacobian import COLS, ROWS, Jacobian, JacobianResult
from .params import PlatformParams
from .results import InputError, InverseDynamicsResult, Variant, first_sample
from .vocabulary import POSE_AXES as _POSE_NAMES

_ZERO3 = (0.0, 0.0, 0.0)
_kernel_model = kernel.model
_evaluate_result = kernel.evaluate_result
#: Samples per chunk of the Python reference's batch (bounds its temporaries).
BATCH_CHUNK = 2048


# ---------------------------------------------------------------------------------------------
# input checks (only on the error path of the C backend, always for the reference)


def _components(name: str, x: Any, size: int) -> tuple:
    try:
        out = tuple(float(e) for e in x)
    except TypeError:
        raise InputError(f"{name} (not a sequence of numbers)", float("nan")) from None
    if len(out) != size:
        raise ValueError(f"{name} must have {size} components, got {len(out)}")
    return out


def _single_inputs(pose, pose_dot, pose_ddot, f_ext, m_ext) -> tuple[tuple, ...]:
    """The five inputs as tuples of floats; raises InputError naming the first NaN/inf input."""
    inputs = (_components("pose", pose, 6), _components("pose_dot", pose_dot, 6),
              _components("pose_ddot", pose_ddot, 6), _components("f_ext", f_ext, 3),
              _components("m_ext", m_ext, 3))
    for label, vals in zip(("pose", "pose_dot", "pose_ddot", "f_ext", "m_ext"), inputs, strict=True):
        for j, x in enumerate(vals):
            if not math.isfinite(x):
                names = _POSE_NAMES if len(vals) == 6 else "xyz"
                raise InputError(f"{label}[{j}] ({names[j]})", x)
    return inputs


def _column(x: Any, n: int, name: str, width: int) -> np.ndarray:
    arr = np.asarray(x, dtype=float)
    if arr.shape == (width,):
        return arr
    if arr.shape != (n, width):
        raise ValueError(f"{name} must have shape ({n}, {width}) or ({width},), got {arr.shape}")
    return arr


def _batch_inputs(poses, pose_dots, pose_ddots, f_ext, m_ext) -> dict[str, np.ndarray]:
    poses = np.asarray(poses, dtype=float)
    if poses.ndim != 2 or poses.shape[1] != 6:
        raise ValueError(f"poses must have shape (N, 6), got {poses.shape}")
    n = poses.shape[0]
    return {"pose": np.ascontiguousarray(poses),
            "pose_dot": np.ascontiguousarray(np.broadcast_to(_column(pose_dots, n, "pose_dots", 6), (n, 6))),
            "pose_ddot": np.ascontiguousarray(np.broadcast_to(_column(pose_ddots, n, "pose_ddots", 6), (n, 6))),
            "f_ext": np.ascontiguousarray(_column(f_ext, n, "f_ext", 3)),
            "m_ext": np.ascontiguousarray(_column(m_ext, n, "m_ext", 3))}


def _raise_first_non_finite(cols: dict[str, np.ndarray]) -> None:
    """InputError naming the first NaN/inf input (lowest sample, then input order)."""
    first = None
    for label, arr in cols.items():
        bad = ~np.isfinite(arr if arr.ndim == 2 else arr[None])
        if bad.any():
            s, j = np.argwhere(bad)[0]
            s = int(s) if arr.ndim == 2 else 0
            if first is None or s < first[0]:
                first = (s, label, int(j), float((arr if arr.ndim == 2 else arr[None])[0 if arr.ndim == 1 else s, j]))
    if first is not None:
        s, label, j, value = first
        names = "xyz" if cols[label].shape[-1] == 3 else _POSE_NAMES
        raise InputError(f"{label}[{j}] ({names[j]})", value, s)


def _backend_error(backend: Any) -> ValueError:
    return ValueError(f"backend must be 'c' (the compiled kernel) or 'python' (the reference), got {backend!r}")


# ---------------------------------------------------------------------------------------------
# one pose


def inverse_dynamics(params: PlatformParams, pose, pose_dot, pose_ddot, f_ext=_ZERO3, m_ext=_ZERO3,
                     variant: Variant | str = Variant.FULL, backend: str = "c") -> InverseDynamicsResult:
    """Actuator forces and joint reactions for one pose (the FMU's per-step path).

    pose = (x, y, z, roll, pitch, yaw) [m, rad], pose_dot and pose_ddot its first and second time
    derivatives [m/s, rad/s; m/s^2, rad/s^2]; f_ext [N], m_ext [N m] act on the platform at its
    origin and are given in the platform frame.  Raises :class:`InputError` for NaN/inf inputs;
    stroke, singularity, conditioning and overflow problems are reported in ``status``.
    ``backend``: ``"c"`` (compiled kernel, default) or ``"python"`` (the reference).

    >>> from stewart_core import builtin_params
    >>> p = builtin_params("reference")
    >>> res = inverse_dynamics(p, p.home_pose, [0] * 6, [0] * 6)
    >>> bool(res.actuator_force_N.sum() > 0)   # holding the platform up against gravity
    True
    """
    if backend == "c":
        try:
            result = _evaluate_result(_kernel_model(params, variant), pose, pose_dot, pose_ddot, f_ext, m_ext)
        except (TypeError, ValueError):
            _single_inputs(pose, pose_dot, pose_ddot, f_ext, m_ext)  # raises the API's error for bad input
            raise
        if result is None:  # a NaN/inf input
            _single_inputs(pose, pose_dot, pose_ddot, f_ext, m_ext)  # raises InputError naming it
        return result
    if backend == "python":
        inputs = _single_inputs(pose, pose_dot, pose_ddot, f_ext, m_ext)
        md = model_data(params, Variant(variant))
        return first_sample(assemble(md, *(np.array(a)[None] for a in inputs)))
    raise _backend_error(backend)


# ---------------------------------------------------------------------------------------------
# N poses


def inverse_dynamics_batch(params: PlatformParams, poses, pose_dots, pose_ddots, f_ext=_ZERO3, m_ext=_ZERO3,
                           variant: Variant | str = Variant.FULL, chunk: int = BATCH_CHUNK,
                           backend: str = "c") -> InverseDynamicsResult:
    """:func:`inverse_dynamics` for N samples at once.

    poses, pose_dots, pose_ddots: (N, 6) (pose_dots, pose_ddots also (6,)); f_ext, m_ext: (N, 3)
    or (3,).  Every field of the result gains a leading axis N; ``status`` is an int array (N,).
    Raises :class:`InputError` naming the first non-finite input and its sample index.
    Bitwise identical to N calls of :func:`inverse_dynamics` with the same backend.  ``chunk``
    bounds the temporaries of the Python reference (samples per vectorized step).
    """
    if backend not in ("c", "python"):
        raise _backend_error(backend)
    cols = _batch_inputs(poses, pose_dots, pose_ddots, f_ext, m_ext)
    if backend == "c":
        model = kernel.model(params, variant)
        n = len(cols["pose"])
        block = kernel.new_result_block(n)
        first_bad = kernel.evaluate_batch(model, cols["pose"], cols["pose_dot"], cols["pose_ddot"], cols["f_ext"],
                                          cols["m_ext"], block)
        if first_bad >= 0:
            _raise_first_non_finite(cols)
        return kernel.batch_result(block)
    _raise_first_non_finite(cols)
    md = model_data(params, Variant(variant))
    n = len(cols["pose"])
    full = {k: np.broadcast_to(v, (n, v.shape[-1])) for k, v in cols.items()}
    parts = [assemble(md, *(full[k][start:start + chunk] for k in ("pose", "pose_dot", "pose_ddot", "f_ext",
                                                                    "m_ext")))
             for start in range(0, max(n, 1), max(int(chunk), 1))]
    return InverseDynamicsResult(*(np.concatenate([p[f] for p in parts]) for f in range(len(parts[0]))))


# ---------------------------------------------------------------------------------------------
# one pose and its Jacobian


def inverse_dynamics_jacobian(params: PlatformParams, pose, pose_dot, pose_ddot, f_ext=_ZERO3, m_ext=_ZERO3,
                              variant: Variant | str = Variant.FULL) -> JacobianResult:
    """:func:`inverse_dynamics` (backend "c") and the exact Jacobian of every real output w.r.t.
    the 24 inputs, from the kernel's ``sk_evaluate_jacobian`` (forward mode, not differences).

    Returns ``JacobianResult(result, jacobian)``: ``result`` is bitwise what
    :func:`inverse_dynamics` returns; ``jacobian.matrix`` is (79, 24), rows
    :data:`stewart_core.jacobian.ROWS` (the result's real fields flattened: ``actuator_force_N[1]``
    ... ``jacobian_cond``), columns :data:`stewart_core.jacobian.COLS` (``pose.x`` ... ``m_ext.z``),
    each entry in the row's SI unit over the column's (N/m, N/rad, N s/m, kg, 1/m, ...); use
    ``jacobian.entry(row, col)`` or ``jacobian.block(field, input_group)``.  Entries outside an
    output's dependencies are exactly 0.0; rows of non-finite outputs (the forces at a degenerate
    leg) are NaN; check ``result.status`` before using the derivative (as the result itself).
    Raises :class:`InputError` for NaN/inf inputs and ValueError for a wrong number of components.

    >>> from stewart_core import builtin_params
    >>> p = builtin_params("reference")
    >>> res, jac = inverse_dynamics_jacobian(p, p.home_pose, [0] * 6, [0] * 6)
    >>> jac.matrix.shape, jac.entry("leg_length_m[1]", "pose_dot.x")
    ((79, 24), 0.0)
    """
    matrix = np.empty((len(ROWS), len(COLS)))
    try:
        result = kernel.evaluate_jacobian_result(_kernel_model(params, variant), pose, pose_dot, pose_ddot, f_ext,
                                                 m_ext, matrix)
    except (TypeError, ValueError):
        _single_inputs(pose, pose_dot, pose_ddot, f_ext, m_ext)  # raises the API's error for bad input
        raise
    if result is None:  # a NaN/inf input
        _single_inputs(pose, pose_dot, pose_ddot, f_ext, m_ext)  # raises InputError naming it
    return JacobianResult(result, Jacobian(matrix))


__all__ = ["BATCH_CHUNK", "inverse_dynamics", "inverse_dynamics_batch", "inverse_dynamics_jacobian"]
