"""The prescribed-time clock: t ↔ τ, the end of the prescribed phase, the τ-uniform step.

The paper's time scale for the prescribed-time phase is τ = ln T − ln(T − t) (SPEC §3, the
transformation behind (eq:mu) μ = 1/(T − t)): t ∈ [0, T) maps onto τ ∈ [0, ∞), dt/dτ = T − t,
and a step uniform in τ shrinks geometrically as t → T. Every module that converts between t
and τ, computes T(1 − δ) or the step (T − t)(1 − e^{−Δτ}) calls these functions — the
controller (:mod:`~ptac_cosim.core.sampled`, :mod:`~ptac_cosim.core.stepping`), the step
schedules, the reference and the metrics — so the formulas, and their rounding, are one.

The scalar functions use :mod:`math` (what the FMUs run); :func:`tau_grid` and
:func:`time_grid` are their numpy forms for arrays.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import ParameterError
from .gains import check_finite

__all__ = [
    "Clock",
    "tau_of",
    "time_of",
    "dt_dtau",
    "tau_nodes",
    "end_time",
    "tau_end",
    "MIN_DELTA",
    "check_delta",
    "step_fraction",
    "tau_step",
    "step_dtau",
    "tau_grid",
    "time_grid",
]


def tau_of(t: float, T: float) -> float:
    """τ = ln T − ln(T − t) = −ln(1 − t/T), the prescribed-time scale of t.

    Parameters
    ----------
    t : float
        Time, 0 ≤ t < T (t = T gives ∞, t > T a ValueError of :func:`math.log1p`).
    T : float
        The prescribed time (> 0).

    Returns
    -------
    float
        τ ≥ 0; dτ/dt = 1/(T − t) = μ(t) of (eq:mu).
    """
    return -math.log1p(-t / T)


def time_of(tau: float, T: float) -> float:
    """t = T(1 − e^{−τ}), the inverse of :func:`tau_of`.

    Parameters
    ----------
    tau : float
        τ ≥ 0.
    T : float
        The prescribed time (> 0).

    Returns
    -------
    float
        t ∈ [0, T).
    """
    return -T * math.expm1(-tau)


def dt_dtau(tau: float, T: float) -> float:
    """dt/dτ = T e^{−τ} = T − t = 1/μ: the factor of a right-hand side moved onto the τ axis.

    Parameters
    ----------
    tau : float
        τ of the point.
    T : float
        The prescribed time (> 0).
    """
    return T * math.exp(-tau)


def tau_nodes(taus: list[float], T: float) -> tuple[list[float], list[float]]:
    """[:func:`dt_dtau`] and [:func:`time_of`] of each τ in ``taus`` (the same expressions, one call).

    Returns
    -------
    (scales, times) : two lists of float
        T e^{−τ} and T(1 − e^{−τ}) at each τ.
    """
    exp, expm1 = math.exp, math.expm1
    return [T * exp(-tau) for tau in taus], [-T * expm1(-tau) for tau in taus]


def end_time(T: float, delta: float) -> float:
    """T(1 − δ): where the prescribed-time phase ends and the non-stop phase begins.

    Parameters
    ----------
    T : float
        The prescribed time (> 0).
    delta : float
        The fraction of T left at the end of the phase (0 < δ < 1).
    """
    return T * (1.0 - delta)


def tau_end(delta: float) -> float:
    """τ at T(1 − δ): −ln δ (independent of T).

    Parameters
    ----------
    delta : float
        As :func:`end_time` (0 < δ < 1).
    """
    return -math.log(delta)


#: Smallest δ: T(1 − δ) and the last τ points before it must stay distinct in double precision.
MIN_DELTA = 1e-12


def check_delta(name: str, delta: float) -> float:
    """δ validated: finite and in [:data:`MIN_DELTA`, 1) (``name`` is what the message calls it).

    Raises
    ------
    ParameterError
        Naming the value and the rule.
    """
    value = check_finite(name, delta)
    if not MIN_DELTA <= value < 1:
        raise ParameterError(
            name,
            delta,
            f"must be in [{MIN_DELTA:g}, 1): the prescribed phase ends at T(1 - delta), "
            f"and below {MIN_DELTA:g} its last steps are not resolved in double precision",
        )
    return value


def step_fraction(dtau: float) -> float:
    """1 − e^{−Δτ}: the fraction of the time left to T that a step of Δτ in τ covers."""
    return -math.expm1(-dtau)


def tau_step(T: float, t: float, dtau: float) -> float:
    """The step h = (T − t)(1 − e^{−Δτ}) that advances τ by Δτ from t.

    The τ-uniform rule of the step schedules and of the controller's ``h_next``
    (:func:`~ptac_cosim.core.stepping.recommended_step`); also the fixed-step guard's bound
    (:func:`~ptac_cosim.core.stepping.fixed_step_guard_trips`).

    Parameters
    ----------
    T : float
        The prescribed time (> 0).
    t : float
        Where the step starts (t < T).
    dtau : float
        Δτ > 0 (∞ gives the whole remaining interval T − t).

    Returns
    -------
    float
        h ∈ (0, T − t].
    """
    return (T - t) * step_fraction(dtau)


def step_dtau(T: float, t: float, h: float) -> float:
    """Δτ = −ln(1 − h/(T − t)) of a step h taken from t (the inverse of :func:`tau_step`).

    Parameters
    ----------
    T : float
        The prescribed time (> 0).
    t : float
        Where the step starts (t < T).
    h : float
        The step, 0 ≤ h < T − t (h = T − t gives ∞).

    Returns
    -------
    float
        Δτ ≥ 0; Δτ/h is the mean of μ = 1/(T − t) (eq:mu) over [t, t + h].
    """
    return -math.log1p(-h / (T - t))


def tau_grid(t: np.ndarray, T: float) -> np.ndarray:
    """:func:`tau_of` on an array of times (numpy; same formula, elementwise)."""
    return -np.log1p(-np.asarray(t, dtype=float) / T)


def time_grid(tau: np.ndarray, T: float) -> np.ndarray:
    """:func:`time_of` on an array of τ values (numpy; same formula, elementwise)."""
    return -T * np.expm1(-np.asarray(tau, dtype=float))


@dataclass(frozen=True)
class Clock:
    """The clock of one prescribed-time run: T and δ, and the times derived from them.

    Parameters
    ----------
    T : float
        The prescribed time (> 0).
    delta : float
        The prescribed phase ends at T(1 − δ) (0 < δ < 1).
    """

    T: float
    delta: float

    @property
    def t_end(self) -> float:
        """T(1 − δ) (:func:`end_time`)."""
        return end_time(self.T, self.delta)

    @property
    def tau_end(self) -> float:
        """−ln δ (:func:`tau_end`)."""
        return tau_end(self.delta)

    def tau(self, t: float) -> float:
        """τ of t (:func:`tau_of`)."""
        return tau_of(t, self.T)

    def time(self, tau: float) -> float:
        """t of τ (:func:`time_of`)."""
        return time_of(tau, self.T)

    def step(self, t: float, dtau: float) -> float:
        """The step from t that advances τ by Δτ (:func:`tau_step`)."""
        return tau_step(self.T, t, dtau)
