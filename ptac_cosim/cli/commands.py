"""``ptac-cosim compare``, ``validate``, ``build`` and ``export-ssp``."""

from __future__ import annotations

from pathlib import Path

from .args import fmi_version_overrides
from .common import UsageError, user_errors


def _cmd_compare(args) -> int:
    from ..compare.run import compare, parse_controllers

    names = parse_controllers(args.controllers)
    result = compare(
        args.scenario,
        names,
        overrides=[*args.overrides, *fmi_version_overrides(args)],
        target=args.target,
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
    from ..config.scenario import scenario_names
    from ..validate.theory import validate_scenario

    if _user_systems(args):
        return _cmd_validate_systems(args)
    names = args.scenarios or scenario_names()
    if args.references is not None and not args.references.is_dir():
        raise UsageError(f"--references {args.references}: no such directory")
    checks = []
    for name in names:
        mine = validate_scenario(
            name,
            overrides=[*args.overrides, *fmi_version_overrides(args)],
            target=args.target,
            references=args.references,
            fmu_dir=args.fmu_dir,
        )
        _print_checks(mine)
        checks += mine
    return _report(checks, args.junit)


def _print_checks(checks) -> None:
    for c in checks:
        print(f"{'PASS' if c.passed else 'FAIL'}  {c.scenario:<12} {c.name:<38} {c.message.splitlines()[0]}")


def _report(checks, junit) -> int:
    """The validation's closing count, the JUnit report if asked, and the exit status."""
    from ..validate.theory import write_junit

    failed = [c for c in checks if not c.passed]
    print(f"{len(checks) - len(failed)} passed, {len(failed)} failed")
    if junit is not None:
        print(f"wrote {write_junit(checks, junit)}")
    return 0 if not failed else 1


def _cmd_build(args) -> int:
    from ..config.scenario import load_controller_file
    from ..fmus.build import backend_dir, build_all
    from ..fmus.targets import controller_target

    targets = None
    if args.controller is not None:
        name, spec, params = load_controller_file(args.controller, check_conditions=not args.no_check_conditions)
        targets = [controller_target(name, spec, params, model=args.model)]
        targets += _equations_plant_targets(args.controller)
    elif args.model:
        raise UsageError("--model names the FMU of --controller; give --controller SPEC.toml")
    try:
        build_all(
            backend_dir(args.out, args.target, args.fmi_version),
            only=args.only,
            force=args.force,
            targets=targets,
            backend=args.target,
            fmi_version=args.fmi_version,
        )
    except ValueError as exc:
        if isinstance(exc, user_errors()):
            raise
        raise UsageError(str(exc)) from None
    if args.cross_check is not None:
        from ..validate.crosscheck import write_cross_check

        write_cross_check(args.cross_check, fmu_dir=args.out, backend=args.target, fmi_version=args.fmi_version)
    return 0


def _equations_plant_targets(path) -> list:
    """The plant FMU of a scenario file whose ``[plant]`` is given by equations (else none):
    ``build --controller SCENARIO.toml`` builds it beside the controller."""
    from ..config.scenario import load_scenario, read_scenario
    from ..fmus.targets import plant_target

    source = read_scenario(path)
    if "equations" not in source.tree.get("plant", {}):
        return []
    return [plant_target(load_scenario(source, check_conditions=False))]


def _user_systems(args) -> bool:
    ssp = [s for s in args.scenarios if s.endswith(".ssp")]
    own = args.controller is not None or args.plant is not None
    if not ssp and not own:
        for option in ("reference", "rtol", "atol", "stop_time"):
            if getattr(args, option) is not None:
                raise UsageError(f"--{option.replace('_', '-')} is for a user's system: give SYSTEM.ssp or --plant")
        if args.connect:
            raise UsageError("--connect wires --controller and --plant; give both")
        return False
    if len(ssp) != len(args.scenarios) or (ssp and own) or len(ssp) > 1:
        raise UsageError("validate one user's system at a time: SYSTEM.ssp, or --controller FMU --plant FMU")
    if own and (args.controller is None or args.plant is None):
        raise UsageError("a user's system of FMUs needs both --controller FMU and --plant FMU")
    if args.references is not None:
        raise UsageError("--references DIR is for the shipped scenarios; give a user's system --reference REF.csv")
    return True


def _cmd_validate_systems(args) -> int:
    import tempfile

    from ..validate.user import system_ssp, validate_system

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


def _cmd_export_ssp(args) -> int:
    from ..ssp.export import export_scenario

    path = export_scenario(
        args.scenario,
        args.out,
        target=args.target,
        mode=args.mode,
        overrides=[*args.overrides, *fmi_version_overrides(args)],
        fmu_dir=args.fmu_dir,
        check_conditions=not args.no_check_conditions,
    )
    print(f"wrote {path}")
    return 0
