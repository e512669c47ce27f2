"""pythonfmu adapter: the Ye & Song controller and its three estimators as an FMI 2.0 CS FMU.

A thin map from FMI variables to ``ptac_cosim.core`` (the parameters through
``ControllerParams.from_fmu_values`` and ``SamplingParams.from_fmu_values``): the law of Theorem 1 or 2 and the
sampled controller around it (``core.sampled.SampledController``: the discretisation, the
estimators between samples, h_next, the fixed-step guard), bundled in the FMU's resources
under a versioned package name, next to the generated law module, the safe FMU base class and
a JSON configuration written by ``ptac_cosim.fmus.build``. Nothing here re-implements the law.

Variables
---------
inputs       x1..xn                      measured states
outputs      u                           u = ρ̂ ū from the inputs just set (direct feedthrough)
             theta_hat_1..q, delta_hat, rho_hat, s (or z1..zn), mu, gain, h_next
parameters   mode, T, k[i], Gamma[j] (diagonal of Γ), gamma_delta, gamma_rho, eps0,
             eps_decay, rate_exponential, rate_super_exponential, theta_hat0[j], delta_hat0,
             rho_hat0, b_lower, b_upper, b_sign, check_conditions, and the sampling: discretisation
             (implicit | emulation), dtau, h_max, gain_factor, substeps, fixed_step_guard,
             guard_dtau, rho_max, chain_substeps

Behaviour (no exception ever reaches pythonfmu, see ``ptac_fmu_base``)
---------
* Invalid parameters: exitInitializationMode logs an Error naming the parameter, its value
  and the rule; the instance is then refused — every doStep returns Discard with the same
  message, u reads 0. With ``check_conditions = false`` a violated theorem condition is
  logged as a Warning instead and the instance runs.
* A non-finite input: getReal of u logs an Error and reads 0 (never a non-finite u); doStep
  returns Discard. Likewise where the law has no finite control at the sample (a stage, the
  chain prediction or an estimate not finite: ``SampleOutput.refusal`` names which).
* ``discretisation = emulation``: u is the law at the sample, and doStep integrates the
  estimators over the coming step with x held (RK4, counter-based sub-grid).
  ``implicit`` (the default of the Theorem 1 and 2 controllers): u is the step-aware law and
  the estimators integrate each elapsed step once its second sample is set. For the
  prescribed-time mode u = 0 and the estimators are frozen for t ≥ T. The FMU's stopTime
  never overrides T.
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

#: The pythonfmu variable class and Python type of each type of the variable table.
_KINDS = {"Real": (Real, float), "Integer": (Integer, int), "Boolean": (Boolean, bool), "String": (String, str)}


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
        self._est_index = {**{f"theta_hat_{j + 1}": j for j in range(q)}, "delta_hat": q, "rho_hat": q + 1}
        # The variables, in value-reference order, from the FMU's variable table
        # (ptac_cosim.fmus.variables, as pythonfmu declares it: Enumerations as Strings).
        table = cfg["variables"]["variables"]
        self._p: dict = {v["name"]: _KINDS[v["type"]][1](v["start"]) for v in table if v["causality"] == "parameter"}
        self._x = [0.0] * n  # the inputs before initialization (afterwards the controller's)
        self._time = 0.0
        self._ctrl = None  # core.sampled.SampledController, from exitInitializationMode on
        self._real_names: dict[int, str] = {}  # value reference -> name, of every Real input and output
        self._plan: dict[int, tuple[int, int]] = {}  # value reference -> where getReal reads it (_plan_reads)
        self._requests: dict[tuple, tuple] = {}  # getReal's value references -> (their plan, what they need)
        self._inputs: dict[int, int] = {}  # value reference of x_{i+1} -> i
        for v in table:
            kind = _KINDS[v["type"]][0]
            name, doc = v["name"], v["description"] or None
            if v["causality"] == "parameter":
                var = kind(
                    name,
                    causality=Fmi2Causality.parameter,
                    variability=Fmi2Variability.fixed,
                    description=doc,
                    getter=lambda k=name: self._p[k],
                    setter=lambda value, k=name: self._set_param(k, value),
                )
            elif v["causality"] == "input":
                i = int(name[1:]) - 1
                var = kind(
                    name,
                    causality=Fmi2Causality.input,
                    variability=Fmi2Variability.continuous,
                    description=doc,
                    getter=lambda i=i: self._ctrl.x[i] if self._ctrl is not None else self._x[i],
                    setter=lambda value, i=i: self._set_input(i, value),
                )
            else:
                var = kind(
                    name,
                    causality=Fmi2Causality.output,
                    variability=Fmi2Variability.continuous,
                    initial=Fmi2Initial.exact,
                    description=doc,
                    getter=lambda k=name: self._output(k),
                )
            self.register_variable(var)
            if v["causality"] != "parameter" and v["type"] == "Real":
                self._real_names[var.value_reference] = name
            if v["causality"] == "input":
                self._inputs[var.value_reference] = int(name[1:]) - 1

    # ------------------------------------------------------------------ parameters / inputs
    def _set_param(self, name, value):
        if not self.settable(name):
            return
        self._p[name] = value

    def _set_input(self, i, value):
        if self._ctrl is not None:
            self._ctrl.set_input(i, value)
        else:
            self._x[i] = float(value)

    def _initial_estimates(self):
        p, q = self._p, self._q
        return [float(p[f"theta_hat0[{j + 1}]"]) for j in range(q)] + [float(p["delta_hat0"]), float(p["rho_hat0"])]

    def _build_controller(self, t0):
        sampling = _core.sampling.SamplingParams.from_fmu_values(self._p)
        law = _core.laws.law_from_module(self._law_module, _core.params.ControllerParams.from_fmu_values(self._p))
        ctrl = _core.sampled.SampledController(law, sampling, t0=t0)
        for i, v in enumerate(self._x):
            ctrl.set_input(i, v)
        self._plan, self._requests = self._plan_reads(ctrl), {}
        return ctrl

    def _plan_reads(self, ctrl):
        """Where :meth:`get_real` reads each Real input and output: value reference -> (kind, index).

        kind 0: x[index]; 1: the estimates[index]; 2: ``SampleOutput[index]`` (u, mu, gain,
        h_next); 3: the law's diagnostics[index].
        """
        fields = _core.sampled.SampleOutput._fields
        plan = {}
        for vr, name in self._real_names.items():
            if name in self._est_index:
                plan[vr] = (1, self._est_index[name])
            elif name in ("u", "mu", "gain", "h_next"):
                plan[vr] = (2, fields.index(name))
            elif name in ctrl.law.diagnostic_names:
                plan[vr] = (3, ctrl.law.diagnostic_names.index(name))
            else:
                plan[vr] = (0, int(name[1:]) - 1)
        return plan

    # ------------------------------------------------------------------ FMI hooks
    def on_setup(self, start_time, stop_time, tolerance):
        self._time = float(start_time)

    def on_exit_init(self):
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always", _core.errors.ConditionWarning)
                self._ctrl = self._build_controller(self._time)
        except (_core.errors.ParameterError, ValueError, TypeError) as exc:
            self.refuse(f"invalid parameter: {exc}")
            return
        for w in caught:  # violated theorem conditions with check_conditions = false
            self.warning(f"{w.category.__name__}: {w.message}")

    def _flush_warnings(self):
        while self._ctrl.warnings:
            self.warning(self._ctrl.warnings.pop(0))

    def _output(self, name):
        ctrl = self._ctrl
        est_index = self._est_index.get(name)
        if ctrl is None:  # before initialization, or refused: the start values
            if est_index is not None:
                return float(self._initial_estimates()[est_index])
            return float(self._p["h_max"]) if name == "h_next" else 0.0
        bad = ctrl.x_error()
        if est_index is not None:
            est = ctrl.estimates()
            self._flush_warnings()
            value = float(est[est_index])
            if math.isfinite(value):
                return value
            self.error(f"getReal({name}) = {value!r} at t = {ctrl.time!r}: non-finite value refused (reads 0)")
            return 0.0
        if bad:
            self.error(f"getReal({name}): {bad} (refused, reads 0)")
            return 0.0
        out = ctrl.output()
        self._flush_warnings()
        if out.refusal and name == "u":  # the other outputs read their values (non-finite ones refused below)
            self.error(f"getReal(u): {out.refusal} (refused, reads 0)")
            return 0.0
        value = {"u": out.u, "mu": out.mu, "gain": out.gain, "h_next": out.h_next}.get(name)
        if value is None:
            value = out.diag[ctrl.law.diagnostic_names.index(name)]
        value = float(value)
        if not math.isfinite(value):
            self.error(f"getReal({name}) = {value!r} at t = {ctrl.time!r}: non-finite value refused (reads 0)")
            return 0.0
        return value

    def get_real(self, vrs):
        """getReal: every requested value from one evaluation of the controller.

        The values :meth:`_output` gives variable by variable, read from one ``output()`` and
        one ``estimates()`` of the controller (both cached between the inputs' changes) — one
        evaluation instead of one dispatch per variable. Anything else (before initialization,
        a refused instance, a non-finite input or value, an unknown value reference, a value
        that raises) goes through the base class's variable-by-variable path, which logs it.
        """
        ctrl = self._ctrl
        if ctrl is not None:
            values = None
            with self._captured("getReal"):
                try:
                    values = self._read(ctrl, vrs)
                except Exception:  # noqa: BLE001 - the variable-by-variable path logs it
                    values = None
            if values is not None:
                return values
        return super().get_real(vrs)

    def _request(self, vrs):
        """(slots, need) of a getReal's value references: where each is read (:meth:`_plan_reads`) and
        whether the estimates (bit 1) or the outputs (bit 2) are needed; None for an unknown one.
        Kept per sequence of value references (an importer asks for the same ones every step)."""
        key = tuple(vrs)
        req = self._requests.get(key)
        if req is None:
            plan = self._plan
            slots = []
            need = 0  # bit 1: the estimates, bit 2: the outputs
            for vr in key:
                slot = plan.get(vr)
                if slot is None:
                    return None
                slots.append(slot)
                need |= (slot[0] == 1) | ((slot[0] >= 2) << 1)
            req = (slots, need)
            if len(self._requests) < 64:
                self._requests[key] = req
        return req

    def _read(self, ctrl, vrs):
        """The fast path of :meth:`get_real`: the values, or None where it does not apply."""
        req = self._request(vrs)
        if req is None:
            return None
        slots, need = req
        if ctrl.x_error():
            return None
        est = ctrl.estimates() if need & 1 else None
        out = ctrl.output() if need & 2 else None
        self._flush_warnings()
        if out is not None and out.refusal:
            return None  # no finite control here: the variable-by-variable path logs why
        x, diag = ctrl.x, None if out is None else out.diag
        values = [
            float(x[i] if kind == 0 else est[i] if kind == 1 else out[i] if kind == 2 else diag[i]) for kind, i in slots
        ]
        return values if all(map(math.isfinite, values)) else None

    def set_real(self, vrs, values):
        """setReal: the inputs x straight to the controller; anything else through the base class.

        The base class's path sets each value through its variable's setter (``float`` of it, then
        the controller's ``set_input``) and logs what it refuses (an unknown value reference, a
        variable that is not an input, after terminate); where every value reference is an input,
        the controller runs and its values convert, the same happens here without the dispatch.
        """
        ctrl = self._ctrl
        if ctrl is not None and not self._terminated:
            inputs = self._inputs
            try:
                pairs = [(inputs[vr], float(value)) for vr, value in zip(vrs, values, strict=False)]
            except (KeyError, TypeError, ValueError):
                pairs = None
            if pairs is not None:
                for i, value in pairs:
                    ctrl.set_input(i, value)
                return
        super().set_real(vrs, values)

    def step(self, current_time, step_size):
        why = self._ctrl.step(float(current_time), float(step_size))
        self._flush_warnings()
        if why:
            self.error(f"doStep refused: {why}")
            return False
        return True

    # ------------------------------------------------------------------ FMU state
    def fmu_state(self):
        return {
            "p": dict(self._p),
            "x": list(self._x),
            "time": self._time,
            "ctrl": None if self._ctrl is None else self._ctrl.get_state(),
            "initialized": self._initialized,
            "refused": self._refused,
        }

    def restore_fmu_state(self, state):
        p = dict(state["p"])
        if set(p) != set(self._p):
            raise ValueError("the state's parameters are not this FMU's")
        x = [float(v) for v in state["x"]]
        if len(x) != self._n:
            raise ValueError("the state's sizes are not this FMU's")
        time, initialized, refused = float(state["time"]), bool(state["initialized"]), str(state["refused"])
        if not math.isfinite(time):
            raise ValueError("the state's time must be finite")
        old, self._p = self._p, p
        try:
            ctrl = None
            if initialized and not refused:
                ctrl = self._build_controller(time)
                if state["ctrl"] is None:
                    raise ValueError("the state has no controller state")
                ctrl.set_state(state["ctrl"])
        except Exception:
            self._p = old
            raise
        self._ctrl, self._x, self._time = ctrl, x, time
        self._initialized, self._refused = initialized, refused
