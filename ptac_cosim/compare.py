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
    nominal θ and b (:mod:`ptac_cosim.baselines`; ``control.lqr``, or ``control.place`` when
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
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .baselines import DesignError, LinearDesign, design_state_feedback, linearise
from .core.errors import ParameterError
from .core.gains import check_finite
from .scenario import Scenario, ScenarioError, available_modes, load_scenario, parse_override

__all__ = [
    "CONTROLLERS",
    "CONTROLLER_LABELS",
    "ControllerRun",
    "ComparisonResult",
    "Metrics",
    "compare",
    "controller_variant",
    "lqr_design",
    "metrics",
    "parse_controllers",
]

CONTROLLERS = ("ptac", "hua", "lqr", "asymptotic")
CONTROLLER_LABELS = {
    "ptac": "robust adaptive PT (Ye & Song)",
    "hua": "Hua et al. reduction (b known)",
    "lqr": "LQR on the linearisation",
    "asymptotic": "asymptotic (mu = 1)",
}
#: ‖x(t)‖ ≤ SETTLE_FRACTION·‖x(0)‖ from the settling time on.
SETTLE_FRACTION = 1e-3
_COMPARE_KEYS = {"theta_nominal", "b_nominal", "lqr"}
_LQR_KEYS = {"Q", "R", "poles"}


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


def _nominal(base: Scenario) -> tuple[tuple[float, ...], float, dict]:
    table = dict(base.data.get("compare", {}))
    unknown = sorted(set(table) - _COMPARE_KEYS)
    if unknown:
        raise ScenarioError(f"[compare]: unknown key {unknown[0]!r} (known: {', '.join(sorted(_COMPARE_KEYS))})")
    lqr = dict(table.get("lqr", {}))
    unknown = sorted(set(lqr) - _LQR_KEYS)
    if unknown:
        raise ScenarioError(f"[compare.lqr]: unknown key {unknown[0]!r} (known: {', '.join(sorted(_LQR_KEYS))})")
    theta = table.get("theta_nominal", list(base.plant.nominal_theta))
    if not isinstance(theta, list):
        theta = [theta]
    theta = tuple(check_finite(f"compare.theta_nominal[{i}]", v) for i, v in enumerate(theta, start=1))
    b = check_finite("compare.b_nominal", table.get("b_nominal", base.plant.nominal_b))
    return theta, b, lqr


def lqr_design(base: Scenario) -> LinearDesign:
    """The linear baseline of a scenario: its spec's model linearised at the nominal θ, b.

    Raises
    ------
    DesignError
        The linearisation is not controllable (e.g. ``--set compare.b_nominal=0``).
    """
    theta, b, lqr = _nominal(base)
    A, B = linearise(base.controller_spec(), theta, b)
    try:
        return design_state_feedback(A, B, Q=lqr.get("Q", 1.0), R=lqr.get("R", 1.0), poles=lqr.get("poles"))
    except DesignError as exc:
        raise DesignError(
            f"lqr baseline of {base.name} (theta_nominal = {list(theta)}, b_nominal = {b}): {exc}"
        ) from None


def controller_variant(
    scenario: str | Path,
    controller: str,
    *,
    overrides: list[tuple[str, Any]] | None = None,
    check_conditions: bool = True,
) -> tuple[Scenario, dict]:
    """The scenario of one comparison controller, and the schedule settings it runs with.

    Parameters
    ----------
    scenario : str or Path
        A shipped scenario name or a scenario file (its own mode must be prescribed-time).
    controller : {"ptac", "hua", "lqr", "asymptotic"}
    overrides : list of (name, value)
        The user's ``--set`` overrides, applied to every variant first.

    Returns
    -------
    (Scenario, dict)
        The variant, and keyword overrides of the co-simulation schedule for the controllers
        that are not prescribed-time and have no ``[modes.*.cosim]`` table of their own: the
        ``hinted`` schedule (the controller's h_next, h <= c/(b_lower |rho_hat| K)) capped by the scenario's h_max.
    """
    parse_controllers([controller])
    user = list(overrides or [])
    base = load_scenario(scenario, overrides=user, check_conditions=check_conditions)
    if not base.is_prescribed:
        raise ScenarioError(
            f"compare: scenario {base.name} runs in mode {base.mode!r}; the comparison is of prescribed-time designs "
            "(its own mode must be 'prescribed')"
        )
    horizon = max(base.stop_time, base.params.T + 1.0)
    common = [("simulation.stop_time", horizon)]
    mode = None
    schedule: dict = {}
    # not prescribed-time: follow the controller's stable-step hint h_next (see core.stepping), capped by h_max
    hinted = {"schedule": "hinted", "h_max": float(base.data.get("cosim", {}).get("h_max", 0.01))}
    p = "controller.params."
    if controller == "hua":
        _, b, _ = _nominal(base)
        if b == 0 or not math.isfinite(1.0 / b):
            raise ParameterError("compare.b_nominal", b, "must be non-zero (Hua et al.'s u = ubar / b)")
        extra = [
            ("controller.form", "hua"),
            (p + "gamma_rho", 0.0),
            (p + "rho_hat0", 1.0 / b),
            (p + "gamma_delta", 0.0),
            (p + "delta_hat0", 0.0),
        ]
    elif controller == "lqr":
        design = lqr_design(base)
        extra = [
            ("controller.form", "linear"),
            (p + "mode", "asymptotic"),
            (p + "k", [float(v) for v in design.K]),
            (p + "gamma_rho", 0.0),
            (p + "rho_hat0", 1.0),
            (p + "gamma_delta", 0.0),
            (p + "delta_hat0", 0.0),
        ]
        schedule = hinted
    elif controller == "asymptotic":
        if "asymptotic" in available_modes(scenario):
            mode, extra = "asymptotic", []
        else:
            decay = base.params.eps_decay or 0.1
            extra = [(p + "mode", "asymptotic"), (p + "eps_decay", decay)]
            schedule = hinted
    else:
        extra = []
    scn = load_scenario(scenario, mode=mode, overrides=user + extra + common, check_conditions=check_conditions)
    return scn, schedule


# ---------------------------------------------------------------------------------------------- metrics
@dataclass(frozen=True)
class Metrics:
    """What the comparison table reports for one run (norms are Euclidean).

    Attributes
    ----------
    x0 : float
        ‖x(0)‖.
    at : dict
        Checkpoint label → ‖x(t)‖ (NaN when the run did not reach t).
    max_u, u2 : float
        max|u| and ∫u² dt over the run.
    settling_time : float
        The time from which on ‖x‖ ≤ 10⁻³‖x(0)‖ (NaN: not settled within the run).
    diverged : bool
        The run stopped early or went non-finite, or ended with ‖x‖ > ‖x(0)‖.
    t_end : float
        The last time reached.
    """

    x0: float
    at: dict
    max_u: float
    u2: float
    settling_time: float
    diverged: bool
    t_end: float


def checkpoints(T: float) -> list[tuple[str, float]]:
    """The table's checkpoints: 0.5T, 0.9T, T(1 − 10⁻⁶), T + 1 s."""
    return [("0.5T", 0.5 * T), ("0.9T", 0.9 * T), ("T(1-1e-6)", T * (1 - 1e-6)), ("T+1s", T + 1.0)]


def metrics(time: np.ndarray, states: np.ndarray, u: np.ndarray, T: float, *, hold: bool, finished: bool) -> Metrics:
    """The comparison metrics of a trajectory.

    Parameters
    ----------
    time : ndarray (m,)
    states : ndarray (m, n)
    u : ndarray (m,)
    T : float
        The prescribed time (checkpoints).
    hold : bool
        u is held over each interval (co-simulation: ∫u² = Σ u_k² h_k); else trapezoidal.
    finished : bool
        Whether the run reached its stop time.
    """
    time = np.asarray(time, dtype=float)
    states = np.asarray(states, dtype=float).reshape(len(time), -1)
    u = np.asarray(u, dtype=float)
    norm = np.linalg.norm(states, axis=1)
    finite = bool(np.all(np.isfinite(norm)) and np.all(np.isfinite(u)))
    good = np.isfinite(norm)
    x0 = float(norm[0]) if len(norm) else math.nan
    at = {}
    for label, t in checkpoints(T):
        if len(time) and time[0] <= t <= time[-1] and good.all():
            at[label] = float(np.linalg.norm([np.interp(t, time, states[:, j]) for j in range(states.shape[1])]))
        else:
            at[label] = math.nan
    uf = np.where(np.isfinite(u), u, 0.0)
    max_u = float(np.max(np.abs(u))) if len(u) and finite else math.inf
    if len(time) < 2:
        u2 = 0.0
    elif hold:
        u2 = float(np.sum(uf[:-1] ** 2 * np.diff(time)))
    else:
        u2 = float(np.trapezoid(uf**2, time))
    tol = SETTLE_FRACTION * x0
    above = np.flatnonzero(~(norm <= tol))
    if not finite or not len(norm):
        settle = math.nan
    elif above.size == 0:
        settle = float(time[0])
    elif above[-1] == len(norm) - 1:
        settle = math.nan
    else:
        k = int(above[-1])
        n0, n1 = norm[k], norm[k + 1]
        frac = (n0 - tol) / (n0 - n1) if n0 != n1 else 1.0
        settle = float(time[k] + frac * (time[k + 1] - time[k]))
    diverged = (not finished) or (not finite) or (len(norm) > 0 and norm[-1] > x0)
    return Metrics(
        x0=x0,
        at=at,
        max_u=max_u,
        u2=u2,
        settling_time=settle,
        diverged=bool(diverged),
        t_end=float(time[-1]) if len(time) else math.nan,
    )


# ---------------------------------------------------------------------------------------------- runs
@dataclass
class ControllerRun:
    """One controller's run: its scenario, trajectory (structured array) and metrics."""

    controller: str
    scenario: Scenario
    data: np.ndarray
    metrics: Metrics
    status: str
    detail: str = ""
    steps: int = 0

    @property
    def label(self) -> str:
        return CONTROLLER_LABELS[self.controller]


@dataclass
class ComparisonResult:
    """The runs of ``compare``; :meth:`table` prints, :meth:`plot` draws, :meth:`write` saves."""

    scenario: str
    runs: list[ControllerRun]
    reference: bool
    T: float
    design: LinearDesign | None = None

    def table(self) -> str:
        """One row per controller: ‖x‖ at the checkpoints, max|u|, ∫u², settling time, diverged."""
        marks = [label for label, _ in checkpoints(self.T)]
        how = "monolithic reference" if self.reference else "co-simulation"
        x0 = self.runs[0].metrics.x0 if self.runs else math.nan
        head = (
            f"{self.scenario}: controllers compared ({how}), T = {self.T:g} s, ‖x(0)‖ = {x0:.4g}; "
            f"settling: ‖x‖ ≤ {SETTLE_FRACTION:g}·‖x(0)‖ from then on"
        )
        cols = [f"‖x({m})‖" for m in marks] + ["max|u|", "∫u²dt", "t_settle", "diverged"]
        lines = [head, f"  {'controller':<11}" + "".join(f"{c:>15}" for c in cols) + "  status"]
        for r in self.runs:
            m = r.metrics
            cells = [f"{m.at[k]:>15.3e}" for k in marks]
            cells += [f"{m.max_u:>15.4g}", f"{m.u2:>15.4g}"]
            cells.append(f"{m.settling_time:>15.4g}" if math.isfinite(m.settling_time) else f"{'never':>15}")
            cells.append(f"{'yes' if m.diverged else 'no':>15}")
            status = r.status + (f" ({r.detail})" if r.detail else "")
            lines.append(f"  {r.controller:<11}" + "".join(cells) + f"  {status}")
        if self.design is not None:
            d = self.design
            poles = ", ".join(f"{p.real:.3g}{p.imag:+.3g}j" if p.imag else f"{p.real:.3g}" for p in d.poles)
            lines.append(f"  lqr: {d.method} gain K = {np.array2string(d.K, precision=4)}, poles of A - BK: {poles}")
        return "\n".join(lines)

    def to_csv(self, path: str | Path) -> Path:
        """The metrics table as CSV (one row per controller)."""
        path = Path(path)
        marks = [label for label, _ in checkpoints(self.T)]
        header = ["controller", *(f"norm_x_{m}" for m in marks), "max_u", "int_u2", "t_settle", "diverged", "status"]
        rows = [",".join(header)]
        for r in self.runs:
            m = r.metrics
            cells = [r.controller, *(repr(m.at[k]) for k in marks), repr(m.max_u), repr(m.u2)]
            cells += [repr(m.settling_time), str(m.diverged).lower(), r.status]
            rows.append(",".join(cells))
        path.write_text("\n".join(rows) + "\n")
        return path

    def plot(self, path: str | Path) -> Path:
        from .plotting import plot_compare

        how = "reference" if self.reference else "co-simulation"
        return plot_compare(
            [(r.controller, r.data) for r in self.runs],
            path,
            title=f"{self.scenario}: controllers compared ({how})",
            T=self.T,
        )

    def write(self, out: str | Path) -> list[Path]:
        """Write the figure, the table and every trajectory into ``out``; return the paths."""
        from fmpy.util import write_csv

        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        kind = "reference" if self.reference else "cosim"
        stem = f"{self.scenario}_compare"
        paths = [self.to_csv(out / f"{stem}{'_reference' if self.reference else ''}.csv")]
        for r in self.runs:
            p = out / f"{self.scenario}_{r.controller}_{kind}.csv"
            write_csv(str(p), r.data)
            paths.append(p)
        if self.runs:
            paths.append(self.plot(out / f"{stem}{'_reference' if self.reference else ''}.png"))
        return paths


def _run_one(
    scenario: str | Path,
    controller: str,
    *,
    overrides: list,
    reference: bool,
    fmu_dir: Path | None,
    check_conditions: bool,
    progress: bool,
    T: float,
) -> ControllerRun:
    from . import cosim
    from .reference import simulate_reference

    scn, schedule = controller_variant(scenario, controller, overrides=overrides, check_conditions=check_conditions)
    names = [f"x{i + 1}" for i in range(scn.plant.n)]
    if reference:
        try:
            result = simulate_reference(scn)
        except (RuntimeError, ValueError, FloatingPointError, OverflowError) as exc:
            empty = np.zeros(0, dtype=[("time", float), *((n, float) for n in names), ("u", float)])
            m = metrics(np.zeros(0), np.zeros((0, len(names))), np.zeros(0), T, hold=False, finished=False)
            return ControllerRun(controller, scn, empty, m, "failed", str(exc).splitlines()[0])
        d = result.data
        finished = bool(d["time"][-1] >= scn.stop_time * (1 - 1e-12))
        m = metrics(d["time"], np.column_stack([d[n] for n in names]), d["u"], T, hold=False, finished=finished)
        return ControllerRun(controller, scn, d, m, "finished" if finished else "stopped early", steps=len(d))
    base = load_scenario(scenario, check_conditions=False)
    kwargs = {"fmu_dir": fmu_dir} if fmu_dir is not None else {}
    result = cosim.run(scn, base=base, progress=progress, **schedule, **kwargs)
    d = result.data
    m = metrics(d["time"], np.column_stack([d[n] for n in names]), d["u"], T, hold=True, finished=result.ok)
    detail = ""
    if not result.ok and result.cosim.failure is not None:
        detail = str(result.cosim.failure).splitlines()[0]
    return ControllerRun(controller, scn, d, m, result.cosim.status, detail, steps=max(len(d) - 1, 0))


def compare(
    scenario: str | Path,
    controllers: str | list[str] | tuple[str, ...] = CONTROLLERS,
    *,
    overrides: list | None = None,
    reference: bool = False,
    fmu_dir: Path | None = None,
    check_conditions: bool = True,
    progress: bool = False,
) -> ComparisonResult:
    """Run each controller on the scenario's plant and collect the comparison.

    Parameters
    ----------
    scenario : str or Path
        A shipped scenario name or a scenario file (prescribed-time mode).
    controllers : str or sequence
        Any of ``ptac``, ``hua``, ``lqr``, ``asymptotic`` (comma-separated string or list).
    overrides : list
        ``"name=value"`` strings or (name, value) pairs, as ``--set``.
    reference : bool
        Use the monolithic reference instead of the co-simulation.
    fmu_dir : Path, optional
        Where FMUs are built.

    Raises
    ------
    ScenarioError, ParameterError, DesignError
        Bad input: unknown controller, bad override, a baseline that cannot be designed.
    """
    names = parse_controllers(controllers)
    pairs = [parse_override(o) if isinstance(o, str) else tuple(o) for o in overrides or []]
    base = load_scenario(scenario, overrides=pairs, check_conditions=check_conditions)
    design = lqr_design(base) if "lqr" in names else None
    for name in names:  # fail on bad input before the first (long) run
        controller_variant(scenario, name, overrides=pairs, check_conditions=check_conditions)
    runs = []
    for name in names:
        if progress:
            print(f"compare: {name} ({CONTROLLER_LABELS[name]}) ...", file=sys.stderr, flush=True)
        runs.append(
            _run_one(
                scenario,
                name,
                overrides=pairs,
                reference=reference,
                fmu_dir=fmu_dir,
                check_conditions=check_conditions,
                progress=progress,
                T=base.params.T,
            )
        )
    return ComparisonResult(scenario=base.name, runs=runs, reference=reference, T=base.params.T, design=design)


__all__ += ["DesignError", "checkpoints"]
