"""Fuzzed FMI call sequences on the controller and plant FMUs (issue 6, part 1).

hypothesis draws call sequences from the grammar of :mod:`fuzz_harness` (hostile
parameters and inputs, step sizes from 1e-15 to 10 across and past T, calls in the wrong
state); each is played in a worker subprocess (one per test, one FMU model per process), so a
crash fails the test with the worker's exit status instead of killing pytest. The worker
checks every call (see :mod:`fuzz_harness`): an FMI status the call may return here, never
Fatal; a Discard where one is due; every refusal logged naming the variable and the rule; a
refused call changes nothing; every output finite after every call.

Every test runs on the three back ends (issues 16, 24): the pythonfmu FMUs, the native C FMUs
(``[native]`` in the test ids) and their FMI 3.0 build (``[native3]``; both skipped where there
is no C compiler), with the same grammar,
the same oracle (where the back ends differ by design, :mod:`fuzz_harness` says how) and the
same pinned refusals.

The examples are bounded and derandomized (CI is deterministic); ``PTAC_FUZZ_EXAMPLES``
sets their number per FMU (default 40). ``scripts/fuzz_fmus.py`` is the long run
(``--backend native`` / ``native3`` for the native FMUs).

The fixed sequences below pin what the fuzzing found, each with the refusal it must log.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest
from fuzz_harness import BACKENDS, MODELS, NAN, Worker, classify, generate, prepare
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

EXAMPLES = int(os.environ.get("PTAC_FUZZ_EXAMPLES", "40"))
FUZZ = settings(
    max_examples=EXAMPLES,
    deadline=None,
    derandomize=True,
    database=None,
    print_blob=False,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)


class HypothesisChooser:
    """The grammar's decisions drawn by hypothesis (so that a failure shrinks)."""

    def __init__(self, data: st.DataObject) -> None:
        self.data = data

    def choice(self, options):
        return self.data.draw(st.sampled_from(list(options)))

    def integer(self, lo: int, hi: int) -> int:
        return self.data.draw(st.integers(lo, hi))

    def uniform(self, lo: float, hi: float) -> float:
        return self.data.draw(st.floats(lo, hi, allow_nan=False, allow_infinity=False))

    def chance(self, p: float) -> bool:
        return self.data.draw(st.integers(0, 999)) < round(1000 * p)


@pytest.fixture(scope="module", params=BACKENDS)
def env(request, tmp_path_factory) -> tuple[Path, Path, dict]:
    """The four FMUs of one back end built and extracted once: (fmu_dir, unzip_dir, infos)."""
    if request.param in ("native", "native3") and shutil.which("cc") is None:
        pytest.skip("no C compiler (cc): the native FMUs cannot be built here")
    return prepare(tmp_path_factory.mktemp(f"fuzz-{request.param}"), backend=request.param)


def backend(env) -> str:
    """The back end of the FMUs of ``env``."""
    return next(iter(env[2].values())).backend


def step_refusal(env) -> str:
    """The status of a doStep refused in the wrong state: pythonfmu has only Discard for it; a
    native FMU returns fmi2Error (a call in the wrong state, as the FMI 2.0 state machine has it)."""
    return "Error" if backend(env) in ("native", "native3") else "Discard"


def worker(env, timeout: float = 120) -> Worker:
    """A worker for the FMUs of ``env`` (their back end from the model infos)."""
    fmu_dir, unzip_dir, infos = env
    return Worker(fmu_dir, unzip_dir, timeout=timeout, backend=backend(env))


def assert_clean(report: dict) -> None:
    """A worker report with no crash, no Fatal, no violation and no harness error."""
    assert "crash" not in report, f"worker crashed: {report['crash']}"
    assert "harness_error" not in report, report["harness_error"]
    assert not report["fatal"], report["violations"]
    assert report["violations"] == [], "\n".join(report["violations"])
    assert report["statuses"]["Fatal"] == 0


def play(env, model: str, ops: list[list]) -> dict:
    """One sequence in a worker subprocess of its own; the report, once the worker exited 0."""
    with worker(env) as w:
        report = w.run({"id": 0, "model": model, "ops": ops})
        rc = w.close()
    assert rc == 0 or "crash" in report, f"worker exit status {rc}"
    return report


def refusals(report: dict, call: str = "") -> list[tuple[str, str, str, str]]:
    """(kind, rule, variable, detail) of the refusals of the calls whose label contains ``call``."""
    return [(r["kind"], r["rule"], r["var"], r["detail"]) for r in report["refusals"] if call in r["call"]]


