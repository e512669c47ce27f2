"""SSP 1.0 files (System Structure and Parameterization): write a closed loop, read any system.

An ``.ssp`` file is a zip archive holding ``SystemStructure.ssd`` (the system: components,
their connectors, the connections, parameter bindings, a default experiment), parameter sets
(``.ssv``) and the components' FMUs, here all under ``resources/``.

:func:`export_scenario` (``ptac-cosim export-ssp SCENARIO``) writes a scenario's controller FMU
and plant FMU, one parameter set per component (the scenario's values: the controller's T,
gains, estimator gains and initial estimates; the plant's data and x0) bound to it, the
connections x1..xn → controller, u → plant, the DefaultExperiment (start 0, the scenario's stop
time) and, as an annotation of type :data:`SCHEDULE_ANNOTATION`, the scenario's communication
schedule, so that ``ptac-cosim run FILE.ssp`` runs the same grid as ``ptac-cosim run SCENARIO``.
Other tools ignore that annotation (the SSP standard says they may).

:func:`read_ssp` reads any SSP 1.0 system with FMU components at the top level (fmpy's
``simulate_ssp`` and libcosim accept the same files); every problem — malformed XML, a
missing FMU in the archive, a connection naming an unknown element or connector — is an
:class:`SspError` naming the element, in one line.
"""

from __future__ import annotations

import zipfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from xml.etree import ElementTree as ET

from . import __version__
from .master import Connection

__all__ = [
    "SspError",
    "SspComponent",
    "SspSystem",
    "read_ssp",
    "write_ssp",
    "export_scenario",
    "TARGETS",
    "SCHEDULE_ANNOTATION",
]

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
}
PTAC_NS = "https://ptac-cosim.invalid/ssp/1"
for _prefix, _uri in {**NS, "ptac": PTAC_NS}.items():
    ET.register_namespace(_prefix, _uri)

SSD_NAME = "SystemStructure.ssd"
FMU_TYPE = "application/x-fmu-sharedlibrary"
#: Annotation type of the communication schedule this project's master follows.
SCHEDULE_ANNOTATION = "org.ptac-cosim.schedule"
#: FMU build targets of ``export-ssp --target`` (a native target can be added here).
TARGETS = ("pythonfmu",)
SCHEDULE_KEYS = ("schedule", "dtau", "h_max", "h", "delta")
_TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration")


class SspError(ValueError):
    """An SSP file that cannot be read or run as asked (one line naming the element)."""


def _q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"


@dataclass
class SspComponent:
    """One FMU component of an SSP system.

    Attributes
    ----------
    name : str
        The component (instance) name.
    source : str
        The FMU's path inside the archive (``resources/Model.fmu``).
    connectors : dict
        Connector name → kind (``input``, ``output``, ``parameter`` ...).
    parameters : dict
        Variable name → value from the parameter bindings (typed as the ``.ssv`` says).
    """

    name: str
    source: str
    connectors: dict = field(default_factory=dict)
    parameters: dict = field(default_factory=dict)


@dataclass
class SspSystem:
    """An SSP system as :func:`read_ssp` reads it."""

    path: Path
    name: str
    components: dict  # name -> SspComponent, in document order
    connections: list
    start_time: float = 0.0
    stop_time: float | None = None
    schedule: dict = field(default_factory=dict)

    def extract(self, directory: str | Path) -> dict[str, Path]:
        """Extract every component's FMU into ``directory``; returns component name → ``.fmu`` path."""
        directory = Path(directory)
        out = {}
        with zipfile.ZipFile(self.path) as zf:
            for comp in self.components.values():
                target = directory / comp.name / PurePosixPath(comp.source).name
                target.parent.mkdir(parents=True, exist_ok=True)
                target.write_bytes(zf.read(comp.source))
                out[comp.name] = target
        return out


# ---------------------------------------------------------------------------- reading
def _parse(zf: zipfile.ZipFile, member: str, what: str) -> ET.Element:
    try:
        return ET.fromstring(zf.read(member))
    except KeyError:
        raise SspError(f"{what} {member!r} is not in the archive") from None
    except ET.ParseError as exc:
        raise SspError(f"{member}: malformed XML ({exc})") from None


