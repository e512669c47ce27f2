"""build.py / ptac-cosim build: incremental builds, --only, a user controller spec, bad input."""

import subprocess
import sys
from pathlib import Path

from fmpy import read_model_description
from fmpy.validation import validate_fmu

from ptac_cosim.cli import main

ROOT = Path(__file__).resolve().parents[1]

SPEC = """
name = "my-arm"
[controller]
form = "strict-feedback"
n = 2
phi = [["sin(x1)"], ["x1*x2"]]
[controller.params]
mode = "prescribed"
T = 1.5
k = [4.0, 3.0]
Gamma = [0.5]
theta_hat0 = [0.0]
b_lower = 0.5
b_sign = 1
"""


def test_build_py_only_and_incremental(tmp_path):
    cmd = [sys.executable, str(ROOT / "build.py"), "--out", str(tmp_path), "--only", "WingRock"]
    first = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp_path)
    assert first.returncode == 0, first.stderr
    assert "WingRock" in first.stdout and "built in" in first.stdout
    assert sorted(p.name for p in tmp_path.glob("*.fmu")) == ["WingRock.fmu"]
    second = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp_path)
    assert second.returncode == 0 and "up to date" in second.stdout


def test_build_user_controller_spec(tmp_path, capsys):
    spec = tmp_path / "arm.toml"
    spec.write_text(SPEC)
    assert main(["build", "--out", str(tmp_path), "--controller", str(spec)]) == 0
    out = capsys.readouterr().out
    assert "MyArmController" in out
    fmu = tmp_path / "MyArmController.fmu"
    assert validate_fmu(str(fmu)) == []
    md = read_model_description(str(fmu))
    names = {v.name: v for v in md.modelVariables}
    assert {"x1", "x2", "u", "z1", "z2", "theta_hat_1", "h_next"} <= set(names)
    assert float(names["T"].start) == 1.5 and float(names["k[1]"].start) == 4.0


def test_build_bad_input(tmp_path, capsys):
    assert main(["build", "--out", str(tmp_path), "--only", "NoSuchModel"]) == 2
    assert "--only NoSuchModel: no such FMU" in capsys.readouterr().err
    bad = tmp_path / "bad.toml"
    bad.write_text(SPEC.replace('"sin(x1)"', '"__import__(1)"'))
    assert main(["build", "--out", str(tmp_path), "--controller", str(bad)]) == 2
    assert "__import__" in capsys.readouterr().err
    nob = tmp_path / "nob.toml"
    nob.write_text(SPEC.replace("b_lower = 0.5\n", ""))
    assert main(["build", "--out", str(tmp_path), "--controller", str(nob)]) == 2
    assert "needs b_lower" in capsys.readouterr().err
