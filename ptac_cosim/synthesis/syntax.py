"""Whitelist check of regressor expressions on the Python AST (no sympy, nothing evaluated).

A regressor component φ_i,a is written as a Python arithmetic expression in the states
``x1 .. xn``. This module decides whether a text is admissible *before* anything is built or
evaluated: it parses the text with :func:`ast.parse` (``mode="eval"``) and walks the tree with
a whitelist. :mod:`ptac_cosim.synthesis.expressions` turns an admitted tree into sympy;
:mod:`ptac_cosim.synthesis.spec` uses this module directly, so that a controller spec can be
validated without importing sympy.

Admitted: ``int``/``float`` literals (not ``bool``, not complex), the names ``x1 .. xn``, the
binary operators ``+ - * / **``, unary ``+ -``, parentheses, and calls with exactly one
positional argument to ``sin cos tan exp log sqrt tanh abs sign``. Everything else is
rejected with an :class:`~ptac_cosim.core.errors.ExpressionError` naming the offending token.
"""

from __future__ import annotations

import ast
import io
import math
import re
import tokenize
from collections.abc import Collection

from ..core.errors import ExpressionError, ParameterError

__all__ = [
    "FUNCTIONS",
    "MAX_DEPTH",
    "MAX_LENGTH",
    "canonical_text",
    "check_expression",
    "children",
    "is_literal_zero",
    "variables_used",
]

MAX_LENGTH = 2000
"""Longest admitted expression text, in characters."""

MAX_DEPTH = 100
"""Deepest admitted nesting, counted as sympy nests: a chain of ``+ -`` (or of ``* /``) and
unary signs count as one level, every other operand (a power, a call argument, a
parenthesised sum inside a product, ...) as one more. Guards the recursive walks of sympy and
of the graph builder; a flat sum of hundreds of terms is fine."""

FUNCTIONS = frozenset({"sin", "cos", "tan", "exp", "log", "sqrt", "tanh", "abs", "sign"})
"""Names of the admitted one-argument functions."""

_BINOPS = (ast.Add, ast.Sub, ast.Mult, ast.Div, ast.Pow)
_BAD_BINOPS: dict[type, str] = {
    ast.FloorDiv: "//",
    ast.Mod: "%",
    ast.MatMult: "@",
    ast.LShift: "<<",
    ast.RShift: ">>",
    ast.BitOr: "|",
    ast.BitXor: "^",
    ast.BitAnd: "&",
}
_UNARY = (ast.UAdd, ast.USub)
_STATE = re.compile(r"x([1-9][0-9]*)")


def _check_n(n: object) -> int:
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ParameterError("n", n, "must be an int >= 1 (the system order)")
    return n


def children(node: ast.AST) -> list[ast.AST]:
    """Operands of an admitted node, left to right (empty for constants and names)."""
    if isinstance(node, ast.BinOp):
        return [node.left, node.right]
    if isinstance(node, ast.UnaryOp):
        return [node.operand]
    if isinstance(node, ast.Call):
        return list(node.args)
    return []


def _family(node: ast.AST) -> str | None:
    if isinstance(node, ast.UnaryOp):
        return "sign"
    if isinstance(node, ast.BinOp):
        if isinstance(node.op, ast.Add | ast.Sub):
            return "add"
        if isinstance(node.op, ast.Mult | ast.Div):
            return "mul"
    return None


def _child_depth(parent: ast.AST, child: ast.AST, depth: int) -> int:
    """Nesting depth as sympy will see it: a chain of ``+ -`` (or of ``* /``) is one flat Add
    (Mul), and signs fold into such chains and into each other, so those do not nest; every
    other operand (of a power, of a call, a sum inside a product, ...) adds a level."""
    p, c = _family(parent), _family(child)
    chain = p is not None and c is not None and (p == c or "sign" in (p, c))
    return depth if chain else depth + 1


class _Checker:
    """One walk over an expression tree (an explicit stack, no recursion); raises on the first
    construct outside the whitelist, in left-to-right source order."""

    def __init__(self, text: str, n: int, names: frozenset[str] | None = None) -> None:
        self.text = text
        self.n = n
        self.names = names

    def fail(self, node: ast.AST, reason: str, token: str | None = None) -> ExpressionError:
        if token is None:
            token = ast.get_source_segment(self.text, node) or type(node).__name__
        return ExpressionError(expression=self.text, token=token, reason=reason)

    def check(self, root: ast.AST) -> None:
        stack = [(root, 0)]
        while stack:
            node, depth = stack.pop()
            operands = children(node)
            if depth > MAX_DEPTH and operands:  # leaves add no nesting
                raise self.fail(node, f"nesting deeper than {MAX_DEPTH} levels")
            self._check_node(node)
            stack.extend((c, _child_depth(node, c, depth)) for c in reversed(operands))

    def _check_node(self, node: ast.AST) -> None:
        if isinstance(node, ast.Constant):
            self._constant(node)
        elif isinstance(node, ast.Name):
            self._name(node)
        elif isinstance(node, ast.BinOp):
            op = type(node.op)
            if op not in _BINOPS:
                symbol = _BAD_BINOPS.get(op, type(node.op).__name__)
                raise self.fail(node, f"operator {symbol} is not allowed (allowed: + - * / **)")
        elif isinstance(node, ast.UnaryOp):
            if type(node.op) not in _UNARY:
                raise self.fail(node, "unary operator is not allowed (allowed: + -)")
        elif isinstance(node, ast.Call):
            self._call(node)
        else:
            raise self.fail(node, f"construct {type(node).__name__} is not allowed")

    def _constant(self, node: ast.Constant) -> None:
        value = node.value
        if type(value) not in (int, float):
            kind = type(value).__name__
            raise self.fail(node, f"constant of type {kind} is not allowed (only int and float)")
        try:
            finite = math.isfinite(float(value))
        except OverflowError:
            finite = False
        if not finite:
            raise self.fail(node, "numeric constant is not a finite float")

    def _name(self, node: ast.Name) -> None:
        if self.names is not None:  # an explicit set of names (a plant's equations)
            if node.id in FUNCTIONS:
                raise self.fail(node, "function name used without a call")
            if node.id not in self.names:
                raise self.fail(node, f"unknown name (allowed names: {', '.join(sorted(self.names))})")
            return
        match = _STATE.fullmatch(node.id)
        if match is None:
            if node.id in FUNCTIONS:
                raise self.fail(node, "function name used without a call")
            raise self.fail(node, f"unknown name (allowed names: x1..x{self.n})")
        index = int(match.group(1))
        if index > self.n:
            raise self.fail(node, f"state index out of range (allowed names: x1..x{self.n})")

    def _call(self, node: ast.Call) -> None:
        func = node.func
        if not isinstance(func, ast.Name):
            raise self.fail(func, "only calls of a plain function name are allowed")
        if func.id not in FUNCTIONS:
            allowed = " ".join(sorted(FUNCTIONS))
            raise self.fail(func, f"call to a function outside the whitelist ({allowed})")
        if node.keywords:
            raise self.fail(node.keywords[0], "keyword arguments are not allowed")
        if any(isinstance(arg, ast.Starred) for arg in node.args):
            star = next(arg for arg in node.args if isinstance(arg, ast.Starred))
            raise self.fail(star, "starred arguments are not allowed")
        if len(node.args) != 1:
            raise self.fail(node, f"{func.id} takes exactly one positional argument")


