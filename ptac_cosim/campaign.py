"""Campaigns: many co-simulations of one scenario — Monte-Carlo over x(0) and plant data, grids.

A campaign spec is a TOML file (shipped ones live in ``ptac_cosim/campaigns/``)::

    [campaign]
    scenario = "wing-rock"        # a shipped scenario or a .toml path (relative to the spec)
    samples = 1000                # Monte-Carlo samples (per grid point)
    seed = 1
    tol = 1e-6                    # the prescribed-time property: ‖x(T(1-δ))‖ <= tol·max(1, ‖x(0)‖)
    settle_tol = 1e-3             # settling time: ‖x(t)‖ <= settle_tol·max(1, ‖x(0)‖) from then on

    [set]                         # fixed overrides, for every run (as --set)
    "controller.params.b_lower" = 1.4

    [vary.x0]                     # a distribution per varied value
    kind = "uniform"
    low = [-10, -10]
    high = [10, 10]

    [vary."plant.params.theta1"]
    kind = "uniform"
    low = 0.8
    high = 1.2
    scale = true                  # the draw multiplies the base scenario's value

    [grid]                        # the cartesian product of these, times the samples
    "controller.params.T" = [0.5, 1.0]

Every key names a scenario value by its dotted path or a unique suffix of it, as ``--set``
does (:func:`ptac_cosim.scenario.load_scenario` applies them as overrides); the schedule is
the scenario's ``[cosim]`` table (``cosim.dtau``, ``cosim.h_max``, ``cosim.schedule``).
Distributions: ``uniform`` (``low``, ``high``), ``normal`` (``mean``, ``std``),
``loguniform`` (``low``, ``high`` > 0), ``ball`` (``center``, ``radius``: uniform in the Euclidean
ball); bounds are scalars or lists as long as the value.
Other ``[campaign]`` fields: ``name``, ``mode``, ``checkpoints`` (fractions of T, default
``[0.5, 0.9, 1 - 1e-6]``), ``metrics`` (a subset of :data:`METRICS`, default all),
``trajectories`` (also write each run's trajectory) and ``check_conditions``.

Runs are numbered i = g·samples + j (grid point g, sample j). The draws of sample j come from
``numpy.random.SeedSequence(seed, spawn_key=(j, crc32(key)))`` — one stream per sample and
quantity, the same at every grid point (common random numbers) — so a run's inputs depend on
(seed, i) only, and a local pool and a dask cluster give the same table.

Each finished run is appended to ``<out>/runs.csv`` at once (one row, flushed); ``--resume``
skips the runs already there. A run that fails (an exception, a Discard, non-finite values)
is a row with its status and error; a worker process that dies mid-run is replaced and its
run retried once (process pool: the pool is recreated and the runs in flight re-run one at a
time, which finds the one whose worker dies; dask: the scheduler re-runs a task of a lost
worker, ``allowed-failures = 1`` on a ``--scheduler local`` cluster). Fault injection for
tests: the environment variable ``PTAC_CAMPAIGN_KILL=3,7`` makes the worker running run 3 or
7 kill itself (SIGKILL) at that run's first attempt (``7*``: at every attempt).

The FMUs are built once, in the calling process, and extracted once into ``<out>/.fmus/``
(removed at the end); each worker process keeps one system per FMU pair and resets its
instances between runs (``fmi2Reset`` and the set-up again: 1–4 ms a run, against about 20 ms
for free + re-instantiate and 40–90 ms for extract + instantiate, ``benchmarks/campaign_reuse.py``).
With a remote dask cluster, the workers must see the FMU and ``--out`` directories (a shared
file system).

Metrics per run (norms are Euclidean, ‖x(0)‖ as recorded): ``xnorm_0``, ‖x‖ at the
checkpoints (``xnorm_0.5T`` ...) and at the end of the prescribed phase T(1 − δ)
(``xnorm_end``, at ``t_end``; a mode without T uses fractions of the stop time and ends
there), ``settling_time`` (log-interpolated between the recorded points, NaN if never
settled), ``max_u`` and ``u_0`` (|u| at the start), the final estimates, ``steps``,
``step_over_hint`` (the largest ratio of a step to the controller's recommended step
``h_next`` at its start: above 1, the schedule stepped past the sampled loop's stable step),
``wall_time``, ``status`` (``finished``, ``discarded``, ``failed`` — as the master reports —,
``non-finite``, ``error`` for an exception, e.g. a parameter a draw made invalid, ``killed``
for a run whose worker died twice), ``met``,
``attempts``, ``worker`` (its process id) and ``error``.
"""

from __future__ import annotations

import csv
import hashlib
import json
import math
import os
import shutil
import signal
import sys
import time
import tomllib
import warnings
import zlib
from collections import Counter, deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from itertools import product
from pathlib import Path
from typing import Any

import numpy as np

from .core.errors import ParameterError
from .fmu_build import DEFAULT_OUT
from .scenario import ScenarioError, _leaf_paths, load_scenario, read_source, shipped_names

__all__ = [
    "CampaignSpec",
    "CampaignResult",
    "Vary",
    "RunTask",
    "load_campaign",
    "campaign_from_dict",
    "campaign_names",
    "read_table",
    "run_campaign",
    "execute",
    "METRICS",
    "KILL_ENV",
]

#: Optional metric groups (``[campaign] metrics``); status, met, xnorm_0, xnorm_end and t_end are always there.
METRICS = ("checkpoints", "settling_time", "max_u", "estimates", "steps", "step_over_hint", "wall_time")
KINDS = {
    "uniform": ("low", "high"),
    "normal": ("mean", "std"),
    "loguniform": ("low", "high"),
    "ball": ("center", "radius"),  # uniform in the Euclidean ball ‖v − center‖ ≤ radius
}
CAMPAIGN_KEYS = {
    "name",
    "description",
    "scenario",
    "mode",
    "samples",
    "seed",
    "tol",
    "settle_tol",
    "checkpoints",
    "metrics",
    "trajectories",
    "check_conditions",
}
#: Fault injection for tests: run ids (comma-separated) whose worker kills itself at the first attempt
#: (``7*``: at every attempt).
KILL_ENV = "PTAC_CAMPAIGN_KILL"
TABLE = "runs.csv"
_INT_COLUMNS = {"run", "grid", "sample", "steps", "attempts", "worker"}
_STR_COLUMNS = {"status", "error"}


