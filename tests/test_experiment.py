"""The Experiment: a scenario read and resolved once, variants without a re-read; the clock
helpers and the metrics every report computes its numbers with."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ptac_cosim.compare import run as compare
from ptac_cosim.config import scenario
from ptac_cosim.config.errors import ParameterError, ScenarioError
from ptac_cosim.config.experiment import Experiment, experiment
from ptac_cosim.config.scenario import load_scenario
from ptac_cosim.config.settings import CompareSettings
from ptac_cosim.core.clock import Clock, end_time, step_dtau, tau_of, tau_step, time_of
from ptac_cosim.engines import run as cosim
from ptac_cosim.results import metrics


class Count:
    """The scenario files read (:data:`ptac_cosim.config.scenario.READS`) and the scenarios resolved
    (:data:`~ptac_cosim.config.scenario.RESOLVED`) since it was made."""

    def __init__(self) -> None:
        self.reads0, self.resolved0 = scenario.READS[0], scenario.RESOLVED[0]

    @property
    def reads(self) -> int:
        return scenario.READS[0] - self.reads0

    @property
    def resolved(self) -> int:
        return scenario.RESOLVED[0] - self.resolved0


# ---------------------------------------------------------------------------- read and resolved once
def test_a_run_reads_and_resolves_its_scenario_once(fmu_dir):
    count = Count()
    r = cosim.run("wing-rock", fmu_dir=fmu_dir)
    assert r.ok
    assert (count.reads, count.resolved) == (1, 1)


def test_a_run_with_overrides_reads_once_and_resolves_twice(fmu_dir):
    count = Count()
    r = cosim.run("wing-rock", overrides=["T=0.6"], fmu_dir=fmu_dir)
    assert r.ok and r.experiment.T == 0.6
    # one read; two resolves of the tree read: the experiment's values (T = 0.6) and the file's
    # own values (T = 0.5), which the FMUs are built from, so that an override becomes a start
    # value of the FMUs instead of a rebuild (Experiment.fmu_base)
    assert (count.reads, count.resolved) == (1, 2)
    assert r.experiment.fmu_base.params.T == 0.5
    assert r.marks["end_of_prescribed_phase"] == end_time(0.6, r.experiment.delta)


def test_compare_reads_the_scenario_once():
    count = Count()
    result = compare.compare("wing-rock", ["ptac", "hua", "lqr", "asymptotic"], reference=True)
    assert [r.controller for r in result.runs] == ["ptac", "hua", "lqr", "asymptotic"]
    assert all(r.status == "finished" for r in result.runs), [(r.controller, r.status) for r in result.runs]
    assert count.reads == 1


def test_a_variant_reads_nothing():
    exp = experiment("wing-rock")
    count = Count()
    asymptotic = exp.variant(mode="asymptotic")
    shorter = exp.variant(values=[("T", 0.7)])
    assert count.reads == 0
    assert asymptotic.mode == "asymptotic" and not asymptotic.is_prescribed
    assert shorter.T == 0.7 and exp.T == 0.5  # the original is unchanged (frozen)
    assert shorter.fmu_base is exp.fmu_base  # the FMUs are the same
    with pytest.raises(ValueError, match="no file to vary"):
        Experiment.from_scenario(load_scenario("wing-rock")).variant(mode="asymptotic")


# ---------------------------------------------------------------------------- the clock
@pytest.mark.parametrize("T", [0.5, 1.0, 3.7])
def test_clock_round_trips(T):
    for t in (0.0, 0.1 * T, 0.5 * T, 0.9 * T, T * (1 - 1e-6)):
        assert time_of(tau_of(t, T), T) == pytest.approx(t, rel=1e-12, abs=0)
    for tau in (0.0, 0.3, 2.0, 20.0):
        # t = T(1 − e^{−τ}) is rounded to eps·T, which is eps·e^τ in τ = −ln(1 − t/T): the bound
        assert tau_of(time_of(tau, T), T) == pytest.approx(tau, rel=0, abs=4 * np.finfo(float).eps * math.exp(tau))
    for delta in (1e-3, 1e-6, 1e-9):
        assert end_time(T, delta) == T * (1 - delta)
        assert time_of(-math.log(delta), T) == pytest.approx(end_time(T, delta), rel=1e-15)
        clock = Clock(T, delta)
        assert clock.t_end == end_time(T, delta) and clock.tau_end == pytest.approx(-math.log(delta))
    for t in (0.0, 0.5 * T, 0.99 * T):
        for dtau in (0.05, 0.2, 1.0):
            h = tau_step(T, t, dtau)
            assert 0 < h < T - t
            assert step_dtau(T, t, h) == pytest.approx(dtau, rel=1e-12)
            assert tau_of(t + h, T) - tau_of(t, T) == pytest.approx(dtau, rel=1e-9)
        assert tau_step(T, t, step_dtau(T, t, 0.25 * (T - t))) == pytest.approx(0.25 * (T - t), rel=1e-12)


def test_experiment_checkpoints():
    exp = experiment("wing-rock")
    T, delta = exp.T, exp.delta
    cps = exp.checkpoints
    assert cps[-1] == ("T(1-δ)", T * (1 - delta))
    assert cps[:-1] == [(metrics.checkpoint_label(f), T * f) for f in metrics.CHECKPOINT_FRACTIONS]
    assert [label for label, _ in cps[:-1]] == ["0.5T", "0.9T", "0.99T", "T(1-1e-3)", "T(1-1e-6)"]
    assert exp.t_check == exp.clock.t_end == cps[-1][1]


# ---------------------------------------------------------------------------- metrics on known signals
def test_settling_time_of_an_exponential_is_exact():
    t = np.linspace(0.0, 5.0, 501)
    norms = np.exp(-3 * t)
    # log-linear interpolation between the last point above 1e-3 and the next: exact for e^{-3t}
    assert metrics.settling_time(t, norms, 1e-3) == pytest.approx(math.log(1e3) / 3, rel=1e-12)
    assert metrics.settling_time(t, norms, 2.0) == 0.0  # never above: the first time
    assert math.isnan(metrics.settling_time(t, norms, 1e-9))  # still above at the end
    assert math.isnan(metrics.settling_time(t, norms, 1e-3, until=1.0))  # still above at t = 1
    assert math.isnan(metrics.settling_time(t, np.where(t > 4, np.nan, norms), 1e-3))


def test_value_at_is_the_last_point_at_or_before_t():
    time = np.array([0.0, 1.0, 2.0, 3.0])
    values = np.array([10.0, 11.0, 12.0, 13.0])
    assert metrics.value_at(time, values, 1.5) == 11.0
    assert metrics.value_at(time, values, 2.0) == 12.0  # exactly on a point: that point
    assert metrics.value_at(time, values, 1.999999) == 11.0
    assert metrics.value_at(time, values, 3.0) == 13.0
    assert math.isnan(metrics.value_at(time, values, 3.5))  # the run ended before t
    assert math.isnan(metrics.value_at(time, values, -1.0))
    assert metrics.index_at(time, 2.5) == 2 and metrics.index_at(time, 4.0) is None


def test_u_energy_held_and_trapezoidal():
    time = np.array([0.0, 1.0, 3.0])
    u = np.array([1.0, 2.0, 3.0])
    assert metrics.u_energy(time, u, held=True) == 1.0 * 1 + 4.0 * 2  # u_k² h_k, the last u not held
    assert metrics.u_energy(time, u, held=False) == (1 + 4) / 2 * 1 + (4 + 9) / 2 * 2
    assert metrics.u_energy(time, np.array([1.0, np.nan, 3.0]), held=True) == 1.0  # non-finite: 0
    assert metrics.u_energy(time[:1], u[:1], held=True) == 0.0


def test_total_variation_and_scale_and_max_abs():
    time = np.array([0.0, 1.0, 2.0, 3.0])
    u = np.array([0.0, 1.0, -1.0, 2.0])
    assert metrics.total_variation(time, u) == 6.0
    assert metrics.total_variation(time, u, until=2.0) == 3.0
    assert metrics.total_variation(time, u, until=0.5) == 0.0
    assert metrics.scale(0.5) == 1.0 and metrics.scale(3.0) == 3.0 and metrics.scale(0.0) == 1.0
    assert metrics.max_abs(u) == 2.0 and metrics.max_abs(np.array([1.0, np.inf])) == math.inf
    assert math.isnan(metrics.max_abs(np.array([])))


def test_norm_is_euclidean_and_the_property_uses_max_1_x0():
    data = np.zeros(3, dtype=[("time", float), ("x1", float), ("x2", float), ("u", float)])
    data["time"] = [0.0, 0.5, 1.0]
    data["x1"], data["x2"] = [0.3, 3e-4, 0.0], [0.4, 4e-4, 0.0]
    assert metrics.state_names(data) == ["x1", "x2"]
    np.testing.assert_allclose(metrics.norm(data), [0.5, 5e-4, 0.0], rtol=1e-15)
    # ‖x(0)‖₂ = 0.5 < 1: the bound is absolute, tol·1
    name, ok, text = metrics.property_check(data["time"], metrics.norm(data), 0.7, "T(1 − δ)", 1e-3)
    assert name == "property" and ok
    assert text == "‖x‖₂ at T(1 − δ) (last grid point before it, t = 0.5) = 5.000e-04·max(1, ‖x(0)‖₂) ≤ tol = 0.001"
    _, ok, text = metrics.property_check(data["time"], metrics.norm(data), 0.5, "T(1 − δ)", 1e-4)
    assert not ok and text == "‖x‖₂ at T(1 − δ) = 5.000e-04·max(1, ‖x(0)‖₂) > tol = 0.0001"
    _, ok, text = metrics.property_check(data["time"], metrics.norm(data), 2.0, "T(1 − δ)", 1e-3)
    assert not ok and text == "the run stopped at t = 1 s, before T(1 − δ) = 2"


def test_a_run_builds_the_fmus_build_builds():
    """The FMUs of a run are built from the scenario file's own values exactly as ``ptac-cosim
    build`` builds them — with an override and with ``check_conditions=False`` too — so a run
    never rebuilds (or changes the defaults of) an FMU that ``build`` made, and back."""
    from ptac_cosim.fmus.targets import fmu_targets, scenario_targets

    built = {t.model: t.content_hash() for t in scenario_targets(load_scenario("wing-rock"))}
    for exp in (
        experiment("wing-rock"),
        experiment("wing-rock", overrides=["T=0.6", "gamma_rho=0.02"]),
        experiment("wing-rock", check_conditions=False),
    ):
        got = {t.model: t.content_hash() for t in fmu_targets(exp.scenario, exp.fmu_base)}
        assert got == built, exp.values


# ---------------------------------------------------------------------------------------------- variants
def test_with_params_keeps_the_scenario_consistent_and_checks_the_stop_time():
    from ptac_cosim.core.errors import ParameterError

    exp = experiment("wing-rock")
    asym = exp.with_params(mode="asymptotic")
    assert asym.mode == asym.scenario.mode == asym.params.mode == "asymptotic" and not asym.is_prescribed
    with pytest.raises(ParameterError, match=r"simulation.stop_time = 1.0: must be >= T = 2.0"):
        exp.with_params(T=2.0)
    with pytest.raises(ParameterError, match=r"simulation.stop_time = 0: must be > 0"):
        asym.with_controller(stop_time=0)


def test_a_variant_keeps_the_changes_made_by_replace():
    exp = experiment("wing-rock")
    assert exp.with_params(T=0.6).variant(values=[("plant.x0", [0.1, 0.0])]).T == 0.6
    val = exp.with_settings("[validation]", dtau=0.05).variant()
    assert val.settings.dtau == 0.05 and val.settings.sources["dtau"] == "[validation]"
    hua = exp.with_controller(form="hua", gamma_rho=0.0, rho_hat0=0.5).variant(values=[("simulation.delta", 1e-6)])
    assert hua.scenario.form == "hua" and hua.params.gamma_rho == 0.0 and hua.delta == 1e-6


@pytest.mark.parametrize(
    "value, needle",
    [
        ("cosim.schedule=[1]", "schedule = [1]: must be one of tau, fixed, hinted, error"),
        ("cosim.target=3", "target = 3: must be one of pythonfmu, native"),
        ("cosim.discretisation=true", "discretisation = True: must be one of implicit, emulation"),
        ("validation.band_signals=x1", "validation.band_signals = 'x1': must be a non-empty list of signal names"),
    ],
)
def test_bad_setting_types_are_one_clear_error(value, needle):
    from ptac_cosim.core.errors import ParameterError

    with pytest.raises(ParameterError) as info:
        experiment("wing-rock", overrides=[value])
    assert needle in str(info.value)


def test_mode_prescribed_on_a_file_that_leaves_the_mode_at_its_default(tmp_path):
    text = scenario.read_source("wing-rock", package="ptac_cosim.data.scenarios", kind="s", file_label="f")[0]
    text = text.replace('mode = "prescribed"', "# mode left at its default")
    assert 'mode = "prescribed"' not in text
    path = tmp_path / "default-mode.toml"
    path.write_text(text)
    assert experiment(path, mode="prescribed").mode == "prescribed"
    assert experiment(path, mode="exponential").mode == "exponential"


def test_a_scenario_without_a_cosim_table_takes_a_target(tmp_path):
    """``--target native`` is the experiment's target setting, not a ``--set cosim.target``
    (which needs a [cosim] table to set a value in); a campaign's too."""
    from ptac_cosim.campaign import base_experiment, campaign_from_dict

    text = scenario.read_source("benchmark", package="ptac_cosim.data.scenarios", kind="s", file_label="f")[0]
    head, _, rest = text.partition("[cosim]")
    path = tmp_path / "no-cosim.toml"
    path.write_text(head + "[validation]" + rest.partition("[validation]")[2])
    assert "[cosim]" not in path.read_text()
    assert experiment(path, target="native").settings.target == "native"
    spec = campaign_from_dict({"campaign": {"scenario": str(path), "samples": 1}})
    assert base_experiment(spec.with_target("native")).settings.target == "native"


