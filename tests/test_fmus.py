"""The built FMUs: validation, incremental build, cross-check replay, closed loop, FMU state,
several instances in one process, direct feedthrough, the non-stop phase and bad input.

Every FMU is built once per session (``fmus``) and extracted once (``unzipped``); the
instances share the extracted copies. Bad input must never raise inside the FMU (a Python
exception in a pythonfmu callback becomes fmi2Fatal and corrupts the embedded interpreter),
so each bad case checks the FMI status *and* the logged message, and the bad-parameter
cases are repeated in one process before a normal run proves that nothing accumulated.
"""

from __future__ import annotations

import math
import shutil
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.util import read_csv, validate_signal
from fmpy.validation import validate_fmu

from ptac_cosim.config.scenario import load_scenario
from ptac_cosim.core.sampled import SampledController, SamplingParams
from ptac_cosim.core.stepping import estimator_step
from ptac_cosim.fmus.build import build_all
from ptac_cosim.fmus.fmi import FmuInstance
from ptac_cosim.fmus.targets import default_targets
from ptac_cosim.validate.crosscheck import tree_dir, write_references

NAN, INF = float("nan"), float("inf")
ERROR, DISCARD = 3, 2
#: scenario -> (controller FMU, plant FMU)
SCENARIOS = {"wing-rock": ("WingRockController", "WingRock"), "benchmark": ("BenchmarkController", "Benchmark")}
MODELS = [m for pair in SCENARIOS.values() for m in pair]
CONTROLLERS = [c for c, _ in SCENARIOS.values()]
PLANTS = [p for _, p in SCENARIOS.values()]
SCENARIO_OF = {m: name for name, pair in SCENARIOS.items() for m in pair}
#: cross-check signals compared (the controller's mu blows up at T and is not compared)
CROSS_CHECK_SIGNALS = {
    "WingRockController": ["u", "theta_hat_1", "theta_hat_2", "delta_hat", "rho_hat"],
    "BenchmarkController": ["u", "theta_hat_1", "delta_hat", "rho_hat"],
    "WingRock": ["x1", "x2"],
    "Benchmark": ["x1", "x2", "x3"],
}


# ---------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="session")
def built(tmp_path_factory):
    """Every shipped FMU built once: (directory, build records)."""
    out = tmp_path_factory.mktemp("fmus")
    records = build_all(out, progress=None)
    return out, records


@pytest.fixture(scope="session")
def fmus(built) -> Path:
    return built[0]


@pytest.fixture(scope="session")
def unzipped(fmus, tmp_path_factory) -> dict[str, Path]:
    """Each FMU extracted once; FmuInstance shares these copies (and does not remove them)."""
    root = tmp_path_factory.mktemp("unzipped")
    return {m: Path(extract(str(fmus / f"{m}.fmu"), unzipdir=str(root / m))) for m in MODELS}


@pytest.fixture(scope="session")
def cross_check(fmus, tmp_path_factory) -> Path:
    """The cross-check tree of both scenarios, written once (its root) by ``ptac-cosim build
    --cross-check`` (every FMU is up to date in ``fmus``: nothing is rebuilt)."""
    from ptac_cosim.cli import main

    out = tmp_path_factory.mktemp("cross-check")
    assert main(["build", "--out", str(fmus), "--cross-check", str(out)]) == 0
    return out


@pytest.fixture(scope="session")
def mono_refs(tmp_path_factory) -> Path:
    """The monolithic reference per FMU (what ptac_cosim/data/references/ holds), written once."""
    out = tmp_path_factory.mktemp("mono-refs")
    write_references(out)
    return out


@pytest.fixture
def open_fmu(fmus, unzipped):
    """Factory: an FmuInstance of a model (initialised with start values unless init=False),
    freed at teardown."""
    live: list[FmuInstance] = []

    def _open(model: str, name: str | None = None, *, start: dict | None = None, init: bool = True) -> FmuInstance:
        inst = FmuInstance(fmus / f"{model}.fmu", name or model, unzip_dir=unzipped[model])
        live.append(inst)
        if init:
            inst.initialize(start_values=start)
        return inst

    yield _open
    for inst in reversed(live):
        inst.free()


