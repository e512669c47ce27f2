"""The ``ptac-cosim`` command line.

Errors in what the user asked for (unknown scenario, invalid parameter, rejected expression,
bad override) end in one line on stderr and exit status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from . import __version__
from .campaign import command as campaign_cli
from .cli_args import add_fmu_dir_arg, add_target_arg, target_overrides
from .core.errors import ExpressionError, ParameterError

__all__ = ["main"]

MODE_ORDER = ("prescribed", "super-exponential", "exponential", "asymptotic")


class _UsageError(Exception):
    pass


def _user_errors():
    from .baselines import DesignError
    from .scenario import ScenarioError
    from .ssp import SspError

    return (ParameterError, ExpressionError, ScenarioError, DesignError, _UsageError, SspError)


def _add_scenario_args(
    p: argparse.ArgumentParser, *, allow_all: bool, with_mode: bool = True, optional: bool = False
) -> None:
    from .scenario import scenario_names

    p.add_argument(
        "scenario",
        nargs="?" if optional else None,
        help=f"a shipped scenario ({', '.join(scenario_names())}) or a path to a scenario .toml",
    )
    modes = "prescribed | exponential | super-exponential | asymptotic" + (" | all" if allow_all else "")
    if with_mode:
        p.add_argument("--mode", help=f"convergence mode ({modes}); default: the scenario's")
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="override a scenario value by dotted path or unique suffix, e.g. T=1.0, "
        "plant.x0=[0.5,0], k=[4,4], gamma_rho=0.02 (repeatable)",
    )
    p.add_argument(
        "--no-check-conditions",
        action="store_true",
        help="warn instead of failing when the theorems' sufficient conditions are violated",
    )
    p.add_argument("--out", type=Path, default=Path("out"), help="output directory (default: ./out)")


def _default_text(key: str, table: str = "[cosim]") -> str:
    """``default: the scenario's [cosim] dtau, else 0.15`` — the built-in default from its one place."""
    from .scenario import describe_default

    return f"default: the scenario's {table} {key.split('.', 1)[1]}, else {describe_default(key)}"


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ptac-cosim",
        description="Robust adaptive prescribed-time control (Ye & Song) as FMI co-simulation.",
    )
    parser.add_argument("--version", action="version", version=f"ptac-cosim {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    ref = sub.add_parser(
        "reference",
        help="simulate a scenario's closed loop monolithically (python-control) and plot it",
        description="Simulate the closed loop (plant + law + estimators) monolithically with "
        "python-control at tight tolerances; the prescribed-time phase runs to T(1 - delta), "
        "then the non-stop phase (u = 0) to the stop time. Writes <out>/<scenario>[_<mode>]"
        "_reference.csv and .png and prints a summary.",
    )
    _add_scenario_args(ref, allow_all=True)
    ref.add_argument("--delta", type=float, help="end the prescribed-time phase at T(1 - delta) (default 1e-9)")
    ref.add_argument("--rtol", type=float, default=1e-10, help="solver relative tolerance (default 1e-10)")
    ref.add_argument("--atol", type=float, default=1e-14, help="solver absolute tolerance (default 1e-14)")

    from .scenario import DEFAULTS

    run = sub.add_parser(
        "run",
        help="co-simulate a scenario: controller FMU + plant FMU driven by the fmpy master",
        description="Co-simulate a scenario: the controller FMU and a plant FMU (the scenario's, or yours "
        "with --plant), built on demand, exchanged Gauss-Seidel (plant x -> controller -> u -> plant) on a "
        "communication grid that shrinks approaching T (--schedule tau), through the non-stop phase (u = 0) "
        "to the stop time. Writes <out>/<scenario>[_<mode>]_cosim.csv (as the run goes) and .png, prints a "
        "summary, the comparison with the monolithic reference and the verdict: the prescribed-time property "
        "||x(T(1 - delta))||inf <= x_tol ||x(0)||inf (the infinite-horizon modes: at the stop time; x_tol from "
        "[validation], as ptac-cosim validate takes it) and max|u| at most "
        f"{DEFAULTS['verdict.max_u_rtol']:.0%} above the reference's. Exit status 0: met, 1: not met, 2: invalid "
        "input.",
    )
    _add_scenario_args(run, allow_all=False, optional=True)
    _add_run_ssp_help(run)
    dflt = _default_text
    run.add_argument(
        "--schedule",
        choices=["tau", "fixed", "hinted", "error"],
        help="tau: uniform in tau = ln T - ln(T - t) up to T(1 - delta), then h_max; "
        "fixed: constant step (--h, default --h-max); hinted: the controller's h_next output "
        "capped by --h-max; error: steps in tau chosen by step doubling with rollback (FMU state), "
        f"first dtau = --dtau ({dflt('cosim.schedule')})",
    )
    run.add_argument("--dtau", type=float, help=f"delta-tau of the tau schedule ({dflt('cosim.dtau')})")
    run.add_argument("--h-max", type=float, dest="h_max", help=f"largest step ({dflt('cosim.h_max')})")
    run.add_argument("--h", type=float, help="step of the fixed schedule (default: --h-max)")
    run.add_argument(
        "--delta",
        type=float,
        help=f"the prescribed phase ends at T(1 - delta) ({dflt('simulation.delta', '[simulation]')})",
    )
    run.add_argument(
        "--plant",
        type=Path,
        metavar="PATH.fmu",
        help="a plant FMU of your own instead of the scenario's; --set NAME=VALUE then also sets its "
        "parameters by the FMU's own names (NAME=[a,b,c] sets NAME[1]..NAME[3])",
    )
    run.add_argument(
        "--connect",
        action="append",
        default=[],
        metavar="OUT=IN",
        help="wire an output of one FMU to an input of the other, e.g. phi=x1, u=aileron "
        "(repeatable; default: equal names)",
    )
    run.add_argument(
        "--record",
        nargs="+",
        metavar="NAME",
        help="variables to record (default: states, u, estimates, mu, diagnostics, h_next); "
        "give the scenario before --record or end the list with --",
    )
    add_fmu_dir_arg(run)
    add_target_arg(run)
    run.add_argument("--no-reference", action="store_true", help="skip the comparison with the monolithic reference")

    cmp = sub.add_parser(
        "compare",
        help="run the paper's controller and simpler designs (Hua et al., LQR, asymptotic) on the same plant",
        description="Run each controller on the scenario's plant (same theta(t), b(t), x(0)) over "
        "max(stop time, T + 1 s) — co-simulated (controller FMU + plant FMU), or with --reference the "
        "monolithic reference — draw x_i, u and ||x|| (log) on shared axes, and print a table: ||x|| at 0.5T, "
        "0.9T, T(1 - 1e-6), T + 1 s; max|u|; integral of u^2; settling time to 1e-3 ||x(0)||; divergence. "
        "ptac: the scenario's controller; hua: Hua et al.'s reduction (v_i = 0, certainty equivalence, b "
        "known = [compare] b_nominal); lqr: u = -Kx, LQR on the linearisation at [compare] theta_nominal, "
        "b_nominal with [compare.lqr] Q, R (or poles); asymptotic: the paper's law with mu = 1. Writes "
        "<out>/<scenario>_compare[_reference].csv and .png and each run's trajectory.",
    )
    _add_scenario_args(cmp, allow_all=False, with_mode=False)
    cmp.add_argument(
        "--controllers",
        default="ptac,hua,lqr,asymptotic",
        help="comma-separated: ptac, hua, lqr, asymptotic (default: all four)",
    )
    cmp.add_argument("--reference", action="store_true", help="use the monolithic reference instead of co-simulation")
    add_fmu_dir_arg(cmp)
    add_target_arg(cmp)

    val = sub.add_parser(
        "validate",
        help="CI check: co-simulate scenarios and check FMUs, reference bands and the prescribed-time property",
        description="For each scenario (default: all shipped), run its co-simulation and check: validate_fmu "
        "clean; the run finishes; the [validation] band_signals within fmpy's validate_signal bands of the "
        "committed cross-check reference; at T(1 - delta) ||x||inf <= x_tol ||x(0)||inf, u finite and "
        "|u| <= u_tol max|u|, estimates settled. Tolerances come from the scenario's [validation] table "
        "(override with --set validation.x_tol=...). Exit status 0 only when every check passes.",
    )
    val.add_argument(
        "scenarios",
        nargs="*",
        metavar="SCENARIO",
        help="scenarios to validate (default: all shipped), or one user's SYSTEM.ssp",
    )
    val.add_argument("--junit", type=Path, metavar="FILE", help="write a JUnit XML report")
    val.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="override a scenario value (applies to every scenario given)",
    )
    val.add_argument(
        "--references",
        type=Path,
        metavar="DIR",
        help="directory of <Model>_ref.csv files (default: the committed ones)",
    )
    add_fmu_dir_arg(val)
    add_target_arg(val)
    _add_validate_system_args(val)

    build = sub.add_parser(
        "build",
        help="build the FMUs (controller and plants): pythonfmu, or native C with --target native",
        description="Build every FMU — each shipped scenario's controller and plant — into --out (native ones "
        "into --out/native), rebuilding only what changed (hash of sources, spec and defaults), and print what "
        "was built. With --controller, build the controller FMU of a user spec instead.",
    )
    add_target_arg(build, building=True)
    build.add_argument("--out", type=Path, default=Path("build/fmus"), help="FMU directory (default build/fmus)")
    build.add_argument("--only", nargs="+", metavar="NAME", help="build only these FMUs (model names)")
    build.add_argument("--force", action="store_true", help="rebuild even when up to date")
    build.add_argument(
        "--controller",
        type=Path,
        metavar="SPEC.toml",
        help="a controller spec: a TOML with [controller] (form, n, phi or phi_n) and [controller.params]",
    )
    build.add_argument("--model", help="model name of the --controller FMU (default: <Name>Controller)")
    build.add_argument(
        "--cross-check",
        type=Path,
        metavar="DIR",
        help="also write the fmi-cross-check tree DIR/fmus/2.0/cs/<platform>/ptac-cosim/<version>/<Model>/ "
        "(<Model>.fmu, _in.csv, _ref.csv: the FMU's own fmpy run with _in.csv, _ref.opt, ReadMe.md)",
    )
    build.add_argument(
        "--no-check-conditions",
        action="store_true",
        help="warn instead of failing on violated theorem conditions (--controller)",
    )
    _add_export_ssp_parser(sub)
    campaign_cli.add_parser(sub)
    return parser


