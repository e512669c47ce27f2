"""Communication steps to reach T(1 − δ): τ-uniform and hinted schedules against a fixed step.

For each example (``wing-rock``, ``benchmark``) and δ = 1e-3, 1e-6, 1e-9 it counts the
communication steps the co-simulation (controller FMU + plant FMU, fmpy master) takes to
reach T(1 − δ) in three ways:

* **τ-uniform** — the scenario's default ``[cosim]`` schedule (``dtau``, ``h_max``), run with
  ``simulation.delta = δ`` and ``simulation.stop_time = T``, so the grid lands exactly on
  T(1 − δ); the count is ``Trajectory.steps_to(T(1 − δ))``.
* **hinted** — ``schedule="hinted"``: the controller's ``h_next`` output (its own FMU
  parameters ``dtau``, ``h_max``, ``gain_factor``, left at their defaults as ``cosim.run``
  leaves them), capped by the scenario's ``h_max``; same overrides, same count.
* **fixed** — the largest fixed step h = T/N, N from the doubling list ``--n-start``·2^k,
  that stays *stable* up to T(1 − δ), with the controller's fixed-step guard off
  (``fixed_step_guard = False``). The scenario loader refuses ``simulation.stop_time < T``
  for the prescribed-time mode, so the run is :meth:`CoSimulation.run` with
  ``stop_time = T(1 − δ)`` given directly (the fixed grid ``i·h``, its last step shortened to
  land on T(1 − δ), as a fixed-step importer with that stop time does). *Stable* means: the
  run finished (no discard, no error), every recorded u is finite and
  ‖x(T(1 − δ))‖ ≤ max(``--factor`` × the τ-uniform run's ‖x(T(1 − δ))‖, ``--floor`` × ‖x(0)‖)
  (default factor 10, floor 1e-3); with ``--u-factor F`` also max|u| over the applied steps
  ≤ F × the τ-uniform run's. The search stops at the first stable N, or — reported as "not
  within budget" — when the next N would need more than ``--max-steps`` steps or, at the
  last run's cost per step, push the cell's wall time past ``--budget`` seconds (the budget
  decides whether the next run starts; a run that turns out slower than estimated — the FMUs'
  per-step cost varies with the machine's load — can take the cell past it).

Norms are Euclidean. max|u| is over the *applied* controls, i.e. the recorded u at every
communication point before T(1 − δ) (the u read at T(1 − δ) itself is never held in the
fixed-step run, which stops there; the second table gives it as |u(T(1 − δ))|: what a
fixed-step importer running on would hold next). Prints two Markdown tables to stdout (the
summary, then every fixed-step N tried); progress goes to stderr.

Usage::

    python benchmarks/steps_to_T.py [--examples wing-rock,benchmark] [--deltas 1e-3,1e-6,1e-9]
                                    [--max-steps 200000] [--budget 120] [--n-start 100]
                                    [--factor 10] [--floor 1e-3] [--u-factor F] [--fmu-dir build/fmus]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ptac_cosim.config.experiment import CosimSettings, Experiment
from ptac_cosim.config.scenario import load_scenario
from ptac_cosim.cosim.schedules import make_schedule
from ptac_cosim.cosim.system import CONTROLLER, PLANT, default_record, experiment_system
from ptac_cosim.engines import run as cosim
from ptac_cosim.fmus.build import DEFAULT_OUT
from ptac_cosim.fmus.parameters import controller_starts, plant_starts


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


@dataclass
class Point:
    """A run's state at T(1 − δ)."""

    steps: int  # communication steps to T(1 − δ) (-1: not reached)
    x_rel: float  # ‖x(T(1 − δ))‖ / ‖x(0)‖
    max_u: float  # max|u| over the applied steps
    u_end: float  # |u| read at T(1 − δ) (the control the next step would hold)
    status: str
    wall: float


@dataclass
class Search:
    """The fixed-step search of one cell."""

    found: int | None = None  # N of the first stable run
    tried: list = field(default_factory=list)  # (N, Point, stable)
    stop_reason: str = ""
    wall: float = 0.0


def _point(time_: np.ndarray, x: np.ndarray, u: np.ndarray, t_end: float, x0: float, status: str, wall: float):
    idx = np.flatnonzero(time_ >= t_end)
    if not idx.size:
        return Point(-1, math.nan, math.nan, math.nan, status, wall)
    k = int(idx[0])
    applied = u[:k]
    max_u = float(np.max(np.abs(applied))) if np.all(np.isfinite(u[: k + 1])) and applied.size else math.inf
    return Point(k, float(np.linalg.norm(x[k])) / x0, max_u, abs(float(u[k])), status, wall)