# ---------------------------------------------------------------------------------------------- spec
@dataclass(frozen=True)
class Vary:
    """One varied value: its key (as written), resolved path, distribution and parameters."""

    key: str
    path: tuple[str, ...]
    kind: str
    a: Any  # low | mean
    b: Any  # high | std
    scale: bool = False

    def draw(self, seed: int, sample: int, base: Any) -> float | list[float]:
        """Sample ``sample``'s value (``base`` is the base scenario's value: shape, and the factor's base)."""
        rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(sample, zlib.crc32(self.key.encode()))))
        shape = np.shape(base)
        if self.kind == "uniform":
            v = rng.uniform(self.a, self.b, size=shape)
        elif self.kind == "normal":
            v = rng.normal(self.a, self.b, size=shape)
        elif self.kind == "ball":
            d = rng.normal(size=shape or (1,))
            r = float(self.b) * rng.uniform() ** (1.0 / d.size)
            v = np.asarray(self.a, dtype=float) + r * d / np.linalg.norm(d)
            v = v if shape else v[0]
        else:
            v = np.exp(rng.uniform(np.log(self.a), np.log(self.b), size=shape))
        if self.scale:
            v = np.asarray(base, dtype=float) * v
        return [float(x) for x in v] if shape else float(v)


@dataclass(frozen=True)
class CampaignSpec:
    """A campaign, validated (see the module docstring for the TOML layout).

    Attributes
    ----------
    name, scenario : str
        The campaign's name and its base scenario (a shipped name or a resolved path).
    mode : str or None
    samples, seed : int
    tol, settle_tol : float
    checkpoints : tuple of float
        Fractions of T at which ‖x‖ is recorded (T(1 − δ) always is).
    metrics : tuple of str
    fixed : tuple of (key, value)
        The ``[set]`` overrides.
    vary : tuple of Vary
    grid : tuple of (key, values)
    trajectories, check_conditions : bool
    data : dict
        The TOML tree, for records (its hash tells a resumed campaign it is the same).
    """

    name: str
    scenario: str
    mode: str | None = None
    samples: int = 1
    seed: int = 0
    tol: float = 1e-6
    settle_tol: float = 1e-3
    checkpoints: tuple[float, ...] = (0.5, 0.9, 1 - 1e-6)
    metrics: tuple[str, ...] = METRICS
    fixed: tuple = ()
    vary: tuple[Vary, ...] = ()
    grid: tuple = ()
    trajectories: bool = False
    check_conditions: bool = True
    data: dict = field(default_factory=dict, repr=False)

    @property
    def grid_points(self) -> list[tuple]:
        """Every grid point, as a tuple of (key, value) pairs (one empty point without a grid)."""
        return [
            tuple(zip([k for k, _ in self.grid], combo, strict=True)) for combo in product(*(v for _, v in self.grid))
        ]

    @property
    def n_runs(self) -> int:
        return self.samples * len(self.grid_points)

    def spec_hash(self) -> str:
        """Hash of what determines the runs (not ``trajectories``, nor the name)."""
        tree = json.loads(json.dumps(self.data, sort_keys=True, default=str))
        tree.get("campaign", {}).pop("trajectories", None)
        tree.get("campaign", {}).pop("name", None)
        tree["campaign"] = {**tree.get("campaign", {}), "scenario": self.scenario}
        return hashlib.sha256(json.dumps(tree, sort_keys=True).encode()).hexdigest()[:16]


def campaign_names() -> list[str]:
    """Names of the campaigns shipped with the package."""
    return shipped_names("ptac_cosim.campaigns")


def _walk(tree: dict, prefix: str, *, stop: Callable[[Any], bool]) -> Iterator[tuple[str, Any]]:
    """(dotted key, leaf) pairs of a nested table; a leaf is where ``stop`` says so."""
    for key, value in tree.items():
        path = f"{prefix}.{key}" if prefix else key
        if isinstance(value, dict) and not stop(value):
            yield from _walk(value, path, stop=stop)
        else:
            yield path, value


def _resolve(tree: dict, key: str, where: str) -> tuple[str, ...]:
    """The full path of a scenario value named by dotted path or unique suffix (as ``--set``)."""
    parts = tuple(key.split("."))
    leaves = _leaf_paths(tree)
    matches = [p for p in leaves if p[-len(parts) :] == parts]
    if len(matches) == 1:
        return matches[0]
    if matches:
        raise ScenarioError(f"{where}: {key!r} is ambiguous, matches {', '.join('.'.join(p) for p in matches)}")
    node = tree
    for part in parts[:-1]:
        node = node.get(part) if isinstance(node, dict) else None
    if len(parts) > 1 and isinstance(node, dict):  # a value the file leaves at its default
        return parts
    raise ScenarioError(f"{where}: {key!r}: no such scenario value (known: {', '.join('.'.join(p) for p in leaves)})")


def _base_value(scn, path: tuple[str, ...], where: str) -> Any:
    node: Any = scn.data
    for part in path:
        node = node.get(part) if isinstance(node, dict) else None
    if node is None and path[:2] == ("plant", "params") and len(path) == 3:
        node = getattr(scn.plant, path[2], None)
    if node is None:
        raise ScenarioError(f"{where}: {'.'.join(path)} has no value in the base scenario to vary")
    if isinstance(node, bool) or not (
        isinstance(node, int | float)
        or (isinstance(node, list) and node and all(isinstance(v, int | float) for v in node))
    ):
        raise ParameterError(where, node, "only a number or a list of numbers can be drawn from a distribution")
    return node


def _number(where: str, value: Any, *, positive: bool = False, integer: bool = False) -> Any:
    ok = isinstance(value, int) if integer else isinstance(value, int | float)
    if isinstance(value, bool) or not ok or (not integer and not math.isfinite(value)):
        raise ParameterError(where, value, "must be an integer" if integer else "must be a finite number")
    if positive and not value > 0:
        raise ParameterError(where, value, "must be > 0")
    return value


