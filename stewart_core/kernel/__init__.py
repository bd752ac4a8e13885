"""The compiled C99 kernel of stewart_core and its Python binding.

Files (all shipped in the wheel and the sdist):

* ``stewart_kernel.h`` / ``stewart_kernel.c``: the kernel (libm only, no Python, no allocation);
  the native FMU compiles the same files;
* ``sk_params.c``: parameter validation with the messages of :func:`stewart_core.make_params`;
* ``sk_param_layout.h``: the flat parameter layout, generated from PARAM_SPECS by
  ``python -m stewart_core.kernel.layout``;
* ``_kernelmodule.c``: the CPython extension ``stewart_core.kernel._kernel``, built by
  ``pip install`` (setup.py).

Why a hand-written CPython extension built by setuptools: it is the only mechanism that needs
nothing beyond gcc and setuptools at build time and nothing at all at run time, and it is the
fastest at the call boundary: one C call reads the Python floats (or any float64 buffer), runs
sk_evaluate straight into a fresh numpy block and returns the result tuple of views into it, with
no ctypes/cffi argument marshalling and no numpy C API (numpy is not a build dependency: the
block comes from numpy.empty and is written through the buffer protocol).  ctypes or cffi cost
several microseconds per call in argument conversion alone, more than the kernel itself.

If the compiled module is missing or fails to load, the first use of the C backend raises
:class:`KernelLoadError` naming the file (``import stewart_core`` still works, and
``backend="python"`` selects the reference explicitly); there is no silent fallback.
"""

from __future__ import annotations

import re
import sysconfig
from functools import lru_cache
from pathlib import Path

import numpy as np

from ..params import PARAM_SPECS, ParameterError, PlatformParams, flatten_params
from ..results import VARIANT_CODES, InverseDynamicsResult, Variant

KERNEL_DIR = Path(__file__).resolve().parent
#: Where the compiled extension is expected (its name carries the interpreter's ABI tag).
EXTENSION_PATH = KERNEL_DIR / ("_kernel" + (sysconfig.get_config_var("EXT_SUFFIX") or ".so"))
#: sizeof(sk_result) / sizeof(double): one result is a row of this many float64.
RESULT_DOUBLES = 80
_STATUS_INT32 = 2 * 79  # sk_result.status: the int32 after the 79 doubles

try:
    from . import _kernel
except ImportError as exc:  # missing, built for another Python, or a broken build
    _kernel = None
    _LOAD_ERROR: ImportError | None = exc
else:
    _LOAD_ERROR = None


class KernelLoadError(ImportError):
    """The compiled kernel (``stewart_core/kernel/_kernel*.so``/``.pyd``) is missing or fails to load."""


def load():
    """The extension module; raises :class:`KernelLoadError` naming the file if it is unavailable."""
    if _kernel is None:
        raise KernelLoadError(
            f"the compiled stewart_core kernel {EXTENSION_PATH} is missing or failed to load ({_LOAD_ERROR}). "
            "Build it with `python -m pip install -e .` (needs a C compiler, e.g. gcc), "
            "or pass backend='python' to use the Python reference explicitly.") from _LOAD_ERROR
    return _kernel


class KernelParameterError(ParameterError):
    """The C validation (sk_params.c) rejected a parameter set; the message is the kernel's."""

    def __init__(self, message: str):
        m = re.match(r"invalid parameter (\S+) = (.*?): (.*)$", message)
        self.field, self.value = (m.group(1), m.group(2)) if m else ("?", None)
        ValueError.__init__(self, message)


@lru_cache(maxsize=128)
def model(params: PlatformParams, variant: Variant | str):
    """The kernel's sk_model for (params, variant), built once (C validation included)."""
    mod = load()
    code = VARIANT_CODES[Variant(variant)]
    flat = flatten_params(params)
    try:
        return mod.Model(tuple(flat[s.name] for s in PARAM_SPECS), code)
    except ValueError as exc:
        raise KernelParameterError(str(exc)) from None


def validate(flat_values) -> tuple[int, str]:
    """sk_params_validate on 174 values in PARAM_SPECS order: (-1, "") or (index, message)."""
    return load().validate(tuple(float(x) for x in flat_values))


def _unavailable(*_args, **_kwargs):
    load()


if _kernel is not None:
    _kernel.bind_result(np.empty, InverseDynamicsResult)
#: evaluate_result(model, pose, pose_dot, pose_ddot, f_ext, m_ext) -> InverseDynamicsResult, or None
#: for a NaN/inf input: the single-pose path in one C call (block, sk_evaluate, views, result).
evaluate_result = _kernel.evaluate_result if _kernel is not None else _unavailable
#: evaluate(model, pose, pose_dot, pose_ddot, f_ext, m_ext, block) -> status: one sk_result into block.
evaluate = _kernel.evaluate if _kernel is not None else _unavailable
#: evaluate_batch(model, poses, pose_dots, pose_ddots, f_ext, m_ext, block) -> first invalid sample or -1.
evaluate_batch = _kernel.evaluate_batch if _kernel is not None else _unavailable
_empty = np.empty


def new_result_block(n: int | None = None) -> np.ndarray:
    """Uninitialized float64 storage for one sk_result (n=None) or n of them, (n, RESULT_DOUBLES)."""
    return _empty(RESULT_DOUBLES) if n is None else _empty((n, RESULT_DOUBLES))


def single_result(block: np.ndarray, status: int) -> InverseDynamicsResult:
    """Views into one sk_result (the field order of stewart_kernel.h)."""
    vectors = block[24:78].reshape(3, 6, 3)
    return InverseDynamicsResult(block[0:6], block[6:12], block[12:18], block[18:24], vectors[0], vectors[1],
                                 vectors[2], block.item(78), status)


def batch_result(block: np.ndarray) -> InverseDynamicsResult:
    """Views into n sk_results, (n, 80): each field gains the leading axis n."""
    n = len(block)
    vectors = block[:, 24:78].reshape(n, 3, 6, 3)
    return InverseDynamicsResult(block[:, 0:6], block[:, 6:12], block[:, 12:18], block[:, 18:24], vectors[:, 0],
                                 vectors[:, 1], vectors[:, 2], block[:, 78],
                                 block.view(np.int32)[:, _STATUS_INT32].copy())


def version() -> str:
    return load().version()


__all__ = ["EXTENSION_PATH", "RESULT_DOUBLES", "KernelLoadError", "KernelParameterError", "batch_result",
           "evaluate", "evaluate_batch", "evaluate_result", "load", "model", "new_result_block", "single_result",
           "validate", "version"]
