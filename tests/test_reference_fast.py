"""The fast reference (issue 23 part B, issue 21 item 5): the compiled right-hand side and its
Python twin, μ from the remaining time, the budget of evaluations and its refusal, the cache of
reference trajectories."""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ptac_cosim.cli import main
from ptac_cosim.config.experiment import experiment
from ptac_cosim.core.errors import ParameterError
from ptac_cosim.engines import reference_cache
from ptac_cosim.engines.reference import ReferenceBudgetError, closed_loop_system, simulate_reference
from ptac_cosim.engines.reference_rhs import PythonRHS, make_rhs, prescribed_mu, rhs_kind

ROOT = Path(__file__).resolve().parents[1]
HAVE_CC = shutil.which("cc") is not None or shutil.which("gcc") is not None or shutil.which("clang") is not None
needs_cc = pytest.mark.skipif(not HAVE_CC, reason="no C compiler: the compiled right-hand side cannot be built")

#: robust-benchmark (seed 62) draw 4: x(0) ≈ (6.14, 1.26, 5.72) with b in [0.88, 1.92] — a closed
#: loop that needs millions of evaluations (more than 15 minutes before the budget).
STIFF_DRAW = [
    ("x0", [6.137189254174935, 1.2566219075594254, 5.720110989234274]),
    ("plant.params.theta0", 1.0053181976152357),
    ("plant.params.a_cos", 0.6308038528739329),
    ("plant.params.a_sin", 0.2316386816609841),
    ("plant.params.a_sgn", 0.2205919048862353),
    ("plant.params.b0", 1.179420904512264),
    ("plant.params.b_amp", 0.21237051081283084),
    ("controller.params.b_lower", 0.88),
    ("controller.params.b_upper", 1.92),
    ("simulation.stop_time", 2.0),
]


@pytest.fixture
def own_cache(tmp_path, monkeypatch) -> Path:
    """The reference cache in a folder of the test's own (the laws' cache as it is)."""
    folder = tmp_path / "references"
    monkeypatch.setattr(reference_cache, "cache_dir", lambda: folder)
    return folder


def _points(rhs_a, rhs_b, rng, clock: str, on: bool, signs, count: int = 60) -> float:
    """Largest relative difference of the two right-hand sides and outputs at random points."""
    worst = 0.0
    rhs_a.configure(clock, on, signs)
    rhs_b.configure(clock, on, signs)
    for _ in range(count):
        s = rng.uniform(0.0, 1.9) if clock == "t" else rng.uniform(0.0, 20.7)
        X = rng.normal(scale=2.0, size=rhs_a.dim)
        for a, b in ((rhs_a(s, X), rhs_b(s, X)), (rhs_a.outputs(s, X), rhs_b.outputs(s, X))):
            assert np.all(np.isfinite(a)) and np.all(np.isfinite(b))
            worst = max(worst, float(np.max(np.abs(a - b) / np.maximum(np.abs(b), 1e-300))))
    return worst


@needs_cc
@pytest.mark.parametrize(
    "name, form",
    [("benchmark", None), ("benchmark", "hua"), (str(ROOT / "docs" / "examples" / "benchmark-equations.toml"), None)],
)
def test_compiled_rhs_is_the_python_one(name, form):
    """The C right-hand side (law unit + plant C) computes what the Python one computes, at every
    clock, on and off, with either sign, to rounding."""
    exp = experiment(name)
    if form is not None:
        exp = exp.with_controller(form=form, gamma_rho=0.0, gamma_delta=0.0, delta_hat0=0.0)
    scn = exp.scenario
    law = scn.build_law()
    compiled, note = make_rhs(scn, law, rhs="c", max_evaluations=10**9)
    assert compiled.kind == "c" and note == ""
    python = PythonRHS(scn, law, 10**9)
    rng = np.random.default_rng(7)
    signs = [(1.0,), (-1.0,)] if scn.equations is not None else [1.0, -1.0, None]
    worst = max(_points(compiled, python, rng, c, on, s) for c in ("t", "tau") for on in (True, False) for s in signs)
    assert worst < 1e-12
    if scn.equations is not None:  # the switching arguments too
        compiled.configure("t", True, (1.0,))
        python.configure("t", True, (1.0,))
        X = rng.normal(size=compiled.dim)
        np.testing.assert_allclose(compiled.switches(0.3, X), python.switches(0.3, X), rtol=1e-13)


