"""A campaign's runs against their floor: the worker's work per run beside a minimal fmpy loop (issue 23).

Resolves the runs of a campaign spec (default ``robust-wing-rock``, ``--target native``) the way
the campaign does (its tasks, FMUs built and extracted once), then, in this one process, run by
run:

* ``execute`` — :func:`ptac_cosim.campaign.runs.execute`, what a worker process does for a run
  (the co-simulation on the worker's kept system, the row's metrics);
* ``simulate`` — :func:`ptac_cosim.engines.simulation.simulate` of the run's experiment on that system
  (the co-simulation alone; it also gives the run's grid);
* ``minimal`` — :class:`minimal_loop.MinimalLoop` on the same FMUs, the run's start values and
  its grid (the floor: a hand-written fmpy loop, see ``benchmarks/master_overhead.py``).

Every timed call starts with the floating-point exception flags cleared (as
``master_overhead.py`` does; a campaign worker's flags stay clear). Prints the mean per run of
each and, for the whole campaign, each one's total divided among ``--workers`` — the floor a
campaign of that many workers cannot beat — to set beside the wall time of ``ptac-cosim
campaign SPEC --target native --workers N`` (run it separately). A check line counts the runs
whose recorded x and u differ between the master and the minimal loop (the same calls: 0).

Usage: ``python benchmarks/campaign_floor.py [--spec robust-wing-rock] [--runs 1000] [--workers 2]
[--fmu-dir build/fmus]``
"""

from __future__ import annotations

import argparse
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from master_overhead import fp_flag_setter  # noqa: E402
from minimal_loop import MinimalLoop  # noqa: E402

from ptac_cosim.campaign import load_campaign  # noqa: E402
from ptac_cosim.campaign.driver import _plan  # noqa: E402 - the campaign's own task maker
from ptac_cosim.campaign.runs import _system, execute  # noqa: E402 - the worker's system cache
from ptac_cosim.cosim.system import start_values  # noqa: E402
from ptac_cosim.engines.simulation import simulate  # noqa: E402
from ptac_cosim.fmus.build import DEFAULT_OUT  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spec", default="robust-wing-rock", help="a campaign spec, name or path")
    ap.add_argument("--runs", type=int, default=None, help="the first RUNS runs (default: all of the spec's)")
    ap.add_argument("--workers", type=int, default=2, help="workers to divide the totals among (default 2)")
    ap.add_argument("--fmu-dir", type=Path, default=DEFAULT_OUT)
    args = ap.parse_args(argv)
    spec = load_campaign(args.spec).with_target("native")
    n = spec.n_runs if args.runs is None else args.runs
    if not 1 <= n <= spec.n_runs:
        ap.error(f"--runs {args.runs}: must be between 1 and the spec's {spec.n_runs} runs")
    if args.workers < 1:
        ap.error(f"--workers {args.workers}: must be >= 1")
    clear = fp_flag_setter() or (lambda: None)
    clock = time.perf_counter
    seconds: dict[str, list[float]] = {"execute": [], "simulate": [], "minimal": []}
    steps, differ, loops = [], 0, {}
    with tempfile.TemporaryDirectory(prefix="ptac_campaign_floor_") as tmp:
        _, make = _plan(spec, Path(tmp), args.fmu_dir, False)
        for i in range(n):
            task = make(i)
            if task.experiment is None:
                continue
            clear()
            a = clock()
            execute(task)
            seconds["execute"].append(clock() - a)
            system = _system(task)
            clear()
            a = clock()
            traj = simulate(task.experiment, system=system)
            seconds["simulate"].append(clock() - a)
            loop = loops.get(task.fmu_key)
            if loop is None:
                loop = loops[task.fmu_key] = MinimalLoop(*task.fmus)
            start = start_values(task.experiment, system)
            grid = traj.data["time"].tolist()
            clear()
            a = clock()
            rows = loop.run(start, grid)
            seconds["minimal"].append(clock() - a)
            steps.append(traj.steps)
            got = np.array(rows)
            names = loop.names
            if len(got) != len(traj.data) or any(
                not np.array_equal(traj.data[c], got[:, names.index(c)]) for c in [*loop.x_names, "u"]
            ):
                differ += 1
        for loop in loops.values():
            loop.close()
    runs = len(steps)
    print(
        f"Campaign floor — {spec.name} (native FMUs), {runs} runs (steps: median {statistics.median(steps):g}, "
        f"mean {statistics.fmean(steps):.1f}), one process; Python {platform.python_version()}, {platform.machine()}\n"
    )
    print(f"| way | mean per run [ms] | µs per step | total [s] | total / {args.workers} workers [s] | / minimal |")
    print("|---|---:|---:|---:|---:|---:|")
    base = sum(seconds["minimal"])
    for way, s in seconds.items():
        total = sum(s)
        print(
            f"| {way} | {total / runs * 1e3:.2f} | {total / sum(steps) * 1e6:.1f} | {total:.2f} | "
            f"{total / args.workers:.2f} | {total / base:.2f} |"
        )
    print(f"\nruns whose x or u differ between the master and the minimal loop: {differ} of {runs}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
