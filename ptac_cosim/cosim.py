"""A scenario's co-simulation in one call: :func:`run` = :func:`~ptac_cosim.experiments.experiment`
then :func:`~ptac_cosim.simulation.simulate`.

    from ptac_cosim import cosim
    traj = cosim.run("wing-rock", dtau=0.2)
    print(traj.summary())

which is ``simulate(experiment("wing-rock", dtau=0.2))``; the result is a
:class:`~ptac_cosim.trajectory.Trajectory`.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from .experiments import Experiment, experiment
from .fmu_build import DEFAULT_OUT
from .scenario import Scenario
from .simulation import HINT_FACTOR, simulate
from .trajectory import Trajectory

__all__ = ["run"]


def run(
    scenario: str | Path | Experiment,
    *,
    fmu_dir: Path = DEFAULT_OUT,
    progress: bool = False,
    system=None,
    csv: str | Path | None = None,
    notify: Callable[[str], None] | None = None,
    hint_factor: float = HINT_FACTOR,
    **options,
) -> Trajectory:
    """Co-simulate a scenario: controller FMU + plant FMU driven by the fmpy master.

    Parameters
    ----------
    scenario : str, Path, Scenario or Experiment
        A shipped scenario name or a scenario file (resolved with ``options``, the keywords of
        :func:`~ptac_cosim.experiments.experiment`: ``mode``, ``overrides``, ``schedule``,
        ``dtau``, ``h_max``, ``h``, ``discretisation``, ``target``, ``plant``, ``connect``,
        ``record``, ``check_conditions``); a scenario already resolved (options: the schedule
        settings and ``base``, :meth:`Experiment.from_scenario`); or an experiment (no options).
    fmu_dir, progress, system, csv, notify, hint_factor
        As :func:`~ptac_cosim.simulation.simulate`.

    Returns
    -------
    Trajectory

    Raises
    ------
    ParameterError, ScenarioError
        Invalid input — found before any FMU runs.
    ConfigurationError
        The FMUs cannot be wired.
    TypeError
        Options given with an Experiment.
    """
    if isinstance(scenario, Experiment):
        if options:
            raise TypeError(f"run(Experiment, ...): options {sorted(options)} belong in the experiment")
        exp = scenario
    elif isinstance(scenario, Scenario):  # resolved already: its schedule options only
        exp = Experiment.from_scenario(scenario, base=options.pop("base", None), **options)
    else:
        exp = experiment(scenario, **options)
    return simulate(
        exp, "cosim", fmu_dir=fmu_dir, progress=progress, system=system, csv=csv, notify=notify, hint_factor=hint_factor
    )
