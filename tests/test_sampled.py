"""The sampled controller (core.sampled): its two discretisations and the step-aware law's limits."""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
import pytest
from draws import DTAU_05_DRAW
from fmpy.util import read_csv

from ptac_cosim.config.scenario import load_scenario
from ptac_cosim.core.errors import ParameterError
from ptac_cosim.core.linear import LinearFeedbackLaw
from ptac_cosim.core.params import ControllerParams
from ptac_cosim.core.sampled import SampledController, SamplingParams, implicit_control
from ptac_cosim.engines import run as cosim
from ptac_cosim.engines.reference import simulate_reference
from ptac_cosim.engines.sampled import simulate_sampled
from ptac_cosim.results import metrics

DATA = Path(__file__).parent / "data" / "emulation"
EXAMPLES = ("wing-rock", "benchmark")


@pytest.fixture(scope="module")
def laws():
    out = {}
    for name in EXAMPLES:
        scn = load_scenario(name)
        out[name] = (scn, scn.build_law())
    return out


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"discretisation": "explicit"}, "discretisation"),
        ({"substeps": 0}, "substeps"),
        ({"chain_substeps": 2.5}, "chain_substeps"),
        ({"rho_max": math.inf}, "rho_max"),
        ({"dtau": -1.0}, "dtau"),
    ],
)
def test_sampling_parameters_are_checked(kwargs, name):
    with pytest.raises(ParameterError) as err:
        SamplingParams(**kwargs)
    assert err.value.name == name and str(err.value).startswith(f"{name} = ")


def test_implicit_needs_a_step_aware_law():
    params = ControllerParams(k=(1.0, 2.0), theta_hat0=(0.0, 0.0), gamma_rho=0.0, mode="asymptotic")
    law = LinearFeedbackLaw(params, n=2, q=2)
    with pytest.raises(ParameterError, match="discretisation = 'implicit': needs the Theorem 1 or 2 law"):
        SampledController(law, SamplingParams())
    ctrl = SampledController(law, SamplingParams(discretisation="emulation"))
    ctrl.set_input(0, 1.0)
    assert ctrl.output().u == -1.0


def _residual(e, w, g, rho, k_mu, psi, ff, dh, eps):
    G = g * rho
    d = psi * psi * e / math.sqrt(psi * psi * e * e + eps * eps) + dh * ff * e / math.sqrt(ff * e * e + eps * eps)
    return e * (1 + G * k_mu) + G * d - w


def test_implicit_control_solves_the_backward_euler_equation():
    rng = np.random.default_rng(3)
    for _ in range(500):
        w = float(rng.normal() * 10 ** rng.uniform(-6, 3))
        g = float(10 ** rng.uniform(-5, -1))
        terms = dict(
            rho_hat=float(rng.uniform(0.5, 50)),
            k_mu=float(10 ** rng.uniform(0, 6)),
            psi=float(rng.normal() * 10 ** rng.uniform(-3, 4)),
            ff=float(10 ** rng.uniform(-3, 3)),
            delta_hat=float(rng.uniform(0, 3)),
            eps=0.1,
        )
        u, e = implicit_control(w, g, **terms)
        a = 1 + g * terms["rho_hat"] * terms["k_mu"]
        assert min(0.0, w / a) <= e <= max(0.0, w / a), "the root lies in [0, w/(1 + g rho k mu)]"
        scale = abs(w) + abs(g * terms["rho_hat"]) * (abs(terms["psi"]) + terms["delta_hat"] * math.sqrt(terms["ff"]))
        args = (terms["rho_hat"], terms["k_mu"], terms["psi"], terms["ff"], terms["delta_hat"], terms["eps"])
        assert abs(_residual(e, w, g, *args)) <= 1e-9 * scale
        assert u == (e - w) / g
        u_cap, e_cap = implicit_control(w, g, **terms, reach=2 / 3)
        assert abs(w - e_cap) <= (2 / 3) * abs(w) * (1 + 1e-12), "never more than reach of w removed"
        assert abs(u_cap) <= abs(u) * (1 + 1e-12)


