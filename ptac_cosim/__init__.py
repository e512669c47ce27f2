"""ptac-cosim: robust adaptive prescribed-time control (Ye & Song) for FMI co-simulation.

    from ptac_cosim import experiment, simulate
    exp = experiment("wing-rock")            # the scenario read and resolved once
    run = simulate(exp)                      # the FMUs with the fmpy master -> Trajectory
    ref = simulate(exp, engine="reference")  # the monolithic reference -> Trajectory

Importing this package is light: it loads neither fmpy, sympy nor python-control (nor
:func:`experiment` and :func:`simulate` until first used). The numpy-only kernel (gain
functions, laws, estimators, plant dynamics, parameters, the clock) lives in
:mod:`ptac_cosim.core`; the symbolic synthesis in :mod:`ptac_cosim.synthesis`; the data flow
from a scenario to a trajectory and its metrics is described in ``docs/architecture.md``.
"""

from .config.version import __version__

__all__ = ["__version__", "experiment", "simulate", "Experiment", "Trajectory"]

_LAZY = {
    "experiment": ("config.experiment", "experiment"),
    "Experiment": ("config.experiment", "Experiment"),
    "simulate": ("engines.simulation", "simulate"),
    "Trajectory": ("results.trajectory", "Trajectory"),
}


def __getattr__(name: str):
    """The API's entry points, imported on first use (the package import stays light)."""
    if name not in _LAZY:
        raise AttributeError(f"module 'ptac_cosim' has no attribute {name!r}")
    from importlib import import_module

    module, attr = _LAZY[name]
    return getattr(import_module(f"ptac_cosim.{module}"), attr)


def __dir__() -> list[str]:
    return sorted([*globals(), *_LAZY])
