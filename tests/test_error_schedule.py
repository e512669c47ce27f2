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

from ptac_cosim.config.scenario import load_scenario
from ptac_cosim.cosim.master_types import Failure
from ptac_cosim.cosim.schedules import ErrorControlled, make_schedule
from ptac_cosim.cosim.stepper import RunStopped
from ptac_cosim.engines import run as cosim
from ptac_cosim.engines.simulation import simulate
from ptac_cosim.fmus.fmi import FmuInstance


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


class EulerStepper:
    """A stand-in for the master's Stepper: one explicit-Euler "FMU" x' = −a·x, whose doStep
    is refused (Discard, or an Error) for steps longer than ``refuse_above``."""

    def __init__(self, a: float, *, refuse_above: float = math.inf, kind: str = "discard") -> None:
        self.a, self.refuse_above, self.kind = a, refuse_above, kind
        self.x, self.time = 1.0, 0.0
        self.calls: list[tuple] = []
        self.live: list = []

    def save(self):
        token = [self.time, self.x]
        self.live.append(token)
        self.calls.append(("save", self.time))
        return token

    def restore(self, token) -> None:
        self.time, self.x = token
        self.calls.append(("restore", self.time))

    def free(self, token) -> None:
        self.live.remove(token)
        self.calls.append(("free", token[0]))

    def step(self, t: float, t_next: float) -> None:
        self.calls.append(("step", t, t_next))
        assert t == self.time
        if t_next - t > self.refuse_above:
            raise RunStopped(Failure(self.kind, "plant", "doStep", t, "step too long"))
        self.x *= 1.0 - self.a * (t_next - t)
        self.time = t_next

    def exchange(self, t: float) -> dict:
        self.calls.append(("exchange", t))
        return {("plant", "x1"): self.x}


def _verbs(calls) -> list[str]:
    return [c[0] for c in calls]


def test_advance_accepts_the_two_half_step_result():
    s = ErrorControlled(T=1.0, delta=1e-6, h_max=0.5, dtau0=0.01)
    s.start(0.0, 2.0)
    st = EulerStepper(1.0)
    t1 = s.advance(st, 0, 0.0, {})
    assert t1 == pytest.approx(-math.expm1(-0.01)) and t1 == 1.0 * -math.expm1(-0.01)
    mid = 0.5 * t1
    assert st.calls == [
        ("save", 0.0),
        ("step", 0.0, t1),
        ("exchange", t1),
        ("restore", 0.0),
        ("step", 0.0, mid),
        ("exchange", mid),
        ("step", mid, t1),
        ("exchange", t1),
        ("free", 0.0),
    ]
    assert st.x == (1.0 - mid) * (1.0 - (t1 - mid)) and st.time == t1  # the half-step result is kept
    assert s.counts == {"accepted": 1, "rejected": 0, "forced": 0} and st.live == []


def test_advance_rejects_restores_and_retries_smaller():
    s = ErrorControlled(T=1.0, delta=1e-6, h_max=0.5, dtau0=0.5)
    s.start(0.0, 2.0)
    st = EulerStepper(50.0)  # stiff: the first trial steps' error is far above 1
    t1 = s.advance(st, 0, 0.0, {})
    n = s.counts["rejected"]
    assert n > 0 and s.counts["accepted"] == 1
    trial = ["step", "exchange", "restore", "step", "exchange", "step", "exchange"]
    assert _verbs(st.calls) == ["save", *(trial + ["restore"]) * n, *trial, "free"]
    trials = [c[2] for c in st.calls if c[0] == "step" and c[1] == 0.0][::2]
    assert len(trials) == n + 1 and trials == sorted(trials, reverse=True) and trials[-1] == t1
    assert st.time == t1 and st.live == []


def test_advance_discard_is_a_rejection():
    s = ErrorControlled(T=1.0, delta=1e-6, h_max=0.5, dtau0=0.4)
    s.start(0.0, 2.0)
    st = EulerStepper(1e-3, refuse_above=0.05)
    dtau = s.dtau
    t1 = s.advance(st, 0, 0.0, {})
    assert t1 <= 0.05 and st.time == t1 and st.live == []
    assert s.counts == {"accepted": 1, "rejected": 2, "forced": 0}
    # each Discard: restore, then Δτ / 4 — trials of Δτ = 0.4 and 0.1 are refused, 0.025 passes
    assert st.calls[:5] == [
        ("save", 0.0),
        ("step", 0.0, -math.expm1(-dtau)),
        ("restore", 0.0),
        ("step", 0.0, -math.expm1(-dtau * 0.25)),
        ("restore", 0.0),
    ]
    assert t1 == -math.expm1(-dtau * 0.25 * 0.25)


