"""Campaigns: the same table on a local process pool and on a dask LocalCluster, a worker
killed mid-campaign, ``--resume`` after an interrupt, failed runs as rows, bad input.

The campaigns are short wing-rock runs (x(0) in [-0.3, 0.3]², θ₁ scaled, b₀ on a grid, δ = 1e-3, stop at
T) on two workers; the FMUs are built once per session. A worker is killed with the
campaign's fault-injection hook (``PTAC_CAMPAIGN_KILL``: that run's worker SIGKILLs itself).
"""

from __future__ import annotations

import csv
import math
import pickle
import shutil
from pathlib import Path

import numpy as np
import pytest

from ptac_cosim import campaign as cp
from ptac_cosim.config.errors import ScenarioError
from ptac_cosim.config.scenario import load_scenario
from ptac_cosim.core.errors import ParameterError
from ptac_cosim.results import metrics

SPEC = """
[campaign]
name = "test-mc"
scenario = "wing-rock"
samples = 10
seed = 7
tol = 1e-6
checkpoints = [0.5, 0.9]

[set]
"simulation.delta" = 1e-3
"simulation.stop_time" = 0.5

[vary.x0]
kind = "uniform"
low = -0.3
high = 0.3

[vary."plant.params.theta1"]
kind = "uniform"
low = 0.8
high = 1.2
scale = true

[grid]
"plant.params.b0" = [2.0, 2.2]
"""
#: the columns that differ between two executions of the same runs
VOLATILE = {"wall_time", "attempts", "worker"}


def _table(out: Path) -> tuple[list[str], list[list[str]]]:
    """runs.csv: header and rows (strings, sorted by run), volatile columns dropped."""
    with (out / "runs.csv").open(newline="") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], rows[1:]
    keep = [i for i, c in enumerate(header) if c not in VOLATILE]
    return [header[i] for i in keep], sorted(([r[i] for i in keep] for r in body), key=lambda r: int(r[0]))


def _run_ids(out: Path) -> list[int]:
    with (out / "runs.csv").open(newline="") as f:
        return sorted(int(r["run"]) for r in csv.DictReader(f))


@pytest.fixture(scope="session")
def spec_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("campaign_spec") / "test-mc.toml"
    path.write_text(SPEC)
    return path


@pytest.fixture(scope="session")
def reference(tmp_path_factory, spec_file, fmu_dir) -> cp.CampaignResult:
    """The 20-run campaign on the local process pool (2 workers)."""
    out = tmp_path_factory.mktemp("campaign_pool")
    return cp.run_campaign(spec_file, workers=2, out=out, fmu_dir=fmu_dir, progress=False)


