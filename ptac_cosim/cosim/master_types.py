"""The co-simulation master's value types: connections and failures.

:class:`Connection` wires an output to an input; a run that stops early reports a
:class:`Failure` (a run's outcome is a :class:`~ptac_cosim.results.trajectory.Trajectory`). Both
are re-exported by :mod:`ptac_cosim.cosim.master`; a system that cannot be wired as asked raises
:class:`~ptac_cosim.config.errors.ConfigurationError`.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Connection", "Failure"]


@dataclass(frozen=True)
class Connection:
    """``source.output`` feeds ``target.input``."""

    source: str
    output: str
    target: str
    input: str

    def __str__(self) -> str:
        return f"{self.source}.{self.output} -> {self.target}.{self.input}"


@dataclass(frozen=True)
class Failure:
    """Where and why a run stopped early.

    Attributes
    ----------
    kind : {"discard", "error"}
        A Discard (a clean stop at the last successful time) or an Error.
    instance : str
        The FMU instance that failed, or ``"master"`` (a schedule failure, too many steps).
    call : str
        The FMI call (``doStep``, ``getReal``, ...) or the master's step (``schedule``, ``run``).
    time : float
        The communication point the call was made at.
    message : str
        Why: the FMU's logged message, or the status.
    """

    kind: str  # "discard" | "error"
    instance: str
    call: str
    time: float
    message: str

    def __str__(self) -> str:
        what = "discarded" if self.kind == "discard" else "failed"
        return f"{self.instance}: {self.call} {what} at t = {self.time!r}: {self.message}"
