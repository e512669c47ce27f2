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
    BACKENDS,
    DEFAULT_OUT,
    backend_dir,
    build_fmu,
    camel_name,
    controller_start_values,
    controller_target,
    plant_start_values,
    plant_target,
)
from .master import ConfigurationError, Connection, CoSimResult, CoSimulation
from .reference import CHECKPOINT_FRACTIONS, CHECKPOINT_LABELS, ReferenceResult, simulate_reference
from .scenario import (
    DEFAULTS,
    Scenario,
    ScenarioError,
    external_plant_path,
    load_scenario,
    parse_override,
    value_paths,
)
from .schedules import SCHEDULES, StepSchedule, make_schedule

__all__ = [
    "run",
    "Result",
    "Comparison",
    "Verdict",
    "CosimSettings",
    "scenario_system",
    "fmu_system",
    "fmu_targets",
    "Progress",
    "schedule_start_values",
    "property_check",
    "check_before_run",
    "split_plant_overrides",
    "settable_variables",
]

CONTROLLER, PLANT = "controller", "plant"


#: The ``[cosim]`` settings, in the order :meth:`CosimSettings.describe` lists them.
_SETTINGS = ("schedule", "dtau", "h_max", "h", "discretisation", "target")


@dataclass(frozen=True)
class CosimSettings:
    """The schedule of a run: the built-in defaults (:data:`~ptac_cosim.scenario.DEFAULTS`),
    then the scenario's ``[cosim]`` table, then overrides.

    ``sources`` says, for each setting, where its value came from (``default``, ``[cosim]``
    or ``given``). ``discretisation`` is the controller's (None: the controller FMU's own
    default, see :data:`ptac_cosim.core.sampled.DISCRETISATIONS`); ``target`` the build of the
    FMUs, ``pythonfmu`` or ``native`` (:data:`~ptac_cosim.fmu_build.BACKENDS`).
    """

    schedule: str = DEFAULTS["cosim.schedule"]
    dtau: float = DEFAULTS["cosim.dtau"]
    h_max: float = DEFAULTS["cosim.h_max"]
    h: float | None = DEFAULTS["cosim.h"]
    discretisation: str | None = None
    target: str = DEFAULTS["cosim.target"]
    sources: dict = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        if self.schedule not in SCHEDULES:
            raise ParameterError("schedule", self.schedule, f"must be one of {', '.join(SCHEDULES)}")
        if self.target not in BACKENDS:
            raise ParameterError("target", self.target, f"must be one of {', '.join(BACKENDS)}")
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
        unknown = sorted(set(table) - set(_SETTINGS))
        if unknown:
            raise ParameterError(f"cosim.{unknown[0]}", table[unknown[0]], "unknown [cosim] setting")
        given = {k: v for k, v in overrides.items() if v is not None}
        sources = {
            k: "given" if k in given else "[cosim]" if k in table else "default"
            for k in _SETTINGS
        }
        table.update(given)
        return cls(**table, sources=sources)

    def describe(self) -> str:
        """The settings and where each came from.

        Returns
        -------
        str
            e.g. ``schedule tau ([cosim]), dtau 0.2 ([cosim]), h_max 0.01 (default)``.
        """
        parts = []
        for name in _SETTINGS:
            value = getattr(self, name)
            if name == "h" and (value is None and self.schedule != "fixed"):
                continue
            if name == "discretisation" and value is None:
                continue
            if name == "target" and self.sources.get(name, "default") == "default":
                continue
            text = "h_max" if value is None else (f"{value:g}" if isinstance(value, float) else str(value))
            parts.append(f"{name} {text} ({self.sources.get(name, 'default')})")
        return ", ".join(parts)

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
        self.t = t0

    def __call__(self, t: float) -> None:
        self.steps += 1
        self.t = t
        now = _time.perf_counter()
        if now - self.start < self.after or now - self.last < 0.1:
            return
        self._draw(t, now)

    def _draw(self, t: float, now: float) -> None:
        self.last, self.shown = now, True
        frac = min(1.0, max(0.0, (t - self.t0) / (self.t1 - self.t0)))
        bar = "#" * int(30 * frac)
        self.stream.write(f"\r{self.label} [{bar:<30}] t = {t:.6g} s, {self.steps} steps, {now - self.start:.1f} s")
        self.stream.flush()

    def close(self) -> None:
        """End the bar: drawn once more at the last time reached (100 % for a finished run)."""
        if self.shown:
            self._draw(self.t, _time.perf_counter())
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
    target: str | None = None,
) -> CoSimulation:
    """The controller FMU (built on demand) and a plant FMU — the scenario's, or ``plant_fmu`` —
    connected by name (x1..xn → controller inputs, u → plant input), ``connect`` pairs
    ``OUT=IN`` adding or replacing connections.

    ``target`` is the build of the FMUs (:data:`~ptac_cosim.fmu_build.BACKENDS`; default: the
    scenario's ``[cosim] target``); native FMUs are built into ``fmu_dir/native``.
    """
    target = target or CosimSettings.from_scenario(scn).target

    def build(fmu_target):
        return build_fmu(fmu_target, backend_dir(fmu_dir, target), backend=target).path

    start = {CONTROLLER: controller_start_values(scn.params)}
    if scn.external is not None:  # the scenario's plant is an FMU of its own: no shipped plant
        ctrl_t = controller_target(scn.name, scn.controller_spec(), (base or scn).params)
        plant_path = Path(plant_fmu) if plant_fmu is not None else scn.external.path
        connect = [*scn.external.connect, *(connect or [])]
        if plant_fmu is None:
            start[PLANT] = dict(scn.external.start)
        return fmu_system(build(ctrl_t), plant_path, start_values=start, connect=connect)
    ctrl_t, plant_t = fmu_targets(scn, base or scn)
    ctrl_path = build(ctrl_t)
    plant_path = Path(plant_fmu) if plant_fmu is not None else build(plant_t)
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
    measured = {c.output for c in system.connections if c.source == PLANT and c.target == CONTROLLER}
    real_outs = sorted(v for v, d in probe.variables[PLANT].items() if d.causality == "output" and d.type == "Real")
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