def test_compare_variants_of_any_experiment_and_its_refusals(tmp_path, fmu_dir):
    from ptac_cosim.config.errors import ScenarioError
    from ptac_cosim.fmus.build import build_fmu
    from ptac_cosim.fmus.targets import plant_target

    asym = compare.controller_variant(Experiment.from_scenario(load_scenario("wing-rock")), "asymptotic")
    assert asym.mode == "asymptotic" and asym.settings.schedule == "hinted"  # no file: the fallback variant
    plant = build_fmu(plant_target(load_scenario("wing-rock")), fmu_dir).path
    path = tmp_path / "own-plant.toml"
    path.write_text(
        f'[plant]\nfmu = "{plant}"\n[controller]\nform = "normal"\nn = 2\nphi_n = ["x1", "x2"]\n'
        "[controller.params]\nT = 0.5\nk = [3.0, 3.0]\ntheta_hat0 = [0.0, 0.0]\nb_lower = 1.0\nb_sign = 1\n"
        "[simulation]\nstop_time = 1.0\n"
    )
    # a plant FMU has no nominal theta and b: Hua's reduction needs the [compare] table's (issue 22)
    with pytest.raises(ScenarioError, match=r"theta_nominal and b_nominal and its plant \(a plant FMU\)"):
        compare.controller_variant(experiment(path), "hua")
    assert "a plant FMU has no nominal theta and b" in compare.needs_nominal(experiment(path))
    # a campaign varies the FMU's own start values by name (issue 22: no longer refused)
    from ptac_cosim.campaign import campaign_from_dict

    spec = campaign_from_dict(
        {"campaign": {"scenario": str(path), "samples": 2}, "vary": {"x0": {"kind": "uniform", "low": -1, "high": 1}}}
    )
    assert [v.path for v in spec.vary] == [("plant", "start", "x0")]


