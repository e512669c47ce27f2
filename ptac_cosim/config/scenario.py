"""Scenarios: a plant, a controller spec, its parameters and the simulation settings (TOML).

A scenario is a TOML file — shipped ones (``benchmark``, ``wing-rock``) live in
``ptac_cosim/data/scenarios/`` — with tables ``[plant]`` (``model``, ``x0``, ``[plant.params]``),
``[controller]`` (``form``, ``n``, ``phi`` or ``phi_n``, ``[controller.params]``),
``[simulation]`` (``stop_time``, ``delta``) and optional ``[modes.<mode>]`` tables that a
``--mode`` choice deep-merges over the rest.

A scenario can instead describe a plant FMU of its own (no shipped model)::

    [plant]
    fmu = "pendulum.fmu"                  # path, relative to the scenario file
    connect = ["theta=x1", "omega=x2", "u=torque"]   # OUT=IN pairs (default: equal names)
    [plant.start]                         # start values, by the FMU's own variable names
    theta0 = 0.5

Its ``[controller.params]`` must then give ``b_lower`` and ``b_sign`` (they describe the plant's
b(t), which the theorems rely on: there is no shipped model to take them from).

A scenario can also give its plant by equations (``[plant] states``, ``inputs``, ``outputs``,
``x0``, ``[plant.parameters]``, ``[plant.equations]``: :mod:`ptac_cosim.synthesis.plant_spec`);
the plant FMUs of both targets and the references are generated from them
(:class:`~ptac_cosim.core.equations.EquationPlant`). ``b_lower`` and ``b_sign`` are required then too.

Values a scenario may leave out take the built-in defaults of :data:`DEFAULTS` (the only
place they are written).

Overrides (the CLI's ``--set name=value``) name a value by its dotted path
(``controller.params.T``) or by any unique suffix of it (``T``, ``params.k``, ``x0``); the
value is read as a TOML value (``1e-3``, ``[1, 0]``, ``true``) or else taken as a string.
"""

from __future__ import annotations

import copy
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from ..core.clock import check_delta
from ..core.errors import ParameterError
from ..core.gains import check_finite
from ..core.law import AdaptiveLaw
from ..core.params import ControllerParams
from ..core.plants import PlantModel, get_plant
from ..core.sampling import DEFAULT_H_MAX
from .errors import ScenarioError
from .overrides import apply_override, leaf_paths, merge, parse_override

__all__ = [
    "DEFAULTS",
    "ExternalPlant",
    "describe_default",
    "value_paths",
    "Scenario",
    "load_scenario",
    "read_scenario",
    "resolve_scenario",
    "ScenarioSource",
    "check_stop_time",
    "scenario_names",
    "parse_override",
    "ScenarioError",
]


#: Built-in defaults of the values a scenario may leave out (dotted path -> value). ``None``
#: for ``simulation.stop_time`` means 2T, for ``cosim.h`` the fixed schedule's step h_max.
DEFAULTS: dict[str, Any] = {
    "simulation.stop_time": None,
    "simulation.delta": 1e-9,
    "cosim.schedule": "tau",
    "cosim.dtau": 0.15,
    "cosim.h_max": DEFAULT_H_MAX,  # the controller FMU's own default too (core.sampling)
    "cosim.h": None,
    # which build of the FMUs a run uses: "pythonfmu" (Python inside) or "native" (C, no Python)
    "cosim.target": "pythonfmu",
    # the run's verdict: largest relative excess of max|u| over the reference's
    "verdict.max_u_rtol": 0.1,
}


def describe_default(key: str) -> str:
    """A default of :data:`DEFAULTS` as text (``2T`` / ``h_max`` for the ``None`` ones)."""
    value = DEFAULTS[key]
    if value is None:
        return {"simulation.stop_time": "2T", "cosim.h": "h_max"}[key]
    return f"{value:g}" if isinstance(value, float) else str(value)


