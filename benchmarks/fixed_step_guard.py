"""The controller FMU in a fixed-step importer: residual at T and max|u|, guard on and off.

A tool that only offers a constant communication step h runs the controller FMU with that h
up to T. The controller's fixed-step guard ends the prescribed-time phase early (u = 0,
estimators frozen) once the next step would cover more than 1 − e^{−guard_dtau} of the
remaining time. This script co-simulates both paper examples with h = T/100, T/1000, T/10000,
with the guard on (default guard_dtau) and off, for each discretisation of the law (the
step-aware default, ``implicit``, and ``emulation``), and prints a Markdown table: where the
guard ended the phase, ‖x‖ at T (the last point before T and at T), max|u| before T, and the
run's status.

    python benchmarks/fixed_step_guard.py [--divisions 100,1000,10000] [--discretisations implicit,emulation]
                                          [--fmu-dir DIR]

Each configuration runs in a fresh interpreter (``--cell``): pythonfmu FMUs instantiated and
freed many times in one process have corrupted its heap here (the process died silently
after some tens of instances).
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from ptac_cosim.config.experiment import Experiment
from ptac_cosim.config.scenario import load_scenario
from ptac_cosim.cosim.schedules import make_schedule
from ptac_cosim.cosim.system import CONTROLLER, PLANT, default_record, experiment_system
from ptac_cosim.fmus.parameters import controller_starts, plant_starts


def run_fixed(
    name: str,
    division: int,
    guard: bool,
    fmu_dir: Path,
    guard_dtau: float | None = None,
    discretisation: str = "implicit",
) -> dict:
    scn = load_scenario(name)
    T = scn.params.T
    exp = Experiment.from_scenario(scn)
    system = experiment_system(exp, fmu_dir=fmu_dir)
    # the experiment's values without the schedule's (the fixed schedule plays an importer that tells nothing)
    ctrl = {**controller_starts(exp), "fixed_step_guard": guard, "discretisation": discretisation}
    if guard_dtau is not None:
        ctrl["guard_dtau"] = guard_dtau
    system.start_values.update({CONTROLLER: ctrl, PLANT: plant_starts(exp)})
    h = T / division
    sched = make_schedule("fixed", T=T, delta=scn.delta, dtau=0.1, h_max=h, h=h, prescribed=True)
    t0 = time.perf_counter()
    res = system.run(sched, stop_time=scn.stop_time, record=default_record(system))
    wall = time.perf_counter() - t0
    d = res.data
    states = [c.input for c in system.connections if c.target == CONTROLLER]
    x = np.column_stack([d[f"{CONTROLLER}.{s}"] if f"{CONTROLLER}.{s}" in d.dtype.names else d[s] for s in states])
    norm = np.linalg.norm(x, axis=1)
    t = d["time"]
    u = d["u"] if "u" in d.dtype.names else d[f"{CONTROLLER}.u"]
    before = t < T
    at_T = np.flatnonzero(np.isclose(t, T, rtol=1e-12, atol=0))
    msgs = [r.message for r in res.logs.get(CONTROLLER, []) if "fixed-step guard" in r.message]
    tripped = float(msgs[0].split("t = ")[1].split(" ")[0]) if msgs else math.nan
    return {
        "status": res.status,
        "guard_t": tripped,
        "x_T": float(norm[at_T[0]]) if at_T.size else math.nan,
        "x_before": float(norm[before][-1]),
        "max_u": float(np.max(np.abs(u[before]))) if np.all(np.isfinite(u[before])) else math.inf,
        "x0": float(norm[0]),
        "steps": res.steps,
        "wall": wall,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--divisions", default="100,1000,10000")
    ap.add_argument("--examples", default="wing-rock,benchmark")
    ap.add_argument("--discretisations", default="implicit,emulation")
    ap.add_argument("--fmu-dir", type=Path, default=Path("build/fmus"))
    ap.add_argument("--cell", nargs=4, metavar=("EXAMPLE", "DIVISION", "GUARD", "DISC"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.cell:  # one configuration, in this (fresh) interpreter: print its result as JSON
        name, division, guard, disc = args.cell
        print(json.dumps(run_fixed(name, int(division), guard == "on", args.fmu_dir, discretisation=disc)))
        return
    print(
        "| example | discretisation | h | guard | ended at t | ‖x(T)‖/‖x(0)‖ | max\\|u\\| before T | status | steps "
        "| wall [s] |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for name in args.examples.split(","):
        for disc in args.discretisations.split(","):
            for division in (int(v) for v in args.divisions.split(",")):
                for guard in (True, False):
                    on = "on" if guard else "off"
                    cmd = [sys.executable, __file__, "--fmu-dir", str(args.fmu_dir), "--cell", name, str(division)]
                    proc = subprocess.run([*cmd, on, disc], capture_output=True, text=True)
                    if proc.returncode != 0:
                        print(f"| {name} | {disc} | T/{division} | {on} | run failed (exit {proc.returncode}) |")
                        continue
                    r = json.loads(proc.stdout.strip().splitlines()[-1])
                    ended = f"{r['guard_t']:.6g}" if math.isfinite(r["guard_t"]) else "—"
                    xt = r["x_T"] if math.isfinite(r["x_T"]) else r["x_before"]
                    print(
                        f"| {name} | {disc} | T/{division} | {on} | {ended} | {xt / r['x0']:.3e} | "
                        f"{r['max_u']:.4g} | {r['status']} | {r['steps']} | {r['wall']:.1f} |",
                        flush=True,
                    )


if __name__ == "__main__":
    main()