def _field(name: str) -> str:
    return name.split(".", 1)[1] if name.startswith(f"{CONTROLLER}.") else name


#: Signals whose co-simulated trajectory integrates a held input (the estimators see x held over
#: each communication step), so they drift from the continuous reference.
ESTIMATES = ("theta_hat", "delta_hat", "rho_hat")

#: Relative difference of max|u| from the reference's above which the verdict fails.
MAX_U_RTOL = DEFAULTS["verdict.max_u_rtol"]


def _signal_note(name: str, out: int, total: int, deviation: float) -> str:
    dev = f"off by up to {deviation:.2%} of its peak"
    if out == 0:
        return f"within the band ({dev})"
    if name.startswith(ESTIMATES):
        why = "the estimators integrate x held over each step, the reference a continuous x; not in the verdict"
    elif name == "u":
        why = "u is held over each step and computed from the sampled x"
    else:
        why = "the sampled loop leaves the continuous one's trajectory"
    return f"{out} of {total} samples outside the band, {dev}: {why}"


@dataclass
class Comparison:
    """Co-simulation vs the monolithic reference: fmpy bands per signal and norms at checkpoints.

    Attributes
    ----------
    bands : dict
        Signal → (samples outside fmpy's ``validate_signal`` band, samples).
    checkpoints : list
        (label, t on the co-simulation grid or None when no grid point is near, ‖x‖ co-sim,
        ‖x‖ reference at that time).
    max_u : tuple
        (co-sim, reference, relative difference).
    deviation : dict
        Signal → largest |co-sim − reference| over the reference's peak |value|.
    x_tol : float or None
        The scenario's tolerance x_tol (‖x(T(1 − δ))‖∞ ≤ x_tol·‖x(0)‖∞), with ``x0`` for the note.
    """

    bands: dict  # signal -> (samples outside, samples)
    checkpoints: list  # (label, t_cosim or None, ‖x‖ cosim, ‖x‖ reference)
    max_u: tuple  # (cosim, reference, relative error)
    deviation: dict = field(default_factory=dict)
    x_tol: float | None = None
    x0: float | None = None

    @property
    def within_bands(self) -> bool:
        return all(out == 0 for out, _ in self.bands.values())

    def table(self) -> str:
        """The comparison, one line per signal saying what being outside the band means here."""
        lines = ["comparison with the monolithic reference (fmpy validate_signal bands):"]
        for name, (out, total) in self.bands.items():
            lines.append(f"  {name:<12} {_signal_note(name, out, total, self.deviation.get(name, math.nan))}")
        lines.append(f"  {'checkpoint':<12} {'t (co-sim)':>16} {'‖x‖₂ co-sim':>13} {'‖x‖₂ reference':>14}")
        for label, t, xc, xr in self.checkpoints:
            if t is None:
                lines.append(f"  {label:<12} {'—':>16} {'not reached':>13} {xr:>14.4e}  (no grid point near it)")
            else:
                lines.append(f"  {label:<12} {t:>16.12g} {xc:>13.4e} {xr:>14.4e}")
        reached = [c for c in self.checkpoints if c[1] is not None]
        if reached and self.x_tol is not None and self.x0:
            label, _, xc, xr = reached[-1]
            bound = self.x_tol * self.x0
            if xc <= bound and xr <= bound:
                pace = "faster" if xc < xr else "slower"
                lines.append(
                    f"  at {label} both are below x_tol·‖x(0)‖ = {bound:.3g}; the sampled loop (u held over each "
                    f"step) decays {pace} near T than the continuous one, which does not matter for the property"
                )
            elif xc > bound >= xr:
                lines.append(f"  at {label} the co-simulation is above x_tol·‖x(0)‖ = {bound:.3g}, the reference below")
        c, r, e = self.max_u
        lines.append(f"  max|u|: co-sim {c:.6g}, reference {r:.6g}, relative difference {e:.2%}")
        return "\n".join(lines)


