"""Theorem 1 synthesis: hand derivations, derivative checks, the Lyapunov self-check, codegen
and the on-disk cache."""

from __future__ import annotations

import ast
import json
import math
import subprocess
import sys
import textwrap
import types
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from ptac_cosim.core.errors import ParameterError
from ptac_cosim.synthesis import ControllerSpec, law_module_path, load_law_module, synthesize
from ptac_cosim.synthesis import cache as cache_module
from ptac_cosim.synthesis.codegen import emit_module

OUTPUT_KEYS = ("z", "alpha", "Psi", "gain", "ubar", "theta_hat_dot", "delta_hat_dot", "w")


@pytest.fixture(scope="module")
def cache_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("laws")


def strict(*phi: tuple[str, ...]) -> ControllerSpec:
    return ControllerSpec("strict-feedback", len(phi), tuple(phi))


def nonlinear_phi(n: int, q: int) -> tuple[tuple[str, ...], ...]:
    rows = [(f"sin(x1)*x{i}", f"x{i}**2") for i in range(1, n + 1)]
    return tuple(row[:q] for row in rows)


def benchmark_phi(n: int) -> tuple[tuple[str, ...], ...]:
    """The paper's Example 1 regressors: φ1 = x1, φ_i = 0 for i > 1."""
    return (("x1",),) + (("0",),) * (n - 1)


def mu_eps(t: float, n: int, T: float = 1.0, eps0: float = 0.3, rate: float = 0.7):
    """[μ^(j)] for μ = 1/(T − t) and [ε^(j)] for ε = ε0 e^(−rate t), j = 0..n."""
    mu = np.array([math.factorial(j) / (T - t) ** (j + 1) for j in range(n + 1)])
    eps = np.array([eps0 * (-rate) ** j * math.exp(-rate * t) for j in range(n + 1)])
    return mu, eps


# --- hand derivation, n = 2 ---------------------------------------------------------------


def hand_law_n2(x, th, dh, mu, eps, k, G, gd, phi1, dphi1, phi2):
    """SPEC's Theorem 1 for n = 2, written out by hand (phi1, dphi1 = dφ1/dx1, phi2 callables)."""
    x1, x2 = x
    w1 = phi1(x1)  # (q, ...)
    dw1 = dphi1(x1)
    s1 = np.sum(w1 * w1, axis=0)
    ds1 = np.sum(2 * w1 * dw1, axis=0)
    z1 = x1
    r1 = z1**2 * s1  # N1 = sqrt(r1 + ε²)
    dr1 = 2 * x1 * s1 + x1**2 * ds1
    n1 = np.sqrt(r1 + eps[0] ** 2)
    p1 = z1 * s1  # α1's damping term is δ̂ p1 / N1
    dp1 = s1 + x1 * ds1
    alpha1 = -k[0] * mu[0] * z1 - np.sum(w1 * th, axis=0) - dh * p1 / n1
    da_dx1 = -k[0] * mu[0] - np.sum(dw1 * th, axis=0) - dh * (dp1 / n1 - p1 * dr1 / (2 * n1**3))
    da_dth = -w1
    da_ddh = -p1 / n1
    dt_alpha1 = -k[0] * z1 * mu[1] + dh * p1 * eps[0] / n1**3 * eps[1]
    z2 = x2 - alpha1
    w2 = phi2(x1, x2) - da_dx1 * w1
    s2 = np.sum(w2 * w2, axis=0)
    n2 = np.sqrt(z2**2 * s2 + eps[0] ** 2)
    tau_th = w1 * z1 + w2 * z2
    tau_de = z1**2 * s1 / n1 + z2**2 * s2 / n2
    g_tau = np.einsum("ab,b...->a...", G, tau_th)
    psi = z1 + np.sum(w2 * th, axis=0) - da_dx1 * x2 - dt_alpha1 - np.sum(da_dth * g_tau, axis=0) - gd * da_ddh * tau_de
    gain = k[1] * mu[0] + dh * s2 / n2 + psi**2 / np.sqrt(z2**2 * psi**2 + eps[0] ** 2)
    return {
        "z": np.stack([z1, z2]),
        "alpha": alpha1[None],
        "Psi": psi,
        "gain": gain,
        "ubar": -gain * z2,
        "theta_hat_dot": g_tau,
        "delta_hat_dot": gd * tau_de,
        "w": np.stack([w1, w2]),
    }


