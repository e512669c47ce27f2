"""A plant FMU of one's own, as configuration: the variables a start value may be given to, and
the ``--set`` pairs that are its start values rather than the scenario's.

Only the FMU's model description is read (fmpy's ``read_model_description``): the Experiment
resolves ``--set`` names against it before any FMU is built or run.
"""

from __future__ import annotations

from pathlib import Path

from .errors import ConfigurationError, ParameterError, ScenarioError

__all__ = ["settable_variables", "split_plant_overrides"]


def settable_variables(fmu: str | Path) -> list[str]:
    """The variables of an FMU a start value can be given to (parameters and inputs).

    Parameters
    ----------
    fmu : str or Path
        The ``.fmu`` file (only its model description is read).

    Returns
    -------
    list of str
        Their names, in the model description's order.

    Raises
    ------
    ConfigurationError
        The file is not a readable FMU.
    """
    from fmpy import read_model_description

    try:
        md = read_model_description(str(fmu))
    except Exception as exc:  # noqa: BLE001 - any unreadable file is a configuration error
        raise ConfigurationError(f"{fmu} is not a readable FMU: {exc}") from None
    return [v.name for v in md.modelVariables if v.causality in ("parameter", "input")]


def split_plant_overrides(
    pairs: list, fmu: str | Path, *, external: bool, scenario_paths: list[str] | None = None
) -> tuple[list, dict]:
    """Split ``--set`` pairs into scenario overrides and start values of a plant FMU of one's own.

    A name (optionally prefixed ``plant.`` or ``plant.start.``) that is a parameter or input of
    the FMU — or, given a list of m values, the base of its ``NAME[1]..NAME[m]`` — becomes a
    start value of that FMU, checked against its model description; every other pair stays a
    scenario override. An unprefixed name that also names a scenario value outside ``[plant]``
    (``T`` of ``controller.params.T``) stays the scenario's.

    Parameters
    ----------
    pairs : list of (name, value)
    fmu : path of the plant FMU
    external : bool
        The FMU is the scenario's own ``[plant] fmu`` (then a ``plant.*`` name the FMU lacks
        is an error here; else it is left to the scenario, which refuses it for ``--plant``).
    scenario_paths : list of str, optional
        The scenario's value paths (:func:`~ptac_cosim.config.scenario.value_paths`).

    Returns
    -------
    (scenario pairs, {FMU variable: value})
    """
    names = settable_variables(fmu)
    known = set(names)
    scenario_pairs, starts = [], {}
    for name, value in pairs:
        key, qualified = name, False
        for prefix in ("plant.start.", "plant."):
            if key.startswith(prefix):
                key, qualified = key[len(prefix) :], True
                break
        parts = key.split(".")
        if not qualified and any(
            p.split(".")[-len(parts) :] == parts and not p.startswith("plant.") for p in scenario_paths or []
        ):
            scenario_pairs.append((name, value))
            continue
        indexed = sorted(
            int(v[len(key) + 1 : -1]) for v in known if v.startswith(f"{key}[") and v[len(key) + 1 : -1].isdigit()
        )
        if key in known:
            if isinstance(value, (list, dict)):
                raise ParameterError(name, value, f"must be one number (the FMU variable {key})")
            starts[key] = value
        elif indexed and isinstance(value, list):
            if len(value) != len(indexed) or indexed != list(range(1, len(indexed) + 1)):
                raise ParameterError(
                    name, value, f"must be a list of {len(indexed)} numbers (the FMU's {key}[1]..{key}[{len(indexed)}])"
                )
            starts.update({f"{key}[{i}]": v for i, v in zip(indexed, value, strict=True)})
        elif qualified and external:
            raise ScenarioError(
                f"--set {name}: the plant FMU {Path(fmu).name} has no parameter or input {key!r} "
                f"(its settable variables: {', '.join(names) or 'none'})"
            )
        else:
            scenario_pairs.append((name, value))
    return scenario_pairs, starts
