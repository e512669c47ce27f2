"""A thin layer over fmpy's ``FMU2Slave``: name-based access and a captured log.

FMI vocabulary stays at this boundary: an :class:`FmuInstance` wraps one FMI 2.0
Co-Simulation instance, maps variable names to value references and types, and keeps every
message the FMU logs (status, category, text), so a caller can report *why* a call failed.
fmpy raises ``FMICallException`` (with the FMI status) when a call returns Discard, Error or
Fatal; this class lets it through.
"""

from __future__ import annotations

import itertools
import shutil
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
    """One instance of an FMI 2.0 CS FMU.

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
    """

    def __init__(
        self,
        path: str | Path,
        instance_name: str,
        *,
        unzip_dir: str | Path | None = None,
        echo: bool = False,
        model_description=None,
    ) -> None:
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import (  # the C allocator fmpy itself hands to FMUs
            FMU2Slave,
            calloc,
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            free,
        )

        self.path = Path(path)
        self.name = instance_name
        md = model_description if model_description is not None else read_model_description(str(self.path))
        self.model_description = md
        if md.coSimulation is None:
            raise ValueError(f"{self.path}: not a Co-Simulation FMU")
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
        self.initialized = False
        self._freed = False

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
        item's name, see :meth:`_enum_value`)."""
        for name, value in values.items():
            var = self.variables.get(name)
            if var is None:
                raise KeyError(f"{self.name}: no variable {name!r}")
            kind = var.type
            if kind == "Real":
                self.slave.setReal([var.valueReference], [float(value)])
            elif kind == "Enumeration":
                self.slave.setInteger([var.valueReference], [self._enum_value(var, value)])
            elif kind == "Integer":
                self.slave.setInteger([var.valueReference], [int(value)])
            elif kind == "Boolean":
                self.slave.setBoolean([var.valueReference], [bool(value)])
            elif kind == "String":
                self.slave.setString([var.valueReference], [str(value)])
            else:  # pragma: no cover - FMI 2.0 has no other types
                raise TypeError(f"{self.name}.{name}: unsupported type {kind}")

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
        """Real values by name (one FMI call)."""
        return self.slave.getReal([self.vr(n) for n in names])

    # ------------------------------------------------------------------ FMU state
    def get_state(self) -> object:
        """fmi2GetFMUstate: a copy of the instance's current state (free it with :meth:`free_state`).

        Returns
        -------
        object
            The FMU's opaque state handle. Raises fmpy's FMICallException on a non-OK status.
        """
        return self.slave.getFMUstate()

    def set_state(self, state: object) -> None:
        """fmi2SetFMUstate: bring the instance back to a state from :meth:`get_state`.

        Parameters
        ----------
        state : object
            A handle :meth:`get_state` returned (and not yet freed). Raises fmpy's
            FMICallException on a non-OK status.
        """
        self.slave.setFMUstate(state)

    def free_state(self, state: object) -> None:
        """fmi2FreeFMUstate: release a state from :meth:`get_state`.

        Parameters
        ----------
        state : object
            A handle :meth:`get_state` returned; it must not be used afterwards.
        """
        self.slave.freeFMUstate(state)

    # ------------------------------------------------------------------ lifecycle
    def initialize(
        self, start_time: float = 0.0, stop_time: float | None = None, start_values: dict | None = None
    ) -> None:
        """setupExperiment, start values, enter/exit initialization mode."""
        self.slave.setupExperiment(startTime=start_time, stopTime=stop_time)
        if start_values:
            self.set(start_values)
        self.slave.enterInitializationMode()
        self.slave.exitInitializationMode()
        self.initialized = True

    def do_step(self, t: float, h: float) -> None:
        """doStep; raises fmpy's FMICallException on Discard/Error/Fatal."""
        self.slave.doStep(currentCommunicationPoint=t, communicationStepSize=h)

    def terminate(self) -> None:
        """fmi2Terminate, if initialised (the instance can then be reset or freed)."""
        if self.initialized:
            self.initialized = False
            self.slave.terminate()

    def reset(self) -> None:
        """fmi2Reset: back to the state after instantiation, the log cleared.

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
