"""The one-point float path (``evaluate_point``) agrees with the vectorised law everywhere.

The controller FMU and the estimator integrator evaluate the law at one point at a time, in
Python floats (generated ``evaluate_point`` / ``regressors_point``, ``GainFunction.mu_point``):
these tests pin it to the vectorised numpy path the reference uses — every law, every mode —
and check the fallback where a float operation would raise.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from ptac_cosim.core.gains import GainFunction
from ptac_cosim.core.laws import law_from_module
from ptac_cosim.core.params import ControllerParams
from ptac_cosim.core.stepping import estimator_step
from ptac_cosim.synthesis import ControllerSpec, load_law_module

MODES = {
    "prescribed": {"T": 1.0},
    "exponential": {"rate": 1.0, "eps0": 1.0, "eps_decay": 0.1},
    "super-exponential": {"rate": 0.1, "eps0": 1.0, "eps_decay": 0.1},
    "asymptotic": {"eps0": 1.0, "eps_decay": 0.1},
}
SPECS = {
    "sf-n1": ("strict-feedback", [["x1", "sin(x1)"]]),
    "sf-n3": ("strict-feedback", [["x1", "0"], ["x1*x2", "tanh(x2)"], ["0", "x3**2"]]),
    "hua-n2": ("hua", [["x1", "0"], ["x2*x1", "exp(-x1**2)"]]),
    "normal-n3": ("normal", [["0", "0"], ["0", "0"], ["x1", "x2*x3"]]),
    "linear-n2": ("linear", [["0", "0"], ["x1", "x2"]]),
}


def _law(key: str, mode: str):
    form, phi = SPECS[key]
    n, q = len(phi), len(phi[0])
    k = [float(n + 1.5)] * n if form != "linear" else [-0.3, 2.0][:n]
    extra = {"gamma_rho": 0.0, "rho_hat0": 0.7} if form in ("hua", "linear") else {"gamma_rho": 0.05}
    params = ControllerParams(
        k=k, theta_hat0=[0.0] * q, Gamma=[0.7, 1.3][:q], gamma_delta=0.2, mode=mode, **MODES[mode], **extra
    )
    return law_from_module(load_law_module(ControllerSpec(form=form, n=n, phi=phi)), params)


@pytest.mark.parametrize("mode", list(MODES))
@pytest.mark.parametrize("key", list(SPECS))
def test_point_equals_vector(key, mode):
    law = _law(key, mode)
    rng = np.random.default_rng(abs(hash((key, mode))) % 2**32)
    for _ in range(40):
        t = rng.uniform(0.0, 0.999) if mode == "prescribed" else rng.uniform(0.0, 6.0)
        x = rng.normal(scale=0.7, size=law.n)
        est = np.r_[rng.normal(size=law.q), abs(rng.normal()), 0.5 + abs(rng.normal())]
        a, b = law.evaluate(t, x, est), law.evaluate_point(t, x, est)
        got = [b.u, b.ubar, b.gain, b.mu, *b.diag, *b.est_dot]
        want = [a.u, a.ubar, a.gain, a.mu, *a.diag, *a.est_dot]
        np.testing.assert_allclose(got, np.asarray(want, dtype=float), rtol=1e-12, atol=1e-300)
        assert b.active is bool(a.active)
    off = law.evaluate_point(2.0, np.ones(law.n), np.ones(law.q + 2)) if mode == "prescribed" else None
    if off is not None:  # the non-stop implementation: everything reads 0 from T on
        assert off.u == off.mu == 0.0 and not off.active and set(off.est_dot) == {0.0}


def test_gain_points_match_derivatives():
    for mode, kw in MODES.items():
        g = GainFunction(mode=mode, **kw)
        for t in (0.0, 0.37, 0.9):
            np.testing.assert_allclose(g.mu_point(t, 4), g.mu_derivatives(t, 4), rtol=1e-14)
            np.testing.assert_allclose(g.eps_point(t, 4), g.eps_derivatives(t, 4), rtol=1e-14)


def test_float_domain_error_falls_back_to_the_vector_path():
    spec = ControllerSpec(form="strict-feedback", n=1, phi=[["log(x1)"]])
    law = law_from_module(
        load_law_module(spec), ControllerParams(k=[2.0], theta_hat0=[0.0], Gamma=1.0, check_conditions=False)
    )
    with np.errstate(invalid="ignore", divide="ignore"):
        a = law.evaluate(0.1, np.array([-1.0]), np.array([0.3, 0.0, 1.0]))
        b = law.evaluate_point(0.1, [-1.0], [0.3, 0.0, 1.0])  # math.log(-1) raises: the vector path answers
    assert math.isnan(b.u) and np.isnan(a.u)


def _rk4_vector(law, t, h, x, est, m):
    """An independent RK4 on the vectorised law (prescribed mode, in τ)."""
    T = law.params.T
    tau0, tau1 = -math.log1p(-t / T), -math.log1p(-(t + h) / T)
    ds, y = (tau1 - tau0) / m, np.array(est, dtype=float)

    def f(tau, yy):
        return T * math.exp(-tau) * law.estimator_rhs(-T * math.expm1(-tau), x, yy)

    for j in range(m):
        s = tau0 + j * ds
        k1 = f(s, y)
        k2 = f(s + ds / 2, y + ds / 2 * k1)
        k3 = f(s + ds / 2, y + ds / 2 * k2)
        k4 = f(s + ds, y + ds * k3)
        y = y + ds / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return y


def test_estimator_step_is_rk4_of_the_law():
    law = _law("sf-n3", "prescribed")
    x = np.array([0.3, -0.2, 0.1])
    est = np.array([0.2, -0.1, 0.05, 1.1])  # θ̂ (q = 2), δ̂, ρ̂
    t, h = 0.4, 0.05
    m = math.ceil((-math.log1p(-(t + h) / 1.0) + math.log1p(-t / 1.0)) / 0.02)
    np.testing.assert_allclose(estimator_step(law, t, h, x, est), _rk4_vector(law, t, h, x, est, m), rtol=1e-13)


@pytest.mark.parametrize("name", ["benchmark", "wing-rock"])
def test_plant_point_dynamics_and_step(name):
    from scipy.integrate import solve_ivp

    from ptac_cosim.core.plants import get_plant
    from ptac_cosim.core.stepping import plant_step

    plant = get_plant(name)
    rng = np.random.default_rng(5)
    for _ in range(100):
        t, x, u = rng.uniform(0, 4), rng.normal(size=plant.n), rng.normal()
        for branch in (None, -1.0, 1.0):
            np.testing.assert_array_equal(plant.dynamics_point(t, list(x), u, branch), plant.dynamics(t, x, u, branch))
    # across switching instants, against solve_ivp's DOP853 piece by piece at a tighter tolerance
    x0, u, t0, h = np.array([0.3, -0.2, 0.1][: plant.n]), 0.7, 0.8, 0.6
    cuts = [t0, *plant.switching_times(t0, t0 + h).tolist(), t0 + h]
    assert len(cuts) > 2
    y = x0
    for a, b in zip(cuts[:-1], cuts[1:], strict=True):
        br = plant.branch(a, b)
        y = solve_ivp(
            lambda s, z, br=br: plant.dynamics(s, z, u, br), (a, b), y, method="DOP853", rtol=1e-13, atol=1e-16
        ).y[:, -1]
    np.testing.assert_allclose(plant_step(plant, t0, h, x0, u), y, rtol=1e-10, atol=1e-13)
