"""A thin layer over fmpy's ``FMU2Slave`` and ``FMU3Slave``: name-based access and a captured log.

FMI vocabulary stays at this boundary: an :class:`FmuInstance` wraps one FMI 2.0 or FMI 3.0
Co-Simulation instance (the version read from its model description), maps variable names
to value references and types, and keeps every message the FMU logs (status, category,
text), so a caller can report *why* a call failed. fmpy raises ``FMICallException`` (with the
FMI status) when a call returns Discard, Error or Fatal; this class lets it through.

FMI 3.0: an Enumeration is written with ``fmi3SetInt64``, an Integer (``Int32``) with
``fmi3SetInt32``; the instance is created with ``earlyReturnAllowed`` (``early_return``), and
:meth:`FmuInstance.do_step` reports the point an early return ended at.

The master's hot path: :meth:`FmuInstance.reader` and :meth:`FmuInstance.writer` bind a fixed
list of variables and a value buffer (a ctypes ``double`` array, e.g. a view of the master's
value vector) to one FMI call that needs no argument — ``fmi2GetReal``/``fmi3GetFloat64`` into
the buffer, ``fmi2SetReal``/``fmi3SetFloat64`` from it — so a communication step makes no
value-reference lists, no ctypes arrays and no result lists; :meth:`FmuInstance.do_step`
reuses its arguments the same way. The calls are fmpy's own (``FMU2Slave.fmi2GetReal`` ...),
which raise ``FMICallException`` on a Discard, an Error or a Fatal status.
"""

from __future__ import annotations

import ctypes
import functools
import itertools
import shutil
from collections.abc import Callable, Sequence
from ctypes import byref
from dataclasses import dataclass
from pathlib import Path

__all__ = ["FmuInstance", "LogRecord", "STATUS_NAMES"]

STATUS_NAMES = ("OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING")

# fmpy's logger proxy (which formats the printf-style message) keeps ONE logger per process:
# each addLoggerProxy call replaces it. So every instance registers the same dispatcher, and
# the dispatcher routes a message by its componentEnvironment, a key unique to the instance.
_HANDLERS: dict[int, object] = {}
_KEYS = itertools.count(1)
_DISPATCH: list = []  # [the ctypes logger callback], created once and kept alive


def _dispatcher():
    if not _DISPATCH:
        from fmpy.fmi2 import fmi2CallbackLoggerTYPE

        def dispatch(env, name, status, category, message):
            handler = _HANDLERS.get(env or 0)
            if handler is not None:
                handler(name, status, category, message)

        _DISPATCH.append(fmi2CallbackLoggerTYPE(dispatch))
    return _DISPATCH[0]


@dataclass(frozen=True)
class LogRecord:
    """One message logged by an FMU."""

    instance: str
    status: int
    category: str
    message: str

    def __str__(self) -> str:
        return f"[{STATUS_NAMES[self.status]}] {self.instance}: {self.message}"


