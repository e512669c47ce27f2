"""SSP 1.0 files (System Structure and Parameterization): write a closed loop, read any system.

An ``.ssp`` file is a zip archive holding ``SystemStructure.ssd`` (the system: components,
their connectors, the connections, parameter bindings, a default experiment), parameter sets
(``.ssv``) and the components' FMUs, here all under ``resources/``.

:func:`ptac_cosim.ssp.export.export_scenario` (``ptac-cosim export-ssp SCENARIO``) writes a scenario's controller FMU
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
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from xml.etree import ElementTree as ET

from ..cosim.master import Connection
from ..fmus.build import BACKENDS

__all__ = ["SspError", "SspComponent", "SspSystem", "read_ssp", "TARGETS", "SCHEDULE_ANNOTATION", "NS", "PTAC_NS"]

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
#: FMU build targets of ``export-ssp --target``: the FMU backends (one place: config.settings.TARGETS).
TARGETS = BACKENDS
SCHEDULE_KEYS = ("schedule", "dtau", "h_max", "h", "delta")
VALUE_TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration")


class SspError(ValueError):
    """An SSP file that cannot be read or run as asked (one line naming the element)."""


def qname(prefix: str, tag: str) -> str:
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
    if root.tag != qname("ssv", "ParameterSet"):
        raise SspError(f"{where}: the root element is <{root.tag}>, not <ssv:ParameterSet>")
    values = {}
    for p in root.findall("ssv:Parameters/ssv:Parameter", NS):
        name = p.get("name")
        if not name:
            raise SspError(f"{where}: a <ssv:Parameter> has no name")
        typed = [c for c in p if c.tag in {qname("ssv", t) for t in VALUE_TYPES}]
        if len(typed) != 1:
            raise SspError(f"{where}: parameter {name!r} must have exactly one type element")
        kind = typed[0].tag.split("}", 1)[1]
        values[name] = _value(kind, typed[0].get("value"), f"{where}: parameter {name!r}")
    return values


def _bindings(zf: zipfile.ZipFile, element: ET.Element, where: str) -> dict:
    values: dict = {}
    for b in element.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
        if b.find("ssd:ParameterMapping", NS) is not None:
            raise SspError(f"{where}: parameter mappings (ssd:ParameterMapping) are not supported")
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
        if root.tag != qname("ssd", "SystemStructureDescription"):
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
        # the system's own bindings name component.variable; they override the components' own
        for name, value in _bindings(zf, system, f"{SSD_NAME}: System {sys_name!r}").items():
            comp, _, var = name.partition(".")
            if comp not in components or not var:
                raise SspError(f"{SSD_NAME}: System {sys_name!r}: parameter {name!r} names no component.variable")
            components[comp].parameters[var] = value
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
            transformed = [c.tag.split("}", 1)[-1] for c in k if "Transformation" in c.tag]
            if transformed:
                raise SspError(f"{SSD_NAME}: connection {text}: {transformed[0]} is not supported")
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
