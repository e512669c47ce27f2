"""Theorem 1: the strict-feedback law (TABLE I, right column), from a generated module.

The backstepping design with two tuning functions (α_i [alpha-i], Ψ [Psi], K [K],
[d_theta], [update law of delta], [d_rho]) is derived symbolically at build time by
:mod:`ptac_cosim.synthesis`, which writes a plain numpy module with
``evaluate(x, theta_hat, delta_hat, mu, eps, k, Gamma, gamma_delta)``. This class wraps such a
module into the common :class:`~ptac_cosim.core.law.AdaptiveLaw` interface (u = ρ̂ ū, ρ̂̇,
non-stop implementation).

This module is numpy-only: it is bundled into the controller FMU next to the generated law.
"""

from __future__ import annotations

from types import ModuleType

import numpy as np

from .law import AdaptiveLaw
from .params import ControllerParams

__all__ = ["StrictFeedbackLaw", "StagedStrictFeedbackLaw", "HuaLaw"]


class StrictFeedbackLaw(AdaptiveLaw):
    """The Theorem 1 controller and estimators, evaluated by a generated law module.

    Parameters
    ----------
    module : module
        A law module emitted by :func:`ptac_cosim.synthesis.synthesize` with
        ``FORM == "strict-feedback"``.
    params : ControllerParams
        Design parameters (k_1..k_n, Γ, γ_δ, γ_ρ, ε, ...).

    Notes
    -----
    Paper: Theorem 1 and TABLE I; SPEC "Theorem 1 — strict feedback".
    """

    form = "strict-feedback"
    step_aware = True
    estimates_enter_e = True

    def __init__(self, module: ModuleType, params: ControllerParams) -> None:
        if module.FORM != self.form:
            raise ValueError(f"law module {module.__name__} is {module.FORM!r}, not {self.form!r}")
        super().__init__(params, int(module.N), int(module.Q))
        self.module = module
        self.mu_order = int(module.MU_ORDER)
        self._point = getattr(module, "evaluate_point", None)  # absent from older cached modules
        self._regressors_point = getattr(module, "regressors_point", None)

    @property
    def diagnostic_names(self) -> tuple[str, ...]:
        return tuple(f"z{i + 1}" for i in range(self.n))

    def _evaluate(self, x, theta_hat, delta_hat, mu, eps):  # noqa: D102 (see base class)
        out = self.module.evaluate(x, theta_hat, delta_hat, mu, eps, self._k, self._gamma, self.params.gamma_delta)
        z = np.asarray(out["z"], dtype=float)
        return (
            np.asarray(out["ubar"], dtype=float),
            np.asarray(out["gain"], dtype=float),
            z,
            np.asarray(out["theta_hat_dot"], dtype=float),
            np.asarray(out["delta_hat_dot"], dtype=float),
        )

    def _evaluate_point(self, x, theta_hat, delta_hat, mu, eps):  # noqa: D102 (see base class)
        if self._point is None:
            return super()._evaluate_point(x, theta_hat, delta_hat, mu, eps)
        z, ubar, gain, theta_dot, delta_dot, *extra = self._point(
            x, theta_hat, delta_hat, mu, eps, self._k_list, self._gamma_list, self.params.gamma_delta
        )
        return (ubar, gain, z, theta_dot, delta_dot, *extra)

    def staged(self, stage_c: float) -> AdaptiveLaw:  # noqa: D102 (see base class)
        if not getattr(self.module, "HAS_STAGED", False):
            raise ValueError(f"law module {self.module.__name__} has no staged law (synthesised before it existed)")
        # the same law with the staged evaluation: its parameters were checked (and a violated
        # condition warned about) once, when this law was made
        law = StagedStrictFeedbackLaw.__new__(StagedStrictFeedbackLaw)
        law.__dict__.update(self.__dict__)
        law.stage_c = StagedStrictFeedbackLaw.check_stage_c(stage_c)
        return law

    def drift_point(self, x, theta_hat):  # noqa: D102 (see base class)
        if self._regressors_point is None:
            phi = np.asarray(self.module.regressors(np.asarray(x, dtype=float)), dtype=float).tolist()
        else:
            phi = self._regressors_point(x)
        n = self.n
        return [
            sum(float(v) * th for v, th in zip(phi[i], theta_hat, strict=True)) + (x[i + 1] if i < n - 1 else 0.0)
            for i in range(n)
        ]


