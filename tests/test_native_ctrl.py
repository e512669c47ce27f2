"""The native controller (ptac_cosim/fmus/native/c/ptac_ctrl.c) against the Python core, through ctypes.

For each law the test compiles one shared library from ``ptac_ctrl.c``, ``ptac_util.c``, the
shim ``tests/c/ctrl_shim.c`` (flat entry points: ctypes never sees ``struct PtacCtrl``) and the
law unit the synthesis prints for the spec (:func:`ptac_cosim.synthesis.law_c_sources`), with
``cc -std=c99 -O2 -fPIC -shared -Wall -Wextra -pedantic -Werror``.

Parity runs drive a Python :class:`~ptac_cosim.core.sampled.SampledController` (built from the
FMU's parameters exactly as ``fmu_src/ptac_controller.py`` builds it) and a C controller with
one and the same sequence of calls: the inputs x of a closed loop of the Python controller and
the plant (:func:`~ptac_cosim.core.stepping.plant_step`), outputs (every third one the oracle
output with the coming step), estimates, doStep, the queued warnings, on a tau grid (through T
into the non-stop phase), a fixed-step grid (the guard trips) and, for the infinite-horizon
modes, the controller's own h_next. Every u, mu, gain, diagnostic, h_next and estimate must
agree to ``RTOL`` = 1e-9 relative, with an absolute floor of ``FLOOR`` = 1e-3 of the largest
magnitude the signal takes in the run (so a value near a zero crossing is held to 1e-12 of the
signal's scale, and an exact 0 to the same); non-finite values must match exactly. The
normal-form (Theorem 2) runs must be bit for bit: that law is ptac_ctrl.c's own arithmetic,
term for term in the Python order (the generated strict-feedback unit differs by an ulp where
GCC folds pow(v, 2.0) into v*v, see tests/test_cprinter.py). Refusal messages, warnings,
exception texts and ParameterError texts must be identical strings.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import hashlib
import math
import shutil
import subprocess
import warnings
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import pytest
from draws import DTAU_05_DRAW
from scipy.integrate import solve_ivp

from ptac_cosim.compare.run import controller_variant
from ptac_cosim.config.experiment import experiment
from ptac_cosim.config.scenario import Scenario, load_scenario
from ptac_cosim.core.errors import ConditionWarning, ParameterError
from ptac_cosim.core.laws import law_from_module
from ptac_cosim.core.params import ControllerParams
from ptac_cosim.core.plants import PlantModel
from ptac_cosim.core.sampled import DEFAULT_H_MAX, SampledController, SampleOutput, SamplingParams
from ptac_cosim.core.stepping import plant_step
from ptac_cosim.cosim.schedules import make_schedule
from ptac_cosim.fmus.parameters import controller_defaults
from ptac_cosim.synthesis import ControllerSpec, law_c_sources, load_law_module

ROOT = Path(__file__).resolve().parents[1]
C_DIR = ROOT / "ptac_cosim" / "fmus" / "native" / "c"
SHIM = ROOT / "tests" / "c" / "ctrl_shim.c"
CFLAGS = ["-std=c99", "-O2", "-fPIC", "-shared", "-Wall", "-Wextra", "-pedantic", "-Werror"]
CC = shutil.which("cc")
RTOL = 1e-9
FLOOR = 1e-3
MSG_LEN = 1024
MODES = ("prescribed", "exponential", "super-exponential", "asymptotic")
DISCRETISATIONS = ("implicit", "emulation")
pytestmark = pytest.mark.skipif(CC is None, reason="needs a C compiler (cc)")


# ---------------------------------------------------------------------------------------------- the library
class NativeRaised(ArithmeticError):
    """The C controller reports the ArithmeticError the Python core raises at this call."""


def describe(exc: BaseException) -> str:
    """The exception as the pythonfmu base (fmu_src/ptac_fmu_base._describe) words it."""
    return f"{type(exc).__name__}: {exc}"


def py_step(py: SampledController, t: float, h: float) -> str:
    """SampledController.step with an ArithmeticError refused as the pythonfmu FMU refuses it."""
    try:
        return py.step(t, h)
    except ArithmeticError as exc:
        return f"the step became non-finite over [{t!r}, +{h!r}] ({describe(exc)})"


def outcome(fn: Callable[[], Any]) -> Any:
    """fn()'s value, or the text of the ArithmeticError it raises (Python's or the C's report)."""
    try:
        return fn()
    except NativeRaised as exc:
        return str(exc)
    except ArithmeticError as exc:
        return describe(exc)


class Native:
    """One C controller in a ctypes buffer of ``shim_size()`` bytes."""

    def __init__(self, lib: ctypes.CDLL, fp: dict[str, Any], t0: float = 0.0) -> None:
        self.lib = lib
        dims = (ctypes.c_int * 5)()
        lib.shim_dims(dims)
        self.n, self.q, self.ndiag, self.form, self.nout = list(dims)
        self.mem = ctypes.create_string_buffer(lib.shim_size())
        reals = [fp["T"], *fp["k"], *fp["Gamma"], *fp["theta_hat0"]]
        reals += [fp[name] for name in REAL_NAMES]
        ints = [MODES.index(fp["mode"]) if fp["mode"] in MODES else 99, fp["b_sign"], int(fp["check_conditions"])]
        disc = DISCRETISATIONS.index(fp["discretisation"]) if fp["discretisation"] in DISCRETISATIONS else 99
        ints += [disc, fp["substeps"], int(fp["fixed_step_guard"]), fp["chain_substeps"], fp["hint_levels"]]
        msg = ctypes.create_string_buffer(MSG_LEN)
        rc = lib.shim_init(
            self.mem, (ctypes.c_double * len(reals))(*reals), (ctypes.c_int * len(ints))(*ints), t0, msg, MSG_LEN
        )
        self.error = msg.value.decode() if rc else ""

    def _out(self, fn: Callable[..., int], *args: Any) -> list[float]:
        buf = (ctypes.c_double * self.nout)()
        msg = ctypes.create_string_buffer(MSG_LEN)
        rc = fn(self.mem, *args, buf, msg, MSG_LEN)
        assert (rc != 0) == bool(msg.value)
        if rc:
            raise NativeRaised(msg.value.decode())
        return list(buf)

    def output(self) -> list[float]:
        return self._out(self.lib.shim_output)

    def oracle_output(self, h: float) -> list[float]:
        return self._out(self.lib.shim_oracle_output, ctypes.c_double(h))

    def estimates(self) -> list[float]:
        return self._out(self.lib.shim_estimates)[: self.q + 2]

    def refusal(self) -> str:
        """The current output's refusal ('' if none; SampleOutput.refusal)."""
        msg = ctypes.create_string_buffer(MSG_LEN)
        if self.lib.shim_refusal(self.mem, msg, MSG_LEN):
            raise NativeRaised(msg.value.decode())
        return msg.value.decode()

    def output_plain(self) -> list[float]:
        """ptac_ctrl_output (no exception report)."""
        buf = (ctypes.c_double * self.nout)()
        self.lib.shim_output_plain(self.mem, buf)
        return list(buf)

    def estimates_plain(self) -> list[float]:
        """ptac_ctrl_estimates (no exception report)."""
        buf = (ctypes.c_double * (self.q + 2))()
        self.lib.shim_estimates_plain(self.mem, buf)
        return list(buf)

    def set_input(self, i: int, v: float) -> None:
        self.lib.shim_set_input(self.mem, i, ctypes.c_double(v))

    def inputs(self) -> list[float]:
        return [self.lib.shim_get_input(self.mem, i) for i in range(self.n)]

    def time(self) -> float:
        return self.lib.shim_time(self.mem)

    def step(self, t: float, h: float) -> str:
        msg = ctypes.create_string_buffer(MSG_LEN)
        rc = self.lib.shim_step(self.mem, ctypes.c_double(t), ctypes.c_double(h), msg, MSG_LEN)
        assert (rc != 0) == bool(msg.value)
        return msg.value.decode()

    def x_error(self) -> str:
        msg = ctypes.create_string_buffer(MSG_LEN)
        rc = self.lib.shim_x_error(self.mem, msg, MSG_LEN)
        assert (rc != 0) == bool(msg.value)
        return msg.value.decode()

    def warnings(self) -> list[str]:
        out = []
        msg = ctypes.create_string_buffer(MSG_LEN)
        while self.lib.shim_pop_warning(self.mem, msg, MSG_LEN) == 0:
            out.append(msg.value.decode())
        return out

    def check_state(self) -> str:
        msg = ctypes.create_string_buffer(MSG_LEN)
        rc = self.lib.shim_check_state(self.mem, msg, MSG_LEN)
        assert (rc != 0) == bool(msg.value)
        return msg.value.decode()

    def get_state(self) -> bytes:
        return self.mem.raw

    def set_state(self, state: bytes) -> None:
        ctypes.memmove(self.mem, state, len(state))

    def corrupt(self, which: int, value: float) -> None:
        self.lib.shim_corrupt(self.mem, which, ctypes.c_double(value))

    def gain(self) -> tuple[float | None, list[float] | None]:
        """(gain_meas, gain_pred) as SampledController holds them (None: absent)."""
        buf = (ctypes.c_double * 6)()
        self.lib.shim_gain(self.mem, buf)
        return (buf[1] if buf[0] else None), (list(buf[3:6]) if buf[2] else None)


