"""Print shallow SSA graph expressions as C99.

The C twin of :mod:`ptac_cosim.synthesis.printer`: the same node shapes (an ``Add`` of atoms
or ``c*atom`` terms, a ``Mul`` of atoms, a ``Pow`` of atoms, one whitelisted function of an
atom), printed as the same operations in the same order, so that the C unit and the Python
point function (``lib="math"``) evaluate one and the same sequence of IEEE operations:

* literals are ``repr(float)`` (the shortest round-tripping decimal, a valid C double
  literal), with ``.0`` kept for integers and negative literals parenthesised;
* Python's float ``a**b`` is C's ``pow(a, b)`` (CPython's ``float.__pow__`` calls ``pow``);
  ``x**(1/2)`` stays ``sqrt(x)``, ``x**(-1/2)`` ``1.0/sqrt(x)`` and ``x**(-1)`` ``1.0/x``
  exactly as the Python printer writes them;
* ``Abs`` is ``fabs`` and ``sign`` the helper :data:`SIGN_FUNCTION` (defined by the unit,
  :data:`SIGN_DEFINITION`), which, like the Python module's ``_sign``, gives 0 for nan.
"""

from __future__ import annotations

import math

import sympy

from .printer import Dialect, number_source, render

__all__ = [
    "C_DIALECT",
    "SIGN_DEFINITION",
    "SIGN_FUNCTION",
    "c_assignment",
    "c_atom",
    "c_expression",
    "c_number",
    "uses_sign",
]

SIGN_FUNCTION = "ptac_law_sign"
"""Name of the sign helper that printed code calls."""

SIGN_DEFINITION = f"""static double {SIGN_FUNCTION}(double v)
{{
    return (double)((v > 0.0) - (v < 0.0));
}}
"""
"""C definition of the sign helper (emit it only where :func:`uses_sign`: an unused static
function draws a warning)."""

_C_FUNCTIONS = {
    sympy.sin: "sin",
    sympy.cos: "cos",
    sympy.tan: "tan",
    sympy.exp: "exp",
    sympy.log: "log",
    sympy.tanh: "tanh",
    sympy.Abs: "fabs",
    sympy.sign: SIGN_FUNCTION,
}


def _literal(value: float) -> str:
    """A C double literal of ``value``, unparenthesised (may start with ``-``)."""
    if math.isnan(value):
        return "NAN"
    if math.isinf(value):
        return "HUGE_VAL" if value > 0 else "-HUGE_VAL"
    return repr(value)  # '0.1', '2.0', '1e-05', '1e+22': all C double literals


def _c_power(base: str, exponent: str, e: sympy.Expr) -> str:
    return f"pow({base}, {exponent})"  # an integer exponent prints as a double: x**2 -> pow(x, 2.0)


#: The C99 dialect of the shared node printer (:func:`~.printer.render`).
C_DIALECT = Dialect(_literal, "sqrt", _c_power, _C_FUNCTIONS)


def c_number(value: sympy.Expr | float) -> str:
    """C source of a number: the double ``float(value)``, parenthesised when negative.

    Parameters
    ----------
    value : sympy.Expr or float
        A sympy number (or a Python float).

    Returns
    -------
    str
        ``repr(float(value))`` (``HUGE_VAL``/``NAN`` for non-finite values), e.g. ``2.0``,
        ``(-0.5)``, ``1e-05``.
    """
    return number_source(value, C_DIALECT)


def c_atom(atom: sympy.Expr) -> str:
    """C source of an atom: a symbol's name or :func:`c_number`.

    Parameters
    ----------
    atom : sympy.Expr
        A sympy Symbol or Number.

    Returns
    -------
    str
    """
    return atom.name if atom.is_Symbol else c_number(atom)


def c_expression(expr: sympy.Expr) -> str:
    """C99 source of one shallow graph expression (see :mod:`.graph`).

    Parameters
    ----------
    expr : sympy.Expr
        An atom, an ``Add`` of atoms or ``c*atom`` terms, a ``Mul`` or ``Pow`` of atoms, or a
        whitelisted function (sin cos tan exp log tanh Abs sign) of an atom.

    Returns
    -------
    str
        An expression over ``<math.h>`` and :data:`SIGN_FUNCTION` that evaluates the same
        operations, in the same order, as :func:`~.printer.print_expression` with
        ``lib="math"``.

    Raises
    ------
    TypeError
        For any other expression.
    """
    return render(expr, C_DIALECT)


def c_assignment(symbol: sympy.Symbol, expr: sympy.Expr) -> str:
    """``const double v_k = <source>;`` (see :func:`c_expression`).

    Parameters
    ----------
    symbol : sympy.Symbol
        The node symbol (a valid C identifier, ``v<k>``).
    expr : sympy.Expr
        Its shallow expression.

    Returns
    -------
    str
    """
    return f"const double {symbol.name} = {c_expression(expr)};"


def uses_sign(expr: sympy.Expr) -> bool:
    """Whether :func:`c_expression` of ``expr`` calls :data:`SIGN_FUNCTION`.

    Parameters
    ----------
    expr : sympy.Expr
        A shallow graph expression.

    Returns
    -------
    bool
    """
    return expr.func is sympy.sign
