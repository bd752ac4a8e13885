"""The FMI 3.0 view of the interface table: array variables over the model's scalar storage.

    python -m fmu.fmi3_interface            # rewrite fmu/native/sp_arrays.h
    python -m fmu.fmi3_interface --check    # exit status 1 if the committed header is not fresh

The FMI 3.0 FMU has the variables of :mod:`fmu.stewart_platform_interface` with the input groups
and the per-leg outputs as arrays (``pose[6]``, ``f_ext[3]``, ``actuator_force[6]``,
``joint_force[6,3]``, ...), the parameters and scalar outputs as they are, and the independent
variable ``time`` that FMI 3.0 requires.  The value reference of an array is the FMI 2.0 value
reference of its first element, so an array is the run of scalars ``vr .. vr + size - 1`` of the
model's storage (``values[]`` in fmu_model.h), in row-major order (the FMI 3.0 element order:
``joint_force[i][axis]`` is ``joint_force[i+1].axis``).  ``time`` gets the first free value
reference.  :func:`variables3` is that list; it writes the FMI 3.0 modelDescription
(:mod:`fmu.model_description3`) and the C table ``fmu/native/sp_arrays.h`` the FMI 3.0 framework
maps arrays with, so neither is kept by hand.
"""

from __future__ import annotations

import argparse
import re
import sys
from dataclasses import dataclass
from pathlib import Path

import stewart_core as sc

from . import stewart_platform_interface as spi
from .c_header import _c_double

HEADER = Path(__file__).resolve().parent / "native" / "sp_arrays.h"

#: FMI 2.0 type -> FMI 3.0 type element.
TYPE3 = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}


@dataclass(frozen=True)
class Variable3:
    """One FMI 3.0 variable: ``dims`` () for a scalar; ``first``/``size``: its scalars in the
    interface table (value references of the FMI 2.0 build); ``elements``: those rows."""

    name: str
    value_reference: int
    type: str
    causality: str
    variability: str
    description: str
    dims: tuple[int, ...]
    first: int
    elements: tuple[spi.Variable, ...]

    @property
    def size(self) -> int:
        return len(self.elements)

    @property
    def unit(self) -> str | None:
        """The elements' common unit; None when they differ (``pose``: m and rad, one array can
        declare only one unit, so its description names them)."""
        units = {e.unit for e in self.elements}
        return units.pop() if len(units) == 1 else None


def _group_text(group: str, elements: tuple[spi.Variable, ...], keys: tuple[str, ...]) -> str:
    """The description of an input array: the first element's text without its component name,
    then the components and their units."""
    first = elements[0].description
    text = re.sub(rf"\b(\w+)\.{keys[0]}\b", r"\1", first).replace(f" {keys[0]} ", " ", 1)
    units = [e.unit for e in elements]
    comps = ", ".join(f"{k} [{u}]" for k, u in zip(keys, units, strict=True))
    return f"{text}; elements: {comps}"


def _output_text(o: spi.Output) -> str:
    if o.shape == "leg":
        return "element i: " + o.description.format(i="i+1")
    if o.shape == "leg_xyz":
        return "element [i, k]: " + o.description.format(i="i+1", ax="component k (x, y, z)")
    return o.description


def _grouped3(iface) -> tuple[Variable3, ...]:
    """The FMI 3.0 variables of a closed-loop model (:class:`fmu.model_interface.ModelInterface`): each run
    of inputs or outputs of one group (``actuator_force[1..6]``, ``pose.x .. pose.yaw``) one array, the
    parameters and single variables scalars, ``time`` last."""
    spec = iface.variables
    out: list[Variable3] = []
    vr = 0
    while vr < len(spec):
        v = spec[vr]
        group = spi.input_group(v.name)
        run = [v]
        if v.causality in ("input", "output"):
            for w in spec[vr + 1:]:
                if w.causality != v.causality or spi.input_group(w.name) != group:
                    break
                run.append(w)
        if len(run) == 1:
            out.append(Variable3(v.name, vr, TYPE3[v.type], v.causality, v.variability, v.description, (), vr, (v,)))
        else:
            if "[" in v.name:        # per leg: element i is leg i + 1
                text = "element i: " + re.sub(r"\bleg 1\b", "leg i+1", v.description)
            else:                    # per axis (pose.x .. pose.yaw, f_ext.x ..): the components and their units
                text = _group_text(group, tuple(run), tuple(w.name.split(".", 1)[1] for w in run))
                text = re.sub(r" (x|y|z) in the ", " in the ", text, count=1)
            out.append(Variable3(group, vr, TYPE3[v.type], v.causality, v.variability, text, (len(run),), vr,
                                 tuple(run)))
        vr += len(run)
    out.append(Variable3("time", len(spec), "Float64", "independent", "continuous",
                         "simulation time (the current communication point)", (), len(spec), ()))
    return tuple(out)