REAL_NAMES = (
    "gamma_delta", "gamma_rho", "eps0", "eps_decay", "rate_exponential", "rate_super_exponential",
    "delta_hat0", "rho_hat0", "b_lower", "b_upper", "dtau", "h_max", "gain_factor", "guard_dtau", "rho_max",
    "stage_dtau", "adapt_norm",
)  # fmt: skip


def _signatures(lib: ctypes.CDLL) -> ctypes.CDLL:
    c_p, c_d, c_i, c_s = ctypes.c_void_p, ctypes.c_double, ctypes.c_int, ctypes.c_size_t
    dp, ip, cp = ctypes.POINTER(c_d), ctypes.POINTER(c_i), ctypes.c_char_p
    lib.shim_size.restype = c_s
    lib.shim_dims.argtypes = [ip]
    lib.shim_init.argtypes = [c_p, dp, ip, c_d, cp, c_s]
    lib.shim_output.argtypes = [c_p, dp, cp, c_s]
    lib.shim_oracle_output.argtypes = [c_p, c_d, dp, cp, c_s]
    lib.shim_estimates.argtypes = [c_p, dp, cp, c_s]
    lib.shim_output_plain.argtypes = [c_p, dp]
    lib.shim_estimates_plain.argtypes = [c_p, dp]
    lib.shim_set_input.argtypes = [c_p, c_i, c_d]
    lib.shim_get_input.argtypes = [c_p, c_i]
    lib.shim_get_input.restype = c_d
    lib.shim_time.argtypes = [c_p]
    lib.shim_time.restype = c_d
    lib.shim_step.argtypes = [c_p, c_d, c_d, cp, c_s]
    lib.shim_x_error.argtypes = [c_p, cp, c_s]
    lib.shim_pop_warning.argtypes = [c_p, cp, c_s]
    lib.shim_check_state.argtypes = [c_p, cp, c_s]
    lib.shim_corrupt.argtypes = [c_p, c_i, c_d]
    lib.shim_gain.argtypes = [c_p, dp]
    lib.shim_refusal.argtypes = [c_p, cp, c_s]
    for name in (
        "shim_init", "shim_step", "shim_x_error", "shim_pop_warning", "shim_check_state", "shim_output",
        "shim_oracle_output", "shim_estimates", "shim_refusal",
    ):  # fmt: skip
        getattr(lib, name).restype = c_i
    return lib


@pytest.fixture(scope="session")
def build(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Callable[[ControllerSpec], ctypes.CDLL]]:
    """Compile (once per spec) and load the C controller of a spec."""
    out_dir = tmp_path_factory.mktemp("native_ctrl")
    libs: dict[str, ctypes.CDLL] = {}

    def get(spec: ControllerSpec) -> ctypes.CDLL:
        key = spec.spec_hash()
        if key not in libs:
            header, source = law_c_sources(spec)
            name = hashlib.sha256(key.encode()).hexdigest()[:16]
            target = out_dir / f"ctrl_{name}.so"
            sources = [C_DIR / "ptac_ctrl.c", C_DIR / "ptac_util.c", SHIM, source]
            cmd = [CC, *CFLAGS, f"-I{C_DIR}", f"-I{header.parent}", *map(str, sources), "-lm", "-o", str(target)]
            res = subprocess.run(["nice", "-n", "10", *cmd], capture_output=True, text=True)
            assert res.returncode == 0 and not res.stderr, res.stderr
            libs[key] = _signatures(ctypes.CDLL(str(target)))
        return libs[key]

    yield get


# ---------------------------------------------------------------------------------------------- parameters
def fmu_params(params: ControllerParams, **changes: Any) -> dict[str, Any]:
    """The controller FMU's parameter values for ``params`` (as fmus.parameters gives them, k/Gamma/theta_hat0
    as lists) and the sampling defaults."""
    fp: dict[str, Any] = {
        **controller_defaults(params),
        **{name: getattr(SamplingParams(), name) for name in SamplingParams.names()},
    }
    fp.update(changes)
    return fp


def python_controller(module: ModuleType, fp: dict[str, Any], t0: float = 0.0) -> SampledController:
    """The Python controller as fmu_src/ptac_controller.py builds it from its parameters."""
    sampling = SamplingParams.from_fmu_values(fp)
    params = ControllerParams.from_fmu_values(fp)
    return SampledController(law_from_module(module, params), sampling, t0=t0)


