"""Cost of one FMI communication step of each FMU, against a trivial pythonfmu FMU.

Builds, into a temporary directory and with ``force=True``:

* ``Trivial`` — a pythonfmu FMU built the way ours are (``FmuBuilder.build_FMU`` with
  ``canGetAndSetFMUstate`` and ``canSerializeFMUstate``): one Real input ``x``, one Real
  output ``y = x``, ``do_step`` returns True. Its step cost is the floor that pythonfmu's
  C++ → Python call path sets.
* the shipped FMUs (``WingRockController``, ``WingRock``, ``BenchmarkController``,
  ``Benchmark``) with :func:`ptac_cosim.fmus.build.build_fmu`, for each ``--backend``:
  ``pythonfmu`` and ``native`` (the same laws and plants in C; rows tagged ``[native]``).

It then runs each scenario's closed loop (Gauss–Seidel, as a master does it) on the
τ-uniform grid t_k = T(1 − e^{−kΔτ}), k = 0..N (Δτ = 0.005, N = 2000 by default, so the run
ends at T(1 − e^{−10}), before T), timing with ``time.perf_counter`` each FMU's share of a
step: the controller's setReal(x1..xn), getReal(all outputs) and doStep; the plant's
setReal(u), getReal(x1..xn) and doStep. The trivial FMU runs the same calls (setReal x,
getReal y, doStep) on the same grid. A short untimed warm-up loop runs first (imports,
first-call caches).

Prints a Markdown table: build time, ``.fmu`` size, mean and median µs per step and the ratio
of each to the trivial FMU's; then the importer's floor — fmpy's cost of one call that does
no FMU work (``getReal`` of no variable on the trivial FMU: the ctypes round trip), times the
three calls of a step. What a native row costs above that floor is the FMU's own work.

With ``--profile N`` it then runs each pythonfmu controller's loop once more under ``cProfile``
(enabled around the controller's three calls only: pythonfmu calls the FMU's Python on the
importer's thread, so the profiler sees it) and prints, per controller, the N functions with the
most own time and how often each ran per step. The profiler slows small functions down most:
read its times as shares, the table's as the cost.

Usage: ``python benchmarks/fmu_step_cost.py [--steps 2000] [--dtau 0.005] [--backend pythonfmu,native]
[--profile N]``
"""

from __future__ import annotations

import argparse
import math
import platform
import statistics
import tempfile
import time
from pathlib import Path

import fmpy
import pythonfmu
from pythonfmu.builder import FmuBuilder

from ptac_cosim.config.scenario import load_scenario
from ptac_cosim.fmus.build import BACKENDS, build_fmu
from ptac_cosim.fmus.fmi import FmuInstance
from ptac_cosim.fmus.targets import scenario_targets

SCENARIOS = ("wing-rock", "benchmark")

TRIVIAL_SOURCE = '''
from pythonfmu import Fmi2Causality, Fmi2Slave, Real


class Trivial(Fmi2Slave):
    """One Real input x, one Real output y = x."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.x = 0.0
        self.register_variable(Real("x", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output, getter=lambda: self.x))

    def do_step(self, current_time, step_size):
        return True
'''


def build_trivial(out_dir: Path) -> tuple[Path, float]:
    """Build the trivial FMU; returns its path and the build time (s)."""
    src = out_dir / "src"
    src.mkdir()
    script = src / "trivial.py"
    script.write_text(TRIVIAL_SOURCE)
    start = time.perf_counter()
    path = FmuBuilder.build_FMU(
        script, dest=out_dir / "Trivial.fmu", canGetAndSetFMUstate=True, canSerializeFMUstate=True
    )
    return Path(path), time.perf_counter() - start


def tau_grid(T: float, dtau: float, steps: int) -> list[float]:
    """t_k = T(1 − e^{−kΔτ}) from the counter k = 0..steps."""
    return [-T * math.expm1(-k * dtau) for k in range(steps + 1)]