def _syntax_token(text: str, err: SyntaxError) -> str:
    offset = err.offset or 0
    end = err.end_offset or 0
    line = err.text if err.text is not None else text
    if 1 <= offset <= len(line):
        token = line[offset - 1 : end - 1] if end > offset else line[offset - 1 :]
        if token.strip():
            return token.strip()
    return "end of input"


def check_expression(text: str, n: int, names: Collection[str] | None = None) -> ast.Expression:
    """Parse a regressor expression and check it against the whitelist.

    Parameters
    ----------
    text : str
        The expression, in Python syntax, in the states ``x1 .. xn``.
    n : int
        System order: the admitted names are ``x1 .. xn``.
    names : collection of str, optional
        The admitted names instead of ``x1 .. xn`` (a plant's equations: its states, input,
        parameters and the time ``t``, :mod:`ptac_cosim.synthesis.plant_spec`).

    Returns
    -------
    ast.Expression
        The parsed tree (``mode="eval"``); nothing in it has been evaluated.

    Raises
    ------
    ExpressionError
        On a syntax error, an over-long text (more than :data:`MAX_LENGTH` characters), or
        any construct outside the whitelist; ``token`` is the offending source segment.
    ParameterError
        If ``n`` is not an int >= 1.
    """
    n = _check_n(n)
    if not isinstance(text, str):
        raise ExpressionError(expression=repr(text), token=type(text).__name__, reason="expression must be a str")
    if len(text) > MAX_LENGTH:
        raise ExpressionError(
            expression=text[:60] + "...",
            token=f"{len(text)} characters",
            reason=f"expression longer than {MAX_LENGTH} characters",
        )
    try:
        tree = ast.parse(text, mode="eval")
    except SyntaxError as err:
        raise ExpressionError(
            expression=text, token=_syntax_token(text, err), reason=f"syntax error ({err.msg})"
        ) from None
    except (ValueError, RecursionError, MemoryError) as err:
        raise ExpressionError(
            expression=text, token=type(err).__name__, reason=f"unparsable expression ({err})"
        ) from None
    _Checker(text, n, None if names is None else frozenset(names)).check(tree.body)
    return tree


def variables_used(tree: ast.AST) -> frozenset[int]:
    """Indices i of the state names ``xi`` that occur in a checked tree."""
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Name):
            match = _STATE.fullmatch(node.id)
            if match is not None:
                found.add(int(match.group(1)))
    return frozenset(found)


def is_literal_zero(tree: ast.Expression) -> bool:
    """Whether a checked tree is the literal 0 (``0``, ``0.0``, ``-0``, ``(+0)``, ...)."""
    node = tree.body
    while isinstance(node, ast.UnaryOp):
        node = node.operand
    return isinstance(node, ast.Constant) and node.value == 0


def canonical_text(text: str) -> str:
    """Canonical spelling of an admitted expression, used for hashing: its tokens without
    whitespace or comments (``"x1 * x2  # c"`` and ``"x1*x2"`` hash alike). Tokens are
    joined directly except where two would fuse (a space is kept there), so distinct token
    sequences stay distinct. Version-stable and recursion-free, unlike ``ast.unparse``."""
    kept = (tokenize.NAME, tokenize.NUMBER, tokenize.OP)
    tokens = [t for t in tokenize.generate_tokens(io.StringIO(text).readline) if t.type in kept]
    parts: list[str] = []
    for prev, tok in zip([None, *tokens], tokens, strict=False):
        if prev is not None and _would_fuse(prev, tok):
            parts.append(" ")
        parts.append(tok.string)
    return "".join(parts)


def _would_fuse(a: tokenize.TokenInfo, b: tokenize.TokenInfo) -> bool:
    if a.type == tokenize.OP and b.type == tokenize.OP:
        return a.string[-1] in "*/<>=!" and b.string[0] in "*/<>="
    return a.type != tokenize.OP and b.type != tokenize.OP
