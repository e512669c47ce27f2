"""ptac-cosim validate: passes on main, fails when a tolerance is tightened or a reference perturbed."""

import shutil
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from ptac_cosim.cli import main
from ptac_cosim.validate.theory import reference_dir


@pytest.fixture(scope="module")
def fmu_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("fmus")


def _junit(path):
    root = ET.parse(path).getroot()
    cases = root.findall(".//testcase")
    return {c.get("name"): c.find("failure") is None for c in cases}, root


def test_validate_passes_on_main(fmu_dir, tmp_path, capsys):
    junit = tmp_path / "report.xml"
    status = main(["validate", "--fmu-dir", str(fmu_dir), "--junit", str(junit)])
    out = capsys.readouterr().out
    assert status == 0, out
    cases, root = _junit(junit)
    assert root.get("failures") == "0"
    assert len(root.findall("testsuite")) == 2  # benchmark, wing-rock
    for name in (
        "reference bands",
        "prescribed-time property: states",
        "prescribed-time property: control",
        "estimates settled",
        "co-simulation finished",
    ):
        assert cases.get(name) is True, name
    assert "0 failed" in out


def test_validate_fails_when_a_tolerance_is_tightened(fmu_dir, tmp_path, capsys):
    junit = tmp_path / "report.xml"
    status = main(
        ["validate", "wing-rock", "--fmu-dir", str(fmu_dir), "--junit", str(junit), "--set", "validation.x_tol=1e-60"]
    )
    assert status == 1
    cases, root = _junit(junit)
    assert cases["prescribed-time property: states"] is False
    assert cases["reference bands"] is True
    failure = root.find(".//testcase[@name='prescribed-time property: states']/failure")
    assert "> tol = 1e-60" in failure.get("message")  # was "x_tol = 1e-60" (the unified property text)
    assert "FAIL" in capsys.readouterr().out


def test_validate_fails_when_a_reference_is_perturbed(fmu_dir, tmp_path):
    refs = tmp_path / "refs"
    shutil.copytree(reference_dir(), refs)
    path = refs / "WingRock_ref.csv"
    lines = path.read_text().splitlines()
    header, rows = lines[0], lines[1:]
    # shift x1 by 20 % of its range over a stretch of the run
    names = [h.strip('"') for h in header.split(",")]
    col = names.index("x1")
    data = np.array([[float(v) for v in r.split(",")] for r in rows])
    span = np.ptp(data[:, col])
    sel = (data[:, 0] > 0.05) & (data[:, 0] < 0.2)
    data[sel, col] += 0.2 * span
    path.write_text("\n".join([header, *(",".join(repr(float(v)) for v in row) for row in data)]) + "\n")
    junit = tmp_path / "report.xml"
    status = main(
        ["validate", "wing-rock", "--fmu-dir", str(fmu_dir), "--references", str(refs), "--junit", str(junit)]
    )
    assert status == 1
    cases, root = _junit(junit)
    assert cases["reference bands"] is False
    assert "x1:" in root.find(".//testcase[@name='reference bands']/failure").get("message")


def test_validate_bad_input(capsys):
    assert main(["validate", "no-such-scenario"]) == 2
    assert "unknown scenario" in capsys.readouterr().err
    assert main(["validate", "wing-rock", "--references", "/no/such/dir"]) == 2
    assert main(["validate", "wing-rock", "--set", "validation.x_tol=-1"]) == 2
