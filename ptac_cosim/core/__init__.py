"""The numpy-only kernel shared by the FMUs and the reference simulation.

Gain functions (:mod:`.gains`), parameters (:mod:`.params`), the laws (:mod:`.law`,
:mod:`.normal_form`, :mod:`.strict_feedback`, and the linear baseline :mod:`.linear`), the
plants (:mod:`.plants`; a plant from equations :mod:`.equations`), the prescribed-time
clock t ↔ τ (:mod:`.clock`) and what an FMU does inside a communication step
(:mod:`.stepping`; the sampled controller :mod:`.sampled`, its parameters :mod:`.sampling`
and its step-aware law :mod:`.implicit`).
Only relative imports inside, so the package can be bundled into an FMU under another name;
importing it imports every module at once, so that a bundled copy never needs its directory
again after the first import.
"""

from . import (
    clock,
    equations,
    errors,
    gains,
    implicit,
    law,
    laws,
    linear,
    normal_form,
    params,
    plants,
    sampled,
    sampling,
    stepping,
    strict_feedback,
)

__all__ = [
    "clock", "equations", "errors", "gains", "implicit", "law", "laws", "linear", "normal_form", "params", "plants",
    "sampled", "sampling", "stepping", "strict_feedback",
]
