"""What an interface table of one of the closed loop's FMUs is (plant, controller, pose source).

Each of :mod:`fmu.plant_interface`, :mod:`fmu.controller_interface` and :mod:`fmu.pose_source_interface`
builds one :class:`ModelInterface`: its variables in value-reference order (the inverse FMU's
:class:`fmu.stewart_platform_interface.Variable`, with its conventions: SI units, angles in rad, legs
1..6 as ``name[i]``, pose axes ``.x .y .z .roll .pitch .yaw``), the input groups each output group
depends on, and the C macros its model file needs beyond the variable table.  From it
:func:`fmu.model_description.generate` writes modelDescription.xml and :func:`fmu.c_header.model_header`
the model's ``sp_variables.h`` (``fmu/native/<model>/sp_variables.h``), so the two cannot disagree.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import stewart_core as sc
from stewart_core.vocabulary import POSE_AXES, POSE_UNITS

from .stewart_platform_interface import Variable, input_group

#: Units of pose_dot and pose_ddot, per axis (POSE_UNITS per second, per second squared).
POSE_DOT_UNITS = tuple(f"{u}/s" for u in POSE_UNITS)
POSE_DDOT_UNITS = tuple(f"{u}/s2" for u in POSE_UNITS)


@dataclass(frozen=True)
class ModelInterface:
    """One FMU's interface.  ``dependencies``: output group (the name before ``.``/``[``) -> the
    input groups it depends on directly (ModelStructure; () = none, e.g. a state)."""

    model_identifier: str
    description: str
    variables: tuple[Variable, ...]
    dependencies: dict[str, tuple[str, ...]]
    default_step_size: float = 0.001
    default_stop_time: float = 10.0
    #: extra lines of the generated C header (#defines the model file reads)
    c_defines: tuple[str, ...] = ()
    #: the FMU takes input derivatives (fmi2SetRealInputDerivatives) and follows them within a step
    can_interpolate_inputs: bool = False
    #: units beyond the inverse FMU's (fmu.stewart_platform_interface.UNITS): name -> SI base-unit exponents
    extra_units: tuple[tuple[str, tuple[tuple[str, int], ...]], ...] = ()

    def units(self) -> dict[str, dict[str, int]]:
        """The units the variables use (UnitDefinitions), in the inverse FMU's order, then the extra ones."""
        from .stewart_platform_interface import UNITS

        known = {**UNITS, **{name: dict(exps) for name, exps in self.extra_units}}
        used = {v.unit for v in self.variables if v.unit}
        return {name: exps for name, exps in known.items() if name in used}

    def output_dependencies(self, spec: tuple[Variable, ...] | None = None) -> dict[int, tuple[int, ...]]:
        """Value reference of each output -> value references of the inputs it depends on."""
        spec = self.variables if spec is None else spec
        inputs = [(vr, input_group(v.name)) for vr, v in enumerate(spec) if v.causality == "input"]
        return {vr: tuple(i for i, g in inputs if g in self.dependencies[input_group(v.name)])
                for vr, v in enumerate(spec) if v.causality == "output"}

    def vr(self, name: str) -> int:
        """The value reference of a variable, by name."""
        return next(i for i, v in enumerate(self.variables) if v.name == name)


def pose_group(prefix: str, causality: str, variability: str, text: str, units=POSE_UNITS,
               starts=None, kind: str = "") -> list[Variable]:
    """Six variables ``prefix.x`` .. ``prefix.yaw``; ``text`` may use ``{k}`` (the axis)."""
    starts = (None,) * 6 if starts is None else tuple(float(s) for s in starts)
    return [Variable(f"{prefix}.{k}", "Real", causality, variability, text.format(k=k), u, s, kind=kind)
            for k, u, s in zip(POSE_AXES, units, starts, strict=True)]


def leg_group(prefix: str, causality: str, variability: str, text: str, unit: str, start=None,
              kind: str = "") -> list[Variable]:
    """Six variables ``prefix[1]`` .. ``prefix[6]``; ``text`` may use ``{i}`` (the leg)."""
    return [Variable(f"{prefix}[{i}]", "Real", causality, variability, text.format(i=i), unit, start, kind=kind)
            for i in range(1, sc.N_LEGS + 1)]


def c_name(name: str) -> str:
    """``initial_pose.x`` -> ``INITIAL_POSE_X``; ``actuator_force[2]`` -> ``ACTUATOR_FORCE2``."""
    return re.sub(r"[^A-Za-z0-9]+", "_", name.replace("[", "").replace("]", "")).strip("_").upper()
