"""The Experiment: one run, fully resolved and validated once.

A scenario file (:mod:`ptac_cosim.config.scenario`) is read once and resolved — with a ``--mode``
table, ``--set`` overrides and the schedule options — into an :class:`Experiment`: the plant,
the controller spec and parameters, x(0), T, δ, the stop time, the schedule settings
(:class:`CosimSettings`), the checks' tolerances (:class:`ValidationSettings`) and the plant
FMU of one's own, if any. Everything downstream takes an Experiment: the FMU start values
and the step schedule get the same numbers from it (T, δ, Δτ, h_max), the derived times
(T(1 − δ), the checkpoints) are its properties, and variants — ``compare``'s controllers, a
campaign's draws — are :func:`dataclasses.replace` of it (:meth:`Experiment.with_params`,
:meth:`Experiment.with_controller`) or, for a ``[modes.*]`` table or dotted-path values,
:meth:`Experiment.variant`, which re-resolves the tree already read — never a re-read.

    from ptac_cosim import experiment, simulate
    exp = experiment("wing-rock", dtau=0.2)
    traj = simulate(exp)
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..core.clock import Clock, end_time
from ..core.errors import ParameterError
from ..core.law import estimate_names
from ..core.params import ControllerParams
from .errors import ConfigurationError
from .plant_fmu import settable_variables, split_plant_overrides
from .scenario import (
    DEFAULTS,
    Scenario,
    ScenarioSource,
    check_stop_time,
    parse_override,
    read_scenario,
    resolve_scenario,
)
from .settings import (
    CHECKPOINT_FRACTIONS,
    CompareSettings,
    CosimSettings,
    ReferenceSettings,
    ValidationSettings,
    checkpoint_label,
)

__all__ = ["Experiment", "CosimSettings", "ValidationSettings", "experiment", "COMPARISON_TIMES"]

#: The checkpoints of an infinite-horizon mode (no T to take fractions of), in seconds.
COMPARISON_TIMES = (0.25, 0.5, 1.0, 2.0)

@dataclass(frozen=True)
class Experiment:
    """One run, resolved and validated: what to simulate and how.

    Attributes
    ----------
    scenario : Scenario
        The resolved values: plant, x(0), controller spec and parameters, stop time, δ.
    settings : CosimSettings
        The co-simulation's schedule and FMU build.
    validation : ValidationSettings
        The tolerances of the checks (x_tol of the prescribed-time property, ...).
    reference_settings, compare_settings : ReferenceSettings, CompareSettings
        The ``[reference]`` and ``[compare]`` tables, validated with the rest (a typo in either
        is refused before anything runs, whichever command reads it).
    fmu_base : Scenario
        The scenario file's own values, which the FMUs are built from (so that an override
        does not rebuild an FMU: the experiment's values are the FMUs' start values).
    source : ScenarioSource
        The file as read, for :meth:`variant`.
    mode_table, values : str or None, tuple
        The ``--mode`` and the overrides this experiment was resolved with.
    plant_fmu : Path or None
        A plant FMU of one's own (``--plant``) instead of the scenario's.
    connect : tuple of str
        ``OUT=IN`` connection pairs added to those by equal names.
    plant_starts : dict
        Start values of a plant FMU of one's own, by its variable names.
    record : tuple of str or None
        The variables to record (None: states, u, estimates, diagnostics, h_next).
    check_conditions : bool
        Whether the theorem's conditions were enforced.
    max_u_rtol : float
        The verdict's largest relative excess of max|u| over the reference's.
    edits : tuple
        The :meth:`with_controller` / :meth:`with_settings` changes made since the resolution
        (what :meth:`variant` applies again). ``scenario.data`` stays the tree as resolved.
    """

    scenario: Scenario
    settings: CosimSettings
    validation: ValidationSettings
    reference_settings: ReferenceSettings
    compare_settings: CompareSettings
    fmu_base: Scenario
    source: ScenarioSource | None = field(repr=False, compare=False)
    mode_table: str | None = None
    values: tuple = ()
    plant_fmu: Path | None = None
    connect: tuple[str, ...] = ()
    plant_starts: dict = field(default_factory=dict)
    record: tuple[str, ...] | None = None
    check_conditions: bool = True
    max_u_rtol: float = DEFAULTS["verdict.max_u_rtol"]
    edits: tuple = ()

    @classmethod
    def from_scenario(cls, scn: Scenario, *, base: Scenario | None = None, **schedule: Any) -> Experiment:
        """The experiment of a scenario already resolved (:func:`~ptac_cosim.config.scenario.load_scenario`):
        its ``[cosim]`` and ``[validation]`` tables, ``schedule`` options over them (as
        :func:`experiment`'s), ``base`` the values the FMUs are built from (default: ``scn``).
        Nothing is read; :meth:`variant` needs the file, so it is not available here."""
        return cls(
            scenario=scn,
            **_tables(scn, schedule),
            fmu_base=base or scn,
            source=None,
        )

    # ------------------------------------------------------------------ the resolved values
    @property
    def name(self) -> str:
        return self.scenario.name

    @property
    def mode(self) -> str:
        return self.scenario.mode

    @property
    def params(self) -> ControllerParams:
        return self.scenario.params

    @property
    def T(self) -> float:
        """The prescribed time (the controller's, which the schedule and the checks share)."""
        return self.scenario.params.T

    @property
    def delta(self) -> float:
        return self.scenario.delta

    @property
    def stop_time(self) -> float:
        return self.scenario.stop_time

    @property
    def is_prescribed(self) -> bool:
        return self.scenario.is_prescribed

    @property
    def own_plant(self) -> bool:
        """Whether the plant is one of the package's models (then a reference exists)."""
        return self.plant_fmu is None and self.scenario.external is None

    @property
    def estimate_names(self) -> tuple[str, ...]:
        """The estimates' output names, from the law's q (θ̂_1..θ̂_q, δ̂, ρ̂)."""
        return estimate_names(self.params.q)

    # ------------------------------------------------------------------ derived times
    @property
    def clock(self) -> Clock:
        """The run's clock (T, δ): t ↔ τ, T(1 − δ)."""
        return Clock(self.T, self.delta)

    @property
    def t_check(self) -> float:
        """Where the prescribed-time property is checked: T(1 − δ), or the stop time of an
        infinite-horizon mode."""
        return end_time(self.T, self.delta) if self.is_prescribed else self.stop_time

    @property
    def t_check_label(self) -> str:
        return "T(1 − δ)" if self.is_prescribed else f"the stop time {self.stop_time:g} s"

    @property
    def checkpoints(self) -> list[tuple[str, float]]:
        """(label, t) of every report: the fractions of T of
        :data:`~ptac_cosim.config.settings.CHECKPOINT_FRACTIONS` and T(1 − δ); for an infinite-horizon
        mode the times of :data:`COMPARISON_TIMES` within the run."""
        if self.is_prescribed:
            marks = [(checkpoint_label(f), self.T * f) for f in CHECKPOINT_FRACTIONS]
            return [*marks, ("T(1-δ)", end_time(self.T, self.delta))]
        return [(f"{t:g} s", t) for t in COMPARISON_TIMES if t <= self.stop_time]

    # ------------------------------------------------------------------ variants
    def replace(self, **changes: Any) -> Experiment:
        """:func:`dataclasses.replace` of this experiment."""
        return dataclasses.replace(self, **changes)

    def with_params(self, **changes: Any) -> Experiment:
        """The same experiment with some controller parameters changed (:meth:`with_controller`)."""
        return self.with_controller(**changes)

    def with_controller(self, *, form: str | None = None, stop_time: float | None = None, **params: Any) -> Experiment:
        """A controller variant: another spec form (``hua``, ``linear``), parameters, stop time.

        The parameters are validated again (:meth:`ControllerParams.replace`) and the stop time
        against them (:func:`~ptac_cosim.config.scenario.check_stop_time`: > 0, at least T in the
        prescribed-time mode); the theorem's conditions are checked where the law is built, as
        for any scenario. The change is kept, so a later :meth:`variant` applies it again.

        Raises
        ------
        ParameterError
            A parameter or the stop time breaks a rule (naming it).
        """
        scn = self.scenario
        if form is not None:
            scn = dataclasses.replace(scn, controller={**scn.controller, "form": form})
        if params:
            new = scn.params.replace(**params)
            scn = dataclasses.replace(scn, params=new, mode=new.mode)
        stop = scn.stop_time if stop_time is None else stop_time
        scn = dataclasses.replace(scn, stop_time=check_stop_time(stop, scn.params))
        edit = {"form": form, "stop_time": stop_time, **params}
        return self.replace(scenario=scn, edits=(*self.edits, ("controller", (), edit)))

    def with_settings(self, source: str = "given", **changes: Any) -> Experiment:
        """The same experiment with other schedule settings (validated again); ``source`` is
        where they come from, for :meth:`CosimSettings.describe` (``given``, ``[validation]``).
        The change is kept, so a later :meth:`variant` applies it again."""
        if not changes:
            return self
        sources = {**self.settings.sources, **dict.fromkeys(changes, source)}
        settings = dataclasses.replace(self.settings, **changes, sources=sources)
        return self.replace(settings=settings, edits=(*self.edits, ("settings", (source,), changes)))

    def variant(self, *, mode: str | None = None, values: list | tuple = (), **options: Any) -> Experiment:
        """This experiment's scenario resolved again from the tree already read, with another
        ``--mode`` and more dotted-path values (``("plant.x0", [1, 0])``); ``options`` as
        :func:`experiment`'s. Nothing is read from disk.

        Raises
        ------
        ValueError
            The experiment was made from a resolved scenario (:meth:`from_scenario`), not a file.
        """
        if self.source is None:
            raise ValueError(f"experiment {self.name}: made from a resolved scenario, it has no file to vary")
        exp = _build(
            self.source,
            mode=mode if mode is not None else self.mode_table,
            values=[*self.values, *values],
            check_conditions=options.pop("check_conditions", self.check_conditions),
            base=self.fmu_base,
            plant_fmu=self.plant_fmu,
            connect=self.connect,
            plant_starts=self.plant_starts,
            record=self.record,
            **{**_schedule_options(self.settings), **options},
        )
        for kind, args, changes in self.edits:  # the with_* changes, again
            exp = exp.with_settings(*args, **changes) if kind == "settings" else exp.with_controller(**changes)
        return exp


def _schedule_options(settings: CosimSettings) -> dict:
    """The settings that were given (not from the defaults or the [cosim] table) as options."""
    return {k: getattr(settings, k) for k, src in settings.sources.items() if src == "given"}


def experiment(
    scenario: str | Path | ScenarioSource,
    *,
    mode: str | None = None,
    overrides: list | None = None,
    schedule: str | None = None,
    dtau: float | None = None,
    h_max: float | None = None,
    h: float | None = None,
    discretisation: str | None = None,
    target: str | None = None,
    plant: str | Path | None = None,
    connect: list[str] | tuple[str, ...] | None = None,
    record: list[str] | tuple[str, ...] | None = None,
    check_conditions: bool = True,
) -> Experiment:
    """Read a scenario once and resolve it into an :class:`Experiment`.

    Parameters
    ----------
    scenario : str, Path or ScenarioSource
        A shipped scenario name, a scenario file, or a file already read.
    mode, overrides
        As the CLI's ``--mode`` and ``--set`` (``overrides`` as ``"name=value"`` strings or
        (name, value) pairs). With a plant FMU of one's own, a name that is one of its
        parameters or inputs becomes its start value.
    schedule, dtau, h_max, h, discretisation, target
        Override the scenario's ``[cosim]`` settings (None: keep them).
    plant, connect
        A plant FMU from outside the package and ``OUT=IN`` connection pairs.
    record
        Variables to record (default: states, u, estimates, μ, diagnostics, h_next).
    check_conditions
        Enforce the theorem's sufficient conditions (else they only warn).

    Raises
    ------
    ScenarioError, ParameterError
        Invalid input, a violated theorem condition (with ``check_conditions``) or a
        controller order that is not the plant's — before any FMU is built.
    ConfigurationError
        ``--set plant.*`` given for a ``--plant`` FMU.
    """
    source = scenario if isinstance(scenario, ScenarioSource) else read_scenario(scenario)
    pairs = [parse_override(o) if isinstance(o, str) else tuple(o) for o in overrides or []]
    plant_path = Path(plant) if plant is not None else source.external_plant
    starts: dict = {}
    if plant_path is not None:
        pairs, starts = split_plant_overrides(
            pairs, plant_path, external=plant is None, scenario_paths=source.value_paths
        )
    return _build(
        source,
        mode=mode,
        values=pairs,
        check_conditions=check_conditions,
        plant_fmu=Path(plant) if plant is not None else None,
        connect=tuple(connect or ()),
        plant_starts=starts,
        record=tuple(record) if record else None,
        schedule=schedule,
        dtau=dtau,
        h_max=h_max,
        h=h,
        discretisation=discretisation,
        target=target,
    )


def _build(
    source: ScenarioSource,
    *,
    mode: str | None,
    values: list,
    check_conditions: bool,
    base: Scenario | None = None,
    plant_fmu: Path | None = None,
    connect: tuple = (),
    plant_starts: dict | None = None,
    record: tuple | None = None,
    **schedule: Any,
) -> Experiment:
    values = [tuple(v) for v in values]
    scn = resolve_scenario(source, mode=mode, overrides=values, check_conditions=check_conditions)
    check_before_run(scn, check_conditions=check_conditions)
    if base is None:
        base = scn if mode is None and not values and check_conditions else _fmu_base(source)
    if plant_fmu is not None and scn.data.get("plant") != base.data.get("plant"):
        raise ConfigurationError(
            "--set plant.*: the plant values apply to the scenario's own plant FMU, not to --plant "
            f"{plant_fmu} (set that FMU's own variables by name: "
            f"{', '.join(settable_variables(plant_fmu)) or 'it has none'})"
        )
    return Experiment(
        scenario=scn,
        **_tables(scn, schedule),
        fmu_base=base,
        source=source,
        mode_table=mode,
        values=tuple(values),
        plant_fmu=plant_fmu,
        connect=tuple(connect),
        plant_starts=dict(plant_starts or {}),
        record=record,
        check_conditions=check_conditions,
    )


def _tables(scn: Scenario, schedule: dict) -> dict:
    """The experiment's settings tables, each validated once here: ``[cosim]`` (with the
    ``schedule`` options over it), ``[validation]``, ``[reference]``, ``[compare]``."""
    return {
        "settings": CosimSettings.from_scenario(scn, **schedule),
        "validation": ValidationSettings.from_scenario(scn),
        "reference_settings": ReferenceSettings.from_scenario(scn),
        "compare_settings": CompareSettings.from_scenario(scn),
    }


def _fmu_base(source: ScenarioSource) -> Scenario:
    """The file's own values, which the FMUs are built from: resolved as ``ptac-cosim build``
    resolves them (the conditions' flag on, so that an FMU's defaults — and its content hash —
    do not depend on which command built it); a file whose own values break a rule that only
    ``check_conditions = false`` lifts (γ_ρ = 0) is taken with the flag off."""
    try:
        return resolve_scenario(source, check_conditions=True)
    except ParameterError:
        return resolve_scenario(source, check_conditions=False)


def check_before_run(scn: Scenario, *, check_conditions: bool = True) -> None:
    """What can be checked before any FMU runs: the controller's order against the plant's and,
    with ``check_conditions``, the theorem's sufficient conditions.

    Raises
    ------
    ParameterError
        The first violated condition, or ``controller.n`` against the plant order.
    """
    n = scn.controller.get("n")
    if scn.plant is not None and n is not None and n != scn.plant.n:
        raise ParameterError("controller.n", n, f"must equal the plant order {scn.plant.n}")
    if check_conditions:
        violations = scn.params.theorem_violations(scn.form) if scn.form else []
        if violations:
            raise violations[0]
