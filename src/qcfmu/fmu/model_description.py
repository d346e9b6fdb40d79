"""Complete pythonfmu's modelDescription.xml from the interface tables.

pythonfmu 0.7 writes each variable's ``start`` only and a ModelStructure
without dependencies or InitialUnknowns.  :func:`complete` adds, from
:mod:`qcfmu.fmu.interface`: units, display units, min/max, UnitDefinitions,
the Outputs with their direct dependencies, the InitialUnknowns, start values
written to round-trip exactly, the capability flags, and a GUID and generation
date that do not depend on when the FMU was built.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

from qcfmu.fmu.interface import UNIT_DEFINITIONS, FmuInfo

#: Fixed generation date (the build must not depend on the clock).
GENERATION_DATE = "2026-01-01T00:00:00Z"
_GUID_PLACEHOLDER = "{00000000-0000-0000-0000-000000000000}"

CAPABILITIES = {
    "needsExecutionTool": "true",  # a Python interpreter (see README: non-Python importers)
    "canHandleVariableCommunicationStepSize": "true",
    "canInterpolateInputs": "false",
    "canBeInstantiatedOnlyOncePerProcess": "false",
    "canGetAndSetFMUstate": "true",
    "canSerializeFMUstate": "true",
    "canNotUseMemoryManagementFunctions": "true",
}


def _num(x) -> str:
    """Shortest text that parses back to the same double."""
    if isinstance(x, bool):
        return str(x).lower()
    if isinstance(x, int):
        return str(x)
    r = repr(float(x))
    return r[:-2] if r.endswith(".0") else r


def _child(root: ET.Element, tag: str) -> ET.Element:
    """The element ``tag`` under ``root``; RuntimeError if pythonfmu did not write it."""
    node = root.find(tag)
    if node is None:
        raise RuntimeError(f"pythonfmu's model description has no {tag} element")
    return node


def complete(xml_text: bytes, info: FmuInfo, guid: str | None = None) -> bytes:
    """Return the completed model description (UTF-8 bytes)."""
    root = ET.fromstring(xml_text)
    root.set("guid", guid or _GUID_PLACEHOLDER)
    root.set("generationDateAndTime", GENERATION_DATE)
    root.set("description", info.description)
    cs = _child(root, "CoSimulation")
    for key, value in CAPABILITIES.items():
        cs.set(key, value)

    table = {v.name: v for v in info.variables}
    used_units = sorted({v.unit for v in info.variables if v.unit})
    units = ET.Element("UnitDefinitions")
    for name in used_units:
        exps, displays = UNIT_DEFINITIONS[name]
        u = ET.SubElement(units, "Unit", name=name)
        ET.SubElement(u, "BaseUnit", {k: str(e) for k, e in exps.items()})
        for dname, (factor, offset) in displays.items():
            ET.SubElement(u, "DisplayUnit", name=dname, factor=_num(factor), offset=_num(offset))
    old = root.find("UnitDefinitions")
    if old is not None:
        root.remove(old)
    root.insert(list(root).index(cs) + 1, units)

    svs = list(_child(root, "ModelVariables"))
    index = {}
    for i, sv in enumerate(svs):
        name = sv.get("name", "")
        var = table[name]
        if int(sv.get("valueReference", "-1")) != i or [v.name for v in info.variables][i] != name:
            raise RuntimeError(f"value reference of {name} does not match the interface table")
        index[name] = i + 1
        sv.set("description", var.description)
        typed = sv[0]
        if var.unit:
            typed.set("unit", var.unit)
        if var.display_unit:
            typed.set("displayUnit", var.display_unit)
        if var.min is not None:
            typed.set("min", _num(var.min))
        if var.max is not None and var.max != float("inf"):
            typed.set("max", _num(var.max))
        if isinstance(var.start, str):
            typed.set("start", var.start)
        elif var.start is not None and "start" in typed.attrib:
            typed.set("start", _num(var.start))
        # ElementTree keeps insertion order; put attributes in a stable order.
        typed.attrib = dict(sorted(typed.attrib.items()))
    if len(svs) != len(info.variables):
        raise RuntimeError("model description and interface table differ in length")

    ms = _child(root, "ModelStructure")
    for child in list(ms):
        ms.remove(child)

    def unknown(node: ET.Element, var, depends) -> None:  # depends: the indices it depends on
        deps = " ".join(map(str, depends))
        ET.SubElement(node, "Unknown", index=str(index[var.name]), dependencies=deps)

    outputs = [v for v in info.variables if v.causality == "output"]
    out_node = ET.SubElement(ms, "Outputs")
    for v in outputs:
        unknown(out_node, v, [index[d] for d in v.depends])
    initial = [v for v in outputs if v.initial == "calculated"]
    if initial:
        init_node = ET.SubElement(ms, "InitialUnknowns")
        for v in sorted(initial, key=lambda v: index[v.name]):
            unknown(init_node, v, sorted(index[d] for d in (v.init_depends or ())))
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True) + b"\n"
