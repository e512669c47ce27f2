"""The shipped scenarios' output files, written by the command line, compared as numbers with a record.

A change to the orchestration layer (``cosim``, ``compare``, ``validate``, the master, the
schedules, the reference) that is meant to preserve behaviour must leave every co-simulation and
reference CSV of the shipped scenarios as it was. This script runs a fixed set of commands
(:data:`CASES`: both scenarios, every schedule, an infinite-horizon mode, the four-mode reference,
the comparison table) into a folder and either records the numbers of every CSV they wrote, or
compares them with the record, column by column:

* the same column names in the same order and the same number of rows (the reference CSVs are on
  a fixed output grid, the co-simulation CSVs on the schedule's grid, so rows correspond);
* a column whose every cell is an integer literal (a count, a step number) equal, cell by cell;
* a column with a cell that is not a number (compare's ``controller``, ``diverged``, ``status``)
  equal, cell by cell;
* a floating column the same cells non-finite (``nan``, ``inf`` and ``-inf`` alike), and
  ``max |new - recorded| <= rtol * scale`` over the finite cells, where ``scale`` is the largest
  recorded ``|value|`` of the column and ``rtol`` is :data:`RTOL_REFERENCE` = 1e-7 for the
  reference CSVs (``*_reference.csv``) and :data:`RTOL` = 1e-9 for every other file;
* ``mu`` compared as ``1/mu`` (:data:`RECIPROCAL`): mu = 1/(T - t) near T(1 - delta) moves by
  1e-7 of itself for one ulp (5.6e-17) of t, 1/mu by that ulp alone.

The tolerances, from measurements on one machine (``--check`` against this record): the
``run-*`` co-simulation files are reproduced within 5e-16 of each column's scale by numpy 1.26.0 /
scipy 1.11.0 / control 0.10.1 (the old floors), and every file exactly by numpy 2.1.3 / scipy
1.14.0 / control 0.10.1 (the current floors but scipy's, 1.17). The reference integrates
adaptively (``solve_ivp(rtol=1e-10)``): another BLAS kernel (``OPENBLAS_CORETYPE=Prescott``) moved its
worst column by 1.7e-8 of its scale, numpy's dispatch without AVX-512
(``NPY_DISABLE_CPU_FEATURES``) by 5.6e-9; 1e-7 is six times that, and a relative change of 1e-6
of one column is ten times over it (``tests/test_golden_outputs.py``
plants 1e-6, which fails, and 1e-13, which passes).

The record is two files: ``NAME.json`` (per file its rows, its columns, each column's kind and
scale, the text columns' cells; the versions it was recorded with) and ``NAME.npz`` beside it (the
numbers). A floating column is stored as integer multiples of a quantum, ``2**(e - 40)`` for
``2**e <= scale < 2**(e + 1)``, so within 4.6e-13 of its scale (1/2000 of the tightest
tolerance), delta-coded down the rows and deflated; ``mu`` is stored exactly (quantised on mu's
scale, 1/mu would lose its small values). The 17 files take 0.41 MB so (their CSVs are 3.4 MB,
1.05 MB gzipped, 0.86 MB as compressed float64): small enough to commit, and a re-record of the
same numbers writes the same bytes.

    python scripts/golden_outputs.py --check tests/data/golden.json               # all cases, 1.5-3 min
    python scripts/golden_outputs.py --check tests/data/golden.json --keep DIR    # ... keeping the CSVs
    python scripts/golden_outputs.py --check tests/data/golden.json --from DIR    # CSVs already in DIR
    python scripts/golden_outputs.py --record tests/data/golden.json              # an intended change
    python scripts/golden_outputs.py --record tests/data/golden.json --case NAME  # ... of one case
    python scripts/golden_outputs.py --export tests/data/golden.json --keep DIR   # the record as CSVs

``--check`` prints one line per file (its worst column, that column's difference as a fraction of
its scale, and the tolerance) and exits 1 when a file differs, is missing or is new. Re-record
only for a change of behaviour that is meant, and say why in the commit; ``--record`` writes the
same bytes again for the same numbers. ``tests/test_golden_outputs.py`` checks the fast cases.
"""

import argparse
import contextlib
import csv
import io
import json
import math
import platform
import re
import sys
import tempfile
import zipfile
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