def python_init(module: ModuleType, fp: dict[str, Any]) -> tuple[str, list[str]]:
    """(str of the error, '' if none; the ConditionWarnings as the FMU logs them)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ConditionWarning)
        try:
            python_controller(module, fp)
        except (ParameterError, ValueError, TypeError) as exc:
            return str(exc), []
    return "", [f"{w.category.__name__}: {w.message}" for w in caught if issubclass(w.category, ConditionWarning)]


# ---------------------------------------------------------------------------------------------- the cases
@dataclass
class Case:
    """A controller (scenario variant or user spec) and the plant its loop runs on."""

    name: str
    spec: ControllerSpec
    params: ControllerParams
    x0: tuple[float, ...]
    step_plant: Callable[[float, float, np.ndarray, float], np.ndarray]
    h_max: float = DEFAULT_H_MAX
    dtau: float = 0.2
    extra: dict[str, Any] = field(default_factory=dict)


def _plant_stepper(plant: PlantModel) -> Callable[[float, float, np.ndarray, float], np.ndarray]:
    return lambda t, h, x, u: plant_step(plant, t, h, x, u)


def scenario_case(scenario: str, controller: str = "ptac", mode: str | None = None) -> Case:
    if controller == "ptac":
        scn: Scenario = load_scenario(scenario, mode=mode)
    else:
        scn = controller_variant(experiment(scenario), controller).scenario
    assert scn.plant is not None
    cosim = scn.data.get("cosim", {})
    name = f"{scenario}-{controller}" + (f"-{mode}" if mode else "")
    return Case(
        name,
        scn.controller_spec(),
        scn.params,
        scn.x0,
        _plant_stepper(scn.plant),
        h_max=float(cosim.get("h_max", DEFAULT_H_MAX)),
        dtau=float(cosim.get("dtau", 0.2)),
    )


#: A user's strict-feedback spec with q = 2, and a normal-form one of order 4 (its filter
#: polynomials merge terms, mu up to its third derivative enters); their plants are the
#: design models with theta and b fixed.
USER_SPECS = {
    "user-q2": ControllerSpec("strict-feedback", 2, (("x1", "sin(x1)"), ("x1*x2", "0")), name="user-q2"),
    "user-normal-n4": ControllerSpec(
        "normal", 4, (("0", "0"), ("0", "0"), ("0", "0"), ("x1*x2", "sin(x3)")), name="user-normal-n4"
    ),
}
USER_THETA = (0.5, -0.3)
USER_B = 1.5


def _design_model_stepper(spec: ControllerSpec) -> Callable[[float, float, np.ndarray, float], np.ndarray]:
    """x over [t, t + h] with u held on xdot_i = phi_i' theta + x_{i+1}, xdot_n = phi_n' theta + b u."""
    module = load_law_module(spec)
    n = spec.n

    def step(t: float, h: float, x: np.ndarray, u: float) -> np.ndarray:
        def f(_s: float, y: np.ndarray) -> list[float]:
            phi = module.regressors_point(list(y))
            d = [sum(p * th for p, th in zip(row, USER_THETA, strict=True)) for row in phi]
            return [d[i] + (y[i + 1] if i < n - 1 else USER_B * u) for i in range(n)]

        sol = solve_ivp(f, (t, t + h), x, method="DOP853", rtol=1e-11, atol=1e-13)
        return np.array(sol.y[:, -1])

    return step


def user_case(name: str = "user-q2", mode: str | None = None) -> Case:
    spec = USER_SPECS[name]
    if spec.form == "normal":
        k, x0 = (5.0, 4.0, 3.0, 2.0), (0.3, -0.2, 0.1, 0.0)
    else:
        k, x0 = (3.0, 2.0), (0.4, -0.2)
    params = ControllerParams(
        k=k, theta_hat0=(0.0, 0.0), Gamma=[0.5, 0.2], gamma_delta=0.01, gamma_rho=0.01, rho_hat0=1.0, b_lower=1.0,
        T=1.0, eps0=0.1,
    )  # fmt: skip
    if mode is not None:
        params = params.replace(mode=mode, rate=0.1 if mode == "super-exponential" else 1.0, eps0=1.0, eps_decay=0.1)
    label = name + (f"-{mode}" if mode else "")
    return Case(label, spec, params, x0, _design_model_stepper(spec), h_max=0.01, dtau=0.1)


# ---------------------------------------------------------------------------------------------- parity
@dataclass
class Parity:
    """Values of both controllers per signal, compared at the end with a per-signal floor."""

    py: dict[str, list[float]] = field(default_factory=dict)
    c: dict[str, list[float]] = field(default_factory=dict)
    r_lo: list[float] = field(default_factory=list)  # Python's gain interval r_lo where a step measured r

    def add(self, name: str, py: float, c: float) -> None:
        self.py.setdefault(name, []).append(float(py))
        self.c.setdefault(name, []).append(float(c))

    def add_output(self, tag: str, py: SampleOutput, c: list[float], nd: int, ne: int) -> None:
        for i, key in enumerate(("u", "mu", "gain", "h_next")):
            self.add(key, getattr(py, key), c[i])
        for j in range(nd):
            self.add(f"diag{j}", py.diag[j], c[4 + j])
        for j in range(ne):
            self.add(f"est{j}", py.est[j], c[4 + nd + j])

    def check(self, label: str) -> float:
        worst = 0.0
        for name, pv in self.py.items():
            p, c = np.array(pv), np.array(self.c[name])
            finite = np.isfinite(p)
            assert np.array_equal(np.isfinite(c), finite), f"{label}: {name}: non-finite values differ"
            assert np.array_equal(p[~finite], c[~finite], equal_nan=True), f"{label}: {name}"
            if not finite.any():
                continue
            p, c = p[finite], c[finite]
            scale = max(np.max(np.abs(p)), 1e-300) * FLOOR
            rel = np.abs(c - p) / np.maximum(np.abs(p), scale)
            k = int(np.argmax(rel))
            assert rel[k] <= RTOL, f"{label}: {name}[{k}]: C {c[k]!r} vs Python {p[k]!r} (rel {rel[k]:.3g})"
            worst = max(worst, float(rel[k]))
        return worst


def run_parity(
    build: Callable[[ControllerSpec], ctypes.CDLL],
    case: Case,
    grid: str,
    discretisation: str,
    *,
    stop: float,
    max_steps: int = 1500,
) -> tuple[float, Parity, list[str], int]:
    """Drive both controllers over one loop; returns (worst rel. difference, values, warnings, steps)."""
    module = load_law_module(case.spec)
    fp = fmu_params(case.params, discretisation=discretisation, dtau=case.dtau, h_max=case.h_max, **case.extra)
    fp["fixed_step_guard"] = grid != "fixed-noguard"
    py = python_controller(module, fp)
    nat = Native(build(case.spec), fp)
    assert nat.error == ""
    nd, ne = nat.ndiag, nat.q + 2
    T = case.params.T
    par = Parity()
    logged: list[str] = []
    x = np.array(case.x0, dtype=float)
    sched = make_schedule(
        grid.split("-")[0], T=T, delta=1e-9, dtau=case.dtau, h_max=case.h_max,
        h=T / 100 if grid.startswith("fixed") else None, prescribed=case.params.mode == "prescribed",
    )  # fmt: skip
    sched.start(0.0, stop)
    t, k = 0.0, 0
    while t < stop and k < max_steps:
        for i, v in enumerate(x):
            py.set_input(i, float(v))
            nat.set_input(i, float(v))
        # the next communication point, as the master takes it (the schedules step from counters)
        t_next = min(sched.next_time(k, t, {"h_next": py.output().h_next}), stop)
        h = t_next - t
        if k % 3 == 2:
            out_py, out_c = py.oracle_output(h), nat.oracle_output(h)
        else:
            out_py, out_c = py.output(), nat.output()
        par.add_output("out", out_py, out_c, nd, ne)
        assert nat.refusal() == out_py.refusal, f"{case.name} {grid}: output refusal at t = {t!r}"
        par.add("time", t, t)
        for j, (a, b) in enumerate(zip(py.estimates(), nat.estimates(), strict=True)):
            par.add(f"estimates{j}", a, b)
        w_py, w_c = list(py.warnings), nat.warnings()
        py.warnings.clear()
        assert w_c == w_py, f"{case.name} {grid}: warnings at t = {t!r}"
        logged += w_py
        model = py._step_model  # the output's (r measured now, h, w, g u): the interval its u was chosen for
        if model is not None and model[0] is not None:
            par.r_lo.append(py.gain_interval(model[0])[0])
        why_py, why_c = py_step(py, t, h), nat.step(t, h)
        assert why_c == why_py, f"{case.name} {grid}: step refusal at t = {t!r}"
        w_py, w_c = list(py.warnings), nat.warnings()
        py.warnings.clear()
        assert w_c == w_py
        logged += w_py
        assert nat.time() == py.time and nat.inputs() == py.x
        # the measured lower bound of the input gain: present at the same steps, the same values
        meas_c, pred_c = nat.gain()
        assert (meas_c is None, pred_c is None) == (py.gain_meas is None, py.gain_pred is None), t
        if meas_c is not None:
            par.add("gain_meas", py.gain_meas, meas_c)
        if pred_c is not None:
            assert pred_c[0] == py.gain_pred[0]  # t + h: its end, compared exactly at the next sample
            for j in (1, 2):
                par.add(f"gain_pred{j}", py.gain_pred[j], pred_c[j])
        if why_py:
            break
        try:
            x = case.step_plant(t, h, x, out_py.u)
        except (RuntimeError, ArithmeticError, ValueError):
            break
        t, k = t_next, k + 1
        if not np.all(np.isfinite(x)) or np.max(np.abs(x)) > 1e8:
            break
    out_py, out_c = py.output(), nat.output()
    par.add_output("out", out_py, out_c, nd, ne)
    return par.check(case.name), par, logged, k


PARITY_CASES = [
    # (case, grid, discretisations, stop)
    (("wing-rock", "ptac", None), "tau", DISCRETISATIONS, 0.7),
    (("wing-rock", "ptac", None), "fixed", DISCRETISATIONS, 0.7),
    (("wing-rock", "ptac", None), "fixed-noguard", ("implicit",), 0.7),  # a step ends on T: TAU_CAP
    (("wing-rock", "ptac", "exponential"), "hinted", DISCRETISATIONS, 2.0),
    (("wing-rock", "ptac", "super-exponential"), "hinted", ("implicit",), 2.0),
    (("wing-rock", "ptac", "asymptotic"), "hinted", ("implicit",), 2.0),
    (("benchmark", "ptac", None), "tau", DISCRETISATIONS, 2.3),
    (("benchmark", "ptac", None), "fixed", DISCRETISATIONS, 2.3),
    (("benchmark", "ptac", None), "fixed-noguard", ("implicit",), 2.3),
    (("benchmark", "ptac", "exponential"), "hinted", ("implicit",), 1.5),
    (("benchmark", "ptac", "super-exponential"), "hinted", DISCRETISATIONS, 1.5),
    (("benchmark", "hua", None), "tau", ("emulation",), 2.3),
    (("benchmark", "hua", None), "fixed", ("emulation",), 2.3),
    (("wing-rock", "hua", None), "tau", ("emulation",), 0.7),
    (("wing-rock", "lqr", None), "hinted", ("emulation",), 2.0),
    (("benchmark", "lqr", None), "hinted", ("emulation",), 2.0),
    (("user", "", None), "tau", DISCRETISATIONS, 1.2),
    (("user", "", None), "fixed", DISCRETISATIONS, 1.2),
    (("user-normal-n4", "", None), "tau", ("implicit",), 1.2),  # (the emulated loop diverges at dtau 0.1)
    (("user-normal-n4", "", None), "fixed", ("implicit",), 1.2),
    (("user-normal-n4", "", "super-exponential"), "hinted", ("implicit",), 1.5),
]


#: Modes the benchmark scenario has no table for (its law needs mu up to mu''): Table 2's settings.
BENCHMARK_MODES = {
    "exponential": {"mode": "exponential", "rate_exponential": 1.0, "eps0": 1.0, "eps_decay": 0.1},
    "super-exponential": {"mode": "super-exponential", "rate_super_exponential": 0.1, "eps0": 1.0, "eps_decay": 0.1},
}


def _case(key: tuple[str, str, str | None]) -> Case:
    if key[0].startswith("user"):
        return user_case(key[0] if key[0] in USER_SPECS else "user-q2", key[2])
    if key[0] == "benchmark" and key[2] in BENCHMARK_MODES:
        case = scenario_case("benchmark", key[1])
        case.name += f"-{key[2]}"
        fp = BENCHMARK_MODES[key[2]]
        rate = fp.get("rate_exponential", fp.get("rate_super_exponential"))
        case.params = case.params.replace(mode=key[2], rate=rate, eps0=fp["eps0"], eps_decay=fp["eps_decay"])
        return case
    return scenario_case(*key)


@pytest.mark.parametrize(
    "key, grid, disc, stop",
    [(key, grid, d, stop) for key, grid, discs, stop in PARITY_CASES for d in discs],
    ids=lambda v: v if isinstance(v, str) else ("-".join(x for x in v if x) if isinstance(v, tuple) else None),
)
def test_parity(build: Callable[[ControllerSpec], ctypes.CDLL], key: tuple, grid: str, disc: str, stop: float) -> None:
    case = _case(key)
    worst, par, logged, steps = run_parity(build, case, grid, disc, stop=stop)
    label = f"{case.name} {grid} {disc}"
    meas = len(par.py.get("gain_meas", []))
    raised = sum(r > 1.0 for r in par.r_lo)
    print(
        f"\n{label}: {steps} steps, largest relative difference {worst:.3g}; "
        f"{meas} gain measurements, {raised} raised r_lo"
    )
    assert steps > 20
    if case.spec.form == "normal":  # the Theorem 2 arithmetic is all ptac_ctrl.c's, term for term: bit for bit
        assert worst == 0.0
    assert any(v != 0.0 for v in par.py["mu"])  # the law acted
    if grid == "fixed-noguard":
        assert logged == [] and any(t == case.params.T for t in par.py["time"])  # a step ended on T
    if grid == "fixed" and case.params.mode == "prescribed":
        assert any(w.startswith("fixed-step guard: at t = ") for w in logged), "the guard must trip"
    if grid == "tau":
        assert par.py["mu"][-1] == 0.0 and par.py["u"][-1] == 0.0  # the non-stop phase was reached


# ---------------------------------------------------------------------------------------------- messages
def _errors(build: Callable[[ControllerSpec], ctypes.CDLL], case: Case, changes: dict[str, Any]) -> tuple[str, str]:
    module = load_law_module(case.spec)
    fp = fmu_params(case.params, **changes)
    py_msg, _ = python_init(module, fp)
    return py_msg, Native(build(case.spec), fp).error


WING_ROCK_BAD = [
    {"T": -1.0},
    {"T": 0.0},
    {"T": math.nan},
    {"eps0": 0.0},
    {"eps_decay": -0.5},
    {"Gamma": [1.0, 0.0]},
    {"Gamma": [1.0, -2.5]},
    {"Gamma": [math.inf, 1.0]},
    {"k": [1.5, 3.0]},  # k_1 > 2
    {"k": [3.0, 0.5]},  # k_n > 1/(b_lower |rho_hat0|) = 0.555556
    {"k": [3.0, -1.0]},  # hard rule k_i > 0
    {"k": [math.nan, 3.0]},
    {"theta_hat0": [0.0, math.inf]},
    {"rho_hat0": -1.0},
    {"rho_hat0": 0.0},
    {"b_upper": 1.0},  # < b_lower = 1.8
    {"b_lower": 0.0},
    {"b_sign": 0},
    {"gamma_rho": 0.0},
    {"gamma_rho": -1.0},
    {"gamma_delta": -0.5},
    {"delta_hat0": -1.0},
    {"rho_max": 1.0},  # <= |rho_hat0|
    {"rho_max": math.inf},
    {"substeps": 0},
    {"substeps": 10001},
    {"chain_substeps": 1001},
    {"dtau": 0.0},
    {"h_max": -1.0},
    {"gain_factor": math.nan},
    {"guard_dtau": 0.0},
    {"mode": "exponential", "rate_exponential": 0.0},
    {"mode": "super-exponential", "rate_super_exponential": math.nan},
    {"mode": "super-exponential", "rate_super_exponential": -1.0},
]


@pytest.mark.parametrize("changes", WING_ROCK_BAD, ids=repr)
def test_parameter_errors_wing_rock(build: Callable[[ControllerSpec], ctypes.CDLL], changes: dict[str, Any]) -> None:
    py_msg, c_msg = _errors(build, scenario_case("wing-rock"), changes)
    assert py_msg
    assert c_msg == py_msg


@pytest.mark.parametrize(
    "case_key, changes",
    [
        (("benchmark", "ptac", None), {"k": [6.0, 1.5, 6.0]}),  # k_2 > 2
        (("benchmark", "ptac", None), {"k": [6.0, 6.0, 0.9]}),  # k_3 > 1 (strict feedback: every i)
        (("benchmark", "ptac", None), {"rho_hat0": 1e-200, "b_lower": 1e-200}),  # the bound underflows: inf
        (("benchmark", "ptac", None), {"b_sign": -1}),
        (("benchmark", "hua", None), {"discretisation": "implicit"}),
        (("benchmark", "hua", None), {"discretisation": "emulation", "gamma_rho": 0.01}),
        (("benchmark", "hua", None), {"discretisation": "emulation", "k": [6.0, 6.0, 2.0]}),  # k_n > n = 3
        (("wing-rock", "lqr", None), {"discretisation": "implicit"}),
        (("wing-rock", "lqr", None), {"discretisation": "emulation", "gamma_rho": 1.0}),
        (("user", "", None), {"Gamma": [0.5, 0.0]}),
        (("user", "", None), {"theta_hat0": [0.0, math.nan]}),
    ],
    ids=repr,
)
def test_parameter_errors_other_laws(
    build: Callable[[ControllerSpec], ctypes.CDLL], case_key: tuple, changes: dict[str, Any]
) -> None:
    py_msg, c_msg = _errors(build, _case(case_key), changes)
    assert py_msg
    assert c_msg == py_msg


def test_linear_law_takes_any_gains(build: Callable[[ControllerSpec], ctypes.CDLL]) -> None:
    py_msg, c_msg = _errors(build, _case(("wing-rock", "lqr", None)), {"discretisation": "emulation", "k": [-1.0, 0.0]})
    assert py_msg == c_msg == ""


@pytest.mark.parametrize(
    "case_key, changes",
    [
        (("wing-rock", "ptac", None), {"k": [1.0, 0.5], "gamma_rho": 0.0, "rho_hat0": -1.0}),
        (("benchmark", "ptac", None), {"k": [1.0, 2.0, 0.5], "b_sign": -1}),
        (("benchmark", "hua", None), {"discretisation": "emulation", "k": [2.0, 1.0, 3.0], "rho_hat0": -0.5}),
    ],
    ids=repr,
)
def test_condition_warnings(build: Callable[[ControllerSpec], ctypes.CDLL], case_key: tuple, changes: dict) -> None:
    case = _case(case_key)
    module = load_law_module(case.spec)
    fp = fmu_params(case.params, check_conditions=False, **changes)
    py_msg, py_warnings = python_init(module, fp)
    nat = Native(build(case.spec), fp)
    assert py_msg == nat.error == ""
    assert len(py_warnings) >= 3
    # each violated condition once, in Python's order (the Python controller of the implicit
    # strict-feedback law checks the conditions twice, for the law and again for its staged
    # variant, AdaptiveLaw.__init__, and so warns twice: reported, not the C's to copy)
    assert nat.warnings() == list(dict.fromkeys(py_warnings))
    assert nat.warnings() == []  # popped


def test_step_refusals(build: Callable[[ControllerSpec], ctypes.CDLL]) -> None:
    case = scenario_case("wing-rock")
    module = load_law_module(case.spec)
    fp = fmu_params(case.params)
    py, nat = python_controller(module, fp), Native(build(case.spec), fp)
    for t, h in ((-1.0, 0.01), (-5e-324, 0.0), (1e308, 1e308), (0.0, math.inf), (math.nan, 0.01), (0.0, math.nan)):
        assert nat.step(t, h) == py_step(py, t, h) != ""
    for value in (math.nan, math.inf, -math.inf):
        py.set_input(1, value)
        nat.set_input(1, value)
        assert nat.x_error() == py.x_error() != ""
        assert nat.step(0.0, 0.01) == py_step(py, 0.0, 0.01) == py.x_error()
        est_py, est_c = py.estimates(), nat.estimates()
        assert est_c == est_py
    py.set_input(1, 0.0)
    nat.set_input(1, 0.0)
    assert nat.x_error() == py.x_error() == ""
    assert nat.step(0.0, 0.01) == py_step(py, 0.0, 0.01) == ""


def test_nonfinite_estimates_are_refused(build: Callable[[ControllerSpec], ctypes.CDLL]) -> None:
    """A state so large that the estimates overflow: the refusal names the interval (emulation) or the
    estimates and the time (implicit: the output is refused where the elapsed step made them
    non-finite, SampleOutput.refusal), as Python does."""
    for disc in DISCRETISATIONS:
        case = scenario_case("wing-rock")
        module = load_law_module(case.spec)
        fp = fmu_params(case.params, discretisation=disc)
        py, nat = python_controller(module, fp), Native(build(case.spec), fp)
        whys = []
        for k, x1 in enumerate((1e150, 1e300, 1e300)):
            for ctrl in (py, nat):
                ctrl.set_input(0, x1)
                ctrl.set_input(1, -x1)
            assert _close(nat.estimates(), py.estimates())
            assert _close(nat.output(), _flat(py.output()))
            assert nat.refusal() == py.output().refusal
            why_py, why_c = py_step(py, 0.01 * k, 0.01), nat.step(0.01 * k, 0.01)
            assert why_c == why_py
            whys.append(why_py)
        if disc == "emulation":
            assert any(w.startswith("the estimates became non-finite over [") for w in whys), whys
        else:
            assert any(w.startswith("at t = 0.01: the estimators: theta_hat_1 = inf") for w in whys), whys


def _flat(out: SampleOutput) -> list[float]:
    return [out.u, out.mu, out.gain, out.h_next, *out.diag, *out.est]


def _close(c: list[float], py: list[float]) -> bool:
    """The same non-finite values, the finite ones to RTOL."""
    a, b = np.array(c, dtype=float), np.array(py, dtype=float)
    fin = np.isfinite(b)
    if not np.array_equal(np.isfinite(a), fin) or not np.array_equal(a[~fin], b[~fin], equal_nan=True):
        return False
    return bool(np.all(np.abs(a[fin] - b[fin]) <= RTOL * np.abs(b[fin])))


EXTREME = [  # (case, FMU parameter changes, t0, x): where Python's float path raises and falls back
    (("wing-rock", "ptac", None), {}, 0.0, [1e60, -1e60]),  # the implicit law's na**3 overflows
    (("wing-rock", "ptac", None), {}, 0.0, [1e160, 1e160]),  # s*s*ff overflows
    (("wing-rock", "ptac", None), {"eps0": 1e-200}, 0.0, [0.0, 0.0]),  # eps**2 = 0: 0/0 in the gain
    (("wing-rock", "ptac", None), {}, 0.5 * (1 - 1e-16), [1e-3, 1e-3]),  # mu = 1/(T - t) at the last double
    (("wing-rock", "ptac", "exponential"), {}, 710.0, [0.1, 0.1]),  # math.exp overflows
    (("wing-rock", "ptac", "exponential"), {"rate_exponential": 1e200}, 0.0, [0.1, 0.1]),  # rate**1 fine, mu inf
    (("wing-rock", "ptac", "super-exponential"), {}, 70.0, [0.1, 0.1]),  # exp(exp(c t)) overflows
    (("benchmark", "ptac", None), {}, 0.0, [1e160, 1.0, 1.0]),  # x1**2 overflows in the generated law
    (("benchmark", "ptac", None), {}, 0.0, [1e60, 1e60, -1e60]),
    (("benchmark", "ptac", None), {}, 2.0 * (1 - 1e-15), [1e-3, 0.0, 0.0]),
    (("benchmark", "ptac", None), {"eps0": 1e-200}, 0.0, [0.0, 0.0, 0.0]),
    (("benchmark", "hua", None), {"discretisation": "emulation"}, 0.0, [1e160, 1.0, 1.0]),
    (("user", "", None), {}, 0.0, [1e100, -1e100]),
    # where the numpy fallback raises as well: the OverflowError leaves output() and step()
    (("benchmark", "ptac", None), {"eps_decay": 1.7976931348623157e308}, 0.0, [0.2, 0.0, 0.0]),  # (-lam)**2
    (("benchmark", "ptac", None), {"mode": "exponential", "rate_exponential": 1e160}, 0.0, [0.2, 0.0, 0.0]),
    (("wing-rock", "ptac", None), {"eps_decay": 1.7976931348623157e308}, 0.0, [0.2, 0.0]),  # mu'' not needed
]


def _same(c: Any, py: Any) -> bool:
    """Both the same exception text, or both values that agree (_close)."""
    if isinstance(c, str) or isinstance(py, str):
        return c == py
    return _close(c, py)


@pytest.mark.parametrize("disc", DISCRETISATIONS)
@pytest.mark.parametrize("key, changes, t0, x", EXTREME, ids=repr)
def test_extreme_points(
    build: Callable[[ControllerSpec], ctypes.CDLL], key: tuple, changes: dict, t0: float, x: list[float], disc: str
) -> None:
    case = _case(key)
    module = load_law_module(case.spec)
    fp = fmu_params(case.params, **{"discretisation": disc, **changes})
    if case.spec.form in ("hua", "linear"):
        fp["discretisation"] = "emulation"
    py, nat = python_controller(module, fp, t0=t0), Native(build(case.spec), fp, t0=t0)
    for i, v in enumerate(x):
        py.set_input(i, v)
        nat.set_input(i, v)
    raised = []
    for k in range(3):  # three steps: the implicit law then integrates the elapsed ones
        c_out, py_out = outcome(nat.output), outcome(lambda: _flat(py.output()))
        assert _same(c_out, py_out), (k, c_out, py_out)
        raised.append(isinstance(py_out, str))
        if not isinstance(py_out, str):  # a non-finite stage, estimate or chain prediction: the same named refusal
            assert nat.refusal() == py.output().refusal
        if not isinstance(c_out, str):  # the plain call: the same values (bit for bit, NaN included)
            assert np.array(nat.output_plain()).tobytes() == np.array(c_out).tobytes()
            assert np.array(nat.estimates_plain()).tobytes() == np.array(nat.estimates()).tobytes()
        assert _same(outcome(lambda: nat.oracle_output(1e-3)), outcome(lambda: _flat(py.oracle_output(1e-3))))
        assert _same(outcome(nat.estimates), outcome(py.estimates))
        t = t0 + k * 1e-3
        assert nat.step(t, 1e-3) == py_step(py, t, 1e-3)
    assert nat.warnings() == py.warnings
    expect_raise = "eps_decay" in changes and case.spec.form != "normal" or changes.get("rate_exponential") == 1e160
    assert all(raised) if expect_raise else not any(raised)


def test_step_work_is_bounded(build: Callable[[ControllerSpec], ctypes.CDLL]) -> None:
    """Outside the prescribed mode a step needs ceil(h/1e-3) estimator sub-steps: past 50,000 (h > 50 s,
    up to h/1e-3 = inf) the step is refused with the same rule in both back ends, and nothing changes."""
    case = scenario_case("wing-rock", mode="asymptotic")
    module = load_law_module(case.spec)
    for disc in DISCRETISATIONS:
        fp = fmu_params(case.params, discretisation=disc)
        py, nat = python_controller(module, fp), Native(build(case.spec), fp)
        for ctrl in (py, nat):
            ctrl.set_input(0, 0.1)
        before = nat.get_state()
        for h in (50.001, 1e9, 1e306):
            why = py_step(py, 0.0, h)
            rule = "the estimators would need more than 50000 RK4 sub-steps of 0.001 s (take smaller steps)"
            assert why == f"h = {h!r}: {rule}"
            assert nat.step(0.0, h) == why
        assert nat.get_state() == before and py.time == 0.0
        assert nat.step(0.0, 50.0) == py_step(py, 0.0, 50.0) == ""  # 50,000 sub-steps: done
        assert _same(nat.output(), _flat(py.output()))


# ---------------------------------------------------------------------------------------------- state
def _drive(nat: Native, py: SampledController | None, xs: list[list[float]], t0: float, h: float) -> list[bytes]:
    outs = []
    for j, x in enumerate(xs):
        for i, v in enumerate(x):
            nat.set_input(i, v)
            if py is not None:
                py.set_input(i, v)
        out = nat.output()
        outs.append(np.array(out + nat.estimates()).tobytes())
        t = t0 + j * h
        assert nat.step(t, h) == ""
        if py is not None:
            assert py_step(py, t, h) == ""
    return outs


@pytest.mark.parametrize("disc", DISCRETISATIONS)
def test_state_round_trip_is_bit_identical(build: Callable[[ControllerSpec], ctypes.CDLL], disc: str) -> None:
    case = scenario_case("benchmark")
    fp = fmu_params(case.params, discretisation=disc)
    lib = build(case.spec)
    nat = Native(lib, fp)
    rng = np.random.default_rng(5)
    h = 0.01
    _drive(nat, None, rng.normal(scale=0.2, size=(7, 3)).tolist(), 0.0, h)
    state = nat.get_state()
    assert nat.check_state() == ""
    later = rng.normal(scale=0.2, size=(6, 3)).tolist()
    first = _drive(nat, None, later, 7 * h, h)
    nat.set_state(state)
    assert _drive(nat, None, later, 7 * h, h) == first
    other = Native(lib, fp)  # a fresh instance restored from the bytes
    other.set_state(state)
    assert other.check_state() == ""
    assert _drive(other, None, later, 7 * h, h) == first


def _py_state_error(py: SampledController, change: Callable[[dict], None]) -> str:
    state = py.get_state()
    change(state)
    before = py.get_state()
    with pytest.raises(ValueError) as err:
        py.set_state(state)
    assert py.get_state() == before
    return str(err.value)


def test_check_state_refuses_what_set_state_refuses(build: Callable[[ControllerSpec], ctypes.CDLL]) -> None:
    case = scenario_case("wing-rock")
    module = load_law_module(case.spec)
    fp = fmu_params(case.params)
    lib = build(case.spec)
    py, nat = python_controller(module, fp), Native(lib, fp)
    _drive(nat, py, [[0.2, 0.0], [0.19, -0.1], [0.17, -0.2], [0.15, -0.25]], 0.0, 0.01)
    good = nat.get_state()
    assert nat.check_state() == ""

    def anchor_late(s: dict) -> None:
        s["anchor"][0] = s["time"] + 1.0

    def guard_inf(s: dict) -> None:
        s["guard_t"] = math.inf

    def step_negative(s: dict) -> None:
        s["steps"][1] = -1.0

    def time_nan(s: dict) -> None:
        s["time"] = math.nan

    def est_inf(s: dict) -> None:
        s["est"][0] = math.inf

    corruptions = [  # (C field, value, the same change of the Python state)
        (0, math.nan, time_nan),
        (1, math.inf, est_inf),
        (2, -1.0, step_negative),
        (3, 1.0, anchor_late),
        (4, math.inf, guard_inf),
    ]
    for which, value, change in corruptions:
        nat.set_state(good)
        nat.corrupt(which, value)
        expected = _py_state_error(py, change)
        assert nat.check_state() == expected
    # a NaN input is a state the controller can be in (a refused input)
    nat.set_state(good)
    nat.corrupt(8, math.nan)
    assert nat.check_state() == ""
    # bookkeeping the Python state cannot express, parameters of the state and values derived from them
    nat.set_state(good)
    nat.corrupt(5, 7)
    assert nat.check_state() == "the state's sizes are not this FMU's"
    nat.set_state(good)
    nat.corrupt(6, 0.5)  # k[2] = 0.5: the pythonfmu FMU rebuilds its controller from the state's parameters
    expected, _ = python_init(module, fmu_params(case.params, k=[3.0, 0.5]))
    assert expected and nat.check_state() == expected
    nat.set_state(good)
    nat.corrupt(7, 2.0)
    assert nat.check_state() == "the state's derived values are not its parameters'"
    nat.set_state(good)
    assert nat.check_state() == ""


# ---------------------------------------------------------------------------------------------- random call sequences
def _random_sequence(
    rng: np.random.Generator, build: Callable[[ControllerSpec], ctypes.CDLL], case: Case, disc: str
) -> int:
    """One random sequence of FMU-like calls on both controllers; returns the number of calls."""
    module = load_law_module(case.spec)
    fp = fmu_params(case.params, discretisation=disc, h_max=case.h_max, dtau=case.dtau)
    py, nat = python_controller(module, fp), Native(build(case.spec), fp)
    n, T = case.spec.n, case.params.T
    saved: tuple[dict, bytes] | None = None
    x = list(case.x0)
    calls = 0
    for _ in range(40):
        save = False
        op = rng.choice(
            ["input", "output", "oracle", "estimates", "step", "step", "step", "odd step", "save", "restore"]
        )
        calls += 1
        if op == "input":
            i = int(rng.integers(n))
            v = float(
                rng.choice(
                    [rng.normal(scale=0.3), rng.normal(scale=1e3), rng.normal(scale=1e8), math.nan, math.inf, 0.0, x[i]]
                )
            )
            py.set_input(i, v)
            nat.set_input(i, v)
            x[i] = v
            assert nat.x_error() == py.x_error()
        elif op in ("output", "oracle") and not py.x_error():
            h = float(rng.choice([0.0, 1e-4, 0.01, 0.3, -0.01]))
            if op == "output":
                c_out, py_out = outcome(nat.output), outcome(lambda p=py: _flat(p.output()))
            else:
                c_out = outcome(lambda hh=h: nat.oracle_output(hh))
                py_out = outcome(lambda p=py, hh=h: _flat(p.oracle_output(hh)))
            assert _same(c_out, py_out), (op, c_out, py_out)
            if not isinstance(py_out, str):
                assert nat.refusal() == py.output().refusal
        elif op == "estimates":
            assert _same(outcome(nat.estimates), outcome(py.estimates))
        elif op in ("step", "odd step"):
            t = py.time
            h = float(rng.choice([0.01, 0.003, T / 100, 0.05, 1e-9])) if op == "step" else 0.0
            if op == "odd step":
                t, h = float(rng.choice([t - 0.01, -1e-3, t + 0.01, 1e308])), float(rng.choice([0.0, 0.01, 1e308]))
            why_py, why_c = py_step(py, t, h), nat.step(t, h)
            assert why_c == why_py, (t, h)
            save = not why_py and op == "step"
        elif op == "restore" and saved is not None:
            # the pythonfmu FMU restores into a controller built afresh (its state has no cache, known step)
            py = python_controller(module, fp)
            py.set_state(saved[0])
            nat.set_state(saved[1])
            assert nat.check_state() == ""
            x = list(py.x)
        assert nat.warnings() == py.warnings
        py.warnings.clear()
        assert nat.time() == py.time
        assert np.array_equal(nat.inputs(), py.x, equal_nan=True)
        if save:  # right after a step, its warnings taken (as the FMU flushes them after every call)
            saved = (py.get_state(), nat.get_state())
    return calls


@pytest.mark.parametrize("key", [("wing-rock", "ptac", None), ("benchmark", "ptac", None), ("benchmark", "hua", None)])
def test_random_call_sequences(build: Callable[[ControllerSpec], ctypes.CDLL], key: tuple) -> None:
    rng = np.random.default_rng(20261216)
    case = _case(key)
    discs = ("emulation",) if case.spec.form == "hua" else DISCRETISATIONS
    total = sum(_random_sequence(rng, build, case, disc) for _ in range(25) for disc in discs)
    assert total > 500


# ---------------------------------------------------------------------------------------------- the measured gain bound


def _dtau_05_case() -> Case:
    scn = load_scenario("wing-rock", overrides=DTAU_05_DRAW)
    assert scn.plant is not None
    stepper = _plant_stepper(scn.plant)
    return Case("wing-rock-dtau05-draw", scn.controller_spec(), scn.params, scn.x0, stepper, 0.01, 0.5)


def test_measured_gain_bound_dtau_05_draw(build: Callable[[ControllerSpec], ctypes.CDLL]) -> None:
    """The draw on a tau grid with dtau 0.5: the same u, estimates, gain_meas and gain_pred as Python at
    every sample (bit for bit: the normal form), and the measurements raise the interval's lower end."""
    case = _dtau_05_case()
    assert case.spec.form == "normal"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        worst, par, _, steps = run_parity(build, case, "tau", "implicit", stop=0.6)
    print(f"\n{case.name}: {steps} steps, {len(par.py.get('gain_meas', []))} measurements, r_lo {max(par.r_lo):.4g}")
    assert worst == 0.0 and steps > 20
    assert len(par.py["gain_meas"]) > 5, "gain_meas was set at some steps"
    assert max(par.r_lo) > 1.2, "the measured lower bound bit"
    assert par.py["mu"][-1] == 0.0 and par.py["u"][-1] == 0.0  # through T into the non-stop phase


