"""Exceptions and warnings shared by every part of ptac-cosim (numpy-free, import-light)."""

from __future__ import annotations

__all__ = ["ParameterError", "ExpressionError", "ConditionWarning"]


class ParameterError(ValueError):
    """A parameter value is invalid.

    The message names the parameter, the offending value and the rule it broke, e.g.
    ``T = -1.0: must be finite and > 0``.

    Parameters
    ----------
    name : str
        Name of the parameter, as the user spells it (``"T"``, ``"k[2]"``, ``"Gamma"``).
    value : object
        The offending value.
    rule : str
        The rule that the value broke, phrased as a requirement.
    """

    def __init__(self, name: str, value: object, rule: str) -> None:
        self.name = name
        self.value = value
        self.rule = rule
        super().__init__(f"{name} = {value!r}: {rule}")


class ExpressionError(ValueError):
    """A user expression (a regressor component) uses a construct outside the whitelist.

    The message shows the expression and the offending token.
    """

    def __init__(self, expression: str, token: str, reason: str) -> None:
        self.expression = expression
        self.token = token
        self.reason = reason
        super().__init__(f"in expression {expression!r}: {reason}: {token!r}")


class ConditionWarning(UserWarning):
    """A sufficient condition of Theorem 1 or 2 is violated and the caller opted out of the error."""