import numpy as np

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

#: A floating column matches when max |new - recorded| <= rtol * (max |recorded|) over its cells:
#: RTOL for the co-simulation and metric files, RTOL_REFERENCE for the adaptive reference's.
RTOL = 1e-9
RTOL_REFERENCE = 1e-7
#: Columns compared as their reciprocal (mu = 1/(T - t) is singular at T; 1/mu = T - t is not).
RECIPROCAL = frozenset({"mu"})
#: Bits of a floating column's scale that the record keeps (its quantum is 2**-QUANTUM_BITS of it).
QUANTUM_BITS = 40
#: The packages whose versions a record notes.
NOTED = ("numpy", "scipy", "control", "fmpy", "pythonfmu", "sympy")
FORMAT = "ptac-cosim golden record, version 2"

_INTEGER = re.compile(r"[+-]?[0-9]+")


@dataclass
class Column:
    """One column of a CSV file: its name, its kind (``int``, ``float`` or ``text``) and its cells."""

    name: str
    kind: str
    values: np.ndarray | list[str]


@dataclass
class Table:
    """The columns of one CSV file, in order."""

    columns: list[Column]
    rows: int

    @property
    def names(self) -> list[str]:
        return [c.name for c in self.columns]


@dataclass
class Verdict:
    """The comparison of one file with its record: ``ok``, and the line that ``--check`` prints."""

    ok: bool
    message: str


def _column(name: str, cells: list[str]) -> Column:
    if cells and all(_INTEGER.fullmatch(c) for c in cells):
        return Column(name, "int", np.array([int(c) for c in cells], dtype=np.int64))
    try:
        return Column(name, "float", np.array([float(c) for c in cells], dtype=float))
    except ValueError:
        return Column(name, "text", list(cells))


def read_csv(path: Path) -> Table:
    """A CSV file with a header row, each column typed by its cells (see the module's docstring)."""
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    if not rows:
        raise ValueError(f"{path}: empty file, no header row")
    header, body = rows[0], rows[1:]
    ragged = [i + 2 for i, row in enumerate(body) if len(row) != len(header)]
    if ragged:
        raise ValueError(f"{path}: line {ragged[0]} has not the header's {len(header)} cells")
    return Table([_column(name, [row[j] for row in body]) for j, name in enumerate(header)], len(body))