@dataclass(frozen=True)
class ExternalPlant:
    """A plant FMU a scenario names by path (``[plant] fmu = ...``), not a shipped model.

    Attributes
    ----------
    path : Path
        The ``.fmu`` file (relative paths are taken from the scenario file's folder).
    connect : tuple of str
        ``OUT=IN`` connection pairs (added to the connections by equal names).
    start : dict
        Start values by the FMU's own variable names.
    """

    path: Path
    connect: tuple[str, ...] = ()
    start: dict = field(default_factory=dict)

    @classmethod
    def from_table(cls, table: dict, origin: str, base_dir: Path) -> ExternalPlant:
        """Read a ``[plant]`` table with ``fmu`` (and optional ``connect``, ``[plant.start]``).

        Parameters
        ----------
        table : dict
            The ``[plant]`` table.
        origin : str
            The scenario, for the messages.
        base_dir : Path
            The folder a relative ``fmu`` path is taken from.

        Raises
        ------
        ScenarioError
            An unknown key, a missing FMU file, a ``connect`` that is not a list of strings.
        """
        unknown = sorted(set(table) - {"fmu", "connect", "start"})
        if unknown:
            raise ScenarioError(
                f"scenario {origin}: [plant] with fmu = ... takes fmu, connect and [plant.start], not {unknown[0]!r}"
            )
        path = Path(str(table["fmu"])).expanduser()
        if not path.is_absolute():
            path = base_dir / path
        if not path.is_file():
            raise ScenarioError(f"scenario {origin}: plant.fmu = {str(table['fmu'])!r}: no such FMU file ({path})")
        connect = table.get("connect", [])
        if not isinstance(connect, list) or not all(isinstance(c, str) for c in connect):
            raise ScenarioError(f'scenario {origin}: plant.connect must be a list of "OUT=IN" strings')
        start = table.get("start", {})
        if not isinstance(start, dict):
            raise ScenarioError(f"scenario {origin}: plant.start must be a table of FMU variable = value")
        return cls(path=path, connect=tuple(connect), start=dict(start))


def _base_dir(name_or_path: str | Path) -> Path:
    path = Path(name_or_path)
    return path.resolve().parent if path.is_file() else Path.cwd()


def shipped_names(package: str) -> list[str]:
    """Names of the TOML files shipped in ``package`` (without ``.toml``)."""
    root = resources.files(package)
    return sorted(p.name[: -len(".toml")] for p in root.iterdir() if p.name.endswith(".toml"))


def scenario_names() -> list[str]:
    """Names of the scenarios shipped with the package."""
    return shipped_names("ptac_cosim.data.scenarios")


def read_source(name_or_path: str | Path, *, package: str, kind: str, file_label: str) -> tuple[str, Path | None]:
    """The text of a TOML file given by path, or of one shipped in ``package`` by name.

    A name ending in ``.toml``, or naming an existing path, is a file; anything else is a
    shipped name. Returns the text and the file's path (None for a shipped one).

    Raises
    ------
    ScenarioError
        ``{file_label} '...' does not exist``, or ``unknown {kind} '...'`` with the shipped names.
    """
    path = Path(name_or_path)
    if path.suffix == ".toml" or path.exists():
        if not path.is_file():
            raise ScenarioError(f"{file_label} {str(path)!r} does not exist")
        return path.read_text(), path
    res = resources.files(package) / f"{name_or_path}.toml"
    if not res.is_file():
        raise ScenarioError(
            f"unknown {kind} {str(name_or_path)!r} (shipped: {', '.join(shipped_names(package))}; "
            "or give a path to a .toml file)"
        )
    return res.read_text(), None


#: How many times a scenario file was read (:func:`read_scenario`) in this process: the tests
#: count with it that a run reads its scenario once.
READS = [0]


def _read(name_or_path: str | Path) -> tuple[dict, str]:
    READS[0] += 1
    text, path = read_source(
        name_or_path, package="ptac_cosim.data.scenarios", kind="scenario", file_label="scenario file"
    )
    origin = str(path) if path is not None else f"{name_or_path} (shipped)"
    try:
        return tomllib.loads(text), origin
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"scenario {origin}: invalid TOML: {exc}") from None


def value_paths(name_or_path: str | Path) -> list[str]:
    """The dotted paths of a scenario file's values (what ``--set`` can name), ``[modes.*]`` aside."""
    return read_scenario(name_or_path).value_paths


