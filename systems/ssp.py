"""The loop as an SSP 1.0 package: ``SystemStructure.ssd`` (the four components with their
connectors, the connections name to name, every parameter value inline as an ``ssv:ParameterSet``
named :data:`PARAMETER_SET`, the default experiment with the OSP fixed-step annotation that libcosim
reads, OMSimulator's annotation of a weakly coupled system with a fixed-step master) and the FMUs
under ``resources/``.  The SSD is written with the ``ssd:``/``ssc:``/``ssv:``
prefixes of the standard's examples: Ecos' parser looks elements up by those qualified names.
:func:`read` parses an SSD back (a package, its directory or the .ssd file)."""

from __future__ import annotations

import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path
from xml.sax.saxutils import quoteattr

from systems.loop import COMPONENTS, Loop, Value, connections, connectors

SSD_NAME = "SystemStructure.ssd"
#: the name of the one parameter set (Ecos applies a set by name; libcosim applies a component's first)
PARAMETER_SET = "closed_loop"
NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
      "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
      "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
      "oms": "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd"}
#: a fixed timestamp for the package's entries (the same sources give the same bytes)
ZIP_TIME = (2020, 1, 1, 0, 0, 0)


def resource(instance: str) -> str:
    return f"resources/{COMPONENTS[instance]}.fmu"


def _value(v: Value) -> str:
    if isinstance(v, bool):
        raise TypeError("no Boolean parameters in the loop")
    if isinstance(v, int):
        return f'<ssv:Integer value="{v}"/>'
    return f'<ssv:Real value="{float(v)!r}"/>'


def write_ssd(loop: Loop, description: str) -> str:
    """The SystemStructure.ssd text of ``loop``."""
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             "<ssd:SystemStructureDescription " + " ".join(f'xmlns:{k}="{v}"' for k, v in NS.items())
             + ' name="StewartClosedLoop" version="1.0" generationTool="stewart-fmu: stewart system build">',
             f"  <ssd:System name=\"closed_loop\" description={quoteattr(description)}>",
             "    <ssd:Elements>"]
    for instance in COMPONENTS:
        lines.append(f'      <ssd:Component name="{instance}" type="application/x-fmu-sharedlibrary" '
                     f'source="{resource(instance)}">')
        lines.append("        <ssd:Connectors>")
        lines += [f'          <ssd:Connector name="{name}" kind="{kind}"><ssc:Real/></ssd:Connector>'
                  for name, kind in connectors(instance)]
        lines.append("        </ssd:Connectors>")
        params = loop.parameters.get(instance, {})
        if params:
            lines += ["        <ssd:ParameterBindings>", "          <ssd:ParameterBinding>",
                      "            <ssd:ParameterValues>",
                      f'              <ssv:ParameterSet version="1.0" name="{PARAMETER_SET}">',
                      "                <ssv:Parameters>"]
            lines += [f'                  <ssv:Parameter name="{name}">{_value(v)}</ssv:Parameter>'
                      for name, v in params.items()]
            lines += ["                </ssv:Parameters>", "              </ssv:ParameterSet>",
                      "            </ssd:ParameterValues>", "          </ssd:ParameterBinding>",
                      "        </ssd:ParameterBindings>"]
        lines.append("      </ssd:Component>")
    lines += ["    </ssd:Elements>", "    <ssd:Connections>"]
    lines += [f'      <ssd:Connection startElement="{c.start}" startConnector="{c.output}" '
              f'endElement="{c.end}" endConnector="{c.input}"/>' for c in connections()]
    # OMSimulator reads the system's kind from its vendor annotation (without one the import fails):
    # a weakly coupled system with its fixed-step master, at the loop's step
    lines += ["    </ssd:Connections>", "    <ssd:Annotations>", '      <ssc:Annotation type="org.openmodelica">',
              "        <oms:Annotations><oms:SimulationInformation>",
              f'          <oms:FixedStepMaster description="oms-ma" stepSize="{loop.step_s!r}"/>',
              "        </oms:SimulationInformation></oms:Annotations>", "      </ssc:Annotation>",
              "    </ssd:Annotations>", "  </ssd:System>",
              f'  <ssd:DefaultExperiment startTime="0.0" stopTime="{loop.stop_s!r}">',
              "    <ssd:Annotations>",
              '      <ssc:Annotation type="com.opensimulationplatform">',
              f'        <osp:Algorithm><osp:FixedStepAlgorithm baseStepSize="{loop.step_s!r}"/></osp:Algorithm>',
              "      </ssc:Annotation>", "    </ssd:Annotations>", "  </ssd:DefaultExperiment>",
              "</ssd:SystemStructureDescription>", ""]
    return "\n".join(lines)


