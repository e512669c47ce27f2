"""A user's own strict-feedback plants at the defaults: 200 draws of ‖x(0)‖ ≤ 3 each (issue 21).

The plants are the examples of docs/own-strict-feedback.md — pythonfmu plant FMUs written as a user
writes them (``docs/examples/escape2/escape2_plant.py``, n = 2, T = 1; ``escape3``, n = 3, T = 2),
each with finite escape time in open loop, and their scenarios (``[plant] fmu``, ``[plant.start]``,
no ``[cosim]`` table: the project's default schedule). Each draw is the scenario with the plant
FMU's start values ``x1_0 .. xn_0`` set to x(0) drawn uniformly in the ball ‖x(0)‖₂ ≤ 3::

    rng = numpy.random.default_rng(seed)            # seed 1
    v = rng.normal(size=n); v /= norm(v); x0 = v * 3 * rng.uniform() ** (1 / n)   # per draw

The runs are the real co-simulation — the master, the controller FMU the project builds
(pythonfmu) and the user's plant FMU — run by the campaign machinery
(:func:`ptac_cosim.campaign.execute` on a local process pool of ``--workers``), so "met" is the
campaigns' own criterion: the run finished and ‖x(T(1 − δ))‖₂ ≤ 1e-6·max(1, ‖x(0)‖₂)
(:func:`ptac_cosim.results.metrics.property_check`). Printed per plant: met / draws; every other run's
status line, grouped by kind (the budget verdict, a NaN, the plant refusing a step, ...); median,
p90 and max steps of the met runs against the τ grid's own step count at the same settings (the
points of :class:`ptac_cosim.cosim.schedules.TauUniform` with the experiment's Δτ, h_max, T, δ and stop
time) and their ratio; a table by ‖x(0)‖ band. Written: ``<out>/own-strict-feedback-<plant>.csv``
(one row per draw) and ``.png`` (‖x(t)‖₂ of every draw on a log axis; steps against ‖x(0)‖₂).

Usage::

    python benchmarks/own_strict_feedback.py [--plant escape2|escape3|all] [--draws 200] [--workers 2]
                                             [--seed 1] [--radius 3] [--out docs/figures] [--fmu-dir build/fmus]

It builds the plant FMUs from their sources first (``docs/examples/build_plants.py``, beside the
sources) and the controller FMUs into ``--fmu-dir``.
"""

from __future__ import annotations

import argparse
import csv
import importlib.util
import math
import os
import re
import shutil
import sys
import tempfile
from collections import deque
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "docs" / "examples"
PLANTS = {"escape2": EXAMPLES / "escape2" / "escape2.toml", "escape3": EXAMPLES / "escape3" / "escape3.toml"}
#: The ‖x(0)‖₂ bands of the table.
BANDS = (0.0, 1.0, 2.0, 2.5, 3.0)


def campaign_default(name: str) -> float:
    """A ``[campaign]`` default of :class:`~ptac_cosim.campaign.CampaignSpec` (``tol``: the
    prescribed-time property's tolerance, ``settle_tol``), so that "met" is the campaigns' own."""
    import dataclasses

    from ptac_cosim.campaign import CampaignSpec

    return next(f.default for f in dataclasses.fields(CampaignSpec) if f.name == name)


CSV_COLUMNS = (
    "draw", "x0", "xnorm_0", "status", "met", "kind", "steps", "xnorm_end", "max_u", "u_0", "step_over_hint",
    "wall_time", "error",
)  # fmt: skip


def ball_draws(n: int, count: int, *, radius: float = 3.0, seed: int = 1) -> list[list[float]]:
    """``count`` points uniform in the ball ‖x‖₂ ≤ ``radius`` of ℝⁿ, in the order drawn."""
    rng = np.random.default_rng(seed)
    draws = []
    for _ in range(count):
        v = rng.normal(size=n)
        v /= np.linalg.norm(v)
        draws.append([float(c) for c in v * radius * rng.uniform() ** (1 / n)])
    return draws


def draw_values(x0: list[float]) -> list[tuple[str, float]]:
    """The scenario values of one draw: the plant FMU's start values ``x1_0 .. xn_0``."""
    return [(f"plant.start.x{i}_0", v) for i, v in enumerate(x0, start=1)]


def tau_grid_steps(exp) -> tuple[int, int]:
    """The τ grid's own step count at the experiment's settings: (steps to the stop time, steps to
    T(1 − δ)) — the points of :class:`~ptac_cosim.cosim.schedules.TauUniform`, driven as the master
    drives a schedule."""
    from ptac_cosim.cosim.schedules import TauUniform

    s = exp.settings
    sched = TauUniform(s.dtau, s.h_max, T=exp.T, delta=exp.delta)
    sched.start(0.0, exp.stop_time)
    t, k, to_end = 0.0, 0, None
    while t < exp.stop_time:
        t = sched.next_time(k, t, {})
        k += 1
        if to_end is None and t >= exp.t_check:
            to_end = k
    return k, to_end


