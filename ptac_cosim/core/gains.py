"""Gain functions μ(t) and robustness functions ε(t) of the four convergence modes.

Every time dependence of the designs of Theorems 1 and 2 enters through the gain function
μ(t) and the robustness function ε(t) (SPEC, "Gain function μ(t) — the four modes"):

================  =======================  ==========================  =========
mode              μ(t)                     μ^(j)(t)                    horizon
================  =======================  ==========================  =========
prescribed        1 / (T − t)              j! μ^(j+1)                  t < T
exponential       exp(a t)                 a^j μ                       ∞
super-exponential exp(exp(c t))            P_j(e^{ct}) μ (see below)   ∞
asymptotic        1                        0 (j ≥ 1)                   ∞
================  =======================  ==========================  =========

For the super-exponential mode, with g = e^{ct}, μ^(j) = P_j(g) μ where P_0 = 1 and
P_{j+1}(g) = c g (P_j'(g) + P_j(g)), exact polynomials (no finite differences).

ε(t) = ε₀ exp(−λ t), so ε^(j) = (−λ)^j ε. The paper's Table 2 prints ε = exp(0.1 t) for the
three infinite-horizon modes, but Corollaries 3–4 require ∫₀^∞ ε dt < ∞; the decaying form
ε₀ exp(−0.1 t) is what satisfies the theory and is the default there (λ = 0.1, ε₀ = 1). The
prescribed-time mode uses a constant ε (λ = 0, ε₀ = 0.1 in the paper's examples).

This module is numpy-only: it is bundled into the controller FMU.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .errors import ParameterError

__all__ = ["MODES", "GainFunction", "check_finite"]

MODES = ("prescribed", "exponential", "super-exponential", "asymptotic")

#: Default exponent rate per mode (a for exponential, c for super-exponential).
DEFAULT_RATE = {"prescribed": 0.0, "exponential": 1.0, "super-exponential": 0.1, "asymptotic": 0.0}


def check_finite(name: str, value: float) -> float:
    """Return ``float(value)`` or raise :class:`ParameterError` if it is not a finite real."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(name, value, "must be a real number") from None
    if not math.isfinite(v):
        raise ParameterError(name, value, "must be finite")
    return v