# ---------------------------------------------------------------------------- random sequences
@pytest.mark.parametrize("model", MODELS)
def test_random_call_sequences(env, model):
    info = env[2][model]
    seen = {"sequences": 0, "calls": 0, "Discard": 0, "Error": 0}
    with worker(env) as w:

        @FUZZ
        @given(st.data())
        def check(data):
            ops = generate(HypothesisChooser(data), info, max_ops=25)
            report = w.run({"id": seen["sequences"], "model": model, "ops": ops})
            assert_clean(report)
            seen["sequences"] += 1
            seen["calls"] += report["calls"]
            for r in report["refusals"]:
                seen[r["kind"]] += 1

        check()
        rc = w.close()
    assert rc == 0, f"worker exit status {rc}: {w.crashes}"
    assert seen["sequences"] >= EXAMPLES and seen["calls"] >= 20 * seen["sequences"], seen
    # the sequences reached the refusal paths, not only the happy one
    assert seen["Discard"] > 0 and seen["Error"] > 0, seen


# ---------------------------------------------------------------------------- what the fuzzing found
INIT = [["setup", 0.0, None, None], ["enter"], ["exit"]]


@pytest.mark.parametrize("model", MODELS)
def test_wrong_state_calls_are_refused_and_change_nothing(env, model):
    """exitInitializationMode twice used to re-initialise a running instance (the plant's
    state went back to x0, the controller's estimates to their start values), and a late
    setupExperiment moved the controller's clock: now each is an Error and changes nothing.
    The worker checks that the outputs read the same before and after each refused call."""
    _, _, infos = env
    x = infos[model].of("input")[0]
    ops = [
        ["step", None, 0.01],  # before initialisation: Discard
        ["setup", 0.0, None, None],
        ["exit"],  # without enter
        ["enter"],
        ["enter"],  # twice
        ["exit"],
        ["set", "Real", x.vr, 0.3],
        ["step", None, 0.01],
        ["step", None, 0.01],
        ["exit"],  # twice
        ["setup", 0.3, None, None],  # after initialisation
        ["enter"],
        ["terminate"],
        ["step", None, 0.01],  # after terminate
        ["set", "Real", x.vr, 0.1],
        ["terminate"],
    ]
    report = play(env, model, ops)
    assert_clean(report)
    got = [(kind, rule, var, detail) for kind, rule, var, detail in refusals(report) if rule == "lifecycle"]
    step = step_refusal(env)
    fmi3 = backend(env) == "native3"  # FMI 3.0 has no setupExperiment: its times go with enterInitializationMode
    late_setup = (
        [] if fmi3 else [("Error", "lifecycle", "setupExperiment", "not allowed after initialization (ignored)")]
    )
    assert got == [
        (step, "lifecycle", "doStep", "(call exitInitializationMode first)"),
        ("Error", "lifecycle", "exitInitializationMode", "not allowed before initialization (ignored)"),
        ("Error", "lifecycle", "enterInitializationMode", "not allowed in initialization mode (ignored)"),
        ("Error", "lifecycle", "exitInitializationMode", "not allowed after initialization (ignored)"),
        *late_setup,
        ("Error", "lifecycle", "enterInitializationMode", "not allowed after initialization (ignored)"),
        (step, "lifecycle", "doStep", "not allowed after terminate"),
        ("Error", "lifecycle", x.name, "not allowed after terminate (ignored)"),
        ("Error", "lifecycle", "terminate", "not allowed after terminate (ignored)"),
    ]
    # native: every refusal an Error (FMI 3.0: one fewer, the late setupExperiment is no call)
    assert report["statuses"][step] == (2 if step == "Discard" else 8 if fmi3 else 9)


@pytest.mark.parametrize("model", MODELS)
def test_bad_experiment_is_refused(env, model):
    if backend(env) == "native3":  # FMI 3.0: fmi3EnterInitializationMode takes the times and refuses bad ones
        bad = [["setup", NAN, None, None], ["setup", 0.0, -1.0, None], ["setup", 0.0, None, 0.0]]
        ops = [op for setup in bad for op in (setup, ["enter"])] + INIT
        report = play(env, model, ops)
        assert_clean(report)
        assert refusals(report, "enter") == [
            ("Error", "experiment", "enterInitializationMode", "must be finite"),
            ("Error", "experiment", "enterInitializationMode", "must be >= startTime"),
            ("Error", "experiment", "enterInitializationMode", "must be > #"),
        ]
        return
    ops = [["setup", NAN, None, None], ["setup", 0.0, -1.0, None], ["setup", 0.0, None, 0.0], *INIT]
    report = play(env, model, ops)
    assert_clean(report)
    assert refusals(report, "setup") == [
        ("Error", "experiment", "setupExperiment", "must be finite"),
        ("Error", "experiment", "setupExperiment", "must be >= startTime"),
        ("Error", "experiment", "setupExperiment", "must be > #"),
    ]


