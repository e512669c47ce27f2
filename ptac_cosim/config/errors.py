"""The errors of a run's configuration, in one module.

:class:`ScenarioError` — a scenario (or campaign spec) cannot be found, read or overridden as
asked; :class:`ConfigurationError` — the FMUs cannot be wired or set as asked (an unknown
instance or variable, a wrong causality, a plant FMU that is not readable);
:class:`~ptac_cosim.core.errors.ParameterError` — a value breaks a rule (it lives in the kernel,
which the FMUs bundle, and is handed on here). Every layer above this one raises these, and the
command line turns each into one line on stderr and exit status 2.
"""

from __future__ import annotations

from ..core.errors import ParameterError

__all__ = ["ScenarioError", "ConfigurationError", "ParameterError"]


class ScenarioError(ValueError):
    """A scenario cannot be found, read or overridden as asked."""


class ConfigurationError(ValueError):
    """The system cannot be wired as asked (unknown instance or variable, wrong causality)."""
