"""Gain functions: values and exact derivatives against independent computations."""

import math

import numpy as np
import pytest

from ptac_cosim.core.errors import ParameterError
from ptac_cosim.core.gains import GainFunction

T_POINTS = np.array([0.0, 0.1, 0.3, 0.45])


def _fd(f, t, h=1e-5):
    """Fourth-order central difference."""
    return (-f(t + 2 * h) + 8 * f(t + h) - 8 * f(t - h) + f(t - 2 * h)) / (12 * h)


@pytest.mark.parametrize(
    "mode, closed_form",
    [
        ("prescribed", lambda t: 1.0 / (0.5 - t)),
        ("exponential", lambda t: np.exp(1.0 * t)),
        ("super-exponential", lambda t: np.exp(np.exp(0.1 * t))),
        ("asymptotic", lambda t: np.ones_like(t)),
    ],
)
def test_mu_values_and_derivatives(mode, closed_form):
    g = GainFunction(mode=mode, T=0.5)
    d = g.mu_derivatives(T_POINTS, 4)
    assert d.shape == (5, 4)
    np.testing.assert_allclose(d[0], closed_form(T_POINTS), rtol=1e-14)
    # each derivative is the finite-difference derivative of the previous one
    for j in range(4):
        fd = _fd(lambda t, j=j: g.mu_derivatives(t, j)[j], T_POINTS)
        np.testing.assert_allclose(d[j + 1], fd, rtol=1e-6, atol=1e-8, err_msg=f"{mode} order {j + 1}")


def test_prescribed_derivatives_closed_form():
    g = GainFunction(mode="prescribed", T=2.0)
    t = 1.5
    d = g.mu_derivatives(t, 3)
    mu = 1 / (2.0 - t)
    np.testing.assert_allclose(d, [mu, mu**2, 2 * mu**3, 6 * mu**4], rtol=1e-15)


def test_super_exponential_second_derivative_closed_form():
    c, t = 0.1, 2.0
    g = GainFunction(mode="super-exponential", rate=c)
    e = math.exp(c * t)
    mu = math.exp(e)
    expected = mu * (c * c * e + c * c * e * e)  # d²/dt² exp(exp(ct))
    assert g.mu_derivatives(t, 2)[2] == pytest.approx(expected, rel=1e-14)


def test_eps_decaying():
    g = GainFunction(mode="exponential", eps0=1.0, eps_decay=0.1)
    d = g.eps_derivatives(np.array([0.0, 10.0]), 2)
    np.testing.assert_allclose(d[0], [1.0, math.exp(-1.0)])
    np.testing.assert_allclose(d[1], -0.1 * d[0])
    np.testing.assert_allclose(d[2], 0.01 * d[0])


def test_horizon_and_activity():
    g = GainFunction(mode="prescribed", T=0.5)
    assert g.horizon == 0.5
    assert list(g.is_active([0.4, 0.5, 0.6])) == [True, False, False]
    assert GainFunction(mode="asymptotic").horizon == math.inf


@pytest.mark.parametrize(
    "kwargs, culprit",
    [
        ({"T": 0.0}, "T"),
        ({"T": -1.0}, "T"),
        ({"T": float("nan")}, "T"),
        ({"T": float("inf")}, "T"),
        ({"eps0": 0.0}, "eps0"),
        ({"eps0": -0.1}, "eps0"),
        ({"eps_decay": -1.0}, "eps_decay"),
        ({"mode": "exponential", "rate": 0.0}, "rate"),
        ({"mode": "turbo"}, "mode"),
        ({"T": "abc"}, "T"),
    ],
)
def test_invalid_gain_parameters(kwargs, culprit):
    with pytest.raises(ParameterError) as info:
        GainFunction(**kwargs)
    assert info.value.name == culprit
    assert str(info.value).startswith(f"{culprit} = ")


@pytest.mark.parametrize("mode", ["prescribed", "exponential", "asymptotic"])
def test_point_lists_are_the_loop_form_bit_for_bit(mode):
    """mu_point's prescribed orders 0-2 without the loop and eps_point's cached constant ε give
    the loop form's floats exactly (and a fresh list each call)."""
    g = GainFunction(mode, T=1.3, eps0=0.2, eps_decay=0.0 if mode == "prescribed" else 0.1)
    for t in (0.0, 0.37, 1.2999, -0.5):
        for order in range(5):
            mu = g.mu_point(t, order)
            if mode == "prescribed":
                base = 1.0 / (g.T - t)
                want, fact, power = [], 1.0, base
                for j in range(order + 1):
                    want.append(fact * power)
                    fact *= j + 1
                    power *= base
                assert [v.hex() for v in mu] == [v.hex() for v in want]
            eps = g.eps_point(t, order)
            e = g.eps0 * math.exp(-g.eps_decay * t)
            assert [v.hex() for v in eps] == [((-g.eps_decay) ** j * e).hex() for j in range(order + 1)]
            eps.append(1.0)  # a caller's list is its own
            assert len(g.eps_point(t, order)) == order + 1
    assert math.isnan(GainFunction("prescribed", T=1.0).eps_point(-math.inf, 0)[0])  # as the formula gives
