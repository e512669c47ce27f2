"""Writing SSP 1.0 files: :func:`write_ssp` for any FMU components, :func:`export_scenario` for a
scenario's closed loop (``ptac-cosim export-ssp``); see :mod:`ptac_cosim.ssp.files` for the layout.

FMI 3.0 components: SSP 1.0 types parameters as FMI 2.0 does, so an FMI 3.0 FMU's Float64 is
written as ``ssv:Real``, its Int32 as ``ssv:Integer`` (:data:`SSV_TYPES`); the component stays an
``application/x-fmu-sharedlibrary``. This project's master runs such a file (``ptac-cosim run
FILE.ssp``); an SSP 1.0 tool that imports FMI 2.0 only will not load the FMI 3.0 FMUs.
"""

from __future__ import annotations

import zipfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from xml.etree import ElementTree as ET

from ..config.version import __version__
from ..cosim.master import Connection
from .files import FMU_TYPE, PTAC_NS, SCHEDULE_ANNOTATION, SSD_NAME, TARGETS, SspError, qname

__all__ = ["write_ssp", "export_scenario", "SSV_TYPES"]

#: The SSP 1.0 parameter type of each FMI variable type (FMI 2.0 and 3.0 names).
SSV_TYPES = {
    "Real": "Real",
    "Float64": "Real",
    "Integer": "Integer",
    "Int32": "Integer",
    "Enumeration": "Integer",
    "Boolean": "Boolean",
    "String": "String",
}


def _xml_value(kind: str, value) -> str:
    if kind in ("Real", "Float64"):
        return repr(float(value))
    if kind in ("Integer", "Int32", "Enumeration"):
        return str(int(value))
    if kind == "Boolean":
        return "true" if value else "false"
    return str(value)


def _enum_item_value(variable, item: str) -> int:
    """The value of an Enumeration variable's item given by name (SSP 1.0 writes it as an Integer)."""
    items = list(variable.declaredType.items) if variable.declaredType is not None else []
    for it in items:
        if it.name == item:
            return int(it.value)
    known = ", ".join(it.name for it in items)
    raise SspError(f"parameter {variable.name!r} = {item!r}: not an item of its Enumeration ({known})")


def _write_ssv(name: str, values: Mapping, variables: Mapping) -> bytes:
    root = ET.Element(qname("ssv", "ParameterSet"), version="1.0", name=name)
    params = ET.SubElement(root, qname("ssv", "Parameters"))
    for var, value in values.items():
        kind = variables[var].type
        if kind not in SSV_TYPES:
            raise SspError(f"parameter {var!r}: FMI type {kind} has no SSP 1.0 parameter type")
        if kind == "Enumeration" and isinstance(value, str):  # an item by name (the native FMUs' mode)
            value = _enum_item_value(variables[var], value)
        p = ET.SubElement(params, qname("ssv", "Parameter"), name=var)
        ET.SubElement(p, qname("ssv", SSV_TYPES[kind]), value=_xml_value(kind, value))
    ET.indent(root)
    return ET.tostring(root, encoding="utf-8", xml_declaration=True)


def write_ssp(
    out: str | Path,
    *,
    name: str,
    components: Sequence[tuple[str, str | Path, Mapping]],
    connections: Sequence[Connection],
    start_time: float = 0.0,
    stop_time: float | None = None,
    schedule: Mapping | None = None,
    description: str | None = None,
) -> Path:
    """Write an ``.ssp`` archive of FMU components.

    Parameters
    ----------
    out : str or Path
        The ``.ssp`` file to write.
    name : str
        The system's name.
    components : sequence of (name, fmu, parameters)
        Each component's name, its ``.fmu`` file (stored as ``resources/<file name>``, or
        ``resources/<component>/<file name>`` when another FMU has that name) and the
        parameter values (variable → value) of its parameter set ``resources/<name>.ssv``.
        Its connectors are the FMU's inputs and outputs.
    connections : sequence of Connection
    start_time, stop_time : float
        The DefaultExperiment.
    schedule : mapping, optional
        The communication schedule (``schedule``, ``dtau``, ``h_max``, ``h``, ``delta``) as a
        :data:`SCHEDULE_ANNOTATION` annotation.
    description : str, optional

    Returns
    -------
    Path
    """
    out = Path(out)
    root = ET.Element(
        qname("ssd", "SystemStructureDescription"),
        version="1.0",
        name=name,
        generationTool=f"ptac-cosim {__version__}",
    )
    system = ET.SubElement(
        root, qname("ssd", "System"), name=name, **({"description": description} if description else {})
    )
    elements = ET.SubElement(system, qname("ssd", "Elements"))
    files: dict[str, bytes] = {}
    for comp_name, fmu, values in components:
        _add_component(elements, files, comp_name, Path(fmu), values)
    wires = ET.SubElement(system, qname("ssd", "Connections"))
    for k in connections:
        ET.SubElement(
            wires,
            qname("ssd", "Connection"),
            startElement=k.source,
            startConnector=k.output,
            endElement=k.target,
            endConnector=k.input,
        )
    _add_experiment(root, start_time, stop_time, schedule)
    ET.indent(root)
    _write_archive(out, ET.tostring(root, encoding="utf-8", xml_declaration=True), files)
    return out


