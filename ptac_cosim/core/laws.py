"""The law for a generated law module: Theorem 1 or 2, Hua et al.'s reduction, or the linear baseline."""

from __future__ import annotations

from types import ModuleType

from .law import AdaptiveLaw
from .linear import LinearFeedbackLaw
from .normal_form import NormalFormLaw
from .params import ControllerParams
from .strict_feedback import HuaLaw, StrictFeedbackLaw

__all__ = ["law_from_module"]


def law_from_module(module: ModuleType, params: ControllerParams) -> AdaptiveLaw:
    """Build the law a generated module (``FORM``, ``N``, ``Q``, ...) stands for.

    Raises
    ------
    ParameterError
        If the parameters do not fit the module (n, q) or break a theorem condition.
    """
    if module.FORM == "normal":
        return NormalFormLaw.from_module(module, params)
    if module.FORM == "strict-feedback":
        return StrictFeedbackLaw(module, params)
    if module.FORM == "hua":
        return HuaLaw(module, params)
    if module.FORM == "linear":
        return LinearFeedbackLaw.from_module(module, params)
    raise ValueError(f"law module {module.__name__}: unknown FORM {module.FORM!r}")
