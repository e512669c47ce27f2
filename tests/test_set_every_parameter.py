"""--set (and a campaign's [set]/[vary]) reaches every controller, schedule and sampling parameter,
whether or not the scenario file lists it (issue 22); an unknown name is refused with the names."""

from __future__ import annotations

import pytest

from ptac_cosim.cli import main
from ptac_cosim.config.errors import ScenarioError
from ptac_cosim.config.experiment import experiment
from ptac_cosim.core.errors import ParameterError


def test_parameters_the_file_does_not_list_are_set_where_they_belong():
    exp = experiment("wing-rock", overrides=["b_upper=3.0", "rho_max=50", "gain_factor=0.4", "cosim.h=0.005"])
    assert "b_upper" not in exp.source.tree["controller"]["params"]  # the file does not list it
    assert exp.params.b_upper == 3.0
    assert exp.scenario.sampling == {"rho_max": 50, "gain_factor": 0.4}
    assert exp.settings.h == 0.005
    with pytest.raises(ParameterError, match=r"rho_max = -1: must be finite and > 0"):
        experiment("wing-rock", overrides=["rho_max=-1"])


def test_an_unknown_name_lists_the_files_values_and_the_settable_ones():
    with pytest.raises(ScenarioError) as info:
        experiment("wing-rock", overrides=["b_uper=3.0"])
    text = str(info.value)
    assert text.startswith("--set b_uper: no such scenario value")
    for name in ("controller.params.T", "b_upper", "rho_max", "gain_factor", "chain_substeps", "fixed_step_guard"):
        assert name in text, name


def test_the_sampling_parameters_reach_the_controller_fmu(fmu_dir):
    from ptac_cosim.cosim.system import CONTROLLER, experiment_system, start_values

    exp = experiment("wing-rock", overrides=["rho_max=50", "substeps=3"])
    system = experiment_system(exp, fmu_dir=fmu_dir)
    try:
        starts = start_values(exp, system)[CONTROLLER]
    finally:
        system.close()
    assert starts["rho_max"] == 50 and starts["substeps"] == 3


def test_set_b_upper_on_wing_rock_runs(capsys, fmu_dir, tmp_path):
    code = main(["run", "wing-rock", "--set", "b_upper=3.0", "--no-reference", "--fmu-dir", str(fmu_dir),
                 "--out", str(tmp_path)])  # fmt: skip
    out, err = capsys.readouterr()
    assert code == 0 and "verdict: met" in out, out + err


def test_a_campaign_varies_parameters_the_file_does_not_list():
    from ptac_cosim.campaign import campaign_from_dict

    spec = campaign_from_dict(
        {
            "campaign": {"scenario": "wing-rock", "samples": 2},
            "set": {"gain_factor": 0.4},
            "vary": {"b_upper": {"kind": "uniform", "low": 3.0, "high": 4.0}, "rho_max": {"kind": "normal", "mean": 100,
                     "std": 1, "scale": True}},
        }
    )  # fmt: skip
    assert [v.path for v in spec.vary] == [("controller", "params", "b_upper"), ("controller", "sampling", "rho_max")]
    assert spec.base.scenario.sampling == {"gain_factor": 0.4}
