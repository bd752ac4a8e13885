"""Write the FMU's modelDescription.xml from the interface table, for either build.

Both builds (native C and pythonfmu) get their modelDescription from :func:`generate`, so their
variables, value references, units, start values, ranges and ModelStructure are the same by
construction; only the build's own facts differ (GUID, generationTool, needsExecutionTool, log
categories, the native build's ``<SourceFiles>``).  :func:`check_pythonfmu_variables` verifies
that the variables pythonfmu registered from the slave are the table's, in value-reference order.
The closed loop's FMUs (plant, controller, pose source: :mod:`fmu.models`) get theirs from the same
function with their :class:`fmu.model_interface.ModelInterface`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from lxml import etree

from . import stewart_platform_interface as spi
from .model_interface import ModelInterface

DESCRIPTION = ("Inverse dynamics of a 6-UPS Stewart platform (Newton-Euler, Pedrammehr & Mahboubkhah): actuator "
               "forces and joint reactions for a prescribed pose trajectory")


#: The log categories of the FMI 2.0 framework (fmu_framework.c), in its order.
LOG_CATEGORIES = (
    ("logStatusError", "fmi2Error messages (always passed to the logger)"),
    ("logStatusDiscard", "fmi2Discard messages (always passed to the logger)"),
    ("logStatusWarning", "fmi2Warning messages (always passed to the logger)"),
    ("logStatusFatal", "fmi2Fatal messages (always passed to the logger)"),
    ("logEvents", "instance state changes and step roll-backs (with logging on)"),
    ("logCalls", "every FMI call (with logging on)"),
)


@dataclass(frozen=True)
class BuildFacts:
    """What differs between the builds' modelDescriptions.

    generation_tool: generationTool attribute.  needs_execution_tool: true for the pythonfmu build
    (it needs a Python installation on the host).  log_categories: (name, description) in order.
    source_files: file names under sources/ (native build only) for <SourceFiles>.
    uses_memory_callbacks: whether the FMU allocates through the host's allocateMemory.
    provides_directional_derivative: fmi2GetDirectionalDerivative is implemented (native build)."""

    generation_tool: str
    needs_execution_tool: bool
    log_categories: tuple[tuple[str, str], ...]
    source_files: tuple[str, ...] = field(default=())
    uses_memory_callbacks: bool = True
    provides_directional_derivative: bool = False


def _num(x: float | int | bool) -> str:
    """Shortest text that round-trips the value exactly (repr of a double has up to 17 digits)."""
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, int):
        return str(x)
    return repr(float(x))


def _unit_definitions(unit_table: dict[str, dict[str, int]] | None = None) -> etree._Element:
    """UnitDefinitions of ``unit_table`` (default: the inverse FMU's units, fmu.stewart_platform_interface.UNITS)."""
    units = etree.Element("UnitDefinitions")
    for name, exps in (spi.UNITS if unit_table is None else unit_table).items():
        unit = etree.SubElement(units, "Unit", name=name)
        etree.SubElement(unit, "BaseUnit", {k: str(v) for k, v in exps.items()})
        if name in spi.DISPLAY_UNITS:
            display, factor = spi.DISPLAY_UNITS[name]
            etree.SubElement(unit, "DisplayUnit", name=display, factor=_num(factor))
    return units


def _type_element(v: spi.Variable) -> etree._Element:
    attrs: dict[str, str] = {}
    if v.type == "Real" and v.unit is not None:
        attrs["unit"] = v.unit
        if v.unit in spi.DISPLAY_UNITS:
            attrs["displayUnit"] = spi.DISPLAY_UNITS[v.unit][0]
    if v.type in ("Real", "Integer"):
        if v.min is not None:
            attrs["min"] = _num(v.min if v.type == "Real" else int(v.min))
        if v.max is not None:
            attrs["max"] = _num(v.max if v.type == "Real" else int(v.max))
    if v.start is not None:
        attrs["start"] = _num(v.start)
    return etree.Element(v.type, attrs)


def _model_structure(spec: tuple[spi.Variable, ...], deps: dict[int, tuple[int, ...]]) -> etree._Element:
    params = [i for i, v in enumerate(spec) if v.causality == "parameter"]
    structure = etree.Element("ModelStructure")
    outputs = etree.SubElement(structure, "Outputs")
    initial = etree.SubElement(structure, "InitialUnknowns")
    for vr, inputs in deps.items():
        # Outputs: direct feedthrough from exactly the inputs the output depends on.  During
        # initialization the parameters (initial="exact") count too.
        etree.SubElement(outputs, "Unknown", index=str(vr + 1), dependencies=" ".join(str(i + 1) for i in inputs))
        etree.SubElement(initial, "Unknown", index=str(vr + 1),
                         dependencies=" ".join(str(i + 1) for i in sorted((*inputs, *params))))
    return structure


def generate(guid: str, generation_time: str, facts: BuildFacts, iface: ModelInterface | None = None) -> bytes:
    """The complete modelDescription.xml (UTF-8 bytes): of the inverse FMU (the table
    :mod:`fmu.stewart_platform_interface`), or of the closed loop's FMU whose ``iface`` is given."""
    if iface is None:
        spec, units = spi.variables(), spi.UNITS
        identifier, description = spi.MODEL_IDENTIFIER, DESCRIPTION
        step, stop = spi.DEFAULT_STEP_SIZE, 10.0
    else:
        spec, units = iface.variables, iface.units()
        identifier, description = iface.model_identifier, iface.description
        step, stop = iface.default_step_size, iface.default_stop_time
    deps = spi.output_dependencies(spec) if iface is None else iface.output_dependencies(spec)
    root = etree.Element("fmiModelDescription", {
        "fmiVersion": "2.0", "modelName": identifier, "guid": guid, "description": description,
        "author": "stewart-fmu", "version": "0.1.0", "license": "MIT", "generationTool": facts.generation_tool,
        "generationDateAndTime": generation_time, "variableNamingConvention": "structured",
        "numberOfEventIndicators": "0"})
    cs = etree.SubElement(root, "CoSimulation", {
        "modelIdentifier": identifier,
        "needsExecutionTool": _num(facts.needs_execution_tool),
        "canHandleVariableCommunicationStepSize": "true",
        "canInterpolateInputs": _num(iface is not None and iface.can_interpolate_inputs),
        "maxOutputDerivativeOrder": "0", "canRunAsynchronuously": "false",
        "canBeInstantiatedOnlyOncePerProcess": "false",
        "canNotUseMemoryManagementFunctions": _num(not facts.uses_memory_callbacks),
        "canGetAndSetFMUstate": "true", "canSerializeFMUstate": "true",
        "providesDirectionalDerivative": _num(facts.provides_directional_derivative)})
    if facts.source_files:
        sources = etree.SubElement(cs, "SourceFiles")
        for name in facts.source_files:
            etree.SubElement(sources, "File", name=name)
    root.append(_unit_definitions(units))
    cats = etree.SubElement(root, "LogCategories")
    for name, text in facts.log_categories:
        etree.SubElement(cats, "Category", name=name, description=text)
    etree.SubElement(root, "DefaultExperiment", startTime="0.0", stopTime=_num(float(stop)), stepSize=_num(step))
    variables = etree.SubElement(root, "ModelVariables")
    for vr, v in enumerate(spec):
        attrs = {"name": v.name, "valueReference": str(vr), "description": v.description,
                 "causality": v.causality, "variability": v.variability}
        if v.causality == "output":
            attrs["initial"] = "calculated"
        elif v.causality == "parameter":
            attrs["initial"] = "exact"
        sv = etree.SubElement(variables, "ScalarVariable", attrs)
        sv.append(_type_element(v))
    root.append(_model_structure(spec, deps))
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)


def check_pythonfmu_variables(xml: bytes) -> None:
    """Raise if the variables pythonfmu wrote (from the slave's registrations) are not the table's
    names, in value-reference order."""
    root = etree.fromstring(xml)
    spec = spi.variables()
    scalars = root.find("ModelVariables").findall("ScalarVariable")
    if [s.get("name") for s in scalars] != [v.name for v in spec]:
        raise RuntimeError("pythonfmu's ModelVariables differ from the interface table")
    for i, (sv, v) in enumerate(zip(scalars, spec, strict=True)):
        if sv.get("valueReference") != str(i):
            raise RuntimeError(f"{v.name}: valueReference {sv.get('valueReference')} != {i}")


def schema_problems(xml: bytes) -> list[str]:
    """Problems found by validating ``xml`` against the FMI 2.0 XSD that fmpy ships."""
    import fmpy

    xsd = Path(fmpy.__file__).parent / "schema" / "fmi2" / "fmi2ModelDescription.xsd"
    schema = etree.XMLSchema(etree.parse(str(xsd)))
    doc = etree.fromstring(xml)
    if schema.validate(doc):
        return []
    return [str(e) for e in schema.error_log]
