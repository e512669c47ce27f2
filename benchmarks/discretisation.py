"""The two discretisations of the law side by side: nominal runs, step-prediction cost, figures.

For both paper examples, co-simulated through the project's FMUs and master at the scenario's
default schedule, with ``discretisation = implicit`` (the step-aware default) and
``emulation`` (the paper's law sampled and held), against the continuous reference:

* steps to T(1 − 1e-9), ‖x‖/‖x(0)‖ there (2-norm), max|u| and TV(u) on [0, T/2] beside the
  reference's;
* what the step prediction costs: the sampled-data reference (no FMUs) run once with the
  controller predicting each step and once told it (``oracle_step``), on the nominal runs and on
  ``--draws`` robustness draws (x(0) uniform in the ball ‖x(0)‖ ≤ 10, as ``robust-*``): the
  largest |Δu|/max|u| and the residuals;
* figures ``docs/figures/discretisation_u.png`` (u of the benchmark: reference, emulation,
  implicit) and ``docs/figures/discretisation_norm.png`` (‖x‖/‖x(0)‖ against T − t).

    python benchmarks/discretisation.py [--draws 50] [--fmu-dir DIR] [--figures DIR]
"""

from __future__ import annotations

import argparse
import warnings
from pathlib import Path

import numpy as np

from ptac_cosim.config.scenario import load_scenario
from ptac_cosim.core.sampled import SamplingParams
from ptac_cosim.engines import run as cosim
from ptac_cosim.engines.reference import simulate_reference
from ptac_cosim.engines.sampled import simulate_sampled
from ptac_cosim.results import metrics

EXAMPLES = ("wing-rock", "benchmark")
ROBUST = {  # as the robust-* campaign specs: b_lower lowered to hold over the +-20 % draws, b_upper
    "wing-rock": {"b_lower": 1.4, "b_upper": 2.6, "keys": ("theta1", "theta2", "b0")},
    "benchmark": {"b_lower": 0.88, "b_upper": 1.92, "keys": ("theta0", "a_cos", "a_sin", "a_sgn", "b0", "b_amp")},
}


def nominal(fmu_dir: Path) -> dict:
    out = {}
    print(
        "| example | discretisation | steps to T(1−1e-9) | ‖x‖/‖x(0)‖ there | max\\|u\\| (ref) "
        "| TV(u) on [0, T/2] (ref) |"
    )
    print("|---|---|---|---|---|---|")
    for name in EXAMPLES:
        scn = load_scenario(name)
        ref = simulate_reference(scn)
        T = scn.params.T
        runs = {}
        for disc in ("implicit", "emulation"):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                r = cosim.run(name, overrides=[("cosim.discretisation", disc)], fmu_dir=fmu_dir)
            d = r.data
            k = int(np.flatnonzero(d["time"] >= T * (1 - 1e-9) * (1 - 1e-15))[0])
            norm = metrics.norm(d)
            umax, ref_umax = float(np.max(np.abs(d["u"]))), float(np.max(np.abs(ref.data["u"])))
            tv, ref_tv = (
                metrics.total_variation(d["time"], d["u"], until=T / 2),
                metrics.total_variation(ref.data["time"], ref.data["u"], until=T / 2),
            )
            print(
                f"| {name} | {disc} | {k} | {norm[k] / norm[0]:.2e} | {umax:.4g} ({ref_umax:.4g}, "
                f"{100 * (umax / ref_umax - 1):+.1f} %) | {tv:.4g} ({ref_tv:.4g}, ×{tv / ref_tv:.2f}) |",
                flush=True,
            )
            runs[disc] = d
        out[name] = (scn, ref, runs)
    return out


def _draw(name: str, i: int, seed: int):
    rng = np.random.default_rng([seed, i])
    base = load_scenario(name)
    n = base.plant.n
    v = rng.normal(size=n)
    x0 = (v / np.linalg.norm(v) * 10 * rng.uniform() ** (1 / n)).tolist()
    cfg = ROBUST[name]
    over = [("x0", x0), ("controller.params.b_lower", cfg["b_lower"]), ("controller.params.b_upper", cfg["b_upper"])]
    over += [(f"plant.params.{k}", base.data["plant"]["params"][k] * rng.uniform(0.8, 1.2)) for k in cfg["keys"]]
    return load_scenario(name, overrides=over)


