"""The documented Python API example runs as shipped."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_api_example_runs(tmp_path):
    out = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "api_example.py"), str(tmp_path)],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=300,
    )
    assert out.returncode == 0, out.stdout + out.stderr
    assert "steps to T(1 - 1e-09): 138" in out.stdout
    assert (tmp_path / "wing-rock_api.csv").is_file() and (tmp_path / "wing-rock_api.png").is_file()
    assert (tmp_path / "build" / "fmus" / "WingRockController.fmu").is_file()