@dataclass(frozen=True)
class Scenario:
    """A scenario resolved into validated objects.

    Attributes
    ----------
    name : str
    mode : str
        The controller's convergence mode.
    data : dict
        The merged scenario tree (after mode and overrides), for records.
    plant : PlantModel
    x0 : tuple of float
    params : ControllerParams
    controller : dict
        The controller spec table (form, n, phi / phi_n).
    stop_time, delta : float
    external : ExternalPlant or None
        The plant FMU the scenario names instead of a shipped model (``plant`` is then None
        and ``x0`` empty: the FMU's start values hold the initial state).
    equations : PlantEquations or None
        The plant's equations when the scenario gives them (``plant`` is then their
        :class:`~ptac_cosim.core.equations.EquationPlant`).
    sampling : dict
        The controller FMU's sampling parameters of ``[controller.sampling]`` (``rho_max``,
        ``gain_factor``, ...; the rest are the FMU's defaults).
    """

    name: str
    mode: str
    data: dict
    plant: PlantModel | None
    x0: tuple[float, ...]
    params: ControllerParams
    controller: dict
    stop_time: float
    delta: float
    external: ExternalPlant | None = None
    equations: Any = None
    sampling: dict = field(default_factory=dict)

    @property
    def form(self) -> str:
        return str(self.controller.get("form", ""))

    @property
    def is_prescribed(self) -> bool:
        return self.params.mode == "prescribed"

    def controller_spec(self):
        """The :class:`~ptac_cosim.synthesis.ControllerSpec` of this scenario's controller."""
        from ..synthesis import ControllerSpec

        return ControllerSpec.from_dict(self.controller)

    def build_law(self, *, verbose: bool = False) -> AdaptiveLaw:
        """The law (Theorem 1 or 2) for this scenario, synthesised/loaded from the cache.

        With ``verbose``, a synthesis (cache miss) prints what it derived and how long it took.
        """
        from ..core.laws import law_from_module
        from ..synthesis import load_law_module

        law = law_from_module(load_law_module(self.controller_spec(), verbose=verbose), self.params)
        if self.plant is not None and law.n != self.plant.n:
            raise ParameterError("controller.n", law.n, f"must equal the plant order {self.plant.n}")
        return law


def load_controller_file(path: str | Path, *, check_conditions: bool = True):
    """Read a controller spec file: a TOML with ``[controller]`` (form, n, phi or phi_n) and
    ``[controller.params]`` (b_lower and b_sign are required when there is no ``[plant]``).

    A scenario file qualifies too (its plant then supplies b_lower and b_sign defaults).

    Returns
    -------
    (name, ControllerSpec, ControllerParams)
    """
    from ..synthesis import ControllerSpec

    tree, origin = _read(path)
    if not isinstance(tree.get("controller"), dict):
        raise ScenarioError(f"controller file {origin}: missing table [controller]")
    ctrl = dict(tree["controller"])
    cparams = dict(ctrl.pop("params", {}))
    ctrl.pop("sampling", None)  # the sampling parameters are the FMU's start values, not its spec
    if isinstance(tree.get("plant"), dict) and "fmu" not in tree["plant"] and "equations" not in tree["plant"]:
        plant = get_plant(str(tree["plant"].get("model")), tree["plant"].get("params", {}))
        cparams.setdefault("b_lower", plant.b_lower)
        cparams.setdefault("b_sign", plant.b_sign)
    for key in ("b_lower", "b_sign"):
        if key not in cparams:
            raise ScenarioError(
                f"controller file {origin}: [controller.params] needs {key} (no [plant] to take it from)"
            )
    params = ControllerParams.from_mapping(cparams, check_conditions=check_conditions)
    name = str(tree.get("name", ctrl.get("name", Path(str(path)).stem)))
    return name, ControllerSpec.from_dict(ctrl), params


@dataclass(frozen=True)
class ScenarioSource:
    """A scenario file as read, before any mode or override: read once, resolved as often as
    variants need (:func:`resolve_scenario`), never read again.

    Attributes
    ----------
    tree : dict
        The TOML tree, ``[modes.*]`` included.
    origin : str
        The file's path, or ``<name> (shipped)``: for messages.
    base_dir : Path
        The folder relative paths in the file are taken from.
    stem : str
        The name a scenario without a ``name`` value gets (the file's stem).
    """

    tree: dict
    origin: str
    base_dir: Path
    stem: str

    @property
    def value_paths(self) -> list[str]:
        """The dotted paths of the file's values (what ``--set`` can name), ``[modes.*]`` aside."""
        return [".".join(p) for p in leaf_paths(self.tree)]

    @property
    def modes(self) -> list[str]:
        """The modes the scenario can run in: its own and those of its ``[modes.*]`` tables."""
        own = self.tree.get("controller", {}).get("params", {}).get("mode", "prescribed")
        return [own, *(m for m in self.tree.get("modes", {}) if m != own)]

    @property
    def external_plant(self) -> Path | None:
        """The plant FMU the file names (``[plant] fmu``), None for a shipped model."""
        table = self.tree.get("plant", {})
        if not isinstance(table, dict) or "fmu" not in table:
            return None
        return ExternalPlant.from_table(table, self.origin, self.base_dir).path