def scheduled_run(name: str, schedule: str | None, T: float, delta: float, fmu_dir: Path) -> Point:
    """τ-uniform (``schedule=None``: the scenario default) or hinted run with stop time T."""
    overrides = [("simulation.stop_time", T), ("simulation.delta", delta)]
    start = time.perf_counter()
    res = cosim.run(name, schedule=schedule, overrides=overrides, fmu_dir=fmu_dir)
    wall = time.perf_counter() - start
    d = res.data
    x = np.column_stack([d[s] for s in res.state_names()])
    t_end = T * (1 - delta)
    p = _point(d["time"], x, d["u"], t_end, float(np.linalg.norm(res.experiment.scenario.x0)), res.status, wall)
    if p.steps >= 0 and d["time"][p.steps] != t_end:
        log(f"  note: {schedule or 'tau'} grid does not land on T(1 - δ): t = {d['time'][p.steps]!r}")
    return p


def fixed_run(system, T: float, delta: float, N: int, x0: float) -> Point:
    h = T / N
    t_end = T * (1 - delta)
    sched = make_schedule("fixed", T=T, delta=delta, dtau=0.1, h_max=h, h=h, prescribed=True)
    start = time.perf_counter()
    res = system.run(sched, stop_time=t_end, record=default_record(system), max_steps=N + 10)
    wall = time.perf_counter() - start
    d = res.data
    states = [c.input for c in system.connections if c.target == CONTROLLER]
    x = np.column_stack([d[f"{CONTROLLER}.{s}"] for s in states])
    u = d["u"] if "u" in d.dtype.names else d[f"{CONTROLLER}.u"]
    if not res.ok:
        reason = str(res.failure).split(":", 2)[-1].strip()[:80] if res.failure else ""
        log(f"    N = {N}: {res.status} at t = {d['time'][-1]:.9g} ({reason})")
    return _point(d["time"], x, u, t_end, x0, res.status, wall)


def search_fixed(
    system, T: float, delta: float, x0: float, tau: Point, args: argparse.Namespace
) -> tuple[Search, float]:
    """The first N = n_start·2^k whose fixed-step run is stable; returns the search and the bound on ‖x‖/‖x0‖."""
    bound = max(args.factor * tau.x_rel, args.floor)
    s = Search()
    N, last = args.n_start, None  # last: (N, wall) of the previous run
    while True:
        steps_needed = math.ceil(N * (1 - delta) - 1e-9)
        if steps_needed > args.max_steps:
            s.stop_reason = f"N = {N} needs {steps_needed} steps > {args.max_steps}"
            break
        if last is not None:
            estimate = last[1] * N / last[0]
            if s.wall + estimate > args.budget:
                s.stop_reason = f"N = {N}: ≈ {estimate:.1f} s more, {s.wall:.1f} s of {args.budget:g} s spent"
                break
        p = fixed_run(system, T, delta, N, x0)
        s.wall += p.wall
        ok = (
            p.status == "finished"
            and p.steps >= 0
            and math.isfinite(p.max_u)
            and p.x_rel <= bound
            and (args.u_factor is None or p.max_u <= args.u_factor * tau.max_u)
        )
        s.tried.append((N, p, ok))
        log(
            f"    N = {N}: {p.status}, {p.steps} steps, ‖x‖/‖x0‖ = {p.x_rel:.3e} (bound {bound:.1e}), "
            f"max|u| = {p.max_u:.3e}, {p.wall:.1f} s -> {'stable' if ok else 'not stable'}"
        )
        if ok:
            s.found = N
            break
        last = (N, p.wall)
        N *= 2
    return s, bound