def run_loop(ctrl: FmuInstance, plant: FmuInstance, grid: list[float]) -> tuple[list[float], list[float]]:
    """Gauss–Seidel closed loop; returns the controller's and the plant's seconds per step."""
    xs = plant.names("output")
    x_vrs = [plant.vr(n) for n in xs]
    cx_vrs = [ctrl.vr(n) for n in xs]
    out_vrs = [ctrl.vr(n) for n in ctrl.names("output")]
    u_out, u_in = ctrl.vr("u"), plant.vr("u")
    u_index = out_vrs.index(u_out)
    cs, ps = ctrl.slave, plant.slave
    c_cost, p_cost = [], []
    x = ps.getReal(x_vrs)
    clock = time.perf_counter
    for t, t1 in zip(grid[:-1], grid[1:], strict=True):
        h = t1 - t
        a = clock()
        cs.setReal(cx_vrs, x)
        outs = cs.getReal(out_vrs)
        cs.doStep(t, h)
        b = clock()
        ps.setReal([u_in], [outs[u_index]])
        ps.doStep(t, h)
        x = ps.getReal(x_vrs)
        c = clock()
        c_cost.append(b - a)
        p_cost.append(c - b)
    return c_cost, p_cost


def profile_loop(ctrl: FmuInstance, plant: FmuInstance, grid: list[float], top: int) -> str:
    """The Gauss–Seidel loop of :func:`run_loop`, cProfile on around the controller's calls only.

    Returns the ``top`` functions by own time (pstats' table) with each one's calls per step.
    """
    import cProfile
    import io
    import pstats

    xs = plant.names("output")
    x_vrs, cx_vrs = [plant.vr(n) for n in xs], [ctrl.vr(n) for n in xs]
    out_vrs = [ctrl.vr(n) for n in ctrl.names("output")]
    u_index, u_in = out_vrs.index(ctrl.vr("u")), plant.vr("u")
    cs, ps = ctrl.slave, plant.slave
    prof = cProfile.Profile()
    x = ps.getReal(x_vrs)
    for t, t1 in zip(grid[:-1], grid[1:], strict=True):
        prof.enable()
        cs.setReal(cx_vrs, x)
        outs = cs.getReal(out_vrs)
        cs.doStep(t, t1 - t)
        prof.disable()
        ps.setReal([u_in], [outs[u_index]])
        ps.doStep(t, t1 - t)
        x = ps.getReal(x_vrs)
    stats = pstats.Stats(prof, stream=io.StringIO())
    rows = sorted(stats.stats.items(), key=lambda kv: kv[1][2], reverse=True)[:top]  # (cc, nc, tt, ct, callers)
    steps = len(grid) - 1
    total = sum(v[2] for v in stats.stats.values())
    lines = [f"profiled: {total / steps * 1e6:.1f} µs/step of own time in the controller's calls", ""]
    lines += ["| function | calls/step | own µs/step | share | with callees µs/step |", "|---|---:|---:|---:|---:|"]
    for (path, line, name), (_, nc, tt, ct, _) in rows:
        where = f"{Path(path).name}:{line}({name})" if line else name
        lines.append(
            f"| `{where}` | {nc / steps:.1f} | {tt / steps * 1e6:.2f} | {tt / total:.1%} | {ct / steps * 1e6:.1f} |"
        )
    return "\n".join(lines)


def run_trivial(inst: FmuInstance, grid: list[float]) -> list[float]:
    vx, vy = inst.vr("x"), inst.vr("y")
    s = inst.slave
    cost = []
    clock = time.perf_counter
    y = [0.0]
    for k, (t, t1) in enumerate(zip(grid[:-1], grid[1:], strict=True)):
        a = clock()
        s.setReal([vx], [0.5 * k + y[0]])
        y = s.getReal([vy])
        s.doStep(t, t1 - t)
        cost.append(clock() - a)
    return cost