def write_csv(table: Table, path: Path) -> Path:
    """Write a table as CSV (floats as the shortest text that reads back the same); returns ``path``."""
    cells = []
    for col in table.columns:
        if col.kind == "float":
            cells.append([repr(float(v)) for v in col.values])
        else:
            cells.append([str(v) for v in col.values])
    with open(path, "w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(table.names)
        writer.writerows(zip(*cells, strict=True))
    return path


def scale_of(values: np.ndarray) -> float:
    """The largest finite |value| of a floating column (0 for none)."""
    finite = values[np.isfinite(values)]
    return float(np.max(np.abs(finite))) if finite.size else 0.0


def quantum_of(scale: float) -> float:
    """The power of two that a floating column of this scale is stored in multiples of."""
    if scale == 0.0:
        return 1.0
    exponent = math.frexp(scale)[1] - 1  # 2**exponent <= scale < 2**(exponent + 1)
    return math.ldexp(1.0, max(exponent - QUANTUM_BITS, -1074))


def _nonfinite_text(value: float) -> str:
    return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")


def _at(table: Table, row: int) -> str:
    """`` (time 0.49)`` for a row of a table whose first column is a floating ``time``, else ``""``."""
    first = table.columns[0] if table.columns else None
    if first is not None and first.name == "time" and first.kind == "float":
        return f" (time {float(first.values[row]):.9g})"
    return ""


def tolerance_for(key: str) -> float:
    """The rtol of a file of the record (``<case>/<file>.csv``): see the module's docstring."""
    return RTOL_REFERENCE if key.endswith("_reference.csv") else RTOL


def compare(new: Table, recorded: Table, rtol: float = RTOL) -> Verdict:
    """Compare a file with its record, column by column (see the module's docstring)."""
    if new.names != recorded.names:
        missing = [n for n in recorded.names if n not in new.names]
        extra = [n for n in new.names if n not in recorded.names]
        detail = f"missing {missing}, new {extra}" if missing or extra else "the same names in another order"
        return Verdict(False, f"columns differ: recorded {recorded.names}, now {new.names} ({detail})")
    if new.rows != recorded.rows:
        return Verdict(False, f"{recorded.rows} rows recorded, {new.rows} now")
    exact: list[str] = []  # the int, text and non-finite mismatches, each as a phrase
    worst: tuple[float, str, str] = (-1.0, "", "")  # (difference / tolerance, name, phrase): the worst float column
    over: list[str] = []
    for col, ref in zip(new.columns, recorded.columns, strict=True):
        if col.kind != ref.kind:
            exact.append(f"column {col.name} is {col.kind} now, {ref.kind} in the record")
            continue
        if col.kind in ("int", "text"):
            differ = [i for i, (a, b) in enumerate(zip(col.values, ref.values, strict=True)) if a != b]
            if differ:
                i = differ[0]
                exact.append(
                    f"{col.kind} column {col.name}: {len(differ)} cells differ, first row {i + 1}{_at(recorded, i)} "
                    f"({col.values[i]} now, {ref.values[i]} recorded; compared exactly)"
                )
            continue
        x, y = np.asarray(col.values), np.asarray(ref.values)
        label = col.name
        if col.name in RECIPROCAL:
            with np.errstate(divide="ignore"):
                x, y, label = 1.0 / x, 1.0 / y, f"{col.name} (as 1/{col.name})"
        fx, fy = np.isfinite(x), np.isfinite(y)
        nonfinite = (fx != fy) | (~fx & ~fy & ~((x == y) | (np.isnan(x) & np.isnan(y))))
        if nonfinite.any():
            i = int(np.flatnonzero(nonfinite)[0])
            exact.append(
                f"column {col.name}: {int(nonfinite.sum())} cells differ in being finite, first row "
                f"{i + 1}{_at(recorded, i)} ({float(x[i])!r} now, {float(y[i])!r} recorded)"
            )
            continue
        both = fx & fy
        if not both.any():
            continue
        scale = scale_of(y)
        diff = np.zeros_like(y)
        diff[both] = np.abs(x[both] - y[both])
        i = int(np.argmax(diff))
        tolerance = rtol * scale
        ratio = diff[i] / tolerance if tolerance > 0 else (math.inf if diff[i] > 0 else 0.0)
        relative = diff[i] / scale if scale > 0 else (math.inf if diff[i] > 0 else 0.0)
        detail = (
            f"{label}: |difference| {diff[i]:.3g} = {relative:.3g} of its scale {scale:.6g}, "
            f"row {i + 1}{_at(recorded, i)} ({float(x[i])!r} now, {float(y[i])!r} recorded); "
            f"tolerance {rtol:g} of the scale"
        )
        if ratio > 1.0:
            over.append(col.name)
        if ratio > worst[0]:
            worst = (ratio, col.name, detail)
    if exact:
        rest = f"; floating columns over tolerance: {over}" if over else ""
        return Verdict(False, "; ".join(exact) + rest)
    if over:
        others = [n for n in over if n != worst[1]]
        return Verdict(False, f"worst column {worst[2]}" + (f"; also over tolerance: {others}" if others else ""))
    if not worst[1]:
        return Verdict(True, f"{new.rows} rows, no floating column; every cell equal")
    return Verdict(True, f"{new.rows} rows; worst column within tolerance {worst[2]}")


# --- the record: NAME.json (what the files are) and NAME.npz (their numbers) ------------------


def _npz_path(record: Path) -> Path:
    return record.with_suffix(".npz")


def save_record(record: Path, tables: dict[str, Table]) -> None:
    """Write ``record`` (JSON) and the ``.npz`` beside it, the same bytes for the same tables."""
    files: dict[str, dict] = {}
    arrays: dict[str, np.ndarray] = {}
    for i, (key, table) in enumerate(sorted(tables.items())):
        columns, floats, ints, exact = [], [], [], []
        for col in table.columns:
            entry: dict = {"name": col.name, "kind": col.kind}
            if col.kind == "float" and col.name in RECIPROCAL:  # quantised on mu's scale, 1/mu would not be
                entry["stored"] = "exact"
                exact.append(np.asarray(col.values, dtype=float))
            elif col.kind == "float":
                values = np.asarray(col.values)
                scale = scale_of(values)
                quantum = quantum_of(scale)
                finite = np.isfinite(values)
                entry |= {"scale": scale, "quantum": quantum}
                if not finite.all():
                    entry["nonfinite"] = {str(r): _nonfinite_text(values[r]) for r in np.flatnonzero(~finite)}
                floats.append(np.rint(np.where(finite, values, 0.0) / quantum).astype(np.int64))
            elif col.kind == "int":
                ints.append(np.asarray(col.values, dtype=np.int64))
            else:
                entry["values"] = list(col.values)
            columns.append(entry)
        files[key] = {"rows": table.rows, "columns": columns}
        if floats:  # delta-coded down the rows: smooth trajectories compress to small integers
            arrays[f"f{i}"] = np.diff(np.column_stack(floats), axis=0, prepend=0)
            files[key]["floats"] = f"f{i}"
        if ints:
            arrays[f"i{i}"] = np.column_stack(ints)
            files[key]["ints"] = f"i{i}"
        if exact:
            arrays[f"x{i}"] = np.column_stack(exact)
            files[key]["exact"] = f"x{i}"
    versions = {name: _version(name) for name in NOTED}
    head = {
        "format": FORMAT,
        "quantum_bits": QUANTUM_BITS,
        "recorded_with": {"python": platform.python_version(), "machine": platform.machine(), **versions},
    }
    record.write_text(_json({**head, "files": files}))
    with zipfile.ZipFile(_npz_path(record), "w", compression=zipfile.ZIP_DEFLATED, compresslevel=9) as zf:
        for name, array in arrays.items():
            buffer = io.BytesIO()
            np.lib.format.write_array(buffer, np.ascontiguousarray(array), allow_pickle=False)
            zf.writestr(
                zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0)),
                buffer.getvalue(),
                compress_type=zipfile.ZIP_DEFLATED,
                compresslevel=9,
            )


