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
* get/set of an unknown value reference or of a variable of another type is logged and
  ignored (reads give a neutral value);
* a garbled serialized FMU state is logged and leaves the state as it was;
* a logged message has its ``%`` escaped (FMI loggers take a printf format string).

Subclasses implement the hooks :meth:`on_setup`, :meth:`on_exit_init`, :meth:`step`,
:meth:`fmu_state` and :meth:`restore_fmu_state`.

This module is bundled into each FMU under a versioned name (``ptac_fmu_base_<hash>``).
"""

from __future__ import annotations

import json
import math

from pythonfmu import Boolean, Fmi2Slave, Integer, Real, String
from pythonfmu.enums import Fmi2Status

__all__ = ["SafeSlave"]

_KINDS = {Real: "Real", Integer: "Integer", Boolean: "Boolean", String: "String"}
_NEUTRAL = {Real: 0.0, Integer: 0, Boolean: False, String: ""}


class SafeSlave(Fmi2Slave):
    """An Fmi2Slave whose FMI entry points never raise (see the module docstring).

    It owns the lifecycle state every FMU here shares: whether the instance is initialised,
    and why it refuses to step (``refuse``); ``doStep`` is refused before initialisation,
    after a refusal, and for a non-finite time or step, before :meth:`step` is called.
    """

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._initialized = False
        self._refused = ""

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

    def settable(self, name: str) -> bool:
        """Whether a parameter of variability fixed may be set now; logs the refusal if not."""
        if self._initialized:
            self.error(f"{name}: parameter (variability fixed) cannot be set after initialization (ignored)")
            return False
        return True

    def _failed(self, where: str, exc: BaseException) -> None:
        self.error(f"{where}: {exc}" if str(exc) else f"{where}: {type(exc).__name__}")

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
        try:
            self.on_setup(start_time, stop_time, tolerance)
        except Exception as exc:  # noqa: BLE001 - nothing may reach pythonfmu
            self._failed("setupExperiment", exc)

    def exit_initialization_mode(self):
        self._initialized = True
        try:
            self.on_exit_init()
        except Exception as exc:  # noqa: BLE001
            self._failed("exitInitializationMode", exc)

    def do_step(self, current_time, step_size):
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
            return bool(self.step(current_time, step_size))
        except Exception as exc:  # noqa: BLE001
            self._failed(f"doStep(t = {current_time!r}, h = {step_size!r})", exc)
            return False

    def terminate(self):
        pass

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
                out.append(var.getter())
            except Exception as exc:  # noqa: BLE001
                self._failed(f"{call}({var.name})", exc)
                out.append(_NEUTRAL[kind])
        return out

    def _set(self, call: str, vrs, values, kind, convert):
        for vr, value in zip(vrs, values, strict=False):
            var = self.vars.get(vr)
            if not isinstance(var, kind):
                what = "no variable" if var is None else f"variable {var.name!r} is not a {_KINDS[kind]}"
                self.error(f"{call}: valueReference {vr}: {what} (ignored)")
                continue
            if var.setter is None:
                self.error(f"{call}: {var.name} is not settable (causality {var.causality.name}) (ignored)")
                continue
            try:
                var.setter(convert(value))
            except Exception as exc:  # noqa: BLE001
                self._failed(f"{call}({var.name} = {value!r})", exc)

    def get_real(self, vrs):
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
        try:
            self.restore_fmu_state(state)
        except Exception as exc:  # noqa: BLE001
            self._failed("setFMUstate (state unchanged)", exc)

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
