"""The master's cost per communication step against a minimal hand-written fmpy loop (issue 23).

On the native wing-rock FMUs (built into ``--fmu-dir`` if out of date; FMI 2.0), one process
times, run after run in turn (so that a busy machine slows all three alike):

* ``simulate`` — :func:`ptac_cosim.engines.simulation.simulate` of the scenario on a system that keeps
  its instances (``keep_instances("reset")``, as a campaign's worker runs it): the master,
  the schedule, the row watch that streams the rows, the Trajectory;
* ``master`` — :meth:`ptac_cosim.cosim.master.CoSimulation.run` alone on the same system (the
  scenario's schedule, its record list and start values; no row callback);
* ``minimal`` — :class:`minimal_loop.MinimalLoop`: fmpy's ``FMU2Slave`` on the same FMUs over
  the same grid (the master's recorded time points), the same calls per step — set x, get the
  controller's outputs, set u, doStep, doStep, get x — and a reset and initialization per run.

Each figure is the median over ``--repeat`` runs of the whole run's wall time, divided by its
communication steps; the ratios are to the minimal loop's. A check line gives the largest
difference between the master's and the minimal loop's recorded x and u (the same calls on
the same FMUs: 0).

Every timed run starts with the floating-point exception flags cleared (``--fp-flags``, see
:func:`fp_flag_setter`). ``--only WAY`` times one way alone (for a profiler: ``perf record -e
cpu-clock python benchmarks/master_overhead.py --only master --repeat 3000``); ``--profile``
prints cProfile's top functions of ``--repeat`` master runs.

Usage: ``python benchmarks/master_overhead.py [--repeat 300] [--scenario wing-rock] [--fmu-dir build/fmus]
[--only simulate|master|minimal] [--profile] [--fp-flags clear|keep|set]``
"""

from __future__ import annotations

import argparse
import platform
import statistics
import sys
import time
from pathlib import Path

import fmpy
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from minimal_loop import MinimalLoop  # noqa: E402

from ptac_cosim.config.experiment import experiment  # noqa: E402
from ptac_cosim.cosim.schedules import experiment_schedule  # noqa: E402
from ptac_cosim.cosim.system import CONTROLLER, PLANT, experiment_system, record_names, start_values  # noqa: E402
from ptac_cosim.engines.simulation import simulate  # noqa: E402
from ptac_cosim.fmus.build import DEFAULT_OUT  # noqa: E402

WAYS = ("simulate", "master", "minimal")


class Ways:
    """The three ways of running one experiment, each a callable returning (steps, result)."""

    def __init__(self, exp, fmu_dir: Path) -> None:
        self.exp = exp
        self.system = experiment_system(exp, fmu_dir=fmu_dir).keep_instances("reset")
        self.start = start_values(exp, self.system)
        self.record = record_names(self.system, exp.record)
        self.loop = MinimalLoop(self.system.fmus[CONTROLLER], self.system.fmus[PLANT])
        first = self.master()
        if not first.ok:
            raise SystemExit(f"the master's run {first.status}: {first.failure}")
        self.grid = first.data["time"].tolist()
        self.steps = first.steps

    def simulate(self):
        return simulate(self.exp, system=self.system)

    def master(self):
        return self.system.run(
            experiment_schedule(self.exp), stop_time=self.exp.stop_time, record=self.record, start_values=self.start
        )

    def minimal(self):
        return self.loop.run(self.start, self.grid)

    def close(self) -> None:
        self.system.close()
        self.loop.close()


def check(ways: Ways) -> float:
    """The largest |difference| between the master's and the minimal loop's x and u."""
    traj = ways.master()
    rows = np.array(ways.minimal())
    names = ways.loop.names
    worst = 0.0
    for name in [*ways.loop.x_names, "u"]:
        col = "controller." + name if "controller." + name in traj.data.dtype.names else name
        a, b = traj.data[col], rows[:, names.index(name)]
        if a.shape != b.shape:
            return float("inf")
        worst = max(worst, float(np.max(np.abs(a - b))))
    return worst


#: FE_INVALID | FE_DIVBYZERO | FE_OVERFLOW, by machine (glibc's fenv.h).
_LAW_FLAGS = {"x86_64": 0x01 | 0x04 | 0x08, "AMD64": 0x01 | 0x04 | 0x08, "aarch64": 0x01 | 0x02 | 0x04}


