"""The native FMUs' FMI 3.0 modelDescription.xml and sources/buildDescription.xml, from the variable table.

The same table as the FMI 2.0 description (:mod:`.model_description`), in FMI 3.0 words: a Real
is a ``Float64``, an Integer an ``Int32``, an Enumeration an ``Enumeration`` of an
``EnumerationType`` (read and written with fmi3Get/SetInt64), a Boolean a ``Boolean``; the
value references are the table's. The file holds UnitDefinitions, TypeDefinitions,
LogCategories (those ``ptac_fmi3.c`` logs under), DefaultExperiment, CoSimulation with its
capability flags (``mightReturnEarlyFromDoStep`` for a controller, see ``ptac_fmi3.c``;
``hasEventMode="false"``), the variables and ModelStructure: each ``Output`` with its
dependencies on inputs, each ``InitialUnknown`` with its dependencies on inputs and
parameters — by value reference, as FMI 3.0 has it. FMI 3.0 keeps the source files out of the
model description: :func:`build_description` writes ``sources/buildDescription.xml``.
"""

from __future__ import annotations

import time
import xml.etree.ElementTree as ET

from ..variables import VariableTable
from .model_description import LOG_CATEGORIES, UNITS, _value

__all__ = ["model_description3", "build_description", "time_vr", "FMI3_TYPES"]

#: The FMI 3.0 element of each table type.
FMI3_TYPES = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "Enumeration": "Enumeration"}


