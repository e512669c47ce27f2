"""The master's hot path (issue 23): the exchange resolved once per system
(:class:`~ptac_cosim.cosim.stepper.ExchangePlan`), FMI calls bound to one value vector
(:meth:`~ptac_cosim.fmus.fmi.FmuInstance.reader`/``writer``), rows in a preallocated array
(:class:`~ptac_cosim.cosim.recorder.Recorder`) and the schedule's outputs read where they lie
(:class:`~ptac_cosim.cosim.recorder.PointOutputs`).

What it must keep: the Gauss–Seidel order and values (a plant whose outputs do not depend on its
input is not read again — six FMI calls a step on the native loop, as a hand-written fmpy loop),
every output readable by name by a schedule at its point, every committed row streamed,
``max_steps``, progress. The trajectories themselves are those of before: the golden outputs
(``tests/test_golden_outputs.py``) and the FMI 3.0 tests (``tests/test_fmi3.py``) compare them.
"""

from __future__ import annotations

import ctypes
import shutil
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from ptac_cosim.config.errors import ConfigurationError
from ptac_cosim.config.scenario import load_scenario
from ptac_cosim.cosim import master
from ptac_cosim.cosim.master import Connection
from ptac_cosim.cosim.recorder import PointOutputs, Recorder
from ptac_cosim.cosim.schedules import Fixed
from ptac_cosim.cosim.stepper import ExchangePlan, Stepper
from ptac_cosim.cosim.system import fmu_system
from ptac_cosim.fmus.fmi import FmuInstance
from ptac_cosim.fmus.native import build_native_fmu
from ptac_cosim.fmus.targets import scenario_targets

LOOP = [
    Connection("plant", "x1", "controller", "x1"),
    Connection("plant", "x2", "controller", "x2"),
    Connection("controller", "u", "plant", "u"),
]
OUTPUTS = {"controller": ["u", "h_next"], "plant": ["x1", "x2"]}
ORDER = ["controller", "plant"]


# ---------------------------------------------------------------------------- the plan
def test_plan_of_the_controller_plant_loop():
    plan = ExchangePlan(ORDER, LOOP, OUTPUTS, {"controller": True, "plant": False})
    assert plan.keys == (
        ("plant", "x1"),
        ("plant", "x2"),
        ("controller", "x1"),
        ("controller", "x2"),
        ("controller", "u"),
        ("controller", "h_next"),
        ("plant", "u"),
    )
    assert [op[:2] for op in plan.ops] == [
        ("read", "plant"),
        ("set", "controller"),
        ("read", "controller"),
        ("set", "plant"),
    ]
    assert plan.ops[1][4] == ((2, 0), (3, 1)) and plan.ops[3][4] == ((6, 4),)
    # a bare name: the last slot of that name (an input carries its source's value)
    assert plan.flat == {"x1": 2, "x2": 3, "u": 6, "h_next": 5}
    # a plant that may feed its input through is read again once its input is set
    again = ExchangePlan(ORDER, LOOP, OUTPUTS)
    assert again.keys == plan.keys and [op[:2] for op in again.ops][4:] == [("read", "plant")]


def test_plan_refuses_a_connection_from_a_non_real_output():
    with pytest.raises(ConfigurationError, match=r"plant\.flag is not a Real output"):
        ExchangePlan(ORDER, [Connection("plant", "flag", "controller", "x1")], OUTPUTS)


class Stand:
    """An FmuInstance stand-in without bound calls: ``y = gain·x + u``, doStep adds h to x."""

    def __init__(self, name: str, gain: float) -> None:
        self.name, self.gain, self.x, self.u = name, gain, 1.0, 0.0
        self.log: list = []

    def get_real(self, names):
        return [self.gain * self.x + self.u for _ in names]

    def set(self, values):
        self.u = values["u"]

    def do_step(self, t, h):
        self.x += h


def test_refresh_fills_the_values_in_place_and_exchange_returns_a_new_dict():
    conns = [Connection("b", "y", "a", "u"), Connection("a", "y", "b", "u")]
    stepper = Stepper({"a": Stand("a", 1.0), "b": Stand("b", 2.0)}, ["a", "b"], conns, {"a": ["y"], "b": ["y"]})
    values = stepper.refresh(0.0)
    # b.y = 2·1 → a.u; a.y = 1 + 2 → b.u; b read again: 2·1 + 3
    assert values is stepper.values and stepper.plan.keys == (("b", "y"), ("a", "u"), ("a", "y"), ("b", "u"))
    assert values.tolist() == [5.0, 2.0, 3.0, 3.0]
    first = stepper.exchange(0.0)
    kept = dict(first)
    second = stepper.exchange(0.0)  # the loop is algebraic (y depends on u): new values
    assert second == dict(zip(stepper.plan.keys, stepper.values.tolist(), strict=True))
    assert first == kept != second  # a schedule compares two exchanges: each keeps its own