def _json(obj, depth: int = 0) -> str:
    """JSON with one line per column of a file (a readable diff when a record changes)."""
    pad = " " * (depth + 1)
    if isinstance(obj, dict) and depth < 3 and "name" not in obj:
        items = [f"{pad}{json.dumps(k)}: {_json(v, depth + 1).strip()}" for k, v in obj.items()]
        text = "{\n" + ",\n".join(items) + "\n" + " " * depth + "}"
    elif isinstance(obj, list) and obj and isinstance(obj[0], dict):
        text = "[\n" + ",\n".join(pad + json.dumps(v, ensure_ascii=False) for v in obj) + "\n" + " " * depth + "]"
    else:
        text = json.dumps(obj, ensure_ascii=False)
    return text + ("\n" if depth == 0 else "")


def load_record(record: Path) -> dict[str, Table]:
    """The tables of a record written by :func:`save_record`."""
    head = json.loads(record.read_text())
    if head.get("format") != FORMAT:
        raise ValueError(f"{record}: not a {FORMAT!r} (format {head.get('format')!r}); re-record it with --record")
    tables: dict[str, Table] = {}
    with np.load(_npz_path(record), allow_pickle=False) as npz:
        for key, entry in head["files"].items():
            floats = np.cumsum(npz[entry["floats"]], axis=0) if "floats" in entry else None
            ints = npz[entry["ints"]] if "ints" in entry else None
            exact = npz[entry["exact"]] if "exact" in entry else None
            columns, fi, ii, xi = [], 0, 0, 0
            for c in entry["columns"]:
                if c["kind"] == "float" and c.get("stored") == "exact":
                    columns.append(Column(c["name"], "float", exact[:, xi].copy()))
                    xi += 1
                elif c["kind"] == "float":
                    values = floats[:, fi] * c["quantum"]
                    for row, text in c.get("nonfinite", {}).items():
                        values[int(row)] = float(text)
                    columns.append(Column(c["name"], "float", values))
                    fi += 1
                elif c["kind"] == "int":
                    columns.append(Column(c["name"], "int", ints[:, ii].copy()))
                    ii += 1
                else:
                    columns.append(Column(c["name"], "text", c["values"]))
            tables[key] = Table(columns, entry["rows"])
    return tables