def _experiment(args, mode: str | None):
    from .experiment import experiment

    overrides = list(args.overrides)
    if getattr(args, "delta", None) is not None:
        overrides.append(("simulation.delta", args.delta))
    return experiment(args.scenario, mode=mode, overrides=overrides, check_conditions=not args.no_check_conditions)


def _cmd_reference(args) -> int:
    from .experiment import COMPARISON_TIMES
    from .plotting import plot_modes
    from .scenario import ScenarioError
    from .simulation import simulate

    def reference(exp):
        law = exp.scenario.build_law(verbose=True)
        return simulate(exp, "reference", law=law, rtol=args.rtol, atol=args.atol)

    for name, value in (("--rtol", args.rtol), ("--atol", args.atol)):
        if not value > 0:
            raise _UsageError(f"{name} = {value}: must be > 0")
    if args.delta is not None and not 1e-12 <= args.delta < 1:
        raise ParameterError("--delta", args.delta, "must be in [1e-12, 1): the run ends at T(1 - delta)")
    args.out.mkdir(parents=True, exist_ok=True)
    if args.mode != "all":
        exp = _experiment(args, args.mode)
        result = reference(exp)
        stem = exp.name if args.mode is None else f"{exp.name}_{exp.mode}"
        csv = result.to_csv(args.out / f"{stem}_reference.csv")
        png = result.plot(args.out / f"{stem}_reference.png")
        print(result.summary())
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
    runs = []
    start = time.perf_counter()
    for i, scn in enumerate(scns, start=1):
        print(
            f"[{i}/{len(scns)}] mode {scn.mode}: simulating to {scn.stop_time:g} s "
            f"({time.perf_counter() - start:.0f} s so far) ...",
            file=sys.stderr,
            flush=True,
        )
        result = reference(scn)
        csv = result.to_csv(args.out / f"{scn.name}_{scn.mode}_reference.csv")
        print(result.summary())
        print(f"wrote {csv}")
        runs.append((scn.mode, result))
    print(f"[done] {len(scns)} modes in {time.perf_counter() - start:.0f} s", file=sys.stderr, flush=True)
    from .plotting import SIGNAL_LABELS

    png = plot_modes(
        [(m, r.data) for m, r in runs],
        args.out / f"{base.name}_modes_reference.png",
        title=f"{base.name}: the convergence modes (reference)",
        T=base.T,
        labels=SIGNAL_LABELS.get(base.scenario.plant.name) if base.scenario.plant is not None else None,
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
    return 0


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


def _scenario_from_record(args) -> None:
    """``--record x1 u wing-rock``: the greedy --record list took the scenario; take it back."""
    from .scenario import scenario_names

    if args.scenario is not None:
        return
    last = args.record[-1] if args.record else None
    if last is not None and (last in scenario_names() or last.endswith((".toml", ".ssp"))):
        args.scenario = last
        args.record = args.record[:-1] or None
        return
    raise _UsageError("run needs a SCENARIO (give it before --record, or end the --record list with --)")


def _cmd_run(args) -> int:
    from .experiment import experiment
    from .master import ConfigurationError
    from .simulation import simulate

    _scenario_from_record(args)
    if str(args.scenario).endswith(".ssp"):
        return _cmd_run_ssp(args)
    if args.delta is not None and not 1e-12 <= args.delta < 1:
        raise ParameterError("--delta", args.delta, "must be in [1e-12, 1): the prescribed phase ends at T(1 - delta)")
    for name in ("dtau", "h_max", "h"):
        value = getattr(args, name)
        if value is not None and not (value > 0 and value < float("inf")):
            raise ParameterError(f"--{name.replace('_', '-')}", value, "must be finite and > 0")
    if args.plant is not None and not args.plant.is_file():
        raise _UsageError(f"--plant {args.plant}: no such FMU file")
    if args.connect and args.plant is None:
        raise _UsageError("--connect wires a --plant FMU of your own; give --plant PATH.fmu")
    overrides = target_overrides(args) + ([f"simulation.delta={args.delta!r}"] if args.delta is not None else [])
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
            check_conditions=not args.no_check_conditions,
        )
    except ConfigurationError as exc:
        raise _UsageError(str(exc)) from None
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
        raise _UsageError(str(exc)) from None
    except KeyboardInterrupt:
        if csv.is_file():
            print(f"\nptac-cosim: the trajectory up to the interruption is in {csv}", file=sys.stderr)
        raise
    for message in result.fmu_messages():
        print(f"ptac-cosim: {message}", file=sys.stderr)
    args.out.mkdir(parents=True, exist_ok=True)
    csv = result.to_csv(csv)
    print(result.summary())
    comparison = None
    if result.ok and not args.no_reference and result.own_plant:
        comparison = result.compare(result.reference())  # the figure then draws the reference under it
    if len(result.data) > 1:
        png = result.plot(args.out / f"{stem}_cosim.png")
        print(f"wrote {csv}\nwrote {png}")
    else:
        print(f"wrote {csv}")
    if comparison is not None:
        print(comparison.table())
    elif not result.own_plant:
        print("(no reference comparison for a plant from outside the package)")
    verdict = result.verdict(comparison)
    print(verdict.line())
    return 0 if verdict.met else 1