def test_engine_options_and_the_verdicts_label():
    from ptac_cosim.engines.simulation import simulate

    exp = experiment("wing-rock", mode="asymptotic", overrides=["stop_time=1.0"])
    with pytest.raises(TypeError, match="csv belong to the 'cosim' engine"):
        simulate(exp, "reference", csv="never.csv")
    with pytest.raises(ValueError, match="engine 'fast'"):
        simulate(exp, "fast")
    ref = simulate(exp, "reference")
    assert "at the stop time 1 s" in ref.verdict().line()
    assert "at t = 0.5 " in ref.verdict(t_check=0.5).line()


def test_a_missing_controller_parameter_is_one_clear_error():
    """A [controller.params] table without a value that has no default (theta_hat0, k) names it,
    instead of the constructor's TypeError."""
    from ptac_cosim.core.errors import ParameterError
    from ptac_cosim.core.params import ControllerParams

    with pytest.raises(ParameterError, match=r"theta_hat0 = None: is required \(it has no default\)"):
        ControllerParams.from_mapping({"k": [3.0, 3.0], "T": 0.5})
    with pytest.raises(ParameterError, match=r"k = None: is required"):
        ControllerParams.from_mapping({"theta_hat0": [0.0]})


def test_the_estimates_settled_check_needs_estimates():
    from ptac_cosim.config.experiment import ValidationSettings
    from ptac_cosim.validate.theory import property_checks

    t = np.linspace(0.0, 1.0, 11)
    data = np.zeros(11, dtype=[("time", float), ("x1", float), ("u", float)])
    data["time"] = t
    checks = dict(property_checks(data, 1.0, 1.0, ValidationSettings()))
    passed, text = checks["estimates settled"]()
    assert not passed and "no estimate" in text