def _fixed_loop(
    nat: Native | None, py: SampledController, x0: list[float], h: float, steps: int, j0: int = 0
) -> tuple[list[list[float]], list[float]]:
    """The controllers on x1' = x2, x2' = 2.7 u (|b|/b_lower = 1.5 for wing rock's b_lower 1.8, a gain the
    bound measures) at the fixed step h from t = j0 h; returns (the inputs of each sample, the x after)."""
    x, xs = list(x0), []
    for j in range(j0, j0 + steps):
        xs.append(x)
        for i, v in enumerate(x):
            py.set_input(i, v)
            if nat is not None:
                nat.set_input(i, v)
        u = py.output().u
        if nat is not None:
            assert nat.output()[0] == u
            assert nat.step(j * h, h) == ""
        assert py_step(py, j * h, h) == ""
        x = [x[0] + h * x[1] + 0.5 * h * h * 2.7 * u, x[1] + h * 2.7 * u]
    return xs, x


def test_state_round_trip_with_a_pending_gain_prediction(build: Callable[[ControllerSpec], ctypes.CDLL]) -> None:
    """A state saved with gain_pred (and gain_meas) set: restored into the same or a fresh instance, the
    steps after it are bit for bit the ones after the save, and the same as Python's after its set_state."""
    case = scenario_case("wing-rock")
    module = load_law_module(case.spec)
    fp = fmu_params(case.params)
    lib = build(case.spec)
    py, nat = python_controller(module, fp), Native(lib, fp)
    h = 0.01
    _, x = _fixed_loop(nat, py, [0.3, -0.2], h, 10)
    meas, pred = nat.gain()
    assert pred is not None and pred == py.gain_pred and meas == py.gain_meas, (pred, py.gain_pred)
    assert meas is not None, "a fixed step is the predicted one: measured at the steps' ends"
    state, py_state = nat.get_state(), py.get_state()
    assert nat.check_state() == ""
    ahead = python_controller(module, fp)
    ahead.set_state(py_state)
    later, _ = _fixed_loop(None, ahead, x, h, 6, j0=10)  # the loop's own inputs after the save
    first = _drive(nat, py, later, 10 * h, h)
    assert py.gain_meas is not None and nat.gain() == (py.gain_meas, py.gain_pred)
    assert nat.output() == _flat(py.output())  # bit for bit (the normal form)
    after_py = py.get_state()
    nat.set_state(state)
    assert nat.gain() == (meas, pred)
    assert _drive(nat, None, later, 10 * h, h) == first
    other = Native(lib, fp)
    other.set_state(state)
    assert other.check_state() == ""
    py2 = python_controller(module, fp)  # the pythonfmu FMU restores into a controller built afresh
    py2.set_state(py_state)
    assert _drive(other, py2, later, 10 * h, h) == first
    assert py2.get_state() == after_py
    assert other.gain() == (py2.gain_meas, py2.gain_pred)
    assert other.output() == _flat(py2.output())