HAND_CASES = {
    "q1-phi2-zero": (
        strict(("x1",), ("0",)),
        lambda x1: np.stack([x1]),
        lambda x1: np.stack([np.ones_like(x1)]),
        lambda x1, x2: np.stack([np.zeros_like(x1)]),
    ),
    "q1-phi2-x1x2": (
        strict(("x1",), ("x1*x2",)),
        lambda x1: np.stack([x1]),
        lambda x1: np.stack([np.ones_like(x1)]),
        lambda x1, x2: np.stack([x1 * x2]),
    ),
    "q2-phi2-x2": (
        strict(("x1", "x1**2"), ("0", "x2")),
        lambda x1: np.stack([x1, x1**2]),
        lambda x1: np.stack([np.ones_like(x1), 2 * x1]),
        lambda x1, x2: np.stack([np.zeros_like(x1), x2]),
    ),
}


@pytest.mark.parametrize("case", sorted(HAND_CASES))
def test_n2_matches_hand_derivation(case: str, cache_dir: Path) -> None:
    spec, phi1, dphi1, phi2 = HAND_CASES[case]
    law = load_law_module(spec, cache_dir)
    rng = np.random.default_rng(1)
    m, q = 64, spec.q
    x = rng.normal(0, 0.8, (2, m))
    th = rng.normal(0, 1, (q, m))
    dh = rng.uniform(0, 2, m)
    mu = rng.uniform(0.5, 5, (3, m))
    eps = rng.uniform(-1, 1, (3, m))
    eps[0] = rng.uniform(0.05, 1, m)
    k = np.array([3.5, 2.5])
    G = rng.normal(0, 1, (q, q)) + 2 * np.eye(q)  # deliberately not symmetric: checks G[a][b]
    gd = 0.37
    got = law.evaluate(x, th, dh, mu, eps, k, G, gd)
    want = hand_law_n2(x, th, dh, mu, eps, k, G, gd, phi1, dphi1, phi2)
    for key in OUTPUT_KEYS:
        assert got[key].shape == want[key].shape, key
        np.testing.assert_allclose(got[key], want[key], rtol=1e-10, atol=1e-12, err_msg=key)


def test_n1_closed_form(cache_dir: Path) -> None:
    law = load_law_module(strict(("sin(x1)", "x1**3")), cache_dir)
    x1, th, dh, mu0, eps0, k1, gd = 0.7, np.array([0.3, -1.2]), 0.8, 2.0, 0.2, 4.0, 0.5
    G = np.array([[1.0, 0.2], [0.1, 2.0]])
    out = law.evaluate([x1], th, dh, [mu0, 5.0], [eps0, -0.1], [k1], G, gd)
    w1 = np.array([np.sin(x1), x1**3])
    s1 = w1 @ w1
    n1 = np.sqrt(x1**2 * s1 + eps0**2)
    psi = w1 @ th
    ubar = -(k1 * mu0 + dh * s1 / n1 + psi**2 / np.sqrt(x1**2 * psi**2 + eps0**2)) * x1
    assert law.MU_ORDER == 0
    assert out["alpha"].shape == (0,)
    np.testing.assert_allclose(out["Psi"], psi, rtol=1e-13)
    np.testing.assert_allclose(out["ubar"], ubar, rtol=1e-13)
    np.testing.assert_allclose(out["theta_hat_dot"], G @ w1 * x1, rtol=1e-13)
    np.testing.assert_allclose(out["delta_hat_dot"], gd * x1**2 * s1 / n1, rtol=1e-13)


