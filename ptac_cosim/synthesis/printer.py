"""Print shallow SSA graph expressions as numpy source.

Every graph node (see :mod:`ptac_cosim.synthesis.graph`) is an ``Add`` of atoms or
``c*atom`` terms, a ``Mul`` of atoms, a ``Pow`` of atoms or one whitelisted function of an
atom; atoms are symbols and numbers. That is all this printer needs to know, so it writes
plain Python with ``np.<function>`` calls and float literals (``repr`` round-trips) — or, with
``lib="math"``, ``math.<function>`` calls for the scalar evaluation of one point (Python
floats: an order of magnitude faster than numpy 0-d arrays).
"""

from __future__ import annotations

import sympy

__all__ = ["atom_source", "print_assignment", "print_expression"]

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


def _number(value: sympy.Expr) -> str:
    text = repr(float(value))
    return f"({text})" if text.startswith("-") else text


def atom_source(a: sympy.Expr) -> str:
    return a.name if a.is_Symbol else _number(a)


def _term(term: sympy.Expr) -> tuple[bool, str]:
    """(negative, body) of an Add term: an atom or number*atom."""
    if term.is_Number:
        return bool(term < 0), repr(abs(float(term)))
    if term.is_Mul:
        coeff, atom = term.args
        magnitude = abs(coeff)
        body = atom.name if magnitude == 1 else f"{repr(float(magnitude))}*{atom.name}"
        return bool(coeff < 0), body
    return False, term.name


def print_expression(expr: sympy.Expr, lib: str = "np") -> str:
    """Python source of one shallow graph expression (see :mod:`.graph`).

    ``lib`` is ``"np"`` (numpy, any shape) or ``"math"`` (Python floats; ``sign`` prints as
    ``_sign``, which the module defines).
    """
    functions = _LIBS[lib]
    if expr.is_Symbol or expr.is_Number:
        return atom_source(expr)
    if expr.is_Add:
        parts = []
        for i, (negative, body) in enumerate(map(_term, expr.args)):
            if i == 0:
                parts.append(f"-{body}" if negative else body)
            else:
                parts.append(f" - {body}" if negative else f" + {body}")
        return "".join(parts)
    if expr.is_Mul:
        coeff, factors = expr.as_coeff_mul()
        body = "*".join(atom_source(f) for f in factors)
        if coeff == 1:
            return body
        if coeff == -1:
            return f"-{body}"
        return f"{_number(coeff)}*{body}"
    if expr.is_Pow:
        base, exponent = (atom_source(a) for a in expr.args)
        e = expr.args[1]
        if e == _HALF:
            return f"{lib}.sqrt({base})"
        if e == -_HALF:
            return f"1.0/{lib}.sqrt({base})"
        if e == -1:
            return f"1.0/{base}"
        if e.is_Integer:
            return f"{base}**{int(e)}" if e > 0 else f"{base}**({int(e)})"
        return f"{base}**{exponent}"
    name = functions.get(expr.func)
    if name is None:
        raise TypeError(f"cannot print {expr}")
    return f"{name}({atom_source(expr.args[0])})"


def print_assignment(symbol: sympy.Symbol, expr: sympy.Expr, lib: str = "np") -> str:
    """``v_k = <source>`` (see :func:`print_expression`)."""
    return f"{symbol.name} = {print_expression(expr, lib)}"
