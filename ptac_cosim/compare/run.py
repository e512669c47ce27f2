"""The paper's controller side by side with simpler designs, on the same plant (``ptac-cosim compare``).

Four controllers, each a variant of one scenario (same plant, same θ(t), b(t), same x(0)):

``ptac``
    The scenario's own controller: Theorem 1 or 2, prescribed time T.
``hua``
    Hua et al.'s time-invariant prescribed-time controller — the reduction of Theorem 1 in
    the paper's remark after [dVntau_mid] (v_i ≡ 0, certainty-equivalence ū; spec form
    ``"hua"``), with b taken as known: u = ū / b_nominal.
``lqr``
    A linear state feedback u = −K x designed on the linearisation at the origin with the
    nominal θ and b (:mod:`ptac_cosim.compare.baselines`; ``control.lqr``, or ``control.place`` when
    ``[compare.lqr] poles`` is given).
``asymptotic``
    The paper's law with μ = 1 (Table 2's asymptotic controller; Example 1's congelation-of-
    variables comparison): the scenario's ``[modes.asymptotic]`` table when it has one, else
    ``mode = "asymptotic"`` with a decaying ε (ε₀ e^{−0.1 t}).

The nominal values come from the scenario's optional ``[compare]`` table (``theta_nominal``,
``b_nominal``; default: the plant's time-averages) and ``[compare.lqr]`` (``Q``, ``R``,
``poles``). All runs share the horizon max(stop time, T + 1 s). Each run is a co-simulation
(controller FMU + plant FMU) or, with ``reference=True``, the monolithic reference.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..config.errors import ScenarioError
from ..config.experiment import Experiment, experiment
from ..core.errors import ParameterError
from ..core.gains import check_finite
from ..results.metrics import SETTLE_FRACTION, Metrics, table_metrics
from ..results.trajectory import Trajectory
from .baselines import DesignError, LinearDesign, design_state_feedback, linearise

__all__ = [
    "CONTROLLERS",
    "CONTROLLER_LABELS",
    "ControllerRun",
    "ComparisonResult",
    "compare",
    "controller_variant",
    "lqr_design",
    "parse_controllers",
]

CONTROLLERS = ("ptac", "hua", "lqr", "asymptotic")
CONTROLLER_LABELS = {
    "ptac": "robust adaptive PT (Ye & Song)",
    "hua": "Hua et al. reduction (b known)",
    "lqr": "LQR on the linearisation",
    "asymptotic": "asymptotic (mu = 1)",
}


def parse_controllers(text: str | list[str] | tuple[str, ...]) -> list[str]:
    """The controller names of ``--controllers`` (comma-separated), validated, in the order given.

    Raises
    ------
    ScenarioError
        An unknown or repeated name, or none at all.
    """
    names = [s.strip() for s in text.split(",")] if isinstance(text, str) else [str(s).strip() for s in text]
    names = [s for s in names if s]
    if not names:
        raise ScenarioError(f"--controllers {text!r}: give at least one of {', '.join(CONTROLLERS)}")
    for name in names:
        if name not in CONTROLLERS:
            raise ScenarioError(f"--controllers: unknown controller {name!r} (known: {', '.join(CONTROLLERS)})")
    dup = sorted({s for s in names if names.count(s) > 1})
    if dup:
        raise ScenarioError(f"--controllers: {dup[0]!r} given twice")
    return names


def _nominal(exp: Experiment) -> tuple[tuple[float, ...], float, dict]:
    """The nominal θ and b of the designs, and the LQR's weights: the ``[compare]`` table's
    (validated with the experiment, :class:`~ptac_cosim.config.settings.CompareSettings`), else
    the plant's own nominal values."""
    table, plant = exp.compare_settings, exp.scenario.plant
    missing = [k for k in ("theta_nominal", "b_nominal") if getattr(table, k) is None]
    if missing and not _has_nominal(plant):
        raise ScenarioError(
            f"compare: scenario {exp.name} has no [compare] {' and '.join(missing)} and its plant "
            f"({_plant_kind(exp)}) has no nominal values to take them from"
        )
    theta = table.theta_nominal
    if theta is None:
        theta = tuple(check_finite(f"compare.theta_nominal[{i}]", v) for i, v in enumerate(plant.nominal_theta, 1))
    b = table.b_nominal if table.b_nominal is not None else check_finite("compare.b_nominal", plant.nominal_b)
    return theta, b, dict(table.lqr)


