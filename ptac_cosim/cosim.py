"""Co-simulation of a scenario: FMUs built on demand, the master, results, comparison.

The Python API mirrors the CLI's ``ptac-cosim run``::

    from ptac_cosim import cosim
    result = cosim.run("wing-rock", schedule="tau", dtau=0.15)
    print(result.summary())
    result.to_csv("wing-rock.csv")
    result.plot("wing-rock.png")
    table = result.compare(result.reference())   # vs the monolithic reference

A scenario's ``[cosim]`` table sets the default schedule (``schedule``, ``dtau``, ``h_max``,
``h``); ``[validation]`` the tolerances of ``ptac-cosim validate``.
"""

from __future__ import annotations

import math
import sys
import time as _time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .core.errors import ParameterError
from .core.gains import check_finite
from .core.sampled import DISCRETISATIONS
from .fmu_build import (
    DEFAULT_OUT,
    build_fmu,
    camel_name,
    controller_start_values,
    controller_target,
    plant_start_values,
    plant_target,
)
from .master import ConfigurationError, Connection, CoSimResult, CoSimulation
from .reference import CHECKPOINT_FRACTIONS, CHECKPOINT_LABELS, ReferenceResult, simulate_reference
from .scenario import Scenario, load_scenario, parse_override
from .schedules import SCHEDULES, StepSchedule, make_schedule

__all__ = [
    "run",
    "Result",
    "Comparison",
    "CosimSettings",
    "scenario_system",
    "fmu_system",
    "fmu_targets",
    "Progress",
    "schedule_start_values",
]

CONTROLLER, PLANT = "controller", "plant"


@dataclass(frozen=True)
class CosimSettings:
    """The schedule of a run (the scenario's ``[cosim]`` table, then overrides)."""

    schedule: str = "tau"
    dtau: float = 0.15
    h_max: float = 0.02
    h: float | None = None
    #: The controller's discretisation (None: the controller FMU's default, see
    #: :data:`ptac_cosim.core.sampled.DISCRETISATIONS`).
    discretisation: str | None = None

    def __post_init__(self) -> None:
        if self.schedule not in SCHEDULES:
            raise ParameterError("schedule", self.schedule, f"must be one of {', '.join(SCHEDULES)}")
        if self.discretisation is not None and self.discretisation not in DISCRETISATIONS:
            raise ParameterError(
                "discretisation", self.discretisation, f"must be one of {', '.join(DISCRETISATIONS)}"
            )
        for name in ("dtau", "h_max"):
            v = check_finite(name, getattr(self, name))
            if v <= 0:
                raise ParameterError(name, getattr(self, name), "must be > 0")
        if self.h is not None and not check_finite("h", self.h) > 0:
            raise ParameterError("h", self.h, "must be > 0")

    @classmethod
    def from_scenario(cls, scn: Scenario, **overrides) -> CosimSettings:
        table = dict(scn.data.get("cosim", {}))
        unknown = sorted(set(table) - {"schedule", "dtau", "h_max", "h", "discretisation"})
        if unknown:
            raise ParameterError(f"cosim.{unknown[0]}", table[unknown[0]], "unknown [cosim] setting")
        table.update({k: v for k, v in overrides.items() if v is not None})
        return cls(**table)

    def make(self, scn: Scenario) -> StepSchedule:
        return make_schedule(
            self.schedule,
            T=scn.params.T,
            delta=scn.delta,
            dtau=self.dtau,
            h_max=self.h_max,
            h=self.h,
            prescribed=scn.is_prescribed,
        )


class Progress:
    """A text progress bar on stderr, shown once a run has taken more than ``after`` seconds."""

    def __init__(self, t0: float, t1: float, *, label: str = "co-simulation", after: float = 1.0, stream=None) -> None:
        self.t0, self.t1, self.label, self.after = t0, t1, label, after
        self.stream = stream or sys.stderr
        self.start = _time.perf_counter()
        self.last = 0.0
        self.shown = False
        self.steps = 0

    def __call__(self, t: float) -> None:
        self.steps += 1
        now = _time.perf_counter()
        if now - self.start < self.after or now - self.last < 0.1:
            return
        self.last, self.shown = now, True
        frac = min(1.0, max(0.0, (t - self.t0) / (self.t1 - self.t0)))
        bar = "#" * int(30 * frac)
        self.stream.write(f"\r{self.label} [{bar:<30}] t = {t:.6g} s, {self.steps} steps, {now - self.start:.1f} s")
        self.stream.flush()

    def close(self) -> None:
        if self.shown:
            self.stream.write("\n")
            self.stream.flush()


#: Model-name tags of the comparison controllers' FMUs (``WingRockHuaController`` ...).
FORM_TAGS = {"hua": "Hua", "linear": "Linear"}


