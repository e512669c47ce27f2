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

import xml.etree.ElementTree as ET

from ..variables import VariableTable
from .model_description import (
    _add_default_experiment,
    _add_items,
    _add_log_categories,
    _add_units,
    _initial_dependencies,
    _root,
    _type_attributes,
    _unknown,
    _variable_attributes,
    _xml_text,
)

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
    root = _root(
        "3.0", model, token=("instantiationToken", guid), description=description, generation_tool=generation_tool
    )
    _add_cosimulation(root, model, controller=table.kind == "controller")
    _add_units(root, [*table.units, *([] if "s" in table.units else ["s"])])  # the table's and time's "s"
    if table.types:
        types = ET.SubElement(root, "TypeDefinitions")
        for t in table.types:
            _add_items(ET.SubElement(types, "EnumerationType", {"name": t.name, "description": t.description}), t.items)
    _add_log_categories(root, "fmi3")
    _add_default_experiment(root, experiment)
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
        ET.SubElement(variables, FMI3_TYPES[var.type], {**_variable_attributes(var), **_type_attributes(table, var)})
    structure = ET.SubElement(root, "ModelStructure")
    vr = {v.name: v.vr for v in table.variables}
    for var in table.variables:
        if var.causality == "output":
            ET.SubElement(structure, "Output", _unknown("valueReference", var.vr, [vr[d] for d in var.depends]))
    for var in table.variables:
        if var.causality == "output" and var.initial in ("approx", "calculated"):
            deps = _initial_dependencies(table, var, vr)
            ET.SubElement(structure, "InitialUnknown", _unknown("valueReference", var.vr, deps))
    return _xml_text(root)


def _add_cosimulation(root: ET.Element, model: str, *, controller: bool) -> None:
    """FMI 3.0's ``CoSimulation`` element: the capability flags (a controller may return early
    from doStep, see ``ptac_fmi3.c``)."""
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
            "mightReturnEarlyFromDoStep": "true" if controller else "false",
            "canReturnEarlyAfterIntermediateUpdate": "false",
            "hasEventMode": "false",
            "providesEvaluateDiscreteStates": "false",
        },
    )


def time_vr(table: VariableTable) -> int:
    """The value reference of the independent variable ``time``: the one after the table's
    (``ptac_fmi3.c`` reads it as ``ptac_nvars``)."""
    return len(table.variables)


def build_description(model: str, sources: list[str]) -> str:
    """``sources/buildDescription.xml`` (FMI 3.0): the C99 files an importer compiles, with
    ``sources/`` on the include path (every header is there)."""
    root = ET.Element("fmiBuildDescription", {"fmiVersion": "3.0"})
    config = ET.SubElement(root, "BuildConfiguration", {"modelIdentifier": model})
    files = ET.SubElement(config, "SourceFileSet", {"language": "C99"})
    for name in sources:
        ET.SubElement(files, "SourceFile", {"name": name})
    return _xml_text(root)
