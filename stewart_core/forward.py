"""Forward dynamics of the same model: the pose accelerations from the actuator forces.

The inverse dynamics (:func:`stewart_core.inverse_dynamics`, eqs 1-38) is affine in the accelerations:

    F = M(q) q'' + h(q, q', f_ext, m_ext)

with q the pose (x, y, z, roll, pitch, yaw) [m, rad], q' = pose_dot and q'' = pose_ddot its plain time
derivatives (Euler-angle rates, not the angular velocity), F the six actuator forces [N] (positive
extends the leg).  Every term that carries q'' (the accelerations of the platform and of the leg parts)
is linear in it; gravity, the velocity terms, friction and the external wrench make up h.  So

* :func:`mass_matrix` returns M [kg for the columns x, y, z; kg m for roll, pitch, yaw] and h [N];
* :func:`forward_dynamics` solves M q'' = F - h for q'' [m/s^2, rad/s^2]; for F = ID(q, q', q'') it
  returns q'' up to rounding times the condition number.

M is not symmetric in these coordinates: F are forces along the legs, q'' accelerations of the pose.
The symmetric (and, for a physically consistent model, positive definite) mass matrix of the
Lagrangian in pose coordinates is J_l^T M, with J_l = d(leg lengths)/dq (the kinetic energy is
q'^T J_l^T M q' / 2; the actuators' power is F . l' = q'^T J_l^T F).

Two backends, as for the inverse dynamics:

* ``backend="c"``: the kernel's ``sk_forward_dynamics`` (``kernel/sk_forward.c``): h is one evaluation
  at q'' = 0, M the pose_ddot columns of the exact Jacobian (``kernel/sk_jacobian.c``);
* ``backend="python"``: the numpy reference, independently: h is :func:`~stewart_core.dynamics.assemble`
  at q'' = 0 and M the complex step of it, Im F(q, q', i e_k) = M e_k (exact for an affine map, no step
  size error), solved with numpy's LU (LAPACK gesv).

Status (bit flags): the inverse dynamics' flags at (q, q', 0) (:class:`~stewart_core.Status`) plus
:data:`MASS_MATRIX_SINGULAR` (32) when the 1-norm condition number of M diag(1, 1, 1, 1/L_c, 1/L_c, 1/L_c)
(every entry in kg; L_c = ``params.characteristic_length_m``) exceeds :data:`MASS_MATRIX_MAX_COND`
or M is singular (e.g. pitch = +-90 deg: the Euler-angle rates do not determine the angular velocity).
A degenerate leg (the inverse's forces are NaN) makes M, h and q'' NaN too.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from . import kernel
from .api import _backend_error, _column, _components, _raise_first_non_finite
from .dynamics import ModelData, assemble, model_data
from .params import PlatformParams
from .results import InputError, Status, Variant
from .vocabulary import MASS_MATRIX_FLAG, MASS_MATRIX_MAX_COND, POSE_AXES

#: The forward dynamics' status bit: singular or ill-conditioned mass matrix (vocabulary.MASS_MATRIX_FLAG).
MASS_MATRIX_SINGULAR = MASS_MATRIX_FLAG.bit
_ZERO3 = (0.0, 0.0, 0.0)
#: Samples per vectorized step of the Python reference (each is 7 evaluations).
_CHUNK = 256


class ForwardDynamicsResult(NamedTuple):
    """What :func:`forward_dynamics` returns (shapes for one pose; the batch adds a leading axis N).

    * ``pose_ddot`` (6,): q'', x'' y'' z'' [m/s^2] and roll'' pitch'' yaw'' [rad/s^2] (NaN from
      :func:`mass_matrix`, which solves nothing);
    * ``mass_matrix`` (6, 6): M[i, k] = d actuator_force_N[i] / d pose_ddot[k], kg (k = x, y, z) and
      kg m (k = roll, pitch, yaw);
    * ``bias_force_N`` (6,): h, the actuator forces at pose_ddot = 0 [N];
    * ``mass_matrix_cond``: 1-norm condition number of M diag(1, 1, 1, 1/L_c, 1/L_c, 1/L_c) (+inf if singular);
    * ``status``: the inverse dynamics' flags at (q, q', 0) | :data:`MASS_MATRIX_SINGULAR`.
    """

    pose_ddot: np.ndarray
    mass_matrix: np.ndarray
    bias_force_N: np.ndarray
    mass_matrix_cond: Any
    status: Any


# ---------------------------------------------------------------------------------------------
# the Python reference (numpy, independent of the kernel)


def reference_mass_matrix_bias(md: ModelData, pose, pose_dot, f_ext, m_ext):
    """M (N, 6, 6), h (N, 6) and the inverse's status (N,) for N samples ((N, 6), (N, 6), (N, 3), (N, 3)).

    h = F(q, q', 0) from :func:`~stewart_core.dynamics.assemble`; M e_k = Im F(q, q', i e_k): F is affine in
    q'' through every step of the model (no product of two accelerations), so the complex step is exact
    for any step, here 1, without the cancellation of F(e_k) - F(0)."""
    n = len(pose)
    base = assemble(md, pose, pose_dot, np.zeros((n, 6)), f_ext, m_ext)
    six = [np.repeat(np.asarray(a, dtype=float), 6, axis=0) for a in (pose, pose_dot, f_ext, m_ext)]
    unit = np.tile(1j * np.eye(6), (n, 1))                     # sample 6 s + k: pose_ddot = i e_k
    step = assemble(md, six[0], six[1], unit, six[2], six[3])
    M = np.ascontiguousarray(step.actuator_force_N.imag.reshape(n, 6, 6).transpose(0, 2, 1))
    return M, np.asarray(base.actuator_force_N, dtype=float), np.asarray(base.status)


def reference_forward(md: ModelData, pose, pose_dot, force, f_ext, m_ext) -> ForwardDynamicsResult:
    """The python backend for N samples (``force`` (N, 6) or None for M and h only): the status rules
    of ``kernel/sk_forward.c`` on :func:`reference_mass_matrix_bias`."""
    M, h, status = reference_mass_matrix_bias(md, pose, pose_dot, f_ext, m_ext)
    n = len(pose)
    scale = np.array([1.0, 1.0, 1.0] + [1.0 / md.l_c] * 3)   # M D: every entry in kg
    out = ForwardDynamicsResult(np.full((n, 6), np.nan), np.full((n, 6, 6), np.nan), np.full((n, 6), np.nan),
                                np.full(n, np.nan), status.astype(np.int32))
    for s in range(n):
        if status[s] & Status.INVALID_INPUT or (force is not None and not np.isfinite(force[s]).all()):
            out.status[s] = Status.INVALID_INPUT
            continue
        if not np.isfinite(h[s]).all():      # a degenerate leg or an overflow: the inverse's status says why
            continue
        out.bias_force_N[s] = h[s]
        if not np.isfinite(M[s]).all():
            out.status[s] |= Status.NON_FINITE
            continue
        out.mass_matrix[s] = M[s]
        scaled = M[s] * scale
        try:
            inverse = np.linalg.inv(scaled)
        except np.linalg.LinAlgError:
            cond = math.inf
        else:
            cond = float(np.linalg.norm(scaled, 1) * np.linalg.norm(inverse, 1))
            cond = cond if cond <= np.finfo(float).max else math.inf
        out.mass_matrix_cond[s] = cond
        if not cond <= MASS_MATRIX_MAX_COND:
            out.status[s] |= MASS_MATRIX_SINGULAR
        if force is not None and math.isfinite(cond):
            with np.errstate(all="ignore"):
                out.pose_ddot[s] = np.linalg.solve(scaled, force[s] - h[s]) * scale
            if not np.isfinite(out.pose_ddot[s]).all():
                out.status[s] |= Status.NON_FINITE
    return out


def _reference_batch(params, variant, cols: dict[str, np.ndarray], force) -> ForwardDynamicsResult:
    md = model_data(params, Variant(variant))
    n = len(cols["pose"])
    full = {k: np.broadcast_to(v, (n, v.shape[-1])) for k, v in cols.items()}
    parts = [reference_forward(md, *(full[k][a:a + _CHUNK] for k in ("pose", "pose_dot")),
                               None if force is None else full["actuator_force"][a:a + _CHUNK],
                               *(full[k][a:a + _CHUNK] for k in ("f_ext", "m_ext")))
             for a in range(0, max(n, 1), _CHUNK)]
    return ForwardDynamicsResult(*(np.concatenate([p[f] for p in parts]) for f in range(len(parts[0]))))


# ---------------------------------------------------------------------------------------------
# the kernel's result block (sk_forward_result)

#: sk_forward_result's fields (offset in bytes) as this module reads them; the compiled extension's
#: FORWARD_OFFSETS and FORWARD_BYTES must agree (checked at the first call).
_OFFSETS = (0, 48, 336, 384, 392)
_DOUBLES = 50


def _c_module():
    mod = kernel.load()
    if tuple(getattr(mod, "FORWARD_OFFSETS", ())) != _OFFSETS or getattr(mod, "FORWARD_BYTES", 0) != 8 * _DOUBLES:
        raise kernel.KernelLoadError(f"the compiled kernel {kernel.EXTENSION_PATH} has no sk_forward_result of the "
                                     "layout stewart_core.forward reads: rebuild it (`python -m pip install -e .`)")
    return mod


def _from_block(block: np.ndarray, lead: tuple) -> ForwardDynamicsResult:
    status = block.view(np.int32)[..., _OFFSETS[4] // 4].copy()
    cond = block[..., 48].copy()
    if not lead:
        status, cond = int(status), float(cond)
    return ForwardDynamicsResult(block[..., 0:6], block[..., 6:42].reshape(lead + (6, 6)), block[..., 42:48],
                                 cond, status)


# ---------------------------------------------------------------------------------------------
# input checks


def _single_inputs(pose, pose_dot, force, f_ext, m_ext) -> dict[str, tuple]:
    """The inputs as tuples of floats (``force`` None: left out); InputError naming the first NaN/inf."""
    inputs = {"pose": _components("pose", pose, 6), "pose_dot": _components("pose_dot", pose_dot, 6)}
    if force is not None:
        inputs["actuator_force"] = _components("actuator_force", force, 6)
    inputs.update(f_ext=_components("f_ext", f_ext, 3), m_ext=_components("m_ext", m_ext, 3))
    for label, vals in inputs.items():
        for j, x in enumerate(vals):
            if not math.isfinite(x):
                names = POSE_AXES if label in ("pose", "pose_dot") else "xyz" if len(vals) == 3 else "123456"
                raise InputError(f"{label}[{j}] ({names[j]})", x)
    return inputs


def _batch_inputs(poses, pose_dots, forces, f_ext, m_ext) -> dict[str, np.ndarray]:
    poses = np.asarray(poses, dtype=float)
    if poses.ndim != 2 or poses.shape[1] != 6:
        raise ValueError(f"poses must have shape (N, 6), got {poses.shape}")
    n = poses.shape[0]
    cols = {"pose": np.ascontiguousarray(poses),
            "pose_dot": np.ascontiguousarray(np.broadcast_to(_column(pose_dots, n, "pose_dots", 6), (n, 6)))}
    if forces is not None:
        forces = np.asarray(forces, dtype=float)
        if forces.shape != (n, 6):
            raise ValueError(f"actuator_forces must have shape ({n}, 6), got {forces.shape}")
        cols["actuator_force"] = np.ascontiguousarray(forces)
    cols["f_ext"] = np.ascontiguousarray(_column(f_ext, n, "f_ext", 3))
    cols["m_ext"] = np.ascontiguousarray(_column(m_ext, n, "m_ext", 3))
    return cols


# ---------------------------------------------------------------------------------------------
# the API


def _single(params, pose, pose_dot, force, f_ext, m_ext, variant, backend) -> ForwardDynamicsResult:
    if backend == "c":
        mod = _c_module()
        block = np.empty(_DOUBLES)
        try:
            status = mod.forward(kernel.model(params, variant), pose, pose_dot, force, f_ext, m_ext, block)
        except (TypeError, ValueError):
            _single_inputs(pose, pose_dot, force, f_ext, m_ext)  # raises the API's error for bad input
            raise
        if status & Status.INVALID_INPUT:
            _single_inputs(pose, pose_dot, force, f_ext, m_ext)  # raises InputError naming it
        return _from_block(block, ())
    if backend == "python":
        inputs = _single_inputs(pose, pose_dot, force, f_ext, m_ext)
        md = model_data(params, Variant(variant))
        r = reference_forward(md, *(np.array(inputs[k])[None] for k in ("pose", "pose_dot")),
                              None if force is None else np.array(inputs["actuator_force"])[None],
                              *(np.array(inputs[k])[None] for k in ("f_ext", "m_ext")))
        return ForwardDynamicsResult(r.pose_ddot[0], r.mass_matrix[0], r.bias_force_N[0],
                                     float(r.mass_matrix_cond[0]), int(r.status[0]))
    raise _backend_error(backend)


def _batch(params, poses, pose_dots, forces, f_ext, m_ext, variant, backend) -> ForwardDynamicsResult:
    if backend not in ("c", "python"):
        raise _backend_error(backend)
    cols = _batch_inputs(poses, pose_dots, forces, f_ext, m_ext)
    if backend == "python":
        _raise_first_non_finite(cols)
        return _reference_batch(params, variant, cols, forces)
    mod = _c_module()
    n = len(cols["pose"])
    block = np.empty((n, _DOUBLES))
    first_bad = mod.forward_batch(kernel.model(params, variant), cols["pose"], cols["pose_dot"],
                                  cols.get("actuator_force"), cols["f_ext"], cols["m_ext"], block)
    if first_bad >= 0:
        _raise_first_non_finite(cols)
    return _from_block(block, (n,))


def forward_dynamics(params: PlatformParams, pose, pose_dot, actuator_force, f_ext=_ZERO3, m_ext=_ZERO3,
                     variant: Variant | str = Variant.FULL, backend: str = "c") -> ForwardDynamicsResult:
    """pose_ddot from the actuator forces at one state: solves M(q) q'' = F - h(q, q', f_ext, m_ext).

    pose = (x, y, z, roll, pitch, yaw) [m, rad], pose_dot its time derivative [m/s, rad/s] (Euler-angle
    rates); actuator_force (6,) [N], positive extends the leg; f_ext [N], m_ext [N m] on the platform at
    its origin, in the platform frame (as for :func:`~stewart_core.inverse_dynamics`).  Returns
    :class:`ForwardDynamicsResult`: ``pose_ddot`` [m/s^2, rad/s^2] and the M, h it came from (for an
    energy balance: the actuators' power F . l' with l' = J_l q' the leg rates).  ``status``: the
    inverse's flags at (q, q', 0) | :data:`MASS_MATRIX_SINGULAR`.  Raises :class:`~stewart_core.InputError` for NaN/inf
    inputs, ValueError for a wrong number of components.

    >>> import stewart_core as sc
    >>> p = sc.builtin_params("reference")
    >>> hold = sc.inverse_dynamics(p, p.home_pose, [0] * 6, [0] * 6).actuator_force_N
    >>> r = sc.forward_dynamics(p, p.home_pose, [0] * 6, hold)   # the forces that hold it: at rest
    >>> bool(abs(r.pose_ddot).max() < 1e-9), r.status
    (True, 0)
    """
    return _single(params, pose, pose_dot, actuator_force, f_ext, m_ext, variant, backend)


def forward_dynamics_batch(params: PlatformParams, poses, pose_dots, actuator_forces, f_ext=_ZERO3, m_ext=_ZERO3,
                           variant: Variant | str = Variant.FULL, backend: str = "c") -> ForwardDynamicsResult:
    """:func:`forward_dynamics` for N samples: poses, actuator_forces (N, 6), pose_dots (N, 6) or (6,),
    f_ext, m_ext (N, 3) or (3,).  Every field gains a leading axis N; with the C backend bitwise identical
    to N single calls (the python backend to rounding: numpy's matmul rounds by the number of rows).
    Raises InputError naming the first NaN/inf input and its sample."""
    return _batch(params, poses, pose_dots, actuator_forces, f_ext, m_ext, variant, backend)


def mass_matrix(params: PlatformParams, pose, pose_dot, f_ext=_ZERO3, m_ext=_ZERO3,
                variant: Variant | str = Variant.FULL, backend: str = "c") -> ForwardDynamicsResult:
    """M and h of F = M q'' + h at one state, without a solve for q'' (``pose_ddot`` is NaN):
    ``r = mass_matrix(...)``; ``M, h = r.mass_matrix, r.bias_force_N`` (units in
    :class:`ForwardDynamicsResult`); ``r.mass_matrix_cond`` and ``r.status`` as for
    :func:`forward_dynamics`.  ``inverse_dynamics(q, q', q'').actuator_force_N == M @ q'' + h`` up to
    rounding."""
    return _single(params, pose, pose_dot, None, f_ext, m_ext, variant, backend)


def mass_matrix_batch(params: PlatformParams, poses, pose_dots, f_ext=_ZERO3, m_ext=_ZERO3,
                      variant: Variant | str = Variant.FULL, backend: str = "c") -> ForwardDynamicsResult:
    """:func:`mass_matrix` for N samples (shapes as :func:`forward_dynamics_batch`)."""
    return _batch(params, poses, pose_dots, None, f_ext, m_ext, variant, backend)


__all__ = ["MASS_MATRIX_MAX_COND", "MASS_MATRIX_SINGULAR", "ForwardDynamicsResult", "forward_dynamics",
           "forward_dynamics_batch", "mass_matrix", "mass_matrix_batch",
           "reference_forward", "reference_mass_matrix_bias"]
