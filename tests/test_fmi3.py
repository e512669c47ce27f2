"""FMI 3.0 Co-Simulation FMUs of the native target, and the controller's early return (issue 24).

The FMI 3.0 builds (``build_fmu(..., backend="native", fmi_version=3)``) of both examples'
controllers and plants, of the comparison's Hua and linear controllers and of a user's own
spec: fmpy's validator finds no problem in them; in the master's closed loop, without early
return, they give the FMI 2.0 builds' trajectories on the same grid (both examples, both
discretisations) to 1e-12; a fixed-step importer written with fmpy's ``FMU3Slave`` alone
(``tests/fixed_step_importer.py``) reaches ‖x(T(1 − 1e-6))‖ ≤ 1e-6‖x0‖ with early return and
gets the fixed-step guard without it; the master honours early return (the others stepped to
``lastSuccessfulTime``, the τ grid still landing on T(1 − δ) and T, FMI 2/3 mixed); the FMU
state, the export tables, the C host and the command line.

The FMUs are built with the system ``cc`` only (no cross compilers: the suite's time), but for
the export-table test, which cross-builds one plant.
"""

from __future__ import annotations

import math
import re
import shutil
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fixed_step_importer import run_fixed_step
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu

from ptac_cosim.compare.run import controller_variant
from ptac_cosim.config.experiment import experiment
from ptac_cosim.config.scenario import load_scenario
from ptac_cosim.config.settings import CosimSettings
from ptac_cosim.core.errors import ParameterError
from ptac_cosim.cosim.master import CoSimulation
from ptac_cosim.cosim.schedules import Fixed, TauUniform, experiment_schedule
from ptac_cosim.cosim.system import fmu_system
from ptac_cosim.engines.simulation import simulate
from ptac_cosim.fmus.build import backend_dir, build_fmu
from ptac_cosim.fmus.fmi import FmuInstance
from ptac_cosim.fmus.native import build_native_fmu
from ptac_cosim.fmus.native.binaries import read_macho, read_pe
from ptac_cosim.fmus.native.builder import fmi_headers_dir
from ptac_cosim.fmus.native.compilers import zig_available
from ptac_cosim.fmus.targets import fmu_targets, scenario_targets

pytestmark = pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler (cc): no native FMUs here")

EXAMPLES = {"wing-rock": ("WingRockController", "WingRock"), "benchmark": ("BenchmarkController", "Benchmark")}
#: Every fmi3 function the standard's header declares.
_HEADER = (fmi_headers_dir() / "fmi3Functions.h").read_text()
FMI3_FUNCTIONS = sorted(set(re.findall(r"FMI3_Export\s+\w+TYPE\s+(fmi3\w+);", _HEADER)))


@pytest.fixture(scope="module")
def fmus(tmp_path_factory) -> dict[int, Path]:
    """The native FMI 2.0 and FMI 3.0 builds of both examples (cc only): {version: directory}."""
    root = tmp_path_factory.mktemp("fmi3")
    dirs = {}
    for version in (2, 3):
        out = backend_dir(root, "native", version)
        for name in EXAMPLES:
            for target in scenario_targets(load_scenario(name)):
                build_native_fmu(target, out, cross=False, fmi_version=version)
        dirs[version] = out
    return dirs


def _system(fmus, version_ctrl: int, version_plant: int, scenario: str, *, early_return: bool = True) -> CoSimulation:
    ctrl, plant = EXAMPLES[scenario]
    system = fmu_system(fmus[version_ctrl] / f"{ctrl}.fmu", fmus[version_plant] / f"{plant}.fmu")
    system.early_return = early_return
    return system


