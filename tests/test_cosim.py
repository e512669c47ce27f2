"""The co-simulation main job: the paper's examples through the fmpy master (issue acceptance)."""

import warnings

import numpy as np
import pytest

from ptac_cosim.config.scenario import load_scenario
from ptac_cosim.engines import run as cosim
from ptac_cosim.engines.reference import simulate_reference


@pytest.fixture(scope="module")
def fmu_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("fmus")


@pytest.fixture(scope="module")
def wing_default(fmu_dir):
    return cosim.run("wing-rock", fmu_dir=fmu_dir)


@pytest.fixture(scope="module")
def wing_reference():
    return simulate_reference(load_scenario("wing-rock"))


def _index(result, t):
    return int(np.flatnonzero(result.data["time"] >= t * (1 - 1e-15))[0])


def _total_variation(data, t_end):
    """TV(u) on [0, t_end] of a held (co-simulation) or sampled (reference) u."""
    u = data["u"][data["time"] <= t_end]
    return float(np.sum(np.abs(np.diff(u))))


# (discretisation, how far max|u| may be from the continuous reference's): the emulated law is the
# continuous one at the samples; the step-aware one is gentler on the first, longest steps.
DISCRETISATIONS = [("emulation", 0.05), (None, 0.15)]


@pytest.mark.parametrize("discretisation, u_tol", DISCRETISATIONS, ids=["emulation", "default"])
def test_wing_rock_default_schedule_reaches_T(fmu_dir, wing_default, wing_reference, discretisation, u_tol):
    r = wing_default
    if discretisation is not None:
        r = cosim.run("wing-rock", overrides=[("cosim.discretisation", discretisation)], fmu_dir=fmu_dir)
    assert r.ok, r.failure
    T = r.experiment.scenario.params.T
    x0 = np.max(np.abs(r.experiment.scenario.x0))
    t9 = T * (1 - 1e-9)
    k = _index(r, t9)
    assert r.data["time"][k] == t9, "the grid lands exactly on T(1 - 1e-9)"
    assert k <= 150, f"{k} communication steps to T(1 - 1e-9)"
    # the bound was on ‖x‖∞; ‖x‖₂ ≥ ‖x‖∞, so the same bound on ‖x‖₂ is no weaker
    assert r.norm()[k] <= 1e-9 * x0
    assert np.all(np.isfinite(r.data["u"]))
    ref = wing_reference
    umax, ref_umax = np.max(np.abs(r.data["u"])), np.max(np.abs(ref.data["u"]))
    assert abs(umax - ref_umax) <= u_tol * ref_umax
    # the non-stop phase: u = 0 from T on, all the way to the stop time
    after = r.data["time"] >= T
    assert r.data["time"][-1] == 1.0
    assert np.all(r.data["u"][after] == 0.0) and after.sum() > 10


def test_benchmark_default_schedule_reaches_T(fmu_dir):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        r = cosim.run("benchmark", fmu_dir=fmu_dir)
    assert r.ok, r.failure
    k = _index(r, r.experiment.scenario.params.T * (1 - 1e-9))
    # the bound was on ‖x‖∞; ‖x‖₂ ≥ ‖x‖∞, so the same bound on ‖x‖₂ is no weaker
    assert r.norm()[k] <= 1e-6 * np.max(np.abs(r.experiment.scenario.x0))
    assert np.all(np.isfinite(r.data["u"]))


