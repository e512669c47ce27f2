"""The ``ptac-cosim`` argument parser: every sub-command's options and help."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..config.version import __version__
from .args import add_fmu_dir_arg, add_set_arg, add_target_arg
from .campaign import add_parser as add_campaign_parser


def _add_scenario_args(
    p: argparse.ArgumentParser, *, allow_all: bool, with_mode: bool = True, optional: bool = False
) -> None:
    from ..config.scenario import scenario_names

    p.add_argument(
        "scenario",
        nargs="?" if optional else None,
        help=f"a shipped scenario ({', '.join(scenario_names())}) or a path to a scenario .toml",
    )
    modes = "prescribed | exponential | super-exponential | asymptotic" + (" | all" if allow_all else "")
    if with_mode:
        p.add_argument("--mode", help=f"convergence mode ({modes}); default: the scenario's")
    add_set_arg(
        p,
        "override a scenario value by dotted path or unique suffix, e.g. T=1.0, "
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
    from ..config.scenario import describe_default

    return f"default: the scenario's {table} {key.split('.', 1)[1]}, else {describe_default(key)}"


def _parser() -> argparse.ArgumentParser:
    """The ``ptac-cosim`` parser: ``--version`` and one sub-parser a command."""
    parser = argparse.ArgumentParser(
        prog="ptac-cosim",
        description="Robust adaptive prescribed-time control (Ye & Song) as FMI co-simulation.",
    )
    parser.add_argument("--version", action="version", version=f"ptac-cosim {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    _add_reference_parser(sub)
    _add_run_parser(sub)
    _add_compare_parser(sub)
    _add_validate_parser(sub)
    _add_build_parser(sub)
    _add_export_ssp_parser(sub)
    add_campaign_parser(sub)
    return parser


def _add_reference_parser(sub) -> None:
    """``reference``: the monolithic closed loop of a scenario."""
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


def _add_run_parser(sub) -> None:
    """``run``: co-simulate a scenario (or an SSP system) with the fmpy master."""
    from ..config.scenario import DEFAULTS

    run = sub.add_parser(
        "run",
        help="co-simulate a scenario: controller FMU + plant FMU driven by the fmpy master",
        description="Co-simulate a scenario: the controller FMU and a plant FMU (the scenario's, or yours "
        "with --plant), built on demand, exchanged Gauss-Seidel (plant x -> controller -> u -> plant) on a "
        "communication grid that shrinks approaching T (--schedule tau), through the non-stop phase (u = 0) "
        "to the stop time. Writes <out>/<scenario>[_<mode>]_cosim.csv (as the run goes) and .png, prints a "
        "summary, the comparison with the monolithic reference and the verdict: the prescribed-time property "
        "||x(T(1 - delta))||_2 <= x_tol max(1, ||x(0)||_2) (the infinite-horizon modes: at the stop time; x_tol from "
        "[validation], as ptac-cosim validate takes it) and max|u| at most "
        f"{DEFAULTS['verdict.max_u_rtol']:.0%} above the reference's. Exit status 0: met, 1: not met, 2: invalid "
        "input.",
    )
    _add_scenario_args(run, allow_all=False, optional=True)
    _add_run_ssp_help(run)
    _add_schedule_args(run)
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


def _add_schedule_args(run) -> None:
    """``run``'s communication schedule: ``--schedule``, ``--dtau``, ``--h-max``, ``--h``, ``--delta``."""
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


def _add_compare_parser(sub) -> None:
    """``compare``: the paper's controller against simpler designs on one plant."""
    cmp = sub.add_parser(
        "compare",
        help="run the paper's controller and simpler designs (Hua et al., LQR, asymptotic) on the same plant",
        description="Run each controller on the scenario's plant (same theta(t), b(t), x(0)) over "
        "max(stop time, T + 1 s) — co-simulated (controller FMU + plant FMU), or with --reference the "
        "monolithic reference — draw x_i, u and ||x||_2 (log) on shared axes, and print a table: ||x||_2 at "
        "0.5T, 0.9T, 0.99T, T(1 - 1e-3), T(1 - 1e-6), T(1 - delta) and at the end (T + 1 s); max|u|; integral "
        "of u^2; settling time to 1e-3 max(1, ||x(0)||_2); divergence. "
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


def _add_validate_parser(sub) -> None:
    """``validate``: the CI check of scenarios, or of a user's system."""
    val = sub.add_parser(
        "validate",
        help="CI check: co-simulate scenarios and check FMUs, reference bands and the prescribed-time property",
        description="For each scenario (default: all shipped), run its co-simulation and check: validate_fmu "
        "clean; the run finishes; the [validation] band_signals within fmpy's validate_signal bands of the "
        "committed cross-check reference; at T(1 - delta) ||x||_2 <= x_tol max(1, ||x(0)||_2), u finite and "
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
    add_set_arg(val, "override a scenario value (applies to every scenario given)")
    val.add_argument(
        "--references",
        type=Path,
        metavar="DIR",
        help="directory of <Model>_ref.csv files (default: the committed ones)",
    )
    add_fmu_dir_arg(val)
    add_target_arg(val)
    _add_validate_system_args(val)


def _add_build_parser(sub) -> None:
    """``build``: the controller and plant FMUs, or a user spec's controller."""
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
        help="a controller spec: a TOML with [controller] (form, n, phi or phi_n) and [controller.params]; a "
        "scenario whose [plant] is given by equations builds that plant's FMU too",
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


def _add_export_ssp_parser(sub) -> None:
    from ..config.scenario import scenario_names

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
    add_set_arg(exp, "override a scenario value (as for run), e.g. T=0.6, plant.x0=[0.4,0] (repeatable)")
    exp.add_argument(
        "--no-check-conditions", action="store_true", help="warn instead of failing on violated theorem conditions"
    )
    exp.add_argument("--out", type=Path, metavar="FILE.ssp", help="the SSP file to write (default ./<scenario>.ssp)")
    add_fmu_dir_arg(exp)
    add_target_arg(exp)