def _version(name: str) -> str:
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return "not installed"


# --- running the cases ---------------------------------------------------------------------------


def run_cases(out: Path, fmu_dir: Path, names: list[str] | None = None) -> dict[str, Path]:
    """Run the cases into ``out/<case>/``; returns {"<case>/<file>.csv": path}."""
    from ptac_cosim.cli import main

    written: dict[str, Path] = {}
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
        written.update({f"{name}/{csv_path.name}": csv_path for csv_path in sorted(folder.glob("*.csv"))})
    return written


def files_in(folder: Path, names: list[str] | None = None) -> dict[str, Path]:
    """The ``<case>/<file>.csv`` files already in a folder (a ``--keep`` of an earlier run)."""
    return {
        f"{p.parent.name}/{p.name}": p for p in sorted(folder.glob("*/*.csv")) if not names or p.parent.name in names
    }


def check(expected: dict[str, Table], written: dict[str, Path]) -> int:
    """Print one line per file; the number of files that differ, are missing or are new."""
    keys = sorted(set(expected) | set(written))
    bad = 0
    for key in keys:
        if key not in written:
            ok, line = False, f"MISSING  {key}: in the record, not written now"
        elif key not in expected:
            ok, line = False, f"NEW      {key}: written now, not in the record"
        else:
            verdict = compare(read_csv(written[key]), expected[key], tolerance_for(key))
            ok, line = verdict.ok, ("ok       " if verdict.ok else "DIFFERS  ") + f"{key}: {verdict.message}"
        bad += not ok
        print(line)
    print(f"{len(keys) - bad} of {len(keys)} files within tolerance, {bad} not")
    return bad


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    what = parser.add_mutually_exclusive_group(required=True)
    what.add_argument("--record", type=Path, help="run the cases and write the record (NAME.json + NAME.npz)")
    what.add_argument("--check", type=Path, help="run the cases (or take --from) and compare with this record")
    what.add_argument("--export", type=Path, help="write this record's files as CSV into --keep DIR")
    parser.add_argument("--keep", type=Path, help="write the files here (default: a temporary folder)")
    parser.add_argument(
        "--from", dest="source", type=Path, help="take the CSVs in this folder (a --keep), without running"
    )
    parser.add_argument("--fmu-dir", type=Path, help="where the FMUs are built (default: under the output folder)")
    parser.add_argument("--case", action="append", help="only this case (repeatable)")
    args = parser.parse_args(argv)
    known = [name for name, _ in CASES]
    for name in args.case or []:
        if name not in known:
            parser.error(f"--case {name}: not a case; the cases are {', '.join(known)}")
    if args.source is not None and args.export is not None:
        parser.error("--from goes with --check or --record")
    for path in filter(None, (args.check, args.export)):
        if not path.exists() or not _npz_path(path).exists():
            parser.error(f"{path}: no record there (it needs {path.name} and {_npz_path(path).name})")
    if args.export is not None:
        if args.keep is None:
            parser.error("--export needs --keep DIR, the folder to write the CSVs to")
        for key, table in load_record(args.export).items():
            if not args.case or key.split("/")[0] in args.case:
                (args.keep / key).parent.mkdir(parents=True, exist_ok=True)
                write_csv(table, args.keep / key)
        print(f"wrote the record's files into {args.keep}")
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        out = args.keep or Path(tmp)
        if args.source is not None:
            written = files_in(args.source, args.case)
        else:
            written = run_cases(out, args.fmu_dir or out / "fmus", args.case)
        if args.record:
            tables = load_record(args.record) if args.case and args.record.exists() else {}
            tables = {k: v for k, v in tables.items() if k.split("/")[0] not in (args.case or [])}
            tables |= {key: read_csv(path) for key, path in written.items()}
            save_record(args.record, tables)
            size = args.record.stat().st_size + _npz_path(args.record).stat().st_size
            print(f"recorded {len(tables)} files in {args.record} and {_npz_path(args.record).name} ({size} bytes)")
            return 0
        expected = load_record(args.check)
        if args.case:
            expected = {k: v for k, v in expected.items() if k.split("/")[0] in args.case}
        return 1 if check(expected, written) else 0


if __name__ == "__main__":
    sys.exit(main())
