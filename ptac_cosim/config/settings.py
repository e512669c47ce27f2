"""A run's settings: the co-simulation's schedule and FMU build (:class:`CosimSettings`, the
``[cosim]`` table) and the checks' tolerances (:class:`ValidationSettings`, ``[validation]``),
each with its defaults from :data:`ptac_cosim.config.scenario.DEFAULTS` and its rules; an
:class:`~ptac_cosim.config.experiment.Experiment` holds one of each.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from ..core.gains import check_finite
from ..core.sampled import DISCRETISATIONS
from .errors import ParameterError, ScenarioError
from .scenario import DEFAULTS, Scenario

__all__ = [
    "CosimSettings",
    "ValidationSettings",
    "TARGETS",
    "ScheduleKind",
    "SCHEDULE_KINDS",
    "CHECKPOINT_FRACTIONS",
    "checkpoint_label",
    "ReferenceSettings",
    "CompareSettings",
    "check_budget",
]

#: The FMU builds a run may ask for (``[cosim] target``): the back ends of
#: :mod:`ptac_cosim.fmus.build`, which builds each by this name.
TARGETS = ("pythonfmu", "native")


@dataclass(frozen=True)
class ScheduleKind:
    """What a step schedule (``[cosim] schedule``) implies for the FMUs, known before any runs.

    ``tells_controller``: the run tells the controller FMU the schedule's Δτ and h_max, so that
    its ``h_next`` and the step-aware law's first prediction follow the schedule (the fixed
    schedule plays a fixed-step importer, which tells the FMU nothing: it keeps its defaults).
    ``error_controlled``: the schedule estimates each step's error by step doubling, with
    rollback of the FMUs' state (the others are open-loop).
    """

    tells_controller: bool = True
    error_controlled: bool = False


#: The step schedules by their CLI name, in the order the CLI lists them; the classes of
#: :mod:`ptac_cosim.cosim.schedules` are registered under these names.
SCHEDULE_KINDS: dict[str, ScheduleKind] = {
    "tau": ScheduleKind(),
    "fixed": ScheduleKind(tells_controller=False),
    "hinted": ScheduleKind(),
    "error": ScheduleKind(error_controlled=True),
}

#: The checkpoints of every report, as fractions of T (plus T(1 − δ) itself, see
#: :attr:`ptac_cosim.config.experiment.Experiment.checkpoints`); the reference lands on each exactly.
CHECKPOINT_FRACTIONS: tuple[float, ...] = (0.5, 0.9, 0.99, 1 - 1e-3, 1 - 1e-6)


def checkpoint_label(fraction: float) -> str:
    """``0.5T``, ``0.9T``, ``0.99T``, ``T(1-1e-3)``, ``T(1-1e-6)``: a checkpoint as text."""
    rest = 1.0 - fraction
    if rest < 0.005:
        return f"T(1-{rest:.0e})".replace("e-0", "e-")
    return f"{fraction:g}T"


#: The ``[cosim]`` settings, in the order :meth:`CosimSettings.describe` lists them.
_SETTINGS = ("schedule", "dtau", "h_max", "h", "discretisation", "target", "fmi_version", "step_budget")


@dataclass(frozen=True)
class CosimSettings:
    """The schedule of a run: the built-in defaults (:data:`~ptac_cosim.config.scenario.DEFAULTS`),
    then the scenario's ``[cosim]`` table, then overrides.

    ``sources`` says, for each setting, where its value came from (``default``, ``[cosim]``
    or ``given``). ``discretisation`` is the controller's (None: the controller FMU's own
    default, see :data:`ptac_cosim.core.sampled.DISCRETISATIONS`); ``target`` the build of the
    FMUs, ``pythonfmu`` or ``native`` (:data:`TARGETS`); ``fmi_version``
    their FMI version, 2 (the default) or 3 (native only: FMI 3.0 Co-Simulation, whose
    controller may return early from a step it cannot take, see ``docs/native.md``);
    ``step_budget`` the most steps before T(1 − δ) of a schedule that follows the controller's
    ``h_next`` (None: 20 × the τ grid's own steps, :mod:`ptac_cosim.cosim.schedule_base`).
    """

    schedule: str = DEFAULTS["cosim.schedule"]
    dtau: float = DEFAULTS["cosim.dtau"]
    h_max: float = DEFAULTS["cosim.h_max"]
    h: float | None = DEFAULTS["cosim.h"]
    discretisation: str | None = None
    target: str = DEFAULTS["cosim.target"]
    fmi_version: int = 2
    step_budget: int | None = None
    sources: dict = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.schedule, str) or self.schedule not in SCHEDULE_KINDS:
            raise ParameterError("schedule", self.schedule, f"must be one of {', '.join(SCHEDULE_KINDS)}")
        if not isinstance(self.target, str) or self.target not in TARGETS:
            raise ParameterError("target", self.target, f"must be one of {', '.join(TARGETS)}")
        if self.fmi_version not in (2, 3) or isinstance(self.fmi_version, bool):
            raise ParameterError("fmi_version", self.fmi_version, "must be 2 or 3")
        if self.fmi_version == 3 and self.target != "native":
            raise ParameterError("fmi_version", self.fmi_version, "FMI 3.0 FMUs are native only: set target = native")
        if self.discretisation is not None and (
            not isinstance(self.discretisation, str) or self.discretisation not in DISCRETISATIONS
        ):
            raise ParameterError("discretisation", self.discretisation, f"must be one of {', '.join(DISCRETISATIONS)}")
        for name in ("dtau", "h_max"):
            v = check_finite(name, getattr(self, name))
            if v <= 0:
                raise ParameterError(name, getattr(self, name), "must be > 0")
        if self.h is not None and not check_finite("h", self.h) > 0:
            raise ParameterError("h", self.h, "must be > 0")
        b = self.step_budget
        if b is not None and (isinstance(b, bool) or not isinstance(b, int | float) or b != int(b) or not b >= 1):
            raise ParameterError("step_budget", b, "must be an integer >= 1")
        if b is not None:
            object.__setattr__(self, "step_budget", int(b))

    @classmethod
    def from_table(cls, table: dict, **overrides) -> CosimSettings:
        """The settings of a ``[cosim]`` table and overrides (None: not given)."""
        table = dict(table)
        unknown = sorted(set(table) - set(_SETTINGS))
        if unknown:
            raise ParameterError(f"cosim.{unknown[0]}", table[unknown[0]], "unknown [cosim] setting")
        given = {k: v for k, v in overrides.items() if v is not None}
        sources = {k: "given" if k in given else "[cosim]" if k in table else "default" for k in _SETTINGS}
        table.update(given)
        return cls(**table, sources=sources)

    @classmethod
    def from_scenario(cls, scn: Scenario, **overrides) -> CosimSettings:
        """The settings of a scenario's ``[cosim]`` table and overrides."""
        return cls.from_table(scn.data.get("cosim", {}), **overrides)

    def describe(self) -> str:
        """The settings and where each came from.

        Returns
        -------
        str
            e.g. ``schedule tau ([cosim]), dtau 0.2 ([cosim]), h_max 0.01 (default)``.
        """
        parts = []
        for name in _SETTINGS:
            value = getattr(self, name)
            if name == "h" and (value is None and self.schedule != "fixed"):
                continue
            if name in ("discretisation", "step_budget") and value is None:
                continue
            if name in ("target", "fmi_version") and self.sources.get(name, "default") == "default":
                continue
            text = "h_max" if value is None else (f"{value:g}" if isinstance(value, float) else str(value))
            parts.append(f"{name} {text} ({self.sources.get(name, 'default')})")
        return ", ".join(parts)


@dataclass(frozen=True)
class ValidationSettings:
    """A scenario's ``[validation]`` table: the tolerances of the checks, and the schedule
    ``ptac-cosim validate`` runs with (``cosim``: overrides of :class:`CosimSettings`)."""

    x_tol: float = 1e-6
    u_tol: float = 1e-3
    settle_tol: float = 1e-6
    band_signals: tuple[str, ...] = ("x1", "u")
    cosim: dict = field(default_factory=dict)

    @classmethod
    def from_table(cls, table: dict) -> ValidationSettings:
        """The settings of a ``[validation]`` table (unknown keys and non-positive tolerances refused)."""
        table = dict(table)
        known = {"x_tol", "u_tol", "settle_tol", "band_signals", "schedule", "dtau", "h_max", "h"}
        unknown = sorted(set(table) - known)
        if unknown:
            raise ParameterError(f"validation.{unknown[0]}", table[unknown[0]], "unknown [validation] setting")
        cosim = {k: table.pop(k) for k in ("schedule", "dtau", "h_max", "h") if k in table}
        for name in ("x_tol", "u_tol", "settle_tol"):
            if name in table and not check_finite(f"validation.{name}", table[name]) > 0:
                raise ParameterError(f"validation.{name}", table[name], "must be > 0")
        if "band_signals" in table:
            signals = table["band_signals"]
            if not isinstance(signals, list | tuple) or not signals or not all(isinstance(v, str) for v in signals):
                raise ParameterError("validation.band_signals", signals, "must be a non-empty list of signal names")
            table["band_signals"] = tuple(signals)
        return cls(**table, cosim=cosim)

    @classmethod
    def from_scenario(cls, scn: Scenario) -> ValidationSettings:
        """The settings of a scenario's ``[validation]`` table."""
        return cls.from_table(scn.data.get("validation", {}))


@dataclass(frozen=True)
class ReferenceSettings:
    """A scenario's ``[reference]`` table: the monolithic reference's budget of right-hand-side
    evaluations (None: the engine's default, :data:`~ptac_cosim.engines.reference.DEFAULT_MAX_EVALUATIONS`)."""

    max_evaluations: int | None = None

    @classmethod
    def from_table(cls, table) -> ReferenceSettings:
        """The settings of a ``[reference]`` table (an unknown key, a budget that is not an integer
        ≥ 1, refused)."""
        if not isinstance(table, dict):
            raise ParameterError("reference", table, "must be a table ([reference] max_evaluations = N)")
        unknown = sorted(set(table) - {"max_evaluations"})
        if unknown:
            raise ParameterError(f"reference.{unknown[0]}", table[unknown[0]], "unknown [reference] setting")
        value = table.get("max_evaluations")
        return cls(None if value is None else check_budget("reference.max_evaluations", value))

    @classmethod
    def from_scenario(cls, scn: Scenario) -> ReferenceSettings:
        """The settings of a scenario's ``[reference]`` table."""
        return cls.from_table(scn.data.get("reference", {}))


def check_budget(name: str, value) -> int:
    """A budget of right-hand-side evaluations: an integer ≥ 1 (ParameterError otherwise)."""
    if isinstance(value, bool) or not isinstance(value, int | float) or value != int(value) or value < 1:
        raise ParameterError(name, value, "must be an integer >= 1 (right-hand-side evaluations)")
    return int(value)


#: The keys of ``[compare]`` and of its ``[compare.lqr]`` table.
COMPARE_KEYS = ("b_nominal", "lqr", "theta_nominal")
LQR_KEYS = ("Q", "R", "poles")


@dataclass(frozen=True)
class CompareSettings:
    """A scenario's ``[compare]`` table: the nominal θ and b that Hua et al.'s reduction and the
    LQR baseline are designed at (None: the plant's own nominal values), and the LQR's weights
    ``[compare.lqr]`` (``Q``, ``R`` or ``poles``, checked by the design)."""

    theta_nominal: tuple[float, ...] | None = None
    b_nominal: float | None = None
    lqr: dict = field(default_factory=dict)

    @classmethod
    def from_table(cls, table) -> CompareSettings:
        """The settings of a ``[compare]`` table (unknown keys, non-finite nominal values refused)."""
        if not isinstance(table, dict):
            raise ScenarioError(f"[compare] must be a table, not {table!r}")
        unknown = sorted(set(table) - set(COMPARE_KEYS))
        if unknown:
            raise ScenarioError(f"[compare]: unknown key {unknown[0]!r} (known: {', '.join(COMPARE_KEYS)})")
        lqr = table.get("lqr", {})
        if not isinstance(lqr, dict):
            raise ScenarioError(f"[compare.lqr] must be a table of {', '.join(LQR_KEYS)}, not {lqr!r}")
        unknown = sorted(set(lqr) - set(LQR_KEYS))
        if unknown:
            raise ScenarioError(f"[compare.lqr]: unknown key {unknown[0]!r} (known: {', '.join(LQR_KEYS)})")
        theta = table.get("theta_nominal")
        if theta is not None:
            theta = theta if isinstance(theta, list) else [theta]
            theta = tuple(check_finite(f"compare.theta_nominal[{i}]", v) for i, v in enumerate(theta, start=1))
        b = table.get("b_nominal")
        return cls(theta, None if b is None else check_finite("compare.b_nominal", b), dict(lqr))

    @classmethod
    def from_scenario(cls, scn: Scenario) -> CompareSettings:
        """The settings of a scenario's ``[compare]`` table."""
        return cls.from_table(scn.data.get("compare", {}))