# ---------------------------------------------------------------------------- helpers
def tau_grid(T: float, dtau: float = 0.05, end: float = 1e-6) -> list[float]:
    """t_k = T(1 − e^{−kΔτ}) from the counter k while kΔτ < −ln(end), then T(1 − end)."""
    K = math.ceil(-math.log(end) / dtau)
    return [-T * math.expm1(-k * dtau) for k in range(K)] + [T * (1 - end)]


def state_names(inst: FmuInstance) -> list[str]:
    return [n for n in inst.names("output") if n[0] == "x" and n[1:].isdigit()]


def input_values(model: str, k: int = 0) -> dict:
    """Plausible inputs for a model alone, varying with k."""
    if model in PLANTS:
        return {"u": -1.5 + 0.1 * k}
    x0 = load_scenario(SCENARIO_OF[model]).x0
    return {f"x{i + 1}": v * (1 - 0.05 * k) + 0.01 * i for i, v in enumerate(x0)}


def estimates(inst: FmuInstance) -> list[float]:
    names = [n for n in inst.names("output") if n.startswith(("theta_hat_", "delta_hat", "rho_hat"))]
    return inst.get_real(names)


def errors(inst: FmuInstance, since: int = 0) -> list[str]:
    return [r.message for r in inst.log[since:] if r.status == ERROR]


def assert_logged(inst: FmuInstance, since: int, *parts: str) -> None:
    """An Error (status 3) was logged since record ``since`` whose text contains every part."""
    found = [r for r in inst.log[since:] if all(p in r.message for p in parts)]
    assert found, f"no message with {parts} in {[str(r) for r in inst.log[since:]]}"
    assert all(r.status == ERROR for r in found), [str(r) for r in found]
    assert all(r.category == "logStatusError" for r in found)


def assert_discard(inst: FmuInstance, t: float, h: float, *parts: str) -> None:
    """doStep is refused with Discard and a logged Error naming ``parts``."""
    before = len(inst.log)
    with pytest.raises(FMICallException) as info:
        inst.do_step(t, h)
    assert info.value.status == DISCARD
    assert_logged(inst, before, *parts)


def closed_loop(ctrl: FmuInstance, plant: FmuInstance, grid: list[float]) -> dict:
    """Gauss–Seidel on the grid: plant x → controller; controller u → plant; doStep both."""
    xs = state_names(plant)
    x0 = np.array(plant.get_real(xs))
    us = []
    for t, t1 in zip(grid[:-1], grid[1:], strict=True):
        ctrl.set(dict(zip(xs, plant.get_real(xs), strict=True)))
        (u,) = ctrl.get_real(["u"])
        us.append(u)
        plant.set({"u": u})
        ctrl.do_step(t, t1 - t)
        plant.do_step(t, t1 - t)
    x = np.array(plant.get_real(xs))
    return {"steps": len(us), "ratio": float(np.linalg.norm(x) / np.linalg.norm(x0)), "u": np.array(us)}


# ---------------------------------------------------------------------------- 1, 2: build
def test_built_fmus_validate(built):
    out, records = built
    assert sorted(r.model for r in records) == sorted(MODELS)
    assert all(r.built and r.size > 0 for r in records)
    for rec in records:
        problems = validate_fmu(str(rec.path))
        assert problems == [], f"{rec.model}: {problems}"
        md = read_model_description(str(rec.path))
        assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate


def test_build_is_incremental(fmus, tmp_path):
    for f in fmus.iterdir():
        if f.suffix in (".fmu", ".json"):
            shutil.copy2(f, tmp_path / f.name)
    targets = default_targets()
    again = build_all(tmp_path, targets=targets, progress=None)
    assert [r.built for r in again] == [False] * len(targets)
    changed = next(t for t in targets if t.model == "WingRockController")
    defaults = {**changed.config["defaults"], "T": 0.75}
    targets = [replace(t, config={**t.config, "defaults": defaults}) if t is changed else t for t in targets]
    third = build_all(tmp_path, targets=targets, progress=None)
    assert {r.model: r.built for r in third} == {m: m == "WingRockController" for m in MODELS}
    md = read_model_description(str(tmp_path / "WingRockController.fmu"))
    assert float(next(v.start for v in md.modelVariables if v.name == "T")) == 0.75
    assert not any(r.built for r in build_all(tmp_path, targets=targets, progress=None))


