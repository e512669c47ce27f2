"""Communication-step schedules: exact counter-based grids, the τ-uniform landing on T(1 − δ),
the hinted schedule, parameter validation and a property test of the τ-uniform grid.

Every grid is produced the way the master drives a schedule (``t = next_time(k, t, outputs)``
from ``t0``), and every "exactly" is an ``==`` comparison: the points come from integer
counters, never from ``t += h``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from ptac_cosim.core.errors import ParameterError
from ptac_cosim.cosim.schedules import (
    SCHEDULES,
    ErrorControlled,
    Fixed,
    Hinted,
    StepSchedule,
    TauUniform,
    make_schedule,
)
from ptac_cosim.cosim.stepper import RunStopped

NAN, INF = float("nan"), float("inf")


def tail_grid(t_end: float, T: float, stop: float, h_max: float) -> list[float]:
    """After T(1 − δ) by its definition: one step onto T, then the largest equal step ≤ h_max
    landing on stop."""
    if stop == T:
        return [t_end, T]
    n = max(1, math.ceil((stop - T) / h_max - 1e-9))
    h = (stop - T) / n
    return [t_end] + [T + m * h for m in range(n)] + [stop]


def drive(sched, t0: float, stop: float, outputs=None, max_steps: int = 2_000_000) -> list[float]:
    """The grid as the master walks it; ``outputs`` is a mapping or a function of t."""
    sched.start(t0, stop)
    t, grid, k = t0, [t0], 0
    while t < stop:
        outs = outputs(t) if callable(outputs) else (outputs or {})
        t_next = sched.next_time(k, t, outs)
        assert t_next > t, f"step {k}: next point {t_next!r} not after {t!r}"
        grid.append(t_next)
        t, k = t_next, k + 1
        assert k < max_steps
    return grid


def switch_distance(dtau: float, h_max: float) -> float:
    """D = h_max / (1 − e^{−Δτ}): the τ rule allows h_max exactly at T − t = D."""
    return h_max / (1.0 - math.exp(-dtau))


def tau_phases(grid: list[float], t0: float, h_max: float, t_end: float):
    """Split a τ-uniform grid: phase-1 points (the prefix equal to t0 + i·h_max), the index of
    T(1 − δ), and the rest."""
    i = 0
    while i + 1 < len(grid) and grid[i + 1] == t0 + (i + 1) * h_max and grid[i + 1] < t_end:
        i += 1
    return i, grid.index(t_end)


# ---------------------------------------------------------------------------- Fixed
@pytest.mark.parametrize(
    "t0, h, stop",
    [(0.0, 0.1, 1.0), (0.0, 0.01, 0.5), (0.3, 0.07, 1.0), (-1.0, 0.013, 2.5), (0.0, 1 / 3, 2.0)],
)
def test_fixed_grid_is_t0_plus_i_h(t0, h, stop):
    grid = drive(Fixed(h), t0, stop)
    n = len(grid) - 1
    expected = [t0 + i * h for i in range(n)] + [stop]
    assert np.array_equal(grid, expected)
    assert grid[-1] == stop
    assert all(t0 + i * h < stop for i in range(n))  # no point beyond the stop time
    assert t0 + n * h >= stop or stop - (t0 + n * h) < 1e-6 * h  # the last step was clamped, not skipped


def test_fixed_no_drift_over_1000_steps():
    grid = drive(Fixed(0.1), 0.0, 100.0)
    assert len(grid) == 1001
    assert grid[1000] == 100.0
    assert all(grid[i] == i * 0.1 for i in range(1001))
    drifted, t = [0.0], 0.0
    for _ in range(1000):
        t += 0.1
        drifted.append(t)
    assert drifted[1000] != 100.0  # what `t += h` would have given (the grid above does not)


def test_fixed_last_step_stretched_over_a_sliver():
    grid = drive(Fixed(1.0), 0.0, 3.0 + 1e-7)
    assert grid == [0.0, 1.0, 2.0, 3.0 + 1e-7]
    grid = drive(Fixed(1.0), 0.0, 3.5)  # a real last step is kept
    assert grid == [0.0, 1.0, 2.0, 3.0, 3.5]


def test_fixed_restart_resets_counter():
    sched = Fixed(0.25)
    first = drive(sched, 0.0, 1.0)
    assert drive(sched, 0.0, 1.0) == first == [0.0, 0.25, 0.5, 0.75, 1.0]


# ---------------------------------------------------------------------------- TauUniform
TAU_CASES = [
    # dtau, h_max, T, delta, t0, stop
    (0.2, 0.01, 0.5, 1e-9, 0.0, 1.0),  # the wing-rock [cosim] defaults
    (0.15, 0.002, 0.5, 1e-9, 0.0, 1.0),  # the wing-rock [validation] schedule
    (0.05, 0.05, 2.0, 1e-6, 0.0, 4.0),
    (0.3, 0.5, 1.0, 1e-3, 0.0, 1.0),  # no phase-1 step (D > T); stop time = T
    (0.1, 0.01, 1.5, 1e-12, 0.2, 3.3),
]


@pytest.mark.parametrize("dtau, h_max, T, delta, t0, stop", TAU_CASES)
def test_tau_uniform_phases(dtau, h_max, T, delta, t0, stop):
    sched = TauUniform(dtau, h_max, T=T, delta=delta)
    grid = drive(sched, t0, stop)
    t_end = T * (1 - delta)
    assert sched.t_end == t_end and sched.marks == {"end_of_prescribed_phase": t_end}
    assert t_end in grid  # == comparison
    s, e = tau_phases(grid, t0, h_max, t_end)
    D = switch_distance(dtau, h_max)

    # phase 1: exactly t0 + i·h_max, each taken where the τ rule allows at least h_max
    assert grid[: s + 1] == [t0 + i * h_max for i in range(s + 1)]
    for t in grid[:s]:
        assert (T - t) * (1 - math.exp(-dtau)) >= h_max
    assert T - (grid[s] + h_max) < D  # the next h_max point would be inside the τ region

    # phase 2: exactly T − (T − t_s) e^{−j Δτ'}, Δτ' ≤ Δτ, J minimal, the J-th point T(1 − δ)
    t_s = grid[s]
    J = e - s
    span = math.log((T - t_s) / (T * delta))
    dtau_eff = span / J
    assert dtau_eff <= dtau * (1 + 1e-12)
    assert J == 1 or span / (J - 1) > dtau  # the fewest steps that keep Δτ' ≤ Δτ
    for j in range(1, J):
        assert grid[s + j] == T - (T - t_s) * math.exp(-j * dtau_eff), j
    assert grid[e] == t_end
    for t, t1 in zip(grid[s:e], grid[s + 1 : e + 1], strict=True):
        assert t1 - t <= (T - t) * (1 - math.exp(-dtau)) * (1 + 1e-12)

    # phase 3: exactly T(1 − δ) + m·h (h ≤ h_max, equal steps), the last point exactly the stop time
    assert grid[e:] == tail_grid(t_end, T, stop, h_max)
    assert max(np.diff(grid[e:])) <= h_max * (1 + 1e-9)
    assert np.all(np.diff(grid) > 0)


@pytest.mark.parametrize("dtau, h_max, T, delta, t0, stop", TAU_CASES[:2])
def test_tau_uniform_steps_never_exceed_h_max(dtau, h_max, T, delta, t0, stop):
    grid = drive(TauUniform(dtau, h_max, T=T, delta=delta), t0, stop)
    steps = np.diff(grid)
    k = int(np.argmax(steps))
    assert steps[k] <= h_max * (1 + 1e-12), f"step {steps[k]!r} from t = {grid[k]!r} > h_max = {h_max}"


def test_tau_uniform_steps_grow_like_log_one_over_delta():
    dtau, h_max, T = 0.2, 0.01, 0.5
    steps = {}
    for delta in (1e-3, 1e-6, 1e-9):
        grid = drive(TauUniform(dtau, h_max, T=T, delta=delta), 0.0, 1.0)
        steps[delta] = grid.index(T * (1 - delta))
    per_decade3 = math.log(1000) / dtau  # 34.5 steps per factor 1000 in δ
    assert abs(steps[1e-9] - steps[1e-6] - per_decade3) <= 1
    assert abs(steps[1e-6] - steps[1e-3] - per_decade3) <= 1
    assert steps[1e-9] < 200  # a fixed step of Tδ would need 1e9


def test_tau_uniform_restart_gives_the_same_grid():
    sched = TauUniform(0.2, 0.01, T=0.5, delta=1e-9)
    assert drive(sched, 0.0, 1.0) == drive(sched, 0.0, 1.0)


@pytest.mark.parametrize("kind", ["tau", "hinted"])
def test_start_after_end_of_prescribed_phase(kind):
    """A run that starts in the non-stop phase steps by h_max from the start."""
    sched = TauUniform(0.2, 0.1, T=0.5, delta=1e-3) if kind == "tau" else Hinted(0.1, T=0.5, delta=1e-3)
    grid = drive(sched, 0.6, 1.0, {"h_next": 0.05})
    assert grid[0] == 0.6 and grid[-1] == 1.0 and np.all(np.diff(grid) > 0)
    assert all(g > 0.5 for g in grid)


@pytest.mark.parametrize(
    "dtau, h_max, T, delta",
    [(1.0, 1e-4, 10.0, 0.012345), (0.2, 5e-4, 0.5, 0.012345), (0.5, 1e-3, 1.0, 0.0123456)],
)
def test_tau_uniform_lands_on_end_when_h_max_is_small(dtau, h_max, T, delta):
    assert switch_distance(dtau, h_max) < T * delta  # the region of the bug
    grid = drive(TauUniform(dtau, h_max, T=T, delta=delta), 0.0, 2 * T)
    assert T * (1 - delta) in grid


def test_tau_uniform_no_sliver_before_end_of_prescribed_phase():
    """A phase-1 point just short of T(1 − δ) is replaced by T(1 − δ) itself (at most 1e-3·h_max
    further than h_max), so no sliver step precedes T(1 − δ)."""
    T, h_max = 1.0, 1 / 1024
    t_s = 1 - 10 / 1024  # a phase-1 point: T - t_s = 10 h_max
    dtau = -math.log(1 - h_max / ((T - t_s) * (1 - 0.5e-9)))  # D just below T - t_s
    delta = (T - t_s) * (1 - 1e-9)  # T(1 - δ) just after t_s
    assert T - t_s >= switch_distance(dtau, h_max) > T * delta
    grid = drive(TauUniform(dtau, h_max, T=T, delta=delta), 0.0, 2.0)
    e = grid.index(T * (1 - delta))
    assert t_s not in grid
    last = grid[e] - grid[e - 1]
    assert h_max <= last <= h_max * (1 + 1e-3)
    assert min(np.diff(grid[: e + 1])) >= h_max * (1 - 1e-12)


@pytest.mark.parametrize("delta", [1e-17, 3e-16])
def test_tau_uniform_delta_below_float_resolution(delta):
    T = 0.5
    try:
        sched = TauUniform(0.2, 0.01, T=T, delta=delta)
    except ParameterError as exc:  # an acceptable fix: refuse such a delta up front
        assert exc.name == "delta"
        return
    grid = drive(sched, 0.0, 1.0)  # or: a strictly increasing grid landing on T(1 - δ) < T
    assert T * (1 - delta) < T and T * (1 - delta) in grid


# ---------------------------------------------------------------------------- Hinted
def test_hinted_follows_hint_caps_and_lands():
    T, delta, h_max = 0.5, 1e-6, 0.02
    t_end = T * (1 - delta)
    sched = Hinted(h_max, T=T, delta=delta)
    assert sched.marks == {"end_of_prescribed_phase": t_end}

    def hint(t):
        return {"h_next": 0.3 * (T - t) if t < T else 123.0}

    grid = drive(sched, 0.0, 1.0, hint)
    e = grid.index(t_end)
    for t, t1 in zip(grid[: e - 1], grid[1:e], strict=True):
        assert t1 == t + min(0.3 * (T - t), h_max)
    assert any(t1 - t == h_max for t, t1 in zip(grid[:e], grid[1:e], strict=False))  # capped early on
    assert any(t1 - t < h_max for t, t1 in zip(grid[:e], grid[1:e], strict=False))  # followed late
    last = grid[e - 1]
    assert grid[e] - last <= min(0.3 * (T - last), h_max)  # never past the hint, never past T(1 − δ)
    assert grid[e:] == tail_grid(t_end, T, 1.0, h_max)  # the hint is ignored after T(1 − δ)


def test_hinted_constant_hint_lands_exactly_without_sliver():
    T, delta, h_max = 0.5, 1e-9, 0.01
    t_end = T * (1 - delta)
    grid = drive(Hinted(h_max, T=T, delta=delta), 0.0, 0.6, {"h_next": 0.007})
    e = grid.index(t_end)
    for k in range(e - 1):
        assert grid[k + 1] == grid[k] + 0.007  # the hint, as given
    assert grid[e] - grid[e - 1] >= 1e-3 * 0.007  # no sliver before T(1 − δ)
    assert grid[e:] == tail_grid(t_end, T, 0.6, h_max)


def test_hinted_missing_hint_is_key_error():
    sched = Hinted(0.01, T=0.5, delta=1e-9)
    sched.start(0.0, 1.0)
    with pytest.raises(KeyError, match="h_next"):
        sched.next_time(0, 0.0, {"u": 1.0})
    custom = Hinted(0.01, hint="my_step")
    custom.start(0.0, 1.0)
    assert custom.next_time(0, 0.0, {"my_step": 0.001}) == 0.001
    with pytest.raises(KeyError, match="my_step"):
        custom.next_time(1, 0.001, {"h_next": 0.001})


@pytest.mark.parametrize("value", [NAN, INF, -INF, 0.0, -0.01], ids=["nan", "inf", "-inf", "zero", "negative"])
def test_hinted_bad_hint_is_value_error(value):
    sched = Hinted(0.01, T=0.5, delta=1e-9)
    sched.start(0.0, 1.0)
    with pytest.raises(ValueError, match="h_next"):
        sched.next_time(0, 0.0, {"h_next": value})


def test_hinted_infinite_horizon_never_lands_on_a_mark():
    sched = Hinted(0.01)
    assert sched.marks == {}
    T = 0.5
    grid = drive(sched, 0.0, 1.0, lambda t: {"h_next": 0.3 * abs(T - t) + 1e-4})
    for t, t1 in zip(grid[:-2], grid[1:-1], strict=True):
        assert t1 == t + min(0.3 * abs(T - t) + 1e-4, 0.01)
    assert grid[-1] == 1.0
    assert T * (1 - 1e-9) not in grid and T not in grid


# ---------------------------------------------------------------------------- bad parameters
BAD = {
    "dtau=0": (lambda: TauUniform(0.0, 0.01, T=0.5, delta=1e-9), "dtau"),
    "dtau<0": (lambda: TauUniform(-0.1, 0.01, T=0.5, delta=1e-9), "dtau"),
    "dtau=nan": (lambda: TauUniform(NAN, 0.01, T=0.5, delta=1e-9), "dtau"),
    "h_max=0": (lambda: TauUniform(0.2, 0.0, T=0.5, delta=1e-9), "h_max"),
    "h_max<0": (lambda: Hinted(-0.01), "h_max"),
    "h_max=inf": (lambda: TauUniform(0.2, INF, T=0.5, delta=1e-9), "h_max"),
    "delta=0": (lambda: TauUniform(0.2, 0.01, T=0.5, delta=0.0), "delta"),
    "delta<0": (lambda: TauUniform(0.2, 0.01, T=0.5, delta=-1.0), "delta"),
    "delta=1": (lambda: TauUniform(0.2, 0.01, T=0.5, delta=1.0), "delta"),
    "delta>1": (lambda: Hinted(0.01, T=0.5, delta=2.0), "delta"),
    "delta=nan": (lambda: Hinted(0.01, T=0.5, delta=NAN), "delta"),
    "T=0": (lambda: TauUniform(0.2, 0.01, T=0.0, delta=1e-9), "T"),
    "T<0": (lambda: Hinted(0.01, T=-0.5, delta=1e-9), "T"),
    "h=nan": (lambda: Fixed(NAN), "h"),
    "h=0": (lambda: Fixed(0.0), "h"),
    "h=str": (lambda: Fixed("fast"), "h"),
    "tau not prescribed": (
        lambda: make_schedule("tau", T=0.5, delta=1e-9, dtau=0.2, h_max=0.01, prescribed=False),
        "schedule",
    ),
    "unknown kind": (lambda: make_schedule("adaptive", T=0.5, delta=1e-9, dtau=0.2, h_max=0.01), "schedule"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_parameters(case):
    make, culprit = BAD[case]
    with pytest.raises(ParameterError) as info:
        make()
    assert info.value.name == culprit
    assert str(info.value).startswith(f"{culprit} = ")


@pytest.mark.parametrize("stop", [0.0, -1.0, NAN])
@pytest.mark.parametrize("sched", [Fixed(0.1), TauUniform(0.2, 0.01, T=0.5, delta=1e-9), Hinted(0.01)])
def test_stop_time_not_after_start(sched, stop):
    with pytest.raises(ParameterError) as info:
        sched.start(0.0, stop)
    assert info.value.name == "stop_time"


def test_make_schedule_kinds():
    kw = dict(T=0.5, delta=1e-9, dtau=0.2, h_max=0.01)
    assert isinstance(make_schedule("tau", **kw), TauUniform)
    fixed = make_schedule("fixed", **kw)
    assert isinstance(fixed, Fixed) and fixed.h == 0.01
    assert make_schedule("fixed", h=0.003, **kw).h == 0.003
    assert make_schedule("hinted", **kw).marks == {"end_of_prescribed_phase": 0.5 * (1 - 1e-9)}
    assert make_schedule("hinted", prescribed=False, **kw).marks == {}
    assert isinstance(make_schedule("fixed", prescribed=False, **kw), Fixed)


# ---------------------------------------------------------------------------- the registry
def test_registry_names_the_classes_in_cli_order():
    assert list(SCHEDULES) == ["tau", "fixed", "hinted", "error"]
    assert SCHEDULES == {"tau": TauUniform, "fixed": Fixed, "hinted": Hinted, "error": ErrorControlled}
    assert all(cls.name == name and issubclass(cls, StepSchedule) for name, cls in SCHEDULES.items())
    assert "tau" in SCHEDULES and "adaptive" not in SCHEDULES
    assert ", ".join(SCHEDULES) == "tau, fixed, hinted, error"


@pytest.mark.parametrize("name", ["tau", "fixed", "hinted", "error"])
@pytest.mark.parametrize("prescribed", [True, False])
def test_make_schedule_is_the_registrys_from_settings(name, prescribed):
    kw = dict(T=0.5, delta=1e-9, dtau=0.2, h_max=0.01, h=None, prescribed=prescribed)
    try:
        expected = SCHEDULES[name].from_settings(**kw)
    except ParameterError as exc:  # tau and error: the prescribed-time mode only
        assert name in ("tau", "error") and not prescribed and exc.name == "schedule" and exc.value == name
        with pytest.raises(ParameterError, match="prescribed-time mode only"):
            make_schedule(name, **kw)
        return
    made = make_schedule(name, **kw)
    made.start(0.0, 1.0)
    expected.start(0.0, 1.0)
    assert type(made) is type(expected) and made.describe() == expected.describe()
    assert made.marks == expected.marks


def test_make_schedule_looks_up_the_registry(monkeypatch):
    class Custom(Fixed):
        name = "custom"

    monkeypatch.setitem(SCHEDULES, "custom", Custom)
    made = make_schedule("custom", T=0.5, delta=1e-9, dtau=0.2, h_max=0.01, h=0.02)
    assert type(made) is Custom and made.h == 0.02


@pytest.mark.parametrize("kind", ["adaptive", "", "Tau", None, 3])
def test_unknown_schedule_names_the_value_and_the_choices(kind):
    with pytest.raises(ParameterError) as info:
        make_schedule(kind, T=0.5, delta=1e-9, dtau=0.2, h_max=0.01)
    assert info.value.name == "schedule"
    assert str(info.value) == f"schedule = {kind!r}: must be one of tau, fixed, hinted, error"


# ---------------------------------------------------------------------------- advance
class RecordingStepper:
    """A stand-in for the master's Stepper: records the calls, holds no FMU."""

    def __init__(self) -> None:
        self.calls: list[tuple] = []

    def step(self, t: float, t_next: float) -> None:
        self.calls.append(("step", t, t_next))

    def exchange(self, t: float) -> dict:
        self.calls.append(("exchange", t))
        return {}

    def save(self):
        raise AssertionError("an open-loop schedule saves no state")

    restore = free = save