def test_advance_discard_at_dtau_min_ends_the_run():
    s = ErrorControlled(T=1.0, delta=1e-6, h_max=0.5, dtau0=0.01, dtau_min=0.01)
    s.start(0.0, 2.0)
    st = EulerStepper(1.0, refuse_above=1e-6)
    with pytest.raises(RunStopped) as info:
        s.advance(st, 0, 0.0, {})
    assert info.value.failure.kind == "discard" and info.value.failure.call == "doStep"
    assert _verbs(st.calls) == ["save", "step", "restore", "free"] and st.live == []
    assert s.counts == {"accepted": 0, "rejected": 0, "forced": 1}


def test_advance_error_ends_the_run_without_retry():
    s = ErrorControlled(T=1.0, delta=1e-6, h_max=0.5, dtau0=0.1)
    s.start(0.0, 2.0)
    st = EulerStepper(1.0, refuse_above=1e-6, kind="error")
    with pytest.raises(RunStopped) as info:
        s.advance(st, 0, 0.0, {})
    assert info.value.failure.kind == "error"
    assert _verbs(st.calls) == ["save", "step", "free"] and st.live == []
    assert s.counts == {"accepted": 0, "rejected": 0, "forced": 0}


def test_advance_after_the_prescribed_phase_is_a_plain_step():
    s = ErrorControlled(T=1.0, delta=1e-3, h_max=0.25, dtau0=0.1)
    s.start(0.0, 2.0)
    st = EulerStepper(1.0)
    st.time = s.t_end
    assert not s.controls(s.t_end)
    assert s.advance(st, 5, s.t_end, {}) == 1.0  # onto T itself
    assert st.calls == [("step", s.t_end, 1.0)]


def _outside(result, reference) -> dict:
    return {k: v[0] for k, v in result.compare(reference).bands.items() if v[0]}


@pytest.mark.parametrize("name", ["wing-rock", "benchmark"])
def test_error_schedule_fewer_steps_within_bands(fmu_dir, name):
    scn = load_scenario(name)
    T, delta = scn.params.T, scn.delta
    err = cosim.run(name, schedule="error", fmu_dir=fmu_dir)
    assert err.ok and err.marks["end_of_prescribed_phase"] == T * (1 - delta)
    counts = err.step_counts
    assert counts["accepted"] > 0 and counts["rejected"] > 0  # it did control something
    ref = simulate(err.experiment, engine="reference")
    assert _outside(err, ref) == {}
    val = scn.data["validation"]
    tau = cosim.run(name, schedule="tau", dtau=val["dtau"], h_max=val["h_max"], fmu_dir=fmu_dir)
    assert _outside(tau, ref) == {}
    end = T * (1 - delta) * (1 - 1e-15)
    n_err, n_tau = err.steps_to(end), tau.steps_to(end)
    assert 0 < n_err < n_tau, (n_err, n_tau)  # measured: wing rock 199 vs 358, benchmark 557 vs 4498
    k = err.steps_to(end) + 1
    x = np.array([err.data[f"x{i + 1}"][k] for i in range(scn.plant.n)])
    assert np.max(np.abs(x)) <= float(val["x_tol"]) * max(abs(v) for v in scn.x0)


def test_error_schedule_is_for_the_prescribed_mode():
    with pytest.raises(ValueError, match="prescribed-time mode only"):
        make_schedule("error", T=1.0, delta=1e-9, dtau=0.1, h_max=0.01, prescribed=False)


def test_hinted_schedule_takes_the_scenarios_step_settings(fmu_dir):
    # the controller's h_next follows the scenario's [cosim] dtau and h_max (0.2, 0.01 for wing
    # rock): 315 steps to T(1 - 1e-9); with dtau 0.05 (the FMU's own default) it takes 500
    r = cosim.run("wing-rock", schedule="hinted", fmu_dir=fmu_dir)
    T = r.experiment.scenario.params.T
    n = r.steps_to(T * (1 - 1e-9) * (1 - 1e-15))
    assert r.ok and 0 < n <= 350, n
    assert float(np.max(np.abs(r.data["h"]))) <= 0.01 + 1e-15