# ---------------------------------------------------------------------------- 3: cross-check
@pytest.mark.parametrize("model", MODELS)
def test_cross_check_replay(cross_check, mono_refs, model):
    """The FMU alone, driven by its _in.csv on the StepSize grid, reproduces the monolithic
    reference (the closed loop it was recorded from) within the bands."""
    folder = tree_dir(cross_check) / model
    opt = dict(line.split(",", 1) for line in (folder / f"{model}_ref.opt").read_text().splitlines())
    stop, step = float(opt["StopTime"]), float(opt["StepSize"])
    ref = read_csv(str(mono_refs / f"{model}_ref.csv"))
    res = simulate_fmu(
        str(folder / f"{model}.fmu"),
        start_time=float(opt["StartTime"]),
        stop_time=stop,
        output_interval=step,
        input=read_csv(str(folder / f"{model}_in.csv")),
    )
    assert res["time"][-1] == pytest.approx(stop)
    for name in CROSS_CHECK_SIGNALS[model]:
        assert np.all(np.isfinite(res[name])), name
        _, _, _, outside = validate_signal(res["time"], res[name], ref["time"], ref[name])
        assert not outside.any(), f"{model}.{name}: {outside.sum()} samples outside the band"


def test_cross_check_tree_is_conformant(cross_check, tmp_path):
    """fmpy's vendor-repository check finds every FMU in the fmi-cross-check layout, no problem."""
    import fmpy
    from fmpy.cross_check.validate_vendor_repo import validate_repo

    fmu_count, result_count, problems = validate_repo(str(cross_check))
    assert (fmu_count, result_count, problems) == (len(MODELS), 0, [])
    root = cross_check / "fmus" / "2.0" / "cs" / fmpy.platform / "ptac-cosim"
    assert sorted(p.name for p in root.glob("*/*")) == sorted(MODELS)
    for model in MODELS:
        folder = tree_dir(cross_check) / model
        names = {p.name for p in folder.iterdir()}
        assert names == {f"{model}{s}" for s in (".fmu", "_in.csv", "_ref.csv", "_ref.opt")} | {"ReadMe.md"}
        for csv in folder.glob("*.csv"):
            assert csv.stat().st_size < 1e6, csv
            assert csv.read_text().splitlines()[0].startswith('"time",'), csv
    # the check can fail: a _ref.csv naming a variable the FMU does not have
    bad = tmp_path / "bad-tree"
    shutil.copytree(tree_dir(cross_check) / "WingRock", tree_dir(bad) / "WingRock")
    (tree_dir(bad) / "WingRock" / "WingRock_ref.csv").write_text('"time","nope"\n0,1\n1,2\n')
    assert validate_repo(str(bad))[2] != []