def _vary(key: str, table: Any, base_scn, seen: dict) -> Vary:
    where = f"vary.{key}"
    if not isinstance(table, dict) or "kind" not in table:
        raise ScenarioError(f"{where}: expected a table with kind = {' | '.join(KINDS)} (and its parameters)")
    kind = table["kind"]
    if kind not in KINDS:
        raise ParameterError(f"{where}.kind", kind, f"unknown distribution; must be one of {', '.join(KINDS)}")
    unknown = sorted(set(table) - {"kind", "scale", *KINDS[kind]})
    if unknown:
        raise ScenarioError(
            f"{where}: unknown field {unknown[0]!r} for kind {kind!r} (fields: {', '.join(KINDS[kind])}, scale)"
        )
    path = _resolve(base_scn.data, key, where)
    base = _base_value(base_scn, path, where)
    shape = np.shape(base)
    values = []
    for name in KINDS[kind]:
        if name not in table:
            raise ScenarioError(f"{where}: kind {kind!r} needs {name}")
        v = table[name]
        items = v if isinstance(v, list) else [v]
        for x in items:
            _number(f"{where}.{name}", x)
        if isinstance(v, list) and np.shape(v) != shape:
            raise ParameterError(
                f"{where}.{name}", v, f"must be a number or a list of {shape[0] if shape else 1} (the value's length)"
            )
        values.append(v)
    a, b = (np.asarray(v, dtype=float) for v in values)
    if kind == "ball" and not (b.ndim == 0 and b >= 0):
        raise ParameterError(f"{where}.radius", values[1], "must be a number >= 0")
    if kind in ("uniform", "loguniform") and not np.all(a <= b):
        raise ParameterError(f"{where}.low", values[0], f"must be <= high = {values[1]!r}")
    if kind == "normal" and not np.all(b >= 0):
        raise ParameterError(f"{where}.std", values[1], "must be >= 0")
    if kind == "loguniform" and not np.all(a > 0):
        raise ParameterError(f"{where}.low", values[0], "must be > 0 (loguniform)")
    scale = table.get("scale", False)
    if not isinstance(scale, bool):
        raise ParameterError(f"{where}.scale", scale, "must be true or false")
    if path in seen:
        raise ScenarioError(f"{where}: {'.'.join(path)} is already set by {seen[path]}")
    seen[path] = where
    return Vary(key=key, path=path, kind=kind, a=values[0], b=values[1], scale=scale)


def _scenario_ref(value: Any, origin: Path | None) -> str:
    if not isinstance(value, str) or not value:
        raise ParameterError("campaign.scenario", value, "must be a shipped scenario name or a path to a .toml")
    path = Path(value)
    if path.suffix != ".toml" and os.sep not in value:
        return value  # a shipped scenario's name
    near = origin.parent / path if origin is not None and not path.is_absolute() else path
    found = near if near.exists() else path
    return str(found.resolve()) if found.exists() else value  # absolute: the workers may run elsewhere


def campaign_from_dict(tree: dict, *, origin: Path | None = None, name: str | None = None) -> CampaignSpec:
    """Validate a campaign tree (the TOML's); see :func:`load_campaign`."""
    unknown = sorted(set(tree) - {"campaign", "set", "vary", "grid"})
    if unknown:
        raise ScenarioError(f"campaign spec: unknown table [{unknown[0]}] (tables: campaign, set, vary, grid)")
    camp = tree.get("campaign")
    if not isinstance(camp, dict):
        raise ScenarioError("campaign spec: missing table [campaign] (with at least scenario = ...)")
    bad = sorted(set(camp) - CAMPAIGN_KEYS)
    if bad:
        raise ScenarioError(f"campaign.{bad[0]}: unknown field (fields: {', '.join(sorted(CAMPAIGN_KEYS))})")
    if "scenario" not in camp:
        raise ScenarioError("campaign.scenario: missing (a shipped scenario name or a path to a .toml)")
    scenario = _scenario_ref(camp["scenario"], origin)
    mode = camp.get("mode")
    samples = _number("campaign.samples", camp.get("samples", 1), integer=True)
    if samples < 1:
        raise ParameterError("campaign.samples", samples, "must be an integer >= 1")
    seed = _number("campaign.seed", camp.get("seed", 0), integer=True)
    if seed < 0:
        raise ParameterError("campaign.seed", seed, "must be an integer >= 0")
    tol = _number("campaign.tol", camp.get("tol", 1e-6), positive=True)
    settle_tol = _number("campaign.settle_tol", camp.get("settle_tol", 1e-3), positive=True)
    checkpoints = camp.get("checkpoints", [0.5, 0.9, 1 - 1e-6])
    if not isinstance(checkpoints, list) or not all(
        isinstance(c, int | float) and not isinstance(c, bool) and 0 < c < 1 for c in checkpoints
    ):
        raise ParameterError("campaign.checkpoints", checkpoints, "must be a list of fractions of T in (0, 1)")
    metrics = camp.get("metrics", list(METRICS))
    if not isinstance(metrics, list) or any(m not in METRICS for m in metrics):
        raise ParameterError("campaign.metrics", metrics, f"must be a list of: {', '.join(METRICS)}")
    for key in ("trajectories", "check_conditions"):
        if not isinstance(camp.get(key, False), bool):
            raise ParameterError(f"campaign.{key}", camp[key], "must be true or false")
    fixed = tuple(_walk(tree.get("set", {}), "", stop=lambda _: False))
    base = load_scenario(scenario, mode=mode, overrides=list(fixed), check_conditions=False)
    seen: dict[tuple[str, ...], str] = {}
    for key, _ in fixed:
        seen[_resolve(base.data, key, f"set.{key}")] = f"set.{key}"
    vary = tuple(_vary(k, t, base, seen) for k, t in _walk(tree.get("vary", {}), "", stop=lambda t: "kind" in t))
    grid = []
    for key, values in _walk(tree.get("grid", {}), "", stop=lambda _: False):
        if not isinstance(values, list) or not values:
            raise ParameterError(f"grid.{key}", values, "must be a non-empty list of values")
        path = _resolve(base.data, key, f"grid.{key}")
        if path in seen:
            raise ScenarioError(f"grid.{key}: {'.'.join(path)} is already set by {seen[path]}")
        seen[path] = f"grid.{key}"
        grid.append((key, tuple(values)))
    return CampaignSpec(
        name=str(camp.get("name", name or "campaign")),
        scenario=scenario,
        mode=mode,
        samples=samples,
        seed=seed,
        tol=float(tol),
        settle_tol=float(settle_tol),
        checkpoints=tuple(float(c) for c in checkpoints),
        metrics=tuple(m for m in METRICS if m in metrics),
        fixed=fixed,
        vary=vary,
        grid=tuple(grid),
        trajectories=bool(camp.get("trajectories", False)),
        check_conditions=bool(camp.get("check_conditions", True)),
        data=tree,
    )


def load_campaign(name_or_path: str | Path) -> CampaignSpec:
    """Read and validate a campaign spec: a shipped campaign's name or a TOML path.

    Raises
    ------
    ScenarioError
        Unknown campaign, bad TOML, an unknown table, field or distribution, a path that
        names no scenario value (or several).
    ParameterError
        A value that breaks a rule (``samples`` < 1, ``low`` > ``high``, ...), naming it.
    """
    text, origin = read_source(
        name_or_path, package="ptac_cosim.campaigns", kind="campaign", file_label="campaign spec"
    )
    try:
        tree = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"campaign spec {name_or_path}: invalid TOML: {exc}") from None
    return campaign_from_dict(tree, origin=origin, name=Path(name_or_path).stem)