def _value(kind: str, text: str | None, where: str):
    if text is None:
        raise SspError(f"{where}: <ssv:{kind}> has no value attribute")
    try:
        if kind == "Real":
            return float(text)
        if kind in ("Integer", "Enumeration"):
            return int(text)
        if kind == "Boolean":
            if text not in ("true", "false", "1", "0"):
                raise ValueError(text)
            return text in ("true", "1")
    except ValueError:
        raise SspError(f"{where}: {text!r} is not a valid {kind}") from None
    return text


def _parameter_set(root: ET.Element, where: str) -> dict:
    if root.tag != _q("ssv", "ParameterSet"):
        raise SspError(f"{where}: the root element is <{root.tag}>, not <ssv:ParameterSet>")
    values = {}
    for p in root.findall("ssv:Parameters/ssv:Parameter", NS):
        name = p.get("name")
        if not name:
            raise SspError(f"{where}: a <ssv:Parameter> has no name")
        typed = [c for c in p if c.tag in {_q("ssv", t) for t in _TYPES}]
        if len(typed) != 1:
            raise SspError(f"{where}: parameter {name!r} must have exactly one type element")
        kind = typed[0].tag.split("}", 1)[1]
        values[name] = _value(kind, typed[0].get("value"), f"{where}: parameter {name!r}")
    return values


def _bindings(zf: zipfile.ZipFile, element: ET.Element, where: str) -> dict:
    values: dict = {}
    for b in element.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
        prefix = b.get("prefix", "")
        if b.get("source"):
            src = b.get("source")
            sets = [(_parse(zf, src, f"{where}: parameter set"), f"{where}: {src}")]
        else:
            sets = [
                (s, f"{where}: inline parameter set") for s in b.findall("ssd:ParameterValues/ssv:ParameterSet", NS)
            ]
        for root, label in sets:
            for name, value in _parameter_set(root, label).items():
                if prefix and not name.startswith(prefix):
                    continue
                values[name[len(prefix) :]] = value
    return values


def _float_attr(element: ET.Element, name: str, where: str) -> float | None:
    text = element.get(name)
    if text is None:
        return None
    try:
        return float(text)
    except ValueError:
        raise SspError(f"{where}: {name}={text!r} is not a number") from None