def _has_nominal(plant) -> bool:
    """Whether a plant model knows its nominal θ and b (the shipped plants: their time-averages)."""
    try:
        plant.nominal_theta, plant.nominal_b  # noqa: B018 - the check is whether they exist
    except (AttributeError, NotImplementedError):
        return False
    return True


def _plant_kind(exp: Experiment) -> str:
    scn = exp.scenario
    if scn.plant is None or exp.plant_fmu is not None:
        return "a plant FMU"
    return "a plant from equations" if scn.equations is not None else f"the {scn.plant.name} model"


def needs_nominal(exp: Experiment) -> str:
    """Why Hua et al.'s reduction and the LQR baseline cannot be designed for ``exp`` ('' if they
    can): they need the nominal θ and b, from the shipped plant's time-averages or the
    scenario's ``[compare]`` table."""
    table = exp.compare_settings
    if (table.theta_nominal is not None and table.b_nominal is not None) or _has_nominal(exp.scenario.plant):
        return ""
    return (
        f"{_plant_kind(exp)} has no nominal theta and b: give [compare] theta_nominal and b_nominal to "
        "compare Hua et al.'s reduction and the LQR baseline"
    )


def lqr_design(exp: Experiment) -> LinearDesign:
    """The linear baseline of a scenario: its spec's model linearised at the nominal θ, b.

    Raises
    ------
    DesignError
        The linearisation is not controllable (e.g. ``--set compare.b_nominal=0``).
    """
    theta, b, lqr = _nominal(exp)
    A, B = linearise(exp.scenario.controller_spec(), theta, b)
    try:
        return design_state_feedback(A, B, Q=lqr.get("Q", 1.0), R=lqr.get("R", 1.0), poles=lqr.get("poles"))
    except DesignError as exc:
        raise DesignError(
            f"lqr baseline of {exp.name} (theta_nominal = {list(theta)}, b_nominal = {b}): {exc}"
        ) from None


def controller_variant(exp: Experiment, controller: str) -> Experiment:
    """The experiment of one comparison controller: a variant of ``exp`` (same plant, x(0),
    θ(t), b(t)), on the common horizon max(stop time, T + 1 s).

    ``hua`` and ``lqr`` are :func:`dataclasses.replace` of it (another spec form and
    parameters); ``asymptotic`` is the scenario's ``[modes.asymptotic]`` table when it has one
    (:meth:`~ptac_cosim.config.experiment.Experiment.variant`: the tree already read, resolved again),
    else ``mode = "asymptotic"`` with a decaying ε. The controllers that are not prescribed-time
    and have no ``[modes.*.cosim]`` table of their own run the ``hinted`` schedule (the
    controller's h_next, h ≤ c/(b_lower |ρ̂| K)) capped by the experiment's h_max.

    Raises
    ------
    ScenarioError
        ``exp`` is not in prescribed-time mode, or an unknown controller.
    ParameterError, DesignError
        The variant's values are invalid (``compare.b_nominal = 0``), or no LQR can be designed.
    """
    parse_controllers([controller])
    if not exp.is_prescribed:
        raise ScenarioError(
            f"compare: scenario {exp.name} runs in mode {exp.mode!r}; the comparison is of prescribed-time designs "
            "(its own mode must be 'prescribed')"
        )
    horizon = max(exp.stop_time, exp.T + 1.0)
    hinted = {"schedule": "hinted", "h_max": exp.settings.h_max}
    if controller == "hua":
        _, b, _ = _nominal(exp)
        if b == 0 or not math.isfinite(1.0 / b):
            raise ParameterError("compare.b_nominal", b, "must be non-zero (Hua et al.'s u = ubar / b)")
        return exp.with_controller(
            form="hua", stop_time=horizon, gamma_rho=0.0, rho_hat0=1.0 / b, gamma_delta=0.0, delta_hat0=0.0
        )
    if controller == "lqr":
        design = lqr_design(exp)
        return exp.with_controller(
            form="linear",
            stop_time=horizon,
            mode="asymptotic",
            k=tuple(float(v) for v in design.K),
            gamma_rho=0.0,
            rho_hat0=1.0,
            gamma_delta=0.0,
            delta_hat0=0.0,
        ).with_settings(**hinted)
    if controller == "asymptotic":
        if exp.source is not None and "asymptotic" in exp.source.modes:
            return exp.variant(mode="asymptotic", values=[("simulation.stop_time", horizon)])
        decay = exp.params.eps_decay or 0.1
        return exp.with_controller(stop_time=horizon, mode="asymptotic", eps_decay=decay).with_settings(**hinted)
    return exp.with_controller(stop_time=horizon)