# ---------------------------------------------------------------------------- the record
def test_recorder_grows_and_records_only_committed_points():
    seen = []
    rec = Recorder(["time", "a", "h"], [1], 3, on_row=lambda names, row: seen.append((names, row)), capacity=2)
    for k in range(5):
        rec.point(0.1 * k, np.array([k, 10.0 + k, 20.0 + k]))
        rec.commit(0.1)
    rec.point(0.5, np.array([5.0, 15.0, 25.0]))  # its step never known: not recorded
    data = rec.data()
    assert data.dtype.names == ("time", "a", "h") and len(data) == 5 == rec.count
    np.testing.assert_array_equal(data["a"], [10, 11, 12, 13, 14])
    np.testing.assert_array_equal(data["time"], [0.1 * k for k in range(5)])
    assert seen[1] == (("time", "a", "h"), (0.1, 11.0, 0.1)) and all(type(v) is float for v in seen[1][1])
    rec.commit(0.0)
    rec.commit(0.0)  # nothing pending: no row
    assert len(rec.data()) == 6 == len(seen) and rec.data()["h"][-1] == 0.0
    assert len(Recorder(["time", "h"], [], 0).data()) == 0


def test_point_outputs_read_the_point_after_its_row_is_committed():
    rec = Recorder(["time", "h"], [], 2)
    out = PointOutputs(rec, {"u": 0, "h_next": 1})
    rec.point(0.0, np.array([1.5, 0.25]))
    assert out["h_next"] == 0.25 and "u" in out and "x" not in out and sorted(out) == ["h_next", "u"]
    rec.on_step(0.0, 0.1)  # the step commits the row ...
    assert out["u"] == 1.5  # ... and the schedule still reads the values at its point
    with pytest.raises(KeyError):
        out["x"]
    rec.point(0.1, np.array([2.5, 0.5]))
    assert dict(out) == {"u": 2.5, "h_next": 0.5}


# ---------------------------------------------------------------------------- native FMUs
@pytest.fixture(scope="module")
def native(tmp_path_factory) -> dict[int, Path]:
    """The native wing-rock controller and plant, FMI 2.0 and 3.0 (cc only): {version: dir}."""
    if shutil.which("cc") is None:
        pytest.skip("no C compiler (cc): no native FMUs here")
    root = tmp_path_factory.mktemp("hot_path")
    dirs = {}
    for version in (2, 3):
        dirs[version] = root / f"fmi{version}"
        for target in scenario_targets(load_scenario("wing-rock")):
            build_native_fmu(target, dirs[version], cross=False, fmi_version=version)
    return dirs


def _counting(calls: list):
    class Counting(FmuInstance):
        """An FmuInstance whose slave reports every FMI call's name (fmpy's fmiCallLogger)."""

        def __init__(self, *args, **kwargs) -> None:
            super().__init__(*args, **kwargs)
            self.slave.fmiCallLogger = lambda message: calls.append(message.split("(", 1)[0])

    return Counting


def _loop_calls(calls: list) -> Counter:
    """The calls between the last instance's exitInitializationMode and the first terminate."""
    start = max(i for i, c in enumerate(calls) if c.endswith("ExitInitializationMode")) + 1
    end = next(i for i, c in enumerate(calls) if c.endswith("Terminate"))
    return Counter(calls[start:end])


@pytest.mark.parametrize("version", [2, 3])
def test_a_step_of_the_native_loop_is_six_fmi_calls(native, monkeypatch, version):
    calls: list = []
    monkeypatch.setattr(master, "FmuInstance", _counting(calls))
    system = fmu_system(native[version] / "WingRockController.fmu", native[version] / "WingRock.fmu")
    system.early_return = False
    traj = system.run(Fixed(0.05), stop_time=0.5, record=["x1", "u"])
    n = traj.steps
    assert traj.ok and n == 10
    get, put, step = (
        ("fmi2GetReal", "fmi2SetReal", "fmi2DoStep")
        if version == 2
        else ("fmi3GetFloat64", "fmi3SetFloat64", "fmi3DoStep")
    )
    # per point: get x (plant), set x (controller), get the controller's outputs, set u (plant)
    assert _loop_calls(calls) == {get: 2 * (n + 1), put: 2 * (n + 1), step: 2 * n}


