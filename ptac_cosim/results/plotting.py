"""Figures like the paper's: states, control, estimates, and ‖x‖ on a log axis.

matplotlib is imported when a figure is drawn (non-interactive Agg backend), never at
package import.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from . import metrics

__all__ = ["plot_result", "plot_modes", "plot_cosim", "plot_compare", "SIGNAL_LABELS", "signal_label"]


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _mark_T(ax, T: float | None) -> None:
    if T is not None:
        ax.axvline(T, color="0.5", lw=0.8, ls="--")


def plot_result(
    data: np.ndarray,
    path: Path,
    *,
    title: str,
    T: float | None = None,
    labels: dict | None = None,
    estimates: Sequence[str] | None = None,
) -> Path:
    """One monolithic run, one quantity per axis: each state and u (row 1), ‖x‖₂ (log) and each
    estimate (row 2, log where it spans decades), T marked and labelled; returns the PNG path."""
    plt = _plt()
    t = data["time"]
    states = metrics.state_names(data)
    estimates = metrics.estimate_fields(data.dtype.names, estimates)
    rows = [[*states, "u"], ["norm", *estimates]]
    fig = plt.figure(figsize=(3.8 * max(len(r) for r in rows), 6.6), constrained_layout=True)
    for sub, row in zip(fig.subfigures(2, 1), rows, strict=True):
        for ax, panel in zip(np.atleast_1d(sub.subplots(1, len(row))), row, strict=True):
            if panel == "norm":
                ax.semilogy(t, np.maximum(metrics.norm(data), 1e-300))
                ax.set(title="‖x(t)‖₂ (log)", ylabel="‖x‖₂")
            else:
                ax.plot(t, data[panel], color="C3" if panel == "u" else "C0" if panel in states else "C1")
                if panel in estimates and _spans_decades(data[panel]):
                    ax.set_yscale("log")
                    _log_limits(ax, data[panel])
                ax.set(title=panel if panel in states or panel == "u" else f"estimate {panel}")
                ax.set(ylabel=signal_label(panel, labels))
            ax.set(xlabel="t [s]")
            _mark_T_labelled(ax, T)
            ax.grid(alpha=0.3)
    fig.suptitle(title)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_modes(
    runs: Sequence[tuple[str, np.ndarray]],
    path: Path,
    *,
    title: str,
    T: float | None = None,
    labels: dict | None = None,
    estimates: Sequence[str] | None = None,
) -> Path:
    """The modes on shared axes (paper Figs. 6–9), one quantity per axis.

    Row 1, on [0, 2T] where the prescribed-time mode acts: each state, u and ‖x‖₂ (log), T
    marked. Row 2, the same window: each estimate on its own axis. Row 3, the long run over
    the whole horizon: ‖x‖₂ (log).
    """
    plt = _plt()
    first = runs[0][1]
    states = metrics.state_names(first)
    estimates = metrics.estimate_fields(first.dtype.names, estimates)
    horizon = max(float(d["time"][-1]) for _, d in runs if len(d))
    window = min(2 * T, horizon) if T is not None else horizon
    rows = [([*states, "u", "norm"], window), (estimates, window), (["norm"], horizon)]
    rows = [(panels, end) for panels, end in rows if panels]
    fig = plt.figure(figsize=(15, 3.2 * len(rows)), constrained_layout=True)
    subfigs = np.atleast_1d(fig.subfigures(len(rows), 1))
    for r, (sub, (panels, end)) in enumerate(zip(subfigs, rows, strict=True)):
        axes = np.atleast_1d(sub.subplots(1, len(panels)))
        sub.suptitle(f"t in [0, {end:g}] s" + (" (the whole run)" if r == len(rows) - 1 and end > window else ""))
        for ax, panel in zip(axes, panels, strict=True):
            for label, data in runs:
                keep = data["time"] <= end
                t = data["time"][keep]
                if panel == "norm":
                    ax.semilogy(t, np.maximum(metrics.norm(data)[keep], 1e-300), label=label)
                else:
                    ax.plot(t, data[panel][keep], label=label)
            if panel == "norm":
                ax.set(title="‖x(t)‖₂ (log)", ylabel="‖x‖₂")
            else:
                ax.set(title=panel, ylabel=signal_label(panel, labels))
            ax.set(xlabel="t [s]", xlim=(0, end))
            _mark_T_labelled(ax, T if T is not None and T <= end else None)
            ax.grid(alpha=0.3)
        if r == 0:
            axes[0].legend(fontsize=8)
    fig.suptitle(title)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_compare(runs: Sequence[tuple[str, np.ndarray]], path: Path, *, title: str, T: float) -> Path:
    """Controllers on shared axes (``ptac-cosim compare``).

    Panels: each x_i, u and ‖x‖ (log) against t with T marked, and ‖x‖ against T − t on
    log-log axes (t < T), where the approach to T is visible.
    """
    plt = _plt()
    states = metrics.state_names(runs[0][1])
    panels = [*states, "u", "norm", "approach"]
    cols = 2
    rows = -(-len(panels) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(12, 3.3 * rows), constrained_layout=True, squeeze=False)
    floor = 1e-300
    for ax, panel in zip(axes.flat, panels, strict=False):
        for label, data in runs:
            if not len(data):
                continue
            t = data["time"]
            if panel in ("norm", "approach"):
                norm = np.maximum(metrics.norm(data), floor)
                if panel == "norm":
                    ax.semilogy(t, norm, label=label)
                else:
                    before = t < T
                    ax.loglog(T - t[before], norm[before], label=label)
            else:
                ax.plot(t, data[panel], label=label)
        if panel == "approach":
            ax.invert_xaxis()
            ax.set(title="‖x‖₂ approaching T (log-log)", xlabel="T − t [s]")
        else:
            ax.set(title="‖x(t)‖₂ (log)" if panel == "norm" else panel, xlabel="t [s]")
            _mark_T(ax, T)
        ax.grid(alpha=0.3)
    for ax in axes.flat[len(panels) :]:
        ax.set_visible(False)
    axes.flat[len(panels) - 1].legend()
    fig.suptitle(f"{title} — dashed line: T = {T:g} s")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


#: Axis labels of the plants' signals (their physical meaning and unit), by plant name; a
#: signal not listed is labelled by its name. ``core`` holds the models; their labels live here.
SIGNAL_LABELS: dict[str, dict[str, str]] = {
    "wing-rock": {
        "x1": "x1: roll angle φ [rad]",
        "x2": "x2: roll rate p [rad/s]",
        "u": "u: aileron input C_δA [–]",
    },
    "benchmark": {"x1": "x1 [–]", "x2": "x2 [–]", "x3": "x3 [–]", "u": "u [–]"},
}
#: The estimates' labels.
ESTIMATE_LABELS = {"delta_hat": "δ̂ (disturbance bound estimate)", "rho_hat": "ρ̂ (estimate of 1/b)"}


def signal_label(name: str, labels: dict | None = None) -> str:
    """The axis label of a signal: the plant's table, the estimates' names, else the name."""
    if labels and name in labels:
        return labels[name]
    if name in ESTIMATE_LABELS:
        return ESTIMATE_LABELS[name]
    if name.startswith("theta_hat_"):
        return f"θ̂{name.rsplit('_', 1)[1]} (parameter estimate)"
    return name


def _mark_T_labelled(ax, T: float | None) -> None:
    if T is None:
        return
    ax.axvline(T, color="0.35", lw=0.9, ls="--")
    lo, hi = ax.get_xlim()
    left = hi > lo and (T - lo) / (hi - lo) < 0.2  # near the left edge: the label goes right of the line
    ax.annotate(
        f"T = {T:g} s", xy=(T, 1.0), xycoords=("data", "axes fraction"), xytext=(3 if left else -3, -12),
        textcoords="offset points", fontsize=8, color="0.25", ha="left" if left else "right",
    )  # fmt: skip


def _log_limits(ax, *arrays: np.ndarray, axis: str = "y") -> None:
    """Limits of a log axis: the data's positive range, at least a decade wide, no minor labels."""
    from matplotlib.ticker import NullFormatter

    values = np.concatenate([np.asarray(a, float).ravel() for a in arrays]) if arrays else np.zeros(0)
    values = values[np.isfinite(values) & (values > 0)]
    if values.size:
        lo, hi = float(values.min()), float(values.max())
        if hi / lo < 10:
            mid = math.sqrt(lo * hi)
            lo, hi = mid / 10**0.5, mid * 10**0.5
        (ax.set_ylim if axis == "y" else ax.set_xlim)(lo / 1.5, hi * 1.5)
    (ax.yaxis if axis == "y" else ax.xaxis).set_minor_formatter(NullFormatter())