class StagedStrictFeedbackLaw(StrictFeedbackLaw):
    """The Theorem 1 law as the step-aware sampled controller evaluates it (the staged law).

    Each intermediate stage's nonlinear damping δ̂ z_i w_iᵀw_i/N_i is evaluated implicitly
    over the stage's τ-step: its gain κ_i = δ̂ w_iᵀw_i/N_i becomes κ_i/(1 + c κ_i/μ), i.e. at
    most μ/c, so that the next stage's Ψ (which differentiates α_i) does not grow beyond what a
    held step resolves (docs/discretisation.md, "Every stage step-aware"). The last stage is
    the step-aware law's own (:mod:`~ptac_cosim.core.implicit`). The point evaluation also
    returns the regressor energy W = Σ_i w_iᵀw_i (:attr:`PointOutput.wsum`).

    Parameters
    ----------
    module : module
        A strict-feedback law module with ``HAS_STAGED`` (``evaluate_staged``,
        ``evaluate_point_staged``).
    params : ControllerParams
    stage_c : float
        c = 1 − e^{−Δτ_s} ∈ [0, 1): c = 0 is the paper's law (to rounding).

    Notes
    -----
    Paper: [alpha1], [alpha-i] with the damping term v_i's gain made implicit; the δ̂-free parts
    and the estimators' tuning functions are the paper's.
    """

    def __init__(self, module: ModuleType, params: ControllerParams, stage_c: float) -> None:
        super().__init__(module, params)
        self.stage_c = self.check_stage_c(stage_c)

    @staticmethod
    def check_stage_c(stage_c: float) -> float:
        """``stage_c`` as a float, refused (ValueError) outside [0, 1)."""
        c = float(stage_c)
        if not 0.0 <= c < 1.0:
            raise ValueError(f"stage_c = {stage_c!r}: must be in [0, 1) (1 - exp(-stage_dtau))")
        return c

    def staged(self, stage_c: float) -> AdaptiveLaw:  # noqa: D102 (see base class)
        if float(stage_c) == self.stage_c:
            return self
        law = StagedStrictFeedbackLaw.__new__(StagedStrictFeedbackLaw)
        law.__dict__.update(self.__dict__)
        law.stage_c = self.check_stage_c(stage_c)
        return law

    def _evaluate(self, x, theta_hat, delta_hat, mu, eps):  # noqa: D102 (see base class)
        out = self.module.evaluate_staged(
            x, theta_hat, delta_hat, mu, eps, self._k, self._gamma, self.params.gamma_delta, self.stage_c
        )
        return (
            np.asarray(out["ubar"], dtype=float),
            np.asarray(out["gain"], dtype=float),
            np.asarray(out["z"], dtype=float),
            np.asarray(out["theta_hat_dot"], dtype=float),
            np.asarray(out["delta_hat_dot"], dtype=float),
        )

    def _evaluate_point(self, x, theta_hat, delta_hat, mu, eps):  # noqa: D102 (see base class)
        z, ubar, gain, theta_dot, delta_dot, psi, wnwn, wsum = self.module.evaluate_point_staged(
            x, theta_hat, delta_hat, mu, eps, self._k_list, self._gamma_list, self.params.gamma_delta, self.stage_c
        )
        return (ubar, gain, z, theta_dot, delta_dot, psi, wnwn, wsum)


class HuaLaw(StrictFeedbackLaw):
    """Hua et al.'s time-invariant prescribed-time controller, the reduction of Theorem 1.

    The paper's remark after [dVntau_mid]: with v_i ≡ 0 in [alpha1], [alpha2], [alpha-i] (no
    δ̂ terms, no nonlinear damping) and the certainty-equivalence control

        ū = −k_n μ z_n − Ψ,   Ψ = z_{n−1} + w_nᵀθ̂ + f_on − Ψ_θ   (k_n > n),

    the Theorem 1 design reduces to [Hua et al., Theorem 2], which assumes θ constant and b
    known. The law module comes from the same synthesis (spec form ``"hua"``); here u = ρ̂(0) ū
    with ρ̂(0) = 1/b the known gain's inverse, γ_ρ = 0, and δ̂ unused (δ̂̇ = 0).

    Notes
    -----
    ``gain`` (the K output) is k_n μ, the part of the feedback the step-size rules scale with.
    """

    form = "hua"
    adapts_rho = False
    step_aware = False  # ū = −k_n μ z_n − Ψ: no damping terms to take at the step's end

    def staged(self, stage_c: float) -> AdaptiveLaw:  # noqa: D102 (see base class)
        return self  # emulated only: no staged variant
