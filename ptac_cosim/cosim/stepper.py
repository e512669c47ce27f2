"""The stepping interface the master hands a schedule: step, exchange, save and restore.

A :class:`Stepper` holds the FMU instances of one run in the master's Gauss–Seidel order.
A schedule's :meth:`~ptac_cosim.cosim.schedules.StepSchedule.advance` takes the communication step
through it (the way scipy's ``OdeSolver.step`` owns its step while the driver only loops):
:meth:`Stepper.step` steps every instance, :meth:`Stepper.exchange` passes outputs to inputs
and reads them back, :meth:`Stepper.save`/:meth:`Stepper.restore`/:meth:`Stepper.free` save
and roll back every FMU's state (fmi2Get/Set/FreeFMUstate, through
:class:`~ptac_cosim.fmus.fmi.FmuInstance`).

Early return (FMI 3.0): an instance that may end a doStep before the requested point (an FMI
3.0 FMU instantiated with ``earlyReturnAllowed``) is stepped first; if it returns early at
``lastSuccessfulTime`` < t_next, every other instance is stepped to that point instead, and
:meth:`Stepper.step` returns it: the schedule's grid continues from there
(:meth:`~ptac_cosim.cosim.schedule_base.StepSchedule.advance`). Two instances that return early at
different points in one step end the run with a failure (their states could only be matched
by a rollback).

Every FMI call is guarded (:func:`guarded_call`): a Discard, an Error or Fatal status, or an
Error the FMU logged during a call that returned OK, raises :class:`RunStopped` carrying the
:class:`~ptac_cosim.cosim.master_types.Failure`; the master ends the run with it.

The hot path: the exchange is resolved once per system into an :class:`ExchangePlan` — which
instance is read and set, in which order, and where every value goes in one value vector —
and bound once per run to the instances' :meth:`~ptac_cosim.fmus.fmi.FmuInstance.reader` and
:meth:`~ptac_cosim.fmus.fmi.FmuInstance.writer` (one FMI call each, into and out of ctypes views
of that vector). :meth:`Stepper.refresh` runs it and leaves the values in :attr:`Stepper.values`
(nothing is allocated per step); :meth:`Stepper.exchange` returns them as a dict, for a
schedule that compares two exchanges. An instance whose outputs do not depend on the inputs
just set (its model description's ``ModelStructure`` says so) is not read again after they
are set — for the plants, whose outputs are their states, that saves a ``getReal`` a step.
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..config.errors import ConfigurationError
from ..fmus.fmi import FmuInstance, LogRecord
from .master_types import Connection, Failure

__all__ = ["ExchangePlan", "RunStopped", "SavedState", "Stepper", "guarded_call"]


class RunStopped(Exception):
    """The run stops here: raised by the stepping interface (and a schedule), caught by the master.

    Parameters
    ----------
    failure : Failure
        Where and why (``failure.kind`` is ``"discard"`` for a clean stop on a Discard).
    """

    def __init__(self, failure: Failure) -> None:
        super().__init__(str(failure))
        self.failure = failure


_GUARDED: list[tuple[type[BaseException], ...]] = []  # [(FMICallException, KeyError, TypeError, ValueError)]


def _guarded() -> tuple[type[BaseException], ...]:
    """The exceptions a guarded call turns into a :class:`RunStopped` (fmpy imported once, late)."""
    if not _GUARDED:
        from fmpy.fmi1 import FMICallException

        _GUARDED.append((FMICallException, KeyError, TypeError, ValueError))
    return _GUARDED[0]


def _stopped(inst: FmuInstance, call: str, t: float, exc: BaseException, before: int) -> RunStopped:
    """The stop for an exception of a guarded call (``before``: the log's length before it)."""
    if not isinstance(exc, _guarded()[0]):  # KeyError, TypeError, ValueError: the call could not be made
        return RunStopped(Failure("error", inst.name, call, t, str(exc)))
    logged = [r for r in inst.log[before:] if r.status >= 2]
    reason = logged[-1].message if logged else f"status {exc.status}"
    return RunStopped(Failure("discard" if exc.status == 2 else "error", inst.name, call, t, reason))


def _check_log(inst: FmuInstance, call: str, t: float, before: int) -> None:
    """Raise :class:`RunStopped` if the FMU logged an Error since ``before`` (a call that
    returned OK: how a pythonfmu FMU has to report one)."""
    errors: list[LogRecord] = [r for r in inst.log[before:] if r.status >= 3]
    if errors:
        raise RunStopped(Failure("error", inst.name, call, t, errors[0].message))


def guarded_call(inst: FmuInstance, call: str, t: float, fn: Callable[[FmuInstance], Any]) -> Any:
    """Run one FMI call; a non-OK status or a logged Error stops the run.

    Parameters
    ----------
    inst : FmuInstance
    call : str
        The call's name, for the failure (``doStep``, ``getReal``, ...).
    t : float
        The time the failure is reported at.
    fn : callable
        ``fn(inst)`` makes the call.

    Returns
    -------
    object
        What ``fn`` returned.

    Raises
    ------
    RunStopped
        On a Discard (kind ``"discard"``), an Error or Fatal status, a logged Error, or a
        KeyError/TypeError/ValueError from the call (kind ``"error"``).
    """
    before = len(inst.log)
    try:
        result = fn(inst)
    except _guarded() as exc:
        raise _stopped(inst, call, t, exc, before) from None
    if len(inst.log) != before:
        _check_log(inst, call, t, before)
    return result


class ExchangePlan:
    """A system's Gauss–Seidel exchange, resolved once: its value slots and its calls.

    In ``order``, each instance's inputs are set from the current outputs of their sources
    (a source is read first unless read since its own inputs were set); then every instance
    not read since its inputs were set is read. An instance whose Real outputs do not depend
    on its connected inputs (``feedthrough[name]`` False) stays read when they are set.

    Parameters
    ----------
    order : sequence of str
        The instances, in Gauss–Seidel order.
    connections : sequence of Connection
    real_outputs : mapping
        Instance name → the names of its Real outputs (every exchange reads them).
    feedthrough : mapping, optional
        Instance name → whether its Real outputs may depend on its connected inputs (default,
        and for an instance not named: True).

    Attributes
    ----------
    keys : tuple of (str, str)
        (instance, variable) of every value slot: every Real output, then — in the order the
        exchange first fills them — every connected input. The values of one instance's
        outputs, and of one instance's inputs, are contiguous.
    ops : tuple
        The calls: ``("read", instance, names, offset, ())`` and
        ``("set", instance, names, offset, copies)``, ``copies`` the (input slot, source
        slot) pairs copied before the set.
    flat : dict
        Bare variable name → slot (a later slot of the same name wins: an input carries its
        source's value), the mapping a schedule's ``outputs`` reads.

    Raises
    ------
    ConfigurationError
        A connection from an output that is not a Real output (the master exchanges Reals).
    """

    def __init__(
        self,
        order: Sequence[str],
        connections: Sequence[Connection],
        real_outputs: Mapping[str, Sequence[str]],
        feedthrough: Mapping[str, bool] | None = None,
    ) -> None:
        by_target: dict[str, list[Connection]] = {}
        for c in connections:
            by_target.setdefault(c.target, []).append(c)
        slots: dict[tuple[str, str], int] = {}
        ops: list[tuple] = []
        fresh: set[str] = set()

        def group(inst: str, names: Sequence[str]) -> int:
            if (inst, names[0]) not in slots:
                for n in names:
                    slots[(inst, n)] = len(slots)
            return slots[(inst, names[0])]

        def read(inst: str) -> None:
            names = tuple(real_outputs[inst])
            if names:
                ops.append(("read", inst, names, group(inst, names), ()))
            fresh.add(inst)

        for name in order:
            conns = by_target.get(name, [])
            for c in conns:
                if c.source not in fresh:
                    read(c.source)
                if (c.source, c.output) not in slots:
                    raise ConfigurationError(
                        f"{c}: {c.source}.{c.output} is not a Real output (the master exchanges Real values)"
                    )
            if conns:
                inputs = tuple(c.input for c in conns)
                offset = group(name, inputs)
                copies = tuple((slots[(name, c.input)], slots[(c.source, c.output)]) for c in conns)
                ops.append(("set", name, inputs, offset, copies))
                if feedthrough is None or feedthrough.get(name, True):
                    fresh.discard(name)  # its outputs may depend on the inputs just set
        for name in order:
            if name not in fresh:
                read(name)
        self.keys = tuple(slots)
        self.ops = tuple(ops)
        self.flat = {var: i for (_, var), i in slots.items()}

    @property
    def size(self) -> int:
        """The number of value slots."""
        return len(self.keys)


def _generic_reader(inst, names: tuple[str, ...], buffer) -> Callable[[], None]:
    """``read()`` for an instance without :meth:`~ptac_cosim.fmus.fmi.FmuInstance.reader`: its
    ``get_real(names)``, copied into ``buffer``."""

    def read() -> None:
        values = inst.get_real(list(names))
        if len(values) != len(names):
            raise ValueError(f"{inst.name}: get_real returned {len(values)} values for {len(names)} variables")
        for i, v in enumerate(values):
            buffer[i] = v

    return read


def _generic_writer(inst, names: tuple[str, ...], buffer) -> Callable[[], None]:
    """``write()`` for an instance without :meth:`~ptac_cosim.fmus.fmi.FmuInstance.writer`: its
    ``set({name: value})`` from ``buffer``."""
    indexed = tuple(enumerate(names))
    return lambda: inst.set({n: buffer[i] for i, n in indexed})


@dataclass(eq=False)
class SavedState:
    """A token from :meth:`Stepper.save`: every FMU's state at ``time``.

    Attributes
    ----------
    time : float
        The time the states were saved at.
    states : dict
        Instance name → the FMU's state handle (emptied by :meth:`Stepper.free`).
    """

    time: float
    states: dict[str, object] = field(default_factory=dict)


class Stepper:
    """The instances of one run, stepped and exchanged in the master's order.

    Parameters
    ----------
    instances : mapping
        Instance name → :class:`~ptac_cosim.fmus.fmi.FmuInstance` (read when the stepper is first
        used, so it may be filled after construction). Another object with ``name``, ``log``,
        ``do_step``, ``get_real(names)`` and ``set(values)`` will do (its reads and sets then go
        through those).
    order : sequence of str
        The Gauss–Seidel order: inputs are set, and instances stepped, in this order.
    connections : sequence of Connection
    real_outputs : mapping
        Instance name → the names of its Real outputs (read back at every exchange).
    time : float
        The time of the FMUs' state (the start time).
    on_step : callable, optional
        Called as ``on_step(t, t_next)`` before a step that is the run's own — taken while no
        state is saved, so it cannot be undone; a step with a :class:`SavedState` outstanding
        is tentative and not reported. The master records the point t there.
    plan : ExchangePlan, optional
        The exchange, resolved already (a system's, shared by its runs); built from
        ``order``, ``connections``, ``real_outputs`` and ``feedthrough`` otherwise.
    feedthrough : mapping, optional
        See :class:`ExchangePlan` (default: every instance's outputs may depend on its inputs).

    Attributes
    ----------
    time : float
        The time the FMUs' state is at (moved by :meth:`step` and :meth:`restore`).
    values : ndarray
        The values of the last exchange, one per slot of :attr:`plan` (``plan.keys``).
    """

    def __init__(
        self,
        instances: Mapping[str, FmuInstance],
        order: Sequence[str],
        connections: Sequence[Connection],
        real_outputs: Mapping[str, Sequence[str]],
        *,
        time: float = 0.0,
        on_step: Callable[[float, float], None] | None = None,
        plan: ExchangePlan | None = None,
        feedthrough: Mapping[str, bool] | None = None,
    ) -> None:
        self.instances = instances
        self.order = list(order)
        self.real_outputs = {name: list(names) for name, names in real_outputs.items()}
        self.plan = plan if plan is not None else ExchangePlan(self.order, connections, real_outputs, feedthrough)
        self.values = np.zeros(self.plan.size)
        self.time = float(time)
        self.on_step = on_step
        self._live: set[int] = set()  # ids of the tokens saved and not yet freed
        self._ops: tuple | None = None  # the plan's calls, bound to the instances (at first use)
        self._guard = _guarded()

    def _bind(self, t: float) -> tuple:
        """Bind the plan's reads and sets to the instances' calls, over views of :attr:`values`."""
        n = self.plan.size
        self._cvalues = (ctypes.c_double * n).from_buffer(self.values) if n else None
        ops = []
        for kind, name, names, offset, copies in self.plan.ops:
            inst = self.instances[name]
            buffer = (ctypes.c_double * len(names)).from_buffer(self.values, offset * self.values.itemsize)
            call = "getReal" if kind == "read" else "setReal"
            try:
                if kind == "read":
                    fn = inst.reader(names, buffer) if hasattr(inst, "reader") else _generic_reader(inst, names, buffer)
                else:
                    fn = inst.writer(names, buffer) if hasattr(inst, "writer") else _generic_writer(inst, names, buffer)
            except (KeyError, TypeError, ValueError) as exc:
                raise RunStopped(Failure("error", inst.name, call, t, str(exc))) from None
            ops.append((inst, call, fn, copies))
        insts = [self.instances[name] for name in self.order]
        self._early = tuple(i for i in insts if getattr(i, "early_return", False))
        self._others = tuple((i, i.do_step) for i in insts if not getattr(i, "early_return", False))
        self._ops = tuple(ops)
        return self._ops

    def step(self, t: float, t_next: float) -> float:
        """doStep(t, t_next − t) of every instance, in order — the instances that may return
        early first, and every instance to the point one of them returned early at.

        Returns
        -------
        float
            The point reached: ``t_next``, or the ``lastSuccessfulTime`` of an early return.

        Raises
        ------
        RunStopped
            On a Discard or an Error of any instance (reported at t), or two early returns at
            different points.
        """
        if self._ops is None:
            self._bind(t)
        report = not self._live and self.on_step is not None
        reached = t_next
        if self._early:
            try:
                reached = self._step_early(t, t_next)
            except RunStopped:
                if report:
                    self.on_step(t, reached)
                raise
        if report:
            self.on_step(t, reached)
        h = reached - t
        guard = self._guard
        for inst, do_step in self._others:
            log = inst.log
            before = len(log)
            try:
                do_step(t, h)
            except guard as exc:
                raise _stopped(inst, "doStep", t, exc, before) from None
            if len(log) != before:
                _check_log(inst, "doStep", t, before)
        self.time = reached
        return reached

    def _step_early(self, t: float, t_next: float) -> float:
        """Step the instances that may return early; the point they reached."""
        reached, guard = t_next, self._guard
        for k, inst in enumerate(self._early):
            log = inst.log
            before = len(log)
            try:
                end = inst.do_step(t, reached - t)
            except guard as exc:
                raise _stopped(inst, "doStep", t, exc, before) from None
            if len(log) != before:
                _check_log(inst, "doStep", t, before)
            if end is not None and end < reached:
                if k > 0:
                    names = ", ".join(i.name for i in self._early[:k])
                    raise RunStopped(
                        Failure(
                            "error",
                            inst.name,
                            "doStep",
                            t,
                            f"returned early at {end!r}, after {names} stepped to {reached!r} "
                            "(two early returns in one step)",
                        )
                    )
                reached = end
        return reached

    def refresh(self, t: float) -> np.ndarray:
        """Gauss–Seidel exchange at t, into :attr:`values` (the master's exchange: nothing is
        allocated).

        In order, each instance's inputs are set from the current outputs of their sources
        (read fresh: a source whose inputs were set since is read again, unless its outputs do
        not depend on them); then every instance not read since its inputs were set is read.

        Returns
        -------
        ndarray
            :attr:`values` (slot i: ``plan.keys[i]``), valid until the next exchange.

        Raises
        ------
        RunStopped
            On a Discard or an Error of a read or a set (reported at t).
        """
        ops = self._ops if self._ops is not None else self._bind(t)
        cv, guard = self._cvalues, self._guard
        for inst, call, fn, copies in ops:
            for dst, src in copies:
                cv[dst] = cv[src]
            log = inst.log
            before = len(log)
            try:
                fn()
            except guard as exc:
                raise _stopped(inst, call, t, exc, before) from None
            if len(log) != before:
                _check_log(inst, call, t, before)
        return self.values

    def exchange(self, t: float) -> dict[tuple[str, str], float]:
        """Gauss–Seidel exchange at t (:meth:`refresh`), its values as a new dict.

        Returns
        -------
        dict
            (instance, name) → value of every Real output and every connected input.
        """
        self.refresh(t)
        return dict(zip(self.plan.keys, self.values.tolist(), strict=True))

    def save(self) -> SavedState:
        """Every FMU's state at the current :attr:`time` (fmi2GetFMUstate, in order).

        Until the token is given to :meth:`free`, steps are tentative (see ``on_step``).

        Returns
        -------
        SavedState

        Raises
        ------
        RunStopped
            If an FMU cannot save its state (the states saved so far are freed).
        """
        token = SavedState(self.time)
        try:
            for name in self.order:
                token.states[name] = guarded_call(
                    self.instances[name], "getFMUstate", token.time, lambda i: i.get_state()
                )
        except RunStopped:
            self._free_states(token)
            raise
        self._live.add(id(token))
        return token

    def restore(self, token: SavedState) -> None:
        """Bring every FMU back to the state in ``token`` (fmi2SetFMUstate, in order).

        Raises
        ------
        RunStopped
            If an FMU refuses the state (reported at the token's time).
        """
        for name in self.order:
            guarded_call(
                self.instances[name], "setFMUstate", token.time, lambda i, s=token.states[name]: i.set_state(s)
            )
        self.time = token.time

    def free(self, token: SavedState) -> None:
        """Release the states in ``token`` (fmi2FreeFMUstate; best effort, never raises)."""
        self._live.discard(id(token))
        self._free_states(token)

    def _free_states(self, token: SavedState) -> None:
        states, token.states = token.states, {}
        for name, state in states.items():
            try:
                self.instances[name].free_state(state)
            except Exception:  # noqa: BLE001 - freeing is best effort
                pass
