"""stewart_core: inverse kinematics and Newton-Euler inverse dynamics of 6-UPS Stewart platforms.

Implements S. Pedrammehr, M. Mahboubkhah, "Inverse Kinematic and Dynamic Analysis of Stewart
Mechanism" (eqs 1-38), with the corrections listed in ``docs/model.md``.

Public API (stable; the FMU and the runner build on it):

* parameters: :class:`PlatformParams`, :func:`builtin_params`, :func:`load_params`,
  :func:`save_params`, :func:`flatten_params`, :func:`unflatten_params`, :data:`PARAM_SPECS`,
  :class:`ParameterError`;
* one pose: :func:`inverse_dynamics`; N poses: :func:`inverse_dynamics_batch`, each with
  ``backend="c"`` (the compiled C99 kernel in ``kernel/``, default) or ``backend="python"`` (the
  readable numpy reference in ``kinematics.py`` and ``dynamics.py``); one pose with the exact
  Jacobian of its outputs w.r.t. the 24 inputs: :func:`inverse_dynamics_jacobian` (the kernel's
  forward-mode derivatives; rows and columns named in :mod:`stewart_core.jacobian`);
* the forward dynamics of the same model, F = M(q) q'' + h solved for q'' = pose_ddot:
  :func:`forward_dynamics`, :func:`forward_dynamics_batch`, and M, h themselves: :func:`mass_matrix`,
  :func:`mass_matrix_batch` (:mod:`stewart_core.forward`; the same two backends);
* :class:`Variant` (model variants), :class:`Status` (per-sample flags), :class:`InputError`;
* :mod:`stewart_core.vocabulary`: pose axis names and units, status flags with their texts, variants
  with their codes and descriptions, thresholds (the one place each is stated).
"""

from . import vocabulary
from .api import inverse_dynamics, inverse_dynamics_batch, inverse_dynamics_jacobian
from .forward import (
    MASS_MATRIX_SINGULAR,
    ForwardDynamicsResult,
    forward_dynamics,
    forward_dynamics_batch,
    mass_matrix,
    mass_matrix_batch,
)
from .jacobian import Jacobian, JacobianResult
from .kernel import KernelLoadError
from .kinematics import leg_vectors, rotation_matrix
from .params import (
    BUILTIN_PLATFORMS,
    N_LEGS,
    PARAM_SPECS,
    LegPart,
    ParameterError,
    ParamSpec,
    PlatformParams,
    builtin_params,
    flatten_params,
    load_params,
    make_params,
    save_params,
    unflatten_params,
)
from .results import (
    JACOBIAN_MAX_COND,
    UJOINT_DEGENERATE_SIN,
    UJOINT_MIN_SIN,
    InputError,
    InverseDynamicsResult,
    Status,
    Variant,
)

__version__ = "0.1.0"

__all__ = [
    "BUILTIN_PLATFORMS", "JACOBIAN_MAX_COND", "MASS_MATRIX_SINGULAR", "N_LEGS", "PARAM_SPECS",
    "UJOINT_DEGENERATE_SIN", "UJOINT_MIN_SIN", "ForwardDynamicsResult", "InputError", "InverseDynamicsResult",
    "Jacobian", "JacobianResult", "KernelLoadError", "LegPart", "ParamSpec", "ParameterError", "PlatformParams",
    "Status", "Variant", "builtin_params", "flatten_params", "forward_dynamics", "forward_dynamics_batch",
    "inverse_dynamics", "inverse_dynamics_batch", "inverse_dynamics_jacobian", "leg_vectors", "load_params",
    "make_params", "mass_matrix", "mass_matrix_batch", "rotation_matrix", "save_params", "unflatten_params",
    "vocabulary",
]
