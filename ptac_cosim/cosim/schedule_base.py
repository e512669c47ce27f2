"""The step schedules' base: the interface every schedule implements, and the phases the
T-aware ones share (the end of the prescribed phase at T(1 − δ), the non-stop tail).

:mod:`ptac_cosim.cosim.schedules` has the schedules and their registry.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping

from ..config.settings import SCHEDULE_KINDS, ScheduleKind
from ..core.clock import check_delta, end_time
from ..core.errors import ParameterError
from ..core.gains import check_finite
from .master_types import Failure
from .stepper import RunStopped, Stepper

__all__ = ["StepSchedule", "StepBudgetExceeded", "reached_point", "STEP_BUDGET_FACTOR"]

#: The default step budget of the hint-following schedules: this many times the τ grid's own
#: steps to T(1 − δ) (the grid without hints, at the run's Δτ and h_max).
STEP_BUDGET_FACTOR = 20


class StepBudgetExceeded(ValueError):
    """The schedule's step budget ran out before the end of the prescribed phase (the message says
    where, the controller's hint and gain, and what to change)."""


def reached_point(t_next: float, reached: float | None) -> float:
    """The point a step aimed at ``t_next`` reached: ``reached`` (an early return's point), or
    ``t_next`` when the stepping interface returned None."""
    return t_next if reached is None else reached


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
        self._aim: float | None = None  # the point an early return fell short of
        self.early_returns = 0
        self._reset()
        self._start_budget()

    def _reset(self) -> None:
        """Reset the counters (subclass hook)."""

    #: The most steps the run may take before :attr:`budget_end` (None: no budget): the
    #: hint-following schedules' :data:`STEP_BUDGET_FACTOR` × the τ grid's steps unless set.
    step_budget: int | None = None
    #: The budget counts the steps before this time (the end of the prescribed phase).
    budget_end: float = math.inf
    #: The τ grid's own steps to T(1 − δ), for the budget's message (None: not computed).
    grid_steps: int | None = None
    #: Whether the schedule follows the controller's ``h_next`` (only such a schedule has a default budget).
    follows_hint: bool = False
    _budget_setting: int | None = None  # set_budget's values
    _grid_counter: Callable[[float], int] | None = None

    def set_budget(self, budget: int | None, *, grid_steps: Callable[[float], int] | None = None) -> None:
        """Set the step budget: ``budget`` steps, or (None) the default of a T-aware schedule that
        follows the controller's hint, :data:`STEP_BUDGET_FACTOR` × the τ grid's steps from the
        run's start, ``grid_steps(t0)`` (:func:`~ptac_cosim.cosim.schedules.tau_grid_steps` at the
        run's Δτ; None: no default budget)."""
        if budget is not None:
            if isinstance(budget, bool) or not isinstance(budget, int) or budget < 1:
                raise ParameterError("step_budget", budget, "must be an integer >= 1")
        self._budget_setting, self._grid_counter = budget, grid_steps

    def _start_budget(self) -> None:
        budget, counter = self._budget_setting, self._grid_counter
        T, delta = getattr(self, "T", None), getattr(self, "delta", None)  # None: not T-aware
        if T is None or delta is None or counter is None or not self.follows_hint:
            self.step_budget = budget
            return
        self.budget_end = end_time(T, delta)
        self.grid_steps = counter(self.t0) if self.t0 < self.budget_end else 0
        self.step_budget = budget if budget is not None else STEP_BUDGET_FACTOR * max(self.grid_steps, 1)

    def _budget_message(self, k: int, t: float, outputs: Mapping[str, float]) -> str:
        hint, gain = outputs.get("h_next"), outputs.get("gain")
        grid = "" if self.grid_steps is None else f" (the tau grid takes {self.grid_steps} to T(1 - delta))"
        text = (
            f"step budget of {self.step_budget} steps{grid} spent at t = {t!r}, before the end of the prescribed "
            f"phase {self.budget_end!r}"
        )
        if hint is not None:
            text += f"; the controller's h_next = {float(hint):.6g}"
        if gain is not None:
            text += f", its gain K = {float(gain):.6g}"
        return (
            text + ". To meet T in fewer steps: a larger T, smaller gains k or a smaller ||x0||; "
            "or raise [cosim] step_budget"
        )

    def _next(self, k: int, t: float, outputs: Mapping[str, float]) -> float:
        """The next communication point after t (the k-th step starts at t)."""
        raise NotImplementedError

    def next_time(self, k: int, t: float, outputs: Mapping[str, float]) -> float:
        """The next communication point after ``t``, clamped to the stop time (and stretched to it
        when the point would leave a sliver shorter than 1e-6 of the step before the stop)."""
        budget = self.step_budget
        if budget is not None and k >= budget and t < self.budget_end:
            raise StepBudgetExceeded(self._budget_message(k, t, outputs))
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
        except StepBudgetExceeded as exc:
            raise RunStopped(Failure("error", "master", "schedule", t, str(exc))) from None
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
            The point stepped to: the proposed one, or the earlier point an FMU returned early
            at (FMI 3.0); the next call then aims again at the proposed point (:meth:`_stepped`).

        Raises
        ------
        RunStopped
            A schedule failure (:meth:`propose`) or an FMU's Discard or Error.
        """
        t_next = self._aim if self._aim is not None and self._aim > t else self.propose(k, t, outputs)
        return self._stepped(t_next, stepper.step(t, t_next))

    def _stepped(self, t_next: float, reached: float) -> float:
        """After a step aimed at ``t_next`` reached ``reached``: an early return (an FMI 3.0 FMU
        ended the step short, :meth:`~ptac_cosim.cosim.stepper.Stepper.step`) keeps ``t_next`` as the
        next step's aim, so the grid continues from the early-return point to the point the
        schedule had proposed — the schedule's own points (``T(1 − δ)``, T, the stop time) all
        stay on the grid and its counters do not move; returns ``reached`` (None, from a
        stepping interface that does not say: ``t_next``)."""
        reached = reached_point(t_next, reached)
        if reached < t_next:
            self._aim = t_next
            self.early_returns += 1
        else:
            self._aim = None
        return reached

    @property
    def marks(self) -> dict[str, float]:
        """Named instants the grid lands on exactly (e.g. ``{"end_of_prescribed_phase": T(1 − δ)}``)."""
        return {}

    def describe(self) -> str:
        """A one-line description for results (the name, with the parameters)."""
        return self.name

    @property
    def kind(self) -> ScheduleKind:
        """What this schedule implies for the FMUs (:data:`~ptac_cosim.config.settings.SCHEDULE_KINDS`)."""
        return SCHEDULE_KINDS[self.name]


class _PrescribedPhases(StepSchedule):
    """Shared by the T-aware schedules: the end of the prescribed phase and the non-stop tail."""

    def __init__(self, T: float, delta: float, h_max: float) -> None:
        self.T = _positive("T", T)
        self.delta = check_delta("delta", delta)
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