def test_a_plant_that_does_not_declare_its_dependencies_is_read_again(native, fmu_dir, monkeypatch):
    """The pythonfmu plant's ModelStructure lists its outputs without dependencies: they may
    depend on u, so the plant is read again after u is set (as before issue 23)."""
    calls: list = []
    monkeypatch.setattr(master, "FmuInstance", _counting(calls))
    system = fmu_system(native[2] / "WingRockController.fmu", fmu_dir / "WingRock.fmu")
    traj = system.run(Fixed(0.05), stop_time=0.5, record=["x1", "u"])
    n = traj.steps
    assert traj.ok and _loop_calls(calls)["fmi2GetReal"] == 3 * (n + 1)


def test_a_schedule_reads_every_output_by_name_at_its_point(native):
    class Probe(Fixed):
        def advance(self, stepper, k, t, outputs):
            t_next = super().advance(stepper, k, t, outputs)  # stepped: the point t is committed
            self.seen.append(dict(outputs))
            return t_next

    system = fmu_system(native[2] / "WingRockController.fmu", native[2] / "WingRock.fmu")
    sched = Probe(0.05)
    sched.seen = []
    traj = system.run(sched, stop_time=0.5, record=["x1", "x2", "u", "h_next", "mu"])
    d = traj.data
    assert traj.ok and len(sched.seen) == traj.steps == len(d) - 1
    real_outputs = {v for v, var in system.variables["controller"].items() if var.causality == "output"}
    assert real_outputs | {"x1", "x2"} <= set(sched.seen[0])
    for k, seen in enumerate(sched.seen):
        for name in ("x1", "x2", "u", "h_next", "mu"):
            assert seen[name] == d[name][k], (k, name)


def test_every_committed_row_is_streamed_and_max_steps_keeps_them(native):
    system = fmu_system(native[2] / "WingRockController.fmu", native[2] / "WingRock.fmu")
    rows, times = [], []
    traj = system.run(
        Fixed(0.01),
        stop_time=1.0,
        record=["x1", "u"],
        max_steps=5,
        progress=times.append,
        on_row=lambda names, row: rows.append((names, row)),
    )
    assert traj.status == "failed" and "max_steps = 5" in traj.failure.message
    assert traj.steps == 5 == len(traj.data) == len(rows)
    assert {names for names, _ in rows} == {("time", "x1", "u", "h")}
    assert [row for _, row in rows] == [tuple(r) for r in traj.data.tolist()]
    assert times == [0.01 * (k + 1) for k in range(5)]


@pytest.mark.parametrize("version", [2, 3])
def test_bound_reader_and_writer(native, version):
    inst = FmuInstance(native[version] / "WingRockController.fmu", "c")
    try:
        inst.initialize(0.0, 1.0)
        xs = (ctypes.c_double * 2)(0.4, -0.3)
        inst.writer(["x1", "x2"], xs)()
        out = (ctypes.c_double * 3)()
        read = inst.reader(["u", "h_next", "x1"], out)
        read()
        assert list(out) == inst.get_real(["u", "h_next", "x1"]) and out[2] == 0.4
        xs[0] = 0.1  # the buffer is read at every call
        inst.writer(["x1", "x2"], xs)()
        read()
        assert out[2] == 0.1
        with pytest.raises(TypeError, match="mode"):
            inst.reader(["mode"], out)
        with pytest.raises(KeyError, match="nope"):
            inst.reader(["nope"], out)
        with pytest.raises(TypeError, match="buffer of 2 values for 3"):
            inst.reader(["u", "h_next", "x1"], xs)
    finally:
        inst.free()


def test_start_values_are_one_call_per_type(native):
    inst = FmuInstance(native[2] / "WingRockController.fmu", "c")
    calls: list = []
    inst.slave.fmiCallLogger = lambda message: calls.append(message.split("(", 1)[0])
    try:
        inst.set({"T": 0.9, "k[1]": 2.0, "k[2]": 3.0, "mode": "prescribed"})
        assert Counter(calls) == {"fmi2SetReal": 1, "fmi2SetInteger": 1}
        assert inst.get_real(["T", "k[1]", "k[2]"]) == [0.9, 2.0, 3.0]
        with pytest.raises(ValueError, match="not an item"):
            inst.set({"T": 1.0, "mode": "nonsense"})
        assert inst.get_real(["T"]) == [0.9]  # checked before any call
    finally:
        inst.free()