@pytest.mark.parametrize("model", MODELS)
def test_cross_check_ref_is_the_fmus_own_run_to_stop_time(cross_check, model):
    """_ref.csv is this FMU's simulation with _in.csv (fmpy), ending exactly at StopTime, and
    fmpy's validate_result accepts an importer's run of it."""
    from fmpy.cross_check import validate_result
    from fmpy.cross_check.validate_vendor_repo import read_csv as xc_read_csv
    from fmpy.util import read_ref_opt_file

    folder = tree_dir(cross_check) / model
    opt = read_ref_opt_file(str(folder / f"{model}_ref.opt"))
    ref = xc_read_csv(str(folder / f"{model}_ref.csv"))
    assert ref["time"][0] == opt["StartTime"] and ref["time"][-1] == opt["StopTime"]  # exactly
    res = simulate_fmu(
        str(folder / f"{model}.fmu"),
        start_time=opt["StartTime"],
        stop_time=opt["StopTime"],
        output_interval=opt["StepSize"],
        input=xc_read_csv(str(folder / f"{model}_in.csv")),
        output=list(ref.dtype.names[1:]),
    )
    assert res["time"][-1] == opt["StopTime"]
    np.testing.assert_array_equal(res["time"], ref["time"])
    for name in ref.dtype.names[1:]:
        scale = max(1.0, float(np.max(np.abs(ref[name]))))
        np.testing.assert_allclose(res[name], ref[name], rtol=1e-10, atol=1e-10 * scale, err_msg=name)
    assert validate_result(res, ref, opt["StartTime"], opt["StopTime"]) is None
    # the check can fail: a run that stops short of StopTime (2.9999999999999996 for 3) is rejected
    short = res[:-1].copy()
    short["time"][-1] = np.nextafter(opt["StopTime"], 0)
    assert "before the stop time" in validate_result(short, ref, opt["StartTime"], opt["StopTime"])


# ---------------------------------------------------------------------------- 4: closed loop
@pytest.mark.parametrize("scenario", list(SCENARIOS))
def test_closed_loop_reaches_zero_at_T(open_fmu, scenario):
    ctrl_model, plant_model = SCENARIOS[scenario]
    ctrl, plant = open_fmu(ctrl_model), open_fmu(plant_model)
    T = load_scenario(scenario).params.T
    grid = tau_grid(T)
    assert np.all(np.diff(grid) > 0) and grid[-1] == T * (1 - 1e-6)
    run = closed_loop(ctrl, plant, grid)
    assert run["steps"] == 277
    assert np.all(np.isfinite(run["u"]))
    # measured: wing-rock 6.7e-19, benchmark 4.3e-10
    assert run["ratio"] <= 1e-6, f"{scenario}: ‖x‖/‖x(0)‖ = {run['ratio']:.3e} at T(1 - 1e-6)"
    assert errors(ctrl) == [] and errors(plant) == []


# ---------------------------------------------------------------------------- 5: FMU state
@pytest.mark.parametrize("model", MODELS)
def test_state_round_trip(open_fmu, model):
    inst = open_fmu(model)
    outs = inst.names("output")
    h = 0.01
    for k in range(5):
        inst.set(input_values(model, k))
        inst.do_step(k * h, h)
    at_state = inst.get_real(outs)
    state = inst.slave.getFMUstate()
    inst.do_step(5 * h, h)
    first = inst.get_real(outs)
    assert first != at_state
    inst.set(input_values(model, 40))  # the inputs are part of the state too
    inst.slave.setFMUstate(state)
    assert inst.get_real(outs) == at_state
    inst.do_step(5 * h, h)
    assert inst.get_real(outs) == first

    blob = inst.slave.serializeFMUstate(state)
    assert isinstance(blob, bytes) and len(blob) > 0
    fresh = open_fmu(model, f"{model}-fresh")
    assert fresh.get_real(outs) != at_state
    restored = fresh.slave.deSerializeFMUstate(blob)
    fresh.slave.setFMUstate(restored)
    assert fresh.get_real(outs) == at_state
    fresh.do_step(5 * h, h)
    assert fresh.get_real(outs) == first
    fresh.slave.freeFMUstate(restored)
    inst.slave.freeFMUstate(state)
    assert errors(inst) == [] and errors(fresh) == []


