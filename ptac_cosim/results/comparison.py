"""One trajectory against another — a co-simulation against its monolithic reference.

fmpy's ``validate_signal`` bands for x, u and the estimates, ‖x‖₂ at the experiment's
checkpoints (:attr:`~ptac_cosim.config.experiment.Experiment.checkpoints`) and max|u|, each from
:mod:`ptac_cosim.results.metrics`; :meth:`Comparison.table` says what being outside a band means.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from . import metrics

if TYPE_CHECKING:
    from .trajectory import Trajectory

__all__ = ["Comparison", "compare_trajectories"]


def _signal_note(name: str, out: int, total: int, deviation: float, *, estimate: bool) -> str:
    dev = f"off by up to {deviation:.2%} of its peak"
    if out == 0:
        return f"within the band ({dev})"
    if estimate:
        why = "the estimators integrate x held over each step, the reference a continuous x; not in the verdict"
    elif name == "u":
        why = "u is held over each step and computed from the sampled x"
    else:
        why = "the sampled loop leaves the continuous one's trajectory"
    return f"{out} of {total} samples outside the band, {dev}: {why}"


@dataclass
class Comparison:
    """A run against a reference: fmpy bands per signal and norms at checkpoints.

    Attributes
    ----------
    bands : dict
        Signal → (samples outside fmpy's ``validate_signal`` band, samples).
    checkpoints : list
        (label, t on the run's grid or None when no grid point is near, ‖x‖₂ of the run,
        ‖x‖₂ of the reference at that time).
    max_u : tuple
        (run, reference, relative difference).
    deviation : dict
        Signal → largest |run − reference| over the reference's peak |value|.
    estimates : tuple of str
        Which of the signals are estimates (the law's names).
    x_tol : float or None
        The experiment's tolerance of the prescribed-time property, with ``scale``
        (max(1, ‖x(0)‖₂)) for the note.
    """

    bands: dict
    checkpoints: list
    max_u: tuple
    deviation: dict = field(default_factory=dict)
    estimates: tuple = ()
    x_tol: float | None = None
    scale: float | None = None

    @property
    def within_bands(self) -> bool:
        return all(out == 0 for out, _ in self.bands.values())

    def table(self) -> str:
        """The comparison, one line per signal saying what being outside the band means here."""
        lines = ["comparison with the monolithic reference (fmpy validate_signal bands):"]
        for name, (out, total) in self.bands.items():
            note = _signal_note(name, out, total, self.deviation.get(name, math.nan), estimate=name in self.estimates)
            lines.append(f"  {name:<12} {note}")
        lines.append(f"  {'checkpoint':<12} {'t (co-sim)':>16} {'‖x‖₂ co-sim':>13} {'‖x‖₂ reference':>14}")
        for label, t, xc, xr in self.checkpoints:
            if t is None:
                lines.append(f"  {label:<12} {'—':>16} {'not reached':>13} {xr:>14.4e}  (no grid point near it)")
            else:
                lines.append(f"  {label:<12} {t:>16.12g} {xc:>13.4e} {xr:>14.4e}")
        reached = [c for c in self.checkpoints if c[1] is not None]
        if reached and self.x_tol is not None and self.scale:
            label, _, xc, xr = reached[-1]
            bound = self.x_tol * self.scale
            if xc <= bound and xr <= bound:
                pace = "faster" if xc < xr else "slower"
                lines.append(
                    f"  at {label} both are below x_tol·max(1, ‖x(0)‖₂) = {bound:.3g}; the sampled loop (u held "
                    f"over each step) decays {pace} near T than the continuous one, which does not matter for "
                    "the property"
                )
            elif xc > bound >= xr:
                lines.append(
                    f"  at {label} the co-simulation is above x_tol·max(1, ‖x(0)‖₂) = {bound:.3g}, the reference below"
                )
        c, r, e = self.max_u
        lines.append(f"  max|u|: co-sim {c:.6g}, reference {r:.6g}, relative difference {e:.2%}")
        return "\n".join(lines)


def _near(run: Trajectory, t_grid: float, t: float) -> bool:
    """Whether a grid point at t_grid ≤ t stands for the checkpoint t: within half the time left
    to T (prescribed mode, t < T) or 10 % of t, and not past the end of the run."""
    time = run.time
    if not len(time) or time[-1] < t:
        return False
    exp = run.experiment
    span = 0.5 * (exp.T - t) if exp.is_prescribed and t < exp.T else 0.1 * abs(t)
    return t - t_grid <= span


def compare_trajectories(run: Trajectory, reference: Trajectory) -> Comparison:
    """Bands (fmpy ``validate_signal``) for x, u and the estimates; ‖x‖₂ at the checkpoints;
    max|u| — of ``run`` against ``reference`` (both of the same experiment)."""
    from fmpy.util import validate_signal

    d, r = run.data, reference.data
    stop = min(d["time"][-1], r["time"][-1])
    keep = d["time"] <= stop
    bands, deviation = {}, {}
    for name in [*run.state_names(), "u", *reference.estimate_names()]:
        if name not in d.dtype.names:
            continue
        _, _, _, out = validate_signal(d["time"][keep], d[name][keep], r["time"].copy(), r[name])
        bands[name] = (int(np.count_nonzero(out)), int(np.count_nonzero(keep)))
        peak = metrics.max_abs(r[name]) if len(r) else 0.0
        diff = np.abs(d[name][keep] - np.interp(d["time"][keep], r["time"], r[name]))
        deviation[name] = float(np.max(diff)) / peak if peak > 0 and diff.size else 0.0
    exp = run.experiment
    marks = exp.checkpoints if exp.is_prescribed else [(lbl, t) for lbl, t in exp.checkpoints if t <= stop]
    norm = run.norm()
    checkpoints = []
    for label, t in marks:
        k = run.at(t)
        tc = float(d["time"][k])
        if _near(run, tc, t):
            ref_x = [np.interp(tc, r["time"], r[n]) for n in run.state_names()]
            checkpoints.append((label, tc, float(norm[k]), metrics.norm_of(ref_x)))
        else:  # the grid jumps over it (or the run stopped before): not shown as if reached
            ref_x = [np.interp(t, r["time"], r[n]) for n in run.state_names()]
            checkpoints.append((label, None, math.nan, metrics.norm_of(ref_x)))
    cu, ru = metrics.max_abs(d["u"]), metrics.max_abs(r["u"])
    return Comparison(
        bands=bands,
        checkpoints=checkpoints,
        max_u=(cu, ru, abs(cu - ru) / ru if ru else math.inf),
        deviation=deviation,
        estimates=tuple(reference.estimate_names()),
        x_tol=exp.validation.x_tol,
        scale=metrics.scale(norm[0]) if len(norm) else None,
    )
