"""Theorem 2 law: closed form, filter coefficients, vectorisation, non-stop implementation."""

import warnings

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from ptac_cosim.core.normal_form import FilterCoefficients, NormalFormLaw
from ptac_cosim.core.params import ControllerParams


def wing_law(**change):
    p = ControllerParams(k=(3.0, 3.0), theta_hat0=(0.0, 0.0), Gamma=1.0, b_lower=1.8, T=0.5, **change)
    return NormalFormLaw(lambda x: np.stack([x[0], x[1]]), p, n=2, q=2)


@pytest.mark.parametrize("b, rho0, k", [(1.0, 1.0, 2.0), (2.5, 0.8, 1.5), (-1.5, -1.0, 3.0)])
def test_closed_form_first_order(b, rho0, k):
    """n = 1, φ = 0, constant b, γ_ρ = 0: x(t) = x0 ((T − t)/T)^(b ρ̂(0) k)."""
    T, x0 = 1.0, 0.7
    p = ControllerParams(
        k=(k,),
        theta_hat0=(0.0,),
        gamma_rho=0.0,
        rho_hat0=rho0,
        b_sign=int(np.sign(b)),
        b_lower=abs(b),
        T=T,
        check_conditions=False,
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        law = NormalFormLaw(lambda x: np.zeros((1,) + np.shape(x[0])), p, n=1, q=1)

    def rhs(t, y):
        out = law.evaluate(t, y[:1], y[1:])
        return [b * out.u, *out.est_dot]

    t_eval = np.array([0.25, 0.5, 0.9, 0.99])
    sol = solve_ivp(rhs, (0, 0.99), [x0, *p.initial_estimates], t_eval=t_eval, rtol=1e-12, atol=1e-22, method="DOP853")
    exact = x0 * ((T - t_eval) / T) ** (b * rho0 * k)
    np.testing.assert_allclose(sol.y[0], exact, rtol=1e-8)


def test_filter_coefficients_match_paper_third_order():
    """Paper's remark after Lemma [lemma-s]: s3 = (k1k2+k1)/(T−t)² x1 + (k1+k2)/(T−t) x2 + x3."""
    k1, k2, T, t = 4.0, 3.0, 2.0, 0.7
    mu = 1 / (T - t)
    f = FilterCoefficients([k1, k2])
    mus = np.array([mu, mu**2, 2 * mu**3])
    c, cdot = f.evaluate(mus)
    np.testing.assert_allclose(c, [(k1 * k2 + k1) * mu**2, (k1 + k2) * mu, 1.0], rtol=1e-14)
    np.testing.assert_allclose(cdot, [2 * (k1 * k2 + k1) * mu**3, (k1 + k2) * mu**2, 0.0], rtol=1e-14)


def test_second_order_matches_paper_psi():
    """n = 2: s = k1 μ x1 + x2 and ψ0 = k1 μ² x1 + k1 μ x2 (SPEC, Theorem 2)."""
    law = wing_law()
    t, x = 0.3, np.array([0.4, -0.3])
    theta_hat = np.array([0.5, -0.2])
    est = np.array([*theta_hat, 0.2, 1.1])
    out = law.evaluate(t, x, est)
    mu, k1, k, eps = 1 / (0.5 - t), 3.0, 3.0, 0.1
    s = k1 * mu * x[0] + x[1]
    phi = x
    psi = k1 * mu**2 * x[0] + k1 * mu * x[1] + phi @ theta_hat
    ff = phi @ phi
    gain = k * mu + 0.2 * ff / np.sqrt(s**2 * ff + eps**2) + psi**2 / np.sqrt(s**2 * psi**2 + eps**2)
    assert out.diag[0] == pytest.approx(s, rel=1e-14)
    assert out.gain == pytest.approx(gain, rel=1e-13)
    assert out.u == pytest.approx(-1.1 * gain * s, rel=1e-13)
    np.testing.assert_allclose(out.est_dot[:2], phi * s, rtol=1e-13)
    assert out.est_dot[2] == pytest.approx(0.01 * s**2 * ff / np.sqrt(s**2 * ff + eps**2), rel=1e-13)
    assert out.est_dot[3] == pytest.approx(-0.01 * s * (-gain * s), rel=1e-13)


def test_vectorised_equals_pointwise():
    law = wing_law()
    rng = np.random.default_rng(1)
    t = rng.uniform(0, 0.49, 50)
    x = rng.normal(size=(2, 50))
    est = np.vstack([rng.normal(size=(2, 50)), rng.uniform(0, 1, 50), rng.uniform(0.5, 2, 50)])
    vec = law.evaluate(t, x, est)
    for i in range(50):
        one = law.evaluate(t[i], x[:, i], est[:, i])
        assert one.u == pytest.approx(vec.u[i], rel=1e-14)
        np.testing.assert_allclose(one.est_dot, vec.est_dot[:, i], rtol=1e-14)


def test_non_stop_implementation():
    """Remark [implementation]: u = 0 and estimators frozen for t ≥ T; outputs stay finite."""
    law = wing_law()
    x = np.array([0.3, 0.1])
    est = np.array([0.1, 0.1, 0.1, 1.0])
    for t in (0.5, 0.5 + 1e-12, 1.0, 1e6):
        out = law.evaluate(t, x, est)
        assert out.u == 0.0 and not out.active
        assert np.all(out.est_dot == 0.0)
        assert np.isfinite(out.mu) and out.mu == 0.0
    assert law.evaluate(0.5 - 1e-9, x, est).u != 0.0


def test_infinite_horizon_modes_never_switch_off():
    law = wing_law(mode="exponential", eps0=1.0, eps_decay=0.1)
    out = law.evaluate(5.0, np.array([1e-3, 0.0]), np.array([0, 0, 0, 1.0]))
    assert out.active and out.u != 0.0
    assert out.mu == pytest.approx(np.exp(5.0))