def _cmd_compare(args) -> int:
    from .compare import compare, parse_controllers

    names = parse_controllers(args.controllers)
    result = compare(
        args.scenario,
        names,
        overrides=target_overrides(args),
        reference=args.reference,
        fmu_dir=args.fmu_dir,
        check_conditions=not args.no_check_conditions,
        progress=True,
    )
    print(result.table())
    for path in result.write(args.out):
        print(f"wrote {path}")
    return 0


def _cmd_validate(args) -> int:
    from .scenario import scenario_names
    from .validate import validate_scenario

    if _user_systems(args):
        return _cmd_validate_systems(args)
    names = args.scenarios or scenario_names()
    if args.references is not None and not args.references.is_dir():
        raise _UsageError(f"--references {args.references}: no such directory")
    checks = []
    for name in names:
        mine = validate_scenario(
            name, overrides=target_overrides(args), references=args.references, fmu_dir=args.fmu_dir
        )
        _print_checks(mine)
        checks += mine
    return _report(checks, args.junit)


def _print_checks(checks) -> None:
    for c in checks:
        print(f"{'PASS' if c.passed else 'FAIL'}  {c.scenario:<12} {c.name:<38} {c.message.splitlines()[0]}")


def _report(checks, junit) -> int:
    """The validation's closing count, the JUnit report if asked, and the exit status."""
    from .validate import write_junit

    failed = [c for c in checks if not c.passed]
    print(f"{len(checks) - len(failed)} passed, {len(failed)} failed")
    if junit is not None:
        print(f"wrote {write_junit(checks, junit)}")
    return 0 if not failed else 1


