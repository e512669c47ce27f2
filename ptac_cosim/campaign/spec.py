"""A campaign spec: the TOML layout (see :mod:`ptac_cosim.campaign`), validated into a
:class:`CampaignSpec` — the base scenario, its ``[set]`` overrides, one :class:`Vary` per
``[vary.*]`` distribution, the ``[grid]`` — before anything runs.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import tomllib
import zlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from itertools import product
from pathlib import Path
from typing import Any

import numpy as np

from ..config.errors import ScenarioError
from ..config.experiment import Experiment, experiment
from ..config.overrides import leaf_paths
from ..config.scenario import read_source, shipped_names
from ..config.settings import CHECKPOINT_FRACTIONS
from ..core.errors import ParameterError

__all__ = [
    "CampaignSpec",
    "Vary",
    "load_campaign",
    "campaign_from_dict",
    "campaign_names",
    "METRICS",
    "KINDS",
    "CAMPAIGN_KEYS",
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
    """A campaign, validated (see :mod:`ptac_cosim.campaign` for the TOML layout).

    Attributes
    ----------
    name, scenario : str
        The campaign's name and its base scenario (a shipped name or a resolved path).
    mode : str or None
    samples, seed : int
    tol, settle_tol : float
    checkpoints : tuple of float
        Fractions of T at which ‖x‖ is recorded (T(1 − δ) always is); default
        :data:`ptac_cosim.config.settings.CHECKPOINT_FRACTIONS`.
    metrics : tuple of str
    fixed : tuple of (key, value)
        The ``[set]`` overrides.
    vary : tuple of Vary
    grid : tuple of (key, values)
    trajectories, check_conditions : bool
    target : str or None
        The FMUs' build (``--target``; None: the scenario's ``[cosim] target``).
    base : Experiment or None
        The scenario with the mode and the ``[set]`` values, resolved when the spec was
        validated (conditions not checked): the campaign's one read of the scenario file.
    base_key : tuple
        The :meth:`key` ``base`` was resolved from (it is used only while the spec still has it).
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
    checkpoints: tuple[float, ...] = CHECKPOINT_FRACTIONS
    metrics: tuple[str, ...] = METRICS
    fixed: tuple = ()
    vary: tuple[Vary, ...] = ()
    grid: tuple = ()
    trajectories: bool = False
    check_conditions: bool = True
    data: dict = field(default_factory=dict, repr=False)
    target: str | None = None
    base: Experiment | None = field(default=None, repr=False, compare=False)
    base_key: tuple = field(default=(), repr=False, compare=False)

    def key(self) -> tuple:
        """What the base experiment is resolved from: scenario, mode, ``[set]`` values, target."""
        return (self.scenario, self.mode, tuple(tuple(p) for p in self.fixed), self.target)

    def with_target(self, target: str | None) -> CampaignSpec:
        """The spec run with another build of the FMUs (``--target``: ``pythonfmu``, ``native``);
        its base experiment is the one already resolved with that setting (no file read)."""
        if target is None:
            return self
        spec = dataclasses.replace(self, target=target)
        if self.base is None:
            return spec
        return dataclasses.replace(spec, base=self.base.with_settings(target=target), base_key=spec.key())

    def with_fixed(self, *pairs: tuple) -> CampaignSpec:
        """The spec with more ``[set]`` values; its base experiment is their variant of the one
        already resolved (no file read)."""
        spec = dataclasses.replace(self, fixed=(*self.fixed, *pairs))
        if self.base is None:
            return spec
        return dataclasses.replace(spec, base=self.base.variant(values=list(pairs)), base_key=spec.key())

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
        if self.target is not None:  # --target: the same table of runs only from the same FMUs
            tree["campaign"]["target"] = self.target
        for key, value in self.fixed:  # --fmi-version likewise (the [set] table's own are in data)
            if key == "cosim.fmi_version" and value != 2:
                tree["campaign"]["fmi_version"] = value
        return hashlib.sha256(json.dumps(tree, sort_keys=True).encode()).hexdigest()[:16]