def pack(ssd_text: str, fmus: dict[str, Path], out: Path) -> Path:
    """Write the .ssp archive: the SSD and each instance's FMU under resources/ (fixed timestamps)."""
    tmp = out.with_name(out.name + ".part")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
        entries = [(SSD_NAME, ssd_text.encode())]
        entries += [(resource(i), Path(fmus[i]).read_bytes()) for i in COMPONENTS]
        for name, data in entries:
            info = zipfile.ZipInfo(name, ZIP_TIME)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            zf.writestr(info, data)
    tmp.replace(out)
    return out


def ssd_text(path: Path) -> str:
    """The SSD of a package (.ssp), of an unpacked package's directory, or an .ssd file."""
    path = Path(path)
    if path.is_dir():
        path = path / SSD_NAME
    if path.suffix == ".ssp":
        with zipfile.ZipFile(path) as zf:
            return zf.read(SSD_NAME).decode()
    return path.read_text()


def _parse_value(node: ET.Element) -> Value:
    real = node.find("ssv:Real", NS)
    if real is not None:
        return float(real.get("value"))
    integer = node.find("ssv:Integer", NS)
    if integer is not None:
        return int(integer.get("value"))
    raise ValueError(f"parameter {node.get('name')!r}: only Real and Integer values are read")


def read(path: Path) -> tuple[Loop, dict[str, str]]:
    """(the loop's parameter values, step and stop time; instance -> FMU source) of an SSD."""
    root = ET.fromstring(ssd_text(path))
    system = root.find("ssd:System", NS)
    if system is None:
        raise ValueError("no ssd:System element")
    params: dict[str, dict[str, Value]] = {}
    sources: dict[str, str] = {}
    for comp in system.iterfind("ssd:Elements/ssd:Component", NS):
        name = comp.get("name")
        sources[name] = comp.get("source")
        values: dict[str, Value] = {}
        for p in comp.iterfind("ssd:ParameterBindings/ssd:ParameterBinding/ssd:ParameterValues/"
                               "ssv:ParameterSet/ssv:Parameters/ssv:Parameter", NS):
            values[p.get("name")] = _parse_value(p)
        params[name] = values
    exp = root.find("ssd:DefaultExperiment", NS)
    stop = float(exp.get("stopTime")) if exp is not None and exp.get("stopTime") else None
    fixed = root.find("ssd:DefaultExperiment/ssd:Annotations/ssc:Annotation/osp:Algorithm/osp:FixedStepAlgorithm", NS)
    step = float(fixed.get("baseStepSize")) if fixed is not None else None
    return Loop(params, step, stop), sources


def with_parameters(text: str, changes: dict[str, dict[str, Value]]) -> str:
    """The SSD ``text`` with ``changes`` (instance -> name -> value) in its components' parameter sets
    (a value replaced where the set has the parameter, added otherwise); the rest unchanged."""
    for prefix, uri in NS.items():
        ET.register_namespace(prefix, uri)      # keep ssd:/ssc:/ssv: (Ecos looks the prefixes up)
    root = ET.fromstring(text)
    comps = {c.get("name"): c for c in root.iterfind("ssd:System/ssd:Elements/ssd:Component", NS)}
    ssd, ssv = f"{{{NS['ssd']}}}", f"{{{NS['ssv']}}}"
    for instance, values in changes.items():
        comp = comps.get(instance)
        if comp is None:
            raise ValueError(f"no component {instance!r} in the SSD")
        params = comp.find("ssd:ParameterBindings/ssd:ParameterBinding/ssd:ParameterValues/ssv:ParameterSet/"
                           "ssv:Parameters", NS)
        if params is None:
            bindings = comp.find("ssd:ParameterBindings", NS)
            if bindings is None:
                bindings = ET.SubElement(comp, ssd + "ParameterBindings")
            pvalues = ET.SubElement(ET.SubElement(bindings, ssd + "ParameterBinding"), ssd + "ParameterValues")
            pset = ET.SubElement(pvalues, ssv + "ParameterSet", {"version": "1.0", "name": PARAMETER_SET})
            params = ET.SubElement(pset, ssv + "Parameters")
        existing = {p.get("name"): p for p in params.iterfind("ssv:Parameter", NS)}
        for name, value in values.items():
            node = existing.get(name)
            if node is None:
                node = ET.SubElement(params, ssv + "Parameter", {"name": name})
            for child in list(node):
                node.remove(child)
            ET.SubElement(node, ssv + ("Integer" if isinstance(value, int) else "Real"),
                          {"value": str(value) if isinstance(value, int) else repr(float(value))})
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"
