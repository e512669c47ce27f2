"""The monolithic reference reproduces the paper's examples (issue acceptance)."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from ptac_cosim.config.scenario import load_scenario
from ptac_cosim.engines.reference import simulate_reference


@pytest.fixture(scope="module", params=["wing-rock", "benchmark"])
def run(request):
    scn = load_scenario(request.param)
    return simulate_reference(scn)


def _at(data, t):
    idx = np.flatnonzero(data["time"] == t)
    assert idx.size, f"t = {t!r} not on the output grid"
    return idx[0]


def test_fields_named_like_the_fmus(run):
    names = run.data.dtype.names
    assert names[0] == "time"
    n = run.experiment.scenario.plant.n
    assert names[1 : n + 1] == tuple(f"x{i + 1}" for i in range(n))
    assert {"u", "delta_hat", "rho_hat", "mu", "theta_hat_1"} <= set(names)
    assert ("s" in names) == (run.experiment.scenario.form == "normal")
    assert np.all(np.diff(run.data["time"]) > 0)


def test_prescribed_time_property(run):
    d, scn = run.data, run.experiment.scenario
    T = scn.params.T
    x0 = np.linalg.norm(scn.x0)
    t_check = T * (1 - 1e-6)
    k = _at(d, t_check)
    assert run.norm_at(t_check) <= 1e-6 * x0
    assert np.all(np.isfinite(d["u"]))
    max_u = np.max(np.abs(d["u"]))
    assert abs(d["u"][k]) <= 1e-3 * max_u
    # after the handover: u = 0, estimates frozen, run continues to the stop time
    after = d["time"] > run.stats["handover_time"]
    assert d["time"][-1] == scn.stop_time
    assert np.all(d["u"][after] == 0.0)
    for name in ("delta_hat", "rho_hat", "theta_hat_1"):
        assert np.all(d[name][after] == d[name][after][0])


def test_estimates_monotone_and_settled(run):
    d, T = run.data, run.experiment.scenario.params.T
    assert np.all(np.diff(d["rho_hat"]) >= 0), "rho_hat must be non-decreasing (b > 0)"
    assert np.all(np.diff(d["delta_hat"]) >= 0), "delta_hat must be non-decreasing"
    last = (d["time"] >= 0.99 * T) & (d["time"] <= run.stats["handover_time"])
    for name in run.estimate_names():
        change = np.ptp(d[name][last])
        assert change <= 1e-6, f"{name} changed by {change:.3g} over the last 1 % of [0, T]"


def test_agrees_with_plain_scipy_in_t(run):
    """Independent integration: scipy in physical time t, no python-control, no τ."""
    scn = run.experiment.scenario
    law, plant, n = scn.build_law(), scn.plant, scn.plant.n

    def rhs(t, y):
        out = law.evaluate(t, y[:n], y[n:])
        return np.concatenate([plant.dynamics(t, y[:n], out.u), out.est_dot])

    T = scn.params.T
    t_eval = [0.5 * T, 0.9 * T]
    y0 = np.concatenate([scn.x0, scn.params.initial_estimates])
    sol = solve_ivp(rhs, (0, 0.9 * T), y0, t_eval=t_eval, method="LSODA", rtol=1e-11, atol=1e-13)
    assert sol.success
    for j, t in enumerate(t_eval):
        k = _at(run.data, t)
        ref = np.array([run.data[name][k] for name in run.data.dtype.names[1 : n + 1]])
        np.testing.assert_allclose(sol.y[:n, j], ref, rtol=1e-6, atol=1e-9)