def _spans_decades(y: np.ndarray) -> bool:
    """Positive values whose range covers more than two decades (then a log axis reads better)."""
    y = y[np.isfinite(y)]
    if not y.size or np.any(y <= 0):
        return False
    return bool(np.max(y) / np.min(y) > 100.0)


def plot_cosim(
    data: np.ndarray,
    path: Path,
    *,
    title: str,
    T: float | None = None,
    reference: np.ndarray | None = None,
    labels: dict | None = None,
    estimates: Sequence[str] | None = None,
) -> Path:
    """A co-simulation, one quantity per axis (``estimates``: their names, the law's; default:
    the recorded fields named like estimates, :func:`ptac_cosim.results.metrics.estimate_fields`).

    Row 1: each state and u (drawn as held: steps-post), the monolithic ``reference`` (when
    given) in grey under them. Row 2: ‖x‖₂ (log, with the reference's), the step size h (log)
    and, for the prescribed-time mode, ‖x‖₂ and h against the time to go T − t (log–log).
    Row 3: each estimate on its own axis (log where it spans decades). T is marked and
    labelled; ``labels`` gives the signals' axis labels (see :data:`SIGNAL_LABELS`).
    """
    plt = _plt()
    t = data["time"]
    states = metrics.state_names(data)
    estimates = metrics.estimate_fields(data.dtype.names, estimates)
    norm = metrics.norm(data)
    ref = reference if reference is not None and len(reference) else None
    ref_style = dict(color="0.6", lw=2.2, alpha=0.8, label="reference (monolithic)")
    rows = [[*states, "u"], ["norm", "h", *(["approach"] if T is not None else [])]]
    if estimates:
        rows.append(estimates)
    fig = plt.figure(figsize=(15, 3.3 * len(rows)), constrained_layout=True)
    subfigs = np.atleast_1d(fig.subfigures(len(rows), 1))
    for sub, row in zip(subfigs, rows, strict=True):
        axes = np.atleast_1d(sub.subplots(1, len(row)))
        for ax, panel in zip(axes, row, strict=True):
            if panel == "norm":
                if ref is not None:
                    ax.semilogy(ref["time"], np.maximum(metrics.norm(ref), 1e-300), **ref_style)
                ax.semilogy(t, np.maximum(norm, 1e-300), ".-", ms=2, color="C0", label="co-simulation")
                ax.set(xlabel="t [s]", ylabel="‖x‖₂", title="‖x(t)‖₂ (log)")
                ax.legend(fontsize=8)
                _mark_T_labelled(ax, T)
            elif panel == "h":
                h = data["h"]
                ax.semilogy(t[h > 0], h[h > 0], ".", ms=3, color="C2")
                _log_limits(ax, h[h > 0])
                ax.set(
                    xlabel="t [s]", ylabel="h [s]", title=f"communication step h ({int(np.count_nonzero(h > 0))} steps)"
                )
                _mark_T_labelled(ax, T)
            elif panel == "approach":
                h = data["h"]
                before = t < T
                ax.loglog(T - t[before], np.maximum(norm[before], 1e-300), ".-", ms=2, label="‖x‖₂")
                ax.loglog(T - t[before & (h > 0)], h[before & (h > 0)], ".", ms=3, label="h [s]")
                _log_limits(ax, T - t[before], axis="x")
                _log_limits(ax, norm[before], h[before & (h > 0)])
                ax.invert_xaxis()
                ax.set(xlabel="time to go T − t [s]", title="approaching T (log–log)")
                ax.legend(fontsize=8)
            else:
                y = data[panel]
                if ref is not None and panel in ref.dtype.names:
                    ax.plot(ref["time"], ref[panel], **ref_style)
                if panel == "u":
                    ax.step(t, y, where="post", color="C3", lw=1.0, label="co-simulation (held)")
                    ax.set(title="control input u (held over each step)")
                else:
                    ax.plot(t, y, ".-", ms=2, color="C0" if panel in states else "C1", label="co-simulation")
                    ax.set(title=panel if panel in states else f"estimate {panel}")
                if panel in estimates and _spans_decades(y):
                    ax.set_yscale("log")
                    _log_limits(ax, y)
                ax.set(xlabel="t [s]", ylabel=signal_label(panel, labels))
                if ref is not None or panel == "u":
                    ax.legend(fontsize=8)
                _mark_T_labelled(ax, T)
            ax.grid(alpha=0.3)
    fig.suptitle(title)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