def check_stop_time(stop_time: float, params: ControllerParams) -> float:
    """The stop time validated against the controller: finite, > 0, and at least T in the
    prescribed-time mode (the run must reach T(1 − δ)).

    Raises
    ------
    ParameterError
        Naming ``simulation.stop_time``, its value and the rule.
    """
    value = check_finite("simulation.stop_time", stop_time)
    if value <= 0:
        raise ParameterError("simulation.stop_time", stop_time, "must be > 0")
    if params.mode == "prescribed" and value < params.T:
        raise ParameterError("simulation.stop_time", stop_time, f"must be >= T = {params.T}")
    return float(value)


def read_scenario(name_or_path: str | Path) -> ScenarioSource:
    """Read a scenario file (or a shipped scenario by name): the one read of it.

    Raises
    ------
    ScenarioError
        Unknown scenario, missing file, bad TOML.
    """
    tree, origin = _read(name_or_path)
    return ScenarioSource(tree, origin, _base_dir(name_or_path), Path(str(name_or_path)).stem)


def load_scenario(
    name_or_path: str | Path | ScenarioSource,
    *,
    mode: str | None = None,
    overrides: list[tuple[str, Any]] | None = None,
    check_conditions: bool = True,
) -> Scenario:
    """Load a scenario, apply a ``--mode`` table and ``--set`` overrides, validate it.

    ``name_or_path`` may be a :class:`ScenarioSource` already read (then nothing is read).

    Raises
    ------
    ScenarioError
        Unknown scenario, bad TOML, unknown mode, bad override path.
    ParameterError
        An invalid value (names the parameter, the value and the rule).
    """
    source = name_or_path if isinstance(name_or_path, ScenarioSource) else read_scenario(name_or_path)
    return resolve_scenario(source, mode=mode, overrides=overrides, check_conditions=check_conditions)


#: How many times a scenario was resolved and validated (:func:`resolve_scenario`) in this
#: process — the tests count with it that a run validates its scenario once.
RESOLVED = [0]


def resolve_scenario(
    source: ScenarioSource,
    *,
    mode: str | None = None,
    overrides: list[tuple[str, Any]] | None = None,
    check_conditions: bool = True,
) -> Scenario:
    """A scenario file's tree with a ``--mode`` table and overrides applied, validated.

    Raises
    ------
    ScenarioError, ParameterError
        As :func:`load_scenario`.
    """
    RESOLVED[0] += 1
    tree, origin = copy.deepcopy(source.tree), source.origin
    modes = tree.get("modes", {})
    own = tree.get("controller", {}).get("params", {}).get("mode", "prescribed")
    if mode is not None and mode != own:
        if mode not in modes:
            known = sorted({own, *modes})
            raise ScenarioError(f"scenario {origin}: unknown mode {mode!r} (known: {', '.join(known)})")
        tree = merge(tree, modes[mode])
    tree = {k: v for k, v in tree.items() if k != "modes"}
    for name, value in overrides or []:
        apply_override(tree, name, value, settable_defaults())
    for key in ("plant", "controller", "simulation"):
        if not isinstance(tree.get(key), dict):
            raise ScenarioError(f"scenario {origin}: missing table [{key}]")
    plant_tab = tree["plant"]
    ctrl = dict(tree["controller"])
    cparams = dict(ctrl.pop("params", {}))
    sampling = check_sampling(ctrl.pop("sampling", {}))
    external = equations = None
    if "fmu" in plant_tab:
        if "model" in plant_tab:
            raise ScenarioError(f"scenario {origin}: [plant] names both a model and an fmu; give one")
        external = ExternalPlant.from_table(plant_tab, origin, source.base_dir)
        plant, x0 = None, ()
        for key, what in (("b_lower", "a lower bound of |b(t)|"), ("b_sign", "the sign of b(t), 1 or -1")):
            if key not in cparams:
                raise ScenarioError(
                    f"scenario {origin}: [controller.params] needs {key} ({what} of the plant FMU, which the "
                    "theorem relies on; there is no shipped model to take it from)"
                )
    elif "equations" in plant_tab:
        if "model" in plant_tab:
            raise ScenarioError(f"scenario {origin}: [plant] names both a model and equations; give one")
        equations = plant_equations(plant_tab, str(tree.get("name", source.stem)))
        plant, x0 = equation_plant(equations), equations.x0
        for key, what in (("b_lower", "a lower bound of |b(t)|"), ("b_sign", "the sign of b(t), 1 or -1")):
            if key not in cparams:
                raise ScenarioError(
                    f"scenario {origin}: [controller.params] needs {key} ({what} of the plant from equations, which "
                    "the theorem relies on)"
                )
    else:
        plant = get_plant(str(plant_tab.get("model")), plant_tab.get("params", {}))
        x0 = plant_tab.get("x0", list(plant.x0_default))
        if not isinstance(x0, list) or len(x0) != plant.n:
            raise ParameterError("plant.x0", x0, f"must be a list of n = {plant.n} numbers")
        x0 = tuple(check_finite(f"plant.x0[{i}]", v) for i, v in enumerate(x0, start=1))
        cparams.setdefault("b_lower", plant.b_lower)
        cparams.setdefault("b_sign", plant.b_sign)
    params = ControllerParams.from_mapping(cparams, check_conditions=check_conditions)
    sim = tree["simulation"]
    stop_default = DEFAULTS["simulation.stop_time"]
    stop_time = check_finite("simulation.stop_time", sim.get("stop_time", stop_default or 2 * params.T))
    delta = check_delta("simulation.delta", sim.get("delta", DEFAULTS["simulation.delta"]))
    check_stop_time(stop_time, params)
    return Scenario(
        name=str(tree.get("name", source.stem)),
        mode=params.mode,
        data=tree,
        plant=plant,
        x0=x0,
        params=params,
        controller=ctrl,
        stop_time=stop_time,
        delta=delta,
        external=external,
        equations=equations,
        sampling=sampling,
    )


