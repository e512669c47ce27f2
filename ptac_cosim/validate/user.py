"""CI validation of a user's own system: an ``.ssp`` file, or a controller FMU and a plant FMU.

``ptac-cosim validate SYSTEM.ssp --reference REF.csv [--rtol R --atol A]`` (or ``--controller
C.fmu --plant P.fmu --connect OUT=IN ...`` instead of the ``.ssp``) runs the system with this
project's master (:func:`ptac_cosim.ssp.run.run_ssp`) and checks, one JUnit test case each:

* ``validate_fmu <component>``: fmpy finds no problem in each FMU;
* ``co-simulation finished``: no Discard, no Error;
* ``reference tolerances`` (with ``--rtol``/``--atol``): every signal of the reference CSV
  (its columns other than ``time``, named as ``ptac-cosim run`` writes them) satisfies
  |y(t) − y_ref(t)| ≤ atol + rtol·|y_ref(t)| at every reference time up to the end of the
  run, y linearly interpolated between the run's points; or ``reference bands`` (without
  them): fmpy's ``validate_signal`` bands, as for the shipped scenarios, for ``--set
  validation.band_signals=[...]`` or else every reference signal but the controller's ``mu``
  and ``gain`` (:data:`UNBOUNDED_AT_T`);
* with one of this project's controller FMUs in the prescribed-time mode, the prescribed-time
  property (:func:`ptac_cosim.validate.theory.property_checks`), tolerances from ``--set
  validation.x_tol=...`` (defaults of :class:`~ptac_cosim.validate.theory.ValidationSettings`).
"""

from __future__ import annotations

import tempfile
import time as _time
from pathlib import Path

import numpy as np

from ..config.settings import ValidationSettings
from ..ssp.files import SspError
from .theory import Check, property_checks

__all__ = ["validate_system", "system_ssp", "read_reference", "tolerance_check"]

VALIDATION_KEYS = ("x_tol", "u_tol", "settle_tol", "band_signals")
#: This project's controller outputs that grow without bound approaching T: fmpy's bands (the
#: reference resampled on 1000 uniform points) cannot follow them, so band mode skips them.
UNBOUNDED_AT_T = ("mu", "gain")


def system_ssp(
    controller: str | Path, plant: str | Path, out: str | Path, *, connect: list[str] | None = None, stop_time=None
) -> Path:
    """An ``.ssp`` file of a controller FMU and a plant FMU (``validate --controller --plant``),
    connected by equal names and the ``OUT=IN`` pairs of ``connect`` (as ``run --plant``)."""
    from ..config.errors import ConfigurationError
    from ..cosim.system import CONTROLLER, PLANT, fmu_system
    from ..ssp.export import write_ssp

    for option, path in (("--controller", controller), ("--plant", plant)):
        if not Path(path).is_file():
            raise SspError(f"{option} {path}: no such FMU file")
    try:
        system = fmu_system(controller, plant, connect=connect)
    except ConfigurationError as exc:
        raise SspError(str(exc)) from None
    return write_ssp(
        out,
        name=Path(plant).stem,
        components=[(CONTROLLER, controller, {}), (PLANT, plant, {})],
        connections=system.connections,
        stop_time=stop_time,
    )


def read_reference(path: str | Path) -> np.ndarray:
    """A reference CSV (``time`` first, then signals, as ``ptac-cosim run`` writes them)."""
    from fmpy.util import read_csv

    path = Path(path)
    if not path.is_file():
        raise SspError(f"--reference {path}: no such file")
    try:
        data = read_csv(str(path))
    except Exception as exc:  # noqa: BLE001 - any unreadable file is bad input
        raise SspError(f"--reference {path}: not a CSV of signals ({exc})") from None
    if data.dtype.names is None or data.dtype.names[0] != "time" or len(data) < 2:
        raise SspError(f"--reference {path}: the first column must be time, with at least two rows")
    if np.any(np.diff(data["time"]) < 0):
        raise SspError(f"--reference {path}: time is not increasing")
    return data


def tolerance_check(run: np.ndarray, ref: np.ndarray, rtol: float, atol: float) -> tuple[bool, str]:
    """|y − y_ref| ≤ atol + rtol·|y_ref| for every reference signal at the reference times
    within the run (the run interpolated linearly); returns (passed, message)."""
    names = [n for n in ref.dtype.names if n != "time"]
    missing = [n for n in names if n not in run.dtype.names]
    if missing:
        return False, f"signal {missing[0]!r} of the reference is not in the run"
    t_run, t_ref = run["time"], ref["time"]
    keep = (t_ref >= t_run[0]) & (t_ref <= t_run[-1])
    if not np.any(keep):
        return False, "the run and the reference have no time in common"
    worst = (0.0, names[0], 0.0, 0.0)  # (excess ratio, name, time, error)
    for name in names:
        y = np.interp(t_ref[keep], t_run, run[name])
        err = np.abs(y - ref[name][keep])
        allowed = atol + rtol * np.abs(ref[name][keep])
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(allowed > 0, err / allowed, np.where(err > 0, np.inf, 0.0))
        if not np.all(np.isfinite(y)):
            return False, f"{name}: not finite in the run"
        i = int(np.argmax(ratio))
        if ratio[i] > worst[0]:
            worst = (float(ratio[i]), name, float(t_ref[keep][i]), float(err[i]))
    ratio, name, t, err = worst
    ok = ratio <= 1.0
    return ok, (
        f"{len(names)} signals at {int(np.count_nonzero(keep))} reference times; worst {name} at t = {t:.6g}: "
        f"|error| = {err:.3e} = {ratio:.3g}× (atol {atol:g} + rtol {rtol:g}·|y_ref|)"
        + ("" if ok else ": outside the tolerance")
    )


