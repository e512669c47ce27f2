"""The variable table of each FMU kind: the one source of both targets' interfaces.

A :class:`VariableTable` lists an FMU's variables in value-reference order, each with its
name, FMI type, causality, variability, initial, start, unit, bounds and description.
:mod:`ptac_cosim.fmus.build` computes it from an FMU's configuration and ships it in the FMU's
JSON configuration (key ``variables``); the pythonfmu adapters register their variables from
it (same names, order and value references), and the native target writes its
modelDescription.xml and its C variable table from it. So the two targets' interfaces are
identical by construction, with two documented differences that pythonfmu 0.7 forces
(:meth:`VariableTable.for_pythonfmu`):

* an ``Enumeration`` (``mode``, ``discretisation``) is a ``String`` there (its start the item
  name), since pythonfmu has no Enumeration;
* every output is ``initial="exact"`` with a start value there (pythonfmu writes a start
  value for every variable, which ``initial="calculated"`` forbids); natively the outputs are
  ``initial="calculated"``: their values after initialization follow from the parameters and
  inputs, not from a start value.

The table is plain data (JSON round trip: :meth:`VariableTable.to_json` /
:meth:`VariableTable.from_json`); this module imports nothing but the standard library.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace

__all__ = [
    "Variable",
    "EnumType",
    "VariableTable",
    "TYPES",
    "controller_table",
    "plant_table",
    "MODE_TYPE",
    "DISCRETISATION_TYPE",
]

#: The FMI 2.0 variable types.
TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration")


@dataclass(frozen=True)
class EnumType:
    """An Enumeration type (``TypeDefinitions/SimpleType``): its name and items.

    Parameters
    ----------
    name : str
        The declared type's name (e.g. ``"Mode"``).
    items : tuple of str
        The item names; item ``i`` has the value ``i`` (the codes of the C headers,
        ``PTAC_MODE_*``, ``PTAC_DISC_*``).
    description : str
    """

    name: str
    items: tuple[str, ...]
    description: str = ""

    def value(self, item: str) -> int:
        """The value of an item (ValueError naming the type and its items if unknown)."""
        try:
            return self.items.index(item)
        except ValueError:
            raise ValueError(f"{item!r} is not an item of {self.name} ({', '.join(self.items)})") from None


#: The convergence modes (core.gains.MODES order = PTAC_MODE_* of ptac_ctrl.h).
MODE_TYPE = EnumType(
    "Mode", ("prescribed", "exponential", "super-exponential", "asymptotic"), "convergence mode of mu(t)"
)
#: The discretisations (core.sampled.DISCRETISATIONS order = PTAC_DISC_* of ptac_ctrl.h).
DISCRETISATION_TYPE = EnumType("Discretisation", ("implicit", "emulation"), "how the law is sampled")


@dataclass(frozen=True)
class Variable:
    """One FMI variable.

    ``vr`` is its value reference (its index in the table). ``start`` is the start value:
    for an Enumeration the item name; for an output the value it reads before
    initialization (written as ``start`` only where ``initial`` is ``exact``).
    ``depends`` names, for an output, the inputs it depends on directly (ModelStructure).
    """

    name: str
    type: str
    causality: str
    variability: str
    vr: int
    start: float | int | bool | str | None = None
    initial: str | None = None
    unit: str | None = None
    min: float | None = None
    max: float | None = None
    description: str = ""
    declared_type: str | None = None
    depends: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.type not in TYPES:
            raise ValueError(f"variable {self.name}: unknown type {self.type!r}")
        if (self.type == "Enumeration") != (self.declared_type is not None):
            raise ValueError(f"variable {self.name}: an Enumeration (and only one) names its declared type")


@dataclass(frozen=True)
class VariableTable:
    """The variables of one FMU, in value-reference order, and the Enumeration types they use."""

    kind: str  # "controller" | "plant"
    variables: tuple[Variable, ...]
    types: tuple[EnumType, ...] = ()

    def __post_init__(self) -> None:
        for i, var in enumerate(self.variables):
            if var.vr != i:
                raise ValueError(f"variable {var.name}: value reference {var.vr}, expected {i}")
        names = [v.name for v in self.variables]
        if len(set(names)) != len(names):
            raise ValueError("variable names are not unique")
        known = {t.name for t in self.types}
        for var in self.variables:
            if var.declared_type is not None and var.declared_type not in known:
                raise ValueError(f"variable {var.name}: unknown type {var.declared_type}")

    def __getitem__(self, name: str) -> Variable:
        for var in self.variables:
            if var.name == name:
                return var
        raise KeyError(f"no variable {name!r}")

    def names(self, causality: str | None = None) -> list[str]:
        """Variable names (of one causality, if given), in value-reference order."""
        return [v.name for v in self.variables if causality is None or v.causality == causality]

    def enum_type(self, name: str) -> EnumType:
        """The Enumeration type ``name``."""
        for t in self.types:
            if t.name == name:
                return t
        raise KeyError(f"no type {name!r}")

    @property
    def units(self) -> list[str]:
        """Every unit used, sorted."""
        return sorted({v.unit for v in self.variables if v.unit})

    def for_pythonfmu(self) -> VariableTable:
        """This table as pythonfmu 0.7 can declare it (module docstring): Enumerations as
        Strings, outputs ``initial="exact"``."""
        out = []
        for var in self.variables:
            if var.type == "Enumeration":
                var = replace(var, type="String", declared_type=None)
            if var.causality == "output":
                var = replace(var, initial="exact")
            out.append(var)
        return replace(self, variables=tuple(out), types=())

    # ------------------------------------------------------------------ JSON
    def to_json(self) -> dict:
        """The table as JSON-ready plain data (the ``variables`` entry of an FMU's configuration)."""
        return {
            "kind": self.kind,
            "types": [{**asdict(t), "items": list(t.items)} for t in self.types],
            "variables": [
                {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(var).items()} for var in self.variables
            ],
        }

    @classmethod
    def from_json(cls, data: dict) -> VariableTable:
        """The table :meth:`to_json` returned."""
        types = tuple(EnumType(t["name"], tuple(t["items"]), t.get("description", "")) for t in data["types"])
        variables = tuple(Variable(**{**v, "depends": tuple(v.get("depends", ()))}) for v in data["variables"])
        return cls(data["kind"], variables, types)


# ---------------------------------------------------------------------------- the tables
#: Units of the controller's parameters (the rest are dimensionless numbers without a unit).
_CONTROLLER_UNITS = {
    "T": "s",
    "eps_decay": "1/s",
    "rate_exponential": "1/s",
    "rate_super_exponential": "1/s",
    "h_max": "s",
}
#: Units of a plant's states, input and data, by plant (a plant not listed has none).
PLANT_UNITS = {
    "wing-rock": {
        "states": ("rad", "rad/s"),
        "u": "1",
        "omega": "rad/s",
        "theta1": "1/s2",
        "theta2": "1/s",
        "a_theta": "1",
        "b0": "rad/s2",
        "b_amp": "rad/s2",
    },
}
_ENUM_PARAMS = {"mode": MODE_TYPE, "discretisation": DISCRETISATION_TYPE}


def _fmi_type(value) -> str:
    if isinstance(value, bool):
        return "Boolean"
    if isinstance(value, int):
        return "Integer"
    if isinstance(value, str):
        return "String"
    return "Real"


def _parameter(vr: int, name: str, value, doc: str | None, unit: str | None = None) -> Variable:
    enum = _ENUM_PARAMS.get(name)
    kind = "Enumeration" if enum is not None else _fmi_type(value)
    if enum is not None:
        enum.value(str(value))  # the default must be an item
    start = (
        value if kind in ("Boolean", "String", "Enumeration") else (int(value) if kind == "Integer" else float(value))
    )
    return Variable(
        name,
        kind,
        "parameter",
        "fixed",
        vr,
        start=start,
        unit=unit,
        description=doc or "",
        declared_type=enum.name if enum is not None else None,
    )


def controller_table(config: dict, step_defaults: dict) -> VariableTable:
    """The variable table of a controller FMU.

    Parameters
    ----------
    config : dict
        The controller FMU's configuration (``fmus.targets.controller_target``): ``n``, ``q``,
        ``defaults``, ``outputs`` (name, description) and ``docs``.
    step_defaults : dict
        The sampling parameters and their defaults (``core.sampled.SamplingParams``), in
        declaration order; ``config["defaults"]`` may override them.

    Returns
    -------
    VariableTable
        Parameters (mode, T, k[i], Gamma[j], theta_hat0[j], the scalar parameters, b_sign,
        check_conditions, the sampling parameters), inputs x1..xn, then the outputs, in the
        order the pythonfmu FMU has always had.
    """
    n, q, d, docs = int(config["n"]), int(config["q"]), config["defaults"], config["docs"]
    values: dict = {"mode": str(d["mode"]), "T": float(d["T"])}
    values.update({f"k[{i + 1}]": float(d["k"][i]) for i in range(n)})
    values.update({f"Gamma[{j + 1}]": float(d["Gamma"][j]) for j in range(q)})
    values.update({f"theta_hat0[{j + 1}]": float(d["theta_hat0"][j]) for j in range(q)})
    for name in (
        "gamma_delta",
        "gamma_rho",
        "eps0",
        "eps_decay",
        "rate_exponential",
        "rate_super_exponential",
        "delta_hat0",
        "rho_hat0",
        "b_lower",
        "b_upper",
    ):
        values[name] = float(d[name])
    values["b_sign"] = int(d["b_sign"])
    values["check_conditions"] = bool(d.get("check_conditions", True))
    values.update({k: type(v)(d.get(k, v)) for k, v in step_defaults.items()})
    variables = [
        _parameter(vr, name, value, docs.get(name), _CONTROLLER_UNITS.get(name))
        for vr, name, value in zip(range(len(values)), values, values.values(), strict=True)
    ]
    inputs = [f"x{i + 1}" for i in range(n)]
    for i, name in enumerate(inputs):
        variables.append(
            Variable(
                name,
                "Real",
                "input",
                "continuous",
                len(variables),
                start=0.0,
                description=f"measured state x{i + 1}",
            )
        )
    starts = {f"theta_hat_{j + 1}": values[f"theta_hat0[{j + 1}]"] for j in range(q)}
    starts.update({"delta_hat": values["delta_hat0"], "rho_hat": values["rho_hat0"], "h_next": values["h_max"]})
    out_units = {"h_next": "s"}
    for name, doc in config["outputs"]:
        variables.append(
            Variable(
                name,
                "Real",
                "output",
                "continuous",
                len(variables),
                start=float(starts.get(name, 0.0)),
                initial="calculated",
                unit=out_units.get(name),
                description=doc,
                depends=tuple(inputs),  # the sampled law reads x at the sample (and refuses a non-finite x)
            )
        )
    types = tuple(t for t in (MODE_TYPE, DISCRETISATION_TYPE) if any(v.declared_type == t.name for v in variables))
    return VariableTable("controller", tuple(variables), types)


def plant_table(config: dict) -> VariableTable:
    """The variable table of a plant FMU.

    Parameters
    ----------
    config : dict
        The plant FMU's configuration (``fmus.targets.plant_target``): ``plant``, ``params``,
        ``x0`` and ``docs``.

    Returns
    -------
    VariableTable
        Parameters x0[i] and the plant data (sorted by name, as the pythonfmu FMU has always
        had them), the input u, the outputs x1..xn (no direct dependency on u).
    """
    units = PLANT_UNITS.get(config["plant"], {})
    states = units.get("states", ())
    x0 = [float(v) for v in config["x0"]]
    variables = [
        Variable(
            f"x0[{i + 1}]",
            "Real",
            "parameter",
            "fixed",
            i,
            start=v,
            unit=states[i] if states else None,
            description=f"initial state x{i + 1}(0)",
        )
        for i, v in enumerate(x0)
    ]
    for name in sorted(config["params"]):
        variables.append(
            Variable(
                name,
                "Real",
                "parameter",
                "fixed",
                len(variables),
                start=float(config["params"][name]),
                unit=units.get(name),
                description=config["docs"].get(name, ""),
            )
        )
    # a plant from equations names its input (and may name its outputs: outputs[j] is state output_states[j])
    inp = config.get("input", "u")
    variables.append(
        Variable(
            inp,
            "Real",
            "input",
            "continuous",
            len(variables),
            start=0.0,
            unit=units.get("u"),
            description=f"control input {inp} (held over the step)",
        )
    )
    outputs = config.get("outputs") or [f"x{i + 1}" for i in range(len(x0))]
    order = config.get("output_states") or list(range(len(x0)))
    for name, i in zip(outputs, order, strict=True):
        v = x0[i]
        variables.append(
            Variable(
                name,
                "Real",
                "output",
                "continuous",
                len(variables),
                start=v,
                initial="calculated",
                unit=states[i] if states else None,
                description=f"state {name}",
            )
        )
    return VariableTable("plant", tuple(variables))