# ---------------------------------------------------------------------------------------------- runs
@dataclass
class ControllerRun:
    """One controller's run: its trajectory (with its experiment) and the table's metrics."""

    controller: str
    trajectory: Trajectory
    metrics: Metrics
    detail: str = ""

    @property
    def label(self) -> str:
        return CONTROLLER_LABELS[self.controller]

    @property
    def experiment(self) -> Experiment:
        return self.trajectory.experiment

    @property
    def data(self) -> np.ndarray:
        return self.trajectory.data

    @property
    def status(self) -> str:
        return self.trajectory.status

    @property
    def steps(self) -> int:
        return self.trajectory.steps


@dataclass
class ComparisonResult:
    """The runs of ``compare``; :meth:`table` prints, :meth:`plot` draws, :meth:`write` saves."""

    experiment: Experiment
    runs: list[ControllerRun]
    reference: bool
    design: LinearDesign | None = None
    notes: list[str] = field(default_factory=list)

    @property
    def scenario(self) -> str:
        return self.experiment.name

    @property
    def T(self) -> float:
        return self.experiment.T

    def _marks(self) -> list[str]:
        return [label for label, _ in self.experiment.checkpoints]

    def table(self) -> str:
        """One row per controller: ‖x‖₂ at the checkpoints and at the end, max|u|, ∫u², settling
        time, diverged."""
        marks = self._marks()
        how = "monolithic reference" if self.reference else "co-simulation"
        x0 = self.runs[0].metrics.x0 if self.runs else math.nan
        end = self.runs[0].metrics.t_end if self.runs else math.nan
        head = (
            f"{self.scenario}: controllers compared ({how}), T = {self.T:g} s, ‖x(0)‖₂ = {x0:.4g}; "
            f"settling: ‖x‖₂ ≤ {SETTLE_FRACTION:g}·max(1, ‖x(0)‖₂) from then on; end: t = {end:g} s"
        )
        cols = [f"‖x({m})‖₂" for m in marks] + ["‖x(end)‖₂", "max|u|", "∫u²dt", "t_settle", "diverged"]
        lines = [head, f"  {'controller':<11}" + "".join(f"{c:>17}" for c in cols) + "  status"]
        for r in self.runs:
            m = r.metrics
            cells = [f"{m.at[k]:>17.3e}" for k in marks] + [f"{m.final:>17.3e}"]
            cells += [f"{m.max_u:>17.4g}", f"{m.u2:>17.4g}"]
            cells.append(f"{m.settling_time:>17.4g}" if math.isfinite(m.settling_time) else f"{'never':>17}")
            cells.append(f"{'yes' if m.diverged else 'no':>17}")
            status = r.status + (f" ({r.detail})" if r.detail else "")
            lines.append(f"  {r.controller:<11}" + "".join(cells) + f"  {status}")
        if self.design is not None:
            d = self.design
            poles = ", ".join(f"{p.real:.3g}{p.imag:+.3g}j" if p.imag else f"{p.real:.3g}" for p in d.poles)
            lines.append(f"  lqr: {d.method} gain K = {np.array2string(d.K, precision=4)}, poles of A - BK: {poles}")
        lines += [f"  note: {note}" for note in self.notes]
        return "\n".join(lines)

    def to_csv(self, path: str | Path) -> Path:
        """The metrics table as CSV (one row per controller)."""
        path = Path(path)
        marks = self._marks()
        header = ["controller", *(f"norm_x_{m}" for m in marks), "norm_x_end", "max_u", "int_u2", "t_settle"]
        rows = [",".join([*header, "diverged", "status"])]
        for r in self.runs:
            m = r.metrics
            cells = [r.controller, *(repr(m.at[k]) for k in marks), repr(m.final), repr(m.max_u), repr(m.u2)]
            cells += [repr(m.settling_time), str(m.diverged).lower(), r.status]
            rows.append(",".join(cells))
        path.write_text("\n".join(rows) + "\n")
        return path

    def plot(self, path: str | Path) -> Path:
        from ..results.plotting import plot_compare

        how = "reference" if self.reference else "co-simulation"
        return plot_compare(
            [(r.controller, r.data) for r in self.runs],
            path,
            title=f"{self.scenario}: controllers compared ({how})",
            T=self.T,
        )

    def write(self, out: str | Path) -> list[Path]:
        """Write the figure, the table and every trajectory into ``out``; return the paths."""
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        kind = "reference" if self.reference else "cosim"
        stem = f"{self.scenario}_compare"
        paths = [self.to_csv(out / f"{stem}{'_reference' if self.reference else ''}.csv")]
        for r in self.runs:
            paths.append(r.trajectory.to_csv(out / f"{self.scenario}_{r.controller}_{kind}.csv"))
        if self.runs:
            paths.append(self.plot(out / f"{stem}{'_reference' if self.reference else ''}.png"))
        return paths


