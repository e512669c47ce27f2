"""SSA computational graph with forward-mode symbolic differentiation (build time, sympy).

Expression swell is the enemy of backstepping: α_i contains ∂α_{i-1}/∂x_j, α_{i+1} needs
∂α_i/∂x_j, and differentiating α_{n-1} as one sympy tree repeats every subexpression
exponentially often. Here every intermediate quantity is a *node* ``v_k = e_k`` whose
expression ``e_k`` is shallow: one ``Add`` of atoms (or ``c*atom`` terms), one ``Mul`` of
atoms, one ``Pow`` of atoms, or one whitelisted function of an atom. Atoms are numbers, leaf
symbols and earlier node symbols. Nodes are hash-consed (a structurally equal expression
is the same node), which is common-subexpression elimination for free.

Derivatives are nodes too. ``diff(v, y)`` applies the chain rule through the node's own
shallow expression, ``dv/dy = Σ_m ∂e/∂v_m · dv_m/dy + ∂e/∂y``, with

* a dependency set per node, so that a node that does not depend on ``y`` returns 0 at once;
* memoisation keyed by (base node, multiset of derivations): the derivations used here
  (∂/∂x_j, ∂/∂θ̂_a, ∂/∂δ̂ and the explicit time derivative D_t) commute, so
  ∂²v/∂x_1∂x_2 is built once whichever order it is asked in;
* an explicit stack instead of recursion (graphs are thousands of nodes deep).

The explicit time derivative is a derivation of its own, ``y = "t"``: time enters only
through leaves registered with :meth:`Graph.time_leaf` (μ^(j), ε^(j)), whose D_t is their
successor leaf (μ^(j+1), ε^(j+1)). So D_t f = Σ_j ∂f/∂μ^(j) μ^(j+1) + Σ_j ∂f/∂ε^(j) ε^(j+1),
the t-axis form of TABLE I's Σ ∂α/∂μ^(j) ∂μ^(j)/∂t.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import sympy

__all__ = ["TIME", "Graph"]

TIME = "t"
"""Name of the explicit-time derivation (D_t)."""

Atom = sympy.Expr  # a sympy Number or Symbol
_ZERO = sympy.Integer(0)
_ONE = sympy.Integer(1)
_HALF = sympy.Rational(1, 2)
_FUNCTIONS = (
    sympy.sin,
    sympy.cos,
    sympy.tan,
    sympy.exp,
    sympy.log,
    sympy.tanh,
    sympy.Abs,
    sympy.sign,
)


def _is_atom(expr: sympy.Expr) -> bool:
    return expr.is_Symbol or expr.is_Number


def _is_term(expr: sympy.Expr) -> bool:
    """An Add term: an atom, or a number times an atom."""
    if _is_atom(expr):
        return True
    return expr.is_Mul and len(expr.args) == 2 and expr.args[0].is_Number and expr.args[1].is_Symbol


def _is_shallow(expr: sympy.Expr) -> bool:
    if expr.is_Add:
        return all(_is_term(a) for a in expr.args)
    return all(_is_atom(a) for a in expr.args)


class Graph:
    """A growing list of SSA assignments over leaf symbols, with symbolic derivatives.

    Leaves are registered with :meth:`variable` (differentiable: states, estimates),
    :meth:`time_leaf` (time-dependent signals and their derivatives) or :meth:`parameter`
    (design constants, never differentiated). :meth:`intern` turns any sympy expression in
    leaves and node symbols into an atom, adding nodes as needed; :meth:`diff` differentiates
    an atom; :meth:`assignments` lists the nodes an output set needs, in order.
    """

    def __init__(self) -> None:
        self._exprs: list[sympy.Expr] = []
        self._symbols: list[sympy.Symbol] = []
        self._index: dict[sympy.Symbol, int] = {}
        self._table: dict[sympy.Expr, sympy.Symbol] = {}
        self._args: list[tuple[sympy.Symbol, ...]] = []
        self._deps: list[frozenset[str]] = []
        self._key: list[tuple[int, tuple[str, ...]]] = []
        self._memo: dict[tuple[int, tuple[str, ...]], Atom] = {}
        self._leaf_deps: dict[sympy.Symbol, frozenset[str]] = {}
        self._derivation: dict[sympy.Symbol, str] = {}
        self._successor: dict[sympy.Symbol, sympy.Symbol | None] = {}

    # -- leaves ---------------------------------------------------------------------------
    def variable(self, name: str) -> sympy.Symbol:
        """Register a differentiable leaf; ``diff(expr, name)`` differentiates by it."""
        symbol = sympy.Symbol(name, real=True)
        self._leaf_deps[symbol] = frozenset({name})
        self._derivation[symbol] = name
        return symbol

    def time_leaf(self, name: str, successor: sympy.Symbol | None) -> sympy.Symbol:
        """Register a time-dependent leaf whose explicit time derivative is ``successor``.

        ``successor`` None marks the highest derivative available; differentiating it in
        time raises :class:`RuntimeError`.
        """
        symbol = sympy.Symbol(name, real=True)
        self._leaf_deps[symbol] = frozenset({TIME})
        self._successor[symbol] = successor
        return symbol

    def parameter(self, name: str) -> sympy.Symbol:
        """Register a constant leaf (a design parameter, changeable at run time)."""
        symbol = sympy.Symbol(name, real=True)
        self._leaf_deps[symbol] = frozenset()
        return symbol

    # -- building -------------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self._exprs)

    def intern(self, expr: sympy.Expr) -> Atom:
        """Reduce ``expr`` to an atom, adding one shallow node per composite subexpression.

        Constant subexpressions are folded to numbers (``Float`` unless sympy keeps them
        exact); structurally equal subexpressions map to the same node.
        """
        expr = _as_sympy(expr)
        if expr.is_Number or (expr.is_Symbol and (expr in self._index or expr in self._leaf_deps)):
            return expr
        if expr.is_Symbol:
            raise KeyError(f"symbol {expr} is neither a registered leaf nor a node")
        if not expr.free_symbols:
            value = expr.evalf(20)
            if not value.is_Number:
                raise ValueError(f"constant {expr} does not evaluate to a real number")
            return value
        if expr.is_Add:
            terms = []
            for arg in expr.args:
                coeff, rest = arg.as_coeff_Mul()
                terms.append(coeff * self.intern(rest))
            new = sympy.Add(*terms)
        elif expr.is_Mul or expr.is_Pow or isinstance(expr, _FUNCTIONS):
            new = expr.func(*(self.intern(a) for a in expr.args))
        else:
            raise TypeError(f"unsupported expression type {type(expr).__name__}: {expr}")
        if _is_atom(new) or not _is_shallow(new):  # sympy re-evaluated the rebuilt expression
            return self.intern(new)
        return self._node(new)

    def _node(self, expr: sympy.Expr) -> sympy.Symbol:
        symbol = self._table.get(expr)
        if symbol is not None:
            return symbol
        k = len(self._exprs)
        symbol = sympy.Symbol(f"v{k}", real=True)
        deps: set[str] = set()
        args = []
        for s in expr.free_symbols:
            if s in self._index:
                args.append(s)
                deps |= self._deps[self._index[s]]
            else:
                deps |= self._leaf_deps[s]
        args.sort(key=self._index.__getitem__)  # deterministic node numbering
        self._exprs.append(expr)
        self._symbols.append(symbol)
        self._index[symbol] = k
        self._table[expr] = symbol
        self._args.append(tuple(args))
        self._deps.append(frozenset(deps))
        self._key.append((k, ()))
        return symbol

    # -- differentiation ------------------------------------------------------------------
    def _memo_key(self, k: int, y: str) -> tuple[int, tuple[str, ...]]:
        base, ops = self._key[k]
        return base, tuple(sorted((*ops, y)))

    def _known(self, atom: sympy.Expr, y: str) -> Atom | None:
        """The derivative if it needs no further work, else None."""
        if atom.is_Number:
            return _ZERO
        k = self._index.get(atom)
        if k is None:  # a leaf
            if y == TIME:
                if atom not in self._successor:
                    return _ZERO
                successor = self._successor[atom]
                if successor is None:
                    raise RuntimeError(f"time derivative of {atom} is not available")
                return successor
            return _ONE if self._derivation.get(atom) == y else _ZERO
        if y not in self._deps[k]:
            return _ZERO
        return self._memo.get(self._memo_key(k, y))

    def diff(self, atom: sympy.Expr, y: str) -> Atom:
        """Derivative of ``atom`` by derivation ``y`` (a variable name or :data:`TIME`).

        Returns an atom; new nodes are added as needed and memoised.
        """
        atom = self.intern(atom)
        stack = [atom]
        while stack:
            top = stack[-1]
            if self._known(top, y) is not None:
                stack.pop()
                continue
            k = self._index[top]
            pending = [a for a in self._args[k] if self._known(a, y) is None]
            if pending:
                stack.extend(pending)
                continue
            stack.pop()
            self._differentiate(k, y)
        result = self._known(atom, y)
        assert result is not None
        return result

    def _differentiate(self, k: int, y: str) -> None:
        """Chain rule through node k's shallow expression; all argument derivatives known."""
        expr = self._exprs[k]
        node = self._symbols[k]

        def d(a: sympy.Expr) -> Atom:
            value = self._known(a, y)
            assert value is not None
            return value

        if expr.is_Add:
            total = sympy.Add(*(coeff * d(rest) for coeff, rest in map(_split, expr.args)))
        elif expr.is_Mul:
            factors = expr.args
            total = sympy.Add(
                *(sympy.Mul(*factors[:i], d(f), *factors[i + 1 :]) for i, f in enumerate(factors) if not f.is_Number)
            )
        elif expr.is_Pow:
            base, exponent = expr.args
            total = _ZERO
            if not base.is_Number:
                total += _power_derivative(node, base, exponent) * d(base)
            if not exponent.is_Number:
                total += node * sympy.log(base) * d(exponent)
        else:
            (arg,) = expr.args
            total = _function_derivative(expr, node, arg) * d(arg)
        before = len(self._exprs)
        result = self.intern(total)
        key = self._memo_key(k, y)
        self._memo[key] = result
        j = self._index.get(result)
        if j is not None and j >= before:
            self._key[j] = key

    # -- output ---------------------------------------------------------------------------
    def assignments(self, outputs: Iterable[sympy.Expr]) -> list[tuple[sympy.Symbol, sympy.Expr]]:
        """The assignments needed by ``outputs`` (atoms), in dependency order."""
        needed: set[int] = set()
        stack = [self._index[a] for a in outputs if a in self._index]
        while stack:
            k = stack.pop()
            if k in needed:
                continue
            needed.add(k)
            stack.extend(self._index[a] for a in self._args[k] if self._index[a] not in needed)
        return [(self._symbols[k], self._exprs[k]) for k in sorted(needed)]

    def leaves_used(
        self, assignments: Sequence[tuple[sympy.Symbol, sympy.Expr]], outputs: Iterable[Atom]
    ) -> set[sympy.Symbol]:
        """Leaf symbols read by ``assignments`` or directly by ``outputs``."""
        used = {a for a in outputs if a.is_Symbol and a not in self._index}
        for _, expr in assignments:
            used |= {s for s in expr.free_symbols if s not in self._index}
        return used

    def dot(self, a: Sequence[sympy.Expr], b: Sequence[sympy.Expr]) -> Atom:
        """Intern Σ_k a_k b_k."""
        return self.intern(sympy.Add(*(x * y for x, y in zip(a, b, strict=True))))

    def bilinear(
        self, a: Sequence[sympy.Expr], matrix: Sequence[Sequence[sympy.Expr]], b: Sequence[sympy.Expr]
    ) -> Atom:
        """Intern aᵀ M b = Σ_{r,c} a_r M[r][c] b_c (no symmetry of M assumed)."""
        terms = [a[r] * matrix[r][c] * b[c] for r in range(len(a)) for c in range(len(b))]
        return self.intern(sympy.Add(*terms))


