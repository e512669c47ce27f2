"""pythonfmu adapter: one of the paper's plants, or a plant from equations, as an FMI 2.0 CS FMU.

A plant from equations (configuration key ``module``) bundles its generated module
(:mod:`ptac_cosim.synthesis.plant_codegen`) and runs it as
``ptac_cosim.core.equations.EquationPlant``; its input and outputs carry the equations' names
and its switches are located as events inside each step (at most
``core.equations.MAX_EVENTS`` per step).

A thin map from FMI variables to the plant model of ``ptac_cosim.core.plants`` (bundled in
the FMU's resources under a versioned package name, with the safe FMU base class and a JSON
configuration naming the plant). The equations are in ``plants/README.md``.

Variables
---------
input        u
outputs      x1..xn
parameters   x0[i] (initial state) and the plant's θ/b data (e.g. theta1, a_theta, b0 ...)

doStep integrates the plant over the communication step with u held, stepping exactly onto
the sgn(·) switching instants inside the step (scipy DOP853, rtol 1e-12). No exception ever
reaches pythonfmu (see ``ptac_fmu_base``): invalid plant data at exitInitializationMode is
logged as an Error and every later doStep is refused with Discard; a non-finite u, a
non-finite step or a failed integration is refused with Discard and a logged message.

A doStep is bounded in work, and refused (Discard, logged) rather than run when it is not:

* at most :data:`MAX_SWITCHES` switching instants of sgn(sin(ω t)) in one step, and
  |ω t| < 2**53 (beyond, the instants mπ/ω cannot be told apart in floating point);
* at most :data:`MAX_EVALS` evaluations of the right-hand side in one step (a state driven
  far out makes the cos(ω x t) terms oscillate so fast that DOP853 would take millions of
  steps: minutes inside one call). Take smaller steps.

The right-hand side is handed to the integrator through :class:`_Guarded`, which never
raises: scipy's Fortran DOP853 (``scipy.integrate.ode``) does not stop on a Python exception
in its callback — it calls it again, up to ``nsteps`` times (12 million calls here), and
once segfaulted in a test — so an evaluation that fails (e.g. ``math.sin(inf)`` once the
state overflowed) returns NaN instead, which makes the solver reject the step, and the
failure is reported if the step cannot be completed.
"""

from __future__ import annotations

import importlib
import json
import math
import sys
from pathlib import Path

import numpy as np
from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Variability, Real

CONFIG_NAME = "ptac_fmu.json"
#: Switching instants of sgn(sin(ω t)) one doStep may cross.
MAX_SWITCHES = 10_000
#: Right-hand-side evaluations one doStep may take (about a second).
MAX_EVALS = 200_000
#: The plant parameter that is ω of sgn(sin(ω t)), by plant (for the messages).
SWITCH_PARAM = {"benchmark": "w_sgn", "wing-rock": "omega"}
# pythonfmu executes this module's code again, in the module's own namespace, at every
# instantiation — after the first FMU's resources may be gone: read them only once.
if "_CFG" not in globals():
    _HERE = Path(__file__).resolve().parent
    if str(_HERE) not in sys.path:
        sys.path.insert(0, str(_HERE))
    _CFG = json.loads((_HERE / CONFIG_NAME).read_text())
_base = importlib.import_module(_CFG["base"])
_core = importlib.import_module(_CFG["core"])  # imports every core module at once


class _Guarded:
    """A plant model whose right-hand side never raises and is evaluated a bounded number of times.

    Everything but :meth:`dynamics` and :meth:`dynamics_point` is the model's own. A failed
    evaluation, and every evaluation past the budget, returns NaN (which DOP853 rejects).
    """

    def __init__(self, model, budget: int) -> None:
        self._model = model
        self.left = budget
        self.failure = ""

    def __getattr__(self, name):
        return getattr(self._model, name)

    def _call(self, fn, nan):
        if self.left <= 0:
            return nan()
        self.left -= 1
        try:
            return fn()
        except Exception as exc:  # noqa: BLE001 - an exception must not reach the Fortran solver
            self.failure = f"{type(exc).__name__}: {exc}"
            return nan()

    def dynamics_point(self, t, x, u, branch=None):
        return self._call(lambda: self._model.dynamics_point(t, x, u, branch), lambda: [math.nan] * len(x))

    def dynamics(self, t, x, u, branch=None):
        return self._call(lambda: self._model.dynamics(t, x, u, branch), lambda: np.full(np.shape(x), math.nan))


