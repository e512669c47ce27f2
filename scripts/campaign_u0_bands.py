"""A campaign's runs by their continuous-law |u(0)|: met / runs per band, the steps of the met runs.

    python scripts/campaign_u0_bands.py out/robust-benchmark/runs.csv robust-benchmark

The continuous-law |u(0)| of a run is the paper's law ([new controller], the emulated u) at
t = 0, the run's x(0) and the initial estimates, with the campaign's controller (its ``[set]``
applied): how hard the draw is for a sampled controller. Prints a Markdown table (bands
≤ 1e3, 1e3–3e3, 3e3–1e4, 1e4–1e5, > 1e5), the median / p90 / max steps of the met runs, and each
run that did not meet with its status and error.
"""

from __future__ import annotations

import argparse
import csv
import statistics

from ptac_cosim.campaign.driver import base_experiment
from ptac_cosim.campaign.spec import load_campaign

#: The bands' upper edges.
EDGES = (1e3, 3e3, 1e4, 1e5, float("inf"))


def main(argv: list[str] | None = None) -> int:
    """Print the table; exit status 0."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", help="the campaign's runs.csv")
    ap.add_argument("spec", help="the campaign spec (a shipped name or a TOML file)")
    args = ap.parse_args(argv)
    base = base_experiment(load_campaign(args.spec))
    law = base.scenario.build_law()
    est0 = [float(v) for v in base.scenario.params.initial_estimates]
    with open(args.runs, newline="") as fh:
        rows = list(csv.DictReader(fh))
    counts = [[0, 0] for _ in EDGES]
    failed = []
    for row in rows:
        x0 = [float(row[f"x0[{i + 1}]"]) for i in range(law.n)]
        u0 = abs(law.evaluate_point(0.0, x0, est0).u)
        band = next(i for i, edge in enumerate(EDGES) if u0 <= edge)
        met = row["met"] == "True"
        counts[band][0] += met
        counts[band][1] += 1
        if not met:
            failed.append((row["run"], u0, row["status"], row.get("error", "")))
    print(f"met {sum(c[0] for c in counts)} / {len(rows)}\n")
    print("| continuous-law |u(0)| | met |\n|---|---|")
    low = 0.0
    for (met, total), edge in zip(counts, EDGES, strict=True):
        label = f"> {low:g}" if edge == float("inf") else f"{low:g} – {edge:g}"
        print(f"| {label} | {met} / {total} |")
        low = edge
    steps = sorted(int(r["steps"]) for r in rows if r["met"] == "True")
    if steps:
        print(f"\nsteps of the met runs: median {statistics.median(steps):g}, p90 {steps[int(0.9 * len(steps))]}, "
              f"max {steps[-1]}")  # fmt: skip
    for run, u0, status, error in failed:
        print(f"not met: run {run}, |u(0)| = {u0:.4g}, {status}: {error}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
