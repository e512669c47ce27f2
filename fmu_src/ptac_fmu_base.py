"""Base class of the ptac-cosim FMUs: no Python exception ever reaches pythonfmu.

pythonfmu (0.7) turns an exception raised inside any FMI call into fmi2Fatal — it has no
path to fmi2Error — and its handler releases the instance's Python objects without clearing
the pointers, which the destructor releases again at fmi2FreeInstance (see
``PySlaveInstance::handle_py_exception`` / ``cleanPyObject``). A few such failures corrupt
the embedded interpreter: later instantiations call freed objects. So these FMUs never raise:

* every FMI entry point is wrapped; a failure is logged with status Error (naming the call,
  the variable and the rule) and the call returns normally;
* ``doStep`` reports a refusal with Discard (``do_step`` returns False), the clean protocol
  pythonfmu offers for "I cannot go on";
* a call in the wrong state of the FMI 2.0 state machine (setupExperiment or
  enterInitializationMode once initialization began, exitInitializationMode outside
  initialization mode — e.g. twice —, terminate before initialization, doStep or a set after
  terminate) is logged as an Error and ignored, so it changes nothing (pythonfmu returns OK
  from every call but doStep: it has no path to fmi2Error);
* get/set of an unknown value reference or of a variable of another type is logged and
  ignored (reads give a neutral value);
* every value read is converted to its FMI type before it reaches pythonfmu (whose C code
  crashes on a value of another type, e.g. a number for a String), and an output is never
  handed back non-finite: such a read is logged and gives the neutral value;
* a garbled serialized FMU state, or one whose values do not have the types of the
  variables, is logged and leaves the state as it was;
* a logged message has its ``%`` escaped (FMI loggers take a printf format string);
* a Python warning raised in doStep, getReal or exitInitializationMode (e.g. scipy's
  ``UserWarning: dop853: step size becomes too small``) is logged with status Warning
  (``<Category>: <message> (in <call>; logged once)``), each distinct one once per instance,
  never printed on the importer's stderr.

Subclasses implement the hooks :meth:`on_setup`, :meth:`on_exit_init`, :meth:`step`,
:meth:`fmu_state` and :meth:`restore_fmu_state`.

This module is bundled into each FMU under a versioned name (``ptac_fmu_base_<hash>``).
"""

from __future__ import annotations

import json
import math
import numbers
import warnings

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Integer, Real, String
from pythonfmu.enums import Fmi2Status

__all__ = ["SafeSlave"]

_KINDS = {Real: "Real", Integer: "Integer", Boolean: "Boolean", String: "String"}
_NEUTRAL = {Real: 0.0, Integer: 0, Boolean: False, String: ""}
#: Where a call is refused, by lifecycle state (for the messages).
_WHERE = {
    "instantiated": "before initialization",
    "init": "in initialization mode",
    "stepping": "after initialization",
    "terminated": "after terminate",
}


def _describe(exc: BaseException) -> str:
    """``Type: message`` of an exception (or just its type)."""
    return f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__


def _as_kind(kind, value):
    """``value`` as a Python value of FMI type ``kind``; TypeError if it is not one.

    pythonfmu's C code reads a Real with ``PyFloat_AsDouble``, an Integer with
    ``PyLong_AsLong`` and a String with ``PyUnicode_AsEncodedString``: a value of another
    type leaves a Python error pending or a NULL pointer behind (a crash), so nothing but
    these types may reach it.
    """
    if kind is Real:
        if isinstance(value, numbers.Real) and not isinstance(value, bool):
            return float(value)
    elif kind is Integer:
        if isinstance(value, numbers.Integral) and not isinstance(value, bool) and -(2**31) <= value < 2**31:
            return int(value)
    elif kind is Boolean:
        if isinstance(value, numbers.Integral):
            return bool(value)
    elif isinstance(value, str):
        return value
    raise TypeError(f"value {value!r} is not a{'n' if kind is Integer else ''} {_KINDS[kind]}")


