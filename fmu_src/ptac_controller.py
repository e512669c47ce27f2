"""pythonfmu adapter: the Ye & Song controller and its three estimators as an FMI 2.0 CS FMU.

A thin map from FMI variables to the pure law functions of ``ptac_cosim.core`` (bundled in
the FMU's resources under a versioned package name, next to the generated law module, the
safe FMU base class and a JSON configuration written by ``ptac_cosim.fmu_build``). Nothing
here re-implements the law.

Variables
---------
inputs       x1..xn                      measured states
outputs      u                           u = ρ̂ ū from the inputs just set (direct feedthrough)
             theta_hat_1..q, delta_hat, rho_hat, s (or z1..zn), mu, gain, h_next
parameters   mode, T, k[i], Gamma[j] (diagonal of Γ), gamma_delta, gamma_rho, eps0,
             eps_decay, rate_exponential, rate_super_exponential, theta_hat0[j], delta_hat0,
             rho_hat0, b_lower, b_sign, check_conditions, dtau, h_max, gain_factor, substeps

Behaviour (no exception ever reaches pythonfmu, see ``ptac_fmu_base``)
---------
* Invalid parameters: exitInitializationMode logs an Error naming the parameter, its value
  and the rule; the instance is then refused — every doStep returns Discard with the same
  message, u reads 0. With ``check_conditions = false`` a violated theorem condition is
  logged as a Warning instead and the instance runs.
* A non-finite input: getReal of u logs an Error and reads 0 (never a non-finite u); doStep
  returns Discard.
* doStep integrates the estimators over the step with x held (RK4, counter-based sub-grid);
  for the prescribed-time mode u = 0 and the estimators are frozen for t ≥ T. The FMU's
  stopTime never overrides T.
* The FMU state (getFMUstate/serializeFMUstate) holds every internal value, so a step re-run
  after a restore gives bit-identical outputs.
"""

from __future__ import annotations

import importlib
import json
import math
import sys
import warnings
from pathlib import Path

import numpy as np
from pythonfmu import Boolean, Fmi2Causality, Fmi2Initial, Fmi2Variability, Integer, Real, String

CONFIG_NAME = "ptac_fmu.json"
# pythonfmu executes this module's code again, in the module's own namespace, at every
# instantiation — after the first FMU's resources may be gone: read them only once.
if "_CFG" not in globals():
    _HERE = Path(__file__).resolve().parent
    if str(_HERE) not in sys.path:
        sys.path.insert(0, str(_HERE))
    _CFG = json.loads((_HERE / CONFIG_NAME).read_text())
_base = importlib.import_module(_CFG["base"])
_core = importlib.import_module(_CFG["core"])  # imports every core module at once

#: FMU-only parameters (not part of ControllerParams) and their defaults.
STEP_DEFAULTS = {
    "dtau": 0.05,
    "h_max": 0.05,
    "gain_factor": 0.5,
    "substeps": 1,
    "fixed_step_guard": True,
    "guard_dtau": _core.stepping.GUARD_DTAU,
}
INTEGER_PARAMS = ("b_sign", "substeps")
BOOLEAN_PARAMS = ("check_conditions", "fixed_step_guard")


