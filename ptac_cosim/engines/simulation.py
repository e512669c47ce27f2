"""``simulate(experiment, engine)``: one entry point, one result type.

``engine="cosim"`` co-simulates the experiment's FMUs (built on demand, :mod:`ptac_cosim.cosim.system`)
with the fmpy master (:mod:`ptac_cosim.cosim.master`) on the experiment's step schedule;
``engine="reference"`` integrates the same closed loop monolithically
(:mod:`ptac_cosim.engines.reference`). Both return a :class:`~ptac_cosim.results.trajectory.Trajectory` that
carries the experiment, so its metrics, verdict and comparison need nothing else.
"""

from __future__ import annotations

import math
import time as _time
from collections.abc import Callable
from pathlib import Path

from ..config.experiment import Experiment
from ..fmus.build import DEFAULT_OUT
from ..results.trajectory import Trajectory

__all__ = ["simulate", "HINT_FACTOR", "ENGINE_RUNNERS"]

#: The step-over-hint ratio (master's step / the controller's ``h_next``) above which a run warns.
HINT_FACTOR = 10.0


def simulate(
    experiment: Experiment,
    engine: str = "cosim",
    *,
    fmu_dir: Path = DEFAULT_OUT,
    system=None,
    progress: bool = False,
    csv: str | Path | None = None,
    notify: Callable[[str], None] | None = None,
    hint_factor: float = HINT_FACTOR,
    **options,
) -> Trajectory:
    """Simulate an experiment.

    Parameters
    ----------
    experiment : Experiment
        What to simulate (:func:`ptac_cosim.config.experiment.experiment`).
    engine : {"cosim", "reference", "sampled"}
        The FMUs with the fmpy master (:data:`ENGINE_RUNNERS`), the monolithic reference
        (python-control, :func:`~ptac_cosim.engines.reference.simulate_reference`), or the sampled-data
        reference (the co-simulation's loop without FMUs,
        :func:`~ptac_cosim.engines.sampled.simulate_sampled`).
    fmu_dir : Path
        Where the FMUs are built (on demand, only when out of date). This and ``system``,
        ``csv``, ``notify``, ``hint_factor`` are the ``cosim`` engine's (given to another engine,
        they are a TypeError).
    system : CoSimulation, optional
        An existing system of this experiment's FMUs (e.g. one that keeps its instances across
        runs, :meth:`~ptac_cosim.cosim.master.CoSimulation.keep_instances`): run on it, with the
        experiment's start values, instead of building and loading the FMUs anew.
    progress : bool
        A progress bar on stderr for runs longer than a second (``cosim`` and ``reference``).
    csv : path, optional
        Write the trajectory to this CSV file as the run goes (flushed twice a second), so that
        a stopped run keeps what it computed.
    notify : callable, optional
        Called with a warning text as soon as it arises (a step more than ``hint_factor`` times
        the controller's ``h_next`` before T(1 − δ)); the trajectory's ``notes`` keep it too.
    options
        ``reference`` and ``sampled``: the options of their functions (solver tolerances, the
        law, ``oracle_step`` ...).

    Returns
    -------
    Trajectory

    Raises
    ------
    ConfigurationError
        The FMUs cannot be wired.
    ValueError
        An unknown engine, or a reference asked for a plant from outside the package.
    TypeError
        Options given to an engine that has no such option.
    """
    run = ENGINE_RUNNERS.get(engine)
    if run is None:
        raise ValueError(f"engine {engine!r}: must be one of {', '.join(ENGINE_RUNNERS)}")
    if engine == "cosim":
        if options:
            raise TypeError(f"simulate(engine='cosim'): unknown options {sorted(options)}")
        cosim = {"fmu_dir": fmu_dir, "system": system, "progress": progress, "csv": csv, "notify": notify}
        return run(experiment, **cosim, hint_factor=hint_factor)
    if engine == "reference" and progress:  # the reference has a progress bar too
        options["progress"] = True
    cosim_only = {"system": system, "csv": csv, "notify": notify}
    if engine != "reference":
        cosim_only["progress"] = progress
    given = sorted(k for k, v in cosim_only.items() if v not in (None, False))
    if given:
        raise TypeError(f"simulate(engine={engine!r}): {', '.join(given)} belong to the 'cosim' engine")
    if not experiment.own_plant:
        raise ValueError(f"engine {engine!r}: no model of a plant from outside the package (only 'cosim' runs it)")
    return run(experiment, **options)


