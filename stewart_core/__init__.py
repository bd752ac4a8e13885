"""stewart_core: inverse kinematics and Newton-Euler inverse dynamics of 6-UPS Stewart platforms.

Implements S. Pedrammehr, M. Mahboubkhah, "Inverse Kinematic and Dynamic Analysis of Stewart
Mechanism" (eqs 1-38), with the corrections listed in ``shared/reference/model-notes.md``.

Public API (stable; the FMU and the runner build on it):

* parameters: :class:`PlatformParams`, :func:`builtin_params`, :func:`load_params`,
  :func:`save_params`, :func:`flatten_params`, :func:`unflatten_params`, :data:`PARAM_SPECS`,
  :class:`ParameterError`;
* one pose: :func:`inverse_dynamics`; N poses: :func:`inverse_dynamics_batch`;
* :class:`Variant` (model variants), :class:`Status` (per-sample flags), :class:`InputError`.
"""

from .dynamics import (
    JACOBIAN_MAX_COND,
    UJOINT_MIN_SIN,
    InputError,
    InverseDynamicsResult,
    Status,
    Variant,
    inverse_dynamics,
    inverse_dynamics_batch,
)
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

__version__ = "0.1.0"

__all__ = [
    "BUILTIN_PLATFORMS", "JACOBIAN_MAX_COND", "N_LEGS", "PARAM_SPECS", "UJOINT_MIN_SIN", "InputError",
    "InverseDynamicsResult", "LegPart", "ParamSpec", "ParameterError", "PlatformParams", "Status", "Variant",
    "builtin_params", "flatten_params", "inverse_dynamics", "inverse_dynamics_batch", "leg_vectors",
    "load_params", "make_params", "rotation_matrix", "save_params", "unflatten_params",
]