def property_check(time: np.ndarray, xinf: np.ndarray, x0: float, t_check: float, where: str, x_tol: float) -> tuple:
    """The prescribed-time property as a verdict check ``("property", passed, text)``.

    ‖x‖∞ ≤ x_tol·‖x(0)‖∞ at the first grid point at or after ``t_check`` (T(1 − δ), or the stop
    time of an infinite-horizon mode, named ``where``); failed when the run stopped before it.
    """
    idx = np.flatnonzero(time >= t_check * (1 - 1e-15)) if len(time) else np.zeros(0, int)
    if not idx.size:
        reached = float(time[-1]) if len(time) else 0.0
        return ("property", False, f"the run stopped at t = {reached:.9g} s, before {where} = {t_check:.12g}")
    k = int(idx[0])
    ratio = float(xinf[k]) / x0 if x0 else math.inf
    ok = bool(ratio <= x_tol)
    at = where if time[k] == t_check else f"{where} (first grid point after it, t = {time[k]:.9g})"
    return ("property", ok, f"‖x‖∞ at {at} = {ratio:.3e}·‖x(0)‖∞ {'≤' if ok else '>'} x_tol = {x_tol:g}")


@dataclass(frozen=True)
class Verdict:
    """Whether a run did what the theory promises, check by check.

    Attributes
    ----------
    met : bool
        Every check passed.
    checks : tuple of (name, passed, text)
    """

    met: bool
    checks: tuple

    def line(self) -> str:
        """One line: ``verdict: met — ...`` or ``verdict: NOT met — ...`` (the failed checks first)."""
        ordered = sorted(self.checks, key=lambda c: c[1])
        return f"verdict: {'met' if self.met else 'NOT met'} — " + "; ".join(text for _, _, text in ordered)


