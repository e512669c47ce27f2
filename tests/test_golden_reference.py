"""The shipped scenarios' reference CSVs (``ptac-cosim reference``) within tolerances of the ones the
reference wrote before its right-hand side was compiled and its gain taken from the remaining
time (issue 23, part B; recorded from commit eac2c5d in ``tests/data/golden_reference.json``).

The co-simulation CSVs stay byte for byte (``tests/test_golden_outputs.py``); a reference computed
by other code cannot, so the record holds, of each reference CSV of ``scripts/golden_outputs.py``'s
reference cases, its time grid's length and ends, every column at 48 rows (evenly spaced, and the
checkpoints) with its peak, and ‖x‖₂ at the checkpoints. The check: the same time grid; every
column within 1e-6 relative + 1e-8 of its peak (the second term for values below the solver's
absolute tolerance, which neither run resolves: u of the exponential mode near t = 10, where
x ≈ 1e-18); ‖x‖₂ at every checkpoint within 1e-6 relative (the acceptance of issue 23).

Re-record (from the old code's files): ``python tests/test_golden_reference.py --record DIR``, DIR
holding ``<case>/<file>.csv`` as ``scripts/golden_outputs.py --keep`` writes them.
"""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
RECORD_PATH = ROOT / "tests" / "data" / "golden_reference.json"
CASES = ("reference-wing-rock", "reference-benchmark", "reference-wing-rock-all")
ROWS = 48
RTOL, PEAK_TOL, NORM_RTOL = 1e-6, 1e-8, 1e-6


def _golden():
    spec = importlib.util.spec_from_file_location("golden_outputs", ROOT / "scripts" / "golden_outputs.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _read(path: Path) -> np.ndarray:
    return np.genfromtxt(path, delimiter=",", names=True, dtype=float)


def _checkpoint_rows(name: str, time: np.ndarray) -> list[tuple[str, int]]:
    from ptac_cosim.experiments import experiment

    exp = experiment(name.split("_")[0])
    out = []
    for label, t in exp.checkpoints:
        k = np.flatnonzero(time == t)
        if k.size:
            out.append((label, int(k[0])))
    return out


def _norm(data: np.ndarray, k: int) -> float:
    return float(np.linalg.norm([data[n][k] for n in data.dtype.names if n[0] == "x"]))


def record_of(path: Path) -> dict:
    """What the record keeps of one reference CSV."""
    data = _read(path)
    time = data["time"]
    checkpoints = _checkpoint_rows(path.stem, time)
    rows = sorted({*np.linspace(0, len(time) - 1, ROWS).round().astype(int).tolist(), *(k for _, k in checkpoints)})
    return {
        "length": len(time),
        "ends": [float(time[0]), float(time[-1])],
        "rows": rows,
        "columns": {n: [float(data[n][k]) for k in rows] for n in data.dtype.names},
        "peak": {n: float(np.max(np.abs(data[n]))) for n in data.dtype.names},
        "checkpoints": [[label, k, _norm(data, k)] for label, k in checkpoints],
    }


def differences(path: Path, rec: dict) -> list[str]:
    """Where a new CSV leaves the record's tolerances (empty: within them)."""
    data = _read(path)
    if len(data) != rec["length"] or [float(data["time"][0]), float(data["time"][-1])] != rec["ends"]:
        return [f"time grid: {len(data)} rows [{data['time'][0]}, {data['time'][-1]}], recorded {rec['length']}"]
    problems = []
    rows = rec["rows"]
    for name, old in rec["columns"].items():
        new = data[name][rows]
        old = np.asarray(old)
        bad = np.abs(new - old) > RTOL * np.abs(old) + PEAK_TOL * rec["peak"][name]
        if bad.any():
            k = int(np.argmax(np.abs(new - old)))
            example = f"row {rows[k]}: {new[k]!r} vs {old[k]!r}"
            problems.append(f"{name}: {int(bad.sum())} of {len(rows)} rows, e.g. {example}")
    for label, k, old in rec["checkpoints"]:
        new = _norm(data, k)
        if abs(new - old) > NORM_RTOL * old:
            problems.append(f"‖x‖₂ at {label}: {new!r} vs {old!r} ({abs(new - old) / old:.1e} relative)")
    return problems


@pytest.mark.parametrize("case", CASES)
def test_reference_within_tolerance_of_the_record(case, tmp_path, fmu_dir):
    record = json.loads(RECORD_PATH.read_text())
    golden = _golden()
    golden.run_cases(tmp_path, fmu_dir, [case])
    expected = {k: v for k, v in record.items() if k.split("/")[0] == case}
    assert expected, f"no recorded files for {case}"
    written = {f"{case}/{p.name}" for p in (tmp_path / case).glob("*.csv")}
    assert written == set(expected)
    problems = {key: differences(tmp_path / key, rec) for key, rec in expected.items()}
    assert not any(problems.values()), problems


def main(argv: list[str]) -> int:
    if len(argv) != 2 or argv[0] != "--record":
        print("usage: python tests/test_golden_reference.py --record DIR", file=sys.stderr)
        return 2
    folder = Path(argv[1])
    out = {}
    for case in CASES:
        for csv in sorted((folder / case).glob("*.csv")):
            out[f"{case}/{csv.name}"] = record_of(csv)
    RECORD_PATH.write_text(json.dumps(out, indent=0, sort_keys=True) + "\n")
    print(f"recorded {len(out)} files in {RECORD_PATH}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
