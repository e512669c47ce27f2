"""Sweep of the τ-uniform schedule (Δτ, h_max) for the wing-rock co-simulation.

For each pair: communication steps to T(1 − 1e-9), ‖x‖₂/‖x(0)‖₂ there, max|u| and its error
against the monolithic reference, the total variation of u over [0, T/2] against the
reference's (a chattering u — steps too long for the sampled loop — shows as a ratio well
above 1), and the number of samples outside fmpy's validate_signal bands for x, u and the
estimates. Prints a Markdown table.

Usage: python benchmarks/schedule_sweep.py [--scenario wing-rock] [--dtau 0.1 0.15 ...] [--h-max 0.005 ...]
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from ptac_cosim.config.scenario import load_scenario
from ptac_cosim.engines import run as cosim
from ptac_cosim.engines.reference import simulate_reference
from ptac_cosim.results import metrics


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="wing-rock")
    ap.add_argument("--dtau", type=float, nargs="+", default=[0.1, 0.125, 0.15, 0.2, 0.3])
    ap.add_argument("--h-max", type=float, nargs="+", default=[0.002, 0.005, 0.01, 0.02])
    args = ap.parse_args()
    scn = load_scenario(args.scenario)
    ref = simulate_reference(scn)
    T, x0 = scn.params.T, float(np.linalg.norm(scn.x0))
    t9 = T * (1 - 1e-9)
    ref_tv = metrics.total_variation(ref.data["time"], ref.data["u"], until=T / 2)
    ref_umax = float(np.max(np.abs(ref.data["u"])))
    print(f"scenario {scn.name}: T = {T}, reference max|u| = {ref_umax:.6g}, TV(u) on [0, T/2] = {ref_tv:.4g}\n")
    print(
        "| Δτ | h_max | steps to T(1−1e-9) | ‖x‖₂/‖x0‖₂ at T(1−1e-9) | max|u| error | TV(u) ratio "
        "| outside bands: x / u / estimates |"
    )
    print("|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for dtau in args.dtau:
            for h_max in args.h_max:
                r = cosim.run(scn, schedule="tau", dtau=dtau, h_max=h_max, fmu_dir=Path(tmp))
                d = r.data
                if not r.ok:
                    print(
                        f"| {dtau:g} | {h_max:g} | {r.status} at t = {r.failure.time:.6g} "
                        f"({r.failure.message}) | – | – | – | – |",
                        flush=True,
                    )
                    continue
                k = int(np.flatnonzero(d["time"] >= t9 * (1 - 1e-15))[0]) if r.ok else -1
                rel = r.norm()[k] / x0 if k >= 0 else float("nan")
                umax = float(np.max(np.abs(d["u"])))
                tv = metrics.total_variation(d["time"], d["u"], until=T / 2) / ref_tv
                c = r.compare(ref)
                bx = sum(c.bands[n][0] for n in r.state_names())
                bu = c.bands["u"][0]
                be = sum(v[0] for n, v in c.bands.items() if n not in r.state_names() and n != "u")
                print(
                    f"| {dtau:g} | {h_max:g} | {k} | {rel:.2e} | {abs(umax - ref_umax) / ref_umax:.2%} | {tv:.2f} | "
                    f"{bx} / {bu} / {be} |",
                    flush=True,
                )


if __name__ == "__main__":
    main()
