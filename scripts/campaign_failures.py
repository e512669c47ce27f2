"""List the runs of a campaign that did not meet the property, with their inputs and the reason.

    python scripts/campaign_failures.py out/robust-benchmark/runs.csv docs/robust-benchmark-failures.csv

Reads a campaign's ``runs.csv`` and writes one row per failed run: its inputs (x(0) and the
varied plant data), ‖x(0)‖, |u(0)|, the status, when it stopped (``t_end``), the last max|u|
and ρ̂, the largest step over the controller's ``h_next``, and the reason in a few words (from
the run's error). Prints how many failed, and the count per reason.
"""

from __future__ import annotations

import argparse
import collections
import csv
from pathlib import Path

#: (substring of the run's error, reason) in order of precedence.
REASONS = (
    ("right-hand-side evaluations", "plant work limit (2e5 RHS evaluations in one step)"),
    ("estimates became non-finite", "the estimates became non-finite"),
    ("getReal(u) = ", "the controller's u became non-finite (the law overflowed)"),
    ("non-finite", "a non-finite value"),
    ("integration failed", "plant integration failed"),
)


def reason(row: dict) -> str:
    """The reason a run failed, in a few words."""
    error = row.get("error", "")
    for key, text in REASONS:
        if key in error:
            return text
    if row["status"] == "finished":
        return "finished above the tolerance"
    return error.split(":")[0] or row["status"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", type=Path, help="the campaign's runs.csv")
    ap.add_argument("out", type=Path, help="the CSV of failed runs to write")
    args = ap.parse_args()
    rows = list(csv.DictReader(args.runs.open()))
    failed = [r for r in rows if r["met"] not in ("True", "true", "1")]
    inputs = [k for k in rows[0] if k.startswith(("x0[", "plant.params."))] if rows else []
    cols = ["run", *inputs, "xnorm_0", "u_0", "status", "t_end", "max_u", "rho_hat", "step_over_hint", "reason"]
    with args.out.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for r in failed:
            w.writerow([*(r.get(c, "") for c in cols[:-1]), reason(r)])
    print(f"{len(failed)} of {len(rows)} runs did not meet the property; wrote {args.out}")
    for text, n in collections.Counter(reason(r) for r in failed).most_common():
        print(f"  {n:5d}  {text}")


if __name__ == "__main__":
    main()