def fmu_targets(scn: Scenario, base: Scenario):
    """The FMU targets for a scenario: built from the scenario file's own values (so an
    override does not rebuild an FMU), unless the override changed the spec or the plant.

    A changed spec gets its own model name: ``<Name><Form>Controller`` when only the form
    changed to a comparison controller's (``hua``, ``linear``), else
    ``<Name>Controller_<spec hash>``.
    """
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
    ctrl = controller_target(ctrl_src.name, spec, ctrl_src.params, model=model)
    plant_src = base if base.plant.name == scn.plant.name else scn
    return ctrl, plant_target(plant_src)


def scenario_system(
    scn: Scenario,
    *,
    base: Scenario | None = None,
    fmu_dir: Path = DEFAULT_OUT,
    plant_fmu: Path | None = None,
    connect: list[str] | None = None,
) -> CoSimulation:
    """The controller FMU (built on demand) and a plant FMU — the scenario's, or ``plant_fmu`` —
    connected by name (x1..xn → controller inputs, u → plant input), ``connect`` pairs
    ``OUT=IN`` adding or replacing connections."""
    ctrl_t, plant_t = fmu_targets(scn, base or scn)
    ctrl_path = build_fmu(ctrl_t, fmu_dir).path
    plant_path = Path(plant_fmu) if plant_fmu is not None else build_fmu(plant_t, fmu_dir).path
    start = {CONTROLLER: controller_start_values(scn.params)}
    if plant_fmu is None:
        start[PLANT] = plant_start_values(scn)
    return fmu_system(ctrl_path, plant_path, start_values=start, connect=connect)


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
    return system


def default_record(system: CoSimulation) -> list[str]:
    """States, u, estimates, μ, the diagnostics and h_next — whatever the FMUs offer."""
    ctrl = [v for v, d in system.variables[CONTROLLER].items() if d.causality == "output"]
    inputs = [c.input for c in system.connections if c.target == CONTROLLER]
    return [*(f"{CONTROLLER}.{x}" for x in inputs), *ctrl]


def _field(name: str) -> str:
    return name.split(".", 1)[1] if name.startswith(f"{CONTROLLER}.") else name


@dataclass
class Comparison:
    """Co-simulation vs the monolithic reference: fmpy bands per signal and norms at checkpoints."""

    bands: dict  # signal -> (samples outside, samples)
    checkpoints: list  # (label, t_cosim, ‖x‖ cosim, ‖x‖ reference)
    max_u: tuple  # (cosim, reference, relative error)

    @property
    def within_bands(self) -> bool:
        return all(out == 0 for out, _ in self.bands.values())

    def table(self) -> str:
        lines = ["comparison with the monolithic reference (fmpy validate_signal bands):"]
        for name, (out, total) in self.bands.items():
            lines.append(f"  {name:<14} {'within bands' if out == 0 else f'{out} of {total} samples outside'}")
        lines.append(f"  {'checkpoint':<12} {'t (co-sim)':>16} {'‖x‖ co-sim':>13} {'‖x‖ reference':>14}")
        for label, t, xc, xr in self.checkpoints:
            lines.append(f"  {label:<12} {t:>16.12g} {xc:>13.4e} {xr:>14.4e}")
        c, r, e = self.max_u
        lines.append(f"  max|u|: co-sim {c:.6g}, reference {r:.6g}, relative difference {e:.2%}")
        return "\n".join(lines)