def test_advance_steps_to_the_proposed_point():
    sched, stepper = Fixed(0.25), RecordingStepper()
    sched.start(0.0, 1.0)
    t, k = 0.0, 0
    while t < 1.0:
        t_next = sched.advance(stepper, k, t, {})
        assert stepper.calls[-1] == ("step", t, t_next)
        t, k = t_next, k + 1
    grid = drive(Fixed(0.25), 0.0, 1.0)
    assert stepper.calls == [("step", a, b) for a, b in zip(grid[:-1], grid[1:], strict=True)]
    assert grid == [0.0, 0.25, 0.5, 0.75, 1.0]


def test_advance_proposal_failures_are_master_schedule_failures():
    stepper = RecordingStepper()
    sched = Hinted(0.01)
    sched.start(0.0, 1.0)
    with pytest.raises(RunStopped) as info:  # KeyError: the hint is not among the outputs
        sched.advance(stepper, 0, 0.0, {})
    f = info.value.failure
    assert (f.kind, f.instance, f.call, f.time) == ("error", "master", "schedule", 0.0)
    assert "h_next" in f.message
    with pytest.raises(RunStopped) as info:  # ValueError: a bad hint
        sched.advance(stepper, 0, 0.5, {"h_next": -1.0})
    assert info.value.failure.call == "schedule" and info.value.failure.time == 0.5
    assert "finite step > 0" in info.value.failure.message

    class Stuck(Fixed):
        def _next(self, k, t, outputs):
            return t

    stuck = Stuck(0.1)
    stuck.start(0.0, 1.0)
    with pytest.raises(RunStopped) as info:  # a point not after t
        stuck.advance(stepper, 0, 0.3, {})
    assert info.value.failure.call == "schedule"
    assert info.value.failure.message == "next point 0.3 is not after t"
    assert stepper.calls == []  # nothing was stepped


