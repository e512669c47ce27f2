"""The error-controlled schedule: Δτ chosen by step doubling, with rollback of the FMUs' state.

Its :meth:`ErrorControlled.advance` holds the whole step: save every FMU's state, take the
proposed step once, restore, take it as two half steps, compare, then accept (and grow Δτ) or
reject (restore, shrink Δτ, try again) — through the master's
:class:`~ptac_cosim.cosim.stepper.Stepper`; the master's loop has no branch for it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from ..core.clock import tau_step
from ..core.errors import ParameterError
from .schedule_base import _positive, _PrescribedPhases, reached_point
from .stepper import RunStopped, Stepper

__all__ = ["ErrorControlled"]


class ErrorControlled(_PrescribedPhases):
    """Δτ chosen by step doubling: accept a step when its error estimate is within tolerance.

    Its :meth:`advance` saves every FMU's state, takes the proposed step h once and, from the
    saved state, as two steps of h/2 (with an exchange between them); the difference
    of the two results — every real output of every FMU at t + h — is the error estimate of
    the co-simulation step (the exchange is first order: the local error of a held input is
    O(h²), and the two-half-step result is kept). With

        err = max_i |a_i − b_i| / (rtol·max(|a_i|, |b_i|) + atol·peak_i)

    (peak_i the largest |value| of output i so far), the step is accepted if err ≤ 1, and the
    next Δτ is Δτ·min(growth, max(0.2, 0.9 err^{−1/2})); a rejected step is retried with the
    smaller Δτ. A Discard from an FMU on a trial step counts as a rejection (Δτ / 4).

    Parameters
    ----------
    T, delta : float
        Prescribed time and the end of the prescribed phase T(1 − δ): the controlled phase
        lands on it exactly; then one step onto T and the non-stop phase by h_max, unchecked.
    h_max : float
        Largest step.
    rtol, atol : float
        Relative tolerance, and the absolute one relative to each output's peak.
    dtau0, dtau_min, dtau_max : float
        First Δτ, and the bounds of Δτ (a step needing less than dtau_min is taken anyway
        and counted in ``forced``).
    growth : float
        Largest growth factor of Δτ from one step to the next.
    ignore : tuple of str
        Outputs left out of the error (by default the controller's step hint ``h_next``).

    Attributes
    ----------
    counts : dict
        ``accepted``, ``rejected``, ``forced`` steps of the controlled phase.
    """

    name = "error"

    def __init__(
        self,
        *,
        T: float,
        delta: float,
        h_max: float,
        rtol: float = 1e-2,
        atol: float = 1e-4,
        dtau0: float = 0.05,
        dtau_min: float = 1e-4,
        dtau_max: float = 2.0,
        growth: float = 2.0,
        ignore: tuple[str, ...] = ("h_next",),
    ) -> None:
        super().__init__(T, delta, h_max)
        self.rtol = _positive("rtol", rtol)
        self.atol = _positive("atol", atol)
        self.dtau_min = _positive("dtau_min", dtau_min)
        self.dtau_max = _positive("dtau_max", dtau_max)
        self.dtau0 = min(max(_positive("dtau0", dtau0), self.dtau_min), self.dtau_max)
        self.growth = _positive("growth", growth)
        if not self.growth > 1:
            raise ParameterError("growth", growth, "must be > 1")
        self.ignore = tuple(ignore)

    @classmethod
    def from_settings(cls, *, T, delta, dtau, h_max, h=None, prescribed=True) -> ErrorControlled:
        """``ErrorControlled(T=T, delta=delta, h_max=h_max, dtau0=dtau)`` (default tolerances);
        the prescribed-time mode only (see :meth:`StepSchedule.from_settings`)."""
        if not prescribed:
            raise ParameterError("schedule", cls.name, "is for the prescribed-time mode only (it steps in tau)")
        return cls(T=T, delta=delta, h_max=h_max, dtau0=dtau)

    def _reset(self) -> None:
        super()._reset()
        self.dtau = self.dtau0
        self._peak: dict = {}
        self._done = False
        self.counts = {"accepted": 0, "rejected": 0, "forced": 0}

    def controls(self, t: float) -> bool:
        """Whether the step starting at t is error-controlled (before T(1 − δ))."""
        return not self._done and t < self.t_end

    def _next(self, k, t, outputs):
        if self._done or t >= self.t_end:
            self._done = True
            return self._next_tail(t)
        h = min(self.h_max, tau_step(self.T, t, self.dtau))
        nxt = t + h
        if nxt >= self.t_end or (self.t_end - nxt) < 1e-3 * h:
            return self.t_end
        return nxt

    def advance(self, stepper: Stepper, k: int, t: float, outputs: Mapping[str, float]) -> float:
        """One error-controlled step: step doubling with rollback; returns the accepted point.

        Before T(1 − δ) (:meth:`controls`): every FMU's state is saved at t; the proposed step
        is taken once, then from the saved state as two half steps (with an exchange between
        them); the two results' outputs give the :meth:`error`. An accepted step keeps the
        two-half-step result; a rejected one restores the saved state and retries with the
        smaller Δτ (:meth:`reject`). A Discard on a trial step counts as a rejection with
        err = ∞ — unless Δτ is already at ``dtau_min``, when the Discard ends the run. After
        T(1 − δ), a plain step (:meth:`StepSchedule.advance`).

        Parameters
        ----------
        stepper : Stepper
        k : int
        t : float
        outputs : mapping
            As :meth:`StepSchedule.advance`.

        Returns
        -------
        float
            The accepted point.

        Raises
        ------
        RunStopped
            A schedule failure, an FMU's Error, or a Discard that cannot be retried.
        """
        if not self.controls(t):
            return super().advance(stepper, k, t, outputs)
        saved = stepper.save()
        try:
            while True:
                t_next = self.propose(k, t, outputs)
                try:
                    reached = reached_point(t_next, stepper.step(t, t_next))
                    if reached < t_next:  # an FMU returned early (FMI 3.0): the trial step ends there
                        self.early_returns += 1
                        t_next = reached
                    full = stepper.exchange(t_next)
                    mid = t + 0.5 * (t_next - t)
                    stepper.restore(saved)
                    short = reached_point(mid, stepper.step(t, mid)) < mid
                    if not short:
                        stepper.exchange(mid)
                        short = reached_point(t_next, stepper.step(mid, t_next)) < t_next
                    half = stepper.exchange(t_next) if not short else full
                except RunStopped as stop:
                    if stop.failure.kind != "discard":
                        raise
                    stepper.restore(saved)
                    if not self.reject(math.inf):
                        raise
                    continue
                if short:  # a half step returned early: no error estimate; smaller steps, or the full one
                    stepper.restore(saved)
                    if self.reject(math.inf):
                        continue
                    stepper.step(t, t_next)
                    self.accept(t_next, math.inf, stepper.exchange(t_next))
                    return t_next
                err = self.error(full, half)
                if err <= 1.0 or not self.reject(err):
                    self.accept(t_next, err, half)
                    return t_next
                stepper.restore(saved)
        finally:
            stepper.free(saved)

    def error(self, full: Mapping, half: Mapping) -> float:
        """The scaled error of a trial step (≤ 1: acceptable), from both results' outputs."""
        worst = 0.0
        for key, b in half.items():
            name = key[-1] if isinstance(key, tuple) else key
            if name in self.ignore:
                continue
            a = full[key]
            if not (math.isfinite(a) and math.isfinite(b)):
                return math.inf
            peak = max(self._peak.get(key, 0.0), abs(a), abs(b))
            scale = self.rtol * max(abs(a), abs(b)) + self.atol * peak
            if scale > 0:
                worst = max(worst, abs(a - b) / scale)
            elif a != b:
                return math.inf
        return worst

    def accept(self, t_next: float, err: float, half: Mapping) -> None:
        """Record an accepted step (its result ``half``) and choose the next Δτ."""
        self.counts["accepted"] += 1
        for key, v in half.items():
            if math.isfinite(v):
                self._peak[key] = max(self._peak.get(key, 0.0), abs(v))
        factor = self.growth if err == 0 else min(self.growth, max(0.2, 0.9 * err**-0.5))
        self.dtau = min(self.dtau_max, max(self.dtau_min, self.dtau * factor))
        if t_next >= self.t_end:
            self._done = True

    def reject(self, err: float) -> bool:
        """Shrink Δτ after a rejected step; False when Δτ is already at dtau_min (take it anyway)."""
        if self.dtau <= self.dtau_min:
            self.counts["forced"] += 1
            return False
        self.counts["rejected"] += 1
        factor = 0.25 if not math.isfinite(err) else max(0.2, 0.9 * err**-0.5)
        self.dtau = max(self.dtau_min, self.dtau * min(factor, 0.9))
        return True

    def describe(self) -> str:
        return (
            f"error(rtol = {self.rtol:g}, atol = {self.atol:g}, h_max = {self.h_max:g}, delta = {self.delta:g}; "
            f"steps accepted {self.counts['accepted']}, rejected {self.counts['rejected']})"
        )