# ---------------------------------------------------------------------------- the model description
def test_fmi3_model_descriptions_validate(fmus):
    for model in (*EXAMPLES["wing-rock"], *EXAMPLES["benchmark"]):
        fmu = fmus[3] / f"{model}.fmu"
        assert validate_fmu(str(fmu)) == [], model
        md = read_model_description(str(fmu))
        assert md.fmiVersion == "3.0" and md.coSimulation is not None and md.modelExchange is None
        v2 = {v.name: v for v in read_model_description(str(fmus[2] / f"{model}.fmu")).modelVariables}
        v3 = {v.name: v for v in md.modelVariables}
        assert set(v3) == set(v2) | {"time"}  # the same variables, and FMI 3.0's independent one
        assert v3["time"].causality == "independent" and v3["time"].valueReference == len(v2)
        for name, var in v2.items():
            assert v3[name].valueReference == var.valueReference and v3[name].causality == var.causality
            want = {"Real": "Float64", "Integer": "Int32"}.get(var.type, var.type)
            assert v3[name].type == want, name
            assert v3[name].unit == var.unit
        outputs = [u.variable.name for u in md.outputs]
        assert outputs == [n for n, v in v2.items() if v.causality == "output"]
        assert [u.variable.name for u in md.initialUnknowns] == outputs
        assert md.defaultExperiment.stopTime is not None and md.defaultExperiment.stepSize is not None
        with zipfile.ZipFile(fmu) as z:
            names = z.namelist()
            build = z.read("sources/buildDescription.xml").decode()
        assert f"binaries/x86_64-linux/{model}.so" in names and "sources/ptac_fmi3.c" in names
        assert "sources/ptac_fmi2.c" not in names and '<SourceFile name="ptac_fmi3.c"' in build
        early = "true" if model.endswith("Controller") else "false"
        xml = zipfile.ZipFile(fmu).read("modelDescription.xml").decode()
        assert f'mightReturnEarlyFromDoStep="{early}"' in xml and 'hasEventMode="false"' in xml
        assert all(f'<Category name="{c}"' in xml for c in ("logStatusWarning", "logStatusError", "logAll"))
    # an output's dependencies are value references: a controller's on its inputs x1..xn
    md = read_model_description(str(fmus[3] / "WingRockController.fmu"))
    u = next(o for o in md.outputs if o.variable.name == "u")
    assert sorted(d.name for d in u.dependencies) == ["x1", "x2"]


def test_comparison_and_user_controllers_validate(tmp_path):
    exp = experiment("wing-rock")
    for name in ("hua", "lqr"):
        ctrl, _ = fmu_targets(controller_variant(exp, name).scenario, exp.fmu_base)
        rec = build_native_fmu(ctrl, tmp_path, cross=False, fmi_version=3)
        assert validate_fmu(str(rec.path)) == [], name
    spec = tmp_path / "arm.toml"
    spec.write_text(USER_SPEC)
    import ptac_cosim.fmus.native.builder as builder
    from ptac_cosim.cli import main

    saved, builder.zig_available = builder.zig_available, lambda: False  # cc only: the suite's time
    try:
        assert main(["build", "--out", str(tmp_path), "--controller", str(spec), "--target", "native",
                     "--fmi-version", "3"]) == 0  # fmt: skip
    finally:
        builder.zig_available = saved
    fmu = backend_dir(tmp_path, "native", 3) / "MyArmController.fmu"
    assert validate_fmu(str(fmu)) == []
    assert read_model_description(str(fmu)).fmiVersion == "3.0"