@dataclass
class Result:
    """A scenario's co-simulation (``run``), with its scenario; see the module docstring."""

    cosim: CoSimResult
    scenario: Scenario
    settings: CosimSettings
    own_plant: bool = True
    _reference: ReferenceResult | None = field(default=None, repr=False)

    @property
    def data(self) -> np.ndarray:
        return self.cosim.data

    @property
    def ok(self) -> bool:
        return self.cosim.ok

    def state_names(self) -> list[str]:
        """The recorded measured states (the controller's inputs ``x1..xn``)."""
        return [n for n in self.data.dtype.names if n.startswith("x") and n[1:].isdigit()]

    def x0_inf(self) -> float:
        """‖x(0)‖∞ as recorded (also right for a plant FMU from outside the package)."""
        return float(self.norm_inf()[0]) if len(self.data) else float(np.max(np.abs(self.scenario.x0)))

    def norm(self) -> np.ndarray:
        return np.linalg.norm(np.column_stack([self.data[n] for n in self.state_names()]), axis=1)

    def norm_inf(self) -> np.ndarray:
        return np.max(np.abs(np.column_stack([self.data[n] for n in self.state_names()])), axis=1)

    def at(self, t: float) -> int:
        """Index of the last recorded point at or before t."""
        idx = np.flatnonzero(self.data["time"] <= t)
        return int(idx[-1]) if idx.size else 0

    def to_csv(self, path: str | Path) -> Path:
        return self.cosim.to_csv(path)

    def plot(self, path: str | Path) -> Path:
        from .plotting import plot_cosim

        scn = self.scenario
        return plot_cosim(
            self.data,
            Path(path),
            title=f"{scn.name}: co-simulation, mode {scn.mode}, {self.cosim.schedule}",
            T=scn.params.T if scn.is_prescribed else None,
        )

    def reference(self) -> ReferenceResult:
        """The monolithic reference of the same scenario (computed once)."""
        if not self.own_plant:
            raise ValueError("no reference for a plant from outside the package")
        if self._reference is None:
            self._reference = simulate_reference(self.scenario)
        return self._reference

    def compare(self, reference: ReferenceResult) -> Comparison:
        """Bands (fmpy ``validate_signal``) for x, u and the estimates; ‖x‖ at checkpoints; max|u|."""
        from fmpy.util import validate_signal

        d, r = self.data, reference.data
        stop = min(d["time"][-1], r["time"][-1])
        keep = d["time"] <= stop
        bands = {}
        for name in [
            *self.state_names(),
            "u",
            *(n for n in r.dtype.names if n.startswith(("theta_hat", "delta_hat", "rho_hat"))),
        ]:
            if name not in d.dtype.names:
                continue
            _, _, _, out = validate_signal(d["time"][keep], d[name][keep], r["time"].copy(), r[name])
            bands[name] = (int(np.count_nonzero(out)), int(np.count_nonzero(keep)))
        checkpoints = []
        scn = self.scenario
        if scn.is_prescribed:
            marks = list(zip(CHECKPOINT_LABELS, (scn.params.T * f for f in CHECKPOINT_FRACTIONS), strict=True))
            marks.append(("T(1-δ)", scn.params.T * (1 - scn.delta)))
        else:
            marks = [(f"{t:g} s", t) for t in (0.25, 0.5, 1.0, 2.0) if t <= stop]
        norm = self.norm()
        for label, t in marks:
            k = self.at(t)
            tc = float(d["time"][k])
            ref_x = [np.interp(tc, r["time"], r[n]) for n in self.state_names()]
            checkpoints.append((label, tc, float(norm[k]), float(np.linalg.norm(ref_x))))
        cu, ru = float(np.max(np.abs(d["u"]))), float(np.max(np.abs(r["u"])))
        return Comparison(bands=bands, checkpoints=checkpoints, max_u=(cu, ru, abs(cu - ru) / ru if ru else math.inf))

    def summary(self) -> str:
        scn, d, c = self.scenario, self.data, self.cosim
        x0 = self.x0_inf()
        lines = [
            f"scenario {scn.name} — mode {scn.mode}, T = {scn.params.T:g} s, stop time {scn.stop_time:g} s",
            f"  {c.summary()}",
        ]
        if len(d):
            u = d["u"] if "u" in d.dtype.names else np.zeros(len(d))
            lines.append(f"  ‖x(0)‖∞ = {x0:.6g}    max|u| = {np.max(np.abs(u)):.6g}")
            t_end = c.marks.get("end_of_prescribed_phase")
            if t_end is not None and t_end <= d["time"][-1]:
                k = int(np.flatnonzero(d["time"] >= t_end)[0])
                lines.append(
                    f"  at T(1 - δ) = {d['time'][k]:.12g} (step {k}): ‖x‖∞ = {self.norm_inf()[k]:.4e} "
                    f"= {self.norm_inf()[k] / x0:.3e}·‖x(0)‖∞, |u| = {abs(u[k]):.3e}"
                )
            if scn.is_prescribed:
                xinf = self.norm_inf()
                for delta in (1e-3, 1e-6, 1e-9):
                    t = scn.params.T * (1 - delta)
                    n = c.steps_to(t * (1 - 1e-15))
                    where = (
                        f"{n} (at t = {d['time'][n]:.12g}, ‖x‖∞ = {xinf[n] / x0:.3e}·‖x(0)‖∞)"
                        if n >= 0
                        else "not reached"
                    )
                    lines.append(f"  steps to T(1 - {delta:g}): {where}")
            lines.append(f"  final: t = {d['time'][-1]:.6g}, ‖x‖∞ = {self.norm_inf()[-1]:.4e}, u = {u[-1]:.3e}")
        return "\n".join(lines)


