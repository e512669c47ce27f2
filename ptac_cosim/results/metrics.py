"""Trajectory metrics: the one place each of them is defined.

Every report — ``run``'s summary and verdict, ``compare``'s table, ``validate``'s checks, a
campaign's rows, the SSP runner — computes its numbers here, from a trajectory's structured
array (``time`` first, the states ``x1..xn``, ``u``, the estimates).

**The norm** is the Euclidean ‖x‖₂ (the paper's ‖x‖, e.g. Theorem 2's bound on ‖x(t)‖), printed
as ``‖x‖₂`` wherever it appears. A norm is compared with **the scale** max(1, ‖x(0)‖₂): the
prescribed-time property reads ‖x(t)‖₂ ≤ tol·max(1, ‖x(0)‖₂) — relative for a large initial
state, absolute for one near 0 (where a relative bound would ask for digits a double does not
hold).

**A value at a time t** is the value at the last recorded point at or before t (exactly t when
the grid lands on it, as the τ schedule does on T(1 − δ)); NaN when the run ended before t.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..config.settings import CHECKPOINT_FRACTIONS, checkpoint_label

__all__ = [
    "CHECKPOINT_FRACTIONS",
    "NORM",
    "ESTIMATE_PREFIXES",
    "estimate_fields",
    "Verdict",
    "state_names",
    "states",
    "norm",
    "norm_of",
    "scale",
    "index_at",
    "value_at",
    "checkpoint_label",
    "settling_time",
    "max_abs",
    "u_energy",
    "total_variation",
    "step_over_hint",
    "property_check",
    "Metrics",
    "table_metrics",
    "SETTLE_FRACTION",
]

#: How the norm is labelled wherever it is printed.
NORM = "‖x‖₂"

#: The prefixes of the estimate outputs (θ̂_j, δ̂, ρ̂), for data without a law to name them
#: (:func:`estimate_fields`); with one, the names come from :func:`ptac_cosim.core.law.estimate_names`.
ESTIMATE_PREFIXES = ("theta_hat", "delta_hat", "rho_hat")


def estimate_fields(names: Sequence[str], known: Sequence[str] | None = None) -> list[str]:
    """The estimates among ``names``: those of ``known`` (the law's names,
    :attr:`~ptac_cosim.config.experiment.Experiment.estimate_names`) in their order, else — for a
    system without an experiment, e.g. an SSP file's — the names with an estimate's prefix."""
    if known is not None:
        return [n for n in known if n in names]
    return [n for n in names if n.startswith(ESTIMATE_PREFIXES)]


def state_names(data: np.ndarray) -> list[str]:
    """The recorded states ``x1..xn`` of a trajectory, in order."""
    return [n for n in data.dtype.names if n.startswith("x") and n[1:].isdigit()]


def states(data: np.ndarray) -> np.ndarray:
    """The states as an (m, n) array."""
    names = state_names(data)
    return np.column_stack([data[n] for n in names]) if names else np.zeros((len(data), 0))


def norm(data: np.ndarray) -> np.ndarray:
    """‖x‖₂ at every recorded point."""
    return norm_of(states(data))


def norm_of(x: np.ndarray) -> np.ndarray | float:
    """‖x‖₂ of one state (a vector) or of each row of an (m, n) array of states."""
    x = np.asarray(x, dtype=float)
    return float(np.linalg.norm(x)) if x.ndim == 1 else np.linalg.norm(x, axis=-1)


def scale(x0_norm: float) -> float:
    """max(1, ‖x(0)‖₂): what a norm is measured against."""
    return max(1.0, float(x0_norm))


def index_at(time: np.ndarray, t: float) -> int | None:
    """The last recorded point at or before t (None: the run ended before t, or starts after)."""
    if not len(time) or time[-1] < t * (1 - 1e-15) or time[0] > t:
        return None
    return int(np.flatnonzero(time <= t * (1 + 1e-15))[-1])


def value_at(time: np.ndarray, values: np.ndarray, t: float) -> float:
    """The value at t (:func:`index_at`), NaN when the run did not reach t."""
    k = index_at(time, t)
    return math.nan if k is None else float(values[k])


def settling_time(time: np.ndarray, norms: np.ndarray, threshold: float, *, until: float | None = None) -> float:
    """The time from which on ‖x‖ ≤ threshold (up to ``until``), interpolated in log ‖x‖.

    NaN when the norm is above the threshold at the end (or ``until``), or not finite; the
    first time when it never exceeds it. Between the last point above and the next one the
    norm is taken to decay exponentially (log-linear), as the prescribed-time loop's does.
    """
    if not len(time):
        return math.nan
    k_end = len(time) - 1 if until is None else index_at(time, until)
    if k_end is None:
        return math.nan
    n = np.asarray(norms[: k_end + 1], dtype=float)
    if not np.all(np.isfinite(n)) or not n[-1] <= threshold:
        return math.nan
    above = np.flatnonzero(n > threshold)
    if not above.size:
        return float(time[0])
    k = int(above[-1])
    n0, n1 = n[k], n[k + 1]
    frac = 1.0 if n1 <= 0 else math.log(n0 / threshold) / math.log(n0 / n1)
    return float(time[k] + frac * (time[k + 1] - time[k]))


def max_abs(values: np.ndarray) -> float:
    """max|v| (NaN for an empty run, inf when a value is not finite)."""
    v = np.asarray(values, dtype=float)
    if not v.size:
        return math.nan
    return float(np.max(np.abs(v))) if np.all(np.isfinite(v)) else math.inf


def u_energy(time: np.ndarray, u: np.ndarray, *, held: bool) -> float:
    """∫u² dt: Σ u_k² h_k for a control held over each step (co-simulation), else trapezoidal.

    Non-finite values count as 0 (a diverged run is flagged elsewhere).
    """
    if len(time) < 2:
        return 0.0
    uf = np.where(np.isfinite(u), u, 0.0)
    if held:
        return float(np.sum(uf[:-1] ** 2 * np.diff(time)))
    return float(np.trapezoid(uf**2, time))


def total_variation(time: np.ndarray, u: np.ndarray, *, until: float | None = None) -> float:
    """TV(u) = Σ |u_{k+1} − u_k| over the points up to ``until`` (default: all)."""
    k = len(time) - 1 if until is None else index_at(time, until)
    if k is None or k < 1:
        return 0.0
    return float(np.sum(np.abs(np.diff(np.asarray(u[: k + 1], dtype=float)))))


def step_over_hint(data: np.ndarray, until: float) -> float:
    """max h_k / h_next(t_k) over the steps that start before ``until`` (NaN without ``h_next``).

    Above 1: the schedule took a step longer than the controller's stable-step recommendation
    (:func:`~ptac_cosim.core.stepping.recommended_step`) at that point.
    """
    names = data.dtype.names or ()
    if "h" not in names or "h_next" not in names:
        return math.nan
    h, hint = data["h"], data["h_next"]
    keep = (data["time"] < until) & (h > 0) & (hint > 0) & np.isfinite(h) & np.isfinite(hint)
    return float(np.max(h[keep] / hint[keep])) if keep.any() else math.nan


@dataclass(frozen=True)
class Verdict:
    """Whether a run did what the theory promises, check by check.

    Attributes
    ----------
    met : bool
        Every check passed.
    checks : tuple of (name, passed, text)
    """

    met: bool
    checks: tuple

    @classmethod
    def of(cls, checks: Sequence[tuple]) -> Verdict:
        """The verdict of these checks: met when every one passed."""
        return cls(met=all(c[1] for c in checks), checks=tuple(checks))

    def line(self) -> str:
        """One line: ``verdict: met — ...`` or ``verdict: NOT met — ...`` (the failed checks first)."""
        ordered = sorted(self.checks, key=lambda c: c[1])
        return f"verdict: {'met' if self.met else 'NOT met'} — " + "; ".join(text for _, _, text in ordered)


def property_check(time: np.ndarray, norms: np.ndarray, t_check: float, where: str, tol: float) -> tuple:
    """The prescribed-time property as a check ``("property", passed, text)``.

    ‖x(t_check)‖₂ ≤ tol·max(1, ‖x(0)‖₂) (:func:`value_at`: the last point at or before
    t_check — T(1 − δ), or the stop time of an infinite-horizon mode, named ``where``); failed
    when the run stopped before it.
    """
    k = index_at(time, t_check)
    if k is None:
        reached = float(time[-1]) if len(time) else 0.0
        return ("property", False, f"the run stopped at t = {reached:.9g} s, before {where} = {t_check:.12g}")
    ratio = float(norms[k]) / scale(norms[0])
    ok = bool(ratio <= tol)
    at = where if time[k] == t_check else f"{where} (last grid point before it, t = {time[k]:.9g})"
    return ("property", ok, f"{NORM} at {at} = {ratio:.3e}·max(1, ‖x(0)‖₂) {'≤' if ok else '>'} tol = {tol:g}")


#: ‖x(t)‖₂ ≤ SETTLE_FRACTION·max(1, ‖x(0)‖₂) from the settling time on.
SETTLE_FRACTION = 1e-3


@dataclass(frozen=True)
class Metrics:
    """What the comparison table (``ptac-cosim compare``) reports for one run (‖x‖₂).

    Attributes
    ----------
    x0 : float
        ‖x(0)‖₂.
    at : dict
        Checkpoint label → ‖x(t)‖₂ (NaN when the run did not reach t).
    final : float
        ‖x‖₂ at the end of the run (T + 1 s on the common horizon).
    max_u, u2 : float
        max|u| and ∫u² dt over the run.
    settling_time : float
        The time from which on ‖x‖₂ ≤ 10⁻³·max(1, ‖x(0)‖₂) (NaN: not settled within the run).
    diverged : bool
        The run stopped early or went non-finite, or ended with ‖x‖ > ‖x(0)‖.
    t_end : float
        The last time reached.
    """

    x0: float
    at: dict
    final: float
    max_u: float
    u2: float
    settling_time: float
    diverged: bool
    t_end: float


def table_metrics(
    time: np.ndarray, norms: np.ndarray, u: np.ndarray, checkpoints: list, *, held: bool, finished: bool
) -> Metrics:
    """The comparison metrics of a trajectory.

    Parameters
    ----------
    time, norms, u : ndarray (m,)
        Time, ‖x‖₂ and u at the recorded points.
    checkpoints : list of (label, t)
        The experiment's (:attr:`~ptac_cosim.config.experiment.Experiment.checkpoints`).
    held : bool
        u is held over each interval (co-simulation), else continuous (:func:`~ptac_cosim.results.metrics.u_energy`).
    finished : bool
        Whether the run reached its stop time.
    """
    time, norms, u = (np.asarray(a, dtype=float) for a in (time, norms, u))
    finite = bool(np.all(np.isfinite(norms)) and np.all(np.isfinite(u)))
    x0 = float(norms[0]) if len(norms) else math.nan
    at = {label: (value_at(time, norms, t) if finite else math.nan) for label, t in checkpoints}
    settle = settling_time(time, norms, SETTLE_FRACTION * scale(x0)) if finite and len(norms) else math.nan
    diverged = (not finished) or (not finite) or (len(norms) > 0 and norms[-1] > x0)
    return Metrics(
        x0=x0,
        at=at,
        final=float(norms[-1]) if len(norms) and finite else math.nan,
        max_u=max_abs(u) if finite else math.inf,
        u2=u_energy(time, u, held=held),
        settling_time=settle,
        diverged=bool(diverged),
        t_end=float(time[-1]) if len(time) else math.nan,
    )