def direct_sympy_law(phi_texts: tuple[tuple[str, ...], ...]) -> Callable[..., dict]:
    """SPEC's Theorem 1 transcribed literally, α_i as whole sympy expressions and sympy.diff.

    Independent of the SSA graph and of its Ψ_i factoring; only feasible for small n.
    """
    import sympy as sp

    from ptac_cosim.synthesis import parse_expression
    from ptac_cosim.synthesis.expressions import state_symbol

    n, q = len(phi_texts), len(phi_texts[0])
    x = [state_symbol(i) for i in range(1, n + 1)]
    th = [sp.Symbol(f"th{a}", real=True) for a in range(q)]
    dh, gd = sp.symbols("dh gd", real=True)
    mu = [sp.Symbol(f"mu{j}", real=True) for j in range(n + 1)]
    eps = [sp.Symbol(f"eps{j}", real=True) for j in range(n + 1)]
    k = [sp.Symbol(f"k{i}", real=True) for i in range(n)]
    G = sp.Matrix(q, q, lambda a, b: sp.Symbol(f"G{a}{b}", real=True))
    phi = [sp.Matrix([parse_expression(t, n) for t in row]) for row in phi_texts]
    th_v = sp.Matrix(th)

    def d_t(f):
        return sum(sp.diff(f, mu[j]) * mu[j + 1] + sp.diff(f, eps[j]) * eps[j + 1] for j in range(n))

    def grad_th(f):
        return sp.Matrix([[sp.diff(f, t) for t in th]])

    alpha, z, w = [sp.Integer(0)], [], []
    tau_th, tau_de = sp.zeros(q, 1), sp.Integer(0)
    for i in range(1, n + 1):
        prev = alpha[-1]
        z_i = x[i - 1] - prev
        w_i = phi[i - 1] - sum((sp.diff(prev, x[j]) * phi[j] for j in range(i - 1)), sp.zeros(q, 1))
        s_i = (w_i.T * w_i)[0]
        n_i = sp.sqrt(z_i**2 * s_i + eps[0] ** 2)
        tau_th = tau_th + w_i * z_i
        tau_de = tau_de + z_i**2 * s_i / n_i
        z.append(z_i)
        w.append(w_i)
        common = -(w_i.T * th_v)[0]
        if i >= 2:
            common += (
                gd * (z_i * s_i / n_i) * sum((sp.diff(alpha[j - 1], dh) * z[j - 1] for j in range(2, i)), sp.Integer(0))
                + gd * sp.diff(prev, dh) * tau_de
                + sum(sp.diff(prev, x[j]) * x[j + 1] for j in range(i - 1))
                - z[i - 2]
                + sum(
                    (z[j - 1] * (grad_th(alpha[j - 1]) * G * w_i)[0] for j in range(2, i)),
                    sp.Integer(0),
                )
                + (grad_th(prev) * G * tau_th)[0]
                + d_t(prev)
            )
        if i < n:
            alpha.append(-k[i - 1] * mu[0] * z_i - dh * z_i * s_i / n_i + common)
    psi = -common  # Ψ = z_{n−1} + w_nᵀθ̂ + f_on − Ψ_θ − Ψ_δ is exactly minus that bracket
    gain = k[n - 1] * mu[0] + dh * s_i / n_i + psi**2 / sp.sqrt(z[-1] ** 2 * psi**2 + eps[0] ** 2)
    outputs = [*z, *alpha[1:], psi, gain, *(G * tau_th), gd * tau_de]
    outputs = [sp.sympify(o).replace(sp.DiracDelta, lambda *_: 0) for o in outputs]  # d sign = 0
    args = [*x, *th, dh, *mu, *eps, *k, *G, gd]
    f = sp.lambdify(args, outputs, modules="numpy", cse=True)

    def evaluate(xv, thv, dhv, muv, epsv, kv, Gv, gdv):
        values = f(*xv, *thv, dhv, *muv, *epsv, *kv, *np.ravel(Gv), gdv)
        return {
            "z": np.array(values[:n]),
            "alpha": np.array(values[n : 2 * n - 1]),
            "Psi": values[2 * n - 1],
            "gain": values[2 * n],
            "theta_hat_dot": np.array(values[2 * n + 1 : 2 * n + 1 + q]),
            "delta_hat_dot": values[-1],
        }

    return evaluate


@pytest.mark.parametrize("phi", [benchmark_phi(3), nonlinear_phi(3, 1), nonlinear_phi(3, 2)])
def test_n3_matches_direct_sympy_transcription(phi, cache_dir: Path) -> None:
    law = load_law_module(strict(*phi), cache_dir)
    direct = direct_sympy_law(phi)
    rng = np.random.default_rng(3)
    n, q = 3, len(phi[0])
    for _ in range(10):
        x, th, dh, t, k, G, gd = _point(rng, n, q)
        G = G + 0.3 * np.triu(np.ones((q, q)), 1)  # not symmetric: checks the G[a][b] order
        mu, eps = mu_eps(t, n)
        got = law.evaluate(x, th, dh, mu, eps, k, G, gd)
        want = direct(x, th, dh, mu, eps, k, G, gd)
        for key, value in want.items():
            np.testing.assert_allclose(got[key], value, rtol=1e-9, atol=1e-9, err_msg=key)