def campaign_names() -> list[str]:
    """Names of the campaigns shipped with the package."""
    return shipped_names("ptac_cosim.data.campaigns")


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
    leaves = leaf_paths(tree)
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
    if parts[:2] == ("plant", "start") and len(parts) == 3:  # a plant FMU's variable the file does not list
        return parts
    from ..config.scenario import settable_defaults

    hits = [tuple(p.split(".")) for p in settable_defaults().values() if tuple(p.split("."))[-len(parts) :] == parts]
    if len(hits) == 1:  # a controller or sampling parameter the file leaves at its default
        return hits[0]
    raise ScenarioError(f"{where}: {key!r}: no such scenario value (known: {', '.join('.'.join(p) for p in leaves)})")


def fmu_key(scn, key: str) -> str:
    """A campaign key of a scenario with a plant FMU: a name that is one of the FMU's parameters
    or inputs (optionally ``plant.`` / ``plant.start.`` first) becomes ``plant.start.<name>``
    (a list value's base name too: ``q0`` for ``q0[1]..q0[3]``); any other key is the scenario's."""
    from ..config.plant_fmu import settable_variables

    names = set(settable_variables(scn.external.path))
    bare = key
    for prefix in ("plant.start.", "plant."):
        if bare.startswith(prefix):
            bare = bare[len(prefix) :]
            break
    if bare in names or f"{bare}[1]" in names:
        return f"plant.start.{bare}"
    return key


def _fmu_start(scn, name: str) -> Any:
    """The start value of a plant FMU's variable (a list for ``NAME[1]..NAME[m]``), None if none."""
    from fmpy import read_model_description

    md = read_model_description(str(scn.external.path))
    starts = {v.name: v.start for v in md.modelVariables}
    if name in starts:
        return float(starts[name]) if starts[name] is not None else None
    items = [starts.get(f"{name}[{i}]") for i in range(1, sum(1 for k in starts if k.startswith(f"{name}[")) + 1)]
    return [float(v) for v in items] if items and all(v is not None for v in items) else None


def _base_value(scn, path: tuple[str, ...], where: str) -> Any:
    node: Any = scn.data
    for part in path:
        node = node.get(part) if isinstance(node, dict) else None
    if node is None and path[:2] == ("plant", "params") and len(path) == 3:
        node = getattr(scn.plant, path[2], None)
    if node is None and path[:2] == ("plant", "start") and len(path) == 3 and scn.external is not None:
        node = _fmu_start(scn, path[2])
    if node is None and path[:2] == ("controller", "params") and len(path) == 3:  # a default the file leaves out
        value = getattr(scn.params, path[2], None)
        node = list(value) if isinstance(value, tuple) else value
    if node is None and path[:2] == ("controller", "sampling") and len(path) == 3:
        from ..core.sampling import SamplingParams

        node = scn.sampling.get(path[2], getattr(SamplingParams(), path[2], None))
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
    checkpoints = camp.get("checkpoints", list(CHECKPOINT_FRACTIONS))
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
    base_exp = experiment(scenario, mode=mode, overrides=list(fixed), check_conditions=False)
    base = base_exp.scenario
    if base.external is not None:  # a plant FMU: its own parameters and start values by their names
        fixed = tuple((fmu_key(base, k), v) for k, v in fixed)
        base_exp = experiment(scenario, mode=mode, overrides=list(fixed), check_conditions=False)
        base = base_exp.scenario
        tree = {
            **tree,
            "vary": {fmu_key(base, k): t for k, t in _walk(tree.get("vary", {}), "", stop=lambda t: "kind" in t)},
            "grid": {fmu_key(base, k): v for k, v in _walk(tree.get("grid", {}), "", stop=lambda _: False)},
        }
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
        base=base_exp,
        base_key=(scenario, mode, tuple(tuple(p) for p in fixed), None),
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
        name_or_path, package="ptac_cosim.data.campaigns", kind="campaign", file_label="campaign spec"
    )
    try:
        tree = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"campaign spec {name_or_path}: invalid TOML: {exc}") from None
    return campaign_from_dict(tree, origin=origin, name=Path(name_or_path).stem)