def variables3(iface=None) -> tuple[Variable3, ...]:
    """The FMI 3.0 variables in value-reference order (``time`` last): the inverse FMU's, or those of the
    closed-loop model whose :class:`fmu.model_interface.ModelInterface` is ``iface``."""
    if iface is not None:
        return _grouped3(iface)
    spec = spi.variables()
    out: list[Variable3] = []
    vr = 0
    # inputs: one array per group (pose, pose_dot, pose_ddot, f_ext, m_ext)
    while vr < len(spec) and spec[vr].causality == "input":
        group = spi.input_group(spec[vr].name)
        run = [v for v in spec[vr:] if v.causality == "input" and spi.input_group(v.name) == group]
        keys = tuple(v.name.split(".", 1)[1] for v in run)
        out.append(Variable3(group, vr, TYPE3[run[0].type], "input", run[0].variability,
                             _group_text(group, tuple(run), keys), (len(run),), vr, tuple(run)))
        vr += len(run)
    while spec[vr].causality == "parameter":
        v = spec[vr]
        out.append(Variable3(v.name, vr, TYPE3[v.type], v.causality, v.variability, v.description, (), vr, (v,)))
        vr += 1
    for o in spi.OUTPUTS:
        dims = {"scalar": (), "leg": (sc.N_LEGS,), "leg_xyz": (sc.N_LEGS, 3)}[o.shape]
        n = 1 if not dims else (dims[0] * (dims[1] if len(dims) > 1 else 1))
        run = tuple(spec[vr:vr + n])
        assert all(spi.input_group(e.name) == o.name for e in run), o.name
        out.append(Variable3(o.name, vr, "Float64", "output", "continuous", _output_text(o), dims, vr, run))
        vr += n
    status = spec[vr]
    assert status.kind == "status" and vr == len(spec) - 1
    out.append(Variable3(status.name, vr, "Int32", "output", status.variability, status.description, (), vr,
                         (status,)))
    out.append(Variable3("time", len(spec), "Float64", "independent", "continuous",
                         "simulation time (the current communication point)", (), len(spec), ()))
    return tuple(out)


_TYPE_C = {"Float64": "SP3_FLOAT64", "Int32": "SP3_INT32", "Boolean": "SP3_BOOLEAN"}


def c_header3(iface=None, source: str = "fmu/stewart_platform_interface.py") -> str:
    """The text of ``sp_arrays.h`` (of the inverse FMU, or of the closed-loop model ``iface``, generated from
    the interface module ``source`` at build time)."""
    vs = variables3(iface)
    n_scalars = len(spi.variables() if iface is None else iface.variables)
    name = spi.MODEL_IDENTIFIER if iface is None else iface.model_identifier
    lines = [
        f"/* sp_arrays.h: the FMI 3.0 variables of the {name} FMU over the model's scalars.",
        f" * GENERATED by `python -m fmu.fmi3_interface` from {source}: do not edit.",
        " * An FMI 3.0 variable with value reference vr is the run of `size` scalars vr .. vr + size - 1",
        " * of sp_variables.h (row-major for joint_force[6,3] and ujoint_moment[6,3]); `time` is no",
        " * scalar of the model (size 0): the framework answers it with model_time. */",
        "#ifndef SP_ARRAYS_H",
        "#define SP_ARRAYS_H",
        "",
        '#include "sp_variables.h"',
        "",
        f"#define SP3_N_VARIABLES {len(vs)}",
        f"#define SP3_VR_TIME {n_scalars}",
        f"#define SP3_MAX_VR {n_scalars}",
        "",
        "typedef enum { SP3_FLOAT64 = 0, SP3_INT32 = 1, SP3_BOOLEAN = 2 } sp3_type; /* = sp_type's order */",
        "",
        "typedef struct {",
        "    const char *name;",
        "    unsigned vr;       /* value reference = sp_variables index of the first element */",
        "    unsigned size;     /* number of elements (1 for a scalar, 0 for time) */",
        "    unsigned char type; /* sp3_type */",
        "} sp3_variable;",
        "",
        "/* sp3_variables[k], and for every value reference vr <= SP3_MAX_VR sp3_index[vr]: the k of",
        " * the variable with that value reference, -1 if vr is an element of an array but not its first. */",
        "extern const sp3_variable sp3_variables[SP3_N_VARIABLES];",
        "extern const short sp3_index[SP3_MAX_VR + 1];",
        "#ifdef SP3_DEFINE_TABLES",
        "const sp3_variable sp3_variables[SP3_N_VARIABLES] = {",
    ]
    for k, v in enumerate(vs):
        dims = "".join(f"[{d}]" for d in v.dims)
        lines.append(f'    /* {k:3d} */ {{"{v.name}", {v.value_reference}, {v.size}, {_TYPE_C[v.type]}}},'
                     + (f" /* {dims} */" if dims else ""))
    lines.append("};")
    index = [-1] * (n_scalars + 1)
    for k, v in enumerate(vs):
        index[v.value_reference] = k
    lines.append("const short sp3_index[SP3_MAX_VR + 1] = {")
    for i in range(0, len(index), 16):
        lines.append("    " + ", ".join(str(x) for x in index[i:i + 16]) + ",")
    lines += ["};", "#endif", "", "#endif /* SP_ARRAYS_H */", ""]
    return "\n".join(lines)


def start_text(v: Variable3) -> str | None:
    """The ``start`` attribute: space-separated for an array (FMI 3.0), None for outputs."""
    if v.causality in ("output", "independent"):
        return None
    from .model_description import _num

    return " ".join(_num(e.start) for e in v.elements)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m fmu.fmi3_interface", description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only check that the header is fresh")
    args = parser.parse_args(argv)
    text = c_header3()
    if args.check:
        fresh = HEADER.is_file() and HEADER.read_text() == text
        print(f"{HEADER}: {'fresh' if fresh else 'STALE: run python -m fmu.fmi3_interface'}")
        return 0 if fresh else 1
    HEADER.write_text(text)
    print(f"wrote {HEADER}")
    return 0


__all__ = ["Variable3", "variables3", "c_header3", "start_text", "_c_double"]

if __name__ == "__main__":
    sys.exit(main())
