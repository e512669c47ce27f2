"""The FMUs of an experiment, built on demand and wired into a co-simulation system.

:func:`experiment_system` builds (only what changed) the controller FMU and the plant FMU of an
:class:`~ptac_cosim.config.experiment.Experiment` — or takes the plant FMU of one's own — and connects
them by name (x1..xn → controller inputs, u → plant input); :func:`start_values` gives every FMU
the experiment's numbers: the controller's parameters, the plant's data and x(0), and — for every
schedule but the fixed one, which plays a fixed-step importer — the schedule's Δτ and h_max (so
the controller's ``h_next`` follows the schedule the master runs).
"""

from __future__ import annotations

from pathlib import Path

from ..config.errors import ConfigurationError
from ..config.scenario import Scenario
from ..fmus.build import (
    DEFAULT_OUT,
    backend_dir,
    build_fmu,
    camel_name,
    controller_start_values,
    controller_target,
    plant_start_values,
    plant_target,
)
from .master import Connection, CoSimulation

__all__ = [
    "CONTROLLER",
    "PLANT",
    "experiment_system",
    "fmu_system",
    "fmu_targets",
    "start_values",
    "schedule_start_values",
    "default_record",
    "record_names",
]

CONTROLLER, PLANT = "controller", "plant"


#: Model-name tags of the comparison controllers' FMUs (``WingRockHuaController`` ...).
FORM_TAGS = {"hua": "Hua", "linear": "Linear"}


def fmu_targets(scn: Scenario, base: Scenario):
    """The FMU targets for a scenario: built from the scenario file's own values (so an
    override does not rebuild an FMU), unless the override changed the spec or the plant.

    A changed spec gets its own model name: ``<Name><Form>Controller`` when only the form
    changed to a comparison controller's (``hua``, ``linear``), else
    ``<Name>Controller_<spec hash>``.
    """
    ctrl = controller_fmu_target(scn, base)
    eq, base_eq = scn.equations, base.equations
    same = base.plant.name == scn.plant.name and (
        eq is None or (base_eq is not None and base_eq.spec_hash() == eq.spec_hash())
    )
    return ctrl, plant_target(base if same else scn)


def controller_fmu_target(scn: Scenario, base: Scenario):
    """The controller FMU target of a scenario (see :func:`fmu_targets`): built from the file's
    own values unless the spec changed."""
    spec, base_spec = scn.controller_spec(), base.controller_spec()
    spec_same = spec.spec_hash() == base_spec.spec_hash()
    ctrl_src = base if spec_same else scn
    model = None
    if not spec_same:
        tag = FORM_TAGS.get(spec.form) if spec.canonical_phi == base_spec.canonical_phi else None
        model = (
            f"{camel_name(scn.name)}{tag}Controller"
            if tag
            else f"{camel_name(scn.name)}Controller_{spec.spec_hash()[:8]}"
        )
    return controller_target(ctrl_src.name, spec, ctrl_src.params, model=model)


def equations_connect(scn: Scenario) -> list[str]:
    """The ``OUT=IN`` pair that wires a plant from equations whose input is not named ``u`` (the
    controller's u → the plant's input; its outputs are x1..xn, the controller's names)."""
    eq = scn.equations
    return [f"u={eq.input}"] if eq is not None and eq.input != "u" else []


