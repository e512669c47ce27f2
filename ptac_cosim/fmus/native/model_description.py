"""The native FMUs' modelDescription.xml, written from the variable table (FMI 2.0, complete).

UnitDefinitions (every unit the table uses, with its SI base-unit exponents), TypeDefinitions
(the Enumerations), LogCategories (those ``ptac_fmi2.c`` logs under), DefaultExperiment
(start 0; stop time and step size where the scenario gives them), CoSimulation with its
capability flags and SourceFiles, the variables, and ModelStructure: the outputs with their
direct dependencies on inputs (a controller's outputs depend on x1..xn, a plant's states on
no input) and the InitialUnknowns (the outputs, ``initial="calculated"``) with theirs (inputs
and parameters).
"""

from __future__ import annotations

import time
import xml.etree.ElementTree as ET

from ..variables import VariableTable

__all__ = ["model_description", "UNITS", "LOG_CATEGORIES"]

#: SI base-unit exponents of the units a table may use.
UNITS = {
    "1": {},
    "s": {"s": 1},
    "1/s": {"s": -1},
    "1/s2": {"s": -2},
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
    "rad/s2": {"rad": 1, "s": -2},
}
#: The log categories of ptac_fmi2.c (the pythonfmu FMUs' categories).
LOG_CATEGORIES = {
    "logStatusWarning": "Log messages with fmi2Warning status.",
    "logStatusDiscard": "Log messages with fmi2Discard status.",
    "logStatusError": "Log messages with fmi2Error status.",
    "logStatusFatal": "Log messages with fmi2Fatal status.",
    "logAll": "Log all messages.",
}


def _value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _index(table: VariableTable) -> dict[str, int]:
    return {v.name: i + 1 for i, v in enumerate(table.variables)}


def model_description(
    table: VariableTable,
    *,
    model: str,
    guid: str,
    description: str,
    sources: list[str],
    experiment: dict | None = None,
    generation_tool: str = "ptac-cosim (native)",
) -> str:
    """The modelDescription.xml text of a native FMU.

    Parameters
    ----------
    table : VariableTable
        The FMU's variables (native view).
    model : str
        The model name and modelIdentifier (the binaries' file stem).
    guid : str
    description : str
    sources : list of str
        The C files of ``sources/`` an importer compiles (``SourceFiles``).
    experiment : dict, optional
        ``stop_time`` and ``step_size`` of the DefaultExperiment.
    generation_tool : str
    """
    root = ET.Element(
        "fmiModelDescription",
        {
            "fmiVersion": "2.0",
            "modelName": model,
            "guid": guid,
            "description": description,
            "author": "ptac-cosim",
            "license": "MIT",
            "generationTool": generation_tool,
            "generationDateAndTime": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "variableNamingConvention": "structured",
        },
    )
    cs = ET.SubElement(
        root,
        "CoSimulation",
        {
            "modelIdentifier": model,
            "needsExecutionTool": "false",
            "canHandleVariableCommunicationStepSize": "true",
            "canInterpolateInputs": "false",
            "maxOutputDerivativeOrder": "0",
            "canRunAsynchronuously": "false",
            "canBeInstantiatedOnlyOncePerProcess": "false",
            "canNotUseMemoryManagementFunctions": "false",
            "canGetAndSetFMUstate": "true",
            "canSerializeFMUstate": "true",
            "providesDirectionalDerivative": "false",
        },
    )
    files = ET.SubElement(cs, "SourceFiles")
    for name in sources:
        ET.SubElement(files, "File", {"name": name})
    if table.units:
        units = ET.SubElement(root, "UnitDefinitions")
        for name in table.units:
            if name not in UNITS:
                raise ValueError(f"unit {name!r} has no definition (known: {', '.join(UNITS)})")
            unit = ET.SubElement(units, "Unit", {"name": name})
            ET.SubElement(unit, "BaseUnit", {k: str(v) for k, v in UNITS[name].items()})
    if table.types:
        types = ET.SubElement(root, "TypeDefinitions")
        for t in table.types:
            simple = ET.SubElement(types, "SimpleType", {"name": t.name, "description": t.description})
            enum = ET.SubElement(simple, "Enumeration")
            for value, item in enumerate(t.items):
                ET.SubElement(enum, "Item", {"name": item, "value": str(value)})
    cats = ET.SubElement(root, "LogCategories")
    for name, text in LOG_CATEGORIES.items():
        ET.SubElement(cats, "Category", {"name": name, "description": text})
    exp = {"startTime": "0.0"}
    if experiment:
        if experiment.get("stop_time") is not None:
            exp["stopTime"] = repr(float(experiment["stop_time"]))
        if experiment.get("step_size") is not None:
            exp["stepSize"] = repr(float(experiment["step_size"]))
    ET.SubElement(root, "DefaultExperiment", exp)
    variables = ET.SubElement(root, "ModelVariables")
    for var in table.variables:
        attrs = {"name": var.name, "valueReference": str(var.vr)}
        if var.description:
            attrs["description"] = var.description
        attrs["causality"] = var.causality
        attrs["variability"] = var.variability
        if var.initial is not None:
            attrs["initial"] = var.initial
        sv = ET.SubElement(variables, "ScalarVariable", attrs)
        typed: dict[str, str] = {}
        if var.declared_type is not None:
            typed["declaredType"] = var.declared_type
        if var.unit is not None:
            typed["unit"] = var.unit
        for key in ("min", "max"):
            if getattr(var, key) is not None:
                typed[key] = _value(getattr(var, key))
        if var.initial != "calculated" and var.start is not None:
            start = var.start
            if var.type == "Enumeration":
                start = table.enum_type(var.declared_type).value(var.start)
            typed["start"] = _value(start)
        ET.SubElement(sv, var.type, typed)
    structure = ET.SubElement(root, "ModelStructure")
    index = _index(table)
    outputs = ET.SubElement(structure, "Outputs")
    for var in table.variables:
        if var.causality == "output":
            ET.SubElement(outputs, "Unknown", _unknown(index[var.name], [index[d] for d in var.depends]))
    initial = [v for v in table.variables if v.causality == "output" and v.initial in ("approx", "calculated")]
    if initial:
        unknowns = ET.SubElement(structure, "InitialUnknowns")
        for var in initial:
            ET.SubElement(unknowns, "Unknown", _unknown(index[var.name], _initial_dependencies(table, var)))
    ET.indent(root, space="  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def _unknown(index: int, dependencies: list[int]) -> dict[str, str]:
    attrs = {"index": str(index), "dependencies": " ".join(str(d) for d in dependencies)}
    if dependencies:
        attrs["dependenciesKind"] = " ".join("dependent" for _ in dependencies)
    return attrs


def _initial_dependencies(table: VariableTable, var) -> list[int]:
    """What an output depends on at initialization: a plant state on its x0[i]; a controller
    output on its direct inputs and every parameter (the law and its start values)."""
    index = _index(table)
    if table.kind == "plant":
        return [index[f"x0[{var.name[1:]}]"]]
    deps = [index[d] for d in var.depends]
    deps += [index[v.name] for v in table.variables if v.causality == "parameter"]
    return sorted(deps)
