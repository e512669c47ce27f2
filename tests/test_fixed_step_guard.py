"""The controller FMU in a fixed-step importer: the guard that ends the prescribed-time phase early.

An importer that only offers a constant step h drives the loop into its sampled-data
instability approaching T (h·kμ → ∞). The guard ends the phase (u = 0, estimators frozen)
once the next step, taken equal to the last two, would cover more than 1 − e^{−guard_dtau}
of the remaining time; it warns once with the time and the residual ‖x‖.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from ptac_cosim.config.experiment import Experiment
from ptac_cosim.config.scenario import load_scenario
from ptac_cosim.core.stepping import GUARD_DTAU, fixed_step_guard_trips
from ptac_cosim.cosim.schedules import make_schedule
from ptac_cosim.cosim.system import CONTROLLER, PLANT, default_record, experiment_system
from ptac_cosim.fmus.parameters import controller_starts, plant_starts


def test_guard_rule():
    T = 1.0
    limit = -math.expm1(-GUARD_DTAU)  # share of T - t a step may cover
    t = 1.0 - 0.01 / limit  # here h = 0.01 covers exactly the admitted share
    assert not fixed_step_guard_trips(t - 1e-6, T, 0.01, 0.01)
    assert fixed_step_guard_trips(t + 1e-6, T, 0.01, 0.01)
    assert not fixed_step_guard_trips(t + 1e-6, T, 0.01, 0.02)  # a shrinking schedule: not fixed-step
    assert not fixed_step_guard_trips(t + 1e-6, T, 0.01, None)  # fewer than two steps seen
    assert fixed_step_guard_trips(0.995, T, 0.01, 0.01)  # the step would overshoot T: Δτ = ∞
    assert not fixed_step_guard_trips(1.0, T, 0.01, 0.01)  # at or past T the law is off anyway
    assert fixed_step_guard_trips(0.9, T, 0.01, 0.01, dtau_limit=0.05)
    assert not fixed_step_guard_trips(0.9, T, 0.01, 0.01, dtau_limit=0.2)


def run_fixed(fmu_dir, name: str, division: int, **controller_start):
    scn = load_scenario(name)
    T = scn.params.T
    exp = Experiment.from_scenario(scn)
    system = experiment_system(exp, fmu_dir=fmu_dir)
    # the experiment's values without the schedule's (the fixed schedule plays an importer that tells nothing)
    start = {CONTROLLER: {**controller_starts(exp), **controller_start}, PLANT: plant_starts(exp)}
    h = T / division
    sched = make_schedule("fixed", T=T, delta=scn.delta, dtau=0.1, h_max=h, h=h, prescribed=True)
    res = system.run(sched, stop_time=scn.stop_time, record=default_record(system), start_values=start)
    names = [n for n in res.data.dtype.names if n.split(".")[-1].startswith("x")]
    norm = np.linalg.norm(np.column_stack([res.data[n] for n in names]), axis=1)
    guard = [r.message for r in res.logs.get(CONTROLLER, []) if "fixed-step guard" in r.message]
    return scn, res, norm, guard


@pytest.mark.parametrize("discretisation", ["emulation", "implicit"])
def test_wing_rock_fixed_step_t_over_100_guard_on_stays_finite_and_bounded(fmu_dir, discretisation):
    scn, res, norm, guard = run_fixed(fmu_dir, "wing-rock", 100, discretisation=discretisation)
    T, d = scn.params.T, res.data
    assert res.status == "finished"
    assert np.all(np.isfinite(d["u"])) and np.all(np.isfinite(norm))
    assert len(guard) == 1, guard  # warned once
    t_trip = float(guard[0].split("t = ")[1].split(" ")[0])
    assert 0.9 * T < t_trip < T
    assert "residual ||x|| = " in guard[0] and "guard_dtau = 0.3" in guard[0]
    after = d["time"] >= t_trip
    assert np.all(d["u"][after] == 0.0)  # u = 0 from the trip on
    for est in ("theta_hat_1", "theta_hat_2", "delta_hat", "rho_hat"):
        assert np.all(d[est][after] == d[est][after][0]), est  # estimators frozen
    near = (d["time"] >= 0.8 * T) & (d["time"] < T)
    assert np.max(np.abs(d["u"][near])) < 0.1 * np.max(np.abs(d["u"]))  # no growth of u near T
    _, res_off, norm_off, guard_off = run_fixed(
        fmu_dir, "wing-rock", 100, fixed_step_guard=False, discretisation=discretisation
    )
    k_on = int(np.flatnonzero(np.isclose(d["time"], T))[0])
    k_off = int(np.flatnonzero(np.isclose(res_off.data["time"], T))[0])
    assert guard_off == []
    if discretisation == "emulation":  # the guard helps the emulated law: its residual at T is smaller
        assert norm[k_on] < 0.1 * norm_off[k_off]
    else:  # the step-aware law needs no guard at h = T/100: it ends closer to 0 without it
        assert norm_off[k_off] < norm[k_on] < 1e-2 * norm[0]


def test_benchmark_fixed_step_guard_off_blows_up_on_stays_safe(fmu_dir):
    _, off, _, _ = run_fixed(fmu_dir, "benchmark", 100, fixed_step_guard=False, discretisation="emulation")
    assert off.status == "discarded"  # the sampled loop diverged until a value went non-finite
    for discretisation in ("emulation", "implicit"):
        scn, on, norm, guard = run_fixed(fmu_dir, "benchmark", 100, discretisation=discretisation)
        assert on.status == "finished" and len(guard) == 1
        assert np.all(np.isfinite(on.data["u"])) and np.max(np.abs(on.data["u"])) < 20.0
        assert norm[-1] < norm[0]


def test_benchmark_fixed_step_step_aware_law_stays_bounded_without_the_guard(fmu_dir):
    scn, off, norm, guard = run_fixed(fmu_dir, "benchmark", 100, fixed_step_guard=False)
    assert off.status == "finished" and guard == []
    assert np.all(np.isfinite(off.data["u"])) and norm[-1] < 1e-2 * norm[0]


def test_shrinking_schedules_never_trip_the_guard(fmu_dir):
    scn = load_scenario("wing-rock")
    system = experiment_system(Experiment.from_scenario(scn), fmu_dir=fmu_dir)
    sched = make_schedule("tau", T=scn.params.T, delta=scn.delta, dtau=0.2, h_max=0.01, prescribed=True)
    res = system.run(sched, stop_time=scn.stop_time, record=default_record(system))
    assert res.status == "finished"
    assert not [r for r in res.logs.get(CONTROLLER, []) if "fixed-step guard" in r.message]
