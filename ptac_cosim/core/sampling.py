"""The controller's sampling parameters: its discretisation and the rules of its ``h_next``.

:class:`SamplingParams` is the part of the controller FMU's parameters that is not the law's
(:class:`~ptac_cosim.core.params.ControllerParams`): how the continuous law is turned into a
held u and how the estimators move between samples (:data:`DISCRETISATIONS`, see
:mod:`~ptac_cosim.core.sampled`), and the step the controller recommends
(:func:`~ptac_cosim.core.stepping.recommended_step`). Re-exported by :mod:`.sampled`.

numpy-free: bundled into the controller FMU.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields

from .errors import ParameterError
from .stepping import GUARD_DTAU

__all__ = ["DEFAULT_H_MAX", "DISCRETISATIONS", "SamplingParams"]

#: The discretisations of the law (:mod:`~ptac_cosim.core.sampled`); the first is the default.
DISCRETISATIONS = ("implicit", "emulation")

#: The default largest communication step h_max (s), the one value of it: the controller's
#: :attr:`SamplingParams.h_max` (the largest ``h_next`` it recommends, also once the law is off,
#: and its first step prediction), hence the controller FMUs' ``h_max`` start value and
#: DefaultExperiment stepSize (pythonfmu and native, through the variable table), and the
#: co-simulation's default ``[cosim] h_max`` (``scenario.DEFAULTS["cosim.h_max"]``). The
#: τ-uniform schedule steps h = min(h_max, (T − t)(1 − e^{−Δτ})), so h_max bounds its steps
#: until T − t ≤ h_max/(1 − e^{−Δτ}).
DEFAULT_H_MAX = 0.02


@dataclass(frozen=True)
class SamplingParams:
    """How the controller is sampled: its discretisation and its step rules, validated once.

    Parameters
    ----------
    discretisation : {"implicit", "emulation"}
        The held u and the estimators between samples (:mod:`~ptac_cosim.core.sampled`).
    dtau, h_max, gain_factor : float
        The ``h_next`` rules (:func:`~ptac_cosim.core.stepping.recommended_step`); ``dtau`` and
        ``h_max`` also give the implicit law's first step prediction. ``h_max`` defaults to
        :data:`DEFAULT_H_MAX`.
    substeps : int
        Minimum RK4 sub-steps of the estimators per communication step.
    fixed_step_guard : bool
        Whether the fixed-step guard may end the prescribed-time phase early.
    guard_dtau : float
        The guard's Δτ limit.
    rho_max : float
        Projection bound of |ρ̂| in the implicit discretisation (> |ρ̂(0)|).
    chain_substeps : int
        RK4 sub-steps of the nominal-chain prediction.
    """

    discretisation: str = DISCRETISATIONS[0]
    dtau: float = 0.05
    h_max: float = DEFAULT_H_MAX
    gain_factor: float = 0.5
    substeps: int = 1
    fixed_step_guard: bool = True
    guard_dtau: float = GUARD_DTAU
    rho_max: float = 1e3
    chain_substeps: int = 4

    def __post_init__(self) -> None:
        if self.discretisation not in DISCRETISATIONS:
            raise ParameterError("discretisation", self.discretisation, f"must be one of {', '.join(DISCRETISATIONS)}")
        for name in ("dtau", "h_max", "gain_factor", "guard_dtau", "rho_max"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not (math.isfinite(v) and v > 0):
                raise ParameterError(name, v, "must be finite and > 0")
        for name, top in (("substeps", 10000), ("chain_substeps", 1000)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or v != int(v) or not 1 <= v <= top:
                raise ParameterError(name, v, f"must be an integer in [1, {top}]")
            object.__setattr__(self, name, int(v))
        object.__setattr__(self, "fixed_step_guard", bool(self.fixed_step_guard))

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """The parameter names, in declaration order (the FMU's stepping parameters)."""
        return tuple(f.name for f in fields(cls))

    @classmethod
    def from_fmu_values(cls, values: Mapping[str, object]) -> SamplingParams:
        """The sampling parameters of a controller FMU from its parameter values.

        Parameters
        ----------
        values : mapping
            The FMU's parameter values by FMI name (the controller FMU's variables,
            :func:`ptac_cosim.fmu_vars.controller_table`); the keys of :meth:`names` are read,
            every other key (the law's parameters) is ignored.

        Returns
        -------
        SamplingParams

        Raises
        ------
        ParameterError
            A value breaks its rule (the message names the parameter).
        KeyError
            A sampling parameter is missing from ``values``.
        """
        return cls(**{name: values[name] for name in cls.names()})
