"""CI validation: does the co-simulation still do what the theory promises?

``ptac-cosim validate [SCENARIO ...] [--junit FILE]`` runs each scenario's co-simulation and
checks, with the tolerances of the scenario's ``[validation]`` table:

* ``validate_fmu`` finds no problem in the controller and the plant FMU;
* the run finishes (no Discard, no Error);
* every signal in ``band_signals`` lies within fmpy's ``validate_signal`` bands of the
  committed cross-check reference (``ptac_cosim/data/references/<Model>_ref.csv``, written by
  ``ptac-cosim build --cross-check`` and committed) — for a plant from equations without one, of
  the monolithic reference computed then; a scenario's plant FMU has no reference and skips this;
* the prescribed-time property at T(1 − δ): ‖x‖₂ ≤ x_tol·max(1, ‖x(0)‖₂) (:mod:`ptac_cosim.results.metrics`),
  u finite everywhere and
  |u| ≤ u_tol·max|u| there, the estimates settled (their change over the last 1 % of [0, T]
  at most settle_tol).

Each check is one JUnit test case; the exit status is 0 only when all pass. A user's own
system (an ``.ssp`` file, or a controller and a plant FMU) is validated by
:mod:`ptac_cosim.validate.user`, with the same property checks (:func:`property_checks`).
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np

from ..config.settings import ValidationSettings
from ..results import metrics

__all__ = ["Check", "ValidationSettings", "validate_scenario", "write_junit", "reference_dir", "property_checks"]


def reference_dir() -> Path:
    """The committed cross-check references shipped with the package."""
    return Path(str(resources.files("ptac_cosim") / "data" / "references"))


@dataclass
class Check:
    """One validation check (one JUnit test case)."""

    scenario: str
    name: str
    passed: bool
    message: str
    seconds: float = 0.0


def _timed(fn):
    start = _time.perf_counter()
    passed, message = fn()
    return passed, message, _time.perf_counter() - start


def validate_scenario(
    name: str,
    *,
    overrides: list | None = None,
    references: Path | None = None,
    fmu_dir: Path | None = None,
    target: str | None = None,
) -> list[Check]:
    """Run one scenario's validation; returns its checks (never raises on a failed check).

    ``target`` is the FMUs' build (default: the scenario's ``[cosim] target``)."""
    from fmpy.util import read_csv, validate_signal
    from fmpy.validation import validate_fmu

    from ..config.experiment import experiment
    from ..cosim.system import experiment_system
    from ..engines.simulation import simulate
    from ..fmus.build import DEFAULT_OUT
    from ..results.reports import status_lines

    exp = experiment(name, overrides=overrides, target=target)
    exp = exp.with_settings("[validation]", **exp.validation.cosim)  # the validation's schedule
    scn, settings = exp.scenario, exp.validation
    fmu_dir = Path(fmu_dir) if fmu_dir is not None else DEFAULT_OUT
    references = Path(references) if references is not None else reference_dir()
    checks: list[Check] = []

    def add(check_name, fn):
        passed, message, seconds = _timed(fn)
        checks.append(Check(scn.name, check_name, passed, message, seconds))

    start = _time.perf_counter()
    system = experiment_system(exp, fmu_dir=fmu_dir)  # the FMUs, built on demand
    result = simulate(exp, system=system)
    run_seconds = _time.perf_counter() - start
    system_fmus = {Path(p).stem: Path(p) for p in system.fmus.values()}

    def fmu_problems(path: Path):
        problems = validate_fmu(str(path))
        return not problems, "; ".join(problems) or "no problem"

    for model, path in system_fmus.items():
        add(f"validate_fmu {model}", lambda p=path: fmu_problems(p))
    status = "\n".join(status_lines(result))
    checks.append(Check(scn.name, "co-simulation finished", result.ok, status, run_seconds))
    d = result.data

    def bands():
        ref, against = {}, "the reference bands"
        missing = [m for m in system_fmus if not (references / f"{m}_ref.csv").is_file()]
        if missing and exp.own_plant and scn.equations is not None:
            # a plant from equations has no committed cross-check reference: the monolithic one, now
            mono = simulate(exp, engine="reference")
            ref = {n: (mono.data["time"], mono.data[n]) for n in mono.data.dtype.names if n != "time"}
            against = "the bands of the monolithic reference"
        elif missing:
            path = references / f"{missing[0]}_ref.csv"
            return False, f"reference file {path} missing (write it with ptac-cosim build --cross-check)"
        for model in system_fmus if not ref else ():
            data = read_csv(str(references / f"{model}_ref.csv"))
            ref.update({n: (data["time"], data[n]) for n in data.dtype.names if n != "time"})
        bad = []
        for sig in settings.band_signals:
            if sig not in ref or sig not in d.dtype.names:
                return False, f"signal {sig!r} is not in both the reference and the co-simulation"
            t_ref, y_ref = ref[sig]
            keep = d["time"] <= t_ref[-1]
            _, _, _, out = validate_signal(d["time"][keep], d[sig][keep], t_ref.copy(), y_ref)
            if np.any(out):
                first = float(d["time"][keep][out][0])
                bad.append(f"{sig}: {int(np.count_nonzero(out))} samples outside the band (first at t = {first:.6g})")
        return (not bad), "; ".join(bad) or f"{', '.join(settings.band_signals)} within {against}"

    if exp.own_plant:  # a plant FMU has no reference: only the prescribed-time property is checked
        add("reference bands", bands)
    if scn.is_prescribed:
        t_end = result.marks.get("end_of_prescribed_phase")
        for check_name, fn in property_checks(d, t_end, exp.T, settings, list(exp.estimate_names)):
            add(check_name, fn)
    return checks


def property_checks(
    data: np.ndarray, t_end: float | None, T: float, settings, estimates: list[str] | None = None
) -> list:
    """The prescribed-time property checks of a run, as (name, check) pairs; each check returns
    (passed, message).

    Parameters
    ----------
    data : ndarray (structured)
        The recorded run (``time``, ``x1..xn``, ``u``, the estimates).
    t_end : float or None
        T(1 − δ), where the grid ends the prescribed phase (None: not marked).
    T : float
    settings : ValidationSettings
        ``x_tol``, ``u_tol``, ``settle_tol``.
    estimates : list of str, optional
        The estimates' names (default: the recorded ``theta_hat_*``, ``delta_hat``, ``rho_hat``).
    """
    d = data
    k = metrics.index_at(d["time"], t_end) if t_end is not None else None
    names = metrics.estimate_fields(d.dtype.names, estimates)

    def prescribed_time():
        _, ok, text = metrics.property_check(d["time"], metrics.norm(d), t_end, "T(1 − δ)", settings.x_tol)
        return ok, text

    def control():
        u = d["u"]
        if not np.all(np.isfinite(u)):
            return False, "u is not finite everywhere"
        umax = metrics.max_abs(u)
        ratio = abs(float(u[k])) / umax if umax else 0.0
        ok = ratio <= settings.u_tol
        return ok, f"|u(T(1-δ))| = {ratio:.3e}·max|u| ({'≤' if ok else '>'} u_tol = {settings.u_tol:g}), u finite"

    def settled():
        last = (d["time"] >= 0.99 * T) & (np.arange(len(d)) <= k)
        changes = {n: float(np.ptp(d[n][last])) for n in names}
        if not changes:
            return False, "no estimate (theta_hat_*, delta_hat, rho_hat) was recorded: nothing shows they settled"
        worst = max(changes, key=changes.get)
        ok = changes[worst] <= settings.settle_tol
        return (
            ok,
            f"largest change over the last 1 % of [0, T]: {worst} {changes[worst]:.3e} "
            f"({'≤' if ok else '>'} settle_tol = {settings.settle_tol:g})",
        )

    def missed():
        return False, "the run did not reach T(1 - delta)"

    return [
        (name, missed if k is None else fn)
        for name, fn in (
            ("prescribed-time property: states", prescribed_time),
            ("prescribed-time property: control", control),
            ("estimates settled", settled),
        )
    ]


def write_junit(checks: list[Check], path: Path) -> Path:
    """A JUnit XML report (one test suite per scenario, one test case per check)."""
    root = ET.Element(
        "testsuites",
        name="ptac-cosim validate",
        tests=str(len(checks)),
        failures=str(sum(not c.passed for c in checks)),
    )
    for scenario in dict.fromkeys(c.scenario for c in checks):
        mine = [c for c in checks if c.scenario == scenario]
        suite = ET.SubElement(
            root,
            "testsuite",
            name=scenario,
            tests=str(len(mine)),
            failures=str(sum(not c.passed for c in mine)),
            time=f"{sum(c.seconds for c in mine):.3f}",
        )
        for c in mine:
            case = ET.SubElement(
                suite, "testcase", classname=f"ptac-cosim.{scenario}", name=c.name, time=f"{c.seconds:.3f}"
            )
            if c.passed:
                ET.SubElement(case, "system-out").text = c.message
            else:
                ET.SubElement(case, "failure", message=c.message).text = c.message
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    ET.ElementTree(root).write(path, encoding="utf-8", xml_declaration=True)
    return path