def read_ssp(path: str | Path) -> SspSystem:
    """Read an ``.ssp`` archive: components, connectors, connections, parameter bindings, experiment.

    Parameters
    ----------
    path : str or Path
        The ``.ssp`` file.

    Returns
    -------
    SspSystem

    Raises
    ------
    SspError
        The file is not a zip archive, the SSD is malformed or not SSP 1.0, a component's FMU
        is not in the archive, a connection names an unknown element or connector, or a
        parameter set is malformed (the message names the element).
    """
    path = Path(path)
    if not path.is_file():
        raise SspError(f"{path}: no such SSP file")
    if not zipfile.is_zipfile(path):
        raise SspError(f"{path}: not an SSP archive (not a zip file)")
    with zipfile.ZipFile(path) as zf:
        root = _parse(zf, SSD_NAME, "the system structure")
        if root.tag != _q("ssd", "SystemStructureDescription"):
            raise SspError(f"{SSD_NAME}: the root element is <{root.tag}>, not <ssd:SystemStructureDescription>")
        system = root.find("ssd:System", NS)
        if system is None:
            raise SspError(f"{SSD_NAME}: no <ssd:System> element")
        sys_name = system.get("name") or root.get("name") or path.stem
        names = set(zf.namelist())
        components: dict[str, SspComponent] = {}
        for c in system.findall("ssd:Elements/*", NS):
            tag = c.tag.split("}", 1)[-1]
            label = f"{SSD_NAME}: {tag} {c.get('name')!r}"
            if tag != "Component":
                raise SspError(f"{label}: only FMU components at the top level are supported")
            name, source = c.get("name"), c.get("source")
            if not name or not source:
                raise SspError(f"{SSD_NAME}: a <ssd:Component> needs name and source attributes")
            if c.get("type", FMU_TYPE) != FMU_TYPE:
                raise SspError(f"{label}: type {c.get('type')!r} is not an FMU ({FMU_TYPE})")
            if source not in names:
                raise SspError(f"{label}: its FMU {source!r} is not in the archive")
            if name in components:
                raise SspError(f"{label}: two components have this name")
            connectors = {}
            for k in c.findall("ssd:Connectors/ssd:Connector", NS):
                connectors[k.get("name")] = k.get("kind")
            components[name] = SspComponent(name, source, connectors, _bindings(zf, c, label))
        if not components:
            raise SspError(f"{SSD_NAME}: system {sys_name!r} has no components")
        connections = []
        for k in system.findall("ssd:Connections/ssd:Connection", NS):
            ends = [(k.get("startElement"), k.get("startConnector")), (k.get("endElement"), k.get("endConnector"))]
            text = f"{ends[0][0]}.{ends[0][1]} -> {ends[1][0]}.{ends[1][1]}"
            for elem, conn in ends:
                if elem is None:
                    raise SspError(
                        f"{SSD_NAME}: connection {text}: connections to the system's own connectors are not supported"
                    )
                if elem not in components:
                    raise SspError(f"{SSD_NAME}: connection {text}: unknown element {elem!r}")
                if conn not in components[elem].connectors:
                    raise SspError(f"{SSD_NAME}: connection {text}: element {elem!r} has no connector {conn!r}")
            connections.append(Connection(ends[0][0], ends[0][1], ends[1][0], ends[1][1]))
        experiment = root.find("ssd:DefaultExperiment", NS)
        start, stop = 0.0, None
        if experiment is not None:
            start = _float_attr(experiment, "startTime", f"{SSD_NAME}: DefaultExperiment") or 0.0
            stop = _float_attr(experiment, "stopTime", f"{SSD_NAME}: DefaultExperiment")
        schedule = {}
        for a in root.findall("ssd:Annotations/ssc:Annotation", NS):
            if a.get("type") == SCHEDULE_ANNOTATION:
                s = a.find(f"{{{PTAC_NS}}}Schedule")
                if s is not None:
                    for key in SCHEDULE_KEYS:
                        if key == "schedule" and s.get(key) is not None:
                            schedule[key] = s.get(key)
                        elif s.get(key) is not None:
                            schedule[key] = _float_attr(s, key, f"{SSD_NAME}: annotation {SCHEDULE_ANNOTATION}")
    return SspSystem(path, sys_name, components, connections, start, stop, schedule)


# ---------------------------------------------------------------------------- writing
def _xml_value(kind: str, value) -> str:
    if kind == "Real":
        return repr(float(value))
    if kind in ("Integer", "Enumeration"):
        return str(int(value))
    if kind == "Boolean":
        return "true" if value else "false"
    return str(value)