def test_prescribed_mu_from_the_remaining_time():
    """Near T(1 − 1e-9), μ from t carries the rounding of T − t (relative 1e-7); from the remaining
    time it is exact: the Python right-hand side's gain equals j!/r^(j+1) of r = T e^(−τ)."""
    exp = experiment("benchmark")
    scn = exp.scenario
    T, tau = scn.params.T, 20.5
    rest = T * math.exp(-tau)
    mu = prescribed_mu(rest, 2)
    assert mu == pytest.approx([1 / rest, 1 / rest**2, 2 / rest**3], rel=1e-15)
    t = -T * math.expm1(-tau)
    from_t = scn.params.gain.mu_point(t, 0)[0]
    assert abs(from_t * rest - 1) > 1e-9  # the staircase the reference used to integrate
    rhs = PythonRHS(scn, scn.build_law(), 10**9)
    rhs.configure("tau", True, 1.0)
    assert rhs.outputs(tau, np.ones(rhs.dim))[1] == pytest.approx(1 / rest, rel=1e-15)


def test_evaluations_no_longer_explode_near_T(own_cache):
    """The benchmark's reference took 201,570 evaluations, 186,000 of them in its last τ unit
    (the μ staircase); now it takes under 30,000, with the same output grid."""
    ref = simulate_reference(experiment("benchmark"), rhs="python", cache=False)
    assert ref.stats["nfev"] < 30_000
    assert len(ref.data) > 2800


def test_accuracy_against_a_tighter_reference():
    """The default reference against one at rtol 1e-12 (the Python right-hand side, another
    path): ‖x‖ at every checkpoint within 1e-6 relative, max|u| within 1e-9."""
    exp = experiment("benchmark")
    default = simulate_reference(exp, cache=False)
    tight = simulate_reference(exp, rhs="python", rtol=1e-12, atol=1e-16, cache=False)
    for _, t in exp.checkpoints:
        assert default.norm_at(t) == pytest.approx(tight.norm_at(t), rel=1e-6)
    u, u_tight = np.max(np.abs(default.data["u"])), np.max(np.abs(tight.data["u"]))
    assert u == pytest.approx(u_tight, rel=1e-9)


def test_table_is_the_law_at_its_points():
    """u and the diagnostics of the table are the law's at each row (away from T, where μ from t
    is exact enough), zeros after the handover."""
    exp = experiment("wing-rock")
    ref = simulate_reference(exp, cache=False)
    d, law = ref.data, exp.scenario.build_law()
    early = d["time"] < 0.9 * exp.T
    x = np.stack([d[f"x{i + 1}"][early] for i in range(2)])
    est = np.stack([d[name][early] for name in law.estimate_names])
    out = law.evaluate(d["time"][early], x, est)
    np.testing.assert_allclose(d["u"][early], out.u, rtol=1e-11, atol=1e-12)
    np.testing.assert_allclose(d["s"][early], out.diag[0], rtol=1e-11, atol=1e-12)
    after = d["time"] > ref.stats["handover_time"]
    assert np.all(d["u"][after] == 0.0) and np.all(d["mu"][after] == 0.0)


def test_rhs_choice():
    wing, bench = experiment("wing-rock").scenario, experiment("benchmark").scenario
    assert rhs_kind(wing, "auto") == "python"  # the normal form has no compiled law
    assert rhs_kind(bench, "python") == "python"
    with pytest.raises(ValueError, match="form 'normal' has no compiled law"):
        rhs_kind(wing, "c")
    with pytest.raises(ValueError, match="must be one of auto, c, python"):
        rhs_kind(bench, "fortran")


def test_without_a_compiler_the_python_rhs(monkeypatch, own_cache):
    """No cc on PATH: auto takes the Python right-hand side and says why; a compiler that fails
    falls back the same way."""
    import ptac_cosim.engines.reference_rhs as rr

    scn = experiment("benchmark").scenario
    monkeypatch.setattr(rr, "_cc_path", lambda: None)
    assert rhs_kind(scn, "auto") == "python"
    fn, note = make_rhs(scn, scn.build_law(), max_evaluations=10)
    assert fn.kind == "python" and note == "no C compiler on PATH"
    monkeypatch.setattr(rr, "_cc_path", lambda: "/usr/bin/cc")

    def broken(*_a, **_k):
        from ptac_cosim.fmus.native.compilers import CompileError

        raise CompileError("cc: broken")

    monkeypatch.setattr(rr, "compiled_library", broken)
    fn, note = make_rhs(scn, scn.build_law(), max_evaluations=10)
    assert fn.kind == "python" and "cc: broken" in note


