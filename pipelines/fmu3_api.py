"""The FMI 3.0 side of :class:`~pipelines.fmu_session.FmuSession`: the same session over fmpy's FMU3Slave.

The FMI 3.0 StewartPlatform FMU has the inputs and the per-leg outputs as arrays (``pose[6]`` ..
``m_ext[3]``, ``actuator_force[6]`` .. ``joint_force[6,3]``, :mod:`fmu.fmi3_interface`), the
parameters as scalars.  The runner's rows are the FMI 2.0 scalars (``INPUT_NAMES``, ``OUTPUT_NAMES``),
which are those arrays' elements in order, so one ``fmi3SetFloat64`` of the five input arrays and
one ``fmi3GetFloat64`` of the seven output variables move a whole row, through the same numpy
buffers.  :class:`Fmi3Calls` gives the session's hot loop the raw C functions with the FMI 2.0
call shapes (``set_real(comp, vr, n, ptr)``, ``do_step(comp, t, h, flag)``, ...), so the loop and
everything it records are the same for both FMI versions.
"""

from __future__ import annotations

import ctypes
import functools
from collections.abc import Sequence
from typing import Any

from .errors import FmuError


def is_fmi3(md: Any) -> bool:
    return str(md.fmiVersion).startswith("3")


@functools.cache
def _table() -> tuple:
    """The interface table's FMI 3.0 variables (built once per process: the table does not change)."""
    from fmu.fmi3_interface import variables3

    return variables3()


def element_names(md: Any) -> dict[str, tuple[int, int]]:
    """Scalar name (``pose.x``, ``joint_force[2].y``, ``platform.mass``) -> (value reference of its
    FMI 3.0 variable, element index), for the FMU's variables as the interface table lays them out
    (:func:`fmu.fmi3_interface.variables3`): an FMU whose arrays differ from the table's (another
    model, an older build) maps nothing of what differs."""
    declared = {v.name: v for v in md.modelVariables}
    out: dict[str, tuple[int, int]] = {}
    for v in _table():
        d = declared.get(v.name)
        if d is None or d.valueReference != v.value_reference:
            continue
        dims = tuple(int(x.start) for x in (d.dimensions or ()))
        if dims != v.dims:
            continue
        for k, e in enumerate(v.elements):
            out[e.name] = (v.value_reference, k)
    return out


def array_layout(md: Any, names: Sequence[str]) -> tuple[list[int], int]:
    """The FMI 3.0 variables whose elements, in order, are exactly ``names`` (a row of the runner):
    their value references and the number of elements.  Raises :class:`FmuError` otherwise."""
    elements = element_names(md)
    sizes = {v.valueReference: 1 for v in md.modelVariables}
    for v in md.modelVariables:
        if v.dimensions:
            n = 1
            for d in v.dimensions:
                n *= int(d.start)
            sizes[v.valueReference] = n
    vrs: list[int] = []
    i = 0
    while i < len(names):
        vr, k = elements.get(names[i], (None, None))
        if vr is None or k != 0 or i + sizes[vr] > len(names):
            raise FmuError(f"{names[i]} is not the first element of an FMI 3.0 variable of this FMU")
        if [elements.get(n) for n in names[i:i + sizes[vr]]] != [(vr, j) for j in range(sizes[vr])]:
            raise FmuError(f"the elements of the FMI 3.0 variable with value reference {vr} are not {names[i]}, ...")
        vrs.append(vr)
        i += sizes[vr]
    return vrs, len(names)


class Fmi3Calls:
    """The raw fmi3 functions of an instantiated FMU3Slave in the FMI 2.0 shapes the session's step
    loop calls, bound to the arrays of one row (``n`` in a call is the number of elements)."""

    def __init__(self, slave: Any, in_vrs: list[int], out_vrs: list[int], status_vr: int):
        dll = slave.dll
        vr_t = ctypes.c_uint32
        in3, out3 = (vr_t * len(in_vrs))(*in_vrs), (vr_t * len(out_vrs))(*out_vrs)
        st3 = (vr_t * 1)(status_vr)
        n_in3, n_out3 = len(in_vrs), len(out_vrs)
        set_f64, get_f64, get_i32, do_step3 = dll.fmi3SetFloat64, dll.fmi3GetFloat64, dll.fmi3GetInt32, dll.fmi3DoStep
        event, terminate, early, last = ctypes.c_bool(), ctypes.c_bool(), ctypes.c_bool(), ctypes.c_double()
        refs = (ctypes.byref(event), ctypes.byref(terminate), ctypes.byref(early), ctypes.byref(last))
        self.in_vr, self.out_vr, self.status_vr = in3, out3, st3
        self.set_real = lambda comp, _vr, n, ptr: set_f64(comp, in3, n_in3, ptr, n)
        self.get_real = lambda comp, _vr, n, ptr: get_f64(comp, out3, n_out3, ptr, n)
        self.get_integer = lambda comp, _vr, n, buf: get_i32(comp, st3, 1, buf, n)
        self.do_step = lambda comp, t, h, flag: do_step3(comp, t, h, bool(flag), *refs)
        self.reset = dll.fmi3Reset


def new_slave(md: Any, unzip_dir: str) -> Any:
    from fmpy.fmi3 import FMU3Slave

    return FMU3Slave(guid=md.guid, unzipDirectory=unzip_dir, modelIdentifier=md.coSimulation.modelIdentifier,
                     instanceName="stewart")


def logger(keep: Any, current_step: Any) -> Any:
    """An fmi3 log-message callback that passes (step, text) to ``keep``, like the session's FMI 2.0
    logger (``keep`` looks the session's message list up at each call: take_messages replaces it)."""
    def log(_env, _status, _category, message):
        keep((current_step(), message.decode("utf-8", "replace") if message else ""))
    return log
