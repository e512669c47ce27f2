"""The co-simulation master's value types: connections, configuration errors, failures, results.

:class:`Connection` wires an output to an input; :class:`ConfigurationError` is raised when a
system cannot be wired as asked; a run that stops early reports a :class:`Failure`; a run's
outcome is a :class:`CoSimResult`. All of them are re-exported by :mod:`ptac_cosim.master`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["Connection", "CoSimResult", "ConfigurationError", "Failure"]


class ConfigurationError(ValueError):
    """The system cannot be wired as asked (unknown instance or variable, wrong causality)."""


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


@dataclass
class CoSimResult:
    """A co-simulation run: the recorded trajectory and how the run went.

    Attributes
    ----------
    data : ndarray (structured)
        ``time`` first, then the recorded variables and ``h`` (the step taken — or, on the
        last row of a failed run, attempted — from that point; 0 on the last row of a finished
        run).
    status : {"finished", "discarded", "failed"}
    failure : Failure or None
    steps : int
        Number of communication steps taken (doStep rounds).
    wall_time : float
    schedule : str
        Description of the schedule.
    marks : dict
        Named instants the grid landed on exactly (e.g. the end of the prescribed phase).
    logs : dict
        Every message each instance logged.
    step_counts : dict
        For an error-controlled schedule: accepted, rejected and forced steps.
    """

    data: np.ndarray
    status: str
    failure: Failure | None
    steps: int
    wall_time: float
    schedule: str
    marks: dict = field(default_factory=dict)
    logs: dict = field(default_factory=dict)
    step_counts: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """Whether the run finished."""
        return self.status == "finished"

    def steps_to(self, t: float) -> int:
        """Communication steps taken to reach time t (the index of the first point ≥ t)."""
        idx = np.flatnonzero(self.data["time"] >= t)
        return int(idx[0]) if idx.size else -1

    def to_csv(self, path: str | Path) -> Path:
        """Write the trajectory as CSV (fmpy's writer)."""
        from fmpy.util import write_csv

        write_csv(str(path), self.data)
        return Path(path)

    def summary(self) -> str:
        """The status, steps, schedule and wall time, and the failure if any."""
        lines = [
            f"status {self.status}: {self.steps} steps, schedule {self.schedule}, wall time {self.wall_time:.2f} s"
        ]
        if self.failure is not None:
            lines.append(f"  {self.failure}")
        return "\n".join(lines)


class Rows(list):
    """The recorded rows, handing each one to a callback as it is appended."""

    def __init__(self, rows: list, names: Sequence[str], callback: Callable[[Sequence[str], tuple], None]) -> None:
        super().__init__(rows)
        self._names, self._callback = tuple(names), callback

    def append(self, row: tuple) -> None:
        super().append(row)
        self._callback(self._names, row)