def test_closed_loop_is_a_python_control_system():
    """The closed loop is a plain nlsys: python-control simulates it with its own call."""
    import control as ct

    exp = experiment("wing-rock")
    scn = exp.scenario
    law = scn.build_law()
    fn, _ = make_rhs(scn, law, max_evaluations=10**6)
    sys = closed_loop_system(fn, law, scn.plant)
    assert sys.ninputs == 0 and sys.output_labels == ["x1", "x2", "u", "s", "mu"]
    X0 = np.concatenate([scn.x0, scn.params.initial_estimates])
    params = {"clock": "t", "on": True, "branch": 1.0}
    resp = ct.input_output_response(sys, T=[0.0, 0.05, 0.1], X0=X0, params=params, solve_ivp_kwargs={"rtol": 1e-9})
    assert resp.success and fn.nfev > 0
    assert abs(resp.outputs[0, -1]) < abs(X0[0])  # the roll angle is driven down


# ---------------------------------------------------------------- the budget


def test_budget_refuses_a_stiff_draw_in_one_line():
    exp = experiment("benchmark", overrides=STIFF_DRAW, check_conditions=False)
    with pytest.raises(ReferenceBudgetError) as info:
        simulate_reference(exp, max_evaluations=20_000, cache=False)
    err = info.value
    assert err.nfev == 20_001 and err.budget == 20_000
    assert 0 < err.t_reached < 0.1  # it got nowhere near T = 2
    text = str(err)
    assert "\n" not in text
    for part in ("20,001 right-hand-side evaluations", "budget of 20,000", f"t = {err.t_reached:.6g} of 2", "larger T"):
        assert part in text
    assert "smaller gains" in text and "‖x(0)‖" in text and "max_evaluations" in text


def test_budget_settings():
    exp = experiment("benchmark")
    for bad in (0, -1, 2.5, True, "many"):
        with pytest.raises(ParameterError, match="max_evaluations"):
            simulate_reference(exp, max_evaluations=bad, cache=False)


def _scenario_file(tmp_path: Path, extra: str) -> Path:
    text = (ROOT / "ptac_cosim" / "data" / "scenarios" / "benchmark.toml").read_text()
    path = tmp_path / "stiff.toml"
    path.write_text(text + "\n" + extra)
    return path


def test_reference_command_refuses_with_one_line(tmp_path, capsys):
    """``ptac-cosim reference``: the scenario's [reference] max_evaluations (and --set of it);
    past it one line on stderr, exit status 1 (a failed run), no traceback, no file."""
    path = _scenario_file(tmp_path, "[reference]\nmax_evaluations = 5000\n")
    sets = [a for k, v in STIFF_DRAW for a in ("--set", f"{k}={v}")]
    code = main(["reference", str(path), *sets, "--set", "reference.max_evaluations=15000", "--out", str(tmp_path)])
    out, err = capsys.readouterr()
    assert code == 1
    lines = [line for line in err.splitlines() if "refused" in line]
    assert len(lines) == 1 and "15,001 right-hand-side evaluations" in lines[0]
    assert "Traceback" not in err + out
    assert not list(tmp_path.glob("*_reference.csv"))
    bad = _scenario_file(tmp_path, "[reference]\nbudget = 5\n")
    assert main(["reference", str(bad), "--out", str(tmp_path)]) == 2
    assert "reference.budget = 5: unknown [reference] setting" in capsys.readouterr().err


def test_run_keeps_its_results_when_the_reference_is_refused(capsys, fmu_dir, tmp_path, monkeypatch):
    """``ptac-cosim run``: a refused reference leaves the co-simulation's files, summary and
    verdict (and says there is no comparison)."""
    import ptac_cosim.engines.reference as reference

    monkeypatch.setattr(reference, "DEFAULT_MAX_EVALUATIONS", 500)
    code = main(["run", "wing-rock", "--fmu-dir", str(fmu_dir), "--out", str(tmp_path)])
    out, err = capsys.readouterr()
    assert code == 0, out + err
    assert "reference refused: 501 right-hand-side evaluations" in out
    assert "no comparison with the reference" in out and "comparison with the monolithic reference" not in out
    assert "verdict: met" in out and "max|u|" not in out.split("verdict:")[1]
    assert (tmp_path / "wing-rock_cosim.csv").is_file() and (tmp_path / "wing-rock_cosim.png").is_file()


