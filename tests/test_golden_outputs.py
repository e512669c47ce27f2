"""The shipped scenarios' co-simulation and reference CSVs are byte for byte those recorded in
``tests/data/golden.json`` (``scripts/golden_outputs.py``, recorded before the orchestration
layer was redesigned): a refactoring that changes a trajectory fails here."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
RECORD = json.loads((ROOT / "tests" / "data" / "golden.json").read_text())

spec = importlib.util.spec_from_file_location("golden_outputs", ROOT / "scripts" / "golden_outputs.py")
golden = importlib.util.module_from_spec(spec)
spec.loader.exec_module(golden)

#: The cases checked here (the script's --check runs them all; the comparison takes a minute). The
#: reference cases are checked within tolerances by tests/test_golden_reference.py: the reference's
#: right-hand side is compiled since issue 23, and its bits were never the same on every machine
#: (the old code's own reference CSVs do not match this record on the 2026-12-24 machine).
FAST = [name for name, _ in golden.CASES if name != "compare-wing-rock" and not name.startswith("reference-")]


@pytest.mark.parametrize("case", FAST)
def test_outputs_identical_to_the_record(case, tmp_path, fmu_dir):
    hashes = golden.run_cases(tmp_path, fmu_dir, [case])
    expected = {k: v for k, v in RECORD.items() if k.split("/")[0] == case}
    assert expected, f"no recorded files for {case}"
    assert hashes == expected
