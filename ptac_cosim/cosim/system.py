"""The FMUs of an experiment, built on demand and wired into a co-simulation system.

:func:`experiment_system` builds (only what changed) the controller FMU and the plant FMU of an
:class:`~ptac_cosim.config.experiment.Experiment` — or takes the plant FMU of one's own — and connects
them by name (x1..xn → controller inputs, u → plant input). This module only wires: what each
FMU is told for a run — the controller's parameters and the values its schedule implies, the
plant's data and x(0) — comes from the FMU layer (:mod:`ptac_cosim.fmus.parameters`), asked once
per FMU by :func:`start_values`.
"""

from __future__ import annotations

from pathlib import Path

from ..config.errors import ConfigurationError
from ..fmus.build import DEFAULT_OUT, experiment_fmus
from ..fmus.parameters import controller_starts, plant_starts
from .master import Connection, CoSimulation

__all__ = [
    "CONTROLLER",
    "PLANT",
    "experiment_system",
    "fmu_system",
    "start_values",
    "default_record",
    "record_names",
]

CONTROLLER, PLANT = "controller", "plant"


def experiment_system(exp, *, fmu_dir: Path = DEFAULT_OUT) -> CoSimulation:
    """The experiment's controller FMU and plant FMU (built on demand by the FMU layer,
    :func:`~ptac_cosim.fmus.build.experiment_fmus`: its ``settings.target`` build and
    ``settings.fmi_version``; native ones under ``fmu_dir/native``, FMI 3.0 ``fmu_dir/native/fmi3``)
    connected by name, the scenario's and the experiment's ``connect`` pairs (``OUT=IN``) adding
    or replacing connections.

    Raises
    ------
    ConfigurationError
        The FMUs cannot be wired (unknown variable, unconnected input, a plant with more outputs
        than the controller measures).
    """
    fmus = experiment_fmus(exp, fmu_dir)
    return fmu_system(fmus.controller, fmus.plant, connect=list(fmus.connect))


def start_values(exp, system: CoSimulation) -> dict:
    """Every FMU's start values for a run of ``exp`` on ``system`` (one of its FMU pair, e.g.
    kept across runs): the FMU layer's, asked once per FMU (:func:`~ptac_cosim.fmus.parameters.
    controller_starts` with the controller FMU's variables, :func:`~ptac_cosim.fmus.parameters.
    plant_starts`), over whatever start values ``system`` was made with."""
    ctrl = controller_starts(exp, system.variables[CONTROLLER])
    plant = plant_starts(exp)
    kept = system.start_values
    return {CONTROLLER: {**kept.get(CONTROLLER, {}), **ctrl}, PLANT: {**kept.get(PLANT, {}), **plant}}


def fmu_system(
    controller: str | Path,
    plant: str | Path,
    *,
    start_values: dict | None = None,
    connect: list[str] | None = None,
) -> CoSimulation:
    """A controller FMU and a plant FMU, already built, connected by name (x1..xn → controller
    inputs, u → plant input), ``connect`` pairs ``OUT=IN`` adding or replacing connections."""
    fmus = {CONTROLLER: Path(controller), PLANT: Path(plant)}
    start = dict(start_values or {})
    probe = CoSimulation(fmus, [], start_values=start)
    outs = {inst: {v for v, d in probe.variables[inst].items() if d.causality == "output"} for inst in fmus}
    ins = {inst: {v for v, d in probe.variables[inst].items() if d.causality == "input"} for inst in fmus}
    conns: dict[tuple[str, str], Connection] = {}
    for src, dst in ((PLANT, CONTROLLER), (CONTROLLER, PLANT)):
        for name in sorted(outs[src] & ins[dst]):
            conns[(dst, name)] = Connection(src, name, dst, name)
    for pair in connect or []:
        if "=" not in pair:
            raise ConfigurationError(f"--connect {pair!r}: expected OUT=IN")
        out, inp = (s.strip() for s in pair.split("=", 1))
        if out in outs[PLANT] and inp in ins[CONTROLLER]:
            conns[(CONTROLLER, inp)] = Connection(PLANT, out, CONTROLLER, inp)
        elif out in outs[CONTROLLER] and inp in ins[PLANT]:
            conns[(PLANT, inp)] = Connection(CONTROLLER, out, PLANT, inp)
        else:
            raise ConfigurationError(
                f"--connect {pair}: {out!r} must be an output of one FMU and {inp!r} an input of the other "
                f"(plant outputs: {', '.join(sorted(outs[PLANT]))}; plant inputs: {', '.join(sorted(ins[PLANT]))}; "
                f"controller inputs: {', '.join(sorted(ins[CONTROLLER]))})"
            )
    system = CoSimulation(fmus, list(conns.values()), order=[CONTROLLER, PLANT], start_values=start)
    missing = system.unconnected_inputs()
    if missing:
        raise ConfigurationError(
            f"unconnected inputs: {', '.join(missing)} — the plant's variables do not match the controller's; "
            "wire them with --connect OUT=IN"
        )
    measured = {c.output for c in system.connections if c.source == PLANT and c.target == CONTROLLER}
    real_outs = sorted(
        v for v, d in probe.variables[PLANT].items() if d.causality == "output" and d.type in ("Real", "Float64")
    )
    extra = [v for v in real_outs if v not in measured]
    if extra:
        n = sum(1 for c in system.connections if c.target == CONTROLLER)
        raise ConfigurationError(
            f"the plant FMU {Path(plant).name} has {len(real_outs)} outputs ({', '.join(real_outs)}), the controller "
            f"measures n = {n} states ({', '.join(sorted(ins[CONTROLLER]))}): {', '.join(extra)} would go unused — "
            "a plant of another order needs a controller of that order ([controller] n and phi)"
        )
    return system


def default_record(system: CoSimulation) -> list[str]:
    """States, u, estimates, μ, the diagnostics and h_next — whatever the FMUs offer."""
    ctrl = [v for v, d in system.variables[CONTROLLER].items() if d.causality == "output"]
    inputs = [c.input for c in system.connections if c.target == CONTROLLER]
    return [*(f"{CONTROLLER}.{x}" for x in inputs), *ctrl]


def field_name(name: str) -> str:
    """A recorded variable's column: ``controller.u`` → ``u`` (other instances keep their prefix)."""
    return name.split(".", 1)[1] if name.startswith(f"{CONTROLLER}.") else name


def record_names(system: CoSimulation, record) -> list[str]:
    """What a run records: ``record`` (default :func:`default_record`), the measured states
    always first.

    Raises
    ------
    ConfigurationError
        A name given twice (as given and as ``controller.<name>``).
    """
    rec = list(record) if record else default_record(system)
    states = [f"{CONTROLLER}.{c.input}" for c in system.connections if c.target == CONTROLLER]
    rec = [*(x for x in states if x not in rec and field_name(x) not in rec), *rec]
    fields = [field_name(n) for n in rec]
    dup = sorted({f for f in fields if fields.count(f) > 1})
    if dup:
        raise ConfigurationError(f"--record names {dup[0]!r} twice (as given and as controller.{dup[0]})")
    return rec
