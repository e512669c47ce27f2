"""The common shape of the two adaptive laws: u = ρ̂ ū, the three estimators, non-stop.

Both laws (Theorem 1, strict feedback; Theorem 2, normal form) share

* the control u = ρ̂ ū with ū = −K z_n (K > 0 the total feedback gain, [K]);
* the estimator state ``est = [θ̂_1..θ̂_q, δ̂, ρ̂]`` and its right-hand side, with
  ρ̂̇ = −γ_ρ sgn(b) z_n ū ([d_rho], [update-normal]);
* the non-stop implementation (Remark [implementation], [new controller]): for the
  prescribed-time mode, u = 0 and the estimators are frozen for t ≥ T.

A subclass fills in one method, :meth:`AdaptiveLaw._evaluate`, from μ^(j)(t), ε^(j)(t).
Everything is vectorised: ``t`` of shape ``S``, ``x`` of shape ``(n,) + S`` and ``est`` of
shape ``(q + 2,) + S`` evaluate the law at every point at once.

When the law is off (t ≥ T), u, ū, K, μ and the diagnostics (s or z) all read 0.

This module is numpy-only: it is bundled into the controller FMU.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .errors import ParameterError
from .params import ControllerParams

__all__ = ["AdaptiveLaw", "LawOutput", "PointOutput", "estimate_names"]


@dataclass(frozen=True)
class LawOutput:
    """Everything a law computes at (t, x, est); arrays broadcast over the points.

    Attributes
    ----------
    u : ndarray
        Control input u = ρ̂ ū (0 when the law is off).
    ubar : ndarray
        ū = −K z_n.
    gain : ndarray
        Total feedback gain K of [K] / [u-normal] (ū = −K z_n).
    mu : ndarray
        μ(t) (0 when the law is off).
    diag : ndarray
        s_n (shape ``(1,) + S``, normal form) or z_1..z_n (shape ``(n,) + S``).
    est_dot : ndarray
        [θ̂̇, δ̂̇, ρ̂̇], shape ``(q + 2,) + S`` (0 when the law is off).
    active : ndarray of bool
        Whether the law is on (t < horizon).
    """

    u: np.ndarray
    ubar: np.ndarray
    gain: np.ndarray
    mu: np.ndarray
    diag: np.ndarray
    est_dot: np.ndarray
    active: np.ndarray


class PointOutput(NamedTuple):
    """:class:`LawOutput` at one point, in Python floats (:meth:`AdaptiveLaw.evaluate_point`).

    ``psi`` and ``ff`` are the two factors of the nonlinear damping of ū ([u-normal], [K]):
    ψ (Ψ for Theorem 1) and φᵀφ (w_nᵀw_n), so that K = k_n μ + δ̂ ff/√(e²ff + ε²) +
    ψ²/√(e²ψ² + ε²) with e = ``diag[-1]``. NaN where the law has no such terms or the float
    path fell back to the vector one; the step-aware discretisation
    (:mod:`~ptac_cosim.core.sampled`) reads them. ``wsum`` is the regressor energy
    W = Σ_i w_iᵀw_i of the stages whose coordinates the estimates move (the staged Theorem 1
    law, :meth:`AdaptiveLaw.staged`); 0 where the estimates move none (Theorem 2: s does not
    depend on them). The step-aware estimators are normalised with it.
    """

    u: float
    ubar: float
    gain: float
    mu: float
    diag: list[float]
    est_dot: list[float]
    active: bool
    psi: float = math.nan
    ff: float = math.nan
    wsum: float = 0.0


def estimate_names(q: int) -> tuple[str, ...]:
    """The estimates' names, in the estimator state's order: θ̂_1..θ̂_q, δ̂, ρ̂ (the update laws
    [update-normal] of Theorem 2 and TABLE I of Theorem 1) — the FMU outputs and the
    trajectories' columns."""
    return (*(f"theta_hat_{i + 1}" for i in range(q)), "delta_hat", "rho_hat")


