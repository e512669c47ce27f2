"""The variable tables (ptac_cosim.fmus.variables): one per FMU kind, the interface of both targets.

The pythonfmu FMUs register their variables from the table: their model descriptions carry
the table's names, value references, causalities, variabilities, types (an Enumeration as a
String) and start values, in the table's order.
"""

from __future__ import annotations

import pytest
from fmpy import read_model_description

from ptac_cosim.config.scenario import load_scenario
from ptac_cosim.fmus.targets import scenario_targets
from ptac_cosim.fmus.variables import MODE_TYPE, EnumType, Variable, VariableTable

MODELS = {"WingRockController": "wing-rock", "WingRock": "wing-rock", "BenchmarkController": "benchmark",
          "Benchmark": "benchmark"}  # fmt: skip


def _target(model):
    (target,) = [t for t in scenario_targets(load_scenario(MODELS[model])) if t.model == model]
    return target


@pytest.mark.parametrize("model", sorted(MODELS))
def test_pythonfmu_fmu_declares_the_table(fmu_dir, model):
    table = _target(model).table().for_pythonfmu()
    md = read_model_description(str(fmu_dir / f"{model}.fmu"))
    got = [(v.name, v.valueReference, v.causality, v.variability, v.type) for v in md.modelVariables]
    assert got == [(v.name, v.vr, v.causality, v.variability, v.type) for v in table.variables]
    got = [v.initial for v in md.modelVariables if v.causality == "output"]  # (fmpy fills the defaults in)
    want = [v.initial for v in table.variables if v.causality == "output"]
    assert got == want
    for var, v in zip(table.variables, md.modelVariables, strict=True):
        if var.causality != "output":  # outputs: pythonfmu writes the getter's value before initialization
            assert _parsed(var.type, v.start) == var.start, var.name


def _parsed(kind, text):
    """A start attribute as a Python value of its FMI type."""
    if kind == "Boolean":
        return {"true": True, "false": False}[str(text)]
    return {"Real": float, "Integer": int, "String": str}[kind](text)


def test_controller_table_layout():
    table = _target("WingRockController").table()
    assert table.names("input") == ["x1", "x2"]
    assert table.names("output") == [
        "u", "theta_hat_1", "theta_hat_2", "delta_hat", "rho_hat", "s", "mu", "gain", "h_next",
    ]  # fmt: skip
    mode = table["mode"]
    assert (mode.type, mode.declared_type, mode.start) == ("Enumeration", "Mode", "prescribed")
    assert table["discretisation"].start == "implicit"
    assert table["T"].unit == "s" and table["h_next"].unit == "s"
    assert all(table[o].initial == "calculated" and table[o].depends == ("x1", "x2") for o in table.names("output"))
    assert {t.name for t in table.types} == {"Mode", "Discretisation"}


def test_plant_table_layout():
    table = _target("Benchmark").table()
    assert table.names("parameter")[:3] == ["x0[1]", "x0[2]", "x0[3]"]
    assert table.names("parameter")[3:] == sorted(table.names("parameter")[3:])  # the data, by name
    assert table.names("input") == ["u"]
    assert all(table[o].depends == () for o in table.names("output"))  # x does not depend directly on u
    assert table["x0[3]"].start == -0.2 and table["w_sgn"].start == 20.0


def test_pythonfmu_view():
    table = _target("WingRockController").table()
    view = table.for_pythonfmu()
    assert view.types == () and view["mode"].type == "String" and view["mode"].start == "prescribed"
    assert {view[o].initial for o in view.names("output")} == {"exact"}
    assert [v.name for v in view.variables] == [v.name for v in table.variables]


@pytest.mark.parametrize("model", sorted(MODELS))
def test_json_round_trip(model):
    table = _target(model).table()
    assert VariableTable.from_json(table.to_json()) == table


def test_table_rules():
    real = Variable("a", "Real", "parameter", "fixed", 0, start=1.0)
    with pytest.raises(ValueError, match="value reference 1, expected 0"):
        VariableTable("plant", (Variable("a", "Real", "parameter", "fixed", 1, start=1.0),))
    with pytest.raises(ValueError, match="not unique"):
        VariableTable("plant", (real, Variable("a", "Real", "input", "continuous", 1, start=0.0)))
    with pytest.raises(ValueError, match="names its declared type"):
        Variable("m", "Enumeration", "parameter", "fixed", 0, start="x")
    with pytest.raises(ValueError, match="unknown type Mode"):
        VariableTable(
            "plant", (Variable("m", "Enumeration", "parameter", "fixed", 0, start="x", declared_type="Mode"),)
        )
    with pytest.raises(ValueError, match=r"'fast' is not an item of Mode \(prescribed, exponential"):
        MODE_TYPE.value("fast")
    assert EnumType("E", ("a", "b")).value("b") == 1


@pytest.mark.parametrize("model", ["WingRockController", "BenchmarkController"])
def test_from_fmu_values_of_the_table_is_the_scenarios_controller(model):
    """The controller FMU's parameters as the adapter holds them (the start values of its table's
    pythonfmu view, by name) map back to the scenario's ControllerParams and the sampling defaults:
    the adapter's ControllerParams.from_fmu_values / SamplingParams.from_fmu_values."""
    from ptac_cosim.core.params import ControllerParams
    from ptac_cosim.core.sampling import SamplingParams
    from ptac_cosim.fmus.parameters import default_discretisation

    scn = load_scenario(MODELS[model])
    view = _target(model).table().for_pythonfmu()
    values = {v.name: v.start for v in view.variables if v.causality == "parameter"}
    assert ControllerParams.from_fmu_values(values) == scn.params
    form = scn.controller_spec().form
    assert SamplingParams.from_fmu_values(values) == SamplingParams(discretisation=default_discretisation(form))


def test_the_controller_tables_h_max_is_the_core_default():
    """h_max exists once (core.sampled.DEFAULT_H_MAX): the controller FMU's start value and its
    h_next before initialization (pythonfmu and native: the native ptac_vars.c prints this table),
    and the controller's DefaultExperiment stepSize."""
    from ptac_cosim.core.sampled import DEFAULT_H_MAX, SamplingParams
    from ptac_cosim.fmus.native.ctable import vars_c

    assert SamplingParams().h_max == DEFAULT_H_MAX == 0.02
    target = _target("WingRockController")
    table = target.table()
    assert table["h_max"].start == table["h_next"].start == DEFAULT_H_MAX
    assert target.experiment()["step_size"] == DEFAULT_H_MAX
    c_text = vars_c(table, target.config, "{guid}")
    (line,) = [row for row in c_text.splitlines() if f"/* vr {table['h_max'].vr} */" in row]
    assert "0.02" in line, line