@pytest.mark.parametrize("model", MODELS)
def test_reset_then_continue(env, model):
    """After fmi2Reset the instance is back at its start values and must be initialised again."""
    _, _, infos = env
    par = next(v for v in infos[model].of("parameter") if v.type == "Real")
    ops = [
        ["set", "Real", par.vr, par.start * 0.5],
        *INIT,
        ["step", None, 0.01],
        ["reset"],  # the worker checks every parameter and input reads its start value again
        ["step", None, 0.01],  # Discard: not initialised
        *INIT,
        ["step", None, 0.01],
    ]
    report = play(env, model, ops)
    assert_clean(report)
    assert [(k, v) for k, _, v, _ in refusals(report, "step")] == [(step_refusal(env), "doStep")]


@pytest.mark.parametrize("model", MODELS)
def test_non_finite_values_never_reach_an_output(env, model):
    """A NaN start value (theta_hat0 of the controller, x0 of the plant) used to read back as a
    NaN output before initialisation; now such a read is an Error and gives 0."""
    _, _, infos = env
    name = "theta_hat0[1]" if model.endswith("Controller") else "x0[1]"
    var = infos[model].var(name)
    report = play(
        env, model, [["set", "Real", var.vr, NAN], ["get", "Real", [v.vr for v in infos[model].of("output")]]]
    )
    assert_clean(report)  # includes: every output read finite after every call
    got = {(rule, v) for _, rule, v, _ in refusals(report)}
    assert ("non-finite output", "theta_hat_1" if model.endswith("Controller") else "x1") in got


@pytest.mark.parametrize("model", MODELS)
def test_corrupt_fmu_states_are_refused(env, model):
    """A serialized state with a value of the wrong type (a number for the controller's mode
    string crashed the process in pythonfmu's getString) is refused and the state kept."""
    ops = [*INIT, ["step", None, 0.01], ["save"]]
    ops += [["corrupt", 0, seed] for seed in range(40)]
    ops += [["garbled", what] for what in ("empty", "text", "list", "nan-x", "truncated")]
    ops += [["step", None, 0.01], ["restore", 0], ["step", None, 0.01]]
    report = play(env, model, ops)
    assert_clean(report)
    # pythonfmu reads any JSON back and refuses at setFMUstate; a native FMU refuses a blob of the
    # wrong size, header or checksum at deSerializeFMUstate already, the rest at setFMUstate
    bad = refusals(report, "setFMUstate") + refusals(report, "deSerialize")
    assert len(bad) >= 5 and all(kind == "Error" and rule == "bad FMU state" for kind, rule, _, _ in bad)


def test_plant_step_work_is_bounded(env):
    """Steps whose work is unbounded are refused (Discard) with the rule, in bounded time:
    a 10 s step of the benchmark plant with its state driven far out (cos(w_cos x1 t) then
    oscillates so fast that DOP853 took minutes), a switching frequency with 3e6 switches in
    a step, and a time at which the switching instants cannot be resolved."""
    _, _, infos = env
    vr = {m: {v.name: v.vr for v in infos[m].variables} for m in ("Benchmark", "WingRock")}
    ops = [
        *INIT,
        ["set", "Real", vr["Benchmark"]["u"], 50.0],  # drives the state far out
        ["step", None, 10.0],
    ]
    report = play(env, "Benchmark", ops)
    assert_clean(report)
    assert report["seconds"] < 30
    steps = refusals(report, "doStep")
    assert steps and all(k == "Discard" for k, *_ in steps), steps
    wing = [["set", "Real", vr["WingRock"]["omega"], 1e6], *INIT, ["step", None, 10.0], ["step", 1e12, 1.0]]
    report = play(env, "WingRock", wing)
    assert_clean(report)
    assert [(k, rule, var) for k, rule, var, _ in refusals(report, "doStep")] == [
        ("Discard", "step domain", "h"),
        ("Discard", "step domain", "t"),
    ]


def test_controller_step_work_is_bounded(env):
    """Found by the C host's fuzzer (``tests/c/ptac_host.c``, seed 0, sequence 2636 of the
    wing-rock pair): outside the prescribed mode the estimators take ceil(h / 1e-3) RK4
    sub-steps over a step, so one step of h = 1e9 was 1e12 sub-steps, a hang, in both back
    ends. As a plant step over its work limit, such a step must end in bounded time: refused
    with the rule (``stepping.MAX_ESTIMATOR_SUBSTEPS``)."""
    info = env[2]["WingRockController"]
    mode = info.var("mode")
    exponential = 1 if backend(env) in ("native", "native3") else "exponential"
    ops = [["set", mode.type, mode.vr, exponential], *INIT, ["set", "Real", info.var("x1").vr, 0.2]]
    ops += [["step", None, 1e9], ["get", "Real", [info.var("u").vr]]]
    with worker(env, timeout=20) as w:
        report = w.run({"id": 0, "model": "WingRockController", "ops": ops})
        w.close()
    assert_clean(report)  # a hang is a crash record
    steps = refusals(report, "doStep")
    if backend(env) == "native3":  # FMI 3.0 with early return: the controller takes only its own step
        assert steps == [] and report["early_returns"] == 1
        return
    assert [k for k, *_ in steps] == ["Discard"], steps


