"""The written-out float paths of the step-aware controller against the loop forms they replace.

The normal-form law's chain (:attr:`~ptac_cosim.core.law.AdaptiveLaw.chain_point`, the regressor
body written into the RK4 stages), its driven coordinate alone (``driven_point``), the Simpson
nodes' rates (``rates_points``), and ``stepping``'s RK4 and Simpson sums written out per size:
each must give what the loop form gives (the closed loops are compared bit for bit by
benchmarks/RESULTS.md's float.hex check; here to a relative 1e-13, so that a wrong term fails).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from ptac_cosim.core.laws import law_from_module
from ptac_cosim.core.params import ControllerParams
from ptac_cosim.core.stepping import _rk4, _simpson
from ptac_cosim.synthesis import ControllerSpec, load_law_module

PHI = {
    "linear-n2": [["0", "0"], ["x1", "x2"]],  # wing rock's regressor: entries that are the state itself
    "nonlinear-n3": [["0", "0"], ["0", "0"], ["sin(x1)*x2", "x3**2"]],  # computed entries
    "log-n1": [["log(x1)"]],  # raises (math domain error) for x1 <= 0
}


def _law(key: str):
    phi = PHI[key]
    n, q = len(phi), len(phi[0])
    params = ControllerParams(
        k=[float(n + 1.5)] * n, theta_hat0=[0.0] * q, Gamma=[0.7, 1.3][:q], gamma_delta=0.2, gamma_rho=0.05, T=1.0,
        check_conditions=False,
    )  # fmt: skip
    return law_from_module(load_law_module(ControllerSpec(form="normal", n=n, phi=phi)), params)


def _rk4_loop(f, s0, s1, y, m):
    """stepping._rk4's loop form (before it was written out)."""
    ds = (s1 - s0) / m
    half, sixth = 0.5 * ds, ds / 6.0
    for j in range(m):
        s = s0 + j * ds
        k1 = f(s, y)
        k2 = f(s + half, [a + half * b for a, b in zip(y, k1, strict=True)])
        k3 = f(s + half, [a + half * b for a, b in zip(y, k2, strict=True)])
        k4 = f(s + ds, [a + ds * b for a, b in zip(y, k3, strict=True)])
        y = [a + sixth * (b1 + 2.0 * b2 + 2.0 * b3 + b4) for a, b1, b2, b3, b4 in zip(y, k1, k2, k3, k4, strict=True)]
    return y


def _chain_loop(law, h, x, theta_hat, bu, m):
    def f(_s, y):
        d = law.drift_point(y, theta_hat)
        d[law.n - 1] += bu
        return d

    return _rk4_loop(f, 0.0, h, list(x), m)


def _close(a, b):
    np.testing.assert_allclose(np.asarray(a, dtype=float), np.asarray(b, dtype=float), rtol=1e-13, atol=0.0)


def test_generated_regressor_is_written_into_the_chain():
    law = _law("linear-n2")
    lines, atoms = law._inline_regressor()
    assert lines == [] and atoms == ["{y}0", "{y}1"]  # φ_2 = (x1, x2): the stage's state itself
    lines, atoms = _law("nonlinear-n3")._inline_regressor()
    assert atoms == ["p0", "p1"] and any("sin" in line for line in lines)


@pytest.mark.parametrize("key", ["linear-n2", "nonlinear-n3", "log-n1"])
def test_chain_point_is_the_rk4_of_the_drift(key):
    law = _law(key)
    rng = np.random.default_rng(7)
    for _ in range(30):
        x = rng.uniform(0.1, 1.5, size=law.n).tolist()
        theta_hat = rng.normal(size=law.q).tolist()
        h, bu, m = float(rng.uniform(1e-4, 0.2)), float(rng.normal()), int(rng.integers(1, 6))
        try:
            want = _chain_loop(law, h, x, theta_hat, bu, m)
        except ValueError:  # log-n1: the chain left x1 > 0
            with pytest.raises(ValueError):
                law.chain_point(h, x, theta_hat, bu, m)
            continue
        _close(law.chain_point(h, x, theta_hat, bu, m), want)


def test_chain_point_raises_where_the_drift_does():
    law = _law("log-n1")
    with pytest.raises(ValueError):
        law.chain_point(0.1, [-1.0], [0.5], 0.0, 2)
    with pytest.raises(ValueError):
        _chain_loop(law, 0.1, [-1.0], [0.5], 0.0, 2)


@pytest.mark.parametrize("key", ["linear-n2", "nonlinear-n3", "log-n1"])
def test_driven_point_and_rates_are_the_point_evaluation(key):
    law = _law(key)
    rng = np.random.default_rng(11)
    for _ in range(30):
        x = rng.normal(scale=0.8, size=law.n).tolist()  # log-n1: x1 < 0 half the time (the vector fallback)
        est = [*rng.normal(size=law.q).tolist(), abs(float(rng.normal())), 0.5 + abs(float(rng.normal()))]
        times = sorted(rng.uniform(0.0, 0.99, size=3).tolist())
        with np.errstate(invalid="ignore", divide="ignore"):
            points = [law.evaluate_point(t, x, est) for t in times]
            rates, wsum = law.rates_points(times, x, est)
            driven = [law.driven_point(t, x, est) for t in times]
        np.testing.assert_allclose(rates, [p.est_dot for p in points], rtol=1e-13, atol=0.0, equal_nan=True)
        np.testing.assert_allclose(driven, [p.diag[-1] for p in points], rtol=1e-13, atol=0.0, equal_nan=True)
        assert wsum == points[-1].wsum
    assert law.driven_point(1.0, [0.3] * law.n, [0.1] * (law.q + 2)) == 0.0  # off from T on, as the point


@pytest.mark.parametrize("n", [1, 2, 3, 5])
def test_rk4_written_out_is_the_loop(n):
    rng = np.random.default_rng(n)
    a = rng.normal(size=(n, n))

    def f(s, y):
        return [math.sin(s) + sum(a[i, j] * y[j] for j in range(n)) for i in range(n)]

    y0 = rng.normal(size=n).tolist()
    _close(_rk4(f, 0.2, 0.9, y0, 7), _rk4_loop(f, 0.2, 0.9, y0, 7))
    with pytest.raises(ValueError):  # a right-hand side of the wrong size, as zip(strict=True) refuses it
        _rk4(lambda s, y: [0.0] * (n + 1), 0.0, 1.0, y0, 1)


@pytest.mark.parametrize("k", [1, 3, 9, 13])
def test_simpson_sums_are_the_node_by_node_loop(k):
    rng = np.random.default_rng(k)
    weights, rates = rng.normal(size=k).tolist(), [rng.normal(size=4).tolist() for _ in range(k)]
    acc = [0.0] * 4
    for w, rate in zip(weights, rates, strict=True):
        acc = [s + w * r for s, r in zip(acc, rate, strict=True)]
    _close(_simpson(0.37, weights, rates, 4), [0.37 * s for s in acc])
    with pytest.raises(ValueError):
        _simpson(0.37, weights, [r[:3] for r in rates], 4)
