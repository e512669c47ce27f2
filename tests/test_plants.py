"""Plant models: equations as documented, switching instants, validation."""

import math

import numpy as np
import pytest

from ptac_cosim.core.errors import ParameterError
from ptac_cosim.core.plants import Benchmark, WingRock, get_plant


def test_benchmark_equations():
    p = Benchmark()
    t, x, u = 0.3, np.array([0.2, -0.1, 0.4]), 1.7
    sq = np.sign(np.sin(20 * t))
    theta = 1 + 0.6 * math.cos(40 * x[0] * t) + 0.2 * math.sin(x[2] ** 2 * t) + 0.2 * sq
    b = 1.4 + 0.2 * math.cos(10 * t)
    np.testing.assert_allclose(p.dynamics(t, x, u), [x[1] + theta * x[0], x[2], b * u], rtol=1e-15)


def test_wing_rock_equations():
    p = WingRock()
    t, x, u = 1.2, np.array([0.2, -0.5]), -0.3
    sq = np.sign(np.sin(3 * t))
    th = np.array([-26.6667, 0.67485]) * (1 + 0.2 * sq)
    b = 2 + 0.2 * sq * math.cos(t)
    np.testing.assert_allclose(p.dynamics(t, x, u), [x[1], b * u + th @ x], rtol=1e-15)


@pytest.mark.parametrize("plant, omega", [(Benchmark(), 20.0), (WingRock(), 3.0)])
def test_switching_instants_and_branches(plant, omega):
    ts = plant.switching_times(0.0, 4.0)
    expected = np.arange(1, int(4.0 * omega / math.pi) + 1) * math.pi / omega
    np.testing.assert_allclose(ts, expected, rtol=1e-15)
    assert plant.switching_times(ts[0], ts[1]).size == 0  # open interval
    edges = np.concatenate([[0.0], ts, [4.0]])
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        branch = plant.branch(a, b)
        mid = np.linspace(a, b, 7)[1:-1]
        assert np.all(np.sign(np.sin(omega * mid)) == branch)
        x = np.array([0.1] * plant.n)
        np.testing.assert_array_equal(plant.dynamics(mid[2], x, 0.5, branch), plant.dynamics(mid[2], x, 0.5))


def test_vectorised_dynamics():
    p = Benchmark()
    rng = np.random.default_rng(0)
    t = rng.uniform(0, 2, 20)
    x = rng.normal(size=(3, 20))
    u = rng.normal(size=20)
    vec = p.dynamics(t, x, u)
    for i in range(20):
        np.testing.assert_allclose(vec[:, i], p.dynamics(t[i], x[:, i], u[i]), rtol=1e-15)


def test_assumptions_hold_for_paper_data():
    """b_lower ≤ |b(t)| and the radius of θ(t) around its nominal value are as the paper states."""
    t = np.linspace(0, 10, 20001)
    assert np.min(Benchmark().b(t)) >= Benchmark.b_lower - 1e-12
    assert np.min(WingRock().b(t)) >= WingRock.b_lower - 1e-12
    x = np.random.default_rng(1).normal(size=(3, t.size))
    assert np.max(np.abs(Benchmark().theta(t, x)[0] - 1.0)) <= 1.0 + 1e-12


def test_invalid_plant_data():
    with pytest.raises(ParameterError, match="theta1 = nan: must be finite"):
        get_plant("wing-rock", {"theta1": float("nan")})
    with pytest.raises(ParameterError, match="thetaX = 1.*unknown wing-rock plant parameter"):
        get_plant("wing-rock", {"thetaX": 1.0})
    with pytest.raises(ParameterError, match="plant.model = 'rocket'.*unknown plant"):
        get_plant("rocket")
