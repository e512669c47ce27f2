"""A campaign's outcome: its table, the verdict on the prescribed-time property, the summary
and the figure.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .spec import CampaignSpec
from .table import TABLE

__all__ = ["CampaignResult"]


@dataclass
class CampaignResult:
    """A campaign's table (every run in ``runs.csv``, this session's and earlier ones).

    Attributes
    ----------
    spec : CampaignSpec
    out : Path
    rows : list of dict
        One per run, sorted by run id, typed as :func:`read_table` reads them.
    executed : int
        Runs executed by this call (the others were in ``runs.csv`` already).
    wall_time : float
        Seconds this call took (building and starting workers included).
    backend : str
        Where the runs ran.
    """

    spec: CampaignSpec
    out: Path
    rows: list[dict]
    executed: int
    wall_time: float
    backend: str

    @property
    def rate(self) -> float:
        """Runs per second in this call."""
        return self.executed / self.wall_time if self.wall_time > 0 else math.nan

    def column(self, name: str) -> np.ndarray:
        return np.array([r.get(name, math.nan) for r in self.rows])

    def not_met(self) -> list[dict]:
        """The runs that did not meet the prescribed-time property (failed runs included)."""
        return [r for r in self.rows if not r.get("met")]

    def verdict(self) -> str:
        """``all N runs met ...`` or the list of the runs that did not."""
        rule = f"‖x(T(1−δ))‖ ≤ tol·max(1,‖x(0)‖), tol = {self.spec.tol:g}"
        bad, n = self.not_met(), len(self.rows)
        if not bad:
            return f"all {n} runs met the prescribed-time property ({rule})"
        lines = [f"{len(bad)} of {n} runs did not meet the prescribed-time property ({rule}):"]
        for r in bad:
            why = (
                f"‖x(T(1−δ))‖ = {r['xnorm_end']:.3e}, ‖x(0)‖ = {r['xnorm_0']:.3g}"
                if r["status"] == "finished"
                else f"{r['status']}: {r.get('error', '')}"
            )
            soh = r.get("step_over_hint", math.nan)
            if isinstance(soh, float) and math.isfinite(soh):
                why += f" (largest step/h_next {soh:.3g})"
            lines.append(f"  run {r['run']}: {why}")
        return "\n".join(lines)

    def summary(self, *, max_listed: int = 20) -> str:
        """The summary table and the verdict (at most ``max_listed`` runs listed)."""
        s, rows = self.spec, self.rows
        fin = [r for r in rows if r["status"] == "finished"]
        counts = Counter(r["status"] for r in rows)
        lines = [
            f"campaign {s.name}: {len(rows)} of {s.n_runs} runs in {self.out / TABLE} "
            f"(scenario {s.scenario}, {s.samples} samples x {len(s.grid_points)} grid points, seed {s.seed})",
            f"  this call: {self.executed} runs in {self.wall_time:.1f} s ({self.rate:.2f} runs/s) on {self.backend}",
            "  status: " + ", ".join(f"{k} {v}" for k, v in sorted(counts.items())),
            f"  prescribed-time property met: {sum(bool(r['met']) for r in rows)} of {len(rows)}",
        ]
        st = np.array([r.get("settling_time", math.nan) for r in fin], dtype=float)
        st = st[np.isfinite(st)]
        if st.size:
            lines.append(
                f"  settling time to {s.settle_tol:g}·max(1,‖x(0)‖) [s] ({st.size} runs): min {st.min():.4g}  "
                f"median {np.median(st):.4g}  mean {st.mean():.4g}  p95 {np.percentile(st, 95):.4g}  max {st.max():.4g}"
            )
        if fin:
            ratio = [(r["xnorm_end"] / r["xnorm_0"] if r["xnorm_0"] > 0 else math.inf, r["run"]) for r in fin]
            worst = max(ratio)
            lines.append(
                f"  ‖x(T(1−δ))‖/‖x(0)‖ (finished runs): worst {worst[0]:.3e} (run {worst[1]}), "
                f"median {np.median([v for v, _ in ratio]):.3e}"
            )
            if "max_u" in s.metrics:
                mu = np.array([r["max_u"] for r in fin])
                lines.append(
                    f"  max|u| (finished runs): median {np.median(mu):.4g}  p95 {np.percentile(mu, 95):.4g}  "
                    f"max {mu.max():.4g} (run {fin[int(np.argmax(mu))]['run']})"
                )
            if "steps" in s.metrics and "wall_time" in s.metrics:
                lines.append(
                    f"  steps (finished runs): median {np.median([r['steps'] for r in fin]):.0f}; wall time per run: "
                    f"mean {np.mean([r['wall_time'] for r in rows]):.3f} s"
                )
        if len(s.grid_points) > 1:
            lines.append("  by grid point:")
            for g, point in enumerate(s.grid_points):
                mine = [r for r in rows if r["grid"] == g]
                sg = [r["settling_time"] for r in mine if math.isfinite(r.get("settling_time", math.nan))]
                desc = ", ".join(f"{k} = {v}" for k, v in point)
                med = f"{np.median(sg):.4g} s" if sg else "-"
                met = sum(bool(r["met"]) for r in mine)
                lines.append(f"    {desc}: {met} of {len(mine)} met, median settling {med}")
        verdict = self.verdict().splitlines()
        lines += verdict[: max_listed + 1]
        if len(verdict) > max_listed + 1:
            lines.append(f"  ... and {len(verdict) - max_listed - 1} more (met = False in {self.out / TABLE})")
        return "\n".join(lines)

    def plot(self, path: str | Path | None = None) -> Path:
        """Histogram of settling times, ‖x(T(1−δ))‖ vs ‖x(0)‖ (log axes), max|u| distribution."""
        from ..results.plotting import _plt

        plt = _plt()
        path = Path(path) if path is not None else self.out / "summary.png"
        fin = [r for r in self.rows if r["status"] == "finished"]
        fig, axes = plt.subplots(1, 3, figsize=(15, 4.5))
        st = np.array([r.get("settling_time", math.nan) for r in fin], dtype=float)
        st = st[np.isfinite(st)]
        ax = axes[0]
        if st.size:
            ax.hist(st, bins=min(40, max(5, st.size // 5)), color="C0")
        if self.spec.data.get("grid") is None and fin:
            ax.axvline(fin[0]["t_end"], color="0.4", ls="--", lw=0.8, label="T(1−δ)")
            ax.legend()
        ax.set(xlabel="settling time [s]", ylabel="runs", title=f"settling to {self.spec.settle_tol:g}·max(1,‖x(0)‖)")
        ax = axes[1]
        x0 = np.array([r["xnorm_0"] for r in fin])
        xe = np.maximum(np.array([r["xnorm_end"] for r in fin]), 1e-300)
        met = np.array([bool(r["met"]) for r in fin], dtype=bool)
        if fin:
            ax.loglog(x0[met], xe[met], ".", ms=3, color="C0", label="met")
            if (~met).any():
                ax.loglog(x0[~met], xe[~met], "x", ms=4, color="C3", label="not met")
            grid = np.geomspace(max(x0.min(), 1e-3), max(x0.max(), 1.0), 50)
            ax.loglog(grid, self.spec.tol * np.maximum(1.0, grid), "k--", lw=0.8, label="tol·max(1,‖x(0)‖)")
            ax.legend()
        others = len(self.rows) - len(fin)
        title = f"{len(fin)} finished runs" + (f" ({others} others not shown)" if others else "")
        ax.set(xlabel="‖x(0)‖", ylabel="‖x(T(1−δ))‖", title=title)
        ax = axes[2]
        mu = np.array([r.get("max_u", math.nan) for r in fin], dtype=float)
        mu = mu[np.isfinite(mu) & (mu > 0)]
        if mu.size:
            ax.hist(mu, bins=np.geomspace(mu.min(), mu.max() * 1.0001, min(40, max(5, mu.size // 5))), color="C2")
            ax.set_xscale("log")
        ax.set(xlabel="max|u|", ylabel="runs", title="max|u| (finished runs)")
        n_bad = len(self.not_met())
        fig.suptitle(f"campaign {self.spec.name}: {len(self.rows)} runs, {n_bad} not meeting the property")
        fig.tight_layout()
        path.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=110)
        plt.close(fig)
        return path