class PtacPlant(_base.SafeSlave):
    """A plant FMU (one class for every registered plant; configured from resources)."""

    author = "ptac-cosim"
    license = "MIT"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        cfg = _CFG
        self.modelName = cfg["model"]
        self.description = cfg["description"]
        self._plant_name = cfg["plant"]
        self._module = importlib.import_module(cfg["module"]) if cfg.get("module") else None
        self._model = self._make_model(cfg["params"])
        self._n = self._model.n
        self._data = {k: float(v) for k, v in cfg["params"].items()}
        self._x0 = [float(v) for v in cfg["x0"]]
        self._x = list(self._x0)
        self._u = 0.0
        # The variables, in value-reference order, from the FMU's variable table (ptac_cosim.fmus.variables).
        for v in cfg["variables"]["variables"]:
            self.register_variable(self._variable(v["name"], v["causality"], v["description"] or None))

    def _make_model(self, data: dict):
        """The plant model of these data (a shipped plant, or the equations' EquationPlant)."""
        if self._module is not None:
            return _core.equations.EquationPlant(self._module, data, _CFG["x0"], self._plant_name)
        return _core.plants.get_plant(self._plant_name, data)

    def _variable(self, name: str, causality: str, doc: str | None) -> Real:
        """The pythonfmu variable of a table entry: x0[i], plant data, u or x_i."""
        if causality == "parameter":
            if name.startswith("x0["):
                i = int(name[3:-1]) - 1
                getter, setter = (lambda i=i: self._x0[i]), (lambda v, i=i: self._set_x0(i, v))
            else:
                getter, setter = (lambda k=name: self._data[k]), (lambda v, k=name: self._set_data(k, v))
            return Real(
                name,
                causality=Fmi2Causality.parameter,
                variability=Fmi2Variability.fixed,
                description=doc,
                getter=getter,
                setter=setter,
            )
        if causality == "input":
            return Real(
                name,
                causality=Fmi2Causality.input,
                variability=Fmi2Variability.continuous,
                description=doc,
                getter=lambda: self._u,
                setter=self._set_u,
            )
        outputs = _CFG.get("outputs")
        i = _CFG["output_states"][outputs.index(name)] if outputs else int(name[1:]) - 1
        return Real(
            name,
            causality=Fmi2Causality.output,
            variability=Fmi2Variability.continuous,
            initial=Fmi2Initial.exact,
            description=doc,
            getter=lambda i=i: self._x[i],
        )

    def _set_x0(self, i, value):
        if self.settable(f"x0[{i + 1}]"):
            self._x0[i] = self._x[i] = float(value)

    def _set_data(self, name, value):
        if self.settable(name):
            self._data[name] = float(value)

    def _set_u(self, value):
        self._u = float(value)

    def on_exit_init(self):
        try:
            for i, v in enumerate(self._x0):
                if not math.isfinite(v):
                    raise _core.errors.ParameterError(f"x0[{i + 1}]", v, "must be finite")
            self._model = self._make_model(self._data)
        except (_core.errors.ParameterError, ValueError) as exc:
            self.refuse(f"invalid parameter: {exc}")
            return
        self._x = list(self._x0)

    def _too_much(self, t: float, h: float) -> str:
        """Why the step [t, t + h] is beyond the bounds of the module docstring ("" if it is not)."""
        if self._module is not None:  # its switches are events, bounded inside the step
            return ""
        omega = abs(float(self._model.switch_omega))
        name = SWITCH_PARAM.get(self._plant_name, "omega")
        if omega * max(abs(t), abs(t + h)) >= 2.0**53:
            return f"t = {t!r}: must keep |{name} t| < 2**53 ({name} = {omega!r}) to resolve the switching instants"
        count = omega * h / math.pi
        if count > MAX_SWITCHES:
            return (
                f"h = {h!r}: must hold at most {MAX_SWITCHES} switching instants of sgn(sin({name} t)) "
                f"({name} = {omega!r}: {count:.3g} in this step; take smaller steps)"
            )
        return ""

    def step(self, current_time, step_size):
        if not math.isfinite(self._u):
            self.error(f"doStep refused: u = {self._u!r}: input must be finite")
            return False
        t, h = float(current_time), float(step_size)
        too_much = self._too_much(t, h)
        if too_much:
            self.error(f"doStep refused: {too_much}")
            return False
        model = _Guarded(self._model, MAX_EVALS)
        try:
            x = _core.stepping.plant_step(model, t, h, np.array(self._x), self._u)
        except (RuntimeError, ArithmeticError, ValueError) as exc:
            x, failure = None, str(exc)
        else:
            failure = "" if np.all(np.isfinite(x)) else "the state became non-finite"
        if failure:
            if model.left <= 0:
                failure = f"needs more than {MAX_EVALS} right-hand-side evaluations (take smaller steps)"
            elif model.failure:
                failure = f"integration failed: the right-hand side cannot be evaluated ({model.failure})"
            elif not failure.startswith("plant "):
                failure = f"integration failed: {failure}"
            else:
                failure = failure[len("plant ") :]
            self.error(f"doStep refused: plant {failure} over [{t!r}, {t!r} + {h!r}]")
            return False
        self._x = [float(v) for v in x]
        return True

    def fmu_state(self):
        return {
            "x": list(self._x),
            "x0": list(self._x0),
            "u": self._u,
            "data": dict(self._data),
            "initialized": self._initialized,
            "refused": self._refused,
        }

    def restore_fmu_state(self, state):
        x = [float(v) for v in state["x"]]
        x0 = [float(v) for v in state["x0"]]
        data = {k: float(v) for k, v in state["data"].items()}
        if len(x) != self._n or len(x0) != self._n or set(data) != set(self._data):
            raise ValueError("the state is not this FMU's")
        initialized, refused = state["initialized"], state["refused"]
        if not isinstance(initialized, bool) or not isinstance(refused, str):
            raise ValueError("initialized and refused must be a bool and a str")
        model = self._model
        if initialized and not refused:  # a running instance: its state and data were valid
            if not all(math.isfinite(v) for v in x):
                raise ValueError(f"x = {x!r}: must be finite")
            model = self._make_model(data)
        self._x, self._x0, self._u, self._data, self._model = x, x0, float(state["u"]), data, model
        self._initialized, self._refused = initialized, refused