# ---------------------------------------------------------------------------------------------- runs
@dataclass(frozen=True)
class RunTask:
    """Everything a worker needs for one run (picklable; the inputs depend on (seed, run) only)."""

    run: int
    grid: int
    sample: int
    scenario: str
    mode: str | None
    overrides: tuple
    inputs: tuple  # (column, value) pairs of the row
    fmus: tuple[str, str]  # controller, plant .fmu
    unzip: tuple[str, str]  # their extracted copies
    fmu_key: tuple
    tol: float
    settle_tol: float
    checkpoints: tuple[float, ...]
    metrics: tuple[str, ...]
    estimates: tuple[str, ...]
    check_conditions: bool = True
    trajectory: str | None = None
    attempts_file: str | None = None
    kill: str = ""  # fault injection (tests): "first" | "always" — this run's worker kills itself


def _columns(spec: CampaignSpec, inputs: list[str], estimates: list[str]) -> list[str]:
    cols = ["run", "grid", "sample", *inputs, "status", "met", "xnorm_0"]
    if "checkpoints" in spec.metrics:
        cols += [f"xnorm_{c:g}T" for c in spec.checkpoints]
    cols += ["xnorm_end", "t_end"]
    cols += [m for m in ("settling_time", "max_u") if m in spec.metrics]
    cols += ["u_0"] if "max_u" in spec.metrics else []
    cols += estimates if "estimates" in spec.metrics else []
    cols += [m for m in ("steps", "step_over_hint", "wall_time") if m in spec.metrics]
    return [*cols, "attempts", "worker", "error"]


def _input_items(key: str, value: Any) -> list[tuple[str, Any]]:
    if isinstance(value, list):
        return [(f"{key}[{i + 1}]", v) for i, v in enumerate(value)]
    return [(key, value)]


def _step_over_hint(d: np.ndarray, t_end: float) -> float:
    """max h_k / h_next(t_k) over the steps that start before t_end (NaN without an ``h_next``).

    Above 1: the schedule took a step longer than the controller's stable-step recommendation
    (:func:`~ptac_cosim.core.stepping.recommended_step`) at that point.
    """
    names = d.dtype.names or ()
    if "h" not in names or "h_next" not in names:
        return math.nan
    h, hint = d["h"], d["h_next"]
    keep = (d["time"] < t_end) & (h > 0) & (hint > 0) & np.isfinite(h) & np.isfinite(hint)
    return float(np.max(h[keep] / hint[keep])) if keep.any() else math.nan


def _metrics(result, task: RunTask) -> dict:
    """The row's metrics of one co-simulation result (see the module docstring)."""
    scn, c, d = result.scenario, result.cosim, result.data
    names = result.state_names()
    t = d["time"]
    norm = np.linalg.norm(np.column_stack([d[n] for n in names]), axis=1) if len(d) else np.zeros(0)
    x0 = float(norm[0]) if len(d) else float(np.linalg.norm(scn.x0))
    if scn.is_prescribed:
        horizon = scn.params.T
        t_end = float(c.marks.get("end_of_prescribed_phase", horizon * (1 - scn.delta)))
    else:
        horizon = t_end = scn.stop_time

    def at(tc: float) -> float:
        if not len(d) or t[-1] < tc:
            return math.nan
        return float(norm[np.flatnonzero(t <= tc)[-1]])

    row: dict[str, Any] = {"status": c.status, "xnorm_0": x0, "xnorm_end": at(t_end), "t_end": t_end}
    for frac in task.checkpoints:
        row[f"xnorm_{frac:g}T"] = at(frac * horizon)
    u = d["u"] if "u" in d.dtype.names else np.zeros(len(d))
    row["max_u"] = float(np.max(np.abs(u))) if len(d) else math.nan
    row["u_0"] = float(abs(u[0])) if len(d) else math.nan
    if c.ok and not (math.isfinite(row["xnorm_end"]) and math.isfinite(row["max_u"])):
        row["status"] = "non-finite"
    row["settling_time"] = math.nan
    thr = task.settle_tol * max(1.0, x0)
    if row["status"] == "finished" and row["xnorm_end"] <= thr:
        k_end = int(np.flatnonzero(t <= t_end)[-1])
        above = np.flatnonzero(norm[: k_end + 1] > thr)
        if not above.size:
            row["settling_time"] = 0.0
        else:
            k = int(above[-1])
            n0, n1 = norm[k], norm[k + 1]
            frac = 1.0 if n1 <= 0 else math.log(n0 / thr) / math.log(n0 / n1)
            row["settling_time"] = float(t[k] + frac * (t[k + 1] - t[k]))
    for name in task.estimates:
        row[name] = float(d[name][-1]) if len(d) and name in d.dtype.names else math.nan
    row["steps"] = c.steps
    row["step_over_hint"] = _step_over_hint(d, t_end)
    row["met"] = row["status"] == "finished" and row["xnorm_end"] <= task.tol * max(1.0, x0)
    row["error"] = str(c.failure) if c.failure is not None else ""
    if row["status"] == "non-finite":
        row["error"] = "non-finite ‖x(T(1-δ))‖ or max|u| in the recorded trajectory"
    return row


#: Worker-side cache: one system per FMU pair (and extracted copies), its instances reset between runs.
_SYSTEMS: dict[tuple, Any] = {}
_MAX_SYSTEMS = 4


def _system(task: RunTask):
    from .cosim import CONTROLLER, PLANT, fmu_system

    system = _SYSTEMS.get(task.fmu_key)
    if system is None:
        for key in [k for k in _SYSTEMS if not all(Path(p).is_dir() for p in k[-1])]:
            _SYSTEMS.pop(key).close()  # a finished campaign's copies are gone
        while len(_SYSTEMS) >= _MAX_SYSTEMS:
            _SYSTEMS.pop(next(iter(_SYSTEMS))).close()
        system = fmu_system(*task.fmus).keep_instances(
            "reset", unzip_dirs=dict(zip((CONTROLLER, PLANT), task.unzip, strict=True))
        )
        _SYSTEMS[task.fmu_key] = system
    return system


def _count_attempt(task: RunTask) -> int:
    if task.attempts_file is None:
        return 1
    try:
        with open(task.attempts_file, "a") as f:
            f.write("x")
            f.flush()
        return os.path.getsize(task.attempts_file)
    except OSError:
        return 1


