"""A plant given by its equations (``[plant] states = ...``): validated without sympy.

A scenario may write its plant as equations instead of naming a shipped model::

    [plant]
    states = ["phi", "p"]            # the state names, in the controller's order x1..xn
    inputs = ["delta"]               # the one control input (default ["u"])
    outputs = ["phi", "p"]           # what the plant outputs: every state, in order (default: states)
    x0 = [0.2, 0.0]
    [plant.parameters]               # names and values (the FMU's parameters)
    a = -26.6667
    b0 = 2.0
    omega = 3.0
    [plant.equations]                # x_i' = ..., one per state
    phi = "p"
    p = "(b0 + 0.2*sign(sin(omega*t))*cos(t))*delta + a*phi"

The right-hand sides are in the regressors' safe expression language
(:mod:`ptac_cosim.synthesis.syntax`: ``+ - * / **``, ``sin cos tan exp log sqrt tanh abs
sign``) over the state names, the input, the parameters and the time ``t``. ``sign(g)`` and
``abs(g)`` of any argument g switch where g changes sign: the generated plant
(:mod:`.plant_codegen`) lists each switching argument, and the integrators locate its sign
changes as events and integrate each smooth piece with the signs frozen
(:mod:`ptac_cosim.core.equations`).

:class:`PlantEquations` checks every name and expression here, without sympy, so a bad plant
is one line before anything is built; its :meth:`~PlantEquations.spec_hash` names the
generated modules (parameter *values* are not part of it: they are the FMU's parameters).
"""

from __future__ import annotations

import hashlib
import keyword
import math
import re
from dataclasses import dataclass

from ..core.errors import ExpressionError, ParameterError
from .syntax import FUNCTIONS, canonical_text, check_expression

__all__ = ["PlantEquations", "PLANT_EQUATIONS_VERSION", "EQUATION_KEYS", "is_equations_table"]

PLANT_EQUATIONS_VERSION = "2"
"""Version of the generated plant code (part of the hash: a change regenerates every plant)."""

#: The keys of a ``[plant]`` table given by equations.
EQUATION_KEYS = ("states", "inputs", "outputs", "parameters", "equations", "x0", "name")
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
#: Names a plant may not use: the time, the functions, and what the generated code defines.
_RESERVED = {"t", "np", "math", *FUNCTIONS}
#: Most states a generated plant may have (the native integrator's fixed work arrays).
MAX_STATES = 32


def is_equations_table(table: dict) -> bool:
    """Whether a ``[plant]`` table gives its plant by equations (it has ``equations``)."""
    return isinstance(table, dict) and "equations" in table


def _names(key: str, value: object) -> tuple[str, ...]:
    if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
        raise ParameterError(f"plant.{key}", value, "must be a non-empty list of names")
    for name in value:
        if not _NAME.fullmatch(name) or keyword.iskeyword(name):
            raise ParameterError(f"plant.{key}", name, "must be an identifier (letters, digits, _)")
        if name in _RESERVED:
            raise ParameterError(f"plant.{key}", name, f"is reserved ({', '.join(sorted(_RESERVED))})")
    dup = sorted({v for v in value if value.count(v) > 1})
    if dup:
        raise ParameterError(f"plant.{key}", dup[0], "is given twice")
    return tuple(value)