def call_floor(inst: FmuInstance, steps: int) -> float:
    """Seconds of one fmpy call that does no FMU work: ``getReal`` of no variable (the median)."""
    s = inst.slave
    cost = []
    clock = time.perf_counter
    for _ in range(steps):
        a = clock()
        s.getReal([])
        cost.append(clock() - a)
    return statistics.median(cost)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=2000, help="communication steps per run (default 2000)")
    ap.add_argument("--dtau", type=float, default=0.005, help="Δτ of the grid (default 0.005)")
    ap.add_argument(
        "--backend", default="pythonfmu,native", help="FMU builds to time, comma-separated (default pythonfmu,native)"
    )
    ap.add_argument(
        "--profile",
        type=int,
        default=0,
        metavar="N",
        help="then profile each pythonfmu controller's loop and print its N costliest functions (default: off)",
    )
    args = ap.parse_args(argv)
    if args.profile < 0:
        ap.error(f"--profile {args.profile}: must be >= 0 (0: no profile)")
    backends = [b.strip() for b in args.backend.split(",") if b.strip()]
    bad = sorted(set(backends) - set(BACKENDS))
    if bad or not backends:
        ap.error(f"--backend {args.backend!r}: each must be one of {', '.join(BACKENDS)}")

    rows: dict[str, dict] = {}
    with tempfile.TemporaryDirectory(prefix="ptac_step_cost_") as tmp:
        tmp = Path(tmp)
        trivial, seconds = build_trivial(tmp)
        rows["Trivial"] = {"build": seconds, "size": trivial.stat().st_size, "path": trivial}
        pairs = {}
        for backend in backends:
            for name in SCENARIOS:
                scn = load_scenario(name)
                models = []
                for target in scenario_targets(scn):
                    start = time.perf_counter()
                    rec = build_fmu(target, tmp / backend, force=True, backend=backend)
                    label = rec.model if backend == "pythonfmu" else f"{rec.model} [native]"
                    rows[label] = {"build": time.perf_counter() - start, "size": rec.size, "path": rec.path}
                    models.append(label)
                pairs[(backend, name)] = (scn.params.T, *models)

        # warm-up: imports and first-call caches, untimed
        for _, ctrl_m, plant_m in pairs.values():
            with FmuInstance(rows[ctrl_m]["path"], "warm-c") as c, FmuInstance(rows[plant_m]["path"], "warm-p") as p:
                c.initialize()
                p.initialize()
                run_loop(c, p, tau_grid(1.0, 0.05, 5))

        with FmuInstance(rows["Trivial"]["path"], "trivial") as inst:
            inst.initialize()
            run_trivial(inst, tau_grid(1.0, args.dtau, 20))
            rows["Trivial"]["cost"] = run_trivial(inst, tau_grid(1.0, args.dtau, args.steps))
            floor = call_floor(inst, args.steps)
        for T, ctrl_m, plant_m in pairs.values():
            with FmuInstance(rows[ctrl_m]["path"], "c") as c, FmuInstance(rows[plant_m]["path"], "p") as p:
                c.initialize()
                p.initialize()
                rows[ctrl_m]["cost"], rows[plant_m]["cost"] = run_loop(c, p, tau_grid(T, args.dtau, args.steps))
        profiles = {}
        for (backend, _), (T, ctrl_m, plant_m) in pairs.items():
            if args.profile and backend == "pythonfmu":
                with FmuInstance(rows[ctrl_m]["path"], "c") as c, FmuInstance(rows[plant_m]["path"], "p") as p:
                    c.initialize()
                    p.initialize()
                    profiles[ctrl_m] = profile_loop(c, p, tau_grid(T, args.dtau, args.steps), args.profile)

    base = rows["Trivial"]
    base_mean, base_median = statistics.fmean(base["cost"]) * 1e6, statistics.median(base["cost"]) * 1e6
    print(
        f"FMU communication-step cost — {args.steps} steps on t_k = T(1 - exp(-k·{args.dtau:g})), "
        f"closed loop (Gauss–Seidel); Python {platform.python_version()}, fmpy {fmpy.__version__}, "
        f"pythonfmu {pythonfmu.__version__}, {platform.machine()}\n"
    )
    print("| FMU | build [s] | .fmu [KiB] | mean [µs/step] | median [µs/step] | mean / trivial | median / trivial |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for model in ["Trivial", *(m for _, *models in pairs.values() for m in models)]:
        r = rows[model]
        mean, median = statistics.fmean(r["cost"]) * 1e6, statistics.median(r["cost"]) * 1e6
        print(
            f"| {model} | {r['build']:.3f} | {r['size'] / 1024:.1f} | {mean:.1f} | {median:.1f} | "
            f"{mean / base_mean:.1f} | {median / base_median:.1f} |"
        )
    print(
        "\nA step: controller = setReal(x1..xn) + getReal(all outputs) + doStep; "
        "plant = setReal(u) + doStep + getReal(x1..xn); trivial = setReal(x) + getReal(y) + doStep."
    )
    print(
        f"\nImporter floor: one fmpy call that does no FMU work (getReal of no variable) costs {floor * 1e6:.2f} µs "
        f"(median), so the three calls of a step cost about {3 * floor * 1e6:.1f} µs before the FMU does anything; "
        "what a native row has above that is the FMU's own work."
    )
    for model, text in profiles.items():
        print(f"\n### {model}: where a step's time goes (cProfile, the controller's calls only)\n\n{text}")


if __name__ == "__main__":
    main()