def execute(task: RunTask) -> dict:
    """Run one campaign run in this process and return its row (never raises for a failed run)."""
    from . import cosim

    start = time.perf_counter()
    attempt = _count_attempt(task)
    if task.kill == "always" or (task.kill == "first" and attempt <= 1):  # fault injection (tests)
        os.kill(os.getpid(), getattr(signal, "SIGKILL", signal.SIGTERM))
    row: dict[str, Any] = {"run": task.run, "grid": task.grid, "sample": task.sample, **dict(task.inputs)}
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # overflow in a diverging run: its status says it
            scn = load_scenario(
                task.scenario, mode=task.mode, overrides=list(task.overrides), check_conditions=task.check_conditions
            )
            result = cosim.run(scn, system=_system(task))
        row.update(_metrics(result, task))
        if task.trajectory is not None:
            result.to_csv(task.trajectory)
    except Exception as exc:  # noqa: BLE001 - a failed run is a row, never the end of the campaign
        row.update(status="error", met=False, error=f"{type(exc).__name__}: {exc}")
    row.update(wall_time=time.perf_counter() - start, attempts=attempt, worker=os.getpid())
    return row


def _worker_init() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle


# ---------------------------------------------------------------------------------------------- executors
class _PoolBackend:
    """A local process pool (forkserver where there is one, else spawn: never fork a process with FMUs)."""

    breaks = True

    def __init__(self, workers: int) -> None:
        import multiprocessing as mp

        self.workers = workers
        methods = mp.get_all_start_methods()
        self._ctx = mp.get_context("forkserver" if "forkserver" in methods else "spawn")
        if "forkserver" in methods:
            self._ctx.set_forkserver_preload(["ptac_cosim.campaign", "ptac_cosim.cosim"])
        self._pool = None
        self.start()

    def describe(self) -> str:
        return f"a local process pool of {self.workers} worker{'s' * (self.workers != 1)}"

    def start(self) -> None:
        from concurrent.futures import ProcessPoolExecutor

        self._pool = ProcessPoolExecutor(max_workers=self.workers, mp_context=self._ctx, initializer=_worker_init)

    def submit(self, task: RunTask):
        return self._pool.submit(execute, task)

    def wait(self, futures) -> set:
        from concurrent.futures import FIRST_COMPLETED, wait

        return wait(futures, return_when=FIRST_COMPLETED).done

    @staticmethod
    def is_break(exc: BaseException) -> bool:
        from concurrent.futures.process import BrokenProcessPool

        return isinstance(exc, BrokenProcessPool)

    def restart(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)
        self.start()

    def stop(self, futures) -> None:
        """Interrupted: cancel what has not started, let the running runs finish."""
        self._pool.shutdown(wait=True, cancel_futures=True)

    def close(self) -> None:
        self._pool.shutdown(wait=True)


class _DaskBackend:
    """dask.distributed: a scheduler's address, or ``local`` for a LocalCluster of this machine."""

    breaks = False

    def __init__(self, scheduler: str, workers: int, timeout: float) -> None:
        try:
            import dask
            from dask.distributed import Client, LocalCluster
        except ImportError:
            raise ParameterError(
                "--scheduler", scheduler, "needs dask.distributed: pip install 'ptac-cosim[dask]'"
            ) from None
        import logging

        self.cluster = None
        if scheduler == "local":
            with dask.config.set({"distributed.scheduler.allowed-failures": 1}):
                self.cluster = LocalCluster(
                    n_workers=workers,
                    threads_per_worker=1,
                    processes=True,
                    dashboard_address=None,
                    silence_logs=logging.CRITICAL,
                )
            self.client = Client(self.cluster)
        else:
            try:
                self.client = Client(scheduler, timeout=timeout)
            except Exception as exc:  # noqa: BLE001 - unreachable, refused, malformed address
                raise ParameterError("--scheduler", scheduler, f"no dask scheduler reachable there ({exc})") from None
        self.address = scheduler
        self.workers = sum(self.client.nthreads().values()) or 1

    def describe(self) -> str:
        where = "a dask LocalCluster" if self.cluster is not None else f"the dask scheduler {self.address}"
        return f"{where} of {self.workers} worker thread{'s' * (self.workers != 1)}"

    def submit(self, task: RunTask):
        return self.client.submit(execute, task, pure=False, retries=1)

    def wait(self, futures) -> set:
        from dask.distributed import wait

        return set(wait(list(futures), return_when="FIRST_COMPLETED").done)

    @staticmethod
    def is_break(exc: BaseException) -> bool:
        return False

    def stop(self, futures) -> None:
        self.client.cancel(list(futures))

    def close(self) -> None:
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()


def _lost_row(task: RunTask, status: str, error: str) -> dict:
    row = {"run": task.run, "grid": task.grid, "sample": task.sample, **dict(task.inputs)}
    return {**row, "status": status, "met": False, "error": error}


def _drive(backend, tasks: deque, on_row: Callable[[dict], None]) -> None:
    """Submit the tasks (a window of 2 per worker), collect rows as runs finish.

    A broken process pool (a worker died) is recreated and the runs that were in flight are
    re-run one at a time: the one whose worker dies again is the culprit, given up as
    ``killed`` (each run is retried once); the others finish.
    """
    window = 2 * backend.workers
    inflight: dict = {}
    suspects: deque = deque()
    isolating = False

    def submit(queue: deque) -> bool:
        task = queue.popleft()
        try:
            inflight[backend.submit(task)] = task
            return True
        except Exception as exc:  # a pool that broke since the last wait: its futures tell the rest
            if not backend.is_break(exc):
                raise
            queue.appendleft(task)
            if not inflight:  # a worker died idle: nothing in flight will report it
                backend.restart()
            return False

    try:
        while tasks or inflight or suspects:
            if isolating and not inflight:
                if suspects:
                    submit(suspects)
                else:
                    isolating = False
            if not isolating:
                while tasks and len(inflight) < window and submit(tasks):
                    pass
            if not inflight:
                continue
            broken: list[RunTask] = []
            for fut in backend.wait(inflight):
                task = inflight.pop(fut)
                try:
                    row = fut.result()
                except Exception as exc:  # noqa: BLE001 - a lost run is a row
                    if backend.is_break(exc):
                        broken.append(task)
                        continue
                    status = "killed" if type(exc).__name__ == "KilledWorker" else "error"
                    row = _lost_row(task, status, f"{type(exc).__name__}: {exc}")
                on_row(row)
            if not broken:
                continue
            backend.restart()  # waits for the old pool: every future in flight is settled now
            for fut, task in list(inflight.items()):  # the whole pool is gone: every run in flight with it
                inflight.pop(fut)
                if not fut.cancelled() and fut.exception() is None:
                    on_row(fut.result())
                else:
                    broken.append(task)
            if isolating:  # it ran alone: its worker died twice
                culprit = broken[0]
                on_row(_lost_row(culprit, "killed", "the worker process died running it, twice (BrokenProcessPool)"))
                suspects.extend(broken[1:])
            else:
                isolating = True
                suspects.extend(sorted(broken, key=lambda t: t.run))
    except KeyboardInterrupt:
        backend.stop(inflight)
        for fut in inflight:  # what finished while stopping is kept
            if fut.done() and not fut.cancelled() and fut.exception() is None:
                on_row(fut.result())
        raise


