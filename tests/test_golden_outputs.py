"""The shipped scenarios' co-simulation and reference CSVs match, as numbers, the record in
``tests/data/golden.json`` + ``golden.npz`` (``scripts/golden_outputs.py``: integer and text
columns exactly, floating columns within 1e-9 of each column's scale, 1e-7 for the adaptive
reference): a refactoring that changes a trajectory fails here, another BLAS, libm or SciPy patch
release does not."""

import csv
import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
REC = ROOT / "tests" / "data" / "golden.json"

spec = importlib.util.spec_from_file_location("golden_outputs", ROOT / "scripts" / "golden_outputs.py")
golden = importlib.util.module_from_spec(spec)
sys.modules.setdefault(spec.name, golden)
spec.loader.exec_module(golden)
RECORD = golden.load_record(REC)

#: The cases checked here (the script's --check runs them all; the four-mode reference and the
#: comparison take a minute between them).
FAST = [name for name, _ in golden.CASES if name not in ("reference-wing-rock-all", "compare-wing-rock")]
PLANTED = "reference-wing-rock/wing-rock_reference.csv"


def case_of(key: str) -> str:
    return key.split("/")[0]


@pytest.mark.parametrize("case", FAST)
def test_outputs_match_the_record(case, tmp_path, fmu_dir):
    written = golden.run_cases(tmp_path, fmu_dir, [case])
    expected = {k: v for k, v in RECORD.items() if case_of(k) == case}
    assert expected, f"no recorded files for {case}"
    assert sorted(written) == sorted(expected)
    verdicts = {k: golden.compare(golden.read_csv(p), expected[k], golden.tolerance_for(k)) for k, p in written.items()}
    assert all(v.ok for v in verdicts.values()), "\n".join(f"{k}: {v.message}" for k, v in verdicts.items())


def test_every_case_is_recorded():
    assert {case_of(k) for k in RECORD} == {name for name, _ in golden.CASES}


def planted(tmp_path: Path, key: str, column: str, change: float) -> Path:
    """The recorded file as CSV with one column multiplied by (1 + change)."""
    path = golden.write_csv(RECORD[key], tmp_path / Path(key).name)
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    j = rows[0].index(column)
    for row in rows[1:]:
        row[j] = repr(float(row[j]) * (1.0 + change))
    with open(path, "w", newline="") as fh:
        csv.writer(fh).writerows(rows)
    return path


def test_the_record_reads_back_exactly(tmp_path):
    table = RECORD[PLANTED]
    again = golden.read_csv(golden.write_csv(table, tmp_path / "again.csv"))
    assert again.names == table.names and again.rows == table.rows == 2826
    for a, b in zip(again.columns, table.columns, strict=True):
        assert a.kind == b.kind == "float"
        np.testing.assert_array_equal(a.values, b.values)


@pytest.mark.parametrize("column", ["x2", "mu"])
@pytest.mark.parametrize(("change", "passes"), [(1e-6, False), (-1e-6, False), (1e-13, True), (-1e-13, True)])
def test_a_planted_relative_change_in_one_reference_column(column, change, passes, tmp_path):
    assert golden.tolerance_for(PLANTED) == 1e-7
    new = golden.read_csv(planted(tmp_path, PLANTED, column, change))
    verdict = golden.compare(new, RECORD[PLANTED], golden.tolerance_for(PLANTED))
    assert verdict.ok is passes, verdict.message
    if not passes:  # the message names the column, its difference and the tolerance
        label = "mu (as 1/mu)" if column == "mu" else column
        assert verdict.message.startswith(f"worst column {label}: |difference|"), verdict.message
        relative = float(verdict.message.split(" = ")[1].split()[0])
        assert relative == pytest.approx(1e-6, rel=1e-3)
        assert "tolerance 1e-07 of the scale" in verdict.message
        assert "also over tolerance" not in verdict.message  # only that column was changed


def test_the_check_prints_the_worst_column_and_exits_1(tmp_path, capsys):
    folder = tmp_path / "written"
    for key in (PLANTED, "compare-wing-rock/wing-rock_compare.csv"):
        (folder / key).parent.mkdir(parents=True, exist_ok=True)
        golden.write_csv(RECORD[key], folder / key)
    planted(tmp_path, PLANTED, "u", 1e-6).replace(folder / PLANTED)
    args = ["--check", str(REC), "--from", str(folder), "--case", "reference-wing-rock", "--case", "compare-wing-rock"]
    status = golden.main(args)
    out = capsys.readouterr().out
    assert status == 1, out
    assert f"DIFFERS  {PLANTED}: worst column u: |difference|" in out
    assert "ok       compare-wing-rock/wing-rock_compare.csv" in out
    assert "MISSING  compare-wing-rock/wing-rock_ptac_cosim.csv" in out
    assert out.rstrip().endswith("files within tolerance, 5 not")


def test_rows_columns_integers_and_text_are_compared_exactly():
    f = golden.Column
    recorded = golden.Table(
        [
            f("time", "float", np.array([0.0, 0.5, 1.0])),
            f("steps", "int", np.array([0, 1, 2])),
            f("s", "text", list("abc")),
        ],
        3,
    )
    same = golden.compare(recorded, recorded)
    assert same.ok and "worst column within tolerance time: |difference| 0 = 0 of its scale 1" in same.message

    def changed(**columns):
        cols = [f(c.name, c.kind, columns.get(c.name, c.values)) for c in recorded.columns]
        return golden.Table(cols, len(cols[0].values))

    steps = golden.compare(changed(steps=np.array([0, 1, 3])), recorded)
    assert not steps.ok and "int column steps: 1 cells differ, first row 3 (time 1)" in steps.message
    text = golden.compare(changed(s=["a", "b", "d"]), recorded)
    assert not text.ok and "text column s: 1 cells differ" in text.message
    nan = golden.compare(changed(time=np.array([0.0, np.nan, 1.0])), recorded)
    assert not nan.ok and "column time: 1 cells differ in being finite, first row 2" in nan.message
    renamed = golden.Table([f("t", "float", recorded.columns[0].values), *recorded.columns[1:]], 3)
    assert golden.compare(renamed, recorded).message == (
        "columns differ: recorded ['time', 'steps', 's'], now ['t', 'steps', 's'] (missing ['time'], new ['t'])"
    )
    shorter = golden.Table([f(c.name, c.kind, c.values[:2]) for c in recorded.columns], 2)
    assert golden.compare(shorter, recorded).message == "3 rows recorded, 2 now"
    floats = golden.Table([recorded.columns[0], f("steps", "float", np.array([0.0, 1.0, 2.0])), recorded.columns[2]], 3)
    kind = golden.compare(floats, recorded)
    assert not kind.ok and "column steps is float now, int in the record" in kind.message


def test_csv_cells_are_typed_by_their_text(tmp_path):
    path = tmp_path / "t.csv"
    path.write_text("time,n,flag,t_settle\n0.0,1,false,nan\n1.0,-2,true,0.45\n")
    table = golden.read_csv(path)
    assert [c.kind for c in table.columns] == ["float", "int", "text", "float"]
    assert table.rows == 2
    round_trip = tmp_path / "rec.json"
    golden.save_record(round_trip, {"c/t.csv": table})
    back = golden.load_record(round_trip)["c/t.csv"]
    assert golden.compare(table, back).ok
    assert np.isnan(back.columns[3].values[0]) and back.columns[1].values.tolist() == [1, -2]