FUNCTION_CASES = [
    "tan(x1)",
    "exp(x1)",
    "log(1 + x1**2)",
    "tanh(x1)",
    "abs(x1)*x1",
    "sign(x1)*x1",
    "sqrt(1 + x1**2)",
    "1/(1 + x1**2)",
    "x1**(-0.5) * x1",
    "2**x1",
    "x1**3 * cos(x1)",
]


@pytest.mark.parametrize("f", FUNCTION_CASES)
def test_derivative_rules_of_every_function_match_sympy(f: str, cache_dir: Path) -> None:
    """Each whitelisted function and power differentiated by the graph's own rules (n = 2)."""
    phi = ((f,), (f"x2*({f})",))
    law = load_law_module(strict(*phi), cache_dir)
    direct = direct_sympy_law(phi)
    rng = np.random.default_rng(5)
    for _ in range(5):
        x, th, dh, t, k, G, gd = _point(rng, 2, 1)
        x[0] = abs(x[0]) + 0.1  # x1 > 0 keeps x1**(-0.5) real
        mu, eps = mu_eps(t, 2)
        got = law.evaluate(x, th, dh, mu, eps, k, G, gd)
        for key, value in direct(x, th, dh, mu, eps, k, G, gd).items():
            np.testing.assert_allclose(got[key], value, rtol=1e-10, atol=1e-12, err_msg=f"{f}: {key}")


# --- independent derivative checks ----------------------------------------------------------


def _point(rng: np.random.Generator, n: int, q: int, scale: float = 1.0):
    x = rng.normal(0, 0.5 * scale, n)
    th = rng.normal(0, scale, q)
    dh = rng.uniform(0, 1.5 * scale)
    t = rng.uniform(0, 0.6)
    k = np.array([n - i + 1.5 + rng.uniform(0, 2) for i in range(1, n + 1)])
    a = rng.normal(0, 0.4, (q, q))
    G = a @ a.T + 0.5 * np.eye(q)
    return x, th, dh, t, k, G, rng.uniform(0.05, 1.0)


@pytest.mark.parametrize("q", [1, 2])
def test_w_matches_finite_differences_of_alpha(q: int, cache_dir: Path) -> None:
    """w_i = φ_i − Σ_j ∂α_{i−1}/∂x_j φ_j with the partials from central differences."""
    n = 3
    law = load_law_module(strict(*nonlinear_phi(n, q)), cache_dir)
    rng = np.random.default_rng(7)
    for _ in range(5):
        x, th, dh, t, k, G, gd = _point(rng, n, q)
        mu, eps = mu_eps(t, n)
        out = law.evaluate(x, th, dh, mu, eps, k, G, gd)
        phi = law.regressors(x)
        h = 1e-5
        for i in range(1, n):  # w_{i+1} uses α_i
            w_fd = phi[i].copy()
            for j in range(i):
                e = np.zeros(n)
                e[j] = h
                plus = law.evaluate(x + e, th, dh, mu, eps, k, G, gd)["alpha"][i - 1]
                minus = law.evaluate(x - e, th, dh, mu, eps, k, G, gd)["alpha"][i - 1]
                w_fd -= (plus - minus) / (2 * h) * phi[j]
            np.testing.assert_allclose(out["w"][i], w_fd, rtol=1e-6, atol=1e-7)