# ---------------------------------------------------------------- the cache


def test_second_reference_reads_the_cache(own_cache):
    exp = experiment("wing-rock")
    first = simulate_reference(exp)
    assert first.stats["cache"] == "stored"
    second = simulate_reference(exp)
    assert second.stats["cache"] == "read" and second.stats["cache_path"] == first.stats["cache_path"]
    assert second.data.dtype == first.data.dtype
    assert np.array_equal(second.data, first.data)  # a file round trip, not a recomputation
    assert second.stats["nfev"] == first.stats["nfev"] and second.marks == first.marks
    assert second.experiment is exp
    assert list(own_cache.glob("*.npz")) == [Path(first.stats["cache_path"])]
    assert not list(own_cache.glob("*.tmp"))


def test_cache_key_is_the_experiment_content(own_cache):
    """Another x(0), controller parameter, plant value, stop time or solver option: another entry."""
    base = experiment("wing-rock")
    simulate_reference(base)
    variants = [
        (experiment("wing-rock", overrides=[("x0", [0.21, 0.0])]), {}),
        (base.with_params(gamma_delta=0.02), {}),
        (experiment("wing-rock", overrides=[("plant.params.b0", 2.1)]), {}),
        (experiment("wing-rock", overrides=[("simulation.stop_time", 0.9)]), {}),
        (base, {"rtol": 1e-9}),
    ]
    for exp, options in variants:
        assert simulate_reference(exp, **options).stats["cache"] == "stored"
    assert len(list(own_cache.glob("*.npz"))) == 1 + len(variants)
    assert simulate_reference(base, rtol=1e-9).stats["cache"] == "read"


def test_corrupt_or_foreign_entries_are_recomputed(own_cache):
    exp = experiment("wing-rock")
    first = simulate_reference(exp)
    path = Path(first.stats["cache_path"])
    path.write_bytes(path.read_bytes()[:200])  # truncated
    again = simulate_reference(exp)
    assert again.stats["cache"] == "stored"
    np.testing.assert_allclose(again.data["x1"], first.data["x1"], rtol=1e-12, atol=0)
    assert simulate_reference(exp).stats["cache"] == "read"
    # a foreign entry (another experiment's file under this one's name) is not trusted
    other = simulate_reference(experiment("wing-rock", overrides=[("x0", [0.1, 0.0])]))
    shutil.copyfile(other.stats["cache_path"], path)
    back = simulate_reference(exp)
    assert back.stats["cache"] == "stored"
    assert back.data["x1"][0] == pytest.approx(0.2)
    path.write_text("not an npz file")
    assert simulate_reference(exp).stats["cache"] == "stored"


def test_cache_honours_the_budget(own_cache):
    """A cached entry computed with more evaluations than the budget asked for is not read: the
    result never depends on what the cache holds."""
    exp = experiment("wing-rock")
    first = simulate_reference(exp)
    with pytest.raises(ReferenceBudgetError):
        simulate_reference(exp, max_evaluations=first.stats["nfev"] - 1)
    assert simulate_reference(exp, max_evaluations=first.stats["nfev"]).stats["cache"] == "read"


def test_own_law_is_never_cached(own_cache):
    exp = experiment("wing-rock")
    ref = simulate_reference(exp, law=exp.scenario.build_law())
    assert ref.stats["cache"] == "off" and ref.stats["rhs"] == "python"
    assert not own_cache.exists() or not list(own_cache.glob("*.npz"))


def test_warm_reference_needs_no_python_control(tmp_path):
    """Read from the cache, a reference imports neither python-control nor the solver (what keeps
    a warm ``run`` near the run without reference): two processes on one fresh cache folder."""
    code = (
        "import sys\n"
        "from ptac_cosim.config.experiment import experiment\n"
        "from ptac_cosim.engines.reference import simulate_reference\n"
        "ref = simulate_reference(experiment('wing-rock'))\n"
        "print(ref.stats['cache'], 'control' in sys.modules, ref.stats['nfev'])\n"
    )
    env = {**os.environ, "PTAC_COSIM_CACHE": str(tmp_path)}

    def run() -> list[str]:
        proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
        return proc.stdout.split()

    first, second = run(), run()
    assert first[:2] == ["stored", "True"]
    assert second == ["read", "False", first[2]]
