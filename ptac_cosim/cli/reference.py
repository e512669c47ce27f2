"""``ptac-cosim reference``: the monolithic reference of one mode or of all of them, with the paper's ordering."""

from __future__ import annotations

import sys
import time

from .common import MODE_ORDER, UsageError, scenario_overrides


def _experiment(args, mode: str | None):
    from ..config.experiment import experiment

    return experiment(
        args.scenario, mode=mode, overrides=scenario_overrides(args), check_conditions=not args.no_check_conditions
    )


def _cmd_reference(args) -> int:
    from ..config.errors import ScenarioError
    from ..config.experiment import COMPARISON_TIMES
    from ..engines.reference import ReferenceBudgetError
    from ..engines.simulation import simulate
    from ..results.plotting import plot_modes
    from .run import reference_origin

    def reference(exp):
        if not exp.own_plant:  # a plant FMU: nothing to simulate monolithically
            raise UsageError(
                f"reference: scenario {exp.name} runs a plant FMU, which has no monolithic model (its equations are "
                "not known); give the plant by [plant] equations for a reference, or use run/compare/validate"
            )
        exp.scenario.build_law(verbose=True)  # a synthesis (cache miss) says what it derives
        try:
            return simulate(exp, "reference", rtol=args.rtol, atol=args.atol, progress=True)
        except ReferenceBudgetError as exc:
            print(f"ptac-cosim: {exc}", file=sys.stderr)
            return None

    for name, value in (("--rtol", args.rtol), ("--atol", args.atol)):
        if not value > 0:
            raise UsageError(f"{name} = {value}: must be > 0")
    scenario_overrides(args)  # --delta checked before anything is written
    args.out.mkdir(parents=True, exist_ok=True)
    if args.mode != "all":
        exp = _experiment(args, args.mode)
        result = reference(exp)
        if result is None:
            return 1
        stem = exp.name if args.mode is None else f"{exp.name}_{exp.mode}"
        csv = result.to_csv(args.out / f"{stem}_reference.csv")
        png = result.plot(args.out / f"{stem}_reference.png")
        print(result.summary())
        print(reference_origin(result))
        print(f"wrote {csv}\nwrote {png}")
        return 0
    # --mode all: every mode of the scenario, on a common horizon
    base = _experiment(args, None)
    modes = [m for m in MODE_ORDER if m in base.source.modes]
    if len(modes) < 2:
        raise ScenarioError(
            f"scenario {base.name} defines no other modes than {base.mode!r}; --mode all needs [modes.*] tables"
        )
    horizon = max(base.variant(mode=m).stop_time for m in modes)
    scns = [base.variant(mode=m, values=[("simulation.stop_time", horizon)]) for m in modes]
    runs, refused = [], []
    start = time.perf_counter()
    for i, scn in enumerate(scns, start=1):
        print(
            f"[{i}/{len(scns)}] mode {scn.mode}: simulating to {scn.stop_time:g} s "
            f"({time.perf_counter() - start:.0f} s so far) ...",
            file=sys.stderr,
            flush=True,
        )
        result = reference(scn)
        if result is None:
            refused.append(scn.mode)
            continue
        csv = result.to_csv(args.out / f"{scn.name}_{scn.mode}_reference.csv")
        print(result.summary())
        print(reference_origin(result))
        print(f"wrote {csv}")
        runs.append((scn.mode, result))
    print(f"[done] {len(scns)} modes in {time.perf_counter() - start:.0f} s", file=sys.stderr, flush=True)
    if refused:
        print(f"(refused: mode {', '.join(refused)}; the figure and the ordering are of the others)")
    if not runs:
        return 1
    from ..results.plotting import SIGNAL_LABELS

    png = plot_modes(
        [(m, r.data) for m, r in runs],
        args.out / f"{base.name}_modes_reference.png",
        title=f"{base.name}: the convergence modes (reference)",
        T=base.T,
        labels=SIGNAL_LABELS.get(base.scenario.plant.name) if base.scenario.plant is not None else None,
        estimates=base.estimate_names,
    )
    print(f"wrote {png}\n")
    times = [t for t in COMPARISON_TIMES if t <= horizon]
    print("‖x(t)‖₂ by mode:")
    print(f"  {'mode':<18}" + "".join(f"t = {t:<10g}" for t in times))
    for mode, result in runs:
        print(f"  {mode:<18}" + "".join(f"{result.norm_at(t):<14.4e}" for t in times))
    print("paper's ordering (prescribed < super-exponential < exponential < asymptotic):")
    for t in times:
        print(f"  t = {t:g} s: {_ordering(runs, t, base.T)}")
    return 1 if refused else 0


def _ordering(runs: list, t: float, T: float) -> str:
    """Whether ‖x(t)‖ follows the paper's ordering of the modes at t, and why not where it does not.

    The reason compares the laws' gains: μ(t) and the gain accumulated by t, ∫₀ᵗ μ ds.
    """
    import numpy as np

    def gains(r) -> tuple[float, float]:
        time, mu = r.data["time"], r.data["mu"]
        keep = time <= t
        ts, ms = np.append(time[keep], t), np.append(mu[keep], np.interp(t, time, mu))
        return float(np.interp(t, time, mu)), float(np.sum(np.diff(ts) * 0.5 * (ms[1:] + ms[:-1])))

    norms = [(mode, r.norm_at(t), r) for mode, r in runs]
    broken = [(a, b) for a, b in zip(norms, norms[1:], strict=False) if a[1] > b[1]]
    if not broken:
        return "holds"
    reasons = []
    for (ma, na, ra), (mb, nb, rb) in broken:
        if ma == "prescribed" and t >= T:
            why = (
                "after T the prescribed-time law is off (u = 0) and x stays at its residual, while the "
                f"{mb} law keeps driving x down"
            )
        else:
            (mua, ga), (mub, gb) = gains(ra), gains(rb)
            if gb >= ga:
                why = (
                    f"the {mb} law has accumulated more gain by then (∫μ dt = {gb:.3g} against {ga:.3g}; "
                    f"μ(t) = {mub:.3g} against {mua:.3g}); the paper orders the modes by their rates as t grows"
                )
            else:
                why = (
                    f"with less accumulated gain (∫μ dt = {gb:.3g} against {ga:.3g}) the {mb} law is ahead: the "
                    "laws differ in ε(t) as well (eps0, eps_decay); the paper orders the modes by their rates as "
                    "t grows"
                )
        reasons.append(f"{ma} {na:.3g} > {mb} {nb:.3g}: {why}")
    return "does not hold — " + "; ".join(reasons)