def _write_ssv(name: str, values: Mapping, variables: Mapping) -> bytes:
    root = ET.Element(_q("ssv", "ParameterSet"), version="1.0", name=name)
    params = ET.SubElement(root, _q("ssv", "Parameters"))
    for var, value in values.items():
        kind = variables[var].type
        p = ET.SubElement(params, _q("ssv", "Parameter"), name=var)
        ET.SubElement(p, _q("ssv", kind if kind != "Enumeration" else "Integer"), value=_xml_value(kind, value))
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
        Each component's name, its ``.fmu`` file (stored as ``resources/<file name>``) and the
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
    from fmpy import read_model_description

    out = Path(out)
    root = ET.Element(
        _q("ssd", "SystemStructureDescription"),
        version="1.0",
        name=name,
        generationTool=f"ptac-cosim {__version__}",
    )
    system = ET.SubElement(
        root, _q("ssd", "System"), name=name, **({"description": description} if description else {})
    )
    elements = ET.SubElement(system, _q("ssd", "Elements"))
    files: dict[str, bytes] = {}
    for comp_name, fmu, values in components:
        fmu = Path(fmu)
        md = read_model_description(str(fmu))
        variables = {v.name: v for v in md.modelVariables}
        unknown = sorted(set(values) - set(variables))
        if unknown:
            raise SspError(f"component {comp_name!r}: {fmu.name} has no variable {unknown[0]!r}")
        source = f"resources/{fmu.name}"
        files[source] = fmu.read_bytes()
        c = ET.SubElement(elements, _q("ssd", "Component"), name=comp_name, type=FMU_TYPE, source=source)
        conns = ET.SubElement(c, _q("ssd", "Connectors"))
        for v in md.modelVariables:
            if v.causality in ("input", "output"):
                k = ET.SubElement(conns, _q("ssd", "Connector"), name=v.name, kind=v.causality)
                ET.SubElement(k, _q("ssc", v.type if v.type in _TYPES[:4] else "Integer"))
        if values:
            ssv = f"resources/{comp_name}.ssv"
            files[ssv] = _write_ssv(f"{comp_name} parameters", values, variables)
            binding = ET.SubElement(ET.SubElement(c, _q("ssd", "ParameterBindings")), _q("ssd", "ParameterBinding"))
            binding.set("type", "application/x-ssp-parameter-set")
            binding.set("source", ssv)
    wires = ET.SubElement(system, _q("ssd", "Connections"))
    for k in connections:
        ET.SubElement(
            wires,
            _q("ssd", "Connection"),
            startElement=k.source,
            startConnector=k.output,
            endElement=k.target,
            endConnector=k.input,
        )
    experiment = ET.SubElement(root, _q("ssd", "DefaultExperiment"), startTime=repr(float(start_time)))
    if stop_time is not None:
        experiment.set("stopTime", repr(float(stop_time)))
    if schedule:
        notes = ET.SubElement(root, _q("ssd", "Annotations"))
        note = ET.SubElement(notes, _q("ssc", "Annotation"), type=SCHEDULE_ANNOTATION)
        ET.SubElement(
            note,
            f"{{{PTAC_NS}}}Schedule",
            {k: (v if isinstance(v, str) else repr(float(v))) for k, v in schedule.items() if v is not None},
        )
    ET.indent(root)
    ssd = ET.tostring(root, encoding="utf-8", xml_declaration=True)
    out.parent.mkdir(parents=True, exist_ok=True)
    partial = out.with_name(f".{out.name}.partial")
    with zipfile.ZipFile(partial, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        zf.writestr(SSD_NAME, ssd)
        for member, data in files.items():
            zf.writestr(member, data)
    partial.replace(out)
    return out


def export_scenario(
    scenario: str | Path,
    out: str | Path | None = None,
    *,
    target: str = "pythonfmu",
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
    target : str
        The FMU build target; only ``pythonfmu`` exists (see :data:`TARGETS`).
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
    from .cosim import CONTROLLER, PLANT, CosimSettings, scenario_system
    from .fmu_build import DEFAULT_OUT
    from .scenario import load_scenario, parse_override

    if target not in TARGETS:
        raise SspError(f"--target {target}: unknown FMU target (available: {', '.join(TARGETS)})")
    pairs = [parse_override(o) if isinstance(o, str) else tuple(o) for o in overrides or []]
    scn = load_scenario(scenario, mode=mode, overrides=pairs, check_conditions=check_conditions)
    base = load_scenario(scenario, check_conditions=False)
    system = scenario_system(scn, base=base, fmu_dir=Path(fmu_dir) if fmu_dir is not None else DEFAULT_OUT)
    settings = CosimSettings.from_scenario(scn)
    schedule = {"schedule": settings.schedule, "dtau": settings.dtau, "h_max": settings.h_max, "h": settings.h}
    schedule["delta"] = scn.delta
    out = Path(out) if out is not None else Path(f"{scn.name}.ssp")
    return write_ssp(
        out,
        name=scn.name,
        description=scn.data.get("description"),
        components=[(n, system.fmus[n], system.start_values.get(n, {})) for n in (CONTROLLER, PLANT)],
        connections=system.connections,
        stop_time=scn.stop_time,
        schedule=schedule,
    )
