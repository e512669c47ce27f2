"""Campaign throughput: runs per second with 1 and 2 workers, local process pool and dask LocalCluster.

Runs the same ``--runs`` wing-rock runs (default 200) four times — a local process pool of 1
and of 2 workers, a dask ``LocalCluster`` of 1 and of 2 single-threaded worker processes —
each into a fresh output directory, and prints a Markdown table: wall time of the whole
campaign (FMU check, worker start-up and the runs), runs/s, the speed-up of 2 workers over
1, the mean wall time per run inside the workers, and whether the four tables agree.

The default campaign is the wing-rock scenario as shipped (to T(1 − 1e-9), on to 1 s) with
x(0) uniform in [-0.3, 0.3]² and θ₁, θ₂, b₀ scaled by 0.8..1.2: runs that finish, so every
run does the full work. ``--spec wing-rock-mc`` times the shipped Monte-Carlo campaign
instead (x(0) in [-10, 10]²: most of its runs diverge early and are cheap).

Usage: ``python benchmarks/campaign_throughput.py [--runs 200] [--spec NAME|PATH] [--fmu-dir build/fmus]``
"""

from __future__ import annotations

import argparse
import csv
import os
import platform
import tempfile
from pathlib import Path

from ptac_cosim.campaign import campaign_from_dict, load_campaign, run_campaign
from ptac_cosim.fmus.build import DEFAULT_OUT

DEFAULT = {
    "campaign": {"name": "throughput", "scenario": "wing-rock", "seed": 11},
    "set": {"controller.params.b_lower": 1.4},  # the known bound over b0 scaled by 0.8 (see wing-rock-mc)
    "vary": {
        "x0": {"kind": "uniform", "low": -0.3, "high": 0.3},
        **{
            f"plant.params.{k}": {"kind": "uniform", "low": 0.8, "high": 1.2, "scale": True}
            for k in ("theta1", "theta2", "b0")
        },
    },
}
CASES = (
    ("local pool", None, 1),
    ("local pool", None, 2),
    ("dask LocalCluster", "local", 1),
    ("dask LocalCluster", "local", 2),
)
VOLATILE = {"wall_time", "attempts", "worker"}


def _table(out: Path) -> list[list[str]]:
    with (out / "runs.csv").open(newline="") as f:
        rows = list(csv.reader(f))
    keep = [i for i, c in enumerate(rows[0]) if c not in VOLATILE]
    return sorted(([r[i] for i in keep] for r in rows[1:]), key=lambda r: int(r[0]))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=200, help="runs per campaign (default 200)")
    ap.add_argument("--spec", help="a campaign spec (name or path) instead of the default one")
    ap.add_argument("--fmu-dir", type=Path, default=DEFAULT_OUT)
    args = ap.parse_args(argv)
    base = load_campaign(args.spec).data if args.spec else DEFAULT
    spec = campaign_from_dict({**base, "campaign": {**base["campaign"], "samples": args.runs}})
    results = []
    with tempfile.TemporaryDirectory(prefix="ptac_throughput_") as tmp:
        for i, (where, scheduler, workers) in enumerate(CASES):
            out = Path(tmp) / f"case{i}"
            r = run_campaign(spec, workers=workers, scheduler=scheduler, out=out, fmu_dir=args.fmu_dir, progress=False)
            per_run = sum(row["wall_time"] for row in r.rows) / len(r.rows)
            results.append((where, workers, r, per_run, _table(out)))
    same = all(res[4] == results[0][4] for res in results)
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}")
    print(f"campaign: {spec.n_runs} runs of {spec.scenario} (spec {args.spec or 'default: x0 in [-0.3, 0.3]^2'})\n")
    print("| executor | workers | wall time [s] | runs/s | speed-up vs 1 worker | per run in worker [s] | met |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for where, workers, r, per_run, _ in results:
        one = next(res[2] for res in results if res[0] == where and res[1] == 1)
        met = sum(bool(row["met"]) for row in r.rows)
        print(
            f"| {where} | {workers} | {r.wall_time:.1f} | {r.rate:.2f} | {r.rate / one.rate:.2f}x | "
            f"{per_run:.3f} | {met}/{len(r.rows)} |"
        )
    print(f"\nthe four tables are {'identical' if same else 'DIFFERENT'} (metric columns)")
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