# ---------------------------------------------------------------------------- 6: many instances
def test_instances_side_by_side(open_fmu):
    # emulated law: each step checked against the continuous law and the estimator step of core
    scn_a, scn_b = load_scenario("wing-rock"), load_scenario("wing-rock", overrides=[("T", 0.8)])
    bench = load_scenario("benchmark")
    laws = {"a": scn_a.build_law(), "b": scn_b.build_law(), "bench": bench.build_law()}
    emulation = {"discretisation": "emulation"}
    ctrls = {
        "a": open_fmu("WingRockController", "wr-a", start=emulation),
        "b": open_fmu("WingRockController", "wr-b", start={"T": 0.8, **emulation}),
        "bench": open_fmu("BenchmarkController", "bench", start=emulation),
    }
    plants = {"a": open_fmu("WingRock", "wing"), "bench": open_fmu("Benchmark", "bench-plant")}
    plants["b"] = plants["a"]  # controller b listens to the wing-rock loop of controller a
    assert ctrls["b"].get_real(["T"]) == [0.8] and ctrls["a"].get_real(["T"]) == [0.5]
    h = 0.01
    for k in range(15):
        t = k * h
        u = {}
        for key, ctrl in ctrls.items():
            xs = state_names(plants[key])
            x = plants[key].get_real(xs)
            ctrl.set(dict(zip(xs, x, strict=True)))
            est = estimates(ctrl)
            (u[key],) = ctrl.get_real(["u"])
            expected = float(laws[key].evaluate(t, np.array(x), np.array(est)).u)
            assert u[key] == pytest.approx(expected, rel=1e-12, abs=0), (key, k)
            ctrl.do_step(t, h)
            est_ref = estimator_step(laws[key], t, h, np.array(x), np.array(est))
            np.testing.assert_allclose(estimates(ctrl), est_ref, rtol=1e-12, atol=0, err_msg=f"{key}, step {k}")
        assert u["a"] != u["b"]  # same x, different T
        plants["a"].set({"u": u["a"]})
        plants["bench"].set({"u": u["bench"]})
        plants["a"].do_step(t, h)
        plants["bench"].do_step(t, h)
    for inst in [*ctrls.values(), plants["a"], plants["bench"]]:
        assert errors(inst) == [], inst.name


# ---------------------------------------------------------------------------- 7: feedthrough
@pytest.mark.parametrize("discretisation", ["emulation", "implicit"])
@pytest.mark.parametrize("scenario", list(SCENARIOS))
def test_direct_feedthrough(open_fmu, scenario, discretisation):
    """u read after a set, with no doStep in between, is the law at the inputs just set: the
    continuous law there (emulation), or core's sampled controller fed the same calls (implicit)."""
    ctrl_model, _ = SCENARIOS[scenario]
    law = load_scenario(scenario).build_law()
    ctrl = open_fmu(ctrl_model, start={"discretisation": discretisation})
    mirror = SampledController(law, SamplingParams(discretisation=discretisation))
    h, t = 0.02, 0.0
    for k in range(4):
        values = input_values(ctrl_model, k)
        ctrl.set(values)
        for i, name in enumerate(ctrl.names("input")):
            mirror.set_input(i, values[name])
        ctrl.do_step(k * h, h)
        assert mirror.step(k * h, h) == ""
        t = k * h + h  # the FMU's time after the step, computed as it does
    xs = ctrl.names("input")
    seen = []
    for x in (np.linspace(0.3, -0.2, len(xs)), np.linspace(-0.05, 0.4, len(xs))):
        ctrl.set(dict(zip(xs, x, strict=True)))  # no doStep in between
        (u,) = ctrl.get_real(["u"])
        for i, v in enumerate(x):
            mirror.set_input(i, float(v))
        if discretisation == "emulation":
            expected = float(law.evaluate(t, x, np.array(estimates(ctrl))).u)
        else:
            expected = mirror.output().u
            assert estimates(ctrl) == mirror.estimates()  # the elapsed step integrated to the new x
        assert u == pytest.approx(expected, rel=1e-12, abs=0)
        seen.append(u)
    assert seen[0] != seen[1]