def prediction_cost(draws: int) -> None:
    print()
    print("| example | runs | met, predicted | met, told h | median max\\|Δu\\|/max\\|u\\| | worst |")
    print("|---|---|---|---|---|---|")
    for name in EXAMPLES:
        cfg = load_scenario(name).data["cosim"]
        dtau, h_max = float(cfg["dtau"]), float(cfg["h_max"])
        met = {False: 0, True: 0}
        rel = []
        scenarios = [load_scenario(name)] + [_draw(name, i, 7) for i in range(draws)]
        for scn in scenarios:
            law = scn.build_law()
            res = {}
            for oracle in (False, True):
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    s = simulate_sampled(
                        scn,
                        law=law,
                        sampling=SamplingParams(dtau=dtau, h_max=h_max),
                        dtau=dtau,
                        h_max=h_max,
                        stop_time=scn.params.T,
                        oracle_step=oracle,
                        max_steps=20_000,
                    )
                res[oracle] = s
                d = s.data
                T = scn.params.T
                k = np.flatnonzero(d["time"] >= T * (1 - 1e-9) * (1 - 1e-15))
                norm = metrics.norm(d)
                ok = s.status == "finished" and k.size and norm[k[0]] <= 1e-6 * max(1.0, norm[0])
                met[oracle] += bool(ok)
            a, b = res[False].data, res[True].data
            if len(a) == len(b):
                scale = max(float(np.nanmax(np.abs(b["u"]))), 1e-300)
                rel.append(float(np.nanmax(np.abs(a["u"] - b["u"]))) / scale)
        print(
            f"| {name} | {len(scenarios)} (nominal + {draws} draws) | {met[False]} | {met[True]} | "
            f"{np.median(rel):.2e} | {np.max(rel):.2e} |",
            flush=True,
        )


def figures(runs: dict, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    scn, ref, by = runs["benchmark"]
    T = scn.params.T
    fig, ax = plt.subplots(figsize=(8, 4))
    r = ref.data
    on = r["time"] <= T / 2
    ax.plot(r["time"][on], r["u"][on], "k-", lw=2.5, alpha=0.35, label="continuous reference")
    for disc, style in (("emulation", "C3-"), ("implicit", "C0-")):
        d = by[disc]
        sel = d["time"] <= T / 2
        ax.step(d["time"][sel], d["u"][sel], style, where="post", lw=1, label=f"co-simulation, {disc}")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("u (held over each step)")
    ax.set_title("Benchmark (Theorem 1), default schedule (Δτ 0.05, h_max 0.01): u on [0, T/2]")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "discretisation_u.png", dpi=120)
    plt.close(fig)

    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for ax, name in zip(axes, EXAMPLES, strict=True):
        scn, ref, by = runs[name]
        T = scn.params.T
        r = ref.data
        on = r["time"] < T * (1 - 1e-9) * (1 + 1e-12)
        nr = metrics.norm(r)
        ax.loglog(T - r["time"][on], nr[on] / nr[0], "k-", lw=2.5, alpha=0.35, label="continuous reference")
        for disc, style in (("emulation", "C3.-"), ("implicit", "C0.-")):
            d = by[disc]
            sel = d["time"] < T * (1 - 1e-9) * (1 + 1e-12)
            nd = metrics.norm(d)
            ax.loglog(T - d["time"][sel], nd[sel] / nd[0], style, ms=3, lw=0.8, label=disc)
        ax.invert_xaxis()
        ax.set_xlabel("T − t [s]")
        ax.set_ylabel("‖x(t)‖₂ / ‖x(0)‖₂")
        ax.set_title(f"{name}: the approach to T = {T:g} s")
        ax.grid(alpha=0.3, which="both")
        ax.legend()
    fig.tight_layout()
    fig.savefig(out / "discretisation_norm.png", dpi=120)
    plt.close(fig)
    print(f"\nwrote {out / 'discretisation_u.png'} and {out / 'discretisation_norm.png'}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--draws", type=int, default=50, help="robustness draws for the step-prediction cost")
    ap.add_argument("--fmu-dir", type=Path, default=Path("build/fmus"))
    ap.add_argument("--figures", type=Path, default=Path("docs/figures"))
    args = ap.parse_args()
    runs = nominal(args.fmu_dir)
    figures(runs, args.figures)
    prediction_cost(args.draws)


if __name__ == "__main__":
    main()
