"""Wall time to T(1 − 1e-9): co-simulation vs the python-control reference vs a plain solve_ivp loop.

For each example (``wing-rock``, ``benchmark``), with ``simulation.stop_time = T`` (so the
non-stop phase after T has zero length; the end point is T(1 − δ), δ = the scenario's 1e-9),
it times three ways of computing the closed loop:

* **co-simulation** — ``cosim.run(scenario, target=...)``: the controller FMU and the plant FMU
  driven by the fmpy master on the scenario's default ``[cosim]`` schedule, once per
  ``--targets`` entry (the pythonfmu FMUs and the native C ones). Timed: the whole call —
  the FMUs' up-to-date check, reading their model descriptions, instantiation, the run and
  freeing them — but not the one-time FMU build: the FMUs are built first, and one untimed
  run loads the shared libraries. The master's own share (instantiation + stepping,
  ``CoSimResult.wall_time``) is given beside it.
* **reference** — :func:`ptac_cosim.engines.reference.simulate_reference` with its defaults
  (python-control ``input_output_response`` on solve_ivp, prescribed-time phase in τ, the
  compiled right-hand side where there is one), its cache off (each repeat computes it).
* **solve_ivp** — the closed loop written plainly in this script: state [x, θ̂, δ̂, ρ̂],
  right-hand side ``[plant.dynamics(t, x, u, branch), est_dot]`` with u, est_dot from
  ``law.evaluate(t, x, est)``, integrated in t with DOP853 (rtol 1e-10, atol 1e-14), split at
  ``plant.switching_times`` with the sign frozen by ``plant.branch`` on each piece, up to
  T(1 − 1e-9), output at the tight reference's time points (those ≤ T(1 − 1e-9)).

The reference and solve_ivp timings include ``scn.build_law()`` (a cached module load).
Each timing is repeated ``--repeat`` times (default 3; the three ways interleaved) and the
median is reported. Accuracy is measured against a tight reference (``simulate_reference``
with rtol 1e-12, atol 1e-16 — ``atol`` is its t-phase tolerance — and ``atol_tau``, the
τ-phase one, 1e-30 as by default, on the Python right-hand side, cache off), computed once in a child process
that is given up after ``--tight-timeout`` seconds: ‖x(T(1 − 1e-9))‖/‖x(0)‖ of each way with
its relative difference from the tight reference's, and the relative error of max|u| over
[0, T(1 − 1e-9)] (each way's max over its own output points; the co-simulation's u is held
between its communication points, so its max over them is the max of its applied u).

Prints a Markdown table and, per example, the ratio co-simulation / reference (issue 5's
target: ≤ 1). Progress goes to stderr.

Usage::

    python benchmarks/wall_time.py [--examples wing-rock,benchmark] [--repeat 3] [--fmu-dir build/fmus]
                                   [--targets pythonfmu,native]
                                   [--tight-rtol 1e-12] [--tight-atol 1e-16] [--tight-atol-tau X]
                                   [--tight-timeout 600]
"""

from __future__ import annotations

import argparse
import math
import multiprocessing as mp
import statistics
import sys
import time
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

from ptac_cosim.config.experiment import Experiment
from ptac_cosim.config.scenario import Scenario, load_scenario
from ptac_cosim.cosim.system import experiment_system
from ptac_cosim.engines import run as cosim
from ptac_cosim.engines.reference import simulate_reference
from ptac_cosim.fmus.build import BACKENDS, DEFAULT_OUT


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


#: The tight reference's absolute tolerance in the τ phase. Until issue 23 the default 1e-30 stalled
#: the benchmark at rtol 1e-12 (at τ ≈ 17.3 DOP853's step collapsed on μ = 1/(T − t) computed from t,
#: a staircase of relative steps eps·T/(T − t)), so the benchmark took 1e-26; μ now comes from
#: T e^{−τ} and 1e-30 finishes (26,640 evaluations).
TIGHT_ATOL_TAU = {"wing-rock": 1e-30, "benchmark": 1e-30}


