"""The co-simulation master: a user's plant with other variable names, failing plants (NaN
output, Discard, a logged Error), Gauss–Seidel order with direct feedthrough, recording, and
configuration errors.

The test FMUs are written here as small user-style pythonfmu scripts and built once per
session. None of them raises inside an FMI callback (a Python exception in a pythonfmu
callback becomes fmi2Fatal and corrupts the embedded interpreter after a few occurrences):
they fail by logging an Error and/or refusing the step (``do_step`` returns False → Discard).
"""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from fmpy.util import read_csv
from fmpy.validation import validate_fmu
from roll_plant import roll_plant_source

from ptac_cosim.config.errors import ConfigurationError
from ptac_cosim.config.experiment import Experiment, experiment
from ptac_cosim.config.scenario import load_scenario
from ptac_cosim.cosim.master import Connection, CoSimulation, Failure
from ptac_cosim.cosim.schedules import Fixed, TauUniform
from ptac_cosim.cosim.stepper import RunStopped, SavedState, Stepper
from ptac_cosim.cosim.system import experiment_system
from ptac_cosim.engines import run as cosim
from ptac_cosim.engines.simulation import simulate
from ptac_cosim.fmus import fmi
from ptac_cosim.fmus.parameters import controller_starts, plant_starts
from ptac_cosim.results import reports
from ptac_cosim.results.trajectory import Trajectory

FAULT_TIME = 0.2

# ---------------------------------------------------------------------------- test FMU sources
#: A user-style wing-rock-like plant: input aileron, outputs roll and roll_rate, RK4 sub-steps.
EXT_PLANT = roll_plant_source("ExtPlant", "wing-rock-like roll dynamics with the user's own names")

#: The shared body of the fault plants (input u, outputs x1, x2); FAULT is the class's fault hook.
FAULT_PLANT = """
import math

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Status


class {cls}(Fmi2Slave):
    author = "a user"
    description = "a wing-rock-like plant that goes wrong at t = {t_fault}"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 0.0
        self.x1 = 0.2
        self.x2 = 0.0
        cont = Fmi2Variability.continuous
        self.register_variable(Real("u", causality=Fmi2Causality.input, variability=cont))
        for name in ("x1", "x2"):
            self.register_variable(
                Real(name, causality=Fmi2Causality.output, variability=cont, initial=Fmi2Initial.exact)
            )

    def _integrate(self, step_size):
        n = max(1, math.ceil(step_size / 1e-3))
        h = step_size / n
        x1, x2 = self.x1, self.x2
        for _ in range(n):
            x1, x2 = x1 + h * x2, x2 + h * (2.0 * self.u - 26.6667 * x1 + 0.67485 * x2)
        self.x1, self.x2 = x1, x2

    def do_step(self, current_time, step_size):
        late = current_time >= {t_fault} - 1e-12
{fault}
        self._integrate(step_size)
        return True
"""

FAULTS = {
    # x1 reads NaN from the first communication point at or after the fault time
    "nan": (
        "FaultyNanPlant",
        """\
        if current_time + step_size >= {t_fault} - 1e-12:
            self._integrate(step_size)
            self.x1 = float("nan")
            return True""",
    ),
    # refuses the step (Discard) after logging why
    "discard": (
        "FaultyDiscardPlant",
        """\
        if late:
            self.log("cannot go on", Fmi2Status.error)
            return False""",
    ),
    # logs an Error but returns OK: the master must notice the logged Error
    "error": (
        "FaultyErrorPlant",
        """\
        if late:
            self.log("something is badly wrong in the plant", Fmi2Status.error)""",
    ),
}
FAULT_MESSAGE = {"discard": "cannot go on", "error": "something is badly wrong in the plant"}


def _build(script: Path, dest: Path) -> Path:
    from pythonfmu.builder import FmuBuilder

    return Path(FmuBuilder.build_FMU(script, dest=dest, canGetAndSetFMUstate=True, canSerializeFMUstate=True))


# ---------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory) -> Path:
    """Where cosim.run builds the shipped FMUs (once, on the first run)."""
    return tmp_path_factory.mktemp("master_fmus")