def _cmd_build(args) -> int:
    from .fmu_build import backend_dir, build_all, controller_target
    from .scenario import load_controller_file

    targets = None
    if args.controller is not None:
        name, spec, params = load_controller_file(args.controller, check_conditions=not args.no_check_conditions)
        targets = [controller_target(name, spec, params, model=args.model)]
    elif args.model:
        raise _UsageError("--model names the FMU of --controller; give --controller SPEC.toml")
    try:
        build_all(
            backend_dir(args.out, args.target), only=args.only, force=args.force, targets=targets, backend=args.target
        )
    except ValueError as exc:
        if isinstance(exc, _user_errors()):
            raise
        raise _UsageError(str(exc)) from None
    if args.cross_check is not None:
        from .crosscheck import write_cross_check

        write_cross_check(args.cross_check, fmu_dir=args.out)
    return 0


def _add_run_ssp_help(run) -> None:
    """``run FILE.ssp``: say so in ``run --help``."""
    run.description += (
        " Or run an SSP system: ptac-cosim run FILE.ssp takes the components, connections and parameter "
        "bindings from the file (--set component.variable=VALUE overrides one), on the tau schedule when the "
        "system holds this project's controller FMU, else a fixed step; writes <out>/<file>_cosim.csv and .png."
    )


def _add_validate_system_args(val) -> None:
    """``validate``'s options for a user's system (an ``.ssp`` SCENARIO argument, or FMUs)."""
    val.description += (
        " A user's system instead: SYSTEM.ssp, or --controller FMU --plant FMU [--connect OUT=IN ...], run by "
        "the master (tau schedule with this project's controller), checked with validate_fmu, run finished, "
        "--reference REF.csv within --rtol/--atol (or fmpy's bands without them) and the prescribed-time property "
        "(--set validation.x_tol=...)."
    )
    val.add_argument("--controller", type=Path, metavar="FMU", help="a controller FMU (a user's system, with --plant)")
    val.add_argument("--plant", type=Path, metavar="FMU", help="a plant FMU (a user's system, with --controller)")
    val.add_argument(
        "--connect",
        action="append",
        default=[],
        metavar="OUT=IN",
        help="wire --plant and --controller, e.g. roll=x1, u=aileron (repeatable; default: equal names)",
    )
    val.add_argument("--reference", type=Path, metavar="REF.csv", help="a reference trajectory of the user's system")
    val.add_argument("--rtol", type=float, help="relative tolerance of the comparison with --reference")
    val.add_argument("--atol", type=float, help="absolute tolerance of the comparison with --reference")
    val.add_argument("--stop-time", type=float, help="stop time (default: the SSP's, else the reference's end)")


