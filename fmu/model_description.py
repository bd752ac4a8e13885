"""Complete the modelDescription.xml that pythonfmu writes, from the interface table.

pythonfmu 0.7 writes no units, no descriptions of its own choosing, start values with 16 digits
(not enough to round-trip a double), an Outputs list without dependencies and no
InitialUnknowns; ``fmpy validate`` and other checkers reject that.  :func:`complete` rewrites it
with lxml from :mod:`stewart_platform_interface`, after checking that pythonfmu's variables are the
table's variables in the same value-reference order.
"""

from __future__ import annotations

from pathlib import Path

from lxml import etree

from . import stewart_platform_interface as spi

#: Order of the children of fmiModelDescription required by the FMI 2.0 schema.
_CHILD_ORDER = ("ModelExchange", "CoSimulation", "UnitDefinitions", "TypeDefinitions", "LogCategories",
                "DefaultExperiment", "VendorAnnotations", "ModelVariables", "ModelStructure")


def _num(x: float | int | bool) -> str:
    """Shortest text that round-trips the value exactly (repr of a double has up to 17 digits)."""
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, int):
        return str(x)
    return repr(float(x))


def _unit_definitions() -> etree._Element:
    units = etree.Element("UnitDefinitions")
    for name, exps in spi.UNITS.items():
        unit = etree.SubElement(units, "Unit", name=name)
        etree.SubElement(unit, "BaseUnit", {k: str(v) for k, v in exps.items()})
    return units


def _type_definitions() -> etree._Element:
    types = etree.Element("TypeDefinitions")
    simple = etree.SubElement(types, "SimpleType", name=spi.VARIANT_TYPE,
                              description="inverse-dynamics model variant")
    enum = etree.SubElement(simple, "Enumeration")
    for i, (name, text) in enumerate(spi.VARIANTS):
        etree.SubElement(enum, "Item", name=name, value=str(i), description=text)
    return types


def _type_element(v: spi.Variable) -> etree._Element:
    attrs: dict[str, str] = {}
    if v.type == "Enumeration":
        attrs["declaredType"] = spi.VARIANT_TYPE
    if v.type == "Real" and v.unit is not None:
        attrs["unit"] = v.unit
    if v.type in ("Real", "Integer", "Enumeration"):
        if v.min is not None:
            attrs["min"] = _num(v.min if v.type == "Real" else int(v.min))
        if v.max is not None:
            attrs["max"] = _num(v.max if v.type == "Real" else int(v.max))
    if v.start is not None:
        attrs["start"] = _num(v.start)
    return etree.Element(v.type, attrs)


def _model_structure(spec: tuple[spi.Variable, ...]) -> etree._Element:
    inputs = [str(i + 1) for i, v in enumerate(spec) if v.causality == "input"]
    exact = [str(i + 1) for i, v in enumerate(spec) if v.causality in ("input", "parameter")]
    structure = etree.Element("ModelStructure")
    outputs = etree.SubElement(structure, "Outputs")
    initial = etree.SubElement(structure, "InitialUnknowns")
    for i, v in enumerate(spec):
        if v.causality == "output":
            # Direct feedthrough from every Real input; during initialization also the parameters.
            etree.SubElement(outputs, "Unknown", index=str(i + 1), dependencies=" ".join(inputs))
            etree.SubElement(initial, "Unknown", index=str(i + 1), dependencies=" ".join(exact))
    return structure


def complete(xml: bytes, guid: str, generation_time: str) -> bytes:
    """The completed modelDescription.xml (UTF-8 bytes) for pythonfmu's ``xml``."""
    root = etree.fromstring(xml, etree.XMLParser(remove_blank_text=True))
    spec = spi.variables()
    root.set("guid", guid)
    root.set("generationDateAndTime", generation_time)
    root.set("variableNamingConvention", "structured")
    for tag in ("UnitDefinitions", "TypeDefinitions", "ModelStructure"):
        for old in root.findall(tag):
            root.remove(old)
    root.append(_unit_definitions())
    root.append(_type_definitions())
    root.append(_model_structure(spec))

    scalars = root.find("ModelVariables").findall("ScalarVariable")
    if [s.get("name") for s in scalars] != [v.name for v in spec]:
        raise RuntimeError("pythonfmu's ModelVariables differ from the interface table")
    for i, (sv, v) in enumerate(zip(scalars, spec, strict=True)):
        if sv.get("valueReference") != str(i):
            raise RuntimeError(f"{v.name}: valueReference {sv.get('valueReference')} != {i}")
        sv.set("description", v.description)
        sv.set("causality", v.causality)
        sv.set("variability", v.variability)
        if v.causality == "output":
            sv.set("initial", "calculated")
        elif "initial" in sv.attrib:
            del sv.attrib["initial"]
        for child in list(sv):
            sv.remove(child)
        sv.append(_type_element(v))

    children = sorted(root, key=lambda e: _CHILD_ORDER.index(e.tag))
    for child in children:
        root.remove(child)
        root.append(child)
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)


def schema_problems(xml: bytes) -> list[str]:
    """Problems found by validating ``xml`` against the FMI 2.0 XSD that fmpy ships."""
    import fmpy

    xsd = Path(fmpy.__file__).parent / "schema" / "fmi2" / "fmi2ModelDescription.xsd"
    schema = etree.XMLSchema(etree.parse(str(xsd)))
    doc = etree.fromstring(xml)
    if schema.validate(doc):
        return []
    return [str(e) for e in schema.error_log]