def _bands(run: np.ndarray, ref: np.ndarray, names: list[str]) -> tuple[bool, str]:
    from fmpy.util import validate_signal

    bad = []
    for name in names:
        if name not in run.dtype.names:
            return False, f"signal {name!r} of the reference is not in the run"
        keep = run["time"] <= ref["time"][-1]
        _, _, _, out = validate_signal(run["time"][keep], run[name][keep], ref["time"].copy(), ref[name])
        if np.any(out):
            first = float(run["time"][keep][out][0])
            bad.append(f"{name}: {int(np.count_nonzero(out))} samples outside the band (first at t = {first:.6g})")
    return (not bad), "; ".join(bad) or f"{', '.join(names)} within the reference bands"


def validate_system(
    path: str | Path,
    *,
    reference: str | Path | None = None,
    rtol: float | None = None,
    atol: float | None = None,
    overrides: list | None = None,
    stop_time: float | None = None,
    label: str | None = None,
) -> list[Check]:
    """Validate a user's SSP system; returns its checks (a failed check never raises).

    Parameters
    ----------
    path : str or Path
        The ``.ssp`` file.
    reference : str or Path, optional
        A reference CSV to compare the run with.
    rtol, atol : float, optional
        Tolerances of the comparison (either given: ``reference tolerances``; neither:
        ``reference bands``).
    overrides : list, optional
        ``--set`` values: ``validation.x_tol=...`` (``u_tol``, ``settle_tol``) set the property
        tolerances, ``validation.band_signals=[...]`` the signals of band mode, anything else
        goes to the system's parameters (:func:`ptac_cosim.ssp.run.run_ssp`).
    stop_time : float, optional
        Stop time (default: the file's DefaultExperiment, else the reference's last time).
    label : str, optional
        The suite name (default: the file name).

    Raises
    ------
    SspError
        Bad input: the file, the reference or an override.
    """
    from ..core.errors import ParameterError
    from ..ssp.files import read_ssp
    from ..ssp.run import run_ssp, ssp_summary

    path = Path(path)
    label = label or path.name
    settings_table, params = _split_overrides(overrides or [])
    settings = ValidationSettings(**settings_table)
    for name, value in (("--rtol", rtol), ("--atol", atol)):
        if value is not None and not (value >= 0 and np.isfinite(value)):
            raise ParameterError(name, value, "must be finite and >= 0")
    if (rtol is not None or atol is not None) and reference is None:
        raise SspError("--rtol/--atol compare with a reference: give --reference REF.csv")
    ref = read_reference(reference) if reference is not None else None
    system = read_ssp(path)
    if stop_time is None and system.stop_time is None and ref is not None:
        stop_time = float(ref["time"][-1])
    start = _time.perf_counter()
    result = run_ssp(path, overrides=params, stop_time=stop_time)
    seconds = _time.perf_counter() - start
    checks = _fmu_checks(system, label)
    checks.append(Check(label, "co-simulation finished", result.ok, ssp_summary(result), seconds))
    d = result.data
    if ref is not None:
        if rtol is not None or atol is not None:
            checks.append(
                _timed(label, "reference tolerances", lambda: tolerance_check(d, ref, rtol or 0.0, atol or 0.0))
            )
        else:
            names = list(settings_table.get("band_signals", ()))
            if not names:
                skip = UNBOUNDED_AT_T if result.stats["controller"] else ()
                names = [n for n in ref.dtype.names if n != "time" and n not in skip]
            checks.append(_timed(label, "reference bands", lambda: _bands(d, ref, names)))
    if result.stats["T"] is not None and result.stats["states"]:
        t_end = result.marks.get("end_of_prescribed_phase")
        for name, fn in property_checks(d, t_end, result.stats["T"], settings):
            checks.append(_timed(label, name, fn))
    return checks


def _split_overrides(overrides: list) -> tuple[dict, list]:
    """``--set`` values split into the checked ``validation.*`` settings (key → value) and the
    system's parameters ((name, value) pairs, for :func:`~ptac_cosim.ssp.run.run_ssp`)."""
    from ..config.scenario import parse_override
    from ..core.errors import ParameterError
    from ..core.gains import check_finite

    settings_table, params = {}, []
    for item in overrides:
        name, value = parse_override(item) if isinstance(item, str) else tuple(item)
        if name.startswith("validation."):
            key = name.split(".", 1)[1]
            if key not in VALIDATION_KEYS:
                raise ParameterError(name, value, f"unknown validation setting (known: {', '.join(VALIDATION_KEYS)})")
            settings_table[key] = value
        else:
            params.append((name, value))
    for key, value in settings_table.items():
        if key == "band_signals":
            if not isinstance(value, list) or not value:
                raise ParameterError(f"validation.{key}", value, "must be a list of signal names")
            settings_table[key] = tuple(str(v) for v in value)
        elif not check_finite(f"validation.{key}", value) > 0:
            raise ParameterError(f"validation.{key}", value, "must be > 0")
    return settings_table, params


def _fmu_checks(system, label: str) -> list[Check]:
    """``validate_fmu`` of each of the system's FMUs (extracted to a temporary folder)."""
    from fmpy.validation import validate_fmu

    checks = []
    with tempfile.TemporaryDirectory(prefix="ptac_validate_") as tmp:
        for comp, fmu in system.extract(tmp).items():
            problems = validate_fmu(str(fmu))
            checks.append(Check(label, f"validate_fmu {comp}", not problems, "; ".join(problems) or "no problem"))
    return checks


def _timed(label: str, name: str, fn) -> Check:
    """The check ``name`` of ``fn()`` (passed, message), with the seconds it took."""
    start = _time.perf_counter()
    passed, message = fn()
    return Check(label, name, bool(passed), message, _time.perf_counter() - start)