@pytest.mark.parametrize("name", EXAMPLES)
def test_step_aware_u_tends_to_the_continuous_u(laws, name):
    """At random points, |u_implicit(h) − ρ̂ ū| falls at first order as h halves.

    The strict-feedback law's intermediate stages are implicit over their own τ-step Δτ_s
    (``stage_dtau``, a parameter of the discretisation like Δτ): the scheme tends to the paper's
    law as both go to 0, here with Δτ_s = 10·Δτ_h tied to the step (at a fixed Δτ_s it tends to
    the staged law, :class:`~ptac_cosim.core.strict_feedback.StagedStrictFeedbackLaw`)."""
    scn, law = laws[name]
    rng = np.random.default_rng(11)
    T, q = scn.params.T, law.q
    hs = [4e-4, 2e-4, 1e-4, 5e-5, 2.5e-5]
    ratios, worst = [], 0.0
    for _ in range(20):
        t = float(rng.uniform(0, 0.8 * T))
        x = rng.uniform(-1, 1, law.n).tolist()
        est = [*rng.uniform(-1, 1, q), float(rng.uniform(0, 0.5)), float(rng.uniform(1, 3))]
        cont = law.evaluate_point(t, x, est).u
        dist = []
        for h in hs:
            ctrl = SampledController(law, SamplingParams(stage_dtau=10 * h / (T - t)), t0=t)
            ctrl.est = list(est)
            for i, v in enumerate(x):
                ctrl.set_input(i, v)
            dist.append(abs(ctrl.oracle_output(h).u - cont))
        ratios += [a / b for a, b in zip(dist[:-1], dist[1:], strict=True) if b > 0]
        worst = max(worst, dist[-1] / max(1.0, abs(cont)))
    assert np.median(ratios) >= 1.8, ratios  # first order: halving h halves the difference
    assert min(ratios) >= 1.5, ratios
    assert worst <= 0.05, worst


