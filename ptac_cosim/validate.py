"""CI validation: does the co-simulation still do what the theory promises?

``ptac-cosim validate [SCENARIO ...] [--junit FILE]`` runs each scenario's co-simulation and
checks, with the tolerances of the scenario's ``[validation]`` table:

* ``validate_fmu`` finds no problem in the controller and the plant FMU;
* the run finishes (no Discard, no Error);
* every signal in ``band_signals`` lies within fmpy's ``validate_signal`` bands of the
  committed cross-check reference (``ptac_cosim/references/<Model>_ref.csv``, written by
  ``ptac-cosim build --cross-check`` and committed);
* the prescribed-time property at T(1 − δ): ‖x‖∞ ≤ x_tol·‖x(0)‖∞, u finite everywhere and
  |u| ≤ u_tol·max|u| there, the estimates settled (their change over the last 1 % of [0, T]
  at most settle_tol).

Each check is one JUnit test case; the exit status is 0 only when all pass. A user's own
system (an ``.ssp`` file, or a controller and a plant FMU) is validated by
:mod:`ptac_cosim.validate_user`, with the same property checks (:func:`property_checks`).
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np

from .core.errors import ParameterError
from .core.gains import check_finite

__all__ = ["Check", "ValidationSettings", "validate_scenario", "write_junit", "reference_dir", "property_checks"]


def reference_dir() -> Path:
    """The committed cross-check references shipped with the package."""
    return Path(str(resources.files("ptac_cosim") / "references"))


@dataclass
class Check:
    """One validation check (one JUnit test case)."""

    scenario: str
    name: str
    passed: bool
    message: str
    seconds: float = 0.0


@dataclass(frozen=True)
class ValidationSettings:
    """A scenario's ``[validation]`` table."""

    x_tol: float = 1e-6
    u_tol: float = 1e-3
    settle_tol: float = 1e-6
    band_signals: tuple[str, ...] = ("x1", "u")
    cosim: dict = field(default_factory=dict)

    @classmethod
    def from_scenario(cls, scn) -> ValidationSettings:
        table = dict(scn.data.get("validation", {}))
        known = {"x_tol", "u_tol", "settle_tol", "band_signals", "schedule", "dtau", "h_max", "h"}
        unknown = sorted(set(table) - known)
        if unknown:
            raise ParameterError(f"validation.{unknown[0]}", table[unknown[0]], "unknown [validation] setting")
        cosim = {k: table.pop(k) for k in ("schedule", "dtau", "h_max", "h") if k in table}
        for name in ("x_tol", "u_tol", "settle_tol"):
            if name in table and not check_finite(f"validation.{name}", table[name]) > 0:
                raise ParameterError(f"validation.{name}", table[name], "must be > 0")
        if "band_signals" in table:
            table["band_signals"] = tuple(str(s) for s in table["band_signals"])
        return cls(**table, cosim=cosim)


def _timed(fn):
    start = _time.perf_counter()
    passed, message = fn()
    return passed, message, _time.perf_counter() - start


def validate_scenario(
    name: str, *, overrides: list | None = None, references: Path | None = None, fmu_dir: Path | None = None
) -> list[Check]:
    """Run one scenario's validation; returns its checks (never raises on a failed check)."""
    from fmpy.util import read_csv, validate_signal
    from fmpy.validation import validate_fmu

    from . import cosim
    from .fmu_build import DEFAULT_OUT, backend_dir
    from .scenario import load_scenario, parse_override

    pairs = [parse_override(o) if isinstance(o, str) else tuple(o) for o in overrides or []]
    scn = load_scenario(name, overrides=pairs)
    base = load_scenario(name, check_conditions=False)
    fmu_dir = Path(fmu_dir) if fmu_dir is not None else DEFAULT_OUT
    settings = ValidationSettings.from_scenario(scn)
    references = Path(references) if references is not None else reference_dir()
    checks: list[Check] = []

    def add(check_name, fn):
        passed, message, seconds = _timed(fn)
        checks.append(Check(scn.name, check_name, passed, message, seconds))

    start = _time.perf_counter()
    result = cosim.run(name, overrides=pairs, fmu_dir=fmu_dir, **settings.cosim)
    run_seconds = _time.perf_counter() - start
    built = backend_dir(fmu_dir, result.settings.target)  # where run() built this target's FMUs
    system_fmus = {t.model: built / f"{t.model}.fmu" for t in cosim.fmu_targets(scn, base)}

    def fmu_problems(path: Path):
        problems = validate_fmu(str(path))
        return not problems, "; ".join(problems) or "no problem"

    for model, path in system_fmus.items():
        add(f"validate_fmu {model}", lambda p=path: fmu_problems(p))
    checks.append(Check(scn.name, "co-simulation finished", result.ok, result.cosim.summary(), run_seconds))
    d = result.data

    def bands():
        ref = {}
        for model in system_fmus:
            path = references / f"{model}_ref.csv"
            if not path.is_file():
                return False, f"reference file {path} missing (write it with ptac-cosim build --cross-check)"
            data = read_csv(str(path))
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
        return (not bad), "; ".join(bad) or f"{', '.join(settings.band_signals)} within the reference bands"

    add("reference bands", bands)
    if scn.is_prescribed:
        t_end = result.cosim.marks.get("end_of_prescribed_phase")
        x0 = float(np.max(np.abs(scn.x0)))
        for check_name, fn in property_checks(d, result.norm_inf(), x0, t_end, scn.params.T, settings):
            add(check_name, fn)
    return checks


def property_checks(
    data: np.ndarray, xinf: np.ndarray, x0: float, t_end: float | None, T: float, settings: ValidationSettings
) -> list:
    """The prescribed-time property checks of a run, as (name, check) pairs; each check returns
    (passed, message).

    Parameters
    ----------
    data : ndarray (structured)
        The recorded run (``time``, ``u``, the estimates ``theta_hat_*``, ``delta_hat``, ``rho_hat``).
    xinf : ndarray
        ‖x‖∞ at every recorded point.
    x0 : float
        ‖x(0)‖∞.
    t_end : float or None
        T(1 − δ), where the grid ends the prescribed phase (None: not marked).
    T : float
    settings : ValidationSettings
        ``x_tol``, ``u_tol``, ``settle_tol``.
    """
    d = data
    k = None
    if t_end is not None and len(d) and d["time"][-1] >= t_end:
        k = int(np.flatnonzero(d["time"] >= t_end)[0])

    def prescribed_time():
        ratio = float(xinf[k]) / x0
        ok = ratio <= settings.x_tol
        return ok, f"‖x(T(1-δ))‖∞ = {ratio:.3e}·‖x(0)‖∞ ({'≤' if ok else '>'} x_tol = {settings.x_tol:g})"

    def control():
        u = d["u"]
        if not np.all(np.isfinite(u)):
            return False, "u is not finite everywhere"
        umax = float(np.max(np.abs(u)))
        ratio = abs(float(u[k])) / umax if umax else 0.0
        ok = ratio <= settings.u_tol
        return ok, f"|u(T(1-δ))| = {ratio:.3e}·max|u| ({'≤' if ok else '>'} u_tol = {settings.u_tol:g}), u finite"

    def settled():
        last = (d["time"] >= 0.99 * T) & (np.arange(len(d)) <= k)
        names = [n for n in d.dtype.names if n.startswith(("theta_hat", "delta_hat", "rho_hat"))]
        changes = {n: float(np.ptp(d[n][last])) for n in names}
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
