"""The comparison controllers: Hua et al.'s reduction, the linear baseline, ``ptac-cosim compare``.

* The reduction (spec form ``"hua"``) against a hand derivation for n = 2, written term by
  term as the paper's remark after [dVntau_mid] states it; and it is the Theorem 1 synthesis
  with the robust terms off (same α_i, Ψ when δ̂ = γ_δ = 0).
* With θ constant and b = 1 known, the reduction reaches the prescribed-time property on the
  time-invariant variant of Example 1.
* The linear baseline: exact linearisation, the design, the law u = −K x, the FMU variants.
* ``compare``: metrics on known signals, the table and figure, and bad input → exit 2.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from ptac_cosim.cli import main
from ptac_cosim.compare.baselines import DesignError, design_state_feedback, linearise
from ptac_cosim.compare.run import compare, controller_variant, parse_controllers
from ptac_cosim.config.errors import ScenarioError
from ptac_cosim.config.experiment import experiment
from ptac_cosim.config.settings import CHECKPOINT_FRACTIONS, checkpoint_label
from ptac_cosim.core.errors import ParameterError
from ptac_cosim.core.laws import law_from_module
from ptac_cosim.core.params import ControllerParams
from ptac_cosim.engines.reference import simulate_reference
from ptac_cosim.results.metrics import table_metrics
from ptac_cosim.synthesis import ControllerSpec, load_law_module

PHI = [["x1", "sin(x1)"], ["x1*x2", "x2**2"]]  # q = 2, φ_1 nonlinear in x1, φ_2 in (x1, x2)


def _points(rng, m=7):
    x = rng.normal(size=(2, m))
    th = rng.normal(size=(2, m))
    dh = np.abs(rng.normal(size=m))
    mu = np.vstack([rng.uniform(0.5, 5.0, m), rng.uniform(0.5, 25.0, m)])  # μ, μ̇
    eps = np.vstack([rng.uniform(0.05, 0.2, m), rng.normal(size=m)])
    return x, th, dh, mu, eps


def test_hua_reduction_matches_the_hand_derivation_n2_term_by_term():
    rng = np.random.default_rng(7)
    mod = load_law_module(ControllerSpec(form="hua", n=2, phi=PHI))
    k = np.array([2.5, 3.5])
    G = np.array([[1.3, 0.2], [0.2, 0.7]])
    x, th, dh, mu, eps = _points(rng)
    out = mod.evaluate(x, th, dh, mu, eps, k, G, 0.3)

    x1, x2 = x
    m, mdot = mu
    # step 1: z1 = x1, w1 = φ1, α1 = −k1 μ z1 − w1ᵀθ̂ (v_1 ≡ 0)
    w1 = np.array([x1, np.sin(x1)])
    z1 = x1
    a1 = -k[0] * m * z1 - np.sum(w1 * th, axis=0)
    # ∂α1/∂x1, ∂α1/∂θ̂, D_t α1 (α1 depends on t through μ only)
    da1_dx1 = -k[0] * m - (th[0] * 1.0 + th[1] * np.cos(x1))
    da1_dth = -w1
    dt_a1 = -k[0] * mdot * z1
    # step 2: z2 = x2 − α1, w2 = φ2 − ∂α1/∂x1 φ1, τ_θ,2 = w1 z1 + w2 z2
    z2 = x2 - a1
    w2 = np.array([x1 * x2, x2**2]) - da1_dx1 * w1
    tau2 = w1 * z1 + w2 * z2
    f_o2 = -da1_dx1 * x2 - dt_a1
    # the remark: ū = −k_n μ z_n − w_nᵀθ̂ − f_on + ∂α_{n−1}/∂θ̂ Γ τ_θ,n + Σ_{j=2}^{n−1}(…) − z_{n−1}
    ce = np.einsum("am,ab,bm->m", da1_dth, G, tau2)
    ubar = -k[1] * m * z2 - np.sum(w2 * th, axis=0) - f_o2 + ce - z1
    psi = z1 + np.sum(w2 * th, axis=0) + f_o2 - ce

    np.testing.assert_allclose(out["z"], [z1, z2], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(out["alpha"][0], a1, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(out["Psi"], psi, rtol=1e-11, atol=1e-11)
    np.testing.assert_allclose(out["ubar"], ubar, rtol=1e-11, atol=1e-11)
    np.testing.assert_allclose(out["gain"], k[1] * m, rtol=1e-14)
    np.testing.assert_allclose(out["theta_hat_dot"], G @ tau2, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(np.broadcast_to(out["delta_hat_dot"], dh.shape), 0.0)
    # v_i ≡ 0: δ̂ enters nowhere
    again = mod.evaluate(x, th, dh + 5.0, mu, eps, k, G, 0.3)
    np.testing.assert_array_equal(again["ubar"], out["ubar"])


def test_hua_is_theorem1_with_the_robust_terms_off():
    rng = np.random.default_rng(3)
    phi = [["x1"], ["x1*x2"], ["x3"]]
    robust = load_law_module(ControllerSpec(form="strict-feedback", n=3, phi=phi))
    hua = load_law_module(ControllerSpec(form="hua", n=3, phi=phi))
    m = 9
    x = rng.normal(size=(3, m))
    th = rng.normal(size=(1, m))
    mu = np.vstack([rng.uniform(0.5, 3.0, m), rng.uniform(0.5, 9.0, m), rng.uniform(1.0, 50.0, m)])
    eps = np.vstack([np.full(m, 50.0), np.zeros(m), np.zeros(m)])  # a large ε: damping ≠ cancellation
    k, G = np.array([4.0, 3.0, 4.0]), np.array([[0.5]])
    r = robust.evaluate(x, th, np.zeros(m), mu, eps, k, G, 0.0)
    h = hua.evaluate(x, th, np.zeros(m), mu, eps, k, G, 0.0)
    for name in ("z", "alpha", "Psi", "theta_hat_dot"):
        np.testing.assert_allclose(h[name], r[name], rtol=1e-12, atol=1e-12, err_msg=name)
    # the controls differ: nonlinear damping Ψ²/√(z²Ψ²+ε²) z vs certainty equivalence Ψ
    z3 = r["z"][2]
    np.testing.assert_allclose(h["ubar"], -k[2] * mu[0] * z3 - r["Psi"], rtol=1e-12, atol=1e-12)
    psi = r["Psi"]
    damping = psi**2 / np.sqrt(z3**2 * psi**2 + 50.0**2)
    np.testing.assert_allclose(r["ubar"], -(k[2] * mu[0] + damping) * z3, rtol=1e-12, atol=1e-12)
    assert np.max(np.abs(h["ubar"] - r["ubar"]) / np.abs(r["ubar"])) > 1e-3  # where |z Ψ| is not ≫ ε


def test_hua_law_needs_b_known():
    mod = load_law_module(ControllerSpec(form="hua", n=2, phi=PHI))
    params = ControllerParams(k=(3.0, 3.0), theta_hat0=(0.0, 0.0), gamma_rho=0.01)
    with pytest.raises(ParameterError, match="gamma_rho = 0.01: must be 0 for form 'hua'"):
        law_from_module(mod, params)
    law = law_from_module(mod, params.replace(gamma_rho=0.0, rho_hat0=0.5))
    out = law.evaluate(0.1, np.array([0.3, -0.2]), np.array([0.1, 0.2, 0.0, 0.5]))
    assert out.est_dot[-1] == 0.0 and out.est_dot[-2] == 0.0  # ρ̂ and δ̂ frozen
    assert out.u == pytest.approx(0.5 * out.ubar)


TIME_INVARIANT = [  # Example 1 with θ ≡ θ0 = 1 and b ≡ 1 (Hua et al.'s setting)
    ("plant.params.a_cos", 0.0),
    ("plant.params.a_sin", 0.0),
    ("plant.params.a_sgn", 0.0),
    ("plant.params.b_amp", 0.0),
    ("plant.params.b0", 1.0),
    ("compare.b_nominal", 1.0),
]


def test_hua_reaches_prescribed_time_on_time_invariant_example1():
    exp = controller_variant(experiment("benchmark", overrides=TIME_INVARIANT), "hua")
    scn = exp.scenario
    assert scn.form == "hua" and scn.params.rho_hat0 == 1.0 and scn.params.gamma_rho == 0.0
    assert scn.plant.b(0.3) == 1.0 and scn.plant.theta(0.3, np.array([0.2, 0.1, 0.4]))[0] == 1.0
    r = simulate_reference(exp)
    d, T = r.data, scn.params.T
    x = np.column_stack([d[f"x{i}"] for i in (1, 2, 3)])
    norm = np.linalg.norm(x, axis=1)
    end = int(np.flatnonzero(d["time"] <= T * (1 - scn.delta) * (1 + 1e-15))[-1])
    assert d["time"][end] == pytest.approx(T * (1 - scn.delta), rel=1e-12)
    assert norm[end] <= 1e-20 * norm[0]  # measured 1.1e-31 / 0.28
    assert np.all(np.isfinite(d["u"])) and abs(d["u"][end]) <= 1e-15 * np.max(np.abs(d["u"]))
    assert r.norm_at(T * (1 - 1e-6)) <= 1e-12 * norm[0]
    assert np.all(d["u"][d["time"] >= T] == 0.0)  # the non-stop implementation


# ---------------------------------------------------------------------------------------------- baseline
def test_linearisation_is_exact():
    spec = ControllerSpec(form="strict-feedback", n=3, phi=[["sin(x1)", "x1**2"], ["x2*x1", "0"], ["0", "x3"]])
    A, B = linearise(spec, [2.0, -1.5], 0.7)
    expected = np.array([[2.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, -1.5]])
    np.testing.assert_array_equal(A, expected)
    np.testing.assert_array_equal(B.ravel(), [0.0, 0.0, 0.7])
    with pytest.raises(ParameterError, match="q = 2"):
        linearise(spec, [1.0], 1.0)


def test_lqr_design_stabilises_and_rejects_uncontrollable():
    spec = ControllerSpec.from_dict({"form": "normal", "n": 2, "phi_n": ["x1", "x2"]})
    A, B = linearise(spec, [-26.6667, 0.67485], 2.0)
    d = design_state_feedback(A, B, Q=1.0, R=0.01)
    assert np.all(d.poles.real < 0)
    # the Riccati solution is optimal: K = R⁻¹BᵀS with AᵀS + SA − SBR⁻¹BᵀS + Q = 0
    import scipy.linalg

    S = scipy.linalg.solve_continuous_are(A, B, np.eye(2), np.array([[0.01]]))
    np.testing.assert_allclose(d.K, (B.T @ S / 0.01).ravel(), rtol=1e-8)
    placed = design_state_feedback(A, B, poles=[-3.0, -4.0])
    np.testing.assert_allclose(sorted(placed.poles.real), [-4.0, -3.0], rtol=1e-9)
    with pytest.raises(DesignError, match=r"not controllable \(rank .* = 0 < n = 2"):
        design_state_feedback(A, np.zeros((2, 1)))
    with pytest.raises(ParameterError, match="Re < 0"):
        design_state_feedback(A, B, poles=[1.0, -2.0])
    with pytest.raises(ParameterError, match="R = 0.0: must be > 0"):
        design_state_feedback(A, B, R=0.0)


def test_linear_law_is_minus_K_x_with_any_signs():
    mod = load_law_module(ControllerSpec.from_dict({"form": "linear", "n": 2, "phi_n": ["x1", "x2"]}))
    params = ControllerParams(k=(-0.4, 2.5), theta_hat0=(0.0, 0.0), gamma_rho=0.0, mode="asymptotic")
    law = law_from_module(mod, params)
    x = np.array([[0.3, -1.0], [0.2, 4.0]])
    out = law.evaluate(np.array([0.0, 7.0]), x, np.tile(params.initial_estimates[:, None], 2))
    np.testing.assert_allclose(out.u, -(-0.4 * x[0] + 2.5 * x[1]))
    assert np.all(out.est_dot == 0.0) and np.all(out.active)


# ---------------------------------------------------------------------------------------------- metrics
def test_metrics_on_known_signals():
    t = np.linspace(0.0, 3.0, 3001)
    x = np.column_stack([np.exp(-3 * t), np.zeros_like(t)])  # ‖x‖ = e^{−3t}
    u = np.ones_like(t)
    marks = [(checkpoint_label(f), 2.0 * f) for f in CHECKPOINT_FRACTIONS]  # T = 2

    def norms(x):
        return np.linalg.norm(x, axis=1)

    m = table_metrics(t, norms(x), u, marks, held=True, finished=True)
    assert m.at["0.5T"] == pytest.approx(math.exp(-3.0), rel=1e-5)
    assert m.final == pytest.approx(math.exp(-9.0), rel=1e-4)  # at t = 3 = T + 1 s
    assert m.settling_time == pytest.approx(math.log(1e3) / 3, abs=1e-5)
    assert m.u2 == pytest.approx(3.0) and m.max_u == 1.0 and not m.diverged
    growing = table_metrics(t, norms(x[::-1]), u, marks, held=False, finished=True)
    assert growing.diverged and math.isnan(growing.settling_time)
    stopped = table_metrics(t[:10], norms(x[:10]), u[:10], marks, held=True, finished=False)
    assert stopped.diverged and math.isnan(stopped.at["0.9T"])


# ---------------------------------------------------------------------------------------------- compare
def run_cli(capsys, *args):
    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize(
    "args, needle",
    [
        (["wing-rock", "--controllers", "ptac,pid"], "unknown controller 'pid' (known: ptac, hua, lqr, asymptotic)"),
        (["wing-rock", "--controllers", "lqr,lqr"], "'lqr' given twice"),
        (["wing-rock", "--controllers", "lqr", "--set", "compare.b_nominal=0"], "is not controllable (rank"),
        (["benchmark", "--controllers", "lqr", "--set", "compare.lqr.R=-1"], "compare.lqr.R = -1: must be > 0"),
        (["wing-rock", "--controllers", "hua", "--set", "compare.b_nominal=0"], "b_nominal = 0.0: must be non-zero"),
        (["wing-rock", "--set", "compare.gain=3"], "[compare]: unknown key 'gain'"),
    ],
)
def test_compare_bad_input_is_one_line_exit_2(capsys, tmp_path, args, needle):
    code, out, err = run_cli(capsys, "compare", *args, "--out", str(tmp_path), "--reference")
    assert code == 2, (out, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("ptac-cosim: error: "), err
    assert needle in lines[0]
    assert not list(tmp_path.iterdir())  # nothing ran


def test_parse_controllers():
    assert parse_controllers(" hua, ptac ") == ["hua", "ptac"]
    with pytest.raises(ScenarioError):
        parse_controllers(",")


def test_compare_reference_table_and_figure(capsys, tmp_path):
    code, out, err = run_cli(
        capsys, "compare", "wing-rock", "--reference", "--controllers", "ptac,lqr", "--out", str(tmp_path)
    )
    assert code == 0, err
    rows = {line.split()[0]: line.split() for line in out.splitlines() if line.startswith(("  ptac", "  lqr "))}
    assert set(rows) == {"ptac", "lqr"}
    ptac, lqr = (list(map(float, rows[c][1:8])) for c in ("ptac", "lqr"))
    assert ptac[4] < 1e-12 * 0.2 < lqr[4]  # ‖x(T(1−1e-6))‖: prescribed time vs exponential decay
    assert "lqr: lqr gain K = " in out
    for name in ("wing-rock_compare_reference.png", "wing-rock_compare_reference.csv", "wing-rock_lqr_reference.csv"):
        assert (tmp_path / name).stat().st_size > 0
    table = (tmp_path / "wing-rock_compare_reference.csv").read_text().splitlines()
    assert table[0].startswith("controller,norm_x_0.5T") and len(table) == 3


def test_compare_cosim_all_four_with_fmu_variants(tmp_path):
    from fmpy.validation import validate_fmu

    fmus = tmp_path / "fmus"
    result = compare("wing-rock", fmu_dir=fmus)
    assert [r.controller for r in result.runs] == ["ptac", "hua", "lqr", "asymptotic"]
    assert all(r.status == "finished" and not r.metrics.diverged for r in result.runs)
    by = {r.controller: r.metrics for r in result.runs}
    x0 = by["ptac"].x0
    assert by["ptac"].at["T(1-1e-6)"] <= 1e-12 * x0 and by["hua"].at["T(1-1e-6)"] <= 1e-6 * x0
    assert by["lqr"].at["T(1-1e-6)"] > 1e-2 * x0 and by["asymptotic"].at["T(1-1e-6)"] > 1e-3 * x0
    assert by["ptac"].final <= 1e-20 * x0  # at T + 1 s: u = 0 after T, from a state ~1e-26
    for model in ("WingRockController", "WingRockHuaController", "WingRockLinearController", "WingRock"):
        assert validate_fmu(str(fmus / f"{model}.fmu")) == [], model
    # each run's FMU really carries its own law: the co-simulated max|u| is the reference's
    ref = compare("wing-rock", ["hua", "lqr"], reference=True)
    for r in ref.runs:
        assert by[r.controller].max_u == pytest.approx(r.metrics.max_u, rel=0.05), r.controller
    paths = result.write(tmp_path / "out")
    assert (tmp_path / "out" / "wing-rock_compare.png") in paths