def _reference(exp: Experiment, **options) -> Trajectory:
    from .reference import simulate_reference

    return simulate_reference(exp, **options)


def _sampled(exp: Experiment, **options) -> Trajectory:
    from .sampled import simulate_sampled

    return simulate_sampled(exp, **options)


def _cosimulate(exp: Experiment, *, fmu_dir, system, progress, csv, notify, hint_factor) -> Trajectory:
    from ..config.errors import ConfigurationError
    from ..cosim.schedules import experiment_schedule
    from ..cosim.system import experiment_system, field_name, record_names, start_values
    from ..results.progress import RunProgress

    if system is None:
        system = experiment_system(exp, fmu_dir=fmu_dir)
    elif exp.plant_fmu is not None or exp.connect:
        raise ConfigurationError("simulate(system=...) runs the experiment's own plant; wire plant/connect in it")
    start = start_values(exp, system)
    rec = record_names(system, exp.record)
    bar = RunProgress(0.0, exp.stop_time) if progress else None
    # the step onto T (u held for T·delta by design) and the non-stop phase (u = 0) are not checked
    until = exp.t_check if exp.is_prescribed else math.inf
    watch = _RowWatch(csv, notify=notify, factor=hint_factor, until=until)
    try:
        traj = system.run(
            experiment_schedule(exp),
            stop_time=exp.stop_time,
            record=rec,
            progress=bar,
            start_values=start,
            on_row=watch,
        )
    finally:
        watch.close()
        if bar is not None:
            bar.close()
    traj.data.dtype.names = tuple(field_name(n) for n in traj.data.dtype.names)
    traj.experiment = exp
    traj.notes = [watch.note] if watch.note else []
    traj.fmu_files = {name: path.name for name, path in system.fmus.items()}
    return traj


class _RowWatch:
    """Watches the recorded rows as they come: writes them to a CSV file (flushed as the run
    goes, so an interrupted run keeps its trajectory) and notes, once, a step larger than
    ``factor`` times the controller's ``h_next``."""

    def __init__(
        self, csv: str | Path | None, *, notify=None, factor: float = HINT_FACTOR, until: float = math.inf
    ) -> None:
        self.path = Path(csv) if csv is not None else None
        self.until = until
        self.file = None
        self.notify, self.factor = notify, factor
        self.note = ""
        self._cols: tuple[int, int] | None = None
        self._last_flush = 0.0

    def __call__(self, names, row) -> None:
        if self._cols is None:
            from ..cosim.system import field_name

            fields = [field_name(n) for n in names]
            self._cols = (fields.index("h"), fields.index("h_next")) if "h_next" in fields else (-1, -1)
            if self.path is not None:
                self.path.parent.mkdir(parents=True, exist_ok=True)
                self.file = open(self.path, "w")  # noqa: SIM115 - closed in close()
                self.file.write(",".join(f'"{n}"' for n in fields) + "\n")
        if self.file is not None:
            self.file.write(",".join(str(float(v)) for v in row) + "\n")
            now = _time.perf_counter()
            if now - self._last_flush > 0.5:
                self.file.flush()
                self._last_flush = now
        hi, ni = self._cols
        if not self.note and ni >= 0 and float(row[0]) < self.until * (1 - 1e-15):
            h, hint = float(row[hi]), float(row[ni])
            if hint > 0 and h > self.factor * hint:
                self.note = (
                    f"the master's step h = {h:.3g} at t = {float(row[0]):.9g} is {h / hint:.3g}× the controller's "
                    f"recommended h_next = {hint:.3g} (more than {self.factor:g}×): the sampled loop may diverge; "
                    "use --schedule hinted or a smaller --dtau/--h-max"
                )
                if self.notify is not None:
                    self.notify(self.note)

    def close(self) -> None:
        if self.file is not None:
            self.file.close()
            self.file = None


#: The engines by name: what :func:`simulate` runs (the ``cosim`` one takes the keywords above).
ENGINE_RUNNERS = {"cosim": _cosimulate, "reference": _reference, "sampled": _sampled}
