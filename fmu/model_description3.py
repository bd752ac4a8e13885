"""Write the FMI 3.0 FMU's modelDescription.xml and sources/buildDescription.xml.

From the same interface table as the FMI 2.0 modelDescription (:mod:`fmu.model_description`),
through its FMI 3.0 view (:mod:`fmu.fmi3_interface`: arrays over the same scalars, value
reference of an array = that of its first element in the FMI 2.0 build).  Units, display units,
min/max, start values, descriptions and the declared dependencies are the table's.  The FMU is
Co-Simulation only, without event mode, clocks or intermediate update (an algebraic pose-to-force
model has no events), and declares so.
"""

from __future__ import annotations

from pathlib import Path

from lxml import etree

from . import stewart_platform_interface as spi
from .fmi3_interface import Variable3, start_text, variables3
from .model_description import DESCRIPTION, BuildFacts, _num, _unit_definitions

#: The log categories of the FMI 3.0 framework (fmu_framework3.c), in its order.
LOG_CATEGORIES3 = (
    ("logStatusError", "fmi3Error messages (always passed to the logger)"),
    ("logStatusDiscard", "fmi3Discard messages (always passed to the logger)"),
    ("logStatusWarning", "fmi3Warning messages (always passed to the logger)"),
    ("logStatusFatal", "fmi3Fatal messages (always passed to the logger)"),
    ("logEvents", "instance state changes and step roll-backs (with logging on)"),
    ("logCalls", "every FMI call (with logging on)"),
)


def _variable_element(v: Variable3) -> etree._Element:
    attrs = {"name": v.name, "valueReference": str(v.value_reference), "description": v.description,
             "causality": v.causality, "variability": v.variability}
    if v.causality == "output":
        attrs["initial"] = "calculated"
    elif v.causality == "parameter":
        attrs["initial"] = "exact"
    if v.type == "Float64" and v.unit is not None:
        attrs["unit"] = v.unit
        if v.unit in spi.DISPLAY_UNITS:
            attrs["displayUnit"] = spi.DISPLAY_UNITS[v.unit][0]
    if v.type in ("Float64", "Int32") and v.elements:
        e = v.elements[0]
        if e.min is not None:
            attrs["min"] = _num(e.min if v.type == "Float64" else int(e.min))
        if e.max is not None:
            attrs["max"] = _num(e.max if v.type == "Float64" else int(e.max))
    start = start_text(v)
    if start is not None:
        attrs["start"] = start
    el = etree.Element(v.type, attrs)
    for d in v.dims:
        etree.SubElement(el, "Dimension", start=str(d))
    return el


def _model_structure(vs: tuple[Variable3, ...], deps: dict[int, tuple[int, ...]] | None = None) -> etree._Element:
    """Outputs and InitialUnknowns with the table's dependencies (``deps``: scalar value reference of each
    output -> those of its inputs; default the inverse FMU's), as value references of whole variables
    (FMI 3.0: dependencies name variables, not elements, without providesPerElementDependencies)."""
    deps = spi.output_dependencies() if deps is None else deps
    array_of = {}
    for v in vs:
        for k in range(v.size):
            array_of[v.first + k] = v.value_reference
    params = [v.value_reference for v in vs if v.causality == "parameter"]
    structure = etree.Element("ModelStructure")
    outputs = [v for v in vs if v.causality == "output"]
    for tag in ("Output", "InitialUnknown"):
        for v in outputs:
            inputs = sorted({array_of[i] for k in range(v.size) for i in deps[v.first + k]})
            known = inputs if tag == "Output" else sorted({*inputs, *params})
            etree.SubElement(structure, tag, valueReference=str(v.value_reference),
                             dependencies=" ".join(str(i) for i in known))
    return structure


def generate3(token: str, generation_time: str, facts: BuildFacts, iface=None) -> bytes:
    """The complete FMI 3.0 modelDescription.xml (UTF-8 bytes); ``token`` is the
    instantiationToken (the build's GUID).  ``iface``: a closed-loop model's
    :class:`fmu.model_interface.ModelInterface` instead of the inverse FMU's table."""
    vs = variables3(iface)
    identifier = spi.MODEL_IDENTIFIER if iface is None else iface.model_identifier
    derivatives = _num(iface is None)        # the closed loop's FMUs provide no derivatives
    root = etree.Element("fmiModelDescription", {
        "fmiVersion": "3.0", "modelName": identifier, "instantiationToken": token,
        "description": DESCRIPTION if iface is None else iface.description, "author": "stewart-fmu",
        "version": "0.1.0", "license": "MIT",
        "generationTool": facts.generation_tool, "generationDateAndTime": generation_time,
        "variableNamingConvention": "structured"})
    etree.SubElement(root, "CoSimulation", {
        "modelIdentifier": identifier,
        "needsExecutionTool": _num(facts.needs_execution_tool),
        "canBeInstantiatedOnlyOncePerProcess": "false",
        "canGetAndSetFMUState": "true", "canSerializeFMUState": "true",
        "providesDirectionalDerivatives": derivatives, "providesAdjointDerivatives": derivatives,
        "providesPerElementDependencies": "false",
        "canHandleVariableCommunicationStepSize": "true", "maxOutputDerivativeOrder": "0",
        "providesIntermediateUpdate": "false", "mightReturnEarlyFromDoStep": "false",
        "canReturnEarlyAfterIntermediateUpdate": "false", "hasEventMode": "false",
        "providesEvaluateDiscreteStates": "false"})
    root.append(_unit_definitions(None if iface is None else iface.units()))
    cats = etree.SubElement(root, "LogCategories")
    for name, text in facts.log_categories:
        etree.SubElement(cats, "Category", name=name, description=text)
    etree.SubElement(root, "DefaultExperiment", startTime="0.0",
                     stopTime=_num(10.0 if iface is None else float(iface.default_stop_time)),
                     stepSize=_num(spi.DEFAULT_STEP_SIZE if iface is None else iface.default_step_size))
    variables = etree.SubElement(root, "ModelVariables")
    for v in vs:
        variables.append(_variable_element(v))
    root.append(_model_structure(vs, None if iface is None else iface.output_dependencies()))
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)


def build_description(source_files: tuple[str, ...], model_identifier: str = spi.MODEL_IDENTIFIER) -> bytes:
    """sources/buildDescription.xml: one C99 source file set, compiled with ``-I sources`` and libm."""
    root = etree.Element("fmiBuildDescription", fmiVersion="3.0")
    config = etree.SubElement(root, "BuildConfiguration", modelIdentifier=model_identifier,
                              description="the FMI 3.0 framework, the model and the stewart_core kernel"
                              if model_identifier == spi.MODEL_IDENTIFIER else "the FMI 3.0 framework and the model")
    files = etree.SubElement(config, "SourceFileSet", language="C99")
    for name in source_files:
        etree.SubElement(files, "SourceFile", name=name)
    etree.SubElement(config, "Library", name="m", description="the C math library (libm; part of the C runtime "
                     "on Windows and macOS)")
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)


def schema_problems3(xml: bytes, schema: str = "fmi3ModelDescription.xsd") -> list[str]:
    """Problems found by validating ``xml`` against the FMI 3.0 XSD that fmpy ships."""
    import fmpy

    xsd = Path(fmpy.__file__).parent / "schema" / "fmi3" / schema
    checker = etree.XMLSchema(etree.parse(str(xsd)))
    doc = etree.fromstring(xml)
    return [] if checker.validate(doc) else [str(e) for e in checker.error_log]