def _user_systems(args) -> bool:
    ssp = [s for s in args.scenarios if s.endswith(".ssp")]
    own = args.controller is not None or args.plant is not None
    if not ssp and not own:
        for option in ("reference", "rtol", "atol", "stop_time"):
            if getattr(args, option) is not None:
                raise _UsageError(f"--{option.replace('_', '-')} is for a user's system: give SYSTEM.ssp or --plant")
        if args.connect:
            raise _UsageError("--connect wires --controller and --plant; give both")
        return False
    if len(ssp) != len(args.scenarios) or (ssp and own) or len(ssp) > 1:
        raise _UsageError("validate one user's system at a time: SYSTEM.ssp, or --controller FMU --plant FMU")
    if own and (args.controller is None or args.plant is None):
        raise _UsageError("a user's system of FMUs needs both --controller FMU and --plant FMU")
    if args.references is not None:
        raise _UsageError("--references DIR is for the shipped scenarios; give a user's system --reference REF.csv")
    return True


def _cmd_validate_systems(args) -> int:
    import tempfile

    from .validate_user import system_ssp, validate_system

    with tempfile.TemporaryDirectory(prefix="ptac_validate_") as tmp:
        if args.scenarios:
            path, label = Path(args.scenarios[0]), Path(args.scenarios[0]).name
        else:
            path, label = Path(tmp) / "system.ssp", f"{args.controller.name}+{args.plant.name}"
            system_ssp(args.controller, args.plant, path, connect=args.connect, stop_time=args.stop_time)
        checks = validate_system(
            path,
            reference=args.reference,
            rtol=args.rtol,
            atol=args.atol,
            overrides=args.overrides,
            stop_time=args.stop_time,
            label=label,
        )
    _print_checks(checks)
    return _report(checks, args.junit)