def _as_sympy(expr: object) -> sympy.Expr:
    """Python numbers to sympy numbers; sympy expressions as they are (never text)."""
    if isinstance(expr, sympy.Basic):
        return expr
    if isinstance(expr, bool) or not isinstance(expr, int | float):
        raise TypeError(f"expected a sympy expression or a number, got {type(expr).__name__}")
    return sympy.Integer(expr) if isinstance(expr, int) else sympy.Float(expr)


def _split(term: sympy.Expr) -> tuple[sympy.Expr, sympy.Expr]:
    if term.is_Mul and len(term.args) == 2 and term.args[0].is_Number:
        return term.args[0], term.args[1]
    if term.is_Number:
        return term, _ONE  # a constant term: its derivative d(1) is 0
    return _ONE, term


def _power_derivative(node: sympy.Symbol, base: sympy.Expr, exponent: sympy.Expr) -> sympy.Expr:
    """∂(base**exponent)/∂base for node = base**exponent, reusing the node where it can:
    the square root and the reciprocals that backstepping produces then share nodes."""
    if exponent == _HALF:
        return _HALF / node
    if exponent == -1:
        return -(node**2)
    if exponent == -_HALF:
        return -_HALF * node**3
    return exponent * sympy.Pow(base, exponent - 1)


def _function_derivative(expr: sympy.Expr, node: sympy.Symbol, arg: sympy.Expr) -> sympy.Expr:
    """f'(arg) for node = f(arg), written with the node where that saves work."""
    func = expr.func
    if func is sympy.sin:
        return sympy.cos(arg)
    if func is sympy.cos:
        return -sympy.sin(arg)
    if func is sympy.tan:
        return 1 + node**2
    if func is sympy.exp:
        return node
    if func is sympy.log:
        return 1 / arg
    if func is sympy.tanh:
        return 1 - node**2
    if func is sympy.Abs:
        return sympy.sign(arg)
    if func is sympy.sign:
        return _ZERO  # derivative 0 almost everywhere (the Dirac part is dropped)
    raise TypeError(f"no derivative rule for {func}")