def _run_one(
    exp: Experiment, controller: str, *, marks: list, reference: bool, fmu_dir: Path | None, progress: bool
) -> ControllerRun:
    from ..engines.simulation import simulate

    if reference:
        try:
            traj = simulate(exp, engine="reference")
        except (RuntimeError, ValueError, FloatingPointError, OverflowError) as exc:
            names = [f"x{i + 1}" for i in range(exp.params.n)]
            empty = np.zeros(0, dtype=[("time", float), *((n, float) for n in names), ("u", float)])
            traj = Trajectory(empty, status="failed", engine="reference", experiment=exp)
            m = table_metrics(np.zeros(0), np.zeros(0), np.zeros(0), marks, held=False, finished=False)
            return ControllerRun(controller, traj, m, str(exc).splitlines()[0])
        if not traj.time[-1] >= exp.stop_time * (1 - 1e-12):
            traj.status = "stopped early"
        m = table_metrics(traj.time, traj.norm(), traj.data["u"], marks, held=False, finished=traj.ok)
        return ControllerRun(controller, traj, m)
    kwargs = {"fmu_dir": fmu_dir} if fmu_dir is not None else {}
    traj = simulate(exp, progress=progress, **kwargs)
    m = table_metrics(traj.time, traj.norm(), traj.data["u"], marks, held=True, finished=traj.ok)
    detail = str(traj.failure).splitlines()[0] if not traj.ok and traj.failure is not None else ""
    return ControllerRun(controller, traj, m, detail)


def compare(
    scenario: str | Path | Experiment,
    controllers: str | list[str] | tuple[str, ...] = CONTROLLERS,
    *,
    overrides: list | None = None,
    reference: bool = False,
    fmu_dir: Path | None = None,
    check_conditions: bool = True,
    progress: bool = False,
    target: str | None = None,
) -> ComparisonResult:
    """Run each controller on the scenario's plant and collect the comparison.

    The scenario is read and resolved once (an :class:`~ptac_cosim.config.experiment.Experiment`);
    the controllers are its variants (:func:`controller_variant`), every one of them built —
    and so checked — before the first (long) run.

    Parameters
    ----------
    scenario : str, Path or Experiment
        A shipped scenario name, a scenario file or an experiment (prescribed-time mode).
    controllers : str or sequence
        Any of ``ptac``, ``hua``, ``lqr``, ``asymptotic`` (comma-separated string or list).
    overrides : list
        ``"name=value"`` strings or (name, value) pairs, as ``--set``.
    reference : bool
        Use the monolithic reference instead of the co-simulation.
    fmu_dir : Path, optional
        Where FMUs are built.
    target : {"pythonfmu", "native"}, optional
        The FMUs' build (default: the scenario's ``[cosim] target``).

    Raises
    ------
    ScenarioError, ParameterError, DesignError
        Bad input: unknown controller, bad override, a baseline that cannot be designed.
    """
    names = parse_controllers(controllers)
    if isinstance(scenario, Experiment):
        exp = scenario
    else:
        exp = experiment(scenario, overrides=overrides, check_conditions=check_conditions, target=target)
    notes = []
    if reference and not exp.own_plant:
        raise ScenarioError(
            f"compare --reference: {exp.name} runs {_plant_kind(exp)}, which has no monolithic model (only the "
            "co-simulation runs it); compare it without --reference"
        )
    if not exp.own_plant:
        notes.append(f"{_plant_kind(exp)}: co-simulation only, no monolithic reference")
    why = needs_nominal(exp)
    if why and {"hua", "lqr"} & set(names):
        left = [n for n in names if n in ("hua", "lqr")]
        notes.append(f"left out {', '.join(left)}: {why}")
        names = [n for n in names if n not in ("hua", "lqr")]
    design = lqr_design(exp) if "lqr" in names else None
    variants = {name: controller_variant(exp, name) for name in names}  # bad input fails before any run
    runs = []
    for name, variant in variants.items():
        if progress:
            print(f"compare: {name} ({CONTROLLER_LABELS[name]}) ...", file=sys.stderr, flush=True)
        runs.append(
            _run_one(variant, name, marks=exp.checkpoints, reference=reference, fmu_dir=fmu_dir, progress=progress)
        )
    return ComparisonResult(experiment=exp, runs=runs, reference=reference, design=design, notes=notes)


__all__ += ["DesignError"]