def _add_export_ssp_parser(sub) -> None:
    from .scenario import scenario_names

    exp = sub.add_parser(
        "export-ssp",
        help="write a scenario's closed loop as an SSP 1.0 file (.ssp) for SSP-aware tools",
        description="Write one .ssp archive: the scenario's controller and plant FMUs (built on demand) under "
        "resources/, SystemStructure.ssd with the components, their connectors and connections, one parameter "
        "set (.ssv: T, gains, estimator gains, x0, plant data ...) bound to each component, the default "
        "experiment and the scenario's communication schedule as an annotation. Run it with ptac-cosim run "
        "FILE.ssp, libcosim, fmpy's simulate_ssp or any SSP importer.",
    )
    exp.add_argument(
        "scenario", help=f"a shipped scenario ({', '.join(scenario_names())}) or a path to a scenario .toml"
    )
    exp.add_argument("--mode", help="convergence mode; default: the scenario's")
    exp.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="override a scenario value (as for run), e.g. T=0.6, plant.x0=[0.4,0] (repeatable)",
    )
    exp.add_argument(
        "--no-check-conditions", action="store_true", help="warn instead of failing on violated theorem conditions"
    )
    exp.add_argument("--out", type=Path, metavar="FILE.ssp", help="the SSP file to write (default ./<scenario>.ssp)")
    add_fmu_dir_arg(exp)
    add_target_arg(exp)


def _cmd_export_ssp(args) -> int:
    from .ssp_export import export_scenario

    path = export_scenario(
        args.scenario,
        args.out,
        target=args.target,
        mode=args.mode,
        overrides=args.overrides,
        fmu_dir=args.fmu_dir,
        check_conditions=not args.no_check_conditions,
    )
    print(f"wrote {path}")
    return 0


def _cmd_run_ssp(args) -> int:
    """``ptac-cosim run FILE.ssp``: the system, its connections and parameters from the file."""
    from .ssp_run import run_ssp, ssp_summary, ssp_verdict

    for given, option in ((args.mode, "--mode"), (args.plant, "--plant"), (args.connect, "--connect")):
        if given:
            raise _UsageError(
                f"{option}: an SSP file brings its own components and connections; "
                "set parameters with --set component.variable=VALUE"
            )
    for name in ("dtau", "h_max", "h"):
        value = getattr(args, name)
        if value is not None and not (value > 0 and value < float("inf")):
            raise ParameterError(f"--{name.replace('_', '-')}", value, "must be finite and > 0")
    if not Path(args.scenario).is_file():
        raise _UsageError(f"{args.scenario}: no such SSP file")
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


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``ptac-cosim`` console script."""
    parser = _parser()
    args = parser.parse_args(argv)
    commands = {
        "reference": _cmd_reference,
        "run": _cmd_run,
        "compare": _cmd_compare,
        "validate": _cmd_validate,
        "build": _cmd_build,
        "export-ssp": _cmd_export_ssp,
        "campaign": campaign_cli.command,
    }
    try:
        return commands[args.command](args)
    except _user_errors() as exc:
        print(f"ptac-cosim: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("ptac-cosim: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