#: The controller FMU's sampling parameters a scenario sets in ``[controller.sampling]`` (those
#: of :class:`~ptac_cosim.core.sampling.SamplingParams` that are not ``[cosim]`` settings).
COSIM_SETTINGS = ("schedule", "dtau", "h_max", "h", "discretisation", "target")


def sampling_names() -> tuple[str, ...]:
    """The names of ``[controller.sampling]`` (the sampling parameters outside ``[cosim]``)."""
    from ..core.sampling import SamplingParams

    return tuple(n for n in SamplingParams.names() if n not in COSIM_SETTINGS)


def check_sampling(table: dict) -> dict:
    """A ``[controller.sampling]`` table, checked by :class:`~ptac_cosim.core.sampling.SamplingParams`.

    Raises
    ------
    ParameterError
        An unknown name (the known ones listed) or a value that breaks its rule.
    """
    from ..core.sampling import SamplingParams

    if not isinstance(table, dict):
        raise ParameterError("controller.sampling", table, "must be a table of sampling parameters")
    names = sampling_names()
    unknown = sorted(set(table) - set(names))
    if unknown:
        raise ParameterError(
            f"controller.sampling.{unknown[0]}",
            table[unknown[0]],
            f"unknown sampling parameter (known: {', '.join(names)})",
        )
    SamplingParams(**table)
    return dict(table)


def settable_defaults() -> dict[str, str]:
    """Every controller and sampling parameter by name → the dotted path ``--set`` creates it at
    when the file does not list it: ``controller.params.*`` (:class:`ControllerParams`),
    ``cosim.*`` (the schedule's settings), ``controller.sampling.*`` (the rest of the sampling)."""
    from dataclasses import fields

    out = {f.name: f"controller.params.{f.name}" for f in fields(ControllerParams) if f.init}
    out.update({n: f"cosim.{n}" for n in COSIM_SETTINGS})
    out.update({n: f"controller.sampling.{n}" for n in sampling_names()})
    return out


def plant_equations(table: dict, name: str):
    """The :class:`~ptac_cosim.synthesis.plant_spec.PlantEquations` of a ``[plant]`` table."""
    from ..synthesis.plant_spec import PlantEquations

    return PlantEquations.from_table(table, name=name)


def equation_plant(equations):
    """The :class:`~ptac_cosim.core.equations.EquationPlant` of a plant's equations (its module
    generated and cached on first use)."""
    from ..core.equations import EquationPlant
    from ..synthesis.plant_cache import load_plant_module

    return EquationPlant(load_plant_module(equations), equations.values, equations.x0, equations.name)
