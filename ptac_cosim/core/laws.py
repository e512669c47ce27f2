"""The law for a generated law module: Theorem 1 or 2, Hua et al.'s reduction, or the linear baseline."""

from __future__ import annotations

from collections.abc import Callable
from types import ModuleType

from .law import AdaptiveLaw
from .linear import LinearFeedbackLaw
from .normal_form import NormalFormLaw
from .params import ControllerParams
from .strict_feedback import HuaLaw, StrictFeedbackLaw

__all__ = ["law_from_module", "LAW_FORMS"]

#: The law class of each controller form (a generated module's ``FORM``): the registry
#: :func:`law_from_module` looks the form up in.
LAW_FORMS: dict[str, Callable[[ModuleType, ControllerParams], AdaptiveLaw]] = {
    "normal": NormalFormLaw.from_module,
    "strict-feedback": StrictFeedbackLaw,
    "hua": HuaLaw,
    "linear": LinearFeedbackLaw.from_module,
}


def law_from_module(module: ModuleType, params: ControllerParams) -> AdaptiveLaw:
    """Build the law a generated module (``FORM``, ``N``, ``Q``, ...) stands for.

    Raises
    ------
    ParameterError
        If the parameters do not fit the module (n, q) or break a theorem condition.
    """
    make = LAW_FORMS.get(module.FORM)
    if make is None:
        raise ValueError(f"law module {module.__name__}: unknown FORM {module.FORM!r} (known: {', '.join(LAW_FORMS)})")
    return make(module, params)