class PtacController(_base.SafeSlave):
    """The controller FMU (one class for every controller spec; configured from resources)."""

    author = "ptac-cosim"
    license = "MIT"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        cfg = _CFG
        self._law_module = importlib.import_module(cfg["law"])
        self.modelName = cfg["model"]
        self.description = cfg["description"]
        self._n, self._q = n, q = int(cfg["n"]), int(cfg["q"])
        d = cfg["defaults"]
        self._p: dict = {
            "mode": str(d["mode"]),
            "T": float(d["T"]),
            **{f"k[{i + 1}]": float(d["k"][i]) for i in range(n)},
            **{f"Gamma[{j + 1}]": float(d["Gamma"][j]) for j in range(q)},
            **{f"theta_hat0[{j + 1}]": float(d["theta_hat0"][j]) for j in range(q)},
            **{
                name: float(d[name])
                for name in (
                    "gamma_delta",
                    "gamma_rho",
                    "eps0",
                    "eps_decay",
                    "rate_exponential",
                    "rate_super_exponential",
                    "delta_hat0",
                    "rho_hat0",
                    "b_lower",
                )
            },
            "b_sign": int(d["b_sign"]),
            "check_conditions": bool(d.get("check_conditions", True)),
            **{k: type(v)(d.get(k, v)) for k, v in STEP_DEFAULTS.items()},
        }
        self._x = [0.0] * n
        self._time = 0.0
        self._est = self._initial_estimates()
        self._law = None
        self._steps = (None, None)  # the last two communication steps (h_prev, h_last)
        self._guard_t = None  # when the fixed-step guard ended the prescribed-time phase
        self._version = 0
        self._cache_key = None
        self._cache = None
        par, fixed = Fmi2Causality.parameter, Fmi2Variability.fixed
        for name in self._p:
            kind = (
                String
                if name == "mode"
                else Integer
                if name in INTEGER_PARAMS
                else (Boolean if name in BOOLEAN_PARAMS else Real)
            )
            self.register_variable(
                kind(
                    name,
                    causality=par,
                    variability=fixed,
                    description=cfg["docs"].get(name),
                    getter=lambda k=name: self._p[k],
                    setter=lambda v, k=name: self._set_param(k, v),
                )
            )
        for i in range(n):
            self.register_variable(
                Real(
                    f"x{i + 1}",
                    causality=Fmi2Causality.input,
                    variability=Fmi2Variability.continuous,
                    description=f"measured state x{i + 1}",
                    getter=lambda i=i: self._x[i],
                    setter=lambda v, i=i: self._set_input(i, v),
                )
            )
        for name, doc in cfg["outputs"]:
            self.register_variable(
                Real(
                    name,
                    causality=Fmi2Causality.output,
                    variability=Fmi2Variability.continuous,
                    initial=Fmi2Initial.exact,
                    description=doc,
                    getter=lambda k=name: self._output(k),
                )
            )

    # ------------------------------------------------------------------ parameters / inputs
    def _set_param(self, name, value):
        if not self.settable(name):
            return
        self._p[name] = value
        self._est = self._initial_estimates()
        self._version += 1

    def _set_input(self, i, value):
        self._x[i] = float(value)
        self._version += 1

    def _initial_estimates(self):
        p, q = self._p, self._q
        return [float(p[f"theta_hat0[{j + 1}]"]) for j in range(q)] + [float(p["delta_hat0"]), float(p["rho_hat0"])]

    def _controller_params(self):
        p, n, q = self._p, self._n, self._q
        rate = {"exponential": p["rate_exponential"], "super-exponential": p["rate_super_exponential"]}
        return _core.params.ControllerParams(
            k=tuple(p[f"k[{i + 1}]"] for i in range(n)),
            theta_hat0=tuple(p[f"theta_hat0[{j + 1}]"] for j in range(q)),
            Gamma=[p[f"Gamma[{j + 1}]"] for j in range(q)],
            gamma_delta=p["gamma_delta"],
            gamma_rho=p["gamma_rho"],
            delta_hat0=p["delta_hat0"],
            rho_hat0=p["rho_hat0"],
            b_lower=p["b_lower"],
            b_sign=p["b_sign"],
            mode=p["mode"],
            T=p["T"],
            rate=rate.get(p["mode"]),
            eps0=p["eps0"],
            eps_decay=p["eps_decay"],
            check_conditions=p["check_conditions"],
        )

    def _check_step_params(self):
        p = self._p
        for name in ("dtau", "h_max", "gain_factor", "guard_dtau"):
            v = float(p[name])
            if not (math.isfinite(v) and v > 0):
                raise _core.errors.ParameterError(name, p[name], "must be finite and > 0")
        if not 1 <= int(p["substeps"]) <= 10000:
            raise _core.errors.ParameterError("substeps", p["substeps"], "must be an integer in [1, 10000]")

    def _build_law(self):
        self._check_step_params()
        return _core.laws.law_from_module(self._law_module, self._controller_params())

    # ------------------------------------------------------------------ FMI hooks
    def on_setup(self, start_time, stop_time, tolerance):
        self._time = float(start_time)

    def on_exit_init(self):
        self._version += 1
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always", _core.errors.ConditionWarning)
                self._law = self._build_law()
        except (_core.errors.ParameterError, ValueError, TypeError) as exc:
            self.refuse(f"invalid parameter: {exc}")
            return
        for w in caught:  # violated theorem conditions with check_conditions = false
            self.warning(f"{w.category.__name__}: {w.message}")
        self._est = self._initial_estimates()
        self._steps, self._guard_t = (None, None), None

    def _x_error(self):
        for i, v in enumerate(self._x):
            if not math.isfinite(v):
                return f"x{i + 1} = {v!r}: input must be finite"
        return ""

    def _guard(self):
        """End the prescribed-time phase early if a fixed step would now be too large (once)."""
        p = self._p
        if self._guard_t is not None or not p["fixed_step_guard"] or self._law.params.mode != "prescribed":
            return
        h_prev, h_last = self._steps
        T, t = self._law.params.T, self._time
        if _core.stepping.fixed_step_guard_trips(t, T, h_last, h_prev, dtau_limit=float(p["guard_dtau"])):
            self._guard_t = t
            self._version += 1
            residual = math.sqrt(sum(v * v for v in self._x))
            dtau = math.inf if h_last >= T - t else -math.log1p(-h_last / (T - t))
            self.warning(
                f"fixed-step guard: at t = {t!r} (T - t = {T - t:.6g}) the importer's constant step h = {h_last!r} "
                f"is {dtau:.3g} in tau, above guard_dtau = {p['guard_dtau']!r}: the prescribed-time phase ends "
                f"here (u = 0, estimators frozen); residual ||x|| = {residual:.6g} "
                "(set fixed_step_guard = false to run on)"
            )

    def _evaluate(self):
        """(LawOutput, h_next) at the current time and inputs, cached until either changes."""
        key = (self._version, self._time)
        if self._cache_key != key:
            out = self._law.evaluate_point(self._time, self._x, self._est)
            h_next = _core.stepping.recommended_step(
                self._law,
                self._time,
                float(out.gain),
                rho_hat=float(self._est[self._q + 1]),
                dtau=float(self._p["dtau"]),
                h_max=float(self._p["h_max"]),
                gain_factor=float(self._p["gain_factor"]),
            )
            self._cache_key, self._cache = key, (out, h_next)
        return self._cache

    def _output(self, name):
        q, est = self._q, self._est
        if name.startswith("theta_hat_"):
            return float(est[int(name.rsplit("_", 1)[1]) - 1])
        if name == "delta_hat":
            return float(est[q])
        if name == "rho_hat":
            return float(est[q + 1])
        if self._law is None:  # before initialization, or refused: the start values
            return float(self._p["h_max"]) if name == "h_next" else 0.0
        bad = self._x_error()
        if bad:
            self.error(f"getReal({name}): {bad} (refused, reads 0)")
            return 0.0
        self._guard()
        if self._guard_t is not None:  # the phase was ended early: the law is off, as after T
            return float(self._p["h_max"]) if name == "h_next" else 0.0
        out, h_next = self._evaluate()
        value = {"u": out.u, "mu": out.mu, "gain": out.gain, "h_next": h_next}.get(name)
        if value is None:
            value = out.diag[self._law.diagnostic_names.index(name)]
        value = float(value)
        if not math.isfinite(value):
            self.error(f"getReal({name}) = {value!r} at t = {self._time!r}: non-finite value refused (reads 0)")
            return 0.0
        return value

    def step(self, current_time, step_size):
        if current_time < 0:  # the laws start at t = 0 (the estimators' tau grid has no t < 0)
            self.error(f"doStep refused: t = {current_time!r}: must be >= 0 (the law starts at t = 0)")
            return False
        bad = self._x_error()
        if bad:
            self.error(f"doStep refused: {bad}")
            return False
        self._guard()
        self._steps = (self._steps[1], float(step_size))
        if self._guard_t is not None:  # estimators frozen
            self._time = float(current_time) + float(step_size)
            self._version += 1
            return True
        est = _core.stepping.estimator_step(
            self._law,
            float(current_time),
            float(step_size),
            np.array(self._x),
            np.array(self._est),
            substeps=int(self._p["substeps"]),
        )
        if not np.all(np.isfinite(est)):
            self.error(f"doStep refused: the estimates became non-finite over [{current_time!r}, +{step_size!r}]")
            return False
        self._est = [float(v) for v in est]
        self._time = float(current_time) + float(step_size)
        self._version += 1
        return True

    # ------------------------------------------------------------------ FMU state
    def fmu_state(self):
        return {
            "p": dict(self._p),
            "x": list(self._x),
            "time": self._time,
            "est": list(self._est),
            "steps": list(self._steps),
            "guard_t": self._guard_t,
            "initialized": self._initialized,
            "refused": self._refused,
        }

    def restore_fmu_state(self, state):
        p = dict(state["p"])
        if set(p) != set(self._p):
            raise ValueError("the state's parameters are not this FMU's")
        x = [float(v) for v in state["x"]]
        est = [float(v) for v in state["est"]]
        if len(x) != self._n or len(est) != self._q + 2:
            raise ValueError("the state's sizes are not this FMU's")
        time, initialized, refused = float(state["time"]), bool(state["initialized"]), str(state["refused"])
        steps = tuple(None if h is None else float(h) for h in state["steps"])
        guard_t = None if state["guard_t"] is None else float(state["guard_t"])
        old, self._p = self._p, p
        try:
            law = self._build_law() if initialized and not refused else None
        except Exception:
            self._p = old
            raise
        self._law, self._x, self._est, self._time = law, x, est, time
        self._steps, self._guard_t = steps, guard_t
        self._initialized, self._refused = initialized, refused
        self._version += 1
        self._cache_key = None