def test_float_overflow_is_a_refused_non_finite_value(env):
    """Found by scripts/fuzz_fmus.py (seed 0, sequence 7013): eps_decay = 1.8e308 makes the
    law's Python-float path raise OverflowError (``lam**j``) where numpy gave inf; the reads
    and the step logged the bare exception. Now an overflow is the non-finite-value rule.
    (The native controller first accepted that step, its estimates turning NaN: found here.)"""
    info = env[2]["BenchmarkController"]
    outputs = [v.vr for v in info.of("output")]
    ops = [["set", "Real", info.var("eps_decay").vr, 1.7976931348623157e308], *INIT]
    ops += [["set", "Real", info.var("x1").vr, 0.2], ["step", None, 0.01], ["get", "Real", outputs]]
    report = play(env, "BenchmarkController", ops)
    assert_clean(report)
    got = {(kind, rule, var) for kind, rule, var, _ in refusals(report)}
    assert {("Error", "non-finite output", "u"), ("Discard", "non-finite result", "step")} <= got, got


def test_large_states_are_controlled_or_refused_by_name(env):
    """Issue 21: large states (10^3 .. 10^160), inputs that jump and long steps: every output reads
    finite after every call, and where the law has no finite control the read of u and the
    doStep name the stage (the 'no finite control' rule), never a NaN."""
    info = env[2]["BenchmarkController"]
    xs = [info.var(f"x{i}").vr for i in (1, 2, 3)]
    outputs = [v.vr for v in info.of("output")]
    ops: list[list] = [*INIT]
    for state, h in (((1e3, -1e3, 1e3), 0.5), ((1e160, 1.0, 1.0), 0.01), ((1e8, 1e8, -1e8), 10.0)):
        ops += [["set", "Real", vr, v] for vr, v in zip(xs, state, strict=True)]
        ops += [["get", "Real", outputs], ["step", None, h]]
    report = play(env, "BenchmarkController", ops)
    assert_clean(report)  # includes: every output read finite after every call
    got = {(kind, rule, var) for kind, rule, var, _ in refusals(report, "doStep")}
    # x1 = 1e160 before T: the elapsed step's estimates, or alpha1, overflow - refused by name
    assert any(kind == "Discard" and rule == "no finite control" for kind, rule, _ in got), got


def test_negative_communication_point(env):
    """Found by scripts/fuzz_fmus.py (seed 1, sequence 804): from t = -1, a step of 1e-12 and
    one landing on T = 0.5; t + h rounds below T while h / (T - t) rounds to 1."""
    ops = [["setup", -1.0, None, None], ["enter"], ["exit"], ["step", None, 1e-12], ["step", None, "land"]]
    report = play(env, "WingRockController", ops)
    assert_clean(report)
    assert [(k, rule, var) for k, rule, var, _ in refusals(report, "doStep")] == [("Discard", "step domain", "t")] * 2


def test_condition_bound_underflow(env):
    """Found by scripts/fuzz_fmus.py (seed 0, sequence 7232: b_lower = 5e-324)."""
    info = env[2]["WingRockController"]
    ops = [
        ["set", "Real", info.var("rho_hat0").vr, 1e-200],
        ["set", "Real", info.var("b_lower").vr, 1e-200],
        *INIT,
        ["step", None, 0.01],
    ]
    report = play(env, "WingRockController", ops)
    assert_clean(report)
    assert [(k, rule, var) for k, rule, var, _ in refusals(report)] == [
        ("Error", "invalid parameter", "k[2]"),
        ("Discard", "invalid parameter", "k[2]"),
    ]


def test_classify_names_variable_and_rule():
    assert classify("doStep refused: invalid parameter: T = 0.0: must be > 0") == (
        "invalid parameter",
        "T",
        "must be > #",
    )
    assert classify("getReal(u): x2 = nan: input must be finite (refused, reads 0)")[:2] == ("non-finite input", "x2")
    assert classify("setReal: valueReference -1: no variable (ignored)")[:2] == ("unknown valueReference", "-1")
    assert classify("doStep refused: something odd") is None
    assert classify(
        "doStep refused: at t = 0.0: stage 2: z2 = nan (the virtual control alpha1 is not finite), ||x|| = inf"
    )[:2] == ("no finite control", "stage 2")
    assert classify("getReal(u): at t = 0.5: the chain prediction gives u = nan (refused, reads 0)")[:2] == (
        "no finite control",
        "the chain prediction",
    )
    assert classify("getReal(u): OverflowError") is None