# ---------------------------------------------------------------------------- property
@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(
    T=st.floats(0.1, 10.0),
    log_delta=st.floats(-12.0, -2.0),
    dtau=st.floats(0.01, 1.0),
    log_h_max=st.floats(-4.0, 0.0),
    stop_factor=st.floats(1.0, 3.0),
)
def test_tau_uniform_grid_property(T, log_delta, dtau, log_h_max, stop_factor):
    delta, h_max = 10.0**log_delta, 10.0**log_h_max
    stop = T * stop_factor
    # outside this region phase 1 overshoots T(1 − δ): see test_tau_uniform_lands_on_end_when_h_max_is_small
    assume(switch_distance(dtau, h_max) > T * delta)
    assume((stop - T) / h_max < 1e5)  # bound the non-stop tail's length
    sched = TauUniform(dtau, h_max, T=T, delta=delta)
    grid = drive(sched, 0.0, stop)
    t_end = T * (1 - delta)
    steps = np.diff(grid)
    assert np.all(steps > 0)
    assert t_end in grid
    assert grid[-1] == stop
    e = grid.index(t_end)
    for k in range(1, len(steps)):
        if k == e - 1:  # the step ending on T(1 − δ): see test_tau_uniform_no_sliver_before_end_of_prescribed_phase
            continue
        assert steps[k] >= 1e-6 * steps[k - 1], (k, grid[k], steps[k], steps[k - 1])


