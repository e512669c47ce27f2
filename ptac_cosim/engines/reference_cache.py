"""The cache of reference trajectories: keyed by everything that determines one.

A finished :func:`~ptac_cosim.engines.reference.simulate_reference` trajectory is stored in
``<cache>/references/<key[:24]>.npz`` (``<cache>`` the law cache folder,
:func:`~ptac_cosim.synthesis.cache.default_cache_dir`: ``$PTAC_COSIM_CACHE`` or
``~/.cache/ptac-cosim/laws``), the key the SHA-256 of the canonical JSON of (:func:`key_payload`):

* the experiment's content — the plant (model and data, or the equations' hash and values), x(0),
  the controller spec's hash (which carries the synthesis version), every controller parameter,
  δ, the stop time and the checkpoints;
* the reference's options (tolerances, methods, output density) and its right-hand side
  (``c`` with the compiler's identity, or ``python``);
* the versions: this package's, numpy's, scipy's, python-control's, Python's, the machine, and
  a digest of the source files the trajectory is computed by (:data:`SOURCES`), so an edited
  plant, law wrapper or reference never reads an old entry.

An entry holds the structured array and a JSON record of the key, the statistics, the marks and
the schedule text. It is written to a temporary file and renamed into place. It is read only if
it loads, its key is the key asked for (a foreign entry under the same name — a truncated hash
clash, a file copied in — is not), and its data have the fields, types and time grid of a
reference of this experiment; anything else is computed again and the entry replaced. An entry
computed with more evaluations than the budget asked for is computed again too (and refused),
so the result never depends on what the cache holds. Remove the folder to clear it.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import logging
import os
import platform
import sys
import tempfile
import time
from importlib import metadata
from pathlib import Path

import numpy as np

from ..config.experiment import COMPARISON_TIMES, Experiment
from ..results.trajectory import Trajectory

__all__ = ["CACHE_VERSION", "SOURCES", "cache_dir", "key_payload", "entry_path", "load", "store"]

#: The entry format; part of every key.
CACHE_VERSION = "1"
#: The package's files (relative to it) a reference trajectory is computed by: the plants, the
#: laws' wrappers, gains and clock (``core/``), the reference and its right-hand sides, the C of
#: the compiled one, the plant generator.
SOURCES = (
    "core/*.py",
    "engines/reference.py",
    "engines/reference_rhs.py",
    "engines/reference_cache.py",
    "config/experiment.py",
    "fmus/native/c/ptac_ref.[ch]",
    "fmus/native/c/ptac_shared.h",
    "fmus/native/c/ptac_plant.[ch]",
    "fmus/native/c/ptac_law_api.h",
    "synthesis/plant_codegen.py",
)

_log = logging.getLogger(__name__)
_PACKAGE = Path(__file__).resolve().parents[1]


def cache_dir() -> Path:
    """``<law cache folder>/references``."""
    from ..synthesis.cache import default_cache_dir

    return default_cache_dir() / "references"


@functools.cache
def source_digest() -> str:
    """SHA-256 of the :data:`SOURCES` files (names and bytes), once per process."""
    h = hashlib.sha256()
    for pattern in SOURCES:
        for path in sorted(_PACKAGE.glob(pattern)):
            h.update(str(path.relative_to(_PACKAGE)).encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()


def _version(dist: str) -> str:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return "?"


def _plant(scn) -> dict:
    plant = scn.plant
    if scn.equations is not None:
        return {"equations": scn.equations.spec_hash(), "name": plant.name, "values": dict(plant.data)}
    return {"model": plant.name, "values": {f.name: getattr(plant, f.name) for f in dataclasses.fields(plant)}}


def _params(params) -> dict:
    out = {f.name: getattr(params, f.name) for f in dataclasses.fields(params) if f.init}
    out["rate"] = params.gain.rate  # the mode's default resolved
    return out


def key_payload(exp: Experiment, options: dict, rhs: str) -> dict:
    """Everything that determines a reference trajectory, as plain JSON data."""
    from ..config.version import __version__

    scn = exp.scenario
    if rhs == "c":
        from ..fmus.native.compilers import system_cc

        rhs_id = f"c|{system_cc().identity()}"
    else:
        rhs_id = rhs
    return {
        "cache_version": CACHE_VERSION,
        "plant": _plant(scn),
        "x0": [float(v) for v in scn.x0],
        "controller": {"form": scn.form, "spec_hash": scn.controller_spec().spec_hash()},
        "params": _params(scn.params),
        "delta": scn.delta,
        "stop_time": scn.stop_time,
        "checkpoints": [[label, t] for label, t in exp.checkpoints],
        "comparison_times": list(COMPARISON_TIMES),
        "options": dict(sorted(options.items())),
        "rhs": rhs_id,
        "versions": {
            "ptac-cosim": __version__,
            "sources": source_digest(),
            "numpy": _version("numpy"),
            "scipy": _version("scipy"),
            "control": _version("control"),
            "python": platform.python_version(),
            "machine": f"{sys.platform}-{platform.machine()}",
        },
    }


def _canonical(payload: dict) -> str:
    return json.dumps(payload, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=True)


def entry_path(payload: dict) -> Path:
    """Where the entry of a key lives."""
    digest = hashlib.sha256(_canonical(payload).encode("ascii")).hexdigest()
    return cache_dir() / f"{digest[:24]}.npz"


def _expected_names(exp: Experiment) -> tuple[str, ...]:
    n = exp.scenario.plant.n
    diag = {"normal": ("s",), "linear": ("v",)}.get(exp.scenario.form) or tuple(f"z{i + 1}" for i in range(n))
    return ("time", *(f"x{i + 1}" for i in range(n)), "u", *exp.estimate_names, *diag, "mu")


def load(exp: Experiment, options: dict, rhs: str, budget: int) -> Trajectory | None:
    """The cached trajectory of this experiment and these options, or None (missing, corrupt,
    foreign, or computed with more evaluations than ``budget``)."""
    payload = key_payload(exp, options, rhs)
    path = entry_path(payload)
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            record = json.loads(str(z["record"][()]))
            data = np.array(z["data"])
        problem = _check(record, data, payload, exp)
    except Exception as exc:  # noqa: BLE001 - a corrupt entry of any kind is computed again
        problem = f"unreadable ({type(exc).__name__}: {exc})"
    if problem:
        _log.warning("reference cache entry %s %s: computed again", path, problem)
        return None
    stats = dict(record["stats"])
    if int(stats.get("nfev", 0)) > budget:  # a cold run would be refused: so is this one
        return None
    stats.update(cache="read", cache_path=str(path), computed_wall_time=float(record["wall_time"]))
    return Trajectory(
        data=data,
        steps=max(len(data) - 1, 0),
        wall_time=0.0,
        schedule=str(record["schedule"]),
        marks={k: float(v) for k, v in record["marks"].items()},
        engine="reference",
        experiment=exp,
        stats=stats,
    )


def _check(record: dict, data: np.ndarray, payload: dict, exp: Experiment) -> str:
    """Why an entry is not this experiment's reference ("" when it is)."""
    if record.get("key") != json.loads(_canonical(payload)):
        return "holds another experiment"
    names = data.dtype.names or ()
    if names != _expected_names(exp) or any(data.dtype[k] != np.float64 for k in names):
        return f"has the fields {names}"
    t = data["time"] if len(data) else np.zeros(0)
    if len(t) < 2 or not np.all(np.isfinite(t)) or not np.all(np.diff(t) > 0) or t[0] != 0.0:
        return "has no valid time grid"
    if t[-1] != exp.scenario.stop_time:
        return f"ends at t = {t[-1]!r}, not at the stop time"
    if not isinstance(record.get("stats"), dict) or "nfev" not in record["stats"]:
        return "has no statistics"
    return ""


def store(exp: Experiment, options: dict, rhs: str, traj: Trajectory) -> Path:
    """Write a computed trajectory to the cache (atomically); returns the entry's path."""
    payload = key_payload(exp, options, rhs)
    path = entry_path(payload)
    stats = {k: v for k, v in traj.stats.items() if k not in ("cache", "cache_path")}
    record = {
        "key": payload,
        "stats": stats,
        "marks": traj.marks,
        "schedule": traj.schedule,
        "wall_time": traj.wall_time,
        "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.stem + ".", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as handle:
            np.savez(handle, data=traj.data, record=np.array(_canonical(record)))
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path
