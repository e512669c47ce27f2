"""The sampled-data reference: the FMUs' closed loop without FMUs or a master.

The plant is integrated exactly between communication points with u held
(:func:`~ptac_cosim.core.stepping.plant_step`, DOP853 at rtol 1e-12, split at its switching
instants), and the controller is the very object the controller FMU wraps
(:class:`~ptac_cosim.core.sampled.SampledController`), stepped on the same schedules the
master uses. So it gives the co-simulation's trajectory (to the plant integrator's
tolerance) at a fraction of its cost, and it can do what an FMI importer cannot: tell the
controller the real length of the coming step (``oracle_step``), which measures what the
step-aware law's step prediction costs.
"""

from __future__ import annotations

import math
import time as _time

import numpy as np

from ..config.experiment import Experiment
from ..config.scenario import Scenario
from ..core.law import AdaptiveLaw
from ..core.sampled import SampledController, SamplingParams
from ..core.stepping import plant_step
from ..cosim.schedule_base import StepBudgetExceeded
from ..cosim.schedules import make_schedule
from ..results.trajectory import Trajectory

__all__ = ["simulate_sampled"]


def simulate_sampled(
    exp: Experiment | Scenario,
    *,
    law: AdaptiveLaw | None = None,
    sampling: SamplingParams | None = None,
    schedule: str | None = None,
    dtau: float | None = None,
    h_max: float | None = None,
    h: float | None = None,
    stop_time: float | None = None,
    oracle_step: bool = False,
    max_steps: int = 1_000_000,
    blowup: float = 1e12,
) -> Trajectory:
    """Run the experiment's loop as the co-simulation does, without FMUs.

    Parameters
    ----------
    exp : Experiment or Scenario
        What to simulate (a resolved scenario is taken as :meth:`Experiment.from_scenario`).
    law : AdaptiveLaw, optional
        Default ``scn.build_law()``.
    sampling : SamplingParams, optional
        The controller's discretisation and step rules (default: the defaults, with the
        schedule's ``dtau`` and ``h_max``, as ``ptac-cosim run`` hands them to the FMU).
    schedule, dtau, h_max, h
        As :func:`ptac_cosim.cosim.schedules.make_schedule`; default: the experiment's settings.
    stop_time : float, optional
        Default: the scenario's.
    oracle_step : bool
        Tell the controller each step's true length before it computes u (the implicit law
        then needs no prediction).
    max_steps : int
        Budget of communication steps.
    blowup : float
        ‖x‖∞ beyond which the run is stopped as diverged.
    """
    if not isinstance(exp, Experiment):
        exp = Experiment.from_scenario(exp)
    scn, settings = exp.scenario, exp.settings
    schedule = settings.schedule if schedule is None else schedule
    dtau = settings.dtau if dtau is None else dtau
    h_max = settings.h_max if h_max is None else h_max
    h = settings.h if h is None else h
    law = law or scn.build_law()
    if sampling is None:
        sampling = SamplingParams(dtau=dtau, h_max=h_max, **scn.sampling)
    p = scn.params
    sched = make_schedule(
        schedule, T=p.T, delta=scn.delta, dtau=dtau, h_max=h_max, h=h, prescribed=p.mode == "prescribed",
        step_budget=settings.step_budget, honours_hint=sampling.discretisation != "emulation",
    )  # fmt: skip
    stop = scn.stop_time if stop_time is None else float(stop_time)
    ctrl = SampledController(law, sampling)
    x = np.array(scn.x0, dtype=float)
    names = ["time", *(f"x{i + 1}" for i in range(law.n)), "u", *law.estimate_names, *law.diagnostic_names]
    names += ["mu", "h_next"]
    sched.start(0.0, stop)
    start = _time.perf_counter()
    rows, k, status = _run_loop(
        ctrl, sched, scn.plant, x, stop, oracle_step=oracle_step, max_steps=max_steps, blowup=blowup
    )
    data = np.array([tuple(r) for r in rows], dtype=[(nm, np.float64) for nm in names])
    return Trajectory(
        data=data,
        status=status,
        steps=k,
        wall_time=_time.perf_counter() - start,
        schedule=sched.describe(),
        marks=sched.marks,
        engine="sampled",
        experiment=exp,
    )


def _run_loop(
    ctrl: SampledController,
    sched,
    plant,
    x: np.ndarray,
    stop: float,
    *,
    oracle_step: bool,
    max_steps: int,
    blowup: float,
) -> tuple[list[list[float]], int, str]:
    """The communication steps from t = 0 to ``stop``: the controller's output at x(t_k), the
    schedule's next point, the controller's and the plant's step; returns the rows (t, x, u,
    estimates, diagnostics, μ, h_next), the steps taken and the run's status."""
    rows: list[list[float]] = []
    t, k, status = 0.0, 0, "finished"
    while True:
        for i, v in enumerate(x):
            ctrl.set_input(i, float(v))
        out = ctrl.output()
        try:
            t_next = min(sched.next_time(k, t, {"h_next": out.h_next, "gain": out.gain}), stop) if t < stop else t
        except StepBudgetExceeded as exc:
            rows.append([t, *x, out.u, *out.est, *out.diag, out.mu, out.h_next])
            status = f"stopped: {exc}"
            break
        if oracle_step and t_next > t:
            out = ctrl.oracle_output(t_next - t)
        rows.append([t, *x, out.u, *out.est, *out.diag, out.mu, out.h_next])
        if not t < stop:
            break
        if k >= max_steps:
            status = f"stopped: {max_steps} steps"
            break
        step = t_next - t
        why = ctrl.step(t, step)
        if why:
            status = f"refused: {why}"
            break
        try:
            x = plant_step(plant, t, step, x, out.u)
        except (RuntimeError, ArithmeticError, ValueError) as exc:
            status = f"diverged: {exc}"
            break
        k += 1
        t = t_next
        if not np.all(np.isfinite(x)) or float(np.max(np.abs(x))) > blowup:
            status = f"diverged: ||x||inf > {blowup:g} at t = {t!r}"
            rows.append([t, *x, math.nan, *out.est, *out.diag, out.mu, out.h_next])
            break
    return rows, k, status
