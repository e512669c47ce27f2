"""Plants from equations (issue 22): the spec's rules, the switching events, and the shipped plants
written as equations against their hand-written code — FMU trajectories (both targets) and the
reference, on the same grid, to 1e-9 relative.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from ptac_cosim.config.experiment import experiment
from ptac_cosim.core.equations import EquationPlant, step_with_events
from ptac_cosim.core.errors import ExpressionError, ParameterError
from ptac_cosim.core.plants import Benchmark, WingRock
from ptac_cosim.core.stepping import plant_step
from ptac_cosim.synthesis.plant_cache import load_plant_module
from ptac_cosim.synthesis.plant_spec import PlantEquations

EXAMPLES = Path(__file__).resolve().parents[1] / "docs" / "examples"
#: Relative tolerance, and the floor as a fraction of a signal's peak: the states and estimates agree to
#: 1e-9 relative wherever they are above 1e-10 of their peak, u wherever it is above 1e-6 of its peak.
#: Below, near T, the two plants' integrations (switches at known instants against located events, each
#: DOP853 at rtol 1e-12) differ in the last bits of states that are 1e-13 of their peak, and the loop's
#: gain k mu -> inf amplifies that in u: measured, |x_eq - x| <= 1.5e-14 and |u_eq - u| <= 9.4e-14 of
#: the peak everywhere (docs/own-system.md).
RTOL, FLOOR, FLOOR_U = 1e-9, 1e-10, 1e-6


def _plant(table: dict) -> EquationPlant:
    eq = PlantEquations.from_table(table)
    return EquationPlant(load_plant_module(eq), eq.values, eq.x0)


def _scenario_plant(name: str) -> EquationPlant:
    return experiment(EXAMPLES / f"{name}-equations.toml").scenario.plant


# ---------------------------------------------------------------------------------------------- the spec
@pytest.mark.parametrize(
    ("table", "error", "parts"),
    [
        ({"states": ["x"], "equations": {"x": "y"}}, ExpressionError, ["y", "unknown name", "x' ="]),
        ({"states": ["x", "v"], "equations": {"x": "v"}}, ParameterError, ["plant.equations.v", "missing"]),
        ({"states": ["x"], "equations": {"x": "x", "z": "1"}}, ParameterError, ["plant.equations.z", "not a state"]),
        ({"states": ["t"], "equations": {"t": "1"}}, ParameterError, ["plant.states", "reserved"]),
        ({"states": ["x"], "parameters": {"x": 1.0}, "equations": {"x": "x"}}, ParameterError, ["twice"]),
        ({"states": ["x"], "parameters": {"a": math.inf}, "equations": {"x": "a"}}, ParameterError, ["finite"]),
        ({"states": ["x", "v"], "outputs": ["v", "x"], "equations": {"x": "v", "v": "0"}}, ParameterError,
         ["plant.outputs", "in their order"]),
        ({"states": ["x"], "inputs": ["u", "w"], "equations": {"x": "u"}}, ParameterError, ["exactly one input"]),
        ({"states": ["x"], "equations": {"x": "__import__(1)"}}, ExpressionError, ["__import__"]),
    ],
)  # fmt: skip
def test_a_bad_plant_is_refused_naming_the_value_and_the_rule(table, error, parts):
    with pytest.raises(error) as info:
        PlantEquations.from_table(table)
    text = str(info.value)
    assert "\n" not in text
    for part in parts:
        assert part in text, text


def test_the_spec_hash_ignores_values_and_spelling_but_not_the_equations():
    base = {"states": ["x"], "parameters": {"a": 1.0}, "equations": {"x": "a*x"}}
    same = {"states": ["x"], "parameters": {"a": 2.0}, "x0": [3.0], "equations": {"x": "a * x  "}}
    other = {"states": ["x"], "parameters": {"a": 1.0}, "equations": {"x": "a*x + 1"}}
    h = PlantEquations.from_table(base).spec_hash()
    assert PlantEquations.from_table(same).spec_hash() == h
    assert PlantEquations.from_table(other).spec_hash() != h


def test_sign_and_abs_are_frozen_on_their_switching_arguments():
    plant = _plant(
        {
            "states": ["x", "v"],
            "inputs": ["f"],
            "parameters": {"c": 0.5},
            "equations": {"x": "v", "v": "-c*sign(v) + abs(x - 1)*f + sign(sin(3*t))"},
        }
    )
    switches = plant.module.SWITCHES
    assert sorted(switches) == sorted(("v", "x - 1", "sin(3*t)"))  # one per argument
    assert plant.module.SWITCHES_USE_U is False
    t, x, u = 0.4, [0.3, -0.2], 2.0
    s = dict(zip(switches, plant.signs_point(t, x, u), strict=True))
    assert s == {"v": -1.0, "x - 1": -1.0, "sin(3*t)": 1.0}
    expected = -0.5 * np.sign(-0.2) + abs(0.3 - 1) * u + np.sign(np.sin(1.2))
    assert plant.dynamics_point(t, x, u) == pytest.approx([-0.2, expected], rel=1e-15)
    # frozen signs are taken as given, not recomputed: abs(x - 1) = s (x - 1) with s = +1 here
    assert plant.dynamics_point(t, x, u, [1.0, 1.0, 1.0])[1] == pytest.approx(-0.5 + (0.3 - 1) * u + 1.0)
    # the numpy form broadcasts over trailing axes and agrees with the point form
    xs = np.array([[0.3, 1.4], [-0.2, 0.1]])
    vec = plant.dynamics(t, xs, u)
    for j in range(2):
        assert vec[:, j] == pytest.approx(plant.dynamics_point(t, xs[:, j], u), rel=1e-15)


# ---------------------------------------------------------------------------------------------- events
def test_switches_of_time_are_located_inside_one_long_step():
    # x' = sign(sin(w t)): a triangle wave; one step of h = 1 crosses floor(10/pi) = 3 switches
    plant = _plant({"states": ["x"], "parameters": {"w": 10.0}, "equations": {"x": "sign(sin(w*t))"}})
    x = step_with_events(plant, 0.0, 1.0, np.array([0.0]), 0.0)
    half = math.pi / 10
    exact = half - (1.0 - 3 * half)  # up, down, up (back to pi/10), then down from 3 half-periods on
    assert x[0] == pytest.approx(exact, abs=1e-12)


def test_a_state_dependent_switch_keeps_the_bang_bang_oscillators_energy():
    # x'' = -sign(x): E = v^2/2 + |x| is conserved across every switch (smeared, it would drift)
    plant = _plant({"states": ["x", "v"], "equations": {"x": "v", "v": "-sign(x)"}})
    x = np.array([1.0, 0.0])
    t = 0.0
    for _ in range(40):  # steps of 0.37 s over about 4 periods (period 4 sqrt(2))
        x = plant_step(plant, t, 0.37, x, 0.0)
        t += 0.37
    assert 0.5 * x[1] ** 2 + abs(x[0]) == pytest.approx(1.0, abs=1e-10)


def test_a_sliding_mode_is_refused_not_run_forever():
    plant = _plant({"states": ["x"], "equations": {"x": "-sign(x)"}})
    with pytest.raises(RuntimeError, match=r"t = 1\.0.*'x' change sign again at once.*a sliding mode"):
        step_with_events(plant, 0.0, 2.0, np.array([1.0]), 0.0)


@pytest.mark.parametrize(("name", "shipped"), [("wing-rock", WingRock()), ("benchmark", Benchmark())])
def test_the_equation_forms_step_as_the_hand_written_plants(name, shipped):
    plant = _scenario_plant(name)
    rng = np.random.default_rng(3)
    x_eq = x_ref = np.array(shipped.x0_default)
    t = 0.0
    worst = 0.0
    for _ in range(150):
        h, u = float(rng.uniform(0.001, 0.05)), float(rng.normal(0.0, 3.0))
        x_eq, x_ref = plant_step(plant, t, h, x_eq, u), plant_step(shipped, t, h, x_ref, u)
        t += h
        worst = max(worst, float(np.max(np.abs(x_eq - x_ref)) / np.max(np.abs(x_ref))))
    assert worst < 1e-10, worst


# ---------------------------------------------------------------------------------------------- closed loop
def _agree(a: np.ndarray, b: np.ndarray, names: list[str]) -> None:
    assert len(a) == len(b)
    assert np.array_equal(a["time"], b["time"])
    for name in names:
        x, y = a[name], b[name]
        scale = max(float(np.max(np.abs(y))), 1e-300)
        err = np.abs(x - y) / np.maximum(np.abs(y), (FLOOR_U if name == "u" else FLOOR) * scale)
        assert float(np.max(err)) < RTOL, (name, float(np.max(err)))


@pytest.mark.parametrize("name", ["wing-rock", "benchmark"])
def test_the_equation_forms_fmus_give_the_shipped_plants_trajectories(name, fmu_dir):
    from ptac_cosim.engines.simulation import simulate

    signals = ["x1", "x2", *(["x3"] if name == "benchmark" else []), "u", "rho_hat", "delta_hat"]
    shipped = experiment(name)
    for target in ("pythonfmu", "native"):
        ours = experiment(EXAMPLES / f"{name}-equations.toml", target=target)
        if name == "benchmark" and target == "native":
            continue  # the native target's parity is the wing-rock case's (the benchmark adds minutes of build)
        _agree(simulate(ours, fmu_dir=fmu_dir).data, simulate(shipped, fmu_dir=fmu_dir).data, signals)


def test_the_equation_forms_reference_is_the_shipped_plants():
    from ptac_cosim.engines.simulation import simulate

    short = [("simulation.delta", 1e-4), ("simulation.stop_time", 1.2)]
    tight = {"rtol": 1e-12, "atol": 1e-24}  # the non-stop phase's states are 1e-9 of x(0): resolve them
    ours = simulate(experiment(EXAMPLES / "wing-rock-equations.toml", overrides=short), "reference", **tight).data
    shipped = simulate(experiment("wing-rock", overrides=short), "reference", **tight).data
    # the shipped reference also has a row at each switching instant m pi / omega, where its pieces end
    common = np.isin(shipped["time"], ours["time"])
    assert np.count_nonzero(~common) == 1  # sin(3 t) switches once in [0, 1.2]: at pi/3
    _agree(ours, shipped[common], ["x1", "x2", "u", "theta_hat_1", "rho_hat"])
