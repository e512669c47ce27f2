"""A trajectory's summary in words: what ``run`` and ``reference`` print.

Every number comes from :mod:`ptac_cosim.results.metrics` (the norm is ‖x‖₂, so labelled).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..core.clock import end_time
from . import metrics

if TYPE_CHECKING:
    from .trajectory import Trajectory

__all__ = ["summary", "status_lines", "cosim_lines"]

N = metrics.NORM


def summary(traj: Trajectory) -> str:
    """The summary of a co-simulation or a reference run (by its engine)."""
    return _reference_summary(traj) if traj.engine == "reference" else _cosim_summary(traj)


def _header(traj: Trajectory) -> str:
    exp = traj.experiment
    if exp is None:
        return "system run"
    return f"scenario {exp.name} — mode {exp.mode}, T = {exp.T:g} s, stop time {exp.stop_time:g} s"


def status_lines(traj: Trajectory) -> list[str]:
    """How the run went: status, steps, schedule, wall time (and the failure)."""
    lines = [f"status {traj.status}: {traj.steps} steps, schedule {traj.schedule}, wall time {traj.wall_time:.2f} s"]
    if traj.failure is not None:
        lines.append(f"  {traj.failure}")
    return lines


def _cosim_summary(traj: Trajectory) -> str:
    exp = traj.experiment
    lines = [_header(traj)]
    if exp is not None:
        given = "delta" in exp.scenario.data.get("simulation", {})
        lines.append(f"  settings: {exp.settings.describe()}; delta {exp.delta:g}" + ("" if given else " (default)"))
    lines += [f"  {line}" for line in status_lines(traj)]
    T = exp.T if exp is not None and exp.is_prescribed else None
    return "\n".join([*lines, *cosim_lines(traj, T=T)])


def cosim_lines(traj: Trajectory, *, T: float | None) -> list[str]:
    """‖x(0)‖₂ and max|u|, the norm at T(1 − δ) and the steps to T(1 − 10⁻³), T(1 − 10⁻⁶),
    T(1 − 10⁻⁹) (given the prescribed time T), the final values — of a co-simulation."""
    d = traj.data
    if not len(d):
        return []
    u = d["u"] if "u" in d.dtype.names else np.zeros(len(d))
    norm = traj.norm()
    ref = metrics.scale(norm[0])
    lines = [f"  ‖x(0)‖₂ = {norm[0]:.6g}    max|u| = {metrics.max_abs(u):.6g}"]
    t_end = traj.marks.get("end_of_prescribed_phase")
    k = metrics.index_at(d["time"], t_end) if t_end is not None else None
    if k is not None:
        lines.append(
            f"  at T(1 - δ) = {d['time'][k]:.12g} (step {k}): {N} = {norm[k]:.4e} "
            f"= {norm[k] / ref:.3e}·max(1, ‖x(0)‖₂), |u| = {abs(u[k]):.3e}"
        )
    if T is not None:
        for delta in (1e-3, 1e-6, 1e-9):
            n = traj.steps_to(end_time(T, delta) * (1 - 1e-15))
            where = (
                f"{n} (at t = {d['time'][n]:.12g}, {N} = {norm[n] / ref:.3e}·max(1, ‖x(0)‖₂))"
                if n >= 0
                else "not reached"
            )
            lines.append(f"  steps to T(1 - {delta:g}): {where}")
    lines.append(f"  final: t = {d['time'][-1]:.6g}, {N} = {norm[-1]:.4e}, u = {u[-1]:.3e}")
    return lines


def _reference_summary(traj: Trajectory) -> str:
    exp, d, st = traj.experiment, traj.data, traj.stats
    lines = [_header(traj)]
    norm = traj.norm()
    lines.append(f"  ‖x(0)‖₂ = {norm[0]:.6g}    max|u| = {metrics.max_abs(d['u']):.6g}")
    for label, t in exp.checkpoints:
        if label != "T(1-δ)":
            lines.append(f"  {N} at t = {label:<10} = {traj.norm_at(t):.6e}")
    if exp.is_prescribed:
        t_end = st["handover_time"]
        k = metrics.index_at(d["time"], t_end)
        lines.append(f"  at T(1 - δ) = {t_end:.12g}: {N} = {norm[k]:.6e}, |u| = {abs(d['u'][k]):.3e}")
    est = ", ".join(f"{n} = {d[n][-1]:.6g}" for n in traj.estimate_names())
    lines.append(f"  final estimates: {est}")
    lines.append(
        f"  solver: {st['method']} rtol={st['rtol']:g} atol={st['atol']:g}"
        + (f" (τ phase {st['atol_tau']:g})" if exp.is_prescribed else "")
        + f", {st['pieces']} pieces, "
        f"{st['nfev']} RHS evaluations; wall time {traj.wall_time:.2f} s"
    )
    return "\n".join(lines)
