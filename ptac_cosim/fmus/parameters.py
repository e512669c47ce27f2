"""The FMUs' parameter interface at run time: every start value a run gives an FMU.

One place owns what an FMU is told: the controller's parameters (FMI names: ``k[i]``,
``Gamma[j]``, ``theta_hat0[j]`` …) and sampling values, and the values its schedule implies
(Δτ, h_max, the discretisation, the fixed-step guard, :func:`schedule_start_values`); the
plant's data and x(0), or the start values of a plant FMU of one's own. A co-simulation asks
once per FMU — :func:`controller_starts`, :func:`plant_starts` — and the wiring
(:mod:`ptac_cosim.cosim.system`) only hands them on.
"""

from __future__ import annotations

from collections.abc import Collection
from dataclasses import fields
from typing import TYPE_CHECKING

from ..config.errors import ConfigurationError
from ..config.settings import SCHEDULE_KINDS, CosimSettings
from ..core.gains import DEFAULT_RATE
from ..core.params import ControllerParams

if TYPE_CHECKING:
    from ..config.experiment import Experiment
    from ..config.scenario import Scenario

__all__ = [
    "controller_starts",
    "plant_starts",
    "controller_start_values",
    "plant_start_values",
    "schedule_start_values",
    "controller_defaults",
    "default_discretisation",
]


def controller_defaults(p: ControllerParams) -> dict:
    """The controller FMU's parameters by FMU name (``k``, ``Gamma`` — Γ's diagonal — and
    ``theta_hat0`` as lists): the defaults a controller FMU is built with
    (:func:`~ptac_cosim.fmus.targets.controller_target`) and, flattened to ``k[i]`` …, a run's
    start values (:func:`controller_start_values`)."""
    import numpy as np

    return {
        "mode": p.mode,
        "T": p.T,
        "k": list(p.k),
        "Gamma": [float(v) for v in np.diag(p.gamma_matrix)],
        "theta_hat0": list(p.theta_hat0),
        "gamma_delta": p.gamma_delta,
        "gamma_rho": p.gamma_rho,
        "eps0": p.eps0,
        "eps_decay": p.eps_decay,
        "rate_exponential": p.rate if p.mode == "exponential" else DEFAULT_RATE["exponential"],
        "rate_super_exponential": p.rate if p.mode == "super-exponential" else DEFAULT_RATE["super-exponential"],
        "delta_hat0": p.delta_hat0,
        "rho_hat0": p.rho_hat0,
        "b_lower": p.b_lower,
        "b_upper": p.b_upper,
        "b_sign": p.b_sign,
        "check_conditions": p.check_conditions,
    }


def default_discretisation(form: str) -> str:
    """The controller FMU's default discretisation: step-aware where the law allows it."""
    return "implicit" if form in ("normal", "strict-feedback") else "emulation"


def controller_start_values(p: ControllerParams) -> dict:
    """The controller FMU's parameter values (FMI names) for these controller parameters."""
    d = controller_defaults(p)
    out = {k: v for k, v in d.items() if k not in ("k", "Gamma", "theta_hat0")}
    for key in ("k", "Gamma", "theta_hat0"):
        out.update({f"{key}[{i + 1}]": v for i, v in enumerate(d[key])})
    return out


def plant_start_values(scn: Scenario) -> dict:
    """The plant FMU's parameter values (FMI names): its θ/b data (a plant from equations: its
    parameters) and x0[i]."""
    if scn.equations is not None:
        out = dict(scn.plant.data)
    else:
        out = {f.name: getattr(scn.plant, f.name) for f in fields(scn.plant)}
    out.update({f"x0[{i + 1}]": v for i, v in enumerate(scn.x0)})
    return out


def schedule_start_values(ctrl_vars: Collection[str], settings: CosimSettings) -> dict:
    """The controller FMU's start values the schedule settings imply, for the variables
    ``ctrl_vars`` the FMU has.

    * ``dtau`` and ``h_max`` for the schedules that tell the controller
      (:attr:`~ptac_cosim.config.settings.ScheduleKind.tells_controller`: τ, hinted,
      error-controlled): the controller's ``h_next`` and the step-aware law's first step
      prediction follow the schedule's settings. The fixed schedule plays a fixed-step importer
      and leaves the FMU's own defaults.
    * ``discretisation``: as asked; for the error-controlled schedule ``emulation`` unless asked
      otherwise — step doubling compares one step with two half steps after a rollback, which a
      step-aware law, predicting the length of each step, cannot tell apart.
    * ``fixed_step_guard = false`` for the error-controlled schedule: the master controls the step
      itself (and step doubling takes two equal half steps), the guard for fixed-step importers
      does not apply.

    Raises
    ------
    ConfigurationError
        A discretisation asked of a controller FMU that has none.
    """
    s = settings
    names, discretisation = set(ctrl_vars), s.discretisation
    kind = SCHEDULE_KINDS[s.schedule]
    error_controlled = kind.error_controlled
    extra: dict = {}
    if kind.tells_controller and {"dtau", "h_max"} <= names:
        extra.update(dtau=s.dtau, h_max=s.h_max)
    if discretisation is None and error_controlled and "discretisation" in names:
        discretisation = "emulation"
    if discretisation is not None:
        if "discretisation" not in names:
            raise ConfigurationError("cosim.discretisation: this controller FMU has no discretisation parameter")
        extra["discretisation"] = discretisation
    if error_controlled and "fixed_step_guard" in names:
        extra["fixed_step_guard"] = False
    return extra


def controller_starts(exp: Experiment, variables: Collection[str] | None = None) -> dict:
    """Every start value of the controller FMU for a run of ``exp``: its parameters
    (:func:`controller_start_values`), its sampling values (``[controller.sampling]``) and —
    given the FMU's ``variables`` — those its schedule implies (:func:`schedule_start_values`;
    without them, as in an SSP file, which carries its schedule itself, none).

    Raises
    ------
    ConfigurationError
        A discretisation asked of a controller FMU that has none.
    """
    scn = exp.scenario
    out = {**controller_start_values(scn.params), **scn.sampling}
    if variables is not None:
        out.update(schedule_start_values(variables, exp.settings))
    return out


def plant_starts(exp: Experiment) -> dict:
    """Every start value of the plant FMU for a run of ``exp``: the shipped or equation plant's
    data and x(0) (:func:`plant_start_values`); for a plant FMU of one's own, the scenario's
    ``[plant.start]`` values (unless ``--plant`` replaced that FMU) under the ``--set`` values
    that name its variables (:attr:`~ptac_cosim.config.experiment.Experiment.plant_starts`)."""
    scn = exp.scenario
    if exp.own_plant:
        return plant_start_values(scn)
    own = dict(scn.external.start) if scn.external is not None and exp.plant_fmu is None else {}
    return {**own, **exp.plant_starts}