@pytest.mark.parametrize("name", EXAMPLES)
def test_emulation_reproduces_the_previous_controller_bit_for_bit(fmu_dir, name):
    """``discretisation = emulation`` is the controller before the step-aware law, to the last bit
    (tests/data/emulation: the co-simulation written by commit 0894d26)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        r = cosim.run(name, overrides=[("cosim.discretisation", "emulation")], fmu_dir=fmu_dir)
    old = read_csv(str(DATA / f"{name}_cosim.csv"))
    # h_next is the only output allowed to differ: the tau schedule now hands the controller its dtau
    # and h_max too (before, only the hinted schedule did), and they enter h_next alone
    fields = [f for f in old.dtype.names if f != "h_next"]
    assert len(r.data) == len(old)
    for f in fields:
        np.testing.assert_array_equal(r.data[f], old[f], err_msg=f)


def test_sampled_reference_is_the_cosimulation(fmu_dir):
    """The sampled-data reference (no FMUs) and the co-simulation give the same trajectory."""
    scn = load_scenario("wing-rock")
    r = cosim.run(scn, fmu_dir=fmu_dir)
    s = simulate_sampled(scn, dtau=0.2, h_max=0.01)
    assert s.status == "finished" and len(s.data) == len(r.data)
    np.testing.assert_array_equal(s.data["time"], r.data["time"])
    for f in ("x1", "x2", "u", "theta_hat_1", "theta_hat_2", "delta_hat", "rho_hat", "s", "h_next"):
        np.testing.assert_allclose(s.data[f], r.data[f], rtol=1e-9, atol=1e-12 * np.max(np.abs(r.data[f])), err_msg=f)


def test_halving_the_steps_shrinks_the_distance_to_the_reference_at_first_order(fmu_dir):
    """h_max and Δτ halved twice: the co-simulation's distance to the continuous reference over
    [0, T/2] falls at first order or better — by at least 3.6 (first order: 4) over the two
    halvings, and by more than 1.5 at each."""
    scn = load_scenario("wing-rock")
    ref = simulate_reference(scn, points_per_tau=800)
    T = scn.params.T
    dist = []
    for dtau, h_max in ((0.2, 0.01), (0.1, 0.005), (0.05, 0.0025)):
        r = cosim.run(scn, dtau=dtau, h_max=h_max, fmu_dir=fmu_dir)
        on = r.data["time"] <= T / 2
        t = r.data["time"][on]
        gap = max(
            float(np.max(np.abs(r.data[x][on] - np.interp(t, ref.data["time"], ref.data[x])))) for x in ("x1", "x2")
        )
        dist.append(gap)
    assert dist[0] / dist[2] >= 3.6, dist
    assert dist[0] / dist[1] > 1.5 and dist[1] / dist[2] > 1.5, dist


@pytest.mark.parametrize("discretisation", ["implicit", "emulation"])
def test_state_round_trip_and_a_corrupt_state_refused(laws, discretisation):
    """get_state/set_state continue bit for bit; a state with a non-finite time, estimate, anchor
    or step is refused and changes nothing (the FMU's setFMUstate then rolls back)."""
    scn, law = laws["wing-rock"]
    ctrl = SampledController(law, SamplingParams(discretisation=discretisation, dtau=0.2, h_max=0.01))
    x = [0.2, 0.0]
    t, h = 0.0, 0.01
    for _ in range(5):
        for i, v in enumerate(x):
            ctrl.set_input(i, v)
        u = ctrl.output().u
        assert ctrl.step(t, h) == ""
        x = [x[0] + h * x[1], x[1] + h * (2.0 * u - 26.0 * x[0])]
        t += h
    saved = ctrl.get_state()
    ctrl.set_input(0, x[0])
    ctrl.set_input(1, x[1])
    first = ctrl.output()
    ctrl.step(t, h)
    ctrl.set_state(saved)
    ctrl.set_input(0, x[0])
    ctrl.set_input(1, x[1])
    again = ctrl.output()
    assert (again.u, again.est, again.h_next) == (first.u, first.est, first.h_next)
    if discretisation == "implicit":
        assert saved["gain_pred"] is not None, "the fixed step was the predicted one: its prediction is kept"
    cases = (
        ("time", math.nan, "must be finite"),
        ("est", [math.nan, 0.0, 0.0, 1.0], "must be finite"),
        ("steps", [0.01, math.inf], "must be finite"),
        ("steps", [0.01, -0.01], "inconsistent"),
        ("anchor", [t + 1.0, x], "inconsistent"),
        ("gain_pred", [t, math.nan, 1.0], "must be finite"),
        ("gain_pred", [t, 1.0], "gain prediction"),
        ("gain_meas", math.inf, "must be finite"),
    )
    for key, bad, rule in cases:
        if key == "anchor" and saved["anchor"] is None:
            continue  # the emulated law keeps no anchor sample
        corrupt = {**saved, key: bad}
        before = ctrl.get_state()
        with pytest.raises(ValueError, match=rule):
            ctrl.set_state(corrupt)
        assert ctrl.get_state() == before, key
    assert "must be finite" in ctrl.step(1e308, 1e308)  # t + h overflows: refused, nothing changes
    assert ctrl.get_state() == before


def test_gain_interval_is_raised_only_by_agreeing_measurements(laws):
    """The reach's interval of r = |b|/b_lower: the prior [1, b_ratio] unless the last two
    measurements agree; then its lower end is their smaller one over 1 + GAIN_MARGIN (clamped),
    its upper end stays b_ratio: the reach 2/(r_lo + r_hi) never exceeds the prior's."""
    from ptac_cosim.core import sampled

    scn, law = laws["wing-rock"]
    ctrl = SampledController(law, SamplingParams())
    rb = law.params.b_ratio
    assert ctrl.gain_interval(1.5) == (1.0, rb), "one measurement is not enough"
    ctrl.gain_meas = 1.5
    assert ctrl.gain_interval(None) == (1.0, rb)
    assert ctrl.gain_interval(1.5 * (1 + 2 * sampled.GAIN_AGREEMENT)) == (1.0, rb), "they disagree"
    assert ctrl.gain_interval(1.51) == (1.5 / (1 + sampled.GAIN_MARGIN), rb)
    ctrl.gain_meas = 0.5
    assert ctrl.gain_interval(0.5) == (1.0, rb), "implausible: below the prior"
    ctrl.gain_meas = 1.02
    assert ctrl.gain_interval(1.02) == (1.0, rb), "clamped into the prior"
    ctrl.gain_meas = rb
    assert ctrl.gain_interval(rb * 1.01) == (rb / (1 + sampled.GAIN_MARGIN), rb)
    assert ctrl.gain_interval(rb * 1.2) == (1.0, rb), "implausible: above the prior"


def test_learned_gain_makes_the_terminal_steps_deadbeat_at_dtau_05():
    """A robust-wing-rock draw with |b|/b_lower = 1.84 near T (run 704 of the Δτ 0.5 campaign):
    with the prior's minimax reach alone the terminal steps leave −0.29·A(0.5) ≈ −0.85 of s each
    and ‖x(T(1 − 1e-6))‖ is 6e-5·‖x0‖; the measured lower bound of the gain makes them nearly
    deadbeat."""
    scn = load_scenario("wing-rock", overrides=DTAU_05_DRAW)
    law = scn.build_law()
    seen = []

    class Probe(SampledController):
        def step(self, t, h):
            why = super().step(t, h)
            seen.append((self.time, self.gain_meas))
            return why

    import ptac_cosim.engines.sampled as sr

    real = sr.SampledController
    sr.SampledController = Probe
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            s = simulate_sampled(
                scn, law=law, sampling=SamplingParams(dtau=0.5, h_max=0.01), dtau=0.5, h_max=0.01, stop_time=0.5
            )
    finally:
        sr.SampledController = real
    d, T = s.data, scn.params.T
    norm = np.hypot(d["x1"], d["x2"])
    k6 = int(np.flatnonzero(d["time"] >= T * (1 - 1e-6) * (1 - 1e-15))[0])
    k9 = int(np.flatnonzero(d["time"] >= T * (1 - 1e-9) * (1 - 1e-15))[0])
    assert s.status == "finished"
    assert k9 <= 90
    assert norm[k6] <= 1e-9 * norm[0], norm[k6] / norm[0]
    r_true = float(scn.plant.b(T)) / 1.4
    late = [m for t, m in seen if T - t < 1e-4 and m is not None]
    assert late and max(abs(m / r_true - 1) for m in late) < 1e-3, (late, r_true)


# ------------------------------------------------------------------ issue 21: the step hint
ESCAPE3 = Path(__file__).resolve().parent / "data" / "escape3-equations.toml"


def _met(tr, exp) -> bool:
    d = tr.data
    nx = metrics.norm(d)
    i = np.searchsorted(d["time"], exp.t_check, side="right") - 1
    return tr.status == "finished" and nx[i] <= 1e-6 * max(1.0, nx[0])


@pytest.mark.parametrize("x0", [(-2.9, 4.84, 0.61), (-3.7, 0.11, 0.15)])
def test_the_hint_is_what_makes_a_large_state_meet(x0, monkeypatch):
    """escape3 from ‖x(0)‖ ≈ 5.7 and 3.7 (beyond the tested ball of 3): the τ grid alone diverges in
    the first steps; the τ grid honouring the controller's h_next meets, in at most 1.1× its steps."""
    import ptac_cosim.engines.sampled as sr
    from ptac_cosim.config.experiment import experiment

    exp = experiment(ESCAPE3, overrides=[("plant.x0", list(x0))])
    followed = sr.simulate_sampled(exp)
    assert _met(followed, exp), followed.status
    original = sr.make_schedule
    monkeypatch.setattr(sr, "make_schedule", lambda *a, **k: original(*a, **{**k, "honours_hint": False}))
    alone = sr.simulate_sampled(exp)
    assert not _met(alone, exp) and alone.steps < 20, alone.status
    assert followed.steps <= 1.1 * 315


def test_the_hint_is_a_halving_of_the_tau_step_and_binds_on_large_states():
    from ptac_cosim.config.experiment import experiment
    from ptac_cosim.core.clock import tau_step

    law = experiment("benchmark").scenario.build_law()
    sampling = SamplingParams(dtau=0.05, h_max=0.01)
    base = min(0.01, tau_step(2.0, 0.0, 0.05))
    seen = []
    for x0 in [(0.2, 0.2, 0.0), (3.0, 3.0, 3.0), (9.0, 3.0, -2.0)]:
        ctrl = SampledController(law, sampling)
        for i, v in enumerate(x0):
            ctrl.set_input(i, v)
        h = ctrl.output().h_next
        j = math.log2(base / h)
        assert j == round(j) and 0 <= j <= sampling.hint_levels, (x0, h)
        seen.append(round(j))
    assert seen[0] == 0 and seen[-1] >= 1, seen  # the nominal start takes the tau step, (9, 3, -2) a shorter one


def test_a_non_finite_stage_is_refused_with_its_name():
    from ptac_cosim.config.experiment import experiment

    law = experiment("benchmark").scenario.build_law()
    ctrl = SampledController(law, SamplingParams())
    for i, v in enumerate((1e200, 1e200, 0.0)):
        ctrl.set_input(i, v)
    out = ctrl.output()
    assert out.refusal.startswith("at t = 0.0: stage ") and out.u == 0.0, out.refusal
    assert "is not finite" in out.refusal or " = inf" in out.refusal or " = nan" in out.refusal
    assert ctrl.step(0.0, 0.01) == out.refusal
