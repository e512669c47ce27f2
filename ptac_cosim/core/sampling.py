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

from .clock import step_fraction
from .errors import ParameterError
from .stepping import GUARD_DTAU

__all__ = [
    "DEFAULT_ADAPT_NORM",
    "DEFAULT_H_MAX",
    "DEFAULT_HINT_LEVELS",
    "DEFAULT_STAGE_DTAU",
    "DISCRETISATIONS",
    "SamplingParams",
]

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

#: Default Δτ_s of the intermediate stages' implicit damping (:attr:`SamplingParams.stage_dtau`),
#: chosen by measurement (docs/discretisation.md): c = 1 − e^{−0.5} ≈ 0.39, the stages' damping
#: gains at most μ/c ≈ 2.5 μ.
DEFAULT_STAGE_DTAU = 0.5
#: Default ν of the step-aware estimators' normalisation (:attr:`SamplingParams.adapt_norm`).
DEFAULT_ADAPT_NORM = 0.1
#: Default number of halvings the contraction hint may take (:attr:`SamplingParams.hint_levels`).
DEFAULT_HINT_LEVELS = 12
#: The largest ``substeps``, ``chain_substeps`` and ``hint_levels`` :class:`SamplingParams` takes.
SUBSTEPS_MAX = 10000
CHAIN_SUBSTEPS_MAX = 1000
HINT_LEVELS_MAX = 60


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
    stage_dtau : float
        Δτ_s of the implicit discretisation's intermediate backstepping stages (Theorem 1): each
        stage's damping gain κ is taken implicitly over a τ-step of Δτ_s, κ → κ/(1 + h_s κ),
        h_s = (1 − e^{−Δτ_s})/μ (:meth:`stage_c`; :class:`~ptac_cosim.core.strict_feedback.StagedStrictFeedbackLaw`).
    adapt_norm : float
        ν ≥ 0 of the implicit discretisation's estimator normalisation: the increments of θ̂ and δ̂
        over a step h are divided by 1 + ν h ‖Γ‖∞ W (resp. 1 + ν h γ_δ W), W = Σ_i w_iᵀw_i
        (:func:`~ptac_cosim.core.stepping.estimator_increment`); 0 is the paper's update laws.
    hint_levels : int
        How many halvings of the τ step the implicit law's ``h_next`` may take to find a step whose
        predicted one-step contraction holds (:func:`~ptac_cosim.core.implicit.contraction_hint`).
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
    stage_dtau: float = DEFAULT_STAGE_DTAU
    adapt_norm: float = DEFAULT_ADAPT_NORM
    hint_levels: int = DEFAULT_HINT_LEVELS

    def __post_init__(self) -> None:
        if self.discretisation not in DISCRETISATIONS:
            raise ParameterError("discretisation", self.discretisation, f"must be one of {', '.join(DISCRETISATIONS)}")
        for name in ("dtau", "h_max", "gain_factor", "guard_dtau", "rho_max", "stage_dtau"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not (math.isfinite(v) and v > 0):
                raise ParameterError(name, v, "must be finite and > 0")
        v = self.adapt_norm
        if isinstance(v, bool) or not isinstance(v, int | float) or not (math.isfinite(v) and v >= 0):
            raise ParameterError("adapt_norm", v, "must be finite and >= 0")
        for name, top in (("substeps", SUBSTEPS_MAX), ("chain_substeps", CHAIN_SUBSTEPS_MAX)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or v != int(v) or not 1 <= v <= top:
                raise ParameterError(name, v, f"must be an integer in [1, {top}]")
            object.__setattr__(self, name, int(v))
        v = self.hint_levels
        if isinstance(v, bool) or not isinstance(v, int | float) or v != int(v) or not 0 <= v <= HINT_LEVELS_MAX:
            raise ParameterError("hint_levels", v, f"must be an integer in [0, {HINT_LEVELS_MAX}]")
        object.__setattr__(self, "hint_levels", int(v))
        object.__setattr__(self, "fixed_step_guard", bool(self.fixed_step_guard))

    @property
    def stage_c(self) -> float:
        """c = 1 − e^{−Δτ_s} of :attr:`stage_dtau`: the staged law's coefficient (h_s μ)."""
        return step_fraction(self.stage_dtau)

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
            :func:`ptac_cosim.fmus.variables.controller_table`); the keys of :meth:`names` are read,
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
