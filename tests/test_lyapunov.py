"""Lyapunov self-check of both theorems (SPEC, "Self-check"), at many random points.

Along any trajectory of the plant class with θ(t), b(t) inside the assumptions,

    Theorem 1:  dV/dt ≤ −μ Σ k_i z_i² + (n δ_θ + 1) ε
    Theorem 2:  dV/dt ≤ −k μ s² + (δ_θ + 1) ε

for V = ½Σz_i² + ½(ℓ_θ−θ̂)ᵀΓ⁻¹(ℓ_θ−θ̂) + |ℓ_b|/(2γ_ρ)(1/ℓ_b − ρ̂)² + (δ_θ − δ̂)²/(2γ_δ), any
constant ℓ_θ with ‖θ(t) − ℓ_θ‖ ≤ δ_θ and ℓ_b with sgn(b)(b(t) − ℓ_b) ≥ 0, |ℓ_b| ≤ |b(t)|.

dV/dt is computed independently of the laws' own derivatives: the z (or s) part as a
fourth-order central difference of the law's z(x, θ̂, δ̂, t) along the true vector field,
the estimator parts exactly. The check fails when a sign in the laws is flipped (tested on
mutants below).
"""

from __future__ import annotations

import numpy as np
import pytest

from ptac_cosim.core.law import AdaptiveLaw, LawOutput
from ptac_cosim.core.normal_form import NormalFormLaw
from ptac_cosim.core.params import ControllerParams

MODES = {
    "prescribed": dict(mode="prescribed", T=1.0, eps0=0.1),
    "exponential": dict(mode="exponential", eps0=1.0, eps_decay=0.1),
    "super-exponential": dict(mode="super-exponential", eps0=1.0, eps_decay=0.1),
    "asymptotic": dict(mode="asymptotic", eps0=1.0, eps_decay=0.1),
}


def lyapunov_excess(law: AdaptiveLaw, phis, *, b_sign: int = 1, npts: int = 3000, seed: int = 0):
    """max over random points of (dV/dt − bound) / scale; ≤ ~1e-7 when the inequality holds."""
    rng = np.random.default_rng(seed)
    p = law.params
    n, q = law.n, law.q
    t_max = 0.9 * p.T if p.mode == "prescribed" else 2.0
    t = rng.uniform(0, t_max, npts)
    x = rng.normal(size=(n, npts)) * rng.choice([0.01, 0.1, 0.5], size=(1, npts))
    theta_hat = rng.normal(size=(q, npts))
    delta_hat = rng.uniform(0, 2, npts)
    rho_hat = b_sign * rng.uniform(0.05, 3, npts)
    est = np.vstack([theta_hat, delta_hat, rho_hat])
    # the "unknowns": ℓ_θ, δ_θ, θ(t) within δ_θ of ℓ_θ, ℓ_b and b(t) with |b| ≥ |ℓ_b|
    ell_theta = rng.normal(size=(q, npts)) * 3
    delta_theta = rng.uniform(0.1, 2, npts)
    direction = rng.normal(size=(q, npts))
    direction /= np.linalg.norm(direction, axis=0)
    theta = ell_theta + direction * delta_theta * rng.uniform(0, 1, npts)
    ell_b = b_sign * rng.uniform(0.2, 2, npts)
    b = ell_b + b_sign * rng.uniform(0, 2, npts)

    out = law.evaluate(t, x, est)
    phi = phis(x)  # (n, q, npts)
    xdot = np.empty_like(x)
    for i in range(n):
        xdot[i] = np.sum(phi[i] * theta, axis=0) + (x[i + 1] if i < n - 1 else b * out.u)
    F = np.vstack([xdot, out.est_dot])
    # ż = Σ_j ∂z/∂X_j F_j + ∂z/∂t over the coordinates X = (x, est), each partial derivative
    # by its own central difference with a step scaled to that coordinate (F spans many
    # orders of magnitude, so one directional difference would drown some components)
    X = np.vstack([x, est])

    def fd(f, h):
        return (-f(2 * h) + 8 * f(h) - 8 * f(-h) + f(-2 * h)) / (12 * h)

    def shifted(j, s):
        Y = X.copy()
        Y[j] = Y[j] + s
        return law.evaluate(t, Y[:n], Y[n:]).diag

    zdot = sum(fd(lambda s, j=j: shifted(j, s), 1e-6 * np.maximum(1.0, np.abs(X[j]))) * F[j] for j in range(len(X)))
    h_t = np.full(npts, 1e-6)
    if p.mode == "prescribed":
        h_t = np.minimum(h_t, (p.T - t) / 10)
    zdot = zdot + fd(lambda s: law.evaluate(t + s, x, est).diag, h_t)
    z = out.diag
    ginv = np.linalg.inv(p.gamma_matrix)
    err_theta = ell_theta - theta_hat
    terms = [
        np.sum(z * zdot, axis=0),
        -np.sum(err_theta * np.einsum("ab,b...->a...", ginv, out.est_dot[:q]), axis=0),
        -(np.abs(ell_b) / p.gamma_rho) * (1 / ell_b - rho_hat) * out.est_dot[q + 1],
        -(delta_theta - delta_hat) * out.est_dot[q] / p.gamma_delta,
    ]
    vdot = sum(terms)
    eps = p.gain.eps(t)
    mu = p.gain.mu(t)
    if law.form == "normal":
        bound = -p.k[-1] * mu * z[0] ** 2 + (delta_theta + 1) * eps
    else:
        bound = -mu * np.sum(np.asarray(p.k)[:, None] * z**2, axis=0) + (n * delta_theta + 1) * eps
    scale = 1.0 + sum(np.abs(term) for term in terms) + np.abs(bound)
    # The smoothing terms √(z²wᵀw + ε²) vary on the scale ε/|w|; where |u| is astronomically
    # large that scale falls below any usable difference step, so such points are not judged.
    judged = np.abs(out.u) < 1e9
    assert judged.mean() > 0.9, "too few points with a reliable numerical derivative"
    return float(np.max(((vdot - bound) / scale)[judged]))


