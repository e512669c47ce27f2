"""The step hint measured: the τ grid alone against the τ grid honouring the controller's h_next.

    python benchmarks/step_hint.py [--draws 50] [--radius 6] [--seed 5]

escape3 (``tests/data/escape3-equations.toml``: n = 3, finite escape time in open loop, T = 2) from
x(0) uniform in the ball ‖x(0)‖₂ ≤ radius — beyond the ball of 3 the acceptance draws from — in
the sampled-data reference (``ptac_cosim.engines.sampled``, the controller of the FMUs, the plant
integrated at rtol 1e-12), each draw twice: with the default τ schedule, which never steps longer
than the controller's ``h_next`` (docs/discretisation.md, "The step hint"), and with the same grid
ignoring it. Prints, for both, the draws that meet (‖x(T(1 − δ))‖ ≤ 1e-6·max(1, ‖x(0)‖)), the steps of
the runs that meet in both, and each draw that only one meets.
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

import numpy as np

import ptac_cosim.engines.sampled as sampled
from ptac_cosim.config.experiment import experiment
from ptac_cosim.results import metrics

SCENARIO = Path(__file__).resolve().parents[1] / "tests" / "data" / "escape3-equations.toml"


def ball(n: int, radius: float, seed: int, count: int):
    """x(0) uniform in the ball ‖x‖₂ ≤ radius."""
    rng = np.random.default_rng(seed)
    for _ in range(count):
        v = rng.normal(size=n)
        yield v / np.linalg.norm(v) * radius * rng.uniform() ** (1 / n)


def run(x0, honours_hint: bool):
    """(met, steps, status) of one draw."""
    original = sampled.make_schedule
    sampled.make_schedule = lambda *a, **k: original(*a, **{**k, "honours_hint": honours_hint and k["honours_hint"]})
    try:
        exp = experiment(SCENARIO, overrides=[("plant.x0", [float(v) for v in x0])])
        tr = sampled.simulate_sampled(exp)
    finally:
        sampled.make_schedule = original
    nx = metrics.norm(tr.data)
    i = int(np.searchsorted(tr.data["time"], exp.t_check, side="right")) - 1
    met = tr.status == "finished" and nx[i] <= 1e-6 * max(1.0, nx[0])
    return met, tr.steps, tr.status


def main(argv: list[str] | None = None) -> int:
    """Print the comparison; exit status 0."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--draws", type=int, default=50)
    ap.add_argument("--radius", type=float, default=6.0)
    ap.add_argument("--seed", type=int, default=5)
    args = ap.parse_args(argv)
    met = {True: 0, False: 0}
    both, only, failed = [], [], []
    for j, x0 in enumerate(ball(3, args.radius, args.seed, args.draws)):
        res = {h: run(x0, h) for h in (True, False)}
        for h in res:
            met[h] += res[h][0]
        if res[True][0] and res[False][0]:
            both.append((res[True][1], res[False][1]))
        elif res[True][0] != res[False][0]:
            only.append((j, np.round(x0, 3).tolist(), res))
        else:
            failed.append((j, np.round(x0, 3).tolist(), res))
        norm = np.linalg.norm(x0)
        print(f"draw {j}: ||x0|| = {norm:.3f}  hint {res[True][:2]}  tau alone {res[False][:2]}", flush=True)
    print(f"\nescape3, {args.draws} draws, ||x(0)|| <= {args.radius:g} (seed {args.seed}):")
    print(f"  met honouring h_next: {met[True]} / {args.draws}")
    print(f"  met on the tau grid alone: {met[False]} / {args.draws}")
    if both:
        ratio = [a / b for a, b in both]
        print(f"  steps where both meet: median ratio {statistics.median(ratio):.3f}, max {max(ratio):.3f}")
    for j, x0, res in only:
        why = res[False][2] if res[True][0] else res[True][2]
        print(f"  only {'with' if res[True][0] else 'without'} the hint: draw {j} x0 = {x0}: {why[:160]}")
    for j, x0, res in failed:
        print(f"  neither: draw {j} x0 = {x0}: with the hint {res[True][2][:240]}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