def _lyapunov_slack(law: types.ModuleType, rng: np.random.Generator, n: int, q: int) -> float | None:
    """(bound − dV/dt) / scale at a random state (must be >= 0), dV/dt from the closed loop.

    V = ½Σz_i² + ½(ℓ−θ̂)ᵀΓ⁻¹(ℓ−θ̂) + ℓ_b/(2γ_ρ)(1/ℓ_b − ρ̂)² + (δ_θ−δ̂)²/(2γ_δ),
    bound = −μ Σ k_i z_i² + (n δ_θ + 1) ε (SPEC, Theorem 1 self-check). The total time
    derivative of α_{i−1} (through x, θ̂, δ̂ and t) comes from central differences of the
    generated α in every argument, so no generated derivative is trusted. Returns None at
    states where the terms that must cancel exceed 1e8 (there float64 differences of α
    cannot resolve the bound).
    """
    x, th, dh, t, k, G, gd = _point(rng, n, q, scale=0.3)
    ell = rng.normal(0, 1, q)
    delta_theta = rng.uniform(0.1, 1.0)
    direction = rng.normal(size=q)
    theta = ell + delta_theta * rng.uniform() * direction / np.linalg.norm(direction)
    b = ell_b = 1.2  # Δ_b = b − ℓ_b = 0: its −ρ̂Δ_b K z_n² ≤ 0 would mask other terms
    rho = rng.uniform(0.5, 2.0)

    def law_at(x, th, dh, t):
        mu, eps = mu_eps(t, n)
        return law.evaluate(x, th, dh, mu, eps, k, G, gd)

    def split(s):
        return s[:n], s[n : n + q], s[n + q], s[n + q + 1]

    out = law_at(x, th, dh, t)
    phi = law.regressors(x)
    u = rho * out["ubar"]
    xdot = phi @ theta + np.append(x[1:], 0.0)
    xdot[-1] += b * u
    thdot, dhdot = out["theta_hat_dot"], out["delta_hat_dot"]
    state = np.concatenate([x, th, [dh, t]])
    rate = np.concatenate([xdot, thdot, [dhdot, 1.0]])
    alpha_dot = np.zeros(n - 1)
    for j in range(state.size):  # α̇ = Σ_j ∂α/∂s_j ṡ_j, each partial by a 5-point stencil
        h = 1e-4 * max(1.0, abs(state[j]))
        e = np.zeros(state.size)
        e[j] = h
        f = {m: law_at(*split(state + m * e))["alpha"] for m in (-2, -1, 1, 2)}
        partial = (f[-2] - 8 * f[-1] + 8 * f[1] - f[2]) / (12 * h)
        alpha_dot += partial * rate[j]
    alpha_dot = np.append(0.0, alpha_dot)
    z = out["z"]
    zdot = xdot - alpha_dot
    rhodot = -z[-1] * out["ubar"]  # γ_ρ = 1 (it cancels), sgn b = +1
    vdot = (
        z @ zdot
        - (ell - th) @ np.linalg.solve(G, thdot)
        - (delta_theta - dh) * dhdot / gd
        - ell_b * (1 / ell_b - rho) * rhodot
    )
    mu, eps = mu_eps(t, n)
    bound = -mu[0] * np.sum(k * z**2) + (n * delta_theta + 1) * eps[0]
    scale = 1.0 + np.sum(np.abs(z * zdot))  # the size of the terms that must cancel
    return float((bound - vdot) / scale) if scale < 1e8 else None


LYAPUNOV_CASES = [
    ("benchmark", benchmark_phi(2)),
    ("benchmark", benchmark_phi(3)),
    ("benchmark", benchmark_phi(4)),
    *(("nonlinear", nonlinear_phi(n, q)) for n in (2, 3, 4) for q in (1, 2)),
]


@pytest.mark.parametrize(
    "phi", [phi for _, phi in LYAPUNOV_CASES], ids=[f"{k}-n{len(p)}-q{len(p[0])}" for k, p in LYAPUNOV_CASES]
)
def test_lyapunov_self_check(phi: tuple[tuple[str, ...], ...], cache_dir: Path) -> None:
    """dV/dt ≤ −μΣk_i z_i² + (nδ_θ + 1)ε at random states: catches any sign or index error."""
    n, q = len(phi), len(phi[0])
    law = load_law_module(strict(*phi), cache_dir)
    rng = np.random.default_rng(11 + n + q)
    slacks: list[float] = []
    for _ in range(150):
        slack = _lyapunov_slack(law, rng, n, q)
        if slack is not None:
            slacks.append(slack)
        if len(slacks) == 30:
            break
    assert len(slacks) == 30, f"only {len(slacks)} well-conditioned states"
    assert min(slacks) > -1e-9, f"Lyapunov bound violated: min relative slack {min(slacks)}"


# --- shapes, vectorisation, numpy-only import -----------------------------------------------

SIZES = [(n, q) for n in range(1, 5) for q in (1, 2)]