# ---------------------------------------------------------------------------------------------- table
def _parse(column: str, text: str) -> Any:
    if column in _STR_COLUMNS:
        return text
    if column == "met":
        return text == "True"
    if column in _INT_COLUMNS:
        return int(text) if text else -1
    try:
        return float(text) if text else math.nan
    except ValueError:
        return text


class _RunTable:
    """``<out>/runs.csv``: the header once, one row per finished run, flushed as it comes."""

    def __init__(self, path: Path, columns: list[str], *, resume: bool) -> None:
        self.path, self.columns = path, columns
        self.done: set[int] = set()
        if path.is_file() and len(path.read_text().splitlines()) > 1:
            if not resume:
                raise ScenarioError(f"{path} exists: pass --resume to continue that campaign, or choose another --out")
            text = path.read_text()
            if not text.endswith("\n"):  # a row cut short by a kill: drop it, that run runs again
                text = text[: text.rfind("\n") + 1]
                path.write_text(text)
            reader = csv.reader(text.splitlines())
            header = next(reader, [])
            if header != columns:
                raise ScenarioError(
                    f"--resume: {path} has other columns than this campaign spec writes; use another --out"
                )
            for rec in reader:
                if len(rec) == len(columns):
                    self.done.add(int(rec[0]))
            self._file = path.open("a", newline="")
        else:
            self._file = path.open("w", newline="")
            csv.writer(self._file).writerow(columns)
            self._file.flush()
        self._writer = csv.writer(self._file)

    def append(self, row: dict) -> None:
        self._writer.writerow(["" if row.get(c) is None else row.get(c) for c in self.columns])
        self._file.flush()
        self.done.add(int(row["run"]))

    def close(self) -> None:
        self._file.close()


def read_table(path: str | Path) -> list[dict]:
    """The rows of a ``runs.csv``, typed (ints, floats, ``met`` as bool), sorted by run."""
    with Path(path).open(newline="") as f:
        reader = csv.DictReader(f)
        rows = [{k: _parse(k, v) for k, v in rec.items()} for rec in reader if None not in (*rec, *rec.values())]
    return sorted(rows, key=lambda r: r["run"])


# ---------------------------------------------------------------------------------------------- progress
class _Progress:
    """``campaign NAME [#####    ] 412/1000 runs  3.10 runs/s  ETA 3m10s  12 not met`` on stderr."""

    def __init__(self, label: str, total: int, done: int, *, enabled: bool, stream=None) -> None:
        self.label, self.total, self.done = label, total, done
        self.stream = stream or sys.stderr
        self.enabled = enabled and total > done
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.start = self.last = time.perf_counter()
        self.new = self.bad = 0

    def update(self, row: dict) -> None:
        self.new += 1
        self.done += 1
        self.bad += not row.get("met", False)
        now = time.perf_counter()
        final = self.done >= self.total
        if not self.enabled or (not final and now - self.last < (0.2 if self.tty else 10.0)):
            return
        self.last = now
        rate = self.new / max(now - self.start, 1e-9)
        eta = (self.total - self.done) / rate if rate > 0 else math.inf
        bar = "#" * int(30 * self.done / self.total)
        line = (
            f"campaign {self.label} [{bar:<30}] {self.done}/{self.total} runs  {rate:.2f} runs/s  "
            f"ETA {_duration(eta)}  {self.bad} not met"
        )
        self.stream.write(f"\r{line}" if self.tty else f"{line}\n")
        self.stream.flush()

    def close(self) -> None:
        if self.enabled and self.tty and self.new:
            self.stream.write("\n")
            self.stream.flush()


