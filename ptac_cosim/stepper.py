"""The stepping interface the master hands a schedule: step, exchange, save and restore.

A :class:`Stepper` holds the FMU instances of one run in the master's Gauss–Seidel order.
A schedule's :meth:`~ptac_cosim.schedules.StepSchedule.advance` takes the communication step
through it (the way scipy's ``OdeSolver.step`` owns its step while the driver only loops):
:meth:`Stepper.step` steps every instance, :meth:`Stepper.exchange` passes outputs to inputs
and reads them back, :meth:`Stepper.save`/:meth:`Stepper.restore`/:meth:`Stepper.free` save
and roll back every FMU's state (fmi2Get/Set/FreeFMUstate, through
:class:`~ptac_cosim.fmi.FmuInstance`).

Early return (FMI 3.0): an instance that may end a doStep before the requested point (an FMI
3.0 FMU instantiated with ``earlyReturnAllowed``) is stepped first; if it returns early at
``lastSuccessfulTime`` < t_next, every other instance is stepped to that point instead, and
:meth:`Stepper.step` returns it: the schedule's grid continues from there
(:meth:`~ptac_cosim.schedule_base.StepSchedule.advance`). Two instances that return early at
different points in one step end the run with a failure (their states could only be matched
by a rollback).

Every FMI call goes through :func:`guarded_call`: a Discard, an Error or Fatal status, or an
Error the FMU logged during a call that returned OK, raises :class:`RunStopped` carrying the
:class:`~ptac_cosim.master_types.Failure`; the master ends the run with it.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from .fmi import FmuInstance, LogRecord
from .master_types import Connection, Failure

__all__ = ["RunStopped", "SavedState", "Stepper", "guarded_call"]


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
    from fmpy.fmi1 import FMICallException

    before = len(inst.log)
    try:
        result = fn(inst)
    except FMICallException as exc:
        logged = [r for r in inst.log[before:] if r.status >= 2]
        reason = logged[-1].message if logged else f"status {exc.status}"
        kind = "discard" if exc.status == 2 else "error"
        raise RunStopped(Failure(kind, inst.name, call, t, reason)) from None
    except (KeyError, TypeError, ValueError) as exc:
        raise RunStopped(Failure("error", inst.name, call, t, str(exc))) from None
    errors: list[LogRecord] = [r for r in inst.log[before:] if r.status >= 3]
    if errors:
        raise RunStopped(Failure("error", inst.name, call, t, errors[0].message))
    return result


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
        Instance name → :class:`~ptac_cosim.fmi.FmuInstance` (read when a method is called, so
        it may be filled after construction).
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

    Attributes
    ----------
    time : float
        The time the FMUs' state is at (moved by :meth:`step` and :meth:`restore`).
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
    ) -> None:
        self.instances = instances
        self.order = list(order)
        self.real_outputs = {name: list(names) for name, names in real_outputs.items()}
        self.by_target: dict[str, list[Connection]] = {}
        for c in connections:
            self.by_target.setdefault(c.target, []).append(c)
        self.time = float(time)
        self.on_step = on_step
        self._live: set[int] = set()  # ids of the tokens saved and not yet freed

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
        early = [n for n in self.order if getattr(self.instances[n], "early_return", False)]
        report = not self._live and self.on_step is not None
        reached = t_next
        try:
            for k, name in enumerate(early):
                end = guarded_call(self.instances[name], "doStep", t, lambda i, h=reached - t: i.do_step(t, h))
                if end is not None and end < reached:
                    if k > 0:
                        raise RunStopped(
                            Failure(
                                "error",
                                name,
                                "doStep",
                                t,
                                f"returned early at {end!r}, after {', '.join(early[:k])} stepped to {reached!r} "
                                "(two early returns in one step)",
                            )
                        )
                    reached = end
        except RunStopped:
            if report:
                self.on_step(t, reached)
            raise
        if report:
            self.on_step(t, reached)
        for name in self.order:
            if name not in early:
                guarded_call(self.instances[name], "doStep", t, lambda i, h=reached - t: i.do_step(t, h))
        self.time = reached
        return reached

    def exchange(self, t: float) -> dict[tuple[str, str], float]:
        """Gauss–Seidel exchange at t.

        In order, each instance's inputs are set from the current outputs of their sources
        (read fresh: a source whose inputs were set since is read again); then every instance
        not read since its inputs were set is read.

        Returns
        -------
        dict
            (instance, name) → value of every Real output and every connected input.
        """
        values: dict[tuple[str, str], float] = {}

        def read(inst_name: str) -> None:
            names = self.real_outputs[inst_name]
            vals = guarded_call(self.instances[inst_name], "getReal", t, lambda i: i.get_real(names))
            values.update({(inst_name, n): v for n, v in zip(names, vals, strict=True)})

        fresh: set[str] = set()
        for name in self.order:
            conns = self.by_target.get(name, [])
            for c in conns:
                if c.source not in fresh:
                    read(c.source)
                    fresh.add(c.source)
            if conns:
                inputs = {c.input: values[(c.source, c.output)] for c in conns}
                guarded_call(self.instances[name], "setReal", t, lambda i, v=inputs: i.set(v))
                values.update({(name, var): value for var, value in inputs.items()})
                fresh.discard(name)  # its outputs may depend on the inputs just set
        for name in self.order:
            if name not in fresh:
                read(name)
        return values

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
