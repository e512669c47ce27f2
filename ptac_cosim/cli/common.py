"""What the sub-commands share: the usage error, the user errors, the mode order."""

from __future__ import annotations

from ..core.errors import ExpressionError, ParameterError

__all__ = ["UsageError", "user_errors", "MODE_ORDER", "check_steps", "scenario_overrides"]

MODE_ORDER = ("prescribed", "super-exponential", "exponential", "asymptotic")


class UsageError(Exception):
    """A command line that cannot be run as given (one line, exit status 2)."""


def user_errors() -> tuple[type[Exception], ...]:
    """The exceptions that are the user's input, not a bug: one line and exit status 2."""
    from ..compare.baselines import DesignError
    from ..config.errors import ScenarioError
    from ..ssp.files import SspError

    return (ParameterError, ExpressionError, ScenarioError, DesignError, UsageError, SspError)


def check_steps(args) -> None:
    """``--dtau``, ``--h-max``, ``--h``: finite and > 0 when given.

    Raises
    ------
    ParameterError
        Naming the option, its value and the rule.
    """
    for name in ("dtau", "h_max", "h"):
        value = getattr(args, name)
        if value is not None and not (value > 0 and value < float("inf")):
            raise ParameterError(f"--{name.replace('_', '-')}", value, "must be finite and > 0")


def scenario_overrides(args) -> list:
    """The ``--set`` values, with ``--delta`` (checked: :func:`~ptac_cosim.core.clock.check_delta`)
    as ``simulation.delta``."""
    from ..core.clock import check_delta

    delta = getattr(args, "delta", None)
    if delta is None:
        return list(args.overrides)
    return [*args.overrides, ("simulation.delta", check_delta("--delta", delta))]
