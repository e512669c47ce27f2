"""The shipped scenarios' output files, written by the command line, and checked against a record.

Behaviour-preserving changes to the orchestration layer (``cosim``, ``compare``, ``validate``,
the master, the schedules, the reference) must leave every co-simulation and reference CSV of
the shipped scenarios byte for byte as it was. This script runs a fixed set of commands
(:data:`CASES`: both scenarios, every schedule, an infinite-horizon mode, the four-mode
reference, the comparison table) into a folder and either records the SHA-256 of every CSV they
wrote, or compares them with a record.

    python scripts/golden_outputs.py --record tests/data/golden.json   # before the change
    python scripts/golden_outputs.py --check tests/data/golden.json    # after it
    python scripts/golden_outputs.py --check REC --keep DIR --against OLD_DIR   # ... with diffs

``--against`` names a folder of the old files (a ``--keep`` of the old code): for a file that
differs, it prints which columns differ and by how much. ``tests/test_golden_outputs.py`` runs
the ``--check`` against the committed record.
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import io
import json
import sys
import tempfile
from pathlib import Path

#: (case name, command-line arguments); ``{out}`` is the case's output folder.
CASES: tuple[tuple[str, list[str]], ...] = (
    ("run-wing-rock", ["run", "wing-rock", "--no-reference"]),
    ("run-benchmark", ["run", "benchmark", "--no-reference"]),
    ("run-wing-rock-error", ["run", "wing-rock", "--schedule", "error", "--no-reference"]),
    ("run-wing-rock-hinted", ["run", "wing-rock", "--schedule", "hinted", "--no-reference"]),
    ("run-wing-rock-fixed", ["run", "wing-rock", "--schedule", "fixed", "--h", "0.005", "--no-reference"]),
    (
        "run-wing-rock-exponential",
        ["run", "wing-rock", "--mode", "exponential", "--set", "stop_time=1.5", "--no-reference"],
    ),
    ("reference-wing-rock", ["reference", "wing-rock"]),
    ("reference-benchmark", ["reference", "benchmark"]),
    ("reference-wing-rock-all", ["reference", "wing-rock", "--mode", "all"]),
    ("compare-wing-rock", ["compare", "wing-rock"]),
)


def run_cases(out: Path, fmu_dir: Path, names: list[str] | None = None) -> dict[str, str]:
    """Run the cases into ``out/<case>/``; returns {"<case>/<file>.csv": sha256}."""
    from ptac_cosim.cli import main

    hashes: dict[str, str] = {}
    for name, argv in CASES:
        if names and name not in names:
            continue
        folder = out / name
        folder.mkdir(parents=True, exist_ok=True)
        sink = io.StringIO()
        with contextlib.redirect_stdout(sink), contextlib.redirect_stderr(sink):
            fmu_args = ["--fmu-dir", str(fmu_dir)] if argv[0] != "reference" else []
            status = main([*argv, "--out", str(folder), *fmu_args])
        if status not in (0, 1):
            raise SystemExit(f"{name}: ptac-cosim {' '.join(argv)} exited {status}:\n{sink.getvalue()}")
        for csv in sorted(folder.glob("*.csv")):
            hashes[f"{name}/{csv.name}"] = hashlib.sha256(csv.read_bytes()).hexdigest()
    return hashes


def column_differences(new: Path, old: Path) -> list[str]:
    """Which columns of two CSV files differ, with the largest relative difference of each."""
    import numpy as np

    a = np.genfromtxt(new, delimiter=",", names=True, dtype=float)
    b = np.genfromtxt(old, delimiter=",", names=True, dtype=float)
    if a.dtype.names != b.dtype.names:
        return [f"columns differ: {a.dtype.names} vs {b.dtype.names}"]
    if a.shape != b.shape:
        return [f"{len(a)} rows vs {len(b)}"]
    lines = []
    for name in a.dtype.names:
        x, y = a[name], b[name]
        same = (x == y) | (np.isnan(x) & np.isnan(y))
        if not same.all():
            rel = np.max(np.abs(x - y) / np.maximum(np.abs(y), 1e-300))
            lines.append(f"{name}: {int((~same).sum())} rows differ, largest relative difference {rel:.3g}")
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    what = parser.add_mutually_exclusive_group(required=True)
    what.add_argument("--record", type=Path, help="write the hashes to this JSON file")
    what.add_argument("--check", type=Path, help="compare with the hashes in this JSON file")
    parser.add_argument("--keep", type=Path, help="write the files here (default: a temporary folder)")
    parser.add_argument("--against", type=Path, help="a folder of the old files, to show column differences")
    parser.add_argument("--fmu-dir", type=Path, help="where the FMUs are built (default: under the output folder)")
    parser.add_argument("--case", action="append", help="only this case (repeatable)")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        out = args.keep or Path(tmp)
        hashes = run_cases(out, args.fmu_dir or out / "fmus", args.case)
        if args.record:
            args.record.write_text(json.dumps(hashes, indent=1, sort_keys=True) + "\n")
            print(f"recorded {len(hashes)} files in {args.record}")
            return 0
        expected = json.loads(args.check.read_text())
        if args.case:
            expected = {k: v for k, v in expected.items() if k.split("/")[0] in args.case}
        bad = 0
        for key in sorted(set(expected) | set(hashes)):
            if expected.get(key) == hashes.get(key):
                continue
            bad += 1
            state = "missing" if key not in hashes else "new" if key not in expected else "differs"
            print(f"{key}: {state}")
            if state == "differs" and args.against is not None and (args.against / key).exists():
                for line in column_differences(out / key, args.against / key):
                    print(f"  {line}")
        print(f"{len(hashes) - bad if bad <= len(hashes) else 0} of {len(expected)} files identical, {bad} not")
        return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