@dataclass(frozen=True)
class PlantEquations:
    """A plant from equations, validated.

    Attributes
    ----------
    name : str
        For the FMU's model name and the messages.
    states : tuple of str
        State names, in the controller's order (state i feeds the controller's x_i).
    input : str
        The control input's name.
    outputs : tuple of str
        The plant's outputs: every state, in order (full-state feedback); the FMU names them
        x1..xn after the controller's inputs (its input keeps the equations' name).
    parameters : tuple of (str, float)
        Parameter names and values, in the file's order.
    equations : tuple of str
        The right-hand side of each state, in ``states`` order.
    x0 : tuple of float
        The initial state.
    """

    name: str
    states: tuple[str, ...]
    input: str
    outputs: tuple[str, ...]
    parameters: tuple[tuple[str, float], ...]
    equations: tuple[str, ...]
    x0: tuple[float, ...]

    @property
    def n(self) -> int:
        return len(self.states)

    @property
    def parameter_names(self) -> tuple[str, ...]:
        return tuple(name for name, _ in self.parameters)

    @property
    def values(self) -> dict[str, float]:
        """The parameters' values by name."""
        return dict(self.parameters)

    @property
    def names(self) -> tuple[str, ...]:
        """Every name the equations may use: states, input, parameters and ``t``."""
        return (*self.states, self.input, *self.parameter_names, "t")

    @classmethod
    def from_table(cls, table: dict, *, name: str = "plant") -> PlantEquations:
        """Read and check a ``[plant]`` table given by equations (see the module docstring).

        Raises
        ------
        ParameterError
            A bad name, a missing or extra equation, a non-finite value, ``outputs`` that are
            not the states, a wrong ``x0`` — naming the key, the value and the rule.
        ExpressionError
            A right-hand side outside the expression language (naming the token).
        """
        unknown = sorted(set(table) - set(EQUATION_KEYS))
        if unknown:
            raise ParameterError(
                f"plant.{unknown[0]}",
                table[unknown[0]],
                f"unknown key of a plant from equations (known: {', '.join(EQUATION_KEYS)})",
            )
        if "states" not in table:
            raise ParameterError("plant.states", None, "a plant from equations needs its list of states")
        states = _names("states", table["states"])
        if len(states) > MAX_STATES:
            raise ParameterError("plant.states", list(states), f"at most {MAX_STATES} states")
        inputs = _names("inputs", table.get("inputs", ["u"]))
        if len(inputs) != 1:
            raise ParameterError("plant.inputs", list(inputs), "must name exactly one input (the controller's u)")
        outputs = _names("outputs", table.get("outputs", list(states)))
        if outputs != states:
            raise ParameterError(
                "plant.outputs", list(outputs), f"must be the states in their order (the controller measures them all: "
                f"{list(states)})"
            )
        params = table.get("parameters", {})
        if not isinstance(params, dict):
            raise ParameterError("plant.parameters", params, "must be a table of name = value")
        pnames = _names("parameters", list(params)) if params else ()
        values = []
        for key in pnames:
            value = params[key]
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
                raise ParameterError(f"plant.parameters.{key}", value, "must be a finite number")
            values.append((key, float(value)))
        clash = sorted(set(states) & {*inputs, *pnames} | set(inputs) & set(pnames))
        if clash:
            raise ParameterError("plant", clash[0], "names a state, the input or a parameter twice")
        eqs = table["equations"]
        if not isinstance(eqs, dict):
            raise ParameterError("plant.equations", eqs, 'must be a table of state = "right-hand side"')
        extra = sorted(set(eqs) - set(states))
        if extra:
            raise ParameterError(f"plant.equations.{extra[0]}", eqs[extra[0]], f"is not a state ({', '.join(states)})")
        missing = [s for s in states if s not in eqs]
        if missing:
            raise ParameterError(f"plant.equations.{missing[0]}", None, "missing: every state needs its x' = ...")
        allowed = (*states, inputs[0], *pnames, "t")
        texts = []
        for s in states:
            text = eqs[s]
            if not isinstance(text, str):
                raise ParameterError(f"plant.equations.{s}", text, "must be a string (an expression)")
            try:
                check_expression(text, len(states), allowed)
            except ExpressionError as exc:
                raise ExpressionError(
                    expression=f"{s}' = {exc.expression}", token=exc.token, reason=exc.reason
                ) from None
            texts.append(text)
        x0 = table.get("x0", [0.0] * len(states))
        if not isinstance(x0, list) or len(x0) != len(states):
            raise ParameterError("plant.x0", x0, f"must be a list of n = {len(states)} numbers")
        x0v = []
        for i, v in enumerate(x0, start=1):
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ParameterError(f"plant.x0[{i}]", v, "must be finite")
            x0v.append(float(v))
        return cls(
            name=str(table.get("name", name)),
            states=states,
            input=inputs[0],
            outputs=outputs,
            parameters=tuple(values),
            equations=tuple(texts),
            x0=tuple(x0v),
        )

    def with_values(self, values: dict) -> PlantEquations:
        """The same plant with other parameter values (unknown names refused)."""
        unknown = sorted(set(values) - set(self.parameter_names))
        if unknown:
            raise ParameterError(
                unknown[0],
                values[unknown[0]],
                f"unknown plant parameter (known: {', '.join(self.parameter_names) or 'none'})",
            )
        merged = {**self.values, **{k: float(v) for k, v in values.items()}}
        return PlantEquations(
            self.name, self.states, self.input, self.outputs, tuple(merged.items()), self.equations, self.x0
        )

    def spec_hash(self) -> str:
        """SHA-256 of what the generated code depends on: the names and the canonical right-hand
        sides (not the parameter values, not x0, not the name), with the generator's version."""
        h = hashlib.sha256()
        parts = [
            PLANT_EQUATIONS_VERSION,
            ",".join(self.states),
            self.input,
            ",".join(self.outputs),
            ",".join(self.parameter_names),
            *(canonical_text(e) for e in self.equations),
        ]
        h.update("\n".join(parts).encode())
        return h.hexdigest()

    def to_dict(self) -> dict:
        """The table :meth:`from_table` reads (for an FMU's configuration and the records)."""
        return {
            "name": self.name,
            "states": list(self.states),
            "inputs": [self.input],
            "outputs": list(self.outputs),
            "parameters": dict(self.parameters),
            "equations": dict(zip(self.states, self.equations, strict=True)),
            "x0": list(self.x0),
        }
