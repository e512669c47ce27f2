"""Safe parsing of regressor expressions into sympy (build time only).

The text is first checked against the whitelist of :mod:`ptac_cosim.synthesis.syntax` (on the
AST, nothing evaluated); the sympy expression is then built node by node from the tree with
``sympy.Symbol``, ``sympy.Integer``, ``sympy.Float`` and the whitelisted sympy functions.
``eval``, ``sympify`` and ``parse_expr`` are never applied to the user's text.
"""

from __future__ import annotations

import ast
import math
from collections.abc import Callable

import sympy

from ..core.errors import ExpressionError
from .syntax import check_expression, children

__all__ = ["FUNCTION_MAP", "MAX_EXPONENT", "parse_expression", "state_symbol"]

MAX_EXPONENT = 1000
"""Largest admitted magnitude of a constant exponent (guards exact big-number arithmetic)."""

FUNCTION_MAP: dict[str, Callable[[sympy.Expr], sympy.Expr]] = {
    "sin": sympy.sin,
    "cos": sympy.cos,
    "tan": sympy.tan,
    "exp": sympy.exp,
    "log": sympy.log,
    "sqrt": sympy.sqrt,
    "tanh": sympy.tanh,
    "abs": sympy.Abs,
    "sign": sympy.sign,
}
"""Whitelisted function names and the sympy functions they build."""

_NON_FINITE = (sympy.zoo, sympy.oo, -sympy.oo, sympy.nan, sympy.I)


def state_symbol(i: int) -> sympy.Symbol:
    """The sympy symbol of state ``x<i>`` (real), as used by :func:`parse_expression`."""
    return sympy.Symbol(f"x{i}", real=True)


class _Builder:
    """Builds sympy from a tree that :func:`check_expression` admitted."""

    def __init__(self, text: str, symbols: dict[str, sympy.Symbol] | None = None) -> None:
        self.text = text
        self.symbols = symbols

    def fail(self, node: ast.AST, reason: str) -> ExpressionError:
        token = ast.get_source_segment(self.text, node) or type(node).__name__
        return ExpressionError(expression=self.text, token=token, reason=reason)

    def build(self, root: ast.AST) -> sympy.Expr:
        """Post-order over the tree with an explicit stack (no recursion)."""
        done: dict[int, sympy.Expr] = {}
        stack: list[tuple[ast.AST, bool]] = [(root, False)]
        while stack:
            node, ready = stack.pop()
            operands = children(node)
            if not ready and operands:
                stack.append((node, True))
                stack.extend((c, False) for c in reversed(operands))
                continue
            result = self._combine(node, [done.pop(id(c)) for c in operands])
            self._check_real_finite(node, result)
            done[id(node)] = result
        return done[id(root)]

    def _combine(self, node: ast.AST, operands: list[sympy.Expr]) -> sympy.Expr:
        if isinstance(node, ast.Constant):
            value = node.value
            return sympy.Integer(value) if type(value) is int else sympy.Float(value)
        if isinstance(node, ast.Name):
            if self.symbols is not None:
                return self.symbols[node.id]
            return state_symbol(int(node.id[1:]))
        if isinstance(node, ast.UnaryOp):
            (operand,) = operands
            return -operand if isinstance(node.op, ast.USub) else operand
        if isinstance(node, ast.BinOp):
            return self._binop(node, *operands)
        if isinstance(node, ast.Call):
            return FUNCTION_MAP[node.func.id](operands[0])
        raise self.fail(node, f"construct {type(node).__name__} is not allowed")  # unreachable

    def _binop(self, node: ast.BinOp, left: sympy.Expr, right: sympy.Expr) -> sympy.Expr:
        op = node.op
        if isinstance(op, ast.Add):
            return left + right
        if isinstance(op, ast.Sub):
            return left - right
        if isinstance(op, ast.Mult):
            return left * right
        if isinstance(op, ast.Div):
            return left / right
        if right.is_Number and abs(right) > MAX_EXPONENT:
            raise self.fail(node, f"constant exponent larger than {MAX_EXPONENT} in magnitude")
        if left.is_Number and left < 0 and not right.is_Integer:
            raise self.fail(node, "negative constant base needs an integer exponent (else not real)")
        return sympy.Pow(left, right)

    def _check_real_finite(self, node: ast.AST, expr: sympy.Expr) -> None:
        if expr.has(*_NON_FINITE):
            raise self.fail(node, "subexpression is not a finite real (e.g. 1/0, log(0), sqrt(-1))")
        if expr.is_Number:
            constants = [expr]
        elif expr.free_symbols:
            constants = list(expr.atoms(sympy.Number))
        else:  # a constant such as sqrt(2) or exp(3): evaluate it numerically to check it
            value = expr.evalf(30)
            if not value.is_real:
                raise self.fail(node, "constant subexpression is not real")
            constants = [value]
        for constant in constants:
            try:
                finite = math.isfinite(float(constant))
            except (OverflowError, TypeError):
                finite = False
            if not finite:
                raise self.fail(node, "constant out of the finite float range")


def parse_expression(text: str, n: int, symbols: dict[str, sympy.Symbol] | None = None) -> sympy.Expr:
    """Parse one regressor component into a sympy expression, safely.

    Parameters
    ----------
    text : str
        Python-syntax arithmetic in the states ``x1 .. xn``: ``int``/``float`` literals,
        ``+ - * / **``, unary ``+ -``, parentheses and one-argument calls of
        ``sin cos tan exp log sqrt tanh abs sign`` (``abs`` builds ``sympy.Abs``, ``sign``
        builds ``sympy.sign``). At most 2000 characters.
    n : int
        System order; ``x0`` and ``x{n+1}`` and beyond are rejected.
    symbols : dict, optional
        The admitted names and the sympy symbols they stand for, instead of ``x1 .. xn`` (a
        plant's equations: states, input, parameters and ``t``).

    Returns
    -------
    sympy.Expr
        The expression in the real symbols ``x1 .. xn`` (see :func:`state_symbol`).

    Raises
    ------
    ExpressionError
        If the text breaks the whitelist (checked on the AST before anything is built), or a
        subexpression is not a finite real (``1/0``, ``log(0)``, ``sqrt(-1)``, ``1e308*10``),
        or a constant exponent exceeds :data:`MAX_EXPONENT`. ``token`` is the offending source
        segment and ``reason`` the rule.
    ParameterError
        If ``n`` is not an int >= 1.

    Notes
    -----
    These are the regressors φ_i(x_1..x_i) of the plant class [system] in docs/equations.md; the
    strict-feedback index structure is checked by :class:`~ptac_cosim.synthesis.spec.ControllerSpec`.

    Examples
    --------
    >>> parse_expression("sin(x1)*x2**2", 2)
    x2**2*sin(x1)
    """
    tree = check_expression(text, n, None if symbols is None else symbols.keys())
    return _Builder(text, symbols).build(tree.body)