# ------------------------------------------------------------------ issue 21: the hint and the budget
def test_tau_uniform_honours_the_hint_and_replans_to_land_on_its_marks():
    """A hint shorter than the grid's step is the step; the grid starts again from there and still
    lands exactly on T(1 − δ) and T; the emulated law's hint (honours_hint False) is ignored."""
    T, delta, stop = 2.0, 1e-6, 2.5
    sched = make_schedule("tau", T=T, delta=delta, dtau=0.2, h_max=0.05)
    sched.start(0.0, stop)
    t, k, points = 0.0, 0, [0.0]
    while t < stop:
        hint = 0.003 if 0.5 <= t < 0.6 or 1.99 <= t < 1.999 else 1.0  # two stretches where the hint binds
        nxt = sched.propose(k, t, {"h_next": hint})
        assert nxt - t <= hint * (1 + 1e-3) + 1e-15, (t, nxt, hint)
        points.append(nxt)
        t, k = nxt, k + 1
    assert sched.hint_limited >= 30  # 0.1 / 0.003 steps in the first stretch alone
    assert T * (1 - delta) in points and T in points and points[-1] == stop
    ignoring = make_schedule("tau", T=T, delta=delta, dtau=0.2, h_max=0.05, honours_hint=False)
    ignoring.start(0.0, stop)
    assert ignoring.propose(0, 0.0, {"h_next": 0.003}) == 0.05 and ignoring.hint_limited == 0