@pytest.fixture(scope="session")
def test_fmus(tmp_path_factory) -> dict[str, Path]:
    """The user-style test FMUs, built once: ext, nan, discard, error."""
    src = tmp_path_factory.mktemp("master_src")
    out = tmp_path_factory.mktemp("master_test_fmus")
    scripts = {"ext": ("ext_plant.py", EXT_PLANT)}
    for kind, (cls, fault) in FAULTS.items():
        body = FAULT_PLANT.replace("{fault}", fault).replace("{cls}", cls).replace("{t_fault}", repr(FAULT_TIME))
        scripts[kind] = (f"faulty_{kind}_plant.py", body)
    paths = {}
    for kind, (name, text) in scripts.items():
        script = src / name
        script.write_text(textwrap.dedent(text).lstrip())
        paths[kind] = _build(script, out)
    return paths


@pytest.fixture(scope="session")
def wing_rock(fmu_dir):
    """A normal wing-rock co-simulation of the shipped FMUs (default record)."""
    return cosim.run("wing-rock", fmu_dir=fmu_dir)


@pytest.fixture(scope="session")
def system(fmu_dir, wing_rock):
    """The wing-rock CoSimulation (shipped FMUs, already built by ``wing_rock``)."""
    return experiment_system(experiment("wing-rock"), fmu_dir=fmu_dir)


def live_instances() -> set:
    return set(fmi._HANDLERS)


# ---------------------------------------------------------------------------- 1: a user's plant
def test_test_fmus_validate(test_fmus):
    for kind, path in test_fmus.items():
        assert validate_fmu(str(path)) == [], kind


def test_user_plant_with_connect(test_fmus, fmu_dir):
    before = live_instances()
    result = cosim.run(
        "wing-rock", plant=test_fmus["ext"], connect=["roll=x1", "roll_rate=x2", "u=aileron"], fmu_dir=fmu_dir
    )
    assert live_instances() == before
    assert result.ok, "\n".join(reports.status_lines(result))
    assert result.own_plant is False
    scn = result.experiment.scenario
    t_end = scn.params.T * (1 - scn.delta)
    assert result.marks["end_of_prescribed_phase"] == t_end
    d = result.data
    assert d["time"][-1] == scn.stop_time
    k = int(np.flatnonzero(d["time"] == t_end)[0])
    assert result.norm()[k] <= 1e-6 * 0.2, result.norm()[k]
    assert result.norm()[0] == pytest.approx(0.2)
    assert np.all(np.isfinite(d["u"])) and np.max(np.abs(d["u"])) > 0
    wired = experiment_system(
        experiment("wing-rock", plant=test_fmus["ext"], connect=["roll=x1", "roll_rate=x2", "u=aileron"]),
        fmu_dir=fmu_dir,
    )
    assert {str(c) for c in wired.connections} == {
        "plant.roll -> controller.x1",
        "plant.roll_rate -> controller.x2",
        "controller.u -> plant.aileron",
    }
    assert "status finished" in result.summary()
    with pytest.raises(ValueError, match="no model of a plant from outside the package"):
        simulate(result.experiment, engine="reference")