class FmuInstance:
    """One instance of an FMI 2.0 or FMI 3.0 CS FMU.

    Parameters
    ----------
    path : str or Path
        The ``.fmu`` file.
    instance_name : str
    unzip_dir : Path, optional
        An already extracted copy (shared between instances); extracted (and removed on
        :meth:`free`) otherwise.
    echo : bool
        Also print each log message as it arrives.
    model_description : fmpy ModelDescription, optional
        The FMU's description, already read (read from ``path`` otherwise).
    early_return : bool
        FMI 3.0: instantiate with ``earlyReturnAllowed`` (the FMU may end a doStep before the
        requested point, :meth:`do_step`); ignored for FMI 2.0.

    Attributes
    ----------
    fmi_version : int
        2 or 3, from the model description.
    """

    def __init__(
        self,
        path: str | Path,
        instance_name: str,
        *,
        unzip_dir: str | Path | None = None,
        echo: bool = False,
        model_description=None,
        early_return: bool = True,
    ) -> None:
        from fmpy import extract, read_model_description

        self.path = Path(path)
        self.name = instance_name
        md = model_description if model_description is not None else read_model_description(str(self.path))
        self.model_description = md
        if md.coSimulation is None:
            raise ValueError(f"{self.path}: not a Co-Simulation FMU")
        self.fmi_version = 3 if str(md.fmiVersion).startswith("3.") else 2
        self.early_return = bool(early_return) and self.fmi_version == 3
        self._own_unzip = unzip_dir is None
        self.unzip_dir = Path(extract(str(self.path)) if unzip_dir is None else unzip_dir)
        self.variables = {v.name: v for v in md.modelVariables}
        self.log: list[LogRecord] = []
        self._echo = echo

        def logger(name, status, category, message):
            rec = LogRecord(
                name.decode("utf-8", "replace") if name else self.name,
                int(status),
                category.decode("utf-8", "replace") if category else "",
                message.decode("utf-8", "replace") if message else "",
            )
            self.log.append(rec)
            if self._echo:
                print(rec)

        self._times = (0.0, None)  # FMI 3.0: setup_experiment's times, for enterInitializationMode
        if self.fmi_version == 3:
            self._instantiate3(md, instance_name, logger)
        else:
            self._instantiate2(md, instance_name, logger)
        self.initialized = False
        self._freed = False
        self._bind_do_step()

    def _instantiate2(self, md, instance_name: str, logger) -> None:
        from fmpy.fmi2 import (  # the C allocator fmpy itself hands to FMUs
            FMU2Slave,
            calloc,
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            free,
        )

        self._key = next(_KEYS)
        _HANDLERS[self._key] = logger
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = _dispatcher()
        callbacks.componentEnvironment = self._key
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        try:
            from fmpy.logging import addLoggerProxy

            addLoggerProxy(byref(callbacks))
        except Exception:  # noqa: BLE001 - without the proxy, messages arrive unformatted
            pass
        self._callbacks = callbacks
        self.slave = FMU2Slave(
            guid=md.guid,
            unzipDirectory=str(self.unzip_dir),
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=instance_name,
        )
        self.slave.instantiate(callbacks=callbacks, loggingOn=True)

    def _instantiate3(self, md, instance_name: str, logger) -> None:
        from fmpy.fmi3 import FMU3Slave

        self._key = next(_KEYS)  # unused by FMI 3.0 (its logger is per instance), kept for free()

        def log_message(env, status, category, message):
            logger(None, status, category, message)

        self.slave = FMU3Slave(
            guid=md.guid,
            unzipDirectory=str(self.unzip_dir),
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=instance_name,
        )
        self.slave.instantiate(loggingOn=True, earlyReturnAllowed=self.early_return, logMessage=log_message)

    # ------------------------------------------------------------------ variables
    def vr(self, name: str) -> int:
        """The value reference of a variable (KeyError naming the FMU if unknown)."""
        try:
            return self.variables[name].valueReference
        except KeyError:
            raise KeyError(f"{self.name}: no variable {name!r}") from None

    def names(self, causality: str | None = None) -> list[str]:
        """Variable names, optionally only those of one causality (input, output, parameter)."""
        return [v.name for v in self.variables.values() if causality is None or v.causality == causality]

    def set(self, values: dict) -> None:
        """Set variables by name, each with the setter of its type (an Enumeration by its
        item's name, see :meth:`_enum_value`): one FMI call per setter, the values checked and
        converted before any call is made.

        Raises
        ------
        KeyError
            An unknown variable (naming the FMU).
        TypeError, ValueError
            A type the FMU wrappers do not have, a value that is no item of an Enumeration.
        """
        calls: dict[Callable, tuple[list, list]] = {}
        for name, value in values.items():
            var = self.variables.get(name)
            if var is None:
                raise KeyError(f"{self.name}: no variable {name!r}")
            setter, converted = self._setter(var, value)
            vrs, vals = calls.setdefault(setter, ([], []))
            vrs.append(var.valueReference)
            vals.append(converted)
        for setter, (vrs, vals) in calls.items():
            setter(vrs, vals)

    def _setter(self, var, value) -> tuple[Callable, object]:
        """The slave's setter of a variable's type and the value converted for it."""
        kind, s, v2 = var.type, self.slave, self.fmi_version == 2
        if kind in ("Real", "Float64"):
            return (s.setReal if v2 else s.setFloat64), float(value)
        if kind == "Enumeration":
            return (s.setInteger if v2 else s.setInt64), self._enum_value(var, value)
        if kind in ("Integer", "Int32"):
            return (s.setInteger if v2 else s.setInt32), int(value)
        if kind == "Boolean":
            return s.setBoolean, bool(value)
        if kind == "String":
            return s.setString, str(value)
        # the native and pythonfmu FMUs have no other types
        raise TypeError(f"{self.name}.{var.name}: unsupported type {kind}")

    def _enum_value(self, var, value) -> int:
        """The value of an Enumeration variable's item: ``value`` is the item's name (as the
        pythonfmu FMUs take it, e.g. ``mode="prescribed"``) or its integer value.

        Raises
        ------
        ValueError
            If ``value`` names no item (or is no item's value), naming the variable, the value
            and the items.
        """
        items = list(var.declaredType.items) if var.declaredType is not None else []
        for item in items:
            if isinstance(value, str) and item.name == value:
                return int(item.value)
            if not isinstance(value, str | bool) and isinstance(value, int) and int(item.value) == value:
                return value
        listed = ", ".join(f"{item.name} = {item.value}" for item in items)
        type_name = var.declaredType.name if var.declaredType is not None else "its type"
        raise ValueError(f"{self.name}.{var.name} = {value!r}: not an item of {type_name} ({listed})")

    def get_real(self, names: list[str]) -> list[float]:
        """Real (Float64) values by name (one FMI call)."""
        vrs = [self.vr(n) for n in names]
        return self.slave.getReal(vrs) if self.fmi_version == 2 else self.slave.getFloat64(vrs)

    # ------------------------------------------------------------------ bound calls (the master's hot path)
    def _vr_array(self, names: Sequence[str]):
        return (ctypes.c_uint32 * len(names))(*(self.vr(n) for n in names))

    def reader(self, names: Sequence[str], buffer) -> Callable[[], object]:
        """One FMI call, bound: read the Real (Float64) variables ``names`` into ``buffer``.

        Parameters
        ----------
        names : sequence of str
            Real (FMI 3.0: Float64) variables.
        buffer : ctypes array of c_double
            At least ``len(names)`` values long; the call writes ``names[i]``'s value at ``i``.

        Returns
        -------
        callable
            ``read()``: fmi2GetReal / fmi3GetFloat64 of all of them (fmpy's
            ``FMICallException`` on a non-OK status).

        Raises
        ------
        KeyError
            An unknown variable (naming the FMU).
        TypeError
            A variable that is not Real, or a buffer shorter than ``names``.
        """
        names = list(names)
        self._check_real(names, buffer, "read")
        vrs, n, s = self._vr_array(names), len(names), self.slave
        if self.fmi_version == 2:
            return functools.partial(s.fmi2GetReal, s.component, vrs, n, buffer)
        return functools.partial(s.fmi3GetFloat64, s.component, vrs, n, buffer, n)

    def writer(self, names: Sequence[str], buffer) -> Callable[[], None]:
        """One FMI call, bound: set the variables ``names`` from ``buffer``.

        The Real (Float64) ones are set with one fmi2SetReal / fmi3SetFloat64; a variable of
        another type (an Integer, Boolean or Enumeration input fed by a Real output) with its
        own setter, as :meth:`set` does.

        Parameters
        ----------
        names : sequence of str
        buffer : ctypes array of c_double
            ``names[i]``'s value at ``i``, read when the returned function is called.

        Returns
        -------
        callable
            ``write()`` (fmpy's ``FMICallException`` on a non-OK status).

        Raises
        ------
        KeyError
            An unknown variable (naming the FMU).
        TypeError
            A buffer shorter than ``names``.
        """
        names = list(names)
        for name in names:
            self.vr(name)
        if len(buffer) < len(names):
            raise TypeError(f"{self.name}: a buffer of {len(buffer)} values for {len(names)} variables")
        if all(self.variables[n].type in ("Real", "Float64") for n in names):
            vrs, n, s = self._vr_array(names), len(names), self.slave
            if self.fmi_version == 2:
                return functools.partial(s.fmi2SetReal, s.component, vrs, n, buffer)
            return functools.partial(s.fmi3SetFloat64, s.component, vrs, n, buffer, n)
        indexed = list(enumerate(names))
        return lambda: self.set({name: buffer[i] for i, name in indexed})

    def _check_real(self, names: list[str], buffer, what: str) -> None:
        for name in names:
            if self.variables.get(name) is None:
                raise KeyError(f"{self.name}: no variable {name!r}")
            if self.variables[name].type not in ("Real", "Float64"):
                raise TypeError(f"{self.name}.{name}: cannot {what} a {self.variables[name].type} as Real")
        if len(buffer) < len(names):
            raise TypeError(f"{self.name}: a buffer of {len(buffer)} values for {len(names)} variables")

    # ------------------------------------------------------------------ FMU state
    def get_state(self) -> object:
        """fmi2GetFMUstate: a copy of the instance's current state (free it with :meth:`free_state`).

        Returns
        -------
        object
            The FMU's opaque state handle. Raises fmpy's FMICallException on a non-OK status.
        """
        return self.slave.getFMUstate() if self.fmi_version == 2 else self.slave.getFMUState()

    def set_state(self, state: object) -> None:
        """fmi2SetFMUstate: bring the instance back to a state from :meth:`get_state`.

        Parameters
        ----------
        state : object
            A handle :meth:`get_state` returned (and not yet freed). Raises fmpy's
            FMICallException on a non-OK status.
        """
        if self.fmi_version == 2:
            self.slave.setFMUstate(state)
        else:
            self.slave.setFMUState(state)

    def free_state(self, state: object) -> None:
        """fmi2FreeFMUstate: release a state from :meth:`get_state`.

        Parameters
        ----------
        state : object
            A handle :meth:`get_state` returned; it must not be used afterwards.
        """
        if self.fmi_version == 2:
            self.slave.freeFMUstate(state)
        else:
            self.slave.freeFMUState(state)

    # ------------------------------------------------------------------ lifecycle
    def setup_experiment(self, start_time: float = 0.0, stop_time: float | None = None) -> None:
        """fmi2SetupExperiment; for FMI 3.0 the times are kept for :meth:`enter_initialization_mode`
        (fmi3EnterInitializationMode takes them)."""
        if self.fmi_version == 2:
            self.slave.setupExperiment(startTime=start_time, stopTime=stop_time)
        else:
            self._times = (float(start_time), stop_time)

    def enter_initialization_mode(self) -> None:
        """fmi2EnterInitializationMode, or fmi3EnterInitializationMode with the experiment's times."""
        if self.fmi_version == 2:
            self.slave.enterInitializationMode()
        else:
            self.slave.enterInitializationMode(startTime=self._times[0], stopTime=self._times[1])

    def exit_initialization_mode(self) -> None:
        """fmi2/fmi3ExitInitializationMode."""
        self.slave.exitInitializationMode()

    def initialize(
        self, start_time: float = 0.0, stop_time: float | None = None, start_values: dict | None = None
    ) -> None:
        """setupExperiment, start values, enter/exit initialization mode."""
        self.setup_experiment(start_time, stop_time)
        if start_values:
            self.set(start_values)
        self.enter_initialization_mode()
        self.exit_initialization_mode()
        self.initialized = True

    def _bind_do_step(self) -> None:
        """Bind fmi2DoStep / fmi3DoStep to this instance, with fmi3DoStep's outputs allocated once."""
        s = self.slave
        if self.fmi_version == 2:
            self._do_step = functools.partial(s.fmi2DoStep, s.component)
            return
        from fmpy.fmi3 import fmi3Boolean, fmi3Float64

        self._early_flag, self._last_time = fmi3Boolean(), fmi3Float64()
        self._do_step = functools.partial(s.fmi3DoStep, s.component)
        self._step_outputs = (
            ctypes.pointer(fmi3Boolean()),  # eventHandlingNeeded
            ctypes.pointer(fmi3Boolean()),  # terminateSimulation
            ctypes.pointer(self._early_flag),  # earlyReturn
            ctypes.pointer(self._last_time),  # lastSuccessfulTime
        )

    def do_step(self, t: float, h: float) -> float | None:
        """doStep from t over h; raises fmpy's FMICallException on Discard/Error/Fatal.

        Returns
        -------
        float or None
            None when the whole step was taken; for an FMI 3.0 FMU that returned early
            (``earlyReturn``), the point it reached (``lastSuccessfulTime``, < t + h).
        """
        if self.fmi_version == 2:
            self._do_step(t, h, 1)  # noSetFMUStatePriorToCurrentPoint = fmi2True, as fmpy's doStep
            return None
        self._early_flag.value = False  # as fmpy's doStep, which passes fresh (zero) outputs
        self._do_step(t, h, True, *self._step_outputs)
        return float(self._last_time.value) if self._early_flag.value else None

    def terminate(self) -> None:
        """fmi2/fmi3Terminate, if initialised (the instance can then be reset or freed)."""
        if self.initialized:
            self.initialized = False
            self.slave.terminate()

    def reset(self) -> None:
        """fmi2/fmi3Reset: back to the state after instantiation, the log cleared.

        Start values must be set again: a pythonfmu FMU re-creates its Python object, with the
        defaults it was built with. Raises fmpy's FMICallException on a non-OK status.
        """
        self.log.clear()
        self.initialized = False
        self.slave.reset()

    def free(self) -> None:
        """terminate (if initialised) and free the instance; remove its extracted copy if owned."""
        if self._freed:
            return
        self._freed = True
        try:
            if self.initialized:
                try:
                    self.slave.terminate()
                except Exception:  # noqa: BLE001 - freeing must go on after a failed terminate
                    pass
            self.slave.freeInstance()
        finally:
            _HANDLERS.pop(self._key, None)
            if self._own_unzip:
                shutil.rmtree(self.unzip_dir, ignore_errors=True)

    def __enter__(self) -> FmuInstance:
        return self

    def __exit__(self, *exc) -> None:
        self.free()