def normal_form_case(n: int, mode: str, b_sign: int = 1):
    if n == 1:

        def phi_n(x):
            return np.stack([np.sin(x[0]), x[0] ** 2])
    elif n == 2:

        def phi_n(x):
            return np.stack([x[0], x[1]])
    else:

        def phi_n(x):
            return np.stack([x[0] * x[1], np.sin(x[2])])

    k = tuple(float(n - i + 1.5) for i in range(1, n)) + (2.0,)
    params = ControllerParams(
        k=k,
        theta_hat0=(0.0, 0.0),
        Gamma=[[1.5, 0.2], [0.2, 0.8]],
        gamma_delta=0.3,
        gamma_rho=0.2,
        b_lower=0.8,
        b_sign=b_sign,
        rho_hat0=b_sign * 1.0,
        **MODES[mode],
    )
    law = NormalFormLaw(phi_n, params, n=n, q=2)

    def phis(x):
        rows = [np.zeros((2,) + x.shape[1:]) for _ in range(n - 1)] + [phi_n(x)]
        return np.stack(rows)

    return law, phis


@pytest.mark.parametrize("mode", list(MODES))
@pytest.mark.parametrize("n", [1, 2, 3])
def test_theorem2_lyapunov(n, mode):
    law, phis = normal_form_case(n, mode)
    assert lyapunov_excess(law, phis) <= 1e-7


def test_theorem2_lyapunov_negative_b():
    law, phis = normal_form_case(2, "prescribed", b_sign=-1)
    assert lyapunov_excess(law, phis, b_sign=-1) <= 1e-7


class Mutant(AdaptiveLaw):
    """A law with one output's sign flipped: the check must fail on it."""

    def __init__(self, law: AdaptiveLaw, flip: str) -> None:
        self.__dict__.update(law.__dict__)
        self.inner, self.flip, self.form = law, flip, law.form

    @property
    def diagnostic_names(self):
        return self.inner.diagnostic_names

    def evaluate(self, t, x, est) -> LawOutput:
        o = self.inner.evaluate(t, x, est)
        q = self.q
        sign = np.ones(q + 2)
        if self.flip == "theta_dot":
            sign[:q] = -1
        elif self.flip == "delta_dot":
            sign[q] = -1
        elif self.flip == "rho_dot":
            sign[q + 1] = -1
        u = -o.u if self.flip == "u" else o.u
        est_dot = o.est_dot * sign.reshape((-1,) + (1,) * (o.est_dot.ndim - 1))
        return LawOutput(u=u, ubar=o.ubar, gain=o.gain, mu=o.mu, diag=o.diag, est_dot=est_dot, active=o.active)


@pytest.mark.parametrize("flip", ["u", "theta_dot", "delta_dot", "rho_dot"])
def test_lyapunov_check_catches_flipped_signs(flip):
    law, phis = normal_form_case(2, "prescribed")
    assert lyapunov_excess(Mutant(law, flip), phis) > 1e-3


# ---------------------------------------------------------------------------- Theorem 1
SF_CASES = {
    "n1_q2": (("sin(x1)", "x1**2"),),
    "n2_q1_benchmark": (("x1",), ("0",)),
    "n2_q2": (("x1", "0"), ("x1*x2", "x2**2")),
    "n3_q1_benchmark": (("x1",), ("0",), ("0",)),
    "n3_q2": (("x1", "sin(x1)"), ("x2*x1", "0"), ("x3", "x1*x3")),
}


def strict_feedback_case(case: str, mode: str, b_sign: int = 1):
    from ptac_cosim.core.strict_feedback import StrictFeedbackLaw
    from ptac_cosim.synthesis import ControllerSpec, load_law_module

    phi = SF_CASES[case]
    n, q = len(phi), len(phi[0])
    module = load_law_module(ControllerSpec(form="strict-feedback", n=n, phi=phi))
    k = tuple(float(n - i + 1.5) for i in range(1, n + 1))
    gamma = np.eye(q) * 0.7 + (0.1 if q > 1 else 0.0) * (1 - np.eye(q))
    params = ControllerParams(
        k=k,
        theta_hat0=(0.0,) * q,
        Gamma=gamma,
        gamma_delta=0.3,
        gamma_rho=0.2,
        b_lower=0.8,
        b_sign=b_sign,
        rho_hat0=b_sign * 1.0,
        **MODES[mode],
    )
    law = StrictFeedbackLaw(module, params)
    return law, lambda x: np.asarray(module.regressors(x), dtype=float)


@pytest.mark.parametrize("mode", list(MODES))
@pytest.mark.parametrize("case", list(SF_CASES))
def test_theorem1_lyapunov(case, mode):
    law, phis = strict_feedback_case(case, mode)
    assert lyapunov_excess(law, phis) <= 1e-7


def test_theorem1_lyapunov_negative_b():
    law, phis = strict_feedback_case("n3_q2", "prescribed", b_sign=-1)
    assert lyapunov_excess(law, phis, b_sign=-1) <= 1e-7


@pytest.mark.parametrize("flip", ["u", "theta_dot", "delta_dot", "rho_dot"])
def test_theorem1_check_catches_flipped_signs(flip):
    law, phis = strict_feedback_case("n3_q2", "prescribed")
    assert lyapunov_excess(Mutant(law, flip), phis) > 1e-3
