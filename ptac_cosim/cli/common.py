"""What the sub-commands share: the usage error, the user errors, the mode order."""

from __future__ import annotations

from ..core.errors import ExpressionError, ParameterError

__all__ = ["UsageError", "user_errors", "MODE_ORDER"]

MODE_ORDER = ("prescribed", "super-exponential", "exponential", "asymptotic")


class UsageError(Exception):
    """A command line that cannot be run as given (one line, exit status 2)."""


def user_errors() -> tuple[type[Exception], ...]:
    """The exceptions that are the user's input, not a bug: one line and exit status 2."""
    from ..baselines import DesignError
    from ..scenario import ScenarioError
    from ..ssp import SspError

    return (ParameterError, ExpressionError, ScenarioError, DesignError, UsageError, SspError)
