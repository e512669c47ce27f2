"""The Trajectory: the one result type of every simulation.

:func:`ptac_cosim.simulate` returns one, whatever the engine — the co-simulation of the FMUs
(``cosim``), the monolithic reference (``reference``), the sampled-data reference
(``sampled``) — and so does a bare :class:`~ptac_cosim.cosim.master.CoSimulation` run (without an
experiment). It holds the recorded signals as an fmpy-style structured array (``time`` first,
fields named after the FMI variables), the experiment it came from, how the run went (status,
failure, step counts, solver statistics) and what the FMUs logged; it writes itself as CSV,
draws itself, compares itself with another trajectory and gives its verdict. Every number it
reports comes from :mod:`ptac_cosim.results.metrics`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..config.scenario import DEFAULTS
from . import metrics

if TYPE_CHECKING:
    from ..config.experiment import Experiment
    from .comparison import Comparison

__all__ = ["Trajectory"]


@dataclass
class Trajectory:
    """A simulated run: its signals and how it went.

    Attributes
    ----------
    data : ndarray (structured)
        ``time`` first, then the recorded variables; a co-simulation adds ``h`` (the step taken
        — or, on the last row of a failed run, attempted — from that point; 0 on the last row
        of a finished run).
    status : {"finished", "discarded", "failed", "stopped early"}
    failure : object or None
        Why the run stopped early (a :class:`~ptac_cosim.cosim.master.Failure` for a co-simulation).
    steps : int
        Communication steps (doStep rounds) or output points.
    wall_time : float
    schedule : str
        The step schedule (co-simulation) or the solver (reference) in words.
    marks : dict
        Named instants the grid landed on exactly (``end_of_prescribed_phase``).
    logs : dict
        Every message each FMU instance logged.
    step_counts : dict
        An error-controlled schedule's accepted, rejected and forced steps.
    engine : str
        The engine it came from: ``cosim``, ``reference`` or ``sampled``
        (:data:`ptac_cosim.engines.simulation.ENGINE_RUNNERS`).
    experiment : Experiment or None
        What was simulated (None for a bare system run).
    stats : dict
        Solver statistics of a reference (method, rtol, atol, pieces, nfev, handover time).
    notes : list of str
        Warnings that arose during the run (a step far above the controller's ``h_next``).
    fmu_files : dict
        Instance → FMU file name.
    """

    data: np.ndarray
    status: str = "finished"
    failure: Any = None
    steps: int = 0
    wall_time: float = 0.0
    schedule: str = ""
    marks: dict = field(default_factory=dict)
    logs: dict = field(default_factory=dict)
    step_counts: dict = field(default_factory=dict)
    engine: str = "cosim"
    experiment: Experiment | None = None
    stats: dict = field(default_factory=dict)
    notes: list = field(default_factory=list)
    fmu_files: dict = field(default_factory=dict)

    # ------------------------------------------------------------------ signals
    @property
    def ok(self) -> bool:
        """Whether the run reached its stop time."""
        return self.status == "finished"

    @property
    def own_plant(self) -> bool:
        return self.experiment is not None and self.experiment.own_plant

    @property
    def time(self) -> np.ndarray:
        return self.data["time"]

    def state_names(self) -> list[str]:
        """The recorded states ``x1..xn``."""
        return metrics.state_names(self.data)

    def states(self) -> np.ndarray:
        """The states as an (m, n) array."""
        return metrics.states(self.data)

    def norm(self) -> np.ndarray:
        """‖x‖₂ at every recorded point (:func:`ptac_cosim.results.metrics.norm`)."""
        return metrics.norm(self.data)

    def estimate_names(self) -> list[str]:
        """The recorded estimates: the experiment's (from the law), else those the data holds."""
        known = self.experiment.estimate_names if self.experiment is not None else None
        return metrics.estimate_fields(self.data.dtype.names, known)

    def at(self, t: float) -> int:
        """Index of the last recorded point at or before t (0 when there is none)."""
        k = metrics.index_at(self.time, t)
        return 0 if k is None else k

    def norm_at(self, t: float) -> float:
        """‖x‖₂ at t (:func:`ptac_cosim.results.metrics.value_at`)."""
        return metrics.value_at(self.time, self.norm(), t)

    def steps_to(self, t: float) -> int:
        """Communication steps taken to reach time t (the index of the first point ≥ t; −1: never)."""
        idx = np.flatnonzero(self.time >= t)
        return int(idx[0]) if idx.size else -1

    # ------------------------------------------------------------------ files
    def to_csv(self, path: str | Path) -> Path:
        """Write the signals as CSV (fmpy's writer; the folder created if missing)."""
        from fmpy.util import write_csv

        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        write_csv(str(path), self.data)
        return path

    def plot(self, path: str | Path, *, reference: Trajectory | None = None) -> Path:
        """The figure of the run; a co-simulation draws ``reference`` (a trajectory of the
        monolithic reference, ``simulate(experiment, engine="reference")``), if given, under it."""
        from .plotting import SIGNAL_LABELS, plot_cosim, plot_result

        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        exp = self.experiment
        if exp is not None:
            T = exp.T if exp.is_prescribed else None
            plant = exp.scenario.plant
            name, mode = exp.name, f", mode {exp.mode}"
        else:  # a bare system run (an SSP file): what its stats say
            T, plant, mode = self.stats.get("T"), None, ""
            name = getattr(self.stats.get("ssp"), "name", "system")
        labels = SIGNAL_LABELS.get(plant.name) if plant is not None and self.own_plant else None
        if self.engine == "reference":
            return plot_result(
                self.data, path, title=f"{name}: reference{mode}", T=T, labels=labels, estimates=self.estimate_names()
            )
        ref = reference
        return plot_cosim(
            self.data,
            path,
            title=f"{name}: co-simulation{mode}, {self.schedule}"
            + (" — grey: the monolithic reference" if ref is not None else ""),
            T=T,
            reference=ref.data if ref is not None else None,
            labels=labels,
            estimates=self.estimate_names(),
        )

    # ------------------------------------------------------------------ reports
    def compare(self, other: Trajectory) -> Comparison:
        """This run against another (the reference): fmpy bands per signal, ‖x‖₂ at the
        checkpoints, max|u| (:class:`~ptac_cosim.results.comparison.Comparison`)."""
        from .comparison import compare_trajectories

        return compare_trajectories(self, other)

    def verdict(
        self,
        comparison: Comparison | None = None,
        *,
        tol: float | None = None,
        t_check: float | None = None,
        where: str | None = None,
    ) -> metrics.Verdict:
        """Did the run do what the theory promises?

        * the prescribed-time property (:func:`ptac_cosim.results.metrics.property_check`):
          ‖x‖₂ ≤ tol·max(1, ‖x(0)‖₂) at T(1 − δ), or at the stop time of an infinite-horizon
          mode (tol: the experiment's ``[validation] x_tol``);
        * the run finished;
        * with a ``comparison``: max|u| at most the experiment's ``max_u_rtol`` above the
          reference's (a gentler control is no failure of the property).

        Parameters
        ----------
        comparison : Comparison, optional
        tol, t_check : float, optional
            The tolerance and the time of the check (default: the experiment's ``x_tol`` and
            ``t_check``; a bare system run must give both).
        where : str, optional
            What ``t_check`` is called in the text (default: the experiment's label for its own
            ``t_check``, ``T(1 − δ)`` for a bare system run, else ``t = ...``).
        """
        exp = self.experiment
        if exp is None and (tol is None or t_check is None):
            raise ValueError("verdict of a trajectory without an experiment: give tol and t_check")
        tol = tol if tol is not None else exp.validation.x_tol
        if where is None:
            where = exp.t_check_label if t_check is None else "T(1 − δ)" if exp is None else f"t = {t_check:.12g}"
        t_check = t_check if t_check is not None else exp.t_check
        norms = self.norm() if len(self.data) else self.time
        checks = [metrics.property_check(self.time, norms, t_check, where, tol)]
        if not self.ok:
            checks.append(("finished", False, f"the run {self.status} ({self.failure})"))
        if comparison is not None:
            rtol = exp.max_u_rtol if exp is not None else DEFAULTS["verdict.max_u_rtol"]
            c, r, _ = comparison.max_u
            above = (c - r) / r if r else math.inf
            ok = bool(above <= rtol)
            checks.append(
                (
                    "max|u|",
                    ok,
                    f"max|u| {c:.6g} against the reference's {r:.6g}: {above:+.1%}, "
                    f"{'at most' if ok else 'more than'} {rtol:.0%} above it",
                )
            )
        return metrics.Verdict.of(checks)

    def fmu_messages(self, level: int = 1) -> list[str]:
        """The FMUs' log records at ``level`` and above, each distinct one once.

        Parameters
        ----------
        level : int
            The lowest FMI status shown: 1 Warning, 2 Discard, 3 Error, 4 Fatal.

        Returns
        -------
        list of str
            ``"<instance> FMU (<file>) <status>: <message>"``, in the order logged.
        """
        from ..fmus.fmi import STATUS_NAMES

        seen, out = set(), []
        for inst, records in self.logs.items():
            for rec in records:
                if rec.status < level or (inst, rec.status, rec.message) in seen:
                    continue
                seen.add((inst, rec.status, rec.message))
                where = f"{inst} FMU ({self.fmu_files[inst]})" if inst in self.fmu_files else f"{inst} FMU"
                out.append(f"{where} {STATUS_NAMES[rec.status].lower()}: {rec.message}")
        return out

    def summary(self) -> str:
        """The run in a few lines (:mod:`ptac_cosim.results.reports`)."""
        from .reports import summary

        return summary(self)