def test_user_plant_via_cli(test_fmus, fmu_dir, tmp_path):
    exe = Path(sys.executable).with_name("ptac-cosim")
    cmd = [str(exe)] if exe.is_file() else [sys.executable, "-m", "ptac_cosim.cli"]
    args = ["run", "wing-rock", "--plant", str(test_fmus["ext"])]
    args += ["--connect", "roll=x1", "--connect", "roll_rate=x2", "--connect", "u=aileron"]
    args += ["--fmu-dir", str(fmu_dir), "--out", str(tmp_path)]
    proc = subprocess.run(cmd + args, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "Traceback" not in proc.stdout + proc.stderr
    assert "scenario wing-rock" in proc.stdout and "status finished" in proc.stdout
    assert "steps to T(1 - 1e-09)" in proc.stdout
    assert "no reference comparison" in proc.stdout
    assert (tmp_path / "wing-rock_cosim.csv").is_file()


# ---------------------------------------------------------------------------- 2: failures
FAULT_EXPECT = {
    # kind: (status, failing instance, call)
    "nan": ("failed", "controller", "getReal"),
    "discard": ("discarded", "plant", "doStep"),
    "error": ("failed", "plant", "doStep"),
}


@pytest.mark.parametrize("kind", list(FAULT_EXPECT))
def test_fault_is_reported_and_trajectory_kept(test_fmus, fmu_dir, tmp_path, kind):
    before = live_instances()
    result = cosim.run("wing-rock", plant=test_fmus[kind], fmu_dir=fmu_dir)
    assert live_instances() == before  # every instance freed
    status, instance, call = FAULT_EXPECT[kind]
    c = result
    assert c.status == status and not result.ok
    f = c.failure
    assert (f.instance, f.call) == (instance, call), f
    h_max = result.experiment.settings.h_max
    assert FAULT_TIME - h_max - 1e-12 <= f.time <= FAULT_TIME + h_max, f
    if kind == "nan":
        assert "x1 = nan" in f.message and "input must be finite" in f.message
    else:
        assert f.message == FAULT_MESSAGE[kind]
    assert f.message in {r.message for r in c.logs[instance]}
    text = str(f)
    assert instance in text and call in text and f.message in text
    assert ("discarded" if kind == "discard" else "failed") in text
    assert str(f) in result.summary()

    d = result.data
    assert len(d) > 1 and d["time"][-1] < result.experiment.scenario.stop_time
    if kind == "nan":  # the exchange at the failing point failed: that point is not recorded
        assert d["time"][-1] < f.time == d["time"][-1] + d["h"][-1]
        assert c.steps == len(d)
    else:  # the failing point was recorded, then its doStep failed
        assert d["time"][-1] == f.time
        assert c.steps == len(d) - 1
    assert np.all(np.diff(d["time"]) > 0)
    for name in d.dtype.names:
        assert np.all(np.isfinite(d[name])), name
    csv = result.to_csv(tmp_path / f"{kind}.csv")
    back = read_csv(str(csv))
    assert len(back) == len(d)
    assert back.dtype.names == d.dtype.names
    for name in d.dtype.names:
        np.testing.assert_allclose(back[name], d[name], rtol=1e-12, atol=0, err_msg=name)


def test_faults_repeated_then_normal_run(test_fmus, fmu_dir):
    """Several faulty runs in one process leave no instance behind and no damage."""
    before = live_instances()
    for _ in range(2):
        for kind in FAULT_EXPECT:
            assert cosim.run("wing-rock", plant=test_fmus[kind], fmu_dir=fmu_dir).status != "finished"
    assert live_instances() == before
    result = cosim.run("wing-rock", fmu_dir=fmu_dir)
    assert result.ok and result.data["time"][-1] == 1.0
    k = int(np.flatnonzero(result.data["time"] == 0.5 * (1 - 1e-9))[0])
    # the bound was on ‖x‖∞; ‖x‖₂ ≥ ‖x‖∞, so the same bound on ‖x‖₂ is no weaker
    assert result.norm()[k] <= 1e-9 * 0.2


def test_discard_through_cosimulation_directly(test_fmus, fmu_dir, system):
    fmus = {"controller": system.fmus["controller"], "plant": test_fmus["discard"]}
    sim = CoSimulation(
        fmus,
        [
            Connection("plant", "x1", "controller", "x1"),
            Connection("plant", "x2", "controller", "x2"),
            Connection("controller", "u", "plant", "u"),
        ],
        order=["controller", "plant"],
        start_values={"controller": controller_starts(experiment("wing-rock"))},
    )
    res = sim.run(Fixed(0.05), stop_time=1.0, record=["x1", "u"])
    assert res.status == "discarded"
    assert (res.failure.kind, res.failure.instance, res.failure.call) == ("discard", "plant", "doStep")
    assert res.failure.time == pytest.approx(0.2, abs=1e-12)
    assert res.data.dtype.names == ("time", "x1", "u", "h")
    assert res.steps == 4 and len(res.data) == 5


# ---------------------------------------------------------------------------- 3: Gauss–Seidel
@pytest.mark.parametrize("discretisation", ["emulation", "implicit"])
def test_gauss_seidel_direct_feedthrough(fmu_dir, system, discretisation):
    """u recorded at t_k is the controller's output at x(t_k) (no one-step delay), and it is what
    the plant got: the continuous law there (emulation), or core's sampled controller fed the same
    inputs and steps (implicit)."""
    from ptac_cosim.core.sampled import SampledController, SamplingParams

    scn = load_scenario("wing-rock")
    law = scn.build_law()
    est_names = ["theta_hat_1", "theta_hat_2", "delta_hat", "rho_hat"]
    rec = ["plant.x1", "plant.x2", "controller.x1", "controller.x2", "u", "plant.u", *est_names]
    sched = TauUniform(0.2, 0.01, T=scn.params.T, delta=scn.delta)
    exp = experiment("wing-rock")
    start = {"controller": {**controller_starts(exp), "discretisation": discretisation}, "plant": plant_starts(exp)}
    res = system.run(sched, stop_time=scn.stop_time, record=rec, start_values=start)
    assert res.ok
    d = res.data
    np.testing.assert_array_equal(d["plant.x1"], d["controller.x1"])
    np.testing.assert_array_equal(d["plant.x2"], d["controller.x2"])
    np.testing.assert_array_equal(d["plant.u"], d["u"])
    mirror = SampledController(law, SamplingParams(discretisation=discretisation))

    def mirrored(x: np.ndarray) -> float:
        for i, v in enumerate(x):
            mirror.set_input(i, float(v))
        return mirror.output().u

    for k, row in enumerate(d):
        x = np.array([row["plant.x1"], row["plant.x2"]])
        est = np.array([row[n] for n in est_names])
        if discretisation == "emulation":
            expected = float(law.evaluate(float(row["time"]), x, est).u)
        else:
            expected = mirrored(x)
        assert row["u"] == pytest.approx(expected, rel=1e-12, abs=0), (k, row["time"])
        if k + 1 < len(d):
            assert mirror.step(float(row["time"]), float(d["time"][k + 1] - row["time"])) == ""
    # and not the law at the previous point's state (a one-step delay would match this instead)
    k = 5
    x_prev = np.array([d["plant.x1"][k - 1], d["plant.x2"][k - 1]])
    est = np.array([d[n][k] for n in est_names])
    assert float(law.evaluate(float(d["time"][k]), x_prev, est).u) != pytest.approx(d["u"][k], rel=1e-6)


# ---------------------------------------------------------------------------- 4: recording
def test_default_record(wing_rock):
    d = wing_rock.data
    assert d.dtype.names == (
        "time",
        "x1",
        "x2",
        "u",
        "theta_hat_1",
        "theta_hat_2",
        "delta_hat",
        "rho_hat",
        "s",
        "mu",
        "gain",
        "h_next",
        "h",
    )
    assert np.array_equal(d["h"][:-1], d["time"][1:] - d["time"][:-1])
    assert d["h"][-1] == 0.0
    assert wing_rock.steps == len(d) - 1
    assert d["time"][0] == 0.0 and d["time"][-1] == 1.0
    assert wing_rock.state_names() == ["x1", "x2"]


def test_record_instance_dot_var(fmu_dir):
    res = cosim.run(
        "wing-rock", fmu_dir=fmu_dir, record=["plant.x1", "controller.u", "mu", "plant.u"], schedule="fixed", h_max=0.05
    )
    # the measured states are always recorded, ahead of what was asked for
    assert res.data.dtype.names == ("time", "x1", "x2", "plant.x1", "u", "mu", "plant.u", "h")
    np.testing.assert_array_equal(res.data["x1"], res.data["plant.x1"])
    assert res.ok and len(res.data) == 21
    np.testing.assert_array_equal(res.data["u"], res.data["plant.u"])


@pytest.mark.parametrize(
    "record, match",
    [
        (["nope"], "no instance has an output 'nope'"),
        (["plant.nope"], "plant has no output or input 'nope'"),
        (["controller.T"], "is a parameter"),
        (["u", "u"], "duplicate recorded names"),
    ],
)
def test_bad_record(system, record, match):
    before = live_instances()
    with pytest.raises(ConfigurationError, match=match):
        system.run(Fixed(0.1), stop_time=1.0, record=record)
    assert live_instances() == before


def test_record_unconnected_input(system):
    sim = CoSimulation(system.fmus, [Connection("plant", "x1", "controller", "x1")])
    with pytest.raises(ConfigurationError, match="no connection feeds"):
        sim.resolve("controller.x2")
    assert sim.resolve("controller.x1") == ("controller", "x1")
    assert sim.resolve("x1") == ("plant", "x1")
    assert sorted(sim.unconnected_inputs()) == ["controller.x2", "plant.u"]


# ---------------------------------------------------------------------------- 5: configuration
def _conns(*extra):
    base = [
        Connection("plant", "x1", "controller", "x1"),
        Connection("plant", "x2", "controller", "x2"),
        Connection("controller", "u", "plant", "u"),
    ]
    return base + list(extra)


@pytest.mark.parametrize(
    "connections, match",
    [
        ([Connection("wing", "x1", "controller", "x1")], "unknown instance 'wing'"),
        ([Connection("plant", "x1", "ctrl", "x1")], "unknown instance 'ctrl'"),
        ([Connection("plant", "x9", "controller", "x1")], "plant has no output 'x9'"),
        ([Connection("plant", "x1", "controller", "x7")], "controller has no input 'x7'"),
        (_conns(Connection("plant", "x2", "controller", "x1")), "controller.x1 is fed twice"),
        ([Connection("plant", "x1", "controller", "u")], "controller.u is a output, not an input"),
        ([Connection("controller", "x1", "plant", "u")], "controller.x1 is a input, not an output"),
        ([Connection("controller", "T", "plant", "u")], "controller.T is a parameter, not an output"),
    ],
)
def test_configuration_errors(system, connections, match):
    with pytest.raises(ConfigurationError, match=match):
        CoSimulation(system.fmus, connections)


def test_configuration_errors_other(system, tmp_path):
    with pytest.raises(ConfigurationError, match="not found"):
        CoSimulation({"plant": tmp_path / "missing.fmu"}, [])
    with pytest.raises(ConfigurationError, match="must name every instance once"):
        CoSimulation(system.fmus, _conns(), order=["controller"])
    with pytest.raises(ConfigurationError, match="settable variable"):
        CoSimulation(system.fmus, _conns(), start_values={"plant": {"nope": 1.0}})
    with pytest.raises(ConfigurationError, match="unknown instance"):
        CoSimulation(system.fmus, _conns(), start_values={"wing": {"x0[1]": 1.0}})


# ---------------------------------------------------------------------------- 6: the summary
def test_summary_x0_is_the_euclidean_norm():
    scn = load_scenario("benchmark")
    names = ("time", "x1", "x2", "x3", "u", "h")
    data = np.array(
        [(0.0, 0.2, 0.0, -0.2, 1.0, 1.0), (1.0, 0.0, 0.0, 0.0, 0.0, 0.0)], dtype=[(n, float) for n in names]
    )
    res = Trajectory(data, "finished", None, 1, 0.0, "fixed(h = 1)", experiment=Experiment.from_scenario(scn))
    # ‖(0.2, 0, -0.2)‖₂ = 0.2·√2 (the text was "‖x(0)‖∞ = 0.2 " when the norm was ‖x‖∞)
    assert "‖x(0)‖₂ = 0.282843 " in res.summary()


def test_summary_x0_of_a_user_plant(test_fmus, fmu_dir):
    result = cosim.run(
        "wing-rock",
        plant=test_fmus["ext"],
        connect=["roll=x1", "roll_rate=x2", "u=aileron"],
        schedule="fixed",
        h_max=0.05,
        fmu_dir=fmu_dir,
    )
    assert result.ok and result.data["x1"][0] == 0.2  # the plant's own x0
    assert "‖x(0)‖₂ = 0.2 " in result.summary()  # was "‖x(0)‖∞ = 0.2 " (the norm is ‖x‖₂ now)
    # the scenario's plant values do not reach a plant of one's own: refused, not ignored
    with pytest.raises(ConfigurationError, match="plant values apply to the scenario's own plant"):
        cosim.run(
            "wing-rock",
            plant=test_fmus["ext"],
            connect=["roll=x1", "roll_rate=x2", "u=aileron"],
            overrides=["plant.x0=[0.5, 0.0]"],
            fmu_dir=fmu_dir,
        )


# ---------------------------------------------------------------------------- 7: the stepping interface
class FakeInstance:
    """An FmuInstance stand-in: one value ``x`` (output ``y`` = gain·x + input ``u``); doStep
    adds the step size to x; states are copies of (x, u). ``refuse`` names calls that fail."""

    def __init__(self, name: str, gain: float = 1.0, refuse: tuple[str, ...] = ()) -> None:
        self.name, self.gain, self.refuse = name, gain, refuse
        self.x, self.u = 0.0, 0.0
        self.log: list = []
        self.calls: list[tuple] = []
        self.states: dict[int, tuple] = {}

    def _maybe_refuse(self, call: str) -> None:
        from fmpy.fmi1 import FMICallException

        if call in self.refuse:
            self.log.append(fmi.LogRecord(self.name, 2, "", f"{call} refused"))
            raise FMICallException(call, 2)

    def do_step(self, t, h):
        self.calls.append(("doStep", t, h))
        self._maybe_refuse("doStep")
        self.x += h

    def get_real(self, names):
        self.calls.append(("getReal", tuple(names)))
        return [self.gain * self.x + self.u for _ in names]

    def set(self, values):
        self.calls.append(("set", dict(values)))
        self.u = values.get("u", self.u)

    def get_state(self):
        self.calls.append(("get_state",))
        self._maybe_refuse("getFMUstate")
        key = len(self.states) + 1
        self.states[key] = (self.x, self.u)
        return key

    def set_state(self, state):
        self.calls.append(("set_state", state))
        self.x, self.u = self.states[state]

    def free_state(self, state):
        self.calls.append(("free_state", state))
        del self.states[state]


def _stepper(instances, on_step=None):
    conns = [Connection("b", "y", "a", "u"), Connection("a", "y", "b", "u")]
    return Stepper(instances, ["a", "b"], conns, {"a": ["y"], "b": ["y"]}, on_step=on_step)


def test_stepper_exchange_is_gauss_seidel_in_order():
    a, b = FakeInstance("a"), FakeInstance("b", gain=2.0)
    b.x = 1.0
    stepper = _stepper({"a": a, "b": b})
    out = stepper.exchange(0.0)
    # a.u <- b.y = 2; then b.u <- a.y = 0 + 2; b read again (its input changed): 2 + 2
    assert out == {("b", "y"): 4.0, ("a", "u"): 2.0, ("a", "y"): 2.0, ("b", "u"): 2.0}
    assert a.calls == [("set", {"u": 2.0}), ("getReal", ("y",))]
    assert b.calls == [("getReal", ("y",)), ("set", {"u": 2.0}), ("getReal", ("y",))]


def test_stepper_save_restore_free_and_on_step():
    a, b = FakeInstance("a"), FakeInstance("b")
    seen = []
    stepper = _stepper({"a": a, "b": b}, on_step=lambda t, t_next: seen.append((t, t_next)))
    stepper.step(0.0, 0.5)  # the run's own step: reported
    assert seen == [(0.0, 0.5)] and stepper.time == 0.5 and (a.x, b.x) == (0.5, 0.5)
    token = stepper.save()
    assert isinstance(token, SavedState) and token.time == 0.5 and set(token.states) == {"a", "b"}
    stepper.step(0.5, 0.75)  # tentative (a state is saved): not reported
    stepper.restore(token)
    assert (a.x, b.x) == (0.5, 0.5) and stepper.time == 0.5 and seen == [(0.0, 0.5)]
    stepper.free(token)
    assert a.states == {} == b.states and token.states == {}
    stepper.free(token)  # freeing twice is harmless
    stepper.step(0.5, 1.0)
    assert seen == [(0.0, 0.5), (0.5, 1.0)]
    assert [c[0] for c in a.calls] == ["doStep", "get_state", "doStep", "set_state", "free_state", "doStep"]


def test_stepper_failures_stop_the_run():
    a, b = FakeInstance("a"), FakeInstance("b", refuse=("doStep", "getFMUstate"))
    stepper = _stepper({"a": a, "b": b})
    with pytest.raises(RunStopped) as info:
        stepper.step(0.25, 0.5)
    assert info.value.failure == Failure("discard", "b", "doStep", 0.25, "doStep refused")
    with pytest.raises(RunStopped) as info:  # b cannot save: a's saved state is freed again
        stepper.save()
    assert info.value.failure.call == "getFMUstate" and a.states == {}
    assert [c[0] for c in a.calls][-2:] == ["get_state", "free_state"]


def test_no_fmu_state_calls_outside_fmi():
    """Only ptac_cosim/fmus/fmi.py calls the slave's get/set/free FMU state."""
    root = Path(__file__).resolve().parents[1]
    offenders = [
        str(p.relative_to(root))
        for p in (root / "ptac_cosim").rglob("*.py")
        if p.name != "fmi.py" and any(f"slave.{c}FMUstate" in p.read_text() for c in ("get", "set", "free"))
    ]
    assert offenders == []


def test_error_schedule_discard_at_dtau_min_is_a_clean_stop(test_fmus, fmu_dir):
    """A plant that refuses every step from t = 0.2: the error-controlled schedule rejects the
    trials down to dtau_min, then the Discard ends the run; the failing point, whose step was
    never accepted, is not recorded."""
    before = live_instances()
    result = cosim.run("wing-rock", plant=test_fmus["discard"], schedule="error", fmu_dir=fmu_dir)
    assert live_instances() == before
    c, d = result, result.data
    assert c.status == "discarded" and (c.failure.instance, c.failure.call) == ("plant", "doStep")
    assert c.step_counts["forced"] >= 1 and c.step_counts["rejected"] > 0
    assert c.failure.time >= FAULT_TIME - 1e-12 and d["time"][-1] < FAULT_TIME - 1e-12
    assert d["time"][-1] + d["h"][-1] == c.failure.time and c.steps == len(d)