def test_pool_campaign_table_and_summary(reference):
    r = reference
    assert r.executed == 20 and len(r.rows) == 20, r.summary()
    assert [row["run"] for row in r.rows] == list(range(20))
    assert {row["status"] for row in r.rows} == {"finished"}, r.summary()
    assert all(row["met"] for row in r.rows), r.verdict()
    assert r.verdict().startswith("all 20 runs met the prescribed-time property"), r.verdict()
    for row in r.rows:  # inputs within their distributions; grid point by run id
        assert -0.3 <= row["x0[1]"] <= 0.3 and -0.3 <= row["x0[2]"] <= 0.3
        assert -26.6667 * 1.2 <= row["plant.params.theta1"] <= -26.6667 * 0.8
        assert row["plant.params.b0"] == (2.0, 2.2)[row["run"] // 10] and row["grid"] == row["run"] // 10
        assert np.isclose(row["xnorm_0"], np.hypot(row["x0[1]"], row["x0[2]"]), rtol=1e-12)
        assert 0 < row["settling_time"] < row["t_end"] == pytest.approx(0.5 * (1 - 1e-3))
        assert row["xnorm_end"] <= 1e-6 * max(1.0, row["xnorm_0"])
        assert row["xnorm_0.9T"] < row["xnorm_0.5T"] and row["steps"] > 0 and row["attempts"] == 1
    # common random numbers: sample j has the same x(0) and θ₁ at both grid points
    for j in range(10):
        a, b = r.rows[j], r.rows[10 + j]
        assert (a["x0[1]"], a["plant.params.theta1"]) == (b["x0[1]"], b["plant.params.theta1"])
    assert len({row["worker"] for row in r.rows}) == 2, "both workers ran"
    text = r.summary()
    assert "settling time" in text and "by grid point" in text and "worst" in text
    png = r.plot()
    assert png == r.out / "summary.png" and png.stat().st_size > 10_000
    assert not (r.out / ".fmus").exists(), "the extracted FMUs are removed at the end"


def test_dask_local_cluster_gives_the_same_table(reference, spec_file, fmu_dir, tmp_path):
    pytest.importorskip("distributed")
    r = cp.run_campaign(spec_file, workers=2, scheduler="local", out=tmp_path, fmu_dir=fmu_dir, progress=False)
    assert r.executed == 20 and "dask LocalCluster" in r.backend
    assert _table(tmp_path) == _table(reference.out)


def test_killed_worker_is_replaced_and_its_run_retried_once(reference, spec_file, fmu_dir, tmp_path, monkeypatch):
    monkeypatch.setenv(cp.KILL_ENV, "13")
    r = cp.run_campaign(spec_file, workers=2, out=tmp_path, fmu_dir=fmu_dir, progress=False)
    assert _run_ids(tmp_path) == list(range(20)), "every run exactly once"
    assert _table(tmp_path) == _table(reference.out)
    attempts = {row["run"]: row["attempts"] for row in r.rows}
    assert attempts[13] == 2, attempts
    assert r.executed == 20 and all(row["status"] == "finished" for row in r.rows)


def test_run_whose_worker_always_dies_is_a_killed_row(spec_file, fmu_dir, tmp_path, monkeypatch):
    spec = cp.load_campaign(spec_file)
    spec = cp.campaign_from_dict({**spec.data, "campaign": {**spec.data["campaign"], "samples": 3}, "grid": {}})
    monkeypatch.setenv(cp.KILL_ENV, "1*")
    r = cp.run_campaign(spec, workers=2, out=tmp_path, fmu_dir=fmu_dir, progress=False)
    assert _run_ids(tmp_path) == [0, 1, 2]
    status = {row["run"]: row["status"] for row in r.rows}
    assert status == {0: "finished", 1: "killed", 2: "finished"}, status
    assert "died" in r.rows[1]["error"] and "run 1: killed" in r.verdict()


def test_resume_runs_only_the_missing_runs(reference, spec_file, fmu_dir, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(reference.out, out)
    lines = (out / "runs.csv").read_text().splitlines(keepends=True)
    (out / "runs.csv").write_text("".join(lines[:13]) + lines[13][:25])  # 12 rows and a torn one
    with pytest.raises(ScenarioError, match="--resume"):
        cp.run_campaign(spec_file, workers=2, out=out, fmu_dir=fmu_dir, progress=False)
    r = cp.run_campaign(spec_file, workers=2, out=out, fmu_dir=fmu_dir, resume=True, progress=False)
    assert r.executed == 8 and len(r.rows) == 20
    assert _run_ids(out) == list(range(20))
    assert _table(out) == _table(reference.out)
    again = cp.run_campaign(spec_file, workers=2, out=out, fmu_dir=fmu_dir, resume=True, progress=False)
    assert again.executed == 0 and len(again.rows) == 20


def test_interrupted_campaign_keeps_its_rows_and_resumes(spec_file, fmu_dir, tmp_path, monkeypatch):
    spec = cp.load_campaign(spec_file)
    spec = cp.campaign_from_dict({**spec.data, "campaign": {**spec.data["campaign"], "samples": 6}, "grid": {}})
    append = cp.RunTable.append
    calls = []

    def interrupting(self, row):  # Ctrl-C arrives once two rows are written
        append(self, row)
        calls.append(row["run"])
        if len(calls) == 2:
            raise KeyboardInterrupt

    monkeypatch.setattr(cp.RunTable, "append", interrupting)
    with pytest.raises(KeyboardInterrupt):
        cp.run_campaign(spec, workers=2, out=tmp_path, fmu_dir=fmu_dir, progress=False)
    done = _run_ids(tmp_path)
    assert 2 <= len(done) < 6 and sorted(calls) == done, (calls, done)
    monkeypatch.setattr(cp.RunTable, "append", append)
    r = cp.run_campaign(spec, workers=2, out=tmp_path, fmu_dir=fmu_dir, resume=True, progress=False)
    assert r.executed == 6 - len(done)
    assert _run_ids(tmp_path) == list(range(6))


def test_failed_runs_are_rows_with_their_error(fmu_dir, tmp_path):
    spec = cp.campaign_from_dict(
        {
            "campaign": {"scenario": "wing-rock", "samples": 6, "seed": 2},
            # the emulated law (the paper's law sampled and held) diverges from these x(0)
            "set": {"simulation.stop_time": 0.5, "cosim.discretisation": "emulation"},
            "vary": {
                "gamma_rho": {"kind": "normal", "mean": 0.0, "std": 0.01},  # < 0 for some: a ParameterError
                "x0": {"kind": "uniform", "low": [9.0, 9.0], "high": [10.0, 10.0]},  # diverges at this schedule
            },
        }
    )
    r = cp.run_campaign(spec, workers=2, out=tmp_path, fmu_dir=fmu_dir, progress=False, trajectories=True)
    assert _run_ids(tmp_path) == list(range(6))
    by_status = {row["status"] for row in r.rows}
    errors = [row for row in r.rows if row["status"] == "error"]
    assert errors and all(row["error"].startswith("ParameterError: gamma_rho = -") for row in errors), errors
    assert all(row["gamma_rho"] < 0 for row in errors)
    sim_failures = [row for row in r.rows if row["status"] in ("discarded", "failed", "non-finite")]
    assert sim_failures and all(row["error"] for row in sim_failures), by_status
    assert not any(row["met"] for row in r.rows)
    for row in r.rows:  # a trajectory for each run that ran (up to where it stopped), none for an exception
        assert (tmp_path / "runs" / f"{row['run']:06d}.csv").is_file() == (row["status"] != "error"), row
    verdict = r.verdict()
    assert verdict.startswith("6 of 6 runs did not meet") and "run 0" in verdict and "gamma_rho" in verdict


def test_bad_input_names_the_value_and_the_rule(spec_file, fmu_dir, tmp_path):
    base = {"campaign": {"scenario": "wing-rock", "samples": 2}}

    def spec(**tables):
        return cp.campaign_from_dict({**base, **tables})

    with pytest.raises(ParameterError, match=r"vary\.x0\.kind = 'gauss': unknown distribution.*uniform, normal"):
        spec(vary={"x0": {"kind": "gauss", "low": 0, "high": 1}})
    with pytest.raises(ScenarioError, match="'nosuch': no such scenario value"):
        spec(vary={"nosuch": {"kind": "uniform", "low": 0, "high": 1}})
    with pytest.raises(ScenarioError, match="'dtau' is ambiguous.*cosim.dtau.*validation.dtau"):
        spec(grid={"dtau": [0.1, 0.2]})
    with pytest.raises(ParameterError, match=r"vary\.x0\.low = 1: must be <= high = 0"):
        spec(vary={"x0": {"kind": "uniform", "low": 1, "high": 0}})
    with pytest.raises(ParameterError, match=r"must be a number or a list of 2"):
        spec(vary={"x0": {"kind": "uniform", "low": [0, 0, 0], "high": 1}})
    with pytest.raises(ParameterError, match="only a number or a list of numbers"):
        spec(vary={"controller.form": {"kind": "uniform", "low": 0, "high": 1}})
    with pytest.raises(ScenarioError, match="already set by set.x0"):
        spec(set={"x0": [1.0, 0.0]}, vary={"x0": {"kind": "normal", "mean": 0, "std": 1}})
    with pytest.raises(ParameterError, match=r"campaign\.samples = 0: must be an integer >= 1"):
        cp.campaign_from_dict({"campaign": {"scenario": "wing-rock", "samples": 0}})
    with pytest.raises(ScenarioError, match="unknown scenario 'no-such-plant'"):
        cp.campaign_from_dict({"campaign": {"scenario": "no-such-plant"}})
    with pytest.raises(ScenarioError, match="unknown field"):
        cp.campaign_from_dict({"campaign": {"scenario": "wing-rock", "sample": 3}})
    with pytest.raises(ScenarioError, match="unknown campaign 'nope'"):
        cp.load_campaign("nope")
    with pytest.raises(ParameterError, match=r"--workers = 0: must be an integer >= 1"):
        cp.run_campaign(spec_file, workers=0, out=tmp_path / "w", fmu_dir=fmu_dir)
    with pytest.raises(ScenarioError, match="grid point 1"):
        cp.run_campaign(
            spec(grid={"controller.params.T": [0.5, -1.0]}), out=tmp_path / "g", fmu_dir=fmu_dir, progress=False
        )


def test_unreachable_scheduler_is_a_parameter_error(spec_file, fmu_dir, tmp_path):
    pytest.importorskip("distributed")
    with pytest.raises(ParameterError, match=r"--scheduler = 'tcp://127.0.0.1:9': no dask scheduler reachable"):
        cp.run_campaign(
            spec_file, scheduler="tcp://127.0.0.1:9", out=tmp_path, fmu_dir=fmu_dir, progress=False, connect_timeout=1
        )
    assert not (tmp_path / ".fmus").exists() and not (tmp_path / ".attempts").exists(), "cleaned up after the error"


def test_draws_depend_on_seed_and_run_only():
    v = cp.Vary(key="x0", path=("plant", "x0"), kind="uniform", a=-10.0, b=10.0)
    assert v.draw(5, 3, [0.0, 0.0]) == v.draw(5, 3, [0.0, 0.0])
    assert v.draw(5, 3, [0.0, 0.0]) != v.draw(5, 4, [0.0, 0.0]) != v.draw(6, 3, [0.0, 0.0])
    twin = cp.Vary(key="plant.x0", path=("plant", "x0"), kind="uniform", a=-10.0, b=10.0)
    assert twin.draw(5, 3, [0.0, 0.0]) != v.draw(5, 3, [0.0, 0.0]), "one stream per quantity"
    factor = cp.Vary(key="theta1", path=("plant", "params", "theta1"), kind="uniform", a=0.8, b=1.2, scale=True)
    assert 0.8 * -26.0 >= factor.draw(5, 3, -26.0) >= 1.2 * -26.0  # a factor of the base value


def test_shipped_campaign_stays_within_the_assumptions():
    spec = cp.load_campaign("wing-rock-mc")
    assert spec.n_runs == 1000 and "wing-rock-mc" in cp.campaign_names()
    vary = {v.key: v for v in spec.vary}
    assert vary["x0"].a == [-10.0, -10.0] and vary["x0"].b == [10.0, 10.0]
    scn = load_scenario(spec.scenario, overrides=list(spec.fixed))
    b_low = vary["plant.params.b0"].a * scn.plant.b0 - scn.plant.b_amp  # inf of b(t) over the campaign
    assert scn.params.b_lower <= b_low, "Assumption 2: |b(t)| >= b_lower for every run"
    b_high = vary["plant.params.b0"].b * scn.plant.b0 + scn.plant.b_amp  # sup of b(t) over the campaign
    assert b_high <= scn.params.b_upper, "the step-aware law's bound: |b(t)| <= b_upper for every run"
    for key in ("theta1", "theta2", "b0"):
        v = vary[f"plant.params.{key}"]
        assert v.scale and (v.a, v.b) == (0.8, 1.2), v


@pytest.mark.parametrize("name, b_terms", [("robust-wing-rock", ("b0",)), ("robust-benchmark", ("b0", "b_amp"))])
def test_robustness_campaigns_stay_within_the_assumptions(name, b_terms):
    spec = cp.load_campaign(name)
    assert spec.n_runs == 1000
    vary = {v.key: v for v in spec.vary}
    assert vary["x0"].kind == "ball" and vary["x0"].b == 10.0 and not any(vary["x0"].a)  # ‖x(0)‖ ≤ 10
    scn = load_scenario(spec.scenario, overrides=list(spec.fixed))
    p = scn.plant
    if "b_amp" in b_terms:  # b = b0 + b_amp cos(10 t)
        b_low = vary["plant.params.b0"].a * p.b0 - vary["plant.params.b_amp"].b * p.b_amp
        b_high = vary["plant.params.b0"].b * p.b0 + vary["plant.params.b_amp"].b * p.b_amp
    else:  # b = b0 + b_amp sgn(.) cos t
        b_low = vary["plant.params.b0"].a * p.b0 - p.b_amp
        b_high = vary["plant.params.b0"].b * p.b0 + p.b_amp
    assert 0 < scn.params.b_lower <= b_low + 1e-12, "Assumption 2: |b(t)| >= b_lower for every run"
    assert b_high <= scn.params.b_upper + 1e-12, "the step-aware law's bound: |b(t)| <= b_upper for every run"
    assert scn.params.k[-1] > 1 / (scn.params.b_lower * scn.params.rho_hat0)


@pytest.mark.filterwarnings("ignore::RuntimeWarning", "ignore::UserWarning")  # the diverging run, inside the FMUs
def test_reset_reuse_matches_fresh_instances(fmu_dir):
    from ptac_cosim.config.experiment import experiment
    from ptac_cosim.cosim.schedules import Fixed
    from ptac_cosim.cosim.system import CONTROLLER, PLANT, experiment_system
    from ptac_cosim.engines.simulation import simulate
    from ptac_cosim.fmus.parameters import controller_start_values, plant_start_values

    base = experiment("wing-rock", overrides=[("simulation.delta", 1e-3), ("simulation.stop_time", 0.5)])
    first = base.variant(values=[("plant.x0", [0.5, -0.2]), ("plant.params.theta1", -24.0)])
    diverging = base.variant(  # the emulated law diverges from here
        values=[("plant.x0", [10.0, 10.0]), ("cosim.discretisation", "emulation")]
    )
    last = base.variant(values=[("plant.x0", [-0.3, 0.8])])
    bad = {  # an FMU parameter the controller refuses at exitInitializationMode: an Error, the instances freed
        CONTROLLER: {**controller_start_values(first.params), "substeps": 0},
        PLANT: plant_start_values(first.scenario),
    }
    with experiment_system(first, fmu_dir=fmu_dir).keep_instances("reset") as system:
        a = simulate(first, system=system)
        refused = system.run(Fixed(0.01), stop_time=0.05, record=["u"], start_values=bad)
        b = simulate(diverging, system=system)
        c = simulate(last, system=system)
        d = simulate(first, system=system)
    assert refused.status == "failed" and "substeps" in str(refused.failure), refused.summary()
    assert a.ok and c.ok and d.ok and not b.ok, [r.status for r in (a, b, c, d)]
    assert np.array_equal(a.data, d.data), "the same scenario again on reset instances"
    for exp, kept in ((first, a), (last, c)):
        fresh = simulate(exp, fmu_dir=fmu_dir)
        assert np.array_equal(fresh.data, kept.data), "a reset instance runs bit-identically to a fresh one"


def test_command_line(reference, spec_file, fmu_dir, tmp_path, capsys):
    import argparse

    from ptac_cosim import cli
    from ptac_cosim.cli import campaign as campaign_cli

    parser = argparse.ArgumentParser(prog="ptac-cosim")
    campaign_cli.add_parser(parser.add_subparsers(dest="command"))
    out = tmp_path / "out"
    shutil.copytree(reference.out, out)
    argv = ["campaign", str(spec_file), "--out", str(out), "--resume", "--fmu-dir", str(fmu_dir), "--no-progress"]
    assert campaign_cli.command(parser.parse_args(argv)) == 0  # every run is in runs.csv: nothing to run
    text = capsys.readouterr().out
    assert "all 20 runs met the prescribed-time property" in text and "summary.png" in text, text
    with pytest.raises(ScenarioError, match="does not exist"):
        campaign_cli.command(parser.parse_args(["campaign", str(tmp_path / "missing.toml")]))
    if "campaign" not in cli._parser().format_help():
        pytest.skip("ptac-cosim campaign is not wired into cli.py yet")
    assert cli.main(["campaign", str(tmp_path / "missing.toml")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_ball_draws_stay_in_the_ball_and_fill_it():
    from ptac_cosim.campaign import Vary

    v = Vary(key="x0", path=("plant", "x0"), kind="ball", a=[1.0, -1.0, 0.0], b=10.0)
    pts = np.array([v.draw(3, i, [0.2, 0.0, -0.2]) for i in range(3000)])
    r = np.linalg.norm(pts - [1.0, -1.0, 0.0], axis=1)
    assert r.max() <= 10.0 and r.max() > 9.8
    assert abs(np.mean(r <= 5.0) - 0.125) < 0.03  # volume fraction (1/2)^3
    assert v.draw(3, 7, [0.2, 0.0, -0.2]) == v.draw(3, 7, [0.2, 0.0, -0.2])  # deterministic


def test_relative_out_and_fmu_dir(fmu_dir, tmp_path, monkeypatch):
    """Relative --out and --fmu-dir work from any directory (the workers get absolute paths)."""
    import os

    spec = cp.campaign_from_dict(
        {
            "campaign": {"scenario": "wing-rock", "samples": 2, "seed": 3},
            "set": {"simulation.stop_time": 0.5, "simulation.delta": 1e-3},
            "vary": {"x0": {"kind": "uniform", "low": -0.3, "high": 0.3}},
        }
    )
    monkeypatch.chdir(tmp_path)
    r = cp.run_campaign(spec, workers=1, out="rel-out", fmu_dir=os.path.relpath(fmu_dir), progress=False)
    assert [row["status"] for row in r.rows] == ["finished", "finished"], r.rows
    assert all(row["met"] for row in r.rows)
    assert (tmp_path / "rel-out" / "runs.csv").is_file()
    # the default checkpoints are the reports' (metrics.CHECKPOINT_FRACTIONS): 0.5T .. T(1 - 1e-6)
    assert spec.checkpoints == metrics.CHECKPOINT_FRACTIONS
    checkpoint_columns = [c for c in r.rows[0] if c.startswith("xnorm_") and c.endswith("T")]
    assert checkpoint_columns == ["xnorm_0.5T", "xnorm_0.9T", "xnorm_0.99T", "xnorm_0.999T", "xnorm_0.999999T"]
    for row in r.rows:
        assert row["xnorm_0.99T"] < row["xnorm_0.9T"] and row["xnorm_0.999T"] == row["xnorm_end"]  # δ = 1e-3


def test_step_over_hint_is_the_largest_step_to_hint_ratio_before_t_end():
    d = np.zeros(5, dtype=[("time", float), ("h_next", float), ("h", float)])
    d["time"] = [0.0, 0.1, 0.2, 0.3, 0.4]
    d["h"] = [0.1, 0.1, 0.1, 0.1, 0.0]
    d["h_next"] = [0.2, 0.05, 0.1, 0.001, 0.3]  # the 0.3 -> 0.001 step starts at t_end: not counted
    assert metrics.step_over_hint(d, until=0.3) == pytest.approx(2.0)
    assert math.isnan(metrics.step_over_hint(d[["time", "h"]], until=0.3))  # no h_next recorded


def test_diverged_runs_stepped_past_the_controllers_hint(fmu_dir, tmp_path):
    # x(0) = [9, 9]..[10, 10] diverges at wing rock's default schedule (tau, dtau 0.2, h_max 0.01)
    # with the emulated law: the schedule steps far past h_next; the scenario's own x(0) does not
    spec = cp.campaign_from_dict(
        {
            "campaign": {"scenario": "wing-rock", "samples": 2, "seed": 5},
            "set": {"simulation.stop_time": 0.5, "cosim.discretisation": "emulation"},
            "grid": {"x0": [[0.2, 0.0], [9.5, 9.5]]},
        }
    )
    r = cp.run_campaign(spec, workers=1, out=tmp_path, fmu_dir=fmu_dir, progress=False)
    small = [row for row in r.rows if row["xnorm_0"] < 1]
    large = [row for row in r.rows if row["xnorm_0"] > 1]
    assert all(row["met"] for row in small) and not any(row["met"] for row in large), r.rows
    assert max(row["step_over_hint"] for row in small) < 10 < min(row["step_over_hint"] for row in large), r.rows
    assert "largest step/h_next" in r.verdict(), r.verdict()
    assert max(row["u_0"] for row in small) < 10 < min(row["u_0"] for row in large), r.rows  # |u(0)|


def test_tasks_carry_their_experiment_and_the_worker_reads_no_file(spec_file, fmu_dir, tmp_path):
    """The campaign reads the scenario once (the spec's base experiment, which the plan reuses);
    every task carries its run's experiment — the grid point's values and the draws — and
    pickles; a worker reads nothing."""
    from ptac_cosim.campaign import driver, runs
    from ptac_cosim.config import scenario

    reads = scenario.READS[0]
    spec = cp.load_campaign(spec_file)
    cols, make_task = driver._plan(spec, tmp_path, fmu_dir, False)
    tasks = [make_task(i) for i in range(spec.n_runs)]
    assert scenario.READS[0] == reads + 1, "one read: the base experiment"
    task = pickle.loads(pickle.dumps(tasks[13]))
    exp = task.experiment
    assert exp == tasks[13].experiment and exp.scenario.plant.b0 == 2.2 and task.grid == 1 and task.sample == 3
    inputs = dict(task.inputs)
    assert list(exp.scenario.x0) == [inputs["x0[1]"], inputs["x0[2]"]]
    assert exp.scenario.plant.theta1 == inputs["plant.params.theta1"] and exp.delta == 1e-3
    assert task.estimates == exp.estimate_names == ("theta_hat_1", "theta_hat_2", "delta_hat", "rho_hat")
    try:
        row = cp.execute(task)
    finally:
        for system in runs._SYSTEMS.values():
            system.close()
        runs._SYSTEMS.clear()
    assert scenario.READS[0] == reads + 1, "the worker read no scenario file"
    assert row["status"] == "finished" and row["met"] and set(cols) <= set(row), row


def test_progress_bar_into_a_file_writes_the_final_line_once(reference, spec_file, fmu_dir, tmp_path, capsys):
    """The package's progress bar (not a terminal: a line every 10 s and the final one, once);
    a resumed campaign's bar counts the runs already in the table."""
    import re

    out = tmp_path / "out"
    shutil.copytree(reference.out, out)
    lines = (out / "runs.csv").read_text().splitlines(keepends=True)
    (out / "runs.csv").write_text("".join(lines[:-2]))  # the last two runs to do again
    capsys.readouterr()
    r = cp.run_campaign(spec_file, workers=2, out=out, fmu_dir=fmu_dir, resume=True, progress=True)
    assert r.executed == 2
    bars = [line for line in capsys.readouterr().err.splitlines() if line.startswith("campaign test-mc [")]
    assert len(bars) == 1, bars
    assert re.fullmatch(r"campaign test-mc \[#{30}\] 20/20 runs  \d+\.\d\d runs/s  ETA 0s  0 not met", bars[0]), bars


def test_public_names_and_a_light_command_import():
    """Every public name resolves from its module; ``ptac-cosim`` imports the campaign command
    (``ptac_cosim.cli.campaign``) but none of the campaign package until a campaign runs."""
    import subprocess
    import sys

    assert set(cp.__all__) == set(cp._HOMES)
    for name in cp.__all__:
        assert getattr(cp, name) is getattr(__import__(f"ptac_cosim.campaign.{cp._HOMES[name]}", fromlist=[name]), name)
    code = (
        "import sys, ptac_cosim.cli; "
        "print(sorted(m for m in sys.modules if m.startswith(('ptac_cosim.campaign', 'ptac_cosim.cli.campaign'))))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "['ptac_cosim.cli.campaign']", out


def test_more_set_values_give_their_own_base_experiment(spec_file):
    """``campaign --target native`` and added [set] values come after the spec was read: the
    base experiment follows them (variants of the one resolved, no second read), and a spec
    whose values changed otherwise never reuses a base resolved without them; the target is
    part of the spec's hash (a resumed table holds the runs of one build only)."""
    import dataclasses

    from ptac_cosim.campaign import base_experiment
    from ptac_cosim.config import scenario

    spec = cp.load_campaign(spec_file)
    assert base_experiment(spec).settings.target == "pythonfmu"
    reads = scenario.READS[0]
    native = spec.with_target("native")
    assert base_experiment(native).settings.target == "native" and scenario.READS[0] == reads
    assert native.spec_hash() != spec.spec_hash() and spec.with_target(None).spec_hash() == spec.spec_hash()
    finer = spec.with_fixed(("simulation.delta", 1e-6))
    assert base_experiment(finer).delta == 1e-6 and scenario.READS[0] == reads
    changed = dataclasses.replace(spec, fixed=(*spec.fixed, ("simulation.delta", 1e-6)))
    assert base_experiment(changed).delta == 1e-6
    other = dataclasses.replace(spec, scenario="benchmark", fixed=(), vary=(), grid=())
    assert base_experiment(other).name == "benchmark"
