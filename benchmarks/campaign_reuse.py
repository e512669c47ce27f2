"""Reusing FMU instances across the runs of a campaign: fmpy ``reset`` vs free + re-instantiate.

A campaign runs many scenarios on the same two FMUs (the wing-rock controller and plant). A
worker can

* ``fresh`` — what ``simulate`` does for a single run: extract each ``.fmu``, instantiate,
  run, free, remove the copy;
* ``reinstantiate`` — extract once, then instantiate and free the instances at every run
  (:meth:`ptac_cosim.cosim.master.CoSimulation.keep_instances` with ``"reinstantiate"``);
* ``reset`` — instantiate once, and between runs ``fmi2Terminate`` + ``fmi2Reset`` then
  setupExperiment, the start values (a pythonfmu FMU re-creates its Python object at reset,
  with its built-in defaults, so they are set again) and initialisation
  (``keep_instances("reset")``).

For each way it times ``--runs`` one-step runs (the lifecycle cost: what reuse can save),
each with other start values (x0 in [-0.3, 0.3]², θ₁ scaled ±20 %, as a campaign varies them: variants of one
:class:`~ptac_cosim.config.experiment.Experiment`, the scenario read once), and ``--full``
complete wing-rock runs to T(1 − 1e-9) and on to the stop time (for scale), and checks that
the three give bit-identical trajectories. Prints a Markdown table; the campaign
(``ptac_cosim.campaign``) uses the fastest way measured here.

Usage: ``python benchmarks/campaign_reuse.py [--runs 100] [--full 5] [--fmu-dir build/fmus]``
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time
from pathlib import Path

import numpy as np

from ptac_cosim.config.experiment import experiment
from ptac_cosim.cosim.schedules import Fixed
from ptac_cosim.cosim.system import experiment_system, start_values
from ptac_cosim.engines.simulation import simulate
from ptac_cosim.fmus.build import DEFAULT_OUT

WAYS = ("fresh", "reinstantiate", "reset")


def _experiments(count: int) -> list:
    """``count`` wing-rock experiments with other x0 and θ₁: variants of one, the file read once."""
    rng = np.random.default_rng(1)
    base = experiment("wing-rock")
    out = []
    for _ in range(count):
        x0 = [float(v) for v in rng.uniform(-0.3, 0.3, 2)]
        theta1 = float(-26.6667 * rng.uniform(0.8, 1.2))
        out.append(base.variant(values=[("plant.x0", x0), ("plant.params.theta1", theta1)]))
    return out


def _system(way: str, fmu_dir: Path):
    system = experiment_system(experiment("wing-rock"), fmu_dir=fmu_dir)
    if way != "fresh":
        system.keep_instances(way)
    return system


def lifecycle(way: str, experiments: list, fmu_dir: Path) -> list[float]:
    """Seconds per one-step run (instantiate or reset, set up, one step, free or keep)."""
    system = _system(way, fmu_dir)
    times = []
    try:
        for exp in experiments:
            t0 = time.perf_counter()
            start = start_values(exp, system)
            res = system.run(Fixed(1e-3), stop_time=1e-3, record=["x1", "u"], start_values=start)
            times.append(time.perf_counter() - t0)
            assert res.ok, res.summary()
    finally:
        system.close()
    return times


def full_runs(way: str, experiments: list, fmu_dir: Path) -> tuple[list[float], list[np.ndarray]]:
    """Seconds per complete wing-rock run and the trajectories."""
    system = _system(way, fmu_dir)
    times, data = [], []
    try:
        for exp in experiments:
            t0 = time.perf_counter()
            res = simulate(exp, system=system)
            times.append(time.perf_counter() - t0)
            assert res.ok, res.summary()
            data.append(res.data)
    finally:
        system.close()
    return times, data


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=100, help="one-step runs per way (default 100)")
    ap.add_argument("--full", type=int, default=5, help="complete wing-rock runs per way (default 5)")
    ap.add_argument("--fmu-dir", type=Path, default=DEFAULT_OUT)
    args = ap.parse_args(argv)
    experiments = _experiments(max(args.runs, args.full))
    lifecycle("reset", experiments[:3], args.fmu_dir)  # warm-up: build the FMUs, first imports
    life = {way: lifecycle(way, experiments[: args.runs], args.fmu_dir) for way in WAYS}
    full = {way: full_runs(way, experiments[: args.full], args.fmu_dir) for way in WAYS}
    ref = full["fresh"][1]
    identical = {
        way: all(np.array_equal(a, b) for a, b in zip(ref, full[way][1], strict=True)) for way in WAYS if way != "fresh"
    }
    print(f"machine: {platform.machine()}, {platform.processor() or '?'}, Python {platform.python_version()}")
    print(f"{args.runs} one-step runs and {args.full} complete wing-rock runs per way\n")
    print("| way | lifecycle per run, median [ms] | mean [ms] | complete run, median [s] | same trajectories |")
    print("|---|---:|---:|---:|---|")
    for way in WAYS:
        t = life[way]
        same = "reference" if way == "fresh" else ("bit-identical" if identical[way] else "DIFFERENT")
        print(
            f"| {way} | {1e3 * statistics.median(t):.2f} | {1e3 * statistics.mean(t):.2f} | "
            f"{statistics.median(full[way][0]):.3f} | {same} |"
        )
    best = min(WAYS, key=lambda w: statistics.median(life[w]))
    print(f"\nfastest lifecycle: {best}")
    return 0 if all(identical.values()) else 1


if __name__ == "__main__":
    raise SystemExit(main())
