"""SSP export and run (issue 14, items 1-2): the exported .ssp is valid SSP 1.0, libcosim and
fmpy's simulate_ssp run it, ``ptac-cosim run FILE.ssp`` reproduces ``ptac-cosim run SCENARIO``,
a user's own SSP system runs, and bad SSP input ends in one line and exit status 2."""

from __future__ import annotations

import textwrap
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.util import read_csv
from roll_plant import roll_plant_source

from ptac_cosim.cli import main
from ptac_cosim.cosim.master import Connection
from ptac_cosim.ssp.export import export_scenario, write_ssp
from ptac_cosim.ssp.files import SSD_NAME, SspError, read_ssp
from ptac_cosim.ssp.run import is_ptac_controller, run_ssp

XSD = Path(__file__).parent / "data" / "ssp-1.0"

#: A user's roll plant with its own names (aileron; roll, roll_rate), wing-rock-like dynamics.
USER_PLANT = roll_plant_source("SspUserRoll", "roll dynamics with the user's own names, for an SSP system", roll0=True)


@pytest.fixture(scope="session")
def exported(fmu_dir, tmp_path_factory) -> Path:
    """wing-rock exported once through the CLI."""
    out = tmp_path_factory.mktemp("ssp") / "wing-rock.ssp"
    assert main(["export-ssp", "wing-rock", "--fmu-dir", str(fmu_dir), "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="session")
def user_plant(tmp_path_factory) -> Path:
    from pythonfmu.builder import FmuBuilder

    src = tmp_path_factory.mktemp("ssp_user_src")
    script = src / "ssp_user_roll.py"
    script.write_text(textwrap.dedent(USER_PLANT).lstrip())
    out = tmp_path_factory.mktemp("ssp_user_fmus")
    return Path(FmuBuilder.build_FMU(script, dest=out, canGetAndSetFMUstate=True, canSerializeFMUstate=True))


@pytest.fixture(scope="session")
def user_ssp(fmu_dir, user_plant, tmp_path_factory) -> Path:
    """A user's system: this project's controller as 'autopilot', the user's plant as 'aircraft'."""
    return write_ssp(
        tmp_path_factory.mktemp("user_ssp") / "roll.ssp",
        name="roll",
        components=[
            ("aircraft", user_plant, {"roll0": 0.3}),
            ("autopilot", fmu_dir / "WingRockController.fmu", {"T": 0.5, "k[1]": 3.0}),
        ],
        connections=[
            Connection("aircraft", "roll", "autopilot", "x1"),
            Connection("aircraft", "roll_rate", "autopilot", "x2"),
            Connection("autopilot", "u", "aircraft", "aileron"),
        ],
        stop_time=0.8,
    )


def _schema(name: str):
    import xmlschema

    return xmlschema.XMLSchema(str(XSD / name))


# ---------------------------------------------------------------------------- 1: the file
def test_exported_ssp_is_valid_ssp_1_0(exported):
    ssd_schema = _schema("SystemStructureDescription.xsd")
    ssv_schema = _schema("SystemStructureParameterValues.xsd")
    with zipfile.ZipFile(exported) as zf:
        names = zf.namelist()
        ssd = zf.read(SSD_NAME).decode()
        ssd_schema.validate(ssd)
        ssvs = [n for n in names if n.endswith(".ssv")]
        assert sorted(ssvs) == ["resources/controller.ssv", "resources/plant.ssv"]
        for member in ssvs:
            ssv_schema.validate(zf.read(member).decode())
        assert {"resources/WingRockController.fmu", "resources/WingRock.fmu"} <= set(names)
        # the validator is not vacuous: a connector without its kind is rejected
        assert not ssd_schema.is_valid(ssd.replace('kind="input"', "", 1))
        controller_ssv = zf.read("resources/controller.ssv").decode()
    system = read_ssp(exported)
    assert system.stop_time == 1.0 and system.start_time == 0.0
    assert system.schedule == {"schedule": "tau", "dtau": 0.2, "h_max": 0.01, "delta": 1e-9}
    ctrl, plant = system.components["controller"], system.components["plant"]
    assert ctrl.parameters["T"] == 0.5 and ctrl.parameters["mode"] == "prescribed"
    assert ctrl.parameters["k[1]"] == 3.0 and ctrl.parameters["Gamma[2]"] == 1.0
    assert ctrl.parameters["check_conditions"] is True and ctrl.parameters["b_sign"] == 1
    assert plant.parameters["x0[1]"] == 0.2 and plant.parameters["theta1"] == -26.6667
    assert '<ssv:Parameter name="T">' in controller_ssv
    assert {str(c) for c in system.connections} == {
        "plant.x1 -> controller.x1",
        "plant.x2 -> controller.x2",
        "controller.u -> plant.u",
    }


def test_export_overrides_go_to_the_parameter_set(fmu_dir, tmp_path):
    out = tmp_path / "wr.ssp"
    args = ["export-ssp", "wing-rock", "--fmu-dir", str(fmu_dir), "--out", str(out)]
    assert main([*args, "--set", "T=0.6", "--set", "plant.x0=[0.4,0]"]) == 0
    system = read_ssp(out)
    assert system.components["controller"].parameters["T"] == 0.6
    assert system.components["plant"].parameters["x0[1]"] == 0.4


def test_export_unknown_target(capsys, tmp_path):
    with pytest.raises(SystemExit) as exc:
        main(["export-ssp", "wing-rock", "--target", "fortran", "--out", str(tmp_path / "x.ssp")])
    assert exc.value.code == 2
    assert "argument --target: invalid choice: 'fortran' (choose from 'pythonfmu', 'native')" in capsys.readouterr().err
    assert not (tmp_path / "x.ssp").exists()
    with pytest.raises(SspError, match=r"--target fortran: unknown FMU target \(available: pythonfmu, native\)"):
        export_scenario("wing-rock", tmp_path / "x.ssp", target="fortran")
    assert not (tmp_path / "x.ssp").exists()


def test_fmpy_simulate_ssp_runs_it(exported):
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import read_ssd

    ssd = read_ssd(str(exported))  # fmpy validates the SSD and the bound .ssv files against SSP 1.0
    assert [c.name for c in ssd.system.elements] == ["controller", "plant"]
    res = simulate_ssp(str(exported), stop_time=0.3, step_size=1e-3)
    # fmpy's simple master: Jacobi exchange, inputs 0 in the first step, the bindings not applied
    x = np.hypot(res["plant.x1"], res["plant.x2"])
    assert np.all(np.isfinite(x)) and np.all(np.isfinite(res["controller.u"]))
    assert x[0] == pytest.approx(0.2, rel=1e-3)
    np.testing.assert_array_equal(res["plant.u"], res["controller.u"])
    assert np.max(np.abs(res["controller.u"])) > 1  # the controller acts (measured max|u| 9.6)
    assert res["time"][-1] == pytest.approx(0.299)


def test_libcosim_runs_it_like_our_fixed_step(exported):
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.WARNING)
    ex = CosimExecution.from_ssp_file(str(exported), step_size=int(1e5))  # 1e-4 s in ns
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    plant = ex.slave_index_from_instance_name("plant")
    refs = {v.name.decode(): v.reference for v in ex.slave_variables(plant)}
    assert ex.simulate_until(int(0.49e9))
    theirs = float(np.linalg.norm(obs.last_real_values(plant, [refs["x1"], refs["x2"]])))
    ours = run_ssp(exported, schedule="fixed", h=1e-4, stop_time=0.49, record=["plant.x1", "plant.x2"])
    assert ours.ok and ours.data["time"][-1] == 0.49
    mine = float(np.hypot(ours.data["plant.x1"][-1], ours.data["plant.x2"][-1]))
    # measured (step-aware default, 2026-12-16): libcosim 1.14e-5, ours 8.86e-6 (from 0.2)
    assert mine < 1e-3 * 0.2
    print(f"libcosim ‖x(0.49)‖ = {theirs:.4e}, ptac-cosim fixed step {mine:.4e}")
    assert 0.5 * mine <= theirs <= 2 * mine, (theirs, mine)


# ---------------------------------------------------------------------------- 2: running it
@pytest.mark.parametrize("scenario", ["wing-rock", "benchmark"])
def test_run_ssp_equals_run_scenario(scenario, fmu_dir, tmp_path, capsys):
    ssp = tmp_path / f"{scenario}.ssp"
    assert main(["export-ssp", scenario, "--fmu-dir", str(fmu_dir), "--out", str(ssp)]) == 0
    assert main(["run", str(ssp), "--out", str(tmp_path / "a")]) == 0
    out = capsys.readouterr().out
    assert "controller: controller, T = " in out and "status finished" in out
    assert main(["run", scenario, "--fmu-dir", str(fmu_dir), "--out", str(tmp_path / "b"), "--no-reference"]) == 0
    a = read_csv(str(tmp_path / "a" / f"{scenario}_cosim.csv"))
    b = read_csv(str(tmp_path / "b" / f"{scenario}_cosim.csv"))
    assert len(a) == len(b) and len(b) > 100
    np.testing.assert_array_equal(a["time"], b["time"])
    for name in b.dtype.names:
        np.testing.assert_allclose(a[name], b[name], rtol=0, atol=1e-12, err_msg=name)
    np.testing.assert_array_equal(a["plant.x1"], a["x1"])


def test_run_ssp_gives_the_verdict_and_its_exit_status(exported, tmp_path, capsys):
    """As for a scenario: exit 0 with 'verdict: met' when the prescribed-time property holds at
    T(1 - delta), exit 1 with the failed check when a fixed step h = 0.1 cannot reach it."""
    assert main(["run", str(exported), "--out", str(tmp_path / "met")]) == 0
    last = capsys.readouterr().out.strip().splitlines()[-1]
    # was "verdict: met — ‖x‖∞ at T(1 − δ) = " and "≤ x_tol = 1e-06" (the unified property: ‖x‖₂, max(1, ‖x(0)‖₂))
    assert last.startswith("verdict: met — ‖x‖₂ at T(1 − δ) = ") and "·max(1, ‖x(0)‖₂) ≤ tol = 1e-06" in last, last
    assert main(["run", str(exported), "--schedule", "fixed", "--h", "0.1", "--out", str(tmp_path / "not")]) == 1
    last = capsys.readouterr().out.strip().splitlines()[-1]
    # was "verdict: NOT met — ‖x‖∞ at T(1 − δ) (first grid point after it, t = 0.5)" and "> x_tol = 1e-06": the
    # property is now checked at the last grid point at or before T(1 − δ)
    assert last.startswith("verdict: NOT met — ‖x‖₂ at T(1 − δ) (last grid point before it, t = 0.4) = "), last
    assert "·max(1, ‖x(0)‖₂) > tol = 1e-06" in last


def test_run_ssp_set_overrides_the_file(exported):
    result = run_ssp(exported, overrides=["controller.T=0.6", "x0[1]=0.1"])
    assert result.ok and result.stats["T"] == 0.6
    assert result.marks["end_of_prescribed_phase"] == pytest.approx(0.6 * (1 - 1e-9), rel=1e-15)
    assert result.data["x1"][0] == 0.1


def test_system_level_binding_overrides_the_components(exported, tmp_path):
    inline = (
        "<ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>"
        '<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" version="1.0" '
        'name="system"><ssv:Parameters><ssv:Parameter name="controller.T"><ssv:Real value="0.6" /></ssv:Parameter>'
        "</ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues></ssd:ParameterBinding></ssd:ParameterBindings>"
    )
    path = _rewrite(
        exported, tmp_path / "sys.ssp", edit=lambda s: s.replace("<ssd:Elements>", inline + "<ssd:Elements>")
    )
    with zipfile.ZipFile(path) as zf:
        _schema("SystemStructureDescription.xsd").validate(zf.read(SSD_NAME).decode())
    assert read_ssp(path).components["controller"].parameters["T"] == 0.6
    result = run_ssp(path, stop_time=0.7)
    assert result.ok and result.stats["T"] == 0.6 and result.marks["end_of_prescribed_phase"] > 0.59


def test_users_ssp_runs_and_converges(user_ssp, tmp_path, capsys):
    assert main(["run", str(user_ssp), "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "controller: autopilot, T = 0.5 s" in out
    d = read_csv(str(tmp_path / "roll_cosim.csv"))
    assert d["time"][-1] == 0.8
    assert d["x1"][0] == 0.3  # the parameter set's roll0, through the connection
    np.testing.assert_array_equal(d["x1"], d["aircraft.roll"])
    k = int(np.flatnonzero(d["time"] == 0.5 * (1 - 1e-9))[0])
    x = np.maximum(np.abs(d["x1"]), np.abs(d["x2"]))
    assert x[k] <= 1e-6 * 0.3, x[k]
    assert np.all(np.isfinite(d["u"])) and np.max(np.abs(d["u"])) > 0


def test_controller_recognised_by_model_description(fmu_dir, user_plant):
    assert is_ptac_controller(read_model_description(str(fmu_dir / "WingRockController.fmu")))
    assert is_ptac_controller(read_model_description(str(fmu_dir / "BenchmarkController.fmu")))
    assert not is_ptac_controller(read_model_description(str(fmu_dir / "WingRock.fmu")))
    assert not is_ptac_controller(read_model_description(str(user_plant)))


def test_system_without_our_controller_runs_fixed_step(user_plant, tmp_path):
    path = write_ssp(
        tmp_path / "open.ssp",
        name="open",
        components=[("a", user_plant, {}), ("b", user_plant, {"roll0": 0.0})],
        connections=[Connection("a", "roll", "b", "aileron"), Connection("b", "roll", "a", "aileron")],
        stop_time=0.2,
    )
    result = run_ssp(path)
    assert result.ok and result.stats["controller"] is None
    assert result.schedule == "fixed(h = 0.0002)"
    assert len(result.data) == 1001 and result.data["time"][-1] == 0.2
    with pytest.raises(ValueError, match="no controller FMU of this project"):
        run_ssp(path, schedule="tau")


# ---------------------------------------------------------------------------- bad input
def _rewrite(src: Path, dst: Path, *, drop: str | None = None, edit=None) -> Path:
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.namelist():
            if item == drop:
                continue
            data = zin.read(item)
            if item == SSD_NAME and edit is not None:
                data = edit(data.decode()).encode()
            zout.writestr(item, data)
    return dst


BAD_SSP = {
    "malformed SSD": (
        {"edit": lambda s: s.replace("</ssd:Connections>", "")},
        ["SystemStructure.ssd: malformed XML"],
    ),
    "missing FMU": (
        {"drop": "resources/WingRock.fmu"},
        ["Component 'plant'", "'resources/WingRock.fmu' is not in the archive"],
    ),
    "unknown connector": (
        {"edit": lambda s: s.replace('endConnector="x2"', 'endConnector="pitch"')},
        ["connection plant.x2 -> controller.pitch", "no connector 'pitch'"],
    ),
    "unknown element": (
        {
            "edit": lambda s: s.replace(
                'startElement="plant" startConnector="x1"', 'startElement="wing" startConnector="x1"'
            )
        },
        ["unknown element 'wing'"],
    ),
    "transformation": (
        {
            "edit": lambda s: s.replace(
                'endConnector="x2" />',
                'endConnector="x2"><ssc:LinearTransformation factor="2.0" /></ssd:Connection>',
            )
        },
        ["connection plant.x2 -> controller.x2: LinearTransformation is not supported"],
    ),
    "controller input not connected": (
        {
            "edit": lambda s: s.replace(
                '<ssd:Connection startElement="plant" startConnector="x2" endElement="controller" endConnector="x2" />',
                "",
            )
        },
        ["the controller's inputs controller.x2 are not connected"],
    ),
    "missing parameter set": (
        {"drop": "resources/plant.ssv"},
        ["Component 'plant': parameter set 'resources/plant.ssv' is not in the archive"],
    ),
}


@pytest.mark.parametrize("case", list(BAD_SSP))
def test_bad_ssp_is_one_line_exit_2(exported, tmp_path, capsys, case):
    how, parts = BAD_SSP[case]
    bad = _rewrite(exported, tmp_path / "bad.ssp", **how)
    assert main(["run", str(bad), "--out", str(tmp_path / "out")]) == 2
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("ptac-cosim: error: "), err
    assert "Traceback" not in out + err
    for part in parts:
        assert part in lines[0], (part, lines[0])


def test_run_ssp_refuses_scenario_options(exported, capsys):
    assert main(["run", str(exported), "--plant", "x.fmu"]) == 2
    assert "--plant: an SSP file brings its own components" in capsys.readouterr().err
    assert main(["run", "/no/such.ssp"]) == 2
    assert "/no/such.ssp: no such SSP file" in capsys.readouterr().err
    assert main(["run", str(exported), "--set", "nope=1"]) == 2
    assert "--set nope: no component binds a parameter 'nope'" in capsys.readouterr().err
    assert main(["run", str(exported), "--set", "controller.T=abc"]) == 2
    assert "controller.T = 'abc': not a number" in capsys.readouterr().err


# ---------------------------------------------------------------------------- 4: validating a user's system
def _junit(path: Path) -> dict:
    import xml.etree.ElementTree as ET

    cases = ET.parse(path).getroot().findall(".//testcase")
    return {c.get("name"): c.find("failure") for c in cases}


@pytest.fixture(scope="module")
def user_reference(user_ssp, tmp_path_factory) -> Path:
    """The user's own reference: a run of their system, as ``ptac-cosim run`` writes it."""
    out = tmp_path_factory.mktemp("user_ref")
    assert main(["run", str(user_ssp), "--out", str(out)]) == 0
    return out / "roll_cosim.csv"


def _perturbed(src: Path, dst: Path, column: str, shift: float) -> Path:
    lines = src.read_text().splitlines()
    names = [h.strip('"') for h in lines[0].split(",")]
    col = names.index(column)
    rows = []
    for line in lines[1:]:
        cells = line.split(",")
        if 0.1 < float(cells[0]) < 0.2:
            cells[col] = repr(float(cells[col]) + shift)
        rows.append(",".join(cells))
    dst.write_text("\n".join([lines[0], *rows]) + "\n")
    return dst


def test_validate_users_ssp_passes_with_its_own_reference(user_ssp, user_reference, tmp_path, capsys):
    junit = tmp_path / "report.xml"
    args = ["validate", str(user_ssp), "--reference", str(user_reference), "--rtol", "1e-9", "--atol", "1e-12"]
    assert main([*args, "--junit", str(junit)]) == 0, capsys.readouterr().out
    out = capsys.readouterr().out
    cases = _junit(junit)
    assert set(cases) == {
        "validate_fmu aircraft",
        "validate_fmu autopilot",
        "co-simulation finished",
        "reference tolerances",
        "prescribed-time property: states",
        "prescribed-time property: control",
        "estimates settled",
    }
    assert all(f is None for f in cases.values()), out
    assert "0 failed" in out and "|error| = 0.000e+00" in out
    # without tolerances: fmpy's bands, as for the shipped scenarios
    assert main(["validate", str(user_ssp), "--reference", str(user_reference)]) == 0
    assert "reference bands" in capsys.readouterr().out


def test_validate_users_ssp_fails_on_a_perturbed_reference(user_ssp, user_reference, tmp_path, capsys):
    bad = _perturbed(user_reference, tmp_path / "ref.csv", "x1", 1e-2)  # x1 is about 0.1 there
    junit = tmp_path / "report.xml"
    args = ["validate", str(user_ssp), "--reference", str(bad), "--rtol", "1e-3", "--atol", "1e-9"]
    assert main([*args, "--junit", str(junit)]) == 1
    cases = _junit(junit)
    failure = cases["reference tolerances"]
    assert failure is not None and "worst x1" in failure.get("message"), failure
    assert "outside the tolerance" in failure.get("message")
    assert cases["co-simulation finished"] is None and cases["prescribed-time property: states"] is None
    assert "FAIL" in capsys.readouterr().out


def test_validate_users_ssp_fails_when_a_tolerance_is_tightened(user_ssp, user_reference, tmp_path, capsys):
    # the reference as another tool would write it: values to 8 significant digits (within 1e-7,
    # not 1e-12), the time exact
    lines = user_reference.read_text().splitlines()
    rounded = [",".join([t, *(f"{float(v):.8g}" for v in rest)]) for t, *rest in (x.split(",") for x in lines[1:])]
    other = tmp_path / "ref8.csv"
    other.write_text("\n".join([lines[0], *rounded]) + "\n")
    loose = ["validate", str(user_ssp), "--reference", str(other), "--rtol", "1e-7", "--atol", "1e-30"]
    assert main(loose) == 0, capsys.readouterr().out
    capsys.readouterr()
    junit = tmp_path / "tight.xml"
    tight = ["validate", str(user_ssp), "--reference", str(other), "--rtol", "1e-12", "--atol", "0"]
    assert main([*tight, "--junit", str(junit)]) == 1
    assert _junit(junit)["reference tolerances"] is not None
    junit2 = tmp_path / "xtol.xml"
    args = ["validate", str(user_ssp), "--set", "validation.x_tol=1e-60", "--junit", str(junit2)]
    assert main(args) == 1
    failure = _junit(junit2)["prescribed-time property: states"]
    assert failure is not None and "> tol = 1e-60" in failure.get("message")  # was "x_tol = 1e-60"


def test_validate_users_fmus_with_connect(fmu_dir, user_plant, user_reference, tmp_path, capsys):
    ref = read_csv(str(user_reference))
    sub = tmp_path / "ref.csv"
    sub.write_text(
        '"time","x1","x2","u"\n'
        + "".join(",".join(repr(float(r[n])) for n in ("time", "x1", "x2", "u")) + "\n" for r in ref)
    )
    args = ["validate", "--controller", str(fmu_dir / "WingRockController.fmu"), "--plant", str(user_plant)]
    args += ["--connect", "roll=x1", "--connect", "roll_rate=x2", "--connect", "u=aileron"]
    args += ["--set", "plant.roll0=0.3", "--reference", str(sub), "--rtol", "1e-9", "--atol", "1e-12"]
    junit = tmp_path / "report.xml"
    assert main([*args, "--junit", str(junit)]) == 0, capsys.readouterr().out
    cases = _junit(junit)
    assert "validate_fmu plant" in cases and cases["reference tolerances"] is None
    # the roll0 of the user's SSP matters: without it the run leaves the reference
    assert main(args[:-8] + ["--reference", str(sub), "--rtol", "1e-3", "--atol", "1e-6"]) == 1


BAD_VALIDATE = {
    "malformed SSD": (
        lambda p, tmp: [
            str(_rewrite(p["ssp"], tmp / "bad.ssp", edit=lambda s: s.replace("<ssd:Elements>", "<ssd:Elements")))
        ],
        "SystemStructure.ssd: malformed XML",
    ),
    "missing FMU": (
        lambda p, tmp: [str(_rewrite(p["ssp"], tmp / "bad.ssp", drop="resources/SspUserRoll.fmu"))],
        "Component 'aircraft': its FMU 'resources/SspUserRoll.fmu' is not in the archive",
    ),
    "unknown connector": (
        lambda p, tmp: [
            str(
                _rewrite(
                    p["ssp"], tmp / "bad.ssp", edit=lambda s: s.replace('startConnector="roll"', 'startConnector="yaw"')
                )
            )
        ],
        "connection aircraft.yaw -> autopilot.x1: element 'aircraft' has no connector 'yaw'",
    ),
    "missing reference": (lambda p, tmp: [str(p["ssp"]), "--reference", str(tmp / "none.csv")], "no such file"),
    "rtol without reference": (lambda p, tmp: [str(p["ssp"]), "--rtol", "1e-3"], "give --reference REF.csv"),
    "negative atol": (lambda p, tmp: [str(p["ssp"]), "--reference", "x.csv", "--atol", "-1"], "--atol"),
    "unknown connect": (
        lambda p, tmp: ["--controller", str(p["ctrl"]), "--plant", str(p["plant"]), "--connect", "roll=pitch"],
        "--connect roll=pitch: 'roll' must be an output of one FMU and 'pitch' an input of the other",
    ),
    "unconnected inputs": (
        lambda p, tmp: ["--controller", str(p["ctrl"]), "--plant", str(p["plant"]), "--stop-time", "1"],
        "unconnected inputs: controller.x1, controller.x2, plant.aileron",
    ),
    "not an FMU": (
        lambda p, tmp: ["--controller", str(p["ssp"]), "--plant", str(p["plant"])],
        "is not a readable FMU",
    ),
    "plant without controller": (lambda p, tmp: ["--plant", str(p["plant"])], "needs both --controller"),
}


@pytest.mark.parametrize("case", list(BAD_VALIDATE))
def test_validate_bad_user_input_is_one_line_exit_2(user_ssp, user_plant, fmu_dir, tmp_path, capsys, case):
    make, part = BAD_VALIDATE[case]
    paths = {"ssp": user_ssp, "plant": user_plant, "ctrl": fmu_dir / "WingRockController.fmu"}
    assert main(["validate", *make(paths, tmp_path)]) == 2
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("ptac-cosim: error: "), err
    assert "Traceback" not in out + err
    assert part in lines[0], lines[0]


def test_write_ssp_keeps_two_fmus_of_one_file_name(fmu_dir, tmp_path):
    import shutil

    for sub, model in (("a", "WingRock"), ("b", "Benchmark")):
        (tmp_path / sub).mkdir()
        shutil.copy(fmu_dir / f"{model}.fmu", tmp_path / sub / "Plant.fmu")
    path = write_ssp(
        tmp_path / "two.ssp",
        name="two",
        components=[("p1", tmp_path / "a" / "Plant.fmu", {}), ("p2", tmp_path / "b" / "Plant.fmu", {})],
        connections=[],
        stop_time=1.0,
    )
    system = read_ssp(path)
    assert {n: c.source for n, c in system.components.items()} == {
        "p1": "resources/Plant.fmu",
        "p2": "resources/p2/Plant.fmu",
    }
    fmus = system.extract(tmp_path / "x")
    assert read_model_description(str(fmus["p1"])).modelName == "WingRock"
    assert read_model_description(str(fmus["p2"])).modelName == "Benchmark"