def experiment_system(exp, *, fmu_dir: Path = DEFAULT_OUT) -> CoSimulation:
    """The controller FMU (built on demand) and a plant FMU — the experiment's, or its
    ``plant_fmu`` — connected by name, the experiment's ``connect`` pairs (``OUT=IN``) adding or
    replacing connections. The FMUs are of the experiment's ``settings.target`` build
    (:data:`~ptac_cosim.fmus.build.BACKENDS`) and ``settings.fmi_version``; native ones are built
    into ``fmu_dir/native`` (FMI 3.0: ``fmu_dir/native/fmi3``).

    Raises
    ------
    ConfigurationError
        The FMUs cannot be wired (unknown variable, unconnected input, a plant with more outputs
        than the controller measures).
    """
    scn, target, version = exp.scenario, exp.settings.target, exp.settings.fmi_version

    def build(fmu_target):
        return build_fmu(fmu_target, backend_dir(fmu_dir, target, version), backend=target, fmi_version=version).path

    start = {CONTROLLER: {**controller_start_values(scn.params), **scn.sampling}}
    connect = list(exp.connect)
    if scn.external is not None:  # the scenario's plant is an FMU of its own: no shipped plant
        ctrl_t = controller_fmu_target(scn, exp.fmu_base)
        plant_path = exp.plant_fmu if exp.plant_fmu is not None else scn.external.path
        connect = [*scn.external.connect, *connect]
        if exp.plant_fmu is None:
            start[PLANT] = dict(scn.external.start)
        return fmu_system(build(ctrl_t), plant_path, start_values=start, connect=connect)
    ctrl_t, plant_t = fmu_targets(scn, exp.fmu_base)
    ctrl_path = build(ctrl_t)
    plant_path = exp.plant_fmu if exp.plant_fmu is not None else build(plant_t)
    if exp.plant_fmu is None:
        start[PLANT] = plant_start_values(scn)
        connect = [*equations_connect(scn), *connect]
    return fmu_system(ctrl_path, plant_path, start_values=start, connect=connect)


def start_values(exp, system: CoSimulation) -> dict:
    """Every FMU's start values for a run of ``exp`` on ``system`` (one of its FMU pair, e.g.
    kept across runs): the controller's parameters and the schedule's settings
    (:func:`schedule_start_values`), the plant's data and x(0) — or the start values of a plant
    FMU of one's own, with the experiment's ``plant_starts`` over them."""
    scn = exp.scenario
    ctrl = {**system.start_values.get(CONTROLLER, {}), **controller_start_values(scn.params), **scn.sampling}
    if exp.own_plant:
        plant = {**system.start_values.get(PLANT, {}), **plant_start_values(scn)}
    else:
        own = dict(scn.external.start) if scn.external is not None and exp.plant_fmu is None else {}
        plant = {**system.start_values.get(PLANT, {}), **own, **exp.plant_starts}
    ctrl.update(schedule_start_values(system.variables[CONTROLLER], exp.settings))
    return {CONTROLLER: ctrl, PLANT: plant}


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


def schedule_start_values(ctrl_vars, settings) -> dict:
    """The controller FMU's start values the schedule settings (a
    :class:`~ptac_cosim.config.experiment.CosimSettings`) imply, for the variables the FMU has.

    * ``dtau`` and ``h_max`` for the schedules that tell the controller
      (:attr:`~ptac_cosim.cosim.schedule_base.StepSchedule.tells_controller`: τ, hinted,
      error-controlled): the controller's ``h_next`` and the step-aware law's first step
      prediction follow the schedule's settings. The fixed schedule plays a fixed-step importer
      and leaves the FMU's own defaults.
    * ``discretisation``: as asked; for the error-controlled schedule ``emulation`` unless asked
      otherwise — step doubling compares one step with two half steps after a rollback, which a
      step-aware law, predicting the length of each step, cannot tell apart.
    * ``fixed_step_guard = false`` for the error-controlled schedule: the master controls the step
      itself (and step doubling takes two equal half steps), the guard for fixed-step importers
      does not apply.

    Raises
    ------
    ConfigurationError
        A discretisation asked of a controller FMU that has none.
    """
    from .schedules import SCHEDULES

    s = settings
    names, discretisation = set(ctrl_vars), s.discretisation
    kind = SCHEDULES[s.schedule]
    error_controlled = kind.error_controlled
    extra: dict = {}
    if kind.tells_controller and {"dtau", "h_max"} <= names:
        extra.update(dtau=s.dtau, h_max=s.h_max)
    if discretisation is None and error_controlled and "discretisation" in names:
        discretisation = "emulation"
    if discretisation is not None:
        if "discretisation" not in names:
            raise ConfigurationError("cosim.discretisation: this controller FMU has no discretisation parameter")
        extra["discretisation"] = discretisation
    if error_controlled and "fixed_step_guard" in names:
        extra["fixed_step_guard"] = False
    return extra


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