@dataclass
class Result:
    """A scenario's co-simulation (``run``), with its scenario; see the module docstring."""

    cosim: CoSimResult
    scenario: Scenario
    settings: CosimSettings
    own_plant: bool = True
    _reference: ReferenceResult | None = field(default=None, repr=False)
    notes: list = field(default_factory=list)
    fmu_files: dict = field(default_factory=dict)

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
        """Write the trajectory as CSV (its folder created if missing); returns the path."""
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        return self.cosim.to_csv(path)

    def plot(self, path: str | Path) -> Path:
        """The figure of the run (with the reference under it once :meth:`reference` ran)."""
        from .plotting import plot_cosim

        scn = self.scenario
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        from .plotting import SIGNAL_LABELS

        plant = scn.plant.name if scn.plant is not None else None
        return plot_cosim(
            self.data,
            Path(path),
            title=f"{scn.name}: co-simulation, mode {scn.mode}, {self.cosim.schedule}"
            + (" — grey: the monolithic reference" if self._reference is not None else ""),
            T=scn.params.T if scn.is_prescribed else None,
            reference=self._reference.data if self._reference is not None else None,
            labels=SIGNAL_LABELS.get(plant) if self.own_plant else None,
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
        bands, deviation = {}, {}
        for name in [
            *self.state_names(),
            "u",
            *(n for n in r.dtype.names if n.startswith(("theta_hat", "delta_hat", "rho_hat"))),
        ]:
            if name not in d.dtype.names:
                continue
            _, _, _, out = validate_signal(d["time"][keep], d[name][keep], r["time"].copy(), r[name])
            bands[name] = (int(np.count_nonzero(out)), int(np.count_nonzero(keep)))
            peak = float(np.max(np.abs(r[name]))) if len(r) else 0.0
            diff = np.abs(d[name][keep] - np.interp(d["time"][keep], r["time"], r[name]))
            deviation[name] = float(np.max(diff)) / peak if peak > 0 and diff.size else 0.0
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
            if self._near(tc, t):
                ref_x = [np.interp(tc, r["time"], r[n]) for n in self.state_names()]
                checkpoints.append((label, tc, float(norm[k]), float(np.linalg.norm(ref_x))))
            else:  # the grid jumps over it (or the run stopped before): not shown as if reached
                ref_x = [np.interp(t, r["time"], r[n]) for n in self.state_names()]
                checkpoints.append((label, None, math.nan, float(np.linalg.norm(ref_x))))
        cu, ru = float(np.max(np.abs(d["u"]))), float(np.max(np.abs(r["u"])))
        return Comparison(
            bands=bands,
            checkpoints=checkpoints,
            max_u=(cu, ru, abs(cu - ru) / ru if ru else math.inf),
            deviation=deviation,
            x_tol=self.x_tol(),
            x0=self.x0_inf(),
        )

    def _near(self, t_grid: float, t: float) -> bool:
        """Whether a grid point at t_grid ≤ t stands for the checkpoint t: within half the time
        left to T (prescribed mode, t < T) or 10 % of t, and not past the end of the run."""
        d = self.data
        if not len(d) or d["time"][-1] < t:
            return False
        T = self.scenario.params.T
        span = 0.5 * (T - t) if self.scenario.is_prescribed and t < T else 0.1 * abs(t)
        return t - t_grid <= span

    def x_tol(self) -> float:
        """The scenario's tolerance x_tol of the prescribed-time property (its ``[validation]`` table)."""
        from .validate import ValidationSettings

        return ValidationSettings.from_scenario(self.scenario).x_tol

    def verdict(self, comparison: Comparison | None = None, *, max_u_rtol: float = MAX_U_RTOL) -> Verdict:
        """Did the run do what the theory promises?

        * prescribed-time mode: ‖x(T(1 − δ))‖∞ ≤ x_tol·‖x(0)‖∞ at the first grid point at or
          after T(1 − δ); for the infinite-horizon modes the same bound at the stop time
          (x_tol: the scenario's ``[validation]`` tolerance);
        * with a ``comparison``: max|u| at most ``max_u_rtol`` above the reference's (a gentler
          control — the step-aware law's on long first steps — is no failure of the property).

        A run that stopped (Discard, Error) before that time does not meet it.

        Parameters
        ----------
        comparison : Comparison, optional
            The comparison with the reference (:meth:`compare`); without it, max|u| is not checked.
        max_u_rtol : float
            Largest relative excess of max|u| over the reference's.

        Returns
        -------
        Verdict
        """
        scn, d, checks = self.scenario, self.data, []
        x_tol, x0 = self.x_tol(), self.x0_inf()
        if scn.is_prescribed:
            t_check, where = scn.params.T * (1 - scn.delta), "T(1 − δ)"
        else:
            t_check, where = scn.stop_time, f"the stop time {scn.stop_time:g} s"
        checks.append(property_check(d["time"], self.norm_inf() if len(d) else d["time"], x0, t_check, where, x_tol))
        if not self.ok:
            checks.append(("finished", False, f"the run {self.cosim.status} ({self.cosim.failure})"))
        if comparison is not None:
            c, r, _ = comparison.max_u
            above = (c - r) / r if r else math.inf
            ok = bool(above <= max_u_rtol)
            checks.append(
                (
                    "max|u|",
                    ok,
                    f"max|u| {c:.6g} against the reference's {r:.6g}: {above:+.1%}, "
                    f"{'at most' if ok else 'more than'} {max_u_rtol:.0%} above it",
                )
            )
        return Verdict(met=all(c[1] for c in checks), checks=tuple(checks))

    def fmu_messages(self, level: int = 1) -> list[str]:
        """The FMUs' log records at ``level`` and above, each distinct one once.

        Parameters
        ----------
        level : int
            The lowest FMI status shown: 1 Warning, 2 Discard, 3 Error, 4 Fatal.

        Returns
        -------
        list of str
            ``"<instance> FMU (<file>) <status>: <message>"``, in the order logged.
        """
        from .fmi import STATUS_NAMES

        seen, out = set(), []
        for inst, records in self.cosim.logs.items():
            for rec in records:
                if rec.status < level or (inst, rec.status, rec.message) in seen:
                    continue
                seen.add((inst, rec.status, rec.message))
                where = f"{inst} FMU ({self.fmu_files[inst]})" if inst in self.fmu_files else f"{inst} FMU"
                out.append(f"{where} {STATUS_NAMES[rec.status].lower()}: {rec.message}")
        return out

    def summary(self) -> str:
        scn, d, c = self.scenario, self.data, self.cosim
        x0 = self.x0_inf()
        lines = [
            f"scenario {scn.name} — mode {scn.mode}, T = {scn.params.T:g} s, stop time {scn.stop_time:g} s",
            f"  settings: {self.settings.describe()}; delta {scn.delta:g}"
            + ("" if "delta" in scn.data.get("simulation", {}) else " (default)"),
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


#: The step-over-hint ratio (master's step / the controller's ``h_next``) above which a run warns.
HINT_FACTOR = 10.0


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
    csv: str | Path | None = None,
    notify=None,
    hint_factor: float = HINT_FACTOR,
    target: str | None = None,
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
    csv : path, optional
        Write the trajectory to this CSV file as the run goes (flushed twice a second), so
        that a stopped run keeps what it computed.
    notify : callable, optional
        Called with a warning text as soon as it arises (a step more than ``hint_factor``
        times the controller's ``h_next``); the result's ``notes`` keep it as well.
    hint_factor : float
        See ``notify``.
    target : {"pythonfmu", "native"}, optional
        Which build of the FMUs to run (default: the scenario's ``[cosim] target``, else
        ``pythonfmu``): the same laws and plants, in Python or in C.

    Raises
    ------
    ParameterError, ScenarioError
        Invalid input, a violated theorem condition (with ``check_conditions``) or a
        controller order that is not the plant's — found before any FMU runs.
    ConfigurationError
        The FMUs cannot be wired (unknown variable, unconnected input, a plant with more
        outputs than the controller measures).
    """
    plant_starts: dict = {}
    if isinstance(scenario, Scenario):
        scn = scenario
        base = base or scenario
    else:
        pairs = [parse_override(o) if isinstance(o, str) else tuple(o) for o in overrides or []]
        plant_path = Path(plant) if plant is not None else external_plant_path(scenario)
        if plant_path is not None:
            pairs, plant_starts = split_plant_overrides(
                pairs, plant_path, external=plant is None, scenario_paths=value_paths(scenario)
            )
        scn = load_scenario(scenario, mode=mode, overrides=pairs, check_conditions=check_conditions)
        base = load_scenario(scenario, check_conditions=False)
        check_before_run(scn, check_conditions=check_conditions)
    settings = CosimSettings.from_scenario(scn, schedule=schedule, dtau=dtau, h_max=h_max, h=h, target=target)
    start = None
    own_plant = plant is None and scn.external is None
    if plant is not None and scn.data.get("plant") != base.data.get("plant"):
        raise ConfigurationError(
            "--set plant.*: the plant values apply to the scenario's own plant FMU, not to --plant "
            f"{plant} (set that FMU's own variables by name: {', '.join(settable_variables(plant)) or 'it has none'})"
        )
    if system is None:
        system = scenario_system(
            scn, base=base, fmu_dir=fmu_dir, plant_fmu=plant, connect=connect, target=settings.target
        )
        if plant_starts:
            start = {PLANT: {**system.start_values.get(PLANT, {}), **plant_starts}}
    elif plant is not None or connect:
        raise ConfigurationError("run(system=...) runs the scenario's own plant; wire plant/connect in scenario_system")
    else:
        start = {CONTROLLER: controller_start_values(scn.params), PLANT: plant_start_values(scn)}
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
    # the step onto T (u held for T·delta by design) and the non-stop phase (u = 0) are not checked
    until = scn.params.T * (1 - scn.delta) if scn.is_prescribed else math.inf
    watch = _RowWatch(csv, notify=notify, factor=hint_factor, until=until)
    try:
        result = system.run(sched, stop_time=scn.stop_time, record=rec, progress=bar, start_values=start, on_row=watch)
    finally:
        watch.close()
        if bar is not None:
            bar.close()
    names = [_field(n) for n in result.data.dtype.names]
    result.data.dtype.names = tuple(names)
    notes = [watch.note] if watch.note else []
    files = {name: path.name for name, path in system.fmus.items()}
    return Result(cosim=result, scenario=scn, settings=settings, own_plant=own_plant, notes=notes, fmu_files=files)


class _RowWatch:
    """Watches the recorded rows as they come: writes them to a CSV file (flushed as the run
    goes, so an interrupted run keeps its trajectory) and notes, once, a step larger than
    ``factor`` times the controller's ``h_next``."""

    def __init__(
        self, csv: str | Path | None, *, notify=None, factor: float = HINT_FACTOR, until: float = math.inf
    ) -> None:
        self.path = Path(csv) if csv is not None else None
        self.until = until
        self.file = None
        self.notify, self.factor = notify, factor
        self.note = ""
        self._cols: tuple[int, int] | None = None
        self._last_flush = 0.0

    def __call__(self, names, row) -> None:
        if self._cols is None:
            fields = [_field(n) for n in names]
            self._cols = (fields.index("h"), fields.index("h_next")) if "h_next" in fields else (-1, -1)
            if self.path is not None:
                self.path.parent.mkdir(parents=True, exist_ok=True)
                self.file = open(self.path, "w")  # noqa: SIM115 - closed in close()
                self.file.write(",".join(f'"{n}"' for n in fields) + "\n")
        if self.file is not None:
            self.file.write(",".join(str(float(v)) for v in row) + "\n")
            now = _time.perf_counter()
            if now - self._last_flush > 0.5:
                self.file.flush()
                self._last_flush = now
        hi, ni = self._cols
        if not self.note and ni >= 0 and float(row[0]) < self.until * (1 - 1e-15):
            h, hint = float(row[hi]), float(row[ni])
            if hint > 0 and h > self.factor * hint:
                self.note = (
                    f"the master's step h = {h:.3g} at t = {float(row[0]):.9g} is {h / hint:.3g}× the controller's "
                    f"recommended h_next = {hint:.3g} (more than {self.factor:g}×): the sampled loop may diverge; "
                    "use --schedule hinted or a smaller --dtau/--h-max"
                )
                if self.notify is not None:
                    self.notify(self.note)

    def close(self) -> None:
        if self.file is not None:
            self.file.close()
            self.file = None


def settable_variables(fmu: str | Path) -> list[str]:
    """The variables of an FMU a start value can be given to (parameters and inputs).

    Parameters
    ----------
    fmu : str or Path
        The ``.fmu`` file (only its model description is read).

    Returns
    -------
    list of str
        Their names, in the model description's order.

    Raises
    ------
    ConfigurationError
        The file is not a readable FMU.
    """
    from fmpy import read_model_description

    try:
        md = read_model_description(str(fmu))
    except Exception as exc:  # noqa: BLE001 - any unreadable file is a configuration error
        raise ConfigurationError(f"{fmu} is not a readable FMU: {exc}") from None
    return [v.name for v in md.modelVariables if v.causality in ("parameter", "input")]


def split_plant_overrides(
    pairs: list, fmu: str | Path, *, external: bool, scenario_paths: list[str] | None = None
) -> tuple[list, dict]:
    """Split ``--set`` pairs into scenario overrides and start values of a plant FMU of one's own.

    A name (optionally prefixed ``plant.`` or ``plant.start.``) that is a parameter or input of
    the FMU — or, given a list of m values, the base of its ``NAME[1]..NAME[m]`` — becomes a
    start value of that FMU, checked against its model description; every other pair stays a
    scenario override. An unprefixed name that also names a scenario value outside ``[plant]``
    (``T`` of ``controller.params.T``) stays the scenario's.

    Parameters
    ----------
    pairs : list of (name, value)
    fmu : path of the plant FMU
    external : bool
        The FMU is the scenario's own ``[plant] fmu`` (then a ``plant.*`` name the FMU lacks
        is an error here; else it is left to the scenario, which refuses it for ``--plant``).
    scenario_paths : list of str, optional
        The scenario's value paths (:func:`~ptac_cosim.scenario.value_paths`).

    Returns
    -------
    (scenario pairs, {FMU variable: value})
    """
    names = settable_variables(fmu)
    known = set(names)
    scenario_pairs, starts = [], {}
    for name, value in pairs:
        key, qualified = name, False
        for prefix in ("plant.start.", "plant."):
            if key.startswith(prefix):
                key, qualified = key[len(prefix) :], True
                break
        parts = key.split(".")
        if not qualified and any(
            p.split(".")[-len(parts) :] == parts and not p.startswith("plant.") for p in scenario_paths or []
        ):
            scenario_pairs.append((name, value))
            continue
        indexed = sorted(
            int(v[len(key) + 1 : -1]) for v in known if v.startswith(f"{key}[") and v[len(key) + 1 : -1].isdigit()
        )
        if key in known:
            if isinstance(value, (list, dict)):
                raise ParameterError(name, value, f"must be one number (the FMU variable {key})")
            starts[key] = value
        elif indexed and isinstance(value, list):
            if len(value) != len(indexed) or indexed != list(range(1, len(indexed) + 1)):
                raise ParameterError(
                    name, value, f"must be a list of {len(indexed)} numbers (the FMU's {key}[1]..{key}[{len(indexed)}])"
                )
            starts.update({f"{key}[{i}]": v for i, v in zip(indexed, value, strict=True)})
        elif qualified and external:
            raise ScenarioError(
                f"--set {name}: the plant FMU {Path(fmu).name} has no parameter or input {key!r} "
                f"(its settable variables: {', '.join(names) or 'none'})"
            )
        else:
            scenario_pairs.append((name, value))
    return scenario_pairs, starts


def check_before_run(scn: Scenario, *, check_conditions: bool = True) -> None:
    """What can be checked before any FMU runs: the controller's order against the plant's and,
    with ``check_conditions``, the theorem's sufficient conditions.

    Raises
    ------
    ParameterError
        The first violated condition, or ``controller.n`` against the plant order.
    """
    n = scn.controller.get("n")
    if scn.plant is not None and n is not None and n != scn.plant.n:
        raise ParameterError("controller.n", n, f"must equal the plant order {scn.plant.n}")
    if check_conditions:
        violations = scn.params.theorem_violations(scn.form) if scn.form else []
        if violations:
            raise violations[0]