def fmt(v: float) -> str:
    return "—" if not math.isfinite(v) else f"{v:.2e}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--examples", default="wing-rock,benchmark")
    ap.add_argument("--deltas", default="1e-3,1e-6,1e-9")
    ap.add_argument("--max-steps", type=int, default=200_000, help="step budget of a fixed-step run (default 200000)")
    ap.add_argument("--budget", type=float, default=120.0, help="wall budget of a fixed-step search, s (default 120)")
    ap.add_argument("--n-start", type=int, default=100, help="first N of the doubling list h = T/N (default 100)")
    ap.add_argument("--factor", type=float, default=10.0, help="stable: ‖x‖ ≤ factor × the τ run's (default 10)")
    ap.add_argument("--floor", type=float, default=1e-3, help="... or ≤ floor × ‖x(0)‖, the larger (default 1e-3)")
    ap.add_argument("--u-factor", type=float, default=None, help="also max|u| ≤ F × the τ run's (default: off)")
    ap.add_argument("--fmu-dir", type=Path, default=DEFAULT_OUT)
    args = ap.parse_args(argv)
    deltas = [float(v) for v in args.deltas.split(",")]
    # the diverging fixed-step runs overflow inside the law (the FMUs run in this interpreter): expected, not news
    warnings.filterwarnings("ignore", category=RuntimeWarning)

    rows, details = [], []
    for name in args.examples.split(","):
        base = load_scenario(name)
        T = base.params.T
        x0 = float(np.linalg.norm(base.x0))
        settings = CosimSettings.from_scenario(base)
        exp = Experiment.from_scenario(base)
        system = experiment_system(exp, fmu_dir=args.fmu_dir)  # builds the FMUs if needed
        ctrl = {**controller_starts(exp), "fixed_step_guard": False}
        system.start_values.update({CONTROLLER: ctrl, PLANT: plant_starts(exp)})
        for delta in deltas:
            log(f"{name}, δ = {delta:g}: τ-uniform and hinted runs")
            tau = scheduled_run(name, None, T, delta, args.fmu_dir)
            hinted = scheduled_run(name, "hinted", T, delta, args.fmu_dir)
            log(f"  τ: {tau.steps} steps, hinted: {hinted.steps} steps; fixed-step search")
            search, bound = search_fixed(system, T, delta, x0, tau, args)
            rows.append((name, delta, settings, tau, hinted, search, bound))
            details.extend((name, delta, N, p, ok) for N, p, ok in search.tried)

    print("## Steps to T(1 − δ) (`benchmarks/steps_to_T.py`)\n")
    crit = f"‖x(T(1−δ))‖ ≤ max({args.factor:g} × τ-uniform's, {args.floor:g}·‖x(0)‖), finite u"
    if args.u_factor is not None:
        crit += f", max|u| ≤ {args.u_factor:g} × τ-uniform's"
    print(
        "Co-simulation (controller + plant FMU, fmpy master). τ-uniform: scenario [cosim] schedule; "
        "hinted: controller h_next capped by [cosim] h_max; both with simulation.delta = δ (the grid "
        f"lands on T(1 − δ)). Fixed: h = T/N, N = {args.n_start}·2^k, fixed-step guard off, stop time T(1 − δ); "
        f"stable = finished, {crit}. Budget per search: {args.max_steps} steps, {args.budget:g} s. "
        "max|u| over the applied steps.\n"
    )
    print(
        "| example | δ | τ-uniform steps | ‖x‖/‖x0‖ (τ) | hinted steps | ‖x‖/‖x0‖ (hinted) | "
        "fixed N | fixed steps | ‖x‖/‖x0‖ (fixed) | max\\|u\\| τ / hinted / fixed | search [s] |"
    )
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|---|---:|")
    for name, delta, st, tau, hinted, search, _bound in rows:
        label = f"{name} (Δτ {st.dtau:g}, h_max {st.h_max:g})"
        if search.found is not None:
            N, p, _ = search.tried[-1]
            fixed = (f"{N} (h = T/{N})", str(p.steps), fmt(p.x_rel), fmt(p.max_u))
        else:
            last_n, last_p, _ = search.tried[-1] if search.tried else (None, None, None)
            fixed = (
                f"not within budget (N tried up to {last_n}; {search.stop_reason})",
                "—",
                fmt(last_p.x_rel) + f" (N = {last_n})" if last_p else "—",
                fmt(last_p.max_u) if last_p else "—",
            )

        def steps(p: Point) -> str:
            return str(p.steps) if p.status == "finished" and p.steps >= 0 else f"{p.steps} ({p.status})"

        print(
            f"| {label} | {delta:g} | {steps(tau)} | {fmt(tau.x_rel)} | {steps(hinted)} | {fmt(hinted.x_rel)} | "
            f"{fixed[0]} | {fixed[1]} | {fixed[2]} | {fmt(tau.max_u)} / {fmt(hinted.max_u)} / {fixed[3]} | "
            f"{search.wall:.1f} |",
            flush=True,
        )
    print("\n### Fixed-step search, every N tried\n")
    print(
        "| example | δ | N | status | steps | ‖x(T(1−δ))‖/‖x0‖ | bound | max\\|u\\| applied | \\|u(T(1−δ))\\| | "
        "wall [s] | stable |"
    )
    print("|---|---|---:|---|---:|---:|---:|---:|---:|---:|---|")
    bounds = {(r[0], r[1]): r[6] for r in rows}
    for name, delta, N, p, ok in details:
        print(
            f"| {name} | {delta:g} | {N} | {p.status} | {p.steps} | {fmt(p.x_rel)} | {bounds[(name, delta)]:.1e} | "
            f"{fmt(p.max_u)} | {fmt(p.u_end)} | {p.wall:.1f} | {'yes' if ok else 'no'} |"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