def _inputs(rng: np.random.Generator, n: int, q: int, trailing: tuple[int, ...]):
    mu, eps = mu_eps(0.3, n)
    return (
        rng.normal(0, 0.5, (n, *trailing)),
        rng.normal(0, 1, (q, *trailing)),
        rng.uniform(0, 1, trailing),
        np.broadcast_to(mu.reshape(-1, *[1] * len(trailing)), (n + 1, *trailing)),
        np.broadcast_to(eps.reshape(-1, *[1] * len(trailing)), (n + 1, *trailing)),
        np.arange(n, 0, -1) + 1.5,
        np.eye(q) + 0.1,
        0.2,
    )


@pytest.mark.parametrize(("n", "q"), SIZES)
def test_vectorised_equals_pointwise(n: int, q: int, cache_dir: Path) -> None:
    law = load_law_module(strict(*nonlinear_phi(n, q)), cache_dir)
    assert (law.N, law.Q, law.FORM) == (n, q, "strict-feedback")
    assert law.MU_ORDER == max(n - 1, 0)
    rng = np.random.default_rng(n * 10 + q)
    x, th, dh, mu, eps, k, G, gd = _inputs(rng, n, q, (2, 3))
    batch = law.evaluate(x, th, dh, mu, eps, k, G, gd)
    expected_shapes = {
        "z": (n, 2, 3),
        "alpha": (n - 1, 2, 3),
        "Psi": (2, 3),
        "gain": (2, 3),
        "ubar": (2, 3),
        "theta_hat_dot": (q, 2, 3),
        "delta_hat_dot": (2, 3),
        "w": (n, q, 2, 3),
    }
    for key, shape in expected_shapes.items():
        assert batch[key].shape == shape, key
        assert np.all(np.isfinite(batch[key])), key
    assert np.all(batch["gain"] > 0), "K > 0 [K]"
    for a in range(2):
        for c in range(3):
            point = law.evaluate(x[:, a, c], th[:, a, c], dh[a, c], mu[:, a, c], eps[:, a, c], k, G, gd)
            for key in OUTPUT_KEYS:
                np.testing.assert_allclose(batch[key][..., a, c], point[key], rtol=1e-12, err_msg=key)
    assert law.regressors(x).shape == (n, q, 2, 3)


def test_generated_code_imports_only_numpy_and_runs_without_sympy(cache_dir: Path) -> None:
    paths = [str(law_module_path(strict(*nonlinear_phi(n, q)), cache_dir)) for n, q in SIZES]
    for path in paths:
        tree = ast.parse(Path(path).read_text())
        imports = [a.name for node in ast.walk(tree) if isinstance(node, ast.Import) for a in node.names]
        assert imports == ["math", "numpy"], (path, imports)  # the standard library math and numpy only
        assert not any(isinstance(node, ast.ImportFrom) for node in ast.walk(tree)), path
    script = textwrap.dedent(
        """
        import importlib.util, json, sys
        sys.modules["sympy"] = None  # any sympy import now fails
        import numpy as np
        report = []
        for path in json.loads(sys.argv[1]):
            spec = importlib.util.spec_from_file_location("law_under_test", path)
            law = importlib.util.module_from_spec(spec)
            spec.loader.exec_module(law)
            n, q = law.N, law.Q
            out = law.evaluate(np.full(n, 0.3), np.full(q, 0.5), 0.2, np.arange(1.0, n + 2),
                               np.r_[0.1, np.zeros(n)], np.full(n, 3.0), np.eye(q), 0.1)
            report.append({key: [list(np.shape(v)), bool(np.all(np.isfinite(v)))]
                           for key, v in out.items()})
        print(json.dumps(report))
        """
    )
    result = subprocess.run(
        [sys.executable, "-c", script, json.dumps(paths)], capture_output=True, text=True, check=True
    )
    report = json.loads(result.stdout)
    for (n, q), outputs in zip(SIZES, report, strict=True):
        assert outputs["w"] == [[n, q], True]
        assert outputs["alpha"] == [[n - 1], True]
        assert outputs["ubar"] == [[], True]
        assert all(finite for _, finite in outputs.values()), outputs


def test_package_import_and_spec_stay_sympy_free() -> None:
    script = (
        "import sys\n"
        "import ptac_cosim.synthesis as s\n"
        "spec = s.ControllerSpec.from_dict({'form': 'normal', 'n': 2, 'phi_n': ['x1', 'x2']})\n"
        "spec.spec_hash()\n"
        "s.ControllerSpec('strict-feedback', 2, (('sin(x1)',), ('x1*x2',)))\n"
        "print('sympy' in sys.modules)\n"
    )
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True)
    assert result.stdout.strip() == "False"


