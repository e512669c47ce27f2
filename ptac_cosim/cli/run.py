"""``ptac-cosim run``: a scenario's co-simulation (or an SSP file's), its summary, files and verdict."""

from __future__ import annotations

import sys
from pathlib import Path

from .args import fmi_version_overrides
from .common import UsageError, check_steps, scenario_overrides


def _scenario_from_record(args) -> None:
    """``--record x1 u wing-rock``: the greedy --record list took the scenario; take it back."""
    from ..config.scenario import scenario_names

    if args.scenario is not None:
        return
    last = args.record[-1] if args.record else None
    if last is not None and (last in scenario_names() or last.endswith((".toml", ".ssp"))):
        args.scenario = last
        args.record = args.record[:-1] or None
        return
    raise UsageError("run needs a SCENARIO (give it before --record, or end the --record list with --)")


def _cmd_run(args) -> int:
    from ..config.errors import ConfigurationError
    from ..config.experiment import experiment
    from ..engines.simulation import simulate

    _scenario_from_record(args)
    if str(args.scenario).endswith(".ssp"):
        return _cmd_run_ssp(args)
    overrides = [*scenario_overrides(args), *fmi_version_overrides(args)]
    check_steps(args)
    if args.plant is not None and not args.plant.is_file():
        raise UsageError(f"--plant {args.plant}: no such FMU file")
    if args.connect and args.plant is None:
        raise UsageError("--connect wires a --plant FMU of your own; give --plant PATH.fmu")
    try:
        exp = experiment(
            args.scenario,
            mode=args.mode,
            overrides=overrides,
            schedule=args.schedule,
            dtau=args.dtau,
            h_max=args.h_max,
            h=args.h,
            plant=args.plant,
            connect=args.connect,
            record=args.record,
            target=args.target,
            check_conditions=not args.no_check_conditions,
        )
    except ConfigurationError as exc:
        raise UsageError(str(exc)) from None
    stem = exp.name if args.mode is None else f"{exp.name}_{args.mode}"
    csv = args.out / f"{stem}_cosim.csv"
    try:
        result = simulate(
            exp,
            fmu_dir=args.fmu_dir,
            progress=True,
            csv=csv,
            notify=lambda text: print(f"\nptac-cosim: warning: {text}", file=sys.stderr, flush=True),
        )
    except ConfigurationError as exc:
        raise UsageError(str(exc)) from None
    except KeyboardInterrupt:
        if csv.is_file():
            print(f"\nptac-cosim: the trajectory up to the interruption is in {csv}", file=sys.stderr)
        raise
    for message in result.fmu_messages():
        print(f"ptac-cosim: {message}", file=sys.stderr)
    args.out.mkdir(parents=True, exist_ok=True)
    csv = result.to_csv(csv)
    print(result.summary())
    comparison = reference = None
    reference_line = ""
    if result.ok and not args.no_reference and result.own_plant:
        reference, reference_line = _reference(exp)
        if reference is not None:
            comparison = result.compare(reference)
    if len(result.data) > 1:
        png = result.plot(args.out / f"{stem}_cosim.png", reference=reference)  # the reference drawn under it
        print(f"wrote {csv}\nwrote {png}")
    else:
        print(f"wrote {csv}")
    if reference_line:
        print(reference_line)
    if comparison is not None:
        print(comparison.table())
    elif not result.own_plant:
        print("(no reference comparison for a plant from outside the package)")
    verdict = result.verdict(comparison)
    print(verdict.line())
    return 0 if verdict.met else 1


def _reference(exp):
    """The run's monolithic reference and a line on where it came from; (None, why) when it is
    refused (its budget of right-hand-side evaluations: the run's results and verdict stand
    without it)."""
    from ..engines.reference import ReferenceBudgetError
    from ..engines.simulation import simulate

    try:
        ref = simulate(exp, "reference", progress=True)
    except ReferenceBudgetError as exc:
        return None, f"{exc}\n(no comparison with the reference: the verdict below is the co-simulation's alone)"
    return ref, reference_origin(ref)


def reference_origin(ref) -> str:
    """``reference: read from the cache ...`` or ``reference: computed in ...`` (one line)."""
    st = ref.stats
    rhs = {"c": "compiled right-hand side", "python": "Python right-hand side"}.get(st.get("rhs"), "")
    if st.get("rhs_note"):
        rhs += f" ({st['rhs_note']})"
    if st.get("cache") == "read":
        return (
            f"reference: read from the cache ({st['cache_path']}; computed there in "
            f"{st.get('computed_wall_time', float('nan')):.2f} s, {st['nfev']:,} RHS evaluations, {rhs})"
        )
    stored = f", stored in the cache ({st['cache_path']})" if st.get("cache") == "stored" else ""
    return f"reference: computed in {ref.wall_time:.2f} s ({st['nfev']:,} RHS evaluations, {rhs}){stored}"


def _cmd_run_ssp(args) -> int:
    """``ptac-cosim run FILE.ssp``: the system, its connections and parameters from the file."""
    from ..ssp.run import run_ssp, ssp_summary, ssp_verdict

    for given, option in ((args.mode, "--mode"), (args.plant, "--plant"), (args.connect, "--connect")):
        if given:
            raise UsageError(
                f"{option}: an SSP file brings its own components and connections; "
                "set parameters with --set component.variable=VALUE"
            )
    check_steps(args)
    if not Path(args.scenario).is_file():
        raise UsageError(f"{args.scenario}: no such SSP file")
    result = run_ssp(
        args.scenario,
        overrides=args.overrides,
        schedule=args.schedule,
        dtau=args.dtau,
        h_max=args.h_max,
        h=args.h,
        delta=args.delta,
        record=args.record,
        progress=True,
    )
    args.out.mkdir(parents=True, exist_ok=True)
    stem = Path(args.scenario).stem
    csv = result.to_csv(args.out / f"{stem}_cosim.csv")
    print(ssp_summary(result))
    if len(result.data) > 1 and result.stats["states"]:
        print(f"wrote {csv}\nwrote {result.plot(args.out / f'{stem}_cosim.png')}")
    else:
        print(f"wrote {csv}")
    verdict = ssp_verdict(result)
    print(verdict.line())
    return 0 if verdict.met else 1