def _tight_child(conn, name: str, overrides: list, kwargs: dict) -> None:
    scn = load_scenario(name, overrides=overrides)
    start = time.perf_counter()
    ref = simulate_reference(scn, rhs="python", cache=False, **kwargs)
    conn.send((ref.data, time.perf_counter() - start, ref.stats["nfev"]))
    conn.close()


def tight_reference(name: str, overrides: list, kwargs: dict, timeout: float):
    """simulate_reference(**kwargs) in a child process (a stalled solver cannot hang the benchmark);
    returns (data, wall time, nfev), or None when it did not finish within ``timeout`` seconds."""
    ctx = mp.get_context("spawn")
    parent, child = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_tight_child, args=(child, name, overrides, kwargs), daemon=True)
    proc.start()
    child.close()
    try:
        if parent.poll(timeout):
            return parent.recv()
        return None
    except EOFError:  # the child died
        return None
    finally:
        if proc.is_alive():
            proc.terminate()
        proc.join()


def closed_loop_ivp(
    scn: Scenario, t_end: float, t_out: np.ndarray, *, rtol: float = 1e-10, atol: float = 1e-14
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """The closed loop with solve_ivp (DOP853) from 0 to t_end; returns t, x (n, m), u (m), nfev."""
    law = scn.build_law()
    plant, n = scn.plant, scn.plant.n
    X = np.concatenate([np.asarray(scn.x0, dtype=float), scn.params.initial_estimates])
    bounds = [0.0, *plant.switching_times(0.0, t_end), t_end]
    ts, Xs, nfev = [np.array([0.0])], [X[:, None]], 0
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        branch = plant.branch(a, b)

        def rhs(t, X, branch=branch):
            x, est = X[:n], X[n:]
            out = law.evaluate(t, x, est)
            return np.concatenate([plant.dynamics(t, x, float(out.u), branch), out.est_dot])

        t_eval = np.concatenate([[a], t_out[(t_out > a) & (t_out < b)], [b]])
        sol = solve_ivp(rhs, (a, b), X, method="DOP853", t_eval=t_eval, rtol=rtol, atol=atol)
        if not sol.success:
            raise RuntimeError(f"solve_ivp failed on [{a}, {b}]: {sol.message}")
        nfev += sol.nfev
        X = sol.y[:, -1].copy()
        ts.append(sol.t[1:])
        Xs.append(sol.y[:, 1:])
    t, X = np.concatenate(ts), np.concatenate(Xs, axis=1)
    u = law.evaluate(t, X[:n], X[n:]).u
    return t, X[:n], np.asarray(u), nfev


def measure(name: str, args: argparse.Namespace) -> dict:
    T = load_scenario(name).params.T
    scn = load_scenario(name, overrides=[("simulation.stop_time", T)])
    t_end = T * (1 - scn.delta)
    x0 = float(np.linalg.norm(scn.x0))

    targets = args.targets
    for target in targets:
        log(f"{name}: building the {target} FMUs (untimed), one untimed co-simulation")
        experiment_system(Experiment.from_scenario(scn, target=target), fmu_dir=args.fmu_dir)
        cosim.run(scn, fmu_dir=args.fmu_dir, target=target)

    atol_tau = args.tight_atol_tau if args.tight_atol_tau is not None else TIGHT_ATOL_TAU.get(name, 1e-30)
    log(f"{name}: tight reference (rtol {args.tight_rtol:g}, atol {args.tight_atol:g}, atol_tau {atol_tau:g})")
    tight = tight_reference(
        name,
        [("simulation.stop_time", T)],
        dict(rtol=args.tight_rtol, atol=args.tight_atol, atol_tau=atol_tau),
        args.tight_timeout,
    )
    t_out = None
    if tight is not None:
        td, tight_wall, tight_nfev = tight
        on = td["time"] <= t_end
        k_end = int(np.flatnonzero(td["time"] == t_end)[0])
        tight_x = float(np.linalg.norm([td[s][k_end] for s in scn.plant.state_names])) / x0
        tight_u = float(np.max(np.abs(td["u"][on])))
        t_out = td["time"][on]
    else:
        log(f"{name}: the tight reference did not finish within {args.tight_timeout:g} s: no accuracy columns")

    def acc(x_rel: float, max_u: float) -> tuple[float, float, float, float]:
        if tight is None:
            return x_rel, math.nan, math.nan, math.nan
        return x_rel, x_rel / tight_x, abs(x_rel - tight_x) / tight_x, abs(max_u - tight_u) / tight_u

    ways = [f"cosim:{t}" for t in targets]
    walls: dict[str, list[float]] = {**{w: [] for w in ways}, "reference": [], "solve_ivp": []}
    extra: dict[str, object] = {f"master:{t}": [] for t in targets}
    for r in range(args.repeat):
        for target in targets:
            key = f"cosim:{target}"
            log(f"{name}: repeat {r + 1}/{args.repeat}: co-simulation, {target} FMUs")
            start = time.perf_counter()
            res = cosim.run(scn, fmu_dir=args.fmu_dir, target=target)
            walls[key].append(time.perf_counter() - start)
            extra[f"master:{target}"].append(res.wall_time)
            if not res.ok:
                raise RuntimeError(f"{name}: co-simulation ({target}) {res.status}: {res.failure}")
            d = res.data
            k = res.steps_to(t_end)
            xs = np.array([d[s][k] for s in res.state_names()])
            extra[f"{key}_acc"] = acc(float(np.linalg.norm(xs)) / x0, float(np.max(np.abs(d["u"][: k + 1]))))
            extra[f"{key}_work"] = f"{k} steps"

        log(f"{name}: repeat {r + 1}/{args.repeat}: reference")
        start = time.perf_counter()
        ref = simulate_reference(scn, cache=False)
        walls["reference"].append(time.perf_counter() - start)
        rd = ref.data
        extra["reference_acc"] = acc(ref.norm_at(t_end) / x0, float(np.max(np.abs(rd["u"][rd["time"] <= t_end]))))
        extra["reference_work"] = f"{ref.stats['nfev']} RHS evals"
        if t_out is None:
            t_out = rd["time"][rd["time"] <= t_end]

        log(f"{name}: repeat {r + 1}/{args.repeat}: solve_ivp")
        start = time.perf_counter()
        t, x, u, nfev = closed_loop_ivp(scn, t_end, t_out)
        walls["solve_ivp"].append(time.perf_counter() - start)
        extra["solve_ivp_acc"] = acc(float(np.linalg.norm(x[:, -1])) / x0, float(np.max(np.abs(u))))
        extra["solve_ivp_work"] = f"{nfev} RHS evals"
        if t[-1] != t_end:
            log(f"  note: solve_ivp ended at {t[-1]!r}, not {t_end!r}")
    return {
        **extra,
        "name": name,
        "T": T,
        "t_end": t_end,
        "ways": ways,
        "walls": {k: statistics.median(v) for k, v in walls.items()},
        "master": {t: statistics.median(extra[f"master:{t}"]) for t in targets},
        "tight": (tight_wall, tight_x, tight_u, tight_nfev, atol_tau) if tight is not None else None,
    }


def fmt(v: float) -> str:
    return f"{v:.2e}" if math.isfinite(v) else "—"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--examples", default="wing-rock,benchmark")
    ap.add_argument("--repeat", type=int, default=3, help="timings per way, the median is reported (default 3)")
    ap.add_argument("--fmu-dir", type=Path, default=DEFAULT_OUT)
    ap.add_argument("--tight-rtol", type=float, default=1e-12, help="tight reference rtol (default 1e-12)")
    ap.add_argument("--tight-atol", type=float, default=1e-16, help="tight reference atol, t phase (default 1e-16)")
    ap.add_argument(
        "--tight-atol-tau", type=float, default=None, help="tight reference atol, τ phase (default: per example)"
    )
    ap.add_argument(
        "--tight-timeout", type=float, default=600.0, help="give up on the tight reference after s (default 600)"
    )
    ap.add_argument(
        "--targets",
        default=",".join(BACKENDS),
        help=f"FMU builds to co-simulate, comma-separated (default {','.join(BACKENDS)})",
    )
    args = ap.parse_args(argv)
    if args.repeat < 1:
        ap.error("--repeat must be >= 1")
    args.targets = [t.strip() for t in args.targets.split(",") if t.strip()]
    if not args.targets or set(args.targets) - set(BACKENDS):
        ap.error(f"--targets: each must be one of {', '.join(BACKENDS)}")
    results = [measure(name, args) for name in args.examples.split(",")]

    print("## Wall time to T(1 − 1e-9) (`benchmarks/wall_time.py`)\n")
    print(
        f"Stop time T; median of {args.repeat} run(s). Accuracy vs a tight reference (simulate_reference, "
        f"rtol {args.tight_rtol:g}, atol {args.tight_atol:g}, τ-phase atol as in its row). "
        "Co-simulation: cosim.run with the scenario's [cosim] schedule, FMUs built "
        "beforehand (the master's share — instantiation + stepping — in parentheses). Reference: "
        "simulate_reference defaults (rtol 1e-10, atol 1e-14, τ phase atol 1e-30; cache off). solve_ivp: DOP853 in t, "
        "rtol 1e-10, atol 1e-14.\n"
    )
    print(
        "| example | way | wall [s] | work | ‖x(T(1−1e-9))‖/‖x0‖ | ‖x‖ / tight's | rel. diff. of ‖x‖ vs tight | "
        "rel. error of max\\|u\\| |"
    )
    print("|---|---|---:|---|---:|---:|---:|---:|")
    for r in results:
        name = r["name"]
        if r["tight"] is not None:
            tw, tx, tu, tn, ta = r["tight"]
            print(
                f"| {name} | tight reference (1 run, τ-phase atol {ta:g}) | {tw:.2f} | {tn} RHS evals | {tx:.3e} | "
                f"1 | 0 | 0 (max\\|u\\| {tu:.6g}) |"
            )
        else:
            print(f"| {name} | tight reference | did not finish in {args.tight_timeout:g} s | | | | | |")
        labels = {w: f"co-simulation, {w.split(':')[1]} FMUs" for w in r["ways"]}
        labels.update({"reference": "python-control reference", "solve_ivp": "scipy solve_ivp"})
        for key, label in labels.items():
            x_rel, x_ratio, x_err, u_err = r[f"{key}_acc"]
            master = f" ({r['master'][key.split(':')[1]]:.2f})" if key.startswith("cosim:") else ""
            wall = f"{r['walls'][key]:.2f}{master}"
            print(
                f"| {name} | {label} | {wall} | {r[f'{key}_work']} | {x_rel:.3e} | {fmt(x_ratio)} | {fmt(x_err)} | "
                f"{fmt(u_err)} |"
            )
    print()
    for r in results:
        ref, ivp = r["walls"]["reference"], r["walls"]["solve_ivp"]
        for way in r["ways"]:
            ratio = r["walls"][way] / ref
            verdict = "met" if ratio <= 1 else f"missed by {ratio:.2f}x"
            print(
                f"- {r['name']}, {way.split(':')[1]} FMUs: co-simulation / reference = {r['walls'][way]:.2f} s / "
                f"{ref:.2f} s = **{ratio:.3f}** (target ≤ 1: {verdict}); co-simulation / solve_ivp = "
                f"{r['walls'][way] / ivp:.3f}"
            )
        print(f"- {r['name']}: solve_ivp / reference = {ivp / ref:.3f}")
    return 0 if all(math.isfinite(r["walls"][w]) for r in results for w in r["ways"]) else 1


if __name__ == "__main__":
    raise SystemExit(main())