# ---------------------------------------------------------------------------- 8: non-stop
def test_non_stop_after_T(open_fmu):
    # four equal steps to T: the fixed-step guard would end the phase at T/2 (its own tests:
    # tests/test_fixed_step_guard.py); here the law itself must switch off at T
    ctrl = open_fmu("WingRockController", start={"h_max": 0.02, "fixed_step_guard": False})
    T = 0.5
    h = 0.125  # binary-exact grid: t_k = k h, with t_4 = T exactly
    prev = None
    for k in range(9):
        t = k * h
        ctrl.set({"x1": 0.3 - 0.02 * k, "x2": -0.1 + 0.03 * k})
        u, mu, h_next, h_max = ctrl.get_real(["u", "mu", "h_next", "h_max"])
        est = estimates(ctrl)
        if t < T:
            assert u != 0.0 and mu > 0 and h_next <= h_max
        else:
            assert u == 0.0 and mu == 0.0, (t, u, mu)
            assert h_next == h_max == 0.02
            if prev is not None and k > 4:
                assert est == prev, f"estimates changed at t = {t}"
        prev = est
        ctrl.do_step(t, h)
    assert errors(ctrl) == []


def test_h_next_is_the_tau_rule_capped_by_the_loop_gain_rule(open_fmu):
    # the emulated law's h_next = min(h_max, (T - t)(1 - e^-dtau), c / (b_lower |rho_hat| K)): u = rho_hat ubar,
    # ubar = -K z_n, so the sampled loop's fastest mode is |b| |rho_hat| K >= b_lower |rho_hat| K
    # (the step-aware law's is its contraction hint: tests/test_sampled.py)
    b_lower, dtau, h_max, T = 1.8, 0.2, 0.01, 0.5
    seen = set()
    for c in (0.5, 1e3):  # with c = 1e3 the gain rule gives way to the tau rule near T
        start = {
            "gain_factor": c, "b_lower": b_lower, "dtau": dtau, "h_max": h_max, "fixed_step_guard": False,
            "discretisation": "emulation",
        }  # fmt: skip
        ctrl = open_fmu("WingRockController", start=start)
        t, h = 0.0, 1e-3
        for k in range(499):
            x = (3.0 * np.exp(-5 * t), -2.0 * np.exp(-5 * t))  # large at first: the gain rule binds
            ctrl.set({"x1": x[0], "x2": x[1]})
            gain, rho_hat, h_next = ctrl.get_real(["gain", "rho_hat", "h_next"])
            rules = {"h_max": h_max, "tau": (T - t) * -math.expm1(-dtau), "gain": c / (b_lower * abs(rho_hat) * gain)}
            assert h_next == pytest.approx(min(rules.values()), rel=1e-12), (c, t, rules)
            seen.add(min(rules, key=rules.get))
            ctrl.do_step(t, h)
            t = (k + 1) * h
        assert errors(ctrl) == []
    assert seen == {"h_max", "tau", "gain"}, seen  # each of the three rules was the binding one


# ---------------------------------------------------------------------------- 9: bad input
#: (model, start values, parts of the logged message: culprit and rule)
BAD_PARAMETERS = {
    "T<=0": ("WingRockController", {"T": 0.0}, ("T = 0.0", "must be > 0")),
    "T<0": ("BenchmarkController", {"T": -2.0}, ("T = -2.0", "must be > 0")),
    "T=nan": ("WingRockController", {"T": NAN}, ("T = nan", "must be finite")),
    "T=inf": ("WingRockController", {"T": INF}, ("T = inf", "must be finite")),
    "eps0<=0": ("WingRockController", {"eps0": 0.0}, ("eps0 = 0.0", "must be > 0")),
    "Gamma[2]<0": ("WingRockController", {"Gamma[2]": -1.0}, ("Gamma = [1.0, -1.0]", "positive definite")),
    "Gamma[1]=0": ("BenchmarkController", {"Gamma[1]": 0.0}, ("Gamma = [0.0]", "positive definite")),
    "k[1] theorem": ("WingRockController", {"k[1]": 1.5}, ("k[1] = 1.5", "k_1 > 2 violated")),
    "k[1] theorem sf": ("BenchmarkController", {"k[1]": 2.5}, ("k[1] = 2.5", "k_1 > 3 violated")),
    "rho_hat0 sign": ("WingRockController", {"rho_hat0": -1.0}, ("rho_hat0 = -1.0", "sgn(rho_hat0) = sgn(b)")),
    "mode unknown": ("WingRockController", {"mode": "fastest"}, ("mode = 'fastest'", "must be one of prescribed")),
    "gamma_delta<0": ("WingRockController", {"gamma_delta": -0.1}, ("gamma_delta = -0.1", "must be >= 0")),
    "substeps=0": ("WingRockController", {"substeps": 0}, ("substeps = 0", "must be an integer in [1, 10000]")),
    "plant theta1=nan": ("WingRock", {"theta1": NAN}, ("theta1 = nan", "must be finite")),
    "plant b0=nan": ("Benchmark", {"b0": NAN}, ("b0 = nan", "must be finite")),
    "plant x0[1]=inf": ("WingRock", {"x0[1]": INF}, ("x0[1] = inf", "must be finite")),
    "plant x0[3]=-inf": ("Benchmark", {"x0[3]": -INF}, ("x0[3] = -inf", "must be finite")),
}


