"""A scenario's co-simulation in one call: :func:`run` = :func:`~ptac_cosim.config.experiment.experiment`
then :func:`~ptac_cosim.engines.simulation.simulate`.

    from ptac_cosim import cosim
    traj = cosim.run("wing-rock", dtau=0.2)
    print(traj.summary())

which is ``simulate(experiment("wing-rock", dtau=0.2))``; the result is a
:class:`~ptac_cosim.results.trajectory.Trajectory`.
"""

from __future__ import annotations

import inspect
from pathlib import Path

from ..config.experiment import Experiment, experiment
from ..config.scenario import Scenario
from ..results.trajectory import Trajectory
from .simulation import simulate

__all__ = ["run"]

#: The keywords that go to :func:`~ptac_cosim.engines.simulation.simulate` (the rest describe the experiment).
_SIMULATE = frozenset(inspect.signature(simulate).parameters) - {"experiment", "engine", "options"}


def run(scenario: str | Path | Scenario | Experiment, **options) -> Trajectory:
    """Co-simulate a scenario: controller FMU + plant FMU driven by the fmpy master.

    Parameters
    ----------
    scenario : str, Path, Scenario or Experiment
        A shipped scenario name or a scenario file; a scenario already resolved; or an
        experiment.
    **options
        :func:`~ptac_cosim.engines.simulation.simulate`'s keywords (``fmu_dir``, ``progress``,
        ``system``, ``csv``, ``notify``, ``hint_factor``) and, for a file, those of
        :func:`~ptac_cosim.config.experiment.experiment` (``mode``, ``overrides``, ``schedule``,
        ``dtau``, ``h_max``, ``h``, ``discretisation``, ``target``, ``plant``, ``connect``,
        ``record``, ``check_conditions``) or, for a resolved scenario, the schedule settings and
        ``base`` (:meth:`~ptac_cosim.config.experiment.Experiment.from_scenario`).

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
        Experiment options given with an Experiment.
    """
    sim = {k: options.pop(k) for k in list(options) if k in _SIMULATE}
    if isinstance(scenario, Experiment):
        if options:
            raise TypeError(f"run(Experiment, ...): options {sorted(options)} belong in the experiment")
        exp = scenario
    elif isinstance(scenario, Scenario):  # resolved already: its schedule options only
        exp = Experiment.from_scenario(scenario, base=options.pop("base", None), **options)
    else:
        exp = experiment(scenario, **options)
    return simulate(exp, "cosim", **sim)