def _with_table(tmp_path, header: str, line: str):
    """wing-rock.toml with ``line`` in its table ``header`` (the table added if it has none)."""
    text = scenario.read_source("wing-rock", package="ptac_cosim.data.scenarios", kind="s", file_label="f")[0]
    text = (
        text.replace(f"\n{header}\n", f"\n{header}\n{line}\n", 1)
        if f"\n{header}\n" in text
        else f"{text}\n{header}\n{line}\n"
    )
    path = tmp_path / "tables.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    "header, line, error, needle",
    [
        ("[reference]", "budget = 5", ParameterError, "reference.budget = 5: unknown [reference] setting"),
        ("[reference]", "max_evaluations = 0.5", ParameterError, "reference.max_evaluations = 0.5: must be an integer"),
        ("[compare]", "b_nom = 1.0", ScenarioError, "[compare]: unknown key 'b_nom' (known: b_nominal, lqr, theta"),
        ("[compare.lqr]", "q = 1.0", ScenarioError, "[compare.lqr]: unknown key 'q' (known: Q, R, poles)"),
        (
            "[validation]",
            "u_tolerance = 1.0",
            ParameterError,
            "validation.u_tolerance = 1.0: unknown [validation] setting",
        ),
    ],
)
def test_every_settings_table_is_validated_with_the_experiment(tmp_path, header, line, error, needle):
    """A typo in any settings table is refused when the experiment is made — before anything runs,
    whichever command would read the table — in one line naming the value and the rule."""
    with pytest.raises(error) as info:
        experiment(_with_table(tmp_path, header, line))
    assert needle in str(info.value)


def test_the_settings_tables_reach_their_readers(tmp_path):
    from ptac_cosim.engines.reference import reference_budget

    exp = experiment(_with_table(tmp_path, "[reference]", "max_evaluations = 12345"))
    assert reference_budget(exp) == 12345
    assert reference_budget(experiment("wing-rock")) == 1_000_000  # the engine's default
    exp = experiment("wing-rock", overrides=["compare.b_nominal=3.0"])
    theta, b, lqr = compare._nominal(exp)
    assert (theta, b, lqr) == ((-26.6667, 0.67485), 3.0, {"Q": 1.0, "R": 0.01})
    assert exp.compare_settings.b_nominal == 3.0
    with pytest.raises(ScenarioError, match=r"\[compare.lqr\] must be a table"):
        CompareSettings.from_table({"lqr": 3})