def check_bad_parameter(open_fmu, model: str, start: dict, parts: tuple[str, ...], name: str) -> None:
    inst = open_fmu(model, name, start=start)  # exitInitializationMode returns OK
    assert_logged(inst, 0, "invalid parameter:", *parts)
    if model in CONTROLLERS:
        assert inst.get_real(["u"]) == [0.0]
    for k in range(2):  # every later doStep is refused
        assert_discard(inst, 0.01 * k, 0.01, "doStep refused: invalid parameter:", *parts)


@pytest.mark.parametrize("case", list(BAD_PARAMETERS))
def test_bad_parameter_refused(open_fmu, case):
    model, start, parts = BAD_PARAMETERS[case]
    check_bad_parameter(open_fmu, model, start, parts, case)


def test_bad_parameters_leave_no_corruption(open_fmu):
    for rnd in range(3):
        for case, (model, start, parts) in BAD_PARAMETERS.items():
            check_bad_parameter(open_fmu, model, start, parts, f"{case}#{rnd}")
    check_normal_run(open_fmu)


def check_normal_run(open_fmu) -> None:
    """A fresh controller and plant still run 10 normal steps."""
    ctrl, plant = open_fmu("WingRockController", "sane-ctrl"), open_fmu("WingRock", "sane-plant")
    run = closed_loop(ctrl, plant, tau_grid(0.5)[:11])
    assert run["steps"] == 10 and np.all(np.isfinite(run["u"])) and np.all(run["u"] != 0)
    assert errors(ctrl) == [] and errors(plant) == []


@pytest.mark.parametrize("value", [NAN, INF, -INF], ids=["nan", "inf", "-inf"])
@pytest.mark.parametrize("model", CONTROLLERS)
def test_non_finite_controller_input(open_fmu, model, value):
    ctrl = open_fmu(model)
    ctrl.set({**input_values(model), "x2": value})
    before = len(ctrl.log)
    assert ctrl.get_real(["u"]) == [0.0]  # no exception, a neutral value
    assert_logged(ctrl, before, "getReal(u)", f"x2 = {value!r}", "input must be finite")
    assert_discard(ctrl, 0.0, 0.01, "doStep refused", f"x2 = {value!r}", "input must be finite")
    ctrl.set(input_values(model))  # a finite input again: the instance goes on
    assert ctrl.get_real(["u"])[0] != 0.0
    ctrl.do_step(0.0, 0.01)


@pytest.mark.parametrize("model", PLANTS)
def test_non_finite_plant_input(open_fmu, model):
    plant = open_fmu(model)
    x_before = plant.get_real(state_names(plant))
    plant.set({"u": NAN})
    assert_discard(plant, 0.0, 0.01, "doStep refused", "u = nan", "input must be finite")
    assert plant.get_real(state_names(plant)) == x_before


@pytest.mark.parametrize("model", MODELS)
def test_negative_step_size(open_fmu, model):
    inst = open_fmu(model)
    inst.set(input_values(model))
    assert_discard(inst, 0.0, -0.01, "h = -0.01", "h >= 0")


