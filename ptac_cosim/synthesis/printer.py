"""Print shallow SSA graph expressions as numpy source.

Every graph node (see :mod:`ptac_cosim.synthesis.graph`) is an ``Add`` of atoms or
``c*atom`` terms, a ``Mul`` of atoms, a ``Pow`` of atoms or one whitelisted function of an
atom; atoms are symbols and numbers. That is all this printer needs to know, so it writes
plain Python with ``np.<function>`` calls and float literals (``repr`` round-trips) — or, with
``lib="math"``, ``math.<function>`` calls for the scalar evaluation of one point (Python
floats: an order of magnitude faster than numpy 0-d arrays).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import sympy

__all__ = ["Dialect", "atom_source", "number_source", "print_assignment", "print_expression", "render"]

_NUMPY_FUNCTIONS = {
    sympy.sin: "np.sin",
    sympy.cos: "np.cos",
    sympy.tan: "np.tan",
    sympy.exp: "np.exp",
    sympy.log: "np.log",
    sympy.tanh: "np.tanh",
    sympy.Abs: "np.abs",
    sympy.sign: "np.sign",
}
_MATH_FUNCTIONS = {
    sympy.sin: "math.sin",
    sympy.cos: "math.cos",
    sympy.tan: "math.tan",
    sympy.exp: "math.exp",
    sympy.log: "math.log",
    sympy.tanh: "math.tanh",
    sympy.Abs: "abs",
    sympy.sign: "_sign",
}
_LIBS = {"np": _NUMPY_FUNCTIONS, "math": _MATH_FUNCTIONS}
_HALF = sympy.Rational(1, 2)


class Dialect(NamedTuple):
    """How one target language writes the parts of a node (see :func:`render`).

    Attributes
    ----------
    literal : callable
        float → its literal, unparenthesised (may start with ``-``).
    sqrt : str
        The square-root function's name.
    power : callable
        ``(base, exponent, e)`` → the source of ``base**e`` for an exponent that is not ±1/2
        or −1 (``base`` and ``exponent`` already printed, ``e`` the sympy number).
    functions : dict
        sympy function → the name it is called by.
    """

    literal: Callable[[float], str]
    sqrt: str
    power: Callable[[str, str, sympy.Expr], str]
    functions: dict


def _python_power(base: str, exponent: str, e: sympy.Expr) -> str:
    if e.is_Integer:
        return f"{base}**{int(e)}" if e > 0 else f"{base}**({int(e)})"
    return f"{base}**{exponent}"


_DIALECTS = {
    lib: Dialect(repr, f"{lib}.sqrt", _python_power, functions) for lib, functions in _LIBS.items()
}


def number_source(value: sympy.Expr | float, dialect: Dialect) -> str:
    """A number's literal in ``dialect``, parenthesised when negative."""
    text = dialect.literal(float(value))
    return f"({text})" if text.startswith("-") else text


def _atom(a: sympy.Expr, dialect: Dialect) -> str:
    return a.name if a.is_Symbol else number_source(a, dialect)


def atom_source(a: sympy.Expr) -> str:
    """Python source of an atom: a symbol's name or its float literal."""
    return _atom(a, _DIALECTS["np"])


def _term(term: sympy.Expr, literal: Callable[[float], str]) -> tuple[bool, str]:
    """(negative, body) of an Add term: an atom or number*atom."""
    if term.is_Number:
        return bool(term < 0), literal(abs(float(term)))
    if term.is_Mul:
        coeff, atom = term.args
        magnitude = abs(coeff)
        body = atom.name if magnitude == 1 else f"{literal(float(magnitude))}*{atom.name}"
        return bool(coeff < 0), body
    return False, term.name


def render(expr: sympy.Expr, dialect: Dialect) -> str:
    """Source of one shallow graph expression (see :mod:`.graph`) in ``dialect``.

    The one walk over the node shapes both printers share (this module's Python and
    :mod:`.cprinter`'s C), so that both write the same operations in the same order.

    Raises
    ------
    TypeError
        For an expression that is not a shallow graph node.
    """
    if expr.is_Symbol or expr.is_Number:
        return _atom(expr, dialect)
    if expr.is_Add:
        parts = []
        for i, (negative, body) in enumerate(_term(t, dialect.literal) for t in expr.args):
            if i == 0:
                parts.append(f"-{body}" if negative else body)
            else:
                parts.append(f" - {body}" if negative else f" + {body}")
        return "".join(parts)
    if expr.is_Mul:
        coeff, factors = expr.as_coeff_mul()
        body = "*".join(_atom(f, dialect) for f in factors)
        if coeff == 1:
            return body
        if coeff == -1:
            return f"-{body}"
        return f"{number_source(coeff, dialect)}*{body}"
    if expr.is_Pow:
        base, exponent = (_atom(a, dialect) for a in expr.args)
        e = expr.args[1]
        if e == _HALF:
            return f"{dialect.sqrt}({base})"
        if e == -_HALF:
            return f"1.0/{dialect.sqrt}({base})"
        if e == -1:
            return f"1.0/{base}"
        return dialect.power(base, exponent, e)
    name = dialect.functions.get(expr.func)
    if name is None:
        raise TypeError(f"cannot print {expr}")
    return f"{name}({_atom(expr.args[0], dialect)})"


def print_expression(expr: sympy.Expr, lib: str = "np") -> str:
    """Python source of one shallow graph expression (see :mod:`.graph`).

    ``lib`` is ``"np"`` (numpy, any shape) or ``"math"`` (Python floats; ``sign`` prints as
    ``_sign``, which the module defines).
    """
    return render(expr, _DIALECTS[lib])


def print_assignment(symbol: sympy.Symbol, expr: sympy.Expr, lib: str = "np") -> str:
    """``v_k = <source>`` (see :func:`print_expression`)."""
    return f"{symbol.name} = {print_expression(expr, lib)}"