class AdaptiveLaw:
    """Base class of the Theorem 1 and Theorem 2 laws.

    Parameters
    ----------
    params : ControllerParams
        Validated design parameters; the theorem conditions for this law's form, n and q
        are checked here (raising unless ``params.check_conditions`` is False).
    n, q : int
        System order and number of unknown parameters.
    """

    form: str = ""
    #: Highest derivative order of μ and ε the law needs.
    mu_order: int = 0
    #: Whether ρ̂ adapts ([d_rho]). The comparison laws (Hua et al.'s reduction, the linear
    #: baseline) take b as known: u = ρ̂(0) ū with ρ̂(0) = 1/b fixed, so they need γ_ρ = 0.
    adapts_rho: bool = True
    #: Whether the law has the form ū = −(k_n μ + δ̂ ff/N + ψ²/√(e²ψ² + ε²)) e and a nominal
    #: drift (:meth:`drift_point`): what the step-aware discretisation needs.
    step_aware: bool = False
    #: Whether the driven coordinate e (``diag[-1]``) depends on the estimates (Theorem 1's z_n,
    #: through the virtual controls; not Theorem 2's s): the step hint then takes e at the
    #: step's end with the estimates updated there.
    estimates_enter_e: bool = False
    #: :func:`~ptac_cosim.core.implicit.chain_state` written out for this law,
    #: ``(h, x, theta_hat, bu, substeps) -> x(h)``, or None (the generic RK4 of :meth:`drift_point`).
    chain_point = None

    def __init__(self, params: ControllerParams, n: int, q: int) -> None:
        if not self.adapts_rho and params.gamma_rho != 0:
            raise ParameterError(
                "gamma_rho",
                params.gamma_rho,
                f"must be 0 for form {self.form!r} (b is known: u = rho_hat0 * ubar, rho_hat0 = 1/b fixed)",
            )
        params.check_theorem(self.form, n, q)
        self.params = params
        self.n = n
        self.q = q
        self._gamma = params.gamma_matrix
        self._k = np.asarray(params.k, dtype=float)
        self._k_list = [float(v) for v in params.k]
        self._gamma_list = [[float(v) for v in row] for row in self._gamma]
        #: ‖Γ‖∞, the largest absolute row sum of Γ (the step-aware estimators' normalisation)
        self.gamma_norm = max((sum(abs(v) for v in row) for row in self._gamma_list), default=0.0)

    @property
    def diagnostic_names(self) -> tuple[str, ...]:
        """Names of the rows of :attr:`LawOutput.diag` (``("s",)`` or ``("z1", ..., "zn")``)."""
        raise NotImplementedError

    @property
    def estimate_names(self) -> tuple[str, ...]:
        """Names of the estimator states, in ``est`` order (:func:`estimate_names`)."""
        return estimate_names(self.q)

    def _evaluate(
        self,
        x: np.ndarray,
        theta_hat: np.ndarray,
        delta_hat: np.ndarray,
        mu: np.ndarray,
        eps: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Return ``(ubar, gain, diag, theta_hat_dot, delta_hat_dot)`` for an active law."""
        raise NotImplementedError

    def evaluate(self, t: np.ndarray | float, x: np.ndarray, est: np.ndarray) -> LawOutput:
        """Evaluate the law and the estimator right-hand sides at (t, x, est).

        Parameters
        ----------
        t : float or ndarray, shape S
        x : ndarray, shape ``(n,) + S``
        est : ndarray, shape ``(q + 2,) + S`` — [θ̂, δ̂, ρ̂]

        Notes
        -----
        Where the law's terms overflow (a state driven far out), the values are inf or nan, as
        IEEE arithmetic gives them, without a RuntimeWarning: every caller checks the results
        for finiteness (the FMUs refuse a non-finite u or estimate with a logged reason, the
        reference and the master stop the run), so the warning would only repeat that.
        """
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            return self._evaluate_vector(t, x, est)

    def _evaluate_vector(self, t, x, est) -> LawOutput:
        p = self.params
        t = np.asarray(t, dtype=float)
        x = np.asarray(x, dtype=float)
        est = np.asarray(est, dtype=float)
        active = p.gain.is_active(t)
        t_on = np.where(active, t, 0.0)
        mu = p.gain.mu_derivatives(t_on, self.mu_order)
        eps = p.gain.eps_derivatives(t_on, self.mu_order)
        q = self.q
        theta_hat, delta_hat, rho_hat = est[:q], est[q], est[q + 1]
        ubar, gain, diag, theta_dot, delta_dot = self._evaluate(x, theta_hat, delta_hat, mu, eps)
        rho_dot = -p.gamma_rho * p.b_sign * diag[-1] * ubar
        est_dot = np.concatenate([theta_dot, np.asarray(delta_dot)[None], np.asarray(rho_dot)[None]], axis=0)
        zero = 0.0
        return LawOutput(
            u=np.where(active, rho_hat * ubar, zero),
            ubar=np.where(active, ubar, zero),
            gain=np.where(active, gain, zero),
            mu=np.where(active, mu[0], zero),
            diag=np.where(active, diag, zero),
            est_dot=np.where(active, est_dot, zero),
            active=active,
        )

    def staged(self, stage_c: float) -> AdaptiveLaw:
        """The law the step-aware sampled controller evaluates, with stage coefficient ``stage_c``.

        A law with intermediate backstepping stages (Theorem 1) returns its staged variant
        (each stage's damping gain implicit over a τ-step, :mod:`ptac_cosim.synthesis.backstepping`);
        a law without them (Theorem 2, the comparison laws) is its own staged law.

        Parameters
        ----------
        stage_c : float
            c = 1 − e^{−Δτ_s} ≥ 0 of the stages' τ-step Δτ_s (0 keeps the paper's stages).
        """
        return self

    def drift_point(self, x: list[float], theta_hat: list[float]) -> list[float]:
        """ẋ of the design model with u = 0 and θ = θ̂: [φ_iᵀθ̂ + x_{i+1}]_{i<n}, φ_nᵀθ̂.

        The nominal chain the step-aware discretisation predicts the coming step on
        ([system] with θ(t) → θ̂; b enters separately as b_lower·sgn(b)·u).
        """
        raise NotImplementedError(f"form {self.form!r} has no nominal drift")

    def _evaluate_point(
        self, x: list[float], theta_hat: list[float], delta_hat: float, mu: list[float], eps: list[float]
    ) -> tuple:
        """:meth:`_evaluate` at one point in Python floats; this default goes through it.

        Returns ``(ubar, gain, diag, theta_hat_dot, delta_hat_dot)``, optionally followed by
        ``(psi, ff)`` (see :class:`PointOutput`). Subclasses with a float implementation
        override it; it may raise ArithmeticError or ValueError (overflow, a domain error),
        and :meth:`evaluate_point` then falls back.
        """
        ubar, gain, diag, theta_dot, delta_dot = self._evaluate(
            np.asarray(x, dtype=float),
            np.asarray(theta_hat, dtype=float),
            np.asarray(delta_hat, dtype=float),
            np.asarray(mu, dtype=float),
            np.asarray(eps, dtype=float),
        )
        return float(ubar), float(gain), [float(v) for v in diag], [float(v) for v in theta_dot], float(delta_dot)

    def evaluate_point(self, t: float, x, est) -> PointOutput:
        """:meth:`evaluate` at one point (floats, sequences of floats), in Python floats.

        The same values as :meth:`evaluate` to rounding; an order of magnitude faster for one
        point — what the controller FMU and the estimator integrator evaluate. Non-finite
        intermediate values (where a float path would raise) give what :meth:`evaluate` gives.
        """
        return self._point_floats(float(t), list(map(float, x)), list(map(float, est)))

    def _point_floats(self, t: float, x: list[float], est: list[float]) -> PointOutput:
        """:meth:`evaluate_point` of a float t and lists of floats x, est (not converted again)."""
        p = self.params
        q = self.q
        if not t < p.gain.horizon:
            return PointOutput(0.0, 0.0, 0.0, 0.0, [0.0] * len(self.diagnostic_names), [0.0] * (q + 2), False)
        theta_hat, delta_hat, rho_hat = est[:q], est[q], est[q + 1]
        try:
            mu = p.gain.mu_point(t, self.mu_order)
            eps = p.gain.eps_point(t, self.mu_order)
            ubar, gain, diag, theta_dot, delta_dot, *extra = self._evaluate_point(x, theta_hat, delta_hat, mu, eps)
        except (ArithmeticError, ValueError):
            out = self.evaluate(t, np.asarray(x), np.asarray(est))
            return PointOutput(
                float(out.u),
                float(out.ubar),
                float(out.gain),
                float(out.mu),
                [float(v) for v in out.diag],
                [float(v) for v in out.est_dot],
                bool(out.active),
            )
        rho_dot = -p.gamma_rho * p.b_sign * diag[-1] * ubar
        return PointOutput(rho_hat * ubar, ubar, gain, mu[0], diag, [*theta_dot, delta_dot, rho_dot], True, *extra)

    def rates_points(self, times: list[float], x: list[float], est: list[float]) -> tuple[list[list[float]], float]:
        """The estimators' rates at each of ``times`` for one x and one est (floats), and W at the last.

        ``[evaluate_point(t, x, est).est_dot for t in times]`` and the last point's
        :attr:`PointOutput.wsum` (the step-aware estimator increment's Simpson nodes): the same
        numbers; a law may compute the parts that do not depend on t once.
        """
        outs = [self._point_floats(t, x, est) for t in times]
        return [out.est_dot for out in outs], outs[-1].wsum

    def driven_point(self, t: float, x, est) -> float:
        """The driven coordinate e at one point: ``diag[-1]`` of :meth:`evaluate_point`, as a float.

        The same number; a law whose e needs less than the whole evaluation (Theorem 2's
        s = Σ c_j(t) x_j) computes only that.
        """
        return float(self.evaluate_point(t, x, est).diag[-1])

    def control(self, t: np.ndarray | float, x: np.ndarray, est: np.ndarray) -> np.ndarray:
        """u(t, x, est) ([new controller])."""
        return self.evaluate(t, x, est).u

    def estimator_rhs(self, t: np.ndarray | float, x: np.ndarray, est: np.ndarray) -> np.ndarray:
        """d/dt [θ̂, δ̂, ρ̂] at (t, x, est), frozen (zero) when the law is off."""
        return self.evaluate(t, x, est).est_dot