class _Captured:
    """The context of :meth:`SafeSlave._captured` (a class: a third cheaper than a generator-based one).

    ``warnings.catch_warnings(record=True)`` with the filter ``"always"`` around the block; on
    leaving it, each recorded warning whose text was not logged before is logged once.
    """

    __slots__ = ("_slave", "_where", "_args", "_cm", "_caught")

    def __init__(self, slave: SafeSlave, where: str, args: tuple) -> None:
        self._slave, self._where, self._args = slave, where, args

    def __enter__(self) -> None:
        self._cm = warnings.catch_warnings(record=True)
        self._caught = self._cm.__enter__()
        warnings.simplefilter("always")

    def __exit__(self, *exc) -> bool:
        self._cm.__exit__(*exc)
        slave = self._slave
        for w in self._caught:
            text = f"{w.category.__name__}: {w.message}"
            if text not in slave._warned:
                slave._warned.add(text)
                slave.warning(f"{text} (in {self._where.format(*self._args)}; logged once)")
        return False


class SafeSlave(Fmi2Slave):
    """An Fmi2Slave whose FMI entry points never raise (see the module docstring).

    It owns the lifecycle state every FMU here shares: the FMI state (``lifecycle``:
    instantiated, init, stepping or terminated; ``_initialized`` once initialization ended)
    and why it refuses to step (``refuse``); ``doStep`` is refused outside the step mode,
    after a refusal, and for a non-finite time or step, before :meth:`step` is called.
    """

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._initialized = False
        self._in_init = False
        self._terminated = False
        self._refused = ""
        self._warned: set[str] = set()  # the texts of the Python warnings logged (once each)

    @property
    def lifecycle(self) -> str:
        """The FMI state: ``instantiated``, ``init``, ``stepping`` or ``terminated``."""
        if self._terminated:
            return "terminated"
        if self._initialized:
            return "stepping"
        return "init" if self._in_init else "instantiated"

    def allowed(self, call: str, *states: str) -> bool:
        """Whether ``call`` may run in the current state; logs the refusal (ignored) if not."""
        state = self.lifecycle
        if state in states:
            return True
        self.error(f"{call}: not allowed {_WHERE[state]} (ignored)")
        return False

    def refuse(self, reason: str) -> None:
        """Refuse every later doStep with this reason (logged now, as an Error)."""
        self._refused = reason
        self.error(reason)

    def log(self, msg, status=Fmi2Status.ok, category=None, debug=None):
        """Queue a message for the FMI logger, its ``%`` escaped as ``%%``.

        FMI 2.0 makes the logger's message a printf format string, and pythonfmu passes the
        text as that format: an unescaped ``%s`` in a message (e.g. in a user's string
        parameter) makes the importer's formatter read missing arguments — a crash.
        """
        super().log(str(msg).replace("%", "%%"), status, category, debug)

    def error(self, message: str) -> None:
        """Log a message with status Error."""
        self.log(message, Fmi2Status.error)

    def warning(self, message: str) -> None:
        """Log a message with status Warning."""
        self.log(message, Fmi2Status.warning)

    def _captured(self, where: str, *args) -> _Captured:
        """Python warnings raised in the block go to the FMU log (status Warning), never to the
        importer's stderr: each distinct one once per instance, with where it first arose
        (``where.format(*args)``, formatted only then)."""
        return _Captured(self, where, args)

    def settable(self, name: str) -> bool:
        """Whether a parameter of variability fixed may be set now; logs the refusal if not."""
        if self._initialized:
            self.error(f"{name}: parameter (variability fixed) cannot be set after initialization (ignored)")
            return False
        return True

    def _failed(self, where: str, exc: BaseException) -> None:
        self.error(f"{where}: {exc}" if str(exc) else f"{where}: {type(exc).__name__}")

    def _quiet(self, fn):
        """Call ``fn()`` with every message it logs dropped; (result, exception or None)."""
        queue = self.log_queue
        mark = len(queue)
        try:
            return fn(), None
        except Exception as exc:  # noqa: BLE001
            return None, exc
        finally:
            del queue[mark:]

    # ------------------------------------------------------------------ hooks
    def on_setup(self, start_time: float, stop_time: float | None, tolerance: float | None) -> None:
        """setupExperiment."""

    def on_exit_init(self) -> None:
        """exitInitializationMode: validate parameters, initialise the state."""

    def step(self, current_time: float, step_size: float) -> bool:
        """doStep, once the common checks passed: advance; return False to refuse (Discard)."""
        return True

    def fmu_state(self) -> dict:
        """Everything needed to restore the instance (JSON-serialisable)."""
        return {}

    def restore_fmu_state(self, state: dict) -> None:
        """Restore what :meth:`fmu_state` returned."""

    # ------------------------------------------------------------------ FMI entry points
    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        if not self.allowed("setupExperiment", "instantiated"):
            return
        for name, value, ok in (
            ("startTime", start_time, math.isfinite(start_time)),
            ("stopTime", stop_time, stop_time is None or stop_time >= start_time),
            ("tolerance", tolerance, tolerance is None or (math.isfinite(tolerance) and tolerance > 0)),
        ):
            if not ok:
                rule = {"startTime": "must be finite", "stopTime": "must be >= startTime"}.get(name, "must be > 0")
                self.error(f"setupExperiment: {name} = {value!r}: {rule} (ignored)")
                return
        try:
            self.on_setup(start_time, stop_time, tolerance)
        except Exception as exc:  # noqa: BLE001 - nothing may reach pythonfmu
            self._failed("setupExperiment", exc)

    def enter_initialization_mode(self):
        if self.allowed("enterInitializationMode", "instantiated"):
            self._in_init = True

    def exit_initialization_mode(self):
        if not self.allowed("exitInitializationMode", "init"):
            return
        self._in_init = False
        self._initialized = True
        try:
            with self._captured("exitInitializationMode"):
                self.on_exit_init()
        except Exception as exc:  # noqa: BLE001 - the instance cannot run: refuse every doStep
            self.refuse(f"invalid parameter: exitInitializationMode failed: {_describe(exc)}")

    def do_step(self, current_time, step_size):
        if self._terminated:
            self.error("doStep: not allowed after terminate")
            return False
        if not self._initialized:
            self.error("doStep before initialization (call exitInitializationMode first)")
            return False
        if self._refused:
            self.error(f"doStep refused: {self._refused}")
            return False
        if not (math.isfinite(current_time) and math.isfinite(step_size) and step_size >= 0):
            self.error(f"doStep(t = {current_time!r}, h = {step_size!r}): t and h must be finite, h >= 0")
            return False
        try:
            with self._captured("doStep at t = {!r}", current_time):
                return bool(self.step(current_time, step_size))
        except ArithmeticError as exc:  # an overflow in Python floats: what numpy would make inf
            span = f"[{current_time!r}, +{step_size!r}]"
            self.error(f"doStep refused: the step became non-finite over {span} ({_describe(exc)})")
            return False
        except Exception as exc:  # noqa: BLE001
            self._failed(f"doStep(t = {current_time!r}, h = {step_size!r})", exc)
            return False

    def terminate(self):
        if self.allowed("terminate", "stepping"):
            self._terminated = True

    def _get(self, call: str, vrs, kind):
        out = []
        for vr in vrs:
            var = self.vars.get(vr)
            if not isinstance(var, kind):
                what = "no variable" if var is None else f"variable {var.name!r} is not a {_KINDS[kind]}"
                self.error(f"{call}: valueReference {vr}: {what}")
                out.append(_NEUTRAL[kind])
                continue
            try:
                value = var.getter()
            except ArithmeticError as exc:  # an overflow in Python floats: what numpy would make inf
                neutral = _NEUTRAL[kind]
                self.error(f"{call}({var.name}) = {_describe(exc)}: non-finite value refused (reads {neutral!r})")
                out.append(neutral)
                continue
            except Exception as exc:  # noqa: BLE001
                self._failed(f"{call}({var.name})", exc)
                out.append(_NEUTRAL[kind])
                continue
            try:
                value = _as_kind(kind, value)
            except TypeError as exc:
                self.error(f"{call}({var.name}): {exc} (reads {_NEUTRAL[kind]!r})")
                out.append(_NEUTRAL[kind])
                continue
            if kind is Real and var.causality == Fmi2Causality.output and not math.isfinite(value):
                self.error(f"{call}({var.name}) = {value!r}: non-finite value refused (reads 0)")
                value = 0.0
            out.append(value)
        return out

    def _set(self, call: str, vrs, values, kind, convert):
        for vr, value in zip(vrs, values, strict=False):
            var = self.vars.get(vr)
            if not isinstance(var, kind):
                what = "no variable" if var is None else f"variable {var.name!r} is not a {_KINDS[kind]}"
                self.error(f"{call}: valueReference {vr}: {what} (ignored)")
                continue
            if self._terminated:
                self.error(f"{call}({var.name}): not allowed after terminate (ignored)")
                continue
            if var.setter is None:
                self.error(f"{call}: {var.name} is not settable (causality {var.causality.name}) (ignored)")
                continue
            try:
                var.setter(convert(value))
            except Exception as exc:  # noqa: BLE001
                self._failed(f"{call}({var.name} = {value!r})", exc)

    def get_real(self, vrs):
        with self._captured("getReal"):  # outputs may be computed on read (the controller's u)
            return self._get("getReal", vrs, Real)

    def get_integer(self, vrs):
        return self._get("getInteger", vrs, Integer)

    def get_boolean(self, vrs):
        return self._get("getBoolean", vrs, Boolean)

    def get_string(self, vrs):
        return self._get("getString", vrs, String)

    def set_real(self, vrs, values):
        self._set("setReal", vrs, values, Real, float)

    def set_integer(self, vrs, values):
        self._set("setInteger", vrs, values, Integer, int)

    def set_boolean(self, vrs, values):
        self._set("setBoolean", vrs, values, Boolean, bool)

    def set_string(self, vrs, values):
        self._set("setString", vrs, values, String, str)

    # ------------------------------------------------------------------ FMU state
    def _get_fmu_state(self):
        try:
            return self.fmu_state()
        except Exception as exc:  # noqa: BLE001
            self._failed("getFMUstate", exc)
            return {}

    def _set_fmu_state(self, state):
        if not isinstance(state, dict) or not state:
            self.error("setFMUstate: not a state of this FMU (ignored)")
            return
        for key, kind in (("initialized", bool), ("refused", str)):  # the lifecycle a state carries
            if key in state and not isinstance(state[key], kind):
                self.error(f"setFMUstate: not a state of this FMU ({key} = {state[key]!r}) (state unchanged)")
                return
        before, exc = self._quiet(self.fmu_state)
        if exc is not None:
            self._failed("getFMUstate", exc)
            return
        try:
            self.restore_fmu_state(state)
        except Exception as exc:  # noqa: BLE001
            self._roll_back(before)
            self.error(f"setFMUstate: not a state of this FMU ({_describe(exc)}) (state unchanged)")
            return
        bad = self._mistyped()
        if bad:
            self._roll_back(before)
            self.error(f"setFMUstate: not a state of this FMU ({bad}) (state unchanged)")
        elif self._initialized:
            self._in_init = False

    def _mistyped(self) -> str:
        """The first parameter or input whose value is not of its FMI type ("" if none)."""
        for var in self.vars.values():
            if var.causality not in (Fmi2Causality.parameter, Fmi2Causality.input):
                continue
            value, exc = self._quiet(var.getter)
            if exc is None:
                try:
                    _as_kind(type(var), value)
                    continue
                except TypeError as err:
                    exc = err
            return f"{var.name}: {exc}"
        return ""

    def _roll_back(self, state: dict) -> None:
        _, exc = self._quiet(lambda: self.restore_fmu_state(state))
        if exc is not None:  # only if the parameters no longer build the law (a refused instance never rebuilds)
            self._failed("setFMUstate (rolling back)", exc)

    @staticmethod
    def _fmu_state_to_bytes(state):
        try:
            return json.dumps(state).encode("utf-8")
        except Exception:  # noqa: BLE001
            return b"{}"

    @staticmethod
    def _fmu_state_from_bytes(state):
        try:
            value = json.loads(bytes(state).decode("utf-8"))
        except Exception:  # noqa: BLE001
            return {}
        return value if isinstance(value, dict) else {}