def fp_flag_setter(how: str = "clear"):
    """A function run before each timed run that clears (``clear``) or raises (``set``: FE_INVALID)
    the sticky floating-point exception flags the native controller watches; None where their
    values on this machine are not known (then they are left alone).

    A flag left set in the process (building the native controller FMU leaves FE_INVALID set,
    and so does any Python comparison with a NaN) makes the native controller save and restore
    the flags around every law evaluation (``native/c/ptac_ctrl.c``): a few µs more per step,
    whoever calls it. With ``clear`` each timed run starts with them cleared, so that no way
    pays for what another left behind; ``set`` shows what that costs.
    """
    import ctypes
    import ctypes.util

    mask = _LAW_FLAGS.get(platform.machine())
    name = ctypes.util.find_library("m")
    if mask is None or name is None:
        return None
    libm = ctypes.CDLL(name)
    if how == "set":
        invalid = 0x01  # FE_INVALID on x86_64 and aarch64
        return lambda: libm.feraiseexcept(invalid)
    return lambda: libm.feclearexcept(mask)


def time_ways(ways: Ways, only: list[str], repeat: int, clear) -> dict[str, list[float]]:
    """Seconds per run of each way, the ways taking turns run after run (``clear()`` before each)."""
    calls = {w: getattr(ways, w) for w in only}
    for fn in calls.values():  # warm-up
        for _ in range(5):
            fn()
    seconds: dict[str, list[float]] = {w: [] for w in only}
    clock = time.perf_counter
    for _ in range(repeat):
        for w, fn in calls.items():
            clear()
            a = clock()
            fn()
            seconds[w].append(clock() - a)
    return seconds


def profile(ways: Ways, repeat: int) -> None:
    import cProfile
    import pstats

    pr = cProfile.Profile()
    pr.enable()
    for _ in range(repeat):
        ways.master()
    pr.disable()
    pstats.Stats(pr).sort_stats("tottime").print_stats(20)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=300, help="runs per way (default 300)")
    ap.add_argument("--scenario", default="wing-rock", help="a shipped scenario (default wing-rock)")
    ap.add_argument("--fmu-dir", type=Path, default=DEFAULT_OUT)
    ap.add_argument("--only", choices=WAYS, action="append", help="time only this way (repeatable)")
    ap.add_argument("--profile", action="store_true", help="print cProfile's top functions of the master's runs")
    ap.add_argument(
        "--fp-flags",
        choices=("clear", "keep", "set"),
        default="clear",
        help="the sticky FE flags before each run: cleared (default), kept as they are, or FE_INVALID set",
    )
    args = ap.parse_args(argv)
    if args.repeat < 1:
        ap.error(f"--repeat {args.repeat}: must be >= 1")
    exp = experiment(args.scenario, target="native")
    ways = Ways(exp, args.fmu_dir)
    try:
        clear = None if args.fp_flags == "keep" else fp_flag_setter(args.fp_flags)
        why = "--fp-flags keep" if args.fp_flags == "keep" else "their values on this machine are not known"
        done = {"clear": "cleared before each run", "set": "FE_INVALID set before each run"}
        flags = done[args.fp_flags] if clear is not None else f"left as they are ({why})"
        clear = clear or (lambda: None)
        if args.profile:
            clear()
            profile(ways, args.repeat)
            return 0
        only = args.only or list(WAYS)
        diff = check(ways) if "minimal" in only else None
        seconds = time_ways(ways, only, args.repeat, clear)
    finally:
        ways.close()
    per_step = {w: statistics.median(s) / ways.steps * 1e6 for w, s in seconds.items()}
    print(
        f"Master overhead — {args.scenario}, native FMUs (FMI 2.0), {ways.steps} steps "
        f"({experiment_schedule(exp).describe()}), "
        f"median of {args.repeat} runs each, taking turns; Python {platform.python_version()}, "
        f"fmpy {fmpy.__version__}, {platform.machine()}\n"
    )
    print("| way | µs per step | ms per run | / minimal loop |")
    print("|---|---:|---:|---:|")
    for w in only:
        ratio = f"{per_step[w] / per_step['minimal']:.2f}" if "minimal" in per_step else "—"
        print(f"| {w} | {per_step[w]:.1f} | {statistics.median(seconds[w]) * 1e3:.3f} | {ratio} |")
    print(f"\nfloating-point exception flags (FE_INVALID, FE_DIVBYZERO, FE_OVERFLOW): {flags}")
    if diff is not None:
        print(f"\nmax |master − minimal loop| over x and u at every point: {diff:.3g}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
