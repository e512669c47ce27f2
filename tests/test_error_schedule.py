"""The error-controlled schedule: step doubling with rollback through the FMUs' state.

* Rolling the whole loop (controller + plant) back to a saved FMU state and re-running a
  step gives bit-identical outputs — what rejecting and retrying a step relies on.
* The schedule's step-size logic: grows Δτ where the error is small, shrinks it on a
  rejection, never passes T(1 − δ), and counts what it did.
* On both paper examples the error-controlled co-simulation lands on T(1 − δ) inside the
  monolithic reference's bands with fewer steps than the τ-uniform schedule that is also
  inside them (the `[validation]` schedule).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from ptac_cosim import cosim
from ptac_cosim.fmi import FmuInstance
from ptac_cosim.scenario import load_scenario
from ptac_cosim.schedules import ErrorControlled, make_schedule


def test_loop_rollback_is_bit_identical(fmu_dir):
    ctrl = FmuInstance(fmu_dir / "WingRockController.fmu", "ctrl")
    plant = FmuInstance(fmu_dir / "WingRock.fmu", "plant")
    try:
        ctrl.initialize()
        plant.initialize()
        outs_c, outs_p = ctrl.names("output"), plant.names("output")

        def exchange():
            x = plant.get_real(["x1", "x2"])
            ctrl.set({"x1": x[0], "x2": x[1]})
            (u,) = ctrl.get_real(["u"])
            plant.set({"u": u})
            return ctrl.get_real(outs_c) + plant.get_real(outs_p)

        t, h = 0.0, 0.01
        for _ in range(20):
            exchange()
            ctrl.do_step(t, h)
            plant.do_step(t, h)
            t += h
        at_t = exchange()
        saved = (ctrl.get_state(), plant.get_state())
        runs = []
        for _ in range(3):
            for inst, state in zip((ctrl, plant), saved, strict=True):
                inst.set_state(state)
            assert exchange() == at_t
            for k in range(4):  # a few steps of unequal size, across the switch of phase
                step = h * (k + 1) / 3
                ctrl.do_step(t + k * h, step)
                plant.do_step(t + k * h, step)
                runs.append(exchange())
        n = len(runs) // 3
        assert runs[:n] == runs[n : 2 * n] == runs[2 * n :]  # bit for bit (float equality)
        assert len({tuple(r) for r in runs[:n]}) == n  # and the steps did change something
        for inst, state in zip((ctrl, plant), saved, strict=True):
            inst.free_state(state)
    finally:
        ctrl.free()
        plant.free()


def test_fmu_instance_state_round_trip(fmu_dir):
    """get_state / set_state / free_state wrap fmi2Get/Set/FreeFMUstate: a step undone by
    set_state and taken again gives the same outputs, bit for bit."""
    plant = FmuInstance(fmu_dir / "WingRock.fmu", "plant")
    try:
        plant.initialize()
        plant.set({"u": 0.3})
        outs = plant.names("output")
        before = plant.get_real(outs)
        state = plant.get_state()
        plant.do_step(0.0, 0.05)
        after = plant.get_real(outs)
        assert after != before
        plant.set_state(state)
        assert plant.get_real(outs) == before
        plant.do_step(0.0, 0.05)
        assert plant.get_real(outs) == after
        plant.free_state(state)
    finally:
        plant.free()


def test_schedule_logic():
    s = ErrorControlled(T=1.0, delta=1e-6, h_max=0.5, dtau0=0.1)
    s.start(0.0, 2.0)
    assert s.controls(0.0)
    t1 = s.next_time(0, 0.0, {})
    assert t1 == pytest.approx(-math.expm1(-0.1))
    s.accept(t1, 0.0, {"x1": 1.0})
    assert s.dtau == pytest.approx(0.2)  # err = 0: the largest growth
    assert s.reject(4.0) and s.dtau == pytest.approx(0.2 * 0.9 * 0.5)  # 0.9 err^(-1/2)
    assert s.error({("p", "x1"): 1.0}, {("p", "x1"): 1.0 + 1e-3}) == pytest.approx(
        1e-3 / (1e-2 * 1.001 + 1e-4 * 1.001),
        rel=1e-9,  # atol is relative to the peak, here 1.001
    )
    assert s.error({("c", "h_next"): 1.0}, {("c", "h_next"): 5.0}) == 0.0  # ignored
    assert s.error({("p", "x1"): 1.0}, {("p", "x1"): math.nan}) == math.inf
    s.dtau = 5.0  # a step that would pass T(1 − δ) lands on it exactly
    assert s.next_time(1, 1.0 - 2e-6, {}) == 1.0 - 1e-6
    s.dtau = s.dtau_min
    assert not s.reject(10.0) and s.counts["forced"] == 1
    with pytest.raises(ValueError, match="growth"):
        ErrorControlled(T=1.0, delta=1e-6, h_max=0.05, growth=1.0)


def _outside(result, reference) -> dict:
    return {k: v[0] for k, v in result.compare(reference).bands.items() if v[0]}


@pytest.mark.parametrize("name", ["wing-rock", "benchmark"])
def test_error_schedule_fewer_steps_within_bands(fmu_dir, name):
    scn = load_scenario(name)
    T, delta = scn.params.T, scn.delta
    err = cosim.run(name, schedule="error", fmu_dir=fmu_dir)
    assert err.ok and err.cosim.marks["end_of_prescribed_phase"] == T * (1 - delta)
    counts = err.cosim.step_counts
    assert counts["accepted"] > 0 and counts["rejected"] > 0  # it did control something
    ref = err.reference()
    assert _outside(err, ref) == {}
    val = scn.data["validation"]
    tau = cosim.run(name, schedule="tau", dtau=val["dtau"], h_max=val["h_max"], fmu_dir=fmu_dir)
    assert _outside(tau, ref) == {}
    end = T * (1 - delta) * (1 - 1e-15)
    n_err, n_tau = err.cosim.steps_to(end), tau.cosim.steps_to(end)
    assert 0 < n_err < n_tau, (n_err, n_tau)  # measured: wing rock 199 vs 358, benchmark 557 vs 4498
    k = err.cosim.steps_to(end) + 1
    x = np.array([err.data[f"x{i + 1}"][k] for i in range(scn.plant.n)])
    assert np.max(np.abs(x)) <= float(val["x_tol"]) * max(abs(v) for v in scn.x0)


def test_error_schedule_is_for_the_prescribed_mode():
    with pytest.raises(ValueError, match="prescribed-time mode only"):
        make_schedule("error", T=1.0, delta=1e-9, dtau=0.1, h_max=0.01, prescribed=False)


def test_hinted_schedule_takes_the_scenarios_step_settings(fmu_dir):
    # the controller's h_next follows the scenario's [cosim] dtau and h_max (0.2, 0.01 for wing
    # rock): 315 steps to T(1 - 1e-9); with dtau 0.05 (the FMU's own default) it takes 500
    r = cosim.run("wing-rock", schedule="hinted", fmu_dir=fmu_dir)
    T = r.scenario.params.T
    n = r.cosim.steps_to(T * (1 - 1e-9) * (1 - 1e-15))
    assert r.ok and 0 < n <= 350, n
    assert float(np.max(np.abs(r.data["h"]))) <= 0.01 + 1e-15
