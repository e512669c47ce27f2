"""Where the paper's time variation makes the comparison controllers degrade, and by how much.

For each paper example, scale the amplitudes of the time variation of θ(t) and b(t) by
s = 0 (time-invariant: Hua et al.'s setting), 1 (the paper's plant), 2, 4 and run the robust
adaptive prescribed-time controller (ptac), Hua et al.'s reduction (hua, b known = its mean)
and the LQR baseline on the monolithic reference (exact up to the solver tolerances), printing
‖x(T(1 − 1e-6))‖/‖x(0)‖, max|u| and whether the run diverged. b_lower follows the scaled
b(t) (b_lower = b0 − s·b_amp) so that Assumption 2 stays true for ptac.

Then the one thing the reduction needs and the paper's design does not: b known. On the
paper's plants, Hua et al.'s u = ū / b_nominal with b_nominal = c × mean(b) for c = 0.25 … 4
(c > 1: the actuator is weaker than the designer believes), against ptac, which knows only
b_lower and sgn b.

    python benchmarks/compare_variation.py [--scales 0,1,2,4] [--b-factors 0.25,0.5,1,2,4]
"""

from __future__ import annotations

import argparse
import time

from ptac_cosim.compare.run import compare


def _overrides(example: str, s: float) -> list[tuple[str, float]]:
    p = "plant.params."
    if example == "wing-rock":  # θ_i(1 + 0.2 s sgn(sin 3t)),  b = 2 + 0.2 s sgn(sin 3t) cos t
        return [(p + "a_theta", 0.2 * s), (p + "b_amp", 0.2 * s), ("controller.params.b_lower", 2.0 - 0.2 * s)]
    return [  # θ = 1 + s(0.6 cos(40 x1 t) + 0.2 sin(x3² t) + 0.2 sgn(sin 20t)),  b = 1.4 + 0.2 s cos(10t)
        (p + "a_cos", 0.6 * s),
        (p + "a_sin", 0.2 * s),
        (p + "a_sgn", 0.2 * s),
        (p + "b_amp", 0.2 * s),
        ("controller.params.b_lower", 1.4 - 0.2 * s),
    ]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scales", default="0,1,2,4", help="amplitude scales s (default 0,1,2,4)")
    ap.add_argument("--b-factors", default="0.25,0.5,1,2,4", help="b_nominal / mean(b) for hua (default 0.25..4)")
    ap.add_argument("--examples", default="wing-rock,benchmark")
    args = ap.parse_args()
    scales = [float(v) for v in args.scales.split(",")]
    for example in args.examples.split(","):
        print(f"\n### {example}: ‖x(T(1-1e-6))‖/‖x(0)‖ and max|u| (monolithic reference)\n")
        print("| s | " + " | ".join(f"{c} ‖x‖/‖x0‖ | {c} max\\|u\\|" for c in ("ptac", "hua", "lqr")) + " |")
        print("|---" * 7 + "|")
        for s in scales:
            t0 = time.perf_counter()
            result = compare(example, ["ptac", "hua", "lqr"], overrides=_overrides(example, s), reference=True)
            cells = []
            for r in result.runs:
                m = r.metrics
                flag = " (diverged)" if m.diverged else ""
                cells += [f"{m.at['T(1-1e-6)'] / m.x0:.2e}{flag}", f"{m.max_u:.3g}"]
            print(f"| {s:g} | " + " | ".join(cells) + f" |   <!-- {time.perf_counter() - t0:.1f} s -->", flush=True)
    for example in args.examples.split(","):
        mean_b = 2.0 if example == "wing-rock" else 1.4
        print(f"\n### {example}: Hua et al. with b_nominal = c·mean(b) (monolithic reference)\n")
        print("| c | b_nominal | hua ‖x(T(1-1e-6))‖/‖x0‖ | hua max\\|u\\| | hua diverged |")
        print("|---|---|---|---|---|")
        for c in (float(v) for v in args.b_factors.split(",")):
            r = compare(example, ["hua"], overrides=[("compare.b_nominal", c * mean_b)], reference=True).runs[0]
            m = r.metrics
            print(
                f"| {c:g} | {c * mean_b:g} | {m.at['T(1-1e-6)'] / m.x0:.2e} | {m.max_u:.3g} | {m.diverged} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
