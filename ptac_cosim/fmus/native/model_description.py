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
    root = _root("2.0", model, token=("guid", guid), description=description, generation_tool=generation_tool)
    _add_cosimulation(root, model, sources)
    if table.units:
        _add_units(root, table.units)
    if table.types:
        types = ET.SubElement(root, "TypeDefinitions")
        for t in table.types:
            simple = ET.SubElement(types, "SimpleType", {"name": t.name, "description": t.description})
            _add_items(ET.SubElement(simple, "Enumeration"), t.items)
    _add_log_categories(root, "fmi2")
    _add_default_experiment(root, experiment)
    variables = ET.SubElement(root, "ModelVariables")
    for var in table.variables:
        sv = ET.SubElement(variables, "ScalarVariable", _variable_attributes(var))
        ET.SubElement(sv, var.type, _type_attributes(table, var))
    _add_model_structure(root, table)
    return _xml_text(root)


def _add_cosimulation(root: ET.Element, model: str, sources: list[str]) -> None:
    """FMI 2.0's ``CoSimulation`` element: the capability flags and the ``SourceFiles``."""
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


def _add_model_structure(root: ET.Element, table: VariableTable) -> None:
    """FMI 2.0's ``ModelStructure``: the outputs and the InitialUnknowns with their dependencies,
    by index (1-based position in ModelVariables)."""
    structure = ET.SubElement(root, "ModelStructure")
    index = _index(table)
    outputs = ET.SubElement(structure, "Outputs")
    for var in table.variables:
        if var.causality == "output":
            ET.SubElement(outputs, "Unknown", _unknown("index", index[var.name], [index[d] for d in var.depends]))
    initial = [v for v in table.variables if v.causality == "output" and v.initial in ("approx", "calculated")]
    if initial:
        unknowns = ET.SubElement(structure, "InitialUnknowns")
        for var in initial:
            deps = _initial_dependencies(table, var, index)
            ET.SubElement(unknowns, "Unknown", _unknown("index", index[var.name], deps))


# --- the parts FMI 2.0 and FMI 3.0 descriptions share (model_description3 uses them too) -------


def _root(
    fmi_version: str, model: str, *, token: tuple[str, str], description: str, generation_tool: str
) -> ET.Element:
    """The ``fmiModelDescription`` element; ``token`` is the version's (attribute, value) of the
    GUID (FMI 2.0 ``guid``, FMI 3.0 ``instantiationToken``)."""
    return ET.Element(
        "fmiModelDescription",
        {
            "fmiVersion": fmi_version,
            "modelName": model,
            token[0]: token[1],
            "description": description,
            "author": "ptac-cosim",
            "license": "MIT",
            "generationTool": generation_tool,
            "generationDateAndTime": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "variableNamingConvention": "structured",
        },
    )


def _add_units(root: ET.Element, names) -> None:
    """``UnitDefinitions``: each unit with its SI base-unit exponents (:data:`UNITS`)."""
    units = ET.SubElement(root, "UnitDefinitions")
    for name in names:
        if name not in UNITS:
            raise ValueError(f"unit {name!r} has no definition (known: {', '.join(UNITS)})")
        unit = ET.SubElement(units, "Unit", {"name": name})
        ET.SubElement(unit, "BaseUnit", {k: str(v) for k, v in UNITS[name].items()})


def _add_items(enum: ET.Element, items) -> None:
    """An enumeration's ``Item`` elements, valued 0, 1, ... in the table's order."""
    for value, item in enumerate(items):
        ET.SubElement(enum, "Item", {"name": item, "value": str(value)})


def _add_log_categories(root: ET.Element, api: str) -> None:
    """``LogCategories`` (:data:`LOG_CATEGORIES`), their statuses named for the ``api``
    (``"fmi2"``, ``"fmi3"``)."""
    cats = ET.SubElement(root, "LogCategories")
    for name, text in LOG_CATEGORIES.items():
        ET.SubElement(cats, "Category", {"name": name, "description": text.replace("fmi2", api)})


def _add_default_experiment(root: ET.Element, experiment: dict | None) -> None:
    """``DefaultExperiment``: start 0, and the ``stop_time`` and ``step_size`` given."""
    exp = {"startTime": "0.0"}
    if experiment:
        if experiment.get("stop_time") is not None:
            exp["stopTime"] = repr(float(experiment["stop_time"]))
        if experiment.get("step_size") is not None:
            exp["stepSize"] = repr(float(experiment["step_size"]))
    ET.SubElement(root, "DefaultExperiment", exp)


def _variable_attributes(var) -> dict[str, str]:
    """A variable's name, value reference, description, causality, variability and initial."""
    attrs = {"name": var.name, "valueReference": str(var.vr)}
    if var.description:
        attrs["description"] = var.description
    attrs["causality"] = var.causality
    attrs["variability"] = var.variability
    if var.initial is not None:
        attrs["initial"] = var.initial
    return attrs


def _type_attributes(table: VariableTable, var) -> dict[str, str]:
    """A variable's declared type, unit, min, max and start (an enumeration's as its value;
    none for a calculated one)."""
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
    return typed


def _unknown(key: str, ref: int, dependencies: list[int]) -> dict[str, str]:
    """An output's or initial unknown's attributes: ``key`` (``index``, FMI 3.0
    ``valueReference``) and its dependencies, each ``dependent``."""
    attrs = {key: str(ref), "dependencies": " ".join(str(d) for d in dependencies)}
    if dependencies:
        attrs["dependenciesKind"] = " ".join("dependent" for _ in dependencies)
    return attrs


def _initial_dependencies(table: VariableTable, var, ref: dict[str, int]) -> list[int]:
    """What an output depends on at initialization, as ``ref`` numbers the variables (FMI 2.0
    index, FMI 3.0 value reference): a plant state on its x0[i]; a controller output on its
    direct inputs and every parameter (the law and its start values)."""
    if table.kind == "plant":
        return [ref[f"x0[{var.name[1:]}]"]]
    deps = [ref[d] for d in var.depends]
    deps += [ref[v.name] for v in table.variables if v.causality == "parameter"]
    return sorted(deps)


def _xml_text(root: ET.Element) -> str:
    """The document's text: the XML declaration and ``root`` indented by two spaces."""
    ET.indent(root, space="  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"