def model_description3(
    table: VariableTable,
    *,
    model: str,
    guid: str,
    description: str,
    experiment: dict | None = None,
    generation_tool: str = "ptac-cosim (native)",
) -> str:
    """The FMI 3.0 modelDescription.xml text of a native FMU.

    Parameters
    ----------
    table : VariableTable
        The FMU's variables (native view).
    model : str
        The model name and modelIdentifier (the binaries' file stem).
    guid : str
        The instantiation token.
    description : str
    experiment : dict, optional
        ``stop_time`` and ``step_size`` of the DefaultExperiment.
    generation_tool : str
    """
    root = ET.Element(
        "fmiModelDescription",
        {
            "fmiVersion": "3.0",
            "modelName": model,
            "instantiationToken": guid,
            "description": description,
            "author": "ptac-cosim",
            "license": "MIT",
            "generationTool": generation_tool,
            "generationDateAndTime": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "variableNamingConvention": "structured",
        },
    )
    ET.SubElement(
        root,
        "CoSimulation",
        {
            "modelIdentifier": model,
            "needsExecutionTool": "false",
            "canBeInstantiatedOnlyOncePerProcess": "false",
            "canGetAndSetFMUState": "true",
            "canSerializeFMUState": "true",
            "providesDirectionalDerivatives": "false",
            "providesAdjointDerivatives": "false",
            "providesPerElementDependencies": "false",
            "canHandleVariableCommunicationStepSize": "true",
            "maxOutputDerivativeOrder": "0",
            "providesIntermediateUpdate": "false",
            "mightReturnEarlyFromDoStep": "true" if table.kind == "controller" else "false",
            "canReturnEarlyAfterIntermediateUpdate": "false",
            "hasEventMode": "false",
            "providesEvaluateDiscreteStates": "false",
        },
    )
    units = ET.SubElement(root, "UnitDefinitions")  # the table's units and time's "s"
    for name in [*table.units, *([] if "s" in table.units else ["s"])]:
        if name not in UNITS:
            raise ValueError(f"unit {name!r} has no definition (known: {', '.join(UNITS)})")
        unit = ET.SubElement(units, "Unit", {"name": name})
        ET.SubElement(unit, "BaseUnit", {k: str(v) for k, v in UNITS[name].items()})
    if table.types:
        types = ET.SubElement(root, "TypeDefinitions")
        for t in table.types:
            enum = ET.SubElement(types, "EnumerationType", {"name": t.name, "description": t.description})
            for value, item in enumerate(t.items):
                ET.SubElement(enum, "Item", {"name": item, "value": str(value)})
    cats = ET.SubElement(root, "LogCategories")
    for name, text in LOG_CATEGORIES.items():
        ET.SubElement(cats, "Category", {"name": name, "description": text.replace("fmi2", "fmi3")})
    exp = {"startTime": "0.0"}
    if experiment:
        if experiment.get("stop_time") is not None:
            exp["stopTime"] = repr(float(experiment["stop_time"]))
        if experiment.get("step_size") is not None:
            exp["stepSize"] = repr(float(experiment["step_size"]))
    ET.SubElement(root, "DefaultExperiment", exp)
    variables = ET.SubElement(root, "ModelVariables")
    ET.SubElement(
        variables,
        "Float64",
        {
            "name": "time",
            "valueReference": str(time_vr(table)),
            "description": "simulation time (reads the end of the last doStep)",
            "causality": "independent",
            "variability": "continuous",
            "unit": "s",
        },
    )
    for var in table.variables:
        if var.type not in FMI3_TYPES:
            raise ValueError(f"variable {var.name}: type {var.type} has no FMI 3.0 form")
        attrs = {"name": var.name, "valueReference": str(var.vr)}
        if var.description:
            attrs["description"] = var.description
        attrs["causality"] = var.causality
        attrs["variability"] = var.variability
        if var.initial is not None:
            attrs["initial"] = var.initial
        if var.declared_type is not None:
            attrs["declaredType"] = var.declared_type
        if var.unit is not None:
            attrs["unit"] = var.unit
        for key in ("min", "max"):
            if getattr(var, key) is not None:
                attrs[key] = _value(getattr(var, key))
        if var.initial != "calculated" and var.start is not None:
            start = var.start
            if var.type == "Enumeration":
                start = table.enum_type(var.declared_type).value(var.start)
            attrs["start"] = _value(start)
        ET.SubElement(variables, FMI3_TYPES[var.type], attrs)
    structure = ET.SubElement(root, "ModelStructure")
    vr = {v.name: v.vr for v in table.variables}
    for var in table.variables:
        if var.causality == "output":
            ET.SubElement(structure, "Output", _unknown(var.vr, [vr[d] for d in var.depends]))
    for var in table.variables:
        if var.causality == "output" and var.initial in ("approx", "calculated"):
            ET.SubElement(structure, "InitialUnknown", _unknown(var.vr, _initial_dependencies(table, var)))
    ET.indent(root, space="  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def time_vr(table: VariableTable) -> int:
    """The value reference of the independent variable ``time``: the one after the table's
    (``ptac_fmi3.c`` reads it as ``ptac_nvars``)."""
    return len(table.variables)


def _unknown(vr: int, dependencies: list[int]) -> dict[str, str]:
    attrs = {"valueReference": str(vr), "dependencies": " ".join(str(d) for d in dependencies)}
    if dependencies:
        attrs["dependenciesKind"] = " ".join("dependent" for _ in dependencies)
    return attrs


def _initial_dependencies(table: VariableTable, var) -> list[int]:
    """What an output depends on at initialization (value references): a plant state on its
    x0[i]; a controller output on its direct inputs and every parameter."""
    vr = {v.name: v.vr for v in table.variables}
    if table.kind == "plant":
        return [vr[f"x0[{var.name[1:]}]"]]
    deps = [vr[d] for d in var.depends]
    deps += [v.vr for v in table.variables if v.causality == "parameter"]
    return sorted(deps)


def build_description(model: str, sources: list[str]) -> str:
    """``sources/buildDescription.xml`` (FMI 3.0): the C99 files an importer compiles, with
    ``sources/`` on the include path (every header is there)."""
    root = ET.Element("fmiBuildDescription", {"fmiVersion": "3.0"})
    config = ET.SubElement(root, "BuildConfiguration", {"modelIdentifier": model})
    files = ET.SubElement(config, "SourceFileSet", {"language": "C99"})
    for name in sources:
        ET.SubElement(files, "SourceFile", {"name": name})
    ET.indent(root, space="  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"