def kind_of(row: dict) -> str:
    """What ended a run that did not meet: the budget verdict, a NaN, a refusal, ..."""
    status, error = row["status"], str(row.get("error", ""))
    low = error.lower()
    if row["met"]:
        return "met"
    if "budget" in low:
        return "budget verdict"
    if status == "non-finite" or re.search(r"\b(nan|inf)\b", low):
        return "NaN / non-finite value"
    if status == "finished":
        return "finished, property not met"
    if error.startswith("plant"):
        return "plant refused a step"
    if error.startswith("controller"):
        return "controller refused"
    return f"other ({status})"


def _load_builder():
    spec = importlib.util.spec_from_file_location("build_plants", EXAMPLES / "build_plants.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def tasks_for(base, draws: list[list[float]], fmu_dir: Path, work: Path) -> list:
    """One campaign task per draw: the scenario with the draw's start values, the controller FMU
    built (pythonfmu) and both FMUs extracted once into ``work``."""
    from fmpy import extract

    from ptac_cosim.campaign import RunTask
    from ptac_cosim.fmus.build import backend_dir, build_fmu
    from ptac_cosim.fmus.targets import controller_fmu_target

    scn, target = base.scenario, base.settings.target
    folder = backend_dir(fmu_dir, target, base.settings.fmi_version)
    ctrl = build_fmu(controller_fmu_target(scn, base.fmu_base), folder, backend=target).path.resolve()
    paths = (str(ctrl), str(scn.external.path.resolve()))
    unzip = tuple(extract(p, unzipdir=str(work / Path(p).stem)) for p in paths)
    connect = tuple(scn.external.connect)
    key = (*paths, connect, unzip)
    (work / "runs").mkdir(exist_ok=True)
    tasks = []
    for i, x0 in enumerate(draws):
        tasks.append(
            RunTask(
                run=i,
                grid=0,
                sample=i,
                experiment=base.variant(values=draw_values(x0)),
                inputs=(("x0", x0),),
                fmus=paths,
                unzip=unzip,
                fmu_key=key,
                connect=connect,
                tol=campaign_default("tol"),
                settle_tol=campaign_default("settle_tol"),
                checkpoints=(),
                estimates=tuple(base.estimate_names),
                trajectory=str(work / "runs" / f"{i:06d}.csv"),
            )
        )
    return tasks


def run_draws(plant: str, base, draws: list[list[float]], *, workers: int, fmu_dir: Path, work: Path) -> list[dict]:
    """Run every draw of one plant (``base``: its scenario's experiment); the rows in draw order."""
    from ptac_cosim.campaign.executors import PoolBackend, drive
    from ptac_cosim.results.progress import ProgressBar

    tasks = tasks_for(base, draws, fmu_dir, work)
    rows: dict[int, dict] = {}
    bar = ProgressBar(f"{plant}: {len(draws)} draws", len(draws))

    def on_row(row: dict) -> None:
        row["kind"] = kind_of(row)
        rows[row["run"]] = row
        bad = sum(not r["met"] for r in rows.values())
        bar.update(len(rows), f"{len(rows)}/{len(draws)} runs  {bad} not met", force=len(rows) == len(draws))

    backend = PoolBackend(workers)
    try:
        drive(backend, deque(tasks), on_row)
    finally:
        backend.close()
        if bar.tty:  # ends the line redrawn in place (as the campaigns' bar)
            bar.close()
    return [rows[i] for i in range(len(draws))]


def percentile(values: list[int], q: float) -> float:
    return float(np.percentile(values, q)) if values else math.nan


def report(plant: str, base, rows: list[dict]) -> str:
    """The printed summary of one plant's draws."""
    grid, grid_end = tau_grid_steps(base)
    met = [r for r in rows if r["met"]]
    steps = [int(r["steps"]) for r in met]
    s = base.settings
    lines = [
        f"## {plant}: n = {len(rows[0]['x0'])}, T = {base.T:g}, stop {base.stop_time:g}, "
        f"schedule {s.schedule} (dtau {s.dtau:g}, h_max {s.h_max:g}, delta {base.delta:g})",
        f"met: {len(met)} / {len(rows)}",
    ]
    kinds: dict[str, list[dict]] = {}
    for r in rows:
        if not r["met"]:
            kinds.setdefault(r["kind"], []).append(r)
    for kind, group in sorted(kinds.items(), key=lambda kv: -len(kv[1])):
        lines.append(f"  {kind}: {len(group)}")
        for r in group:
            lines.append(f"    draw {r['run']:3d} |x0| = {r['xnorm_0']:.3f}: {r['status']}: {r['error'] or '-'}")
    lines.append(
        f"steps of the met runs: median {percentile(steps, 50):g}, p90 {percentile(steps, 90):g}, "
        f"max {max(steps) if steps else math.nan:g}; the tau grid: {grid} steps to the stop time "
        f"({grid_end} to T(1 - delta)); median / grid = {percentile(steps, 50) / grid:.2f}"
    )
    lines += ["", "| ‖x(0)‖₂ | draws | met | median steps (met) | max steps (met) |", "|---|---|---|---|---|"]
    for lo, hi in zip(BANDS[:-1], BANDS[1:], strict=True):
        band = [r for r in rows if lo <= r["xnorm_0"] < hi or (hi == BANDS[-1] and r["xnorm_0"] == hi)]
        band_steps = [int(r["steps"]) for r in band if r["met"]]
        med = f"{percentile(band_steps, 50):g}" if band_steps else "-"
        top = f"{max(band_steps)}" if band_steps else "-"
        lines.append(f"| [{lo:g}, {hi:g}{']' if hi == BANDS[-1] else ')'} | {len(band)} | "
                     f"{sum(r['met'] for r in band)} | {med} | {top} |")  # fmt: skip
    return "\n".join(lines)


def write_csv(path: Path, rows: list[dict]) -> None:
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(CSV_COLUMNS)
        for r in rows:
            x0 = " ".join(f"{v:.17g}" for v in r["x0"])
            w.writerow([r["run"] if c == "draw" else x0 if c == "x0" else r.get(c, "") for c in CSV_COLUMNS])


def figure(path: Path, plant: str, base, rows: list[dict], work: Path) -> None:
    """‖x(t)‖₂ of every draw on a log axis (met grey, the others red), steps against ‖x(0)‖₂."""
    import matplotlib
    from fmpy.util import read_csv

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ptac_cosim.results import metrics

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4.2))
    for r in sorted(rows, key=lambda r: not r["met"]):  # the runs that did not meet drawn last, on top
        traj = work / "runs" / f"{r['run']:06d}.csv"
        if not traj.is_file():
            continue
        d = read_csv(str(traj))
        norms = metrics.norm(d)
        keep = np.isfinite(norms) & (norms > 0)
        if r["met"]:
            ax.semilogy(d["time"][keep], norms[keep], lw=0.6, color="0.4", alpha=0.5)
        elif keep.any():
            ax.semilogy(d["time"][keep], norms[keep], lw=1.2, color="tab:red", marker="x", markevery=[-1])
    ax.axvline(base.T, color="k", lw=0.8, ls="--")
    ax.set(xlabel="t [s]", ylabel="‖x(t)‖₂", title=f"{plant}: ‖x(t)‖₂ of {len(rows)} draws (red: not met)")
    met = [r for r in rows if r["met"]]
    bad = [r for r in rows if not r["met"]]
    bx.plot([r["xnorm_0"] for r in met], [r["steps"] for r in met], "o", ms=3, color="0.3", label="met")
    if bad:
        bx.plot([r["xnorm_0"] for r in bad], [r["steps"] for r in bad], "x", color="tab:red", label="not met")
    grid, _ = tau_grid_steps(base)
    bx.axhline(grid, color="tab:blue", lw=0.8, ls="--", label=f"τ grid ({grid})")
    bx.set(xlabel="‖x(0)‖₂", ylabel="communication steps", yscale="log", title="steps against ‖x(0)‖₂")
    bx.legend(loc="best", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plant", choices=[*PLANTS, "all"], default="all")
    ap.add_argument("--draws", type=int, default=200, help="draws per plant (default 200)")
    ap.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--radius", type=float, default=3.0, help="the ball's radius (default 3)")
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "figures", help="folder of the CSV and the figure")
    ap.add_argument("--fmu-dir", type=Path, default=ROOT / "build" / "fmus", help="where the controller FMUs are built")
    args = ap.parse_args(argv)
    for name, value, rule in (("--draws", args.draws, 1), ("--workers", args.workers, 1)):
        if value < rule:
            print(f"own_strict_feedback: {name} = {value}: must be >= {rule}", file=sys.stderr)
            return 2
    if not (args.radius > 0 and math.isfinite(args.radius)):
        print(f"own_strict_feedback: --radius = {args.radius}: must be a finite number > 0", file=sys.stderr)
        return 2
    from ptac_cosim import experiment

    builder = _load_builder()
    args.out.mkdir(parents=True, exist_ok=True)
    print(f"# own strict-feedback plants: {args.draws} draws each, ||x0|| <= {args.radius:g}, seed {args.seed}, "
          f"{args.workers} workers ({os.cpu_count()} cores)\n")  # fmt: skip
    for plant in PLANTS if args.plant == "all" else [args.plant]:
        builder.build_plant(next(PLANTS[plant].parent.glob("*_plant.py")))
        base = experiment(PLANTS[plant])
        draws = ball_draws(int(base.scenario.controller["n"]), args.draws, radius=args.radius, seed=args.seed)
        work = Path(tempfile.mkdtemp(prefix=f"own_sf_{plant}_"))
        try:
            rows = run_draws(plant, base, draws, workers=args.workers, fmu_dir=args.fmu_dir.resolve(), work=work)
            print(report(plant, base, rows))
            table = args.out / f"own-strict-feedback-{plant}.csv"
            write_csv(table, rows)
            png = args.out / f"own-strict-feedback-{plant}.png"
            figure(png, plant, base, rows, work)
            print(f"\nwrote {table}\nwrote {png}\n", flush=True)
        finally:
            shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
