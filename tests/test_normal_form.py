"""Theorem 2 law: closed form, filter coefficients, vectorisation, non-stop implementation."""

import math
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


def _loop_point(law, x, theta_hat, delta_hat, mu, eps):
    """The one-point float path in its loop form (the written-out one must give its exact floats)."""
    f = law.filter
    c = [f._eval_point(p, mu) for p in f.c]
    cdot = [f._eval_point(p, mu) for p in f.cdot]
    s = sum(a * b for a, b in zip(c, x, strict=True))
    psi0 = sum(a * b for a, b in zip(cdot, x, strict=True)) + sum(c[j] * x[j + 1] for j in range(law.n - 1))
    phi = [float(v) for v in law.regressor_point(x)]
    ff = sum(v * v for v in phi)
    psi = psi0 + sum(v * th for v, th in zip(phi, theta_hat, strict=True))
    e = eps[0]
    n_phi = math.sqrt(s * s * ff + e * e)
    gain = law._k_list[-1] * mu[0] + delta_hat * ff / n_phi + psi * psi / math.sqrt(s * s * psi * psi + e * e)
    theta_dot = [sum(g * v for g, v in zip(row, phi, strict=True)) * s for row in law._gamma_list]
    delta_dot = law.params.gamma_delta * s * s * ff / n_phi
    return -gain * s, gain, [s], theta_dot, delta_dot, psi, ff


@pytest.mark.parametrize("n, q", [(1, 1), (2, 2), (3, 1), (4, 3)])
def test_written_out_point_path_is_the_loop_form_bit_for_bit(n, q):
    """The compiled filter coefficients and float path (FilterCoefficients.evaluate_point,
    NormalFormLaw._evaluate_point and drift_point) give the loop form's floats exactly: the same operations in
    the same order, for any n, q, gains and a full Γ."""
    rng = np.random.default_rng(n * 10 + q)
    k = tuple(float(v) for v in rng.uniform(n + 1.0, n + 4.0, n))
    a = rng.uniform(0.1, 2.0, (q, q))
    gamma = a @ a.T + np.eye(q)  # symmetric, positive definite, full
    p = ControllerParams(k=k, theta_hat0=(0.0,) * q, Gamma=gamma, gamma_delta=0.7, T=0.9)

    def phi_point(x):
        return [x[j % n] * (j + 1.5) - 0.25 * x[-1] ** 2 for j in range(q)]

    law = NormalFormLaw(lambda x: np.stack(phi_point(x)), p, n=n, q=q, regressor_point=phi_point)
    for _ in range(200):
        t = float(rng.uniform(0.0, 0.9))
        mu = p.gain.mu_point(t, law.mu_order)
        eps = p.gain.eps_point(t, law.mu_order)
        x = [float(v) for v in rng.normal(size=n) * 10.0 ** rng.integers(-6, 3)]
        theta_hat = [float(v) for v in rng.normal(size=q)]
        delta_hat = float(rng.uniform(0, 2))
        fast = law._evaluate_point(x, theta_hat, delta_hat, mu, eps)
        loop = _loop_point(law, x, theta_hat, delta_hat, mu, eps)
        flat = [fast[0], fast[1], *fast[2], *fast[3], *fast[4:]]
        want = [loop[0], loop[1], *loop[2], *loop[3], *loop[4:]]
        assert [float(v).hex() for v in flat] == [float(v).hex() for v in want]
        drift = [*x[1:], sum(float(v) * th for v, th in zip(phi_point(x), theta_hat, strict=True))]
        assert [v.hex() for v in law.drift_point(x, theta_hat)] == [v.hex() for v in drift]
        c, cdot = law.filter.evaluate_point(mu)
        assert c + cdot == [law.filter._eval_point(poly, mu) for poly in (*law.filter.c, *law.filter.cdot)]
    with pytest.raises(ValueError):  # a wrong-length x, as zip(strict=True) refused it
        law._evaluate_point(x[:-1] if n > 1 else [*x, 1.0], theta_hat, delta_hat, mu, eps)


def _phi2(x):
    return [x[0], x[1] * x[0]]


def test_a_law_with_its_compiled_float_path_pickles():
    """The written-out float path is compiled again on unpickling (a law sent to a worker)."""
    import pickle

    p = ControllerParams(k=(3.0, 3.0), theta_hat0=(0.0, 0.0), Gamma=1.0, b_lower=1.8, T=0.5)
    law = NormalFormLaw(np.stack, p, n=2, q=2, regressor_point=_phi2)
    copy = pickle.loads(pickle.dumps(law))
    assert pickle.loads(pickle.dumps(law.filter)).evaluate_point([2.0, 4.0]) == law.filter.evaluate_point([2.0, 4.0])
    args = ([0.3, -0.2], [0.1, 0.2], 0.4, [2.0, 4.0], [0.1, 0.0])
    assert copy._evaluate_point(*args) == law._evaluate_point(*args)
    assert copy.drift_point(args[0], args[1]) == law.drift_point(args[0], args[1])