def test_bad_argument_shapes_raise(cache_dir: Path) -> None:
    law = load_law_module(strict(("x1",), ("0",), ("0",)), cache_dir)
    good = dict(
        x=np.zeros(3),
        theta_hat=[0.0],
        delta_hat=0.0,
        mu=np.ones(3),
        eps=[0.1, 0, 0],
        k=[1.0, 2.0, 3.0],
        Gamma=[[1.0]],
        gamma_delta=0.1,
    )
    law.evaluate(**good)
    for key, bad in [("x", np.zeros(2)), ("mu", np.ones(2)), ("k", [1.0]), ("Gamma", [1.0])]:
        with pytest.raises(ValueError, match=key):
            law.evaluate(**{**good, key: bad})


def test_synthesis_size_stays_small_for_n4_q2() -> None:
    """Forward mode over the SSA graph keeps n = 4, q = 2 to a few thousand assignments."""
    source, stats = emit_module(strict(*nonlinear_phi(4, 2)))
    assert 0 < stats.assignments < 10_000, stats.summary()
    assert f"N_ASSIGNMENTS = {stats.assignments}" in source
    assert stats.source_bytes == len(source.encode()) and stats.seconds < 30
    lines: list[str] = []
    assert synthesize(strict(*nonlinear_phi(4, 2)), verbose=lines.append) == source
    assert len(lines) == 1 and f"{stats.assignments} assignments" in lines[0]


# --- normal form, spec validation and hashing -----------------------------------------------


def test_normal_form_module_has_regressors_only(cache_dir: Path) -> None:
    spec = ControllerSpec.from_dict({"form": "normal", "n": 2, "phi_n": ["x1", "x2"]})
    assert spec.phi == (("0", "0"), ("x1", "x2"))
    law = load_law_module(spec, cache_dir)
    assert law.FORM == "normal" and (law.N, law.Q) == (2, 2)
    assert not hasattr(law, "evaluate")
    x = np.array([[0.2, -1.0], [3.0, 0.5]])
    np.testing.assert_array_equal(law.regressors(x), [[[0, 0], [0, 0]], [x[0], x[1]]])


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"form": "triangular", "n": 1, "phi": (("x1",),)}, "form"),
        ({"form": "normal", "n": 0, "phi": ()}, "n"),
        ({"form": "normal", "n": 1.0, "phi": (("x1",),)}, "n"),
        ({"form": "normal", "n": 2, "phi": (("x1",),)}, "phi"),
        ({"form": "normal", "n": 1, "phi": ((),)}, "phi[0]"),
        ({"form": "normal", "n": 2, "phi": (("0",), ("x1", "x2"))}, "phi[1]"),
        ({"form": "normal", "n": 1, "phi": ((1,),)}, "phi[0][0]"),
        ({"form": "normal", "n": 2, "phi": (("x1",), ("x2",))}, "phi[0][0]"),
        ({"form": "normal", "n": 1, "phi": (("x1",),), "name": ""}, "name"),
    ],
)
def test_spec_validation_names_the_field(kwargs: dict, name: str) -> None:
    with pytest.raises(ParameterError) as info:
        ControllerSpec(**kwargs)
    assert info.value.name == name, str(info.value)


def test_from_dict_round_trip_and_rejections() -> None:
    spec = ControllerSpec.from_dict({"form": "strict-feedback", "n": 2, "phi": [["x1"], ["0"]]})
    assert spec.phi == (("x1",), ("0",)) and spec.q == 1
    assert ControllerSpec.from_dict(spec.to_dict()) == spec
    # phi_n is a shorthand for every form (phi_1..phi_{n-1} = 0), e.g. the comparison controllers'
    for form in ("strict-feedback", "hua", "linear"):
        short = ControllerSpec.from_dict({"form": form, "n": 2, "phi_n": ["x1"]})
        assert short.phi == (("0",), ("x1",)) and short.form == form
    for bad, name in [
        ({"form": "normal", "n": 2, "phi_n": ["x1"], "extra": 1}, "spec"),
        ({"form": "normal", "n": 2}, "phi"),
        ({"form": "pid", "n": 2, "phi_n": ["x1"]}, "form"),
        ({"form": "normal", "n": 2, "phi_n": ["x1"], "phi": [["0"], ["x1"]]}, "phi_n"),
        ({"n": 2, "phi_n": ["x1"]}, "form"),
    ]:
        with pytest.raises(ParameterError) as info:
            ControllerSpec.from_dict(bad)
        assert info.value.name == name, (bad, str(info.value))


