"""Communication-step schedules: small objects that propose the next communication point.

The master owns the loop, status and recording (like scipy's ``solve_ivp`` driving an
``OdeSolver``); a schedule owns each communication step: the master calls its
:meth:`StepSchedule.advance` with a :class:`~ptac_cosim.stepper.Stepper` (step, exchange,
save/restore the FMUs' state), and the open-loop schedules only answer "where is the next
communication point?" (:meth:`StepSchedule.next_time`). Every point comes from
integer counters — ``t0 + i·h``, ``T − D e^{−jΔτ}`` — never from ``t += h``, so a grid is
exact and reproducible (a test asserts it).

* :class:`Fixed` — ``t_i = t0 + i·h`` up to the stop time: what a fixed-step importer does.
* :class:`TauUniform` — the schedule made for prescribed-time control: steps of ``h_max``
  while ``(T − t)(1 − e^{−Δτ}) ≥ h_max``, then uniform in τ = ln T − ln(T − t), landing
  exactly on ``T(1 − δ)``, then one step onto T and the non-stop phase (u = 0) in equal
  steps ≤ h_max up to the stop time. It reaches ``T(1 − δ)`` in about ``ln(1/δ)/Δτ`` steps
  where a fixed step needs ``1/δ``.
* :class:`Hinted` — honours the controller's ``h_next`` output, capped by ``h_max``,
  landing exactly on ``T(1 − δ)``, then onto T and on by ``h_max``.
* :class:`ErrorControlled` — steps in τ whose size follows an estimate of the step error
  (step doubling, with rollback through the FMUs' get/set FMU state): its ``advance`` tries
  a step, compares one full step with two half steps, accepts or rejects it and grows or
  shrinks Δτ. Where the error allows it the steps grow; where it does not they shrink — in
  τ, so the schedule stays T-aware.

:data:`SCHEDULES` maps each CLI name to its class; :func:`make_schedule` builds one by name
from the run's settings (each class's :meth:`StepSchedule.from_settings`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from .core.clock import end_time, tau_step
from .core.errors import ParameterError
from .core.gains import check_finite
from .master_types import Failure
from .stepper import RunStopped, Stepper

__all__ = ["StepSchedule", "Fixed", "TauUniform", "Hinted", "ErrorControlled", "make_schedule", "SCHEDULES"]


#: Smallest δ: T(1 − δ) and the last τ points before it must stay distinct in double precision.
MIN_DELTA = 1e-12


def _positive(name: str, value: float) -> float:
    v = check_finite(name, value)
    if v <= 0:
        raise ParameterError(name, value, "must be > 0")
    return v


class StepSchedule:
    """Base class: takes each communication step (:meth:`advance`) to the point it proposes.

    Subclasses implement :meth:`_next` (the point after ``t``, given the step counter and the
    last outputs read from the FMUs) and :meth:`from_settings`; one that checks its steps
    (:class:`ErrorControlled`) overrides :meth:`advance`.
    """

    #: Short name used in results and the CLI (the key in :data:`SCHEDULES`).
    name = ""

    @classmethod
    def from_settings(
        cls, *, T: float, delta: float, dtau: float, h_max: float, h: float | None = None, prescribed: bool = True
    ) -> StepSchedule:
        """The schedule for a run's settings (what :func:`make_schedule` calls).

        Parameters
        ----------
        T, delta : float
            Prescribed time and the end of the prescribed phase T(1 − δ).
        dtau : float
            Step (or first step) in τ.
        h_max : float
            Largest step.
        h : float, optional
            Fixed step (the fixed schedule; ``h_max`` if None).
        prescribed : bool
            Whether the controller runs the prescribed-time mode (μ = 1/(T − t)).

        Returns
        -------
        StepSchedule

        Raises
        ------
        ParameterError
            A setting out of range, or a schedule that does not exist for the mode.
        """
        raise NotImplementedError

    def start(self, t0: float, stop_time: float) -> None:
        """Called once before the run."""
        if not stop_time > t0:
            raise ParameterError("stop_time", stop_time, f"must be > the start time {t0}")
        self.t0, self.stop_time = float(t0), float(stop_time)
        self._reset()

    def _reset(self) -> None:
        """Reset the counters (subclass hook)."""

    def _next(self, k: int, t: float, outputs: Mapping[str, float]) -> float:
        """The next communication point after t (the k-th step starts at t)."""
        raise NotImplementedError

    def next_time(self, k: int, t: float, outputs: Mapping[str, float]) -> float:
        """The next communication point after ``t``, clamped to the stop time (and stretched to it
        when the point would leave a sliver shorter than 1e-6 of the step before the stop)."""
        nxt = self._next(k, t, outputs)
        if nxt >= self.stop_time or self.stop_time - nxt < 1e-6 * (nxt - t):
            return self.stop_time
        return nxt

    def propose(self, k: int, t: float, outputs: Mapping[str, float]) -> float:
        """:meth:`next_time`, checked: a point the run can step to.

        Raises
        ------
        RunStopped
            A master failure (call ``schedule``) if :meth:`next_time` raises KeyError or
            ValueError (e.g. a missing or bad step hint) or proposes a point not after t.
        """
        try:
            t_next = self.next_time(k, t, outputs)
        except (KeyError, ValueError) as exc:
            raise RunStopped(Failure("error", "master", "schedule", t, str(exc))) from None
        if not t_next > t:
            raise RunStopped(Failure("error", "master", "schedule", t, f"next point {t_next!r} is not after t"))
        return t_next

    def advance(self, stepper: Stepper, k: int, t: float, outputs: Mapping[str, float]) -> float:
        """Take the k-th communication step, from t; the master calls this once per step.

        The base class steps every FMU to the point it proposes (:meth:`propose`).

        Parameters
        ----------
        stepper : Stepper
            The master's stepping interface (the FMUs were just exchanged at t).
        k : int
            Steps taken so far.
        t : float
            The current communication point.
        outputs : mapping
            Output name → value read at t.

        Returns
        -------
        float
            The point stepped to.

        Raises
        ------
        RunStopped
            A schedule failure (:meth:`propose`) or an FMU's Discard or Error.
        """
        t_next = self.propose(k, t, outputs)
        stepper.step(t, t_next)
        return t_next

    @property
    def marks(self) -> dict[str, float]:
        """Named instants the grid lands on exactly (e.g. ``{"end_of_prescribed_phase": T(1 − δ)}``)."""
        return {}

    def describe(self) -> str:
        """A one-line description for results (the name, with the parameters)."""
        return self.name

    #: Whether :meth:`advance` estimates each step's error (see :class:`ErrorControlled`);
    #: the other schedules are open-loop.
    error_controlled = False


class Fixed(StepSchedule):
    """``t_i = t0 + i·h`` (the last step shortened to land on the stop time)."""

    name = "fixed"

    def __init__(self, h: float) -> None:
        self.h = _positive("h", h)

    @classmethod
    def from_settings(cls, *, T, delta, dtau, h_max, h=None, prescribed=True) -> Fixed:
        """``Fixed(h)``, or ``Fixed(h_max)`` without ``h`` (see :meth:`StepSchedule.from_settings`)."""
        return cls(h if h is not None else h_max)

    def _reset(self) -> None:
        self._i = 0

    def _next(self, k, t, outputs):
        self._i += 1
        return self.t0 + self._i * self.h

    def describe(self) -> str:
        return f"fixed(h = {self.h:g})"


class _PrescribedPhases(StepSchedule):
    """Shared by the T-aware schedules: the end of the prescribed phase and the non-stop tail."""

    def __init__(self, T: float, delta: float, h_max: float) -> None:
        self.T = _positive("T", T)
        self.delta = check_finite("delta", delta)
        if not MIN_DELTA <= self.delta < 1:
            raise ParameterError(
                "delta",
                delta,
                f"must be in [{MIN_DELTA:g}, 1): the prescribed phase ends at T(1 - delta), "
                "and below that its last steps are not resolved in double precision",
            )
        self.h_max = _positive("h_max", h_max)
        self.t_end = end_time(self.T, self.delta)

    @property
    def marks(self):
        return {"end_of_prescribed_phase": self.t_end}

    def _reset(self) -> None:
        self._tail = 0
        self._tail_start = max(self.T, self.t0)
        span = self.stop_time - self._tail_start
        self._tail_n = max(1, math.ceil(span / self.h_max - 1e-9)) if span > 0 else 1
        self._tail_h = span / self._tail_n if span > 0 else self.h_max

    def _next_tail(self, t: float) -> float:
        """After T(1 − δ): one step onto T itself — where the law switches off, so the last
        control is held for only Tδ — then the non-stop phase in equal steps h ≤ h_max from T
        (or the start, if later) that land exactly on the stop time: T + m·h."""
        if t < self.T:
            return self.T
        self._tail += 1
        if self._tail >= self._tail_n:
            return self.stop_time
        return self._tail_start + self._tail * self._tail_h


class TauUniform(_PrescribedPhases):
    """h = min(h_max, (T − t)(1 − e^{−Δτ})), landing exactly on T(1 − δ), then h_max.

    Parameters
    ----------
    dtau : float
        Δτ > 0, the step in τ = ln T − ln(T − t).
    h_max : float
        Largest step (the early phase and the non-stop phase).
    T, delta : float
        Prescribed time and the end of the prescribed phase T(1 − δ).

    Notes
    -----
    Phase 1: ``t_i = t0 + i·h_max`` while the τ-rule allows at least h_max, i.e. while
    ``T − t_i ≥ D = h_max / (1 − e^{−Δτ})`` (a phase-1 step that would reach or come within
    1e-3·h_max of T(1 − δ) lands on it instead). Phase 2: from ``t_s`` (the first point with
    ``T − t < D``), ``t_j = T − (T − t_s) e^{−j Δτ'}`` with Δτ' ≤ Δτ chosen so that the J-th
    point is exactly T(1 − δ); every phase-2 step is below h_max. Phase 3:
    ``T(1 − δ) + m·h_max``.
    """

    name = "tau"

    def __init__(self, dtau: float, h_max: float, *, T: float, delta: float) -> None:
        self.dtau = _positive("dtau", dtau)
        super().__init__(T, delta, h_max)

    @classmethod
    def from_settings(cls, *, T, delta, dtau, h_max, h=None, prescribed=True) -> TauUniform:
        """``TauUniform(dtau, h_max, T=T, delta=delta)``; the prescribed-time mode only
        (see :meth:`StepSchedule.from_settings`)."""
        if not prescribed:
            raise ParameterError("schedule", cls.name, "is for the prescribed-time mode only; use fixed or hinted")
        return cls(dtau, h_max, T=T, delta=delta)

    def _reset(self) -> None:
        super()._reset()
        self._phase = 1
        self._i = 0
        self._j = 0
        self._switch_distance = self.h_max / -math.expm1(-self.dtau)

    def _enter_tau_phase(self, t: float) -> None:
        self._phase = 2
        self._ts = t
        remaining = self.T - t
        span = math.log(remaining / (self.T * self.delta))  # τ from t_s to T(1 − δ)
        self._J = max(1, math.ceil(span / self.dtau - 1e-12))
        self._dtau_eff = span / self._J
        self._j = 0

    def _next(self, k, t, outputs):
        if self._phase == 1:
            if t >= self.t_end:
                self._phase = 3
            elif self.T - t >= self._switch_distance:
                nxt = self.t0 + (self._i + 1) * self.h_max
                if nxt >= self.t_end - 1e-3 * self.h_max:
                    self._phase = 3
                    return self.t_end
                self._i += 1
                return nxt
            else:
                self._enter_tau_phase(t)
        if self._phase == 2:
            self._j += 1
            if self._j >= self._J:
                self._phase = 3
                return self.t_end
            return self.T - (self.T - self._ts) * math.exp(-self._j * self._dtau_eff)
        return self._next_tail(t)

    def describe(self) -> str:
        return f"tau(dtau = {self.dtau:g}, h_max = {self.h_max:g}, delta = {self.delta:g})"


class Hinted(StepSchedule):
    """Honour the controller's ``h_next`` output, capped by h_max.

    For the prescribed-time mode (``T`` given) the grid lands exactly on T(1 − δ) and then
    steps by h_max (the non-stop phase); for the infinite-horizon modes it follows the hint
    to the stop time.

    Parameters
    ----------
    h_max : float
    T, delta : float, optional
        Prescribed time and the end of the prescribed phase T(1 − δ).
    hint : str
        Name of the output that carries the recommended step (default ``h_next``).
    """

    name = "hinted"

    def __init__(
        self, h_max: float, *, T: float | None = None, delta: float | None = None, hint: str = "h_next"
    ) -> None:
        self.h_max = _positive("h_max", h_max)
        self.hint = hint
        self._phases = _PrescribedPhases(T, delta, h_max) if T is not None else None

    @classmethod
    def from_settings(cls, *, T, delta, dtau, h_max, h=None, prescribed=True) -> Hinted:
        """``Hinted(h_max, T=T, delta=delta)``, or ``Hinted(h_max)`` outside the prescribed-time
        mode (see :meth:`StepSchedule.from_settings`)."""
        return cls(h_max, T=T, delta=delta) if prescribed else cls(h_max)

    @property
    def marks(self):
        return self._phases.marks if self._phases is not None else {}

    def _reset(self) -> None:
        if self._phases is not None:
            self._phases.t0, self._phases.stop_time = self.t0, self.stop_time
            self._phases._reset()
        self._done = False

    def _next(self, k, t, outputs):
        ph = self._phases
        if ph is not None and (self._done or t >= ph.t_end):
            self._done = True
            return ph._next_tail(t)
        if self.hint not in outputs:
            raise KeyError(f"schedule 'hinted' needs the controller output {self.hint!r}, which is not recorded")
        h = float(outputs[self.hint])
        if not (math.isfinite(h) and h > 0):
            raise ValueError(f"{self.hint} = {h!r} at t = {t!r}: the hinted schedule needs a finite step > 0")
        nxt = t + min(h, self.h_max)
        # land exactly on T(1 − δ): never step past it, and do not leave a sliver before it
        if ph is not None and (nxt >= ph.t_end or (ph.t_end - nxt) < 1e-3 * (nxt - t)):
            self._done = True
            return ph.t_end
        return nxt

    def describe(self) -> str:
        tail = f", delta = {self._phases.delta:g}" if self._phases is not None else ""
        return f"hinted(h_max = {self.h_max:g}{tail})"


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
    error_controlled = True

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
                mid = t + 0.5 * (t_next - t)
                try:
                    stepper.step(t, t_next)
                    full = stepper.exchange(t_next)
                    stepper.restore(saved)
                    stepper.step(t, mid)
                    stepper.exchange(mid)
                    stepper.step(mid, t_next)
                    half = stepper.exchange(t_next)
                except RunStopped as stop:
                    if stop.failure.kind != "discard":
                        raise
                    stepper.restore(saved)
                    if not self.reject(math.inf):
                        raise
                    continue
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


#: The schedules by their CLI name (:attr:`StepSchedule.name`), in the order the CLI lists them.
SCHEDULES: dict[str, type[StepSchedule]] = {cls.name: cls for cls in (TauUniform, Fixed, Hinted, ErrorControlled)}


def make_schedule(
    kind: str, *, T: float, delta: float, dtau: float, h_max: float, h: float | None = None, prescribed: bool = True
) -> StepSchedule:
    """A schedule by its CLI name: ``tau``, ``fixed`` (step ``h`` or ``h_max``), ``hinted`` or
    ``error`` (error-controlled, first Δτ = ``dtau``; default tolerances).

    ``prescribed`` tells whether the controller runs the prescribed-time mode (μ = 1/(T − t));
    the τ-uniform and error-controlled schedules exist only for it. The class comes from
    :data:`SCHEDULES` and builds itself (:meth:`StepSchedule.from_settings`).

    Raises
    ------
    ParameterError
        An unknown name (naming it and the known ones), or a setting the schedule refuses.
    """
    cls = SCHEDULES.get(kind) if isinstance(kind, str) else None
    if cls is None:
        raise ParameterError("schedule", kind, f"must be one of {', '.join(SCHEDULES)}")
    return cls.from_settings(T=T, delta=delta, dtau=dtau, h_max=h_max, h=h, prescribed=prescribed)
