"""Figures like the paper's: states, control, estimates, and ‖x‖ on a log axis.

matplotlib is imported when a figure is drawn (non-interactive Agg backend), never at
package import.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

__all__ = ["plot_result", "plot_modes", "plot_cosim", "plot_compare"]


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _names(data: np.ndarray, prefix: tuple[str, ...]) -> list[str]:
    return [n for n in data.dtype.names if n.startswith(prefix)]


def _mark_T(ax, T: float | None) -> None:
    if T is not None:
        ax.axvline(T, color="0.5", lw=0.8, ls="--")


def plot_result(data: np.ndarray, path: Path, *, title: str, T: float | None = None) -> Path:
    """One figure: states, u, ‖x‖ (log) and estimates of one run; returns the PNG path."""
    plt = _plt()
    t = data["time"]
    states = _names(data, ("x",))
    estimates = _names(data, ("theta_hat", "delta_hat", "rho_hat"))
    fig, axes = plt.subplots(2, 2, figsize=(11, 7), constrained_layout=True)
    ax = axes[0, 0]
    for name in states:
        ax.plot(t, data[name], label=name)
    ax.set(xlabel="t [s]", ylabel="state", title="states")
    ax.legend()
    ax = axes[0, 1]
    ax.plot(t, data["u"], color="C3")
    ax.set(xlabel="t [s]", ylabel="u", title="control input u")
    ax = axes[1, 0]
    norm = np.linalg.norm(np.column_stack([data[n] for n in states]), axis=1)
    ax.semilogy(t, np.maximum(norm, 1e-300))
    ax.set(xlabel="t [s]", ylabel="‖x‖₂", title="‖x(t)‖ (log)")
    ax = axes[1, 1]
    for name in estimates:
        ax.plot(t, data[name], label=name)
    ax.set(xlabel="t [s]", title="estimates")
    ax.legend()
    for a in axes.flat:
        _mark_T(a, T)
        a.grid(alpha=0.3)
    fig.suptitle(title)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_modes(runs: Sequence[tuple[str, np.ndarray]], path: Path, *, title: str) -> Path:
    """The modes on shared axes (paper Figs. 6–9): x1, x2, u, ‖x‖ (log), estimates."""
    plt = _plt()
    first = runs[0][1]
    states = _names(first, ("x",))
    estimates = _names(first, ("theta_hat", "delta_hat", "rho_hat"))
    panels = [*states, "u", "norm", *estimates]
    cols = 3
    rows = -(-len(panels) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(14, 3.4 * rows), constrained_layout=True, sharex=True)
    for ax, panel in zip(axes.flat, panels, strict=False):
        for label, data in runs:
            t = data["time"]
            if panel == "norm":
                norm = np.linalg.norm(np.column_stack([data[n] for n in states]), axis=1)
                ax.semilogy(t, np.maximum(norm, 1e-300), label=label)
            else:
                ax.plot(t, data[panel], label=label)
        ax.set(title="‖x(t)‖ (log)" if panel == "norm" else panel)
        ax.grid(alpha=0.3)
    for ax in axes.flat[len(panels) :]:
        ax.set_visible(False)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    axes.flat[0].legend()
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
    states = _names(runs[0][1], ("x",))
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
                norm = np.maximum(np.linalg.norm(np.column_stack([data[n] for n in states]), axis=1), floor)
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


def plot_cosim(data: np.ndarray, path: Path, *, title: str, T: float | None = None) -> Path:
    """A co-simulation: states, u, estimates, ‖x‖ and the step size h (log axes); for the
    prescribed-time mode also ‖x‖ and h against the time to go T − t (log–log)."""
    plt = _plt()
    t = data["time"]
    states = [n for n in data.dtype.names if n.startswith("x") and n[1:].isdigit()]
    estimates = _names(data, ("theta_hat", "delta_hat", "rho_hat"))
    norm = np.linalg.norm(np.column_stack([data[n] for n in states]), axis=1)
    fig, axes = plt.subplots(2, 3, figsize=(15, 7.5), constrained_layout=True)
    ax = axes[0, 0]
    for name in states:
        ax.plot(t, data[name], ".-", ms=2, label=name)
    ax.set(xlabel="t [s]", title="states")
    ax.legend()
    ax = axes[0, 1]
    ax.plot(t, data["u"], ".-", ms=2, color="C3")
    ax.set(xlabel="t [s]", title="control input u (held over each step)")
    ax = axes[0, 2]
    for name in estimates:
        ax.plot(t, data[name], label=name)
    ax.set(xlabel="t [s]", title="estimates" if estimates else "estimates (not recorded)")
    if estimates:
        ax.legend()
    ax = axes[1, 0]
    ax.semilogy(t, np.maximum(norm, 1e-300), ".-", ms=2)
    ax.set(xlabel="t [s]", title="‖x(t)‖ (log)")
    ax = axes[1, 1]
    h = data["h"]
    ax.semilogy(t[h > 0], h[h > 0], ".", ms=3)
    ax.set(xlabel="t [s]", title=f"step size h ({int(np.count_nonzero(h > 0))} steps)")
    ax = axes[1, 2]
    if T is not None:
        before = t < T
        ax.loglog(T - t[before], np.maximum(norm[before], 1e-300), ".-", ms=2, label="‖x‖")
        ax.loglog(T - t[before & (h > 0)], h[before & (h > 0)], ".", ms=3, label="h")
        ax.invert_xaxis()
        ax.set(xlabel="T − t [s]", title="approaching T (log–log)")
        ax.legend()
    else:
        ax.set_visible(False)
    for a in axes.flat[:5]:
        _mark_T(a, T)
    for a in axes.flat:
        a.grid(alpha=0.3)
    fig.suptitle(title)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