def schedule_start_values(
    ctrl_vars, sched: StepSchedule, kind: str, dtau: float, h_max: float, discretisation: str | None = None
) -> dict:
    """The controller FMU's start values a schedule implies (for the variables the FMU has).

    * ``dtau`` and ``h_max`` for the τ, hinted and error-controlled schedules: the controller's
      ``h_next`` and the step-aware law's first step prediction follow the schedule's settings,
      not the FMU's defaults.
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
    names = set(ctrl_vars)
    extra: dict = {}
    if kind in ("tau", "hinted", "error") and {"dtau", "h_max"} <= names:
        extra.update(dtau=dtau, h_max=h_max)
    if discretisation is None and sched.error_controlled and "discretisation" in names:
        discretisation = "emulation"
    if discretisation is not None:
        if "discretisation" not in names:
            raise ConfigurationError("cosim.discretisation: this controller FMU has no discretisation parameter")
        extra["discretisation"] = discretisation
    if sched.error_controlled and "fixed_step_guard" in names:
        extra["fixed_step_guard"] = False
    return extra


def run(
    scenario: str | Path | Scenario,
    *,
    mode: str | None = None,
    overrides: list | None = None,
    schedule: str | None = None,
    dtau: float | None = None,
    h_max: float | None = None,
    h: float | None = None,
    plant: str | Path | None = None,
    connect: list[str] | None = None,
    record: list[str] | None = None,
    fmu_dir: Path = DEFAULT_OUT,
    progress: bool = False,
    check_conditions: bool = True,
    base: Scenario | None = None,
    system: CoSimulation | None = None,
) -> Result:
    """Co-simulate a scenario: controller FMU + plant FMU driven by the fmpy master.

    Parameters
    ----------
    scenario : str, Path or Scenario
        A shipped scenario name, a scenario file, or a loaded scenario.
    mode, overrides
        As the CLI's ``--mode`` and ``--set`` (``overrides`` as ``"name=value"`` strings or pairs).
    schedule, dtau, h_max, h
        Override the scenario's ``[cosim]`` schedule settings.
    plant, connect
        A plant FMU from outside the package and ``OUT=IN`` connection pairs.
    record
        Variables to record (default: states, u, estimates, μ, diagnostics, h_next).
    fmu_dir
        Where the FMUs are built (on demand, only when out of date).
    progress
        Show a progress bar on stderr for runs longer than a second.
    base : Scenario, optional
        With a loaded ``scenario``: the scenario file's own values, which the FMUs are built
        from (default: ``scenario`` itself), so that a variant of it reuses or names its FMUs
        as :func:`fmu_targets` says.
    system : CoSimulation, optional
        An existing system of this scenario's FMUs (:func:`scenario_system`, e.g. one that
        keeps its instances across runs, :meth:`CoSimulation.keep_instances`): run on it, with
        the scenario's controller parameters, plant data and x0 as start values, instead of
        building and loading the FMUs anew. Not with ``plant``/``connect``.
    """
    if isinstance(scenario, Scenario):
        scn = scenario
        base = base or scenario
    else:
        pairs = [parse_override(o) if isinstance(o, str) else tuple(o) for o in overrides or []]
        scn = load_scenario(scenario, mode=mode, overrides=pairs, check_conditions=check_conditions)
        base = load_scenario(scenario, check_conditions=False)
    settings = CosimSettings.from_scenario(scn, schedule=schedule, dtau=dtau, h_max=h_max, h=h)
    start = None
    if system is None:
        system = scenario_system(scn, base=base, fmu_dir=fmu_dir, plant_fmu=plant, connect=connect)
    elif plant is not None or connect:
        raise ConfigurationError("run(system=...) runs the scenario's own plant; wire plant/connect in scenario_system")
    else:
        start = {CONTROLLER: controller_start_values(scn.params), PLANT: plant_start_values(scn)}
    if plant is not None and scn.data.get("plant") != base.data.get("plant"):
        raise ConfigurationError(
            "--set plant.*: the plant values apply to the scenario's own plant FMU, not to --plant "
            f"{plant} (set its parameters in that FMU)"
        )
    sched = settings.make(scn)
    extra = schedule_start_values(
        system.variables[CONTROLLER], sched, settings.schedule, settings.dtau, settings.h_max, settings.discretisation
    )
    if extra:
        own = (start or {}).get(CONTROLLER, system.start_values.get(CONTROLLER, {}))
        start = {**(start or {}), CONTROLLER: {**own, **extra}}
    rec = list(record) if record else default_record(system)
    states = [f"{CONTROLLER}.{c.input}" for c in system.connections if c.target == CONTROLLER]
    rec = [*(x for x in states if x not in rec and _field(x) not in rec), *rec]  # the states are always recorded
    fields = [_field(n) for n in rec]
    dup = sorted({f for f in fields if fields.count(f) > 1})
    if dup:
        raise ConfigurationError(f"--record names {dup[0]!r} twice (as given and as controller.{dup[0]})")
    bar = Progress(0.0, scn.stop_time) if progress else None
    try:
        result = system.run(sched, stop_time=scn.stop_time, record=rec, progress=bar, start_values=start)
    finally:
        if bar is not None:
            bar.close()
    names = [_field(n) for n in result.data.dtype.names]
    result.data.dtype.names = tuple(names)
    return Result(cosim=result, scenario=scn, settings=settings, own_plant=plant is None)