def _duration(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "?"
    m, s = divmod(int(round(seconds)), 60)
    return f"{m}m{s:02d}s" if m else f"{s}s"


# ---------------------------------------------------------------------------------------------- result
@dataclass
class CampaignResult:
    """A campaign's table (every run in ``runs.csv``, this session's and earlier ones).

    Attributes
    ----------
    spec : CampaignSpec
    out : Path
    rows : list of dict
        One per run, sorted by run id, typed as :func:`read_table` reads them.
    executed : int
        Runs executed by this call (the others were in ``runs.csv`` already).
    wall_time : float
        Seconds this call took (building and starting workers included).
    backend : str
        Where the runs ran.
    """

    spec: CampaignSpec
    out: Path
    rows: list[dict]
    executed: int
    wall_time: float
    backend: str

    @property
    def rate(self) -> float:
        """Runs per second in this call."""
        return self.executed / self.wall_time if self.wall_time > 0 else math.nan

    def column(self, name: str) -> np.ndarray:
        return np.array([r.get(name, math.nan) for r in self.rows])

    def not_met(self) -> list[dict]:
        """The runs that did not meet the prescribed-time property (failed runs included)."""
        return [r for r in self.rows if not r.get("met")]

    def verdict(self) -> str:
        """``all N runs met ...`` or the list of the runs that did not."""
        rule = f"‖x(T(1−δ))‖ ≤ tol·max(1,‖x(0)‖), tol = {self.spec.tol:g}"
        bad, n = self.not_met(), len(self.rows)
        if not bad:
            return f"all {n} runs met the prescribed-time property ({rule})"
        lines = [f"{len(bad)} of {n} runs did not meet the prescribed-time property ({rule}):"]
        for r in bad:
            why = (
                f"‖x(T(1−δ))‖ = {r['xnorm_end']:.3e}, ‖x(0)‖ = {r['xnorm_0']:.3g}"
                if r["status"] == "finished"
                else f"{r['status']}: {r.get('error', '')}"
            )
            soh = r.get("step_over_hint", math.nan)
            if isinstance(soh, float) and math.isfinite(soh):
                why += f" (largest step/h_next {soh:.3g})"
            lines.append(f"  run {r['run']}: {why}")
        return "\n".join(lines)

    def summary(self, *, max_listed: int = 20) -> str:
        """The summary table and the verdict (at most ``max_listed`` runs listed)."""
        s, rows = self.spec, self.rows
        fin = [r for r in rows if r["status"] == "finished"]
        counts = Counter(r["status"] for r in rows)
        lines = [
            f"campaign {s.name}: {len(rows)} of {s.n_runs} runs in {self.out / TABLE} "
            f"(scenario {s.scenario}, {s.samples} samples x {len(s.grid_points)} grid points, seed {s.seed})",
            f"  this call: {self.executed} runs in {self.wall_time:.1f} s ({self.rate:.2f} runs/s) on {self.backend}",
            "  status: " + ", ".join(f"{k} {v}" for k, v in sorted(counts.items())),
            f"  prescribed-time property met: {sum(bool(r['met']) for r in rows)} of {len(rows)}",
        ]
        st = np.array([r.get("settling_time", math.nan) for r in fin], dtype=float)
        st = st[np.isfinite(st)]
        if st.size:
            lines.append(
                f"  settling time to {s.settle_tol:g}·max(1,‖x(0)‖) [s] ({st.size} runs): min {st.min():.4g}  "
                f"median {np.median(st):.4g}  mean {st.mean():.4g}  p95 {np.percentile(st, 95):.4g}  max {st.max():.4g}"
            )
        if fin:
            ratio = [(r["xnorm_end"] / r["xnorm_0"] if r["xnorm_0"] > 0 else math.inf, r["run"]) for r in fin]
            worst = max(ratio)
            lines.append(
                f"  ‖x(T(1−δ))‖/‖x(0)‖ (finished runs): worst {worst[0]:.3e} (run {worst[1]}), "
                f"median {np.median([v for v, _ in ratio]):.3e}"
            )
            if "max_u" in s.metrics:
                mu = np.array([r["max_u"] for r in fin])
                lines.append(
                    f"  max|u| (finished runs): median {np.median(mu):.4g}  p95 {np.percentile(mu, 95):.4g}  "
                    f"max {mu.max():.4g} (run {fin[int(np.argmax(mu))]['run']})"
                )
            if "steps" in s.metrics and "wall_time" in s.metrics:
                lines.append(
                    f"  steps (finished runs): median {np.median([r['steps'] for r in fin]):.0f}; wall time per run: "
                    f"mean {np.mean([r['wall_time'] for r in rows]):.3f} s"
                )
        if len(s.grid_points) > 1:
            lines.append("  by grid point:")
            for g, point in enumerate(s.grid_points):
                mine = [r for r in rows if r["grid"] == g]
                sg = [r["settling_time"] for r in mine if math.isfinite(r.get("settling_time", math.nan))]
                desc = ", ".join(f"{k} = {v}" for k, v in point)
                med = f"{np.median(sg):.4g} s" if sg else "-"
                met = sum(bool(r["met"]) for r in mine)
                lines.append(f"    {desc}: {met} of {len(mine)} met, median settling {med}")
        verdict = self.verdict().splitlines()
        lines += verdict[: max_listed + 1]
        if len(verdict) > max_listed + 1:
            lines.append(f"  ... and {len(verdict) - max_listed - 1} more (met = False in {self.out / TABLE})")
        return "\n".join(lines)

    def plot(self, path: str | Path | None = None) -> Path:
        """Histogram of settling times, ‖x(T(1−δ))‖ vs ‖x(0)‖ (log axes), max|u| distribution."""
        from .plotting import _plt

        plt = _plt()
        path = Path(path) if path is not None else self.out / "summary.png"
        fin = [r for r in self.rows if r["status"] == "finished"]
        fig, axes = plt.subplots(1, 3, figsize=(15, 4.5))
        st = np.array([r.get("settling_time", math.nan) for r in fin], dtype=float)
        st = st[np.isfinite(st)]
        ax = axes[0]
        if st.size:
            ax.hist(st, bins=min(40, max(5, st.size // 5)), color="C0")
        if self.spec.data.get("grid") is None and fin:
            ax.axvline(fin[0]["t_end"], color="0.4", ls="--", lw=0.8, label="T(1−δ)")
            ax.legend()
        ax.set(xlabel="settling time [s]", ylabel="runs", title=f"settling to {self.spec.settle_tol:g}·max(1,‖x(0)‖)")
        ax = axes[1]
        x0 = np.array([r["xnorm_0"] for r in fin])
        xe = np.maximum(np.array([r["xnorm_end"] for r in fin]), 1e-300)
        met = np.array([bool(r["met"]) for r in fin], dtype=bool)
        if fin:
            ax.loglog(x0[met], xe[met], ".", ms=3, color="C0", label="met")
            if (~met).any():
                ax.loglog(x0[~met], xe[~met], "x", ms=4, color="C3", label="not met")
            grid = np.geomspace(max(x0.min(), 1e-3), max(x0.max(), 1.0), 50)
            ax.loglog(grid, self.spec.tol * np.maximum(1.0, grid), "k--", lw=0.8, label="tol·max(1,‖x(0)‖)")
            ax.legend()
        others = len(self.rows) - len(fin)
        title = f"{len(fin)} finished runs" + (f" ({others} others not shown)" if others else "")
        ax.set(xlabel="‖x(0)‖", ylabel="‖x(T(1−δ))‖", title=title)
        ax = axes[2]
        mu = np.array([r.get("max_u", math.nan) for r in fin], dtype=float)
        mu = mu[np.isfinite(mu) & (mu > 0)]
        if mu.size:
            ax.hist(mu, bins=np.geomspace(mu.min(), mu.max() * 1.0001, min(40, max(5, mu.size // 5))), color="C2")
            ax.set_xscale("log")
        ax.set(xlabel="max|u|", ylabel="runs", title="max|u| (finished runs)")
        n_bad = len(self.not_met())
        fig.suptitle(f"campaign {self.spec.name}: {len(self.rows)} runs, {n_bad} not meeting the property")
        fig.tight_layout()
        path.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=110)
        plt.close(fig)
        return path


# ---------------------------------------------------------------------------------------------- driver
def _plan(spec: CampaignSpec, out: Path, fmu_dir: Path, trajectories: bool) -> tuple[list[str], Callable]:
    """Build the FMUs of every grid point, extract them; the table's columns and a task maker."""
    from fmpy import extract, read_model_description

    from .cosim import CosimSettings, fmu_targets
    from .fmu_build import backend_dir, build_fmu

    base_file = load_scenario(spec.scenario, check_conditions=False)  # the file's own values: FMUs built from them
    base = load_scenario(spec.scenario, mode=spec.mode, overrides=list(spec.fixed), check_conditions=False)
    points = spec.grid_points
    fmus, estimates = [], []
    copies = out / ".fmus"
    for g, point in enumerate(points):
        try:
            scn = load_scenario(
                spec.scenario,
                mode=spec.mode,
                overrides=[*spec.fixed, *point],
                check_conditions=spec.check_conditions,
            )
        except (ParameterError, ScenarioError) as exc:
            raise ScenarioError(f"campaign {spec.name}, grid point {g} ({dict(point)}): {exc}") from None
        target = CosimSettings.from_scenario(scn).target  # pythonfmu or native ([cosim] target)
        paths = tuple(
            build_fmu(t, backend_dir(fmu_dir, target), backend=target).path.resolve()
            for t in fmu_targets(scn, base_file)
        )
        unzip = []
        for p in paths:
            dest = copies / f"{p.stem}-{p.stat().st_mtime_ns}"
            if not dest.is_dir():
                partial = copies / f".{dest.name}.partial"
                shutil.rmtree(partial, ignore_errors=True)
                extract(str(p), unzipdir=str(partial))
                partial.rename(dest)
            unzip.append(str(dest))
        key = (*((str(p), p.stat().st_mtime_ns, p.stat().st_size) for p in paths), tuple(unzip))
        fmus.append((tuple(str(p) for p in paths), tuple(unzip), key))
        md = read_model_description(str(paths[0]))
        for v in md.modelVariables:
            if v.causality == "output" and v.name.startswith(("theta_hat", "delta_hat", "rho_hat")):
                if v.name not in estimates:
                    estimates.append(v.name)
    bases = {v.key: _base_value(base, v.path, f"vary.{v.key}") for v in spec.vary}
    inputs = [c for k, v in spec.grid for c, _ in _input_items(k, v[0])]
    inputs += [c for v in spec.vary for c, _ in _input_items(v.key, bases[v.key])]
    kills = {}
    for item in os.environ.get(KILL_ENV, "").replace(" ", "").split(","):
        if item.rstrip("*").isdigit():
            kills[int(item.rstrip("*"))] = "always" if item.endswith("*") else "first"
    (out / ".attempts").mkdir(parents=True, exist_ok=True)

    def task(i: int) -> RunTask:
        g, j = divmod(i, spec.samples)
        point = points[g]
        drawn = [(v.key, v.draw(spec.seed, j, bases[v.key])) for v in spec.vary]
        items = [item for k, v in [*point, *drawn] for item in _input_items(k, v)]
        paths, unzip, key = fmus[g]
        return RunTask(
            run=i,
            grid=g,
            sample=j,
            scenario=spec.scenario,
            mode=spec.mode,
            overrides=(*spec.fixed, *point, *drawn),
            inputs=tuple(items),
            fmus=paths,
            unzip=unzip,
            fmu_key=key,
            tol=spec.tol,
            settle_tol=spec.settle_tol,
            checkpoints=spec.checkpoints,
            metrics=spec.metrics,
            estimates=tuple(estimates),
            check_conditions=spec.check_conditions,
            trajectory=str(out / "runs" / f"{i:06d}.csv") if trajectories else None,
            attempts_file=str(out / ".attempts" / f"{i:06d}"),
            kill=kills.get(i, ""),
        )

    return _columns(spec, inputs, estimates), task


def run_campaign(
    spec: CampaignSpec | str | Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    out: str | Path | None = None,
    resume: bool = False,
    progress: bool = True,
    trajectories: bool | None = None,
    fmu_dir: str | Path = DEFAULT_OUT,
    connect_timeout: float = 10.0,
) -> CampaignResult:
    """Run a campaign: every run not yet in ``<out>/runs.csv``, on a process pool or dask.

    Parameters
    ----------
    spec : CampaignSpec, str or Path
        A loaded spec, a shipped campaign's name or a spec file.
    workers : int, optional
        Worker processes of the local pool or of ``scheduler="local"`` (default: the cores).
    scheduler : str, optional
        A dask.distributed scheduler address, or ``"local"`` for a LocalCluster of
        ``workers`` single-threaded worker processes; default: a local process pool.
    out : str or Path, optional
        Output directory (default ``out/<campaign name>``): ``runs.csv``, ``campaign.json``,
        ``runs/<id>.csv`` with trajectories.
    resume : bool
        Continue the campaign in ``out``: skip the runs in its ``runs.csv``.
    progress : bool
        A progress bar with rate and ETA on stderr.
    trajectories : bool, optional
        Write each run's trajectory (default: the spec's ``trajectories``).
    fmu_dir : str or Path
        Where the FMUs are built.
    connect_timeout : float
        Seconds to wait for a remote dask scheduler.

    Raises
    ------
    ScenarioError, ParameterError
        A bad spec, ``workers`` < 1, an unreachable scheduler, an ``out`` holding another
        campaign (or this one, without ``resume``).
    """
    started = time.perf_counter()
    spec = spec if isinstance(spec, CampaignSpec) else load_campaign(spec)
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ParameterError("--workers", workers, "must be an integer >= 1")
    workers = workers or os.cpu_count() or 1
    # absolute: the workers load the extracted FMUs by file URI, which needs an absolute path
    out = (Path(out) if out is not None else Path("out") / spec.name).resolve()
    fmu_dir = Path(fmu_dir).resolve()
    out.mkdir(parents=True, exist_ok=True)
    trajectories = spec.trajectories if trajectories is None else trajectories
    record = out / "campaign.json"
    digest = spec.spec_hash()
    if resume and record.is_file():
        try:
            previous = json.loads(record.read_text()).get("spec_hash")
        except (OSError, json.JSONDecodeError):
            previous = None
        if previous != digest:
            raise ScenarioError(f"--resume: {out} holds another campaign (spec hash {previous}, this one {digest})")
    try:
        columns, make_task = _plan(spec, out, Path(fmu_dir), trajectories)
        table = _RunTable(out / TABLE, columns, resume=resume)
        meta = {"name": spec.name, "spec_hash": digest, "runs": spec.n_runs, "spec": spec.data}
        record.write_text(json.dumps(meta, default=str, indent=1))
        if trajectories:
            (out / "runs").mkdir(exist_ok=True)
        todo = deque(make_task(i) for i in range(spec.n_runs) if i not in table.done)
        bar = _Progress(spec.name, spec.n_runs, spec.n_runs - len(todo), enabled=progress)
        executed = 0

        def on_row(row: dict) -> None:
            nonlocal executed
            table.append(row)
            executed += 1
            bar.update(row)

        backend_name = "no backend (nothing to run)"
        try:
            if todo:
                backend = (
                    _PoolBackend(workers) if scheduler is None else _DaskBackend(scheduler, workers, connect_timeout)
                )
                backend_name = backend.describe()
                try:
                    _drive(backend, todo, on_row)
                finally:
                    backend.close()
        finally:
            bar.close()
            table.close()
    finally:  # the extracted FMUs and the attempt counters are this call's
        shutil.rmtree(out / ".fmus", ignore_errors=True)
        shutil.rmtree(out / ".attempts", ignore_errors=True)
    return CampaignResult(
        spec=spec,
        out=out,
        rows=read_table(out / TABLE),
        executed=executed,
        wall_time=time.perf_counter() - started,
        backend=backend_name,
    )