@pytest.mark.parametrize("name", ["wing-rock", "benchmark"])
def test_step_aware_default_matches_the_continuous_loop(fmu_dir, name):
    """The default (step-aware) controller at the scenarios' default schedules: the prescribed-time
    property to 1e-9, max|u| within 15 % of the continuous reference and no chatter: TV(u) on [0, T/2]
    at most 1.2 times the reference's."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        r = cosim.run(name, fmu_dir=fmu_dir)
    assert r.ok, r.failure
    T = r.experiment.scenario.params.T
    k = _index(r, T * (1 - 1e-9))
    x = np.stack([r.data[f"x{i + 1}"] for i in range(r.experiment.scenario.plant.n)])
    norm = np.linalg.norm(x, axis=0)
    assert norm[k] <= 1e-9 * norm[0], norm[k] / norm[0]
    ref = simulate_reference(r.experiment)
    umax, ref_umax = np.max(np.abs(r.data["u"])), np.max(np.abs(ref.data["u"]))
    assert abs(umax - ref_umax) <= 0.15 * ref_umax, (umax, ref_umax)
    tv, ref_tv = _total_variation(r.data, T / 2), _total_variation(ref.data, T / 2)
    assert tv <= 1.2 * ref_tv, (tv, ref_tv)


def test_fixed_step_is_reported_honestly(fmu_dir):
    """A fixed step of 1e-3 cannot resolve the approach to T: it steps from T - h onto T."""
    r = cosim.run("wing-rock", schedule="fixed", h_max=1e-3, fmu_dir=fmu_dir)
    assert r.ok
    T = r.experiment.scenario.params.T
    assert r.steps_to(T * (1 - 1e-3)) == r.steps_to(T * (1 - 1e-9)) == 500
    k = _index(r, T)
    x0 = np.max(np.abs(r.experiment.scenario.x0))
    # the upper bound was on ‖x‖∞: now on ‖x‖₂ (≥ ‖x‖∞, so no weaker); the lower bound stays on
    # ‖x‖∞ (on ‖x‖₂ it would be weaker)
    assert r.norm()[k] / x0 < 1e-3, "the fixed grid stalls at a residual the tau grid goes far below"
    assert 1e-7 < np.max(np.abs(r.states()[k])) / x0, "the fixed grid stalls at a residual the tau grid goes far below"
    summary = r.summary()
    assert "steps to T(1 - 1e-09): 500 (at t = 0.5" in summary


CASES = [
    # (scenario, mode, overrides, schedule settings) — the schedules of the scenarios' [validation] tables;
    # the infinite-horizon modes run to 3 s (their gain k mu(t) = k e^t makes 10 s take 130,000 steps).
    ("wing-rock", None, [], dict(dtau=0.15, h_max=0.002)),
    ("wing-rock", "exponential", ["stop_time=3"], dict(h_max=0.002)),
    ("wing-rock", "super-exponential", ["stop_time=3"], dict(h_max=0.002)),
    ("wing-rock", "asymptotic", ["stop_time=3"], dict(h_max=0.002)),
    ("benchmark", None, [], dict(dtau=0.03, h_max=0.0005)),
]


@pytest.mark.parametrize(
    "name, mode, overrides, settings", CASES, ids=[f"{c[0]}-{c[1] or 'prescribed'}" for c in CASES]
)
def test_cosimulation_within_reference_bands(fmu_dir, name, mode, overrides, settings):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        r = cosim.run(name, mode=mode, overrides=overrides, fmu_dir=fmu_dir, **settings)
    assert r.ok, r.failure
    comparison = r.compare(simulate_reference(r.experiment))
    outside = {k: v for k, v in comparison.bands.items() if v[0]}
    assert not outside, comparison.table()
    assert {"x1", "u", "rho_hat", "delta_hat", "theta_hat_1"} <= set(comparison.bands)


def test_result_api_writes_csv_and_png(wing_default, tmp_path):
    from fmpy.util import read_csv

    csv = wing_default.to_csv(tmp_path / "r.csv")
    back = read_csv(str(csv))
    assert back.dtype.names[0] == "time" and len(back) == len(wing_default.data)
    np.testing.assert_array_equal(back["time"], wing_default.data["time"])
    png = wing_default.plot(tmp_path / "r.png")
    assert png.stat().st_size > 10_000


def test_overrides_reach_the_fmus(fmu_dir):
    """--set values become FMU start values (T, x0) without rebuilding the FMUs."""
    r = cosim.run("wing-rock", overrides=["T=0.8", "plant.x0=[0.5, 0.0]"], fmu_dir=fmu_dir)
    assert r.ok
    assert r.data["x1"][0] == 0.5
    assert r.marks["end_of_prescribed_phase"] == 0.8 * (1 - 1e-9)
    assert sorted(p.name for p in fmu_dir.glob("*.fmu")) == [
        "Benchmark.fmu",
        "BenchmarkController.fmu",
        "WingRock.fmu",
        "WingRockController.fmu",
    ]


def test_scenario_from_loaded_object(fmu_dir):
    scn = load_scenario("wing-rock", overrides=[("stop_time", 0.6)])
    r = cosim.run(scn, fmu_dir=fmu_dir)
    assert r.ok and r.data["time"][-1] == 0.6