def test_spec_hash_is_canonical() -> None:
    a = strict(("x1",), ("x1*x2",))
    assert a.spec_hash() == strict(("x1",), ("x1 *  x2  # comment",)).spec_hash()
    assert strict(("x1",), ("x1 * ( x2 )",)).canonical_phi[1] == ("x1*(x2)",)
    assert strict(("x1 - -x1",), ("x1 ** -x2",)).canonical_phi == (("x1--x1",), ("x1**-x2",))
    assert a.spec_hash() == ControllerSpec("strict-feedback", 2, a.phi, name="other").spec_hash()
    assert a.spec_hash() != strict(("x1",), ("x2*x1",)).spec_hash()
    assert a.spec_hash() != ControllerSpec("normal", 2, (("0",), ("x1*x2",))).spec_hash()
    assert len(a.spec_hash()) == 64 and int(a.spec_hash(), 16) >= 0


# --- cache ----------------------------------------------------------------------------------


def _forbid_synthesis(monkeypatch: pytest.MonkeyPatch) -> None:
    def boom(*args: object, **kwargs: object) -> str:
        raise AssertionError("synthesis ran again although the law was cached")

    monkeypatch.setattr(cache_module, "synthesize", boom)


def test_cache_reuses_file_and_module(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    spec = strict(("x1",), ("x1**2",))
    calls: list[str] = []
    path = law_module_path(spec, tmp_path, verbose=calls.append)
    assert path == tmp_path / f"ptac_law_{spec.spec_hash()[:16]}.py"
    assert len(calls) == 1
    mtime = path.stat().st_mtime_ns
    module = load_law_module(spec, tmp_path)
    _forbid_synthesis(monkeypatch)
    assert law_module_path(spec, tmp_path) == path
    assert load_law_module(spec, tmp_path) is module
    del sys.modules[module.__name__]
    fresh = load_law_module(spec, tmp_path)  # re-imported from the file, not re-synthesised
    assert fresh is not module and fresh.SPEC_HASH == spec.spec_hash()
    assert path.stat().st_mtime_ns == mtime
    assert sorted(p.name for p in tmp_path.iterdir()) == [path.name]


def test_cache_distinguishes_specs_and_replaces_stale_files(tmp_path: Path) -> None:
    a, b = strict(("x1",), ("0",)), strict(("x1",), ("x2",))
    pa, pb = law_module_path(a, tmp_path), law_module_path(b, tmp_path)
    assert pa != pb and a.spec_hash() != b.spec_hash()
    ma, mb = load_law_module(a, tmp_path), load_law_module(b, tmp_path)
    assert ma.__name__ != mb.__name__ and ma.SPEC_HASH != mb.SPEC_HASH
    pa.write_text("SPEC_HASH = 'stale'\n")
    assert law_module_path(a, tmp_path) == pa
    assert f"SPEC_HASH = {a.spec_hash()!r}" in pa.read_text()


def test_cache_hit_with_long_regressors(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The SPEC_HASH line sits after a docstring that lists φ; long φ must not defeat the cache."""
    long = "+".join(f"{c}*x1" for c in range(1, 290))
    assert 1900 < len(long) <= 2000
    spec = ControllerSpec("strict-feedback", 1, ((long, long, long, long, long),))
    path = law_module_path(spec, tmp_path)
    assert path.read_text().index("SPEC_HASH") > 8192
    _forbid_synthesis(monkeypatch)
    assert law_module_path(spec, tmp_path) == path


def test_cache_dir_from_environment(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("PTAC_COSIM_CACHE", str(tmp_path / "env"))
    path = law_module_path(strict(("x1",)))
    assert path.parent == tmp_path / "env" and path.is_file()


def test_theorem1_synthesis_rejects_normal_form() -> None:
    from ptac_cosim.synthesis.backstepping import strict_feedback_graph

    with pytest.raises(ParameterError, match="strict-feedback"):
        strict_feedback_graph(ControllerSpec("normal", 1, (("x1",),)))