@dataclass(frozen=True)
class GainFunction:
    """The gain function μ(t) and robustness function ε(t) of one convergence mode.

    Parameters
    ----------
    mode : {"prescribed", "exponential", "super-exponential", "asymptotic"}
        Convergence mode (paper: Theorem 2, Corollaries 3–4, Remark 9, Table 2).
    T : float
        Prescribed settling time, > 0. Used only by the prescribed-time mode.
    rate : float, optional
        Exponent rate: ``a`` of μ = exp(a t) (default 1) or ``c`` of μ = exp(exp(c t))
        (default 0.1). Must be > 0 for those modes; ignored otherwise.
    eps0 : float
        ε(0) > 0.
    eps_decay : float
        Decay rate λ ≥ 0 of ε(t) = ε₀ exp(−λ t).
    """

    mode: str = "prescribed"
    T: float = 1.0
    rate: float | None = None
    eps0: float = 0.1
    eps_decay: float = 0.0

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ParameterError("mode", self.mode, f"must be one of {', '.join(MODES)}")
        T = check_finite("T", self.T)
        if T <= 0:
            raise ParameterError("T", self.T, "must be > 0")
        rate = DEFAULT_RATE[self.mode] if self.rate is None else check_finite("rate", self.rate)
        if self.mode in ("exponential", "super-exponential") and rate <= 0:
            raise ParameterError("rate", self.rate, f"must be > 0 for mode {self.mode!r}")
        eps0 = check_finite("eps0", self.eps0)
        if eps0 <= 0:
            raise ParameterError("eps0", self.eps0, "must be > 0 (ε > 0)")
        decay = check_finite("eps_decay", self.eps_decay)
        if decay < 0:
            raise ParameterError("eps_decay", self.eps_decay, "must be >= 0")
        object.__setattr__(self, "T", T)
        object.__setattr__(self, "rate", rate)
        object.__setattr__(self, "eps0", eps0)
        object.__setattr__(self, "eps_decay", decay)
        #: eps_point's lists by order while ε is constant (λ = 0): its value at every finite t
        object.__setattr__(self, "_eps_const", {})

    @cached_property
    def horizon(self) -> float:
        """End of the control horizon: T for the prescribed-time mode, ``inf`` otherwise (computed once)."""
        return self.T if self.mode == "prescribed" else math.inf

    def is_active(self, t: np.ndarray | float) -> np.ndarray:
        """Whether the law is active at t (non-stop implementation: off for t ≥ T)."""
        return np.asarray(t, dtype=float) < self.horizon

    def mu_derivatives(self, t: np.ndarray | float, order: int) -> np.ndarray:
        """μ and its exact time derivatives μ^(0..order) at t.

        Parameters
        ----------
        t : float or ndarray
            Time(s); for the prescribed mode every t must be < T.
        order : int
            Highest derivative order, ≥ 0.

        Returns
        -------
        ndarray, shape ``(order + 1,) + np.shape(t)``
        """
        t = np.asarray(t, dtype=float)
        out = np.empty((order + 1,) + t.shape)
        if self.mode == "prescribed":
            mu = 1.0 / (self.T - t)
            fact = 1.0
            for j in range(order + 1):
                out[j] = fact * mu ** (j + 1)
                fact *= j + 1
        elif self.mode == "exponential":
            mu = np.exp(self.rate * t)
            for j in range(order + 1):
                out[j] = self.rate**j * mu
        elif self.mode == "super-exponential":
            c = self.rate
            g = np.exp(c * t)
            mu = np.exp(g)
            poly = np.polynomial.Polynomial([1.0])
            x_poly = np.polynomial.Polynomial([0.0, c])  # c·g
            for j in range(order + 1):
                out[j] = poly(g) * mu
                poly = x_poly * (poly.deriv() + poly)
        else:  # asymptotic
            out[0] = 1.0
            out[1:] = 0.0
        return out

    def mu_point(self, t: float, order: int) -> list[float]:
        """:meth:`mu_derivatives` at one time, as Python floats (the FMUs' fast path)."""
        if self.mode == "prescribed":
            mu = 1.0 / (self.T - t)
            if order <= 2:  # the loop's values without it (1.0·μ = μ, 1.0·μ² = μ·μ, 2.0·(μ·μ)·μ)
                mu2 = mu * mu
                return [mu, mu2, 2.0 * (mu2 * mu)][: order + 1]
            out, fact, power = [], 1.0, mu
            for j in range(order + 1):
                out.append(fact * power)
                fact *= j + 1
                power *= mu
            return out
        if self.mode == "exponential":
            mu = math.exp(self.rate * t)
            return [self.rate**j * mu for j in range(order + 1)]
        if self.mode == "super-exponential":
            # μ^(j) = P_j(g)·μ with g = e^{ct}, P_0 = 1, P_{j+1}(g) = c·g·(P_j'(g) + P_j(g))
            c = self.rate
            g = math.exp(c * t)
            mu = math.exp(g)
            poly = [1.0]  # coefficients of P_j in powers of g
            out = []
            for _ in range(order + 1):
                value = 0.0
                for coeff in reversed(poly):
                    value = value * g + coeff
                out.append(value * mu)
                deriv = [i * a for i, a in enumerate(poly)][1:]
                summed = [a + (deriv[i] if i < len(deriv) else 0.0) for i, a in enumerate(poly)]
                poly = [0.0] + [c * a for a in summed]
            return out
        return [1.0] + [0.0] * order

    def eps_point(self, t: float, order: int) -> list[float]:
        """:meth:`eps_derivatives` at one time, as Python floats.

        A constant ε (λ = 0) gives the same list at every finite t: it is computed once per
        order (at t = 0, the same operations) and copied.
        """
        if self.eps_decay == 0.0 and math.isfinite(t):
            cached = self._eps_const.get(order)
            if cached is None:
                cached = self._eps_const[order] = self._eps_list(0.0, order)
            return list(cached)
        return self._eps_list(t, order)

    def _eps_list(self, t: float, order: int) -> list[float]:
        eps = self.eps0 * math.exp(-self.eps_decay * t)
        lam = -self.eps_decay
        return [lam**j * eps for j in range(order + 1)]

    def mu(self, t: np.ndarray | float) -> np.ndarray:
        """μ(t)."""
        return self.mu_derivatives(t, 0)[0]

    def eps_derivatives(self, t: np.ndarray | float, order: int) -> np.ndarray:
        """ε and its exact time derivatives ε^(0..order) at t, shape ``(order+1,) + shape(t)``."""
        t = np.asarray(t, dtype=float)
        eps = self.eps0 * np.exp(-self.eps_decay * t)
        lam = -self.eps_decay
        return np.stack([lam**j * eps for j in range(order + 1)])

    def eps(self, t: np.ndarray | float) -> np.ndarray:
        """ε(t)."""
        return self.eps_derivatives(t, 0)[0]