def test_the_step_budget_stops_the_run_with_what_to_change():
    sched = make_schedule("tau", T=2.0, delta=1e-9, dtau=0.05, h_max=0.01)
    sched.start(0.0, 3.0)
    assert sched.grid_steps == 549 and sched.step_budget == 20 * 549  # the default: 20 x the tau grid's steps
    small = make_schedule("tau", T=2.0, delta=1e-9, dtau=0.05, h_max=0.01, step_budget=5)
    small.start(0.0, 3.0)
    t = 0.0
    for k in range(5):
        t = small.propose(k, t, {"h_next": 1e-4, "gain": 123.0})
    with pytest.raises(RunStopped) as stop:
        small.propose(5, t, {"h_next": 1e-4, "gain": 123.0})
    message = stop.value.failure.message
    assert stop.value.failure.call == "schedule" and f"t = {t!r}" in message
    for part in ("step budget of 5 steps", "h_next = 0.0001", "gain K = 123", "a larger T", "step_budget"):
        assert part in message, message
    with pytest.raises(ParameterError, match="step_budget"):
        make_schedule("tau", T=2.0, delta=1e-9, dtau=0.05, h_max=0.01, step_budget=0)


def test_every_configured_schedule_has_its_class():
    """The configuration's schedule names (checked before any FMU is built) are the classes'."""
    from ptac_cosim.config.settings import SCHEDULE_KINDS
    from ptac_cosim.cosim.schedules import SCHEDULES

    assert list(SCHEDULES) == list(SCHEDULE_KINDS)
    assert [SCHEDULES[n].name for n in SCHEDULE_KINDS] == list(SCHEDULE_KINDS)
