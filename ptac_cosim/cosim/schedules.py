"""Communication-step schedules: small objects that propose the next communication point.

The master owns the loop, status and recording (like scipy's ``solve_ivp`` driving an
``OdeSolver``); a schedule owns each communication step: the master calls its
:meth:`StepSchedule.advance` with a :class:`~ptac_cosim.cosim.stepper.Stepper` (step, exchange,
save/restore the FMUs' state), and the open-loop schedules only answer "where is the next
communication point?" (:meth:`StepSchedule.next_time`). Every point comes from
integer counters — ``t0 + i·h``, ``T − D e^{−jΔτ}`` — never from ``t += h``, so a grid is
exact and reproducible (a test asserts it).

* :class:`Fixed` — ``t_i = t0 + i·h`` up to the stop time: what a fixed-step importer does.
* :class:`TauUniform` — the schedule made for prescribed-time control: steps of ``h_max``
  while ``(T − t)(1 − e^{−Δτ}) ≥ h_max``, then uniform in τ = ln T − ln(T − t), landing
  exactly on ``T(1 − δ)``, then one step onto T and the non-stop phase (u = 0) in equal
  steps ≤ h_max up to the stop time; never a step longer than the controller's ``h_next``
  (the grid re-planned from where a shortened step ends). It reaches ``T(1 − δ)`` in about ``ln(1/δ)/Δτ`` steps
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

import functools
import math
from typing import TYPE_CHECKING

from ..core.clock import end_time, step_fraction
from ..core.errors import ParameterError
from .error_schedule import ErrorControlled
from .schedule_base import StepSchedule, _positive, _PrescribedPhases

if TYPE_CHECKING:
    from ..config.experiment import Experiment

__all__ = [
    "StepSchedule",
    "Fixed",
    "TauUniform",
    "Hinted",
    "ErrorControlled",
    "make_schedule",
    "experiment_schedule",
    "tau_grid_steps",
    "SCHEDULES",
]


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

    honours_hint : bool
        Whether a step is shortened to the controller's ``h_next`` where the grid's is longer
        (the default; factor 1): the grid then starts again from the point that step reaches —
        phase 1 from there, or phase 2 re-planned from there to land on T(1 − δ) — so the
        controller's prediction of the coming step (its own ``h_next``) is the step taken. A
        step that would leave less than 1e-3 of itself before T(1 − δ) lands on it instead.
        Without a recorded ``h_next`` (a controller that has none) the grid is followed.
    hint : str
        The output that carries the recommended step.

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

    def __init__(
        self, dtau: float, h_max: float, *, T: float, delta: float, honours_hint: bool = True, hint: str = "h_next"
    ) -> None:
        self.dtau = _positive("dtau", dtau)
        self.honours_hint = bool(honours_hint)
        self.hint = hint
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
        self._origin = self.t0
        self._i = 0
        self._j = 0
        self._switch_distance = self.h_max / step_fraction(self.dtau)
        self.hint_limited = 0  # steps the controller's h_next shortened

    def _enter_tau_phase(self, t: float) -> None:
        self._phase = 2
        self._ts = t
        remaining = self.T - t
        span = math.log(remaining / (self.T * self.delta))  # τ from t_s to T(1 − δ)
        self._J = max(1, math.ceil(span / self.dtau - 1e-12))
        self._dtau_eff = span / self._J
        self._j = 0

    @property
    def follows_hint(self) -> bool:  # noqa: D102 (the step budget counts only where the hint is followed)
        return self.honours_hint

    def _next(self, k, t, outputs):
        nxt = self._grid_next(t)
        hint = outputs.get(self.hint) if self.honours_hint and t < self.t_end else None
        if hint is None or not nxt - t > hint * (1.0 + 1e-12):
            return nxt
        h = float(hint)
        if not (math.isfinite(h) and h > 0):
            raise ValueError(f"{self.hint} = {h!r} at t = {t!r}: the tau schedule needs a finite step > 0")
        t_h = t + h
        if self.t_end - t_h < 1e-3 * h:  # no sliver before T(1 − δ): land on it (a step ≤ 1.001 h_next)
            self._phase = 3
            return self.t_end
        # the grid starts again from the point the hint reaches, and still lands on T(1 − δ)
        if self.T - t_h >= self._switch_distance:
            self._phase, self._origin, self._i = 1, t_h, 0
        else:
            self._enter_tau_phase(t_h)
        self.hint_limited += 1
        return t_h

    def _grid_next(self, t: float) -> float:
        """The τ grid's next point after t (its counters advanced)."""
        if self._phase == 1:
            if t >= self.t_end:
                self._phase = 3
            elif self.T - t >= self._switch_distance:
                nxt = self._origin + (self._i + 1) * self.h_max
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
        hint = "" if self.honours_hint else ", hint ignored"
        return f"tau(dtau = {self.dtau:g}, h_max = {self.h_max:g}, delta = {self.delta:g}{hint})"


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
    follows_hint = True

    def __init__(
        self, h_max: float, *, T: float | None = None, delta: float | None = None, hint: str = "h_next"
    ) -> None:
        self.h_max = _positive("h_max", h_max)
        self.hint = hint
        self._phases = _PrescribedPhases(T, delta, h_max) if T is not None else None
        if self._phases is not None:
            self.T, self.delta = self._phases.T, self._phases.delta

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


