"""A run's settings: the co-simulation's schedule and FMU build (:class:`CosimSettings`, the
``[cosim]`` table) and the checks' tolerances (:class:`ValidationSettings`, ``[validation]``),
each with its defaults from :data:`ptac_cosim.config.scenario.DEFAULTS` and its rules; an
:class:`~ptac_cosim.config.experiment.Experiment` holds one of each.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from ..core.errors import ParameterError
from ..core.gains import check_finite
from ..core.sampled import DISCRETISATIONS
from .scenario import DEFAULTS, Scenario

__all__ = [
    "CosimSettings",
    "ValidationSettings",
    "TARGETS",
    "ScheduleKind",
    "SCHEDULE_KINDS",
    "CHECKPOINT_FRACTIONS",
    "checkpoint_label",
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