@pytest.mark.parametrize("model", MODELS)
def test_do_step_before_initialization(open_fmu, model):
    inst = open_fmu(model, init=False)
    assert_discard(inst, 0.0, 0.01, "doStep before initialization")


@pytest.mark.parametrize("model, name, value", [("WingRockController", "T", 0.7), ("WingRock", "theta1", -20.0)])
def test_fixed_parameter_after_initialization(open_fmu, model, name, value):
    inst = open_fmu(model)
    inst.set(input_values(model))
    old = inst.get_real([name])
    outs = inst.names("output")
    out_before = inst.get_real(outs)
    before = len(inst.log)
    inst.set({name: value})  # no exception: logged and ignored
    assert_logged(inst, before, f"{name}:", "cannot be set after initialization", "(ignored)")
    assert inst.get_real([name]) == old != [value]
    assert inst.get_real(outs) == out_before


@pytest.mark.parametrize("model", MODELS)
def test_unknown_value_reference(open_fmu, model):
    inst = open_fmu(model)
    before = len(inst.log)
    assert inst.slave.getReal([9999]) == [0.0]
    assert_logged(inst, before, "getReal: valueReference 9999: no variable")
    before = len(inst.log)
    inst.slave.setReal([9999], [1.0])
    assert_logged(inst, before, "setReal: valueReference 9999: no variable (ignored)")
    if model in CONTROLLERS:  # a variable of another type
        before = len(inst.log)
        assert inst.slave.getReal([inst.vr("mode")]) == [0.0]
        assert_logged(inst, before, "variable 'mode' is not a Real")
    inst.set(input_values(model))
    inst.do_step(0.0, 0.01)  # still usable


# ---------------------------------------------------------------------------- 10: the log
def test_messages_reach_their_own_instance(open_fmu):
    """With several instances alive, each message lands in its own instance's log only."""
    insts = [open_fmu(m, f"{m}-log") for m in MODELS] + [open_fmu("WingRockController", "second")]
    for i, inst in enumerate(insts):
        inst.slave.getReal([9000 + i])
    for i, inst in enumerate(insts):
        assert [(r.instance, r.status, r.message) for r in inst.log] == [
            (inst.name, ERROR, f"getReal: valueReference {9000 + i}: no variable")
        ]


@pytest.mark.parametrize("model, k1, rule", [("WingRockController", 1.5, "2"), ("BenchmarkController", 2.5, "3")])
def test_condition_only_warned_when_not_checked(open_fmu, model, k1, rule):
    """check_conditions = false: a violated theorem condition is a logged Warning (status 1)."""
    inst = open_fmu(model, start={"check_conditions": False, "k[1]": k1})
    assert [(r.status, r.category) for r in inst.log] == [(1, "logStatusWarning")]
    assert f"k[1] = {k1}: Theorem condition k_1 > {rule} violated" in inst.log[0].message
    inst.set(input_values(model))
    (u,) = inst.get_real(["u"])
    assert math.isfinite(u) and u != 0.0
    inst.do_step(0.0, 0.01)
    assert errors(inst) == []


def test_percent_in_a_message_is_logged_verbatim(fmus):
    """A '%' in a logged text (here a user's mode string) reaches the log as written.

    FMI loggers take a printf format; before the FMUs escaped '%', this case crashed the
    process, hence the subprocess.
    """
    mode = "%s%s%s%s%s%s%s%s%n"
    code = (
        "from ptac_cosim.fmus.fmi import FmuInstance\n"
        f"inst = FmuInstance({str(fmus / 'WingRockController.fmu')!r}, 'pct')\n"
        f"inst.initialize(start_values={{'mode': {mode!r}}})\n"
        "print(*[f'{r.status}|{r.message}' for r in inst.log], sep='\\n')\n"
        "inst.free()\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, f"rc {proc.returncode}\n{proc.stdout}\n{proc.stderr}"
    assert f"3|invalid parameter: mode = {mode!r}: must be one of" in proc.stdout, proc.stdout


def test_process_still_sane_after_everything(open_fmu):
    check_normal_run(open_fmu)