def tau_grid_steps(T: float, delta: float, dtau: float, h_max: float, t0: float = 0.0) -> int:
    """Steps of the τ-uniform grid from t0 to T(1 − δ) without hints (:class:`TauUniform`)."""
    grid = TauUniform(dtau, h_max, T=T, delta=delta, honours_hint=False)
    grid.start(t0, end_time(T, delta) * (1.0 + 1e-9) + h_max)
    t, k = t0, 0
    while t < grid.t_end:
        t = grid._next(k, t, {})
        k += 1
    return k


#: The schedules by their CLI name (:attr:`StepSchedule.name`), in the order the CLI lists them:
#: one class for each of :data:`~ptac_cosim.config.settings.SCHEDULE_KINDS`.
SCHEDULES: dict[str, type[StepSchedule]] = {cls.name: cls for cls in (TauUniform, Fixed, Hinted, ErrorControlled)}


def make_schedule(
    kind: str,
    *,
    T: float,
    delta: float,
    dtau: float,
    h_max: float,
    h: float | None = None,
    prescribed: bool = True,
    step_budget: int | None = None,
    honours_hint: bool = True,
) -> StepSchedule:
    """A schedule by its CLI name: ``tau``, ``fixed`` (step ``h`` or ``h_max``), ``hinted`` or
    ``error`` (error-controlled, first Δτ = ``dtau``; default tolerances).

    ``prescribed`` tells whether the controller runs the prescribed-time mode (μ = 1/(T − t));
    the τ-uniform and error-controlled schedules exist only for it. ``step_budget`` is the
    most steps before T(1 − δ) of a schedule that follows the controller's hint (None: its
    default, :data:`~ptac_cosim.cosim.schedule_base.STEP_BUDGET_FACTOR` × the τ grid's own steps;
    the run stops with :class:`~ptac_cosim.cosim.schedule_base.StepBudgetExceeded`'s verdict).
    ``honours_hint`` False makes the τ schedule ignore ``h_next``: the emulated controller's
    hint is its gain rule (:func:`~ptac_cosim.core.stepping.recommended_step`), advice calibrated
    for the hinted schedule, which its validation runs do not follow. The class comes from
    :data:`SCHEDULES` and builds itself (:meth:`StepSchedule.from_settings`).

    Raises
    ------
    ParameterError
        An unknown name (naming it and the known ones), or a setting the schedule refuses.
    """
    cls = SCHEDULES.get(kind) if isinstance(kind, str) else None
    if cls is None:
        raise ParameterError("schedule", kind, f"must be one of {', '.join(SCHEDULES)}")
    schedule = cls.from_settings(T=T, delta=delta, dtau=dtau, h_max=h_max, h=h, prescribed=prescribed)
    if isinstance(schedule, TauUniform):
        schedule.honours_hint = bool(honours_hint)
    grid = functools.partial(tau_grid_steps, T, delta, dtau, h_max) if prescribed else None
    schedule.set_budget(step_budget, grid_steps=grid)
    return schedule


def experiment_schedule(exp: Experiment) -> StepSchedule:
    """The step schedule of an experiment's settings (:func:`make_schedule` with its T, δ, mode
    and ``[cosim]`` values; the τ schedule ignores the emulated law's hint)."""
    s = exp.settings
    return make_schedule(
        s.schedule, T=exp.T, delta=exp.delta, dtau=s.dtau, h_max=s.h_max, h=s.h, prescribed=exp.is_prescribed,
        step_budget=s.step_budget, honours_hint=s.discretisation != "emulation",
    )  # fmt: skip