USER_SPEC = """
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


# ---------------------------------------------------------------------------- FMI 3.0 = FMI 2.0
@pytest.mark.parametrize("scenario", list(EXAMPLES))
@pytest.mark.parametrize("discretisation", ["implicit", "emulation"])
def test_fmi3_closed_loop_equals_fmi2_on_the_same_grid(fmus, scenario, discretisation):
    exp = experiment(scenario, discretisation=discretisation)
    two = simulate(exp, system=_system(fmus, 2, 2, scenario))
    three = simulate(exp, system=_system(fmus, 3, 3, scenario, early_return=False))
    assert two.ok and three.ok and "early_returns" not in three.step_counts
    a, b = two.data, three.data
    assert a.dtype.names == b.dtype.names and len(a) == len(b) > 100
    np.testing.assert_array_equal(a["time"], b["time"])
    for name in a.dtype.names:
        scale = max(float(np.max(np.abs(a[name]))), 1e-300)
        worst = float(np.max(np.abs(a[name] - b[name])))
        assert worst <= 1e-12 * scale, f"{name}: {worst!r} (scale {scale!r})"
    assert np.any(a["u"] != 0)


def test_mixed_fmi2_and_fmi3_systems(fmus):
    exp = experiment("wing-rock")
    pure = simulate(exp, system=_system(fmus, 2, 2, "wing-rock"))
    for ctrl, plant in ((3, 2), (2, 3)):
        system = _system(fmus, ctrl, plant, "wing-rock", early_return=False)
        assert system.fmi_versions() == {"controller": ctrl, "plant": plant}
        mixed = simulate(exp, system=system)
        assert mixed.ok and len(mixed.data) == len(pure.data)
        np.testing.assert_allclose(mixed.data["x1"], pure.data["x1"], rtol=1e-12, atol=1e-300)


# ---------------------------------------------------------------------------- early return
def test_fixed_step_importer_with_early_return_reaches_the_prescribed_time(fmus):
    """fmpy's FMU3Slave alone, step T/100, earlyReturnAllowed: ‖x(T(1 − 1e-6))‖ ≤ 1e-6‖x0‖; the
    controller's grid lands on T(1 − 1e-6) itself. Without early return the same importer gets
    the fixed-step guard (the prescribed-time phase ends early, ‖x‖ ≈ 1e-3‖x0‖ stays)."""
    ctrl, plant = (fmus[3] / f"{m}.fmu" for m in EXAMPLES["wing-rock"])
    from ptac_cosim.fmus.native import EARLY_RETURN_DELTA

    T = load_scenario("wing-rock").params.T
    t_end = T * (1 - EARLY_RETURN_DELTA)
    runs = {er: run_fixed_step(ctrl, plant, h=T / 100, stop_time=2 * T, early_return=er) for er in (True, False)}
    early = runs[True]
    norms = np.linalg.norm(early["x"], axis=1)
    i = int(np.searchsorted(early["t"], t_end))
    assert early["t"][i] == t_end  # the controller's own landing point
    assert norms[i] <= 1e-6 * norms[0], norms[i] / norms[0]
    assert early["early_returns"] > 100 and early["t"][-1] == 2 * T
    assert np.all(np.diff(early["t"]) <= T / 100 * (1 + 1e-12))
    assert not [m for m in early["log"] if "guard" in m]
    plain = runs[False]
    assert plain["early_returns"] == 0 and len(plain["t"]) == 201  # t_i = i T/100 up to 2T
    assert any("fixed-step guard" in m for m in plain["log"])
    n_plain = np.linalg.norm(plain["x"], axis=1)
    j = int(np.searchsorted(plain["t"], t_end))
    assert n_plain[j] > 1e-4 * n_plain[0]  # the guard's residual: far from T's 1e-6


def test_fixed_importer_without_early_return_is_the_fmi2_fixed_schedule(fmus):
    """The FMU3Slave importer without early return = the master's fixed schedule on the FMI 2.0
    FMUs (the same guard, the same trajectory)."""
    ctrl, plant = (fmus[3] / f"{m}.fmu" for m in EXAMPLES["wing-rock"])
    T = load_scenario("wing-rock").params.T
    plain = run_fixed_step(ctrl, plant, h=T / 100, stop_time=2 * T, early_return=False)
    exp = experiment("wing-rock", schedule="fixed", h=T / 100)
    two = simulate(exp, system=_system(fmus, 2, 2, "wing-rock"))
    assert two.ok and len(two.data) == len(plain["t"])
    x2 = np.column_stack([two.data["x1"], two.data["x2"]])
    np.testing.assert_allclose(plain["x"], x2, rtol=1e-12, atol=1e-15)


def test_master_tau_schedule_with_early_return_lands_on_its_marks(fmus):
    exp = experiment("wing-rock")
    run = simulate(exp, system=_system(fmus, 3, 3, "wing-rock"))
    # the tau schedule honours h_next itself (issue 21): the controller cuts a step short only where
    # its own landing point T(1 - 1e-6) falls inside a tau step (before: every hint-limited step)
    assert run.ok and run.step_counts["early_returns"] >= 1
    t = run.data["time"]
    sched = experiment_schedule(exp)
    assert isinstance(sched, TauUniform)
    t_end = run.marks["end_of_prescribed_phase"]
    assert t_end in t and exp.T in t and t[-1] == exp.stop_time
    # up to the controller's own landing point T(1 − 1e-6) every step follows its hint (after it,
    # the schedule's τ grid onto T(1 − δ), δ = 1e-9, and T, which the controller does not cut)
    t6 = exp.T * (1 - 1e-6)
    assert t6 in t
    h, hint = run.data["h"][:-1], run.data["h_next"][:-1]
    before = t[:-1] < t6
    assert np.all(h[before] <= hint[before] * (1 + 1e-9))
    n = np.hypot(run.data["x1"], run.data["x2"])
    assert n[list(t).index(t_end)] <= 1e-6 * n[0]


def test_fixed_schedule_aims_again_at_its_grid_point_after_an_early_return(fmus):
    """The master's fixed schedule (h = T/100, FMI 3.0 with early return): every point t0 + i·h is
    on the grid, the early-return points lie between them."""
    T = load_scenario("wing-rock").params.T
    exp = experiment("wing-rock", schedule="fixed", h=T / 100)
    run = simulate(exp, system=_system(fmus, 3, 3, "wing-rock"))
    assert run.ok and run.step_counts["early_returns"] > 0
    grid = Fixed(T / 100)
    grid.start(0.0, exp.stop_time)
    points = {0.0}
    t = 0.0
    while t < exp.stop_time:
        t = grid.next_time(0, t, {})
        points.add(t)
    assert points <= set(run.data["time"].tolist())
    assert len(run.data) > len(points)


def test_error_controlled_schedule_takes_an_early_return_as_a_shorter_trial(fmus):
    """Step doubling with rollback over an FMI 3.0 controller that returns early: the trial step
    ends where the controller did; the run lands on T(1 − δ) and meets ‖x‖ ≤ 1e-6‖x0‖ there."""
    exp = experiment("wing-rock", schedule="error")
    run = simulate(exp, system=_system(fmus, 3, 3, "wing-rock"))
    assert run.ok and run.step_counts["early_returns"] > 0 and run.step_counts["accepted"] > 0
    t, n = run.data["time"], np.hypot(run.data["x1"], run.data["x2"])
    t_end = run.marks["end_of_prescribed_phase"]
    assert t_end in t and n[list(t).index(t_end)] <= 1e-6 * n[0]


def test_early_return_point_and_consistency(fmus):
    """One doStep longer than the hint ends at t + h_next with earlyReturn; the next step goes on
    from there; without permission the same step is taken whole."""
    path = fmus[3] / "WingRockController.fmu"
    for allowed in (True, False):
        inst = FmuInstance(path, f"c{allowed}", early_return=allowed)
        try:
            inst.initialize(0.0, 1.0)
            inst.set({"x1": 0.5, "x2": -0.2})
            hint = inst.get_real(["h_next"])[0]
            end = inst.do_step(0.0, 10 * hint)
            if allowed:
                assert end == pytest.approx(hint, rel=1e-15) and 0 < end < 10 * hint
                assert inst.slave.getFloat64([inst.vr("time")]) == [end]
                assert inst.do_step(end, hint * 1e-3) is None  # a short step: taken whole
            else:
                assert end is None
        finally:
            inst.free()


def test_early_return_constants_are_the_headers():
    from ptac_cosim.fmus.native import EARLY_RETURN_DELTA, EARLY_RETURN_FACTOR
    from ptac_cosim.fmus.native.builder import C_DIR

    header = (C_DIR / "ptac_ctrl_fmu.h").read_text()
    factor = re.search(r"#define PTAC_EARLY_RETURN_FACTOR (\S+)", header).group(1)
    delta = re.search(r"#define PTAC_EARLY_RETURN_DELTA (\S+)", header).group(1)
    assert (float(factor), float(delta)) == (EARLY_RETURN_FACTOR, EARLY_RETURN_DELTA)


# ---------------------------------------------------------------------------- the FMU state
def test_fmi3_fmu_state_roundtrip_and_refusals(fmus):
    a = FmuInstance(fmus[3] / "WingRockController.fmu", "a")
    b = FmuInstance(fmus[3] / "WingRockController.fmu", "b")
    plant = FmuInstance(fmus[3] / "WingRock.fmu", "p")
    try:
        for inst in (a, b, plant):
            inst.initialize(0.0, 1.0)
        a.set({"x1": 0.3, "x2": 0.1})
        a.do_step(0.0, 0.01)
        blob = a.slave.serializeFMUState(a.get_state())
        state = b.slave.deserializeFMUState(blob)
        b.set_state(state)
        assert b.get_real(["u", "rho_hat", "h_next"]) == a.get_real(["u", "rho_hat", "h_next"])
        with pytest.raises(FMICallException):  # a plant's state is another FMU's
            plant.slave.deserializeFMUState(blob)
        assert any("not a state of this FMU" in r.message for r in plant.log)
        garbled = bytearray(blob)
        garbled[200] ^= 0xFF
        with pytest.raises(FMICallException):
            b.slave.deserializeFMUState(bytes(garbled))
        assert any("checksum mismatch" in r.message for r in b.log)
    finally:
        for inst in (a, b, plant):
            inst.free()


# ---------------------------------------------------------------------------- binaries, host, CLI
@pytest.mark.skipif(not zig_available(), reason="ziglang is not installed (pip install '.[native]')")
def test_cross_built_fmi3_binaries_export_every_fmi3_function(tmp_path):
    plant = scenario_targets(load_scenario("wing-rock"))[1]
    rec = build_native_fmu(plant, tmp_path, cross=True, fmi_version=3)
    with zipfile.ZipFile(rec.path) as z:
        z.extractall(tmp_path / "x")
        names = set(z.namelist())
    folders = ("x86_64-linux/WingRock.so", "x86_64-windows/WingRock.dll", "x86_64-darwin/WingRock.dylib",
               "aarch64-darwin/WingRock.dylib")  # fmt: skip
    assert {f"binaries/{f}" for f in folders} <= names
    assert len(FMI3_FUNCTIONS) == 75
    dll = read_pe(tmp_path / "x" / "binaries" / "x86_64-windows" / "WingRock.dll")
    assert dll.arch == "x86_64" and {e for e in dll.exports if e.startswith("fmi")} == set(FMI3_FUNCTIONS)
    for arch, folder in (("x86_64", "x86_64-darwin"), ("arm64", "aarch64-darwin")):
        (s,) = read_macho(tmp_path / "x" / "binaries" / folder / "WingRock.dylib")  # thin: one per folder
        assert s.arch == arch and {e for e in s.exports if e.startswith("fmi")} == set(FMI3_FUNCTIONS)


@pytest.fixture(scope="module")
def host3(tmp_path_factory) -> Path:
    from native_host import HOST3_SOURCE, compile_host

    try:
        return compile_host(tmp_path_factory.mktemp("host3") / "ptac_host3", source=HOST3_SOURCE)
    except subprocess.CalledProcessError as exc:  # pragma: no cover - the messages are the point
        pytest.fail(f"the FMI 3.0 C host does not compile warning-free:\n{exc.stderr}")


def test_c_host_drives_the_fmi3_fmus(fmus, host3, tmp_path):
    from native_host import extract, host_config, loop_settings, number, run_host

    roles = zip(("controller", "plant"), EXAMPLES["wing-rock"], strict=True)
    dirs = {r: extract(fmus[3] / f"{m}.fmu", tmp_path / r) for r, m in roles}
    settings = loop_settings("wing-rock")
    results = {}
    for name, extra in (("tau", {}), ("early", {"fixed": settings["T"] / 100, "early_return": 1}),
                        ("plain", {"fixed": settings["T"] / 100, "early_return": 0})):  # fmt: skip
        config = tmp_path / f"{name}.cfg"
        config.write_text(host_config(dirs, {**settings, **extra}))
        proc, out = run_host(host3, "loop", config)
        assert proc.returncode == 0, proc.stderr
        results[name] = out
    assert number(results["tau"], "ratio_at_1e-6") <= 1e-6 and number(results["tau"], "early_returns") == 0
    assert number(results["early"], "ratio_at_1e-6") <= 1e-6 and number(results["early"], "early_returns") > 100
    assert number(results["early"], "time_at_1e-6") == settings["T"] * (1 - 1e-6)
    assert number(results["plain"], "ratio_at_1e-6") > 1e-4 and "fixed-step guard" in results["plain"]["last_message"]
    config = tmp_path / "exports.cfg"
    config.write_text(host_config(dirs))
    proc, _ = run_host(host3, "exports", config)
    assert proc.returncode == 0 and proc.stdout.count("75 fmi3 functions") == 2, proc.stderr
    config = tmp_path / "fuzz.cfg"
    config.write_text(host_config(dirs, {"sequences": 600, "seed": 3}))
    proc, out = run_host(host3, "fuzz", config)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert number(out, "sequences") == 600 and number(out, "fatal") == 0 and number(out, "nonfinite_outputs") == 0
    assert number(out, "early_returns") > 0 and number(out, "bad_early_returns") == 0
    assert number(out, "status_Error") > 0 and number(out, "status_Discard") > 0  # it did reach the refusals


def test_fmi_version_settings_and_cli_errors(tmp_path, capsys):
    from ptac_cosim.cli import main

    assert CosimSettings(target="native", fmi_version=3).fmi_version == 3
    with pytest.raises(ParameterError, match="fmi_version = 3: FMI 3.0 FMUs are native only"):
        CosimSettings(fmi_version=3)
    with pytest.raises(ParameterError, match="must be 2 or 3"):
        CosimSettings(target="native", fmi_version=4)
    exp = experiment("wing-rock", overrides=["cosim.target=native", "cosim.fmi_version=3"])
    assert exp.settings.fmi_version == 3 and "fmi_version 3 ([cosim])" in exp.settings.describe()
    assert main(["build", "--out", str(tmp_path), "--fmi-version", "3", "--only", "WingRock"]) == 2
    assert "the pythonfmu backend builds FMI 2.0 FMUs only" in capsys.readouterr().err
    assert main(["run", "wing-rock", "--fmi-version", "3", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "FMI 3.0 FMUs are native only" in err and "Traceback" not in err
    with pytest.raises(ValueError, match="fmi_version 5"):
        backend_dir(tmp_path, "native", 5)
    assert backend_dir(tmp_path, "native", 3) == tmp_path / "native" / "fmi3"


def test_cli_run_fmi_version_3(tmp_path, capsys, monkeypatch):
    """``run --target native --fmi-version 3``: the FMI 3.0 FMUs built into <fmu dir>/native/fmi3,
    the run honouring early return."""
    import ptac_cosim.fmus.native.builder as builder
    from ptac_cosim.cli import main

    monkeypatch.setattr(builder, "zig_available", lambda: False)  # cc only: the suite's time
    fmu_dir = tmp_path / "fmus"
    args = ["run", "wing-rock", "--target", "native", "--fmi-version", "3", "--fmu-dir", str(fmu_dir)]
    assert main([*args, "--out", str(tmp_path)]) == 0, capsys.readouterr().err
    assert (fmu_dir / "native" / "fmi3" / "WingRockController.fmu").is_file()
    assert read_model_description(str(fmu_dir / "native" / "fmi3" / "WingRock.fmu")).fmiVersion == "3.0"
    rows = np.genfromtxt(tmp_path / "wing-rock_cosim.csv", delimiter=",", names=True)
    T = load_scenario("wing-rock").params.T
    assert math.isclose(rows["time"][-1], 2 * T) and np.any(np.isclose(rows["time"], T, rtol=1e-15, atol=0))


def test_build_fmu_refuses_fmi3_for_pythonfmu(tmp_path):
    with pytest.raises(ValueError, match="builds FMI 2.0 FMUs only"):
        build_fmu(scenario_targets(load_scenario("wing-rock"))[1], tmp_path, fmi_version=3)


def test_ssp_export_of_fmi3_fmus(tmp_path, monkeypatch):
    """An SSP 1.0 file of the FMI 3.0 loop: its parameters typed as SSP 1.0 has them (Float64 →
    Real); ``run FILE.ssp`` runs it."""
    import ptac_cosim.fmus.native.builder as builder
    from ptac_cosim.ssp.export import export_scenario
    from ptac_cosim.ssp.run import run_ssp

    monkeypatch.setattr(builder, "zig_available", lambda: False)
    out = export_scenario(
        "wing-rock", tmp_path / "wr3.ssp", target="native", overrides=["cosim.fmi_version=3"], fmu_dir=tmp_path
    )
    with zipfile.ZipFile(out) as z:
        ssv = z.read("resources/controller.ssv").decode()
        ssd = z.read("SystemStructure.ssd").decode()
    assert "Float64" not in ssv and "ssv:Real" in ssv and "Float64" not in ssd
    run = run_ssp(out)  # the native FMI 3.0 controller is this project's: the τ schedule, T from its parameters
    assert run.ok and run.stats["controller"] == "controller" and run.stats["mode"] == "prescribed"
    assert run.schedule.startswith("tau(") and run.step_counts.get("early_returns", 0) > 0
    assert run.marks["end_of_prescribed_phase"] in run.data["time"]


def test_cross_check_tree_of_the_fmi3_fmus(tmp_path, monkeypatch):
    """``fmus/3.0/cs/<platform>/ptac-cosim/<version>/<Model>/`` for the native FMI 3.0 FMUs: fmpy's
    vendor-repository check finds them, with no problem; their _ref.csv is their own run."""
    import fmpy
    from fmpy.cross_check.validate_vendor_repo import validate_repo

    import ptac_cosim.fmus.native.builder as builder
    from ptac_cosim.validate.crosscheck import tree_dir, write_cross_check

    monkeypatch.setattr(builder, "zig_available", lambda: False)
    folders = write_cross_check(
        tmp_path / "xc", fmu_dir=tmp_path / "fmus", scenarios=["wing-rock"], backend="native", fmi_version=3,
        progress=None,
    )  # fmt: skip
    root = tree_dir(tmp_path / "xc", fmi_version=3)
    assert root.parts[-5:-2] == ("3.0", "cs", fmpy.platform_tuple) and sorted(f.name for f in folders) == [
        "WingRock",
        "WingRockController",
    ]
    assert validate_repo(str(tmp_path / "xc")) == (2, 0, [])
    for f in folders:
        assert read_model_description(str(f / f"{f.name}.fmu")).fmiVersion == "3.0"
        assert "FMI 3.0 co-simulation FMU" in (f / "ReadMe.md").read_text()


@pytest.mark.parametrize(
    "argv",
    [
        ["run", "wing-rock"],
        ["compare", "wing-rock"],
        ["validate", "wing-rock"],
        ["campaign", "spec.toml"],
        ["export-ssp", "wing-rock"],
        ["build"],
    ],
)
def test_every_command_with_target_takes_fmi_version(argv):
    """``--fmi-version`` wherever ``--target`` is; a run's command gets it as the
    ``cosim.fmi_version`` override (``build`` as its own argument, default 2)."""
    from ptac_cosim.cli.args import fmi_version_overrides
    from ptac_cosim.cli.parser import _parser

    args = _parser().parse_args([*argv, "--target", "native", "--fmi-version", "3"])
    assert args.fmi_version == 3 and args.target == "native"
    assert fmi_version_overrides(args) == [("cosim.fmi_version", 3)]
    plain = _parser().parse_args(argv)
    assert plain.fmi_version == (2 if argv == ["build"] else None)
    with pytest.raises(SystemExit):
        _parser().parse_args([*argv, "--fmi-version", "4"])