def _add_experiment(root: ET.Element, start_time: float, stop_time: float | None, schedule: Mapping | None) -> None:
    """The ``<ssd:DefaultExperiment>`` and, given, the schedule's :data:`SCHEDULE_ANNOTATION`."""
    experiment = ET.SubElement(root, qname("ssd", "DefaultExperiment"), startTime=repr(float(start_time)))
    if stop_time is not None:
        experiment.set("stopTime", repr(float(stop_time)))
    if schedule:
        notes = ET.SubElement(root, qname("ssd", "Annotations"))
        note = ET.SubElement(notes, qname("ssc", "Annotation"), type=SCHEDULE_ANNOTATION)
        ET.SubElement(
            note,
            f"{{{PTAC_NS}}}Schedule",
            {k: (v if isinstance(v, str) else repr(float(v))) for k, v in schedule.items() if v is not None},
        )


def _add_component(elements: ET.Element, files: dict[str, bytes], comp_name: str, fmu: Path, values: Mapping) -> None:
    """One FMU component: its ``<ssd:Component>`` with the connectors (the FMU's inputs and
    outputs) and, with ``values``, its parameter set; the archive's members go to ``files``."""
    from fmpy import read_model_description

    md = read_model_description(str(fmu))
    variables = {v.name: v for v in md.modelVariables}
    unknown = sorted(set(values) - set(variables))
    if unknown:
        raise SspError(f"component {comp_name!r}: {fmu.name} has no variable {unknown[0]!r}")
    data = fmu.read_bytes()
    source = f"resources/{fmu.name}"
    if files.get(source, data) != data:  # another FMU of the same file name
        source = f"resources/{comp_name}/{fmu.name}"
    files[source] = data
    c = ET.SubElement(elements, qname("ssd", "Component"), name=comp_name, type=FMU_TYPE, source=source)
    conns = ET.SubElement(c, qname("ssd", "Connectors"))
    for v in md.modelVariables:
        if v.causality in ("input", "output"):
            k = ET.SubElement(conns, qname("ssd", "Connector"), name=v.name, kind=v.causality)
            ET.SubElement(k, qname("ssc", SSV_TYPES.get(v.type, "Integer")))
    if values:
        ssv = f"resources/{comp_name}.ssv"
        files[ssv] = _write_ssv(f"{comp_name} parameters", values, variables)
        bindings = ET.SubElement(c, qname("ssd", "ParameterBindings"))
        binding = ET.SubElement(bindings, qname("ssd", "ParameterBinding"))
        binding.set("type", "application/x-ssp-parameter-set")
        binding.set("source", ssv)


def _write_archive(out: Path, ssd: bytes, files: Mapping[str, bytes]) -> None:
    """The ``.ssp`` zip: ``SystemStructure.ssd`` and the members, written beside ``out`` and
    moved onto it when complete."""
    out.parent.mkdir(parents=True, exist_ok=True)
    partial = out.with_name(f".{out.name}.partial")
    with zipfile.ZipFile(partial, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        zf.writestr(SSD_NAME, ssd)
        for member, data in files.items():
            zf.writestr(member, data)
    partial.replace(out)


def export_scenario(
    scenario: str | Path,
    out: str | Path | None = None,
    *,
    target: str | None = None,
    mode: str | None = None,
    overrides: list | None = None,
    fmu_dir: str | Path | None = None,
    check_conditions: bool = True,
) -> Path:
    """Write a scenario's closed loop as one ``.ssp`` file (``ptac-cosim export-ssp``).

    Parameters
    ----------
    scenario : str or Path
        A shipped scenario name or a scenario ``.toml``.
    out : str or Path, optional
        The ``.ssp`` file (default ``<scenario>.ssp``).
    target : {"pythonfmu", "native"}, optional
        The FMU build target (:data:`TARGETS`); default: the scenario's ``[cosim] target``,
        else ``pythonfmu``. Native FMUs need nothing on the importing machine.
    mode, overrides, check_conditions
        As for ``ptac-cosim run`` (``--mode``, ``--set``, ``--no-check-conditions``).
    fmu_dir : str or Path, optional
        Where the FMUs are built, on demand (default ``build/fmus``).

    Returns
    -------
    Path
        The written file.

    Raises
    ------
    SspError
        An unknown target.
    """
    from ..config.experiment import experiment
    from ..cosim.system import CONTROLLER, PLANT, experiment_system
    from ..fmus.build import DEFAULT_OUT
    from ..fmus.parameters import controller_starts, plant_starts

    if target is not None and target not in TARGETS:
        raise SspError(f"--target {target}: unknown FMU target (available: {', '.join(TARGETS)})")
    exp = experiment(scenario, mode=mode, overrides=overrides, check_conditions=check_conditions, target=target)
    scn, settings = exp.scenario, exp.settings
    system = experiment_system(exp, fmu_dir=Path(fmu_dir) if fmu_dir is not None else DEFAULT_OUT)
    # the FMUs' values without the schedule's: the file carries its schedule itself (ssp.run tells the controller)
    starts = {CONTROLLER: controller_starts(exp), PLANT: plant_starts(exp)}
    schedule = {"schedule": settings.schedule, "dtau": settings.dtau, "h_max": settings.h_max, "h": settings.h}
    schedule["delta"] = scn.delta
    out = Path(out) if out is not None else Path(f"{scn.name}.ssp")
    return write_ssp(
        out,
        name=scn.name,
        description=scn.data.get("description"),
        components=[(n, system.fmus[n], starts[n]) for n in (CONTROLLER, PLANT)],
        connections=system.connections,
        stop_time=scn.stop_time,
        schedule=schedule,
    )