def test_check_state_refuses_a_bad_gain_bound(build: Callable[[ControllerSpec], ctypes.CDLL]) -> None:
    """A non-finite gain_pred or gain_meas: refused with set_state's message; a bad presence flag too."""
    case = scenario_case("wing-rock")
    module = load_law_module(case.spec)
    fp = fmu_params(case.params)
    py, nat = python_controller(module, fp), Native(build(case.spec), fp)
    _fixed_loop(nat, py, [0.3, -0.2], 0.005, 6)
    good = nat.get_state()
    assert nat.check_state() == "" and nat.gain()[1] is not None

    def pred_nan(s: dict) -> None:
        s["gain_pred"] = [s["time"], math.nan, 1.0]

    def meas_inf(s: dict) -> None:
        s["gain_meas"] = math.inf

    for which, value, change in ((9, math.nan, pred_nan), (9, -math.inf, pred_nan), (10, math.inf, meas_inf)):
        nat.set_state(good)
        nat.corrupt(which, value)
        expected = _py_state_error(py, change)
        assert expected == "the state's values must be finite"
        assert nat.check_state() == expected
    # a short gain_pred is Python's own message; the C state cannot express one, only a bad flag
    assert _py_state_error(py, lambda s: s.update(gain_pred=[1.0, 2.0])) == (
        "the state's gain prediction is not [t_end, w, g*u]"
    )
    nat.set_state(good)
    nat.corrupt(11, 2)
    assert nat.check_state() == "the state's sizes are not this FMU's"
    nat.set_state(good)
    nat.corrupt(10, 1.5)  # a finite measurement: a state the controller could be in
    assert nat.check_state() == ""
